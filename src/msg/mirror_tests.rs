//! Checks every Rust wire struct against its `.msg` definition: field names, types and
//! order, recursively. The Rust side is read off serde itself (a serializer that records
//! the shape of a value), so the check sees exactly what goes on the wire.

use super::schema::{definition, full_name, parse_fields};
use super::*;
use serde::ser::{self, Serialize};
use std::fmt;

/// What serde reports a value to be.
#[derive(Debug, Clone, PartialEq)]
enum Shape {
    Primitive(&'static str),
    /// `uint8[]` through serde_bytes.
    Bytes,
    /// A sequence, shaped by its first element (None when empty).
    Seq(Option<Box<Shape>>),
    /// A fixed-size array `T[N]`.
    Array(Box<Shape>, usize),
    Struct(&'static str, Vec<(&'static str, Shape)>),
}

#[derive(Debug)]
struct ShapeError(String);

impl fmt::Display for ShapeError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for ShapeError {}

impl ser::Error for ShapeError {
    fn custom<T: fmt::Display>(msg: T) -> Self {
        ShapeError(msg.to_string())
    }
}

struct Shaper;

struct SeqShaper(Option<Box<Shape>>, bool, usize);
struct StructShaper(&'static str, Vec<(&'static str, Shape)>);

fn unsupported<T>(what: &str) -> Result<T, ShapeError> {
    Err(ShapeError(format!("{what} has no ROS equivalent")))
}

impl ser::Serializer for Shaper {
    type Ok = Shape;
    type Error = ShapeError;
    type SerializeSeq = SeqShaper;
    type SerializeTuple = SeqShaper;
    type SerializeTupleStruct = ser::Impossible<Shape, ShapeError>;
    type SerializeTupleVariant = ser::Impossible<Shape, ShapeError>;
    type SerializeMap = ser::Impossible<Shape, ShapeError>;
    type SerializeStruct = StructShaper;
    type SerializeStructVariant = ser::Impossible<Shape, ShapeError>;

    fn serialize_bool(self, _: bool) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("bool"))
    }
    fn serialize_i8(self, _: i8) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("int8"))
    }
    fn serialize_i16(self, _: i16) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("int16"))
    }
    fn serialize_i32(self, _: i32) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("int32"))
    }
    fn serialize_i64(self, _: i64) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("int64"))
    }
    fn serialize_u8(self, _: u8) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("uint8"))
    }
    fn serialize_u16(self, _: u16) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("uint16"))
    }
    fn serialize_u32(self, _: u32) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("uint32"))
    }
    fn serialize_u64(self, _: u64) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("uint64"))
    }
    fn serialize_f32(self, _: f32) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("float32"))
    }
    fn serialize_f64(self, _: f64) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("float64"))
    }
    fn serialize_char(self, _: char) -> Result<Shape, ShapeError> {
        unsupported("char")
    }
    fn serialize_str(self, _: &str) -> Result<Shape, ShapeError> {
        Ok(Shape::Primitive("string"))
    }
    fn serialize_bytes(self, _: &[u8]) -> Result<Shape, ShapeError> {
        Ok(Shape::Bytes)
    }
    fn serialize_none(self) -> Result<Shape, ShapeError> {
        unsupported("Option")
    }
    fn serialize_some<T: ?Sized + Serialize>(self, _: &T) -> Result<Shape, ShapeError> {
        unsupported("Option")
    }
    fn serialize_unit(self) -> Result<Shape, ShapeError> {
        unsupported("()")
    }
    fn serialize_unit_struct(self, _: &'static str) -> Result<Shape, ShapeError> {
        unsupported("unit struct")
    }
    fn serialize_unit_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
    ) -> Result<Shape, ShapeError> {
        unsupported("enum")
    }
    fn serialize_newtype_struct<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        v: &T,
    ) -> Result<Shape, ShapeError> {
        v.serialize(Shaper)
    }
    fn serialize_newtype_variant<T: ?Sized + Serialize>(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: &T,
    ) -> Result<Shape, ShapeError> {
        unsupported("enum")
    }
    fn serialize_seq(self, _: Option<usize>) -> Result<SeqShaper, ShapeError> {
        Ok(SeqShaper(None, false, 0))
    }
    fn serialize_tuple(self, len: usize) -> Result<SeqShaper, ShapeError> {
        Ok(SeqShaper(None, true, len))
    }
    fn serialize_tuple_struct(
        self,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleStruct, ShapeError> {
        unsupported("tuple struct")
    }
    fn serialize_tuple_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeTupleVariant, ShapeError> {
        unsupported("enum")
    }
    fn serialize_map(self, _: Option<usize>) -> Result<Self::SerializeMap, ShapeError> {
        unsupported("map")
    }
    fn serialize_struct(self, name: &'static str, _: usize) -> Result<StructShaper, ShapeError> {
        Ok(StructShaper(name, Vec::new()))
    }
    fn serialize_struct_variant(
        self,
        _: &'static str,
        _: u32,
        _: &'static str,
        _: usize,
    ) -> Result<Self::SerializeStructVariant, ShapeError> {
        unsupported("enum")
    }
}

impl SeqShaper {
    fn element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), ShapeError> {
        if self.0.is_none() {
            self.0 = Some(Box::new(v.serialize(Shaper)?));
        }
        Ok(())
    }

    fn finish(self) -> Shape {
        match (self.1, self.0) {
            (true, Some(element)) => Shape::Array(element, self.2),
            (_, element) => Shape::Seq(element),
        }
    }
}

impl ser::SerializeSeq for SeqShaper {
    type Ok = Shape;
    type Error = ShapeError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), ShapeError> {
        self.element(v)
    }
    fn end(self) -> Result<Shape, ShapeError> {
        Ok(self.finish())
    }
}

impl ser::SerializeTuple for SeqShaper {
    type Ok = Shape;
    type Error = ShapeError;
    fn serialize_element<T: ?Sized + Serialize>(&mut self, v: &T) -> Result<(), ShapeError> {
        self.element(v)
    }
    fn end(self) -> Result<Shape, ShapeError> {
        Ok(self.finish())
    }
}

impl ser::SerializeStruct for StructShaper {
    type Ok = Shape;
    type Error = ShapeError;
    fn serialize_field<T: ?Sized + Serialize>(
        &mut self,
        key: &'static str,
        v: &T,
    ) -> Result<(), ShapeError> {
        self.1.push((key, v.serialize(Shaper)?));
        Ok(())
    }
    fn end(self) -> Result<Shape, ShapeError> {
        Ok(Shape::Struct(self.0, self.1))
    }
}

/// Compares a struct's shape with the definition of `type_name`; returns the mismatches.
fn compare(type_name: &str, shape: &Shape) -> Vec<String> {
    let mut problems = Vec::new();
    let Shape::Struct(rust_name, rust_fields) = shape else {
        return vec![format!("{type_name}: the Rust value is not a struct")];
    };
    let short = type_name.rsplit('/').next().unwrap_or(type_name);
    if *rust_name != short {
        problems.push(format!("{type_name}: Rust struct is named {rust_name}"));
    }
    let Some(text) = definition(type_name) else {
        return vec![format!("{type_name}: no definition")];
    };
    let msg_fields = match parse_fields(type_name, text) {
        Ok(f) => f,
        Err(e) => return vec![e.to_string()],
    };
    if msg_fields.len() != rust_fields.len() {
        problems.push(format!(
            "{type_name}: .msg has {} fields, Rust {}",
            msg_fields.len(),
            rust_fields.len()
        ));
    }
    let package = type_name.split('/').next().unwrap_or("");
    for (m, (rust_field, rust_shape)) in msg_fields.iter().zip(rust_fields) {
        if m.name != *rust_field {
            problems.push(format!(
                "{type_name}: field '{}' in .msg order is '{rust_field}' in Rust",
                m.name
            ));
        }
        let nested = (!m.is_primitive()).then(|| full_name(&m.base_type, package));
        let element = match (m.array.as_str(), rust_shape) {
            ("", s) => Some(s),
            ("[]", Shape::Bytes) if m.base_type == "uint8" => None,
            ("[]", Shape::Seq(Some(e))) => Some(e.as_ref()),
            ("[]", Shape::Seq(None)) => {
                problems.push(format!(
                    "{type_name}.{}: give the sample one element",
                    m.name
                ));
                None
            }
            (a, Shape::Array(e, n)) if *a == format!("[{n}]") => Some(e.as_ref()),
            (a, s) => {
                problems.push(format!("{type_name}.{}: .msg {a} but Rust {s:?}", m.name));
                None
            }
        };
        match (element, nested) {
            (Some(Shape::Primitive(p)), None) if *p == m.base_type => {}
            (Some(s @ Shape::Struct(..)), Some(full)) => problems.extend(compare(&full, s)),
            (Some(s), _) => problems.push(format!(
                "{type_name}.{}: .msg type {} but Rust {s:?}",
                m.name, m.base_type
            )),
            (None, _) => {}
        }
    }
    problems
}

fn check<T: RosMessage>(sample: &T) {
    let shape = sample
        .serialize(Shaper)
        .expect("every wire type has a ROS shape");
    let problems = compare(T::TYPE_NAME, &shape);
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn every_mirror_matches_its_definition() {
    check(&Time::default());
    check(&Header::default());
    check(&PointField::default());
    check(&PointCloud2 {
        fields: vec![PointField::default()],
        ..PointCloud2::default()
    });
    check(&ModelCoefficients {
        values: vec![0.0],
        ..ModelCoefficients::default()
    });
    check(&BodySize::default());
    check(&Duration::default());
    check(&Pose::default());
    check(&ColorRGBA::default());
    check(&CompressedImage::default());
    check(&MeshFile::default());
    let marker = Marker {
        points: vec![Point::default()],
        colors: vec![ColorRGBA::default()],
        uv_coordinates: vec![UVCoordinate::default()],
        ..Marker::default()
    };
    check(&marker);
    check(&MarkerArray {
        markers: vec![marker],
    });
    let detection = Detection3D {
        results: vec![ObjectHypothesisWithPose::default()],
        ..Detection3D::default()
    };
    check(&detection);
    check(&Detection3DArray {
        detections: vec![detection],
        ..Detection3DArray::default()
    });
    check(&TfMessage {
        transforms: vec![TransformStamped::default()],
    });
    check(&shape::Mesh {
        triangles: vec![shape::MeshTriangle::default()],
        vertices: vec![Point::default()],
    });
}

#[test]
fn body_size_definition_is_the_repository_file() {
    let file = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/msg/BodySize.msg"))
        .expect("msg/BodySize.msg is readable");
    assert_eq!(
        definition("livestock_perception/msg/BodySize"),
        Some(file.as_str())
    );
}

#[test]
fn a_wrong_mirror_is_caught() {
    #[derive(Serialize)]
    struct Header {
        frame_id: String,
        stamp: super::Time,
    }
    let shape = Header {
        frame_id: String::new(),
        stamp: super::Time::default(),
    }
    .serialize(Shaper)
    .expect("shapes");
    let problems = compare("std_msgs/msg/Header", &shape);
    assert!(
        problems.iter().any(|p| p.contains("field 'stamp'")),
        "{problems:?}"
    );

    #[derive(Serialize)]
    struct Time {
        sec: i64,
        nanosec: u32,
    }
    let shape = Time { sec: 0, nanosec: 0 }
        .serialize(Shaper)
        .expect("shapes");
    let problems = compare("builtin_interfaces/msg/Time", &shape);
    assert!(problems.iter().any(|p| p.contains("int32")), "{problems:?}");
}
