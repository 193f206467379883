//! The `mesher` binary end to end: offline to PLY and OBJ (read back and checked: closed,
//! clean, the sphere's area), to a bag of both topics (Marker TRIANGLE_LIST and
//! shape_msgs/Mesh, the same mesh); bad input and parameters named; and on DDS (its own
//! ROS_DOMAIN_ID, bounded waits) `bag play` -> mesher -> `bag record`.

#[path = "support/model_bag.rs"]
mod model_bag;
#[path = "support/process.rs"]
mod process;

use livestock_perception::bag::{BagReader, ReadOptions};
use livestock_perception::camera::mesh::MeshFile;
use livestock_perception::cloud::Cloud;
use livestock_perception::io::write_cloud;
use livestock_perception::mesh::{quality, Mesh};
use livestock_perception::msg::{from_cdr, shape, Marker, RosMessage};
use model_bag::cloud_bag;
use process::{stderr_text, wait_exit};
use std::f64::consts::PI;
use std::path::Path;
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

const MESHER: &str = env!("CARGO_BIN_EXE_mesher");
const BAG: &str = env!("CARGO_BIN_EXE_bag");

fn p(path: &Path) -> String {
    path.display().to_string()
}

fn run(args: &[&str]) -> Output {
    Command::new(MESHER)
        .args(args)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("mesher runs")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// A sphere of radius 0.3 m, 6000 points about 1.4 cm apart (a Fibonacci lattice), no
/// normals (the mesher estimates them).
fn sphere() -> Cloud {
    let n = 6000;
    let golden = PI * (3.0 - 5f64.sqrt());
    let pts = (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
            let s = (1.0 - z * z).sqrt();
            let a = golden * i as f64;
            [
                (0.3 * s * a.cos()) as f32,
                (0.3 * s * a.sin()) as f32,
                (0.3 * z) as f32,
            ]
        })
        .collect();
    Cloud::new(pts)
}

fn as_mesh(file: &MeshFile) -> Mesh {
    let vertices: Vec<[f32; 3]> = file
        .vertices
        .iter()
        .map(|v| [v.x as f32, v.y as f32, v.z as f32])
        .collect();
    Mesh::from_indexed(&vertices, &file.triangles)
}

#[test]
fn offline_ply_and_obj_hold_the_closed_sphere() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("sphere.pcd");
    write_cloud(&input, &sphere()).expect("writes");
    for ext in ["ply", "obj"] {
        let out = dir.path().join(format!("sphere.{ext}"));
        let o = run(&["--input", &p(&input), "--output", &p(&out)]);
        assert!(o.status.success(), "{}", text(&o));
        let file = MeshFile::read(&out).expect("reads back");
        let mesh = as_mesh(&file);
        assert_eq!(file.vertices.len(), 6000, "every point is a vertex");
        let q = quality::check(&mesh);
        assert!(q.is_clean(), "{q:?}");
        assert_eq!(q.boundary_loops, 0, "{q:?}");
        let exact = 4.0 * PI * 0.09;
        assert!(
            (mesh.area() - exact).abs() / exact < 0.01,
            "{}",
            mesh.area()
        );
        assert!(mesh.signed_volume() > 0.0, "faces outward");
    }
}

/// (topic, payload) of every message of a bag, a bag still being written included.
fn messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    let reader = BagReader::open_with_options(path, ReadOptions::salvage()).expect("opens");
    reader
        .salvage()
        .messages
        .into_iter()
        .map(|m| (m.topic().to_string(), m.data))
        .collect()
}

fn on<T: RosMessage>(msgs: &[(String, Vec<u8>)], topic: &str) -> Vec<T> {
    msgs.iter()
        .filter(|(t, _)| t == topic)
        .map(|(_, d)| from_cdr::<T>(d).expect("decodes"))
        .collect()
}

/// Checks that a marker and a shape mesh carry the same closed sphere.
fn check_messages(markers: &[Marker], meshes: &[shape::Mesh]) {
    assert_eq!(markers.len(), 1);
    assert_eq!(meshes.len(), 1);
    let (m, s) = (&markers[0], &meshes[0]);
    assert_eq!(m.type_, Marker::TRIANGLE_LIST);
    assert_eq!(m.header.frame_id, "ground");
    assert_eq!(m.points.len(), 3 * s.triangles.len());
    for (k, t) in s.triangles.iter().enumerate() {
        for (j, &i) in t.vertex_indices.iter().enumerate() {
            assert_eq!(m.points[3 * k + j], s.vertices[i as usize]);
        }
    }
    let vertices: Vec<[f32; 3]> = s
        .vertices
        .iter()
        .map(|v| [v.x as f32, v.y as f32, v.z as f32])
        .collect();
    let tris: Vec<[u32; 3]> = s.triangles.iter().map(|t| t.vertex_indices).collect();
    let mesh = Mesh::from_indexed(&vertices, &tris);
    let q = quality::check(&mesh);
    assert!(q.is_clean() && q.boundary_loops == 0, "{q:?}");
}

#[test]
fn offline_bag_holds_the_marker_and_the_shape_mesh() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("model.mcap");
    // A bad frame first (no points): logged, dropped, the next one meshed.
    cloud_bag(&input, &[Cloud::new(vec![]), sphere()]);
    let out = dir.path().join("mesh.mcap");
    let o = run(&["--input", &p(&input), "--output", &p(&out)]);
    assert!(o.status.success(), "{}", text(&o));
    assert!(text(&o).contains("usable points"), "{}", text(&o));
    let msgs = messages(&out);
    check_messages(
        &on(&msgs, "/barn/animal/mesh"),
        &on(&msgs, "/barn/animal/mesh_raw"),
    );
}

#[test]
fn bad_input_and_parameters_are_named() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("nan.pcd");
    write_cloud(&input, &Cloud::new(vec![[f32::NAN; 3]; 10])).expect("writes");
    let out = dir.path().join("nan.ply");
    let o = run(&["--input", &p(&input), "--output", &p(&out)]);
    assert!(!o.status.success());
    assert!(text(&o).contains("0 usable points"), "{}", text(&o));
    assert!(!out.exists());
    let good = dir.path().join("sphere.pcd");
    write_cloud(&good, &sphere()).expect("writes");
    for (rule, name) in [
        ("method:=poisson", "method"),
        ("greedy.search_radius:=-1.0", "greedy.search_radius"),
        ("greedy.max_angle:=30.0", "greedy.max_angle"),
        ("normal_k:=0", "normal_k"),
    ] {
        let o = run(&[
            "--input",
            &p(&good),
            "--output",
            &p(&out),
            "--ros-args",
            "-p",
            rule,
        ]);
        assert!(!o.status.success(), "{rule}");
        assert!(
            text(&o).contains(&format!("'{name}'")),
            "{rule}: {}",
            text(&o)
        );
        assert!(!out.exists(), "{rule} wrote output");
    }
}

/// A domain id in this file's range (80-89) no concurrently running test uses.
fn domain() -> String {
    (80 + std::process::id() % 10).to_string()
}

fn spawn(exe: &str, args: &[&str], domain: &str) -> Child {
    Command::new(exe)
        .args(args)
        .env("ROS_DOMAIN_ID", domain)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("binary starts")
}

#[test]
fn on_dds_the_node_publishes_both_meshes() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("model.mcap");
    cloud_bag(&input, &[sphere()]);
    let recorded = dir.path().join("recorded.mcap");
    let d = domain();
    let mut recorder = spawn(
        BAG,
        &[
            "record",
            "-o",
            &p(&recorded),
            "/barn/animal/mesh",
            "/barn/animal/mesh_raw",
            "--type",
            "/barn/animal/mesh:=visualization_msgs/msg/Marker",
            "--type",
            "/barn/animal/mesh_raw:=shape_msgs/msg/Mesh",
            "--max-messages",
            "2",
        ],
        &d,
    );
    let mut mesher = spawn(MESHER, &[], &d);
    let mut player = spawn(BAG, &["play", &p(&input), "--wait-for-readers", "20"], &d);
    assert!(wait_exit(&mut player, Duration::from_secs(60), "bag play").success());
    assert!(wait_exit(&mut recorder, Duration::from_secs(60), "bag record").success());
    let status = Command::new("kill")
        .args(["-TERM", &mesher.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let exit = wait_exit(&mut mesher, Duration::from_secs(15), "mesher after SIGTERM");
    let log = stderr_text(&mut mesher);
    assert!(exit.success(), "mesher exit {exit:?}: {log}");
    let msgs = messages(&recorded);
    check_messages(
        &on(&msgs, "/barn/animal/mesh"),
        &on(&msgs, "/barn/animal/mesh_raw"),
    );
}
