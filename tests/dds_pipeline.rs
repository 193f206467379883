//! DDS integration: `bag play` -> `filter` -> `bag record`, each a process on its own
//! ROS_DOMAIN_ID-isolated graph, and the recorder's Ctrl-C / kill behaviour.
//!
//! Waits are bounded and poll for a condition; no fixed sleep is an assertion.

mod support;

use livestock_perception::bag::{BagReader, ReadOptions};
use livestock_perception::msg::BodySize;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};
use support::body_size_bag;
use support::process::wait_exit;

const CAMERA: &str = env!("CARGO_BIN_EXE_camera_driver");
const FILTER: &str = env!("CARGO_BIN_EXE_filter");
const BAG: &str = env!("CARGO_BIN_EXE_bag");

/// A domain id no other test in this file uses (tests run in parallel).
fn domain(offset: u16) -> String {
    (120 + offset + (std::process::id() % 10) as u16 * 4).to_string()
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

fn run(exe: &str, args: &[&str]) {
    let out = Command::new(exe).args(args).output().expect("binary runs");
    assert!(
        out.status.success(),
        "{exe} {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
}

fn signal(child: &Child, sig: &str) {
    let status = Command::new("kill")
        .args([sig, &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
}

fn stop(mut child: Child) {
    signal(&child, "-TERM");
    wait_exit(&mut child, Duration::from_secs(15), "a node after SIGTERM");
}

/// (topic, payload) of every complete message, salvaging a file that was not finished.
fn messages(path: &Path) -> Vec<(String, Vec<u8>)> {
    let reader = BagReader::open_with_options(path, ReadOptions::salvage()).expect("opens");
    reader
        .salvage()
        .messages
        .into_iter()
        .map(|m| (m.topic().to_string(), m.data))
        .collect()
}

fn count_when(path: &Path, n: usize, limit: Duration) -> usize {
    let deadline = Instant::now() + limit;
    loop {
        let got = if path.exists() {
            messages(path).len()
        } else {
            0
        };
        if got >= n || Instant::now() >= deadline {
            return got;
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn play_filter_record_equals_offline_filter() {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("frames.mcap");
    let expected = dir.path().join("expected.mcap");
    let recorded = dir.path().join("recorded.mcap");
    let p = |p: &PathBuf| p.to_string_lossy().into_owned();
    let frames = 5;
    run(
        CAMERA,
        &[
            "--output",
            &p(&input),
            "--ros-args",
            "-p",
            &format!("frames:={frames}"),
            "-p",
            "rate_hz:=10.0",
        ],
    );
    run(FILTER, &["--input", &p(&input), "--output", &p(&expected)]);

    let d = domain(0);
    let mut recorder = spawn(
        BAG,
        &[
            "record",
            "-o",
            &p(&recorded),
            "/barn/points_filtered",
            "--type",
            "/barn/points_filtered:=sensor_msgs/msg/PointCloud2",
            "--max-messages",
            &frames.to_string(),
        ],
        &d,
    );
    let filter = spawn(FILTER, &[], &d);
    let mut player = spawn(BAG, &["play", &p(&input), "--wait-for-readers", "20"], &d);
    let status = wait_exit(&mut player, Duration::from_secs(60), "bag play");
    assert!(status.success(), "bag play failed");
    let status = wait_exit(&mut recorder, Duration::from_secs(60), "bag record");
    assert!(status.success(), "bag record failed");
    stop(filter);

    let want: Vec<Vec<u8>> = messages(&expected).into_iter().map(|(_, d)| d).collect();
    let got: Vec<(String, Vec<u8>)> = messages(&recorded);
    assert_eq!(want.len(), frames);
    assert_eq!(got.len(), frames, "every filtered frame recorded");
    for (i, ((topic, data), w)) in got.iter().zip(&want).enumerate() {
        assert_eq!(topic, "/barn/points_filtered");
        assert!(
            data == w,
            "frame {i}: the DDS output differs from the offline output"
        );
    }
}

fn recorder_keeps_everything(sig: &str, d: String) {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = dir.path().join("sizes.mcap");
    let out = dir.path().join("rec.mcap");
    let n = 8;
    body_size_bag(&input, n, 20_000_000);
    let p = |p: &PathBuf| p.to_string_lossy().into_owned();
    let mut recorder = spawn(
        BAG,
        &[
            "record",
            "-o",
            &p(&out),
            "/barn/body_size",
            "--type",
            "/barn/body_size:=livestock_perception/msg/BodySize",
        ],
        &d,
    );
    let mut player = spawn(BAG, &["play", &p(&input), "--wait-for-readers", "20"], &d);
    assert!(wait_exit(&mut player, Duration::from_secs(60), "bag play").success());
    // Received = on disk (the recorder closes a chunk after every message).
    let got = count_when(&out, n as usize, Duration::from_secs(30));
    assert_eq!(
        got, n as usize,
        "recorder received every message before the signal"
    );
    signal(&recorder, sig);
    let status = wait_exit(
        &mut recorder,
        Duration::from_secs(15),
        "bag record after a signal",
    );
    let kept = messages(&out);
    assert_eq!(kept.len(), n as usize, "nothing received is lost ({sig})");
    let ids: Vec<String> = kept
        .iter()
        .map(|(_, data)| {
            livestock_perception::msg::from_cdr::<BodySize>(data)
                .expect("decodes")
                .animal_id
        })
        .collect();
    assert_eq!(ids, (0..n).map(|i| format!("cow-{i}")).collect::<Vec<_>>());
    if sig != "-KILL" {
        assert!(status.success(), "recorder exits cleanly on {sig}");
        // A finished file: the normal (verifying) reader reads it to the end.
        let all: Result<Vec<_>, _> = BagReader::open(&out).expect("opens").collect();
        assert_eq!(all.expect("finished bag reads cleanly").len(), n as usize);
    }
}

#[test]
fn ctrl_c_during_record_loses_nothing() {
    recorder_keeps_everything("-INT", domain(1));
}

#[test]
fn sigterm_during_record_loses_nothing() {
    recorder_keeps_everything("-TERM", domain(2));
}

#[test]
fn killed_recorder_leaves_recoverable_messages() {
    recorder_keeps_everything("-KILL", domain(3));
}
