//! `/api/v1/uploads`: resumable uploads for archives too large to send in one request. Create an
//! upload with its total size, `PUT` byte ranges in order (`Content-Range: bytes a-b/total`; a
//! range may start before what was received, so a retried chunk is idempotent), then commit it
//! into a job, validated like a direct upload.

use super::jobs::{Submission, accept, check_config, check_disk, check_webhook, job_response};
use super::upload::IncomingFile;
use crate::AppState;
use crate::auth::Tenant;
use crate::error::{ApiError, ApiJson, ErrorBody};
use axum::Json;
use axum::extract::{Path, Request, State};
use axum::http::{HeaderMap, StatusCode, header};
use axum::response::Response;
use futures_util::StreamExt;
use scanforge_worker::uploads::Upload;
use serde::Deserialize;
use tokio::io::{AsyncSeekExt, AsyncWriteExt};
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

pub fn router() -> OpenApiRouter<AppState> {
    let chunks =
        OpenApiRouter::new().routes(routes!(put_range, get_upload)).layer(axum::extract::DefaultBodyLimit::disable());
    OpenApiRouter::new().routes(routes!(create_upload)).merge(chunks).routes(routes!(commit_upload))
}

/// The largest size a client may announce (2^53 − 1, exact in every JSON parser); the server's
/// own upload limit is usually far below and answers 413.
const MAX_TOTAL_BYTES: u64 = (1 << 53) - 1;

#[derive(Deserialize, utoipa::ToSchema)]
#[serde(deny_unknown_fields)]
pub struct CreateUpload {
    /// The archive's size in bytes.
    #[schema(minimum = 1, maximum = 9007199254740991_u64)]
    pub total_bytes: u64,
    pub file_name: Option<String>,
    /// The job's pipeline configuration.
    #[schema(value_type = Option<Object>)]
    pub config: Option<serde_json::Value>,
    pub webhook_url: Option<String>,
}

/// Start a resumable upload.
#[utoipa::path(post, path = "/api/v1/uploads", tag = "uploads", request_body = CreateUpload,
    responses((status = 201, body = Upload), (status = 400, body = ErrorBody), (status = 413, body = ErrorBody), (status = 415, description = "the body is not JSON", body = ErrorBody), (status = 507, body = ErrorBody)))]
async fn create_upload(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    ApiJson(req): ApiJson<CreateUpload>,
) -> Result<(StatusCode, Json<Upload>), ApiError> {
    if req.total_bytes == 0 || req.total_bytes > MAX_TOTAL_BYTES {
        return Err(ApiError::bad_request(
            "total_bytes_invalid",
            format!("total_bytes must be from 1 to {MAX_TOTAL_BYTES}"),
        ));
    }
    if req.total_bytes > state.limits.max_upload_bytes {
        return Err(ApiError::TooLarge {
            message: format!(
                "total_bytes {} is larger than the server's limit of {} bytes",
                req.total_bytes, state.limits.max_upload_bytes
            ),
            details: vec![],
        });
    }
    check_disk(&state, req.total_bytes)?;
    if state.uploads.open_count(&tenant).await? >= state.limits.max_open_uploads as u64 {
        return Err(ApiError::bad_request(
            "too_many_uploads",
            format!("{} uploads are already open; commit or let them expire", state.limits.max_open_uploads),
        ));
    }
    // Checked now, not at commit: a client should not send gigabytes to learn its config is wrong.
    let mut config = req.config.unwrap_or_else(|| serde_json::json!({}));
    check_config(&config)?;
    if let Some(url) = req.webhook_url {
        check_webhook(&state, &url).await?;
        if let Some(obj) = config.as_object_mut() {
            obj.insert("webhook_url".into(), url.into());
        }
    }
    let upload = state.uploads.create(&tenant, req.total_bytes, req.file_name.as_deref(), &config).await?;
    let path = state.store.upload_path(&upload.id)?;
    let file = tokio::fs::File::create(&path).await.map_err(|e| ApiError::internal("creating the upload file", e))?;
    file.set_len(0).await.map_err(|e| ApiError::internal("creating the upload file", e))?;
    Ok((StatusCode::CREATED, Json(upload)))
}

async fn find(state: &AppState, tenant: &str, id: &str) -> Result<Upload, ApiError> {
    state.uploads.get(tenant, id).await?.ok_or_else(|| ApiError::NotFound(format!("no upload {id}")))
}

/// How far an upload got.
#[utoipa::path(get, path = "/api/v1/uploads/{id}", tag = "uploads", params(("id" = String, Path, description = "upload id")),
    responses((status = 200, body = Upload), (status = 404, body = ErrorBody)))]
async fn get_upload(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Json<Upload>, ApiError> {
    Ok(Json(find(&state, &tenant, &id).await?))
}

/// Send one byte range of the archive.
#[utoipa::path(put, path = "/api/v1/uploads/{id}", tag = "uploads",
    params(("id" = String, Path, description = "upload id"), ("Content-Range" = String, Header, description = "bytes START-END/TOTAL (END inclusive)")),
    request_body(content = Vec<u8>, content_type = "application/octet-stream"),
    responses((status = 200, body = Upload), (status = 400, body = ErrorBody), (status = 404, body = ErrorBody), (status = 409, description = "the range starts past what was received", body = ErrorBody)))]
async fn put_range(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
    headers: HeaderMap,
    request: Request,
) -> Result<Json<Upload>, ApiError> {
    let upload = find(&state, &tenant, &id).await?;
    let range = headers.get(header::CONTENT_RANGE).and_then(|v| v.to_str().ok()).unwrap_or("");
    let (start, end) = parse_content_range(range, upload.total_bytes)?;
    if start > upload.received {
        return Err(ApiError::Conflict(format!(
            "the range starts at byte {start}, but only {} bytes were received; resume from there",
            upload.received
        )));
    }
    let path = state.store.upload_path(&id)?;
    let mut file = tokio::fs::OpenOptions::new()
        .write(true)
        .open(&path)
        .await
        .map_err(|e| ApiError::internal("opening the upload", e))?;
    file.seek(std::io::SeekFrom::Start(start)).await.map_err(|e| ApiError::internal("seeking the upload", e))?;
    let expected = end - start + 1;
    let mut written = 0u64;
    let mut body = request.into_body().into_data_stream();
    while let Some(chunk) = body.next().await {
        let chunk = chunk
            .map_err(|e| ApiError::bad_request("upload_interrupted", format!("the range was interrupted: {e}")))?;
        written += chunk.len() as u64;
        if written > expected {
            return Err(ApiError::bad_request(
                "range_mismatch",
                format!("the body is longer than the {expected} bytes of Content-Range {range:?}"),
            ));
        }
        file.write_all(&chunk).await.map_err(|e| ApiError::internal("writing the upload", e))?;
    }
    if written != expected {
        return Err(ApiError::bad_request(
            "range_mismatch",
            format!("the body has {written} bytes; Content-Range {range:?} says {expected}"),
        ));
    }
    file.sync_data().await.map_err(|e| ApiError::internal("syncing the upload", e))?;
    state.uploads.advance(&id, end + 1).await?;
    Ok(Json(find(&state, &tenant, &id).await?))
}

/// `bytes START-END/TOTAL` with END inclusive and TOTAL the upload's size.
fn parse_content_range(header: &str, total: u64) -> Result<(u64, u64), ApiError> {
    let bad = || {
        ApiError::bad_request(
            "range_invalid",
            format!("Content-Range must be `bytes START-END/{total}`, got {header:?}"),
        )
    };
    let spec = header.strip_prefix("bytes ").ok_or_else(bad)?;
    let (range, size) = spec.split_once('/').ok_or_else(bad)?;
    let (a, b) = range.split_once('-').ok_or_else(bad)?;
    let (start, end, size): (u64, u64, u64) =
        (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?, size.parse().map_err(|_| bad())?);
    if size != total || start > end || end >= total {
        return Err(bad());
    }
    Ok((start, end))
}

/// Turn a complete upload into a job.
#[utoipa::path(post, path = "/api/v1/uploads/{id}/commit", tag = "uploads", params(("id" = String, Path, description = "upload id")),
    responses((status = 202, body = crate::http::jobs::JobResource), (status = 404, body = ErrorBody), (status = 409, description = "bytes are missing", body = ErrorBody), (status = 422, body = ErrorBody)))]
async fn commit_upload(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(id): Path<String>,
) -> Result<Response, ApiError> {
    let upload = find(&state, &tenant, &id).await?;
    if upload.received < upload.total_bytes {
        return Err(ApiError::Conflict(format!(
            "only {} of {} bytes were received",
            upload.received, upload.total_bytes
        )));
    }
    // Move the bytes out of the upload area first: from here on the job path owns them.
    let path = state.store.incoming_path()?;
    tokio::fs::rename(state.store.upload_path(&id)?, &path)
        .await
        .map_err(|e| ApiError::internal("taking the upload", e))?;
    state.uploads.remove(&id).await?;
    let archive = IncomingFile::adopt(path, upload.total_bytes);
    let config = Some(upload.config.to_string());
    let (status, job) = accept(
        &state,
        &tenant,
        Submission { archive, config, input_name: upload.file_name, webhook_url: None, idempotency_key: None },
    )
    .await?;
    job_response(status, job)
}

/// Deletes uploads not touched since `before_ms`; returns how many.
pub async fn expire(state: &AppState, before_ms: i64) -> anyhow::Result<usize> {
    let stale = state.uploads.stale(before_ms).await?;
    for id in &stale {
        let _ = tokio::fs::remove_file(state.store.upload_path(id)?).await;
        state.uploads.remove(id).await?;
    }
    Ok(stale.len())
}
