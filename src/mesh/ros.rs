//! The mesher node's transport-free parts: a cloud to a mesh (normals from the cloud's
//! `normal_x/y/z` fields, or estimated), and a mesh to the two messages it publishes.

use super::{build_mesh, Mesh, MeshError, MeshParams};
use crate::cloud::Cloud;
use crate::msg::shape::{self, MeshTriangle};
use crate::msg::{ColorRGBA, Header, Marker, Point, Pose, Time, Vector3};
use crate::normals::{estimate_normals, normals_from_fields, NormalParams};

/// The marker's colour: a light hide brown, opaque.
pub const MESH_COLOR: ColorRGBA = ColorRGBA::new(0.78, 0.64, 0.5, 1.0);

/// Normals for `cloud`: its own normal fields when it has them, else estimated from the
/// `k` nearest points and turned away from the cloud's centroid (outward on a body).
pub fn cloud_normals(cloud: &Cloud, k: usize) -> Result<Vec<[f32; 3]>, MeshError> {
    if let Some(n) = normals_from_fields(cloud) {
        return Ok(n.iter().map(|n| n.normal).collect());
    }
    let pts = cloud.points();
    let mut sum = [0.0f64; 3];
    let mut count = 0usize;
    for p in pts.iter().filter(|p| p.iter().all(|c| c.is_finite())) {
        for i in 0..3 {
            sum[i] += p[i] as f64;
        }
        count += 1;
    }
    if count < 3 {
        return Err(MeshError::TooFewPoints {
            usable: count,
            total: pts.len(),
        });
    }
    let centroid = sum.map(|s| (s / count as f64) as f32);
    let normals =
        estimate_normals(pts, &NormalParams { k, radius: 0.0 }, centroid).map_err(|_| {
            MeshError::BadParameter {
                name: "normal_k",
                reason: "must be > 0",
                value: k as f64,
            }
        })?;
    // Towards the centroid, then turned: away from it.
    Ok(normals.iter().map(|n| n.normal.map(|c| -c)).collect())
}

/// Meshes a cloud (see [`cloud_normals`] and [`build_mesh`]).
pub fn mesh_cloud(cloud: &Cloud, params: &MeshParams) -> Result<Mesh, MeshError> {
    let normals = cloud_normals(cloud, params.normal_k)?;
    build_mesh(cloud.points(), &normals, params)
}

/// The mesh as a `TRIANGLE_LIST` marker (three points per triangle, in the mesh's
/// counter-clockwise order), namespace `mesh`, id 0, in `frame_id`.
pub fn mesh_marker(mesh: &Mesh, frame_id: &str, stamp_ns: i64) -> Marker {
    let points = mesh
        .triangles
        .iter()
        .flat_map(|t| t.map(|i| point(mesh.vertices[i as usize])))
        .collect();
    Marker {
        header: Header {
            stamp: Time::from_ns(stamp_ns),
            frame_id: frame_id.to_string(),
        },
        ns: "mesh".into(),
        id: 0,
        type_: Marker::TRIANGLE_LIST,
        action: Marker::ADD,
        pose: Pose::default(),
        scale: Vector3 {
            x: 1.0,
            y: 1.0,
            z: 1.0,
        },
        color: MESH_COLOR,
        points,
        ..Marker::default()
    }
}

/// The mesh as `shape_msgs/msg/Mesh`.
pub fn shape_mesh(mesh: &Mesh) -> shape::Mesh {
    shape::Mesh {
        triangles: mesh
            .triangles
            .iter()
            .map(|t| MeshTriangle { vertex_indices: *t })
            .collect(),
        vertices: mesh.vertices.iter().map(|v| point(*v)).collect(),
    }
}

fn point(v: [f32; 3]) -> Point {
    Point::from(v.map(f64::from))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn messages_carry_the_mesh() {
        let mesh = Mesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            triangles: vec![[0, 1, 2]],
            source: vec![0, 1, 2],
        };
        let m = mesh_marker(&mesh, "ground", 1_500_000_000);
        assert_eq!(m.type_, Marker::TRIANGLE_LIST);
        assert_eq!(m.points.len(), 3);
        assert_eq!(m.points[1].x, 1.0);
        assert_eq!(m.header.stamp.sec, 1);
        assert_eq!(m.header.frame_id, "ground");
        let s = shape_mesh(&mesh);
        assert_eq!(s.triangles[0].vertex_indices, [0, 1, 2]);
        assert_eq!(s.vertices.len(), 3);
    }
}
