//! Greedy projection triangulation with the parameters and neighbourhood rules of PCL's
//! `GreedyProjectionTriangulation` (Marton, Rusu and Beetz 2009), built as a local
//! Delaunay triangulation: each point's neighbourhood is projected on its tangent plane
//! and the triangles around the point in the Delaunay triangulation there (its star,
//! found directly as the convex hull of the neighbours inverted about the point, see
//! `delaunay_star`; the same triangles a full triangulation such as spade's gives) are
//! its proposal; the proposals are then stitched into one mesh ([`super::stitch`]).
//!
//! What PCL's parameters mean here, as in PCL:
//! - a point's neighbours are its `max_nearest_neighbors` nearest points, of which only
//!   those within `min(search_radius, mu * d1)` count (`d1` the distance to its nearest
//!   neighbour), so the mesh adapts to the local density;
//! - a neighbour whose normal is more than `max_surface_angle` from the point's normal is
//!   left out (unless `normal_consistency` is false, the normals' sign is ignored, as PCL
//!   does by default), so sheets meeting at a sharp edge do not connect across it;
//! - a triangle edge between two neighbours is at most `search_radius`;
//! - a triangle with an angle below `min_angle` or above `max_angle` is not proposed
//!   (PCL uses the two angles to steer its front; here they are hard limits on the
//!   triangle's 3-D angles).
//!
//! Where PCL grows one front greedily (the order of the points decides what connects, and
//! each front leaves holes where it meets another), the proposals here are independent of
//! the order: a triangle proposed by more of its three corners wins, and the result is
//! deterministic. Exact duplicate points are merged first (the first one is kept).

use super::neighbours::{NeighbourGrid, GUESS_IN_D1};
use super::stitch::{stitch, Candidate};
use super::{v3, Mesh, MeshError};
use crate::camera::shapes::Vec3;

/// PCL's `GreedyProjectionTriangulation` parameters.
///
/// | field | default | PCL setter | tuning |
/// |---|---|---|---|
/// | `search_radius_m` | 0.05 | `setSearchRadius` (no default in PCL) | longest edge: a few times the point spacing |
/// | `mu` | 2.5 | `setMu` (no default in PCL; 2.5 in its tutorial) | 2-3; larger bridges gaps in sparse parts |
/// | `max_nearest_neighbors` | 100 | `setMaximumNearestNeighbors` | caps the work per point |
/// | `max_surface_angle_rad` | 45° | `setMaximumSurfaceAngle` | smaller keeps sharp edges open |
/// | `min_angle_rad` | 10° | `setMinimumAngle` | |
/// | `max_angle_rad` | 120° | `setMaximumAngle` | |
/// | `normal_consistency` | false | `setNormalConsistency` | true only if the normals are oriented |
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GreedyParams {
    pub search_radius_m: f64,
    pub mu: f64,
    pub max_nearest_neighbors: usize,
    pub max_surface_angle_rad: f64,
    pub min_angle_rad: f64,
    pub max_angle_rad: f64,
    pub normal_consistency: bool,
}

impl Default for GreedyParams {
    fn default() -> Self {
        GreedyParams {
            search_radius_m: 0.05,
            mu: 2.5,
            max_nearest_neighbors: 100,
            max_surface_angle_rad: std::f64::consts::FRAC_PI_4,
            min_angle_rad: std::f64::consts::PI / 18.0,
            max_angle_rad: 2.0 * std::f64::consts::PI / 3.0,
            normal_consistency: false,
        }
    }
}

impl GreedyParams {
    /// Checks every field, naming the first bad one.
    pub fn validate(&self) -> Result<(), MeshError> {
        let bad = |name, reason, value| {
            Err(MeshError::BadParameter {
                name,
                reason,
                value,
            })
        };
        if !(self.search_radius_m.is_finite() && self.search_radius_m > 0.0) {
            return bad(
                "greedy.search_radius",
                "must be > 0 m",
                self.search_radius_m,
            );
        }
        if !(self.mu.is_finite() && self.mu > 0.0) {
            return bad("greedy.mu", "must be > 0", self.mu);
        }
        if self.max_nearest_neighbors < 3 {
            return bad(
                "greedy.max_nearest_neighbors",
                "must be >= 3",
                self.max_nearest_neighbors as f64,
            );
        }
        let pi = std::f64::consts::PI;
        if !(self.max_surface_angle_rad > 0.0 && self.max_surface_angle_rad <= pi) {
            return bad(
                "greedy.max_surface_angle",
                "must be in (0, 180] degrees",
                self.max_surface_angle_rad.to_degrees(),
            );
        }
        if !(self.min_angle_rad >= 0.0 && self.min_angle_rad < pi / 3.0) {
            return bad(
                "greedy.min_angle",
                "must be in [0, 60) degrees",
                self.min_angle_rad.to_degrees(),
            );
        }
        if !(self.max_angle_rad > pi / 3.0 && self.max_angle_rad < pi) {
            return bad(
                "greedy.max_angle",
                "must be in (60, 180) degrees",
                self.max_angle_rad.to_degrees(),
            );
        }
        Ok(())
    }
}

/// The usable points: finite, with a finite non-zero normal, exact duplicates merged.
/// Returns their input indices and unit normals.
pub(crate) fn usable_points(
    points: &[[f32; 3]],
    normals: Option<&[[f32; 3]]>,
) -> Result<(Vec<u32>, Vec<Vec3>), MeshError> {
    if let Some(n) = normals {
        if n.len() != points.len() {
            return Err(MeshError::NormalCount {
                points: points.len(),
                normals: n.len(),
            });
        }
    }
    if points.len() > u32::MAX as usize {
        return Err(MeshError::TooManyPoints {
            points: points.len(),
        });
    }
    let mut keep: Vec<(u32, Vec3)> = Vec::with_capacity(points.len());
    for (i, p) in points.iter().enumerate() {
        if !p.iter().all(|c| c.is_finite()) {
            continue;
        }
        let n = match normals {
            Some(n) => {
                let v = v3(n[i]);
                let len = v.norm();
                if !(len.is_finite() && len > 1e-12) {
                    continue;
                }
                v / len
            }
            None => Vec3::z(),
        };
        keep.push((i as u32, n));
    }
    // Exact duplicates: sort by bit pattern (then by index), keep the first of each run.
    let key = |i: u32| {
        let [x, y, z] = points[i as usize].map(|c| u128::from((c + 0.0).to_bits()));
        (x << 96) | (y << 64) | (z << 32) | u128::from(i)
    };
    let mut order: Vec<u128> = keep.iter().map(|(i, _)| key(*i)).collect();
    order.sort_unstable();
    // By input index.
    let mut dup_input = vec![false; points.len()];
    for w in order.windows(2) {
        if w[0] >> 32 == w[1] >> 32 {
            dup_input[(w[1] as u32) as usize] = true;
        }
    }
    let dup: Vec<bool> = keep.iter().map(|(i, _)| dup_input[*i as usize]).collect();
    let (idx, nrm): (Vec<u32>, Vec<Vec3>) = keep
        .into_iter()
        .zip(dup)
        .filter(|(_, d)| !d)
        .map(|(k, _)| k)
        .unzip();
    if idx.len() < 3 {
        return Err(MeshError::TooFewPoints {
            usable: idx.len(),
            total: points.len(),
        });
    }
    Ok((idx, nrm))
}

/// The triangle's three angles, radians.
pub(crate) fn angles(a: &Vec3, b: &Vec3, c: &Vec3) -> [f64; 3] {
    let ang = |p: &Vec3, q: &Vec3, r: &Vec3| {
        let (u, v) = (q - p, r - p);
        let d = u.norm() * v.norm();
        if d > 0.0 {
            (u.dot(&v) / d).clamp(-1.0, 1.0).acos()
        } else {
            0.0
        }
    };
    [ang(a, b, c), ang(b, c, a), ang(c, a, b)]
}

/// The triangle's smallest angle, radians, when its angles are within `[min, max]`
/// (and the smallest is above 0), else None: the same decision as taking both angles'
/// arc cosines (as [`angles`] gives them) and comparing, with one arc cosine, as the
/// angle falls as its cosine rises. `cos_max` is `max.cos()`; a cosine within 1e-9 of
/// it is decided on the angle itself.
fn angle_within(a: &Vec3, b: &Vec3, c: &Vec3, min: f64, max: f64, cos_max: f64) -> Option<f64> {
    let cos = |p: &Vec3, q: &Vec3, r: &Vec3| {
        let (u, v) = (q - p, r - p);
        let d = u.norm() * v.norm();
        if d > 0.0 {
            (u.dot(&v) / d).clamp(-1.0, 1.0)
        } else {
            1.0
        }
    };
    let cs = [cos(a, b, c), cos(b, c, a), cos(c, a, b)];
    let (lo, hi) = cs
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &x| {
            (lo.min(x), hi.max(x))
        });
    // The largest angle, acos(lo), above max.
    if lo < cos_max - 1e-9 || (lo <= cos_max + 1e-9 && lo.acos() > max) {
        return None;
    }
    let smallest = hi.acos();
    (smallest >= min && smallest > 0.0).then_some(smallest)
}

/// Triangulates `points` (with one normal each) by greedy projection.
///
/// Errors: mismatched normals, bad parameters, fewer than 3 usable points, or no
/// triangle at all ([`MeshError`]).
pub fn greedy_projection(
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    params: &GreedyParams,
) -> Result<Mesh, MeshError> {
    params.validate()?;
    let (index, normal) = usable_points(points, Some(normals))?;
    let pts: Vec<[f32; 3]> = index.iter().map(|&i| points[i as usize]).collect();
    let pos: Vec<Vec3> = pts.iter().map(|p| v3(*p)).collect();
    let grid = NeighbourGrid::new(&pts, params.search_radius_m, params.mu);
    let r_sq = params.search_radius_m * params.search_radius_m;
    let mu_sq = params.mu * params.mu;
    let cos_surface = params.max_surface_angle_rad.cos();
    let cos_max = params.max_angle_rad.cos();
    let mut candidates: Vec<Candidate> = Vec::with_capacity(pts.len() * 6);
    let mut local: Vec<u32> = Vec::with_capacity(params.max_nearest_neighbors);
    let mut uv: Vec<[f64; 2]> = Vec::with_capacity(params.max_nearest_neighbors);
    let mut scratch = StarScratch::default();
    let mut star: Vec<(u32, u32)> = Vec::new();
    let mut gathered: Vec<u64> = Vec::new();
    let mut guess = grid.first_guess;
    let mut within: Vec<(u32, f32)> = Vec::with_capacity(params.max_nearest_neighbors);
    for i in 0..pts.len() {
        let p = &pos[i];
        let n = &normal[i];
        match grid.neighbourhood(
            i,
            r_sq,
            mu_sq,
            params.max_nearest_neighbors,
            guess,
            &mut gathered,
            &mut within,
        ) {
            Some(d1) => guess = d1 * GUESS_IN_D1,
            None => continue,
        }
        local.clear();
        for &(j, _) in &within {
            let mut c = n.dot(&normal[j as usize]);
            if !params.normal_consistency {
                c = c.abs();
            }
            if c >= cos_surface {
                local.push(j);
            }
        }
        if local.len() < 2 {
            continue;
        }
        // Tangent frame: u, v with u x v = n, so counter-clockwise in (u, v) is
        // counter-clockwise seen from the side n points to.
        let u = unit_orthogonal(n);
        let v = n.cross(&u);
        uv.clear();
        uv.extend(local.iter().map(|&j| {
            let d = pos[j as usize] - p;
            [d.dot(&u), d.dot(&v)]
        }));
        delaunay_star(&uv, &mut scratch, &mut star);
        for &(b, c) in &star {
            let (jb, jc) = (local[b as usize] as usize, local[c as usize] as usize);
            if (pos[jb] - pos[jc]).norm_squared() > r_sq {
                continue;
            }
            let Some(lo) = angle_within(
                p,
                &pos[jb],
                &pos[jc],
                params.min_angle_rad,
                params.max_angle_rad,
                cos_max,
            ) else {
                continue;
            };
            candidates.push(Candidate {
                tri: [i as u32, jb as u32, jc as u32],
                min_angle: lo as f32,
            });
        }
    }
    let triangles = stitch(&pos, &normal, candidates);
    if triangles.is_empty() {
        return Err(MeshError::NoTriangles {
            points: pts.len(),
            search_radius_m: params.search_radius_m,
        });
    }
    let global: Vec<[u32; 3]> = triangles
        .iter()
        .map(|t| t.map(|k| index[k as usize]))
        .collect();
    Ok(Mesh::from_indexed(points, &global))
}

/// Scratch space of [`delaunay_star`], reused from point to point.
#[derive(Default)]
pub(crate) struct StarScratch {
    /// Inverted neighbours: (x, y, local index); the origin has index `u32::MAX`.
    inv: Vec<([f64; 2], u32)>,
    hull: Vec<usize>,
}

/// The triangles around the origin in the Delaunay triangulation of the origin and the
/// projected neighbours `uv`: pairs `(b, c)` of indices into `uv`, each making the
/// triangle `(origin, b, c)` counter-clockwise. Pushed onto `out` (cleared first).
///
/// A circle through the origin inverts (about the origin) to a line, its inside to the
/// half-plane away from the origin. So `(origin, b, c)` has an empty circumcircle exactly
/// when the line through the inverted `b` and `c` has every other inverted point and the
/// origin on one side: when the two are consecutive vertices of the convex hull of the
/// inverted points and the origin, on an edge not at the origin. Inversion keeps each
/// point's direction from the origin, so the hull's counter-clockwise order is the
/// triangles'. A neighbour at the origin, or at the same place as a nearer one (earlier
/// in `uv`), is left out, as the triangulation would merge it. Of four or more points on
/// one circle (collinear on the hull) the middle ones are left out, one of the valid
/// Delaunay choices.
pub(crate) fn delaunay_star(uv: &[[f64; 2]], scratch: &mut StarScratch, out: &mut Vec<(u32, u32)>) {
    out.clear();
    let inv = &mut scratch.inv;
    inv.clear();
    inv.push(([0.0, 0.0], u32::MAX));
    for (k, p) in uv.iter().enumerate() {
        let d = p[0] * p[0] + p[1] * p[1];
        // Also skips NaN.
        if d.is_nan() || d <= 0.0 {
            continue;
        }
        let w = [p[0] / d, p[1] / d];
        if w[0].is_finite() && w[1].is_finite() {
            inv.push((w, k as u32));
        }
    }
    if inv.len() < 3 {
        return;
    }
    // Points strictly inside the quadrilateral of the extreme points (least and most x,
    // least and most y) are strictly inside the hull: left out before sorting.
    if inv.len() > 8 {
        let (mut xl, mut xh, mut yl, mut yh) = (inv[0].0, inv[0].0, inv[0].0, inv[0].0);
        for (w, _) in inv.iter() {
            if w[0] < xl[0] {
                xl = *w;
            }
            if w[0] > xh[0] {
                xh = *w;
            }
            if w[1] < yl[1] {
                yl = *w;
            }
            if w[1] > yh[1] {
                yh = *w;
            }
        }
        let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
            (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
        };
        // Counter-clockwise: least y, most x, most y, least x.
        inv.retain(|(w, _)| {
            !(cross(yl, xh, *w) > 0.0
                && cross(xh, yh, *w) > 0.0
                && cross(yh, xl, *w) > 0.0
                && cross(xl, yl, *w) > 0.0)
        });
    }
    inv.sort_unstable_by(|a, b| {
        a.0[0]
            .total_cmp(&b.0[0])
            .then(a.0[1].total_cmp(&b.0[1]))
            .then(a.1.cmp(&b.1))
    });
    // The origin (index u32::MAX) sorts after a neighbour at the same place, so the
    // nearest of equal points comes first; keep it.
    inv.dedup_by(|b, a| a.0 == b.0);
    let n = inv.len();
    if n < 3 {
        return;
    }
    // Andrew's monotone chain, counter-clockwise, collinear points dropped.
    // Adds point i, first dropping the corners it makes clockwise (never below `keep`).
    #[inline(always)]
    fn push_hull(inv: &[([f64; 2], u32)], hull: &mut Vec<usize>, keep: usize, i: usize) {
        let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
            (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
        };
        while hull.len() >= keep
            && cross(
                inv[hull[hull.len() - 2]].0,
                inv[hull[hull.len() - 1]].0,
                inv[i].0,
            ) <= 0.0
        {
            hull.pop();
        }
        hull.push(i);
    }
    let hull = &mut scratch.hull;
    hull.clear();
    for i in 0..n {
        push_hull(inv, hull, 2, i);
    }
    let lower = hull.len() + 1;
    for i in (0..n - 1).rev() {
        push_hull(inv, hull, lower, i);
    }
    hull.pop(); // the first point again
    let m = hull.len();
    if m < 2 {
        return;
    }
    for k in 0..m {
        let (b, c) = (inv[hull[k]].1, inv[hull[(k + 1) % m]].1);
        if b == u32::MAX || c == u32::MAX {
            continue;
        }
        // The origin on the hull edge's line: the three are collinear, no triangle.
        let (pb, pc) = (uv[b as usize], uv[c as usize]);
        if pb[0] * pc[1] - pb[1] * pc[0] > 0.0 {
            out.push((b, c));
        }
    }
}

/// A unit vector orthogonal to unit `n` (Eigen's `unitOrthogonal` choice: zero the
/// component of the smallest coordinate's partner).
pub(crate) fn unit_orthogonal(n: &Vec3) -> Vec3 {
    let v = if n.x.abs() > n.z.abs() || n.y.abs() > n.z.abs() {
        Vec3::new(-n.y, n.x, 0.0)
    } else {
        Vec3::new(0.0, -n.z, n.y)
    };
    v.normalize()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(nx: usize, ny: usize, h: f32) -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        for j in 0..ny {
            for i in 0..nx {
                let off = if j % 2 == 1 { 0.5 * h } else { 0.0 };
                pts.push([i as f32 * h + off, j as f32 * h * 0.866, 0.0]);
            }
        }
        pts
    }

    #[test]
    fn a_flat_hexagonal_patch_is_one_sheet() {
        let pts = grid(20, 20, 0.01);
        let normals = vec![[0.0, 0.0, 1.0]; pts.len()];
        // Below 120 degrees, so the notches of the zigzag sides (30-30-120) stay open.
        let params = GreedyParams {
            max_angle_rad: 110f64.to_radians(),
            ..GreedyParams::default()
        };
        let m = greedy_projection(&pts, &normals, &params).expect("meshes");
        // A triangular lattice of 20 x 20 points has 2 * 19 * 19 triangles.
        assert_eq!(m.triangles.len(), 2 * 19 * 19);
        let q = super::super::quality::check(&m);
        assert!(q.is_clean(), "{q:?}");
        assert_eq!(q.boundary_loops, 1);
        let area = m.area();
        let exact = 19.0 * 0.01 * 19.0 * 0.01 * 0.866;
        assert!((area - exact).abs() / exact < 1e-3, "{area} vs {exact}");
        // Normals up: triangles counter-clockwise seen from above.
        for t in &m.triangles {
            let [a, b, c] = m.corners(t);
            assert!((b - a).cross(&(c - a)).z > 0.0);
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let p = GreedyParams::default();
        assert!(matches!(
            greedy_projection(&[], &[], &p),
            Err(MeshError::TooFewPoints { .. })
        ));
        let nan = [[f32::NAN; 3]; 5];
        assert!(matches!(
            greedy_projection(&nan, &[[0.0, 0.0, 1.0]; 5], &p),
            Err(MeshError::TooFewPoints { usable: 0, .. })
        ));
        assert!(matches!(
            greedy_projection(&[[0.0; 3]; 3], &[[0.0, 0.0, 1.0]; 2], &p),
            Err(MeshError::NormalCount { .. })
        ));
        let far = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        assert!(matches!(
            greedy_projection(&far, &[[0.0, 0.0, 1.0]; 3], &p),
            Err(MeshError::NoTriangles { .. })
        ));
        let bad = GreedyParams { mu: f64::NAN, ..p };
        assert!(matches!(
            greedy_projection(&far, &[[0.0, 0.0, 1.0]; 3], &bad),
            Err(MeshError::BadParameter {
                name: "greedy.mu",
                ..
            })
        ));
    }

    /// The star from the inversion hull is the star spade's full triangulation gives.
    #[test]
    fn delaunay_star_matches_a_full_triangulation() {
        use spade::{DelaunayTriangulation, Point2, Triangulation};
        let mut state = 0x2545_f491_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        let mut scratch = StarScratch::default();
        let mut star = Vec::new();
        for case in 0..300 {
            let n = 2 + case % 60;
            // Off-centre in some cases, so the origin is on the hull.
            let shift = if case % 3 == 0 { 0.4 } else { 0.0 };
            let uv: Vec<[f64; 2]> = (0..n).map(|_| [next() + shift, next()]).collect();
            delaunay_star(&uv, &mut scratch, &mut star);
            let mut ours: Vec<(u32, u32)> = star.clone();
            ours.sort_unstable();
            let mut dt: DelaunayTriangulation<Point2<f64>> = DelaunayTriangulation::new();
            let origin = dt.insert(Point2::new(0.0, 0.0)).expect("finite");
            for p in &uv {
                dt.insert(Point2::new(p[0], p[1])).expect("finite");
            }
            let mut theirs: Vec<(u32, u32)> = dt
                .vertex(origin)
                .out_edges()
                .filter_map(|e| e.face().as_inner())
                .map(|f| {
                    let vs = f.vertices();
                    let at = vs
                        .iter()
                        .position(|h| h.fix() == origin)
                        .expect("at origin");
                    let b = vs[(at + 1) % 3].fix().index() as u32 - 1;
                    let c = vs[(at + 2) % 3].fix().index() as u32 - 1;
                    (b, c)
                })
                .collect();
            theirs.sort_unstable();
            assert_eq!(ours, theirs, "case {case}");
        }
        // Degenerate input: nothing, or only what is there.
        delaunay_star(&[], &mut scratch, &mut star);
        assert!(star.is_empty());
        delaunay_star(&[[0.0, 0.0], [1.0, 0.0]], &mut scratch, &mut star);
        assert!(star.is_empty());
        delaunay_star(
            &[[1.0, 0.0], [-1.0, 0.0], [2.0, 0.0]],
            &mut scratch,
            &mut star,
        );
        assert!(star.is_empty(), "collinear: {star:?}");
        delaunay_star(
            &[[1.0, 0.0], [0.0, 1.0], [1.0, 0.0]],
            &mut scratch,
            &mut star,
        );
        assert_eq!(star, vec![(0, 1)]);
        delaunay_star(
            &[[f64::NAN, 0.0], [1.0, 0.0], [0.0, 1.0]],
            &mut scratch,
            &mut star,
        );
        assert_eq!(star, vec![(1, 2)]);
    }
}
