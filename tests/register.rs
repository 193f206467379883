//! Known-answer tests of the registration (src/register): random rigid transforms
//! recovered by every method on many seeds; PCL's own ICP test (bun0 onto bun4, the
//! transform PCL's test expects); the Stanford bunny's bun045 onto bun000 against the
//! poses of bun.conf.

use livestock_perception::io::read_cloud;
use livestock_perception::register::{
    coarse_guess, register, register_to, rotation_error_rad, translation_error_m, IcpParams,
    Method, RegisterError, Target,
};
use nalgebra::{Isometry3, Matrix4, Point3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::path::Path;

fn data(path: &str) -> Vec<[f32; 3]> {
    let file = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(path);
    read_cloud(&file)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .points()
        .to_vec()
}

fn moved(points: &[[f32; 3]], by: &Isometry3<f64>) -> Vec<[f32; 3]> {
    points
        .iter()
        .map(|p| {
            let q = by.transform_point(&Point3::new(
                f64::from(p[0]),
                f64::from(p[1]),
                f64::from(p[2]),
            ));
            [q.x as f32, q.y as f32, q.z as f32]
        })
        .collect()
}

/// A deterministic pseudo-random sequence in [0, 1).
struct Lcg(u64);

impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }

    fn unit(&mut self) -> Vector3<f64> {
        loop {
            let v =
                Vector3::new(self.next(), self.next(), self.next()) * 2.0 - Vector3::repeat(1.0);
            if v.norm() > 0.1 && v.norm() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

fn degrees(a: &Isometry3<f64>, b: &Isometry3<f64>) -> f64 {
    rotation_error_rad(a, b).to_degrees()
}

#[test]
fn random_rigid_transforms_are_recovered_by_every_method() {
    let bunny: Vec<[f32; 3]> = data("stanford_bunny/bun000.pcd")
        .into_iter()
        .step_by(10)
        .collect();
    for method in [Method::PointToPoint, Method::PointToPlane, Method::Gicp] {
        let params = IcpParams {
            method,
            max_correspondence_distance_m: 0.05,
            max_iterations: 200,
            ..IcpParams::default()
        };
        let target = Target::new(&bunny, &params).expect("target");
        for seed in 0..24u64 {
            let mut r = Lcg(seed * 7919 + 17);
            // Up to 15 degrees about a random axis, up to 2 cm (the bunny is ~15 cm).
            let angle = (r.next() * 15.0).to_radians();
            let truth = Isometry3::from_parts(
                Translation3::from(r.unit() * 0.02 * r.next()),
                UnitQuaternion::from_scaled_axis(r.unit() * angle),
            );
            // source = source_from_target * bunny, so target_from_source = truth.
            let source = moved(&bunny, &truth.inverse());
            let got = register_to(&source, &target, &Isometry3::identity(), &params)
                .unwrap_or_else(|e| panic!("{} seed {seed}: {e}", method.name()));
            let (rot, tr) = (
                degrees(&got.target_from_source, &truth),
                translation_error_m(&got.target_from_source, &truth),
            );
            assert!(
                rot < 0.01 && tr < 1e-4,
                "{} seed {seed}: rotation error {rot} deg, translation error {tr} m ({} iterations)",
                method.name(),
                got.iterations
            );
            assert!(got.fitness > 0.99, "{}", got.fitness);
        }
    }
}

/// PCL's test_registration.cpp (`TEST (PCL, IterativeClosestPoint)`): bun0 onto bun4,
/// point-to-point, 50 iterations, transformation epsilon 1e-8, distance 0.05; the
/// transform it expects (to its 4 digits).
#[test]
fn pcl_bun0_onto_bun4_matches_pcl_test() {
    let source = data("pcl/bun0.pcd");
    let target = data("pcl/bun4.pcd");
    #[rustfmt::skip]
    let expected = Matrix4::new(
        0.8806, 0.036_481_287_330_389_02, -0.4724, 0.03453,
        -0.02354, 0.9992, 0.03326, -0.001519,
        0.4732, -0.01817, 0.8808, 0.04116,
        0.0, 0.0, 0.0, 1.0,
    );
    let params = IcpParams {
        method: Method::PointToPoint,
        max_correspondence_distance_m: 0.05,
        max_iterations: 50,
        rejection_median_factor: 0.0,
        ..IcpParams::default()
    };
    let got = register(&source, &target, &Isometry3::identity(), &params).expect("registers");
    let rot = expected.fixed_view::<3, 3>(0, 0).into_owned();
    let expected_iso = Isometry3::from_parts(
        Translation3::new(expected[(0, 3)], expected[(1, 3)], expected[(2, 3)]),
        UnitQuaternion::from_matrix(&rot),
    );
    let (r, t) = (
        degrees(&got.target_from_source, &expected_iso),
        translation_error_m(&got.target_from_source, &expected_iso),
    );
    assert!(
        r < 0.1 && t < 1e-3,
        "rotation error {r} deg, translation {t} m"
    );
}

/// A bun.conf line `bmesh FILE tx ty tz qx qy qz qw`: the scan's `world_from_scan`.
fn conf_pose(file: &str) -> Isometry3<f64> {
    let conf = std::fs::read_to_string(
        Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/stanford_bunny/bun.conf"),
    )
    .expect("bun.conf");
    let line = conf
        .lines()
        .find(|l| l.split_whitespace().nth(1) == Some(file))
        .unwrap_or_else(|| panic!("{file} in bun.conf"));
    let v: Vec<f64> = line
        .split_whitespace()
        .skip(2)
        .map(|t| t.parse().expect("number"))
        .collect();
    Isometry3::from_parts(
        Translation3::new(v[0], v[1], v[2]),
        UnitQuaternion::from_quaternion(Quaternion::new(v[6], v[3], v[4], v[5])).inverse(),
    )
}

/// bun045 onto bun000 from the coarse guess (centroids and principal axes), against
/// bun.conf. bun.conf's quaternions are written as the inverse of the rotation that goes
/// with its translations (with the quaternion as written, the translation agrees to
/// 0.2 mm and the rotation is 68 degrees off): `world_from_scan = [R(q)^T | t]`.
/// Point-to-point ICP stops at about 0.12 degree from the poses (its known bias on
/// differently sampled scans), so its bound is 0.15 degree; the others are held to 0.1.
#[test]
fn stanford_bun045_onto_bun000_matches_bun_conf() {
    let source = data("stanford_bunny/bun045.pcd");
    let target = data("stanford_bunny/bun000.pcd");
    let truth = conf_pose("bun000.ply").inverse() * conf_pose("bun045.ply");
    for (method, max_deg) in [
        (Method::PointToPoint, 0.15),
        (Method::PointToPlane, 0.1),
        (Method::Gicp, 0.1),
    ] {
        let params = IcpParams {
            method,
            max_correspondence_distance_m: 0.01,
            max_iterations: 200,
            ..IcpParams::default()
        };
        let t = Target::new(&target, &params).expect("target");
        let coarse = coarse_guess(&source, &t, &params).expect("coarse");
        let got = register_to(&source, &t, &coarse, &params)
            .unwrap_or_else(|e| panic!("{}: {e}", method.name()));
        let (r, tr) = (
            degrees(&got.target_from_source, &truth),
            translation_error_m(&got.target_from_source, &truth),
        );
        assert!(
            r < max_deg && tr < 1e-3,
            "{}: rotation error {r} deg, translation {tr} m",
            method.name()
        );
        assert!(got.converged && got.fitness > 0.95, "{got:?}");
    }
}

#[test]
fn failures_are_errors_that_say_why() {
    let bunny = data("pcl/bun4.pcd");
    let params = IcpParams::default();
    let far = Isometry3::translation(1.0, 0.0, 0.0);
    let e = register(&bunny, &bunny, &far, &params).expect_err("no overlap");
    assert!(
        matches!(e, RegisterError::TooFewCorrespondences { found: 0, .. }),
        "{e}"
    );
    let e = register(&[], &bunny, &Isometry3::identity(), &params).expect_err("empty");
    assert!(
        e.to_string().contains("source cloud has 0 finite points"),
        "{e}"
    );
    let nan = vec![[f32::NAN; 3]; 10];
    let e = register(&bunny, &nan, &Isometry3::identity(), &params).expect_err("NaN");
    assert!(
        e.to_string().contains("target cloud has 0 finite points"),
        "{e}"
    );
    let mut bad = Isometry3::identity();
    bad.translation.x = f64::NAN;
    assert_eq!(
        register(&bunny, &bunny, &bad, &params),
        Err(RegisterError::BadGuess)
    );
}

const REGISTER: &str = env!("CARGO_BIN_EXE_register");

/// The 16 numbers of `"target_from_source":[...]` in a JSON line.
fn json_matrix(line: &str) -> Matrix4<f64> {
    let start = line.find("\"target_from_source\":[").expect("key") + 22;
    let end = start + line[start..].find(']').expect("]");
    let v: Vec<f64> = line[start..end]
        .split(',')
        .map(|t| t.parse().expect("number"))
        .collect();
    assert_eq!(v.len(), 16, "{line}");
    Matrix4::from_row_slice(&v)
}

#[test]
fn register_binary_prints_the_transform_and_fails_clearly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let truth = conf_pose("bun000.ply").inverse() * conf_pose("bun045.ply");
    // A guess 3 degrees and 5 mm off the truth.
    let off = Isometry3::new(
        Vector3::new(0.005, 0.0, 0.0),
        Vector3::new(0.0, 3f64.to_radians(), 0.0),
    );
    let guess = (off * truth).to_homogeneous();
    let text: Vec<String> = guess
        .transpose()
        .iter()
        .map(|v| format!("{v:.12}"))
        .collect();
    let pose = dir.path().join("guess.txt");
    std::fs::write(&pose, text.join(" ")).expect("pose file");
    let bunny = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/stanford_bunny");
    let out = std::process::Command::new(REGISTER)
        .arg(bunny.join("bun045.pcd"))
        .arg(bunny.join("bun000.pcd"))
        .args(["--guess"])
        .arg(&pose)
        .args(["--method", "gicp", "--json", "--ros-args", "-p"])
        .arg("icp.max_correspondence_distance:=0.01")
        .output()
        .expect("register runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let line = stdout.lines().last().expect("a line");
    assert!(
        line.contains("\"method\":\"gicp\"") && line.contains("\"time_ms\":"),
        "{line}"
    );
    let m = json_matrix(line);
    let got = Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_matrix(&m.fixed_view::<3, 3>(0, 0).into_owned()),
    );
    assert!(degrees(&got, &truth) < 0.1 && translation_error_m(&got, &truth) < 1e-3);

    // Views that do not overlap under the guess: exit 1, and the message says why.
    let far = dir.path().join("far.txt");
    std::fs::write(&far, "1 0 0 5  0 1 0 0  0 0 1 0  0 0 0 1").expect("pose file");
    let out = std::process::Command::new(REGISTER)
        .arg(bunny.join("bun045.pcd"))
        .arg(bunny.join("bun000.pcd"))
        .arg("--guess")
        .arg(&far)
        .output()
        .expect("register runs");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("correspondences within 0.05 m"), "{stderr}");
    let out = std::process::Command::new(REGISTER)
        .args(["a.pcd", "--method", "ndt"])
        .output()
        .expect("register runs");
    assert!(String::from_utf8_lossy(&out.stderr).contains("--method ndt: not one of"));
}
