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
    /// 401: no token, or a token that is unknown or revoked.
    #[error("{0}")]
    Unauthorized(String),
    /// 404: no such job or artifact (for this tenant).
    #[error("{0}")]
    NotFound(String),
    /// 409: the job's state does not allow the operation.
    #[error("{0}")]
    Conflict(String),
    /// 413: the upload is larger than the server accepts, or decompresses beyond the limits.
    #[error("{message}")]
    TooLarge { message: String, details: Vec<Problem> },
    /// 415: the body's content type is not one we take.
    #[error("{0}")]
    UnsupportedMediaType(String),
    /// 422: the archive or configuration was read but is not valid; every problem is listed.
    #[error("{message}")]
    Invalid { code: &'static str, message: String, details: Vec<Problem> },
    /// 416: a `Range` outside the file.
    #[error("{0}")]
    RangeNotSatisfiable(String),
    /// 503: not ready (database or disk).
    #[error("{0}")]
    Unavailable(String),
    /// 507: the disk is too full to accept the upload safely.
    #[error("{0}")]
    InsufficientStorage(String),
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
            ApiError::Unauthorized(_) => {
                let body = ErrorBody {
                    error: ErrorDetail { code: "unauthorized".into(), message: self.to_string(), details: vec![] },
                };
                return (StatusCode::UNAUTHORIZED, [(axum::http::header::WWW_AUTHENTICATE, "Bearer")], Json(body))
                    .into_response();
            }
            ApiError::NotFound(_) => (StatusCode::NOT_FOUND, "not_found", vec![]),
            ApiError::Conflict(_) => (StatusCode::CONFLICT, "conflict", vec![]),
            ApiError::RangeNotSatisfiable(_) => (StatusCode::RANGE_NOT_SATISFIABLE, "range_not_satisfiable", vec![]),
            ApiError::Unavailable(_) => (StatusCode::SERVICE_UNAVAILABLE, "unavailable", vec![]),
            ApiError::InsufficientStorage(_) => (StatusCode::INSUFFICIENT_STORAGE, "insufficient_storage", vec![]),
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
        use scanforge_worker::QueueError as Q;
        match e {
            Q::NotFound(id) => ApiError::NotFound(format!("no job {id}")),
            e @ Q::Conflict { .. } => ApiError::Conflict(e.to_string()),
            other => ApiError::internal("job queue", other),
        }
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

/// `Json<T>` whose rejections are `ApiError`s (axum's own answer in plain text).
pub struct ApiJson<T>(pub T);

impl<T: serde::de::DeserializeOwned, S: Send + Sync> axum::extract::FromRequest<S> for ApiJson<T> {
    type Rejection = ApiError;

    async fn from_request(req: axum::extract::Request, state: &S) -> Result<Self, Self::Rejection> {
        match Json::<T>::from_request(req, state).await {
            Ok(Json(value)) => Ok(ApiJson(value)),
            Err(rejection) if rejection.status() == StatusCode::PAYLOAD_TOO_LARGE => Err(ApiError::TooLarge {
                message: "the request body is larger than this route accepts".into(),
                details: vec![],
            }),
            Err(rejection) if rejection.status() == StatusCode::UNSUPPORTED_MEDIA_TYPE => {
                Err(ApiError::UnsupportedMediaType("send the body as application/json".into()))
            }
            Err(rejection) => Err(ApiError::bad_request("body_invalid", rejection.body_text())),
        }
    }
}

/// `Query<T>` whose rejections are `ApiError`s.
pub struct ApiQuery<T>(pub T);

impl<T: serde::de::DeserializeOwned, S: Send + Sync> axum::extract::FromRequestParts<S> for ApiQuery<T> {
    type Rejection = ApiError;

    async fn from_request_parts(parts: &mut axum::http::request::Parts, state: &S) -> Result<Self, Self::Rejection> {
        axum::extract::Query::<T>::from_request_parts(parts, state)
            .await
            .map(|axum::extract::Query(v)| ApiQuery(v))
            .map_err(|r| ApiError::bad_request("query_invalid", r.body_text()))
    }
}
