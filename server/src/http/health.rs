use crate::AppState;
use axum::Json;
use axum::extract::State;
use serde::Serialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

#[derive(Serialize, utoipa::ToSchema)]
pub struct Health {
    pub status: &'static str,
    pub version: &'static str,
}

/// Liveness: the process answers.
#[utoipa::path(get, path = "/healthz", tag = "health", responses((status = 200, body = Health)))]
async fn healthz(State(_): State<AppState>) -> Json<Health> {
    Json(Health { status: "ok", version: env!("CARGO_PKG_VERSION") })
}

/// Readiness: the database answers and the disk has room for uploads.
#[utoipa::path(get, path = "/readyz", tag = "health", responses((status = 200, body = Health), (status = 503, body = crate::error::ErrorBody)))]
async fn readyz(State(state): State<AppState>) -> Result<Json<Health>, crate::error::ApiError> {
    state
        .queue
        .ping()
        .await
        .map_err(|e| crate::error::ApiError::Unavailable(format!("the jobs database does not answer: {e}")))?;
    let free = fs4::available_space(&state.data_dir).unwrap_or(0);
    if free < state.limits.min_free_bytes {
        return Err(crate::error::ApiError::Unavailable(format!(
            "only {free} bytes free in the data directory; uploads need {}",
            state.limits.min_free_bytes
        )));
    }
    Ok(Json(Health { status: "ready", version: env!("CARGO_PKG_VERSION") }))
}

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(healthz)).routes(routes!(readyz))
}
