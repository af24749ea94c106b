//! Per job, a scene for the viewer: each station's cloud (its own colour, hidden until toggled
//! in the scene tree), the fused cloud (hidden when a mesh shows the surface), the ground-truth
//! mesh when the archive has one, later
//! stages' outputs as they appear (mesh, dedupe's removed points, the dense cloud), and the
//! job's progress and metrics as markdown. +z is up and the camera frames the model. While the
//! job runs, a watcher updates the scene as stages finish.

use super::messages;
use super::scene::Scene;
use crate::AppState;
use crate::error::ApiError;
use scanforge_formats::{LoadMode, load_survey, ply};
use scanforge_geom::{Aabb, Point3};
use scanforge_worker::{Job, JobState};
use std::path::Path;
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// Points sent per cloud at most (the browser renders them all every frame).
const MAX_POINTS_PER_NODE: usize = 400_000;
const MAX_POINTS_PER_STATION: usize = 150_000;
/// Scenes kept in memory; the least recently built without viewers go first.
const MAX_SCENES: usize = 8;
/// A colour per station, away from the GUI's and the mesh's.
const STATION_COLORS: [[u8; 3]; 8] = [
    [230, 25, 75],
    [60, 180, 75],
    [0, 130, 200],
    [245, 130, 48],
    [145, 30, 180],
    [70, 240, 240],
    [240, 50, 230],
    [210, 245, 60],
];
/// The ground-truth mesh when it has no colours of its own.
pub const MESH_COLOR: [u8; 3] = [235, 90, 150];
/// Later stages' artifacts and the nodes they become.
const ARTIFACT_NODES: &[(&str, &str)] =
    &[("mesh.ply", "/mesh"), ("removed.ply", "/dedupe/removed"), ("dense.ply", "/dense")];

/// The colour of dedupe's removed points (orange).
const REMOVED_COLOR: [u8; 3] = [255, 140, 0];

/// The scenes of the jobs being viewed.
#[derive(Default)]
pub struct Viewers {
    scenes: Mutex<Vec<(String, Arc<Scene>)>>,
}

impl Viewers {
    /// The job's scene, built (and its watcher started) on first use.
    pub async fn scene_for(&self, state: &AppState, job: &Job) -> Result<Arc<Scene>, ApiError> {
        if let Some(scene) = self.lock().iter().find(|(id, _)| *id == job.id).map(|(_, s)| s.clone()) {
            return Ok(scene);
        }
        let content = load_content(state, job).await?;
        let scene = Scene::new(content.preamble());
        content.install(&scene);
        scene.set_markdown("status", 0.0, &status_markdown(job));
        if let Some(m) = read_metrics(state, &job.id).await {
            scene.set_markdown("metrics", 1.0, &metrics_markdown(&m));
        }
        {
            let mut scenes = self.lock();
            if let Some(existing) = scenes.iter().find(|(id, _)| *id == job.id) {
                return Ok(existing.1.clone());
            }
            scenes.push((job.id.clone(), scene.clone()));
            while scenes.len() > MAX_SCENES {
                match scenes.iter().position(|(_, s)| s.viewers() == 0) {
                    Some(i) => drop(scenes.remove(i)),
                    None => break,
                }
            }
        }
        if !job.state.is_terminal() {
            tokio::spawn(watch(state.clone(), job.id.clone(), scene.clone(), content.frame));
        }
        Ok(scene)
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Vec<(String, Arc<Scene>)>> {
        self.scenes.lock().unwrap_or_else(|e| e.into_inner())
    }
}

/// Where the scene's f32 coordinates are taken from, and its size.
#[derive(Debug, Clone, Copy)]
struct Framing {
    origin: Point3,
    diagonal: f64,
}

impl Framing {
    fn local(&self, p: &Point3) -> [f32; 3] {
        [(p[0] - self.origin[0]) as f32, (p[1] - self.origin[1]) as f32, (p[2] - self.origin[2]) as f32]
    }

    /// A point size for `points`: about their spacing (so a street scan's points do not swell to
    /// half a metre), within 1/5000 and 1/350 of the scene's diagonal.
    fn point_size(&self, points: &[[f32; 3]]) -> f64 {
        let (lo, hi) = ((self.diagonal / 5000.0).max(1e-4), (self.diagonal / 350.0).max(1e-4));
        typical_spacing(points).map_or(hi, |s| (1.5 * s).clamp(lo, hi))
    }
}

struct Content {
    frame: Framing,
    /// Initial camera position and look-at point, in the scene's local frame.
    camera: ([f64; 3], [f64; 3]),
    stations: Vec<(String, Vec<[f32; 3]>)>,
    ground_truth: Option<Vec<u8>>,
    clouds: Vec<Cloud>,
}

impl Content {
    fn preamble(&self) -> Vec<super::wire::Msg> {
        vec![
            messages::set_orientation("", messages::Z_UP_WXYZ),
            messages::camera_position(self.camera.0),
            messages::camera_look_at(self.camera.1),
            // The client's built-in axes (0.5 m) would swamp small scans; viser hides them too.
            messages::visibility("/WorldAxes", false),
            messages::theme(),
        ]
    }

    fn install(&self, scene: &Scene) {
        scene.set_node("/stations", messages::frame("/stations", false, 0.1), true);
        for (i, (id, points)) in self.stations.iter().enumerate() {
            let colors = vec![STATION_COLORS[i % STATION_COLORS.len()]; points.len()];
            let name = format!("/stations/{id}");
            scene.set_node(&name, messages::point_cloud(&name, points, &colors, self.frame.point_size(points)), false);
        }
        if let Some(glb) = &self.ground_truth {
            scene.set_node("/ground_truth", messages::glb("/ground_truth", glb.clone()), true);
        }
        // A surface is what people look at first; the clouds stay one click away in the scene tree.
        let clouds_visible = self.ground_truth.is_none();
        for (name, points, colors) in &self.clouds {
            scene.set_node(
                name,
                messages::point_cloud(name, points, colors, self.frame.point_size(points)),
                clouds_visible,
            );
        }
    }
}

async fn load_content(state: &AppState, job: &Job) -> Result<Content, ApiError> {
    let input = state.store.input_path(&job.id).await?;
    let artifacts = artifact_paths(state, &job.id).await?;
    let limits = state.limits.archive;
    tokio::task::spawn_blocking(move || build_content(&input, &artifacts, &limits))
        .await
        .map_err(|e| ApiError::internal("building the viewer scene", e))?
}

fn build_content(
    input: &Path,
    artifacts: &[(String, std::path::PathBuf)],
    limits: &scanforge_formats::Limits,
) -> Result<Content, ApiError> {
    let (survey, _) = load_survey(input, limits, LoadMode::Full).map_err(ApiError::from_archive)?;
    let world: Vec<(String, Vec<Point3>)> = survey
        .stations
        .iter()
        .map(|s| (s.id.clone(), s.cloud.positions.iter().map(|p| s.pose.apply(p)).collect()))
        .collect();
    let bounds = world
        .iter()
        .filter_map(|(_, p)| Aabb::of_points(p))
        .chain(survey.ground_truth.mesh.as_ref().and_then(|m| m.bounds()))
        .reduce(|a, b| a.union(&b))
        .unwrap_or(Aabb { min: [0.0; 3], max: [1.0; 3] });
    let center = std::array::from_fn(|a| 0.5 * (bounds.min[a] + bounds.max[a]));
    let frame = Framing { origin: center, diagonal: bounds.diagonal() };
    let camera = initial_camera(&bounds, center, survey.stations.first().map(|s| s.pose.translation()));
    let stations = world
        .iter()
        .map(|(id, points)| {
            (id.clone(), thin_to(points, MAX_POINTS_PER_STATION).iter().map(|p| frame.local(p)).collect())
        })
        .collect();
    let ground_truth = survey
        .ground_truth
        .mesh
        .as_ref()
        .filter(|m| !m.faces.is_empty())
        .map(|m| scanforge_formats::glb::mesh_to_glb(m, center, MESH_COLOR));
    let clouds = load_artifact_clouds(artifacts, limits, frame)?;
    let camera = clouds
        .iter()
        .find(|(name, ..)| name == "/dense")
        .and_then(|(_, dense, _)| behind_the_photo(&survey, dense, frame))
        .unwrap_or(camera);
    Ok(Content { frame, camera, stations, ground_truth, clouds })
}

/// For a survey photographed by a pinhole camera (a street frame, say), behind and above the first
/// such camera, looking at the middle of the dense cloud it produced, so the view opens as the photo
/// did. Panoramas see all round, so they keep the default.
fn behind_the_photo(
    survey: &scanforge_geom::Survey,
    dense: &[[f32; 3]],
    frame: Framing,
) -> Option<([f64; 3], [f64; 3])> {
    let (station, image) = survey.stations.iter().find_map(|s| {
        s.images.iter().find(|i| matches!(i.camera, scanforge_geom::Camera::Pinhole { .. })).map(|i| (s, i))
    })?;
    let pose = station.pose.compose(&image.pose);
    let eye = frame.local(&pose.translation());
    let n = dense.len().max(1) as f64;
    let look: [f64; 3] = std::array::from_fn(|a| dense.iter().map(|p| p[a] as f64).sum::<f64>() / n);
    // The camera looks along its +z; up is the world's +z.
    let forward = pose.rotate(&[0.0, 0.0, 1.0]);
    let distance = (0..3).map(|a| (look[a] - eye[a] as f64).powi(2)).sum::<f64>().sqrt();
    let back: [f64; 3] = std::array::from_fn(|a| eye[a] as f64 - 0.4 * distance * forward[a]);
    Some(([back[0], back[1], back[2] + 0.25 * distance], look))
}

/// Outside an object scan, looking at its centre; inside an indoor scan (the first station
/// within the bounds of a room-sized scene), from that station, since the walls would hide the
/// interior from outside.
fn initial_camera(bounds: &Aabb, center: Point3, first_station: Option<Point3>) -> ([f64; 3], [f64; 3]) {
    let d = bounds.diagonal().max(1e-3);
    let inside = |p: &Point3| (0..3).all(|a| p[a] > bounds.min[a] && p[a] < bounds.max[a]);
    match first_station.filter(|p| d > 3.0 && inside(p)) {
        Some(p) => {
            let eye = [p[0] - center[0], p[1] - center[1], p[2] - center[2] + 0.3];
            // Look across the room, away from the nearest wall: through the centre and beyond.
            let look = [-eye[0] * 0.5, -eye[1] * 0.5, -0.3 * (bounds.max[2] - bounds.min[2]) * 0.5];
            (eye, look)
        }
        None => ([0.9 * d, -0.9 * d, 0.6 * d], [0.0; 3]),
    }
}

/// The median distance from a sample of points to the nearest other point (`None` for too few).
fn typical_spacing(points: &[[f32; 3]]) -> Option<f64> {
    if points.len() < 16 {
        return None;
    }
    // Every k-th point is a probe; the others are the reference, so no probe finds itself.
    let k = (points.len() / 1000).max(2);
    let to_f64 = |p: &[f32; 3]| [p[0] as f64, p[1] as f64, p[2] as f64];
    let probes: Vec<Point3> = points.iter().step_by(k).map(to_f64).collect();
    let others: Vec<Point3> = points.iter().enumerate().filter(|(i, _)| i % k != 0).map(|(_, p)| to_f64(p)).collect();
    let mut d = scanforge_geom::NearestPoints::new(&others).distances(&probes);
    let mid = d.len() / 2;
    let (_, median, _) = d.select_nth_unstable_by(mid, f64::total_cmp);
    Some(*median).filter(|m| m.is_finite() && *m > 0.0)
}

/// Every k-th index so that at most `max` remain (deterministic; keeps the scan's layout).
fn stride_indices(len: usize, max: usize) -> Vec<usize> {
    let step = len.div_ceil(max.max(1)).max(1);
    (0..len).step_by(step).collect()
}

fn thin_to(points: &[Point3], max: usize) -> Vec<Point3> {
    stride_indices(points.len(), max).into_iter().map(|i| points[i]).collect()
}

/// Viridis over height, so surfaces read in 3-D without colours of their own.
fn height_colors(points: &[[f32; 3]]) -> Vec<[u8; 3]> {
    const VIRIDIS: [[f32; 3]; 5] =
        [[68.0, 1.0, 84.0], [59.0, 82.0, 139.0], [33.0, 145.0, 140.0], [94.0, 201.0, 98.0], [253.0, 231.0, 37.0]];
    let heights: Vec<f32> = points.iter().map(|p| p[2]).collect();
    let (lo, hi) = heights.iter().fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), h| (lo.min(*h), hi.max(*h)));
    ramp(&heights, lo, hi, &VIRIDIS)
}

/// The dense cloud by its confidence (distance to the nearest real measurement), as Wang et al.
/// Fig. 6c: dark is close to the real data, bright deviates; the scale ends at the 95th percentile.
fn confidence_colors(confidence: &[f32]) -> Vec<[u8; 3]> {
    const INFERNO: [[f32; 3]; 5] =
        [[0.0, 0.0, 4.0], [87.0, 16.0, 110.0], [188.0, 55.0, 84.0], [249.0, 142.0, 9.0], [252.0, 255.0, 164.0]];
    let mut sorted: Vec<f32> = confidence.iter().copied().filter(|v| v.is_finite()).collect();
    sorted.sort_by(f32::total_cmp);
    let p95 = sorted.get(sorted.len() * 95 / 100).or(sorted.last()).copied().unwrap_or(1.0);
    ramp(confidence, 0.0, p95, &INFERNO)
}

/// Each value's colour on a piecewise-linear ramp from `lo` (first stop) to `hi` (last stop).
fn ramp(values: &[f32], lo: f32, hi: f32, stops: &[[f32; 3]]) -> Vec<[u8; 3]> {
    let span = (hi - lo).max(1e-6);
    values
        .iter()
        .map(|v| {
            let t = ((v - lo) / span).clamp(0.0, 1.0) * (stops.len() - 1) as f32;
            let i = (t as usize).min(stops.len() - 2);
            let f = t - i as f32;
            std::array::from_fn(|k| (stops[i][k] + (stops[i + 1][k] - stops[i][k]) * f) as u8)
        })
        .collect()
}

fn status_markdown(job: &Job) -> String {
    let mut text = format!("**Job** `{}`  \n**State** {}", &job.id[..job.id.len().min(8)], job.state.as_str());
    if let Some(stage) = &job.stage {
        text.push_str(&format!(" · stage `{stage}` · {:.0} %", job.progress * 100.0));
    }
    if let Some(error) = &job.error {
        text.push_str(&format!("  \n**Error** {error}"));
    }
    text
}

async fn read_metrics(state: &AppState, id: &str) -> Option<serde_json::Value> {
    let path = state.store.artifact_path(id, "metrics.json").await.ok()??;
    serde_json::from_slice(&tokio::fs::read(path).await.ok()?).ok()
}

fn metrics_markdown(m: &serde_json::Value) -> String {
    let mut text = format!(
        "**Input** {} stations, {} points\n\n| stage | s | points out |\n|---|---:|---:|\n",
        m["input"]["stations"], m["input"]["points"]
    );
    for s in m["stages"].as_array().into_iter().flatten() {
        text.push_str(&format!(
            "| {} | {:.2} | {} |\n",
            s["name"].as_str().unwrap_or("?"),
            s["seconds"].as_f64().unwrap_or(0.0),
            s["points_out"]
        ));
    }
    let upsample = m["stages"].as_array().into_iter().flatten().find(|s| s["name"] == "upsample");
    if let Some(u) = upsample.filter(|u| u["points_out"].as_u64().unwrap_or(0) > 0) {
        text.push_str(&format!(
            "\n**Upsampled** {} points from {} images; distance to the nearest real point: median {:.3} m, mean {:.3} m\n",
            u["points_out"],
            u["images"].as_array().map_or(0, Vec::len),
            u["confidence"]["median_m"].as_f64().unwrap_or(f64::NAN),
            u["confidence"]["mean_m"].as_f64().unwrap_or(f64::NAN)
        ));
    }
    if let Some(g) = m.get("ground_truth").filter(|g| g.is_object()) {
        let mm = |k: &str| g[k].as_f64().unwrap_or(f64::NAN) * 1000.0;
        text.push_str(&format!(
            "\n**Against the {}**: median {:.2} mm, p95 {:.2} mm, {:.1} % within 5 mm",
            g["reference"].as_str().unwrap_or("reference"),
            mm("median_distance_m"),
            mm("p95_distance_m"),
            g["within_5mm"].as_f64().unwrap_or(0.0) * 100.0
        ));
    }
    text
}

/// Follows a running job: progress into the status panel, and new artifacts into the scene.
async fn watch(state: AppState, id: String, scene: Arc<Scene>, frame: Framing) {
    let mut last = None;
    loop {
        tokio::time::sleep(Duration::from_millis(500)).await;
        let Ok(Some(job)) = state.queue.get(&id).await else { return };
        let snapshot = (job.state, job.stage.clone(), (job.progress * 100.0) as u32);
        if last.as_ref() != Some(&snapshot) {
            scene.set_markdown("status", 0.0, &status_markdown(&job));
            last = Some(snapshot);
        }
        if job.state == JobState::Succeeded {
            let artifacts = artifact_paths(&state, &id).await.unwrap_or_default();
            let limits = state.limits.archive;
            let loaded = tokio::task::spawn_blocking(move || load_artifact_clouds(&artifacts, &limits, frame)).await;
            if let Ok(Ok(clouds)) = loaded {
                let clouds_visible = !scene.has_node("/ground_truth");
                for (name, points, colors) in clouds {
                    if !scene.has_node(&name) {
                        scene.set_node(
                            &name,
                            messages::point_cloud(&name, &points, &colors, frame.point_size(&points)),
                            clouds_visible,
                        );
                    }
                }
            }
            if let Some(m) = read_metrics(&state, &id).await {
                scene.set_markdown("metrics", 1.0, &metrics_markdown(&m));
            }
        }
        if job.state.is_terminal() {
            return;
        }
    }
}

type Cloud = (String, Vec<[f32; 3]>, Vec<[u8; 3]>);

/// The artifacts that become scene nodes, where they exist.
async fn artifact_paths(state: &AppState, id: &str) -> Result<Vec<(String, std::path::PathBuf)>, ApiError> {
    let mut out = Vec::new();
    for name in ["fused.ply"].iter().chain(ARTIFACT_NODES.iter().map(|(n, _)| n)) {
        if let Some(path) = state.store.artifact_path(id, name).await? {
            out.push((name.to_string(), path));
        }
    }
    Ok(out)
}

/// The dense cloud's per-point confidence, when the artifact carries it.
fn confidence(cloud: &scanforge_geom::PointCloud) -> Option<&[f32]> {
    cloud.extras.iter().find(|(n, _)| n == scanforge_pipeline::stages::upsample::CONFIDENCE).map(|(_, v)| &v[..])
}

fn load_artifact_clouds(
    artifacts: &[(String, std::path::PathBuf)],
    limits: &scanforge_formats::Limits,
    frame: Framing,
) -> Result<Vec<Cloud>, ApiError> {
    let mut out = Vec::new();
    for (name, path) in artifacts {
        let node = if name == "fused.ply" {
            "/fused"
        } else {
            ARTIFACT_NODES.iter().find(|(n, _)| n == name).map(|(_, node)| *node).unwrap_or("/other")
        };
        let bytes = std::fs::read(path).map_err(|e| ApiError::internal("reading an artifact", e))?;
        let data = ply::read_ply(&bytes, limits).map_err(ApiError::from_archive)?;
        let keep = stride_indices(data.cloud.len(), MAX_POINTS_PER_NODE);
        let points: Vec<[f32; 3]> = keep.iter().map(|&i| frame.local(&data.cloud.positions[i])).collect();
        let colors = match (&data.cloud.colors, confidence(&data.cloud)) {
            // The removed points in one colour, so they stand out against the fused cloud.
            _ if name == "removed.ply" => vec![REMOVED_COLOR; points.len()],
            // The dense cloud by its confidence, so a look shows where the interpolation is unsure.
            (_, Some(c)) => confidence_colors(&keep.iter().map(|&i| c[i]).collect::<Vec<_>>()),
            (Some(c), None) => keep.iter().map(|&i| c[i]).collect(),
            (None, None) => height_colors(&points),
        };
        out.push((node.to_string(), points, colors));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn confidence_runs_from_dark_to_bright() {
        let luma = |c: [u8; 3]| 0.299 * c[0] as f64 + 0.587 * c[1] as f64 + 0.114 * c[2] as f64;
        let values: Vec<f32> = (0..100).map(|i| i as f32 * 0.01).collect();
        let colors = confidence_colors(&values);
        assert!(colors.windows(2).all(|w| luma(w[1]) >= luma(w[0]) - 1.0), "brighter as the distance grows");
        assert!(luma(colors[0]) < 10.0 && luma(colors[99]) > 200.0, "{:?} … {:?}", colors[0], colors[99]);
    }

    #[test]
    fn point_size_follows_the_spacing() {
        let frame = Framing { origin: [0.0; 3], diagonal: 100.0 };
        // A 1 cm grid in a 100 m scene: points of 1.5 × the spacing, floored at 1/5000 of the scene
        // (2 cm), not the 0.29 m a size from the diagonal alone would give.
        let grid: Vec<[f32; 3]> =
            (0..10_000).map(|i| [(i % 100) as f32 * 0.01, (i / 100) as f32 * 0.01, 0.0]).collect();
        assert!((frame.point_size(&grid) - 0.02).abs() < 0.006, "{}", frame.point_size(&grid));
        assert!((frame.point_size(&grid[..3]) - 100.0 / 350.0).abs() < 1e-9, "too few points: the scene's size");
    }
}
