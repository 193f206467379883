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

/// The triangles on an edge (at most two are ever accepted).
#[derive(Debug, Clone, Copy)]
struct Slot {
    tris: [u32; 2],
    count: u8,
}

struct Builder<'a> {
    pos: &'a [Vec3],
    tris: Vec<[u32; 3]>,
    edges: EdgeMap<Slot>,
}

impl Builder<'_> {
    fn slot(&self, a: u32, b: u32) -> Option<&Slot> {
        self.edges.get(&edge_key(a, b))
    }

    /// True when `t` may join: no edge full, no fold over a neighbour; with
    /// `need_boundary`, at least that many of its edges already have one triangle.
    fn fits(&self, t: &[u32; 3], need_boundary: usize) -> bool {
        let mut on_boundary = 0;
        for k in 0..3 {
            let (a, b, d) = (t[k], t[(k + 1) % 3], t[(k + 2) % 3]);
            let Some(s) = self.slot(a, b) else {
                // Too few edges left to reach need_boundary.
                if on_boundary + (2 - k) < need_boundary {
                    return false;
                }
                continue;
            };
            if s.count >= 2 {
                return false;
            }
            on_boundary += 1;
            let other = &self.tris[s.tris[0] as usize];
            let Some(&c) = other.iter().find(|&&v| v != a && v != b) else {
                return false;
            };
            if other.contains(&d) {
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

    fn add(&mut self, t: [u32; 3]) {
        let id = self.tris.len() as u32;
        for k in 0..3 {
            let s = self
                .edges
                .entry(edge_key(t[k], t[(k + 1) % 3]))
                .or_insert(Slot {
                    tris: [u32::MAX; 2],
                    count: 0,
                });
            s.tris[s.count as usize] = id;
            s.count += 1;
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
    let groups: Vec<(u32, f32, [u32; 3], [u32; 3])> =
        order.iter().map(|o| groups[o.1 as usize]).collect();
    let mut b = Builder {
        pos,
        tris: Vec::with_capacity(groups.len()),
        edges: EdgeMap::with_capacity_and_hasher(groups.len() * 2, Default::default()),
    };
    let split = groups.partition_point(|g| g.0 >= 2);
    for g in &groups[..split] {
        if b.fits(&g.3, 0) {
            b.add(g.3);
        }
    }
    let mut rest: Vec<[u32; 3]> = groups[split..].iter().map(|g| g.3).collect();
    for _ in 0..3 {
        let before = rest.len();
        rest.retain(|t| {
            if b.fits(t, 2) {
                b.add(*t);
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

fn orient(
    pos: &[Vec3],
    normals: &[Vec3],
    tris: &[[u32; 3]],
    edges: &EdgeMap<Slot>,
) -> Vec<[u32; 3]> {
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
                let Some(s) = edges.get(&edge_key(a, b)) else {
                    continue;
                };
                for &u in &s.tris[..s.count as usize] {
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
                edges
                    .get(&edge_key(tri[k], tri[(k + 1) % 3]))
                    .is_some_and(|s| s.count == 2 && s.tris.iter().all(|&u| !dropped[u as usize]))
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
