//! An animal from a triangle mesh file (PLY or OBJ) and its sidecar, rendered by the
//! simulator in place of the generated animal and measured by the same ray casting
//! ([`super::truth::measure`]).
//!
//! The sidecar is a YAML file next to the mesh, named after it: `cow.ply` ->
//! `cow.animal.yaml` ([`sidecar_path`]). It says where the body frame is in mesh
//! coordinates, where the landmarks are in that frame, and which parts of the mesh are
//! the trunk (the truth measures the trunk only: the head, neck and legs are seen by the
//! camera but never measured):
//!
//! ```yaml
//! species: cattle          # optional: cattle or sheep; must then match the driver's
//! unit_m: 1.0              # metres per mesh unit (0.01 for a mesh in centimetres)
//! frame:                   # the body frame, in mesh coordinates
//!   origin: [0, 0, 0]      # the floor point under the torso centre
//!   forward: [1, 0, 0]     # the animal's heading (body +x)
//!   up: [0, 0, 1]          # body +z (body +y, the animal's left, is up x forward)
//! landmarks:               # body frame, metres (the fields of Landmarks)
//!   withers_x: 0.5
//!   hip_x: -0.6
//!   girth_x: 0.39
//!   shoulder_z: 1.02
//!   pin_z: 1.1
//!   region_half_length: 0.12
//!   region_half_width: 0.15
//! parts:                   # every part of the mesh in exactly one list
//!   trunk: [trunk]         # or `trunk: all` for a mesh that is all trunk
//!   head: [head]
//!   neck: [neck]
//!   legs: [leg_fl, leg_fr, leg_hl, leg_hr]
//! ```
//!
//! Parts are the mesh's OBJ groups (`g` / `o`) or the values of a PLY face property
//! `part` (named by `comment part N NAME` header lines, else by their number); see
//! [`super::mesh`]. The trunk should be a closed surface on its own (the parts may
//! overlap, as the generated animal's primitives do): the truth casts rays at the trunk
//! alone, and a ray through an opening where a leg was cut off would reach the far wall.
//! Each landmark the truth finds on the trunk must also be on the animal's outer
//! surface: one lying more than [`super::truth::HIDDEN_DEPTH`] inside the head, neck
//! or a leg (a neck that covers the chest's front at `shoulder_z`, say) is refused
//! with an error naming it, as no tape or camera could reach it there.

use super::barn::{Placement, Species};
use super::mesh::{MeshError, MeshFile, TriMesh};
use super::scene::{Label, Scene};
use super::shapes::{rot_z, Shape, Vec3};
use super::truth::{Body, BodyFrame, Landmarks};
use nalgebra::Matrix3;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use yaml_rust2::{Yaml, YamlLoader};

/// Why a mesh animal cannot be loaded.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshAnimalError {
    /// The mesh file is unreadable or malformed.
    #[error("{0}")]
    Mesh(#[from] MeshError),
    /// The sidecar is missing or wrong.
    #[error("sidecar {path}: {reason}")]
    Sidecar { path: String, reason: String },
}

/// A mesh animal in its body frame (metres): its parts with their labels, its
/// landmarks, and the species its sidecar names.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshAnimal {
    pub species: Option<Species>,
    pub parts: Vec<(Label, Arc<TriMesh>)>,
    pub landmarks: Landmarks,
}

/// The sidecar file of a mesh: the same directory and stem, `.animal.yaml`.
pub fn sidecar_path(mesh: &Path) -> PathBuf {
    let stem = mesh
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    mesh.with_file_name(format!("{stem}.animal.yaml"))
}

/// The parsed sidecar.
#[derive(Debug, Clone, PartialEq)]
pub struct Sidecar {
    pub species: Option<Species>,
    pub unit_m: f64,
    pub origin: Vec3,
    pub forward: Vec3,
    pub up: Vec3,
    pub landmarks: Landmarks,
    /// `None`: `trunk: all`.
    pub trunk: Option<Vec<String>>,
    pub head: Vec<String>,
    pub neck: Vec<String>,
    pub legs: Vec<String>,
}

impl Sidecar {
    /// Parses sidecar text; errors name the key.
    pub fn parse(text: &str) -> Result<Sidecar, String> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| format!("not YAML: {e}"))?;
        let doc = docs.first().ok_or("the file is empty")?;
        let Yaml::Hash(top) = doc else {
            return Err("must be a mapping (species, unit_m, frame, landmarks, parts)".into());
        };
        const KEYS: [&str; 5] = ["species", "unit_m", "frame", "landmarks", "parts"];
        for k in top.keys() {
            let name = k.as_str().unwrap_or("?");
            if !KEYS.contains(&name) {
                return Err(format!("unknown key '{name}' (known: {})", KEYS.join(", ")));
            }
        }
        let number = |y: &Yaml, key: &str| -> Result<f64, String> {
            match y {
                Yaml::Real(_) | Yaml::Integer(_) => y
                    .as_f64()
                    .or_else(|| y.as_i64().map(|i| i as f64))
                    .filter(|v| v.is_finite())
                    .ok_or_else(|| format!("'{key}' must be a finite number")),
                Yaml::BadValue => Err(format!("'{key}' is missing")),
                _ => Err(format!("'{key}' must be a number")),
            }
        };
        let vector = |y: &Yaml, key: &str| -> Result<Vec3, String> {
            match y {
                Yaml::Array(a) if a.len() == 3 => Ok(Vec3::new(
                    number(&a[0], key)?,
                    number(&a[1], key)?,
                    number(&a[2], key)?,
                )),
                Yaml::BadValue => Err(format!("'{key}' is missing")),
                _ => Err(format!("'{key}' must be a list of 3 numbers")),
            }
        };
        let species = match &doc["species"] {
            Yaml::BadValue | Yaml::Null => None,
            Yaml::String(s) => Some(
                s.parse::<Species>()
                    .map_err(|e| format!("'species': {e}"))?,
            ),
            _ => return Err("'species' must be cattle or sheep".into()),
        };
        let unit_m = match &doc["unit_m"] {
            Yaml::BadValue => 1.0,
            y => number(y, "unit_m")?,
        };
        if unit_m <= 0.0 {
            return Err(format!("'unit_m' must be > 0, got {unit_m}"));
        }
        let frame = &doc["frame"];
        let origin = vector(&frame["origin"], "frame.origin")?;
        let forward = vector(&frame["forward"], "frame.forward")?;
        let up = vector(&frame["up"], "frame.up")?;
        if up.norm() == 0.0 || forward.cross(&up).norm() < 1e-9 * forward.norm() * up.norm() {
            return Err("'frame.forward' and 'frame.up' must be non-zero and not parallel".into());
        }
        let lm = &doc["landmarks"];
        let l = |key: &str| number(&lm[key], &format!("landmarks.{key}"));
        let landmarks = Landmarks {
            withers_x: l("withers_x")?,
            hip_x: l("hip_x")?,
            girth_x: l("girth_x")?,
            shoulder_z: l("shoulder_z")?,
            pin_z: l("pin_z")?,
            region_half_length: l("region_half_length")?,
            region_half_width: l("region_half_width")?,
        };
        if landmarks.region_half_length <= 0.0 || landmarks.region_half_width <= 0.0 {
            return Err(
                "'landmarks.region_half_length' and 'region_half_width' must be > 0".into(),
            );
        }
        let parts = &doc["parts"];
        let names = |key: &str| -> Result<Vec<String>, String> {
            match &parts[key] {
                Yaml::BadValue | Yaml::Null => Ok(Vec::new()),
                Yaml::String(s) => Ok(vec![s.clone()]),
                Yaml::Integer(i) => Ok(vec![i.to_string()]),
                Yaml::Array(a) => a
                    .iter()
                    .map(|v| match v {
                        Yaml::String(s) => Ok(s.clone()),
                        Yaml::Integer(i) => Ok(i.to_string()),
                        _ => Err(format!("'parts.{key}' must list part names")),
                    })
                    .collect(),
                _ => Err(format!("'parts.{key}' must be a list of part names")),
            }
        };
        if let Yaml::Hash(h) = parts {
            for k in h.keys() {
                let name = k.as_str().unwrap_or("?");
                if !["trunk", "head", "neck", "legs"].contains(&name) {
                    return Err(format!(
                        "unknown key 'parts.{name}' (known: trunk, head, neck, legs)"
                    ));
                }
            }
        } else {
            return Err("'parts' is missing (it must say which parts are the trunk)".into());
        }
        let trunk = names("trunk")?;
        let trunk = if trunk == ["all"] { None } else { Some(trunk) };
        if trunk.as_ref().is_some_and(|t| t.is_empty()) {
            return Err("'parts.trunk' must name at least one part (or be 'all')".into());
        }
        Ok(Sidecar {
            species,
            unit_m,
            origin,
            forward,
            up,
            landmarks,
            trunk,
            head: names("head")?,
            neck: names("neck")?,
            legs: names("legs")?,
        })
    }

    /// `body_from_mesh`: the rotation taking mesh directions to body directions.
    fn rotation(&self) -> Matrix3<f64> {
        let z = self.up.normalize();
        let x = (self.forward - z * self.forward.dot(&z)).normalize();
        let y = z.cross(&x);
        Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()])
    }
}

impl MeshAnimal {
    /// Loads `mesh` and its sidecar ([`sidecar_path`]).
    pub fn load(mesh: &Path) -> Result<MeshAnimal, MeshAnimalError> {
        let file = MeshFile::read(mesh)?;
        let side = sidecar_path(mesh);
        let sidecar_err = |reason: String| MeshAnimalError::Sidecar {
            path: side.display().to_string(),
            reason,
        };
        let text = std::fs::read_to_string(&side).map_err(|e| {
            sidecar_err(format!(
                "{e} (a mesh animal needs its landmarks and trunk parts there)"
            ))
        })?;
        let sidecar = Sidecar::parse(&text).map_err(sidecar_err)?;
        MeshAnimal::new(&file, &sidecar).map_err(|e| match e {
            MeshAnimalError::Sidecar { reason, .. } => sidecar_err(reason),
            e => e,
        })
    }

    /// The animal of mesh `file` described by `sidecar`.
    pub fn new(file: &MeshFile, sidecar: &Sidecar) -> Result<MeshAnimal, MeshAnimalError> {
        let err = |reason: String| MeshAnimalError::Sidecar {
            path: String::new(),
            reason,
        };
        let rot = sidecar.rotation();
        let to_body = |p: &Vec3| rot * (p - sidecar.origin) * sidecar.unit_m;
        let mut labels: Vec<Option<Label>> = vec![None; file.part_names.len()];
        let assign = |labels: &mut Vec<Option<Label>>,
                      names: &[String],
                      label: Label,
                      key: &str|
         -> Result<(), MeshAnimalError> {
            for n in names {
                let i = file
                    .part_index(n)
                    .map_err(|e| err(format!("'parts.{key}': {e}")))?;
                if labels[i as usize].is_some() {
                    return Err(err(format!("part '{n}' is listed twice")));
                }
                labels[i as usize] = Some(label);
            }
            Ok(())
        };
        match &sidecar.trunk {
            None => {
                if !(sidecar.head.is_empty() && sidecar.neck.is_empty() && sidecar.legs.is_empty())
                {
                    return Err(err(
                        "'parts.trunk: all' leaves no part for head, neck or legs".into(),
                    ));
                }
                labels.iter_mut().for_each(|l| *l = Some(Label::Torso));
            }
            Some(t) => assign(&mut labels, t, Label::Torso, "trunk")?,
        }
        assign(&mut labels, &sidecar.head, Label::Head, "head")?;
        assign(&mut labels, &sidecar.neck, Label::Neck, "neck")?;
        assign(&mut labels, &sidecar.legs, Label::Leg, "legs")?;
        if let Some(i) = labels.iter().position(Option::is_none) {
            return Err(err(format!(
                "part '{}' of the mesh is in no list of 'parts' (trunk, head, neck, legs)",
                file.part_names[i]
            )));
        }
        let vertices: Vec<Vec3> = file.vertices.iter().map(to_body).collect();
        let mut parts = Vec::new();
        for label in [Label::Torso, Label::Head, Label::Neck, Label::Leg] {
            let ids: Vec<u32> = (0..labels.len() as u32)
                .filter(|&i| labels[i as usize] == Some(label))
                .collect();
            if ids.is_empty() {
                continue;
            }
            let tris: Vec<[u32; 3]> = file
                .triangles
                .iter()
                .zip(&file.parts)
                .filter(|(_, p)| ids.contains(p))
                .map(|(t, _)| *t)
                .collect();
            parts.push((label, Arc::new(TriMesh::new(vertices.clone(), tris)?)));
        }
        Ok(MeshAnimal {
            species: sidecar.species,
            parts,
            landmarks: sidecar.landmarks,
        })
    }

    /// The animal stretched by `factors` along body x (length), y (width) and z
    /// (height), landmarks with it.
    pub fn stretched(&self, factors: Vec3) -> Result<MeshAnimal, MeshError> {
        let parts = self
            .parts
            .iter()
            .map(|(label, m)| Ok((*label, Arc::new(m.map(|p| p.component_mul(&factors))?))))
            .collect::<Result<_, MeshError>>()?;
        let lm = &self.landmarks;
        Ok(MeshAnimal {
            species: self.species,
            parts,
            landmarks: Landmarks {
                withers_x: lm.withers_x * factors.x,
                hip_x: lm.hip_x * factors.x,
                girth_x: lm.girth_x * factors.x,
                shoulder_z: lm.shoulder_z * factors.z,
                pin_z: lm.pin_z * factors.z,
                region_half_length: lm.region_half_length * factors.x,
                region_half_width: lm.region_half_width * factors.y,
            },
        })
    }

    /// The animal without its head and neck.
    pub fn headless(&self) -> MeshAnimal {
        MeshAnimal {
            parts: self
                .parts
                .iter()
                .filter(|(l, _)| !matches!(l, Label::Head | Label::Neck))
                .cloned()
                .collect(),
            ..self.clone()
        }
    }
}

/// Adds `animal` at `placement` and returns its [`Body`].
pub fn add_mesh_animal(
    scene: &mut Scene,
    species: Species,
    animal: &MeshAnimal,
    placement: &Placement,
) -> Body {
    let turn = rot_z(placement.yaw_deg);
    let origin = Vec3::new(placement.x, placement.y, 0.0);
    let first = scene.objects().len();
    for (label, mesh) in &animal.parts {
        scene.add(Shape::mesh(Arc::clone(mesh), turn, origin), *label);
    }
    Body {
        species,
        frame: BodyFrame {
            origin,
            yaw_deg: placement.yaw_deg,
        },
        landmarks: animal.landmarks,
        parts: (first..scene.objects().len()).collect(),
    }
}
