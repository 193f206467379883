//! Our greedy projection triangulation beside PCL 1.13's (`pcl_gp3_surface -radius 0.05
//! -mu 2.5`, PCL's other defaults) on PCL's meshing tutorial cloud
//! (table_scene_lms400_downsampled) and the Stanford bunny scan bun000, with the same
//! normals (ours, k = 20) given to both.
//!
//! Held to: a clean mesh (no edge in more than two triangles, consistent orientation, no
//! degenerate triangle), no more holes (boundary loops) than PCL's mesh after closing
//! loops of at most 30 edges as the mesher does, at least 90% of PCL's triangle count
//! (about the same surface covered), and a Hausdorff distance to the points at most 10%
//! above PCL's mesh's. Live, `pcl_compute_hausdorff` is also the oracle of our Hausdorff
//! distance (to its 6 printed decimals).
//!
//! PCL's answers (triangles, holes, edges in more than two triangles, Hausdorff distance
//! by `pcl_compute_hausdorff`) are recorded in tests/data/pcl_reference/gp3.txt; re-record
//! with `cargo test --release --test mesh_pcl -- --ignored`.

#[path = "support/pcl_reference.rs"]
mod pcl_reference;

use livestock_perception::cloud::Cloud;
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::mesh::vtk::parse_vtk;
use livestock_perception::mesh::{fill_holes, greedy_projection, quality, GreedyParams, Mesh};
use livestock_perception::normals::{add_normal_fields, estimate_normals, NormalParams};
use pcl_reference::{Answer, Book, Fnv, Source};
use std::path::{Path, PathBuf};
use std::process::Command;

const TOOLS: &[&str] = &["pcl_gp3_surface", "pcl_compute_hausdorff"];

/// What PCL's mesh measures.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Gp3 {
    triangles: usize,
    holes: usize,
    non_manifold_edges: usize,
    hausdorff_m: f64,
}

impl Answer for Gp3 {
    fn encode(&self) -> String {
        format!(
            "triangles {} holes {} non_manifold_edges {} hausdorff {}",
            self.triangles, self.holes, self.non_manifold_edges, self.hausdorff_m
        )
    }

    fn decode(line: &str) -> Result<Self, String> {
        let w: Vec<&str> = line.split_whitespace().collect();
        let num = |i: usize, name: &str| -> Result<f64, String> {
            (w.get(i) == Some(&name))
                .then(|| w.get(i + 1).and_then(|v| v.parse().ok()))
                .flatten()
                .ok_or_else(|| format!("expected `{name} N` in `{line}`"))
        };
        Ok(Gp3 {
            triangles: num(0, "triangles")? as usize,
            holes: num(2, "holes")? as usize,
            non_manifold_edges: num(4, "non_manifold_edges")? as usize,
            hausdorff_m: num(6, "hausdorff")?,
        })
    }
}

fn data(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(rel)
}

fn tool(name: &str) -> PathBuf {
    pcl_reference::tool(name).unwrap_or_else(|| panic!("{name} is not on PATH"))
}

/// `pcl_compute_hausdorff a b`'s distance.
fn pcl_hausdorff(a: &Path, b: &Path) -> f64 {
    let o = Command::new(tool("pcl_compute_hausdorff"))
        .arg(a)
        .arg(b)
        .output()
        .expect("pcl_compute_hausdorff runs");
    let text = String::from_utf8_lossy(&o.stdout).to_string() + &String::from_utf8_lossy(&o.stderr);
    text.split("Hausdorff Distance: ")
        .nth(1)
        .and_then(|s| s.split_whitespace().next())
        .and_then(|s| {
            s.trim_end_matches(|c: char| !c.is_ascii_digit())
                .parse()
                .ok()
        })
        .unwrap_or_else(|| panic!("no distance in: {text}"))
}

/// PCL's mesh of the cloud with normals at `with_normals`, measured.
fn pcl_gp3(dir: &Path, with_normals: &Path, points_file: &Path) -> Gp3 {
    let out = dir.join("pcl.vtk");
    let o = Command::new(tool("pcl_gp3_surface"))
        .arg(with_normals)
        .arg(&out)
        .args(["-radius", "0.05", "-mu", "2.5"])
        .output()
        .expect("pcl_gp3_surface runs");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = std::fs::read_to_string(&out).expect("PCL wrote its mesh");
    let pm = parse_vtk(&text).expect("PCL's VTK parses");
    let used = Mesh::from_indexed(&pm.vertices, &pm.triangles);
    let q = quality::check(&used);
    let samples = dir.join("pcl_samples.pcd");
    write_cloud(&samples, &Cloud::new(quality::surface_samples(&used))).expect("writes");
    Gp3 {
        triangles: used.triangles.len(),
        holes: q.boundary_loops,
        non_manifold_edges: q.non_manifold_edges,
        hausdorff_m: pcl_hausdorff(&samples, points_file),
    }
}

fn case(book: &mut Book, name: &str, file: &str, viewpoint: [f32; 3]) {
    let cloud = read_cloud(&data(file)).expect("reads");
    let points: Vec<[f32; 3]> = cloud
        .points()
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .copied()
        .collect();
    let normals = estimate_normals(&points, &NormalParams { k: 20, radius: 0.0 }, viewpoint)
        .expect("normals");
    let nrm: Vec<[f32; 3]> = normals.iter().map(|n| n.normal).collect();
    let mut hash = Fnv::default();
    hash.points(&points).points(&nrm);
    let input = hash.get();

    let mut mesh = greedy_projection(&points, &nrm, &GreedyParams::default()).expect("meshes");
    fill_holes(&mut mesh, 30);
    let q = quality::check(&mesh);
    assert!(q.is_clean(), "{name}: {q:?}");
    let samples = quality::surface_samples(&mesh);
    let (a, b) = quality::hausdorff(&samples, &points);
    let ours = a.max(b);
    eprintln!(
        "{name}: ours {} triangles, {} holes, Hausdorff {ours:.4} m",
        mesh.triangles.len(),
        q.boundary_loops
    );

    let dir = tempfile::tempdir().expect("temp dir");
    let points_file = dir.path().join("points.pcd");
    let with_normals = dir.path().join("normals.pcd");
    let answers = book.answers(name, input, || {
        write_cloud(&points_file, &Cloud::new(points.clone())).expect("writes");
        let mut c = Cloud::new(points.clone());
        add_normal_fields(&mut c, &normals).expect("adds normals");
        write_cloud(&with_normals, &c).expect("writes");
        pcl_gp3(dir.path(), &with_normals, &points_file)
    });
    for (source, pcl) in &answers {
        eprintln!("{name}: {source}: {pcl:?}");
        assert!(
            q.boundary_loops <= pcl.holes,
            "{name}: {} holes, {source} {}",
            q.boundary_loops,
            pcl.holes
        );
        assert!(
            mesh.triangles.len() * 10 >= pcl.triangles * 9,
            "{name}: {} triangles, {source} {}",
            mesh.triangles.len(),
            pcl.triangles
        );
        assert!(
            ours <= pcl.hausdorff_m * 1.1,
            "{name}: Hausdorff {ours}, {source} {}",
            pcl.hausdorff_m
        );
    }
    if answers.iter().any(|(s, _)| *s == Source::Live) {
        // The oracle: pcl_compute_hausdorff on our mesh's samples.
        let s = dir.path().join("ours_samples.pcd");
        write_cloud(&s, &Cloud::new(samples)).expect("writes");
        let oracle = pcl_hausdorff(&s, &points_file);
        assert!(
            (oracle - ours).abs() <= 1.5e-6,
            "{name}: our Hausdorff {ours}, pcl_compute_hausdorff {oracle}"
        );
    }
}

fn cases(book: &mut Book) {
    case(
        book,
        "table_scene_lms400_downsampled",
        "pcl/table_scene_lms400_downsampled.pcd",
        [0.0; 3],
    );
    case(
        book,
        "bunny_bun000",
        "stanford_bunny/bun000.pcd",
        [0.0, 0.0, 1.0],
    );
}

#[test]
fn greedy_projection_matches_or_beats_pcl() {
    let mut book = Book::open("gp3", TOOLS);
    cases(&mut book);
    book.finish();
}

/// Re-records tests/data/pcl_reference/gp3.txt from PCL's tools (and checks ours against
/// them): `cargo test --release --test mesh_pcl -- --ignored`.
#[test]
#[ignore = "re-records tests/data/pcl_reference/gp3.txt from PCL's tools (needs pcl-tools)"]
fn record_pcl_answers() {
    let mut book = Book::record("gp3", TOOLS);
    cases(&mut book);
    book.finish();
}
