use crate::{FormatError, Problem};

/// Point-cloud formats, recognised by their first bytes rather than their names.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum CloudFormat {
    Ply,
}

/// What the bytes are, or an error naming what was found instead.
pub fn detect_cloud_format(bytes: &[u8]) -> Result<CloudFormat, FormatError> {
    if bytes.starts_with(b"ply\n") || bytes.starts_with(b"ply\r\n") {
        return Ok(CloudFormat::Ply);
    }
    let recognised = if bytes.starts_with(b"LASF") {
        Some("LAS/LAZ")
    } else if bytes.starts_with(b"ASTM-E57") {
        Some("E57")
    } else if bytes.starts_with(b"# .PCD") || bytes.starts_with(b"VERSION") {
        Some("PCD")
    } else {
        None
    };
    let message = match recognised {
        Some(kind) => format!("{kind} clouds are not supported yet; this version reads PLY"),
        None => format!(
            "not a recognised point-cloud format (starts with {:?}); expected PLY",
            String::from_utf8_lossy(&bytes[..bytes.len().min(8)])
        ),
    };
    Err(FormatError::invalid(Problem::new(message).at("byte 0")))
}
