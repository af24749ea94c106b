//! Plain geometric data and the queries every stage shares: point clouds, poses, stations, meshes,
//! bounding boxes and nearest-neighbour distances. No I/O, no async.

mod aabb;
mod camera;
mod cloud;
mod distance;
mod image;
mod local_shape;
mod mesh;
mod pose;
mod qsc;
mod random;
mod survey;
pub mod vector;

pub use aabb::Aabb;
pub use camera::Camera;
pub use cloud::PointCloud;
pub use distance::{
    DistanceSummary, Histogram, NearestPoints, NearestSurface, distances_to_mesh, distances_to_points, fraction_within,
};
pub use image::{PixelSource, Pixels, RgbImage};
pub use local_shape::surface_variation;
pub use mesh::Mesh;
pub use pose::{Pose, PoseError};
pub use qsc::Qsc;
pub use random::unit_hash;
pub use survey::{GroundTruth, Station, StationImage, Survey};

/// A position in metres.
pub type Point3 = [f64; 3];
