//! Synthetic scenes and a virtual LiDAR, deterministic from a seed: indoor scenes from
//! primitives (`scenes`), the height-adjustable rig of Li et al. §3.2 (`rig`), and the survey
//! with panoramas, drift, ground truth and integrity (`simulate`); plus the small two-station
//! `sample` the service processes on first start.

mod primitives;
pub mod rig;
pub mod sample;
mod scene;
pub mod scenes;
pub mod simulate;

pub use primitives::{cylinder, ring, tessellated_box};
pub use scene::{Hit, Material, Scene, box_mesh};
