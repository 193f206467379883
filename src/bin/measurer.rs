//! `measurer`: body dimensions of the animal in each cloud, combined over the frames of
//! one animal into a track.
//!
//! Subscribes `animal/model` (PointCloud2 in the ground frame: z up, ground z = 0).
//! Until the classifier and stitcher exist the barn launch remaps it to the segmenter's
//! `clusters` and sets `input.label` to 0, the largest cluster (the `label` field the
//! segmenter writes); -1 measures every point. Publishes `body_size` (BodySize: the
//! track's combined estimate, frame and stamp of the input) and `body_size/markers`
//! (visualization_msgs/MarkerArray: landmarks, segments, girth and rump loops, values).
//!
//! A frame that cannot be measured (empty, all NaN, no `label` field, too few points,
//! no body axis...) is dropped and publishes nothing; the first is logged at once, the
//! rest at most once per `log_period_s` with a count. One INFO line per published
//! measurement, at most once per `log_period_s`, gives the estimate. Offline:
//! `measurer --input clusters.mcap --output sizes.mcap` (or a cloud file in).
//! See `livestock_perception::measure` for the method, `track` for the tracks and
//! `markers` for the markers.

use livestock_perception::cloud::Cloud;
use livestock_perception::markers::{measurement_markers, summary};
use livestock_perception::measure::{self, MeasureParams, Species};
use livestock_perception::msg::{
    BodySize, Duration, Header, MarkerArray, PointCloud2, RosMessage, Time,
};
use livestock_perception::node::log::{process_logger, Logger};
use livestock_perception::node::{self, qos, NodeInfo, Outbox, Port, Processor};
use livestock_perception::params::{ParamError, ParamSpec, ParamValue, Params};
use livestock_perception::track::{self, TrackParams, Tracker};
use std::process::ExitCode;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Instant;

/// Tracks started by every measurer this process built, so a rebuild (a `ros2 param
/// set`) goes on numbering instead of reusing `track-1`.
static TRACKS_STARTED: AtomicU64 = AtomicU64::new(0);

/// Lets a line through at most once per period; counts what it held back.
struct RateLimit {
    period_s: f64,
    last: Option<Instant>,
    held: u64,
}

impl RateLimit {
    fn new(period_s: f64) -> RateLimit {
        RateLimit {
            period_s,
            last: None,
            held: 0,
        }
    }

    /// `Some(lines held back since the last one let through)` when a line may go out.
    fn allow(&mut self) -> Option<u64> {
        let now = Instant::now();
        let due = self
            .last
            .is_none_or(|t| now.duration_since(t).as_secs_f64() >= self.period_s);
        if due {
            self.last = Some(now);
            Some(std::mem::take(&mut self.held))
        } else {
            self.held += 1;
            None
        }
    }
}

struct Measurer {
    species: Species,
    /// `input.label` when >= 0: only the points with this label are measured.
    label: Option<u32>,
    params: MeasureParams,
    tracker: Tracker,
    lifetime: Duration,
    log: Logger,
    measured_lines: RateLimit,
    failure_lines: RateLimit,
    frames: u64,
    failed: u64,
    last_error: String,
}

impl Measurer {
    fn build(p: &Params) -> Result<Measurer, ParamError> {
        let invalid = |name: &str, reason: &str, value: String| ParamError::Invalid {
            name: name.into(),
            reason: reason.into(),
            value,
        };
        let species_name = p.string("species")?;
        let species: Species = species_name
            .parse()
            .map_err(|_| invalid("species", "must be cattle or sheep", species_name.into()))?;
        let label = p.i64("input.label")?;
        let label = match label {
            -1 => None,
            l => Some(u32::try_from(l).map_err(|_| {
                invalid(
                    "input.label",
                    "must be -1 (every point) or a label 0 to 4294967295",
                    l.to_string(),
                )
            })?),
        };
        let non_negative = |name: &str| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && v >= 0.0 {
                Ok(v)
            } else {
                Err(invalid(name, "must be >= 0", v.to_string()))
            }
        };
        let log_period_s = non_negative("log_period_s")?;
        let lifetime = Duration::from_secs_f64(non_negative("markers.lifetime_s")?);
        Ok(Measurer {
            species,
            label,
            params: MeasureParams::from_params(p)?,
            tracker: Tracker::continuing(
                TrackParams::from_params(p)?,
                TRACKS_STARTED.load(Ordering::Acquire),
            ),
            lifetime,
            log: process_logger(),
            measured_lines: RateLimit::new(log_period_s),
            failure_lines: RateLimit::new(log_period_s),
            frames: 0,
            failed: 0,
            last_error: String::new(),
        })
    }

    /// The points to measure: every finite point, or those of the chosen label.
    fn points(&self, cloud: &Cloud) -> Result<Vec<[f32; 3]>, String> {
        if cloud.is_empty() {
            return Err("empty cloud".into());
        }
        let points: Vec<[f32; 3]> = match self.label {
            None => cloud.points().to_vec(),
            Some(label) => {
                let field = cloud.field("label").ok_or_else(|| {
                    format!(
                        "input.label is {label} but the cloud has no 'label' field (fields: {}); -p input.label:=-1 measures every point",
                        cloud
                            .fields()
                            .iter()
                            .map(|f| f.name())
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })?;
                let wanted = f64::from(label);
                let picked: Vec<[f32; 3]> = cloud
                    .points()
                    .iter()
                    .enumerate()
                    .filter(|(i, _)| field.value(*i, 0) == wanted)
                    .map(|(_, p)| *p)
                    .collect();
                if picked.is_empty() {
                    return Err(format!(
                        "no point has label {label} ({} points in the cloud)",
                        cloud.len()
                    ));
                }
                picked
            }
        };
        if !points.iter().any(|p| p.iter().all(|v| v.is_finite())) {
            return Err(format!(
                "no finite point to measure ({} points, all NaN or infinite)",
                points.len()
            ));
        }
        Ok(points)
    }

    fn measure(&mut self, cloud: &Cloud, out: &mut Outbox) -> Result<BodySize, String> {
        let points = self.points(cloud)?;
        let m = measure::measure(&points, self.species, &self.params)
            .map_err(|e| format!("no measurement: {e}"))?;
        let header = Header {
            stamp: Time::from_ns(cloud.stamp_ns),
            frame_id: cloud.frame_id.clone(),
        };
        let update = self.tracker.update(&m, header.clone());
        TRACKS_STARTED.fetch_max(self.tracker.started(), Ordering::AcqRel);
        let markers: MarkerArray =
            measurement_markers(&m, &update.body_size, &header, self.lifetime);
        out.message("body_size", cloud.stamp_ns, &update.body_size)
            .map_err(|e| e.to_string())?;
        out.message("markers", cloud.stamp_ns, &markers)
            .map_err(|e| e.to_string())?;
        if update.new_track {
            self.log.info(format!(
                "new track {} ({}) at ({:.2}, {:.2}) m",
                update.body_size.animal_id, m.species, m.axis.origin[0], m.axis.origin[1]
            ));
        }
        Ok(update.body_size)
    }
}

impl Processor for Measurer {
    fn process(&mut self, cloud: Cloud, out: &mut Outbox) -> Result<(), String> {
        self.frames += 1;
        match self.measure(&cloud, out) {
            Ok(body) => {
                if let Some(held) = self.measured_lines.allow() {
                    let more = if held > 0 {
                        format!(" (+{held} not logged)")
                    } else {
                        String::new()
                    };
                    self.log.info(format!("{}{more}", summary(&body)));
                }
                Ok(())
            }
            Err(e) => {
                out.drain();
                self.failed += 1;
                self.last_error.clone_from(&e);
                // Returned errors are logged (once each) by the runtime; the rest are
                // dropped quietly and counted in the next one and in the final summary.
                match self.failure_lines.allow() {
                    Some(0) => Err(e),
                    Some(held) => Err(format!(
                        "{e} ({held} more frame(s) without a measurement since the last report)"
                    )),
                    None => Ok(()),
                }
            }
        }
    }
}

impl Drop for Measurer {
    fn drop(&mut self) {
        if self.frames == 0 {
            return;
        }
        let last = if self.failed > 0 {
            format!("; last failure: {}", self.last_error)
        } else {
            String::new()
        };
        self.log.info(format!(
            "measured {} of {} frame(s), {} track(s) started{last}",
            self.frames - self.failed,
            self.frames,
            self.tracker.started()
        ));
    }
}

fn params() -> Vec<ParamSpec> {
    let mut specs = vec![
        ParamSpec::new(
            "species",
            ParamValue::String("cattle".into()),
            "the animal measured: cattle or sheep",
        ),
        ParamSpec::new(
            "input.label",
            ParamValue::Integer(-1),
            "measure only the points whose 'label' field is this (0: the segmenter's largest cluster); -1 every point",
        ),
        ParamSpec::new(
            "log_period_s",
            ParamValue::Double(2.0),
            "at most one measurement line and one failure line per this many seconds; 0 logs every frame (>= 0)",
        ),
        ParamSpec::new(
            "markers.lifetime_s",
            ParamValue::Double(2.0),
            "markers vanish this long after their frame unless replaced, s; 0 keeps them (>= 0)",
        ),
    ];
    specs.extend(measure::param_specs());
    specs.extend(track::param_specs());
    specs
}

fn info() -> NodeInfo {
    NodeInfo {
        name: "measurer",
        summary: "body dimensions from the animal's cloud, landmarks found automatically, combined over frames per animal",
        params: params(),
        inputs: vec![Port {
            key: "input",
            topic: "animal/model",
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_IN,
            description: "the animal, ground frame (z up, ground z = 0)",
        }],
        outputs: vec![
            Port {
                key: "body_size",
                topic: "body_size",
                type_name: BodySize::TYPE_NAME,
                qos: qos::MEASUREMENT,
                description: "the track's estimate (animal_id, every dimension, confidence)",
            },
            Port {
                key: "markers",
                topic: "body_size/markers",
                type_name: MarkerArray::TYPE_NAME,
                qos: qos::MEASUREMENT,
                description: "landmarks, segments, girth and rump loops, values (RViz, Foxglove)",
            },
        ],
    }
}

fn main() -> ExitCode {
    node::main_processor(info(), Measurer::build)
}
