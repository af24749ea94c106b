//! `/api/v1/jobs`: create a job from an uploaded archive, list and read jobs, their metrics and
//! artifacts.

use super::upload::{IncomingFile, stream_to_file};
use crate::AppState;
use crate::error::{ApiError, ErrorBody};
use axum::Json;
use axum::body::Body;
use axum::extract::{FromRequest, Multipart, Path, Query, Request, State};
use axum::http::{HeaderMap, HeaderValue, StatusCode, header};
use axum::response::{IntoResponse, Response};
use scanforge_formats::{LoadMode, load_survey};
use scanforge_pipeline::PipelineConfig;
use scanforge_worker::{ArtifactInfo, Job, JobState, ListFilter, NewJob};
use serde::{Deserialize, Serialize};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

/// The tenant of every job until tokens arrive (the service issue).
const LOCAL_TENANT: &str = "local";
const MAX_CONFIG_BYTES: usize = 1 << 20;

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new()
        .routes(routes!(create_job, list_jobs))
        .routes(routes!(get_job))
        .routes(routes!(get_metrics))
        .routes(routes!(list_artifacts))
        .routes(routes!(get_artifact))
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

#[derive(Deserialize, utoipa::IntoParams)]
pub struct ListQuery {
    /// Only jobs in this state.
    pub state: Option<String>,
    /// Page size, 1–200 (default 50).
    pub limit: Option<u32>,
    /// `next_cursor` of the previous page.
    pub cursor: Option<String>,
}

/// Create a job from a scan archive: multipart (`archive` file part, optional `config` JSON part)
/// or a raw body (`Content-Type: application/zip` or `application/octet-stream`). The archive is
/// validated before the job is queued; every problem is listed in the error.
#[utoipa::path(post, path = "/api/v1/jobs", tag = "jobs",
    request_body(content = Vec<u8>, content_type = "multipart/form-data", description = "multipart with an `archive` file part and an optional `config` JSON part; or the archive itself as the body with Content-Type application/zip"),
    responses(
        (status = 202, description = "queued", body = JobResource, headers(("Location" = String, description = "the job's URL"))),
        (status = 400, description = "malformed request or configuration", body = ErrorBody),
        (status = 413, description = "upload or archive too large", body = ErrorBody),
        (status = 415, description = "unsupported content type", body = ErrorBody),
        (status = 422, description = "the archive is not valid", body = ErrorBody),
    ))]
async fn create_job(State(state): State<AppState>, headers: HeaderMap, request: Request) -> Result<Response, ApiError> {
    let content_type =
        headers.get(header::CONTENT_TYPE).and_then(|v| v.to_str().ok()).unwrap_or("").to_ascii_lowercase();
    let max = state.limits.max_upload_bytes;
    let (archive, config_text, input_name) = if content_type.starts_with("multipart/form-data") {
        read_multipart(&state, request, max).await?
    } else if ["application/zip", "application/octet-stream", "application/x-zip-compressed"]
        .iter()
        .any(|t| content_type.starts_with(t))
    {
        let path = state.store.incoming_path()?;
        let file = stream_to_file(request.into_body().into_data_stream(), path, max).await?;
        let name = headers.get("x-filename").and_then(|v| v.to_str().ok()).map(str::to_string);
        (file, None, name)
    } else {
        return Err(ApiError::UnsupportedMediaType(format!(
            "content type {content_type:?} is not accepted; send multipart/form-data with an `archive` part, or application/zip"
        )));
    };

    let config = match config_text.as_deref().map(str::trim).filter(|t| !t.is_empty()) {
        None => serde_json::json!({}),
        Some(text) => {
            PipelineConfig::from_json(text).map_err(|e| ApiError::bad_request("config_invalid", e.to_string()))?;
            serde_json::from_str(text).map_err(|e| ApiError::bad_request("config_invalid", e.to_string()))?
        }
    };

    let path = archive.path().to_path_buf();
    let limits = state.limits.archive;
    tokio::task::spawn_blocking(move || load_survey(&path, &limits, LoadMode::Validate))
        .await
        .map_err(|e| ApiError::internal("validating the archive", e))?
        .map_err(ApiError::from_archive)?;

    let id = uuid::Uuid::now_v7().to_string();
    state.store.put_input(&id, archive.path()).await?;
    let bytes = archive.bytes;
    archive.accepted();
    let job = state
        .queue
        .enqueue(NewJob {
            id: id.clone(),
            tenant: LOCAL_TENANT.into(),
            config,
            input_name,
            input_bytes: bytes,
            max_attempts: state.limits.max_attempts,
        })
        .await?;
    state.wake.notify_one();
    tracing::info!(job = %id, bytes, "job queued");
    let location =
        HeaderValue::from_str(&format!("/api/v1/jobs/{id}")).map_err(|e| ApiError::internal("location header", e))?;
    Ok((StatusCode::ACCEPTED, [(header::LOCATION, location)], Json(JobResource { job, artifacts: None }))
        .into_response())
}

async fn read_multipart(
    state: &AppState,
    request: Request,
    max: u64,
) -> Result<(IncomingFile, Option<String>, Option<String>), ApiError> {
    let bad = |e: axum::extract::multipart::MultipartError| {
        ApiError::bad_request("multipart_invalid", format!("malformed multipart body: {}", e.body_text()))
    };
    let mut multipart = Multipart::from_request(request, &())
        .await
        .map_err(|e| ApiError::bad_request("multipart_invalid", e.body_text()))?;
    let mut archive = None;
    let mut config = None;
    let mut name = None;
    while let Some(field) = multipart.next_field().await.map_err(bad)? {
        match field.name().unwrap_or("") {
            "archive" if archive.is_none() => {
                name = field.file_name().map(str::to_string);
                archive = Some(stream_to_file(field, state.store.incoming_path()?, max).await?);
            }
            "config" if config.is_none() => {
                let text = field.text().await.map_err(bad)?;
                if text.len() > MAX_CONFIG_BYTES {
                    return Err(ApiError::TooLarge {
                        message: format!("the config part is larger than {MAX_CONFIG_BYTES} bytes"),
                        details: vec![],
                    });
                }
                config = Some(text);
            }
            other => {
                return Err(ApiError::bad_request(
                    "multipart_invalid",
                    format!(
                        "unexpected multipart field {other:?}; expected `archive` and optionally `config` (each once)"
                    ),
                ));
            }
        }
    }
    let archive = archive
        .ok_or_else(|| ApiError::bad_request("archive_missing", "the multipart body has no `archive` file part"))?;
    Ok((archive, config, name))
}

/// List jobs, newest first.
#[utoipa::path(get, path = "/api/v1/jobs", tag = "jobs", params(ListQuery),
    responses((status = 200, body = JobList), (status = 400, body = ErrorBody)))]
async fn list_jobs(State(state): State<AppState>, Query(q): Query<ListQuery>) -> Result<Json<JobList>, ApiError> {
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
    let filter = ListFilter { tenant: Some(LOCAL_TENANT.into()), state: job_state, limit, before: q.cursor };
    let jobs = state.queue.list(&filter).await?;
    let next_cursor = (jobs.len() == limit as usize).then(|| jobs.last().map(|j| j.id.clone())).flatten();
    Ok(Json(JobList { jobs: jobs.into_iter().map(|job| JobResource { job, artifacts: None }).collect(), next_cursor }))
}

async fn find_job(state: &AppState, id: &str) -> Result<Job, ApiError> {
    match state.queue.get(id).await? {
        Some(job) if job.tenant == LOCAL_TENANT => Ok(job),
        _ => Err(ApiError::NotFound(format!("no job {id}"))),
    }
}

/// One job, with its artifacts once it succeeded.
#[utoipa::path(get, path = "/api/v1/jobs/{id}", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, body = JobResource), (status = 404, body = ErrorBody)))]
async fn get_job(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<JobResource>, ApiError> {
    let job = find_job(&state, &id).await?;
    let artifacts = if job.state == JobState::Succeeded { Some(state.store.list(&id).await?) } else { None };
    Ok(Json(JobResource { job, artifacts }))
}

/// The job's metrics document (`metrics.json`): stage timings, point counts, accuracy.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/metrics", tag = "jobs", params(("id" = String, Path, description = "job id")),
    responses((status = 200, description = "the metrics document", content_type = "application/json"), (status = 404, body = ErrorBody)))]
async fn get_metrics(State(state): State<AppState>, Path(id): Path<String>) -> Result<Response, ApiError> {
    find_job(&state, &id).await?;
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
async fn list_artifacts(State(state): State<AppState>, Path(id): Path<String>) -> Result<Json<ArtifactList>, ApiError> {
    find_job(&state, &id).await?;
    Ok(Json(ArtifactList { artifacts: state.store.list(&id).await? }))
}

/// Download one artifact.
#[utoipa::path(get, path = "/api/v1/jobs/{id}/artifacts/{name}", tag = "jobs",
    params(("id" = String, Path, description = "job id"), ("name" = String, Path, description = "artifact name, e.g. fused.ply")),
    responses((status = 200, description = "the file", content_type = "application/octet-stream"), (status = 404, body = ErrorBody)))]
async fn get_artifact(
    State(state): State<AppState>,
    Path((id, name)): Path<(String, String)>,
) -> Result<Response, ApiError> {
    find_job(&state, &id).await?;
    let path = state
        .store
        .artifact_path(&id, &name)
        .await?
        .ok_or_else(|| ApiError::NotFound(format!("job {id} has no artifact {name:?}")))?;
    let file = tokio::fs::File::open(&path).await.map_err(|e| ApiError::internal("opening artifact", e))?;
    let len = file.metadata().await.map_err(|e| ApiError::internal("reading artifact", e))?.len();
    let body = Body::from_stream(tokio_util::io::ReaderStream::new(file));
    let disposition = format!("attachment; filename=\"{name}\"");
    Ok((
        [
            (header::CONTENT_TYPE, content_type_of(&name).to_string()),
            (header::CONTENT_LENGTH, len.to_string()),
            (header::CONTENT_DISPOSITION, disposition),
        ],
        body,
    )
        .into_response())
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
