//! Periodic clean-up: finished jobs past the retention period lose their files and rows, and
//! resumable uploads nobody touched within the expiry are deleted.

use crate::AppState;
use std::time::Duration;
use tokio::sync::watch;

const EVERY: Duration = Duration::from_secs(60);

pub async fn run(state: AppState, retention: Duration, upload_expiry: Duration, mut stop: watch::Receiver<bool>) {
    loop {
        if let Err(e) = sweep(&state, retention, upload_expiry).await {
            tracing::warn!(error = %e, "housekeeping failed");
        }
        tokio::select! {
            _ = tokio::time::sleep(EVERY) => {}
            _ = stop.changed() => return,
        }
    }
}

/// One pass; returns how many jobs and uploads it removed.
pub async fn sweep(state: &AppState, retention: Duration, upload_expiry: Duration) -> anyhow::Result<(usize, usize)> {
    let now = scanforge_worker::Clock::now_ms(&scanforge_worker::SystemClock);
    let old = state.queue.finished_before(now - retention.as_millis() as i64).await?;
    for id in &old {
        state.store.delete_job(id).await?;
        state.queue.delete(id).await?;
        tracing::info!(job = %id, "deleted after the retention period");
    }
    let expired = crate::http::uploads::expire(state, now - upload_expiry.as_millis() as i64).await?;
    Ok((old.len(), expired))
}
