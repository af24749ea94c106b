//! Coordinate conversion (Li et al. §2, step 4): every station's cloud from its sensor frame into
//! the world frame with the station's pose, `p_world = R · p_sensor + t`.

use crate::{PipelineError, Progress, StageReport};
use rayon::prelude::*;
use scanforge_geom::{PointCloud, Station};

pub const NAME: &str = "to_world";

/// The stations' clouds in world coordinates, in station order.
pub fn run(
    stations: &[Station],
    progress: &dyn Progress,
    report: &mut StageReport,
) -> Result<Vec<PointCloud>, PipelineError> {
    report.points_in = stations.iter().map(|s| s.cloud.len()).sum();
    let clouds: Vec<PointCloud> = stations.par_iter().map(|s| s.cloud.transformed(&s.pose)).collect();
    if progress.cancelled() {
        return Err(PipelineError::Cancelled { stage: NAME });
    }
    report.points_out = clouds.iter().map(PointCloud::len).sum();
    Ok(clouds)
}
