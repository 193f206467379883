//! `visualization_msgs/msg/Marker` and `MarkerArray` (ROS 2 Jazzy), with the types they
//! are built of: `geometry_msgs` `Point`, `Quaternion`, `Pose`, `Vector3`; `std_msgs`
//! `ColorRGBA`; `builtin_interfaces` `Duration`; `sensor_msgs` `CompressedImage`;
//! `visualization_msgs` `UVCoordinate` and `MeshFile`.
//!
//! Field for field the wire mirrors of the `.msg` files in
//! [`definitions`](super::definitions), checked against them recursively by the mirror
//! test and byte for byte by a golden-bytes test. RViz and Foxglove draw these.

use super::{Header, RosMessage};
use serde::{Deserialize, Serialize};

/// `builtin_interfaces/msg/Duration`: a signed span of time, seconds plus nanoseconds
/// in `[0, 1e9)`.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Duration {
    pub sec: i32,
    pub nanosec: u32,
}

impl Duration {
    /// From seconds (rounded to the nanosecond; negative spans round towards minus
    /// infinity like [`super::Time::from_ns`]; saturates outside the i32 range, NaN is 0).
    pub fn from_secs_f64(s: f64) -> Duration {
        let t = super::Time::from_ns(if s.is_nan() {
            0
        } else {
            (s * 1e9).round() as i64
        });
        Duration {
            sec: t.sec,
            nanosec: t.nanosec,
        }
    }
}

impl RosMessage for Duration {
    const TYPE_NAME: &'static str = "builtin_interfaces/msg/Duration";
}

/// `geometry_msgs/msg/Point`, metres.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Point {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl From<[f64; 3]> for Point {
    fn from(p: [f64; 3]) -> Point {
        Point {
            x: p[0],
            y: p[1],
            z: p[2],
        }
    }
}

impl RosMessage for Point {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Point";
}

/// `geometry_msgs/msg/Quaternion`. The default is the identity (`w` = 1), as the
/// `.msg` default values say.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

impl RosMessage for Quaternion {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Quaternion";
}

/// `geometry_msgs/msg/Pose`: a position and an orientation.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Point,
    pub orientation: Quaternion,
}

impl RosMessage for Pose {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Pose";
}

/// `geometry_msgs/msg/Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl RosMessage for Vector3 {
    const TYPE_NAME: &'static str = "geometry_msgs/msg/Vector3";
}

/// `std_msgs/msg/ColorRGBA`, each channel in `[0, 1]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[allow(clippy::upper_case_acronyms)]
pub struct ColorRGBA {
    pub r: f32,
    pub g: f32,
    pub b: f32,
    pub a: f32,
}

impl ColorRGBA {
    pub const fn new(r: f32, g: f32, b: f32, a: f32) -> ColorRGBA {
        ColorRGBA { r, g, b, a }
    }
}

impl RosMessage for ColorRGBA {
    const TYPE_NAME: &'static str = "std_msgs/msg/ColorRGBA";
}

/// `sensor_msgs/msg/CompressedImage` (a marker's texture).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CompressedImage {
    pub header: Header,
    pub format: String,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl RosMessage for CompressedImage {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/CompressedImage";
}

/// `visualization_msgs/msg/UVCoordinate`: a vertex's place in a texture, `[0, 1]`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[allow(clippy::upper_case_acronyms)]
pub struct UVCoordinate {
    pub u: f32,
    pub v: f32,
}

impl RosMessage for UVCoordinate {
    const TYPE_NAME: &'static str = "visualization_msgs/msg/UVCoordinate";
}

/// `visualization_msgs/msg/MeshFile`: a mesh file's bytes sent in the message.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct MeshFile {
    pub filename: String,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
}

impl RosMessage for MeshFile {
    const TYPE_NAME: &'static str = "visualization_msgs/msg/MeshFile";
}

/// `visualization_msgs/msg/Marker`: one shape for RViz or Foxglove. `(ns, id)` names
/// it, so a later marker with the same pair replaces it.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Marker {
    pub header: Header,
    pub ns: String,
    pub id: i32,
    /// One of the shape constants ([`Marker::SPHERE_LIST`], ...).
    #[serde(rename = "type")]
    pub type_: i32,
    /// [`Marker::ADD`], [`Marker::DELETE`] or [`Marker::DELETEALL`].
    pub action: i32,
    pub pose: Pose,
    pub scale: Vector3,
    pub color: ColorRGBA,
    /// Zero: forever.
    pub lifetime: Duration,
    pub frame_locked: bool,
    pub points: Vec<Point>,
    /// Empty, or one per point.
    pub colors: Vec<ColorRGBA>,
    pub texture_resource: String,
    pub texture: CompressedImage,
    pub uv_coordinates: Vec<UVCoordinate>,
    pub text: String,
    pub mesh_resource: String,
    pub mesh_file: MeshFile,
    pub mesh_use_embedded_materials: bool,
}

impl Marker {
    pub const ARROW: i32 = 0;
    pub const CUBE: i32 = 1;
    pub const SPHERE: i32 = 2;
    pub const CYLINDER: i32 = 3;
    pub const LINE_STRIP: i32 = 4;
    pub const LINE_LIST: i32 = 5;
    pub const CUBE_LIST: i32 = 6;
    pub const SPHERE_LIST: i32 = 7;
    pub const POINTS: i32 = 8;
    pub const TEXT_VIEW_FACING: i32 = 9;
    pub const MESH_RESOURCE: i32 = 10;
    pub const TRIANGLE_LIST: i32 = 11;
    pub const ARROW_STRIP: i32 = 12;

    pub const ADD: i32 = 0;
    pub const MODIFY: i32 = 0;
    pub const DELETE: i32 = 2;
    pub const DELETEALL: i32 = 3;
}

impl RosMessage for Marker {
    const TYPE_NAME: &'static str = "visualization_msgs/msg/Marker";
}

/// `visualization_msgs/msg/MarkerArray`: markers applied in order.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct MarkerArray {
    pub markers: Vec<Marker>,
}

impl RosMessage for MarkerArray {
    const TYPE_NAME: &'static str = "visualization_msgs/msg/MarkerArray";
}
