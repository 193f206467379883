//! The `.msg` text of every message type the project sends or stores.
//!
//! Bags embed these (with their dependencies) as `ros2msg` schemas, so any reader can
//! decode a bag without a ROS install. Standard types carry the field lines of their ROS 2
//! definitions (constants included, comments shortened); our own types are read from
//! `msg/` at the repository root, the files colcon builds.

/// `builtin_interfaces/msg/Time`.
pub const TIME: &str = "\
# This message communicates ROS Time defined here:
# https://design.ros2.org/articles/clock_and_time.html

# The seconds component, valid over all int32 values.
int32 sec

# The nanoseconds component, valid in the range [0, 1e9), to be added to the seconds component.
# e.g.
# The time -1.7 seconds is represented as {sec: -2, nanosec: 3e8}
# The time 1.7 seconds is represented as {sec: 1, nanosec: 7e8}
uint32 nanosec
";

/// `std_msgs/msg/Header`.
pub const HEADER: &str = "\
# Standard metadata for higher-level stamped data types.
# This is generally used to communicate timestamped data
# in a particular coordinate frame.

# Two-integer timestamp that is expressed as seconds and nanoseconds.
builtin_interfaces/Time stamp

# Transform frame with which this data is associated.
string frame_id
";

/// `sensor_msgs/msg/PointField`.
pub const POINT_FIELD: &str = "\
# This message holds the description of one point entry in the
# PointCloud2 message format.
uint8 INT8    = 1
uint8 UINT8   = 2
uint8 INT16   = 3
uint8 UINT16  = 4
uint8 INT32   = 5
uint8 UINT32  = 6
uint8 FLOAT32 = 7
uint8 FLOAT64 = 8

# Common PointField names are x, y, z, intensity, rgb, rgba
string name      # Name of field
uint32 offset    # Offset from start of point struct
uint8  datatype  # Datatype enumeration, see above
uint32 count     # How many elements in the field
";

/// `sensor_msgs/msg/PointCloud2`.
pub const POINT_CLOUD2: &str = "\
# This message holds a collection of N-dimensional points, which may
# contain additional information such as normals, intensity, etc. The
# point data is stored as a binary blob, its layout described by the
# contents of the \"fields\" array.
#
# The point cloud data may be organized 2d (image-like) or 1d (unordered).
# Point clouds organized as 2d images may be produced by camera depth sensors
# such as stereo or time-of-flight.

# Time of sensor data acquisition, and the coordinate frame ID (for 3d points).
std_msgs/Header header

# 2D structure of the point cloud. If the cloud is unordered, height is
# 1 and width is the length of the point cloud.
uint32 height
uint32 width

# Describes the channels and their layout in the binary data blob.
PointField[] fields

bool    is_bigendian # Is this data bigendian?
uint32  point_step   # Length of a point in bytes
uint32  row_step     # Length of a row in bytes
uint8[] data         # Actual point data, size is (row_step*height)

bool is_dense        # True if there are no invalid points
";

/// `pcl_msgs/msg/ModelCoefficients` (what pcl_ros publishes for a fitted plane).
pub const MODEL_COEFFICIENTS: &str = "\
std_msgs/Header header
float32[] values
";

/// `builtin_interfaces/msg/Duration`.
pub const DURATION: &str = "\
# A span of time: seconds (any int32) plus nanoseconds in [0, 1e9).
int32 sec
uint32 nanosec
";

/// `geometry_msgs/msg/Point`.
pub const POINT: &str = "\
# A position in free space.
float64 x
float64 y
float64 z
";

/// `geometry_msgs/msg/Quaternion` (with its default values: the identity).
pub const QUATERNION: &str = "\
# An orientation in free space as a quaternion.

float64 x 0
float64 y 0
float64 z 0
float64 w 1
";

/// `geometry_msgs/msg/Pose`.
pub const POSE: &str = "\
# A pose in free space: a position and an orientation.

Point position
Quaternion orientation
";

/// `geometry_msgs/msg/Vector3`.
pub const VECTOR3: &str = "\
# A vector in free space (anchored at the origin; only rotations apply to it).

float64 x
float64 y
float64 z
";

/// `std_msgs/msg/ColorRGBA`.
pub const COLOR_RGBA: &str = "\
float32 r
float32 g
float32 b
float32 a
";

/// `sensor_msgs/msg/CompressedImage`.
pub const COMPRESSED_IMAGE: &str = "\
# A compressed image.

std_msgs/Header header # acquisition time; frame of the camera's optical centre

string format                # how data is compressed (e.g. \"bgr8; jpeg compressed bgr8\")

uint8[] data                 # compressed image buffer
";

/// `visualization_msgs/msg/UVCoordinate`.
pub const UV_COORDINATE: &str = "\
# A pixel's place in a 2D texture as ratios of its width and height, in [0, 1].
float32 u
float32 v
";

/// `visualization_msgs/msg/MeshFile`.
pub const MESH_FILE: &str = "\
# A mesh file sent in the message.

# The file name (for debugging, and its extension selects the parser).
string filename

# The file's raw bytes.
uint8[] data
";

/// `visualization_msgs/msg/Marker` (ROS 2 Jazzy).
pub const MARKER: &str = "\
# A shape for RViz or Foxglove to draw.

int32 ARROW=0
int32 CUBE=1
int32 SPHERE=2
int32 CYLINDER=3
int32 LINE_STRIP=4
int32 LINE_LIST=5
int32 CUBE_LIST=6
int32 SPHERE_LIST=7
int32 POINTS=8
int32 TEXT_VIEW_FACING=9
int32 MESH_RESOURCE=10
int32 TRIANGLE_LIST=11
int32 ARROW_STRIP=12

int32 ADD=0
int32 MODIFY=0
int32 DELETE=2
int32 DELETEALL=3

# Timestamp and frame.
std_msgs/Header header
# Namespace; with id, the marker's unique name.
string ns
# Object id within the namespace.
int32 id
# Type of object (the constants above).
int32 type
# 0 add/modify, 2 delete (ns and id), 3 delete all (of ns if given).
int32 action
# Pose in header.frame_id.
geometry_msgs/Pose pose
# Scale; 1,1,1 is the default size (usually 1 m).
geometry_msgs/Vector3 scale
# Colour, channels in [0, 1].
std_msgs/ColorRGBA color
# How long the object lasts before it is deleted; 0 is forever.
builtin_interfaces/Duration lifetime
# Retransform into its frame every timestep.
bool frame_locked

# For the types that use them (POINTS, LINE_STRIP, ARROW_STRIP, ...).
geometry_msgs/Point[] points
# Empty, or one colour per point.
std_msgs/ColorRGBA[] colors

# Texture: a resource URI, or \"embedded://name\" for the image in texture.
string texture_resource
sensor_msgs/CompressedImage texture
# Each vertex's place in the texture, in [0, 1].
UVCoordinate[] uv_coordinates

# Text markers only.
string text

# MESH_RESOURCE markers only: a resource URI, or \"embedded://name\" for mesh_file.
string mesh_resource
MeshFile mesh_file
bool mesh_use_embedded_materials
";

/// `visualization_msgs/msg/MarkerArray`.
pub const MARKER_ARRAY: &str = "\
Marker[] markers
";

/// `geometry_msgs/msg/PoseWithCovariance`.
pub const POSE_WITH_COVARIANCE: &str = "\
# This represents a pose in free space with uncertainty.

Pose pose

# Row-major representation of the 6x6 covariance matrix
# The orientation parameters use a fixed-axis representation.
# In order, the parameters are:
# (x, y, z, rotation about X axis, rotation about Y axis, rotation about Z axis)
float64[36] covariance
";

/// `vision_msgs/msg/ObjectHypothesis` (vision_msgs 4.1).
pub const OBJECT_HYPOTHESIS: &str = "\
# An object hypothesis that contains no pose information.

# The unique ID of the object class.
string class_id

# The probability or confidence value of the detected object, in [0-1] by convention.
float64 score
";

/// `vision_msgs/msg/ObjectHypothesisWithPose` (vision_msgs 4.1).
pub const OBJECT_HYPOTHESIS_WITH_POSE: &str = "\
# An object hypothesis that contains pose information.

# The object hypothesis (ID and score).
ObjectHypothesis hypothesis

# The 6D pose of the object hypothesis (of a fixed reference point on the object);
# frame information is in parent messages.
geometry_msgs/PoseWithCovariance pose
";

/// `vision_msgs/msg/BoundingBox3D` (vision_msgs 4.1).
pub const BOUNDING_BOX3D: &str = "\
# A 3D bounding box that can be positioned and rotated about its center (6 DOF).
# Dimensions of this box are in meters.

# The 3D position and orientation of the bounding box center
geometry_msgs/Pose center

# The total size of the bounding box, in meters, surrounding the object's center pose.
geometry_msgs/Vector3 size
";

/// `vision_msgs/msg/Detection3D` (vision_msgs 4.1).
pub const DETECTION3D: &str = "\
# Defines a 3D detection result.

std_msgs/Header header

# Class probabilities; the scores for any ids not listed are assumed to be 0.
ObjectHypothesisWithPose[] results

# 3D bounding box surrounding the object.
BoundingBox3D bbox

# ID used for consistency across multiple detection messages. May be empty.
string id
";

/// `vision_msgs/msg/Detection3DArray` (vision_msgs 4.1).
pub const DETECTION3D_ARRAY: &str = "\
# A list of 3D detections, for a multi-object 3D detector.

std_msgs/Header header

# A list of the detected proposals.
Detection3D[] detections
";

/// `shape_msgs/msg/MeshTriangle`.
pub const MESH_TRIANGLE: &str = "\
# Definition of a triangle's vertices.

uint32[3] vertex_indices
";

/// `shape_msgs/msg/Mesh`.
pub const SHAPE_MESH: &str = "\
# Definition of a mesh.

# List of triangles; the index values refer to positions in vertices[].
MeshTriangle[] triangles

# The actual vertices that make up the mesh.
geometry_msgs/Point[] vertices
";

/// `geometry_msgs/msg/Transform`.
pub const TRANSFORM: &str = "\
# This represents the transform between two coordinate frames in free space.

Vector3 translation
Quaternion rotation
";

/// `geometry_msgs/msg/TransformStamped`.
pub const TRANSFORM_STAMPED: &str = "\
# This expresses a transform from coordinate frame header.frame_id
# to the coordinate frame child_frame_id at the time of header.stamp

# The frame id in the header is used as the reference frame of this transform.
std_msgs/Header header

# The frame id of the child frame to which this transform points.
string child_frame_id

# Translation and rotation in 3-dimensions of child_frame_id from header.frame_id.
Transform transform
";

/// `tf2_msgs/msg/TFMessage`.
pub const TF_MESSAGE: &str = "\
geometry_msgs/TransformStamped[] transforms
";

/// `livestock_perception/msg/BodySize`, from `msg/BodySize.msg`.
pub const BODY_SIZE: &str = include_str!("../../msg/BodySize.msg");

/// Every known definition, by full type name (`pkg/msg/Type`).
pub const ALL: &[(&str, &str)] = &[
    ("builtin_interfaces/msg/Time", TIME),
    ("std_msgs/msg/Header", HEADER),
    ("sensor_msgs/msg/PointField", POINT_FIELD),
    ("sensor_msgs/msg/PointCloud2", POINT_CLOUD2),
    ("pcl_msgs/msg/ModelCoefficients", MODEL_COEFFICIENTS),
    ("livestock_perception/msg/BodySize", BODY_SIZE),
    ("builtin_interfaces/msg/Duration", DURATION),
    ("geometry_msgs/msg/Point", POINT),
    ("geometry_msgs/msg/Quaternion", QUATERNION),
    ("geometry_msgs/msg/Pose", POSE),
    ("geometry_msgs/msg/Vector3", VECTOR3),
    ("std_msgs/msg/ColorRGBA", COLOR_RGBA),
    ("sensor_msgs/msg/CompressedImage", COMPRESSED_IMAGE),
    ("visualization_msgs/msg/UVCoordinate", UV_COORDINATE),
    ("visualization_msgs/msg/MeshFile", MESH_FILE),
    ("visualization_msgs/msg/Marker", MARKER),
    ("visualization_msgs/msg/MarkerArray", MARKER_ARRAY),
    ("geometry_msgs/msg/PoseWithCovariance", POSE_WITH_COVARIANCE),
    ("vision_msgs/msg/ObjectHypothesis", OBJECT_HYPOTHESIS),
    (
        "vision_msgs/msg/ObjectHypothesisWithPose",
        OBJECT_HYPOTHESIS_WITH_POSE,
    ),
    ("vision_msgs/msg/BoundingBox3D", BOUNDING_BOX3D),
    ("vision_msgs/msg/Detection3D", DETECTION3D),
    ("vision_msgs/msg/Detection3DArray", DETECTION3D_ARRAY),
    ("shape_msgs/msg/MeshTriangle", MESH_TRIANGLE),
    ("shape_msgs/msg/Mesh", SHAPE_MESH),
    ("geometry_msgs/msg/Transform", TRANSFORM),
    ("geometry_msgs/msg/TransformStamped", TRANSFORM_STAMPED),
    ("tf2_msgs/msg/TFMessage", TF_MESSAGE),
];
