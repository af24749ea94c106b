//! `scanforge inspect` and `scanforge sample` as a user runs them.

mod common;

use common::*;
use std::process::Command;

fn header_vertex_count(path: &std::path::Path) -> u64 {
    let text = std::fs::read(path).expect("read");
    let head = String::from_utf8_lossy(&text[..4096.min(text.len())]).to_string();
    head.lines().find_map(|l| l.strip_prefix("element vertex ")).expect("vertex element").trim().parse().expect("count")
}

#[test]
fn inspect_reports_stations_counts_and_poses_of_the_bunny_archive() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("bunny.zip");
    bunny_archive(&archive);
    let out = Command::new(BIN).args(["inspect", "--json"]).arg(&archive).output().expect("inspect");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    let scans = bunny_scans();
    let expected: u64 = scans.iter().map(|s| header_vertex_count(&data_dir().join("bunny").join(&s.file))).sum();
    assert_eq!(expected, 362_272, "the ten scans' headers");
    assert_eq!(info["points"], expected);
    let stations = info["stations"].as_array().expect("stations");
    assert_eq!(stations.len(), 10);
    assert_eq!(stations[1]["id"], "bun045");
    assert_eq!(stations[1]["points"], header_vertex_count(&data_dir().join("bunny/bun045.ply")));
    assert_eq!(stations[1]["attributes"], serde_json::json!(["x", "y", "z"]));
    // bun045's pose: translation as in bun.conf, rotation the conjugate of its quaternion.
    let t =
        [stations[1]["pose"][0][3].as_f64(), stations[1]["pose"][1][3].as_f64(), stations[1]["pose"][2][3].as_f64()];
    assert_eq!(t, [Some(-0.0520211), Some(-0.000383981), Some(-0.0109223)]);
    assert_eq!(info["ground_truth"]["mesh_vertices"], 35_947);
    assert_eq!(info["ground_truth"]["mesh_faces"], 69_451);
}

#[test]
fn inspect_reads_a_bare_cloud_and_refuses_garbage_by_name() {
    let out =
        Command::new(BIN).args(["inspect", "--json"]).arg(data_dir().join("bunny/top2.ply")).output().expect("inspect");
    assert!(out.status.success());
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(info["kind"], "cloud");
    assert_eq!(info["points"], header_vertex_count(&data_dir().join("bunny/top2.ply")));

    let tmp = tempfile::tempdir().expect("tempdir");
    let garbage = tmp.path().join("garbage.bin");
    std::fs::write(&garbage, b"\x00\x01garbage").expect("write");
    let out = Command::new(BIN).args(["inspect"]).arg(&garbage).output().expect("inspect");
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("not a recognised point-cloud format"), "{stderr}");
}

#[test]
fn sample_is_deterministic_and_valid() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let (a, b) = (tmp.path().join("a.zip"), tmp.path().join("b.zip"));
    for path in [&a, &b] {
        assert!(Command::new(BIN).arg("sample").arg("--out").arg(path).status().expect("sample").success());
    }
    assert_eq!(std::fs::read(&a).expect("a"), std::fs::read(&b).expect("b"));
    let out = Command::new(BIN).args(["inspect", "--json"]).arg(&a).output().expect("inspect");
    let info: serde_json::Value = serde_json::from_slice(&out.stdout).expect("JSON");
    assert_eq!(info["stations"].as_array().map(Vec::len), Some(2));
    assert_eq!(info["ground_truth"]["poses"], 2);
}
