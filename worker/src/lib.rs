//! Runs jobs: the durable queue, the artifact store, and the loop that claims a job, runs the
//! pipeline on it and stores what it made. `server/` is HTTP on top of this; `scanforge run`
//! calls `runner::run_archive` directly.

pub mod clock;
pub mod db;
pub mod pool;
pub mod progress;
pub mod queue;
pub mod runner;
pub mod store;
pub mod tokens;
pub mod uploads;
pub mod webhook;

pub use clock::{Clock, ManualClock, SystemClock};
pub use queue::{
    Job, JobQueue, JobState, Lease, ListFilter, NewJob, QueueError, SqliteQueue, StageProgress, WebhookDelivery,
};
pub use store::{ArtifactInfo, ArtifactStore, LocalStore, StoreError};
