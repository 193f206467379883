//! Holes: the boundary loops of a mesh, and closing the small ones.
//!
//! A boundary edge is an edge of one triangle; on a consistently oriented mesh each is
//! run in one direction, and following them head to tail gives the loops. A loop that
//! visits a vertex twice (two holes touching at a corner) is still one loop.
//!
//! Closing a loop: the loop is projected on the plane through it that Newell's method
//! gives (the least-squares normal of a closed polygon) and ear-clipped there: of the
//! ears (convex corners with no other loop vertex inside) the one whose smallest 3-D
//! angle is largest is cut first, so the patch avoids slivers. The patch's triangles run
//! each boundary edge opposite to the triangle already on it, so the orientation stays
//! consistent; no vertex is added. The rim of a separate piece of fewer than twice as
//! many triangles as the rim has edges is not a hole and stays open, and so does a loop
//! whose patch would repeat a triangle of the mesh. A loop that visits a vertex twice is split there into
//! simple loops, each closed on its own; a loop whose projection folds (no ear left), or
//! whose patch would reuse an edge of the mesh, is left open.

use super::gp3::angles;
use super::stitch::{edge_key, face_key, EdgeMap, EdgeSet};
use super::{v3, Mesh};
use crate::camera::shapes::Vec3;

/// The boundary loops of `mesh`, each as its vertices in the order the triangles run
/// their boundary edges (a chain that does not close, on a badly oriented mesh, is
/// returned as it is).
pub fn boundary_loops(mesh: &Mesh) -> Vec<Vec<u32>> {
    loops_of(&mesh.triangles, &Incidence::new(mesh))
}

/// The corners of every triangle at each vertex: the triangle `[v, a, b]` (turned to
/// start at `v`) gives `v` the entry `[a, b]`. An edge's triangles and a triangle's
/// repeats are then found in one short row, where hash maps of all the edges and faces
/// were most of the hole closing's time on large meshes.
struct Incidence {
    start: Vec<u32>,
    others: Vec<[u32; 2]>,
}

impl Incidence {
    fn new(mesh: &Mesh) -> Incidence {
        let n = mesh.vertices.len();
        let mut start = vec![0u32; n + 1];
        for t in &mesh.triangles {
            for &v in t {
                start[v as usize + 1] += 1;
            }
        }
        for v in 0..n {
            start[v + 1] += start[v];
        }
        let mut fill = start.clone();
        let mut others = vec![[0u32; 2]; start[n] as usize];
        for t in &mesh.triangles {
            for k in 0..3 {
                let v = t[k] as usize;
                others[fill[v] as usize] = [t[(k + 1) % 3], t[(k + 2) % 3]];
                fill[v] += 1;
            }
        }
        Incidence { start, others }
    }

    fn row(&self, v: u32) -> &[[u32; 2]] {
        let v = v as usize;
        &self.others[self.start[v] as usize..self.start[v + 1] as usize]
    }

    /// The triangles on edge `{a, b}`.
    fn uses(&self, a: u32, b: u32) -> usize {
        self.row(a)
            .iter()
            .filter(|o| o[0] == b || o[1] == b)
            .count()
    }

    /// Whether some triangle has the corners of `t`.
    fn has_face(&self, t: &[u32; 3]) -> bool {
        self.row(t[0])
            .iter()
            .any(|o| (o[0] == t[1] && o[1] == t[2]) || (o[0] == t[2] && o[1] == t[1]))
    }
}

/// [`boundary_loops`] from the triangles' incidence. Loops start at the lowest vertex
/// left with a boundary edge leaving it; at a vertex with several, the one to the
/// highest-numbered vertex is followed first.
fn loops_of(triangles: &[[u32; 3]], incidence: &Incidence) -> Vec<Vec<u32>> {
    // The boundary edges a -> b, sorted: a vertex's outgoing edges are one run, by head.
    let mut out: Vec<(u32, u32)> = Vec::new();
    for t in triangles {
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            if incidence.uses(a, b) == 1 {
                out.push((a, b));
            }
        }
    }
    out.sort_unstable();
    let n = out.last().map_or(0, |e| e.0 as usize + 1);
    // Vertex v's edges are out[first[v]..first[v + 1]]; those not yet followed end at
    // left[v] (taken from the end: the highest head first).
    let mut first = vec![0u32; n + 1];
    for e in &out {
        first[e.0 as usize + 1] += 1;
    }
    for v in 0..n {
        first[v + 1] += first[v];
    }
    let mut left: Vec<u32> = first[1..].to_vec();
    let mut take = |v: u32| {
        let v = v as usize;
        (v < n && left[v] > first[v]).then(|| {
            left[v] -= 1;
            out[left[v] as usize].1
        })
    };
    let mut loops = Vec::new();
    for start in 0..n as u32 {
        while let Some(mut next) = take(start) {
            let mut lp = vec![start];
            loop {
                if next == start {
                    break;
                }
                lp.push(next);
                match take(next) {
                    Some(v) => next = v,
                    None => break,
                }
            }
            loops.push(lp);
        }
    }
    loops
}

/// Closes every boundary loop of at most `max_edges` edges (see the module
/// documentation); returns how many were closed.
pub fn fill_holes(mesh: &mut Mesh, max_edges: usize) -> usize {
    let incidence = Incidence::new(mesh);
    let loops = loops_of(&mesh.triangles, &incidence);
    let piece_size = piece_sizes(mesh);
    // The patches' own edges and faces (the mesh's are in `incidence`).
    let mut patch_edges: EdgeSet = EdgeSet::default();
    let mut patch_faces: EdgeSet<u128> = EdgeSet::default();
    let mut filled = 0;
    for lp in loops.iter().flat_map(|l| simple_loops(l)) {
        if lp.len() < 3 || lp.len() > max_edges {
            continue;
        }
        // The rim of a small separate patch, not a hole in a surface: closing it would
        // glue a second sheet onto the patch.
        if piece_size[lp[0] as usize] < 2 * lp.len() {
            continue;
        }
        // The patch runs the loop backwards.
        let poly: Vec<u32> = lp.iter().rev().copied().collect();
        let has_edge =
            |a: u32, b: u32| incidence.uses(a, b) > 0 || patch_edges.contains(&edge_key(a, b));
        if let Some(patch) = clip_ears(mesh, &poly, has_edge) {
            // A patch repeating a triangle would make a two-sided sliver, not a surface.
            if patch
                .iter()
                .any(|t| incidence.has_face(t) || patch_faces.contains(&face_key(t)))
            {
                continue;
            }
            patch_faces.extend(patch.iter().map(face_key));
            for t in &patch {
                for k in 0..3 {
                    patch_edges.insert(edge_key(t[k], t[(k + 1) % 3]));
                }
            }
            mesh.triangles.extend(patch);
            filled += 1;
        }
    }
    filled
}

/// Per vertex, the number of triangles of its connected piece.
fn piece_sizes(mesh: &Mesh) -> Vec<usize> {
    let n = mesh.vertices.len();
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut v: usize) -> usize {
        while parent[v] != v {
            parent[v] = parent[parent[v]];
            v = parent[v];
        }
        v
    }
    for t in &mesh.triangles {
        let a = root(&mut parent, t[0] as usize);
        for &v in &t[1..] {
            let b = root(&mut parent, v as usize);
            parent[b] = a;
        }
    }
    let mut count = vec![0usize; n];
    for t in &mesh.triangles {
        count[root(&mut parent, t[0] as usize)] += 1;
    }
    (0..n).map(|v| count[root(&mut parent, v)]).collect()
}

/// A loop that visits a vertex more than once split there into simple loops.
fn simple_loops(lp: &[u32]) -> Vec<Vec<u32>> {
    let mut out = Vec::new();
    let mut stack: Vec<u32> = Vec::with_capacity(lp.len());
    // Each stacked vertex's place in the stack (a vertex is stacked at most once).
    let mut at: EdgeMap<usize> = EdgeMap::default();
    for &v in lp {
        if let Some(&k) = at.get(&u64::from(v)) {
            let part = stack.split_off(k);
            for w in &part {
                at.remove(&u64::from(*w));
            }
            out.push(part);
        }
        at.insert(u64::from(v), stack.len());
        stack.push(v);
    }
    out.push(stack);
    out
}

/// Ear-clips polygon `poly` (vertex indices, the patch's orientation), or None.
/// `has_edge`: whether the mesh (with the patches so far) has an edge.
fn clip_ears(
    mesh: &Mesh,
    poly: &[u32],
    has_edge: impl Fn(u32, u32) -> bool,
) -> Option<Vec<[u32; 3]>> {
    let p3: Vec<Vec3> = poly
        .iter()
        .map(|&i| v3(mesh.vertices[i as usize]))
        .collect();
    // Newell's normal: the polygon is counter-clockwise around it.
    let mut n = Vec3::zeros();
    for k in 0..p3.len() {
        let (a, b) = (p3[k], p3[(k + 1) % p3.len()]);
        n += Vec3::new(
            (a.y - b.y) * (a.z + b.z),
            (a.z - b.z) * (a.x + b.x),
            (a.x - b.x) * (a.y + b.y),
        );
    }
    let len = n.norm();
    if !(len > 0.0 && len.is_finite()) {
        return None;
    }
    let n = n / len;
    let u = super::gp3::unit_orthogonal(&n);
    let v = n.cross(&u);
    let p2: Vec<[f64; 2]> = p3.iter().map(|p| [p.dot(&u), p.dot(&v)]).collect();
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut ring: Vec<usize> = (0..poly.len()).collect();
    let mut out = Vec::with_capacity(poly.len() - 2);
    let mut used: EdgeSet = EdgeSet::default();
    // Each ring place's ear quality (its smallest 3-D angle), kept until a neighbour of
    // it is cut: then that neighbour's ear has changed. NaN: not yet computed.
    let mut quality = vec![f64::NAN; ring.len()];
    while ring.len() > 3 {
        let m = ring.len();
        let mut best: Option<(f64, usize)> = None;
        for k in 0..m {
            let (a, b, c) = (ring[(k + m - 1) % m], ring[k], ring[(k + 1) % m]);
            if cross(p2[a], p2[b], p2[c]) <= 0.0 {
                continue;
            }
            if quality[k].is_nan() {
                quality[k] = angles(&p3[a], &p3[b], &p3[c])
                    .into_iter()
                    .fold(f64::INFINITY, f64::min);
            }
            // Only a strictly better ear replaces the best (the first of equals wins),
            // so one that cannot need not be tested further.
            if best.is_some_and(|(q, _)| quality[k] <= q) {
                continue;
            }
            let diagonal = edge_key(poly[a], poly[c]);
            if used.contains(&diagonal) || has_edge(poly[a], poly[c]) {
                continue;
            }
            let inside = ring.iter().any(|&q| {
                q != a
                    && q != b
                    && q != c
                    && cross(p2[a], p2[b], p2[q]) >= 0.0
                    && cross(p2[b], p2[c], p2[q]) >= 0.0
                    && cross(p2[c], p2[a], p2[q]) >= 0.0
            });
            if !inside {
                best = Some((quality[k], k));
            }
        }
        let (_, k) = best?;
        let (a, b, c) = (ring[(k + m - 1) % m], ring[k], ring[(k + 1) % m]);
        out.push([poly[a], poly[b], poly[c]]);
        used.insert(edge_key(poly[a], poly[c]));
        ring.remove(k);
        quality.remove(k);
        // The cut corner's two neighbours have new ears.
        let m = ring.len();
        quality[(k + m - 1) % m] = f64::NAN;
        quality[k % m] = f64::NAN;
    }
    let (a, b, c) = (ring[0], ring[1], ring[2]);
    if cross(p2[a], p2[b], p2[c]) <= 0.0 {
        return None;
    }
    out.push([poly[a], poly[b], poly[c]]);
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit cube, outward, as 12 triangles.
    fn cube() -> Mesh {
        let mut vertices = Vec::new();
        for i in 0..8u32 {
            vertices.push([(i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32]);
        }
        let quads = [
            [0, 2, 3, 1], // z = 0, seen from below
            [4, 5, 7, 6], // z = 1
            [0, 1, 5, 4], // y = 0
            [2, 6, 7, 3], // y = 1
            [0, 4, 6, 2], // x = 0
            [1, 3, 7, 5], // x = 1
        ];
        let triangles = quads
            .iter()
            .flat_map(|q| [[q[0], q[1], q[2]], [q[0], q[2], q[3]]])
            .collect();
        Mesh {
            vertices,
            triangles,
            source: (0..8).collect(),
        }
    }

    #[test]
    fn loops_touching_at_a_vertex_are_split() {
        assert_eq!(
            simple_loops(&[1, 2, 3, 4, 5, 3, 6]),
            vec![vec![3, 4, 5], vec![1, 2, 3, 6]]
        );
        assert_eq!(simple_loops(&[1, 2, 3]), vec![vec![1, 2, 3]]);
    }

    #[test]
    fn an_open_box_is_closed_outward() {
        let mut m = cube();
        assert!((m.signed_volume() - 1.0).abs() < 1e-12);
        m.triangles.drain(2..4); // the top face
        let loops = boundary_loops(&m);
        assert_eq!(loops.len(), 1);
        assert_eq!(loops[0].len(), 4);
        assert_eq!(fill_holes(&mut m, 3), 0, "the loop has 4 edges");
        assert_eq!(fill_holes(&mut m, 4), 1);
        let q = super::super::quality::check(&m);
        assert!(q.is_clean(), "{q:?}");
        assert_eq!(q.boundary_loops, 0);
        assert!((m.signed_volume() - 1.0).abs() < 1e-12);
        assert!((m.area() - 6.0).abs() < 1e-12);
    }
}
