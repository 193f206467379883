//! A rig of cameras stitched into one model: the transport-free part of `icp_stitcher`'s
//! rig mode.
//!
//! [`RigStitcher`] takes the clouds of N camera streams (each in its camera's frame,
//! named by `header.frame_id`) and the cameras' extrinsics (`world_from_camera`, from
//! `/tf_static` or an [`Extrinsics`] YAML file), pairs the clouds by stamp
//! ([`ApproximateSync`]), and stitches each complete set: every view moved into the
//! world by its extrinsics, cropped to a world box (keep the floor: it holds the views
//! together), refined by ICP (floor onto floor, then jointly onto each other:
//! [`refine_views`]), merged, cut
//! below a height (the floor out), thinned by a voxel grid and smoothed by moving least
//! squares. A view whose registration fails, or whose correction is larger than the
//! extrinsics can be off, is reported and left out of the model.

use super::stitch::{thin, ApproximateSync, StitchError};
use super::{moving_least_squares, IcpParams, MlsParams, RegisterError, StepLimits};
use crate::cloud::Cloud;
use crate::msg::TfMessage;
use crate::segment::{fit_plane, least_squares_plane, AxisConstraint, RansacParams};
use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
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

/// Directions of a refinement step whose eigenvalue is below this share of the largest
/// are held at the given pose ([`super::register_observable`]): a slide along the trunk
/// that only the ends of a partial overlap see.
pub const MIN_EIGEN_RATIO: f64 = 0.02;

/// The share of `min_fitness` the first pass asks of a view onto the views before it.
const FIRST_PASS_FITNESS_SHARE: f64 = 0.5;

/// Rounds of the joint refinement after the first pass at most.
pub const JOINT_ROUNDS: usize = 6;

/// A joint round that moves no view by more than this (m, and degrees) ends it.
const JOINT_STILL: (f64, f64) = (1e-4, 0.005);

/// Share of the largest correspondence distance the refinement pairs points within: the
/// first pass tries it first (then the largest, for a view posed too far off), the
/// joint rounds use only it. Within the largest (5 cm by default), each side camera's
/// half of an end pairs with the other camera's half (the left of the rump with the
/// right) and pulls the views along the body, a slide along the race that no other
/// surface holds: along the race 14 mm and 0.6 degree of yaw were left on average,
/// against 5 mm and 0.2 degree with the share (`accuracy --mode rig --cattle 10
/// --sheep 5 --seed 9001 --pose-error 0.015,1`). A smaller share pairs too few of the
/// noisy points of unfiltered views (0.4: `scan --refine`'s raw rig views 0.18 degree
/// off, against 0.1).
pub const FINE_DISTANCE_SHARE: f64 = 0.5;

/// The floor: a RANSAC plane (this threshold, m) holding at least this share of the
/// reference view's points; another view's floor is the plane within
/// [`FLOOR_MAX_TILT_DEG`] and [`FLOOR_MAX_OFFSET_M`] of it (the poses are near).
const FLOOR_RANSAC_M: f64 = 0.02;
const FLOOR_MIN_SHARE: f64 = 0.1;
const FLOOR_MAX_TILT_DEG: f64 = 10.0;
const FLOOR_MAX_OFFSET_M: f64 = 0.1;
/// The floor's least-squares refits after RANSAC, within this band, m.
const FLOOR_REFITS: usize = 3;
const FLOOR_REFIT_BAND_M: f64 = 0.06;
/// Points within this of their view's floor are the floor's: left out of the planar ICP.
const FLOOR_BAND_M: f64 = 0.03;

fn moved_by<'a>(
    points: &'a [[f32; 3]],
    by: &Isometry3<f64>,
) -> impl Iterator<Item = [f32; 3]> + 'a {
    let by = *by;
    points.iter().map(move |p| {
        let q = by.transform_point(&nalgebra::Point3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        ));
        [q.x as f32, q.y as f32, q.z as f32]
    })
}

/// A view's floor: unit normal pointing up (to the side most of the other points are
/// on, or along `near`'s normal) and the plane's centroid of inliers.
#[derive(Debug, Clone, Copy)]
struct Floor {
    normal: Vector3<f64>,
    offset: f64,
    centroid: Vector3<f64>,
}

impl Floor {
    fn distance(&self, p: &[f32; 3]) -> f64 {
        self.normal.dot(&Vector3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        )) + self.offset
    }
}

/// The floor of `points`: the largest plane (of the reference view), or the plane near
/// the reference's `near` (another view, by its given pose).
fn find_floor(points: &[[f32; 3]], near: Option<&Floor>) -> Option<Floor> {
    let params = RansacParams {
        distance_threshold_m: FLOOR_RANSAC_M,
        constraint: match near {
            None => AxisConstraint::None,
            Some(f) => AxisConstraint::Along {
                axis: [f.normal.x, f.normal.y, f.normal.z],
                eps_rad: FLOOR_MAX_TILT_DEG.to_radians(),
            },
        },
        ..RansacParams::default()
    };
    let fit = fit_plane(points, &params)?;
    let mut plane = fit.coefficients;
    let mut inliers = fit.inliers;
    // Far floor points are noisier than the RANSAC threshold: a refit within it sticks
    // to the tilt of the first model (the window cuts the noise unevenly). Refit within
    // a wider band until the plane settles.
    for _ in 0..FLOOR_REFITS {
        let n = Vector3::new(plane[0], plane[1], plane[2]);
        let band: Vec<usize> = (0..points.len())
            .filter(|&i| {
                let p = points[i];
                (n.dot(&Vector3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                )) + plane[3])
                    .abs()
                    < FLOOR_REFIT_BAND_M
            })
            .collect();
        match least_squares_plane(points, &band) {
            Some(refit) => {
                plane = refit;
                inliers = band;
            }
            None => break,
        }
    }
    let [a, b, c, d] = plane;
    let mut normal = Vector3::new(a, b, c);
    let norm = normal.norm();
    if !(norm > 0.0 && d.is_finite()) {
        return None;
    }
    normal /= norm;
    let mut offset = d / norm;
    let mut centroid = Vector3::zeros();
    for &i in &inliers {
        let p = points[i];
        centroid += Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    }
    centroid /= inliers.len().max(1) as f64;
    let up = match near {
        Some(f) => normal.dot(&f.normal) >= 0.0,
        None => {
            if (inliers.len() as f64) < FLOOR_MIN_SHARE * points.len() as f64 {
                return None;
            }
            let above = points
                .iter()
                .filter(|p| {
                    let q = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    normal.dot(&q) + offset > FLOOR_BAND_M
                })
                .count();
            let below = points
                .iter()
                .filter(|p| {
                    let q = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                    normal.dot(&q) + offset < -FLOOR_BAND_M
                })
                .count();
            above >= below
        }
    };
    if !up {
        normal = -normal;
        offset = -offset;
    }
    let floor = Floor {
        normal,
        offset,
        centroid,
    };
    if let Some(f) = near {
        if f.distance(&[centroid.x as f32, centroid.y as f32, centroid.z as f32])
            .abs()
            > FLOOR_MAX_OFFSET_M
        {
            return None;
        }
    }
    Some(floor)
}

/// The correction that lays `floor` onto `reference`: the smallest turn of its normal
/// onto the reference's about its inliers' centroid, then the shift along the normal
/// that puts the centroid on the reference plane.
fn floor_alignment(floor: &Floor, reference: &Floor) -> Isometry3<f64> {
    let turn = UnitQuaternion::rotation_between(&floor.normal, &reference.normal)
        .unwrap_or_else(UnitQuaternion::identity);
    let c = floor.centroid;
    let landed = c - reference.normal * (reference.normal.dot(&c) + reference.offset);
    // p -> turn (p - c) + landed
    Isometry3::from_parts(Translation3::from(landed - turn * c), turn)
}

/// ICP refinement of given poses: `views` are already in one world frame by their
/// poses (the first view is the reference and stays).
///
/// When the reference view holds a floor (its largest plane, at least a tenth of its
/// points) and another view holds the same floor (a plane within 10 degrees and 10 cm of
/// it), that view's floor is laid onto the reference's: height, roll and pitch come
/// from thousands of floor points, not from the animal, whose near-cylindrical trunk
/// leaves a roll about its axis almost free. The rest of the pose (a turn about the
/// floor normal, a shift across it) is refined by ICP on the points off the floor, a
/// view without a floor by ICP in all six directions. A first pass registers each view
/// onto the views registered before it, asking half of `min_fitness` of the partial
/// overlap, its points paired within [`FINE_DISTANCE_SHARE`] of `icp`'s largest
/// correspondence distance, or within the whole of it when that fails (one that does
/// not register is tried again after the others); then every view is registered
/// again, in turn, onto all the others as they now lie, pairs within the share, until
/// a round moves none of them (multiway refinement: a view that overlaps the reference
/// only a little is held by the views it does overlap). Every ICP step moves only in
/// the directions its correspondences constrain
/// ([`super::register_observable`] with [`MIN_EIGEN_RATIO`]), so a weakly seen slide
/// keeps the given pose. A view whose first registration fails, or whose correction
/// exceeds `max_correction` (translation m, rotation degrees), is left out. Returns the
/// merged points and, per view after the first, the correction
/// (`world_from_world_as_posed`) or why it failed.
pub fn refine_views(
    views: &[Vec<[f32; 3]>],
    icp: &IcpParams,
    max_correction: Option<(f64, f64)>,
) -> Result<(Vec<[f32; 3]>, Corrections), StitchError> {
    icp.validate()?;
    if icp.method == super::Method::PointToPoint {
        return Err(StitchError::Register(RegisterError::BadParameter {
            name: "method",
            reason: "must be point_to_plane or gicp to refine poses",
            value: 0.0,
        }));
    }
    let finite: Vec<Vec<[f32; 3]>> = views
        .iter()
        .map(|v| {
            v.iter()
                .filter(|p| p.iter().all(|c| c.is_finite()))
                .copied()
                .collect()
        })
        .collect();
    if finite.is_empty() {
        return Ok((Vec::new(), Vec::new()));
    }
    let reference_floor = find_floor(&finite[0], None);
    // Per view: the floor alignment (or the identity), whether its motion is planar, and
    // its points off the floor (all of them without a floor).
    let mut start = vec![Isometry3::identity()];
    let mut planar = vec![reference_floor.is_some()];
    let mut off_floor: Vec<Vec<[f32; 3]>> = Vec::with_capacity(finite.len());
    for (k, view) in finite.iter().enumerate() {
        let floor = match (&reference_floor, k) {
            (Some(r), 0) => Some(*r),
            (Some(r), _) => find_floor(view, Some(r)),
            (None, _) => None,
        };
        if k > 0 {
            start.push(match (&floor, &reference_floor) {
                (Some(f), Some(r)) => floor_alignment(f, r),
                _ => Isometry3::identity(),
            });
            planar.push(floor.is_some());
        }
        off_floor.push(match &floor {
            Some(f) => view
                .iter()
                .filter(|p| f.distance(p) > FLOOR_BAND_M)
                .copied()
                .collect(),
            None => view.clone(),
        });
    }
    let up = reference_floor.map(|f| f.normal);
    let exceeds = |c: &Isometry3<f64>| {
        max_correction.is_some_and(|(m, deg)| {
            c.translation.vector.norm() > m || c.rotation.angle().to_degrees() > deg
        })
    };
    // Per view: its correction so far, or why it is out.
    let mut state: Vec<Result<Isometry3<f64>, RegisterError>> = vec![Ok(Isometry3::identity())];
    // The union of the off-floor points of the views `keep` selects, each moved by its
    // correction.
    let union = |state: &[Result<Isometry3<f64>, RegisterError>], keep: &dyn Fn(usize) -> bool| {
        let mut out = Vec::new();
        for (j, s) in state.iter().enumerate() {
            if let (true, Ok(c)) = (keep(j), s) {
                out.extend(moved_by(&off_floor[j], c));
            }
        }
        out
    };
    // The first pass meets partial overlaps (a side view onto the top view covers half
    // of it): it asks for half the fitness; the joint rounds, onto all the other views,
    // for the whole.
    let first_pass = IcpParams {
        min_fitness: icp.min_fitness * FIRST_PASS_FITNESS_SHARE,
        ..icp.clone()
    };
    let fine = IcpParams {
        max_correspondence_distance_m: icp.max_correspondence_distance_m * FINE_DISTANCE_SHARE,
        ..icp.clone()
    };
    let fine_first = IcpParams {
        max_correspondence_distance_m: fine.max_correspondence_distance_m,
        ..first_pass.clone()
    };
    let register_onto = |k: usize,
                         target: Vec<[f32; 3]>,
                         guess: &Isometry3<f64>,
                         icp: &IcpParams|
     -> Result<Isometry3<f64>, RegisterError> {
        if target.len() < 3 {
            return Err(RegisterError::TooFewPoints {
                cloud: "target",
                points: target.len(),
                needed: 3,
            });
        }
        let target = super::Target::new(&target, icp)?;
        let limits = StepLimits {
            min_eigen_ratio: MIN_EIGEN_RATIO,
            planar_up: if planar[k] { up } else { None },
        };
        super::register_observable(&off_floor[k], &target, guess, icp, &limits)
            .map(|(r, _)| r.target_from_source)
    };
    let too_large = |c: &Isometry3<f64>, iteration: usize| {
        RegisterError::Diverged {
        iteration,
        reason: format!(
            "the correction ({:.1} mm, {:.2} degrees) exceeds the {:.1} mm, {:.2} degrees the given pose may be off",
            c.translation.vector.norm() * 1e3,
            c.rotation.angle().to_degrees(),
            max_correction.map_or(0.0, |m| m.0 * 1e3),
            max_correction.map_or(0.0, |m| m.1)
        ),
    }
    };
    // The first pass: each view onto those registered so far, in order; a view that
    // does not register (too little overlap with those) is tried again after the
    // others, until a pass registers none.
    state.extend((1..finite.len()).map(|_| {
        Err(RegisterError::TooFewPoints {
            cloud: "target",
            points: 0,
            needed: 3,
        })
    }));
    let mut placed = vec![false; finite.len()];
    placed[0] = true;
    loop {
        let mut progress = false;
        for k in 1..finite.len() {
            if placed[k] {
                continue;
            }
            let target = union(&state, &|j| placed[j]);
            let first = register_onto(k, target.clone(), &start[k], &fine_first)
                .or_else(|_| register_onto(k, target, &start[k], &first_pass));
            state[k] = match first {
                Ok(c) if exceeds(&c) => Err(too_large(&c, 0)),
                other => other,
            };
            if state[k].is_ok() {
                placed[k] = true;
                progress = true;
            }
        }
        if !progress {
            break;
        }
    }
    // The joint rounds at the fine distance only: at the first pass's, each side
    // camera's half of an end pairs with the other's and the views slide along it.
    for _ in 0..JOINT_ROUNDS {
        let mut largest = (0.0f64, 0.0f64);
        for k in 1..finite.len() {
            let Ok(current) = state[k] else { continue };
            let target = union(&state, &|j| j != k);
            // A step that fails or goes too far is not taken: the view keeps its pose.
            if let Ok(next) = register_onto(k, target, &current, &fine) {
                if exceeds(&next) {
                    continue;
                }
                let step = next * current.inverse();
                largest.0 = largest.0.max(step.translation.vector.norm());
                largest.1 = largest.1.max(step.rotation.angle().to_degrees());
                state[k] = Ok(next);
            }
        }
        if largest.0 < JOINT_STILL.0 && largest.1 < JOINT_STILL.1 {
            break;
        }
    }
    let mut merged = Vec::new();
    for (j, s) in state.iter().enumerate() {
        if let Ok(c) = s {
            merged.extend(moved_by(&finite[j], c));
        }
    }
    Ok((merged, state.into_iter().skip(1).collect()))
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
