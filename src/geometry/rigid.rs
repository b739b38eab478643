//! Rigid transforms (rotation + translation in metres).
//!
//! # Naming convention
//! A transform is named `T_to_from`: `T_cam_marker` maps a point given in marker coordinates to
//! camera coordinates, `X_cam = T_cam_marker.apply(X_marker)`. This is what OpenCV's rvec/tvec
//! of a marker pose are (`X_cam = R(rvec)·X_marker + tvec`). Frames chain by matching inner
//! names, `T_floor_robot = T_floor_cam * T_cam_robot`, and `T_marker_cam =
//! T_cam_marker.inverse()`.

use super::rotation::{rodrigues_from_orthonormal, rotation_from_rodrigues};
use super::GeometryError;
use nalgebra::{Matrix3, Matrix4, Rotation3, Vector3};
use std::ops::Mul;

/// A rigid transform `X_to = R·X_from + t` (see the module doc for the `T_to_from` naming).
///
/// The rotation and translation are finite by construction.
///
/// ```
/// use nalgebra::Vector3;
/// use overcam::pose::Se3;
///
/// // A marker 1.5 m in front of the camera, turned a quarter turn about the optical axis.
/// let t_cam_marker = Se3::from_rvec_tvec(
///     &Vector3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2),
///     &Vector3::new(0.0, 0.0, 1.5),
/// )?;
/// let corner_cam = t_cam_marker.apply(&Vector3::new(0.05, 0.0, 0.0));
/// assert!((corner_cam - Vector3::new(0.0, 0.05, 1.5)).norm() < 1e-15);
/// let t_marker_cam = t_cam_marker.inverse();
/// assert!((t_marker_cam.apply(&corner_cam) - Vector3::new(0.05, 0.0, 0.0)).norm() < 1e-15);
/// # Ok::<(), overcam::Error>(())
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Se3 {
    rotation: Rotation3<f64>,
    translation: Vector3<f64>,
}

impl Default for Se3 {
    fn default() -> Self {
        Self::identity()
    }
}

impl Se3 {
    /// The transform that leaves every point where it is.
    pub fn identity() -> Self {
        Self {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// From a rotation and a translation (metres); rejects non-finite values.
    pub fn new(rotation: Rotation3<f64>, translation: Vector3<f64>) -> Result<Self, GeometryError> {
        if !rotation.matrix().iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NotFinite { what: "rotation" });
        }
        if !translation.iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NotFinite {
                what: "translation",
            });
        }
        Ok(Self {
            rotation,
            translation,
        })
    }

    /// From OpenCV's rvec (Rodrigues, radians) and tvec (metres), e.g. `T_cam_marker` from
    /// `solvePnP`; the rotation matrix is `cv::Rodrigues(rvec)` bit for bit.
    pub fn from_rvec_tvec(rvec: &Vector3<f64>, tvec: &Vector3<f64>) -> Result<Self, GeometryError> {
        if !rvec.iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NotFinite { what: "rvec" });
        }
        if !tvec.iter().all(|v| v.is_finite()) {
            return Err(GeometryError::NotFinite { what: "tvec" });
        }
        Ok(Self {
            rotation: Rotation3::from_matrix_unchecked(rotation_from_rodrigues(rvec)),
            translation: *tvec,
        })
    }

    /// OpenCV's rvec (radians, |rvec| ≤ π) and tvec (metres).
    pub fn to_rvec_tvec(&self) -> (Vector3<f64>, Vector3<f64>) {
        (
            rodrigues_from_orthonormal(self.rotation.matrix()),
            self.translation,
        )
    }

    /// The rotation.
    pub fn rotation(&self) -> &Rotation3<f64> {
        &self.rotation
    }

    /// The rotation as a matrix.
    pub fn rotation_matrix(&self) -> &Matrix3<f64> {
        self.rotation.matrix()
    }

    /// The translation (metres): where the `from` frame's origin lies in the `to` frame.
    pub fn translation(&self) -> &Vector3<f64> {
        &self.translation
    }

    /// `T_a_c = T_a_b.compose(&T_b_c)`: first `other`, then `self`.
    pub fn compose(&self, other: &Se3) -> Se3 {
        Se3 {
            rotation: self.rotation * other.rotation,
            translation: self.rotation * other.translation + self.translation,
        }
    }

    /// `T_from_to` from `T_to_from`.
    pub fn inverse(&self) -> Se3 {
        let rotation = self.rotation.inverse();
        Se3 {
            rotation,
            translation: -(rotation * self.translation),
        }
    }

    /// Maps a point (metres) from the `from` frame to the `to` frame.
    pub fn apply(&self, point: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * point + self.translation
    }

    /// The 4×4 homogeneous matrix `[R t; 0 1]`.
    pub fn to_homogeneous(&self) -> Matrix4<f64> {
        let mut m = Matrix4::identity();
        m.fixed_view_mut::<3, 3>(0, 0)
            .copy_from(self.rotation.matrix());
        m.fixed_view_mut::<3, 1>(0, 3).copy_from(&self.translation);
        m
    }
}

impl Mul for Se3 {
    type Output = Se3;

    /// [`Se3::compose`]: `T_a_b * T_b_c = T_a_c`.
    fn mul(self, rhs: Se3) -> Se3 {
        self.compose(&rhs)
    }
}

impl Mul<&Se3> for &Se3 {
    type Output = Se3;

    /// [`Se3::compose`]: `&T_a_b * &T_b_c = T_a_c`.
    fn mul(self, rhs: &Se3) -> Se3 {
        self.compose(rhs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn pose(r: [f64; 3], t: [f64; 3]) -> Result<Se3, GeometryError> {
        Se3::from_rvec_tvec(&Vector3::from(r), &Vector3::from(t))
    }

    #[test]
    fn apply_is_opencvs_rvec_tvec_convention() -> Result<(), GeometryError> {
        let t = pose([0.0, 0.0, std::f64::consts::FRAC_PI_2], [1.0, 2.0, 3.0])?;
        let p = t.apply(&Vector3::new(1.0, 0.0, 0.0));
        assert!((p - Vector3::new(1.0, 3.0, 3.0)).norm() < 1e-15, "{p}");
        Ok(())
    }

    #[test]
    fn compose_applies_right_operand_first() -> Result<(), GeometryError> {
        let a = pose([0.1, 0.2, 0.3], [1.0, 0.0, 0.0])?;
        let b = pose([-0.3, 0.5, 0.0], [0.0, 2.0, -1.0])?;
        let p = Vector3::new(0.3, -0.7, 2.0);
        let ab = a * b;
        assert!((ab.apply(&p) - a.apply(&b.apply(&p))).norm() < 1e-14);
        Ok(())
    }

    #[test]
    fn rvec_tvec_round_trip() -> Result<(), GeometryError> {
        let rvec = Vector3::new(0.4, -0.1, 2.0);
        let tvec = Vector3::new(0.1, 0.2, 1.5);
        let (r, t) = Se3::from_rvec_tvec(&rvec, &tvec)?.to_rvec_tvec();
        assert!((r - rvec).norm() < 1e-15);
        assert_eq!(t, tvec);
        Ok(())
    }

    #[test]
    fn homogeneous_matrix_applies_the_same() -> Result<(), GeometryError> {
        let a = pose([0.1, 0.2, 0.3], [1.0, -2.0, 0.5])?;
        let p = Vector3::new(0.3, -0.7, 2.0);
        let h = a.to_homogeneous() * p.push(1.0);
        assert!((h.xyz() - a.apply(&p)).norm() < 1e-15);
        Ok(())
    }

    #[test]
    fn non_finite_inputs_are_rejected() {
        assert!(pose([f64::NAN, 0.0, 0.0], [0.0; 3]).is_err());
        assert!(pose([0.0; 3], [0.0, f64::INFINITY, 0.0]).is_err());
    }

    use crate::test_strategies::vector3;

    fn any_pose() -> impl Strategy<Value = Se3> {
        (vector3(-2.0..2.0), vector3(-5.0..5.0))
            .prop_filter_map("finite pose", |(r, t)| pose(r, t).ok())
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn inverse_compose_is_identity(a in any_pose(), b in any_pose()) {
            let ab = a * b;
            let id = ab.inverse() * ab;
            prop_assert!((id.rotation_matrix() - Matrix3::identity()).amax() < 1e-14);
            prop_assert!(id.translation().norm() < 1e-13);
            let back = (ab * b.inverse()).to_homogeneous() - a.to_homogeneous();
            prop_assert!(back.amax() < 1e-13);
        }
    }
}
