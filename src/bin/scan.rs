//! `scan`: measures an animal from scan files, the whole chain in-process (see
//! `livestock_perception::scan`).

use anyhow::{bail, Context, Result};
use livestock_perception::cloud::Cloud;
use livestock_perception::measure::Species;
use livestock_perception::mesh::ros::mesh_cloud;
use livestock_perception::mesh::MeshParams;
use livestock_perception::node::args;
use livestock_perception::params::{help_listing, Params, ParamsFile};
use livestock_perception::register::rig::refine_views;
use livestock_perception::register::IcpParams;
use livestock_perception::scan::{
    load_views, param_specs, scan_files, scan_points, GroundHint, ScanInput, ScanParams,
};
use std::process::ExitCode;

const USAGE: &str = "\
usage: scan FILE[@POSE] ... [--species cattle|sheep] [--json] [--up x,y,z]
            [--ground a,b,c,d] [--refine [--refine-distance M]] [--mesh OUT.ply|OUT.obj]
            [--ros-args -p name:=value ... --params-file f.yaml]

Measures one animal from scan files: PCD, PLY (float or double coordinates, any extra
properties, as Open3D writes them) or text x y z (.txt .xyz .asc .pts .csv). Each file
may carry a pose file after '@': 16 whitespace-separated numbers, a row-major 4x4
world_from_sensor rigid transform; the files are moved into the world frame with their
poses and merged. World z is not assumed to be up: the ground is found, as the floor
the animal stands on or, when the cloud has no floor, as the plane through its hooves.

options:
  --species S      cattle (default) or sheep
  --json           print one JSON object on the last line instead of YAML
  --up x,y,z       the up direction in the world frame (for clouds without floor or legs)
  --ground a,b,c,d the ground plane a x + b y + c z + d = 0 in the world frame
  --refine         refine the given poses by ICP (point-to-plane): each file after the
                   first is registered onto those before it (order the files so
                   each overlaps the ones before it); a file that does not register,
                   or whose correction exceeds 5 cm or 3 degrees, is left out (said
                   on stderr)
  --refine-distance M  ICP's largest correspondence distance, m (default 0.05: poses
                   off by up to a few centimetres)
  --mesh OUT       also write the animal's surface mesh (ground frame; the mesher's
                   defaults: greedy projection, holes of at most 30 edges closed) to
                   OUT, binary PLY (.ply) or Wavefront OBJ (.obj)
  --help           this text, then the parameters

Output: the BodySize fields (as msg/BodySize.msg names them, ground frame: z up, ground
z = 0), then `ground` (floor, hooves or given: which ground was used; hooves lowers the
confidence), `ground_plane` (the ground in the world frame, unit normal up) and
`landmarks` (name: [x, y, z] in the ground frame). A dimension that could not be
measured is NaN: `.nan` in YAML, `null` in JSON. Exit status 1 on any error (a missing
file, a bad pose file, no animal, no ground found: then give --up or --ground).
";

/// The largest correction `--refine` accepts: 5 cm, 3 degrees.
const MAX_CORRECTION: (f64, f64) = (0.05, 3.0);

fn vector<const N: usize>(flag: &str, text: &str) -> Result<[f64; N]> {
    let values: Vec<f64> = text
        .split(',')
        .map(|t| t.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .with_context(|| format!("{flag} {text}: not {N} comma-separated numbers"))?;
    let arr: [f64; N] = values
        .try_into()
        .map_err(|v: Vec<f64>| anyhow::anyhow!("{flag} {text}: {} numbers, {N} needed", v.len()))?;
    if !arr.iter().all(|v| v.is_finite()) {
        bail!("{flag} {text}: every number must be finite");
    }
    Ok(arr)
}

fn help() -> String {
    format!("{USAGE}{}", help_listing(&param_specs()))
}

fn run() -> Result<Option<String>> {
    let cli = args::parse(std::env::args().skip(1))?;
    let mut inputs = Vec::new();
    let mut species = Species::Cattle;
    let mut json = false;
    let mut hint = GroundHint::None;
    let mut refine: Option<f64> = None;
    let mut distance = IcpParams::default().max_correspondence_distance_m;
    let mut mesh_out: Option<std::path::PathBuf> = None;
    let mut it = cli.args.iter();
    while let Some(arg) = it.next() {
        let mut value = || {
            it.next()
                .with_context(|| format!("{arg} needs a value (see --help)"))
        };
        match arg.as_str() {
            "-h" | "--help" => return Ok(Some(help())),
            "--species" => species = value()?.parse().map_err(anyhow::Error::msg)?,
            "--json" => json = true,
            "--refine" => refine = Some(distance),
            "--refine-distance" => {
                let text = value()?;
                distance = text
                    .parse::<f64>()
                    .ok()
                    .filter(|d| d.is_finite() && *d > 0.0)
                    .with_context(|| format!("--refine-distance {text}: not a distance > 0"))?;
                refine = refine.map(|_| distance);
            }
            "--up" => {
                if matches!(hint, GroundHint::Plane(_)) {
                    bail!("--up and --ground cannot both be given");
                }
                hint = GroundHint::Up(vector::<3>("--up", value()?)?);
            }
            "--ground" => {
                if matches!(hint, GroundHint::Up(_)) {
                    bail!("--up and --ground cannot both be given");
                }
                hint = GroundHint::Plane(vector::<4>("--ground", value()?)?);
            }
            "--mesh" => {
                let path = std::path::PathBuf::from(value()?);
                match path.extension().and_then(|e| e.to_str()) {
                    Some("ply" | "obj") => mesh_out = Some(path),
                    _ => bail!(
                        "--mesh {}: the file must end in .ply or .obj",
                        path.display()
                    ),
                }
            }
            other if other.starts_with("--") => {
                bail!("unknown option '{other}' (see --help)")
            }
            file => inputs.push(ScanInput::parse(file)),
        }
    }
    if inputs.is_empty() {
        bail!("no scan file given\n\n{USAGE}");
    }
    let files = cli
        .ros
        .params_files
        .iter()
        .map(|p| ParamsFile::read(p))
        .collect::<Result<Vec<_>, _>>()?;
    let params = Params::resolve(&param_specs(), "/scan", "scan", &files, &cli.ros.params)?;
    let params = ScanParams::from_params(&params)?;
    let result = match refine {
        None => scan_files(&inputs, species, hint, &params)?,
        Some(d) => {
            let icp = IcpParams {
                max_correspondence_distance_m: d,
                ..IcpParams::default()
            };
            let views = load_views(&inputs)?;
            // A pose is off by a little: a larger correction is ICP sliding to a wrong
            // fit (views that overlap only on a floor), and that file is left out.
            let (merged, corrections) = refine_views(&views, &icp, Some(MAX_CORRECTION))?;
            for (input, c) in inputs.iter().skip(1).zip(&corrections) {
                match c {
                    Ok(t) => eprintln!(
                        "refined {}: {:.1} mm, {:.3} degrees",
                        input.cloud.display(),
                        t.translation.vector.norm() * 1e3,
                        t.rotation.angle().to_degrees()
                    ),
                    Err(e) => eprintln!("left out {}: {e}", input.cloud.display()),
                }
            }
            let used = 1 + corrections.iter().filter(|c| c.is_ok()).count();
            if merged.is_empty() {
                bail!("the scan files hold no finite point");
            }
            scan_points(&merged, used as u32, species, hint, &params)?
        }
    };
    if let Some(path) = &mesh_out {
        let cloud = Cloud::new(result.grounded.animal.clone()).with_header("ground", 0);
        let mesh = mesh_cloud(&cloud, &MeshParams::default())
            .with_context(|| format!("meshing the animal for --mesh {}", path.display()))?;
        if path.extension().is_some_and(|e| e == "obj") {
            mesh.write_obj(path)?;
        } else {
            mesh.write_ply(path, "livestock_perception scan: the animal, ground frame")?;
        }
    }
    Ok(Some(if json {
        result.to_json() + "\n"
    } else {
        result.to_yaml()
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
