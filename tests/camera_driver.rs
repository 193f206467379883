//! The `camera_driver` binary end to end: offline bags and cloud files, determinism,
//! file replay, and parameter errors.

use livestock_perception::bag::{BagReader, Reliability};
use livestock_perception::camera::driver::{self, OFFLINE_START_NS};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::node::Source;
use livestock_perception::params::{ParamOverride, ParamValue, Params};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_camera_driver");

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

/// Runs the driver with `args` (e.g. `["--output", x, "--ros-args", ...]`).
fn run(args: &[&str]) -> Output {
    Command::new(BIN)
        .args(args)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("camera_driver runs")
}

fn run_ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(
        out.status.success(),
        "camera_driver {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// Every (topic, log time, cloud) of a bag.
fn bag_clouds(path: &Path) -> Vec<(String, u64, Cloud)> {
    BagReader::open(path)
        .expect("bag opens")
        .filter_map(|m| {
            let m = m.expect("message reads");
            (m.type_name() == "sensor_msgs/msg/PointCloud2").then(|| {
                let cloud = m.decode_cloud().expect("PointCloud2");
                (m.topic().to_string(), m.log_time_ns, cloud)
            })
        })
        .collect()
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

#[test]
fn offline_bags_are_byte_identical_for_a_seed() {
    let dir = tempfile::tempdir().expect("temp dir");
    let bag = |name: &str, seed: &str| {
        let path = dir.path().join(name);
        run_ok(&[
            "--output",
            path_str(&path),
            "--ros-args",
            "-p",
            "frames:=3",
            "-p",
            &format!("seed:={seed}"),
        ]);
        std::fs::read(&path).expect("bag written")
    };
    let a = bag("a.mcap", "7");
    let b = bag("b.mcap", "7");
    let c = bag("c.mcap", "8");
    assert!(a.len() > 10_000);
    assert!(a == b, "same seed, different bytes");
    assert!(a != c, "different seeds, same bytes");
}

#[test]
fn offline_bag_holds_organized_frames_on_the_barn_topic() {
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("cam.mcap");
    run_ok(&[
        "--output",
        path_str(&path),
        "--ros-args",
        "-p",
        "frames:=3",
        "-p",
        "rate_hz:=10.0",
    ]);
    let clouds = bag_clouds(&path);
    assert_eq!(clouds.len(), 3);
    for (i, (topic, log_time, cloud)) in clouds.iter().enumerate() {
        assert_eq!(topic, "/barn/camera/points");
        let stamp = OFFLINE_START_NS + i as i64 * 100_000_000;
        assert_eq!(cloud.stamp_ns, stamp);
        assert_eq!(*log_time, stamp as u64);
        assert_eq!(cloud.frame_id, "camera_optical_frame");
        assert!(cloud.is_organized());
        assert_eq!((cloud.width(), cloud.height()), (176, 132));
        let valid = cloud.points().iter().filter(|p| !p[0].is_nan()).count();
        // Default dropout is 0.2 %: nearly every pixel sees the barn.
        assert!(valid > 23_000 && valid < 176 * 132, "{valid} valid points");
        // Optical frame: everything in front of the camera, within max range.
        for p in cloud.points().iter().filter(|p| !p[0].is_nan()) {
            assert!(p[2] > 0.0 && (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() < 8.1);
        }
    }
    let first = BagReader::open(&path)
        .expect("opens")
        .next()
        .expect("a message")
        .expect("reads");
    assert_eq!(first.type_name(), "sensor_msgs/msg/PointCloud2");
    let qos = first.offered_qos().expect("qos metadata");
    assert_eq!(qos.len(), 1);
    assert_eq!(qos[0].reliability, Reliability::Reliable);
    assert_eq!(qos[0].depth, 2);
}

#[test]
fn namespace_and_remap_move_the_topic() {
    let dir = tempfile::tempdir().expect("temp dir");
    let ns = dir.path().join("ns.mcap");
    run_ok(&[
        "--output",
        path_str(&ns),
        "--ros-args",
        "-r",
        "__ns:=/left",
        "-p",
        "frames:=1",
    ]);
    assert_eq!(bag_clouds(&ns)[0].0, "/left/camera/points");
    let remapped = dir.path().join("remap.mcap");
    run_ok(&[
        "--output",
        path_str(&remapped),
        "--ros-args",
        "-r",
        "camera/points:=/depth",
        "-p",
        "frames:=1",
        "-p",
        "frame_id:=tof_left",
    ]);
    let (topic, _, cloud) = &bag_clouds(&remapped)[0];
    assert_eq!(topic, "/depth");
    assert_eq!(cloud.frame_id, "tof_left");
}

#[test]
fn one_frame_to_a_cloud_file_and_the_sky_is_nan() {
    let dir = tempfile::tempdir().expect("temp dir");
    let pcd = dir.path().join("frame.pcd");
    run_ok(&[
        "--output",
        path_str(&pcd),
        "--ros-args",
        "-p",
        "frames:=1",
        "-p",
        "species:=sheep",
        "-p",
        "width:=64",
        "-p",
        "height:=48",
    ]);
    let cloud = read_cloud(&pcd).expect("reads back");
    assert_eq!((cloud.width(), cloud.height()), (64, 48));

    // Looking straight up from 1.2 m: no wall, bar or animal in view, all NaN.
    let sky = dir.path().join("sky.pcd");
    run_ok(&[
        "--output",
        path_str(&sky),
        "--ros-args",
        "-p",
        "frames:=1",
        "-p",
        "camera.pitch_deg:=-90.0",
    ]);
    let cloud = read_cloud(&sky).expect("reads back");
    assert_eq!((cloud.width(), cloud.height()), (176, 132));
    assert!(cloud.points().iter().all(|p| p.iter().all(|c| c.is_nan())));
}

#[test]
fn noise_free_frame_of_a_plane_is_exact() {
    // The camera 2 m in front of the back wall (y = 2.0), looking at it square on, with
    // the sensor noise off: every pixel at z = 2 in the optical frame. The wall is the
    // only thing in view (the animal is moved away).
    let dir = tempfile::tempdir().expect("temp dir");
    let pcd = dir.path().join("wall.pcd");
    run_ok(&[
        "--output",
        path_str(&pcd),
        "--ros-args",
        "-p",
        "frames:=1",
        "-p",
        "camera.position:=[4.0, 0.0, 2.0]",
        "-p",
        "animal.x:=-4.0",
        "-p",
        "fov_v_deg:=20.0",
        "-p",
        "fov_h_deg:=40.0",
        "-p",
        "noise.sigma_a:=0.0",
        "-p",
        "noise.sigma_b:=0.0",
        "-p",
        "noise.dropout:=0.0",
        "-p",
        "noise.outliers:=0.0",
    ]);
    let cloud = read_cloud(&pcd).expect("reads back");
    let w = cloud.width() as usize;
    let centre = cloud.points()[66 * w + 88];
    assert_eq!(centre[2], 2.0);
    for p in cloud.points() {
        assert!((p[2] - 2.0).abs() < 1e-5, "{p:?}");
    }
}

#[test]
fn files_source_replays_files_and_directories_in_order() {
    let dir = tempfile::tempdir().expect("temp dir");
    let clouds = dir.path().join("clouds");
    std::fs::create_dir(&clouds).expect("mkdir");
    // Written out of name order; the directory plays b before c. Other files are ignored.
    let c = Cloud::new(vec![[1.0, 2.0, 3.0]; 5]);
    let b = Cloud::new(vec![[0.5, 0.5, 2.0], [0.1, 0.2, 2.5]]);
    write_cloud(&clouds.join("c.ply"), &c).expect("writes");
    write_cloud(&clouds.join("b.pcd"), &b).expect("writes");
    std::fs::write(clouds.join("notes.md"), "not a cloud").expect("writes");
    let bunny = data("pcl/bunny.pcd");
    let out = dir.path().join("replay.mcap");
    let list = format!("['{}', '{}']", path_str(&bunny), path_str(&clouds));
    run_ok(&[
        "--output",
        path_str(&out),
        "--ros-args",
        "-p",
        "source:=files",
        "-p",
        &format!("files.paths:={list}"),
        "-p",
        "frame_id:=scanner",
    ]);
    let got = bag_clouds(&out);
    let expect = [read_cloud(&bunny).expect("bunny reads"), b, c];
    assert_eq!(got.len(), 3);
    for (i, ((topic, _, cloud), want)) in got.iter().zip(&expect).enumerate() {
        assert_eq!(topic, "/barn/camera/points");
        assert_eq!(cloud.points(), want.points(), "frame {i}");
        assert_eq!(cloud.frame_id, "scanner");
        assert_eq!(cloud.stamp_ns, OFFLINE_START_NS + i as i64 * 40_000_000);
    }
}

#[test]
fn files_source_loops_for_the_asked_frames() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("loop.mcap");
    let list = format!(
        "['{}', '{}']",
        path_str(&data("pcl/bun01.pcd")),
        path_str(&data("pcl/bun02.pcd"))
    );
    let args = [
        "--output",
        path_str(&out),
        "--ros-args",
        "-p",
        "source:=files",
        "-p",
        &format!("files.paths:={list}"),
        "-p",
        "files.loop:=true",
    ];
    // Looping forever cannot be written to a file.
    let refused = run(&args);
    assert!(!refused.status.success());
    assert!(String::from_utf8_lossy(&refused.stderr).contains("'frames'"));
    let mut with_frames = args.to_vec();
    with_frames.extend(["-p", "frames:=5"]);
    run_ok(&with_frames);
    let sizes: Vec<usize> = bag_clouds(&out).iter().map(|c| c.2.len()).collect();
    let n1 = read_cloud(&data("pcl/bun01.pcd")).expect("reads").len();
    let n2 = read_cloud(&data("pcl/bun02.pcd")).expect("reads").len();
    assert_eq!(sizes, [n1, n2, n1, n2, n1]);
}

#[test]
fn an_unreadable_file_is_an_error_for_its_frame_and_the_next_is_tried() {
    let dir = tempfile::tempdir().expect("temp dir");
    let good = dir.path().join("a.pcd");
    let bad = dir.path().join("b.pcd");
    write_cloud(&good, &Cloud::new(vec![[0.0, 0.0, 1.0]])).expect("writes");
    std::fs::write(&bad, "VERSION 0.7\nFIELDS x y z\nthis is not a pcd\n").expect("writes");
    let specs = driver::info().params;
    let overrides = [
        ParamOverride {
            node: None,
            name: "source".into(),
            value: ParamValue::String("files".into()),
        },
        ParamOverride {
            node: None,
            name: "files.paths".into(),
            value: ParamValue::StringArray(vec![path_str(dir.path()).to_string()]),
        },
    ];
    let params = Params::resolve(
        &specs,
        "/barn/camera_driver",
        "camera_driver",
        &[],
        &overrides,
    )
    .expect("resolves");
    let mut source = driver::build_dds(&params).expect("builds");
    let mut out = Default::default();
    assert_eq!(source.next_frame(&mut out), Ok(true));
    let err = source.next_frame(&mut out).expect_err("b.pcd is bad");
    assert!(err.contains("b.pcd"), "{err}");
    assert_eq!(source.next_frame(&mut out), Ok(false));
    assert_eq!(source.produced(), 1);
}

#[test]
fn parameter_errors_exit_non_zero_naming_the_parameter() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("x.mcap");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).expect("mkdir");
    let empty_list = format!("files.paths:=['{}']", path_str(&empty));
    let cases: Vec<(&str, Vec<&str>)> = vec![
        ("rate_hz", vec!["-p", "rate_hz:=0.0"]),
        ("rate_hz", vec!["-p", "rate_hz:=-1.0"]),
        ("species", vec!["-p", "species:=horse"]),
        ("source", vec!["-p", "source:=kinect"]),
        ("width", vec!["-p", "width:=0"]),
        ("height", vec!["-p", "height:=0"]),
        ("fov_h_deg", vec!["-p", "fov_h_deg:=180.0"]),
        ("fov_v_deg", vec!["-p", "fov_v_deg:=-3.0"]),
        ("camera.position", vec!["-p", "camera.position:=[1.0]"]),
        ("noise.dropout", vec!["-p", "noise.dropout:=2.0"]),
        ("files.paths", vec!["-p", "source:=files"]),
        (
            "files.paths",
            vec!["-p", "source:=files", "-p", &empty_list],
        ),
        ("frames", vec![]),
        ("width", vec!["-p", "width:=wide"]),
        ("no_such_param", vec!["-p", "no_such_param:=1"]),
    ];
    for (name, extra) in cases {
        let mut args = vec!["--output", path_str(&out), "--ros-args"];
        if name != "frames" {
            args.extend(["-p", "frames:=1"]);
        }
        args.extend(extra.iter().copied());
        let result = run(&args);
        let stderr = String::from_utf8_lossy(&result.stderr);
        assert!(!result.status.success(), "{args:?} succeeded");
        assert!(
            stderr.contains(&format!("'{name}'")),
            "{args:?}: stderr does not name '{name}': {stderr}"
        );
        assert!(!out.exists(), "{args:?} wrote output");
    }
}

#[test]
fn help_lists_every_parameter_and_the_topic() {
    let out = run_ok(&["--help"]);
    let text = String::from_utf8_lossy(&out.stdout);
    for spec in driver::info().params {
        assert!(text.contains(&spec.name), "--help lacks {}", spec.name);
    }
    assert!(text.contains("camera/points"));
    assert!(text.contains("sensor_msgs/msg/PointCloud2"));
}

#[test]
fn truth_is_published_with_every_simulated_frame() {
    use livestock_perception::bag::Durability;
    use livestock_perception::msg::BodySize;
    let dir = tempfile::tempdir().expect("temp dir");
    let path = dir.path().join("truth.mcap");
    run_ok(&[
        "--output",
        path_str(&path),
        "--ros-args",
        "-p",
        "frames:=3",
        "-p",
        "species:=sheep",
        "-p",
        "seed:=4",
    ]);
    let mut truths = Vec::new();
    let mut cloud_stamps = Vec::new();
    let mut tfs = Vec::new();
    for m in BagReader::open(&path).expect("bag opens") {
        let m = m.expect("reads");
        match m.topic() {
            "/barn/truth/body_size" => {
                assert_eq!(m.type_name(), "livestock_perception/msg/BodySize");
                let qos = m.offered_qos().expect("qos metadata");
                assert_eq!(qos[0].durability, Durability::TransientLocal);
                let t: BodySize = m.decode().expect("BodySize");
                assert_eq!(m.log_time_ns as i64, t.header.stamp.to_ns());
                truths.push(t);
            }
            "/barn/camera/points" => {
                cloud_stamps.push(m.decode_cloud().expect("cloud").stamp_ns);
            }
            "/tf_static" => {
                let tf: livestock_perception::msg::TfMessage = m.decode().expect("TFMessage");
                tfs.push(tf);
            }
            other => panic!("unexpected topic {other}"),
        }
    }
    // The camera's pose, once: barn -> its optical frame.
    assert_eq!(tfs.len(), 1);
    assert_eq!(tfs[0].transforms.len(), 1);
    assert_eq!(tfs[0].transforms[0].header.frame_id, "barn");
    assert_eq!(tfs[0].transforms[0].child_frame_id, "camera_optical_frame");
    assert_eq!(truths.len(), 3);
    let stamps: Vec<i64> = truths.iter().map(|t| t.header.stamp.to_ns()).collect();
    assert_eq!(stamps, cloud_stamps);
    for t in &truths {
        assert_eq!(t.header.frame_id, "ground");
        assert_eq!(t.species, "sheep");
        assert_eq!(t.num_views, 1);
        // The default sheep stands 0.70 m at the withers, 0.71 m at the hips.
        assert!((t.withers_height_m - 0.70).abs() < 1e-6, "{t:?}");
        assert!((t.hip_height_m - 0.71).abs() < 1e-6, "{t:?}");
        for v in [
            t.back_height_m,
            t.chest_depth_m,
            t.chest_width_m,
            t.rump_width_m,
            t.body_length_m,
            t.heart_girth_m,
        ] {
            assert!(v.is_finite() && v > 0.1 && v < 1.5, "{t:?}");
        }
    }
    // The file source has no truth.
    let replay = dir.path().join("replay.mcap");
    let list = format!("['{}']", path_str(&data("pcl/bun01.pcd")));
    run_ok(&[
        "--output",
        path_str(&replay),
        "--ros-args",
        "-p",
        "source:=files",
        "-p",
        &format!("files.paths:={list}"),
    ]);
    let topics: Vec<String> = BagReader::open(&replay)
        .expect("opens")
        .map(|m| m.expect("reads").topic().to_string())
        .collect();
    // The frames, and the camera's pose once (after the first frame).
    assert_eq!(topics, ["/barn/camera/points", "/tf_static"]);
}

#[test]
fn make_scenarios_is_reproducible_and_matches_the_committed_bags() {
    use livestock_perception::msg::BodySize;
    let gen = env!("CARGO_BIN_EXE_make_scenarios");
    let dir = tempfile::tempdir().expect("temp dir");
    let make = |sub: &str| {
        let out = dir.path().join(sub);
        let status = Command::new(gen)
            .args(["--output-dir", path_str(&out)])
            .output()
            .expect("make_scenarios runs");
        assert!(
            status.status.success(),
            "{}",
            String::from_utf8_lossy(&status.stderr)
        );
        out
    };
    let (a, b) = (make("a"), make("b"));
    let names = [
        "cow_walk",
        "sheep",
        "calibration",
        "rig3",
        "cluttered_barn",
        "loft_heifer",
    ];
    for name in names {
        let file = format!("{name}.mcap");
        let bytes = std::fs::read(a.join(&file)).expect("written");
        assert!(
            bytes == std::fs::read(b.join(&file)).expect("written"),
            "{name}"
        );
    }
    for name in ["cow_walk", "sheep", "calibration"] {
        let file = format!("{name}.mcap");
        let committed = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("bags")
            .join(&file);
        let fresh = std::fs::read(a.join(&file)).expect("written");
        assert!(fresh.len() < 1_000_000, "{name}: {} bytes", fresh.len());
        assert!(
            std::fs::read(&committed).expect("committed bag") == fresh,
            "bags/{file} is stale: regenerate it (bags/README.md)"
        );
    }
    // The rig: three camera namespaces, one truth per frame time, extrinsics beside it.
    let mut counts = std::collections::BTreeMap::new();
    let mut heights = Vec::new();
    for m in BagReader::open(&a.join("rig3.mcap")).expect("opens") {
        let m = m.expect("reads");
        *counts.entry(m.topic().to_string()).or_insert(0) += 1;
        if m.topic() == "/barn/truth/body_size" {
            heights.push(m.decode::<BodySize>().expect("truth").withers_height_m);
        }
    }
    let want: std::collections::BTreeMap<String, i32> = [
        "/barn/left/camera/points",
        "/barn/right/camera/points",
        "/barn/top/camera/points",
        "/barn/truth/body_size",
    ]
    .iter()
    .map(|t| (t.to_string(), 4))
    .collect();
    assert_eq!(counts, want);
    // A bull: well above the 1.40 m cow.
    assert!(
        heights.iter().all(|h| *h > 1.45 && *h == heights[0]),
        "{heights:?}"
    );
    let yaml = std::fs::read_to_string(a.join("rig3.extrinsics.yaml")).expect("extrinsics");
    for ns in ["/barn/left", "/barn/right", "/barn/top"] {
        assert!(yaml.contains(&format!("namespace: {ns}\n")), "{yaml}");
    }
    assert!(yaml.contains("translation: [0, 0, 3.6]"));
    // The walking cow's truth is the same animal in every frame.
    let truths: Vec<BodySize> = BagReader::open(&a.join("cow_walk.mcap"))
        .expect("opens")
        .filter_map(|m| {
            let m = m.expect("reads");
            (m.topic() == "/barn/truth/body_size").then(|| m.decode().expect("truth"))
        })
        .collect();
    assert_eq!(truths.len(), 3);
    for t in &truths {
        assert!((t.heart_girth_m - truths[0].heart_girth_m).abs() < 1e-9);
        assert!(t.withers_height_m > 1.2 && t.withers_height_m < 1.6);
    }
}

#[test]
fn walking_and_clutter_parameters_change_the_frames_not_the_truth_topic() {
    // Frames hold NaNs: compare bits.
    let bits =
        |c: &Cloud| -> Vec<u32> { c.points().iter().flatten().map(|v| v.to_bits()).collect() };
    let dir = tempfile::tempdir().expect("temp dir");
    let bag = |name: &str, extra: &[&str]| {
        let path = dir.path().join(name);
        let mut args = vec![
            "--output",
            path_str(&path),
            "--ros-args",
            "-p",
            "frames:=2",
            "-p",
            "noise.sigma_a:=0.0",
            "-p",
            "noise.sigma_b:=0.0",
            "-p",
            "noise.dropout:=0.0",
            "-p",
            "noise.outliers:=0.0",
            "-p",
            "noise.flying_pixels:=0.0",
        ];
        args.extend(extra);
        run_ok(&args);
        bag_clouds(&path)
    };
    let still = bag("still.mcap", &["-p", "camera.position:=[0.0, -3.0, 1.3]"]);
    // Noise off and standing still: both frames identical.
    assert_eq!(bits(&still[0].2), bits(&still[1].2));
    let walking = bag(
        "walk.mcap",
        &[
            "-p",
            "camera.position:=[0.0, -3.0, 1.3]",
            "-p",
            "animal.speed_mps:=2.0",
        ],
    );
    assert_eq!(bits(&walking[0].2), bits(&still[0].2));
    assert_ne!(bits(&walking[1].2), bits(&still[1].2));
    let busy = bag(
        "busy.mcap",
        &[
            "-p",
            "camera.position:=[0.0, -3.0, 1.3]",
            "-p",
            "scene.clutter:=['person', 'feed_bin']",
        ],
    );
    assert_ne!(bits(&busy[0].2), bits(&still[0].2));
}
