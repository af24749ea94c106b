//! Nearest-neighbour distances from a set of points to reference points or a reference surface:
//! the accuracy half of every ground-truth comparison.

use crate::{Mesh, Point3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::Serialize;

/// Distance from each query point to its nearest reference point (kiddo k-d tree, rayon).
/// An empty reference gives infinite distances.
pub fn distances_to_points(query: &[Point3], reference: &[Point3]) -> Vec<f64> {
    if reference.is_empty() {
        return vec![f64::INFINITY; query.len()];
    }
    let Ok(tree) = ImmutableKdTree::<f64, 3>::new_from_slice(reference) else {
        return vec![f64::INFINITY; query.len()];
    };
    query.par_iter().map(|p| tree.query(p).nearest_one::<SquaredEuclidean<f64>>().execute().distance.sqrt()).collect()
}

/// Distance from each query point to the nearest point of the mesh's surface (parry's BVH).
/// A mesh without faces falls back to its vertices.
pub fn distances_to_mesh(query: &[Point3], mesh: &Mesh) -> Vec<f64> {
    use parry3d_f64::math::Point;
    use parry3d_f64::query::PointQuery;
    use parry3d_f64::shape::TriMesh;
    let vertices = mesh.vertices.iter().map(|v| Point::new(v[0], v[1], v[2])).collect();
    let Ok(trimesh) = TriMesh::new(vertices, mesh.faces.clone()) else {
        return distances_to_points(query, &mesh.vertices);
    };
    query.par_iter().map(|p| trimesh.distance_to_local_point(&Point::new(p[0], p[1], p[2]), false)).collect()
}

/// Order statistics of a set of distances, in metres.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DistanceSummary {
    pub count: usize,
    pub mean_m: f64,
    pub median_m: f64,
    pub p95_m: f64,
    pub max_m: f64,
}

impl DistanceSummary {
    /// `None` for an empty set.
    pub fn of(distances: &[f64]) -> Option<Self> {
        if distances.is_empty() {
            return None;
        }
        let mut sorted = distances.to_vec();
        sorted.sort_by(f64::total_cmp);
        let at = |q: f64| sorted[((sorted.len() - 1) as f64 * q).round() as usize];
        Some(DistanceSummary {
            count: sorted.len(),
            mean_m: sorted.iter().sum::<f64>() / sorted.len() as f64,
            median_m: at(0.5),
            p95_m: at(0.95),
            max_m: sorted[sorted.len() - 1],
        })
    }
}

/// The share of `distances` at or below `threshold`.
pub fn fraction_within(distances: &[f64], threshold: f64) -> f64 {
    if distances.is_empty() {
        return 0.0;
    }
    distances.iter().filter(|d| **d <= threshold).count() as f64 / distances.len() as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distance_to_a_plane_mesh_is_the_height_above_it() {
        let mesh = Mesh {
            vertices: vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0], [0.0, 1.0, 0.0]],
            faces: vec![[0, 1, 2], [0, 2, 3]],
            colors: None,
        };
        let d = distances_to_mesh(&[[0.5, 0.5, 0.25], [0.2, 0.7, -0.1]], &mesh);
        assert!((d[0] - 0.25).abs() < 1e-12 && (d[1] - 0.1).abs() < 1e-12, "{d:?}");
        // The vertices alone would say ~0.56 for the first point: the surface is what counts.
        assert!(distances_to_points(&[[0.5, 0.5, 0.25]], &mesh.vertices)[0] > 0.5);
    }

    #[test]
    fn summary_orders_and_picks_quantiles() {
        let d: Vec<f64> = (0..=100).rev().map(|i| i as f64).collect();
        let s = DistanceSummary::of(&d).expect("non-empty");
        assert_eq!((s.median_m, s.p95_m, s.max_m), (50.0, 95.0, 100.0));
        assert!((fraction_within(&d, 9.0) - 10.0 / 101.0).abs() < 1e-12);
        assert!(DistanceSummary::of(&[]).is_none());
    }
}
