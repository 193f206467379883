//! `mesh_bench`: our greedy projection triangulation beside PCL's (`pcl_gp3_surface`) on
//! the same clouds with the same normals, printed as one table.
//!
//! Clouds: PCL's `table_scene_lms400_downsampled` (its meshing tutorial cloud), the
//! Stanford bunny's `bun000` scan, and a simulated cow seen from 16 views around it
//! (each frame through the filter node's statistical outlier removal, animal points
//! only, in the barn frame), voxel-filtered at 1 cm as the stitcher leaves it. Normals: ours (`normals::estimate_normals`, k = 20, towards the sensor or, for the
//! cow, the barn's origin), written with the points to a PCD file both meshers read.
//! Both run with `-radius 0.05 -mu 2.5` and PCL's other defaults.
//!
//! Per mesher: triangles; holes (boundary loops; for ours before and after closing loops
//! of at most 30 edges, the mesher's default); edges in more than two triangles; the
//! Hausdorff distance between the mesh's surface (vertices, edge midpoints, centroids) and
//! the input points, ours and `pcl_compute_hausdorff`'s (the oracle; "-" without PCL);
//! and the median triangulation time (PCL's as it prints it, without file reading).
//!
//! `mesh_bench [--runs N] [--data DIR] [--keep OUT] [--raw-cow] [--no-flying-pixels]`
//! or `mesh_bench --once DIR [--triangles OUT]`
//! (`--keep OUT`: the PCD files both meshers read, with and without normals, are left in
//! directory OUT, for profiling on the same inputs; `--raw-cow`:
//! the cow's frames without the statistical outlier filter, sensor outliers and flying
//! pixels kept; `--no-flying-pixels`: the cow rendered with the sensor's flying pixels
//! off, to show what sets its Hausdorff distance); DIR holds `pcl/` and `stanford_bunny/`; default
//! the crate's `tests/data`). PCL's tools are optional: without them only our columns
//! are filled.
//!
//! `--once DIR`: no comparison; each `*_normals.pcd` file in DIR (as `--keep` leaves them)
//! is meshed once by ours (triangulation and closing loops of at most 30 edges), for
//! counting instructions under a profiler on the bench's inputs; `--triangles OUT`
//! writes each mesh's triangles to `OUT/<name>.txt`, one a line, each rotated to start
//! at its lowest vertex and the lines sorted, so two versions' meshes can be compared
//! triangle for triangle.

use anyhow::{bail, Context, Result};
use livestock_perception::camera::{CameraModel, Pose, SimConfig, Simulator, Species, Vec3};
use livestock_perception::cloud::Cloud;
use livestock_perception::filter::statistical::statistical_inliers;
use livestock_perception::filter::{voxel_grid, StatisticalParams, VoxelParams};
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::mesh::vtk::parse_vtk;
use livestock_perception::mesh::{fill_holes, greedy_projection, quality, GreedyParams, Mesh};
use livestock_perception::normals::{
    add_normal_fields, estimate_normals, normals_from_fields, NormalParams,
};
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};
use std::time::{Duration, Instant};

/// A cow rendered from 16 views around it, each frame through the statistical outlier
/// filter (`raw`: not), animal points only, 1 cm voxels.
fn simulated_cow(raw: bool, flying: bool) -> Result<Vec<[f32; 3]>> {
    let camera = CameraModel::new(320, 240, 60.0, 45.0).map_err(|e| anyhow::anyhow!("{e}"))?;
    let mut points = Vec::new();
    for ring in 0..2 {
        for k in 0..8 {
            let yaw = 45.0 * k as f64 + 22.5 * ring as f64;
            let (s, c) = yaw.to_radians().sin_cos();
            let dist = 2.4;
            let height = 0.8 + 0.8 * ring as f64;
            let mut config = SimConfig::new(Species::Cattle);
            config.camera = camera;
            let pitch = (height - 0.9_f64).atan2(dist).to_degrees();
            config.pose =
                Pose::from_yaw_pitch_roll(Vec3::new(-dist * c, -dist * s, height), yaw, pitch, 0.0);
            config.seed = (ring * 8 + k) as u64;
            if !flying {
                config.sensor.flying_pixels = 0.0;
            }
            let sim = Simulator::new(config);
            let frame = sim.frame(0);
            let objects = sim.scene().objects();
            // The filter node's statistical outlier removal on the whole frame, as the
            // stitcher's input has had it: the sensor's outliers (a range anywhere in
            // 0.3-8 m along the ray) and flying pixels (between the animal's edge and
            // the background) keep the label of the surface the ray hit, so without it
            // they are "animal" points metres from the animal.
            let finite: Vec<(usize, [f32; 3])> = frame
                .points
                .iter()
                .enumerate()
                .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
                .map(|(i, p)| (i, *p))
                .collect();
            let xyz: Vec<[f32; 3]> = finite.iter().map(|(_, p)| *p).collect();
            let inlier = statistical_inliers(&xyz, &StatisticalParams::default());
            for ((i, p), keep) in finite.iter().zip(inlier) {
                if !keep && !raw {
                    continue;
                }
                let o = frame.objects[*i];
                if objects
                    .get(o as usize)
                    .is_some_and(|ob| ob.label.is_animal())
                {
                    let q = sim.config().pose.to_barn(&Vec3::new(
                        f64::from(p[0]),
                        f64::from(p[1]),
                        f64::from(p[2]),
                    ));
                    points.push([q.x as f32, q.y as f32, q.z as f32]);
                }
            }
        }
    }
    let voxels = voxel_grid(
        &Cloud::new(points),
        &VoxelParams {
            leaf_size_m: 0.01,
            min_points_per_voxel: 1,
        },
    )?;
    Ok(voxels.points().to_vec())
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort();
    v[v.len() / 2]
}

fn tool(name: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .map(|d| d.join(name))
            .find(|p| p.is_file())
    })
}

/// Runs `pcl_gp3_surface` and returns its mesh and the time it prints for the
/// triangulation.
fn pcl_gp3(exe: &Path, input: &Path, out: &Path) -> Result<(Mesh, Duration)> {
    let o = Command::new(exe)
        .arg(input)
        .arg(out)
        .args(["-radius", "0.05", "-mu", "2.5"])
        .output()
        .context("running pcl_gp3_surface")?;
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    if !o.status.success() {
        bail!("pcl_gp3_surface failed: {text}");
    }
    // stdout: "[done, 843.2 ms : 12345 polygons]" for the triangulation, then the same
    // for the saving ("Computing" itself goes to stderr).
    let stdout = String::from_utf8_lossy(&o.stdout);
    let ms: f64 = stdout
        .lines()
        .find(|l| l.contains("polygons]"))
        .and_then(|l| l.split("done, ").nth(1))
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| s.parse().ok())
        .with_context(|| format!("no time in PCL's output: {text}"))?;
    let mesh = parse_vtk(&std::fs::read_to_string(out)?)?;
    Ok((mesh, Duration::from_secs_f64(ms / 1e3)))
}

/// `pcl_compute_hausdorff a.pcd b.pcd`'s distance.
fn pcl_hausdorff(exe: &Path, a: &Path, b: &Path) -> Result<f64> {
    let o = Command::new(exe).arg(a).arg(b).output()?;
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    text.split("Hausdorff Distance: ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| {
            s.trim_end_matches(|c: char| !c.is_ascii_digit())
                .parse()
                .ok()
        })
        .with_context(|| format!("no distance in pcl_compute_hausdorff's output: {text}"))
}

struct Row {
    name: String,
    points: usize,
    mesher: &'static str,
    triangles: usize,
    holes: String,
    non_manifold: usize,
    hausdorff: f64,
    oracle: Option<f64>,
    time: Duration,
}

fn run() -> Result<()> {
    let mut runs = 5usize;
    let mut raw = false;
    let mut flying = true;
    let mut data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut keep: Option<PathBuf> = None;
    let mut once: Option<PathBuf> = None;
    let mut triangles: Option<PathBuf> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().with_context(|| format!("{a} needs a value"));
        match a.as_str() {
            "--runs" => runs = value()?.parse().context("--runs")?,
            "--data" => data = PathBuf::from(value()?),
            "--keep" => keep = Some(PathBuf::from(value()?)),
            "--raw-cow" => raw = true,
            "--no-flying-pixels" => flying = false,
            "--once" => once = Some(PathBuf::from(value()?)),
            "--triangles" => triangles = Some(PathBuf::from(value()?)),
            other => bail!("unknown argument '{other}' (see the source's header)"),
        }
    }
    if runs == 0 {
        bail!("--runs must be > 0");
    }
    if let Some(dir) = once {
        return mesh_once(&dir, triangles.as_deref());
    }
    if triangles.is_some() {
        bail!("--triangles needs --once");
    }
    let gp3 = tool("pcl_gp3_surface");
    let hd = tool("pcl_compute_hausdorff");
    let dir = match &keep {
        Some(d) => {
            std::fs::create_dir_all(d).with_context(|| format!("--keep {}", d.display()))?;
            d.clone()
        }
        None => tempfile_dir()?,
    };
    let finite = |c: Cloud| -> Vec<[f32; 3]> {
        c.points()
            .iter()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .copied()
            .collect()
    };
    let inputs: Vec<(String, Vec<[f32; 3]>, [f32; 3])> = vec![
        (
            "table_scene_lms400_downsampled".into(),
            finite(read_cloud(
                &data.join("pcl/table_scene_lms400_downsampled.pcd"),
            )?),
            [0.0; 3],
        ),
        (
            "bunny bun000".into(),
            finite(read_cloud(&data.join("stanford_bunny/bun000.pcd"))?),
            [0.0, 0.0, 1.0],
        ),
        (
            format!(
                "simulated cow, 16 views{}{}",
                if raw { ", unfiltered" } else { "" },
                if flying { "" } else { ", no flying pixels" }
            ),
            simulated_cow(raw, flying)?,
            [0.0; 3],
        ),
    ];
    let params = GreedyParams::default();
    let mut rows = Vec::new();
    let mut ratios: Vec<(String, f64)> = Vec::new();
    for (name, pts, viewpoint) in inputs {
        let normals = estimate_normals(&pts, &NormalParams { k: 20, radius: 0.0 }, viewpoint)?;
        let nrm: Vec<[f32; 3]> = normals.iter().map(|n| n.normal).collect();
        let mut cloud = Cloud::new(pts.clone());
        add_normal_fields(&mut cloud, &normals)?;
        let slug: String = name.chars().filter(|c| c.is_ascii_alphanumeric()).collect();
        let input = dir.join(format!("{slug}.pcd"));
        write_cloud(&input, &Cloud::new(pts.clone()))?;
        let with_normals = dir.join(format!("{slug}_normals.pcd"));
        write_cloud(&with_normals, &cloud)?;
        // The two meshers' runs interleaved (ours, PCL's, ours, ...), so a change in the
        // machine's load falls on both alike.
        let mut times = Vec::new();
        let mut mesh = Mesh::default();
        let mut pcl_times = Vec::new();
        let mut pm = Mesh::default();
        for _ in 0..runs {
            let t = Instant::now();
            mesh = greedy_projection(&pts, &nrm, &params)?;
            times.push(t.elapsed());
            if let Some(exe) = &gp3 {
                let (m, t) = pcl_gp3(exe, &with_normals, &dir.join(format!("{slug}.vtk")))?;
                pm = m;
                pcl_times.push(t);
            }
        }
        // Ours.
        let t = Instant::now();
        let mut closed = mesh.clone();
        fill_holes(&mut closed, 30);
        let fill_time = t.elapsed();
        if !pcl_times.is_empty() {
            let mut r: Vec<f64> = times
                .iter()
                .zip(&pcl_times)
                .map(|(o, p)| (*o + fill_time).as_secs_f64() / p.as_secs_f64())
                .collect();
            r.sort_by(f64::total_cmp);
            ratios.push((name.clone(), r[r.len() / 2]));
        }
        let before = quality::check(&mesh);
        let after = quality::check(&closed);
        let samples = quality::surface_samples(&closed);
        let (a, b) = quality::hausdorff(&samples, &pts);
        let oracle = match &hd {
            Some(exe) => {
                let s = dir.join(format!("{slug}_ours_samples.pcd"));
                write_cloud(&s, &Cloud::new(samples))?;
                Some(pcl_hausdorff(exe, &s, &input)?)
            }
            None => None,
        };
        rows.push(Row {
            name: name.clone(),
            points: pts.len(),
            mesher: "ours",
            triangles: closed.triangles.len(),
            holes: format!("{} -> {}", before.boundary_loops, after.boundary_loops),
            non_manifold: after.non_manifold_edges,
            hausdorff: a.max(b),
            oracle,
            time: median(times) + fill_time,
        });
        // PCL.
        if gp3.is_some() {
            // Unused points are not part of the surface.
            let used = Mesh::from_indexed(&pm.vertices, &pm.triangles);
            let q = quality::check(&used);
            let samples = quality::surface_samples(&used);
            let (a, b) = quality::hausdorff(&samples, &pts);
            let oracle = match &hd {
                Some(exe) => {
                    let s = dir.join(format!("{slug}_pcl_samples.pcd"));
                    write_cloud(&s, &Cloud::new(samples))?;
                    Some(pcl_hausdorff(exe, &s, &input)?)
                }
                None => None,
            };
            rows.push(Row {
                name,
                points: pts.len(),
                mesher: "PCL gp3",
                triangles: used.triangles.len(),
                holes: q.boundary_loops.to_string(),
                non_manifold: q.non_manifold_edges,
                hausdorff: a.max(b),
                oracle,
                time: median(pcl_times),
            });
        }
    }
    println!("greedy projection, radius 0.05 m, mu 2.5, PCL's other defaults; median of {runs} runs, one core");
    println!("| cloud | points | mesher | triangles | holes | edges in >2 triangles | Hausdorff m (ours / pcl_compute_hausdorff) | time ms |");
    println!("|---|---:|---|---:|---:|---:|---|---:|");
    for r in &rows {
        println!(
            "| {} | {} | {} | {} | {} | {} | {:.4} / {} | {:.1} |",
            r.name,
            r.points,
            r.mesher,
            r.triangles,
            r.holes,
            r.non_manifold,
            r.hausdorff,
            r.oracle.map_or("-".into(), |v| format!("{v:.4}")),
            r.time.as_secs_f64() * 1e3
        );
    }
    println!("holes for ours: before -> after closing loops of at most 30 edges; our time includes the closing");
    for (name, r) in &ratios {
        println!("{name}: our time / PCL's {r:.3} (median over the interleaved runs' pairs)");
    }
    if keep.is_none() {
        std::fs::remove_dir_all(&dir).ok();
    }
    Ok(())
}

/// `--once`: each `*_normals.pcd` in `dir` meshed once, holes of at most 30 edges
/// closed; with `out`, the sorted triangle lists written there.
fn mesh_once(dir: &Path, out: Option<&Path>) -> Result<()> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("--once {}", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.file_name()
                .and_then(|n| n.to_str())
                .is_some_and(|n| n.ends_with("_normals.pcd"))
        })
        .collect();
    files.sort();
    if files.is_empty() {
        bail!("no *_normals.pcd file in {}", dir.display());
    }
    if let Some(o) = out {
        std::fs::create_dir_all(o).with_context(|| format!("--triangles {}", o.display()))?;
    }
    let params = GreedyParams::default();
    for f in files {
        let cloud = read_cloud(&f)?;
        let nrm: Vec<[f32; 3]> = normals_from_fields(&cloud)
            .with_context(|| format!("{}: no normal_x/y/z fields", f.display()))?
            .iter()
            .map(|n| n.normal)
            .collect();
        let t = Instant::now();
        let mut mesh = greedy_projection(cloud.points(), &nrm, &params)?;
        fill_holes(&mut mesh, 30);
        let took = t.elapsed();
        let name = f
            .file_name()
            .and_then(|n| n.to_str())
            .unwrap_or_default()
            .trim_end_matches("_normals.pcd")
            .to_string();
        println!(
            "{name}: {} points, {} triangles, {:.1} ms",
            cloud.len(),
            mesh.triangles.len(),
            took.as_secs_f64() * 1e3
        );
        if let Some(o) = out {
            let mut lines: Vec<[u32; 3]> = mesh
                .triangles
                .iter()
                .map(|t| {
                    let k = (0..3).min_by_key(|&k| t[k]).unwrap_or(0);
                    [t[k], t[(k + 1) % 3], t[(k + 2) % 3]]
                })
                .collect();
            lines.sort_unstable();
            let text: String = lines
                .iter()
                .map(|t| format!("{} {} {}\n", t[0], t[1], t[2]))
                .collect();
            std::fs::write(o.join(format!("{name}.txt")), text)?;
        }
    }
    Ok(())
}

fn tempfile_dir() -> Result<PathBuf> {
    let dir = std::env::temp_dir().join(format!("mesh_bench_{}", std::process::id()));
    std::fs::create_dir_all(&dir)?;
    Ok(dir)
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
