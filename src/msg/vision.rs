//! `vision_msgs/msg/Detection3DArray` (ros-perception/vision_msgs 4.1, the ROS 2
//! branch) and the types it is built of: `Detection3D`, `ObjectHypothesisWithPose`,
//! `ObjectHypothesis`, `BoundingBox3D`, and `geometry_msgs/PoseWithCovariance`.
//!
//! Field for field the wire mirrors of the `.msg` files in
//! [`definitions`](super::definitions), checked against them by the mirror test.

use super::{Header, Pose, RosMessage, Vector3};
use serde::de::{self, SeqAccess, Visitor};
use serde::ser::SerializeTuple;
use serde::{Deserialize, Deserializer, Serialize, Serializer};
use std::fmt;

/// `float64[36]`: a row-major 6 x 6 covariance (x, y, z, rotation about x, y, z). Serde
/// has no derive for arrays this long, so it is written as the fixed-size tuple CDR
/// expects (no length).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Covariance(pub [f64; 36]);

impl Default for Covariance {
    fn default() -> Self {
        Covariance([0.0; 36])
    }
}

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

impl<'de> Deserialize<'de> for Covariance {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Covariance, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Covariance;
            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("36 float64 values")
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Covariance, A::Error> {
                let mut out = [0.0; 36];
                for (i, slot) in out.iter_mut().enumerate() {
                    *slot = seq
                        .next_element()?
                        .ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                Ok(Covariance(out))
            }
        }
        d.deserialize_tuple(36, V)
    }
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    pub pose: Pose,
    pub covariance: Covariance,
}

impl RosMessage for PoseWithCovariance {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/PoseWithCovariance";
}

/// `vision_msgs/msg/ObjectHypothesis`: a class id and its score in `[0, 1]`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesis {
    pub class_id: String,
    pub score: f64,
}

impl RosMessage for ObjectHypothesis {
    const TYPE_NAME: &'static str = "vision_msgs/msg/ObjectHypothesis";
}

/// `vision_msgs/msg/ObjectHypothesisWithPose`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ObjectHypothesisWithPose {
    pub hypothesis: ObjectHypothesis,
    pub pose: PoseWithCovariance,
}

impl RosMessage for ObjectHypothesisWithPose {
    const TYPE_NAME: &'static str = "vision_msgs/msg/ObjectHypothesisWithPose";
}

/// `vision_msgs/msg/BoundingBox3D`: centre pose and full size, metres.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct BoundingBox3D {
    pub center: Pose,
    pub size: Vector3,
}

impl RosMessage for BoundingBox3D {
    const TYPE_NAME: &'static str = "vision_msgs/msg/BoundingBox3D";
}

/// `vision_msgs/msg/Detection3D`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3D {
    pub header: Header,
    pub results: Vec<ObjectHypothesisWithPose>,
    pub bbox: BoundingBox3D,
    pub id: String,
}

impl RosMessage for Detection3D {
    const TYPE_NAME: &'static str = "vision_msgs/msg/Detection3D";
}

/// `vision_msgs/msg/Detection3DArray`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Detection3DArray {
    pub header: Header,
    pub detections: Vec<Detection3D>,
}

impl RosMessage for Detection3DArray {
    const TYPE_NAME: &'static str = "vision_msgs/msg/Detection3DArray";
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Point, Quaternion, Time};

    #[test]
    fn detections_round_trip_through_cdr() {
        let mut cov = Covariance::default();
        cov.0[35] = 2.5;
        let msg = Detection3DArray {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: "ground".into(),
            },
            detections: vec![Detection3D {
                header: Header::default(),
                results: vec![ObjectHypothesisWithPose {
                    hypothesis: ObjectHypothesis {
                        class_id: "cattle".into(),
                        score: 0.8,
                    },
                    pose: PoseWithCovariance {
                        pose: Pose {
                            position: Point {
                                x: 1.0,
                                y: 2.0,
                                z: 0.7,
                            },
                            orientation: Quaternion::default(),
                        },
                        covariance: cov,
                    },
                }],
                bbox: BoundingBox3D::default(),
                id: "0".into(),
            }],
        };
        let bytes = crate::msg::to_cdr(&msg).expect("encodes");
        let back: Detection3DArray = crate::msg::from_cdr(&bytes).expect("decodes");
        assert_eq!(back, msg);
    }
}
