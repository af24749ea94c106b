//! Overlap redundancy elimination (Li et al. §4, steps 1–5 and Eq. 1, as restored in
//! `shared/design/papers.md` A2), run after registration and before fusion (A1). One pass is
//! `eliminate.rs`:
//! 1. exact duplicates ("same-name points", zero distance) are removed first and counted;
//! 2. the overlap between stations is found (`overlap.rs`: the paper's boxes, or shared voxels);
//! 3. the overlap is partitioned into voxels of edge `r`, and each voxel holding two or more points
//!    is replaced by their Gaussian-weighted barycentre (`barycentre.rs`), weighted also by each
//!    point's measurement precision (`1 / range²` from its own station) when that is on, with
//!    colour, intensity and normal carried by the same weights;
//! 4. points outside the overlap are untouched; kept points plus barycentres are the fused cloud.
//!
//! With `compare` on, the stage also runs the other overlap test and the two baselines of the
//! paper's Table 1 at the same removal rate (`compare.rs`, `baselines.rs`) and reports what each
//! costs (`cost.rs`); the page plots the rows.

mod barycentre;
mod baselines;
mod compare;
mod cost;
mod eliminate;
mod overlap;

pub use compare::ComparisonRow;
pub use overlap::Overlap;

use crate::{PipelineError, Progress, StageReport};
use eliminate::{Merged, eliminate};
use scanforge_geom::{GroundTruth, Point3, PointCloud};
use serde::{Deserialize, Serialize};
use std::time::Instant;

pub const NAME: &str = "dedupe";

/// Overlap redundancy elimination options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Run the stage at all.
    pub enabled: bool,
    /// How the overlap between stations is found: `voxels` (shared voxels of edge `r`) or `boxes`
    /// (the paper's bounding boxes).
    pub overlap: Overlap,
    /// The neighbourhood size `r` of Eq. 1, metres; when absent, the thinning voxel, so an overlap
    /// ends at the density of one station.
    pub radius_m: Option<f64>,
    /// Weight each point also by its measurement precision (1 / range² from its own station).
    pub precision_weighting: bool,
    /// Also run the other overlap test and the uniform and curvature baselines at the same removal
    /// rate, and measure what each costs (Table 1 of the paper, with Chamfer/Hausdorff distances).
    pub compare: bool,
    /// Above this many input points the comparison is skipped (it costs several times the
    /// elimination itself: neighbour searches and distances to the reference for four clouds).
    pub compare_max_points: usize,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            enabled: true,
            overlap: Overlap::Voxels,
            radius_m: None,
            precision_weighting: true,
            compare: true,
            compare_max_points: 2_000_000,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), PipelineError> {
        match self.radius_m {
            Some(r) if !(r.is_finite() && r > 0.0 && r <= 10.0) => Err(PipelineError::InvalidConfig(format!(
                "dedupe.radius_m is {r}; expected a number of metres in (0, 10]"
            ))),
            _ => Ok(()),
        }
    }

    /// The parameters with `r` fixed: the thinning voxel when not given.
    pub fn resolved(&self, thin_voxel_m: f64) -> Params {
        Params { radius_m: Some(self.radius_m.unwrap_or(thin_voxel_m)), ..self.clone() }
    }
}

/// The stage's output: the fused cloud (kept points and barycentres) and the points it removed.
pub struct Deduped {
    pub fused: PointCloud,
    pub removed: PointCloud,
}

/// Eliminates the overlap redundancy of `clouds` (world frame, one per station, whose scanners
/// stood at `station_origins`) with `params` (resolved).
pub fn run(
    clouds: Vec<PointCloud>,
    station_origins: &[Point3],
    truth: &GroundTruth,
    params: &Params,
    progress: &dyn Progress,
    report: &mut StageReport,
) -> Result<Deduped, PipelineError> {
    report.points_in = clouds.iter().map(PointCloud::len).sum();
    let r = params.radius_m.ok_or_else(|| PipelineError::InvalidConfig("dedupe.radius_m was not resolved".into()))?;
    let merged = Merged::new(&clouds, station_origins, params.precision_weighting);
    drop(clouds);
    if !params.enabled {
        report.points_out = merged.cloud.len();
        return Ok(Deduped { fused: merged.cloud, removed: PointCloud::default() });
    }
    let cancelled = || PipelineError::Cancelled { stage: NAME };
    let started = Instant::now();
    let ours = eliminate(&merged, params.overlap, r, progress).ok_or_else(cancelled)?;
    let seconds = started.elapsed().as_secs_f64();
    let fused = ours.fused(&merged);
    let before = merged.cloud.len();
    report.points_out = fused.len();
    report.set("radius_m", r);
    report.set("overlap", params.overlap.label());
    report.set("precision_weighting", params.precision_weighting);
    report.set("exact_duplicates", ours.exact_duplicates);
    report.set("overlap_points", ours.overlap_points);
    report.set("barycentres", ours.neighbourhoods);
    report.set("removal_rate", (before - fused.len()) as f64 / before.max(1) as f64);
    report.set("elimination_seconds", seconds);
    progress.fraction(0.3);
    if params.compare && before <= params.compare_max_points {
        let started = Instant::now();
        let rows = compare::compare(&merged, &fused, seconds, truth, params, progress).ok_or_else(cancelled)?;
        report.set("comparison", serde_json::to_value(rows).unwrap_or_default());
        report.set("comparison_seconds", started.elapsed().as_secs_f64());
    } else if params.compare {
        report.set(
            "comparison_skipped",
            format!("{before} points is above dedupe.compare_max_points ({})", params.compare_max_points),
        );
    }
    let removed = merged.cloud.select(&ours.removed);
    Ok(Deduped { fused, removed })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NoProgress;

    /// A plane `z = height` over `[x0, x0 + 1] × [0, 1]`, every 5 mm.
    fn plane(x0: f64, height: f64) -> Vec<Point3> {
        (0..200 * 200).map(|i| [x0 + (i % 200) as f64 * 0.005, (i / 200) as f64 * 0.005, height]).collect()
    }

    fn run_with(clouds: Vec<PointCloud>, params: Params) -> (Deduped, StageReport) {
        let mut report = StageReport::new(NAME);
        let origins = vec![[0.5, 0.5, 1.0]; clouds.len()];
        let out = run(clouds, &origins, &GroundTruth::default(), &params.resolved(0.01), &NoProgress, &mut report)
            .expect("runs");
        (out, report)
    }

    #[test]
    fn the_box_test_calls_a_whole_room_overlap_where_shared_voxels_find_none() {
        // Station A: a floor with a 1 m post in one corner, so its box spans z 0–1. Station B: a
        // shelf at z = 0.5, inside A's box but on no surface A saw.
        let mut a = plane(0.0, 0.0);
        a.extend((0..200).map(|i| [0.0, 0.0, i as f64 * 0.005]));
        let (a, b) = (PointCloud::from_positions(a), PointCloud::from_positions(plane(0.0037, 0.5)));
        let params = Params { compare: false, precision_weighting: false, ..Params::default() };
        let (_, voxels) = run_with(vec![a.clone(), b.clone()], params.clone());
        let (_, boxes) = run_with(vec![a, b], Params { overlap: Overlap::Boxes, ..params });
        let figure = |r: &StageReport, key: &str| r.extra[key].as_u64().expect(key);
        assert!(figure(&voxels, "overlap_points") < 100, "{:?}", voxels.extra);
        assert!(figure(&boxes, "overlap_points") >= 39_000, "{:?}", boxes.extra);
        // On B's own points, the box test then merges neighbours of one station as if redundant.
        assert!(boxes.points_out + 1_000 < voxels.points_out, "{} vs {}", boxes.points_out, voxels.points_out);
    }

    #[test]
    fn exact_duplicates_go_first_and_large_inputs_skip_the_comparison() {
        let a = PointCloud::from_positions(plane(0.0, 0.0));
        let (out, report) = run_with(vec![a.clone(), a], Params { compare_max_points: 1_000, ..Params::default() });
        assert_eq!(report.extra["exact_duplicates"], 40_000);
        // The copy's voxels are shared, so the 5 mm points left merge four to a 1 cm voxel.
        assert_eq!(out.fused.len(), 10_000);
        assert!(report.extra["comparison_skipped"].as_str().expect("said").contains("compare_max_points"));
        assert!(!report.extra.contains_key("comparison"));
    }
}
