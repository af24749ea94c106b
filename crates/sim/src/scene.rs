use parry3d_f64::math::{Point, Vector};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::{FeatureId, TriMesh};
use scanforge_geom::{Mesh, Point3};

/// A triangle scene that can be ray-cast, with one colour per triangle.
pub struct Scene {
    pub mesh: Mesh,
    face_colors: Vec<[u8; 3]>,
    bvh: TriMesh,
}

impl Scene {
    /// Builds the scene from parts, each a mesh with one colour.
    pub fn from_parts(parts: &[(Mesh, [u8; 3])]) -> Scene {
        let mut mesh = Mesh { colors: Some(Vec::new()), ..Default::default() };
        let mut face_colors = Vec::new();
        for (part, color) in parts {
            let base = mesh.vertices.len() as u32;
            mesh.vertices.extend_from_slice(&part.vertices);
            mesh.faces.extend(part.faces.iter().map(|f| f.map(|i| i + base)));
            if let Some(colors) = mesh.colors.as_mut() {
                colors.extend(std::iter::repeat_n(*color, part.vertices.len()));
            }
            face_colors.extend(std::iter::repeat_n(*color, part.faces.len()));
        }
        let points = mesh.vertices.iter().map(|v| Point::new(v[0], v[1], v[2])).collect();
        // Only an empty face list fails, and every part has faces.
        let bvh = TriMesh::new(points, mesh.faces.clone()).unwrap_or_else(|_| unreachable_empty());
        Scene { mesh, face_colors, bvh }
    }

    /// The first hit along a ray within `max_range`: distance and the hit surface's colour.
    pub fn cast(&self, origin: Point3, direction: [f64; 3], max_range: f64) -> Option<(f64, [u8; 3])> {
        let ray = Ray::new(
            Point::new(origin[0], origin[1], origin[2]),
            Vector::new(direction[0], direction[1], direction[2]),
        );
        let hit = self.bvh.cast_local_ray_and_get_normal(&ray, max_range, false)?;
        let color = match hit.feature {
            FeatureId::Face(i) => self.face_colors.get(i as usize % self.face_colors.len().max(1)).copied(),
            _ => None,
        };
        Some((hit.time_of_impact, color.unwrap_or([128, 128, 128])))
    }
}

#[allow(clippy::panic)]
fn unreachable_empty() -> TriMesh {
    panic!("a scene needs at least one triangle")
}

/// An axis-aligned box as 12 triangles.
pub fn box_mesh(min: Point3, max: Point3) -> Mesh {
    let v = |x: usize, y: usize, z: usize| {
        [
            if x == 0 { min[0] } else { max[0] },
            if y == 0 { min[1] } else { max[1] },
            if z == 0 { min[2] } else { max[2] },
        ]
    };
    let vertices = vec![v(0, 0, 0), v(1, 0, 0), v(1, 1, 0), v(0, 1, 0), v(0, 0, 1), v(1, 0, 1), v(1, 1, 1), v(0, 1, 1)];
    let faces = vec![
        [0, 2, 1],
        [0, 3, 2], // bottom
        [4, 5, 6],
        [4, 6, 7], // top
        [0, 1, 5],
        [0, 5, 4], // front (y = min)
        [2, 3, 7],
        [2, 7, 6], // back
        [1, 2, 6],
        [1, 6, 5], // right
        [3, 0, 4],
        [3, 4, 7], // left
    ];
    Mesh { vertices, faces, colors: None }
}
