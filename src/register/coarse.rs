//! A coarse initial guess from the clouds' centroids and principal axes.

use super::{IcpParams, RegisterError, Target};
use crate::normals;
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

/// Source points scored per candidate (evenly strided).
const SCORE_POINTS: usize = 1000;

/// A right-handed frame of the principal axes (largest spread first) and the centroid.
fn principal_frame(points: &[[f32; 3]]) -> Option<(Matrix3<f64>, Vector3<f64>)> {
    let indices: Vec<usize> = (0..points.len()).collect();
    let plane = normals::fit_plane(points, &indices)?;
    let e = |i: usize| {
        let v = plane.eigenvectors[i];
        Vector3::new(v[0], v[1], v[2])
    };
    let (x, y) = (e(2), e(1));
    let z = x.cross(&y);
    let c = plane.centroid;
    Some((
        Matrix3::from_columns(&[x, y, z]),
        Vector3::new(c[0], c[1], c[2]),
    ))
}

/// The `target_from_source` that lays the source's centroid on the target's and its
/// principal axes along the target's. Of the four right-handed sign choices of the axes,
/// the one that brings the most source points (a strided sample) within
/// `params.max_correspondence_distance_m` of the target is kept (ties: the smaller mean
/// squared distance). Good enough for ICP to finish when the views cover much the same
/// surface; partial views of different sides can mislead it, as any moment-based guess.
pub fn coarse_guess(
    source: &[[f32; 3]],
    target: &Target,
    params: &IcpParams,
) -> Result<Isometry3<f64>, RegisterError> {
    params.validate()?;
    let finite: Vec<[f32; 3]> = source
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .copied()
        .collect();
    let too_few = |cloud, points| RegisterError::TooFewPoints {
        cloud,
        points,
        needed: 3,
    };
    let (es, cs) = principal_frame(&finite).ok_or(too_few("source", finite.len()))?;
    let (et, ct) =
        principal_frame(target.points()).ok_or(too_few("target", target.points().len()))?;
    let stride = finite.len().div_ceil(SCORE_POINTS).max(1);
    let max_sq = params.max_correspondence_distance_m.powi(2);
    let mut best: Option<(usize, f64, Isometry3<f64>)> = None;
    for (sx, sy) in [(1.0, 1.0), (1.0, -1.0), (-1.0, 1.0), (-1.0, -1.0)] {
        let flip = Matrix3::from_diagonal(&Vector3::new(sx, sy, sx * sy));
        let r = et * flip * es.transpose();
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
        let t = ct - rotation * cs;
        let candidate = Isometry3::from_parts(Translation3::from(t), rotation);
        let (mut inside, mut sum_sq) = (0usize, 0.0);
        for p in finite.iter().step_by(stride) {
            let q = candidate.transform_point(&Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            if let Some((_, d_sq)) = target
                .tree()
                .nearest_one(&[q.x as f32, q.y as f32, q.z as f32])
            {
                let d_sq = f64::from(d_sq);
                sum_sq += d_sq;
                if d_sq <= max_sq {
                    inside += 1;
                }
            }
        }
        let better = match &best {
            None => true,
            Some((n, s, _)) => inside > *n || (inside == *n && sum_sq < *s),
        };
        if better {
            best = Some((inside, sum_sq, candidate));
        }
    }
    Ok(best.map(|b| b.2).unwrap_or_else(Isometry3::identity))
}
