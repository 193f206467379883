//! Ground truth: body measurements computed from the generated surface, with the
//! definitions of the mission (see `/barn/truth/body_size`), never copied from the
//! parameters the animal was built from.
//!
//! Everything is measured on the *trunk* (the primitives labelled [`Label::Torso`]) of one
//! animal, in its body frame ([`BodyFrame`]: origin on the floor under the torso centre,
//! x forward along the heading, y to the animal's left, z up, the floor at z = 0), at the
//! anatomical landmarks the animal model supplies ([`Landmarks`]):
//!
//! - withers, hip (rump) and back height: the highest trunk surface point, found by
//!   casting rays straight down on a grid over the landmark's region and refining the
//!   grid around the best ray, above the floor (its z);
//! - heart girth: the perimeter of the trunk's cross-section by the plane
//!   `x = girth_x` just behind the front legs, as a tape lies around it: rays are cast in
//!   that plane from outside towards a point inside the section at [`SECTION_RAYS`]
//!   evenly spaced angles, each hit is an exact ray/primitive intersection, and the
//!   perimeter is that of the convex hull of the hits (a tape bridges any hollow);
//! - chest depth: withers height minus the lowest point of that section; chest width its
//!   extent across (y); rump width the extent across of the section at `hip_x`;
//! - body length: from the point of shoulder (the trunk's front surface at the shoulder
//!   height) to the pin bone (its rear surface at the pin height), straight.
//!
//! Every landmark point must be on the animal's outer surface, not buried in its head,
//! neck or legs ([`HIDDEN_DEPTH`]); otherwise [`measure`] refuses with an error naming it.
//!
//! The polygon of `n` points inscribed in a smooth section underestimates its perimeter by
//! a relative `O(1/n^2)` (`pi^2 / (6 n^2)` for a circle: 1e-7 at 4096 rays).

use super::barn::Species;
use super::scene::{Label, Scene};
use super::shapes::{rot_z, Ray, Shape, Vec3};
use crate::msg::{BodySize, Header, Time};

/// Rays around a cross-section.
pub const SECTION_RAYS: usize = 4096;

/// Rays per side of the grid a height search casts in each refinement round.
const GRID: usize = 33;

/// Refinement rounds of a height search (each shrinks the grid cell 8-fold around the
/// best ray).
const ROUNDS: usize = 5;

/// The animal's own frame in the barn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyFrame {
    /// Floor point (z = 0) under the torso centre, barn frame.
    pub origin: Vec3,
    /// Heading about barn z, degrees (0: facing +x).
    pub yaw_deg: f64,
}

impl BodyFrame {
    /// A body-frame point in barn coordinates.
    pub fn to_barn(&self, p: &Vec3) -> Vec3 {
        self.origin + rot_z(self.yaw_deg) * p
    }

    /// A body-frame direction in barn coordinates.
    pub fn dir_to_barn(&self, d: &Vec3) -> Vec3 {
        rot_z(self.yaw_deg) * d
    }

    /// A barn-frame point in body coordinates.
    pub fn to_body(&self, p: &Vec3) -> Vec3 {
        rot_z(self.yaw_deg).tr_mul(&(p - self.origin))
    }
}

/// Where the measurements are taken, in the body frame (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Landmarks {
    /// x over the scapulae (the withers), the centre of the withers search region.
    pub withers_x: f64,
    /// x over the sacrum (the hips).
    pub hip_x: f64,
    /// x of the heart-girth plane, just behind the front legs.
    pub girth_x: f64,
    /// Height of the point of shoulder.
    pub shoulder_z: f64,
    /// Height of the pin bones.
    pub pin_z: f64,
    /// Half the length (x) of each height search region.
    pub region_half_length: f64,
    /// Half the width (y) of each height search region, about the midline.
    pub region_half_width: f64,
}

/// One animal's part of a scene: which objects are its trunk, its frame, its landmarks.
#[derive(Debug, Clone, PartialEq)]
pub struct Body {
    pub species: Species,
    pub frame: BodyFrame,
    pub landmarks: Landmarks,
    /// Indices (in the scene) of every primitive of the animal.
    pub parts: Vec<usize>,
}

/// A cross-section of a solid by a plane, as seen from a point inside it.
#[derive(Debug, Clone, PartialEq)]
pub struct Section {
    /// The outermost surface point along each ray, in the plane's 2-D coordinates.
    pub points: Vec<[f64; 2]>,
    /// Perimeter of the convex hull of `points`.
    pub perimeter: f64,
    /// Bounds of `points`: `[min_u, max_u]`, `[min_v, max_v]`.
    pub u_range: [f64; 2],
    pub v_range: [f64; 2],
}

/// The cross-section of `scene` by the plane through `origin` spanned by the orthonormal
/// `u` and `v`, around `inside` (a 2-D point of the plane inside the section): `rays`
/// rays in the plane, from a circle of radius `reach` around `inside` towards it, find
/// the outermost surface point in each direction. `None` when fewer than three rays hit.
pub fn cross_section(
    scene: &Scene,
    origin: &Vec3,
    u: &Vec3,
    v: &Vec3,
    inside: [f64; 2],
    reach: f64,
    rays: usize,
) -> Option<Section> {
    let centre = origin + u * inside[0] + v * inside[1];
    let mut points = Vec::with_capacity(rays);
    for k in 0..rays {
        let a = std::f64::consts::TAU * k as f64 / rays as f64;
        let (s, c) = a.sin_cos();
        let out = u * c + v * s;
        let ray = Ray {
            origin: centre + out * reach,
            dir: -out,
        };
        if let Some(hit) = scene.cast(&ray, 0.0, reach * (1.0 + 1e-12)) {
            let r = reach - hit.t;
            points.push([inside[0] + c * r, inside[1] + s * r]);
        }
    }
    if points.len() < 3 {
        return None;
    }
    let mut u_range = [f64::INFINITY, f64::NEG_INFINITY];
    let mut v_range = [f64::INFINITY, f64::NEG_INFINITY];
    for p in &points {
        u_range = [u_range[0].min(p[0]), u_range[1].max(p[0])];
        v_range = [v_range[0].min(p[1]), v_range[1].max(p[1])];
    }
    let perimeter = hull_perimeter(&points);
    Some(Section {
        points,
        perimeter,
        u_range,
        v_range,
    })
}

/// Perimeter of the convex hull of 2-D points (Andrew's monotone chain).
pub fn hull_perimeter(points: &[[f64; 2]]) -> f64 {
    crate::geometry::convex_hull(points).0
}

/// Ramanujan's second approximation of the perimeter of an ellipse with semi-axes `a`,
/// `b` (relative error below 1e-9 up to an axis ratio of 5).
pub fn ellipse_perimeter(a: f64, b: f64) -> f64 {
    let h = ((a - b) / (a + b)).powi(2);
    std::f64::consts::PI * (a + b) * (1.0 + 3.0 * h / (10.0 + (4.0 - 3.0 * h).sqrt()))
}

/// The highest surface point of `scene` (barn frame) over the body-frame rectangle
/// `x in [x0 - hx, x0 + hx]`, `y in [y0 - hy, y0 + hy]`, by rays cast straight down
/// from `z_top`: a grid, refined around the best ray. `None` when no ray hits.
pub fn highest_point(
    scene: &Scene,
    frame: &BodyFrame,
    centre: [f64; 2],
    half: [f64; 2],
    z_top: f64,
) -> Option<Vec3> {
    let cast = |x: f64, y: f64| -> Option<Vec3> {
        let ray = Ray {
            origin: frame.to_barn(&Vec3::new(x, y, z_top)),
            dir: -Vec3::z(),
        };
        scene.cast(&ray, 0.0, f64::INFINITY).map(|h| ray.at(h.t))
    };
    let (lo_x, hi_x) = (centre[0] - half[0], centre[0] + half[0]);
    let (lo_y, hi_y) = (centre[1] - half[1], centre[1] + half[1]);
    let mut best: Option<(Vec3, [f64; 2])> = None;
    let (mut cx, mut cy) = (centre[0], centre[1]);
    let (mut hx, mut hy) = (half[0], half[1]);
    for _ in 0..ROUNDS {
        for i in 0..GRID {
            for j in 0..GRID {
                let fx = i as f64 / (GRID - 1) as f64 * 2.0 - 1.0;
                let fy = j as f64 / (GRID - 1) as f64 * 2.0 - 1.0;
                let x = (cx + fx * hx).clamp(lo_x, hi_x);
                let y = (cy + fy * hy).clamp(lo_y, hi_y);
                if let Some(p) = cast(x, y) {
                    if best.as_ref().is_none_or(|(b, _)| p.z > b.z) {
                        best = Some((p, [x, y]));
                    }
                }
            }
        }
        let (_, [bx, by]) = best?;
        (cx, cy) = (bx, by);
        hx *= 8.0 / (GRID - 1) as f64;
        hy *= 8.0 / (GRID - 1) as f64;
    }
    best.map(|(p, _)| p)
}

/// The body measurements of one animal, metres, and the landmark points they were
/// taken between (barn frame).
#[derive(Debug, Clone, PartialEq)]
pub struct Truth {
    pub species: Species,
    pub withers_height: f64,
    pub hip_height: f64,
    pub back_height: f64,
    pub chest_depth: f64,
    pub chest_width: f64,
    pub rump_width: f64,
    pub body_length: f64,
    pub heart_girth: f64,
    /// The withers, back and hip top points.
    pub withers: Vec3,
    pub back: Vec3,
    pub hip: Vec3,
    /// Point of shoulder and pin bone.
    pub shoulder_point: Vec3,
    pub pin_bone: Vec3,
}

impl Truth {
    /// The truth as a `BodySize` message in the ground frame: every geometric field
    /// set, the weight NaN (not a surface measurement), confidence 1, one view.
    pub fn to_body_size(&self, stamp_ns: i64, frame_id: &str, animal_id: &str) -> BodySize {
        BodySize {
            header: Header {
                stamp: Time::from_ns(stamp_ns),
                frame_id: frame_id.to_string(),
            },
            animal_id: animal_id.to_string(),
            species: self.species.name().to_string(),
            withers_height_m: self.withers_height,
            hip_height_m: self.hip_height,
            back_height_m: self.back_height,
            chest_depth_m: self.chest_depth,
            chest_width_m: self.chest_width,
            rump_width_m: self.rump_width,
            body_length_m: self.body_length,
            heart_girth_m: self.heart_girth,
            estimated_weight_kg: f64::NAN,
            confidence: 1.0,
            num_points: 0,
            num_views: 1,
        }
    }
}

/// Why a truth could not be computed (a degenerate animal or landmark outside it).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("ground truth: {0}")]
pub struct TruthError(pub String);

/// The trunk of `body` as a scene of its own.
pub fn trunk_scene(scene: &Scene, body: &Body) -> Scene {
    let mut trunk = Scene::new();
    for &i in &body.parts {
        if let Some(o) = scene.objects().get(i) {
            if o.label == Label::Torso {
                trunk.add(o.shape.clone(), o.label);
            }
        }
    }
    trunk
}

/// How deep inside another part of the animal a trunk landmark may lie and still count
/// as on the surface (metres): where the neck or a leg joins, the two surfaces meet.
pub const HIDDEN_DEPTH: f64 = 0.005;

/// `Ok` when the trunk landmark `p` is on the animal's outer surface: not inside its
/// neck, head or legs by more than [`HIDDEN_DEPTH`]. A landmark buried in another part
/// (a mesh animal whose neck covers the front of the chest at the shoulder height, say)
/// is not where a tape or a camera could reach it, so its truth would be wrong.
fn exposed(scene: &Scene, body: &Body, p: &Vec3, what: &str) -> Result<(), TruthError> {
    for &i in &body.parts {
        let Some(o) = scene.objects().get(i) else {
            continue;
        };
        if o.label == Label::Torso {
            continue;
        }
        let d = o.shape.distance(p);
        if d < -HIDDEN_DEPTH {
            let b = body.frame.to_body(p);
            return Err(TruthError(format!(
                "the {what} (body frame x {:.3}, z {:.3} m) lies {:.3} m inside the animal's {}: the trunk's surface there is covered, so the landmark is not on the animal's surface (move the landmark or the part)",
                b.x,
                b.z,
                -d,
                format!("{:?}", o.label).to_lowercase()
            )));
        }
    }
    Ok(())
}

/// Bounding box of a scene's bounded shapes (boxes included).
fn bounds(scene: &Scene) -> Option<(Vec3, Vec3)> {
    let mut out: Option<(Vec3, Vec3)> = None;
    for o in scene.objects() {
        let b = match &o.shape {
            Shape::Box { min, max } => Some((*min, *max)),
            s => s.bounding_box(),
        };
        if let Some((lo, hi)) = b {
            out = Some(match out {
                None => (lo, hi),
                Some((a, b)) => (a.inf(&lo), b.sup(&hi)),
            });
        }
    }
    out
}

/// Measures `body` in `scene` (see the module documentation for the definitions).
pub fn measure(scene: &Scene, body: &Body) -> Result<Truth, TruthError> {
    let trunk = trunk_scene(scene, body);
    let (lo, hi) = bounds(&trunk).ok_or_else(|| TruthError("the animal has no trunk".into()))?;
    let reach = 2.0 * (hi - lo).norm() + 1.0;
    let z_top = hi.z + 1.0;
    let f = &body.frame;
    let lm = &body.landmarks;
    let half = [lm.region_half_length, lm.region_half_width];
    let top = |x: f64, what: &str| {
        highest_point(&trunk, f, [x, 0.0], half, z_top)
            .ok_or_else(|| TruthError(format!("no trunk surface over the {what}")))
    };
    let withers = top(lm.withers_x, "withers")?;
    let hip = top(lm.hip_x, "hips")?;
    let back = top(0.5 * (lm.withers_x + lm.hip_x), "back")?;

    // Sections across the body (u = body y, v = z), around the midline point halfway up
    // the trunk at that x.
    let section = |x: f64, what: &str| -> Result<Section, TruthError> {
        let origin = f.to_barn(&Vec3::new(x, 0.0, 0.0));
        let (u, v) = (f.dir_to_barn(&Vec3::y()), Vec3::z());
        let down = Ray {
            origin: f.to_barn(&Vec3::new(x, 0.0, z_top)),
            dir: -Vec3::z(),
        };
        let up = Ray {
            origin: f.to_barn(&Vec3::new(x, 0.0, lo.z - 1.0)),
            dir: Vec3::z(),
        };
        let miss = || TruthError(format!("the {what} plane misses the trunk"));
        let z_hi = down
            .at(trunk.cast(&down, 0.0, f64::INFINITY).ok_or_else(miss)?.t)
            .z;
        let z_lo = up
            .at(trunk.cast(&up, 0.0, f64::INFINITY).ok_or_else(miss)?.t)
            .z;
        cross_section(
            &trunk,
            &origin,
            &u,
            &v,
            [0.0, 0.5 * (z_hi + z_lo)],
            reach,
            SECTION_RAYS,
        )
        .ok_or_else(miss)
    };
    let chest = section(lm.girth_x, "heart-girth")?;
    let rump = section(lm.hip_x, "hip")?;

    let along = |z: f64, forward: bool| -> Result<Vec3, TruthError> {
        let sign = if forward { 1.0 } else { -1.0 };
        let x0 = 0.5 * (lm.withers_x + lm.hip_x);
        let ray = Ray {
            origin: f.to_barn(&Vec3::new(x0 + sign * reach, 0.0, z)),
            dir: f.dir_to_barn(&Vec3::new(-sign, 0.0, 0.0)),
        };
        trunk
            .cast(&ray, 0.0, 2.0 * reach)
            .map(|h| ray.at(h.t))
            .ok_or_else(|| {
                TruthError(format!(
                    "no trunk surface at the {} height {z}",
                    if forward { "shoulder" } else { "pin bone" }
                ))
            })
    };
    let shoulder_point = along(lm.shoulder_z, true)?;
    let pin_bone = along(lm.pin_z, false)?;
    for (p, what) in [
        (&withers, "withers"),
        (&hip, "hips"),
        (&back, "back"),
        (&shoulder_point, "point of shoulder"),
        (&pin_bone, "pin bone"),
    ] {
        exposed(scene, body, p, what)?;
    }

    Ok(Truth {
        species: body.species,
        withers_height: withers.z,
        hip_height: hip.z,
        back_height: back.z,
        chest_depth: withers.z - chest.v_range[0],
        chest_width: chest.u_range[1] - chest.u_range[0],
        rump_width: rump.u_range[1] - rump.u_range[0],
        body_length: (shoulder_point - pin_bone).norm(),
        heart_girth: chest.perimeter,
        withers,
        back,
        hip,
        shoulder_point,
        pin_bone,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_of_a_square_with_inner_points() {
        let pts = [
            [0.0, 0.0],
            [1.0, 0.0],
            [1.0, 1.0],
            [0.0, 1.0],
            [0.5, 0.5],
            [0.5, 0.0],
            [0.2, 0.9],
        ];
        assert!((hull_perimeter(&pts) - 4.0).abs() < 1e-12);
        assert_eq!(hull_perimeter(&[[1.0, 1.0]]), 0.0);
    }

    #[test]
    fn ramanujan_is_exact_for_a_circle_and_close_for_an_ellipse() {
        assert!((ellipse_perimeter(1.0, 1.0) - std::f64::consts::TAU).abs() < 1e-12);
        // Reference value for a = 2, b = 1 (complete elliptic integral): 9.688448220547675.
        assert!((ellipse_perimeter(2.0, 1.0) - 9.688_448_220_547_675).abs() < 1e-8);
    }

    #[test]
    fn body_frame_round_trips() {
        let f = BodyFrame {
            origin: Vec3::new(1.0, -0.5, 0.0),
            yaw_deg: 30.0,
        };
        let p = Vec3::new(0.3, 0.2, 1.0);
        assert!((f.to_body(&f.to_barn(&p)) - p).norm() < 1e-12);
    }
}
