use crate::PipelineConfig;
use crate::eval::Accuracy;
use serde::Serialize;
use serde_json::{Map, Value};

/// The job's metrics document, written as `metrics.json`.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Metrics {
    pub input: InputSummary,
    pub stages: Vec<StageReport>,
    pub total_seconds: f64,
    /// Present when the archive carries ground truth.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ground_truth: Option<Accuracy>,
    /// The configuration with every derived default resolved, so the run can be reproduced.
    pub config: PipelineConfig,
    /// Partial failures and things the user should know (points dropped, stages skipped).
    pub warnings: Vec<String>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct InputSummary {
    pub stations: usize,
    pub points: usize,
}

/// What one stage did.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct StageReport {
    pub name: &'static str,
    pub seconds: f64,
    pub points_in: usize,
    pub points_out: usize,
    /// Stage-specific figures (voxel size, removal rate, ICP fitness, …).
    #[serde(flatten)]
    pub extra: Map<String, Value>,
}

impl StageReport {
    pub fn new(name: &'static str) -> Self {
        StageReport { name, seconds: 0.0, points_in: 0, points_out: 0, extra: Map::new() }
    }

    pub fn set(&mut self, key: &str, value: impl Into<Value>) {
        self.extra.insert(key.to_string(), value.into());
    }
}
