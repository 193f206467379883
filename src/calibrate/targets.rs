//! The calibration target description: what the user placed in front of the camera, and
//! where, in the camera's optical frame. The truth `calibrate` compares with comes from
//! this file alone.
//!
//! # Format (`livestock_perception/calibration_targets`, version 1)
//! ```yaml
//! format: livestock_perception/calibration_targets
//! version: 1
//! frame_id: camera_optical_frame  # optional; when given, the clouds must carry it
//! targets:
//!   - name: sphere_a              # unique
//!     kind: sphere
//!     center_m: [-0.9, -0.15, 1.65]   # optical frame: x right, y down, z forward
//!     radius_m: 0.15
//!   - name: cube_a
//!     kind: cube
//!     center_m: [-0.3, 1.05, 2.65]
//!     side_m: 0.3
//!     rotation_deg: [0, 0, 0]     # optional: the cube's axes in the optical frame,
//!                                 # R = Rz(yaw) Ry(pitch) Rx(roll), [roll, pitch, yaw]
//! ```
//! A cube is measured on its front face: of its six faces, the one whose outward normal
//! points most toward the camera.

use nalgebra::{Matrix3, Rotation3, Vector3};
use std::path::{Path, PathBuf};
use thiserror::Error;
use yaml_rust2::{Yaml, YamlLoader};

/// The `format` key of a target description.
pub const FORMAT: &str = "livestock_perception/calibration_targets";
/// The version this code reads.
pub const VERSION: i64 = 1;

/// What is wrong with a target description.
#[derive(Debug, Error, Clone, PartialEq)]
#[error("calibration targets {path}: {reason}")]
pub struct TargetsError {
    pub path: PathBuf,
    pub reason: String,
}

/// The geometry of one target (optical frame, metres).
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    Sphere {
        center: Vector3<f64>,
        radius_m: f64,
    },
    Cube {
        center: Vector3<f64>,
        side_m: f64,
        /// Columns: the cube's axes in the optical frame.
        axes: Matrix3<f64>,
    },
}

/// A cube's face: a square of half side `half_m` around `center`, outward `normal`,
/// spanned by the unit vectors `e1`, `e2`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Face {
    pub center: Vector3<f64>,
    pub normal: Vector3<f64>,
    pub e1: Vector3<f64>,
    pub e2: Vector3<f64>,
    pub half_m: f64,
}

impl Face {
    /// Where the ray from the optical centre along unit `u` crosses the face's plane, if
    /// it meets the face from the front within `fraction` of its half side.
    pub fn hit(&self, u: &Vector3<f64>, fraction: f64) -> Option<f64> {
        let denom = self.normal.dot(u);
        if denom >= 0.0 {
            return None;
        }
        let t = self.normal.dot(&self.center) / denom;
        if t.is_nan() || t <= 0.0 {
            return None;
        }
        let d = u * t - self.center;
        let h = self.half_m * fraction;
        (d.dot(&self.e1).abs() <= h && d.dot(&self.e2).abs() <= h).then_some(t)
    }
}

/// One calibration target.
#[derive(Debug, Clone, PartialEq)]
pub struct Target {
    pub name: String,
    pub shape: Shape,
}

impl Target {
    /// `sphere` or `cube`.
    pub fn kind(&self) -> &'static str {
        match self.shape {
            Shape::Sphere { .. } => "sphere",
            Shape::Cube { .. } => "cube",
        }
    }

    /// A cube's front face (`None` for a sphere).
    pub fn front_face(&self) -> Option<Face> {
        let Shape::Cube {
            center,
            side_m,
            axes,
        } = &self.shape
        else {
            return None;
        };
        let toward = center.normalize();
        let mut best: Option<(f64, usize, f64)> = None;
        for k in 0..3 {
            for sign in [1.0, -1.0] {
                let n = axes.column(k) * sign;
                let facing = n.dot(&toward);
                if best.is_none_or(|(f, _, _)| facing < f) {
                    best = Some((facing, k, sign));
                }
            }
        }
        let (_, k, sign) = best?;
        let normal = axes.column(k).into_owned() * sign;
        Some(Face {
            center: center + normal * (0.5 * side_m),
            normal,
            e1: axes.column((k + 1) % 3).into_owned(),
            e2: axes.column((k + 2) % 3).into_owned(),
            half_m: 0.5 * side_m,
        })
    }

    /// The true range along unit ray `u` to the target's measured surface (a sphere's
    /// near side, a cube's front face) when the ray meets it within `fraction` of its
    /// size (a sphere of radius `fraction * radius`, a face of `fraction` of its side).
    pub fn range_along(&self, u: &Vector3<f64>, fraction: f64) -> Option<f64> {
        match &self.shape {
            Shape::Sphere { center, radius_m } => {
                let b = u.dot(center);
                let off_sq = center.norm_squared() - b * b;
                let r = radius_m * fraction;
                if b <= 0.0 || off_sq > r * r {
                    return None;
                }
                let disc = b * b - (center.norm_squared() - radius_m * radius_m);
                let t = b - disc.max(0.0).sqrt();
                (t > 0.0).then_some(t)
            }
            Shape::Cube { .. } => self.front_face()?.hit(u, fraction),
        }
    }

    /// The range from the optical centre to the target's measured surface along the line
    /// to its centre (a sphere) or its front face's centre (a cube).
    pub fn nominal_range_m(&self) -> f64 {
        match &self.shape {
            Shape::Sphere { center, radius_m } => center.norm() - radius_m,
            Shape::Cube { .. } => self.front_face().map_or(f64::NAN, |f| f.center.norm()),
        }
    }
}

/// A target description file.
#[derive(Debug, Clone, PartialEq)]
pub struct Targets {
    /// The frame the positions are in, when the file names one.
    pub frame_id: Option<String>,
    pub targets: Vec<Target>,
}

impl Targets {
    /// Reads a target description (see the module documentation).
    pub fn read(path: &Path) -> Result<Targets, TargetsError> {
        let text = std::fs::read_to_string(path).map_err(|e| TargetsError {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
        Targets::parse(&text).map_err(|reason| TargetsError {
            path: path.to_path_buf(),
            reason,
        })
    }

    /// Parses the text of a target description; the error says what is wrong.
    pub fn parse(text: &str) -> Result<Targets, String> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| e.to_string())?;
        let Some(Yaml::Hash(map)) = docs.first() else {
            return Err("not a YAML mapping".into());
        };
        check_keys(
            map,
            &["format", "version", "frame_id", "targets"],
            "the file",
        )?;
        let get = |k: &str| map.get(&Yaml::String(k.into()));
        if get("format").and_then(Yaml::as_str) != Some(FORMAT) {
            return Err(format!("format must be '{FORMAT}'"));
        }
        match get("version").and_then(Yaml::as_i64) {
            Some(VERSION) => {}
            other => {
                return Err(format!(
                    "version {other:?} is not supported (this build reads version {VERSION})"
                ))
            }
        }
        let frame_id = match get("frame_id") {
            None => None,
            Some(Yaml::String(s)) => Some(s.clone()),
            Some(v) => return Err(format!("frame_id must be a string, got {v:?}")),
        };
        let Some(Yaml::Array(items)) = get("targets") else {
            return Err("targets must be a list of targets".into());
        };
        let mut targets: Vec<Target> = Vec::new();
        for (i, item) in items.iter().enumerate() {
            let t = parse_target(item).map_err(|e| format!("target {}: {e}", i + 1))?;
            if targets.iter().any(|o| o.name == t.name) {
                return Err(format!(
                    "target {}: the name '{}' is used twice",
                    i + 1,
                    t.name
                ));
            }
            targets.push(t);
        }
        if targets.is_empty() {
            return Err("targets is empty".into());
        }
        Ok(Targets { frame_id, targets })
    }
}

fn check_keys(map: &yaml_rust2::yaml::Hash, known: &[&str], what: &str) -> Result<(), String> {
    for key in map.keys() {
        match key.as_str() {
            Some(k) if known.contains(&k) => {}
            _ => {
                return Err(format!(
                    "unknown key {key:?} in {what} (known: {})",
                    known.join(", ")
                ))
            }
        }
    }
    Ok(())
}

fn number(v: &Yaml) -> Option<f64> {
    crate::filter::range_correction::yaml_f64(v).filter(|x| x.is_finite())
}

fn vector(map: &yaml_rust2::yaml::Hash, key: &str) -> Result<Vector3<f64>, String> {
    match map.get(&Yaml::String(key.into())) {
        Some(Yaml::Array(v)) if v.len() == 3 => {
            let xs: Option<Vec<f64>> = v.iter().map(number).collect();
            let xs = xs.ok_or_else(|| format!("{key} must be three finite numbers"))?;
            Ok(Vector3::new(xs[0], xs[1], xs[2]))
        }
        None => Err(format!("{key} is missing")),
        Some(v) => Err(format!("{key} must be [x, y, z] in metres, got {v:?}")),
    }
}

fn positive(map: &yaml_rust2::yaml::Hash, key: &str) -> Result<f64, String> {
    match map.get(&Yaml::String(key.into())).map(|v| (v, number(v))) {
        Some((_, Some(x))) if x > 0.0 => Ok(x),
        Some((v, _)) => Err(format!("{key} must be a number > 0, got {v:?}")),
        None => Err(format!("{key} is missing")),
    }
}

fn parse_target(item: &Yaml) -> Result<Target, String> {
    let Yaml::Hash(map) = item else {
        return Err("not a mapping".into());
    };
    let name = match map.get(&Yaml::String("name".into())) {
        Some(Yaml::String(s)) if !s.is_empty() => s.clone(),
        _ => return Err("name is missing (a non-empty string)".into()),
    };
    let kind = map
        .get(&Yaml::String("kind".into()))
        .and_then(Yaml::as_str)
        .unwrap_or("");
    let shape = match kind {
        "sphere" => {
            check_keys(map, &["name", "kind", "center_m", "radius_m"], &name)?;
            Shape::Sphere {
                center: vector(map, "center_m")?,
                radius_m: positive(map, "radius_m")?,
            }
        }
        "cube" => {
            check_keys(
                map,
                &["name", "kind", "center_m", "side_m", "rotation_deg"],
                &name,
            )?;
            let [roll, pitch, yaw] = if map.contains_key(&Yaml::String("rotation_deg".into())) {
                let v = vector(map, "rotation_deg")?;
                [v.x, v.y, v.z].map(f64::to_radians)
            } else {
                [0.0; 3]
            };
            Shape::Cube {
                center: vector(map, "center_m")?,
                side_m: positive(map, "side_m")?,
                axes: Rotation3::from_euler_angles(roll, pitch, yaw).into_inner(),
            }
        }
        other => {
            return Err(format!(
                "{name}: kind '{other}' is unknown (sphere or cube)"
            ))
        }
    };
    let t = Target { name, shape };
    let r = t.nominal_range_m();
    if r.is_nan() || r <= 0.0 || t.shape_center().z <= 0.0 {
        return Err(format!(
            "{}: its surface must be in front of the camera (z > 0), got a range of {r:.3} m",
            t.name
        ));
    }
    Ok(t)
}

impl Target {
    fn shape_center(&self) -> Vector3<f64> {
        match &self.shape {
            Shape::Sphere { center, .. } | Shape::Cube { center, .. } => *center,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const FILE: &str = "format: livestock_perception/calibration_targets
version: 1
frame_id: camera_optical_frame
targets:
  - name: s
    kind: sphere
    center_m: [0.0, 0.0, 2.15]
    radius_m: 0.15
  - name: c
    kind: cube
    center_m: [0, 0, 3.15]
    side_m: 0.3
";

    #[test]
    fn ranges_along_rays_are_the_surfaces() {
        let t = Targets::parse(FILE).expect("valid");
        assert_eq!(t.frame_id.as_deref(), Some("camera_optical_frame"));
        let z = Vector3::z();
        let s = &t.targets[0];
        assert!((s.range_along(&z, 1.0).expect("hit") - 2.0).abs() < 1e-12);
        assert!((s.nominal_range_m() - 2.0).abs() < 1e-12);
        // A ray 0.1 m off the centre at 2.15 m meets the sphere within 0.8 r = 0.12 m.
        let u = Vector3::new(0.1, 0.0, 2.15).normalize();
        assert!(s.range_along(&u, 0.8).is_some());
        assert!(s.range_along(&u, 0.6).is_none());
        let c = &t.targets[1];
        assert_eq!(c.kind(), "cube");
        let f = c.front_face().expect("cube");
        assert!(
            (f.normal + z).norm() < 1e-12,
            "front face looks at the camera"
        );
        assert!((c.range_along(&z, 1.0).expect("hit") - 3.0).abs() < 1e-12);
        let u = Vector3::new(0.14, 0.0, 3.0).normalize();
        assert!((c.range_along(&u, 1.0).expect("hit") - 3.0 / u.z).abs() < 1e-12);
        assert!(c.range_along(&u, 0.8).is_none());
    }

    #[test]
    fn a_turned_cube_shows_the_face_nearest_the_camera() {
        let text = FILE.replace("side_m: 0.3", "side_m: 0.3\n    rotation_deg: [0, 180, 0]");
        let t = Targets::parse(&text).expect("valid");
        let f = t.targets[1].front_face().expect("cube");
        assert!((f.normal + Vector3::z()).norm() < 1e-9);
        let text = FILE.replace("side_m: 0.3", "side_m: 0.3\n    rotation_deg: [0, 30, 0]");
        let t = Targets::parse(&text).expect("valid");
        let f = t.targets[1].front_face().expect("cube");
        assert!(
            (f.normal.z + 30f64.to_radians().cos()).abs() < 1e-9,
            "{f:?}"
        );
    }

    #[test]
    fn bad_descriptions_are_named() {
        let cases = [
            (FILE.replace("version: 1", "version: 3"), "version"),
            (FILE.replace("format: livestock", "format: x"), "format"),
            (FILE.replace("radius_m: 0.15", "radius_m: -1"), "radius_m"),
            (
                FILE.replace("radius_m: 0.15", "radius: 0.15"),
                "unknown key",
            ),
            (FILE.replace("kind: cube", "kind: cone"), "cone"),
            (FILE.replace("name: c", "name: s"), "twice"),
            (FILE.replace("[0, 0, 3.15]", "[0, 0, -3]"), "in front"),
            (FILE.replace("[0, 0, 3.15]", "[0, 0]"), "center_m"),
            (FILE.replace("frame_id", "frame"), "unknown key"),
        ];
        for (text, want) in cases {
            let e = Targets::parse(&text).expect_err(want);
            assert!(e.contains(want), "{want}: {e}");
        }
        let e = Targets::read(Path::new("no_such_targets.yaml")).expect_err("missing");
        assert!(e.to_string().contains("no_such_targets.yaml"));
    }
}
