//! Real scanner formats through `scanforge inspect`, `scanforge run` and the HTTP API: the counts
//! and poses stored in the real files, and hostile variants refused with a named problem.

mod common;

use common::*;
use std::io::Write;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

fn inspect(path: &Path) -> serde_json::Value {
    let out = Command::new(BIN).args(["inspect", "--json"]).arg(path).output().expect("inspect");
    assert!(out.status.success(), "{}: {}", path.display(), String::from_utf8_lossy(&out.stderr));
    serde_json::from_slice(&out.stdout).expect("JSON")
}

#[test]
fn inspect_reports_the_real_files_exact_counts_and_image_kinds() {
    let d = data_dir();
    let pump = inspect(&d.join("e57/pumpAVisualReferenceImage.e57"));
    assert_eq!(pump["points"], 155_201);
    assert_eq!(
        pump["stations"][0]["attributes"],
        serde_json::json!(["x", "y", "z", "red", "green", "blue", "intensity", "row", "column"])
    );
    assert_eq!(pump["stations"][0]["images"][0]["camera"], "visual");
    let bunny = inspect(&d.join("e57/bunny_10scans_posed.e57"));
    assert_eq!((bunny["points"].as_u64(), bunny["stations"].as_array().map(Vec::len)), (Some(362_272), Some(10)));
    assert_eq!(inspect(&d.join("laz/pine.laz"))["points"], 73_851);
    let images = inspect(&d.join("e57/cryinc_tiny_pc_and_images.e57"));
    let mut kinds: Vec<&str> = images["stations"][0]["images"]
        .as_array()
        .expect("images")
        .iter()
        .filter_map(|i| i["camera"].as_str())
        .collect();
    kinds.sort();
    assert_eq!(kinds, ["cylindrical", "pinhole", "spherical", "visual"]);
    // 360 spherical records, half of them flagged invalid: dropped and counted.
    let spherical = inspect(&d.join("e57/cryinc_tiny_spherical.e57"));
    assert_eq!((spherical["points"].as_u64(), spherical["dropped_non_finite"].as_u64()), (Some(180), Some(180)));
    // Scaled-integer and double coordinates of the same scan agree.
    let (int19, double) =
        (inspect(&d.join("e57/cryinc_bunnyInt19.e57")), inspect(&d.join("e57/cryinc_bunnyDouble.e57")));
    assert_eq!(int19["points"], double["points"]);
    for a in 0..3 {
        let (lo, hi) = (
            int19["bounds"]["min"][a].as_f64().expect("min") - double["bounds"]["min"][a].as_f64().expect("min"),
            int19["bounds"]["max"][a].as_f64().expect("max") - double["bounds"]["max"][a].as_f64().expect("max"),
        );
        assert!(lo.abs() < 1e-4 && hi.abs() < 1e-4, "axis {a}: {lo} {hi}");
    }
}

#[test]
fn archives_of_kitti_and_the_bunny_report_their_counts_and_poses() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let kitti = tmp.path().join("kitti.zip");
    kitti_archive(&kitti, 1);
    let info = inspect(&kitti);
    assert_eq!(info["points"], 115_384);
    assert_eq!(info["stations"][0]["attributes"], serde_json::json!(["x", "y", "z", "intensity", "ring"]));
    assert_eq!(info["stations"][0]["images"][0]["camera"], "pinhole");

    // The posed bunny E57 lands on the reference surface.
    let out = tmp.path().join("run");
    let run = Command::new(BIN)
        .arg("run")
        .arg(data_dir().join("e57/bunny_10scans_posed.e57"))
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run");
    assert!(run.status.success(), "{}", String::from_utf8_lossy(&run.stderr));
    let fused = ply_vertices(&out.join("fused.ply"));
    let bytes = std::fs::read(data_dir().join("bunny/reconstruction/bun_zipper.ply")).expect("reference");
    let reference = scanforge_formats::ply::read_ply(&bytes, &scanforge_formats::Limits::default()).expect("parse");
    let mesh = scanforge_geom::Mesh { vertices: reference.cloud.positions, faces: reference.faces, colors: None };
    let d = scanforge_geom::distances_to_mesh(&fused, &mesh);
    let s = scanforge_geom::DistanceSummary::of(&d).expect("points");
    eprintln!("bunny E57 → bun_zipper surface: median {:.3} mm, p95 {:.3} mm", s.median_m * 1e3, s.p95_m * 1e3);
    assert!(s.median_m < 0.0005, "{s:?}");

    // The same E57 uploaded bare over HTTP is a whole survey.
    let server = Server::start(&tmp.path().join("data"), 1);
    let bytes = std::fs::read(data_dir().join("e57/bunny_10scans_posed.e57")).expect("e57");
    let res = client()
        .post(server.url("/api/v1/jobs"))
        .header("content-type", "application/octet-stream")
        .body(bytes)
        .send()
        .expect("post");
    assert_eq!(res.status().as_u16(), 202);
    let id = res.json::<serde_json::Value>().expect("json")["id"].as_str().expect("id").to_string();
    assert_eq!(wait_for_job(&server, &id, Duration::from_secs(300))["state"], "succeeded");
    let metrics: serde_json::Value =
        client().get(server.url(&format!("/api/v1/jobs/{id}/metrics"))).send().expect("metrics").json().expect("json");
    assert_eq!((metrics["input"]["stations"].as_u64(), metrics["input"]["points"].as_u64()), (Some(10), Some(362_272)));
    // A KITTI archive and a tar.gz of the bunny run too.
    let (status, job) = upload(&server, &kitti, None);
    assert_eq!(status, 202, "{job}");
    assert_eq!(wait_for_job(&server, job["id"].as_str().expect("id"), Duration::from_secs(120))["state"], "succeeded");
    let targz = tmp.path().join("bunny.tar.gz");
    bunny_tar_gz(&targz);
    let (status, job) = upload(&server, &targz, None);
    assert_eq!(status, 202, "{job}");
    let job = wait_for_job(&server, job["id"].as_str().expect("id"), Duration::from_secs(300));
    assert_eq!(job["state"], "succeeded", "{job}");
    server.stop();
}

fn bunny_tar_gz(out: &Path) {
    let zip = out.with_extension("zip");
    bunny_archive(&zip);
    let mut archive = zip::ZipArchive::new(std::fs::File::open(&zip).expect("zip")).expect("zip");
    let gz = flate2::write::GzEncoder::new(std::fs::File::create(out).expect("create"), flate2::Compression::fast());
    let mut tar = tar::Builder::new(gz);
    for i in 0..archive.len() {
        let mut entry = archive.by_index(i).expect("entry");
        let mut bytes = Vec::new();
        std::io::Read::read_to_end(&mut entry, &mut bytes).expect("read");
        let mut header = tar::Header::new_ustar();
        header.set_size(bytes.len() as u64);
        header.set_mode(0o644);
        let name = entry.name().expect("name").to_string();
        tar.append_data(&mut header, name, bytes.as_slice()).expect("append");
    }
    tar.into_inner().expect("tar").finish().expect("gzip");
}

/// A tar whose entries are written with raw names and types (the `tar` crate refuses `..`).
fn raw_tar(out: &Path, entries: &[(&str, tar::EntryType, &[u8])]) {
    let mut tar = tar::Builder::new(std::fs::File::create(out).expect("create"));
    for (name, kind, data) in entries {
        let mut header = tar::Header::new_ustar();
        header.as_old_mut().name[..name.len()].copy_from_slice(name.as_bytes());
        header.set_entry_type(*kind);
        header.set_size(data.len() as u64);
        if kind.is_symlink() {
            header.set_link_name("/etc/passwd").expect("link");
        }
        header.set_mode(0o644);
        header.set_cksum();
        tar.append(&header, *data).expect("append");
    }
    tar.finish().expect("finish");
}

/// A hostile input: its name, how to build it, and what the refusal must say.
type Case = (&'static str, Box<dyn Fn(&Path)>, &'static str);

#[test]
fn hostile_tars_and_broken_clouds_are_refused_by_name() {
    let tmp = tempfile::tempdir().expect("tempdir");
    let manifest = br#"{"version": 1, "stations": [{"id": "a", "cloud": "a.ply"}]}"#;
    let cloud = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";
    let cases: Vec<Case> = vec![
        (
            "tar path traversal",
            Box::new(|p| {
                raw_tar(
                    p,
                    &[
                        ("manifest.json", tar::EntryType::Regular, manifest),
                        ("../../evil.ply", tar::EntryType::Regular, cloud),
                    ],
                )
            }),
            "leaves the archive root",
        ),
        (
            "tar symlink",
            Box::new(|p| {
                raw_tar(
                    p,
                    &[("manifest.json", tar::EntryType::Regular, manifest), ("a.ply", tar::EntryType::Symlink, b"")],
                )
            }),
            "links are not allowed",
        ),
        (
            "tar absolute path",
            Box::new(|p| {
                raw_tar(
                    p,
                    &[
                        ("manifest.json", tar::EntryType::Regular, manifest),
                        ("/etc/x.ply", tar::EntryType::Regular, cloud),
                    ],
                )
            }),
            "absolute paths",
        ),
        (
            "tar.gz bomb",
            Box::new(|p| {
                let gz = flate2::write::GzEncoder::new(
                    std::fs::File::create(p).expect("create"),
                    flate2::Compression::best(),
                );
                let mut tar = tar::Builder::new(gz);
                let zeros = vec![0u8; 64 << 20];
                let mut header = tar::Header::new_ustar();
                header.set_size(zeros.len() as u64);
                tar.append_data(&mut header, "a.ply", zeros.as_slice()).expect("append");
                tar.into_inner().expect("tar").finish().expect("gz");
            }),
            "zip bomb",
        ),
        (
            "truncated gzip",
            Box::new(|p| {
                bunny_tar_gz(p);
                let bytes = std::fs::read(p).expect("read");
                std::fs::write(p, &bytes[..bytes.len() / 2]).expect("cut");
            }),
            "corrupt or truncated",
        ),
        (
            "truncated LAZ",
            Box::new(|p| {
                let laz = std::fs::read(data_dir().join("laz/pine.laz")).expect("laz");
                zip_of(
                    p,
                    &[
                        ("manifest.json", br#"{"version": 1, "stations": [{"id": "a", "cloud": "pine.laz"}]}"#),
                        ("pine.laz", &laz[..laz.len() / 3]),
                    ],
                );
            }),
            "pine.laz",
        ),
        (
            "truncated KITTI",
            Box::new(|p| {
                zip_of(
                    p,
                    &[
                        ("manifest.json", br#"{"version": 1, "stations": [{"id": "a", "cloud": "v.bin"}]}"#),
                        ("v.bin", &[0u8; 16 * 10 + 5]),
                    ],
                );
            }),
            "not a multiple of 16",
        ),
        (
            "image smaller than its camera says",
            Box::new(|p| {
                let png = std::fs::read(data_dir().join("kitti/000000/image_2.png")).expect("png");
                let manifest = br#"{"version": 1, "stations": [{"id": "a", "cloud": "a.ply", "images": [{"file": "cam.png",
                    "camera": {"model": "pinhole", "fx": 700, "fy": 700, "cx": 600, "cy": 180, "width": 1242, "height": 375}}]}]}"#;
                let cloud = b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\nproperty float z\nend_header\n0 0 0\n";
                zip_of(p, &[("manifest.json", manifest), ("a.ply", cloud), ("cam.png", &png)]);
            }),
            "1224 × 370 pixels but its camera says 1242 × 375",
        ),
        (
            "XYZ with garbage",
            Box::new(|p| {
                zip_of(
                    p,
                    &[
                        ("manifest.json", br#"{"version": 1, "stations": [{"id": "a", "cloud": "a.xyz"}]}"#),
                        ("a.xyz", b"1 2 3\n4 5 6\n7 eight 9\n"),
                    ],
                );
            }),
            "line 3",
        ),
    ];
    let server = Server::start(&tmp.path().join("data"), 0);
    for (name, build, says) in cases {
        let path = tmp.path().join(name.replace(' ', "_"));
        build(&path);
        let (status, body) = upload(&server, &path, None);
        let message = body["error"]["message"].as_str().unwrap_or_default();
        assert!((400..500).contains(&status), "{name}: {status} {body}");
        assert!(message.contains(says), "{name}: {message:?} does not say {says:?}");
        let run =
            Command::new(BIN).arg("run").arg(&path).arg("--out").arg(tmp.path().join("cli")).output().expect("run");
        assert_eq!(run.status.code(), Some(1), "{name}");
    }
    let jobs: serde_json::Value = client().get(server.url("/api/v1/jobs")).send().expect("list").json().expect("json");
    assert_eq!(jobs["jobs"].as_array().map(Vec::len), Some(0));
    assert_eq!(
        std::fs::read_dir(server.data_dir.join("incoming")).expect("incoming").count(),
        0,
        "nothing left behind"
    );
    // Nothing escaped the data directory: no evil.ply anywhere near it.
    assert!(!tmp.path().join("evil.ply").exists() && !tmp.path().parent().expect("parent").join("evil.ply").exists());
    let _ = std::io::stdout().flush();
    server.stop();
}
