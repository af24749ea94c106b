//! The reconstruction pipeline: surveys in memory in, fused clouds and metrics out. No I/O, no
//! async; the worker and the CLI read and write files through `scanforge_formats`.
//!
//! `pipeline::run` reads like §2 of Li et al. (see `shared/design/papers.md` A1): a list of stage
//! calls. v0 has the first path only: transform to world, voxel thinning, merge, and the accuracy
//! against ground truth; denoise, registration, dedupe, meshing and upsampling drop in as stages.

mod config;
mod error;
pub mod eval;
mod metrics;
mod pipeline;
mod progress;
pub mod registry;
pub mod stages;

pub use config::PipelineConfig;
pub use error::PipelineError;
pub use metrics::{InputSummary, Metrics, StageReport};
pub use pipeline::{Output, STAGES, run};
pub use progress::{CancelFlag, NoProgress, Progress};
