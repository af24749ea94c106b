//! Camera models and their two directions: a camera-frame point to continuous pixel
//! coordinates (`project`), and a pixel back to the unit ray through it (`ray`). Pixel `(i, j)`
//! covers `[i, i + 1) × [j, j + 1)`, so its centre is at `(i + 0.5, j + 0.5)`; the integer part of
//! a projection is the pixel index of `shared/design/scan-archive.md`.

use crate::Point3;

/// A camera's projection model (see `shared/design/scan-archive.md`).
#[derive(Debug, Clone, PartialEq)]
pub enum Camera {
    /// A full panorama: row from inclination, column from azimuth (upsampling paper, Eq. 1–2).
    Equirectangular,
    /// OpenCV pinhole, with optional `[k1, k2, p1, p2, k3]` distortion.
    Pinhole { fx: f64, fy: f64, cx: f64, cy: f64, width: u32, height: u32, distortion: [f64; 5] },
    /// E57 spherical image: rows and columns at fixed angular steps (radians per pixel).
    Spherical { width: u32, height: u32, pixel_width: f64, pixel_height: f64 },
    /// E57 cylindrical image.
    Cylindrical { width: u32, height: u32, radius: f64, principal_y: f64, pixel_width: f64, pixel_height: f64 },
    /// A photo for reference only: no projection is known.
    VisualReference { width: u32, height: u32 },
}

impl Camera {
    /// The model's name, as `inspect` reports it.
    pub fn kind(&self) -> &'static str {
        match self {
            Camera::Equirectangular => "equirectangular",
            Camera::Pinhole { .. } => "pinhole",
            Camera::Spherical { .. } => "spherical",
            Camera::Cylindrical { .. } => "cylindrical",
            Camera::VisualReference { .. } => "visual",
        }
    }
    /// The picture size the model fixes (a panorama takes its size from its picture).
    pub fn declared_size(&self) -> Option<(u32, u32)> {
        match self {
            Camera::Equirectangular => None,
            Camera::Pinhole { width, height, .. }
            | Camera::Spherical { width, height, .. }
            | Camera::Cylindrical { width, height, .. }
            | Camera::VisualReference { width, height } => Some((*width, *height)),
        }
    }

    /// Whether `project` and `ray` are defined for this model (pinhole and panorama today).
    pub fn projects(&self) -> bool {
        matches!(self, Camera::Equirectangular | Camera::Pinhole { .. })
    }

    /// Continuous pixel coordinates `[col, row]` of a camera-frame point in a `width × height`
    /// picture, or `None` when the point is behind the camera, at its centre, or off the picture.
    pub fn project(&self, p: &Point3, width: u32, height: u32) -> Option<[f64; 2]> {
        let (w, h) = (width as f64, height as f64);
        let px = match self {
            // Upsampling paper Eq. 1–2: inclination from +z, azimuth from +x.
            Camera::Equirectangular => {
                let r = crate::vector::norm(*p);
                if r <= 0.0 {
                    return None;
                }
                let theta = (p[2] / r).clamp(-1.0, 1.0).acos();
                let phi = p[1].atan2(p[0]);
                [(phi / std::f64::consts::TAU + 0.5) * w, theta / std::f64::consts::PI * h]
            }
            Camera::Pinhole { fx, fy, cx, cy, distortion, .. } => {
                if p[2] <= 1e-9 {
                    return None;
                }
                let [x, y] = distort([p[0] / p[2], p[1] / p[2]], distortion);
                [fx * x + cx, fy * y + cy]
            }
            _ => return None,
        };
        (px[0] >= 0.0 && px[0] < w && px[1] >= 0.0 && px[1] < h).then_some(px)
    }

    /// The unit camera-frame direction through continuous pixel coordinates `[col, row]`.
    pub fn ray(&self, px: [f64; 2], width: u32, height: u32) -> Option<Point3> {
        match self {
            Camera::Equirectangular => {
                let theta = px[1] / height as f64 * std::f64::consts::PI;
                let phi = (px[0] / width as f64 - 0.5) * std::f64::consts::TAU;
                Some([theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos()])
            }
            Camera::Pinhole { fx, fy, cx, cy, distortion, .. } => {
                let [x, y] = undistort([(px[0] - cx) / fx, (px[1] - cy) / fy], distortion);
                let n = (x * x + y * y + 1.0).sqrt();
                Some([x / n, y / n, 1.0 / n])
            }
            _ => None,
        }
    }
}

/// OpenCV's radial-tangential model on normalised coordinates.
fn distort([x, y]: [f64; 2], d: &[f64; 5]) -> [f64; 2] {
    let [k1, k2, p1, p2, k3] = *d;
    let r2 = x * x + y * y;
    let radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3));
    [x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x), y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y]
}

/// The inverse of `distort` by fixed-point iteration (as OpenCV's `undistortPoints`); exact when
/// there is no distortion.
fn undistort(target: [f64; 2], d: &[f64; 5]) -> [f64; 2] {
    if d.iter().all(|k| *k == 0.0) {
        return target;
    }
    let mut p = target;
    for _ in 0..20 {
        let q = distort(p, d);
        p = [p[0] + target[0] - q[0], p[1] + target[1] - q[1]];
    }
    p
}

#[cfg(test)]
mod tests {
    use super::*;

    fn norm(p: Point3) -> Point3 {
        let n = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        [p[0] / n, p[1] / n, p[2] / n]
    }

    fn assert_round_trip(camera: &Camera, p: Point3, w: u32, h: u32) {
        let px = camera.project(&p, w, h).expect("in view");
        let ray = camera.ray(px, w, h).expect("a ray");
        let want = norm(p);
        let err = (0..3).map(|a| (ray[a] - want[a]).abs()).fold(0.0, f64::max);
        assert!(err < 1e-9, "{camera:?} {p:?}: ray {ray:?} vs {want:?}");
    }

    #[test]
    fn a_pixel_ray_goes_back_through_the_point_that_projected_there() {
        let pano = Camera::Equirectangular;
        for p in [[1.0, 0.2, 0.3], [-2.0, -1.0, -0.5], [0.1, 3.0, 2.0]] {
            assert_round_trip(&pano, p, 2048, 1024);
        }
        let distortion = [-0.3, 0.1, 0.001, -0.002, 0.0];
        let pinhole =
            Camera::Pinhole { fx: 700.0, fy: 710.0, cx: 600.0, cy: 180.0, width: 1224, height: 370, distortion };
        for p in [[0.1, 0.05, 1.0], [-3.0, 1.0, 10.0], [4.0, -1.2, 9.0]] {
            assert_round_trip(&pinhole, p, 1224, 370);
        }
        assert_eq!(pinhole.project(&[0.0, 0.0, -1.0], 1224, 370), None, "behind the camera");
    }

    #[test]
    fn the_panorama_follows_eq_1_2() {
        // +x is the middle column, +y a quarter turn to the right, +z the top row.
        let pano = Camera::Equirectangular;
        let px = pano.project(&[1.0, 0.0, 0.0], 400, 200).expect("in view");
        assert!((px[0] - 200.0).abs() < 1e-9 && (px[1] - 100.0).abs() < 1e-9, "{px:?}");
        let px = pano.project(&[0.0, 1.0, 0.0], 400, 200).expect("in view");
        assert!((px[0] - 300.0).abs() < 1e-9, "{px:?}");
        let px = pano.project(&[0.0, 0.0, 1.0], 400, 200).expect("in view");
        assert!(px[1].abs() < 1e-9, "{px:?}");
    }
}
