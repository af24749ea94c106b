//! Local surface shape from each point's k nearest neighbours: the surface variation
//! `λ0 / (λ0 + λ1 + λ2)` of the neighbourhood's covariance (λ0 the smallest eigenvalue; Pauly et
//! al. 2002): 0 on a plane, up to 1/3 where the points spread evenly in every direction. The
//! curvature-sampling baseline of Li et al. Table 1 keeps points by it.

use crate::Point3;
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use nalgebra::{Matrix3, SymmetricEigen, Vector3};
use rayon::prelude::*;
use std::num::NonZeroUsize;

/// The surface variation at every point over its `k` nearest neighbours (itself included); 0 for a
/// cloud of fewer than 3 points.
pub fn surface_variation(points: &[Point3], k: usize) -> Vec<f64> {
    let k = k.clamp(3, points.len().max(3));
    let (Ok(tree), Some(k)) = (ImmutableKdTree::<f64, 3>::new_from_slice(points), NonZeroUsize::new(k)) else {
        return vec![0.0; points.len()];
    };
    if points.len() < 3 {
        return vec![0.0; points.len()];
    }
    points
        .par_iter()
        .map(|p| {
            let neighbours = tree.query(p).nearest_n::<SquaredEuclidean<f64>>(k).execute();
            let n = neighbours.len() as f64;
            let mean = neighbours.iter().fold(Vector3::zeros(), |s, q| s + Vector3::from(points[q.item as usize])) / n;
            let covariance = neighbours.iter().fold(Matrix3::zeros(), |c, q| {
                let d = Vector3::from(points[q.item as usize]) - mean;
                c + d * d.transpose()
            }) / n;
            let eigen = SymmetricEigen::new(covariance).eigenvalues;
            let total = eigen.sum();
            if total > 0.0 { eigen.min().max(0.0) / total } else { 0.0 }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_plane_has_none_and_a_crease_has_some() {
        // A 30 × 30 grid folded along x = 15: flat away from the fold, varied on it.
        let points: Vec<Point3> = (0..900)
            .map(|i| {
                let (x, y) = ((i % 30) as f64 * 0.01, (i / 30) as f64 * 0.01);
                [x, y, if x > 0.15 { x - 0.15 } else { 0.0 }]
            })
            .collect();
        let variation = surface_variation(&points, 16);
        assert!(variation[5 * 30 + 3] < 1e-12, "flat: {}", variation[5 * 30 + 3]);
        assert!(variation[5 * 30 + 15] > 1e-3, "on the fold: {}", variation[5 * 30 + 15]);
        assert!(variation.iter().all(|v| (0.0..=1.0 / 3.0 + 1e-12).contains(v)));
        assert_eq!(surface_variation(&points[..2], 16), vec![0.0, 0.0]);
    }
}
