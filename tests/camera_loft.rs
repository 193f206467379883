//! Animals built another way than the three ellipsoids: the loft trunk family, mesh
//! animals from PLY/OBJ files with a sidecar, the head postures. Truth against analytic
//! values (a lofted cylinder, a mesh sphere and box) and against values computed
//! independently of the ray casting (the mesh cut by a plane, the highest vertex),
//! clear errors for bad files, determinism.

use livestock_perception::camera::barn::{
    barn_with_styled_animal, AnimalDims, AnimalStyle, Placement, Species, Trunk,
};
use livestock_perception::camera::driver;
use livestock_perception::camera::loft::{self, tessellate, Station};
use livestock_perception::camera::mesh::{self, MeshFile, TriMesh};
use livestock_perception::camera::mesh_animal::{add_mesh_animal, MeshAnimal, Sidecar};
use livestock_perception::camera::truth::{
    hull_perimeter, measure, Body, BodyFrame, Landmarks, Truth,
};
use livestock_perception::camera::{Frame, Label, Scene, Shape, Simulator, Vec3};
use livestock_perception::params::{ParamOverride, ParamValue, Params};
use std::f64::consts::PI;
use std::path::Path;
use std::sync::Arc;

fn rel(got: f64, want: f64) -> f64 {
    (got - want).abs() / want.abs()
}

/// A scene of a floor and `trunk` (all Torso) placed by `frame`, with `landmarks`.
fn trunk_body(trunk: TriMesh, frame: BodyFrame, landmarks: Landmarks) -> (Scene, Body) {
    let mut scene = Scene::new();
    scene.add(Shape::plane(Vec3::z(), Vec3::zeros()), Label::Floor);
    let rotation = livestock_perception::camera::shapes::rot_z(frame.yaw_deg);
    let i = scene.add(
        Shape::mesh(Arc::new(trunk), rotation, frame.origin),
        Label::Torso,
    );
    let body = Body {
        species: Species::Cattle,
        frame,
        landmarks,
        parts: vec![i],
    };
    (scene, body)
}

fn fields(t: &Truth) -> [f64; 8] {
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

#[test]
fn a_lofted_cylinder_measures_as_its_polygon() {
    // A loft of 9 equal circles of radius r along x from -1 to 1, axis 1 m up: every
    // section is the regular m-gon of circumradius r, flat ends.
    let (r, zc, m) = (0.35, 1.0, 96);
    let stations: Vec<Station> = (0..9)
        .map(|i| Station {
            x: -1.0 + 0.25 * f64::from(i),
            zc,
            a: r,
            b_up: r,
            b_down: r,
            n_up: 2.0,
            n_down: 2.0,
        })
        .collect();
    let cyl = tessellate(&stations, m).expect("mesh");
    let lm = Landmarks {
        withers_x: 0.1,
        hip_x: -0.4,
        girth_x: 0.3,
        shoulder_z: zc,
        pin_z: zc,
        region_half_length: 0.1,
        region_half_width: 0.1,
    };
    for (yaw, origin) in [(0.0, Vec3::zeros()), (33.0, Vec3::new(0.4, -0.7, 0.0))] {
        let frame = BodyFrame {
            origin,
            yaw_deg: yaw,
        };
        let (scene, body) = trunk_body(cyl.clone(), frame, lm);
        let t = measure(&scene, &body).expect("measures");
        let polygon = 2.0 * m as f64 * r * (PI / m as f64).sin();
        let err = rel(t.heart_girth, polygon);
        println!(
            "lofted cylinder (yaw {yaw}): girth {} vs polygon {polygon} (rel {err:e}), 2 pi r {}",
            t.heart_girth,
            2.0 * PI * r
        );
        assert!(err < 3e-5, "girth {err}");
        assert!(rel(t.heart_girth, 2.0 * PI * r) < 1e-3);
        for h in [t.withers_height, t.hip_height, t.back_height] {
            assert!((h - (zc + r)).abs() < 1e-9, "height {h}");
        }
        assert!((t.chest_width - 2.0 * r).abs() < 1e-9, "{}", t.chest_width);
        assert!((t.rump_width - 2.0 * r).abs() < 1e-9);
        assert!((t.chest_depth - 2.0 * r).abs() < 1e-9);
        assert!((t.body_length - 2.0).abs() < 1e-9, "{}", t.body_length);
    }
}

/// The truth of the loft trunk against the same mesh measured without rays: the
/// section perimeter from the triangles the girth plane cuts, widths from the cut
/// points, heights from the highest vertex of the ridge in each region.
#[test]
fn loft_trunk_truth_matches_the_mesh_cut_by_planes() {
    for species in Species::ALL {
        let dims = AnimalDims::of(species);
        let (trunk, lm) = loft::animal_trunk(species, &dims).expect("trunk");
        let frame = BodyFrame {
            origin: Vec3::zeros(),
            yaw_deg: 0.0,
        };
        let (scene, body) = trunk_body(trunk.clone(), frame, lm);
        let t = measure(&scene, &body).expect("measures");
        let (y, z) = (Vec3::y(), Vec3::z());
        let cut = trunk.plane_section(&Vec3::x(), lm.girth_x, &y, &z);
        let want = hull_perimeter(&cut);
        let err = rel(t.heart_girth, want);
        println!(
            "{species} loft: girth {} vs cut {want} (rel {err:e})",
            t.heart_girth
        );
        assert!(err < 3e-5, "{species}: girth {err}");
        let span = |pts: &[[f64; 2]], k: usize| {
            let lo = pts.iter().map(|p| p[k]).fold(f64::INFINITY, f64::min);
            let hi = pts.iter().map(|p| p[k]).fold(f64::NEG_INFINITY, f64::max);
            (lo, hi)
        };
        let (lo_y, hi_y) = span(&cut, 0);
        assert!((t.chest_width - (hi_y - lo_y)).abs() < 1e-6, "{species}");
        let (lo_z, _) = span(&cut, 1);
        assert!((t.withers_height - t.chest_depth - lo_z).abs() < 1e-6);
        let rump = trunk.plane_section(&Vec3::x(), lm.hip_x, &y, &z);
        let (lo_y, hi_y) = span(&rump, 0);
        assert!((t.rump_width - (hi_y - lo_y)).abs() < 1e-6, "{species}");
        // The highest vertex over each region (the hump and the hips peak inside their
        // regions, so the piecewise-linear surface peaks at a vertex).
        let top = |x0: f64| {
            trunk
                .vertices()
                .iter()
                .filter(|v| {
                    (v.x - x0).abs() <= lm.region_half_length && v.y.abs() <= lm.region_half_width
                })
                .map(|v| v.z)
                .fold(f64::NEG_INFINITY, f64::max)
        };
        assert!(
            (t.withers_height - top(lm.withers_x)).abs() < 1e-7,
            "{species}"
        );
        assert!((t.hip_height - top(lm.hip_x)).abs() < 1e-7, "{species}");
        // The tips: the front and rear ends of the loft, straight.
        let (lo, hi) = trunk.bounds();
        let rise = lm.shoulder_z - lm.pin_z;
        let want = (hi.x - lo.x).hypot(rise);
        assert!(
            rel(t.body_length, want) < 1e-9,
            "{} vs {want}",
            t.body_length
        );
    }
}

#[test]
fn loft_animals_of_every_build_are_plausible_placed_anywhere_and_scale() {
    let loft = AnimalStyle {
        trunk: Trunk::Loft,
        ..AnimalStyle::default()
    };
    for species in Species::ALL {
        for build in AnimalDims::presets(species) {
            let dims = AnimalDims::preset(species, build).expect("build");
            let truth = |dims: &AnimalDims, p: &Placement| {
                let (scene, body) = barn_with_styled_animal(species, dims, &loft, p);
                measure(&scene, &body).expect("measures")
            };
            let t = truth(&dims, &Placement::default());
            // The hump and the hips are the model's heights (to the tessellation).
            assert!(rel(t.withers_height, dims.withers_height) < 1e-4, "{build}");
            assert!(rel(t.hip_height, dims.hip_height) < 1e-4, "{build}");
            assert!(t.back_height < t.withers_height && t.back_height < t.hip_height);
            assert!(t.chest_width < dims.body_width && t.chest_width > 0.8 * dims.body_width);
            assert!(rel(t.rump_width, dims.rump_width) < 1e-3, "{build}");
            assert!(t.body_length > dims.body_length && t.body_length < 1.15 * dims.body_length);
            assert!(t.chest_depth > 0.9 * dims.body_depth && t.chest_depth < 1.1 * dims.body_depth);
            let moved = truth(
                &dims,
                &Placement {
                    x: 0.6,
                    y: -0.2,
                    yaw_deg: -41.0,
                },
            );
            for (a, b) in fields(&t).iter().zip(fields(&moved)) {
                assert!((a - b).abs() < 1e-6 * a, "{build}: {a} vs {b}");
            }
            let big = truth(&dims.scaled(1.5), &Placement::default());
            for (a, b) in fields(&t).iter().zip(fields(&big)) {
                assert!((1.5 * a - b).abs() < 1e-6 * a, "{build}: {a} vs {b}");
            }
        }
        // Another family: not the ellipsoid trunk's numbers.
        let dims = AnimalDims::of(species);
        let (s, b) = barn_with_styled_animal(
            species,
            &dims,
            &AnimalStyle::default(),
            &Placement::default(),
        );
        let e = measure(&s, &b).expect("measures");
        let (s, b) = barn_with_styled_animal(species, &dims, &loft, &Placement::default());
        let l = measure(&s, &b).expect("measures");
        assert!(
            rel(l.heart_girth, e.heart_girth) > 0.01,
            "{} {}",
            l.heart_girth,
            e.heart_girth
        );
        assert!(rel(l.body_length, e.body_length) > 0.01);
    }
}

#[test]
fn head_postures_change_the_scene_not_the_truth() {
    let species = Species::Cattle;
    let dims = AnimalDims::of(species);
    for trunk in Trunk::ALL {
        let plain = AnimalStyle {
            trunk,
            ..AnimalStyle::default()
        };
        let (s0, b0) = barn_with_styled_animal(species, &dims, &plain, &Placement::default());
        let t0 = measure(&s0, &b0).expect("measures");
        let count = |s: &Scene, l: Label| s.objects().iter().filter(|o| o.label == l).count();
        let none = AnimalStyle {
            head: false,
            ..plain
        };
        let (s1, b1) = barn_with_styled_animal(species, &dims, &none, &Placement::default());
        assert_eq!(count(&s1, Label::Head) + count(&s1, Label::Neck), 0);
        assert_eq!(count(&s0, Label::Head) + count(&s0, Label::Neck), 2);
        assert_eq!(measure(&s1, &b1).expect("measures"), t0);
        let turned = AnimalStyle {
            head_yaw_deg: 45.0,
            ..plain
        };
        let (s2, b2) = barn_with_styled_animal(species, &dims, &turned, &Placement::default());
        assert_eq!(measure(&s2, &b2).expect("measures"), t0);
        // The head moved to the animal's left (+y) and stayed as far from the neck base.
        let centre = |s: &Scene| match &s
            .objects()
            .iter()
            .find(|o| o.label == Label::Head)
            .expect("head")
            .shape
        {
            Shape::Ellipsoid { center, .. } => *center,
            other => panic!("head is an ellipsoid, not {other:?}"),
        };
        let (c0, c2) = (centre(&s0), centre(&s2));
        assert!(c2.y > 0.3 && c0.y == 0.0, "{c2:?}");
        let base = Vec3::new(0.36 * dims.body_length, 0.0, c0.z);
        assert!(((c2 - base).norm() - (c0 - base).norm()).abs() < 1e-9);
    }
}

const CUBE_OBJ: &str = "v -1 -0.3 0.6\nv 1 -0.3 0.6\nv 1 0.3 0.6\nv -1 0.3 0.6\n\
    v -1 -0.3 1.3\nv 1 -0.3 1.3\nv 1 0.3 1.3\nv -1 0.3 1.3\ng body\n\
    f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n\
    f 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

const BOX_SIDECAR: &str = concat!(
    "species: cattle\n",
    "frame:\n",
    "  origin: [0, 0, 0]\n",
    "  forward: [1, 0, 0]\n",
    "  up: [0, 0, 1]\n",
    "landmarks:\n",
    "  withers_x: 0.1\n",
    "  hip_x: -0.5\n",
    "  girth_x: 0.5\n",
    "  shoulder_z: 1.0\n",
    "  pin_z: 1.0\n",
    "  region_half_length: 0.1\n",
    "  region_half_width: 0.1\n",
    "parts:\n",
    "  trunk: all\n",
);

#[test]
fn mesh_box_and_sphere_animals_measure_exactly() {
    let dir = tempfile::tempdir().expect("temp dir");
    // A 2.0 x 0.6 x 0.7 box in centimetres, turned: the sidecar's frame undoes it.
    let file = mesh::parse_obj(CUBE_OBJ.as_bytes()).expect("box");
    let turned = MeshFile {
        vertices: file
            .vertices
            .iter()
            .map(|v| Vec3::new(-v.y * 100.0 + 5.0, v.x * 100.0, v.z * 100.0))
            .collect(),
        ..file.clone()
    };
    let obj = dir.path().join("box.obj");
    std::fs::write(&obj, mesh::write_obj(&turned)).expect("write");
    std::fs::write(
        dir.path().join("box.animal.yaml"),
        BOX_SIDECAR
            .replace("origin: [0, 0, 0]", "origin: [5, 0, 0]")
            .replace("forward: [1, 0, 0]", "forward: [0, 1, 0]")
            .replace("species: cattle\n", "species: cattle\nunit_m: 0.01\n"),
    )
    .expect("write");
    let animal = MeshAnimal::load(&obj).expect("loads");
    let mut scene = Scene::new();
    let body = add_mesh_animal(
        &mut scene,
        Species::Cattle,
        &animal,
        &Placement {
            x: 1.0,
            y: 0.5,
            yaw_deg: 20.0,
        },
    );
    let t = measure(&scene, &body).expect("measures");
    for h in [t.withers_height, t.hip_height, t.back_height] {
        assert!((h - 1.3).abs() < 1e-9, "{h}");
    }
    assert!((t.chest_depth - 0.7).abs() < 1e-9);
    assert!((t.chest_width - 0.6).abs() < 1e-9);
    assert!((t.body_length - 2.0).abs() < 1e-9);
    assert!(rel(t.heart_girth, 2.6) < 1e-3, "{}", t.heart_girth);

    // A UV sphere (binary PLY): the section by x = 0 is two meridians, 2 rings chords.
    let (r, rings) = (0.45, 40);
    let sphere = mesh::uv_sphere(Vec3::new(0.0, 0.0, 1.0), r, rings, 64);
    let file = MeshFile {
        vertices: sphere.vertices().to_vec(),
        triangles: sphere.triangles().to_vec(),
        parts: vec![0; sphere.triangles().len()],
        part_names: vec!["ball".into()],
    };
    let ply = dir.path().join("ball.ply");
    std::fs::write(&ply, mesh::write_ply(&file, "a ball")).expect("write");
    std::fs::write(
        dir.path().join("ball.animal.yaml"),
        BOX_SIDECAR
            .replace("girth_x: 0.5", "girth_x: 0.0")
            .replace("hip_x: -0.5", "hip_x: 0.0")
            .replace("withers_x: 0.1", "withers_x: 0.0")
            .replace("trunk: all", "trunk: [ball]"),
    )
    .expect("write");
    let animal = MeshAnimal::load(&ply).expect("loads");
    let mut scene = Scene::new();
    let body = add_mesh_animal(&mut scene, Species::Cattle, &animal, &Placement::default());
    let t = measure(&scene, &body).expect("measures");
    // The hull of 4096 ray hits cuts the polygon's 80 corners by ~1e-5 in all; the
    // float32 vertices are within 1e-7 of the f64 sphere.
    let meridians = 2.0 * rings as f64 * 2.0 * r * (PI / (2.0 * rings as f64)).sin();
    assert!(
        rel(t.heart_girth, meridians) < 3e-5,
        "{} vs {meridians}",
        t.heart_girth
    );
    assert!((t.withers_height - (1.0 + r)).abs() < 1e-6);
    // Along the equator (a ring of vertices) at the centre height: the diameter.
    assert!((t.body_length - 2.0 * r).abs() < 1e-6, "{}", t.body_length);
}

/// A landmark the animal's own neck covers is no truth: the box trunk's front at the
/// shoulder height lies inside a ball of a neck, and the truth says so (as the first
/// dairy cow mesh, whose neck covered its chest's front, should have been told).
#[test]
fn a_landmark_inside_another_part_is_refused() {
    let dir = tempfile::tempdir().expect("temp dir");
    let cube = mesh::parse_obj(CUBE_OBJ.as_bytes()).expect("box");
    let ball = |r: f64| mesh::uv_sphere(Vec3::new(1.0, 0.0, 1.0), r, 16, 32);
    let with_neck = |r: f64| {
        let neck = ball(r);
        let n = cube.vertices.len() as u32;
        let mut file = cube.clone();
        file.vertices.extend(neck.vertices().iter().copied());
        file.triangles
            .extend(neck.triangles().iter().map(|t| t.map(|i| i + n)));
        file.parts.resize(file.triangles.len(), 1);
        file.part_names.push("neck".into());
        file
    };
    let sidecar = BOX_SIDECAR.replace("  trunk: all\n", "  trunk: [body]\n  neck: [neck]\n");
    let truth_of = |r: f64| {
        let obj = dir.path().join("necked.obj");
        std::fs::write(&obj, mesh::write_obj(&with_neck(r))).expect("write");
        std::fs::write(dir.path().join("necked.animal.yaml"), &sidecar).expect("write");
        let animal = MeshAnimal::load(&obj).expect("loads");
        let mut scene = Scene::new();
        let body = add_mesh_animal(&mut scene, Species::Cattle, &animal, &Placement::default());
        measure(&scene, &body)
    };
    let e = truth_of(0.2).expect_err("covered").to_string();
    assert!(
        e.contains("point of shoulder") && e.contains("inside the animal's neck"),
        "{e}"
    );
    // A neck that only touches the front (its surface within the tolerance) is fine.
    let t = truth_of(0.004).expect("measures");
    assert!((t.body_length - 2.0).abs() < 1e-9, "{}", t.body_length);
}

#[test]
fn the_committed_dairy_cow_is_reproducible_and_measures() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/animals");
    let (file, sidecar) = loft::dairy_cow().expect("builds");
    let ply = mesh::write_ply(
        &file,
        "livestock_perception dairy cow mesh animal (make_mesh_animal), metres, body frame\n\
         x forward, y left, z up, floor z = 0; landmarks in dairy_cow.animal.yaml",
    );
    assert!(
        std::fs::read(dir.join("dairy_cow.ply")).expect("committed") == ply,
        "tests/data/animals/dairy_cow.ply is stale: make_mesh_animal --output-dir tests/data/animals"
    );
    assert_eq!(
        std::fs::read_to_string(dir.join("dairy_cow.animal.yaml")).expect("committed"),
        sidecar
    );
    assert!(ply.len() < 400_000, "{} bytes", ply.len());
    let animal = MeshAnimal::load(&dir.join("dairy_cow.ply")).expect("loads");
    assert_eq!(animal.species, Some(Species::Cattle));
    let labels: Vec<Label> = animal.parts.iter().map(|p| p.0).collect();
    assert_eq!(labels, [Label::Torso, Label::Head, Label::Neck, Label::Leg]);
    let mut scene = Scene::new();
    let body = add_mesh_animal(&mut scene, Species::Cattle, &animal, &Placement::default());
    let t = measure(&scene, &body).expect("measures");
    println!("dairy cow: {t:?}");
    let d = loft::dairy_cow_dims();
    assert!(
        rel(t.withers_height, d.withers_height) < 1e-4,
        "{}",
        t.withers_height
    );
    assert!(rel(t.hip_height, d.hip_height) < 1e-4, "{}", t.hip_height);
    // Its trunk cut by the girth plane, without rays.
    let trunk = &animal.parts[0].1;
    let cut = trunk.plane_section(&Vec3::x(), animal.landmarks.girth_x, &Vec3::y(), &Vec3::z());
    assert!(rel(t.heart_girth, hull_perimeter(&cut)) < 3e-5);
    // The legs stand on the floor.
    let legs = &animal.parts[3].1;
    let lowest = legs
        .vertices()
        .iter()
        .map(|v| v.z)
        .fold(f64::INFINITY, f64::min);
    assert!(lowest.abs() < 1e-6, "{lowest}");
    // The OBJ form of the same file reads back to the same mesh.
    let back = mesh::parse_obj(mesh::write_obj(&file).as_bytes()).expect("obj");
    assert_eq!(back.triangles, file.triangles);
    assert_eq!(back.part_names, file.part_names);
}

#[test]
fn bad_mesh_animals_name_the_problem() {
    let dir = tempfile::tempdir().expect("temp dir");
    let obj = dir.path().join("cow.obj");
    let parts = "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\ng trunk\nf 1 2 3\nf 1 2 4\ng tail\nf 2 3 4\n";
    std::fs::write(&obj, parts).expect("write");
    let load = |sidecar: Option<&str>| {
        let side = dir.path().join("cow.animal.yaml");
        match sidecar {
            Some(s) => std::fs::write(&side, s).expect("write"),
            None => {
                let _ = std::fs::remove_file(&side);
            }
        }
        MeshAnimal::load(&obj).expect_err("refused").to_string()
    };
    let e = load(None);
    assert!(
        e.contains("cow.animal.yaml") && e.contains("landmarks"),
        "{e}"
    );
    let with_parts = |p: &str| BOX_SIDECAR.replace("  trunk: all\n", p);
    let e = load(Some(&with_parts("  trunk: [trunk]\n")));
    assert!(e.contains("part 'tail'") && e.contains("in no list"), "{e}");
    let e = load(Some(&with_parts("  trunk: [trunk]\n  legs: [tail, leg]\n")));
    assert!(e.contains("'leg'") && e.contains("trunk, tail"), "{e}");
    let e = load(Some(&with_parts(
        "  trunk: [trunk, tail]\n  legs: [tail]\n",
    )));
    assert!(e.contains("'tail' is listed twice"), "{e}");
    let e = load(Some(&with_parts("  trunk: all\n  head: [tail]\n")));
    assert!(e.contains("'parts.trunk: all'"), "{e}");
    let e = load(Some(&BOX_SIDECAR.replace("  girth_x: 0.5\n", "")));
    assert!(e.contains("'landmarks.girth_x' is missing"), "{e}");
    let e = load(Some(&BOX_SIDECAR.replace("up: [0, 0, 1]", "up: [2, 0, 0]")));
    assert!(e.contains("not parallel"), "{e}");
    let e = load(Some(
        &BOX_SIDECAR.replace("species: cattle", "species: horse"),
    ));
    assert!(e.contains("'species'") && e.contains("horse"), "{e}");
    let e = load(Some(&format!("{BOX_SIDECAR}colour: brown\n")));
    assert!(e.contains("unknown key 'colour'"), "{e}");
    let e = load(Some("[1, 2"));
    assert!(e.contains("not YAML"), "{e}");
    assert!(Sidecar::parse(BOX_SIDECAR).is_ok());
    // Mesh file errors carry the path.
    std::fs::write(&obj, "v 0 0 0\nf 1 2 3\n").expect("write");
    let e = load(Some(BOX_SIDECAR));
    assert!(
        e.contains("cow.obj") && e.contains("line 2") && e.contains("vertex 1"),
        "{e}"
    );
    let e = MeshAnimal::load(&dir.path().join("cow.stl"))
        .expect_err("format")
        .to_string();
    assert!(e.contains("unknown mesh format"), "{e}");
    let e = MeshAnimal::load(&dir.path().join("none.ply"))
        .expect_err("missing")
        .to_string();
    assert!(e.contains("none.ply"), "{e}");
}

/// The driver's simulator from parameter overrides.
fn simulator(overrides: &[(&str, &str)]) -> Result<Simulator, String> {
    let o: Vec<ParamOverride> = overrides
        .iter()
        .map(|(name, value)| ParamOverride {
            node: None,
            name: (*name).into(),
            value: ParamValue::parse(value).expect("parses"),
        })
        .collect();
    let params = Params::resolve(
        &driver::info().params,
        "/barn/camera_driver",
        "camera_driver",
        &[],
        &o,
    )
    .map_err(|e| e.to_string())?;
    let config = driver::sim_config(&params).map_err(|e| e.to_string())?;
    Ok(Simulator::new(config))
}

fn bits(f: Frame) -> Vec<u32> {
    f.points.iter().flatten().map(|v| v.to_bits()).collect()
}

#[test]
fn driver_renders_loft_and_mesh_animals_deterministically() {
    let cow = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/animals/dairy_cow.ply"
    );
    for case in [
        vec![("animal.trunk", "loft"), ("species", "sheep")],
        vec![("animal.mesh", cow), ("animal.variation", "0.05")],
        vec![("animal.mesh", cow), ("animal.head", "none")],
    ] {
        let with_seed = |seed: &str| {
            let mut c = case.clone();
            c.push(("seed", seed));
            simulator(&c).expect("builds")
        };
        let (a, b, other) = (with_seed("3"), with_seed("3"), with_seed("4"));
        assert_eq!(bits(a.frame(1)), bits(b.frame(1)), "{case:?}");
        assert_ne!(bits(a.frame(1)), bits(other.frame(1)), "{case:?}");
        // The animal fills a good part of the frame (a sheep at 2.2 m about 2000
        // pixels, a cow over 8000); its truth measures.
        let f = a.frame(0);
        let body = a.body().expect("animal");
        let seen = f
            .objects
            .iter()
            .filter(|&&o| body.parts.contains(&(o as usize)))
            .count();
        assert!(seen > 1500, "{case:?}: {seen} animal pixels");
        let t = a.truth(0).expect("animal").expect("measures");
        assert!(
            t.withers_height > 0.5 && t.heart_girth > 1.0,
            "{case:?}: {t:?}"
        );
    }
    // The seeded variation stretches the mesh: another animal, other truth.
    let plain = simulator(&[("animal.mesh", cow)]).expect("builds");
    let varied = simulator(&[("animal.mesh", cow), ("animal.variation", "0.05")]).expect("builds");
    let (t0, t1) = (
        plain.truth(0).expect("animal").expect("measures"),
        varied.truth(0).expect("animal").expect("measures"),
    );
    assert!(rel(t1.heart_girth, t0.heart_girth) > 1e-3);
    // Walking: the mesh moves rigidly, its truth stays.
    let walking = simulator(&[
        ("animal.mesh", cow),
        ("animal.speed_mps", "1.0"),
        ("rate_hz", "10.0"),
    ])
    .expect("builds");
    let (w0, w5) = (
        walking.truth(0).expect("animal").expect("measures"),
        walking.truth(5).expect("animal").expect("measures"),
    );
    assert!((w5.withers.x - w0.withers.x - 0.5).abs() < 1e-9);
    assert!((w5.heart_girth - w0.heart_girth).abs() < 1e-9);
}

#[test]
fn driver_refuses_what_a_mesh_animal_cannot_do() {
    let cow = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/animals/dairy_cow.ply"
    );
    for (name, value, says) in [
        ("animal.build", "bull", "'animal.build'"),
        ("animal.trunk", "loft", "'animal.trunk'"),
        ("animal.head_yaw_deg", "20.0", "'animal.head_yaw_deg'"),
        ("animal.leg_spread", "0.1", "'animal.leg_spread'"),
        ("species", "sheep", "its sidecar says so"),
    ] {
        let e = simulator(&[("animal.mesh", cow), (name, value)]).expect_err("refused");
        assert!(e.contains(says), "{name}: {e}");
    }
    let e = simulator(&[("animal.mesh", "/nonexistent/cow.ply")]).expect_err("refused");
    assert!(
        e.contains("'animal.mesh'") && e.contains("/nonexistent/cow.ply"),
        "{e}"
    );
}
