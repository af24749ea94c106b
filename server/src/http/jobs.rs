//! `/api/v1/jobs`: create a job from an uploaded archive; list, read, cancel, retry and delete
//! jobs; their metrics, artifacts (with `Range` and `ETag`), webhook deliveries and live events.

use super::upload::{IncomingFile, stream_to_file};
use crate::AppState;
use crate::auth::Tenant;
use crate::error::{ApiError, ApiQuery, ErrorBody};
use crate::http::metrics::Counters;
use axum::Json;
use axum::body::Body;
use axum::extract::{FromRequest, Multipart, Path, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use scanforge_formats::{LoadMode, load_survey};
use scanforge_pipeline::PipelineConfig;
use scanforge_worker::{ArtifactInfo, Job, JobState, ListFilter, NewJob, QueueError, WebhookDelivery};
use serde::{Deserialize, Serialize};
use std::time::Duration;
use tokio::io::{AsyncReadExt, AsyncSeekExt};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

const MAX_CONFIG_BYTES: usize = 1 << 20;
const MAX_IDEMPOTENCY_KEY: usize = 200;

pub fn router() -> OpenApiRouter<AppState> {
    // The archive streams to disk under the upload cap (`stream_to_file`), so the general
    // body limit is lifted for the create route (inner layers win over the app-wide one).
    let create =
        OpenApiRouter::new().routes(routes!(create_job, list_jobs)).layer(axum::extract::DefaultBodyLimit::disable());
    OpenApiRouter::new()
        .merge(create)
        .routes(routes!(get_job, delete_job))
        .routes(routes!(cancel_job))
        .routes(routes!(retry_job))
        .routes(routes!(get_metrics))
        .routes(routes!(list_artifacts))
        .routes(routes!(get_artifact))
        .routes(routes!(job_events))
        .routes(routes!(list_deliveries))
}

/// A job as the API shows it.
#[derive(Serialize, utoipa::ToSchema)]
pub struct JobResource {
    #[serde(flatten)]
    pub job: Job,
    /// Present once the job succeeded.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub artifacts: Option<Vec<ArtifactInfo>>,
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct JobList {
    pub jobs: Vec<JobResource>,
    /// Pass as `cursor` to get the next page; absent on the last page.
    pub next_cursor: Option<String>,
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct ArtifactList {
    pub artifacts: Vec<ArtifactInfo>,
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct DeliveryList {
    pub deliveries: Vec<WebhookDelivery>,
}

#[derive(Deserialize, utoipa::IntoParams)]
#[into_params(parameter_in = Query)]
pub struct ListQuery {
    /// Only jobs in this state.
    #[param(value_type = Option<JobState>)]
    pub state: Option<String>,
    /// Page size, 1–200 (default 50).
    #[param(minimum = 1, maximum = 200)]
    pub limit: Option<u32>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<String>,
}

/// The multipart form of `POST /api/v1/jobs`.
#[derive(utoipa::ToSchema)]
#[allow(dead_code)] // Documents the form; the handler streams the parts itself.
pub struct JobForm {
    /// The scan archive (zip with `manifest.json`).
    #[schema(value_type = String, format = Binary)]
    archive: Vec<u8>,
    /// The pipeline configuration, JSON (see `GET /api/v1/stages`).
    config: Option<String>,
    /// Where to POST the job resource when it ends.
    webhook_url: Option<String>,
}

/// What a new job is made of, however it was uploaded.
pub(crate) struct Submission {
    pub archive: IncomingFile,
    pub config: Option<String>,
    pub input_name: Option<String>,
    pub webhook_url: Option<String>,
    pub idempotency_key: Option<String>,
}

/// Validates a submission (configuration, webhook target, archive) and queues the job. The
/// archive file is moved into the store only when everything is valid; otherwise it is deleted.
pub(crate) async fn accept(state: &AppState, tenant: &str, s: Submission) -> Result<(StatusCode, Job), ApiError> {
    let refused = |e: ApiError| {
        Counters::add(&state.counters.uploads_refused, 1);
        e
    };
    let mut config = match s.config.as_deref().map(str::trim).filter(|t| !t.is_empty()) {
        None => serde_json::json!({}),
        Some(text) => serde_json::from_str(text)
            .map_err(|e| refused(ApiError::bad_request("config_invalid", format!("config is not JSON: {e}"))))?,
    };
    // `webhook_url` may come in the config too; it is not a pipeline option.
    let in_config =
        config.as_object_mut().and_then(|o| o.remove("webhook_url")).and_then(|v| v.as_str().map(str::to_string));
    let webhook_url = s.webhook_url.or(in_config).filter(|u| !u.trim().is_empty());
    check_config(&config).map_err(refused)?;
    if let Some(url) = &webhook_url {
        check_webhook(state, url).await.map_err(refused)?;
    }

    let path = s.archive.path().to_path_buf();
    let limits = state.limits.archive;
    tokio::task::spawn_blocking(move || load_survey(&path, &limits, LoadMode::Validate))
        .await
        .map_err(|e| ApiError::internal("validating the archive", e))?
        .map_err(|e| refused(ApiError::from_archive(e)))?;

    let id = uuid::Uuid::now_v7().to_string();
    let bytes = s.archive.bytes;
    let new = NewJob {
        id: id.clone(),
        tenant: tenant.to_string(),
        config,
        input_name: s.input_name,
        input_bytes: bytes,
        max_attempts: state.limits.max_attempts,
        idempotency_key: s.idempotency_key.clone(),
        webhook_url,
    };
    // The input is stored before the row exists, so a claimed job always has its input.
    state.store.put_input(&id, s.archive.path()).await?;
    s.archive.accepted();
    let job = match state.queue.enqueue(new).await {
        Ok(job) => job,
        Err(QueueError::Duplicate) => {
            // A concurrent request with the same key won the race: answer with its job.
            state.store.delete_job(&id).await?;
            let key = s.idempotency_key.unwrap_or_default();
            let existing = state.queue.find_by_idempotency_key(tenant, &key).await?;
            return existing
                .map(|j| (StatusCode::OK, j))
                .ok_or_else(|| ApiError::internal("idempotency", "the key's job vanished"));
        }
        Err(e) => {
            state.store.delete_job(&id).await?;
            return Err(e.into());
        }
    };
    Counters::add(&state.counters.uploads_accepted, 1);
    Counters::add(&state.counters.upload_bytes, bytes);
    state.wake.notify_one();
    tracing::info!(job = %id, tenant, bytes, "job queued");
    Ok((StatusCode::ACCEPTED, job))
}

/// A job configuration the pipeline accepts, or 400 naming the offending key or value.
pub(crate) fn check_config(config: &serde_json::Value) -> Result<(), ApiError> {
    serde_json::from_value::<PipelineConfig>(config.clone())
        .map_err(|e| e.to_string())
        .and_then(|c| c.validate().map_err(|e| e.to_string()))
        .map_err(|e| ApiError::bad_request("config_invalid", format!("invalid configuration: {e}")))
}

/// A webhook target this server may call, or 400 saying why not.
pub(crate) async fn check_webhook(state: &AppState, url: &str) -> Result<(), ApiError> {
    scanforge_worker::webhook::check_url(url, state.allow_private_webhooks)
        .await
        .map(|_| ())
        .map_err(|e| ApiError::bad_request("webhook_invalid", e))
}

/// Refuses an upload of `incoming` bytes when the disk would be left with less than the floor.
pub(crate) fn check_disk(state: &AppState, incoming: u64) -> Result<(), ApiError> {
    let free = fs4::available_space(&state.data_dir).map_err(|e| ApiError::internal("reading free disk space", e))?;
    if free < state.limits.min_free_bytes.saturating_add(incoming) {
        return Err(ApiError::InsufficientStorage(format!(
            "the server's disk has {free} bytes free; it keeps {} free and this upload needs {incoming}",
            state.limits.min_free_bytes
        )));
    }
    Ok(())
}

pub(crate) fn job_response(status: StatusCode, job: Job) -> Result<Response, ApiError> {
    let location = HeaderValue::from_str(&format!("/api/v1/jobs/{}", job.id))
        .map_err(|e| ApiError::internal("location header", e))?;
    Ok((status, [(header::LOCATION, location)], Json(JobResource { job, artifacts: None })).into_response())
}

/// Create a job from a scan archive: multipart (`archive` file part, optional `config` JSON part
/// and `webhook_url` part) or a raw body (`Content-Type: application/zip` or
/// `application/octet-stream`). The archive is validated before the job is queued; every problem
/// is listed in the error. With an `Idempotency-Key` header, a retried request answers with the
/// job the first one created (200) instead of creating another.
#[utoipa::path(post, path = "/api/v1/jobs", tag = "jobs",
    request_body(content = JobForm, content_type = "multipart/form-data", description = "multipart with an `archive` file part and optional `config` (JSON) and `webhook_url` parts; or the archive itself as the body with Content-Type application/zip"),
    params(("Idempotency-Key" = Option<String>, Header, description = "makes retries of this request safe")),
    responses(
        (status = 202, description = "queued", body = JobResource, headers(("Location" = String, description = "the job's URL"))),
        (status = 200, description = "the job an earlier request with the same Idempotency-Key created", body = JobResource),
        (status = 400, description = "malformed request, configuration or webhook URL", body = ErrorBody),
        (status = 401, description = "no valid token", body = ErrorBody),
        (status = 413, description = "upload or archive too large", body = ErrorBody),
        (status = 415, description = "unsupported content type", body = ErrorBody),
        (status = 422, description = "the archive is not valid", body = ErrorBody),
        (status = 507, description = "the server's disk is too full", body = ErrorBody),
    ))]
async fn create_job(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    headers: HeaderMap,
    request: Request,
) -> Result<Response, ApiError> {
    let idempotency_key = match headers.get("idempotency-key") {
        None => None,
        Some(v) => {
            let key = v.to_str().ok().filter(|k| !k.is_empty() && k.len() <= MAX_IDEMPOTENCY_KEY).ok_or_else(|| {
                ApiError::bad_request(
                    "idempotency_key_invalid",
                    format!("Idempotency-Key must be 1–{MAX_IDEMPOTENCY_KEY} visible ASCII characters"),
                )
            })?;
            if let Some(job) = state.queue.find_by_idempotency_key(&tenant, key).await? {
                // Answered without the body; read it off so the client gets the answer.
                super::upload::discard(request.into_body().into_data_stream()).await;
                return job_response(StatusCode::OK, job);
            }
            Some(key.to_string())
        }
    };
    let declared =
        headers.get(header::CONTENT_LENGTH).and_then(|v| v.to_str().ok()).and_then(|v| v.parse::<u64>().ok());
    let early = match declared.filter(|&l| l > state.limits.max_upload_bytes) {
        Some(len) => Err(ApiError::TooLarge {
            message: format!(
                "the upload ({len} bytes) is larger than the server's limit of {} bytes",
                state.limits.max_upload_bytes
            ),
            details: vec![],
        }),
        None => check_disk(&state, declared.unwrap_or(0)),
    };
    if let Err(e) = early {
        super::upload::discard(request.into_body().into_data_stream()).await;
        return Err(e);
    }
    let content_type =
        headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("").to_ascii_lowercase();
    let max = state.limits.max_upload_bytes;
    let mut submission = if content_type.starts_with("multipart/form-data") {
        read_multipart(&state, request, max).await?
    } else if ["application/zip", "application/octet-stream", "application/x-zip-compressed"]
        .iter()
        .any(|t| content_type.starts_with(t))
    {
        let path = state.store.incoming_path()?;
        let archive = stream_to_file(request.into_body().into_data_stream(), path, max).await?;
        let input_name = headers.get("x-filename").and_then(|v| v.to_str().ok()).map(str::to_string);
        Submission { archive, config: None, input_name, webhook_url: None, idempotency_key: None }
    } else {
        return Err(ApiError::UnsupportedMediaType(format!(
            "content type {content_type:?} is not accepted; send multipart/form-data with an `archive` part, or application/zip"
        )));
    };
    submission.idempotency_key = idempotency_key;
    let (status, job) = accept(&state, &tenant, submission).await?;
    job_response(status, job)
}

async fn read_multipart(state: &AppState, request: Request, max: u64) -> Result<Submission, ApiError> {
    let bad = |e: axum::extract::multipart::MultipartError| {
        ApiError::bad_request("multipart_invalid", format!("malformed multipart body: {}", e.body_text()))
    };
    let mut multipart = Multipart::from_request(request, &())
        .await
        .map_err(|e| ApiError::bad_request("multipart_invalid", e.body_text()))?;
    let (mut archive, mut config, mut webhook_url, mut input_name) = (None, None, None, None);
    while let Some(field) = multipart.next_field().await.map_err(bad)? {
        let field_name = field.name().unwrap_or("").to_string();
        match field_name.as_str() {
            "archive" if archive.is_none() => {
                input_name = field.file_name().map(str::to_string);
                archive = Some(stream_to_file(field, state.store.incoming_path()?, max).await?);
            }
            name @ ("config" | "webhook_url") => {
                let text = field.text().await.map_err(bad)?;
                if text.len() > MAX_CONFIG_BYTES {
                    return Err(ApiError::TooLarge {
                        message: format!("the {name} part is larger than {MAX_CONFIG_BYTES} bytes"),
                        details: vec![],
                    });
                }
                let slot = if name == "config" { &mut config } else { &mut webhook_url };
                if slot.replace(text).is_some() {
                    return Err(ApiError::bad_request(
                        "multipart_invalid",
                        format!("the multipart field {name:?} appears twice"),
                    ));
                }
            }
            other => {
                return Err(ApiError::bad_request(
                    "multipart_invalid",
                    format!(
                        "unexpected multipart field {other:?}; expected `archive`, and optionally `config` and `webhook_url`, each once"
                    ),
                ));
            }
        }
    }
    let archive = archive
        .ok_or_else(|| ApiError::bad_request("archive_missing", "the multipart body has no `archive` file part"))?;
    Ok(Submission { archive, config, input_name, webhook_url, idempotency_key: None })
}

/// List jobs, newest first.
#[utoipa::path(get, path = "/api/v1/jobs", tag = "jobs", params(ListQuery),
    responses((status = 200, body = JobList), (status = 400, body = ErrorBody), (status = 401, body = ErrorBody)))]
async fn list_jobs(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    ApiQuery(q): ApiQuery<ListQuery>,
) -> Result<Json<JobList>, ApiError> {
    let job_state = match q.state.as_deref() {
        None => None,
        Some(s) => Some(JobState::parse(s).ok_or_else(|| {
            ApiError::bad_request(
                "query_invalid",
                format!("unknown state {s:?}; expected queued, running, retrying, succeeded, failed or cancelled"),
            )
        })?),
    };
    let limit = q.limit.unwrap_or(50);
    if !(1..=200).contains(&limit) {
        return Err(ApiError::bad_request("query_invalid", format!("limit {limit} is out of range; expected 1–200")));
    }
    let filter = ListFilter { tenant: Some(tenant), state: job_state, limit, before: q.cursor };
    let jobs = state.queue.list(&filter).await?;
    let next_cursor = (jobs.len() == limit as usize).then(|| jobs.last().map(|j| j.id.clone())).flatten();
    Ok(Json(JobList { jobs: jobs.into_iter().map(|job| JobResource { job, artifacts: None }).collect(), next_cursor }))
}

/// The tenant's job, or 404 (also for another tenant's job: its existence is not revealed).
pub(crate) async fn find_job(state: &AppState, tenant: &str, id: &str) -> Result<Job, ApiError> {
    match state.queue.get(id).await? {
        Some(job) if job.tenant == tenant => Ok(job),
        _ => Err(ApiError::NotFound(format!("no job {id}"))),
    }
}

/// One job, with its artifacts once it succeeded.
#[utoipa::path(get, path = "/api/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, body = JobResource), (status = 401, body = ErrorBody), (status = 404, body = ErrorBody)))]
async fn get_job(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Json<JobResource>, ApiError> {
    let job = find_job(&state, &tenant, &id).await?;
    let artifacts = if job.state == JobState::Succeeded { Some(state.store.list(&id).await?) } else { None };
    Ok(Json(JobResource { job, artifacts }))
}

/// Cancel a queued or running job. A queued job ends at once; a running one stops within a
/// second or two, from inside the stage it is in.
#[utoipa::path(post, path = "/api/v1/jobs/{id}/cancel", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, body = JobResource), (status = 404, body = ErrorBody), (status = 409, description = "the job has already ended", body = ErrorBody)))]
async fn cancel_job(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Json<JobResource>, ApiError> {
    find_job(&state, &tenant, &id).await?;
    let job = state.queue.request_cancel(&id).await?;
    if job.state.is_terminal() {
        state.notifier.job_ended(job.clone());
    }
    Ok(Json(JobResource { job, artifacts: None }))
}

/// Put a failed or cancelled job back in the queue with a fresh set of attempts.
#[utoipa::path(post, path = "/api/v1/jobs/{id}/retry", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, body = JobResource), (status = 404, body = ErrorBody), (status = 409, description = "the job is not failed or cancelled", body = ErrorBody)))]
async fn retry_job(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Json<JobResource>, ApiError> {
    find_job(&state, &tenant, &id).await?;
    let job = state.queue.retry(&id).await?;
    state.wake.notify_one();
    Ok(Json(JobResource { job, artifacts: None }))
}

/// Delete a job that is not running, with its input and artifacts.
#[utoipa::path(delete, path = "/api/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 204, description = "deleted"), (status = 404, body = ErrorBody), (status = 409, description = "the job is running; cancel it first", body = ErrorBody)))]
async fn delete_job(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<StatusCode, ApiError> {
    find_job(&state, &tenant, &id).await?;
    state.queue.delete(&id).await?;
    state.store.delete_job(&id).await?;
    Ok(StatusCode::NO_CONTENT)
}

/// The job's metrics document (`metrics.json`): stage timings, point counts, accuracy.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/metrics", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, description = "the metrics document", body = Object), (status = 404, body = ErrorBody)))]
async fn get_metrics(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    find_job(&state, &tenant, &id).await?;
    let path = state
        .store
        .artifact_path(&id, "metrics.json")
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id} has no metrics yet")))?;
    let bytes = tokio::fs::read(&path).await.map_err(|e| ApiError::internal("reading metrics", e))?;
    Ok(([(header::CONTENT_TYPE, "application/json")], bytes).into_response())
}

/// The job's artifacts.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/artifacts", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, body = ArtifactList), (status = 404, body = ErrorBody)))]
async fn list_artifacts(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Json<ArtifactList>, ApiError> {
    find_job(&state, &tenant, &id).await?;
    Ok(Json(ArtifactList { artifacts: state.store.list(&id).await? }))
}

/// The webhook deliveries made for the job.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/deliveries", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, body = DeliveryList), (status = 404, body = ErrorBody)))]
async fn list_deliveries(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Json<DeliveryList>, ApiError> {
    find_job(&state, &tenant, &id).await?;
    Ok(Json(DeliveryList { deliveries: state.queue.deliveries(&id).await? }))
}

/// Download one artifact. Honours a single `Range: bytes=…` (206) and `If-None-Match` (304).
#[utoipa::path(get, path = "/api/v1/jobs/{id}/artifacts/{name}", tag = "jobs",
    params(("id" = String, Path, description = "job id"), ("name" = String, Path, description = "artifact name, e.g. fused.ply"),
           ("Range" = Option<String>, Header, description = "one byte range, e.g. bytes=0-1023")),
    responses((status = 200, description = "the file", content(("application/ply"), ("application/json"), ("model/gltf-binary"), ("application/vnd.laszip"), ("text/plain"), ("application/octet-stream"))),
              (status = 206, description = "the requested range", content(("application/ply"), ("application/json"), ("model/gltf-binary"), ("application/vnd.laszip"), ("text/plain"), ("application/octet-stream"))),
              (status = 304, description = "unchanged since the given ETag"),
              (status = 404, body = ErrorBody), (status = 416, body = ErrorBody)))]
async fn get_artifact(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path((id, name)): Path<(String, String)>,
    headers: HeaderMap,
) -> Result<Response, ApiError> {
    find_job(&state, &tenant, &id).await?;
    let path = state
        .store
        .artifact_path(&id, &name)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id} has no artifact {name:?}")))?;
    let mut file = tokio::fs::File::open(&path).await.map_err(|e| ApiError::internal("opening artifact", e))?;
    let meta = file.metadata().await.map_err(|e| ApiError::internal("reading artifact", e))?;
    let len = meta.len();
    let modified = meta
        .modified()
        .ok()
        .and_then(|t| t.duration_since(std::time::UNIX_EPOCH).ok())
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    // Artifacts are replaced as a whole, never edited: length and modification time identify a version.
    let etag = format!("\"{len:x}-{modified:x}\"");
    if headers
        .get(header::IF_NONE_MATCH)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|v| v.split(',').any(|t| t.trim() == etag || t.trim() == "*"))
    {
        return Ok((StatusCode::NOT_MODIFIED, [(header::ETAG, etag)]).into_response());
    }
    let range =
        headers.get(header::RANGE).and_then(|v| v.to_str().ok()).map(|r| parse_range(r, len)).transpose()?.flatten();
    let content_type = content_type_of(&name).to_string();
    let disposition = format!("attachment; filename=\"{name}\"");
    let common = [
        (header::CONTENT_TYPE, content_type),
        (header::ETAG, etag),
        (header::ACCEPT_RANGES, "bytes".to_string()),
        (header::CONTENT_DISPOSITION, disposition),
    ];
    match range {
        None => {
            let body = Body::from_stream(tokio_util::io::ReaderStream::new(file));
            Ok((StatusCode::OK, common, [(header::CONTENT_LENGTH, len.to_string())], body).into_response())
        }
        Some((start, end)) => {
            file.seek(std::io::SeekFrom::Start(start)).await.map_err(|e| ApiError::internal("seeking artifact", e))?;
            let body = Body::from_stream(tokio_util::io::ReaderStream::new(file.take(end - start + 1)));
            let headers = [
                (header::CONTENT_LENGTH, (end - start + 1).to_string()),
                (header::CONTENT_RANGE, format!("bytes {start}-{end}/{len}")),
            ];
            Ok((StatusCode::PARTIAL_CONTENT, common, headers, body).into_response())
        }
    }
}

/// One `bytes=` range as inclusive offsets; `None` for forms we serve whole (several ranges).
fn parse_range(header: &str, len: u64) -> Result<Option<(u64, u64)>, ApiError> {
    let unsatisfiable = || ApiError::RangeNotSatisfiable(format!("range {header:?} is outside the {len}-byte file"));
    let Some(spec) = header.strip_prefix("bytes=") else { return Ok(None) };
    if spec.contains(',') {
        return Ok(None);
    }
    let (a, b) = spec.split_once('-').ok_or_else(unsatisfiable)?;
    let (start, end) = match (a.trim(), b.trim()) {
        ("", suffix) => {
            let n: u64 = suffix.parse().map_err(|_| unsatisfiable())?;
            if n == 0 || len == 0 {
                return Err(unsatisfiable());
            }
            (len.saturating_sub(n), len - 1)
        }
        (start, "") => (start.parse().map_err(|_| unsatisfiable())?, len.saturating_sub(1)),
        (start, end) => (
            start.parse().map_err(|_| unsatisfiable())?,
            end.parse::<u64>().map_err(|_| unsatisfiable())?.min(len.saturating_sub(1)),
        ),
    };
    if start >= len || start > end {
        return Err(unsatisfiable());
    }
    Ok(Some((start, end)))
}

/// Server-sent events: a `job` event with the job resource whenever its state, stage or progress
/// changes, a `log` event per stage transition, and `end` when it reaches a terminal state.
/// Read from the queue, so it follows jobs run by any worker process.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/events", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, description = "an event stream", content_type = "text/event-stream"), (status = 404, body = ErrorBody)))]
async fn job_events(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    find_job(&state, &tenant, &id).await?;
    let stream = futures_util::stream::unfold(
        (state, id, None::<String>, None::<String>, false),
        |(state, id, last, last_stage, done)| async move {
            if done {
                return None;
            }
            loop {
                let job = match state.queue.get(&id).await {
                    Ok(Some(job)) => job,
                    _ => {
                        return Some((
                            Ok::<_, std::convert::Infallible>(vec![
                                Event::default().event("end").data("{\"state\":\"deleted\"}"),
                            ]),
                            (state, id, last, last_stage, true),
                        ));
                    }
                };
                let body = serde_json::to_string(&job).unwrap_or_default();
                let snapshot = format!("{:?}|{:?}|{:.3}", job.state, job.stage, job.progress);
                if last.as_deref() != Some(snapshot.as_str()) {
                    let mut events = Vec::new();
                    if job.stage != last_stage && job.stage.is_some() {
                        events.push(Event::default().event("log").data(format!(
                            "stage {} (attempt {})",
                            job.stage.clone().unwrap_or_default(),
                            job.attempt
                        )));
                    }
                    events.push(Event::default().event("job").data(body.clone()));
                    let terminal = job.state.is_terminal();
                    if terminal {
                        events.push(Event::default().event("end").data(body));
                    }
                    return Some((Ok(events), (state, id, Some(snapshot), job.stage, terminal)));
                }
                tokio::time::sleep(Duration::from_millis(250)).await;
            }
        },
    );
    let flat = futures_util::StreamExt::flat_map(stream, |batch| {
        futures_util::stream::iter(batch.unwrap_or_default().into_iter().map(Ok::<_, std::convert::Infallible>))
    });
    Ok(Sse::new(flat).keep_alive(KeepAlive::default()).into_response())
}

fn content_type_of(name: &str) -> &'static str {
    match name.rsplit('.').next().unwrap_or("") {
        "json" => "application/json",
        "txt" => "text/plain; charset=utf-8",
        "glb" => "model/gltf-binary",
        "ply" => "application/ply",
        "laz" => "application/vnd.laszip",
        _ => "application/octet-stream",
    }
}

#[cfg(test)]
mod tests {
    use super::parse_range;

    #[test]
    fn ranges() {
        assert_eq!(parse_range("bytes=0-9", 100).ok().flatten(), Some((0, 9)));
        assert_eq!(parse_range("bytes=90-", 100).ok().flatten(), Some((90, 99)));
        assert_eq!(parse_range("bytes=-10", 100).ok().flatten(), Some((90, 99)));
        assert_eq!(parse_range("bytes=95-200", 100).ok().flatten(), Some((95, 99)));
        assert_eq!(parse_range("bytes=0-1,5-6", 100).ok().flatten(), None);
        assert!(parse_range("bytes=100-", 100).is_err());
        assert!(parse_range("bytes=5-2", 100).is_err());
        assert!(parse_range("bytes=x-", 100).is_err());
    }
}
