//! The simulated barn: a floor, a back wall, a stall, and one animal built from
//! primitives.
//!
//! Barn frame: x along the barn, y across it (the back wall at +y, the open side and the
//! camera at -y), z up, floor at z = 0. The stall is centred on x = 0.
//!
//! The animal faces +x at yaw 0. Its trunk is the union of three ellipsoids: the
//! forequarter (its top is the withers, over the front legs), the barrel (the back and
//! the belly) and the hindquarter (its top is the hips, over the hind legs); an
//! ellipsoid head hangs on a neck capsule, and four capsule legs stand on the floor
//! (lowest point z = 0). [`add_animal`] returns the animal's [`Body`]: its primitives,
//! frame and landmarks, from which [`super::truth`] measures it.

use super::gait::Foot;
use super::rng::{mix, SplitMix64};
use super::scene::{Label, Scene};
use super::shapes::{rot_y, rot_z, Shape, Vec3};
use super::truth::{Body, BodyFrame, Landmarks};
pub use crate::species::Species;
use std::str::FromStr;

/// Body dimensions of the simple animal model, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnimalDims {
    /// Floor to the top of the forequarter (the withers).
    pub withers_height: f64,
    /// Floor to the top of the hindquarter (the hips).
    pub hip_height: f64,
    /// Barrel length (front to back of the barrel ellipsoid; the trunk is about 6 %
    /// longer).
    pub body_length: f64,
    /// Barrel width.
    pub body_width: f64,
    /// Width of the hindquarter ellipsoid.
    pub rump_width: f64,
    /// Depth of the forequarter (withers to the chest floor).
    pub body_depth: f64,
    pub leg_radius: f64,
    pub neck_radius: f64,
    pub head_length: f64,
    pub head_width: f64,
    pub head_height: f64,
    /// Nose-down tilt of the head, degrees (posture: negative raises the nose).
    pub head_pitch_deg: f64,
    /// How much farther apart than under the body the feet stand, each side, metres
    /// (posture: legs apart; 0 = vertical legs).
    pub leg_spread: f64,
}

impl AnimalDims {
    /// Typical adult dimensions: cattle about 1.4 m at the withers and 2 m long, sheep
    /// about 0.7 m and 1 m.
    pub fn of(species: Species) -> AnimalDims {
        match species {
            Species::Cattle => AnimalDims {
                withers_height: 1.40,
                hip_height: 1.42,
                body_length: 2.00,
                body_width: 0.60,
                rump_width: 0.52,
                body_depth: 0.75,
                leg_radius: 0.075,
                neck_radius: 0.17,
                head_length: 0.55,
                head_width: 0.26,
                head_height: 0.32,
                head_pitch_deg: 35.0,
                leg_spread: 0.0,
            },
            Species::Sheep => AnimalDims {
                withers_height: 0.70,
                hip_height: 0.71,
                body_length: 1.00,
                body_width: 0.38,
                rump_width: 0.34,
                body_depth: 0.36,
                leg_radius: 0.035,
                neck_radius: 0.09,
                head_length: 0.28,
                head_width: 0.14,
                head_height: 0.17,
                head_pitch_deg: 35.0,
                leg_spread: 0.0,
            },
        }
    }

    /// Every length multiplied by `factor` (angles kept).
    pub fn scaled(&self, factor: f64) -> AnimalDims {
        AnimalDims {
            withers_height: self.withers_height * factor,
            hip_height: self.hip_height * factor,
            body_length: self.body_length * factor,
            body_width: self.body_width * factor,
            rump_width: self.rump_width * factor,
            body_depth: self.body_depth * factor,
            leg_radius: self.leg_radius * factor,
            neck_radius: self.neck_radius * factor,
            head_length: self.head_length * factor,
            head_width: self.head_width * factor,
            head_height: self.head_height * factor,
            head_pitch_deg: self.head_pitch_deg,
            leg_spread: self.leg_spread * factor,
        }
    }

    /// The builds [`AnimalDims::preset`] knows, per species, smallest first.
    pub fn presets(species: Species) -> &'static [&'static str] {
        match species {
            Species::Cattle => &["calf", "heifer", "cow", "bull"],
            Species::Sheep => &["lamb", "ewe", "ram"],
        }
    }

    /// A breed/age build of the species: cattle `calf` (about 0.9 m at the withers),
    /// `heifer`, `cow` (the [`AnimalDims::of`] adult), `bull` (about 1.6 m, broad);
    /// sheep `lamb`, `ewe` (the adult), `ram`. Young animals are relatively leggier and
    /// slimmer, bulls and rams broader and deeper.
    pub fn preset(species: Species, name: &str) -> Result<AnimalDims, String> {
        let base = AnimalDims::of(species);
        // (overall scale, width and depth factor, head factor)
        let (scale, girth, head) = match (species, name.trim()) {
            (Species::Cattle, "calf") => (0.64, 0.85, 1.1),
            (Species::Cattle, "heifer") => (0.88, 0.93, 1.0),
            (Species::Cattle, "cow") | (Species::Sheep, "ewe") => (1.0, 1.0, 1.0),
            (Species::Cattle, "bull") => (1.12, 1.12, 1.1),
            (Species::Sheep, "lamb") => (0.7, 0.88, 1.1),
            (Species::Sheep, "ram") => (1.12, 1.1, 1.15),
            _ => {
                return Err(format!(
                    "'{name}' is not a {species} build: must be one of {}",
                    AnimalDims::presets(species).join(", ")
                ))
            }
        };
        let mut d = base.scaled(scale);
        d.body_width *= girth;
        d.rump_width *= girth;
        d.body_depth *= girth;
        d.neck_radius *= girth;
        d.leg_radius *= girth;
        d.head_length *= head;
        d.head_width *= head;
        d.head_height *= head;
        Ok(d)
    }

    /// These dimensions with seeded individual variation: each length multiplied by
    /// `exp(variation * g)`, `g` a standard normal clamped to +-2.5, drawn from `seed`
    /// (the hip height varies with the withers height plus a little of its own, so the
    /// back stays level-ish). `variation` 0 returns the dimensions unchanged.
    pub fn varied(&self, variation: f64, seed: u64) -> AnimalDims {
        if variation <= 0.0 {
            return *self;
        }
        let mut rng = SplitMix64::new(mix(seed, 0x0a11_a1d1));
        let mut f = || (variation * rng.gaussian().clamp(-2.5, 2.5)).exp();
        let height = f();
        let hip = height * f().powf(0.3);
        let length = f();
        let width = f();
        let depth = f();
        let head = f();
        AnimalDims {
            withers_height: self.withers_height * height,
            hip_height: self.hip_height * hip,
            body_length: self.body_length * length,
            body_width: self.body_width * width,
            rump_width: self.rump_width * width * f().powf(0.5),
            body_depth: self.body_depth * depth,
            leg_radius: self.leg_radius * width,
            neck_radius: self.neck_radius * width,
            head_length: self.head_length * head,
            head_width: self.head_width * head,
            head_height: self.head_height * head,
            head_pitch_deg: self.head_pitch_deg,
            leg_spread: self.leg_spread,
        }
    }

    /// Height of the torso centre above the floor.
    pub fn torso_center_height(&self) -> f64 {
        self.withers_height - self.body_depth * 0.5
    }
}

/// Where the animal stands: the floor point under its torso centre, and its heading
/// (yaw 0: facing +x).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Placement {
    pub x: f64,
    pub y: f64,
    pub yaw_deg: f64,
}

/// Fixed parts of the barn.
pub mod layout {
    /// The back wall: a box from y = 2.0 to 2.2, x = -6 to 6, 3 m high.
    pub const WALL_Y: f64 = 2.0;
    pub const WALL_THICKNESS: f64 = 0.2;
    pub const WALL_HALF_LENGTH: f64 = 6.0;
    pub const WALL_HEIGHT: f64 = 3.0;
    /// Stall posts (vertical pipes) at x = +-1.6 on the far side (y = 0.9), 1.3 m high.
    pub const POST_X: f64 = 1.6;
    pub const STALL_Y: f64 = 0.9;
    pub const POST_HEIGHT: f64 = 1.3;
    pub const POST_RADIUS: f64 = 0.05;
    /// Horizontal rails between the posts, at these heights.
    pub const RAIL_HEIGHTS: [f64; 2] = [0.5, 1.1];
    pub const RAIL_RADIUS: f64 = 0.04;
}

/// Adds the floor, the back wall and the stall bars.
pub fn add_barn(scene: &mut Scene) {
    use layout::*;
    scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
    scene.add(
        Shape::aabb(
            Vec3::new(-WALL_HALF_LENGTH, WALL_Y, 0.0),
            Vec3::new(WALL_HALF_LENGTH, WALL_Y + WALL_THICKNESS, WALL_HEIGHT),
        ),
        Label::Wall,
    );
    for x in [-POST_X, POST_X] {
        scene.add(
            Shape::Cylinder {
                a: Vec3::new(x, STALL_Y, 0.0),
                b: Vec3::new(x, STALL_Y, POST_HEIGHT),
                radius: POST_RADIUS,
            },
            Label::StallBar,
        );
    }
    for z in RAIL_HEIGHTS {
        scene.add(
            Shape::Cylinder {
                a: Vec3::new(-POST_X, STALL_Y, z),
                b: Vec3::new(POST_X, STALL_Y, z),
                radius: RAIL_RADIUS,
            },
            Label::StallBar,
        );
    }
}

/// Adds only the floor (a barn whose walls and bars are placed by the caller).
pub fn add_barn_free(scene: &mut Scene) {
    scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
}

/// Things in the barn besides the measured animal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Clutter {
    /// A second animal of the same species, 90 % of the size, standing behind the first
    /// (x = -2.4, nearer the wall), facing the other way.
    SecondAnimal,
    /// A person (1.75 m) standing in front of the animal's head, nearer the camera,
    /// x = 0.9, y = -1.3.
    Person,
    /// A feed bin (a 0.8 x 0.5 x 0.6 m box) behind the stall bars, x = 1.3 to 2.1,
    /// y = 1.0 to 1.5.
    FeedBin,
    /// A tubular gate (1.2 m long, 1.1 m high, four rails) on the camera's side of the
    /// animal, x = -2.4 to -1.2, y = -0.9.
    Gate,
    /// A round bale (1.2 m across, 1.2 m long, lying along y) at x = 1.9, y = 0.5.
    Bale,
}

impl Clutter {
    pub const ALL: [Clutter; 5] = [
        Clutter::SecondAnimal,
        Clutter::Person,
        Clutter::FeedBin,
        Clutter::Gate,
        Clutter::Bale,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Clutter::SecondAnimal => "second_animal",
            Clutter::Person => "person",
            Clutter::FeedBin => "feed_bin",
            Clutter::Gate => "gate",
            Clutter::Bale => "bale",
        }
    }
}

impl FromStr for Clutter {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Clutter::ALL
            .into_iter()
            .find(|c| c.name() == s.trim())
            .ok_or_else(|| {
                format!(
                    "'{s}' is not clutter: must be second_animal, person, feed_bin, gate or bale"
                )
            })
    }
}

/// Adds one piece of clutter; the second animal is of `species` and `dims` scaled.
pub fn add_clutter(scene: &mut Scene, clutter: Clutter, species: Species, dims: &AnimalDims) {
    match clutter {
        Clutter::SecondAnimal => {
            add_animal(
                scene,
                species,
                &dims.scaled(0.9),
                &Placement {
                    x: -2.4,
                    y: 0.35,
                    yaw_deg: 180.0,
                },
            );
        }
        Clutter::Person => add_person(scene, 0.9, -1.3, 1.0),
        Clutter::FeedBin => {
            scene.add(
                Shape::aabb(Vec3::new(1.3, 1.0, 0.0), Vec3::new(2.1, 1.5, 0.6)),
                Label::FeedBin,
            );
        }
        Clutter::Gate => add_gate(
            scene,
            Vec3::new(-2.4, -0.9, 0.0),
            Vec3::new(-1.2, -0.9, 0.0),
            1.1,
        ),
        Clutter::Bale => add_round_bale(scene, Vec3::new(1.9, 0.5, 0.6), Vec3::y(), 0.6, 1.2),
    }
}

/// A cattle crush (squeeze chute) around a standing animal: a side panel each side,
/// [`CRUSH_CLEARANCE_M`] beyond the barrel's widest point, running
/// [`CRUSH_OVERHANG_M`] past the barrel at both ends, each a post at either end and
/// rails at [`CRUSH_RAILS`] of the withers height. The rails cross the side cameras'
/// view of the flanks and the legs: the animal is seen in strips.
pub const CRUSH_CLEARANCE_M: f64 = 0.15;
/// How far the crush's panels run past the barrel at each end, metres.
pub const CRUSH_OVERHANG_M: f64 = 0.3;
/// Heights of the crush's rails, fractions of the withers height.
pub const CRUSH_RAILS: [f64; 3] = [0.3, 0.6, 0.9];
/// Radii of the crush's posts and rails, metres.
pub const CRUSH_POST_RADIUS_M: f64 = 0.05;
pub const CRUSH_RAIL_RADIUS_M: f64 = 0.035;

/// Adds a crush (see [`CRUSH_CLEARANCE_M`]) about the animal `dims` standing at
/// `placement`, labelled [`Label::StallBar`].
pub fn add_crush(scene: &mut Scene, dims: &AnimalDims, placement: &Placement) {
    let (sin, cos) = placement.yaw_deg.to_radians().sin_cos();
    // The animal's frame (x forward, y left) to the barn's.
    let at = |x: f64, y: f64, z: f64| {
        Vec3::new(
            placement.x + cos * x - sin * y,
            placement.y + sin * x + cos * y,
            z,
        )
    };
    let half = 0.5 * dims.body_length + CRUSH_OVERHANG_M;
    let top = CRUSH_RAILS[CRUSH_RAILS.len() - 1] * dims.withers_height;
    for side in [-1.0, 1.0] {
        let y = side * (0.5 * dims.body_width + CRUSH_CLEARANCE_M);
        for x in [-half, half] {
            scene.add(
                Shape::Cylinder {
                    a: at(x, y, 0.0),
                    b: at(x, y, top + CRUSH_POST_RADIUS_M),
                    radius: CRUSH_POST_RADIUS_M,
                },
                Label::StallBar,
            );
        }
        for f in CRUSH_RAILS {
            let z = f * dims.withers_height;
            scene.add(
                Shape::Cylinder {
                    a: at(-half, y, z),
                    b: at(half, y, z),
                    radius: CRUSH_RAIL_RADIUS_M,
                },
                Label::StallBar,
            );
        }
    }
}

/// Adds a person standing at `(x, y)` (feet on the floor, facing -x), 1.75 m tall at
/// `scale` 1 (every dimension scaled by `scale`).
pub fn add_person(scene: &mut Scene, x: f64, y: f64, scale: f64) {
    let s = scale;
    let leg = |dy: f64| Shape::Capsule {
        a: Vec3::new(x, y + s * dy, s * 0.06),
        b: Vec3::new(x, y + s * dy, s * 0.85),
        radius: s * 0.06,
    };
    scene.add(leg(0.1), Label::Person);
    scene.add(leg(-0.1), Label::Person);
    scene.add(
        Shape::ellipsoid(
            Vec3::new(x, y, s * 1.2),
            Vec3::new(s * 0.13, s * 0.22, s * 0.33),
            rot_z(0.0),
        ),
        Label::Person,
    );
    for dy in [0.27, -0.27] {
        scene.add(
            Shape::Capsule {
                a: Vec3::new(x, y + s * dy, s * 1.42),
                b: Vec3::new(x + s * 0.05, y + s * dy, s * 0.85),
                radius: s * 0.045,
            },
            Label::Person,
        );
    }
    scene.add(
        Shape::Sphere {
            center: Vec3::new(x, y, s * 1.64),
            radius: s * 0.11,
        },
        Label::Person,
    );
}

/// Adds a tubular gate standing on the floor from `a` to `b` (their z ignored):
/// two posts `height` high and four evenly spaced rails, pipes of 3 cm radius.
pub fn add_gate(scene: &mut Scene, a: Vec3, b: Vec3, height: f64) {
    let (a, b) = (Vec3::new(a.x, a.y, 0.0), Vec3::new(b.x, b.y, 0.0));
    let up = Vec3::new(0.0, 0.0, height);
    for p in [a, b] {
        scene.add(
            Shape::Cylinder {
                a: p,
                b: p + up,
                radius: 0.035,
            },
            Label::Gate,
        );
    }
    for k in 1..=4 {
        let z = Vec3::new(0.0, 0.0, height * (0.05 + 0.95 * f64::from(k) / 4.0) - 0.03);
        scene.add(
            Shape::Cylinder {
                a: a + z,
                b: b + z,
                radius: 0.03,
            },
            Label::Gate,
        );
    }
}

/// Adds a round bale: a cylinder of `radius`, `length` long along `axis` (unit),
/// centred at `center`.
pub fn add_round_bale(scene: &mut Scene, center: Vec3, axis: Vec3, radius: f64, length: f64) {
    let half = 0.5 * length * axis.normalize();
    scene.add(
        Shape::Cylinder {
            a: center - half,
            b: center + half,
            radius,
        },
        Label::Bale,
    );
}

/// The calibration scene's objects (barn frame): spheres of radius
/// [`CALIBRATION_SPHERE_RADIUS`] centred [`CALIBRATION_SPHERE_Z`] up and cubes of side
/// [`CALIBRATION_CUBE_SIDE`] on the floor, at these (x, y): seen from the default camera
/// (at y = -2.2 looking along +y) their front surfaces are 1.5, 2.0, 2.5 and 3.0 m
/// away along the camera's axis (y); `(x, y)` is the object's nearest side to the
/// camera (a sphere's centre is a radius farther).
pub const CALIBRATION_SPHERE_Z: f64 = 1.35;
pub const CALIBRATION_SPHERES: [[f64; 2]; 4] = [[-0.9, -0.7], [-0.3, -0.2], [0.3, 0.3], [0.9, 0.8]];
pub const CALIBRATION_SPHERE_RADIUS: f64 = 0.15;
pub const CALIBRATION_CUBES: [[f64; 2]; 4] = [[0.9, -0.7], [0.3, -0.2], [-0.3, 0.3], [-0.9, 0.8]];
pub const CALIBRATION_CUBE_SIDE: f64 = 0.3;

/// The calibration scene: the barn (floor, wall, stall bars) with the spheres and cubes
/// of known size at known places and no animal.
pub fn calibration_scene() -> Scene {
    let mut scene = Scene::new();
    add_barn(&mut scene);
    let h = 0.5 * CALIBRATION_CUBE_SIDE;
    for [x, y] in CALIBRATION_SPHERES {
        scene.add(
            Shape::Sphere {
                center: Vec3::new(x, y + CALIBRATION_SPHERE_RADIUS, CALIBRATION_SPHERE_Z),
                radius: CALIBRATION_SPHERE_RADIUS,
            },
            Label::Calibration,
        );
    }
    for [x, y] in CALIBRATION_CUBES {
        scene.add(
            Shape::aabb(
                Vec3::new(x - h, y, 0.0),
                Vec3::new(x + h, y + CALIBRATION_CUBE_SIDE, CALIBRATION_CUBE_SIDE),
            ),
            Label::Calibration,
        );
    }
    scene
}

/// Where the parts of the animal are along its body (fractions of `body_length`, body
/// frame x).
pub mod proportions {
    /// Front and hind leg positions.
    pub const FRONT_LEG_X: f64 = 0.27;
    pub const HIND_LEG_X: f64 = -0.30;
    /// Centres and half lengths of the forequarter and hindquarter ellipsoids.
    pub const FORE_X: f64 = 0.25;
    pub const FORE_HALF: f64 = 0.28;
    pub const HIND_X: f64 = -0.27;
    pub const HIND_HALF: f64 = 0.26;
    /// How far the back dips below the mean of withers and hip height, as a fraction of
    /// the withers height.
    pub const BACK_DIP: f64 = 0.02;
    /// x of the neck's base (inside the forequarter, in front of the withers).
    pub const NECK_BASE_X: f64 = 0.36;
    /// The head's back end at least this far forward (it hangs clear of the chest).
    pub const HEAD_X: f64 = 0.62;
    /// The neck's radius at most this fraction of the chest depth (`body_depth`), and
    /// its top this fraction of the depth below the withers.
    pub const NECK_MAX: f64 = 0.17;
    pub const NECK_TOP: f64 = 0.02;
}

/// How the trunk of a generated animal is built.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum Trunk {
    /// The union of three ellipsoids: forequarter, barrel, hindquarter.
    #[default]
    Ellipsoids,
    /// A loft of superellipse cross-sections along the body (see [`super::loft`]): a
    /// dorsal line with a withers hump, a dip, the hips and a sloping rump, a squarer
    /// section over the hips; a triangle mesh.
    Loft,
}

impl Trunk {
    pub const ALL: [Trunk; 2] = [Trunk::Ellipsoids, Trunk::Loft];

    pub fn name(self) -> &'static str {
        match self {
            Trunk::Ellipsoids => "ellipsoids",
            Trunk::Loft => "loft",
        }
    }
}

impl FromStr for Trunk {
    type Err = String;

    fn from_str(s: &str) -> Result<Self, String> {
        Trunk::ALL
            .into_iter()
            .find(|t| t.name() == s.trim())
            .ok_or_else(|| format!("'{s}' is not a trunk family: must be ellipsoids or loft"))
    }
}

/// What the animal model is built of beyond its [`AnimalDims`]: the trunk family and
/// the head's presence and turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AnimalStyle {
    pub trunk: Trunk,
    /// False: no head and no neck (a carcass-like trunk on legs, or a head hidden from
    /// every camera).
    pub head: bool,
    /// Head and neck turned to the animal's left about the neck's base, degrees
    /// (posture: looking sideways; negative: to the right).
    pub head_yaw_deg: f64,
}

impl Default for AnimalStyle {
    fn default() -> Self {
        AnimalStyle {
            trunk: Trunk::Ellipsoids,
            head: true,
            head_yaw_deg: 0.0,
        }
    }
}

/// Adds the animal (trunk: forequarter, barrel, hindquarter; head, neck, four legs) at
/// `placement`, and returns its [`Body`] for the ground truth.
pub fn add_animal(
    scene: &mut Scene,
    species: Species,
    dims: &AnimalDims,
    placement: &Placement,
) -> Body {
    add_styled_animal(scene, species, dims, &AnimalStyle::default(), placement)
}

/// The landmarks of the ellipsoid trunk.
fn ellipsoid_landmarks(dims: &AnimalDims) -> Landmarks {
    use proportions::*;
    let (l, w, d) = (dims.body_length, dims.body_width, dims.body_depth);
    let (hw, hh) = (dims.withers_height, dims.hip_height);
    let hind_depth = 0.85 * d;
    Landmarks {
        withers_x: FORE_X * l,
        hip_x: HIND_X * l,
        // Just behind the front legs.
        girth_x: FRONT_LEG_X * l - 2.0 * dims.leg_radius,
        // The point of shoulder: the forequarter's front-most point, below the neck.
        shoulder_z: hw - 0.5 * d,
        // The pin bones: the hindquarter's rear-most point.
        pin_z: hh - 0.5 * hind_depth,
        region_half_length: 0.06 * l,
        region_half_width: 0.25 * w,
    }
}

/// Adds the animal with the trunk family and head of `style` at `placement`, and
/// returns its [`Body`] for the ground truth. The head, neck and legs are the same
/// primitives whatever the trunk.
pub fn add_styled_animal(
    scene: &mut Scene,
    species: Species,
    dims: &AnimalDims,
    style: &AnimalStyle,
    placement: &Placement,
) -> Body {
    add_posed_animal(
        scene,
        species,
        dims,
        style,
        placement,
        &[Foot::default(); 4],
    )
}

/// [`add_styled_animal`] with each foot (in [`super::gait::LEGS`] order) moved from
/// under its hip by `feet` (a step of a [`super::gait::Gait`]); the leg runs straight
/// from the hip to the foot. Feet at their default stand the animal still.
pub fn add_posed_animal(
    scene: &mut Scene,
    species: Species,
    dims: &AnimalDims,
    style: &AnimalStyle,
    placement: &Placement,
    feet: &[Foot; 4],
) -> Body {
    use proportions::*;
    let turn = rot_z(placement.yaw_deg);
    let origin = Vec3::new(placement.x, placement.y, 0.0);
    let to_barn = |p: Vec3| origin + turn * p;
    let (l, w, d) = (dims.body_length, dims.body_width, dims.body_depth);
    let zc = dims.torso_center_height();
    let first = scene.objects().len();

    let mut landmarks = ellipsoid_landmarks(dims);
    match style.trunk {
        Trunk::Ellipsoids => {
            // The forequarter's top is the withers, the hindquarter's the hips; the
            // barrel carries the back, a little lower, and the belly.
            let (hw, hh) = (dims.withers_height, dims.hip_height);
            let back = 0.5 * (hw + hh) - BACK_DIP * hw;
            let hind_depth = 0.85 * d;
            let barrel_depth = 1.02 * d;
            let trunk = [
                (
                    Vec3::new(FORE_X * l, 0.0, hw - 0.5 * d),
                    Vec3::new(FORE_HALF * l, 0.46 * w, 0.5 * d),
                ),
                (
                    Vec3::new(0.0, 0.0, back - 0.5 * barrel_depth),
                    Vec3::new(0.5 * l, 0.5 * w, 0.5 * barrel_depth),
                ),
                (
                    Vec3::new(HIND_X * l, 0.0, hh - 0.5 * hind_depth),
                    Vec3::new(HIND_HALF * l, 0.5 * dims.rump_width, 0.5 * hind_depth),
                ),
            ];
            for (centre, semi) in trunk {
                scene.add(Shape::ellipsoid(to_barn(centre), semi, turn), Label::Torso);
            }
        }
        Trunk::Loft => {
            // Only non-finite dimensions fail here; the body then has no trunk and its
            // truth says so.
            if let Ok((mesh, lm)) = super::loft::animal_trunk(species, dims) {
                scene.add(
                    Shape::mesh(std::sync::Arc::new(mesh), turn, origin),
                    Label::Torso,
                );
                landmarks = lm;
            }
        }
    }

    if style.head {
        // The neck joins the trunk high, in front of the withers, and carries the head
        // clear of the chest: the point of shoulder (the front of the chest below the
        // neck, `shoulder_z`) stays on the visible surface whatever the head's pitch and
        // turn. The neck's round section is at most `NECK_MAX` of the chest depth across
        // and its top `NECK_TOP` of the depth below the withers, so its underside is
        // at least 0.14 depths above the trunk's mid-height; it ends at the back of the
        // head (the poll) or at the head's centre, whichever is higher.
        let neck_r = dims.neck_radius.min(NECK_MAX * d);
        let neck_base = Vec3::new(
            NECK_BASE_X * l,
            0.0,
            dims.withers_height - NECK_TOP * d - neck_r,
        );
        let yaw = rot_z(style.head_yaw_deg);
        let tilt = rot_y(dims.head_pitch_deg);
        let semi = Vec3::new(dims.head_length, dims.head_width, dims.head_height) * 0.5;
        let (s, c) = dims.head_pitch_deg.to_radians().sin_cos();
        let head_half_z = ((semi.x * s).powi(2) + (semi.z * c).powi(2)).sqrt();
        let straight = Vec3::new(
            HEAD_X * l + semi.x,
            0.0,
            dims.withers_height - head_half_z - 0.1 * dims.head_height,
        );
        let poll = straight + tilt * Vec3::new(-0.6 * semi.x, 0.0, 0.0);
        let neck_end = if poll.z > straight.z { poll } else { straight };
        let turned = |p: Vec3| {
            if style.head_yaw_deg == 0.0 {
                p
            } else {
                neck_base + yaw * (p - neck_base)
            }
        };
        scene.add(
            Shape::ellipsoid(to_barn(turned(straight)), semi, turn * yaw * tilt),
            Label::Head,
        );
        scene.add(
            Shape::Capsule {
                a: to_barn(neck_base),
                b: to_barn(turned(neck_end)),
                radius: neck_r,
            },
            Label::Neck,
        );
    }

    let r = dims.leg_radius;
    let mut foot = feet.iter();
    for x in [FRONT_LEG_X * l, HIND_LEG_X * l] {
        for side in [1.0, -1.0] {
            let y = side * (0.5 * w - 1.6 * r);
            let f = foot.next().copied().unwrap_or_default();
            scene.add(
                Shape::Capsule {
                    a: to_barn(Vec3::new(
                        x + f.forward_m,
                        y + side * dims.leg_spread,
                        r + f.lift_m,
                    )),
                    b: to_barn(Vec3::new(x, y, zc)),
                    radius: r,
                },
                Label::Leg,
            );
        }
    }

    Body {
        species,
        frame: BodyFrame {
            origin,
            yaw_deg: placement.yaw_deg,
        },
        landmarks,
        parts: (first..scene.objects().len()).collect(),
    }
}

/// The default scene: the barn (floor, wall, four stall bars, in that order) with one
/// animal (three trunk ellipsoids, head, neck, four legs).
pub fn barn_scene(dims: &AnimalDims, placement: &Placement) -> Scene {
    barn_with_animal(Species::Cattle, dims, placement).0
}

/// The barn with one animal, and that animal's [`Body`].
pub fn barn_with_animal(
    species: Species,
    dims: &AnimalDims,
    placement: &Placement,
) -> (Scene, Body) {
    barn_with_styled_animal(species, dims, &AnimalStyle::default(), placement)
}

/// The barn with one animal of the trunk family and head of `style`, and its [`Body`].
pub fn barn_with_styled_animal(
    species: Species,
    dims: &AnimalDims,
    style: &AnimalStyle,
    placement: &Placement,
) -> (Scene, Body) {
    let mut scene = Scene::new();
    add_barn(&mut scene);
    let body = add_styled_animal(&mut scene, species, dims, style, placement);
    (scene, body)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::shapes::Ray;

    /// Casts straight down on a 5 mm grid over the animal's footprint: the highest
    /// animal point is the withers, and nothing of the animal is higher.
    #[test]
    fn the_top_is_withers_or_hips_and_legs_reach_the_floor() {
        for species in Species::ALL {
            let dims = AnimalDims::of(species);
            let placement = Placement {
                x: 0.4,
                y: -0.1,
                yaw_deg: 20.0,
            };
            let mut scene = Scene::new();
            add_animal(&mut scene, species, &dims, &placement);
            let half = dims.body_length;
            let step = 0.005;
            let n = (2.0 * half / step) as i32;
            let mut top = f64::NEG_INFINITY;
            for i in 0..=n {
                for j in 0..=n {
                    let x = placement.x - half + f64::from(i) * step;
                    let y = placement.y - half + f64::from(j) * step;
                    let ray = Ray::new(Vec3::new(x, y, 5.0), -Vec3::z());
                    if let Some(hit) = scene.cast(&ray, 0.0, 10.0) {
                        top = top.max(ray.at(hit.t).z);
                    }
                }
            }
            let highest = dims.withers_height.max(dims.hip_height);
            assert!(top <= highest + 1e-9, "{species}: {top}");
            assert!(top > highest - 1e-4, "{species}: {top}");

            // Each leg's lowest point is on the floor.
            let legs: Vec<&Shape> = scene
                .objects()
                .iter()
                .filter(|o| o.label == Label::Leg)
                .map(|o| &o.shape)
                .collect();
            assert_eq!(legs.len(), 4);
            for leg in legs {
                let Shape::Capsule { a, radius, .. } = leg else {
                    panic!("legs are capsules");
                };
                assert!((a.z - radius).abs() < 1e-12);
                let up = Ray::new(Vec3::new(a.x, a.y, -1.0), Vec3::z());
                let t = leg.intersect(&up, 0.0, 10.0).expect("leg above its foot");
                assert!((up.at(t).z).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn calibration_objects_are_at_the_documented_ranges() {
        let scene = calibration_scene();
        let cam = Vec3::new(0.0, -2.2, 1.2);
        for ([x, y], want) in CALIBRATION_SPHERES.iter().zip([1.5, 2.0, 2.5, 3.0]) {
            // The nearest point of the sphere to the camera is `want` away, roughly
            // straight ahead: the centre minus the radius.
            let c = Vec3::new(*x, y + CALIBRATION_SPHERE_RADIUS, CALIBRATION_SPHERE_Z);
            let ray = Ray::new(cam, c - cam);
            let t = scene.cast(&ray, 0.0, 10.0).expect("sphere seen").t;
            let expect = (c - cam).norm() - CALIBRATION_SPHERE_RADIUS;
            assert!((t - expect).abs() < 1e-9);
            assert!((y - cam.y - want).abs() < 1e-12);
        }
        let n = scene
            .objects()
            .iter()
            .filter(|o| o.label == Label::Calibration)
            .count();
        assert_eq!(n, 8);
    }

    #[test]
    fn presets_and_seeded_variation() {
        for species in Species::ALL {
            let sizes: Vec<f64> = AnimalDims::presets(species)
                .iter()
                .map(|p| {
                    AnimalDims::preset(species, p)
                        .expect("known")
                        .withers_height
                })
                .collect();
            assert!(
                sizes.windows(2).all(|w| w[0] < w[1]),
                "{species}: {sizes:?}"
            );
            assert!(AnimalDims::preset(species, "unicorn").is_err());
        }
        assert_eq!(
            AnimalDims::preset(Species::Cattle, "cow"),
            Ok(AnimalDims::of(Species::Cattle))
        );
        let base = AnimalDims::of(Species::Cattle);
        assert_eq!(base.varied(0.0, 3), base);
        let a = base.varied(0.05, 3);
        assert_eq!(a, base.varied(0.05, 3));
        assert_ne!(a, base.varied(0.05, 4));
        // Within exp(+-2.5 * 0.05).
        let r = a.withers_height / base.withers_height;
        assert!(r > (-0.125f64).exp() && r < 0.125f64.exp() && r != 1.0);
    }

    #[test]
    fn species_sizes_and_names() {
        let cattle = AnimalDims::of(Species::Cattle);
        let sheep = AnimalDims::of(Species::Sheep);
        assert!((cattle.withers_height - 1.4).abs() < 1e-12);
        assert!((sheep.withers_height - 0.7).abs() < 1e-12);
        assert!((cattle.body_length - 2.0).abs() < 1e-12);
        assert!((sheep.body_length - 1.0).abs() < 1e-12);
        assert!((cattle.scaled(1.1).withers_height - 1.54).abs() < 1e-12);
        assert_eq!("Sheep".parse::<Species>(), Ok(Species::Sheep));
        assert!("horse".parse::<Species>().is_err());
        assert_eq!(Species::Cattle.to_string(), "cattle");
    }

    #[test]
    fn barn_has_floor_wall_and_bars() {
        let scene = barn_scene(&AnimalDims::of(Species::Cattle), &Placement::default());
        let count = |l: Label| scene.objects().iter().filter(|o| o.label == l).count();
        assert_eq!(count(Label::Floor), 1);
        assert_eq!(count(Label::Wall), 1);
        assert_eq!(count(Label::StallBar), 4);
        assert_eq!(
            count(Label::Torso) + count(Label::Head) + count(Label::Neck),
            5
        );
        // Seen from between the stall and the wall, below the upper rail, the first
        // thing is the far side of the torso, clear of the stall.
        let from_behind = Ray::new(Vec3::new(0.0, 1.5, 0.9), -Vec3::y());
        let hit = scene.cast(&from_behind, 0.0, 10.0).expect("animal");
        assert_eq!(scene.objects()[hit.object].label, Label::Torso);
        let y = from_behind.at(hit.t).y;
        assert!(y > 0.0 && y < layout::STALL_Y - layout::RAIL_RADIUS, "{y}");
    }
}
