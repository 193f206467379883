//! The `launch` binary: `--dry-run` of the shipped launch files, errors, and running
//! nodes (small shell scripts standing in for them): output prefixes, exit statuses,
//! and stopping on Ctrl-C, SIGTERM and a dying node.

use std::io::{BufRead, BufReader, Read};
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Output, Stdio};
use std::sync::{Arc, Mutex, RwLock};
use std::time::{Duration, Instant};

/// Held for writing while a script is written, for reading while a process is spawned:
/// a process forked while a script is open for writing would make running that script
/// fail ("text file busy").
static FORK: RwLock<()> = RwLock::new(());

/// How long anything may take before a test gives up.
const DEADLINE: Duration = Duration::from_secs(20);

fn manifest() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn barn() -> PathBuf {
    manifest().join("launch_configs/barn.launch.yaml")
}

fn launch() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_launch"));
    c.env_remove("LIVESTOCK_PERCEPTION_SHARE")
        .env_remove("LIVESTOCK_PERCEPTION_PREFIX");
    c
}

fn spawn(cmd: &mut Command) -> Child {
    let _guard = FORK.read().expect("lock");
    cmd.stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("launch starts")
}

/// Runs `cmd` to its end (bounded by [`DEADLINE`]).
fn output(cmd: &mut Command) -> Output {
    let child = spawn(cmd);
    let mut running = Running::new(child);
    let status = running.wait();
    Output {
        status,
        stdout: running.stdout().join("\n").into_bytes(),
        stderr: running.stderr().join("\n").into_bytes(),
    }
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

fn write_script(path: &Path, body: &str) {
    let _guard = FORK.write().expect("lock");
    std::fs::write(path, body).expect("write script");
    std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).expect("chmod");
}

/// A temp dir with the stand-in nodes:
/// - `echo.sh ARGS`: prints its arguments and `$ROS_DOMAIN_ID $GREETING`, a line on
///   stderr, and exits with `$EXIT` (default 0); with `AFTER_WAITER` set it first waits
///   until a waiter has set its traps (so that the SIGINT its exit brings is one the
///   waiter handles, however loaded the machine);
/// - `waiter.sh`: prints `ready`, then on SIGINT prints `got INT` and exits 0 (on
///   SIGTERM `got TERM`);
/// - `stubborn.sh`: prints `ready` and ignores SIGINT;
/// - `suicide.sh`: once a waiter has its traps set, kills itself with SIGKILL.
fn scripts() -> tempfile::TempDir {
    let dir = tempfile::tempdir().expect("temp dir");
    write_script(
        &dir.path().join("echo.sh"),
        "#!/bin/sh\nif [ -n \"${AFTER_WAITER:-}\" ]; then\n  while [ ! -e \"$(dirname \"$0\")/waiter.ready\" ]; do sleep 0.02; done\nfi\necho \"args: $*\"\necho \"env: ${ROS_DOMAIN_ID:-unset} ${GREETING:-none}\"\necho \"on stderr\" >&2\nexit \"${EXIT:-0}\"\n",
    );
    write_script(
        &dir.path().join("waiter.sh"),
        "#!/bin/sh\ntrap 'echo \"got INT\"; exit 0' INT\ntrap 'echo \"got TERM\"; exit 0' TERM\ntouch \"$(dirname \"$0\")/waiter.ready\"\necho ready\nwhile :; do sleep 0.05; done\n",
    );
    write_script(
        &dir.path().join("stubborn.sh"),
        "#!/bin/sh\ntrap 'echo \"ignoring INT\"' INT\necho ready\nwhile :; do sleep 0.05; done\n",
    );
    write_script(
        &dir.path().join("suicide.sh"),
        "#!/bin/sh\nwhile [ ! -e \"$(dirname \"$0\")/waiter.ready\" ]; do sleep 0.02; done\necho bye\nkill -KILL $$\n",
    );
    dir
}

fn write_launch(dir: &Path, name: &str, body: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, body).expect("write launch file");
    path
}

/// A running `launch`, its output collected line by line.
struct Running {
    child: Child,
    stdout: Arc<Mutex<Vec<String>>>,
    stderr: Arc<Mutex<Vec<String>>>,
}

fn collect(source: impl Read + Send + 'static) -> Arc<Mutex<Vec<String>>> {
    let lines = Arc::new(Mutex::new(Vec::new()));
    let sink = lines.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(source).lines() {
            let Ok(line) = line else { break };
            sink.lock().expect("lock").push(line);
        }
    });
    lines
}

impl Running {
    fn new(mut child: Child) -> Running {
        let stdout = collect(child.stdout.take().expect("stdout piped"));
        let stderr = collect(child.stderr.take().expect("stderr piped"));
        Running {
            child,
            stdout,
            stderr,
        }
    }

    fn start(cmd: &mut Command) -> Running {
        Running::new(spawn(cmd))
    }

    fn stdout(&self) -> Vec<String> {
        self.stdout.lock().expect("lock").clone()
    }

    fn stderr(&self) -> Vec<String> {
        self.stderr.lock().expect("lock").clone()
    }

    /// Waits until stdout has every line of `lines`.
    fn wait_for_stdout(&mut self, lines: &[&str]) {
        let deadline = Instant::now() + DEADLINE;
        while !lines.iter().all(|l| self.stdout().iter().any(|s| s == l)) {
            if let Ok(Some(status)) = self.child.try_wait() {
                panic!(
                    "launch exited ({status}) before printing {lines:?}\nstdout: {:?}\nstderr: {:?}",
                    self.stdout(),
                    self.stderr()
                );
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!(
                    "no {lines:?} within {DEADLINE:?}\nstdout: {:?}\nstderr: {:?}",
                    self.stdout(),
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }

    /// Waits for launch to exit (then for its output to be read in full).
    fn wait(&mut self) -> ExitStatus {
        let deadline = Instant::now() + DEADLINE;
        let status = loop {
            if let Some(status) = self.child.try_wait().expect("try_wait") {
                break status;
            }
            if Instant::now() > deadline {
                let _ = self.child.kill();
                panic!(
                    "launch did not exit within {DEADLINE:?}\nstdout: {:?}\nstderr: {:?}",
                    self.stdout(),
                    self.stderr()
                );
            }
            std::thread::sleep(Duration::from_millis(10));
        };
        // The collectors end at EOF, which follows the exit closely.
        let settle = Instant::now() + Duration::from_secs(5);
        while Arc::strong_count(&self.stdout) + Arc::strong_count(&self.stderr) > 2
            && Instant::now() < settle
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        status
    }

    fn signal(&self, signal: &str) {
        let mut kill = Command::new("kill");
        kill.args(["-s", signal, &self.child.id().to_string()]);
        let status = {
            let _guard = FORK.read().expect("lock");
            kill.status().expect("kill runs")
        };
        assert!(status.success(), "kill -s {signal} works");
    }
}

impl Drop for Running {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// Splits a dry-run line into the program's file name and the rest.
fn program_and_args(line: &str) -> (String, String) {
    let (program, rest) = line.split_once(' ').unwrap_or((line, ""));
    let name = Path::new(program)
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    (name, rest.to_string())
}

// ---------------------------------------------------------------------------------------
// --dry-run, --show-args, --help

#[test]
fn dry_run_of_barn_shows_each_nodes_argv() {
    let out = output(launch().arg(barn()).arg("--dry-run"));
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    let lines: Vec<(String, String)> = stdout.lines().map(program_and_args).collect();
    assert_eq!(
        lines,
        vec![
            (
                "camera_driver".to_string(),
                "--ros-args -r __node:=camera_driver -r __ns:=/barn -p frames:=0 -p rate_hz:=10.0 -p species:=cattle -p camera.pitch_deg:=15.0"
                    .to_string()
            ),
            (
                "filter".to_string(),
                "--ros-args -r __node:=filter -r __ns:=/barn -p 'chain:=[crop,statistical_outlier,voxel_grid]'".to_string()
            ),
            (
                "segmenter".to_string(),
                "--ros-args -r __node:=segmenter -r __ns:=/barn".to_string()
            ),
            (
                "vfh_classifier".to_string(),
                "--ros-args -r __node:=vfh_classifier -r __ns:=/barn -p 'viewpoint:=[0.0, 0.0, 1.2]'".to_string()
            ),
            (
                "icp_stitcher".to_string(),
                "--ros-args -r __node:=icp_stitcher -r __ns:=/barn -p mode:=sequence -p views:=10 -r clusters:=animal/points".to_string()
            ),
            (
                "mesher".to_string(),
                "--ros-args -r __node:=mesher -r __ns:=/barn".to_string()
            ),
            (
                "measurer".to_string(),
                "--ros-args -r __node:=measurer -r __ns:=/barn -p input.label:=-1 -p species:=cattle".to_string()
            ),
        ]
    );
}

#[test]
fn dry_run_finds_the_packages_executables_next_to_launch() {
    let out = output(launch().arg(barn()).arg("--dry-run"));
    let stdout = text(&out.stdout);
    let filter_line = stdout
        .lines()
        .find(|l| l.contains("__node:=filter"))
        .expect("a filter line");
    let program = filter_line.split(' ').next().unwrap_or_default();
    let launch_dir = Path::new(env!("CARGO_BIN_EXE_launch"))
        .parent()
        .expect("launch is in a folder");
    assert_eq!(
        Path::new(program),
        launch_dir.join("filter"),
        "the filter binary cargo built next to launch"
    );
}

#[test]
fn dry_run_with_launch_arguments() {
    let out = output(
        launch()
            .arg(barn())
            .args(["--dry-run", "frames:=25", "rate_hz:=2.5"]),
    );
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    let first = stdout.lines().next().map(program_and_args);
    assert_eq!(
        first,
        Some((
            "camera_driver".to_string(),
            "--ros-args -r __node:=camera_driver -r __ns:=/barn -p frames:=25 -p rate_hz:=2.5 -p species:=cattle -p camera.pitch_deg:=15.0"
                .to_string()
        ))
    );
}

#[test]
fn package_form_finds_the_launch_file_in_the_share_directory() {
    let by_path = output(launch().arg(barn()).arg("--dry-run"));
    let by_package = output(
        launch()
            .args(["livestock_perception", "barn.launch.yaml", "--dry-run"])
            .env("LIVESTOCK_PERCEPTION_SHARE", manifest()),
    );
    assert!(by_package.status.success(), "{}", text(&by_package.stderr));
    assert_eq!(text(&by_package.stdout), text(&by_path.stdout));
    let other = output(launch().args(["turtlesim", "x.launch.yaml"]));
    assert_eq!(other.status.code(), Some(2));
    assert!(text(&other.stderr).contains("package 'turtlesim' is not known here"));
}

#[test]
fn show_args_lists_the_launch_arguments() {
    let out = output(launch().arg(barn()).arg("--show-args"));
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(stdout.contains("'frames':"), "{stdout}");
    assert!(stdout.contains("(default: '0')"), "{stdout}");
    assert!(stdout.contains("'rate_hz':"), "{stdout}");
    assert!(stdout.contains("(default: '10.0')"), "{stdout}");
}

#[test]
fn help_and_bad_command_lines() {
    let out = output(launch().arg("--help"));
    assert!(out.status.success());
    assert!(text(&out.stdout).starts_with("usage: launch FILE [--dry-run]"));
    for args in [
        &[][..],
        &["barn.launch.yaml", "--verbose"][..],
        &["a", "b", "c"][..],
        &["barn.launch.yaml", "--grace", "soon"][..],
    ] {
        let out = output(launch().args(args));
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        assert!(text(&out.stderr).starts_with("launch: "), "{args:?}");
    }
}

// ---------------------------------------------------------------------------------------
// Errors

#[test]
fn launch_file_errors_are_one_line_with_status_2() {
    let dir = scripts();
    let cases: &[(&str, &str)] = &[
        (
            "launch:\n- node:\n    exec: \"filter\"\n    parm: []\n",
            "bad.launch.yaml:4: unknown key `parm` in node `filter`",
        ),
        (
            "launch:\n- node:\n    name: \"filter\"\n",
            "bad.launch.yaml:2: node `filter` has no `exec`",
        ),
        (
            "launch:\n- node: {exec: \"filter\"\n",
            "bad.launch.yaml:3: malformed YAML",
        ),
        (
            "launch:\n- node: {exec: \"$(exe filter)\"}\n",
            "bad.launch.yaml:2: unknown substitution `$(exe)`",
        ),
        (
            "launch:\n- node: {pkg: \"turtlesim\", exec: \"turtlesim_node\"}\n",
            "bad.launch.yaml:2: node `turtlesim_node`: package `turtlesim` is not livestock_perception",
        ),
        (
            "launch:\n- executable: {cmd: \"ls\"}\n",
            "bad.launch.yaml:2: action `executable` is not supported by this launcher",
        ),
    ];
    for (body, expected) in cases {
        let file = write_launch(dir.path(), "bad.launch.yaml", body);
        let out = output(launch().arg(&file).arg("--dry-run").current_dir(dir.path()));
        let stderr = text(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{body}: {stderr}");
        assert_eq!(stderr.lines().count(), 1, "one line: {stderr}");
        assert!(
            stderr.starts_with("launch: ") && stderr.contains(expected),
            "for\n{body}\ngot:      {stderr}\nexpected: {expected}"
        );
        assert!(out.stdout.is_empty());
    }
    let out = output(launch().arg(barn()).args(["--dry-run", "frame:=1"]));
    assert_eq!(out.status.code(), Some(2));
    assert!(text(&out.stderr).contains(
        "unknown launch argument `frame` on the command line (this file declares: frames, rate_hz, species)"
    ));
}

#[test]
fn a_missing_executable_starts_nothing() {
    let dir = scripts();
    let file = write_launch(
        dir.path(),
        "missing.launch.yaml",
        "launch:\n- node: {exec: \"./waiter.sh\", name: \"waiter\"}\n- node: {pkg: \"livestock_perception\", exec: \"no_such_node\", name: \"ghost\"}\n",
    );
    let out = output(launch().arg(&file));
    let stderr = text(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(
        stderr.contains(":3: executable `no_such_node` of node `ghost` not found"),
        "{stderr}"
    );
    assert!(!stderr.contains("started"), "{stderr}");
    // A dry run only warns.
    let out = output(launch().arg(&file).arg("--dry-run"));
    assert!(out.status.success());
    assert!(text(&out.stdout).contains("no_such_node --ros-args -r __node:=ghost"));
    assert!(text(&out.stderr).contains("warning: executable `no_such_node`"));
}

// ---------------------------------------------------------------------------------------
// Running nodes

#[test]
fn nodes_output_is_prefixed_and_all_exiting_0_exits_0() {
    let dir = scripts();
    let file = write_launch(
        dir.path(),
        "ok.launch.yaml",
        r#"
launch:
- arg: {name: "greeting", default: "moo"}
- node:
    exec: "./echo.sh"
    name: "first"
    namespace: "/barn"
    param:
    - {name: "chain", value: "[crop]"}
    args: "--input 'a b.pcd'"
    env:
    - {name: "GREETING", value: "$(var greeting)"}
- node:
    exec: "$(dirname)/echo.sh"
    exec_name: "second"
"#,
    );
    let mut running = Running::start(
        launch()
            .arg(&file)
            .arg("greeting:=baa")
            .env("ROS_DOMAIN_ID", "7"),
    );
    let status = running.wait();
    let (stdout, stderr) = (running.stdout(), running.stderr());
    assert!(status.success(), "{status}\n{stderr:?}");
    for line in [
        "[first] args: --input a b.pcd --ros-args -r __node:=first -r __ns:=/barn -p chain:=[crop]",
        "[first] env: 7 baa",
        "[second] args: ",
        "[second] env: 7 none",
    ] {
        assert!(stdout.iter().any(|l| l == line), "{line:?} in {stdout:?}");
    }
    for line in [
        "[first] on stderr",
        "[second] on stderr",
        "[launch] first finished (exit status 0)",
        "[launch] second finished (exit status 0)",
    ] {
        assert!(stderr.iter().any(|l| l == line), "{line:?} in {stderr:?}");
    }
}

#[test]
fn a_dying_node_stops_the_others_and_fails_the_launch() {
    let dir = scripts();
    let file = write_launch(
        dir.path(),
        "die.launch.yaml",
        r#"
launch:
- node: {exec: "./waiter.sh", name: "waiter"}
- node:
    exec: "./echo.sh"
    name: "bad"
    env: [{name: "EXIT", value: "3"}, {name: "AFTER_WAITER", value: "1"}]
"#,
    );
    let mut running = Running::start(launch().arg(&file));
    let status = running.wait();
    let (stdout, stderr) = (running.stdout(), running.stderr());
    assert_eq!(status.code(), Some(1), "{stdout:?}\n{stderr:?}");
    assert!(
        stderr
            .iter()
            .any(|l| l == "[launch] bad died (exit status 3)"),
        "{stderr:?}"
    );
    assert!(stdout.iter().any(|l| l == "[waiter] got INT"), "{stdout:?}");
    assert!(
        stderr
            .iter()
            .any(|l| l == "[launch] waiter stopped (exit status 0)"),
        "{stderr:?}"
    );
}

#[test]
fn on_exit_shutdown_stops_the_launch_when_that_node_finishes() {
    let dir = scripts();
    let file = write_launch(
        dir.path(),
        "on_exit.launch.yaml",
        r#"
launch:
- node: {exec: "./waiter.sh", name: "waiter"}
- node:
    exec: "./echo.sh"
    name: "source"
    on_exit: "shutdown"
    env: [{name: "AFTER_WAITER", value: "1"}]
"#,
    );
    let mut running = Running::start(launch().arg(&file));
    let status = running.wait();
    let (stdout, stderr) = (running.stdout(), running.stderr());
    assert!(status.success(), "{status}\n{stderr:?}");
    assert!(
        stderr
            .iter()
            .any(|l| l == "[launch] source has on_exit: shutdown"),
        "{stderr:?}"
    );
    assert!(stdout.iter().any(|l| l == "[waiter] got INT"), "{stdout:?}");
    let bad = write_launch(
        dir.path(),
        "bad_on_exit.launch.yaml",
        "launch:\n- node: {exec: \"./echo.sh\", on_exit: \"respawn\"}\n",
    );
    let out = output(launch().arg(&bad));
    assert_eq!(out.status.code(), Some(2));
    assert!(
        text(&out.stderr).contains("only 'shutdown'"),
        "{}",
        text(&out.stderr)
    );
}

#[test]
fn a_node_killed_by_a_signal_is_reported() {
    let dir = scripts();
    let file = write_launch(
        dir.path(),
        "killed.launch.yaml",
        "launch:\n- node: {exec: \"./waiter.sh\", name: \"waiter\"}\n- node: {exec: \"./suicide.sh\", name: \"victim\"}\n",
    );
    let mut running = Running::start(launch().arg(&file));
    let status = running.wait();
    let (stdout, stderr) = (running.stdout(), running.stderr());
    assert_eq!(status.code(), Some(1), "{stderr:?}");
    assert!(
        stderr
            .iter()
            .any(|l| l == "[launch] victim died (killed by signal 9)"),
        "{stderr:?}"
    );
    assert!(stdout.iter().any(|l| l == "[waiter] got INT"), "{stdout:?}");
}

fn two_waiters(dir: &Path) -> PathBuf {
    write_launch(
        dir,
        "wait.launch.yaml",
        "launch:\n- node: {exec: \"./waiter.sh\", name: \"cow\"}\n- node: {exec: \"./waiter.sh\", name: \"sheep\"}\n",
    )
}

#[test]
fn ctrl_c_is_forwarded_to_every_node() {
    let dir = scripts();
    let mut running = Running::start(launch().arg(two_waiters(dir.path())));
    running.wait_for_stdout(&["[cow] ready", "[sheep] ready"]);
    let sent = Instant::now();
    running.signal("INT");
    let status = running.wait();
    assert!(
        sent.elapsed() < Duration::from_secs(5),
        "stopped in {:?}",
        sent.elapsed()
    );
    let (stdout, stderr) = (running.stdout(), running.stderr());
    assert!(status.success(), "{status}\n{stderr:?}");
    for line in ["[cow] got INT", "[sheep] got INT"] {
        assert!(stdout.iter().any(|l| l == line), "{line:?} in {stdout:?}");
    }
    assert_eq!(
        stdout.iter().filter(|l| l.ends_with("got INT")).count(),
        2,
        "one SIGINT each: {stdout:?}"
    );
    assert!(
        stderr.iter().any(|l| l == "[launch] interrupted"),
        "{stderr:?}"
    );
}

#[test]
fn sigterm_stops_the_nodes_too() {
    let dir = scripts();
    let mut running = Running::start(launch().arg(two_waiters(dir.path())));
    running.wait_for_stdout(&["[cow] ready", "[sheep] ready"]);
    running.signal("TERM");
    let status = running.wait();
    let stdout = running.stdout();
    assert!(status.success(), "{status}");
    for line in ["[cow] got INT", "[sheep] got INT"] {
        assert!(stdout.iter().any(|l| l == line), "{line:?} in {stdout:?}");
    }
}

#[test]
fn a_node_ignoring_sigint_is_killed_after_the_grace_period() {
    let dir = scripts();
    let file = write_launch(
        dir.path(),
        "stubborn.launch.yaml",
        "launch:\n- node: {exec: \"./stubborn.sh\", name: \"mule\"}\n- node: {exec: \"./waiter.sh\", name: \"cow\"}\n",
    );
    let mut running = Running::start(launch().arg(&file).args(["--grace", "0.3"]));
    running.wait_for_stdout(&["[mule] ready", "[cow] ready"]);
    running.signal("INT");
    let status = running.wait();
    let (stdout, stderr) = (running.stdout(), running.stderr());
    assert_eq!(status.code(), Some(1), "{stderr:?}");
    assert!(
        stdout.iter().any(|l| l == "[mule] ignoring INT"),
        "{stdout:?}"
    );
    assert!(stdout.iter().any(|l| l == "[cow] got INT"), "{stdout:?}");
    assert!(
        stderr
            .iter()
            .any(|l| l == "[launch] mule did not exit within 0.3 s of SIGINT: killing it"),
        "{stderr:?}"
    );
    assert!(
        stderr
            .iter()
            .any(|l| l == "[launch] mule stopped badly (killed by signal 9)"),
        "{stderr:?}"
    );
}
