//! Moving least squares smoothing (Alexa et al., as PCL's `MovingLeastSquares` with no
//! upsampling and its default `SIMPLE` projection): each point is moved onto a
//! polynomial surface fitted to its neighbours, so overlapping views of one surface
//! merge into one layer instead of two.
//!
//! For each finite point `q`:
//! 1. its neighbours within `search_radius_m` (itself included); fewer than 3: the
//!    point is dropped, as PCL drops it;
//! 2. their least-squares plane (centroid `c`, unit normal `n`, [`crate::normals::fit_plane`]),
//!    and `q` projected on it: `m = q - ((q - c) . n) n`;
//! 3. with `polynomial_order` >= 2 and at least `(order + 1)(order + 2) / 2` neighbours,
//!    the height `f(u, v)` of the neighbours over the plane (local axes `u`, `v` at
//!    `m`) is fitted by weighted least squares, weights `exp(-|p - m|^2 / r^2)`; the
//!    output point is `m + f(0, 0) n` and its normal `n - f_u u - f_v v` (normalised);
//! 4. otherwise (order 0 or 1, too few neighbours, a singular fit) the point is `m`
//!    with normal `n`.
//!
//! The curvature is the plane's surface variation `l0 / (l0 + l1 + l2)`. Normals have
//! the arbitrary sign of the plane fit, as PCL's. Checked against `pcl_mls_smoothing`
//! in `tests/mls_pcl.rs`: the same points kept, each within 1e-5 m of PCL's.

use crate::normals::{self, PointNormal};
use crate::spatial::PointTree;
use nalgebra::{Cholesky, DMatrix, DVector, Vector3};
use thiserror::Error;

/// Parameters of the smoothing. PCL's tool has no default radius; 3 cm is the cattle
/// paper's voxel size, so a neighbourhood holds a few cells.
///
/// | parameter | default | effect |
/// |---|---|---|
/// | `search_radius_m` | 0.03 | neighbourhood radius (and Gaussian weight scale), m; larger smooths more |
/// | `polynomial_order` | 2 | 0 or 1: projection on the local plane; 2 and up: on the fitted polynomial |
#[derive(Debug, Clone, PartialEq)]
pub struct MlsParams {
    pub search_radius_m: f64,
    pub polynomial_order: usize,
}

impl Default for MlsParams {
    fn default() -> Self {
        MlsParams {
            search_radius_m: 0.03,
            polynomial_order: 2,
        }
    }
}

/// Highest polynomial order accepted (PCL's own practical range; beyond it the fit is
/// ill-conditioned on any real neighbourhood).
pub const MAX_POLYNOMIAL_ORDER: usize = 5;

/// Why the smoothing could not run.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MlsError {
    /// The radius is not a positive finite length.
    #[error("mls.search_radius must be > 0 m, got {0}")]
    BadRadius(f64),
    /// The polynomial order is beyond [`MAX_POLYNOMIAL_ORDER`].
    #[error("mls.polynomial_order must be at most {MAX_POLYNOMIAL_ORDER}, got {0}")]
    BadOrder(usize),
}

/// The smoothed points, each with its normal and the input point it came from.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Smoothed {
    pub points: Vec<[f32; 3]>,
    pub normals: Vec<PointNormal>,
    /// Index in the input of each output point.
    pub source_indices: Vec<usize>,
}

/// Eigen's `unitOrthogonal` for a unit 3-vector, as PCL's local frame uses it.
fn unit_orthogonal(n: &Vector3<f64>) -> Vector3<f64> {
    let much_smaller = |a: f64, b: f64| a.abs() <= b.abs() * 1e-12;
    if !much_smaller(n.x, n.z) || !much_smaller(n.y, n.z) {
        let inv = 1.0 / (n.x * n.x + n.y * n.y).sqrt();
        Vector3::new(-n.y * inv, n.x * inv, 0.0)
    } else {
        let inv = 1.0 / (n.y * n.y + n.z * n.z).sqrt();
        Vector3::new(0.0, -n.z * inv, n.y * inv)
    }
}

/// Smooths the finite points of `points` (see the module documentation).
pub fn moving_least_squares(points: &[[f32; 3]], params: &MlsParams) -> Result<Smoothed, MlsError> {
    let r = params.search_radius_m;
    if !(r.is_finite() && r > 0.0) {
        return Err(MlsError::BadRadius(r));
    }
    let order = params.polynomial_order;
    if order > MAX_POLYNOMIAL_ORDER {
        return Err(MlsError::BadOrder(order));
    }
    let tree = PointTree::new(points);
    let coefficients = (order + 1) * (order + 2) / 2;
    let sq_radius = r * r;
    let mut out = Smoothed::default();
    let mut indices = Vec::new();
    for (i, p) in points.iter().enumerate() {
        if !p.iter().all(|v| v.is_finite()) {
            continue;
        }
        indices.clear();
        indices.extend(tree.within_radius(p, r as f32).into_iter().map(|(j, _)| j));
        if indices.len() < 3 {
            continue;
        }
        let Some(plane) = normals::fit_plane(points, &indices) else {
            continue;
        };
        let n = Vector3::from(plane.normal);
        let c = Vector3::from(plane.centroid);
        let q = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        let mean = q - (q - c).dot(&n) * n;
        let mut point = mean;
        let mut normal = n;
        if order > 1 && indices.len() >= coefficients {
            let v_axis = unit_orthogonal(&n);
            let u_axis = n.cross(&v_axis);
            let mut pwp = DMatrix::<f64>::zeros(coefficients, coefficients);
            let mut pwf = DVector::<f64>::zeros(coefficients);
            let mut terms = DVector::<f64>::zeros(coefficients);
            for &j in &indices {
                let d = Vector3::new(
                    f64::from(points[j][0]),
                    f64::from(points[j][1]),
                    f64::from(points[j][2]),
                ) - mean;
                let w = (-d.norm_squared() / sq_radius).exp();
                let (u, v, f) = (d.dot(&u_axis), d.dot(&v_axis), d.dot(&n));
                // Terms in PCL's order: u^a v^b, a outer, b inner (1, v, v^2, u, uv, u^2).
                let mut k = 0;
                let mut u_pow = 1.0;
                for a in 0..=order {
                    let mut v_pow = 1.0;
                    for _ in 0..=order - a {
                        terms[k] = u_pow * v_pow;
                        k += 1;
                        v_pow *= v;
                    }
                    u_pow *= u;
                }
                pwp.ger(w, &terms, &terms, 1.0);
                pwf.axpy(w * f, &terms, 1.0);
            }
            if let Some(chol) = Cholesky::new(pwp) {
                let coef = chol.solve(&pwf);
                if coef.iter().all(|v| v.is_finite()) {
                    point = mean + coef[0] * n;
                    // c[1] multiplies v, c[order + 1] multiplies u.
                    normal = (n - coef[order + 1] * u_axis - coef[1] * v_axis).normalize();
                }
            }
        }
        out.points
            .push([point.x as f32, point.y as f32, point.z as f32]);
        out.normals.push(PointNormal {
            normal: [normal.x as f32, normal.y as f32, normal.z as f32],
            curvature: plane.curvature as f32,
        });
        out.source_indices.push(i);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_noisy_sphere_is_pulled_onto_its_surface() {
        // A sphere of radius 0.3 m, 4000 points with +-5 mm radial noise.
        let mut state = 12345u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut points = Vec::new();
        let mut noise_sq = 0.0;
        for _ in 0..4000 {
            let z: f64 = next() * 2.0 - 1.0;
            let a = next() * std::f64::consts::TAU;
            let s = (1.0 - z * z).sqrt();
            let e = (next() - 0.5) * 0.01;
            noise_sq += e * e;
            let rad = 0.3 + e;
            points.push([
                (rad * s * a.cos()) as f32,
                (rad * s * a.sin()) as f32,
                (rad * z) as f32,
            ]);
        }
        points.push([f32::NAN, 0.0, 0.0]);
        points.push([5.0, 5.0, 5.0]); // alone: dropped
        let out = moving_least_squares(
            &points,
            &MlsParams {
                search_radius_m: 0.06,
                polynomial_order: 2,
            },
        )
        .expect("smooths");
        assert_eq!(out.points.len(), 4000);
        let err_sq: f64 = out
            .points
            .iter()
            .map(|p| {
                let r = (p.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>()).sqrt();
                (r - 0.3).powi(2)
            })
            .sum();
        assert!(
            err_sq < 0.2 * noise_sq,
            "rms before {}, after {}",
            (noise_sq / 4000.0).sqrt(),
            (err_sq / 4000.0).sqrt()
        );
        for (p, n) in out.points.iter().zip(&out.normals) {
            let radial = Vector3::new(p[0], p[1], p[2]).normalize();
            let dot = radial.dot(&Vector3::from(n.normal)).abs();
            assert!(dot > 0.99, "normal off the radius: {dot}");
        }
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = moving_least_squares(
            &[],
            &MlsParams {
                search_radius_m: 0.0,
                ..MlsParams::default()
            },
        );
        assert_eq!(e, Err(MlsError::BadRadius(0.0)));
        assert!(moving_least_squares(
            &[],
            &MlsParams {
                polynomial_order: 9,
                ..MlsParams::default()
            }
        )
        .expect_err("order")
        .to_string()
        .contains("polynomial_order"));
        let n = unit_orthogonal(&Vector3::new(0.0, 0.0, 1.0));
        assert!(n.dot(&Vector3::z()).abs() < 1e-12 && (n.norm() - 1.0).abs() < 1e-12);
    }
}
