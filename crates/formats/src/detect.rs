use crate::{FormatError, Problem};

/// Point-cloud formats, recognised by their content rather than their names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CloudFormat {
    Ply,
    Las,
    E57,
    Xyz,
    Kitti,
    Pcd,
}

/// What the bytes are, or an error naming what was found instead. `name` only breaks the tie
/// for KITTI `.bin`, the one format without a signature (its bytes must still look like one).
pub fn detect_cloud_format(bytes: &[u8], name: &str) -> Result<CloudFormat, FormatError> {
    if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
        return Ok(CloudFormat::Ply);
    }
    if bytes.starts_with(b"LASF") {
        return Ok(CloudFormat::Las);
    }
    if bytes.starts_with(b"ASTM-E57") {
        return Ok(CloudFormat::E57);
    }
    if bytes.starts_with(b"# .PCD") || bytes.starts_with(b"VERSION") || bytes.starts_with(b"FIELDS") {
        return Ok(CloudFormat::Pcd);
    }
    let message = if crate::xyz::looks_like_xyz(bytes) {
        return Ok(CloudFormat::Xyz);
    } else if name.to_ascii_lowercase().ends_with(".bin") && crate::kitti::looks_like_kitti(bytes) {
        return Ok(CloudFormat::Kitti);
    } else {
        format!(
            "not a recognised point-cloud format (starts with {:?}); expected PLY, LAS/LAZ, E57, PCD, XYZ text or KITTI .bin",
            String::from_utf8_lossy(&bytes[..bytes.len().min(8)])
        )
    };
    Err(FormatError::invalid(Problem::new(message).at("byte 0")))
}
