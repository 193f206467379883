//! ROS 2 wire types, their CDR encoding and their `.msg` definitions.
//!
//! Each struct mirrors its ROS message field for field, in `.msg` order, so that serde
//! with [`cdr_encoding`] produces the exact bytes an rclcpp or rclpy peer sends. Constants
//! in a `.msg` are not on the wire and have no field here. A test checks every mirror
//! against its definition.
//!
//! [`Marker`] and [`MarkerArray`] (with the geometry types they use) are in [`marker`].
//!
//! [`PointCloud2`] is the wire struct; the working type is [`crate::cloud::Cloud`], and
//! [`point_cloud2`] converts between them (also straight from and to CDR bytes, which
//! skips one copy of the point data).

pub mod any;
pub mod definitions;
pub mod marker;
pub mod point_cloud2;
pub mod schema;
pub mod shape;
pub mod tf;
pub mod vision;
pub mod yaml;

#[cfg(test)]
mod mirror_tests;

use serde::{de::DeserializeOwned, Deserialize, Serialize};
use thiserror::Error;

pub use marker::{
    ColorRGBA, CompressedImage, Duration, Marker, MarkerArray, MeshFile, Point, Pose, Quaternion,
    UVCoordinate, Vector3,
};
pub use tf::{TfMessage, Transform, TransformStamped, TF_STATIC_TOPIC};
pub use vision::{
    BoundingBox3D, Covariance, Detection3D, Detection3DArray, ObjectHypothesis,
    ObjectHypothesisWithPose, PoseWithCovariance,
};

/// A ROS message type this crate can send, receive and store.
pub trait RosMessage: Serialize + DeserializeOwned {
    /// Full type name, `package/msg/Type`.
    const TYPE_NAME: &'static str;
}

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the Unix epoch.
#[derive(
    Debug, Clone, Copy, Default, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize,
)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the epoch (negative times round towards minus infinity,
    /// as ROS does: -1.7 s is `{sec: -2, nanosec: 3e8}`). Saturates outside the i32 range.
    pub fn from_ns(ns: i64) -> Time {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        match i32::try_from(sec) {
            Ok(sec) => Time { sec, nanosec },
            Err(_) if sec < 0 => Time {
                sec: i32::MIN,
                nanosec: 0,
            },
            Err(_) => Time {
                sec: i32::MAX,
                nanosec: 999_999_999,
            },
        }
    }

    /// Nanoseconds since the epoch.
    pub fn to_ns(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }
}

impl RosMessage for Time {
    const TYPE_NAME: &'static str = "builtin_interfaces/msg/Time";
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl RosMessage for Header {
    const TYPE_NAME: &'static str = "std_msgs/msg/Header";
}

/// `sensor_msgs/msg/PointField`. `datatype` is one of the
/// [`crate::cloud::Datatype`] numbers.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointField {
    pub name: String,
    pub offset: u32,
    pub datatype: u8,
    pub count: u32,
}

impl RosMessage for PointField {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/PointField";
}

/// `sensor_msgs/msg/PointCloud2`, the wire form. Convert with
/// `Cloud::try_from(&msg)` and `PointCloud2::try_from(&cloud)`.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct PointCloud2 {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub fields: Vec<PointField>,
    pub is_bigendian: bool,
    pub point_step: u32,
    pub row_step: u32,
    #[serde(with = "serde_bytes")]
    pub data: Vec<u8>,
    pub is_dense: bool,
}

impl RosMessage for PointCloud2 {
    const TYPE_NAME: &'static str = "sensor_msgs/msg/PointCloud2";
}

/// `pcl_msgs/msg/ModelCoefficients`: a fitted model, for a plane `a, b, c, d` with
/// `a x + b y + c z + d = 0`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ModelCoefficients {
    pub header: Header,
    pub values: Vec<f32>,
}

impl RosMessage for ModelCoefficients {
    const TYPE_NAME: &'static str = "pcl_msgs/msg/ModelCoefficients";
}

/// `livestock_perception/msg/BodySize` (`msg/BodySize.msg`): the body measurements of
/// one animal. Lengths in metres, weight in kilograms, NaN where not measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BodySize {
    pub header: Header,
    pub animal_id: String,
    pub species: String,
    pub withers_height_m: f64,
    pub hip_height_m: f64,
    pub back_height_m: f64,
    pub chest_depth_m: f64,
    pub chest_width_m: f64,
    pub rump_width_m: f64,
    pub body_length_m: f64,
    pub heart_girth_m: f64,
    pub estimated_weight_kg: f64,
    pub confidence: f32,
    pub num_points: u32,
    pub num_views: u32,
}

impl Default for BodySize {
    /// Nothing measured: every measurement NaN, confidence 0.
    fn default() -> Self {
        BodySize {
            header: Header::default(),
            animal_id: String::new(),
            species: String::new(),
            withers_height_m: f64::NAN,
            hip_height_m: f64::NAN,
            back_height_m: f64::NAN,
            chest_depth_m: f64::NAN,
            chest_width_m: f64::NAN,
            rump_width_m: f64::NAN,
            body_length_m: f64::NAN,
            heart_girth_m: f64::NAN,
            estimated_weight_kg: f64::NAN,
            confidence: 0.0,
            num_points: 0,
            num_views: 0,
        }
    }
}

impl RosMessage for BodySize {
    const TYPE_NAME: &'static str = "livestock_perception/msg/BodySize";
}

/// The 4-byte encapsulation header of little-endian plain CDR, the ROS 2 default.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// Why a CDR payload could not be decoded.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum CdrError {
    /// Fewer than the 4 bytes of the encapsulation header.
    #[error("CDR payload of {0} bytes is shorter than its 4-byte encapsulation header")]
    TooShort(usize),
    /// An encapsulation other than plain CDR (XCDR2, parameter lists, ...).
    #[error("unsupported CDR encapsulation {0:02x} {1:02x} (only plain CDR, 00 00 or 00 01)")]
    Encapsulation(u8, u8),
    /// The body does not decode as the expected type (truncated, bad string, ...).
    #[error("malformed {type_name}: {reason}")]
    Body {
        type_name: &'static str,
        reason: String,
    },
    /// Serializing failed (only possible for types serde cannot map onto CDR).
    #[error("cannot encode {type_name}: {reason}")]
    Encode {
        type_name: &'static str,
        reason: String,
    },
}

/// Serializes a message as a DDS payload: encapsulation header + little-endian CDR body.
pub fn to_cdr<T: RosMessage>(msg: &T) -> Result<Vec<u8>, CdrError> {
    let mut out = CDR_LE_HEADER.to_vec();
    cdr_encoding::to_writer::<T, byteorder::LittleEndian, _>(&mut out, msg).map_err(|e| {
        CdrError::Encode {
            type_name: T::TYPE_NAME,
            reason: e.to_string(),
        }
    })?;
    Ok(out)
}

/// Deserializes a DDS payload (encapsulation header + CDR body, either byte order).
pub fn from_cdr<T: RosMessage>(payload: &[u8]) -> Result<T, CdrError> {
    from_cdr_borrowed::<T>(payload, T::TYPE_NAME)
}

/// Like [`from_cdr`] for any deserializable type, including ones that borrow from the
/// payload.
pub(crate) fn from_cdr_borrowed<'de, T: Deserialize<'de>>(
    payload: &'de [u8],
    type_name: &'static str,
) -> Result<T, CdrError> {
    let (big_endian, body) = split_encapsulation(payload)?;
    let decoded = if big_endian {
        cdr_encoding::from_bytes::<T, byteorder::BigEndian>(body)
    } else {
        cdr_encoding::from_bytes::<T, byteorder::LittleEndian>(body)
    };
    decoded.map(|(value, _)| value).map_err(|e| CdrError::Body {
        type_name,
        reason: e.to_string(),
    })
}

/// Splits off the encapsulation header: (big-endian?, body).
fn split_encapsulation(payload: &[u8]) -> Result<(bool, &[u8]), CdrError> {
    if payload.len() < 4 {
        return Err(CdrError::TooShort(payload.len()));
    }
    match (payload[0], payload[1]) {
        (0x00, 0x00) => Ok((true, &payload[4..])),
        (0x00, 0x01) => Ok((false, &payload[4..])),
        (a, b) => Err(CdrError::Encapsulation(a, b)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn time_splits_like_ros() {
        assert_eq!(
            Time::from_ns(1_700_000_000),
            Time {
                sec: 1,
                nanosec: 700_000_000
            }
        );
        assert_eq!(
            Time::from_ns(-1_700_000_000),
            Time {
                sec: -2,
                nanosec: 300_000_000
            }
        );
        for ns in [0, 1, -1, 1_765_000_000_123_456_789, -5_000_000_000] {
            assert_eq!(Time::from_ns(ns).to_ns(), ns);
        }
        assert_eq!(Time::from_ns(i64::MAX).sec, i32::MAX);
        assert_eq!(Time::from_ns(i64::MIN).sec, i32::MIN);
    }

    #[test]
    fn header_golden_bytes() {
        let h = Header {
            stamp: Time { sec: 1, nanosec: 2 },
            frame_id: "ab".into(),
        };
        let bytes = to_cdr(&h).expect("encodes");
        assert_eq!(
            bytes,
            [0, 1, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 3, 0, 0, 0, b'a', b'b', 0]
        );
        assert_eq!(from_cdr::<Header>(&bytes).expect("decodes"), h);
    }

    #[test]
    fn big_endian_payloads_decode() {
        let be = [0, 0, 0, 0, 0, 0, 0, 1, 0, 0, 0, 2, 0, 0, 0, 1, 0];
        let h: Header = from_cdr(&be).expect("big-endian CDR");
        assert_eq!(h.stamp, Time { sec: 1, nanosec: 2 });
        assert_eq!(h.frame_id, "");
    }

    #[test]
    fn bad_payloads_are_named() {
        assert_eq!(from_cdr::<Header>(&[0, 1]), Err(CdrError::TooShort(2)));
        assert_eq!(
            from_cdr::<Header>(&[0, 7, 0, 0]),
            Err(CdrError::Encapsulation(0, 7))
        );
        let truncated = &to_cdr(&BodySize::default()).expect("encodes")[..30];
        assert!(matches!(
            from_cdr::<BodySize>(truncated),
            Err(CdrError::Body {
                type_name: "livestock_perception/msg/BodySize",
                ..
            })
        ));
        // A string length pointing far past the end must not allocate or panic.
        let lying = [
            0, 1, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0xff, 0xff, 0xff, 0x7f, b'a',
        ];
        assert!(from_cdr::<Header>(&lying).is_err());
    }

    /// A minimal independent CDR writer (alignment relative to the body start), to pin
    /// the BodySize layout byte for byte.
    struct Cdr(Vec<u8>);

    impl Cdr {
        fn align(&mut self, n: usize) {
            while !(self.0.len() - 4).is_multiple_of(n) {
                self.0.push(0);
            }
        }
        fn u32(&mut self, v: u32) {
            self.align(4);
            self.0.extend(v.to_le_bytes());
        }
        fn f32(&mut self, v: f32) {
            self.align(4);
            self.0.extend(v.to_le_bytes());
        }
        fn f64(&mut self, v: f64) {
            self.align(8);
            self.0.extend(v.to_le_bytes());
        }
        fn string(&mut self, s: &str) {
            self.u32(s.len() as u32 + 1);
            self.0.extend(s.as_bytes());
            self.0.push(0);
        }
    }

    #[test]
    fn body_size_golden_bytes() {
        let msg = BodySize {
            header: Header {
                stamp: Time {
                    sec: 1_765_432_100,
                    nanosec: 5,
                },
                frame_id: "ground".into(),
            },
            animal_id: "cow-17".into(),
            species: "cattle".into(),
            withers_height_m: 1.42,
            hip_height_m: 1.47,
            back_height_m: 1.38,
            chest_depth_m: 0.71,
            chest_width_m: 0.52,
            rump_width_m: 0.55,
            body_length_m: 1.61,
            heart_girth_m: 1.95,
            estimated_weight_kg: f64::NAN,
            confidence: 0.75,
            num_points: 59_000,
            num_views: 3,
        };
        let mut want = Cdr(CDR_LE_HEADER.to_vec());
        want.u32(1_765_432_100);
        want.u32(5);
        want.string("ground");
        want.string("cow-17");
        want.string("cattle");
        for v in [1.42, 1.47, 1.38, 0.71, 0.52, 0.55, 1.61, 1.95, f64::NAN] {
            want.f64(v);
        }
        want.f32(0.75);
        want.u32(59_000);
        want.u32(3);
        let got = to_cdr(&msg).expect("encodes");
        assert_eq!(got, want.0);
        // Three strings end at body offset 43; the first float64 is aligned to 48.
        assert_eq!(got.len(), 4 + 48 + 9 * 8 + 12);
    }

    #[test]
    fn body_size_round_trips_with_nan() {
        let msg = BodySize {
            animal_id: "cow-17".into(),
            species: "cattle".into(),
            withers_height_m: 1.42,
            ..BodySize::default()
        };
        let back: BodySize = from_cdr(&to_cdr(&msg).expect("encodes")).expect("decodes");
        assert_eq!(back.withers_height_m, 1.42);
        assert!(back.hip_height_m.is_nan());
        assert_eq!(back.animal_id, "cow-17");
    }

    impl Cdr {
        fn i32(&mut self, v: i32) {
            self.align(4);
            self.0.extend(v.to_le_bytes());
        }
        fn bool(&mut self, v: bool) {
            self.0.push(u8::from(v));
        }
        fn bytes(&mut self, b: &[u8]) {
            self.u32(b.len() as u32);
            self.0.extend(b);
        }
    }

    #[test]
    fn marker_array_golden_bytes() {
        let header = Header {
            stamp: Time { sec: 7, nanosec: 9 },
            frame_id: "ground".into(),
        };
        let marker = Marker {
            header: header.clone(),
            ns: "girth".into(),
            id: 3,
            type_: Marker::LINE_STRIP,
            action: Marker::ADD,
            pose: Pose {
                position: Point {
                    x: 0.5,
                    y: -1.0,
                    z: 2.0,
                },
                orientation: Quaternion::default(),
            },
            scale: Vector3 {
                x: 0.01,
                y: 0.0,
                z: 0.0,
            },
            color: ColorRGBA::new(1.0, 0.5, 0.25, 1.0),
            lifetime: Duration {
                sec: 2,
                nanosec: 500,
            },
            frame_locked: true,
            points: vec![
                Point {
                    x: 1.0,
                    y: 2.0,
                    z: 3.0,
                },
                Point::default(),
            ],
            colors: vec![ColorRGBA::new(0.0, 1.0, 0.0, 1.0)],
            texture_resource: "t".into(),
            texture: CompressedImage {
                header,
                format: "png".into(),
                data: vec![1, 2, 3],
            },
            uv_coordinates: vec![UVCoordinate { u: 0.25, v: 0.75 }],
            text: "hi".into(),
            mesh_resource: String::new(),
            mesh_file: MeshFile {
                filename: "m.stl".into(),
                data: vec![9],
            },
            mesh_use_embedded_materials: true,
        };
        let msg = MarkerArray {
            markers: vec![marker, Marker::default()],
        };
        let mut want = Cdr(CDR_LE_HEADER.to_vec());
        let header = |w: &mut Cdr, sec: u32, nanosec: u32, frame: &str| {
            w.u32(sec);
            w.u32(nanosec);
            w.string(frame);
        };
        want.u32(2);
        // First marker.
        header(&mut want, 7, 9, "ground");
        want.string("girth");
        want.i32(3);
        want.i32(4);
        want.i32(0);
        for v in [0.5, -1.0, 2.0, 0.0, 0.0, 0.0, 1.0, 0.01, 0.0, 0.0] {
            want.f64(v);
        }
        for v in [1.0, 0.5, 0.25, 1.0] {
            want.f32(v);
        }
        want.i32(2);
        want.u32(500);
        want.bool(true);
        want.u32(2);
        for v in [1.0, 2.0, 3.0, 0.0, 0.0, 0.0] {
            want.f64(v);
        }
        want.u32(1);
        for v in [0.0, 1.0, 0.0, 1.0] {
            want.f32(v);
        }
        want.string("t");
        header(&mut want, 7, 9, "ground");
        want.string("png");
        want.bytes(&[1, 2, 3]);
        want.u32(1);
        want.f32(0.25);
        want.f32(0.75);
        want.string("hi");
        want.string("");
        want.string("m.stl");
        want.bytes(&[9]);
        want.bool(true);
        // Second marker: every default (identity orientation, empty sequences).
        header(&mut want, 0, 0, "");
        want.string("");
        for _ in 0..3 {
            want.i32(0);
        }
        for v in [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0] {
            want.f64(v);
        }
        for _ in 0..4 {
            want.f32(0.0);
        }
        want.i32(0);
        want.u32(0);
        want.bool(false);
        want.u32(0);
        want.u32(0);
        want.string("");
        header(&mut want, 0, 0, "");
        want.string("");
        want.bytes(&[]);
        want.u32(0);
        want.string("");
        want.string("");
        want.string("");
        want.bytes(&[]);
        want.bool(false);
        let got = to_cdr(&msg).expect("encodes");
        assert_eq!(got, want.0);
        let back: MarkerArray = from_cdr(&got).expect("decodes");
        assert_eq!(back, msg);
    }
}
