//! `icp_stitcher`: registers the partial views of one animal into one model cloud.
//!
//! Sequence mode (this binary): subscribes `clusters` (the segmenter's output, ground
//! frame, `uint32` field `label`; the animal is label 0) and registers each view
//! frame-to-model onto the growing model (ICP, voxel grid), starting from the previous
//! view's motion; publishes the model, smoothed by moving least squares, on
//! `animal/model` after `views` views or when the animal leaves (a view with fewer than
//! `min_view_points` points; offline, also at the end of the input). A view whose registration fails is logged as a warning
//! and left out. See `livestock_perception::register::stitch`.
//!
//! Rig mode (`mode:=rig`): subscribes the clouds of `rig.topics` (one per camera, each in
//! its camera's frame) and `/tf_static`; pairs the clouds by stamp within
//! `rig.sync_tolerance_s`; moves each view into `rig.world_frame` by its camera's
//! extrinsics (the transforms `rig.world_frame -> frame_id` on /tf_static, which
//! camera_driver publishes, or `rig.extrinsics_file`), crops it to `rig.crop`, refines
//! every view after the first by ICP onto the views before it, merges (voxel grid, MLS)
//! and publishes the model on `animal/model` in the world frame, once per set. A view
//! whose registration fails is logged and left out. See
//! `livestock_perception::register::rig`.

use livestock_perception::cloud::Cloud;
use livestock_perception::msg::{PointCloud2, RosMessage};
use livestock_perception::node::{
    self, qos, Incoming, InputTopic, MultiProcessor, NodeInfo, Outbox, Port,
};
use livestock_perception::params::{
    double_range, int_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
use livestock_perception::register::rig::{
    Extrinsics, RigError, RigOutput, RigParams, RigStitcher, ViewReport,
};
use livestock_perception::register::stitch::{SequenceParams, SequenceStitcher, ViewOutcome};
use livestock_perception::register::{param_specs as icp_specs, IcpParams, MlsParams};
use std::path::Path;
use std::process::ExitCode;

/// The node's worker: one of the two modes.
enum Worker {
    Sequence(Stitcher),
    Rig(Rig),
}

struct Rig {
    stitcher: RigStitcher,
    topics: Vec<String>,
    log: livestock_perception::node::log::Logger,
}

struct Stitcher {
    stitcher: SequenceStitcher,
    /// Frame and stamp of the last view (those of a model finished at the end).
    frame_id: String,
    stamp_ns: i64,
}

/// The animal's points of a clusters cloud (label 0), or every point without labels.
fn animal(cloud: &Cloud) -> Vec<[f32; 3]> {
    match cloud.field("label") {
        Some(labels) => cloud
            .points()
            .iter()
            .zip(labels.to_u32_vec())
            .filter(|(_, l)| *l == 0)
            .map(|(p, _)| *p)
            .collect(),
        None => cloud.points().to_vec(),
    }
}

impl Stitcher {
    fn process(&mut self, cloud: Cloud, out: &mut Outbox) -> Result<(), String> {
        let points = animal(&cloud);
        self.frame_id.clone_from(&cloud.frame_id);
        self.stamp_ns = cloud.stamp_ns;
        let (outcome, model) = self.stitcher.add_view(&points).map_err(|e| e.to_string())?;
        if let Some(model) = model {
            let msg = Cloud::new(model.points).with_header(cloud.frame_id.clone(), cloud.stamp_ns);
            out.cloud("model", &msg).map_err(|e| e.to_string())?;
        }
        match outcome {
            ViewOutcome::Skipped(e) => Err(format!("view left out of the model: {e}")),
            _ => Ok(()),
        }
    }

    /// Offline, the end of the input finishes the model under way.
    fn finish(&mut self, out: &mut Outbox) -> Result<(), String> {
        if let Some(model) = self.stitcher.finish().map_err(|e| e.to_string())? {
            let msg = Cloud::new(model.points).with_header(self.frame_id.clone(), self.stamp_ns);
            out.cloud("model", &msg).map_err(|e| e.to_string())?;
        }
        Ok(())
    }
}

impl Rig {
    /// Publishes a stitched set and logs what happened to each view (a view left out as
    /// a warning: the model of the others is still published).
    fn publish(&self, output: RigOutput, out: &mut Outbox) -> Result<(), String> {
        out.cloud("model", &output.model)
            .map_err(|e| e.to_string())?;
        let mut merged = Vec::new();
        for (k, v) in output.views.iter().enumerate() {
            let topic = self.topics.get(k).map_or("?", String::as_str);
            match v {
                ViewReport::Reference { points } => {
                    merged.push(format!("{topic}: {points} points (reference)"))
                }
                ViewReport::Merged {
                    points,
                    correction_m,
                    correction_deg,
                } => merged.push(format!(
                    "{topic}: {points} points, ICP correction {:.1} mm {correction_deg:.2} deg",
                    correction_m * 1e3
                )),
                ViewReport::Skipped(e) => self
                    .log
                    .warn(format!("view left out of the model: {topic}: {e}")),
            }
        }
        self.log.info(format!(
            "model of {} points: {}",
            output.model.len(),
            merged.join("; ")
        ));
        Ok(())
    }

    fn results(
        &self,
        results: Vec<Result<RigOutput, RigError>>,
        out: &mut Outbox,
    ) -> Result<(), String> {
        let mut errors = Vec::new();
        for r in results {
            match r {
                Ok(output) => {
                    if let Err(e) = self.publish(output, out) {
                        errors.push(e);
                    }
                }
                Err(e) => errors.push(format!("set dropped: {e}")),
            }
        }
        if errors.is_empty() {
            Ok(())
        } else {
            Err(errors.join("; "))
        }
    }
}

impl MultiProcessor for Worker {
    fn inputs(&self) -> Vec<InputTopic> {
        match self {
            Worker::Sequence(_) => vec![InputTopic::cloud("clusters")],
            Worker::Rig(rig) => {
                let mut inputs: Vec<InputTopic> =
                    rig.topics.iter().map(InputTopic::cloud).collect();
                inputs.push(InputTopic::tf_static());
                inputs
            }
        }
    }

    fn process(&mut self, input: usize, message: Incoming, out: &mut Outbox) -> Result<(), String> {
        match (self, message) {
            (Worker::Sequence(s), Incoming::Cloud(cloud)) => s.process(cloud, out),
            (Worker::Rig(rig), Incoming::Transforms(tf)) => {
                let (learned, ignored) = rig.stitcher.add_transforms(&tf);
                if !learned.is_empty() {
                    rig.log.info(format!(
                        "extrinsics of {} from /tf_static",
                        learned.join(", ")
                    ));
                }
                for i in ignored {
                    rig.log.debug(format!("transform ignored: {i}"));
                }
                let done = rig.stitcher.retry();
                rig.results(done, out)
            }
            (Worker::Rig(rig), Incoming::Cloud(cloud)) => {
                match rig.stitcher.add_cloud(input, cloud) {
                    Ok(Some(output)) => rig.publish(output, out),
                    Ok(None) => Ok(()),
                    Err(e @ RigError::NoExtrinsics(_)) => Err(format!("set held: {e}")),
                    Err(e) => Err(format!("set dropped: {e}")),
                }
            }
            (_, Incoming::Transforms(_)) => Ok(()),
        }
    }

    fn finish(&mut self, out: &mut Outbox) -> Result<(), String> {
        match self {
            Worker::Sequence(s) => s.finish(out),
            Worker::Rig(_) => Ok(()),
        }
    }
}

const RANGES: [(&str, ParamRange); 6] = [
    ("views", int_range(1, 100_000)),
    ("register_min_height_share", double_range(0.0, 0.99)),
    ("min_view_points", int_range(0, 100_000_000)),
    ("voxel_leaf", double_range(0.0001, 1.0)),
    ("mls.search_radius", double_range(0.0001, 1.0)),
    ("mls.polynomial_order", int_range(0, 5)),
];

fn specs() -> Vec<ParamSpec> {
    let d = SequenceParams::default();
    let mut specs = vec![
        ParamSpec::new(
            "mode",
            ParamValue::String("sequence".into()),
            "sequence (views of a walk from one camera, on clusters) or rig (simultaneous views of rig.topics, extrinsics from /tf_static or rig.extrinsics_file)",
        ),
        ParamSpec::new(
            "rig.topics",
            ParamValue::StringArray(vec![
                "left/points_filtered".into(),
                "front/points_filtered".into(),
                "top/points_filtered".into(),
            ]),
            "rig: the cameras' cloud topics (each in its camera frame); the first is the reference the others are refined onto",
        ),
        ParamSpec::new(
            "rig.sync_tolerance_s",
            ParamValue::Double(0.02),
            "rig: clouds whose stamps lie within this are one set, s",
        ),
        ParamSpec::new(
            "rig.world_frame",
            ParamValue::String("barn".into()),
            "rig: the world frame (parent of the cameras' transforms on /tf_static) and frame of the model",
        ),
        ParamSpec::new(
            "rig.extrinsics_file",
            ParamValue::String(String::new()),
            "rig: YAML file of the cameras' world_from_camera (cameras: {frame: {translation: [x,y,z], rotation: [qx,qy,qz,qw]}}); empty: /tf_static only",
        ),
        ParamSpec::new(
            "rig.model_min_z",
            ParamValue::Double(-1e3),
            "rig: model points below this world z are dropped (the floor, kept in rig.crop for registration, out of the model), m",
        ),
        ParamSpec::new(
            "rig.max_correction",
            ParamValue::DoubleArray(vec![0.05, 3.0]),
            "rig: [m, degrees]: a view whose ICP correction of its extrinsics is larger is left out (ICP slid to a wrong fit)",
        ),
        ParamSpec::new(
            "rig.crop",
            ParamValue::DoubleArray(vec![-1e3, 1e3, -1e3, 1e3, -1e3, 1e3]),
            "rig: world box [x_min, x_max, y_min, y_max, z_min, z_max] each view is cropped to before registration (walls out; keep the floor, it holds the views together), m",
        ),
        ParamSpec::new(
            "views",
            ParamValue::Integer(d.views as i64),
            "views merged into one model before it is published",
        ),
        ParamSpec::new(
            "min_view_points",
            ParamValue::Integer(d.min_view_points as i64),
            "a view with fewer animal points means the animal left: the model is published",
        ),
        ParamSpec::new(
            "voxel_leaf",
            ParamValue::Double(d.voxel_leaf_m),
            "voxel grid of the model after each merge, m",
        ),
        ParamSpec::new(
            "register_min_height_share",
            ParamValue::Double(d.register_min_height_share),
            "sequence: each view is registered by its points higher than this share of its highest point (the legs, which move against the trunk, out); the whole view is merged (0: every point)",
        ),
        ParamSpec::new(
            "mls.search_radius",
            ParamValue::Double(d.mls.search_radius_m),
            "moving least squares radius of the published model, m",
        ),
        ParamSpec::new(
            "mls.polynomial_order",
            ParamValue::Integer(d.mls.polynomial_order as i64),
            "moving least squares polynomial order (0 or 1: local plane)",
        ),
    ];
    specs = with_ranges(specs, &RANGES);
    let mut icp = icp_specs("icp.");
    // The stitcher's default distance: views of a walk are centimetres apart.
    for s in &mut icp {
        if s.name == "icp.max_correspondence_distance" {
            s.default = ParamValue::Double(d.icp.max_correspondence_distance_m);
        }
    }
    specs.extend(icp);
    specs
}

fn invalid(name: &str, reason: impl Into<String>, value: impl Into<String>) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.into(),
    }
}

fn build(p: &Params) -> Result<Worker, ParamError> {
    match p.string("mode")? {
        "sequence" => build_sequence(p).map(Worker::Sequence),
        "rig" => build_rig(p).map(Worker::Rig),
        other => Err(invalid("mode", "must be sequence or rig", other)),
    }
}

fn build_rig(p: &Params) -> Result<Rig, ParamError> {
    let topics: Vec<String> = p.strings("rig.topics")?.to_vec();
    if topics.len() < 2 {
        return Err(invalid(
            "rig.topics",
            "must list at least two cloud topics",
            format!("{topics:?}"),
        ));
    }
    if let Some(t) = topics.iter().find(|t| t.trim().is_empty()) {
        return Err(invalid(
            "rig.topics",
            "a topic name is empty",
            format!("'{t}'"),
        ));
    }
    let tolerance = p.f64("rig.sync_tolerance_s")?;
    if !(tolerance.is_finite() && (0.0..=10.0).contains(&tolerance)) {
        return Err(invalid(
            "rig.sync_tolerance_s",
            "must be in [0, 10] s",
            tolerance.to_string(),
        ));
    }
    let world_frame = p
        .string("rig.world_frame")?
        .trim_start_matches('/')
        .to_string();
    if world_frame.is_empty() {
        return Err(invalid("rig.world_frame", "must not be empty", "''"));
    }
    let crop: [f64; 6] = match p.f64s("rig.crop")? {
        c if c.len() == 6 && c.iter().all(|v| !v.is_nan()) && c[0] < c[1] && c[2] < c[3] && c[4] < c[5] => {
            [c[0], c[1], c[2], c[3], c[4], c[5]]
        }
        c => {
            return Err(invalid(
                "rig.crop",
                "must be six numbers [x_min, x_max, y_min, y_max, z_min, z_max], each min below its max",
                format!("{c:?}"),
            ))
        }
    };
    let max_correction = match p.f64s("rig.max_correction")? {
        [m, deg] if m.is_finite() && deg.is_finite() && *m > 0.0 && *deg > 0.0 => (*m, *deg),
        c => {
            return Err(invalid(
                "rig.max_correction",
                "must be two numbers > 0 [m, degrees]",
                format!("{c:?}"),
            ))
        }
    };
    let model_min_z = p.f64("rig.model_min_z")?;
    if !model_min_z.is_finite() {
        return Err(invalid(
            "rig.model_min_z",
            "must be a finite height, m",
            model_min_z.to_string(),
        ));
    }
    let params = RigParams {
        streams: topics.len(),
        max_correction,
        model_min_z,
        tolerance_ns: (tolerance * 1e9).round() as i64,
        world_frame: world_frame.clone(),
        crop,
        icp: IcpParams::from_params(p, "icp.")?,
        voxel_leaf_m: p.f64("voxel_leaf")?,
        mls: MlsParams {
            search_radius_m: p.f64("mls.search_radius")?,
            polynomial_order: p.usize("mls.polynomial_order")?,
        },
    };
    let mut stitcher = RigStitcher::new(params).map_err(|e| invalid("icp", e.to_string(), ""))?;
    let file = p.string("rig.extrinsics_file")?;
    if !file.is_empty() {
        let extrinsics = Extrinsics::read(Path::new(file), &world_frame)
            .map_err(|e| invalid("rig.extrinsics_file", e, file))?;
        stitcher.set_extrinsics(&extrinsics);
    }
    Ok(Rig {
        stitcher,
        topics,
        log: livestock_perception::node::log::process_logger(),
    })
}

fn build_sequence(p: &Params) -> Result<Stitcher, ParamError> {
    let icp: IcpParams = IcpParams::from_params(p, "icp.")?;
    let params = SequenceParams {
        icp,
        views: p.usize("views")?,
        min_view_points: p.usize("min_view_points")?,
        voxel_leaf_m: p.f64("voxel_leaf")?,
        mls: MlsParams {
            search_radius_m: p.f64("mls.search_radius")?,
            polynomial_order: p.usize("mls.polynomial_order")?,
        },
        register_min_height_share: p.f64("register_min_height_share")?,
    };
    let stitcher = SequenceStitcher::new(params).map_err(|e| ParamError::Invalid {
        name: "icp".into(),
        reason: e.to_string(),
        value: String::new(),
    })?;
    Ok(Stitcher {
        stitcher,
        frame_id: String::new(),
        stamp_ns: 0,
    })
}

fn info() -> NodeInfo {
    NodeInfo {
        name: "icp_stitcher",
        summary: "partial views of one animal registered (ICP) into one model cloud, voxel grid and moving least squares",
        params: specs(),
        inputs: vec![Port {
            key: "input",
            topic: "clusters",
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_IN,
            description: "sequence mode: the segmenter's clusters (ground frame, uint32 label, animal = 0); rig mode reads rig.topics and /tf_static",
        }],
        outputs: vec![Port {
            key: "model",
            topic: "animal/model",
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_OUT,
            description: "the stitched model: sequence, frame of its first view, after `views` views or when the animal leaves; rig, rig.world_frame, once per set",
        }],
    }
}

fn main() -> ExitCode {
    node::main_multi(info(), build)
}
