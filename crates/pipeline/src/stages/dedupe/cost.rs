//! What a removal costs (`shared/design/papers.md` A2: removal rate alone rewards deleting
//! everything): the Chamfer and Hausdorff distances between the cloud before and after, and where
//! the archive has a reference, the accuracy of what is left and the completeness of the surface
//! it still covers.

use scanforge_geom::{GroundTruth, Point3, distances_to_mesh, distances_to_points, fraction_within};
use serde::Serialize;

/// Reference-surface samples for completeness (area-uniform on a mesh).
const COMPLETENESS_SAMPLES: usize = 200_000;

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Cost {
    /// `mean d(after → before) + mean d(before → after)`, metres.
    pub chamfer_m: f64,
    /// `max(max d(after → before), max d(before → after))`, metres.
    pub hausdorff_m: f64,
    /// Median distance from the kept points to the reference.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub accuracy_median_m: Option<f64>,
    /// Share of the reference within `completeness_tau_m` of a kept point.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub completeness: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub completeness_tau_m: Option<f64>,
}

/// The reference a survey's ground truth offers, sampled once for every method compared.
pub struct Reference<'t> {
    truth: &'t GroundTruth,
    samples: Vec<Point3>,
}

impl<'t> Reference<'t> {
    pub fn new(truth: &'t GroundTruth) -> Option<Self> {
        let samples = match (&truth.mesh, &truth.points) {
            (Some(mesh), _) if !mesh.faces.is_empty() => mesh.surface_samples(COMPLETENESS_SAMPLES, 57),
            (_, Some(points)) if !points.is_empty() => points.clone(),
            (Some(mesh), _) if !mesh.vertices.is_empty() => mesh.vertices.clone(),
            _ => return None,
        };
        Some(Reference { truth, samples })
    }

    fn distances(&self, points: &[Point3]) -> Vec<f64> {
        match (&self.truth.mesh, &self.truth.points) {
            (Some(mesh), _) if !mesh.faces.is_empty() => distances_to_mesh(points, mesh),
            _ => distances_to_points(points, &self.samples),
        }
    }
}

pub fn cost(before: &[Point3], after: &[Point3], reference: Option<&Reference>, tau: f64) -> Cost {
    let forward = distances_to_points(after, before);
    let backward = distances_to_points(before, after);
    let mean = |d: &[f64]| if d.is_empty() { 0.0 } else { d.iter().sum::<f64>() / d.len() as f64 };
    let max = |d: &[f64]| d.iter().copied().fold(0.0, f64::max);
    let (accuracy_median_m, completeness) = match reference {
        Some(r) if !after.is_empty() => {
            let mut d = r.distances(after);
            let middle = d.len() / 2;
            let median = *d.select_nth_unstable_by(middle, f64::total_cmp).1;
            (Some(median), Some(fraction_within(&distances_to_points(&r.samples, after), tau)))
        }
        _ => (None, None),
    };
    Cost {
        chamfer_m: mean(&forward) + mean(&backward),
        hausdorff_m: max(&forward).max(max(&backward)),
        accuracy_median_m,
        completeness,
        completeness_tau_m: completeness.map(|_| tau),
    }
}
