//! Cross-sections of the trunk (girth, rump): the convex hull a tape follows, how much
//! of the section was seen, and the completion of a section seen from one side by the
//! body's left/right symmetry.
//!
//! A section is the set of points in a thin slab across the body axis, in the slab's
//! 2-D coordinates `(t, z)`: `t` across the body (left positive), `z` up.
//!
//! **Coverage.** Around the centre of the section's bounding box, the directions of the
//! points are binned into [`COVERAGE_BINS`] sectors; the coverage is the fraction of
//! sectors holding a point. A section seen all round (a rig with cameras on both sides)
//! covers nearly every sector; a section seen from one side about half.
//!
//! **Symmetry completion.** When one side is missing, the section is mirrored across the
//! vertical line `t = t_mid` and the hull taken of both. `t_mid` is the vertex of the
//! section's top (the dorsal midline, the most reliable surface of the back), which is
//! only right when the top of the back was seen past its crest: the completion is used
//! only if the vertex has seen points on both of its sides within the section's top
//! [`TOP_BAND`], the chest floor was seen as a minimum on the same midline, and the seen
//! side was seen down past its widest point ([`mirror_completed`]); otherwise the girth
//! is not observable and is NaN.

/// Sectors of the coverage histogram.
pub const COVERAGE_BINS: usize = 36;

/// Fraction of the section's height, from its top, in which the dorsal midline must be
/// bracketed by seen points for the symmetry completion.
pub const TOP_BAND: f64 = 0.08;

pub use crate::geometry::convex_hull;

use super::profile::{kth_largest, kth_smallest, trimmed_fit, Sz};

/// A section point whose nearest other point lies farther than this many times the
/// section's median nearest-point distance, and farther than [`STRAY_MIN_M`], is a stray.
pub const STRAY_SPACINGS: f64 = 6.0;
/// The least distance (metres) from a stray to the rest of its section.
pub const STRAY_MIN_M: f64 = 0.05;

/// The section without its strays: the points lying apart from every other (a mixed
/// pixel between the chest and the floor, 14 cm under a ram's chest, had widened its
/// hull and girth by 22 mm), by [`STRAY_SPACINGS`] and [`STRAY_MIN_M`]. A tape meets the
/// skin, not a point the camera smeared into the air. Sections of fewer than three
/// points come back as they are.
pub fn without_strays(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    if points.len() < 3 {
        return points.to_vec();
    }
    let flat: Vec<[f32; 3]> = points
        .iter()
        .map(|p| [p[0] as f32, p[1] as f32, 0.0])
        .collect();
    let tree = crate::spatial::PointTree::new(&flat);
    // The second nearest of each point is the nearest other (the first is itself, or a
    // point at the same place).
    let nearest: Vec<f64> = flat
        .iter()
        .map(|p| {
            tree.nearest_k(p, 2)
                .get(1)
                .map_or(f64::INFINITY, |&(_, d2)| f64::from(d2).sqrt())
        })
        .collect();
    let mut sorted = nearest.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let limit = (STRAY_SPACINGS * median).max(STRAY_MIN_M);
    points
        .iter()
        .zip(&nearest)
        .filter(|(_, d)| **d <= limit)
        .map(|(p, _)| *p)
        .collect()
}

/// A slab's points `[s, t, z]` as its section at `s0`, in `(t, z)`: each side's taper
/// along the axis taken out. Each side wall's cap (the points within `cap` of its
/// lateral extreme) is fitted as `t = a + b (s - s0) + c dz + d dz^2`, and the side's
/// points are moved by `-b (s - s0)`, scaled by their share of the side's half width
/// (the section shrinks or grows about its middle). The hull of a thick slab across a
/// trunk that narrows is that of its wide end: a lamb's rump slab, 48 mm thick where
/// the width fell by 0.47 m per metre, was read 2.7 % wide. A side whose cap is too
/// small to fit (fewer than eight points) or spans too little of the slab (under half
/// its length) keeps its points as they are.
pub fn untapered(points: &[Sz], s0: f64, cap: f64) -> Vec<[f64; 2]> {
    let t = || points.iter().map(|p| p[1]);
    let (lo, hi) = (kth_smallest(t(), 2), kth_largest(t(), 2));
    let mid = 0.5 * (lo + hi);
    let s = || points.iter().map(|p| p[0]);
    let length = kth_largest(s(), 2) - kth_smallest(s(), 2);
    // Outward slope of each side: [right (t < mid), left].
    let slope = |side: f64| -> f64 {
        let out = |p: &Sz| side * (p[1] - mid);
        let extreme = kth_largest(points.iter().map(out), 2);
        let cap_pts: Vec<&Sz> = points.iter().filter(|p| out(p) >= extreme - cap).collect();
        if cap_pts.len() < 8 {
            return 0.0;
        }
        let cs = || cap_pts.iter().map(|p| p[0]);
        if kth_largest(cs(), 1) - kth_smallest(cs(), 1) < 0.5 * length {
            return 0.0;
        }
        let z0 = cap_pts.iter().map(|p| p[2]).sum::<f64>() / cap_pts.len() as f64;
        let rows: Vec<([f64; 4], f64)> = cap_pts
            .iter()
            .map(|p| {
                let dz = p[2] - z0;
                ([1.0, p[0] - s0, dz, dz * dz], out(p))
            })
            .collect();
        trimmed_fit::<4>(&rows).map_or(0.0, |(c, _)| c[1])
    };
    let slopes = [slope(-1.0), slope(1.0)];
    let half = 0.5 * (hi - lo);
    points
        .iter()
        .map(|p| {
            let side = usize::from(p[1] > mid);
            let share = ((p[1] - mid).abs() / half.max(1e-9)).min(1.0);
            let sign = if side == 1 { 1.0 } else { -1.0 };
            [p[1] - sign * share * slopes[side] * (p[0] - s0), p[2]]
        })
        .collect()
}

/// Fraction of [`COVERAGE_BINS`] direction sectors around the bounding-box centre that
/// hold a point.
pub fn coverage(points: &[[f64; 2]]) -> f64 {
    if points.is_empty() {
        return 0.0;
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let c = [(lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5];
    let mut bins = [false; COVERAGE_BINS];
    for p in points {
        let a = (p[1] - c[1]).atan2(p[0] - c[0]);
        let k = ((a + std::f64::consts::PI) / std::f64::consts::TAU * COVERAGE_BINS as f64).floor()
            as usize;
        bins[k.min(COVERAGE_BINS - 1)] = true;
    }
    bins.iter().filter(|b| **b).count() as f64 / COVERAGE_BINS as f64
}

/// Agreement asked of the two midline estimates of a one-sided section (the top's
/// vertex and the chest floor's), fraction of the seen half width.
pub const MIDLINE_TOLERANCE: f64 = 0.1;

/// The section mirrored across its dorsal midline, when the section gives a midline
/// that can be trusted (see the module docs); `None` otherwise. `floor_t`: the `t` of the
/// section's lowest point when it was seen as a minimum (points on both of its sides).
/// Returns the completed points and the mirror line's `t`.
///
/// The midline is the vertex of a parabola fitted to the top [`TOP_BAND`] of the
/// section (the highest single point wanders over the flat top with the noise), and is
/// used only when
/// - seen points bracket it in that band (the top of the back was seen past its crest),
/// - the chest floor, the other end of the midline on a symmetric body, lies within
///   [`MIDLINE_TOLERANCE`] of the seen half width of it, and
/// - the seen side's wall is a true extreme: a concave vertex among the points, below
///   the top band (the half section was seen down past its widest point).
pub fn mirror_completed(points: &[[f64; 2]], floor_t: Option<f64>) -> Option<(Vec<[f64; 2]>, f64)> {
    use super::profile::cap_vertex;
    let top = points
        .iter()
        .map(|p| p[1])
        .fold(f64::NEG_INFINITY, f64::max);
    let bottom = points.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
    if top <= bottom || !top.is_finite() {
        return None;
    }
    let band = TOP_BAND * (top - bottom);
    let ([t_mid, _], _, inside) = cap_vertex(points, band)?;
    if !inside {
        return None;
    }
    let (lo, hi) = points
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), p| {
            (a.min(p[0]), b.max(p[0]))
        });
    let reach = 0.05 * (hi - lo);
    let near_top = || points.iter().filter(|p| p[1] >= top - band);
    let left = near_top().any(|p| p[0] < t_mid - reach);
    let right = near_top().any(|p| p[0] > t_mid + reach);
    if !(left && right) {
        return None;
    }
    if (floor_t? - t_mid).abs() > MIDLINE_TOLERANCE * (hi - t_mid).max(t_mid - lo) {
        return None;
    }
    // A seen side wall: a concave vertex among the points, below the top band (on a
    // section seen from one side, only the seen side can have one).
    let wall = |sign: f64| {
        let side: Vec<[f64; 2]> = points.iter().map(|p| [p[1], sign * p[0]]).collect();
        let half = if sign > 0.0 { hi - t_mid } else { t_mid - lo };
        matches!(cap_vertex(&side, 0.1 * half), Some(([z, _], _, true)) if z < top - band)
    };
    if !(wall(1.0) || wall(-1.0)) {
        return None;
    }
    let mut out = points.to_vec();
    out.extend(points.iter().map(|p| [2.0 * t_mid - p[0], p[1]]));
    Some((out, t_mid))
}

/// Fraction of a section's seen height, from its lowest point up, whose points
/// [`underside_floor`]'s ellipse fits.
pub const FLOOR_FIT_HEIGHT: f64 = 0.5;

/// Fraction of a section's seen height, from its lowest point up, that
/// [`underside_floor`] compares the ellipse and the superellipse on: deeper than the
/// ellipse's own fit, so that the walls above the bottom corners say how square the
/// section is.
pub const SQUARENESS_FIT_HEIGHT: f64 = 0.65;

/// Least departure of the fitted superellipse's exponent from the ellipse's 2 for
/// [`underside_floor`] to take its bottom (the exponent fitted to a seen elliptic
/// section scatters by about 0.1).
pub const SQUARENESS_MIN: f64 = 0.3;

/// How much lower the superellipse's Bayesian information criterion must be than the
/// ellipse's for [`underside_floor`] to take it: 2, "positive evidence" on Kass and
/// Raftery's scale (1995). With the 25-70 points of a rig's section, a smaller margin
/// let a calf's elliptic chest (seed 5) pass for a squarer one, its floor 11 mm high.
pub const SQUARENESS_EVIDENCE: f64 = 2.0;

/// Bounds of the superellipse exponent [`underside_floor`] fits (2: an ellipse;
/// larger: squarer; smaller: a keel).
pub const SQUARENESS_RANGE: [f64; 2] = [1.5, 5.0];

/// Furthest [`underside_floor`] may place the floor below the section's lowest seen
/// points, fraction of the seen height: a wider unseen gap is not bridged.
pub const FLOOR_REACH: f64 = 0.12;

/// The lowest point `(t, z)` of a section whose underside was not seen between two side
/// views: the bottom of the ellipse (axes along `t` and `z`) fitted to the lower
/// [`FLOOR_FIT_HEIGHT`] of the section, or of a superellipse where the section is
/// squarer (or more keeled) than that. `None` unless the bottom has seen points on both
/// of its sides and lies at most [`FLOOR_REACH`] below the lowest of them (and not
/// above them, but for 2 % of the seen height of noise).
///
/// The views of a rig graze the underside of the chest, and its lowest points stop a
/// few centimetres above the floor. A parabola fitted to the points about the bottom
/// places its vertex too low there (the section steepens away from its bottom, the
/// parabola does not); an ellipse follows the section's curvature from the bottom up
/// to its widest point. Its fit is algebraic, `t^2 + A t + B z^2 + C z + D = 0` by
/// least squares, trimmed twice at three robust deviations (1.4826 MAD).
///
/// A squarer section (a woolly sheep's, whose flat underside turns sharply into its
/// walls) holds its width lower down than an ellipse, and the ellipse through its walls
/// and bottom corners bottoms out below it. So the lower [`SQUARENESS_FIT_HEIGHT`] of
/// the section is also fitted by `|t - t0|^n / a^n + |z - z0|^n / b^n = 1`
/// ([`fit_superellipse`]) twice, with `n = 2` and with `n` free within
/// [`SQUARENESS_RANGE`]; the free exponent's bottom is taken when it fits better by the
/// Bayesian information criterion (its extra parameter costs `ln m` for `m` points) by
/// [`SQUARENESS_EVIDENCE`] and departs from 2 by at least [`SQUARENESS_MIN`]. On the
/// loft trunk's sheep (exponent 2.5 below) the ellipse put the chest floor 15 mm low
/// (4 % of the depth) and often beyond [`FLOOR_REACH`]; the ellipse trunk, whose
/// sections are ellipses, keeps its ellipse.
pub fn underside_floor(points: &[[f64; 2]]) -> Option<[f64; 2]> {
    let (ellipse, lower) = ellipse_bottom(points)?;
    let height = ellipse.height;
    let floor = squarer_bottom(points, &ellipse)
        .map_or(ellipse.floor, |s| [s.centre[0], s.centre[1] - s.half[1]]);
    let seen_left = lower.iter().any(|p| p[0] < floor[0]);
    let seen_right = lower.iter().any(|p| p[0] > floor[0]);
    let lowest = kth_smallest(lower.iter().map(|p| p[1]), 2);
    let bridged = floor[1] <= lowest + 0.02 * height && floor[1] >= lowest - FLOOR_REACH * height;
    (seen_left && seen_right && bridged && floor.iter().all(|v| v.is_finite())).then_some(floor)
}

/// The algebraic ellipse of [`underside_floor`]: its bottom, centre and half axes, and
/// the lowest point and seen height of the section it was fitted to.
struct EllipseFit {
    floor: [f64; 2],
    centre: [f64; 2],
    half: [f64; 2],
    lowest: f64,
    height: f64,
}

/// The ellipse fitted to the lower [`FLOOR_FIT_HEIGHT`] of a section, with those points.
fn ellipse_bottom(points: &[[f64; 2]]) -> Option<(EllipseFit, Vec<[f64; 2]>)> {
    use nalgebra::{Matrix4, Vector4};
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let height = hi[1] - lo[1];
    if !(height > 0.0 && hi[0] > lo[0]) {
        return None;
    }
    let lower: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[1] <= lo[1] + FLOOR_FIT_HEIGHT * height)
        .collect();
    if lower.len() < 12 {
        return None;
    }
    // Centred and scaled for a well-conditioned system.
    let n = lower.len() as f64;
    let c = [
        lower.iter().map(|p| p[0]).sum::<f64>() / n,
        lower.iter().map(|p| p[1]).sum::<f64>() / n,
    ];
    let scale = 0.5 * (hi[0] - lo[0]);
    let rows: Vec<(Vector4<f64>, f64)> = lower
        .iter()
        .map(|p| {
            let (u, w) = ((p[0] - c[0]) / scale, (p[1] - c[1]) / scale);
            (Vector4::new(u, w * w, w, 1.0), -u * u)
        })
        .collect();
    let solve = |keep: &[bool]| -> Option<Vector4<f64>> {
        let mut a = Matrix4::<f64>::zeros();
        let mut b = Vector4::<f64>::zeros();
        let mut used = 0;
        for ((x, y), k) in rows.iter().zip(keep) {
            if *k {
                a += x * x.transpose();
                b += x * *y;
                used += 1;
            }
        }
        if used < 8 {
            return None;
        }
        a.cholesky().map(|ch| ch.solve(&b))
    };
    let mut keep = vec![true; rows.len()];
    let mut coef = solve(&keep)?;
    for _ in 0..2 {
        let res: Vec<f64> = rows.iter().map(|(x, y)| (x.dot(&coef) - y).abs()).collect();
        let mut sorted = res.clone();
        let mid = sorted.len() / 2;
        let median = *sorted.select_nth_unstable_by(mid, f64::total_cmp).1;
        let limit = 3.0 * 1.4826 * median.max(1e-9);
        keep = res.iter().map(|r| *r <= limit).collect();
        coef = solve(&keep)?;
    }
    let (a, b, cz, d) = (coef[0], coef[1], coef[2], coef[3]);
    if b.is_nan() || b <= 0.0 {
        return None;
    }
    // (u - u0)^2 + B (w - w0)^2 = r: the half depth is sqrt(r / B).
    let (u0, w0) = (-0.5 * a, -0.5 * cz / b);
    let r = u0 * u0 + b * w0 * w0 - d;
    if r.is_nan() || r <= 0.0 {
        return None;
    }
    let half = [scale * r.sqrt(), scale * (r / b).sqrt()];
    let centre = [c[0] + scale * u0, c[1] + scale * w0];
    let floor = [centre[0], centre[1] - half[1]];
    Some((
        EllipseFit {
            floor,
            centre,
            half,
            lowest: lo[1],
            height,
        },
        lower,
    ))
}

/// A superellipse `|t - t0|^n / a^n + |z - z0|^n / b^n = 1`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Superellipse {
    /// `(t0, z0)`.
    pub centre: [f64; 2],
    /// `(a, b)`.
    pub half: [f64; 2],
    /// The exponent `n`.
    pub n: f64,
}

impl Superellipse {
    /// The first-order (Sampson) distance of `p` from the curve: the implicit
    /// function's value over the length of its gradient.
    pub fn distance(&self, p: &[f64; 2]) -> f64 {
        let u = (p[0] - self.centre[0]).abs() / self.half[0];
        let w = (p[1] - self.centre[1]).abs() / self.half[1];
        let (u, w) = (u.max(1e-9), w.max(1e-9));
        let (pu, pw) = (u.powf(self.n - 1.0), w.powf(self.n - 1.0));
        let f = pu * u + pw * w - 1.0;
        f / (self.n * (pu / self.half[0]).hypot(pw / self.half[1]))
    }

    fn params(&self) -> [f64; 5] {
        [
            self.centre[0],
            self.centre[1],
            self.half[0],
            self.half[1],
            self.n,
        ]
    }

    fn from_params(p: &[f64; 5]) -> Superellipse {
        Superellipse {
            centre: [p[0], p[1]],
            half: [p[2], p[3]],
            n: p[4],
        }
    }
}

/// The superellipse through `points` nearest `start`: Levenberg-Marquardt on the
/// [`Superellipse::distance`]s (numerical derivatives), the exponent held at `start.n`
/// unless `free_n`, then kept within [`SQUARENESS_RANGE`]; trimmed twice at three
/// robust deviations (1.4826 MAD), like the ellipse. `None` with fewer than eight
/// points (or kept points).
pub fn fit_superellipse(
    points: &[[f64; 2]],
    start: Superellipse,
    free_n: bool,
) -> Option<Superellipse> {
    use nalgebra::{SMatrix, SVector};
    if points.len() < 8 {
        return None;
    }
    let k = if free_n { 5 } else { 4 };
    let scale = start.half[0].max(start.half[1]);
    let cost = |s: &Superellipse, keep: &[bool]| -> f64 {
        points
            .iter()
            .zip(keep)
            .filter(|(_, k)| **k)
            .map(|(p, _)| s.distance(p).powi(2))
            .sum()
    };
    let bounded = |p: &mut [f64; 5]| {
        p[2] = p[2].max(1e-3 * scale);
        p[3] = p[3].max(1e-3 * scale);
        p[4] = p[4].clamp(SQUARENESS_RANGE[0], SQUARENESS_RANGE[1]);
    };
    let mut keep = vec![true; points.len()];
    let mut fit = start;
    for round in 0..3 {
        if round > 0 {
            let res: Vec<f64> = points.iter().map(|p| fit.distance(p).abs()).collect();
            let limit = 3.0 * 1.4826 * median(&res).max(1e-9);
            keep = res.iter().map(|r| *r <= limit).collect();
            if keep.iter().filter(|k| **k).count() < 8 {
                return None;
            }
        }
        let mut lambda = 1e-3;
        let mut now = cost(&fit, &keep);
        for _ in 0..30 {
            let p0 = fit.params();
            let mut jtj = SMatrix::<f64, 5, 5>::zeros();
            let mut jtr = SVector::<f64, 5>::zeros();
            for (p, _) in points.iter().zip(&keep).filter(|(_, k)| **k) {
                let r = fit.distance(p);
                let mut g = SVector::<f64, 5>::zeros();
                for (j, gj) in g.iter_mut().enumerate().take(k) {
                    let h = if j == 4 { 1e-6 } else { 1e-6 * scale };
                    let mut q = p0;
                    q[j] += h;
                    *gj = (Superellipse::from_params(&q).distance(p) - r) / h;
                }
                jtj += g * g.transpose();
                jtr += g * r;
            }
            // A held exponent: its row and column stay zero, its step zero.
            for j in k..5 {
                jtj[(j, j)] = 1.0;
            }
            let mut improved = false;
            while lambda < 1e6 {
                let mut a = jtj;
                for j in 0..k {
                    a[(j, j)] += lambda * jtj[(j, j)].max(1e-12);
                }
                let Some(step) = a.cholesky().map(|c| c.solve(&jtr)) else {
                    lambda *= 10.0;
                    continue;
                };
                let mut q = p0;
                for j in 0..k {
                    q[j] -= step[j];
                }
                bounded(&mut q);
                let trial = Superellipse::from_params(&q);
                let c = cost(&trial, &keep);
                if c.is_finite() && c < now {
                    improved = now - c > 1e-6 * now;
                    fit = trial;
                    now = c;
                    lambda = (lambda * 0.3).max(1e-9);
                    break;
                }
                lambda *= 10.0;
            }
            if !improved {
                break;
            }
        }
    }
    Some(fit)
}

/// The median of `v` (by nearest rank; NaN when empty).
fn median(v: &[f64]) -> f64 {
    let mut sorted = v.to_vec();
    crate::geometry::quantile(&mut sorted, 0.5)
}

/// The superellipse of [`underside_floor`] where the section is squarer (or more
/// keeled) than the ellipse: fitted to its lower [`SQUARENESS_FIT_HEIGHT`] from the
/// ellipse, better than the ellipse through the same points by the Bayesian information
/// criterion ([`SQUARENESS_EVIDENCE`]), its exponent at least [`SQUARENESS_MIN`] from 2.
fn squarer_bottom(points: &[[f64; 2]], ellipse: &EllipseFit) -> Option<Superellipse> {
    let lower: Vec<[f64; 2]> = points
        .iter()
        .copied()
        .filter(|p| p[1] <= ellipse.lowest + SQUARENESS_FIT_HEIGHT * ellipse.height)
        .collect();
    let start = Superellipse {
        centre: ellipse.centre,
        half: ellipse.half,
        n: 2.0,
    };
    let round = fit_superellipse(&lower, start, false)?;
    let square = fit_superellipse(&lower, round, true)?;
    if (square.n - 2.0).abs() < SQUARENESS_MIN {
        return None;
    }
    // Both fits' squared distances over the same points, each clipped at three robust
    // deviations of the ellipse's: the exponent must pay for itself.
    let distances =
        |s: &Superellipse| -> Vec<f64> { lower.iter().map(|p| s.distance(p).abs()).collect() };
    let (d_round, d_square) = (distances(&round), distances(&square));
    let clip = 3.0 * 1.4826 * median(&d_round).max(1e-9);
    let m = lower.len() as f64;
    // m ln(RSS / m) + (extra parameters) ln m, the ellipse's four left out of both.
    let bic = |d: &[f64], extra: f64| {
        let rss: f64 = d.iter().map(|v| v.min(clip).powi(2)).sum();
        m * (rss / m).ln() + extra * m.ln()
    };
    (bic(&d_square, 1.0) + SQUARENESS_EVIDENCE < bic(&d_round, 0.0)).then_some(square)
}

/// Harmonics of the radial fit of [`smooth_perimeter`].
pub const HARMONICS: usize = 6;

/// The perimeter of a section sampled by noisy points, as a tape lies around it: the
/// radius about the bounding-box centre is fitted as a Fourier series of
/// [`HARMONICS`] harmonics in the angle (trimmed least squares, lightly damped), the
/// fitted curve sampled at 720 angles, and the convex hull of the samples measured.
/// Returns the perimeter and the hull (counter-clockwise); `None` when the fit fails.
///
/// The hull of the raw points would lie about two noise deviations outside the surface
/// all round; the fit averages the noise out and bridges short unseen arcs (the
/// underside between two side cameras) smoothly.
pub fn smooth_perimeter(points: &[[f64; 2]]) -> Option<(f64, Vec<[f64; 2]>)> {
    use nalgebra::{SMatrix, SVector};
    const M: usize = 2 * HARMONICS + 1;
    if points.len() < 2 * HARMONICS + 4 {
        return None;
    }
    let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
    for p in points {
        for k in 0..2 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let c = [(lo[0] + hi[0]) * 0.5, (lo[1] + hi[1]) * 0.5];
    let basis = |a: f64| -> SVector<f64, M> {
        let mut row = SVector::<f64, M>::zeros();
        row[0] = 1.0;
        for k in 1..=HARMONICS {
            let (s, co) = (k as f64 * a).sin_cos();
            row[2 * k - 1] = co;
            row[2 * k] = s;
        }
        row
    };
    // Each point's basis row and radius, computed once for every round.
    let rows: Vec<(SVector<f64, M>, f64)> = points
        .iter()
        .map(|p| {
            let (dx, dy) = (p[0] - c[0], p[1] - c[1]);
            (basis(dy.atan2(dx)), dx.hypot(dy))
        })
        .collect();
    let scale = 0.5 * ((hi[0] - lo[0]) + (hi[1] - lo[1])) * 0.5;
    let mut keep = vec![true; rows.len()];
    let mut coef = SVector::<f64, M>::zeros();
    let mut res = Vec::with_capacity(rows.len());
    for round in 0..3 {
        let mut a = SMatrix::<f64, M, M>::zeros();
        let mut b = SVector::<f64, M>::zeros();
        let mut n = 0usize;
        for ((x, r), k) in rows.iter().zip(&keep) {
            if *k {
                for j in 0..M {
                    for i in 0..M {
                        a[(i, j)] += x[i] * x[j];
                    }
                    b[j] += x[j] * *r;
                }
                n += 1;
            }
        }
        if n < M + 2 {
            return None;
        }
        // Damping of the higher harmonics, relative to the data's weight.
        for k in 1..M {
            let order = k.div_ceil(2) as f64;
            a[(k, k)] += 1e-4 * n as f64 * order * order;
        }
        coef = a.cholesky()?.solve(&b);
        if round == 2 {
            break;
        }
        res.clear();
        res.extend(rows.iter().map(|(x, r)| (r - x.dot(&coef)).abs()));
        let mut sorted = res.clone();
        let mid = sorted.len() / 2;
        let median = *sorted.select_nth_unstable_by(mid, f64::total_cmp).1;
        let limit = 2.5 * 1.4826 * median.max(1e-4 * scale.max(1e-3));
        for (k, r) in keep.iter_mut().zip(&res) {
            *k = *r <= limit;
        }
    }
    let samples: Vec<[f64; 2]> = (0..720)
        .map(|i| {
            let a = std::f64::consts::TAU * i as f64 / 720.0 - std::f64::consts::PI;
            let r = basis(a).dot(&coef).max(0.0);
            [c[0] + r * a.cos(), c[1] + r * a.sin()]
        })
        .collect();
    let (perimeter, hull) = convex_hull(&samples);
    Some((perimeter, hull))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An elliptic trunk slab 48 mm thick at `s0 = 0`, its half width `0.15 - taper s`,
    /// half height 0.2, centred at t = 0.01, z = 1.
    fn tapered_slab(taper: f64) -> Vec<Sz> {
        let mut pts = Vec::new();
        for i in 0..=12 {
            let s = -0.024 + 0.004 * f64::from(i);
            let a = 0.15 - taper * s;
            for k in 0..120 {
                let w = std::f64::consts::TAU * f64::from(k) / 120.0;
                pts.push([s, 0.01 + a * w.cos(), 1.0 + 0.2 * w.sin()]);
            }
        }
        pts
    }

    #[test]
    fn a_tapering_slab_is_read_at_its_middle() {
        let width = |pts: &[[f64; 2]]| {
            let t = || pts.iter().map(|p| p[0]);
            t().fold(f64::NEG_INFINITY, f64::max) - t().fold(f64::INFINITY, f64::min)
        };
        for taper in [0.0, 0.25, -0.4] {
            let slab = tapered_slab(taper);
            let raw: Vec<[f64; 2]> = slab.iter().map(|p| [p[1], p[2]]).collect();
            let read = untapered(&slab, 0.0, 0.15 * 0.15);
            // The raw hull is that of the slab's wide end; the untapered one the middle's.
            assert!(
                (width(&raw) - (0.3 + 2.0 * 0.024 * taper.abs())).abs() < 1e-6,
                "taper {taper}: raw {}",
                width(&raw)
            );
            assert!(
                (width(&read) - 0.3).abs() < 5e-4,
                "taper {taper}: {}",
                width(&read)
            );
        }
    }

    fn ellipse(a: f64, b: f64, n: usize, from: f64, to: f64) -> Vec<[f64; 2]> {
        (0..n)
            .map(|k| {
                let t = from + (to - from) * k as f64 / (n - 1) as f64;
                [a * t.cos(), 1.0 + b * t.sin()]
            })
            .collect()
    }

    #[test]
    fn a_stray_under_the_section_is_dropped_and_the_skin_kept() {
        // A chest 0.5 m wide and 0.4 m deep, points 1 cm apart, with a mixed pixel
        // 14 cm under it and a pair of points 2 cm apart 10 cm beside it.
        let n = 180;
        let mut chest = ellipse(
            0.25,
            0.2,
            n,
            0.0,
            std::f64::consts::TAU * (n - 1) as f64 / n as f64,
        );
        let skin = chest.clone();
        chest.push([0.1, 0.66]);
        chest.push([0.35, 1.0]);
        chest.push([0.35, 1.02]);
        let kept = without_strays(&chest);
        assert_eq!(&kept[..n], &skin[..], "the skin is kept");
        assert_eq!(
            kept.len(),
            n + 2,
            "only the lone point goes: {:?}",
            &kept[n..]
        );
        assert!(!kept.contains(&[0.1, 0.66]));
        assert_eq!(without_strays(&[[0.0, 0.0], [5.0, 5.0]]).len(), 2);
    }

    #[test]
    fn hull_perimeter_of_a_circle_and_a_square() {
        let c = ellipse(0.3, 0.3, 2000, 0.0, std::f64::consts::TAU);
        let (p, hull) = convex_hull(&c);
        assert!((p - std::f64::consts::TAU * 0.3).abs() < 1e-5, "{p}");
        assert!(hull.len() > 1000);
        let sq = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0], [0.5, 0.5]];
        assert!((convex_hull(&sq).0 - 4.0).abs() < 1e-12);
        assert_eq!(convex_hull(&[[1.0, 1.0]]).0, 0.0);
    }

    #[test]
    fn smooth_perimeter_of_a_noisy_ellipse_with_a_gap() {
        use std::f64::consts::PI;
        let (a, b) = (0.3, 0.4);
        let want = crate::camera::truth::ellipse_perimeter(a, b);
        // Seen all round but the bottom 30 degrees, with +-8 mm radial noise.
        let pts: Vec<[f64; 2]> = (0..600)
            .map(|k| {
                let t = -PI / 2.0 + PI / 12.0 + (2.0 * PI - PI / 6.0) * k as f64 / 599.0;
                let n = 0.008 * ((k as f64 * 7.31).sin());
                [(a + n) * t.cos(), 1.0 + (b + n) * t.sin()]
            })
            .collect();
        let raw = convex_hull(&pts).0;
        let (got, _) = smooth_perimeter(&pts).expect("fits");
        assert!(
            (got - want).abs() / want < 0.004,
            "{got} vs {want} (raw hull {raw})"
        );
        assert!((raw - want) / want > 0.01);
        assert!(smooth_perimeter(&pts[..5]).is_none());
    }

    #[test]
    fn underside_floor_bridges_an_unseen_underside() {
        use std::f64::consts::PI;
        let (a, b) = (0.25, 0.35);
        // Seen all round but 25 degrees either side of the bottom, +-4 mm radial noise.
        let pts: Vec<[f64; 2]> = (0..800)
            .map(|k| {
                let t = -PI / 2.0
                    + 25f64.to_radians()
                    + (2.0 * PI - 50f64.to_radians()) * k as f64 / 799.0;
                let n = 0.004 * ((k as f64 * 7.31).sin());
                [0.05 + (a + n) * t.cos(), 1.0 + (b + n) * t.sin()]
            })
            .collect();
        let lowest = pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        let want = 1.0 - b;
        assert!(lowest - want > 0.02, "the bottom is not seen");
        let [t, z] = underside_floor(&pts).expect("bridged");
        assert!((z - want).abs() < 0.003, "{z} vs {want}");
        assert!((t - 0.05).abs() < 0.01, "{t}");
        // One side only (t > 0.05): the bottom has no seen points on its other side.
        let half: Vec<[f64; 2]> = pts.iter().copied().filter(|p| p[0] > 0.06).collect();
        assert!(underside_floor(&half).is_none());
        assert!(underside_floor(&pts[..5]).is_none());
    }

    /// A superellipse section of half axes `(0.2, 0.3)` about `(0, 1)`, seen all round
    /// but 30 degrees either side of the bottom, with +-3 mm of radial noise.
    fn superellipse_section(n: f64) -> Vec<[f64; 2]> {
        use std::f64::consts::PI;
        let (a, b) = (0.2, 0.3);
        let at = |th: f64| {
            let (s, c) = th.sin_cos();
            let p = |v: f64| v.signum() * v.abs().powf(2.0 / n);
            [a * p(c), 1.0 + b * p(s)]
        };
        (0..900)
            .map(|k| {
                let th = -PI / 2.0
                    + 30f64.to_radians()
                    + (2.0 * PI - 60f64.to_radians()) * k as f64 / 899.0;
                let e = 0.003 * (k as f64 * 7.31).sin();
                let q = at(th);
                let r = (q[0].hypot(q[1] - 1.0)).max(1e-9);
                [q[0] * (1.0 + e / r), 1.0 + (q[1] - 1.0) * (1.0 + e / r)]
            })
            .collect()
    }

    #[test]
    fn a_keeled_section_is_bridged_by_its_superellipse() {
        let pts = superellipse_section(1.6);
        let want = 0.7;
        // The ellipse alone stops short of the keel; the superellipse reaches it.
        let (ellipse, _) = ellipse_bottom(&pts).expect("an ellipse");
        assert!(ellipse.floor[1] > want + 0.008, "{:?}", ellipse.floor);
        let [_, z] = underside_floor(&pts).expect("bridged");
        assert!((z - want).abs() < 0.004, "{z} vs {want}");
    }

    #[test]
    fn a_squarer_section_is_bridged_by_its_superellipse() {
        let (b, n) = (0.3, 2.6);
        let pts = superellipse_section(n);
        let want = 1.0 - b;
        let lowest = pts.iter().map(|p| p[1]).fold(f64::INFINITY, f64::min);
        assert!(lowest - want > 0.01, "the bottom is not seen");
        // The ellipse alone bottoms out well below the flat underside.
        let (ellipse, _) = ellipse_bottom(&pts).expect("an ellipse");
        assert!(ellipse.floor[1] < want - 0.008, "{:?}", ellipse.floor);
        let [t, z] = underside_floor(&pts).expect("bridged");
        assert!((z - want).abs() < 0.004, "{z} vs {want}");
        assert!(t.abs() < 0.01, "{t}");
        // The free exponent comes back.
        let start = Superellipse {
            centre: ellipse.centre,
            half: ellipse.half,
            n: 2.0,
        };
        let fit = fit_superellipse(&pts, start, true).expect("a fit");
        assert!((fit.n - n).abs() < 0.15, "{fit:?}");
        // An elliptic section keeps its ellipse: the exponent does not pay for itself.
        let round = superellipse_section(2.0);
        let (ellipse, _) = ellipse_bottom(&round).expect("an ellipse");
        assert!(squarer_bottom(&round, &ellipse).is_none());
    }

    #[test]
    fn coverage_of_full_and_half_sections() {
        use std::f64::consts::PI;
        let full = ellipse(0.3, 0.4, 500, 0.0, 2.0 * PI);
        assert!(coverage(&full) > 0.97);
        // The near side (t < 0) from above the top to below the bottom.
        let half = ellipse(0.3, 0.4, 500, 0.45 * PI, 1.55 * PI);
        let c = coverage(&half);
        assert!(c > 0.4 && c < 0.75, "{c}");
    }

    #[test]
    fn mirroring_a_half_section_restores_its_perimeter() {
        use std::f64::consts::PI;
        let (a, b) = (0.3, 0.4);
        let half = ellipse(a, b, 4000, 0.4 * PI, 1.6 * PI);
        let (done, t_mid) = mirror_completed(&half, Some(0.0)).expect("top bracketed");
        assert!(t_mid.abs() < 1e-3);
        let want = crate::camera::truth::ellipse_perimeter(a, b);
        let got = convex_hull(&done).0;
        assert!((got - want).abs() / want < 5e-4, "{got} vs {want}");
        // Seen only below the top: no completion.
        let low = ellipse(a, b, 400, 0.7 * PI, 1.6 * PI);
        assert!(mirror_completed(&low, Some(0.0)).is_none());
        // A chest floor off the midline, or not seen as a minimum: no completion.
        assert!(mirror_completed(&half, Some(0.1)).is_none());
        assert!(mirror_completed(&half, None).is_none());
        // Seen only above the widest point (no side wall): no completion.
        let top_only = ellipse(a, b, 4000, 0.1 * PI, 0.9 * PI);
        assert!(mirror_completed(&top_only, Some(0.0)).is_none());
    }
}
