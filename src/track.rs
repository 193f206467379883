//! Tracks: an animal seen over many frames is one track (one `animal_id`), and its
//! published estimate combines the track's frames robustly.
//!
//! | step | rule | parameter |
//! |---|---|---|
//! | expire | a track not measured for longer than the timeout ends (stamps, not wall time, so offline runs behave as live ones; a stamp that jumps back by more than the timeout, a looping bag, also ends it) | `track.timeout_s` |
//! | associate | a measurement joins the nearest live track of its species whose last position (the body axis origin on the ground) is within the jump distance | `track.max_jump_m` |
//! | start | otherwise a new track starts: `<prefix><n>`, n = 1, 2, ... in order of appearance | `track.id_prefix` |
//! | window | a track combines its newest frames only | `track.max_frames` |
//! | combine | every BodySize field is the median over the window's frames of its finite values (NaN when no frame measured it); `num_points` the median too; `num_views` the frames combined | |
//! | confidence | the median of the frames' confidences times their agreement: over the fields measured, the mean fraction of frames within the tolerance (relative) of the median | `track.agreement_tolerance` |
//!
//! A median over frames ignores a minority of bad frames (a leg hiding the chest floor,
//! a person touching the cluster) where a mean would be pulled; frames that disagree
//! lower the confidence instead of being averaged into a number that looks precise.
//! Combining does not raise the confidence above the typical frame's.
//!
//! Limits: association is by position and time only, so two animals of one species that
//! swap places within the jump distance and the timeout stay one track; the species
//! change always starts a new one.
//!
//! Checked by the unit tests below on hand-made measurements (medians, NaN fields,
//! jumps, timeouts, species, windows, alternating animals).

use crate::measure::{Measurement, Species};
use crate::msg::{BodySize, Header};
use crate::params::{ParamError, ParamSpec, ParamValue, Params};
use std::collections::VecDeque;

/// How tracks are formed and combined (see the module documentation).
///
/// | field | default | meaning |
/// |---|---|---|
/// | `id_prefix` | `track-` | `animal_id` is the prefix and the track's number |
/// | `max_jump_m` | 0.5 | farther from a track's last position: another animal |
/// | `timeout_s` | 2.0 | not measured for longer: the track ends |
/// | `max_frames` | 100 | frames a track combines (the newest) |
/// | `agreement_tolerance` | 0.02 | a frame agrees on a field within this fraction of the median |
#[derive(Debug, Clone, PartialEq)]
pub struct TrackParams {
    pub id_prefix: String,
    pub max_jump_m: f64,
    pub timeout_s: f64,
    pub max_frames: usize,
    pub agreement_tolerance: f64,
}

impl Default for TrackParams {
    fn default() -> Self {
        TrackParams {
            id_prefix: "track-".into(),
            max_jump_m: 0.5,
            timeout_s: 2.0,
            max_frames: 100,
            agreement_tolerance: 0.02,
        }
    }
}

fn invalid(name: &str, reason: &str, value: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.to_string(),
    }
}

impl TrackParams {
    /// Reads the `track.*` parameters (see [`param_specs`]), checking each.
    pub fn from_params(p: &Params) -> Result<TrackParams, ParamError> {
        let positive = |name: &str| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(invalid(name, "must be > 0", v))
            }
        };
        let max_frames = p.i64("track.max_frames")?;
        if max_frames < 1 {
            return Err(invalid("track.max_frames", "must be >= 1", max_frames));
        }
        let tolerance = positive("track.agreement_tolerance")?;
        if tolerance >= 1.0 {
            return Err(invalid(
                "track.agreement_tolerance",
                "must be in (0, 1)",
                tolerance,
            ));
        }
        Ok(TrackParams {
            id_prefix: p.string("track.id_prefix")?.to_string(),
            max_jump_m: positive("track.max_jump_m")?,
            timeout_s: positive("track.timeout_s")?,
            max_frames: max_frames as usize,
            agreement_tolerance: tolerance,
        })
    }
}

/// The `track.*` parameter declarations, defaults from [`TrackParams::default`].
pub fn param_specs() -> Vec<ParamSpec> {
    let d = TrackParams::default();
    let dbl = |name: &str, v: f64, doc: &str| ParamSpec::new(name, ParamValue::Double(v), doc);
    vec![
        ParamSpec::new(
            "track.id_prefix",
            ParamValue::String(d.id_prefix.clone()),
            "animal_id of a track: this prefix and the track's number (1, 2, ...)",
        ),
        dbl(
            "track.max_jump_m",
            d.max_jump_m,
            "an animal farther than this from a track's last position starts another track, m (> 0)",
        ),
        dbl(
            "track.timeout_s",
            d.timeout_s,
            "a track not measured for longer than this (by stamps) ends, s (> 0)",
        ),
        ParamSpec::new(
            "track.max_frames",
            ParamValue::Integer(d.max_frames as i64),
            "a track combines its newest this many frames (>= 1)",
        ),
        dbl(
            "track.agreement_tolerance",
            d.agreement_tolerance,
            "a frame agrees with the track's median within this fraction, for the confidence, in (0, 1)",
        ),
    ]
}

/// The BodySize fields a track combines, in message order.
pub const FIELDS: [&str; 9] = [
    "withers_height_m",
    "hip_height_m",
    "back_height_m",
    "chest_depth_m",
    "chest_width_m",
    "rump_width_m",
    "body_length_m",
    "heart_girth_m",
    "estimated_weight_kg",
];

fn values(m: &Measurement) -> [f64; 9] {
    [
        m.withers_height_m,
        m.hip_height_m,
        m.back_height_m,
        m.chest_depth_m,
        m.chest_width_m,
        m.rump_width_m,
        m.body_length_m,
        m.heart_girth_m,
        m.estimated_weight_kg,
    ]
}

/// One frame of a track.
#[derive(Debug, Clone, PartialEq)]
struct View {
    values: [f64; 9],
    confidence: f64,
    num_points: u32,
}

/// One animal over the frames it was measured in.
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// The `animal_id` it publishes.
    pub id: String,
    pub species: Species,
    /// Where it was last seen (body axis origin on the ground), metres.
    pub position: [f64; 2],
    /// Stamp of its newest frame, nanoseconds.
    pub last_stamp_ns: i64,
    /// Frames it was measured in since it started (the window keeps the newest).
    pub total_frames: u64,
    views: VecDeque<View>,
}

/// The median of the finite values (the mean of the middle two for an even count).
fn median(mut v: Vec<f64>) -> f64 {
    v.retain(|x| x.is_finite());
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

impl Track {
    /// Frames the estimate combines now.
    pub fn frames(&self) -> usize {
        self.views.len()
    }

    /// The combined estimate (see the module documentation) as a BodySize.
    pub fn estimate(&self, header: Header, tolerance: f64) -> BodySize {
        let mut combined = [f64::NAN; 9];
        let mut agreement = Vec::new();
        for (i, c) in combined.iter_mut().enumerate() {
            let column: Vec<f64> = self.views.iter().map(|v| v.values[i]).collect();
            *c = median(column.clone());
            if c.is_finite() {
                let finite: Vec<f64> = column.into_iter().filter(|x| x.is_finite()).collect();
                let within = finite
                    .iter()
                    .filter(|x| (**x - *c).abs() <= tolerance * c.abs())
                    .count();
                agreement.push(within as f64 / finite.len() as f64);
            }
        }
        let agreement = if agreement.is_empty() {
            0.0
        } else {
            agreement.iter().sum::<f64>() / agreement.len() as f64
        };
        let confidence = median(self.views.iter().map(|v| v.confidence).collect());
        let confidence = if confidence.is_finite() {
            (confidence * agreement).clamp(0.0, 1.0)
        } else {
            0.0
        };
        let num_points = median(self.views.iter().map(|v| f64::from(v.num_points)).collect());
        BodySize {
            header,
            animal_id: self.id.clone(),
            species: self.species.name().to_string(),
            withers_height_m: combined[0],
            hip_height_m: combined[1],
            back_height_m: combined[2],
            chest_depth_m: combined[3],
            chest_width_m: combined[4],
            rump_width_m: combined[5],
            body_length_m: combined[6],
            heart_girth_m: combined[7],
            estimated_weight_kg: combined[8],
            confidence: confidence as f32,
            num_points: if num_points.is_finite() {
                num_points.round() as u32
            } else {
                0
            },
            num_views: self.views.len() as u32,
        }
    }
}

/// What one measurement did to the tracks.
#[derive(Debug, Clone, PartialEq)]
pub struct Update {
    /// The track's combined estimate, stamped and framed as the measurement's header.
    pub body_size: BodySize,
    /// True when this measurement started the track.
    pub new_track: bool,
}

/// The live tracks of one measurer.
#[derive(Debug, Clone)]
pub struct Tracker {
    params: TrackParams,
    tracks: Vec<Track>,
    started: u64,
}

impl Tracker {
    pub fn new(params: TrackParams) -> Tracker {
        Tracker {
            params,
            tracks: Vec::new(),
            started: 0,
        }
    }

    /// A tracker whose numbering continues after `started` tracks (so that a measurer
    /// rebuilt with new parameters never gives a second animal an id already used).
    pub fn continuing(params: TrackParams, started: u64) -> Tracker {
        Tracker {
            started,
            ..Tracker::new(params)
        }
    }

    pub fn params(&self) -> &TrackParams {
        &self.params
    }

    /// The live tracks (after the latest update's expiry).
    pub fn tracks(&self) -> &[Track] {
        &self.tracks
    }

    /// Tracks started so far.
    pub fn started(&self) -> u64 {
        self.started
    }

    /// Adds one measurement taken at `header.stamp`: expires old tracks, joins or starts
    /// one, and returns its combined estimate.
    pub fn update(&mut self, m: &Measurement, header: Header) -> Update {
        let stamp_ns = header.stamp.to_ns();
        let timeout_ns = self.params.timeout_s * 1e9;
        self.tracks
            .retain(|t| (stamp_ns.saturating_sub(t.last_stamp_ns) as f64).abs() <= timeout_ns);
        let position = m.axis.origin;
        let known_position = position.iter().all(|v| v.is_finite());
        let candidates = self
            .tracks
            .iter()
            .enumerate()
            .filter(|(_, t)| t.species == m.species);
        let chosen = if known_position {
            candidates
                .map(|(i, t)| {
                    let d = (t.position[0] - position[0]).hypot(t.position[1] - position[1]);
                    (i, if d.is_finite() { d } else { f64::INFINITY })
                })
                .filter(|(_, d)| *d <= self.params.max_jump_m)
                .min_by(|a, b| a.1.total_cmp(&b.1))
                .map(|(i, _)| i)
        } else {
            // No position to compare: the species' most recently measured track.
            candidates
                .max_by_key(|(_, t)| t.last_stamp_ns)
                .map(|(i, _)| i)
        };
        let new_track = chosen.is_none();
        let index = match chosen {
            Some(i) => i,
            None => {
                self.started += 1;
                self.tracks.push(Track {
                    id: format!("{}{}", self.params.id_prefix, self.started),
                    species: m.species,
                    position,
                    last_stamp_ns: stamp_ns,
                    total_frames: 0,
                    views: VecDeque::new(),
                });
                self.tracks.len() - 1
            }
        };
        let max_frames = self.params.max_frames;
        let track = &mut self.tracks[index];
        if known_position {
            track.position = position;
        }
        track.last_stamp_ns = stamp_ns;
        track.total_frames += 1;
        track.views.push_back(View {
            values: values(m),
            confidence: if m.confidence.is_finite() {
                f64::from(m.confidence)
            } else {
                0.0
            },
            num_points: m.num_points,
        });
        while track.views.len() > max_frames {
            track.views.pop_front();
        }
        Update {
            body_size: track.estimate(header, self.params.agreement_tolerance),
            new_track,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{BodyAxis, Landmarks, SectionLoop};
    use crate::msg::Time;

    /// A hand-made measurement at `x` on the ground with the given withers height
    /// (the other fields follow from it), confidence 0.8.
    fn m(species: Species, x: f64, withers: f64) -> Measurement {
        Measurement {
            species,
            withers_height_m: withers,
            hip_height_m: withers + 0.05,
            back_height_m: withers - 0.04,
            chest_depth_m: withers * 0.5,
            chest_width_m: f64::NAN,
            rump_width_m: 0.5,
            body_length_m: withers * 1.15,
            heart_girth_m: withers * 1.4,
            estimated_weight_kg: 500.0,
            confidence: 0.8,
            num_points: 1000,
            axis: BodyAxis {
                origin: [x, 0.0],
                forward: [1.0, 0.0],
                head_support: 1.0,
            },
            landmarks: Landmarks::default(),
            girth: SectionLoop::default(),
            rump: SectionLoop::default(),
            notes: Vec::new(),
        }
    }

    fn at(ms: i64) -> Header {
        Header {
            stamp: Time::from_ns(ms * 1_000_000),
            frame_id: "ground".into(),
        }
    }

    #[test]
    fn one_animal_is_one_track_and_its_fields_are_medians() {
        let mut t = Tracker::new(TrackParams::default());
        let withers = [1.40, 1.42, 1.90, 1.41, 1.43];
        let mut last = None;
        for (i, w) in withers.iter().enumerate() {
            let mut frame = m(Species::Cattle, 0.05 * i as f64, *w);
            frame.num_points = 1000 + i as u32;
            let u = t.update(&frame, at(100 * i as i64));
            assert_eq!(u.new_track, i == 0);
            assert_eq!(u.body_size.animal_id, "track-1");
            assert_eq!(u.body_size.num_views, i as u32 + 1);
            last = Some(u.body_size);
        }
        let b = last.expect("updated");
        // The outlier (1.90) does not move the median.
        assert!((b.withers_height_m - 1.42).abs() < 1e-12, "{b:?}");
        assert!((b.hip_height_m - 1.47).abs() < 1e-12);
        assert!((b.heart_girth_m - 1.42 * 1.4).abs() < 1e-12);
        // A field no frame measured stays NaN.
        assert!(b.chest_width_m.is_nan());
        assert_eq!(b.num_points, 1002);
        assert_eq!(b.species, "cattle");
        assert_eq!(b.header, at(400));
        // Eight fields measured; one frame in five disagrees on the six that follow the
        // withers height (rump width and weight are the same in every frame).
        let agreement = (2.0 * 1.0 + 6.0 * 0.8) / 8.0;
        assert!(
            (f64::from(b.confidence) - 0.8 * agreement).abs() < 1e-6,
            "{}",
            b.confidence
        );
        assert_eq!(t.tracks().len(), 1);
        assert_eq!(t.tracks()[0].total_frames, 5);
    }

    #[test]
    fn nan_frames_are_ignored_per_field() {
        let mut t = Tracker::new(TrackParams::default());
        let mut a = m(Species::Sheep, 0.0, 0.70);
        a.heart_girth_m = f64::NAN;
        let b = m(Species::Sheep, 0.0, 0.72);
        t.update(&a, at(0));
        let u = t.update(&b, at(100));
        assert!((u.body_size.withers_height_m - 0.71).abs() < 1e-12);
        // Only the second frame measured the girth: its value, not a NaN-polluted mean.
        assert!((u.body_size.heart_girth_m - 0.72 * 1.4).abs() < 1e-12);
        assert_eq!(u.body_size.num_views, 2);
    }

    #[test]
    fn a_jump_a_timeout_or_another_species_starts_a_new_track() {
        let mut t = Tracker::new(TrackParams::default());
        assert!(t.update(&m(Species::Cattle, 0.0, 1.4), at(0)).new_track);
        // Walking: small steps stay on track.
        let u = t.update(&m(Species::Cattle, 0.3, 1.4), at(100));
        assert!(!u.new_track);
        // A jump of 2 m: another animal.
        let u = t.update(&m(Species::Cattle, 2.3, 1.4), at(200));
        assert!(u.new_track);
        assert_eq!(u.body_size.animal_id, "track-2");
        assert_eq!(u.body_size.num_views, 1);
        // Nothing near track-2 for 3 s: it ended; the next one at its place is track-3.
        let u = t.update(&m(Species::Cattle, 2.3, 1.4), at(3300));
        assert!(u.new_track);
        assert_eq!(u.body_size.animal_id, "track-3");
        assert_eq!(t.tracks().len(), 1, "track-1 and track-2 expired");
        // A sheep at the same place.
        let u = t.update(&m(Species::Sheep, 2.3, 0.7), at(3400));
        assert!(u.new_track);
        assert_eq!(u.body_size.animal_id, "track-4");
        assert_eq!(u.body_size.species, "sheep");
        // A stamp far in the past (a bag starting over) ends every track.
        let u = t.update(&m(Species::Sheep, 2.3, 0.7), at(0));
        assert!(u.new_track);
        assert_eq!(t.started(), 5);
        let mut t = Tracker::continuing(TrackParams::default(), 5);
        let u = t.update(&m(Species::Sheep, 2.3, 0.7), at(0));
        assert_eq!(u.body_size.animal_id, "track-6");
    }

    #[test]
    fn two_animals_alternating_keep_their_tracks() {
        let mut t = Tracker::new(TrackParams {
            id_prefix: "cow-".into(),
            ..TrackParams::default()
        });
        for i in 0..10 {
            let (x, w, id) = if i % 2 == 0 {
                (0.0, 1.40, "cow-1")
            } else {
                (3.0, 1.30, "cow-2")
            };
            let u = t.update(&m(Species::Cattle, x, w), at(i * 100));
            assert_eq!(u.body_size.animal_id, id);
            assert_eq!(u.body_size.num_views as i64, i / 2 + 1);
            assert!((u.body_size.withers_height_m - w).abs() < 1e-12);
        }
    }

    #[test]
    fn the_window_keeps_the_newest_frames() {
        let mut t = Tracker::new(TrackParams {
            max_frames: 3,
            ..TrackParams::default()
        });
        let mut last = None;
        for (i, w) in [1.0, 1.0, 1.0, 1.5, 1.5, 1.5].iter().enumerate() {
            last = Some(t.update(&m(Species::Cattle, 0.0, *w), at(i as i64 * 100)));
        }
        let u = last.expect("updated");
        assert_eq!(u.body_size.num_views, 3);
        assert!((u.body_size.withers_height_m - 1.5).abs() < 1e-12);
        assert!((f64::from(u.body_size.confidence) - 0.8).abs() < 1e-6);
        assert_eq!(t.tracks()[0].total_frames, 6);
    }

    #[test]
    fn an_unknown_position_joins_the_latest_track_of_the_species() {
        let mut t = Tracker::new(TrackParams::default());
        t.update(&m(Species::Cattle, 0.0, 1.4), at(0));
        let mut lost = m(Species::Cattle, f64::NAN, 1.4);
        lost.confidence = f32::NAN;
        let u = t.update(&lost, at(100));
        assert!(!u.new_track);
        assert_eq!(u.body_size.num_views, 2);
        // A NaN confidence counts as 0: the median of 0.8 and 0 is 0.4.
        assert!((f64::from(u.body_size.confidence) - 0.4).abs() < 1e-6);
        assert_eq!(t.tracks()[0].position, [0.0, 0.0]);
    }

    #[test]
    fn parameters_are_checked_by_name() {
        let specs = param_specs();
        let p = |name: &str, v: ParamValue| {
            let mut p = Params::resolve(&specs, "/barn/measurer", "measurer", &[], &[])
                .expect("defaults resolve");
            p.set(name, v).expect("declared");
            TrackParams::from_params(&p)
        };
        let ok = Params::resolve(&specs, "/barn/measurer", "measurer", &[], &[])
            .expect("defaults resolve");
        assert_eq!(
            TrackParams::from_params(&ok).expect("valid"),
            TrackParams::default()
        );
        for (name, v) in [
            ("track.max_jump_m", ParamValue::Double(0.0)),
            ("track.timeout_s", ParamValue::Double(f64::NAN)),
            ("track.max_frames", ParamValue::Integer(0)),
            ("track.agreement_tolerance", ParamValue::Double(1.5)),
        ] {
            let e = p(name, v).expect_err("invalid").to_string();
            assert!(e.contains(&format!("'{name}'")), "{e}");
        }
    }
}
