//! The ray-triangle method's mesh (Wang et al. §3.5, `shared/design/papers.md` B5): the visible
//! points projected into the image, a 2-D Delaunay triangulation of the projections (spade,
//! bulk-loaded), and the triangles whose 3-D perimeter exceeds the mean 3-D perimeter dropped
//! (the hull's long sliver triangles and those spanning depth jumps). `max_perimeter_ratio`
//! scales that bound (the paper: 1).

use scanforge_geom::Point3;
use spade::{DelaunayTriangulation, HasPosition, Point2, Triangulation};

/// A projected point and the index of the 3-D point it came from.
#[derive(Debug, Clone, Copy)]
struct Projected {
    px: [f64; 2],
    index: u32,
}

impl HasPosition for Projected {
    type Scalar = f64;
    fn position(&self) -> Point2<f64> {
        Point2::new(self.px[0], self.px[1])
    }
}

/// Triangles over projected points: `corners` index both `pixels` and `points`.
#[derive(Debug, Clone, Default)]
pub struct ImageMesh {
    /// Continuous pixel coordinates of each vertex.
    pub pixels: Vec<[f64; 2]>,
    /// Camera-frame 3-D position of each vertex.
    pub points: Vec<Point3>,
    pub corners: Vec<[u32; 3]>,
    /// Triangles the Delaunay triangulation made, before the perimeter test.
    pub triangulated: usize,
    pub mean_perimeter_m: f64,
}

/// Delaunay over the projections, then the mean-perimeter filter: triangles longer than
/// `max_perimeter_ratio` × the mean 3-D perimeter are dropped.
pub fn image_mesh(pixels: Vec<[f64; 2]>, points: Vec<Point3>, max_perimeter_ratio: f64) -> ImageMesh {
    let vertices: Vec<Projected> =
        pixels.iter().enumerate().map(|(i, px)| Projected { px: *px, index: i as u32 }).collect();
    // Bulk loading never fails on finite input; on anything else there is simply no mesh.
    let Ok(triangulation) = DelaunayTriangulation::<Projected>::bulk_load(vertices) else {
        return ImageMesh { pixels, points, ..Default::default() };
    };
    let all: Vec<[u32; 3]> =
        triangulation.inner_faces().map(|f| f.vertices().map(|v| v.data().index)).collect::<Vec<_>>();
    let distance = |a: u32, b: u32| {
        let (p, q) = (points[a as usize], points[b as usize]);
        ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
    };
    let perimeters: Vec<f64> = all.iter().map(|&[a, b, c]| distance(a, b) + distance(b, c) + distance(c, a)).collect();
    let mean = perimeters.iter().sum::<f64>() / perimeters.len().max(1) as f64;
    let corners =
        all.iter().zip(&perimeters).filter(|(_, p)| **p <= max_perimeter_ratio * mean).map(|(t, _)| *t).collect();
    ImageMesh { pixels, points, corners, triangulated: all.len(), mean_perimeter_m: mean }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triangles_across_a_depth_jump_are_dropped() {
        // A grid of projections: the left half on a plane 10 m away, the right half 30 m away.
        let (mut pixels, mut points) = (Vec::new(), Vec::new());
        for i in 0..20 {
            for j in 0..20 {
                let depth = if i < 10 { 10.0 } else { 30.0 };
                pixels.push([i as f64 * 10.0, j as f64 * 10.0]);
                points.push([i as f64 * 0.1 * depth / 10.0, j as f64 * 0.1 * depth / 10.0, depth]);
            }
        }
        let mesh = image_mesh(pixels, points.clone(), 1.0);
        assert_eq!(mesh.triangulated, 2 * 19 * 19);
        let spans_jump = |t: &[u32; 3]| {
            let near = t.iter().filter(|&&k| points[k as usize][2] < 20.0).count();
            near != 0 && near != 3
        };
        assert!(!mesh.corners.iter().any(spans_jump), "a kept triangle spans the jump");
        assert!(mesh.corners.len() >= 2 * 9 * 19, "the near plane's triangles stay: {}", mesh.corners.len());
    }
}
