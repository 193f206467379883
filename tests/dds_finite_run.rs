//! A finite run loses no frame: `camera_driver frames:=100` -> `filter`, both started at
//! once by `launch` (as `ros2 launch ... frames:=100` does), ten times over; every run's
//! filter must report all 100 frames. The camera waits for the filter's reader before its
//! first frame (`wait_for_readers`), which is what this checks.
//!
//! Waits are bounded (the launch is killed past its limit); no fixed sleep is an assertion.

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const LAUNCH: &str = env!("CARGO_BIN_EXE_launch");
const RUNS: usize = 10;
const FRAMES: usize = 100;
/// One run: up to 1 s of waiting for readers, 2 s of frames at 50 Hz, and start-up.
const RUN_LIMIT: Duration = Duration::from_secs(60);

/// The camera -> filter pipeline as a launch file: the camera ends the launch when done.
fn launch_file(dir: &std::path::Path) -> std::path::PathBuf {
    let path = dir.join("finite.launch.yaml");
    let text = format!(
        r#"launch:
- node:
    pkg: "livestock_perception"
    exec: "camera_driver"
    name: "camera_driver"
    namespace: "/barn"
    on_exit: "shutdown"
    param:
    - {{name: "frames", value: {FRAMES}}}
    - {{name: "rate_hz", value: 50.0}}
- node:
    pkg: "livestock_perception"
    exec: "filter"
    name: "filter"
    namespace: "/barn"
    param:
    - {{name: "chain", value: "[crop]"}}
    - {{name: "wait_for_readers", value: 2.0}}
"#
    );
    std::fs::write(&path, text).expect("launch file written");
    path
}

/// Runs the launch once; returns its output (stdout and stderr).
fn run_once(file: &std::path::Path, domain: &str) -> String {
    let mut child = Command::new(LAUNCH)
        .arg(file)
        .env("ROS_DOMAIN_ID", domain)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("launch starts");
    let mut stdout = child.stdout.take().expect("piped");
    let mut stderr = child.stderr.take().expect("piped");
    let out = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stdout.read_to_string(&mut s);
        s
    });
    let err = std::thread::spawn(move || {
        let mut s = String::new();
        let _ = stderr.read_to_string(&mut s);
        s
    });
    let deadline = Instant::now() + RUN_LIMIT;
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait works") {
            break Some(status);
        }
        if Instant::now() >= deadline {
            let _ = child.kill();
            let _ = child.wait();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let text = format!(
        "{}{}",
        out.join().unwrap_or_default(),
        err.join().unwrap_or_default()
    );
    assert!(
        status.is_some_and(|s| s.success()),
        "launch did not end cleanly within {RUN_LIMIT:?} ({status:?}):\n{text}"
    );
    text
}

/// The frame count of the filter's closing line.
fn filter_frames(text: &str) -> Option<usize> {
    text.lines()
        .filter(|l| l.starts_with("[filter]"))
        .find_map(|l| l.split("shutting down after ").nth(1))
        .and_then(|rest| rest.split(' ').next())
        .and_then(|n| n.parse().ok())
}

#[test]
fn hundred_frames_sent_are_hundred_processed_ten_times() {
    let dir = tempfile::tempdir().expect("temp dir");
    let file = launch_file(dir.path());
    let domain = (144 + std::process::id() % 4).to_string();
    let mut counts = Vec::new();
    for run in 1..=RUNS {
        let text = run_once(&file, &domain);
        let n = filter_frames(&text)
            .unwrap_or_else(|| panic!("run {run}: the filter logged no frame count:\n{text}"));
        assert!(
            text.contains(&format!("source exhausted after {FRAMES} frame(s)")),
            "run {run}: the camera did not send {FRAMES} frames:\n{text}"
        );
        counts.push(n);
    }
    assert_eq!(
        counts,
        vec![FRAMES; RUNS],
        "frames the filter processed, per run"
    );
}
