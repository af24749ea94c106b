//! One job from input file to artifacts: load the archive, run the pipeline, write `fused.ply`,
//! `fused.laz`, `removed.ply`, `dense.ply` and `dense.laz` (when those stages produced points) and `metrics.json`. Blocking; the pool runs it on a blocking thread, the CLI directly.

use scanforge_formats::{FormatError, Limits, LoadMode, load_survey, ply};
use scanforge_pipeline::{Metrics, PipelineConfig, PipelineError, Progress, StageReport};
use std::io::Write;
use std::path::Path;
use std::time::Instant;

pub const LOAD: &str = "load";
pub const WRITE: &str = "write";

/// Every stage a job reports, in order: loading, the pipeline's, writing.
pub fn stage_names() -> Vec<&'static str> {
    let mut names = vec![LOAD];
    names.extend_from_slice(scanforge_pipeline::STAGES);
    names.push(WRITE);
    names
}

#[derive(Debug, thiserror::Error)]
pub enum JobError {
    #[error("invalid configuration: {0}")]
    Config(String),
    #[error("{0}")]
    Input(#[from] FormatError),
    #[error("{0}")]
    Pipeline(PipelineError),
    #[error("cancelled")]
    Cancelled,
    #[error("writing {context}: {source}")]
    Output { context: String, source: std::io::Error },
}

impl JobError {
    /// Whether another attempt could succeed (the data will not change; the machine might).
    pub fn retryable(&self) -> bool {
        matches!(self, JobError::Output { .. } | JobError::Input(FormatError::Io { .. }))
    }
}

impl From<PipelineError> for JobError {
    fn from(e: PipelineError) -> Self {
        match e {
            PipelineError::Cancelled { .. } => JobError::Cancelled,
            other => JobError::Pipeline(other),
        }
    }
}

/// Runs the pipeline on the archive at `input`, writing the artifacts into `out_dir`.
pub fn run_archive(
    input: &Path,
    config: &serde_json::Value,
    out_dir: &Path,
    limits: &Limits,
    progress: &dyn Progress,
) -> Result<Metrics, JobError> {
    let config: PipelineConfig = serde_json::from_value(config.clone()).map_err(|e| JobError::Config(e.to_string()))?;
    config.validate().map_err(|e| JobError::Config(e.to_string()))?;
    let total = stage_names().len();

    progress.stage(LOAD, 0, total);
    let started = Instant::now();
    let (survey, report) = load_survey(input, limits, LoadMode::WithImages)?;
    if progress.cancelled() {
        return Err(JobError::Cancelled);
    }
    let mut load = StageReport::new(LOAD);
    load.seconds = started.elapsed().as_secs_f64();
    load.points_in = report.declared_points.iter().map(|(_, n)| *n as usize).sum();
    load.points_out = survey.point_count();

    let mut output = scanforge_pipeline::run(&survey, &config, progress)?;

    progress.stage(WRITE, total - 1, total);
    let started = Instant::now();
    write_file(out_dir, "fused.ply", |w| ply::write_cloud(&output.fused, w))?;
    write_laz(out_dir, "fused.laz", &output.fused)?;
    if !output.removed.is_empty() {
        write_file(out_dir, "removed.ply", |w| ply::write_cloud(&output.removed, w))?;
    }
    if !output.dense.is_empty() {
        write_file(out_dir, "dense.ply", |w| ply::write_cloud(&output.dense, w))?;
        write_laz(out_dir, "dense.laz", &output.dense)?;
    }
    let metrics = &mut output.metrics;
    metrics.stages.insert(0, load);
    for (station, n) in &report.dropped_non_finite {
        metrics.warnings.push(format!("station {station}: dropped {n} points with NaN or infinite coordinates"));
    }
    let mut write = StageReport::new(WRITE);
    write.points_in = output.fused.len();
    write.points_out = output.fused.len();
    write.seconds = started.elapsed().as_secs_f64();
    metrics.stages.push(write);
    metrics.total_seconds += metrics.stages[0].seconds + metrics.stages[metrics.stages.len() - 1].seconds;
    let json = serde_json::to_vec_pretty(&metrics)
        .map_err(|e| JobError::Output { context: "metrics.json".into(), source: e.into() })?;
    write_file(out_dir, "metrics.json", |w| w.write_all(&json))?;
    Ok(output.metrics)
}

/// Writes `name` in `dir` through a temporary file, fsynced, then renamed: a crash leaves the old
/// file or the new one, never half of one.
pub fn write_file(
    dir: &Path,
    name: &str,
    write: impl FnOnce(&mut std::io::BufWriter<std::fs::File>) -> std::io::Result<()>,
) -> Result<(), JobError> {
    let err = |source| JobError::Output { context: name.to_string(), source };
    let tmp = dir.join(format!(".{name}.tmp"));
    let file = std::fs::File::create(&tmp).map_err(err)?;
    let mut w = std::io::BufWriter::new(file);
    write(&mut w).map_err(err)?;
    let file = w.into_inner().map_err(|e| err(e.into_error()))?;
    file.sync_all().map_err(err)?;
    std::fs::rename(&tmp, dir.join(name)).map_err(err)
}

/// LAZ through a temporary file, fsynced and renamed, like `write_file` (the LAS writer owns
/// its output, so it cannot share `write_file`'s buffered writer).
fn write_laz(dir: &Path, name: &str, cloud: &scanforge_geom::PointCloud) -> Result<(), JobError> {
    let err = |source| JobError::Output { context: name.to_string(), source };
    let tmp = dir.join(format!(".{name}.tmp"));
    let file = std::fs::File::create(&tmp).map_err(err)?;
    scanforge_formats::writers::write_las(cloud, file.try_clone().map_err(err)?, true).map_err(err)?;
    file.sync_all().map_err(err)?;
    std::fs::rename(&tmp, dir.join(name)).map_err(err)
}
