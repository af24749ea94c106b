//! Wang et al.'s ray-plane method (§3.5, papers.md B5): the visible points grouped by the image
//! segment they project into (`segment.rs`), a plane fitted to each group by RANSAC and refined by
//! least squares over its inliers, and every pixel of the segment given the point where its ray
//! meets that plane. Segments with too few points per pixel ("to inhibit interpolation for small
//! data samples") are skipped, as are pixels outside the LiDAR's footprint (per image column,
//! between its highest and lowest projected point) or outside the pixel box of the segment's own
//! points, and intersections outside the range of those points (a plane seen edge-on).

use super::interpolate::{Sample, View};
use super::segment::Segments;
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;
use scanforge_geom::vector::{cross, dot, sub};
use scanforge_geom::{Point3, unit_hash};

/// Plane-fitting options.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlaneParams {
    /// RANSAC inlier distance as a share of the segment's median range (1 cm at 1 m).
    pub tolerance_rel: f64,
    pub min_points: usize,
    pub min_inlier_share: f64,
    /// A segment needs at least this share of the image's mean point density (points per pixel).
    pub min_density_ratio: f64,
    pub iterations: usize,
}

impl Default for PlaneParams {
    fn default() -> Self {
        PlaneParams {
            tolerance_rel: 0.01,
            min_points: 8,
            min_inlier_share: 0.6,
            min_density_ratio: 0.25,
            iterations: 200,
        }
    }
}

/// How far beyond its points' nearest and farthest range a segment's plane may be used.
const RANGE_MARGIN: (f64, f64) = (0.8, 1.25);

/// A fitted plane `n · p = d` (unit `n`) and the range of its points' distances from the camera.
#[derive(Debug, Clone, Copy)]
struct Plane {
    normal: Point3,
    d: f64,
    min_range: f64,
    max_range: f64,
    /// The pixel box of the segment's points: pixels outside it would be extrapolation.
    bbox: [f64; 4],
}

/// What the method did, for the report.
#[derive(Debug, Clone, Default)]
pub struct RayPlaneReport {
    pub segments: usize,
    pub segments_with_points: usize,
    pub planes: usize,
}

pub fn interpolate(
    segments: &Segments,
    pixels: &[[f64; 2]],
    points: &[Point3],
    view: View<'_>,
    params: PlaneParams,
) -> (Vec<Sample>, RayPlaneReport) {
    let (w, h) = (view.width as usize, view.height as usize);
    let label_at = |px: &[f64; 2]| segments.labels[(px[1] as usize).min(h - 1) * w + (px[0] as usize).min(w - 1)];
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); segments.count];
    let mut footprint = vec![(usize::MAX, 0usize); w];
    for (i, px) in pixels.iter().enumerate() {
        members[label_at(px) as usize].push(i as u32);
        let (col, row) = ((px[0] as usize).min(w - 1), (px[1] as usize).min(h - 1));
        footprint[col] = (footprint[col].0.min(row), footprint[col].1.max(row));
    }
    let mut area = vec![0usize; segments.count];
    for &l in &segments.labels {
        area[l as usize] += 1;
    }
    let with_points: Vec<usize> = (0..segments.count).filter(|&s| !members[s].is_empty()).collect();
    let covered: usize = with_points.iter().map(|&s| area[s]).sum();
    let mean_density = pixels.len() as f64 / covered.max(1) as f64;
    let planes: Vec<Option<Plane>> = (0..segments.count)
        .into_par_iter()
        .map(|s| {
            let idx = &members[s];
            let dense_enough = idx.len() as f64 / area[s].max(1) as f64 >= params.min_density_ratio * mean_density;
            if idx.len() < params.min_points || !dense_enough {
                return None;
            }
            let pts: Vec<Point3> = idx.iter().map(|&i| points[i as usize]).collect();
            let (plane, inliers) = fit_plane(&pts, params, s as u64)?;
            let bbox =
                inliers.iter().fold([f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY], |b, &k| {
                    let p = pixels[idx[k] as usize];
                    [b[0].min(p[0]), b[1].min(p[1]), b[2].max(p[0]), b[3].max(p[1])]
                });
            Some(Plane { bbox, ..plane })
        })
        .collect();
    let report = RayPlaneReport {
        segments: segments.count,
        segments_with_points: with_points.len(),
        planes: planes.iter().filter(|p| p.is_some()).count(),
    };
    let step = view.step.max(1) as usize;
    let samples = (0..h)
        .into_par_iter()
        .step_by(step)
        .flat_map_iter(|row| {
            let planes = &planes;
            let footprint = &footprint;
            (0..w).step_by(step).filter_map(move |col| {
                let (top, bottom) = footprint[col];
                if row < top || row > bottom {
                    return None;
                }
                let plane = planes[segments.labels[row * w + col] as usize]?;
                let (x, y) = (col as f64 + 0.5, row as f64 + 0.5);
                if x < plane.bbox[0] || x > plane.bbox[2] || y < plane.bbox[1] || y > plane.bbox[3] {
                    return None;
                }
                let ray = view.camera.ray([col as f64 + 0.5, row as f64 + 0.5], view.width, view.height)?;
                let denominator = dot(plane.normal, ray);
                if denominator.abs() < 1e-6 {
                    return None;
                }
                let t = plane.d / denominator;
                (t >= RANGE_MARGIN.0 * plane.min_range && t <= RANGE_MARGIN.1 * plane.max_range)
                    .then(|| Sample { pixel: [col as u32, row as u32], point: [ray[0] * t, ray[1] * t, ray[2] * t] })
            })
        })
        .collect();
    (samples, report)
}

/// RANSAC over seeded triples, then the least-squares plane of the best consensus set (the
/// smallest eigenvector of its scatter); the plane and the indices of its inliers.
fn fit_plane(points: &[Point3], params: PlaneParams, seed: u64) -> Option<(Plane, Vec<usize>)> {
    let ranges: Vec<f64> = points.iter().map(|p| dot(*p, *p).sqrt()).collect();
    let mut sorted = ranges.clone();
    sorted.sort_by(f64::total_cmp);
    let tolerance = params.tolerance_rel * sorted[sorted.len() / 2];
    let n = points.len();
    let pick = |k: u64| ((unit_hash(seed.wrapping_mul(0x9e37_79b9).wrapping_add(k)) * n as f64) as usize).min(n - 1);
    let mut best: Option<(usize, Point3, f64)> = None;
    for it in 0..params.iterations as u64 {
        let (a, b, c) = (pick(3 * it), pick(3 * it + 1), pick(3 * it + 2));
        if a == b || b == c || a == c {
            continue;
        }
        let normal = cross(sub(points[b], points[a]), sub(points[c], points[a]));
        let len = dot(normal, normal).sqrt();
        if len < 1e-12 {
            continue;
        }
        let normal = [normal[0] / len, normal[1] / len, normal[2] / len];
        let d = dot(normal, points[a]);
        let inliers = points.iter().filter(|p| (dot(normal, **p) - d).abs() <= tolerance).count();
        if best.is_none_or(|(count, ..)| inliers > count) {
            best = Some((inliers, normal, d));
        }
    }
    let (count, normal, d) = best?;
    if (count as f64) < params.min_inlier_share * n as f64 || count < 3 {
        return None;
    }
    let inliers: Vec<usize> = (0..n).filter(|&i| (dot(normal, points[i]) - d).abs() <= tolerance).collect();
    let m = inliers.len() as f64;
    let centroid: Vector3<f64> = inliers.iter().map(|&i| Vector3::from(points[i])).sum::<Vector3<f64>>() / m;
    let scatter: Matrix3<f64> = inliers
        .iter()
        .map(|&i| {
            let q = Vector3::from(points[i]) - centroid;
            q * q.transpose()
        })
        .sum();
    let eigen = SymmetricEigen::new(scatter);
    let smallest = eigen.eigenvalues.imin();
    let normal = eigen.eigenvectors.column(smallest).normalize();
    let (min_range, max_range) =
        inliers.iter().fold((f64::INFINITY, 0.0f64), |(lo, hi), &i| (lo.min(ranges[i]), hi.max(ranges[i])));
    let plane = Plane {
        normal: [normal.x, normal.y, normal.z],
        d: normal.dot(&centroid),
        min_range,
        max_range,
        bbox: [0.0; 4],
    };
    Some((plane, inliers))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ransac_finds_the_plane_despite_a_third_of_outliers() {
        // z = 5 + 0.2 x, 200 points, every third one lifted by 0.5–1.5 m.
        let points: Vec<Point3> = (0..200)
            .map(|i| {
                let (x, y) = (unit_hash(i) * 4.0 - 2.0, unit_hash(i + 1000) * 4.0 - 2.0);
                let lift = if i % 3 == 0 { 0.5 + unit_hash(i + 2000) } else { 0.0 };
                [x, y, 5.0 + 0.2 * x + lift]
            })
            .collect();
        let params = PlaneParams { min_inlier_share: 0.5, ..Default::default() };
        let (plane, inliers) = fit_plane(&points, params, 7).expect("a plane");
        assert!(inliers.iter().all(|i| i % 3 != 0) && inliers.len() > 120, "{} inliers", inliers.len());
        // The true plane: (−0.2, 0, 1)/‖·‖ · p = 5/‖·‖.
        let norm = (0.04f64 + 1.0).sqrt();
        let sign = plane.normal[2].signum();
        assert!((sign * plane.normal[0] + 0.2 / norm).abs() < 1e-3, "{:?}", plane.normal);
        assert!((sign * plane.d - 5.0 / norm).abs() < 1e-3, "{}", plane.d);
    }
}
