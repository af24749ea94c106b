//! Shared harness of the end-to-end tests: the real `scanforge` binary on a free port with a
//! fresh data directory, archives built from the real data in `../shared/data/`, and HTTP.
#![allow(dead_code)]

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

pub const BIN: &str = env!("CARGO_BIN_EXE_scanforge");

/// `../shared/data`, next to the repository.
pub fn data_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../shared/data")
}

/// A running `scanforge serve`; killed when dropped.
pub struct Server {
    pub child: Child,
    pub base: String,
    pub data_dir: PathBuf,
}

impl Server {
    pub fn start(data_dir: &Path, workers: usize) -> Server {
        Server::start_with(data_dir, &["--workers", &workers.to_string()])
    }

    /// `scanforge serve` on a free loopback port with extra arguments.
    pub fn start_with(data_dir: &Path, args: &[&str]) -> Server {
        let mut child = Command::new(BIN)
            .args(["serve", "--addr", "127.0.0.1:0", "--data-dir"])
            .arg(data_dir)
            .arg("--viser-client")
            .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("web/vendor/viser/index.html"))
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .expect("start scanforge serve");
        let stdout = child.stdout.take().expect("stdout");
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(Result::ok) {
                if let Some(url) = line.strip_prefix("scanforge listening on ") {
                    let _ = tx.send(url.to_string());
                }
            }
        });
        let base = rx.recv_timeout(Duration::from_secs(60)).expect("the server announced its address");
        Server { child, base, data_dir: data_dir.to_path_buf() }
    }

    pub fn url(&self, path: &str) -> String {
        format!("{}{path}", self.base)
    }

    /// SIGTERM, then wait for a clean exit.
    pub fn stop(mut self) {
        let status = Command::new("kill").args(["-TERM", &self.child.id().to_string()]).status().expect("kill");
        assert!(status.success());
        let exit = self.child.wait().expect("wait");
        assert!(exit.success(), "graceful shutdown exits 0, got {exit:?}");
    }

    /// SIGKILL: no chance to clean up.
    pub fn kill(mut self) {
        self.child.kill().expect("kill");
        self.child.wait().expect("wait");
    }
}

impl Drop for Server {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A child process that is killed when dropped, so a failing test leaves no worker behind.
pub struct KillOnDrop(pub Child);

impl Drop for KillOnDrop {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

pub fn client() -> reqwest::blocking::Client {
    reqwest::blocking::Client::builder().timeout(Duration::from_secs(120)).build().expect("client")
}

/// Uploads `archive` as multipart; returns the status and the JSON body.
pub fn upload(server: &Server, archive: &Path, config: Option<&str>) -> (u16, serde_json::Value) {
    upload_as(server, archive, config, None)
}

/// The same, with a bearer token.
pub fn upload_as(
    server: &Server,
    archive: &Path,
    config: Option<&str>,
    token: Option<&str>,
) -> (u16, serde_json::Value) {
    let mut form = reqwest::blocking::multipart::Form::new().file("archive", archive).expect("archive part");
    if let Some(config) = config {
        form = form.text("config", config.to_string());
    }
    let mut req = client().post(server.url("/api/v1/jobs")).multipart(form);
    if let Some(token) = token {
        req = req.bearer_auth(token);
    }
    let res = req.send().expect("POST /api/v1/jobs");
    let status = res.status().as_u16();
    (status, res.json().expect("a JSON body"))
}

/// Polls the job until it reaches a terminal state.
pub fn wait_for_job(server: &Server, id: &str, timeout: Duration) -> serde_json::Value {
    wait_for(server, id, timeout, None, |job| {
        ["succeeded", "failed", "cancelled"].contains(&job["state"].as_str().unwrap_or(""))
    })
}

/// Polls the job until `done` holds.
pub fn wait_for(
    server: &Server,
    id: &str,
    timeout: Duration,
    token: Option<&str>,
    done: impl Fn(&serde_json::Value) -> bool,
) -> serde_json::Value {
    let deadline = Instant::now() + timeout;
    loop {
        let mut req = client().get(server.url(&format!("/api/v1/jobs/{id}")));
        if let Some(token) = token {
            req = req.bearer_auth(token);
        }
        let job: serde_json::Value = req.send().expect("GET job").json().expect("job JSON");
        if done(&job) {
            return job;
        }
        assert!(Instant::now() < deadline, "job {id} still {} after {timeout:?}", job["state"]);
        std::thread::sleep(Duration::from_millis(25));
    }
}

/// The built-in sample archive, written by `scanforge sample`.
/// The shared KITTI frame as an archive by the CLI (`scanforge kitti`): every `keep_every`-th
/// laser ring is the input, the others the held-out ground truth (none for 1).
pub fn kitti_archive(out: &Path, keep_every: u16) {
    let run = Command::new(BIN)
        .args(["kitti", "--keep-every", &keep_every.to_string(), "--out"])
        .arg(out)
        .arg(data_dir().join("kitti/000000"))
        .output()
        .expect("runs");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
}

pub fn sample_archive(out: &Path) {
    let made = Command::new(BIN).arg("sample").arg("--out").arg(out).output().expect("scanforge sample");
    assert!(made.status.success());
}

/// One `bmesh` line of `bun.conf`.
pub struct BunnyScan {
    pub file: String,
    pub translation: [f64; 3],
    /// As the manifest wants it: w first, and conjugated (see `shared/data/README.md`: the file's
    /// quaternion must be applied as `R(q)ᵀ`).
    pub rotation_wxyz: [f64; 4],
}

pub fn bunny_scans() -> Vec<BunnyScan> {
    let conf = std::fs::read_to_string(data_dir().join("bunny/bun.conf")).expect("bun.conf");
    conf.lines()
        .filter_map(|line| {
            let parts: Vec<&str> = line.split_whitespace().collect();
            if parts.first() != Some(&"bmesh") {
                return None;
            }
            let n: Vec<f64> = parts[2..9].iter().map(|v| v.parse().expect("number")).collect();
            Some(BunnyScan {
                file: parts[1].to_string(),
                translation: [n[0], n[1], n[2]],
                rotation_wxyz: [n[6], -n[3], -n[4], -n[5]],
            })
        })
        .collect()
}

/// A zip archive of the ten bunny scans with their poses and `bun_zipper.ply` as ground truth.
pub fn bunny_archive(out: &Path) {
    let scans = bunny_scans();
    assert_eq!(scans.len(), 10);
    let mut zip = zip::ZipWriter::new(std::fs::File::create(out).expect("create archive"));
    let options = zip::write::SimpleFileOptions::default();
    let mut stations = Vec::new();
    for scan in &scans {
        let name = format!("scans/{}", scan.file);
        zip.start_file(&name, options).expect("entry");
        zip.write_all(&std::fs::read(data_dir().join("bunny").join(&scan.file)).expect("scan")).expect("write");
        stations.push(serde_json::json!({
            "id": scan.file.trim_end_matches(".ply"),
            "cloud": name,
            "pose": { "translation": scan.translation, "rotation_wxyz": scan.rotation_wxyz },
        }));
    }
    zip.start_file("gt/bun_zipper.ply", options).expect("entry");
    zip.write_all(&std::fs::read(data_dir().join("bunny/reconstruction/bun_zipper.ply")).expect("reference"))
        .expect("write");
    let manifest = serde_json::json!({
        "version": 1, "name": "Stanford bunny, 10 scans", "units": "m",
        "stations": stations, "ground_truth": { "mesh": "gt/bun_zipper.ply" },
    });
    zip.start_file("manifest.json", options).expect("entry");
    zip.write_all(manifest.to_string().as_bytes()).expect("write");
    zip.finish().expect("finish");
}

/// Writes a zip with the given entries (name, bytes).
pub fn zip_of(out: &Path, entries: &[(&str, &[u8])]) {
    let mut zip = zip::ZipWriter::new(std::fs::File::create(out).expect("create"));
    let options = zip::write::SimpleFileOptions::default();
    for (name, bytes) in entries {
        zip.start_file(*name, options).expect("entry");
        zip.write_all(bytes).expect("write");
    }
    zip.finish().expect("finish");
}

/// Vertices of a PLY file, read with our own reader.
pub fn ply_vertices(path: &Path) -> Vec<[f64; 3]> {
    let bytes = std::fs::read(path).expect("read ply");
    scanforge_formats::ply::read_ply(&bytes, &scanforge_formats::Limits::default()).expect("parse ply").cloud.positions
}
