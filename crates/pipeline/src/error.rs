/// Why the pipeline stopped without a result.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    /// A parameter is out of range; the message names the field and the valid range.
    #[error("invalid configuration: {0}")]
    InvalidConfig(String),
    /// The input has nothing to work on.
    #[error("{0}")]
    EmptyInput(String),
    /// The job was cancelled while a stage ran.
    #[error("cancelled during stage {stage}")]
    Cancelled { stage: &'static str },
}
