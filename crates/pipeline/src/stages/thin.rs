//! Thinning (Li et al. §2, step 3): one point per voxel, at the centroid of the points that fell
//! in it, with their mean colour, intensity and normal. Runs per station, so overlap between
//! stations survives for registration and dedupe to use.

use crate::{PipelineError, Progress, StageReport};
use foldhash::{HashMap, HashMapExt};
use rayon::prelude::*;
use scanforge_geom::{Aabb, PointCloud};
use serde::{Deserialize, Serialize};

pub const NAME: &str = "thin";
/// Derived voxel edge: this fraction of the survey's bounding-box diagonal …
const DERIVED_FRACTION_OF_DIAGONAL: f64 = 1.0 / 400.0;
/// … clamped to this range, in metres.
const DERIVED_RANGE_M: (f64, f64) = (1e-4, 0.02);

/// Voxel thinning options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Run the stage at all.
    pub enabled: bool,
    /// Voxel edge in metres; when absent, derived from the survey's extent (diagonal / 400,
    /// clamped to 0.1 mm – 2 cm) and stored resolved in the job's metrics.
    pub voxel_size_m: Option<f64>,
}

impl Default for Params {
    fn default() -> Self {
        Params { enabled: true, voxel_size_m: None }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), PipelineError> {
        match self.voxel_size_m {
            Some(v) if !(v.is_finite() && v > 0.0 && v <= 100.0) => Err(PipelineError::InvalidConfig(format!(
                "thin.voxel_size_m is {v}; expected a number of metres in (0, 100]"
            ))),
            _ => Ok(()),
        }
    }

    /// The voxel size: the given one, else derived from `bounds`.
    pub fn voxel_for(&self, bounds: &Aabb) -> f64 {
        let derived = (bounds.diagonal() * DERIVED_FRACTION_OF_DIAGONAL).clamp(DERIVED_RANGE_M.0, DERIVED_RANGE_M.1);
        self.voxel_size_m.unwrap_or(derived)
    }

    /// The parameters with the voxel size fixed, derived from `bounds` when not given.
    pub fn resolved(&self, bounds: &Aabb) -> Params {
        Params { enabled: self.enabled, voxel_size_m: Some(self.voxel_for(bounds)) }
    }
}

/// Thins every cloud with `params` (which must be resolved).
pub fn run(
    clouds: Vec<PointCloud>,
    params: &Params,
    progress: &dyn Progress,
    report: &mut StageReport,
) -> Result<Vec<PointCloud>, PipelineError> {
    report.points_in = clouds.iter().map(PointCloud::len).sum();
    let voxel =
        params.voxel_size_m.ok_or_else(|| PipelineError::InvalidConfig("thin.voxel_size_m was not resolved".into()))?;
    report.set("voxel_size_m", voxel);
    let out = if params.enabled {
        let done = std::sync::atomic::AtomicUsize::new(0);
        let total = clouds.len().max(1);
        clouds
            .par_iter()
            .map(|c| {
                let thinned = voxel_centroids(c, voxel, progress);
                progress.fraction((done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1) as f64 / total as f64);
                thinned
            })
            .collect::<Option<Vec<_>>>()
            .ok_or(PipelineError::Cancelled { stage: NAME })?
    } else {
        clouds
    };
    report.points_out = out.iter().map(PointCloud::len).sum();
    Ok(out)
}

/// Sums of everything that falls in one voxel.
#[derive(Default, Clone, Copy)]
struct Cell {
    count: u32,
    position: [f64; 3],
    color: [u32; 3],
    intensity: f64,
    normal: [f32; 3],
}

/// One point per occupied voxel, at the centroid, in order of each voxel's first point (so the
/// output is deterministic). `None` when cancelled.
pub fn voxel_centroids(cloud: &PointCloud, voxel: f64, progress: &dyn Progress) -> Option<PointCloud> {
    let Some(bounds) = cloud.bounds() else {
        return Some(PointCloud::default());
    };
    let inv = 1.0 / voxel;
    let key = |p: &[f64; 3]| -> [i64; 3] { std::array::from_fn(|a| ((p[a] - bounds.min[a]) * inv).floor() as i64) };
    let mut index: HashMap<[i64; 3], u32> = HashMap::with_capacity(cloud.len() / 2);
    let mut cells: Vec<Cell> = Vec::new();
    for (i, p) in cloud.positions.iter().enumerate() {
        if i % 65_536 == 0 && progress.cancelled() {
            return None;
        }
        let slot = *index.entry(key(p)).or_insert_with(|| {
            cells.push(Cell::default());
            (cells.len() - 1) as u32
        });
        let cell = &mut cells[slot as usize];
        cell.count += 1;
        for a in 0..3 {
            cell.position[a] += p[a];
        }
        if let Some(colors) = &cloud.colors {
            for a in 0..3 {
                cell.color[a] += colors[i][a] as u32;
            }
        }
        if let Some(intensity) = &cloud.intensity {
            cell.intensity += intensity[i] as f64;
        }
        if let Some(normals) = &cloud.normals {
            for a in 0..3 {
                cell.normal[a] += normals[i][a];
            }
        }
    }
    let n = |c: &Cell| c.count as f64;
    Some(PointCloud {
        positions: cells.iter().map(|c| c.position.map(|v| v / n(c))).collect(),
        colors: cloud
            .colors
            .as_ref()
            .map(|_| cells.iter().map(|c| c.color.map(|v| (v as f64 / n(c)).round() as u8)).collect()),
        intensity: cloud.intensity.as_ref().map(|_| cells.iter().map(|c| (c.intensity / n(c)) as f32).collect()),
        normals: cloud.normals.as_ref().map(|_| {
            cells
                .iter()
                .map(|c| {
                    let len = (c.normal.iter().map(|v| v * v).sum::<f32>()).sqrt().max(f32::MIN_POSITIVE);
                    c.normal.map(|v| v / len)
                })
                .collect()
        }),
        ..Default::default()
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NoProgress;

    #[test]
    fn one_centroid_per_voxel_with_mean_attributes() {
        let mut cloud =
            PointCloud::from_positions(vec![[0.1, 0.1, 0.1], [0.3, 0.3, 0.3], [1.5, 0.2, 0.2], [0.2, 0.2, 0.2]]);
        cloud.colors = Some(vec![[0, 0, 0], [200, 100, 50], [9, 9, 9], [100, 50, 25]]);
        let out = voxel_centroids(&cloud, 1.0, &NoProgress).expect("not cancelled");
        assert_eq!(out.len(), 2);
        assert!(out.positions[0].iter().all(|v| (v - 0.2).abs() < 1e-12), "{:?}", out.positions[0]);
        assert_eq!(out.colors.as_ref().expect("colours")[0], [100, 50, 25]);
        assert_eq!(out.positions[1], [1.5, 0.2, 0.2]);
    }

    #[test]
    fn a_dense_grid_thins_to_the_voxel_count() {
        // 40×40×1 points on a 1 mm grid, 4 mm voxels: exactly 10×10 cells.
        let positions =
            (0..1600).map(|i| [(i % 40) as f64 * 1e-3 + 5e-4, (i / 40) as f64 * 1e-3 + 5e-4, 0.0]).collect();
        let cloud = PointCloud::from_positions(positions);
        assert_eq!(voxel_centroids(&cloud, 4e-3, &NoProgress).expect("ran").len(), 100);
    }

    #[test]
    fn derived_voxel_size_follows_the_extent_and_is_clamped() {
        // The bunny (16 × 12 cm): half a millimetre, about its scan spacing.
        let bunny = Aabb { min: [0.0; 3], max: [0.16, 0.12, 0.0] };
        assert!((Params::default().resolved(&bunny).voxel_size_m.expect("set") - 0.0005).abs() < 1e-12);
        // A 6 × 8 m room would get 2.5 cm: clamped to 2 cm.
        let room = Aabb { min: [0.0; 3], max: [6.0, 8.0, 0.0] };
        assert_eq!(Params::default().resolved(&room).voxel_size_m, Some(0.02));
        let given = Params { voxel_size_m: Some(0.2), ..Params::default() };
        assert_eq!(given.resolved(&room).voxel_size_m, Some(0.2));
    }

    #[test]
    fn bad_sizes_are_refused_by_name() {
        for v in [0.0, -1.0, f64::NAN, 1e9] {
            let err = Params { voxel_size_m: Some(v), ..Params::default() }.validate().expect_err("must be refused");
            assert!(err.to_string().contains("thin.voxel_size_m"), "{err}");
        }
    }
}
