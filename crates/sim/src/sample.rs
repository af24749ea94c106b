//! The sample archive a fresh install processes: a furnished 6 × 4 × 2.8 m room scanned from two
//! stations, each with a panorama 10 cm above its scanner (twice the scan's angular resolution,
//! for the upsampling stage), with the true surface and poses as ground truth.

use crate::{Scene, box_mesh};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanforge_geom::{PointCloud, Pose};
use std::io::{Cursor, Write};
use zip::write::SimpleFileOptions;

/// Range noise of the virtual scanner (1 σ), metres.
const RANGE_NOISE_M: f64 = 0.002;
const AZIMUTH_STEPS: usize = 360;
const ELEVATION_STEPS: usize = 180;
/// Each station's panorama: 0.5° per pixel, twice the scanner's resolution.
const PANORAMA: (u32, u32) = (720, 360);
/// The camera's place in the scanner frame.
const CAMERA_OFFSET_M: [f64; 3] = [0.0, 0.0, 0.1];

pub fn room() -> Scene {
    Scene::from_parts(&[
        (box_mesh([0.0, 0.0, 0.0], [6.0, 4.0, 2.8]), [205, 196, 180]),
        (box_mesh([2.0, 1.2, 0.0], [3.2, 1.8, 0.75]), [120, 80, 45]),
        (box_mesh([4.3, 2.8, 0.0], [4.7, 3.2, 2.8]), [60, 90, 170]),
        (box_mesh([0.0, 3.0, 0.0], [1.0, 4.0, 1.9]), [90, 140, 90]),
    ])
}

/// Scans `scene` from `pose` (sensor → world) with a full-sphere scanner; points in the sensor
/// frame, coloured by the surface they hit.
pub fn scan(scene: &Scene, pose: &Pose, rng: &mut ChaCha8Rng) -> PointCloud {
    let origin = pose.translation();
    let mut cloud = PointCloud { colors: Some(Vec::new()), ..Default::default() };
    let inverse = pose.inverse();
    for e in 0..ELEVATION_STEPS {
        let elevation = -std::f64::consts::FRAC_PI_2 + (e as f64 + 0.5) * std::f64::consts::PI / ELEVATION_STEPS as f64;
        for a in 0..AZIMUTH_STEPS {
            let azimuth = a as f64 * std::f64::consts::TAU / AZIMUTH_STEPS as f64;
            let local = [elevation.cos() * azimuth.cos(), elevation.cos() * azimuth.sin(), elevation.sin()];
            let world = pose.rotate(&local);
            let Some((range, color)) = scene.cast(origin, world, 50.0) else {
                continue;
            };
            // Box–Muller: a normal sample from two uniforms.
            let (u1, u2): (f64, f64) = (rng.random::<f64>().max(1e-12), rng.random());
            let noisy = range + RANGE_NOISE_M * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos();
            let hit = [origin[0] + world[0] * noisy, origin[1] + world[1] * noisy, origin[2] + world[2] * noisy];
            cloud.positions.push(inverse.apply(&hit));
            if let Some(colors) = cloud.colors.as_mut() {
                colors.push(color);
            }
        }
    }
    cloud
}

/// The sample as zip bytes, identical for the same seed.
pub fn two_station_room_archive(seed: u64) -> std::io::Result<Vec<u8>> {
    let scene = room();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let yaw = |angle: f64| [(angle / 2.0).cos(), 0.0, 0.0, (angle / 2.0).sin()];
    let poses = [
        ("s01", Pose::from_translation_wxyz([1.5, 1.0, 1.2], yaw(0.3))),
        ("s02", Pose::from_translation_wxyz([4.2, 1.6, 1.2], yaw(-1.1))),
    ];
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let options = SimpleFileOptions::default().last_modified_time(zip::DateTime::default());
    let mut stations = Vec::new();
    let mut truth = serde_json::Map::new();
    for (id, pose) in poses {
        let pose = pose.map_err(std::io::Error::other)?;
        let cloud = scan(&scene, &pose, &mut rng);
        let file = format!("scans/{id}.ply");
        zip.start_file(&file, options).map_err(std::io::Error::other)?;
        scanforge_formats::ply::write_cloud(&cloud, &mut zip)?;
        let pose_json = serde_json::json!({ "translation": pose.translation(), "rotation_wxyz": pose.rotation_wxyz() });
        let camera =
            Pose::from_translation_wxyz(CAMERA_OFFSET_M, [1.0, 0.0, 0.0, 0.0]).map_err(std::io::Error::other)?;
        let (w, h) = PANORAMA;
        let image = format!("pano/{id}.png");
        zip.start_file(&image, options).map_err(std::io::Error::other)?;
        zip.write_all(&crate::simulate::png_bytes(
            &crate::simulate::render_panorama(&scene, &pose.compose(&camera), w, h),
            w,
            h,
        )?)?;
        let image_json = serde_json::json!([{ "file": image, "camera": { "model": "equirectangular" },
            "pose": { "translation": CAMERA_OFFSET_M, "rotation_wxyz": [1.0, 0.0, 0.0, 0.0] } }]);
        stations.push(serde_json::json!({ "id": id, "cloud": file, "pose": pose_json, "platform_height": 1.2, "images": image_json }));
        truth.insert(id.to_string(), serde_json::json!({ "matrix": pose.to_matrix() }));
    }
    zip.start_file("gt/room.ply", options).map_err(std::io::Error::other)?;
    scanforge_formats::ply::write_mesh(&scene.mesh, &mut zip)?;
    let manifest = serde_json::json!({
        "version": 1,
        "name": "Sample: a furnished room, two stations",
        "units": "m",
        "stations": stations,
        "ground_truth": { "mesh": "gt/room.ply", "poses": truth },
    });
    zip.start_file("manifest.json", options).map_err(std::io::Error::other)?;
    zip.write_all(serde_json::to_string_pretty(&manifest).map_err(std::io::Error::other)?.as_bytes())?;
    Ok(zip.finish().map_err(std::io::Error::other)?.into_inner())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scans_lie_on_the_true_surface_within_the_noise() {
        let scene = room();
        let pose = Pose::from_translation_wxyz([1.5, 1.0, 1.2], [1.0, 0.0, 0.0, 0.0]).expect("unit");
        let cloud = scan(&scene, &pose, &mut ChaCha8Rng::seed_from_u64(1));
        // A closed room: every ray hits something.
        assert_eq!(cloud.len(), AZIMUTH_STEPS * ELEVATION_STEPS);
        let world: Vec<_> = cloud.positions.iter().map(|p| pose.apply(p)).collect();
        let d = scanforge_geom::distances_to_mesh(&world, &scene.mesh);
        let s = scanforge_geom::DistanceSummary::of(&d).expect("points");
        // |N(0, 2 mm)| has median 1.35 mm; incidence shrinks it along the surface normal.
        assert!(s.median_m < 0.0015 && s.p95_m < 0.005, "{s:?}");
    }

    #[test]
    fn same_seed_same_bytes() {
        let a = two_station_room_archive(3).expect("archive");
        assert_eq!(a, two_station_room_archive(3).expect("archive"));
        assert_ne!(a, two_station_room_archive(4).expect("archive"));
    }
}
