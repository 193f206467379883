//! The `measurer` binary end to end: offline over a bag of clusters made by the real
//! chain (camera_driver -> filter -> segmenter, each offline) against the camera's
//! truth; bad frames (empty, NaN, no `label`) logged, dropped and rate limited while the
//! node goes on; bad parameters named; and on DDS (its own ROS_DOMAIN_ID, bounded
//! waits) `bag play` -> measurer -> `bag record` of BodySize and MarkerArray.

#[path = "support/model_bag.rs"]
mod model_bag;
#[path = "support/process.rs"]
mod process;

use livestock_perception::bag::{BagReader, ReadOptions};
use livestock_perception::cloud::{Cloud, Field};
use livestock_perception::msg::{from_cdr, BodySize, Marker, MarkerArray};
use model_bag::cloud_bag;
use process::{stderr_text, wait_exit};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::time::Duration;

const MEASURER: &str = env!("CARGO_BIN_EXE_measurer");
const CAMERA: &str = env!("CARGO_BIN_EXE_camera_driver");
const FILTER: &str = env!("CARGO_BIN_EXE_filter");
const SEGMENTER: &str = env!("CARGO_BIN_EXE_segmenter");
const BAG: &str = env!("CARGO_BIN_EXE_bag");

fn p(path: &Path) -> String {
    path.to_string_lossy().into_owned()
}

fn run(exe: &str, args: &[&str]) -> Output {
    Command::new(exe)
        .args(args)
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("binary runs")
}

fn text(out: &Output) -> String {
    format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

fn run_ok(exe: &str, args: &[&str]) -> String {
    let out = run(exe, args);
    assert!(out.status.success(), "{exe} {args:?}: {}", text(&out));
    text(&out)
}

/// A camera bag of `frames` frames (with the truth) and the clusters the chain makes of
/// it, offline.
fn chain(dir: &Path, frames: u32) -> (PathBuf, PathBuf) {
    let camera = dir.join("camera.mcap");
    let filtered = dir.join("filtered.mcap");
    let clusters = dir.join("clusters.mcap");
    run_ok(
        CAMERA,
        &[
            "--output",
            &p(&camera),
            "--ros-args",
            "-p",
            &format!("frames:={frames}"),
            "-p",
            "rate_hz:=10.0",
            "-p",
            "seed:=11",
            // As the barn launch aims it: the floor within the filter's crop.
            "-p",
            "camera.pitch_deg:=15.0",
        ],
    );
    run_ok(FILTER, &["--input", &p(&camera), "--output", &p(&filtered)]);
    run_ok(
        SEGMENTER,
        &["--input", &p(&filtered), "--output", &p(&clusters)],
    );
    (camera, clusters)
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

fn on<T: livestock_perception::msg::RosMessage>(msgs: &[(String, Vec<u8>)], topic: &str) -> Vec<T> {
    msgs.iter()
        .filter(|(t, _)| t == topic)
        .map(|(_, d)| from_cdr::<T>(d).expect("decodes"))
        .collect()
}

/// Checks the measurer's output: one track over the frames, the withers height of the
/// track within 2% of the truth, a MarkerArray per BodySize that starts with DELETEALL.
fn check_sizes(sizes: &[BodySize], markers: &[MarkerArray], truth_withers_m: f64) {
    assert!(!sizes.is_empty(), "no BodySize published");
    assert_eq!(markers.len(), sizes.len(), "one MarkerArray per BodySize");
    for (i, b) in sizes.iter().enumerate() {
        assert_eq!(b.animal_id, "track-1", "frame {i}: {b:?}");
        assert_eq!(b.species, "cattle");
        assert_eq!(b.header.frame_id, "ground");
        assert!(b.num_views >= 1 && b.num_views as usize <= i + 1);
    }
    let views: Vec<u32> = sizes.iter().map(|b| b.num_views).collect();
    assert!(views.windows(2).all(|w| w[1] >= w[0]), "{views:?}");
    for (b, m) in sizes.iter().zip(markers) {
        assert_eq!(m.markers[0].action, Marker::DELETEALL);
        assert!(m.markers.iter().all(|k| k.header == b.header));
        assert!(
            m.markers
                .iter()
                .any(|k| k.ns == "summary" && k.text.contains("track-1")),
            "{:?}",
            m.markers.iter().map(|k| &k.ns).collect::<Vec<_>>()
        );
    }
    let last = sizes.last().expect("not empty");
    let err = (last.withers_height_m - truth_withers_m).abs() / truth_withers_m;
    assert!(
        err < 0.02,
        "withers {} m against the truth {truth_withers_m} m: {:.2}%",
        last.withers_height_m,
        err * 100.0
    );
    assert!(last.confidence > 0.0 && last.confidence <= 1.0);
}

fn truth_withers(camera: &Path) -> f64 {
    let truth: Vec<BodySize> = on(&messages(camera), "/barn/truth/body_size");
    truth
        .first()
        .expect("the camera bag has its truth")
        .withers_height_m
}

#[test]
fn offline_chain_measures_the_largest_cluster_within_2_percent_of_truth() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (camera, clusters) = chain(dir.path(), 8);
    let sizes = dir.path().join("sizes.mcap");
    run_ok(
        MEASURER,
        &[
            "--input",
            &p(&clusters),
            "--output",
            &p(&sizes),
            "--ros-args",
            "-p",
            "input.label:=0",
        ],
    );
    let msgs = messages(&sizes);
    let b: Vec<BodySize> = on(&msgs, "/barn/body_size");
    let m: Vec<MarkerArray> = on(&msgs, "/barn/body_size/markers");
    assert_eq!(b.len(), 8, "every frame measured");
    assert_eq!(b.last().map(|b| b.num_views), Some(8));
    check_sizes(&b, &m, truth_withers(&camera));
}

/// The clouds on /barn/clusters of a bag.
fn cluster_clouds(bag: &Path) -> Vec<Cloud> {
    BagReader::open(bag)
        .expect("opens")
        .map(|m| m.expect("message"))
        .filter(|m| m.topic() == "/barn/clusters")
        .map(|m| m.decode_cloud().expect("cloud"))
        .collect()
}

/// A box of `n` points, every one labelled 0.
fn labelled(n: usize) -> Cloud {
    let pts: Vec<[f32; 3]> = (0..n)
        .map(|i| {
            let f = i as f32;
            [(f * 0.37) % 1.5, (f * 0.11) % 0.5, 0.5 + (f * 0.07) % 0.8]
        })
        .collect();
    Cloud::new(pts)
        .with_field(Field::from_u32("label", &vec![0; n]))
        .expect("field fits")
}

/// Frames the measurer cannot measure, with the label asked for and what the log says.
fn bad_frames() -> Vec<(Cloud, i64, &'static str)> {
    vec![
        (Cloud::new(Vec::new()), -1, "empty cloud"),
        (
            Cloud::new(vec![[f32::NAN; 3]; 500]),
            -1,
            "no finite point to measure (500 points",
        ),
        (
            Cloud::new(vec![[0.1, 0.2, 0.3]; 500]),
            0,
            "input.label is 0 but the cloud has no 'label' field",
        ),
        (labelled(1000), 3, "no point has label 3 (1000 points"),
    ]
}

#[test]
fn bad_frames_are_named_and_dropped_one_line_each() {
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("out.mcap");
    for (i, (cloud, label, why)) in bad_frames().into_iter().enumerate() {
        let input = dir.path().join(format!("bad{i}.mcap"));
        // The frame twice: both are dropped, and each is logged (log_period_s 0).
        cloud_bag(&input, &[cloud.clone(), cloud]);
        let o = run(
            MEASURER,
            &[
                "--input",
                &p(&input),
                "--output",
                &p(&out),
                "--ros-args",
                "-p",
                &format!("input.label:={label}"),
                "-p",
                "log_period_s:=0.0",
            ],
        );
        let t = text(&o);
        assert!(o.status.success(), "{t}");
        assert_eq!(t.matches("[WARN]").count(), 2, "{why}: {t}");
        assert!(t.contains(&format!("frame 1 dropped: {why}")), "{t}");
        assert!(t.contains(&format!("frame 2 dropped: {why}")), "{t}");
        assert!(
            t.contains("2 input frame(s), 2 dropped, 0 message(s)"),
            "{t}"
        );
        assert!(t.contains("measured 0 of 2 frame(s)"), "{t}");
        assert_eq!(messages(&out).len(), 0, "nothing published");
    }
}

#[test]
fn failures_are_rate_limited_and_counted() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("empty.mcap");
    let out = dir.path().join("out.mcap");
    cloud_bag(&input, &vec![Cloud::new(Vec::new()); 30]);
    let o = run(
        MEASURER,
        &[
            "--input",
            &p(&input),
            "--output",
            &p(&out),
            "--ros-args",
            "-p",
            "log_period_s:=3600.0",
        ],
    );
    let t = text(&o);
    assert!(o.status.success(), "{t}");
    // The first failure at once, the other 29 only in the summary.
    assert_eq!(t.matches("[WARN]").count(), 1, "{t}");
    assert!(t.contains("frame 1 dropped: empty cloud"), "{t}");
    assert!(
        t.contains("measured 0 of 30 frame(s), 0 track(s) started; last failure: empty cloud"),
        "{t}"
    );
}

#[test]
fn the_node_goes_on_after_bad_frames() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (camera, clusters) = chain(dir.path(), 4);
    // Empty, all NaN, and without a label field.
    let mut clouds: Vec<Cloud> = bad_frames().into_iter().map(|(c, ..)| c).take(3).collect();
    clouds.extend(cluster_clouds(&clusters));
    let input = dir.path().join("mixed.mcap");
    cloud_bag(&input, &clouds);
    let sizes = dir.path().join("sizes.mcap");
    let t = run_ok(
        MEASURER,
        &[
            "--input",
            &p(&input),
            "--output",
            &p(&sizes),
            "--ros-args",
            "-p",
            "input.label:=0",
        ],
    );
    assert!(
        t.contains("measured 4 of 7 frame(s), 1 track(s) started"),
        "{t}"
    );
    let msgs = messages(&sizes);
    let b: Vec<BodySize> = on(&msgs, "/barn/body_size");
    let m: Vec<MarkerArray> = on(&msgs, "/barn/body_size/markers");
    assert_eq!(b.len(), 4);
    check_sizes(&b, &m, truth_withers(&camera));
}

#[test]
fn bad_parameters_exit_non_zero_naming_them() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("in.mcap");
    cloud_bag(&input, &[labelled(300)]);
    let out = dir.path().join("out.mcap");
    for (name, value) in [
        ("species", "horse"),
        ("input.label", "-2"),
        ("input.label", "4294967296"),
        ("log_period_s", "-1.0"),
        ("markers.lifetime_s", ".nan"),
        ("track.max_jump_m", "0.0"),
        ("track.max_frames", "0"),
        ("measure.band_m", "0.0"),
        ("measure.withers_window", "[0.2, 0.1]"),
        ("weight.cattle_divisor", "-1.0"),
        ("species", "3"),
    ] {
        let rule = format!("{name}:={value}");
        let o = run(
            MEASURER,
            &[
                "--input",
                &p(&input),
                "--output",
                &p(&out),
                "--ros-args",
                "-p",
                &rule,
            ],
        );
        assert!(!o.status.success(), "{rule} succeeded");
        let t = text(&o);
        assert!(
            t.contains(&format!("'{name}'")),
            "{rule}: not named in: {t}"
        );
        assert!(!out.exists(), "{rule} wrote output");
    }
}

/// A domain id of this file's range no concurrently running test uses.
fn domain(offset: u16) -> String {
    (190 + offset + (std::process::id() % 5) as u16 * 4).to_string()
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

/// SIGTERM, then waits (bounded) for a clean exit; returns the child's stderr.
fn stop(mut child: Child) -> String {
    let status = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
    let exit = wait_exit(
        &mut child,
        Duration::from_secs(15),
        "measurer after SIGTERM",
    );
    let err = stderr_text(&mut child);
    assert!(exit.success(), "measurer exit {exit:?}: {err}");
    err
}

#[test]
fn on_dds_the_node_publishes_body_size_and_markers() {
    let dir = tempfile::tempdir().expect("temp dir");
    let (camera, clusters) = chain(dir.path(), 6);
    // Only the clusters, on the measurer's own input topic.
    let input = dir.path().join("model.mcap");
    cloud_bag(&input, &cluster_clouds(&clusters));
    let recorded = dir.path().join("recorded.mcap");
    let d = domain(0);
    let mut recorder = spawn(
        BAG,
        &[
            "record",
            "-o",
            &p(&recorded),
            "/barn/body_size",
            "/barn/body_size/markers",
            "--type",
            "/barn/body_size:=livestock_perception/msg/BodySize",
            "--type",
            "/barn/body_size/markers:=visualization_msgs/msg/MarkerArray",
            "--max-messages",
            "4",
        ],
        &d,
    );
    let measurer = spawn(MEASURER, &["--ros-args", "-p", "input.label:=0"], &d);
    let mut player = spawn(BAG, &["play", &p(&input), "--wait-for-readers", "20"], &d);
    assert!(wait_exit(&mut player, Duration::from_secs(60), "bag play").success());
    assert!(wait_exit(&mut recorder, Duration::from_secs(60), "bag record").success());
    let log = stop(measurer);
    let msgs = messages(&recorded);
    let b: Vec<BodySize> = on(&msgs, "/barn/body_size");
    let m: Vec<MarkerArray> = on(&msgs, "/barn/body_size/markers");
    assert!(!b.is_empty() && !m.is_empty(), "{msgs:?}\n{log}");
    let n = b.len().min(m.len());
    check_sizes(&b[..n], &m[..n], truth_withers(&camera));
    assert!(log.contains("track-1 cattle: withers "), "{log}");
}
