//! The Viewpoint Feature Histogram of one cluster, as PCL 1.13's `VFHEstimation` computes
//! it (`pcl::VFHSignature308`, Rusu et al., "Fast 3D Recognition and Pose Using the
//! Viewpoint Feature Histogram", IROS 2010).
//!
//! The 308 bins, in PCL's order:
//!
//! | bins | what | from |
//! |---|---|---|
//! | 0..45 | f1: `atan2(w . n2, u . n2)` | the pair (centroid, point) |
//! | 45..90 | f2: `v . n2` | the pair |
//! | 90..135 | f3: `u . (p2 - p1) / |p2 - p1|` | the pair |
//! | 135..180 | f4: the distance (zero unless `size_component`) | the pair |
//! | 180..308 | viewpoint: `n . d`, `d` the unit direction from the centroid to the viewpoint | each point |
//!
//! The pair is PCL's `computePairFeatures` between the cluster's centroid with the mean of
//! its normals (not renormalized) and each point with its normal, in the Darboux frame
//! `u = n1`, `v = (p2 - p1) x u / |...|`, `w = u x v`, after swapping the two ends when the
//! second normal makes the smaller angle with the line between them.
//!
//! PCL's details, kept because they shape the histogram (and a library computed by PCL must
//! match ours):
//! - every one of f1, f2, f3 is binned as `floor(45 (f + pi) / (2 pi))`, clamped to
//!   `[0, 44]`; f2 and f3 lie in `[-1, 1]`, so they fill only bins 15 to 29 of their 45;
//! - with `normalize_bins` (the default) each pair adds `100 / (N - 1)` and each viewpoint
//!   bin `100 / N`, N the number of points: the three angle blocks then sum to `100 N / (N - 1)`
//!   each at most (a pair at the centroid itself, or along the mean normal, is skipped but still
//!   counted in N) and the viewpoint block to 100;
//! - the viewpoint direction is normalized as PCL's homogeneous 4-vector
//!   `(viewpoint - centroid, -1)`, so `n . d` is scaled by `r / sqrt(r^2 + 1)`, r the
//!   distance from the centroid to the viewpoint in metres;
//! - the size component (off by default) bins `round(100 f4)` (distance in cm, clamped to
//!   44), or with `normalize_distances` `floor(45 f4 / D)`, D =
//!   `sqrt(max distance to the centroid^2 + 1)` (PCL's homogeneous norm again).
//!
//! Arithmetic is `f32` where PCL's is (`Eigen::Vector4f`), `f64` where PCL promotes.
//! Differences from PCL: a point whose coordinates or normal are not finite is left out
//! before anything is computed (as `removeNaNNormalsFromPointCloud` would; PCL itself would
//! bin it into arbitrary bins or make the whole histogram NaN), and too few points is an
//! error rather than an empty output.
//!
//! Checked against `pcl_normal_estimation` + `pcl_vfh_estimation` in `tests/vfh_pcl.rs`.

use thiserror::Error;

/// Number of bins of each of f1, f2, f3, f4.
pub const PAIR_BINS: usize = 45;
/// Number of viewpoint bins.
pub const VIEWPOINT_BINS: usize = 128;
/// Length of a signature (`pcl::VFHSignature308`).
pub const VFH_LEN: usize = 4 * PAIR_BINS + VIEWPOINT_BINS;

/// One VFH signature: the 308 bins in PCL's order.
#[derive(Clone, Debug, PartialEq)]
pub struct Vfh(pub [f32; VFH_LEN]);

impl Vfh {
    /// The bins.
    pub fn bins(&self) -> &[f32; VFH_LEN] {
        &self.0
    }

    /// Sum of all bins (the L1 mass: about 400 with PCL's defaults).
    pub fn l1_mass(&self) -> f64 {
        self.0.iter().map(|&v| f64::from(v).abs()).sum()
    }

    /// L1 distance to another signature.
    pub fn l1_distance(&self, other: &Vfh) -> f64 {
        self.0
            .iter()
            .zip(other.0.iter())
            .map(|(&a, &b)| f64::from((a - b).abs()))
            .sum()
    }
}

/// VFH parameters, with `pcl::VFHEstimation`'s defaults.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `viewpoint` | `[0, 0, 0]` | the sensor, in the cloud's frame (PCL `setViewPoint`) |
/// | `normalize_bins` | true | bins as percentages of the points (PCL `setNormalizeBins`) |
/// | `normalize_distances` | false | f4 over the cluster's largest radius (`setNormalizeDistance`) |
/// | `size_component` | false | fill the f4 (distance) block (`setFillSizeComponent`) |
#[derive(Clone, Debug, PartialEq)]
pub struct VfhParams {
    /// Viewpoint, metres, in the frame of the points.
    pub viewpoint: [f32; 3],
    /// Bins as percentages (PCL's default) instead of counts.
    pub normalize_bins: bool,
    /// The distance component over the largest distance to the centroid.
    pub normalize_distances: bool,
    /// Fill the distance (size) component.
    pub size_component: bool,
}

impl Default for VfhParams {
    fn default() -> Self {
        VfhParams {
            viewpoint: [0.0; 3],
            normalize_bins: true,
            normalize_distances: false,
            size_component: false,
        }
    }
}

/// Why no signature could be computed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum VfhError {
    /// The points and the normals differ in number.
    #[error("{points} points but {normals} normals: one normal per point is needed")]
    LengthMismatch {
        /// Number of points.
        points: usize,
        /// Number of normals.
        normals: usize,
    },
    /// Fewer than two points with finite coordinates and a finite normal.
    #[error(
        "a VFH needs at least 2 points with finite coordinates and normals, got {usable} of {total}"
    )]
    TooFewPoints {
        /// Points usable.
        usable: usize,
        /// Points given.
        total: usize,
    },
    /// The viewpoint is not finite.
    #[error("the viewpoint {0:?} is not finite")]
    BadViewpoint([f32; 3]),
}

/// PCL's `computePairFeatures`: (f1, f2, f3, f4) of the pair, or `None` when the points
/// coincide or the line between them is parallel to the first normal.
pub fn pair_features(p1: [f32; 3], n1: [f32; 3], p2: [f32; 3], n2: [f32; 3]) -> Option<[f32; 4]> {
    let mut dp = sub(p2, p1);
    let f4 = norm(dp);
    if f4 == 0.0 {
        return None;
    }
    let angle1 = dot(n1, dp) / f4;
    let angle2 = dot(n2, dp) / f4;
    let (u, n2, f3) = if angle1.abs().acos() > angle2.abs().acos() {
        dp = [-dp[0], -dp[1], -dp[2]];
        (n2, n1, -angle2)
    } else {
        (n1, n2, angle1)
    };
    let v = cross(dp, u);
    let v_norm = norm(v);
    if v_norm == 0.0 {
        return None;
    }
    let v = [v[0] / v_norm, v[1] / v_norm, v[2] / v_norm];
    let w = cross(u, v);
    let f2 = dot(v, n2);
    let f1 = dot(w, n2).atan2(dot(u, n2));
    Some([f1, f2, f3, f4])
}

/// The VFH of a cluster: `points[i]` with unit normal `normals[i]` (PCL's layout: one
/// normal per point, oriented as the normal estimation left them).
pub fn vfh(points: &[[f32; 3]], normals: &[[f32; 3]], params: &VfhParams) -> Result<Vfh, VfhError> {
    if points.len() != normals.len() {
        return Err(VfhError::LengthMismatch {
            points: points.len(),
            normals: normals.len(),
        });
    }
    if !params.viewpoint.iter().all(|v| v.is_finite()) {
        return Err(VfhError::BadViewpoint(params.viewpoint));
    }
    let finite = |v: &[f32; 3]| v.iter().all(|c| c.is_finite());
    let usable: Vec<usize> = (0..points.len())
        .filter(|&i| finite(&points[i]) && finite(&normals[i]))
        .collect();
    let n = usable.len();
    if n < 2 {
        return Err(VfhError::TooFewPoints {
            usable: n,
            total: points.len(),
        });
    }

    // Centroids, accumulated in f32 in point order as PCL's compute3DCentroid does.
    let mut c = [0f32; 3];
    let mut nc = [0f32; 3];
    for &i in &usable {
        for a in 0..3 {
            c[a] += points[i][a];
            nc[a] += normals[i][a];
        }
    }
    let nf = n as f32;
    let c = c.map(|v| v / nf);
    let nc = nc.map(|v| v / nf);

    let mut out = [0f32; VFH_LEN];

    // The pair features between (centroid, mean normal) and every point.
    let pair_incr = if params.normalize_bins {
        100.0f32 / (n - 1) as f32
    } else {
        1.0
    };
    let distance_factor = if params.normalize_distances {
        // PCL: |centroid - farthest|, the centroid homogeneous (w = 1), the point not (w = 0).
        let mut far_sq = -1.0f32;
        let mut far = c;
        for &i in &usable {
            let d = sub(points[i], c);
            let d_sq = dot(d, d);
            if d_sq > far_sq {
                far_sq = d_sq;
                far = points[i];
            }
        }
        let d = sub(c, far);
        f64::from((dot(d, d) + 1.0).sqrt())
    } else {
        1.0
    };
    let d_pi = f64::from(1.0f32 / (2.0f32 * std::f32::consts::PI));
    let bins = PAIR_BINS as f64;
    for &i in &usable {
        let Some(f) = pair_features(c, nc, points[i], normals[i]) else {
            continue;
        };
        for (block, &value) in f[..3].iter().enumerate() {
            let raw = (bins * ((f64::from(value) + std::f64::consts::PI) * d_pi)).floor();
            out[block * PAIR_BINS + clamp_bin(raw, PAIR_BINS)] += pair_incr;
        }
        if params.size_component {
            let raw = if params.normalize_distances {
                (bins * (f64::from(f[3]) / distance_factor)).floor()
            } else {
                (f64::from(f[3]) * 100.0).round()
            };
            out[3 * PAIR_BINS + clamp_bin(raw, PAIR_BINS)] += pair_incr;
        }
    }

    // The viewpoint component. PCL normalizes (viewpoint - centroid) as a 4-vector whose
    // fourth element is 0 - 1.
    let d = sub(params.viewpoint, c);
    let len = (dot(d, d) + 1.0).sqrt();
    let d = if len > 0.0 { d.map(|v| v / len) } else { d };
    let vp_incr = if params.normalize_bins {
        (100.0 / n as f64) as f32
    } else {
        1.0
    };
    let vp_bins = VIEWPOINT_BINS as f64;
    let base = 4 * PAIR_BINS;
    for &i in &usable {
        let alpha = (f64::from(dot(normals[i], d)) + 1.0) * 0.5;
        out[base + clamp_bin((alpha * vp_bins).floor(), VIEWPOINT_BINS)] += vp_incr;
    }
    Ok(Vfh(out))
}

/// A floored bin index clamped to `[0, bins - 1]` (NaN to 0).
fn clamp_bin(raw: f64, bins: usize) -> usize {
    if raw >= (bins - 1) as f64 {
        bins - 1
    } else if raw > 0.0 {
        raw as usize
    } else {
        0
    }
}

fn sub(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn norm(a: [f32; 3]) -> f32 {
    dot(a, a).sqrt()
}

fn cross(a: [f32; 3], b: [f32; 3]) -> [f32; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(n: usize, centre: [f32; 3], r: f32) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
        // A Fibonacci sphere, normals outward.
        let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
        let mut p = Vec::new();
        let mut nn = Vec::new();
        for i in 0..n {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let rad = (1.0 - z * z).sqrt();
            let t = golden * i as f32;
            let u = [rad * t.cos(), rad * t.sin(), z];
            p.push([
                centre[0] + r * u[0],
                centre[1] + r * u[1],
                centre[2] + r * u[2],
            ]);
            nn.push(u);
        }
        (p, nn)
    }

    #[test]
    fn blocks_sum_to_pcls_percentages() {
        let (p, n) = sphere(500, [0.0, 0.0, 2.0], 0.3);
        let h = vfh(&p, &n, &VfhParams::default()).expect("vfh");
        let block =
            |b: usize, len: usize| -> f64 { h.0[b..b + len].iter().map(|&v| f64::from(v)).sum() };
        // Each of the 500 pairs adds 100 / 499.
        let full = 100.0 * 500.0 / 499.0;
        for b in 0..3 {
            let s = block(b * PAIR_BINS, PAIR_BINS);
            assert!((s - full).abs() < 1e-2, "block {b}: {s}");
        }
        assert_eq!(block(3 * PAIR_BINS, PAIR_BINS), 0.0, "no size component");
        let vp = block(4 * PAIR_BINS, VIEWPOINT_BINS);
        assert!((vp - 100.0).abs() < 1e-3, "viewpoint block {vp}");
        // f2 and f3 only reach bins 15..=29 (PCL bins them as angles).
        for b in [1, 2] {
            for i in (0..15).chain(30..45) {
                assert_eq!(h.0[b * PAIR_BINS + i], 0.0, "block {b} bin {i}");
            }
        }
    }

    #[test]
    fn pair_features_of_a_known_pair() {
        // Two points along x, normals up and tilted 90 degrees about x... hand-computed.
        let f = pair_features([0.0; 3], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
            .expect("features");
        // u = (0,0,1), dp = (1,0,0): v = dp x u = (0,-1,0), w = u x v = (1,0,0).
        assert!((f[1] - -1.0).abs() < 1e-6, "f2 = v . n2");
        assert!(f[2].abs() < 1e-6, "f3 = u . dp");
        assert!((f[0] - 0.0f32.atan2(0.0)).abs() < 1e-6, "f1");
        assert!((f[3] - 1.0).abs() < 1e-6, "f4");
        assert!(
            pair_features([0.0; 3], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 0.0, 0.0]).is_none()
        );
        assert!(pair_features([1.0; 3], [1.0, 0.0, 0.0], [1.0; 3], [1.0, 0.0, 0.0]).is_none());
    }

    #[test]
    fn invariant_to_translation_with_the_viewpoint() {
        let (p, n) = sphere(400, [0.1, -0.2, 2.0], 0.4);
        let a = vfh(&p, &n, &VfhParams::default()).expect("vfh");
        let shift = [3.0f32, -1.0, 0.5];
        let q: Vec<_> = p
            .iter()
            .map(|v| [v[0] + shift[0], v[1] + shift[1], v[2] + shift[2]])
            .collect();
        let b = vfh(
            &q,
            &n,
            &VfhParams {
                viewpoint: shift,
                ..VfhParams::default()
            },
        )
        .expect("vfh");
        // Only f32 rounding of the moved points differs: a few points change bins.
        assert!(
            a.l1_distance(&b) < 0.03 * a.l1_mass(),
            "{}",
            a.l1_distance(&b)
        );
    }

    #[test]
    fn bad_input_is_an_error() {
        let nan = [f32::NAN; 3];
        assert_eq!(
            vfh(&[[0.0; 3]], &[], &VfhParams::default()),
            Err(VfhError::LengthMismatch {
                points: 1,
                normals: 0
            })
        );
        assert_eq!(
            vfh(
                &[[0.0; 3], nan],
                &[[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]],
                &VfhParams::default()
            ),
            Err(VfhError::TooFewPoints {
                usable: 1,
                total: 2
            })
        );
        assert!(matches!(
            vfh(
                &[[0.0; 3]; 3],
                &[[0.0, 0.0, 1.0]; 3],
                &VfhParams {
                    viewpoint: nan,
                    ..VfhParams::default()
                }
            ),
            Err(VfhError::BadViewpoint(_))
        ));
        // NaN normals are left out, not binned.
        let (p, mut n) = sphere(100, [0.0, 0.0, 1.0], 0.2);
        n[3] = nan;
        let h = vfh(&p, &n, &VfhParams::default()).expect("vfh");
        assert!(h.0.iter().all(|v| v.is_finite()));
    }
}
