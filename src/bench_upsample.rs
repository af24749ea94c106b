//! `scanforge bench upsample ARCHIVE`: the upsampling stage (Wang et al.) on an archive's images,
//! timed per method (median of `--repeat` runs); with held-out points (an archive from
//! `scanforge kitti --keep-every K`), also the Table 1 columns. `scripts/bench-upsample.py` runs
//! the classical peers (scipy's nearest and Delaunay-linear) on the same rings.

use anyhow::Result;
use scanforge_pipeline::stages::upsample::{self, Method};
use scanforge_pipeline::{NoProgress, StageReport};
use std::path::Path;
use std::time::Instant;

pub fn bench_upsample(archive: &Path, repeat: usize, params: Option<&str>) -> Result<()> {
    let limits = scanforge_formats::Limits::default();
    let (survey, _) = scanforge_formats::load_survey(archive, &limits, scanforge_formats::LoadMode::WithImages)
        .map_err(|e| anyhow::anyhow!("{}: {e}", archive.display()))?;
    let base: upsample::Params = match params {
        Some(json) => serde_json::from_str(json).map_err(|e| anyhow::anyhow!("--params: {e}"))?,
        None => upsample::Params::default(),
    };
    base.validate()?;
    let median = |mut s: Vec<f64>| {
        s.sort_by(f64::total_cmp);
        s[s.len() / 2]
    };
    let mut rows = Vec::new();
    for method in Method::ALL {
        let params = upsample::Params { method, compare: false, ..base.clone() };
        let mut seconds = Vec::new();
        let mut report = StageReport::new(upsample::NAME);
        for _ in 0..repeat.max(1) {
            report = StageReport::new(upsample::NAME);
            let started = Instant::now();
            upsample::run(&survey, &params, &NoProgress, &mut report)?;
            seconds.push(started.elapsed().as_secs_f64());
        }
        rows.push(serde_json::json!({
            "method": method.name(),
            "median_s": median(seconds),
            "dense_points": report.points_out,
            "images": report.extra.get("images"),
        }));
    }
    // One scored run with the comparison on, for the Table 1 columns.
    let mut report = StageReport::new(upsample::NAME);
    upsample::run(&survey, &upsample::Params { compare: true, ..base }, &NoProgress, &mut report)?;
    let out = serde_json::json!({
        "archive": archive.file_name().map(|n| n.to_string_lossy()),
        "input_points": survey.point_count(),
        "timings": rows,
        "held_out": report.extra.get("held_out"),
        "held_out_to_dense": report.extra.get("held_out_to_dense"),
        "against_surface": report.extra.get("against_surface"),
        "confidence": report.extra.get("confidence"),
    });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(())
}
