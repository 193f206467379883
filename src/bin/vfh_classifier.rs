//! `vfh_classifier`: of the segmenter's clusters, passes on exactly the animal.
//!
//! Subscribes `clusters` (the segmenter's output: PointCloud2 in the ground frame with a
//! `uint32` field `label`); publishes `animal/points` (the accepted cluster's points,
//! every field but `label`, same header) and `animal/detections`
//! (vision_msgs/msg/Detection3DArray: for the accepted cluster one Detection3D, class id
//! the species, score the classifier's confidence, the axis-aligned 3-D box in the ground
//! frame). The accepted cluster comes with its pieces: the other clusters near it and
//! inside its footprint (`pieces.*`; the strips a crush's rails leave, see
//! `livestock_perception::segment::pieces`). Rejected clusters are dropped; a frame with
//! no animal publishes no cloud and an empty detections array. Offline: `vfh_classifier --input clusters.mcap --output
//! animal.mcap`. See `livestock_perception::classify` for the method and the library.

use livestock_perception::classify::classifier::param_specs;
use livestock_perception::classify::{Classifier, ClassifierParams, ClassifyError, Decision};
use livestock_perception::cloud::Cloud;
use livestock_perception::msg::{
    BoundingBox3D, Detection3D, Detection3DArray, Header, ObjectHypothesis,
    ObjectHypothesisWithPose, Point, PointCloud2, Pose, PoseWithCovariance, Quaternion, RosMessage,
    Time, Vector3,
};
use livestock_perception::node::{self, qos, NodeInfo, Outbox, Port, Processor};
use livestock_perception::params::{ParamError, Params};
use livestock_perception::segment::{labelled_with_pieces, pieces, PieceParams};
use std::process::ExitCode;

struct VfhClassifier {
    classifier: Classifier,
    pieces: PieceParams,
}

/// The detection of an accepted cluster of `points`.
fn detection(header: &Header, d: &Decision, points: &[[f32; 3]]) -> Detection3D {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for a in 0..3 {
            lo[a] = lo[a].min(f64::from(p[a]));
            hi[a] = hi[a].max(f64::from(p[a]));
        }
    }
    let centre = Point {
        x: 0.5 * (lo[0] + hi[0]),
        y: 0.5 * (lo[1] + hi[1]),
        z: 0.5 * (lo[2] + hi[2]),
    };
    let pose = Pose {
        position: centre,
        orientation: Quaternion::default(),
    };
    Detection3D {
        header: header.clone(),
        results: vec![ObjectHypothesisWithPose {
            hypothesis: ObjectHypothesis {
                class_id: d.species.clone().unwrap_or_default(),
                score: d.confidence,
            },
            pose: PoseWithCovariance {
                pose,
                ..PoseWithCovariance::default()
            },
        }],
        bbox: BoundingBox3D {
            center: pose,
            size: Vector3 {
                x: hi[0] - lo[0],
                y: hi[1] - lo[1],
                z: hi[2] - lo[2],
            },
        },
        id: String::new(),
    }
}

impl Processor for VfhClassifier {
    fn process(&mut self, cloud: Cloud, out: &mut Outbox) -> Result<(), String> {
        let decisions = self
            .classifier
            .classify_with_pieces(&cloud, self.classifier.viewpoint(), &self.pieces)
            .map_err(|e| e.to_string())?;
        let header = Header {
            stamp: Time::from_ns(cloud.stamp_ns),
            frame_id: cloud.frame_id.clone(),
        };
        let mut detections = Detection3DArray {
            header: header.clone(),
            detections: Vec::new(),
        };
        if let Some(d) = decisions.iter().find(|d| d.accepted) {
            let indices = labelled_with_pieces(&cloud, d.label, &self.pieces)?;
            let mut animal = cloud.select(&indices);
            animal.remove_field("label");
            detections
                .detections
                .push(detection(&header, d, animal.points()));
            out.cloud("points", &animal).map_err(|e| e.to_string())?;
        }
        out.message("detections", cloud.stamp_ns, &detections)
            .map_err(|e| e.to_string())
    }
}

fn build(p: &Params) -> Result<VfhClassifier, ParamError> {
    let params = ClassifierParams::from_params(p)?;
    let classifier = Classifier::new(params).map_err(|e| {
        let (name, what) = match e {
            ClassifyError::Model { .. } => ("model_file", "an animal model"),
            _ => ("library_file", "a VFH library"),
        };
        ParamError::Invalid {
            name: name.into(),
            reason: format!("must name a readable {what} ({e})"),
            value: p.string(name).unwrap_or_default().to_string(),
        }
    })?;
    Ok(VfhClassifier {
        classifier,
        pieces: PieceParams::from_params(p)?,
    })
}

fn info() -> NodeInfo {
    NodeInfo {
        name: "vfh_classifier",
        summary: "picks the animal among the clusters: VFH signatures (PCL's VFHSignature308) matched against a model library",
        params: param_specs().into_iter().chain(pieces::param_specs()).collect(),
        inputs: vec![Port {
            key: "input",
            topic: "clusters",
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_IN,
            description: "the segmenter's clusters, ground frame, uint32 label",
        }],
        outputs: vec![
            Port {
                key: "points",
                topic: "animal/points",
                type_name: PointCloud2::TYPE_NAME,
                qos: qos::CLOUD_OUT,
                description: "the accepted cluster (the animal) with its pieces, ground frame",
            },
            Port {
                key: "detections",
                topic: "animal/detections",
                type_name: Detection3DArray::TYPE_NAME,
                qos: qos::MEASUREMENT,
                description: "the animal's species, confidence and 3-D box (empty: no animal in the frame)",
            },
        ],
    }
}

fn main() -> ExitCode {
    node::main_processor(info(), build)
}
