//! Registration: the rigid transform that lays one partial view (the source) onto another
//! or onto a growing model (the target), as the cattle paper stitches its views (ICP on a
//! kd-tree, then voxel grid and moving least squares).
//!
//! | step | function | method, and what it follows |
//! |---|---|---|
//! | correspondences | [`register`] | each source point's nearest target point on the shared kd-tree ([`crate::spatial::PointTree`]), kept within `max_correspondence_distance_m` (PCL's `setMaxCorrespondenceDistance`) |
//! | outlier rejection | [`register`] | correspondences farther than `rejection_median_factor` times the median distance are dropped (PCL's `CorrespondenceRejectorMedianDistance`) |
//! | point-to-point | [`Method::PointToPoint`] | closed-form least squares (Arun/Umeyama SVD), as PCL's `TransformationEstimationSVD` and Open3D's `TransformationEstimationPointToPoint` |
//! | point-to-plane | [`Method::PointToPlane`] | Chen & Medioni's linearised step on the target's normals ([`crate::normals`], k nearest), Gauss-Newton, as Open3D's `TransformationEstimationPointToPlane` |
//! | generalized ICP | [`Method::Gicp`] | Segal et al.'s plane-to-plane cost: both clouds' covariances of k neighbours regularised to planes (eigenvalues 1e-3, 1, 1), Gauss-Newton, as small_gicp's `GICP` |
//! | convergence | [`IcpParams`] | the step's translation and rotation below their epsilons, or the relative change of the mean squared error below `relative_mse_epsilon` (PCL's `DefaultConvergenceCriteria`), or `max_iterations` |
//! | initial guess | [`coarse_guess`] | given (the previous frame, rig extrinsics), or centroids and principal axes (four sign choices, the best overlap kept) |
//! | merging | [`mls`] | moving least squares onto a local polynomial, as PCL's `MovingLeastSquares` (`pcl_mls_smoothing`) |
//! | stitching | [`stitch`] | views of a walk frame-to-model, or of a rig by extrinsics and ICP, merged by voxel grid and moving least squares |
//! | failure | [`RegisterError`] | too few correspondences, a step that is not finite, or a final fitness below `min_fitness`: the caller logs it and skips the view |
//!
//! Transforms are `nalgebra::Isometry3<f64>` named `target_from_source`: a source point
//! `p` lies at `target_from_source * p` in the target's frame.
//!
//! Checked in `tests/register.rs`: random rigid transforms recovered on many seeds for
//! every method; PCL's own registration test (`bun0.pcd` onto `bun4.pcd`, PCL's expected
//! transform); the Stanford bunny's `bun045` onto `bun000` against the poses of
//! `bun.conf` (rotation within 0.1 degree, translation within 1 mm).

mod coarse;
mod icp;
pub mod mls;
mod nearest;
pub mod rig;
pub mod stitch;

pub use coarse::coarse_guess;
pub use icp::{register, register_observable, register_to, Observability, StepLimits, Target};
pub use mls::{moving_least_squares, MlsError, MlsParams, Smoothed};

use crate::params::{
    double_range, int_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
use crate::scan::Rigid;
use nalgebra::{Isometry3, Matrix3, Rotation3, Translation3, UnitQuaternion, Vector3};
use thiserror::Error;

/// The cost ICP minimises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// Squared distances between corresponding points.
    PointToPoint,
    /// Squared distances of the source points to the target's tangent planes.
    PointToPlane,
    /// Generalized ICP: Mahalanobis distances under both clouds' local plane covariances.
    Gicp,
}

impl Method {
    /// The names [`Method::parse`] accepts, in the order of the variants.
    pub const NAMES: [&'static str; 3] = ["point_to_point", "point_to_plane", "gicp"];

    /// The method's name (`point_to_point`, `point_to_plane`, `gicp`).
    pub fn name(self) -> &'static str {
        match self {
            Method::PointToPoint => Self::NAMES[0],
            Method::PointToPlane => Self::NAMES[1],
            Method::Gicp => Self::NAMES[2],
        }
    }

    /// The method named `name`, if it is one of [`Method::NAMES`].
    pub fn parse(name: &str) -> Option<Method> {
        match name {
            "point_to_point" => Some(Method::PointToPoint),
            "point_to_plane" => Some(Method::PointToPlane),
            "gicp" => Some(Method::Gicp),
            _ => None,
        }
    }
}

/// ICP's parameters. Defaults: PCL's registration test and Open3D's tutorial values where
/// they agree, point-to-plane (it converges in a few iterations where point-to-point takes
/// tens).
///
/// | parameter | default | effect |
/// |---|---|---|
/// | `method` | point_to_plane | the cost (see [`Method`]) |
/// | `max_correspondence_distance_m` | 0.05 | pairs farther apart are not correspondences; larger captures bigger initial errors, smaller rejects more non-overlap |
/// | `max_iterations` | 50 | upper bound on iterations |
/// | `translation_epsilon_m` | 1e-6 | converged when a step moves less than this ... |
/// | `rotation_epsilon_rad` | 1e-6 | ... and turns less than this |
/// | `relative_mse_epsilon` | 1e-6 | or when the mean squared error changes by less than this fraction |
/// | `rejection_median_factor` | 3 | pairs farther than this times the median pair distance are dropped (0: off) |
/// | `neighbours` | 20 | k nearest points for normals (point-to-plane) and covariances (GICP) |
/// | `min_correspondences` | 10 | fewer pairs (at any iteration) fail the registration |
/// | `min_fitness` | 0.3 | share of source points within the distance after alignment below which it fails |
#[derive(Debug, Clone, PartialEq)]
pub struct IcpParams {
    pub method: Method,
    pub max_correspondence_distance_m: f64,
    pub max_iterations: usize,
    pub translation_epsilon_m: f64,
    pub rotation_epsilon_rad: f64,
    pub relative_mse_epsilon: f64,
    pub rejection_median_factor: f64,
    pub neighbours: usize,
    pub min_correspondences: usize,
    pub min_fitness: f64,
}

impl Default for IcpParams {
    fn default() -> Self {
        IcpParams {
            method: Method::PointToPlane,
            max_correspondence_distance_m: 0.05,
            max_iterations: 50,
            translation_epsilon_m: 1e-6,
            rotation_epsilon_rad: 1e-6,
            relative_mse_epsilon: 1e-6,
            rejection_median_factor: 3.0,
            neighbours: 20,
            min_correspondences: 10,
            min_fitness: 0.3,
        }
    }
}

impl IcpParams {
    /// Checks every value, naming the first bad one.
    pub fn validate(&self) -> Result<(), RegisterError> {
        let bad = |name: &'static str, reason: &'static str, value: f64| {
            Err(RegisterError::BadParameter {
                name,
                reason,
                value,
            })
        };
        let d = self.max_correspondence_distance_m;
        if !(d.is_finite() && d > 0.0) {
            return bad("max_correspondence_distance", "must be > 0", d);
        }
        if self.max_iterations == 0 {
            return bad("max_iterations", "must be >= 1", 0.0);
        }
        for (name, v) in [
            ("translation_epsilon", self.translation_epsilon_m),
            ("rotation_epsilon", self.rotation_epsilon_rad),
            ("relative_mse_epsilon", self.relative_mse_epsilon),
            ("rejection_median_factor", self.rejection_median_factor),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return bad(name, "must be a finite number >= 0", v);
            }
        }
        if self.rejection_median_factor > 0.0 && self.rejection_median_factor < 1.0 {
            return bad(
                "rejection_median_factor",
                "must be >= 1 (or 0 for no rejection)",
                self.rejection_median_factor,
            );
        }
        if self.neighbours < 3 {
            return bad("neighbours", "must be >= 3", self.neighbours as f64);
        }
        if self.min_correspondences < 3 {
            return bad(
                "min_correspondences",
                "must be >= 3",
                self.min_correspondences as f64,
            );
        }
        if !(0.0..=1.0).contains(&self.min_fitness) {
            return bad("min_fitness", "must be in [0, 1]", self.min_fitness);
        }
        Ok(())
    }

    /// The parameters under `prefix` (e.g. `icp.`) as [`param_specs`] declares them.
    pub fn from_params(p: &Params, prefix: &str) -> Result<IcpParams, ParamError> {
        let key = |k: &str| format!("{prefix}{k}");
        let method_name = p.string(&key("method"))?;
        let method = Method::parse(method_name).ok_or_else(|| ParamError::Invalid {
            name: key("method"),
            reason: format!("must be one of {}", Method::NAMES.join(", ")),
            value: method_name.to_string(),
        })?;
        let params = IcpParams {
            method,
            max_correspondence_distance_m: p.f64(&key("max_correspondence_distance"))?,
            max_iterations: p.usize(&key("max_iterations"))?,
            translation_epsilon_m: p.f64(&key("translation_epsilon"))?,
            rotation_epsilon_rad: p.f64(&key("rotation_epsilon"))?,
            relative_mse_epsilon: p.f64(&key("relative_mse_epsilon"))?,
            rejection_median_factor: p.f64(&key("rejection_median_factor"))?,
            neighbours: p.usize(&key("neighbours"))?,
            min_correspondences: p.usize(&key("min_correspondences"))?,
            min_fitness: p.f64(&key("min_fitness"))?,
        };
        params.validate().map_err(|e| match e {
            RegisterError::BadParameter {
                name,
                reason,
                value,
            } => ParamError::Invalid {
                name: key(name),
                reason: reason.into(),
                value: value.to_string(),
            },
            other => ParamError::Invalid {
                name: key("method"),
                reason: other.to_string(),
                value: String::new(),
            },
        })?;
        Ok(params)
    }
}

/// The ICP parameters under `prefix` (e.g. `icp.`), defaults from [`IcpParams::default`].
pub fn param_specs(prefix: &str) -> Vec<ParamSpec> {
    let d = IcpParams::default();
    let key = |k: &str| format!("{prefix}{k}");
    let dbl = |k: &str, v: f64, doc: &str| ParamSpec::new(&key(k), ParamValue::Double(v), doc);
    let int =
        |k: &str, v: usize, doc: &str| ParamSpec::new(&key(k), ParamValue::Integer(v as i64), doc);
    let specs = vec![
        ParamSpec::new(
            &key("method"),
            ParamValue::String(d.method.name().into()),
            "ICP cost: point_to_point, point_to_plane or gicp",
        ),
        dbl(
            "max_correspondence_distance",
            d.max_correspondence_distance_m,
            "pairs farther apart are not correspondences, m",
        ),
        int("max_iterations", d.max_iterations, "upper bound on ICP iterations"),
        dbl(
            "translation_epsilon",
            d.translation_epsilon_m,
            "converged when a step moves less than this (m) and turns less than rotation_epsilon",
        ),
        dbl(
            "rotation_epsilon",
            d.rotation_epsilon_rad,
            "converged when a step turns less than this (rad) and moves less than translation_epsilon",
        ),
        dbl(
            "relative_mse_epsilon",
            d.relative_mse_epsilon,
            "converged when the mean squared error changes by less than this fraction",
        ),
        dbl(
            "rejection_median_factor",
            d.rejection_median_factor,
            "pairs farther than this times the median pair distance are dropped (0: off)",
        ),
        int(
            "neighbours",
            d.neighbours,
            "k nearest points for normals (point_to_plane) and covariances (gicp)",
        ),
        int(
            "min_correspondences",
            d.min_correspondences,
            "fewer pairs fail the registration",
        ),
        dbl(
            "min_fitness",
            d.min_fitness,
            "share of source points within max_correspondence_distance after alignment below which the registration fails",
        ),
    ];
    let ranges: Vec<(String, ParamRange)> = RANGES
        .iter()
        .map(|(name, range)| (key(name), *range))
        .collect();
    let ranges: Vec<(&str, ParamRange)> = ranges.iter().map(|(n, r)| (n.as_str(), *r)).collect();
    with_ranges(specs, &ranges)
}

/// The limits of the numeric ICP parameters (names without their prefix).
pub const RANGES: [(&str, ParamRange); 5] = [
    ("max_correspondence_distance", double_range(0.0001, 100.0)),
    ("max_iterations", int_range(1, 10000)),
    ("neighbours", int_range(3, 1000)),
    ("min_correspondences", int_range(3, 1_000_000)),
    ("min_fitness", double_range(0.0, 1.0)),
];

/// The outcome of a registration that succeeded.
#[derive(Debug, Clone, PartialEq)]
pub struct Registration {
    /// A source point `p` lies at `target_from_source * p` in the target's frame.
    pub target_from_source: Isometry3<f64>,
    /// Share of the (finite) source points within `max_correspondence_distance_m` of a
    /// target point after alignment (Open3D's `fitness`).
    pub fitness: f64,
    /// Root mean square distance of those pairs, m (Open3D's `inlier_rmse`).
    pub rmse_m: f64,
    /// Number of those pairs.
    pub correspondences: usize,
    /// Iterations run.
    pub iterations: usize,
    /// True when a convergence criterion stopped the iterations (not `max_iterations`).
    pub converged: bool,
}

/// Why a registration failed. The view is skipped; the message says what to change.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum RegisterError {
    /// A cloud has too few finite points.
    #[error("the {cloud} cloud has {points} finite points; registration needs at least {needed}")]
    TooFewPoints {
        cloud: &'static str,
        points: usize,
        needed: usize,
    },
    /// The initial guess is not a finite rigid transform.
    #[error("the initial guess is not a finite rigid transform")]
    BadGuess,
    /// A parameter is out of its range.
    #[error("parameter '{name}' {reason}, got {value}")]
    BadParameter {
        name: &'static str,
        reason: &'static str,
        value: f64,
    },
    /// Too few source points have a target point within the correspondence distance.
    #[error("only {found} correspondences within {max_distance_m} m at iteration {iteration} (at least {needed} needed): the views do not overlap under this guess; give a better initial guess or a larger max_correspondence_distance")]
    TooFewCorrespondences {
        found: usize,
        needed: usize,
        max_distance_m: f64,
        iteration: usize,
    },
    /// The step could not be solved or is not finite (degenerate geometry, e.g. one plane).
    #[error("diverged at iteration {iteration}: {reason}")]
    Diverged { iteration: usize, reason: String },
    /// After alignment too small a share of the source lies on the target.
    #[error("fitness {fitness:.3} after {iterations} iterations (share of source points within {max_distance_m} m of the target) is below min_fitness {min_fitness}; rmse {rmse_m:.4} m")]
    LowFitness {
        fitness: f64,
        min_fitness: f64,
        max_distance_m: f64,
        rmse_m: f64,
        iterations: usize,
    },
}

/// The rigid transform of a pose file ([`crate::scan::read_pose`]) as an isometry.
pub fn isometry_from_rigid(rigid: &Rigid) -> Isometry3<f64> {
    let rotation = Rotation3::from_matrix(&rigid.rotation);
    Isometry3::from_parts(
        Translation3::from(rigid.translation),
        UnitQuaternion::from_rotation_matrix(&rotation),
    )
}

/// The isometry as the rigid transform a pose file holds ([`Rigid::to_row_major`]).
pub fn rigid_from_isometry(iso: &Isometry3<f64>) -> Rigid {
    Rigid {
        rotation: iso.rotation.to_rotation_matrix().into_inner(),
        translation: iso.translation.vector,
    }
}

/// Angle of the rotation between `a` and `b`, radians.
pub fn rotation_error_rad(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    a.rotation.angle_to(&b.rotation)
}

/// Distance between the translations of `a` and `b`, m.
pub fn translation_error_m(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    (a.translation.vector - b.translation.vector).norm()
}

/// `v` as an `f64` vector.
fn v64(p: &[f32; 3]) -> Vector3<f64> {
    Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]))
}

/// The skew-symmetric matrix of `v` (`skew(v) * w == v.cross(w)`).
fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn methods_round_trip_and_parameters_are_checked() {
        for name in Method::NAMES {
            assert_eq!(Method::parse(name).map(Method::name), Some(name));
        }
        assert_eq!(Method::parse("ndt"), None);
        assert_eq!(IcpParams::default().validate(), Ok(()));
        let bad = IcpParams {
            max_correspondence_distance_m: f64::NAN,
            ..IcpParams::default()
        };
        assert!(bad
            .validate()
            .expect_err("NaN distance")
            .to_string()
            .contains("max_correspondence_distance"));
        let bad = IcpParams {
            rejection_median_factor: 0.5,
            ..IcpParams::default()
        };
        assert!(bad.validate().is_err());
    }

    #[test]
    fn params_declare_and_read_back_the_defaults() {
        let specs = param_specs("icp.");
        let p = Params::resolve(&specs, "/stitcher", "stitcher", &[], &[]).expect("defaults");
        assert_eq!(
            IcpParams::from_params(&p, "icp.").expect("defaults"),
            IcpParams::default()
        );
    }

    /// Half a cylinder (radius 0.3 m, 1.6 m along x, the side a camera sees) sampled
    /// on a grid, offset by `phase` grid steps.
    fn half_cylinder(phase: f64) -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        for i in 0..160 {
            for j in 0..90 {
                let x = -0.8 + (f64::from(i) + phase) * 0.01;
                let a = (f64::from(j) + phase) * 2f64.to_radians();
                pts.push([
                    x as f32,
                    (-0.3 * a.sin()) as f32,
                    (1.0 + 0.3 * a.cos()) as f32,
                ]);
            }
        }
        pts
    }

    #[test]
    fn a_limited_step_corrects_what_is_seen_and_keeps_the_guess_along_the_axis() {
        let params = IcpParams::default();
        let target = Target::new(&half_cylinder(0.0), &params).expect("target");
        // The source is 12 mm off across the axis and 10 mm along it.
        let off = Isometry3::translation(0.010, 0.012, 0.0);
        let source: Vec<[f32; 3]> = half_cylinder(0.5)
            .iter()
            .map(|p| {
                let q = off.transform_point(&nalgebra::Point3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                ));
                [q.x as f32, q.y as f32, q.z as f32]
            })
            .collect();
        let limits = StepLimits {
            min_eigen_ratio: 0.02,
            planar_up: None,
        };
        let (r, seen) =
            register_observable(&source, &target, &Isometry3::identity(), &params, &limits)
                .expect("registers");
        let t = r.target_from_source.translation.vector;
        // Across the axis (y, and z through the curvature) corrected; along it (x, no
        // constraint on a cylinder) left at the guess, not wandered off.
        assert!((t.y + 0.012).abs() < 1e-3, "{t:?}");
        assert!(t.x.abs() < 1e-3, "{t:?}");
        assert!(seen.held >= 1, "{seen:?}");
        assert_eq!(seen.relative_eigenvalues.len(), 6);
        // On a floor with normal z: only x, y and the turn about z move.
        let planar = StepLimits {
            min_eigen_ratio: 0.02,
            planar_up: Some(Vector3::z()),
        };
        let (r, seen) =
            register_observable(&source, &target, &Isometry3::identity(), &params, &planar)
                .expect("registers");
        let iso = r.target_from_source;
        assert!(iso.translation.vector.z.abs() < 1e-9, "{iso:?}");
        let axis = iso.rotation.scaled_axis();
        assert!(axis.x.abs() < 1e-9 && axis.y.abs() < 1e-9, "{axis:?}");
        assert!((iso.translation.vector.y + 0.012).abs() < 1e-3, "{iso:?}");
        assert_eq!(seen.relative_eigenvalues.len(), 3);
        // Bad limits are refused by name.
        let bad = StepLimits {
            min_eigen_ratio: 1.5,
            planar_up: None,
        };
        let e = register_observable(&source, &target, &Isometry3::identity(), &params, &bad)
            .expect_err("ratio out of range");
        assert!(e.to_string().contains("min_eigen_ratio"), "{e}");
        let bad = StepLimits {
            min_eigen_ratio: 0.0,
            planar_up: Some(Vector3::zeros()),
        };
        assert!(
            register_observable(&source, &target, &Isometry3::identity(), &params, &bad).is_err()
        );
    }

    #[test]
    fn rigid_and_isometry_agree() {
        let iso = Isometry3::new(Vector3::new(0.1, -0.2, 0.3), Vector3::new(0.2, 0.5, -0.1));
        let back = isometry_from_rigid(&rigid_from_isometry(&iso));
        assert!(rotation_error_rad(&iso, &back) < 1e-12);
        assert!(translation_error_m(&iso, &back) < 1e-12);
        let (v, w) = (v64(&[0.5, -1.0, 2.0]), Vector3::new(-0.3, 0.7, 0.1));
        assert!((skew(&v) * w - v.cross(&w)).norm() < 1e-15);
    }
}
