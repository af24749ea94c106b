use super::{
    Job, JobQueue, JobState, Lease, ListFilter, NewJob, ProgressUpdate, QueueError, StageProgress, WebhookDelivery,
};
use crate::clock::{Clock, rfc3339};
use async_trait::async_trait;
use sqlx::sqlite::{SqlitePool, SqliteRow};
use sqlx::{Row, Sqlite};
use std::sync::Arc;
use std::time::Duration;

/// The queue in the jobs table of an SQLite database. Every state change is one conditional
/// statement, so concurrent workers (threads or processes sharing the file) never double-claim,
/// and a completion from a worker that lost its lease changes nothing.
#[derive(Clone)]
pub struct SqliteQueue {
    pool: SqlitePool,
    clock: Arc<dyn Clock>,
    /// First retry delay; doubled per attempt.
    retry_base: Duration,
}

impl SqliteQueue {
    pub fn new(pool: SqlitePool, clock: Arc<dyn Clock>) -> Self {
        SqliteQueue { pool, clock, retry_base: Duration::from_secs(2) }
    }

    pub fn with_retry_base(mut self, base: Duration) -> Self {
        self.retry_base = base;
        self
    }

    pub fn pool(&self) -> &SqlitePool {
        &self.pool
    }

    fn backoff_ms(&self, attempt: u32) -> i64 {
        self.retry_base.as_millis() as i64 * (1i64 << attempt.saturating_sub(1).min(16))
    }

    async fn fenced<'q>(
        &self,
        query: sqlx::query::Query<'q, Sqlite, sqlx::sqlite::SqliteArguments<'q>>,
        lease: &Lease,
    ) -> Result<(), QueueError> {
        let done = query.execute(&self.pool).await?;
        if done.rows_affected() == 0 {
            return Err(QueueError::LeaseLost(lease.job.id.clone()));
        }
        Ok(())
    }
}

/// `UPDATE jobs SET <assignments>` that also drops the lease, applied only while the caller still
/// holds it. `assignments` uses parameters `?1..?n`; the job id and the lease token are `?n+1`
/// and `?n+2` (sqlx numbers a bare `?` on its own, so every parameter is numbered).
fn fenced_update(assignments: &str, n: usize) -> String {
    format!(
        "UPDATE jobs SET {assignments}, lease_owner = NULL, lease_token = NULL, lease_expires_at = NULL
         WHERE id = ?{} AND lease_token = ?{} AND state = 'running'",
        n + 1,
        n + 2
    )
}

const COLUMNS: &str = "id, tenant, state, attempt, max_attempts, stage, progress, stages, error, config, input_name, input_bytes, webhook_url, cancel_requested, created_at, started_at, finished_at";

fn job_from_row(row: &SqliteRow) -> Result<Job, QueueError> {
    let state: String = row.try_get("state")?;
    let stages: String = row.try_get("stages")?;
    let config: String = row.try_get("config")?;
    let ms =
        |name: &str| -> Result<Option<String>, QueueError> { Ok(row.try_get::<Option<i64>, _>(name)?.map(rfc3339)) };
    Ok(Job {
        id: row.try_get("id")?,
        tenant: row.try_get("tenant")?,
        state: JobState::parse(&state).ok_or_else(|| QueueError::Data(format!("unknown state {state:?}")))?,
        attempt: row.try_get::<i64, _>("attempt")? as u32,
        max_attempts: row.try_get::<i64, _>("max_attempts")? as u32,
        stage: row.try_get("stage")?,
        progress: row.try_get("progress")?,
        stages: serde_json::from_str::<Vec<StageProgress>>(&stages).map_err(|e| QueueError::Data(e.to_string()))?,
        error: row.try_get("error")?,
        config: serde_json::from_str(&config).map_err(|e| QueueError::Data(e.to_string()))?,
        input_name: row.try_get("input_name")?,
        input_bytes: row.try_get::<i64, _>("input_bytes")? as u64,
        webhook_url: row.try_get("webhook_url")?,
        cancel_requested: row.try_get::<i64, _>("cancel_requested")? != 0,
        created_at: rfc3339(row.try_get("created_at")?),
        started_at: ms("started_at")?,
        finished_at: ms("finished_at")?,
    })
}

fn stages_json(update: &ProgressUpdate) -> String {
    serde_json::to_string(&update.stages).unwrap_or_else(|_| "[]".into())
}

#[async_trait]
impl JobQueue for SqliteQueue {
    async fn enqueue(&self, job: NewJob) -> Result<Job, QueueError> {
        let now = self.clock.now_ms();
        let sql = format!(
            "INSERT INTO jobs (id, tenant, state, max_attempts, config, input_name, input_bytes, run_after, created_at,
                               idempotency_key, webhook_url)
             VALUES (?1, ?2, 'queued', ?3, ?4, ?5, ?6, ?7, ?8, ?9, ?10) RETURNING {COLUMNS}"
        );
        let row = sqlx::query(&sql)
            .bind(&job.id)
            .bind(&job.tenant)
            .bind(job.max_attempts.max(1) as i64)
            .bind(job.config.to_string())
            .bind(&job.input_name)
            .bind(job.input_bytes as i64)
            .bind(now)
            .bind(now)
            .bind(&job.idempotency_key)
            .bind(&job.webhook_url)
            .fetch_one(&self.pool)
            .await
            .map_err(|e| match &e {
                sqlx::Error::Database(d) if d.is_unique_violation() && job.idempotency_key.is_some() => {
                    QueueError::Duplicate
                }
                _ => QueueError::Storage(e),
            })?;
        job_from_row(&row)
    }

    async fn get(&self, id: &str) -> Result<Option<Job>, QueueError> {
        let sql = format!("SELECT {COLUMNS} FROM jobs WHERE id = ?");
        sqlx::query(&sql).bind(id).fetch_optional(&self.pool).await?.as_ref().map(job_from_row).transpose()
    }

    async fn list(&self, filter: &ListFilter) -> Result<Vec<Job>, QueueError> {
        let sql = format!(
            "SELECT {COLUMNS} FROM jobs
             WHERE (?1 IS NULL OR tenant = ?1) AND (?2 IS NULL OR state = ?2)
               AND (?3 IS NULL OR seq < (SELECT seq FROM jobs WHERE id = ?3))
             ORDER BY seq DESC LIMIT ?4"
        );
        let rows = sqlx::query(&sql)
            .bind(&filter.tenant)
            .bind(filter.state.map(JobState::as_str))
            .bind(&filter.before)
            .bind(filter.limit.clamp(1, 1000) as i64)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(job_from_row).collect()
    }

    async fn claim(&self, owner: &str, lease: Duration) -> Result<Option<Lease>, QueueError> {
        let now = self.clock.now_ms();
        let token = uuid::Uuid::new_v4().to_string();
        let sql = format!(
            "UPDATE jobs SET state = 'running', attempt = attempt + 1, lease_owner = ?1, lease_token = ?2,
                    lease_expires_at = ?3, started_at = COALESCE(started_at, ?4), error = NULL, progress = 0
             WHERE id = (SELECT id FROM jobs WHERE state IN ('queued', 'retrying') AND run_after <= ?4
                         AND cancel_requested = 0 ORDER BY priority, seq LIMIT 1)
             RETURNING {COLUMNS}"
        );
        let row = sqlx::query(&sql)
            .bind(owner)
            .bind(&token)
            .bind(now + lease.as_millis() as i64)
            .bind(now)
            .fetch_optional(&self.pool)
            .await?;
        Ok(match row {
            Some(row) => Some(Lease { job: job_from_row(&row)?, token, owner: owner.to_string() }),
            None => None,
        })
    }

    async fn heartbeat(&self, lease: &Lease, update: &ProgressUpdate, extend: Duration) -> Result<bool, QueueError> {
        let now = self.clock.now_ms();
        let row = sqlx::query(
            "UPDATE jobs SET lease_expires_at = ?1, stage = ?2, progress = ?3, stages = ?4
             WHERE id = ?5 AND lease_token = ?6 AND state = 'running' RETURNING cancel_requested",
        )
        .bind(now + extend.as_millis() as i64)
        .bind(&update.stage)
        .bind(update.progress.clamp(0.0, 1.0))
        .bind(stages_json(update))
        .bind(&lease.job.id)
        .bind(&lease.token)
        .fetch_optional(&self.pool)
        .await?;
        match row {
            Some(row) => Ok(row.try_get::<i64, _>(0)? != 0),
            None => Err(QueueError::LeaseLost(lease.job.id.clone())),
        }
    }

    async fn succeed(&self, lease: &Lease, update: &ProgressUpdate) -> Result<(), QueueError> {
        let sql = fenced_update(
            "state = 'succeeded', progress = 1, stage = ?1, stages = ?2, finished_at = ?3, error = NULL",
            3,
        );
        let q = sqlx::query(&sql)
            .bind(&update.stage)
            .bind(stages_json(update))
            .bind(self.clock.now_ms())
            .bind(&lease.job.id)
            .bind(&lease.token);
        self.fenced(q, lease).await
    }

    async fn fail(&self, lease: &Lease, error: &str, retryable: bool) -> Result<(), QueueError> {
        let now = self.clock.now_ms();
        let retry = retryable && lease.job.attempt < lease.job.max_attempts;
        let sql = fenced_update(
            "state = CASE WHEN ?1 THEN 'retrying' ELSE 'failed' END,
             run_after = ?2, finished_at = CASE WHEN ?1 THEN NULL ELSE ?3 END, error = ?4,
             errors = json_insert(errors, '$[#]', json_object('attempt', attempt, 'error', ?4, 'at', ?3))",
            4,
        );
        let q = sqlx::query(&sql)
            .bind(retry)
            .bind(now + self.backoff_ms(lease.job.attempt))
            .bind(now)
            .bind(error)
            .bind(&lease.job.id)
            .bind(&lease.token);
        self.fenced(q, lease).await
    }

    async fn cancelled(&self, lease: &Lease) -> Result<(), QueueError> {
        let sql = fenced_update("state = 'cancelled', finished_at = ?1, error = 'cancelled by request'", 1);
        let q = sqlx::query(&sql).bind(self.clock.now_ms()).bind(&lease.job.id).bind(&lease.token);
        self.fenced(q, lease).await
    }

    async fn release(&self, lease: &Lease) -> Result<(), QueueError> {
        let sql = fenced_update("state = 'retrying', attempt = attempt - 1, run_after = ?1", 1);
        let q = sqlx::query(&sql).bind(self.clock.now_ms()).bind(&lease.job.id).bind(&lease.token);
        self.fenced(q, lease).await
    }

    async fn rescue_expired(&self) -> Result<Vec<Job>, QueueError> {
        let now = self.clock.now_ms();
        let sql = format!(
            "UPDATE jobs SET state = CASE WHEN attempt < max_attempts THEN 'retrying' ELSE 'failed' END,
                    finished_at = CASE WHEN attempt < max_attempts THEN NULL ELSE ?1 END,
                    run_after = ?1, error = 'the worker running this attempt stopped (lease expired)',
                    errors = json_insert(errors, '$[#]', json_object('attempt', attempt, 'error', 'lease expired', 'at', ?1)),
                    lease_owner = NULL, lease_token = NULL, lease_expires_at = NULL
             WHERE state = 'running' AND lease_expires_at < ?1 RETURNING {COLUMNS}"
        );
        let rows = sqlx::query(&sql).bind(now).fetch_all(&self.pool).await?;
        rows.iter().map(job_from_row).collect()
    }

    async fn request_cancel(&self, id: &str) -> Result<Job, QueueError> {
        let now = self.clock.now_ms();
        let sql = format!(
            "UPDATE jobs SET
                state = CASE WHEN state IN ('queued', 'retrying') THEN 'cancelled' ELSE state END,
                finished_at = CASE WHEN state IN ('queued', 'retrying') THEN ?1 ELSE finished_at END,
                error = CASE WHEN state IN ('queued', 'retrying') THEN 'cancelled by request' ELSE error END,
                cancel_requested = 1
             WHERE id = ?2 AND state IN ('queued', 'retrying', 'running') RETURNING {COLUMNS}"
        );
        match sqlx::query(&sql).bind(now).bind(id).fetch_optional(&self.pool).await? {
            Some(row) => job_from_row(&row),
            None => Err(self.conflict(id, "cancelling", "a queued, retrying or running job").await),
        }
    }

    async fn retry(&self, id: &str) -> Result<Job, QueueError> {
        let sql = format!(
            "UPDATE jobs SET state = 'queued', attempt = 0, error = NULL, finished_at = NULL, cancel_requested = 0,
                    run_after = ?1, progress = 0, stage = NULL, stages = '[]'
             WHERE id = ?2 AND state IN ('failed', 'cancelled') RETURNING {COLUMNS}"
        );
        match sqlx::query(&sql).bind(self.clock.now_ms()).bind(id).fetch_optional(&self.pool).await? {
            Some(row) => job_from_row(&row),
            None => Err(self.conflict(id, "retrying", "a failed or cancelled job").await),
        }
    }

    async fn delete(&self, id: &str) -> Result<(), QueueError> {
        let done =
            sqlx::query("DELETE FROM jobs WHERE id = ? AND state != 'running'").bind(id).execute(&self.pool).await?;
        if done.rows_affected() == 0 {
            return Err(self.conflict(id, "deleting", "a job that is not running (cancel it first)").await);
        }
        sqlx::query("DELETE FROM webhook_deliveries WHERE job_id = ?").bind(id).execute(&self.pool).await?;
        Ok(())
    }

    async fn find_by_idempotency_key(&self, tenant: &str, key: &str) -> Result<Option<Job>, QueueError> {
        let sql = format!("SELECT {COLUMNS} FROM jobs WHERE tenant = ? AND idempotency_key = ?");
        sqlx::query(&sql)
            .bind(tenant)
            .bind(key)
            .fetch_optional(&self.pool)
            .await?
            .as_ref()
            .map(job_from_row)
            .transpose()
    }

    async fn counts(&self) -> Result<Vec<(JobState, u64)>, QueueError> {
        let rows = sqlx::query("SELECT state, COUNT(*) AS n FROM jobs GROUP BY state").fetch_all(&self.pool).await?;
        let mut out = Vec::new();
        for row in rows {
            let state: String = row.try_get("state")?;
            if let Some(state) = JobState::parse(&state) {
                out.push((state, row.try_get::<i64, _>("n")? as u64));
            }
        }
        Ok(out)
    }

    async fn stage_seconds(&self) -> Result<Vec<(String, f64, u64)>, QueueError> {
        let rows = sqlx::query(
            "SELECT json_extract(s.value, '$.name') AS name, SUM(json_extract(s.value, '$.seconds')) AS total, COUNT(*) AS n
             FROM jobs, json_each(jobs.stages) AS s WHERE jobs.state = 'succeeded' GROUP BY name ORDER BY name",
        )
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok((
                    r.try_get("name")?,
                    r.try_get::<Option<f64>, _>("total")?.unwrap_or(0.0),
                    r.try_get::<i64, _>("n")? as u64,
                ))
            })
            .collect()
    }

    async fn finished_before(&self, before_ms: i64) -> Result<Vec<String>, QueueError> {
        let rows = sqlx::query("SELECT id FROM jobs WHERE finished_at IS NOT NULL AND finished_at < ? ORDER BY seq")
            .bind(before_ms)
            .fetch_all(&self.pool)
            .await?;
        rows.iter().map(|r| r.try_get::<String, _>("id").map_err(QueueError::from)).collect()
    }

    async fn ping(&self) -> Result<(), QueueError> {
        sqlx::query("SELECT 1").execute(&self.pool).await?;
        Ok(())
    }

    async fn record_delivery(&self, d: &WebhookDelivery) -> Result<(), QueueError> {
        sqlx::query(
            "INSERT INTO webhook_deliveries (job_id, url, event, attempt, status, error, delivered, at) VALUES (?, ?, ?, ?, ?, ?, ?, ?)",
        )
        .bind(&d.job_id)
        .bind(&d.url)
        .bind(&d.event)
        .bind(d.attempt as i64)
        .bind(d.status.map(|s| s as i64))
        .bind(&d.error)
        .bind(d.delivered)
        .bind(self.clock.now_ms())
        .execute(&self.pool)
        .await?;
        Ok(())
    }

    async fn deliveries(&self, job: &str) -> Result<Vec<WebhookDelivery>, QueueError> {
        let rows = sqlx::query(
            "SELECT job_id, url, event, attempt, status, error, delivered, at FROM webhook_deliveries WHERE job_id = ? ORDER BY seq",
        )
        .bind(job)
        .fetch_all(&self.pool)
        .await?;
        rows.iter()
            .map(|r| {
                Ok(WebhookDelivery {
                    job_id: r.try_get("job_id")?,
                    url: r.try_get("url")?,
                    event: r.try_get("event")?,
                    attempt: r.try_get::<i64, _>("attempt")? as u32,
                    status: r.try_get::<Option<i64>, _>("status")?.map(|s| s as u16),
                    error: r.try_get("error")?,
                    delivered: r.try_get::<i64, _>("delivered")? != 0,
                    at: rfc3339(r.try_get("at")?),
                })
            })
            .collect()
    }
}

impl SqliteQueue {
    /// Why an operation found no row to change: the job is missing, or in the wrong state.
    async fn conflict(&self, id: &str, action: &'static str, needs: &'static str) -> QueueError {
        match self.get(id).await {
            Ok(Some(job)) => QueueError::Conflict { id: id.to_string(), state: job.state.as_str(), action, needs },
            Ok(None) => QueueError::NotFound(id.to_string()),
            Err(e) => e,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::clock::ManualClock;

    async fn queue(clock: &ManualClock) -> (SqliteQueue, tempfile::TempDir) {
        let dir = tempfile::tempdir().expect("tempdir");
        let pool = crate::db::open(&dir.path().join("jobs.db")).await.expect("db");
        (SqliteQueue::new(pool, Arc::new(clock.clone())), dir)
    }

    fn new_job(n: u32) -> NewJob {
        NewJob {
            id: format!("job-{n}"),
            tenant: "t".into(),
            config: serde_json::json!({}),
            input_name: None,
            input_bytes: 1,
            max_attempts: 2,
            idempotency_key: None,
            webhook_url: None,
        }
    }

    #[tokio::test]
    async fn cancel_retry_delete_follow_the_state_machine() {
        let clock = ManualClock::at(1_000_000);
        let (q, _dir) = queue(&clock).await;
        q.enqueue(new_job(1)).await.expect("enqueue");
        q.enqueue(new_job(2)).await.expect("enqueue");
        // A queued job is cancelled at once.
        let job = q.request_cancel("job-1").await.expect("cancel");
        assert_eq!((job.state, job.finished_at.is_some()), (JobState::Cancelled, true));
        assert!(matches!(q.request_cancel("job-1").await, Err(QueueError::Conflict { .. })));
        // A running job is only marked; its worker sees it on the next heartbeat.
        let lease = q.claim("w", Duration::from_secs(30)).await.expect("claim").expect("job-2");
        assert_eq!(q.request_cancel("job-2").await.expect("cancel").state, JobState::Running);
        assert!(q.heartbeat(&lease, &ProgressUpdate::default(), Duration::from_secs(30)).await.expect("beat"));
        assert!(matches!(q.delete("job-2").await, Err(QueueError::Conflict { .. })), "running jobs are not deleted");
        q.cancelled(&lease).await.expect("cancelled");
        // Retry brings a cancelled job back with fresh attempts.
        let job = q.retry("job-2").await.expect("retry");
        assert_eq!((job.state, job.attempt, job.cancel_requested), (JobState::Queued, 0, false));
        assert!(matches!(q.retry("job-2").await, Err(QueueError::Conflict { .. })));
        q.delete("job-1").await.expect("delete");
        assert!(q.get("job-1").await.expect("get").is_none());
        assert!(matches!(q.delete("job-9").await, Err(QueueError::NotFound(_))));
    }

    #[tokio::test]
    async fn an_idempotency_key_is_taken_once_per_tenant() {
        let clock = ManualClock::at(1_000_000);
        let (q, _dir) = queue(&clock).await;
        let keyed =
            |n, tenant: &str| NewJob { idempotency_key: Some("k1".into()), tenant: tenant.into(), ..new_job(n) };
        q.enqueue(keyed(1, "t")).await.expect("first");
        assert!(matches!(q.enqueue(keyed(2, "t")).await, Err(QueueError::Duplicate)));
        q.enqueue(keyed(3, "other")).await.expect("another tenant may use the same key");
        assert_eq!(q.find_by_idempotency_key("t", "k1").await.expect("find").map(|j| j.id), Some("job-1".into()));
    }

    #[tokio::test]
    async fn concurrent_claimers_get_distinct_jobs() {
        let clock = ManualClock::at(1_000_000);
        let (q, _dir) = queue(&clock).await;
        for n in 0..8 {
            q.enqueue(new_job(n)).await.expect("enqueue");
        }
        let claims = futures_join(&q, 12).await;
        let mut ids: Vec<String> = claims.into_iter().flatten().map(|l| l.job.id).collect();
        ids.sort();
        let before = ids.len();
        ids.dedup();
        assert_eq!((before, ids.len()), (8, 8));
    }

    async fn futures_join(q: &SqliteQueue, n: usize) -> Vec<Option<Lease>> {
        let mut set = tokio::task::JoinSet::new();
        for i in 0..n {
            let q = q.clone();
            set.spawn(async move { q.claim(&format!("w{i}"), Duration::from_secs(30)).await.expect("claim") });
        }
        set.join_all().await
    }

    #[tokio::test]
    async fn a_stale_worker_cannot_complete_and_the_rescuer_retries_then_fails() {
        let clock = ManualClock::at(1_000_000);
        let (q, _dir) = queue(&clock).await;
        q.enqueue(new_job(1)).await.expect("enqueue");
        let first = q.claim("w1", Duration::from_secs(30)).await.expect("claim").expect("a job");
        assert_eq!(first.job.attempt, 1);
        clock.advance(31_000);
        assert_eq!(q.rescue_expired().await.expect("rescue").len(), 1);
        assert_eq!(q.get("job-1").await.expect("get").expect("exists").state, JobState::Retrying);
        // The first worker wakes up: its completion is fenced off.
        assert!(matches!(q.succeed(&first, &ProgressUpdate::default()).await, Err(QueueError::LeaseLost(_))));
        // Backoff: not claimable at once, claimable later.
        clock.advance(10_000);
        let second = q.claim("w2", Duration::from_secs(30)).await.expect("claim").expect("retry");
        assert_eq!(second.job.attempt, 2);
        clock.advance(31_000);
        let rescued = q.rescue_expired().await.expect("rescue");
        assert_eq!(
            rescued.iter().map(|j| j.state).collect::<Vec<_>>(),
            [JobState::Failed],
            "the rescuer reports what it ended"
        );
        let job = q.get("job-1").await.expect("get").expect("exists");
        assert_eq!((job.state, job.finished_at.is_some()), (JobState::Failed, true));
    }

    #[tokio::test]
    async fn heartbeat_extends_and_reports_progress() {
        let clock = ManualClock::at(1_000_000);
        let (q, _dir) = queue(&clock).await;
        q.enqueue(new_job(1)).await.expect("enqueue");
        let lease = q.claim("w", Duration::from_secs(30)).await.expect("claim").expect("job");
        let update = ProgressUpdate { stage: Some("thin".into()), progress: 0.5, stages: vec![] };
        clock.advance(20_000);
        assert!(!q.heartbeat(&lease, &update, Duration::from_secs(30)).await.expect("beat"));
        clock.advance(20_000);
        assert_eq!(q.rescue_expired().await.expect("rescue").len(), 0, "the heartbeat kept the lease");
        let job = q.get("job-1").await.expect("get").expect("exists");
        assert_eq!((job.stage.as_deref(), job.progress), (Some("thin"), 0.5));
        q.succeed(&lease, &update).await.expect("succeed");
        assert_eq!(q.get("job-1").await.expect("get").expect("exists").state, JobState::Succeeded);
    }

    #[tokio::test]
    async fn a_non_retryable_failure_is_final_and_release_keeps_the_attempt() {
        let clock = ManualClock::at(1_000_000);
        let (q, _dir) = queue(&clock).await;
        q.enqueue(new_job(1)).await.expect("enqueue");
        q.enqueue(new_job(2)).await.expect("enqueue");
        let a = q.claim("w", Duration::from_secs(30)).await.expect("claim").expect("job");
        q.fail(&a, "the cloud has no points", false).await.expect("fail");
        let job = q.get(&a.job.id).await.expect("get").expect("exists");
        assert_eq!((job.state, job.error.as_deref()), (JobState::Failed, Some("the cloud has no points")));
        let b = q.claim("w", Duration::from_secs(30)).await.expect("claim").expect("job");
        q.release(&b).await.expect("release");
        let again = q.claim("w", Duration::from_secs(30)).await.expect("claim").expect("job");
        assert_eq!((again.job.id, again.job.attempt), (b.job.id, 1));
    }

    #[tokio::test]
    async fn list_pages_newest_first() {
        let clock = ManualClock::at(1_000_000);
        let (q, _dir) = queue(&clock).await;
        for n in 0..5 {
            q.enqueue(new_job(n)).await.expect("enqueue");
        }
        let page = q.list(&ListFilter { limit: 2, ..Default::default() }).await.expect("list");
        assert_eq!(page.iter().map(|j| j.id.as_str()).collect::<Vec<_>>(), ["job-4", "job-3"]);
        let next =
            q.list(&ListFilter { limit: 2, before: Some("job-3".into()), ..Default::default() }).await.expect("list");
        assert_eq!(next.iter().map(|j| j.id.as_str()).collect::<Vec<_>>(), ["job-2", "job-1"]);
    }
}
