use crate::AppState;
use axum::Json;
use serde::Serialize;
use utoipa_axum::router::OpenApiRouter;
use utoipa_axum::routes;

#[derive(Serialize, utoipa::ToSchema)]
pub struct StageList {
    /// In running order: `{name, summary, source, config_key, defaults, schema}`.
    #[schema(value_type = Vec<Object>)]
    pub stages: Vec<scanforge_pipeline::registry::StageInfo>,
}

/// The pipeline's stages with their parameter schemas and defaults (a client builds its
/// configuration form from this).
#[utoipa::path(get, path = "/api/v1/stages", tag = "pipeline", responses((status = 200, body = StageList)))]
async fn list_stages() -> Json<StageList> {
    Json(StageList { stages: scanforge_pipeline::registry::stages() })
}

pub fn router() -> OpenApiRouter<AppState> {
    OpenApiRouter::new().routes(routes!(list_stages))
}
