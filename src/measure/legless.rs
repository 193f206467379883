//! The fallback for an animal without legs in the cloud (cropped above them by another
//! tool, or hidden): the windows the measurer places from the leg columns are placed
//! from the trunk's own shape instead.
//!
//! 1. The upper body (points above half the animal's height) is binned along the body
//!    axis ([`BIN_M`]); a bin's width is its lateral extent (2nd to 98th percentile).
//! 2. The trunk is the longest run of bins at least [`TRUNK_WIDTH`] of the wide bins'
//!    width (the 90th percentile), one narrow bin allowed inside: the neck and head in
//!    front and the tapering rump end behind are narrower.
//! 3. The head end is the end with more of the upper body beyond the trunk (neck and
//!    head); its support is the contrast between the two ends.
//! 4. Virtual leg columns stand where the legs joined the trunk, found from the trunk's
//!    underside ([`junctions`]): around a leg's top the trunk was seen (by the cameras, or
//!    kept by the tool that cut the legs away) only above the leg, so the trunk's lowest
//!    points rise there in a notch above the underside's convex outline. A junction not
//!    seen falls back to body proportion (the front legs' centre [`FRONT_FROM_END`] of
//!    the trunk length behind its front end, the hind legs' [`HIND_FROM_END`] ahead of
//!    its rear end, [`LEG_WIDTH`] of the trunk length thick: the means over the
//!    simulator's builds, both trunk families and the mesh cow), good enough for the
//!    heights' search windows but not for a section: the dimensions taken at that
//!    junction (chest depth, chest width and heart girth at the front, rump width at the
//!    hind, body length at either) are then NaN. The measurement's confidence is
//!    multiplied by [`LEGLESS_CONFIDENCE`] and a note says how each column was placed.

use super::profile::{kth_largest, kth_smallest, Column, Sz};

/// Bin width along the axis, metres.
pub const BIN_M: f64 = 0.02;
/// A trunk bin is at least this fraction of the wide bins' width.
pub const TRUNK_WIDTH: f64 = 0.6;
/// Front legs' centre behind the trunk's front end, trunk lengths.
pub const FRONT_FROM_END: f64 = 0.19;
/// Hind legs' centre ahead of the trunk's rear end, trunk lengths.
pub const HIND_FROM_END: f64 = 0.17;
/// Thickness of a virtual leg column along the axis, trunk lengths.
pub const LEG_WIDTH: f64 = 0.11;
/// Confidence factor of a measurement whose windows come from the trunk alone.
pub const LEGLESS_CONFIDENCE: f64 = 0.6;
/// Fewest points in a bin for its width to count.
const MIN_BIN_POINTS: usize = 5;

/// What the trunk gave: the virtual front and hind columns (in the body frame as given,
/// before any flip), which end is the head (+1: towards +s) and how clearly.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrunkLegs {
    pub front: Column,
    pub hind: Column,
    pub head_sign: f64,
    pub head_support: f64,
    /// The trunk's extent along the axis, metres.
    pub trunk: (f64, f64),
    /// Whether the front and the hind column stand where the underside shows the legs'
    /// junction ([`junctions`]); false: placed by body proportion only.
    pub found: [bool; 2],
}

/// The virtual leg columns of a legless animal `body` (body frame, `height` its height);
/// `None` when no trunk run of at least five bins is found.
pub fn trunk_legs(body: &[Sz], height: f64) -> Option<TrunkLegs> {
    let upper: Vec<&Sz> = body.iter().filter(|p| p[2] > 0.5 * height).collect();
    let s_lo = kth_smallest(upper.iter().map(|p| p[0]), 3);
    let s_hi = kth_largest(upper.iter().map(|p| p[0]), 3);
    if !(s_lo.is_finite() && s_hi.is_finite() && s_hi > s_lo) {
        return None;
    }
    let bins = ((s_hi - s_lo) / BIN_M).ceil() as usize + 1;
    let mut by_bin: Vec<Vec<f64>> = vec![Vec::new(); bins];
    for p in &upper {
        let b = ((p[0] - s_lo) / BIN_M).floor();
        if b >= 0.0 && (b as usize) < bins {
            by_bin[b as usize].push(p[1]);
        }
    }
    let widths: Vec<f64> = by_bin
        .iter()
        .map(|t| {
            if t.len() < MIN_BIN_POINTS {
                return 0.0;
            }
            let n = t.len();
            let k = ((0.02 * n as f64).round() as usize).max(1);
            kth_largest(t.iter().copied(), k) - kth_smallest(t.iter().copied(), k)
        })
        .collect();
    let mut sorted = widths.clone();
    sorted.sort_by(f64::total_cmp);
    let wide = sorted[((sorted.len() - 1) as f64 * 0.9).round() as usize];
    let ok: Vec<bool> = widths
        .iter()
        .map(|&w| w > 0.0 && w >= TRUNK_WIDTH * wide)
        .collect();
    // The longest run, one narrow bin allowed inside.
    let mut best = (0usize, 0usize, 0usize);
    let mut i = 0;
    while i < ok.len() {
        if !ok[i] {
            i += 1;
            continue;
        }
        let mut j = i;
        while j + 1 < ok.len() && (ok[j + 1] || (j + 2 < ok.len() && ok[j + 2])) {
            j += 1;
        }
        if j - i + 1 > best.0 {
            best = (j - i + 1, i, j);
        }
        i = j + 1;
    }
    if best.0 < 5 {
        return None;
    }
    let a = s_lo + best.1 as f64 * BIN_M;
    let b = s_lo + (best.2 + 1) as f64 * BIN_M;
    let length = b - a;
    let beyond_hi = upper.iter().filter(|p| p[0] > b).count() as f64;
    let beyond_lo = upper.iter().filter(|p| p[0] < a).count() as f64;
    let head_sign = if beyond_hi >= beyond_lo { 1.0 } else { -1.0 };
    let head_support = if beyond_hi + beyond_lo > 0.0 {
        ((beyond_hi - beyond_lo).abs() / (beyond_hi + beyond_lo) / 0.5).min(1.0)
    } else {
        0.0
    };
    let half = 0.5 * LEG_WIDTH * length;
    let column = |c: f64| Column {
        s_min: c - half,
        s_max: c + half,
        points: 0,
    };
    let (front_c, hind_c) = if head_sign > 0.0 {
        (b - FRONT_FROM_END * length, a + HIND_FROM_END * length)
    } else {
        (a + FRONT_FROM_END * length, b - HIND_FROM_END * length)
    };
    let [lo_j, hi_j] = match junctions(body, (a, b), height) {
        // Two junctions nearer than legs stand (as the leg columns must be: a fifth of the
        // height apart) are not the legs' (a trunk seen in part): neither is used.
        [Some(l), Some(h)] if h.centre() - l.centre() < MIN_JUNCTION_GAP * height => [None, None],
        found => found,
    };
    let (front_j, hind_j) = if head_sign > 0.0 {
        (hi_j, lo_j)
    } else {
        (lo_j, hi_j)
    };
    Some(TrunkLegs {
        front: front_j.unwrap_or_else(|| column(front_c)),
        hind: hind_j.unwrap_or_else(|| column(hind_c)),
        head_sign,
        head_support,
        trunk: (a, b),
        found: [front_j.is_some(), hind_j.is_some()],
    })
}

/// Front and hind junctions at least this far apart along the body (fraction of the
/// animal's height; the leg columns' own rule).
pub const MIN_JUNCTION_GAP: f64 = 0.2;

/// A junction's notch rises at least this far (fraction of the animal's height) above
/// the underside's lower hull.
pub const NOTCH_MIN: f64 = 0.03;
/// A junction spans the bins about the notch's peak that rise at least this share of
/// the peak's rise.
pub const NOTCH_SHARE: f64 = 0.33;

/// Where the legs joined the trunk, from the trunk's underside: the cameras (or the
/// tool that cut them away) saw the trunk's underside around each leg's top only above
/// the leg, so the lowest trunk point along the axis rises there in a notch above the
/// underside's smooth, convex outline. The underside (the 2nd lowest point of each
/// [`BIN_M`] bin of the trunk `trunk`, a running median of three) is compared with its
/// lower convex hull; in each half of the trunk the highest rise above the hull, when it
/// is at least [`NOTCH_MIN`] of `height`, is a junction, spanning the bins about it that
/// rise at least [`NOTCH_SHARE`] of it. Returns the columns towards `-s` and `+s`.
pub fn junctions(body: &[Sz], trunk: (f64, f64), height: f64) -> [Option<Column>; 2] {
    let (a, b) = trunk;
    if !(b > a && height > 0.0) {
        return [None, None];
    }
    let bins = ((b - a) / BIN_M).ceil() as usize;
    let mut by_bin: Vec<Vec<f64>> = vec![Vec::new(); bins];
    for p in body {
        let k = ((p[0] - a) / BIN_M).floor();
        if k >= 0.0 && (k as usize) < bins {
            by_bin[k as usize].push(p[2]);
        }
    }
    let low: Vec<Option<f64>> = by_bin
        .iter()
        .map(|z| (z.len() >= MIN_BIN_POINTS).then(|| kth_smallest(z.iter().copied(), 2)))
        .collect();
    // A running median of three (of the bins that have one).
    let smooth: Vec<Option<f64>> = (0..bins)
        .map(|i| {
            let mut w: Vec<f64> = (i.saturating_sub(1)..(i + 2).min(bins))
                .filter_map(|j| low[j])
                .collect();
            low[i]?;
            w.sort_by(f64::total_cmp);
            Some(w[w.len() / 2])
        })
        .collect();
    let pts: Vec<[f64; 2]> = smooth
        .iter()
        .enumerate()
        .filter_map(|(i, z)| z.map(|z| [a + (i as f64 + 0.5) * BIN_M, z]))
        .collect();
    if pts.len() < 5 {
        return [None, None];
    }
    // The lower convex hull (monotone chain; the points are sorted along s).
    let mut hull: Vec<[f64; 2]> = Vec::new();
    for p in &pts {
        while hull.len() >= 2 {
            let (o, q) = (hull[hull.len() - 2], hull[hull.len() - 1]);
            if (q[0] - o[0]) * (p[1] - o[1]) - (q[1] - o[1]) * (p[0] - o[0]) <= 0.0 {
                hull.pop();
            } else {
                break;
            }
        }
        hull.push(*p);
    }
    let under = |s: f64| -> f64 {
        let i = hull
            .windows(2)
            .position(|w| s >= w[0][0] && s <= w[1][0])
            .unwrap_or(0);
        match (hull.get(i), hull.get(i + 1)) {
            (Some(p), Some(q)) if q[0] > p[0] => p[1] + (q[1] - p[1]) * (s - p[0]) / (q[0] - p[0]),
            (Some(p), _) => p[1],
            _ => f64::NAN,
        }
    };
    let rise: Vec<f64> = (0..bins)
        .map(|i| {
            smooth[i].map_or(0.0, |z| {
                let r = z - under(a + (i as f64 + 0.5) * BIN_M);
                if r.is_finite() {
                    r
                } else {
                    0.0
                }
            })
        })
        .collect();
    let half = |range: std::ops::Range<usize>| -> Option<Column> {
        let peak = range.clone().max_by(|&i, &j| rise[i].total_cmp(&rise[j]))?;
        if rise[peak] < NOTCH_MIN * height {
            return None;
        }
        let keep = NOTCH_SHARE * rise[peak];
        let mut lo = peak;
        while lo > range.start && rise[lo - 1] >= keep {
            lo -= 1;
        }
        let mut hi = peak;
        while hi + 1 < range.end && rise[hi + 1] >= keep {
            hi += 1;
        }
        let points = (lo..=hi).map(|i| by_bin[i].len()).sum();
        Some(Column {
            s_min: a + lo as f64 * BIN_M,
            s_max: a + (hi + 1) as f64 * BIN_M,
            points,
        })
    };
    let mid = bins / 2;
    [half(0..mid), half(mid..bins)]
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A wide box trunk from s = -1 to 1 with a narrow neck and head from 1 to 1.6.
    #[test]
    fn a_trunk_with_a_neck_gives_columns_near_its_ends() {
        let mut body = Vec::new();
        let mut s = -1.0;
        while s < 1.6 {
            let half = if s < 1.0 { 0.3 } else { 0.1 };
            let mut t = -half;
            while t <= half {
                body.push([s, t, 1.2]);
                body.push([s, t, 0.9]);
                t += 0.02;
            }
            s += 0.01;
        }
        let legs = trunk_legs(&body, 1.2).expect("a trunk");
        assert_eq!(legs.head_sign, 1.0);
        assert!(legs.head_support > 0.9);
        assert!((legs.trunk.0 + 1.0).abs() < 0.03 && (legs.trunk.1 - 1.0).abs() < 0.03);
        assert!((legs.front.centre() - (1.0 - 2.0 * FRONT_FROM_END)).abs() < 0.03);
        assert!((legs.hind.centre() - (-1.0 + 2.0 * HIND_FROM_END)).abs() < 0.03);
        // Mirrored: the head towards -s.
        let flipped: Vec<Sz> = body.iter().map(|p| [-p[0], p[1], p[2]]).collect();
        let legs = trunk_legs(&flipped, 1.2).expect("a trunk");
        assert_eq!(legs.head_sign, -1.0);
        assert!(legs.front.centre() < legs.hind.centre());
        assert!(trunk_legs(&[], 1.0).is_none());
        // A plain box has no junctions: both columns by proportion.
        assert_eq!(legs.found, [false, false]);
    }

    /// The same trunk whose underside rises where two legs joined it.
    #[test]
    fn notches_in_the_underside_place_the_columns() {
        let mut body = Vec::new();
        let mut s = -1.0;
        while s < 1.6 {
            let half = if s < 1.0 { 0.3 } else { 0.1 };
            let leg = (0.5..0.62).contains(&s) || (-0.72..-0.6).contains(&s);
            // The underside sags a little between the legs (a convex outline).
            let bottom = if leg { 1.0 } else { 0.9 - 0.02 * (1.0 - s * s) };
            let mut t = -half;
            while t <= half {
                body.push([s, t, 1.2]);
                body.push([s, t, bottom]);
                t += 0.02;
            }
            s += 0.01;
        }
        let legs = trunk_legs(&body, 1.2).expect("a trunk");
        assert_eq!(legs.found, [true, true]);
        assert!((legs.front.s_min - 0.5).abs() < 0.03, "{:?}", legs.front);
        assert!((legs.front.s_max - 0.62).abs() < 0.03, "{:?}", legs.front);
        assert!((legs.hind.centre() + 0.66).abs() < 0.03, "{:?}", legs.hind);
    }
}
