//! The queue survives a restart: a job accepted while no worker runs is processed by the next
//! server started on the same data directory.

mod common;

use common::*;
use std::time::Duration;

#[test]
fn a_job_queued_before_a_restart_runs_after_it() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("sample.zip");
    let made =
        std::process::Command::new(BIN).arg("sample").arg("--out").arg(&archive).status().expect("scanforge sample");
    assert!(made.success());
    let data = tmp.path().join("data");

    let first = Server::start(&data, 0);
    let (status, job) = upload(&first, &archive, Some(r#"{"thin": {"voxel_size_m": 0.01}}"#));
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().expect("id").to_string();
    let listed: serde_json::Value =
        client().get(first.url("/api/v1/jobs?state=queued")).send().expect("list").json().expect("json");
    assert_eq!(listed["jobs"][0]["id"], id.as_str());
    first.stop();

    let second = Server::start(&data, 1);
    let job = wait_for_job(&second, &id, Duration::from_secs(120));
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["attempt"], 1);
    assert_eq!(job["config"]["thin"]["voxel_size_m"], 0.01);
    let metrics: serde_json::Value =
        client().get(second.url(&format!("/api/v1/jobs/{id}/metrics"))).send().expect("metrics").json().expect("json");
    assert_eq!(metrics["config"]["thin"]["voxel_size_m"], 0.01, "the submitted configuration was used");
    // The sample's range noise is 2 mm (1 σ): the fused cloud sits within it.
    let median = metrics["ground_truth"]["median_distance_m"].as_f64().expect("median");
    assert!(median < 0.002, "median distance to the true room {median}");
    second.stop();
}
