//! The columnar E57 decoder against the `e57` crate's own point reader, on every real E57 file in
//! `shared/data/e57/`: the same stations, the same points bit for bit, the same colours,
//! intensities, row/column indices and invalid counts.

use e57::{CartesianCoordinate, E57Reader};
use scanforge_formats::Limits;
use scanforge_formats::e57::read_e57;
use std::path::{Path, PathBuf};

fn e57_files() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/e57");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .expect("shared/data/e57")
        .map(|e| e.expect("entry").path())
        .filter(|p| p.extension().is_some_and(|x| x == "e57"))
        .collect();
    files.sort();
    files
}

/// What the crate's point reader yields for one scan, in the scan's frame, with the conventions
/// the columnar decoder documents (invalid points dropped, intensity as grey where colour is invalid).
struct Oracle {
    positions: Vec<[f64; 3]>,
    colors: Vec<[u8; 3]>,
    intensity: Vec<f32>,
    row_col: Vec<[i32; 2]>,
    invalid: usize,
}

fn oracle(path: &Path) -> Vec<Oracle> {
    let mut reader = E57Reader::from_file(path).expect("crate opens it");
    let mut scans = Vec::new();
    for pc in reader.pointclouds() {
        let mut points = reader.pointcloud_simple(&pc).expect("crate reads it");
        points.apply_pose(false);
        let mut o = Oracle { positions: vec![], colors: vec![], intensity: vec![], row_col: vec![], invalid: 0 };
        for p in points {
            let p = p.expect("point");
            let CartesianCoordinate::Valid { x, y, z } = p.cartesian else {
                o.invalid += 1;
                continue;
            };
            if ![x, y, z].iter().all(|v| v.is_finite()) {
                o.invalid += 1;
                continue;
            }
            o.positions.push([x, y, z]);
            let rgb = p.color.map(|c| [c.red, c.green, c.blue]).unwrap_or([0.0; 3]);
            o.colors.push(rgb.map(|v| (v * 255.0).round().clamp(0.0, 255.0) as u8));
            o.intensity.push(p.intensity.unwrap_or(0.0));
            o.row_col.push([p.row as i32, p.column as i32]);
        }
        scans.push(o);
    }
    scans
}

#[test]
fn the_columnar_decoder_agrees_with_the_crates_point_reader_on_every_real_file() {
    let files = e57_files();
    assert!(files.len() >= 8, "expected the real E57 files, found {files:?}");
    let mut compared = 0usize;
    for path in &files {
        let name = path.file_name().and_then(|n| n.to_str()).unwrap_or_default().to_string();
        let bytes = std::fs::read(path).expect("read");
        let (stations, dropped) = read_e57(&bytes, &Limits::default()).unwrap_or_else(|e| panic!("{name}: {e}"));
        let expected = oracle(path);
        assert_eq!(stations.len(), expected.len(), "{name}: scans");
        for (station, want) in stations.iter().zip(&expected) {
            let c = &station.cloud;
            assert_eq!(c.positions, want.positions, "{name} {}: positions", station.id);
            if let Some(colors) = &c.colors {
                assert_eq!(colors, &want.colors, "{name} {}: colours", station.id);
            }
            if let Some(intensity) = &c.intensity {
                assert_eq!(intensity, &want.intensity, "{name} {}: intensity", station.id);
            }
            if let Some(row_col) = &c.row_col {
                assert_eq!(row_col, &want.row_col, "{name} {}: row/column", station.id);
            }
            let invalid = dropped.iter().find(|(id, _)| id == &station.id).map_or(0, |(_, n)| *n);
            assert_eq!(invalid, want.invalid, "{name} {}: invalid points", station.id);
            compared += c.len();
        }
    }
    // 362 272 (bunny) + 155 201 (pumpA) + 2 × 30 571 (Int19, Double) and the small files.
    assert!(compared > 578_000, "compared {compared} points");
}

#[test]
fn the_normals_extension_is_read_as_unit_normals() {
    let path = e57_files().into_iter().find(|p| p.ends_with("testWithNormals.e57")).expect("testWithNormals.e57");
    let (stations, _) = read_e57(&std::fs::read(&path).expect("read"), &Limits::default()).expect("reads");
    let normals = stations[0].cloud.normals.as_ref().expect("normals kept");
    assert_eq!(normals.len(), stations[0].cloud.len());
    for n in normals {
        let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
        assert!((length - 1.0).abs() < 1e-3, "normal {n:?} has length {length}");
    }
}

/// A scan whose XML claims more points than its binary section can hold is refused before anything
/// that size is allocated, and one cut short names how far its data went.
#[test]
fn lying_point_counts_and_cut_sections_are_refused_with_the_scan_named() {
    let path = e57_files().into_iter().find(|p| p.ends_with("cryinc_bunnyInt19.e57")).expect("Int19");
    let real = std::fs::read(&path).expect("read");
    let at = real.windows(19).position(|w| w == b"recordCount=\"30571\"").expect("the count in the XML");

    let mut lying = real.clone();
    lying[at + 13..at + 18].copy_from_slice(b"99999");
    scanforge_formats::e57::reseal(&mut lying, 1024);
    let error = read_e57(&lying, &Limits::default()).expect_err("refused").to_string();
    assert!(error.contains("data3D[0]") && error.contains("declares 99999 points"), "{error}");

    // Fewer points declared than stored is fine (the rest is ignored); the data ending early is not:
    // zero the packets after the first page of data and reseal.
    let mut cut = real.clone();
    cut[2048..at - 4096].fill(0);
    scanforge_formats::e57::reseal(&mut cut, 1024);
    let error = read_e57(&cut, &Limits::default()).expect_err("refused").to_string();
    assert!(error.contains("data3D[0]") && error.contains("corrupt"), "{error}");
}
