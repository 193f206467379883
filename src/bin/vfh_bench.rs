//! `vfh_bench`: times the classifier's per-frame work against PCL's command-line tools on
//! the same cluster, one core, and prints a table.
//!
//! ```text
//! cargo run --release --bin vfh_bench [-- --runs 5 --keep DIR]
//! ```
//!
//! The clusters: a simulated cow and a simulated ewe as the segmenter gives them from one
//! 176 x 132 ToF frame with 3 cm voxels (ground frame), written as PCDs. PCL: the compute
//! times its tools print (`pcl_normal_estimation -radius R`: "Computed normals in X ms";
//! `pcl_vfh_estimation`: "[done, X ms : 1 points]", which includes the kd-tree PCL's
//! Feature builds), no process start-up or file input/output, and no lookup (PCL's tools
//! have none). Ours: normals (the same radius, kd-tree included) + VFH + the 5 nearest
//! entries of the shipped library, linear scan and k-d tree; and the whole frame (every
//! cluster of the frame through `Classifier::classify`). Medians of `--runs` runs.

#[path = "support/bench.rs"]
#[allow(dead_code)] // the barn frame of the other benches is not used here
mod bench;

use anyhow::{Context, Result};
use bench::{have, median, parse_args, strip_ansi};
use livestock_perception::camera::{Species, Trunk};
use livestock_perception::classify::classifier::shape_features;
use livestock_perception::classify::scenes::{draw, simulate, SimFrame};
use livestock_perception::classify::{vfh, Classifier, ClassifierParams, Search, VfhParams};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::write_cloud;
use livestock_perception::normals::{estimate_normals, NormalParams};
use std::process::{Command, ExitCode};
use std::time::Instant;

fn cluster(frame: &SimFrame) -> Result<Vec<[f32; 3]>> {
    let animal = frame
        .truth
        .iter()
        .find(|t| t.class == "animal")
        .context("the animal is not a cluster")?;
    let labels = frame.clusters.field("label").context("label")?.to_u32_vec();
    Ok(frame
        .clusters
        .points()
        .iter()
        .zip(&labels)
        .filter(|(_, l)| **l == animal.label)
        .map(|(p, _)| *p)
        .collect())
}

/// A PCL tool's compute time: the number after `marker` and before ` ms`.
fn pcl_ms(tool: &str, args: &[&str], marker: &str) -> Result<Option<f64>> {
    if !have(tool) {
        return Ok(None);
    }
    let out = Command::new(tool)
        .args(args)
        .output()
        .with_context(|| format!("running {tool}"))?;
    let text = strip_ansi(&format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    ));
    let ms = text
        .rsplit(marker)
        .next()
        .and_then(|rest| rest.split(" ms").next())
        .and_then(|v| v.trim().parse().ok())
        .with_context(|| format!("{tool}: no '{marker} X ms' in: {text}"))?;
    Ok(Some(ms))
}

fn time<T>(runs: usize, mut f: impl FnMut() -> Result<T>) -> Result<f64> {
    let mut v = Vec::new();
    for _ in 0..runs {
        let t = Instant::now();
        std::hint::black_box(f()?);
        v.push(t.elapsed().as_secs_f64() * 1e3);
    }
    Ok(median(v))
}

fn run() -> Result<()> {
    let o =
        parse_args("times normals + VFH + library lookup against PCL's tools on the same cluster")?;
    let dir = match &o.keep {
        Some(d) => {
            std::fs::create_dir_all(d)?;
            d.clone()
        }
        None => std::env::temp_dir().join(format!("vfh_bench_{}", std::process::id())),
    };
    std::fs::create_dir_all(&dir)?;
    let linear = Classifier::new(ClassifierParams::default())?;
    let tree = Classifier::new(ClassifierParams {
        search: Search::KdTree,
        ..ClassifierParams::default()
    })?;
    let radius = linear.library().normal_radius_m;
    println!(
        "| cluster | points | PCL normals | PCL VFH | PCL total | our normals | our VFH | lookup linear / kd-tree ({} entries) | our total (linear) | ours / PCL | whole frame (clusters) |",
        linear.library().len()
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|");
    for (name, species, seed, index) in [
        ("cow", Species::Cattle, 7, 3),
        ("ewe", Species::Sheep, 7, 3),
    ] {
        let frame =
            simulate(&draw(species, Trunk::Ellipsoids, seed, index)).map_err(anyhow::Error::msg)?;
        let points = cluster(&frame)?;
        let vp = frame.viewpoint;
        let input = dir.join(format!("{name}.pcd"));
        let with_normals = dir.join(format!("{name}_normals.pcd"));
        let out = dir.join(format!("{name}_vfh.pcd"));
        write_cloud(&input, &Cloud::new(points.clone()))?;
        let (i, n, v) = (
            input.to_string_lossy().to_string(),
            with_normals.to_string_lossy().to_string(),
            out.to_string_lossy().to_string(),
        );
        let r = radius.to_string();
        let mut pn = Vec::new();
        let mut pv = Vec::new();
        for _ in 0..o.runs {
            if let Some(ms) = pcl_ms(
                "pcl_normal_estimation",
                &[&i, &n, "-radius", &r],
                "Computed normals in",
            )? {
                pn.push(ms);
            }
            if let Some(ms) = pcl_ms("pcl_vfh_estimation", &[&n, &v], "[done,")? {
                pv.push(ms);
            }
        }
        let params = NormalParams { k: 0, radius };
        let normals_ms = time(o.runs, || Ok(estimate_normals(&points, &params, vp)?))?;
        let normals: Vec<[f32; 3]> = estimate_normals(&points, &params, vp)?
            .iter()
            .map(|n| n.normal)
            .collect();
        let vp_params = VfhParams {
            viewpoint: vp,
            ..VfhParams::default()
        };
        let vfh_ms = time(o.runs, || Ok(vfh(&points, &normals, &vp_params)?))?;
        let sig = vfh(&points, &normals, &vp_params)?;
        let scale = shape_features(&points).scale();
        let lin_ms = time(o.runs * 20, || Ok(linear.judge(&sig, &scale)))?;
        let tree_ms = time(o.runs * 20, || Ok(tree.judge(&sig, &scale)))?;
        let frame_ms = time(o.runs, || Ok(linear.classify(&frame.clusters, vp)?))?;
        let ours = normals_ms + vfh_ms + lin_ms;
        let pcl_total =
            (!pn.is_empty() && !pv.is_empty()).then(|| median(pn.clone()) + median(pv.clone()));
        let f = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.2} ms"));
        println!(
            "| {name} | {} | {} | {} | {} | {normals_ms:.2} ms | {vfh_ms:.3} ms | {lin_ms:.3} / {tree_ms:.3} ms | {ours:.2} ms | {} | {frame_ms:.2} ms ({}) |",
            points.len(),
            f((!pn.is_empty()).then(|| median(pn.clone()))),
            f((!pv.is_empty()).then(|| median(pv.clone()))),
            f(pcl_total),
            pcl_total.map_or("n/a".into(), |p| format!("{:.2}", ours / p)),
            frame.truth.len()
        );
    }
    if o.keep.is_none() {
        let _ = std::fs::remove_dir_all(&dir);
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
