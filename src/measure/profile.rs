//! The animal in its body frame, and the profiles landmarks are read from.
//!
//! Body frame: `s` along the body axis (positive towards the head once the head end is
//! known), `t` across it (left positive), `z` up from the ground. Profiles are read over
//! windows of `s` or bands of `z`, by robust extremes: the `k`-th highest (or lowest)
//! value rather than the extreme itself, so a single stray point (a flying pixel left by
//! the filter) does not set a landmark.
//!
//! **Leg columns.** Below the belly the legs are the only part of the animal, and seen
//! along the body axis they form separate runs of points. The points in the band
//! [`LEG_BAND`] of the animal's height are binned along `s` ([`LEG_BIN_M`] bins), runs of
//! occupied bins closer than [`LEG_GAP_M`] are merged, and the two runs with the most
//! points are the front and hind pairs of legs (each run holds a left and a right leg,
//! seen one behind the other).

/// Heights (fractions of the animal's height) whose points find the leg columns.
pub const LEG_BAND: [f64; 2] = [0.08, 0.3];

/// Bin width along the axis for the leg columns, metres.
pub const LEG_BIN_M: f64 = 0.01;

/// Runs of leg points closer than this along the axis are one column, metres.
pub const LEG_GAP_M: f64 = 0.04;

/// A point in the body frame: `[s, t, z]`, metres.
pub type Sz = [f64; 3];

/// The `k`-th largest (`k` = 1: the maximum) of `values`, or NaN when there are none; with
/// fewer than `k` values, the smallest.
pub fn kth_largest(values: impl Iterator<Item = f64>, k: usize) -> f64 {
    let mut v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return f64::NAN;
    }
    // A selection, not a sort: the same value (the order is total), in linear time.
    let i = (k.max(1) - 1).min(v.len() - 1);
    *v.select_nth_unstable_by(i, |a, b| b.total_cmp(a)).1
}

/// The smallest and largest of `values` (`(inf, -inf)` when there are none).
fn extent(values: impl Iterator<Item = f64>) -> (f64, f64) {
    values.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), v| {
        (a.min(v), b.max(v))
    })
}

/// The `k`-th smallest of `values` (see [`kth_largest`]).
pub fn kth_smallest(values: impl Iterator<Item = f64>, k: usize) -> f64 {
    -kth_largest(values.map(|x| -x), k)
}

/// The index of the point with the `k`-th largest `key` among those `keep` accepts.
pub fn kth_largest_by(
    points: &[Sz],
    keep: impl Fn(&Sz) -> bool,
    key: impl Fn(&Sz) -> f64,
    k: usize,
) -> Option<usize> {
    let mut idx: Vec<(f64, usize)> = (0..points.len())
        .filter(|&i| keep(&points[i]))
        .map(|i| (key(&points[i]), i))
        .collect();
    if idx.is_empty() {
        return None;
    }
    // Ties go to the earlier point (as a stable sort would order them), so the
    // selection picks the same point as sorting.
    let n = (k.max(1) - 1).min(idx.len() - 1);
    let (_, nth, _) = idx.select_nth_unstable_by(n, |a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    Some(nth.1)
}

/// One run of leg points along the body axis.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Column {
    /// Extent along `s` (2nd to 98th percentile of its points), metres.
    pub s_min: f64,
    pub s_max: f64,
    /// Points in the run.
    pub points: usize,
}

impl Column {
    pub fn centre(&self) -> f64 {
        0.5 * (self.s_min + self.s_max)
    }

    pub fn width(&self) -> f64 {
        self.s_max - self.s_min
    }
}

/// The runs of points in the leg band, most points first (see the module docs).
pub fn leg_columns(points: &[Sz], height_m: f64) -> Vec<Column> {
    let (lo, hi) = (LEG_BAND[0] * height_m, LEG_BAND[1] * height_m);
    let mut s: Vec<f64> = points
        .iter()
        .filter(|p| p[2] >= lo && p[2] <= hi)
        .map(|p| p[0])
        .collect();
    if s.is_empty() {
        return Vec::new();
    }
    s.sort_by(f64::total_cmp);
    let mut runs: Vec<Vec<f64>> = Vec::new();
    for &v in &s {
        match runs.last_mut() {
            Some(run) if v - run[run.len() - 1] < LEG_GAP_M.max(LEG_BIN_M) => run.push(v),
            _ => runs.push(vec![v]),
        }
    }
    let mut columns: Vec<Column> = runs
        .into_iter()
        .map(|run| {
            let n = run.len();
            let at = |q: f64| run[((n - 1) as f64 * q).round() as usize];
            Column {
                s_min: at(0.02),
                s_max: at(0.98),
                points: n,
            }
        })
        .collect();
    columns.sort_by_key(|c| std::cmp::Reverse(c.points));
    columns
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn robust_extremes() {
        let v = [1.0, 5.0, 3.0, f64::NAN, 4.0];
        assert_eq!(kth_largest(v.iter().copied(), 1), 5.0);
        assert_eq!(kth_largest(v.iter().copied(), 2), 4.0);
        assert_eq!(kth_largest(v.iter().copied(), 9), 1.0);
        assert_eq!(kth_smallest(v.iter().copied(), 2), 3.0);
        assert!(kth_largest(std::iter::empty(), 1).is_nan());
    }

    #[test]
    fn two_leg_pairs_make_two_columns() {
        let mut pts = Vec::new();
        for (s0, n) in [(0.5, 300), (-0.6, 250), (1.3, 40)] {
            for i in 0..n {
                let z = 0.05 + 0.3 * (i as f64 / n as f64);
                let s = s0 + 0.1 * ((i * 7) % 10) as f64 / 10.0;
                pts.push([s, 0.0, z]);
            }
        }
        let cols = leg_columns(&pts, 1.4);
        assert!(cols.len() >= 2);
        assert!((cols[0].centre() - 0.545).abs() < 0.02, "{:?}", cols[0]);
        assert!((cols[1].centre() + 0.555).abs() < 0.02, "{:?}", cols[1]);
        assert!((cols[0].width() - 0.09).abs() < 0.02);
    }
}

/// Least squares with `basis(p)` rows, trimmed: after a first fit, points whose residual
/// exceeds 2.5 robust standard deviations (1.4826 MAD) are dropped and the fit repeated.
/// `None` when fewer points than unknowns remain or the system is singular.
pub(super) fn trimmed_fit<const N: usize>(
    rows: &[([f64; N], f64)],
) -> Option<(nalgebra::SVector<f64, N>, Vec<bool>)> {
    use nalgebra::{SMatrix, SVector};
    let solve = |keep: &[bool]| -> Option<SVector<f64, N>> {
        let mut a = SMatrix::<f64, N, N>::zeros();
        let mut b = SVector::<f64, N>::zeros();
        let mut n = 0;
        for ((x, y), k) in rows.iter().zip(keep) {
            if *k {
                let x = SVector::<f64, N>::from(*x);
                a += x * x.transpose();
                b += x * *y;
                n += 1;
            }
        }
        if n < N + 1 {
            return None;
        }
        a.cholesky().map(|c| c.solve(&b))
    };
    let mut keep = vec![true; rows.len()];
    let mut coef = solve(&keep)?;
    for _ in 0..2 {
        let res: Vec<f64> = rows
            .iter()
            .map(|(x, y)| (y - SVector::<f64, N>::from(*x).dot(&coef)).abs())
            .collect();
        let mut sorted = res.clone();
        sorted.sort_by(f64::total_cmp);
        let mad = sorted[sorted.len() / 2];
        let limit = 2.5 * 1.4826 * mad.max(1e-4);
        keep = res.iter().map(|r| *r <= limit).collect();
        coef = solve(&keep)?;
    }
    Some((coef, keep))
}

/// The extreme (maximum) of a smooth outline `v(u)` sampled by noisy points: a
/// parabola `v = a + b u + c u^2` fitted (trimmed least squares) to the points within
/// `cap` of the highest `v`, and its vertex when it is a maximum inside the points'
/// `u` range; otherwise the highest fitted value at a point. Returns `(u, v)` and the
/// number of points fitted; `None` with fewer than five points in the cap.
///
/// Noise moves single points past the outline; the fit averages it out, where the
/// highest point alone would sit about two noise deviations beyond the surface.
pub fn cap_extreme(points: &[[f64; 2]], cap: f64) -> Option<([f64; 2], usize)> {
    cap_vertex(points, cap).map(|(p, n, _)| (p, n))
}

/// [`cap_extreme`], also telling whether the extreme is the fitted vertex (a maximum
/// seen on both of its sides) rather than the end of the points.
pub fn cap_vertex(points: &[[f64; 2]], cap: f64) -> Option<([f64; 2], usize, bool)> {
    let top = kth_largest(points.iter().map(|p| p[1]), 2);
    let cap_pts: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[1] >= top - cap)
        .collect();
    if cap_pts.len() < 5 {
        return None;
    }
    let u0 = cap_pts.iter().map(|p| p[0]).sum::<f64>() / cap_pts.len() as f64;
    let rows: Vec<([f64; 3], f64)> = cap_pts
        .iter()
        .map(|p| {
            let u = p[0] - u0;
            ([1.0, u, u * u], p[1])
        })
        .collect();
    let (c, keep) = trimmed_fit::<3>(&rows)?;
    let used = keep.iter().filter(|k| **k).count();
    let (lo, hi) = extent(cap_pts.iter().map(|p| p[0] - u0));
    let f = |u: f64| c[0] + c[1] * u + c[2] * u * u;
    if c[2] < 0.0 {
        let u = -c[1] / (2.0 * c[2]);
        if u >= lo && u <= hi {
            return Some(([u + u0, f(u)], used, true));
        }
    }
    let u = if f(lo) > f(hi) { lo } else { hi };
    Some(([u + u0, f(u)], used, false))
}

/// What the top [`cap_top`] returns is.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TopFit {
    /// The fitted quadric's maximum, seen on every side of it.
    Vertex,
    /// The highest fitted value at a point at the points' lateral edge, where the
    /// quadric still rises across the edge: a crest beyond the seen points (the
    /// silhouette of a back seen from one side, below its crest).
    RisesBeyond,
    /// The highest fitted value at a point, elsewhere.
    Highest,
}

/// Share of the points' lateral extent next to its edge where a top counts as at the
/// edge ([`TopFit::RisesBeyond`]).
const EDGE_SHARE: f64 = 0.2;

/// The highest point of a smooth top surface `z(s, t)` sampled by noisy points: a
/// quadric fitted (trimmed least squares) to the points within `cap` of the highest, its
/// maximum when it is concave with the maximum inside the points' extent, otherwise the
/// highest fitted value at a point. Returns `[s, t, z]` and the points fitted.
pub fn cap_top(points: &[Sz], cap: f64) -> Option<(Sz, usize, TopFit)> {
    cap_top_beyond(points, cap, 0.0)
}

/// [`cap_top`], whose maximum may also lie beyond the points' extent in the second
/// coordinate (`t`) by up to `t_reach` times that extent: the crest of a surface seen
/// from one side only, whose points stop short of it.
pub fn cap_top_beyond(points: &[Sz], cap: f64, t_reach: f64) -> Option<(Sz, usize, TopFit)> {
    let top = kth_largest(points.iter().map(|p| p[2]), 2);
    let cap_pts: Vec<Sz> = points
        .iter()
        .copied()
        .filter(|p| p[2] >= top - cap)
        .collect();
    if cap_pts.len() < 8 {
        return None;
    }
    let n = cap_pts.len() as f64;
    let (s0, t0) = (
        cap_pts.iter().map(|p| p[0]).sum::<f64>() / n,
        cap_pts.iter().map(|p| p[1]).sum::<f64>() / n,
    );
    let rows: Vec<([f64; 6], f64)> = cap_pts
        .iter()
        .map(|p| {
            let (s, t) = (p[0] - s0, p[1] - t0);
            ([1.0, s, t, s * s, s * t, t * t], p[2])
        })
        .collect();
    let (c, keep) = trimmed_fit::<6>(&rows)?;
    let used = keep.iter().filter(|k| **k).count();
    let f =
        |s: f64, t: f64| c[0] + c[1] * s + c[2] * t + c[3] * s * s + c[4] * s * t + c[5] * t * t;
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in &cap_pts {
        lo = [lo[0].min(p[0] - s0), lo[1].min(p[1] - t0)];
        hi = [hi[0].max(p[0] - s0), hi[1].max(p[1] - t0)];
    }
    // Stationary point: [2c3 c4; c4 2c5] x = -[c1; c2].
    let (a, b, d) = (2.0 * c[3], c[4], 2.0 * c[5]);
    let det = a * d - b * b;
    if a < 0.0 && det > 0.0 {
        let s = (-c[1] * d + c[2] * b) / det;
        let t = (-c[2] * a + c[1] * b) / det;
        let reach = t_reach * (hi[1] - lo[1]);
        if s >= lo[0] && s <= hi[0] && t >= lo[1] - reach && t <= hi[1] + reach {
            return Some(([s + s0, t + t0, f(s, t)], used, TopFit::Vertex));
        }
    }
    let best = cap_pts
        .iter()
        .map(|p| [p[0], p[1], f(p[0] - s0, p[1] - t0)])
        .max_by(|x, y| x[2].total_cmp(&y[2]))?;
    // Does the fitted surface still rise across the points' lateral edge at the best
    // point (a crest beyond what was seen), or is the best point merely the highest?
    let (bs, bt) = (best[0] - s0, best[1] - t0);
    let slope_t = c[2] + c[4] * bs + 2.0 * c[5] * bt;
    let edge = EDGE_SHARE * (hi[1] - lo[1]);
    let rises = (slope_t > 0.0 && bt >= hi[1] - edge) || (slope_t < 0.0 && bt <= lo[1] + edge);
    Some((
        best,
        used,
        if rises {
            TopFit::RisesBeyond
        } else {
            TopFit::Highest
        },
    ))
}

/// The vertex of an end surface seen from one side of the body's plane of symmetry
/// `t = t_mid`: `points` are `[z, t, out]` (`out` the distance outwards along the axis),
/// and a quadric symmetric about that plane, `out = a + b z + c z^2 + d (t - t_mid)^2`,
/// is fitted (trimmed least squares) to the points within `cap` of the furthest out.
/// Its maximum lies on the plane, at the height where the fit is furthest out (held to
/// the fitted points' heights). Returns `[z, t_mid, out]` and the points fitted; `None`
/// with fewer than eight points in the cap or a fit that is not a maximum across and up.
///
/// Seen from one side, an end's points stop short of its crest, where the view grazes
/// the surface; the free quadric of [`cap_top_beyond`] follows them past their edge to a
/// vertex anywhere, by a lateral curvature read off the steep near side. The plane of
/// symmetry fixes where the crest is, and the fit only has to say how far out.
pub fn symmetric_cap_vertex(points: &[Sz], cap: f64, t_mid: f64) -> Option<(Sz, usize)> {
    let far = kth_largest(points.iter().map(|p| p[2]), 2);
    let cap_pts: Vec<Sz> = points
        .iter()
        .copied()
        .filter(|p| p[2] >= far - cap)
        .collect();
    if cap_pts.len() < 8 {
        return None;
    }
    let z0 = cap_pts.iter().map(|p| p[0]).sum::<f64>() / cap_pts.len() as f64;
    let rows: Vec<([f64; 4], f64)> = cap_pts
        .iter()
        .map(|p| {
            let (z, t) = (p[0] - z0, p[1] - t_mid);
            ([1.0, z, z * z, t * t], p[2])
        })
        .collect();
    let (c, keep) = trimmed_fit::<4>(&rows)?;
    if !(c[2] < 0.0 && c[3] < 0.0) {
        return None;
    }
    let (lo, hi) = extent(cap_pts.iter().map(|p| p[0] - z0));
    let z = (-c[1] / (2.0 * c[2])).clamp(lo, hi);
    let used = keep.iter().filter(|k| **k).count();
    Some(([z + z0, t_mid, c[0] + c[1] * z + c[2] * z * z], used))
}

/// The crest of the back as a line across the body frame, `t = t0 + slope * s`: where
/// the camera saw over the back, the plane of the body's left/right symmetry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CrestLine {
    pub t0: f64,
    pub slope: f64,
    /// Columns whose crest was seen and fitted.
    pub columns: usize,
}

impl CrestLine {
    /// The crest's `t` at `s`.
    pub fn t_at(&self, s: f64) -> f64 {
        self.t0 + self.slope * s
    }
}

/// A crest line needs this many columns whose crest was seen, and this share of the
/// columns it was looked for in.
pub const CREST_MIN_COLUMNS: usize = 5;
pub const CREST_MIN_SHARE: f64 = 0.3;

/// A column's crest counts as seen when its top's cap has points on both sides of the
/// vertex, each side holding at least this share of the cap's lateral extent.
pub const CREST_BRACKET: f64 = 0.05;

/// The back's crest line over `s` in `[from, to)`: the points are cut into columns
/// `width` long, and in each the vertex of the parabola `z(t)` fitted to the top `cap`
/// ([`cap_vertex`]) is the crest, when seen points lie on both sides of it
/// ([`CREST_BRACKET`]). A line fitted (trimmed least squares) through the seen crests;
/// `None` when too few columns saw theirs ([`CREST_MIN_COLUMNS`], [`CREST_MIN_SHARE`]):
/// a back seen from one side below its crest has none.
pub fn crest_line(points: &[Sz], from: f64, to: f64, width: f64, cap: f64) -> Option<CrestLine> {
    if !(width > 0.0 && to > from) {
        return None;
    }
    let n = ((to - from) / width).floor() as usize;
    if n == 0 {
        return None;
    }
    let mut columns: Vec<Vec<[f64; 2]>> = vec![Vec::new(); n];
    for p in points {
        let k = ((p[0] - from) / width).floor();
        if k >= 0.0 && k < n as f64 {
            columns[k as usize].push([p[1], p[2]]);
        }
    }
    let crests: Vec<([f64; 2], f64)> = columns
        .iter()
        .enumerate()
        .filter_map(|(k, col)| {
            let ([t, _], _, inside) = cap_vertex(col, cap)?;
            let top = kth_largest(col.iter().map(|p| p[1]), 2);
            let (lo, hi) = extent(col.iter().filter(|p| p[1] >= top - cap).map(|p| p[0]));
            let margin = CREST_BRACKET * (hi - lo);
            let bracketed = inside && t - lo >= margin && hi - t >= margin;
            bracketed.then_some(([1.0, from + (k as f64 + 0.5) * width], t))
        })
        .collect();
    if crests.len() < CREST_MIN_COLUMNS || (crests.len() as f64) < CREST_MIN_SHARE * n as f64 {
        return None;
    }
    let (c, _) = trimmed_fit::<2>(&crests)?;
    Some(CrestLine {
        t0: c[0],
        slope: c[1],
        columns: crests.len(),
    })
}

#[cfg(test)]
mod fit_tests {
    use super::*;

    /// A deterministic pseudo-random number in [-1, 1].
    fn jitter(k: usize) -> f64 {
        let x = (k as f64 * 12.9898).sin() * 43758.5453;
        2.0 * (x - x.floor()) - 1.0
    }

    #[test]
    fn the_top_of_a_noisy_sphere_cap() {
        let (r, zc) = (0.3, 1.1);
        let mut pts = Vec::new();
        for i in 0..40 {
            for j in 0..40 {
                let (s, t) = (i as f64 * 0.01 - 0.2, j as f64 * 0.01 - 0.2);
                if s * s + t * t < r * r {
                    let z = zc + (r * r - s * s - t * t).sqrt() + 0.006 * jitter(i * 40 + j);
                    pts.push([s + 0.05, t, z]);
                }
            }
        }
        let raw = kth_largest(pts.iter().map(|p| p[2]), 2);
        let (top, n, kind) = cap_top(&pts, 0.05).expect("fits");
        assert_eq!(kind, TopFit::Vertex);
        assert!(n > 100);
        assert!((top[2] - 1.4).abs() < 0.002, "{top:?} (raw {raw})");
        assert!(
            (top[0] - 0.05).abs() < 0.02 && top[1].abs() < 0.02,
            "{top:?}"
        );
        assert!(raw - 1.4 > 0.004);
    }

    #[test]
    fn a_cap_seen_from_one_side_below_its_crest_rises_beyond_and_a_ridge_does_not() {
        // The near side of a cylinder along s (radius 0.3, crest at t = 0), seen up to
        // 6 cm short of its crest, as a side camera below the back sees it.
        let mut side = Vec::new();
        for i in 0..40 {
            for j in 0..30 {
                let (s, t) = (i as f64 * 0.01 - 0.2, -0.06 - j as f64 * 0.01);
                side.push([s, t, 1.1 + (0.09 - t * t).sqrt()]);
            }
        }
        let (top, _, kind) = cap_top(&side, 0.05).expect("fits");
        assert_eq!(kind, TopFit::RisesBeyond);
        assert!((top[1] + 0.06).abs() < 0.011, "{top:?}");
        // A ridge across the points (its crest at t = 0.1, inside them) falling along s:
        // its top is at the edge in s, but nothing rises beyond the points across t.
        let ridge: Vec<Sz> = (0..400)
            .map(|k| {
                let (s, t) = ((k / 20) as f64 * 0.01, (k % 20) as f64 * 0.01);
                [s, t, 1.0 - 0.5 * s - 2.0 * (t - 0.1).powi(2)]
            })
            .collect();
        let (top, _, kind) = cap_top(&ridge, 0.05).expect("fits");
        assert_eq!(kind, TopFit::Highest, "{top:?}");
    }

    #[test]
    fn an_end_seen_from_one_side_has_its_vertex_on_the_plane_of_symmetry() {
        // The front of an ellipsoid (semi-axes 0.5 along, 0.25 across, 0.35 up; crest at
        // z 0.9 on the plane t = 0.05), seen on its near side only, up to 7.5 cm short
        // of the plane: `[z, t, out]` with 2 mm of noise outwards.
        let (a, b, c, t_mid) = (0.5, 0.25, 0.35, 0.05);
        let mut end = Vec::new();
        for i in 0..50 {
            for j in 0..18 {
                let (dz, dt) = (i as f64 * 0.01 - 0.25, -0.075 - j as f64 * 0.01);
                let r = 1.0 - (dz / c).powi(2) - (dt / b).powi(2);
                if r > 0.0 {
                    end.push([
                        0.9 + dz,
                        t_mid + dt,
                        a * r.sqrt() + 0.002 * jitter(i * 18 + j),
                    ]);
                }
            }
        }
        let ([z, t, out], n) = symmetric_cap_vertex(&end, 0.1, t_mid).expect("fits");
        assert!(n > 50, "{n}");
        assert_eq!(t, t_mid);
        assert!(
            (out - a).abs() < 0.006 && (z - 0.9).abs() < 0.02,
            "{z} {out}"
        );
        // The seen points stop short of the crest by the curvature across the end.
        let seen = kth_largest(end.iter().map(|p| p[2]), 1);
        assert!(a - seen > 0.02, "{seen}");
        // A hollow has no maximum; too few points, no fit.
        let hollow: Vec<Sz> = (0..100)
            .map(|k| {
                let (z, t) = ((k / 10) as f64 * 0.01, (k % 10) as f64 * 0.01);
                [
                    z,
                    t,
                    0.3 + 2.0 * (z - 0.05).powi(2) + 2.0 * (t - 0.2).powi(2),
                ]
            })
            .collect();
        assert!(symmetric_cap_vertex(&hollow, 0.1, 0.2).is_none());
        assert!(symmetric_cap_vertex(&end[..7], 0.1, t_mid).is_none());
    }

    #[test]
    fn a_back_seen_over_its_crest_gives_its_line_and_one_seen_below_it_none() {
        // A back whose crest runs along t = 0.02 + 0.05 s, rounded across it.
        let crest = |s: f64| 0.02 + 0.05 * s;
        let back = |t_from: f64, t_to: f64| -> Vec<Sz> {
            let mut pts = Vec::new();
            for i in 0..100 {
                let s = i as f64 * 0.01 - 0.5;
                let mut t = crest(s) + t_from;
                while t <= crest(s) + t_to {
                    pts.push([s, t, 1.3 - 2.0 * (t - crest(s)).powi(2)]);
                    t += 0.01;
                }
            }
            pts
        };
        let line = crest_line(&back(-0.25, 0.25), -0.4, 0.4, 0.05, 0.05).expect("seen");
        assert_eq!(line.columns, 16);
        assert!(
            (line.t0 - 0.02).abs() < 0.002 && (line.slope - 0.05).abs() < 0.005,
            "{line:?}"
        );
        assert!((line.t_at(0.5) - crest(0.5)).abs() < 0.003);
        // Seen from one side, below the crest: the top of each column is its edge.
        assert!(crest_line(&back(-0.3, -0.06), -0.4, 0.4, 0.05, 0.05).is_none());
        assert!(crest_line(&back(-0.25, 0.25), 0.4, -0.4, 0.05, 0.05).is_none());
    }

    #[test]
    fn the_vertex_of_a_noisy_outline_and_a_ramp() {
        let pts: Vec<[f64; 2]> = (0..200)
            .map(|k| {
                let u = k as f64 * 0.002 - 0.2;
                [u, 1.0 - 2.0 * (u - 0.03).powi(2) + 0.004 * jitter(k)]
            })
            .collect();
        let ([u, v], _) = cap_extreme(&pts, 0.05).expect("fits");
        assert!(
            (v - 1.0).abs() < 0.002 && (u - 0.03).abs() < 0.01,
            "{u} {v}"
        );
        // A monotonic ramp: the highest fitted end.
        let ramp: Vec<[f64; 2]> = (0..50)
            .map(|k| [k as f64 * 0.01, k as f64 * 0.001])
            .collect();
        let ([u, v], _) = cap_extreme(&ramp, 0.02).expect("fits");
        assert!((u - 0.49).abs() < 1e-6 && (v - 0.049).abs() < 1e-6);
        assert!(cap_extreme(&ramp[..3], 0.1).is_none());
    }
}
