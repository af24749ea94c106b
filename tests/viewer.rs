//! The viewer: our websocket speaks viser 1.1.1 as the real server does (checked with the
//! reference `dump_client.py` against the real server's dump), and the official client renders
//! our scenes in headless Chromium; the page uploads an archive and opens its viewer.
//! Needs Debian's chromium, `pip install websockets msgpack zstandard numpy` and
//! `scripts/fetch-viser-client` (`.ci/run` does all three).

mod common;

use common::*;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn finished_job(server: &Server, archive: &Path) -> String {
    let (status, job) = upload(server, archive, None);
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().expect("id").to_string();
    assert_eq!(wait_for_job(server, &id, Duration::from_secs(300))["state"], "succeeded");
    id
}

/// What the reference `dump_client.py` receives from our websocket for the job's scene.
fn dump_scene(server: &Server, id: &str, dir: &Path) -> String {
    let ws = server.url(&format!("/viewer/{id}")).replace("http://", "ws://");
    let out = dir.join("dump.txt");
    let run = Command::new("python3")
        .arg(data_dir().join("../viser/dump_client.py"))
        .args([ws.as_str(), "1.5"])
        .arg(dir.join("raw"))
        .arg(&out)
        .output()
        .expect("python3 dump_client.py");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    std::fs::read_to_string(&out).expect("the dump")
}

/// Message type → key list, and for some types their `props` keys, from a dump_client.py dump.
/// Per message type its key list, per type its props keys, and every `type:dtype` seen.
type DumpSummary = (BTreeMap<String, String>, BTreeMap<String, Vec<String>>, Vec<String>);

fn kinds(dump: &str) -> DumpSummary {
    let mut keys = BTreeMap::new();
    let mut props = BTreeMap::new();
    let mut dtypes = Vec::new();
    let mut current = String::new();
    for line in dump.lines() {
        let t = line.trim();
        if let Some(rest) = t.split_once("] type=").map(|(_, r)| r) {
            let (kind, k) = rest.split_once("  keys=").unwrap_or((rest, ""));
            current = kind.to_string();
            keys.insert(current.clone(), k.to_string());
        } else if let Some(body) = t.strip_prefix("props = {") {
            if ["PointCloudMessage", "GlbMessage", "FrameMessage"].contains(&current.as_str()) {
                let names: Vec<String> = body
                    .split(", ")
                    .filter_map(|part| part.split_once(": ").map(|(k, _)| k.to_string()))
                    .filter(|k| k.chars().all(|c| c.is_ascii_lowercase() || c == '_') && !k.is_empty())
                    .collect();
                props.entry(current.clone()).or_insert(names);
            }
            for piece in body.split("dtype=").skip(1) {
                dtypes.push(format!("{current}:{}", piece.split_whitespace().next().unwrap_or("")));
            }
        }
    }
    (keys, props, dtypes)
}

#[test]
fn the_websocket_speaks_viser_1_1_1_like_the_real_server() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("bunny.zip");
    bunny_archive(&archive);
    let server = Server::start(&tmp.path().join("data"), 1);
    let id = finished_job(&server, &archive);
    let ours = dump_scene(&server, &id, tmp.path());
    let real = std::fs::read_to_string(data_dir().join("../viser/viser-dump.txt")).expect("the real dump");

    // The handshake probes end exactly as with the real server.
    for probe in [
        "closed by server: code=1002 reason='Version mismatch. Client: unknown, Server: 1.1.1'",
        "closed by server: code=1002 reason='Version mismatch. Client: 1.0.0, Server: 1.1.1'",
        "accepted Sec-WebSocket-Protocol='viser-v1.1.1'",
    ] {
        assert!(ours.contains(probe) && real.contains(probe), "{probe}");
    }
    let (our_keys, our_props, our_dtypes) = kinds(&ours);
    let (real_keys, real_props, real_dtypes) = kinds(&real);
    for kind in [
        "FrameMessage",
        "PointCloudMessage",
        "GlbMessage",
        "SetOrientationMessage",
        "SetSceneNodeVisibilityMessage",
        "SetCameraPositionMessage",
        "SetCameraLookAtMessage",
        "GuiMarkdownMessage",
        "ReplayDoneMessage",
    ] {
        assert!(our_keys.contains_key(kind), "we send {kind}");
        assert_eq!(our_keys[kind], real_keys[kind], "{kind} keys");
    }
    for kind in ["FrameMessage", "PointCloudMessage", "GlbMessage"] {
        assert_eq!(our_props[kind], real_props[kind], "{kind} props");
    }
    // Colours are u8 as in the real dump; points are f32 where viser defaults to f16 (the
    // protocol note: the client takes the precision from the dtype; f16 would cost the bunny's
    // sub-millimetre detail), and our `precision` says so.
    assert!(
        our_dtypes.contains(&"PointCloudMessage:|u1".to_string())
            && real_dtypes.contains(&"PointCloudMessage:|u1".to_string())
    );
    assert!(our_dtypes.contains(&"PointCloudMessage:<f4".to_string()), "{our_dtypes:?}");
    assert!(ours.contains("precision: 'float32'") && !ours.contains("precision: 'float16'"));
    assert!(ours.contains("glb_data: <bin") && ours.contains("head=b'glTF\\x02"), "a GLB travels inline");
    assert!(ours.contains("_markdown: '**Job**"), "the metrics panel");
    for node in ["/fused", "/ground_truth", "/dedupe/removed", "/stations/bun000"] {
        assert!(ours.contains(&format!("name = '{node}'")), "the scene has {node}");
    }
    server.stop();
}

#[test]
fn a_kitti_job_shows_its_dense_cloud_coloured_by_confidence() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("kitti.zip");
    kitti_archive(&archive, 4);
    let server = Server::start(&tmp.path().join("data"), 1);
    let id = finished_job(&server, &archive);
    // The stage scored itself against the held-out rings: ray-triangle beats the baseline.
    let metrics: serde_json::Value =
        client().get(server.url(&format!("/api/v1/jobs/{id}/metrics"))).send().expect("metrics").json().expect("json");
    let stage =
        metrics["stages"].as_array().and_then(|s| s.iter().find(|s| s["name"] == "upsample")).expect("upsample");
    let mean = |method: &str| {
        stage["held_out"].as_array().and_then(|rows| rows.iter().find(|r| r["method"] == method)).expect(method)["mean_m"]
            .as_f64()
            .expect("mean")
    };
    assert!(mean("ray_triangle") < 0.85 * mean("nearest"), "{}", stage["held_out"]);
    // The dense cloud is downloadable as PLY and LAZ, each with every point.
    for name in ["dense.ply", "dense.laz"] {
        let bytes = client().get(server.url(&format!("/api/v1/jobs/{id}/artifacts/{name}"))).send().expect(name);
        assert_eq!(bytes.status().as_u16(), 200, "{name}");
        let path = tmp.path().join(name);
        std::fs::write(&path, bytes.bytes().expect("body")).expect("write");
        let inspect = Command::new(BIN).args(["inspect", "--json"]).arg(&path).output().expect("inspect");
        let info: serde_json::Value = serde_json::from_slice(&inspect.stdout).expect("json");
        assert_eq!(info["points"], stage["points_out"], "{name}: {info}");
    }
    // The scene has the dense cloud as its own node, and the client renders it.
    let dump = dump_scene(&server, &id, tmp.path());
    assert!(dump.contains("name = '/dense'"), "the scene has /dense");
    let shot = tmp.path().join("kitti.png");
    screenshot(&server.url(&format!("/viewer/{id}/")), &shot);
    let (coloured, _) = coloured_pixels(&shot, [0.0, 0.0, 1.0, 1.0]);
    eprintln!("kitti viewer: {coloured} coloured pixels");
    assert!(coloured > 3_000, "the street shows ({coloured} coloured pixels)");
    server.stop();
}

/// A stable screenshot of `url` in headless Chromium (also copied to `$SCANFORGE_SCREENSHOTS`).
fn screenshot(url: &str, out: &Path) {
    let run = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/shoot.py"))
        .arg(url)
        .arg(out)
        .output()
        .expect("python3 shoot.py");
    assert!(run.status.success() && out.exists(), "{}", String::from_utf8_lossy(&run.stderr));
    keep_screenshot(out);
}

fn keep_screenshot(shot: &Path) {
    if let Ok(dir) = std::env::var("SCANFORGE_SCREENSHOTS") {
        std::fs::create_dir_all(&dir).expect("screenshot dir");
        let name = shot.file_name().expect("name").to_string_lossy();
        std::fs::copy(shot, Path::new(&dir).join(format!("viewer-{name}"))).expect("copy");
    }
}

/// Pixels in the region (fractions of the picture) that are clearly coloured (not white, grey or
/// black), and those of the mesh's pink (its colour when it has none of its own) as lit.
fn coloured_pixels(png_path: &Path, region: [f64; 4]) -> (usize, usize) {
    let decoder = png::Decoder::new(std::fs::File::open(png_path).expect("png"));
    let mut reader = decoder.read_info().expect("png header");
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).expect("png frame");
    let channels = info.color_type.samples();
    let (w, h) = (info.width as usize, info.height as usize);
    let (x0, y0, x1, y1) = (
        (region[0] * w as f64) as usize,
        (region[1] * h as f64) as usize,
        (region[2] * w as f64) as usize,
        (region[3] * h as f64) as usize,
    );
    let (mut coloured, mut golden) = (0, 0);
    for y in y0..y1.min(h) {
        for x in x0..x1.min(w) {
            let i = (y * w + x) * channels;
            let (r, g, b) = (buf[i] as i32, buf[i + 1] as i32, buf[i + 2] as i32);
            if r.max(g).max(b) - r.min(g).min(b) > 40 {
                coloured += 1;
            }
            if r > 170 && r - g > 60 && b > 90 && b < r {
                golden += 1;
            }
        }
    }
    (coloured, golden)
}

const CENTRE: [f64; 4] = [0.3, 0.25, 0.7, 0.85];

#[test]
fn the_real_client_renders_bunny_and_sample_scenes_and_nothing_without_a_job() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (bunny, sample) = (tmp.path().join("bunny.zip"), tmp.path().join("sample.zip"));
    bunny_archive(&bunny);
    // A simulator job: the office scanned by the rig.
    let sim = Command::new(BIN)
        .args(["simulate", "--scene", "office", "--points-per-station", "40000", "--out"])
        .arg(&sample)
        .output()
        .expect("simulate");
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let server = Server::start(&tmp.path().join("data"), 1);
    let bunny_id = finished_job(&server, &bunny);
    let sample_id = finished_job(&server, &sample);

    let shot = tmp.path().join("bunny.png");
    screenshot(&server.url(&format!("/viewer/{bunny_id}/")), &shot);
    let (coloured, golden) = coloured_pixels(&shot, CENTRE);
    eprintln!("bunny viewer: {coloured} coloured pixels, {golden} of the mesh's pink");
    assert!(golden > 1_000, "the ground-truth mesh shows ({golden} pink pixels)");
    assert!(coloured > 5_000, "the geometry shows ({coloured} coloured pixels)");

    let shot = tmp.path().join("sample.png");
    screenshot(&server.url(&format!("/viewer/{sample_id}/")), &shot);
    let (coloured, _) = coloured_pixels(&shot, CENTRE);
    eprintln!("simulated office viewer: {coloured} coloured pixels");
    assert!(coloured > 5_000, "the office's furniture shows ({coloured} coloured pixels)");

    // Negative control: a job that does not exist renders nothing.
    let shot = tmp.path().join("none.png");
    screenshot(&server.url("/viewer/00000000-0000-0000-0000-000000000000/"), &shot);
    let (coloured, golden) = coloured_pixels(&shot, CENTRE);
    assert!(coloured < 50 && golden == 0, "no job, no geometry ({coloured}, {golden})");
    server.stop();
}

#[test]
fn the_page_uploads_an_archive_sees_it_succeed_and_opens_its_viewer() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sample = tmp.path().join("room.zip");
    sample_archive(&sample);
    let server = Server::start(&tmp.path().join("data"), 1);
    let shot = tmp.path().join("page.png");
    let run = Command::new("python3")
        .arg(Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/browser/drive_page.py"))
        .arg(&server.base)
        .arg(&sample)
        .arg(&shot)
        .output()
        .expect("python3 drive_page.py");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let result: serde_json::Value = serde_json::from_slice(&run.stdout).expect("the driver's JSON line");
    keep_screenshot(&shot);
    keep_screenshot(&shot.with_file_name("page-metrics.png"));
    keep_screenshot(&shot.with_file_name("page-upsample.png"));
    assert_eq!(result["state"], "succeeded");
    let job = result["job"].as_str().expect("job id");
    assert_eq!(result["viewer_src"], format!("/viewer/{job}/"));
    // The job really exists and came from the form: same bytes as the file chosen.
    let resource: serde_json::Value =
        client().get(server.url(&format!("/api/v1/jobs/{job}"))).send().expect("job").json().expect("json");
    assert_eq!(resource["input_name"], "room.zip");
    assert_eq!(resource["input_bytes"], std::fs::metadata(&sample).expect("size").len());
    // The accuracy histogram shows the job's own metrics: one bar per bin, every fused point counted.
    let metrics: serde_json::Value =
        client().get(server.url(&format!("/api/v1/jobs/{job}/metrics"))).send().expect("metrics").json().expect("json");
    let histogram = &metrics["ground_truth"]["histogram"];
    let bins = histogram["counts"].as_array().expect("counts");
    assert_eq!(result["histogram"]["bins"].as_u64(), Some(bins.len() as u64));
    let counted = bins.iter().filter_map(|c| c.as_u64()).sum::<u64>();
    assert_eq!(result["histogram"]["counted"].as_u64(), Some(counted));
    let fused = metrics["stages"].as_array().and_then(|s| s.last()).and_then(|s| s["points_out"].as_u64());
    assert_eq!(
        Some(counted + histogram["above"].as_u64().unwrap_or(0)),
        fused,
        "every fused point is in the histogram"
    );
    // The removal chart draws the dedupe stage's rows, bars in proportion to their rates.
    let stage = metrics["stages"].as_array().and_then(|s| s.iter().find(|s| s["name"] == "dedupe")).expect("dedupe");
    let rates: Vec<f64> =
        stage["comparison"].as_array().expect("rows").iter().filter_map(|r| r["removal_rate"].as_f64()).collect();
    let widths: Vec<f64> =
        result["removal_widths"].as_array().expect("widths").iter().filter_map(|v| v.as_f64()).collect();
    assert_eq!(widths.len(), 4, "ours, the paper's variant, uniform, curvature");
    let (widest, longest) = (rates.iter().copied().fold(0.0, f64::max), widths.iter().copied().fold(0.0, f64::max));
    for (w, r) in widths.iter().zip(&rates) {
        assert!((w / longest - r / widest).abs() < 0.01, "bar {w} for rate {r} of {rates:?}");
    }
    // The confidence histogram counts every dense point once; the table scores each method.
    let upsample =
        metrics["stages"].as_array().and_then(|s| s.iter().find(|s| s["name"] == "upsample")).expect("upsample");
    let confidence = &upsample["confidence_histogram"];
    let bins = confidence["counts"].as_array().expect("counts");
    assert_eq!(result["confidence"]["bins"].as_u64(), Some(bins.len() as u64));
    let counted = bins.iter().filter_map(|c| c.as_u64()).sum::<u64>();
    assert_eq!(result["confidence"]["counted"].as_u64(), Some(counted));
    assert_eq!(counted + confidence["above"].as_u64().unwrap_or(0), upsample["points_out"].as_u64().unwrap_or(0));
    assert!(counted > 100_000, "the panoramas of both stations were upsampled ({counted})");
    assert_eq!(result["surface_rows"], serde_json::json!(["ray_triangle", "ray_plane", "nearest", "input"]));
    // The embedded viewer shows geometry.
    let rect: Vec<f64> = result["viewer"].as_array().expect("rect").iter().filter_map(|v| v.as_f64()).collect();
    let decoder = png::Decoder::new(std::fs::File::open(&shot).expect("png"));
    let info = decoder.read_info().expect("png").info().clone();
    let (w, h) = (info.width as f64, info.height as f64);
    let region = [
        rect[0] / w + 0.05,
        rect[1] / h + 0.05,
        ((rect[0] + rect[2] * 0.7) / w).min(1.0),
        ((rect[1] + rect[3] * 0.95) / h).min(1.0),
    ];
    let (coloured, _) = coloured_pixels(&shot, region);
    eprintln!("page: job {job}, embedded viewer {coloured} coloured pixels");
    assert!(coloured > 3_000, "the embedded viewer shows the room ({coloured})");
    server.stop();
}

#[test]
fn an_open_viewer_follows_a_job_run_by_another_process() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let sample = tmp.path().join("room.zip");
    sample_archive(&sample);
    let data = tmp.path().join("data");
    let server = Server::start(&data, 0);
    let (_, job) = upload(&server, &sample, None);
    let id = job["id"].as_str().expect("id").to_string();
    let ws = server.url(&format!("/viewer/{id}")).replace("http://", "ws://");
    let out = tmp.path().join("live.txt");
    let mut dump = Command::new("python3")
        .arg(data_dir().join("../viser/dump_client.py"))
        .args([ws.as_str(), "8"])
        .arg(tmp.path().join("raw"))
        .arg(&out)
        .stdout(std::process::Stdio::null())
        .spawn()
        .expect("dump_client.py");
    // Once the viewer has its first frame, a separate worker runs the job.
    let first = tmp.path().join("raw");
    for _ in 0..200 {
        if std::fs::read_dir(&first).map(|d| d.count() > 0).unwrap_or(false) {
            break;
        }
        std::thread::sleep(Duration::from_millis(25));
    }
    let worker = KillOnDrop(
        Command::new(BIN)
            .args(["worker", "--data-dir"])
            .arg(&data)
            .env("RUST_LOG", "warn")
            .stdout(std::process::Stdio::null())
            .spawn()
            .expect("worker"),
    );
    assert!(dump.wait().expect("dump").success());
    drop(worker);
    let text = std::fs::read_to_string(&out).expect("dump");
    let frames: Vec<&str> = text.split("=== frame ").skip(1).collect();
    let (first, later) = frames.split_first().expect("frames");
    assert!(
        first.contains("State** queued") && !first.contains("name = '/fused'"),
        "the first frame shows the queued job"
    );
    let later = later.join("");
    assert!(
        later.contains("type=PointCloudMessage") && later.contains("name = '/fused'"),
        "the fused cloud arrives when the job is done"
    );
    assert!(later.contains("type=GuiUpdateMessage") && later.contains("succeeded"), "the status panel follows the job");
    server.stop();
}
