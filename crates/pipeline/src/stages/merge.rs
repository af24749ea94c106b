//! Fusion (Li et al. §2, the last step before meshing): the stations' world clouds concatenated
//! into one. Overlap redundancy elimination (§4) will run just before this and shrink the overlap.

use crate::{PipelineError, StageReport};
use scanforge_geom::PointCloud;

pub const NAME: &str = "merge";

pub fn run(clouds: Vec<PointCloud>, report: &mut StageReport) -> Result<PointCloud, PipelineError> {
    report.points_in = clouds.iter().map(PointCloud::len).sum();
    let mut fused = PointCloud::default();
    fused.positions.reserve(report.points_in);
    for cloud in &clouds {
        fused.append(cloud);
    }
    if fused.is_empty() {
        return Err(PipelineError::EmptyInput("no points left to fuse".into()));
    }
    report.points_out = fused.len();
    Ok(fused)
}
