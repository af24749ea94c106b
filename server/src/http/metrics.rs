//! `GET /metrics`: Prometheus text exposition, read from the queue (so it counts the jobs of
//! every worker process) plus this process's own counters.

use crate::AppState;
use axum::extract::State;
use axum::http::header;
use axum::response::IntoResponse;
use std::fmt::Write;
use std::sync::atomic::{AtomicU64, Ordering};

/// Counters of this server process.
#[derive(Debug, Default)]
pub struct Counters {
    pub upload_bytes: AtomicU64,
    pub uploads_accepted: AtomicU64,
    pub uploads_refused: AtomicU64,
}

impl Counters {
    pub fn add(counter: &AtomicU64, n: u64) {
        counter.fetch_add(n, Ordering::Relaxed);
    }
}

/// Prometheus metrics: jobs by state, queue depth, stage durations, upload bytes.
#[utoipa::path(get, path = "/metrics", tag = "health", responses((status = 200, description = "Prometheus text exposition", content_type = "text/plain")))]
pub async fn prometheus(State(state): State<AppState>) -> impl IntoResponse {
    let mut out = String::new();
    let counts = state.queue.counts().await.unwrap_or_default();
    let _ = writeln!(out, "# HELP scanforge_jobs Jobs by state.\n# TYPE scanforge_jobs gauge");
    for s in ["queued", "running", "retrying", "succeeded", "failed", "cancelled"] {
        let n = counts.iter().find(|(state, _)| state.as_str() == s).map(|(_, n)| *n).unwrap_or(0);
        let _ = writeln!(out, "scanforge_jobs{{state=\"{s}\"}} {n}");
    }
    let depth: u64 = counts.iter().filter(|(s, _)| matches!(s.as_str(), "queued" | "retrying")).map(|(_, n)| n).sum();
    let _ = writeln!(
        out,
        "# HELP scanforge_queue_depth Jobs waiting to run.\n# TYPE scanforge_queue_depth gauge\nscanforge_queue_depth {depth}"
    );
    let stages = state.queue.stage_seconds().await.unwrap_or_default();
    let _ = writeln!(
        out,
        "# HELP scanforge_stage_seconds Time spent in each stage by succeeded jobs.\n# TYPE scanforge_stage_seconds summary"
    );
    for (stage, sum, count) in stages {
        let _ = writeln!(
            out,
            "scanforge_stage_seconds_sum{{stage=\"{stage}\"}} {sum}\nscanforge_stage_seconds_count{{stage=\"{stage}\"}} {count}"
        );
    }
    let c = &state.counters;
    let _ = writeln!(
        out,
        "# HELP scanforge_upload_bytes_total Bytes received in uploads.\n# TYPE scanforge_upload_bytes_total counter\nscanforge_upload_bytes_total {}",
        c.upload_bytes.load(Ordering::Relaxed)
    );
    let _ = writeln!(
        out,
        "# HELP scanforge_uploads_total Uploads by outcome.\n# TYPE scanforge_uploads_total counter\nscanforge_uploads_total{{outcome=\"accepted\"}} {}\nscanforge_uploads_total{{outcome=\"refused\"}} {}",
        c.uploads_accepted.load(Ordering::Relaxed),
        c.uploads_refused.load(Ordering::Relaxed)
    );
    ([(header::CONTENT_TYPE, "text/plain; version=0.0.4")], out)
}

pub fn router() -> utoipa_axum::router::OpenApiRouter<AppState> {
    utoipa_axum::router::OpenApiRouter::new().routes(utoipa_axum::routes!(prometheus))
}
