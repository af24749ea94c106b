//! Which LiDAR points a camera sees (Wang et al. §3.3–3.4, `shared/design/papers.md` B4): depth
//! maps on the quadrilateralized spherical cube, their per-bin outlier removal, and the
//! two-resolution visibility test.

use scanforge_geom::vector::norm;
use scanforge_geom::{Point3, Qsc};

/// One depth per bin (infinite where no point falls): the nearest depth that more than
/// `proximal_share` of the bin's remaining points stay close to.
#[derive(Debug, Clone)]
pub struct DepthMap {
    pub depth: Vec<f64>,
    /// Each point's bin.
    pub bin_of_point: Vec<u32>,
}

impl DepthMap {
    /// §3.3 outlier removal: per bin, sort the depths ascending; take the minimum `d`; count the
    /// bin's points within `w_N · d` behind it; if they are more than `proximal_share` of the
    /// points not yet rejected, `d` is the bin's depth, otherwise drop it and try the next. (The
    /// share is taken among the points not yet rejected, so a bin of one point keeps it.)
    pub fn build(directions: &[Point3], depths: &[f64], qsc: Qsc, proximal_share: f64) -> DepthMap {
        let bin_of_point: Vec<u32> = directions.iter().map(|d| qsc.bin_of(d) as u32).collect();
        let mut order: Vec<u32> = (0..depths.len() as u32).collect();
        order.sort_unstable_by(|&a, &b| {
            let (a, b) = (a as usize, b as usize);
            bin_of_point[a].cmp(&bin_of_point[b]).then(depths[a].total_cmp(&depths[b]))
        });
        let mut depth = vec![f64::INFINITY; qsc.bins()];
        let width = qsc.bin_width();
        let mut start = 0;
        while start < order.len() {
            let bin = bin_of_point[order[start] as usize];
            let end = start + order[start..].iter().take_while(|&&i| bin_of_point[i as usize] == bin).count();
            let sorted: Vec<f64> = order[start..end].iter().map(|&i| depths[i as usize]).collect();
            depth[bin as usize] = robust_minimum(&sorted, width, proximal_share);
            start = end;
        }
        DepthMap { depth, bin_of_point }
    }

    /// The depth of point `i`'s bin.
    pub fn at_point(&self, i: usize) -> f64 {
        self.depth[self.bin_of_point[i] as usize]
    }
}

/// The outlier-robust minimum of depths sorted ascending (see `DepthMap::build`).
fn robust_minimum(sorted: &[f64], width: f64, proximal_share: f64) -> f64 {
    let mut window_end = 0;
    for (c, &d) in sorted.iter().enumerate() {
        window_end = window_end.max(c + 1);
        while window_end < sorted.len() && sorted[window_end] <= d + width * d {
            window_end += 1;
        }
        let share = (window_end - c) as f64 / (sorted.len() - c) as f64;
        if share > proximal_share {
            return d;
        }
    }
    sorted.last().copied().unwrap_or(f64::INFINITY)
}

/// §3.4 visibility from the camera centre (the origin of `points`). A point is visible when its
/// depth lies within `k · w_low · D_low` of its low-resolution bin's depth `D_low` (the coarse map
/// stands for the facade, so points seen through gaps, or returned from behind windows, fall
/// out), and no more than `k · w_high · D_high` behind its high-resolution bin's depth (so a
/// point hidden behind finer foreground falls out too).
pub fn visible(points: &[Point3], low: Qsc, high: Qsc, proximal_share: f64, k: f64) -> Vec<bool> {
    let depths: Vec<f64> = points.iter().map(|p| norm(*p)).collect();
    let coarse = DepthMap::build(points, &depths, low, proximal_share);
    let fine = DepthMap::build(points, &depths, high, proximal_share);
    let (w_low, w_high) = (low.bin_width(), high.bin_width());
    (0..points.len())
        .map(|i| {
            let (d, d_low, d_high) = (depths[i], coarse.at_point(i), fine.at_point(i));
            d > 0.0 && (d - d_low).abs() <= k * w_low * d_low && d - d_high <= k * w_high * d_high
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_lone_near_return_does_not_set_the_bins_depth() {
        // One stray return at 5 m in front of ten points of a wall at 10 m: the wall wins.
        let mut d = vec![5.0];
        d.extend((0..10).map(|i| 10.0 + 0.01 * i as f64));
        assert_eq!(robust_minimum(&d, 0.045, 0.6), 10.0);
        // A bin of one point keeps it; a tight cluster keeps its nearest.
        assert_eq!(robust_minimum(&[7.0], 0.045, 0.6), 7.0);
        assert_eq!(robust_minimum(&[7.0, 7.1, 7.2], 0.045, 0.6), 7.0);
    }

    #[test]
    fn points_seen_through_a_sparse_wall_are_not_visible() {
        // A wall at x = 10 sampled every 5 cm, with the interior at x = 14 showing through its gaps.
        let mut points = Vec::new();
        for i in 0..200 {
            for j in 0..200 {
                let (y, z) = (-5.0 + 0.05 * i as f64, -5.0 + 0.05 * j as f64);
                points.push(if (i + j) % 5 == 0 { [14.0, 1.4 * y, 1.4 * z] } else { [10.0, y, z] });
            }
        }
        let seen = visible(&points, Qsc::new(5).expect("level"), Qsc::new(8).expect("level"), 0.6, 1.0);
        let wall_seen = points.iter().zip(&seen).filter(|(p, v)| p[0] == 10.0 && **v).count();
        let behind_seen = points.iter().zip(&seen).filter(|(p, v)| p[0] == 14.0 && **v).count();
        let walls = points.iter().filter(|p| p[0] == 10.0).count();
        assert!(wall_seen as f64 > 0.99 * walls as f64, "{wall_seen} of {walls} wall points visible");
        assert!(behind_seen < 50, "{behind_seen} points behind the wall visible");
    }
}
