//! The service as an unattended client sees it: tokens and tenants, limits, the disk guard,
//! webhooks, idempotent creation, resumable uploads, downloads with Range and ETag, events,
//! cancel/retry/delete, metrics; and jobs surviving a SIGKILL of the server or of a worker.

mod common;

use common::*;
use hmac::{Hmac, Mac};
use std::io::{BufRead, BufReader, Read, Write};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::Duration;

fn create_token(data: &Path, tenant: &str) -> (String, String) {
    let out = Command::new(BIN)
        .args(["token", "create", "--tenant", tenant, "--data-dir"])
        .arg(data)
        .output()
        .expect("token create");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8_lossy(&out.stdout).to_string();
    let first = text.lines().next().unwrap_or_default().split_whitespace().nth(1).unwrap_or_default().to_string();
    (first, text.lines().last().unwrap_or_default().to_string())
}

fn get(server: &Server, path: &str, token: Option<&str>) -> reqwest::blocking::Response {
    let mut req = client().get(server.url(path));
    if let Some(t) = token {
        req = req.bearer_auth(t);
    }
    req.send().expect("GET")
}

#[test]
fn tokens_tenants_and_revocation() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let data = tmp.path().join("data");
    std::fs::create_dir_all(&data).expect("data dir");
    let (_, alice) = create_token(&data, "alice");
    let (bob_id, bob) = create_token(&data, "bob");
    assert!(alice.starts_with("sf_"));
    let server = Server::start_with(&data, &["--auth", "required", "--workers", "0"]);
    let archive = tmp.path().join("sample.zip");
    sample_archive(&archive);

    let res = get(&server, "/api/v1/jobs", None);
    assert_eq!(res.status().as_u16(), 401);
    assert_eq!(res.headers().get("www-authenticate").and_then(|v| v.to_str().ok()), Some("Bearer"));
    let body: serde_json::Value = res.json().expect("json");
    assert_eq!(body["error"]["code"], "unauthorized");
    assert_eq!(get(&server, "/api/v1/jobs", Some("sf_not_a_token")).status().as_u16(), 401);
    // (A small body: the server answers before reading it, as it should.)
    let tiny = tmp.path().join("tiny.zip");
    zip_of(&tiny, &[("manifest.json", b"{}")]);
    let (status, _) = upload_as(&server, &tiny, None, None);
    assert_eq!(status, 401, "no token, no upload");

    let (status, job) = upload_as(&server, &archive, None, Some(&alice));
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().expect("id");
    assert_eq!(get(&server, &format!("/api/v1/jobs/{id}"), Some(&alice)).status().as_u16(), 200);
    // Another tenant's job does not exist for bob.
    let res = get(&server, &format!("/api/v1/jobs/{id}"), Some(&bob));
    assert_eq!(res.status().as_u16(), 404);
    let listed: serde_json::Value = get(&server, "/api/v1/jobs", Some(&bob)).json().expect("json");
    assert_eq!(listed["jobs"].as_array().map(Vec::len), Some(0));
    let res = client().post(server.url(&format!("/api/v1/jobs/{id}/cancel"))).bearer_auth(&bob).send().expect("cancel");
    assert_eq!(res.status().as_u16(), 404);

    let revoke =
        Command::new(BIN).args(["token", "revoke", &bob_id, "--data-dir"]).arg(&data).output().expect("revoke");
    assert!(revoke.status.success());
    assert_eq!(get(&server, "/api/v1/jobs", Some(&bob)).status().as_u16(), 401, "a revoked token is refused at once");
    assert_eq!(get(&server, "/api/v1/jobs", Some(&alice)).status().as_u16(), 200);
    // Health and metrics need no token.
    assert_eq!(get(&server, "/healthz", None).status().as_u16(), 200);
    let listing = Command::new(BIN).args(["token", "list", "--data-dir"]).arg(&data).output().expect("list");
    let text = String::from_utf8_lossy(&listing.stdout);
    assert!(text.contains("alice") && text.contains("revoked") && !text.contains(&alice), "{text}");
    server.stop();

    // Without tokens, a non-loopback address is refused.
    let out = Command::new(BIN)
        .args(["serve", "--addr", "0.0.0.0:0", "--auth", "off", "--data-dir"])
        .arg(&data)
        .output()
        .expect("serve");
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("refusing to serve"));
}

#[test]
fn limits_answer_413_and_the_disk_guard_507() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("sample.zip");
    sample_archive(&archive);
    let server = Server::start_with(&tmp.path().join("a"), &["--workers", "0", "--max-upload-bytes", "20000"]);
    // 40 kB: larger than the cap, small enough to be sent whole before the answer.
    let big = tmp.path().join("big.zip");
    let mut x: u64 = 0x9E37_79B9_7F4A_7C15;
    let noise: Vec<u8> = (0..40_000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            x as u8
        })
        .collect();
    zip_of(&big, &[("manifest.json", b"{}"), ("noise.bin", &noise)]);
    let (status, body) = upload(&server, &big, None);
    assert_eq!((status, body["error"]["code"].as_str()), (413, Some("too_large")), "{body}");
    // JSON bodies on other routes are capped at 1 MiB, and the answer is JSON too.
    let huge = format!("{{\"total_bytes\": 10, \"file_name\": \"{}\"}}", "x".repeat(2 << 20));
    let res = client()
        .post(server.url("/api/v1/uploads"))
        .header("content-type", "application/json")
        .body(huge)
        .send()
        .expect("post");
    assert_eq!(res.status().as_u16(), 413);
    assert_eq!(res.json::<serde_json::Value>().expect("json")["error"]["code"], "too_large");
    let incoming = std::fs::read_dir(tmp.path().join("a/incoming")).expect("incoming").count();
    assert_eq!(incoming, 0, "a refused upload leaves nothing");
    server.stop();

    let server =
        Server::start_with(&tmp.path().join("b"), &["--workers", "0", "--min-free-bytes", "1000000000000000000"]);
    let (status, body) = upload(&server, &big, None);
    assert_eq!((status, body["error"]["code"].as_str()), (507, Some("insufficient_storage")), "{body}");
    assert_eq!(get(&server, "/readyz", None).status().as_u16(), 503);
    assert_eq!(get(&server, "/healthz", None).status().as_u16(), 200);
    server.stop();
}

/// A webhook receiver on loopback: answers each request with the next status, reports what it got.
/// Headers (lower-case names) and body of one request the receiver got.
type Received = (Vec<(String, String)>, Vec<u8>);

fn receiver(statuses: Vec<u16>) -> (String, std::sync::mpsc::Receiver<Received>) {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("bind");
    let url = format!("http://{}/hook", listener.local_addr().expect("addr"));
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for status in statuses {
            let Ok((mut stream, _)) = listener.accept() else { return };
            let mut reader = BufReader::new(stream.try_clone().expect("clone"));
            let mut headers = Vec::new();
            let mut line = String::new();
            let _ = reader.read_line(&mut line);
            loop {
                line.clear();
                if reader.read_line(&mut line).unwrap_or(0) == 0 || line.trim().is_empty() {
                    break;
                }
                if let Some((k, v)) = line.split_once(':') {
                    headers.push((k.trim().to_ascii_lowercase(), v.trim().to_string()));
                }
            }
            let len =
                headers.iter().find(|(k, _)| k == "content-length").and_then(|(_, v)| v.parse().ok()).unwrap_or(0);
            let mut body = vec![0; len];
            let _ = reader.read_exact(&mut body);
            let _ = write!(stream, "HTTP/1.1 {status} X\r\ncontent-length: 0\r\nconnection: close\r\n\r\n");
            let _ = tx.send((headers, body));
        }
    });
    (url, rx)
}

#[test]
fn webhooks_are_signed_retried_and_recorded() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("sample.zip");
    sample_archive(&archive);
    let (url, got) = receiver(vec![503, 200]);
    let server = Server::start_with(&tmp.path().join("data"), &["--workers", "1", "--webhook-secret", "s3cret"]);
    let form = reqwest::blocking::multipart::Form::new()
        .file("archive", &archive)
        .expect("part")
        .text("webhook_url", url.clone());
    let res = client().post(server.url("/api/v1/jobs")).multipart(form).send().expect("post");
    assert_eq!(res.status().as_u16(), 202);
    let id = res.json::<serde_json::Value>().expect("json")["id"].as_str().expect("id").to_string();
    let job = wait_for_job(&server, &id, Duration::from_secs(60));
    assert_eq!(job["state"], "succeeded");
    for attempt in 1..=2 {
        let (headers, body) = got.recv_timeout(Duration::from_secs(20)).expect("a delivery");
        let signature =
            headers.iter().find(|(k, _)| k == "x-scanforge-signature").map(|(_, v)| v.clone()).expect("signed");
        let mut mac = <Hmac<sha2::Sha256> as Mac>::new_from_slice(b"s3cret").expect("key");
        mac.update(&body);
        assert_eq!(signature, format!("sha256={}", hex::encode(mac.finalize().into_bytes())), "attempt {attempt}");
        let announced: serde_json::Value = serde_json::from_slice(&body).expect("job JSON");
        assert_eq!((announced["id"].as_str(), announced["state"].as_str()), (Some(id.as_str()), Some("succeeded")));
    }
    let deliveries = wait_until_deliveries(&server, &id, 2);
    assert_eq!(deliveries[0]["status"], 503);
    assert_eq!(deliveries[0]["delivered"], false);
    assert_eq!((deliveries[1]["status"].as_u64(), deliveries[1]["delivered"].as_bool()), (Some(200), Some(true)));

    // A private target is refused when the job is created.
    let form = reqwest::blocking::multipart::Form::new()
        .file("archive", &archive)
        .expect("part")
        .text("webhook_url", "http://10.1.2.3/hook");
    let res = client().post(server.url("/api/v1/jobs")).multipart(form).send().expect("post");
    assert_eq!(res.status().as_u16(), 400);
    assert!(
        res.json::<serde_json::Value>().expect("json")["error"]["message"].as_str().unwrap_or("").contains("private")
    );
    server.stop();
}

fn wait_until_deliveries(server: &Server, id: &str, n: usize) -> Vec<serde_json::Value> {
    for _ in 0..400 {
        let body: serde_json::Value = get(server, &format!("/api/v1/jobs/{id}/deliveries"), None).json().expect("json");
        let list = body["deliveries"].as_array().cloned().unwrap_or_default();
        if list.len() >= n {
            return list;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    panic!("fewer than {n} deliveries recorded");
}

#[test]
fn idempotency_resumable_uploads_downloads_events_and_job_operations() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("sample.zip");
    sample_archive(&archive);
    let bytes = std::fs::read(&archive).expect("read");
    let server = Server::start(&tmp.path().join("data"), 1);

    // The same Idempotency-Key twice: one job.
    let post = |key: &str| {
        let res = client()
            .post(server.url("/api/v1/jobs"))
            .header("content-type", "application/zip")
            .header("idempotency-key", key)
            .body(bytes.clone())
            .send()
            .expect("post");
        (res.status().as_u16(), res.json::<serde_json::Value>().expect("json"))
    };
    let (s1, first) = post("retry-me");
    let (s2, second) = post("retry-me");
    assert_eq!((s1, s2), (202, 200));
    assert_eq!(first["id"], second["id"]);
    let id = first["id"].as_str().expect("id").to_string();

    // Events follow the job to its end.
    let text = get(&server, &format!("/api/v1/jobs/{id}/events"), None).text().expect("event stream");
    assert!(text.contains("event: job") && text.contains("event: end") && text.contains("\"succeeded\""), "{text}");
    assert!(text.contains("event: log"), "{text}");

    // Range and ETag on an artifact.
    let path = format!("/api/v1/jobs/{id}/artifacts/fused.ply");
    let full = get(&server, &path, None);
    let etag = full.headers().get("etag").and_then(|v| v.to_str().ok()).expect("etag").to_string();
    let whole = full.bytes().expect("body");
    let res = client().get(server.url(&path)).header("range", "bytes=0-9").send().expect("range");
    assert_eq!(res.status().as_u16(), 206);
    assert_eq!(
        res.headers().get("content-range").and_then(|v| v.to_str().ok()),
        Some(format!("bytes 0-9/{}", whole.len()).as_str())
    );
    assert_eq!(&res.bytes().expect("body")[..], &whole[..10]);
    let res = client().get(server.url(&path)).header("range", "bytes=-4").send().expect("range");
    assert_eq!(&res.bytes().expect("body")[..], &whole[whole.len() - 4..]);
    let res = client().get(server.url(&path)).header("if-none-match", &etag).send().expect("conditional");
    assert_eq!(res.status().as_u16(), 304);
    let res = client()
        .get(server.url(&path))
        .header("range", format!("bytes={}-", whole.len() + 5))
        .send()
        .expect("bad range");
    assert_eq!(res.status().as_u16(), 416);

    // A resumable upload in three ranges, one sent twice, one out of order refused.
    let created: serde_json::Value = client()
        .post(server.url("/api/v1/uploads"))
        .json(&serde_json::json!({"total_bytes": bytes.len(), "file_name": "room.zip", "config": {"thin": {"voxel_size_m": 0.05}}}))
        .send()
        .expect("create upload")
        .json()
        .expect("json");
    let up = created["id"].as_str().expect("upload id").to_string();
    let third = bytes.len() / 3;
    let put = |start: usize, end: usize| {
        client()
            .put(server.url(&format!("/api/v1/uploads/{up}")))
            .header("content-range", format!("bytes {start}-{}/{}", end - 1, bytes.len()))
            .body(bytes[start..end].to_vec())
            .send()
            .expect("put")
    };
    assert_eq!(put(0, third).status().as_u16(), 200);
    assert_eq!(put(2 * third, bytes.len()).status().as_u16(), 409, "a gap is refused");
    assert_eq!(put(0, third).status().as_u16(), 200, "a retried range is harmless");
    let res = put(third, 2 * third);
    assert_eq!(res.json::<serde_json::Value>().expect("json")["received"], 2 * third);
    let res = client().post(server.url(&format!("/api/v1/uploads/{up}/commit"))).send().expect("early commit");
    assert_eq!(res.status().as_u16(), 409);
    put(2 * third, bytes.len());
    let res = client().post(server.url(&format!("/api/v1/uploads/{up}/commit"))).send().expect("commit");
    assert_eq!(res.status().as_u16(), 202);
    let job: serde_json::Value = res.json().expect("json");
    let done = wait_for_job(&server, job["id"].as_str().expect("id"), Duration::from_secs(60));
    assert_eq!(done["state"], "succeeded");
    assert_eq!(done["input_bytes"], bytes.len());
    assert_eq!(done["config"]["thin"]["voxel_size_m"], 0.05);
    assert_eq!(
        get(&server, &format!("/api/v1/uploads/{up}"), None).status().as_u16(),
        404,
        "a committed upload is gone"
    );

    // Cancel, retry and delete.
    let res = client().post(server.url(&format!("/api/v1/jobs/{id}/cancel"))).send().expect("cancel");
    assert_eq!(res.status().as_u16(), 409, "a finished job cannot be cancelled");
    let res = client().delete(server.url(&format!("/api/v1/jobs/{id}"))).send().expect("delete");
    assert_eq!(res.status().as_u16(), 204);
    assert_eq!(get(&server, &format!("/api/v1/jobs/{id}"), None).status().as_u16(), 404);
    assert!(!server.data_dir.join("jobs").join(&id).exists(), "its files are gone");

    // Stages, metrics and the OpenAPI document.
    let stages: serde_json::Value = get(&server, "/api/v1/stages", None).json().expect("json");
    let thin =
        stages["stages"].as_array().expect("stages").iter().find(|s| s["name"] == "thin").cloned().expect("thin");
    assert_eq!(thin["defaults"]["enabled"], true);
    assert!(thin["schema"]["properties"]["voxel_size_m"].is_object(), "{thin}");
    let metrics = get(&server, "/metrics", None).text().expect("metrics");
    assert!(metrics.contains("scanforge_jobs{state=\"succeeded\"} 1"), "{metrics}");
    assert!(metrics.contains("scanforge_stage_seconds_count{stage=\"thin\"} 1"), "{metrics}");
    assert!(metrics.contains("scanforge_upload_bytes_total"), "{metrics}");
    let doc: serde_json::Value = get(&server, "/api/v1/openapi.json", None).json().expect("json");
    for route in [
        "/api/v1/jobs/{id}/cancel",
        "/api/v1/jobs/{id}/retry",
        "/api/v1/jobs/{id}/events",
        "/api/v1/uploads/{id}/commit",
        "/api/v1/stages",
        "/readyz",
    ] {
        assert!(doc["paths"][route].is_object(), "{route} is documented");
    }
    server.stop();
}

#[test]
fn a_queued_job_is_cancelled_at_once_and_retried_later() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("sample.zip");
    sample_archive(&archive);
    let data = tmp.path().join("data");
    let server = Server::start(&data, 0);
    let (_, job) = upload(&server, &archive, None);
    let id = job["id"].as_str().expect("id").to_string();
    let res: serde_json::Value =
        client().post(server.url(&format!("/api/v1/jobs/{id}/cancel"))).send().expect("cancel").json().expect("json");
    assert_eq!(res["state"], "cancelled");
    let res: serde_json::Value =
        client().post(server.url(&format!("/api/v1/jobs/{id}/retry"))).send().expect("retry").json().expect("json");
    assert_eq!(res["state"], "queued");
    server.stop();
    let server = Server::start(&data, 1);
    assert_eq!(wait_for_job(&server, &id, Duration::from_secs(60))["state"], "succeeded");
    server.stop();
}

async fn integrity_check(db: &Path) -> String {
    let pool = sqlx::SqlitePool::connect(&format!("sqlite://{}", db.display())).await.expect("open db");
    let row: (String,) = sqlx::query_as("PRAGMA integrity_check").fetch_one(&pool).await.expect("pragma");
    row.0
}

/// After a kill, the job finished on attempt 2 with exactly one set of artifacts.
fn assert_recovered(server: &Server, id: &str) {
    let job = wait_for_job(server, id, Duration::from_secs(120));
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["attempt"], 2, "{job}");
    let dir = server.data_dir.join("jobs").join(id);
    let mut entries: Vec<String> = std::fs::read_dir(&dir)
        .expect("job dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    entries.sort();
    assert_eq!(entries, ["artifacts", "input"], "no staging leftovers");
    let mut artifacts: Vec<String> = std::fs::read_dir(dir.join("artifacts"))
        .expect("artifacts")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    artifacts.sort();
    assert_eq!(artifacts, ["fused.laz", "fused.ply", "metrics.json", "removed.ply"]);
    let rt = tokio::runtime::Builder::new_current_thread().enable_all().build().expect("runtime");
    assert_eq!(rt.block_on(integrity_check(&server.data_dir.join("jobs.db"))), "ok");
}

#[test]
fn a_job_survives_a_sigkill_of_the_server() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("bunny.zip");
    bunny_archive(&archive);
    let data = tmp.path().join("data");
    let server = Server::start_with(&data, &["--workers", "1", "--lease", "2s"]);
    let (_, job) = upload(&server, &archive, None);
    let id = job["id"].as_str().expect("id").to_string();
    wait_for(&server, &id, Duration::from_secs(60), None, |j| j["state"] == "running");
    server.kill();
    let server = Server::start_with(&data, &["--workers", "1", "--lease", "2s"]);
    assert_recovered(&server, &id);
    server.stop();
}

#[test]
fn a_job_survives_a_sigkill_of_a_separate_worker() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("bunny.zip");
    bunny_archive(&archive);
    let data = tmp.path().join("data");
    let server = Server::start_with(&data, &["--workers", "0"]);
    let worker = |data: &Path| {
        let mut child = Command::new(BIN)
            .args(["worker", "--lease", "2s", "--data-dir"])
            .arg(data)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .spawn()
            .expect("worker");
        let mut line = String::new();
        BufReader::new(child.stdout.take().expect("stdout")).read_line(&mut line).expect("started line");
        assert!(line.contains("worker started"), "{line}");
        KillOnDrop(child)
    };
    let mut first = worker(&data);
    let (_, job) = upload(&server, &archive, None);
    let id = job["id"].as_str().expect("id").to_string();
    wait_for(&server, &id, Duration::from_secs(60), None, |j| j["state"] == "running");
    first.0.kill().expect("kill");
    first.0.wait().expect("wait");
    let mut second = worker(&data);
    assert_recovered(&server, &id);
    let _ = Command::new("kill").args(["-TERM", &second.0.id().to_string()]).status();
    assert!(second.0.wait().expect("wait").success(), "a worker exits cleanly on SIGTERM");
    server.stop();
}
