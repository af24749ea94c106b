//! One elimination pass (Li et al. §4 steps 1–4): the stations' clouds merged with their station
//! labels and precision weights, exact duplicates dropped, the overlap found, each overlap voxel of
//! two or more points replaced by its Gaussian-weighted barycentre.

use super::Overlap;
use super::barycentre::gaussian_barycentre;
use super::overlap;
use crate::Progress;
use foldhash::{HashSet, HashSetExt};
use rayon::prelude::*;
use scanforge_geom::{Aabb, Point3, PointCloud};

/// Ranges below this (metres) count as this, so a point at its own scanner does not dominate.
const MIN_RANGE_M: f64 = 1e-3;

/// The stations' clouds as one, each point labelled with its station and its precision weight.
pub struct Merged {
    pub cloud: PointCloud,
    pub station: Vec<u32>,
    precision: Vec<f64>,
    origin: Point3,
}

impl Merged {
    pub fn new(clouds: &[PointCloud], station_origins: &[Point3], precision_weighting: bool) -> Merged {
        let mut cloud = PointCloud::default();
        let mut station = Vec::new();
        let mut precision = Vec::new();
        for (s, c) in clouds.iter().enumerate() {
            cloud.append(c);
            station.extend(std::iter::repeat_n(s as u32, c.len()));
            let o = station_origins.get(s).copied().unwrap_or_default();
            precision.extend(c.positions.iter().map(|p| {
                if !precision_weighting {
                    return 1.0;
                }
                let range = (0..3).map(|a| (p[a] - o[a]).powi(2)).sum::<f64>().sqrt().max(MIN_RANGE_M);
                1.0 / (range * range)
            }));
        }
        let origin = Aabb::of_points(&cloud.positions).map(|b| b.min).unwrap_or_default();
        Merged { cloud, station, precision, origin }
    }

    pub fn stations(&self) -> usize {
        self.station.iter().max().map_or(0, |m| *m as usize + 1)
    }

    pub fn voxel(&self, p: &Point3, r: f64) -> [i64; 3] {
        std::array::from_fn(|a| ((p[a] - self.origin[a]) / r).floor() as i64)
    }
}

/// What one elimination did: which input points it kept untouched, the barycentres that replace
/// the rest of the overlap, and which points those replaced.
pub struct Elimination {
    pub kept: Vec<usize>,
    pub barycentres: PointCloud,
    pub removed: Vec<usize>,
    pub exact_duplicates: usize,
    pub overlap_points: usize,
    pub neighbourhoods: usize,
}

impl Elimination {
    pub fn fused(&self, merged: &Merged) -> PointCloud {
        let mut fused = merged.cloud.select(&self.kept);
        if !self.barycentres.is_empty() {
            fused.append(&self.barycentres);
        }
        fused
    }
}

pub fn eliminate(merged: &Merged, test: Overlap, r: f64, progress: &dyn Progress) -> Option<Elimination> {
    let points = &merged.cloud.positions;
    // 1. Exact duplicates: the first of each position stays.
    let mut seen = HashSet::with_capacity(points.len());
    let duplicate: Vec<bool> = points.iter().map(|p| !seen.insert(p.map(f64::to_bits))).collect();
    drop(seen);
    let exact_duplicates = duplicate.iter().filter(|d| **d).count();
    if progress.cancelled() {
        return None;
    }
    // 2. The overlap.
    let in_overlap = overlap::overlap_mask(merged, test, r);
    if progress.cancelled() {
        return None;
    }
    // 3. Neighbourhoods: the overlap's points sorted by voxel, then each run of one voxel.
    let mut overlap: Vec<([i64; 3], u32)> = (0..points.len())
        .filter(|&i| in_overlap[i] && !duplicate[i])
        .map(|i| (merged.voxel(&points[i], r), i as u32))
        .collect();
    overlap.par_sort_unstable();
    let mut starts: Vec<usize> = (0..overlap.len()).filter(|&i| i == 0 || overlap[i].0 != overlap[i - 1].0).collect();
    starts.push(overlap.len());
    let groups: Vec<&[([i64; 3], u32)]> = starts.windows(2).map(|w| &overlap[w[0]..w[1]]).collect();
    let replaced: Vec<Option<Replacement>> = groups
        .par_iter()
        .map(|group| {
            if group.len() < 2 {
                return None;
            }
            let members: Vec<u32> = group.iter().map(|(_, i)| *i).collect();
            let (theta, weights) = gaussian_barycentre(points, &merged.precision, &members, r);
            Some(Replacement { theta, weights, members })
        })
        .collect();
    if progress.cancelled() {
        return None;
    }
    let mut removed_mask = duplicate;
    let mut barycentres = Barycentres::for_cloud(&merged.cloud);
    for Replacement { theta, weights, members } in replaced.iter().flatten() {
        barycentres.push(&merged.cloud, *theta, weights, members);
        for m in members {
            removed_mask[*m as usize] = true;
        }
    }
    let kept = (0..points.len()).filter(|&i| !removed_mask[i]).collect();
    let removed = (0..points.len()).filter(|&i| removed_mask[i]).collect();
    Some(Elimination {
        kept,
        removed,
        exact_duplicates,
        overlap_points: in_overlap.iter().filter(|o| **o).count(),
        neighbourhoods: replaced.iter().flatten().count(),
        barycentres: barycentres.cloud,
    })
}

/// One neighbourhood's barycentre, the weights it was built with, and the points it replaces.
struct Replacement {
    theta: Point3,
    weights: Vec<f64>,
    members: Vec<u32>,
}

/// The barycentres being built, with the attributes every input point has.
struct Barycentres {
    cloud: PointCloud,
}

impl Barycentres {
    fn for_cloud(source: &PointCloud) -> Self {
        Barycentres {
            cloud: PointCloud {
                colors: source.colors.as_ref().map(|_| Vec::new()),
                intensity: source.intensity.as_ref().map(|_| Vec::new()),
                normals: source.normals.as_ref().map(|_| Vec::new()),
                ..Default::default()
            },
        }
    }

    fn push(&mut self, source: &PointCloud, theta: Point3, weights: &[f64], members: &[u32]) {
        self.cloud.positions.push(theta);
        let weighted = |value: &dyn Fn(usize) -> f64| -> f64 {
            weights.iter().zip(members).map(|(w, m)| w * value(*m as usize)).sum()
        };
        if let (Some(out), Some(colors)) = (self.cloud.colors.as_mut(), &source.colors) {
            out.push(std::array::from_fn(|a| weighted(&|i| f64::from(colors[i][a])).round().clamp(0.0, 255.0) as u8));
        }
        if let (Some(out), Some(intensity)) = (self.cloud.intensity.as_mut(), &source.intensity) {
            out.push(weighted(&|i| f64::from(intensity[i])) as f32);
        }
        if let (Some(out), Some(normals)) = (self.cloud.normals.as_mut(), &source.normals) {
            let n: [f64; 3] = std::array::from_fn(|a| weighted(&|i| f64::from(normals[i][a])));
            let length = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt().max(f64::MIN_POSITIVE);
            out.push(n.map(|v| (v / length) as f32));
        }
    }
}
