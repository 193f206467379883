//! The simulated depth camera, transport-free, pure and seeded: the same parameters and
//! seed give the same frames, bit for bit.
//!
//! Layers, bottom up (each usable alone):
//! - [`rng`]: SplitMix64 and seed mixing (no external RNG crate, stable across
//!   platforms and releases);
//! - [`shapes`]: analytic primitives (plane, box, sphere, capsule, cylinder, ellipsoid)
//!   with exact ray intersections and signed distances;
//! - [`loft`]: lofted trunks (superellipse sections along the body), the second
//!   trunk family;
//! - [`mesh`]: triangle meshes with a BVH (exact ray/triangle hits), PLY and OBJ
//!   readers, placed in a scene as [`Shape::Mesh`];
//! - [`mesh_animal`]: an animal from a PLY/OBJ mesh and a sidecar of landmarks and
//!   trunk parts;
//! - [`gait`]: the walk (lateral sequence, stance and swing) that moves the legs of a
//!   walking animal;
//! - [`scene`]: labelled primitives and the nearest-hit ray caster;
//! - [`barn`]: the barn (floor, back wall, stall bars) and an animal (three-ellipsoid
//!   trunk, neck, head, legs) sized by species;
//! - [`model`]: the pinhole ToF camera (O3D303: 176 x 132 pixels, 60 x 45 degrees) and its
//!   pose in the barn;
//! - [`sensor`]: range limits, range noise `sigma = a + b * range^2`, dropout, range bias;
//! - [`render`]: one ray per pixel to an organized frame in the optical frame (x right,
//!   y down, z forward), NaN for no return, with the hit object of every pixel;
//! - [`sim`]: a configured simulator producing frame `i` on demand;
//! - [`truth`]: body measurements computed from the generated surface;
//! - [`driver`]: the `camera_driver` node (parameters, the simulated and the
//!   file-replay [`crate::node::Source`]).

pub mod barn;
pub mod driver;
pub mod gait;
pub mod loft;
pub mod mesh;
pub mod mesh_animal;
pub mod model;
pub mod render;
pub mod rng;
pub mod scene;
pub mod sensor;
pub mod shapes;
pub mod sim;
pub mod truth;

pub use barn::{AnimalDims, AnimalStyle, Placement, Species, Trunk};
pub use model::{CameraModel, Pose};
pub use render::{Frame, Renderer, NO_HIT};
pub use scene::{Hit, Label, Object, Scene};
pub use sensor::SensorModel;
pub use shapes::{Ray, Shape, Vec3};
pub use sim::{SimConfig, Simulator};
pub use truth::{Body, BodyFrame, Landmarks, Truth};
