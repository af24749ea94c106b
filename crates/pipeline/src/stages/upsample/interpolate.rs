//! From the image mesh to interpolated points, one per pixel (Wang et al. §3.5, papers.md B5):
//! each kept triangle's pixels are found by a point-in-triangle test over its bounding box; each
//! pixel's camera ray is then intersected with the triangle in 3-D (ray-triangle, `RT`), or,
//! as the plain baseline B6 asks for, given the range of the triangle's nearest projected corner
//! (nearest neighbour in the range image, on exactly the same pixels).

use super::triangles::ImageMesh;
use rayon::prelude::*;
use scanforge_geom::vector::{cross, dot, norm, scale, sub};
use scanforge_geom::{Camera, Point3};

/// How a pixel inside a triangle gets its depth.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TriangleRule {
    /// Intersect the pixel's ray with the triangle's plane (Wang et al. RT).
    RayTriangle,
    /// The range of the triangle's corner nearest in the image (the baseline).
    NearestCorner,
}

/// One interpolated point: its pixel and its camera-frame position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub pixel: [u32; 2],
    pub point: Point3,
}

/// The camera and picture the mesh was projected into.
#[derive(Debug, Clone, Copy)]
pub struct View<'a> {
    pub camera: &'a Camera,
    pub width: u32,
    pub height: u32,
    /// Interpolate every `step`-th pixel in each direction.
    pub step: u32,
    /// A panorama's columns run on past its right edge onto its left (azimuth wraps): triangles
    /// may reach beyond `width`, and their pixels are taken modulo `width`.
    pub wraps: bool,
}

/// Every pixel centre (on the `step` grid) inside a kept triangle, once (the first triangle that
/// claims a pixel on a shared edge keeps it), with its interpolated point.
pub fn interpolate(mesh: &ImageMesh, view: View<'_>, method: TriangleRule) -> Vec<Sample> {
    let per_triangle: Vec<Vec<Sample>> =
        mesh.corners.par_iter().map(|corners| triangle_samples(mesh, corners, view, method)).collect();
    let mut claimed = vec![false; view.width as usize * view.height as usize];
    let mut out = Vec::with_capacity(per_triangle.iter().map(Vec::len).sum());
    for sample in per_triangle.into_iter().flatten() {
        let at = sample.pixel[1] as usize * view.width as usize + sample.pixel[0] as usize;
        if !std::mem::replace(&mut claimed[at], true) {
            out.push(sample);
        }
    }
    out
}

fn triangle_samples(mesh: &ImageMesh, corners: &[u32; 3], view: View<'_>, method: TriangleRule) -> Vec<Sample> {
    let [a, b, c] = corners.map(|k| mesh.pixels[k as usize]);
    let area = edge(a, b, c);
    if area.abs() < 1e-12 {
        return Vec::new();
    }
    let step = view.step.max(1) as f64;
    let first = |lo: f64| ((lo - 0.5) / step).ceil().max(0.0) as u32 * view.step.max(1);
    let right = if view.wraps { f64::INFINITY } else { view.width as f64 - 0.5 };
    let (x0, x1) = (first(a[0].min(b[0]).min(c[0])), a[0].max(b[0]).max(c[0]).min(right));
    let (y0, y1) = (first(a[1].min(b[1]).min(c[1])), a[1].max(b[1]).max(c[1]).min(view.height as f64 - 0.5));
    let [pa, pb, pc] = corners.map(|k| mesh.points[k as usize]);
    let normal = cross(sub(pb, pa), sub(pc, pa));
    let ranges = [norm(pa), norm(pb), norm(pc)];
    let mut out = Vec::new();
    let mut y = y0;
    while (y as f64 + 0.5) <= y1 {
        let mut x = x0;
        while (x as f64 + 0.5) <= x1 {
            let p = [x as f64 + 0.5, y as f64 + 0.5];
            // Barycentric weights from edge functions; all of one sign means inside (edges included).
            let (wa, wb, wc) = (edge(b, c, p) / area, edge(c, a, p) / area, edge(a, b, p) / area);
            let inside = wa >= 0.0 && wb >= 0.0 && wc >= 0.0;
            let ray = if inside { view.camera.ray(p, view.width, view.height) } else { None };
            if let Some(ray) = ray {
                let point = match method {
                    TriangleRule::RayTriangle => {
                        intersect_plane(ray, pa, normal).filter(|p| within_corner_ranges(norm(*p), ranges))
                    }
                    TriangleRule::NearestCorner => {
                        let nearest = if wa >= wb && wa >= wc {
                            pa
                        } else if wb >= wc {
                            pb
                        } else {
                            pc
                        };
                        Some(scale(ray, norm(nearest)))
                    }
                };
                if let Some(point) = point {
                    out.push(Sample { pixel: [x % view.width, y], point });
                }
            }
            x += view.step.max(1);
        }
        y += view.step.max(1);
    }
    out
}

/// Whether an intersection's range lies within 10 % of its triangle's corner ranges. In a
/// panorama a triangle's edges are curves, so a pixel inside the image triangle can miss the 3-D
/// one; near edge-on its plane is then met far away, and such points are dropped.
fn within_corner_ranges(range: f64, corners: [f64; 3]) -> bool {
    let (lo, hi) = (corners[0].min(corners[1]).min(corners[2]), corners[0].max(corners[1]).max(corners[2]));
    range >= 0.9 * lo && range <= 1.1 * hi
}

/// Where the ray from the origin along `ray` meets the plane through `on` with `normal`; `None`
/// when it runs (nearly) parallel to the plane or meets it behind the camera.
fn intersect_plane(ray: Point3, on: Point3, normal: Point3) -> Option<Point3> {
    let denominator = dot(normal, ray);
    let n = norm(normal);
    if n == 0.0 || denominator.abs() < 1e-6 * n {
        return None;
    }
    let t = dot(normal, on) / denominator;
    (t > 0.0 && t.is_finite()).then(|| scale(ray, t))
}

fn edge(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stages::upsample::triangles::image_mesh;

    #[test]
    fn ray_triangle_points_lie_on_a_tilted_plane_and_nearest_ones_do_not() {
        // A plane z = 8 + 0.5 x seen by a pinhole camera, sampled sparsely and projected.
        let camera = Camera::Pinhole {
            fx: 200.0,
            fy: 200.0,
            cx: 100.0,
            cy: 100.0,
            width: 200,
            height: 200,
            distortion: [0.0; 5],
        };
        let (mut pixels, mut points) = (Vec::new(), Vec::new());
        for i in 0..15 {
            for j in 0..15 {
                let (u, v) = (i as f64 * 14.0 + 3.0, j as f64 * 14.0 + 2.0);
                let ray = camera.ray([u, v], 200, 200).expect("ray");
                // Intersect with z = 8 + 0.5 x: t·rz = 8 + 0.5 t·rx.
                let t = 8.0 / (ray[2] - 0.5 * ray[0]);
                pixels.push([u, v]);
                points.push(scale(ray, t));
            }
        }
        let mesh = image_mesh(pixels, points, 1.0);
        let view = View { camera: &camera, width: 200, height: 200, step: 1, wraps: false };
        let off_plane = |s: &Sample| (s.point[2] - 8.0 - 0.5 * s.point[0]).abs();
        let rt = interpolate(&mesh, view, TriangleRule::RayTriangle);
        // The far side's triangles are longer than the mean and dropped (the paper's rule), so
        // about 60 % of the 196² covered pixels get a point.
        assert!(rt.len() > 15_000, "{} pixels filled", rt.len());
        assert!(rt.iter().map(off_plane).fold(0.0, f64::max) < 1e-9);
        let nearest = interpolate(&mesh, view, TriangleRule::NearestCorner);
        assert_eq!(nearest.len(), rt.len(), "the baseline fills the same pixels");
        let mean_off = nearest.iter().map(off_plane).sum::<f64>() / nearest.len() as f64;
        assert!(mean_off > 1e-3, "nearest-corner ranges step off the plane: {mean_off}");
        // Each pixel once.
        let mut seen: Vec<_> = rt.iter().map(|s| s.pixel).collect();
        seen.sort();
        seen.dedup();
        assert_eq!(seen.len(), rt.len());
    }
}
