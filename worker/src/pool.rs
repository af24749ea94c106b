//! The worker loop: claim a job, run it on a blocking thread while a heartbeat keeps the lease
//! and stores progress, then complete, fail, cancel or release it. CPU work never runs on the
//! async runtime's threads.

use crate::progress::JobProgress;
use crate::queue::{JobQueue, Lease, QueueError};
use crate::runner::{self, JobError};
use crate::store::ArtifactStore;
use crate::webhook::Notifier;
use scanforge_formats::Limits;
use scanforge_pipeline::{Metrics, Progress};
use std::path::Path;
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
    /// On shutdown, how long a running job may go on before it is cancelled and released.
    pub shutdown_grace: Duration,
    /// Threads of each job's rayon pool.
    pub threads_per_job: usize,
}

/// What runs one job: the real pipeline in production, something slow or failing in tests.
pub trait JobRunner: Send + Sync {
    fn run(
        &self,
        input: &Path,
        config: &serde_json::Value,
        out_dir: &Path,
        limits: &Limits,
        progress: &dyn Progress,
    ) -> Result<Metrics, JobError>;
}

/// `runner::run_archive` on a rayon pool of its own, so a job's threads are bounded.
pub struct PipelineRunner {
    pool: rayon::ThreadPool,
}

impl PipelineRunner {
    pub fn new(threads: usize) -> Result<Self, rayon::ThreadPoolBuildError> {
        Ok(PipelineRunner {
            pool: rayon::ThreadPoolBuilder::new().num_threads(threads).thread_name(|i| format!("job-{i}")).build()?,
        })
    }
}

impl JobRunner for PipelineRunner {
    fn run(
        &self,
        input: &Path,
        config: &serde_json::Value,
        out_dir: &Path,
        limits: &Limits,
        progress: &dyn Progress,
    ) -> Result<Metrics, JobError> {
        self.pool.install(|| runner::run_archive(input, config, out_dir, limits, progress))
    }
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
            shutdown_grace: Duration::from_secs(10),
            threads_per_job: std::thread::available_parallelism().map(|n| n.get()).unwrap_or(2),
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
    pub runner: Arc<dyn JobRunner>,
    /// Announces ended jobs; `None` sends no webhooks.
    pub notifier: Option<Arc<Notifier>>,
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
                    match me.queue.rescue_expired().await {
                        Ok(jobs) => {
                            for job in jobs.into_iter().filter(|j| j.state.is_terminal()) {
                                tracing::warn!(job = %job.id, "failed after its last attempt's worker stopped");
                                if let Some(notifier) = &me.notifier {
                                    notifier.job_ended(job);
                                }
                            }
                        }
                        Err(e) => tracing::warn!(error = %e, "rescuing expired leases failed"),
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
            let (progress, staging, config, limits, job_runner) =
                (progress.clone(), staging.clone(), lease.job.config.clone(), self.config.limits, self.runner.clone());
            tokio::task::spawn_blocking(move || job_runner.run(&input, &config, &staging, &limits, &*progress))
        };
        tokio::pin!(task);
        let mut beat = tokio::time::interval(self.config.heartbeat);
        let mut shutting_down = *shutdown.borrow();
        let far = || tokio::time::Instant::now() + Duration::from_secs(86_400 * 365);
        let grace = tokio::time::sleep_until(if shutting_down { tokio::time::Instant::now() } else { far() });
        tokio::pin!(grace);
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
                // Soft: stop claiming and let the job run on for the grace period …
                changed = shutdown.changed(), if !shutting_down => {
                    if changed.is_err() || *shutdown.borrow() {
                        shutting_down = true;
                        grace.as_mut().reset(tokio::time::Instant::now() + self.config.shutdown_grace);
                    }
                }
                // … hard: then cancel it; it is released for a later attempt.
                _ = &mut grace, if shutting_down => {
                    tracing::info!(job = %id, "grace period over: cancelling the running job");
                    progress.cancel();
                    grace.as_mut().reset(far());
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
            Ok(()) => {
                tracing::info!(job = %lease.job.id, "attempt ended");
                if let Some(notifier) = self.notifier.clone() {
                    let (queue, id) = (self.queue.clone(), lease.job.id.clone());
                    tokio::spawn(async move {
                        if let Ok(Some(job)) = queue.get(&id).await {
                            notifier.job_ended(job);
                        }
                    });
                }
            }
            Err(e) => tracing::warn!(job = %lease.job.id, error = %e, "recording the job's end failed"),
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::queue::{JobState, NewJob, SqliteQueue};
    use crate::store::LocalStore;
    use crate::{Job, SystemClock};
    use std::time::Instant;

    /// Runs until cancelled (checking inside its loop, as stages do), or panics, or sleeps.
    enum Fake {
        UntilCancelled,
        Panic,
        Sleep(Duration),
    }

    impl JobRunner for Fake {
        fn run(
            &self,
            _: &Path,
            _: &serde_json::Value,
            out: &Path,
            _: &Limits,
            progress: &dyn Progress,
        ) -> Result<Metrics, JobError> {
            progress.stage("thin", 1, 3);
            match self {
                Fake::Panic => panic!("voxel index overflow"),
                Fake::UntilCancelled => loop {
                    if progress.cancelled() {
                        return Err(JobError::Cancelled);
                    }
                    std::thread::sleep(Duration::from_millis(5));
                },
                Fake::Sleep(d) => {
                    std::thread::sleep(*d);
                    std::fs::write(out.join("fused.ply"), b"ply")
                        .map_err(|e| JobError::Output { context: "x".into(), source: e })?;
                    Err(JobError::Config("a fake cannot make metrics".into()))
                }
            }
        }
    }

    struct Harness {
        queue: Arc<SqliteQueue>,
        stop: watch::Sender<bool>,
        task: tokio::task::JoinHandle<()>,
        _dir: tempfile::TempDir,
    }

    async fn start(runner: Fake, grace: Duration) -> Harness {
        let dir = tempfile::tempdir().expect("tempdir");
        let pool = crate::db::open(&dir.path().join("jobs.db")).await.expect("db");
        let queue = Arc::new(SqliteQueue::new(pool, Arc::new(SystemClock)).with_retry_base(Duration::from_secs(60)));
        let store = Arc::new(LocalStore::open(dir.path()).expect("store"));
        let input = store.incoming_path().expect("path");
        std::fs::write(&input, b"archive").expect("input");
        store.put_input("job-1", &input).await.expect("put");
        queue
            .enqueue(NewJob {
                id: "job-1".into(),
                tenant: "t".into(),
                config: serde_json::json!({}),
                input_name: None,
                input_bytes: 7,
                max_attempts: 3,
                idempotency_key: None,
                webhook_url: None,
            })
            .await
            .expect("enqueue");
        let config =
            WorkerConfig { heartbeat: Duration::from_millis(50), shutdown_grace: grace, ..WorkerConfig::default() };
        let workers = Arc::new(Workers {
            queue: queue.clone(),
            store,
            config,
            wake: Arc::new(Notify::new()),
            runner: Arc::new(runner),
            notifier: None,
        });
        let (stop, rx) = watch::channel(false);
        let task = tokio::spawn(workers.run(rx));
        Harness { queue, stop, task, _dir: dir }
    }

    async fn wait_until(queue: &SqliteQueue, what: impl Fn(&Job) -> bool) -> Job {
        let deadline = Instant::now() + Duration::from_secs(10);
        loop {
            let job = queue.get("job-1").await.expect("get").expect("job");
            if what(&job) {
                return job;
            }
            assert!(Instant::now() < deadline, "job stuck as {:?}: {:?}", job.state, job.error);
            tokio::time::sleep(Duration::from_millis(10)).await;
        }
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_panicking_stage_is_a_failed_attempt_not_a_dead_worker() {
        let h = start(Fake::Panic, Duration::from_secs(1)).await;
        let job = wait_until(&h.queue, |j| j.state == JobState::Retrying).await;
        assert_eq!(job.attempt, 1);
        assert!(job.error.as_deref().unwrap_or("").contains("voxel index overflow"), "{:?}", job.error);
        let _ = h.stop.send(true);
        h.task.await.expect("workers stop");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn a_cancel_reaches_the_running_stage_within_a_second() {
        let h = start(Fake::UntilCancelled, Duration::from_secs(1)).await;
        wait_until(&h.queue, |j| j.state == JobState::Running && j.stage.as_deref() == Some("thin")).await;
        let asked = Instant::now();
        h.queue.request_cancel("job-1").await.expect("cancel");
        let job = wait_until(&h.queue, |j| j.state.is_terminal()).await;
        assert_eq!(job.state, JobState::Cancelled);
        assert!(asked.elapsed() < Duration::from_secs(1), "stopped after {:?}", asked.elapsed());
        let _ = h.stop.send(true);
        h.task.await.expect("workers stop");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn shutdown_lets_a_short_job_finish_within_the_grace_period() {
        let h = start(Fake::Sleep(Duration::from_millis(300)), Duration::from_secs(5)).await;
        wait_until(&h.queue, |j| j.state == JobState::Running).await;
        let _ = h.stop.send(true);
        h.task.await.expect("workers stop");
        // The fake ends with a (non-retryable) error: it ran to its end instead of being cut off.
        let job = h.queue.get("job-1").await.expect("get").expect("job");
        assert_eq!(job.state, JobState::Failed, "{job:?}");
    }

    #[tokio::test(flavor = "multi_thread", worker_threads = 2)]
    async fn shutdown_cancels_a_long_job_after_the_grace_period_and_leaves_it_retryable() {
        let h = start(Fake::UntilCancelled, Duration::from_millis(200)).await;
        wait_until(&h.queue, |j| j.state == JobState::Running).await;
        let stopped = Instant::now();
        let _ = h.stop.send(true);
        h.task.await.expect("workers stop");
        let waited = stopped.elapsed();
        assert!(waited >= Duration::from_millis(200) && waited < Duration::from_secs(2), "{waited:?}");
        let job = h.queue.get("job-1").await.expect("get").expect("job");
        assert_eq!((job.state, job.attempt), (JobState::Retrying, 0), "released without spending the attempt");
    }
}
