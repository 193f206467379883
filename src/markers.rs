//! What a measurement was taken at, as a `visualization_msgs/MarkerArray` for RViz and
//! Foxglove: the landmarks, the measured segments, the girth and rump loops, the values
//! beside them, and a summary of the track's estimate above the animal.
//!
//! | ns | id | type | shows |
//! |---|---|---|---|
//! | (none) | 0 | DELETEALL | first in every array: markers of an earlier frame that this one lacks vanish |
//! | `landmarks` | 0 | SPHERE_LIST | every landmark found, coloured by support (red 0 to green 1) |
//! | `landmark_names` | [`LANDMARKS`] index | TEXT_VIEW_FACING | the landmark's name above it |
//! | `segments` | 0 | LINE_LIST | heights (landmark to ground), body length, chest depth, and the widths across the loops |
//! | `girth`, `rump` | 0 | LINE_STRIP | the closed sections (yellow when one side was completed by symmetry) |
//! | `values` | [`DIMENSIONS`] index | TEXT_VIEW_FACING | each dimension's value in this frame, at its segment |
//! | `summary` | 0 | TEXT_VIEW_FACING | the track's published estimate (`animal_id`, main dimensions, weight, confidence, views) |
//!
//! Namespaces and ids are fixed, so a viewer updates the markers in place. The geometry
//! and the `values` labels are this frame's measurement; the `summary` is what
//! `body_size` says (the track's combination over frames). Everything is in the
//! measurement's frame (the ground frame: z up, ground z = 0).
//!
//! Checked by the unit tests below on a hand-made measurement.

use crate::measure::{Measurement, P3};
use crate::msg::{BodySize, ColorRGBA, Duration, Header, Marker, MarkerArray, Point, Vector3};

/// The landmark names in `landmark_names` id order.
pub const LANDMARKS: [&str; 6] = [
    "withers",
    "hip",
    "back",
    "shoulder_point",
    "pin_bone",
    "chest_floor",
];

/// The dimensions in `values` id order.
pub const DIMENSIONS: [&str; 8] = [
    "withers_height",
    "hip_height",
    "back_height",
    "body_length",
    "chest_depth",
    "chest_width",
    "rump_width",
    "heart_girth",
];

const SEGMENT: ColorRGBA = ColorRGBA::new(0.2, 0.6, 1.0, 1.0);
const LOOP: ColorRGBA = ColorRGBA::new(1.0, 0.45, 0.1, 1.0);
const MIRRORED_LOOP: ColorRGBA = ColorRGBA::new(1.0, 0.85, 0.1, 1.0);
const TEXT: ColorRGBA = ColorRGBA::new(1.0, 1.0, 1.0, 1.0);

/// Sizes: sphere diameter, line width and text height, metres.
const SPHERE_M: f64 = 0.05;
const LINE_M: f64 = 0.01;
const TEXT_M: f64 = 0.05;
const SUMMARY_TEXT_M: f64 = 0.07;

/// A value for a label: `1.423 m`, or `n/a` when not measured.
fn metres(v: f64) -> String {
    if v.is_finite() {
        format!("{v:.3} m")
    } else {
        "n/a".into()
    }
}

fn support_colour(support: f64) -> ColorRGBA {
    let s = if support.is_finite() {
        support.clamp(0.0, 1.0) as f32
    } else {
        0.0
    };
    ColorRGBA::new(1.0 - s, s, 0.1, 1.0)
}

fn mid(a: &P3, b: &P3) -> P3 {
    [
        0.5 * (a[0] + b[0]),
        0.5 * (a[1] + b[1]),
        0.5 * (a[2] + b[2]),
    ]
}

/// The one-line summary of a published estimate (also the node's log line).
pub fn summary(b: &BodySize) -> String {
    let weight = if b.estimated_weight_kg.is_finite() {
        format!("~{:.0} kg (estimate)", b.estimated_weight_kg)
    } else {
        "weight n/a".into()
    };
    format!(
        "{} {}: withers {}, hip {}, length {}, girth {}, {weight}, confidence {:.2}, {} view(s)",
        b.animal_id,
        b.species,
        metres(b.withers_height_m),
        metres(b.hip_height_m),
        metres(b.body_length_m),
        metres(b.heart_girth_m),
        b.confidence,
        b.num_views
    )
}

/// The width segment across a loop: its two extreme points across the body axis,
/// levelled at their mean height.
fn width_segment(points: &[P3], forward: [f64; 2]) -> Option<(P3, P3)> {
    let lateral = [-forward[1], forward[0]];
    let along = |p: &P3| p[0] * lateral[0] + p[1] * lateral[1];
    let finite = points.iter().filter(|p| p.iter().all(|v| v.is_finite()));
    let lo = finite
        .clone()
        .min_by(|a, b| along(a).total_cmp(&along(b)))?;
    let hi = finite.max_by(|a, b| along(a).total_cmp(&along(b)))?;
    let z = 0.5 * (lo[2] + hi[2]);
    Some(([lo[0], lo[1], z], [hi[0], hi[1], z]))
}

/// The markers of one measurement `m` (this frame) and its track's estimate `body`,
/// stamped and framed by `header`; `lifetime` zero keeps them until replaced.
pub fn measurement_markers(
    m: &Measurement,
    body: &BodySize,
    header: &Header,
    lifetime: Duration,
) -> MarkerArray {
    let base = |ns: &str, id: i32, type_: i32| Marker {
        header: header.clone(),
        ns: ns.into(),
        id,
        type_,
        action: Marker::ADD,
        lifetime,
        ..Marker::default()
    };
    let text = |ns: &str, id: i32, at: P3, text: String, height: f64| Marker {
        pose: crate::msg::Pose {
            position: Point::from(at),
            ..Default::default()
        },
        scale: Vector3 {
            x: 0.0,
            y: 0.0,
            z: height,
        },
        color: TEXT,
        text,
        ..base(ns, id, Marker::TEXT_VIEW_FACING)
    };
    let mut markers = vec![Marker {
        header: header.clone(),
        action: Marker::DELETEALL,
        ..Marker::default()
    }];

    // Landmarks and their names.
    let named = m.landmarks.named();
    if !named.is_empty() {
        markers.push(Marker {
            scale: Vector3 {
                x: SPHERE_M,
                y: SPHERE_M,
                z: SPHERE_M,
            },
            color: support_colour(1.0),
            points: named.iter().map(|(_, l)| Point::from(l.position)).collect(),
            colors: named
                .iter()
                .map(|(_, l)| support_colour(l.support))
                .collect(),
            ..base("landmarks", 0, Marker::SPHERE_LIST)
        });
    }
    for (name, l) in &named {
        if let Some(id) = LANDMARKS.iter().position(|n| n == name) {
            let p = l.position;
            markers.push(text(
                "landmark_names",
                id as i32,
                [p[0], p[1], p[2] + 0.06],
                name.to_string(),
                TEXT_M,
            ));
        }
    }

    // Segments: the measurement's own, and the widths across the loops.
    let mut segments: Vec<(&str, P3, P3, f64)> = m
        .segments()
        .into_iter()
        .map(|(name, a, b)| {
            let value = match name {
                "withers_height" => m.withers_height_m,
                "hip_height" => m.hip_height_m,
                "back_height" => m.back_height_m,
                "body_length" => m.body_length_m,
                "chest_depth" => m.chest_depth_m,
                _ => f64::NAN,
            };
            (name, a, b, value)
        })
        .collect();
    for (name, section, value) in [
        ("chest_width", &m.girth, m.chest_width_m),
        ("rump_width", &m.rump, m.rump_width_m),
    ] {
        if value.is_finite() {
            if let Some((a, b)) = width_segment(&section.points, m.axis.forward) {
                segments.push((name, a, b, value));
            }
        }
    }
    if !segments.is_empty() {
        markers.push(Marker {
            scale: Vector3 {
                x: LINE_M,
                y: 0.0,
                z: 0.0,
            },
            color: SEGMENT,
            points: segments
                .iter()
                .flat_map(|(_, a, b, _)| [Point::from(*a), Point::from(*b)])
                .collect(),
            ..base("segments", 0, Marker::LINE_LIST)
        });
    }
    for (name, a, b, value) in &segments {
        if let Some(id) = DIMENSIONS.iter().position(|n| n == name) {
            markers.push(text(
                "values",
                id as i32,
                mid(a, b),
                format!("{} {}", name.replace('_', " "), metres(*value)),
                TEXT_M,
            ));
        }
    }

    // The sections, closed.
    for (ns, section, label) in [
        ("girth", &m.girth, Some(m.heart_girth_m)),
        ("rump", &m.rump, None),
    ] {
        let pts: Vec<P3> = section
            .points
            .iter()
            .copied()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .collect();
        if pts.len() < 2 {
            continue;
        }
        let mut points: Vec<Point> = pts.iter().map(|p| Point::from(*p)).collect();
        points.push(points[0]);
        markers.push(Marker {
            scale: Vector3 {
                x: LINE_M,
                y: 0.0,
                z: 0.0,
            },
            color: if section.mirrored {
                MIRRORED_LOOP
            } else {
                LOOP
            },
            points,
            ..base(ns, 0, Marker::LINE_STRIP)
        });
        if let Some(value) = label {
            let top = pts
                .iter()
                .max_by(|a, b| a[2].total_cmp(&b[2]))
                .copied()
                .unwrap_or([0.0; 3]);
            let id = DIMENSIONS
                .iter()
                .position(|n| *n == "heart_girth")
                .unwrap_or(7);
            markers.push(text(
                "values",
                id as i32,
                [top[0], top[1], top[2] + 0.12],
                format!(
                    "heart girth {}{}",
                    metres(value),
                    if section.mirrored { " (mirrored)" } else { "" }
                ),
                TEXT_M,
            ));
        }
    }

    // The summary above the animal.
    let top_z = named
        .iter()
        .map(|(_, l)| l.position[2])
        .chain(m.withers_height_m.is_finite().then_some(m.withers_height_m))
        .filter(|z| z.is_finite())
        .fold(0.0f64, f64::max);
    let [x, y] = m.axis.origin;
    if x.is_finite() && y.is_finite() {
        markers.push(text(
            "summary",
            0,
            [x, y, top_z + 0.35],
            summary(body),
            SUMMARY_TEXT_M,
        ));
    }
    MarkerArray { markers }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::measure::{BodyAxis, Landmark, Landmarks, SectionLoop, Species};
    use crate::msg::Time;

    fn lm(p: P3, support: f64) -> Option<Landmark> {
        Some(Landmark {
            position: p,
            support,
        })
    }

    /// A cow standing along +x at the origin, girth loop a 12-gon at x = 0.4.
    fn cow() -> Measurement {
        let girth: Vec<P3> = (0..12)
            .map(|i| {
                let a = i as f64 * std::f64::consts::TAU / 12.0;
                [0.4, 0.25 * a.cos(), 1.05 + 0.35 * a.sin()]
            })
            .collect();
        Measurement {
            species: Species::Cattle,
            withers_height_m: 1.40,
            hip_height_m: 1.45,
            back_height_m: 1.36,
            chest_depth_m: 0.70,
            chest_width_m: 0.50,
            rump_width_m: f64::NAN,
            body_length_m: 1.60,
            heart_girth_m: 1.90,
            estimated_weight_kg: 530.0,
            confidence: 0.9,
            num_points: 3000,
            axis: BodyAxis {
                origin: [0.0, 0.0],
                forward: [1.0, 0.0],
                head_support: 0.9,
            },
            landmarks: Landmarks {
                withers: lm([0.5, 0.0, 1.40], 1.0),
                hip: lm([-0.6, 0.0, 1.45], 0.5),
                back: None,
                shoulder_point: lm([0.8, 0.1, 1.0], 0.8),
                pin_bone: lm([-0.8, 0.0, 1.1], 0.0),
                chest_floor: lm([0.4, 0.0, 0.70], 0.9),
            },
            girth: SectionLoop {
                points: girth,
                mirrored: true,
                ..SectionLoop::default()
            },
            rump: SectionLoop::default(),
            notes: Vec::new(),
        }
    }

    fn body() -> BodySize {
        BodySize {
            animal_id: "track-1".into(),
            species: "cattle".into(),
            withers_height_m: 1.41,
            heart_girth_m: 1.91,
            estimated_weight_kg: 531.0,
            confidence: 0.85,
            num_views: 12,
            ..BodySize::default()
        }
    }

    fn header() -> Header {
        Header {
            stamp: Time { sec: 3, nanosec: 4 },
            frame_id: "ground".into(),
        }
    }

    fn find<'a>(a: &'a MarkerArray, ns: &str, id: i32) -> &'a Marker {
        a.markers
            .iter()
            .find(|k| k.ns == ns && k.id == id)
            .unwrap_or_else(|| panic!("no marker {ns}/{id}"))
    }

    #[test]
    fn markers_show_landmarks_segments_loops_and_values() {
        let life = Duration { sec: 2, nanosec: 0 };
        let a = measurement_markers(&cow(), &body(), &header(), life);
        assert_eq!(a.markers[0].action, Marker::DELETEALL);
        assert!(a.markers.iter().all(|k| k.header == header()));
        assert!(a.markers[1..].iter().all(|k| k.lifetime == life));
        // Five landmarks, coloured by support.
        let spheres = find(&a, "landmarks", 0);
        assert_eq!(spheres.type_, Marker::SPHERE_LIST);
        assert_eq!(spheres.points.len(), 5);
        assert_eq!(spheres.colors.len(), 5);
        assert_eq!(spheres.colors[0], ColorRGBA::new(0.0, 1.0, 0.1, 1.0));
        assert_eq!(spheres.colors[3], ColorRGBA::new(1.0, 0.0, 0.1, 1.0));
        assert_eq!(find(&a, "landmark_names", 4).text, "pin_bone");
        // Segments: withers and hip heights, body length, chest depth, chest width.
        let lines = find(&a, "segments", 0);
        assert_eq!(lines.type_, Marker::LINE_LIST);
        assert_eq!(lines.points.len(), 2 * 5);
        assert_eq!(lines.points[0], Point::from([0.5, 0.0, 1.40]));
        assert_eq!(lines.points[1], Point::from([0.5, 0.0, 0.0]));
        // The chest width spans the girth loop across the body (y), levelled.
        let (a0, a1) = (lines.points[8], lines.points[9]);
        assert!((a0.y + 0.25).abs() < 1e-9 && (a1.y - 0.25).abs() < 1e-9);
        assert!((a0.z - a1.z).abs() < 1e-12);
        let w = find(&a, "values", 0);
        assert_eq!(w.text, "withers height 1.400 m");
        assert_eq!(w.pose.position, Point::from([0.5, 0.0, 0.70]));
        assert_eq!(find(&a, "values", 5).text, "chest width 0.500 m");
        // Not measured: no back-height or rump marker.
        assert!(!a.markers.iter().any(|k| k.ns == "values" && k.id == 2));
        assert!(!a.markers.iter().any(|k| k.ns == "rump"));
        // The girth loop is closed and marked as mirrored.
        let g = find(&a, "girth", 0);
        assert_eq!(g.type_, Marker::LINE_STRIP);
        assert_eq!(g.points.len(), 13);
        assert_eq!(g.points[0], g.points[12]);
        assert_eq!(g.color, MIRRORED_LOOP);
        assert_eq!(find(&a, "values", 7).text, "heart girth 1.900 m (mirrored)");
        // The summary is the track's estimate, above the highest landmark.
        let s = find(&a, "summary", 0);
        assert_eq!(
            s.text,
            "track-1 cattle: withers 1.410 m, hip n/a, length n/a, girth 1.910 m, ~531 kg (estimate), confidence 0.85, 12 view(s)"
        );
        assert!((s.pose.position.z - 1.80).abs() < 1e-9);
        // Every (ns, id) appears once.
        let mut keys: Vec<(&str, i32)> = a.markers.iter().map(|k| (k.ns.as_str(), k.id)).collect();
        keys.sort();
        let n = keys.len();
        keys.dedup();
        assert_eq!(keys.len(), n);
    }

    #[test]
    fn nothing_found_is_only_the_delete() {
        let mut m = cow();
        m.landmarks = Landmarks::default();
        m.girth = SectionLoop::default();
        m.axis.origin = [f64::NAN, 0.0];
        let a = measurement_markers(&m, &body(), &header(), Duration::default());
        assert_eq!(a.markers.len(), 1);
        assert_eq!(a.markers[0].action, Marker::DELETEALL);
    }
}
