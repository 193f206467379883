//! `launch_configs/rig.launch.yaml`: the three-camera rig barn. Its dry run shows the
//! eight nodes; run for real (a few frames, bounded) on DDS, the stitcher pairs the three
//! cameras, takes their extrinsics from /tf_static and publishes the model in the barn
//! frame, which `topic echo` receives.
//!
//! ROS_DOMAIN_ID 220-229 (by process id), a range no other test uses, so a second copy
//! of the suite running at the same time rarely shares it.

#[path = "support/process.rs"]
mod process;

use process::wait_exit;
use std::fs::File;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn rig_launch() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("launch_configs/rig.launch.yaml")
}

fn launch() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_launch"));
    c.env_remove("LIVESTOCK_PERCEPTION_SHARE")
        .env_remove("LIVESTOCK_PERCEPTION_PREFIX");
    c
}

#[test]
fn dry_run_shows_three_cameras_three_filters_the_stitcher_and_the_measurer() {
    let out = launch()
        .arg(rig_launch())
        .arg("--dry-run")
        .output()
        .expect("runs");
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lines: Vec<&str> = text.lines().filter(|l| l.contains("--ros-args")).collect();
    assert_eq!(lines.len(), 8, "{text}");
    for ns in ["/barn/left", "/barn/front", "/barn/top"] {
        let cams = lines
            .iter()
            .filter(|l| l.contains("camera_driver") && l.contains(&format!("__ns:={ns}")))
            .count();
        assert_eq!(cams, 1, "{ns}: {text}");
    }
    assert!(text.contains("mode:=rig"), "{text}");
}

#[test]
fn the_rig_publishes_one_model_in_the_barn_frame() {
    let dir = tempfile::tempdir().expect("tempdir");
    let domain = (220 + std::process::id() % 10).to_string();
    let domain = domain.as_str();
    let echo_out = dir.path().join("echo.txt");
    let mut echo = Command::new(env!("CARGO_BIN_EXE_topic"))
        .args(["echo", "/barn/animal/model", "--once", "--timeout", "90"])
        .env("ROS_DOMAIN_ID", domain)
        .stdin(Stdio::null())
        .stdout(File::create(&echo_out).expect("file"))
        .stderr(Stdio::piped())
        .spawn()
        .expect("topic starts");
    let log = dir.path().join("launch.txt");
    let mut run = launch()
        .arg(rig_launch())
        .args(["frames:=6", "rate_hz:=2.0"])
        .env("ROS_DOMAIN_ID", domain)
        .stdin(Stdio::null())
        .stdout(File::create(&log).expect("file"))
        .stderr(Stdio::from(
            File::create(dir.path().join("launch.err")).expect("file"),
        ))
        .spawn()
        .expect("launch starts");
    let status = wait_exit(&mut run, Duration::from_secs(150), "the rig launch");
    let text = std::fs::read_to_string(&log).unwrap_or_default()
        + &std::fs::read_to_string(dir.path().join("launch.err")).unwrap_or_default();
    let echo_status = wait_exit(&mut echo, Duration::from_secs(100), "topic echo");
    let echoed = std::fs::read_to_string(&echo_out).unwrap_or_default();
    assert!(status.success(), "{text}");
    assert!(
        text.contains("extrinsics of") && text.contains("model of"),
        "the stitcher made no model:\n{text}"
    );
    assert!(echo_status.success(), "no model echoed:\n{text}");
    assert!(echoed.contains("frame_id: barn"), "{echoed}");
}
