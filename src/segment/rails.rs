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
//! [`find_posts`] then takes out the posts the rails end at: vertical bars from the
//! floor up, which in an animal's cluster read as a leg (a lowered head touches the
//! crush's front post), found about the vertical through each rail's end where they
//! stand free.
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

/// A post is looked for about the vertical through each end of a rail, within this
/// horizontal distance (metres) of it: a rail's linear points stop short of the post it
/// ends at (their balls there hold the post's surface), and its end lies within a post's
/// radius of the post's axis.
pub const POST_SEARCH_M: f64 = 0.12;
/// Points within this horizontal distance (metres) of a post's axis are the post's (a
/// crush's posts are 5 cm pipes).
pub const POST_RADIUS_M: f64 = 0.08;
/// A post is judged in height slices this thick (metres): a slice is the post's where
/// it stands free, the ring from [`POST_RADIUS_M`] to twice that about the axis holding
/// at most [`RAIL_MAX_RING`] points per point within it (where a head or a flank
/// touches the post, the slice stays: the animal is not cut).
pub const POST_SLICE_M: f64 = 0.1;
/// Fewest free slices of a post.
pub const POST_MIN_SLICES: usize = 3;

/// A post found: the vertical through `foot` (on its axis, the input frame), and the
/// height ranges (along up, from `foot`) where it stands free and its points were taken.
#[derive(Debug, Clone, PartialEq)]
pub struct Post {
    pub foot: [f64; 3],
    pub free: Vec<[f64; 2]>,
    pub points: usize,
}

/// The posts the `rails` end at (a crush's or a gate's frame) among `points` (those
/// left after the rails), `up` the ground's unit normal, and which points are theirs.
/// A post is looked for at every rail end, so one that several rails end at is listed
/// once for each (each search, from a slightly different end, takes the free slices it
/// finds: a post searched once per panel kept more of its points in the animal's
/// cluster on the crush rig, the calf and ram of `a_crush_post_is_not_taken_for_the_front_legs`
/// moving by up to 0.6 points of chest width and 9.7 of rump width).
///
/// A rail's post is a vertical bar at its end: as tall as the panel, as thin as a pipe,
/// and like a leg (a column of points from the floor up), so that once in an animal's
/// cluster it is read as one, and the animal's ends from it. No leg stands at the end
/// of a rail: the rails run past the animal, or end behind it where it hides them, a
/// panel's clearance or more from its legs. About the vertical through each rail end,
/// the points within [`POST_SEARCH_M`] give the axis (their horizontal centroid); the
/// points within [`POST_RADIUS_M`] of it, in the [`POST_SLICE_M`] slices where it stands
/// free, are the post's, when at least [`POST_MIN_SLICES`] slices are.
pub fn find_posts(points: &[[f32; 3]], up: [f64; 3], rails: &[Rail]) -> (Vec<Post>, Vec<bool>) {
    let mut taken = vec![false; points.len()];
    let mut posts = Vec::new();
    let up = Vector3::from(up).normalize();
    let v = |p: &[f32; 3]| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    // The horizontal offset from the vertical through `e`, and the height along it.
    let split = |p: &[f32; 3], e: &Vector3<f64>| {
        let d = v(p) - e;
        let h = up.dot(&d);
        (d - up * h, h)
    };
    for e in rails
        .iter()
        .flat_map(|r| [Vector3::from(r.a), Vector3::from(r.b)])
    {
        let near: Vec<Vector3<f64>> = points
            .iter()
            .map(|p| split(p, &e).0)
            .filter(|o| o.norm() <= POST_SEARCH_M)
            .collect();
        if near.len() < RAIL_NEIGHBOURS {
            continue;
        }
        let foot = e + near.iter().sum::<Vector3<f64>>() / near.len() as f64;
        // Per slice: the points within the post's radius, and the ring's count.
        let mut slices: std::collections::BTreeMap<i64, (Vec<usize>, usize)> =
            std::collections::BTreeMap::new();
        for (i, p) in points.iter().enumerate() {
            let (o, h) = split(p, &foot);
            let r = o.norm();
            if r > 2.0 * POST_RADIUS_M {
                continue;
            }
            let slot = slices.entry((h / POST_SLICE_M).floor() as i64).or_default();
            if r <= POST_RADIUS_M {
                slot.0.push(i);
            } else {
                slot.1 += 1;
            }
        }
        let free: Vec<(i64, &Vec<usize>)> = slices
            .iter()
            .filter(|(_, (inner, ring))| {
                inner.len() >= 2 && *ring as f64 <= RAIL_MAX_RING * inner.len() as f64
            })
            .map(|(k, (inner, _))| (*k, inner))
            .collect();
        if free.len() < POST_MIN_SLICES {
            continue;
        }
        let mut post = Post {
            foot: [foot.x, foot.y, foot.z],
            free: Vec::new(),
            points: 0,
        };
        for (k, inner) in free {
            post.free
                .push([k as f64 * POST_SLICE_M, (k + 1) as f64 * POST_SLICE_M]);
            for &i in inner {
                post.points += usize::from(!taken[i]);
                taken[i] = true;
            }
        }
        posts.push(post);
    }
    (posts, taken)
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

    /// The visible half of a vertical pipe of radius 5 cm at `(x, y)`, seen from -y,
    /// from the floor to `top`, on a 1.5 cm grid.
    fn post(pts: &mut Vec<[f32; 3]>, x: f64, y: f64, top: f64) {
        let mut z = 0.02;
        while z <= top {
            for k in 0..7 {
                let a = std::f64::consts::PI * (0.1 + 0.8 * f64::from(k) / 6.0);
                pts.push([
                    (x + 0.05 * a.cos()) as f32,
                    (y - 0.05 * a.sin()) as f32,
                    z as f32,
                ]);
            }
            z += 0.015;
        }
    }

    #[test]
    fn the_posts_the_rails_end_at_are_found_and_the_legs_are_kept() {
        let mut pts = Vec::new();
        trunk(&mut pts);
        let animal = pts.len();
        // A crush panel in front of the trunk: posts at both ends, rails between.
        for x in [-1.1, 1.1] {
            post(&mut pts, x, -0.4, 1.25);
        }
        for z in [0.4, 0.8, 1.2] {
            pipe(&mut pts, -1.1, 1.1, -0.4, z);
        }
        let up = [0.0, 0.0, 1.0];
        let rails = find_rails(&pts, up, 1.0, 0.05).expect("clusters");
        assert_eq!(rails.len(), 3, "{rails:?}");
        let on = on_rails(&pts, &rails);
        let rest: Vec<usize> = (0..pts.len()).filter(|&i| !on[i]).collect();
        let sub: Vec<[f32; 3]> = rest.iter().map(|&i| pts[i]).collect();
        let (posts, taken) = find_posts(&sub, up, &rails);
        // Both posts (each found from the three rails' ends).
        let mut feet: Vec<f64> = posts.iter().map(|p| p.foot[0]).collect();
        feet.sort_by(f64::total_cmp);
        feet.dedup_by(|a, b| (*a - *b).abs() < 0.05);
        assert_eq!(feet.len(), 2, "{posts:?}");
        for f in &feet {
            assert!((f.abs() - 1.1).abs() < 0.05, "{posts:?}");
        }
        // Every post point left after the rails goes, and no trunk or leg point.
        for (&i, t) in rest.iter().zip(&taken) {
            assert_eq!(*t, i >= animal, "point {i} {:?}", pts[i]);
        }
        // No rails, no posts; a trunk alone has none.
        assert!(find_posts(&sub, up, &[]).0.is_empty());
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
