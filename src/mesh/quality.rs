//! What makes a mesh usable, measured: manifold edges, consistent orientation, no
//! degenerate triangles, holes; and the Hausdorff distance between a mesh's surface and
//! the points it was built from (the same definition as `pcl_compute_hausdorff`: the
//! larger of the two directed largest nearest-neighbour distances between two point sets,
//! the mesh's surface sampled at its vertices, edge midpoints and triangle centroids).

use super::stitch::{edge_key, EdgeMap};
use super::Mesh;
use crate::spatial::PointTree;

/// How an undirected edge is used: by how many triangles, and in which direction.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct EdgeUse {
    /// Triangles using the edge.
    pub count: u32,
    /// Triangles running it from the lower vertex index to the higher.
    pub forward: u32,
}

/// Every edge of `triangles` with its use.
pub fn edge_uses(
    triangles: &[[u32; 3]],
) -> std::collections::HashMap<u64, EdgeUse, impl std::hash::BuildHasher> {
    let mut m: EdgeMap<EdgeUse> =
        EdgeMap::with_capacity_and_hasher(triangles.len() * 2, Default::default());
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            let e = m.entry(edge_key(a, b)).or_default();
            e.count += 1;
            if a < b {
                e.forward += 1;
            }
        }
    }
    m
}

/// A mesh's quality figures.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Quality {
    pub triangles: usize,
    pub vertices: usize,
    /// Edges shared by more than two triangles.
    pub non_manifold_edges: usize,
    /// Edges shared by two triangles running it the same way (orientation flips there).
    pub inconsistent_edges: usize,
    /// Triangles with a repeated vertex, or an area below 1e-12 of their longest edge
    /// squared (collinear corners).
    pub degenerate: usize,
    /// The same three vertices twice.
    pub duplicate_triangles: usize,
    /// Edges used by one triangle.
    pub boundary_edges: usize,
    /// Closed chains of boundary edges (holes and open borders).
    pub boundary_loops: usize,
}

impl Quality {
    /// True when edge-manifold, consistently oriented and free of degenerate or repeated
    /// triangles.
    pub fn is_clean(&self) -> bool {
        self.non_manifold_edges == 0
            && self.inconsistent_edges == 0
            && self.degenerate == 0
            && self.duplicate_triangles == 0
    }
}

/// Measures `mesh`.
pub fn check(mesh: &Mesh) -> Quality {
    let uses = edge_uses(&mesh.triangles);
    let mut q = Quality {
        triangles: mesh.triangles.len(),
        vertices: mesh.vertices.len(),
        ..Quality::default()
    };
    for u in uses.values() {
        match u.count {
            1 => q.boundary_edges += 1,
            2 if u.forward != 1 => q.inconsistent_edges += 1,
            2 => {}
            _ => q.non_manifold_edges += 1,
        }
    }
    let mut keys: Vec<[u32; 3]> = Vec::with_capacity(mesh.triangles.len());
    for t in &mesh.triangles {
        let [a, b, c] = mesh.corners(t);
        let longest = (b - a)
            .norm_squared()
            .max((c - b).norm_squared())
            .max((a - c).norm_squared());
        let twice_area = (b - a).cross(&(c - a)).norm();
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] || twice_area <= 1e-12 * longest {
            q.degenerate += 1;
        }
        let mut k = *t;
        k.sort_unstable();
        keys.push(k);
    }
    keys.sort_unstable();
    q.duplicate_triangles = keys.windows(2).filter(|w| w[0] == w[1]).count();
    q.boundary_loops = super::holes::boundary_loops(mesh).len();
    q
}

/// Points on the mesh's surface: its vertices, edge midpoints and triangle centroids.
pub fn surface_samples(mesh: &Mesh) -> Vec<[f32; 3]> {
    let mut out = mesh.vertices.clone();
    let mid = |p: &[[f32; 3]]| {
        let mut s = [0.0f64; 3];
        for q in p {
            for k in 0..3 {
                s[k] += q[k] as f64;
            }
        }
        s.map(|v| (v / p.len() as f64) as f32)
    };
    let uses = edge_uses(&mesh.triangles);
    let mut edges: Vec<u64> = uses.keys().copied().collect();
    edges.sort_unstable();
    for e in edges {
        let (a, b) = ((e >> 32) as usize, (e & 0xffff_ffff) as usize);
        out.push(mid(&[mesh.vertices[a], mesh.vertices[b]]));
    }
    for t in &mesh.triangles {
        out.push(mid(&t.map(|i| mesh.vertices[i as usize])));
    }
    out
}

/// The directed Hausdorff distances between two point sets, m: the largest distance from
/// a point of `a` to its nearest in `b`, and from `b` to `a` (NaN points skipped; 0 when a
/// set is empty).
pub fn hausdorff(a: &[[f32; 3]], b: &[[f32; 3]]) -> (f64, f64) {
    let finite = |s: &[[f32; 3]]| -> Vec<[f32; 3]> {
        s.iter()
            .filter(|p| p.iter().all(|c| c.is_finite()))
            .copied()
            .collect()
    };
    let (a, b) = (finite(a), finite(b));
    if a.is_empty() || b.is_empty() {
        return (0.0, 0.0);
    }
    let directed = |from: &[[f32; 3]], to: &[[f32; 3]]| {
        let tree = PointTree::new(to);
        from.iter()
            .filter_map(|p| tree.nearest_one(p))
            .map(|(_, d_sq)| d_sq as f64)
            .fold(0.0f64, f64::max)
            .sqrt()
    };
    (directed(&a, &b), directed(&b, &a))
}
