//! One image through Wang et al.'s steps (§3.1–3.5): the optional MI refinement of its pose, the
//! visibility of the station's points, their triangulation in the image (across a panorama's
//! seam) and each requested method's interpolated points, with the counts and seconds of each
//! step for the report.

use super::interpolate::{self, TriangleRule, View, interpolate};
use super::{Method, Params, ray_plane, registration, segment, triangles, visibility};
use scanforge_geom::vector::norm;
use scanforge_geom::{Point3, Qsc, RgbImage, Station, StationImage};
use std::time::Instant;

/// A panorama's azimuth wraps at its left and right edges, which a Delaunay triangulation of the
/// image plane does not know: the points of the leftmost 5 % of columns are repeated one width to
/// the right, so triangles bridge the seam (their pixels wrap back in `interpolate`).
fn wrap_seam(pixels: &mut Vec<[f64; 2]>, points: &mut Vec<Point3>, width: u32) {
    let margin = 0.05 * width as f64;
    let repeated: Vec<usize> = (0..pixels.len()).filter(|&i| pixels[i][0] < margin).collect();
    for i in repeated {
        pixels.push([pixels[i][0] + width as f64, pixels[i][1]]);
        points.push(points[i]);
    }
}

/// The pixel step for a `width × height` picture: the configured one, or more so that at most
/// `max_pixels_per_image` pixels are interpolated.
fn pixel_step(width: u32, height: u32, params: &Params) -> u32 {
    let pixels = width as f64 * height as f64;
    let needed = (pixels / params.max_pixels_per_image as f64).sqrt().ceil() as u32;
    params.pixel_step.max(needed).max(1)
}

pub struct ImageResult {
    /// Camera-frame points that project into the picture.
    pub in_view: Vec<Point3>,
    pub visible: usize,
    pub triangulated: usize,
    pub kept: usize,
    pub mean_perimeter_m: f64,
    pub planes: ray_plane::RayPlaneReport,
    /// The pixel step used (the configured one, or coarser for a huge picture).
    pub pixel_step: u32,
    /// The MI refinement, when it ran, and the camera pose used (refined or as given).
    pub refinement: Option<registration::Refinement>,
    /// Seconds per step: registration, visibility, triangulation, then each method.
    pub timings: serde_json::Map<String, serde_json::Value>,
    pub camera_to_sensor: scanforge_geom::Pose,
    pub samples: Vec<(Method, Vec<interpolate::Sample>)>,
}

pub fn upsample_image(
    station: &Station,
    image: &StationImage,
    picture: &RgbImage,
    params: &Params,
    methods: &[Method],
) -> ImageResult {
    let (width, height) = (picture.width, picture.height);
    let mut timings = serde_json::Map::new();
    let mut clock = Instant::now();
    let mut lap = |name: &str, timings: &mut serde_json::Map<String, serde_json::Value>| {
        timings.insert(name.to_string(), clock.elapsed().as_secs_f64().into());
        clock = Instant::now();
    };
    let mut to_camera = image.pose.inverse();
    let mut points: Vec<Point3> = station.cloud.positions.iter().map(|p| to_camera.apply(p)).collect();
    let refinement = params.register.then(|| {
        let ranges: Vec<f64> = points.iter().map(|p| norm(*p)).collect();
        let (values, kind): (Vec<f64>, _) = match &station.cloud.intensity {
            Some(i) => (i.iter().map(|v| *v as f64).collect(), "intensity"),
            None => (ranges.clone(), "range"),
        };
        let mut sorted = ranges;
        let mid = sorted.len() / 2;
        let step_m = 0.01 * sorted.select_nth_unstable_by(mid, f64::total_cmp).1.max(0.1);
        let grey = registration::Grey::of(picture);
        let scan = registration::Scan { points: &points, values: &values };
        let found = registration::refine(&scan, &image.camera, &grey, 0.5, step_m, kind);
        to_camera = found.correction.compose(&to_camera);
        points = station.cloud.positions.iter().map(|p| to_camera.apply(p)).collect();
        found
    });
    lap("registration", &mut timings);
    let seen = match (params.visibility, Qsc::new(params.low_level), Qsc::new(params.high_level)) {
        (true, Some(low), Some(high)) => {
            visibility::visible(&points, low, high, params.proximal_share, params.visibility_k)
        }
        _ => vec![true; points.len()],
    };
    let mut in_view = Vec::new();
    let (mut pixels, mut visible) = (Vec::new(), Vec::new());
    for (p, seen) in points.iter().zip(&seen) {
        if let Some(px) = image.camera.project(p, width, height) {
            in_view.push(*p);
            if *seen {
                pixels.push(px);
                visible.push(*p);
            }
        }
    }
    let visible_count = visible.len();
    let wraps = matches!(image.camera, scanforge_geom::Camera::Equirectangular);
    if wraps {
        wrap_seam(&mut pixels, &mut visible, width);
    }
    lap("visibility", &mut timings);
    let mesh = triangles::image_mesh(pixels, visible, params.max_perimeter_ratio);
    lap("triangulation", &mut timings);
    let step = pixel_step(width, height, params);
    let view = View { camera: &image.camera, width, height, step, wraps };
    let mut planes = ray_plane::RayPlaneReport::default();
    let samples = methods
        .iter()
        .map(|m| {
            let samples = match m {
                Method::RayTriangle => interpolate(&mesh, view, TriangleRule::RayTriangle),
                Method::Nearest => interpolate(&mesh, view, TriangleRule::NearestCorner),
                Method::RayPlane => {
                    let segments = segment::segment(picture, params.segmentation());
                    let (samples, report) =
                        ray_plane::interpolate(&segments, &mesh.pixels, &mesh.points, view, Default::default());
                    planes = report;
                    samples
                }
            };
            lap(m.name(), &mut timings);
            (*m, samples)
        })
        .collect();
    ImageResult {
        in_view,
        visible: visible_count,
        triangulated: mesh.triangulated,
        kept: mesh.corners.len(),
        mean_perimeter_m: mesh.mean_perimeter_m,
        planes,
        pixel_step: step,
        refinement,
        timings,
        camera_to_sensor: to_camera.inverse(),
        samples,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use scanforge_geom::PointCloud;

    #[test]
    fn a_huge_panorama_gets_a_coarser_pixel_step() {
        let params = Params::default();
        assert_eq!(pixel_step(1224, 370, &params), 1);
        // 33.5 M pixels against 8 M: every third pixel each way (3.7 M).
        assert_eq!(pixel_step(8192, 4096, &params), 3);
        assert_eq!(pixel_step(8192, 4096, &Params { pixel_step: 5, ..params }), 5);
    }

    #[test]
    fn a_panorama_is_filled_across_its_seam() {
        // A cylinder wall 5 m round the camera, every 2° of azimuth and 5 cm of height.
        let positions: Vec<Point3> = (0..180)
            .flat_map(|a| {
                let phi = (a as f64 * 2.0 + 1.0).to_radians();
                (0..40).map(move |k| [5.0 * phi.cos(), 5.0 * phi.sin(), -1.0 + 0.05 * k as f64])
            })
            .collect();
        let picture = scanforge_geom::RgbImage { width: 360, height: 180, pixels: vec![[90, 90, 90]; 360 * 180] };
        let image = StationImage {
            file: "pano.png".into(),
            camera: scanforge_geom::Camera::Equirectangular,
            pose: scanforge_geom::Pose::identity(),
            pixels: Some(scanforge_geom::Pixels::Decoded(std::sync::Arc::new(picture.clone()))),
        };
        let station = Station {
            id: "s".into(),
            cloud: PointCloud::from_positions(positions),
            pose: scanforge_geom::Pose::identity(),
            images: vec![image.clone()],
            metadata: Default::default(),
        };
        // Twice the mean perimeter: the wall's triangles are all alike, and the test is the seam.
        let params = Params { max_perimeter_ratio: 2.0, ..Default::default() };
        let result = upsample_image(&station, &image, &picture, &params, &[Method::RayTriangle]);
        let samples = &result.samples[0].1;
        let mut columns: Vec<u32> = samples.iter().map(|s| s.pixel[0]).collect();
        columns.sort();
        columns.dedup();
        assert_eq!(columns.len(), 360, "every azimuth column has points, the seam's too");
        // Each at the wall's 5 m from the axis.
        let off = samples.iter().map(|s| (s.point[0].hypot(s.point[1]) - 5.0).abs()).fold(0.0, f64::max);
        assert!(off < 0.01, "{off}");
    }
}
