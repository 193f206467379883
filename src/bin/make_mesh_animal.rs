//! `make_mesh_animal`: writes the committed mesh animal, a dairy cow built by lofting
//! (`camera::loft::dairy_cow`), as binary PLY with its sidecar of landmarks and parts.
//!
//! ```text
//! make_mesh_animal --output-dir DIR [--obj]
//! ```
//!
//! Writes `DIR/dairy_cow.ply` and `DIR/dairy_cow.animal.yaml` (with `--obj` also
//! `DIR/dairy_cow.obj`, the same mesh as text). A pure function of this program: running
//! it again writes the same bytes. Render it with
//! `camera_driver --ros-args -p animal.mesh:=DIR/dairy_cow.ply`.

use livestock_perception::camera::loft;
use livestock_perception::camera::mesh;
use std::path::Path;
use std::process::ExitCode;

const USAGE: &str = "usage: make_mesh_animal --output-dir DIR [--obj]";

fn main() -> ExitCode {
    let mut args = std::env::args().skip(1);
    let (mut dir, mut obj) = (None, false);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--output-dir" | "-o" => dir = args.next(),
            "--obj" => obj = true,
            "-h" | "--help" => {
                println!("{USAGE}");
                return ExitCode::SUCCESS;
            }
            other => {
                eprintln!("Error: unknown argument '{other}'\n{USAGE}");
                return ExitCode::from(2);
            }
        }
    }
    let Some(dir) = dir else {
        eprintln!("Error: --output-dir is required\n{USAGE}");
        return ExitCode::from(2);
    };
    let dir = Path::new(&dir);
    let (file, sidecar) = match loft::dairy_cow() {
        Ok(v) => v,
        Err(e) => {
            eprintln!("Error: cannot build the mesh: {e}");
            return ExitCode::FAILURE;
        }
    };
    let ply = mesh::write_ply(
        &file,
        "livestock_perception dairy cow mesh animal (make_mesh_animal), metres, body frame\n\
         x forward, y left, z up, floor z = 0; landmarks in dairy_cow.animal.yaml",
    );
    let mut outputs = vec![
        ("dairy_cow.ply", ply),
        ("dairy_cow.animal.yaml", sidecar.into_bytes()),
    ];
    if obj {
        outputs.push(("dairy_cow.obj", mesh::write_obj(&file).into_bytes()));
    }
    if let Err(e) = std::fs::create_dir_all(dir) {
        eprintln!("Error: cannot create {}: {e}", dir.display());
        return ExitCode::FAILURE;
    }
    for (name, bytes) in outputs {
        let path = dir.join(name);
        if let Err(e) = std::fs::write(&path, &bytes) {
            eprintln!("Error: cannot write {}: {e}", path.display());
            return ExitCode::FAILURE;
        }
        println!("{}: {} bytes", path.display(), bytes.len());
    }
    println!(
        "{} vertices, {} triangles, parts: {}",
        file.vertices.len(),
        file.triangles.len(),
        file.part_names.join(", ")
    );
    ExitCode::SUCCESS
}
