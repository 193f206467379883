//! `vfh_library`: VFH signatures of clouds, and the model library the classifier matches
//! against (see `livestock_perception::classify`).

use anyhow::{bail, Context, Result};
use livestock_perception::classify::{vfh, VfhParams};
use livestock_perception::io::read_cloud;
use std::path::Path;
use std::process::ExitCode;

fn signature(path: &Path) -> Result<()> {
    let cloud = read_cloud(path).with_context(|| format!("reading {}", path.display()))?;
    let normals = match (
        cloud.field("normal_x"),
        cloud.field("normal_y"),
        cloud.field("normal_z"),
    ) {
        (Some(x), Some(y), Some(z)) => {
            let (x, y, z) = (x.to_f32_vec(), y.to_f32_vec(), z.to_f32_vec());
            (0..cloud.len())
                .map(|i| [x[i], y[i], z[i]])
                .collect::<Vec<_>>()
        }
        _ => bail!("{}: no normal_x/normal_y/normal_z fields", path.display()),
    };
    let h = vfh(cloud.points(), &normals, &VfhParams::default())?;
    let text: Vec<String> = h.0.iter().map(|v| format!("{v}")).collect();
    println!("{}", text.join(" "));
    Ok(())
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let r = match args.first().map(String::as_str) {
        Some("signature") if args.len() == 2 => signature(Path::new(&args[1])),
        _ => Err(anyhow::anyhow!("usage: vfh_library signature CLOUD")),
    };
    match r {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("Error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
