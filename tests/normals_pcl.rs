//! Conformance of the normal estimator with PCL 1.13's `pcl_normal_estimation` (Debian
//! `pcl-tools`) on the same clouds: every normal within 1 degree of PCL's (same
//! orientation, towards the viewpoint at the origin) and every curvature within 1e-4;
//! NaN where PCL gives NaN.
//!
//! The clouds: PCL's bunny (`bun0.pcd`, k = 10 and radius 2 cm), a Stanford bunny scan
//! (`bun045.pcd`, 40k points, radius 5 mm) and a simulated barn frame voxelized at 3 cm
//! (radius 6 cm and k = 20), all unorganized (PCL's tool switches to integral images for
//! organized clouds).
//!
//! PCL's normals are recorded in tests/data/pcl_reference/normals.txt (see
//! `support/pcl_reference.rs`; each normal as three 16-bit fixed-point numbers, the
//! curvature as one, every `stride`-th point for the large clouds) and checked on every
//! run; where `pcl_normal_estimation` is on PATH it also runs live on every point.
//! Re-record with `cargo test --release --test normals_pcl -- --ignored`.

#[path = "support/pcl_reference.rs"]
mod pcl_reference;

use livestock_perception::camera::{CameraModel, SimConfig, Simulator, Species};
use livestock_perception::cloud::Cloud;
use livestock_perception::filter::{voxel_grid, VoxelParams};
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::normals::{
    estimate_normals, normals_from_fields, NormalParams, PointNormal,
};
use pcl_reference::{base64, cloud_hash, field, fields, unbase64, Answer, Book, Source};
use std::path::{Path, PathBuf};
use std::process::Command;

const TOOLS: &[&str] = &["pcl_normal_estimation"];
/// Normals and curvatures as fixed point: `value * SCALE` rounded, `i16::MIN` for NaN.
const NORMAL_SCALE: f32 = 32767.0;
const CURVATURE_SCALE: f32 = 3.0 * 32767.0;

fn data(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(path)
}

/// The finite points only, and no field but x y z.
fn xyz(cloud: &Cloud) -> Cloud {
    Cloud::new(
        cloud
            .points()
            .iter()
            .copied()
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .collect(),
    )
}

fn barn_frame() -> Cloud {
    let mut config = SimConfig::new(Species::Cattle);
    config.seed = 11;
    config.camera = CameraModel::new(176, 132, 60.0, 45.0).expect("camera");
    let frame = Simulator::new(config).frame(0).into_cloud().expect("frame");
    let voxels = voxel_grid(&xyz(&frame), &VoxelParams::default()).expect("voxel grid");
    xyz(&voxels)
}

/// PCL's normals: of every point when run live, of every `stride`-th point (what is
/// recorded) when read back.
struct PclNormals {
    stride: usize,
    complete: bool,
    normals: Vec<PointNormal>,
}

fn quantize(v: f32, scale: f32) -> i16 {
    if v.is_finite() {
        (v * scale).round().clamp(-32767.0, 32767.0) as i16
    } else {
        i16::MIN
    }
}

fn dequantize(q: i16, scale: f32) -> f32 {
    if q == i16::MIN {
        f32::NAN
    } else {
        f32::from(q) / scale
    }
}

impl Answer for PclNormals {
    fn encode(&self) -> String {
        let step = if self.complete { self.stride } else { 1 };
        let kept: Vec<&PointNormal> = self.normals.iter().step_by(step).collect();
        let mut bytes = Vec::with_capacity(kept.len() * 8);
        for n in &kept {
            for c in n.normal {
                bytes.extend(quantize(c, NORMAL_SCALE).to_le_bytes());
            }
            bytes.extend(quantize(n.curvature, CURVATURE_SCALE).to_le_bytes());
        }
        format!(
            "count {} stride {} normals {}",
            kept.len(),
            self.stride,
            base64(&bytes)
        )
    }

    fn decode(line: &str) -> Result<PclNormals, String> {
        let f = fields(line)?;
        let count: usize = field(&f, "count")?;
        let bytes = unbase64(f.get("normals").ok_or("no `normals`")?)?;
        if bytes.len() != count * 8 {
            return Err(format!("{} bytes for {count} normals", bytes.len()));
        }
        let q = |i: usize| i16::from_le_bytes([bytes[2 * i], bytes[2 * i + 1]]);
        let normals = (0..count)
            .map(|i| PointNormal {
                normal: [0, 1, 2].map(|a| dequantize(q(4 * i + a), NORMAL_SCALE)),
                curvature: dequantize(q(4 * i + 3), CURVATURE_SCALE),
            })
            .collect();
        Ok(PclNormals {
            stride: field(&f, "stride")?,
            complete: false,
            normals,
        })
    }
}

fn pcl_normals(cloud: &Cloud, params: &NormalParams) -> Vec<PointNormal> {
    let dir = tempfile::tempdir().expect("temp dir");
    let (input, output) = (dir.path().join("in.pcd"), dir.path().join("out.pcd"));
    write_cloud(&input, cloud).expect("writes the input");
    let flag = if params.k > 0 {
        format!("-k {}", params.k)
    } else {
        format!("-radius {}", params.radius)
    };
    let tool = pcl_reference::tool("pcl_normal_estimation").expect("on PATH");
    let out = Command::new(tool)
        .arg(&input)
        .arg(&output)
        .args(flag.split_whitespace())
        .output()
        .expect("pcl_normal_estimation runs");
    assert!(
        out.status.success() && output.is_file(),
        "pcl_normal_estimation {flag} failed: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    let written = read_cloud(&output).expect("reads PCL's output");
    assert_eq!(written.len(), cloud.len(), "PCL keeps every point");
    normals_from_fields(&written).expect("PCL wrote normal fields")
}

fn angle_deg(a: [f32; 3], b: [f32; 3]) -> f64 {
    let dot: f64 = (0..3).map(|i| f64::from(a[i]) * f64::from(b[i])).sum();
    let na: f64 = a.iter().map(|&c| f64::from(c).powi(2)).sum::<f64>().sqrt();
    let nb: f64 = b.iter().map(|&c| f64::from(c).powi(2)).sum::<f64>().sqrt();
    (dot / (na * nb)).clamp(-1.0, 1.0).acos().to_degrees()
}

fn compare(
    name: &str,
    points: &[[f32; 3]],
    ours: &[PointNormal],
    source: Source,
    pcl: &PclNormals,
) {
    // Recorded values carry 16-bit rounding: 3e-5 on each component, 5e-6 on curvature.
    let (angle_tol, curvature_tol) = match source {
        Source::Live => (1.0, 1e-4),
        Source::Recorded => (1.0, 1.1e-4),
    };
    let stride = if pcl.complete { 1 } else { pcl.stride };
    let picked: Vec<&PointNormal> = ours.iter().step_by(stride).collect();
    let mut edge_on = 0;
    assert_eq!(
        picked.len(),
        pcl.normals.len(),
        "{name}: {source} point count"
    );
    let (mut worst_angle, mut worst_curvature) = (0.0_f64, 0.0_f64);
    for (i, (o, p)) in picked.iter().zip(&pcl.normals).enumerate() {
        assert_eq!(
            o.is_finite(),
            p.is_finite(),
            "{name}: point {}: ours {o:?}, {source} {p:?}",
            i * stride
        );
        if !o.is_finite() {
            continue;
        }
        let mut angle = angle_deg(o.normal, p.normal);
        // A surface seen edge-on (the viewpoint in its plane, as a wall the camera hangs
        // on) has no "towards the viewpoint" side: either sign is PCL's rule.
        let point = points[i * stride];
        let to_view = point.map(|c| -c);
        if angle > 90.0 && (90.0 - angle_deg(to_view, p.normal)).abs() < 0.5 {
            angle = 180.0 - angle;
            edge_on += 1;
        }
        let curvature = f64::from((o.curvature - p.curvature).abs());
        assert!(
            angle <= angle_tol && curvature <= curvature_tol,
            "{name}: point {}: ours {o:?}, {source} {p:?} ({angle:.3} deg, curvature {curvature:.2e})",
            i * stride
        );
        worst_angle = worst_angle.max(angle);
        worst_curvature = worst_curvature.max(curvature);
    }
    eprintln!(
        "{name}: {} normals vs {source}: worst {worst_angle:.4} deg, curvature {worst_curvature:.2e} ({edge_on} seen edge-on, flipped either way)",
        pcl.normals.len()
    );
}

fn check_case(book: &mut Book, name: &str, cloud: &Cloud, params: NormalParams, stride: usize) {
    let ours = estimate_normals(cloud.points(), &params, [0.0; 3]).expect("valid params");
    let input = pcl_reference::Fnv::default()
        .u64(cloud_hash(cloud))
        .u64(params.k as u64)
        .u64(params.radius.to_bits())
        .get();
    let answers = book.answers(name, input, || PclNormals {
        stride,
        complete: true,
        normals: pcl_normals(cloud, &params),
    });
    for (source, answer) in &answers {
        compare(name, cloud.points(), &ours, *source, answer);
    }
}

fn cases(book: &mut Book) {
    let bun0 = xyz(&read_cloud(&data("pcl/bun0.pcd")).expect("bun0.pcd"));
    check_case(
        book,
        "bun0 k 10",
        &bun0,
        NormalParams { k: 10, radius: 0.0 },
        1,
    );
    check_case(
        book,
        "bun0 radius 0.02",
        &bun0,
        NormalParams { k: 0, radius: 0.02 },
        1,
    );
    let bun045 = xyz(&read_cloud(&data("stanford_bunny/bun045.pcd")).expect("bun045.pcd"));
    check_case(
        book,
        "bun045 radius 0.005",
        &bun045,
        NormalParams {
            k: 0,
            radius: 0.005,
        },
        16,
    );
    let frame = barn_frame();
    check_case(
        book,
        "barn frame radius 0.06",
        &frame,
        NormalParams { k: 0, radius: 0.06 },
        4,
    );
    check_case(
        book,
        "barn frame k 20",
        &frame,
        NormalParams { k: 20, radius: 0.0 },
        4,
    );
}

#[test]
fn normals_match_pcl() {
    let mut book = Book::open("normals", TOOLS);
    cases(&mut book);
    book.finish();
}

/// Re-records tests/data/pcl_reference/normals.txt from `pcl_normal_estimation`:
/// `cargo test --release --test normals_pcl -- --ignored`.
#[test]
#[ignore = "re-records tests/data/pcl_reference/normals.txt from PCL's tools (needs pcl-tools)"]
fn record_pcl_normals() {
    let mut book = Book::record("normals", TOOLS);
    cases(&mut book);
    book.finish();
}
