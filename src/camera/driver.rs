//! The `camera_driver` node: its parameters, and the [`Source`] that renders simulated
//! frames (`source: sim`) or replays cloud files (`source: files`) on
//! `camera/points`.
//!
//! With `source: sim` every frame is followed by its ground truth, a `BodySize`
//! measured on the generated animal's surface ([`super::truth`]), on `truth/body_size`
//! with the frame's stamp, in the ground frame [`TRUTH_FRAME_ID`] (z up, floor z = 0).
//!
//! The driver publishes its own pose once, on `/tf_static` (transient local, as
//! `static_transform_publisher`): parent `tf.parent_frame` (the barn frame, x along the
//! barn, z up, floor z = 0), child `frame_id`, from `camera.position` and
//! `camera.yaw_deg`/`pitch_deg`/`roll_deg`; a rig's stitcher takes its extrinsics from
//! it. It goes out with the first frame (again after a parameter change).
//!
//! Header stamps: on DDS the wall-clock time at which the frame is captured; offline
//! (`--output`) a fixed start, [`OFFLINE_START_NS`], plus `i / rate_hz` for frame `i`,
//! so two offline runs with the same parameters write identical bytes.

use super::barn::{AnimalDims, AnimalStyle, Clutter, Placement, Species, Trunk};
use super::gait::Gait;
use super::mesh_animal::MeshAnimal;
use super::model::{CameraModel, Pose};
use super::sensor::SensorModel;
use super::shapes::Vec3;
use super::sim::{SimConfig, Simulator, DEFAULT_CAMERA_POSITION, DEFAULT_CAMERA_YAW_DEG};
use crate::cloud::Cloud;
use crate::io;
use crate::msg::{
    BodySize, Header, PointCloud2, RosMessage, TfMessage, Time, Transform, TransformStamped,
};
use crate::node::{args, qos, NodeInfo, Outbox, Port, Source};
use crate::params::{
    double_range, int_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// The output port.
pub const OUTPUT: &str = "points";

/// The ground-truth output port.
pub const TRUTH: &str = "truth";

/// The static transform output port (`/tf_static`).
pub const TF_STATIC: &str = "tf_static";

/// `header.frame_id` of the truth: the barn's ground frame (z up, floor at z = 0).
pub const TRUTH_FRAME_ID: &str = "ground";

/// First header stamp of an offline run: 2023-11-14T22:13:20Z, in nanoseconds.
pub const OFFLINE_START_NS: i64 = 1_700_000_000_000_000_000;

/// Largest accepted `width` and `height`.
pub const MAX_IMAGE_SIDE: i64 = 4096;

/// File extensions a directory in `files.paths` is searched for.
pub const DIRECTORY_EXTENSIONS: [&str; 3] = ["pcd", "ply", "txt"];

/// The node's declaration: name, parameters, the `camera/points` output.
pub fn info() -> NodeInfo {
    use ParamValue as V;
    let sensor = SensorModel::default();
    let p = ParamSpec::new;
    NodeInfo {
        name: "camera_driver",
        summary: "depth camera: simulated ToF frames of a barn with an animal, or cloud files replayed",
        params: with_ranges(vec![
            p("source", V::String("sim".into()), "sim (render the barn scene) or files (replay files.paths)"),
            p("species", V::String("cattle".into()), "animal in the simulated scene: cattle or sheep"),
            p("seed", V::Integer(0), "seed of the simulated noise (same seed, same frames)"),
            p("rate_hz", V::Double(25.0), "frame rate, Hz (> 0)"),
            p("frames", V::Integer(0), "frames to produce, 0 = until stopped (offline, an endless source needs > 0)"),
            p("files.paths", V::StringArray(Vec::new()), "cloud files and/or directories (their .pcd/.ply/.txt files, by name), one frame each"),
            p("files.loop", V::Bool(false), "start over after the last file"),
            p("frame_id", V::String("camera_optical_frame".into()), "header.frame_id of the clouds"),
            p("tf.parent_frame", V::String("barn".into()), "parent frame of the camera's pose on /tf_static (the barn frame of camera.position); empty: publish no transform"),
            p("width", V::Integer(176), "image width, pixels"),
            p("height", V::Integer(132), "image height, pixels"),
            p("fov_h_deg", V::Double(60.0), "horizontal field of view, degrees, in (0, 180)"),
            p("fov_v_deg", V::Double(45.0), "vertical field of view, degrees, in (0, 180)"),
            p("camera.position", V::DoubleArray(DEFAULT_CAMERA_POSITION.to_vec()), "camera optical centre [x, y, z] in the barn frame (x along the barn, z up, floor z = 0), m"),
            p("camera.yaw_deg", V::Double(DEFAULT_CAMERA_YAW_DEG), "camera heading about barn z, degrees (0: along +x, 90: across the barn towards the animal)"),
            p("camera.pitch_deg", V::Double(0.0), "camera tilt, degrees, positive looks down"),
            p("camera.roll_deg", V::Double(0.0), "camera roll about its viewing axis, degrees"),
            p("animal.x", V::Double(0.0), "animal position along the barn, m"),
            p("animal.y", V::Double(0.0), "animal position across the barn, m"),
            p("animal.yaw_deg", V::Double(0.0), "animal heading, degrees (0: facing +x)"),
            p("animal.scale", V::Double(1.0), "multiplies every body dimension of the species"),
            p("animal.build", V::String(String::new()), "breed/age build: cattle calf, heifer, cow, bull; sheep lamb, ewe, ram; empty = the adult (cow, ewe)"),
            p("animal.variation", V::Double(0.0), "seeded individual variation: relative standard deviation of each body proportion (0.05 = 5 %), drawn from seed"),
            p("animal.head_pitch_deg", V::Double(35.0), "posture: nose-down tilt of the head, degrees (negative: head up)"),
            p("animal.trunk", V::String("ellipsoids".into()), "trunk family of the generated animal: ellipsoids (forequarter, barrel, hindquarter) or loft (superellipse sections along a dorsal line with withers hump, dip, hips and sloping rump)"),
            p("animal.head", V::String("present".into()), "present, or none (no head and no neck)"),
            p("animal.head_yaw_deg", V::Double(0.0), "posture: head and neck turned to the animal's left about the neck base, degrees, in [-80, 80] (negative: right)"),
            p("animal.mesh", V::String(String::new()), "a PLY or OBJ mesh rendered as the animal instead of the generated one, with its sidecar NAME.animal.yaml (body frame, landmarks, trunk parts; see camera::mesh_animal); animal.scale and animal.variation stretch it, animal.build and the trunk, head-yaw and leg postures do not apply"),
            p("animal.leg_spread", V::Double(0.0), "posture: feet this much farther apart than under the body, each side, m (>= 0)"),
            p("animal.speed_mps", V::Double(0.0), "walking speed along the heading, m/s; frame i at i / rate_hz s (0: standing)"),
            p("animal.gait", V::String("none".into()), "how the legs move while the animal walks: none (they stay as standing) or walk (lateral-sequence walk: feet planted in stance, swung forward and lifted; see camera::gait)"),
            p("animal.stride_m", V::Double(0.0), "walk: distance travelled in one cycle of a leg, m (0: the withers height)"),
            p("animal.duty_factor", V::Double(0.65), "walk: share of the stride a foot is on the floor, in (0, 1)"),
            p("animal.foot_lift_m", V::Double(0.0), "walk: highest lift of a swinging foot, m (0: 8 % of the withers height)"),
            p("animal.seed", V::Integer(-1), "seed of the individual variation (-1: the seed parameter's value), so several cameras with their own noise seeds see one animal"),
            p("scene.layout", V::String("barn".into()), "barn (the barn with the animal) or calibration (spheres r 0.15 m and 0.3 m cubes at 1.5-3.0 m from the default camera, no animal, no truth)"),
            p("scene.clutter", V::StringArray(Vec::new()), "other things in the barn: any of second_animal, person, feed_bin, gate, bale"),
            p("noise.sigma_a", V::Double(sensor.sigma_a), "range noise sigma = sigma_a + sigma_b * range^2: constant part, m"),
            p("noise.sigma_b", V::Double(sensor.sigma_b), "range noise growth with range^2, 1/m"),
            p("noise.dropout", V::Double(sensor.dropout), "probability that a pixel with a return reports none, [0, 1]"),
            p("noise.flying_pixels", V::Double(sensor.flying_pixels), "probability that a depth-edge pixel reports a range mixed between the two surfaces, [0, 1]"),
            p("noise.edge_jump", V::Double(sensor.edge_jump), "range jump to a 4-neighbour that makes a depth edge, m (> 0)"),
            p("noise.outliers", V::Double(sensor.outliers), "probability that a return is replaced by a random range in [min_range, max_range], [0, 1]"),
            p("sensor.min_range", V::Double(sensor.min_range), "nearest range with a return, m"),
            p("sensor.max_range", V::Double(sensor.max_range), "farthest range with a return, m"),
            p("sensor.range_scale", V::Double(sensor.range_scale), "multiplies every true range (ToF bias; 1 = none)"),
        ], &RANGES),
        inputs: vec![],
        outputs: vec![
            Port {
                key: OUTPUT,
                topic: "camera/points",
                type_name: PointCloud2::TYPE_NAME,
                qos: qos::CLOUD_OUT,
                description: "organized depth frames, camera optical frame (x right, y down, z forward), NaN = no return",
            },
            Port {
                key: TRUTH,
                topic: "truth/body_size",
                type_name: BodySize::TYPE_NAME,
                qos: qos::MEASUREMENT,
                description: "sim only: ground truth of each frame's animal, measured on its surface (frame ground, same stamp)",
            },
            Port {
                key: TF_STATIC,
                topic: crate::msg::TF_STATIC_TOPIC,
                type_name: TfMessage::TYPE_NAME,
                qos: qos::TF_STATIC_OUT,
                description: "the camera's pose: tf.parent_frame -> frame_id, once (transient local)",
            },
        ],
    }
}

/// The limits of the driver's numeric parameters (ranges `ros2 param describe` shows).
pub const RANGES: [(&str, ParamRange); 12] = [
    ("rate_hz", double_range(0.01, 1000.0)),
    ("frames", int_range(0, i64::MAX)),
    ("width", int_range(1, MAX_IMAGE_SIDE)),
    ("height", int_range(1, MAX_IMAGE_SIDE)),
    ("fov_h_deg", double_range(1.0, 179.0)),
    ("fov_v_deg", double_range(1.0, 179.0)),
    ("noise.dropout", double_range(0.0, 1.0)),
    ("noise.flying_pixels", double_range(0.0, 1.0)),
    ("noise.outliers", double_range(0.0, 1.0)),
    ("animal.variation", double_range(0.0, 0.5)),
    ("animal.head_pitch_deg", double_range(-80.0, 80.0)),
    ("animal.scale", double_range(0.1, 10.0)),
];

/// True when the command line (without the program name) runs the node offline
/// (`--output`), as the runtime reads it.
pub fn runs_offline(argv: &[String]) -> bool {
    args::parse(argv.iter().cloned())
        .map(|cl| cl.args.iter().any(|a| a == "--output" || a == "-o"))
        .unwrap_or(false)
}

/// [`build`] for a node on DDS.
pub fn build_dds(params: &Params) -> Result<CameraDriver, ParamError> {
    build(params, false)
}

/// [`build`] for an offline run (`--output`).
pub fn build_offline(params: &Params) -> Result<CameraDriver, ParamError> {
    build(params, true)
}

/// How header stamps are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Clock {
    /// Wall-clock time when the frame is captured.
    Wall,
    /// `start_ns + i / rate_hz` for frame `i`.
    Fixed { start_ns: i64, rate_hz: f64 },
}

impl Clock {
    /// The stamp of frame `index`, nanoseconds since the Unix epoch.
    pub fn stamp(&self, index: u64) -> i64 {
        match *self {
            Clock::Wall => SystemTime::now()
                .duration_since(UNIX_EPOCH)
                .map(|d| i64::try_from(d.as_nanos()).unwrap_or(i64::MAX))
                .unwrap_or(0),
            Clock::Fixed { start_ns, rate_hz } => {
                start_ns.saturating_add((index as f64 * 1e9 / rate_hz).round() as i64)
            }
        }
    }
}

/// Where frames come from.
#[derive(Debug)]
enum Frames {
    Sim(Box<Simulator>),
    Files {
        paths: Vec<PathBuf>,
        next: usize,
        looping: bool,
    },
}

/// The camera driver's [`Source`].
#[derive(Debug)]
pub struct CameraDriver {
    frames: Frames,
    /// Frames to produce (`None`: no limit).
    limit: Option<u64>,
    produced: u64,
    frame_id: String,
    /// The camera's pose (parent `tf.parent_frame`, child `frame_id`), until sent.
    tf: Option<TransformStamped>,
    clock: Clock,
    period: Duration,
}

fn invalid(name: &str, reason: impl Into<String>, value: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.to_string(),
    }
}

fn finite(params: &Params, name: &str) -> Result<f64, ParamError> {
    let v = params.f64(name)?;
    if v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(name, "must be a finite number", v))
    }
}

fn positive(params: &Params, name: &str) -> Result<f64, ParamError> {
    let v = params.f64(name)?;
    if v > 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(name, "must be > 0", v))
    }
}

fn non_negative(params: &Params, name: &str) -> Result<f64, ParamError> {
    let v = params.f64(name)?;
    if v >= 0.0 && v.is_finite() {
        Ok(v)
    } else {
        Err(invalid(name, "must be >= 0", v))
    }
}

fn image_side(params: &Params, name: &str) -> Result<u32, ParamError> {
    let v = params.i64(name)?;
    if (1..=MAX_IMAGE_SIDE).contains(&v) {
        Ok(v as u32)
    } else {
        Err(invalid(name, format!("must be in 1..={MAX_IMAGE_SIDE}"), v))
    }
}

fn fov(params: &Params, name: &str) -> Result<f64, ParamError> {
    let v = params.f64(name)?;
    if v > 0.0 && v < 180.0 {
        Ok(v)
    } else {
        Err(invalid(name, "must be in (0, 180) degrees", v))
    }
}

/// The simulation configuration the parameters describe.
pub fn sim_config(params: &Params) -> Result<SimConfig, ParamError> {
    let species_name = params.string("species")?;
    let species: Species = species_name.parse().map_err(|_| {
        invalid(
            "species",
            "must be cattle or sheep",
            format!("'{species_name}'"),
        )
    })?;
    let camera = CameraModel::new(
        image_side(params, "width")?,
        image_side(params, "height")?,
        fov(params, "fov_h_deg")?,
        fov(params, "fov_v_deg")?,
    )
    .map_err(|e| invalid("width", e.to_string(), ""))?;
    let position = match params.f64s("camera.position")? {
        [x, y, z] if [x, y, z].iter().all(|c| c.is_finite()) => Vec3::new(*x, *y, *z),
        other => {
            return Err(invalid(
                "camera.position",
                "must be three finite numbers [x, y, z]",
                ParamValue::DoubleArray(other.to_vec()),
            ))
        }
    };
    let pose = Pose::from_yaw_pitch_roll(
        position,
        finite(params, "camera.yaw_deg")?,
        finite(params, "camera.pitch_deg")?,
        finite(params, "camera.roll_deg")?,
    );
    let probability = |name: &str| -> Result<f64, ParamError> {
        let v = params.f64(name)?;
        if (0.0..=1.0).contains(&v) {
            Ok(v)
        } else {
            Err(invalid(name, "must be in [0, 1]", v))
        }
    };
    let dropout = probability("noise.dropout")?;
    let min_range = non_negative(params, "sensor.min_range")?;
    let max_range = positive(params, "sensor.max_range")?;
    if max_range <= min_range {
        return Err(invalid(
            "sensor.max_range",
            format!("must be > sensor.min_range ({min_range})"),
            max_range,
        ));
    }
    let sensor = SensorModel {
        min_range,
        max_range,
        sigma_a: non_negative(params, "noise.sigma_a")?,
        sigma_b: non_negative(params, "noise.sigma_b")?,
        dropout,
        range_scale: positive(params, "sensor.range_scale")?,
        flying_pixels: probability("noise.flying_pixels")?,
        edge_jump: positive(params, "noise.edge_jump")?,
        outliers: probability("noise.outliers")?,
    };
    let placement = Placement {
        x: finite(params, "animal.x")?,
        y: finite(params, "animal.y")?,
        yaw_deg: finite(params, "animal.yaw_deg")?,
    };
    let build = params.string("animal.build")?;
    let base = if build.trim().is_empty() {
        AnimalDims::of(species)
    } else {
        AnimalDims::preset(species, build)
            .map_err(|e| invalid("animal.build", e, format!("'{build}'")))?
    };
    let variation = non_negative(params, "animal.variation")?;
    if variation > 0.5 {
        return Err(invalid(
            "animal.variation",
            "must be in [0, 0.5]",
            variation,
        ));
    }
    let seed = params.i64("seed")? as u64;
    let head_pitch = finite(params, "animal.head_pitch_deg")?;
    if head_pitch.abs() > 80.0 {
        return Err(invalid(
            "animal.head_pitch_deg",
            "must be in [-80, 80] degrees",
            head_pitch,
        ));
    }
    let mut dims = base.scaled(positive(params, "animal.scale")?).varied(
        variation,
        match params.i64("animal.seed")? {
            -1 => seed,
            s => s as u64,
        },
    );
    let calibration = match params.string("scene.layout")? {
        "barn" => false,
        "calibration" => true,
        other => {
            return Err(invalid(
                "scene.layout",
                "must be barn or calibration",
                format!("'{other}'"),
            ))
        }
    };
    dims.head_pitch_deg = head_pitch;
    dims.leg_spread = non_negative(params, "animal.leg_spread")?;
    let trunk_name = params.string("animal.trunk")?;
    let trunk = trunk_name
        .parse::<Trunk>()
        .map_err(|e| invalid("animal.trunk", e, format!("'{trunk_name}'")))?;
    let head = match params.string("animal.head")? {
        "present" => true,
        "none" => false,
        other => {
            return Err(invalid(
                "animal.head",
                "must be present or none",
                format!("'{other}'"),
            ))
        }
    };
    let head_yaw_deg = finite(params, "animal.head_yaw_deg")?;
    if head_yaw_deg.abs() > 80.0 {
        return Err(invalid(
            "animal.head_yaw_deg",
            "must be in [-80, 80] degrees",
            head_yaw_deg,
        ));
    }
    let style = AnimalStyle {
        trunk,
        head,
        head_yaw_deg,
    };
    let mesh_path = params.string("animal.mesh")?;
    let mesh = if mesh_path.trim().is_empty() {
        None
    } else {
        let refuse = |name: &str, why: &str| {
            Err(invalid(
                name,
                format!("{why} with animal.mesh (a mesh animal has its own shape)"),
                params.get(name).map(|v| v.to_string()).unwrap_or_default(),
            ))
        };
        if !build.trim().is_empty() {
            return refuse("animal.build", "must be empty");
        }
        if trunk != Trunk::Ellipsoids {
            return refuse("animal.trunk", "must be left at ellipsoids");
        }
        if head_yaw_deg != 0.0 {
            return refuse("animal.head_yaw_deg", "must be 0");
        }
        if dims.leg_spread != 0.0 {
            return refuse("animal.leg_spread", "must be 0");
        }
        let animal = MeshAnimal::load(Path::new(mesh_path))
            .map_err(|e| invalid("animal.mesh", e.to_string(), format!("'{mesh_path}'")))?;
        if animal.species.is_some_and(|s| s != species) {
            return Err(invalid(
                "species",
                format!(
                    "must be {} for the mesh animal {mesh_path} (its sidecar says so)",
                    animal.species.map_or("", |s| s.name())
                ),
                format!("'{}'", species.name()),
            ));
        }
        // The same stretch the generated animal gets: scale, and the individual
        // variation of length, width and height.
        let factors = Vec3::new(
            dims.body_length / base.body_length,
            dims.body_width / base.body_width,
            dims.withers_height / base.withers_height,
        );
        let animal = animal
            .stretched(factors)
            .map_err(|e| invalid("animal.mesh", e.to_string(), format!("'{mesh_path}'")))?;
        Some(Arc::new(if head { animal } else { animal.headless() }))
    };
    let clutter = params
        .strings("scene.clutter")?
        .iter()
        .map(|c| c.parse::<Clutter>())
        .collect::<Result<Vec<_>, _>>()
        .map_err(|e| {
            invalid(
                "scene.clutter",
                e,
                ParamValue::StringArray(params.strings("scene.clutter").unwrap_or(&[]).to_vec()),
            )
        })?;
    let gait = match params.string("animal.gait")? {
        "none" => None,
        "walk" => {
            let mut gait = Gait::walk(&dims);
            let stride = non_negative(params, "animal.stride_m")?;
            if stride > 0.0 {
                gait.stride_m = stride;
            }
            let lift = non_negative(params, "animal.foot_lift_m")?;
            if lift > 0.0 {
                gait.foot_lift_m = lift;
            }
            gait.duty_factor = finite(params, "animal.duty_factor")?;
            gait.validate()
                .map_err(|e| invalid("animal.duty_factor", e, gait.duty_factor))?;
            if mesh.is_some() {
                return Err(invalid(
                    "animal.gait",
                    "must be none with animal.mesh (a mesh animal's legs do not move)",
                    "'walk'",
                ));
            }
            Some(gait)
        }
        other => {
            return Err(invalid(
                "animal.gait",
                "must be none or walk",
                format!("'{other}'"),
            ))
        }
    };
    Ok(SimConfig {
        camera,
        pose,
        sensor,
        species,
        dims,
        style,
        mesh,
        placement,
        speed_mps: finite(params, "animal.speed_mps")?,
        gait,
        rate_hz: positive(params, "rate_hz")?,
        clutter,
        calibration,
        // The integer's bits: negative seeds are seeds too.
        seed,
    })
}

/// The files `files.paths` names: files as given, directories expanded to their
/// `.pcd`/`.ply`/`.txt` files sorted by name.
pub fn expand_paths(entries: &[String]) -> Result<Vec<PathBuf>, ParamError> {
    const NAME: &str = "files.paths";
    let mut out = Vec::new();
    for entry in entries {
        let path = Path::new(entry);
        if path.is_dir() {
            let listing = std::fs::read_dir(path)
                .map_err(|e| invalid(NAME, format!("cannot list directory: {e}"), entry))?;
            let mut found: Vec<PathBuf> = listing
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| {
                    p.is_file()
                        && p.extension().and_then(|e| e.to_str()).is_some_and(|e| {
                            DIRECTORY_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())
                        })
                })
                .collect();
            if found.is_empty() {
                return Err(invalid(
                    NAME,
                    "names a directory with no .pcd, .ply or .txt files",
                    entry,
                ));
            }
            found.sort();
            out.extend(found);
        } else if path.is_file() {
            io::Format::from_path(path).map_err(|e| invalid(NAME, e.to_string(), entry))?;
            out.push(path.to_path_buf());
        } else {
            return Err(invalid(NAME, "names no file or directory", entry));
        }
    }
    if out.is_empty() {
        return Err(invalid(
            NAME,
            "must name at least one file when source is files",
            "[]",
        ));
    }
    Ok(out)
}

/// Builds the driver from its parameters; `offline` selects the fixed clock and makes
/// `frames: 0` an error for an endless source.
pub fn build(params: &Params, offline: bool) -> Result<CameraDriver, ParamError> {
    let rate_hz = positive(params, "rate_hz")?;
    let frame_id = params.string("frame_id")?.to_string();
    if frame_id.is_empty() {
        return Err(invalid("frame_id", "must not be empty", "\"\""));
    }
    // Checked whatever the source, so a bad value never waits for a source switch.
    let config = sim_config(params)?;
    let parent = params.string("tf.parent_frame")?;
    if parent == frame_id {
        return Err(invalid(
            "tf.parent_frame",
            "must differ from frame_id",
            format!("'{parent}'"),
        ));
    }
    let tf = (!parent.is_empty()).then(|| TransformStamped {
        header: Header {
            stamp: Time::default(),
            frame_id: parent.to_string(),
        },
        child_frame_id: frame_id.clone(),
        transform: Transform::from_isometry(&world_from_camera(&config.pose)),
    });
    let source = params.string("source")?;
    let frames = match source {
        "sim" => Frames::Sim(Box::new(Simulator::new(config))),
        "files" => Frames::Files {
            paths: expand_paths(params.strings("files.paths")?)?,
            next: 0,
            looping: params.bool("files.loop")?,
        },
        other => {
            return Err(invalid(
                "source",
                "must be sim or files",
                format!("'{other}'"),
            ))
        }
    };
    let limit = match params.usize("frames")? {
        0 => None,
        n => Some(n as u64),
    };
    let endless = match &frames {
        Frames::Sim(_) => true,
        Frames::Files { looping, .. } => *looping,
    };
    if offline && endless && limit.is_none() {
        return Err(invalid(
            "frames",
            "must be > 0 when writing to a file (--output) from an endless source (sim, or files with files.loop)",
            0,
        ));
    }
    Ok(CameraDriver {
        frames,
        limit,
        produced: 0,
        frame_id,
        tf,
        clock: if offline {
            Clock::Fixed {
                start_ns: OFFLINE_START_NS,
                rate_hz,
            }
        } else {
            Clock::Wall
        },
        period: Duration::try_from_secs_f64(1.0 / rate_hz).unwrap_or(Duration::MAX),
    })
}

impl CameraDriver {
    /// Frames produced so far.
    pub fn produced(&self) -> u64 {
        self.produced
    }

    /// The simulator, when the source is `sim`.
    pub fn simulator(&self) -> Option<&Simulator> {
        match &self.frames {
            Frames::Sim(s) => Some(s),
            Frames::Files { .. } => None,
        }
    }

    /// The files replayed, in order, when the source is `files`.
    pub fn files(&self) -> Option<&[PathBuf]> {
        match &self.frames {
            Frames::Sim(_) => None,
            Frames::Files { paths, .. } => Some(paths),
        }
    }

    /// The next cloud, with its header, without queueing it. `Ok(None)` when exhausted;
    /// `Err` for a file that cannot be read (the next call tries the next file).
    pub fn next_cloud(&mut self) -> Result<Option<Cloud>, String> {
        Ok(self.next_with_truth()?.map(|(cloud, _)| cloud))
    }

    /// The next cloud and, for a simulated frame, its ground truth (stamped like the
    /// cloud, frame [`TRUTH_FRAME_ID`]).
    pub fn next_with_truth(&mut self) -> Result<Option<(Cloud, Option<BodySize>)>, String> {
        if self.limit.is_some_and(|n| self.produced >= n) {
            return Ok(None);
        }
        let stamp = self.clock.stamp(self.produced);
        let mut truth = None;
        let cloud = match &mut self.frames {
            Frames::Sim(sim) => {
                if let Some(t) = sim.truth(self.produced) {
                    let t = t.map_err(|e| e.to_string())?;
                    let id = format!("sim-{}", sim.config().seed);
                    truth = Some(t.to_body_size(stamp, TRUTH_FRAME_ID, &id));
                }
                sim.frame(self.produced)
                    .into_cloud()
                    .map_err(|e| e.to_string())?
            }
            Frames::Files {
                paths,
                next,
                looping,
            } => {
                if *next >= paths.len() {
                    if !*looping {
                        return Ok(None);
                    }
                    *next = 0;
                }
                let path = &paths[*next];
                *next += 1;
                io::read_cloud(path).map_err(|e| format!("cannot read cloud file {e}"))?
            }
        };
        self.produced += 1;
        Ok(Some((
            cloud.with_header(self.frame_id.clone(), stamp),
            truth,
        )))
    }
}

/// A camera pose (optical frame in the barn) as `barn_from_optical`.
pub fn world_from_camera(pose: &Pose) -> nalgebra::Isometry3<f64> {
    let rotation = nalgebra::UnitQuaternion::from_matrix(&pose.rotation);
    nalgebra::Isometry3::from_parts(
        nalgebra::Translation3::new(pose.position.x, pose.position.y, pose.position.z),
        rotation,
    )
}

impl Source for CameraDriver {
    fn next_frame(&mut self, out: &mut Outbox) -> Result<bool, String> {
        match self.next_with_truth()? {
            Some((cloud, truth)) => {
                out.cloud(OUTPUT, &cloud).map_err(|e| e.to_string())?;
                if let Some(mut tf) = self.tf.take() {
                    tf.header.stamp = Time::from_ns(cloud.stamp_ns);
                    let msg = TfMessage {
                        transforms: vec![tf],
                    };
                    out.message(TF_STATIC, cloud.stamp_ns, &msg)
                        .map_err(|e| e.to_string())?;
                }
                if let Some(t) = truth {
                    out.message(TRUTH, cloud.stamp_ns, &t)
                        .map_err(|e| e.to_string())?;
                }
                Ok(true)
            }
            None => Ok(false),
        }
    }

    fn period(&self) -> Duration {
        self.period
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::ParamOverride;

    fn params(overrides: &[(&str, &str)]) -> Result<Params, ParamError> {
        let o: Vec<ParamOverride> = overrides
            .iter()
            .map(|(name, value)| ParamOverride {
                node: None,
                name: (*name).into(),
                value: ParamValue::parse(value).expect("parses"),
            })
            .collect();
        Params::resolve(
            &info().params,
            "/barn/camera_driver",
            "camera_driver",
            &[],
            &o,
        )
    }

    fn error(overrides: &[(&str, &str)], offline: bool) -> String {
        let p = params(overrides).expect("resolves");
        build(&p, offline).expect_err("must be refused").to_string()
    }

    #[test]
    fn defaults_build_and_stamp_as_documented() {
        let p = params(&[("frames", "3")]).expect("resolves");
        let mut offline = build_offline(&p).expect("builds");
        assert_eq!(offline.period(), Duration::from_millis(40));
        let mut stamps = Vec::new();
        while let Some(c) = offline.next_cloud().expect("renders") {
            assert_eq!((c.width(), c.height()), (176, 132));
            assert!(c.is_organized());
            assert_eq!(c.frame_id, "camera_optical_frame");
            stamps.push(c.stamp_ns);
        }
        assert_eq!(
            stamps,
            [
                OFFLINE_START_NS,
                OFFLINE_START_NS + 40_000_000,
                OFFLINE_START_NS + 80_000_000
            ]
        );
        let mut dds = build_dds(&params(&[]).expect("resolves")).expect("builds");
        let before = Clock::Wall.stamp(0);
        let c = dds.next_cloud().expect("renders").expect("endless");
        assert!(c.stamp_ns >= before && c.stamp_ns <= Clock::Wall.stamp(0));
    }

    #[test]
    fn the_walk_is_a_parameter_set() {
        let e = error(&[("animal.gait", "trot")], false);
        assert!(e.contains("'animal.gait'"), "{e}");
        for (name, value) in [
            ("animal.duty_factor", "1.0"),
            ("animal.stride_m", "-1.0"),
            ("animal.foot_lift_m", "-0.1"),
        ] {
            let e = error(&[("animal.gait", "walk"), (name, value)], false);
            assert!(e.contains(&format!("'{name}'")), "{name}: {e}");
        }
        let p = params(&[("animal.gait", "walk"), ("animal.stride_m", "1.2")]).expect("resolves");
        let config = sim_config(&p).expect("builds");
        let gait = config.gait.expect("a walk");
        assert_eq!((gait.stride_m, gait.duty_factor), (1.2, 0.65));
        assert!((gait.foot_lift_m - 0.08 * config.dims.withers_height).abs() < 1e-12);
        assert_eq!(
            sim_config(&params(&[]).expect("resolves"))
                .expect("builds")
                .gait,
            None
        );
    }

    #[test]
    fn bad_values_name_the_parameter() {
        for (name, value, offline) in [
            ("rate_hz", "0.0", false),
            ("rate_hz", "-5.0", false),
            ("species", "horse", false),
            ("source", "kinect", false),
            ("width", "0", false),
            ("height", "-1", false),
            ("fov_h_deg", "180.0", false),
            ("fov_v_deg", "0.0", false),
            ("camera.position", "[1.0, 2.0]", false),
            ("noise.dropout", "1.5", false),
            ("noise.sigma_a", "-0.1", false),
            ("sensor.max_range", "0.1", false),
            ("animal.scale", "0.0", false),
            ("animal.build", "ram", false),
            ("animal.variation", "-0.1", false),
            ("animal.head_pitch_deg", "95.0", false),
            ("animal.leg_spread", "-0.1", false),
            ("animal.trunk", "cone", false),
            ("animal.head", "maybe", false),
            ("animal.head_yaw_deg", "95.0", false),
            ("animal.mesh", "/nonexistent/cow.ply", false),
            ("scene.clutter", "['tractor']", false),
            ("scene.layout", "field", false),
            ("noise.flying_pixels", "1.5", false),
            ("noise.outliers", "-0.5", false),
            ("noise.edge_jump", "0.0", false),
            ("frame_id", "''", false),
            ("frames", "-2", false),
        ] {
            let e = error(&[(name, value)], offline);
            assert!(e.contains(&format!("'{name}'")), "{name}: {e}");
        }
        let e = error(&[], true);
        assert!(e.contains("'frames'") && e.contains("> 0"), "{e}");
        let e = error(&[("source", "files")], false);
        assert!(e.contains("'files.paths'"), "{e}");
        let e = error(
            &[
                ("source", "files"),
                ("files.paths", "['/nonexistent/x.pcd']"),
            ],
            false,
        );
        assert!(
            e.contains("'files.paths'") && e.contains("/nonexistent/x.pcd"),
            "{e}"
        );
        // A finite file list needs no frame count offline; a looping one does.
        let data = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/data/pcl");
        let list = format!("['{data}']");
        let p = params(&[("source", "files"), ("files.paths", &list)]).expect("resolves");
        assert!(build_offline(&p).is_ok());
        let e = error(
            &[
                ("source", "files"),
                ("files.paths", &list),
                ("files.loop", "true"),
            ],
            true,
        );
        assert!(e.contains("'frames'"), "{e}");
    }

    #[test]
    fn command_line_mode() {
        let argv = |a: &[&str]| a.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        assert!(runs_offline(&argv(&[
            "--output",
            "a.mcap",
            "--ros-args",
            "-p",
            "frames:=3"
        ])));
        assert!(runs_offline(&argv(&["-o", "a.pcd"])));
        assert!(!runs_offline(&argv(&["--ros-args", "-p", "frames:=3"])));
        assert!(!runs_offline(&argv(&["--ros-args", "-r", "--output"])));
    }
}
