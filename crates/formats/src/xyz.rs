//! XYZ text: one point a line, `x y z` and optionally `r g b` (0–255) or an intensity, separated
//! by spaces, tabs, commas or semicolons; `#` and `//` lines are comments.

use crate::{FormatError, Limits, Problem};
use scanforge_geom::PointCloud;

pub fn read_xyz(bytes: &[u8], limits: &Limits) -> Result<(PointCloud, usize), FormatError> {
    let text = std::str::from_utf8(bytes).map_err(|e| {
        FormatError::invalid(Problem::new(format!("XYZ text is not UTF-8 at byte {}", e.valid_up_to())))
    })?;
    let mut cloud = PointCloud::default();
    let mut colors = Vec::new();
    let mut intensity = Vec::new();
    let mut columns = None;
    let mut dropped = 0;
    for (i, line) in text.lines().enumerate() {
        let line = line.trim();
        if line.is_empty() || line.starts_with('#') || line.starts_with("//") {
            continue;
        }
        let values: Result<Vec<f64>, _> = line
            .split(|c: char| c.is_whitespace() || c == ',' || c == ';')
            .filter(|t| !t.is_empty())
            .map(str::parse::<f64>)
            .collect();
        let values = values.map_err(|_| {
            FormatError::invalid(
                Problem::new(format!("expected numbers, found {line:?}")).at(format!("line {}", i + 1)),
            )
        })?;
        let n = *columns.get_or_insert(values.len());
        if values.len() != n || n < 3 {
            return Err(FormatError::invalid(
                Problem::new(format!("line has {} values; the file's lines have {n} (at least x y z)", values.len()))
                    .at(format!("line {}", i + 1)),
            ));
        }
        if cloud.positions.len() as u64 >= limits.max_points_per_cloud {
            return Err(FormatError::TooLarge(Problem::new(format!(
                "more than {} points",
                limits.max_points_per_cloud
            ))));
        }
        if !values[..3].iter().all(|v| v.is_finite()) {
            dropped += 1;
            continue;
        }
        cloud.positions.push([values[0], values[1], values[2]]);
        match n {
            4 => intensity.push(values[3] as f32),
            6.. => colors.push([values[3], values[4], values[5]].map(|v| v.round().clamp(0.0, 255.0) as u8)),
            _ => {}
        }
    }
    match columns {
        Some(4) => cloud.intensity = Some(intensity),
        Some(6..) => cloud.colors = Some(colors),
        _ => {}
    }
    Ok((cloud, dropped))
}

/// Whether text looks like XYZ: its first data line is three or more numbers.
pub fn looks_like_xyz(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(4096)];
    let Ok(text) = std::str::from_utf8(head).or_else(|e| std::str::from_utf8(&head[..e.valid_up_to()])) else {
        return false;
    };
    text.lines().map(str::trim).find(|l| !l.is_empty() && !l.starts_with('#') && !l.starts_with("//")).is_some_and(
        |l| {
            let tokens: Vec<&str> =
                l.split(|c: char| c.is_whitespace() || c == ',' || c == ';').filter(|t| !t.is_empty()).collect();
            tokens.len() >= 3 && tokens.iter().all(|t| t.parse::<f64>().is_ok())
        },
    )
}
