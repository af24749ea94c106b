//! Felzenszwalb and Huttenlocher's graph-based image segmentation (IJCV 2004), which Wang et al.
//! §3.5 use to find the image regions the ray-plane method fits a plane to. Written by hand: the
//! only crate (`graph-based-image-segmentation`) binds system OpenCV (`shared/design/crates.md`).
//!
//! The picture is smoothed by a Gaussian (σ); every pixel is joined to its 8 neighbours by an edge
//! weighted by their RGB distance; edges are taken in increasing weight and join two components
//! when the weight is at most both components' internal difference plus `scale / size`; components
//! under `min_size` pixels are then merged into a neighbour.

use rayon::prelude::*;
use scanforge_geom::RgbImage;

/// Segmentation options (the original paper's `σ`, `k` and `min`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SegmentParams {
    pub sigma: f64,
    pub scale: f64,
    pub min_size: usize,
}

impl Default for SegmentParams {
    fn default() -> Self {
        SegmentParams { sigma: 0.8, scale: 500.0, min_size: 100 }
    }
}

/// A segment id per pixel (row-major), ids `0..count`.
#[derive(Debug, Clone)]
pub struct Segments {
    pub labels: Vec<u32>,
    pub count: usize,
}

pub fn segment(image: &RgbImage, params: SegmentParams) -> Segments {
    let (w, h) = (image.width as usize, image.height as usize);
    let smooth = gaussian_blur(image, params.sigma);
    let colour = |i: usize| smooth[i];
    let diff = |a: usize, b: usize| {
        let (p, q) = (colour(a), colour(b));
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let mut edges: Vec<(f32, u32, u32)> = Vec::with_capacity(4 * w * h);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            let mut link = |j: usize| edges.push((diff(i, j), i as u32, j as u32));
            if x + 1 < w {
                link(i + 1);
            }
            if y + 1 < h {
                link(i + w);
                if x + 1 < w {
                    link(i + w + 1);
                }
                if x > 0 {
                    link(i + w - 1);
                }
            }
        }
    }
    let edges = sorted_by_weight(edges);
    let mut sets = DisjointSets::new(w * h);
    let mut threshold: Vec<f32> = vec![params.scale as f32; w * h];
    for &(weight, a, b) in &edges {
        let (ra, rb) = (sets.find(a as usize), sets.find(b as usize));
        if ra != rb && weight <= threshold[ra] && weight <= threshold[rb] {
            let root = sets.union(ra, rb);
            threshold[root] = weight + params.scale as f32 / sets.size[root] as f32;
        }
    }
    for &(_, a, b) in &edges {
        let (ra, rb) = (sets.find(a as usize), sets.find(b as usize));
        if ra != rb && (sets.size[ra] < params.min_size || sets.size[rb] < params.min_size) {
            sets.union(ra, rb);
        }
    }
    let mut id = vec![u32::MAX; w * h];
    let mut count = 0u32;
    let labels = (0..w * h)
        .map(|i| {
            let root = sets.find(i);
            if id[root] == u32::MAX {
                id[root] = count;
                count += 1;
            }
            id[root]
        })
        .collect();
    Segments { labels, count: count as usize }
}

/// The edges in increasing weight, by a counting sort on weights quantised to 1/4096 of a grey
/// level (the weights are RGB distances, 0–442): linear time, where a comparison sort of the ~4
/// edges per pixel was a third of the segmentation's time. It is stable, so equal weights keep
/// pixel order; on the KITTI photo it gives the same segments as the comparison sort (at 1/64 it
/// did not, and the ray-plane score moved by 20 %).
fn sorted_by_weight(edges: Vec<(f32, u32, u32)>) -> Vec<(f32, u32, u32)> {
    const STEPS: f32 = 4096.0;
    let key = |w: f32| (w.max(0.0) * STEPS) as usize;
    let buckets = edges.iter().map(|e| key(e.0)).max().map_or(1, |m| m + 1);
    let mut start = vec![0usize; buckets + 1];
    for e in &edges {
        start[key(e.0) + 1] += 1;
    }
    for k in 0..buckets {
        start[k + 1] += start[k];
    }
    let mut out = vec![(0.0f32, 0u32, 0u32); edges.len()];
    for e in edges {
        let k = key(e.0);
        out[start[k]] = e;
        start[k] += 1;
    }
    out
}

/// A separable Gaussian blur in f32 (radius 4σ, edges clamped).
fn gaussian_blur(image: &RgbImage, sigma: f64) -> Vec<[f32; 3]> {
    let (w, h) = (image.width as usize, image.height as usize);
    let src: Vec<[f32; 3]> = image.pixels.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect();
    if sigma <= 0.0 {
        return src;
    }
    let radius = (4.0 * sigma).ceil() as isize;
    let kernel: Vec<f32> = (-radius..=radius).map(|d| (-(d * d) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
    let total: f32 = kernel.iter().sum();
    let pass = |src: &[[f32; 3]], horizontal: bool| -> Vec<[f32; 3]> {
        let mut out = vec![[0.0f32; 3]; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for x in 0..w {
                let mut acc = [0.0f32; 3];
                for (k, weight) in kernel.iter().enumerate() {
                    let d = k as isize - radius;
                    let (sx, sy) = if horizontal {
                        ((x as isize + d).clamp(0, w as isize - 1) as usize, y)
                    } else {
                        (x, (y as isize + d).clamp(0, h as isize - 1) as usize)
                    };
                    let p = src[sy * w + sx];
                    for c in 0..3 {
                        acc[c] += weight * p[c];
                    }
                }
                row[x] = acc.map(|v| v / total);
            }
        });
        out
    };
    pass(&pass(&src, true), false)
}

/// Union-find with union by size and path halving.
struct DisjointSets {
    parent: Vec<usize>,
    size: Vec<usize>,
}

impl DisjointSets {
    fn new(n: usize) -> Self {
        DisjointSets { parent: (0..n).collect(), size: vec![1; n] }
    }

    fn find(&mut self, mut i: usize) -> usize {
        while self.parent[i] != i {
            self.parent[i] = self.parent[self.parent[i]];
            i = self.parent[i];
        }
        i
    }

    /// Joins two roots; returns the new root.
    fn union(&mut self, a: usize, b: usize) -> usize {
        let (big, small) = if self.size[a] >= self.size[b] { (a, b) } else { (b, a) };
        self.parent[small] = big;
        self.size[big] += self.size[small];
        big
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn two_flat_regions_with_noise_become_two_segments() {
        // Left half red, right half blue, each with ±10 of deterministic noise.
        let (w, h) = (120u32, 80u32);
        let pixels = (0..w * h)
            .map(|i| {
                let noise = (scanforge_geom::unit_hash(i as u64) * 20.0) as u8;
                if i % w < w / 2 { [200 + noise / 2, 30 + noise, 30] } else { [30, 40 + noise, 190 + noise / 2] }
            })
            .collect();
        let seg = segment(&RgbImage { width: w, height: h, pixels }, SegmentParams::default());
        assert_eq!(seg.count, 2, "segments");
        assert_ne!(seg.labels[0], seg.labels[(w - 1) as usize]);
        assert!(
            seg.labels
                .iter()
                .enumerate()
                .all(|(i, &l)| l == seg.labels[if (i as u32 % w) < w / 2 { 0 } else { (w - 1) as usize }])
        );
    }
}
