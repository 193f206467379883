//! Simulated, labelled clusters: cluttered barn scenes rendered by the simulated ToF
//! camera, filtered and segmented as the pipeline does, each cluster labelled with what
//! it truly is. The default library is built from these (`vfh_library build --sim`), and
//! the classifier is evaluated on others (`vfh_library confusion`).
//!
//! A scene ([`draw`], deterministic by `(seed, index)`): one animal of the species (a
//! build, individual variation, head pitch and turn, legs apart: the accuracy cases of
//! [`crate::accuracy::case_of`], either trunk family), the camera anywhere around it
//! (azimuth 0-360 degrees, 2.4-4 body scales away, 0.8-2 m high, looking at it), and one
//! to four negatives placed in view without touching the animal: a wall segment, a
//! gate, stall bars, a person, a round or a square bale, a feed bin, or a second animal
//! of the species standing behind the first and partly hidden by it. Often a barn wall
//! behind the animal.
//!
//! Labels: every point of a cluster is put back into the barn frame and given the class of
//! the nearest scene object; the cluster takes the majority class (`animal` for the
//! measured animal (its largest cluster; `animal_part` for pieces split off it),
//! `occluded_animal` for the second one, the clutter's own names, `floor`
//! for floor remnants).
//!
//! How much of the animal the clutter hides: [`visible_share`] (the animal's pixels in
//! the scene against its pixels in the same view without the clutter).

use crate::accuracy::{case_of, chain, Case};
use crate::camera::barn::{add_barn_free, add_gate, add_person, add_round_bale};
use crate::camera::mesh_animal::{add_mesh_animal, MeshAnimal};
use crate::camera::rng::{mix, SplitMix64};
use crate::camera::AnimalDims;
use crate::camera::{
    barn::add_styled_animal, CameraModel, Label, Pose, Renderer, Scene, SensorModel, Shape,
    Species, Trunk, Vec3,
};
use crate::cloud::Cloud;
use crate::segment::{clusters_cloud, segment, SegmentParams};

/// How a scene was drawn (for the library's `source` and `view` columns).
#[derive(Clone, Debug)]
pub struct SceneDraw {
    /// The animal.
    pub case: Case,
    /// The camera.
    pub pose: Pose,
    /// Azimuth of the camera around the animal (degrees, 0: in front of its head),
    /// pitch (degrees down) and distance (m).
    pub azimuth_deg: f64,
    /// Camera pitch, degrees down.
    pub pitch_deg: f64,
    /// Horizontal distance from the animal, metres.
    pub distance_m: f64,
    /// The negatives, by class name.
    pub negatives: Vec<&'static str>,
    /// The scene.
    pub scene: Scene,
    /// Class of each scene object.
    pub classes: Vec<&'static str>,
    /// Seed of the camera noise.
    pub noise_seed: u64,
}

impl SceneDraw {
    /// `azimuth=.. pitch=.. distance=..` for the library's view column.
    pub fn view(&self) -> String {
        format!(
            "azimuth={:.0},pitch={:.0},distance={:.2}",
            self.azimuth_deg, self.pitch_deg, self.distance_m
        )
    }
}

/// One segmented cluster and what it truly is.
#[derive(Clone, Debug)]
pub struct TruthCluster {
    /// The segmenter's label.
    pub label: u32,
    /// The majority class of its points.
    pub class: &'static str,
    /// The share of its points of that class.
    pub purity: f64,
    /// Species for `animal` and `occluded_animal`.
    pub species: Option<Species>,
    /// Number of points.
    pub len: usize,
}

/// A rendered, filtered, segmented scene.
#[derive(Clone, Debug)]
pub struct SimFrame {
    /// The segmenter's output (ground frame, `label` field).
    pub clusters: Cloud,
    /// The truth of each cluster, by label.
    pub truth: Vec<TruthCluster>,
    /// The camera's optical centre in the ground frame.
    pub viewpoint: [f32; 3],
}

fn uniform(rng: &mut SplitMix64, lo: f64, hi: f64) -> f64 {
    lo + (hi - lo) * rng.next_f64()
}

/// The negatives a scene may hold, by class name.
pub const NEGATIVES: [&str; 8] = [
    "wall",
    "gate",
    "stall_bar",
    "person",
    "bale",
    "square_bale",
    "feed_bin",
    "occluded_animal",
];

/// Draws scene `index` of `species` with the `trunk` family from `seed`.
pub fn draw(species: Species, trunk: Trunk, seed: u64, index: u64) -> SceneDraw {
    draw_with(species, trunk, None, seed, index)
}

/// Draws scene `index` from `seed` with a mesh animal (e.g. `dairy_cow.ply`, see
/// [`crate::camera::mesh_animal`]) instead of the generated one: its own shape, scaled
/// 0.85-1.08 and varied (4 %) like the generated builds; the camera, the clutter and the
/// second animal (a generated one) are drawn as for [`draw`], from other seeds.
pub fn draw_mesh(
    species: Species,
    mesh: &MeshAnimal,
    base: &AnimalDims,
    seed: u64,
    index: u64,
) -> SceneDraw {
    draw_with(species, Trunk::Ellipsoids, Some((mesh, base)), seed, index)
}

fn draw_with(
    species: Species,
    trunk: Trunk,
    mesh: Option<(&MeshAnimal, &AnimalDims)>,
    seed: u64,
    index: u64,
) -> SceneDraw {
    // The two trunk families (and the mesh animal) get different animals and scenes.
    let index = if mesh.is_some() {
        mix(index, 0x3e54)
    } else {
        2 * index + trunk as u64
    };
    let mut case = case_of(species, trunk, seed, index);
    let mut rng = SplitMix64::new(mix(mix(seed, index), 0xc1a55 + species as u64));
    let mut scene = Scene::new();
    let mut classes: Vec<&'static str> = Vec::new();
    let tag = |scene: &Scene, classes: &mut Vec<&'static str>, class: &'static str| {
        classes.resize(scene.objects().len(), class);
    };
    add_barn_free(&mut scene);
    tag(&scene, &mut classes, "floor");
    match mesh {
        Some((animal, base)) => {
            let dims = base
                .scaled(uniform(&mut rng, 0.85, 1.08))
                .varied(0.04, rng.next_u64());
            let factors = Vec3::new(
                dims.body_length / base.body_length,
                dims.body_width / base.body_width,
                dims.withers_height / base.withers_height,
            );
            // Stretching a loaded mesh only fails on non-finite factors.
            let animal = animal.stretched(factors).unwrap_or_else(|_| animal.clone());
            case.build = "mesh";
            case.dims = dims;
            add_mesh_animal(&mut scene, species, &animal, &case.placement);
        }
        None => {
            add_styled_animal(
                &mut scene,
                species,
                &case.dims,
                &case.style,
                &case.placement,
            );
        }
    }
    tag(&scene, &mut classes, "animal");
    let dims = &case.dims;
    let size = (dims.withers_height / 1.4).max(0.6);
    let centre = Vec3::new(case.placement.x, case.placement.y, 0.0);
    let heading = case.placement.yaw_deg.to_radians();

    // The camera around the animal, looking at it.
    let azimuth_deg = uniform(&mut rng, 0.0, 360.0);
    let distance_m = size * uniform(&mut rng, 2.4, 4.0);
    let height = uniform(&mut rng, 0.8, 2.0).max(0.6 * dims.withers_height);
    let az = heading + azimuth_deg.to_radians();
    let position = centre + Vec3::new(az.cos(), az.sin(), 0.0) * distance_m + Vec3::z() * height;
    let look_yaw = (az + std::f64::consts::PI).to_degrees() + uniform(&mut rng, -6.0, 6.0);
    let aim = 0.5 * dims.withers_height;
    let pitch_deg = ((height - aim).atan2(distance_m).to_degrees() + uniform(&mut rng, -4.0, 4.0))
        .clamp(0.0, 28.0);
    let pose = Pose::from_yaw_pitch_roll(position, look_yaw, pitch_deg, 0.0);

    // Where the animal is, in its own frame: x along it (head at +x), y across.
    let half_l = 0.5 * dims.body_length;
    let half_w = 0.5 * dims.body_width + 0.15;
    let front = half_l + 0.55 * dims.body_length;
    let clear = 0.35;
    let touches_animal = |p: Vec3, radius: f64| -> bool {
        let d = p - centre;
        let (c, s) = (heading.cos(), heading.sin());
        let (x, y) = (c * d.x + s * d.y, -s * d.x + c * d.y);
        let (m, r) = (clear + radius, 0.0);
        let _ = r;
        x > -half_l - m && x < front + m && y.abs() < half_w + m
    };
    let view_dir = Vec3::new(-az.cos(), -az.sin(), 0.0);
    let across = Vec3::new(-view_dir.y, view_dir.x, 0.0);

    // Often a wall behind the animal, perpendicular to the barn axis nearest the view.
    if rng.next_f64() < 0.6 {
        let back = centre
            + view_dir
                * (half_w.max(
                    half_l
                        * view_dir
                            .dot(&Vec3::new(heading.cos(), heading.sin(), 0.0))
                            .abs(),
                ) + uniform(&mut rng, 1.2, 2.5));
        let along_x = view_dir.y.abs() > view_dir.x.abs();
        let half = uniform(&mut rng, 2.0, 4.0);
        let h = uniform(&mut rng, 2.0, 3.0);
        let (min, max) = if along_x {
            let y0 = back.y + 0.1 * view_dir.y.signum();
            (
                Vec3::new(back.x - half, y0.min(y0 + 0.2 * view_dir.y.signum()), 0.0),
                Vec3::new(back.x + half, y0.max(y0 + 0.2 * view_dir.y.signum()), h),
            )
        } else {
            let x0 = back.x;
            (
                Vec3::new(x0.min(x0 + 0.2 * view_dir.x.signum()), back.y - half, 0.0),
                Vec3::new(x0.max(x0 + 0.2 * view_dir.x.signum()), back.y + half, h),
            )
        };
        scene.add(Shape::aabb(min, max), Label::Wall);
        tag(&scene, &mut classes, "wall");
    }

    let mut negatives = Vec::new();
    let count = 1 + (rng.next_u64() % 4) as usize;
    for _ in 0..count {
        let kind = NEGATIVES[(rng.next_u64() % NEGATIVES.len() as u64) as usize];
        if kind == "occluded_animal" {
            let other = case_of(species, trunk, mix(seed, 0x0cc1), index);
            let behind = half_w + 0.5 * other.dims.body_width + uniform(&mut rng, 0.5, 1.2);
            let p = centre
                + view_dir * behind
                + across * (dims.body_length * uniform(&mut rng, -0.45, 0.45));
            let mut placement = other.placement;
            placement.x = p.x;
            placement.y = p.y;
            placement.yaw_deg = uniform(&mut rng, 0.0, 360.0);
            let mut odims = other.dims;
            let scale = uniform(&mut rng, 0.85, 1.05);
            odims = odims.scaled(scale);
            add_styled_animal(&mut scene, species, &odims, &other.style, &placement);
            tag(&scene, &mut classes, "occluded_animal");
            negatives.push(kind);
            continue;
        }
        let radius = match kind {
            "wall" => 1.2,
            "gate" => 0.8,
            "stall_bar" => 1.0,
            "person" => 0.35,
            "bale" => 0.7,
            "square_bale" => 0.7,
            _ => 0.6,
        };
        // A place in view, away from the camera and the animal.
        let mut spot = None;
        for _ in 0..30 {
            let bearing = look_yaw.to_radians() + uniform(&mut rng, -0.45, 0.45);
            let r = uniform(&mut rng, 1.0, distance_m + 2.5);
            let p = Vec3::new(position.x, position.y, 0.0)
                + Vec3::new(bearing.cos(), bearing.sin(), 0.0) * r;
            if r > radius + 0.6 && !touches_animal(p, radius) {
                spot = Some(p);
                break;
            }
        }
        let Some(p) = spot else { continue };
        let yaw = uniform(&mut rng, 0.0, std::f64::consts::PI);
        let dir = Vec3::new(yaw.cos(), yaw.sin(), 0.0);
        match kind {
            "wall" => {
                let half = uniform(&mut rng, 0.6, 1.2);
                let h = uniform(&mut rng, 1.2, 2.5);
                let (hx, hy) = if rng.next_f64() < 0.5 {
                    (half, 0.1)
                } else {
                    (0.1, half)
                };
                scene.add(
                    Shape::aabb(
                        Vec3::new(p.x - hx, p.y - hy, 0.0),
                        Vec3::new(p.x + hx, p.y + hy, h),
                    ),
                    Label::Wall,
                );
            }
            "gate" => {
                let half = uniform(&mut rng, 0.5, 0.8);
                add_gate(
                    &mut scene,
                    p - dir * half,
                    p + dir * half,
                    uniform(&mut rng, 0.9, 1.4),
                );
            }
            "stall_bar" => {
                let half = uniform(&mut rng, 0.6, 1.0);
                let (a, b) = (p - dir * half, p + dir * half);
                let h = uniform(&mut rng, 1.0, 1.4);
                for q in [a, b] {
                    scene.add(
                        Shape::Cylinder {
                            a: q,
                            b: q + Vec3::z() * h,
                            radius: 0.05,
                        },
                        Label::StallBar,
                    );
                }
                for z in [0.45 * h, 0.85 * h] {
                    scene.add(
                        Shape::Cylinder {
                            a: a + Vec3::z() * z,
                            b: b + Vec3::z() * z,
                            radius: 0.04,
                        },
                        Label::StallBar,
                    );
                }
            }
            "person" => add_person(&mut scene, p.x, p.y, uniform(&mut rng, 0.9, 1.1)),
            "bale" => {
                let r = uniform(&mut rng, 0.5, 0.75);
                if rng.next_f64() < 0.7 {
                    add_round_bale(
                        &mut scene,
                        p + Vec3::z() * r,
                        dir,
                        r,
                        uniform(&mut rng, 1.0, 1.5),
                    );
                } else {
                    add_round_bale(
                        &mut scene,
                        p,
                        Vec3::z(),
                        r,
                        2.0 * uniform(&mut rng, 0.5, 0.75),
                    );
                }
            }
            "square_bale" => {
                let (a, b, c) = (
                    uniform(&mut rng, 0.4, 1.2),
                    uniform(&mut rng, 0.4, 0.6),
                    uniform(&mut rng, 0.35, 1.0),
                );
                let (hx, hy) = if rng.next_f64() < 0.5 { (a, b) } else { (b, a) };
                scene.add(
                    Shape::aabb(
                        Vec3::new(p.x - 0.5 * hx, p.y - 0.5 * hy, 0.0),
                        Vec3::new(p.x + 0.5 * hx, p.y + 0.5 * hy, c),
                    ),
                    Label::Bale,
                );
            }
            _ => {
                let (a, b, c) = (
                    uniform(&mut rng, 0.5, 1.2),
                    uniform(&mut rng, 0.4, 0.7),
                    uniform(&mut rng, 0.4, 0.9),
                );
                scene.add(
                    Shape::aabb(
                        Vec3::new(p.x - 0.5 * a, p.y - 0.5 * b, 0.0),
                        Vec3::new(p.x + 0.5 * a, p.y + 0.5 * b, c),
                    ),
                    Label::FeedBin,
                );
            }
        }
        let class = if kind == "square_bale" { "bale" } else { kind };
        tag(&scene, &mut classes, class);
        negatives.push(class);
    }
    SceneDraw {
        noise_seed: rng.next_u64(),
        case,
        pose,
        azimuth_deg,
        pitch_deg,
        distance_m,
        negatives,
        scene,
        classes,
    }
}

/// How much of the measured animal the clutter leaves in view: the camera's pixels whose
/// ray first meets the animal, over those of the same view of the floor and the animal
/// alone (1: nothing stands in front of it; 0: hidden, or out of view altogether).
pub fn visible_share(d: &SceneDraw) -> f64 {
    let renderer = Renderer::new(CameraModel::o3d303());
    let animal_pixels = |scene: &Scene, classes: &[&str]| -> usize {
        renderer
            .render(scene, &d.pose, &SensorModel::default(), d.noise_seed)
            .objects
            .iter()
            .filter(|&&o| classes.get(o as usize) == Some(&"animal"))
            .count()
    };
    let mut alone = Scene::new();
    let mut classes = Vec::new();
    for (o, class) in d.scene.objects().iter().zip(&d.classes) {
        if matches!(*class, "floor" | "animal") {
            alone.add(o.shape.clone(), o.label);
            classes.push(*class);
        }
    }
    let whole = animal_pixels(&alone, &classes);
    if whole == 0 {
        return 0.0;
    }
    animal_pixels(&d.scene, &d.classes) as f64 / whole as f64
}

/// Renders, filters (the pipeline's chain: crop, statistical outlier removal, 3 cm
/// voxels) and segments a scene, and labels its clusters.
pub fn simulate(d: &SceneDraw) -> Result<SimFrame, String> {
    let renderer = Renderer::new(CameraModel::o3d303());
    let raw = renderer
        .render(&d.scene, &d.pose, &SensorModel::default(), d.noise_seed)
        .into_cloud()
        .map_err(|e| e.to_string())?
        .with_header("camera_optical_frame", 0);
    let filtered = chain((d.distance_m + 3.5) as f32)
        .apply(&raw)
        .map_err(|e| e.to_string())?;
    let seg = segment(&filtered, &SegmentParams::default()).map_err(|e| e.to_string())?;
    let clusters = clusters_cloud(&filtered, &seg, "ground").map_err(|e| e.to_string())?;
    let camera_from_ground = seg.ground_from_camera.inverse();
    let eye = seg.ground_from_camera * nalgebra::Point3::origin();
    let labels = clusters
        .field("label")
        .map(|f| f.to_u32_vec())
        .ok_or("the clusters have no label field")?;
    let n_clusters = seg.clusters.len();
    let mut votes = vec![std::collections::BTreeMap::<&'static str, usize>::new(); n_clusters];
    for (p, &l) in clusters.points().iter().zip(&labels) {
        let g = nalgebra::Point3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
        let c = camera_from_ground * g;
        let barn = d.pose.to_barn(&Vec3::new(c.x, c.y, c.z));
        let class = d
            .scene
            .distance(&barn)
            .map(|(_, i)| d.classes[i])
            .unwrap_or("unknown");
        *votes[l as usize].entry(class).or_default() += 1;
    }
    let mut truth: Vec<TruthCluster> = votes
        .iter()
        .enumerate()
        .map(|(label, v)| {
            let len: usize = v.values().sum();
            let (class, n) = v
                .iter()
                .max_by_key(|(_, n)| **n)
                .map(|(c, n)| (*c, *n))
                .unwrap_or(("unknown", 0));
            TruthCluster {
                label: label as u32,
                class,
                purity: n as f64 / len.max(1) as f64,
                species: matches!(class, "animal" | "occluded_animal").then_some(d.case.species),
                len,
            }
        })
        .collect();
    // The animal is its largest cluster; the others are parts of it (a leg, the head)
    // split off by the segmenter, to be rejected.
    let main = truth
        .iter()
        .enumerate()
        .filter(|(_, t)| t.class == "animal")
        .max_by_key(|(_, t)| t.len)
        .map(|(i, _)| i);
    for (i, t) in truth.iter_mut().enumerate() {
        if t.class == "animal" && Some(i) != main {
            t.class = "animal_part";
        }
    }
    Ok(SimFrame {
        clusters,
        truth,
        viewpoint: [eye.x as f32, eye.y as f32, eye.z as f32],
    })
}
