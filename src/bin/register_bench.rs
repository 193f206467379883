//! `register_bench`: our registration beside PCL's `pcl_icp`, Open3D's `registration_icp`
//! (and its GICP) and small_gicp, one thread each, on the same pairs from the same
//! initial guess, with each result's error against the known transform. Prints a table.
//!
//! Pairs: two views of a walking cow seen by one side ToF camera (176 x 132, simulated:
//! the animal 0.3 m further on and turned 4 degrees, its pixels alone, 3 cm voxel grid),
//! and the Stanford bunny's bun045 onto bun000 (40k points each, bun.conf's poses as the
//! truth). The initial guess is the truth off by a few centimetres and degrees; every
//! tool starts from the identity on the source moved by the guess (pcl_icp takes no
//! guess), and the guess is composed back. Timed: the target's kd-tree, normals or
//! covariances (the source's too for GICP) and the registration, not the reading.
//! The same settings everywhere: the pair's maximum correspondence distance, at most 50
//! iterations, 20 neighbours for normals and covariances, no rejection but by distance
//! (our median rejection off), convergence at 1e-6 (small_gicp's rotation and
//! translation epsilons, Open3D's relative fitness and RMSE, our step and relative MSE).
//! pcl_icp runs as a process: its time is that of a run with both files minus that of a
//! run with the target alone (reading, writing, start-up).
//!
//! Peers: pcl-tools on PATH; Open3D and small_gicp in `.venv` (`python3 -m venv .venv &&
//! .venv/bin/pip install numpy open3d small_gicp`), run by tests/interop/icp_peers.py
//! with OMP_NUM_THREADS=1. A missing peer is shown as n/a.

#[path = "support/bench.rs"]
#[allow(dead_code)]
mod bench;

use anyhow::{Context, Result};
use bench::{have, median, parse_args, strip_ansi, Options};
use livestock_perception::camera::barn::add_styled_animal;
use livestock_perception::camera::rng::mix;
use livestock_perception::camera::{
    CameraModel, Label, Placement, Renderer, Scene, SensorModel, Shape, Species, Vec3, NO_HIT,
};
use livestock_perception::cloud::Cloud;
use livestock_perception::filter::{voxel_grid, VoxelParams};
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::register::{
    register_to, rotation_error_rad, translation_error_m, IcpParams, Method, Target,
};
use nalgebra::{Isometry3, Matrix4, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::path::Path;
use std::process::Command;
use std::time::Instant;

struct Pair {
    name: &'static str,
    source: Vec<[f32; 3]>,
    target: Vec<[f32; 3]>,
    /// The true target_from_source.
    truth: Isometry3<f64>,
    /// The initial guess.
    guess: Isometry3<f64>,
    max_distance_m: f64,
}

fn moved(points: &[[f32; 3]], by: &Isometry3<f64>) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| {
            let q = by.transform_point(&Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect()
}

/// `animal_to_barn` of a placement (the simulator's: turn about z, then move).
fn placement_pose(p: &Placement) -> Isometry3<f64> {
    Isometry3::new(
        Vector3::new(p.x, p.y, 0.0),
        Vector3::z() * p.yaw_deg.to_radians(),
    )
}

/// The animal's pixels of one side-camera frame, in the barn frame, 3 cm voxels.
fn tof_view(placement: &Placement, seed: u64) -> Result<Vec<[f32; 3]>> {
    let case = livestock_perception::accuracy::case(Species::Cattle, 7, 0);
    let mut scene = Scene::new();
    scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
    add_styled_animal(&mut scene, case.species, &case.dims, &case.style, placement);
    let poses = livestock_perception::accuracy::cameras(
        livestock_perception::accuracy::Mode::Frame,
        case.dims.withers_height,
    );
    let pose = &poses[0];
    let frame = Renderer::new(CameraModel::o3d303()).render(
        &scene,
        pose,
        &SensorModel::default(),
        mix(seed, 1),
    );
    let mut points = Vec::new();
    for (p, &o) in frame.points.iter().zip(&frame.objects) {
        if o == NO_HIT || scene.objects()[o as usize].label == Label::Floor || p[0].is_nan() {
            continue;
        }
        let q = pose.to_barn(&Vec3::new(
            f64::from(p[0]),
            f64::from(p[1]),
            f64::from(p[2]),
        ));
        points.push([q.x as f32, q.y as f32, q.z as f32]);
    }
    let voxels = voxel_grid(&Cloud::new(points), &VoxelParams::default())?;
    Ok(voxels.points().to_vec())
}

fn tof_pair() -> Result<Pair> {
    let a = Placement {
        x: -0.15,
        y: 0.0,
        yaw_deg: 0.0,
    };
    let b = Placement {
        x: 0.15,
        y: 0.02,
        yaw_deg: 4.0,
    };
    let target = tof_view(&a, 1)?;
    let source = tof_view(&b, 2)?;
    // A point of the animal at b lies at (a o b^-1) of it at a.
    let truth = placement_pose(&a) * placement_pose(&b).inverse();
    let off = Isometry3::new(
        Vector3::new(0.03, -0.02, 0.01),
        Vector3::new(0.0, 0.0, 2f64.to_radians()),
    );
    Ok(Pair {
        name: "ToF views, 3 cm voxels",
        source,
        target,
        guess: off * truth,
        truth,
        max_distance_m: 0.1,
    })
}

fn conf_pose(conf: &str, file: &str) -> Result<Isometry3<f64>> {
    let line = conf
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some(file))
        .with_context(|| format!("{file} in bun.conf"))?;
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(2)
        .map(|t| t.parse())
        .collect::<Result<_, _>>()?;
    // bun.conf's quaternion is the inverse of the rotation (see tests/register.rs).
    Ok(Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5])).inverse(),
    ))
}

fn bunny_pair() -> Result<Pair> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/stanford_bunny");
    let conf = std::fs::read_to_string(dir.join("bun.conf"))?;
    let truth = conf_pose(&conf, "bun000.ply")?.inverse() * conf_pose(&conf, "bun045.ply")?;
    let off = Isometry3::new(
        Vector3::new(0.005, 0.0, -0.003),
        Vector3::new(0.0, 3f64.to_radians(), 0.0),
    );
    Ok(Pair {
        name: "Stanford bun045 onto bun000",
        source: read_cloud(&dir.join("bun045.pcd"))?.points().to_vec(),
        target: read_cloud(&dir.join("bun000.pcd"))?.points().to_vec(),
        guess: off * truth,
        truth,
        max_distance_m: 0.01,
    })
}

struct Row {
    tool: &'static str,
    method: &'static str,
    ms: Option<f64>,
    iterations: Option<usize>,
    /// The final target_from_source (of the original source).
    result: Option<Isometry3<f64>>,
}

const MAX_ITERATIONS: usize = 50;

fn ours(pair: &Pair, source: &[[f32; 3]], method: Method, runs: usize) -> Result<Row> {
    let params = IcpParams {
        method,
        max_correspondence_distance_m: pair.max_distance_m,
        max_iterations: MAX_ITERATIONS,
        // The peers reject no pairs but by distance: neither do we here.
        rejection_median_factor: 0.0,
        ..IcpParams::default()
    };
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..runs {
        let t0 = Instant::now();
        let target = Target::new(&pair.target, &params)?;
        let r = register_to(source, &target, &Isometry3::identity(), &params)?;
        times.push(t0.elapsed().as_secs_f64() * 1e3);
        last = Some(r);
    }
    let r = last.context("no run")?;
    Ok(Row {
        tool: "ours",
        method: method.name(),
        ms: Some(median(times)),
        iterations: Some(r.iterations),
        result: Some(r.target_from_source * pair.guess),
    })
}

fn matrix(values: &[f64]) -> Option<Isometry3<f64>> {
    if values.len() != 16 {
        return None;
    }
    let m = Matrix4::from_row_slice(values);
    Some(Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned()),
    ))
}

/// pcl_icp's transform of the second file and its registration time (see the module
/// documentation), or `None` when it is not on PATH.
fn pcl_icp(pair: &Pair, dir: &Path, runs: usize) -> Result<Option<Row>> {
    let (source, target) = files(pair, dir);
    if !have("pcl_icp") {
        return Ok(None);
    }
    // pcl_icp writes its outputs under the inputs' names into the current folder: not
    // the inputs' own.
    let scratch = dir.join("pcl_icp");
    std::fs::create_dir_all(&scratch)?;
    let run = |files: &[&Path]| -> Result<(f64, String)> {
        let t0 = Instant::now();
        let out = Command::new("pcl_icp")
            .args(files)
            .args(["-d", &pair.max_distance_m.to_string()])
            .args(["-i", &MAX_ITERATIONS.to_string()])
            .current_dir(&scratch)
            .output()?;
        let ms = t0.elapsed().as_secs_f64() * 1e3;
        Ok((ms, strip_ansi(&String::from_utf8_lossy(&out.stdout))))
    };
    let (mut both, mut alone) = (Vec::new(), Vec::new());
    let mut text = String::new();
    for _ in 0..runs {
        let (ms, out) = run(&[&target, &source])?;
        both.push(ms);
        text = out;
        alone.push(run(&[&target])?.0);
    }
    // The last matrix printed is the second file's absolute transform.
    let rows: Vec<Vec<f64>> = text
        .lines()
        .map(|l| {
            l.split_whitespace()
                .filter_map(|t| t.parse().ok())
                .collect::<Vec<f64>>()
        })
        .filter(|v| v.len() == 4)
        .collect();
    let values: Vec<f64> = rows.iter().rev().take(4).rev().flatten().copied().collect();
    Ok(Some(Row {
        tool: "pcl_icp",
        method: "point_to_point",
        ms: Some((median(both) - median(alone)).max(0.0)),
        iterations: None,
        result: matrix(&values).map(|m| m * pair.guess),
    }))
}

fn python_peers(pair: &Pair, dir: &Path, runs: usize) -> Vec<Row> {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let python = root.join(".venv/bin/python");
    let script = root.join("tests/interop/icp_peers.py");
    let (source, target) = files(pair, dir);
    let Ok(out) = Command::new(python)
        .arg(script)
        .arg(source)
        .arg(target)
        .arg(pair.max_distance_m.to_string())
        .arg(MAX_ITERATIONS.to_string())
        .arg(runs.to_string())
        .env("OMP_NUM_THREADS", "1")
        .output()
    else {
        return Vec::new();
    };
    let mut rows = Vec::new();
    for line in String::from_utf8_lossy(&out.stdout).lines() {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() != 20 {
            continue;
        }
        let tool = match f[0] {
            "open3d" => "Open3D",
            "small_gicp" => "small_gicp",
            _ => continue,
        };
        let method = match Method::parse(f[1]) {
            Some(m) => m.name(),
            None => continue,
        };
        let values: Vec<f64> = f[4..].iter().filter_map(|t| t.parse().ok()).collect();
        rows.push(Row {
            tool,
            method,
            ms: f[2].parse().ok(),
            iterations: f[3]
                .parse::<i64>()
                .ok()
                .and_then(|i| usize::try_from(i).ok()),
            result: matrix(&values).map(|m| m * pair.guess),
        });
    }
    rows
}

/// The pair's files: the source moved by the guess, and the target.
fn files(pair: &Pair, dir: &Path) -> (std::path::PathBuf, std::path::PathBuf) {
    let tag: String = pair
        .name
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    (
        dir.join(format!("{tag}_source.pcd")),
        dir.join(format!("{tag}_target.pcd")),
    )
}

fn bench_pair(pair: &Pair, o: &Options, dir: &Path) -> Result<()> {
    let source = moved(&pair.source, &pair.guess);
    let (source_file, target_file) = files(pair, dir);
    write_cloud(&source_file, &Cloud::new(source.clone()))?;
    write_cloud(&target_file, &Cloud::new(pair.target.clone()))?;
    let mut rows = Vec::new();
    for method in [Method::PointToPoint, Method::PointToPlane, Method::Gicp] {
        rows.push(ours(pair, &source, method, o.runs)?);
    }
    rows.extend(pcl_icp(pair, dir, o.runs)?);
    rows.extend(python_peers(pair, dir, o.runs));
    println!(
        "\n{}: {} source points onto {} target points, max correspondence distance {} m, \
         guess {:.1} deg / {:.1} mm off",
        pair.name,
        pair.source.len(),
        pair.target.len(),
        pair.max_distance_m,
        rotation_error_rad(&pair.guess, &pair.truth).to_degrees(),
        translation_error_m(&pair.guess, &pair.truth) * 1e3
    );
    println!(
        "| method | tool | median ms | iterations | rotation error deg | translation error mm |"
    );
    println!("|---|---|---:|---:|---:|---:|");
    for method in Method::NAMES {
        for r in rows.iter().filter(|r| r.method == method) {
            let na = || "n/a".to_string();
            println!(
                "| {} | {} | {} | {} | {} | {} |",
                r.method,
                r.tool,
                r.ms.map(|v| format!("{v:.1}")).unwrap_or_else(na),
                r.iterations.map(|v| v.to_string()).unwrap_or_else(na),
                r.result
                    .map(|m| format!("{:.4}", rotation_error_rad(&m, &pair.truth).to_degrees()))
                    .unwrap_or_else(na),
                r.result
                    .map(|m| format!("{:.3}", translation_error_m(&m, &pair.truth) * 1e3))
                    .unwrap_or_else(na),
            );
        }
    }
    Ok(())
}

fn main() -> std::process::ExitCode {
    let run = || -> Result<()> {
        let o = parse_args(
            "register_bench: our ICP beside pcl_icp, Open3D and small_gicp, one thread each",
        )?;
        let scratch = tempfile_dir(&o)?;
        for pair in [tof_pair()?, bunny_pair()?] {
            bench_pair(&pair, &o, &scratch)?;
        }
        println!(
            "\n{} runs per figure, median. Machine load varies: compare within a table.",
            o.runs
        );
        Ok(())
    };
    match run() {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}

/// The folder the clouds are written to: `--keep DIR`, or a fresh one under the
/// system's temporary folder.
fn tempfile_dir(o: &Options) -> Result<std::path::PathBuf> {
    let dir = match &o.keep {
        Some(d) => d.clone(),
        None => std::env::temp_dir().join(format!("register_bench_{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
}
