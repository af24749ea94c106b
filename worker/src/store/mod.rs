//! Where job inputs and artifacts live. The trait is what the server and workers see; the local
//! directory is the embedded backend, and an object store can implement the same trait (it
//! would download inputs to a local cache in `input_path` and upload in `commit_artifacts`).

mod local;

pub use local::LocalStore;

use async_trait::async_trait;
use std::path::{Path, PathBuf};

/// One downloadable output of a job.
#[derive(Debug, Clone, PartialEq, serde::Serialize, utoipa::ToSchema)]
pub struct ArtifactInfo {
    pub name: String,
    pub bytes: u64,
}

#[derive(Debug, thiserror::Error)]
pub enum StoreError {
    #[error("invalid name {0:?}")]
    InvalidName(String),
    #[error("{context}: {source}")]
    Io { context: String, source: std::io::Error },
}

impl StoreError {
    pub fn io(context: impl Into<String>, source: std::io::Error) -> Self {
        StoreError::Io { context: context.into(), source }
    }
}

#[async_trait]
pub trait ArtifactStore: Send + Sync {
    /// A fresh local path where an upload in progress may be streamed (on the same file system
    /// as the store, so accepting it is a rename).
    fn incoming_path(&self) -> Result<PathBuf, StoreError>;
    /// Makes the streamed file at `from` the job's input.
    async fn put_input(&self, job: &str, from: &Path) -> Result<(), StoreError>;
    /// A local path the job's input can be read from.
    async fn input_path(&self, job: &str) -> Result<PathBuf, StoreError>;
    /// A fresh empty local directory for one attempt to write its artifacts into.
    async fn staging_dir(&self, job: &str, attempt: u32) -> Result<PathBuf, StoreError>;
    /// Replaces the job's artifacts with the staged ones in one step: readers see the old set or
    /// the new one, never a mixture.
    async fn commit_artifacts(&self, job: &str, staged: &Path) -> Result<(), StoreError>;
    async fn list(&self, job: &str) -> Result<Vec<ArtifactInfo>, StoreError>;
    /// The local path of an artifact, when it exists.
    async fn artifact_path(&self, job: &str, name: &str) -> Result<Option<PathBuf>, StoreError>;
    /// Removes uploads that were never accepted (left by a crash or an aborted request).
    async fn purge_incoming(&self) -> Result<u64, StoreError>;
    /// Removes a job's input and artifacts.
    async fn delete_job(&self, job: &str) -> Result<(), StoreError>;
    /// The local file a resumable upload is assembled in (kept across restarts until it is
    /// committed or expires).
    fn upload_path(&self, upload: &str) -> Result<PathBuf, StoreError>;
}

/// Job ids and artifact names become path components only after this check, so nothing a client
/// sends can name a path outside the store.
pub fn check_name(name: &str) -> Result<&str, StoreError> {
    let ok = !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && name.bytes().all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_' || b == b'.');
    if ok { Ok(name) } else { Err(StoreError::InvalidName(name.to_string())) }
}
