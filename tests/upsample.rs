//! The upsampling stage (Wang et al.) on real data: the KITTI frame with three rings in four held
//! out (the paper's §4 protocol), and the sample room's panoramas against the true surface.

mod common;

use common::*;
use scanforge_formats::{Limits, LoadMode, load_survey};
use scanforge_geom::Survey;
use scanforge_pipeline::stages::upsample::{self, Method};
use scanforge_pipeline::{NoProgress, StageReport};

fn load(archive: &std::path::Path) -> Survey {
    load_survey(archive, &Limits::default(), LoadMode::WithImages).expect("loads").0
}

/// The shared KITTI frame with every `keep_every`-th ring as input, loaded with its photo (which
/// is read from the archive when used, so the directory is returned to keep it).
fn kitti_survey(keep_every: u16) -> (tempfile::TempDir, Survey) {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("kitti.zip");
    kitti_archive(&archive, keep_every);
    let survey = load(&archive);
    (tmp, survey)
}

fn run(survey: &Survey, params: &upsample::Params) -> (upsample::Upsampled, StageReport) {
    let mut report = StageReport::new(upsample::NAME);
    let out = upsample::run(survey, params, &NoProgress, &mut report).expect("runs");
    (out, report)
}

/// A method's row of a stage's scores (`held_out` or `against_surface`).
fn row<'a>(report: &'a StageReport, table: &str, method: &str) -> &'a serde_json::Value {
    report.extra[table].as_array().and_then(|rows| rows.iter().find(|r| r["method"] == method)).expect(method)
}

fn mean(report: &StageReport, table: &str, method: &str) -> f64 {
    row(report, table, method)["mean_m"].as_f64().expect("mean")
}

#[test]
fn kitti_ray_triangle_beats_the_baseline_and_visibility_helps() {
    let (_dir, survey) = kitti_survey(4);
    let (out, report) = run(&survey, &upsample::Params::default());
    let rt = row(&report, "held_out", "ray_triangle");
    eprintln!("held out: {}", report.extra["held_out"]);
    // Measured 0.095 m mean, σ 0.070, 0.25 % beyond 0.4 m (Table 1's RT rows: 0.089–0.13 m).
    assert!(rt["mean_m"].as_f64().expect("mean") < 0.11, "{rt}");
    assert!(rt["sigma_m"].as_f64().expect("σ") < 0.09, "{rt}");
    assert!(rt["beyond"][1].as_f64().expect("share") < 0.01, "{rt}");
    assert!(mean(&report, "held_out", "nearest") > 1.15 * mean(&report, "held_out", "ray_triangle"));
    // Interpolated points lie nearer the held-out rings than the kept rings do.
    assert!(mean(&report, "held_out", "input") > 1.5 * mean(&report, "held_out", "ray_triangle"));
    let in_view = report.extra["images"][0]["points_in_view"].as_u64().expect("count") as usize;
    assert!(out.dense.len() > 20 * in_view, "{} dense from {in_view}", out.dense.len());

    // Every dense point has the colour of the pixel it reprojects into, and a confidence.
    let image = &survey.stations[0].images[0];
    let pixels = image.pixels.as_ref().expect("deferred").get().expect("decodes");
    let to_camera = image.pose.inverse();
    let colors = out.dense.colors.as_ref().expect("coloured");
    for i in (0..out.dense.len()).step_by(997) {
        let px = image.camera.project(&to_camera.apply(&out.dense.positions[i]), pixels.width, pixels.height);
        let px = px.expect("in the picture");
        assert_eq!(Some(colors[i]), pixels.get(px[0] as i64, px[1] as i64), "point {i} at {px:?}");
    }
    let confidence = &out.dense.extras.iter().find(|(n, _)| n == upsample::CONFIDENCE).expect("confidence").1;
    assert_eq!(confidence.len(), out.dense.len());

    // A street is not all planes: there, ray-triangle beats ray-plane, as the paper found when
    // "the planar structure assumption is violated" (measured 0.095 against 0.151 m).
    assert!(mean(&report, "held_out", "ray_plane") > 1.2 * mean(&report, "held_out", "ray_triangle"));
    // The paper's mean-perimeter rule buys that accuracy with gaps: allowing triangles up to 4× the
    // mean fills them (held-out → dense mean measured 0.466 → 0.249 m) at a cost in accuracy
    // (0.095 → 0.158 m).
    let (_, loose) = run(&survey, &upsample::Params { max_perimeter_ratio: 4.0, ..Default::default() });
    let gaps = |r: &StageReport| {
        r.extra["held_out_to_dense"]
            .as_array()
            .and_then(|rows| rows.iter().find(|r| r["method"] == "ray_triangle"))
            .expect("row")["mean_m"]
            .as_f64()
            .expect("mean")
    };
    assert!(gaps(&loose) < 0.7 * gaps(&report), "{} vs {}", gaps(&loose), gaps(&report));
    assert!(mean(&loose, "held_out", "ray_triangle") > 1.3 * mean(&report, "held_out", "ray_triangle"));
    // Without the visibility test, points seen through gaps are triangulated too: worse.
    let (_, blind) = run(&survey, &upsample::Params { visibility: false, ..Default::default() });
    assert!(mean(&blind, "held_out", "ray_triangle") > 1.1 * mean(&report, "held_out", "ray_triangle"));
}

#[test]
fn the_sample_panoramas_upsample_onto_the_true_surface() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("room.zip");
    sample_archive(&archive);
    let survey = load(&archive);
    let (out, report) = run(&survey, &upsample::Params::default());
    eprintln!("against the surface: {}", report.extra["against_surface"]);
    let rt = row(&report, "against_surface", "ray_triangle");
    // Measured: 1.0 mm mean, 0.8 mm median (the scanner's noise is 2 mm σ; the input's mean 1.3 mm).
    assert!(rt["median_m"].as_f64().expect("median") < 0.0012, "{rt}");
    assert!(mean(&report, "against_surface", "ray_triangle") < mean(&report, "against_surface", "input"));
    assert!(mean(&report, "against_surface", "nearest") > 2.0 * mean(&report, "against_surface", "ray_triangle"));
    // The room is all planes, so the ray-plane method puts most points on them exactly (median
    // measured 0.0 mm against RT's 0.8 mm), with a tail where a segment spans two faces.
    let median = |m: &str| row(&report, "against_surface", m)["median_m"].as_f64().expect("median");
    assert!(median("ray_plane") < 0.5 * median("ray_triangle"), "{}", report.extra["against_surface"]);
    assert!(row(&report, "against_surface", "ray_plane")["beyond"][0].as_f64().expect("share") < 0.005);
    assert!(out.dense.len() as f64 > 2.5 * survey.point_count() as f64, "{} dense", out.dense.len());
    assert_eq!(report.extra["images"].as_array().map(Vec::len), Some(2), "both panoramas");
    assert_eq!(Method::ALL.len() + 1, report.extra["against_surface"].as_array().map_or(0, Vec::len));
}

/// §3.1: a camera turned by up to 1° (and shifted 5 cm) is turned back towards the calibration by
/// maximising the mutual information between the reflectance and the photo's grey levels.
#[test]
fn mutual_information_turns_a_misaligned_camera_back() {
    let (_dir, survey) = kitti_survey(1);
    let calibrated = survey.stations[0].images[0].pose;
    for (axis, deg, shift) in [
        ([0.0, 1.0, 0.0], 0.0, 0.0),
        ([0.0, 1.0, 0.0], 1.0, 0.0),
        ([1.0, 0.0, 0.0], 0.7, 0.05),
        ([0.0, 0.0, 1.0], 1.0, 0.05),
    ] {
        let half = f64::to_radians(deg) / 2.0;
        let turn = scanforge_geom::Pose::from_translation_wxyz(
            [shift, 0.0, 0.0],
            [half.cos(), axis[0] * half.sin(), axis[1] * half.sin(), axis[2] * half.sin()],
        )
        .expect("unit");
        let mut moved = survey.clone();
        moved.stations[0].images[0].pose = calibrated.compose(&turn);
        let params = upsample::Params { register: true, compare: false, ..Default::default() };
        let (_, report) = run(&moved, &params);
        let reg = &report.extra["images"][0]["registration"];
        let pose = &reg["camera_pose"];
        let t: Vec<f64> = pose["translation"].as_array().expect("t").iter().filter_map(|v| v.as_f64()).collect();
        let q: Vec<f64> = pose["rotation_wxyz"].as_array().expect("q").iter().filter_map(|v| v.as_f64()).collect();
        let refined =
            scanforge_geom::Pose::from_translation_wxyz([t[0], t[1], t[2]], [q[0], q[1], q[2], q[3]]).expect("pose");
        let before = moved.stations[0].images[0].pose.rotation_error_deg(&calibrated);
        let after = refined.rotation_error_deg(&calibrated);
        let moved_m = refined.translation_error(&calibrated);
        eprintln!(
            "{axis:?} {deg}° {shift} m: MI {} → {}, rotation error {before:.3}° → {after:.3}°, translation {moved_m:.3} m",
            reg["mi_before"], reg["mi_after"]
        );
        // Measured on this one frame (reflectance against grey): from the calibration the optimum
        // sits 0.19° / 2 cm away; from 0.7–1° off the rotation error falls to 0.34–0.66°.
        if deg == 0.0 {
            assert!(after < 0.3 && moved_m < 0.05, "{after}° {moved_m} m from the calibration");
        } else {
            let (mi_before, mi_after) = (reg["mi_before"].as_f64().expect("MI"), reg["mi_after"].as_f64().expect("MI"));
            assert!(mi_after > 1.15 * mi_before, "MI {mi_before} → {mi_after}");
            assert!(after < 0.85 * before, "rotation error {before}° → {after}°");
        }
    }
}

#[test]
fn the_simulated_office_panoramas_upsample_without_far_outliers() {
    // In a panorama a triangle's edges curve, so some pixel rays miss their 3-D triangle and met its
    // plane metres away (0.42 % of RT's points beyond 0.2 m here before the corner-range test).
    let tmp = tempfile::tempdir().expect("tempdir");
    let archive = tmp.path().join("office.zip");
    let sim = std::process::Command::new(BIN)
        .args(["simulate", "--scene", "office", "--points-per-station", "20000", "--panoramas", "256x128", "--out"])
        .arg(&archive)
        .output()
        .expect("simulate");
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let survey = load(&archive);
    let (_, report) = run(&survey, &upsample::Params::default());
    eprintln!("office: {}", report.extra["against_surface"]);
    let rt = row(&report, "against_surface", "ray_triangle");
    assert_eq!(rt["beyond"][0].as_f64(), Some(0.0), "{rt}");
    // Measured 1.5 mm mean against the scanner's own 1.8 mm (3 mm noise, 1 σ).
    assert!(mean(&report, "against_surface", "ray_triangle") < mean(&report, "against_surface", "input"));
    assert!(mean(&report, "against_surface", "nearest") > 2.0 * mean(&report, "against_surface", "ray_triangle"));
}
