use crate::{Aabb, Point3};

/// An indexed triangle mesh, optionally with one colour per vertex.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Mesh {
    pub vertices: Vec<Point3>,
    pub faces: Vec<[u32; 3]>,
    pub colors: Option<Vec<[u8; 3]>>,
}

impl Mesh {
    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::of_points(&self.vertices)
    }

    /// Total surface area in square metres.
    pub fn area(&self) -> f64 {
        self.faces
            .iter()
            .map(|f| {
                let [a, b, c] = f.map(|i| nalgebra::Vector3::from(self.vertices[i as usize]));
                0.5 * (b - a).cross(&(c - a)).norm()
            })
            .sum()
    }
}
