use super::job_scene::Viewers;
use super::wire::VISER_VERSION;
use crate::AppState;
use crate::auth::Tenant;
use crate::error::ApiError;
use crate::http::jobs::find_job;
use axum::Router;
use axum::extract::ws::{CloseFrame, Message, WebSocket, WebSocketUpgrade, rejection::WebSocketUpgradeRejection};
use axum::extract::{Path, State};
use axum::http::{HeaderMap, header};
use axum::response::{IntoResponse, Redirect, Response};
use axum::routing::get;
use std::sync::Arc;

pub fn router() -> Router<AppState> {
    Router::new().route("/viewer/{job_id}/", get(client_page)).route("/viewer/{job_id}", get(socket))
}

/// The viser client, unchanged; its default websocket URL is this path without the slash.
async fn client_page(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(job_id): Path<String>,
) -> Result<Response, ApiError> {
    let job = find_job(&state, &tenant, &job_id).await?;
    let page = state.viser_client.clone().ok_or_else(|| {
        ApiError::Unavailable(
            "the viewer's web client is not installed on this server; run scripts/fetch-viser-client".into(),
        )
    })?;
    // Build the scene now, so the client's websocket finds it ready instead of waiting (and
    // a slow first build never races the client's 5 s connect timeout).
    if let Err(e) = state.viewers.scene_for(&state, &job).await {
        tracing::warn!(job = %job_id, error = %e, "building the viewer scene failed");
    }
    Ok((
        [(header::CONTENT_TYPE, "text/html; charset=utf-8"), (header::CACHE_CONTROL, "no-cache")],
        page.as_ref().clone(),
    )
        .into_response())
}

/// The websocket; a plain GET is sent to the page.
async fn socket(
    State(state): State<AppState>,
    Tenant(tenant): Tenant,
    Path(job_id): Path<String>,
    headers: HeaderMap,
    upgrade: Result<WebSocketUpgrade, WebSocketUpgradeRejection>,
) -> Result<Response, ApiError> {
    let Ok(upgrade) = upgrade else {
        return Ok(Redirect::permanent(&format!("/viewer/{job_id}/")).into_response());
    };
    let job = find_job(&state, &tenant, &job_id).await?;
    // Echo whichever viser version the client offers (Chrome drops the handshake otherwise),
    // then refuse a mismatch with close code 1002, as viser does.
    let offered = headers
        .get(header::SEC_WEBSOCKET_PROTOCOL)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.split(',').map(str::trim).find(|p| p.starts_with("viser-v")).map(str::to_string));
    let upgrade = match &offered {
        Some(p) => upgrade.protocols([p.clone()]),
        None => upgrade,
    };
    let viewers = state.viewers.clone();
    Ok(upgrade.on_upgrade(move |socket| serve(socket, offered, state, viewers, job)))
}

async fn serve(
    mut socket: WebSocket,
    offered: Option<String>,
    state: AppState,
    viewers: Arc<Viewers>,
    job: scanforge_worker::Job,
) {
    if offered.as_deref() != Some(format!("viser-v{VISER_VERSION}").as_str()) {
        let client = offered.as_deref().and_then(|p| p.strip_prefix("viser-v")).unwrap_or("unknown");
        let reason = format!("Version mismatch. Client: {client}, Server: {VISER_VERSION}");
        let _ = socket.send(Message::Close(Some(CloseFrame { code: 1002, reason: reason.into() }))).await;
        return;
    }
    let scene = match viewers.scene_for(&state, &job).await {
        Ok(scene) => scene,
        Err(e) => {
            tracing::warn!(job = %job.id, error = %e, "building the viewer scene failed");
            let _ = socket
                .send(Message::Close(Some(CloseFrame { code: 1011, reason: "the scene could not be built".into() })))
                .await;
            return;
        }
    };
    // Subscribe before the replay so no update falls between them.
    let mut updates = scene.subscribe();
    if socket.send(Message::Binary(scene.replay().into())).await.is_err() {
        return;
    }
    loop {
        tokio::select! {
            update = updates.recv() => match update {
                Ok(frame) => {
                    if socket.send(Message::Binary(frame.as_ref().clone().into())).await.is_err() {
                        return;
                    }
                }
                // Too slow to keep up: start this viewer over from the full state.
                Err(tokio::sync::broadcast::error::RecvError::Lagged(_)) => {
                    if socket.send(Message::Binary(scene.replay().into())).await.is_err() {
                        return;
                    }
                }
                Err(tokio::sync::broadcast::error::RecvError::Closed) => return,
            },
            incoming = socket.recv() => match incoming {
                // Camera updates and GUI events need no answer; unknown messages are ignored.
                Some(Ok(Message::Close(_))) | None | Some(Err(_)) => return,
                Some(Ok(_)) => {}
            },
        }
    }
}
