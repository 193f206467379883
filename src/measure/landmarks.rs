//! Landmarks from the profiles, and the measurement taken at them.
//!
//! In order (parameters in [`MeasureParams`]):
//! 1. the points above the ground residue; the animal's height `h` (3rd highest point);
//! 2. the body axis from the upper half ([`super::axis`]); the body frame `(s, t, z)`;
//! 3. the two leg columns ([`super::profile::leg_columns`]); the **leg base** `D`, their
//!    distance along the axis, scales every window below;
//! 4. the head end: the end that overhangs its legs more, and is narrower in the top view
//!    (the neck and head; weighed only where both ends overhang their legs), weighed
//!    into `head_support`;
//! 5. withers and hips: the 2nd highest point in windows about the front and hind legs
//!    (a quadric's top over a patch; seen from one side below the crest, the silhouette,
//!    raised by half a point spacing, the highest row's average shortfall);
//!    the back: the same about their midpoint; a top at the lower edge of a shadow
//!    seen across the trunk (a rail between the animal and the camera,
//!    [`super::shadow`]) is not reported as a height;
//! 6. the girth section just behind the front legs (half a leg thickness behind their
//!    rear edge): chest floor (the vertex of the parabola through the lowest points;
//!    for the reported depth, when the section was seen from both sides, the bottom of
//!    the ellipse through its lower half, or of a superellipse where the section is
//!    squarer, [`super::section::underside_floor`]), chest
//!    depth (withers minus floor),
//!    chest width (lateral extent, when both sides were seen), heart girth (convex hull
//!    perimeter; one side seen: completed by mirroring across the dorsal midline, see
//!    [`super::section`]);
//! 7. the rump section at the hips, above a third of the way up from the trunk's
//!    underside ahead of the hind legs (the legs join below):
//!    rump width (both sides seen);
//! 8. the point of shoulder: the most forward point of the chest's front below the neck
//!    (the outline, read in horizontal bands from `FRONT_FROM` of the chest depth up,
//!    jumps forward where the neck leaves the chest, judged within each stretch of
//!    bands between gaps such as a rail's shadow); the pin bone: the rear-most point
//!    of the rear between the trunk's underside and the hips. Each is the vertex of a
//!    quadric fitted to the cap of the end surface's points (the trunk in each band
//!    ends at a gap of two point spacings: a head hanging in front is not trunk). An
//!    end seen from one side of the back's crest line (where the camera saw over the
//!    back, [`super::profile::crest_line`]) has its vertex on the crest's plane
//!    ([`super::profile::symmetric_cap_vertex`]); one whose quadric still rises across
//!    the seen points' edge is read 1.5 point spacings further out
//!    (`END_SILHOUETTE_SHORTFALL`), as a silhouette; one whose vertex lies more than
//!    `END_EXTRAPOLATION_MAX` leg bases beyond its seen points is not placed.
//!    Body length is their distance.

use super::axis::{principal, Principal};
use super::legless;
use super::profile::{
    cap_top, cap_top_beyond, cap_vertex, crest_line, kth_largest, kth_largest_by, kth_smallest,
    leg_columns, symmetric_cap_vertex, Column, Sz, TopFit,
};
use super::section::{
    convex_hull, coverage, mirror_completed, smooth_perimeter, underside_floor, untapered,
    without_strays,
};
use super::shadow;
use super::{
    weight, BodyAxis, Landmark, Landmarks, MeasureError, MeasureParams, Measurement, SectionLoop,
    Species, P3,
};

/// Ratio of length to width below which the upper body is not elongated.
const MIN_ELONGATION: f64 = 1.2;

/// Points a section needs to be measured.
const MIN_SECTION_POINTS: usize = 8;

/// Depth of the cap of points an extreme is fitted to, fraction of the animal's height.
const CAP: f64 = 0.05;

/// How far below a silhouette (a top seen from one side below its crest) the highest
/// row of points lies on average, point spacings: the rows fall anywhere from on it to
/// one spacing below it.
const SILHOUETTE_SHORTFALL: f64 = 0.5;

/// How far inside the end's apex the vertex of a quadric that still rises past the
/// points' lateral edge lies ([`TopFit::RisesBeyond`]: an end seen from one side, below
/// the crest, whose points stop at its silhouette), point spacings. Measured on side
/// frames (`ACCURACY_LANDMARKS=1 accuracy --mode frame --seed 9001 --verbose`, 30 cattle):
/// such ends fell 24-28 mm (about 1.2 spacings of 22 mm) short of the truth with half a
/// spacing added, where an end whose vertex lay among its points (`Vertex`) came out
/// 10-13 mm long. More than a top's shortfall ([`SILHOUETTE_SHORTFALL`]): the rows stop
/// short of the silhouette, and the silhouette short of the apex, which lies on the
/// unseen midline.
const END_SILHOUETTE_SHORTFALL: f64 = 1.5;

/// Half length along the axis of the patch a top is fitted in, leg bases.
const PATCH: f64 = 0.1;

/// The hips' patch is fitted at most this many times, each centred on the top the one
/// before fitted, until the top moves less than [`RECENTRE_STILL`] of the patch's half
/// length.
const RECENTRE_ROUNDS: usize = 4;
const RECENTRE_STILL: f64 = 0.05;

/// The rump section keeps the points this fraction of the way from the trunk's underside
/// up to the hips, and above (the legs join below).
const RUMP_CUT: f64 = 0.3;

/// A gap along the axis this long (leg bases) ends the trunk's outline in a band.
const GAP: f64 = 0.06;

/// Longest a standing pair of legs' column is along the axis, leg bases (0.07-0.18 on
/// the rig's and the frame's animals of seeds 9001 and 31001, both trunks). The column
/// of a walk's model holds the legs of every pose (0.45-0.57 of the base), and the
/// sections placed behind it by its length fell onto the hind legs: the girth and rump
/// sections are placed as from a column this long.
const LEG_COLUMN_MAX: f64 = 0.2;

/// A leg column's length along the axis for placing the sections by it, at most
/// [`LEG_COLUMN_MAX`] leg bases.
fn leg_width(column: &Column, base: f64) -> f64 {
    column.width().min(LEG_COLUMN_MAX * base)
}

/// The front outline is read from this fraction of the chest depth above the chest
/// floor (below, the brisket curves back under the chest).
const FRONT_FROM: f64 = 0.3;

/// How far beyond the seen points (fraction of their lateral extent) the vertex of an
/// end's surface may lie: seen from one side, the points stop short of the end's crest
/// on the midline, where the view grazes the surface (the seen part of a cap is often
/// the narrower half of it, on the camera's side).
const END_REACH: f64 = 2.0;

/// An end's vertex read more than this many leg bases beyond the end's own seen points
/// is an extrapolation, not a measurement: the landmark is not placed (body length NaN,
/// noted). A lamb whose chest's front was hidden below its neck (12 points in three
/// bands; `accuracy --cattle 0 --sheep 28 --seed 20261225 --mode rig --trunk loft`,
/// sheep 27) had its point of shoulder read 0.55 leg bases (0.21 m) beyond them and its
/// body length 9.7 % long; on seed 9001 (frame, rig and sequence, both trunks) no end
/// reads further than 0.17, and no other end passes the limit in those modes on seeds
/// 9001, 31001 and 20261225 or in the crush.
const END_EXTRAPOLATION_MAX: f64 = 0.25;

/// An end whose points lie less than this share on the far side of the back's crest
/// line ([`super::profile::crest_line`]) was seen from one side: its vertex is read on
/// the crest's plane ([`super::profile::symmetric_cap_vertex`]).
const ONE_SIDED_SHARE: f64 = 0.2;

/// A band of the chest's front holding fewer than this share of the median band's
/// points (a rail's shadow in a crush) does not say where the front is: its reach is not
/// read for the neck (its points are still fitted).
const SPARSE_BAND_SHARE: f64 = 0.25;

/// Sparse bands still serve as the chest's front to judge the bands above by, for a
/// jump of more than [`SHADOW_JUMP`], when no fuller band lies below and at least
/// [`THIN_REFERENCE_BANDS`] of them hold at least this share of the median band's
/// points: a legless cloud whose legs' tops were cut from the chest's front (the mesh
/// cow of `tests/scan.rs`, four lower chest bands holding 0.17-0.19 of the median, the
/// neck's bands above full) had its neck taken for the chest, body length +16.8 %. The
/// few points a crush rail's shadow leaves in a band or two say nothing (`accuracy
/// --seed 20261225 --mode rig --crush`: bull 2's two bands of 1-2 points, 0.02-0.04 of
/// the median, and loft bull 14's one band of 5, 0.1, 0.4 m behind the chest above:
/// body length -22.4 and -21.1 % when they were read).
const THIN_REFERENCE_SHARE: f64 = 0.1;
const THIN_REFERENCE_BANDS: usize = 3;

/// A gap of more than this many bands (missing or sparse) in the chest's front parts
/// the bands below it from those above: a band is judged for the neck against the
/// chest of its own stretch. In a crush the middle rail's shadow leaves such a gap, and
/// the bands under it, cut by the shadow, reached up to 0.2 m short of the chest's front
/// above it: the chest above was taken for the neck, and the point of shoulder read on
/// the few bands below (`accuracy --cattle 50 --sheep 30 --seed 20261225 --mode rig
/// --trunk ellipsoids --crush`: bulls 2, 9 and 14 at body length -22.4, -10.6 and
/// -18.8 %).
const SHADOW_BANDS: usize = 2;

/// Across such a gap, a band is still ahead of the chest below it when it reaches more
/// than this many leg bases beyond it: a neck or a lowered head (0.64 leg bases on a
/// lamb whose two sparse bands parted its chest from its head, `--seed 31001 --mode rig`
/// sheep 8), where the bulls' chests above the shadow reached at most 0.15 beyond the
/// bands below.
const SHADOW_JUMP: f64 = 0.3;

/// Length of the columns the back's crest is read in, point spacings (at least
/// [`CREST_COLUMN_MIN_M`]).
const CREST_COLUMN: f64 = 2.5;
const CREST_COLUMN_MIN_M: f64 = 0.05;

/// Depth of the cap of an outline's extreme, leg bases. Deep enough that the cap holds
/// the end's curvature across it: both sides seen, the quadric bridges the middle
/// between them (where each side view grazes the end); one side seen, it is followed
/// past the points to its vertex. A cap a few centimetres deep holds only the strip of
/// points next to the grazing edge, whose quadric is seldom concave inside the reach,
/// and the end is read at its seen points, short.
const OUTLINE_CAP: f64 = 0.1;

/// The side walls' vertices must lie at least this fraction of the section's height
/// below its top: the widest point of a trunk section is never at the top of the back,
/// and a "side" found there is the grazing edge of a section seen from one side.
pub const SIDE_BELOW_TOP: f64 = 0.2;

/// The midpoint of the two side walls must lie within this fraction of the width from
/// the dorsal midline (the top's vertex), as on a left/right symmetric body.
pub const SIDE_MID_TOLERANCE: f64 = 0.25;

/// The two lateral extremes `(t_min, t_max)` of a section, each a parabola fitted to the
/// side's cap of points, `cap` deep. `None` unless both are true side walls: a concave
/// fit whose vertex lies among the points (seen above and below it), well below the
/// section's top ([`SIDE_BELOW_TOP`]), with their midpoint on the dorsal midline when
/// the top was seen ([`SIDE_MID_TOLERANCE`]); the far edge of a section seen from one
/// side is none of these.
fn side_extremes(section: &[[f64; 2]], cap: f64) -> Option<(f64, f64)> {
    let right: Vec<[f64; 2]> = section.iter().map(|p| [p[1], p[0]]).collect();
    let left: Vec<[f64; 2]> = section.iter().map(|p| [p[1], -p[0]]).collect();
    let (hi, _, hi_inside) = cap_vertex(&right, cap)?;
    let (lo, _, lo_inside) = cap_vertex(&left, cap)?;
    if !(hi_inside && lo_inside) {
        return None;
    }
    let (t_lo, t_hi) = (-lo[1], hi[1]);
    // The wall's vertex lies at the seen points, not beyond them: a parabola through
    // two separate stretches of the outline (the top's and the underside's ends, with
    // no wall seen between) can bulge far past both.
    let t = || section.iter().map(|p| p[0]);
    if t_hi > kth_largest(t(), 2) + cap || t_lo < kth_smallest(t(), 2) - cap {
        return None;
    }
    let z = || section.iter().map(|p| p[1]);
    let (bottom, top) = (kth_smallest(z(), 2), kth_largest(z(), 2));
    let below = top - SIDE_BELOW_TOP * (top - bottom);
    if !(hi[0] <= below && lo[0] <= below && t_hi > t_lo) {
        return None;
    }
    if let Some(([t_top, _], _, true)) = cap_vertex(section, 0.05 * (top - bottom)) {
        if (0.5 * (t_lo + t_hi) - t_top).abs() > SIDE_MID_TOLERANCE * (t_hi - t_lo) {
            return None;
        }
    }
    Some((t_lo, t_hi))
}

/// Depth of a section's side caps, fraction of its lateral half extent. The side walls
/// of a trunk are nearly vertical about their widest point (the rump's squarer than the
/// chest), so a cap much shallower than this holds a few millimetres of wall, where the
/// noise decides the parabola and its vertex is seldom found among the points; a much
/// deeper one reaches where the wall curves in and the parabola no longer fits it.
const SIDE_CAP: f64 = 0.15;

/// [`SIDE_CAP`] of a section's lateral half extent: the depth of its side caps.
fn side_cap(section: &[[f64; 2]]) -> f64 {
    let t = || section.iter().map(|p| p[0]);
    SIDE_CAP * 0.5 * (kth_largest(t(), 2) - kth_smallest(t(), 2))
}

/// The body frame: ground point `centre`, unit `forward` (towards the head) and `left`.
#[derive(Debug, Clone, Copy)]
struct Frame {
    centre: [f64; 2],
    forward: [f64; 2],
    left: [f64; 2],
}

impl Frame {
    fn to_body(self, p: &P3) -> Sz {
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        [
            dx * self.forward[0] + dy * self.forward[1],
            dx * self.left[0] + dy * self.left[1],
            p[2],
        ]
    }

    fn to_ground(self, b: &Sz) -> P3 {
        [
            self.centre[0] + b[0] * self.forward[0] + b[1] * self.left[0],
            self.centre[1] + b[0] * self.forward[1] + b[1] * self.left[1],
            b[2],
        ]
    }
}

/// An end's overhang is weighed by its width only with at least this many points in
/// it: the width is a robust extent (2nd largest less 2nd smallest), which a handful of
/// points makes meaningless (with two or three it is negative).
const HEAD_WIDTH_MIN_POINTS: usize = 10;

/// What the head-end decision saw.
struct HeadEnd {
    /// +1: the head is towards +s of the principal frame; -1: towards -s.
    sign: f64,
    support: f64,
}

/// Decides the head end from the overhang beyond each leg column and the width of each
/// end (see the module docs).
fn head_end(body: &[Sz], lo: &Column, hi: &Column, height: f64) -> HeadEnd {
    let above_legs = |p: &&Sz| p[2] > super::profile::LEG_BAND[1] * height;
    let s_max = kth_largest(body.iter().filter(above_legs).map(|p| p[0]), 2);
    let s_min = kth_smallest(body.iter().filter(above_legs).map(|p| p[0]), 2);
    let over_hi = (s_max - hi.s_max).max(0.0);
    let over_lo = (lo.s_min - s_min).max(0.0);
    // Width (t extent) of the outer 60 % of each overhang; none where an end does not
    // overhang its legs (a leg swung back past the rump, a lowered head in the leg
    // band) or the overhang holds too few points for a robust extent.
    let width = |over: f64, from: f64, to: f64| -> Option<f64> {
        if over <= 0.0 {
            return None;
        }
        let (a, b) = (from.min(to), from.max(to));
        let t: Vec<f64> = body
            .iter()
            .filter(above_legs)
            .filter(|p| p[0] >= a && p[0] <= b)
            .map(|p| p[1])
            .collect();
        (t.len() >= HEAD_WIDTH_MIN_POINTS)
            .then(|| kth_largest(t.iter().copied(), 2) - kth_smallest(t.iter().copied(), 2))
    };
    let w_hi = width(over_hi, hi.s_max + 0.4 * over_hi, s_max);
    let w_lo = width(over_lo, lo.s_min - 0.4 * over_lo, s_min);
    let mut score = 0.0;
    if over_hi + over_lo > 0.0 {
        score += (over_hi - over_lo) / (over_hi + over_lo);
    }
    if let (Some(w_hi), Some(w_lo)) = (w_hi, w_lo) {
        if w_hi + w_lo > 0.0 {
            score += 0.5 * (w_lo - w_hi) / (w_hi + w_lo);
        }
    }
    HeadEnd {
        sign: if score >= 0.0 { 1.0 } else { -1.0 },
        support: (score.abs() / 0.3).min(1.0),
    }
}

fn landmark(frame: &Frame, b: Sz, support: f64) -> Landmark {
    Landmark {
        position: frame.to_ground(&b),
        support: support.clamp(0.0, 1.0),
    }
}

/// Support of an extremum read from `n` points: 1 from ten points on.
fn support_of(n: usize) -> f64 {
    (n as f64 / 10.0).min(1.0)
}

/// An integer that orders as `x.total_cmp` does (the same bit transform), so sorting
/// by it is a plain integer sort.
fn total_order_key(x: f64) -> i64 {
    let b = x.to_bits() as i64;
    b ^ ((((b >> 63) as u64) >> 1) as i64)
}

/// [`total_order_key`] for `f32`.
fn total_order_key_f32(x: f32) -> i32 {
    let b = x.to_bits() as i32;
    b ^ ((((b >> 31) as u32) >> 1) as i32)
}

/// The median distance from a point to its nearest neighbour, over up to 200 of the
/// points spread through the cloud (the cloud's sampling, e.g. a voxel grid's leaf);
/// 0 for fewer than two points.
///
/// Exact nearest neighbours (single precision, squared distances summed over x, y, z)
/// by a sweep along x: from each sampled point outwards in x order until the x gap
/// alone exceeds the nearest distance so far. For a few hundred queries this is
/// cheaper than building a kd-tree over the whole cloud.
fn point_spacing(pts: &[P3]) -> f64 {
    let cloud: Vec<[f32; 3]> = pts
        .iter()
        .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32])
        .collect();
    let mut keyed: Vec<(i32, usize)> = cloud
        .iter()
        .enumerate()
        .map(|(i, p)| (total_order_key_f32(p[0]), i))
        .collect();
    keyed.sort_unstable();
    let order: Vec<usize> = keyed.into_iter().map(|(_, i)| i).collect();
    let mut rank = vec![0usize; cloud.len()];
    for (r, &i) in order.iter().enumerate() {
        rank[i] = r;
    }
    let dist_sq = |a: &[f32; 3], b: &[f32; 3]| {
        let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    };
    let nearest = |i: usize| -> Option<f32> {
        let q = &cloud[i];
        let r = rank[i];
        let mut best: Option<f32> = None;
        let mut visit = |j: usize| -> bool {
            let dx = cloud[j][0] - q[0];
            if best.is_some_and(|b| dx * dx > b) {
                return false;
            }
            let d = dist_sq(q, &cloud[j]);
            best = Some(best.map_or(d, |b| b.min(d)));
            true
        };
        for &j in &order[r + 1..] {
            if !visit(j) {
                break;
            }
        }
        for &j in order[..r].iter().rev() {
            if !visit(j) {
                break;
            }
        }
        best
    };
    let step = (cloud.len() / 200).max(1);
    let mut d: Vec<f64> = (0..cloud.len())
        .step_by(step)
        .filter_map(|i| nearest(i).map(|n| f64::from(n).sqrt()))
        .collect();
    let m = crate::geometry::quantile(&mut d, 0.5);
    if m.is_finite() {
        m
    } else {
        0.0
    }
}

/// Measures the animal in `points` (see [`super::measure`]).
pub fn measure_points(
    points: &[[f32; 3]],
    species: Species,
    params: &MeasureParams,
) -> Result<Measurement, MeasureError> {
    // 1. Points.
    let pts: Vec<P3> = points
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])])
        .filter(|p| p[2] >= params.min_height_m)
        .collect();
    if pts.len() < params.min_points {
        return Err(MeasureError::TooFewPoints {
            points: pts.len(),
            needed: params.min_points,
            min_height_m: params.min_height_m,
        });
    }
    let height = kth_largest(pts.iter().map(|p| p[2]), 3);

    // 2. Axis.
    let upper: Vec<[f64; 2]> = pts
        .iter()
        .filter(|p| p[2] > 0.5 * height)
        .map(|p| [p[0], p[1]])
        .collect();
    let Principal {
        centre,
        major,
        minor,
        ..
    } = principal(&upper, MIN_ELONGATION)?;
    let mut frame = Frame {
        centre,
        forward: major,
        left: minor,
    };
    let mut body: Vec<Sz> = pts.iter().map(|p| frame.to_body(p)).collect();

    // 3. Legs.
    let columns = leg_columns(&body, height);
    // No legs in the cloud: the fallback places virtual columns from the trunk's own
    // shape (super::legless), with its own head-end decision.
    let legless = if columns.len() < 2 && params.legless {
        Some(legless::trunk_legs(&body, height).ok_or_else(|| {
            MeasureError::NoTrunk(format!(
                "{} column(s) of points between {:.2} and {:.2} m where the legs should be; two (front and hind legs) are needed",
                columns.len(),
                super::profile::LEG_BAND[0] * height,
                super::profile::LEG_BAND[1] * height
            ))
        })?)
    } else {
        None
    };
    let pair = match &legless {
        Some(l) => [l.front, l.hind],
        None if columns.len() >= 2 => [columns[0], columns[1]],
        None => {
            return Err(MeasureError::NoTrunk(format!(
                "{} column(s) of points between {:.2} and {:.2} m where the legs should be; two (front and hind legs) are needed",
                columns.len(),
                super::profile::LEG_BAND[0] * height,
                super::profile::LEG_BAND[1] * height
            )))
        }
    };
    let (mut lo, mut hi) = if pair[0].centre() < pair[1].centre() {
        (pair[0], pair[1])
    } else {
        (pair[1], pair[0])
    };

    // 4. Head end.
    let head = match &legless {
        Some(l) => HeadEnd {
            sign: l.head_sign,
            support: l.head_support,
        },
        None => head_end(&body, &lo, &hi, height),
    };
    if head.sign < 0.0 {
        frame.forward = [-frame.forward[0], -frame.forward[1]];
        frame.left = [-frame.left[0], -frame.left[1]];
        for b in &mut body {
            b[0] = -b[0];
            b[1] = -b[1];
        }
        let flip = |c: Column| Column {
            s_min: -c.s_max,
            s_max: -c.s_min,
            points: c.points,
        };
        (lo, hi) = (flip(hi), flip(lo));
    }
    let (front, hind) = (hi, lo);
    let base = front.centre() - hind.centre();
    if base < 0.2 * height {
        return Err(MeasureError::NoTrunk(format!(
            "the two leg columns are only {base:.3} m apart along the body for a {height:.2} m tall animal"
        )));
    }
    let mut notes = Vec::new();
    let mut confidence = 0.6 + 0.4 * head.support;
    if let Some(l) = &legless {
        confidence *= legless::LEGLESS_CONFIDENCE;
        let how = |found: bool, from_end: f64| {
            if found {
                "at the legs' junction under the trunk".to_string()
            } else {
                format!("not seen, assumed {from_end:.2} trunk lengths from its end")
            }
        };
        notes.push(format!(
            "no leg columns: windows placed from the trunk ({:.2} m long): front legs {}, hind legs {}: confidence x {}",
            l.trunk.1 - l.trunk.0,
            how(l.found[0], legless::FRONT_FROM_END),
            how(l.found[1], legless::HIND_FROM_END),
            legless::LEGLESS_CONFIDENCE
        ));
    }
    if head.support < 0.5 {
        notes.push(format!(
            "head end weakly supported ({:.2}): the two ends overhang their legs alike",
            head.support
        ));
    }

    // 5. Withers, hips, back: the raw top of each window locates it, a quadric fitted
    // to the top cap about it gives the height. A local patch is centred again on the
    // fitted top until it stays (on a flat top the raw highest point is anywhere on it,
    // and a patch off-centre on a curved crest tilts the quadric's vertex towards its
    // middle): the hips' place decides where the rump section is cut.
    let cap = CAP * height;
    let patch_half = PATCH * base;
    let in_s = |a: f64, b: f64| move |p: &Sz| p[0] >= a && p[0] <= b;
    let fit_in = |a: f64, b: f64| {
        let patch: Vec<Sz> = body.iter().filter(|p| in_s(a, b)(p)).copied().collect();
        cap_top(&patch, cap)
    };
    // `rounds` 0: the quadric over the whole window; else over a patch about the raw
    // top, centred again on the fitted top up to `rounds - 1` times.
    let top = |a: f64, b: f64, rounds: usize| -> Option<(Sz, usize, TopFit)> {
        let raw = kth_largest_by(&body, in_s(a, b), |p| p[2], 2).map(|i| body[i])?;
        if rounds == 0 {
            return fit_in(a, b).or(Some((raw, 1, TopFit::Highest)));
        }
        let mut centre = raw[0];
        let mut fit = None;
        for _ in 0..rounds {
            let Some(f) = fit_in((centre - patch_half).max(a), (centre + patch_half).min(b)) else {
                break;
            };
            let moved = (f.0[0] - centre).abs();
            centre = f.0[0];
            fit = Some(f);
            if moved < RECENTRE_STILL * patch_half {
                break;
            }
        }
        fit.or(Some((raw, 1, TopFit::Highest)))
    };
    let ww = params.withers_window;
    let hw = params.hip_window;
    // The withers' patch stays about the raw top: ahead of it the neck rises, and a
    // patch following its fit climbs onto it (a lamb's withers came out 29 mm forward
    // and 7 mm high). The hips' is centred again: the rump falls away behind them.
    let withers = top(
        front.centre() + ww[0] * base,
        front.centre() + ww[1] * base,
        1,
    );
    let hip = top(
        hind.centre() + hw[0] * base,
        hind.centre() + hw[1] * base,
        RECENTRE_ROUNDS,
    );
    let kind = |l: &Option<(Sz, usize, TopFit)>| l.map_or(TopFit::Highest, |x| x.2);
    let (withers_kind, hip_kind) = (kind(&withers), kind(&hip));
    let withers = withers.map(|(p, n, _)| (p, n));
    let hip = hip.map(|(p, n, _)| (p, n));
    let back = match (&withers, &hip) {
        (Some((w, _)), Some((h, _))) => {
            let mid = 0.5 * (w[0] + h[0]);
            let half = params.back_window * (w[0] - h[0]).abs();
            top(mid - half, mid + half, 0)
        }
        _ => None,
    };
    let back_kind = kind(&back);
    let back = back.map(|(p, n, _)| (p, n));
    let height_of = |l: &Option<(Sz, usize)>| l.map_or(f64::NAN, |(b, _)| b[2]);
    let withers_z = height_of(&withers);
    let hip_z = height_of(&hip);
    let back_z = height_of(&back);
    // A top at the lower edge of a shadow seen across the trunk (a rail between the
    // animal and the camera) is that shadow's edge: the height is reported NaN, the
    // landmark still places what follows from it.
    let spacing = point_spacing(&body);
    let shadows = shadow::shadow_edges(&body, super::profile::LEG_BAND[1] * height, spacing);
    // A top seen from one side below its crest is the silhouette, and the highest row
    // of points that hits the animal lies below it by anything from nothing to one row
    // spacing: the reported height is raised by the average (the landmark, which
    // places what follows from it, is not).
    let mut reported = |name: &str, z: f64, kind: TopFit| -> f64 {
        match shadow::cut_by_shadow(&shadows, z, spacing) {
            Some(edge) => {
                notes.push(format!(
                    "{name} not observable: the top there is the lower edge of a shadow across the trunk at {edge:.3} m (something between the animal and the camera)"
                ));
                f64::NAN
            }
            None if kind == TopFit::RisesBeyond => z + SILHOUETTE_SHORTFALL * spacing,
            None => z,
        }
    };
    let withers_seen_z = reported("withers_height", withers_z, withers_kind);
    let hip_seen_z = reported("hip_height", hip_z, hip_kind);
    let back_seen_z = reported("back_height", back_z, back_kind);

    // 6. Girth section.
    let front_width = leg_width(&front, base);
    let girth_s = front.s_min - params.girth_behind * front_width;
    let half = (params.section_half * front_width).max(0.5 * params.band_m);
    let section: Vec<[f64; 2]> = body
        .iter()
        .filter(|p| (p[0] - girth_s).abs() <= half && p[2] > super::profile::LEG_BAND[1] * height)
        .map(|p| [p[1], p[2]])
        .collect();
    // The hull, the walls and the floor are read without the points lying apart (a
    // mixed pixel under the chest); whether the section reaches the leg band is asked
    // of every point, since a leg's sparse points there look the same.
    let chest = without_strays(&section);
    let mut girth = SectionLoop {
        plane: Some(super::SectionPlane {
            centre: frame.centre,
            forward: frame.forward,
            left: frame.left,
            s: girth_s,
            min_z: super::profile::LEG_BAND[1] * height,
        }),
        ..SectionLoop::default()
    };
    let (mut chest_floor_z, mut chest_width, mut heart_girth) = (f64::NAN, f64::NAN, f64::NAN);
    let mut chest_floor = None;
    let mut floor_seen = false;
    let mut floor_t = None;
    let loop_at = |s: f64, hull: &[[f64; 2]]| -> Vec<P3> {
        hull.iter()
            .map(|q| frame.to_ground(&[s, q[0], q[1]]))
            .collect()
    };
    // A section whose points run down to its lower cut holds something below the trunk
    // there (a leg, or the legs of every pose of a walk): its lowest points are the cut,
    // not the chest floor, which is then not seen (and the depth not used to place the
    // ends).
    let cut_z = super::profile::LEG_BAND[1] * height;
    let reaches_cut = section.iter().any(|p| p[1] < cut_z + params.band_m);
    if reaches_cut && chest.len() >= MIN_SECTION_POINTS {
        notes.push(
            "chest floor not seen: the girth section runs down to the leg band (a leg in the section)"
                .into(),
        );
    }
    // The chest floor of the reported depth: seen from both sides (the rig's side views
    // graze the underside), the bottom of the ellipse through the section's lower half
    // (or of a superellipse, where the section is squarer).
    let mut depth_floor = None;
    if chest.len() >= MIN_SECTION_POINTS {
        let flipped: Vec<[f64; 2]> = chest.iter().map(|p| [p[0], -p[1]]).collect();
        if let Some(([t, z], _, inside)) = cap_vertex(&flipped, cap).filter(|_| !reaches_cut) {
            chest_floor_z = -z;
            chest_floor = Some([girth_s, t, -z]);
            floor_seen = inside;
            floor_t = inside.then_some(t);
        } else if !reaches_cut {
            notes.push(format!(
                "chest floor not found: the girth section's lowest {:.0} mm hold too few points to fit its bottom",
                1e3 * cap
            ));
        }
        let cover = coverage(&chest);
        if floor_seen && cover >= params.both_sides_coverage {
            depth_floor = underside_floor(&chest);
            if let Some([t, z]) = depth_floor {
                chest_floor = Some([girth_s, t, z]);
            }
        }
        let sides = side_extremes(&chest, side_cap(&chest));
        if let (Some((t_lo, t_hi)), true) = (sides, cover >= params.both_sides_coverage) {
            chest_width = t_hi - t_lo;
            if let Some((perimeter, hull)) = smooth_perimeter(&chest) {
                heart_girth = perimeter;
                girth.points = loop_at(girth_s, &hull);
            }
        } else {
            notes.push(format!(
                "girth section not seen on both sides ({:.0}% of directions, side walls {}): chest width not observable",
                cover * 100.0,
                if sides.is_some() { "both" } else { "not both" }
            ));
            match mirror_completed(&chest, floor_t) {
                Some((done, _)) => {
                    if let Some((perimeter, hull)) = smooth_perimeter(&done) {
                        heart_girth = perimeter;
                        girth.points = loop_at(girth_s, &hull);
                        girth.mirrored = true;
                        confidence *= 0.8;
                        notes.push(
                            "heart girth completed by left/right symmetry about the dorsal midline"
                                .into(),
                        );
                    }
                }
                None => notes.push(
                    "heart girth not observable: the top of the back was not seen past its crest, the chest floor was not seen on the same midline, or the seen side not down past its widest point".into(),
                ),
            }
        }
    } else {
        notes.push(format!(
            "girth section has {} points (at least {MIN_SECTION_POINTS} needed)",
            chest.len()
        ));
    }
    // The depth places the point of shoulder and the pin bone even when the chest floor
    // was only seen on one side; reported only when the floor was seen as a minimum on
    // a section seen from both sides, and bridged by the ellipse.
    let chest_depth = withers_z - chest_floor_z;
    let chest_depth_seen = match depth_floor {
        Some([_, z]) => withers_seen_z - z,
        None => {
            if chest_depth.is_finite() {
                notes.push(if floor_seen {
                    "chest_depth not observable: the girth section's underside was not bridged by an ellipse from both sides".into()
                } else {
                    "chest_depth not observable: the chest floor was not seen on both sides of its lowest point".into()
                });
            }
            f64::NAN
        }
    };

    // 7. Rump section, above the underside of the trunk just ahead of the hind legs.
    let mut rump = SectionLoop::default();
    let mut rump_width = f64::NAN;
    if let Some((h, _)) = hip {
        let hind_width = leg_width(&hind, base);
        let ahead = (hind.s_max + 0.5 * hind_width, hind.s_max + 1.5 * hind_width);
        let underside = kth_smallest(
            body.iter()
                .filter(|p| p[0] >= ahead.0 && p[0] <= ahead.1)
                .filter(|p| p[2] > super::profile::LEG_BAND[1] * height)
                .map(|p| p[2]),
            2,
        );
        // The legs join the trunk from below: a third of the way up from the underside
        // the section is trunk only.
        let floor = if underside.is_finite() {
            underside + RUMP_CUT * (h[2] - underside)
        } else {
            0.5 * h[2]
        };
        // The rump narrows behind the hips: the slab is read as its section at them.
        let slab3: Vec<Sz> = body
            .iter()
            .filter(|p| (p[0] - h[0]).abs() <= half && p[2] > floor)
            .copied()
            .collect();
        let flat: Vec<[f64; 2]> = slab3.iter().map(|p| [p[1], p[2]]).collect();
        let slab: Vec<[f64; 2]> = without_strays(&untapered(&slab3, h[0], side_cap(&flat)));
        if slab.len() >= MIN_SECTION_POINTS {
            let cover = coverage(&slab);
            let sides = side_extremes(&slab, side_cap(&slab));
            if let (Some((t_lo, t_hi)), true) = (sides, cover >= params.both_sides_coverage) {
                rump_width = t_hi - t_lo;
                rump.points = loop_at(h[0], &convex_hull(&slab).1);
            } else {
                notes.push(format!(
                    "rump section not seen on both sides ({:.0}% of directions, side walls {}): rump width not observable",
                    cover * 100.0,
                    if sides.is_some() { "both" } else { "not both" }
                ));
            }
        } else {
            notes.push(format!(
                "rump section has {} points (at least {MIN_SECTION_POINTS} needed)",
                slab.len()
            ));
        }
    }

    // 8. Point of shoulder and pin bone: the most forward point of the chest's front
    // below the neck, the rear-most point of the rear; each the vertex of a quadric
    // fitted to the cap of the trunk's end surface, read in horizontal bands.
    let band = params.band_m;
    // A gap wider than two point spacings (or `GAP` leg bases) ends the trunk.
    let ends: Vec<P3> = body
        .iter()
        .filter(|p| p[0] > front.centre() || p[0] < hind.centre())
        .copied()
        .collect();
    let gap = (GAP * base).max(2.0 * point_spacing(&ends));
    let outline_cap = OUTLINE_CAP * base;
    // The points by height, so that each band reads only its own slice of them.
    let mut keyed: Vec<(i64, usize)> = body
        .iter()
        .enumerate()
        .map(|(i, p)| (total_order_key(p[2]), i))
        .collect();
    keyed.sort_unstable();
    let by_z: Vec<usize> = keyed.iter().map(|&(_, i)| i).collect();
    let heights: Vec<f64> = by_z.iter().map(|&i| body[i][2]).collect();
    let mut in_band: Vec<usize> = Vec::new();
    // The trunk's points in the band at `z`, from the legs outwards until a gap (a head
    // hanging in front of the chest is not trunk), as `[distance outwards, t, z]`
    // sorted outwards; empty when the band has no trunk there.
    let mut run_at = |z: f64, forward: bool| -> Vec<Sz> {
        let sign = if forward { 1.0 } else { -1.0 };
        let start = if forward {
            front.centre()
        } else {
            -hind.centre()
        };
        // The slice a nanometre wider than the band, then the band's own test, in the
        // points' order (the stable sort below keeps it among equal distances).
        let from = heights.partition_point(|&h| h < z - band - 1e-9);
        let to = heights.partition_point(|&h| h <= z + band + 1e-9);
        in_band.clear();
        in_band.extend(by_z[from..to].iter().copied().filter(|&i| {
            let p = &body[i];
            (p[2] - z).abs() <= band && sign * p[0] >= start
        }));
        in_band.sort_unstable();
        let mut run: Vec<Sz> = in_band
            .iter()
            .map(|&i| {
                let p = &body[i];
                [sign * p[0], p[1], p[2]]
            })
            .collect();
        run.sort_by(|a, b| a[0].total_cmp(&b[0]));
        if run.first().is_none_or(|p| p[0] - start > gap) {
            return Vec::new();
        }
        let end = run
            .windows(2)
            .position(|w| w[1][0] - w[0][0] > gap)
            .map_or(run.len(), |i| i + 1);
        run.truncate(end);
        run
    };
    // The runs of the bands from `from` up to `to`, one band height apart: `(z, run)`.
    let mut runs_of = |from: f64, to: f64, forward: bool| -> Vec<(f64, Vec<Sz>)> {
        let mut out = Vec::new();
        let mut z = from;
        while z <= to {
            let run = run_at(z, forward);
            if !run.is_empty() {
                out.push((z, run));
            }
            z += band;
        }
        out
    };
    // Where the camera saw over the back, its crest is the plane of symmetry an end
    // seen from one side has its vertex on.
    let crest = crest_line(
        &body,
        hind.centre(),
        front.centre(),
        (CREST_COLUMN * spacing).max(CREST_COLUMN_MIN_M),
        cap,
    );
    // The vertex of the end surface over runs (every other band: the bands overlap by
    // half), as `([distance outwards, t, z], points, at an end of the runs)`.
    // Also how far beyond the end's seen points the vertex lies.
    let end_vertex = |runs: &[(f64, Vec<Sz>)], forward: bool| -> Option<(Sz, usize, bool, f64)> {
        let pts: Vec<Sz> = runs
            .iter()
            .step_by(2)
            .flat_map(|(_, r)| r.iter().map(|p| [p[2], p[1], p[0]]))
            .collect();
        let far = kth_largest(pts.iter().map(|p| p[2]), 2);
        // Seen from one side of the crest's plane: the vertex on it.
        let symmetric = crest.and_then(|c| {
            let t_mid = c.t_at(if forward { far } else { -far });
            let below = pts.iter().filter(|p| p[1] < t_mid).count();
            let far_side = below.min(pts.len() - below) as f64 / pts.len().max(1) as f64;
            if far_side < ONE_SIDED_SHARE {
                symmetric_cap_vertex(&pts, outline_cap, t_mid)
            } else {
                None
            }
        });
        // Otherwise the free quadric; a vertex beyond the points' lateral edge, not
        // reached, is the silhouette, the apex further out (`END_SILHOUETTE_SHORTFALL`).
        let ([z, t, out], n) = symmetric
            .or_else(|| {
                cap_top_beyond(&pts, outline_cap, END_REACH).map(|([z, t, out], n, kind)| {
                    let short = if kind == TopFit::RisesBeyond {
                        END_SILHOUETTE_SHORTFALL * spacing
                    } else {
                        0.0
                    };
                    ([z, t, out + short], n)
                })
            })
            .or_else(|| {
                pts.iter()
                    .max_by(|a, b| a[2].total_cmp(&b[2]))
                    .map(|p| (*p, 1))
            })?;
        let (lo, hi) = (runs.first()?.0, runs.last()?.0);
        let at_end = runs.len() > 1 && (z >= hi - band || z <= lo + band);
        Some(([out, t, z], n, at_end, out - far))
    };
    // An end with no vertex (no band of `region` held trunk points), or whose vertex
    // lies too far beyond its seen points (`END_EXTRAPOLATION_MAX`), is not placed, with
    // a note.
    let placed = |vertex: Option<(Sz, usize, bool, f64)>,
                  what: &str,
                  region: &str,
                  notes: &mut Vec<String>| {
        let Some(v) = vertex else {
            notes.push(format!(
                "{what} not found: no band of {region} holds trunk points"
            ));
            return None;
        };
        if v.3 > END_EXTRAPOLATION_MAX * base {
            notes.push(format!(
                "{what} not measured: the end's fit reaches {:.2} m beyond its seen points (more than {END_EXTRAPOLATION_MAX} leg bases): the end was not seen",
                v.3
            ));
            return None;
        }
        Some(v)
    };
    let mut shoulder = None;
    if withers_z.is_finite() && chest_depth.is_finite() {
        // The front from low on the chest up towards the withers; the neck shows as a
        // forward jump of the outline, more than a tenth of the leg base ahead of the
        // chest's bands below, in two bands at most two apart.
        let runs = runs_of(
            chest_floor_z + FRONT_FROM * chest_depth,
            withers_z - 0.1 * chest_depth,
            true,
        );
        // A band holding a small share of a band's usual points tells nothing of where
        // the front is (`SPARSE_BAND_SHARE`).
        let mut counts: Vec<f64> = runs.iter().map(|r| r.1.len() as f64).collect();
        let usual = crate::geometry::quantile(&mut counts, 0.5);
        let sparse: Vec<bool> = runs
            .iter()
            .map(|r| (r.1.len() as f64) < SPARSE_BAND_SHARE * usual)
            .collect();
        let reach: Vec<f64> = runs
            .iter()
            .zip(&sparse)
            .map(|(r, &thin)| match r.1.last() {
                Some(p) if !thin => p[0],
                _ => f64::NEG_INFINITY,
            })
            .collect();
        // The neck: the outline comes forward, more than a tenth of the leg base ahead
        // of the chest's bands a tenth of the chest depth or more below, in two bands at
        // most two apart (the chest's front rises more slowly; a neck that leaves the
        // chest gradually is caught as well as one that juts out).
        let jump = 0.1 * base;
        let lag = ((0.1 * chest_depth / band).round() as usize).max(2);
        // A band is ahead when it reaches more than `jump` beyond every band at least
        // `lag` below that was not itself ahead: a single band that catches the neck
        // through a gap in the sparse rows of one view does not raise the chest's front
        // for the bands above it. The chest it is judged against is that of its own
        // stretch between gaps (`SHADOW_BANDS`), or across a gap only for a jump no
        // chest makes (`SHADOW_JUMP`).
        let mut ahead = vec![false; reach.len()];
        let mut chest_max = vec![f64::NEG_INFINITY; reach.len()];
        // The stretch of bands each band is in, between gaps.
        let mut stretch = vec![0usize; reach.len()];
        let (mut last_z, mut k) = (f64::NAN, 0);
        for (i, r) in runs.iter().enumerate() {
            if reach[i].is_finite() {
                if r.0 - last_z > SHADOW_BANDS as f64 * band + 1e-9 {
                    k += 1;
                }
                last_z = r.0;
            }
            stretch[i] = k;
        }
        for i in lag..reach.len() {
            let chest = |same: bool| {
                (0..=i - lag)
                    .filter(|&j| !ahead[j] && (stretch[j] == stretch[i]) == same)
                    .map(|j| reach[j])
                    .fold(f64::NEG_INFINITY, f64::max)
            };
            let (same, below) = (chest(true), chest(false));
            // No band below holds enough points to judge by: the sparse ones that hold
            // some (`THIN_REFERENCE_SHARE`) do, for a jump no chest makes (the chest's
            // front thinned by the cut of the legs, a neck far ahead of it).
            let thin_bands: Vec<f64> = if same.is_finite() || below.is_finite() {
                Vec::new()
            } else {
                (0..=i - lag)
                    .filter(|&j| {
                        sparse[j] && runs[j].1.len() as f64 >= THIN_REFERENCE_SHARE * usual
                    })
                    .filter_map(|j| runs[j].1.last().map(|p| p[0]))
                    .collect()
            };
            let thin = if thin_bands.len() >= THIN_REFERENCE_BANDS {
                thin_bands.into_iter().fold(f64::NEG_INFINITY, f64::max)
            } else {
                f64::NEG_INFINITY
            };
            let across = [below, thin]
                .iter()
                .any(|r| r.is_finite() && reach[i] - r > SHADOW_JUMP * base);
            chest_max[i] = [same, below, thin]
                .into_iter()
                .find(|r| r.is_finite())
                .unwrap_or(f64::NEG_INFINITY);
            ahead[i] = (same.is_finite() && reach[i] - same > jump) || across;
        }
        // The neck: the first band ahead that another band ahead follows within two
        // bands, or one of the last two bands.
        let neck_at = (lag..reach.len())
            .find(|&i| ahead[i] && (i + 2 >= reach.len() || ahead[i + 1] || ahead[i + 2]));
        // The chest's front ends below the neck's first bands: those already clearly
        // ahead of the chest below, and one more (it may hold a few neck points); a
        // lone band ahead below them is the neck seen through a gap, not chest.
        let end = match neck_at {
            Some(i) => {
                let m = chest_max[i];
                let mut e = i;
                while e > 0 && reach[e - 1] > m + 0.25 * jump {
                    e -= 1;
                }
                e.saturating_sub(1)
            }
            None => runs.len(),
        };
        let chest_front: Vec<(f64, Vec<Sz>)> = runs[..end]
            .iter()
            .zip(&ahead)
            .filter(|(_, a)| !**a)
            .map(|(r, _)| r.clone())
            .collect();
        let region = format!(
            "the chest's front below the neck ({} band(s) read, the neck from band {})",
            runs.len(),
            neck_at.map_or("none".to_string(), |i| i.to_string())
        );
        let vertex = end_vertex(&chest_front, true);
        if let Some((b, n, at_end, _)) = placed(vertex, "point of shoulder", &region, &mut notes) {
            if at_end && b[2] > chest_floor_z + 0.5 * chest_depth {
                notes.push(
                    "point of shoulder not seen as the front's extreme: the neck joins where the chest's front still rises; the front just below the neck is used".into(),
                );
                confidence *= 0.85;
            }
            shoulder = Some((b, n));
        }
    }
    let mut pin = None;
    if hip_z.is_finite() && chest_depth.is_finite() {
        // The pin bones: the rear-most point of the rear between the trunk's underside
        // and the hips.
        let runs = runs_of(hip_z - 0.9 * chest_depth, hip_z - 0.05 * chest_depth, false);
        let region = "the rear between the trunk's underside and the hips";
        if let Some(([out, t, z], n, _, _)) =
            placed(end_vertex(&runs, false), "pin bone", region, &mut notes)
        {
            pin = Some(([-out, t, z], n));
        }
    }
    if !chest_floor_z.is_finite() {
        notes.push("point of shoulder and pin bone not searched: their bands are placed by the chest depth, and the chest floor was not found".into());
    } else if !(withers_z.is_finite() && hip_z.is_finite()) {
        notes.push("point of shoulder or pin bone not searched: their bands are placed from the withers and the hips, and one was not found".into());
    }
    let body_length = match (&shoulder, &pin) {
        (Some((a, _)), Some((b, _))) => ((a[0] - b[0]).powi(2) + (a[2] - b[2]).powi(2)).sqrt(),
        _ => f64::NAN,
    };

    // Without legs, a section whose legs' junction was not seen is not placed by the
    // anatomy: its dimensions (and the body length, whose search bands the chest sets)
    // are not observable.
    let legless_found = legless.as_ref().map_or([true, true], |l| l.found);
    let not_placed = |v: f64, found: bool| if found { v } else { f64::NAN };
    let chest_depth_seen = not_placed(chest_depth_seen, legless_found[0]);
    let chest_width = not_placed(chest_width, legless_found[0]);
    let heart_girth = not_placed(heart_girth, legless_found[0]);
    let rump_width = not_placed(rump_width, legless_found[1]);
    let body_length = not_placed(body_length, legless_found[0] && legless_found[1]);

    // Confidence and the output.
    let dims = [
        ("withers_height", withers_seen_z),
        ("hip_height", hip_seen_z),
        ("back_height", back_seen_z),
        ("chest_depth", chest_depth_seen),
        ("chest_width", chest_width),
        ("rump_width", rump_width),
        ("body_length", body_length),
        ("heart_girth", heart_girth),
    ];
    for (name, v) in dims {
        if !v.is_finite() {
            confidence *= 0.85;
            if !notes.iter().any(|n| n.contains(name)) {
                notes.push(format!("{name} not measured"));
            }
        }
    }
    let supports = [
        withers.map(|(_, n)| support_of(n)),
        hip.map(|(_, n)| support_of(n)),
        shoulder.map(|(_, n)| support_of(n)),
        pin.map(|(_, n)| support_of(n)),
    ];
    for s in supports.iter().flatten() {
        confidence *= 0.8 + 0.2 * s;
    }
    let at = |l: Option<(Sz, usize)>| l.map(|(b, n)| landmark(&frame, b, support_of(n)));
    let landmarks = Landmarks {
        withers: at(withers),
        hip: at(hip),
        back: at(back),
        shoulder_point: at(shoulder),
        pin_bone: at(pin),
        chest_floor: chest_floor.map(|b| landmark(&frame, b, support_of(chest.len()))),
    };
    let estimated_weight_kg =
        weight::estimate_kg(species, heart_girth, body_length, &params.weight);
    Ok(Measurement {
        species,
        withers_height_m: withers_seen_z,
        hip_height_m: hip_seen_z,
        back_height_m: back_seen_z,
        chest_depth_m: chest_depth_seen,
        chest_width_m: chest_width,
        rump_width_m: rump_width,
        body_length_m: body_length,
        heart_girth_m: heart_girth,
        estimated_weight_kg,
        confidence: confidence.clamp(0.0, 1.0) as f32,
        num_points: pts.len().min(u32::MAX as usize) as u32,
        axis: BodyAxis {
            origin: frame.centre,
            forward: frame.forward,
            head_support: head.support,
        },
        landmarks,
        girth,
        rump,
        notes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn order_keys_sort_as_total_cmp() {
        let v = [
            1.5,
            -0.0,
            0.0,
            -2.25,
            f64::INFINITY,
            f64::NEG_INFINITY,
            1e-300,
            -1e-300,
            3.0,
        ];
        let mut by_cmp = v.to_vec();
        by_cmp.sort_by(f64::total_cmp);
        let mut by_key = v.to_vec();
        by_key.sort_by_key(|x| total_order_key(*x));
        assert_eq!(
            by_cmp.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            by_key.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
        let w: Vec<f32> = v.iter().map(|x| *x as f32).collect();
        let mut by_cmp = w.clone();
        by_cmp.sort_by(f32::total_cmp);
        let mut by_key = w;
        by_key.sort_by_key(|x| total_order_key_f32(*x));
        assert_eq!(
            by_cmp.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
            by_key.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
        );
    }

    /// A walk's model holds the legs of every pose: its hind legs, swung back, reach
    /// past the rump, which then does not overhang them, and the few points above the
    /// leg band in that (inverted) window have a negative robust extent. The head end,
    /// overhanging its legs by its neck and head, is still the head.
    #[test]
    fn head_end_where_the_hind_legs_reach_past_the_rump() {
        let height = 0.76;
        let mut body: Vec<Sz> = Vec::new();
        // Trunk from s -0.35 to 0.58, 0.25 m wide, above the leg band.
        for i in 0..=93 {
            for j in 0..=10 {
                for k in 0..4 {
                    let s = -0.35 + 0.01 * i as f64;
                    body.push([s, -0.125 + 0.025 * j as f64, 0.45 + 0.08 * k as f64]);
                }
            }
        }
        // Neck and head ahead of the front legs at -s, 6 cm wide.
        for i in 1..=35 {
            for j in 0..=3 {
                body.push([-0.35 - 0.01 * i as f64, -0.03 + 0.02 * j as f64, 0.6]);
            }
        }
        // Two stray points above the leg band just past the rump, in the window
        // between the rump's end and the hind legs' reach.
        body.push([0.60, 0.02, 0.4]);
        body.push([0.61, -0.02, 0.4]);
        let front = Column {
            s_min: -0.2,
            s_max: 0.09,
            points: 350,
        };
        let hind = Column {
            s_min: 0.25,
            s_max: 0.62,
            points: 294,
        };
        let head = head_end(&body, &front, &hind, height);
        assert_eq!(head.sign, -1.0, "the head is towards -s");
        assert!(head.support > 0.9, "{}", head.support);
    }

    #[test]
    fn point_spacing_of_a_grid() {
        let mut pts = Vec::new();
        for i in 0..30 {
            for j in 0..20 {
                pts.push([i as f64 * 0.01, j as f64 * 0.01, 1.0]);
            }
        }
        assert!((point_spacing(&pts) - 0.01).abs() < 1e-6);
        assert_eq!(point_spacing(&pts[..1]), 0.0);
    }
}
