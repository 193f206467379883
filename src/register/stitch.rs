//! The stitcher's transport-free parts: partial views registered into one model.
//!
//! - [`SequenceStitcher`]: consecutive views of one walking animal, each registered
//!   frame-to-model onto the growing model by its upper part (the legs, which move
//!   against the trunk, out; initial guess: the previous view's transform extrapolated
//!   at constant velocity), merged whole, thinned by a voxel grid; the model is
//!   finished (smoothed by [`moving_least_squares`]) after `views` views or when the
//!   animal leaves (a view with fewer than `min_view_points` points).
//! - [`ApproximateSync`]: pairs the latest messages of N streams whose stamps lie within
//!   a tolerance, as ROS message_filters' approximate-time policy does for a rig.
//! - [`stitch_rig`]: simultaneous views moved by their extrinsics, each refined by ICP
//!   onto the first, merged, voxel grid and smoothing.
//!
//! A view whose registration fails ([`RegisterError`]) is reported and left out; the
//! model is never merged with it.

use super::{moving_least_squares, register_to, IcpParams, MlsParams, RegisterError, Target};
use crate::cloud::Cloud;
use crate::filter::{voxel_grid, FilterError, VoxelParams};
use nalgebra::{Isometry3, Point3};
use std::collections::VecDeque;

/// The sequence stitcher's parameters.
///
/// | parameter | default | effect |
/// |---|---|---|
/// | `icp` | [`IcpParams::default`] with a 0.1 m distance | each view onto the model |
/// | `views` | 10 | views merged into one model before it is finished |
/// | `min_view_points` | 200 | a view with fewer points means the animal left: the model is finished |
/// | `voxel_leaf_m` | 0.01 | voxel grid of the model after each merge, m |
/// | `mls` | [`MlsParams::default`] | smoothing of the finished model |
/// | `register_min_height_share` | 0.55 | each view is registered by its points (and onto the model's) higher than this share of their highest point (the ground frame's z): the legs, which move against the trunk as the animal walks (stance feet stay on the floor), out; the whole view is merged. 0: every point |
#[derive(Debug, Clone, PartialEq)]
pub struct SequenceParams {
    pub icp: IcpParams,
    pub views: usize,
    pub min_view_points: usize,
    pub voxel_leaf_m: f64,
    pub mls: MlsParams,
    pub register_min_height_share: f64,
}

impl Default for SequenceParams {
    fn default() -> Self {
        SequenceParams {
            icp: IcpParams {
                max_correspondence_distance_m: 0.1,
                ..IcpParams::default()
            },
            views: 10,
            min_view_points: 200,
            voxel_leaf_m: 0.01,
            mls: MlsParams::default(),
            register_min_height_share: 0.55,
        }
    }
}

/// The points of `points` (finite) at least `share` of their highest point's z high
/// (all of them for `share` 0 or when the highest point is not above the floor).
fn upper(points: &[[f32; 3]], share: f64) -> Vec<[f32; 3]> {
    let finite = points.iter().filter(|p| p.iter().all(|v| v.is_finite()));
    let top = finite
        .clone()
        .map(|p| p[2])
        .fold(f32::NEG_INFINITY, f32::max);
    if share <= 0.0 || !top.is_finite() || top <= 0.0 {
        return finite.copied().collect();
    }
    let min_z = (share * f64::from(top)) as f32;
    finite.filter(|p| p[2] >= min_z).copied().collect()
}

/// What one view did to the model.
#[derive(Debug, Clone, PartialEq)]
pub enum ViewOutcome {
    /// The first view of a model: it is the model's frame.
    Started,
    /// Registered and merged; `model_from_view` is the transform found.
    Merged {
        model_from_view: Isometry3<f64>,
        fitness: f64,
        rmse_m: f64,
    },
    /// Registration failed: the view was left out.
    Skipped(RegisterError),
    /// Too few points (no animal in view) and no model under way.
    Empty,
}

/// A finished model: its points (in the first view's frame), the views it holds.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    pub points: Vec<[f32; 3]>,
    pub views: usize,
    pub skipped: usize,
}

/// Why a model could not be built (a bad parameter, not a bad view).
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum StitchError {
    #[error(transparent)]
    Filter(#[from] FilterError),
    #[error(transparent)]
    Mls(#[from] super::MlsError),
    #[error(transparent)]
    Register(#[from] RegisterError),
}

/// Frame-to-model stitching of one animal's views (see the module documentation).
pub struct SequenceStitcher {
    params: SequenceParams,
    model: Vec<[f32; 3]>,
    /// `model_from_view` of the last two merged views (newest last).
    history: VecDeque<Isometry3<f64>>,
    views: usize,
    skipped: usize,
}

fn moved(points: &[[f32; 3]], by: &Isometry3<f64>) -> Vec<[f32; 3]> {
    points
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| {
            let q = by.transform_point(&Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect()
}

/// `points` thinned by a voxel grid of `leaf_m` (centroids, every voxel kept).
pub(crate) fn thin(points: Vec<[f32; 3]>, leaf_m: f64) -> Result<Vec<[f32; 3]>, FilterError> {
    let cloud = voxel_grid(
        &Cloud::new(points),
        &VoxelParams {
            leaf_size_m: leaf_m,
            min_points_per_voxel: 0,
        },
    )?;
    Ok(cloud.points().to_vec())
}

impl SequenceStitcher {
    pub fn new(params: SequenceParams) -> Result<SequenceStitcher, StitchError> {
        params.icp.validate()?;
        let share = params.register_min_height_share;
        if !(share.is_finite() && (0.0..1.0).contains(&share)) {
            return Err(StitchError::Register(RegisterError::BadParameter {
                name: "register_min_height_share",
                reason: "must be in [0, 1)",
                value: share,
            }));
        }
        Ok(SequenceStitcher {
            params,
            model: Vec::new(),
            history: VecDeque::new(),
            views: 0,
            skipped: 0,
        })
    }

    /// Views merged into the model under way.
    pub fn views(&self) -> usize {
        self.views
    }

    /// Adds one view. Returns what happened to it and, when this view finished the
    /// model (the `views`-th view, or an empty view after some), the finished model.
    pub fn add_view(
        &mut self,
        points: &[[f32; 3]],
    ) -> Result<(ViewOutcome, Option<Model>), StitchError> {
        let finite = points
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .count();
        if finite < self.params.min_view_points {
            let done = if self.views > 0 { self.finish()? } else { None };
            return Ok((ViewOutcome::Empty, done));
        }
        if self.views == 0 {
            self.model = thin(
                moved(points, &Isometry3::identity()),
                self.params.voxel_leaf_m,
            )?;
            self.history.clear();
            self.history.push_back(Isometry3::identity());
            self.views = 1;
            let done = self.finish_if_full()?;
            return Ok((ViewOutcome::Started, done));
        }
        let last = *self.history.back().unwrap_or(&Isometry3::identity());
        let guess = match self.history.len() {
            // Constant velocity: the last step once more.
            2 => last * self.history[0].inverse() * last,
            _ => last,
        };
        let share = self.params.register_min_height_share;
        let target = Target::new(&upper(&self.model, share), &self.params.icp)?;
        match register_to(&upper(points, share), &target, &guess, &self.params.icp) {
            Err(e) => {
                self.skipped += 1;
                Ok((ViewOutcome::Skipped(e), None))
            }
            Ok(r) => {
                let mut merged = std::mem::take(&mut self.model);
                merged.extend(moved(points, &r.target_from_source));
                self.model = thin(merged, self.params.voxel_leaf_m)?;
                self.history.push_back(r.target_from_source);
                while self.history.len() > 2 {
                    self.history.pop_front();
                }
                self.views += 1;
                let outcome = ViewOutcome::Merged {
                    model_from_view: r.target_from_source,
                    fitness: r.fitness,
                    rmse_m: r.rmse_m,
                };
                Ok((outcome, self.finish_if_full()?))
            }
        }
    }

    fn finish_if_full(&mut self) -> Result<Option<Model>, StitchError> {
        if self.views >= self.params.views {
            self.finish()
        } else {
            Ok(None)
        }
    }

    /// Finishes the model under way (smoothed), if any, and starts afresh.
    pub fn finish(&mut self) -> Result<Option<Model>, StitchError> {
        if self.views == 0 {
            return Ok(None);
        }
        let smoothed = moving_least_squares(&self.model, &self.params.mls)?;
        let model = Model {
            points: smoothed.points,
            views: self.views,
            skipped: self.skipped,
        };
        self.model.clear();
        self.history.clear();
        self.views = 0;
        self.skipped = 0;
        Ok(Some(model))
    }
}

/// Pairs messages of `n` streams by stamp, as message_filters' approximate-time policy:
/// a set is one message per stream whose stamps lie within `tolerance_ns` of each other.
/// Messages older than a set that was emitted are dropped; a message that can never be
/// part of a set (its stream's next message is closer to the others) is dropped too.
pub struct ApproximateSync<T> {
    queues: Vec<VecDeque<(i64, T)>>,
    tolerance_ns: i64,
    /// Messages kept per stream at most.
    depth: usize,
}

impl<T> ApproximateSync<T> {
    pub fn new(streams: usize, tolerance_ns: i64, depth: usize) -> Self {
        ApproximateSync {
            queues: (0..streams).map(|_| VecDeque::new()).collect(),
            tolerance_ns: tolerance_ns.max(0),
            depth: depth.max(1),
        }
    }

    /// Adds a message of `stream` stamped `stamp_ns`; returns a complete set (in stream
    /// order, with their stamps) when one is ready.
    pub fn push(&mut self, stream: usize, stamp_ns: i64, message: T) -> Option<Vec<(i64, T)>> {
        let queue = self.queues.get_mut(stream)?;
        queue.push_back((stamp_ns, message));
        while queue.len() > self.depth {
            queue.pop_front();
        }
        loop {
            if self.queues.iter().any(VecDeque::is_empty) {
                return None;
            }
            // The newest of the streams' oldest messages: no set can be older.
            let pivot = self
                .queues
                .iter()
                .filter_map(|q| q.front().map(|m| m.0))
                .max()?;
            // Per stream, the message closest to the pivot.
            let picks: Vec<usize> = self
                .queues
                .iter()
                .map(|q| {
                    q.iter()
                        .enumerate()
                        .min_by_key(|(_, m)| (m.0 - pivot).abs())
                        .map_or(0, |(i, _)| i)
                })
                .collect();
            let stamps: Vec<i64> = self
                .queues
                .iter()
                .zip(&picks)
                .map(|(q, &i)| q[i].0)
                .collect();
            let (lo, hi) = (stamps.iter().copied().min()?, stamps.iter().copied().max()?);
            if hi - lo <= self.tolerance_ns {
                let mut set = Vec::with_capacity(self.queues.len());
                for (q, &i) in self.queues.iter_mut().zip(&picks) {
                    q.drain(..i);
                    set.push(q.pop_front()?);
                }
                return Some(set);
            }
            // Drop the oldest message of all: it is too far from the others to pair.
            let oldest = self
                .queues
                .iter()
                .enumerate()
                .filter_map(|(k, q)| q.front().map(|m| (m.0, k)))
                .min()?
                .1;
            self.queues[oldest].pop_front();
        }
    }
}

/// One rig camera's view: its points (camera frame) and its `world_from_camera`.
pub struct RigView<'a> {
    pub points: &'a [[f32; 3]],
    pub world_from_camera: Isometry3<f64>,
}

/// The result of [`stitch_rig`]: the model (world frame), the ICP correction found for
/// each view after the first (`None` for a view left out, with its error).
pub struct RigModel {
    pub points: Vec<[f32; 3]>,
    pub corrections: Vec<Result<Isometry3<f64>, RegisterError>>,
}

/// Moves each view into the world by its extrinsics, refines every view after the
/// first by ICP onto the model so far (guess: the identity, the extrinsics already
/// applied), merges, thins by a voxel grid of `voxel_leaf_m` and smooths.
pub fn stitch_rig(
    views: &[RigView<'_>],
    icp: &IcpParams,
    voxel_leaf_m: f64,
    mls: &MlsParams,
) -> Result<RigModel, StitchError> {
    icp.validate()?;
    let mut model: Vec<[f32; 3]> = Vec::new();
    let mut corrections = Vec::new();
    for (k, view) in views.iter().enumerate() {
        let world = moved(view.points, &view.world_from_camera);
        if k == 0 || model.len() < 3 {
            model.extend(world);
            continue;
        }
        let target = Target::new(&model, icp)?;
        match register_to(&world, &target, &Isometry3::identity(), icp) {
            Ok(r) => {
                model.extend(moved(&world, &r.target_from_source));
                corrections.push(Ok(r.target_from_source));
            }
            Err(e) => corrections.push(Err(e)),
        }
    }
    let thinned = thin(model, voxel_leaf_m)?;
    let smoothed = moving_least_squares(&thinned, mls)?;
    Ok(RigModel {
        points: smoothed.points,
        corrections,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector3;

    /// A closed box-and-sphere body: distinct enough in every direction for ICP.
    fn body() -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        let mut state = 99u64;
        let mut next = || {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for _ in 0..6000 {
            // An ellipsoid trunk 1.2 x 0.5 x 0.6 m with a sphere head at one end.
            let z: f64 = next() * 2.0 - 1.0;
            let a = next() * std::f64::consts::TAU;
            let s = (1.0 - z * z).sqrt();
            pts.push([
                (0.6 * s * a.cos()) as f32,
                (0.25 * s * a.sin()) as f32,
                (1.0 + 0.3 * z) as f32,
            ]);
        }
        for _ in 0..1500 {
            let z: f64 = next() * 2.0 - 1.0;
            let a = next() * std::f64::consts::TAU;
            let s = (1.0 - z * z).sqrt();
            pts.push([
                (0.75 + 0.15 * s * a.cos()) as f32,
                (0.15 * s * a.sin()) as f32,
                (1.3 + 0.15 * z) as f32,
            ]);
        }
        pts
    }

    /// The part of the body seen from a camera at `eye` (points facing it), the body at
    /// `animal` (animal_to_world), in the world frame.
    fn view(body: &[[f32; 3]], animal: &Isometry3<f64>, eye: Vector3<f64>) -> Vec<[f32; 3]> {
        let center = Point3::new(0.0, 0.0, 1.0);
        moved(body, animal)
            .into_iter()
            .filter(|p| {
                let p = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
                let outward = p - animal.transform_point(&center).coords;
                outward.dot(&(eye - p)) > 0.0
            })
            .collect()
    }

    #[test]
    fn a_walk_is_stitched_into_one_model_and_a_bad_view_is_skipped() {
        let body = body();
        let eye = Vector3::new(0.0, -3.0, 1.2);
        let params = SequenceParams {
            views: 6,
            ..SequenceParams::default()
        };
        let mut st = SequenceStitcher::new(params).expect("params");
        let mut finished = None;
        for k in 0..6 {
            // 4 cm a frame along x, a slight turn.
            let pose = Isometry3::new(
                Vector3::new(-0.1 + 0.04 * k as f64, 0.0, 0.0),
                Vector3::z() * (0.01 * k as f64),
            );
            let mut v = view(&body, &pose, eye);
            if k == 3 {
                // A view from somewhere else altogether: it must not be merged.
                v = moved(&v, &Isometry3::translation(2.0, 0.0, 0.0));
            }
            let (outcome, done) = st.add_view(&v).expect("stitches");
            match k {
                0 => assert_eq!(outcome, ViewOutcome::Started),
                3 => assert!(matches!(outcome, ViewOutcome::Skipped(_)), "{outcome:?}"),
                _ => {
                    let ViewOutcome::Merged {
                        model_from_view, ..
                    } = outcome
                    else {
                        panic!("view {k}: {outcome:?}");
                    };
                    // model_from_view = pose_0 * pose_k^-1.
                    let first = Isometry3::new(Vector3::new(-0.1, 0.0, 0.0), Vector3::zeros());
                    let truth = first * pose.inverse();
                    let t = (model_from_view.translation.vector - truth.translation.vector).norm();
                    let r = model_from_view.rotation.angle_to(&truth.rotation);
                    assert!(t < 0.005 && r < 0.005, "view {k}: {t} m, {r} rad");
                }
            }
            finished = finished.or(done);
        }
        assert!(finished.is_none(), "one view was skipped: 5 of 6");
        let (outcome, done) = st.add_view(&[]).expect("leaves");
        assert_eq!(outcome, ViewOutcome::Empty);
        let model = done.expect("the animal left: the model is finished");
        assert_eq!((model.views, model.skipped), (5, 1));
        assert!(model.points.len() > 1000);
    }

    #[test]
    fn approximate_sync_pairs_within_the_tolerance() {
        let mut sync = ApproximateSync::new(2, 10, 5);
        assert!(sync.push(0, 100, 'a').is_none());
        assert!(sync.push(0, 140, 'b').is_none());
        // 143 pairs with 140 (100 is too old to pair with anything newer).
        let set = sync.push(1, 143, 'x').expect("a set");
        assert_eq!(set, vec![(140, 'b'), (143, 'x')]);
        assert!(sync.push(1, 200, 'y').is_none());
        assert!(sync.push(0, 260, 'c').is_none(), "60 ns apart: no set");
        let set = sync.push(1, 255, 'z').expect("a set");
        assert_eq!(set, vec![(260, 'c'), (255, 'z')]);
    }

    #[test]
    fn a_rig_is_merged_and_refined() {
        let body = body();
        let truth = Isometry3::identity();
        let left = view(&body, &truth, Vector3::new(0.0, -3.0, 1.2));
        // A second camera 40 degrees round the animal and higher: the views overlap.
        let right = view(&body, &truth, Vector3::new(1.9, -2.3, 2.0));
        // Camera frames: the right camera's extrinsics a little off (1 cm, 0.5 degree).
        let cam_left = Isometry3::new(Vector3::new(0.0, -3.0, 1.2), Vector3::zeros());
        let cam_right = Isometry3::new(Vector3::new(1.9, -2.3, 2.0), Vector3::z() * 0.7);
        let in_left = moved(&left, &cam_left.inverse());
        let in_right = moved(&right, &cam_right.inverse());
        let off = Isometry3::new(
            Vector3::new(0.01, 0.0, 0.0),
            Vector3::z() * 0.5f64.to_radians(),
        );
        let views = [
            RigView {
                points: &in_left,
                world_from_camera: cam_left,
            },
            RigView {
                points: &in_right,
                world_from_camera: off * cam_right,
            },
        ];
        let icp = IcpParams {
            max_correspondence_distance_m: 0.05,
            ..IcpParams::default()
        };
        let rig = stitch_rig(&views, &icp, 0.01, &MlsParams::default()).expect("stitches");
        let correction = rig.corrections[0].clone().expect("refined");
        // The correction undoes the error of the extrinsics.
        let residual = correction * off;
        assert!(residual.translation.vector.norm() < 0.003, "{residual}");
        assert!(rig.points.len() > 1000);
    }
}
