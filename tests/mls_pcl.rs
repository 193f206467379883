//! Conformance of the moving least squares smoothing (src/register/mls.rs) with PCL
//! 1.13's `pcl_mls_smoothing` (no upsampling, `SIMPLE` projection) on the same files:
//! the same points kept, in the same order, each within 1e-5 m of PCL's; live, also the
//! normals (up to sign, within 0.05 degree) and curvatures.
//!
//! The clouds: PCL's bun0 and milk (tests/data/pcl) and a noisy synthetic surface (a
//! ridge with a sphere cap, deterministic by seed). PCL's answers are recorded in
//! tests/data/pcl_reference/mls.txt (points as a tolerance hash, see
//! `support/pcl_reference.rs`) and checked on every run; where `pcl_mls_smoothing` is on
//! PATH it also runs live. Re-record with `cargo test --release --test mls_pcl -- --ignored`.

#[path = "support/pcl_reference.rs"]
mod pcl_reference;

use livestock_perception::cloud::Cloud;
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::register::{moving_least_squares, MlsParams, Smoothed};
use pcl_reference::{
    base64, cloud_hash, field, fields, hash_field, unbase64, Answer, Book, Source, ToleranceHash,
};
use std::path::{Path, PathBuf};
use std::process::Command;

const TOOL: &str = "pcl_mls_smoothing";
const TOLERANCE_M: f64 = 1e-5;

/// PCL's output: how many points, their coordinates as a tolerance hash and, live, the
/// points, normals and curvatures themselves.
struct Mls {
    count: usize,
    hash: ToleranceHash,
    live: Option<Cloud>,
}

impl Answer for Mls {
    fn encode(&self) -> String {
        format!(
            "count {} cells {:016x} grids {}",
            self.count,
            self.hash.cells,
            base64(&self.hash.grids)
        )
    }

    fn decode(line: &str) -> Result<Mls, String> {
        let f = fields(line)?;
        Ok(Mls {
            count: field(&f, "count")?,
            hash: ToleranceHash {
                cells: hash_field(&f, "cells")?,
                grids: unbase64(f.get("grids").ok_or("no `grids`")?)?,
            },
            live: None,
        })
    }
}

fn run_pcl(input: &Path, radius: f64, order: usize, scratch: &Path) -> Mls {
    let tool = pcl_reference::tool(TOOL).expect("pcl_mls_smoothing on PATH");
    let output = scratch.join("mls_out.pcd");
    let out = Command::new(tool)
        .arg(input)
        .arg(&output)
        .args([
            "-radius",
            &radius.to_string(),
            "-polynomial_order",
            &order.to_string(),
        ])
        .output()
        .expect("pcl_mls_smoothing runs");
    assert!(
        out.status.success(),
        "{TOOL} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let cloud = read_cloud(&output).expect("reads PCL's output");
    Mls {
        count: cloud.len(),
        hash: ToleranceHash::of(cloud.points().iter().flatten().copied(), TOLERANCE_M),
        live: Some(cloud),
    }
}

fn check(what: &str, ours: &Smoothed, source: Source, theirs: &Mls) {
    assert_eq!(
        ours.points.len(),
        theirs.count,
        "{what}: points kept, ours vs {source}"
    );
    assert!(
        theirs
            .hash
            .matches(ours.points.iter().flatten().copied(), TOLERANCE_M),
        "{what}: a point of ours is not within {TOLERANCE_M} m of {source}'s"
    );
    let Some(cloud) = &theirs.live else {
        return;
    };
    let normal = |name: &str| cloud.field(name).expect("PCL writes normals").to_f32_vec();
    let (nx, ny, nz) = (normal("normal_x"), normal("normal_y"), normal("normal_z"));
    let curvature = normal("curvature");
    for (i, (a, b)) in ours.points.iter().zip(cloud.points()).enumerate() {
        let d = (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max);
        assert!(
            f64::from(d) <= TOLERANCE_M,
            "{what}: point {i}: ours {a:?}, {source} {b:?}"
        );
        let n = ours.normals[i].normal;
        let dot = (n[0] * nx[i] + n[1] * ny[i] + n[2] * nz[i]).abs();
        assert!(
            dot > 0.05f32.to_radians().cos(),
            "{what}: normal {i}: ours {n:?}, {source} {:?}",
            [nx[i], ny[i], nz[i]]
        );
        assert!(
            (ours.normals[i].curvature - curvature[i]).abs() < 1e-4,
            "{what}: curvature {i}"
        );
    }
}

/// A 60 cm x 60 cm ridge `z = 0.1 sin(5x)` with a sphere cap on it, 3 mm noise.
fn noisy_surface() -> Cloud {
    let mut state = 7u64;
    let mut next = || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let mut pts = Vec::new();
    for _ in 0..6000 {
        let (x, y) = (next() * 0.6 - 0.3, next() * 0.6 - 0.3);
        let mut z = 0.1 * (5.0 * x).sin();
        let r2 = x * x + y * y;
        if r2 < 0.01 {
            z += (0.04 - r2).sqrt() - 0.17;
            z = z.max(0.1 * (5.0 * x).sin());
        }
        pts.push([x, y, z + (next() - 0.5) * 0.006]);
    }
    Cloud::new(pts)
}

fn cases(scratch: &Path) -> Vec<(String, PathBuf, f64, usize)> {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/pcl");
    let surface = scratch.join("noisy_surface.pcd");
    write_cloud(&surface, &noisy_surface()).expect("writes");
    vec![
        ("bun0 r 0.02 order 2".into(), data.join("bun0.pcd"), 0.02, 2),
        ("bun0 r 0.02 order 1".into(), data.join("bun0.pcd"), 0.02, 1),
        ("milk r 0.01 order 2".into(), data.join("milk.pcd"), 0.01, 2),
        ("noisy surface r 0.03 order 2".into(), surface, 0.03, 2),
    ]
}

fn run(mut book: Book) {
    let scratch = tempfile::tempdir().expect("tempdir");
    for (what, file, radius, order) in cases(scratch.path()) {
        let cloud = read_cloud(&file).expect("reads");
        let finite = cloud.select(&cloud.finite_indices());
        let ours = moving_least_squares(
            finite.points(),
            &MlsParams {
                search_radius_m: radius,
                polynomial_order: order,
            },
        )
        .expect("smooths");
        for (source, theirs) in book.answers(&what, cloud_hash(&cloud), || {
            run_pcl(&file, radius, order, scratch.path())
        }) {
            check(&what, &ours, source, &theirs);
        }
    }
    book.finish();
}

#[test]
fn mls_matches_pcl_mls_smoothing() {
    run(Book::open("mls", &[TOOL]));
}

#[test]
#[ignore]
fn record_pcl_answers() {
    run(Book::record("mls", &[TOOL]));
}
