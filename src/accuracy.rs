//! Accuracy of the whole chain against the simulator's exact truth: animals of many
//! builds, sizes, postures and noise seeds are generated, rendered by the simulated ToF
//! camera(s), run through the real stages (filter -> segmenter -> classifier -> measurer,
//! in process; the classifier picks the animal's cluster, [`crate::classify::pick`])
//! and compared, dimension by dimension, with the truth ray-cast on their surface
//! ([`crate::camera::truth`]). The `accuracy` binary prints the table; the tests in
//! `tests/measure_accuracy.rs` hold each dimension to its error budget on fixed seeds.
//!
//! The scene is a floor with the animal on it (no walls: a rig stands in an open race).
//!
//! Modes:
//! - `frame`: one side camera, its frame alone (one side of the animal seen): heights
//!   and length measured, widths NaN, girth completed by symmetry when the back's top
//!   was seen;
//! - `rig`: three cameras (left, right, above) with known poses: each frame filtered in
//!   its camera frame, moved into the barn frame by the camera's pose, merged, then
//!   segmented and measured;
//! - `sequence`: the animal walks past the side camera of `frame` ([`Walk`]: a
//!   lateral-sequence walk, [`crate::camera::gait`]); each of the frames is filtered and
//!   segmented, its animal cluster (ground frame) registered frame-to-model by the
//!   stitcher ([`crate::register::stitch::SequenceStitcher`]), and the finished model
//!   (voxel grid, MLS) is measured. The truth of a walking animal is that of its trunk,
//!   which the gait does not move: every dimension is measured on the trunk, so it is
//!   the truth of the same animal standing (legs under the hips) at the first frame's
//!   place, in whose ground frame the model is built. The stitched model's distance to
//!   the true surface ([`surface_distance_stats`]) is to the surface the camera saw:
//!   trunk, neck and head, and the legs in every pose they took during the walk.
//!
//! The animal of case `i` is drawn from `seed` and `i` only: its build (calf to bull,
//! lamb to ram), individual variation, head pitch and turn, leg spread, place and
//! heading, and the camera noise; the trunk family (three ellipsoids, or the loft of
//! superellipse sections) is chosen by the caller.

use crate::calibrate::{calibrate, CalibrateParams, Targets};
use crate::camera::barn::{
    add_posed_animal, add_styled_animal, AnimalDims, AnimalStyle, Placement, Trunk,
};
use crate::camera::driver::world_from_camera;
use crate::camera::gait::Gait;
use crate::camera::model::{CameraModel, Pose};
use crate::camera::render::Renderer;
use crate::camera::rng::{mix, SplitMix64};
use crate::camera::scene::{Label, Scene};
use crate::camera::sensor::SensorModel;
use crate::camera::shapes::Shape;
use crate::camera::shapes::Vec3;
use crate::camera::sim::{SimConfig, Simulator};
use crate::camera::truth;
use crate::camera::truth::{Body, Truth};
use crate::classify::pick::Pick;
use crate::cloud::Cloud;
use crate::filter::{Chain, CropParams, RangeCorrection, Stage, StatisticalParams, VoxelParams};
use crate::measure::{measure, MeasureParams, Measurement};
use crate::register::stitch::{SequenceParams, SequenceStitcher, ViewOutcome};
use crate::segment::{
    clusters_cloud, join_pieces, segment, AxisConstraint, PieceParams, SegmentParams,
};
use crate::species::Species;
use std::fmt;
use std::str::FromStr;
use std::time::Instant;

/// How the animal is seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Frame,
    Rig,
    Sequence,
}

impl FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        match s {
            "frame" => Ok(Mode::Frame),
            "rig" => Ok(Mode::Rig),
            "sequence" => Ok(Mode::Sequence),
            other => Err(format!("'{other}' is not a mode: frame, rig or sequence")),
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Mode::Frame => "frame",
            Mode::Rig => "rig",
            Mode::Sequence => "sequence",
        })
    }
}

/// One generated animal and how it is seen.
#[derive(Debug, Clone, PartialEq)]
pub struct Case {
    pub species: Species,
    pub build: &'static str,
    pub dims: AnimalDims,
    /// Trunk family and head posture.
    pub style: AnimalStyle,
    pub placement: Placement,
    pub noise_seed: u64,
}

/// Draws case `index` of `species` from `seed`, with the three-ellipsoid trunk.
pub fn case(species: Species, seed: u64, index: u64) -> Case {
    case_of(species, Trunk::Ellipsoids, seed, index)
}

/// Draws case `index` of `species` with the `trunk` family from `seed`: a build, its
/// individual variation, the head's pitch and (one animal in four) a turned head, legs
/// apart, place and heading, the camera noise.
pub fn case_of(species: Species, trunk: Trunk, seed: u64, index: u64) -> Case {
    let mut rng = SplitMix64::new(mix(mix(seed, index), species as u64 + 0x5eed));
    let builds = AnimalDims::presets(species);
    let build = builds[(rng.next_u64() % builds.len() as u64) as usize];
    let mut dims = AnimalDims::preset(species, build)
        .unwrap_or_else(|_| AnimalDims::of(species))
        .varied(0.04, rng.next_u64());
    dims.head_pitch_deg = 5.0 + 55.0 * rng.next_f64();
    dims.leg_spread = 0.06 * dims.withers_height * rng.next_f64();
    let placement = Placement {
        x: 0.2 * (rng.next_f64() - 0.5) * dims.withers_height,
        y: 0.1 * (rng.next_f64() - 0.5),
        yaw_deg: 16.0 * (rng.next_f64() - 0.5),
    };
    let turned = rng.next_f64() < 0.25;
    let style = AnimalStyle {
        trunk,
        head: true,
        head_yaw_deg: if turned {
            40.0 * (rng.next_f64() - 0.5)
        } else {
            0.0
        },
    };
    Case {
        species,
        build,
        dims,
        style,
        placement,
        noise_seed: rng.next_u64(),
    }
}

/// The cameras of a mode for an animal of `withers_height` (metres): far enough that
/// the whole animal is in view. Poses in the barn frame.
pub fn cameras(mode: Mode, withers_height: f64) -> Vec<Pose> {
    let k = withers_height / 1.4;
    match mode {
        // Above the back, looking down across the race: the top of the back and the
        // near side are seen as the animal walks by.
        Mode::Sequence => vec![Pose::from_yaw_pitch_roll(
            Vec3::new(0.0, -2.6 * k, 2.3 * k),
            90.0,
            28.0,
            0.0,
        )],
        Mode::Frame => vec![Pose::from_yaw_pitch_roll(
            Vec3::new(0.0, -3.0 * k, 1.2 * k),
            90.0,
            8.0,
            0.0,
        )],
        Mode::Rig => vec![
            Pose::from_yaw_pitch_roll(Vec3::new(0.0, -3.0 * k, 1.3 * k), 90.0, 8.0, 0.0),
            Pose::from_yaw_pitch_roll(Vec3::new(0.0, 3.0 * k, 1.3 * k), -90.0, 8.0, 0.0),
            Pose::from_yaw_pitch_roll(Vec3::new(0.0, 0.0, 4.2 * k), 0.0, 90.0, 0.0),
        ],
    }
}

/// The filter chain of the accuracy runs: the paper's, with a crop that keeps the
/// whole stall in view (`max_range_m` along the optical axis).
pub fn chain(max_range_m: f32) -> Chain {
    Chain {
        stages: vec![
            Stage::Crop(CropParams {
                min: [-4.0, -4.0, 0.3],
                max: [4.0, 4.0, max_range_m],
                ..CropParams::default()
            }),
            Stage::StatisticalOutlier(StatisticalParams {
                mean_k: 60,
                stddev_mul: 1.0,
            }),
            Stage::VoxelGrid(VoxelParams::default()),
        ],
    }
}

/// A finished case.
#[derive(Debug, Clone)]
pub struct Outcome {
    pub case: Case,
    pub truth: Truth,
    pub measured: Result<Measurement, String>,
    /// The animal cloud that was measured (ground frame).
    pub animal: Vec<[f32; 3]>,
    /// Time of the measurement step alone, milliseconds.
    pub measure_ms: f64,
    /// Frames in which the classifier accepted no cluster (the animal was missed):
    /// `frame` mode 0 or 1 (1: not measured), `sequence` those left out of the model.
    pub missed_frames: usize,
    /// The measured cloud's frame from the barn's (the truth's; in `sequence` the first
    /// view's ground frame), to compare the landmarks with the truth's.
    pub ground_from_barn: Option<nalgebra::Isometry3<f64>>,
}

/// `ground_from_camera * camera_from_barn` of a camera pose.
fn ground_from_barn(
    ground_from_camera: &nalgebra::Isometry3<f64>,
    pose: &Pose,
) -> nalgebra::Isometry3<f64> {
    ground_from_camera * world_from_camera(pose).inverse()
}

/// The measurement error of a frame whose animal the classifier missed.
pub const MISSED: &str = "the classifier accepted no cluster: the animal was missed";

/// The animal's cluster of one frame's segmenter output (ground frame), as `pick` says;
/// the camera is at the ground frame's `(0, 0, height)`.
fn pick_cluster(
    clusters: &Cloud,
    seg: &crate::segment::Segmentation,
    pick: Pick,
) -> Result<crate::classify::pick::Picked, String> {
    let eye = seg.ground_from_camera * nalgebra::Point3::origin();
    let viewpoint = [eye.x as f32, eye.y as f32, eye.z as f32];
    let classifier = crate::classify::pick::default_classifier()?;
    crate::classify::pick::pick_animal(clusters, viewpoint, pick, classifier)
        .map_err(|e| e.to_string())
}

fn to_barn(cloud: &Cloud, pose: &Pose) -> Vec<[f32; 3]> {
    cloud
        .points()
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| {
            let q = pose.to_barn(&Vec3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect()
}

/// The camera's systematic range error and the correction put in front of the filter
/// chain (the cattle paper's ToF calibration).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RangeSetup {
    /// `sensor.range_scale` of every camera (1: no bias; the paper's ToF: 0.83 to 0.90).
    pub range_scale: Option<f64>,
    /// A fitted correction, applied first in each camera's chain.
    pub correction: Option<RangeCorrection>,
    /// How `frame` and `sequence` pick the animal's cluster among the segmenter's (the
    /// classifier by default; `rig` merges known poses and takes the largest).
    pub pick: Pick,
    /// The animal stands in a crush (`camera::barn::add_crush`: side rails between it
    /// and the side cameras) and the segmenter takes rails out
    /// ([`CRUSH_RAILS_MIN_LENGTH_M`]); `frame` and `rig` with known poses only.
    pub crush: bool,
}

/// `rails.min_length` of the segmenter in a crush (`--crush`): its rails are taken out
/// before the clusters ([`crate::segment::rails`]).
pub const CRUSH_RAILS_MIN_LENGTH_M: f64 = 1.0;

/// The case's animal standing on a floor with its truth: alone, or in a crush
/// (`range.crush`).
fn standing_scene(case: &Case, range: &RangeSetup) -> Result<(Scene, Body, Truth), String> {
    let mut scene = Scene::new();
    scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
    if range.crush {
        crate::camera::barn::add_crush(&mut scene, &case.dims, &case.placement);
    }
    let body = add_styled_animal(
        &mut scene,
        case.species,
        &case.dims,
        &case.style,
        &case.placement,
    );
    let truth = truth::measure(&scene, &body).map_err(|e| e.to_string())?;
    Ok((scene, body, truth))
}

impl RangeSetup {
    /// The simulated sensor with this setup's range scale.
    fn sensor(&self) -> SensorModel {
        let mut sensor = SensorModel::default();
        if let Some(scale) = self.range_scale {
            sensor.range_scale = scale;
        }
        sensor
    }
}

/// Camera `k`'s frame of `scene` from `pose` (its noise drawn from the case's seed and
/// `k`), through the filter chain (the range correction first when `range` has one).
fn camera_view(
    renderer: &Renderer,
    scene: &Scene,
    sensor: &SensorModel,
    case: &Case,
    range: &RangeSetup,
    k: usize,
    pose: &Pose,
) -> Result<Cloud, String> {
    let raw = renderer
        .render(scene, pose, sensor, mix(case.noise_seed, k as u64))
        .into_cloud()
        .map_err(|e| e.to_string())?;
    let max_range =
        (pose.position.y.abs().max(pose.position.z) + 0.6 * case.dims.withers_height) as f32;
    let mut stages = chain(max_range);
    if let Some(c) = &range.correction {
        stages.stages.insert(0, Stage::RangeCorrection(c.clone()));
    }
    stages.apply(&raw).map_err(|e| e.to_string())
}

/// Fits the range correction of a camera with `range_scale`, as `calibrate` does: two
/// frames of the simulator's calibration layout seen from the default camera pose,
/// the targets described by `targets` (the text of
/// `launch_configs/calibration_targets.yaml`).
pub fn fit_correction(range_scale: f64, targets: &str) -> Result<RangeCorrection, String> {
    let targets = Targets::parse(targets)?;
    let mut config = SimConfig::new(Species::Cattle);
    config.calibration = true;
    config.sensor.range_scale = range_scale;
    config.seed = 0xca1b;
    let sim = Simulator::new(config);
    let frames: Vec<Cloud> = (0..2)
        .map(|i| {
            sim.frame(i)
                .into_cloud()
                .map(|c| c.with_header("camera_optical_frame", i as i64))
                .map_err(|e| e.to_string())
        })
        .collect::<Result<_, _>>()?;
    calibrate(&frames, &targets, &CalibrateParams::default())
        .map(|c| c.correction)
        .map_err(|e| e.to_string())
}

/// Renders, filters, segments and measures one case; the truth is the simulator's.
pub fn run(case: &Case, mode: Mode, params: &MeasureParams) -> Result<Outcome, String> {
    run_with(case, mode, params, &RangeSetup::default())
}

/// [`run`] with a biased camera and, optionally, its correction.
pub fn run_with(
    case: &Case,
    mode: Mode,
    params: &MeasureParams,
    range: &RangeSetup,
) -> Result<Outcome, String> {
    if mode == Mode::Sequence {
        return run_sequence(case, &Walk::of(case), params, range).map(|s| s.outcome);
    }
    let poses = cameras(mode, case.dims.withers_height);
    let (scene, _, truth) = standing_scene(case, range)?;
    let renderer = Renderer::new(CameraModel::o3d303());
    let sensor = range.sensor();
    let mut merged: Vec<[f32; 3]> = Vec::new();
    let mut single: Option<Cloud> = None;
    for (k, pose) in poses.iter().enumerate() {
        let filtered = camera_view(&renderer, &scene, &sensor, case, range, k, pose)?;
        match mode {
            Mode::Frame | Mode::Sequence => single = Some(filtered),
            Mode::Rig => merged.extend(to_barn(&filtered, pose)),
        }
    }
    let (input, seg_params) = match mode {
        Mode::Frame | Mode::Sequence => (single.ok_or("no frame")?, SegmentParams::default()),
        Mode::Rig => {
            let mut p = SegmentParams::default();
            p.ground.constraint = AxisConstraint::Along {
                axis: [0.0, 0.0, 1.0],
                eps_rad: 10f64.to_radians(),
            };
            (Cloud::new(merged).with_header("barn", 0), p)
        }
    };
    let mut seg_params = seg_params;
    if range.crush {
        seg_params.rails_min_length_m = CRUSH_RAILS_MIN_LENGTH_M;
    }
    let seg = segment(&input, &seg_params).map_err(|e| e.to_string())?;
    let mut missed_frames = 0;
    let animal: Vec<[f32; 3]> = match mode {
        // The segmenter's own ground frame (from the camera).
        Mode::Frame | Mode::Sequence => {
            let clusters = clusters_cloud(&input, &seg, "ground").map_err(|e| e.to_string())?;
            let picked = pick_cluster(&clusters, &seg, range.pick)?;
            missed_frames += usize::from(picked.missed());
            match picked.label {
                // With its pieces: the clusters cloud holds cluster 0's points first,
                // then cluster 1's, ...
                Some(label) => {
                    let mut start = 0;
                    let ranges: Vec<Vec<usize>> = seg
                        .clusters
                        .iter()
                        .map(|c| {
                            start += c.len();
                            (start - c.len()..start).collect()
                        })
                        .collect();
                    let mine = label as usize;
                    let others: Vec<Vec<usize>> = ranges
                        .iter()
                        .enumerate()
                        .filter(|(k, _)| *k != mine)
                        .map(|(_, r)| r.clone())
                        .collect();
                    let (idx, _) = join_pieces(
                        clusters.points(),
                        &ranges[mine],
                        &others,
                        &PieceParams::default(),
                    );
                    idx.iter().map(|&i| clusters.points()[i]).collect()
                }
                None => picked.points,
            }
        }
        // The poses are known: the barn frame is the ground frame. The largest cluster
        // with its pieces (the strips a crush's rails leave).
        Mode::Rig => {
            let largest = seg.clusters.first().ok_or("no cluster")?;
            let (idx, _) = join_pieces(
                input.points(),
                largest,
                &seg.clusters[1..],
                &PieceParams::default(),
            );
            idx.iter().map(|&i| input.points()[i]).collect()
        }
    };
    let t0 = Instant::now();
    let measured = if missed_frames > 0 {
        Err(MISSED.to_string())
    } else {
        measure(&animal, case.species, params).map_err(|e| e.to_string())
    };
    let measure_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(Outcome {
        case: case.clone(),
        truth,
        measured,
        animal,
        measure_ms,
        missed_frames,
        ground_from_barn: match mode {
            Mode::Rig => Some(nalgebra::Isometry3::identity()),
            _ => poses
                .last()
                .map(|p| ground_from_barn(&seg.ground_from_camera, p)),
        },
    })
}

/// How the animal of `sequence` mode walks past the camera.
///
/// | field | [`Walk::of`] | meaning |
/// |---|---|---|
/// | `frames` | 15 | frames of the walk, one view each (the stitcher's `views`) |
/// | `rate_hz` | 25 | frame rate (the O3D303's) |
/// | `speed_mps` | 1.0 x withers height / 1.4 m (cattle about 1 m/s, sheep 0.5) | walking speed along the heading |
/// | `gait` | [`Gait::walk`] | the legs' motion |
///
/// The walk is centred on the case's placement: the animal passes the camera half way.
#[derive(Debug, Clone, PartialEq)]
pub struct Walk {
    pub frames: usize,
    pub rate_hz: f64,
    pub speed_mps: f64,
    pub gait: Gait,
}

impl Walk {
    /// The walk of a case (see the table).
    pub fn of(case: &Case) -> Walk {
        Walk {
            frames: 15,
            rate_hz: 25.0,
            speed_mps: case.dims.withers_height / 1.4,
            gait: Gait::walk(&case.dims),
        }
    }

    /// Distance walked at frame `i` from the start, m.
    fn distance(&self, i: usize) -> f64 {
        self.speed_mps * i as f64 / self.rate_hz
    }

    /// Where the animal is at frame `i` of the walk centred on `centre`.
    pub fn placement(&self, centre: &Placement, i: usize) -> Placement {
        let half = 0.5 * self.distance(self.frames.saturating_sub(1));
        let along = self.distance(i) - half;
        let (s, c) = crate::camera::shapes::sin_cos_deg(centre.yaw_deg);
        Placement {
            x: centre.x + along * c,
            y: centre.y + along * s,
            yaw_deg: centre.yaw_deg,
        }
    }
}

/// The distances of points to a true surface: the union of `shapes` (its signed
/// distance is the smallest of theirs; a point inside the union is as far from the
/// surface as that says, exact for the capsules and planes, to first order for the
/// ellipsoids: see [`Shape::distance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SurfaceStats {
    /// Finite points measured.
    pub points: usize,
    /// Root mean square distance, m.
    pub rms_m: f64,
    /// 95th percentile of the distances, m.
    pub p95_m: f64,
    /// Largest distance, m.
    pub max_m: f64,
}

/// [`SurfaceStats`] of `points` (barn frame) against the union of `shapes`; `None`
/// without a finite point or a shape.
pub fn surface_distance_stats(points: &[[f32; 3]], shapes: &[Shape]) -> Option<SurfaceStats> {
    if shapes.is_empty() {
        return None;
    }
    let mut d: Vec<f64> = points
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| {
            let q = Vec3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            shapes
                .iter()
                .map(|s| s.distance(&q))
                .fold(f64::INFINITY, f64::min)
                .abs()
        })
        .collect();
    if d.is_empty() {
        return None;
    }
    let rms_m = (d.iter().map(|v| v * v).sum::<f64>() / d.len() as f64).sqrt();
    d.sort_by(f64::total_cmp);
    let rank = ((0.95 * d.len() as f64).ceil() as usize).clamp(1, d.len()) - 1;
    Some(SurfaceStats {
        points: d.len(),
        rms_m,
        p95_m: d[rank],
        max_m: d[d.len() - 1],
    })
}

/// A finished `sequence` case: the measured model, its distance to the true surface,
/// and what the stitcher did.
#[derive(Debug, Clone)]
pub struct SequenceOutcome {
    /// `animal` is the stitched model (ground frame of the first view).
    pub outcome: Outcome,
    pub surface: SurfaceStats,
    /// The first view alone (the filtered animal cluster) against the first frame's
    /// animal: what one frame gives before any stitching.
    pub first_view: SurfaceStats,
    /// Largest error of a merged view's registration, m: where it put the trunk's
    /// centre against where that point truly is in the model's frame.
    pub worst_registration_m: f64,
    /// Views merged into the model, and left out (their registration failed).
    pub views: usize,
    pub skipped: usize,
    /// Time of the registrations and merges (the stitcher alone), milliseconds.
    pub stitch_ms: f64,
}

/// Renders the walk of `case` past the side camera, filters and segments every frame,
/// stitches the animal clusters frame-to-model and measures the model (see the module
/// documentation for the truth).
pub fn run_sequence(
    case: &Case,
    walk: &Walk,
    params: &MeasureParams,
    range: &RangeSetup,
) -> Result<SequenceOutcome, String> {
    if walk.frames < 2 {
        return Err(format!(
            "a walk needs at least 2 frames, got {}",
            walk.frames
        ));
    }
    if !(walk.rate_hz.is_finite() && walk.rate_hz > 0.0 && walk.speed_mps.is_finite()) {
        return Err(format!(
            "a walk needs a rate > 0 and a finite speed, got {} Hz and {} m/s",
            walk.rate_hz, walk.speed_mps
        ));
    }
    walk.gait.validate()?;
    let pose = cameras(Mode::Sequence, case.dims.withers_height)[0];
    let renderer = Renderer::new(CameraModel::o3d303());
    let sensor = range.sensor();
    let max_range =
        (pose.position.y.abs().max(pose.position.z) + 0.6 * case.dims.withers_height) as f32;
    let mut stages = chain(max_range);
    if let Some(c) = &range.correction {
        stages.stages.insert(0, Stage::RangeCorrection(c.clone()));
    }
    let mut stitcher = SequenceStitcher::new(SequenceParams {
        views: walk.frames,
        ..SequenceParams::default()
    })
    .map_err(|e| e.to_string())?;
    let first = walk.placement(&case.placement, 0);
    let mut truth = None;
    // The surface seen: the first frame's animal, and every frame's legs moved into the
    // first frame's place (the model is built in the first view's frame).
    let mut surface: Vec<Shape> = Vec::new();
    let mut barn_from_model = None;
    let mut model = None;
    let mut stitch_ms = 0.0;
    let mut first_view = None;
    let mut worst_registration_m: f64 = 0.0;
    let camera_to_ground = |seg_pose: &nalgebra::Isometry3<f64>, barn: &Vec3| {
        let c = pose.to_camera(barn);
        seg_pose * nalgebra::Point3::new(c.x, c.y, c.z)
    };
    let mut model_ground = None;
    let mut missed_frames = 0;
    for i in 0..walk.frames {
        let placement = walk.placement(&case.placement, i);
        let feet = walk.gait.feet(walk.distance(i));
        let mut scene = Scene::new();
        scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
        let body = add_posed_animal(
            &mut scene,
            case.species,
            &case.dims,
            &case.style,
            &placement,
            &feet,
        );
        // The same animal at the first frame's place, for the truth and the surface.
        let mut at_first = Scene::new();
        let body_first = add_posed_animal(
            &mut at_first,
            case.species,
            &case.dims,
            &case.style,
            &first,
            &feet,
        );
        if i == 0 {
            truth = Some(truth::measure(&scene, &body).map_err(|e| e.to_string())?);
        }
        for &k in &body_first.parts {
            let o = &at_first.objects()[k];
            if i == 0 || o.label == Label::Leg {
                surface.push(o.shape.clone());
            }
        }
        let raw = renderer
            .render(&scene, &pose, &sensor, mix(case.noise_seed, i as u64))
            .into_cloud()
            .map_err(|e| e.to_string())?;
        let filtered = stages.apply(&raw).map_err(|e| e.to_string())?;
        let seg = segment(&filtered, &SegmentParams::default()).map_err(|e| e.to_string())?;
        let clusters = clusters_cloud(&filtered, &seg, "ground").map_err(|e| e.to_string())?;
        let picked = pick_cluster(&clusters, &seg, range.pick)?;
        // A frame whose animal the classifier missed is left out; the first frame
        // fixes the model's frame and place, so it falls back to the largest cluster.
        let animal = if !picked.missed() {
            picked.points
        } else {
            missed_frames += 1;
            if i > 0 {
                continue;
            }
            pick_cluster(&clusters, &seg, Pick::Largest)?.points
        };
        // The trunk's centre at this frame, and the same body point at the first frame.
        // (The body frame's origin is on the floor under the trunk's centre.)
        let centre_at = |p: &Placement| Vec3::new(p.x, p.y, case.dims.torso_center_height());
        if i == 0 {
            barn_from_model = Some(seg.ground_from_camera.inverse());
            model_ground = Some(seg.ground_from_camera);
            let in_barn: Vec<[f32; 3]> = animal
                .iter()
                .map(|p| {
                    let c = seg.ground_from_camera.inverse()
                        * nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    let q = pose.to_barn(&c.coords);
                    [q.x as f32, q.y as f32, q.z as f32]
                })
                .collect();
            let shapes: Vec<Shape> = body
                .parts
                .iter()
                .map(|&k| scene.objects()[k].shape.clone())
                .collect();
            first_view = surface_distance_stats(&in_barn, &shapes);
        }
        let t0 = Instant::now();
        let (outcome, done) = stitcher.add_view(&animal).map_err(|e| e.to_string())?;
        stitch_ms += t0.elapsed().as_secs_f64() * 1e3;
        if let (
            ViewOutcome::Merged {
                model_from_view, ..
            },
            Some(g0),
        ) = (&outcome, &model_ground)
        {
            let here = camera_to_ground(&seg.ground_from_camera, &centre_at(&placement));
            let truly = camera_to_ground(g0, &centre_at(&first));
            worst_registration_m =
                worst_registration_m.max((model_from_view * here - truly).norm());
        }
        if done.is_some() {
            model = done;
            break;
        }
    }
    let t0 = Instant::now();
    if model.is_none() {
        model = stitcher.finish().map_err(|e| e.to_string())?;
    }
    stitch_ms += t0.elapsed().as_secs_f64() * 1e3;
    let model = model.ok_or("no view of the animal: nothing was stitched")?;
    let truth = truth.ok_or("no frame")?;
    let camera_from_ground = barn_from_model.ok_or("no frame")?;
    let in_barn: Vec<[f32; 3]> = model
        .points
        .iter()
        .map(|p| {
            let c = camera_from_ground
                * nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            let q = pose.to_barn(&c.coords);
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let surface_stats =
        surface_distance_stats(&in_barn, &surface).ok_or("the stitched model is empty")?;
    let t0 = Instant::now();
    let measured = measure(&model.points, case.species, params).map_err(|e| e.to_string());
    let measure_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(SequenceOutcome {
        outcome: Outcome {
            case: case.clone(),
            truth,
            measured,
            animal: model.points.clone(),
            measure_ms,
            missed_frames,
            ground_from_barn: model_ground.map(|g| ground_from_barn(&g, &pose)),
        },
        surface: surface_stats,
        first_view: first_view.ok_or("the first view is empty")?,
        worst_registration_m,
        views: model.views,
        skipped: model.skipped,
        stitch_ms,
    })
}

/// The dimensions compared, by name: `(name, truth, measured)`.
pub fn pairs(truth: &Truth, m: &Measurement) -> [(&'static str, f64, f64); 8] {
    [
        ("withers_height", truth.withers_height, m.withers_height_m),
        ("hip_height", truth.hip_height, m.hip_height_m),
        ("back_height", truth.back_height, m.back_height_m),
        ("chest_depth", truth.chest_depth, m.chest_depth_m),
        ("chest_width", truth.chest_width, m.chest_width_m),
        ("rump_width", truth.rump_width, m.rump_width_m),
        ("body_length", truth.body_length, m.body_length_m),
        ("heart_girth", truth.heart_girth, m.heart_girth_m),
    ]
}

/// Per-dimension statistics over many outcomes.
#[derive(Debug, Clone, Default)]
pub struct DimStats {
    pub name: &'static str,
    /// Relative errors (measured / truth - 1) of the animals where it was measured.
    pub errors: Vec<f64>,
    /// Animals where it was NaN.
    pub missing: usize,
}

impl DimStats {
    pub fn mean_abs(&self) -> f64 {
        if self.errors.is_empty() {
            return f64::NAN;
        }
        self.errors.iter().map(|e| e.abs()).sum::<f64>() / self.errors.len() as f64
    }

    pub fn max_abs(&self) -> f64 {
        self.errors.iter().map(|e| e.abs()).fold(f64::NAN, f64::max)
    }

    pub fn bias(&self) -> f64 {
        if self.errors.is_empty() {
            return f64::NAN;
        }
        self.errors.iter().sum::<f64>() / self.errors.len() as f64
    }
}

/// Statistics per dimension, in [`pairs`] order; failed measurements count as missing.
pub fn stats(outcomes: &[Outcome]) -> Vec<DimStats> {
    let names = [
        "withers_height",
        "hip_height",
        "back_height",
        "chest_depth",
        "chest_width",
        "rump_width",
        "body_length",
        "heart_girth",
    ];
    let mut out: Vec<DimStats> = names
        .iter()
        .map(|n| DimStats {
            name: n,
            ..DimStats::default()
        })
        .collect();
    for o in outcomes {
        match &o.measured {
            Ok(m) => {
                for (k, (_, t, v)) in pairs(&o.truth, m).into_iter().enumerate() {
                    if v.is_finite() {
                        out[k].errors.push(v / t - 1.0);
                    } else {
                        out[k].missing += 1;
                    }
                }
            }
            Err(_) => out.iter_mut().for_each(|d| d.missing += 1),
        }
    }
    out
}

/// The pose errors `rig` mode's refinement starts from: every camera after the first
/// (the reference) has its `barn_from_camera` premultiplied by a rigid error of
/// `translation_m` along, and `rotation_deg` about, directions drawn from the case's
/// seed (rotation about the barn origin, the middle of the race: extrinsics that are
/// off by a bump of the frame, as `tests/scan_refine.rs` perturbs its rig).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseError {
    pub translation_m: f64,
    pub rotation_deg: f64,
}

impl Default for PoseError {
    /// 1.5 cm and 1 degree.
    fn default() -> Self {
        PoseError {
            translation_m: 0.015,
            rotation_deg: 1.0,
        }
    }
}

impl PoseError {
    /// The error of camera `k` of `case` (a unit direction and axis from the seed).
    pub fn draw(&self, case: &Case, k: usize) -> nalgebra::Isometry3<f64> {
        let mut rng = SplitMix64::new(mix(case.noise_seed, 0x9e5e + k as u64));
        let mut unit = || loop {
            let v = Vec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian());
            if v.norm() > 1e-6 {
                return v.normalize();
            }
        };
        let t = unit() * self.translation_m;
        let axis = unit();
        nalgebra::Isometry3::new(t, axis * self.rotation_deg.to_radians())
    }
}

/// A finished `rig` case with ICP refinement: the three cameras' filtered views moved
/// into the barn by perturbed poses ([`PoseError`]), refined jointly by ICP
/// ([`crate::register::rig::refine_views`], floor included), merged, segmented and
/// measured; and, to compare, the same views merged by the true poses and by the
/// perturbed ones as given.
#[derive(Debug, Clone)]
pub struct RigOutcome {
    /// Measured on the refined merge.
    pub outcome: Outcome,
    /// The animal cluster of the refined merge, by the true poses and by the perturbed
    /// poses unrefined, against the true surface.
    pub surface: SurfaceStats,
    pub surface_known: SurfaceStats,
    pub surface_given: SurfaceStats,
    /// Per camera after the first: the pose error left after refinement
    /// (`correction * error` against the identity), or why the view was left out.
    pub residuals: Vec<Result<PoseResidual, String>>,
    /// Per camera after the first: the error it started from.
    pub errors: Vec<PoseResidual>,
    /// Time of the refinement alone, milliseconds.
    pub refine_ms: f64,
}

/// A view's pose error: its size, and where it puts the animal.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseResidual {
    /// Translation (m) and rotation angle (degrees) of the error.
    pub translation_m: f64,
    pub angle_deg: f64,
    /// How far the error moves the animal's centre (the centroid of its points by the
    /// true poses), along the barn's x (the race), y (across it) and z (up), metres.
    pub at_animal_m: [f64; 3],
    /// The error's rotation vector in the barn's axes, degrees: x roll about the race,
    /// y pitch, z yaw about the vertical.
    pub turn_deg: [f64; 3],
}

impl PoseResidual {
    /// The error `e` (barn frame) of a view whose animal is centred at `centre`.
    pub fn of(e: &nalgebra::Isometry3<f64>, centre: &nalgebra::Point3<f64>) -> PoseResidual {
        let moved = e * centre - centre;
        let turn = e.rotation.scaled_axis().map(f64::to_degrees);
        PoseResidual {
            translation_m: e.translation.vector.norm(),
            angle_deg: e.rotation.angle().to_degrees(),
            at_animal_m: [moved.x, moved.y, moved.z],
            turn_deg: [turn.x, turn.y, turn.z],
        }
    }
}

/// The animal cluster of a barn-frame rig merge (the ground constrained to the barn's
/// up axis: the poses put the floor there).
fn rig_animal(merged: Vec<[f32; 3]>) -> Result<Vec<[f32; 3]>, String> {
    let input = Cloud::new(merged).with_header("barn", 0);
    let mut p = SegmentParams::default();
    p.ground.constraint = AxisConstraint::Along {
        axis: [0.0, 0.0, 1.0],
        eps_rad: 10f64.to_radians(),
    };
    let seg = segment(&input, &p).map_err(|e| e.to_string())?;
    Ok(seg
        .clusters
        .first()
        .ok_or("no cluster")?
        .iter()
        .map(|&i| input.points()[i])
        .collect())
}

/// Renders the rig's views of `case`, perturbs every camera's pose after the first by
/// `error`, refines the poses by ICP and measures the merge (see [`RigOutcome`]).
pub fn run_rig_refined(
    case: &Case,
    error: &PoseError,
    params: &MeasureParams,
    range: &RangeSetup,
) -> Result<RigOutcome, String> {
    use crate::register::rig::refine_views;
    use crate::register::IcpParams;
    use nalgebra::Point3;
    let poses = cameras(Mode::Rig, case.dims.withers_height);
    let (scene, body, truth) = standing_scene(case, range)?;
    let shapes: Vec<Shape> = body
        .parts
        .iter()
        .map(|&k| scene.objects()[k].shape.clone())
        .collect();
    let renderer = Renderer::new(CameraModel::o3d303());
    let sensor = range.sensor();
    let mut known: Vec<Vec<[f32; 3]>> = Vec::new();
    let mut given: Vec<Vec<[f32; 3]>> = Vec::new();
    let mut drawn = Vec::new();
    for (k, pose) in poses.iter().enumerate() {
        let filtered = camera_view(&renderer, &scene, &sensor, case, range, k, pose)?;
        let in_barn = to_barn(&filtered, pose);
        let e = if k == 0 {
            nalgebra::Isometry3::identity()
        } else {
            error.draw(case, k)
        };
        drawn.push(e);
        given.push(
            in_barn
                .iter()
                .map(|p| {
                    let q = e * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    [q.x as f32, q.y as f32, q.z as f32]
                })
                .collect(),
        );
        known.push(in_barn);
    }
    let t0 = Instant::now();
    // As `scan --refine`: 5 cm and 3 degrees at most.
    let (merged, corrections) = refine_views(&given, &IcpParams::default(), Some((0.05, 3.0)))
        .map_err(|e| e.to_string())?;
    let refine_ms = t0.elapsed().as_secs_f64() * 1e3;
    let stats_of = |points: Vec<[f32; 3]>| -> Result<(Vec<[f32; 3]>, SurfaceStats), String> {
        let animal = rig_animal(points)?;
        let s = surface_distance_stats(&animal, &shapes).ok_or("the animal cluster is empty")?;
        Ok((animal, s))
    };
    let (known_animal, surface_known) = stats_of(known.concat())?;
    let centre = {
        let n = known_animal.len().max(1) as f64;
        let sum = known_animal.iter().fold([0.0; 3], |a, p| {
            [
                a[0] + f64::from(p[0]),
                a[1] + f64::from(p[1]),
                a[2] + f64::from(p[2]),
            ]
        });
        Point3::new(sum[0] / n, sum[1] / n, sum[2] / n)
    };
    let errors = drawn
        .iter()
        .skip(1)
        .map(|e| PoseResidual::of(e, &centre))
        .collect();
    let residuals = corrections
        .iter()
        .zip(drawn.iter().skip(1))
        .map(|(c, e)| match c {
            Ok(c) => Ok(PoseResidual::of(&(c * e), &centre)),
            Err(why) => Err(why.to_string()),
        })
        .collect();
    let (animal, surface) = stats_of(merged)?;
    let (_, surface_given) = stats_of(given.concat())?;
    let t0 = Instant::now();
    let measured = measure(&animal, case.species, params).map_err(|e| e.to_string());
    let measure_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(RigOutcome {
        outcome: Outcome {
            case: case.clone(),
            truth,
            measured,
            animal,
            measure_ms,
            // Rig mode takes the largest cluster: no classifier, nothing missed.
            missed_frames: 0,
            ground_from_barn: Some(nalgebra::Isometry3::identity()),
        },
        surface,
        surface_known,
        surface_given,
        residuals,
        errors,
        refine_ms,
    })
}

#[cfg(test)]
mod tests {
    use super::PoseResidual;
    use nalgebra::{Isometry3, Point3, Translation3, UnitQuaternion, Vector3};

    #[test]
    fn a_pose_error_is_told_by_where_it_moves_and_turns_the_animal() {
        // A 2 degree yaw about the barn origin and a 1 cm shift along x, the animal's
        // centre 1 m ahead of the origin along x: it moves along x by the shift and
        // sideways (y) by the yaw's lever.
        let yaw = 2f64.to_radians();
        let e = Isometry3::from_parts(
            Translation3::new(0.01, 0.0, 0.0),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw),
        );
        let r = PoseResidual::of(&e, &Point3::new(1.0, 0.0, 0.8));
        assert!((r.at_animal_m[0] - (0.01 + yaw.cos() - 1.0)).abs() < 1e-12);
        assert!((r.at_animal_m[1] - yaw.sin()).abs() < 1e-12);
        assert!(r.at_animal_m[2].abs() < 1e-12);
        assert!((r.turn_deg[2] - 2.0).abs() < 1e-9 && r.turn_deg[0].abs() < 1e-12);
        assert!((r.angle_deg - 2.0).abs() < 1e-9 && (r.translation_m - 0.01).abs() < 1e-12);
    }
}
