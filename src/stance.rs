//! The plane an animal stands on, from the animal's own points: for clouds whose floor
//! another tool has cropped away (fused, exported scans), where no plane of the cloud
//! carries the animal.
//!
//! A standing animal touches its ground only with its hooves, and stands: its centre of
//! mass lies over the polygon its hooves span. Both are geometry, not properties of any
//! body model, so the search asks only that:
//! 1. For each of `directions` candidate "up" directions (a Fibonacci sphere; with a hint,
//!    those within `hint_cone_deg` of it), the points within `contact` (a fraction of the
//!    cloud's extent along the direction) of the cloud's lowest point are its contacts.
//! 2. The contacts are grouped on the plane (cells of `contact_cell` metres, neighbours
//!    joined). A direction is a stance when at least `min_contacts` groups touch the
//!    plane and the centroid of the whole cloud, projected on the plane, falls inside the
//!    convex hull of the contacts (it stands).
//! 3. Of the stances, the one whose contacts fill the least of their hull wins: hooves
//!    are small patches far apart; a back, flank or belly lying on a plane fills it.
//! 4. The most promising directions (fill over lift, the centroid's height above the
//!    plane as a share of the extent) are refined on every point: the plane's normal is
//!    refitted through the soles of the contact groups three times, each time from the
//!    contacts of the refined plane, so it no longer depends on the sampled direction;
//!    its height is that of the animal's lowest points (a 0.1% quantile). The refined
//!    stance with the best score wins, kept only when at most 1% of the points lie more
//!    than the contact slab below it and, five slabs up, the points over the plane are
//!    still separate columns filling at most 45% of their hull (legs, not a belly).
//!
//! [`standing_plane`] returns the plane (unit normal pointing up into the animal), the
//! number of contact groups (legs) and the fill; `None` when nothing stands.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use std::collections::HashMap;

use crate::geometry::{convex_hull, quantile};

/// How the standing plane is searched for.
#[derive(Clone, Debug, PartialEq)]
pub struct StanceParams {
    /// Candidate up directions on the whole sphere (fewer are tried with a hint).
    pub directions: usize,
    /// Contacts: points within this fraction of the cloud's extent along "up" of its
    /// lowest point.
    pub contact: f64,
    /// Cell size (metres) in which contacts are grouped; neighbouring cells join.
    pub contact_cell: f64,
    /// Fewest contact groups that make a stance (legs close together, as front or hind
    /// legs often stand, touch as one group).
    pub min_contacts: usize,
    /// Points the direction search runs on (an even subsample); the refinement uses all.
    pub search_points: usize,
}

impl Default for StanceParams {
    fn default() -> Self {
        StanceParams {
            directions: 1500,
            contact: 0.04,
            contact_cell: 0.06,
            min_contacts: 2,
            search_points: 30_000,
        }
    }
}

/// A standing plane.
#[derive(Clone, Debug, PartialEq)]
pub struct Stance {
    /// `[a, b, c, d]`, unit normal up: `a x + b y + c z + d` is the height above it.
    pub plane: [f64; 4],
    /// Contact groups on the plane (the legs standing on it).
    pub legs: usize,
    /// Fraction of the contacts' convex hull that the contacts cover.
    pub fill: f64,
}

/// `n` nearly uniform unit directions (a Fibonacci sphere).
fn sphere(n: usize) -> impl Iterator<Item = Vector3<f64>> {
    let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
    (0..n).map(move |i| {
        let z = 1.0 - 2.0 * (i as f64 + 0.5) / n as f64;
        let r = (1.0 - z * z).max(0.0).sqrt();
        let t = golden * i as f64;
        Vector3::new(r * t.cos(), r * t.sin(), z)
    })
}

/// Two unit vectors completing `up` to a right-handed frame.
fn basis(up: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let helper = if up.x.abs() < 0.9 {
        Vector3::x()
    } else {
        Vector3::y()
    };
    let e1 = up.cross(&helper).normalize();
    (e1, up.cross(&e1))
}

/// What one candidate plane touches.
struct Contacts {
    /// Contact groups of a fair size.
    groups: usize,
    /// The soles: with three or more groups one point per group, at the group's low
    /// quantile (a hoof's sole, not its lowest noisy point) under the centre of its
    /// points near that height; with fewer, those points themselves.
    soles: Vec<Vector3<f64>>,
    /// Fraction of the contacts' hull covered by their cells.
    fill: f64,
    /// The cloud's centroid stands over the contacts' hull.
    stands: bool,
}

/// The contacts of `points` on the plane `up . p = low` (see the module docs).
fn contacts(
    points: &[Vector3<f64>],
    heights: &[f64],
    up: &Vector3<f64>,
    low: f64,
    slab: f64,
    centroid: &Vector3<f64>,
    params: &StanceParams,
) -> Contacts {
    let (e1, e2) = basis(up);
    let cell = params.contact_cell;
    let mut cells: HashMap<(i64, i64), usize> = HashMap::new();
    // Per cell: the contact points in it.
    let mut members: Vec<Vec<usize>> = Vec::new();
    for (i, (p, &h)) in points.iter().zip(heights).enumerate() {
        if h - low > slab {
            continue;
        }
        let key = (
            (e1.dot(p) / cell).floor() as i64,
            (e2.dot(p) / cell).floor() as i64,
        );
        let next = cells.len();
        let c = *cells.entry(key).or_insert(next);
        if c == members.len() {
            members.push(Vec::new());
        }
        members[c].push(i);
    }
    // Group the cells: union-find over the eight neighbours.
    let mut parent: Vec<usize> = (0..cells.len()).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for (&(x, y), &c) in &cells {
        for (dx, dy) in [(1, 0), (0, 1), (1, 1), (1, -1)] {
            if let Some(&d) = cells.get(&(x + dx, y + dy)) {
                let (a, b) = (root(&mut parent, c), root(&mut parent, d));
                if a != b {
                    parent[a] = b;
                }
            }
        }
    }
    let mut by_root: HashMap<usize, Vec<usize>> = HashMap::new();
    for c in 0..cells.len() {
        by_root.entry(root(&mut parent, c)).or_default().push(c);
    }
    // Stray points (flying pixels, noise) make groups of a few points: only groups of
    // a fair share of the contacts count.
    let total: usize = members.iter().map(Vec::len).sum();
    let min_points = MIN_GROUP_POINTS.max((MIN_GROUP_SHARE * total as f64).ceil() as usize);
    let mut soles = Vec::new();
    let mut group_soles = Vec::new();
    let mut groups = 0;
    let mut flat: Vec<[f64; 2]> = Vec::new();
    let mut covered = 0usize;
    for group_cells in by_root.values() {
        let idx: Vec<usize> = group_cells
            .iter()
            .flat_map(|&c| members[c].iter().copied())
            .collect();
        if idx.len() < min_points {
            continue;
        }
        covered += group_cells.len();
        groups += 1;
        let mut h: Vec<f64> = idx.iter().map(|&i| heights[i]).collect();
        let sole = quantile(&mut h, SOLE_QUANTILE);
        let band: Vec<Vector3<f64>> = idx
            .iter()
            .filter(|&&i| (heights[i] - sole).abs() <= SOLE_BAND * slab)
            .map(|&i| points[i])
            .collect();
        let mean = band.iter().sum::<Vector3<f64>>() / band.len().max(1) as f64;
        group_soles.push(mean + up * (sole - up.dot(&mean)));
        soles.extend(band);
        flat.extend(
            idx.iter()
                .map(|&i| [e1.dot(&points[i]), e2.dot(&points[i])]),
        );
    }
    let (_, hull) = convex_hull(&flat);
    let area = polygon_area(&hull);
    let fill = if area > 0.0 {
        (covered as f64 * cell * cell / area).min(1.0)
    } else {
        1.0
    };
    let c2 = [e1.dot(centroid), e2.dot(centroid)];
    // Three or more groups: one sole each (each leg weighs the same); fewer: the band
    // of every group (two groups, as legs standing in pairs, fix the roll only so).
    if group_soles.len() >= 3 {
        soles = group_soles;
    }
    Contacts {
        groups,
        soles,
        fill,
        stands: hull.len() >= 3 && inside_convex(&hull, c2),
    }
}

/// A contact group needs at least this many points ...
const MIN_GROUP_POINTS: usize = 4;
/// ... and at least this share of all contact points.
const MIN_GROUP_SHARE: f64 = 0.02;
/// A sole's height: this quantile of its group's heights.
const SOLE_QUANTILE: f64 = 0.05;
/// A sole: the points of a group within this fraction of the contact slab of its low
/// quantile.
const SOLE_BAND: f64 = 0.25;
/// The soles' spread across their longest direction, relative to along it, that fixes a
/// plane (standard deviations).
const MIN_SOLE_SPREAD: f64 = 0.1;
/// The cloud's bottom and top along a direction: these quantiles, so that a few stray
/// points do not move the contact slab.
const LOW_QUANTILE: f64 = 0.001;

/// Area of a convex polygon (counter-clockwise vertices).
fn polygon_area(hull: &[[f64; 2]]) -> f64 {
    let n = hull.len();
    if n < 3 {
        return 0.0;
    }
    0.5 * (0..n)
        .map(|i| {
            let (a, b) = (hull[i], hull[(i + 1) % n]);
            a[0] * b[1] - a[1] * b[0]
        })
        .sum::<f64>()
        .abs()
}

/// Whether `q` lies inside the convex polygon `hull` (counter-clockwise).
fn inside_convex(hull: &[[f64; 2]], q: [f64; 2]) -> bool {
    let n = hull.len();
    (0..n).all(|i| {
        let (a, b) = (hull[i], hull[(i + 1) % n]);
        (b[0] - a[0]) * (q[1] - a[1]) - (b[1] - a[1]) * (q[0] - a[0]) >= 0.0
    })
}

/// The least-squares plane normal of three or more points that are not on one line.
fn plane_normal(points: &[Vector3<f64>]) -> Option<Vector3<f64>> {
    if points.len() < 3 {
        return None;
    }
    let c = points.iter().sum::<Vector3<f64>>() / points.len() as f64;
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - c;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    // Soles (nearly) on one line (two single hooves) do not fix the plane's roll.
    if eig.eigenvalues[order[1]] < MIN_SOLE_SPREAD.powi(2) * eig.eigenvalues[order[2]] {
        return None;
    }
    Some(eig.eigenvectors.column(order[0]).into_owned().normalize())
}

/// The plane `points` stand on, searched over all directions or, with `hint`, within
/// `hint_cone_deg` of it (see the module docs).
pub fn standing_plane(
    points: &[[f32; 3]],
    hint: Option<(Vector3<f64>, f64)>,
    params: &StanceParams,
) -> Option<Stance> {
    let all: Vec<Vector3<f64>> = points
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    if all.len() < 10 || params.min_contacts < 2 {
        return None;
    }
    let centroid = all.iter().sum::<Vector3<f64>>() / all.len() as f64;
    let stride = all.len().div_ceil(params.search_points.max(10));
    let coarse: Vec<Vector3<f64>> = all.iter().step_by(stride).copied().collect();

    let hint = hint.and_then(|(up, cone)| {
        (up.norm() > 1e-9 && up.iter().all(|c| c.is_finite()))
            .then(|| (up.normalize(), cone.to_radians().cos()))
    });
    // The body's long axis lies along the ground: "up" is within 40 degrees of the
    // plane across it.
    let long = long_axis(&coarse, &centroid);
    let mut tried: Vec<(f64, Vector3<f64>)> = Vec::new();
    let mut heights = vec![0.0; coarse.len()];
    for up in sphere(params.directions.max(1)) {
        if let Some((h, cos)) = hint {
            if up.dot(&h) < cos {
                continue;
            }
        }
        if up.dot(&long).abs() > MAX_TILT_OF_LONG_AXIS_DEG.to_radians().sin() {
            continue;
        }
        for (h, p) in heights.iter_mut().zip(&coarse) {
            *h = up.dot(p);
        }
        let mut sorted = heights.clone();
        let low = quantile(&mut sorted, LOW_QUANTILE);
        let high = quantile(&mut sorted, 1.0 - LOW_QUANTILE);
        let slab = params.contact * (high - low);
        let c = contacts(&coarse, &heights, &up, low, slab, &centroid, params);
        if c.stands && c.groups >= params.min_contacts {
            let lift = (up.dot(&centroid) - low) / (high - low);
            tried.push((c.fill / lift.max(1e-3), up));
        }
    }
    tried.sort_by(|a, b| a.0.total_cmp(&b.0));
    // Refine the most promising directions on every point; the best refined stance wins.
    tried
        .iter()
        .take(REFINED_CANDIDATES)
        .filter_map(|(_, up)| refine(&all, &centroid, *up, params))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, stance)| stance)
}

/// Legs are checked this many contact slabs up ...
const LEG_SLAB: f64 = 5.0;
/// ... where the points may fill at most this share of their hull.
const MAX_LEG_FILL: f64 = 0.45;
/// Candidate directions refined on every point.
const REFINED_CANDIDATES: usize = 6;
/// The largest angle between the body's long axis and the ground.
const MAX_TILT_OF_LONG_AXIS_DEG: f64 = 40.0;

/// The principal axis of largest spread.
fn long_axis(points: &[Vector3<f64>], centroid: &Vector3<f64>) -> Vector3<f64> {
    let mut cov = Matrix3::zeros();
    for p in points {
        let d = p - centroid;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    eig.eigenvectors.column(eig.eigenvalues.imax()).into_owned()
}

/// The plane through the soles of the contacts along `up`, refitted three times, with
/// its score (fill over lift: small patches far below the centroid score best).
fn refine(
    all: &[Vector3<f64>],
    centroid: &Vector3<f64>,
    mut up: Vector3<f64>,
    params: &StanceParams,
) -> Option<(f64, Stance)> {
    let mut heights = vec![0.0; all.len()];
    let mut result = None;
    for _ in 0..3 {
        for (h, p) in heights.iter_mut().zip(all) {
            *h = up.dot(p);
        }
        let mut sorted = heights.clone();
        let low = quantile(&mut sorted, LOW_QUANTILE);
        let high = quantile(&mut sorted, 1.0 - LOW_QUANTILE);
        let slab = params.contact * (high - low);
        let c = contacts(all, &heights, &up, low, slab, centroid, params);
        if !c.stands || c.groups < params.min_contacts {
            break;
        }
        let Some(mut n) = plane_normal(&c.soles) else {
            break;
        };
        if n.dot(&up) < 0.0 {
            n = -n;
        }
        let base = c.soles.iter().sum::<Vector3<f64>>() / c.soles.len() as f64;
        let lift = (up.dot(centroid) - low) / (high - low);
        result = Some((n, -n.dot(&base), c.groups, c.fill, slab, lift));
        up = n;
    }
    let (n, _, legs, fill, slab, lift) = result?;
    // The soles fix the orientation; the height is that of the animal's lowest points
    // (a low quantile, so a stray point below the hooves does not move it).
    let mut h: Vec<f64> = all.iter().map(|p| n.dot(p)).collect();
    let d = -quantile(&mut h, LOW_QUANTILE);
    // Legs: higher up, the points over the plane are still separate narrow columns; a
    // body lying on its belly or flank fills its outline there.
    for (hi, p) in h.iter_mut().zip(all) {
        *hi = n.dot(p);
    }
    let legs_c = contacts(all, &h, &n, -d, LEG_SLAB * slab, centroid, params);
    if legs_c.groups < params.min_contacts || legs_c.fill > MAX_LEG_FILL {
        return None;
    }
    let below = all.iter().filter(|p| n.dot(p) + d < -slab).count();
    (below * 100 <= all.len()).then_some((
        fill / lift.max(1e-3),
        Stance {
            plane: [n.x, n.y, n.z, d],
            legs,
            fill,
        },
    ))
}

/// Height of the band above a first standing plane in which the feet are looked for
/// among the unfiltered points, fraction of the animal's height.
pub const SOLE_BAND_UP: f64 = 0.2;
/// ... and how far below that plane (the filters thin the sparse hoof bottoms away, so
/// the first plane lies above the soles), fraction of the animal's height.
pub const SOLE_BAND_DOWN: f64 = 0.06;
/// Cell size (metres) in which the feet are grouped on the plane.
pub const FOOT_CELL: f64 = 0.03;
/// A foot holds at least this share of the band's points.
const MIN_FOOT_SHARE: f64 = 0.03;
/// A sole point has another point of its foot within this height above it (an
/// isolated point below, a flying pixel, is not a sole), metres.
pub const SOLE_SUPPORT_M: f64 = 0.02;
/// The feet refine the plane's normal by at most this much (degrees) from the first
/// plane; a larger turn means the feet were not told apart.
const MAX_SOLE_TURN_DEG: f64 = 8.0;

/// A standing plane refined on the feet: `plane` from [`standing_plane`] (found on
/// filtered points, whose sparse hoof bottoms the outlier filter thins away, so it lies
/// some centimetres above the soles) moved onto the soles of the unfiltered points
/// `raw` (same frame).
///
/// The points of `raw` in a band about the plane (from [`SOLE_BAND_DOWN`] below to
/// [`SOLE_BAND_UP`] above, fractions of `height`, the animal's height) are grouped on
/// the plane into feet ([`FOOT_CELL`] cells, neighbours joined, groups of a fair share).
/// A foot's sole is its lowest point with another within [`SOLE_SUPPORT_M`] above it.
/// Three or more soles: the plane is the lower support plane of the soles (every sole on
/// or above it) under the centroid of the soles, as a body rests on the lowest of its
/// feet (a foot whose bottom a camera's frame or an occlusion cut off ends higher and
/// does not lift the plane). Two soles (feet standing in pairs seen as one group each):
/// the plane through both, keeping the first plane's tilt across them. One: the first
/// plane moved to it. Refined twice, the band following the plane. Returns the plane
/// and the feet found; `None` when no foot is found.
pub fn on_soles(raw: &[[f32; 3]], plane: [f64; 4], height: f64) -> Option<([f64; 4], usize)> {
    let pts: Vec<Vector3<f64>> = raw
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .map(|p| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2])))
        .collect();
    if !(height.is_finite() && height > 0.0) {
        return None;
    }
    let first = Vector3::new(plane[0], plane[1], plane[2]);
    let mut n = first;
    let mut d = plane[3];
    let mut feet = 0;
    for _ in 0..3 {
        let (e1, e2) = basis(&n);
        let band: Vec<(Vector3<f64>, f64)> = pts
            .iter()
            .map(|p| (*p, n.dot(p) + d))
            .filter(|(_, h)| *h >= -SOLE_BAND_DOWN * height && *h <= SOLE_BAND_UP * height)
            .collect();
        if band.is_empty() {
            return None;
        }
        let mut cells: HashMap<(i64, i64), Vec<usize>> = HashMap::new();
        for (i, (p, _)) in band.iter().enumerate() {
            let key = (
                (e1.dot(p) / FOOT_CELL).floor() as i64,
                (e2.dot(p) / FOOT_CELL).floor() as i64,
            );
            cells.entry(key).or_default().push(i);
        }
        let keys: Vec<(i64, i64)> = cells.keys().copied().collect();
        let index: HashMap<(i64, i64), usize> =
            keys.iter().enumerate().map(|(i, k)| (*k, i)).collect();
        let mut parent: Vec<usize> = (0..keys.len()).collect();
        fn root(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for (c, &(x, y)) in keys.iter().enumerate() {
            for (dx, dy) in [(1, 0), (0, 1), (1, 1), (1, -1)] {
                if let Some(&o) = index.get(&(x + dx, y + dy)) {
                    let (a, b) = (root(&mut parent, c), root(&mut parent, o));
                    if a != b {
                        parent[a] = b;
                    }
                }
            }
        }
        let mut groups: HashMap<usize, Vec<usize>> = HashMap::new();
        for (c, k) in keys.iter().enumerate() {
            let r = root(&mut parent, c);
            groups
                .entry(r)
                .or_default()
                .extend(cells[k].iter().copied());
        }
        let min_points = MIN_GROUP_POINTS.max((MIN_FOOT_SHARE * band.len() as f64).ceil() as usize);
        let mut soles: Vec<Vector3<f64>> = Vec::new();
        for idx in groups.values().filter(|g| g.len() >= min_points) {
            let mut by_h: Vec<(f64, Vector3<f64>)> =
                idx.iter().map(|&i| (band[i].1, band[i].0)).collect();
            by_h.sort_by(|a, b| a.0.total_cmp(&b.0));
            let sole = (0..by_h.len().saturating_sub(1))
                .find(|&i| by_h[i + 1].0 - by_h[i].0 <= SOLE_SUPPORT_M)
                .map(|i| by_h[i].1);
            soles.extend(sole);
        }
        if soles.is_empty() {
            return None;
        }
        feet = soles.len();
        let centre = soles.iter().sum::<Vector3<f64>>() / soles.len() as f64;
        let mut next = None;
        if soles.len() >= 3 {
            // The lower support plane under the soles' centre.
            let mut best: Option<(f64, Vector3<f64>, f64)> = None;
            for i in 0..soles.len() {
                for j in i + 1..soles.len() {
                    for k in j + 1..soles.len() {
                        let (a, b, c) = (soles[i], soles[j], soles[k]);
                        let mut m = (b - a).cross(&(c - a));
                        if m.norm() < 1e-9 {
                            continue;
                        }
                        m = m.normalize();
                        if m.dot(&n) < 0.0 {
                            m = -m;
                        }
                        if m.dot(&first) < MAX_SOLE_TURN_DEG.to_radians().cos() {
                            continue;
                        }
                        let dm = -m.dot(&a);
                        if soles.iter().any(|s| m.dot(s) + dm < -1e-6) {
                            continue;
                        }
                        let q = centre - m * (m.dot(&centre) + dm);
                        let side =
                            |u: Vector3<f64>, v: Vector3<f64>| (v - u).cross(&(q - u)).dot(&m);
                        let (s1, s2, s3) = (side(a, b), side(b, c), side(c, a));
                        let inside = (s1 >= 0.0 && s2 >= 0.0 && s3 >= 0.0)
                            || (s1 <= 0.0 && s2 <= 0.0 && s3 <= 0.0);
                        // Of several, the largest triangle (the feet farthest apart).
                        let area = (b - a).cross(&(c - a)).norm();
                        if inside && best.as_ref().is_none_or(|b| area > b.0) {
                            best = Some((area, m, dm));
                        }
                    }
                }
            }
            next = best.map(|(_, m, dm)| (m, dm));
        }
        if next.is_none() && soles.len() >= 2 {
            // Through the two lowest-lying soles of the farthest pair, keeping the tilt
            // across the line joining them.
            let (mut a, mut b, mut far) = (soles[0], soles[1], 0.0);
            for i in 0..soles.len() {
                for j in i + 1..soles.len() {
                    let dist = (soles[i] - soles[j]).norm();
                    if dist > far {
                        (a, b, far) = (soles[i], soles[j], dist);
                    }
                }
            }
            let line = (b - a).normalize();
            let m = (n - line * line.dot(&n)).normalize();
            if m.dot(&first) >= MAX_SOLE_TURN_DEG.to_radians().cos() {
                let dm = -m.dot(&(0.5 * (a + b)));
                // Every sole on or above it.
                let low = soles.iter().map(|s| m.dot(s) + dm).fold(0.0, f64::min);
                next = Some((m, dm - low));
            }
        }
        let (m, dm) = next.unwrap_or_else(|| {
            let low = soles
                .iter()
                .map(|s| n.dot(s) + d)
                .fold(f64::INFINITY, f64::min);
            (n, d - low)
        });
        n = m;
        d = dm;
    }
    Some(([n.x, n.y, n.z, d], feet))
}

/// Points of the upper body the mirror plane is fitted on (an even subsample).
const MIRROR_POINTS: usize = 4000;
/// Steps of the mirror plane's search.
const MIRROR_ROUNDS: usize = 40;
/// First step of the search in roll and yaw, degrees (halved when no step improves).
const MIRROR_STEP_DEG: f64 = 4.0;
/// A sole-band point of the unfiltered cloud farther than this (metres) from every
/// filtered body point of the band is a stray (a flying pixel a metre or more off the
/// animal, kept by the export), not a foot's: [`by_symmetry`] does not take it as a sole.
/// Mixed pixels at the hooves' edge on the floor, nearer, are kept: they carry the
/// floor's depth.
pub const SOLE_NEAR_BODY_M: f64 = 0.2;
/// A reflected point costs at most this distance (metres) to its nearest point.
pub const MIRROR_CAP_M: f64 = 0.05;
/// The mirror plane may turn the up direction by at most this much (degrees); a larger
/// turn means the body was not symmetric enough to tell.
pub const MAX_MIRROR_TURN_DEG: f64 = 15.0;

/// The animal's left/right mirror plane `(m, c)` (unit normal `m` across the body,
/// `m . p = c` on the plane) from the points of `body` higher than half `height` above
/// `plane`: starting from the upper body's narrowest horizontal direction through its
/// centroid, the plane's roll about the body's long axis, its yaw about up and its
/// offset are searched, coordinate by coordinate on shrinking steps, for the least mean
/// distance of each reflected point to its nearest point (capped at [`MIRROR_CAP_M`]: a
/// part seen on one side only costs the cap). `None` for fewer than 50 upper points.
pub fn mirror_plane(
    body: &[[f32; 3]],
    plane: [f64; 4],
    height: f64,
) -> Option<(Vector3<f64>, f64)> {
    let n = Vector3::new(plane[0], plane[1], plane[2]);
    let upper: Vec<[f32; 3]> = body
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .filter(|p| {
            let q = Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
            n.dot(&q) + plane[3] > 0.5 * height
        })
        .copied()
        .collect();
    if upper.len() < 50 {
        return None;
    }
    let v = |p: &[f32; 3]| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let centroid = upper.iter().map(v).sum::<Vector3<f64>>() / upper.len() as f64;
    // The narrowest horizontal direction of the upper body.
    let (e1, e2) = basis(&n);
    let (mut a, mut b, mut c) = (0.0, 0.0, 0.0);
    for p in &upper {
        let d = v(p) - centroid;
        let (x, y) = (e1.dot(&d), e2.dot(&d));
        a += x * x;
        b += x * y;
        c += y * y;
    }
    // Eigenvector of [[a, b], [b, c]] with the smaller eigenvalue.
    let theta = 0.5 * (2.0 * b).atan2(a - c);
    let major = e1 * theta.cos() + e2 * theta.sin();
    let mut m = n.cross(&major).normalize();
    let mut off = m.dot(&centroid);
    let tree = crate::spatial::PointTree::new(&upper);
    let stride = upper.len().div_ceil(MIRROR_POINTS);
    let sample: Vec<Vector3<f64>> = upper.iter().step_by(stride).map(v).collect();
    // The mismatch of the reflection across the plane of normal `m` through `off`: the
    // mean distance of each reflected point to its nearest point, capped (a part seen
    // on one side only costs the cap).
    let cost = |m: &Vector3<f64>, off: f64| -> f64 {
        sample
            .iter()
            .map(|p| {
                let r = p - m * (2.0 * (m.dot(p) - off));
                tree.nearest_one(&[r.x as f32, r.y as f32, r.z as f32])
                    .map_or(MIRROR_CAP_M, |(_, d2)| {
                        f64::from(d2).sqrt().min(MIRROR_CAP_M)
                    })
            })
            .sum::<f64>()
            / sample.len() as f64
    };
    // Roll about the body's long axis and yaw about up, then the offset, searched
    // coordinate by coordinate on shrinking steps.
    let base_m = m;
    let turn = |roll: f64, yaw: f64| -> Vector3<f64> {
        let r = nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(major), roll)
            * nalgebra::Rotation3::from_axis_angle(&nalgebra::Unit::new_normalize(n), yaw);
        (r * base_m).normalize()
    };
    let (mut roll, mut yaw) = (0.0f64, 0.0f64);
    let mut best = cost(&m, off);
    let mut step = MIRROR_STEP_DEG.to_radians();
    let mut step_off = 0.02;
    for _ in 0..MIRROR_ROUNDS {
        let mut improved = false;
        for (dr, dy, doff) in [
            (step, 0.0, 0.0),
            (-step, 0.0, 0.0),
            (0.0, step, 0.0),
            (0.0, -step, 0.0),
            (0.0, 0.0, step_off),
            (0.0, 0.0, -step_off),
        ] {
            let mt = turn(roll + dr, yaw + dy);
            let c = cost(&mt, off + doff);
            if c < best {
                (best, roll, yaw, off, m) = (c, roll + dr, yaw + dy, off + doff, mt);
                improved = true;
            }
        }
        if !improved {
            step *= 0.5;
            step_off *= 0.5;
        }
    }
    Some((m, off))
}

/// A standing plane (unit normal up, at the soles: from [`standing_plane`] and
/// [`on_soles`]) turned by the animal's anatomy instead of the contacts' fit: "up" lies
/// in the animal's left/right mirror plane ([`mirror_plane`], from the filtered `body`),
/// which fixes the roll; the pitch about the mirror plane's normal is that of the line
/// through the front and the hind feet's soles (the lowest of the unfiltered `raw`
/// points in the sole band within [`SOLE_NEAR_BODY_M`] of the filtered body there,
/// split at the body's centroid along the axis; when those
/// turn the plane by more than [`MAX_MIRROR_TURN_DEG`], the lowest with another within
/// [`SOLE_SUPPORT_M`] above it): each pair of legs stands on the ground.
/// The height is the lower of the two soles. `None` when the mirror plane is not found,
/// a group has no sole, or the turn exceeds [`MAX_MIRROR_TURN_DEG`] with either sole.
pub fn by_symmetry(
    raw: &[[f32; 3]],
    body: &[[f32; 3]],
    plane: [f64; 4],
    height: f64,
) -> Option<[f64; 4]> {
    if !(height.is_finite() && height > 0.0) {
        return None;
    }
    let n = Vector3::new(plane[0], plane[1], plane[2]);
    let (m, _) = mirror_plane(body, plane, height)?;
    let up = (n - m * m.dot(&n)).try_normalize(1e-9)?;
    let forward = m.cross(&up);
    let v = |p: &[f32; 3]| Vector3::new(f64::from(p[0]), f64::from(p[1]), f64::from(p[2]));
    let finite_body: Vec<Vector3<f64>> = body
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()))
        .map(v)
        .collect();
    let centre =
        forward.dot(&(finite_body.iter().sum::<Vector3<f64>>() / finite_body.len().max(1) as f64));
    // The sole band's points by height above the plane, front and hind of the centre.
    let in_band = |q: &Vector3<f64>| {
        let h = n.dot(q) + plane[3];
        h >= -SOLE_BAND_DOWN * height && h <= SOLE_BAND_UP * height
    };
    let low_body: Vec<[f32; 3]> = body
        .iter()
        .filter(|p| p.iter().all(|c| c.is_finite()) && in_band(&v(p)))
        .copied()
        .collect();
    let near = crate::spatial::PointTree::new(&low_body);
    let mut groups: [Vec<(f64, Vector3<f64>)>; 2] = [Vec::new(), Vec::new()];
    for p in raw.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
        let q = v(p);
        if in_band(&q)
            && near
                .nearest_one(p)
                .is_some_and(|(_, d2)| f64::from(d2) <= SOLE_NEAR_BODY_M * SOLE_NEAR_BODY_M)
        {
            groups[usize::from(forward.dot(&q) > centre)].push((up.dot(&q), q));
        }
    }
    for g in &mut groups {
        g.sort_by(|a, b| a.0.total_cmp(&b.0));
    }
    // A group's sole is its lowest point along the mirrored up; when those turn the
    // plane too far (a stray point below the hooves), the lowest point with another
    // within SOLE_SUPPORT_M above it. (Asking for that support first let the sparse
    // hoof bottoms pick a point centimetres higher in one group than in the other: the
    // bull's ground came out 1.2 degrees pitched.)
    let sole = |g: &[(f64, Vector3<f64>)], supported: bool| {
        if supported {
            (0..g.len().saturating_sub(1))
                .find(|&i| g[i + 1].0 - g[i].0 <= SOLE_SUPPORT_M)
                .map(|i| g[i].1)
        } else {
            g.first().map(|s| s.1)
        }
    };
    [false, true].into_iter().find_map(|supported| {
        let soles = [sole(&groups[0], supported)?, sole(&groups[1], supported)?];
        let along = soles[1] - soles[0];
        let along = (along - m * m.dot(&along)).try_normalize(1e-9)?;
        let new_up = (up - along * along.dot(&up)).try_normalize(1e-9)?;
        if new_up.dot(&n) < MAX_MIRROR_TURN_DEG.to_radians().cos() {
            return None;
        }
        let d = -soles
            .iter()
            .map(|s| new_up.dot(s))
            .fold(f64::INFINITY, f64::min);
        Some([new_up.x, new_up.y, new_up.z, d])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A box body on four thin legs, standing on z = 0, with stray points.
    fn table(tilt: f64) -> Vec<[f32; 3]> {
        let mut pts = Vec::new();
        let step = 0.03;
        let (l, w, leg) = (1.6, 0.5, 0.7);
        let mut x = -l / 2.0;
        while x <= l / 2.0 {
            let mut y = -w / 2.0;
            while y <= w / 2.0 {
                for z in [leg, leg + 0.6] {
                    pts.push([x, y, z]);
                }
                y += step;
            }
            let mut z = leg;
            while z <= leg + 0.6 {
                pts.push([x, -w / 2.0, z]);
                pts.push([x, w / 2.0, z]);
                z += step;
            }
            x += step;
        }
        for (lx, ly) in [(-0.7, -0.2), (-0.7, 0.2), (0.7, -0.2), (0.7, 0.2)] {
            let mut z = 0.0;
            while z < leg {
                for (dx, dy) in [(0.0, 0.0), (0.04, 0.0), (0.0, 0.04), (0.04, 0.04)] {
                    pts.push([lx + dx, ly + dy, z]);
                }
                z += step;
            }
        }
        // Tilt the whole thing about x, then move it.
        let (s, c) = tilt.to_radians().sin_cos();
        pts.into_iter()
            .map(|[x, y, z]| {
                [
                    x as f32,
                    (c * y - s * z + 0.3) as f32,
                    (s * y + c * z - 2.0) as f32,
                ]
            })
            .collect()
    }

    #[test]
    fn a_table_stands_on_its_four_legs_in_any_frame() {
        for tilt in [0.0, 37.0, 90.0, 180.0, 233.0] {
            let s =
                standing_plane(&table(tilt), None, &StanceParams::default()).expect("it stands");
            let (sn, cs) = tilt.to_radians().sin_cos();
            let up = Vector3::new(0.0, -sn, cs);
            let n = Vector3::new(s.plane[0], s.plane[1], s.plane[2]);
            assert!(n.dot(&up) > 0.9999, "tilt {tilt}: {n:?} vs {up:?}");
            // The origin of the untilted frame (ground level) lies on the plane.
            let o = Vector3::new(0.0, 0.3, -2.0);
            assert!((n.dot(&o) + s.plane[3]).abs() < 0.005, "tilt {tilt}: {s:?}");
            assert_eq!(s.legs, 4, "tilt {tilt}");
        }
    }

    #[test]
    fn a_stray_point_off_the_body_is_no_sole() {
        let body = table(0.0);
        let s = standing_plane(&body, None, &StanceParams::default()).expect("it stands");
        // A flying pixel 2 cm under the floor, 3 m beside the table's hind legs.
        let mut raw = body.clone();
        raw.push([-0.7, 3.3, -2.02]);
        let plane = by_symmetry(&raw, &body, s.plane, 1.3).expect("mirror plane");
        let n = Vector3::new(plane[0], plane[1], plane[2]);
        assert!(n.z > (0.1f64).to_radians().cos(), "{plane:?}");
        // The floor (z = -2 after the move) under the table's centre.
        assert!(
            (n.dot(&Vector3::new(0.0, 0.3, -2.0)) + plane[3]).abs() < 0.003,
            "{plane:?}"
        );
    }

    #[test]
    fn a_legless_body_does_not_stand() {
        let body: Vec<[f32; 3]> = table(0.0).into_iter().filter(|p| p[2] > -1.3).collect();
        // Cut away the legs (below -2 + 0.7): the box alone lies on a face, filling it.
        let s = standing_plane(&body, None, &StanceParams::default());
        assert!(s.is_none(), "{s:?}");
        assert!(standing_plane(&[], None, &StanceParams::default()).is_none());
        assert!(standing_plane(&[[f32::NAN; 3]; 20], None, &StanceParams::default()).is_none());
    }
}
