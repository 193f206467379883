//! Conformance of the filters with PCL 1.13's command-line tools (Debian `pcl-tools`) on
//! the same files: the voxel grid gives the same number of points and the same centroids
//! within 1e-5 m; statistical and radius outlier removal keep exactly the same points;
//! the crop keeps the same set as PCL's pass-through (two passes for a box).
//!
//! The clouds: simulated barn frames (the `camera_driver` binary, 176 x 132 and 320 x 240,
//! NaN pixels included), a ground plane lying exactly at z = 0 (with -0.0 among its z) and
//! objects on it, and PCL's own test clouds from tests/data/pcl.
//!
//! PCL's answers are recorded in tests/data/pcl_reference/ (see `support/pcl_reference.rs`)
//! and checked on every run; where PCL's tools are on PATH they also run live. A recorded
//! voxel grid keeps its count and its centroids as a tolerance hash (one bit per
//! coordinate; the centroids themselves would take megabytes), which passes centroids within
//! 1e-5 m of PCL's and fails any 4e-5 m off; live, each centroid is held to 1e-5 m. Re-record
//! with
//! `cargo test --release --test filter_pcl --test segment_pcl -- --ignored`.

#[path = "support/pcl_reference.rs"]
mod pcl_reference;

use livestock_perception::cloud::Cloud;
use livestock_perception::filter::{
    crop, radius_outlier, statistical_outlier, voxel_grid, CropParams, RadiusParams,
    StatisticalParams, VoxelParams,
};
use livestock_perception::io::{read_cloud, write_cloud};
use pcl_reference::{
    base64, field, fields, hash_field, unbase64, Answer, Book, Fnv, Source, ToleranceHash,
};
use std::path::{Path, PathBuf};
use std::process::Command;

const CAMERA: &str = env!("CARGO_BIN_EXE_camera_driver");
const FILTER: &str = env!("CARGO_BIN_EXE_filter");

/// The path of a PCL tool, or a failure telling how to install it.
fn tool(name: &str) -> PathBuf {
    pcl_reference::tool(name).unwrap_or_else(|| {
        panic!(
            "{name} is not on PATH: install PCL's command-line tools with \
             `apt-get install -y --no-install-recommends pcl-tools`"
        )
    })
}

/// Runs a PCL tool `in out flags...` and returns the cloud it wrote.
fn pcl(name: &str, input: &Path, output: &Path, flags: &str) -> Cloud {
    let out = Command::new(tool(name))
        .arg(input)
        .arg(output)
        .args(flags.split_whitespace())
        .output()
        .unwrap_or_else(|e| panic!("{name} runs: {e}"));
    assert!(
        out.status.success() && output.is_file(),
        "{name} {flags} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    read_cloud(output).unwrap_or_else(|e| panic!("reading {name}'s output: {e}"))
}

/// The finite points of a cloud, as bit patterns (so that equal means bit-identical).
fn finite_bits(c: &Cloud) -> Vec<[u32; 3]> {
    c.points()
        .iter()
        .filter(|p| p.iter().all(|v| v.is_finite()))
        .map(|p| p.map(f32::to_bits))
        .collect()
}

/// A deterministic pseudo-random sequence in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A 2 m x 2 m ground plane at exactly z = 0 (some points at z = -0.0), a 40 cm box and a
/// sphere standing on it, and a few stray points above and below.
fn ground_plane_scene() -> Cloud {
    let mut r = Lcg(20240617);
    let mut pts = Vec::new();
    for i in 0..24000 {
        let z = if i % 7 == 0 { -0.0 } else { 0.0 };
        pts.push([r.next() * 2.0 - 1.0, r.next() * 2.0 - 1.0, z]);
    }
    for _ in 0..6000 {
        // The box's faces: x or y fixed at a face, z up to 0.4.
        let (u, v, face) = (r.next() * 0.4, r.next() * 0.4, (r.next() * 4.0) as u32);
        pts.push(match face {
            0 => [0.2, 0.2 + u, v],
            1 => [0.6, 0.2 + u, v],
            2 => [0.2 + u, 0.2, v],
            _ => [0.2 + u, 0.2 + v, 0.4],
        });
    }
    for _ in 0..6000 {
        let (a, b) = (r.next() * std::f32::consts::TAU, r.next() * 2.0 - 1.0);
        let s = (1.0 - b * b).sqrt();
        pts.push([
            -0.5 + 0.25 * s * a.cos(),
            -0.4 + 0.25 * s * a.sin(),
            0.25 + 0.25 * b,
        ]);
    }
    for _ in 0..150 {
        pts.push([
            r.next() * 2.0 - 1.0,
            r.next() * 2.0 - 1.0,
            r.next() * 1.5 - 0.3,
        ]);
    }
    Cloud::new(pts)
}

/// A simulated barn frame from the camera driver (organized, NaN where no return).
fn barn_frame(dir: &Path, width: u32, height: u32) -> PathBuf {
    let path = dir.join(format!("barn_{width}x{height}.pcd"));
    let out = Command::new(CAMERA)
        .arg("--output")
        .arg(&path)
        .args(["--ros-args", "-p", "frames:=1"])
        .args([
            "-p",
            &format!("width:={width}"),
            "-p",
            &format!("height:={height}"),
        ])
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("camera_driver runs");
    assert!(
        out.status.success(),
        "camera_driver failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    path
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/pcl")
        .join(name)
}

/// The clouds every filter is checked on, as PCD files in `dir`.
fn clouds(dir: &Path) -> Vec<(String, PathBuf)> {
    let ground = dir.join("ground_plane.pcd");
    write_cloud(&ground, &ground_plane_scene()).expect("writes");
    let small = barn_frame(dir, 176, 132);
    let frame = read_cloud(&small).expect("frame reads");
    assert!(frame.is_organized(), "the camera writes organized frames");
    assert!(
        frame.points().iter().any(|p| p[0].is_nan()),
        "the frame has NaN pixels (PCL then searches a kd-tree, as we do)"
    );
    vec![
        ("barn 176x132".into(), small),
        ("barn 320x240".into(), barn_frame(dir, 320, 240)),
        ("ground plane z=0".into(), ground),
        (
            "table_scene_lms400".into(),
            data("table_scene_lms400_downsampled.pcd"),
        ),
        ("milk_color".into(), data("milk_color.pcd")),
        ("bunny".into(), data("bunny.pcd")),
    ]
}

/// How far our centroids may be from PCL's, in metres.
const CENTROID_TOLERANCE_M: f64 = 1e-5;

/// PCL's voxel grid: how many voxels, and its centroids in PCL's order as a
/// [`ToleranceHash`] (recorded) or in full (live).
struct Voxels {
    count: usize,
    hash: ToleranceHash,
    centroids: Option<Vec<[f32; 3]>>,
}

fn coordinates(cloud: &Cloud) -> impl Iterator<Item = f32> + '_ {
    cloud.points().iter().flatten().copied()
}

impl Voxels {
    fn of(cloud: &Cloud) -> Voxels {
        Voxels {
            count: cloud.len(),
            hash: ToleranceHash::of(coordinates(cloud), CENTROID_TOLERANCE_M),
            centroids: Some(cloud.points().to_vec()),
        }
    }
}

impl Answer for Voxels {
    fn encode(&self) -> String {
        format!(
            "count {} cells {:016x} grids {}",
            self.count,
            self.hash.cells,
            base64(&self.hash.grids)
        )
    }

    fn decode(line: &str) -> Result<Voxels, String> {
        let f = fields(line)?;
        let grids = unbase64(f.get("grids").ok_or("no `grids`")?)?;
        Ok(Voxels {
            count: field(&f, "count")?,
            hash: ToleranceHash {
                cells: hash_field(&f, "cells")?,
                grids,
            },
            centroids: None,
        })
    }
}

/// Our voxel grid against PCL's: the same count, and the centroids within 1e-5 m of PCL's
/// (live: each one; recorded: the [`ToleranceHash`], which passes anything within 1e-5 m
/// and fails anything 4e-5 m off). Returns the largest difference when it is known.
fn check_voxels(what: &str, ours: &Cloud, source: Source, theirs: &Voxels) -> Option<f32> {
    assert_eq!(
        ours.len(),
        theirs.count,
        "{what}: voxel count, ours vs {source}"
    );
    assert!(
        theirs.hash.matches(coordinates(ours), CENTROID_TOLERANCE_M),
        "{what}: a centroid of ours is not within {CENTROID_TOLERANCE_M} m of {source}'s \
         (its cells differ); with pcl-tools installed the live check names the voxel"
    );
    let centroids = theirs.centroids.as_ref()?;
    // Both list the voxels in PCL's cell order.
    let mut worst = 0f32;
    for (i, (a, b)) in ours.points().iter().zip(centroids).enumerate() {
        let d = (0..3).map(|k| (a[k] - b[k]).abs()).fold(0.0, f32::max);
        assert!(
            f64::from(d) <= CENTROID_TOLERANCE_M,
            "{what}: voxel {i}: ours {a:?}, {source} {b:?}"
        );
        worst = worst.max(d);
    }
    Some(worst)
}

/// The points an outlier filter or crop kept: their number and a hash of their bit
/// patterns in order.
#[derive(Debug, PartialEq)]
struct Kept {
    count: usize,
    bits: u64,
}

impl Kept {
    fn of(cloud: &Cloud) -> Kept {
        let bits = finite_bits(cloud);
        let mut h = Fnv::default();
        for p in &bits {
            for &v in p {
                h.u32(v);
            }
        }
        Kept {
            count: bits.len(),
            bits: h.get(),
        }
    }
}

impl Answer for Kept {
    fn encode(&self) -> String {
        format!("count {} bits {:016x}", self.count, self.bits)
    }

    fn decode(line: &str) -> Result<Kept, String> {
        let f = fields(line)?;
        Ok(Kept {
            count: field(&f, "count")?,
            bits: hash_field(&f, "bits")?,
        })
    }
}

/// Our kept points against PCL's: the same number, bit-identical and in the same order.
fn check_kept(what: &str, ours: &Cloud, source: Source, theirs: &Kept) {
    let ours = Kept::of(ours);
    assert_eq!(
        ours.count, theirs.count,
        "{what}: points kept, ours vs {source}"
    );
    assert!(
        ours.bits == theirs.bits,
        "{what}: the same points as {source}, bit for bit and in the same order"
    );
}

const VOXEL_TOOLS: &[&str] = &["pcl_voxel_grid"];
const OUTLIER_TOOLS: &[&str] = &["pcl_outlier_removal"];
const CROP_TOOLS: &[&str] = &["pcl_passthrough_filter"];

fn voxel_grid_cases(book: &mut Book) {
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, input) in clouds(dir.path()) {
        let cloud = read_cloud(&input).expect("reads");
        let input_hash = pcl_reference::cloud_hash(&cloud);
        for leaf in [0.03, 0.01, 0.05] {
            let what = format!("{name}, leaf {leaf}");
            let answers = book.answers(&what, input_hash, || {
                Voxels::of(&pcl(
                    "pcl_voxel_grid",
                    &input,
                    &dir.path().join("vg.pcd"),
                    &format!("-leaf {leaf},{leaf},{leaf}"),
                ))
            });
            let ours = voxel_grid(
                &cloud,
                &VoxelParams {
                    leaf_size_m: leaf,
                    min_points_per_voxel: 0,
                },
            )
            .expect("voxel grid");
            for (source, theirs) in answers {
                let worst = check_voxels(&what, &ours, source, &theirs);
                eprintln!(
                    "voxel_grid {what}: {} points -> ours {}, {source} {}; {}",
                    cloud.len(),
                    ours.len(),
                    theirs.count,
                    match worst {
                        Some(d) => format!("largest centroid difference {d:.1e} m"),
                        None => "centroids within tolerance".into(),
                    }
                );
            }
        }
    }
}

fn statistical_outlier_cases(book: &mut Book) {
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, input) in clouds(dir.path()) {
        let cloud = read_cloud(&input).expect("reads");
        let input_hash = pcl_reference::cloud_hash(&cloud);
        for (k, mul) in [(60, 1.0), (10, 0.5), (30, 2.0)] {
            let what = format!("{name}, k {k}, mul {mul}");
            let answers = book.answers(&what, input_hash, || {
                Kept::of(&pcl(
                    "pcl_outlier_removal",
                    &input,
                    &dir.path().join("sor.pcd"),
                    &format!("-method statistical -mean_k {k} -std_dev_mul {mul}"),
                ))
            });
            let ours = statistical_outlier(
                &cloud.select(&cloud.finite_indices()),
                &StatisticalParams {
                    mean_k: k,
                    stddev_mul: mul,
                },
            );
            assert!(
                ours.len() < cloud.finite_indices().len(),
                "{what}: something is removed"
            );
            for (source, theirs) in answers {
                check_kept(&what, &ours, source, &theirs);
                eprintln!(
                    "statistical_outlier {what}: {} finite -> ours {}, {source} {} (identical)",
                    cloud.finite_indices().len(),
                    ours.len(),
                    theirs.count
                );
            }
        }
    }
}

fn radius_outlier_cases(book: &mut Book) {
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, input) in clouds(dir.path()) {
        let cloud = read_cloud(&input).expect("reads");
        let input_hash = pcl_reference::cloud_hash(&cloud);
        for (radius, min) in [(0.05, 10), (0.02, 3), (0.03, 1)] {
            let what = format!("{name}, r {radius}, min {min}");
            let answers = book.answers(&what, input_hash, || {
                Kept::of(&pcl(
                    "pcl_outlier_removal",
                    &input,
                    &dir.path().join("ror.pcd"),
                    &format!("-method radius -radius {radius} -min_pts {min}"),
                ))
            });
            let ours = radius_outlier(
                &cloud.select(&cloud.finite_indices()),
                &RadiusParams {
                    radius_m: radius,
                    min_neighbors: min,
                },
            );
            for (source, theirs) in answers {
                check_kept(&what, &ours, source, &theirs);
                eprintln!(
                    "radius_outlier {what}: {} finite -> ours {}, {source} {} (identical)",
                    cloud.finite_indices().len(),
                    ours.len(),
                    theirs.count
                );
            }
        }
    }
}

fn crop_cases(book: &mut Book) {
    let dir = tempfile::tempdir().expect("temp dir");
    for (name, input) in clouds(dir.path()) {
        let cloud = read_cloud(&input).expect("reads");
        let input_hash = pcl_reference::cloud_hash(&cloud);
        let finite: Vec<[f32; 3]> = cloud
            .points()
            .iter()
            .copied()
            .filter(|p| p.iter().all(|v| v.is_finite()))
            .collect();
        // The cattle paper's box, a box through the middle of this cloud, and for the
        // ground plane limits exactly at z = 0 (inclusive: the plane stays, or only it).
        let mid = |a: usize, q: f32| {
            let mut v: Vec<f32> = finite.iter().map(|p| p[a]).collect();
            v.sort_by(f32::total_cmp);
            v[((v.len() - 1) as f32 * q) as usize]
        };
        let mut boxes = vec![
            ([-1.25, 1.5], [1.0, 3.0]),
            ([mid(0, 0.2), mid(2, 0.3)], [mid(0, 0.7), mid(2, 0.9)]),
        ];
        if name.starts_with("ground") {
            boxes.push(([-0.5, 0.0], [0.5, 0.3]));
            boxes.push(([-1.0, -1.0], [1.0, 0.0]));
        }
        for ([x0, z0], [x1, z1]) in boxes {
            let what = format!("{name}: x {x0}..{x1}, z {z0}..{z1}");
            let answers = book.answers(&what, input_hash, || {
                let first = pcl(
                    "pcl_passthrough_filter",
                    &input,
                    &dir.path().join("px.pcd"),
                    &format!("-field x -min {x0} -max {x1} -keep 0"),
                );
                assert_eq!(first.len(), finite_bits(&first).len());
                Kept::of(&pcl(
                    "pcl_passthrough_filter",
                    &dir.path().join("px.pcd"),
                    &dir.path().join("pz.pcd"),
                    &format!("-field z -min {z0} -max {z1} -keep 0"),
                ))
            });
            let p = CropParams {
                min: [x0, f32::NEG_INFINITY, z0],
                max: [x1, f32::INFINITY, z1],
                ..CropParams::default()
            };
            let ours = crop(&cloud, &p).expect("crops");
            for (source, theirs) in answers {
                check_kept(&what, &ours, source, &theirs);
                eprintln!(
                    "crop {what}: ours {}, {source} {} (identical)",
                    finite_bits(&ours).len(),
                    theirs.count
                );
            }
        }
    }
}

/// The node binary offline, as the issue gives it: `filter --input IN.pcd --output OUT.pcd
/// --ros-args -p chain:="[voxel_grid]" -p voxel_grid.leaf_size:=0.03`, against PCL.
fn filter_binary_cases(book: &mut Book) {
    let dir = tempfile::tempdir().expect("temp dir");
    let input = barn_frame(dir.path(), 176, 132);
    let output = dir.path().join("ours.pcd");
    let out = Command::new(FILTER)
        .arg("--input")
        .arg(&input)
        .arg("--output")
        .arg(&output)
        .args([
            "--ros-args",
            "-p",
            "chain:=[voxel_grid]",
            "-p",
            "voxel_grid.leaf_size:=0.03",
        ])
        .env_remove("ROS_DOMAIN_ID")
        .output()
        .expect("filter runs");
    assert!(
        out.status.success(),
        "filter failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let ours = read_cloud(&output).expect("reads");
    let input_hash = pcl_reference::cloud_hash(&read_cloud(&input).expect("reads"));
    let what = "filter binary, barn 176x132, leaf 0.03";
    let answers = book.answers(what, input_hash, || {
        Voxels::of(&pcl(
            "pcl_voxel_grid",
            &input,
            &dir.path().join("pcl.pcd"),
            "-leaf 0.03,0.03,0.03",
        ))
    });
    for (source, theirs) in answers {
        check_voxels(what, &ours, source, &theirs);
    }
}

/// The checks, by the name of their file in tests/data/pcl_reference/, and the PCL tools
/// each runs.
type Cases = fn(&mut Book);
const CASES: &[(&str, &[&str], Cases)] = &[
    ("voxel_grid", VOXEL_TOOLS, voxel_grid_cases),
    (
        "statistical_outlier",
        OUTLIER_TOOLS,
        statistical_outlier_cases,
    ),
    ("radius_outlier", OUTLIER_TOOLS, radius_outlier_cases),
    ("crop", CROP_TOOLS, crop_cases),
    ("filter_binary", VOXEL_TOOLS, filter_binary_cases),
];

fn check(name: &str) {
    let (_, tools, cases) = CASES.iter().find(|c| c.0 == name).expect("a known check");
    let mut book = Book::open(name, tools);
    cases(&mut book);
    book.finish();
}

#[test]
fn voxel_grid_matches_pcl_counts_and_centroids() {
    check("voxel_grid");
}

#[test]
fn statistical_outlier_removal_keeps_pcls_points() {
    check("statistical_outlier");
}

#[test]
fn radius_outlier_removal_keeps_pcls_points() {
    check("radius_outlier");
}

#[test]
fn crop_keeps_the_set_pcls_pass_through_keeps() {
    check("crop");
}

#[test]
fn filter_binary_voxel_grid_matches_pcl() {
    check("filter_binary");
}

/// Re-records PCL's answers for this file's tests from the live tools (and checks ours
/// against them): `cargo test --release --test filter_pcl --test segment_pcl -- --ignored`.
#[test]
#[ignore = "re-records tests/data/pcl_reference/ from PCL's tools (needs pcl-tools)"]
fn record_pcl_answers() {
    for (name, tools, cases) in CASES {
        let mut book = Book::record(name, tools);
        cases(&mut book);
        book.finish();
    }
}
