//! HTTP only: the REST API (`/api/v1`), its OpenAPI document, and the web page. Jobs are queued
//! and run through `scanforge_worker`; nothing here touches geometry.

pub mod error;
pub mod http;

use scanforge_formats::Limits;
use scanforge_worker::pool::{WorkerConfig, Workers};
use scanforge_worker::{ArtifactStore, JobQueue, LocalStore, SqliteQueue, SystemClock};
use std::net::SocketAddr;
use std::path::PathBuf;
use std::sync::Arc;
use tokio::sync::{Notify, watch};
use utoipa::OpenApi;
use utoipa_axum::router::OpenApiRouter;

/// Limits the server applies to requests.
#[derive(Debug, Clone, Copy)]
pub struct ServerLimits {
    /// Bytes one upload may have on the wire.
    pub max_upload_bytes: u64,
    /// What an accepted archive may decompress to.
    pub archive: Limits,
    pub max_attempts: u32,
}

impl Default for ServerLimits {
    fn default() -> Self {
        ServerLimits { max_upload_bytes: 8 << 30, archive: Limits::default(), max_attempts: 3 }
    }
}

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    pub queue: Arc<dyn JobQueue>,
    pub store: Arc<dyn ArtifactStore>,
    pub wake: Arc<Notify>,
    pub limits: ServerLimits,
}

#[derive(OpenApi)]
#[openapi(info(title = "scanforge", description = "LiDAR scan archives in; fused clouds, meshes and metrics out."))]
struct ApiDoc;

/// The whole application: API, OpenAPI document and page. Used by `serve` and by tests alike.
pub fn app(state: AppState) -> axum::Router {
    let (api, openapi) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(http::jobs::router())
        .merge(http::health::router())
        .split_for_parts();
    let openapi = Arc::new(openapi);
    api.route(
        "/api/v1/openapi.json",
        axum::routing::get(move || {
            let doc = openapi.clone();
            async move { axum::Json(doc.as_ref().clone()) }
        }),
    )
    .merge(http::page::router())
    .fallback(|| async { error::ApiError::NotFound("no such route".into()) })
    // Uploads are capped by `stream_to_file` as they stream; the extractor's 2 MB default
    // would refuse every real archive.
    .layer(axum::extract::DefaultBodyLimit::disable())
    .layer(tower_http::trace::TraceLayer::new_for_http())
    .with_state(state)
}

/// `scanforge serve` options.
#[derive(Debug, Clone)]
pub struct ServeOptions {
    pub addr: SocketAddr,
    pub data_dir: PathBuf,
    pub workers: usize,
    /// Queue the built-in sample archive when the database has no jobs yet.
    pub sample: bool,
    pub limits: ServerLimits,
}

/// Runs the server and its in-process workers until SIGTERM or Ctrl-C. Prints
/// `scanforge listening on http://ADDR` on stdout once the socket is bound.
pub async fn serve(options: ServeOptions) -> anyhow::Result<()> {
    use anyhow::Context;
    std::fs::create_dir_all(&options.data_dir)
        .with_context(|| format!("creating the data directory {}", options.data_dir.display()))?;
    let pool = scanforge_worker::db::open(&options.data_dir.join("jobs.db")).await?;
    let queue: Arc<dyn JobQueue> = Arc::new(SqliteQueue::new(pool, Arc::new(SystemClock)));
    let store: Arc<dyn ArtifactStore> =
        Arc::new(LocalStore::open(&options.data_dir).context("opening the artifact store")?);
    let purged = store.purge_incoming().await?;
    if purged > 0 {
        tracing::info!(purged, "removed uploads that were never accepted");
    }
    let rescued = queue.rescue_expired().await?;
    if rescued > 0 {
        tracing::info!(rescued, "jobs whose worker stopped were put back in the queue");
    }
    let state =
        AppState { queue: queue.clone(), store: store.clone(), wake: Arc::new(Notify::new()), limits: options.limits };
    if options.sample {
        enqueue_sample(&state).await?;
    }

    let listener =
        tokio::net::TcpListener::bind(options.addr).await.with_context(|| format!("binding {}", options.addr))?;
    let addr = listener.local_addr()?;
    if !addr.ip().is_loopback() {
        tracing::warn!(%addr, "listening beyond loopback without authentication (tokens arrive with the service issue)");
    }
    println!("scanforge listening on http://{addr}");

    let (stop_tx, stop_rx) = watch::channel(false);
    let workers = Arc::new(Workers {
        queue,
        store,
        config: WorkerConfig { workers: options.workers, limits: options.limits.archive, ..WorkerConfig::default() },
        wake: state.wake.clone(),
    });
    let worker_task = tokio::spawn(workers.run(stop_rx));
    axum::serve(listener, app(state)).with_graceful_shutdown(shutdown_signal()).await.context("serving HTTP")?;
    tracing::info!("shutting down: running jobs are released for a later attempt");
    let _ = stop_tx.send(true);
    let _ = worker_task.await;
    Ok(())
}

/// Queues the generated two-station sample so a fresh install shows a finished job.
async fn enqueue_sample(state: &AppState) -> anyhow::Result<()> {
    let any = state.queue.list(&scanforge_worker::ListFilter { limit: 1, ..Default::default() }).await?;
    if !any.is_empty() {
        return Ok(());
    }
    let path = state.store.incoming_path()?;
    let bytes = scanforge_sim::sample::two_station_room_archive(7)?;
    tokio::fs::write(&path, &bytes).await?;
    let id = uuid::Uuid::now_v7().to_string();
    state.store.put_input(&id, &path).await?;
    state
        .queue
        .enqueue(scanforge_worker::NewJob {
            id,
            tenant: "local".into(),
            config: serde_json::json!({}),
            input_name: Some("sample-two-station-room.zip".into()),
            input_bytes: bytes.len() as u64,
            max_attempts: state.limits.max_attempts,
        })
        .await?;
    tracing::info!("queued the sample job");
    Ok(())
}

async fn shutdown_signal() {
    let ctrl_c = async {
        let _ = tokio::signal::ctrl_c().await;
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! { _ = ctrl_c => {}, _ = term => {} }
}
