//! `mesher`: a triangle mesh of the animal's surface.
//!
//! Subscribes `animal/model` (the stitched animal, PointCloud2; its `normal_x/y/z`
//! fields are used when present, else normals are estimated from `normal_k` neighbours
//! and turned outward from the centroid); publishes `animal/mesh`
//! (visualization_msgs/msg/Marker `TRIANGLE_LIST`, which RViz and Foxglove draw) and
//! `animal/mesh_raw` (shape_msgs/msg/Mesh, for code), both in the cloud's frame.
//!
//! Offline: `mesher --input MODEL.pcd --output MESH.ply` (or `.obj`) writes the mesh file;
//! `--output OUT.mcap` writes both topics to a bag. A cloud that cannot be meshed is
//! logged once as a warning and produces nothing. See `livestock_perception::mesh` for
//! the methods and the parameters.

use livestock_perception::bag::{Durability, History, Qos, Reliability};
use livestock_perception::cloud::Cloud;
use livestock_perception::io::read_cloud;
use livestock_perception::mesh::ros::{mesh_cloud, mesh_marker, shape_mesh};
use livestock_perception::mesh::{param_specs, MeshParams};
use livestock_perception::msg::{shape, Marker, PointCloud2, RosMessage};
use livestock_perception::node::{self, qos, Mode, NodeInfo, Outbox, Port, Processor, Setup};
use std::path::Path;
use std::process::ExitCode;

/// The meshes: reliable and transient local (a late RViz or recorder gets the latest mesh,
/// as it gets the latest measurement), keep last 1 (a mesh is large).
const MESH_OUT: Qos = Qos {
    history: History::KeepLast,
    depth: 1,
    reliability: Reliability::Reliable,
    durability: Durability::TransientLocal,
};

struct Mesher {
    params: MeshParams,
}

impl Processor for Mesher {
    fn process(&mut self, cloud: Cloud, out: &mut Outbox) -> Result<(), String> {
        let mesh = mesh_cloud(&cloud, &self.params).map_err(|e| e.to_string())?;
        out.message(
            "mesh",
            cloud.stamp_ns,
            &mesh_marker(&mesh, &cloud.frame_id, cloud.stamp_ns),
        )
        .map_err(|e| e.to_string())?;
        out.message("mesh_raw", cloud.stamp_ns, &shape_mesh(&mesh))
            .map_err(|e| e.to_string())
    }
}

fn info() -> NodeInfo {
    NodeInfo {
        name: "mesher",
        summary: "triangle mesh of the animal: greedy projection (PCL's GP3) or 2.5-D Delaunay",
        params: param_specs(),
        inputs: vec![Port {
            key: "input",
            topic: "animal/model",
            type_name: PointCloud2::TYPE_NAME,
            qos: qos::CLOUD_IN,
            description: "the stitched animal (normal_x/y/z fields used when present)",
        }],
        outputs: vec![
            Port {
                key: "mesh",
                topic: "animal/mesh",
                type_name: Marker::TYPE_NAME,
                qos: MESH_OUT,
                description: "the mesh as a TRIANGLE_LIST marker (RViz, Foxglove), input frame",
            },
            Port {
                key: "mesh_raw",
                topic: "animal/mesh_raw",
                type_name: shape::Mesh::TYPE_NAME,
                qos: MESH_OUT,
                description: "the mesh as shape_msgs/Mesh (vertices, triangles), input frame",
            },
        ],
    }
}

/// True for the mesh files the mesher writes itself (the runtime writes clouds and bags).
fn is_mesh_file(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("ply") || e.eq_ignore_ascii_case("obj"))
}

/// `--input CLOUD --output MESH.ply|MESH.obj`.
fn write_mesh_file(setup: &Setup, input: &Path, output: &Path) -> Result<(), String> {
    let params = MeshParams::from_params(&setup.params).map_err(|e| e.to_string())?;
    let cloud = read_cloud(input).map_err(|e| e.to_string())?;
    let mesh = mesh_cloud(&cloud, &params).map_err(|e| format!("{}: {e}", input.display()))?;
    let is_obj = output
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("obj"));
    if is_obj {
        mesh.write_obj(output)
    } else {
        mesh.write_ply(output, &format!("mesher: {}", input.display()))
    }
    .map_err(|e| e.to_string())?;
    setup.log.info(format!(
        "{}: {} vertices, {} triangles",
        output.display(),
        mesh.vertices.len(),
        mesh.triangles.len()
    ));
    Ok(())
}

fn main() -> ExitCode {
    let argv: Vec<String> = std::env::args().skip(1).collect();
    if let Ok(setup) = Setup::resolve(info(), argv, std::env::var("ROS_DOMAIN_ID").ok()) {
        if let Mode::Offline {
            input: Some(input),
            output,
        } = &setup.mode
        {
            if is_mesh_file(output) {
                return match write_mesh_file(&setup, input, output) {
                    Ok(()) => ExitCode::SUCCESS,
                    Err(e) => {
                        eprintln!("Error: {e}");
                        ExitCode::FAILURE
                    }
                };
            }
        }
    }
    // Everything else (DDS, bags, help and usage errors) as every node does it.
    node::main_processor(info(), |p| {
        Ok(Mesher {
            params: MeshParams::from_params(p)?,
        })
    })
}
