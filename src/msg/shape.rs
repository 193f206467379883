//! `shape_msgs` wire types: a triangle mesh as code consumes it ([`Mesh`]).

use super::marker::Point;
use super::RosMessage;
use serde::{Deserialize, Serialize};

/// `shape_msgs/msg/MeshTriangle`: three indices into [`Mesh::vertices`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MeshTriangle {
    pub vertex_indices: [u32; 3],
}

impl RosMessage for MeshTriangle {
    const TYPE_NAME: &'static str = "shape_msgs/msg/MeshTriangle";
}

/// `shape_msgs/msg/Mesh`: triangles over a vertex list (no header: the frame is the
/// publisher's convention; ours is the input cloud's).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Mesh {
    pub triangles: Vec<MeshTriangle>,
    pub vertices: Vec<Point>,
}

impl RosMessage for Mesh {
    const TYPE_NAME: &'static str = "shape_msgs/msg/Mesh";
}
