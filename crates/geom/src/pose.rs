use crate::Point3;
use nalgebra::{Isometry3, Matrix3, Matrix4, Quaternion, Translation3, UnitQuaternion, Vector3};

/// A rigid transform mapping a local frame (a station's sensor, a camera) into its parent frame:
/// `p_parent = R · p_local + t`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose(pub Isometry3<f64>);

/// Why a rotation or matrix is not a rigid pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    #[error("quaternion has length {norm:.6}; a rotation needs a unit quaternion (within 1e-3)")]
    NotUnitQuaternion { norm: f64 },
    #[error("matrix is not rigid: {reason}")]
    NotRigid { reason: String },
    #[error("pose has a non-finite value")]
    NotFinite,
}

/// How far a quaternion's norm may be from 1 before it is refused (then it is normalised).
pub const QUATERNION_TOLERANCE: f64 = 1e-3;
/// How far `RᵀR` may be from the identity, and `det R` from 1.
pub const RIGID_TOLERANCE: f64 = 1e-4;

impl Default for Pose {
    fn default() -> Self {
        Pose::identity()
    }
}

impl Pose {
    pub fn identity() -> Self {
        Pose(Isometry3::identity())
    }

    /// From a translation and a quaternion given w first, as in the archive manifest.
    pub fn from_translation_wxyz(t: [f64; 3], wxyz: [f64; 4]) -> Result<Self, PoseError> {
        if t.iter().chain(wxyz.iter()).any(|v| !v.is_finite()) {
            return Err(PoseError::NotFinite);
        }
        let q = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
        let norm = q.norm();
        if (norm - 1.0).abs() > QUATERNION_TOLERANCE {
            return Err(PoseError::NotUnitQuaternion { norm });
        }
        Ok(Pose(Isometry3::from_parts(Translation3::new(t[0], t[1], t[2]), UnitQuaternion::from_quaternion(q))))
    }

    /// From a row-major 4×4 homogeneous matrix, which must be rigid.
    pub fn from_matrix(rows: [[f64; 4]; 4]) -> Result<Self, PoseError> {
        if rows.iter().flatten().any(|v| !v.is_finite()) {
            return Err(PoseError::NotFinite);
        }
        let m = Matrix4::from_fn(|r, c| rows[r][c]);
        let last = [m[(3, 0)], m[(3, 1)], m[(3, 2)], m[(3, 3)]];
        if last != [0.0, 0.0, 0.0, 1.0] {
            return Err(PoseError::NotRigid { reason: format!("last row is {last:?}, expected [0, 0, 0, 1]") });
        }
        let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).into_owned();
        let orthogonality = (r.transpose() * r - Matrix3::identity()).abs().max();
        if orthogonality > RIGID_TOLERANCE {
            return Err(PoseError::NotRigid {
                reason: format!("rotation part is not orthonormal (|RᵀR − I| = {orthogonality:.2e})"),
            });
        }
        let det = r.determinant();
        if (det - 1.0).abs() > RIGID_TOLERANCE {
            return Err(PoseError::NotRigid { reason: format!("rotation has determinant {det:.6}, expected +1") });
        }
        let rotation = UnitQuaternion::from_matrix(&r);
        let t = Vector3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]);
        Ok(Pose(Isometry3::from_parts(Translation3::from(t), rotation)))
    }

    pub fn apply(&self, p: &Point3) -> Point3 {
        let q = self.0.transform_point(&nalgebra::Point3::from(*p));
        [q.x, q.y, q.z]
    }

    /// A direction rotated into the parent frame (no translation).
    pub fn rotate(&self, d: &Point3) -> Point3 {
        let v = self.0.rotation * Vector3::new(d[0], d[1], d[2]);
        [v.x, v.y, v.z]
    }

    /// The same for f32 vectors (normals).
    pub fn rotate_f32(&self, n: &[f32; 3]) -> [f32; 3] {
        let v = self.0.rotation * Vector3::new(n[0] as f64, n[1] as f64, n[2] as f64);
        [v.x as f32, v.y as f32, v.z as f32]
    }

    pub fn inverse(&self) -> Pose {
        Pose(self.0.inverse())
    }

    /// `self ∘ other`: first `other`, then `self`.
    pub fn compose(&self, other: &Pose) -> Pose {
        Pose(self.0 * other.0)
    }

    pub fn translation(&self) -> [f64; 3] {
        let t = self.0.translation.vector;
        [t.x, t.y, t.z]
    }

    /// The rotation as a quaternion, w first.
    pub fn rotation_wxyz(&self) -> [f64; 4] {
        let q = self.0.rotation.quaternion();
        [q.w, q.i, q.j, q.k]
    }

    /// The row-major 4×4 matrix.
    pub fn to_matrix(&self) -> [[f64; 4]; 4] {
        let m = self.0.to_homogeneous();
        std::array::from_fn(|r| std::array::from_fn(|c| m[(r, c)]))
    }

    /// Angle of the rotation between two poses, in degrees.
    pub fn rotation_error_deg(&self, other: &Pose) -> f64 {
        self.0.rotation.angle_to(&other.0.rotation).to_degrees()
    }

    /// Distance between the two translations, in metres.
    pub fn translation_error(&self, other: &Pose) -> f64 {
        (self.0.translation.vector - other.0.translation.vector).norm()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternion_and_matrix_agree() {
        let half = std::f64::consts::FRAC_1_SQRT_2;
        let q = Pose::from_translation_wxyz([1.0, 2.0, 3.0], [half, 0.0, 0.0, half]).expect("unit");
        let m = Pose::from_matrix(q.to_matrix()).expect("rigid");
        assert!(q.rotation_error_deg(&m) < 1e-9 && q.translation_error(&m) < 1e-12);
        // 90° about z takes x to y.
        let p = q.apply(&[1.0, 0.0, 0.0]);
        assert!((p[0] - 1.0).abs() < 1e-12 && (p[1] - 3.0).abs() < 1e-12 && (p[2] - 3.0).abs() < 1e-12);
    }

    #[test]
    fn non_unit_quaternion_is_refused() {
        let err = Pose::from_translation_wxyz([0.0; 3], [1.0, 0.1, 0.0, 0.0]).expect_err("must be refused");
        assert!(matches!(err, PoseError::NotUnitQuaternion { .. }), "{err}");
        // Within tolerance it is accepted and normalised.
        let p = Pose::from_translation_wxyz([0.0; 3], [1.0005, 0.0, 0.0, 0.0]).expect("near unit");
        assert!((p.0.rotation.quaternion().norm() - 1.0).abs() < 1e-12);
    }

    #[test]
    fn scaled_or_sheared_matrix_is_refused() {
        let mut m = Pose::identity().to_matrix();
        m[0][0] = 1.01;
        assert!(matches!(Pose::from_matrix(m), Err(PoseError::NotRigid { .. })));
        let mut mirror = Pose::identity().to_matrix();
        mirror[2][2] = -1.0;
        let err = Pose::from_matrix(mirror).expect_err("must be refused");
        assert!(err.to_string().contains("determinant"), "{err}");
        let mut projective = Pose::identity().to_matrix();
        projective[3][0] = 0.5;
        assert!(Pose::from_matrix(projective).expect_err("must be refused").to_string().contains("last row"));
    }
}
