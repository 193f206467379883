//! `.msg` definitions: parsing their field lines and building the `ros2msg` schema text
//! that rosbag2 embeds in an MCAP bag (the definition, then each dependency after a line
//! of 80 `=` and a `MSG: pkg/Type` line).

use super::definitions;
use thiserror::Error;

/// One field line of a `.msg` file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct MsgField {
    /// The type as written, without array suffix (`float64`, `std_msgs/Header`, `PointField`).
    pub base_type: String,
    /// `[]`, `[N]` or `[<=N]` as written, or empty for a scalar.
    pub array: String,
    pub name: String,
}

impl MsgField {
    /// True for the built-in primitive types (everything but nested messages).
    pub fn is_primitive(&self) -> bool {
        PRIMITIVES.contains(&self.base_type.as_str())
            || self.base_type.starts_with("string<=")
            || self.base_type.starts_with("wstring<=")
    }
}

const PRIMITIVES: &[&str] = &[
    "bool", "byte", "char", "float32", "float64", "int8", "uint8", "int16", "uint16", "int32",
    "uint32", "int64", "uint64", "string", "wstring",
];

/// A `.msg` line that is neither a field, a constant, a comment nor blank.
#[derive(Debug, Error, Clone, PartialEq, Eq)]
pub enum SchemaError {
    #[error("line {line} of {type_name}: cannot read '{text}' as a field or constant")]
    BadLine {
        type_name: String,
        line: usize,
        text: String,
    },
    #[error("{0} is not a message type this crate knows")]
    UnknownType(String),
}

/// The fields of a `.msg` text in order; constants (`TYPE NAME=value`) and comments are
/// skipped.
pub fn parse_fields(type_name: &str, text: &str) -> Result<Vec<MsgField>, SchemaError> {
    let mut fields = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            continue;
        }
        let bad = || SchemaError::BadLine {
            type_name: type_name.into(),
            line: i + 1,
            text: raw.into(),
        };
        let (ty, after) = line.split_once(char::is_whitespace).ok_or_else(bad)?;
        let after = after.trim_start();
        let name_end = after
            .find(|c: char| c.is_whitespace() || c == '=')
            .unwrap_or(after.len());
        let name = &after[..name_end];
        if name.is_empty() {
            return Err(bad());
        }
        if after[name_end..].trim_start().starts_with('=') {
            continue; // a constant: `TYPE NAME=value`
        }
        let (base, array) = match ty.find('[') {
            Some(at) => (&ty[..at], &ty[at..]),
            None => (ty, ""),
        };
        fields.push(MsgField {
            base_type: base.into(),
            array: array.into(),
            name: name.into(),
        });
    }
    Ok(fields)
}

/// The `.msg` text of a known type (`pkg/msg/Type`, or `pkg/Type`).
pub fn definition(type_name: &str) -> Option<&'static str> {
    let full = full_name(type_name, "");
    definitions::ALL
        .iter()
        .find(|(name, _)| *name == full)
        .map(|(_, text)| *text)
}

/// `pkg/Type` or `pkg/msg/Type` as `pkg/msg/Type`; a bare `Type` resolves in `package`
/// (how `.msg` files name types of their own package).
pub fn full_name(type_name: &str, package: &str) -> String {
    let parts: Vec<&str> = type_name.split('/').collect();
    match parts.as_slice() {
        [pkg, ty] => format!("{pkg}/msg/{ty}"),
        [ty] => format!("{package}/msg/{ty}"),
        _ => type_name.to_string(),
    }
}

/// The `ros2msg` schema text for a known type: its definition, then every message type
/// it uses, each once, depth first, as rosbag2 writes it.
pub fn ros2msg_schema(type_name: &str) -> Result<String, SchemaError> {
    let full = full_name(type_name, "");
    let text = definition(&full).ok_or_else(|| SchemaError::UnknownType(full.clone()))?;
    let mut out = text.trim_end().to_string();
    out.push('\n');
    let mut seen = vec![full.clone()];
    append_dependencies(&full, text, &mut seen, &mut out)?;
    Ok(out)
}

fn append_dependencies(
    full: &str,
    text: &str,
    seen: &mut Vec<String>,
    out: &mut String,
) -> Result<(), SchemaError> {
    let package = full.split('/').next().unwrap_or("");
    for field in parse_fields(full, text)? {
        if field.is_primitive() {
            continue;
        }
        let dep = full_name(&field.base_type, package);
        if seen.contains(&dep) {
            continue;
        }
        let dep_text = definition(&dep).ok_or_else(|| SchemaError::UnknownType(dep.clone()))?;
        seen.push(dep.clone());
        out.push_str(&"=".repeat(80));
        out.push('\n');
        out.push_str(&format!("MSG: {}\n", dep.replace("/msg/", "/")));
        out.push_str(dep_text.trim_end());
        out.push('\n');
        append_dependencies(&dep, dep_text, seen, out)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_fields_and_skips_constants() {
        let fields =
            parse_fields("sensor_msgs/msg/PointField", definitions::POINT_FIELD).expect("parses");
        let names: Vec<&str> = fields.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["name", "offset", "datatype", "count"]);
        let cloud = parse_fields("x", definitions::POINT_CLOUD2).expect("parses");
        assert_eq!(cloud[3].base_type, "PointField");
        assert_eq!(cloud[3].array, "[]");
        assert!(!cloud[3].is_primitive());
        assert!(parse_fields("x", "float64\n").is_err());
        let bounded =
            parse_fields("x", "string<=5 s\nint32 A=3\nstring B = \"x\"\n").expect("parses");
        assert_eq!(bounded.len(), 1);
        assert!(bounded[0].is_primitive());
    }

    #[test]
    fn point_cloud2_schema_has_every_dependency_once() {
        let schema = ros2msg_schema("sensor_msgs/msg/PointCloud2").expect("known");
        let sep = "=".repeat(80);
        let msgs: Vec<&str> = schema.lines().filter(|l| l.starts_with("MSG: ")).collect();
        assert_eq!(
            msgs,
            [
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time",
                "MSG: sensor_msgs/PointField"
            ]
        );
        assert_eq!(schema.lines().filter(|l| *l == sep).count(), 3);
        assert!(schema.starts_with("# This message holds a collection"));
    }

    #[test]
    fn marker_array_schema_has_every_dependency_once() {
        let schema = ros2msg_schema("visualization_msgs/msg/MarkerArray").expect("known");
        let msgs: Vec<&str> = schema.lines().filter(|l| l.starts_with("MSG: ")).collect();
        assert_eq!(
            msgs,
            [
                "MSG: visualization_msgs/Marker",
                "MSG: std_msgs/Header",
                "MSG: builtin_interfaces/Time",
                "MSG: geometry_msgs/Pose",
                "MSG: geometry_msgs/Point",
                "MSG: geometry_msgs/Quaternion",
                "MSG: geometry_msgs/Vector3",
                "MSG: std_msgs/ColorRGBA",
                "MSG: builtin_interfaces/Duration",
                "MSG: sensor_msgs/CompressedImage",
                "MSG: visualization_msgs/UVCoordinate",
                "MSG: visualization_msgs/MeshFile",
            ]
        );
        // Constants and default values are not fields.
        let marker = parse_fields("m", definitions::MARKER).expect("parses");
        assert_eq!(marker.len(), 19);
        let q = parse_fields("q", definitions::QUATERNION).expect("parses");
        let names: Vec<&str> = q.iter().map(|f| f.name.as_str()).collect();
        assert_eq!(names, ["x", "y", "z", "w"]);
    }

    #[test]
    fn unknown_types_are_named() {
        assert_eq!(
            ros2msg_schema("foo/msg/Bar"),
            Err(SchemaError::UnknownType("foo/msg/Bar".into()))
        );
        assert!(ros2msg_schema("livestock_perception/BodySize").is_ok());
    }
}
