//! Wang et al. §4's scoring (papers.md B6): each interpolated point's distance to its nearest
//! real point, summarised as the mean `m`, the standard deviation `σ`, and the shares farther than
//! 0.2, 0.4, 0.6 and 0.8 m (the columns of their Table 1).

use scanforge_geom::{NearestPoints, Point3};
use serde::Serialize;

/// The thresholds of the paper's Table 1, metres.
pub const THRESHOLDS_M: [f64; 4] = [0.2, 0.4, 0.6, 0.8];

/// One row of Table 1.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NearestStats {
    pub points: usize,
    pub mean_m: f64,
    pub sigma_m: f64,
    /// Shares of points farther than 0.2, 0.4, 0.6 and 0.8 m.
    pub beyond: [f64; 4],
    pub median_m: f64,
}

impl NearestStats {
    /// `None` for no distances.
    pub fn of(distances: &[f64]) -> Option<Self> {
        if distances.is_empty() {
            return None;
        }
        let n = distances.len() as f64;
        let mean = distances.iter().sum::<f64>() / n;
        let variance = distances.iter().map(|d| (d - mean).powi(2)).sum::<f64>() / n;
        let beyond = THRESHOLDS_M.map(|t| distances.iter().filter(|&&d| d > t).count() as f64 / n);
        let mut sorted = distances.to_vec();
        let mid = sorted.len() / 2;
        let (_, median, _) = sorted.select_nth_unstable_by(mid, f64::total_cmp);
        Some(NearestStats {
            points: distances.len(),
            mean_m: mean,
            sigma_m: variance.sqrt(),
            beyond,
            median_m: *median,
        })
    }
}

/// One row per named point set: its distances (by `distances`) summarised, with `method` set to
/// the name.
pub fn rows(distances: impl Fn(&[Point3]) -> Vec<f64>, sets: &[(&str, &[Point3])]) -> Vec<serde_json::Value> {
    sets.iter().map(|(name, points)| row(name, NearestStats::of(&distances(points)))).collect()
}

/// One row per named point set: the distances from each of `reference` to the set's nearest point.
pub fn reverse_rows(reference: &[Point3], sets: &[(&str, &[Point3])]) -> Vec<serde_json::Value> {
    sets.iter()
        .filter(|(_, points)| !points.is_empty())
        .map(|(name, points)| row(name, NearestStats::of(&NearestPoints::new(points).distances(reference))))
        .collect()
}

fn row(method: &str, stats: Option<NearestStats>) -> serde_json::Value {
    let mut value = serde_json::to_value(stats).unwrap_or_default();
    if let Some(object) = value.as_object_mut() {
        object.insert("method".into(), method.into());
    }
    value
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_columns_count_what_lies_beyond_each_threshold() {
        let s = NearestStats::of(&[0.1, 0.3, 0.5, 0.7, 0.9]).expect("some");
        assert!((s.mean_m - 0.5).abs() < 1e-12 && (s.sigma_m - 0.08f64.sqrt()).abs() < 1e-12);
        assert_eq!(s.beyond, [0.8, 0.6, 0.4, 0.2]);
        assert_eq!(s.median_m, 0.5);
        assert_eq!(NearestStats::of(&[]), None);
    }
}
