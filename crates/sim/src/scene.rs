use parry3d_f64::math::{Point, Vector};
use parry3d_f64::query::{Ray, RayCast};
use parry3d_f64::shape::{FeatureId, TriMesh};
use scanforge_geom::{Mesh, Point3};

/// A surface's look: a base colour and, optionally, a checker pattern of a second colour
/// (so panoramas carry texture for image-guided stages to use).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Material {
    pub base: [u8; 3],
    pub checker: Option<([u8; 3], f64)>,
}

impl From<[u8; 3]> for Material {
    fn from(base: [u8; 3]) -> Self {
        Material { base, checker: None }
    }
}

impl Material {
    pub fn color_at(&self, p: &Point3) -> [u8; 3] {
        match self.checker {
            Some((other, size))
                if ((p[0] / size).floor() + (p[1] / size).floor() + (p[2] / size).floor()) as i64 % 2 == 0 =>
            {
                other
            }
            _ => self.base,
        }
    }
}

/// What a ray hit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    pub distance: f64,
    /// Unit surface normal, facing the ray's origin.
    pub normal: [f64; 3],
    pub color: [u8; 3],
}

/// A triangle scene with a BVH (parry's), ray-cast in parallel by the rig.
pub struct Scene {
    /// The true surface, with vertex colours (each part's base colour).
    pub mesh: Mesh,
    face_material: Vec<u32>,
    materials: Vec<Material>,
    bvh: TriMesh,
}

impl Scene {
    /// Builds the scene from parts, each a mesh with its material.
    pub fn from_parts<M: Into<Material> + Copy>(parts: &[(Mesh, M)]) -> Scene {
        let mut mesh = Mesh { colors: Some(Vec::new()), ..Default::default() };
        let mut face_material = Vec::new();
        let mut materials = Vec::new();
        for (part, material) in parts {
            let material: Material = (*material).into();
            let base = mesh.vertices.len() as u32;
            mesh.vertices.extend_from_slice(&part.vertices);
            mesh.faces.extend(part.faces.iter().map(|f| f.map(|i| i + base)));
            if let Some(colors) = mesh.colors.as_mut() {
                colors.extend(std::iter::repeat_n(material.base, part.vertices.len()));
            }
            face_material.extend(std::iter::repeat_n(materials.len() as u32, part.faces.len()));
            materials.push(material);
        }
        let points = mesh.vertices.iter().map(|v| Point::new(v[0], v[1], v[2])).collect();
        // Only an empty face list fails, and every scene has faces.
        let bvh = TriMesh::new(points, mesh.faces.clone()).unwrap_or_else(|_| unreachable_empty());
        Scene { mesh, face_material, materials, bvh }
    }

    pub fn triangles(&self) -> usize {
        self.mesh.faces.len()
    }

    /// The first hit along a ray within `max_range` (`direction` of unit length).
    pub fn hit(&self, origin: Point3, direction: [f64; 3], max_range: f64) -> Option<Hit> {
        let ray = Ray::new(
            Point::new(origin[0], origin[1], origin[2]),
            Vector::new(direction[0], direction[1], direction[2]),
        );
        let hit = self.bvh.cast_local_ray_and_get_normal(&ray, max_range, false)?;
        let p: Point3 = std::array::from_fn(|k| origin[k] + direction[k] * hit.time_of_impact);
        let material = match hit.feature {
            FeatureId::Face(i) => self
                .face_material
                .get(i as usize % self.face_material.len().max(1))
                .map(|&m| self.materials[m as usize]),
            _ => None,
        };
        let mut normal = [hit.normal.x, hit.normal.y, hit.normal.z];
        if normal[0] * direction[0] + normal[1] * direction[1] + normal[2] * direction[2] > 0.0 {
            normal = normal.map(|v| -v);
        }
        Some(Hit {
            distance: hit.time_of_impact,
            normal,
            color: material.map(|m| m.color_at(&p)).unwrap_or([128, 128, 128]),
        })
    }

    /// Distance and colour of the first hit (the sample's simple scanner).
    pub fn cast(&self, origin: Point3, direction: [f64; 3], max_range: f64) -> Option<(f64, [u8; 3])> {
        self.hit(origin, direction, max_range).map(|h| (h.distance, h.color))
    }
}

#[allow(clippy::panic)]
fn unreachable_empty() -> TriMesh {
    panic!("a scene needs at least one triangle")
}

/// An axis-aligned box as 12 triangles.
pub fn box_mesh(min: Point3, max: Point3) -> Mesh {
    crate::primitives::tessellated_box(min, max, 1)
}
