//! Nearest-neighbour search over a point cloud: one kd-tree (kiddo's immutable tree) that
//! the normal estimator, the classifier, the registration and the mesher share.
//!
//! Indices returned are indices into the slice the tree was built from. Points that are
//! not finite (NaN or infinite coordinates, as organized clouds carry) are left out of the
//! tree, so they are never returned; a query at a non-finite point finds nothing.
//! Distances are **squared** (kiddo's convention), so thresholds compared with them are
//! named `*_sq`.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};

/// A kd-tree over the finite points of a cloud.
pub struct PointTree {
    tree: Option<ImmutableKdTree<f32, 3>>,
    /// Tree item -> index in the input slice (identity when every point is finite).
    index: Option<Vec<u32>>,
    len: usize,
}

impl PointTree {
    /// Builds the tree. Non-finite points are skipped; an empty input gives an empty tree.
    ///
    /// # Panics
    /// Never on input values; clouds of more than `u32::MAX` points are beyond kiddo's
    /// item type and are truncated to that many (no cloud of that size fits in memory as
    /// a PointCloud2 anyway).
    pub fn new(points: &[[f32; 3]]) -> Self {
        let finite = |p: &[f32; 3]| p.iter().all(|c| c.is_finite());
        let all_finite = points.iter().all(finite);
        let (kept, index) = if all_finite {
            (None, None)
        } else {
            let mut kept = Vec::new();
            let mut index = Vec::new();
            for (i, p) in points.iter().enumerate().take(u32::MAX as usize) {
                if finite(p) {
                    kept.push(*p);
                    index.push(i as u32);
                }
            }
            (Some(kept), Some(index))
        };
        let source: &[[f32; 3]] = kept.as_deref().unwrap_or(points);
        let source = &source[..source.len().min(u32::MAX as usize)];
        let tree = if source.is_empty() {
            None
        } else {
            ImmutableKdTree::new_from_slice(source).ok()
        };
        PointTree {
            len: if tree.is_some() { source.len() } else { 0 },
            tree,
            index,
        }
    }

    /// Number of points in the tree (the finite ones).
    pub fn len(&self) -> usize {
        self.len
    }

    /// True when the tree holds no point.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    fn original(&self, item: u32) -> usize {
        match &self.index {
            Some(index) => index[item as usize] as usize,
            None => item as usize,
        }
    }

    /// The nearest point to `query`: (index, squared distance), `None` for an empty tree
    /// or a non-finite query.
    pub fn nearest_one(&self, query: &[f32; 3]) -> Option<(usize, f32)> {
        let tree = self.tree.as_ref()?;
        if !query.iter().all(|c| c.is_finite()) {
            return None;
        }
        let found = tree
            .query(query)
            .nearest_one::<SquaredEuclidean<f32>>()
            .execute();
        Some((self.original(found.item), found.distance))
    }

    /// The `k` nearest points, nearest first, as (index, squared distance). A query that
    /// is itself a point of the tree finds itself first (distance 0), as PCL's
    /// `nearestKSearch` does. Fewer than `k` come back when the tree is smaller.
    pub fn nearest_k(&self, query: &[f32; 3], k: usize) -> Vec<(usize, f32)> {
        let (Some(tree), Some(k)) = (self.tree.as_ref(), NonZeroUsize::new(k)) else {
            return Vec::new();
        };
        if !query.iter().all(|c| c.is_finite()) {
            return Vec::new();
        }
        tree.query(query)
            .nearest_n::<SquaredEuclidean<f32>>(k)
            .execute()
            .into_iter()
            .map(|found| (self.original(found.item), found.distance))
            .collect()
    }

    /// Calls `visit(index, squared distance)` for every point closer than `radius` to
    /// `query` (strictly, as [`PointTree::within_radius`]), in no particular order and
    /// without collecting them: for callers that only accumulate over a neighbourhood.
    pub fn visit_within_radius(
        &self,
        query: &[f32; 3],
        radius: f32,
        mut visit: impl FnMut(usize, f32),
    ) {
        let Some(tree) = self.tree.as_ref() else {
            return;
        };
        if !query.iter().all(|c| c.is_finite()) || radius.is_nan() || radius < 0.0 {
            return;
        }
        let radius_sq = radius * radius;
        tree.query(query)
            .within::<SquaredEuclidean<f32>>(radius_sq)
            .unsorted()
            .exclusive_boundaries()
            .visit(|found| {
                if found.distance < radius_sq {
                    visit(self.original(found.item), found.distance);
                }
            });
    }

    /// Every point closer than `radius` to `query` (strictly: a point at exactly `radius`
    /// is left out, as PCL's FLANN `radiusSearch` leaves it), nearest first, as (index,
    /// squared distance).
    pub fn within_radius(&self, query: &[f32; 3], radius: f32) -> Vec<(usize, f32)> {
        let Some(tree) = self.tree.as_ref() else {
            return Vec::new();
        };
        if !query.iter().all(|c| c.is_finite()) || radius.is_nan() || radius < 0.0 {
            return Vec::new();
        }
        let radius_sq = radius * radius;
        tree.query(query)
            .within::<SquaredEuclidean<f32>>(radius_sq)
            .execute()
            .into_iter()
            .filter(|found| found.distance < radius_sq)
            .map(|found| (self.original(found.item), found.distance))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute(points: &[[f32; 3]], q: &[f32; 3]) -> Vec<(usize, f32)> {
        let mut all: Vec<(usize, f32)> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p.iter().all(|c| c.is_finite()))
            .map(|(i, p)| {
                let d: f32 = (0..3).map(|a| (p[a] - q[a]) * (p[a] - q[a])).sum();
                (i, d)
            })
            .collect();
        all.sort_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)));
        all
    }

    fn cloud(n: usize) -> Vec<[f32; 3]> {
        let mut state = 0x9e37_79b9_u32;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 17;
            state ^= state << 5;
            state as f32 / u32::MAX as f32
        };
        (0..n).map(|_| [next(), next(), next()]).collect()
    }

    #[test]
    fn queries_agree_with_brute_force_and_skip_non_finite_points() {
        let mut points = cloud(2000);
        points[7] = [f32::NAN, 0.0, 0.0];
        points[1500] = [0.5, f32::INFINITY, 0.5];
        let tree = PointTree::new(&points);
        assert_eq!(tree.len(), 1998);
        for q in cloud(50).iter().chain(points[..20].iter()) {
            let expected = brute(&points, q);
            if !q.iter().all(|c| c.is_finite()) {
                assert!(tree.nearest_one(q).is_none());
                continue;
            }
            let (i, d) = tree.nearest_one(q).expect("a nearest point");
            assert!(
                (d - expected[0].1).abs() < 1e-7,
                "{i} {d} vs {:?}",
                expected[0]
            );
            let k = tree.nearest_k(q, 10);
            assert_eq!(k.len(), 10);
            for (got, want) in k.iter().zip(&expected) {
                assert!((got.1 - want.1).abs() < 1e-7);
            }
            let r = tree.within_radius(q, 0.1);
            let want: Vec<usize> = expected
                .iter()
                .filter(|(_, d)| *d < 0.1_f32 * 0.1)
                .map(|(i, _)| *i)
                .collect();
            let mut got: Vec<usize> = r.iter().map(|(i, _)| *i).collect();
            let mut want_sorted = want.clone();
            got.sort_unstable();
            want_sorted.sort_unstable();
            assert_eq!(got, want_sorted);
            assert!(
                r.windows(2).all(|w| w[0].1 <= w[1].1),
                "sorted nearest first"
            );
        }
    }

    #[test]
    fn empty_and_duplicate_clouds_are_fine() {
        let empty = PointTree::new(&[]);
        assert!(empty.is_empty());
        assert!(empty.nearest_one(&[0.0; 3]).is_none());
        assert!(empty.nearest_k(&[0.0; 3], 3).is_empty());
        assert!(empty.within_radius(&[0.0; 3], 1.0).is_empty());
        let nan_only = PointTree::new(&[[f32::NAN; 3]]);
        assert!(nan_only.is_empty());
        let same = vec![[1.0_f32, 2.0, 3.0]; 500];
        let tree = PointTree::new(&same);
        assert_eq!(tree.nearest_k(&[1.0, 2.0, 3.0], 40).len(), 40);
        assert!(
            tree.within_radius(&[1.0, 2.0, 3.0], 0.0).is_empty(),
            "strict"
        );
        assert_eq!(tree.within_radius(&[1.0, 2.0, 3.0], 1e-6).len(), 500);
        assert!(tree.within_radius(&[1.0, 2.0, 3.0], f32::NAN).is_empty());
    }
}
