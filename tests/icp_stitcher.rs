//! The `icp_stitcher` binary offline: the simulator's walking animal, its pixels in the
//! barn frame view by view, stitched into one model published on /barn/animal/model when
//! the animal leaves; a view from elsewhere is logged and left out. Rig mode offline:
//! three camera_driver runs (their clouds and /tf_static) merged into one bag, stitched
//! in the barn frame; a camera whose extrinsics are a little off is corrected by ICP,
//! one far off is left out.

use livestock_perception::bag::{BagReader, BagWriter};
use livestock_perception::camera::{Label, SimConfig, Simulator, Species, Vec3, NO_HIT};
use livestock_perception::cloud::{Cloud, Field};
use livestock_perception::filter::{voxel_grid, VoxelParams};
use livestock_perception::node::qos;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_icp_stitcher");

/// The animal's pixels of frame `i` of a cow walking at 0.5 m/s, barn frame, 2 cm voxels,
/// as a clusters cloud (label 0).
fn view(sim: &Simulator, i: u64) -> Cloud {
    let frame = sim.frame(i);
    let pose = sim.config().pose;
    let mut points = Vec::new();
    for (p, &o) in frame.points.iter().zip(&frame.objects) {
        let label = (o != NO_HIT).then(|| sim.scene().objects()[o as usize].label);
        let animal = matches!(
            label,
            Some(Label::Torso | Label::Neck | Label::Head | Label::Leg)
        );
        if p[0].is_nan() || !animal {
            continue;
        }
        let q = pose.to_barn(&Vec3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        ));
        points.push([q.x as f32, q.y as f32, q.z as f32]);
    }
    let v = voxel_grid(
        &Cloud::new(points),
        &VoxelParams {
            leaf_size_m: 0.02,
            min_points_per_voxel: 0,
        },
    )
    .expect("voxels");
    let labels = vec![0u32; v.len()];
    v.with_field(Field::from_u32("label", &labels))
        .expect("label")
}

#[test]
fn a_walk_becomes_one_model_and_a_stray_view_is_left_out() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut config = SimConfig::new(Species::Cattle);
    config.speed_mps = 0.5;
    let sim = Simulator::new(config);
    let input = dir.path().join("in.mcap");
    let mut w = BagWriter::create(&input).expect("bag");
    let h = w
        .add_topic(
            "/barn/clusters",
            "sensor_msgs/msg/PointCloud2",
            &qos::CLOUD_OUT,
        )
        .expect("topic");
    let mut views: Vec<Cloud> = (0..5).map(|i| view(&sim, i * 2)).collect();
    // A view of something else entirely (the animal 3 m away and upside down).
    let stray: Vec<[f32; 3]> = views[2]
        .points()
        .iter()
        .map(|p| [p[0] + 3.0, p[1], -p[2]])
        .collect();
    let labels = vec![0u32; stray.len()];
    views.insert(
        2,
        Cloud::new(stray)
            .with_field(Field::from_u32("label", &labels))
            .expect("label"),
    );
    // The animal has left: an empty view.
    views.push(
        Cloud::new(Vec::new())
            .with_field(Field::from_u32("label", &[]))
            .expect("label"),
    );
    for (i, v) in views.iter().enumerate() {
        let t = 1_000_000_000 + i as u64 * 80_000_000;
        w.write_cloud(h, t, &v.clone().with_header("ground", t as i64))
            .expect("writes");
    }
    w.finish().expect("finishes");

    let output = dir.path().join("out.mcap");
    let out = Command::new(BIN)
        .arg("--input")
        .arg(&input)
        .arg("--output")
        .arg(&output)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("runs");
    let log = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{log}");
    assert_eq!(
        log.matches("view left out of the model").count(),
        1,
        "{log}"
    );
    let models: Vec<Cloud> = BagReader::open(&output)
        .expect("opens")
        .map(|m| m.expect("message"))
        .filter(|m| m.topic() == "/barn/animal/model")
        .map(|m| m.decode_cloud().expect("cloud"))
        .collect();
    assert_eq!(models.len(), 1, "{log}");
    let model = &models[0];
    assert_eq!(model.frame_id, "ground");
    // More of the animal than any one view, and nothing of the stray view (below the
    // floor) in it.
    let largest = views.iter().map(Cloud::len).max().unwrap_or(0);
    assert!(
        model.len() > largest,
        "{} points, largest view {largest}",
        model.len()
    );
    let zmin = model
        .points()
        .iter()
        .map(|p| p[2])
        .fold(f32::INFINITY, f32::min);
    assert!(
        zmin > -0.05,
        "a point of the stray view was merged: z = {zmin}"
    );
}

#[test]
fn offline_the_end_of_the_input_finishes_the_model() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mut config = SimConfig::new(Species::Cattle);
    config.speed_mps = 0.5;
    let sim = Simulator::new(config);
    let input = dir.path().join("in.mcap");
    let mut w = BagWriter::create(&input).expect("bag");
    let h = w
        .add_topic(
            "/barn/clusters",
            "sensor_msgs/msg/PointCloud2",
            &qos::CLOUD_OUT,
        )
        .expect("topic");
    for i in 0..3u64 {
        let t = 1_000_000_000 + i * 80_000_000;
        w.write_cloud(h, t, &view(&sim, i * 2).with_header("ground", t as i64))
            .expect("writes");
    }
    w.finish().expect("finishes");
    let output = dir.path().join("out.mcap");
    let out = Command::new(BIN)
        .arg("--input")
        .arg(&input)
        .arg("--output")
        .arg(&output)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("runs");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let models: Vec<Cloud> = BagReader::open(&output)
        .expect("opens")
        .map(|m| m.expect("message"))
        .filter(|m| m.topic() == "/barn/animal/model")
        .map(|m| m.decode_cloud().expect("cloud"))
        .collect();
    assert_eq!(models.len(), 1);
    assert_eq!(models[0].stamp_ns, 1_160_000_000, "the last view's stamp");
}

const CAMERA: &str = env!("CARGO_BIN_EXE_camera_driver");

/// The three rig cameras of `launch_configs/rig.launch.yaml`: name, position, yaw, pitch.
const RIG: [(&str, [f64; 3], f64, f64); 3] = [
    ("left", [0.0, -2.2, 1.2], 90.0, 15.0),
    ("front", [2.0, -1.6, 1.4], 141.0, 18.0),
    ("top", [0.0, -0.3, 3.4], 90.0, 80.0),
];

/// The world box the rig's views are cropped to (wall and stall bars out, the floor in
/// for registration) and the height below which the model is cut (the floor out).
const CROP: &str = "rig.crop:=[-1.8, 1.8, -0.8, 0.8, -0.05, 2.2]";
const MODEL_MIN_Z: &str = "rig.model_min_z:=0.03";

/// One bag with the three cameras' clouds (`/barn/NAME/points`, frame `NAME_optical`)
/// and their /tf_static, `frames` frames each, written by camera_driver offline.
fn rig_bag(dir: &std::path::Path, frames: u32) -> std::path::PathBuf {
    let mut parts = Vec::new();
    for (k, (name, pos, yaw, pitch)) in RIG.iter().enumerate() {
        let out = dir.join(format!("{name}.mcap"));
        let status = Command::new(CAMERA)
            .arg("--output")
            .arg(&out)
            .args(["--ros-args", "-p"])
            .arg(format!("frames:={frames}"))
            .args(["-p", "animal.seed:=7", "-p"])
            .arg(format!("seed:={}", 11 + k))
            .arg("-p")
            .arg(format!("frame_id:={name}_optical"))
            .arg("-p")
            .arg(format!(
                "camera.position:=[{}, {}, {}]",
                pos[0], pos[1], pos[2]
            ))
            .arg("-p")
            .arg(format!("camera.yaw_deg:={yaw}"))
            .arg("-p")
            .arg(format!("camera.pitch_deg:={pitch}"))
            .env_remove("ROS_DOMAIN_ID")
            .output()
            .expect("camera runs");
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        parts.push((name, out));
    }
    let merged = dir.join("rig.mcap");
    let mut w = BagWriter::create(&merged).expect("bag");
    let tf = w
        .add_topic("/tf_static", "tf2_msgs/msg/TFMessage", &qos::TF_STATIC_OUT)
        .expect("topic");
    let mut messages = Vec::new();
    for (k, (name, path)) in parts.iter().enumerate() {
        let h = w
            .add_topic(
                &format!("/barn/{name}/points"),
                "sensor_msgs/msg/PointCloud2",
                &qos::CLOUD_OUT,
            )
            .expect("topic");
        for (n, m) in BagReader::open(path).expect("opens").enumerate() {
            let m = m.expect("message");
            let handle = match m.topic() {
                "/tf_static" => tf,
                "/barn/camera/points" => h,
                _ => continue,
            };
            messages.push((m.log_time_ns, k, n, handle, m.data));
        }
    }
    // By time, then camera: the rig's frames interleaved as they would arrive.
    messages.sort_by_key(|m| (m.0, m.1, m.2));
    for (t, _, _, h, data) in messages {
        w.write_raw(h, t, t, &data).expect("writes");
    }
    w.finish().expect("finishes");
    merged
}

fn rig_topics() -> String {
    "rig.topics:=[left/points, front/points, top/points]".to_string()
}

fn models(path: &std::path::Path) -> Vec<Cloud> {
    BagReader::open(path)
        .expect("opens")
        .map(|m| m.expect("message"))
        .filter(|m| m.topic() == "/barn/animal/model")
        .map(|m| m.decode_cloud().expect("cloud"))
        .collect()
}

/// Mean distance of `a`'s points to their nearest in `b`, m.
fn mean_distance(a: &Cloud, b: &Cloud) -> f64 {
    let tree = livestock_perception::spatial::PointTree::new(b.points());
    let d: f64 = a
        .points()
        .iter()
        .filter_map(|p| tree.nearest_one(p))
        .map(|(_, d2)| f64::from(d2).sqrt())
        .sum();
    d / a.len().max(1) as f64
}

fn run_rig(input: &std::path::Path, output: &std::path::Path, extra: &[String]) -> String {
    let out = Command::new(BIN)
        .arg("--input")
        .arg(input)
        .arg("--output")
        .arg(output)
        .args(["--ros-args", "-p", "mode:=rig", "-p"])
        .arg(rig_topics())
        .args(["-p", CROP, "-p", MODEL_MIN_Z])
        .args(extra)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("runs");
    let log = String::from_utf8_lossy(&out.stderr).to_string();
    assert!(out.status.success(), "{log}");
    log
}

/// The extrinsics file of the rig, camera `off` moved by `error` (world_from_camera
/// premultiplied).
fn extrinsics_file(dir: &std::path::Path, off: usize, error: nalgebra::Isometry3<f64>) -> String {
    use livestock_perception::camera::driver::world_from_camera;
    use livestock_perception::camera::model::Pose;
    let mut text = String::from("world_frame: barn\ncameras:\n");
    for (k, (name, pos, yaw, pitch)) in RIG.iter().enumerate() {
        let pose = Pose::from_yaw_pitch_roll(Vec3::new(pos[0], pos[1], pos[2]), *yaw, *pitch, 0.0);
        let mut iso = world_from_camera(&pose);
        if k == off {
            iso = error * iso;
        }
        let t = iso.translation.vector;
        let q = iso.rotation.quaternion();
        text.push_str(&format!(
            "  {name}_optical:\n    translation: [{}, {}, {}]\n    rotation: [{}, {}, {}, {}]\n",
            t.x, t.y, t.z, q.i, q.j, q.k, q.w
        ));
    }
    let path = dir.join(format!("extrinsics_{off}.yaml"));
    std::fs::write(&path, text).expect("writes");
    path.display().to_string()
}

#[test]
fn rig_views_are_stitched_in_the_barn_frame_from_tf_static() {
    let dir = tempfile::tempdir().expect("tempdir");
    let input = rig_bag(dir.path(), 2);
    let output = dir.path().join("model.mcap");
    let log = run_rig(&input, &output, &[]);
    assert!(log.contains("extrinsics of left_optical"), "{log}");
    let from_tf = models(&output);
    assert_eq!(from_tf.len(), 2, "one model per set of three: {log}");
    for m in &from_tf {
        assert_eq!(m.frame_id, "barn");
        assert!(m.len() > 3000, "{} points", m.len());
        // In the crop box (MLS moves points by millimetres).
        for p in m.points() {
            assert!(p[2] > 0.02 && p[2] < 2.25 && p[1].abs() < 0.85, "{p:?}");
        }
        // The cow stands at the origin, about 1.4 m at the withers.
        let top = m.points().iter().map(|p| p[2]).fold(0.0f32, f32::max);
        assert!((1.2..1.9).contains(&top), "top {top}");
    }
    assert!(!log.contains("left out"), "{log}");
    // True extrinsics: ICP moves no view by more than a few millimetres.
    for line in log.lines().filter(|l| l.contains("ICP correction")) {
        for part in line.split("ICP correction ").skip(1) {
            let mm: f64 = part
                .split(' ')
                .next()
                .and_then(|v| v.parse().ok())
                .expect("mm");
            assert!(mm < 8.0, "{line}");
        }
    }

    // Extrinsics from a file instead, the front camera's 1.5 cm and 1 degree off: ICP
    // brings its view back, the model matches the one from the true extrinsics.
    let error = nalgebra::Isometry3::new(
        nalgebra::Vector3::new(0.012, -0.009, 0.0),
        nalgebra::Vector3::z() * 1f64.to_radians(),
    );
    // A bag without /tf_static: only the file gives extrinsics.
    let no_tf = dir.path().join("no_tf.mcap");
    {
        let mut w = BagWriter::create(&no_tf).expect("bag");
        let mut handles = std::collections::BTreeMap::new();
        for m in BagReader::open(&input).expect("opens") {
            let m = m.expect("message");
            if m.topic() == "/tf_static" {
                continue;
            }
            let topic = m.topic().to_string();
            let h = *handles.entry(topic.clone()).or_insert_with(|| {
                w.add_topic(&topic, "sensor_msgs/msg/PointCloud2", &qos::CLOUD_OUT)
                    .expect("topic")
            });
            w.write_raw(h, m.log_time_ns, m.log_time_ns, &m.data)
                .expect("writes");
        }
        w.finish().expect("finishes");
    }
    let file = extrinsics_file(dir.path(), 1, error);
    let corrected = dir.path().join("corrected.mcap");
    let log = run_rig(
        &no_tf,
        &corrected,
        &["-p".into(), format!("rig.extrinsics_file:={file}")],
    );
    let fixed = models(&corrected);
    assert_eq!(fixed.len(), 2, "{log}");
    let d = mean_distance(&fixed[0], &from_tf[0]);
    assert!(
        d < 0.003,
        "mean distance to the true-extrinsics model {d} m"
    );

    // One camera 30 cm off: its view does not register and is left out, the others
    // still make the model.
    let far = nalgebra::Isometry3::translation(0.0, 0.0, 0.3);
    let file = extrinsics_file(dir.path(), 2, far);
    let skipped = dir.path().join("skipped.mcap");
    let log = run_rig(
        &no_tf,
        &skipped,
        &["-p".into(), format!("rig.extrinsics_file:={file}")],
    );
    assert_eq!(
        log.matches("view left out of the model").count(),
        2,
        "{log}"
    );
    let kept = models(&skipped);
    assert_eq!(kept.len(), 2);
    let zmax = kept[0].points().iter().map(|p| p[2]).fold(0.0f32, f32::max);
    assert!(zmax < 1.9, "the raised top view was merged: z {zmax}");
}

#[test]
fn rig_mode_refuses_bad_parameters() {
    for (param, word) in [
        ("rig.topics:=[only/points]", "at least two"),
        ("rig.crop:=[1.0, 0.0, 0.0, 1.0, 0.0, 1.0]", "rig.crop"),
        ("rig.extrinsics_file:=/nonexistent/rig.yaml", "rig.yaml"),
        ("mode:=walk", "sequence or rig"),
    ] {
        let out = Command::new(BIN)
            .args(["--input", "a.mcap", "--output", "b.mcap", "--ros-args"])
            .args(["-p", "mode:=rig", "-p", param])
            .env_remove("ROS_DOMAIN_ID")
            .output()
            .expect("runs");
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(
            !out.status.success() && log.contains(word),
            "{param}: {log}"
        );
    }
}
