//! The simulated camera: a scene, a camera model and pose, a sensor model and a seed,
//! producing frame after frame.

use super::barn::{
    add_barn, add_clutter, add_posed_animal, AnimalDims, AnimalStyle, Clutter, Placement, Species,
};
use super::gait::{Foot, Gait};
use super::mesh_animal::{add_mesh_animal, MeshAnimal};
use super::model::{CameraModel, Pose};
use super::render::{Frame, Renderer};
use super::rng::mix;
use super::scene::Scene;
use super::sensor::SensorModel;
use super::shapes::Vec3;
use super::truth::{self, Body, Truth, TruthError};
use std::sync::Arc;

/// Default camera position in the barn frame: 2.2 m to the side of the animal (which
/// stands at the origin), 1.2 m high.
pub const DEFAULT_CAMERA_POSITION: [f64; 3] = [0.0, -2.2, 1.2];
/// Default camera yaw: looking across the barn (+y) at the animal's side.
pub const DEFAULT_CAMERA_YAW_DEG: f64 = 90.0;

/// Everything that defines a simulated camera.
#[derive(Debug, Clone, PartialEq)]
pub struct SimConfig {
    pub camera: CameraModel,
    pub pose: Pose,
    pub sensor: SensorModel,
    pub species: Species,
    pub dims: AnimalDims,
    /// The trunk family and head of the generated animal.
    pub style: AnimalStyle,
    /// A mesh animal rendered instead of the generated one (`dims` and `style` then
    /// unused, except by clutter).
    pub mesh: Option<Arc<MeshAnimal>>,
    /// Where the animal stands at time 0.
    pub placement: Placement,
    /// Walking speed along its heading, m/s (0: standing still).
    pub speed_mps: f64,
    /// How the legs move while the animal walks (`None`: they stay as standing, the
    /// animal glides; a mesh animal's legs never move). Unused at speed 0.
    pub gait: Option<Gait>,
    /// Frame rate, Hz: frame `i` is at time `i / rate_hz`.
    pub rate_hz: f64,
    /// Other things in the barn.
    pub clutter: Vec<Clutter>,
    /// The calibration scene instead of the barn with an animal.
    pub calibration: bool,
    pub seed: u64,
}

impl SimConfig {
    /// An O3D303 at the default pose looking at an animal of `species` at the origin.
    pub fn new(species: Species) -> SimConfig {
        let [x, y, z] = DEFAULT_CAMERA_POSITION;
        SimConfig {
            camera: CameraModel::o3d303(),
            pose: Pose::from_yaw_pitch_roll(Vec3::new(x, y, z), DEFAULT_CAMERA_YAW_DEG, 0.0, 0.0),
            sensor: SensorModel::default(),
            species,
            dims: AnimalDims::of(species),
            style: AnimalStyle::default(),
            mesh: None,
            placement: Placement::default(),
            speed_mps: 0.0,
            gait: None,
            rate_hz: 25.0,
            clutter: Vec::new(),
            calibration: false,
            seed: 0,
        }
    }
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig::new(Species::Cattle)
    }
}

/// Renders the frames of one simulated camera. Frame `i` depends only on the
/// configuration and `i` (its noise stream is `mix(seed, i)`), so frames can be
/// rendered in any order and always come out the same.
#[derive(Debug, Clone)]
pub struct Simulator {
    renderer: Renderer,
    scene: Scene,
    config: SimConfig,
    /// The measured animal, when the scene has one.
    body: Option<Body>,
}

impl Simulator {
    /// The barn scene with the configured animal and clutter.
    pub fn new(config: SimConfig) -> Simulator {
        if config.calibration {
            return Simulator::with_scene(config, super::barn::calibration_scene());
        }
        let (scene, body) = barn_scene_at(&config, &config.placement, &[Foot::default(); 4]);
        let mut sim = Simulator::with_scene(config, scene);
        sim.body = Some(body);
        sim
    }

    /// True when the animal walks (the scene changes from frame to frame).
    pub fn is_moving(&self) -> bool {
        self.body.is_some() && self.config.speed_mps != 0.0
    }

    /// Where the animal stands at frame `index`: `speed_mps * index / rate_hz` along its
    /// heading from the configured placement.
    pub fn placement_at(&self, index: u64) -> Placement {
        let p = self.config.placement;
        if !self.is_moving() {
            return p;
        }
        let d = self.config.speed_mps * index as f64 / self.config.rate_hz;
        let (s, c) = super::shapes::sin_cos_deg(p.yaw_deg);
        Placement {
            x: p.x + d * c,
            y: p.y + d * s,
            ..p
        }
    }

    /// Where the feet are at frame `index` (in [`super::gait::LEGS`] order): the gait's
    /// step after the distance walked, or under the hips when the animal stands or has
    /// no gait.
    pub fn feet_at(&self, index: u64) -> [Foot; 4] {
        match (&self.config.gait, self.is_moving()) {
            (Some(gait), true) => {
                gait.feet(self.config.speed_mps * index as f64 / self.config.rate_hz)
            }
            _ => [Foot::default(); 4],
        }
    }

    /// The scene and the animal at frame `index` (the fixed scene when nothing moves).
    fn scene_at(&self, index: u64) -> std::borrow::Cow<'_, Scene> {
        if self.is_moving() {
            std::borrow::Cow::Owned(
                barn_scene_at(
                    &self.config,
                    &self.placement_at(index),
                    &self.feet_at(index),
                )
                .0,
            )
        } else {
            std::borrow::Cow::Borrowed(&self.scene)
        }
    }

    /// A simulator over any scene (the animal fields of `config` are then unused).
    pub fn with_scene(config: SimConfig, scene: Scene) -> Simulator {
        Simulator {
            renderer: Renderer::new(config.camera),
            scene,
            config,
            body: None,
        }
    }

    /// The measured animal (`None` for a scene given to [`Simulator::with_scene`]).
    pub fn body(&self) -> Option<&Body> {
        self.body.as_ref()
    }

    /// The ground truth of frame `index`'s animal, measured on its surface (`None`
    /// without an animal).
    pub fn truth(&self, index: u64) -> Option<Result<Truth, TruthError>> {
        self.body.as_ref()?;
        if self.is_moving() {
            let (scene, body) = barn_scene_at(
                &self.config,
                &self.placement_at(index),
                &self.feet_at(index),
            );
            Some(truth::measure(&scene, &body))
        } else {
            self.body.as_ref().map(|b| truth::measure(&self.scene, b))
        }
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// Frame `index`.
    pub fn frame(&self, index: u64) -> Frame {
        self.renderer.render(
            &self.scene_at(index),
            &self.config.pose,
            &self.config.sensor,
            mix(self.config.seed, index),
        )
    }
}

/// The barn with the configured animal at `placement` with its feet at `feet`, then the
/// clutter (the measured animal's primitives come before any clutter's).
fn barn_scene_at(config: &SimConfig, placement: &Placement, feet: &[Foot; 4]) -> (Scene, Body) {
    let (mut scene, body) = match &config.mesh {
        Some(animal) => {
            let mut scene = Scene::new();
            add_barn(&mut scene);
            let body = add_mesh_animal(&mut scene, config.species, animal, placement);
            (scene, body)
        }
        None => {
            let mut scene = Scene::new();
            add_barn(&mut scene);
            let body = add_posed_animal(
                &mut scene,
                config.species,
                &config.dims,
                &config.style,
                placement,
                feet,
            );
            (scene, body)
        }
    };
    for c in &config.clutter {
        add_clutter(&mut scene, *c, config.species, &config.dims);
    }
    (scene, body)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::scene::Label;
    use crate::camera::shapes::Shape;

    #[test]
    fn frames_depend_on_seed_and_index_only() {
        let mut config = SimConfig::new(Species::Cattle);
        config.seed = 7;
        // Frames hold NaNs, so compare bits.
        let bits =
            |f: Frame| -> Vec<u32> { f.points.iter().flatten().map(|v| v.to_bits()).collect() };
        let a = Simulator::new(config.clone());
        let b = Simulator::new(config.clone());
        assert_eq!(bits(a.frame(2)), bits(b.frame(2)));
        assert_ne!(bits(a.frame(2)), bits(a.frame(3)));
        config.seed = 8;
        assert_ne!(bits(Simulator::new(config).frame(2)), bits(a.frame(2)));
        let f = a.frame(0);
        assert_eq!((f.width, f.height), (176, 132));
        let cloud = f.into_cloud().expect("grid");
        assert!(cloud.is_organized());
        assert_eq!((cloud.width(), cloud.height()), (176, 132));
    }

    #[test]
    fn a_walking_animal_moves_and_its_truth_stays() {
        let mut config = SimConfig::new(Species::Cattle);
        config.speed_mps = 1.0;
        config.rate_hz = 10.0;
        config.placement = Placement {
            x: -1.0,
            y: 0.0,
            yaw_deg: 0.0,
        };
        let sim = Simulator::new(config);
        assert!(sim.is_moving());
        assert!((sim.placement_at(5).x - (-0.5)).abs() < 1e-12);
        let t0 = sim.truth(0).expect("animal").expect("measures");
        let t5 = sim.truth(5).expect("animal").expect("measures");
        assert!((t5.withers.x - t0.withers.x - 0.5).abs() < 1e-9);
        assert!((t5.heart_girth - t0.heart_girth).abs() < 1e-9);
        let bits =
            |f: Frame| -> Vec<u32> { f.points.iter().flatten().map(|v| v.to_bits()).collect() };
        // Different scenes: the noise-free frames differ too.
        let mut still = sim.config().clone();
        still.sensor = SensorModel::ideal(8.0);
        let ideal = Simulator::new(still);
        assert_ne!(bits(ideal.frame(0)), bits(ideal.frame(5)));
    }

    #[test]
    fn a_walking_gait_swings_the_legs_and_keeps_the_trunk_truth() {
        let mut config = SimConfig::new(Species::Cattle);
        config.speed_mps = 1.0;
        config.rate_hz = 10.0;
        config.placement.x = -1.0;
        let gliding = Simulator::new(config.clone());
        config.gait = Some(Gait::walk(&config.dims));
        let walking = Simulator::new(config.clone());
        assert_eq!(gliding.feet_at(3), [Foot::default(); 4]);
        let legs = |sim: &Simulator, i: u64| -> Vec<Shape> {
            sim.scene_at(i)
                .objects()
                .iter()
                .filter(|o| o.label == Label::Leg)
                .map(|o| o.shape.clone())
                .collect()
        };
        for i in [0, 3, 7] {
            let feet = walking.feet_at(i);
            assert!(feet.iter().any(|f| f.forward_m.abs() > 0.05), "frame {i}");
            assert_ne!(legs(&walking, i), legs(&gliding, i));
            // The truth is measured on the trunk: the same as the gliding animal's.
            let a = walking.truth(i).expect("animal").expect("measures");
            let b = gliding.truth(i).expect("animal").expect("measures");
            assert_eq!(a, b, "frame {i}");
        }
        // Feet on the floor stay put on the barn floor from frame to frame.
        let foot_x = |sim: &Simulator, i: u64, leg: usize| -> f64 {
            sim.placement_at(i).x + sim.feet_at(i)[leg].forward_m
        };
        let mut planted = 0;
        for i in 0..20 {
            for leg in 0..4 {
                let (a, b) = (walking.feet_at(i)[leg], walking.feet_at(i + 1)[leg]);
                if a.lift_m == 0.0 && b.lift_m == 0.0 && b.forward_m < a.forward_m {
                    let slip = foot_x(&walking, i + 1, leg) - foot_x(&walking, i, leg);
                    assert!(slip.abs() < 1e-9, "leg {leg} slips {slip} at frame {i}");
                    planted += 1;
                }
            }
        }
        assert!(planted > 20);
        // Standing still, the gait changes nothing: the frames are those of no gait.
        config.speed_mps = 0.0;
        let still = Simulator::new(config.clone());
        config.gait = None;
        let plain = Simulator::new(config);
        let bits =
            |f: Frame| -> Vec<u32> { f.points.iter().flatten().map(|v| v.to_bits()).collect() };
        assert_eq!(bits(still.frame(4)), bits(plain.frame(4)));
    }

    #[test]
    fn clutter_is_in_the_scene_but_not_in_the_truth() {
        let plain = Simulator::new(SimConfig::new(Species::Sheep));
        let mut config = SimConfig::new(Species::Sheep);
        config.clutter = Clutter::ALL.to_vec();
        let busy = Simulator::new(config);
        assert!(busy.scene().objects().len() > plain.scene().objects().len() + 10);
        let a = plain.truth(0).expect("animal").expect("measures");
        let b = busy.truth(0).expect("animal").expect("measures");
        assert_eq!(a, b);
        for label in [Label::Person, Label::FeedBin, Label::Gate, Label::Bale] {
            assert!(busy.scene().objects().iter().any(|o| o.label == label));
        }
    }
}
