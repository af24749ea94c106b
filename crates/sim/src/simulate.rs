//! `scanforge simulate`: a scene, the rig driving its path, and a scan archive with ground truth
//! (`shared/design/scan-archive.md`): clouds in each station's sensor frame with the drifted
//! pose in `pose`, the true poses and the true surface in `ground_truth`, panoramas when asked.
//! Integrity (Li et al.'s completeness) is the share of the true surface within τ of a scanned
//! point, from a uniform sample of the surface.

use crate::rig::{self, Heights, Lidar};
use crate::scenes::{self, SceneKind};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use scanforge_geom::{Mesh, PointCloud, Pose};
use std::io::{Cursor, Write};
use std::time::Instant;
use zip::write::SimpleFileOptions;

#[derive(Debug, Clone, PartialEq)]
pub struct Options {
    pub scene: SceneKind,
    pub seed: u64,
    pub lidar: Lidar,
    pub heights: Heights,
    /// §3.2's reference distance for the adaptive rule.
    pub reference_m: f64,
    /// Random-walk drift added per station to the recorded pose: degrees of yaw and metres.
    pub drift_deg: f64,
    pub drift_m: f64,
    /// Equirectangular panorama size per main station, or none.
    pub panorama: Option<(u32, u32)>,
    pub spacing_m: f64,
    /// Waypoints to drive instead of the scene's own path (`--path FILE`).
    pub path: Option<Vec<[f64; 2]>>,
    /// Integrity threshold τ and the number of surface samples it is measured on.
    pub tau_m: f64,
    pub integrity_samples: usize,
}

impl Options {
    pub fn new(scene: SceneKind) -> Options {
        Options {
            scene,
            seed: 1,
            lidar: Lidar::paper(200_000),
            heights: Heights::Fixed,
            reference_m: 0.010,
            drift_deg: 0.0,
            drift_m: 0.0,
            panorama: None,
            spacing_m: 2.0,
            path: None,
            tau_m: 0.010,
            integrity_samples: 100_000,
        }
    }
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Acquisition {
    pub id: String,
    pub height_m: f64,
    pub pitch_deg: f64,
    pub points: usize,
    /// Range jumps above the reference between consecutive samples (the §3.2 trigger).
    pub jumps: usize,
    /// Azimuth sectors (of 12) scanned: all for the main acquisition, the convex ones for the
    /// lowered and raised ones.
    pub sectors: usize,
}

#[derive(Debug, Clone, serde::Serialize)]
pub struct Summary {
    pub scene: SceneKind,
    pub heights: Heights,
    pub reference_mm: f64,
    pub triangles: usize,
    pub path_stations: usize,
    pub stations: usize,
    pub points: usize,
    pub heights_used_m: Vec<f64>,
    pub integrity: f64,
    pub tau_mm: f64,
    pub rays: usize,
    pub raycast_seconds: f64,
    pub rays_per_second: f64,
    pub acquisitions: Vec<Acquisition>,
}

/// Simulates the survey and returns the archive's bytes (identical for identical options).
pub fn simulate(options: &Options) -> std::io::Result<(Vec<u8>, Summary)> {
    let site = scenes::build(options.scene, options.seed);
    let scene = &site.scene;
    let mut rng = ChaCha8Rng::seed_from_u64(options.seed ^ 0xD1F7);
    let mut acquisitions = Vec::new();
    let mut clouds: Vec<(String, PointCloud, Pose, Pose)> = Vec::new();
    let mut drift = Pose::identity();
    let (mut rays, mut seconds) = (0usize, 0.0f64);
    let path = rig::stations_along(options.path.as_deref().unwrap_or(&site.path), options.spacing_m);
    for (k, &(xy, yaw)) in path.iter().enumerate() {
        // IMU-like drift: a random walk in yaw and position, carried from station to station.
        if options.drift_deg > 0.0 || options.drift_m > 0.0 {
            let n = |rng: &mut ChaCha8Rng| rng.random::<f64>() * 2.0 - 1.0;
            let step =
                Pose::from_translation_wxyz([n(&mut rng) * options.drift_m, n(&mut rng) * options.drift_m, 0.0], {
                    let a = n(&mut rng) * options.drift_deg.to_radians() / 2.0;
                    [a.cos(), 0.0, 0.0, a.sin()]
                })
                .unwrap_or_default();
            drift = step.compose(&drift);
        }
        let mut plan = vec![("a", rig::MAIN_HEIGHT_M, 0.0)];
        let main = rig::sensor_pose(xy, rig::MAIN_HEIGHT_M, yaw, 0.0);
        let started = Instant::now();
        let (cloud, per_sector) =
            rig::scan_sectors(scene, &main, &options.lidar, options.seed, (3 * k) as u64, options.reference_m, None);
        seconds += started.elapsed().as_secs_f64();
        rays += options.lidar.rays();
        // §3.2: where the jumps are (per 30° sector), stop and scan lower and higher toward them.
        let rays_per_sector = (options.lidar.rays() / rig::SECTORS).max(1) as f64;
        let convex: [bool; rig::SECTORS] =
            std::array::from_fn(|s| per_sector[s] as f64 * 1000.0 / rays_per_sector > rig::JUMPS_PER_MILLE);
        let convex_sectors = convex.iter().filter(|c| **c).count();
        if options.heights == Heights::Adaptive && convex_sectors > 0 {
            plan.push(("l", rig::LOW_HEIGHT_M, rig::TILT_DEG));
            plan.push(("h", rig::HIGH_HEIGHT_M, -rig::TILT_DEG));
        }
        for (i, &(suffix, height, pitch)) in plan.iter().enumerate() {
            let id = format!("s{k:02}{suffix}");
            let pose = rig::sensor_pose(xy, height, yaw, pitch);
            let (cloud, jumps, sectors) = if i == 0 {
                (cloud.clone(), per_sector.iter().sum(), rig::SECTORS)
            } else {
                let started = Instant::now();
                let (scanned, j) = rig::scan_sectors(
                    scene,
                    &pose,
                    &options.lidar,
                    options.seed,
                    (3 * k + i) as u64,
                    options.reference_m,
                    Some(&convex),
                );
                seconds += started.elapsed().as_secs_f64();
                rays += options.lidar.rays() * convex_sectors / rig::SECTORS;
                (scanned, j.iter().sum(), convex_sectors)
            };
            acquisitions.push(Acquisition {
                id: id.clone(),
                height_m: height,
                pitch_deg: pitch,
                points: cloud.len(),
                jumps,
                sectors,
            });
            // The recorded pose carries the drift; the true one goes to ground truth.
            let recorded = Pose(drift.0 * pose.0);
            clouds.push((id, cloud, recorded, pose));
        }
    }
    let integrity = integrity(&scene.mesh, &clouds, options.tau_m, options.integrity_samples, options.seed);
    let mut heights: Vec<f64> = acquisitions.iter().map(|a| a.height_m).collect();
    heights.sort_by(f64::total_cmp);
    heights.dedup();
    let summary = Summary {
        scene: options.scene,
        heights: options.heights,
        reference_mm: options.reference_m * 1000.0,
        triangles: scene.triangles(),
        path_stations: path.len(),
        stations: clouds.len(),
        points: clouds.iter().map(|c| c.1.len()).sum(),
        heights_used_m: heights,
        integrity,
        tau_mm: options.tau_m * 1000.0,
        rays,
        raycast_seconds: seconds,
        rays_per_second: rays as f64 / seconds.max(1e-9),
        acquisitions,
    };
    let archive = write_archive(options, scene, &clouds)?;
    Ok((archive, summary))
}

/// Share of the true surface within `tau` of some scanned point, on `samples` area-uniform
/// samples of the mesh (seeded).
pub fn integrity(mesh: &Mesh, clouds: &[(String, PointCloud, Pose, Pose)], tau: f64, samples: usize, seed: u64) -> f64 {
    let world: Vec<[f64; 3]> =
        clouds.iter().flat_map(|(_, c, _, truth)| c.positions.iter().map(move |p| truth.apply(p))).collect();
    let surface = mesh.surface_samples(samples, seed);
    let d = scanforge_geom::distances_to_points(&surface, &world);
    scanforge_geom::fraction_within(&d, tau)
}

/// An equirectangular panorama (upsampling paper Eq. 1–2) from `pose` (camera → world): the hit
/// surface's colour, lit by the view direction.
pub fn render_panorama(scene: &crate::Scene, pose: &Pose, width: u32, height: u32) -> Vec<u8> {
    use rayon::prelude::*;
    let origin = pose.translation();
    (0..height)
        .into_par_iter()
        .flat_map_iter(|r| {
            let theta = (r as f64 + 0.5) / height as f64 * std::f64::consts::PI;
            (0..width).flat_map(move |c| {
                let phi = ((c as f64 + 0.5) / width as f64 - 0.5) * std::f64::consts::TAU;
                let local = [theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()];
                let dir = pose.rotate(&local);
                match scene.hit(origin, dir, 60.0) {
                    Some(hit) => {
                        let shade = 0.35
                            + 0.65
                                * (-(hit.normal[0] * dir[0] + hit.normal[1] * dir[1] + hit.normal[2] * dir[2]))
                                    .clamp(0.0, 1.0);
                        hit.color.map(|v| (v as f64 * shade) as u8)
                    }
                    None => [170, 200, 235],
                }
            })
        })
        .collect()
}

pub(crate) fn png_bytes(rgb: &[u8], width: u32, height: u32) -> std::io::Result<Vec<u8>> {
    let mut out = Vec::new();
    {
        let mut encoder = png::Encoder::new(&mut out, width, height);
        encoder.set_color(png::ColorType::Rgb);
        encoder.set_depth(png::BitDepth::Eight);
        let mut writer = encoder.write_header().map_err(std::io::Error::other)?;
        writer.write_image_data(rgb).map_err(std::io::Error::other)?;
    }
    Ok(out)
}

fn write_archive(
    options: &Options,
    scene: &crate::Scene,
    clouds: &[(String, PointCloud, Pose, Pose)],
) -> std::io::Result<Vec<u8>> {
    let mut zip = zip::ZipWriter::new(Cursor::new(Vec::new()));
    let stored = SimpleFileOptions::default().last_modified_time(zip::DateTime::default());
    let mut stations = Vec::new();
    let mut truth = serde_json::Map::new();
    let camera_offset = Pose::from_translation_wxyz([0.0, 0.0, 0.12], [1.0, 0.0, 0.0, 0.0]).unwrap_or_default();
    for (id, cloud, recorded, true_pose) in clouds {
        let file = format!("scans/{id}.ply");
        zip.start_file(&file, stored).map_err(std::io::Error::other)?;
        scanforge_formats::ply::write_cloud(cloud, &mut zip)?;
        let mut images = Vec::new();
        if let (Some((w, h)), true) = (options.panorama, id.ends_with('a')) {
            let rgb = render_panorama(scene, &true_pose.compose(&camera_offset), w, h);
            let image = format!("pano/{id}.png");
            zip.start_file(&image, stored).map_err(std::io::Error::other)?;
            zip.write_all(&png_bytes(&rgb, w, h)?)?;
            images.push(serde_json::json!({"file": image, "camera": {"model": "equirectangular"}, "pose": {"translation": [0.0, 0.0, 0.12], "rotation_wxyz": [1.0, 0.0, 0.0, 0.0]}}));
        }
        stations.push(serde_json::json!({
            "id": id, "cloud": file,
            "pose": {"translation": recorded.translation(), "rotation_wxyz": recorded.rotation_wxyz()},
            "platform_height": true_pose.translation()[2], "images": images,
        }));
        truth.insert(
            id.clone(),
            serde_json::json!({"translation": true_pose.translation(), "rotation_wxyz": true_pose.rotation_wxyz()}),
        );
    }
    zip.start_file("gt/scene.ply", stored).map_err(std::io::Error::other)?;
    scanforge_formats::ply::write_mesh(&scene.mesh, &mut zip)?;
    let manifest = serde_json::json!({
        "version": 1,
        "name": format!("Simulated {:?}, seed {}", options.scene, options.seed),
        "units": "m",
        "stations": stations,
        "ground_truth": {"mesh": "gt/scene.ply", "poses": truth},
    });
    zip.start_file("manifest.json", stored).map_err(std::io::Error::other)?;
    zip.write_all(serde_json::to_string_pretty(&manifest).map_err(std::io::Error::other)?.as_bytes())?;
    Ok(zip.finish().map_err(std::io::Error::other)?.into_inner())
}
