//! `register`: the rigid transform that lays one cloud file onto another (see
//! `livestock_perception::register`).

use anyhow::{bail, Context, Result};
use livestock_perception::io::read_cloud;
use livestock_perception::node::args;
use livestock_perception::params::{help_listing, Params, ParamsFile};
use livestock_perception::register::{
    coarse_guess, isometry_from_rigid, param_specs, register_to, rigid_from_isometry, IcpParams,
    Method, Target,
};
use livestock_perception::scan::{json_number, json_string, read_pose};
use nalgebra::Isometry3;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

const USAGE: &str = "\
usage: register SOURCE TARGET [--guess POSE_FILE | --coarse]
                [--method point_to_point|point_to_plane|gicp] [--json]
                [--ros-args -p icp.name:=value ... --params-file f.yaml]

Registers the SOURCE cloud onto the TARGET cloud (PCD, PLY or text x y z) by ICP and
prints the rigid transform target_from_source: a source point p lies at
target_from_source * p in the target's frame.

options:
  --guess FILE   initial target_from_source: a pose file (16 whitespace-separated
                 numbers, a row-major 4x4 rigid transform, as `scan` reads them);
                 default: the identity
  --coarse       initial guess from the clouds' centroids and principal axes
  --method M     point_to_point, point_to_plane (default) or gicp (overrides icp.method)
  --json         one JSON object on the last line instead of the text below
  --help         this text, then the parameters

Output: `target_from_source:` and the 4x4 matrix on four lines (a pose file), then
fitness (share of source points within icp.max_correspondence_distance of the target),
rmse_m, correspondences, iterations, converged and time_ms (the registration alone,
the files read before). With --json, one object with the keys target_from_source (16
numbers, row-major), method, fitness, rmse_m, correspondences, iterations, converged,
time_ms. Exit status 1 on any error (a file, a bad pose file, or a registration that
failed: too few correspondences, diverged, fitness below icp.min_fitness).
";

fn help() -> String {
    format!("{USAGE}{}", help_listing(&param_specs("icp.")))
}

enum Guess {
    Identity,
    File(PathBuf),
    Coarse,
}

fn run() -> Result<Option<String>> {
    let cli = args::parse(std::env::args().skip(1))?;
    let mut files = Vec::new();
    let mut guess = Guess::Identity;
    let mut method = None;
    let mut json = false;
    let mut it = cli.args.iter();
    while let Some(arg) = it.next() {
        let mut value = || {
            it.next()
                .with_context(|| format!("{arg} needs a value (see --help)"))
        };
        match arg.as_str() {
            "-h" | "--help" => return Ok(Some(help())),
            "--json" => json = true,
            "--guess" | "--coarse" if !matches!(guess, Guess::Identity) => {
                bail!("--guess and --coarse cannot both be given")
            }
            "--guess" => guess = Guess::File(value()?.into()),
            "--coarse" => guess = Guess::Coarse,
            "--method" => {
                let name = value()?;
                method = Some(Method::parse(name).with_context(|| {
                    format!("--method {name}: not one of {}", Method::NAMES.join(", "))
                })?);
            }
            other if other.starts_with("--") => bail!("unknown option '{other}' (see --help)"),
            file => files.push(PathBuf::from(file)),
        }
    }
    let [source_path, target_path] = files.as_slice() else {
        bail!(
            "register needs a SOURCE and a TARGET file, got {} file(s)\n\n{USAGE}",
            files.len()
        );
    };
    let params_files = cli
        .ros
        .params_files
        .iter()
        .map(|p| ParamsFile::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    let specs = param_specs("icp.");
    let resolved = Params::resolve(
        &specs,
        "/register",
        "register",
        &params_files,
        &cli.ros.params,
    )?;
    resolved.check_ranges()?;
    let mut params = IcpParams::from_params(&resolved, "icp.")?;
    if let Some(m) = method {
        params.method = m;
    }
    let source = read_cloud(source_path)?;
    let target = read_cloud(target_path)?;
    let given = match &guess {
        Guess::File(path) => Some(isometry_from_rigid(&read_pose(path)?)),
        _ => None,
    };

    let start = Instant::now();
    let prepared = Target::new(target.points(), &params)
        .with_context(|| format!("target {}", target_path.display()))?;
    let initial = match (&guess, given) {
        (_, Some(g)) => g,
        (Guess::Coarse, _) => coarse_guess(source.points(), &prepared, &params)?,
        _ => Isometry3::identity(),
    };
    let result = register_to(source.points(), &prepared, &initial, &params).with_context(|| {
        format!(
            "registering {} onto {}",
            source_path.display(),
            target_path.display()
        )
    })?;
    let time_ms = start.elapsed().as_secs_f64() * 1e3;

    let m = rigid_from_isometry(&result.target_from_source).to_row_major();
    Ok(Some(if json {
        format!(
            "{{\"target_from_source\":[{}],\"method\":{},\"fitness\":{},\"rmse_m\":{},\"correspondences\":{},\"iterations\":{},\"converged\":{},\"time_ms\":{}}}\n",
            m.map(json_number).join(","),
            json_string(params.method.name()),
            json_number(result.fitness),
            json_number(result.rmse_m),
            result.correspondences,
            result.iterations,
            result.converged,
            json_number(time_ms),
        )
    } else {
        let mut out = String::from("target_from_source:\n");
        for row in m.chunks(4) {
            let cells: Vec<String> = row.iter().map(|v| format!("{v:.9}")).collect();
            out.push_str(&cells.join(" "));
            out.push('\n');
        }
        out.push_str(&format!(
            "method: {}\nfitness: {:.6}\nrmse_m: {:.6}\ncorrespondences: {}\niterations: {}\nconverged: {}\ntime_ms: {time_ms:.3}\n",
            params.method.name(),
            result.fitness,
            result.rmse_m,
            result.correspondences,
            result.iterations,
            result.converged,
        ));
        out
    }))
}

fn main() -> ExitCode {
    match run() {
        Ok(out) => {
            print!("{}", out.unwrap_or_default());
            ExitCode::SUCCESS
        }
        Err(e) => {
            eprintln!("Error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
