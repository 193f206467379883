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

/// An edge's use so far (at most two triangles are ever accepted on one).
#[derive(Debug, Clone, Copy)]
struct Slot {
    /// The first triangle on it, and that triangle's corner off the edge.
    first: u32,
    third: u32,
    /// The number of triangles on it (low two bits), and the edge's place `k` in the
    /// first one (`first[k] -> first[k + 1]`, above them).
    state: u32,
}

impl Slot {
    const EMPTY: Slot = Slot {
        first: u32::MAX,
        third: u32::MAX,
        state: 0,
    };

    fn count(&self) -> u32 {
        self.state & 3
    }
}

/// Numbers the distinct edges of `tris` (over `n` vertices) and returns how many there
/// are and each triangle's edge numbers (of its edges `t[k] -> t[k + 1]`).
///
/// An edge is found in the row of its lower-numbered end (a few neighbours long), the
/// triangles taken in their given order: the proposers' order, so that one triangle's
/// rows lie near the last one's. The numbers are then packed row by row, so the edges
/// of nearby vertices keep nearby slots. (Looking each triangle's edges up in a hash
/// map as the ranked selection met them, at random places, was most of the stitching's
/// time on large clouds.)
fn number_edges(n: usize, tris: &[[u32; 3]]) -> (usize, Vec<[u32; 3]>) {
    // Room for every use of an edge by its lower end; each distinct edge is kept once,
    // where it is first met.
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
                let used = len[lo] as usize;
                let place = his[s..s + used]
                    .iter()
                    .position(|&h| h == hi)
                    .unwrap_or_else(|| {
                        his[s + used] = hi;
                        len[lo] += 1;
                        used
                    });
                (s + place) as u32
            })
        })
        .collect();
    // The rows packed: an edge's number is its row's packed start plus its place.
    let mut start = vec![0u32; n + 1];
    for v in 0..n {
        start[v + 1] = start[v] + len[v];
    }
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
    (start[n] as usize, at)
}

struct Builder<'a> {
    pos: &'a [Vec3],
    tris: Vec<[u32; 3]>,
    /// Per triangle, the triangle across each edge `t[k] -> t[k + 1]` (`u32::MAX`: none).
    links: Vec<[u32; 3]>,
    /// Per edge (numbered by [`number_edges`]), its use so far.
    edges: Vec<Slot>,
}

impl Builder<'_> {
    /// True when `t` may join: no edge full, no fold over a neighbour; with
    /// `need_boundary`, at least that many of its edges already have one triangle.
    /// `at`: the slots of its edges `t[k] -> t[k + 1]`.
    fn fits(&self, t: &[u32; 3], at: &[u32; 3], need_boundary: usize) -> bool {
        let mut on_boundary = 0;
        for k in 0..3 {
            let (a, b, d) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let s = &self.edges[at[k] as usize];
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

    /// Adds `t` with its edges' slots `at` (each with room, as [`Self::fits`] checked),
    /// linking it to the triangle already on each.
    fn add(&mut self, t: [u32; 3], at: &[u32; 3]) {
        let id = self.tris.len() as u32;
        let mut links = [u32::MAX; 3];
        for k in 0..3 {
            let s = &mut self.edges[at[k] as usize];
            if s.count() == 0 {
                s.first = id;
                s.third = t[(k + 2) % 3];
                s.state = 1 | ((k as u32) << 2);
            } else {
                s.state = (s.state & !3) | 2;
                links[k] = s.first;
                self.links[s.first as usize][(s.state >> 2) as usize] = id;
            }
        }
        self.tris.push(t);
        self.links.push(links);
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
    let (n_edges, at) = number_edges(pos.len(), &oriented);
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
        links: Vec::with_capacity(ranked.len()),
        edges: vec![Slot::EMPTY; n_edges],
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
    orient(pos, normals, &b.tris, &b.links)
}

/// True when triangle `t` runs the edge `a -> b`.
fn runs(t: &[u32; 3], a: u32, b: u32) -> bool {
    (0..3).any(|k| t[k] == a && t[(k + 1) % 3] == b)
}

fn orient(pos: &[Vec3], normals: &[Vec3], tris: &[[u32; 3]], links: &[[u32; 3]]) -> Vec<[u32; 3]> {
    let n = tris.len();
    let mut out: Vec<[u32; 3]> = tris.to_vec();
    let mut flipped = vec![false; n];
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
            // The edges in the order the triangle now runs them (a flipped one runs
            // its third edge first).
            let order = if flipped[t] { [2, 1, 0] } else { [0, 1, 2] };
            for (k, &e) in order.iter().enumerate() {
                let (a, b) = (tri[k], tri[(k + 1) % 3]);
                let u = links[t][e];
                if u == u32::MAX || dropped[u as usize] {
                    continue;
                }
                let u = u as usize;
                if !seen[u] {
                    seen[u] = true;
                    if runs(&out[u], a, b) {
                        out[u] = [out[u][0], out[u][2], out[u][1]];
                        flipped[u] = true;
                    }
                    queue.push_back(u);
                } else if runs(&out[u], a, b) {
                    dropped[u] = true;
                }
            }
        }
        piece.retain(|&t| !dropped[t]);
        // Closed when every edge of the piece has two live triangles.
        let closed = piece.iter().all(|&t| {
            links[t]
                .iter()
                .all(|&u| u != u32::MAX && !dropped[u as usize])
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
