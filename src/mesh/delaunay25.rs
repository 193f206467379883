//! The sheep paper's mesh: a Delaunay triangulation of the (octree-reduced) cloud on the
//! body's projection, lifted back to 3-D (a 2.5-D triangulation).
//!
//! The projection plane is the plane of the cloud's two largest principal axes (the
//! body's side, for a scan taken from one side; the smallest axis is the direction the
//! points were seen from). The points are triangulated there with spade's Delaunay, each
//! triangle keeps its three 3-D points, and triangles with a 3-D edge longer than
//! `max_edge_m` are dropped: they span what the projection folds together (the far side
//! of a leg, a gap between legs, the silhouette). The surface is one sheet seen from the
//! projection's side: what folds back under the projection (a full 360° body) is not
//! represented: use greedy projection for that.
//!
//! Triangles are counter-clockwise seen from the side the point normals point to (for
//! most of the area), or from the smallest principal axis's side without normals.

use super::gp3::usable_points;
use super::{v3, Mesh, MeshError};
use crate::camera::shapes::Vec3;
use nalgebra::{Matrix3, SymmetricEigen};
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

/// The 2.5-D Delaunay's one parameter.
///
/// | field | default | meaning |
/// |---|---|---|
/// | `max_edge_m` | 0.05 | longest 3-D triangle edge kept: a few times the point spacing |
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Delaunay25Params {
    pub max_edge_m: f64,
}

impl Default for Delaunay25Params {
    fn default() -> Self {
        Delaunay25Params { max_edge_m: 0.05 }
    }
}

impl Delaunay25Params {
    /// Checks the fields.
    pub fn validate(&self) -> Result<(), MeshError> {
        if self.max_edge_m.is_finite() && self.max_edge_m > 0.0 {
            Ok(())
        } else {
            Err(MeshError::BadParameter {
                name: "delaunay.max_edge",
                reason: "must be > 0 m",
                value: self.max_edge_m,
            })
        }
    }
}

struct Flat {
    uv: Point2<f64>,
}

impl HasPosition for Flat {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        self.uv
    }
}

/// Triangulates `points` on their principal plane; `normals` (empty, or one per point)
/// only choose the side the triangles face.
pub fn delaunay_2_5d(
    points: &[[f32; 3]],
    normals: &[[f32; 3]],
    params: &Delaunay25Params,
) -> Result<Mesh, MeshError> {
    params.validate()?;
    let with_normals = !normals.is_empty();
    let (index, normal) = usable_points(points, with_normals.then_some(normals))?;
    let pos: Vec<Vec3> = index.iter().map(|&i| v3(points[i as usize])).collect();
    let centroid = pos.iter().sum::<Vec3>() / pos.len() as f64;
    let mut cov = Matrix3::zeros();
    for p in &pos {
        let d = p - centroid;
        cov += d * d.transpose();
    }
    let eig = SymmetricEigen::new(cov);
    let mut order = [0usize, 1, 2];
    order.sort_by(|&a, &b| eig.eigenvalues[b].total_cmp(&eig.eigenvalues[a]));
    let u: Vec3 = eig.eigenvectors.column(order[0]).into_owned();
    let w: Vec3 = eig.eigenvectors.column(order[2]).into_owned();
    let v = w.cross(&u);
    let mut dt: DelaunayTriangulation<Flat> = DelaunayTriangulation::new();
    let mut owner: Vec<usize> = Vec::with_capacity(pos.len());
    for (k, p) in pos.iter().enumerate() {
        let d = p - centroid;
        let before = dt.num_vertices();
        if let Ok(h) = dt.insert(Flat {
            uv: Point2::new(d.dot(&u), d.dot(&v)),
        }) {
            if h.index() == before {
                owner.push(k);
            }
        }
    }
    let max_sq = params.max_edge_m * params.max_edge_m;
    let mut tris: Vec<[u32; 3]> = Vec::new();
    let mut facing = 0.0;
    for f in dt.inner_faces() {
        let t = f.vertices().map(|h| owner[h.fix().index()]);
        let [a, b, c] = t.map(|k| pos[k]);
        if (b - a).norm_squared() > max_sq
            || (c - b).norm_squared() > max_sq
            || (a - c).norm_squared() > max_sq
        {
            continue;
        }
        let area_n = (b - a).cross(&(c - a));
        let longest = (b - a)
            .norm_squared()
            .max((c - b).norm_squared())
            .max((a - c).norm_squared());
        if area_n.norm() <= 1e-9 * longest {
            continue;
        }
        if with_normals {
            facing += area_n.dot(&(normal[t[0]] + normal[t[1]] + normal[t[2]]));
        }
        tris.push(t.map(|k| index[k]));
    }
    if tris.is_empty() {
        return Err(MeshError::NoTriangles {
            points: pos.len(),
            search_radius_m: params.max_edge_m,
        });
    }
    if facing < 0.0 {
        for t in &mut tris {
            t.swap(1, 2);
        }
    }
    Ok(Mesh::from_indexed(points, &tris))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_height_field_is_triangulated_whole() {
        let mut pts = Vec::new();
        for j in 0..30 {
            for i in 0..40 {
                let (x, y) = (i as f32 * 0.01, j as f32 * 0.01);
                pts.push([x, y, 0.02 * (x * 10.0).sin()]);
            }
        }
        let m = delaunay_2_5d(&pts, &[], &Delaunay25Params::default()).expect("meshes");
        let q = super::super::quality::check(&m);
        assert!(q.is_clean(), "{q:?}");
        assert_eq!(q.boundary_loops, 1);
        assert_eq!(m.triangles.len(), 2 * 39 * 29);
        assert_eq!(m.vertices.len(), pts.len());
    }

    #[test]
    fn normals_choose_the_side() {
        let pts = [
            [0.0, 0.0, 0.0],
            [0.01, 0.0, 0.0],
            [0.0, 0.01, 0.0],
            [0.01, 0.01, 0.0],
        ];
        for nz in [1.0f32, -1.0] {
            let m = delaunay_2_5d(&pts, &[[0.0, 0.0, nz]; 4], &Delaunay25Params::default())
                .expect("meshes");
            for t in &m.triangles {
                let [a, b, c] = m.corners(t);
                assert!((b - a).cross(&(c - a)).z * nz as f64 > 0.0);
            }
        }
    }
}
