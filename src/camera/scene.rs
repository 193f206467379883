//! A scene: labelled primitives and the nearest-hit ray caster over them.

use super::shapes::{Prepared, Ray, Shape, Vec3};

/// What a primitive is, for ground truth (which pixel saw which part).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Label {
    Floor = 1,
    Wall = 2,
    StallBar = 3,
    /// A tubular gate (clutter).
    Gate = 4,
    Torso = 10,
    Neck = 11,
    Head = 12,
    Leg = 13,
    /// A person in the barn (clutter).
    Person = 20,
    /// A feed bin (clutter).
    FeedBin = 21,
    /// A bale of hay or straw (clutter).
    Bale = 22,
    /// An object of known size in the calibration scene.
    Calibration = 30,
}

impl Label {
    /// True for the parts of an animal.
    pub fn is_animal(self) -> bool {
        matches!(self, Label::Torso | Label::Neck | Label::Head | Label::Leg)
    }

    /// A stable small number for the label (for a per-point label field).
    pub fn id(self) -> u8 {
        self as u8
    }
}

/// One primitive of a scene.
#[derive(Debug, Clone, PartialEq)]
pub struct Object {
    pub shape: Shape,
    pub label: Label,
}

/// Where a ray first meets the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray.
    pub t: f64,
    /// Index of the object in [`Scene::objects`].
    pub object: usize,
}

/// Labelled primitives. Casting tests every object (after a bounding-sphere rejection);
/// scenes are tens of primitives, so no hierarchy is needed.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Scene {
    objects: Vec<Object>,
    /// Per object: the prepared shape and its bounding box (`None`: none needed).
    prepared: Vec<(Prepared, Option<(Vec3, Vec3)>)>,
}

impl Scene {
    pub fn new() -> Self {
        Scene::default()
    }

    /// Adds a primitive; returns its index.
    pub fn add(&mut self, shape: Shape, label: Label) -> usize {
        // A little slack so that rounding in the rejection test never culls a true hit.
        let bound = shape.bounding_box().map(|(lo, hi)| {
            let slack = Vec3::repeat(1e-9 * (1.0 + (hi - lo).norm()));
            (lo - slack, hi + slack)
        });
        self.prepared.push((shape.prepare(), bound));
        self.objects.push(Object { shape, label });
        self.objects.len() - 1
    }

    pub fn objects(&self) -> &[Object] {
        &self.objects
    }

    pub fn is_empty(&self) -> bool {
        self.objects.is_empty()
    }

    /// The nearest hit with `t` in `(t_min, t_max)`.
    pub fn cast(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        let inv = ray.dir.map(|d| 1.0 / d);
        let mut best_t = t_max;
        let mut best = None;
        for (i, (shape, bound)) in self.prepared.iter().enumerate() {
            if let Some((lo, hi)) = bound {
                if !slab_overlaps(ray, &inv, lo, hi, t_min, best_t) {
                    continue;
                }
            }
            if let Some(t) = shape.intersect(ray, t_min, best_t) {
                best_t = t;
                best = Some(Hit { t, object: i });
            }
        }
        best
    }

    /// The signed distance from `p` to the nearest surface of the scene, and that
    /// object's index (`None` for an empty scene).
    pub fn distance(&self, p: &Vec3) -> Option<(f64, usize)> {
        self.objects
            .iter()
            .enumerate()
            .map(|(i, o)| (o.shape.distance(p), i))
            .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()))
    }
}

/// True when the ray is inside the box `[lo, hi]` for some `t` in `(t_min, t_max)`;
/// `inv` holds the reciprocals of the ray's direction components. A zero component
/// gives an infinite reciprocal, which the comparisons handle (a NaN from `0 * inf`, a
/// start exactly on a face plane, leaves the interval as it is: the test stays
/// conservative).
#[inline]
fn slab_overlaps(ray: &Ray, inv: &Vec3, lo: &Vec3, hi: &Vec3, t_min: f64, t_max: f64) -> bool {
    let (mut t0, mut t1) = (t_min, t_max);
    for i in 0..3 {
        let o = ray.origin[i];
        let (near, far) = if inv[i] >= 0.0 {
            (lo[i], hi[i])
        } else {
            (hi[i], lo[i])
        };
        let a = (near - o) * inv[i];
        let b = (far - o) * inv[i];
        if a > t0 {
            t0 = a;
        }
        if b < t1 {
            t1 = b;
        }
    }
    t0 <= t1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nearest_of_several_and_culling_keeps_hits() {
        let mut scene = Scene::new();
        let far = scene.add(
            Shape::Sphere {
                center: Vec3::new(6.0, 0.0, 0.0),
                radius: 1.0,
            },
            Label::Torso,
        );
        let near = scene.add(
            Shape::aabb(Vec3::new(2.0, -0.1, -0.1), Vec3::new(2.5, 0.1, 0.1)),
            Label::StallBar,
        );
        let floor = scene.add(
            Shape::plane(Vec3::z(), Vec3::new(0.0, 0.0, -1.0)),
            Label::Floor,
        );
        let hit = |dir: Vec3| scene.cast(&Ray::new(Vec3::zeros(), dir), 0.0, 100.0);
        assert_eq!(hit(Vec3::x()).map(|h| h.object), Some(near));
        let h = hit(Vec3::new(1.0, 0.1, 0.0)).expect("sphere");
        assert_eq!(h.object, far);
        assert_eq!(
            hit(Vec3::new(1.0, 0.0, -1.0)).map(|h| h.object),
            Some(floor)
        );
        assert_eq!(hit(Vec3::new(0.0, 0.0, 1.0)), None);
        // Grazing the sphere's silhouette: the bound must not cull it.
        let r = Ray::new(Vec3::new(0.0, 1.0 - 1e-7, 0.0), Vec3::x());
        let shape_t = scene.objects()[far].shape.intersect(&r, 0.0, 100.0);
        assert_eq!(scene.cast(&r, 0.0, 100.0).map(|h| h.t), shape_t);
        assert!(shape_t.is_some());
        assert_eq!(
            scene.distance(&Vec3::new(6.0, 0.0, 1.0)).map(|d| d.1),
            Some(far)
        );
        assert!(Label::Leg.is_animal() && !Label::Floor.is_animal());
    }
}
