//! What a removal costs (`shared/design/papers.md` A2: removal rate alone rewards deleting
//! everything): the Chamfer and Hausdorff distances between the cloud before and after, and where
//! the archive has a reference, the accuracy of what is left and the completeness of the surface
//! it still covers.

use scanforge_geom::{GroundTruth, NearestPoints, NearestSurface, Point3, fraction_within};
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

/// The reference a survey's ground truth offers, sampled and indexed once for every method
/// compared.
pub struct Reference {
    /// What accuracy is measured against: the mesh's surface, else the reference points.
    surface: NearestSurface,
    /// Where completeness is measured: area-uniform samples of the mesh, else the reference points.
    samples: Vec<Point3>,
}

impl Reference {
    pub fn new(truth: &GroundTruth) -> Option<Self> {
        match (&truth.mesh, &truth.points) {
            (Some(mesh), _) if !mesh.faces.is_empty() => Some(Reference {
                surface: NearestSurface::new(mesh),
                samples: mesh.surface_samples(COMPLETENESS_SAMPLES, 57),
            }),
            (_, Some(points)) if !points.is_empty() => Some(Reference {
                surface: NearestSurface::Vertices(NearestPoints::new(points)),
                samples: points.clone(),
            }),
            (Some(mesh), _) if !mesh.vertices.is_empty() => Some(Reference {
                surface: NearestSurface::Vertices(NearestPoints::new(&mesh.vertices)),
                samples: mesh.vertices.clone(),
            }),
            _ => None,
        }
    }
}

/// The cost of going from `before` (indexed once in `before_index`) to `after`.
pub fn cost(
    before: &[Point3],
    before_index: &NearestPoints,
    after: &[Point3],
    reference: Option<&Reference>,
    tau: f64,
) -> Cost {
    let after_index = NearestPoints::new(after);
    let forward = before_index.distances(after);
    let backward = after_index.distances(before);
    let mean = |d: &[f64]| if d.is_empty() { 0.0 } else { d.iter().sum::<f64>() / d.len() as f64 };
    let max = |d: &[f64]| d.iter().copied().fold(0.0, f64::max);
    let (accuracy_median_m, completeness) = match reference {
        Some(r) if !after.is_empty() => {
            let mut d = r.surface.distances(after);
            let middle = d.len() / 2;
            let median = *d.select_nth_unstable_by(middle, f64::total_cmp).1;
            (Some(median), Some(fraction_within(&after_index.distances(&r.samples), tau)))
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
