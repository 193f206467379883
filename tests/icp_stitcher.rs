//! The `icp_stitcher` binary offline: the simulator's walking animal, its pixels in the
//! barn frame view by view, stitched into one model published on /barn/animal/model when
//! the animal leaves; a view from elsewhere is logged and left out; rig mode is refused
//! with its reason.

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

    let out = Command::new(BIN)
        .args([
            "--input",
            "a.mcap",
            "--output",
            "b.mcap",
            "--ros-args",
            "-p",
            "mode:=rig",
        ])
        .output()
        .expect("runs");
    let log = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && log.contains("mode") && log.contains("rig"),
        "{log}"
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
