//! Heart girth on the mesh (`measure.girth_source: mesh`): the perimeter of the surface
//! mesh's section at the girth plane, as a tape lies around it.
//!
//! 1. The points of a slab of [`SLAB_M`] either side of the girth plane (the plane
//!    across the body axis that the points method places, [`SectionPlane`]), above the
//!    section's lower limit less [`SLAB_M`], are meshed with the mesher's defaults
//!    ([`crate::mesh::build_mesh`]: greedy projection, normals from 20 neighbours turned
//!    away from the slab's centroid, holes of at most 30 edges closed by ear clipping).
//! 2. Every triangle edge that crosses the plane gives a crossing point (linear along the
//!    edge); the triangles' segments between them are chained into the section's pieces.
//! 3. Holes the filling left open (larger loops: the underside between the side cameras,
//!    where no camera looked) leave gaps between pieces: a tape bridges them straight,
//!    and it bridges concavities too, so the girth is the perimeter of the convex hull of
//!    the crossing points above the lower limit (in the plane's `(t, z)` coordinates).
//!
//! Only a section seen on both sides is measured this way: a one-sided view's mesh is an
//! open sheet whose section is an arc, and its girth stays the points method's mirror
//! completion (noted).

use super::section::convex_hull;
use super::P3;
use crate::cloud::Cloud;
use crate::mesh::ros::mesh_cloud;
use crate::mesh::stitch::edge_key;
use crate::mesh::{Mesh, MeshParams};
use std::collections::HashMap;

/// Half thickness of the slab meshed around the girth plane, metres: twice the mesher's
/// default search radius, so every triangle that crosses the plane is formed as in a
/// mesh of the whole animal.
pub const SLAB_M: f64 = 0.1;

/// Which points the heart girth is measured on (`measure.girth_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum GirthSource {
    /// The points of the girth slab, smoothed radial fit (see [`super::section`]).
    #[default]
    Points,
    /// The section of the surface mesh at the girth plane (this module).
    Mesh,
}

impl GirthSource {
    /// The names `measure.girth_source` accepts.
    pub const NAMES: [&'static str; 2] = ["points", "mesh"];

    /// The source named `name`.
    pub fn from_name(name: &str) -> Option<GirthSource> {
        match name {
            "points" => Some(GirthSource::Points),
            "mesh" => Some(GirthSource::Mesh),
            _ => None,
        }
    }

    /// The source's name.
    pub fn name(self) -> &'static str {
        match self {
            GirthSource::Points => "points",
            GirthSource::Mesh => "mesh",
        }
    }
}

/// A section's plane across the body axis, in the ground frame: the points at `s` along
/// `forward` from `centre`, with `t` along `left` and `z` up; only `z >= min_z` belongs
/// to the trunk (below are the legs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SectionPlane {
    pub centre: [f64; 2],
    pub forward: [f64; 2],
    pub left: [f64; 2],
    pub s: f64,
    pub min_z: f64,
}

impl SectionPlane {
    /// Signed distance of `p` from the plane along the axis, and its `t`.
    fn st(&self, p: &P3) -> (f64, f64) {
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        (
            dx * self.forward[0] + dy * self.forward[1] - self.s,
            dx * self.left[0] + dy * self.left[1],
        )
    }

    /// The ground-frame point at `(t, z)` on the plane.
    pub fn to_ground(&self, t: f64, z: f64) -> P3 {
        [
            self.centre[0] + self.s * self.forward[0] + t * self.left[0],
            self.centre[1] + self.s * self.forward[1] + t * self.left[1],
            z,
        ]
    }
}

/// The mesh's section at a plane.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshSection {
    /// Perimeter of the convex hull of the crossing points, metres.
    pub perimeter: f64,
    /// The hull, `(t, z)`, counter-clockwise.
    pub hull: Vec<[f64; 2]>,
    /// Crossing points above the lower limit.
    pub crossings: usize,
    /// Connected pieces of the section (1: one closed loop).
    pub pieces: usize,
    /// Pieces that do not close (their ends are gaps the tape bridges).
    pub open_pieces: usize,
    /// Triangles of the slab's mesh.
    pub triangles: usize,
}

/// The section of `mesh` at `plane` (see the module documentation); `None` with fewer
/// than three crossing points above the lower limit.
pub fn section_of(mesh: &Mesh, plane: &SectionPlane) -> Option<MeshSection> {
    let d: Vec<(f64, f64)> = mesh
        .vertices
        .iter()
        .map(|v| plane.st(&[f64::from(v[0]), f64::from(v[1]), f64::from(v[2])]))
        .collect();
    // Crossing point of each crossed edge, by edge key.
    let mut crossing: HashMap<u64, [f64; 2]> = HashMap::new();
    // The section's segments as edge-key pairs.
    let mut segments: Vec<(u64, u64)> = Vec::new();
    for t in &mesh.triangles {
        let mut ends = [0u64; 2];
        let mut n = 0;
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let (da, db) = (d[a as usize].0, d[b as usize].0);
            // A vertex on the plane counts as ahead of it, so each edge is crossed once.
            if (da >= 0.0) == (db >= 0.0) {
                continue;
            }
            let key = edge_key(a, b);
            let f = da / (da - db);
            let (va, vb) = (mesh.vertices[a as usize], mesh.vertices[b as usize]);
            let ta = d[a as usize].1;
            let tb = d[b as usize].1;
            let z = f64::from(va[2]) + f * (f64::from(vb[2]) - f64::from(va[2]));
            crossing.entry(key).or_insert([ta + f * (tb - ta), z]);
            if n < 2 {
                ends[n] = key;
            }
            n += 1;
        }
        if n == 2 {
            segments.push((ends[0], ends[1]));
        }
    }
    // Pieces: the crossing points joined by segments; a piece is closed when every one
    // of its points has two segments.
    let mut id: HashMap<u64, usize> = HashMap::with_capacity(crossing.len());
    for &k in crossing.keys() {
        let next = id.len();
        id.insert(k, next);
    }
    let mut parent: Vec<usize> = (0..id.len()).collect();
    let mut degree = vec![0u32; id.len()];
    fn root(parent: &mut [usize], mut v: usize) -> usize {
        while parent[v] != v {
            parent[v] = parent[parent[v]];
            v = parent[v];
        }
        v
    }
    for (a, b) in &segments {
        let (a, b) = (id[a], id[b]);
        degree[a] += 1;
        degree[b] += 1;
        let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
        parent[ra] = rb;
    }
    let mut open = vec![false; id.len()];
    for (v, &deg) in degree.iter().enumerate() {
        if deg != 2 {
            let r = root(&mut parent, v);
            open[r] = true;
        }
    }
    let roots: Vec<usize> = (0..id.len())
        .filter(|&v| root(&mut parent, v) == v)
        .collect();
    let pts: Vec<[f64; 2]> = crossing
        .values()
        .filter(|p| p[1] >= plane.min_z)
        .copied()
        .collect();
    if pts.len() < 3 {
        return None;
    }
    let (perimeter, hull) = convex_hull(&pts);
    Some(MeshSection {
        perimeter,
        hull,
        crossings: pts.len(),
        pieces: roots.len(),
        open_pieces: roots.iter().filter(|&&r| open[r]).count(),
        triangles: mesh.triangles.len(),
    })
}

/// Meshes the slab of `points` around `plane` and returns its section, or why not.
pub fn mesh_girth(
    points: &[[f32; 3]],
    plane: &SectionPlane,
    params: &MeshParams,
) -> Result<MeshSection, String> {
    let slab: Vec<[f32; 3]> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .filter(|p| {
            let q = [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])];
            plane.st(&q).0.abs() <= SLAB_M && q[2] >= plane.min_z - SLAB_M
        })
        .copied()
        .collect();
    let mesh = mesh_cloud(&Cloud::new(slab.clone()), params).map_err(|e| {
        format!(
            "the girth slab's {} points were not meshed: {e}",
            slab.len()
        )
    })?;
    section_of(&mesh, plane).ok_or_else(|| {
        format!(
            "the mesh of the girth slab ({} triangles) does not cross the girth plane",
            mesh.triangles.len()
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::MeshParams;

    /// Points on an elliptic cylinder along x (half axes `a` across, `b` up, centre at
    /// height `h`), `step` apart.
    fn barrel(a: f64, b: f64, h: f64, len: f64, step: f64) -> Vec<[f32; 3]> {
        let perimeter = crate::camera::truth::ellipse_perimeter(a, b);
        let around = (perimeter / step).round() as usize;
        let along = (len / step).round() as usize;
        let mut pts = Vec::new();
        for i in 0..=along {
            let x = -0.5 * len + i as f64 * step;
            for k in 0..around {
                let th = std::f64::consts::TAU * (k as f64 + 0.5 * (i % 2) as f64) / around as f64;
                pts.push([x as f32, (a * th.cos()) as f32, (h + b * th.sin()) as f32]);
            }
        }
        pts
    }

    fn plane(min_z: f64) -> SectionPlane {
        SectionPlane {
            centre: [0.0, 0.0],
            forward: [1.0, 0.0],
            left: [0.0, 1.0],
            s: 0.013,
            min_z,
        }
    }

    #[test]
    fn the_section_of_a_meshed_barrel_is_its_ellipse() {
        let (a, b) = (0.25, 0.3);
        let pts = barrel(a, b, 1.0, 0.6, 0.01);
        let got = mesh_girth(&pts, &plane(0.0), &MeshParams::default()).expect("meshes");
        let want = crate::camera::truth::ellipse_perimeter(a, b);
        // Chords of 1 cm on a 0.25 m radius: under a part in a thousand short.
        assert!(
            (got.perimeter - want).abs() / want < 2e-3,
            "{got:?} vs {want}"
        );
        assert_eq!(got.pieces, 1);
        assert_eq!(got.open_pieces, 0);
        // Below the lower limit nothing counts: the upper half, closed by its chord.
        let upper = mesh_girth(&pts, &plane(1.0), &MeshParams::default()).expect("meshes");
        let half = 0.5 * want + 2.0 * a;
        assert!(
            (upper.perimeter - half).abs() / half < 5e-3,
            "{} vs {half}",
            upper.perimeter
        );
        assert!(upper.hull.iter().all(|p| p[1] >= 1.0 - 1e-9));
    }

    #[test]
    fn a_gap_underneath_is_bridged_straight() {
        let (a, b) = (0.25, 0.3);
        // The bottom 40 degrees unseen.
        let pts: Vec<[f32; 3]> = barrel(a, b, 1.0, 0.6, 0.01)
            .into_iter()
            .filter(|p| {
                let th = (f64::from(p[2]) - 1.0).atan2(f64::from(p[1]) / a * b);
                (th + std::f64::consts::FRAC_PI_2).abs() > 20f64.to_radians()
            })
            .collect();
        let got = mesh_girth(&pts, &plane(0.0), &MeshParams::default()).expect("meshes");
        assert_eq!(got.open_pieces, 1, "{got:?}");
        let full = crate::camera::truth::ellipse_perimeter(a, b);
        // The bridged chord is shorter than the arc, by under 0.5 %.
        assert!(
            got.perimeter < full && got.perimeter > 0.995 * full,
            "{got:?} vs {full}"
        );
    }

    #[test]
    fn too_few_points_is_an_error() {
        let pts = [[0.0f32, 0.0, 1.0], [0.01, 0.0, 1.0]];
        assert!(mesh_girth(&pts, &plane(0.0), &MeshParams::default()).is_err());
        assert!(mesh_girth(&[], &plane(0.0), &MeshParams::default()).is_err());
    }
}
