//! Bad input gets a 4xx with a JSON error naming the problem; the server keeps serving and
//! nothing is stored for a refused upload. The same archives through `scanforge run` fail with a
//! message, not a panic.

mod common;

use common::*;
use std::io::Write;
use std::path::Path;
use std::time::Duration;

const CLOUD: &[u8] = b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n";

fn manifest(stations: &str) -> String {
    format!(r#"{{"version": 1, "stations": [{stations}]}}"#)
}

struct Case {
    name: &'static str,
    build: Box<dyn Fn(&Path)>,
    status: u16,
    code: &'static str,
    /// Words the error message must contain.
    says: &'static [&'static str],
}

fn cases() -> Vec<Case> {
    let one = manifest(r#"{"id": "a", "cloud": "scans/a.ply"}"#);
    vec![
        Case {
            name: "no manifest",
            build: Box::new(|p| zip_of(p, &[("scans/a.ply", CLOUD)])),
            status: 422,
            code: "archive_invalid",
            says: &["manifest.json"],
        },
        Case {
            name: "manifest not JSON",
            build: Box::new(|p| {
                zip_of(p, &[("manifest.json", b"{\"version\": 1,\n \"stations\": [oops]}"), ("scans/a.ply", CLOUD)])
            }),
            status: 422,
            code: "archive_invalid",
            says: &["not valid JSON", "line 2"],
        },
        Case {
            name: "missing cloud",
            build: Box::new(|p| {
                zip_of(p, &[("manifest.json", manifest(r#"{"id": "a", "cloud": "scans/missing.ply"}"#).as_bytes())])
            }),
            status: 422,
            code: "archive_invalid",
            says: &["scans/missing.ply", "not in the archive"],
        },
        Case {
            name: "path escaping the archive",
            build: Box::new({
                let one = one.clone();
                move |p| {
                    zip_of(p, &[("manifest.json", one.as_bytes()), ("scans/a.ply", CLOUD), ("../../evil.ply", CLOUD)])
                }
            }),
            status: 422,
            code: "archive_invalid",
            says: &["../../evil.ply", "leaves the archive root"],
        },
        Case {
            name: "absolute path",
            build: Box::new({
                let one = one.clone();
                move |p| {
                    zip_of(p, &[("manifest.json", one.as_bytes()), ("scans/a.ply", CLOUD), ("/etc/cron.d/x", CLOUD)])
                }
            }),
            status: 422,
            code: "archive_invalid",
            says: &["absolute"],
        },
        Case {
            name: "symlink entry",
            build: Box::new({
                let one = one.clone();
                move |p| {
                    let mut zip = zip::ZipWriter::new(std::fs::File::create(p).expect("create"));
                    let o = zip::write::SimpleFileOptions::default();
                    zip.start_file("manifest.json", o).expect("entry");
                    zip.write_all(one.as_bytes()).expect("write");
                    zip.add_symlink("scans/a.ply", "/etc/passwd", o).expect("symlink");
                    zip.finish().expect("finish");
                }
            }),
            status: 422,
            code: "archive_invalid",
            says: &["symbolic link"],
        },
        Case {
            name: "zip bomb",
            build: Box::new({
                let one = one.clone();
                move |p| {
                    let zeros = vec![0u8; 64 << 20];
                    zip_of(p, &[("manifest.json", one.as_bytes()), ("scans/a.ply", &zeros)])
                }
            }),
            status: 413,
            code: "too_large",
            says: &["zip bomb"],
        },
        Case {
            name: "truncated cloud",
            build: Box::new({
                let one = one.clone();
                move |p| {
                    let liar = b"ply\nformat binary_little_endian 1.0\nelement vertex 1000000\nproperty float x\nproperty float y\nproperty float z\nend_header\n\0\0\0\0\0\0\0\0\0\0\0\0";
                    zip_of(p, &[("manifest.json", one.as_bytes()), ("scans/a.ply", liar)])
                }
            }),
            status: 422,
            code: "archive_invalid",
            says: &["scans/a.ply", "truncated"],
        },
        Case {
            name: "misspelled key",
            build: Box::new(|p| {
                let m = manifest(
                    r#"{"id": "a", "cloud": "scans/a.ply", "pose": {"translation": [0,0,0], "rotaton_wxyz": [1,0,0,0]}}"#,
                );
                zip_of(p, &[("manifest.json", m.as_bytes()), ("scans/a.ply", CLOUD)])
            }),
            status: 422,
            code: "archive_invalid",
            says: &["rotaton_wxyz", "did you mean `rotation_wxyz`"],
        },
        Case {
            name: "non-unit quaternion",
            build: Box::new(|p| {
                let m = manifest(
                    r#"{"id": "a", "cloud": "scans/a.ply", "pose": {"translation": [0,0,0], "rotation_wxyz": [1,1,0,0]}}"#,
                );
                zip_of(p, &[("manifest.json", m.as_bytes()), ("scans/a.ply", CLOUD)])
            }),
            status: 422,
            code: "archive_invalid",
            says: &["stations[0].pose", "unit quaternion"],
        },
        Case {
            name: "not a zip",
            build: Box::new(|p| std::fs::write(p, b"this is not an archive").expect("write")),
            status: 422,
            code: "archive_invalid",
            says: &["not a zip, tar or tar.gz archive"],
        },
    ]
}

#[test]
fn bad_archives_are_refused_with_a_named_problem_and_nothing_is_stored() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let server = Server::start(&tmp.path().join("data"), 1);
    for case in cases() {
        let path = tmp.path().join(format!("{}.zip", case.name.replace(' ', "_")));
        (case.build)(&path);
        let (status, body) = upload(&server, &path, None);
        let message = body["error"]["message"].as_str().unwrap_or_default();
        eprintln!("{}: {status} {message}", case.name);
        assert_eq!(status, case.status, "{}: {body}", case.name);
        assert_eq!(body["error"]["code"], case.code, "{}: {body}", case.name);
        for word in case.says {
            assert!(message.contains(word), "{}: {message:?} does not say {word:?}", case.name);
        }

        // The CLI refuses the same archive with a message and exit code 1.
        let run = std::process::Command::new(BIN)
            .arg("run")
            .arg(&path)
            .arg("--out")
            .arg(tmp.path().join("cli"))
            .output()
            .expect("run");
        let stderr = String::from_utf8_lossy(&run.stderr);
        assert_eq!(run.status.code(), Some(1), "{}: {stderr}", case.name);
        assert!(stderr.starts_with("error: ") && !stderr.contains("panicked"), "{}: {stderr}", case.name);
    }

    // Requests that are malformed before any archive is read.
    let post = |content_type: &str, body: Vec<u8>| {
        let res = client()
            .post(server.url("/api/v1/jobs"))
            .header("content-type", content_type)
            .body(body)
            .send()
            .expect("post");
        (res.status().as_u16(), res.json::<serde_json::Value>().expect("json"))
    };
    let (status, body) = post("text/plain", b"hello".to_vec());
    assert_eq!((status, body["error"]["code"].as_str()), (415, Some("unsupported_media_type")), "{body}");
    let (status, body) = post("application/zip", Vec::new());
    assert_eq!((status, body["error"]["code"].as_str()), (400, Some("upload_empty")), "{body}");
    let good = tmp.path().join("good.zip");
    zip_of(
        &good,
        &[("manifest.json", manifest(r#"{"id": "a", "cloud": "scans/a.ply"}"#).as_bytes()), ("scans/a.ply", CLOUD)],
    );
    let (status, body) = upload(&server, &good, Some(r#"{"thin": {"voxel_sise_m": 1}}"#));
    assert_eq!((status, body["error"]["code"].as_str()), (400, Some("config_invalid")), "{body}");
    assert!(body["error"]["message"].as_str().unwrap_or_default().contains("voxel_sise_m"), "{body}");
    let res = client().get(server.url("/api/v1/jobs/no-such-job")).send().expect("get");
    assert_eq!(res.status().as_u16(), 404);
    let res = client().get(server.url("/api/v1/jobs?state=sleeping")).send().expect("get");
    assert_eq!(res.status().as_u16(), 400);

    // Nothing was queued or left behind, and the server still serves.
    let jobs: serde_json::Value = client().get(server.url("/api/v1/jobs")).send().expect("list").json().expect("json");
    assert_eq!(jobs["jobs"].as_array().map(Vec::len), Some(0), "{jobs}");
    let incoming = std::fs::read_dir(server.data_dir.join("incoming")).expect("incoming").count();
    assert_eq!(incoming, 0, "refused uploads are deleted");
    assert_eq!(client().get(server.url("/healthz")).send().expect("healthz").status().as_u16(), 200);

    // A cloud of nothing but NaNs passes the header check, and the job fails with the reason.
    let nan = b"ply\nformat ascii 1.0\nelement vertex 2\nproperty float x\nproperty float y\nproperty float z\nend_header\nnan 0 0\n0 inf 0\n";
    let path = tmp.path().join("nan.zip");
    zip_of(
        &path,
        &[("manifest.json", manifest(r#"{"id": "a", "cloud": "scans/a.ply"}"#).as_bytes()), ("scans/a.ply", nan)],
    );
    let (status, job) = upload(&server, &path, None);
    assert_eq!(status, 202, "{job}");
    let job = wait_for_job(&server, job["id"].as_str().expect("id"), Duration::from_secs(60));
    assert_eq!(job["state"], "failed", "{job}");
    let error = job["error"].as_str().unwrap_or_default();
    assert!(error.contains("scans/a.ply") && error.contains("NaN"), "{error}");
    assert_eq!(job["attempt"], 1, "bad data is not retried");

    // A photo cut short after its header passes the upload check; the job still succeeds with the
    // geometry, and says which image was not upsampled and why.
    let png = std::fs::read(data_dir().join("kitti/000000/image_2.png")).expect("png");
    let path = tmp.path().join("cut-photo.zip");
    let stations = r#"{"id": "a", "cloud": "scans/a.ply", "images": [{"file": "cam/a.png", "camera": {"model": "equirectangular"}}]}"#;
    zip_of(
        &path,
        &[("manifest.json", manifest(stations).as_bytes()), ("scans/a.ply", CLOUD), ("cam/a.png", &png[..4096])],
    );
    let (status, job) = upload(&server, &path, None);
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().expect("id").to_string();
    let job = wait_for_job(&server, &id, Duration::from_secs(60));
    assert_eq!(job["state"], "succeeded", "{job}");
    let metrics: serde_json::Value =
        client().get(server.url(&format!("/api/v1/jobs/{id}/metrics"))).send().expect("metrics").json().expect("json");
    let warnings = metrics["warnings"].to_string();
    assert!(warnings.contains("cam/a.png") && warnings.contains("not upsampled"), "{warnings}");
    server.stop();
}
