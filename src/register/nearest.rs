//! The correspondence search of ICP: the nearest target point within the maximum
//! correspondence distance, asked once per source point per iteration.
//!
//! A compact kd-tree over the target (median splits on the widest axis, small leaves
//! stored contiguously) searched with the distance bound from the start: a source point
//! with no target point within the bound is answered after a few nodes, and the leaves
//! are short. The general tree ([`crate::spatial::PointTree`]) answers every distance
//! and is used for the neighbourhoods (normals, covariances); this one answers only the
//! bounded nearest point, which is most of ICP's time.

use crate::filter::grid::dist_sq;

/// Points per leaf at most.
const LEAF: usize = 12;

#[derive(Clone, Copy)]
struct Node {
    /// Leaf: the range `[start, end)` of `points`. Inner: `start` is the left child's
    /// node index, `end` the right child's.
    start: u32,
    end: u32,
    /// Split coordinate (inner nodes).
    split: f32,
    /// Split axis, or `LEAF_AXIS` for a leaf.
    axis: u8,
}

const LEAF_AXIS: u8 = 3;

/// A kd-tree answering "the nearest point within a distance".
pub(crate) struct NearTree {
    /// The points, reordered so that each leaf's points are contiguous.
    points: Vec<[f32; 3]>,
    /// `points[k]` is input point `index[k]`.
    index: Vec<u32>,
    /// Input point `i` is `points[slot[i]]`.
    slot: Vec<u32>,
    nodes: Vec<Node>,
}

impl NearTree {
    /// Builds the tree over `points` (all finite; at most `u32::MAX`).
    pub(crate) fn new(points: &[[f32; 3]]) -> NearTree {
        let mut order: Vec<u32> = (0..points.len().min(u32::MAX as usize) as u32).collect();
        let mut nodes = Vec::with_capacity(2 * points.len() / LEAF + 1);
        if !order.is_empty() {
            build(points, &mut order, 0, &mut nodes);
        }
        let mut slot = vec![0; order.len()];
        for (k, &i) in order.iter().enumerate() {
            slot[i as usize] = k as u32;
        }
        NearTree {
            points: order.iter().map(|&i| points[i as usize]).collect(),
            index: order,
            slot,
            nodes,
        }
    }

    /// The nearest point to `q` with a squared distance at most `max_sq`: (input
    /// index, squared distance), `None` when there is none. Of points at the same
    /// distance, the first in the tree's order.
    #[cfg(test)]
    pub(crate) fn nearest_within(&self, q: &[f32; 3], max_sq: f32) -> Option<(usize, f32)> {
        self.nearest_within_near(q, max_sq, None)
    }

    /// [`NearTree::nearest_within`] given a point (input index) that is probably near
    /// the answer, as the previous answer for a query that has moved a little: its
    /// distance bounds the search from the start, so that fewer branches are opened.
    /// The answer is the same as without the hint.
    pub(crate) fn nearest_within_near(
        &self,
        q: &[f32; 3],
        max_sq: f32,
        hint: Option<usize>,
    ) -> Option<(usize, f32)> {
        if self.nodes.is_empty() {
            return None;
        }
        let mut best = (usize::MAX, max_sq);
        if let Some(k) = hint.and_then(|i| self.slot.get(i)).map(|&k| k as usize) {
            let d = dist_sq(self.points[k], *q);
            if d <= max_sq {
                best = (k, d);
            }
        }
        self.search(0, q, &mut best);
        (best.0 != usize::MAX).then(|| (self.index[best.0] as usize, best.1))
    }

    fn search(&self, node: usize, q: &[f32; 3], best: &mut (usize, f32)) {
        let n = self.nodes[node];
        if n.axis == LEAF_AXIS {
            for k in n.start as usize..n.end as usize {
                let d = dist_sq(self.points[k], *q);
                // Ties go to the first point in the tree's order, whatever was found
                // first (the hint or not).
                if d < best.1 || (d == best.1 && k < best.0) {
                    *best = (k, d);
                }
            }
            return;
        }
        let diff = q[n.axis as usize] - n.split;
        let (near, far) = if diff < 0.0 {
            (n.start, n.end)
        } else {
            (n.end, n.start)
        };
        self.search(near as usize, q, best);
        if diff * diff <= best.1 {
            self.search(far as usize, q, best);
        }
    }
}

/// Builds the subtree over `order` (indices into `points`) whose first point will sit at
/// `offset` in the reordered points; returns its node index.
fn build(points: &[[f32; 3]], order: &mut [u32], offset: usize, nodes: &mut Vec<Node>) -> u32 {
    let at = nodes.len() as u32;
    if order.len() <= LEAF {
        nodes.push(Node {
            start: offset as u32,
            end: (offset + order.len()) as u32,
            split: 0.0,
            axis: LEAF_AXIS,
        });
        return at;
    }
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for &i in order.iter() {
        for a in 0..3 {
            lo[a] = lo[a].min(points[i as usize][a]);
            hi[a] = hi[a].max(points[i as usize][a]);
        }
    }
    let axis = (0..3)
        .max_by(|&a, &b| (hi[a] - lo[a]).total_cmp(&(hi[b] - lo[b])))
        .unwrap_or(0);
    let mid = order.len() / 2;
    order.select_nth_unstable_by(mid, |&a, &b| {
        points[a as usize][axis].total_cmp(&points[b as usize][axis])
    });
    let split = points[order[mid] as usize][axis];
    nodes.push(Node {
        start: 0,
        end: 0,
        split,
        axis: axis as u8,
    });
    let (left, right) = order.split_at_mut(mid);
    let l = build(points, left, offset, nodes);
    let r = build(points, right, offset + mid, nodes);
    nodes[at as usize].start = l;
    nodes[at as usize].end = r;
    at
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cloud(n: usize, seed: u32) -> Vec<[f32; 3]> {
        let mut state = seed;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32
        };
        (0..n).map(|_| [next(), next(), 0.2 * next()]).collect()
    }

    #[test]
    fn points_at_the_same_distance_go_to_the_first_in_the_trees_order() {
        // A grid: many points at exactly the same distance from its cell centres.
        let points: Vec<[f32; 3]> = (0..400)
            .map(|i| [(i % 20) as f32 * 0.25, (i / 20) as f32 * 0.25, 0.0])
            .collect();
        let tree = NearTree::new(&points);
        for i in 0..19 {
            let q = [i as f32 * 0.25 + 0.125, 2.125, 0.0];
            let got = tree.nearest_within(&q, 1.0).map(|g| g.0);
            for hint in 0..points.len() {
                assert_eq!(
                    tree.nearest_within_near(&q, 1.0, Some(hint)).map(|g| g.0),
                    got
                );
            }
        }
    }

    #[test]
    fn the_bounded_nearest_point_is_the_brute_force_one() {
        for (n, seed) in [(1, 3), (5, 7), (7, 11), (1400, 0x9e37_79b9), (5000, 42)] {
            let points = cloud(n, seed);
            let tree = NearTree::new(&points);
            for (k, q) in cloud(300, seed ^ 0x55).iter().enumerate() {
                let max_sq = if k % 3 == 0 { f32::INFINITY } else { 0.003 };
                let brute = points
                    .iter()
                    .enumerate()
                    .map(|(i, p)| {
                        let d: f32 = (0..3).map(|a| (p[a] - q[a]) * (p[a] - q[a])).sum();
                        (i, d)
                    })
                    .filter(|(_, d)| *d <= max_sq)
                    .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
                let got = tree.nearest_within(q, max_sq);
                match (got, brute) {
                    (None, None) => {}
                    (Some(g), Some(b)) => assert_eq!(g.1, b.1, "n {n} query {k}"),
                    other => panic!("n {n} query {k}: {other:?}"),
                }
                // A hint (near or far, inside the bound or not) changes nothing.
                for hint in [0, k * 7919 % n, got.map_or(n / 2, |g| g.0), n + 3] {
                    let hinted = tree.nearest_within_near(q, max_sq, Some(hint));
                    assert_eq!(hinted, got, "n {n} query {k} hint {hint}");
                }
            }
        }
        assert!(NearTree::new(&[]).nearest_within(&[0.0; 3], 1.0).is_none());
    }
}
