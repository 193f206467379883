//! Analytic scene primitives and their exact ray intersections.
//!
//! Every [`Shape`] answers two questions: where a ray first meets its surface
//! ([`Shape::intersect`], the smallest root in an open interval of the ray parameter, so
//! a camera inside a box sees its inner walls), and how far a point is from its surface
//! ([`Shape::distance`], signed, negative inside; exact for all but the ellipsoid, whose
//! value is a first-order approximation that is exact on the surface). Tests use the
//! second to check the first; later ground-truth code can use it to label points.
//!
//! Coordinates are metres in whatever frame the scene is built in (the barn frame, z up).

use super::mesh::TriMesh;
use nalgebra::{Matrix3, Vector3};
use std::sync::Arc;

pub type Vec3 = Vector3<f64>;

/// A ray `origin + t * dir`, `dir` of unit length (so `t` is a distance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    pub origin: Vec3,
    pub dir: Vec3,
}

impl Ray {
    /// A ray; `dir` is normalized.
    pub fn new(origin: Vec3, dir: Vec3) -> Ray {
        Ray {
            origin,
            dir: dir.normalize(),
        }
    }

    pub fn at(&self, t: f64) -> Vec3 {
        self.origin + self.dir * t
    }
}

/// A primitive surface.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// The infinite plane `normal . p = offset` (`normal` of unit length), seen from both
    /// sides; `distance` is positive on the side `normal` points to.
    Plane {
        normal: Vec3,
        offset: f64,
    },
    /// An axis-aligned box.
    Box {
        min: Vec3,
        max: Vec3,
    },
    Sphere {
        center: Vec3,
        radius: f64,
    },
    /// All points within `radius` of the segment `a`-`b` (a cylinder with round ends).
    Capsule {
        a: Vec3,
        b: Vec3,
        radius: f64,
    },
    /// A solid cylinder of axis `a`-`b` with flat end caps.
    Cylinder {
        a: Vec3,
        b: Vec3,
        radius: f64,
    },
    /// An ellipsoid with semi-axes `semi_axes` along the columns of `axes` (a rotation:
    /// its columns are the ellipsoid's own x, y, z axes in the scene frame).
    Ellipsoid {
        center: Vec3,
        semi_axes: Vec3,
        axes: Matrix3<f64>,
    },
    /// A triangle mesh built in its own frame, placed by `p_scene = rotation * p_mesh +
    /// translation` (`rotation` orthonormal), so moving it needs no rebuild.
    Mesh {
        mesh: Arc<TriMesh>,
        rotation: Matrix3<f64>,
        translation: Vec3,
    },
}

/// The smaller of `t0 <= t1` that lies in `(t_min, t_max)`.
#[inline]
fn first_in(t0: f64, t1: f64, t_min: f64, t_max: f64) -> Option<f64> {
    if t0 > t_min && t0 < t_max {
        Some(t0)
    } else if t1 > t_min && t1 < t_max {
        Some(t1)
    } else {
        None
    }
}

/// Both roots `t0 <= t1` of `|p + t q|^2 = 1`, in a form that stays accurate when the
/// line passes far from the origin: with `t* = -(p.q)/(q.q)` the closest approach, the
/// roots are `t* -/+ sqrt((1 - |h|^2)/q.q)`, `h = p + t* q`.
#[inline]
fn unit_sphere_roots(p: &Vec3, q: &Vec3) -> Option<(f64, f64)> {
    let qq = q.norm_squared();
    if qq <= 0.0 {
        return None;
    }
    let t_star = -p.dot(q) / qq;
    let h = p + q * t_star;
    let disc = 1.0 - h.norm_squared();
    if disc < 0.0 {
        return None;
    }
    let s = (disc / qq).sqrt();
    Some((t_star - s, t_star + s))
}

/// Both roots of a unit-direction ray with the sphere `(center, radius)`.
#[inline]
fn sphere_roots(ray: &Ray, center: &Vec3, radius: f64) -> Option<(f64, f64)> {
    let oc = ray.origin - center;
    let b = oc.dot(&ray.dir);
    // Distance of the closest approach, computed directly (no cancellation in b^2 - c).
    let h = oc - ray.dir * b;
    let disc = radius * radius - h.norm_squared();
    if disc < 0.0 {
        return None;
    }
    let s = disc.sqrt();
    Some((-b - s, -b + s))
}

/// A shape with the per-shape constants of its intersection test computed once (unit
/// axes, lengths, the ellipsoid's inverse transform). [`Scene`](super::scene::Scene)
/// keeps its objects in this form.
#[derive(Debug, Clone, PartialEq)]
pub enum Prepared {
    Plane {
        normal: Vec3,
        offset: f64,
    },
    Box {
        min: Vec3,
        max: Vec3,
    },
    Sphere {
        center: Vec3,
        radius: f64,
    },
    Capsule {
        a: Vec3,
        b: Vec3,
        axis: Vec3,
        len: f64,
        radius: f64,
    },
    Cylinder {
        a: Vec3,
        axis: Vec3,
        len: f64,
        radius: f64,
    },
    /// `to_unit` maps scene offsets from the centre into the unit sphere's space.
    Ellipsoid {
        center: Vec3,
        to_unit: Matrix3<f64>,
    },
    Mesh {
        mesh: Arc<TriMesh>,
        rotation: Matrix3<f64>,
        translation: Vec3,
    },
}

/// The interval of `t` over which a unit-direction ray is inside the infinite cylinder
/// through `a` along unit `axis` of radius `r`, with the axial coordinate's value at
/// `t = 0` and its rate (`y(t) = y0 + t * dy`). `None`: the ray misses it.
#[inline]
fn infinite_cylinder(ray: &Ray, a: &Vec3, axis: &Vec3, r: f64) -> Option<((f64, f64), f64, f64)> {
    let oa = ray.origin - a;
    let dy = ray.dir.dot(axis);
    let y0 = oa.dot(axis);
    // Perpendicular parts of the start and the direction.
    let o_perp = oa - axis * y0;
    let d_perp = ray.dir - axis * dy;
    let dd = d_perp.norm_squared();
    if dd < 1e-24 {
        // Parallel to the axis: inside for every t, or never.
        return (o_perp.norm_squared() <= r * r).then_some((
            (f64::NEG_INFINITY, f64::INFINITY),
            y0,
            dy,
        ));
    }
    // |o_perp + t d_perp|^2 = r^2; reject before any division.
    let b = o_perp.dot(&d_perp);
    let c = o_perp.norm_squared() - r * r;
    let h = b * b - dd * c;
    if h < 0.0 {
        return None;
    }
    let s = h.sqrt();
    Some((((-b - s) / dd, (-b + s) / dd), y0, dy))
}

impl Prepared {
    /// The nearest `t` in `(t_min, t_max)` where `ray` (unit direction) meets the
    /// surface.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<f64> {
        match self {
            Prepared::Plane { normal, offset } => {
                let denom = normal.dot(&ray.dir);
                if denom.abs() < 1e-15 {
                    return None;
                }
                let t = (offset - normal.dot(&ray.origin)) / denom;
                (t > t_min && t < t_max).then_some(t)
            }
            Prepared::Box { min, max } => {
                let (mut t0, mut t1) = (f64::NEG_INFINITY, f64::INFINITY);
                for i in 0..3 {
                    let (o, d) = (ray.origin[i], ray.dir[i]);
                    if d == 0.0 {
                        if o < min[i] || o > max[i] {
                            return None;
                        }
                        continue;
                    }
                    let inv = 1.0 / d;
                    let (mut a, mut b) = ((min[i] - o) * inv, (max[i] - o) * inv);
                    if a > b {
                        std::mem::swap(&mut a, &mut b);
                    }
                    t0 = t0.max(a);
                    t1 = t1.min(b);
                    if t0 > t1 {
                        return None;
                    }
                }
                first_in(t0, t1, t_min, t_max)
            }
            Prepared::Sphere { center, radius } => {
                let (t0, t1) = sphere_roots(ray, center, *radius)?;
                first_in(t0, t1, t_min, t_max)
            }
            Prepared::Ellipsoid { center, to_unit } => {
                let p = to_unit * (ray.origin - center);
                let q = to_unit * ray.dir;
                let (t0, t1) = unit_sphere_roots(&p, &q)?;
                first_in(t0, t1, t_min, t_max)
            }
            Prepared::Capsule {
                a,
                b,
                axis,
                len,
                radius,
            } => {
                // The capsule is convex and lies inside its infinite cylinder, so the ray
                // enters (leaves) it on the lateral surface where the cylinder's entry
                // (exit) point is between the ends, and otherwise on the end sphere on
                // that side.
                let ((c0, c1), y0, dy) = infinite_cylinder(ray, a, axis, *radius)?;
                let end = |t: f64, entry: bool| -> Option<f64> {
                    let y = if t.is_finite() { y0 + t * dy } else { f64::NAN };
                    if (0.0..=*len).contains(&y) {
                        return Some(t);
                    }
                    // Parallel rays (t infinite) meet the cap they are heading for.
                    let towards_b = if y.is_nan() {
                        (dy > 0.0) != entry
                    } else {
                        y > *len
                    };
                    let (s0, s1) = sphere_roots(ray, if towards_b { b } else { a }, *radius)?;
                    Some(if entry { s0 } else { s1 })
                };
                let t_in = end(c0, true)?;
                let t_out = end(c1, false)?;
                if t_in > t_out {
                    return None;
                }
                first_in(t_in, t_out, t_min, t_max)
            }
            Prepared::Cylinder {
                a,
                axis,
                len,
                radius,
            } => {
                // Inside the infinite cylinder and between the two end planes.
                let ((c0, c1), y0, dy) = infinite_cylinder(ray, a, axis, *radius)?;
                let (s0, s1) = if dy.abs() < 1e-15 {
                    if !(0.0..=*len).contains(&y0) {
                        return None;
                    }
                    (f64::NEG_INFINITY, f64::INFINITY)
                } else {
                    let (p, q) = (-y0 / dy, (len - y0) / dy);
                    (p.min(q), p.max(q))
                };
                let (t0, t1) = (c0.max(s0), c1.min(s1));
                if t0 > t1 {
                    return None;
                }
                first_in(t0, t1, t_min, t_max)
            }
            Prepared::Mesh {
                mesh,
                rotation,
                translation,
            } => {
                // A rigid motion keeps distances: the same t in the mesh's frame.
                let local = Ray {
                    origin: rotation.tr_mul(&(ray.origin - translation)),
                    dir: rotation.tr_mul(&ray.dir),
                };
                mesh.intersect(&local, t_min, t_max)
            }
        }
    }
}

impl Shape {
    /// The plane through `point` with normal `normal` (normalized here).
    pub fn plane(normal: Vec3, point: Vec3) -> Shape {
        let n = normal.normalize();
        Shape::Plane {
            normal: n,
            offset: n.dot(&point),
        }
    }

    /// The axis-aligned box with corners `a` and `b` (in any order).
    pub fn aabb(a: Vec3, b: Vec3) -> Shape {
        Shape::Box {
            min: a.inf(&b),
            max: a.sup(&b),
        }
    }

    /// An ellipsoid with semi-axes `semi_axes` along the scene axes turned by
    /// `rotation` (columns: the ellipsoid's axes in the scene frame).
    pub fn ellipsoid(center: Vec3, semi_axes: Vec3, rotation: Matrix3<f64>) -> Shape {
        Shape::Ellipsoid {
            center,
            semi_axes,
            axes: rotation,
        }
    }

    /// The nearest `t` in `(t_min, t_max)` where `ray` meets the surface. (For many
    /// rays, [`Shape::prepare`] once and intersect the [`Prepared`] shape.)
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<f64> {
        self.prepare().intersect(ray, t_min, t_max)
    }

    /// The shape with its intersection constants computed.
    pub fn prepare(&self) -> Prepared {
        match self {
            Shape::Plane { normal, offset } => Prepared::Plane {
                normal: *normal,
                offset: *offset,
            },
            Shape::Box { min, max } => Prepared::Box {
                min: *min,
                max: *max,
            },
            Shape::Sphere { center, radius } => Prepared::Sphere {
                center: *center,
                radius: *radius,
            },
            Shape::Capsule { a, b, radius } => {
                let len = (b - a).norm();
                if len == 0.0 {
                    return Prepared::Sphere {
                        center: *a,
                        radius: *radius,
                    };
                }
                Prepared::Capsule {
                    a: *a,
                    b: *b,
                    axis: (b - a) / len,
                    len,
                    radius: *radius,
                }
            }
            Shape::Cylinder { a, b, radius } => {
                let len = (b - a).norm();
                Prepared::Cylinder {
                    a: *a,
                    axis: if len > 0.0 { (b - a) / len } else { Vec3::z() },
                    len,
                    radius: *radius,
                }
            }
            Shape::Ellipsoid {
                center,
                semi_axes,
                axes,
            } => {
                let inv = Vec3::new(1.0 / semi_axes.x, 1.0 / semi_axes.y, 1.0 / semi_axes.z);
                Prepared::Ellipsoid {
                    center: *center,
                    to_unit: Matrix3::from_diagonal(&inv) * axes.transpose(),
                }
            }
            Shape::Mesh {
                mesh,
                rotation,
                translation,
            } => Prepared::Mesh {
                mesh: Arc::clone(mesh),
                rotation: *rotation,
                translation: *translation,
            },
        }
    }

    /// Signed distance from `p` to the surface, negative inside. Exact except for the
    /// ellipsoid (see the module documentation).
    pub fn distance(&self, p: &Vec3) -> f64 {
        match self {
            Shape::Plane { normal, offset } => normal.dot(p) - offset,
            Shape::Box { min, max } => {
                let center = (min + max) * 0.5;
                let half = (max - min) * 0.5;
                let q = (p - center).abs() - half;
                let outside = q.sup(&Vec3::zeros()).norm();
                outside + q.max().min(0.0)
            }
            Shape::Sphere { center, radius } => (p - center).norm() - radius,
            Shape::Capsule { a, b, radius } => {
                let ab = b - a;
                let ap = p - a;
                let denom = ab.norm_squared();
                let h = if denom > 0.0 {
                    (ap.dot(&ab) / denom).clamp(0.0, 1.0)
                } else {
                    0.0
                };
                (ap - ab * h).norm() - radius
            }
            Shape::Cylinder { a, b, radius } => {
                let ab = b - a;
                let len = ab.norm();
                if len == 0.0 {
                    return (p - a).norm();
                }
                let axis = ab / len;
                let ap = p - a;
                let y = ap.dot(&axis);
                let radial = (ap - axis * y).norm();
                // 2-D box distance in (radial, axial) coordinates.
                let dx = radial - radius;
                let dy = (y - len * 0.5).abs() - len * 0.5;
                let outside = (dx.max(0.0).powi(2) + dy.max(0.0).powi(2)).sqrt();
                outside + dx.max(dy).min(0.0)
            }
            Shape::Ellipsoid {
                center,
                semi_axes,
                axes,
            } => {
                let local = axes.tr_mul(&(p - center));
                let k0 = local.component_div(semi_axes).norm();
                let k1 = local
                    .component_div(&semi_axes.component_mul(semi_axes))
                    .norm();
                if k1 == 0.0 {
                    -semi_axes.min()
                } else {
                    k0 * (k0 - 1.0) / k1
                }
            }
            Shape::Mesh {
                mesh,
                rotation,
                translation,
            } => mesh.distance(&rotation.tr_mul(&(p - translation))),
        }
    }

    /// An axis-aligned box `(min, max)` containing the shape, for quick rejection
    /// (`None`: unbounded, or a box already).
    pub fn bounding_box(&self) -> Option<(Vec3, Vec3)> {
        match self {
            Shape::Plane { .. } | Shape::Box { .. } => None,
            Shape::Sphere { center, radius } => {
                let r = Vec3::repeat(*radius);
                Some((center - r, center + r))
            }
            Shape::Capsule { a, b, radius } => {
                let r = Vec3::repeat(*radius);
                Some((a.inf(b) - r, a.sup(b) + r))
            }
            Shape::Cylinder { a, b, radius } => {
                // The end discs reach r * sqrt(1 - n_i^2) along axis i.
                let ab = b - a;
                let len = ab.norm();
                let e = if len > 0.0 {
                    let n = ab / len;
                    n.map(|c| radius * (1.0 - c * c).max(0.0).sqrt())
                } else {
                    Vec3::repeat(*radius)
                };
                Some((a.inf(b) - e, a.sup(b) + e))
            }
            Shape::Ellipsoid {
                center,
                semi_axes,
                axes,
            } => {
                let e = Vec3::from_fn(|i, _| {
                    (0..3)
                        .map(|j| (axes[(i, j)] * semi_axes[j]).powi(2))
                        .sum::<f64>()
                        .sqrt()
                });
                Some((center - e, center + e))
            }
            Shape::Mesh {
                mesh,
                rotation,
                translation,
            } => {
                // The box of the turned box's corners.
                let (lo, hi) = mesh.bounds();
                let mut out = (Vec3::repeat(f64::INFINITY), Vec3::repeat(f64::NEG_INFINITY));
                for k in 0..8 {
                    let c = Vec3::from_fn(|i, _| if k >> i & 1 == 0 { lo[i] } else { hi[i] });
                    let p = rotation * c + translation;
                    out = (out.0.inf(&p), out.1.sup(&p));
                }
                Some(out)
            }
        }
    }

    /// `mesh` placed by the rigid motion `p_scene = rotation * p_mesh + translation`.
    pub fn mesh(mesh: Arc<TriMesh>, rotation: Matrix3<f64>, translation: Vec3) -> Shape {
        Shape::Mesh {
            mesh,
            rotation,
            translation,
        }
    }
}

/// The rotation about the z axis by `deg` degrees, exact at multiples of 90 degrees.
pub fn rot_z(deg: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos_deg(deg);
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// The rotation about the y axis by `deg` degrees, exact at multiples of 90 degrees.
pub fn rot_y(deg: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos_deg(deg);
    Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
}

/// The rotation about the x axis by `deg` degrees, exact at multiples of 90 degrees.
pub fn rot_x(deg: f64) -> Matrix3<f64> {
    let (s, c) = sin_cos_deg(deg);
    Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
}

/// `(sin, cos)` of an angle in degrees, exactly 0 and +-1 at multiples of 90 degrees (so
/// a camera turned by 90 degrees has an exact rotation matrix).
pub fn sin_cos_deg(deg: f64) -> (f64, f64) {
    let r = deg.rem_euclid(360.0);
    if r.fract() == 0.0 {
        // (`rem_euclid` of a tiny negative angle rounds to 360.)
        match r as u32 {
            0 | 360 => return (0.0, 1.0),
            90 => return (1.0, 0.0),
            180 => return (0.0, -1.0),
            270 => return (-1.0, 0.0),
            _ => {}
        }
    }
    r.to_radians().sin_cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::rng::SplitMix64;

    fn v(x: f64, y: f64, z: f64) -> Vec3 {
        Vec3::new(x, y, z)
    }

    fn close(a: Option<f64>, b: f64) -> bool {
        a.is_some_and(|a| (a - b).abs() < 1e-12)
    }

    const FAR: f64 = 1e9;

    #[test]
    fn known_intersections() {
        let ray = Ray::new(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0));
        let plane = Shape::plane(v(-1.0, 0.0, 0.0), v(3.0, 5.0, 5.0));
        assert!(close(plane.intersect(&ray, 0.0, FAR), 3.0));
        assert_eq!(plane.intersect(&ray, 0.0, 2.0), None, "beyond t_max");
        let parallel = Shape::plane(v(0.0, 0.0, 1.0), v(0.0, 0.0, -1.0));
        assert_eq!(parallel.intersect(&ray, 0.0, FAR), None);

        let bx = Shape::aabb(v(2.0, -1.0, -1.0), v(4.0, 1.0, 1.0));
        assert!(close(bx.intersect(&ray, 0.0, FAR), 2.0));
        // From inside, the far wall.
        assert!(close(
            bx.intersect(&ray.clone_from(v(3.0, 0.0, 0.0)), 0.0, FAR),
            1.0
        ));
        // Grazing along a face plane with a zero direction component outside the slab.
        let above = Ray::new(v(0.0, 0.0, 1.5), v(1.0, 0.0, 0.0));
        assert_eq!(bx.intersect(&above, 0.0, FAR), None);

        let sphere = Shape::Sphere {
            center: v(5.0, 0.0, 0.0),
            radius: 1.0,
        };
        assert!(close(sphere.intersect(&ray, 0.0, FAR), 4.0));
        assert!(close(sphere.intersect(&ray, 4.5, FAR), 6.0), "exit root");
        let behind = Ray::new(v(10.0, 0.0, 0.0), v(1.0, 0.0, 0.0));
        assert_eq!(sphere.intersect(&behind, 0.0, FAR), None);
        let tangent = Ray::new(v(0.0, 1.0 + 1e-9, 0.0), v(1.0, 0.0, 0.0));
        assert_eq!(sphere.intersect(&tangent, 0.0, FAR), None);

        // Capsule along y at x = 3: side hit at x = 2.5; along its axis, the round end.
        let capsule = Shape::Capsule {
            a: v(3.0, -1.0, 0.0),
            b: v(3.0, 1.0, 0.0),
            radius: 0.5,
        };
        assert!(close(capsule.intersect(&ray, 0.0, FAR), 2.5));
        let along = Ray::new(v(3.0, -5.0, 0.0), v(0.0, 1.0, 0.0));
        assert!(close(capsule.intersect(&along, 0.0, FAR), 3.5));
        let past_end = Ray::new(v(0.0, 1.3, 0.0), v(1.0, 0.0, 0.0));
        let expect = 3.0 - (0.25f64 - 0.09).sqrt();
        assert!(close(capsule.intersect(&past_end, 0.0, FAR), expect));

        // Cylinder: same axis, flat ends.
        let cylinder = Shape::Cylinder {
            a: v(3.0, -1.0, 0.0),
            b: v(3.0, 1.0, 0.0),
            radius: 0.5,
        };
        assert!(close(cylinder.intersect(&ray, 0.0, FAR), 2.5));
        assert!(close(cylinder.intersect(&along, 0.0, FAR), 4.0));
        assert_eq!(cylinder.intersect(&past_end, 0.0, FAR), None);
        // From inside: the exit point, across and along the axis.
        let inside_x = Ray::new(v(3.0, 0.0, 0.0), v(1.0, 0.0, 0.0));
        let inside_y = Ray::new(v(3.0, 0.0, 0.0), v(0.0, 1.0, 0.0));
        assert!(close(capsule.intersect(&inside_x, 0.0, FAR), 0.5));
        assert!(close(capsule.intersect(&inside_y, 0.0, FAR), 1.5));
        assert!(close(cylinder.intersect(&inside_x, 0.0, FAR), 0.5));
        assert!(close(cylinder.intersect(&inside_y, 0.0, FAR), 1.0));
        // Along the axis from the far side, and parallel to it outside the radius.
        let back = Ray::new(v(3.0, 5.0, 0.0), v(0.0, -1.0, 0.0));
        assert!(close(capsule.intersect(&back, 0.0, FAR), 3.5));
        assert!(close(cylinder.intersect(&back, 0.0, FAR), 4.0));
        let outside = Ray::new(v(3.6, -5.0, 0.0), v(0.0, 1.0, 0.0));
        assert_eq!(capsule.intersect(&outside, 0.0, FAR), None);
        assert_eq!(cylinder.intersect(&outside, 0.0, FAR), None);

        // Ellipsoid with semi-axes 2, 1, 1 turned 90 degrees about z: its long axis is y.
        let ellipsoid = Shape::ellipsoid(v(5.0, 0.0, 0.0), v(2.0, 1.0, 1.0), rot_z(90.0));
        assert!(close(ellipsoid.intersect(&ray, 0.0, FAR), 4.0));
        let down = Ray::new(v(5.0, 0.0, 10.0), v(0.0, 0.0, -1.0));
        assert!(close(ellipsoid.intersect(&down, 0.0, FAR), 9.0));
        let side = Ray::new(v(5.0, -10.0, 0.0), v(0.0, 1.0, 0.0));
        assert!(close(ellipsoid.intersect(&side, 0.0, FAR), 8.0));
    }

    impl Ray {
        fn clone_from(&self, origin: Vec3) -> Ray {
            Ray { origin, ..*self }
        }
    }

    fn shapes() -> Vec<Shape> {
        vec![
            Shape::plane(v(0.2, -0.3, 1.0), v(0.0, 0.0, -0.4)),
            Shape::aabb(v(-0.5, -0.2, -0.3), v(0.4, 0.6, 0.2)),
            Shape::Sphere {
                center: v(0.1, -0.1, 0.05),
                radius: 0.45,
            },
            Shape::Capsule {
                a: v(-0.4, 0.1, -0.2),
                b: v(0.3, -0.2, 0.4),
                radius: 0.15,
            },
            Shape::Cylinder {
                a: v(-0.4, 0.1, -0.2),
                b: v(0.3, -0.2, 0.4),
                radius: 0.2,
            },
            Shape::ellipsoid(
                v(0.0, 0.1, 0.0),
                v(0.6, 0.25, 0.35),
                rot_z(30.0) * rot_y(-20.0) * rot_x(10.0),
            ),
        ]
    }

    /// Random rays from a sphere of radius 3 around the shapes, aimed near the origin:
    /// every hit lies on the surface (distance ~0), and the ray's start is outside.
    #[test]
    fn hits_lie_on_the_surface() {
        let mut rng = SplitMix64::new(42);
        let mut unit = || {
            let g = v(rng.gaussian(), rng.gaussian(), rng.gaussian());
            g.normalize()
        };
        for shape in shapes() {
            let mut hits = 0;
            for _ in 0..4000 {
                let origin = unit() * 3.0;
                let target = unit() * 0.5;
                let ray = Ray::new(origin, target - origin);
                if let Some(t) = shape.intersect(&ray, 0.0, FAR) {
                    hits += 1;
                    let d = shape.distance(&ray.at(t));
                    assert!(d.abs() < 1e-9, "{shape:?}: distance {d} at t {t}");
                    // Nothing nearer: the segment before the hit stays on the side of
                    // the surface the ray starts on.
                    let d0 = shape.distance(&origin);
                    for k in 0..20 {
                        let p = ray.at(t * k as f64 / 20.0);
                        assert!(
                            shape.distance(&p) * d0 > 0.0,
                            "{shape:?}: crosses the surface before the first hit"
                        );
                    }
                }
            }
            assert!(hits > 500, "{shape:?}: only {hits} hits");
        }
    }

    #[test]
    fn distance_signs_and_bounds() {
        for shape in shapes() {
            if let Some((lo, hi)) = shape.bounding_box() {
                assert!(shape.distance(&((lo + hi) * 0.5)) < 0.0, "{shape:?}");
                // Points on the faces of the box, pushed out a little, are outside; the
                // box is tight (on every face, some point is close to the surface).
                let mut rng = SplitMix64::new(3);
                let diag = (hi - lo).norm();
                for face in 0..6 {
                    let (axis, side) = (face % 3, face / 3);
                    let mut nearest = f64::INFINITY;
                    for _ in 0..2000 {
                        let mut p = Vec3::from_fn(|i, _| lo[i] + (hi[i] - lo[i]) * rng.next_f64());
                        p[axis] = if side == 0 {
                            lo[axis] - 1e-9
                        } else {
                            hi[axis] + 1e-9
                        };
                        let d = shape.distance(&p);
                        assert!(d > 0.0, "{shape:?} at {p:?}");
                        nearest = nearest.min(d);
                    }
                    assert!(
                        nearest < 0.02 * diag,
                        "{shape:?}: face {face} is {nearest} away"
                    );
                }
            }
        }
        let bx = Shape::aabb(v(0.0, 0.0, 0.0), v(1.0, 1.0, 1.0));
        assert!((bx.distance(&v(2.0, 0.5, 0.5)) - 1.0).abs() < 1e-15);
        assert!((bx.distance(&v(0.5, 0.5, 0.5)) + 0.5).abs() < 1e-15);
        assert!((bx.distance(&v(2.0, 2.0, 0.5)) - 2f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn right_angles_are_exact() {
        assert_eq!(sin_cos_deg(90.0), (1.0, 0.0));
        assert_eq!(sin_cos_deg(-90.0), (-1.0, 0.0));
        assert_eq!(sin_cos_deg(540.0), (0.0, -1.0));
        assert_eq!(sin_cos_deg(-1e-20), (0.0, 1.0));
        assert_eq!(sin_cos_deg(270.0), (-1.0, 0.0));
        let (s, c) = sin_cos_deg(30.0);
        assert!((s - 0.5).abs() < 1e-15 && (c - 0.75f64.sqrt()).abs() < 1e-15);
        let r = rot_z(90.0) * v(1.0, 0.0, 0.0);
        assert_eq!(r, v(0.0, 1.0, 0.0));
    }
}
