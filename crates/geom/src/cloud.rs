use crate::{Aabb, Point3, Pose};

/// A point cloud stored column-wise: positions always, every other attribute optional but, when
/// present, exactly as long as `positions`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointCloud {
    /// Positions in metres (f64: world coordinates can be large).
    pub positions: Vec<Point3>,
    pub colors: Option<Vec<[u8; 3]>>,
    pub intensity: Option<Vec<f32>>,
    pub normals: Option<Vec<[f32; 3]>>,
    /// Laser ring (spinning sensors).
    pub ring: Option<Vec<u16>>,
    /// Acquisition time per point, seconds (GPS or sensor time, as the file gives it).
    pub time: Option<Vec<f64>>,
    /// Row and column in the scanner's grid (structured scans: E57 rowIndex/columnIndex).
    pub row_col: Option<Vec<[i32; 2]>>,
    /// Further named scalars per point (range, incidence angle, confidence, …), each as long as
    /// `positions`; carried through thinning-free stages and written as PLY properties.
    pub extras: Vec<(String, Vec<f32>)>,
}

impl PointCloud {
    pub fn from_positions(positions: Vec<Point3>) -> Self {
        PointCloud { positions, ..Default::default() }
    }

    pub fn len(&self) -> usize {
        self.positions.len()
    }

    pub fn is_empty(&self) -> bool {
        self.positions.is_empty()
    }

    pub fn bounds(&self) -> Option<Aabb> {
        Aabb::of_points(&self.positions)
    }

    /// Names of the attributes carried besides positions, in a fixed order.
    pub fn attributes(&self) -> Vec<String> {
        let mut names = vec!["x", "y", "z"];
        if self.colors.is_some() {
            names.extend(["red", "green", "blue"]);
        }
        if self.intensity.is_some() {
            names.push("intensity");
        }
        if self.normals.is_some() {
            names.extend(["nx", "ny", "nz"]);
        }
        if self.ring.is_some() {
            names.push("ring");
        }
        if self.time.is_some() {
            names.push("time");
        }
        if self.row_col.is_some() {
            names.extend(["row", "column"]);
        }
        let mut names: Vec<String> = names.into_iter().map(str::to_string).collect();
        names.extend(self.extras.iter().map(|(n, _)| n.clone()));
        names
    }

    /// The same cloud with the pose applied to positions and normals.
    pub fn transformed(&self, pose: &Pose) -> PointCloud {
        PointCloud {
            positions: self.positions.iter().map(|p| pose.apply(p)).collect(),
            colors: self.colors.clone(),
            intensity: self.intensity.clone(),
            normals: self.normals.as_ref().map(|ns| ns.iter().map(|n| pose.rotate_f32(n)).collect()),
            ring: self.ring.clone(),
            time: self.time.clone(),
            row_col: self.row_col.clone(),
            extras: self.extras.clone(),
        }
    }

    /// Scales positions by `factor` (unit conversion).
    pub fn scale(&mut self, factor: f64) {
        for p in &mut self.positions {
            for c in p.iter_mut() {
                *c *= factor;
            }
        }
    }

    /// Appends `other`; an attribute survives only when both clouds carry it (or `self` is empty).
    pub fn append(&mut self, other: &PointCloud) {
        if self.is_empty() {
            let mut copy = other.clone();
            std::mem::swap(self, &mut copy);
            self.positions.extend(copy.positions);
            return;
        }
        fn merge<T: Clone>(a: &mut Option<Vec<T>>, b: &Option<Vec<T>>) {
            match (a.as_mut(), b) {
                (Some(a), Some(b)) => a.extend_from_slice(b),
                _ => *a = None,
            }
        }
        merge(&mut self.colors, &other.colors);
        merge(&mut self.intensity, &other.intensity);
        merge(&mut self.normals, &other.normals);
        merge(&mut self.ring, &other.ring);
        merge(&mut self.time, &other.time);
        merge(&mut self.row_col, &other.row_col);
        // Named extras survive when both clouds carry the same ones.
        if self.extras.iter().map(|(n, _)| n).eq(other.extras.iter().map(|(n, _)| n)) {
            for ((_, a), (_, b)) in self.extras.iter_mut().zip(&other.extras) {
                a.extend_from_slice(b);
            }
        } else {
            self.extras.clear();
        }
        self.positions.extend_from_slice(&other.positions);
    }

    /// Keeps only the points at `indices` (in that order).
    pub fn select(&self, indices: &[usize]) -> PointCloud {
        fn pick<T: Copy>(v: &Option<Vec<T>>, indices: &[usize]) -> Option<Vec<T>> {
            v.as_ref().map(|v| indices.iter().map(|&i| v[i]).collect())
        }
        PointCloud {
            positions: indices.iter().map(|&i| self.positions[i]).collect(),
            colors: pick(&self.colors, indices),
            intensity: pick(&self.intensity, indices),
            normals: pick(&self.normals, indices),
            ring: pick(&self.ring, indices),
            time: pick(&self.time, indices),
            row_col: pick(&self.row_col, indices),
            extras: self.extras.iter().map(|(n, v)| (n.clone(), indices.iter().map(|&i| v[i]).collect())).collect(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn append_keeps_only_shared_attributes() {
        let mut a = PointCloud::from_positions(vec![[0.0; 3]]);
        a.colors = Some(vec![[1, 2, 3]]);
        let mut b = PointCloud::from_positions(vec![[1.0; 3]]);
        b.intensity = Some(vec![0.5]);
        a.append(&b);
        assert_eq!(a.len(), 2);
        assert!(a.colors.is_none() && a.intensity.is_none());
    }

    #[test]
    fn append_to_empty_takes_everything() {
        let mut a = PointCloud::default();
        let mut b = PointCloud::from_positions(vec![[1.0; 3], [2.0; 3]]);
        b.colors = Some(vec![[1, 1, 1], [2, 2, 2]]);
        a.append(&b);
        assert_eq!(a, b);
    }
}
