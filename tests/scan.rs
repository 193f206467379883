//! `scan` on simulated scans: the three-camera rig written as PCD + pose files, measured
//! in the barn frame and after random rigid transforms of the world; floorless fused
//! clouds (the floor cropped away, legs kept) in random frames, z down among them,
//! standing on their hooves; no legs and no floor; the errors of the command line.
//!
//! The truth is the simulator's: the barn floor is z = 0 and the body dimensions come
//! from `camera::truth`.

use anyhow::{Context, Result};
use livestock_perception::camera::driver;
use livestock_perception::camera::rng::SplitMix64;
use livestock_perception::camera::{Label, Simulator, Truth};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::{read_cloud, write_cloud};
use livestock_perception::measure::Species;
use livestock_perception::msg::BodySize;
use livestock_perception::params::{ParamOverride, ParamValue, Params};
use livestock_perception::scan::{
    find_ground, load, scan_files, scan_points, GroundHint, GroundSource, Rigid, ScanInput,
    ScanParams, ScanResult,
};
use nalgebra::{Matrix3, UnitQuaternion, Vector3};
use std::path::{Path, PathBuf};
use std::process::Command;

/// One rendered view: optical-frame points, whether each hit the animal or its legs,
/// and the camera's `world_from_sensor` in the barn frame.
struct View {
    points: Vec<[f32; 3]>,
    labels: Vec<Option<Label>>,
    barn_from_sensor: Rigid,
}

/// The rig of `make_scenarios rig3` (left, right, top cameras around a bull), or the
/// same cameras around another animal.
fn rig(species: &str, build: &str, animal_seed: i64) -> Result<(Vec<View>, Truth)> {
    rig_with(species, build, animal_seed, &[])
}

/// [`rig`] with more animal parameters (`animal.trunk`, `animal.mesh`, ...).
fn rig_with(
    species: &str,
    build: &str,
    animal_seed: i64,
    extra: &[(&str, &str)],
) -> Result<(Vec<View>, Truth)> {
    let mut common = vec![
        ("species", species.to_string()),
        ("animal.build", build.to_string()),
        ("animal.seed", animal_seed.to_string()),
        ("animal.variation", "0.04".to_string()),
    ];
    common.extend(extra.iter().map(|(k, v)| (*k, v.to_string())));
    let cameras: [&[(&str, &str)]; 3] = [
        &[
            ("seed", "41"),
            ("camera.position", "[0.0, -2.4, 1.2]"),
            ("camera.yaw_deg", "90.0"),
            ("camera.pitch_deg", "15.0"),
        ],
        &[
            ("seed", "42"),
            ("camera.position", "[0.0, 1.9, 1.3]"),
            ("camera.yaw_deg", "-90.0"),
            ("camera.pitch_deg", "15.0"),
        ],
        &[
            ("seed", "43"),
            ("camera.position", "[0.0, 0.0, 3.6]"),
            ("camera.yaw_deg", "0.0"),
            ("camera.pitch_deg", "90.0"),
        ],
    ];
    let mut views = Vec::new();
    let mut truth = None;
    for cam in cameras {
        let overrides = common
            .iter()
            .map(|(k, v)| (*k, v.as_str()))
            .chain(cam.iter().copied())
            .map(|(k, v)| {
                Ok(ParamOverride {
                    node: None,
                    name: k.into(),
                    value: ParamValue::parse(v).map_err(anyhow::Error::msg)?,
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let params = Params::resolve(
            &driver::info().params,
            "/barn/camera_driver",
            "camera_driver",
            &[],
            &overrides,
        )?;
        let config = driver::sim_config(&params)?;
        let sim = Simulator::new(config.clone());
        let frame = sim.frame(0);
        let objects = sim.scene().objects();
        let labels = frame
            .objects
            .iter()
            .map(|&o| objects.get(o as usize).map(|ob| ob.label))
            .collect();
        truth = Some(sim.truth(0).context("animal")??);
        views.push(View {
            points: frame.points,
            labels,
            barn_from_sensor: Rigid {
                rotation: config.pose.rotation,
                translation: config.pose.position,
            },
        });
    }
    Ok((views, truth.context("three cameras")?))
}

/// A random rigid transform: a uniform rotation and a translation within 5 m.
fn random_rigid(seed: u64) -> Rigid {
    let mut rng = SplitMix64::new(seed);
    let q = nalgebra::Quaternion::new(
        rng.gaussian(),
        rng.gaussian(),
        rng.gaussian(),
        rng.gaussian(),
    );
    let r = UnitQuaternion::from_quaternion(q);
    Rigid {
        rotation: *r.to_rotation_matrix().matrix(),
        translation: Vector3::new(
            10.0 * rng.next_f64() - 5.0,
            10.0 * rng.next_f64() - 5.0,
            10.0 * rng.next_f64() - 5.0,
        ),
    }
}

/// Upside down: world z points down (a half turn about x), shifted.
fn z_down() -> Rigid {
    Rigid {
        rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0),
        translation: Vector3::new(0.4, -1.0, 2.0),
    }
}

fn pose_text(t: &Rigid) -> String {
    let v = t.to_row_major();
    (0..4)
        .map(|r| {
            (0..4)
                .map(|c| format!("{:.17}", v[4 * r + c]))
                .collect::<Vec<_>>()
                .join(" ")
                + "\n"
        })
        .collect()
}

/// Writes the views as PCD + pose files whose world is `world_from_barn` applied to the
/// barn frame.
fn write_views(dir: &Path, views: &[View], world_from_barn: &Rigid) -> Result<Vec<ScanInput>> {
    let mut inputs = Vec::new();
    for (i, v) in views.iter().enumerate() {
        let cloud = dir.join(format!("view{i}.pcd"));
        let pose = dir.join(format!("view{i}.pose"));
        write_cloud(&cloud, &Cloud::new(v.points.clone()))?;
        std::fs::write(
            &pose,
            pose_text(&world_from_barn.compose(&v.barn_from_sensor)),
        )?;
        inputs.push(ScanInput {
            cloud,
            pose: Some(pose),
        });
    }
    Ok(inputs)
}

/// The views' points with a label `keep` accepts, fused in the barn frame then moved by
/// `world_from_barn`, as one cloud.
fn fused(views: &[View], world_from_barn: &Rigid, keep: impl Fn(Label) -> bool) -> Vec<[f64; 3]> {
    let mut out = Vec::new();
    for v in views {
        let t = world_from_barn.compose(&v.barn_from_sensor);
        for (p, l) in v.points.iter().zip(&v.labels) {
            if p[0].is_finite() && l.is_some_and(&keep) {
                let q = t.apply(&Vector3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                ));
                out.push([q.x, q.y, q.z]);
            }
        }
    }
    out
}

/// A binary PLY as Open3D's `write_point_cloud` writes one: double x y z, double
/// normals, uchar colours.
fn open3d_ply(points: &[[f64; 3]]) -> Vec<u8> {
    let mut out = format!(
        "ply\nformat binary_little_endian 1.0\ncomment Created by Open3D\nelement vertex {}\n\
         property double x\nproperty double y\nproperty double z\n\
         property double nx\nproperty double ny\nproperty double nz\n\
         property uchar red\nproperty uchar green\nproperty uchar blue\nend_header\n",
        points.len()
    )
    .into_bytes();
    for (i, p) in points.iter().enumerate() {
        for v in p {
            out.extend_from_slice(&v.to_le_bytes());
        }
        for v in [0.0f64, 0.0, 1.0] {
            out.extend_from_slice(&v.to_le_bytes());
        }
        out.extend_from_slice(&[(i % 256) as u8, 128, 200]);
    }
    out
}

fn world_floor(world_from_barn: &Rigid) -> [f64; 4] {
    world_from_barn.apply_plane([0.0, 0.0, 1.0, 0.0])
}

/// Angle (degrees) and offset (m, at the world origin's foot) between two planes with
/// unit normals, both pointing up.
fn plane_error(got: [f64; 4], want: [f64; 4]) -> (f64, f64) {
    let a = Vector3::new(got[0], got[1], got[2]);
    let b = Vector3::new(want[0], want[1], want[2]);
    let angle = a.dot(&b).clamp(-1.0, 1.0).acos().to_degrees();
    (angle, (got[3] - want[3]).abs())
}

/// The ten measured fields of a BodySize, by name.
fn dims(b: &BodySize) -> [(&'static str, f64); 8] {
    [
        ("withers_height_m", b.withers_height_m),
        ("hip_height_m", b.hip_height_m),
        ("back_height_m", b.back_height_m),
        ("chest_depth_m", b.chest_depth_m),
        ("chest_width_m", b.chest_width_m),
        ("rump_width_m", b.rump_width_m),
        ("body_length_m", b.body_length_m),
        ("heart_girth_m", b.heart_girth_m),
    ]
}

fn truth_dims(t: &Truth) -> [f64; 8] {
    [
        t.withers_height,
        t.hip_height,
        t.back_height,
        t.chest_depth,
        t.chest_width,
        t.rump_width,
        t.body_length,
        t.heart_girth,
    ]
}

/// Every dimension of `got` within `margin` of `reference` relative to the truth (both
/// NaN counts as equal: unobservable in both; one that `got` measures and `reference`
/// could not must be within `margin` of the truth itself).
fn assert_close(label: &str, got: &ScanResult, reference: &ScanResult, truth: &Truth, margin: f64) {
    assert_close_but(label, got, reference, truth, margin, &[], &[]);
}

/// [`assert_close`] with the margins of the dimensions named in `misses` replaced (goals
/// not met yet, held where they stand so they cannot get worse unseen), and the
/// dimensions named in `unobserved` allowed to be NaN in `got` where `reference` has them.
fn assert_close_but(
    label: &str,
    got: &ScanResult,
    reference: &ScanResult,
    truth: &Truth,
    margin: f64,
    misses: &[(&str, f64)],
    unobserved: &[&str],
) {
    let (g, r) = (got.body_size(), reference.body_size());
    for (((name, a), (_, b)), t) in dims(&g).into_iter().zip(dims(&r)).zip(truth_dims(truth)) {
        if a.is_nan() && (b.is_nan() || unobserved.contains(&name)) {
            println!("{label}: {name} NaN vs {b:.4} (truth {t:.4}): not observed");
            continue;
        }
        let d = if b.is_nan() && a.is_finite() {
            (a - t).abs() / t
        } else {
            (a - b).abs() / t
        };
        println!(
            "{label}: {name} {a:.4} vs {b:.4} (truth {t:.4}): {:.3} pp",
            100.0 * d
        );
        let margin = misses
            .iter()
            .find(|(n, _)| *n == name)
            .map_or(margin, |m| m.1);
        assert!(d <= margin, "{label}: {name} {a} vs {b}: {d} > {margin}");
    }
}

fn tmp() -> Result<tempfile::TempDir> {
    Ok(tempfile::tempdir()?)
}

#[test]
fn rig_ground_is_the_floor_in_any_world_frame() -> Result<()> {
    let (views, truth) = rig("cattle", "bull", 4)?;
    let params = ScanParams::default();
    let mut counts = Vec::new();
    for (k, world_from_barn) in [
        Rigid::identity(),
        random_rigid(11),
        random_rigid(12),
        z_down(),
    ]
    .iter()
    .enumerate()
    {
        let dir = tmp()?;
        let inputs = write_views(dir.path(), &views, world_from_barn)?;
        let points = load(&inputs)?;
        let g = find_ground(&points, GroundHint::None, &params)?;
        let (angle, offset) = plane_error(g.plane_world, world_floor(world_from_barn));
        println!(
            "world {k}: {} ground, {angle:.3} deg, {:.1} mm off, {} animal points of {}",
            g.source.name(),
            offset * 1e3,
            g.animal.len(),
            g.filtered_points
        );
        assert_eq!(g.source, GroundSource::Floor);
        assert!(angle < 0.3 && offset < 0.005, "{angle} deg {offset} m");
        // The animal: its top is the withers' or the hips' height, it stands on z = 0.
        let top = g.animal.iter().map(|p| p[2]).fold(f32::MIN, f32::max);
        let want = truth.withers_height.max(truth.hip_height);
        assert!((f64::from(top) - want).abs() < 0.03, "top {top} vs {want}");
        let bottom = g.animal.iter().map(|p| p[2]).fold(f32::MAX, f32::min);
        assert!((0.0..0.06).contains(&bottom), "bottom {bottom}");
        // The ground frame in the world: its z axis is the floor's normal.
        let z = g.world_from_ground.rotation.column(2).into_owned();
        let n = world_floor(world_from_barn);
        assert!((z - Vector3::new(n[0], n[1], n[2])).norm() < 0.01);
        counts.push(g.animal.len() as f64);
    }
    // The same animal whatever the world frame.
    for c in &counts {
        assert!((c - counts[0]).abs() / counts[0] < 0.002, "{counts:?}");
    }
    Ok(())
}

/// The same BodySize within 0.1% whatever the world frame.
#[test]
fn rig_measures_the_same_in_any_world_frame() -> Result<()> {
    let (views, truth) = rig("cattle", "bull", 4)?;
    let params = ScanParams::default();
    let dir = tmp()?;
    let barn = floored(dir.path(), &views, Species::Cattle, &params)?;
    let b = barn.body_size();
    assert_eq!(barn.grounded.source, GroundSource::Floor);
    assert_eq!(b.num_views, 3);
    // It is the animal, measured in the right frame: heights near the truth (the
    // measurer's own accuracy is held to its budgets in tests/measure_accuracy.rs).
    for (got, want) in [
        (b.withers_height_m, truth.withers_height),
        (b.hip_height_m, truth.hip_height),
    ] {
        assert!((got - want).abs() / want < 0.02, "{got} vs truth {want}");
    }
    for seed in [21, 22, 23] {
        let dir = tmp()?;
        let inputs = write_views(dir.path(), &views, &random_rigid(seed))?;
        let moved = scan_files(&inputs, Species::Cattle, GroundHint::None, &params)?;
        let m = moved.body_size();
        for ((name, x), (_, y)) in dims(&m).into_iter().zip(dims(&b)) {
            if x.is_nan() && y.is_nan() {
                continue;
            }
            let rel = (x - y).abs() / y.abs();
            println!(
                "world {seed}: {name} {x:.5} vs {y:.5} ({:.4}%)",
                100.0 * rel
            );
            assert!(rel <= 0.001, "{name}: {x} vs {y} in world {seed}");
        }
    }
    Ok(())
}

/// `scan --mesh` writes the animal's surface mesh in the ground frame.
#[test]
fn scan_writes_the_animals_mesh() -> Result<()> {
    let (views, truth) = rig("cattle", "bull", 4)?;
    let dir = tmp()?;
    let inputs = write_views(dir.path(), &views, &random_rigid(31))?;
    let mut args: Vec<String> = inputs
        .iter()
        .map(|i| {
            let pose = i
                .pose
                .as_ref()
                .map_or(String::new(), |p| format!("@{}", p.display()));
            format!("{}{pose}", i.cloud.display())
        })
        .collect();
    let mesh_path = dir.path().join("animal.ply");
    args.extend([
        "--json".into(),
        "--mesh".into(),
        mesh_path.display().to_string(),
    ]);
    let refs: Vec<&str> = args.iter().map(String::as_str).collect();
    let (ok, out, err) = scan_bin(&refs)?;
    assert!(ok, "{err}");
    assert!(out.contains("\"ground\":\"floor\""), "{out}");
    // On the ground (z = 0, the floor itself left out) and as high as the animal.
    let mesh = livestock_perception::camera::mesh::MeshFile::read(&mesh_path)?;
    assert!(
        mesh.triangles.len() > 1000,
        "{} triangles",
        mesh.triangles.len()
    );
    let top = mesh.vertices.iter().map(|v| v.z).fold(f64::MIN, f64::max);
    let low = mesh.vertices.iter().map(|v| v.z).fold(f64::MAX, f64::min);
    assert!(low > -0.05 && low < 0.1, "lowest vertex {low}");
    // The trunk's top at least; a raised head may stand higher.
    let trunk = truth.withers_height.max(truth.hip_height);
    assert!(
        top > 0.97 * trunk && top < 1.5 * trunk,
        "top {top} vs {trunk}"
    );
    Ok(())
}

/// The floor cropped away, legs kept, in random frames: the ground from the hooves. The
/// mesh cow's lower hind legs, seen below a gap the near legs leave, are clusters of
/// their own: they join the animal (`hooves.join_tolerance`), or it finds no stance.
#[test]
fn floorless_clouds_stand_on_their_hooves() -> Result<()> {
    let cow = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/animals/dairy_cow.ply"
    );
    for (species, build, seed, extra) in [
        ("cattle", "bull", 4, vec![]),
        ("cattle", "cow", 7, vec![]),
        ("sheep", "ewe", 5, vec![]),
        ("cattle", "", 3, vec![("animal.mesh", cow)]),
    ] {
        let (views, _) = rig_with(species, build, seed, &extra)?;
        for (k, world_from_barn) in [z_down(), random_rigid(31), random_rigid(32)]
            .iter()
            .enumerate()
        {
            let pts = fused(&views, world_from_barn, Label::is_animal);
            let points: Vec<[f32; 3]> = pts.iter().map(|p| p.map(|v| v as f32)).collect();
            let g = find_ground(&points, GroundHint::None, &ScanParams::default())?;
            let floor = world_floor(world_from_barn);
            let (angle, _) = plane_error(g.plane_world, floor);
            // The found ground's height above the floor under the animal's centroid.
            let c = pts
                .iter()
                .map(|p| Vector3::new(p[0], p[1], p[2]))
                .sum::<Vector3<f64>>()
                / pts.len() as f64;
            let n = Vector3::new(g.plane_world[0], g.plane_world[1], g.plane_world[2]);
            let foot = c - n * (n.dot(&c) + g.plane_world[3]);
            let offset = (Vector3::new(floor[0], floor[1], floor[2]).dot(&foot) + floor[3]).abs();
            println!(
                "{species} {build} frame {k}: {} ground, {} legs, {angle:.3} deg, {:.1} mm off under the animal",
                g.source.name(),
                g.legs,
                offset * 1e3
            );
            for n in &g.notes {
                println!("  {n}");
            }
            assert_eq!(g.source, GroundSource::Hooves);
            assert!(g.legs >= 2, "{} contact groups", g.legs);
            // Held where they stand (up to 0.61 degrees, 14 mm under the animal), not at
            // the goal: 0.5 pp of the heights needs a few millimetres. The bull's hind
            // hooves are seen no lower than 10 mm above the floor (rounded feet, a
            // pixel's footprint), its front ones at it: 0.61 degrees of pitch.
            assert!(angle < 0.7 && offset < 0.02, "{angle} deg {offset} m");
        }
    }
    Ok(())
}

/// The bull's ground from its hooves and the lamb's (thin legs: its stance is found in
/// the deeper contact slab) within 0.8 degrees of the floor. The soles' rule this guards:
/// with the lowest point with support as each group's sole the bull's ground was 1.24
/// degrees off, and the lamb found no stance at all. Where they stand: the bull 0.61
/// degrees (its hind hooves' bottoms are not seen below 10 mm, rounded feet and a pixel's
/// footprint), the lamb 0.75 (its soles 4.5 mm apart in height over a 0.38 m base). Before
/// strays a metre or more off the animal could be soles; by chance they held both within
/// 0.3 degrees, and the lamb's heights 1.2 pp off.
#[test]
fn floorless_bull_and_lamb_stand_level() -> Result<()> {
    for (species, build, seed) in [("cattle", "bull", 4), ("sheep", "lamb", 8)] {
        let (views, _) = rig(species, build, seed)?;
        let world_from_barn = z_down();
        let pts = fused(&views, &world_from_barn, Label::is_animal);
        let points: Vec<[f32; 3]> = pts.iter().map(|p| p.map(|v| v as f32)).collect();
        let g = find_ground(&points, GroundHint::None, &ScanParams::default())?;
        let (angle, _) = plane_error(g.plane_world, world_floor(&world_from_barn));
        println!("{build}: {} ground, {angle:.3} deg", g.source.name());
        assert_eq!(g.source, GroundSource::Hooves, "{build}: {:?}", g.notes);
        assert!(
            angle < 0.8,
            "{build}: {angle} deg off the floor; {:?}",
            g.notes
        );
    }
    Ok(())
}

/// `views` written in the barn frame (PCD + pose files in `dir`) and scanned with their
/// floor, as the rig records them.
fn floored(
    dir: &Path,
    views: &[View],
    species: Species,
    params: &ScanParams,
) -> Result<ScanResult> {
    Ok(scan_files(
        &write_views(dir, views, &Rigid::identity())?,
        species,
        GroundHint::None,
        params,
    )?)
}

/// The animal points of `views`, fused in `world_from_barn`, written as an Open3D-style
/// PLY file `name` in `dir` and scanned as one cloud without pose or ground hint.
fn scan_fused(
    dir: &Path,
    name: &str,
    views: &[View],
    world_from_barn: &Rigid,
    species: Species,
    params: &ScanParams,
) -> Result<ScanResult> {
    let path = dir.join(name);
    std::fs::write(
        &path,
        open3d_ply(&fused(views, world_from_barn, Label::is_animal)),
    )?;
    let input = ScanInput {
        cloud: path,
        pose: None,
    };
    Ok(scan_files(&[input], species, GroundHint::None, params)?)
}

/// A floorless bull in a frame where, above its soles, it falls apart into two thick
/// clusters: the one whose legs gave the ground is measured, not the piece the
/// classifier liked better (that piece measured every height about 40 % short). The
/// margin is 1 percentage point, not the 0.5 (see the ignored test below).
#[test]
fn floorless_bull_is_measured_whole_in_a_frame_where_it_splits() -> Result<()> {
    let params = ScanParams::default();
    let sp: Species = "cattle".parse().map_err(anyhow::Error::msg)?;
    let (views, truth) = rig("cattle", "bull", 4)?;
    let dir = tmp()?;
    let inputs = write_views(dir.path(), &views, &Rigid::identity())?;
    let with_floor = scan_files(&inputs, sp, GroundHint::None, &params)?;
    let cropped = scan_fused(
        dir.path(),
        "fused.ply",
        &views,
        &random_rigid(41),
        sp,
        &params,
    )?;
    assert_eq!(cropped.grounded.source, GroundSource::Hooves);
    assert_close("bull, random frame 41", &cropped, &with_floor, &truth, 0.01);
    Ok(())
}

/// Occlusion splits the bull's rig views into pieces above the floor (the chest's far
/// side 9 cm from the rest): joined by the footprint rule, its girth section is seen all
/// round, and chest depth, chest width and girth are measured (all three were NaN when
/// the largest piece alone was measured).
#[test]
fn the_animals_pieces_on_a_floor_join_it() -> Result<()> {
    let (views, truth) = rig("cattle", "bull", 4)?;
    let dir = tmp()?;
    let r = floored(dir.path(), &views, Species::Cattle, &ScanParams::default())?;
    assert_eq!(r.grounded.source, GroundSource::Floor);
    assert!(
        r.measurement
            .notes
            .iter()
            .any(|n| n.contains("within the animal's footprint joined it")),
        "{:?}",
        r.measurement.notes
    );
    let b = r.body_size();
    for (name, got, want) in [
        ("chest depth", b.chest_depth_m, truth.chest_depth),
        ("chest width", b.chest_width_m, truth.chest_width),
        ("heart girth", b.heart_girth_m, truth.heart_girth),
    ] {
        let err = 100.0 * (got - want).abs() / want;
        assert!(err < 1.0, "{name}: {got} vs {want} ({err:.2} %)");
    }
    Ok(())
}

/// The ram's rig views hold a mixed pixel 14 cm under the chest, at the girth section's
/// side: taken into the section's hull it read the girth 2.2 % long. The section's hull
/// drops points lying apart from the rest (`measure::section::without_strays`). As a
/// point down at the leg band it still hides the chest floor (chest depth and body
/// length NaN): one point there cannot be told from a leg's.
#[test]
fn a_mixed_pixel_under_the_chest_does_not_widen_the_girth() -> Result<()> {
    let (views, truth) = rig("sheep", "ram", 6)?;
    let dir = tmp()?;
    let r = floored(dir.path(), &views, Species::Sheep, &ScanParams::default())?;
    let b = r.body_size();
    let err = |got: f64, want: f64| 100.0 * (got - want).abs() / want;
    assert!(
        err(b.heart_girth_m, truth.heart_girth) < 1.0,
        "girth {} vs {}",
        b.heart_girth_m,
        truth.heart_girth
    );
    Ok(())
}

/// Floorless clouds (Open3D-style PLY, one fused file) measure within 0.5 percentage
/// points of the same views with their floor, at a lower confidence. Two misses are held
/// where they stand: the bull's hips (0.65 pp: its hind hooves are seen no lower than
/// 10 mm above the floor, so its ground is pitched 0.61 degrees) and the ewe's chest width
/// (0.59 pp).
#[test]
fn floorless_clouds_measure_as_with_their_floor() -> Result<()> {
    let params = ScanParams::default();
    for (species, build, seed) in [("cattle", "bull", 4), ("sheep", "ewe", 5)] {
        let sp: Species = species.parse().map_err(anyhow::Error::msg)?;
        let (views, truth) = rig(species, build, seed)?;
        let dir = tmp()?;
        let inputs = write_views(dir.path(), &views, &Rigid::identity())?;
        let with_floor = scan_files(&inputs, sp, GroundHint::None, &params)?;
        for (k, world_from_barn) in [z_down(), random_rigid(41)].iter().enumerate() {
            let name = format!("fused{k}.ply");
            let cropped = scan_fused(dir.path(), &name, &views, world_from_barn, sp, &params)?;
            assert_eq!(cropped.grounded.source, GroundSource::Hooves);
            assert!(cropped.measurement.confidence < with_floor.measurement.confidence);
            let misses: &[(&str, f64)] = match build {
                "bull" => &[("hip_height_m", 0.007)],
                _ => &[("chest_width_m", 0.0065)],
            };
            assert_close_but(
                &format!("{species} frame {k}"),
                &cropped,
                &with_floor,
                &truth,
                0.005,
                misses,
                &[],
            );
        }
    }
    Ok(())
}

#[test]
fn open3d_ply_reads_as_is() -> Result<()> {
    let pts = [[1.25, -2.5, 3.0e-3], [0.1, 0.2, 0.3], [-7.0, 8.5, 1e6]];
    let dir = tmp()?;
    let path = dir.path().join("o3d.ply");
    std::fs::write(&path, open3d_ply(&pts))?;
    let cloud = read_cloud(&path)?;
    assert_eq!(cloud.len(), 3);
    for (got, want) in cloud.points().iter().zip(&pts) {
        assert_eq!(*got, want.map(|v| v as f32));
    }
    for name in ["nx", "ny", "nz", "red", "green", "blue"] {
        assert!(cloud.field(name).is_some(), "field {name}");
    }
    assert_eq!(cloud.field("nz").context("nz")?.value(2, 0), 1.0);
    assert_eq!(cloud.field("red").context("red")?.value(1, 0), 1.0);
    Ok(())
}

fn scan_bin(args: &[&str]) -> Result<(bool, String, String)> {
    let out = Command::new(env!("CARGO_BIN_EXE_scan"))
        .args(args)
        .output()?;
    Ok((
        out.status.success(),
        String::from_utf8(out.stdout)?,
        String::from_utf8(out.stderr)?,
    ))
}

/// The mesh cow without its legs: the Leg-labelled points take the legs' tops out of
/// the chest's front, whose lowest bands then hold under a fifth of the neck's points.
/// Those bands were not read, the neck was taken for the chest and the point of
/// shoulder read on the lowered head (body length +16.8 % against the floored scan).
/// The thin bands now judge the neck above them, for a neck's jump.
#[test]
fn legless_mesh_cow_reads_its_chest_not_its_neck() -> Result<()> {
    let cow = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/animals/dairy_cow.ply"
    );
    let (views, truth) = rig_with("cattle", "", 3, &[("animal.mesh", cow)])?;
    let params = ScanParams::default();
    let dir = tmp()?;
    let with_floor = floored(dir.path(), &views, Species::Cattle, &params)?;
    let w = random_rigid(42);
    let points: Vec<[f32; 3]> = fused(&views, &w, |l| l.is_animal() && l != Label::Leg)
        .iter()
        .map(|p| p.map(|v| v as f32))
        .collect();
    let given = scan_points(
        &points,
        1,
        Species::Cattle,
        GroundHint::Plane(world_floor(&w)),
        &params,
    )?;
    let (a, b) = (
        given.body_size().body_length_m,
        with_floor.body_size().body_length_m,
    );
    assert!(
        ((a - b) / truth.body_length).abs() < 0.005,
        "legless {a:.3} m, floored {b:.3} m, truth {:.3} m",
        truth.body_length
    );
    Ok(())
}

/// A legless, floorless animal as a text scan in a z-down frame.
fn legless(dir: &Path) -> Result<(PathBuf, Rigid)> {
    let (views, _) = rig("cattle", "bull", 4)?;
    let world_from_barn = z_down();
    let pts = fused(&views, &world_from_barn, |l| {
        l.is_animal() && l != Label::Leg
    });
    let path = dir.join("legless.xyz");
    let text: String = pts
        .iter()
        .map(|p| format!("{} {} {}\n", p[0], p[1], p[2]))
        .collect();
    std::fs::write(&path, text)?;
    Ok((path, world_from_barn))
}

#[test]
fn no_legs_no_floor_asks_for_up_or_ground() -> Result<()> {
    let dir = tmp()?;
    let (path, _) = legless(dir.path())?;
    let (ok, out, err) = scan_bin(&[path.to_str().context("utf-8")?])?;
    assert!(!ok, "{out}");
    assert!(err.contains("cannot find the ground"), "{err}");
    assert!(err.contains("--up") && err.contains("--ground"), "{err}");
    Ok(())
}

/// With `--ground` the legless animal measures again, within 0.5 percentage points of
/// the animal measured on its floor.
#[test]
fn no_legs_no_floor_measures_with_ground_given() -> Result<()> {
    let dir = tmp()?;
    let (path, world_from_barn) = legless(dir.path())?;
    let (views, truth) = rig("cattle", "bull", 4)?;
    let params = ScanParams::default();
    let with_floor = floored(dir.path(), &views, Species::Cattle, &params)?;
    let floor = world_floor(&world_from_barn);
    let input = ScanInput {
        cloud: path.clone(),
        pose: None,
    };
    // The plane given with its normal down: scan turns it towards the animal.
    let given = scan_files(
        &[input],
        Species::Cattle,
        GroundHint::Plane(floor.map(|v| -v)),
        &params,
    )?;
    assert_eq!(given.grounded.source, GroundSource::Given);
    let (angle, offset) = plane_error(given.grounded.plane_world, floor);
    // (acos resolves about 1e-6 degrees near 0.)
    assert!(angle < 1e-4 && offset < 1e-6, "{angle} deg {offset} m");
    // Every dimension: the legs are gone, the trunk is the same, the windows stand at
    // the legs' junctions under the trunk.
    // The goal is 0.5 pp on every dimension; body length misses it (0.77 pp: the legless
    // 2.383 m against the floored 2.365 m, the truth 2.353 m).
    let misses = [("body_length_m", 0.008)];
    // Cropping the Leg-labelled points takes the legs' tops, which overlap the chest's
    // sides, out of the girth section: it is not seen on both sides, and its dimensions
    // are NaN (the floored scan joins the chest's far side, split off by occlusion, and
    // measures them).
    let unobserved = ["chest_depth_m", "chest_width_m", "heart_girth_m"];
    assert_close_but(
        "legless bull",
        &given,
        &with_floor,
        &truth,
        0.005,
        &misses,
        &unobserved,
    );
    assert!(
        given
            .measurement
            .notes
            .iter()
            .any(|n| n.contains("front legs at the legs' junction")
                && n.contains("hind legs at the legs' junction")),
        "{:?}",
        given.measurement.notes
    );
    assert!(given.measurement.confidence < with_floor.measurement.confidence);
    // The same through the command line, as JSON on the last line.
    let ground = floor.map(|v| v.to_string()).join(",");
    let (ok, out, err) = scan_bin(&[
        path.to_str().context("utf-8")?,
        "--ground",
        &ground,
        "--json",
    ])?;
    assert!(ok, "{err}");
    let last = out.lines().last().context("output")?;
    for key in [
        "\"withers_height_m\":",
        "\"heart_girth_m\":",
        "\"confidence\":",
        "\"num_views\":1",
        "\"landmarks\":{",
        "\"ground\":\"given\"",
    ] {
        assert!(last.contains(key), "{key} in {last}");
    }
    Ok(())
}

#[test]
fn command_line_errors_name_the_problem() -> Result<()> {
    let dir = tmp()?;
    let d = dir.path();
    // A missing file.
    let missing = d.join("nope.pcd");
    let (ok, _, err) = scan_bin(&[missing.to_str().context("utf-8")?])?;
    assert!(!ok && err.contains("nope.pcd"), "{err}");
    // A cloud with bad pose files.
    let cloud = d.join("c.txt");
    std::fs::write(&cloud, "0 0 0\n1 0 0\n0 1 0\n")?;
    let c = cloud.to_str().context("utf-8")?;
    for (name, text, want) in [
        ("short.pose", "1 0 0 0 0 1 0 0 0 0 1 0", "holds 12 numbers"),
        (
            "scaled.pose",
            "2 0 0 0 0 1 0 0 0 0 1 0 0 0 0 1",
            "not orthonormal",
        ),
        (
            "mirror.pose",
            "1 0 0 0 0 -1 0 0 0 0 1 0 0 0 0 1",
            "determinant",
        ),
    ] {
        let pose = d.join(name);
        std::fs::write(&pose, text)?;
        let arg = format!("{c}@{}", pose.display());
        let (ok, _, err) = scan_bin(&[&arg])?;
        assert!(!ok && err.contains(name) && err.contains(want), "{err}");
    }
    // Unknown parameters are refused by name; bad options and hints too.
    let (ok, _, err) = scan_bin(&[c, "--ros-args", "-p", "voxel_grid.leafsize:=0.02"])?;
    assert!(!ok && err.contains("voxel_grid.leafsize"), "{err}");
    let (ok, _, err) = scan_bin(&[c, "--ros-args", "-p", "measure.slice_m:=-1.0"])?;
    assert!(!ok && err.contains("measure.slice_m"), "{err}");
    let (ok, _, err) = scan_bin(&[c, "--up", "0,1"])?;
    assert!(!ok && err.contains("--up"), "{err}");
    let (ok, _, err) = scan_bin(&[c, "--species", "goat"])?;
    assert!(!ok && err.contains("goat"), "{err}");
    let (ok, _, err) = scan_bin(&[c, "--mesh", "out.txt"])?;
    assert!(
        !ok && err.contains("--mesh out.txt") && err.contains(".ply"),
        "{err}"
    );
    // No animal: a floor and a wall only.
    let mut planes = String::new();
    for i in 0..60 {
        for j in 0..60 {
            let (u, v) = (i as f64 * 0.03, j as f64 * 0.03);
            planes.push_str(&format!("{u} {v} 0\n{u} 2.0 {v}\n"));
        }
    }
    let empty = d.join("planes.txt");
    std::fs::write(&empty, planes)?;
    let (ok, _, err) = scan_bin(&[empty.to_str().context("utf-8")?])?;
    assert!(!ok && err.contains("no animal found"), "{err}");
    // --help lists the parameters and says how NaN is printed.
    let (ok, out, _) = scan_bin(&["--help"])?;
    assert!(ok && out.contains("hooves.min_legs") && out.contains("`null` in JSON"));
    Ok(())
}

/// One camera frame of a sheep with a square bale nearer the camera, larger than the
/// sheep: written as a PCD + pose file (barn frame as world) with the barn-frame scene.
fn sheep_behind_a_bale(dir: &Path) -> Result<(ScanInput, livestock_perception::camera::Scene)> {
    use livestock_perception::accuracy::case_of;
    use livestock_perception::camera::barn::add_styled_animal;
    use livestock_perception::camera::{
        CameraModel, Pose, Renderer, Scene, SensorModel, Shape, Species as Sp, Trunk, Vec3,
    };
    let case = case_of(Sp::Sheep, Trunk::Loft, 97_300, 0);
    let mut scene = Scene::new();
    scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
    add_styled_animal(
        &mut scene,
        Sp::Sheep,
        &case.dims,
        &case.style,
        &case.placement,
    );
    scene.add(
        Shape::aabb(Vec3::new(1.0, -1.7, 0.0), Vec3::new(2.2, -1.0, 1.0)),
        Label::Bale,
    );
    let pose = Pose::from_yaw_pitch_roll(Vec3::new(0.5, -3.0, 1.2), 90.0, 10.0, 0.0);
    let cloud = Renderer::new(CameraModel::o3d303())
        .render(&scene, &pose, &SensorModel::default(), 7)
        .into_cloud()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let path = dir.join("sheep_bale.pcd");
    let pose_path = dir.join("sheep_bale.pose");
    write_cloud(&path, &cloud)?;
    std::fs::write(
        &pose_path,
        pose_text(&Rigid {
            rotation: pose.rotation,
            translation: pose.position,
        }),
    )?;
    Ok((
        ScanInput {
            cloud: path,
            pose: Some(pose_path),
        },
        scene,
    ))
}

#[test]
fn with_a_larger_object_beside_it_the_classifier_picks_the_animal() -> Result<()> {
    let dir = tmp()?;
    let (input, scene) = sheep_behind_a_bale(dir.path())?;
    let animal_share = |r: &ScanResult| -> f64 {
        let g = &r.grounded;
        let on_animal = g
            .animal
            .iter()
            .filter(|p| {
                let w = g.world_from_ground.apply(&Vector3::new(
                    f64::from(p[0]),
                    f64::from(p[1]),
                    f64::from(p[2]),
                ));
                scene
                    .distance(&w)
                    .is_some_and(|(_, i)| scene.objects()[i].label.is_animal())
            })
            .count();
        on_animal as f64 / g.animal.len().max(1) as f64
    };
    let inputs = std::slice::from_ref(&input);
    // Bypassing the classifier, the largest thick cluster is the bale.
    let mut params = ScanParams {
        pick: livestock_perception::classify::pick::Pick::Largest,
        ..ScanParams::default()
    };
    let largest = scan_files(inputs, Species::Sheep, GroundHint::None, &params)?;
    assert!(
        animal_share(&largest) < 0.5,
        "the largest cluster is the bale: {:.2} of its points on the sheep",
        animal_share(&largest)
    );
    params.pick = livestock_perception::classify::pick::Pick::Classifier;
    let r = scan_files(inputs, Species::Sheep, GroundHint::None, &params)?;
    assert!(
        animal_share(&r) > 0.95,
        "the classifier's pick is the sheep: {:.2} of its points on it; notes {:?}",
        animal_share(&r),
        r.grounded.notes
    );
    assert!(
        r.grounded
            .notes
            .iter()
            .any(|n| n.contains("accepted by the classifier")),
        "{:?}",
        r.grounded.notes
    );
    Ok(())
}

/// Species, build, seed and extra simulator parameters of one table animal.
type TableAnimal = (
    &'static str,
    &'static str,
    i64,
    Vec<(&'static str, &'static str)>,
);

/// The animals of the floorless and legless tables: species, build, seed, extra
/// simulator parameters.
fn table_animals() -> Vec<TableAnimal> {
    let cow = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/animals/dairy_cow.ply"
    );
    vec![
        ("cattle", "bull", 4, vec![]),
        ("cattle", "cow", 7, vec![]),
        ("sheep", "ram", 6, vec![]),
        ("sheep", "lamb", 8, vec![]),
        ("sheep", "ewe", 5, vec![]),
        ("cattle", "", 3, vec![("animal.mesh", cow)]),
    ]
}

/// Prints, per animal and frame, each dimension's distance (percentage points of the
/// truth) from the floor measurement: floorless (legs kept, ground from the hooves) and
/// legless (ground given). `cargo test --release --test scan floorless_table -- --ignored --nocapture`
#[test]
#[ignore = "a table, not a check: the checks are the floorless_* and no_legs_* tests"]
fn floorless_table() -> Result<()> {
    let params = ScanParams::default();
    for (species, build, seed, extra) in table_animals() {
        let sp: Species = species.parse().map_err(anyhow::Error::msg)?;
        let name = if build.is_empty() { "mesh cow" } else { build };
        let (views, truth) = rig_with(species, build, seed, &extra)?;
        let dir = tmp()?;
        let with_floor = floored(dir.path(), &views, sp, &params)?;
        let show = |label: &str, r: &Result<ScanResult, _>| match r {
            Ok(r) => {
                let r: &ScanResult = r;
                let cells: Vec<String> = dims(&r.body_size())
                    .into_iter()
                    .zip(dims(&with_floor.body_size()))
                    .zip(truth_dims(&truth))
                    .map(|(((n, a), (_, b)), t)| {
                        format!("{}={:+.2}", &n[..n.len() - 2], 100.0 * (a - b) / t)
                    })
                    .collect();
                println!(
                    "{name} {label}: {} conf {:.2}: {}",
                    r.grounded.source.name(),
                    r.measurement.confidence,
                    cells.join(" ")
                );
                if std::env::var_os("FLOORLESS_NOTES").is_some() {
                    for n in &r.measurement.notes {
                        println!("    {n}");
                    }
                }
            }
            Err(e) => println!("{name} {label}: {e}"),
        };
        let cells: Vec<String> = dims(&with_floor.body_size())
            .into_iter()
            .zip(truth_dims(&truth))
            .map(|((n, a), t)| format!("{}={:+.2}", &n[..n.len() - 2], 100.0 * (a - t) / t))
            .collect();
        println!("{name} floor - truth: {}", cells.join(" "));

        let barn = fused(&views, &Rigid::identity(), Label::is_animal);
        let c = barn
            .iter()
            .map(|p| Vector3::new(p[0], p[1], p[2]))
            .sum::<Vector3<f64>>()
            / barn.len().max(1) as f64;
        for (k, w) in [
            z_down(),
            random_rigid(41),
            random_rigid(42),
            random_rigid(43),
        ]
        .iter()
        .enumerate()
        {
            let pts = fused(&views, w, Label::is_animal);
            let points: Vec<[f32; 3]> = pts.iter().map(|p| p.map(|v| v as f32)).collect();
            let r = scan_points(&points, 1, sp, GroundHint::None, &params);
            show(&format!("floorless {k}"), &r);
            if let Ok(r) = &r {
                let (angle, _) = plane_error(r.grounded.plane_world, world_floor(w));
                // The found ground in the barn frame (the animal faces +x): its pitch
                // (positive: it rises towards the head) and roll, and its height under the
                // animal's centroid.
                let b = w.inverse().apply_plane(r.grounded.plane_world);
                let z = -(b[3] + b[0] * c.x + b[1] * c.y) / b[2];
                println!(
                    "    ground {angle:.3} deg (pitch {:+.3}, roll {:+.3}), {:+.1} mm at the animal's centroid",
                    (-b[0]).atan2(b[2]).to_degrees(),
                    b[1].atan2(b[2]).to_degrees(),
                    1e3 * z
                );
            }
            let pts = fused(&views, w, |l| l.is_animal() && l != Label::Leg);
            let points: Vec<[f32; 3]> = pts.iter().map(|p| p.map(|v| v as f32)).collect();
            let r = scan_points(&points, 1, sp, GroundHint::Plane(world_floor(w)), &params);
            show(&format!("legless {k}"), &r);
        }
    }
    Ok(())
}
