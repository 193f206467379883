//! Exact neighbour searches on a uniform grid of cubic cells: k nearest neighbours (for
//! statistical outlier removal) and neighbour counts within a radius (radius outlier
//! removal).
//!
//! The points are sorted by cell (x fastest, then y, then z), so the cells of a row of the
//! grid are contiguous in memory and a block of (2s+1)^3 cells is (2s+1)^2 contiguous runs.
//! All points of one cell share their candidate block: it is gathered once per cell into
//! a structure-of-arrays buffer, and each query's distances to it are computed in one
//! loop. A k-nearest search keeps only the candidates nearer than the block's outside (so
//! any kk of them are provably the kk nearest), grows the block for the queries with too
//! few, and sends the rare queries that still lack neighbours to coarser grids.
//!
//! Distances are squared and computed in `f32` as `(dx*dx + dy*dy) + dz*dz`, the order in
//! which FLANN (PCL's kd-tree) adds them, so the values equal PCL's bit for bit.

use super::sort::{bits_for, sort_keys};
use std::ops::Range;

/// Cells along one axis at most: 21 bits each, so that a cell key fits 63 bits.
pub(crate) const MAX_CELLS_PER_AXIS: i64 = 1 << 21;

/// The squared distance between two points, as FLANN's `L2_Simple<float>` computes it.
#[inline]
pub(crate) fn dist_sq(a: [f32; 3], b: [f32; 3]) -> f32 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    let dz = a[2] - b[2];
    dx * dx + dy * dy + dz * dz
}

/// The bounding box of `points` (finite ones only), or `None` when there are none.
pub(crate) fn bounds(points: &[[f32; 3]]) -> Option<([f32; 3], [f32; 3])> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        if p.iter().all(|c| c.is_finite()) {
            for a in 0..3 {
                // Plain comparisons (minss/maxss): the values are finite.
                lo[a] = if p[a] < lo[a] { p[a] } else { lo[a] };
                hi[a] = if p[a] > hi[a] { p[a] } else { hi[a] };
            }
        }
    }
    (lo[0] <= hi[0]).then_some((lo, hi))
}

/// Finite points sorted into cubic cells.
pub(crate) struct PointGrid {
    origin: [f64; 3],
    cell: f64,
    inv_cell: f64,
    dims: [i64; 3],
    bits: [u32; 3],
    /// Coordinates in cell order, one array per axis.
    pub(crate) xs: Vec<f32>,
    pub(crate) ys: Vec<f32>,
    pub(crate) zs: Vec<f32>,
    /// For each sorted position, the index of the point in the input.
    pub(crate) order: Vec<u32>,
    /// Keys of the occupied cells, ascending.
    cell_keys: Vec<u64>,
    /// Where each occupied cell's points start in the sorted arrays (one more entry at
    /// the end).
    cell_start: Vec<u32>,
}

impl PointGrid {
    /// Sorts `points` (all finite) into cells of side `cell` metres, enlarged where needed
    /// so that no axis has more than [`MAX_CELLS_PER_AXIS`] cells.
    pub(crate) fn new(points: &[[f32; 3]], cell: f64) -> PointGrid {
        debug_assert!(points.iter().all(|p| p.iter().all(|c| c.is_finite())));
        let (lo, hi) = bounds(points).unwrap_or(([0.0; 3], [0.0; 3]));
        let origin = lo.map(f64::from);
        let extent = (0..3)
            .map(|a| f64::from(hi[a]) - origin[a])
            .fold(0.0, f64::max);
        let min_cell = extent / (MAX_CELLS_PER_AXIS - 2) as f64;
        let cell = if cell.is_finite() && cell > 0.0 {
            cell.max(min_cell)
        } else {
            extent.max(1.0)
        };
        let inv_cell = 1.0 / cell;
        let dims: [i64; 3] = std::array::from_fn(|a| {
            let span = (f64::from(hi[a]) - origin[a]) * inv_cell;
            (span.floor() as i64 + 1).clamp(1, MAX_CELLS_PER_AXIS)
        });
        let bits = dims.map(|d| bits_for((d - 1) as u64));
        let mut grid = PointGrid {
            origin,
            cell,
            inv_cell,
            dims,
            bits,
            xs: Vec::new(),
            ys: Vec::new(),
            zs: Vec::new(),
            order: Vec::new(),
            cell_keys: Vec::new(),
            cell_start: Vec::new(),
        };
        let keys: Vec<u64> = points.iter().map(|p| grid.key(grid.cell_of(*p))).collect();
        let (sorted, order) = sort_keys(&keys, bits.iter().sum());
        grid.xs = order.iter().map(|&i| points[i as usize][0]).collect();
        grid.ys = order.iter().map(|&i| points[i as usize][1]).collect();
        grid.zs = order.iter().map(|&i| points[i as usize][2]).collect();
        grid.order = order;
        for (i, &k) in sorted.iter().enumerate() {
            if grid.cell_keys.last() != Some(&k) {
                grid.cell_keys.push(k);
                grid.cell_start.push(i as u32);
            }
        }
        grid.cell_start.push(sorted.len() as u32);
        grid
    }

    /// Side of a cell, metres.
    pub(crate) fn cell(&self) -> f64 {
        self.cell
    }

    /// Number of occupied cells.
    pub(crate) fn cells(&self) -> usize {
        self.cell_keys.len()
    }

    /// The sorted positions of the points of occupied cell `ci`.
    pub(crate) fn cell_range(&self, ci: usize) -> Range<usize> {
        self.cell_start[ci] as usize..self.cell_start[ci + 1] as usize
    }

    /// The mean, over points, of the number of points in their cell.
    pub(crate) fn point_weighted_occupancy(&self) -> f64 {
        let n = self.order.len().max(1) as f64;
        (0..self.cells())
            .map(|ci| {
                let c = self.cell_range(ci).len() as f64;
                c * c
            })
            .sum::<f64>()
            / n
    }

    /// Integer coordinates of occupied cell `ci`.
    pub(crate) fn cell_coords(&self, ci: usize) -> [i64; 3] {
        let k = self.cell_keys[ci];
        let [bx, by, _] = self.bits;
        let mask = |b: u32| (1u64 << b) - 1;
        [
            (k & mask(bx)) as i64,
            ((k >> bx) & mask(by)) as i64,
            (k >> (bx + by)) as i64,
        ]
    }

    /// The cell holding `p`.
    pub(crate) fn cell_of(&self, p: [f32; 3]) -> [i64; 3] {
        std::array::from_fn(|a| {
            let c = ((f64::from(p[a]) - self.origin[a]) * self.inv_cell).floor() as i64;
            c.clamp(0, self.dims[a] - 1)
        })
    }

    fn key(&self, c: [i64; 3]) -> u64 {
        let [bx, by, _] = self.bits;
        (c[0] as u64) | ((c[1] as u64) << bx) | ((c[2] as u64) << (bx + by))
    }

    /// The index of the first occupied cell whose key is >= `key`.
    fn lower_bound(&self, key: u64) -> usize {
        self.cell_keys.partition_point(|&k| k < key)
    }

    /// Appends to `runs` the sorted-position ranges of the block of cells within `s` of
    /// cell `c` along every axis (clipped to the grid), one range per row.
    pub(crate) fn block_runs(&self, c: [i64; 3], s: i64, runs: &mut Vec<Range<usize>>) {
        let x0 = (c[0] - s).max(0);
        let x1 = (c[0] + s).min(self.dims[0] - 1);
        for z in (c[2] - s).max(0)..=(c[2] + s).min(self.dims[2] - 1) {
            for y in (c[1] - s).max(0)..=(c[1] + s).min(self.dims[1] - 1) {
                let a = self.lower_bound(self.key([x0, y, z]));
                // At most 2s + 1 cells follow in the row: walk them.
                let last = self.key([x1, y, z]);
                let mut b = a;
                while b < self.cell_keys.len() && self.cell_keys[b] <= last {
                    b += 1;
                }
                if a < b {
                    runs.push(self.cell_start[a] as usize..self.cell_start[b] as usize);
                }
            }
        }
    }

    /// True when the block within `s` of `c` covers the whole grid.
    pub(crate) fn block_covers_grid(&self, c: [i64; 3], s: i64) -> bool {
        (0..3).all(|a| c[a] - s <= 0 && c[a] + s >= self.dims[a] - 1)
    }

    /// A lower bound on the distance from `q` (a point of cell `c`) to any point outside the
    /// block within `s` of `c`: the distance to the block's nearest face, ignoring faces at
    /// the grid's edge (no point lies beyond them). Slightly shrunk, so that rounding in
    /// the cell assignment cannot make it too large.
    pub(crate) fn block_clearance(&self, q: [f32; 3], c: [i64; 3], s: i64) -> f64 {
        let mut d = f64::INFINITY;
        for a in 0..3 {
            let q = f64::from(q[a]);
            if c[a] - s > 0 {
                d = d.min(q - (self.origin[a] + (c[a] - s) as f64 * self.cell));
            }
            if c[a] + s < self.dims[a] - 1 {
                d = d.min(self.origin[a] + (c[a] + s + 1) as f64 * self.cell - q);
            }
        }
        d - self.cell * 1e-6
    }
}

/// Candidate points gathered from a block of cells, one array per axis.
#[derive(Default)]
pub(crate) struct Candidates {
    pub(crate) xs: Vec<f32>,
    pub(crate) ys: Vec<f32>,
    pub(crate) zs: Vec<f32>,
    /// Sorted positions of the candidates in the grid.
    pub(crate) pos: Vec<u32>,
    runs: Vec<Range<usize>>,
}

impl Candidates {
    /// Replaces the candidates with the points of the block within `s` of `c`.
    pub(crate) fn gather(&mut self, grid: &PointGrid, c: [i64; 3], s: i64, with_pos: bool) {
        self.xs.clear();
        self.ys.clear();
        self.zs.clear();
        self.pos.clear();
        self.runs.clear();
        grid.block_runs(c, s, &mut self.runs);
        for r in &self.runs {
            self.xs.extend_from_slice(&grid.xs[r.clone()]);
            self.ys.extend_from_slice(&grid.ys[r.clone()]);
            self.zs.extend_from_slice(&grid.zs[r.clone()]);
            if with_pos {
                self.pos.extend(r.start as u32..r.end as u32);
            }
        }
    }

    pub(crate) fn len(&self) -> usize {
        self.xs.len()
    }

    /// The squared distances from `q` to the candidates (as `f32` bit patterns) that are
    /// below `limit`, written to the front of `out` (at least as long as the candidates);
    /// returns how many. Branch-free.
    pub(crate) fn dist_sq_bits_below(&self, q: [f32; 3], limit: u32, out: &mut [u32]) -> usize {
        let mut m = 0;
        for ((&x, &y), &z) in self.xs.iter().zip(&self.ys).zip(&self.zs) {
            let d = dist_sq(q, [x, y, z]).to_bits();
            out[m] = d;
            m += usize::from(d < limit);
        }
        m
    }

    /// [`Candidates::dist_sq_bits_below`] with each distance's candidate: the keys
    /// `distance bits << 32 | sorted position` (gathered `with_pos`), so that they sort
    /// by distance, then by position. Branch-free.
    pub(crate) fn dist_sq_keys_below(&self, q: [f32; 3], limit: u32, out: &mut [u64]) -> usize {
        let mut m = 0;
        for (((&x, &y), &z), &pos) in self.xs.iter().zip(&self.ys).zip(&self.zs).zip(&self.pos) {
            let d = dist_sq(q, [x, y, z]).to_bits();
            out[m] = u64::from(d) << 32 | u64::from(pos);
            m += usize::from(d < limit);
        }
        m
    }

    /// How many candidates lie within `max_sq_bits` (an `f32` bit pattern) of `q`.
    pub(crate) fn count_within(&self, q: [f32; 3], max_sq: f32) -> usize {
        self.xs
            .iter()
            .zip(&self.ys)
            .zip(&self.zs)
            .map(|((&x, &y), &z)| usize::from(dist_sq(q, [x, y, z]) <= max_sq))
            .sum()
    }
}

/// A cell size for a k-nearest search: about `0.3 k` points in the cell of an average
/// point, so that the 27 cells around a point, or else the 125, hold its k nearest
/// neighbours and not many more (0.3 measured fastest on barn frames, between 0.2 and
/// 1.2). Found by measuring the occupancy of a first guess and rescaling it as for points
/// on a surface (occupancy grows with the square of the cell side); returns the grid.
pub(crate) fn knn_grid(points: &[[f32; 3]], k: usize) -> PointGrid {
    let target = (k as f64 * 0.3).max(2.0);
    let Some((lo, hi)) = bounds(points) else {
        return PointGrid::new(points, 1.0);
    };
    let mut ext: Vec<f64> = (0..3)
        .map(|a| f64::from(hi[a]) - f64::from(lo[a]))
        .collect();
    ext.sort_by(|a, b| b.total_cmp(a));
    let n = points.len().max(1) as f64;
    let guess = if ext[1] > 0.0 {
        (ext[0] * ext[1] * target / n).sqrt()
    } else if ext[0] > 0.0 {
        ext[0] * target / n
    } else {
        1.0
    };
    let mut grid = PointGrid::new(points, guess);
    for _ in 0..4 {
        let occ = grid.point_weighted_occupancy();
        let ratio = target / occ.max(1e-9);
        if (0.7..1.4).contains(&ratio) || grid.cells() == 1 && ratio > 1.0 {
            break;
        }
        let scale = ratio.sqrt().clamp(0.25, 4.0);
        grid = PointGrid::new(points, grid.cell() * scale);
    }
    grid
}

/// Blocks tried around a cell before a query moves to a coarser grid: s = 1 (27 cells)
/// and s = 2 (125 cells).
const MAX_BLOCK: i64 = 2;

/// Each coarser grid's cell is this many times the previous one's.
const COARSER: f64 = 4.0;

/// For every point `i` of `points` (all finite), calls `visit(i, d)` with `d` the `kk`
/// smallest squared distances from it to the points of the cloud, itself included (a 0),
/// in no particular order (sorting them is the caller's choice, and most callers need
/// not); `kk` is clamped to the number of points. The distances are exactly those a
/// brute-force search computes with [`dist_sq`]; only which of several equally distant
/// points is counted can differ, which leaves `d` the same.
///
/// Most queries are answered in the fine grid of [`knn_grid`]; the few whose neighbours lie
/// farther (isolated points, sparse edges) go on to grids 4, 16, 64... times coarser, so an
/// isolated point costs a few coarse blocks, not thousands of empty fine cells.
pub(crate) fn knn_sq_distances(
    points: &[[f32; 3]],
    kk: usize,
    mut visit: impl FnMut(usize, &mut [f32]),
) {
    knn_search(points, kk, false, &mut |i, d, _| visit(i, d));
}

/// For every point `i` of `points` (all finite), calls `visit(i, neighbours)` with the
/// indices of its `kk` nearest points of the cloud (itself among them, at distance 0),
/// nearest first; of points at the same distance, which are counted and their order
/// follow the grid's order. `kk` is clamped to the number of points. The distances of
/// the neighbours are exactly those of a brute-force search with [`dist_sq`].
pub(crate) fn knn_indices(points: &[[f32; 3]], kk: usize, mut visit: impl FnMut(usize, &[u32])) {
    knn_search(points, kk, true, &mut |i, _, n| visit(i, n));
}

/// [`knn_sq_distances`] and [`knn_indices`]: `visit(i, distances, indices)`, the indices
/// (nearest first) only `with_indices`, the distances in no particular order without.
fn knn_search(
    points: &[[f32; 3]],
    kk: usize,
    with_indices: bool,
    visit: &mut impl FnMut(usize, &mut [f32], &[u32]),
) {
    let kk = kk.min(points.len());
    if kk == 0 {
        return;
    }
    let mut grid = knn_grid(points, kk);
    let mut search = KnnSearch::new(kk, with_indices);
    // The fine grid: every point, cell by cell.
    let mut failed = Vec::new();
    for ci in 0..grid.cells() {
        let queries = &grid.order[grid.cell_range(ci)];
        search.cell(
            &grid,
            points,
            grid.cell_coords(ci),
            queries,
            &mut failed,
            visit,
        );
    }
    // Coarser grids for the rest, their queries grouped by cell.
    while !failed.is_empty() {
        grid = PointGrid::new(points, grid.cell() * COARSER);
        let keys: Vec<u64> = failed
            .iter()
            .map(|&q| grid.key(grid.cell_of(points[q as usize])))
            .collect();
        let (sorted, order) = sort_keys(&keys, grid.bits.iter().sum());
        let queries: Vec<u32> = order.iter().map(|&o| failed[o as usize]).collect();
        let mut still = Vec::new();
        let mut start = 0;
        while start < queries.len() {
            let mut end = start + 1;
            while end < queries.len() && sorted[end] == sorted[start] {
                end += 1;
            }
            let c = grid.cell_of(points[queries[start] as usize]);
            search.cell(&grid, points, c, &queries[start..end], &mut still, visit);
            start = end;
        }
        failed = still;
    }
}

/// The tighter bound tried first: this factor times the previous query's squared k-th
/// distance (about 1.15x as many points, on a surface).
const HINT_SLACK: f32 = 1.3;

/// The buffers of a k-nearest search, reused from cell to cell.
struct KnnSearch {
    kk: usize,
    /// Also the neighbours' indices (into `found`), not only their distances.
    with_indices: bool,
    cand: Candidates,
    near: Vec<u32>,
    /// The candidates' keys ([`Candidates::dist_sq_keys_below`]), `with_indices`.
    keys: Vec<u64>,
    found: Vec<u32>,
    pending: Vec<u32>,
    next: Vec<u32>,
    best: Vec<f32>,
}

impl KnnSearch {
    fn new(kk: usize, with_indices: bool) -> KnnSearch {
        KnnSearch {
            kk,
            with_indices,
            cand: Candidates::default(),
            near: Vec::new(),
            keys: Vec::new(),
            found: Vec::with_capacity(kk),
            pending: Vec::new(),
            next: Vec::new(),
            best: vec![0.0; kk],
        }
    }

    /// Answers the `queries` (indices into `points`, all in cell `c` of `grid`) whose `kk`
    /// nearest lie within the blocks of up to [`MAX_BLOCK`] around `c`; appends the others
    /// to `failed`.
    fn cell(
        &mut self,
        grid: &PointGrid,
        points: &[[f32; 3]],
        c: [i64; 3],
        queries: &[u32],
        failed: &mut Vec<u32>,
        visit: &mut impl FnMut(usize, &mut [f32], &[u32]),
    ) {
        let kk = self.kk;
        self.pending.clear();
        self.pending.extend_from_slice(queries);
        // Squared k-th distance of the last query answered in this cell.
        let mut hint: Option<f32> = None;
        for s in 1..=MAX_BLOCK {
            if self.pending.is_empty() {
                return;
            }
            self.cand.gather(grid, c, s, self.with_indices);
            let whole = grid.block_covers_grid(c, s);
            self.next.clear();
            for &qi in &self.pending {
                let q = points[qi as usize];
                if self.cand.len() < kk {
                    self.next.push(qi);
                    continue;
                }
                // Only the candidates nearer than the block's outside can be answers, and
                // if there are kk of them, the kk nearest of the cloud are among them. The
                // bound is lowered a little so that f32 rounding of the distances of points
                // outside the block cannot bring them under it.
                let limit = if whole {
                    u32::MAX
                } else {
                    let clear = grid.block_clearance(q, c, s);
                    if clear <= 0.0 {
                        self.next.push(qi);
                        continue;
                    }
                    ((clear * clear * (1.0 - 1e-5)) as f32).to_bits()
                };
                // First under a tighter bound guessed from the previous query's k-th
                // distance (neighbouring queries have similar ones): fewer to sort.
                let tight = hint.map_or(limit, |h| limit.min((h * HINT_SLACK).to_bits()));
                let cand = &self.cand;
                let under = if self.with_indices {
                    under_bound(&mut self.keys, cand.len(), kk, tight, limit, |b, out| {
                        cand.dist_sq_keys_below(q, b, out)
                    })
                } else {
                    under_bound(&mut self.near, cand.len(), kk, tight, limit, |b, out| {
                        cand.dist_sq_bits_below(q, b, out)
                    })
                };
                let Some(m) = under else {
                    self.next.push(qi);
                    continue;
                };
                if self.with_indices {
                    let chosen = &mut self.keys[..m];
                    if m > kk {
                        chosen.select_nth_unstable(kk - 1);
                    }
                    let chosen = &mut chosen[..kk];
                    chosen.sort_unstable();
                    self.found.clear();
                    self.found.extend(
                        chosen
                            .iter()
                            .map(|&key| grid.order[(key & 0xffff_ffff) as usize]),
                    );
                    for (o, &key) in self.best.iter_mut().zip(chosen.iter()) {
                        *o = f32::from_bits((key >> 32) as u32);
                    }
                    hint = Some(self.best[kk - 1]);
                    visit(qi as usize, &mut self.best, &self.found);
                    continue;
                }
                let chosen = &mut self.near[..m];
                let kth = if m > kk {
                    *chosen.select_nth_unstable(kk - 1).1
                } else {
                    chosen.iter().copied().max().unwrap_or(0)
                };
                for (o, &b) in self.best.iter_mut().zip(&chosen[..kk]) {
                    *o = f32::from_bits(b);
                }
                hint = Some(f32::from_bits(kth));
                visit(qi as usize, &mut self.best, &[]);
            }
            std::mem::swap(&mut self.pending, &mut self.next);
        }
        failed.extend_from_slice(&self.pending);
    }
}

/// The entries `below(bound, buf)` writes for the candidates under `tight`, or else
/// under `limit` (`buf` grown to the `n` candidates first): their count when it is at
/// least `kk`, `None` when even `limit` leaves fewer.
fn under_bound<T: Copy + Default>(
    buf: &mut Vec<T>,
    n: usize,
    kk: usize,
    tight: u32,
    limit: u32,
    below: impl Fn(u32, &mut [T]) -> usize,
) -> Option<usize> {
    if buf.len() < n {
        buf.resize(n, T::default());
    }
    let mut m = below(tight, buf);
    if m < kk && tight < limit {
        m = below(limit, buf);
    }
    (m >= kk).then_some(m)
}

/// For every point of `points` (all finite), whether at least `min_count` points of the
/// cloud (itself included) lie within `radius` of it: squared distance, computed with
/// [`dist_sq`] and widened to `f64`, at most `radius * radius`. Indexed like `points`.
pub(crate) fn has_neighbours_within(
    points: &[[f32; 3]],
    radius: f64,
    min_count: usize,
) -> Vec<bool> {
    let mut out = vec![false; points.len()];
    if min_count == 0 {
        out.fill(true);
        return out;
    }
    // The largest f32 whose f64 value is <= radius^2, so the comparison can stay in f32.
    let r_sq = radius * radius;
    let mut max_sq = r_sq as f32;
    while f64::from(max_sq) > r_sq {
        max_sq = max_sq.next_down();
    }
    // A cell a little wider than the radius: every point within the radius of a query
    // then lies in the 27 cells around the query's cell, rounding included.
    let grid = PointGrid::new(points, radius * 1.001);
    let mut cand = Candidates::default();
    for ci in 0..grid.cells() {
        let range = grid.cell_range(ci);
        cand.gather(&grid, grid.cell_coords(ci), 1, false);
        if cand.len() < min_count {
            continue;
        }
        for sp in range {
            let q = [grid.xs[sp], grid.ys[sp], grid.zs[sp]];
            out[grid.order[sp] as usize] = cand.count_within(q, max_sq) >= min_count;
        }
    }
    out
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A reproducible cloud: a noisy plane, a blob and scattered points, with duplicates.
    pub(crate) fn test_cloud(n: usize, seed: u64) -> Vec<[f32; 3]> {
        let mut s = seed.wrapping_mul(0x9E3779B97F4A7C15) | 1;
        let mut r = move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts = Vec::with_capacity(n);
        while pts.len() < n {
            let kind = r();
            let p = if kind < 0.6 {
                [r() * 2.0 - 1.0, r() * 1.0, 0.002 * (r() - 0.5)]
            } else if kind < 0.9 {
                [0.3 + 0.1 * r(), 0.5 + 0.1 * r(), 0.2 + 0.1 * r()]
            } else if kind < 0.97 {
                [r() * 4.0 - 2.0, r() * 3.0 - 1.0, r() * 2.0 - 1.0]
            } else {
                match pts.last() {
                    Some(&q) => {
                        pts.push(q);
                        continue;
                    }
                    None => [0.0; 3],
                }
            };
            pts.push(p.map(|c| c as f32));
        }
        pts
    }

    fn brute_knn(points: &[[f32; 3]], i: usize, kk: usize) -> Vec<f32> {
        let mut d: Vec<f32> = points.iter().map(|&p| dist_sq(points[i], p)).collect();
        d.sort_by(f32::total_cmp);
        d.truncate(kk);
        d
    }

    #[test]
    fn knn_matches_brute_force() {
        for (n, kk, seed) in [
            (3000, 61, 1),
            (2000, 7, 2),
            (500, 2, 3),
            (50, 60, 4),
            (1, 5, 5),
        ] {
            let pts = test_cloud(n, seed);
            let mut seen = vec![false; n];
            knn_sq_distances(&pts, kk, |i, d| {
                assert!(!seen[i], "point {i} visited twice");
                seen[i] = true;
                d.sort_by(f32::total_cmp);
                assert_eq!(
                    d,
                    brute_knn(&pts, i, kk).as_slice(),
                    "n {n} k {kk} point {i}"
                );
            });
            assert!(seen.iter().all(|&s| s), "every point visited");
        }
    }

    #[test]
    fn knn_indices_are_the_brute_force_neighbours_nearest_first() {
        for (n, kk, seed) in [(1, 1, 1), (7, 20, 2), (500, 20, 3), (3000, 10, 4)] {
            let pts = test_cloud(n, seed);
            let mut seen = vec![false; n];
            knn_indices(&pts, kk, |i, found| {
                seen[i] = true;
                let want = brute_knn(&pts, i, kk);
                let got: Vec<f32> = found
                    .iter()
                    .map(|&j| dist_sq(pts[i], pts[j as usize]))
                    .collect();
                assert_eq!(got, want, "n {n} point {i}");
                assert_eq!(dist_sq(pts[i], pts[found[0] as usize]), 0.0);
            });
            assert!(seen.iter().all(|s| *s), "n {n}");
        }
    }

    #[test]
    fn isolated_points_go_through_the_coarser_grids_and_stay_exact() {
        // A dense cloud and a few points 1 to 50 m away from it and from each other: their
        // neighbours lie hundreds of fine cells away.
        let mut pts = test_cloud(2000, 11);
        for (i, d) in [1.0f32, 3.0, 7.0, 20.0, 50.0].iter().enumerate() {
            pts.push([d * (1.0 + i as f32 * 0.1), -d, d * 0.5]);
        }
        for kk in [2, 16, 61] {
            let mut seen = 0;
            knn_sq_distances(&pts, kk, |i, d| {
                seen += 1;
                d.sort_by(f32::total_cmp);
                assert_eq!(d, brute_knn(&pts, i, kk).as_slice(), "k {kk} point {i}");
            });
            assert_eq!(seen, pts.len());
        }
    }

    #[test]
    fn knn_handles_degenerate_clouds() {
        // All points equal, and all on a line.
        let same = vec![[1.0f32, 2.0, 3.0]; 100];
        knn_sq_distances(&same, 10, |_, d| assert_eq!(d, &mut [0.0; 10]));
        let line: Vec<[f32; 3]> = (0..200).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
        knn_sq_distances(&line, 5, |i, d| {
            d.sort_by(f32::total_cmp);
            assert_eq!(d, brute_knn(&line, i, 5).as_slice());
        });
    }

    #[test]
    fn radius_counts_match_brute_force() {
        let pts = test_cloud(3000, 9);
        for (radius, min_count) in [(0.02, 1), (0.02, 5), (0.05, 12), (0.3, 200), (0.0, 2)] {
            let got = has_neighbours_within(&pts, radius, min_count);
            for (i, &g) in got.iter().enumerate() {
                let n = pts
                    .iter()
                    .filter(|&&p| f64::from(dist_sq(pts[i], p)) <= radius * radius)
                    .count();
                assert_eq!(
                    g,
                    n >= min_count,
                    "r {radius} min {min_count} point {i}: {n}"
                );
            }
        }
    }

    #[test]
    fn grid_clamps_huge_extents() {
        let pts = vec![[0.0f32, 0.0, 0.0], [1.0e6, 0.0, 0.0], [1.0e6, 1.0e-3, 0.0]];
        let g = PointGrid::new(&pts, 1e-6);
        assert!(g.cell() >= 1.0e6 / MAX_CELLS_PER_AXIS as f64);
        assert!(has_neighbours_within(&pts, 0.01, 2) == vec![false, true, true]);
    }
}
