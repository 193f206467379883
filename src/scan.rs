//! `scan`: the whole chain in-process on scan files, for handheld scans (the sheep
//! paper's workflow), fused exports from other tools, and batch work.
//!
//! | step | function | method |
//! |---|---|---|
//! | read, pose, merge | [`load`] | [`crate::io::read_cloud`]; each file's optional row-major 4x4 `world_from_sensor` ([`read_pose`]) |
//! | canonical frame | (internal) | the merged cloud's centroid and principal axes, so what follows does not depend on how the world frame was chosen |
//! | filter | [`crate::filter`] | voxel grid, then statistical outlier removal (PCL semantics) |
//! | ground candidates | [`crate::segment::fit_plane`] | sequential RANSAC planes, no axis constraint; a candidate spans at least `plane.min_spread` in both in-plane directions |
//! | animal | [`crate::segment::euclidean_clusters`] | the largest cluster that is not flat (walls, boards) or thin (bars, rails) |
//! | ground | [`find_ground`] | the candidate plane the animal stands on (touches it, all of it on one side): `floor`; else the plane through the hooves: `hooves`; or `--ground` / `--up`: `given` |
//! | ground frame | (internal) | z up (towards the animal), ground z = 0, x along the animal's ground footprint |
//! | measure | [`crate::measure::measure`] | the measurer on the animal's points in the ground frame |
//!
//! # Finding the ground without assuming world z is up
//! 1. **Floor.** Up to `plane.max_planes` planes are taken out of the filtered cloud one
//!    after the other by RANSAC. A plane is a ground candidate when its inliers spread
//!    over at least `plane.min_spread` (standard deviation, metres) in both directions
//!    within the plane, so a flat band on an animal's flank is not one. The points off
//!    the candidates are split into Euclidean clusters and the animal is the largest one
//!    that is neither flat nor thin (smallest to largest principal standard deviation at
//!    least `animal.min_thickness`). The ground is the candidate with the most inliers
//!    that the animal stands on: its lowest points within `ground.contact` of the plane
//!    and at least 99% of it on one side, which becomes up. A wall is never touched by
//!    the animal, so it is never the ground.
//! 2. **Hooves** (clouds whose floor another tool has cropped away). A floor candidate
//!    that more than 5% of its points touch the animal (within the cluster tolerance) is
//!    part of the animal (a flat flank or back), not a floor. When no candidate carries
//!    the animal, the ground is the plane the animal stands on, found from its own
//!    points (the largest thick cluster and every cluster of at least
//!    `cluster.min_size` points within `hooves.join_tolerance` of it: the pieces of legs
//!    that occlusion split off) by [`crate::stance`]: separate small contact patches
//!    (hooves) whose hull the centroid stands over, legs rising from them, the plane refitted through the
//!    soles. The measurement's confidence is multiplied by `hooves.confidence`; a stance
//!    on which the measurer finds no legs is refused with the `--up`/`--ground` error.
//!    The outlier filter thins the sparse hoof bottoms away, so the plane is then moved
//!    (along its normal) onto the soles of the unfiltered points
//!    ([`crate::stance::on_soles`]) and turned by the animal's mirror plane and its
//!    front and hind soles ([`crate::stance::by_symmetry`]). When no stance is found, the
//!    contacts are looked for again in a slab twice as deep, in cells half as large (thin
//!    legs whose feet the filters thinned unequally). Not exact yet: the tilt is 0.11 to
//!    0.75 degrees off, so heights are up to 0.65 percentage points off the floor
//!    measurement (goal 0.5; `floorless_table` in `tests/scan.rs`).
//! 3. **Given.** `--ground a,b,c,d` is the ground plane in the world frame (its normal is
//!    turned towards the animal, whichever sign it was given with). `--up x,y,z` is the up
//!    direction: a floor is looked for with its normal within 10° of it (`floor` when
//!    the animal stands on one); otherwise the ground is perpendicular to `up` through
//!    the animal's hooves (its lowest points when no legs are found): `given`.
//!
//! On a floor or a given ground the animal's pieces join it too: the other clusters
//! above the ground within `hooves.join_tolerance` of it with 90% of their points inside
//! its footprint box (ground frame, x along its long axis, grown by 5 cm, up to its top).
//! Occlusion splits the chest's far side or a lower leg off the largest piece; a gate or
//! a person beside the animal stands mostly outside that box.
//!
//! Without a floor, legs, `--up` or `--ground`, [`ScanError::NoGround`] says so and
//! names `--up` and `--ground`.
//!
//! Checked in `tests/scan.rs`: the simulator's three-camera rig written as PCD + pose
//! files and measured in the barn frame and after random rigid transforms of the world
//! (the same result within 0.1%); the ground recovered from the hooves of floorless
//! clouds in random frames (z down among them) against the simulator's floor; the
//! errors. `scan_bench` times the chain on a 340k-point text scan.

use crate::classify::pick::{fused_classifier, pick_among, Pick};
use crate::cloud::Cloud;
use crate::filter::{statistical_outlier, voxel_grid, FilterError, StatisticalParams, VoxelParams};
use crate::geometry::quantile;
use crate::io::IoError;
use crate::measure::{self, MeasureError, MeasureParams, Measurement, Species};
use crate::msg::{BodySize, Header, Time};
use crate::params::{ParamError, ParamSpec, ParamValue, Params};
use crate::segment::{
    euclidean_clusters, fit_plane, join_pieces, AxisConstraint, ClusterError, ClusterParams,
    PieceParams, RansacParams,
};
use crate::spatial::PointTree;
use crate::stance::{by_symmetry, on_soles, standing_plane, StanceParams};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use thiserror::Error;

/// Largest deviation of `RᵀR` from the identity, and of `det R` from 1, accepted in a
/// pose file (poses are often written with 6 to 9 digits).
pub const POSE_TOLERANCE: f64 = 1e-4;

/// Why a scan could not be measured. Every message says what to change.
#[derive(Debug, Error)]
pub enum ScanError {
    /// A cloud file could not be read (the error names the file).
    #[error(transparent)]
    Io(#[from] IoError),
    /// A pose file is not a rigid 4x4 transform.
    #[error("pose file {}: {reason}", path.display())]
    Pose { path: PathBuf, reason: String },
    /// No finite point in the files given.
    #[error("no finite points in the {files} file(s) given")]
    Empty { files: usize },
    #[error(transparent)]
    Filter(#[from] FilterError),
    #[error(transparent)]
    Cluster(#[from] ClusterError),
    /// Nothing in the cloud looks like an animal.
    #[error("no animal found: {0}")]
    NoAnimal(String),
    /// Neither a floor nor legs: the user must say where the ground is.
    #[error("cannot find the ground: {0}; give the up direction with --up x,y,z or the ground plane with --ground a,b,c,d (world frame)")]
    NoGround(String),
    /// `--up` or `--ground` is not a usable direction or plane.
    #[error("{0}")]
    BadHint(String),
    /// The measurer could not measure the animal.
    #[error("measuring the animal: {0}")]
    Measure(#[from] MeasureError),
    /// The classifier could not decide among the clusters.
    #[error("classifying the clusters: {0}")]
    Classify(String),
}

/// A rigid transform `p' = rotation * p + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rigid {
    pub rotation: Matrix3<f64>,
    pub translation: Vector3<f64>,
}

impl Rigid {
    /// The identity.
    pub fn identity() -> Rigid {
        Rigid {
            rotation: Matrix3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// The transform applied to a point.
    pub fn apply(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * p + self.translation
    }

    /// `self * other` (first `other`, then `self`).
    pub fn compose(&self, other: &Rigid) -> Rigid {
        Rigid {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// The inverse transform.
    pub fn inverse(&self) -> Rigid {
        let rt = self.rotation.transpose();
        Rigid {
            rotation: rt,
            translation: -(rt * self.translation),
        }
    }

    /// A plane `n . p + d = 0` given in the source frame, in the target frame.
    pub fn apply_plane(&self, plane: [f64; 4]) -> [f64; 4] {
        let n = self.rotation * Vector3::new(plane[0], plane[1], plane[2]);
        let d = plane[3] - n.dot(&self.translation);
        [n.x, n.y, n.z, d]
    }

    /// The 16 numbers of the row-major 4x4 matrix, as a pose file holds them.
    pub fn to_row_major(&self) -> [f64; 16] {
        let r = &self.rotation;
        let t = &self.translation;
        [
            r[(0, 0)],
            r[(0, 1)],
            r[(0, 2)],
            t.x,
            r[(1, 0)],
            r[(1, 1)],
            r[(1, 2)],
            t.y,
            r[(2, 0)],
            r[(2, 1)],
            r[(2, 2)],
            t.z,
            0.0,
            0.0,
            0.0,
            1.0,
        ]
    }
}

/// Parses a pose: 16 whitespace-separated numbers, a row-major 4x4 `world_from_sensor`
/// whose upper-left 3x3 is a rotation (orthonormal within [`POSE_TOLERANCE`],
/// determinant +1) and whose last row is `0 0 0 1`. `Err` holds the reason.
pub fn parse_pose(text: &str) -> Result<Rigid, String> {
    let mut values = Vec::with_capacity(16);
    for (i, token) in text.split_whitespace().enumerate() {
        let v: f64 = token
            .parse()
            .map_err(|_| format!("value {} '{token}' is not a number", i + 1))?;
        if !v.is_finite() {
            return Err(format!("value {} '{token}' is not finite", i + 1));
        }
        values.push(v);
    }
    if values.len() != 16 {
        return Err(format!(
            "holds {} numbers, a row-major 4x4 world_from_sensor needs 16",
            values.len()
        ));
    }
    let m = |r: usize, c: usize| values[4 * r + c];
    let last = [m(3, 0), m(3, 1), m(3, 2), m(3, 3)];
    if last
        .iter()
        .zip([0.0, 0.0, 0.0, 1.0])
        .any(|(a, b)| (a - b).abs() > POSE_TOLERANCE)
    {
        return Err(format!(
            "the last row is {last:?}, a rigid transform's is [0, 0, 0, 1]"
        ));
    }
    let rotation = Matrix3::new(
        m(0, 0),
        m(0, 1),
        m(0, 2),
        m(1, 0),
        m(1, 1),
        m(1, 2),
        m(2, 0),
        m(2, 1),
        m(2, 2),
    );
    let off = (rotation.transpose() * rotation - Matrix3::identity())
        .abs()
        .max();
    if off > POSE_TOLERANCE {
        return Err(format!(
            "not a rigid transform: the rotation part is not orthonormal (|RᵀR - I| = {off:.2e}, at most {POSE_TOLERANCE:.0e})"
        ));
    }
    let det = rotation.determinant();
    if (det - 1.0).abs() > POSE_TOLERANCE {
        return Err(format!(
            "not a rigid transform: the rotation part has determinant {det:.6} (a reflection), not +1"
        ));
    }
    Ok(Rigid {
        rotation,
        translation: Vector3::new(m(0, 3), m(1, 3), m(2, 3)),
    })
}

/// Reads a pose file (see [`parse_pose`]).
pub fn read_pose(path: &Path) -> Result<Rigid, ScanError> {
    let text = std::fs::read_to_string(path).map_err(|e| ScanError::Pose {
        path: path.into(),
        reason: e.to_string(),
    })?;
    parse_pose(&text).map_err(|reason| ScanError::Pose {
        path: path.into(),
        reason,
    })
}

/// One input: a cloud file and optionally its pose file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ScanInput {
    pub cloud: PathBuf,
    pub pose: Option<PathBuf>,
}

impl ScanInput {
    /// `FILE` or `FILE@POSE`. An argument that names an existing file as a whole is that
    /// file (its name may hold an `@`); otherwise it splits at its last `@`.
    pub fn parse(arg: &str) -> ScanInput {
        if !Path::new(arg).exists() {
            if let Some((file, pose)) = arg.rsplit_once('@') {
                if !file.is_empty() && !pose.is_empty() {
                    return ScanInput {
                        cloud: file.into(),
                        pose: Some(pose.into()),
                    };
                }
            }
        }
        ScanInput {
            cloud: arg.into(),
            pose: None,
        }
    }
}

/// Reads every input, moves it into the world frame with its pose (identity without one)
/// and merges them. Non-finite points are dropped.
pub fn load(inputs: &[ScanInput]) -> Result<Vec<[f32; 3]>, ScanError> {
    let mut out = Vec::new();
    for input in inputs {
        let pose = match &input.pose {
            Some(p) => Some(read_pose(p)?),
            None => None,
        };
        let cloud = crate::io::read_cloud(&input.cloud)?;
        out.reserve(cloud.len());
        for p in cloud.points() {
            if !p.iter().all(|v| v.is_finite()) {
                continue;
            }
            out.push(match &pose {
                None => *p,
                Some(t) => to_f32(&t.apply(&to_f64(p))),
            });
        }
    }
    Ok(out)
}

/// Like [`load`], each input kept apart (for ICP refinement of the given poses,
/// [`crate::register::rig::refine_views`]).
pub fn load_views(inputs: &[ScanInput]) -> Result<Vec<Vec<[f32; 3]>>, ScanError> {
    inputs
        .iter()
        .map(|i| load(std::slice::from_ref(i)))
        .collect()
}

/// What the user says about the ground (`--up`, `--ground`), in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GroundHint {
    /// Find it.
    None,
    /// The up direction (any length but zero).
    Up([f64; 3]),
    /// The ground plane `a x + b y + c z + d = 0`.
    Plane([f64; 4]),
}

/// Which ground the measurement stands on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GroundSource {
    /// A plane of the cloud the animal stands on.
    Floor,
    /// The standing plane through the animal's hooves (no floor in the cloud).
    Hooves,
    /// Given by `--ground`, or by `--up` without a floor.
    Given,
}

impl GroundSource {
    /// `floor`, `hooves` or `given`.
    pub fn name(self) -> &'static str {
        match self {
            GroundSource::Floor => "floor",
            GroundSource::Hooves => "hooves",
            GroundSource::Given => "given",
        }
    }
}

/// Everything `scan` needs to know besides the files.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `voxel` | 0.01 m | voxel grid leaf (`voxel_grid.leaf_size`) |
/// | `statistical` | 30, 2.0 | statistical outlier removal (`statistical_outlier.*`) |
/// | `plane` | 0.02 m, 1000 it., p 0.99 | RANSAC of the ground candidates (`plane.*`) |
/// | `min_plane_inliers` | 200 | a plane with fewer inliers ends the candidate search |
/// | `max_planes` | 3 | planes taken out in turn as ground candidates |
/// | `min_plane_spread_m` | 0.2 | a candidate's inliers spread at least this (std, m) in both in-plane directions |
/// | `contact_m` | 0.1 | the animal's lowest points are this close to its ground |
/// | `cluster` | 0.05 m, 50 | Euclidean clusters (`cluster.*`) |
/// | `min_thickness` | 0.08 | an animal's smallest principal std is at least this fraction of its largest |
/// | `hoof_slab` | 0.25 | leg search: the lowest fraction of the animal's extent |
/// | `min_legs` | 3 | fewer legs: no hooves ground |
/// | `hooves_confidence` | 0.8 | confidence factor of a hooves ground |
/// | `hooves_join_m` | 0.12 | the animal's pieces within this distance of it join it: with no floor before the stance is looked for (a leg's lower part that occlusion split off); on a floor or a given ground those inside its footprint (`hooves.join_tolerance`) |
/// | `measure` | [`MeasureParams::default`] | the measurer (`measure.*`, `weight.*`) |
/// | `pick` | classifier | `animal.pick`: with several thick clusters on the ground, the animal is the one the VFH classifier accepts (`classifier`; the largest when it accepts none) or the largest (`largest`) |
/// | `viewpoint` | `None` (the world origin) | the sensor's position in the world frame, for the classifier's signatures ([`scan_files`]: the mean of the files' pose origins) |
#[derive(Debug, Clone, PartialEq)]
pub struct ScanParams {
    pub voxel: VoxelParams,
    pub statistical: StatisticalParams,
    pub plane: RansacParams,
    pub min_plane_inliers: usize,
    pub max_planes: usize,
    pub min_plane_spread_m: f64,
    pub contact_m: f64,
    pub cluster: ClusterParams,
    pub min_thickness: f64,
    pub hoof_slab: f64,
    pub min_legs: usize,
    pub hooves_confidence: f64,
    pub hooves_join_m: f64,
    pub measure: MeasureParams,
    pub pick: Pick,
    pub viewpoint: Option<[f64; 3]>,
}

impl Default for ScanParams {
    fn default() -> Self {
        ScanParams {
            voxel: VoxelParams {
                leaf_size_m: 0.01,
                min_points_per_voxel: 0,
            },
            statistical: StatisticalParams {
                mean_k: 30,
                stddev_mul: 2.0,
            },
            plane: RansacParams::default(),
            min_plane_inliers: 200,
            max_planes: 3,
            min_plane_spread_m: 0.2,
            contact_m: 0.1,
            // No upper size: a dense scan's animal may be any size.
            cluster: ClusterParams {
                max_size: usize::MAX,
                ..ClusterParams::default()
            },
            min_thickness: 0.08,
            hoof_slab: 0.25,
            min_legs: 3,
            hooves_confidence: 0.8,
            hooves_join_m: 0.12,
            measure: MeasureParams::default(),
            pick: Pick::Classifier,
            viewpoint: None,
        }
    }
}

fn invalid(name: &str, reason: &str, value: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.to_string(),
    }
}

impl ScanParams {
    /// Reads the parameters [`param_specs`] declares, each checked, naming the bad one.
    pub fn from_params(p: &Params) -> Result<ScanParams, ParamError> {
        let positive = |name: &str| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && v > 0.0 {
                Ok(v)
            } else {
                Err(invalid(name, "must be > 0", v))
            }
        };
        let fraction = |name: &str| -> Result<f64, ParamError> {
            let v = p.f64(name)?;
            if v.is_finite() && v > 0.0 && v <= 1.0 {
                Ok(v)
            } else {
                Err(invalid(name, "must be in (0, 1]", v))
            }
        };
        let at_least_one = |name: &str| -> Result<usize, ParamError> {
            match p.usize(name)? {
                0 => Err(invalid(name, "must be >= 1", 0)),
                v => Ok(v),
            }
        };
        let probability = p.f64("plane.probability")?;
        if !(probability > 0.0 && probability < 1.0) {
            return Err(invalid(
                "plane.probability",
                "must be in (0, 1)",
                probability,
            ));
        }
        let min_legs = p.usize("hooves.min_legs")?;
        if min_legs < 3 {
            return Err(invalid(
                "hooves.min_legs",
                "must be >= 3 (a plane needs three hooves)",
                min_legs,
            ));
        }
        Ok(ScanParams {
            voxel: VoxelParams {
                leaf_size_m: positive("voxel_grid.leaf_size")?,
                min_points_per_voxel: 0,
            },
            statistical: StatisticalParams {
                mean_k: at_least_one("statistical_outlier.mean_k")?,
                stddev_mul: positive("statistical_outlier.stddev_mul")?,
            },
            plane: RansacParams {
                distance_threshold_m: positive("plane.distance_threshold")?,
                max_iterations: at_least_one("plane.max_iterations")?,
                probability,
                constraint: AxisConstraint::None,
                refine_iterations: p.usize("plane.refine_iterations")?,
                seed: p.i64("plane.seed")? as u64,
            },
            min_plane_inliers: at_least_one("plane.min_inliers")?,
            max_planes: at_least_one("plane.max_planes")?,
            min_plane_spread_m: positive("plane.min_spread")?,
            contact_m: positive("ground.contact")?,
            cluster: ClusterParams {
                tolerance_m: positive("cluster.tolerance")?,
                min_size: at_least_one("cluster.min_size")?,
                max_size: usize::MAX,
            },
            min_thickness: fraction("animal.min_thickness")?,
            hoof_slab: fraction("hooves.slab")?,
            min_legs,
            hooves_confidence: fraction("hooves.confidence")?,
            hooves_join_m: positive("hooves.join_tolerance")?,
            measure: MeasureParams::from_params(p)?,
            pick: p.string("animal.pick")?.parse::<Pick>().map_err(|e| {
                invalid(
                    "animal.pick",
                    &e,
                    p.string("animal.pick").unwrap_or_default(),
                )
            })?,
            viewpoint: None,
        })
    }
}

/// `scan`'s parameters: its own, then the measurer's (`measure.*`, `weight.*`).
pub fn param_specs() -> Vec<ParamSpec> {
    let d = ScanParams::default();
    let dbl = |name: &str, v: f64, doc: &str| ParamSpec::new(name, ParamValue::Double(v), doc);
    let int =
        |name: &str, v: usize, doc: &str| ParamSpec::new(name, ParamValue::Integer(v as i64), doc);
    let mut specs = vec![
        dbl(
            "voxel_grid.leaf_size",
            d.voxel.leaf_size_m,
            "voxel grid leaf of the merged cloud, m (> 0)",
        ),
        int(
            "statistical_outlier.mean_k",
            d.statistical.mean_k,
            "statistical outlier removal: neighbours per point (>= 1)",
        ),
        dbl(
            "statistical_outlier.stddev_mul",
            d.statistical.stddev_mul,
            "statistical outlier removal: threshold in standard deviations above the mean (> 0)",
        ),
        dbl(
            "plane.distance_threshold",
            d.plane.distance_threshold_m,
            "RANSAC inlier distance of the ground candidates, m (> 0)",
        ),
        int(
            "plane.max_iterations",
            d.plane.max_iterations,
            "RANSAC iteration cap per plane (>= 1)",
        ),
        dbl(
            "plane.probability",
            d.plane.probability,
            "RANSAC confidence, in (0, 1)",
        ),
        int(
            "plane.refine_iterations",
            d.plane.refine_iterations,
            "least-squares refits of each plane on its inliers, at most; 0: none",
        ),
        int("plane.seed", 0, "seed of the RANSAC sampling"),
        int(
            "plane.min_inliers",
            d.min_plane_inliers,
            "a plane with fewer inliers ends the search for ground candidates (>= 1)",
        ),
        int(
            "plane.max_planes",
            d.max_planes,
            "planes taken out in turn as ground candidates (>= 1)",
        ),
        dbl(
            "plane.min_spread",
            d.min_plane_spread_m,
            "a ground candidate's inliers spread at least this in both in-plane directions (standard deviation), m (> 0)",
        ),
        dbl(
            "ground.contact",
            d.contact_m,
            "the animal's lowest points lie this close to the floor it stands on, m (> 0)",
        ),
        dbl(
            "cluster.tolerance",
            d.cluster.tolerance_m,
            "Euclidean cluster distance, m (> 0)",
        ),
        int(
            "cluster.min_size",
            d.cluster.min_size,
            "smallest cluster, points (>= 1)",
        ),
        dbl(
            "animal.min_thickness",
            d.min_thickness,
            "a cluster whose smallest principal standard deviation is below this fraction of its largest is flat or thin (a wall, a bar), not an animal, in (0, 1]",
        ),
        ParamSpec::new(
            "animal.pick",
            ParamValue::String("classifier".into()),
            "with several thick clusters on the ground: classifier (the one the VFH classifier accepts; the largest when it accepts none) or largest",
        ),
        dbl(
            "hooves.slab",
            d.hoof_slab,
            "legs are looked for in this lowest fraction of the animal's extent, in (0, 1]",
        ),
        int(
            "hooves.min_legs",
            d.min_legs,
            "fewer legs than this: no ground from the hooves (>= 3)",
        ),
        dbl(
            "hooves.confidence",
            d.hooves_confidence,
            "the confidence of a measurement on a hooves ground is multiplied by this, in (0, 1]",
        ),
        dbl(
            "hooves.join_tolerance",
            d.hooves_join_m,
            "the animal's pieces within this distance (m) of it join it: with no floor before its stance is looked for (a leg's lower part that occlusion split off), on a floor or a given ground those with 90% of their points inside its footprint box, > 0",
        ),
    ];
    specs.extend(measure::param_specs());
    specs
}

/// The ground found and the animal on it, before measuring.
#[derive(Debug, Clone, PartialEq)]
pub struct Grounded {
    pub source: GroundSource,
    /// The ground plane in the world frame, unit normal pointing up (towards the animal).
    pub plane_world: [f64; 4],
    /// The ground frame (z up, ground z = 0) in the world frame.
    pub world_from_ground: Rigid,
    /// The animal's points in the ground frame.
    pub animal: Vec<[f32; 3]>,
    /// Points after the filters.
    pub filtered_points: usize,
    /// Legs found (hooves ground only, else 0).
    pub legs: usize,
    /// How the ground was chosen, one line each.
    pub notes: Vec<String>,
}

/// A measured scan.
#[derive(Debug, Clone, PartialEq)]
pub struct ScanResult {
    pub grounded: Grounded,
    pub measurement: Measurement,
    /// Files merged.
    pub num_views: u32,
}

impl ScanResult {
    /// The measurement as a `BodySize` in the ground frame (`frame_id` `ground`, stamp 0,
    /// `animal_id` empty).
    pub fn body_size(&self) -> BodySize {
        self.measurement.to_body_size(
            Header {
                stamp: Time::from_ns(0),
                frame_id: "ground".into(),
            },
            "",
            self.num_views,
        )
    }

    /// The YAML `scan` prints: the BodySize as `ros2 topic echo` prints it, then
    /// `ground`, `ground_plane` (world frame) and `landmarks` (ground frame).
    pub fn to_yaml(&self) -> String {
        let mut out = crate::msg::yaml::body_size(&self.body_size());
        let _ = writeln!(out, "ground: {}", self.grounded.source.name());
        let p = self.grounded.plane_world;
        let _ = writeln!(
            out,
            "ground_plane: [{}]",
            p.map(crate::msg::yaml::float).join(", ")
        );
        let named = self.measurement.landmarks.named();
        if named.is_empty() {
            out.push_str("landmarks: {}\n");
        } else {
            out.push_str("landmarks:\n");
            for (name, l) in named {
                let q = l.position.map(crate::msg::yaml::float);
                let _ = writeln!(out, "  {name}: [{}]", q.join(", "));
            }
        }
        out
    }

    /// One line of JSON: the BodySize field names (NaN as `null`), `landmarks` (name to
    /// `[x, y, z]`, ground frame), `ground` and `ground_plane` (world frame).
    pub fn to_json(&self) -> String {
        let b = self.body_size();
        let mut out = String::from("{");
        let _ = write!(
            out,
            "\"header\":{{\"stamp\":{{\"sec\":{},\"nanosec\":{}}},\"frame_id\":{}}}",
            b.header.stamp.sec,
            b.header.stamp.nanosec,
            json_string(&b.header.frame_id)
        );
        let _ = write!(out, ",\"animal_id\":{}", json_string(&b.animal_id));
        let _ = write!(out, ",\"species\":{}", json_string(&b.species));
        for (name, v) in [
            ("withers_height_m", b.withers_height_m),
            ("hip_height_m", b.hip_height_m),
            ("back_height_m", b.back_height_m),
            ("chest_depth_m", b.chest_depth_m),
            ("chest_width_m", b.chest_width_m),
            ("rump_width_m", b.rump_width_m),
            ("body_length_m", b.body_length_m),
            ("heart_girth_m", b.heart_girth_m),
            ("estimated_weight_kg", b.estimated_weight_kg),
            ("confidence", f64::from(b.confidence)),
        ] {
            let _ = write!(out, ",\"{name}\":{}", json_number(v));
        }
        let _ = write!(
            out,
            ",\"num_points\":{},\"num_views\":{}",
            b.num_points, b.num_views
        );
        out.push_str(",\"landmarks\":{");
        for (i, (name, l)) in self.measurement.landmarks.named().into_iter().enumerate() {
            let q = l.position.map(json_number);
            let _ = write!(
                out,
                "{}\"{name}\":[{}]",
                if i > 0 { "," } else { "" },
                q.join(",")
            );
        }
        out.push('}');
        let _ = write!(
            out,
            ",\"ground\":\"{}\",\"ground_plane\":[{}]}}",
            self.grounded.source.name(),
            self.grounded.plane_world.map(json_number).join(",")
        );
        out
    }
}

/// A JSON number; NaN and infinities (which JSON cannot hold) as `null`.
pub fn json_number(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        "null".into()
    }
}

/// A JSON string literal.
pub fn json_string(s: &str) -> String {
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            c if (c as u32) < 0x20 => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Reads, merges, finds the ground and measures: the whole `scan`.
pub fn scan_files(
    inputs: &[ScanInput],
    species: Species,
    hint: GroundHint,
    params: &ScanParams,
) -> Result<ScanResult, ScanError> {
    let points = load(inputs)?;
    if points.is_empty() {
        return Err(ScanError::Empty {
            files: inputs.len(),
        });
    }
    let mut params = params.clone();
    if params.viewpoint.is_none() {
        // The sensors: each file's pose origin (the world origin without a pose).
        let mut sum = Vector3::zeros();
        for input in inputs {
            if let Some(p) = &input.pose {
                sum += read_pose(p)?.translation;
            }
        }
        params.viewpoint = Some((sum / inputs.len().max(1) as f64).into());
    }
    scan_points(&points, inputs.len() as u32, species, hint, &params)
}

/// Finds the ground under the animal in `points_world` and measures it.
pub fn scan_points(
    points_world: &[[f32; 3]],
    num_views: u32,
    species: Species,
    hint: GroundHint,
    params: &ScanParams,
) -> Result<ScanResult, ScanError> {
    let grounded = find_ground(points_world, hint, params)?;
    // On a stance found without a floor, the measurer must find the legs it stands on
    // (its legless fallback would measure a trunk lying on its side as well).
    let mut measure_params = params.measure.clone();
    if grounded.source == GroundSource::Hooves {
        measure_params.legless = false;
    }
    let mut measurement = match measure::measure(&grounded.animal, species, &measure_params) {
        Ok(m) => m,
        // A stance the measurer cannot stand on (no legs where it looks for them) was
        // not the animal's ground after all.
        Err(e) if grounded.source == GroundSource::Hooves => {
            return Err(ScanError::NoGround(format!(
                "no floor in the cloud, and the plane it seems to stand on ({} contacts) carries no measurable animal ({e})",
                grounded.legs
            )))
        }
        Err(e) => return Err(e.into()),
    };
    if grounded.source == GroundSource::Hooves {
        measurement.confidence *= params.hooves_confidence as f32;
        measurement.notes.push(format!(
            "ground from the animal's stance on {} contact(s) (no floor in the cloud): confidence x {}",
            grounded.legs, params.hooves_confidence
        ));
    }
    measurement.notes.extend(grounded.notes.iter().cloned());
    Ok(ScanResult {
        grounded,
        measurement,
        num_views,
    })
}

fn to_f64(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

fn to_f32(p: &Vector3<f64>) -> [f32; 3] {
    [p.x as f32, p.y as f32, p.z as f32]
}

/// Centroid and principal axes (columns, largest variance first) with their variances.
fn principal_axes<'a>(
    points: impl Iterator<Item = &'a [f32; 3]> + Clone,
) -> (Vector3<f64>, Matrix3<f64>, [f64; 3]) {
    let mut n = 0usize;
    let mut c = Vector3::zeros();
    for p in points.clone() {
        c += to_f64(p);
        n += 1;
    }
    c /= n.max(1) as f64;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = to_f64(p) - c;
        cov += d * d.transpose();
    }
    cov /= n.max(1) as f64;
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let axes = Matrix3::from_columns(&[
        eig.eigenvectors.column(order[0]).into_owned(),
        eig.eigenvectors.column(order[1]).into_owned(),
        eig.eigenvectors.column(order[2]).into_owned(),
    ]);
    let var = order.map(|i| eig.eigenvalues[i].max(0.0));
    (c, axes, var)
}

/// The canonical frame of a cloud: origin at its centroid, axes its principal axes, each
/// signed so the third moment along it is positive, right-handed. Intrinsic to the
/// points, so the filters' grids do not depend on the world frame they came in.
fn canonical_from_world(points: &[[f32; 3]]) -> Rigid {
    let (c, axes, _) = principal_axes(points.iter());
    let mut cols: Vec<Vector3<f64>> = (0..3).map(|i| axes.column(i).into_owned()).collect();
    for a in cols.iter_mut().take(2) {
        let skew: f64 = points.iter().map(|p| (to_f64(p) - c).dot(a).powi(3)).sum();
        if skew < 0.0 {
            *a = -*a;
        }
    }
    let z = cols[0].cross(&cols[1]);
    let world_from_canonical = Matrix3::from_columns(&[cols[0], cols[1], z]);
    let rotation = world_from_canonical.transpose();
    Rigid {
        rotation,
        translation: -(rotation * c),
    }
}

fn mean_row(points: &[[f32; 3]], idx: &[usize]) -> Vector3<f64> {
    let mut c = Vector3::zeros();
    for &i in idx {
        c += to_f64(&points[i]);
    }
    c / idx.len().max(1) as f64
}

/// The smaller in-plane standard deviation of `idx` about a plane with normal `n`.
fn in_plane_spread(points: &[[f32; 3]], idx: &[usize], n: &Vector3<f64>) -> f64 {
    let c = mean_row(points, idx);
    let mut cov = Matrix3::zeros();
    for &i in idx {
        let d = to_f64(&points[i]) - c;
        let d = d - n * n.dot(&d);
        cov += d * d.transpose();
    }
    cov /= idx.len().max(1) as f64;
    let mut ev: Vec<f64> = SymmetricEigen::new(cov)
        .eigenvalues
        .iter()
        .copied()
        .collect();
    ev.sort_by(f64::total_cmp);
    // The smallest is ~0 (the normal direction); the middle one is the narrower spread.
    ev[1].max(0.0).sqrt()
}

/// True when a cluster is thick enough in all three directions to be an animal.
fn is_thick(points: &[[f32; 3]], idx: &[usize], min_thickness: f64) -> bool {
    let (_, _, var) = principal_axes(idx.iter().map(|&i| &points[i]));
    var[0] > 0.0 && (var[2] / var[0]).sqrt() >= min_thickness
}

/// The `q` quantile of `v` (0..=1), `v` not empty.
/// Signed distances of `idx` to the plane.
fn distances(points: &[[f32; 3]], idx: &[usize], plane: &[f64; 4]) -> Vec<f64> {
    let n = Vector3::new(plane[0], plane[1], plane[2]);
    idx.iter()
        .map(|&i| n.dot(&to_f64(&points[i])) + plane[3])
        .collect()
}

/// When the animal `idx` stands on `plane`: the plane oriented towards it.
fn stands_on(
    points: &[[f32; 3]],
    idx: &[usize],
    plane: [f64; 4],
    params: &ScanParams,
) -> Option<[f64; 4]> {
    let mut d = distances(points, idx, &plane);
    let above = d.iter().filter(|&&v| v > 0.0).count();
    let (plane, mut d) = if above * 2 >= d.len() {
        (plane, d)
    } else {
        d.iter_mut().for_each(|v| *v = -*v);
        (plane.map(|v| -v), d)
    };
    let below = d
        .iter()
        .filter(|&&v| v < -2.0 * params.plane.distance_threshold_m)
        .count();
    let lowest = quantile(&mut d, 0.001);
    (below * 100 <= d.len() && lowest < params.contact_m).then_some(plane)
}

/// Finds the ground under the animal in `points_world` (see the module documentation)
/// and returns the animal's filtered points in the ground frame.
pub fn find_ground(
    points_world: &[[f32; 3]],
    hint: GroundHint,
    params: &ScanParams,
) -> Result<Grounded, ScanError> {
    let finite: Vec<[f32; 3]> = points_world
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .copied()
        .collect();
    if finite.is_empty() {
        return Err(ScanError::Empty { files: 0 });
    }
    let canon_from_world = canonical_from_world(&finite);
    let canonical = Cloud::new(
        finite
            .iter()
            .map(|p| to_f32(&canon_from_world.apply(&to_f64(p))))
            .collect(),
    );
    let voxels = voxel_grid(&canonical, &params.voxel)?;
    let filtered = statistical_outlier(&voxels, &params.statistical);
    let pts: Vec<[f32; 3]> = filtered.points().to_vec();
    if pts.len() < params.cluster.min_size {
        return Err(ScanError::NoAnimal(format!(
            "{} points are left after the filters, fewer than cluster.min_size = {}",
            pts.len(),
            params.cluster.min_size
        )));
    }
    let mut notes = Vec::new();
    let world_from_canon = canon_from_world.inverse();

    // A hint in the canonical frame.
    let up_c = match hint {
        GroundHint::Up(u) => {
            let u = Vector3::from(u);
            if !(u.norm() > 1e-9 && u.iter().all(|v| v.is_finite())) {
                return Err(ScanError::BadHint(format!(
                    "--up {u:?}: the up direction must be finite and not zero"
                )));
            }
            Some(canon_from_world.rotation * u.normalize())
        }
        _ => None,
    };
    let given_plane = match hint {
        GroundHint::Plane(p) => {
            let n = Vector3::new(p[0], p[1], p[2]);
            if !(n.norm() > 1e-9 && p.iter().all(|v| v.is_finite())) {
                return Err(ScanError::BadHint(format!(
                    "--ground {p:?}: the plane's normal (a, b, c) must be finite and not zero"
                )));
            }
            let s = 1.0 / n.norm();
            Some(canon_from_world.apply_plane(p.map(|v| v * s)))
        }
        _ => None,
    };

    let mut found: Option<(GroundSource, [f64; 4], Vec<usize>, usize)> = None;
    if let Some(plane) = given_plane {
        // Off the given plane (a floor in the cloud would join everything).
        let off: Vec<usize> = (0..pts.len())
            .filter(|&i| {
                let n = Vector3::new(plane[0], plane[1], plane[2]);
                (n.dot(&to_f64(&pts[i])) + plane[3]).abs() >= params.plane.distance_threshold_m
            })
            .collect();
        let animal = largest_animal(&pts, &off, params)?;
        let d = distances(&pts, &animal, &plane);
        let above = d.iter().filter(|&&v| v > 0.0).count();
        let plane = if above * 2 >= d.len() {
            plane
        } else {
            plane.map(|v| -v)
        };
        let animal: Vec<usize> = animal
            .into_iter()
            .filter(|&i| {
                let n = Vector3::new(plane[0], plane[1], plane[2]);
                n.dot(&to_f64(&pts[i])) + plane[3] > params.plane.distance_threshold_m
            })
            .collect();
        notes.push("ground plane given (--ground)".to_string());
        found = Some((GroundSource::Given, plane, animal, 0));
    }
    if found.is_none() {
        found = floor_ground(&pts, up_c, params, &mut notes)?;
    }
    if found.is_none() {
        let all: Vec<usize> = (0..pts.len()).collect();
        if let Some(up) = up_c {
            let animal = largest_animal(&pts, &all, params)?;
            let (plane, legs) = match hooves_plane(&pts, &animal, &up, params, true, 10) {
                Some((plane, legs)) => (plane, legs),
                None => {
                    let mut h: Vec<f64> =
                        animal.iter().map(|&i| up.dot(&to_f64(&pts[i]))).collect();
                    let low = quantile(&mut h, 0.001);
                    ([up.x, up.y, up.z, -low], 0)
                }
            };
            notes.push(format!(
                "ground perpendicular to --up through the animal's {}",
                if legs > 0 { "hooves" } else { "lowest points" }
            ));
            found = Some((GroundSource::Given, plane, animal, legs));
        } else {
            // No floor and no hint: the plane the animal stands on (crate::stance). The
            // stance needs every hoof, and occlusion (the far legs behind the near ones)
            // splits a leg's lower part off the body: the pieces near it join it.
            let animal = animal_with_pieces(&pts, &all, params)?;
            let animal_pts: Vec<[f32; 3]> = animal.iter().map(|&i| pts[i]).collect();
            // Thin legs (a lamb's) lose unequal parts of their feet to the filters: when
            // no stance is found, the contacts are looked for in a slab twice as deep,
            // grouped in cells half as large.
            let fine = StanceParams {
                contact: 2.0 * StanceParams::default().contact,
                contact_cell: 0.5 * StanceParams::default().contact_cell,
                ..StanceParams::default()
            };
            let stance = standing_plane(&animal_pts, None, &StanceParams::default()).or_else(|| {
                let s = standing_plane(&animal_pts, None, &fine);
                if s.is_some() {
                    notes.push(format!(
                        "stance found in a contact slab of {:.0}% of the animal's extent, contacts in {:.0} mm cells",
                        100.0 * fine.contact,
                        1e3 * fine.contact_cell
                    ));
                }
                s
            });
            match stance {
                Some(s) => {
                    notes.push(format!(
                        "ground from the animal's stance: {} contacts filling {:.0}% of their hull",
                        s.legs,
                        100.0 * s.fill
                    ));
                    // The filters thin the sparse hoof bottoms away: the plane is moved
                    // onto the soles of the unfiltered points.
                    let n = Vector3::new(s.plane[0], s.plane[1], s.plane[2]);
                    let mut h: Vec<f64> = animal_pts
                        .iter()
                        .map(|p| n.dot(&to_f64(p)) + s.plane[3])
                        .collect();
                    let height = quantile(&mut h, 0.999);
                    // Only the height is taken from the soles (the refined plane's height
                    // under the animal's centroid); the stance keeps its orientation, which
                    // the soles do not yet improve on every build.
                    let (plane, legs) = match on_soles(canonical.points(), s.plane, height) {
                        Some((refined, feet)) => {
                            let m = Vector3::new(refined[0], refined[1], refined[2]);
                            let shift = animal_pts
                                .iter()
                                .map(|p| {
                                    let q = to_f64(p);
                                    (m.dot(&q) + refined[3]) - (n.dot(&q) + s.plane[3])
                                })
                                .sum::<f64>()
                                / animal_pts.len().max(1) as f64;
                            notes.push(format!(
                                "standing plane moved {:.1} mm onto the soles of {feet} feet (unfiltered points)",
                                -1e3 * shift
                            ));
                            (
                                [s.plane[0], s.plane[1], s.plane[2], s.plane[3] + shift],
                                s.legs,
                            )
                        }
                        None => (s.plane, s.legs),
                    };
                    // The tilt from the anatomy: up in the left/right mirror plane, the
                    // front and hind soles on the ground.
                    let plane = match by_symmetry(canonical.points(), &animal_pts, plane, height)
                    {
                        Some(turned) => {
                            let a = Vector3::new(plane[0], plane[1], plane[2]);
                            let b = Vector3::new(turned[0], turned[1], turned[2]);
                            notes.push(format!(
                                "standing plane turned {:.2} deg to the animal's mirror plane and its front and hind soles",
                                a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees()
                            ));
                            turned
                        }
                        None => {
                            notes.push(
                                "the animal's mirror plane was not found: the stance's tilt is kept"
                                    .into(),
                            );
                            plane
                        }
                    };
                    found = Some((GroundSource::Hooves, plane, animal, legs));
                }
                None => {
                    return Err(ScanError::NoGround(format!(
                        "no plane of the cloud carries the animal (no floor) and it stands on no {} separate contacts ({} points after the filters)",
                        params.min_legs,
                        pts.len()
                    )))
                }
            }
        }
    }
    let Some((source, plane_c, animal, legs)) = found else {
        return Err(ScanError::NoGround("no ground candidate".into()));
    };
    let n = Vector3::new(plane_c[0], plane_c[1], plane_c[2]);
    let animal: Vec<usize> = animal
        .into_iter()
        .filter(|&i| n.dot(&to_f64(&pts[i])) + plane_c[3] > -params.plane.distance_threshold_m)
        .collect();
    if animal.is_empty() {
        return Err(ScanError::NoAnimal("no point above the ground".into()));
    }
    let animal = match params.pick {
        Pick::Largest => animal,
        // The hooves ground was found from this cluster's own legs: it is the animal,
        // whatever a piece of it above the soles looks like to the classifier.
        Pick::Classifier if source == GroundSource::Hooves => {
            notes.push(
                "animal: the cluster whose legs gave the ground (the classifier not asked)".into(),
            );
            animal
        }
        Pick::Classifier => {
            let eye = canon_from_world.apply(&Vector3::from(params.viewpoint.unwrap_or([0.0; 3])));
            classified_animal(&pts, animal, plane_c, &eye, params, &mut notes)?
        }
    };
    // Occlusion splits pieces off an animal on a floor or a given ground as it does off
    // a floorless one (the far side of the chest, a lower leg): the pieces within its
    // footprint join it (the hooves' animal has joined its pieces already).
    let animal = if source != GroundSource::Hooves {
        let (joined, pieces) = with_pieces_in_footprint(&pts, animal, plane_c, params)?;
        if pieces > 0 {
            notes.push(format!(
                "{pieces} piece(s) within the animal's footprint joined it ({} points in all)",
                joined.len()
            ));
        }
        joined
    } else {
        animal
    };
    let ground_from_canon = ground_frame(&pts, &animal, plane_c);
    let world_from_ground = world_from_canon.compose(&ground_from_canon.inverse());
    let animal_g = animal
        .iter()
        .map(|&i| to_f32(&ground_from_canon.apply(&to_f64(&pts[i]))))
        .collect();
    Ok(Grounded {
        source,
        plane_world: world_from_canon.apply_plane(plane_c),
        world_from_ground,
        animal: animal_g,
        filtered_points: pts.len(),
        legs,
        notes,
    })
}

/// The animal among the thick clusters standing above the ground `plane` (canonical
/// frame, unit normal up): with one, `animal` as found; with several, the one the
/// classifier accepts (seen from `eye`, canonical frame), or `animal` when it accepts
/// none.
fn classified_animal(
    pts: &[[f32; 3]],
    animal: Vec<usize>,
    plane: [f64; 4],
    eye: &Vector3<f64>,
    params: &ScanParams,
    notes: &mut Vec<String>,
) -> Result<Vec<usize>, ScanError> {
    let n = Vector3::new(plane[0], plane[1], plane[2]);
    let t = params.plane.distance_threshold_m;
    let above: Vec<usize> = (0..pts.len())
        .filter(|&i| n.dot(&to_f64(&pts[i])) + plane[3] > t)
        .collect();
    let sub: Vec<[f32; 3]> = above.iter().map(|&i| pts[i]).collect();
    let thick: Vec<Vec<usize>> = euclidean_clusters(&sub, &params.cluster)?
        .clusters
        .into_iter()
        .map(|c| c.into_iter().map(|i| above[i]).collect::<Vec<usize>>())
        .filter(|c| is_thick(pts, c, params.min_thickness))
        .collect();
    if thick.len() < 2 {
        return Ok(animal);
    }
    let ground = ground_frame(pts, &animal, plane);
    let clouds: Vec<Vec<[f32; 3]>> = thick
        .iter()
        .map(|c| {
            c.iter()
                .map(|&i| to_f32(&ground.apply(&to_f64(&pts[i]))))
                .collect()
        })
        .collect();
    let classifier = fused_classifier().map_err(ScanError::Classify)?;
    let picked = pick_among(&clouds, to_f32(&ground.apply(eye)), classifier)
        .map_err(|e| ScanError::Classify(e.to_string()))?;
    let Some((k, decision)) = picked else {
        notes.push(format!(
            "the classifier accepted none of the {} thick clusters on the ground: the largest is measured",
            thick.len()
        ));
        return Ok(animal);
    };
    let mine: std::collections::HashSet<usize> = animal.iter().copied().collect();
    let shared = thick[k].iter().filter(|i| mine.contains(i)).count();
    notes.push(format!(
        "animal: cluster {} of {} thick clusters on the ground ({} points), accepted by the classifier ({}, confidence {:.2})",
        k + 1,
        thick.len(),
        thick[k].len(),
        decision.species.as_deref().unwrap_or("-"),
        decision.confidence
    ));
    // The cluster found with the ground keeps its points down to the ground.
    if 2 * shared > thick[k].len() {
        Ok(animal)
    } else {
        Ok(thick[k].clone())
    }
}

/// The largest cluster of `idx` that is neither flat nor thin.
fn largest_animal(
    pts: &[[f32; 3]],
    idx: &[usize],
    params: &ScanParams,
) -> Result<Vec<usize>, ScanError> {
    let (clusters, k) = animal_cluster(pts, idx, params)?;
    Ok(clusters.into_iter().nth(k).unwrap_or_default())
}

/// The Euclidean clusters (`cluster.*`) of the points `idx` of `pts`, largest first, as
/// indices into `pts`.
fn clusters_of(
    pts: &[[f32; 3]],
    idx: &[usize],
    params: &ScanParams,
) -> Result<Vec<Vec<usize>>, ScanError> {
    let sub: Vec<[f32; 3]> = idx.iter().map(|&i| pts[i]).collect();
    Ok(euclidean_clusters(&sub, &params.cluster)?
        .clusters
        .into_iter()
        .map(|c| c.into_iter().map(|i| idx[i]).collect())
        .collect())
}

/// The clusters of `idx` (indices into `pts`, largest first) and which of them is the
/// animal: the largest that is neither flat nor thin.
fn animal_cluster(
    pts: &[[f32; 3]],
    idx: &[usize],
    params: &ScanParams,
) -> Result<(Vec<Vec<usize>>, usize), ScanError> {
    let clusters = clusters_of(pts, idx, params)?;
    let k = clusters
        .iter()
        .position(|c| is_thick(pts, c, params.min_thickness))
        .ok_or_else(|| {
            ScanError::NoAnimal(format!(
                "none of the {} clusters of at least cluster.min_size = {} points is thick enough (animal.min_thickness = {}): only flat or thin objects",
                clusters.len(),
                params.cluster.min_size,
                params.min_thickness
            ))
        })?;
    Ok((clusters, k))
}

/// The animal among the clusters of `idx` ([`animal_cluster`]) with every other cluster
/// (at least `cluster.min_size` points, so not stray pixels) that comes within
/// `hooves.join_tolerance` of it: the pieces occlusion split off it, such as a leg's
/// lower part seen below a gap.
fn animal_with_pieces(
    pts: &[[f32; 3]],
    idx: &[usize],
    params: &ScanParams,
) -> Result<Vec<usize>, ScanError> {
    let (clusters, k) = animal_cluster(pts, idx, params)?;
    let near = near_the_animal(pts, &clusters[k], params);
    let mut out = clusters[k].clone();
    for (_, c) in clusters
        .iter()
        .enumerate()
        .filter(|(j, c)| *j != k && near(c))
    {
        out.extend_from_slice(c);
    }
    Ok(out)
}

/// Whether a cluster comes within `hooves.join_tolerance` of the animal `idx`.
fn near_the_animal<'a>(
    pts: &'a [[f32; 3]],
    idx: &[usize],
    params: &ScanParams,
) -> impl Fn(&Vec<usize>) -> bool + 'a {
    let body: Vec<[f32; 3]> = idx.iter().map(|&i| pts[i]).collect();
    let tree = PointTree::new(&body);
    let reach = (params.hooves_join_m * params.hooves_join_m) as f32;
    move |c: &Vec<usize>| {
        c.iter()
            .any(|&i| tree.nearest_one(&pts[i]).is_some_and(|(_, d2)| d2 <= reach))
    }
}

/// The animal `idx` on `plane` with the other clusters above the plane that are its
/// pieces ([`crate::segment::join_pieces`] in the ground frame, x along its footprint's
/// long axis: within `hooves_join_m` of it, directly or through pieces that joined,
/// and mostly inside its footprint box; a gate or a person beside the animal stands
/// mostly outside it). Returns the points and the pieces joined.
fn with_pieces_in_footprint(
    pts: &[[f32; 3]],
    idx: Vec<usize>,
    plane: [f64; 4],
    params: &ScanParams,
) -> Result<(Vec<usize>, usize), ScanError> {
    let ground = ground_frame(pts, &idx, plane);
    let g: Vec<[f32; 3]> = pts
        .iter()
        .map(|p| {
            let q = ground.apply(&to_f64(p));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect();
    let mine: std::collections::HashSet<usize> = idx.iter().copied().collect();
    let t = params.plane.distance_threshold_m;
    let rest: Vec<usize> = (0..pts.len())
        .filter(|i| !mine.contains(i) && f64::from(g[*i][2]) > t)
        .collect();
    if rest.is_empty() {
        return Ok((idx, 0));
    }
    let others = clusters_of(pts, &rest, params)?;
    let pieces = PieceParams {
        join_m: params.hooves_join_m,
        ..PieceParams::default()
    };
    Ok(join_pieces(&g, &idx, &others, &pieces))
}

/// The floor: the best-supported candidate plane the animal stands on.
#[allow(clippy::type_complexity)]
fn floor_ground(
    pts: &[[f32; 3]],
    up: Option<Vector3<f64>>,
    params: &ScanParams,
    notes: &mut Vec<String>,
) -> Result<Option<(GroundSource, [f64; 4], Vec<usize>, usize)>, ScanError> {
    let mut ransac = params.plane.clone();
    if let Some(u) = up {
        ransac.constraint = AxisConstraint::Along {
            axis: [u.x, u.y, u.z],
            eps_rad: 10f64.to_radians(),
        };
    }
    let mut in_plane = vec![false; pts.len()];
    let mut candidates: Vec<([f64; 4], usize)> = Vec::new();
    for k in 0..params.max_planes {
        let rest: Vec<usize> = (0..pts.len()).filter(|&i| !in_plane[i]).collect();
        let sub: Vec<[f32; 3]> = rest.iter().map(|&i| pts[i]).collect();
        ransac.seed = params.plane.seed.wrapping_add(k as u64);
        let Some(fit) = fit_plane(&sub, &ransac) else {
            break;
        };
        if fit.inliers.len() < params.min_plane_inliers {
            break;
        }
        let inliers: Vec<usize> = fit.inliers.iter().map(|&i| rest[i]).collect();
        let n = Vector3::from(fit.normal());
        let spread = in_plane_spread(pts, &inliers, &n);
        if spread < params.min_plane_spread_m {
            // Not a floor (a band of an animal's flank, say); the planes left are
            // smaller still.
            break;
        }
        for &i in &inliers {
            in_plane[i] = true;
        }
        candidates.push((fit.coefficients, inliers.len()));
    }
    if candidates.is_empty() {
        notes.push("no plane spreads enough to be a floor".into());
        return Ok(None);
    }
    // Which candidate planes each point lies on (bit k: candidate k).
    let t = params.plane.distance_threshold_m;
    let on: Vec<u32> = pts
        .iter()
        .map(|p| {
            let q = to_f64(p);
            candidates
                .iter()
                .enumerate()
                .filter(|(_, (c, _))| (c[0] * q.x + c[1] * q.y + c[2] * q.z + c[3]).abs() < t)
                .fold(0u32, |bits, (k, _)| bits | (1 << k))
        })
        .collect();
    for (k, (plane, support)) in candidates.iter().enumerate() {
        let rest: Vec<usize> = (0..pts.len()).filter(|&i| on[i] & (1 << k) == 0).collect();
        if rest.is_empty() {
            continue;
        }
        // The animal: the largest thick cluster off this plane that is not mostly made
        // of another candidate (the floor joins everything when a wall is tried).
        let sub: Vec<[f32; 3]> = rest.iter().map(|&i| pts[i]).collect();
        let clusters = euclidean_clusters(&sub, &params.cluster)?;
        let animal = clusters
            .clusters
            .into_iter()
            .map(|c| c.into_iter().map(|i| rest[i]).collect::<Vec<usize>>())
            .find(|c| {
                let planar = c.iter().filter(|&&i| on[i] != 0).count();
                planar * 2 < c.len() && is_thick(pts, c, params.min_thickness)
            });
        let Some(animal) = animal else {
            continue;
        };
        // A floor meets the animal only where the hooves stand; a flat flank or back
        // that RANSAC took for a plane (clouds whose floor was cropped away) runs into
        // the rest of the body all along its edges.
        let attached = attached_share(pts, &animal, &on, k, params);
        if attached > MAX_FLOOR_ATTACHED {
            notes.push(format!(
                "plane {} of {}: {:.0}% of its points touch the animal, so it is part of it, not a floor",
                k + 1,
                candidates.len(),
                100.0 * attached
            ));
            continue;
        }
        if let Some(p) = stands_on(pts, &animal, *plane, params) {
            notes.push(format!(
                "floor: plane {} of {} candidate(s), {support} points ({:.1}% touching the animal), under an animal of {} points",
                k + 1,
                candidates.len(),
                100.0 * attached,
                animal.len()
            ));
            return Ok(Some((GroundSource::Floor, p, animal, 0)));
        }
    }
    notes.push(format!(
        "{} plane(s) found, none under an animal",
        candidates.len()
    ));
    Ok(None)
}

/// A floor candidate whose share of points within the cluster tolerance of the animal
/// is above this is part of the animal.
const MAX_FLOOR_ATTACHED: f64 = 0.05;

/// The share of candidate `k`'s points (a subsample) that lie within the cluster
/// tolerance of a point of the animal `idx`.
fn attached_share(
    pts: &[[f32; 3]],
    idx: &[usize],
    on: &[u32],
    k: usize,
    params: &ScanParams,
) -> f64 {
    let animal: Vec<[f32; 3]> = idx.iter().map(|&i| pts[i]).collect();
    let tree = PointTree::new(&animal);
    let members: Vec<usize> = (0..pts.len()).filter(|&i| on[i] & (1 << k) != 0).collect();
    if members.is_empty() {
        return 0.0;
    }
    let stride = members.len().div_ceil(4000).max(1);
    let tolerance_sq = (params.cluster.tolerance_m * params.cluster.tolerance_m) as f32;
    let (mut near, mut total) = (0usize, 0usize);
    for &i in members.iter().step_by(stride) {
        total += 1;
        if tree
            .nearest_one(&pts[i])
            .is_some_and(|(_, d)| d <= tolerance_sq)
        {
            near += 1;
        }
    }
    near as f64 / total as f64
}

/// The standing plane through the hooves of the animal `idx` when `up` is roughly up:
/// the plane and the number of legs, or `None` with fewer than `min_legs` legs. With
/// `fixed`, the normal stays `up` and only the height is taken from the hooves.
fn hooves_plane(
    pts: &[[f32; 3]],
    idx: &[usize],
    up: &Vector3<f64>,
    params: &ScanParams,
    fixed: bool,
    min_column: usize,
) -> Option<([f64; 4], usize)> {
    let mut up = up.normalize();
    let mut result = None;
    for round in 0..4 {
        let hooves = hooves_along(pts, idx, &up, params, min_column, round < 2 && !fixed)?;
        let plane = if fixed {
            let h = hooves.iter().map(|p| up.dot(p)).sum::<f64>() / hooves.len() as f64;
            [up.x, up.y, up.z, -h]
        } else {
            let mut n = plane_normal(&hooves)?;
            if n.dot(&up) < 0.0 {
                n = -n;
            }
            // A plane through the hooves far from the axis tried: not these legs.
            if n.dot(&up) < 30f64.to_radians().cos() {
                return None;
            }
            let c = hooves.iter().sum::<Vector3<f64>>() / hooves.len() as f64;
            up = n;
            [n.x, n.y, n.z, -n.dot(&c)]
        };
        result = Some((plane, hooves.len()));
        if fixed {
            break;
        }
    }
    // The animal stands on the plane: (nearly) all of it above.
    let (plane, legs) = result?;
    let d = distances(pts, idx, &plane);
    let below = d
        .iter()
        .filter(|&&v| v < -2.0 * params.plane.distance_threshold_m)
        .count();
    (below * 100 <= d.len()).then_some((plane, legs))
}

/// The least-squares normal of three or more points.
fn plane_normal(points: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    if points.len() < 3 {
        return None;
    }
    let c = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - c;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    let n = eig.eigenvectors.column(eig.eigenvalues.imin()).into_owned();
    (n.norm() > 0.5).then(|| n.normalize())
}

/// The lowest point of each leg of the animal `idx` along `up`, or `None` with fewer than
/// `min_legs` legs.
fn hooves_along(
    pts: &[[f32; 3]],
    idx: &[usize],
    up: &Vector3<f64>,
    params: &ScanParams,
    min_column: usize,
    loose: bool,
) -> Option<Vec<Vector3<f64>>> {
    let h: Vec<f64> = idx.iter().map(|&i| up.dot(&to_f64(&pts[i]))).collect();
    let mut sorted = h.clone();
    // Quantiles: a stray point below the hooves must not move the slab.
    let low = quantile(&mut sorted, 0.002);
    let high = quantile(&mut sorted, 0.999);
    let extent = high - low;
    if extent <= 0.0 {
        return None;
    }
    let slab_top = low + params.hoof_slab * extent;
    let slab: Vec<usize> = (0..idx.len()).filter(|&k| h[k] <= slab_top).collect();
    let sub: Vec<[f32; 3]> = slab.iter().map(|&k| pts[idx[k]]).collect();
    let columns = euclidean_clusters(
        &sub,
        &ClusterParams {
            min_size: min_column.max(2),
            ..params.cluster.clone()
        },
    )
    .ok()?;
    let mut hooves = Vec::new();
    for col in &columns.clusters {
        let (mut lo, mut hi, mut lowest) = (f64::MAX, f64::MIN, 0usize);
        for &c in col {
            let v = h[slab[c]];
            if v < lo {
                lo = v;
                lowest = c;
            }
            hi = hi.max(v);
        }
        // Loose while the direction is only roughly up (the far legs stand higher).
        let (reach, height) = if loose { (0.75, 0.25) } else { (0.5, 0.3) };
        let reaches_bottom = lo <= low + reach * (slab_top - low);
        let tall = hi - lo >= height * (slab_top - low);
        // A leg is a column: narrow across `up` for its height.
        let members: Vec<Vector3<f64>> = col
            .iter()
            .map(|&c| {
                let q = to_f64(&pts[idx[slab[c]]]);
                q - up * up.dot(&q)
            })
            .collect();
        let centre = members.iter().sum::<Vector3<f64>>() / members.len() as f64;
        let spread = (members
            .iter()
            .map(|m| (m - centre).norm_squared())
            .sum::<f64>()
            / members.len() as f64)
            .sqrt();
        let narrow = spread < 0.5 * (hi - lo);
        if reaches_bottom && tall && narrow {
            hooves.push(to_f64(&pts[idx[slab[lowest]]]));
        }
    }
    (hooves.len() >= params.min_legs).then_some(hooves)
}

/// The ground frame of the animal `idx` on `plane` (unit normal up): z up, ground z = 0,
/// origin under the animal's centroid, x along the longer principal axis of its ground
/// footprint (signed by its third moment), y = z x x.
fn ground_frame(pts: &[[f32; 3]], idx: &[usize], plane: [f64; 4]) -> Rigid {
    let z = Vector3::new(plane[0], plane[1], plane[2]).normalize();
    let c = mean_row(pts, idx);
    let foot = c - z * (z.dot(&c) + plane[3]);
    let mut cov = Matrix3::zeros();
    for &i in idx {
        let d = to_f64(&pts[i]) - c;
        let d = d - z * z.dot(&d);
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    let mut x = eig.eigenvectors.column(eig.eigenvalues.imax()).into_owned();
    x = (x - z * z.dot(&x)).normalize();
    let skew: f64 = idx
        .iter()
        .map(|&i| (to_f64(&pts[i]) - c).dot(&x).powi(3))
        .sum();
    if skew < 0.0 {
        x = -x;
    }
    let y = z.cross(&x);
    let rotation = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    Rigid {
        rotation,
        translation: -(rotation * foot),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn poses_are_checked() {
        let id = "1 0 0 0\n0 1 0 0\n0 0 1 0\n0 0 0 1\n";
        assert_eq!(parse_pose(id), Ok(Rigid::identity()));
        let t = parse_pose("0 -1 0 1.5  1 0 0 -2  0 0 1 0.25  0 0 0 1").expect("rigid");
        let p = t.apply(&Vector3::new(1.0, 0.0, 0.0));
        assert!((p - Vector3::new(1.5, -1.0, 0.25)).norm() < 1e-12);
        let e = parse_pose("1 0 0 0 0 1 0 0 0 0 1 0").expect_err("12");
        assert!(e.contains("holds 12 numbers"), "{e}");
        let e = parse_pose("2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1").expect_err("scale");
        assert!(e.contains("not orthonormal"), "{e}");
        let e = parse_pose("-1 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1").expect_err("mirror");
        assert!(e.contains("determinant"), "{e}");
        let e = parse_pose("1 0 0 0 0 1 0 0 0 0 1 0 0 0 1 1").expect_err("projective");
        assert!(e.contains("last row"), "{e}");
        let e = parse_pose("1 0 0 x 0 1 0 0 0 0 1 0 0 0 0 1").expect_err("word");
        assert!(e.contains("'x' is not a number"), "{e}");
    }

    #[test]
    fn rigid_transforms_compose_and_move_planes() {
        let a = parse_pose("0 -1 0 1  1 0 0 2  0 0 1 3  0 0 0 1").expect("a");
        let b = parse_pose("1 0 0 0  0 0 -1 0  0 1 0 -1  0 0 0 1").expect("b");
        let p = Vector3::new(0.3, -0.2, 0.7);
        let ab = a.compose(&b);
        assert!((ab.apply(&p) - a.apply(&b.apply(&p))).norm() < 1e-12);
        assert!((ab.inverse().apply(&ab.apply(&p)) - p).norm() < 1e-12);
        // The plane z = 0.5 moved by `a` contains the moved points of the plane.
        let plane = a.apply_plane([0.0, 0.0, 1.0, -0.5]);
        let q = a.apply(&Vector3::new(4.0, -1.0, 0.5));
        assert!((plane[0] * q.x + plane[1] * q.y + plane[2] * q.z + plane[3]).abs() < 1e-12);
        let back = parse_pose(&a.to_row_major().map(|v| v.to_string()).join(" ")).expect("rt");
        assert_eq!(back, a);
    }

    #[test]
    fn inputs_split_at_the_last_at_sign() {
        assert_eq!(
            ScanInput::parse("a/b.pcd@a/b.pose"),
            ScanInput {
                cloud: "a/b.pcd".into(),
                pose: Some("a/b.pose".into())
            }
        );
        assert_eq!(ScanInput::parse("x.ply").pose, None);
        assert_eq!(ScanInput::parse("x.ply@").pose, None);
    }

    #[test]
    fn json_holds_nulls_and_escapes() {
        assert_eq!(json_number(f64::NAN), "null");
        assert_eq!(json_number(1.25), "1.25");
        assert_eq!(json_string("a\"b\\c\n"), "\"a\\\"b\\\\c\\u000a\"");
    }

    #[test]
    fn params_resolve_and_are_checked_by_name() {
        use crate::params::ParamOverride;
        let specs = param_specs();
        let resolve = |k: &str, v: &str| {
            let o = ParamOverride {
                node: None,
                name: k.into(),
                value: ParamValue::parse(v).expect("yaml"),
            };
            Params::resolve(&specs, "/scan", "scan", &[], &[o])
                .map_err(|e| e.to_string())
                .and_then(|p| ScanParams::from_params(&p).map_err(|e| e.to_string()))
        };
        assert_eq!(
            resolve("plane.seed", "0").expect("defaults"),
            ScanParams::default()
        );
        for (k, v) in [
            ("voxel_grid.leaf_size", "0.0"),
            ("hooves.min_legs", "2"),
            ("plane.probability", "1.0"),
            ("animal.min_thickness", "1.5"),
            ("measure.slice_m", "-1.0"),
            ("no.such_key", "1"),
        ] {
            let e = resolve(k, v).expect_err(k);
            assert!(e.contains(k), "{e}");
        }
    }
}
