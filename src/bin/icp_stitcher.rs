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
//! Rig mode (N camera topics paired by stamp, extrinsics from /tf_static) exists in the
//! library (`ApproximateSync`, `stitch_rig`) but not in this node yet: the node runtime
//! has one input per node. `mode:=rig` is refused at start-up with that reason.

use livestock_perception::cloud::Cloud;
use livestock_perception::msg::{PointCloud2, RosMessage};
use livestock_perception::node::{self, qos, NodeInfo, Outbox, Port, Processor};
use livestock_perception::params::{
    double_range, int_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
use livestock_perception::register::stitch::{SequenceParams, SequenceStitcher, ViewOutcome};
use livestock_perception::register::{param_specs as icp_specs, IcpParams, MlsParams};
use std::process::ExitCode;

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

impl Processor for Stitcher {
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

const RANGES: [(&str, ParamRange); 5] = [
    ("views", int_range(1, 100_000)),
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
            "sequence (views of a walk from one camera); rig is not yet supported by this node",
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

fn build(p: &Params) -> Result<Stitcher, ParamError> {
    let mode = p.string("mode")?;
    if mode != "sequence" {
        return Err(ParamError::Invalid {
            name: "mode".into(),
            reason: "must be sequence (rig mode needs several inputs, which this node does not take yet)".into(),
            value: mode.into(),
        });
    }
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
            description: "the segmenter's clusters (ground frame, uint32 label, animal = 0)",
        }],
        outputs: vec![Port {
            key: "model",
            topic: "animal/model",
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_OUT,
            description: "the stitched animal model (frame of its first view), after `views` views or when the animal leaves",
        }],
    }
}

fn main() -> ExitCode {
    node::main_processor(info(), build)
}
