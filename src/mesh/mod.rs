//! The mesher stage: a triangle mesh of the animal's surface from its stitched cloud.
//!
//! | method (`method`) | module | counterpart | checked by |
//! |---|---|---|---|
//! | `greedy_projection` | [`gp3`] | PCL's `GreedyProjectionTriangulation` (the cattle paper), the same parameters | `tests/mesh_quality.rs`, `tests/mesh_pcl.rs`, `mesh_bench` |
//! | `delaunay_2_5d` | [`delaunay25`] | the sheep paper's Delaunay of the reduced cloud (MATLAB `delaunay` on a projection) | `tests/mesh_quality.rs` |
//! | hole filling (`max_hole_edges`) | [`holes`] | none in PCL | `tests/mesh_quality.rs` |
//!
//! Both methods take the input points as the mesh's vertices (no vertex is moved or
//! added: every vertex lies on the input surface exactly), so the surface is as good as
//! the cloud: resample it first (the stitcher's MLS) where it is noisy.
//!
//! # The mesh
//! A [`Mesh`] holds the vertices used by at least one triangle and the triangles as
//! vertex indices, counter-clockwise seen from outside (from the side the normals point to
//! on an open mesh; outward on a closed one). [`Mesh::source`] maps each vertex back to the
//! index of its input point. Every mesh either method returns is edge-manifold (no edge
//! in more than two triangles), consistently oriented (two triangles sharing an edge run
//! it in opposite directions) and free of degenerate triangles; [`quality::check`]
//! states each property and the tests hold both methods to it.
//!
//! # Holes
//! A hole is a boundary loop: a closed chain of edges each used by one triangle.
//! [`holes::fill_holes`] closes every loop of at most `max_hole_edges` edges by ear
//! clipping on the loop's least-squares plane (no new vertex), so a closed surface sampled
//! with small gaps comes out closed and its enclosed volume means something; larger loops
//! (the open end of a partial scan, the ground under the hooves) stay open and are
//! counted. Files: [`Mesh::write_ply`], [`Mesh::write_obj`], read back with
//! [`crate::camera::mesh::MeshFile::read`].

pub mod delaunay25;
pub mod gp3;
pub mod holes;
mod neighbours;
pub mod quality;
pub mod ros;
pub mod stitch;
pub mod vtk;

use crate::camera::mesh::{self as filemesh, MeshFile};
use crate::camera::shapes::Vec3;
use crate::params::{
    double_range, int_range, with_ranges, ParamError, ParamRange, ParamSpec, ParamValue, Params,
};
pub use delaunay25::{delaunay_2_5d, Delaunay25Params};
pub use gp3::{greedy_projection, GreedyParams};
pub use holes::{boundary_loops, fill_holes};
use std::path::Path;
use thiserror::Error;

/// Why a cloud could not be meshed (the frame is dropped, the node goes on).
#[derive(Debug, Error, Clone, PartialEq)]
pub enum MeshError {
    /// Fewer usable points (finite, with a finite normal, distinct) than a triangle needs.
    #[error("{usable} usable points (finite, with a finite normal, distinct) of {total}: a mesh needs at least 3")]
    TooFewPoints { usable: usize, total: usize },
    /// The normals do not match the points one for one.
    #[error("{normals} normals for {points} points: one normal per point is needed")]
    NormalCount { points: usize, normals: usize },
    /// A parameter outside what the method accepts.
    #[error("parameter {name} {reason}, got {value}")]
    BadParameter {
        name: &'static str,
        reason: &'static str,
        value: f64,
    },
    /// More points than a mesh index can address.
    #[error("{points} points: a mesh indexes at most 4294967295 vertices")]
    TooManyPoints { points: usize },
    /// Nothing could be triangulated (points too far apart for the search radius, or
    /// normals disagreeing beyond the surface angle everywhere).
    #[error("no triangle formed from {points} points: search radius {search_radius_m} m too small for this cloud's spacing, or the normals disagree")]
    NoTriangles { points: usize, search_radius_m: f64 },
    /// Writing a mesh file failed.
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
}

/// A triangle mesh over input points: vertices, triangles counter-clockwise seen from
/// outside, and each vertex's input point index.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Mesh {
    pub vertices: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// Per vertex, the index of the input point it is.
    pub source: Vec<u32>,
}

impl Mesh {
    /// The mesh of `triangles` over `points` (indices into `points`), keeping only the
    /// points some triangle uses, in input order.
    pub fn from_indexed(points: &[[f32; 3]], triangles: &[[u32; 3]]) -> Mesh {
        let mut map = vec![u32::MAX; points.len()];
        for t in triangles {
            for &v in t {
                map[v as usize] = 0;
            }
        }
        let mut vertices = Vec::new();
        let mut source = Vec::new();
        for (i, m) in map.iter_mut().enumerate() {
            if *m == 0 {
                *m = vertices.len() as u32;
                vertices.push(points[i]);
                source.push(i as u32);
            }
        }
        let triangles = triangles
            .iter()
            .map(|t| t.map(|v| map[v as usize]))
            .collect();
        Mesh {
            vertices,
            triangles,
            source,
        }
    }

    /// Total area, m².
    pub fn area(&self) -> f64 {
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.corners(t);
                (b - a).cross(&(c - a)).norm() * 0.5
            })
            .sum()
    }

    /// The signed volume the triangles enclose, m³ (divergence theorem; positive for a
    /// closed mesh oriented outward, meaningful only when [`Mesh::boundary_edges`] is 0).
    pub fn signed_volume(&self) -> f64 {
        let o = self.vertices.first().map_or(Vec3::zeros(), |v| v3(*v));
        self.triangles
            .iter()
            .map(|t| {
                let [a, b, c] = self.corners(t);
                (a - o).dot(&(b - o).cross(&(c - o))) / 6.0
            })
            .sum()
    }

    /// The number of edges used by exactly one triangle (0: the mesh is closed).
    pub fn boundary_edges(&self) -> usize {
        quality::edge_uses(&self.triangles)
            .values()
            .filter(|u| u.count == 1)
            .count()
    }

    /// Turns every closed connected piece (no boundary edge) that encloses a negative
    /// volume inside out, so closed pieces face outward; returns how many were turned.
    pub fn orient_closed_outward(&mut self) -> usize {
        let n = self.vertices.len();
        let mut parent: Vec<u32> = (0..n as u32).collect();
        fn root(parent: &mut [u32], mut v: u32) -> u32 {
            while parent[v as usize] != v {
                let up = parent[parent[v as usize] as usize];
                parent[v as usize] = up;
                v = up;
            }
            v
        }
        for t in &self.triangles {
            let a = root(&mut parent, t[0]);
            for &v in &t[1..] {
                let b = root(&mut parent, v);
                parent[b as usize] = a;
            }
        }
        let piece: Vec<u32> = self
            .triangles
            .iter()
            .map(|t| root(&mut parent, t[0]))
            .collect();
        let uses = quality::edge_uses(&self.triangles);
        let mut open = vec![false; n];
        let mut volume = vec![0.0f64; n];
        for (t, &p) in self.triangles.iter().zip(&piece) {
            let [a, b, c] = self.corners(t);
            volume[p as usize] += a.dot(&b.cross(&c));
            for k in 0..3 {
                if uses
                    .get(&stitch::edge_key(t[k], t[(k + 1) % 3]))
                    .is_some_and(|u| u.count == 1)
                {
                    open[p as usize] = true;
                }
            }
        }
        let turn = |p: u32| !open[p as usize] && volume[p as usize] < 0.0;
        let turned = (0..n as u32)
            .filter(|&p| parent[p as usize] == p && turn(p))
            .count();
        for (t, &p) in self.triangles.iter_mut().zip(&piece) {
            if turn(p) {
                t.swap(1, 2);
            }
        }
        turned
    }

    /// The three corners of a triangle, in f64.
    pub fn corners(&self, t: &[u32; 3]) -> [Vec3; 3] {
        t.map(|i| v3(self.vertices[i as usize]))
    }

    /// The mesh as the simulator's mesh-file type (one part, `surface`).
    pub fn to_mesh_file(&self) -> MeshFile {
        MeshFile {
            vertices: self.vertices.iter().map(|v| v3(*v)).collect(),
            triangles: self.triangles.clone(),
            parts: vec![0; self.triangles.len()],
            part_names: vec!["surface".into()],
        }
    }

    /// Writes binary PLY (float x y z, faces as uchar count + int indices).
    pub fn write_ply(&self, path: &Path, comment: &str) -> Result<(), MeshError> {
        write_file(path, &filemesh::write_ply(&self.to_mesh_file(), comment))
    }

    /// Writes Wavefront OBJ text.
    pub fn write_obj(&self, path: &Path) -> Result<(), MeshError> {
        write_file(path, filemesh::write_obj(&self.to_mesh_file()).as_bytes())
    }
}

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), MeshError> {
    std::fs::write(path, bytes).map_err(|e| MeshError::Io {
        path: path.display().to_string(),
        reason: e.to_string(),
    })
}

/// A point as an f64 vector.
pub(crate) fn v3(p: [f32; 3]) -> Vec3 {
    Vec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
}

/// Which surface reconstruction the mesher runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    /// PCL's greedy projection triangulation ([`gp3`]).
    GreedyProjection,
    /// The sheep paper's Delaunay on the body's projection ([`delaunay25`]).
    Delaunay25,
}

impl Method {
    /// The names `method` accepts.
    pub const NAMES: [&'static str; 2] = ["greedy_projection", "delaunay_2_5d"];

    /// The method named `name`.
    pub fn from_name(name: &str) -> Option<Method> {
        match name {
            "greedy_projection" => Some(Method::GreedyProjection),
            "delaunay_2_5d" => Some(Method::Delaunay25),
            _ => None,
        }
    }
}

/// Everything the mesher needs to know.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `method` | greedy projection | which reconstruction |
/// | `greedy` | PCL's defaults, radius 0.05 m, mu 2.5 | see [`GreedyParams`] |
/// | `delaunay` | 0.05 m longest edge | see [`Delaunay25Params`] |
/// | `normal_k` | 20 | neighbours for the normals when the cloud has none |
/// | `max_hole_edges` | 30 | boundary loops of at most this many edges are closed; 0: none |
#[derive(Debug, Clone, PartialEq)]
pub struct MeshParams {
    pub method: Method,
    pub greedy: GreedyParams,
    pub delaunay: Delaunay25Params,
    pub normal_k: usize,
    pub max_hole_edges: usize,
}

impl Default for MeshParams {
    fn default() -> Self {
        MeshParams {
            method: Method::GreedyProjection,
            greedy: GreedyParams::default(),
            delaunay: Delaunay25Params::default(),
            normal_k: 20,
            max_hole_edges: 30,
        }
    }
}

fn invalid(name: &str, reason: &str, value: impl ToString) -> ParamError {
    ParamError::Invalid {
        name: name.into(),
        reason: reason.into(),
        value: value.to_string(),
    }
}

impl MeshParams {
    /// The parameters as the node's [`Params`] give them, each checked, naming the bad one.
    pub fn from_params(p: &Params) -> Result<MeshParams, ParamError> {
        let name = p.string("method")?;
        let method = Method::from_name(name).ok_or_else(|| {
            invalid(
                "method",
                &format!("must be one of {}", Method::NAMES.join(", ")),
                name,
            )
        })?;
        let deg = |n: &str| p.f64(n).map(f64::to_radians);
        let params = MeshParams {
            method,
            greedy: GreedyParams {
                search_radius_m: p.f64("greedy.search_radius")?,
                mu: p.f64("greedy.mu")?,
                max_nearest_neighbors: p.usize("greedy.max_nearest_neighbors")?,
                max_surface_angle_rad: deg("greedy.max_surface_angle")?,
                min_angle_rad: deg("greedy.min_angle")?,
                max_angle_rad: deg("greedy.max_angle")?,
                normal_consistency: p.bool("greedy.normal_consistency")?,
            },
            delaunay: Delaunay25Params {
                max_edge_m: p.f64("delaunay.max_edge")?,
            },
            normal_k: p.usize("normal_k")?,
            max_hole_edges: p.usize("max_hole_edges")?,
        };
        params
            .greedy
            .validate()
            .and_then(|_| params.delaunay.validate())
            .map_err(|e| match e {
                MeshError::BadParameter {
                    name,
                    reason,
                    value,
                } => invalid(name, reason, value),
                other => invalid("method", &other.to_string(), name),
            })?;
        Ok(params)
    }
}

/// The mesher's parameters, defaults from PCL's `GreedyProjectionTriangulation` and the
/// radius and mu of `pcl_gp3_surface -radius 0.05 -mu 2.5`.
pub fn param_specs() -> Vec<ParamSpec> {
    let d = MeshParams::default();
    let g = &d.greedy;
    let dbl = |name: &str, v: f64, doc: &str| ParamSpec::new(name, ParamValue::Double(v), doc);
    let int =
        |name: &str, v: usize, doc: &str| ParamSpec::new(name, ParamValue::Integer(v as i64), doc);
    let specs = vec![
        ParamSpec::new(
            "method",
            ParamValue::String(Method::NAMES[0].into()),
            "greedy_projection (PCL's GP3, the cattle paper) or delaunay_2_5d (the sheep paper)",
        ),
        dbl(
            "greedy.search_radius",
            g.search_radius_m,
            "longest triangle edge, m (PCL setSearchRadius)",
        ),
        dbl(
            "greedy.mu",
            g.mu,
            "neighbours within mu times the nearest neighbour's distance (PCL setMu)",
        ),
        int(
            "greedy.max_nearest_neighbors",
            g.max_nearest_neighbors,
            "most neighbours considered per point (PCL setMaximumNearestNeighbors)",
        ),
        dbl(
            "greedy.max_surface_angle",
            g.max_surface_angle_rad.to_degrees(),
            "largest angle between two connected points' normals, degrees (PCL setMaximumSurfaceAngle)",
        ),
        dbl(
            "greedy.min_angle",
            g.min_angle_rad.to_degrees(),
            "smallest triangle angle, degrees (PCL setMinimumAngle)",
        ),
        dbl(
            "greedy.max_angle",
            g.max_angle_rad.to_degrees(),
            "largest triangle angle, degrees (PCL setMaximumAngle)",
        ),
        ParamSpec::new(
            "greedy.normal_consistency",
            ParamValue::Bool(g.normal_consistency),
            "true: normals are consistently oriented (opposite normals never connect) (PCL setNormalConsistency)",
        ),
        dbl(
            "delaunay.max_edge",
            d.delaunay.max_edge_m,
            "delaunay_2_5d: triangles with a longer 3-D edge are dropped, m",
        ),
        int(
            "normal_k",
            d.normal_k,
            "neighbours (the point included) for the normals of a cloud that has none",
        ),
        int(
            "max_hole_edges",
            d.max_hole_edges,
            "boundary loops of at most this many edges are closed; 0: no hole filling",
        ),
    ];
    with_ranges(specs, &RANGES)
}

/// The limits of the mesher's numeric parameters (ranges `ros2 param describe` shows).
pub const RANGES: [(&str, ParamRange); 8] = [
    ("greedy.search_radius", double_range(0.0001, 100.0)),
    ("greedy.mu", double_range(0.01, 100.0)),
    ("greedy.max_nearest_neighbors", int_range(3, 10000)),
    ("greedy.max_surface_angle", double_range(0.1, 180.0)),
    ("greedy.min_angle", double_range(0.0, 59.0)),
    ("greedy.max_angle", double_range(61.0, 179.0)),
    ("delaunay.max_edge", double_range(0.0001, 100.0)),
    ("normal_k", int_range(3, 1000)),
];

/// Meshes `points` with their `normals` by `params.method`, then closes the holes of at
/// most `params.max_hole_edges` edges (and turns a piece that this closes to face outward).
pub fn build_mesh(
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    params: &MeshParams,
) -> Result<Mesh, MeshError> {
    let mut mesh = match params.method {
        Method::GreedyProjection => greedy_projection(points, normals, &params.greedy)?,
        Method::Delaunay25 => delaunay_2_5d(points, normals, &params.delaunay)?,
    };
    if params.max_hole_edges > 0 && fill_holes(&mut mesh, params.max_hole_edges) > 0 {
        mesh.orient_closed_outward();
    }
    Ok(mesh)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::params::Params;

    #[test]
    fn every_range_names_a_declared_parameter() {
        let specs = param_specs();
        for (name, _) in RANGES {
            assert!(specs.iter().any(|s| s.name == name), "{name}");
        }
    }

    #[test]
    fn defaults_round_trip_through_params() {
        let p = Params::resolve(&param_specs(), "/barn/mesher", "mesher", &[], &[])
            .expect("defaults resolve");
        assert_eq!(
            MeshParams::from_params(&p).expect("valid"),
            MeshParams::default()
        );
    }

    #[test]
    fn from_indexed_keeps_used_points_in_order() {
        let pts = [
            [0.0, 0.0, 0.0],
            [9.0, 9.0, 9.0],
            [1.0, 0.0, 0.0],
            [0.0, 1.0, 0.0],
        ];
        let m = Mesh::from_indexed(&pts, &[[0, 2, 3]]);
        assert_eq!(m.source, vec![0, 2, 3]);
        assert_eq!(m.triangles, vec![[0, 1, 2]]);
        assert!((m.area() - 0.5).abs() < 1e-12);
        assert_eq!(m.boundary_edges(), 3);
    }
}
