//! Surface normals by principal component analysis of each point's neighbourhood, as
//! PCL's `NormalEstimation` computes them; one module for the classifier (VFH), the
//! registration (point-to-plane ICP, MLS) and the mesher.
//!
//! For each point, its neighbours (the `k` nearest including itself, or every point within
//! `radius`) give a covariance matrix (divided by the neighbour count). The eigenvector of
//! the smallest eigenvalue is the normal, flipped so it points towards the viewpoint
//! (`(viewpoint - p) . n >= 0`, PCL's `flipNormalTowardsViewpoint`), and the surface
//! variation `l0 / (l0 + l1 + l2)` is the curvature. A point with fewer than three
//! neighbours (or a non-finite point) gets NaN normal and curvature, as in PCL.
//!
//! Sums are taken in f64 around the query point (in [`fit_plane`]: the first point of the
//! set), so clouds far from the origin keep their precision.
//!
//! [`estimate_normals`] searches a radius neighbourhood in the filter's grid of cubes a
//! radius wide (the same points the kd-tree's radius search finds, unit-tested against
//! it; on the classifier's 1942-point cow cluster the normals take about a quarter less
//! time), a `k`-nearest one in a kd-tree; [`estimate_normals_with_tree`] uses the
//! kd-tree given.

use nalgebra::{Matrix3, SymmetricEigen};

use crate::cloud::{Cloud, CloudError, Field};
use crate::filter::grid::{dist_sq, knn_indices, Candidates, PointGrid};
use crate::spatial::PointTree;

/// How a point's neighbourhood is chosen.
#[derive(Clone, Debug, PartialEq)]
pub struct NormalParams {
    /// When above zero: the `k` nearest points including the point itself (PCL's
    /// `setKSearch`); `radius` is then ignored.
    pub k: usize,
    /// When `k` is zero: every point within this distance, metres (PCL's
    /// `setRadiusSearch`).
    pub radius: f64,
}

impl Default for NormalParams {
    /// A 3 cm radius: the voxel size the filter leaves, as `pcl_normal_estimation -radius
    /// 0.03` is run in the cattle pipeline.
    fn default() -> Self {
        NormalParams { k: 0, radius: 0.03 }
    }
}

/// A point's unit normal and surface variation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointNormal {
    pub normal: [f32; 3],
    pub curvature: f32,
}

impl PointNormal {
    /// The value of a point whose neighbourhood was too small.
    pub const NAN: PointNormal = PointNormal {
        normal: [f32::NAN; 3],
        curvature: f32::NAN,
    };

    /// True when the normal was found.
    pub fn is_finite(&self) -> bool {
        self.normal.iter().all(|c| c.is_finite()) && self.curvature.is_finite()
    }
}

/// Why normals could not be estimated.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum NormalError {
    /// Neither a neighbour count nor a positive finite radius was given.
    #[error("normal estimation needs k > 0 or a positive finite radius (got k = {k}, radius = {radius})")]
    NoNeighbourhood { k: usize, radius: f64 },
    /// The viewpoint has a non-finite coordinate.
    #[error("normal estimation viewpoint {0:?} is not finite")]
    Viewpoint([f32; 3]),
}

/// The least-squares plane of a set of points, with the full principal axes.
#[derive(Clone, Debug, PartialEq)]
pub struct LocalPlane {
    pub centroid: [f64; 3],
    /// Unit eigenvector of the smallest eigenvalue (sign arbitrary).
    pub normal: [f64; 3],
    /// `eigenvalues[0] / (sum of eigenvalues)`; 0 for a perfect plane.
    pub curvature: f64,
    /// Eigenvalues of the covariance (divided by the point count), ascending.
    pub eigenvalues: [f64; 3],
    /// `eigenvectors[i]` is the unit eigenvector of `eigenvalues[i]`.
    pub eigenvectors: [[f64; 3]; 3],
}

/// Fits the plane of `points[indices]` by PCA. `None` for fewer than three finite
/// points.
pub fn fit_plane(points: &[[f32; 3]], indices: &[usize]) -> Option<LocalPlane> {
    let mut moments: Option<Moments> = None;
    for &i in indices {
        let p = points.get(i)?;
        if p.iter().all(|c| c.is_finite()) {
            moments.get_or_insert_with(|| Moments::new(p)).add(p);
        }
    }
    let moments = moments?;
    let (eigenvalues, eigenvectors) = sorted_eigen(&moments.covariance()?);
    let mean = moments.mean();
    Some(LocalPlane {
        centroid: [0, 1, 2].map(|a| moments.origin[a] + mean[a]),
        normal: eigenvectors[0],
        curvature: surface_variation(&eigenvalues),
        eigenvalues,
        eigenvectors,
    })
}

/// `l0 / (l0 + l1 + l2)` of ascending eigenvalues; 0 when they are all 0.
fn surface_variation(eigenvalues: &[f64; 3]) -> f64 {
    let total: f64 = eigenvalues.iter().sum();
    if total > 0.0 {
        eigenvalues[0] / total
    } else {
        0.0
    }
}

/// nalgebra's iterative eigen-decomposition of a symmetric matrix given as xx, xy, xz,
/// yy, yz, zz: the eigenvalues ascending (negative ones clamped to 0) and
/// `eigenvectors[i]` the unit eigenvector of `eigenvalues[i]`.
fn sorted_eigen(c: &[f64; 6]) -> ([f64; 3], [[f64; 3]; 3]) {
    let m = Matrix3::new(c[0], c[1], c[2], c[1], c[3], c[4], c[2], c[4], c[5]);
    let eigen = SymmetricEigen::new(m);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eigen.eigenvalues[a].total_cmp(&eigen.eigenvalues[b]));
    (
        order.map(|i| eigen.eigenvalues[i].max(0.0)),
        order.map(|i| {
            let v = eigen.eigenvectors.column(i);
            [v[0], v[1], v[2]]
        }),
    )
}

/// `normal`, or its negation, whichever points from `point` towards `viewpoint`.
pub fn flip_towards_viewpoint(point: [f32; 3], normal: [f32; 3], viewpoint: [f32; 3]) -> [f32; 3] {
    let dot: f32 = (0..3).map(|a| (viewpoint[a] - point[a]) * normal[a]).sum();
    if dot < 0.0 {
        normal.map(|c| -c)
    } else {
        normal
    }
}

/// Normals of every point (see the module docs). A radius neighbourhood is searched in
/// the filter's uniform grid of cubes a radius wide (`filter::grid::PointGrid`: the same
/// points as the kd-tree's radius search, fewer steps), the block around each cube read
/// once for all its points; `k` nearest in a kd-tree.
pub fn estimate_normals(
    points: &[[f32; 3]],
    params: &NormalParams,
    viewpoint: [f32; 3],
) -> Result<Vec<PointNormal>, NormalError> {
    check(params, viewpoint)?;
    if params.k > 0 {
        let tree = PointTree::new(points);
        return estimate_normals_with_tree(points, &tree, params, viewpoint);
    }
    let radius = params.radius as f32;
    let r_sq = radius * radius;
    let (finite, kept) = finite_points(points);
    let mut out = vec![PointNormal::NAN; points.len()];
    if finite.is_empty() {
        return Ok(out);
    }
    // A hair over the radius, so a point closer than the radius along an axis is never
    // two cubes away, whatever the rounding of the cube index.
    let grid = PointGrid::new(&kept, f64::from(radius) * (1.0 + 1e-6));
    let mut block = Candidates::default();
    for ci in 0..grid.cells() {
        block.gather(&grid, grid.cell_coords(ci), 1, false);
        for at in grid.cell_range(ci) {
            let p = [grid.xs[at], grid.ys[at], grid.zs[at]];
            let mut moments = Moments::new(&p);
            for ((&x, &y), &z) in block.xs.iter().zip(&block.ys).zip(&block.zs) {
                let q = [x, y, z];
                if dist_sq(p, q) < r_sq {
                    moments.add(&q);
                }
            }
            out[finite[grid.order[at] as usize]] = moments.normal(&p, viewpoint);
        }
    }
    Ok(out)
}

/// The indices of the finite points of `points`, and those points.
fn finite_points(points: &[[f32; 3]]) -> (Vec<usize>, Vec<[f32; 3]>) {
    let finite: Vec<usize> = (0..points.len())
        .filter(|&i| points[i].iter().all(|c| c.is_finite()))
        .collect();
    let kept = finite.iter().map(|&i| points[i]).collect();
    (finite, kept)
}

/// The normals of [`estimate_normals`] with `k` nearest neighbours (k > 0), the
/// neighbours found by the filter's grid k-nearest search (`filter::grid::knn_indices`)
/// instead of the kd-tree: the same distances, fewer steps (ICP's normals and
/// covariances). Of several points at the same distance the grid may count another
/// than the kd-tree does, so the kd-tree path stays where recorded answers depend on
/// the last bits (the mesher's PCL comparison).
pub(crate) fn estimate_normals_knn_grid(
    points: &[[f32; 3]],
    k: usize,
    viewpoint: [f32; 3],
) -> Vec<PointNormal> {
    let (finite, kept) = finite_points(points);
    let mut out = vec![PointNormal::NAN; points.len()];
    knn_indices(&kept, k, |i, found| {
        let p = &kept[i];
        let mut moments = Moments::new(p);
        for &j in found {
            moments.add(&kept[j as usize]);
        }
        out[finite[i]] = moments.normal(p, viewpoint);
    });
    out
}

/// Normals of every point with a kd-tree already built over `points`.
///
/// The neighbourhood's moments are accumulated as the tree visits it (no index list),
/// around the query point itself, and the covariance is solved in closed form
/// ([`smallest_eigenpair`]); the result is [`fit_plane`]'s to rounding.
pub fn estimate_normals_with_tree(
    points: &[[f32; 3]],
    tree: &PointTree,
    params: &NormalParams,
    viewpoint: [f32; 3],
) -> Result<Vec<PointNormal>, NormalError> {
    check(params, viewpoint)?;
    let radius = params.radius as f32;
    Ok(points
        .iter()
        .map(|p| {
            let mut moments = Moments::new(p);
            if params.k > 0 {
                for (i, _) in tree.nearest_k(p, params.k) {
                    moments.add(&points[i]);
                }
            } else {
                tree.visit_within_radius(p, radius, |i, _| moments.add(&points[i]));
            }
            moments.normal(p, viewpoint)
        })
        .collect())
}

/// First and second moments of a neighbourhood, in f64 about an origin.
struct Moments {
    origin: [f64; 3],
    n: usize,
    sum: [f64; 3],
    /// xx, xy, xz, yy, yz, zz of the offsets from the origin.
    outer: [f64; 6],
}

impl Moments {
    fn new(origin: &[f32; 3]) -> Self {
        Moments {
            origin: origin.map(f64::from),
            n: 0,
            sum: [0.0; 3],
            outer: [0.0; 6],
        }
    }

    fn add(&mut self, p: &[f32; 3]) {
        let d = [0, 1, 2].map(|a| f64::from(p[a]) - self.origin[a]);
        for (sum, d) in self.sum.iter_mut().zip(d) {
            *sum += d;
        }
        self.outer[0] += d[0] * d[0];
        self.outer[1] += d[0] * d[1];
        self.outer[2] += d[0] * d[2];
        self.outer[3] += d[1] * d[1];
        self.outer[4] += d[1] * d[2];
        self.outer[5] += d[2] * d[2];
        self.n += 1;
    }

    /// The neighbourhood's normal at `p`, flipped towards `viewpoint`, and its surface
    /// variation; NaN under three points.
    fn normal(&self, p: &[f32; 3], viewpoint: [f32; 3]) -> PointNormal {
        match self.covariance() {
            Some(c) => {
                let (eigenvalues, normal) = smallest_eigenpair(&c);
                PointNormal {
                    normal: flip_towards_viewpoint(*p, normal.map(|c| c as f32), viewpoint),
                    curvature: surface_variation(&eigenvalues) as f32,
                }
            }
            None => PointNormal::NAN,
        }
    }

    /// The mean offset from the origin.
    fn mean(&self) -> [f64; 3] {
        self.sum.map(|s| s / self.n as f64)
    }

    /// The covariance (divided by the count) as xx, xy, xz, yy, yz, zz; `None` under
    /// three points.
    fn covariance(&self) -> Option<[f64; 6]> {
        if self.n < 3 {
            return None;
        }
        let m = self.mean();
        let o = self.outer.map(|v| v / self.n as f64);
        Some([
            o[0] - m[0] * m[0],
            o[1] - m[0] * m[1],
            o[2] - m[0] * m[2],
            o[3] - m[1] * m[1],
            o[4] - m[1] * m[2],
            o[5] - m[2] * m[2],
        ])
    }
}

/// The eigenvalues (ascending, negative ones clamped to 0) of a symmetric 3 x 3 matrix
/// given as xx, xy, xz, yy, yz, zz, and the unit eigenvector of the smallest (sign
/// arbitrary).
///
/// Closed form: the eigenvalues from the characteristic cubic by the trigonometric
/// method on the matrix scaled to unit size, the eigenvector as the longest cross
/// product of two rows of `A - l0 I`. When the two smallest eigenvalues are within a
/// millionth of the largest of each other (a line or a point: the normal is barely
/// defined) nalgebra's iterative solver decides, as [`fit_plane`] does.
pub fn smallest_eigenpair(c: &[f64; 6]) -> ([f64; 3], [f64; 3]) {
    let scale = c.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    if scale > 0.0 && scale.is_finite() {
        let a = c.map(|v| v / scale);
        let [xx, xy, xz, yy, yz, zz] = a;
        let q = (xx + yy + zz) / 3.0;
        let off = xy * xy + xz * xz + yz * yz;
        let p2 = (xx - q).powi(2) + (yy - q).powi(2) + (zz - q).powi(2) + 2.0 * off;
        let p = (p2 / 6.0).sqrt();
        if p > 0.0 {
            let (bxx, byy, bzz) = ((xx - q) / p, (yy - q) / p, (zz - q) / p);
            let (bxy, bxz, byz) = (xy / p, xz / p, yz / p);
            let det = bxx * (byy * bzz - byz * byz) - bxy * (bxy * bzz - byz * bxz)
                + bxz * (bxy * byz - byy * bxz);
            let phi = (det / 2.0).clamp(-1.0, 1.0).acos() / 3.0;
            let high = q + 2.0 * p * phi.cos();
            let low = q + 2.0 * p * (phi + 2.0 * std::f64::consts::FRAC_PI_3).cos();
            let mid = 3.0 * q - high - low;
            if mid - low > 1e-6 * high.abs().max(1e-300) {
                let rows = [[xx - low, xy, xz], [xy, yy - low, yz], [xz, yz, zz - low]];
                let cross = |u: &[f64; 3], v: &[f64; 3]| {
                    [
                        u[1] * v[2] - u[2] * v[1],
                        u[2] * v[0] - u[0] * v[2],
                        u[0] * v[1] - u[1] * v[0],
                    ]
                };
                let norm2 = |v: &[f64; 3]| v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                let best = [
                    cross(&rows[0], &rows[1]),
                    cross(&rows[0], &rows[2]),
                    cross(&rows[1], &rows[2]),
                ]
                .into_iter()
                .max_by(|u, v| norm2(u).total_cmp(&norm2(v)))
                .unwrap_or([0.0; 3]);
                let len = norm2(&best).sqrt();
                if len > 0.0 && len.is_finite() {
                    let values = [low, mid, high].map(|v| (v * scale).max(0.0));
                    return (values, best.map(|v| v / len));
                }
            }
        }
    }
    let (values, vectors) = sorted_eigen(c);
    (values, vectors[0])
}

fn check(params: &NormalParams, viewpoint: [f32; 3]) -> Result<(), NormalError> {
    if params.k == 0 && !(params.radius.is_finite() && params.radius > 0.0) {
        return Err(NormalError::NoNeighbourhood {
            k: params.k,
            radius: params.radius,
        });
    }
    if !viewpoint.iter().all(|c| c.is_finite()) {
        return Err(NormalError::Viewpoint(viewpoint));
    }
    Ok(())
}

/// The names PCL gives the normal fields of `PointNormal` clouds.
pub const NORMAL_FIELDS: [&str; 4] = ["normal_x", "normal_y", "normal_z", "curvature"];

/// Adds `normal_x`, `normal_y`, `normal_z` and `curvature` (float32) to `cloud`.
pub fn add_normal_fields(cloud: &mut Cloud, normals: &[PointNormal]) -> Result<(), CloudError> {
    for (slot, name) in NORMAL_FIELDS.iter().enumerate() {
        let values: Vec<f32> = normals
            .iter()
            .map(|n| {
                if slot < 3 {
                    n.normal[slot]
                } else {
                    n.curvature
                }
            })
            .collect();
        cloud.add_field(Field::from_f32(*name, &values))?;
    }
    Ok(())
}

/// The normals a cloud carries in `normal_x`, `normal_y`, `normal_z` (and `curvature`,
/// NaN when absent); `None` when a normal field is missing.
pub fn normals_from_fields(cloud: &Cloud) -> Option<Vec<PointNormal>> {
    let axis = |name: &str| cloud.field(name).map(|f| f.to_f32_vec());
    let (x, y, z) = (axis("normal_x")?, axis("normal_y")?, axis("normal_z")?);
    let curvature = axis("curvature").unwrap_or_else(|| vec![f32::NAN; x.len()]);
    Some(
        (0..x.len())
            .map(|i| PointNormal {
                normal: [x[i], y[i], z[i]],
                curvature: curvature[i],
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sphere(n: usize, radius: f32) -> Vec<[f32; 3]> {
        // A Fibonacci sphere: even spacing, no randomness.
        let golden = std::f32::consts::PI * (3.0 - 5.0_f32.sqrt());
        (0..n)
            .map(|i| {
                let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                let r = (1.0 - z * z).sqrt();
                let t = golden * i as f32;
                [radius * r * t.cos(), radius * r * t.sin(), radius * z]
            })
            .collect()
    }

    #[test]
    fn a_sphere_seen_from_its_centre_has_inward_radial_normals() {
        let points = sphere(20_000, 0.5);
        for params in [
            NormalParams { k: 20, radius: 0.0 },
            NormalParams::default(),
            NormalParams { k: 0, radius: 0.06 },
        ] {
            let normals = estimate_normals(&points, &params, [0.0; 3]).expect("valid params");
            for (p, n) in points.iter().zip(&normals) {
                assert!(n.is_finite(), "{params:?}");
                let inward: f32 = (0..3).map(|a| -p[a] / 0.5 * n.normal[a]).sum();
                assert!(inward > 0.999, "{params:?}: {inward}");
                assert!(n.curvature >= 0.0 && n.curvature < 0.01);
            }
        }
    }

    #[test]
    fn a_plane_far_from_the_origin_keeps_its_precision() {
        let points: Vec<[f32; 3]> = (0..900)
            .map(|i| {
                [
                    1000.0 + (i % 30) as f32 * 0.01,
                    2000.0 + (i / 30) as f32 * 0.01,
                    5.0,
                ]
            })
            .collect();
        let normals = estimate_normals(&points, &NormalParams { k: 9, radius: 0.0 }, [0.0; 3])
            .expect("valid params");
        for n in &normals {
            assert!((n.normal[2] + 1.0).abs() < 1e-5, "{n:?}");
            assert!(n.curvature.abs() < 1e-5);
        }
    }

    #[test]
    fn isolated_and_non_finite_points_get_nan_and_bad_params_are_named() {
        let points = vec![
            [0.0, 0.0, 0.0],
            [0.01, 0.0, 0.0],
            [5.0, 5.0, 5.0],
            [f32::NAN; 3],
        ];
        let normals =
            estimate_normals(&points, &NormalParams::default(), [0.0; 3]).expect("valid params");
        assert!(normals.iter().all(|n| !n.is_finite()));
        let bad = NormalParams { k: 0, radius: 0.0 };
        let err = estimate_normals(&points, &bad, [0.0; 3]).expect_err("no neighbourhood");
        assert!(err
            .to_string()
            .contains("k > 0 or a positive finite radius"));
        assert!(matches!(
            estimate_normals(&points, &NormalParams::default(), [f32::NAN, 0.0, 0.0]),
            Err(NormalError::Viewpoint(_))
        ));
        assert!(estimate_normals(&[], &NormalParams::default(), [0.0; 3])
            .expect("empty is fine")
            .is_empty());
    }

    #[test]
    fn normal_fields_round_trip() {
        let points = sphere(200, 1.0);
        let normals = estimate_normals(&points, &NormalParams { k: 10, radius: 0.0 }, [0.0; 3])
            .expect("valid params");
        let mut cloud = Cloud::new(points);
        add_normal_fields(&mut cloud, &normals).expect("fields fit");
        assert_eq!(
            normals_from_fields(&cloud).expect("fields present"),
            normals
        );
        assert!(
            add_normal_fields(&mut cloud, &normals).is_err(),
            "duplicate fields refused"
        );
        assert!(normals_from_fields(&Cloud::new(vec![[0.0; 3]])).is_none());
    }

    #[test]
    fn the_closed_form_eigenpair_agrees_with_the_iterative_one() {
        // Pseudo-random symmetric matrices, from isotropic to nearly planar and linear.
        let mut rng = crate::camera::rng::SplitMix64::new(0x2545_f491_4f6c_dd1d);
        let mut next = || rng.next_f64() - 0.5;
        for case in 0..2000 {
            let flat = [0.2, 1e-2, 1e-4, 1e-6, 1e-8][case % 5];
            let axes: [f64; 3] = [1.0, 0.3 + next().abs(), flat];
            // A random rotation from a random unit quaternion.
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                next(),
                next(),
                next(),
                next(),
            ));
            let r = q.to_rotation_matrix();
            let d = Matrix3::from_diagonal(&nalgebra::Vector3::new(axes[0], axes[1], axes[2]));
            let m = r.matrix() * d * r.matrix().transpose() * 1e-3;
            let c = [
                m[(0, 0)],
                m[(0, 1)],
                m[(0, 2)],
                m[(1, 1)],
                m[(1, 2)],
                m[(2, 2)],
            ];
            let (values, normal) = smallest_eigenpair(&c);
            let eigen = SymmetricEigen::new(m);
            let mut expected: Vec<f64> = eigen.eigenvalues.iter().map(|v| v.max(0.0)).collect();
            expected.sort_by(f64::total_cmp);
            for k in 0..3 {
                assert!(
                    (values[k] - expected[k]).abs() < 1e-14,
                    "{case}: {values:?} {expected:?}"
                );
            }
            let truth = r.matrix().column(2);
            let dot = (0..3).map(|a| normal[a] * truth[a]).sum::<f64>().abs();
            assert!(1.0 - dot < 1e-12, "{case}: {normal:?} against {truth:?}");
        }
        // Degenerate: zero, isotropic and non-finite matrices give finite or NaN answers
        // without panicking.
        let (v, n) = smallest_eigenpair(&[0.0; 6]);
        assert_eq!(v, [0.0; 3]);
        assert!(n.iter().all(|c| c.is_finite()));
        let (v, _) = smallest_eigenpair(&[2.0, 0.0, 0.0, 2.0, 0.0, 2.0]);
        assert!(v.iter().all(|x| (x - 2.0).abs() < 1e-12));
        let _ = smallest_eigenpair(&[f64::NAN; 6]);
    }

    #[test]
    fn normals_agree_with_fit_plane_on_each_neighbourhood() {
        let points = sphere(400, 0.4);
        let tree = PointTree::new(&points);
        for params in [
            NormalParams { k: 0, radius: 0.12 },
            NormalParams { k: 12, radius: 0.0 },
        ] {
            let normals = estimate_normals(&points, &params, [0.0; 3]).expect("normals");
            for (p, n) in points.iter().zip(&normals) {
                let near: Vec<usize> = if params.k > 0 {
                    tree.nearest_k(p, params.k)
                        .into_iter()
                        .map(|(i, _)| i)
                        .collect()
                } else {
                    tree.within_radius(p, params.radius as f32)
                        .into_iter()
                        .map(|(i, _)| i)
                        .collect()
                };
                let plane = fit_plane(&points, &near).expect("a plane");
                let expected = flip_towards_viewpoint(*p, plane.normal.map(|c| c as f32), [0.0; 3]);
                for a in 0..3 {
                    assert!(
                        (n.normal[a] - expected[a]).abs() < 1e-6,
                        "{n:?} {expected:?}"
                    );
                }
                assert!((n.curvature - plane.curvature as f32).abs() < 1e-6);
            }
        }
    }

    /// The grid's radius neighbourhoods give the kd-tree's normals: points at exactly
    /// the radius (coordinates on a lattice), a NaN point and a stray point far out
    /// included.
    #[test]
    fn the_grid_gives_the_kd_trees_normals() {
        let mut rng = crate::camera::rng::SplitMix64::new(0x5eed);
        for case in 0..6 {
            let n = 300 + 100 * case;
            // On a 1 cm lattice (many distances exactly a radius), or jittered.
            let mut points: Vec<[f32; 3]> = (0..n)
                .map(|_| {
                    let v = [0, 1, 2].map(|_| rng.next_f64() * 0.3);
                    if case % 2 == 0 {
                        v.map(|c| ((c * 100.0).round() / 100.0) as f32)
                    } else {
                        v.map(|c| c as f32)
                    }
                })
                .collect();
            points.push([f32::NAN, 0.0, 0.0]);
            if case == 5 {
                points.push([1000.0, 1000.0, 1000.0]);
            }
            let tree = PointTree::new(&points);
            for radius in [0.01, 0.02, 0.05, 0.3] {
                let params = NormalParams { k: 0, radius };
                let ours = estimate_normals(&points, &params, [0.0; 3]).expect("normals");
                let theirs =
                    estimate_normals_with_tree(&points, &tree, &params, [0.0; 3]).expect("normals");
                for (k, (a, b)) in ours.iter().zip(&theirs).enumerate() {
                    assert_eq!(
                        a.is_finite(),
                        b.is_finite(),
                        "case {case} r {radius} point {k}"
                    );
                    if a.is_finite() {
                        for c in 0..3 {
                            assert!((a.normal[c] - b.normal[c]).abs() < 1e-6, "{a:?} {b:?}");
                        }
                        assert!((a.curvature - b.curvature).abs() < 1e-6, "{a:?} {b:?}");
                    }
                }
            }
        }
    }

    #[test]
    fn fit_plane_gives_sorted_axes() {
        let points: Vec<[f32; 3]> = (0..100)
            .map(|i| [(i % 10) as f32 * 0.3, (i / 10) as f32 * 0.1, 0.0])
            .collect();
        let all: Vec<usize> = (0..points.len()).collect();
        let plane = fit_plane(&points, &all).expect("a plane");
        assert!(plane.eigenvalues[0] <= plane.eigenvalues[1]);
        assert!(plane.eigenvalues[1] <= plane.eigenvalues[2]);
        assert!(plane.normal[2].abs() > 0.999_999);
        assert!(
            plane.eigenvectors[2][0].abs() > 0.999_999,
            "longest axis along x"
        );
        assert!((plane.centroid[0] - 1.35).abs() < 1e-6);
        assert!(fit_plane(&points, &[0, 1]).is_none());
        assert!(
            fit_plane(&points, &[0, 1, 100_000]).is_none(),
            "index out of range"
        );
    }
}
