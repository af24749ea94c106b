//! Synthetic scenes and a virtual LiDAR, deterministic from a seed. For now only the small
//! sample the service processes on first start; the full simulator (scenes, the
//! height-adjustable rig of Li et al. §3.2, panoramas) grows here.

pub mod sample;
mod scene;

pub use scene::{Scene, box_mesh};
