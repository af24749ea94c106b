//! The one error type of the HTTP layer. Each variant documents its status; internal details
//! are logged here, once, and never sent to the client.

use axum::Json;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use scanforge_formats::{FormatError, Problem};
use serde::Serialize;

#[derive(Debug, thiserror::Error)]
pub enum ApiError {
    /// 400: the request itself is malformed (bad multipart, unknown field, bad query).
    #[error("{message}")]
    BadRequest { code: &'static str, message: String },
    /// 404: no such job or artifact (for this tenant).
    #[error("{0}")]
    NotFound(String),
    /// 413: the upload is larger than the server accepts, or decompresses beyond the limits.
    #[error("{message}")]
    TooLarge { message: String, details: Vec<Problem> },
    /// 415: the body's content type is not one we take.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// 422: the archive or configuration was read but is not valid; every problem is listed.
    #[error("{message}")]
    Invalid { code: &'static str, message: String, details: Vec<Problem> },
    /// 500: our fault; logged with its cause, answered without it.
    #[error("internal error: {0}")]
    Internal(String),
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct ErrorBody {
    pub error: ErrorDetail,
}

#[derive(Serialize, utoipa::ToSchema)]
pub struct ErrorDetail {
    /// Stable machine-readable code, e.g. `archive_invalid`.
    pub code: String,
    pub message: String,
    /// One entry per problem: `{file, at, message}`.
    #[schema(value_type = Vec<Object>)]
    pub details: Vec<Problem>,
}

impl ApiError {
    pub fn internal(context: &str, e: impl std::fmt::Display) -> Self {
        ApiError::Internal(format!("{context}: {e}"))
    }

    pub fn bad_request(code: &'static str, message: impl Into<String>) -> Self {
        ApiError::BadRequest { code, message: message.into() }
    }

    /// Maps an archive problem: the user's problems become 4xx, our I/O failures 500.
    pub fn from_archive(e: FormatError) -> Self {
        match e {
            FormatError::Invalid(details) => ApiError::Invalid {
                code: "archive_invalid",
                message: format!("the archive is not valid: {}", FormatError::Invalid(details.clone())),
                details,
            },
            FormatError::TooLarge(p) => ApiError::TooLarge { message: p.to_string(), details: vec![p] },
            io @ FormatError::Io { .. } => ApiError::internal("reading the upload", io),
        }
    }
}

impl IntoResponse for ApiError {
    fn into_response(self) -> Response {
        let (status, code, details) = match &self {
            ApiError::BadRequest { code, .. } => (StatusCode::BAD_REQUEST, *code, vec![]),
            ApiError::NotFound(_) => (StatusCode::NOT_FOUND, "not_found", vec![]),
            ApiError::TooLarge { details, .. } => (StatusCode::PAYLOAD_TOO_LARGE, "too_large", details.clone()),
            ApiError::UnsupportedMediaType(_) => (StatusCode::UNSUPPORTED_MEDIA_TYPE, "unsupported_media_type", vec![]),
            ApiError::Invalid { code, details, .. } => (StatusCode::UNPROCESSABLE_ENTITY, *code, details.clone()),
            ApiError::Internal(cause) => {
                tracing::error!(%cause, "request failed");
                let body = ErrorBody {
                    error: ErrorDetail {
                        code: "internal".into(),
                        message: "internal error; see the server log".into(),
                        details: vec![],
                    },
                };
                return (StatusCode::INTERNAL_SERVER_ERROR, Json(body)).into_response();
            }
        };
        let body = ErrorBody { error: ErrorDetail { code: code.into(), message: self.to_string(), details } };
        (status, Json(body)).into_response()
    }
}

impl From<scanforge_worker::QueueError> for ApiError {
    fn from(e: scanforge_worker::QueueError) -> Self {
        ApiError::internal("job queue", e)
    }
}

impl From<scanforge_worker::StoreError> for ApiError {
    fn from(e: scanforge_worker::StoreError) -> Self {
        match e {
            scanforge_worker::StoreError::InvalidName(name) => {
                ApiError::NotFound(format!("no such job or artifact {name:?}"))
            }
            other => ApiError::internal("artifact store", other),
        }
    }
}
