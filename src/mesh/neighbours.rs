//! The greedy projection's neighbourhoods by PCL's rule, from a hashed uniform grid: a
//! point's neighbours are its `max_nearest_neighbors` nearest points (itself counted, as
//! PCL's k-nearest search returns it) of those within `min(search_radius, mu * d1)`,
//! `d1` the distance to its nearest other point.
//!
//! The grid's cells are squares in x and y of about `mu` point spacings (the spacing
//! estimated from how many points share a search-radius cube; at most the search
//! radius), each a column of points sorted by height. A point's nearest neighbour is
//! sought within a ball around it of 1.5 times the previous point's `d1` (clouds come
//! in scan order, so points near in index are mostly near in space); the nearest found
//! is certain once it lies within the ball, as every point outside is farther, else the
//! ball doubles, up to the search radius. The neighbours then come from the ball of the
//! threshold radius (the first ball's points reused when it is wide enough and not more
//! than twice too wide). A ball is searched column by column, each column only over the
//! heights the ball spans above it (found by binary search in a long column, on the
//! heights alone in `f32`, the span's ends rounded outward; a short one is read whole).
//! The columns lie in the order of their place in the bounding box's x-y extent (y
//! fastest, so neighbouring columns are near in memory) when it has at most four
//! columns per point, else hashed into two buckets per point (a box mostly empty, as a
//! few stray points far out make it), a bucket's points sorted by column, then by
//! height. Distances are squared, in `f32`, summed x, y, z in that
//! order as the kd-tree computes them, so every threshold decides as the kd-tree's
//! search did; ties in
//! distance go by index.

/// Columns of one grid over the points, each point stored in bucket order with its
/// column, a column's points by height.
pub(crate) struct NeighbourGrid {
    cell: f64,
    origin: [f64; 2],
    /// Column -> bucket.
    place: Place,
    /// The last column along x and y that may hold points.
    top: [i64; 2],
    /// Bucket b's points are `start[b]..start[b + 1]` in `points`, `keys`, `ids`, by
    /// column key, then by z.
    start: Vec<u32>,
    points: Vec<[f32; 3]>,
    /// The points' heights (z), for the searches along a column.
    heights: Vec<f32>,
    keys: Vec<u64>,
    ids: Vec<u32>,
    /// The first point's nearest-neighbour search radius, m (a cell).
    pub(crate) first_guess: f64,
    /// Each input point's place in `points`.
    slot: Vec<u32>,
}

/// Most cells along one axis (the cell grows for clouds wider than this many cells, so
/// the packed keys stay exact).
const MAX_CELLS_PER_AXIS: f64 = (1u64 << 20) as f64;

/// The radius of the first ball searched for a point's nearest neighbour, in the
/// previous point's nearest-neighbour distances (a wrong guess only costs time).
pub(crate) const GUESS_IN_D1: f64 = 1.5;

/// Columns of at most this many points are read whole, longer ones only over the
/// heights the search reaches.
const SHORT_COLUMN: usize = 12;

/// A margin for the f32 distances against the f64 cell geometry.
const SAFE: f64 = 1.0 - 1e-5;

fn pack(c: [i64; 3]) -> u64 {
    ((c[0] as u64) << 42) | ((c[1] as u64) << 21) | (c[2] as u64)
}

fn pack2(c: [i64; 2]) -> u64 {
    ((c[0] as u64) << 21) | (c[1] as u64)
}

/// Where a column's points are: its place in the box (`dense`: the box's columns along
/// y), else the high bits of a Fibonacci hash of its key (`shift` = 64 - bucket bits).
#[derive(Clone, Copy)]
struct Place {
    shift: u32,
    dense: Option<u64>,
}

impl Place {
    fn bucket(&self, c: [i64; 2]) -> usize {
        match self.dense {
            Some(ny) => (c[0] as u64 * ny + c[1] as u64) as usize,
            None => (pack2(c).wrapping_mul(0x9e37_79b9_7f4a_7c15) >> self.shift) as usize,
        }
    }
}

fn dist_sq(a: &[f32; 3], b: &[f32; 3]) -> f32 {
    let (x, y, z) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    x * x + y * y + z * z
}

impl NeighbourGrid {
    /// The grid over `points` (all finite), cells of `mu` (at most 4) point spacings,
    /// at most `radius` (> 0).
    pub(crate) fn new(points: &[[f32; 3]], radius: f64, mu: f64) -> NeighbourGrid {
        let mut lo = [f64::INFINITY; 3];
        let mut hi = [f64::NEG_INFINITY; 3];
        for p in points {
            for a in 0..3 {
                lo[a] = lo[a].min(f64::from(p[a]));
                hi[a] = hi[a].max(f64::from(p[a]));
            }
        }
        if points.is_empty() {
            lo = [0.0; 3];
            hi = [0.0; 3];
        }
        let extent = (0..3).map(|a| hi[a] - lo[a]).fold(0.0, f64::max);
        let floor = extent / MAX_CELLS_PER_AXIS;
        // Occupancy of radius-sized cells: on a surface about (radius / spacing)^2 points.
        let coarse = radius.max(floor);
        let mut keys: Vec<u64> = points
            .iter()
            .map(|p| pack(Self::coords(p, &lo, coarse)))
            .collect();
        keys.sort_unstable();
        keys.dedup();
        let occupancy = points.len() as f64 / keys.len().max(1) as f64;
        let spacing = coarse / occupancy.max(1.0).sqrt();
        let cell = (mu.min(4.0) * spacing)
            .min(radius)
            .max(floor)
            .max(f64::MIN_POSITIVE);
        let cells: Vec<[i64; 2]> = points
            .iter()
            .map(|p| {
                let c = Self::coords(p, &lo, cell);
                [c[0], c[1]]
            })
            .collect();
        // Dense (a column's bucket its place in the box's x-y extent, y fastest, so
        // neighbouring columns are near in memory) when the box has at most four columns
        // per point, else hashed.
        let dims: Vec<u64> = (0..2)
            .map(|a| (((hi[a] - lo[a]) / cell).floor() as u64).min((1 << 21) - 1) + 1)
            .collect();
        let boxed = dims[0]
            .checked_mul(dims[1])
            .filter(|&v| v <= 4 * points.len() as u64 + 64);
        let (buckets, shift, dense) = match boxed {
            Some(v) => (v as usize, 0, Some(dims[1])),
            None => {
                let b = (2 * points.len()).next_power_of_two().max(16);
                (b, 64 - b.trailing_zeros(), None)
            }
        };
        let mut start = vec![0u32; buckets + 1];
        let place = Place { shift, dense };
        let bucket: Vec<u32> = cells.iter().map(|c| place.bucket(*c) as u32).collect();
        for &b in &bucket {
            start[b as usize + 1] += 1;
        }
        for b in 0..buckets {
            start[b + 1] += start[b];
        }
        let mut fill = start.clone();
        let n = points.len();
        let mut order = vec![0u32; n];
        for (i, &b) in bucket.iter().enumerate() {
            order[fill[b as usize] as usize] = i as u32;
            fill[b as usize] += 1;
        }
        // Within a bucket: by column, then by height (the height's bits made to sort as
        // its value), then by index.
        let height = |z: f32| {
            let b = z.to_bits();
            if b >> 31 == 1 {
                !b
            } else {
                b | (1 << 31)
            }
        };
        let mut sort_keys: Vec<(u64, u32, u32)> = Vec::new();
        for b in 0..buckets {
            let (s, e) = (start[b] as usize, start[b + 1] as usize);
            if e - s > 1 {
                sort_keys.clear();
                sort_keys.extend(order[s..e].iter().map(|&i| {
                    (
                        pack2(cells[i as usize]),
                        height(points[i as usize][2] + 0.0),
                        i,
                    )
                }));
                sort_keys.sort_unstable();
                for (o, k) in order[s..e].iter_mut().zip(&sort_keys) {
                    *o = k.2;
                }
            }
        }
        let mut sorted_points = vec![[0f32; 3]; n];
        let mut sorted_keys = vec![0u64; n];
        let mut slot = vec![0u32; n];
        for (at, &i) in order.iter().enumerate() {
            let i = i as usize;
            sorted_points[at] = points[i];
            sorted_keys[at] = pack2(cells[i]);
            slot[i] = at as u32;
        }
        NeighbourGrid {
            cell,
            origin: [lo[0], lo[1]],
            place,
            top: match boxed {
                Some(_) => [0, 1].map(|a| dims[a] as i64 - 1),
                None => [(1 << 21) - 1; 2],
            },
            start,
            heights: sorted_points.iter().map(|p| p[2]).collect(),
            points: sorted_points,
            keys: sorted_keys,
            ids: order,
            first_guess: cell,
            slot,
        }
    }

    fn coords(p: &[f32; 3], lo: &[f64; 3], cell: f64) -> [i64; 3] {
        let c =
            |a: usize| (((f64::from(p[a]) - lo[a]) / cell).floor() as i64).clamp(0, (1 << 21) - 1);
        [c(0), c(1), c(2)]
    }

    /// Pushes `(d_sq bits << 32 | index)` for every point within `reach` of `q` in x
    /// and y's columns (a column's points only where the ball of radius `reach` around
    /// `q` spans its height there) that is closer than `limit_sq` to `q` (strictly).
    /// Every point within `reach` of `q` is among them.
    fn gather(&self, q: &[f32; 3], reach: f64, limit_sq: f32, out: &mut Vec<u64>) {
        let qd = q.map(f64::from);
        let column_of = |a: usize, v: f64| {
            (((v - self.origin[a]) / self.cell).floor() as i64).clamp(0, self.top[a])
        };
        // How far q is from column c's slab along axis a (0 inside it), a little less,
        // so no rounding of a point's column or of the square root loses a point.
        let slack = self.cell * 1e-6;
        let gap = |a: usize, c: i64| {
            let lo = self.origin[a] + c as f64 * self.cell;
            let g = (lo - qd[a]).max(qd[a] - (lo + self.cell)).max(0.0);
            (g - slack).max(0.0)
        };
        let reach_sq = reach * reach;
        for x in column_of(0, qd[0] - reach)..=column_of(0, qd[0] + reach) {
            let gx = gap(0, x);
            let rest_x = reach_sq - gx * gx;
            if rest_x < 0.0 {
                continue;
            }
            for y in column_of(1, qd[1] - reach)..=column_of(1, qd[1] + reach) {
                let gy = gap(1, y);
                let rest = rest_x - gy * gy;
                if rest < 0.0 {
                    continue;
                }
                let b = self.place.bucket([x, y]);
                let (mut s, mut e) = (self.start[b] as usize, self.start[b + 1] as usize);
                if s == e {
                    continue;
                }
                if self.place.dense.is_none() {
                    // The column's run among the bucket's (sorted by column).
                    let key = pack2([x, y]);
                    let run = &self.keys[s..e];
                    let (a, z) = (
                        run.partition_point(|&k| k < key),
                        run.partition_point(|&k| k <= key),
                    );
                    (s, e) = (s + a, s + z);
                }
                // The heights the ball spans over this column.
                let h = rest.sqrt() + slack;
                // A short column is read whole (cheaper than two binary searches).
                let (k0, k1) = if e - s <= SHORT_COLUMN {
                    (s, e)
                } else {
                    // The span's ends in f32, rounded outward (a point at an end is
                    // only tested, never lost).
                    let (z_lo, z_hi) = (qd[2] - h, qd[2] + h);
                    let (mut lo, mut hi) = (z_lo as f32, z_hi as f32);
                    if f64::from(lo) > z_lo {
                        lo = lo.next_down();
                    }
                    if f64::from(hi) < z_hi {
                        hi = hi.next_up();
                    }
                    let column = &self.heights[s..e];
                    (
                        s + column.partition_point(|&z| z < lo),
                        s + column.partition_point(|&z| z <= hi),
                    )
                };
                for k in k0..k1 {
                    let d = dist_sq(q, &self.points[k]);
                    if d < limit_sq {
                        out.push((u64::from(d.to_bits()) << 32) | u64::from(self.ids[k]));
                    }
                }
            }
        }
    }

    /// Point `i`'s neighbourhood by PCL's rule: of the points closer than
    /// `min(radius, mu * d1)` (`r_sq` and `mu_sq` squared), the `max_nn` nearest
    /// counting `i` itself (as PCL's k-nearest search does), nearest first, ties by
    /// index, `i` left out; as (index, squared distance) in `out` (cleared first).
    /// Returns `d1`, or None (and `out` empty) when `i` has no other point within
    /// `radius`. `guess`: the radius of the first ball searched for `d1`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn neighbourhood(
        &self,
        i: usize,
        r_sq: f64,
        mu_sq: f64,
        max_nn: usize,
        guess: f64,
        scratch: &mut Vec<u64>,
        out: &mut Vec<(u32, f32)>,
    ) -> Option<f64> {
        out.clear();
        let q = &self.points[self.slot[i] as usize];
        let radius = r_sq.sqrt();
        let r_limit = {
            let r = (radius * (1.0 + 1e-6)) as f32;
            r * r
        };
        // A ball this wide holds every point within r_limit.
        let full = radius * (1.0 + 1e-4);
        let me = i as u64;
        let nearest = |list: &[u64]| {
            list.iter()
                .filter(|&&v| v & 0xffff_ffff != me)
                .map(|&v| f32::from_bits((v >> 32) as u32))
                .fold(f32::INFINITY, f32::min)
        };
        // d1: certain once the nearest found is within the ball (the points outside it
        // are farther), or when the ball holds every point within the radius.
        let mut reach = guess.max(self.cell * 0.25).min(full);
        let d1_sq = loop {
            scratch.clear();
            self.gather(q, reach, r_limit, scratch);
            let best = nearest(scratch);
            let inner = reach * SAFE;
            if f64::from(best) <= inner * inner {
                break Some(best);
            }
            if reach >= full {
                break best.is_finite().then_some(best);
            }
            reach = (reach * 2.0).min(full);
        };
        let d1_sq = d1_sq?;
        let thr_sq = r_sq.min(mu_sq * f64::from(d1_sq));
        // The radius in f32 rounded up, so no point at the threshold is lost to rounding.
        let rr = (thr_sq.sqrt() * (1.0 + 1e-6)) as f32;
        let rr_sq = rr * rr;
        if f64::from(rr) > reach * SAFE || f64::from(rr) * 2.0 < reach {
            scratch.clear();
            self.gather(q, f64::from(rr) * (1.0 + 1e-4), rr_sq, scratch);
        } else {
            scratch.retain(|&v| f32::from_bits((v >> 32) as u32) < rr_sq);
        }
        if scratch.len() > max_nn {
            scratch.select_nth_unstable(max_nn - 1);
            scratch.truncate(max_nn);
        }
        scratch.sort_unstable();
        out.extend(scratch.iter().filter_map(|&v| {
            let j = (v & 0xffff_ffff) as u32;
            let d = f32::from_bits((v >> 32) as u32);
            (j as usize != i && f64::from(d) <= thr_sq).then_some((j, d))
        }));
        Some(f64::from(d1_sq).sqrt())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// PCL's rule by brute force: (index, squared distance), nearest first, ties by
    /// index, as the kd-tree's k-nearest and radius searches give it.
    fn brute(points: &[[f32; 3]], i: usize, r: f64, mu: f64, max_nn: usize) -> Vec<(u32, f32)> {
        let mut all: Vec<(f32, u32)> = (0..points.len())
            .map(|j| (dist_sq(&points[i], &points[j]), j as u32))
            .collect();
        all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let Some(&(d1_sq, _)) = all.iter().find(|(_, j)| *j as usize != i) else {
            return Vec::new();
        };
        let thr_sq = (r * r).min(mu * mu * f64::from(d1_sq));
        let rr = (thr_sq.sqrt() * (1.0 + 1e-6)) as f32;
        all.iter()
            .filter(|(d, _)| *d < rr * rr)
            .take(max_nn)
            .filter(|(d, j)| *j as usize != i && f64::from(*d) <= thr_sq)
            .map(|&(d, j)| (j, d))
            .collect()
    }

    fn cloud(seed: u64) -> Vec<[f32; 3]> {
        let mut state = seed;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let mut pts = Vec::new();
        // A dense wavy sheet, a sparse one, a tight cluster and a few strays far out.
        for _ in 0..1500 {
            let (x, y) = (next() * 0.3, next() * 0.3);
            pts.push([x as f32, y as f32, (0.02 * (20.0 * x).sin()) as f32]);
        }
        for _ in 0..300 {
            let (x, y) = (next() * 0.6, next() * 0.6);
            pts.push([x as f32, (y - 0.7) as f32, 0.1]);
        }
        for _ in 0..200 {
            pts.push([0.5 + 0.001 * next() as f32, 0.5, 0.003 * next() as f32]);
        }
        for _ in 0..20 {
            pts.push([next() as f32 * 40.0 - 20.0, next() as f32 * 3.0, -5.0]);
        }
        pts
    }

    #[test]
    fn neighbourhoods_are_pcls_rule_by_brute_force() {
        let mut modes = Vec::new();
        for (seed, r, mu, max_nn) in [
            (1u64, 0.05, 2.5, 100usize),
            (2, 0.02, 2.5, 100),
            (3, 0.05, 2.5, 8),
            (4, 0.2, 1.5, 30),
            (5, 0.05, 0.5, 100),
            (6, 0.5, 3.0, 3),
        ] {
            // With the strays far out (a box mostly empty: hashed cells) and without
            // (cells placed densely).
            for strays in [true, false] {
                let mut pts = cloud(seed);
                if !strays {
                    pts.truncate(pts.len() - 20);
                }
                let grid = NeighbourGrid::new(&pts, r, mu);
                modes.push(grid.place.dense.is_some());
                let (mut scratch, mut out) = (Vec::new(), Vec::new());
                // Guesses wrong both ways: tiny, the grid's, huge.
                for (k, guess) in [1e-6, grid.first_guess, 10.0].into_iter().enumerate() {
                    for i in (k..pts.len()).step_by(3) {
                        let d1 = grid.neighbourhood(
                            i,
                            r * r,
                            mu * mu,
                            max_nn,
                            guess,
                            &mut scratch,
                            &mut out,
                        );
                        let want = brute(&pts, i, r, mu, max_nn);
                        assert_eq!(out, want, "seed {seed} point {i} guess {guess}");
                        let r_limit = (r * (1.0 + 1e-6)) as f32;
                        let nearest = (0..pts.len())
                            .filter(|&j| j != i)
                            .map(|j| dist_sq(&pts[i], &pts[j]))
                            .filter(|&d| d < r_limit * r_limit)
                            .fold(None, |m: Option<f32>, d| Some(m.map_or(d, |m| m.min(d))));
                        assert_eq!(
                            d1,
                            nearest.map(|d| f64::from(d).sqrt()),
                            "seed {seed} point {i}"
                        );
                    }
                }
            }
        }
        // Both ways of placing the cells were exercised.
        assert!(modes.contains(&true) && modes.contains(&false), "{modes:?}");
    }

    #[test]
    fn degenerate_clouds_are_fine() {
        let (mut scratch, mut out) = (Vec::new(), Vec::new());
        // Collinear, and two points far apart.
        let line: Vec<[f32; 3]> = (0..50).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
        let grid = NeighbourGrid::new(&line, 0.05, 2.5);
        grid.neighbourhood(
            10,
            0.0025,
            6.25,
            100,
            grid.first_guess,
            &mut scratch,
            &mut out,
        );
        let mut got: Vec<u32> = out.iter().map(|o| o.0).collect();
        assert_eq!(out, brute(&line, 10, 0.05, 2.5, 100));
        got.sort_unstable();
        assert_eq!(got, vec![8, 9, 11, 12]);
        let far = [[0.0, 0.0, 0.0], [1e6, 0.0, 0.0]];
        let grid = NeighbourGrid::new(&far, 0.05, 2.5);
        assert!(grid
            .neighbourhood(
                0,
                0.0025,
                6.25,
                100,
                grid.first_guess,
                &mut scratch,
                &mut out
            )
            .is_none());
        assert!(out.is_empty());
    }
}
