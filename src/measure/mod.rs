//! The measurer stage: body dimensions of one animal from its point cloud, with every
//! landmark found from the geometry alone (no clicking, no training, nothing the
//! simulator knows).
//!
//! Input: the animal's points in a ground-aligned frame (z up, ground at z = 0), one view
//! or several merged, and the species. Output: a [`Measurement`]: the `BodySize` fields,
//! the landmarks they were taken at, the measured segments and the girth loop (for
//! markers), and a confidence with the reasons it fell.
//!
//! | step | module | method |
//! |---|---|---|
//! | body axis, head end | [`axis`] | PCA of the trunk's ground projection; the head end by the neck/head cue |
//! | profiles | [`profile`] | thin slices along the axis: dorsal line, ventral line, widths, leg columns |
//! | landmarks | [`landmarks`] | extrema of the profiles in windows scaled by the trunk length |
//! | no legs | [`legless`] | a fallback: virtual leg columns from the trunk's shape, by body proportion |
//! | sections | [`section`] | girth and rump sections, completed by left/right symmetry |
//! | shadows | [`shadow`] | bands an occluder leaves empty across the trunk: a top at one's edge is not measured |
//! | weight | [`weight`] | published girth/length formulas per species (an estimate) |
//!
//! The definitions are the mission's (standard animal-science practice): heights are
//! the highest trunk point over the landmark region above the ground; chest depth is the
//! withers height minus the lowest trunk point of the girth section; chest and rump width
//! the lateral extent of the sections at the girth and at the hips; body length from the
//! point of shoulder to the pin bone; heart girth the perimeter of the convex hull of the
//! girth section (as a tape lies around it).
//!
//! A dimension that cannot be observed in the cloud given (the far side of a one-sided
//! view for a width, say) is NaN, never a guess; the confidence falls with every
//! landmark that is weakly supported and every dimension that is missing.
//!
//! Checked against the simulator's exact truth (`camera::truth`, ray-cast on the
//! generated surface with the same definitions) on animals of many builds, postures and
//! both trunk families, by `accuracy` and the tests in `tests/measure_accuracy.rs`.

pub mod axis;
pub mod landmarks;
pub mod legless;
pub mod mesh_section;
pub mod profile;
pub mod section;
pub mod shadow;
pub mod weight;

use crate::msg::{BodySize, Header};
use crate::params::{ParamError, ParamSpec, ParamValue, Params};
pub use crate::species::Species;
pub use mesh_section::{GirthSource, SectionPlane};
use thiserror::Error;

/// A point in the ground frame, metres.
pub type P3 = [f64; 3];

/// Why an animal could not be measured at all (single dimensions that cannot be
/// observed are NaN in the [`Measurement`] instead).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MeasureError {
    /// Too few finite points above the ground to be an animal.
    #[error("too few points to measure: {points} finite points above {min_height_m} m (at least {needed} needed)")]
    TooFewPoints {
        points: usize,
        needed: usize,
        min_height_m: f64,
    },
    /// The cloud is not elongated enough for a body axis.
    #[error("no body axis: the cloud's footprint is {length_m:.3} m x {width_m:.3} m, not an animal's elongated shape")]
    NoAxis { length_m: f64, width_m: f64 },
    /// No trunk could be told apart from legs, neck and head.
    #[error("no trunk found: {0}")]
    NoTrunk(String),
}

/// Everything the measurer needs to know. Windows along the body are fractions of the
/// **leg base** (the distance between the front and the hind leg columns along the
/// axis), so the same parameters serve a lamb and a bull; lengths named `_m` are metres.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `min_height_m` | 0.03 | points below this are ground residue, not animal |
/// | `min_points` | 200 | fewer points: no measurement |
/// | `band_m` | 0.015 | half height of the horizontal bands the front and rear ends are read in |
/// | `withers_window` | [-0.35, 0.12] | withers search, relative to the front legs' centre, leg bases |
/// | `hip_window` | [-0.15, 0.30] | hip search, relative to the hind legs' centre, leg bases |
/// | `back_window` | 0.1 | half width of the back search about the withers-hip midpoint, fraction of their distance |
/// | `girth_behind` | 0.5 | girth section this many front-leg thicknesses behind the front legs' rear edge |
/// | `section_half` | 0.3 | half thickness of a section slab, front-leg thicknesses |
/// | `both_sides_coverage` | 0.6 | a section seen on both sides covers at least this fraction of directions |
/// | `girth_source` | points | heart girth on the section's points, or on the mesh's section ([`mesh_section`]) |
/// | `weight` | Schaeffer; Canul-Solis | see [`weight`] |
/// | `legless` | true | without leg columns, windows from the trunk ([`legless`]) |
///
/// No body proportion places a landmark: the point of shoulder is the front's extreme
/// below the neck and the pin bone the rear's extreme, both found on the surface.
#[derive(Debug, Clone, PartialEq)]
pub struct MeasureParams {
    pub min_height_m: f64,
    pub min_points: usize,
    pub band_m: f64,
    pub withers_window: [f64; 2],
    pub hip_window: [f64; 2],
    pub back_window: f64,
    pub girth_behind: f64,
    pub section_half: f64,
    pub both_sides_coverage: f64,
    pub girth_source: GirthSource,
    pub weight: weight::WeightParams,
    /// Without leg columns, place the windows from the trunk's own shape
    /// ([`legless`], lower confidence); false: refuse with [`MeasureError::NoTrunk`]
    /// (`scan` does, to test whether a stance found without a floor carries legs). Not a
    /// node parameter: true unless a caller sets it.
    pub legless: bool,
}

impl Default for MeasureParams {
    fn default() -> Self {
        MeasureParams {
            min_height_m: 0.03,
            min_points: 200,
            band_m: 0.015,
            withers_window: [-0.35, 0.12],
            hip_window: [-0.15, 0.30],
            back_window: 0.1,
            girth_behind: 0.5,
            section_half: 0.3,
            both_sides_coverage: 0.6,
            girth_source: GirthSource::Points,
            weight: weight::WeightParams::default(),
            legless: true,
        }
    }
}

fn invalid(name: &str, rule: &str, got: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: rule.into(),
        value: got.to_string(),
    }
}

impl MeasureParams {
    /// Reads the `measure.*` and `weight.*` parameters (see [`param_specs`]), checking
    /// each.
    pub fn from_params(p: &Params) -> Result<MeasureParams, ParamError> {
        let ranged = |name: &str, lo: f64, hi: f64| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && v > lo && v < hi {
                Ok(v)
            } else {
                Err(invalid(name, &format!("must be in ({lo}, {hi})"), v))
            }
        };
        let window = |name: &str| -> Result<[f64; 2], ParamError> {
            match p.f64s(name)? {
                [a, b] if a.is_finite() && b.is_finite() && a < b => Ok([*a, *b]),
                other => Err(invalid(
                    name,
                    "must be [from, to] with from < to (leg bases)",
                    format!("{other:?}"),
                )),
            }
        };
        let min_points = p.i64("measure.min_points")?;
        if min_points < 10 {
            return Err(invalid("measure.min_points", "must be >= 10", min_points));
        }
        let min_height_m = p.f64("measure.min_height_m")?;
        if !(min_height_m.is_finite() && min_height_m >= 0.0) {
            return Err(invalid(
                "measure.min_height_m",
                "must be >= 0",
                min_height_m,
            ));
        }
        Ok(MeasureParams {
            min_height_m,
            min_points: min_points as usize,
            band_m: ranged("measure.band_m", 0.0, 1.0)?,
            withers_window: window("measure.withers_window")?,
            hip_window: window("measure.hip_window")?,
            back_window: ranged("measure.back_window", 0.0, 0.5)?,
            girth_behind: ranged("measure.girth_behind", 0.0, 5.0)?,
            section_half: ranged("measure.section_half", 0.0, 5.0)?,
            both_sides_coverage: ranged("measure.both_sides_coverage", 0.0, 1.0)?,
            girth_source: {
                let name = p.string("measure.girth_source")?;
                GirthSource::from_name(name).ok_or_else(|| {
                    invalid("measure.girth_source", "must be points or mesh", name)
                })?
            },
            weight: weight::WeightParams::from_params(p)?,
            legless: true,
        })
    }
}

/// The `measure.*` and `weight.*` parameter declarations, defaults from
/// [`MeasureParams::default`].
pub fn param_specs() -> Vec<ParamSpec> {
    let d = MeasureParams::default();
    let dbl = |name: &str, v: f64, doc: &str| ParamSpec::new(name, ParamValue::Double(v), doc);
    let win = |name: &str, v: [f64; 2], doc: &str| {
        ParamSpec::new(name, ParamValue::DoubleArray(v.to_vec()), doc)
    };
    let mut specs = vec![
        dbl("measure.min_height_m", d.min_height_m, "points lower than this above the ground are ground residue, m (>= 0)"),
        ParamSpec::new("measure.min_points", ParamValue::Integer(d.min_points as i64), "fewer animal points than this: no measurement (>= 10)"),
        dbl("measure.band_m", d.band_m, "half height of the bands the front and rear outlines are read in, m, in (0, 1)"),
        win("measure.withers_window", d.withers_window, "withers search [from, to] about the front legs, leg bases (front-hind leg distance)"),
        win("measure.hip_window", d.hip_window, "hip search [from, to] about the hind legs, leg bases"),
        dbl("measure.back_window", d.back_window, "half width of the back search about the withers-hip midpoint, fraction of their distance, in (0, 0.5)"),
        dbl("measure.girth_behind", d.girth_behind, "girth section this many front-leg thicknesses behind the legs' rear edge, in (0, 5)"),
        dbl("measure.section_half", d.section_half, "half thickness of a section slab, front-leg thicknesses, in (0, 5)"),
        dbl("measure.both_sides_coverage", d.both_sides_coverage, "a section covering at least this fraction of directions was seen on both sides, in (0, 1)"),
        ParamSpec::new("measure.girth_source", ParamValue::String(d.girth_source.name().into()), "heart girth on the girth section's points (points) or on the section of the slab's surface mesh (mesh)"),
    ];
    specs.extend(weight::param_specs());
    specs
}

/// How a landmark was found and how well the points support it.
#[derive(Debug, Clone, PartialEq)]
pub struct Landmark {
    /// Ground-frame position, metres.
    pub position: P3,
    /// 0 (not supported) to 1 (many points, a clear extremum).
    pub support: f64,
}

/// The landmarks a measurement was taken at (ground frame). `None`: not found.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Landmarks {
    /// Top of the withers (highest trunk point over the scapulae).
    pub withers: Option<Landmark>,
    /// Top of the hips (highest point over the sacrum).
    pub hip: Option<Landmark>,
    /// The back midway between withers and hips.
    pub back: Option<Landmark>,
    /// Point of shoulder (the chest's front-most point, below the neck).
    pub shoulder_point: Option<Landmark>,
    /// Pin bone (the trunk's rear-most point).
    pub pin_bone: Option<Landmark>,
    /// Lowest trunk point of the girth section (the chest floor).
    pub chest_floor: Option<Landmark>,
}

impl Landmarks {
    /// Every landmark found, with its name (`withers`, `hip`, ...).
    pub fn named(&self) -> Vec<(&'static str, &Landmark)> {
        [
            ("withers", &self.withers),
            ("hip", &self.hip),
            ("back", &self.back),
            ("shoulder_point", &self.shoulder_point),
            ("pin_bone", &self.pin_bone),
            ("chest_floor", &self.chest_floor),
        ]
        .into_iter()
        .filter_map(|(n, l)| l.as_ref().map(|l| (n, l)))
        .collect()
    }
}

/// The body axis the animal was measured along (ground frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyAxis {
    /// A point on the axis (the trunk's centre on the ground), metres.
    pub origin: [f64; 2],
    /// Unit direction towards the head, in the ground plane.
    pub forward: [f64; 2],
    /// How clearly the head end was told from the tail end, 0 to 1.
    pub head_support: f64,
}

/// A measured cross-section (girth or rump), for display and checks.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SectionLoop {
    /// The closed loop (convex hull, completed by symmetry where one side was not seen),
    /// ground frame, in order around the section.
    pub points: Vec<P3>,
    /// True when one side was completed by mirroring across the mid-sagittal plane.
    pub mirrored: bool,
    /// The section's plane (None: no section was placed).
    pub plane: Option<SectionPlane>,
}

/// One animal's measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct Measurement {
    pub species: Species,
    pub withers_height_m: f64,
    pub hip_height_m: f64,
    pub back_height_m: f64,
    pub chest_depth_m: f64,
    pub chest_width_m: f64,
    pub rump_width_m: f64,
    pub body_length_m: f64,
    pub heart_girth_m: f64,
    /// From [`weight`]: an estimate from girth and length, not a measurement.
    pub estimated_weight_kg: f64,
    /// 0 to 1 (see the module documentation).
    pub confidence: f32,
    /// Points that were measured (finite, above the ground residue).
    pub num_points: u32,
    pub axis: BodyAxis,
    pub landmarks: Landmarks,
    pub girth: SectionLoop,
    pub rump: SectionLoop,
    /// Why the confidence fell or a dimension is NaN, one line each.
    pub notes: Vec<String>,
}

impl Measurement {
    /// The measurement as a `BodySize` message.
    pub fn to_body_size(&self, header: Header, animal_id: &str, num_views: u32) -> BodySize {
        BodySize {
            header,
            animal_id: animal_id.to_string(),
            species: self.species.name().to_string(),
            withers_height_m: self.withers_height_m,
            hip_height_m: self.hip_height_m,
            back_height_m: self.back_height_m,
            chest_depth_m: self.chest_depth_m,
            chest_width_m: self.chest_width_m,
            rump_width_m: self.rump_width_m,
            body_length_m: self.body_length_m,
            heart_girth_m: self.heart_girth_m,
            estimated_weight_kg: self.estimated_weight_kg,
            confidence: self.confidence,
            num_points: self.num_points,
            num_views,
        }
    }

    /// The straight segments each linear dimension was measured along, with the
    /// dimension's name (`withers_height`, `body_length`, ...), for markers. Heights go
    /// from the landmark straight down to the ground.
    pub fn segments(&self) -> Vec<(&'static str, P3, P3)> {
        let mut out = Vec::new();
        let lm = &self.landmarks;
        let down = |p: &P3| [p[0], p[1], 0.0];
        for (name, l, v) in [
            ("withers_height", &lm.withers, self.withers_height_m),
            ("hip_height", &lm.hip, self.hip_height_m),
            ("back_height", &lm.back, self.back_height_m),
        ] {
            if let (Some(l), true) = (l, v.is_finite()) {
                out.push((name, l.position, down(&l.position)));
            }
        }
        if let (Some(a), Some(b), true) = (
            &lm.shoulder_point,
            &lm.pin_bone,
            self.body_length_m.is_finite(),
        ) {
            out.push(("body_length", a.position, b.position));
        }
        if let (Some(w), Some(c), true) =
            (&lm.withers, &lm.chest_floor, self.chest_depth_m.is_finite())
        {
            let top = w.position;
            out.push(("chest_depth", top, [top[0], top[1], c.position[2]]));
        }
        out
    }
}

/// Measures one animal: `points` in the ground frame (z up, ground z = 0), non-finite
/// points ignored.
pub fn measure(
    points: &[[f32; 3]],
    species: Species,
    params: &MeasureParams,
) -> Result<Measurement, MeasureError> {
    let mut m = landmarks::measure_points(points, species, params)?;
    if params.girth_source == GirthSource::Mesh {
        girth_on_mesh(&mut m, points, params);
    }
    Ok(m)
}

/// Replaces the heart girth by the perimeter of the mesh's section at the girth plane
/// ([`mesh_section`]) when the section was seen on both sides; otherwise keeps the
/// points' answer and says why.
fn girth_on_mesh(m: &mut Measurement, points: &[[f32; 3]], params: &MeasureParams) {
    let Some(plane) = m.girth.plane else {
        return;
    };
    if m.girth.mirrored || !m.heart_girth_m.is_finite() {
        m.notes.push(
            "heart girth from the points: the girth section was not seen on both sides, so its mesh is not closed round".into(),
        );
        return;
    }
    match mesh_section::mesh_girth(points, &plane, &crate::mesh::MeshParams::default()) {
        Ok(s) => {
            m.heart_girth_m = s.perimeter;
            m.girth.points = s.hull.iter().map(|q| plane.to_ground(q[0], q[1])).collect();
            m.estimated_weight_kg =
                weight::estimate_kg(m.species, m.heart_girth_m, m.body_length_m, &params.weight);
            m.notes.push(format!(
                "heart girth on the mesh's section: {} crossing points, {} pieces ({} open, bridged by the tape)",
                s.crossings, s.pieces, s.open_pieces
            ));
        }
        Err(e) => m.notes.push(format!("heart girth from the points: {e}")),
    }
}
