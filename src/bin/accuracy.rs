//! `accuracy`: the measurer against the simulator's exact truth.
//!
//! `accuracy --cattle N --sheep M --seed S [--mode frame|rig|sequence [--frames N] [--rate HZ]] [--verbose]
//! [--ros-args -p measure.x:=v ...]` generates N cattle and M sheep (builds, sizes,
//! postures and noise drawn from S), runs the real chain on each (simulated ToF frames
//! -> filter -> segmenter -> classifier -> measurer, in process; see `livestock_perception::accuracy`)
//! and prints, per dimension, the mean and maximum relative error against the truth, the
//! bias, how many animals it was not measured on, and the measurement time per animal.
//! The animal's cluster is the one the classifier accepts (`--pick largest`: the
//! largest, without the classifier); the frames where it accepted none are counted.
//! `--mode sequence` (the animal walks past one side camera, `--frames N` views
//! stitched by ICP) adds the stitched model's RMS and 95th-percentile distance to the
//! true surface. `--mode rig` perturbs the poses of the cameras after the first
//! (`--pose-error M,DEG`, default 0.015,1), refines them by ICP and measures the refined
//! merge; it adds the pose error left and the merged animal's distance to the true
//! surface with the true poses, the perturbed ones and the refined ones.

use livestock_perception::accuracy::{self, stats, Mode, Outcome, RangeSetup};
use livestock_perception::camera::barn::Trunk;
use livestock_perception::classify::pick::Pick;
use livestock_perception::measure::{param_specs, MeasureParams};
use livestock_perception::node::args;
use livestock_perception::params::Params;
use livestock_perception::species::Species;
use std::process::ExitCode;

struct Options {
    cattle: u64,
    sheep: u64,
    seed: u64,
    mode: Mode,
    verbose: bool,
    range: RangeSetup,
    calibrate: bool,
    trunk: Trunk,
    params: MeasureParams,
    frames: usize,
    rate_hz: f64,
    /// Rig: the later cameras' poses perturbed by this and refined by ICP (None: the
    /// known poses are merged as they are).
    pose_error: Option<accuracy::PoseError>,
}

const USAGE: &str = "usage: accuracy --cattle N --sheep M --seed S [--mode frame|rig|sequence [--frames N] [--rate HZ] [--pose-error M,DEG]] [--trunk ellipsoids|loft] [--range-scale F [--calibrate]] [--pick classifier|largest] [--crush] [--verbose] [--ros-args -p measure.NAME:=VALUE ...]\n  --frames N, --rate HZ  sequence: views of the walk (default 15) and their frame rate (25)\n  --pose-error M,DEG  rig: the cameras after the first are this far (m) and turned (degrees) off their true poses, then ICP refines them (e.g. 0.015,1; without it the known poses are merged as they are)\n  --range-scale F  every camera's ranges are F times the true ones (ToF bias; 0.87 = 13 % short)\n  --calibrate      fit the range correction first (launch_configs/calibration_targets.yaml) and apply it\n  --pick P         frame, sequence: the animal's cluster is the one the classifier accepts (classifier, default) or the largest (largest: no classifier); rig: always the largest\n  --crush          frame, rig: the animal stands in a crush, side rails at 0.3, 0.6 and 0.9 of its withers height 0.15 m beside its barrel, between it and the side cameras";

fn options() -> Result<Options, String> {
    let cl = args::parse(std::env::args().skip(1)).map_err(|e| e.to_string())?;
    let mut o = Options {
        cattle: 0,
        sheep: 0,
        seed: 1,
        mode: Mode::Rig,
        verbose: false,
        range: RangeSetup::default(),
        calibrate: false,
        trunk: Trunk::Ellipsoids,
        params: MeasureParams::default(),
        frames: 15,
        rate_hz: 25.0,
        pose_error: None,
    };
    let mut it = cl.args.into_iter();
    while let Some(a) = it.next() {
        let mut value = |what: &str| it.next().ok_or(format!("{a} needs {what}"));
        let number = |v: String| {
            v.parse::<u64>()
                .map_err(|_| format!("{a}: '{v}' is not a whole number"))
        };
        match a.as_str() {
            "--cattle" => o.cattle = number(value("a count")?)?,
            "--sheep" => o.sheep = number(value("a count")?)?,
            "--seed" => o.seed = number(value("a seed")?)?,
            "--mode" => o.mode = value("frame, rig or sequence")?.parse()?,
            "--frames" => {
                o.frames = number(value("a count")?)?
                    .try_into()
                    .ok()
                    .filter(|n| *n >= 2)
                    .ok_or(format!("{a} must be at least 2"))?
            }
            "--verbose" | "-v" => o.verbose = true,
            "--rate" => {
                let v = value("a frame rate, Hz")?;
                o.rate_hz = v
                    .parse()
                    .ok()
                    .filter(|f: &f64| f.is_finite() && *f > 0.0)
                    .ok_or(format!("--rate: '{v}' is not a positive number"))?;
            }
            "--range-scale" => {
                let v = value("a factor")?;
                let f: f64 = v
                    .parse()
                    .ok()
                    .filter(|f: &f64| f.is_finite() && *f > 0.0)
                    .ok_or(format!("--range-scale: '{v}' is not a positive number"))?;
                o.range.range_scale = Some(f);
            }
            "--pose-error" => {
                let v = value("M,DEG")?;
                let parts: Vec<f64> = v
                    .split(',')
                    .map(|x| x.trim().parse::<f64>())
                    .collect::<Result<_, _>>()
                    .map_err(|_| format!("--pose-error: '{v}' is not two numbers M,DEG"))?;
                match parts[..] {
                    [m, deg] if m.is_finite() && m >= 0.0 && deg.is_finite() && deg >= 0.0 => {
                        o.pose_error = Some(accuracy::PoseError {
                            translation_m: m,
                            rotation_deg: deg,
                        })
                    }
                    _ => return Err(format!("--pose-error: '{v}' is not two numbers M,DEG >= 0")),
                }
            }
            "--calibrate" => o.calibrate = true,
            "--crush" => o.range.crush = true,
            "--pick" => o.range.pick = value("classifier or largest")?.parse()?,
            "--trunk" => {
                o.trunk = match value("ellipsoids or loft")?.as_str() {
                    "ellipsoids" => Trunk::Ellipsoids,
                    "loft" => Trunk::Loft,
                    other => return Err(format!("--trunk: '{other}' is not ellipsoids or loft")),
                }
            }
            "-h" | "--help" => return Err(USAGE.into()),
            other => return Err(format!("unknown argument '{other}'\n{USAGE}")),
        }
    }
    if o.range.crush && o.mode == Mode::Sequence {
        return Err("--crush: frame and rig mode only (the walk has no crush)".into());
    }
    if o.range.crush && o.pose_error.is_some() {
        return Err(
            "--crush: not with --pose-error (the ICP-refined rig does not take rails out yet)"
                .into(),
        );
    }
    if o.cattle + o.sheep == 0 {
        return Err(format!(
            "nothing to measure: give --cattle and/or --sheep\n{USAGE}"
        ));
    }
    let params = Params::resolve(&param_specs(), "/accuracy", "accuracy", &[], &cl.ros.params)
        .map_err(|e| e.to_string())?;
    o.params = MeasureParams::from_params(&params).map_err(|e| e.to_string())?;
    Ok(o)
}

fn main() -> ExitCode {
    let o = match options() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("Error: {e}");
            return ExitCode::from(2);
        }
    };
    let mut o = o;
    if o.calibrate {
        let scale = o.range.range_scale.unwrap_or(1.0);
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("launch_configs/calibration_targets.yaml");
        let fitted = std::fs::read_to_string(&path)
            .map_err(|e| format!("{}: {e}", path.display()))
            .and_then(|text| accuracy::fit_correction(scale, &text));
        match fitted {
            Ok(c) => o.range.correction = Some(c),
            Err(e) => {
                eprintln!("Error: calibration failed: {e}");
                return ExitCode::FAILURE;
            }
        }
    }
    let mut outcomes: Vec<Outcome> = Vec::new();
    let mut surfaces: Vec<accuracy::SequenceOutcome> = Vec::new();
    let mut rigs: Vec<accuracy::RigOutcome> = Vec::new();
    for (species, n) in [(Species::Cattle, o.cattle), (Species::Sheep, o.sheep)] {
        for i in 0..n {
            let case = accuracy::case_of(species, o.trunk, o.seed, i);
            let result = if o.mode == Mode::Sequence {
                let walk = accuracy::Walk {
                    frames: o.frames,
                    rate_hz: o.rate_hz,
                    ..accuracy::Walk::of(&case)
                };
                accuracy::run_sequence(&case, &walk, &o.params, &o.range).map(|s| {
                    let out = s.outcome.clone();
                    if o.verbose {
                        println!(
                            "{species} {i}: {} views merged, {} skipped, worst registration {:.1} mm; model {} points, {:.1} mm RMS, {:.1} mm p95 to the surface (first view alone {:.1}, {:.1}); stitching {:.0} ms",
                            s.views,
                            s.skipped,
                            s.worst_registration_m * 1e3,
                            s.surface.points,
                            s.surface.rms_m * 1e3,
                            s.surface.p95_m * 1e3,
                            s.first_view.rms_m * 1e3,
                            s.first_view.p95_m * 1e3,
                            s.stitch_ms
                        );
                    }
                    surfaces.push(s);
                    out
                })
            } else if let (Mode::Rig, Some(pose_error)) = (o.mode, &o.pose_error) {
                accuracy::run_rig_refined(&case, pose_error, &o.params, &o.range).map(|r| {
                    if o.verbose {
                        println!("{species} {i}: {}", rig_line(&r));
                    }
                    let out = r.outcome.clone();
                    rigs.push(r);
                    out
                })
            } else {
                accuracy::run_with(&case, o.mode, &o.params, &o.range)
            };
            match result {
                Ok(out) => {
                    if o.verbose {
                        print_case(i, &out);
                    }
                    outcomes.push(out);
                }
                Err(e) => {
                    eprintln!(
                        "Error: {species} {i} ({}): the chain failed: {e}",
                        case.build
                    );
                    return ExitCode::FAILURE;
                }
            }
        }
    }
    println!(
        "accuracy: {} cattle + {} sheep, seed {}, mode {}, trunk {:?}, range scale {}{}{}",
        o.cattle,
        o.sheep,
        o.seed,
        o.mode,
        o.trunk,
        o.range.range_scale.unwrap_or(1.0),
        if o.calibrate { ", calibrated" } else { "" },
        if o.range.crush { ", in a crush" } else { "" }
    );
    for (title, keep) in [
        ("all", None),
        ("cattle", Some(Species::Cattle)),
        ("sheep", Some(Species::Sheep)),
    ] {
        let sel: Vec<Outcome> = outcomes
            .iter()
            .filter(|x| keep.is_none_or(|s| x.case.species == s))
            .cloned()
            .collect();
        if sel.is_empty() || (keep.is_some() && sel.len() == outcomes.len()) {
            continue;
        }
        println!("\n{title} ({} animals)", sel.len());
        println!("| dimension | mean rel. error | max rel. error | bias | not measured |");
        println!("|---|---|---|---|---|");
        for d in stats(&sel) {
            println!(
                "| {} | {:.2}% | {:.2}% | {:+.2}% | {} |",
                d.name,
                100.0 * d.mean_abs(),
                100.0 * d.max_abs(),
                100.0 * d.bias(),
                d.missing
            );
        }
    }
    if !surfaces.is_empty() {
        let quantile = |mut v: Vec<f64>, q: f64| {
            v.sort_by(f64::total_cmp);
            v[((q * v.len() as f64).ceil() as usize).clamp(1, v.len()) - 1]
        };
        let rms: Vec<f64> = surfaces.iter().map(|s| s.surface.rms_m * 1e3).collect();
        let p95: Vec<f64> = surfaces.iter().map(|s| s.surface.p95_m * 1e3).collect();
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let first_rms: Vec<f64> = surfaces.iter().map(|s| s.first_view.rms_m * 1e3).collect();
        let first_p95: Vec<f64> = surfaces.iter().map(|s| s.first_view.p95_m * 1e3).collect();
        let worst: Vec<f64> = surfaces
            .iter()
            .map(|s| s.worst_registration_m * 1e3)
            .collect();
        println!(
            "first view alone to the true surface (mm): RMS mean {:.1}, 95th percentile mean {:.1}; worst registration of a view (trunk centre) mean {:.1} mm, max {:.1} mm",
            mean(&first_rms),
            mean(&first_p95),
            mean(&worst),
            quantile(worst.clone(), 1.0)
        );
        let views: usize = surfaces.iter().map(|s| s.views).sum();
        let skipped: usize = surfaces.iter().map(|s| s.skipped).sum();
        let stitch: Vec<f64> = surfaces.iter().map(|s| s.stitch_ms).collect();
        println!(
            "\nstitched model to the true surface (mm, over {} animals): RMS mean {:.1}, max {:.1}; 95th percentile mean {:.1}, max {:.1}",
            surfaces.len(),
            mean(&rms),
            quantile(rms.clone(), 1.0),
            mean(&p95),
            quantile(p95.clone(), 1.0)
        );
        println!(
            "views merged {views}, skipped {skipped}; stitching median {:.0} ms per animal ({} frames)",
            quantile(stitch, 0.5),
            o.frames
        );
    }
    if let (false, Some(pose_error)) = (rigs.is_empty(), &o.pose_error) {
        print_rig_summary(&rigs, pose_error);
    }
    let mut ms: Vec<f64> = outcomes.iter().map(|x| x.measure_ms).collect();
    ms.sort_by(f64::total_cmp);
    let failed = outcomes.iter().filter(|x| x.measured.is_err()).count();
    if o.mode != Mode::Rig {
        let missed: usize = outcomes.iter().map(|x| x.missed_frames).sum();
        let frames = match o.mode {
            Mode::Sequence => o.frames * outcomes.len(),
            _ => outcomes.len(),
        };
        println!(
            "\nanimal's cluster picked by {}: missed in {missed} of {frames} frames ({:.1} %){}",
            match o.range.pick {
                Pick::Classifier => "the classifier",
                Pick::Largest => "size (the largest cluster, no classifier)",
            },
            100.0 * missed as f64 / frames.max(1) as f64,
            if o.mode == Mode::Sequence {
                " (left out of the model; a missed first view falls back to the largest cluster)"
            } else {
                " (a missed animal is not measured)"
            }
        );
    }
    println!(
        "\nmeasurement step: median {:.2} ms, max {:.2} ms per animal; {} of {} animals not measured at all",
        ms[ms.len() / 2],
        ms[ms.len() - 1],
        failed,
        outcomes.len()
    );
    ExitCode::SUCCESS
}

/// A pose error, and how it moves and turns the animal (barn axes: x along the race).
fn pose_error(r: &accuracy::PoseResidual) -> String {
    format!(
        "{:.1} mm {:.3} deg (animal moved x {:+.1} y {:+.1} z {:+.1} mm, roll {:+.2} pitch {:+.2} yaw {:+.2} deg)",
        r.translation_m * 1e3,
        r.angle_deg,
        r.at_animal_m[0] * 1e3,
        r.at_animal_m[1] * 1e3,
        r.at_animal_m[2] * 1e3,
        r.turn_deg[0],
        r.turn_deg[1],
        r.turn_deg[2]
    )
}

/// One rig case: the pose errors before and after refinement, the surface distances.
fn rig_line(r: &accuracy::RigOutcome) -> String {
    let poses: Vec<String> = r
        .errors
        .iter()
        .zip(&r.residuals)
        .enumerate()
        .map(|(k, (e, left))| match left {
            Ok(r) => format!("camera {}: {} -> {}", k + 1, pose_error(e), pose_error(r)),
            Err(why) => format!("camera {}: {}, left out ({why})", k + 1, pose_error(e)),
        })
        .collect();
    format!(
        "{}; animal to the true surface RMS/p95 mm: true poses {:.1}/{:.1}, as given {:.1}/{:.1}, refined {:.1}/{:.1}; refinement {:.0} ms",
        poses.join(", "),
        r.surface_known.rms_m * 1e3,
        r.surface_known.p95_m * 1e3,
        r.surface_given.rms_m * 1e3,
        r.surface_given.p95_m * 1e3,
        r.surface.rms_m * 1e3,
        r.surface.p95_m * 1e3,
        r.refine_ms
    )
}

/// The rig's refinement over all cases: pose errors left, surface distances.
fn print_rig_summary(rigs: &[accuracy::RigOutcome], error: &accuracy::PoseError) {
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    let max = |v: &[f64]| v.iter().copied().fold(f64::NAN, f64::max);
    let left: Vec<accuracy::PoseResidual> = rigs
        .iter()
        .flat_map(|r| r.residuals.iter().filter_map(|x| x.as_ref().ok().copied()))
        .collect();
    let out = rigs
        .iter()
        .flat_map(|r| r.residuals.iter().filter(|x| x.is_err()))
        .count();
    let lm: Vec<f64> = left.iter().map(|x| x.translation_m * 1e3).collect();
    let ld: Vec<f64> = left.iter().map(|x| x.angle_deg).collect();
    println!(
        "
poses after the first perturbed by {:.1} mm and {:.2} degrees, refined by ICP: left {:.1} mm mean, {:.1} max; {:.3} degrees mean, {:.3} max; {out} views left out",
        error.translation_m * 1e3,
        error.rotation_deg,
        mean(&lm),
        max(&lm),
        mean(&ld),
        max(&ld)
    );
    // The same views' errors as drawn, to compare direction by direction.
    let given: Vec<accuracy::PoseResidual> = rigs
        .iter()
        .flat_map(|r| {
            r.errors
                .iter()
                .zip(&r.residuals)
                .filter(|(_, x)| x.is_ok())
                .map(|(e, _)| *e)
        })
        .collect();
    println!("\nwhere the error is, mean absolute over the {} views refined (barn axes, x along the race; the animal's centre moved, and turned about it):", left.len());
    println!("| poses | x mm | y mm | z mm | roll deg | pitch deg | yaw deg |");
    println!("|---|---:|---:|---:|---:|---:|---:|");
    for (name, set) in [("as given", &given), ("refined", &left)] {
        let m = |f: &dyn Fn(&accuracy::PoseResidual) -> f64| {
            mean(&set.iter().map(|r| f(r).abs()).collect::<Vec<_>>())
        };
        println!(
            "| {name} | {:.1} | {:.1} | {:.1} | {:.3} | {:.3} | {:.3} |",
            m(&|r| r.at_animal_m[0] * 1e3),
            m(&|r| r.at_animal_m[1] * 1e3),
            m(&|r| r.at_animal_m[2] * 1e3),
            m(&|r| r.turn_deg[0]),
            m(&|r| r.turn_deg[1]),
            m(&|r| r.turn_deg[2])
        );
    }
    println!(
        "
merged animal to the true surface (mm, over {} animals)",
        rigs.len()
    );
    println!("| poses | RMS mean | RMS max | p95 mean | p95 max |");
    println!("|---|---:|---:|---:|---:|");
    for (name, pick) in [
        ("true", 0usize),
        ("perturbed, as given", 1),
        ("perturbed, refined by ICP", 2),
    ] {
        let s: Vec<&accuracy::SurfaceStats> = rigs
            .iter()
            .map(|r| [&r.surface_known, &r.surface_given, &r.surface][pick])
            .collect();
        let rms: Vec<f64> = s.iter().map(|x| x.rms_m * 1e3).collect();
        let p95: Vec<f64> = s.iter().map(|x| x.p95_m * 1e3).collect();
        println!(
            "| {name} | {:.1} | {:.1} | {:.1} | {:.1} |",
            mean(&rms),
            max(&rms),
            mean(&p95),
            max(&p95)
        );
    }
    let mut ms: Vec<f64> = rigs.iter().map(|r| r.refine_ms).collect();
    ms.sort_by(f64::total_cmp);
    println!(
        "refinement median {:.0} ms per animal (three views)",
        ms[ms.len() / 2]
    );
}

fn print_case(i: u64, o: &Outcome) {
    let c = &o.case;
    print!(
        "{} {i} {} pitch {:.0} spread {:.2} yaw {:.1}:",
        c.species, c.build, c.dims.head_pitch_deg, c.dims.leg_spread, c.placement.yaw_deg
    );
    match &o.measured {
        Ok(m) => {
            for (name, t, v) in accuracy::pairs(&o.truth, m) {
                print!(" {name} {:+.2}%", 100.0 * (v / t - 1.0));
            }
            println!(" conf {:.2} axis {:?}", m.confidence, m.axis);
            if std::env::var_os("ACCURACY_LANDMARKS").is_some() {
                let t = &o.truth;
                let lm = &m.landmarks;
                // The truth in the measured cloud's frame where it is known (the
                // barn's otherwise), and the measured point's offset from it along the
                // measured body axis (forward), across it (left) and up.
                let to_ground = |b: &livestock_perception::camera::Vec3| {
                    let p = nalgebra::Point3::new(b.x, b.y, b.z);
                    o.ground_from_barn.map_or(p, |g| g * p)
                };
                let f = m.axis.forward;
                let left = [-f[1], f[0]];
                for (name, truth, got) in [
                    ("withers", t.withers, &lm.withers),
                    ("hip", t.hip, &lm.hip),
                    ("back", t.back, &lm.back),
                    ("shoulder", t.shoulder_point, &lm.shoulder_point),
                    ("pin", t.pin_bone, &lm.pin_bone),
                ] {
                    let g = got.as_ref().map(|l| l.position);
                    let truth = to_ground(&truth);
                    let offset = match (g, o.ground_from_barn) {
                        (Some(g), Some(_)) => {
                            let d = [g[0] - truth.x, g[1] - truth.y, g[2] - truth.z];
                            format!(
                                " offset forward {:+.0} left {:+.0} up {:+.0} mm",
                                1e3 * (d[0] * f[0] + d[1] * f[1]),
                                1e3 * (d[0] * left[0] + d[1] * left[1]),
                                1e3 * d[2]
                            )
                        }
                        _ => String::new(),
                    };
                    println!(
                        "    {name}: truth [{:.3} {:.3} {:.3}] got {:?}{offset}",
                        truth.x,
                        truth.y,
                        truth.z,
                        g.map(|p| [
                            (p[0] * 1e3).round() / 1e3,
                            (p[1] * 1e3).round() / 1e3,
                            (p[2] * 1e3).round() / 1e3
                        ])
                    );
                }
                println!(
                    "    truth chest floor z {:.3}, got {:?}",
                    t.withers_height - t.chest_depth,
                    lm.chest_floor.as_ref().map(|l| l.position)
                );
            }
            for n in &m.notes {
                println!("    note: {n}");
            }
        }
        Err(e) => println!(" FAILED: {e}"),
    }
}
