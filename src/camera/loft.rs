//! Lofted solids: a trunk built from cross-sections along the body instead of from
//! ellipsoids, tessellated to a closed triangle mesh ([`super::mesh::TriMesh`]).
//!
//! A loft is a list of [`Station`]s along body x, each a superellipse in the plane
//! `x = const`: half width `a`, half depths `b_up` above and `b_down` below its centre
//! height `zc`, and exponents `n_up`, `n_down` (2: an ellipse; larger: squarer). The
//! section point at angle `theta` is
//! `y = a sgn(cos) |cos|^(2/n)`, `z = zc + b sgn(sin) |sin|^(2/n)` (the upper or lower
//! half's `b` and `n`); with a multiple of 4 points around, the top, bottom and both
//! sides of every station are vertices. Consecutive rings are joined by two triangles
//! per quad and each end is closed by a fan to its centre (flat when the end ring has a
//! size, a point when it has none).
//!
//! [`animal_trunk`] is the second trunk family of the simulator: the dorsal line rises
//! from a sloping rump over the tail head to the hips, dips over the loin and back, rises
//! again to the withers hump and falls to the neck; the ventral line runs from the
//! buttocks through the flank and the belly to the brisket; the width grows from the
//! pins to the hips and the barrel and narrows at the shoulders; the sections are
//! squarer over the loin and hips than at the chest; both ends are rounded by an
//! elliptic taper. Its [`Landmarks`] come with it, so [`super::truth::measure`]
//! measures it unchanged. Checked against analytic values in `tests/camera_loft.rs` (a
//! lofted cylinder's girth is its inscribed polygon's perimeter, the section of the
//! mesh computed by cutting its triangles matches the ray-cast one).

use super::barn::{proportions, AnimalDims, Species};
use super::mesh::{MeshError, TriMesh};
use super::shapes::Vec3;
use super::truth::Landmarks;

/// One cross-section of a loft (body frame, metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Station {
    pub x: f64,
    /// Height of the section's centre.
    pub zc: f64,
    /// Half width (y).
    pub a: f64,
    /// Half depth above and below `zc`.
    pub b_up: f64,
    pub b_down: f64,
    /// Superellipse exponents of the upper and lower halves (>= 1).
    pub n_up: f64,
    pub n_down: f64,
}

impl Station {
    /// The section point at angle `theta` (0: the left side, +y; pi/2: the top).
    pub fn point(&self, theta: f64) -> Vec3 {
        let (s, c) = theta.sin_cos();
        let (b, n) = if s >= 0.0 {
            (self.b_up, self.n_up)
        } else {
            (self.b_down, self.n_down)
        };
        let p = |v: f64| v.signum() * v.abs().powf(2.0 / n);
        // The exact extremes at the quarter angles (cos(pi/2) is 6e-17, not 0).
        let (cs, ss) = (p(c), p(s));
        let (cs, ss) = if c.abs() < 1e-12 {
            (0.0, s.signum())
        } else if s.abs() < 1e-12 {
            (c.signum(), 0.0)
        } else {
            (cs, ss)
        };
        Vec3::new(self.x, self.a * cs, self.zc + b * ss)
    }
}

/// The closed triangle mesh of a loft through `stations` (x increasing), `around`
/// points per ring (rounded up to a multiple of 4, at least 8).
pub fn tessellate(stations: &[Station], around: usize) -> Result<TriMesh, MeshError> {
    if stations.len() < 2 {
        return Err(MeshError::Empty);
    }
    let m = around.max(8).div_ceil(4) * 4;
    let mut vertices = Vec::with_capacity(stations.len() * m + 2);
    for st in stations {
        for j in 0..m {
            let theta = std::f64::consts::TAU * j as f64 / m as f64;
            vertices.push(st.point(theta));
        }
    }
    let ring = |i: usize, j: usize| (i * m + j % m) as u32;
    let mut triangles = Vec::with_capacity(2 * stations.len() * m);
    for i in 0..stations.len() - 1 {
        for j in 0..m {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            triangles.push([a, c, b]);
            triangles.push([b, c, d]);
        }
    }
    for (i, st) in [
        (0, &stations[0]),
        (stations.len() - 1, &stations[stations.len() - 1]),
    ] {
        let centre = vertices.len() as u32;
        vertices.push(Vec3::new(st.x, 0.0, st.zc));
        for j in 0..m {
            triangles.push([centre, ring(i, j + 1), ring(i, j)]);
        }
    }
    TriMesh::new(vertices, triangles)
}

/// A monotone cubic (Fritsch-Carlson) through `(xs, ys)` (xs increasing), evaluated at
/// `x` (held constant outside the knots): no overshoot between control points.
pub fn monotone_cubic(xs: &[f64], ys: &[f64], x: f64) -> f64 {
    let n = xs.len().min(ys.len());
    if n == 0 {
        return f64::NAN;
    }
    if n == 1 || x <= xs[0] {
        return ys[0];
    }
    if x >= xs[n - 1] {
        return ys[n - 1];
    }
    let slope = |i: usize| (ys[i + 1] - ys[i]) / (xs[i + 1] - xs[i]);
    let tangent = |i: usize| -> f64 {
        if i == 0 {
            return slope(0);
        }
        if i == n - 1 {
            return slope(n - 2);
        }
        let (a, b) = (slope(i - 1), slope(i));
        if a * b <= 0.0 {
            0.0
        } else {
            // Weighted harmonic mean (Fritsch-Butland), keeps monotonicity.
            let (h0, h1) = (xs[i] - xs[i - 1], xs[i + 1] - xs[i]);
            let (w1, w2) = (2.0 * h1 + h0, h1 + 2.0 * h0);
            (w1 + w2) / (w1 / a + w2 / b)
        }
    };
    let k = xs.partition_point(|&v| v <= x).saturating_sub(1).min(n - 2);
    let h = xs[k + 1] - xs[k];
    let t = (x - xs[k]) / h;
    let (t2, t3) = (t * t, t * t * t);
    let (h00, h10, h01, h11) = (
        2.0 * t3 - 3.0 * t2 + 1.0,
        t3 - 2.0 * t2 + t,
        -2.0 * t3 + 3.0 * t2,
        t3 - t2,
    );
    h00 * ys[k] + h10 * h * tangent(k) + h01 * ys[k + 1] + h11 * h * tangent(k + 1)
}

/// Rings along the loft trunk.
pub const TRUNK_STATIONS: usize = 161;
/// Points around each ring of the loft trunk.
pub const TRUNK_AROUND: usize = 96;

/// Rear and front end of the loft trunk, fractions of `body_length` (body x).
pub const TRUNK_REAR: f64 = -0.53;
pub const TRUNK_FRONT: f64 = 0.55;
/// Where the elliptic end tapers start, fractions of `body_length`.
pub const TAPER_REAR: f64 = -0.43;
pub const TAPER_FRONT: f64 = 0.40;
/// x of the withers hump and of the hips, fractions of `body_length`.
pub const WITHERS_X: f64 = 0.24;
pub const HIP_X: f64 = -0.30;

/// The side and top outlines of a loft trunk as control points (x as fractions of
/// `body_length`), interpolated by [`monotone_cubic`]; heights relative to the withers
/// or hip height in units of `body_depth`, widths in units of the body or rump width.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// Trunk ends and taper starts, fractions of `body_length`.
    pub rear: f64,
    pub front: f64,
    pub taper_rear: f64,
    pub taper_front: f64,
    /// Dorsal line: `(x, what, depths)`: the height is `base + depths * body_depth`,
    /// `base` the hip height (`what` 0), the back (1: the mean of withers and hip
    /// height less the back dip) or the withers height (2); `what` 3 is the back plus
    /// `depths` times the rise from the back to the withers.
    pub top: Vec<(f64, u8, f64)>,
    /// Ventral line, the same way.
    pub bottom: Vec<(f64, u8, f64)>,
    /// Half width: `(x, of, fraction)`, `of` 0 the rump width, 1 the body width.
    pub half_width: Vec<(f64, u8, f64)>,
    /// Upper exponent along x; the lower one is constant.
    pub n_up: Vec<(f64, f64)>,
    pub n_down: f64,
}

impl Profile {
    /// The loft trunk family's outline (see the module documentation).
    pub fn standard(species: Species) -> Profile {
        // Sheep (wool) squarer all over.
        let boxy = match species {
            Species::Cattle => 0.0,
            Species::Sheep => 0.5,
        };
        Profile {
            rear: TRUNK_REAR,
            front: TRUNK_FRONT,
            taper_rear: TAPER_REAR,
            taper_front: TAPER_FRONT,
            top: vec![
                (-0.53, 0, -0.12),
                (-0.46, 0, -0.05),
                (HIP_X, 0, 0.0),
                (-0.12, 1, 0.0),
                (0.05, 3, 0.3),
                (WITHERS_X, 2, 0.0),
                (0.40, 2, -0.12),
                (0.55, 2, -0.42),
            ],
            bottom: vec![
                (-0.53, 0, -0.62),
                (-0.42, 0, -0.80),
                (-0.20, 2, -1.06),
                (0.0, 2, -1.08),
                (0.20, 2, -1.0),
                (0.40, 2, -0.94),
                (0.55, 2, -0.72),
            ],
            half_width: vec![
                (-0.53, 0, 0.40),
                (-0.42, 0, 0.47),
                (HIP_X, 0, 0.50),
                (-0.10, 1, 0.50),
                (0.10, 1, 0.50),
                (WITHERS_X, 1, 0.45),
                (0.42, 1, 0.40),
                (0.55, 1, 0.36),
            ],
            n_up: vec![
                (-0.53, boxy + 2.4),
                (HIP_X, boxy + 3.0),
                (0.0, boxy + 2.6),
                (0.30, boxy + 2.1),
                (0.55, boxy + 2.0),
            ],
            n_down: boxy + 2.0,
        }
    }
}

/// The outline curves of a loft trunk at `x` (body frame): top and bottom of the
/// section (before the end taper), half width, upper and lower exponents.
fn outline(profile: &Profile, d: &AnimalDims, x: f64) -> (f64, f64, f64, f64, f64) {
    let (l, depth) = (d.body_length, d.body_depth);
    let (hw, hh) = (d.withers_height, d.hip_height);
    let back = 0.5 * (hw + hh) - proportions::BACK_DIP * hw;
    let f = x / l;
    // `what` 3: a height between the back and the withers, `depths` the fraction.
    let height = |what: u8, v: f64| match what {
        0 => hh + v * depth,
        1 => back + v * depth,
        2 => hw + v * depth,
        _ => back + v * (hw - back),
    };
    let curve = |pts: &[(f64, u8, f64)], value: &dyn Fn(u8, f64) -> f64| {
        let xs: Vec<f64> = pts.iter().map(|p| p.0).collect();
        let ys: Vec<f64> = pts.iter().map(|p| value(p.1, p.2)).collect();
        monotone_cubic(&xs, &ys, f)
    };
    let width = |of: u8, v: f64| {
        if of == 0 {
            v * d.rump_width
        } else {
            v * d.body_width
        }
    };
    let xs: Vec<f64> = profile.n_up.iter().map(|p| p.0).collect();
    let ns: Vec<f64> = profile.n_up.iter().map(|p| p.1).collect();
    (
        curve(&profile.top, &height),
        curve(&profile.bottom, &height),
        curve(&profile.half_width, &width),
        monotone_cubic(&xs, &ns, f),
        profile.n_down,
    )
}

/// The stations of a loft trunk of `profile` for `dims` (cosine-spaced, dense at the
/// ends), `count` of them.
pub fn profile_stations(profile: &Profile, dims: &AnimalDims, count: usize) -> Vec<Station> {
    let l = dims.body_length;
    let (x0, x1) = (profile.rear * l, profile.front * l);
    let count = count.max(3);
    (0..count)
        .map(|i| {
            let s = i as f64 / (count - 1) as f64;
            let x = x0 + (x1 - x0) * 0.5 * (1.0 - (std::f64::consts::PI * s).cos());
            let (top, bottom, a, n_up, n_down) = outline(profile, dims, x);
            let zc = 0.5 * (top + bottom);
            // Elliptic taper to a point at both ends.
            let u = if x > profile.taper_front * l {
                (x - profile.taper_front * l) / ((profile.front - profile.taper_front) * l)
            } else if x < profile.taper_rear * l {
                (profile.taper_rear * l - x) / ((profile.taper_rear - profile.rear) * l)
            } else {
                0.0
            };
            let e = (1.0 - u.clamp(0.0, 1.0).powi(2)).max(0.0).sqrt();
            Station {
                x,
                zc,
                a: a * e,
                b_up: (top - zc) * e,
                b_down: (zc - bottom) * e,
                n_up,
                n_down,
            }
        })
        .collect()
}

/// The loft trunk's stations for `dims`.
pub fn trunk_stations(species: Species, dims: &AnimalDims) -> Vec<Station> {
    profile_stations(&Profile::standard(species), dims, TRUNK_STATIONS)
}

/// The loft trunk of an animal of `dims` (body frame) and its landmarks: the withers
/// and hip regions over the hump and the hips, the girth plane just behind the front
/// legs (as for the ellipsoid trunk), the point of shoulder and the pin bone at the
/// heights of the front and rear tips (the centres of the end sections).
pub fn animal_trunk(
    species: Species,
    dims: &AnimalDims,
) -> Result<(TriMesh, Landmarks), MeshError> {
    let stations = trunk_stations(species, dims);
    let mesh = tessellate(&stations, TRUNK_AROUND)?;
    let l = dims.body_length;
    let (first, last) = (stations[0], stations[stations.len() - 1]);
    // Just inside the tips, so the straight ray meets the rounded end head-on.
    let landmarks = Landmarks {
        withers_x: WITHERS_X * l,
        hip_x: HIP_X * l,
        girth_x: proportions::FRONT_LEG_X * l - 2.0 * dims.leg_radius,
        shoulder_z: last.zc,
        pin_z: first.zc,
        region_half_length: 0.06 * l,
        region_half_width: 0.25 * dims.body_width,
    };
    Ok((mesh, landmarks))
}

/// A closed tube through `centres` (at least 2), with half widths `radii[i] = (ra, rb)`
/// along the two normals of each ring (`ra` horizontal where the tube is not
/// vertical), `around` points per ring; flat end caps. Appends to `vertices` and
/// `triangles`.
pub fn tube(
    centres: &[Vec3],
    radii: &[(f64, f64)],
    around: usize,
    vertices: &mut Vec<Vec3>,
    triangles: &mut Vec<[u32; 3]>,
) {
    let n = centres.len().min(radii.len());
    if n < 2 {
        return;
    }
    let m = around.max(3);
    let base = vertices.len();
    for i in 0..n {
        let t = (centres[(i + 1).min(n - 1)] - centres[i.saturating_sub(1)]).normalize();
        // The ring's first normal: horizontal across a non-vertical tube, x for a
        // vertical one.
        let side = if t.z.abs() > 0.999 {
            Vec3::y()
        } else {
            Vec3::z().cross(&t).normalize()
        };
        let other = t.cross(&side);
        let (ra, rb) = radii[i];
        for j in 0..m {
            let a = std::f64::consts::TAU * j as f64 / m as f64;
            vertices.push(centres[i] + side * (ra * a.cos()) + other * (rb * a.sin()));
        }
    }
    let ring = |i: usize, j: usize| (base + i * m + j % m) as u32;
    for i in 0..n - 1 {
        for j in 0..m {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            triangles.push([a, c, b]);
            triangles.push([b, c, d]);
        }
    }
    for i in [0, n - 1] {
        let centre = vertices.len() as u32;
        vertices.push(centres[i]);
        for j in 0..m {
            triangles.push([centre, ring(i, j + 1), ring(i, j)]);
        }
    }
}

/// The dimensions of the dairy cow mesh animal ([`dairy_cow`]): a tall, deep, wide-
/// hipped cow, proportioned unlike the generated builds.
pub fn dairy_cow_dims() -> AnimalDims {
    AnimalDims {
        withers_height: 1.45,
        hip_height: 1.49,
        body_length: 1.78,
        body_width: 0.54,
        rump_width: 0.60,
        body_depth: 0.82,
        leg_radius: 0.07,
        neck_radius: 0.16,
        head_length: 0.56,
        head_width: 0.24,
        head_height: 0.30,
        head_pitch_deg: 50.0,
        leg_spread: 0.0,
    }
}

/// The dairy cow's trunk outline: a steeper rump, hook bones high and wide, a sharper
/// withers, a deep barrel, a narrow chest.
pub fn dairy_profile() -> Profile {
    Profile {
        rear: -0.56,
        front: 0.52,
        taper_rear: -0.47,
        taper_front: 0.36,
        top: vec![
            (-0.56, 0, -0.20),
            (-0.48, 0, -0.07),
            (-0.33, 0, 0.0),
            (-0.15, 1, 0.01),
            (0.02, 3, 0.15),
            (0.21, 2, 0.0),
            (0.36, 2, -0.16),
            (0.52, 2, -0.48),
        ],
        bottom: vec![
            (-0.56, 0, -0.55),
            (-0.45, 0, -0.76),
            (-0.25, 2, -1.04),
            (-0.05, 2, -1.12),
            (0.18, 2, -1.0),
            (0.36, 2, -0.92),
            (0.52, 2, -0.70),
        ],
        half_width: vec![
            (-0.56, 0, 0.36),
            (-0.45, 0, 0.46),
            (-0.33, 0, 0.50),
            (-0.12, 1, 0.52),
            (0.08, 1, 0.50),
            (0.21, 1, 0.40),
            (0.40, 1, 0.36),
            (0.52, 1, 0.33),
        ],
        n_up: vec![
            (-0.56, 2.6),
            (-0.33, 3.6),
            (-0.1, 2.8),
            (0.21, 1.8),
            (0.52, 2.0),
        ],
        n_down: 2.2,
    }
}

/// The committed mesh animal: a dairy cow with a loft trunk ([`dairy_profile`]),
/// tapered tube legs (the hind legs bent at the hock), a lofted neck and head held low
/// and turned a little to the left; as a mesh file with parts `trunk`, `neck`, `head`,
/// `leg_fl`, `leg_fr`, `leg_hl`, `leg_hr`, and the text of its sidecar (see
/// [`super::mesh_animal`]). A pure function: the same bytes every time.
pub fn dairy_cow() -> Result<(super::mesh::MeshFile, String), MeshError> {
    let d = dairy_cow_dims();
    let profile = dairy_profile();
    let l = d.body_length;
    let stations = profile_stations(&profile, &d, 101);
    let trunk = tessellate(&stations, 56)?;
    let mut vertices: Vec<Vec3> = trunk.vertices().to_vec();
    let mut triangles: Vec<[u32; 3]> = trunk.triangles().to_vec();
    let mut parts = vec![0u32; triangles.len()];
    let mut names = vec!["trunk".to_string()];
    let mut add = |name: &str, centres: &[Vec3], radii: &[(f64, f64)], around: usize| {
        let before = triangles.len();
        tube(centres, radii, around, &mut vertices, &mut triangles);
        names.push(name.to_string());
        parts.resize(triangles.len(), (names.len() - 1) as u32);
        debug_assert!(triangles.len() > before);
    };
    let (front_x, hind_x) = (0.25 * l, -0.33 * l);
    let zc = d.withers_height - 0.5 * d.body_depth;
    let r = d.leg_radius;
    for (name, x, hind, side) in [
        ("leg_fl", front_x, false, 1.0),
        ("leg_fr", front_x, false, -1.0),
        ("leg_hl", hind_x, true, 1.0),
        ("leg_hr", hind_x, true, -1.0),
    ] {
        let y = side * (0.5 * d.body_width - 1.7 * r);
        // Hoof, pastern, fetlock, knee or hock, forearm or gaskin, into the trunk.
        let k = 14;
        let mut c = Vec::with_capacity(k);
        let mut rad = Vec::with_capacity(k);
        for i in 0..k {
            let s = i as f64 / (k - 1) as f64;
            let z = s * zc;
            // The hind leg's hock sits back and the stifle forward.
            let dx = if hind {
                let hock = (-(((s - 0.38) / 0.12).powi(2))).exp();
                -0.10 * hock + 0.06 * s * s
            } else {
                0.0
            };
            c.push(Vec3::new(x + dx, y, z));
            if i == 1 {
                // The hoof stands flat: the first segment is vertical.
                c[0].x = c[1].x;
            }
            let t = 0.55 + 0.45 * s.powf(1.5) + if hind { 0.35 * s * s } else { 0.15 * s * s };
            rad.push((r * t, r * t * if hind { 1.3 } else { 1.1 }));
        }
        add(name, &c, &rad, 16);
    }
    // The neck leaves the forequarter high, in front of the withers and below their
    // height, runs forward over the front of the chest and bends down ahead of it to
    // the head, nose-down: the chest's front at the shoulder height (the point of
    // shoulder) stays on the visible surface, below the neck, as on a grazing cow.
    let yaw = 12f64.to_radians();
    let turn = |p: Vec3, base: Vec3| {
        let q = p - base;
        base + Vec3::new(
            q.x * yaw.cos() - q.y * yaw.sin(),
            q.x * yaw.sin() + q.y * yaw.cos(),
            q.z,
        )
    };
    let neck_r0 = 0.9 * d.neck_radius;
    let neck_base = Vec3::new(0.34 * l, 0.0, d.withers_height - 0.06 - neck_r0);
    let neck_bend = Vec3::new(0.58 * l, 0.0, neck_base.z - 0.03);
    let neck_end = Vec3::new(0.66 * l, 0.0, d.withers_height - 0.575 * d.body_depth);
    let rings = 16;
    let neck_c: Vec<Vec3> = (0..rings)
        .map(|i| {
            let s = i as f64 / (rings - 1) as f64;
            // A quadratic Bezier curve through the three points' polygon.
            let p = neck_base * ((1.0 - s) * (1.0 - s))
                + neck_bend * (2.0 * (1.0 - s) * s)
                + neck_end * (s * s);
            turn(p, neck_base)
        })
        .collect();
    let neck_r: Vec<(f64, f64)> = (0..rings)
        .map(|i| {
            let s = i as f64 / (rings - 1) as f64;
            let k = 1.0 - 0.3 * s;
            (neck_r0 * k, neck_r0 * k)
        })
        .collect();
    add("neck", &neck_c, &neck_r, 24);
    let pitch = d.head_pitch_deg.to_radians();
    let head_dir = Vec3::new(pitch.cos(), 0.0, -pitch.sin());
    let head_start = neck_end - head_dir * (0.1 * d.head_length);
    let head_c: Vec<Vec3> = (0..16)
        .map(|i| {
            let s = i as f64 / 15.0;
            turn(head_start + head_dir * (d.head_length * s), neck_base)
        })
        .collect();
    let head_r: Vec<(f64, f64)> = (0..16)
        .map(|i| {
            let s = i as f64 / 15.0;
            // Poll and cheeks, narrowing to the muzzle, a rounded nose.
            let k = (1.0 - 0.45 * s) * (1.0 - s.powi(8)).max(0.05).sqrt();
            (0.5 * d.head_width * k, 0.5 * d.head_height * k)
        })
        .collect();
    add("head", &head_c, &head_r, 24);

    let (first, last) = (stations[0], stations[stations.len() - 1]);
    let sidecar = format!(
        "# The dairy cow mesh animal (dairy_cow.ply), written by make_mesh_animal.\n\
         species: cattle\n\
         unit_m: 1.0\n\
         frame:\n  origin: [0.0, 0.0, 0.0]\n  forward: [1.0, 0.0, 0.0]\n  up: [0.0, 0.0, 1.0]\n\
         landmarks:\n  withers_x: {}\n  hip_x: {}\n  girth_x: {}\n  shoulder_z: {}\n  pin_z: {}\n  \
         region_half_length: {}\n  region_half_width: {}\n\
         parts:\n  trunk: [trunk]\n  head: [head]\n  neck: [neck]\n  legs: [leg_fl, leg_fr, leg_hl, leg_hr]\n",
        0.21 * l,
        -0.33 * l,
        front_x - 2.0 * 1.1 * r,
        last.zc,
        first.zc,
        0.06 * l,
        0.25 * d.body_width,
    );
    Ok((
        super::mesh::MeshFile {
            vertices,
            triangles,
            parts,
            part_names: names,
        },
        sidecar,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn monotone_cubic_interpolates_without_overshoot() {
        let xs = [0.0, 1.0, 2.0, 3.0];
        let ys = [0.0, 1.0, 1.0, 0.0];
        for (x, y) in xs.iter().zip(&ys) {
            assert!((monotone_cubic(&xs, &ys, *x) - y).abs() < 1e-15);
        }
        for k in 0..=300 {
            let v = monotone_cubic(&xs, &ys, k as f64 / 100.0);
            assert!((0.0..=1.0).contains(&v), "{v}");
        }
        assert_eq!(monotone_cubic(&xs, &ys, -1.0), 0.0);
    }

    #[test]
    fn station_extremes_are_exact() {
        let st = Station {
            x: 0.3,
            zc: 1.0,
            a: 0.25,
            b_up: 0.3,
            b_down: 0.4,
            n_up: 3.0,
            n_down: 2.0,
        };
        use std::f64::consts::FRAC_PI_2;
        assert_eq!(st.point(0.0), Vec3::new(0.3, 0.25, 1.0));
        assert_eq!(st.point(FRAC_PI_2), Vec3::new(0.3, 0.0, 1.3));
        assert_eq!(st.point(3.0 * FRAC_PI_2), Vec3::new(0.3, 0.0, 0.6));
        // On the superellipse: |y/a|^n + |dz/b|^n = 1.
        let p = st.point(0.7);
        let v = (p.y / 0.25).abs().powf(3.0) + ((p.z - 1.0) / 0.3).abs().powf(3.0);
        assert!((v - 1.0).abs() < 1e-12);
    }
}
