//! The pieces of one object that the clustering split apart: a rail of a crush or a
//! stall bar between an animal and the camera leaves it in strips, a near leg hides
//! the middle of the far one. Each strip is its own Euclidean cluster, and the largest
//! alone is a band of the animal (in a crush, the back above the top rail: every height
//! and width wrong).
//!
//! [`join_pieces`] takes an object's cluster (the animal's largest piece, in a
//! ground-aligned frame) and adds every other cluster that lies within its footprint
//! and comes near it, as a tape would go round the strips a rail leaves: the piece
//! must come within `join_m` of the object's points (joined pieces count, so the strips
//! join one after another) and lie in the object's footprint, the box of its ground
//! projection along the projection's principal axes grown by `margin_m`:
//! - across the long axis, at least `share` of the piece's points inside it: a person,
//!   a gate or a rail beside the animal stands outside it;
//! - along the long axis, at least `along_share` inside it: the rails run past the
//!   animal's ends, and a person in front of its head stands beyond them. The strip
//!   above the top rail may carry the neck and head out past the band below it (a
//!   bull's, 0.26 m), so that share is lower.
//!
//! The box has no top: the object may be a middle strip (in a crush the band between
//! two rails is often the largest), and the back above the top rail must join it. A
//! one-sided view sees less than half the animal's width, and the back's strip reaches
//! deeper than the flank's band: 0.8 of it across, not all.

use crate::cloud::Cloud;
use crate::params::{
    double_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
use crate::spatial::PointTree;

/// How pieces join an object.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `join_m` | 0.12 | a piece comes within this distance (m) of the object |
/// | `margin_m` | 0.05 | the footprint box grown by this (m) on every side |
/// | `share` | 0.8 | least share of a piece's points inside the box across its long axis |
/// | `along_share` | 0.5 | least share of a piece's points inside the box along its long axis |
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PieceParams {
    pub join_m: f64,
    pub margin_m: f64,
    pub share: f64,
    pub along_share: f64,
}

impl Default for PieceParams {
    fn default() -> Self {
        PieceParams {
            join_m: 0.12,
            margin_m: 0.05,
            share: 0.8,
            along_share: 0.5,
        }
    }
}

impl PieceParams {
    /// The parameters `pieces.*` of a node that joins an object's pieces
    /// ([`param_specs`]), each checked, naming the bad one.
    pub fn from_params(p: &Params) -> Result<PieceParams, ParamError> {
        let ranged = |name: &str, hi: f64| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && (0.0..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(ParamError::Invalid {
                    name: name.into(),
                    reason: format!("must be in [0, {hi}]"),
                    value: v.to_string(),
                })
            }
        };
        Ok(PieceParams {
            join_m: ranged("pieces.join_m", 10.0)?,
            margin_m: ranged("pieces.margin_m", 10.0)?,
            share: ranged("pieces.share", 1.0)?,
            along_share: ranged("pieces.along_share", 1.0)?,
        })
    }
}

/// The parameters of a node that joins the accepted object's pieces (the defaults of
/// [`PieceParams`]); `pieces.join_m` 0 turns the joining off.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = PieceParams::default();
    let dbl = |name: &str, v: f64, doc: &str| ParamSpec::new(name, ParamValue::Double(v), doc);
    let specs = vec![
        dbl("pieces.join_m", d.join_m, "other clusters coming within this distance (m) of the accepted one, and inside its footprint, are its pieces and join it (the strips a crush's rails leave); when no cluster alone is accepted, each is judged again with its pieces; 0: off"),
        dbl("pieces.margin_m", d.margin_m, "the accepted cluster's footprint box (its ground projection along its principal axes) grown by this (m) on every side"),
        dbl("pieces.share", d.share, "least share of a piece's points inside the footprint across its long axis, [0, 1]"),
        dbl("pieces.along_share", d.along_share, "least share of a piece's points inside the footprint along its long axis, [0, 1]"),
    ];
    with_ranges(specs, &RANGES)
}

/// The limits of [`param_specs`].
pub const RANGES: [(&str, ParamRange); 4] = [
    ("pieces.join_m", double_range(0.0, 10.0)),
    ("pieces.margin_m", double_range(0.0, 10.0)),
    ("pieces.share", double_range(0.0, 1.0)),
    ("pieces.along_share", double_range(0.0, 1.0)),
];

/// The point indices of each cluster of a labelled clusters cloud (a `uint32` field
/// `label`), by label ascending; points with a coordinate that is not finite belong to
/// no cluster. `Err` when the cloud has no label field.
pub fn label_groups(cloud: &Cloud) -> Result<std::collections::BTreeMap<u32, Vec<usize>>, String> {
    let labels = cloud
        .field("label")
        .map(|f| f.to_u32_vec())
        .ok_or("the clusters cloud has no label field")?;
    let mut groups: std::collections::BTreeMap<u32, Vec<usize>> = Default::default();
    for (i, p) in cloud.points().iter().enumerate() {
        if p.iter().all(|c| c.is_finite()) {
            groups.entry(labels[i]).or_default().push(i);
        }
    }
    Ok(groups)
}

/// The points of cluster `label` of a labelled clusters cloud (a `uint32` field
/// `label`, ground-aligned, as the segmenter publishes it) with its pieces among the
/// other clusters ([`join_pieces`]; none when `params.join_m` is 0), as indices into
/// the cloud: the cluster's first, then each piece's. Points with a coordinate that is
/// not finite belong to no cluster. `Err` when the cloud has no label field.
pub fn labelled_with_pieces(
    cloud: &Cloud,
    label: u32,
    params: &PieceParams,
) -> Result<Vec<usize>, String> {
    let mut groups = label_groups(cloud)?;
    let object = groups.remove(&label).unwrap_or_default();
    if params.join_m <= 0.0 || object.is_empty() {
        return Ok(object);
    }
    let others: Vec<Vec<usize>> = groups.into_values().collect();
    Ok(join_pieces(cloud.points(), &object, &others, params).0)
}

/// The footprint box of an object's points: their ground projection (x, y) along its
/// principal axes.
struct Footprint {
    centre: [f64; 2],
    axis: [f64; 2],
    lo: [f64; 2],
    hi: [f64; 2],
}

impl Footprint {
    fn of(points: &[[f32; 3]], idx: &[usize]) -> Option<Footprint> {
        let n = idx.len() as f64;
        if idx.is_empty() {
            return None;
        }
        let xy = |i: usize| [f64::from(points[i][0]), f64::from(points[i][1])];
        let mut centre = [0.0; 2];
        for &i in idx {
            let p = xy(i);
            centre = [centre[0] + p[0] / n, centre[1] + p[1] / n];
        }
        let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
        for &i in idx {
            let p = xy(i);
            let (dx, dy) = (p[0] - centre[0], p[1] - centre[1]);
            sxx += dx * dx;
            sxy += dx * dy;
            syy += dy * dy;
        }
        // The major axis of the 2 x 2 covariance.
        let angle = 0.5 * (2.0 * sxy).atan2(sxx - syy);
        let axis = [angle.cos(), angle.sin()];
        let mut fp = Footprint {
            centre,
            axis,
            lo: [f64::INFINITY; 2],
            hi: [f64::NEG_INFINITY; 2],
        };
        for &i in idx {
            let u = fp.local(&points[i]);
            fp.lo = [fp.lo[0].min(u[0]), fp.lo[1].min(u[1])];
            fp.hi = [fp.hi[0].max(u[0]), fp.hi[1].max(u[1])];
        }
        (fp.lo[0] <= fp.hi[0] && fp.lo[1] <= fp.hi[1]).then_some(fp)
    }

    /// A point's ground projection along the box's axes.
    fn local(&self, p: &[f32; 3]) -> [f64; 2] {
        let (dx, dy) = (
            f64::from(p[0]) - self.centre[0],
            f64::from(p[1]) - self.centre[1],
        );
        [
            dx * self.axis[0] + dy * self.axis[1],
            -dx * self.axis[1] + dy * self.axis[0],
        ]
    }

    /// Whether a point's projection lies within the box grown by `margin` along axis
    /// `k` (0 the long axis, 1 across it).
    fn holds_along(&self, p: &[f32; 3], k: usize, margin: f64) -> bool {
        let u = self.local(p)[k];
        u >= self.lo[k] - margin && u <= self.hi[k] + margin
    }
}

/// `object` (indices into `points`, a ground-aligned frame: z up) with the clusters of
/// `others` that are its pieces (see the module docs), and how many joined. The
/// object's own points come first, then each piece's in the order they joined.
pub fn join_pieces(
    points: &[[f32; 3]],
    object: &[usize],
    others: &[Vec<usize>],
    params: &PieceParams,
) -> (Vec<usize>, usize) {
    let mut out = object.to_vec();
    let Some(footprint) = Footprint::of(points, object) else {
        return (out, 0);
    };
    // Only the clusters mostly inside the footprint can join; each is asked whether it
    // comes near the object as it has grown, until none does.
    let mut waiting: Vec<&Vec<usize>> = others
        .iter()
        .filter(|c| {
            let within = |k: usize| {
                c.iter()
                    .filter(|&&i| footprint.holds_along(&points[i], k, params.margin_m))
                    .count() as f64
            };
            let n = c.len() as f64;
            !c.is_empty() && within(1) >= params.share * n && within(0) >= params.along_share * n
        })
        .collect();
    let reach = (params.join_m * params.join_m) as f32;
    let mut joined = 0;
    loop {
        let body: Vec<[f32; 3]> = out.iter().map(|&i| points[i]).collect();
        let tree = PointTree::new(&body);
        let (near, far): (Vec<&Vec<usize>>, Vec<&Vec<usize>>) =
            waiting.into_iter().partition(|c| {
                c.iter().any(|&i| {
                    tree.nearest_one(&points[i])
                        .is_some_and(|(_, d2)| d2 <= reach)
                })
            });
        if near.is_empty() {
            return (out, joined);
        }
        for c in near {
            out.extend_from_slice(c);
            joined += 1;
        }
        waiting = far;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box of points `lo..hi` on a 2 cm grid (its surface and inside), as indices
    /// appended to `points`.
    fn block(points: &mut Vec<[f32; 3]>, lo: [f32; 3], hi: [f32; 3]) -> Vec<usize> {
        let mut idx = Vec::new();
        let step = 0.02;
        let n = |k: usize| ((hi[k] - lo[k]) / step).round() as usize;
        for i in 0..=n(0) {
            for j in 0..=n(1) {
                for l in 0..=n(2) {
                    idx.push(points.len());
                    points.push([
                        lo[0] + step * i as f32,
                        lo[1] + step * j as f32,
                        lo[2] + step * l as f32,
                    ]);
                }
            }
        }
        idx
    }

    #[test]
    fn strips_join_one_after_another_and_a_rail_beside_them_does_not() {
        let mut pts = Vec::new();
        // A trunk in three strips 8 cm apart (two rails' shadows), the top one largest.
        let top = block(&mut pts, [-0.8, -0.25, 1.0], [0.8, 0.25, 1.3]);
        let middle = block(&mut pts, [-0.8, -0.25, 0.7], [0.8, 0.25, 0.92]);
        let low = block(&mut pts, [-0.7, -0.2, 0.5], [0.7, 0.2, 0.62]);
        // A rail beside the flank, running past both ends, 10 cm from the top strip.
        let rail = block(&mut pts, [-1.2, 0.35, 1.0], [1.2, 0.37, 1.02]);
        // A leg below the low strip, 15 cm under it: too far to join even through it.
        let leg = block(&mut pts, [0.5, 0.1, 0.0], [0.54, 0.14, 0.35]);
        let others = vec![middle.clone(), rail, low.clone(), leg];
        let (joined, n) = join_pieces(&pts, &top, &others, &PieceParams::default());
        assert_eq!(n, 2);
        assert_eq!(joined.len(), top.len() + middle.len() + low.len());
        // The low strip is more than join_m from the top one: it joined through the
        // middle one.
        let (alone, m) = join_pieces(&pts, &top, &others[2..], &PieceParams::default());
        assert_eq!((alone.len(), m), (top.len(), 0));
        // From the middle strip (the largest between two rails), the strip above it
        // joins as well as the one below.
        let others = vec![top.clone(), others[1].clone(), low.clone()];
        let (joined, n) = join_pieces(&pts, &middle, &others, &PieceParams::default());
        assert_eq!((joined.len(), n), (top.len() + middle.len() + low.len(), 2));
    }

    #[test]
    fn a_strip_carrying_the_head_past_the_band_joins_a_person_in_front_or_beside_does_not() {
        let mut pts = Vec::new();
        // The band between two rails, the largest piece.
        let band = block(&mut pts, [-0.8, -0.25, 0.7], [0.8, 0.25, 1.0]);
        // The strip above the top rail, with the neck and head 0.3 m past the band's end.
        let strip = block(&mut pts, [-0.8, -0.2, 1.08], [1.1, 0.2, 1.2]);
        // A person standing in front of the head, touching it.
        let in_front = block(&mut pts, [1.14, -0.15, 0.0], [1.5, 0.15, 1.7]);
        // A person standing beside the flank, leaning on it.
        let beside = block(&mut pts, [-0.2, 0.3, 0.0], [0.2, 0.6, 1.7]);
        let others = vec![in_front, strip.clone(), beside];
        let (joined, n) = join_pieces(&pts, &band, &others, &PieceParams::default());
        assert_eq!((joined.len(), n), (band.len() + strip.len(), 1));
    }

    #[test]
    fn a_labelled_cluster_comes_with_its_pieces_unless_joining_is_off() {
        use crate::cloud::Field;
        let mut pts = Vec::new();
        let band = block(&mut pts, [-0.8, -0.25, 0.7], [0.8, 0.25, 1.0]);
        let strip = block(&mut pts, [-0.8, -0.2, 1.08], [0.8, 0.2, 1.2]);
        let beside = block(&mut pts, [-0.2, 0.3, 0.0], [0.2, 0.6, 1.7]);
        let mut labels = vec![0u32; pts.len()];
        for (group, label) in [(&strip, 1), (&beside, 2), (&band, 7)] {
            for &i in group.iter() {
                labels[i] = label;
            }
        }
        // A point of the band that is not finite belongs to no cluster.
        pts[band[0]][2] = f32::NAN;
        let mut cloud = Cloud::new(pts);
        cloud
            .add_field(Field::from_u32("label", &labels))
            .expect("one per point");
        let d = PieceParams::default();
        let joined = labelled_with_pieces(&cloud, 7, &d).expect("labelled");
        assert_eq!(joined.len(), band.len() - 1 + strip.len());
        assert_eq!(joined[..band.len() - 1], band[1..]);
        let off = PieceParams { join_m: 0.0, ..d };
        assert_eq!(
            labelled_with_pieces(&cloud, 7, &off).expect("labelled"),
            band[1..]
        );
        assert!(labelled_with_pieces(&cloud, 9, &d)
            .expect("labelled")
            .is_empty());
        assert!(labelled_with_pieces(&Cloud::new(vec![[0.0; 3]]), 0, &d).is_err());
    }

    #[test]
    fn nothing_to_join_gives_the_object_back() {
        let mut pts = Vec::new();
        let a = block(&mut pts, [0.0, 0.0, 0.5], [0.2, 0.2, 0.7]);
        assert_eq!(
            join_pieces(&pts, &a, &[], &PieceParams::default()),
            (a.clone(), 0)
        );
        assert_eq!(
            join_pieces(&pts, &[], std::slice::from_ref(&a), &PieceParams::default()),
            (vec![], 0)
        );
        assert_eq!(
            join_pieces(&pts, &a, &[vec![]], &PieceParams::default()),
            (a, 0)
        );
    }
}
