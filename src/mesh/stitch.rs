//! Stitching local triangle proposals into one consistent mesh.
//!
//! 1. Proposals of the same three points are merged; a triangle proposed by all three of
//!    its corners ranks first, by two next, then by best smallest angle, then by index.
//! 2. Triangles proposed by at least two corners are taken in that order; one is refused
//!    if it would give an edge a third triangle, or fold back over the triangle already on
//!    one of its edges (the two lie on the same side of the edge).
//! 3. Triangles proposed by one corner only are then taken, by the same rules, where they
//!    close a notch: at least two of their edges already lie on the mesh's boundary.
//! 4. Orientation: a breadth-first walk over shared edges gives each triangle the order
//!    opposite to its neighbour's on the shared edge; a triangle that cannot agree with
//!    all its neighbours (a Möbius band) is dropped. Each connected piece is then turned
//!    to face outward when it is closed (positive enclosed volume), else to the side the
//!    point normals point to (for most of its area).

use crate::camera::shapes::Vec3;
use std::collections::{HashMap, HashSet};
use std::hash::{BuildHasherDefault, Hasher};

/// A hasher for edge keys (already well mixed by [`edge_key`]'s packing): one
/// multiply-rotate per key, several times faster than std's SipHash here.
#[derive(Default, Clone, Copy)]
pub(crate) struct EdgeHasher(u64);

impl Hasher for EdgeHasher {
    fn finish(&self) -> u64 {
        self.0
    }
    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }
    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(5) ^ v).wrapping_mul(0x51_7c_c1_b7_27_22_0a_95);
    }
    fn write_u32(&mut self, v: u32) {
        self.write_u64(u64::from(v));
    }
    fn write_u128(&mut self, v: u128) {
        self.write_u64(v as u64);
        self.write_u64((v >> 64) as u64);
    }
}

/// A map keyed by [`edge_key`] (or by vertex index).
pub(crate) type EdgeMap<V> = HashMap<u64, V, BuildHasherDefault<EdgeHasher>>;

/// A set of [`edge_key`]s (or of [`face_key`]s).
pub(crate) type EdgeSet<K = u64> = HashSet<K, BuildHasherDefault<EdgeHasher>>;

/// The key of a triangle whatever its corners' order.
pub(crate) fn face_key(t: &[u32; 3]) -> u128 {
    let mut k = *t;
    k.sort_unstable();
    (u128::from(k[0]) << 64) | (u128::from(k[1]) << 32) | u128::from(k[2])
}

/// One local proposal: a triangle counter-clockwise around its proposer's normal.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Candidate {
    pub tri: [u32; 3],
    pub min_angle: f32,
}

/// The key of an undirected edge.
pub(crate) fn edge_key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    (u64::from(lo) << 32) | u64::from(hi)
}

/// The triangles on an edge (at most two are ever accepted): `u32::MAX` where none.
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The edge's other (higher-numbered) end.
    hi: u32,
    tris: [u32; 2],
    /// The first triangle's corner off the edge.
    third: u32,
}

impl Slot {
    fn count(&self) -> usize {
        usize::from(self.tris[0] != u32::MAX) + usize::from(self.tris[1] != u32::MAX)
    }
}

/// Every edge the selection may give a triangle, by its lower-numbered end: the edges
/// of vertex `v` are `slots[start[v]..start[v + 1]]`, each once. A row is a few
/// neighbours long and the rows of nearby vertices lie together, so a triangle's edges
/// are found with a short scan near the others' (a hash map's random probes were most
/// of the stitching's time on large clouds).
struct EdgeTable {
    start: Vec<u32>,
    slots: Vec<Slot>,
}

impl EdgeTable {
    /// The table of the edges of `tris` over `n` vertices, no triangle on any yet, and
    /// each triangle's slots (of its edges `t[k] -> t[k + 1]`).
    fn new(n: usize, tris: &[[u32; 3]]) -> (EdgeTable, Vec<[u32; 3]>) {
        // Room for every use of an edge by its lower end; each distinct edge is kept
        // once, where it is first met, and the rows are packed together afterwards.
        let mut room = vec![0u32; n + 1];
        for t in tris {
            for k in 0..3 {
                room[t[k].min(t[(k + 1) % 3]) as usize + 1] += 1;
            }
        }
        for v in 0..n {
            room[v + 1] += room[v];
        }
        let mut his = vec![0u32; room[n] as usize];
        let mut len = vec![0u32; n];
        let at: Vec<[u32; 3]> = tris
            .iter()
            .map(|t| {
                [0, 1, 2].map(|k| {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    let (lo, hi) = (a.min(b) as usize, a.max(b));
                    let s = room[lo] as usize;
                    let row = &mut his[s..s + len[lo] as usize + 1];
                    let used = row.len() - 1;
                    let k = row[..used]
                        .iter()
                        .position(|&h| h == hi)
                        .unwrap_or_else(|| {
                            row[used] = hi;
                            len[lo] += 1;
                            used
                        });
                    (s + k) as u32
                })
            })
            .collect();
        let mut start = vec![0u32; n + 1];
        for v in 0..n {
            start[v + 1] = start[v] + len[v];
        }
        let slots: Vec<Slot> = (0..n)
            .flat_map(|v| {
                let s = room[v] as usize;
                his[s..s + len[v] as usize].iter().map(|&hi| Slot {
                    hi,
                    tris: [u32::MAX; 2],
                    third: u32::MAX,
                })
            })
            .collect();
        // Each slot's place in its row is kept, so the packed place follows from the
        // row's two starts.
        let at = at
            .into_iter()
            .zip(tris)
            .map(|(at, t)| {
                [0, 1, 2].map(|k| {
                    let lo = t[k].min(t[(k + 1) % 3]) as usize;
                    at[k] - room[lo] + start[lo]
                })
            })
            .collect();
        (EdgeTable { start, slots }, at)
    }

    /// The slot of edge `{a, b}`, if it is in the table.
    fn find(&self, a: u32, b: u32) -> Option<usize> {
        let (lo, hi) = if a < b { (a, b) } else { (b, a) };
        let (s, e) = (
            self.start[lo as usize] as usize,
            self.start[lo as usize + 1] as usize,
        );
        self.slots[s..e]
            .iter()
            .position(|x| x.hi == hi)
            .map(|k| s + k)
    }

    /// The triangles on edge `{a, b}` (none when it is not in the table).
    fn on(&self, a: u32, b: u32) -> &[u32] {
        match self.find(a, b) {
            Some(k) => {
                let s = &self.slots[k];
                &s.tris[..s.count()]
            }
            None => &[],
        }
    }
}

struct Builder<'a> {
    pos: &'a [Vec3],
    tris: Vec<[u32; 3]>,
    edges: EdgeTable,
}

impl Builder<'_> {
    /// True when `t` may join: no edge full, no fold over a neighbour; with
    /// `need_boundary`, at least that many of its edges already have one triangle.
    /// `at`: the slots of its edges `t[k] -> t[k + 1]`.
    fn fits(&self, t: &[u32; 3], at: &[u32; 3], need_boundary: usize) -> bool {
        let mut on_boundary = 0;
        for k in 0..3 {
            let (a, b, d) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let s = &self.edges.slots[at[k] as usize];
            match s.count() {
                0 => {
                    // Too few edges left to reach need_boundary.
                    if on_boundary + (2 - k) < need_boundary {
                        return false;
                    }
                    continue;
                }
                1 => {}
                _ => return false,
            }
            on_boundary += 1;
            let c = s.third;
            if c == d {
                return false; // the same triangle again
            }
            let (pa, e) = (
                self.pos[a as usize],
                self.pos[b as usize] - self.pos[a as usize],
            );
            let e = e / e.norm();
            let side = |v: u32| {
                let w = self.pos[v as usize] - pa;
                w - e * e.dot(&w)
            };
            if side(c).dot(&side(d)) >= 0.0 {
                return false;
            }
        }
        on_boundary >= need_boundary
    }

    /// Adds `t` with its edges' slots `at` (each with room, as [`Self::fits`] checked).
    fn add(&mut self, t: [u32; 3], at: &[u32; 3]) {
        let id = self.tris.len() as u32;
        for k in 0..3 {
            let s = &mut self.edges.slots[at[k] as usize];
            if s.tris[0] == u32::MAX {
                s.tris[0] = id;
                s.third = t[(k + 2) % 3];
            } else {
                s.tris[1] = id;
            }
        }
        self.tris.push(t);
    }
}

/// Merges, selects and orients the proposals (see the module documentation).
pub(crate) fn stitch(pos: &[Vec3], normals: &[Vec3], mut cands: Vec<Candidate>) -> Vec<[u32; 3]> {
    // The proposals by proposer (`tri[0]`; the mesher pushes them in that order).
    if !cands.is_sorted_by_key(|c| c.tri[0]) {
        cands.sort_by_key(|c| c.tri[0]);
    }
    let n = pos.len();
    let mut start = vec![0u32; n + 1];
    for c in &cands {
        start[c.tri[0] as usize + 1] += 1;
    }
    for i in 0..n {
        start[i + 1] += start[i];
    }
    // Does corner `x` propose the triangle on {x, y, z}?
    let proposes = |x: u32, y: u32, z: u32| {
        let (s, e) = (start[x as usize] as usize, start[x as usize + 1] as usize);
        cands[s..e]
            .iter()
            .any(|c| (c.tri[1] == y && c.tri[2] == z) || (c.tri[1] == z && c.tri[2] == y))
    };
    // One group per triangle, kept from its lowest-numbered proposer (whose orientation
    // is the one a sort by corners would see first): (votes, best smallest angle, sorted
    // corners, oriented triangle). The smallest angle is the same from every corner.
    let mut groups: Vec<(u32, f32, [u32; 3], [u32; 3])> = Vec::with_capacity(cands.len() / 2);
    for c in &cands {
        let [a, b, d] = c.tri;
        let by_b = proposes(b, a, d);
        let by_d = proposes(d, a, b);
        if (by_b && b < a) || (by_d && d < a) {
            continue;
        }
        let mut key = c.tri;
        key.sort_unstable();
        groups.push((
            1 + u32::from(by_b) + u32::from(by_d),
            c.min_angle,
            key,
            c.tri,
        ));
    }
    // Most votes first, then the best smallest angle, then by corners: sorted on a packed
    // key (votes and the angle's bits, inverted so larger comes first; the angle is >= 0),
    // the rare runs of equal keys then by corners.
    let primary = |g: &(u32, f32, [u32; 3], [u32; 3])| {
        (u64::from(3u32.saturating_sub(g.0).min(3)) << 32) | u64::from(!g.1.max(0.0).to_bits())
    };
    let mut order: Vec<(u64, u32)> = if groups.len() < 1 << 30 {
        // The 34-bit key and the 30-bit index in one word: the same order, sorted faster.
        let mut packed: Vec<u64> = groups
            .iter()
            .enumerate()
            .map(|(k, g)| (primary(g) << 30) | k as u64)
            .collect();
        packed.sort_unstable();
        packed
            .iter()
            .map(|&p| (p >> 30, (p & ((1 << 30) - 1)) as u32))
            .collect()
    } else {
        let mut o: Vec<(u64, u32)> = groups
            .iter()
            .enumerate()
            .map(|(k, g)| (primary(g), k as u32))
            .collect();
        o.sort_unstable();
        o
    };
    let mut run = 0;
    while run < order.len() {
        let end = run + order[run..].partition_point(|o| o.0 == order[run].0);
        if end - run > 1 {
            order[run..end].sort_unstable_by_key(|o| groups[o.1 as usize].2);
        }
        run = end;
    }
    // The edges' slots found in the proposers' order (near in space from one group to
    // the next), then the groups in their ranked order with them.
    let oriented: Vec<[u32; 3]> = groups.iter().map(|g| g.3).collect();
    let (edges, at) = EdgeTable::new(pos.len(), &oriented);
    drop(oriented);
    let ranked: Vec<(u32, [u32; 3], [u32; 3])> = order
        .iter()
        .map(|o| {
            let g = &groups[o.1 as usize];
            (g.0, g.3, at[o.1 as usize])
        })
        .collect();
    drop(at);
    let mut b = Builder {
        pos,
        tris: Vec::with_capacity(ranked.len()),
        edges,
    };
    let split = ranked.partition_point(|g| g.0 >= 2);
    for g in &ranked[..split] {
        if b.fits(&g.1, &g.2, 0) {
            b.add(g.1, &g.2);
        }
    }
    let mut rest: Vec<([u32; 3], [u32; 3])> = ranked[split..].iter().map(|g| (g.1, g.2)).collect();
    for _ in 0..3 {
        let before = rest.len();
        rest.retain(|(t, at)| {
            if b.fits(t, at, 2) {
                b.add(*t, at);
                false
            } else {
                true
            }
        });
        if rest.len() == before {
            break;
        }
    }
    orient(pos, normals, &b.tris, &b.edges)
}

/// True when triangle `t` runs the edge `a -> b`.
fn runs(t: &[u32; 3], a: u32, b: u32) -> bool {
    (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b)
}

fn orient(pos: &[Vec3], normals: &[Vec3], tris: &[[u32; 3]], edges: &EdgeTable) -> Vec<[u32; 3]> {
    let n = tris.len();
    let mut out: Vec<[u32; 3]> = tris.to_vec();
    let mut seen = vec![false; n];
    let mut dropped = vec![false; n];
    let mut queue = std::collections::VecDeque::new();
    let mut result = Vec::with_capacity(n);
    for start in 0..n {
        if seen[start] {
            continue;
        }
        seen[start] = true;
        queue.push_back(start);
        let mut piece = Vec::new();
        while let Some(t) = queue.pop_front() {
            if dropped[t] {
                continue;
            }
            piece.push(t);
            let tri = out[t];
            for k in 0..3 {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                for &u in edges.on(a, b) {
                    let u = u as usize;
                    if u == t || dropped[u] {
                        continue;
                    }
                    if !seen[u] {
                        seen[u] = true;
                        if runs(&out[u], a, b) {
                            out[u] = [out[u][0], out[u][2], out[u][1]];
                        }
                        queue.push_back(u);
                    } else if runs(&out[u], a, b) {
                        dropped[u] = true;
                    }
                }
            }
        }
        piece.retain(|&t| !dropped[t]);
        // Closed when every edge of the piece has two live triangles.
        let closed = piece.iter().all(|&t| {
            let tri = out[t];
            (0..3).all(|k| {
                let on = edges.on(tri[k], tri[(k + 1) % 3]);
                on.len() == 2 && on.iter().all(|&u| !dropped[u as usize])
            })
        });
        let score: f64 = piece
            .iter()
            .map(|&t| {
                let [a, b, c] = out[t].map(|i| pos[i as usize]);
                let area_n = (b - a).cross(&(c - a));
                if closed {
                    a.dot(&b.cross(&c))
                } else {
                    let m: Vec3 = out[t].iter().map(|&i| normals[i as usize]).sum();
                    area_n.dot(&m)
                }
            })
            .sum();
        for &t in &piece {
            let tri = out[t];
            result.push(if score < 0.0 {
                [tri[0], tri[2], tri[1]]
            } else {
                tri
            });
        }
    }
    result
}
