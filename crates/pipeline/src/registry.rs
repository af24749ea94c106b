//! The stage registry (as PDAL's): each stage's name, summary and parameter schema with defaults,
//! served by `GET /api/v1/stages` so a client can build its form from it.

use crate::stages::{dedupe, merge, thin, to_world, upsample};
use serde::Serialize;
use utoipa::PartialSchema;

#[derive(Debug, Clone, Serialize)]
pub struct StageInfo {
    pub name: &'static str,
    pub summary: &'static str,
    /// Where in the papers the stage comes from.
    pub source: &'static str,
    /// The key of its section in the job configuration, when it has options.
    pub config_key: Option<&'static str>,
    pub defaults: serde_json::Value,
    pub schema: serde_json::Value,
}

pub fn stages() -> Vec<StageInfo> {
    let none = serde_json::Value::Null;
    vec![
        StageInfo {
            name: to_world::NAME,
            summary: "Transform each station's cloud into the world frame with its pose.",
            source: "Li et al. §2 (coordinate conversion)",
            config_key: None,
            defaults: none.clone(),
            schema: none.clone(),
        },
        StageInfo {
            name: thin::NAME,
            summary: "Voxel thinning: one centroid per voxel, per station.",
            source: "Li et al. §2 (thinning)",
            config_key: Some("thin"),
            defaults: serde_json::to_value(thin::Params::default()).unwrap_or_default(),
            schema: serde_json::to_value(thin::Params::schema()).unwrap_or_default(),
        },
        StageInfo {
            name: dedupe::NAME,
            summary: "Overlap redundancy elimination: exact duplicates removed, each neighbourhood of the overlap between stations replaced by its Gaussian-weighted barycentre; compared with uniform and curvature sampling at the same removal rate.",
            source: "Li et al. §4, Eq. 1 and Table 1",
            config_key: Some("dedupe"),
            defaults: serde_json::to_value(dedupe::Params::default()).unwrap_or_default(),
            schema: serde_json::to_value(dedupe::Params::schema()).unwrap_or_default(),
        },
        StageInfo {
            name: merge::NAME,
            summary: "Fuse the stations' clouds into one.",
            source: "Li et al. §2 (fusion)",
            config_key: None,
            defaults: none.clone(),
            schema: none.clone(),
        },
        StageInfo {
            name: upsample::NAME,
            summary: "Upsampling with the station photos: optionally the camera pose refined by mutual information; the points each camera sees (QSC depth maps); then every pixel inside a kept Delaunay triangle of their projections meets that triangle (ray-triangle), or every pixel of an image segment meets the segment's RANSAC plane (ray-plane); coloured by the pixel, each point carrying its distance to the nearest real measurement; scored against held-out real points or the true surface beside a nearest-neighbour baseline.",
            source: "Wang et al. §3.1–3.5 and §4 (Table 1)",
            config_key: Some("upsample"),
            defaults: serde_json::to_value(upsample::Params::default()).unwrap_or_default(),
            schema: serde_json::to_value(upsample::Params::schema()).unwrap_or_default(),
        },
        StageInfo {
            name: "evaluate",
            summary: "Distances from the fused cloud to the archive's ground truth.",
            source: "scan-archive.md (ground_truth)",
            config_key: None,
            defaults: none.clone(),
            schema: none,
        },
    ]
}
