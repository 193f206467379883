//! livestock_perception: measure live cattle and sheep from 3-D point clouds, as ROS 2
//! nodes.
//!
//! The library has a transport-free core and the layers the nodes stand on:
//! - [`cloud`]: the in-memory point cloud and the interleaved-record codec;
//! - [`msg`]: ROS 2 wire types mirrored exactly, CDR, `.msg` definitions and schemas;
//! - [`io`]: cloud files (PCD, PLY, plain-text x y z);
//! - [`bag`]: rosbag2-compatible MCAP bags, streamed;
//! - [`params`]: declared, typed stage parameters (what `-p` and `--params-file` set),
//!   shared by the stages and the node runtime without tying the stages to it;
//! - [`scan`]: the whole chain in-process on scan files, the ground found.
//! - [`classify`]: VFH signatures (PCL's) and the model library that picks the animal.
//! - [`spatial`], [`normals`]: the shared kd-tree and PCA normals (classifier,
//!   registration, mesher).
//! - [`track`], [`markers`]: the measurer node's transport-free parts (an animal over
//!   frames as one track with a robust combined estimate; a measurement as RViz markers).

pub mod accuracy;
pub mod bag;
pub mod calibrate;
pub mod camera;
pub mod classify;
pub mod cloud;
pub mod filter;
pub mod geometry;
pub mod io;
pub mod launch;
pub mod markers;
pub mod measure;
pub mod mesh;
pub mod msg;
pub mod node;
pub mod normals;
pub mod params;
pub mod register;
pub mod scan;
pub mod segment;
pub mod spatial;
pub mod species;
pub mod stance;
pub mod track;
