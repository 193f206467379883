//! Accuracy of the whole chain against the simulator's exact truth: animals of many
//! builds, sizes, postures and noise seeds are generated, rendered by the simulated ToF
//! camera(s), run through the real stages (filter -> segmenter -> measurer, in process)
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
//!   segmented and measured.
//!
//! The animal of case `i` is drawn from `seed` and `i` only: its build (calf to bull,
//! lamb to ram), individual variation, head pitch and turn, leg spread, place and
//! heading, and the camera noise; the trunk family (three ellipsoids, or the loft of
//! superellipse sections) is chosen by the caller.

use crate::calibrate::{calibrate, CalibrateParams, Targets};
use crate::camera::barn::{add_styled_animal, AnimalDims, AnimalStyle, Placement, Trunk};
use crate::camera::model::{CameraModel, Pose};
use crate::camera::render::Renderer;
use crate::camera::rng::{mix, SplitMix64};
use crate::camera::scene::{Label, Scene};
use crate::camera::sensor::SensorModel;
use crate::camera::shapes::Shape;
use crate::camera::shapes::Vec3;
use crate::camera::sim::{SimConfig, Simulator};
use crate::camera::truth;
use crate::camera::truth::Truth;
use crate::cloud::Cloud;
use crate::filter::{Chain, CropParams, RangeCorrection, Stage, StatisticalParams, VoxelParams};
use crate::measure::{measure, MeasureParams, Measurement};
use crate::segment::{clusters_cloud, segment, AxisConstraint, SegmentParams};
use crate::species::Species;
use std::fmt;
use std::str::FromStr;
use std::time::Instant;

/// How the animal is seen.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    Frame,
    Rig,
}

impl FromStr for Mode {
    type Err = String;
    fn from_str(s: &str) -> Result<Mode, String> {
        match s {
            "frame" => Ok(Mode::Frame),
            "rig" => Ok(Mode::Rig),
            other => Err(format!("'{other}' is not a mode: frame or rig")),
        }
    }
}

impl fmt::Display for Mode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Mode::Frame => "frame",
            Mode::Rig => "rig",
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
                stddev_mul: std::env::var("SOR_MUL")
                    .ok()
                    .and_then(|v| v.parse().ok())
                    .unwrap_or(1.0),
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
    let poses = cameras(mode, case.dims.withers_height);
    let mut scene = Scene::new();
    scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
    let body = add_styled_animal(
        &mut scene,
        case.species,
        &case.dims,
        &case.style,
        &case.placement,
    );
    let truth = truth::measure(&scene, &body).map_err(|e| e.to_string())?;
    let renderer = Renderer::new(CameraModel::o3d303());
    let mut sensor = SensorModel::default();
    if let Some(scale) = range.range_scale {
        sensor.range_scale = scale;
    }
    let mut merged: Vec<[f32; 3]> = Vec::new();
    let mut single: Option<Cloud> = None;
    for (k, pose) in poses.iter().enumerate() {
        let raw = renderer
            .render(&scene, pose, &sensor, mix(case.noise_seed, k as u64))
            .into_cloud()
            .map_err(|e| e.to_string())?;
        let max_range =
            (pose.position.y.abs().max(pose.position.z) + 0.6 * case.dims.withers_height) as f32;
        let mut stages = chain(max_range);
        if let Some(c) = &range.correction {
            stages.stages.insert(0, Stage::RangeCorrection(c.clone()));
        }
        let filtered = stages.apply(&raw).map_err(|e| e.to_string())?;
        match mode {
            Mode::Frame => single = Some(filtered),
            Mode::Rig => merged.extend(to_barn(&filtered, pose)),
        }
    }
    let (input, seg_params) = match mode {
        Mode::Frame => (single.ok_or("no frame")?, SegmentParams::default()),
        Mode::Rig => {
            let mut p = SegmentParams::default();
            p.ground.constraint = AxisConstraint::Along {
                axis: [0.0, 0.0, 1.0],
                eps_rad: 10f64.to_radians(),
            };
            (Cloud::new(merged).with_header("barn", 0), p)
        }
    };
    let seg = segment(&input, &seg_params).map_err(|e| e.to_string())?;
    let animal: Vec<[f32; 3]> = match mode {
        // The segmenter's own ground frame (from the camera).
        Mode::Frame => {
            let clusters = clusters_cloud(&input, &seg, "ground").map_err(|e| e.to_string())?;
            let labels = clusters
                .field("label")
                .map(|f| f.to_u32_vec())
                .ok_or("no label field")?;
            clusters
                .points()
                .iter()
                .zip(&labels)
                .filter(|(_, l)| **l == 0)
                .map(|(p, _)| *p)
                .collect()
        }
        // The poses are known: the barn frame is the ground frame.
        Mode::Rig => seg
            .clusters
            .first()
            .ok_or("no cluster")?
            .iter()
            .map(|&i| input.points()[i])
            .collect(),
    };
    let t0 = Instant::now();
    let measured = measure(&animal, case.species, params).map_err(|e| e.to_string());
    let measure_ms = t0.elapsed().as_secs_f64() * 1e3;
    Ok(Outcome {
        case: case.clone(),
        truth,
        measured,
        animal,
        measure_ms,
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
