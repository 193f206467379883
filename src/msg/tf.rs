//! `tf2_msgs` and the `geometry_msgs` transform types: the static transforms a camera
//! publishes for its own pose on `/tf_static`, as `static_transform_publisher` does.

use super::marker::{Quaternion, Vector3};
use super::{Header, RosMessage};
use nalgebra::{Isometry3, Quaternion as NaQuaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

/// `geometry_msgs/msg/Transform`: the pose of a child frame in its parent.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    pub translation: Vector3,
    pub rotation: Quaternion,
}

impl RosMessage for Transform {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Transform";
}

impl Transform {
    /// `parent_from_child` as a transform message.
    pub fn from_isometry(parent_from_child: &Isometry3<f64>) -> Transform {
        let t = parent_from_child.translation.vector;
        let q = parent_from_child.rotation.quaternion();
        Transform {
            translation: Vector3 {
                x: t.x,
                y: t.y,
                z: t.z,
            },
            rotation: Quaternion {
                x: q.i,
                y: q.j,
                z: q.k,
                w: q.w,
            },
        }
    }

    /// The transform as `parent_from_child`; `None` when a number is not finite or the
    /// quaternion is far from unit length (more than 1 % off: not a rotation).
    pub fn to_isometry(&self) -> Option<Isometry3<f64>> {
        let (t, r) = (self.translation, self.rotation);
        let all = [t.x, t.y, t.z, r.x, r.y, r.z, r.w];
        if !all.iter().all(|v| v.is_finite()) {
            return None;
        }
        let q = NaQuaternion::new(r.w, r.x, r.y, r.z);
        if (q.norm() - 1.0).abs() > 0.01 {
            return None;
        }
        Some(Isometry3::from_parts(
            Translation3::new(t.x, t.y, t.z),
            UnitQuaternion::from_quaternion(q),
        ))
    }
}

/// `geometry_msgs/msg/TransformStamped`: `header.frame_id` is the parent frame,
/// `child_frame_id` the child, `transform` the child's pose in the parent.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub transform: Transform,
}

impl RosMessage for TransformStamped {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/TransformStamped";
}

/// `tf2_msgs/msg/TFMessage`: what `/tf` and `/tf_static` carry.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename = "TFMessage")]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl RosMessage for TfMessage {
    const TYPE_NAME: &'static str = "tf2_msgs/msg/TFMessage";
}

/// The topic static transforms go on (absolute: not in a node's namespace).
pub const TF_STATIC_TOPIC: &str = "/tf_static";

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3 as V3;

    #[test]
    fn isometry_round_trips_and_bad_rotations_are_refused() {
        let iso = Isometry3::new(V3::new(1.0, -2.0, 0.5), V3::new(0.3, -0.2, 1.1));
        let back = Transform::from_isometry(&iso).to_isometry().expect("valid");
        assert!((back.translation.vector - iso.translation.vector).norm() < 1e-12);
        assert!(back.rotation.angle_to(&iso.rotation) < 1e-12);
        let mut bad = Transform::from_isometry(&iso);
        bad.rotation.w = 3.0;
        assert!(bad.to_isometry().is_none());
        bad.rotation.w = f64::NAN;
        assert!(bad.to_isometry().is_none());
    }

    #[test]
    fn tf_message_cdr_round_trips() {
        let msg = TfMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    stamp: super::super::Time { sec: 3, nanosec: 4 },
                    frame_id: "barn".into(),
                },
                child_frame_id: "left_optical_frame".into(),
                transform: Transform::from_isometry(&Isometry3::translation(1.0, 2.0, 3.0)),
            }],
        };
        let bytes = super::super::to_cdr(&msg).expect("encodes");
        let back: TfMessage = super::super::from_cdr(&bytes).expect("decodes");
        assert_eq!(back, msg);
    }
}
