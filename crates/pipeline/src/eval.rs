//! Accuracy against the archive's ground truth: how far the result lies from the reference
//! surface (or reference points), and how far the input poses are from the true ones.

use scanforge_geom::{
    DistanceSummary, GroundTruth, Histogram, Point3, Station, distances_to_mesh, distances_to_points, fraction_within,
};
use serde::Serialize;

/// Accuracy of a point set against the reference; distances in metres.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Accuracy {
    /// `mesh` (point-to-surface distances) or `points` (point-to-nearest-point).
    pub reference: &'static str,
    pub median_distance_m: f64,
    pub p95_distance_m: f64,
    pub mean_distance_m: f64,
    pub max_distance_m: f64,
    /// Share of points within 1 mm, 5 mm and 1 cm of the reference.
    pub within_1mm: f64,
    pub within_5mm: f64,
    pub within_10mm: f64,
    /// The distances to the reference, binned for the page's plot (40 bins).
    pub histogram: Histogram,
    /// Per station with a reference pose: how far its given pose is from it.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub poses: Vec<PoseError>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct PoseError {
    pub station: String,
    pub rotation_deg: f64,
    pub translation_m: f64,
}

const HISTOGRAM_BINS: usize = 40;

/// `None` when there is nothing to compare against.
pub fn accuracy(points: &[Point3], stations: &[Station], truth: &GroundTruth) -> Option<Accuracy> {
    let (reference, distances) = if let Some(mesh) = truth.mesh.as_ref().filter(|m| !m.vertices.is_empty()) {
        (
            "mesh",
            if mesh.faces.is_empty() {
                distances_to_points(points, &mesh.vertices)
            } else {
                distances_to_mesh(points, mesh)
            },
        )
    } else if let Some(reference) = truth.points.as_ref().filter(|p| !p.is_empty()) {
        ("points", distances_to_points(points, reference))
    } else {
        return None;
    };
    let summary = DistanceSummary::of(&distances)?;
    let poses = stations
        .iter()
        .filter_map(|s| {
            let truth = truth.poses.get(&s.id)?;
            Some(PoseError {
                station: s.id.clone(),
                rotation_deg: s.pose.rotation_error_deg(truth),
                translation_m: s.pose.translation_error(truth),
            })
        })
        .collect();
    Some(Accuracy {
        reference,
        median_distance_m: summary.median_m,
        p95_distance_m: summary.p95_m,
        mean_distance_m: summary.mean_m,
        max_distance_m: summary.max_m,
        within_1mm: fraction_within(&distances, 1e-3),
        within_5mm: fraction_within(&distances, 5e-3),
        within_10mm: fraction_within(&distances, 1e-2),
        histogram: Histogram::of(&distances, HISTOGRAM_BINS)?,
        poses,
    })
}
