//! A rig of cameras stitched into one model: the transport-free part of `icp_stitcher`'s
//! rig mode.
//!
//! [`RigStitcher`] takes the clouds of N camera streams (each in its camera's frame,
//! named by `header.frame_id`) and the cameras' extrinsics (`world_from_camera`, from
//! `/tf_static` or an [`Extrinsics`] YAML file), pairs the clouds by stamp
//! ([`ApproximateSync`]), and stitches each complete set: every view moved into the
//! world by its extrinsics, cropped to a world box (keep the floor: it holds the views
//! together), refined by ICP onto the views before it ([`refine_views`]), merged, cut
//! below a height (the floor out), thinned by a voxel grid and smoothed by moving least
//! squares. A view whose registration fails, or whose correction is larger than the
//! extrinsics can be off, is reported and left out of the model.

use super::stitch::{thin, ApproximateSync, StitchError};
use super::{moving_least_squares, IcpParams, MlsParams, RegisterError};
use crate::cloud::Cloud;
use crate::msg::TfMessage;
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use std::collections::{BTreeMap, VecDeque};
use std::path::Path;
use yaml_rust2::{Yaml, YamlLoader};

/// The rig stitcher's parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct RigParams {
    /// Number of camera streams.
    pub streams: usize,
    /// Clouds whose stamps lie within this are one set, ns.
    pub tolerance_ns: i64,
    /// The world frame: the parent frame of the extrinsics, the model's frame.
    pub world_frame: String,
    /// World-frame box `[x_min, x_max, y_min, y_max, z_min, z_max]` every view is cropped
    /// to before registration (the floor and walls out, the animal in).
    pub crop: [f64; 6],
    /// Points of the merged model below this world z are dropped before smoothing (the
    /// floor: it helps registration, it is not the animal), m.
    pub model_min_z: f64,
    /// A view whose ICP correction is larger (translation, m; rotation, degrees) is left
    /// out: extrinsics are known to within a little, and a large "correction" means ICP
    /// slid to a wrong fit.
    pub max_correction: (f64, f64),
    pub icp: IcpParams,
    pub voxel_leaf_m: f64,
    pub mls: MlsParams,
}

/// A stitched set.
#[derive(Debug, Clone, PartialEq)]
pub struct RigOutput {
    /// The model, world frame, stamped with the newest stamp of the set.
    pub model: Cloud,
    /// Per stream after the first: the ICP correction applied, or why the view was left
    /// out.
    pub views: Vec<ViewReport>,
}

/// What happened to one view of a set.
#[derive(Debug, Clone, PartialEq)]
pub enum ViewReport {
    /// The reference view (the first stream): merged as its extrinsics place it.
    Reference { points: usize },
    /// Refined by ICP and merged; the correction's size.
    Merged {
        points: usize,
        correction_m: f64,
        correction_deg: f64,
    },
    /// Registration failed: left out.
    Skipped(RegisterError),
}

/// Why the stitcher could not build a model from a set.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum RigError {
    #[error("no extrinsics for frame '{0}' yet (from /tf_static or the extrinsics file)")]
    NoExtrinsics(String),
    #[error("stream {0} does not exist")]
    NoStream(usize),
    #[error("stream {stream}'s cloud has {points} points in the crop box: nothing to register")]
    EmptyView { stream: usize, points: usize },
    #[error(transparent)]
    Stitch(#[from] StitchError),
}

/// Pairs and stitches the clouds of a rig (see the module documentation).
pub struct RigStitcher {
    params: RigParams,
    sync: ApproximateSync<Cloud>,
    /// `world_from_camera` by camera frame.
    extrinsics: BTreeMap<String, Isometry3<f64>>,
    /// Sets that waited for extrinsics (oldest first).
    waiting: VecDeque<Vec<Cloud>>,
}

/// Sets held at most while extrinsics are missing.
const MAX_WAITING: usize = 4;

impl RigStitcher {
    pub fn new(params: RigParams) -> Result<RigStitcher, StitchError> {
        params.icp.validate()?;
        Ok(RigStitcher {
            sync: ApproximateSync::new(params.streams, params.tolerance_ns, 8),
            params,
            extrinsics: BTreeMap::new(),
            waiting: VecDeque::new(),
        })
    }

    /// Sets extrinsics (`world_from_camera`) of camera frames, e.g. from a file.
    pub fn set_extrinsics(&mut self, extrinsics: &BTreeMap<String, Isometry3<f64>>) {
        self.extrinsics
            .extend(extrinsics.iter().map(|(k, v)| (k.clone(), *v)));
    }

    /// The extrinsics known now.
    pub fn extrinsics(&self) -> &BTreeMap<String, Isometry3<f64>> {
        &self.extrinsics
    }

    /// Takes the transforms of a `/tf_static` message whose parent is the world frame.
    /// Returns the camera frames learned and the transforms ignored (another parent, or
    /// not a rigid transform), with why.
    pub fn add_transforms(&mut self, msg: &TfMessage) -> (Vec<String>, Vec<String>) {
        let (mut learned, mut ignored) = (Vec::new(), Vec::new());
        for t in &msg.transforms {
            if t.header.frame_id.trim_start_matches('/') != self.params.world_frame {
                ignored.push(format!(
                    "{} -> {}: parent is not {}",
                    t.header.frame_id, t.child_frame_id, self.params.world_frame
                ));
                continue;
            }
            match t.transform.to_isometry() {
                Some(iso) => {
                    self.extrinsics.insert(t.child_frame_id.clone(), iso);
                    learned.push(t.child_frame_id.clone());
                }
                None => ignored.push(format!(
                    "{} -> {}: not a rigid transform",
                    t.header.frame_id, t.child_frame_id
                )),
            }
        }
        (learned, ignored)
    }

    /// Adds a cloud of `stream`. When it completes a set whose extrinsics are all known,
    /// the set is stitched; a set whose extrinsics are not known yet waits (up to a few
    /// sets) for [`RigStitcher::retry`].
    pub fn add_cloud(
        &mut self,
        stream: usize,
        cloud: Cloud,
    ) -> Result<Option<RigOutput>, RigError> {
        if stream >= self.params.streams {
            return Err(RigError::NoStream(stream));
        }
        let Some(set) = self.sync.push(stream, cloud.stamp_ns, cloud) else {
            return Ok(None);
        };
        let set: Vec<Cloud> = set.into_iter().map(|(_, c)| c).collect();
        if let Some(frame) = self.missing_frame(&set) {
            self.waiting.push_back(set);
            while self.waiting.len() > MAX_WAITING {
                self.waiting.pop_front();
            }
            return Err(RigError::NoExtrinsics(frame));
        }
        self.stitch(&set).map(Some)
    }

    /// Stitches the waiting sets whose extrinsics are now known (after new transforms).
    pub fn retry(&mut self) -> Vec<Result<RigOutput, RigError>> {
        let mut done = Vec::new();
        let mut still = VecDeque::new();
        while let Some(set) = self.waiting.pop_front() {
            if self.missing_frame(&set).is_some() {
                still.push_back(set);
            } else {
                done.push(self.stitch(&set));
            }
        }
        self.waiting = still;
        done
    }

    fn missing_frame(&self, set: &[Cloud]) -> Option<String> {
        set.iter()
            .map(|c| c.frame_id.trim_start_matches('/').to_string())
            .find(|f| !self.extrinsics.contains_key(f))
    }

    fn stitch(&self, set: &[Cloud]) -> Result<RigOutput, RigError> {
        let mut world_views = Vec::with_capacity(set.len());
        for (k, cloud) in set.iter().enumerate() {
            let frame = cloud.frame_id.trim_start_matches('/');
            let pose = self
                .extrinsics
                .get(frame)
                .ok_or_else(|| RigError::NoExtrinsics(frame.to_string()))?;
            let points = crop_world(cloud.points(), pose, &self.params.crop);
            if points.len() < 3 {
                return Err(RigError::EmptyView {
                    stream: k,
                    points: points.len(),
                });
            }
            world_views.push(points);
        }
        let (merged, corrections) = refine_views(
            &world_views,
            &self.params.icp,
            Some(self.params.max_correction),
        )?;
        let min_z = self.params.model_min_z as f32;
        let kept: Vec<[f32; 3]> = merged.into_iter().filter(|p| p[2] >= min_z).collect();
        if kept.len() < 3 {
            return Err(RigError::EmptyView {
                stream: 0,
                points: kept.len(),
            });
        }
        let thinned = thin(kept, self.params.voxel_leaf_m).map_err(StitchError::from)?;
        let smoothed =
            moving_least_squares(&thinned, &self.params.mls).map_err(StitchError::from)?;
        let mut reports = vec![ViewReport::Reference {
            points: world_views[0].len(),
        }];
        for (k, c) in corrections.iter().enumerate() {
            reports.push(match c {
                Ok(iso) => ViewReport::Merged {
                    points: world_views[k + 1].len(),
                    correction_m: iso.translation.vector.norm(),
                    correction_deg: iso.rotation.angle().to_degrees(),
                },
                Err(e) => ViewReport::Skipped(e.clone()),
            });
        }
        let stamp = set.iter().map(|c| c.stamp_ns).max().unwrap_or(0);
        Ok(RigOutput {
            model: Cloud::new(smoothed.points).with_header(self.params.world_frame.clone(), stamp),
            views: reports,
        })
    }
}

/// Per view after the first: the ICP correction applied, or why the view was left out.
pub type Corrections = Vec<Result<Isometry3<f64>, RegisterError>>;

/// ICP refinement of given poses: `views` are already in one world frame by their
/// poses; each view after the first is registered by ICP onto the views merged before it
/// (guess: the identity) and merged moved by the correction found. A view whose
/// registration fails, or whose correction exceeds `max_correction` (translation m,
/// rotation degrees), is left out. Returns the merged points and, per view after the
/// first, the correction (`world_from_world_as_posed`) or why it failed.
pub fn refine_views(
    views: &[Vec<[f32; 3]>],
    icp: &IcpParams,
    max_correction: Option<(f64, f64)>,
) -> Result<(Vec<[f32; 3]>, Corrections), StitchError> {
    icp.validate()?;
    let mut merged: Vec<[f32; 3]> = Vec::new();
    let mut corrections = Vec::new();
    for (k, view) in views.iter().enumerate() {
        let finite: Vec<[f32; 3]> = view
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .copied()
            .collect();
        if k == 0 {
            merged = finite;
            continue;
        }
        if merged.len() < 3 {
            corrections.push(Err(RegisterError::TooFewPoints {
                cloud: "target",
                points: merged.len(),
                needed: 3,
            }));
            continue;
        }
        let target = super::Target::new(&merged, icp)?;
        match super::register_to(&finite, &target, &Isometry3::identity(), icp) {
            Ok(r)
                if max_correction.is_some_and(|(m, deg)| {
                    r.target_from_source.translation.vector.norm() > m
                        || r.target_from_source.rotation.angle().to_degrees() > deg
                }) =>
            {
                let (m, deg) = max_correction.unwrap_or_default();
                corrections.push(Err(RegisterError::Diverged {
                    iteration: r.iterations,
                    reason: format!(
                        "the correction ({:.1} mm, {:.2} degrees) exceeds the {:.1} mm, {deg:.2} degrees the given pose may be off",
                        r.target_from_source.translation.vector.norm() * 1e3,
                        r.target_from_source.rotation.angle().to_degrees(),
                        m * 1e3
                    ),
                }));
            }
            Ok(r) => {
                let t = r.target_from_source;
                merged.extend(finite.iter().map(|p| {
                    let q = t.transform_point(&nalgebra::Point3::new(
                        f64::from(p[0]),
                        f64::from(p[1]),
                        f64::from(p[2]),
                    ));
                    [q.x as f32, q.y as f32, q.z as f32]
                }));
                corrections.push(Ok(t));
            }
            Err(e) => corrections.push(Err(e)),
        }
    }
    Ok((merged, corrections))
}

/// The finite points of a camera-frame cloud moved into the world and kept inside `crop`.
pub fn crop_world(
    points: &[[f32; 3]],
    world_from_camera: &Isometry3<f64>,
    crop: &[f64; 6],
) -> Vec<[f32; 3]> {
    points
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .filter_map(|p| {
            let q = world_from_camera.transform_point(&nalgebra::Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            let inside = (crop[0]..=crop[1]).contains(&q.x)
                && (crop[2]..=crop[3]).contains(&q.y)
                && (crop[4]..=crop[5]).contains(&q.z);
            inside.then_some([q.x as f32, q.y as f32, q.z as f32])
        })
        .collect()
}

/// Extrinsics read from a YAML file:
///
/// ```yaml
/// world_frame: barn            # the parent frame (optional; checked when given)
/// cameras:
///   left_optical_frame:        # a camera's frame_id
///     translation: [0.0, -3.0, 1.3]        # world_from_camera, m
///     rotation: [qx, qy, qz, qw]           # unit quaternion, as tf2 writes it
/// ```
pub struct Extrinsics;

impl Extrinsics {
    /// Reads the file; every error names the file and the entry.
    pub fn read(
        path: &Path,
        world_frame: &str,
    ) -> Result<BTreeMap<String, Isometry3<f64>>, String> {
        let text = std::fs::read_to_string(path)
            .map_err(|e| format!("cannot read extrinsics file {}: {e}", path.display()))?;
        Self::parse(&text, world_frame).map_err(|e| format!("{}: {e}", path.display()))
    }

    /// Parses the YAML text.
    pub fn parse(
        text: &str,
        world_frame: &str,
    ) -> Result<BTreeMap<String, Isometry3<f64>>, String> {
        let docs = YamlLoader::load_from_str(text).map_err(|e| format!("not YAML: {e}"))?;
        let doc = docs.first().ok_or("empty file")?;
        if let Some(frame) = doc["world_frame"].as_str() {
            if frame != world_frame {
                return Err(format!(
                    "world_frame is '{frame}' but the node's world frame is '{world_frame}'"
                ));
            }
        }
        let cameras = doc["cameras"]
            .as_hash()
            .ok_or("no 'cameras' mapping (frame_id: {translation, rotation})")?;
        let numbers = |y: &Yaml, n: usize, what: &str, name: &str| -> Result<Vec<f64>, String> {
            let v: Option<Vec<f64>> = y.as_vec().map(|items| {
                items
                    .iter()
                    .filter_map(|i| i.as_f64().or_else(|| i.as_i64().map(|v| v as f64)))
                    .collect()
            });
            match v {
                Some(v)
                    if v.len() == n
                        && y.as_vec().map(Vec::len) == Some(n)
                        && v.iter().all(|x| x.is_finite()) =>
                {
                    Ok(v)
                }
                _ => Err(format!(
                    "camera '{name}': {what} must be {n} finite numbers"
                )),
            }
        };
        let mut out = BTreeMap::new();
        for (key, entry) in cameras {
            let name = key
                .as_str()
                .ok_or("a camera's key is not a frame name")?
                .to_string();
            let t = numbers(&entry["translation"], 3, "translation", &name)?;
            let r = numbers(&entry["rotation"], 4, "rotation [qx, qy, qz, qw]", &name)?;
            let q = Quaternion::new(r[3], r[0], r[1], r[2]);
            if (q.norm() - 1.0).abs() > 0.01 {
                return Err(format!(
                    "camera '{name}': rotation is not a unit quaternion (norm {:.4})",
                    q.norm()
                ));
            }
            out.insert(
                name,
                Isometry3::from_parts(
                    Translation3::new(t[0], t[1], t[2]),
                    UnitQuaternion::from_quaternion(q),
                ),
            );
        }
        if out.is_empty() {
            return Err("'cameras' lists no camera".into());
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::msg::{Header, Transform, TransformStamped};

    #[test]
    fn extrinsics_file_parses_and_errors_name_the_entry() {
        let text = "world_frame: barn\ncameras:\n  left:\n    translation: [0, -3.0, 1.3]\n    rotation: [0.0, 0.0, 0.0, 1.0]\n";
        let e = Extrinsics::parse(text, "barn").expect("parses");
        assert_eq!(e["left"].translation.vector.y, -3.0);
        assert!(Extrinsics::parse(text, "ground")
            .expect_err("another world frame")
            .contains("world_frame"));
        let bad = text.replace("[0.0, 0.0, 0.0, 1.0]", "[0.0, 0.0, 0.0, 2.0]");
        assert!(Extrinsics::parse(&bad, "barn")
            .expect_err("not a unit quaternion")
            .contains("'left'"));
        let short = text.replace("[0, -3.0, 1.3]", "[0, -3.0]");
        assert!(Extrinsics::parse(&short, "barn")
            .expect_err("two numbers")
            .contains("translation"));
        assert!(Extrinsics::parse("cameras: 3", "barn").is_err());
        assert!(Extrinsics::parse(": : :", "barn").is_err());
    }

    #[test]
    fn transforms_of_another_parent_are_ignored_and_sets_wait_for_extrinsics() {
        let params = RigParams {
            streams: 2,
            tolerance_ns: 10,
            world_frame: "barn".into(),
            crop: [-10.0, 10.0, -10.0, 10.0, -10.0, 10.0],
            max_correction: (0.05, 3.0),
            model_min_z: -10.0,
            icp: IcpParams::default(),
            voxel_leaf_m: 0.01,
            mls: MlsParams::default(),
        };
        let mut rig = RigStitcher::new(params).expect("params");
        let tf = |parent: &str, child: &str| TransformStamped {
            header: Header {
                frame_id: parent.into(),
                ..Header::default()
            },
            child_frame_id: child.into(),
            transform: Transform::from_isometry(&Isometry3::identity()),
        };
        let (learned, ignored) = rig.add_transforms(&TfMessage {
            transforms: vec![tf("barn", "a"), tf("map", "b")],
        });
        assert_eq!(learned, vec!["a".to_string()]);
        assert_eq!(ignored.len(), 1);
        let plane = |frame: &str, stamp: i64| {
            let pts: Vec<[f32; 3]> = (0..400)
                .map(|i| [(i % 20) as f32 * 0.01, (i / 20) as f32 * 0.01, 0.0])
                .collect();
            Cloud::new(pts).with_header(frame.to_string(), stamp)
        };
        assert_eq!(rig.add_cloud(0, plane("a", 100)), Ok(None));
        assert_eq!(
            rig.add_cloud(1, plane("b", 105)),
            Err(RigError::NoExtrinsics("b".into()))
        );
        assert!(matches!(
            rig.add_cloud(2, plane("b", 105)),
            Err(RigError::NoStream(2))
        ));
        rig.add_transforms(&TfMessage {
            transforms: vec![tf("barn", "b")],
        });
        let done = rig.retry();
        assert_eq!(done.len(), 1);
        let out = done[0].clone().expect("stitched");
        assert_eq!(out.model.frame_id, "barn");
        assert_eq!(out.model.stamp_ns, 105);
        assert_eq!(out.views.len(), 2);
    }
}
