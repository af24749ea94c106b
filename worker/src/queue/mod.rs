//! The job queue contract (`shared/design/service.md`): durable, at-least-once, leased. The
//! trait is what the server and the workers see; `SqliteQueue` is the embedded backend, and a
//! PostgreSQL one (`FOR UPDATE SKIP LOCKED`) can implement the same trait.

mod sqlite;

pub use sqlite::SqliteQueue;

use async_trait::async_trait;
use serde::{Deserialize, Serialize};
use std::time::Duration;

/// Where a job is in its life.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "lowercase")]
pub enum JobState {
    Queued,
    Running,
    /// Between attempts: an attempt failed or its worker died, and the job will run again.
    Retrying,
    Succeeded,
    Failed,
    Cancelled,
}

impl JobState {
    pub fn as_str(self) -> &'static str {
        match self {
            JobState::Queued => "queued",
            JobState::Running => "running",
            JobState::Retrying => "retrying",
            JobState::Succeeded => "succeeded",
            JobState::Failed => "failed",
            JobState::Cancelled => "cancelled",
        }
    }

    pub fn parse(text: &str) -> Option<Self> {
        Some(match text {
            "queued" => JobState::Queued,
            "running" => JobState::Running,
            "retrying" => JobState::Retrying,
            "succeeded" => JobState::Succeeded,
            "failed" => JobState::Failed,
            "cancelled" => JobState::Cancelled,
            _ => return None,
        })
    }

    pub fn is_terminal(self) -> bool {
        matches!(self, JobState::Succeeded | JobState::Failed | JobState::Cancelled)
    }
}

/// One stage's progress within a job.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
pub struct StageProgress {
    pub name: String,
    /// `pending`, `running` or `done`.
    pub state: String,
    pub seconds: f64,
    pub progress: f64,
}

/// A job as stored.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct Job {
    pub id: String,
    #[serde(skip)]
    pub tenant: String,
    pub state: JobState,
    /// Attempts started so far (1 while the first runs).
    pub attempt: u32,
    pub max_attempts: u32,
    /// The stage running now, or the last one reached.
    pub stage: Option<String>,
    /// Overall progress, 0–1.
    pub progress: f64,
    pub stages: Vec<StageProgress>,
    /// Why the job failed, readable by a person.
    pub error: Option<String>,
    /// The pipeline configuration as submitted (resolved values are in the metrics).
    #[schema(value_type = Object)]
    pub config: serde_json::Value,
    /// The uploaded file's name, when the client gave one.
    pub input_name: Option<String>,
    pub input_bytes: u64,
    /// Where the job's end is announced, if anywhere.
    pub webhook_url: Option<String>,
    /// RFC 3339.
    pub created_at: String,
    pub started_at: Option<String>,
    pub finished_at: Option<String>,
    #[serde(skip)]
    pub cancel_requested: bool,
}

/// What a client submits.
#[derive(Debug, Clone, PartialEq)]
pub struct NewJob {
    pub id: String,
    pub tenant: String,
    pub config: serde_json::Value,
    pub input_name: Option<String>,
    pub input_bytes: u64,
    pub max_attempts: u32,
    pub idempotency_key: Option<String>,
    pub webhook_url: Option<String>,
}

/// A claimed job and the token that fences its completion.
#[derive(Debug, Clone, PartialEq)]
pub struct Lease {
    pub job: Job,
    pub token: String,
    pub owner: String,
}

/// What a heartbeat carries besides extending the lease.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ProgressUpdate {
    pub stage: Option<String>,
    pub progress: f64,
    pub stages: Vec<StageProgress>,
}

#[derive(Debug, Clone, Default, PartialEq)]
pub struct ListFilter {
    pub tenant: Option<String>,
    pub state: Option<JobState>,
    pub limit: u32,
    /// Only jobs older than this id (the cursor of the previous page).
    pub before: Option<String>,
}

#[derive(Debug, thiserror::Error)]
pub enum QueueError {
    /// The lease expired or was taken over; the caller's result must be discarded.
    #[error("the lease on job {0} was lost")]
    LeaseLost(String),
    #[error("no job {0}")]
    NotFound(String),
    /// The job is in a state that does not allow the operation.
    #[error("job {id} is {state}; {action} needs {needs}")]
    Conflict { id: String, state: &'static str, action: &'static str, needs: &'static str },
    /// Another job already has this idempotency key.
    #[error("idempotency key already used")]
    Duplicate,
    #[error("queue storage: {0}")]
    Storage(#[from] sqlx::Error),
    #[error("queue data: {0}")]
    Data(String),
}

#[async_trait]
pub trait JobQueue: Send + Sync {
    async fn enqueue(&self, job: NewJob) -> Result<Job, QueueError>;
    async fn get(&self, id: &str) -> Result<Option<Job>, QueueError>;
    /// Newest first.
    async fn list(&self, filter: &ListFilter) -> Result<Vec<Job>, QueueError>;
    /// Atomically takes the next runnable job, or `None`.
    async fn claim(&self, owner: &str, lease: Duration) -> Result<Option<Lease>, QueueError>;
    /// Extends the lease and records progress; returns whether a cancel was requested.
    async fn heartbeat(&self, lease: &Lease, update: &ProgressUpdate, extend: Duration) -> Result<bool, QueueError>;
    async fn succeed(&self, lease: &Lease, update: &ProgressUpdate) -> Result<(), QueueError>;
    /// Ends the attempt with an error: `retryable` errors go back to `retrying` while attempts
    /// remain, others fail the job at once.
    async fn fail(&self, lease: &Lease, error: &str, retryable: bool) -> Result<(), QueueError>;
    /// The job stopped because it was asked to.
    async fn cancelled(&self, lease: &Lease) -> Result<(), QueueError>;
    /// Gives the job back without spending the attempt (graceful shutdown).
    async fn release(&self, lease: &Lease) -> Result<(), QueueError>;
    /// Running jobs whose lease expired go back to `retrying`, or to `failed` after their last
    /// attempt. Returns the jobs it changed (those now `failed` have ended and are announced).
    async fn rescue_expired(&self) -> Result<Vec<Job>, QueueError>;

    /// Cancels a queued job at once; marks a running one so its worker stops it.
    async fn request_cancel(&self, id: &str) -> Result<Job, QueueError>;
    /// Puts a failed or cancelled job back in the queue with a fresh set of attempts.
    async fn retry(&self, id: &str) -> Result<Job, QueueError>;
    /// Removes a job that is not running.
    async fn delete(&self, id: &str) -> Result<(), QueueError>;
    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<Job>, QueueError>;
    /// Jobs per state, for `/metrics`.
    async fn counts(&self) -> Result<Vec<(JobState, u64)>, QueueError>;
    /// Per stage: total seconds and count over succeeded jobs, for `/metrics`.
    async fn stage_seconds(&self) -> Result<Vec<(String, f64, u64)>, QueueError>;
    /// Terminal jobs that finished before `before_ms`, for retention.
    async fn finished_before(&self, before_ms: i64) -> Result<Vec<String>, QueueError>;
    /// Whether the storage answers.
    async fn ping(&self) -> Result<(), QueueError>;
    async fn record_delivery(&self, delivery: &WebhookDelivery) -> Result<(), QueueError>;
    async fn deliveries(&self, job: &str) -> Result<Vec<WebhookDelivery>, QueueError>;
}

/// One attempt to announce a job's end to its webhook.
#[derive(Debug, Clone, PartialEq, Serialize, utoipa::ToSchema)]
pub struct WebhookDelivery {
    pub job_id: String,
    pub url: String,
    /// The state announced.
    pub event: String,
    pub attempt: u32,
    /// The receiver's HTTP status, when it answered.
    pub status: Option<u16>,
    pub error: Option<String>,
    pub delivered: bool,
    /// RFC 3339.
    pub at: String,
}
