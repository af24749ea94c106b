//! KITTI Velodyne scans: a flat array of little-endian float32 `x y z reflectance`.

use crate::{FormatError, Limits, Problem};
use scanforge_geom::{Camera, PointCloud, Pose};

const RECORD: usize = 16;

pub fn read_kitti(bytes: &[u8], limits: &Limits) -> Result<PointCloud, FormatError> {
    if !bytes.len().is_multiple_of(RECORD) {
        return Err(FormatError::invalid(Problem::new(format!(
            "a KITTI .bin holds 16-byte records (x y z reflectance as float32); {} bytes is not a multiple of 16 (truncated file?)",
            bytes.len()
        ))));
    }
    let n = bytes.len() / RECORD;
    if n as u64 > limits.max_points_per_cloud {
        return Err(FormatError::TooLarge(Problem::new(format!(
            "{n} points; the limit is {}",
            limits.max_points_per_cloud
        ))));
    }
    let f = |c: &[u8], i: usize| f32::from_le_bytes([c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]]);
    let mut positions = Vec::with_capacity(n);
    let mut intensity = Vec::with_capacity(n);
    for c in bytes.chunks_exact(RECORD) {
        positions.push([f(c, 0) as f64, f(c, 1) as f64, f(c, 2) as f64]);
        intensity.push(f(c, 3));
    }
    let ring = rings(&positions);
    Ok(PointCloud { positions, intensity: Some(intensity), ring, ..Default::default() })
}

/// The laser ring of each point. A KITTI scan holds no ring index, but its points are stored ring
/// by ring, each sweeping azimuth upwards from 0: a new ring starts where the azimuth crosses 0
/// from negative to positive (the sweep's +π → −π wrap is mid-ring). Checked on the shared frame:
/// 64 rings of 1 086–2 066 points (`shared/data/README.md`). `None` when the crossings do not look
/// like a spinning sensor's (more than 256 rings).
pub fn rings(positions: &[[f64; 3]]) -> Option<Vec<u16>> {
    let mut out = Vec::with_capacity(positions.len());
    let mut ring = 0u16;
    let mut previous: Option<f64> = None;
    for p in positions {
        let azimuth = p[1].atan2(p[0]);
        if previous.is_some_and(|a| a < 0.0 && azimuth >= 0.0 && azimuth - a < 1.0) {
            ring = ring.checked_add(1)?;
        }
        previous = Some(azimuth);
        out.push(ring);
    }
    (ring < 256).then_some(out)
}

/// A KITTI `calib.txt`: the left colour camera (`P2`) and its pose in the Velodyne frame.
#[derive(Debug, Clone, PartialEq)]
pub struct KittiCalib {
    /// `P2`'s left 3×3, the rectified intrinsics.
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Camera 2 → Velodyne: the inverse of `T(K⁻¹ · P2[:, 3]) · R0_rect · Tr_velo_to_cam`
    /// (`shared/design/scan-archive.md`).
    pub camera_to_velodyne: Pose,
}

impl KittiCalib {
    pub fn parse(text: &str) -> Result<Self, FormatError> {
        let field = |key: &str, n: usize| -> Result<Vec<f64>, FormatError> {
            let line = text
                .lines()
                .find(|l| l.split(':').next().map(str::trim) == Some(key))
                .ok_or_else(|| FormatError::invalid(Problem::new(format!("calib.txt has no {key} line"))))?;
            let values: Vec<f64> = line
                .split_once(':')
                .map(|(_, v)| v.split_whitespace().map(str::parse).collect::<Result<_, _>>())
                .unwrap_or(Ok(Vec::new()))
                .map_err(|e| FormatError::invalid(Problem::new(format!("calib.txt {key}: {e}"))))?;
            if values.len() != n || values.iter().any(|v| !v.is_finite()) {
                return Err(FormatError::invalid(Problem::new(format!(
                    "calib.txt {key} holds {} finite numbers, expected {n}",
                    values.len()
                ))));
            }
            Ok(values)
        };
        let p2 = field("P2", 12)?;
        let r0 = field("R0_rect", 9)?;
        let tr = field("Tr_velo_to_cam", 12)?;
        let k = nalgebra::Matrix3::new(p2[0], p2[1], p2[2], p2[4], p2[5], p2[6], p2[8], p2[9], p2[10]);
        let k_inv = k.try_inverse().ok_or_else(|| FormatError::invalid(Problem::new("calib.txt P2 is singular")))?;
        let t = k_inv * nalgebra::Vector3::new(p2[3], p2[7], p2[11]);
        let mut rect = nalgebra::Matrix4::identity();
        rect.fixed_view_mut::<3, 3>(0, 0).copy_from(&nalgebra::Matrix3::from_row_slice(&r0));
        let mut velo_to_cam = nalgebra::Matrix4::identity();
        velo_to_cam.fixed_view_mut::<3, 4>(0, 0).copy_from(&nalgebra::Matrix3x4::from_row_slice(&tr));
        let mut shift = nalgebra::Matrix4::identity();
        shift.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
        let m = shift * rect * velo_to_cam;
        let rows = std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]));
        let camera_from_velodyne = Pose::from_matrix(rows)
            .map_err(|e| FormatError::invalid(Problem::new(format!("calib.txt camera transform: {e}"))))?;
        Ok(KittiCalib {
            fx: p2[0],
            fy: p2[5],
            cx: p2[2],
            cy: p2[6],
            camera_to_velodyne: camera_from_velodyne.inverse(),
        })
    }

    /// The pinhole camera for a `width × height` picture (rectified: no distortion).
    pub fn camera(&self, width: u32, height: u32) -> Camera {
        Camera::Pinhole { fx: self.fx, fy: self.fy, cx: self.cx, cy: self.cy, width, height, distortion: [0.0; 5] }
    }
}

/// Whether bytes (possibly only a prefix of the file) look like a KITTI scan: 16-byte records of
/// finite, plausible floats (the format has no magic number, so the content has to vouch for
/// itself). The full reader checks that the length is a whole number of records.
pub fn looks_like_kitti(bytes: &[u8]) -> bool {
    if bytes.len() < RECORD {
        return false;
    }
    bytes.chunks_exact(RECORD).take(256).all(|c| {
        (0..4).all(|i| {
            let v = f32::from_le_bytes([c[4 * i], c[4 * i + 1], c[4 * i + 2], c[4 * i + 3]]);
            v.is_finite() && v.abs() < 1e4
        })
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(name: &str) -> Vec<u8> {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data/kitti/000000");
        std::fs::read(dir.join(name)).expect(name)
    }

    #[test]
    fn the_shared_frame_has_64_rings_falling_in_elevation() {
        let cloud = read_kitti(&frame("velodyne.bin"), &Limits::default()).expect("reads");
        let ring = cloud.ring.as_ref().expect("rings");
        assert_eq!(ring.last().copied(), Some(63));
        let elevation = |r: u16| {
            let mut e: Vec<f64> = cloud
                .positions
                .iter()
                .zip(ring)
                .filter(|(_, k)| **k == r)
                .map(|(p, _)| p[2].atan2(p[0].hypot(p[1])).to_degrees())
                .collect();
            e.sort_by(f64::total_cmp);
            e[e.len() / 2]
        };
        let (top, bottom) = (elevation(0), elevation(63));
        assert!(top > 1.0 && bottom < -22.0, "median elevations {top:.1}° … {bottom:.1}°");
    }

    #[test]
    fn the_calibration_projects_velodyne_points_into_the_picture() {
        let calib = KittiCalib::parse(std::str::from_utf8(&frame("calib.txt")).expect("text")).expect("parses");
        let camera = calib.camera(1224, 370);
        let cloud = read_kitti(&frame("velodyne.bin"), &Limits::default()).expect("reads");
        let to_camera = calib.camera_to_velodyne.inverse();
        let seen = cloud.positions.iter().filter(|p| camera.project(&to_camera.apply(p), 1224, 370).is_some()).count();
        // About 15–17 % of a KITTI frame falls in the left colour camera (shared/data/README.md).
        let share = seen as f64 / cloud.len() as f64;
        assert!((0.14..0.18).contains(&share), "{share}");
        let err = KittiCalib::parse("P2: 1 2 3").expect_err("must be refused").to_string();
        assert!(err.contains("P2"), "{err}");
    }
}
