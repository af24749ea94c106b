//! The comparison of Li et al. Table 1, at one removal rate: our elimination, the other overlap
//! test, and the uniform and curvature baselines tuned to keep as many points, each costed.

use super::eliminate::{Merged, eliminate};
use super::{Overlap, Params, baselines, cost};
use crate::Progress;
use scanforge_geom::{GroundTruth, Point3, PointCloud};
use serde::Serialize;
use std::time::Instant;

/// One row of the comparison (Li et al. Table 1's columns, plus what the removal cost).
#[derive(Debug, Clone, Serialize)]
pub struct ComparisonRow {
    pub method: String,
    pub points_before: usize,
    pub points_after: usize,
    pub removed: usize,
    pub removal_rate: f64,
    pub seconds: f64,
    #[serde(flatten)]
    pub cost: cost::Cost,
}

/// The comparison rows: ours, the other overlap test, and the two baselines at our removal rate.
pub fn compare(
    merged: &Merged,
    fused: &PointCloud,
    seconds: f64,
    truth: &GroundTruth,
    params: &Params,
    progress: &dyn Progress,
) -> Option<Vec<ComparisonRow>> {
    let r = params.radius_m.unwrap_or_default();
    let before = &merged.cloud.positions;
    let reference = cost::Reference::new(truth);
    let before_index = scanforge_geom::NearestPoints::new(before);
    let tau = 2.0 * r;
    let row = |method: String, after: &[Point3], seconds: f64| ComparisonRow {
        method,
        points_before: before.len(),
        points_after: after.len(),
        removed: before.len() - after.len(),
        removal_rate: (before.len() - after.len()) as f64 / before.len().max(1) as f64,
        seconds,
        cost: cost::cost(before, &before_index, after, reference.as_ref(), tau),
    };
    let mut rows = vec![row(format!("gaussian barycentres, {}", params.overlap.label()), &fused.positions, seconds)];
    let other = match params.overlap {
        Overlap::Voxels => Overlap::Boxes,
        Overlap::Boxes => Overlap::Voxels,
    };
    let started = Instant::now();
    let theirs = eliminate(merged, other, r, progress)?;
    let other_fused = theirs.fused(merged);
    rows.push(row(
        format!("gaussian barycentres, {}", other.label()),
        &other_fused.positions,
        started.elapsed().as_secs_f64(),
    ));
    progress.fraction(0.55);
    let target = fused.len();
    // A baseline's row: the points it keeps and the seconds its (tuned) selection took.
    let baseline = |method: &str, select: &dyn Fn() -> Vec<usize>| {
        let started = Instant::now();
        let kept = select();
        let seconds = started.elapsed().as_secs_f64();
        let points: Vec<Point3> = kept.iter().map(|&i| before[i]).collect();
        row(method.into(), &points, seconds)
    };
    let edge = baselines::uniform_edge(before, target, r);
    rows.push(baseline("uniform sampling", &|| baselines::first_per_voxel(before, edge)));
    progress.fraction(0.75);
    if progress.cancelled() {
        return None;
    }
    rows.push(baseline("curvature sampling", &|| baselines::curvature(before, target)));
    progress.fraction(1.0);
    Some(rows)
}
