//! The body axis: the long axis of the upper body's footprint on the ground, and which
//! end is the head.
//!
//! The axis is the principal direction (PCA) of the ground projection of the points in
//! the upper half of the animal's height: trunk, neck and head, without the legs, whose
//! columns would pull it towards a diagonal when the feet stand apart. The head end is
//! decided in [`super::landmarks`] once the leg columns are known, because the cues
//! (what overhangs beyond each pair of legs) need them.

use super::MeasureError;
use crate::geometry::quantile;
use nalgebra::{Matrix2, SymmetricEigen, Vector2};

/// The principal frame of a set of ground-projected points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Principal {
    /// Centroid of the projected points.
    pub centre: [f64; 2],
    /// Unit major axis (sign arbitrary).
    pub major: [f64; 2],
    /// Unit minor axis: `major` turned 90 degrees counter-clockwise.
    pub minor: [f64; 2],
    /// Robust extents (2nd to 98th percentile) along the major and minor axes, metres.
    pub length_m: f64,
    pub width_m: f64,
}

/// The principal frame of `xy`; an error when it is not elongated (length at most
/// `min_ratio` times the width) or has fewer than three points.
pub fn principal(xy: &[[f64; 2]], min_ratio: f64) -> Result<Principal, MeasureError> {
    let n = xy.len();
    if n < 3 {
        return Err(MeasureError::NoAxis {
            length_m: 0.0,
            width_m: 0.0,
        });
    }
    let mut c = [0.0; 2];
    for p in xy {
        c[0] += p[0];
        c[1] += p[1];
    }
    c = [c[0] / n as f64, c[1] / n as f64];
    let mut m = Matrix2::zeros();
    for p in xy {
        let d = Vector2::new(p[0] - c[0], p[1] - c[1]);
        m += d * d.transpose();
    }
    let eig = SymmetricEigen::new(m / n as f64);
    let k = if eig.eigenvalues[0] >= eig.eigenvalues[1] {
        0
    } else {
        1
    };
    let major = eig.eigenvectors.column(k).normalize();
    let major = [major[0], major[1]];
    let minor = [-major[1], major[0]];
    let along = |a: [f64; 2]| -> f64 {
        let mut v: Vec<f64> = xy
            .iter()
            .map(|p| (p[0] - c[0]) * a[0] + (p[1] - c[1]) * a[1])
            .collect();
        let hi = quantile(&mut v, 0.98);
        let lo = quantile(&mut v, 0.02);
        hi - lo
    };
    let (length_m, width_m) = (along(major), along(minor));
    if length_m.partial_cmp(&(min_ratio * width_m)) != Some(std::cmp::Ordering::Greater) {
        return Err(MeasureError::NoAxis { length_m, width_m });
    }
    Ok(Principal {
        centre: c,
        major,
        minor,
        length_m,
        width_m,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_major_axis_of_a_rotated_rectangle() {
        let a = 30f64.to_radians();
        let (s, c) = a.sin_cos();
        let mut pts = Vec::new();
        for i in 0..200 {
            for j in 0..40 {
                let (u, v) = (i as f64 * 0.01 - 1.0, j as f64 * 0.01 - 0.2);
                pts.push([1.0 + c * u - s * v, 2.0 + s * u + c * v]);
            }
        }
        let p = principal(&pts, 1.5).expect("elongated");
        assert!((p.major[0].abs() - c).abs() < 1e-9 && (p.major[1].abs() - s).abs() < 1e-9);
        assert!((p.length_m - 1.92).abs() < 0.03, "{}", p.length_m);
        assert!((p.centre[0] - 1.0 + c * 0.005 - s * 0.005).abs() < 0.01);
        // A square is not an animal.
        let sq: Vec<[f64; 2]> = (0..400)
            .map(|k| [(k % 20) as f64 * 0.01, (k / 20) as f64 * 0.01])
            .collect();
        assert!(matches!(
            principal(&sq, 1.3),
            Err(MeasureError::NoAxis { .. })
        ));
    }
}
