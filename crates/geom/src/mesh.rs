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
        self.face_areas().sum()
    }

    fn face_areas(&self) -> impl Iterator<Item = f64> + '_ {
        self.faces.iter().map(|f| {
            let [a, b, c] = f.map(|i| nalgebra::Vector3::from(self.vertices[i as usize]));
            0.5 * (b - a).cross(&(c - a)).norm()
        })
    }

    /// `n` points spread uniformly over the surface (area-weighted triangle choice, uniform
    /// barycentric coordinates), the same for the same `seed`. Empty for a mesh without faces.
    pub fn surface_samples(&self, n: usize, seed: u64) -> Vec<Point3> {
        let mut cumulative = Vec::with_capacity(self.faces.len());
        let mut total = 0.0;
        for a in self.face_areas() {
            total += a;
            cumulative.push(total);
        }
        if self.faces.is_empty() || total <= 0.0 {
            return Vec::new();
        }
        let mut key = seed.wrapping_mul(0x2545_F491_4F6C_DD1D);
        let mut unit = move || {
            key = key.wrapping_add(1);
            crate::unit_hash(key)
        };
        (0..n)
            .map(|_| {
                let t = unit() * total;
                let i = cumulative.partition_point(|&c| c < t).min(self.faces.len() - 1);
                let [a, b, c] = self.faces[i].map(|k| self.vertices[k as usize]);
                let (mut u, mut v) = (unit(), unit());
                if u + v > 1.0 {
                    (u, v) = (1.0 - u, 1.0 - v);
                }
                std::array::from_fn(|k| a[k] + u * (b[k] - a[k]) + v * (c[k] - a[k]))
            })
            .collect()
    }
}
