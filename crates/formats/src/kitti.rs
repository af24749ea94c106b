//! KITTI Velodyne scans: a flat array of little-endian float32 `x y z reflectance`.

use crate::{FormatError, Limits, Problem};
use scanforge_geom::PointCloud;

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
    Ok(PointCloud { positions, intensity: Some(intensity), ..Default::default() })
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
