//! Rendering speed of the simulated camera, single-threaded: one frame of the default
//! barn scene (cattle, default pose and sensor noise) at the O3D303's 176 x 132 and at
//! 640 x 576 (an Azure Kinect-class depth image); at 176 x 132 also the loft trunk, the
//! committed dairy cow mesh animal (14k triangles), and a 100k-triangle mesh (a UV
//! sphere standing where the animal stands) through the BVH; and the ground truth of the
//! loft and mesh animals (the rays the truth casts).
//!
//! `cargo bench --bench camera` prints frames per second (`elem/s`); the camera runs at
//! 25 Hz, so 176 x 132 needs at least 25.

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use livestock_perception::camera::barn::{add_barn, AnimalStyle, Trunk};
use livestock_perception::camera::mesh::uv_sphere;
use livestock_perception::camera::mesh_animal::MeshAnimal;
use livestock_perception::camera::{CameraModel, Label, Scene, Shape, SimConfig, Simulator, Vec3};
use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("camera_render");
    group.throughput(Throughput::Elements(1));
    for (width, height, fov_h, fov_v) in [(176, 132, 60.0, 45.0), (640, 576, 75.0, 65.0)] {
        let config = SimConfig {
            camera: CameraModel::new(width, height, fov_h, fov_v).expect("valid camera"),
            ..SimConfig::default()
        };
        let sim = Simulator::new(config);
        let mut index = 0u64;
        group.bench_function(
            BenchmarkId::from_parameter(format!("{width}x{height}")),
            |b| {
                b.iter(|| {
                    index += 1;
                    black_box(sim.frame(black_box(index)))
                })
            },
        );
    }
    let loft = SimConfig {
        style: AnimalStyle {
            trunk: Trunk::Loft,
            ..AnimalStyle::default()
        },
        ..SimConfig::default()
    };
    let cow = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/animals/dairy_cow.ply");
    let mesh_cow = SimConfig {
        mesh: Some(Arc::new(
            MeshAnimal::load(&cow).expect("the committed mesh"),
        )),
        ..SimConfig::default()
    };
    // 2 * 224 * 223 = 99,904 triangles.
    let ball = uv_sphere(Vec3::new(0.0, 0.0, 0.9), 0.8, 224, 224);
    let mut scene = Scene::new();
    add_barn(&mut scene);
    scene.add(
        Shape::mesh(Arc::new(ball), nalgebra::Matrix3::identity(), Vec3::zeros()),
        Label::Torso,
    );
    let sims = [
        ("176x132_loft", Simulator::new(loft)),
        ("176x132_dairy_cow_mesh", Simulator::new(mesh_cow)),
        (
            "176x132_mesh_100k",
            Simulator::with_scene(SimConfig::default(), scene),
        ),
    ];
    for (name, sim) in &sims {
        let mut index = 0u64;
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| {
                index += 1;
                black_box(sim.frame(black_box(index)))
            })
        });
    }
    group.finish();
    let mut group = c.benchmark_group("camera_truth");
    group.throughput(Throughput::Elements(1));
    for (name, sim) in &sims[..2] {
        group.bench_function(BenchmarkId::from_parameter(name), |b| {
            b.iter(|| black_box(sim.truth(0)))
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
