//! The first path end to end on real data: the ten Stanford bunny scans with their `bun.conf`
//! poses, uploaded to the real server, fused, downloaded and checked against `bun_zipper.ply`.

mod common;

use common::*;
use std::time::Duration;

#[test]
fn bunny_upload_fuses_onto_the_reference_and_matches_the_cli() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("bunny.zip");
    bunny_archive(&archive);
    let server = Server::start(&tmp.path().join("data"), 1);

    let (status, job) = upload(&server, &archive, None);
    assert_eq!(status, 202, "{job}");
    let id = job["id"].as_str().expect("id").to_string();
    assert_eq!(job["state"], "queued");

    let job = wait_for_job(&server, &id, Duration::from_secs(300));
    assert_eq!(job["state"], "succeeded", "{job}");
    assert_eq!(job["attempt"], 1);
    assert_eq!(job["progress"], 1.0);
    let names: Vec<&str> =
        job["artifacts"].as_array().expect("artifacts").iter().filter_map(|a| a["name"].as_str()).collect();
    assert_eq!(names, ["fused.laz", "fused.ply", "metrics.json", "removed.ply"]);

    let fused_path = tmp.path().join("fused.ply");
    let bytes = client()
        .get(server.url(&format!("/api/v1/jobs/{id}/artifacts/fused.ply")))
        .send()
        .expect("download")
        .bytes()
        .expect("body");
    std::fs::write(&fused_path, &bytes).expect("save");
    let fused = ply_vertices(&fused_path);
    let reference = ply_vertices(&data_dir().join("bunny/reconstruction/bun_zipper.ply"));
    assert_eq!(reference.len(), 35_947);
    let d = scanforge_geom::distances_to_points(&fused, &reference);
    let summary = scanforge_geom::DistanceSummary::of(&d).expect("points");
    let within_2mm = scanforge_geom::fraction_within(&d, 0.002);
    eprintln!(
        "bunny: {} fused points, median {:.3} mm, p95 {:.3} mm, {:.1} % within 2 mm",
        fused.len(),
        summary.median_m * 1e3,
        summary.p95_m * 1e3,
        within_2mm * 100.0
    );
    assert!(summary.median_m < 0.001, "median distance to the reference vertices {} m", summary.median_m);
    assert!(within_2mm >= 0.90, "only {within_2mm} of the points within 2 mm");

    // The metrics document agrees and carries the accuracy against the reference surface.
    let metrics: serde_json::Value =
        client().get(server.url(&format!("/api/v1/jobs/{id}/metrics"))).send().expect("metrics").json().expect("json");
    assert_eq!(metrics["input"]["stations"], 10);
    let input_points = metrics["input"]["points"].as_u64().expect("points");
    assert!(input_points > 300_000, "{input_points}");
    assert_eq!(metrics["stages"].as_array().expect("stages").last().expect("write")["points_out"], fused.len());
    assert!(metrics["ground_truth"]["median_distance_m"].as_f64().expect("median") < 0.001);
    overlap_redundancy_is_removed_at_less_cost_than_the_baselines(&server, &id, &metrics, fused.len());

    // The same archive through `scanforge run` gives the same cloud size.
    let out = tmp.path().join("cli");
    let run = std::process::Command::new(BIN)
        .arg("run")
        .arg(&archive)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("scanforge run");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    assert!(String::from_utf8_lossy(&run.stdout).contains("from 10 stations"));
    assert_eq!(ply_vertices(&out.join("fused.ply")).len(), fused.len());
    // The LAZ artifact holds the same points, to its 0.1 mm resolution.
    let laz = std::fs::read(out.join("fused.laz")).expect("fused.laz");
    let (from_laz, _) =
        scanforge_formats::read_cloud_file(&laz, "fused.laz", &scanforge_formats::Limits::default()).expect("LAZ");
    assert_eq!(from_laz.len(), fused.len());
    assert!(from_laz.positions.iter().zip(&fused).all(|(a, b)| (0..3).all(|k| (a[k] - b[k]).abs() <= 5.1e-5)));
    server.stop();
}

/// Li et al. §4 on the ten real, overlapping bunny scans: the overlap is found, replaced by
/// Gaussian barycentres, and compared at the same removal rate with uniform and curvature sampling
/// (their Table 1), each costed against `bun_zipper.ply`.
fn overlap_redundancy_is_removed_at_less_cost_than_the_baselines(
    server: &Server,
    id: &str,
    metrics: &serde_json::Value,
    fused: usize,
) {
    let stage = metrics["stages"].as_array().expect("stages").iter().find(|s| s["name"] == "dedupe").expect("dedupe");
    let (before, rate) = (stage["points_in"].as_u64().expect("in"), stage["removal_rate"].as_f64().expect("rate"));
    // Ten scans all round the bunny overlap heavily: about half the thinned points are redundant.
    assert!((0.35..0.65).contains(&rate), "removal rate {rate}");
    // Every point is accounted for: kept, or replaced (in removed.ply) by one of the barycentres.
    let removed = client()
        .get(server.url(&format!("/api/v1/jobs/{id}/artifacts/removed.ply")))
        .send()
        .expect("removed.ply")
        .bytes()
        .expect("body");
    let removed = scanforge_formats::ply::read_ply(&removed, &scanforge_formats::Limits::default()).expect("PLY");
    let barycentres = stage["barycentres"].as_u64().expect("barycentres") as usize;
    assert_eq!(fused + removed.cloud.len() - barycentres, before as usize);

    let rows = stage["comparison"].as_array().expect("comparison rows");
    let row =
        |prefix: &str| rows.iter().find(|r| r["method"].as_str().is_some_and(|m| m.starts_with(prefix))).expect(prefix);
    let figure = |r: &serde_json::Value, key: &str| r[key].as_f64().unwrap_or_else(|| panic!("{key} in {r}"));
    let (ours, uniform, curvature) = (row("gaussian barycentres, voxel"), row("uniform"), row("curvature"));
    row("gaussian barycentres, box overlap");
    for r in rows {
        eprintln!(
            "dedupe: {:<42} {:>7} kept, {:5.1} % removed, {:.3} s, Chamfer {:.3} mm, Hausdorff {:.2} mm, accuracy {:.3} mm, completeness {:.4}",
            r["method"].as_str().unwrap_or_default(),
            r["points_after"],
            figure(r, "removal_rate") * 100.0,
            figure(r, "seconds"),
            figure(r, "chamfer_m") * 1e3,
            figure(r, "hausdorff_m") * 1e3,
            figure(r, "accuracy_median_m") * 1e3,
            figure(r, "completeness"),
        );
    }
    // The baselines are tuned to the same removal rate.
    for baseline in [uniform, curvature] {
        assert!((figure(baseline, "removal_rate") - rate).abs() < 0.005, "{baseline}");
    }
    // At that rate the barycentres lie closer to the true surface than uniform sampling's kept
    // points (measured 0.056 against 0.068 mm) and leave no hole, where curvature sampling empties
    // flat parts (Hausdorff 79 mm, completeness 96 %).
    assert!(figure(ours, "accuracy_median_m") < 0.95 * figure(uniform, "accuracy_median_m"), "{ours} vs {uniform}");
    assert!(figure(ours, "completeness") > 0.999, "{ours}");
    assert!(figure(ours, "hausdorff_m") < figure(curvature, "hausdorff_m"), "{ours} vs {curvature}");
    assert!(figure(ours, "completeness") > figure(curvature, "completeness"), "{ours} vs {curvature}");
}
