//! The worker loop: claim a job, run it on a blocking thread while a heartbeat keeps the lease
//! and stores progress, then complete, fail, cancel or release it. CPU work never runs on the
//! async runtime's threads.

use crate::progress::JobProgress;
use crate::queue::{JobQueue, Lease, QueueError};
use crate::runner::{self, JobError};
use crate::store::ArtifactStore;
use scanforge_formats::Limits;
use std::sync::Arc;
use std::time::Duration;
use tokio::sync::{Notify, watch};

#[derive(Debug, Clone)]
pub struct WorkerConfig {
    pub workers: usize,
    pub lease: Duration,
    pub heartbeat: Duration,
    /// How often an idle worker looks for work when nobody wakes it.
    pub idle_poll: Duration,
    pub limits: Limits,
    /// Prefix of each worker's lease owner name (host and process).
    pub owner: String,
}

impl Default for WorkerConfig {
    fn default() -> Self {
        WorkerConfig {
            workers: 1,
            lease: Duration::from_secs(30),
            heartbeat: Duration::from_millis(500),
            idle_poll: Duration::from_secs(1),
            limits: Limits::default(),
            owner: format!("pid{}", std::process::id()),
        }
    }
}

/// What the workers share.
pub struct Workers {
    pub queue: Arc<dyn JobQueue>,
    pub store: Arc<dyn ArtifactStore>,
    pub config: WorkerConfig,
    /// Notified when a job is enqueued, so idle workers start at once.
    pub wake: Arc<Notify>,
}

impl Workers {
    /// Runs `config.workers` workers and a rescuer until `shutdown` turns true; running jobs are
    /// then cancelled and released for a later attempt.
    pub async fn run(self: Arc<Self>, shutdown: watch::Receiver<bool>) {
        let mut set = tokio::task::JoinSet::new();
        for n in 0..self.config.workers {
            let me = self.clone();
            let shutdown = shutdown.clone();
            set.spawn(async move { me.worker_loop(n, shutdown).await });
        }
        if self.config.workers > 0 {
            let me = self.clone();
            let mut shutdown = shutdown.clone();
            set.spawn(async move {
                loop {
                    if let Err(e) = me.queue.rescue_expired().await {
                        tracing::warn!(error = %e, "rescuing expired leases failed");
                    }
                    tokio::select! {
                        _ = tokio::time::sleep(me.config.lease / 3) => {}
                        _ = shutdown.changed() => break,
                    }
                }
            });
        }
        set.join_all().await;
    }

    async fn worker_loop(&self, n: usize, mut shutdown: watch::Receiver<bool>) {
        let owner = format!("{}-w{n}", self.config.owner);
        while !*shutdown.borrow() {
            match self.queue.claim(&owner, self.config.lease).await {
                Ok(Some(lease)) => self.process(lease, shutdown.clone()).await,
                Ok(None) => {
                    tokio::select! {
                        _ = self.wake.notified() => {}
                        _ = tokio::time::sleep(self.config.idle_poll) => {}
                        _ = shutdown.changed() => {}
                    }
                }
                Err(e) => {
                    tracing::error!(error = %e, "claiming a job failed");
                    tokio::time::sleep(self.config.idle_poll).await;
                }
            }
        }
    }

    async fn process(&self, lease: Lease, mut shutdown: watch::Receiver<bool>) {
        let id = lease.job.id.clone();
        tracing::info!(job = %id, attempt = lease.job.attempt, "job started");
        let progress = Arc::new(JobProgress::new(&runner::stage_names()));
        let (input, staging) =
            match (self.store.input_path(&id).await, self.store.staging_dir(&id, lease.job.attempt).await) {
                (Ok(i), Ok(s)) => (i, s),
                (Err(e), _) | (_, Err(e)) => {
                    self.end(&lease, self.queue.fail(&lease, &format!("preparing the job: {e}"), true).await);
                    return;
                }
            };
        let task = {
            let (progress, staging, config, limits) =
                (progress.clone(), staging.clone(), lease.job.config.clone(), self.config.limits);
            tokio::task::spawn_blocking(move || runner::run_archive(&input, &config, &staging, &limits, &*progress))
        };
        tokio::pin!(task);
        let mut beat = tokio::time::interval(self.config.heartbeat);
        let mut shutting_down = false;
        let mut lease_lost = false;
        let result = loop {
            tokio::select! {
                result = &mut task => break result,
                _ = beat.tick() => match self.queue.heartbeat(&lease, &progress.update(), self.config.lease).await {
                    Ok(true) => progress.cancel(),
                    Ok(false) => {}
                    Err(QueueError::LeaseLost(_)) => { lease_lost = true; progress.cancel(); }
                    Err(e) => tracing::warn!(job = %id, error = %e, "heartbeat failed"),
                },
                changed = shutdown.changed(), if !shutting_down => {
                    if changed.is_err() || *shutdown.borrow() {
                        shutting_down = true;
                        progress.cancel();
                    }
                }
            }
        };
        progress.finish();
        if lease_lost {
            tracing::warn!(job = %id, "lease lost; result discarded");
            return;
        }
        let outcome = match result {
            Ok(Ok(_metrics)) => match self.store.commit_artifacts(&id, &staging).await {
                Ok(()) => self.queue.succeed(&lease, &progress.update()).await,
                Err(e) => self.queue.fail(&lease, &format!("storing the artifacts: {e}"), true).await,
            },
            Ok(Err(JobError::Cancelled)) if shutting_down => self.queue.release(&lease).await,
            Ok(Err(JobError::Cancelled)) => self.queue.cancelled(&lease).await,
            Ok(Err(e)) => {
                tracing::info!(job = %id, error = %e, "job failed");
                self.queue.fail(&lease, &e.to_string(), e.retryable()).await
            }
            Err(join) => {
                let what = if join.is_panic() {
                    panic_message(join.into_panic())
                } else {
                    "the job's thread was cancelled".into()
                };
                tracing::error!(job = %id, error = %what, "a stage panicked");
                self.queue.fail(&lease, &format!("internal error in a stage: {what}"), true).await
            }
        };
        self.end(&lease, outcome);
    }

    fn end(&self, lease: &Lease, outcome: Result<(), QueueError>) {
        match outcome {
            Ok(()) => tracing::info!(job = %lease.job.id, "job ended"),
            Err(e) => {
                tracing::warn!(job = %lease.job.id, error = %e, "recording the job's end failed")
            }
        }
    }
}

fn panic_message(payload: Box<dyn std::any::Any + Send>) -> String {
    payload
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| payload.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "panic".into())
}
