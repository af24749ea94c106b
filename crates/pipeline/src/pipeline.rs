//! The order of the stages (Li et al. §2, with the reordering of `shared/design/papers.md` A1):
//! to world → thin → overlap redundancy elimination → merge, then upsampling with the station
//! photos (Wang et al.) and the accuracy against ground truth.

use crate::stages::{dedupe, merge, thin, to_world, upsample};
use crate::{InputSummary, Metrics, PipelineConfig, PipelineError, Progress, StageReport, eval};
use scanforge_geom::{PointCloud, Survey};
use std::time::Instant;

/// What a run produces.
#[derive(Debug, Clone)]
pub struct Output {
    pub fused: PointCloud,
    /// The points overlap redundancy elimination replaced or dropped (empty when it is off).
    pub removed: PointCloud,
    /// The upsampled cloud, with each point's confidence (empty without usable images).
    pub dense: PointCloud,
    pub metrics: Metrics,
}

/// The stage names in running order (for progress and the stage registry).
pub const STAGES: &[&str] = &[to_world::NAME, thin::NAME, dedupe::NAME, merge::NAME, upsample::NAME, "evaluate"];

/// Runs the whole pipeline on a survey.
pub fn run(survey: &Survey, config: &PipelineConfig, progress: &dyn Progress) -> Result<Output, PipelineError> {
    config.validate()?;
    let started = Instant::now();
    let input = InputSummary { stations: survey.stations.len(), points: survey.point_count() };
    if input.points == 0 {
        return Err(PipelineError::EmptyInput("the survey has no points".into()));
    }
    let mut stages = Vec::new();
    let stage = |index: usize| {
        progress.stage(STAGES[index], index, STAGES.len());
        (StageReport::new(STAGES[index]), Instant::now())
    };
    let finish = |(mut report, t): (StageReport, Instant), stages: &mut Vec<StageReport>| {
        report.seconds = t.elapsed().as_secs_f64();
        stages.push(report);
    };

    let mut s = stage(0);
    let world = to_world::run(&survey.stations, progress, &mut s.0)?;
    finish(s, &mut stages);

    let resolved = config.resolved(&world);
    let mut s = stage(1);
    let thinned = thin::run(world, &resolved.thin, progress, &mut s.0)?;
    finish(s, &mut stages);

    let mut s = stage(2);
    let origins: Vec<_> = survey.stations.iter().map(|st| st.pose.translation()).collect();
    let deduped = dedupe::run(thinned, &origins, &survey.ground_truth, &resolved.dedupe, progress, &mut s.0)?;
    finish(s, &mut stages);

    let mut s = stage(3);
    let fused = merge::run(vec![deduped.fused], &mut s.0)?;
    finish(s, &mut stages);

    let mut s = stage(4);
    let upsampled = upsample::run(survey, &resolved.upsample, progress, &mut s.0)?;
    finish(s, &mut stages);

    let mut s = stage(5);
    s.0.points_in = fused.len();
    s.0.points_out = fused.len();
    let ground_truth = eval::accuracy(&fused.positions, &survey.stations, &survey.ground_truth);
    finish(s, &mut stages);

    let metrics = Metrics {
        input,
        stages,
        total_seconds: started.elapsed().as_secs_f64(),
        ground_truth,
        config: resolved,
        warnings: upsampled.warnings,
    };
    Ok(Output { fused, removed: deduped.removed, dense: upsampled.dense, metrics })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NoProgress;
    use scanforge_geom::{GroundTruth, Mesh, Pose, Station};

    fn plane_station(id: &str, pose: Pose, offset: f64) -> Station {
        // A 1 m × 1 m patch of the plane z = 0 in world coordinates, sampled every 5 mm,
        // expressed in the sensor frame of `pose`.
        let inv = pose.inverse();
        let positions = (0..200 * 200)
            .map(|i| inv.apply(&[(i % 200) as f64 * 0.005 + offset, (i / 200) as f64 * 0.005, 0.0]))
            .collect();
        Station {
            id: id.into(),
            cloud: PointCloud::from_positions(positions),
            pose,
            images: vec![],
            metadata: Default::default(),
        }
    }

    #[test]
    fn posed_stations_land_on_the_reference_surface() {
        let a =
            plane_station("a", Pose::from_translation_wxyz([1.0, 2.0, 3.0], [0.9, 0.1, 0.3, 0.3]).expect("unit"), 0.0);
        let b = plane_station("b", Pose::identity(), 0.5);
        let mesh = Mesh {
            vertices: vec![[-1.0, -1.0, 0.0], [3.0, -1.0, 0.0], [3.0, 3.0, 0.0], [-1.0, 3.0, 0.0]],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            colors: None,
        };
        let survey = Survey {
            name: None,
            stations: vec![a, b],
            ground_truth: GroundTruth { mesh: Some(mesh), ..Default::default() },
        };
        let config = PipelineConfig {
            thin: thin::Params { voxel_size_m: Some(0.01), ..Default::default() },
            dedupe: dedupe::Params { enabled: false, ..Default::default() },
            ..Default::default()
        };
        let out = run(&survey, &config, &NoProgress).expect("runs");
        let accuracy = out.metrics.ground_truth.as_ref().expect("has ground truth");
        assert!(accuracy.p95_distance_m < 1e-9, "{accuracy:?}");
        // Two 1 m² patches overlapping by half, thinned to 1 cm voxels per station: ~2 × 100².
        assert!((out.fused.len() as f64 - 20_000.0).abs() < 600.0, "{}", out.fused.len());
        // With the overlap redundancy eliminated, the half-metre overlap is there once: ~1.5 × 100².
        let deduped =
            run(&survey, &PipelineConfig { dedupe: dedupe::Params::default(), ..config }, &NoProgress).expect("runs");
        assert!((deduped.fused.len() as f64 - 15_000.0).abs() < 600.0, "{}", deduped.fused.len());
        assert_eq!(deduped.fused.len() + deduped.removed.len() - count_barycentres(&deduped), out.fused.len());
        let accuracy = deduped.metrics.ground_truth.as_ref().expect("has ground truth");
        assert!(accuracy.p95_distance_m < 1e-9, "barycentres of a plane stay on it: {accuracy:?}");
        assert_eq!(out.metrics.stages.iter().map(|s| s.name).collect::<Vec<_>>(), STAGES);
    }

    fn count_barycentres(out: &Output) -> usize {
        let dedupe = out.metrics.stages.iter().find(|s| s.name == dedupe::NAME).expect("dedupe ran");
        dedupe.extra["barycentres"].as_u64().expect("counted") as usize
    }

    #[test]
    fn a_cancel_stops_the_run() {
        struct Cancelled;
        impl Progress for Cancelled {
            fn stage(&self, _: &'static str, _: usize, _: usize) {}
            fn fraction(&self, _: f64) {}
            fn cancelled(&self) -> bool {
                true
            }
        }
        let survey = Survey { stations: vec![plane_station("a", Pose::identity(), 0.0)], ..Default::default() };
        let err = run(&survey, &PipelineConfig::default(), &Cancelled).expect_err("must be refused");
        assert!(matches!(err, PipelineError::Cancelled { .. }), "{err}");
    }
}
