//! The ICP loop and its three steps (see the module table in [`super`]).

use super::nearest::NearTree;
use super::{skew, v64, IcpParams, Method, RegisterError, Registration};
use crate::normals;
use crate::spatial::PointTree;
use nalgebra::{
    Cholesky, DMatrix, DVector, Isometry3, Matrix3, Matrix6, Point3, Translation3, UnitQuaternion,
    Vector3, Vector6,
};
use std::sync::OnceLock;

/// Eigenvalues a local covariance is regularised to (normal direction first), as in
/// Segal et al.'s plane-to-plane GICP and small_gicp.
const GICP_PLANE_EIGENVALUES: [f64; 3] = [1e-3, 1.0, 1.0];

/// Mean squared error below which a registration has converged (1 µm RMS), as PCL's
/// absolute MSE threshold.
const ABSOLUTE_MSE_M2: f64 = 1e-12;

/// A target cloud prepared once (its finite points, their kd-tree, and the normals or
/// covariances the method needs) and reused by every registration onto it, so a model
/// that grows view by view is indexed once per view.
pub struct Target {
    points: Vec<[f32; 3]>,
    /// Built on first use ([`Target::tree`]): the registration itself does not need it.
    tree: OnceLock<PointTree>,
    /// The correspondence search (nearest point within the distance).
    near: NearTree,
    normals: Option<Vec<Vector3<f64>>>,
    covariances: Option<Vec<Matrix3<f64>>>,
}

impl Target {
    /// Prepares the finite points of `points` for `params.method`.
    pub fn new(points: &[[f32; 3]], params: &IcpParams) -> Result<Target, RegisterError> {
        params.validate()?;
        let points: Vec<[f32; 3]> = points
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .copied()
            .collect();
        if points.len() < 3 {
            return Err(RegisterError::TooFewPoints {
                cloud: "target",
                points: points.len(),
                needed: 3,
            });
        }
        let near = NearTree::new(&points);
        let (mut normals, mut covariances) = (None, None);
        match params.method {
            Method::PointToPoint => {}
            Method::PointToPlane => normals = Some(plane_normals(&points, params.neighbours)),
            Method::Gicp => covariances = Some(plane_covariances(&points, params.neighbours)),
        }
        Ok(Target {
            points,
            tree: OnceLock::new(),
            near,
            normals,
            covariances,
        })
    }

    /// The target's finite points.
    pub fn points(&self) -> &[[f32; 3]] {
        &self.points
    }

    /// The kd-tree over [`Target::points`] (built at the first call).
    pub fn tree(&self) -> &PointTree {
        self.tree.get_or_init(|| PointTree::new(&self.points))
    }
}

/// Each point's normal of its `k` nearest neighbours (sign arbitrary; NaN under three).
fn plane_normals(points: &[[f32; 3]], k: usize) -> Vec<Vector3<f64>> {
    normals::estimate_normals_knn_grid(points, k, [0.0; 3])
        .iter()
        .map(|n| v64(&n.normal))
        .collect()
}

/// Each point's covariance of its `k` nearest neighbours, regularised to a plane
/// ([`GICP_PLANE_EIGENVALUES`]: `e0 n n^T + e1 (I - n n^T)` with the neighbourhood's
/// normal `n`); the identity where fewer than 3 neighbours exist or no normal is defined.
fn plane_covariances(points: &[[f32; 3]], k: usize) -> Vec<Matrix3<f64>> {
    let [across, along, _] = GICP_PLANE_EIGENVALUES;
    plane_normals(points, k)
        .iter()
        .map(|n| {
            if n.iter().all(|v| v.is_finite()) {
                Matrix3::identity() * along - n * n.transpose() * (along - across)
            } else {
                Matrix3::identity()
            }
        })
        .collect()
}

/// Registers `source` onto `target` from `guess` (see [`register_to`]); the target is
/// prepared for this one call.
pub fn register(
    source: &[[f32; 3]],
    target: &[[f32; 3]],
    guess: &Isometry3<f64>,
    params: &IcpParams,
) -> Result<Registration, RegisterError> {
    let target = Target::new(target, params)?;
    register_to(source, &target, guess, params)
}

/// One source-target pair: source index, target index, squared distance.
#[derive(Clone, Copy)]
struct Pair {
    source: usize,
    target: usize,
    dist_sq: f64,
}

/// Registers the finite points of `source` onto a prepared `target`, starting from
/// `guess` (a `target_from_source`), with `params.method`. The target must have been
/// prepared with the same method (normals for point-to-plane, covariances for GICP).
pub fn register_to(
    source: &[[f32; 3]],
    target: &Target,
    guess: &Isometry3<f64>,
    params: &IcpParams,
) -> Result<Registration, RegisterError> {
    register_within(source, target, guess, params, None).map(|(r, _)| r)
}

/// What a refinement step may move ([`register_observable`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepLimits {
    /// Directions whose eigenvalue is below this share of the largest are held, in
    /// `[0, 1)`; 0 holds none.
    pub min_eigen_ratio: f64,
    /// `Some(up)`: only the motions of a view lying on a floor with this normal (unit
    /// or not): a turn about `up` and a shift across it. Height, roll and pitch are held
    /// (the floor fixed them).
    pub planar_up: Option<Vector3<f64>>,
}

/// How well the correspondences of a registration's last step constrained the motion
/// ([`register_observable`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Observability {
    /// Eigenvalues of the last step's normal equations (in the directions allowed),
    /// smallest first, each divided by the largest: the motion is about the centroid of
    /// the paired source points, its rotation scaled by their RMS distance from it (so a
    /// turn and a shift that move the points alike weigh alike).
    pub relative_eigenvalues: Vec<f64>,
    /// Directions of the last step held at the guess (relative eigenvalue below
    /// [`StepLimits::min_eigen_ratio`]).
    pub held: usize,
}

/// [`register_to`] that moves only where the correspondences constrain the motion: at
/// every Gauss-Newton step (point-to-plane or GICP) the normal equations are solved in
/// the eigenvectors whose eigenvalue is at least `limits.min_eigen_ratio` times the
/// largest (the motion about the paired points' centroid, rotation scaled by their
/// spread; see [`Observability`]), optionally within the planar motions of
/// [`StepLimits::planar_up`]; the weak directions (a slide along a near-cylindrical
/// trunk, a roll about its axis) stay where the guess put them instead of wandering with
/// the noise and the edges of a partial overlap. Point-to-point is refused (its step
/// is closed-form).
pub fn register_observable(
    source: &[[f32; 3]],
    target: &Target,
    guess: &Isometry3<f64>,
    params: &IcpParams,
    limits: &StepLimits,
) -> Result<(Registration, Observability), RegisterError> {
    let ratio = limits.min_eigen_ratio;
    if !(ratio.is_finite() && (0.0..1.0).contains(&ratio)) {
        return Err(RegisterError::BadParameter {
            name: "min_eigen_ratio",
            reason: "must be in [0, 1)",
            value: ratio,
        });
    }
    if let Some(up) = limits.planar_up {
        if !(up.iter().all(|v| v.is_finite()) && up.norm() > 0.0) {
            return Err(RegisterError::BadParameter {
                name: "planar_up",
                reason: "must be a finite non-zero vector",
                value: up.norm(),
            });
        }
    }
    if params.method == Method::PointToPoint {
        return Err(RegisterError::BadParameter {
            name: "method",
            reason:
                "must be point_to_plane or gicp for a limited step (point_to_point is closed-form)",
            value: 0.0,
        });
    }
    register_within(source, target, guess, params, Some(limits))
}

fn register_within(
    source: &[[f32; 3]],
    target: &Target,
    guess: &Isometry3<f64>,
    params: &IcpParams,
    limits: Option<&StepLimits>,
) -> Result<(Registration, Observability), RegisterError> {
    params.validate()?;
    if !is_finite(guess) {
        return Err(RegisterError::BadGuess);
    }
    let finite: Vec<[f32; 3]> = source
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .copied()
        .collect();
    if finite.len() < 3 {
        return Err(RegisterError::TooFewPoints {
            cloud: "source",
            points: finite.len(),
            needed: 3,
        });
    }
    let needs = |what: &str| RegisterError::Diverged {
        iteration: 0,
        reason: format!(
            "the target was prepared without {what} for {}",
            params.method.name()
        ),
    };
    let source_cov = match params.method {
        Method::Gicp => {
            if target.covariances.is_none() {
                return Err(needs("covariances"));
            }
            Some(plane_covariances(&finite, params.neighbours))
        }
        Method::PointToPlane if target.normals.is_none() => return Err(needs("normals")),
        _ => None,
    };
    let src: Vec<Vector3<f64>> = finite.iter().map(v64).collect();
    let max_sq = params.max_correspondence_distance_m * params.max_correspondence_distance_m;

    let mut current = *guess;
    let mut pairs: Vec<Pair> = Vec::with_capacity(src.len());
    let mut scratch: Vec<f64> = Vec::with_capacity(src.len());
    let mut moved: Vec<Vector3<f64>> = vec![Vector3::zeros(); src.len()];
    let mut hints = vec![usize::MAX; src.len()];
    let mut previous_mse: Option<f64> = None;
    let mut converged = false;
    let mut iterations = 0;
    let mut observability = Observability {
        relative_eigenvalues: Vec::new(),
        held: 0,
    };
    for iteration in 1..=params.max_iterations {
        iterations = iteration;
        correspond(
            &src, &current, target, max_sq, &mut moved, &mut pairs, &mut hints,
        );
        if params.rejection_median_factor > 0.0 {
            reject_by_median(&mut pairs, &mut scratch, params.rejection_median_factor);
        }
        if pairs.len() < params.min_correspondences {
            return Err(RegisterError::TooFewCorrespondences {
                found: pairs.len(),
                needed: params.min_correspondences,
                max_distance_m: params.max_correspondence_distance_m,
                iteration,
            });
        }
        let mse = pairs.iter().map(|p| p.dist_sq).sum::<f64>() / pairs.len() as f64;
        let equations = match params.method {
            Method::PointToPoint => None,
            Method::PointToPlane => Some(
                point_to_plane_equations(&moved, target, &pairs)
                    .map(|(a, b)| (a, b, "point-to-plane")),
            ),
            Method::Gicp => {
                let (a, b) = gicp_equations(
                    &moved,
                    &current,
                    source_cov.as_deref().unwrap_or(&[]),
                    target,
                    &pairs,
                );
                Some(Ok((a, b, "GICP")))
            }
        };
        let step = match (equations, limits) {
            (None, _) => point_to_point_step(&moved, target, &pairs),
            (Some(Err(reason)), _) => Err(reason),
            (Some(Ok((a, b, what))), None) => solve_step(a, b, what),
            (Some(Ok((a, b, _))), Some(limits)) => {
                let (step, seen) = solve_observable(a, b, &moved, &pairs, limits);
                observability = seen;
                Ok(step)
            }
        }
        .map_err(|reason| RegisterError::Diverged { iteration, reason })?;
        if !is_finite(&step) {
            return Err(RegisterError::Diverged {
                iteration,
                reason: "the step is not finite".into(),
            });
        }
        current = step * current;
        let small_step = step.translation.vector.norm() < params.translation_epsilon_m
            && step.rotation.angle() < params.rotation_epsilon_rad;
        let flat_error = previous_mse
            .is_some_and(|prev| (prev - mse).abs() <= params.relative_mse_epsilon * prev);
        if small_step || flat_error || mse < ABSOLUTE_MSE_M2 {
            converged = true;
            break;
        }
        previous_mse = Some(mse);
    }

    correspond(
        &src, &current, target, max_sq, &mut moved, &mut pairs, &mut hints,
    );
    let fitness = pairs.len() as f64 / src.len() as f64;
    let rmse_m = if pairs.is_empty() {
        0.0
    } else {
        (pairs.iter().map(|p| p.dist_sq).sum::<f64>() / pairs.len() as f64).sqrt()
    };
    if fitness < params.min_fitness {
        return Err(RegisterError::LowFitness {
            fitness,
            min_fitness: params.min_fitness,
            max_distance_m: params.max_correspondence_distance_m,
            rmse_m,
            iterations,
        });
    }
    Ok((
        Registration {
            target_from_source: current,
            fitness,
            rmse_m,
            correspondences: pairs.len(),
            iterations,
            converged,
        },
        observability,
    ))
}

/// True when every number of the isometry is finite.
fn is_finite(iso: &Isometry3<f64>) -> bool {
    iso.translation.vector.iter().all(|v| v.is_finite())
        && iso.rotation.coords.iter().all(|v| v.is_finite())
}

/// Moves every source point by `current` (into `moved`) and pairs it with its nearest
/// target point within the distance (into `pairs`); `hints` holds each source point's
/// previous partner (`usize::MAX`: none), updated.
fn correspond(
    src: &[Vector3<f64>],
    current: &Isometry3<f64>,
    target: &Target,
    max_sq: f64,
    moved: &mut [Vector3<f64>],
    pairs: &mut Vec<Pair>,
    hints: &mut [usize],
) {
    pairs.clear();
    // The search is in f32: its bound a hair wider, the f64 distance decides.
    let bound = (max_sq * (1.0 + 1e-4)) as f32;
    for (i, (p, m)) in src.iter().zip(moved.iter_mut()).enumerate() {
        *m = current.transform_point(&Point3::from(*p)).coords;
        let q = [m.x as f32, m.y as f32, m.z as f32];
        // The previous iteration's partner bounds the search (the answer is the same).
        let hint = (hints[i] != usize::MAX).then_some(hints[i]);
        if let Some((j, _)) = target.near.nearest_within_near(&q, bound, hint) {
            hints[i] = j;
            // The distance in f64 (the tree's is of the f32 query).
            let d_sq = (v64(&target.points[j]) - *m).norm_squared();
            if d_sq <= max_sq {
                pairs.push(Pair {
                    source: i,
                    target: j,
                    dist_sq: d_sq,
                });
            }
        }
    }
}

/// Drops the pairs farther than `factor` times the median pair distance.
fn reject_by_median(pairs: &mut Vec<Pair>, scratch: &mut Vec<f64>, factor: f64) {
    if pairs.len() < 2 {
        return;
    }
    scratch.clear();
    scratch.extend(pairs.iter().map(|p| p.dist_sq));
    let mid = scratch.len() / 2;
    let (_, median_sq, _) = scratch.select_nth_unstable_by(mid, f64::total_cmp);
    let limit_sq = factor * factor * *median_sq;
    pairs.retain(|p| p.dist_sq <= limit_sq);
}

/// The rigid transform minimising the squared distances of the moved source points to
/// their target points (Arun et al.: SVD of the cross-covariance, reflection excluded).
fn point_to_point_step(
    moved: &[Vector3<f64>],
    target: &Target,
    pairs: &[Pair],
) -> Result<Isometry3<f64>, String> {
    let n = pairs.len() as f64;
    let (mut cp, mut cq) = (Vector3::zeros(), Vector3::zeros());
    for pair in pairs {
        cp += moved[pair.source];
        cq += v64(&target.points[pair.target]);
    }
    cp /= n;
    cq /= n;
    let mut h = Matrix3::zeros();
    for pair in pairs {
        let p = moved[pair.source] - cp;
        let q = v64(&target.points[pair.target]) - cq;
        h += p * q.transpose();
    }
    let svd = h.svd(true, true);
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err("the SVD of the cross-covariance failed".into());
    };
    let v = v_t.transpose();
    let d = (v * u.transpose()).determinant().signum();
    let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
    let rotation = UnitQuaternion::from_matrix(&r);
    let translation = cq - rotation * cp;
    Ok(Isometry3::from_parts(
        Translation3::from(translation),
        rotation,
    ))
}

/// The small motion `(rotation vector, translation)` solving the normal equations, as an
/// isometry; an error when they are singular (the pairs leave a motion unconstrained).
fn solve_step(a: Matrix6<f64>, b: Vector6<f64>, what: &str) -> Result<Isometry3<f64>, String> {
    let Some(chol) = Cholesky::new(a) else {
        return Err(format!(
            "the {what} normal equations are singular: the correspondences do not constrain all six degrees of freedom"
        ));
    };
    let x = chol.solve(&(-b));
    let omega = Vector3::new(x[0], x[1], x[2]);
    let t = Vector3::new(x[3], x[4], x[5]);
    Ok(Isometry3::from_parts(
        Translation3::from(t),
        UnitQuaternion::from_scaled_axis(omega),
    ))
}

/// The step of the normal equations `A x = -b` (`x` = rotation vector, translation about
/// the origin) solved only in their well-conditioned directions: the motion is
/// re-expressed about the centroid `c` of the paired source points (`x = M x'`,
/// `t = t' + c x omega`) with the rotation scaled by their RMS spread `L`
/// (`omega = omega' / L`), so the six directions are comparable in metres; restricted
/// to the planar motions when `limits.planar_up` is given; the eigenvectors whose
/// eigenvalue is below the ratio times the largest get no step. Returns the step and
/// what was seen.
fn solve_observable(
    a: Matrix6<f64>,
    b: Vector6<f64>,
    moved: &[Vector3<f64>],
    pairs: &[Pair],
    limits: &StepLimits,
) -> (Isometry3<f64>, Observability) {
    let n = pairs.len().max(1) as f64;
    let c = pairs.iter().map(|p| moved[p.source]).sum::<Vector3<f64>>() / n;
    let spread = (pairs
        .iter()
        .map(|p| (moved[p.source] - c).norm_squared())
        .sum::<f64>()
        / n)
        .sqrt()
        .max(1e-6);
    // x = M D x_s with M = [[I, 0], [skew(c), I]] (t = t' + c x omega), D = diag(I / L, I).
    let mut md = Matrix6::<f64>::identity();
    md.fixed_view_mut::<3, 3>(3, 0).copy_from(&skew(&c));
    for col in 0..3 {
        for row in 0..6 {
            md[(row, col)] /= spread;
        }
    }
    // The allowed directions in the scaled, centred coordinates (columns).
    let basis: DMatrix<f64> = match limits.planar_up {
        None => DMatrix::identity(6, 6),
        Some(up) => {
            let up = up.normalize();
            let other = if up.x.abs() < 0.9 {
                Vector3::x()
            } else {
                Vector3::y()
            };
            let u1 = up.cross(&other).normalize();
            let u2 = up.cross(&u1);
            let mut m = DMatrix::zeros(6, 3);
            for i in 0..3 {
                m[(i, 0)] = up[i];
                m[(3 + i, 1)] = u1[i];
                m[(3 + i, 2)] = u2[i];
            }
            m
        }
    };
    let a_s = md.transpose() * a * md;
    let b_s = md.transpose() * b;
    let a_r = basis.transpose() * DMatrix::from_column_slice(6, 6, a_s.as_slice()) * &basis;
    let b_r = basis.transpose() * DVector::from_column_slice(b_s.as_slice());
    let eigen = nalgebra::SymmetricEigen::new(a_r);
    let largest = eigen.eigenvalues.iter().copied().fold(0.0, f64::max);
    let mut y = DVector::zeros(basis.ncols());
    let mut relative = Vec::with_capacity(basis.ncols());
    let mut held = 0;
    for (i, &lambda) in eigen.eigenvalues.iter().enumerate() {
        relative.push(if largest > 0.0 { lambda / largest } else { 0.0 });
        if largest > 0.0 && lambda > limits.min_eigen_ratio * largest && lambda > 0.0 {
            let v = eigen.eigenvectors.column(i);
            y -= v * (v.dot(&b_r) / lambda);
        } else {
            held += 1;
        }
    }
    relative.sort_by(f64::total_cmp);
    let x_s = &basis * y;
    let x = md * Vector6::from_column_slice(x_s.as_slice());
    let omega = Vector3::new(x[0], x[1], x[2]);
    let t = Vector3::new(x[3], x[4], x[5]);
    (
        Isometry3::from_parts(
            Translation3::from(t),
            UnitQuaternion::from_scaled_axis(omega),
        ),
        Observability {
            relative_eigenvalues: relative,
            held,
        },
    )
}

/// The Gauss-Newton normal equations `(A, b)` of the point-to-plane cost
/// `sum ((R p + t - q) . n)^2` about the identity, over the pairs whose target normal is
/// defined (the step solves `A x = -b`, `x` = rotation vector, translation).
fn point_to_plane_equations(
    moved: &[Vector3<f64>],
    target: &Target,
    pairs: &[Pair],
) -> Result<(Matrix6<f64>, Vector6<f64>), String> {
    let normals = target.normals.as_deref().unwrap_or(&[]);
    let mut a = Matrix6::zeros();
    let mut b = Vector6::zeros();
    let mut used = 0usize;
    for pair in pairs {
        let n = normals[pair.target];
        if !n.iter().all(|v| v.is_finite()) {
            continue;
        }
        let p = moved[pair.source];
        let r = (p - v64(&target.points[pair.target])).dot(&n);
        let c = p.cross(&n);
        let j = Vector6::new(c.x, c.y, c.z, n.x, n.y, n.z);
        a += j * j.transpose();
        b += j * r;
        used += 1;
    }
    if used < 6 {
        return Err(format!("only {used} pairs have a target normal (6 needed)"));
    }
    Ok((a, b))
}

/// The Gauss-Newton normal equations `(A, b)` of the GICP cost
/// `sum d^T (C_q + R C_p R^T)^-1 d` with `d = q - (R p + t)`, about the identity, the
/// combined covariances held fixed.
fn gicp_equations(
    moved: &[Vector3<f64>],
    current: &Isometry3<f64>,
    source_cov: &[Matrix3<f64>],
    target: &Target,
    pairs: &[Pair],
) -> (Matrix6<f64>, Vector6<f64>) {
    let target_cov = target.covariances.as_deref().unwrap_or(&[]);
    let r = current.rotation.to_rotation_matrix().into_inner();
    let mut a = Matrix6::zeros();
    let mut b = Vector6::zeros();
    for pair in pairs {
        let p = moved[pair.source];
        let d = v64(&target.points[pair.target]) - p;
        let combined = target_cov[pair.target] + r * source_cov[pair.source] * r.transpose();
        let Some(m) = combined.try_inverse() else {
            continue;
        };
        // d(x) = d + [p]x omega - t: the Jacobian is [ [p]x | -I ].
        let px = skew(&p);
        let m_px = m * px;
        let a_rr = px.transpose() * m_px;
        let a_rt = -(px.transpose() * m);
        let a_tt = m;
        let md = m * d;
        let g_r = px.transpose() * md;
        let g_t = -md;
        a.fixed_view_mut::<3, 3>(0, 0).add_assign(&a_rr);
        a.fixed_view_mut::<3, 3>(0, 3).add_assign(&a_rt);
        a.fixed_view_mut::<3, 3>(3, 0).add_assign(&a_rt.transpose());
        a.fixed_view_mut::<3, 3>(3, 3).add_assign(&a_tt);
        b.fixed_view_mut::<3, 1>(0, 0).add_assign(&g_r);
        b.fixed_view_mut::<3, 1>(3, 0).add_assign(&g_t);
    }
    (a, b)
}

use std::ops::AddAssign;
