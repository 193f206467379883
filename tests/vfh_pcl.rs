//! Conformance of the VFH signature with PCL 1.13's command-line tools: our normals and
//! our VFH beside `pcl_normal_estimation` + `pcl_vfh_estimation` on the same cloud, the
//! histograms within 1 % of their L1 mass; and our VFH on PCL's own normals (read from
//! PCL's output, or from the cloud itself where it carries them) within 0.01 %.
//!
//! The clouds: PCL's bunny (`bunny.pcd`, normals estimated; `bun0.pcd`, which carries its
//! normals), and a simulated animal cluster (a cow in a cluttered barn, as the segmenter
//! gives it, 3 cm voxels), both seen from the origin (as the tools assume). The radii
//! leave every point at least three neighbours: PCL bins a point without a normal into
//! arbitrary bins, where ours leaves it out (see `classify::vfh`).
//!
//! PCL's signatures are recorded in `tests/data/pcl_reference/vfh.txt` and checked on
//! every run; where the tools are on PATH they also run live. Re-record with
//! `cargo test --release --test vfh_pcl -- --ignored`.

#[path = "support/pcl_reference.rs"]
mod pcl_reference;

use livestock_perception::camera::{Species, Trunk};
use livestock_perception::classify::scenes::{draw, simulate};
use livestock_perception::classify::{signature, vfh, Vfh, VfhParams, VFH_LEN};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::normals::normals_from_fields;
use pcl_reference::{Answer, Book};
use std::path::{Path, PathBuf};
use std::process::Command;

const TOOLS: &[&str] = &["pcl_normal_estimation", "pcl_vfh_estimation"];

/// PCL's signature, and the one on its own normals when there are normals to read.
struct Signature(Vec<f32>);

impl Answer for Signature {
    fn encode(&self) -> String {
        let v: Vec<String> = self.0.iter().map(|v| format!("{v}")).collect();
        format!("vfh {}", v.join(" "))
    }

    fn decode(line: &str) -> Result<Self, String> {
        let rest = line.strip_prefix("vfh ").ok_or("not `vfh v1 v2 ...`")?;
        let v: Vec<f32> = rest
            .split_whitespace()
            .map(|w| w.parse::<f32>().map_err(|e| format!("`{w}`: {e}")))
            .collect::<Result<_, _>>()?;
        if v.len() != VFH_LEN {
            return Err(format!("{} values, {VFH_LEN} expected", v.len()));
        }
        Ok(Signature(v))
    }
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/pcl")
        .join(name)
}

fn run(name: &str, args: &[&Path], flags: &[&str]) {
    let tool = pcl_reference::tool(name).unwrap_or_else(|| panic!("{name} is not on PATH"));
    let out = Command::new(tool)
        .args(args)
        .args(flags)
        .output()
        .unwrap_or_else(|e| panic!("{name} runs: {e}"));
    assert!(
        out.status.success(),
        "{name} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

/// PCL's VFH file (ascii, one point of 308 values).
fn read_vfh_pcd(path: &Path) -> Vec<f32> {
    let text = std::fs::read_to_string(path).expect("reads PCL's VFH");
    let data = text
        .lines()
        .skip_while(|l| !l.starts_with("DATA"))
        .nth(1)
        .expect("one data line");
    let v: Vec<f32> = data
        .split_whitespace()
        .map(|w| w.parse().expect("a number"))
        .collect();
    assert_eq!(v.len(), VFH_LEN);
    v
}

fn l1(a: &[f32], b: &[f32]) -> f64 {
    a.iter().zip(b).map(|(x, y)| f64::from((x - y).abs())).sum()
}

fn mass(a: &[f32]) -> f64 {
    a.iter().map(|v| f64::from(v.abs())).sum()
}

/// The normals of a cloud's normal fields as arrays.
fn normal_arrays(cloud: &Cloud) -> Vec<[f32; 3]> {
    normals_from_fields(cloud)
        .expect("normal fields")
        .iter()
        .map(|n| n.normal)
        .collect()
}

/// A simulated cow's cluster (the segmenter's ground frame), written as x y z.
fn simulated_cluster(dir: &Path) -> PathBuf {
    let d = draw(Species::Cattle, Trunk::Ellipsoids, 7, 3);
    let frame = simulate(&d).expect("simulates");
    let animal = frame
        .truth
        .iter()
        .find(|t| t.class == "animal")
        .expect("the animal is a cluster");
    let labels = frame.clusters.field("label").expect("label").to_u32_vec();
    let points: Vec<[f32; 3]> = frame
        .clusters
        .points()
        .iter()
        .zip(&labels)
        .filter(|(_, l)| **l == animal.label)
        .map(|(p, _)| *p)
        .collect();
    assert!(
        points.len() > 500,
        "a real cluster: {} points",
        points.len()
    );
    let path = dir.join("cow_cluster.pcd");
    write_cloud(&path, &Cloud::new(points)).expect("writes");
    path
}

/// One case: `input` (x y z, maybe normals), normals by PCL with `normal_flags` (none:
/// the cloud's own normals), ours with `radius` (m).
fn case(book: &mut Book, dir: &Path, name: &str, input: &Path, normals: Option<f64>) {
    let cloud = read_cloud(input).expect("reads");
    let hash = pcl_reference::cloud_hash(&cloud);
    let with_normals = dir.join(format!("{name}_normals.pcd"));
    let out = dir.join(format!("{name}_vfh.pcd"));
    let answers = book.answers(name, hash, || {
        match normals {
            Some(r) => run(
                "pcl_normal_estimation",
                &[input, &with_normals],
                &["-radius", &r.to_string()],
            ),
            None => {
                std::fs::copy(input, &with_normals).expect("copies");
            }
        }
        run("pcl_vfh_estimation", &[&with_normals, &out], &[]);
        Signature(read_vfh_pcd(&out))
    });
    let ours: Vfh = match normals {
        Some(r) => signature(cloud.points(), r, [0.0; 3]).expect("our VFH"),
        None => vfh(
            cloud.points(),
            &normal_arrays(&cloud),
            &VfhParams::default(),
        )
        .expect("VFH"),
    };
    for (source, theirs) in answers {
        let d = l1(&ours.0, &theirs.0);
        let m = mass(&theirs.0);
        eprintln!(
            "{name}: {} points, ours vs {source}: L1 difference {d:.3} of mass {m:.1} ({:.3} %)",
            cloud.len(),
            100.0 * d / m
        );
        assert!(m > 300.0, "{name}: PCL's VFH has its mass ({m})");
        let limit = if normals.is_some() { 0.01 } else { 1e-4 };
        assert!(
            d < limit * m,
            "{name}: our VFH is {:.3} % of its mass away from {source}'s (limit {} %)",
            100.0 * d / m,
            100.0 * limit
        );
        if source == pcl_reference::Source::Live && normals.is_some() {
            // Our VFH on PCL's own normals: the same histogram, to rounding.
            let pcl_normals = read_cloud(&with_normals).expect("reads PCL's normals");
            let n = normal_arrays(&pcl_normals);
            assert!(
                n.iter().all(|v| v.iter().all(|c| c.is_finite())),
                "{name}: PCL left points without a normal (its VFH would be undefined)"
            );
            let on_theirs = vfh(pcl_normals.points(), &n, &VfhParams::default()).expect("VFH");
            let d = l1(&on_theirs.0, &theirs.0);
            eprintln!("{name}: our VFH on PCL's normals: L1 difference {d:.2e}");
            assert!(d < 1e-4 * m, "{name}: on PCL's normals {d} away");
        }
    }
}

fn cases(book: &mut Book) {
    let dir = tempfile::tempdir().expect("temp dir");
    case(
        book,
        dir.path(),
        "bunny radius 0.03",
        &data("bunny.pcd"),
        Some(0.03),
    );
    case(
        book,
        dir.path(),
        "bun0 own normals",
        &data("bun0.pcd"),
        None,
    );
    let cow = simulated_cluster(dir.path());
    case(
        book,
        dir.path(),
        "simulated cow radius 0.075",
        &cow,
        Some(0.075),
    );
}

#[test]
fn vfh_matches_pcl_on_the_bunny_and_a_simulated_cow() {
    let mut book = Book::open("vfh", TOOLS);
    cases(&mut book);
    book.finish();
}

/// Re-records PCL's signatures: `cargo test --release --test vfh_pcl -- --ignored`.
#[test]
#[ignore = "re-records tests/data/pcl_reference/vfh.txt from PCL's tools (needs pcl-tools)"]
fn record_pcl_answers() {
    let mut book = Book::record("vfh", TOOLS);
    cases(&mut book);
    book.finish();
}
