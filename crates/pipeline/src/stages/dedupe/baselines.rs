//! The two baselines of Li et al. Table 1, tuned to remove as many points as the Gaussian
//! barycentres did, so the table compares what each method costs at the same removal rate
//! (`shared/design/papers.md` A2):
//! - uniform sampling: one point per voxel (the voxel's first point), the edge found by bisection;
//! - curvature sampling: each point kept with probability `min(1, c · (FLOOR + σ / mean σ))`, σ its
//!   surface variation over `NEIGHBOURS` neighbours, `c` found by bisection; the draw is a fixed hash
//!   of the point's index, so the result is repeatable.

use foldhash::{HashSet, HashSetExt};
use scanforge_geom::{Point3, surface_variation, unit_hash};

const BISECTION_STEPS: usize = 40;
pub const NEIGHBOURS: usize = 16;
/// Keeps flat regions from emptying entirely: their keep probability is `c · FLOOR`.
const FLOOR: f64 = 0.1;

/// The voxel edge at which one-point-per-voxel sampling (`first_per_voxel`) keeps closest to
/// `target` points. `hint` is a voxel edge to start the search from.
pub fn uniform_edge(points: &[Point3], target: usize, hint: f64) -> f64 {
    let occupied = |edge: f64| first_per_voxel(points, edge).len();
    // Larger voxels keep fewer points: bracket the target, then bisect the edge in log space.
    let (mut small, mut large) = (hint / 64.0, hint * 64.0);
    for _ in 0..BISECTION_STEPS {
        let middle = (small * large).sqrt();
        if occupied(middle) > target {
            small = middle;
        } else {
            large = middle;
        }
        if large / small < 1.0 + 1e-6 {
            break;
        }
    }
    [small, large].into_iter().min_by_key(|e| occupied(*e).abs_diff(target)).unwrap_or(hint)
}

/// The first point of each voxel of edge `edge`.
pub fn first_per_voxel(points: &[Point3], edge: f64) -> Vec<usize> {
    let Some(origin) = scanforge_geom::Aabb::of_points(points).map(|b| b.min) else {
        return Vec::new();
    };
    let mut seen = HashSet::with_capacity(points.len());
    (0..points.len())
        .filter(|&i| {
            seen.insert(std::array::from_fn::<i64, 3, _>(|a| ((points[i][a] - origin[a]) / edge).floor() as i64))
        })
        .collect()
}

/// The indices kept by curvature sampling tuned to keep about `target` points.
pub fn curvature(points: &[Point3], target: usize) -> Vec<usize> {
    let variation = surface_variation(points, NEIGHBOURS);
    let mean = (variation.iter().sum::<f64>() / variation.len().max(1) as f64).max(f64::MIN_POSITIVE);
    let keep = |c: f64, s: f64| (c * (FLOOR + s / mean)).min(1.0);
    let expected = |c: f64| variation.iter().map(|s| keep(c, *s)).sum::<f64>();
    let (mut low, mut high) = (0.0, 1.0 / FLOOR);
    for _ in 0..BISECTION_STEPS {
        let middle = 0.5 * (low + high);
        if expected(middle) < target as f64 {
            low = middle;
        } else {
            high = middle;
        }
    }
    let c = 0.5 * (low + high);
    (0..points.len()).filter(|&i| unit_hash(i as u64) < keep(c, variation[i])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(n: usize, spacing: f64) -> Vec<Point3> {
        (0..n * n).map(|i| [(i % n) as f64 * spacing, (i / n) as f64 * spacing, 0.0]).collect()
    }

    #[test]
    fn uniform_sampling_lands_near_the_target() {
        let points = grid(100, 0.001);
        let edge = uniform_edge(&points, 2_500, 0.001);
        let kept = first_per_voxel(&points, edge);
        // 2 mm voxels on a 1 mm grid keep one point in four: 2 500.
        assert!(kept.len().abs_diff(2_500) <= 60, "{} kept at {edge}", kept.len());
    }

    #[test]
    fn curvature_sampling_keeps_more_where_the_surface_bends() {
        // A plane with a ridge along x = 0.05: the ridge keeps a larger share than the flat.
        let points: Vec<Point3> =
            grid(100, 0.001).into_iter().map(|[x, y, _]| [x, y, (0.004 - (x - 0.05).abs()).max(0.0)]).collect();
        let kept = curvature(&points, 6_000);
        assert!(kept.len().abs_diff(6_000) < 300, "{}", kept.len());
        let share = |near: bool| {
            let all = points.iter().filter(|p| ((p[0] - 0.05).abs() < 0.006) == near).count();
            let hit = kept.iter().filter(|&&i| ((points[i][0] - 0.05).abs() < 0.006) == near).count();
            hit as f64 / all as f64
        };
        assert!(share(true) > share(false) * 1.3, "ridge {} flat {}", share(true), share(false));
    }
}
