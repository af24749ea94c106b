//! `scanforge simulate`: deterministic archives with ground truth that the service ingests, and
//! the reconstruction paper's claim as a number: height-adjusted acquisition raises integrity.

mod common;

use common::*;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn simulate(out: &Path, args: &[&str]) -> serde_json::Value {
    let run = Command::new(BIN).arg("simulate").arg("--out").arg(out).args(args).output().expect("simulate");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    serde_json::from_slice(&run.stdout).expect("JSON summary")
}

#[test]
fn the_same_arguments_give_the_same_bytes() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let args = [
        "--scene",
        "corridor",
        "--points-per-station",
        "20000",
        "--seed",
        "5",
        "--pose-drift",
        "0.5,0.02",
        "--panoramas",
        "64x32",
    ];
    let (a, b) = (tmp.path().join("a.zip"), tmp.path().join("b.zip"));
    simulate(&a, &args);
    simulate(&b, &args);
    assert_eq!(std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    let other = tmp.path().join("c.zip");
    simulate(&other, &["--scene", "corridor", "--points-per-station", "20000", "--seed", "6"]);
    assert_ne!(std::fs::read(&a).expect("a"), std::fs::read(&other).expect("c"));
}

#[test]
fn adaptive_heights_raise_integrity_on_the_office() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let fixed = simulate(
        &tmp.path().join("f.zip"),
        &["--scene", "office", "--points-per-station", "60000", "--heights", "fixed"],
    );
    let adaptive = simulate(
        &tmp.path().join("a.zip"),
        &["--scene", "office", "--points-per-station", "60000", "--heights", "adaptive"],
    );
    let (f, a) = (fixed["integrity"].as_f64().expect("f"), adaptive["integrity"].as_f64().expect("a"));
    eprintln!(
        "office integrity at 10 mm: fixed {f:.3} ({} points), adaptive {a:.3} ({} points)",
        fixed["points"], adaptive["points"]
    );
    assert!(a > f + 0.05, "adaptive {a} vs fixed {f}");
    assert!(adaptive["points"].as_u64() > fixed["points"].as_u64(), "at the cost of more points");
    assert_eq!(fixed["heights_used_m"], serde_json::json!([1.9]));
    assert_eq!(adaptive["heights_used_m"], serde_json::json!([0.6, 1.9, 2.4]));
    // §3.2's trade-off: a coarser reference triggers fewer sectors, costing fewer points and
    // giving no more integrity, never less than fixed heights.
    let coarse = simulate(
        &tmp.path().join("c.zip"),
        &["--scene", "office", "--points-per-station", "60000", "--heights", "adaptive", "--reference-mm", "200"],
    );
    let (cp, ci) = (coarse["points"].as_u64().expect("points"), coarse["integrity"].as_f64().expect("integrity"));
    eprintln!("reference 200 mm: {cp} points, integrity {ci:.3}");
    assert!(cp < adaptive["points"].as_u64().expect("points") && cp >= fixed["points"].as_u64().expect("points"));
    assert!(ci <= a + 1e-9 && ci >= f - 1e-9, "{f} ≤ {ci} ≤ {a}");
}

#[test]
fn a_simulated_archive_with_panoramas_is_ingested_and_processed_by_the_service() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("office.zip");
    let summary = simulate(
        &archive,
        &["--scene", "office", "--points-per-station", "40000", "--panoramas", "128x64", "--pose-drift", "0.2,0.01"],
    );
    let out = Command::new(BIN).args(["inspect", "--json"]).arg(&archive).output().expect("inspect");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(info["points"], summary["points"]);
    assert_eq!(info["stations"].as_array().map(Vec::len), summary["stations"].as_u64().map(|n| n as usize));
    assert_eq!(info["stations"][0]["images"][0]["camera"], "equirectangular");
    assert_eq!(
        info["stations"][0]["attributes"],
        serde_json::json!(["x", "y", "z", "intensity", "ring", "time", "range", "incidence_deg"])
    );
    assert!(info["ground_truth"]["mesh_faces"].as_u64() > Some(5000));
    assert_eq!(info["ground_truth"]["poses"], summary["stations"]);

    let server = Server::start(&tmp.path().join("data"), 1);
    let (status, job) = upload(&server, &archive, None);
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().expect("id").to_string();
    assert_eq!(wait_for_job(&server, &id, Duration::from_secs(300))["state"], "succeeded");
    let metrics: serde_json::Value =
        client().get(server.url(&format!("/api/v1/jobs/{id}/metrics"))).send().expect("metrics").json().expect("json");
    // The drifted poses are what registration will fix; the pose errors are reported now.
    let poses = metrics["ground_truth"]["poses"].as_array().expect("pose errors");
    assert_eq!(poses.len() as u64, summary["stations"].as_u64().expect("n"));
    assert!(poses.iter().any(|p| p["translation_m"].as_f64() > Some(0.0)), "drift is visible");
    server.stop();
}

#[test]
fn the_warehouse_has_a_realistic_triangle_count() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let s = simulate(
        &tmp.path().join("w.zip"),
        &["--scene", "warehouse", "--points-per-station", "20000", "--spacing-m", "30"],
    );
    assert!(s["triangles"].as_u64() > Some(100_000), "{}", s["triangles"]);
    eprintln!(
        "warehouse: {} triangles, {:.0} rays/s (this build)",
        s["triangles"],
        s["rays_per_second"].as_f64().unwrap_or(0.0)
    );
}

#[test]
fn a_path_file_sets_the_stations() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let path = tmp.path().join("path.json");
    std::fs::write(&path, "[[1, 1], [7, 1]]").expect("write");
    let s = simulate(
        &tmp.path().join("p.zip"),
        &["--scene", "office", "--points-per-station", "10000", "--path", path.to_str().expect("utf8")],
    );
    // 6 m at 2 m spacing: stations at x = 1, 3, 5 and the end point 7.
    assert_eq!((s["path_stations"].as_u64(), s["stations"].as_u64()), (Some(4), Some(4)));
    let bad = Command::new(BIN)
        .args(["simulate", "--out"])
        .arg(tmp.path().join("q.zip"))
        .args(["--path", "/nonexistent/path.json"])
        .output()
        .expect("run");
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("reading the path file"));
}

#[test]
fn the_field_of_view_and_the_ring_sensors_are_configurable() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let full = simulate(&tmp.path().join("a.zip"), &["--scene", "corridor", "--points-per-station", "20000"]);
    let narrow = simulate(
        &tmp.path().join("b.zip"),
        &["--scene", "corridor", "--points-per-station", "20000", "--v-fov-deg", "-10,10"],
    );
    // A ±10° band sees no floor or ceiling close by: fewer returns per ray than 360° × 270°.
    assert!(narrow["points"].as_u64() < full["points"].as_u64(), "{} vs {}", narrow["points"], full["points"]);
    let vlp16 = tmp.path().join("c.zip");
    simulate(&vlp16, &["--scene", "corridor", "--points-per-station", "16000", "--lidar", "vlp16"]);
    let out = Command::new(BIN).args(["inspect", "--json"]).arg(&vlp16).output().expect("inspect");
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert!(info["stations"][0]["attributes"].as_array().expect("attrs").iter().any(|a| a == "ring"));
}
