//! LAS and LAZ 1.2–1.4 through the `las` crate (pure Rust, LAZ via `laz`): scale and offset
//! applied, intensity (0–1), 16-bit colour (to 8-bit) and GPS time kept.

use crate::{FormatError, Limits, Problem};
use scanforge_geom::PointCloud;
use std::io::Cursor;

pub fn read_las(bytes: &[u8], limits: &Limits) -> Result<PointCloud, FormatError> {
    let bad = |e: las::Error| FormatError::invalid(Problem::new(format!("unreadable LAS/LAZ: {e}")));
    // The reader needs an owned, 'static source.
    let mut reader = las::Reader::new(Cursor::new(bytes.to_vec())).map_err(bad)?;
    let declared = reader.header().number_of_points();
    if declared > limits.max_points_per_cloud {
        return Err(FormatError::TooLarge(Problem::new(format!(
            "header declares {declared} points; the limit is {}",
            limits.max_points_per_cloud
        ))));
    }
    let data = reader.read_all().map_err(bad)?;
    if (data.len() as u64) < declared {
        return Err(FormatError::invalid(Problem::new(format!(
            "header declares {declared} points but only {} could be read (truncated file?)",
            data.len()
        ))));
    }
    let positions: Vec<[f64; 3]> = data.x().zip(data.y()).zip(data.z()).map(|((x, y), z)| [x, y, z]).collect();
    let intensity: Vec<f32> = data.intensity().map(|i| i as f32 / u16::MAX as f32).collect();
    let colors = data.rgb().map(|rgb| rgb.map(|(r, g, b)| [(r >> 8) as u8, (g >> 8) as u8, (b >> 8) as u8]).collect());
    let time = data.gps_time().map(|t| t.collect());
    Ok(PointCloud { positions, intensity: Some(intensity), colors, time, ..Default::default() })
}
