//! HTTP only: the REST API (`/api/v1`), its OpenAPI document, and the web page. Jobs are queued
//! and run through `scanforge_worker`; nothing here touches geometry.

pub mod auth;
pub mod error;
pub mod housekeeping;
pub mod http;
pub mod viser;

pub use auth::AuthMode;

use scanforge_formats::Limits;
use scanforge_worker::pool::{WorkerConfig, Workers};
use scanforge_worker::tokens::TokenStore;
use scanforge_worker::uploads::UploadStore;
use scanforge_worker::webhook::{Notifier, WebhookConfig};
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
    /// Uploads are refused with 507 when the data directory's disk has less free space than this
    /// (plus the upload's declared length).
    pub min_free_bytes: u64,
    /// Bytes of a request body on routes that take no upload.
    pub max_body_bytes: usize,
    /// Resumable uploads in progress per tenant.
    pub max_open_uploads: u32,
}

impl Default for ServerLimits {
    fn default() -> Self {
        ServerLimits {
            max_upload_bytes: 8 << 30,
            archive: Limits::default(),
            max_attempts: 3,
            min_free_bytes: 1 << 30,
            max_body_bytes: 1 << 20,
            max_open_uploads: 16,
        }
    }
}

/// What every handler shares.
#[derive(Clone)]
pub struct AppState {
    pub queue: Arc<dyn JobQueue>,
    pub store: Arc<dyn ArtifactStore>,
    pub tokens: TokenStore,
    pub uploads: UploadStore,
    pub auth: AuthMode,
    pub wake: Arc<Notify>,
    pub limits: ServerLimits,
    pub data_dir: PathBuf,
    pub notifier: Arc<Notifier>,
    pub allow_private_webhooks: bool,
    pub counters: Arc<http::metrics::Counters>,
    pub viewers: Arc<viser::job_scene::Viewers>,
    /// The viser web client (`index.html`), when installed.
    pub viser_client: Option<Arc<Vec<u8>>>,
}

#[derive(OpenApi)]
#[openapi(info(title = "scanforge", description = "LiDAR scan archives in; fused clouds, meshes and metrics out."))]
struct ApiDoc;

/// The whole application: API, OpenAPI document and page. Used by `serve` and by tests alike.
pub fn app(state: AppState) -> axum::Router {
    let (api, openapi) = OpenApiRouter::with_openapi(ApiDoc::openapi())
        .merge(http::jobs::router())
        .merge(http::uploads::router())
        .merge(http::stages::router())
        .merge(http::health::router())
        .merge(http::metrics::router())
        .split_for_parts();
    // The rendered reference (Swagger UI, its assets vendored into the binary: no CDN at run
    // time) also serves the document at /api/v1/openapi.json.
    api.merge(utoipa_swagger_ui::SwaggerUi::new("/api/docs").url("/api/v1/openapi.json", openapi))
        .merge(http::page::router())
        .merge(viser::routes::router())
        .fallback(|| async { error::ApiError::NotFound("no such route".into()) })
        // Every body-taking extractor is capped; the upload routes stream their bodies through
        // `stream_to_file`, which applies the upload limit instead.
        .layer(axum::extract::DefaultBodyLimit::max(state.limits.max_body_bytes))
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
    pub auth: AuthMode,
    pub webhooks: WebhookConfig,
    /// Delete finished jobs and their files this long after they ended.
    pub retention: std::time::Duration,
    /// Delete resumable uploads not touched for this long.
    pub upload_expiry: std::time::Duration,
    pub shutdown_grace: std::time::Duration,
    pub threads_per_job: usize,
    pub lease: std::time::Duration,
    /// The viser web client's `index.html` (fetched by `scripts/fetch-viser-client`).
    pub viser_client: PathBuf,
}

/// Where `scripts/fetch-viser-client` puts the viewer's web client.
pub const DEFAULT_VISER_CLIENT: &str = "web/vendor/viser/index.html";

fn load_viser_client(path: &std::path::Path) -> Option<Arc<Vec<u8>>> {
    match std::fs::read(path) {
        Ok(bytes) => Some(Arc::new(bytes)),
        Err(e) => {
            tracing::warn!(path = %path.display(), error = %e, "no viser web client: /viewer/ answers 503 (run scripts/fetch-viser-client)");
            None
        }
    }
}

/// Runs the server and its in-process workers until SIGTERM or Ctrl-C. Prints
/// `scanforge listening on http://ADDR` on stdout once the socket is bound.
pub async fn serve(options: ServeOptions) -> anyhow::Result<()> {
    use anyhow::Context;
    let listener =
        tokio::net::TcpListener::bind(options.addr).await.with_context(|| format!("binding {}", options.addr))?;
    let addr = listener.local_addr()?;
    match options.auth {
        AuthMode::Off if !addr.ip().is_loopback() => anyhow::bail!(
            "refusing to serve {addr} without authentication: use --auth required (tokens from `scanforge token create`), or bind a loopback address"
        ),
        AuthMode::Off => {
            tracing::warn!(%addr, "authentication is off (loopback only): every request is tenant `local`")
        }
        AuthMode::Required => tracing::info!("authentication required: requests need `Authorization: Bearer <token>`"),
    }
    let opened = open_data_dir(&options.data_dir).await?;
    let purged = opened.store.purge_incoming().await?;
    if purged > 0 {
        tracing::info!(purged, "removed uploads that were never accepted");
    }
    let notifier = Notifier::new(opened.queue.clone(), options.webhooks.clone());
    let rescued = opened.queue.rescue_expired().await?;
    if !rescued.is_empty() {
        tracing::info!(
            rescued = rescued.len(),
            "jobs whose worker stopped were put back in the queue (or failed after their last attempt)"
        );
    }
    for job in rescued.into_iter().filter(|j| j.state.is_terminal()) {
        notifier.job_ended(job);
    }
    let state = AppState {
        queue: opened.queue.clone(),
        store: opened.store.clone(),
        tokens: opened.tokens,
        uploads: opened.uploads,
        auth: options.auth,
        wake: Arc::new(Notify::new()),
        limits: options.limits,
        data_dir: options.data_dir.clone(),
        notifier: notifier.clone(),
        allow_private_webhooks: options.webhooks.allow_private,
        counters: Arc::default(),
        viewers: Arc::default(),
        viser_client: load_viser_client(&options.viser_client),
    };
    if options.sample {
        enqueue_sample(&state).await?;
    }
    println!("scanforge listening on http://{addr}");

    let (stop_tx, stop_rx) = watch::channel(false);
    let worker_config = WorkerConfig {
        workers: options.workers,
        limits: options.limits.archive,
        shutdown_grace: options.shutdown_grace,
        threads_per_job: options.threads_per_job,
        lease: options.lease,
        ..WorkerConfig::default()
    };
    let runner = Arc::new(scanforge_worker::pool::PipelineRunner::new(options.threads_per_job)?);
    let workers = Arc::new(Workers {
        queue: opened.queue,
        store: opened.store,
        config: worker_config,
        wake: state.wake.clone(),
        runner,
        notifier: Some(notifier),
    });
    let worker_task = tokio::spawn(workers.run(stop_rx.clone()));
    let sweeper = tokio::spawn(housekeeping::run(state.clone(), options.retention, options.upload_expiry, stop_rx));
    axum::serve(listener, app(state)).with_graceful_shutdown(shutdown_signal()).await.context("serving HTTP")?;
    tracing::info!("shutting down: running jobs finish within the grace period or are released for a later attempt");
    let _ = stop_tx.send(true);
    let _ = worker_task.await;
    let _ = sweeper.await;
    Ok(())
}

/// An `AppState` over a data directory (opened and migrated), for tests and embedding.
pub async fn state_for(dir: &std::path::Path, auth: AuthMode, limits: ServerLimits) -> anyhow::Result<AppState> {
    let opened = open_data_dir(dir).await?;
    let notifier = Notifier::new(opened.queue.clone(), WebhookConfig::default());
    Ok(AppState {
        queue: opened.queue,
        store: opened.store,
        tokens: opened.tokens,
        uploads: opened.uploads,
        auth,
        wake: Arc::new(Notify::new()),
        limits,
        data_dir: dir.to_path_buf(),
        notifier,
        allow_private_webhooks: false,
        counters: Arc::default(),
        viewers: Arc::default(),
        viser_client: load_viser_client(std::path::Path::new(DEFAULT_VISER_CLIENT)),
    })
}

/// The database, artifact store and token store of a data directory, opened and migrated.
pub struct DataDir {
    pub queue: Arc<dyn JobQueue>,
    pub store: Arc<dyn ArtifactStore>,
    pub tokens: TokenStore,
    pub uploads: UploadStore,
}

pub async fn open_data_dir(dir: &std::path::Path) -> anyhow::Result<DataDir> {
    use anyhow::Context;
    std::fs::create_dir_all(dir).with_context(|| format!("creating the data directory {}", dir.display()))?;
    let pool = scanforge_worker::db::open(&dir.join("jobs.db")).await?;
    let queue: Arc<dyn JobQueue> = Arc::new(SqliteQueue::new(pool.clone(), Arc::new(SystemClock)));
    let store: Arc<dyn ArtifactStore> = Arc::new(LocalStore::open(dir).context("opening the artifact store")?);
    let tokens = TokenStore::new(pool.clone(), Arc::new(SystemClock));
    Ok(DataDir { queue, store, tokens, uploads: UploadStore::new(pool, Arc::new(SystemClock)) })
}

/// `scanforge worker`: workers only, sharing the data directory (and its database) with a
/// server and other workers. Runs until SIGTERM or Ctrl-C.
pub async fn run_worker(
    data_dir: &std::path::Path,
    config: WorkerConfig,
    webhooks: WebhookConfig,
) -> anyhow::Result<()> {
    let opened = open_data_dir(data_dir).await?;
    let notifier = Notifier::new(opened.queue.clone(), webhooks);
    let runner = Arc::new(scanforge_worker::pool::PipelineRunner::new(config.threads_per_job)?);
    let workers = Arc::new(Workers {
        queue: opened.queue,
        store: opened.store,
        config,
        wake: Arc::new(Notify::new()),
        runner,
        notifier: Some(notifier),
    });
    let (stop_tx, stop_rx) = watch::channel(false);
    println!("scanforge worker started (pid {})", std::process::id());
    let task = tokio::spawn(workers.run(stop_rx));
    shutdown_signal().await;
    tracing::info!("shutting down: running jobs finish within the grace period or are released");
    let _ = stop_tx.send(true);
    let _ = task.await;
    Ok(())
}

/// Queues a simulated office survey so a fresh install shows a finished job.
async fn enqueue_sample(state: &AppState) -> anyhow::Result<()> {
    let any = state.queue.list(&scanforge_worker::ListFilter { limit: 1, ..Default::default() }).await?;
    if !any.is_empty() {
        return Ok(());
    }
    let path = state.store.incoming_path()?;
    // A simulated office: six stations of the rig at 1.90 m with panoramas and ground truth.
    let mut sim = scanforge_sim::simulate::Options::new(scanforge_sim::scenes::SceneKind::Office);
    sim.lidar = scanforge_sim::rig::Lidar::paper(60_000);
    sim.panorama = Some((512, 256));
    sim.integrity_samples = 20_000;
    let (bytes, _) = scanforge_sim::simulate::simulate(&sim)?;
    tokio::fs::write(&path, &bytes).await?;
    let id = uuid::Uuid::now_v7().to_string();
    state.store.put_input(&id, &path).await?;
    state
        .queue
        .enqueue(scanforge_worker::NewJob {
            id,
            tenant: "local".into(),
            config: serde_json::json!({}),
            input_name: Some("sample-simulated-office.zip".into()),
            input_bytes: bytes.len() as u64,
            max_attempts: state.limits.max_attempts,
            idempotency_key: None,
            webhook_url: None,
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
