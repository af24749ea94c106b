//! The `Router` called in process (no socket): routing, error bodies, CORS, and housekeeping.

use axum::body::Body;
use axum::http::{Request, StatusCode};
use scanforge_server::{AuthMode, ServerLimits, app, housekeeping, state_for};
use scanforge_worker::{JobState, NewJob};
use std::time::Duration;
use tower::ServiceExt;

async fn call(router: axum::Router, request: Request<Body>) -> (StatusCode, axum::http::HeaderMap, serde_json::Value) {
    let res = router.oneshot(request).await.expect("infallible");
    let (status, headers) = (res.status(), res.headers().clone());
    let bytes = axum::body::to_bytes(res.into_body(), 1 << 20).await.expect("body");
    (status, headers, serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null))
}

fn new_job(id: &str) -> NewJob {
    NewJob {
        id: id.into(),
        tenant: "local".into(),
        config: serde_json::json!({}),
        input_name: None,
        input_bytes: 1,
        max_attempts: 1,
        idempotency_key: None,
        webhook_url: None,
    }
}

#[tokio::test]
async fn unknown_routes_and_bad_queries_answer_json_and_no_cors_is_offered() {
    let dir = tempfile::tempdir().expect("tempdir");
    let state = state_for(dir.path(), AuthMode::Off, ServerLimits::default()).await.expect("state");
    let router = app(state);
    let (status, _, body) =
        call(router.clone(), Request::get("/api/v1/nothing").body(Body::empty()).expect("request")).await;
    assert_eq!((status, body["error"]["code"].as_str()), (StatusCode::NOT_FOUND, Some("not_found")));
    let (status, _, body) =
        call(router.clone(), Request::get("/api/v1/jobs?limit=many").body(Body::empty()).expect("request")).await;
    assert_eq!((status, body["error"]["code"].as_str()), (StatusCode::BAD_REQUEST, Some("query_invalid")), "{body}");
    let preflight = Request::options("/api/v1/jobs")
        .header("origin", "https://elsewhere.example")
        .header("access-control-request-method", "POST")
        .body(Body::empty())
        .expect("request");
    let (_, headers, _) = call(router.clone(), preflight).await;
    assert!(headers.get("access-control-allow-origin").is_none(), "CORS is off by default");
    let (status, _, body) = call(router, Request::get("/readyz").body(Body::empty()).expect("request")).await;
    assert_eq!(status, StatusCode::OK, "{body}");
}

#[tokio::test]
async fn auth_required_refuses_without_a_token_and_accepts_a_created_one() {
    let dir = tempfile::tempdir().expect("tempdir");
    let state = state_for(dir.path(), AuthMode::Required, ServerLimits::default()).await.expect("state");
    let (_, secret) = state.tokens.create("acme", "test").await.expect("token");
    let router = app(state);
    let (status, _, _) = call(router.clone(), Request::get("/api/v1/jobs").body(Body::empty()).expect("request")).await;
    assert_eq!(status, StatusCode::UNAUTHORIZED);
    let authed = Request::get("/api/v1/jobs")
        .header("authorization", format!("Bearer {secret}"))
        .body(Body::empty())
        .expect("request");
    let (status, _, body) = call(router, authed).await;
    assert_eq!((status, body["jobs"].as_array().map(Vec::len)), (StatusCode::OK, Some(0)));
}

#[tokio::test]
async fn retention_deletes_old_finished_jobs_and_expiry_old_uploads() {
    let dir = tempfile::tempdir().expect("tempdir");
    let state = state_for(dir.path(), AuthMode::Off, ServerLimits::default()).await.expect("state");
    // One finished job with files, one still queued.
    let input = state.store.incoming_path().expect("path");
    std::fs::write(&input, b"x").expect("write");
    state.store.put_input("old", &input).await.expect("put");
    state.queue.enqueue(new_job("old")).await.expect("enqueue");
    state.queue.enqueue(new_job("waiting")).await.expect("enqueue");
    let lease = state.queue.claim("w", Duration::from_secs(30)).await.expect("claim").expect("job");
    state.queue.fail(&lease, "bad data", false).await.expect("fail");
    let upload = state.uploads.create("local", 10, None, &serde_json::json!({})).await.expect("upload");
    std::fs::write(state.store.upload_path(&upload.id).expect("path"), b"12345").expect("write");

    // A long retention keeps everything.
    assert_eq!(
        housekeeping::sweep(&state, Duration::from_secs(3600), Duration::from_secs(3600)).await.expect("sweep"),
        (0, 0)
    );
    tokio::time::sleep(Duration::from_millis(5)).await;
    assert_eq!(housekeeping::sweep(&state, Duration::ZERO, Duration::ZERO).await.expect("sweep"), (1, 1));
    assert!(state.queue.get("old").await.expect("get").is_none());
    assert!(!dir.path().join("jobs/old").exists(), "its files are gone");
    assert_eq!(
        state.queue.get("waiting").await.expect("get").map(|j| j.state),
        Some(JobState::Queued),
        "unfinished jobs stay"
    );
    assert!(!state.store.upload_path(&upload.id).expect("path").exists());
}
