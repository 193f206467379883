//! Triangle meshes as scene shapes: a bounding volume hierarchy (BVH) for exact
//! ray/triangle intersection, signed distances, and readers for PLY (ascii and binary)
//! and Wavefront OBJ files with the mesh split into named parts.
//!
//! A [`TriMesh`] is built once in its own frame and placed in a scene by a rigid motion
//! ([`super::shapes::Shape::Mesh`]), so a walking animal moves without a rebuild.
//!
//! Ray casting: the BVH splits the triangles at the centroid median of the longest axis
//! of each node (leaves of at most [`LEAF_SIZE`]), and a ray visits the nearer child
//! first, skipping any node farther than the best hit so far. Each triangle test is
//! Moller-Trumbore in `f64` with barycentric bounds widened by [`EDGE_SLACK`], so a ray
//! through a shared edge or vertex of a closed mesh never slips between its triangles.
//! Checked against brute force over every triangle on random rays
//! (`tests::bvh_agrees_with_brute_force`) and against analytic spheres and boxes.
//!
//! Parts: a mesh file may hold several parts (an animal's trunk, head, legs): OBJ by its
//! `g` / `o` groups, PLY by an integer face property `part` whose values are named by
//! header comments `comment part N NAME` (unnamed values are called by their number).
//! [`MeshFile::part`] returns one part as a mesh of its own.

use super::shapes::{Ray, Vec3};
use crate::cloud::Datatype;
use crate::io::ply::{self, PlyEncoding, PlyProperty};
use std::fmt;
use std::path::Path;

/// Most triangles in a BVH leaf.
pub const LEAF_SIZE: usize = 4;

/// How far outside `[0, 1]` a barycentric coordinate may be and still count as a hit
/// (relative): closes the cracks between neighbouring triangles.
pub const EDGE_SLACK: f64 = 1e-10;

/// A BVH node: its box, and either `count` triangles from `first` in the triangle
/// order (a leaf), or (`count == 0`) two children: the next node and node `first`.
#[derive(Debug, Clone, PartialEq)]
struct Node {
    lo: Vec3,
    hi: Vec3,
    first: u32,
    count: u32,
}

/// A triangle mesh with its BVH. Triangles are kept in BVH order with their edge
/// vectors precomputed.
#[derive(Clone, PartialEq)]
pub struct TriMesh {
    vertices: Vec<Vec3>,
    triangles: Vec<[u32; 3]>,
    /// Per triangle (BVH order): first vertex and the two edges from it.
    tris: Vec<[Vec3; 3]>,
    nodes: Vec<Node>,
}

impl fmt::Debug for TriMesh {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (lo, hi) = self.bounds();
        write!(
            f,
            "TriMesh {{ vertices: {}, triangles: {}, bounds: {:?} .. {:?} }}",
            self.vertices.len(),
            self.triangles.len(),
            lo.as_slice(),
            hi.as_slice()
        )
    }
}

/// What is wrong with a mesh or a mesh file.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MeshError {
    /// The file cannot be read.
    #[error("{path}: {reason}")]
    Io { path: String, reason: String },
    /// The file's extension is not one of ours.
    #[error("{path}: unknown mesh format (the name must end in .ply or .obj)")]
    UnknownFormat { path: String },
    /// A PLY header or body problem (line or byte offset in the message).
    #[error("PLY: {0}")]
    Ply(String),
    /// An OBJ line that does not parse.
    #[error("OBJ line {line}: {reason}")]
    Obj { line: usize, reason: String },
    /// A face names a vertex the file does not have.
    #[error("face {face} names vertex {index}, but there are {vertices} vertices")]
    BadIndex {
        face: usize,
        index: i64,
        vertices: usize,
    },
    /// A face with fewer than three vertices.
    #[error("face {face} has {count} vertices (at least 3 are needed)")]
    ShortFace { face: usize, count: usize },
    /// A vertex coordinate that is NaN or infinite.
    #[error("vertex {index} has a non-finite coordinate")]
    NonFinite { index: usize },
    /// No triangle at all.
    #[error("the mesh has no faces")]
    Empty,
    /// A part name that is not in the file.
    #[error("no part '{name}' in the mesh (its parts: {known})")]
    NoPart { name: String, known: String },
}

impl TriMesh {
    /// A mesh of `vertices` and `triangles` (indices into `vertices`), its BVH built.
    pub fn new(vertices: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Result<TriMesh, MeshError> {
        if triangles.is_empty() {
            return Err(MeshError::Empty);
        }
        if let Some(index) = vertices
            .iter()
            .position(|v| !v.iter().all(|c| c.is_finite()))
        {
            return Err(MeshError::NonFinite { index });
        }
        for (face, t) in triangles.iter().enumerate() {
            if let Some(&i) = t.iter().find(|&&i| i as usize >= vertices.len()) {
                return Err(MeshError::BadIndex {
                    face,
                    index: i64::from(i),
                    vertices: vertices.len(),
                });
            }
        }
        let corners = |t: &[u32; 3]| t.map(|i| vertices[i as usize]);
        let centroids: Vec<Vec3> = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = corners(t);
                (a + b + c) / 3.0
            })
            .collect();
        let mut order: Vec<u32> = (0..triangles.len() as u32).collect();
        let mut nodes = Vec::with_capacity(2 * triangles.len() / LEAF_SIZE + 1);
        build(&mut nodes, &mut order, 0, &centroids, &|i: u32| {
            corners(&triangles[i as usize])
        });
        let triangles: Vec<[u32; 3]> = order.iter().map(|&i| triangles[i as usize]).collect();
        let tris = triangles
            .iter()
            .map(|t| {
                let [a, b, c] = corners(t);
                [a, b - a, c - a]
            })
            .collect();
        Ok(TriMesh {
            vertices,
            triangles,
            tris,
            nodes,
        })
    }

    pub fn vertices(&self) -> &[Vec3] {
        &self.vertices
    }

    /// The triangles, in BVH order.
    pub fn triangles(&self) -> &[[u32; 3]] {
        &self.triangles
    }

    /// The mesh's bounding box.
    pub fn bounds(&self) -> (Vec3, Vec3) {
        (self.nodes[0].lo, self.nodes[0].hi)
    }

    /// The same mesh with every vertex mapped by `f` (BVH rebuilt).
    pub fn map(&self, f: impl Fn(&Vec3) -> Vec3) -> Result<TriMesh, MeshError> {
        TriMesh::new(
            self.vertices.iter().map(f).collect(),
            self.triangles.clone(),
        )
    }

    /// The nearest `t` in `(t_min, t_max)` where `ray` (unit direction) meets a
    /// triangle.
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<f64> {
        let inv = ray.dir.map(|d| 1.0 / d);
        let mut best = t_max;
        let mut found = false;
        // The median split halves every node, so the depth is at most log2(triangles)
        // + 1 and the stack (one pending sibling per level) never holds 64.
        let mut stack = [(0u32, 0.0f64); 64];
        let mut top = 0usize;
        let root = &self.nodes[0];
        stack[0] = (0, box_entry(ray, &inv, &root.lo, &root.hi, t_min, best)?);
        top += 1;
        while top > 0 {
            top -= 1;
            let (n, entry) = stack[top];
            if entry >= best {
                continue;
            }
            let node = &self.nodes[n as usize];
            if node.count > 0 {
                let first = node.first as usize;
                for tri in &self.tris[first..first + node.count as usize] {
                    if let Some(t) = triangle_hit(ray, tri, t_min, best) {
                        best = t;
                        found = true;
                    }
                }
                continue;
            }
            let (left, right) = (n + 1, node.first);
            let hit = |c: u32| {
                let c_node = &self.nodes[c as usize];
                box_entry(ray, &inv, &c_node.lo, &c_node.hi, t_min, best).map(|t| (c, t))
            };
            let mut push = |item: (u32, f64)| {
                if top < stack.len() {
                    stack[top] = item;
                    top += 1;
                }
            };
            match (hit(left), hit(right)) {
                (Some(a), Some(b)) => {
                    // Nearer last, so it is popped first.
                    if a.1 <= b.1 {
                        push(b);
                        push(a);
                    } else {
                        push(a);
                        push(b);
                    }
                }
                (Some(a), None) | (None, Some(a)) => push(a),
                (None, None) => {}
            }
        }
        found.then_some(best)
    }

    /// Every triangle tested, no BVH: the reference for the BVH.
    pub fn intersect_brute_force(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<f64> {
        let mut best = t_max;
        let mut found = false;
        for tri in &self.tris {
            if let Some(t) = triangle_hit(ray, tri, t_min, best) {
                best = t;
                found = true;
            }
        }
        found.then_some(best)
    }

    /// Distance from `p` to the nearest point of the surface (unsigned).
    pub fn unsigned_distance(&self, p: &Vec3) -> f64 {
        let mut best_sq = f64::INFINITY;
        let mut stack = vec![0u32];
        while let Some(n) = stack.pop() {
            let node = &self.nodes[n as usize];
            let d = (node.lo - p).sup(&(p - node.hi)).sup(&Vec3::zeros());
            if d.norm_squared() >= best_sq {
                continue;
            }
            if node.count > 0 {
                let first = node.first as usize;
                for tri in &self.tris[first..first + node.count as usize] {
                    best_sq = best_sq.min(point_triangle_sq(p, tri));
                }
            } else {
                stack.push(node.first);
                stack.push(n + 1);
            }
        }
        best_sq.sqrt()
    }

    /// Signed distance from `p` to the surface, negative inside. Inside means an odd
    /// number of crossings along a fixed oblique ray, which is right for a closed mesh.
    pub fn distance(&self, p: &Vec3) -> f64 {
        let d = self.unsigned_distance(p);
        if self.crossings(p) % 2 == 1 {
            -d
        } else {
            d
        }
    }

    /// Crossings of the surface by the ray from `p` along a fixed direction chosen not
    /// to line up with mesh edges built on axis-aligned grids.
    fn crossings(&self, p: &Vec3) -> usize {
        let ray = Ray::new(*p, Vec3::new(0.5773, 0.3141, 0.7539));
        let mut count = 0;
        let mut t = 0.0;
        while let Some(hit) = self.intersect(&ray, t, f64::INFINITY) {
            count += 1;
            // Past this crossing (a hit on a shared edge counts once).
            t = hit + 1e-9 * (1.0 + hit);
        }
        count
    }

    /// The perimeter of the convex hull of this mesh's cross-section by the plane
    /// `normal . p = offset`, computed from the triangle edges the plane cuts (not by ray
    /// casting), in the plane coordinates `(p . u, p . v)`; also the points. An
    /// independent check on [`super::truth::cross_section`].
    pub fn plane_section(&self, normal: &Vec3, offset: f64, u: &Vec3, v: &Vec3) -> Vec<[f64; 2]> {
        let mut out = Vec::new();
        for t in &self.triangles {
            let c = t.map(|i| self.vertices[i as usize]);
            let s = c.map(|p| normal.dot(&p) - offset);
            for (i, j) in [(0, 1), (1, 2), (2, 0)] {
                if (s[i] < 0.0) != (s[j] < 0.0) {
                    let f = s[i] / (s[i] - s[j]);
                    let p = c[i] + (c[j] - c[i]) * f;
                    out.push([p.dot(u), p.dot(v)]);
                } else if s[i] == 0.0 {
                    out.push([c[i].dot(u), c[i].dot(v)]);
                }
            }
        }
        out
    }
}

/// Builds the subtree over `order` (whose first element is at `offset` in the final
/// order), appending nodes; returns the subtree root's index.
fn build(
    nodes: &mut Vec<Node>,
    order: &mut [u32],
    offset: usize,
    centroids: &[Vec3],
    corners: &dyn Fn(u32) -> [Vec3; 3],
) -> u32 {
    let mut lo = Vec3::repeat(f64::INFINITY);
    let mut hi = Vec3::repeat(f64::NEG_INFINITY);
    let mut c_lo = lo;
    let mut c_hi = hi;
    for &i in order.iter() {
        for p in corners(i) {
            lo = lo.inf(&p);
            hi = hi.sup(&p);
        }
        let c = centroids[i as usize];
        c_lo = c_lo.inf(&c);
        c_hi = c_hi.sup(&c);
    }
    let index = nodes.len() as u32;
    nodes.push(Node {
        lo,
        hi,
        first: offset as u32,
        count: order.len() as u32,
    });
    let extent = c_hi - c_lo;
    if order.len() <= LEAF_SIZE || extent.max() <= 0.0 {
        return index;
    }
    let axis = extent.imax();
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| {
        centroids[a as usize][axis].total_cmp(&centroids[b as usize][axis])
    });
    let (left, right) = order.split_at_mut(mid);
    build(nodes, left, offset, centroids, corners);
    let r = build(nodes, right, offset + mid, centroids, corners);
    let node = &mut nodes[index as usize];
    node.first = r;
    node.count = 0;
    index
}

/// Where a ray enters the box, clipped to `(t_min, t_max)`; `None` if it misses.
#[inline]
fn box_entry(ray: &Ray, inv: &Vec3, lo: &Vec3, hi: &Vec3, t_min: f64, t_max: f64) -> Option<f64> {
    let (mut t0, mut t1) = (t_min, t_max);
    for i in 0..3 {
        if ray.dir[i] == 0.0 {
            // Parallel to this slab: inside it (faces included) or never.
            if ray.origin[i] < lo[i] || ray.origin[i] > hi[i] {
                return None;
            }
            continue;
        }
        let a = (lo[i] - ray.origin[i]) * inv[i];
        let b = (hi[i] - ray.origin[i]) * inv[i];
        let (near, far) = if a <= b { (a, b) } else { (b, a) };
        if near > t0 {
            t0 = near;
        }
        if far < t1 {
            t1 = far;
        }
    }
    // A hair of slack so rounding never culls a hit on the box's faces.
    let slack = 1e-12 * (1.0 + t0.abs());
    (t0 <= t1 + slack).then_some(t0)
}

/// Moller-Trumbore: `tri` is `[a, b - a, c - a]`.
#[inline]
fn triangle_hit(ray: &Ray, tri: &[Vec3; 3], t_min: f64, t_max: f64) -> Option<f64> {
    let [a, e1, e2] = tri;
    let pv = ray.dir.cross(e2);
    let det = e1.dot(&pv);
    if det.abs() < 1e-300 {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - a;
    let u = s.dot(&pv) * inv;
    if !(-EDGE_SLACK..=1.0 + EDGE_SLACK).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = ray.dir.dot(&q) * inv;
    if v < -EDGE_SLACK || u + v > 1.0 + EDGE_SLACK {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t > t_min && t < t_max).then_some(t)
}

/// Squared distance from `p` to the triangle `[a, b - a, c - a]` (Ericson's closest
/// point by Voronoi regions).
fn point_triangle_sq(p: &Vec3, tri: &[Vec3; 3]) -> f64 {
    let [a, ab, ac] = *tri;
    let (b, c) = (a + ab, a + ac);
    let ap = p - a;
    let (d1, d2) = (ab.dot(&ap), ac.dot(&ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return ap.norm_squared();
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(&bp), ac.dot(&bp));
    if d3 >= 0.0 && d4 <= d3 {
        return bp.norm_squared();
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        let v = d1 / (d1 - d3);
        return (p - (a + ab * v)).norm_squared();
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(&cp), ac.dot(&cp));
    if d6 >= 0.0 && d5 <= d6 {
        return cp.norm_squared();
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        let w = d2 / (d2 - d6);
        return (p - (a + ac * w)).norm_squared();
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
        return (p - (b + (c - b) * w)).norm_squared();
    }
    let denom = 1.0 / (va + vb + vc);
    let (v, w) = (vb * denom, vc * denom);
    (p - (a + ab * v + ac * w)).norm_squared()
}

/// A mesh file as read: vertices, triangles (polygons fanned) and each triangle's part.
#[derive(Debug, Clone, PartialEq)]
pub struct MeshFile {
    pub vertices: Vec<Vec3>,
    pub triangles: Vec<[u32; 3]>,
    /// Per triangle, an index into `part_names`.
    pub parts: Vec<u32>,
    /// Part names in order of first appearance (`"default"` for faces before any OBJ
    /// group, the number for an unnamed PLY part value).
    pub part_names: Vec<String>,
}

impl MeshFile {
    /// Reads a `.ply` or `.obj` file.
    pub fn read(path: &Path) -> Result<MeshFile, MeshError> {
        let name = path.display().to_string();
        let ext = path
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        let parse: fn(&[u8]) -> Result<MeshFile, MeshError> = match ext.as_deref() {
            Some("ply") => parse_ply,
            Some("obj") => parse_obj,
            _ => return Err(MeshError::UnknownFormat { path: name }),
        };
        let bytes = std::fs::read(path).map_err(|e| MeshError::Io {
            path: name.clone(),
            reason: e.to_string(),
        })?;
        parse(&bytes).map_err(|e| MeshError::Io {
            path: name,
            reason: e.to_string(),
        })
    }

    /// The index of part `name`.
    pub fn part_index(&self, name: &str) -> Result<u32, MeshError> {
        self.part_names
            .iter()
            .position(|n| n == name)
            .map(|i| i as u32)
            .ok_or_else(|| MeshError::NoPart {
                name: name.to_string(),
                known: self.part_names.join(", "),
            })
    }

    /// The triangles of the parts `indices` as one mesh (all vertices kept).
    pub fn parts_mesh(&self, indices: &[u32]) -> Result<TriMesh, MeshError> {
        let tris = self
            .triangles
            .iter()
            .zip(&self.parts)
            .filter(|(_, p)| indices.contains(p))
            .map(|(t, _)| *t)
            .collect();
        TriMesh::new(self.vertices.clone(), tris)
    }

    /// Part `name` as a mesh.
    pub fn part(&self, name: &str) -> Result<TriMesh, MeshError> {
        self.parts_mesh(&[self.part_index(name)?])
    }

    /// The whole file as one mesh.
    pub fn mesh(&self) -> Result<TriMesh, MeshError> {
        TriMesh::new(self.vertices.clone(), self.triangles.clone())
    }
}

/// Fans polygon `face` (vertex indices, checked) into triangles.
fn push_polygon(
    out: &mut MeshFile,
    face: usize,
    indices: &[i64],
    part: u32,
) -> Result<(), MeshError> {
    if indices.len() < 3 {
        return Err(MeshError::ShortFace {
            face,
            count: indices.len(),
        });
    }
    let n = out.vertices.len();
    let mut idx = Vec::with_capacity(indices.len());
    for &i in indices {
        if i < 0 || i as u64 >= n as u64 {
            return Err(MeshError::BadIndex {
                face,
                index: i,
                vertices: n,
            });
        }
        idx.push(i as u32);
    }
    for k in 1..idx.len() - 1 {
        out.triangles.push([idx[0], idx[k], idx[k + 1]]);
        out.parts.push(part);
    }
    Ok(())
}

/// Parses a PLY mesh: the `vertex` element's x, y, z (any numeric type), the `face`
/// element's `vertex_indices` (or `vertex_index`) list and optional integer `part`.
pub fn parse_ply(bytes: &[u8]) -> Result<MeshFile, MeshError> {
    let header = ply::parse_header(bytes).map_err(|e| MeshError::Ply(e.to_string()))?;
    let perr = |s: String| MeshError::Ply(s);
    let vertex = header
        .elements
        .iter()
        .position(|e| e.name == "vertex")
        .ok_or_else(|| perr("the header has no vertex element".into()))?;
    let face = header
        .elements
        .iter()
        .position(|e| e.name == "face")
        .ok_or_else(|| perr("the header has no face element (a mesh needs faces)".into()))?;
    let v_el = &header.elements[vertex];
    let axes: Vec<usize> = ["x", "y", "z"]
        .iter()
        .map(|a| {
            v_el.properties
                .iter()
                .position(|p| matches!(p, PlyProperty::Scalar { name, .. } if name == a))
                .ok_or_else(|| {
                    perr(format!(
                        "line {}: element vertex has no scalar '{a}' property",
                        v_el.line
                    ))
                })
        })
        .collect::<Result<_, _>>()?;
    let f_el = &header.elements[face];
    let list = f_el
        .properties
        .iter()
        .position(|p| {
            matches!(p, PlyProperty::List { name, .. }
                if name == "vertex_indices" || name == "vertex_index")
        })
        .ok_or_else(|| {
            perr(format!(
                "line {}: element face has no 'vertex_indices' list property",
                f_el.line
            ))
        })?;
    if let PlyProperty::List { item, .. } = &f_el.properties[list] {
        if matches!(item, Datatype::Float32 | Datatype::Float64) {
            return Err(perr(format!(
                "line {}: face vertex indices must be integers",
                f_el.line
            )));
        }
    }
    let part_prop = f_el
        .properties
        .iter()
        .position(|p| matches!(p, PlyProperty::Scalar { name, .. } if name == "part"));
    // Part names from `comment part N NAME`.
    let mut named: Vec<(i64, String)> = Vec::new();
    for c in &header.comments {
        let w: Vec<&str> = c.split_whitespace().collect();
        if let ["part", n, name] = w.as_slice() {
            if let Ok(n) = n.parse::<i64>() {
                named.push((n, (*name).to_string()));
            }
        }
    }
    let mut out = MeshFile {
        vertices: Vec::new(),
        triangles: Vec::new(),
        parts: Vec::new(),
        part_names: Vec::new(),
    };
    let mut part_ids: Vec<i64> = Vec::new();
    let mut part_of = |value: i64, names: &mut Vec<String>| -> u32 {
        if let Some(i) = part_ids.iter().position(|&v| v == value) {
            return i as u32;
        }
        part_ids.push(value);
        names.push(
            named
                .iter()
                .find(|(n, _)| *n == value)
                .map_or_else(|| value.to_string(), |(_, s)| s.clone()),
        );
        (part_ids.len() - 1) as u32
    };
    if face < vertex {
        return Err(perr(
            "the face element comes before the vertex element".into(),
        ));
    }
    let mut reader = Body::new(bytes, header.data_offset, header.encoding, header.end_line);
    let mut values: Vec<f64> = Vec::new();
    let mut list_values: Vec<i64> = Vec::new();
    for (e, element) in header.elements.iter().enumerate() {
        for index in 0..element.count {
            reader.start_instance(&element.name, index, element.count)?;
            values.clear();
            let mut face_list = Vec::new();
            for (k, p) in element.properties.iter().enumerate() {
                match p {
                    PlyProperty::Scalar { datatype, name } => {
                        values.push(reader.scalar(*datatype, &element.name, name, index)?);
                    }
                    PlyProperty::List { count, item, name } => {
                        list_values.clear();
                        let n = reader.scalar(*count, &element.name, name, index)?;
                        if !(0.0..=1e9).contains(&n) || n.fract() != 0.0 {
                            return Err(perr(format!(
                                "{}: bad list length {n} in {} {index}",
                                reader.position(),
                                element.name
                            )));
                        }
                        for _ in 0..n as usize {
                            list_values
                                .push(reader.scalar(*item, &element.name, name, index)? as i64);
                        }
                        if e == face && k == list {
                            face_list = list_values.clone();
                        }
                    }
                }
            }
            reader.end_instance(&element.name)?;
            if e == vertex {
                // `values` holds the scalars in declaration order, lists skipped.
                let scalar_pos = |prop: usize| {
                    element.properties[..prop]
                        .iter()
                        .filter(|p| matches!(p, PlyProperty::Scalar { .. }))
                        .count()
                };
                let v = Vec3::new(
                    values[scalar_pos(axes[0])],
                    values[scalar_pos(axes[1])],
                    values[scalar_pos(axes[2])],
                );
                if !v.iter().all(|c| c.is_finite()) {
                    return Err(MeshError::NonFinite {
                        index: out.vertices.len(),
                    });
                }
                out.vertices.push(v);
            } else if e == face {
                let part = match part_prop {
                    Some(pp) => {
                        let pos = element.properties[..pp]
                            .iter()
                            .filter(|p| matches!(p, PlyProperty::Scalar { .. }))
                            .count();
                        values[pos] as i64
                    }
                    None => 0,
                };
                let id = part_of(part, &mut out.part_names);
                push_polygon(&mut out, index as usize, &face_list, id)?;
            }
        }
    }
    if out.triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    Ok(out)
}

/// Reads PLY body values one by one, ascii or binary.
struct Body<'a> {
    bytes: &'a [u8],
    pos: usize,
    encoding: PlyEncoding,
    /// Ascii: the tokens of the current line and the next one to use, and its number.
    tokens: Vec<&'a str>,
    next_token: usize,
    line: usize,
}

impl<'a> Body<'a> {
    fn new(bytes: &'a [u8], pos: usize, encoding: PlyEncoding, end_line: usize) -> Body<'a> {
        Body {
            bytes,
            pos,
            encoding,
            tokens: Vec::new(),
            next_token: 0,
            line: end_line,
        }
    }

    fn position(&self) -> String {
        match self.encoding {
            PlyEncoding::Ascii => format!("line {}", self.line),
            _ => format!("byte offset {}", self.pos),
        }
    }

    /// Ascii: reads the next non-empty line of the element instance.
    fn start_instance(&mut self, element: &str, index: u64, count: u64) -> Result<(), MeshError> {
        if self.encoding != PlyEncoding::Ascii {
            return Ok(());
        }
        loop {
            if self.pos >= self.bytes.len() {
                return Err(MeshError::Ply(format!(
                    "line {}: the file ends after {index} of {count} {element} lines",
                    self.line
                )));
            }
            let rest = &self.bytes[self.pos..];
            let end = rest.iter().position(|&b| b == b'\n').unwrap_or(rest.len());
            self.pos += (end + 1).min(rest.len());
            self.line += 1;
            let text = std::str::from_utf8(&rest[..end]).map_err(|_| {
                MeshError::Ply(format!("line {}: {element} line is not text", self.line))
            })?;
            self.tokens = text.split_ascii_whitespace().collect();
            self.next_token = 0;
            if !self.tokens.is_empty() {
                return Ok(());
            }
        }
    }

    fn end_instance(&mut self, element: &str) -> Result<(), MeshError> {
        if self.encoding == PlyEncoding::Ascii && self.next_token != self.tokens.len() {
            return Err(MeshError::Ply(format!(
                "line {}: {element} line has {} values, its properties need {}",
                self.line,
                self.tokens.len(),
                self.next_token
            )));
        }
        Ok(())
    }

    fn scalar(
        &mut self,
        datatype: Datatype,
        element: &str,
        property: &str,
        index: u64,
    ) -> Result<f64, MeshError> {
        match self.encoding {
            PlyEncoding::Ascii => {
                let token = self.tokens.get(self.next_token).ok_or_else(|| {
                    MeshError::Ply(format!(
                        "line {}: {element} line has {} values, its properties need more",
                        self.line,
                        self.tokens.len()
                    ))
                })?;
                self.next_token += 1;
                let v = token.parse::<f64>().ok().filter(|v| {
                    matches!(datatype, Datatype::Float32 | Datatype::Float64) || v.fract() == 0.0
                });
                v.ok_or_else(|| {
                    MeshError::Ply(format!(
                        "line {}: '{token}' is not a valid {} for {element} property '{property}'",
                        self.line,
                        ply::type_name(datatype)
                    ))
                })
            }
            enc => {
                let size = datatype.size();
                let raw = self.bytes.get(self.pos..self.pos + size).ok_or_else(|| {
                    MeshError::Ply(format!(
                        "byte offset {}: the data ends inside {element} {index}",
                        self.pos
                    ))
                })?;
                let mut le = [0u8; 8];
                le[..size].copy_from_slice(raw);
                if enc == PlyEncoding::BinaryBigEndian {
                    le[..size].reverse();
                }
                self.pos += size;
                Ok(datatype.read_le_f64(&le))
            }
        }
    }
}

/// Parses a Wavefront OBJ mesh: `v x y z [w]`, `f i j k ...` (`i`, `i/t`, `i//n`,
/// `i/t/n`; negative indices count back from the last vertex), `g` / `o` start a part;
/// texture, normal, material, smoothing, line and point statements are ignored.
pub fn parse_obj(bytes: &[u8]) -> Result<MeshFile, MeshError> {
    let text = std::str::from_utf8(bytes).map_err(|_| MeshError::Obj {
        line: 1 + bytes
            .iter()
            .take(
                std::str::from_utf8(bytes)
                    .err()
                    .map_or(0, |e| e.valid_up_to()),
            )
            .filter(|&&b| b == b'\n')
            .count(),
        reason: "not UTF-8 text".into(),
    })?;
    let mut out = MeshFile {
        vertices: Vec::new(),
        triangles: Vec::new(),
        parts: Vec::new(),
        part_names: Vec::new(),
    };
    let mut part: Option<u32> = None;
    let mut faces = 0usize;
    let mut idx: Vec<i64> = Vec::new();
    for (n, raw) in text.lines().enumerate() {
        let line = n + 1;
        let content = raw.split('#').next().unwrap_or("").trim();
        let mut words = content.split_whitespace();
        let Some(keyword) = words.next() else {
            continue;
        };
        let bad = |reason: String| MeshError::Obj { line, reason };
        match keyword {
            "v" => {
                let c: Vec<&str> = words.collect();
                if c.len() < 3 || c.len() > 4 {
                    return Err(bad(format!(
                        "a vertex needs 3 coordinates (4 with w), got {}",
                        c.len()
                    )));
                }
                let mut v = [0.0; 3];
                for (k, w) in c.iter().take(3).enumerate() {
                    v[k] = w
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| bad(format!("'{w}' is not a finite number")))?;
                }
                out.vertices.push(Vec3::new(v[0], v[1], v[2]));
            }
            "f" => {
                idx.clear();
                for w in words {
                    let first = w.split('/').next().unwrap_or("");
                    let i: i64 = first
                        .parse()
                        .map_err(|_| bad(format!("'{w}' is not a vertex index")))?;
                    let n = out.vertices.len() as i64;
                    idx.push(match i {
                        0 => return Err(bad("vertex index 0 (OBJ counts from 1)".into())),
                        i if i > 0 => i - 1,
                        i => n + i,
                    });
                }
                let p = match part {
                    Some(p) => p,
                    None => {
                        out.part_names.push("default".into());
                        let p = (out.part_names.len() - 1) as u32;
                        part = Some(p);
                        p
                    }
                };
                push_polygon(&mut out, faces, &idx, p).map_err(|e| bad(e.to_string()))?;
                faces += 1;
            }
            "g" | "o" => {
                let name = words.collect::<Vec<_>>().join(" ");
                let name = if name.is_empty() {
                    "default".to_string()
                } else {
                    name
                };
                part = Some(match out.part_names.iter().position(|p| *p == name) {
                    Some(i) => i as u32,
                    None => {
                        out.part_names.push(name);
                        (out.part_names.len() - 1) as u32
                    }
                });
            }
            "vt" | "vn" | "vp" | "s" | "usemtl" | "mtllib" | "l" | "p" | "cstype" | "deg"
            | "curv" | "surf" | "parm" | "end" => {}
            other => return Err(bad(format!("unknown statement '{other}'"))),
        }
    }
    if out.triangles.is_empty() {
        return Err(MeshError::Empty);
    }
    Ok(out)
}

/// Writes a mesh with parts as binary little-endian PLY: float x y z; faces as a uchar
/// count and int indices, then a uchar `part`; one `comment part N NAME` per part.
pub fn write_ply(file: &MeshFile, comment: &str) -> Vec<u8> {
    let mut head = String::from("ply\nformat binary_little_endian 1.0\n");
    for line in comment.lines() {
        head.push_str(&format!("comment {line}\n"));
    }
    for (i, name) in file.part_names.iter().enumerate() {
        head.push_str(&format!("comment part {i} {name}\n"));
    }
    head.push_str(&format!(
        "element vertex {}\nproperty float x\nproperty float y\nproperty float z\n\
         element face {}\nproperty list uchar int vertex_indices\nproperty uchar part\nend_header\n",
        file.vertices.len(),
        file.triangles.len()
    ));
    let mut out = head.into_bytes();
    for v in &file.vertices {
        for c in v.iter() {
            out.extend_from_slice(&(*c as f32).to_le_bytes());
        }
    }
    for (t, p) in file.triangles.iter().zip(&file.parts) {
        out.push(3);
        for i in t {
            out.extend_from_slice(&(*i as i32).to_le_bytes());
        }
        out.push(u8::try_from(*p).unwrap_or(u8::MAX));
    }
    out
}

/// Writes a mesh with parts as OBJ text (`g NAME` before each part's faces).
pub fn write_obj(file: &MeshFile) -> String {
    let mut s = String::new();
    for v in &file.vertices {
        s.push_str(&format!("v {} {} {}\n", v.x, v.y, v.z));
    }
    let mut current = None;
    for (t, p) in file.triangles.iter().zip(&file.parts) {
        if current != Some(*p) {
            let name = file.part_names.get(*p as usize).map_or("default", |n| n);
            s.push_str(&format!("g {name}\n"));
            current = Some(*p);
        }
        s.push_str(&format!("f {} {} {}\n", t[0] + 1, t[1] + 1, t[2] + 1));
    }
    s
}

/// A UV sphere of `rings` latitude bands and `segments` longitude steps: a closed mesh
/// whose vertices lie on the sphere (for tests and benchmarks).
pub fn uv_sphere(center: Vec3, radius: f64, rings: usize, segments: usize) -> TriMesh {
    let rings = rings.max(2);
    let segments = segments.max(3);
    let mut vertices = vec![center + Vec3::new(0.0, 0.0, radius)];
    for i in 1..rings {
        let theta = std::f64::consts::PI * i as f64 / rings as f64;
        for j in 0..segments {
            let phi = std::f64::consts::TAU * j as f64 / segments as f64;
            vertices.push(
                center
                    + radius
                        * Vec3::new(
                            theta.sin() * phi.cos(),
                            theta.sin() * phi.sin(),
                            theta.cos(),
                        ),
            );
        }
    }
    vertices.push(center - Vec3::new(0.0, 0.0, radius));
    let south = (vertices.len() - 1) as u32;
    let ring = |i: usize, j: usize| (1 + (i - 1) * segments + j % segments) as u32;
    let mut triangles = Vec::new();
    for j in 0..segments {
        triangles.push([0, ring(1, j), ring(1, j + 1)]);
        triangles.push([south, ring(rings - 1, j + 1), ring(rings - 1, j)]);
    }
    for i in 1..rings - 1 {
        for j in 0..segments {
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
    // Indices are in range and coordinates finite by construction.
    match TriMesh::new(vertices, triangles) {
        Ok(m) => m,
        Err(e) => unreachable!("a UV sphere is a valid mesh: {e}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::rng::SplitMix64;

    fn unit(rng: &mut SplitMix64) -> Vec3 {
        Vec3::new(rng.gaussian(), rng.gaussian(), rng.gaussian()).normalize()
    }

    #[test]
    fn bvh_agrees_with_brute_force() {
        let mesh = uv_sphere(Vec3::new(0.1, -0.2, 0.3), 0.5, 40, 64);
        let mut rng = SplitMix64::new(9);
        let mut hits = 0;
        for _ in 0..3000 {
            let origin = unit(&mut rng) * 2.0;
            let target = unit(&mut rng) * 0.6;
            let ray = Ray::new(origin, target - origin);
            let a = mesh.intersect(&ray, 0.0, 10.0);
            let b = mesh.intersect_brute_force(&ray, 0.0, 10.0);
            assert_eq!(a, b, "{ray:?}");
            hits += usize::from(a.is_some());
            // From inside: the exit.
            let inside = Ray::new(Vec3::new(0.1, -0.2, 0.3), target);
            assert_eq!(
                mesh.intersect(&inside, 0.0, 10.0),
                mesh.intersect_brute_force(&inside, 0.0, 10.0)
            );
        }
        assert!(hits > 1000, "{hits}");
    }

    #[test]
    fn hits_are_on_the_sphere_and_distances_signed() {
        let (c, r) = (Vec3::new(0.0, 0.0, 1.0), 0.4);
        let mesh = uv_sphere(c, r, 64, 128);
        let mut rng = SplitMix64::new(1);
        for _ in 0..500 {
            let o = c + unit(&mut rng) * 3.0;
            let ray = Ray::new(o, c - o);
            let t = mesh
                .intersect(&ray, 0.0, 10.0)
                .expect("aimed at the centre");
            // A chord of the polyhedron is inside the sphere by at most r (1 - cos).
            let d = (ray.at(t) - c).norm();
            assert!(d <= r + 1e-12 && d > r * (1.0 - 1e-3), "{d}");
        }
        assert!(mesh.distance(&c) < -0.39);
        assert!((mesh.distance(&(c + Vec3::new(1.0, 0.0, 0.0))) - 0.6).abs() < 1e-3);
    }

    #[test]
    fn rays_through_edges_and_vertices_do_not_slip_through() {
        // A unit cube as 12 triangles; rays straight down through its edges, face
        // diagonals and corners all hit the top.
        let file = parse_obj(CUBE_OBJ.as_bytes()).expect("cube");
        let mesh = file.mesh().expect("mesh");
        for x in [0.0, 0.25, 0.5, 1.0] {
            for y in [0.0, 0.25, 0.5, 0.75, 1.0] {
                let ray = Ray::new(Vec3::new(x, y, 5.0), -Vec3::z());
                let t = mesh.intersect(&ray, 0.0, 10.0);
                assert_eq!(t, Some(4.0), "({x}, {y})");
            }
        }
        assert!((mesh.distance(&Vec3::new(0.5, 0.5, 0.5)) + 0.5).abs() < 1e-12);
        assert!((mesh.distance(&Vec3::new(2.0, 0.5, 0.5)) - 1.0).abs() < 1e-12);
    }

    const CUBE_OBJ: &str = "# unit cube\n\
        v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        g box\n\
        f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\n\
        f 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n";

    #[test]
    fn ply_ascii_binary_and_obj_read_the_same_mesh() {
        let obj = parse_obj(CUBE_OBJ.as_bytes()).expect("cube");
        assert_eq!(obj.triangles.len(), 12);
        assert_eq!(obj.part_names, ["box"]);
        let bin = parse_ply(&write_ply(&obj, "a cube")).expect("binary");
        assert_eq!(bin.vertices, obj.vertices);
        assert_eq!(bin.triangles, obj.triangles);
        assert_eq!(bin.part_names, ["box"]);
        let again = parse_obj(write_obj(&bin).as_bytes()).expect("obj");
        assert_eq!(again, obj);
        // Ascii with quads (fanned), double coordinates, a big-endian twin.
        let ascii = "ply\nformat ascii 1.0\nelement vertex 4\nproperty double x\n\
            property double y\nproperty double z\nelement face 1\n\
            property list uchar uint vertex_indices\nend_header\n\
            0 0 0\n1 0 0\n1 1 0\n0 1 0\n4 0 1 2 3\n";
        let quad = parse_ply(ascii.as_bytes()).expect("ascii");
        assert_eq!(quad.triangles, [[0, 1, 2], [0, 2, 3]]);
        assert_eq!(quad.part_names, ["0"]);
        let mut be = b"ply\nformat binary_big_endian 1.0\nelement vertex 3\nproperty float x\n\
            property float y\nproperty float z\nelement face 1\n\
            property list uchar int vertex_indices\nend_header\n"
            .to_vec();
        for v in [0.0f32, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0] {
            be.extend_from_slice(&v.to_be_bytes());
        }
        be.push(3);
        for i in [0i32, 1, 2] {
            be.extend_from_slice(&i.to_be_bytes());
        }
        let tri = parse_ply(&be).expect("big endian");
        assert_eq!(tri.vertices[1], Vec3::new(1.0, 0.0, 0.0));
        assert_eq!(tri.triangles, [[0, 1, 2]]);
    }

    #[test]
    fn bad_files_name_the_problem() {
        let err = |r: Result<MeshFile, MeshError>| r.expect_err("refused").to_string();
        let head = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\n\
            property float y\nproperty float z\nelement face 1\n\
            property list uchar int vertex_indices\nend_header\n";
        let e = err(parse_ply(
            format!("{head}0 0 0\n1 0 0\n0 1 0\n3 0 1 7\n").as_bytes(),
        ));
        assert!(e.contains("vertex 7") && e.contains("3 vertices"), "{e}");
        let e = err(parse_ply(format!("{head}0 0 0\n1 0 0\n").as_bytes()));
        assert!(e.contains("ends after 2 of 3 vertex"), "{e}");
        let e = err(parse_ply(
            format!("{head}0 0 0\n1 zero 0\n0 1 0\n3 0 1 2\n").as_bytes(),
        ));
        assert!(e.contains("'zero'") && e.contains("line 11"), "{e}");
        let e = err(parse_ply(
            format!("{head}0 0 0\n1 0 0\n0 1 0\n2 0 1\n").as_bytes(),
        ));
        assert!(e.contains("2 vertices"), "{e}");
        let e = err(parse_ply(b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\nproperty float z\nend_header\n"));
        assert!(e.contains("no face element"), "{e}");
        let e = err(parse_ply(b"plx\n"));
        assert!(e.contains("not a PLY file"), "{e}");
        let mut bin = write_ply(&parse_obj(CUBE_OBJ.as_bytes()).expect("cube"), "");
        bin.truncate(bin.len() - 7);
        let e = err(parse_ply(&bin));
        assert!(e.contains("data ends inside face 11"), "{e}");
        let e = err(parse_obj(b"v 0 0 0\nv 1 0\n"));
        assert!(e.contains("line 2") && e.contains("3 coordinates"), "{e}");
        let e = err(parse_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n"));
        assert!(e.contains("line 4") && e.contains("vertex 3"), "{e}");
        let e = err(parse_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n"));
        assert!(e.contains("index 0"), "{e}");
        let e = err(parse_obj(b"v 0 0 0\nv nan 0 0\n"));
        assert!(e.contains("'nan'"), "{e}");
        let e = err(parse_obj(b"v 0 0 0\n"));
        assert!(e.contains("no faces"), "{e}");
        let e = err(parse_obj(b"v 0 0 0\nbogus 1\n"));
        assert!(e.contains("unknown statement 'bogus'"), "{e}");
        let e = parse_obj(CUBE_OBJ.as_bytes())
            .expect("cube")
            .part("trunk")
            .expect_err("no such part")
            .to_string();
        assert!(e.contains("'trunk'") && e.contains("box"), "{e}");
        // Negative OBJ indices count back from the last vertex.
        let m = parse_obj(b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n").expect("relative");
        assert_eq!(m.triangles, [[0, 1, 2]]);
    }
}
