//! The segmenter stage: finds the ground plane (RANSAC, PCL semantics), optionally removes
//! further planes (walls), splits what is left into Euclidean clusters (PCL semantics),
//! and expresses the clusters in a ground-aligned frame.
//!
//! | step | module | PCL counterpart |
//! |---|---|---|
//! | ground plane | [`ransac`] | `RandomSampleConsensus` + `SACMODEL_PERPENDICULAR_PLANE`, `refineModel` |
//! | walls (`plane.extra_planes`) | [`ransac`] | the same with `SACMODEL_PARALLEL_PLANE` |
//! | rails (`rails.min_length`, off by default) | [`rails`] | none (long thin horizontal bars, and the posts they end at, taken out before the clusters) |
//! | clusters | [`cluster`] | `EuclideanClusterExtraction` (the same partition) |
//! | an object's pieces (for the measurer's input, not the segmenter's output) | [`pieces`] | none |
//!
//! # The ground-aligned frame (`ground_frame_id`, default `ground`)
//!
//! A right-handed frame fixed by the ground plane and the camera:
//! - **z** is the ground's unit normal pointing up (to the side the camera is on, or along
//!   `plane.axis` when one is given), and the ground is `z = 0`: a point's z is its height
//!   above the ground, so heights downstream need no plane math;
//! - **x** is the camera's optical axis (camera z, forward) projected onto the ground,
//!   normalized (the camera's x axis projected, if the camera looks within about 5° of
//!   straight down or up, [`STRAIGHT_DOWN_SIN`]);
//! - **y** = z × x (to the left, looking along x);
//! - the **origin** is the foot of the camera's optical centre on the ground, so the
//!   camera sits at `(0, 0, h)` with `h` its height above the ground.
//!
//! The transform is [`Segmentation::ground_from_camera`] (`p_ground = R (p_camera - o)`).
//!
//! # Outputs
//! - the clusters: one unorganized cloud in the ground frame of the points of every kept
//!   cluster (size within `[cluster.min_size, cluster.max_size]`), the input's extra
//!   fields kept, plus a `uint32` field `label` (0 for the largest cluster, 1 for the
//!   next, ...: PCL's order, ties by first point index); the points of cluster 0 come
//!   first, each cluster's points in input order;
//! - the ground plane: `[a, b, c, d]` in the input (camera) frame, unit normal pointing up
//!   (see above), `a x + b y + c z + d = 0`, `d` the camera's height when the camera
//!   frame's origin is its optical centre.
//!
//! A frame with no points, no ground plane, or no cluster of an acceptable size is an
//! error ([`SegmentError`]): the node logs it as a warning and publishes nothing for it.

pub mod cluster;
pub mod pieces;
pub mod rails;
pub mod ransac;

use crate::cloud::{Cloud, CloudError, Field};
use crate::params::{
    double_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
pub use cluster::{euclidean_clusters, ClusterError, ClusterParams, Clusters};
use nalgebra::{Isometry3, Matrix3, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};
pub use pieces::{join_pieces, labelled_with_pieces, PieceParams};
pub use ransac::{fit_plane, least_squares_plane, AxisConstraint, PlaneFit, RansacParams, Refit};
use thiserror::Error;

/// Everything the segmenter needs to know.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `ground` | 0.02 m, 1000 it., p 0.99, normal within 30° of camera -y | the ground RANSAC |
/// | `ground_min_inliers` | 100 | fewer inliers: no ground |
/// | `extra_planes` | 0 | walls to remove after the ground |
/// | `extra_min_inliers` | 1000 | a smaller plane is not removed (and ends the search) |
/// | `extra_eps_rad` | 10° | a wall's normal within this of horizontal |
/// | `rails_min_length_m` | 0 (off) | bars at least this long, thin and horizontal, and the posts they end at, are taken out before the clusters ([`rails`]) |
/// | `cluster` | 0.05 m, 50, 1,000,000 | the Euclidean clusters |
/// | `ground_frame_id` | `ground` | frame_id of the clusters cloud |
#[derive(Debug, Clone, PartialEq)]
pub struct SegmentParams {
    pub ground: RansacParams,
    pub ground_min_inliers: usize,
    pub extra_planes: usize,
    pub extra_min_inliers: usize,
    pub extra_eps_rad: f64,
    pub rails_min_length_m: f64,
    pub cluster: ClusterParams,
    pub ground_frame_id: String,
}

/// The camera optical frame's "up" for a level camera (y points down in it).
pub const DEFAULT_AXIS: [f64; 3] = [0.0, -1.0, 0.0];
/// The default tolerance of the ground normal about [`DEFAULT_AXIS`], degrees.
pub const DEFAULT_EPS_ANGLE_DEG: f64 = 30.0;

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams {
            ground: RansacParams {
                constraint: AxisConstraint::Along {
                    axis: DEFAULT_AXIS,
                    eps_rad: DEFAULT_EPS_ANGLE_DEG.to_radians(),
                },
                ..RansacParams::default()
            },
            ground_min_inliers: 100,
            extra_planes: 0,
            extra_min_inliers: 1000,
            extra_eps_rad: 10f64.to_radians(),
            rails_min_length_m: 0.0,
            cluster: ClusterParams::default(),
            ground_frame_id: "ground".into(),
        }
    }
}

/// Why a frame could not be segmented (the frame is dropped, the node goes on).
#[derive(Debug, Error, PartialEq)]
pub enum SegmentError {
    /// No finite point at all.
    #[error("empty cloud (no finite points)")]
    Empty,
    /// No plane within the axis constraint, or too few inliers.
    #[error("no ground plane: {0}")]
    NoGround(String),
    /// Nothing of an acceptable size is left after removing the planes.
    #[error("no cluster of cluster.min_size..cluster.max_size = {min}..{max} points ({detail})")]
    NoClusters {
        min: usize,
        max: usize,
        detail: String,
    },
    #[error(transparent)]
    Cluster(#[from] ClusterError),
    #[error("output cloud: {0}")]
    Cloud(#[from] CloudError),
}

/// The result of segmenting one cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Segmentation {
    /// The ground plane in the input frame, unit normal up (see the module docs).
    pub ground: [f64; 4],
    /// Input indices of the ground inliers, ascending.
    pub ground_inliers: Vec<usize>,
    /// Further planes removed (walls): coefficients and the number of their points.
    pub extra_planes: Vec<([f64; 4], usize)>,
    /// Rails removed (`rails_min_length_m`), in the input frame.
    pub rails: Vec<rails::Rail>,
    /// The posts those rails end at, removed with them (one per rail end that found one:
    /// a post several rails end at is listed for each).
    pub posts: Vec<rails::Post>,
    /// Kept clusters, largest first, input indices ascending.
    pub clusters: Vec<Vec<usize>>,
    /// Sizes of components dropped for exceeding `cluster.max_size`.
    pub too_large: Vec<usize>,
    /// The rigid transform into the ground-aligned frame.
    pub ground_from_camera: Isometry3<f64>,
}

/// A camera whose optical axis is within this angle's sine of the ground normal "looks
/// straight down" (or up): its projected axis would be noise, so the ground frame's x is
/// its x axis projected instead (about 5 degrees).
pub const STRAIGHT_DOWN_SIN: f64 = 0.087;

/// The ground-aligned frame of a plane with unit normal `n` pointing up and offset `d`.
pub fn ground_from_camera(plane: [f64; 4]) -> Isometry3<f64> {
    let z = Vector3::new(plane[0], plane[1], plane[2]).normalize();
    let project = |v: Vector3<f64>| v - z * z.dot(&v);
    let mut x = project(Vector3::z());
    if x.norm() < STRAIGHT_DOWN_SIN {
        x = project(Vector3::x());
    }
    let x = x.normalize();
    let y = z.cross(&x);
    // Rows x, y, z: coordinates along the new axes.
    let r = Matrix3::from_rows(&[x.transpose(), y.transpose(), z.transpose()]);
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r));
    // Origin: the camera centre's foot on the plane, o = -d n (n . o + d = 0).
    let origin = -z * plane[3];
    let t = -(rotation * origin);
    Isometry3::from_parts(Translation3::from(t), rotation)
}

/// Segments `cloud` (any frame; non-finite points are ignored).
pub fn segment(cloud: &Cloud, params: &SegmentParams) -> Result<Segmentation, SegmentError> {
    let finite = cloud.finite_indices();
    if finite.is_empty() {
        return Err(SegmentError::Empty);
    }
    let points: Vec<[f32; 3]> = finite.iter().map(|&i| cloud.points()[i]).collect();
    let fit = fit_plane(&points, &params.ground).ok_or_else(|| {
        SegmentError::NoGround(format!(
            "no plane of {} points satisfies the plane.axis/plane.eps_angle constraint",
            points.len()
        ))
    })?;
    if fit.inliers.len() < params.ground_min_inliers {
        return Err(SegmentError::NoGround(format!(
            "the best plane has {} inliers, fewer than plane.min_inliers = {}",
            fit.inliers.len(),
            params.ground_min_inliers
        )));
    }
    let mut ground = fit.coefficients;
    let up = match params.ground.constraint {
        AxisConstraint::Along { axis, .. } => {
            Vector3::from(axis).dot(&Vector3::new(ground[0], ground[1], ground[2]))
        }
        _ => ground[3],
    };
    if up < 0.0 {
        ground = ground.map(|v| -v);
    }
    // Points left after the ground (positions into `points`).
    let mut is_plane = vec![false; points.len()];
    for &i in &fit.inliers {
        is_plane[i] = true;
    }
    let mut extra = Vec::new();
    let normal = [ground[0], ground[1], ground[2]];
    for k in 0..params.extra_planes {
        let rest: Vec<usize> = (0..points.len()).filter(|&i| !is_plane[i]).collect();
        let sub: Vec<[f32; 3]> = rest.iter().map(|&i| points[i]).collect();
        let p = RansacParams {
            constraint: AxisConstraint::Across {
                axis: normal,
                eps_rad: params.extra_eps_rad,
            },
            seed: params.ground.seed.wrapping_add(k as u64 + 1),
            ..params.ground.clone()
        };
        match fit_plane(&sub, &p) {
            Some(w) if w.inliers.len() >= params.extra_min_inliers => {
                for &i in &w.inliers {
                    is_plane[rest[i]] = true;
                }
                extra.push((w.coefficients, w.inliers.len()));
            }
            _ => break,
        }
    }
    // Off by default: the points are not gathered for it.
    let (rails, posts) = if params.rails_min_length_m > 0.0 {
        let rest: Vec<usize> = (0..points.len()).filter(|&i| !is_plane[i]).collect();
        let sub: Vec<[f32; 3]> = rest.iter().map(|&i| points[i]).collect();
        let found = rails::find_rails(
            &sub,
            normal,
            params.rails_min_length_m,
            params.cluster.tolerance_m,
        )?;
        for (&i, on) in rest.iter().zip(rails::on_rails(&sub, &found)) {
            is_plane[i] |= on;
        }
        // The posts they end at, among the points left.
        let rest: Vec<usize> = (0..points.len()).filter(|&i| !is_plane[i]).collect();
        let sub: Vec<[f32; 3]> = rest.iter().map(|&i| points[i]).collect();
        let (posts, on) = rails::find_posts(&sub, normal, &found);
        for (&i, on) in rest.iter().zip(on) {
            is_plane[i] |= on;
        }
        (found, posts)
    } else {
        (Vec::new(), Vec::new())
    };
    let rest: Vec<usize> = (0..points.len()).filter(|&i| !is_plane[i]).collect();
    let sub: Vec<[f32; 3]> = rest.iter().map(|&i| points[i]).collect();
    let found = euclidean_clusters(&sub, &params.cluster)?;
    if found.clusters.is_empty() {
        let detail = if let Some(big) = found.too_large.first() {
            format!(
                "one cluster of {big} points exceeds cluster.max_size; {} smaller than min",
                found.too_small
            )
        } else {
            format!(
                "{} points off the planes, {} components all below min",
                sub.len(),
                found.too_small
            )
        };
        return Err(SegmentError::NoClusters {
            min: params.cluster.min_size,
            max: params.cluster.max_size,
            detail,
        });
    }
    let clusters = found
        .clusters
        .iter()
        .map(|c| c.iter().map(|&i| finite[rest[i]]).collect())
        .collect();
    let ground_inliers = fit.inliers.iter().map(|&i| finite[i]).collect();
    Ok(Segmentation {
        ground,
        ground_inliers,
        extra_planes: extra,
        rails,
        posts,
        clusters,
        too_large: found.too_large,
        ground_from_camera: ground_from_camera(ground),
    })
}

/// The clusters cloud: the clusters' points in the ground frame with a `label` field,
/// header `frame_id` and the input's stamp (see the module docs).
pub fn clusters_cloud(
    cloud: &Cloud,
    seg: &Segmentation,
    frame_id: &str,
) -> Result<Cloud, SegmentError> {
    let indices: Vec<usize> = seg.clusters.iter().flatten().copied().collect();
    let labels: Vec<u32> = seg
        .clusters
        .iter()
        .enumerate()
        .flat_map(|(l, c)| std::iter::repeat_n(l as u32, c.len()))
        .collect();
    let mut out = cloud.select(&indices);
    out.remove_field("label");
    for p in out.points_mut() {
        let q =
            seg.ground_from_camera * Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        *p = [q.x as f32, q.y as f32, q.z as f32];
    }
    out.add_field(Field::from_u32("label", &labels))?;
    out.frame_id = frame_id.to_string();
    Ok(out)
}

fn invalid(name: &str, reason: &str, value: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.to_string(),
    }
}

fn positive(p: &Params, name: &str) -> Result<f64, ParamError> {
    let v = p.f64(name)?;
    if v.is_finite() && v > 0.0 {
        Ok(v)
    } else {
        Err(invalid(name, "must be > 0", v))
    }
}

fn non_negative(p: &Params, name: &str) -> Result<f64, ParamError> {
    let v = p.f64(name)?;
    if v.is_finite() && v >= 0.0 {
        Ok(v)
    } else {
        Err(invalid(name, "must be >= 0", v))
    }
}

fn angle_deg(p: &Params, name: &str) -> Result<f64, ParamError> {
    let v = p.f64(name)?;
    if v.is_finite() && v > 0.0 && v <= 90.0 {
        Ok(v.to_radians())
    } else {
        Err(invalid(name, "must be in (0, 90] degrees", v))
    }
}

fn at_least_one(p: &Params, name: &str) -> Result<usize, ParamError> {
    match p.usize(name)? {
        0 => Err(invalid(name, "must be >= 1", 0)),
        v => Ok(v),
    }
}

impl SegmentParams {
    /// The parameters as the node's [`Params`] give them, each checked, naming the bad one.
    pub fn from_params(p: &Params) -> Result<SegmentParams, ParamError> {
        let axis = p.f64s("plane.axis")?;
        let constraint = match axis {
            [] => AxisConstraint::None,
            [x, y, z] if [x, y, z].iter().all(|v| v.is_finite()) => {
                if *x == 0.0 && *y == 0.0 && *z == 0.0 {
                    AxisConstraint::None
                } else {
                    AxisConstraint::Along {
                        axis: [*x, *y, *z],
                        eps_rad: angle_deg(p, "plane.eps_angle")?,
                    }
                }
            }
            _ => {
                return Err(invalid(
                    "plane.axis",
                    "must be [x, y, z] (finite) or [] / [0, 0, 0] for no constraint",
                    format!("{axis:?}"),
                ))
            }
        };
        let probability = p.f64("plane.probability")?;
        if probability.is_nan() || probability <= 0.0 || probability >= 1.0 {
            return Err(invalid(
                "plane.probability",
                "must be in (0, 1)",
                probability,
            ));
        }
        let seed = p.i64("plane.seed")?;
        let min_size = at_least_one(p, "cluster.min_size")?;
        let max_size = p.usize("cluster.max_size")?;
        if max_size < min_size {
            return Err(invalid(
                "cluster.max_size",
                &format!("must be >= cluster.min_size ({min_size})"),
                max_size,
            ));
        }
        let ground_frame_id = p.string("ground_frame_id")?;
        if ground_frame_id.is_empty() {
            return Err(invalid("ground_frame_id", "must not be empty", "\"\""));
        }
        Ok(SegmentParams {
            ground: RansacParams {
                distance_threshold_m: positive(p, "plane.distance_threshold")?,
                max_iterations: at_least_one(p, "plane.max_iterations")?,
                probability,
                constraint,
                refine_iterations: p.usize("plane.refine_iterations")?,
                seed: seed as u64,
            },
            ground_min_inliers: at_least_one(p, "plane.min_inliers")?,
            extra_planes: p.usize("plane.extra_planes")?,
            extra_min_inliers: at_least_one(p, "plane.extra_min_inliers")?,
            extra_eps_rad: angle_deg(p, "plane.extra_eps_angle")?,
            rails_min_length_m: non_negative(p, "rails.min_length")?,
            cluster: ClusterParams {
                tolerance_m: positive(p, "cluster.tolerance")?,
                min_size,
                max_size,
            },
            ground_frame_id: ground_frame_id.to_string(),
        })
    }
}

/// The segmenter node's parameters, defaults from the cattle paper and PCL.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = SegmentParams::default();
    let g = &d.ground;
    let dbl = |name: &str, v: f64, doc: &str| ParamSpec::new(name, ParamValue::Double(v), doc);
    let int =
        |name: &str, v: usize, doc: &str| ParamSpec::new(name, ParamValue::Integer(v as i64), doc);
    let specs = vec![
        dbl(
            "plane.distance_threshold",
            g.distance_threshold_m,
            "RANSAC inlier distance to the plane, m (strictly less, as PCL)",
        ),
        int(
            "plane.max_iterations",
            g.max_iterations,
            "RANSAC iteration cap (fewer when plane.probability is reached first)",
        ),
        dbl(
            "plane.probability",
            g.probability,
            "RANSAC confidence of drawing one outlier-free sample, in (0, 1)",
        ),
        ParamSpec::new(
            "plane.axis",
            ParamValue::DoubleArray(DEFAULT_AXIS.to_vec()),
            "expected up direction of the ground normal in the input frame (default: camera -y, a level camera); [0, 0, 0]: any plane",
        ),
        dbl(
            "plane.eps_angle",
            DEFAULT_EPS_ANGLE_DEG,
            "largest angle between the ground normal and plane.axis, degrees, in (0, 90]",
        ),
        int(
            "plane.min_inliers",
            d.ground_min_inliers,
            "a best plane with fewer inliers means no ground in this frame",
        ),
        int(
            "plane.refine_iterations",
            g.refine_iterations,
            "least-squares refits of the plane on its inliers, at most (PCL's refineModel); 0: none",
        ),
        int("plane.seed", 0, "seed of the RANSAC sampling (same seed, same planes)"),
        int(
            "plane.extra_planes",
            d.extra_planes,
            "further planes (walls: normal horizontal) to remove after the ground",
        ),
        int(
            "plane.extra_min_inliers",
            d.extra_min_inliers,
            "a further plane with fewer inliers is not removed (and ends the search)",
        ),
        dbl(
            "plane.extra_eps_angle",
            d.extra_eps_rad.to_degrees(),
            "largest tilt of a wall's normal from horizontal, degrees, in (0, 90]",
        ),
        dbl(
            "rails.min_length",
            d.rails_min_length_m,
            "bars at least this long (m), thin and within 15 degrees of horizontal (a crush's rails) are taken out before the clusters, with the posts they end at; 0: off",
        ),
        dbl(
            "cluster.tolerance",
            d.cluster.tolerance_m,
            "Euclidean cluster distance, m (neighbours strictly closer, as PCL)",
        ),
        int(
            "cluster.min_size",
            d.cluster.min_size,
            "smallest cluster kept, points",
        ),
        int(
            "cluster.max_size",
            d.cluster.max_size,
            "largest cluster kept, points",
        ),
        ParamSpec::new(
            "ground_frame_id",
            ParamValue::String(d.ground_frame_id.clone()),
            "frame_id of the clusters cloud (z up, ground at z = 0, x = camera forward on the ground)",
        ),
    ];
    with_ranges(specs, &RANGES)
}

/// The limits of the segmenter's numeric parameters (ranges `ros2 param describe` shows).
pub const RANGES: [(&str, ParamRange); 5] = [
    ("plane.distance_threshold", double_range(0.0001, 10.0)),
    ("plane.eps_angle", double_range(0.01, 90.0)),
    ("plane.extra_eps_angle", double_range(0.01, 90.0)),
    ("rails.min_length", double_range(0.0, 100.0)),
    ("cluster.tolerance", double_range(0.0001, 10.0)),
];

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::rng::SplitMix64;

    /// A floor seen by a level camera 1.2 m above it (camera frame: y down, z forward),
    /// plus a box standing on it and a far wall.
    fn scene() -> Cloud {
        let mut rng = SplitMix64::new(4);
        let mut pts = Vec::new();
        for i in 0..80 {
            for j in 0..80 {
                let x = -2.0 + i as f64 * 0.05;
                let z = 1.0 + j as f64 * 0.05;
                pts.push([x as f32, (1.2 + rng.gaussian() * 0.003) as f32, z as f32]);
            }
        }
        // A box 0.5 m high on the floor at z = 2.5.
        for i in 0..20 {
            for j in 0..20 {
                let x = -0.25 + i as f64 * 0.025;
                let y = 1.2 - 0.05 - j as f64 * 0.025;
                pts.push([x as f32, y as f32, 2.5]);
            }
        }
        // A big wall at z = 6, from 0.1 m above the floor.
        for i in 0..100 {
            for j in 0..60 {
                pts.push([
                    (-2.0 + i as f64 * 0.04) as f32,
                    (1.1 - j as f64 * 0.04) as f32,
                    6.0,
                ]);
            }
        }
        pts.push([f32::NAN; 3]);
        Cloud::new(pts).with_header("camera_optical_frame", 17)
    }

    #[test]
    fn a_camera_looking_nearly_straight_down_keeps_its_x_axis() {
        // The optical axis 1 degree off the ground's downward normal: x is the camera's
        // x axis on the ground, not the (noisy) projection of the optical axis.
        let a = 1f64.to_radians();
        let n = [0.0, a.sin(), -a.cos()];
        let g = ground_from_camera([-n[0], -n[1], -n[2], 3.0]);
        let x = g.rotation * Vector3::x();
        assert!((x - Vector3::x()).norm() < 1e-9, "{x:?}");
    }

    #[test]
    fn ground_frame_puts_the_floor_at_zero_and_x_forward() {
        let seg = segment(&scene(), &SegmentParams::default()).expect("segments");
        let n = Vector3::new(seg.ground[0], seg.ground[1], seg.ground[2]);
        assert!((n.norm() - 1.0).abs() < 1e-9);
        assert!(n.dot(&Vector3::new(0.0, -1.0, 0.0)) > 0.999, "{n:?}");
        assert!((seg.ground[3] - 1.2).abs() < 0.005, "{:?}", seg.ground);
        assert_eq!(seg.ground_inliers.len(), 6400);
        let t = seg.ground_from_camera;
        let camera = t * Point3::origin();
        assert!(camera.x.abs() < 1e-9 && camera.y.abs() < 1e-9);
        assert!((camera.z - 1.2).abs() < 0.005);
        let ahead = t * Point3::new(0.0, 1.2, 3.0);
        assert!((ahead.x - 3.0).abs() < 0.01 && ahead.y.abs() < 0.01 && ahead.z.abs() < 0.01);
        let right = t.rotation * Vector3::x();
        assert!(
            (right.y + 1.0).abs() < 0.01,
            "camera x is to the right: ground -y"
        );
        // Proper rotation.
        assert!((t.rotation.to_rotation_matrix().matrix().determinant() - 1.0).abs() < 1e-9);
    }

    #[test]
    fn clusters_come_out_labelled_in_the_ground_frame() {
        let cloud = scene();
        let seg = segment(&cloud, &SegmentParams::default()).expect("segments");
        // The wall (6000) and the box (400), largest first.
        let sizes: Vec<usize> = seg.clusters.iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![6000, 400]);
        let out = clusters_cloud(&cloud, &seg, "ground").expect("cloud");
        assert_eq!(out.frame_id, "ground");
        assert_eq!(out.stamp_ns, 17);
        assert_eq!(out.len(), 6400);
        let labels = out.field("label").expect("label").to_u32_vec();
        assert_eq!(labels.iter().filter(|&&l| l == 1).count(), 400);
        // The box stands on the floor: its heights are 0.05 .. 0.525 m.
        let zs: Vec<f32> = out
            .points()
            .iter()
            .zip(&labels)
            .filter(|(_, &l)| l == 1)
            .map(|(p, _)| p[2])
            .collect();
        let lo = zs.iter().copied().fold(f32::MAX, f32::min);
        let hi = zs.iter().copied().fold(f32::MIN, f32::max);
        assert!(
            (lo - 0.05).abs() < 0.01 && (hi - 0.525).abs() < 0.01,
            "{lo} {hi}"
        );
    }

    #[test]
    fn walls_can_be_removed() {
        let p = SegmentParams {
            extra_planes: 1,
            ..SegmentParams::default()
        };
        let seg = segment(&scene(), &p).expect("segments");
        assert_eq!(seg.extra_planes.len(), 1);
        assert_eq!(seg.extra_planes[0].1, 6000);
        let sizes: Vec<usize> = seg.clusters.iter().map(Vec::len).collect();
        assert_eq!(sizes, vec![400]);
    }

    #[test]
    fn bad_frames_are_errors_not_panics() {
        let p = SegmentParams::default();
        assert_eq!(segment(&Cloud::default(), &p), Err(SegmentError::Empty));
        assert_eq!(
            segment(&Cloud::new(vec![[f32::NAN; 3]; 5]), &p),
            Err(SegmentError::Empty)
        );
        // Only a wall: nothing within 30 degrees of camera -y.
        let wall: Vec<[f32; 3]> = (0..2000)
            .map(|i| [(i % 50) as f32 * 0.02, (i / 50) as f32 * 0.02, 3.0])
            .collect();
        assert!(matches!(
            segment(&Cloud::new(wall), &p),
            Err(SegmentError::NoGround(_))
        ));
        // A floor alone: nothing left to cluster.
        let floor: Vec<[f32; 3]> = (0..2000)
            .map(|i| [(i % 50) as f32 * 0.02, 1.0, (i / 50) as f32 * 0.02])
            .collect();
        assert!(matches!(
            segment(&Cloud::new(floor), &p),
            Err(SegmentError::NoClusters { .. })
        ));
        // One giant cluster above max_size.
        let small_max = SegmentParams {
            cluster: ClusterParams {
                max_size: 300,
                ..ClusterParams::default()
            },
            ..SegmentParams::default()
        };
        let err = segment(&scene(), &small_max).expect_err("too large");
        assert!(err.to_string().contains("6000 points exceeds"), "{err}");
    }

    #[test]
    fn params_are_checked_by_name() {
        use crate::params::{ParamOverride, Params};
        let specs = param_specs();
        let resolve = |set: &[(&str, &str)]| {
            let cli: Vec<ParamOverride> = set
                .iter()
                .map(|(k, v)| ParamOverride {
                    node: None,
                    name: k.to_string(),
                    value: ParamValue::parse(v).expect("yaml"),
                })
                .collect();
            Params::resolve(&specs, "/barn/segmenter", "segmenter", &[], &cli)
                .map_err(|e| e.to_string())
                .and_then(|p| SegmentParams::from_params(&p).map_err(|e| e.to_string()))
        };
        assert_eq!(resolve(&[]), Ok(SegmentParams::default()));
        for (k, v) in [
            ("plane.distance_threshold", "-0.1"),
            ("plane.eps_angle", "120.0"),
            ("plane.axis", "[1.0, 2.0]"),
            ("plane.probability", "1.0"),
            ("cluster.max_size", "10"),
            ("cluster.min_size", "0"),
        ] {
            let e = resolve(&[(k, v)]).expect_err(k);
            assert!(e.contains(k), "{e}");
        }
        let free = resolve(&[("plane.axis", "[0.0, 0.0, 0.0]")]).expect("ok");
        assert_eq!(free.ground.constraint, AxisConstraint::None);
    }
}
