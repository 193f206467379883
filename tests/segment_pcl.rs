//! Conformance of the segment stage with PCL 1.13's command-line tools on the same input
//! clouds: `pcl_sac_segmentation_plane -thresh 0.02 -max_it 1000` (inlier count within 1%,
//! normal within 0.5 degree) and `pcl_cluster_extraction -tolerance 0.05 -min 50 -max
//! 1000000` (the same partition of the points into clusters).
//!
//! The clouds: PCL's own test clouds (`sac_plane_test.pcd`, the segmentation tutorial's
//! `table_scene_lms400_downsampled.pcd`) and simulated barn frames (the camera simulator,
//! several seeds and animal positions, NaN pixels dropped; one 640 x 480 frame voxelized
//! at 3 cm). The clusters are compared on what the node clusters: the points off its
//! ground plane.
//!
//! PCL's answers are recorded in tests/data/pcl_reference/ (see `support/pcl_reference.rs`;
//! a plane as PCL's inlier count and coefficients, clusters as their sizes and a hash of
//! each one's sorted point indices) and checked on every run; where PCL's tools are on
//! PATH they also run live. Re-record with
//! `cargo test --release --test filter_pcl --test segment_pcl -- --ignored`.

#[path = "support/pcl_reference.rs"]
mod pcl_reference;

use livestock_perception::camera::{CameraModel, SimConfig, Simulator, Species};
use livestock_perception::cloud::Cloud;
use livestock_perception::filter::{voxel_grid, VoxelParams};
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::segment::{
    euclidean_clusters, fit_plane, least_squares_plane, segment, ClusterParams, PlaneFit,
    RansacParams, SegmentParams,
};
use pcl_reference::{cloud_hash, field, fields, indices_hash, Answer, Book, Source};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::process::Command;

fn require(tool: &str) {
    assert!(
        pcl_reference::tool(tool).is_some(),
        "{tool} not found: install PCL's tools (apt-get install -y --no-install-recommends pcl-tools) to run the conformance tests live"
    );
}

fn strip_ansi(s: &str) -> String {
    let mut out = String::new();
    let mut chars = s.chars();
    while let Some(c) = chars.next() {
        if c == '\u{1b}' {
            for d in chars.by_ref() {
                if d.is_ascii_alphabetic() {
                    break;
                }
            }
        } else {
            out.push(c);
        }
    }
    out
}

fn run(tool: &str, args: &[&str]) -> String {
    require(tool);
    let out = Command::new(tool)
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("running {tool}: {e}"));
    let text = strip_ansi(&format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    ));
    assert!(out.status.success(), "{tool} failed: {text}");
    text
}

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data/pcl")
        .join(name)
}

fn dense(cloud: &Cloud) -> Cloud {
    let mut c = cloud.select(&cloud.finite_indices());
    // xyz only: PCL's tools read the same points whatever the other fields.
    let names: Vec<String> = c.fields().iter().map(|f| f.name().to_string()).collect();
    for n in names {
        c.remove_field(&n);
    }
    c
}

/// A simulated barn frame, NaN pixels dropped.
fn barn(seed: u64, animal_x: f64, size: (u32, u32)) -> Cloud {
    let mut config = SimConfig::new(Species::Cattle);
    config.seed = seed;
    config.placement.x = animal_x;
    config.camera = CameraModel::new(size.0, size.1, 60.0, 45.0).expect("camera");
    let frame = Simulator::new(config).frame(0).into_cloud().expect("frame");
    dense(&frame)
}

struct PclPlane {
    inliers: usize,
    coefficients: [f64; 4],
    /// Angle between PCL's plane and the least-squares plane of PCL's own inliers: about
    /// zero when PCL's refit settled, larger when PCL kept its RANSAC model.
    refit_gap_deg: f64,
}

impl Answer for PclPlane {
    fn encode(&self) -> String {
        let [a, b, c, d] = self.coefficients;
        format!(
            "inliers {} a {a} b {b} c {c} d {d} refit_gap_deg {}",
            self.inliers, self.refit_gap_deg
        )
    }

    fn decode(line: &str) -> Result<PclPlane, String> {
        let f = fields(line)?;
        Ok(PclPlane {
            inliers: field(&f, "inliers")?,
            coefficients: [
                field(&f, "a")?,
                field(&f, "b")?,
                field(&f, "c")?,
                field(&f, "d")?,
            ],
            refit_gap_deg: field(&f, "refit_gap_deg")?,
        })
    }
}

fn pcl_plane(input: &Path, dir: &Path) -> PclPlane {
    let out = dir.join("plane_out.pcd");
    let text = run(
        "pcl_sac_segmentation_plane",
        &[
            &input.display().to_string(),
            &out.display().to_string(),
            "-thresh",
            "0.02",
            "-max_it",
            "1000",
        ],
    );
    let inliers = text
        .split("plane has : ")
        .nth(1)
        .and_then(|r| r.split_whitespace().next())
        .and_then(|w| w.parse::<usize>().ok())
        .unwrap_or_else(|| panic!("no inlier count in: {text}"));
    let coefficients: Vec<f64> = text
        .split("Model coefficients: [")
        .nth(1)
        .and_then(|r| r.split(']').next())
        .map(|r| {
            r.split_whitespace()
                .filter_map(|w| w.parse().ok())
                .collect()
        })
        .unwrap_or_default();
    assert_eq!(coefficients.len(), 4, "no coefficients in: {text}");
    // The output file holds exactly the inliers.
    let inlier_cloud = read_cloud(&out).expect("pcl output");
    assert_eq!(inlier_cloud.len(), inliers);
    let coefficients = [
        coefficients[0],
        coefficients[1],
        coefficients[2],
        coefficients[3],
    ];
    let all: Vec<usize> = (0..inliers).collect();
    let ls = least_squares_plane(inlier_cloud.points(), &all).expect("a plane");
    PclPlane {
        inliers,
        coefficients,
        refit_gap_deg: angle_deg(ls, coefficients),
    }
}

fn angle_deg(a: [f64; 4], b: [f64; 4]) -> f64 {
    let na = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    let nb = (b[0] * b[0] + b[1] * b[1] + b[2] * b[2]).sqrt();
    let c = ((a[0] * b[0] + a[1] * b[1] + a[2] * b[2]) / (na * nb)).abs();
    c.clamp(0.0, 1.0).acos().to_degrees()
}

fn check_plane(book: &mut Book, name: &str, cloud: &Cloud) {
    let answers = book.answers(name, cloud_hash(cloud), || {
        let dir = tempfile::tempdir().expect("tempdir");
        let input = dir.path().join("in.pcd");
        write_cloud(&input, cloud).expect("write");
        pcl_plane(&input, dir.path())
    });
    let ours = fit_plane(cloud.points(), &RansacParams::default()).expect("a plane");
    for (source, pcl) in answers {
        compare_plane(name, cloud, &ours, source, &pcl);
    }
}

fn compare_plane(name: &str, cloud: &Cloud, ours: &PlaneFit, source: Source, pcl: &PclPlane) {
    let diff = ours.inliers.len().abs_diff(pcl.inliers) as f64 / pcl.inliers as f64;
    let angle = angle_deg(ours.coefficients, pcl.coefficients);
    eprintln!(
        "{name}: {} points, inliers ours {} {source} {} ({:.3}%), normal angle {:.4} deg, refit ours {:?}, PCL's plane vs least squares of its inliers {:.4} deg",
        cloud.len(),
        ours.inliers.len(),
        pcl.inliers,
        diff * 100.0,
        angle,
        ours.refit,
        pcl.refit_gap_deg
    );
    if pcl.refit_gap_deg > 0.05 {
        // PCL's refineModel oscillated or did not settle and PCL kept its 3-point RANSAC
        // model; ours kept the refit. Ours must then be the better plane: at least as
        // many inliers, and the least-squares plane of them.
        assert!(
            ours.inliers.len() >= pcl.inliers,
            "{name}: {source} kept an unrefined plane, and ours has fewer inliers ({} < {})",
            ours.inliers.len(),
            pcl.inliers
        );
        let ls = least_squares_plane(cloud.points(), &ours.inliers).expect("a plane");
        assert!(
            angle_deg(ls, ours.coefficients) < 0.05,
            "{name}: ours is not refit"
        );
        return;
    }
    assert!(
        diff <= 0.01,
        "{name}: inliers differ from {source}'s by {:.2}%",
        diff * 100.0
    );
    assert!(
        angle <= 0.5,
        "{name}: normals {angle} degrees apart (ours vs {source})"
    );
}

/// PCL's clusters: each one's size and the hash of its sorted point indices, in PCL's
/// order (largest first).
struct PclClusters(Vec<(usize, u64)>);

impl PclClusters {
    fn of(clusters: &[Vec<usize>]) -> PclClusters {
        PclClusters(clusters.iter().map(|c| cluster_id(c)).collect())
    }
}

/// A cluster's size and the hash of its sorted indices.
fn cluster_id(cluster: &[usize]) -> (usize, u64) {
    let mut sorted = cluster.to_vec();
    sorted.sort_unstable();
    (sorted.len(), indices_hash(&sorted))
}

impl Answer for PclClusters {
    fn encode(&self) -> String {
        let list: Vec<String> = self
            .0
            .iter()
            .map(|(n, h)| format!("{n}:{h:016x}"))
            .collect();
        format!("count {} clusters {}", self.0.len(), list.join(","))
    }

    fn decode(line: &str) -> Result<PclClusters, String> {
        let f = fields(line)?;
        let count: usize = field(&f, "count")?;
        let list = f.get("clusters").copied().unwrap_or_default();
        let clusters = list
            .split(',')
            .filter(|c| !c.is_empty())
            .map(|c| {
                let (n, h) = c.split_once(':').ok_or(format!("bad cluster `{c}`"))?;
                let n = n.parse().map_err(|_| format!("bad cluster size `{n}`"))?;
                let h = u64::from_str_radix(h, 16).map_err(|_| format!("bad hash `{h}`"))?;
                Ok((n, h))
            })
            .collect::<Result<Vec<_>, String>>()?;
        if clusters.len() != count {
            return Err(format!(
                "{count} clusters announced, {} listed",
                clusters.len()
            ));
        }
        Ok(PclClusters(clusters))
    }
}

/// PCL's clusters of `cloud`, each as indices into `cloud` (matched by coordinates: the
/// tool writes ASCII with 8 digits).
fn pcl_clusters(cloud: &Cloud) -> Vec<Vec<usize>> {
    let dir = tempfile::tempdir().expect("tempdir");
    let input = dir.path().join("in.pcd");
    write_cloud(&input, cloud).expect("write");
    let out = dir.path().join("cl.pcd");
    let text = run(
        "pcl_cluster_extraction",
        &[
            &input.display().to_string(),
            &out.display().to_string(),
            "-tolerance",
            "0.05",
            "-min",
            "50",
            "-max",
            "1000000",
        ],
    );
    let n: usize = text
        .split(" clusters]")
        .next()
        .and_then(|l| l.rsplit(": ").next())
        .and_then(|w| w.trim().parse().ok())
        .unwrap_or_else(|| panic!("no cluster count in: {text}"));
    // Our points on a 0.1 mm grid.
    let q = |v: f32| (f64::from(v) * 1e4).round() as i64;
    let mut grid: HashMap<[i64; 3], Vec<usize>> = HashMap::new();
    for (i, p) in cloud.points().iter().enumerate() {
        grid.entry(p.map(q)).or_default().push(i);
    }
    let nearest = |p: [f32; 3]| -> usize {
        let c = p.map(q);
        let mut best = (f32::MAX, usize::MAX);
        for dx in -1..=1 {
            for dy in -1..=1 {
                for dz in -1..=1 {
                    if let Some(v) = grid.get(&[c[0] + dx, c[1] + dy, c[2] + dz]) {
                        for &i in v {
                            let o = cloud.points()[i];
                            let d = (o[0] - p[0]).powi(2)
                                + (o[1] - p[1]).powi(2)
                                + (o[2] - p[2]).powi(2);
                            if d < best.0 {
                                best = (d, i);
                            }
                        }
                    }
                }
            }
        }
        assert!(best.0 < 1e-10, "PCL point {p:?} is not one of the input's");
        best.1
    };
    (0..n)
        .map(|i| {
            let f = dir.path().join(format!("cl{i}.pcd"));
            let c = read_cloud(&f).unwrap_or_else(|e| panic!("{}: {e}", f.display()));
            c.points().iter().map(|&p| nearest(p)).collect()
        })
        .collect()
}

fn check_clusters(book: &mut Book, name: &str, cloud: &Cloud) {
    let answers = book.answers(name, cloud_hash(cloud), || {
        PclClusters::of(&pcl_clusters(cloud))
    });
    let ours = euclidean_clusters(cloud.points(), &ClusterParams::default())
        .expect("clusters")
        .clusters;
    let ours: Vec<(usize, u64)> = ours.iter().map(|c| cluster_id(c)).collect();
    let sizes = |c: &[(usize, u64)]| c.iter().map(|c| c.0).collect::<Vec<_>>();
    for (source, pcl) in answers {
        eprintln!(
            "{name}: {} points, clusters ours {:?} {source} {:?}",
            cloud.len(),
            sizes(&ours),
            sizes(&pcl.0)
        );
        assert_eq!(
            sizes(&ours),
            sizes(&pcl.0),
            "{name}: cluster sizes, ours vs {source}"
        );
        // The same partition: each of PCL's clusters is exactly one of ours, once.
        let mut used = vec![false; ours.len()];
        for (k, c) in pcl.0.iter().enumerate() {
            let l = ours
                .iter()
                .enumerate()
                .position(|(l, o)| o == c && !used[l])
                .unwrap_or_else(|| {
                    panic!(
                        "{name}: {source}'s cluster {k} ({} points) is not one of ours (the same points)",
                        c.0
                    )
                });
            used[l] = true;
        }
    }
}

/// The points the node clusters: those off its ground plane.
fn off_ground(cloud: &Cloud) -> Cloud {
    let seg = segment(cloud, &SegmentParams::default()).expect("segments");
    let mut on = vec![false; cloud.len()];
    for &i in &seg.ground_inliers {
        on[i] = true;
    }
    let rest: Vec<usize> = (0..cloud.len()).filter(|&i| !on[i]).collect();
    cloud.select(&rest)
}

fn voxelized_frame() -> Cloud {
    let frame = barn(11, 0.0, (640, 480));
    dense(
        &voxel_grid(
            &frame,
            &VoxelParams {
                leaf_size_m: 0.03,
                min_points_per_voxel: 0,
            },
        )
        .expect("voxels"),
    )
}

fn plane_pcl_clouds(book: &mut Book) {
    for name in ["sac_plane_test.pcd", "table_scene_lms400_downsampled.pcd"] {
        let cloud = dense(&read_cloud(&data(name)).expect("read"));
        check_plane(book, name, &cloud);
    }
}

fn plane_barn_frames(book: &mut Book) {
    for (seed, x) in [(1, 0.0), (2, 0.4), (3, -0.5)] {
        check_plane(
            book,
            &format!("barn seed {seed}"),
            &barn(seed, x, (176, 132)),
        );
    }
    check_plane(book, "barn 640x480 voxelized", &voxelized_frame());
    check_plane(book, "barn 640x480", &barn(12, 0.2, (640, 480)));
}

fn clusters_pcl_cloud(book: &mut Book) {
    let cloud = dense(&read_cloud(&data("table_scene_lms400_downsampled.pcd")).expect("read"));
    check_clusters(book, "table_scene", &cloud);
}

fn clusters_barn_frames(book: &mut Book) {
    for (seed, x) in [(1, 0.0), (2, 0.4), (3, -0.5)] {
        let frame = barn(seed, x, (176, 132));
        check_clusters(book, &format!("barn seed {seed}, whole frame"), &frame);
        check_clusters(
            book,
            &format!("barn seed {seed}, off the ground"),
            &off_ground(&frame),
        );
    }
    check_clusters(
        book,
        "barn 640x480 voxelized, off the ground",
        &off_ground(&voxelized_frame()),
    );
}

const PLANE_TOOLS: &[&str] = &["pcl_sac_segmentation_plane"];
const CLUSTER_TOOLS: &[&str] = &["pcl_cluster_extraction"];

/// The checks, by the name of their file in tests/data/pcl_reference/, and the PCL tools
/// each runs.
type Cases = fn(&mut Book);
const CASES: &[(&str, &[&str], Cases)] = &[
    ("plane_pcl_clouds", PLANE_TOOLS, plane_pcl_clouds),
    ("plane_barn_frames", PLANE_TOOLS, plane_barn_frames),
    ("clusters_pcl_cloud", CLUSTER_TOOLS, clusters_pcl_cloud),
    ("clusters_barn_frames", CLUSTER_TOOLS, clusters_barn_frames),
];

fn check(name: &str) {
    let (_, tools, cases) = CASES.iter().find(|c| c.0 == name).expect("a known check");
    let mut book = Book::open(name, tools);
    cases(&mut book);
    book.finish();
}

#[test]
fn plane_matches_pcl_on_pcl_test_clouds() {
    check("plane_pcl_clouds");
}

#[test]
fn plane_matches_pcl_on_barn_frames() {
    check("plane_barn_frames");
}

#[test]
fn clusters_match_pcl_on_pcl_test_cloud() {
    check("clusters_pcl_cloud");
}

#[test]
fn clusters_match_pcl_on_barn_frames() {
    check("clusters_barn_frames");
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
