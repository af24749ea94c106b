//! `scanforge bench dedupe ARCHIVE`: the overlap redundancy elimination (Li et al. §4) on a real
//! survey, after the same world transform and thinning the pipeline does, against plain voxel
//! averaging of the same merged cloud (what Open3D's `voxel_down_sample` does; see
//! `scripts/bench-dedupe.py`, which times that on the PLY written by `--merged-out`).

use anyhow::{Context, Result};
use scanforge_geom::GroundTruth;
use scanforge_pipeline::stages::{dedupe, merge, thin, to_world};
use scanforge_pipeline::{NoProgress, StageReport};
use std::path::Path;
use std::time::Instant;

pub fn bench_dedupe(archive: &Path, repeat: usize, merged_out: Option<&Path>) -> Result<()> {
    let limits = scanforge_formats::Limits::default();
    let (survey, _) = scanforge_formats::load_survey(archive, &limits, scanforge_formats::LoadMode::Full)
        .map_err(|e| anyhow::anyhow!("{}: {e}", archive.display()))?;
    let mut report = StageReport::new("bench");
    let world = to_world::run(&survey.stations, &NoProgress, &mut report)?;
    // The same derived parameters as a job's, without the comparison (it is not what is timed).
    let resolved = scanforge_pipeline::PipelineConfig::default().resolved(&world);
    let thinned = thin::run(world, &resolved.thin, &NoProgress, &mut report)?;
    let params = dedupe::Params { compare: false, ..resolved.dedupe };
    let r = params.radius_m.context("dedupe.radius_m was not resolved")?;
    let origins: Vec<_> = survey.stations.iter().map(|s| s.pose.translation()).collect();
    let merged = merge::run(thinned.clone(), &mut report)?;
    if let Some(path) = merged_out {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        scanforge_formats::ply::write_cloud(&merged, &mut w)?;
    }
    let median = |mut s: Vec<f64>| {
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    let (mut dedupe_s, mut voxel_s, mut kept, mut averaged) = (Vec::new(), Vec::new(), 0, 0);
    for _ in 0..repeat.max(1) {
        let input = thinned.clone();
        let started = Instant::now();
        let out = dedupe::run(input, &origins, &GroundTruth::default(), &params, &NoProgress, &mut report)?;
        dedupe_s.push(started.elapsed().as_secs_f64());
        kept = out.fused.len();
        let started = Instant::now();
        averaged = thin::voxel_centroids(&merged, r, &NoProgress).map_or(0, |c| c.len());
        voxel_s.push(started.elapsed().as_secs_f64());
    }
    println!(
        "{{\"archive\": {:?}, \"points\": {}, \"radius_m\": {r}, \"dedupe_kept\": {kept}, \"dedupe_median_s\": {:.6}, \"voxel_kept\": {averaged}, \"voxel_median_s\": {:.6}}}",
        archive.file_name().map(|n| n.to_string_lossy()).unwrap_or_default(),
        merged.len(),
        median(dedupe_s),
        median(voxel_s)
    );
    Ok(())
}
