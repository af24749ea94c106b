//! Overlap redundancy elimination (Li et al. §4, steps 1–5 and Eq. 1, as restored in
//! `shared/design/papers.md` A2), run after registration and before fusion (A1):
//! 1. exact duplicates ("same-name points", zero distance) are removed first and counted;
//! 2. the overlap between stations is found (`overlap.rs`: the paper's boxes, or shared voxels);
//! 3. the overlap is partitioned into voxels of edge `r`, and each voxel holding two or more points
//!    is replaced by their Gaussian-weighted barycentre (`barycentre.rs`), weighted also by each
//!    point's measurement precision (`1 / range²` from its own station) when that is on, with
//!    colour, intensity and normal carried by the same weights;
//! 4. points outside the overlap are untouched; kept points plus barycentres are the fused cloud.
//!
//! With `compare` on, the stage also runs the other overlap test and the two baselines of the
//! paper's Table 1 at the same removal rate (`baselines.rs`) and reports what each costs
//! (`cost.rs`); the page plots the rows.

mod barycentre;
mod baselines;
mod cost;
mod overlap;

pub use overlap::Overlap;

use crate::{PipelineError, Progress, StageReport};
use barycentre::gaussian_barycentre;
use foldhash::{HashSet, HashSetExt};
use rayon::prelude::*;
use scanforge_geom::{Aabb, GroundTruth, Point3, PointCloud};
use serde::{Deserialize, Serialize};
use std::time::Instant;

pub const NAME: &str = "dedupe";
/// Ranges below this (metres) count as this, so a point at its own scanner does not dominate.
const MIN_RANGE_M: f64 = 1e-3;

/// Overlap redundancy elimination options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct Params {
    /// Run the stage at all.
    pub enabled: bool,
    /// How the overlap between stations is found: `voxels` (shared voxels of edge `r`) or `boxes`
    /// (the paper's bounding boxes).
    pub overlap: Overlap,
    /// The neighbourhood size `r` of Eq. 1, metres; when absent, the thinning voxel, so an overlap
    /// ends at the density of one station.
    pub radius_m: Option<f64>,
    /// Weight each point also by its measurement precision (1 / range² from its own station).
    pub precision_weighting: bool,
    /// Also run the other overlap test and the uniform and curvature baselines at the same removal
    /// rate, and measure what each costs (Table 1 of the paper, with Chamfer/Hausdorff distances).
    pub compare: bool,
    /// Above this many input points the comparison is skipped (it costs several times the
    /// elimination itself: neighbour searches and distances to the reference for four clouds).
    pub compare_max_points: usize,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            enabled: true,
            overlap: Overlap::Voxels,
            radius_m: None,
            precision_weighting: true,
            compare: true,
            compare_max_points: 2_000_000,
        }
    }
}

impl Params {
    pub fn validate(&self) -> Result<(), PipelineError> {
        match self.radius_m {
            Some(r) if !(r.is_finite() && r > 0.0 && r <= 10.0) => Err(PipelineError::InvalidConfig(format!(
                "dedupe.radius_m is {r}; expected a number of metres in (0, 10]"
            ))),
            _ => Ok(()),
        }
    }

    /// The parameters with `r` fixed: the thinning voxel when not given.
    pub fn resolved(&self, thin_voxel_m: f64) -> Params {
        Params { radius_m: Some(self.radius_m.unwrap_or(thin_voxel_m)), ..self.clone() }
    }
}

/// The stations' clouds as one, each point labelled with its station and its precision weight.
pub struct Merged {
    pub cloud: PointCloud,
    pub station: Vec<u32>,
    precision: Vec<f64>,
    origin: Point3,
}

impl Merged {
    fn new(clouds: &[PointCloud], station_origins: &[Point3], precision_weighting: bool) -> Merged {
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

    fn stations(&self) -> usize {
        self.station.iter().max().map_or(0, |m| *m as usize + 1)
    }

    fn voxel(&self, p: &Point3, r: f64) -> [i64; 3] {
        std::array::from_fn(|a| ((p[a] - self.origin[a]) / r).floor() as i64)
    }
}

/// What one elimination did: which input points it kept untouched, the barycentres that replace
/// the rest of the overlap, and which points those replaced.
struct Elimination {
    kept: Vec<usize>,
    barycentres: PointCloud,
    removed: Vec<usize>,
    exact_duplicates: usize,
    overlap_points: usize,
    neighbourhoods: usize,
}

impl Elimination {
    fn fused(&self, merged: &Merged) -> PointCloud {
        let mut fused = merged.cloud.select(&self.kept);
        if !self.barycentres.is_empty() {
            fused.append(&self.barycentres);
        }
        fused
    }
}

fn eliminate(merged: &Merged, test: Overlap, r: f64, progress: &dyn Progress) -> Option<Elimination> {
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

/// One row of the comparison (Li et al. Table 1's columns, plus what the removal cost).
#[derive(Debug, Clone, Serialize)]
pub struct ComparisonRow {
    pub method: String,
    pub points_before: usize,
    pub points_after: usize,
    pub removed: usize,
    pub removal_rate: f64,
    pub seconds: f64,
    #[serde(flatten)]
    pub cost: cost::Cost,
}

/// The stage's output: the fused cloud (kept points and barycentres) and the points it removed.
pub struct Deduped {
    pub fused: PointCloud,
    pub removed: PointCloud,
}

/// Eliminates the overlap redundancy of `clouds` (world frame, one per station, whose scanners
/// stood at `station_origins`) with `params` (resolved).
pub fn run(
    clouds: Vec<PointCloud>,
    station_origins: &[Point3],
    truth: &GroundTruth,
    params: &Params,
    progress: &dyn Progress,
    report: &mut StageReport,
) -> Result<Deduped, PipelineError> {
    report.points_in = clouds.iter().map(PointCloud::len).sum();
    let r = params.radius_m.ok_or_else(|| PipelineError::InvalidConfig("dedupe.radius_m was not resolved".into()))?;
    let merged = Merged::new(&clouds, station_origins, params.precision_weighting);
    drop(clouds);
    if !params.enabled {
        report.points_out = merged.cloud.len();
        return Ok(Deduped { fused: merged.cloud, removed: PointCloud::default() });
    }
    let cancelled = || PipelineError::Cancelled { stage: NAME };
    let started = Instant::now();
    let ours = eliminate(&merged, params.overlap, r, progress).ok_or_else(cancelled)?;
    let seconds = started.elapsed().as_secs_f64();
    let fused = ours.fused(&merged);
    let before = merged.cloud.len();
    report.points_out = fused.len();
    report.set("radius_m", r);
    report.set("overlap", params.overlap.label());
    report.set("precision_weighting", params.precision_weighting);
    report.set("exact_duplicates", ours.exact_duplicates);
    report.set("overlap_points", ours.overlap_points);
    report.set("barycentres", ours.neighbourhoods);
    report.set("removal_rate", (before - fused.len()) as f64 / before.max(1) as f64);
    report.set("elimination_seconds", seconds);
    progress.fraction(0.3);
    if params.compare && before <= params.compare_max_points {
        let started = Instant::now();
        let rows = compare(&merged, &fused, seconds, truth, params, progress).ok_or_else(cancelled)?;
        report.set("comparison", serde_json::to_value(rows).unwrap_or_default());
        report.set("comparison_seconds", started.elapsed().as_secs_f64());
    } else if params.compare {
        report.set(
            "comparison_skipped",
            format!("{before} points is above dedupe.compare_max_points ({})", params.compare_max_points),
        );
    }
    let removed = merged.cloud.select(&ours.removed);
    Ok(Deduped { fused, removed })
}

/// The comparison rows: ours, the other overlap test, and the two baselines at our removal rate.
fn compare(
    merged: &Merged,
    fused: &PointCloud,
    seconds: f64,
    truth: &GroundTruth,
    params: &Params,
    progress: &dyn Progress,
) -> Option<Vec<ComparisonRow>> {
    let r = params.radius_m.unwrap_or_default();
    let before = &merged.cloud.positions;
    let reference = cost::Reference::new(truth);
    let tau = 2.0 * r;
    let row = |method: String, after: &[Point3], seconds: f64| ComparisonRow {
        method,
        points_before: before.len(),
        points_after: after.len(),
        removed: before.len() - after.len(),
        removal_rate: (before.len() - after.len()) as f64 / before.len().max(1) as f64,
        seconds,
        cost: cost::cost(before, after, reference.as_ref(), tau),
    };
    let mut rows = vec![row(format!("gaussian barycentres, {}", params.overlap.label()), &fused.positions, seconds)];
    let other = match params.overlap {
        Overlap::Voxels => Overlap::Boxes,
        Overlap::Boxes => Overlap::Voxels,
    };
    let started = Instant::now();
    let theirs = eliminate(merged, other, r, progress)?;
    let other_fused = theirs.fused(merged);
    rows.push(row(
        format!("gaussian barycentres, {}", other.label()),
        &other_fused.positions,
        started.elapsed().as_secs_f64(),
    ));
    progress.fraction(0.55);
    let target = fused.len();
    // A baseline's row: the points it keeps and the seconds its (tuned) selection took.
    let baseline = |method: &str, select: &dyn Fn() -> Vec<usize>| {
        let started = Instant::now();
        let kept = select();
        let seconds = started.elapsed().as_secs_f64();
        let points: Vec<Point3> = kept.iter().map(|&i| before[i]).collect();
        row(method.into(), &points, seconds)
    };
    let (_, edge) = baselines::uniform(before, target, r);
    rows.push(baseline("uniform sampling", &|| baselines::first_per_voxel(before, edge)));
    progress.fraction(0.75);
    if progress.cancelled() {
        return None;
    }
    rows.push(baseline("curvature sampling", &|| baselines::curvature(before, target)));
    progress.fraction(1.0);
    Some(rows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::NoProgress;

    /// A plane `z = height` over `[x0, x0 + 1] × [0, 1]`, every 5 mm.
    fn plane(x0: f64, height: f64) -> Vec<Point3> {
        (0..200 * 200).map(|i| [x0 + (i % 200) as f64 * 0.005, (i / 200) as f64 * 0.005, height]).collect()
    }

    fn run_with(clouds: Vec<PointCloud>, params: Params) -> (Deduped, StageReport) {
        let mut report = StageReport::new(NAME);
        let origins = vec![[0.5, 0.5, 1.0]; clouds.len()];
        let out = run(clouds, &origins, &GroundTruth::default(), &params.resolved(0.01), &NoProgress, &mut report)
            .expect("runs");
        (out, report)
    }

    #[test]
    fn the_box_test_calls_a_whole_room_overlap_where_shared_voxels_find_none() {
        // Station A: a floor with a 1 m post in one corner, so its box spans z 0–1. Station B: a
        // shelf at z = 0.5, inside A's box but on no surface A saw.
        let mut a = plane(0.0, 0.0);
        a.extend((0..200).map(|i| [0.0, 0.0, i as f64 * 0.005]));
        let (a, b) = (PointCloud::from_positions(a), PointCloud::from_positions(plane(0.0037, 0.5)));
        let params = Params { compare: false, precision_weighting: false, ..Params::default() };
        let (_, voxels) = run_with(vec![a.clone(), b.clone()], params.clone());
        let (_, boxes) = run_with(vec![a, b], Params { overlap: Overlap::Boxes, ..params });
        let figure = |r: &StageReport, key: &str| r.extra[key].as_u64().expect(key);
        assert!(figure(&voxels, "overlap_points") < 100, "{:?}", voxels.extra);
        assert!(figure(&boxes, "overlap_points") >= 39_000, "{:?}", boxes.extra);
        // On B's own points, the box test then merges neighbours of one station as if redundant.
        assert!(boxes.points_out + 1_000 < voxels.points_out, "{} vs {}", boxes.points_out, voxels.points_out);
    }

    #[test]
    fn exact_duplicates_go_first_and_large_inputs_skip_the_comparison() {
        let a = PointCloud::from_positions(plane(0.0, 0.0));
        let (out, report) = run_with(vec![a.clone(), a], Params { compare_max_points: 1_000, ..Params::default() });
        assert_eq!(report.extra["exact_duplicates"], 40_000);
        // The copy's voxels are shared, so the 5 mm points left merge four to a 1 cm voxel.
        assert_eq!(out.fused.len(), 10_000);
        assert!(report.extra["comparison_skipped"].as_str().expect("said").contains("compare_max_points"));
        assert!(!report.extra.contains_key("comparison"));
    }
}
