//! Shadows across the trunk: the horizontal bands a rail or a bar between the animal and
//! the camera leaves empty (a crush's side rails). Where such a band is seen along part
//! of the trunk, with the animal's surface both below and above it, a top seen elsewhere
//! at the band's lower edge is that occluder's edge, not the animal's top: a heifer's
//! back shows above a crush's top rail over her shoulders but not over her hips, where
//! the highest points left are the rail's shadow's lower edge, 10-14 % below the hips.
//! A single side view cannot tell such an edge from a silhouette by its shape (the normal
//! at the top and the slope of the top cap overlap between the two on the simulator's
//! frames); the band it leaves elsewhere can.
//!
//! [`shadow_edges`] cuts the body into columns along the body axis and finds, in each,
//! the vertical gaps in its points; a shadow's lower edge is a height at which the gaps
//! of enough columns start together. [`cut_by_shadow`] asks whether a height lies at one.

use super::profile::Sz;

/// Width of a column along the body axis, point spacings (at least [`MIN_COLUMN_M`]).
const COLUMN_SPACINGS: f64 = 2.5;
/// Least column width, m.
const MIN_COLUMN_M: f64 = 0.05;
/// Least vertical gap in a column that can be a shadow, point spacings (at least
/// [`MIN_GAP_M`]): a rail 7 cm thick leaves about 8 cm on the body.
const GAP_SPACINGS: f64 = 2.5;
/// Least gap, m.
const MIN_GAP_M: f64 = 0.04;
/// Gaps start together within this many point spacings (at least [`MIN_TOL_M`]).
const TOL_SPACINGS: f64 = 1.0;
/// Least tolerance, m.
const MIN_TOL_M: f64 = 0.015;
/// Least share of the trunk's columns whose gaps start together (at least
/// [`MIN_COLUMNS`] columns).
const MIN_SHARE: f64 = 0.1;
/// Least columns whose gaps start together.
const MIN_COLUMNS: usize = 3;
/// Most columns a trunk is cut into.
const MAX_COLUMNS: f64 = 10_000.0;

/// How far (m) a height may lie from a shadow's lower edge and be cut by it, for points
/// `spacing` apart.
pub fn tolerance(spacing: f64) -> f64 {
    (TOL_SPACINGS * spacing).max(MIN_TOL_M)
}

/// The lower edges (heights, m, ascending) of the shadows across the body: `points` in
/// the body frame `(s, t, z)`, cut into columns along `s` over their whole extent, read
/// above `z_from`, `spacing` the points' spacing.
pub fn shadow_edges(points: &[Sz], z_from: f64, spacing: f64) -> Vec<f64> {
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p[0]), b.max(p[0]))
        });
    let width = (COLUMN_SPACINGS * spacing).max(MIN_COLUMN_M);
    let n = ((hi - lo) / width).floor() + 1.0;
    // No points, or more columns than any animal has (a stray point kilometres away):
    // no shadow is read.
    if !(1.0..=MAX_COLUMNS).contains(&n) {
        return Vec::new();
    }
    let n = n as usize;
    let mut columns: Vec<Vec<f64>> = vec![Vec::new(); n];
    for p in points.iter().filter(|p| p[2] > z_from) {
        let k = (((p[0] - lo) / width) as usize).min(n - 1);
        columns[k].push(p[2]);
    }
    let gap = (GAP_SPACINGS * spacing).max(MIN_GAP_M);
    // Each column's gap starts, as (height, column).
    let mut starts: Vec<(f64, usize)> = Vec::new();
    for (k, c) in columns.iter_mut().enumerate() {
        c.sort_by(f64::total_cmp);
        for w in c.windows(2) {
            if w[1] - w[0] >= gap {
                starts.push((w[0], k));
            }
        }
    }
    starts.sort_by(|a, b| a.0.total_cmp(&b.0));
    let occupied = columns.iter().filter(|c| !c.is_empty()).count();
    let need = ((MIN_SHARE * occupied as f64).ceil() as usize).max(MIN_COLUMNS);
    let tol = tolerance(spacing);
    // Sweep: the starts within `tol` above each start, counted by distinct column; a
    // run of such windows is one edge, at the median of its starts.
    let mut edges: Vec<f64> = Vec::new();
    let mut i = 0;
    while i < starts.len() {
        let z0 = starts[i].0;
        let window: Vec<&(f64, usize)> =
            starts[i..].iter().take_while(|s| s.0 <= z0 + tol).collect();
        let mut cols: Vec<usize> = window.iter().map(|s| s.1).collect();
        cols.sort_unstable();
        cols.dedup();
        if cols.len() >= need {
            let mid = window[window.len() / 2].0;
            if edges.last().is_none_or(|&e| mid - e > tol) {
                edges.push(mid);
            }
            i += window.len();
        } else {
            i += 1;
        }
    }
    edges
}

/// The shadow edge among `edges` that a top at height `z` lies at (within
/// [`tolerance`]), if any.
pub fn cut_by_shadow(edges: &[f64], z: f64, spacing: f64) -> Option<f64> {
    let tol = tolerance(spacing);
    edges.iter().copied().find(|e| (z - e).abs() <= tol)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A flank seen from the side: columns along `s` in `-0.8..0.8`, rows 2 cm apart
    /// from 0.5 m up to `top(s)`, with the rows in `hole` (a shadow) missing.
    fn flank(top: impl Fn(f64) -> f64, hole: Option<(f64, f64)>) -> Vec<Sz> {
        let mut pts = Vec::new();
        for i in 0..=80 {
            let s = -0.8 + 0.02 * f64::from(i);
            let mut z = 0.5;
            while z <= top(s) {
                if hole.is_none_or(|(a, b)| z < a || z > b) {
                    pts.push([s, 0.0, z]);
                }
                z += 0.02;
            }
        }
        pts
    }

    #[test]
    fn a_rails_shadow_is_found_and_a_top_at_its_edge_is_cut() {
        // A back at 1.3 m in front (s > 0) and falling to 1.1 m behind, a rail's shadow
        // from 1.14 to 1.22 m: behind, the back does not reach above it.
        let top = |s: f64| {
            if s > 0.0 {
                1.3
            } else {
                1.1 + 0.2 * (s + 0.8) / 0.8
            }
        };
        let pts = flank(top, Some((1.14, 1.22)));
        let edges = shadow_edges(&pts, 0.5, 0.02);
        assert_eq!(edges.len(), 1, "{edges:?}");
        assert!((edges[0] - 1.14).abs() < 0.02, "{edges:?}");
        // The hips' top behind: the highest point left under the shadow.
        let hips = pts
            .iter()
            .filter(|p| p[0] < -0.4)
            .map(|p| p[2])
            .fold(f64::NEG_INFINITY, f64::max);
        assert!(cut_by_shadow(&edges, hips, 0.02).is_some());
        // The withers above it are not.
        assert!(cut_by_shadow(&edges, 1.3, 0.02).is_none());
    }

    #[test]
    fn an_unshadowed_flank_has_no_shadow() {
        // A topline that dips and rises: every column's rows are continuous.
        let top = |s: f64| 1.25 + 0.05 * (3.0 * s).cos();
        let pts = flank(top, None);
        assert!(shadow_edges(&pts, 0.5, 0.02).is_empty());
        // A shadow in two columns only (a post, not a rail) is not one.
        let mut pts = flank(top, None);
        pts.retain(|p| !(p[0] > 0.1 && p[0] < 0.15 && p[2] > 0.9 && p[2] < 1.0));
        assert!(shadow_edges(&pts, 0.5, 0.02).is_empty());
        assert!(shadow_edges(&[], 0.5, 0.02).is_empty());
        pts.push([-1e9, 0.0, 1.0]);
        assert!(shadow_edges(&pts, 0.5, 0.02).is_empty());
    }
}
