//! `scan_bench`: times `scan` from a 340k-point text scan to a BodySize (the sheep
//! paper's handheld-scanner case: ~336k-341k points stored as text x y z; it took 5.6 s
//! plus minutes of clicking).
//!
//! The scan is made with the simulator: a dense 640 x 480 render of an animal standing
//! in the barn from views all around it, its points and the floor within 1.5 m kept (a
//! handheld scan holds the floor patch it stood on), truncated to `--points` and written
//! as text. Then the chain runs `--runs` times and the medians are printed per step:
//! wall time, and the CPU time of the (single) thread, which a loaded machine does not
//! inflate.
//!
//! `scan_bench [--species cattle|sheep] [--points N] [--runs N] [--keep FILE.txt]`

use anyhow::{bail, Context, Result};
use livestock_perception::camera::{CameraModel, Label, Pose, SimConfig, Simulator, Vec3};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::write_cloud;
use livestock_perception::measure::{self, Species};
use livestock_perception::scan::{find_ground, load, GroundHint, ScanInput, ScanParams};
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// Renders views around the animal until `target` points are collected.
fn make_scan(species: Species, target: usize) -> Result<Vec<[f32; 3]>> {
    let mut points = Vec::with_capacity(target + 100_000);
    let camera = CameraModel::new(640, 480, 60.0, 45.0).map_err(|e| anyhow::anyhow!("{e}"))?;
    let dist = match species {
        Species::Cattle => 2.4,
        Species::Sheep => 1.4,
    };
    'views: for ring in 0..4 {
        for k in 0..8 {
            let yaw = 45.0 * k as f64 + 11.0 * ring as f64;
            let (s, c) = yaw.to_radians().sin_cos();
            let height = 0.6 + 0.35 * ring as f64;
            let position = Vec3::new(-dist * c, -dist * s, height);
            let pitch = (height - 0.6_f64).atan2(dist).to_degrees();
            let mut config = SimConfig::new(species);
            config.camera = camera;
            config.pose = Pose::from_yaw_pitch_roll(position, yaw, pitch, 0.0);
            config.seed = (ring * 8 + k) as u64;
            let sim = Simulator::new(config);
            let frame = sim.frame(0);
            let objects = sim.scene().objects();
            for (p, &o) in frame.points.iter().zip(&frame.objects) {
                if !p[0].is_finite() {
                    continue;
                }
                let Some(label) = objects.get(o as usize).map(|ob| ob.label) else {
                    continue;
                };
                let q = sim.config().pose.to_barn(&Vec3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                ));
                let near = q.x.abs() < 1.5 + dist * 0.4 && q.y.abs() < 1.5;
                if label.is_animal() || (label == Label::Floor && near) {
                    points.push([q.x as f32, q.y as f32, q.z as f32]);
                }
            }
            if points.len() >= target {
                break 'views;
            }
        }
    }
    if points.len() < target {
        bail!("only {} points rendered, {target} wanted", points.len());
    }
    // An even subsample of every view down to the target.
    let step = points.len() as f64 / target as f64;
    Ok((0..target)
        .map(|i| points[(i as f64 * step) as usize])
        .collect())
}

/// CPU time this thread has run so far (Linux's `/proc/thread-self/schedstat`, ns), so
/// a loaded machine's waiting is not counted; `None` where it cannot be read.
fn thread_cpu() -> Option<Duration> {
    let text = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    let ns: u64 = text.split_whitespace().next()?.parse().ok()?;
    Some(Duration::from_nanos(ns))
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn run() -> Result<()> {
    let mut species = Species::Cattle;
    let mut target = 340_000usize;
    let mut runs = 5usize;
    let mut keep = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--species" => species = value()?.parse().map_err(anyhow::Error::msg)?,
            "--points" => target = value()?.parse().context("--points")?,
            "--runs" => runs = value()?.parse().context("--runs")?,
            "--keep" => keep = Some(std::path::PathBuf::from(value()?)),
            other => bail!("unknown argument '{other}' (see the source's header)"),
        }
    }
    if runs == 0 || target == 0 {
        bail!("--runs and --points must be > 0");
    }
    let points = make_scan(species, target)?;
    let temporary = keep.is_none();
    let path = keep.unwrap_or_else(|| {
        std::env::temp_dir().join(format!("scan_bench_{}.txt", std::process::id()))
    });
    write_cloud(&path, &Cloud::new(points))?;
    let bytes = std::fs::metadata(&path)?.len();
    let params = ScanParams::default();
    let input = [ScanInput {
        cloud: path.clone(),
        pose: None,
    }];
    let (mut read, mut ground, mut meas, mut total) = (vec![], vec![], vec![], vec![]);
    let mut cpu: [Vec<Duration>; 4] = Default::default();
    let mut outcome = String::new();
    for _ in 0..runs {
        let c0 = thread_cpu();
        let t0 = Instant::now();
        let pts = load(&input)?;
        let c1 = thread_cpu();
        let t1 = Instant::now();
        let g = find_ground(&pts, GroundHint::None, &params)?;
        let c2 = thread_cpu();
        let t2 = Instant::now();
        let m = measure::measure(&g.animal, species, &params.measure);
        let c3 = thread_cpu();
        let t3 = Instant::now();
        read.push(t1 - t0);
        ground.push(t2 - t1);
        meas.push(t3 - t2);
        total.push(t3 - t0);
        if let (Some(c0), Some(c1), Some(c2), Some(c3)) = (c0, c1, c2, c3) {
            for (v, d) in cpu.iter_mut().zip([c1 - c0, c2 - c1, c3 - c2, c3 - c0]) {
                v.push(d);
            }
        }
        outcome = match m {
            Ok(m) => format!(
                "{} ground, withers {:.3} m, girth {:.3} m",
                g.source.name(),
                m.withers_height_m,
                m.heart_girth_m
            ),
            Err(e) => format!("{} ground; measure: {e}", g.source.name()),
        };
    }
    println!(
        "scan of {target} points ({species}, text {:.1} MB), median of {runs} runs",
        bytes as f64 / 1e6
    );
    println!("| step | median ms (wall) | median ms (CPU, this thread) |\n|---|---|---|");
    for ((name, v), c) in [
        ("read text file", read),
        ("filters + ground + animal", ground),
        ("measure", meas),
        ("total, file to BodySize", total),
    ]
    .into_iter()
    .zip(cpu)
    {
        let c = if c.is_empty() {
            "n/a".to_string()
        } else {
            format!("{:.1}", median(c).as_secs_f64() * 1e3)
        };
        println!("| {name} | {:.1} | {c} |", median(v).as_secs_f64() * 1e3);
    }
    println!("outcome: {outcome}");
    if temporary {
        std::fs::remove_file(&path)?;
    }
    Ok(())
}

fn main() -> ExitCode {
    match run() {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
