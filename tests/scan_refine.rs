//! `scan --refine`: the three-camera rig's views (left, top, right around a cow, in that
//! order: the top view overlaps both sides, the right view alone overlaps the left one
//! only on the floor and the back) written as PCD + pose files, then the poses of the top
//! and right views perturbed by about 1.5 cm and 1 degree. Refined by ICP, each pose
//! comes back within 6 mm and 0.15 degree, and every dimension within 1 cm of (and
//! nearer than as given) the measurement with the true poses.

use anyhow::Result;
use livestock_perception::camera::driver;
use livestock_perception::camera::Simulator;
use livestock_perception::cloud::Cloud;
use livestock_perception::io::write_cloud;
use livestock_perception::measure::Species;
use livestock_perception::params::{ParamOverride, ParamValue, Params};
use livestock_perception::register::rig::refine_views;
use livestock_perception::register::IcpParams;
use livestock_perception::scan::{
    load_views, scan_files, scan_points, GroundHint, Rigid, ScanInput, ScanParams, ScanResult,
};
use nalgebra::{Rotation3, Vector3};
use std::path::Path;
use std::process::Command;

/// The rig's views: optical-frame points and `barn_from_sensor`.
fn rig() -> Result<Vec<(Vec<[f32; 3]>, Rigid)>> {
    let cameras: [[(&str, &str); 4]; 3] = [
        [
            ("seed", "41"),
            ("camera.position", "[0.0, -2.4, 1.2]"),
            ("camera.yaw_deg", "90.0"),
            ("camera.pitch_deg", "15.0"),
        ],
        [
            ("seed", "43"),
            ("camera.position", "[0.0, 0.0, 3.6]"),
            ("camera.yaw_deg", "0.0"),
            ("camera.pitch_deg", "90.0"),
        ],
        [
            ("seed", "42"),
            ("camera.position", "[0.0, 1.9, 1.3]"),
            ("camera.yaw_deg", "-90.0"),
            ("camera.pitch_deg", "15.0"),
        ],
    ];
    let mut views = Vec::new();
    for cam in cameras {
        let overrides = cam
            .iter()
            .chain(&[("animal.seed", "5")])
            .map(|(k, v)| {
                Ok(ParamOverride {
                    node: None,
                    name: (*k).into(),
                    value: ParamValue::parse(v).map_err(anyhow::Error::msg)?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let params = Params::resolve(
            &driver::info().params,
            "/barn/camera_driver",
            "camera_driver",
            &[],
            &overrides,
        )?;
        let config = driver::sim_config(&params)?;
        let sim = Simulator::new(config.clone());
        views.push((
            sim.frame(0).points,
            Rigid {
                rotation: config.pose.rotation,
                translation: config.pose.position,
            },
        ));
    }
    Ok(views)
}

fn pose_text(t: &Rigid) -> String {
    let v = t.to_row_major();
    (0..4)
        .map(|r| {
            (0..4)
                .map(|c| format!("{:.17}", v[4 * r + c]))
                .collect::<Vec<_>>()
                .join(" ")
                + "\n"
        })
        .collect()
}

/// Writes the views with their poses, view `k` premultiplied by `errors[k]`.
fn write(dir: &Path, views: &[(Vec<[f32; 3]>, Rigid)], errors: &[Rigid]) -> Result<Vec<ScanInput>> {
    let mut inputs = Vec::new();
    for (k, ((points, pose), error)) in views.iter().zip(errors).enumerate() {
        let cloud = dir.join(format!("view{k}.pcd"));
        let pose_file = dir.join(format!("view{k}.pose"));
        write_cloud(&cloud, &Cloud::new(points.clone()))?;
        std::fs::write(&pose_file, pose_text(&error.compose(pose)))?;
        inputs.push(ScanInput {
            cloud,
            pose: Some(pose_file),
        });
    }
    Ok(inputs)
}

fn error(dx: f64, dy: f64, dz: f64, axis: Vector3<f64>, deg: f64) -> Rigid {
    Rigid {
        rotation: *Rotation3::from_axis_angle(
            &nalgebra::Unit::new_normalize(axis),
            deg.to_radians(),
        )
        .matrix(),
        translation: Vector3::new(dx, dy, dz),
    }
}

fn dims(r: &ScanResult) -> [(&'static str, f64); 8] {
    let b = r.body_size();
    [
        ("withers_height", b.withers_height_m),
        ("hip_height", b.hip_height_m),
        ("back_height", b.back_height_m),
        ("chest_depth", b.chest_depth_m),
        ("chest_width", b.chest_width_m),
        ("rump_width", b.rump_width_m),
        ("body_length", b.body_length_m),
        ("heart_girth", b.heart_girth_m),
    ]
}

/// Largest difference of any dimension between two results, m.
fn worst(a: &ScanResult, b: &ScanResult) -> (f64, &'static str) {
    dims(a)
        .iter()
        .zip(dims(b))
        .map(|((name, x), (_, y))| ((x - y).abs(), *name))
        .fold((0.0, ""), |m, d| if d.0 > m.0 { d } else { m })
}

#[test]
fn refined_poses_measure_as_the_true_ones() -> Result<()> {
    let dir = tempfile::tempdir()?;
    let views = rig()?;
    let params = ScanParams::default();
    let none = Rigid::identity();
    let truth_inputs = write(dir.path(), &views, &[none, none, none])?;
    let reference = scan_files(&truth_inputs, Species::Cattle, GroundHint::None, &params)?;

    let perturbed_dir = dir.path().join("perturbed");
    std::fs::create_dir(&perturbed_dir)?;
    let errors = [
        none,
        error(0.012, -0.008, 0.006, Vector3::new(0.3, 1.0, 0.2), 1.0),
        error(-0.010, 0.009, -0.005, Vector3::new(1.0, -0.4, 0.5), 1.0),
    ];
    let inputs = write(&perturbed_dir, &views, &errors)?;
    let as_given = scan_files(&inputs, Species::Cattle, GroundHint::None, &params)?;

    let (merged, corrections) = refine_views(&load_views(&inputs)?, &IcpParams::default(), None)?;
    for (k, c) in corrections.iter().enumerate() {
        let c = c
            .as_ref()
            .map_err(|e| anyhow::anyhow!("view {}: {e}", k + 1))?;
        // The correction undoes the error.
        let e = &errors[k + 1];
        let residual_t = (c.rotation * e.translation + c.translation.vector).norm();
        let r = c.rotation.to_rotation_matrix().matrix() * e.rotation;
        let residual_deg = ((r.trace() - 1.0) / 2.0)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        let left = c * livestock_perception::register::isometry_from_rigid(e);
        eprintln!(
            "view {}: residual {:.2} mm {residual_deg:.3} deg (translation {:.2?} mm, rotation vector {:.3?} deg)",
            k + 1,
            residual_t * 1e3,
            (left.translation.vector * 1e3).as_slice(),
            (left.rotation.scaled_axis() * 180.0 / std::f64::consts::PI).as_slice()
        );
        assert!(
            residual_t < 0.006 && residual_deg < 0.15,
            "view {}: {residual_t} m {residual_deg} deg",
            k + 1
        );
    }
    let refined = scan_points(&merged, 3, Species::Cattle, GroundHint::None, &params)?;
    let (off_given, name_given) = worst(&as_given, &reference);
    let (off_refined, name_refined) = worst(&refined, &reference);
    eprintln!(
        "largest dimension difference to the true poses: as given {:.1} mm ({name_given}), refined {:.1} mm ({name_refined})",
        off_given * 1e3,
        off_refined * 1e3
    );
    assert!(
        off_refined < 0.01 && off_refined < off_given,
        "refined: {off_refined} m ({name_refined}), as given {off_given} m"
    );

    // The command line: --refine says what it corrected.
    let mut args: Vec<String> = inputs
        .iter()
        .map(|i| {
            format!(
                "{}@{}",
                i.cloud.display(),
                i.pose
                    .as_ref()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            )
        })
        .collect();
    args.extend(["--refine".into(), "--json".into()]);
    let out = Command::new(env!("CARGO_BIN_EXE_scan"))
        .args(&args)
        .output()?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{stderr}");
    assert_eq!(stderr.matches("refined ").count(), 2, "{stderr}");
    let bad = Command::new(env!("CARGO_BIN_EXE_scan"))
        .args([&args[0], "--refine-distance", "-1"])
        .output()?;
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("--refine-distance"));
    Ok(())
}

/// The accuracy rig's filtered views (each side camera sees its own half of both ends)
/// with every pose after the first perturbed by 1.5 cm and 1 degree: refined, the
/// views do not slide along the race. Pairing within the whole 5 cm, each camera's half
/// of an end paired with the other's and pulled the views along the body (9.8 mm and
/// 0.26 degree of yaw left on these animals, one view left out, against 3.0 mm and
/// 0.17 degree, none left out, with half of it).
#[test]
fn rig_views_refined_do_not_slide_along_the_race() {
    use livestock_perception::accuracy::{self, PoseError};
    use livestock_perception::camera::barn::Trunk;
    use livestock_perception::measure::MeasureParams;
    let (mut along, mut yaw, mut out, mut n) = (0.0, 0.0, 0, 0);
    for i in 0..6 {
        let case = accuracy::case_of(Species::Cattle, Trunk::Ellipsoids, 60_601, i);
        let r = accuracy::run_rig_refined(
            &case,
            &PoseError::default(),
            &MeasureParams::default(),
            &Default::default(),
        )
        .expect("the rig runs");
        for left in &r.residuals {
            match left {
                Ok(p) => {
                    along += p.at_animal_m[0].abs();
                    yaw += p.turn_deg[2].abs();
                    n += 1;
                }
                Err(_) => out += 1,
            }
        }
    }
    let (along, yaw) = (along / n as f64, yaw / n as f64);
    eprintln!("{n} views refined, {out} left out: along the race {:.1} mm, yaw {yaw:.3} degrees (mean absolute)", along * 1e3);
    assert!(out <= 1, "{out} views left out");
    assert!(
        along < 0.006 && yaw < 0.22,
        "along {along} m, yaw {yaw} degrees"
    );
}
