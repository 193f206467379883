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
//! 4. Virtual leg columns stand where the legs of a standing animal join the trunk, by
//!    body proportion: the front legs' centre [`FRONT_FROM_END`] of the trunk length
//!    behind its front end, the hind legs' [`HIND_FROM_END`] ahead of its rear end, each
//!    [`LEG_WIDTH`] of the trunk length thick. These are proportions (the means over the
//!    simulator's cattle and sheep builds, both trunk families and the mesh cow, measured
//!    against their real leg columns), not measurements: the measurement's confidence is
//!    multiplied by [`LEGLESS_CONFIDENCE`] and a note says why.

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
    Some(TrunkLegs {
        front: column(front_c),
        hind: column(hind_c),
        head_sign,
        head_support,
        trunk: (a, b),
    })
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
    }
}
