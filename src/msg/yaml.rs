//! Messages as YAML, the way `ros2 topic echo` prints them. A PointCloud2 is printed as
//! a summary (layout and point count) instead of its data bytes.

use super::{
    BodySize, ColorRGBA, Detection3DArray, Header, Marker, MarkerArray, ModelCoefficients,
    PointCloud2, Pose, TfMessage,
};
use std::fmt::Write;

/// A float as Python's repr prints it (`1.0`, `0.03`, `.nan`, `.inf`).
pub fn float(v: f64) -> String {
    if v.is_nan() {
        ".nan".into()
    } else if v.is_infinite() {
        if v > 0.0 { ".inf" } else { "-.inf" }.into()
    } else if v.fract() == 0.0 && v.abs() < 1e16 {
        format!("{v:.1}")
    } else {
        format!("{v}")
    }
}

/// A string as YAML: bare when that reads back as the same string, else single-quoted.
pub fn string(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '/' | '.' | '-'))
        && !s.starts_with(|c: char| c.is_ascii_digit() || c == '-' || c == '.')
        && !matches!(
            s,
            "true" | "false" | "null" | "yes" | "no" | "on" | "off" | "y" | "n"
        );
    if plain {
        s.into()
    } else {
        format!("'{}'", s.replace('\'', "''"))
    }
}

fn header(out: &mut String, h: &Header) {
    let _ = writeln!(
        out,
        "header:\n  stamp:\n    sec: {}\n    nanosec: {}\n  frame_id: {}",
        h.stamp.sec,
        h.stamp.nanosec,
        string(&h.frame_id)
    );
}

pub fn body_size(m: &BodySize) -> String {
    let mut out = String::new();
    header(&mut out, &m.header);
    let _ = writeln!(out, "animal_id: {}", string(&m.animal_id));
    let _ = writeln!(out, "species: {}", string(&m.species));
    for (name, v) in [
        ("withers_height_m", m.withers_height_m),
        ("hip_height_m", m.hip_height_m),
        ("back_height_m", m.back_height_m),
        ("chest_depth_m", m.chest_depth_m),
        ("chest_width_m", m.chest_width_m),
        ("rump_width_m", m.rump_width_m),
        ("body_length_m", m.body_length_m),
        ("heart_girth_m", m.heart_girth_m),
        ("estimated_weight_kg", m.estimated_weight_kg),
        ("confidence", f64::from(m.confidence)),
    ] {
        let _ = writeln!(out, "{name}: {}", float(v));
    }
    let _ = writeln!(out, "num_points: {}", m.num_points);
    let _ = writeln!(out, "num_views: {}", m.num_views);
    out
}

pub fn model_coefficients(m: &ModelCoefficients) -> String {
    let mut out = String::new();
    header(&mut out, &m.header);
    out.push_str("values:\n");
    for v in &m.values {
        let _ = writeln!(out, "- {}", float(f64::from(*v)));
    }
    out
}

/// A YAML value in block style, for nested messages.
enum Y {
    S(String),
    M(Vec<(&'static str, Y)>),
    L(Vec<Y>),
}

fn write_map(out: &mut String, fields: &[(&'static str, Y)], pad: usize) {
    for (k, v) in fields {
        let p = " ".repeat(pad);
        match v {
            Y::S(s) => {
                let _ = writeln!(out, "{p}{k}: {s}");
            }
            Y::M(f) => {
                let _ = writeln!(out, "{p}{k}:");
                write_map(out, f, pad + 2);
            }
            Y::L(items) if items.is_empty() => {
                let _ = writeln!(out, "{p}{k}: []");
            }
            Y::L(items) => {
                let _ = writeln!(out, "{p}{k}:");
                for item in items {
                    write_item(out, item, pad);
                }
            }
        }
    }
}

fn write_item(out: &mut String, item: &Y, pad: usize) {
    let p = " ".repeat(pad);
    match item {
        Y::S(s) => {
            let _ = writeln!(out, "{p}- {s}");
        }
        Y::M(f) => {
            let mut block = String::new();
            write_map(&mut block, f, pad + 2);
            out.push_str(&p);
            out.push_str("- ");
            out.push_str(block.get(pad + 2..).unwrap_or(""));
        }
        Y::L(items) => {
            for i in items {
                write_item(out, i, pad + 2);
            }
        }
    }
}

fn y_header(h: &Header) -> Y {
    Y::M(vec![
        (
            "stamp",
            Y::M(vec![
                ("sec", Y::S(h.stamp.sec.to_string())),
                ("nanosec", Y::S(h.stamp.nanosec.to_string())),
            ]),
        ),
        ("frame_id", Y::S(string(&h.frame_id))),
    ])
}

fn y_f64s(names: [&'static str; 3], v: [f64; 3]) -> Y {
    Y::M(
        names
            .into_iter()
            .zip(v)
            .map(|(n, x)| (n, Y::S(float(x))))
            .collect(),
    )
}

fn y_color(c: &ColorRGBA) -> Y {
    Y::M(
        [("r", c.r), ("g", c.g), ("b", c.b), ("a", c.a)]
            .into_iter()
            .map(|(n, x)| (n, Y::S(float(f64::from(x)))))
            .collect(),
    )
}

fn y_bytes(b: &[u8]) -> Y {
    if b.is_empty() {
        Y::L(Vec::new())
    } else {
        Y::S(format!("'<{} bytes>'", b.len()))
    }
}

fn y_quaternion(x: f64, y: f64, z: f64, w: f64) -> Y {
    Y::M(
        [("x", x), ("y", y), ("z", z), ("w", w)]
            .into_iter()
            .map(|(n, v)| (n, Y::S(float(v))))
            .collect(),
    )
}

fn y_pose(p: &Pose) -> Y {
    let q = &p.orientation;
    Y::M(vec![
        (
            "position",
            y_f64s(["x", "y", "z"], [p.position.x, p.position.y, p.position.z]),
        ),
        ("orientation", y_quaternion(q.x, q.y, q.z, q.w)),
    ])
}

fn y_marker(m: &Marker) -> Y {
    let s = |v: String| Y::S(v);
    let xyz = ["x", "y", "z"];
    Y::M(vec![
        ("header", y_header(&m.header)),
        ("ns", s(string(&m.ns))),
        ("id", s(m.id.to_string())),
        ("type", s(m.type_.to_string())),
        ("action", s(m.action.to_string())),
        ("pose", y_pose(&m.pose)),
        ("scale", y_f64s(xyz, [m.scale.x, m.scale.y, m.scale.z])),
        ("color", y_color(&m.color)),
        (
            "lifetime",
            Y::M(vec![
                ("sec", s(m.lifetime.sec.to_string())),
                ("nanosec", s(m.lifetime.nanosec.to_string())),
            ]),
        ),
        ("frame_locked", s(m.frame_locked.to_string())),
        (
            "points",
            Y::L(
                m.points
                    .iter()
                    .map(|p| y_f64s(xyz, [p.x, p.y, p.z]))
                    .collect(),
            ),
        ),
        ("colors", Y::L(m.colors.iter().map(y_color).collect())),
        ("texture_resource", s(string(&m.texture_resource))),
        (
            "texture",
            Y::M(vec![
                ("header", y_header(&m.texture.header)),
                ("format", s(string(&m.texture.format))),
                ("data", y_bytes(&m.texture.data)),
            ]),
        ),
        (
            "uv_coordinates",
            Y::L(
                m.uv_coordinates
                    .iter()
                    .map(|c| {
                        Y::M(vec![
                            ("u", s(float(f64::from(c.u)))),
                            ("v", s(float(f64::from(c.v)))),
                        ])
                    })
                    .collect(),
            ),
        ),
        ("text", s(string(&m.text))),
        ("mesh_resource", s(string(&m.mesh_resource))),
        (
            "mesh_file",
            Y::M(vec![
                ("filename", s(string(&m.mesh_file.filename))),
                ("data", y_bytes(&m.mesh_file.data)),
            ]),
        ),
        (
            "mesh_use_embedded_materials",
            s(m.mesh_use_embedded_materials.to_string()),
        ),
    ])
}

/// A MarkerArray as `ros2 topic echo` prints it (texture and mesh bytes as their length).
pub fn marker_array(m: &MarkerArray) -> String {
    let mut out = String::new();
    write_map(
        &mut out,
        &[("markers", Y::L(m.markers.iter().map(y_marker).collect()))],
        0,
    );
    out
}

/// One Marker as `ros2 topic echo` prints it.
pub fn marker(m: &Marker) -> String {
    let mut out = String::new();
    if let Y::M(fields) = y_marker(m) {
        write_map(&mut out, &fields, 0);
    }
    out
}

/// A vision_msgs/Detection3DArray as `ros2 topic echo` prints it.
pub fn detection3d_array(m: &Detection3DArray) -> String {
    let xyz = ["x", "y", "z"];
    let detection = |d: &super::Detection3D| {
        let results = d
            .results
            .iter()
            .map(|r| {
                Y::M(vec![
                    (
                        "hypothesis",
                        Y::M(vec![
                            ("class_id", Y::S(string(&r.hypothesis.class_id))),
                            ("score", Y::S(float(r.hypothesis.score))),
                        ]),
                    ),
                    (
                        "pose",
                        Y::M(vec![
                            ("pose", y_pose(&r.pose.pose)),
                            (
                                "covariance",
                                Y::L(
                                    r.pose
                                        .covariance
                                        .0
                                        .iter()
                                        .map(|c| Y::S(float(*c)))
                                        .collect(),
                                ),
                            ),
                        ]),
                    ),
                ])
            })
            .collect();
        let b = &d.bbox;
        Y::M(vec![
            ("header", y_header(&d.header)),
            ("results", Y::L(results)),
            (
                "bbox",
                Y::M(vec![
                    ("center", y_pose(&b.center)),
                    ("size", y_f64s(xyz, [b.size.x, b.size.y, b.size.z])),
                ]),
            ),
            ("id", Y::S(string(&d.id))),
        ])
    };
    let mut out = String::new();
    write_map(
        &mut out,
        &[
            ("header", y_header(&m.header)),
            (
                "detections",
                Y::L(m.detections.iter().map(detection).collect()),
            ),
        ],
        0,
    );
    out
}

/// A tf2_msgs/TFMessage as `ros2 topic echo` prints it.
pub fn tf_message(m: &TfMessage) -> String {
    let transform = |t: &super::TransformStamped| {
        let (v, q) = (&t.transform.translation, &t.transform.rotation);
        Y::M(vec![
            ("header", y_header(&t.header)),
            ("child_frame_id", Y::S(string(&t.child_frame_id))),
            (
                "transform",
                Y::M(vec![
                    ("translation", y_f64s(["x", "y", "z"], [v.x, v.y, v.z])),
                    ("rotation", y_quaternion(q.x, q.y, q.z, q.w)),
                ]),
            ),
        ])
    };
    let mut out = String::new();
    write_map(
        &mut out,
        &[(
            "transforms",
            Y::L(m.transforms.iter().map(transform).collect()),
        )],
        0,
    );
    out
}

/// A shape_msgs/Mesh's size, without its vertices and triangles.
pub fn shape_mesh_summary(m: &super::shape::Mesh) -> String {
    format!(
        "triangles: '<{} triangles>'\nvertices: '<{} vertices>'\n",
        m.triangles.len(),
        m.vertices.len()
    )
}

/// The layout of a PointCloud2 and how many points it holds, without the data bytes.
pub fn point_cloud2_summary(m: &PointCloud2) -> String {
    let mut out = String::new();
    header(&mut out, &m.header);
    let _ = writeln!(out, "height: {}\nwidth: {}\nfields:", m.height, m.width);
    for f in &m.fields {
        let _ = writeln!(
            out,
            "- name: {}\n  offset: {}\n  datatype: {}\n  count: {}",
            string(&f.name),
            f.offset,
            f.datatype,
            f.count
        );
    }
    let _ = writeln!(
        out,
        "is_bigendian: {}\npoint_step: {}\nrow_step: {}\ndata: '<{} bytes: {} points>'\nis_dense: {}",
        m.is_bigendian,
        m.point_step,
        m.row_step,
        m.data.len(),
        u64::from(m.width) * u64::from(m.height),
        m.is_dense
    );
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::Time;

    #[test]
    fn floats_and_strings_read_back() {
        assert_eq!(float(1.0), "1.0");
        assert_eq!(float(0.03), "0.03");
        assert_eq!(float(f64::NAN), ".nan");
        assert_eq!(float(f64::NEG_INFINITY), "-.inf");
        assert_eq!(string("cattle"), "cattle");
        assert_eq!(string(""), "''");
        assert_eq!(string("true"), "'true'");
        assert_eq!(string("it's"), "'it''s'");
        assert_eq!(string("42"), "'42'");
    }

    #[test]
    fn marker_array_prints_as_block_yaml() {
        let m = MarkerArray {
            markers: vec![Marker {
                ns: "girth".into(),
                id: 2,
                type_: Marker::LINE_STRIP,
                points: vec![
                    crate::msg::Point {
                        x: 1.0,
                        y: 2.5,
                        z: 0.0,
                    },
                    crate::msg::Point::default(),
                ],
                text: "heart girth: 1.95 m".into(),
                ..Marker::default()
            }],
        };
        let text = marker_array(&m);
        assert!(
            text.starts_with("markers:\n- header:\n    stamp:\n      sec: 0\n"),
            "{text}"
        );
        assert!(
            text.contains("\n  ns: girth\n  id: 2\n  type: 4\n"),
            "{text}"
        );
        assert!(
            text.contains("\n  points:\n  - x: 1.0\n    y: 2.5\n    z: 0.0\n  - x: 0.0\n"),
            "{text}"
        );
        assert!(text.contains("\n      w: 1.0\n"), "{text}");
        assert!(text.contains("\n  colors: []\n"), "{text}");
        assert!(text.contains("\n  text: 'heart girth: 1.95 m'\n"), "{text}");
        assert!(
            text.ends_with("  mesh_use_embedded_materials: false\n"),
            "{text}"
        );
        assert_eq!(marker_array(&MarkerArray::default()), "markers: []\n");
    }

    #[test]
    fn body_size_prints_like_ros2_topic_echo() {
        let m = BodySize {
            header: Header {
                stamp: Time { sec: 5, nanosec: 6 },
                frame_id: "ground".into(),
            },
            species: "sheep".into(),
            withers_height_m: 0.72,
            num_views: 1,
            ..BodySize::default()
        };
        let text = body_size(&m);
        assert!(
            text.starts_with("header:\n  stamp:\n    sec: 5\n    nanosec: 6\n  frame_id: ground\n")
        );
        assert!(text.contains(
            "\nanimal_id: ''\nspecies: sheep\nwithers_height_m: 0.72\nhip_height_m: .nan\n"
        ));
        assert!(text.ends_with("num_points: 0\nnum_views: 1\n"));
    }
}
