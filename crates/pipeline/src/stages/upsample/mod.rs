//! Upsampling sparse LiDAR with the station's photos (Wang et al., `shared/design/papers.md` B).
//! For every image with decoded pixels and a camera model that projects (pinhole, panorama):
//! 1. the station's raw points are moved into the camera frame (the image pose);
//! 2. the points the camera sees are kept (`visibility.rs`: QSC depth maps, §3.3–3.4);
//! 3. they are projected and triangulated in the image, long triangles dropped (`triangles.rs`);
//! 4. each pixel inside a kept triangle becomes a point: its ray meets the triangle
//!    (`interpolate.rs`, RT of §3.5), coloured by the pixel; or, with the ray-plane method (RP),
//!    each pixel of an image segment (`segment.rs`) meets the plane RANSAC fitted to the
//!    segment's points (`ray_plane.rs`).
//!
//! Every dense point carries its nearest-neighbour confidence (B6): the distance to the nearest
//! real measurement of the survey. When the archive holds real points held out of the input
//! (`ground_truth.points`), every method is also scored against them (`score.rs`, Table 1),
//! beside the plain nearest-corner baseline; with a reference surface, against that too. With
//! `register` on, each camera's pose is first refined by mutual information (§3.1,
//! `registration.rs`).

mod interpolate;
mod one_image;
mod ray_plane;
mod registration;
mod score;
mod segment;
mod triangles;
mod visibility;

pub use score::NearestStats;

use crate::{PipelineError, Progress, StageReport};
use one_image::upsample_image;
use scanforge_geom::{Histogram, NearestPoints, Point3, PointCloud, Station, StationImage, Survey};
use serde::{Deserialize, Serialize};
use std::time::Instant;

pub const NAME: &str = "upsample";

/// How a pixel's point is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(rename_all = "snake_case")]
pub enum Method {
    /// The pixel's ray meets the triangle of visible points around it (§3.5 RT).
    RayTriangle,
    /// The pixel's ray meets the plane fitted to its image segment's points (§3.5 RP).
    RayPlane,
    /// The range of the nearest corner of the triangle around it (the plain baseline of B6).
    Nearest,
}

impl Method {
    pub const ALL: [Method; 3] = [Method::RayTriangle, Method::RayPlane, Method::Nearest];

    pub fn name(&self) -> &'static str {
        match self {
            Method::RayTriangle => "ray_triangle",
            Method::RayPlane => "ray_plane",
            Method::Nearest => "nearest",
        }
    }
}

/// The name of the per-point confidence in the dense cloud (metres to the nearest real point).
pub const CONFIDENCE: &str = "confidence";

/// Upsampling options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Run the stage at all (it does nothing for a survey without usable images).
    pub enabled: bool,
    /// The method whose points become the dense cloud.
    pub method: Method,
    /// Refine each camera's pose first by maximising the mutual information between the image and
    /// the LiDAR intensity (§3.1); the report gives the information before and after and how far
    /// the pose moved.
    pub register: bool,
    /// Use only the points the camera sees (§3.4); off, every projected point is triangulated.
    pub visibility: bool,
    /// QSC levels of the coarse and fine depth maps (the paper: 5 and 8).
    pub low_level: u32,
    pub high_level: u32,
    /// A bin's depth is the nearest one that more than this share of its points stay close to
    /// (§3.3: 60 %).
    pub proximal_share: f64,
    /// Visibility tolerance in bin sizes at the bin's depth (`k` of papers.md B4).
    pub visibility_k: f64,
    /// Triangles whose 3-D perimeter exceeds this multiple of the mean are not interpolated
    /// (§3.5: 1, the mean itself).
    pub max_perimeter_ratio: f64,
    /// The ray-plane method's image segmentation: Felzenszwalb–Huttenlocher's scale `k` (larger,
    /// larger segments) and smallest segment in pixels.
    pub segment_scale: f64,
    pub segment_min_pixels: usize,
    /// Interpolate every n-th pixel in each direction (1: every pixel).
    pub pixel_step: u32,
    /// Above this many pixels per image, the pixel step grows so that about this many are
    /// interpolated (a 64-megapixel panorama would otherwise make 64 M points).
    pub max_pixels_per_image: u64,
    /// With held-out points in the ground truth, also score the other methods against them.
    pub compare: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            enabled: true,
            method: Method::RayTriangle,
            register: false,
            visibility: true,
            low_level: 5,
            high_level: 8,
            proximal_share: 0.6,
            visibility_k: 2.0,
            max_perimeter_ratio: 1.0,
            segment_scale: 500.0,
            segment_min_pixels: 100,
            pixel_step: 1,
            max_pixels_per_image: 8_000_000,
            compare: true,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), PipelineError> {
        let bad = |key: &str, value: String, expected: &str| {
            Err(PipelineError::InvalidConfig(format!("upsample.{key} is {value}; expected {expected}")))
        };
        if self.low_level > 10 || self.high_level > 10 || self.low_level > self.high_level {
            return bad(
                "low_level/high_level",
                format!("{}/{}", self.low_level, self.high_level),
                "levels 0–10 with low ≤ high",
            );
        }
        if !(self.proximal_share > 0.0 && self.proximal_share < 1.0) {
            return bad("proximal_share", self.proximal_share.to_string(), "a share in (0, 1)");
        }
        if !(self.visibility_k.is_finite() && self.visibility_k > 0.0 && self.visibility_k <= 100.0) {
            return bad("visibility_k", self.visibility_k.to_string(), "a number of bin sizes in (0, 100]");
        }
        if !(self.max_perimeter_ratio.is_finite() && self.max_perimeter_ratio > 0.0) {
            return bad("max_perimeter_ratio", self.max_perimeter_ratio.to_string(), "a positive multiple of the mean");
        }
        if !(self.segment_scale.is_finite() && self.segment_scale > 0.0) {
            return bad("segment_scale", self.segment_scale.to_string(), "a positive number");
        }
        if self.max_pixels_per_image < 1000 {
            return bad("max_pixels_per_image", self.max_pixels_per_image.to_string(), "at least 1000");
        }
        if self.pixel_step == 0 || self.pixel_step > 64 {
            return bad("pixel_step", self.pixel_step.to_string(), "1–64");
        }
        Ok(())
    }

    fn segmentation(&self) -> segment::SegmentParams {
        segment::SegmentParams { scale: self.segment_scale, min_size: self.segment_min_pixels, ..Default::default() }
    }
}

/// What the stage produces: interpolated points in the world frame, coloured by their pixels,
/// each with its confidence (`CONFIDENCE`).
#[derive(Debug, Clone, Default)]
pub struct Upsampled {
    pub dense: PointCloud,
    /// One line per image that was not upsampled, saying why (for the job's warnings).
    pub warnings: Vec<String>,
}

/// Runs the stage on every usable image of the survey.
pub fn run(
    survey: &Survey,
    params: &Params,
    progress: &dyn Progress,
    report: &mut StageReport,
) -> Result<Upsampled, PipelineError> {
    report.points_in = survey.point_count();
    report.set("method", params.method.name());
    report.set("images", Vec::<serde_json::Value>::new());
    if !params.enabled {
        return Ok(Upsampled::default());
    }
    let (mut usable, mut skipped) = (Vec::new(), Vec::new());
    for station in &survey.stations {
        for image in &station.images {
            match unusable(image) {
                None => usable.push((station, image)),
                Some(reason) => skipped.push(skip(station, image, reason)),
            }
        }
    }
    if usable.is_empty() {
        report.set("skipped", to_value(&skipped));
        return Ok(Upsampled { warnings: skipped.iter().map(Skipped::warning).collect(), ..Default::default() });
    }

    let held_out = survey.ground_truth.points.as_ref().filter(|p| !p.is_empty() && params.compare);
    let has_surface = survey.ground_truth.mesh.as_ref().is_some_and(|m| !m.faces.is_empty());
    let methods: Vec<Method> = match held_out.is_some() || (has_surface && params.compare) {
        true => Method::ALL.to_vec(),
        false => vec![params.method],
    };
    let mut per_image = Vec::new();
    let mut dense = PointCloud { colors: Some(Vec::new()), ..Default::default() };
    let mut others: Vec<(Method, Vec<Point3>)> = methods.iter().map(|m| (*m, Vec::new())).collect();
    let mut input_in_view: Vec<Point3> = Vec::new();
    let mut held_in_view: Vec<Point3> = Vec::new();
    for (k, (station, image)) in usable.iter().enumerate() {
        if progress.cancelled() {
            return Err(PipelineError::Cancelled { stage: NAME });
        }
        let started = Instant::now();
        // Decoded here, one picture at a time; one that does not decode is skipped, with why.
        let picture = match image.pixels.as_ref().map(scanforge_geom::Pixels::get) {
            Some(Ok(p)) if p.width > 0 && p.height > 0 => p,
            Some(Ok(_)) => {
                skipped.push(skip(station, image, "the picture is empty".into()));
                continue;
            }
            Some(Err(why)) => {
                skipped.push(skip(station, image, format!("the picture does not decode: {why}")));
                continue;
            }
            None => continue,
        };
        let result = upsample_image(station, image, &picture, params, &methods);
        let world = station.pose.compose(&result.camera_to_sensor);
        for (method, samples) in &result.samples {
            let positions = samples.iter().map(|s| world.apply(&s.point));
            if *method == params.method {
                dense.positions.extend(positions.clone());
                if let Some(colors) = dense.colors.as_mut() {
                    colors.extend(
                        samples.iter().map(|s| picture.get(s.pixel[0] as i64, s.pixel[1] as i64).unwrap_or([0; 3])),
                    );
                }
            }
            if let Some((_, out)) = others.iter_mut().find(|(m, _)| m == method) {
                out.extend(positions);
            }
        }
        input_in_view.extend(result.in_view.iter().map(|p| world.apply(p)));
        if let Some(held_out) = held_out {
            let to_camera = world.inverse();
            held_in_view.extend(
                held_out
                    .iter()
                    .filter(|p| image.camera.project(&to_camera.apply(p), picture.width, picture.height).is_some()),
            );
        }
        per_image.push(serde_json::json!({
            "station": station.id,
            "file": image.file,
            "camera": image.camera.kind(),
            "pixel_step": result.pixel_step,
            "points_in_view": result.in_view.len(),
            "visible": result.visible,
            "triangles": result.triangulated,
            "triangles_kept": result.kept,
            "mean_perimeter_m": result.mean_perimeter_m,
            "segments": result.planes.segments,
            "segments_with_points": result.planes.segments_with_points,
            "planes": result.planes.planes,
            "registration": result.refinement.as_ref().map(|r| {
                let mut value = to_value(r);
                // The refined camera → sensor pose, in the manifest's form, to keep for the next upload.
                value["camera_pose"] = serde_json::json!({
                    "translation": result.camera_to_sensor.translation(),
                    "rotation_wxyz": result.camera_to_sensor.rotation_wxyz(),
                });
                value
            }),
            "dense_points": result.samples.iter().find(|(m, _)| *m == params.method).map_or(0, |(_, s)| s.len()),
            "seconds": started.elapsed().as_secs_f64(),
            "step_seconds": result.timings,
        }));
        progress.fraction((k + 1) as f64 / usable.len() as f64 * 0.8);
    }
    report.set("images", per_image);
    report.set("skipped", to_value(&skipped));

    // B6's nearest-neighbour confidence: the distance to the nearest real measurement.
    let real: Vec<Point3> =
        survey.stations.iter().flat_map(|s| s.cloud.positions.iter().map(move |p| s.pose.apply(p))).collect();
    let started = Instant::now();
    let confidence = NearestPoints::new(&real).distances(&dense.positions);
    report.set("confidence_seconds", started.elapsed().as_secs_f64());
    report.set("confidence", to_value(NearestStats::of(&confidence)));
    report.set("confidence_histogram", to_value(Histogram::of(&confidence, 40)));
    dense.extras.push((CONFIDENCE.to_string(), confidence.iter().map(|d| *d as f32).collect()));

    // Every method scored against the truth the archive carries, with the real input for scale.
    let mut sets: Vec<(&str, &[Point3])> = others.iter().map(|(m, p)| (m.name(), &p[..])).collect();
    sets.push(("input", &input_in_view));
    if let Some(mesh) = survey.ground_truth.mesh.as_ref().filter(|m| !m.faces.is_empty() && params.compare) {
        let surface = scanforge_geom::NearestSurface::new(mesh);
        report.set("against_surface", score::rows(|p| surface.distances(p), &sets));
    }
    if let Some(held_out) = held_out {
        let reference = NearestPoints::new(held_out);
        report.set("held_out", score::rows(|p| reference.distances(p), &sets));
        report.set("held_out_points", held_out.len());
        // The other way round: how far each held-out point in view is from the method's points
        // (what a method leaves empty shows here, not in the rows above).
        report.set("held_out_to_dense", score::reverse_rows(&held_in_view, &sets));
    }
    report.points_out = dense.len();
    Ok(Upsampled { dense, warnings: skipped.iter().map(Skipped::warning).collect() })
}

/// An image the stage did not use, and why.
#[derive(Debug, Clone, Serialize)]
struct Skipped {
    station: String,
    file: String,
    reason: String,
}

impl Skipped {
    fn warning(&self) -> String {
        format!("image {} of station {} was not upsampled: {}", self.file, self.station, self.reason)
    }
}

fn to_value(v: impl Serialize) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or_default()
}

/// Why an image cannot be used, if it cannot.
fn unusable(image: &StationImage) -> Option<String> {
    if !image.camera.projects() {
        return Some(format!("the {} camera model has no projection here", image.camera.kind()));
    }
    image.pixels.is_none().then(|| "its pixels were not loaded".into())
}

fn skip(station: &Station, image: &StationImage, reason: String) -> Skipped {
    Skipped { station: station.id.clone(), file: image.file.clone(), reason }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_parameters_are_named() {
        for (params, key) in [
            (Params { low_level: 9, high_level: 8, ..Default::default() }, "low_level"),
            (Params { proximal_share: 1.0, ..Default::default() }, "proximal_share"),
            (Params { pixel_step: 0, ..Default::default() }, "pixel_step"),
            (Params { max_perimeter_ratio: f64::NAN, ..Default::default() }, "max_perimeter_ratio"),
        ] {
            let err = params.validate().expect_err("must be refused").to_string();
            assert!(err.contains(key), "{err}");
        }
    }
}
