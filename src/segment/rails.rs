//! Rails: long, thin, horizontal bars (a crush's side rails, a gate's) taken out before
//! the clusters are formed. A rail between an animal and the camera comes within the
//! cluster tolerance of it (flying pixels bridge the gap, a leg comes close, a squeeze
//! chute touches it), and once in the animal's cluster it is read as its flank or its
//! withers. No part of an animal is a bar that long and that thin.
//!
//! [`find_rails`] works on the points off the ground:
//! 1. each point's neighbours within [`RAIL_NEIGHBOURHOOD_M`] give its local shape: a
//!    point on a bar has them along a line (linearity at least [`RAIL_LINEARITY`]), a
//!    point on a trunk, a leg's side or a wall has them on a surface;
//! 2. the linear points whose line lies within [`RAIL_MAX_TILT_DEG`] of horizontal are
//!    grouped (Euclidean, the cluster tolerance);
//! 3. a group is a rail when it runs at least `min_length_m` along its principal axis,
//!    within [`RAIL_MAX_TILT_DEG`] of horizontal, and is at most [`RAIL_MAX_SPREAD_M`]
//!    thick (the standard deviation across the axis);
//! 4. and stands free: the ring from [`RAIL_RADIUS_M`] to twice that about its axis
//!    holds at most [`RAIL_MAX_RING`] points per point within it (the edge of a
//!    surface, such as the top of a back seen from the side, has the surface beside it);
//! 5. every point within [`RAIL_RADIUS_M`] of a rail's axis, between its ends, goes
//!    with it (the rail's whole surface, and a flying pixel at its edge).
//!
//! Off unless `min_length_m` is above zero (the segmenter's `rails.min_length`): the
//! default partition stays PCL's.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

use super::{euclidean_clusters, ClusterParams};
use crate::spatial::PointTree;

/// The neighbours within this distance (metres) give a point's local shape: on a bar
/// of a few centimetres seen at the filter's 3 cm voxels, a ball this size holds a run
/// of it three times as long as wide.
pub const RAIL_NEIGHBOURHOOD_M: f64 = 0.1;
/// Fewest points, and fewest neighbours, of a linear point and of a rail's group.
pub const RAIL_NEIGHBOURS: usize = 6;
/// Least linearity of a linear point's neighbours (`(l1 - l2) / l1` of their
/// covariance's two largest eigenvalues): a half pipe 7 cm across in a 0.1 m ball is
/// about 0.75, a surface patch near 0.
pub const RAIL_LINEARITY: f64 = 0.6;
/// Largest tilt from horizontal of a rail (and of a linear point's line), degrees.
pub const RAIL_MAX_TILT_DEG: f64 = 15.0;
/// Largest spread (standard deviation, metres) of a rail's linear points across its axis.
pub const RAIL_MAX_SPREAD_M: f64 = 0.04;
/// Points within this distance (metres) of a rail's axis, between its ends, are the
/// rail's.
pub const RAIL_RADIUS_M: f64 = 0.07;
/// A rail stands free: at most this many points per point of the rail lie in the ring
/// from [`RAIL_RADIUS_M`] to twice that about its axis.
pub const RAIL_MAX_RING: f64 = 0.25;

/// A rail found: its axis from `a` to `b` (the input frame), and how many of the
/// points it was found among lie on it.
#[derive(Debug, Clone, PartialEq)]
pub struct Rail {
    pub a: [f64; 3],
    pub b: [f64; 3],
    pub points: usize,
}

/// Mean and covariance of some points.
fn moments(points: &[Vector3<f64>]) -> (Vector3<f64>, Matrix3<f64>) {
    let n = points.len().max(1) as f64;
    let mean = points.iter().sum::<Vector3<f64>>() / n;
    let cov = points
        .iter()
        .map(|p| (p - mean) * (p - mean).transpose())
        .sum::<Matrix3<f64>>()
        / n;
    (mean, cov)
}

/// The unit principal axis of a covariance and its linearity `(l1 - l2) / l1` (`l1`,
/// `l2` the two largest eigenvalues): 1 for points on a line, 0 on a round patch.
fn principal(cov: Matrix3<f64>) -> (Vector3<f64>, f64) {
    let eig = SymmetricEigen::new(cov);
    let mut order = [0, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let (l1, l2) = (eig.eigenvalues[order[0]], eig.eigenvalues[order[1]]);
    let linearity = if l1 > 0.0 { (l1 - l2) / l1 } else { 0.0 };
    (eig.eigenvectors.column(order[0]).into_owned(), linearity)
}

/// The rails among `points` (see the module docs), `up` the ground's unit normal;
/// `tolerance_m` groups the linear points. Empty when `min_length_m` is not above zero.
pub fn find_rails(
    points: &[[f32; 3]],
    up: [f64; 3],
    min_length_m: f64,
    tolerance_m: f64,
) -> Result<Vec<Rail>, super::ClusterError> {
    if min_length_m.is_nan() || min_length_m <= 0.0 || points.len() < RAIL_NEIGHBOURS {
        return Ok(Vec::new());
    }
    let up = Vector3::from(up).normalize();
    let level = RAIL_MAX_TILT_DEG.to_radians().sin();
    let v = |p: &[f32; 3]| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let tree = PointTree::new(points);
    let linear: Vec<usize> = (0..points.len())
        .filter(|&i| {
            let near: Vec<Vector3<f64>> = tree
                .within_radius(&points[i], RAIL_NEIGHBOURHOOD_M as f32)
                .iter()
                .map(|&(j, _)| v(&points[j]))
                .collect();
            if near.len() < RAIL_NEIGHBOURS {
                return false;
            }
            let (axis, linearity) = principal(moments(&near).1);
            linearity >= RAIL_LINEARITY && axis.dot(&up).abs() <= level
        })
        .collect();
    let sub: Vec<[f32; 3]> = linear.iter().map(|&i| points[i]).collect();
    let groups = euclidean_clusters(
        &sub,
        &ClusterParams {
            tolerance_m,
            min_size: RAIL_NEIGHBOURS,
            max_size: usize::MAX,
        },
    )?;
    let mut rails = Vec::new();
    for g in groups.clusters {
        let pts: Vec<Vector3<f64>> = g.iter().map(|&i| v(&sub[i])).collect();
        let (mean, cov) = moments(&pts);
        let (axis, _) = principal(cov);
        if axis.dot(&up).abs() > level {
            continue;
        }
        let along: Vec<f64> = pts.iter().map(|p| (p - mean).dot(&axis)).collect();
        let lo = along.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = along.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let across = (pts
            .iter()
            .zip(&along)
            .map(|(p, t)| (p - mean - axis * *t).norm_squared())
            .sum::<f64>()
            / pts.len() as f64)
            .sqrt();
        if hi - lo < min_length_m || across > RAIL_MAX_SPREAD_M {
            continue;
        }
        // The ends' points: the balls about them are half empty and less linear.
        let (a, b) = (
            mean + axis * (lo - RAIL_RADIUS_M),
            mean + axis * (hi + RAIL_RADIUS_M),
        );
        let mut rail = Rail {
            a: [a.x, a.y, a.z],
            b: [b.x, b.y, b.z],
            points: 0,
        };
        // A bar stands free: the edge of a surface (the top of a back seen from the
        // side) has the surface going on beside it.
        let (inner, ring) =
            points
                .iter()
                .fold((0usize, 0usize), |(n, r), p| match rail.distance(p) {
                    Some(d) if d <= RAIL_RADIUS_M => (n + 1, r),
                    Some(d) if d <= 2.0 * RAIL_RADIUS_M => (n, r + 1),
                    _ => (n, r),
                });
        if (ring as f64) <= RAIL_MAX_RING * inner as f64 {
            rail.points = inner;
            rails.push(rail);
        }
    }
    Ok(rails)
}

impl Rail {
    /// A point's distance from the axis when it lies between the ends (its foot on the
    /// axis segment), else `None`.
    pub fn distance(&self, p: &[f32; 3]) -> Option<f64> {
        let a = Vector3::from(self.a);
        let d = Vector3::from(self.b) - a;
        let len2 = d.norm_squared();
        let q = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])) - a;
        let t = q.dot(&d) / len2;
        (len2 > 0.0 && (0.0..=1.0).contains(&t)).then(|| (q - d * t).norm())
    }
}

/// Which of `points` lie on one of `rails` (within [`RAIL_RADIUS_M`] of its axis,
/// between its ends).
pub fn on_rails(points: &[[f32; 3]], rails: &[Rail]) -> Vec<bool> {
    points
        .iter()
        .map(|p| {
            rails
                .iter()
                .any(|r| r.distance(p).is_some_and(|d| d <= RAIL_RADIUS_M))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The visible half of a horizontal pipe of radius 3.5 cm along x at height `z`,
    /// seen from -y, from x = `x0` to `x1`, on a 1.5 cm grid.
    fn pipe(pts: &mut Vec<[f32; 3]>, x0: f64, x1: f64, y: f64, z: f64) {
        let mut x = x0;
        while x <= x1 {
            for k in 0..5 {
                let a = std::f64::consts::PI * (0.1 + 0.8 * f64::from(k) / 4.0);
                pts.push([
                    x as f32,
                    (y - 0.035 * a.sin()) as f32,
                    (z + 0.035 * a.cos()) as f32,
                ]);
            }
            x += 0.015;
        }
    }

    /// The near half of an elliptic trunk (half width 0.25, half height 0.35) from
    /// x = -0.8 to 0.8, centre height 1.0, on a 2 cm grid, and four legs.
    fn trunk(pts: &mut Vec<[f32; 3]>) {
        let mut x = -0.8;
        while x <= 0.8 {
            for k in 0..40 {
                let a = std::f64::consts::PI * f64::from(k) / 39.0;
                pts.push([
                    x as f32,
                    (-0.25 * a.sin()) as f32,
                    (1.0 + 0.35 * a.cos()) as f32,
                ]);
            }
            x += 0.02;
        }
        for lx in [-0.6, 0.6] {
            let mut z = 0.0;
            while z <= 0.7 {
                for k in 0..6 {
                    let a = std::f64::consts::PI * f64::from(k) / 5.0;
                    pts.push([
                        (lx + 0.05 * a.cos()) as f32,
                        (-0.15 - 0.05 * a.sin()) as f32,
                        z as f32,
                    ]);
                }
                z += 0.02;
            }
        }
    }

    #[test]
    fn rails_in_front_of_a_trunk_are_found_and_the_trunk_is_kept() {
        let mut pts = Vec::new();
        trunk(&mut pts);
        let animal = pts.len();
        for z in [0.4, 0.8, 1.2] {
            pipe(&mut pts, -1.1, 1.1, -0.4, z);
        }
        let rails = find_rails(&pts, [0.0, 0.0, 1.0], 1.0, 0.05).expect("clusters");
        assert_eq!(rails.len(), 3, "{rails:?}");
        for r in &rails {
            assert!((r.a[2] - r.b[2]).abs() < 0.02, "{r:?}");
            assert!((r.b[0] - r.a[0]).abs() > 2.0, "{r:?}");
        }
        let on = on_rails(&pts, &rails);
        // Every pipe point goes, and no trunk or leg point.
        assert!(on[animal..].iter().all(|o| *o));
        assert_eq!(on[..animal].iter().filter(|o| **o).count(), 0);
    }

    #[test]
    fn off_or_without_bars_nothing_is_a_rail() -> Result<(), super::super::ClusterError> {
        let up = [0.0, 0.0, 1.0];
        let mut pts = Vec::new();
        trunk(&mut pts);
        assert!(find_rails(&pts, up, 1.0, 0.05)?.is_empty());
        pipe(&mut pts, -1.1, 1.1, -0.4, 0.8);
        assert!(find_rails(&pts, up, 0.0, 0.05)?.is_empty());
        // A bar shorter than the least length is no rail.
        assert!(find_rails(&pts, up, 2.5, 0.05)?.is_empty());
        assert!(find_rails(&[], up, 1.0, 0.05)?.is_empty());
        Ok(())
    }
}
