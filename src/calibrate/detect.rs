//! Finding one calibration target in one frame and measuring its range.
//!
//! A range error moves points along their rays only, so a target is seen in the pixels
//! whose rays meet it, wherever along the ray its points land. The candidates are the
//! points whose ray meets the described target (a sphere shrunk to `footprint` of its
//! radius, a front face shrunk to `footprint` of its side, keeping clear of the
//! silhouette's flying pixels and of an imprecise description) and whose range is within
//! `max_range_error` of the true range along that ray. Then, from geometry alone:
//!
//! - sphere: RANSAC over spheres through 4 points (radius within 0.5-1.5 of the
//!   described one), then a geometric least-squares fit (Gauss-Newton on centre and radius,
//!   or on the centre alone with the radius fixed) over the inliers, three times with the
//!   inliers re-selected.
//! - cube: RANSAC plane (`segment::fit_plane`, with PCL's refit) whose normal is within
//!   `normal_tolerance_deg` of the described front face's.
//!
//! The fit says which points are the target's: those within 3 thresholds of the fitted
//! surface (wide, so the noise is not cut). The range comparison is then made pixel by
//! pixel, along each point's own ray, which is how a ToF camera errs: the target's
//! measured range is the mean of its points' ranges, its true range the mean of where
//! the same rays meet the described surface. The mean of an affine `f` is `f` of the
//! mean, so a degree-1 fit of these pairs is exact for a scale-and-offset error.
//! The fitted surface's own range (a sphere's `|c| - r`, where the ray through the face's
//! centroid crosses the plane) is kept as a cross-check (`surface_range_ratio`): on a
//! small sphere far away the free-radius fit shrinks in the noise (r 0.12 instead of 0.13
//! m at 3 m with the O3D303's 1.3 cm noise, its near side then 0.15 % short), which the
//! per-ray mean does not.

use super::targets::{Shape, Target};
use crate::camera::rng::SplitMix64;
use crate::segment::{fit_plane, AxisConstraint, RansacParams};
use nalgebra::{Matrix3, Matrix4, Vector3, Vector4};

/// How targets are found and fitted.
///
/// | field | default | raise it when | lower it when |
/// |---|---|---|---|
/// | `footprint` | 0.95 | the description is exact (1: the whole visible target) | the description is imprecise |
/// | `max_range_error` | 0.3 | the bias may exceed 30 % | a wall stands close behind |
/// | `threshold_m` | 0.02 | the sensor is noisier (about 3 sigma) | |
/// | `iterations` | 500 | | time matters |
/// | `min_points` | 30 | | far targets are missed |
/// | `normal_tolerance_deg` | 20 | a cube is turned more than described | |
/// | `fit_radius` | true | | the sphere is seen on few pixels |
#[derive(Debug, Clone, PartialEq)]
pub struct DetectParams {
    pub footprint: f64,
    pub max_range_error: f64,
    pub threshold_m: f64,
    pub iterations: usize,
    pub min_points: usize,
    pub normal_tolerance_deg: f64,
    pub fit_radius: bool,
    pub seed: u64,
}

impl Default for DetectParams {
    fn default() -> Self {
        DetectParams {
            footprint: 0.95,
            max_range_error: 0.3,
            threshold_m: 0.02,
            iterations: 500,
            min_points: 30,
            normal_tolerance_deg: 20.0,
            fit_radius: true,
            seed: 0,
        }
    }
}

/// One target measured in one frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    /// Mean measured range of the target's points, m.
    pub measured_range_m: f64,
    /// Mean true range along the same points' rays (where each meets the described
    /// surface), m.
    pub true_range_m: f64,
    /// Points the ranges are averaged over (within 3 thresholds of the fitted surface).
    pub points: usize,
    /// Points in the target's footprint and range window.
    pub candidates: usize,
    /// Points the final fit used (within the threshold).
    pub inliers: usize,
    /// RMS distance of the inliers to the fitted surface, m.
    pub fit_rms_m: f64,
    /// The fitted surface's own range over the described one's, along the ray through
    /// the fitted centre (sphere: `|c| - r`; face: the plane's crossing): a geometric
    /// cross-check of `measured_range_m / true_range_m`.
    pub surface_range_ratio: f64,
    /// The fitted sphere's radius (spheres only), m.
    pub fitted_radius_m: Option<f64>,
}

/// Finds `target` among `points` (one frame, optical frame, finite or NaN). `Err` says
/// why the target was not found.
pub fn measure(
    points: &[[f32; 3]],
    target: &Target,
    params: &DetectParams,
) -> Result<Measurement, String> {
    let mut candidates: Vec<Vector3<f64>> = Vec::new();
    let mut in_footprint = 0usize;
    for p in points {
        let v = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        let r = v.norm();
        if !(r > 0.0 && r.is_finite()) {
            continue;
        }
        let u = v / r;
        let Some(t) = target.range_along(&u, params.footprint) else {
            continue;
        };
        in_footprint += 1;
        if (r - t).abs() <= params.max_range_error * t {
            candidates.push(v);
        }
    }
    if candidates.len() < params.min_points {
        return Err(format!(
            "{} points in its footprint, {} of them within {:.0} % of its range (need {})",
            in_footprint,
            candidates.len(),
            100.0 * params.max_range_error,
            params.min_points
        ));
    }
    match &target.shape {
        Shape::Sphere { radius_m, .. } => measure_sphere(&candidates, target, *radius_m, params),
        Shape::Cube { .. } => measure_face(&candidates, target, params),
    }
}

fn measure_sphere(
    pts: &[Vector3<f64>],
    target: &Target,
    radius_m: f64,
    params: &DetectParams,
) -> Result<Measurement, String> {
    let thr = params.threshold_m;
    let count = |c: &Vector3<f64>, r: f64| {
        pts.iter()
            .filter(|p| ((*p - c).norm() - r).abs() < thr)
            .count()
    };
    let mut rng = SplitMix64::new(params.seed ^ 0x5fe1_e000_cafe_0001);
    let n = pts.len();
    let mut best: Option<(Vector3<f64>, f64, usize)> = None;
    for _ in 0..params.iterations {
        let mut idx = [0usize; 4];
        for i in &mut idx {
            *i = (rng.next_u64() % n as u64) as usize;
        }
        let Some((c, r)) = sphere_through(&idx.map(|i| pts[i])) else {
            continue;
        };
        if !(r > 0.5 * radius_m && r < 1.5 * radius_m) {
            continue;
        }
        let inliers = count(&c, r);
        if best.is_none_or(|(_, _, b)| inliers > b) {
            best = Some((c, r, inliers));
        }
    }
    let Some((mut c, mut r, _)) = best else {
        return Err(format!(
            "no sphere of radius {:.3}-{:.3} m fits its {n} points",
            0.5 * radius_m,
            1.5 * radius_m
        ));
    };
    let mut inliers: Vec<Vector3<f64>> = Vec::new();
    for _ in 0..3 {
        inliers = pts
            .iter()
            .filter(|p| ((*p - c).norm() - r).abs() < thr)
            .copied()
            .collect();
        if inliers.len() < params.min_points {
            break;
        }
        let fixed = (!params.fit_radius).then_some(radius_m);
        let Some((c2, r2)) = refine_sphere(&inliers, c, r, fixed) else {
            return Err("the sphere fit did not converge".into());
        };
        c = c2;
        r = r2;
    }
    if inliers.len() < params.min_points {
        return Err(format!(
            "only {} points on the fitted sphere (need {})",
            inliers.len(),
            params.min_points
        ));
    }
    let rms = (inliers
        .iter()
        .map(|p| ((p - c).norm() - r).powi(2))
        .sum::<f64>()
        / inliers.len() as f64)
        .sqrt();
    let u = c.normalize();
    let apex_true = target.range_along(&u, 1.0).ok_or_else(|| {
        format!(
            "the fitted sphere's centre direction [{:.3}, {:.3}, {:.3}] misses the described sphere: is its center_m right?",
            u.x, u.y, u.z
        )
    })?;
    let (measured_range_m, true_range_m, used) = along_rays(pts, target, |p| {
        ((p - c).norm() - r).abs() < RANGE_WINDOW * thr
    });
    Ok(Measurement {
        measured_range_m,
        true_range_m,
        points: used,
        candidates: n,
        inliers: inliers.len(),
        fit_rms_m: rms,
        surface_range_ratio: (c.norm() - r) / apex_true,
        fitted_radius_m: Some(r),
    })
}

/// How far from the fitted surface, in `threshold_m`s, a point still counts for the
/// range comparison: wide, so that the noise is not cut where the fit is slightly off.
const RANGE_WINDOW: f64 = 3.0;

/// Mean measured and mean true range over the points `keep` accepts, each compared
/// along its own ray, and their number.
fn along_rays(
    pts: &[Vector3<f64>],
    target: &Target,
    keep: impl Fn(&Vector3<f64>) -> bool,
) -> (f64, f64, usize) {
    let (mut sum_m, mut sum_t, mut n) = (0.0, 0.0, 0usize);
    for p in pts.iter().filter(|p| keep(p)) {
        let r = p.norm();
        if let Some(t) = target.range_along(&(p / r), 1.0) {
            sum_m += r;
            sum_t += t;
            n += 1;
        }
    }
    (sum_m / n as f64, sum_t / n as f64, n)
}

/// The sphere through four points, `None` when they are (nearly) coplanar.
fn sphere_through(p: &[Vector3<f64>; 4]) -> Option<(Vector3<f64>, f64)> {
    // With q_i = p_i - p_0 and c' = c - p_0: 2 q_i . c' = |q_i|^2.
    let q = [p[1] - p[0], p[2] - p[0], p[3] - p[0]];
    let a = Matrix3::from_rows(&[
        (q[0] * 2.0).transpose(),
        (q[1] * 2.0).transpose(),
        (q[2] * 2.0).transpose(),
    ]);
    let scale = q.iter().map(|v| v.norm()).fold(0.0, f64::max);
    if a.determinant().abs() < 1e-9 * scale.powi(3).max(1e-30) {
        return None;
    }
    let b = Vector3::new(
        q[0].norm_squared(),
        q[1].norm_squared(),
        q[2].norm_squared(),
    );
    let c = a.lu().solve(&b)?;
    Some((c + p[0], c.norm()))
}

/// Gauss-Newton over `sum (|p - c| - r)^2` from `(c, r)`; with `fixed_radius` only the
/// centre moves.
fn refine_sphere(
    pts: &[Vector3<f64>],
    mut c: Vector3<f64>,
    mut r: f64,
    fixed_radius: Option<f64>,
) -> Option<(Vector3<f64>, f64)> {
    if let Some(f) = fixed_radius {
        r = f;
    }
    for _ in 0..20 {
        let mut jtj = Matrix4::<f64>::zeros();
        let mut jtr = Vector4::<f64>::zeros();
        for p in pts {
            let d = p - c;
            let dist = d.norm();
            if dist == 0.0 {
                continue;
            }
            let g = -d / dist;
            let j = Vector4::new(g.x, g.y, g.z, -1.0);
            let res = dist - r;
            jtj += j * j.transpose();
            jtr += j * res;
        }
        let step = if fixed_radius.is_some() {
            let a = jtj.fixed_view::<3, 3>(0, 0).into_owned();
            let s = a.lu().solve(&(-jtr.fixed_rows::<3>(0).into_owned()))?;
            Vector4::new(s.x, s.y, s.z, 0.0)
        } else {
            jtj.lu().solve(&(-jtr))?
        };
        if !step.iter().all(|v| v.is_finite()) {
            return None;
        }
        c += step.fixed_rows::<3>(0);
        r += step.w;
        if step.norm() < 1e-10 {
            break;
        }
    }
    (r > 0.0 && c.iter().all(|v| v.is_finite())).then_some((c, r))
}

fn measure_face(
    pts: &[Vector3<f64>],
    target: &Target,
    params: &DetectParams,
) -> Result<Measurement, String> {
    let face = target
        .front_face()
        .ok_or_else(|| "not a cube".to_string())?;
    let f32pts: Vec<[f32; 3]> = pts
        .iter()
        .map(|p| [p.x as f32, p.y as f32, p.z as f32])
        .collect();
    let ransac = RansacParams {
        distance_threshold_m: params.threshold_m,
        max_iterations: params.iterations,
        constraint: AxisConstraint::Along {
            axis: [face.normal.x, face.normal.y, face.normal.z],
            eps_rad: params.normal_tolerance_deg.to_radians(),
        },
        seed: params.seed,
        ..RansacParams::default()
    };
    let fit = fit_plane(&f32pts, &ransac).ok_or_else(|| {
        format!(
            "no plane within {} degrees of its front face's normal among its {} points",
            params.normal_tolerance_deg,
            pts.len()
        )
    })?;
    if fit.inliers.len() < params.min_points {
        return Err(format!(
            "only {} points on its front face's plane (need {})",
            fit.inliers.len(),
            params.min_points
        ));
    }
    let [a, b, c, d] = fit.coefficients;
    let n = Vector3::new(a, b, c);
    let centroid =
        fit.inliers.iter().map(|&i| pts[i]).sum::<Vector3<f64>>() / fit.inliers.len() as f64;
    let u = centroid.normalize();
    let surface_range_m = -d / n.dot(&u);
    let rms = (fit
        .inliers
        .iter()
        .map(|&i| (n.dot(&pts[i]) + d).powi(2))
        .sum::<f64>()
        / fit.inliers.len() as f64)
        .sqrt();
    let surface_true_m = face.hit(&u, 1.0).ok_or_else(|| {
        "the fitted face's centre direction misses the described front face: is its center_m right?"
            .to_string()
    })?;
    if !(surface_range_m > 0.0 && surface_range_m.is_finite()) {
        return Err(format!(
            "the fitted plane is not in front of the camera along the face's direction ({surface_range_m} m)"
        ));
    }
    let window = RANGE_WINDOW * params.threshold_m;
    let (measured_range_m, true_range_m, used) =
        along_rays(pts, target, |p| (n.dot(p) + d).abs() < window);
    Ok(Measurement {
        measured_range_m,
        true_range_m,
        points: used,
        candidates: pts.len(),
        inliers: fit.inliers.len(),
        fit_rms_m: rms,
        surface_range_ratio: surface_range_m / surface_true_m,
        fitted_radius_m: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::targets::Targets;

    /// Points of a sphere's near cap and of a square face, seen through a grid of rays
    /// from the origin, ranges multiplied by `scale`, plus noise and stray points.
    fn scene(scale: f64, noise_m: f64) -> (Vec<[f32; 3]>, Targets) {
        let targets = Targets::parse(
            "format: livestock_perception/calibration_targets
version: 1
targets:
  - {name: s, kind: sphere, center_m: [-0.3, 0.0, 2.15], radius_m: 0.15}
  - {name: c, kind: cube, center_m: [0.4, 0.0, 2.65], side_m: 0.3}
",
        )
        .expect("valid");
        let mut rng = SplitMix64::new(5);
        let mut pts = Vec::new();
        for i in 0..200 {
            for j in 0..150 {
                let u = Vector3::new(-0.5 + i as f64 * 0.005, -0.375 + j as f64 * 0.005, 1.0)
                    .normalize();
                let t = targets
                    .targets
                    .iter()
                    .filter_map(|t| t.range_along(&u, 1.0))
                    .fold(f64::INFINITY, f64::min);
                let t = if t.is_finite() { t } else { 4.0 / u.z };
                let r = if rng.next_f64() < 0.01 {
                    0.5 + 4.0 * rng.next_f64()
                } else {
                    scale * t + noise_m * rng.gaussian()
                };
                let p = u * r;
                pts.push([p.x as f32, p.y as f32, p.z as f32]);
            }
        }
        (pts, targets)
    }

    #[test]
    fn scaled_targets_are_measured_at_the_scaled_range() {
        let (pts, targets) = scene(0.87, 0.002);
        for t in &targets.targets {
            let m = measure(&pts, t, &DetectParams::default()).expect("found");
            let ratio = m.measured_range_m / m.true_range_m;
            assert!((ratio - 0.87).abs() < 0.002, "{}: {ratio} {m:?}", t.name);
            if let Some(r) = m.fitted_radius_m {
                assert!((r / 0.15 - 0.87).abs() < 0.03, "radius {r}");
            }
            assert!(m.inliers >= 100, "{m:?}");
        }
    }

    #[test]
    fn exact_points_give_exact_ranges() {
        let (pts, targets) = scene(1.0, 0.0);
        for t in &targets.targets {
            let m = measure(&pts, t, &DetectParams::default()).expect("found");
            // Exact but for the 1 % stray points, one of which may land within the
            // range window.
            assert!(
                (m.surface_range_ratio - 1.0).abs() < 2e-5,
                "{}: {m:?}",
                t.name
            );
            assert!(
                (m.measured_range_m - m.true_range_m).abs() < 1e-4,
                "{}: {m:?}",
                t.name
            );
        }
        // A fixed radius gives the same on an exact sphere.
        let fixed = DetectParams {
            fit_radius: false,
            ..DetectParams::default()
        };
        let m = measure(&pts, &targets.targets[0], &fixed).expect("found");
        assert!((m.surface_range_ratio - 1.0).abs() < 2e-5, "{m:?}");
    }

    #[test]
    fn a_missing_target_says_why() {
        let (pts, targets) = scene(1.0, 0.0);
        let mut far = targets.targets[0].clone();
        far.shape = Shape::Sphere {
            center: Vector3::new(2.0, 0.0, 2.0),
            radius_m: 0.15,
        };
        let e = measure(&pts, &far, &DetectParams::default()).expect_err("outside the view");
        assert!(e.contains("0 points in its footprint"), "{e}");
        let e = measure(&[], &targets.targets[1], &DetectParams::default()).expect_err("empty");
        assert!(e.contains("need 30"), "{e}");
    }

    #[test]
    fn four_points_make_one_sphere() {
        let c = Vector3::new(0.1, -0.2, 2.0);
        let p = [
            c + Vector3::new(0.3, 0.0, 0.0),
            c + Vector3::new(0.0, 0.3, 0.0),
            c + Vector3::new(0.0, 0.0, -0.3),
            c + Vector3::new(-0.3 * 0.6, 0.0, -0.3 * 0.8),
        ];
        let (fc, r) = sphere_through(&p).expect("not coplanar");
        assert!((fc - c).norm() < 1e-12 && (r - 0.3).abs() < 1e-12);
        let flat = [p[0], p[1], (p[0] + p[1]) * 0.5, p[0] * 2.0 - p[1]];
        assert!(sphere_through(&flat).is_none());
    }
}
