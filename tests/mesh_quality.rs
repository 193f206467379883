//! Mesh quality on shapes with exact answers: a sphere and a cylinder sampled like a
//! scanner samples an animal (about 1 cm apart), meshed by greedy projection with the
//! default parameters, holes closed as the mesher closes them.
//!
//! Every mesh must be edge-manifold (no edge in more than two triangles), consistently
//! oriented, free of degenerate and repeated triangles, built only from input points
//! (every vertex is an input point, bit for bit) and lie on the surface (every triangle's
//! centroid within the chord sag of the exact surface); closed where the shape is closed,
//! with area and enclosed volume within 1% of exact.
//!
//! The cylinder is sampled on its side only: its two end rings are holes, closed by the
//! mesher's hole filling (`max_hole_edges` above the ring's size), which makes the flat
//! ends, so the enclosed volume is the cylinder's.

use livestock_perception::mesh::{
    build_mesh, delaunay_2_5d, greedy_projection, quality, Delaunay25Params, GreedyParams, Mesh,
    MeshError, MeshParams, Method,
};
use livestock_perception::normals::{estimate_normals, NormalParams};
use std::f64::consts::PI;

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
}

/// `n` points on a sphere of radius `r` at the origin (a Fibonacci lattice, each point
/// moved by up to `jitter` of the spacing along the surface), with exact outward normals.
fn sphere(n: usize, r: f64, jitter: f64) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let mut rng = Lcg(7);
    let golden = PI * (3.0 - 5f64.sqrt());
    let spacing = (4.0 * PI / n as f64).sqrt();
    let mut pts = Vec::with_capacity(n);
    let mut nrm = Vec::with_capacity(n);
    for i in 0..n {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let s = (1.0 - z * z).sqrt();
        let a = golden * i as f64;
        let mut d = [s * a.cos(), s * a.sin(), z];
        for c in &mut d {
            *c += (rng.next() - 0.5) * jitter * spacing;
        }
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let d = d.map(|c| c / len);
        pts.push(d.map(|c| (c * r) as f32));
        nrm.push(d.map(|c| c as f32));
    }
    (pts, nrm)
}

/// The side of a cylinder (axis z, radius `r`, from z = 0 to `h`): rings of `m` points,
/// every other ring turned by half a step, the first and last rings at the ends exactly.
fn cylinder(r: f64, h: f64, m: usize) -> (Vec<[f32; 3]>, Vec<[f32; 3]>) {
    let step = 2.0 * PI * r / m as f64;
    let rings = (h / (step * 0.866)).round() as usize + 1;
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    for j in 0..rings {
        let z = h * j as f64 / (rings - 1) as f64;
        let off = if j % 2 == 1 { 0.5 } else { 0.0 };
        for i in 0..m {
            let a = 2.0 * PI * (i as f64 + off) / m as f64;
            pts.push([(r * a.cos()) as f32, (r * a.sin()) as f32, z as f32]);
            nrm.push([a.cos() as f32, a.sin() as f32, 0.0]);
        }
    }
    (pts, nrm)
}

/// The mesher's defaults with hole filling up to `max_hole_edges`.
fn params(max_hole_edges: usize) -> MeshParams {
    MeshParams {
        max_hole_edges,
        ..MeshParams::default()
    }
}

/// Asserts the properties every mesh must have; `distance` is the exact surface's signed
/// distance, `sag` how far a chord may lie inside it.
fn assert_sound(mesh: &Mesh, points: &[[f32; 3]], distance: impl Fn([f64; 3]) -> f64, sag: f64) {
    let q = quality::check(mesh);
    assert!(q.is_clean(), "{q:?}");
    for (v, &s) in mesh.vertices.iter().zip(&mesh.source) {
        assert_eq!(
            v.map(f32::to_bits),
            points[s as usize].map(f32::to_bits),
            "vertex is input point {s}"
        );
    }
    for t in &mesh.triangles {
        let [a, b, c] = mesh.corners(t);
        let m = (a + b + c) / 3.0;
        let d = distance([m.x, m.y, m.z]);
        assert!(d.abs() <= sag, "centroid {m:?} is {d} m off the surface");
    }
}

fn relative(got: f64, exact: f64) -> f64 {
    (got - exact).abs() / exact
}

#[test]
fn sphere_is_closed_with_area_and_volume_within_one_percent() {
    let r = 0.3;
    let (pts, nrm) = sphere(8000, r, 0.0);
    let mesh = build_mesh(&pts, &nrm, &params(30)).expect("meshes");
    let sag = 0.03 * 0.03 / r; // a chord of 3 cm sags less than this
    assert_sound(
        &mesh,
        &pts,
        |p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r,
        sag,
    );
    let q = quality::check(&mesh);
    assert_eq!(q.boundary_loops, 0, "{q:?}");
    assert_eq!(mesh.vertices.len(), pts.len(), "every point is used");
    let area = mesh.area();
    let volume = mesh.signed_volume();
    assert!(relative(area, 4.0 * PI * r * r) < 0.01, "area {area}");
    assert!(
        relative(volume, 4.0 / 3.0 * PI * r.powi(3)) < 0.01,
        "volume {volume}"
    );
}

#[test]
fn jittered_sphere_with_estimated_normals_is_closed_too() {
    let r = 0.3;
    let (pts, _) = sphere(8000, r, 0.6);
    let normals =
        estimate_normals(&pts, &NormalParams { k: 20, radius: 0.0 }, [0.0; 3]).expect("normals");
    let nrm: Vec<[f32; 3]> = normals.iter().map(|n| n.normal).collect();
    let mesh = build_mesh(&pts, &nrm, &params(30)).expect("meshes");
    assert_sound(
        &mesh,
        &pts,
        |p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r,
        0.04 * 0.04 / r,
    );
    let q = quality::check(&mesh);
    assert_eq!(q.boundary_loops, 0, "{q:?}");
    // Normals flipped towards the centre: the mesh still faces outward (it is closed).
    assert!(relative(mesh.area(), 4.0 * PI * r * r) < 0.01);
    assert!(relative(mesh.signed_volume(), 4.0 / 3.0 * PI * r.powi(3)) < 0.01);
}

#[test]
fn cylinder_side_closed_at_its_ends_has_the_cylinders_area_and_volume() {
    let (r, h, m) = (0.25, 0.6, 160);
    let (pts, nrm) = cylinder(r, h, m);
    let open = build_mesh(&pts, &nrm, &params(0)).expect("meshes");
    let q = quality::check(&open);
    assert!(q.is_clean(), "{q:?}");
    assert_eq!(q.boundary_loops, 2, "the two end rings: {q:?}");
    let side = 2.0 * PI * r * h;
    assert!(relative(open.area(), side) < 0.01, "side {}", open.area());

    let closed = build_mesh(&pts, &nrm, &params(m)).expect("meshes");
    let dist = |p: [f64; 3]| {
        let radial = (p[0] * p[0] + p[1] * p[1]).sqrt() - r;
        let axial = (p[2] - h / 2.0).abs() - h / 2.0;
        // Inside: the larger (nearer) of the two; on an end cap radial < 0, axial = 0.
        radial.max(axial)
    };
    assert_sound(&closed, &pts, dist, 0.03 * 0.03 / r);
    let q = quality::check(&closed);
    assert_eq!(q.boundary_loops, 0, "{q:?}");
    let area = closed.area();
    let volume = closed.signed_volume();
    assert!(
        relative(area, side + 2.0 * PI * r * r) < 0.01,
        "area {area}"
    );
    assert!(relative(volume, PI * r * r * h) < 0.01, "volume {volume}");
}

#[test]
fn delaunay_2_5d_of_a_half_cylinder_seen_from_above_is_sound() {
    // The top half of a lying cylinder (axis x): a scan from above.
    let (r, len) = (0.2, 0.8);
    let mut pts = Vec::new();
    let mut nrm = Vec::new();
    for j in 0..=80 {
        for i in 0..=40 {
            let a = PI * (0.1 + 0.8 * i as f64 / 40.0);
            let x = len * j as f64 / 80.0;
            pts.push([x as f32, (r * a.cos()) as f32, (r * a.sin()) as f32]);
            nrm.push([0.0, a.cos() as f32, a.sin() as f32]);
        }
    }
    let mesh = delaunay_2_5d(&pts, &nrm, &Delaunay25Params::default()).expect("meshes");
    assert_sound(
        &mesh,
        &pts,
        |p| (p[1] * p[1] + p[2] * p[2]).sqrt() - r,
        0.03 * 0.03 / r,
    );
    assert_eq!(quality::check(&mesh).boundary_loops, 1);
    // Facing up (the normals' side).
    for t in &mesh.triangles {
        let [a, b, c] = mesh.corners(t);
        let n = (b - a).cross(&(c - a));
        assert!(n.dot(&((a + b + c) / 3.0 - nalgebra::Vector3::new(a.x, 0.0, 0.0))) > 0.0);
    }
    let exact = r * PI * 0.8 * len;
    assert!(relative(mesh.area(), exact) < 0.01, "area {}", mesh.area());
}

#[test]
fn both_methods_on_the_same_sphere_cap() {
    let (pts, nrm) = sphere(8000, 0.3, 0.0);
    let cap: Vec<usize> = (0..pts.len()).filter(|&i| pts[i][2] > 0.15).collect();
    let p: Vec<[f32; 3]> = cap.iter().map(|&i| pts[i]).collect();
    let n: Vec<[f32; 3]> = cap.iter().map(|&i| nrm[i]).collect();
    let mut areas = Vec::new();
    for method in [Method::GreedyProjection, Method::Delaunay25] {
        let mesh = build_mesh(
            &p,
            &n,
            &MeshParams {
                method,
                ..MeshParams::default()
            },
        )
        .expect("meshes");
        let q = quality::check(&mesh);
        assert!(q.is_clean(), "{method:?}: {q:?}");
        assert_eq!(q.boundary_loops, 1, "{method:?}: {q:?}");
        areas.push(mesh.area());
    }
    // The cap above z = 0.15 on r = 0.3 has area 2 pi r (r - 0.15); the meshes end at the
    // outermost points, up to a spacing (1.2 cm) inside that circle: up to 4% less.
    let exact = 2.0 * PI * 0.3 * 0.15;
    for a in &areas {
        assert!(
            *a < exact && relative(*a, exact) < 0.04,
            "{areas:?} vs {exact}"
        );
    }
    assert!(relative(areas[0], areas[1]) < 0.015, "{areas:?}");
}

#[test]
fn bad_input_names_the_problem() {
    let p = GreedyParams::default();
    let nan = [[f32::NAN, 0.0, 0.0]; 10];
    let e = greedy_projection(&nan, &[[0.0, 0.0, 1.0]; 10], &p).expect_err("no points");
    assert!(
        matches!(
            e,
            MeshError::TooFewPoints {
                usable: 0,
                total: 10
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("usable points"), "{e}");
    let (pts, nrm) = sphere(3000, 0.3, 0.0);
    let mut bad = nrm.clone();
    for n in bad.iter_mut().step_by(3) {
        *n = [f32::NAN; 3];
    }
    // Points with NaN normals are left out, not a panic.
    let mesh = greedy_projection(&pts, &bad, &p).expect("the rest meshes");
    assert!(mesh.source.iter().all(|&s| s % 3 != 0));
    let e = greedy_projection(&pts, &nrm[..10], &p).expect_err("normal count");
    assert!(e.to_string().contains("10 normals for 3000 points"), "{e}");
    let huge = GreedyParams {
        search_radius_m: f64::INFINITY,
        ..p
    };
    let e = greedy_projection(&pts, &nrm, &huge).expect_err("bad radius");
    assert!(e.to_string().contains("greedy.search_radius"), "{e}");
    // Duplicated points: merged, not degenerate triangles.
    let mut twice = pts.clone();
    twice.extend_from_slice(&pts);
    let mut n2 = nrm.clone();
    n2.extend_from_slice(&nrm);
    let mesh = greedy_projection(&twice, &n2, &p).expect("meshes");
    assert!(quality::check(&mesh).is_clean());
    assert!(mesh.source.iter().all(|&s| (s as usize) < pts.len()));
}
