//! Range calibration end to end: the simulator's calibration scene with a 13 % short
//! ToF bias, `calibrate`'s fit, the filter's `range_correction` stage, a held-out barn
//! frame compared point by point with an unbiased camera's, and the tools' errors.

use livestock_perception::calibrate::{calibrate, CalibrateError, CalibrateParams, Targets};
use livestock_perception::camera::{Label, Scene, SensorModel, Shape, SimConfig, Simulator, Vec3};
use livestock_perception::cloud::Cloud;
use livestock_perception::filter::RangeCorrection;
use std::path::{Path, PathBuf};
use std::process::Command;

const FRAME: &str = "camera_optical_frame";
/// The cattle paper's ToF bias, mid-range: 13 % short.
const SCALE: f64 = 0.87;

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

fn targets() -> Targets {
    Targets::read(&repo("launch_configs/calibration_targets.yaml")).expect("the shipped targets")
}

fn sim(calibration: bool, range_scale: f64, seed: u64) -> Simulator {
    Simulator::new(SimConfig {
        calibration,
        sensor: SensorModel {
            range_scale,
            ..SensorModel::default()
        },
        seed,
        ..SimConfig::default()
    })
}

fn frames(sim: &Simulator, n: u64) -> Vec<Cloud> {
    (0..n)
        .map(|i| {
            sim.frame(i)
                .into_cloud()
                .expect("grid")
                .with_header(FRAME, i as i64)
        })
        .collect()
}

fn range(p: &[f32; 3]) -> f64 {
    p.iter()
        .map(|&v| f64::from(v) * f64::from(v))
        .sum::<f64>()
        .sqrt()
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

#[test]
fn thirteen_percent_short_targets_are_corrected_to_within_0_2_percent() {
    // Seed 11: not the bag's seed, so this is a second, independent calibration run.
    let frames = frames(&sim(true, SCALE, 11), 2);
    let cal = calibrate(&frames, &targets(), &CalibrateParams::default()).expect("fits");
    let f = &cal.correction;
    let found: Vec<&str> = cal
        .targets
        .iter()
        .filter(|t| t.found())
        .map(|t| t.name.as_str())
        .collect();
    // The cubes at 1.5 and 2.0 m are below this camera's field of view.
    assert_eq!(
        found,
        [
            "sphere_1.5m",
            "sphere_2.0m",
            "sphere_2.5m",
            "sphere_3.0m",
            "cube_2.5m",
            "cube_3.0m"
        ]
    );
    for t in cal.targets.iter().filter(|t| t.found()) {
        let raw = 100.0 * (t.measured_range_m() - t.true_range_m()) / t.true_range_m();
        let residual = t.residual_percent(f);
        println!(
            "{:<12} true {:.4} m  raw {raw:+.3} %  corrected {residual:+.4} %",
            t.name,
            t.true_range_m()
        );
        assert!((raw + 13.0).abs() < 0.5, "{}: raw error {raw} %", t.name);
        assert!(residual.abs() < 0.2, "{}: corrected {residual} %", t.name);
    }
    println!(
        "fit {}: RMS {:.4} %, largest single frame {:.4} %",
        f.polynomial_text(),
        cal.rms_percent,
        cal.max_abs_percent
    );
    assert!(cal.rms_percent < 0.1, "{}", cal.rms_percent);
    assert!(cal.max_abs_percent < 0.2, "{}", cal.max_abs_percent);
    // Degree 1: slope 1 / 0.87, offset near 0.
    let c = f.coefficients();
    assert!((c[1] * SCALE - 1.0).abs() < 0.003, "{c:?}");
    assert!(c[0].abs() < 0.01, "{c:?}");
    // The file says the same.
    let text = cal.to_yaml("test");
    assert_eq!(RangeCorrection::parse(&text).expect("reads back"), *f);
    assert!(text.contains("not_found:"), "{text}");
}

#[test]
fn held_out_barn_frame_matches_an_unbiased_camera_after_correction() {
    let cal = calibrate(
        &frames(&sim(true, SCALE, 11), 2),
        &targets(),
        &CalibrateParams::default(),
    )
    .expect("fits");
    // The barn with a cow: the same seed, so the same noise, dropouts, flying pixels.
    let seed = 23;
    let biased = sim(false, SCALE, seed).frame(0).into_cloud().expect("grid");
    let truth = sim(false, 1.0, seed).frame(0).into_cloud().expect("grid");
    let corrected = cal.correction.apply(&biased);
    assert_eq!(corrected.len(), truth.len());
    let mut raw = Vec::new();
    let mut after = Vec::new();
    for ((b, c), t) in biased
        .points()
        .iter()
        .zip(corrected.points())
        .zip(truth.points())
    {
        if t[0].is_finite() && c[0].is_finite() {
            raw.push(((range(b) - range(t)) / range(t)).abs());
            after.push(((range(c) - range(t)) / range(t)).abs());
        }
    }
    assert!(after.len() > 10_000, "{} pixels", after.len());
    let (raw, after) = (100.0 * median(raw), 100.0 * median(after));
    println!(
        "held-out barn frame, {} pixels: median |range error| {raw:.3} % raw, {after:.4} % corrected",
        biased.finite_indices().len()
    );
    assert!((raw - 13.0).abs() < 0.1, "raw {raw} %");
    assert!(after < 0.2, "corrected {after} %");
}

#[test]
fn no_target_too_few_and_degenerate_are_errors() {
    let frames = frames(&sim(true, SCALE, 11), 1);
    let params = CalibrateParams::default();
    // Targets where nothing stands (left of the field of view).
    let nowhere = Targets::parse(
        "format: livestock_perception/calibration_targets
version: 1
targets:
  - {name: left, kind: sphere, center_m: [-3.0, 0.0, 2.0], radius_m: 0.15}
  - {name: right, kind: cube, center_m: [3.0, 0.0, 2.0], side_m: 0.3}
",
    )
    .expect("valid");
    let e = calibrate(&frames, &nowhere, &params).expect_err("nothing there");
    assert!(matches!(e, CalibrateError::NoTargetsFound { .. }), "{e}");
    assert!(
        e.to_string().contains("left: 0 points in its footprint"),
        "{e}"
    );

    let mut two = targets();
    two.targets.truncate(2);
    let e = calibrate(&frames, &two, &params).expect_err("two of three");
    assert!(
        matches!(
            e,
            CalibrateError::TooFewTargets {
                found: 2,
                needed: 3,
                ..
            }
        ),
        "{e}"
    );
    let e = calibrate(
        &frames,
        &targets(),
        &CalibrateParams {
            degree: 3,
            min_targets: 7,
            ..CalibrateParams::default()
        },
    )
    .expect_err("6 of 7");
    assert!(e.to_string().contains("only 6 of 8"), "{e}");

    // Three spheres at the same range: a line through one range is not fixed.
    let mut scene = Scene::new();
    let cam = Vec3::new(0.0, -2.2, 1.2);
    for x in [-0.5, 0.0, 0.5] {
        scene.add(
            Shape::Sphere {
                center: cam + Vec3::new(x, 2.15, 0.0),
                radius: 0.15,
            },
            Label::Calibration,
        );
    }
    let config = SimConfig {
        sensor: SensorModel {
            range_scale: SCALE,
            ..SensorModel::default()
        },
        ..SimConfig::default()
    };
    let same = Simulator::with_scene(config, scene)
        .frame(0)
        .into_cloud()
        .expect("grid");
    let abreast = Targets::parse(
        "format: livestock_perception/calibration_targets
version: 1
targets:
  - {name: a, kind: sphere, center_m: [-0.5, 0.0, 2.15], radius_m: 0.15}
  - {name: b, kind: sphere, center_m: [0.0, 0.0, 2.15], radius_m: 0.15}
  - {name: c, kind: sphere, center_m: [0.5, 0.0, 2.15], radius_m: 0.15}
",
    )
    .expect("valid");
    let e = calibrate(&[same], &abreast, &params).expect_err("one range");
    assert!(matches!(e, CalibrateError::Degenerate(_)), "{e}");
    assert!(e.to_string().contains("span only"), "{e}");

    // Clouds in another frame than the description.
    let mut wrong = frames.clone();
    wrong[0].frame_id = "ground".into();
    let e = calibrate(&wrong, &targets(), &params).expect_err("frame");
    assert!(matches!(e, CalibrateError::WrongFrame { .. }), "{e}");
    assert!(matches!(
        calibrate(&[], &targets(), &params),
        Err(CalibrateError::NoFrames)
    ));
}

#[test]
fn calibrate_on_the_calibration_bag_then_the_filter_applies_it() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("range_correction.yaml");
    let run = Command::new(env!("CARGO_BIN_EXE_calibrate"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["--input", "bags/calibration.mcap", "--output"])
        .arg(&out)
        .output()
        .expect("runs");
    let stdout = String::from_utf8_lossy(&run.stdout);
    assert!(
        run.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&run.stderr)
    );
    assert!(
        stdout.contains("sphere_3.0m") && stdout.contains("cube_1.5m"),
        "{stdout}"
    );
    let f = RangeCorrection::read(&out).expect("a range correction file");
    let c = f.coefficients();
    assert_eq!(c.len(), 2);
    assert!((c[1] * SCALE - 1.0).abs() < 0.003, "{c:?}");
    let text = std::fs::read_to_string(&out).expect("written");
    assert!(
        text.contains("residual_percent") && text.contains("rms_m"),
        "{text}"
    );

    // The filter puts it in front of its chain.
    let filtered = dir.path().join("filtered.mcap");
    let run = Command::new(env!("CARGO_BIN_EXE_filter"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .args(["--input", "bags/calibration.mcap", "--output"])
        .arg(&filtered)
        .args(["--ros-args", "-p", "chain:=[range_correction]", "-p"])
        .arg(format!("range_correction.file:={}", out.display()))
        .output()
        .expect("runs");
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let read = |p: &Path| -> Vec<Cloud> {
        livestock_perception::bag::BagReader::open(p)
            .expect("bag")
            .map(|m| m.expect("message").decode_cloud().expect("cloud"))
            .collect()
    };
    let before = read(&repo("bags/calibration.mcap"));
    let after = read(&filtered);
    assert_eq!(before.len(), after.len());
    let (b, a) = (&before[0], &after[0]);
    let bi = b.finite_indices();
    assert_eq!(bi.len(), a.len(), "every finite point kept, in order");
    for (&i, q) in bi.iter().zip(a.points()).step_by(97) {
        let want = f.corrected_range(range(&b.points()[i]));
        assert!((range(q) - want).abs() < 1e-4, "{} vs {want}", range(q));
    }
}

#[test]
fn calibrate_tool_errors_are_clear() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = dir.path().join("rc.yaml");
    let run = |args: &[&str]| {
        let o = Command::new(env!("CARGO_BIN_EXE_calibrate"))
            .current_dir(env!("CARGO_MANIFEST_DIR"))
            .args(args)
            .output()
            .expect("runs");
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).to_string(),
        )
    };
    let o = out.to_str().expect("utf-8 path");
    let (code, err) = run(&[
        "--input",
        "bags/calibration.mcap",
        "--output",
        o,
        "--ros-args",
        "-r",
        "__ns:=/elsewhere",
    ]);
    assert_eq!(code, Some(1));
    assert!(
        err.contains("no PointCloud2 on /elsewhere/camera/points")
            && err.contains("/barn/camera/points"),
        "{err}"
    );
    let (code, err) = run(&[
        "--input",
        "bags/calibration.mcap",
        "--output",
        o,
        "--ros-args",
        "-p",
        "targets_file:=no_such_targets.yaml",
    ]);
    assert_eq!(code, Some(1));
    assert!(err.contains("no_such_targets.yaml"), "{err}");
    let (code, err) = run(&[
        "--input",
        "bags/calibration.mcap",
        "--output",
        o,
        "--ros-args",
        "-p",
        "degree:=5",
    ]);
    assert_eq!(code, Some(1));
    assert!(err.contains("'degree' must be 1, 2 or 3"), "{err}");
    let (code, err) = run(&["--input", "bags/no_such.mcap", "--output", o]);
    assert_eq!(code, Some(1));
    assert!(err.contains("no_such.mcap"), "{err}");
    let (code, err) = run(&[]);
    assert_eq!(code, Some(1));
    assert!(err.contains("--input BAG --output"), "{err}");
    assert!(!out.exists(), "nothing written on an error");
}

#[test]
fn the_papers_whole_bias_range_is_corrected() {
    // The cattle paper's raw ranges were 10-17 % short.
    for scale in [0.83, 0.90] {
        let frames = frames(&sim(true, scale, 12), 2);
        let cal = calibrate(&frames, &targets(), &CalibrateParams::default()).expect("fits");
        assert_eq!(cal.targets.iter().filter(|t| t.found()).count(), 6);
        let worst = cal
            .targets
            .iter()
            .filter(|t| t.found())
            .map(|t| t.residual_percent(&cal.correction).abs())
            .fold(0.0, f64::max);
        println!(
            "range_scale {scale}: {}, worst target {worst:.4} %",
            cal.correction.polynomial_text()
        );
        assert!(worst < 0.2, "scale {scale}: {worst} %");
        assert!((cal.correction.coefficients()[1] * scale - 1.0).abs() < 0.003);
    }
}

/// The issue's goal for the calibration: with a 13 % short ToF, the rig's errors after
/// `calibrate`'s correction are within 0.2 percentage points of the unbiased camera's,
/// dimension by dimension (the README's table: `accuracy --cattle 20 --sheep 10 --seed 5
/// --mode rig [--range-scale 0.87 --calibrate]`).
#[test]
fn the_calibrated_rig_measures_within_two_tenths_of_a_point_of_the_unbiased_camera() {
    use livestock_perception::accuracy::{self, stats, Mode, Outcome, RangeSetup};
    use livestock_perception::measure::{MeasureParams, Species};
    let text = std::fs::read_to_string(repo("launch_configs/calibration_targets.yaml"))
        .expect("the shipped targets");
    let correction = accuracy::fit_correction(SCALE, &text).expect("fits");
    let calibrated = RangeSetup {
        range_scale: Some(SCALE),
        correction: Some(correction),
        ..RangeSetup::default()
    };
    let params = MeasureParams::default();
    let run = |range: &RangeSetup| -> Vec<Outcome> {
        [(Species::Cattle, 20), (Species::Sheep, 10)]
            .into_iter()
            .flat_map(|(species, n)| (0..n).map(move |i| accuracy::case(species, 5, i)))
            .map(|case| accuracy::run_with(&case, Mode::Rig, &params, range).expect("runs"))
            .collect()
    };
    let unbiased = stats(&run(&RangeSetup::default()));
    let corrected = stats(&run(&calibrated));
    for (u, c) in unbiased.iter().zip(&corrected) {
        let (u_mean, c_mean) = (100.0 * u.mean_abs(), 100.0 * c.mean_abs());
        assert!(
            (c_mean - u_mean).abs() <= 0.2,
            "{}: {c_mean:.2} % after calibration vs {u_mean:.2} % unbiased",
            u.name
        );
        assert!(
            c.missing <= u.missing + 4,
            "{}: {} not measured after calibration vs {} unbiased",
            u.name,
            c.missing,
            u.missing
        );
    }
}
