//! Nearest-neighbour distances from a set of points to reference points or a reference surface:
//! the accuracy half of every ground-truth comparison.

use crate::{Mesh, Point3};
use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;
use serde::Serialize;

/// Reference points indexed once (kiddo k-d tree) for nearest-point distances from any number of
/// query sets. An empty reference gives infinite distances.
pub struct NearestPoints {
    tree: Option<ImmutableKdTree<f64, 3>>,
}

impl NearestPoints {
    pub fn new(reference: &[Point3]) -> Self {
        let tree = if reference.is_empty() { None } else { ImmutableKdTree::new_from_slice(reference).ok() };
        NearestPoints { tree }
    }

    /// Distance from each query point to its nearest reference point (rayon).
    pub fn distances(&self, query: &[Point3]) -> Vec<f64> {
        let Some(tree) = &self.tree else {
            return vec![f64::INFINITY; query.len()];
        };
        query
            .par_iter()
            .map(|p| tree.query(p).nearest_one::<SquaredEuclidean<f64>>().execute().distance.sqrt())
            .collect()
    }
}

/// A mesh's surface indexed once (parry's BVH) for point-to-surface distances. A mesh without
/// faces falls back to its vertices.
pub enum NearestSurface {
    Triangles(Box<parry3d_f64::shape::TriMesh>),
    Vertices(NearestPoints),
}

impl NearestSurface {
    pub fn new(mesh: &Mesh) -> Self {
        use parry3d_f64::math::Point;
        let vertices = mesh.vertices.iter().map(|v| Point::new(v[0], v[1], v[2])).collect();
        match parry3d_f64::shape::TriMesh::new(vertices, mesh.faces.clone()) {
            Ok(trimesh) => NearestSurface::Triangles(Box::new(trimesh)),
            Err(_) => NearestSurface::Vertices(NearestPoints::new(&mesh.vertices)),
        }
    }

    /// Distance from each query point to the nearest point of the surface (rayon).
    pub fn distances(&self, query: &[Point3]) -> Vec<f64> {
        use parry3d_f64::math::Point;
        use parry3d_f64::query::PointQuery;
        match self {
            NearestSurface::Triangles(trimesh) => query
                .par_iter()
                .map(|p| trimesh.distance_to_local_point(&Point::new(p[0], p[1], p[2]), false))
                .collect(),
            NearestSurface::Vertices(points) => points.distances(query),
        }
    }
}

/// Distance from each query point to its nearest reference point (see `NearestPoints` to index
/// a reference once for several queries).
pub fn distances_to_points(query: &[Point3], reference: &[Point3]) -> Vec<f64> {
    NearestPoints::new(reference).distances(query)
}

/// Distance from each query point to the nearest point of the mesh's surface (see
/// `NearestSurface` to index a mesh once for several queries).
pub fn distances_to_mesh(query: &[Point3], mesh: &Mesh) -> Vec<f64> {
    NearestSurface::new(mesh).distances(query)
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

/// Distances counted in equal bins from 0 to a round upper bound (1, 2 or 5 × 10^k, the first at or
/// above the 99th percentile, so one far outlier does not squash the plot); what lies beyond is
/// counted in `above`. The page plots it; accuracy against a reference and the upsampling's
/// nearest-neighbour confidence (Wang et al. §4) both use it.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Histogram {
    pub bin_m: f64,
    pub counts: Vec<u64>,
    pub above: u64,
}

impl Histogram {
    /// `None` for an empty set or one with no finite distance.
    pub fn of(distances: &[f64], bins: usize) -> Option<Self> {
        let mut finite: Vec<f64> = distances.iter().copied().filter(|d| d.is_finite() && *d >= 0.0).collect();
        if finite.is_empty() || bins == 0 {
            return None;
        }
        let at = ((finite.len() - 1) as f64 * 0.99).round() as usize;
        let (_, p99, _) = finite.select_nth_unstable_by(at, f64::total_cmp);
        let upper = round_up(*p99);
        let bin_m = upper / bins as f64;
        let mut counts = vec![0u64; bins];
        let mut above = 0u64;
        for d in &finite {
            match ((d / bin_m) as usize, *d > upper) {
                (_, true) => above += 1,
                (i, false) => counts[i.min(bins - 1)] += 1,
            }
        }
        Some(Histogram { bin_m, counts, above })
    }
}

/// The smallest of 1, 2 or 5 × 10^k at or above `x` (1 µm for zero).
fn round_up(x: f64) -> f64 {
    if x <= 1e-6 {
        return 1e-6;
    }
    let decade = 10f64.powf(x.log10().floor());
    [1.0, 2.0, 5.0, 10.0].iter().map(|m| m * decade).find(|v| *v >= x * (1.0 - 1e-12)).unwrap_or(10.0 * decade)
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

    #[test]
    fn a_histogram_counts_every_finite_distance_once_up_to_a_round_bound() {
        // 0, 0.1, …, 9.9 mm and one far outlier: the bound is the 99th percentile rounded up, 1 cm.
        let mut d: Vec<f64> = (0..100).map(|i| i as f64 * 1e-4).collect();
        d.extend([5.0, f64::NAN, f64::INFINITY]);
        let h = Histogram::of(&d, 20).expect("non-empty");
        assert!((h.bin_m - 5e-4).abs() < 1e-15, "{}", h.bin_m);
        assert_eq!(h.counts.iter().sum::<u64>() + h.above, 101);
        assert_eq!(h.above, 1);
        assert!(h.counts.iter().all(|c| *c == 5), "{:?}", h.counts);
        assert_eq!(round_up(0.0031), 0.005);
        assert_eq!(round_up(0.02), 0.02);
        assert!(Histogram::of(&[f64::NAN], 10).is_none());
    }
}
