//! A message of any type the project knows, chosen at run time by type name: what the
//! recorder, the player and `topic echo` handle.

use super::{
    from_cdr, shape, to_cdr, yaml, BodySize, CdrError, Detection3DArray, Marker, MarkerArray,
    ModelCoefficients, PointCloud2, RosMessage, TfMessage,
};

/// One decoded message of a known type.
#[derive(Debug, Clone, PartialEq)]
pub enum AnyMessage {
    PointCloud2(PointCloud2),
    BodySize(BodySize),
    ModelCoefficients(ModelCoefficients),
    MarkerArray(MarkerArray),
    Marker(Box<Marker>),
    ShapeMesh(shape::Mesh),
    Detection3DArray(Detection3DArray),
    TfMessage(TfMessage),
}

/// The type names [`AnyMessage`] can hold.
pub const KNOWN_TYPES: &[&str] = &[
    PointCloud2::TYPE_NAME,
    BodySize::TYPE_NAME,
    ModelCoefficients::TYPE_NAME,
    MarkerArray::TYPE_NAME,
    Marker::TYPE_NAME,
    shape::Mesh::TYPE_NAME,
    Detection3DArray::TYPE_NAME,
    TfMessage::TYPE_NAME,
];

/// `pkg/Type` or `pkg/msg/Type` as `pkg/msg/Type`.
pub fn canonical(type_name: &str) -> String {
    super::schema::full_name(type_name, "")
}

/// True when [`AnyMessage`] can hold `type_name`.
pub fn is_known(type_name: &str) -> bool {
    KNOWN_TYPES.contains(&canonical(type_name).as_str())
}

impl AnyMessage {
    /// Decodes a CDR payload of the named type; `None` for a type not known here.
    pub fn from_cdr(type_name: &str, payload: &[u8]) -> Option<Result<AnyMessage, CdrError>> {
        Some(match canonical(type_name).as_str() {
            PointCloud2::TYPE_NAME => from_cdr(payload).map(AnyMessage::PointCloud2),
            BodySize::TYPE_NAME => from_cdr(payload).map(AnyMessage::BodySize),
            ModelCoefficients::TYPE_NAME => from_cdr(payload).map(AnyMessage::ModelCoefficients),
            MarkerArray::TYPE_NAME => from_cdr(payload).map(AnyMessage::MarkerArray),
            Marker::TYPE_NAME => from_cdr(payload).map(|m| AnyMessage::Marker(Box::new(m))),
            shape::Mesh::TYPE_NAME => from_cdr(payload).map(AnyMessage::ShapeMesh),
            Detection3DArray::TYPE_NAME => from_cdr(payload).map(AnyMessage::Detection3DArray),
            TfMessage::TYPE_NAME => from_cdr(payload).map(AnyMessage::TfMessage),
            _ => return None,
        })
    }

    pub fn type_name(&self) -> &'static str {
        match self {
            AnyMessage::PointCloud2(_) => PointCloud2::TYPE_NAME,
            AnyMessage::BodySize(_) => BodySize::TYPE_NAME,
            AnyMessage::ModelCoefficients(_) => ModelCoefficients::TYPE_NAME,
            AnyMessage::MarkerArray(_) => MarkerArray::TYPE_NAME,
            AnyMessage::Marker(_) => Marker::TYPE_NAME,
            AnyMessage::ShapeMesh(_) => shape::Mesh::TYPE_NAME,
            AnyMessage::Detection3DArray(_) => Detection3DArray::TYPE_NAME,
            AnyMessage::TfMessage(_) => TfMessage::TYPE_NAME,
        }
    }

    pub fn to_cdr(&self) -> Result<Vec<u8>, CdrError> {
        match self {
            AnyMessage::PointCloud2(m) => to_cdr(m),
            AnyMessage::BodySize(m) => to_cdr(m),
            AnyMessage::ModelCoefficients(m) => to_cdr(m),
            AnyMessage::MarkerArray(m) => to_cdr(m),
            AnyMessage::Marker(m) => to_cdr(m.as_ref()),
            AnyMessage::ShapeMesh(m) => to_cdr(m),
            AnyMessage::Detection3DArray(m) => to_cdr(m),
            AnyMessage::TfMessage(m) => to_cdr(m),
        }
    }

    /// As `ros2 topic echo` prints it (a PointCloud2 as a summary).
    pub fn to_yaml(&self) -> String {
        match self {
            AnyMessage::PointCloud2(m) => yaml::point_cloud2_summary(m),
            AnyMessage::BodySize(m) => yaml::body_size(m),
            AnyMessage::ModelCoefficients(m) => yaml::model_coefficients(m),
            AnyMessage::MarkerArray(m) => yaml::marker_array(m),
            AnyMessage::Marker(m) => yaml::marker(m),
            AnyMessage::ShapeMesh(m) => yaml::shape_mesh_summary(m),
            AnyMessage::Detection3DArray(m) => yaml::detection3d_array(m),
            AnyMessage::TfMessage(m) => yaml::tf_message(m),
        }
    }

    /// Header stamp in nanoseconds.
    pub fn stamp_ns(&self) -> i64 {
        match self {
            AnyMessage::PointCloud2(m) => m.header.stamp.to_ns(),
            AnyMessage::BodySize(m) => m.header.stamp.to_ns(),
            AnyMessage::ModelCoefficients(m) => m.header.stamp.to_ns(),
            // A MarkerArray has no header of its own: its newest marker's stamp.
            AnyMessage::MarkerArray(m) => m
                .markers
                .iter()
                .map(|k| k.header.stamp.to_ns())
                .max()
                .unwrap_or(0),
            AnyMessage::Marker(m) => m.header.stamp.to_ns(),
            // A shape_msgs/Mesh has no header.
            AnyMessage::ShapeMesh(_) => 0,
            AnyMessage::Detection3DArray(m) => m.header.stamp.to_ns(),
            // A TFMessage has no header of its own: its newest transform's stamp.
            AnyMessage::TfMessage(m) => m
                .transforms
                .iter()
                .map(|t| t.header.stamp.to_ns())
                .max()
                .unwrap_or(0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_each_known_type() {
        let msgs = [
            AnyMessage::PointCloud2(PointCloud2::default()),
            AnyMessage::BodySize(BodySize::default()),
            AnyMessage::ModelCoefficients(ModelCoefficients {
                values: vec![0.0, 0.0, 1.0, 0.5],
                ..ModelCoefficients::default()
            }),
            AnyMessage::MarkerArray(MarkerArray {
                markers: vec![super::super::Marker::default()],
            }),
            AnyMessage::Marker(Box::default()),
            AnyMessage::ShapeMesh(shape::Mesh {
                triangles: vec![shape::MeshTriangle {
                    vertex_indices: [0, 1, 2],
                }],
                vertices: vec![super::super::Point::default(); 3],
            }),
            AnyMessage::Detection3DArray(Detection3DArray {
                detections: vec![super::super::Detection3D {
                    id: "1".into(),
                    ..Default::default()
                }],
                ..Detection3DArray::default()
            }),
            AnyMessage::TfMessage(TfMessage {
                transforms: vec![super::super::TransformStamped {
                    child_frame_id: "camera".into(),
                    ..Default::default()
                }],
            }),
        ];
        for m in msgs {
            let bytes = m.to_cdr().expect("encodes");
            let back = AnyMessage::from_cdr(m.type_name(), &bytes)
                .expect("known")
                .expect("decodes");
            assert_eq!(back.to_cdr().expect("encodes"), bytes);
        }
        assert!(AnyMessage::from_cdr("std_msgs/msg/String", &[0, 1, 0, 0]).is_none());
        assert!(is_known("sensor_msgs/PointCloud2"));
    }
}
