//! Rotations: Rodrigues vectors (OpenCV's `cv::Rodrigues`) and roll/pitch/yaw Euler angles.
//!
//! # Rodrigues vector → matrix
//! With θ = ‖r‖ and k = r/θ, R = cos θ·I + (1 − cos θ)·kkᵀ + sin θ·[k]×, computed with the same
//! operations in the same order as OpenCV, so the matrix is bit-identical to `cv::Rodrigues`
//! (`tests/opencv_rotation.rs` checks that); θ < `f64::EPSILON` gives I, as in OpenCV.
//!
//! The 3×9 Jacobian (row i = ∂R/∂rᵢ flattened row-major, OpenCV's layout for a vector input)
//! is **not** OpenCV's formula: OpenCV divides 1 − cos θ by θ, which cancels to 0 for
//! θ ≲ 1e-8 and leaves an error of up to ~4e-9 (measured) in the Jacobian near the identity. Here
//! R = I + α[r]× + β[r]×² with α = sin θ/θ, β = (1 − cos θ)/θ² (as 2 sin²(θ/2)/θ²) and their
//! θ-derivatives, switching to Taylor series below [`SERIES_THETA`], so every entry is accurate
//! to ~1e-16 absolute at any θ (pinned against a 100-digit reference in the cross-check).
//!
//! # Matrix → Rodrigues vector
//! Like OpenCV, the matrix is first projected onto SO(3) with an SVD (R ← UVᵀ; skipped when it
//! is already orthonormal to rounding). Where OpenCV loses accuracy this module does not, on
//! purpose:
//! - OpenCV computes θ = acos((tr R − 1)/2), which is ill-conditioned near 0 and π, and
//!   returns exactly 0 for every rotation with sin θ < 1e-5 and cos θ > 0 (angles below
//!   ~1e-5 rad are lost). Here θ = atan2(s, c) with s = ‖vee(R − Rᵀ)‖/2, accurate everywhere,
//!   and small rotations keep their value.
//! - Near π OpenCV takes the axis from sqrt((diag + 1)/2), whose error is ~sqrt of the
//!   distance to π. Here, for cos θ < 0, the axis comes from the symmetric part
//!   (R + Rᵀ)/2 − cos θ·I = (1 − cos θ)kkᵀ (its largest column, normalised), with the sign
//!   taken from the antisymmetric part. At exactly π the sign is arbitrary (r and −r are the
//!   same rotation); the first component that is not negligible is made positive, as close to
//!   OpenCV's choice (x ≥ 0) as possible.
//! - OpenCV returns a zero vector for entries outside [−100, 100] and an arbitrary vector for
//!   a reflection or NaN; here those are errors ([`GeometryError::EntryOutOfRange`],
//!   [`GeometryError::NotARotation`], [`GeometryError::NotFinite`]).
//!
//! # Euler angles
//! [`EulerAngles`] is roll about x, pitch about y, yaw about z (radians), composed as
//! R = Rz(yaw)·Ry(pitch)·Rx(roll), the convention of the Python script overcam replaces.

use super::GeometryError;
use nalgebra::{Matrix3, SMatrix, Vector3};

/// Below this angle (radians) the Jacobian's coefficient functions use Taylor series: their
/// closed forms divide by θ³ and θ⁴, and the three-term series is exact to ~1e-25 here.
pub const SERIES_THETA: f64 = 1e-4;

/// OpenCV's `Rodrigues` rejects matrices with an entry outside [−100, 100].
pub const ROTATION_ENTRY_LIMIT: f64 = 100.0;

/// A matrix whose ‖RᵀR − I‖ (largest entry) is at most this is used without the SVD
/// projection: the projection would only move it by rounding noise.
const ORTHONORMAL_TOLERANCE: f64 = 8.0 * f64::EPSILON;

/// Iteration cap of the 3×3 SVD; it converges in a handful, the cap only guards against a
/// pathological input looping.
const SVD_MAX_ITERATIONS: usize = 1000;

/// A component of the near-π axis below this magnitude carries no sign information when the
/// sign is chosen canonically at exactly π.
const AXIS_COMPONENT_NEGLIGIBLE: f64 = 1e-12;

/// The derivative of a rotation matrix with respect to its Rodrigues vector in OpenCV's 3×9
/// layout: entry (i, 3a + b) = ∂R(a, b)/∂rᵢ.
pub type RodriguesJacobian = SMatrix<f64, 3, 9>;

/// The cross-product matrix [v]× (so that [v]×·w = v × w).
#[inline]
pub(crate) fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

/// The rotation matrix of a Rodrigues vector (axis × angle, radians): OpenCV's
/// `cv::Rodrigues` from a vector, bit for bit.
///
/// The vector must be finite; a NaN or infinite entry gives a non-finite matrix (use
/// [`try_rotation_from_rodrigues`] on untrusted input).
pub fn rotation_from_rodrigues(rvec: &Vector3<f64>) -> Matrix3<f64> {
    // cv::norm(Point3d) sums the squares left to right.
    let theta = (rvec.x * rvec.x + rvec.y * rvec.y + rvec.z * rvec.z).sqrt();
    if theta < f64::EPSILON {
        return Matrix3::identity();
    }
    let c = theta.cos();
    let s = theta.sin();
    let c1 = 1.0 - c;
    let itheta = 1.0 / theta;
    let k = rvec * itheta;
    let rrt = k * k.transpose();
    let kx = skew(&k);
    // R = c·I + c1·kkᵀ + s·[k]×, summed entry by entry in that order (as Matx33d does).
    Matrix3::from_fn(|a, b| {
        let eye = if a == b { c } else { 0.0 * c };
        eye + c1 * rrt[(a, b)] + s * kx[(a, b)]
    })
}

/// [`rotation_from_rodrigues`] for untrusted input: rejects a non-finite vector.
pub fn try_rotation_from_rodrigues(rvec: &Vector3<f64>) -> Result<Matrix3<f64>, GeometryError> {
    if !rvec.iter().all(|v| v.is_finite()) {
        return Err(GeometryError::NotFinite { what: "rvec" });
    }
    Ok(rotation_from_rodrigues(rvec))
}

/// The rotation matrix of a Rodrigues vector and its 3×9 Jacobian ∂R/∂r (OpenCV's layout,
/// see [`RodriguesJacobian`]), accurate to ~1e-16 at every angle including θ → 0.
///
/// The vector must be finite (see [`rotation_from_rodrigues`]).
pub fn rotation_from_rodrigues_with_jacobian(
    rvec: &Vector3<f64>,
) -> (Matrix3<f64>, RodriguesJacobian) {
    let d = rodrigues_derivatives(rvec);
    let mut jac = RodriguesJacobian::zeros();
    for (i, di) in d.iter().enumerate() {
        for a in 0..3 {
            for b in 0..3 {
                jac[(i, 3 * a + b)] = di[(a, b)];
            }
        }
    }
    (rotation_from_rodrigues(rvec), jac)
}

/// ∂R/∂rᵢ for i = 0, 1, 2 as three matrices (the form projection needs).
pub(crate) fn rodrigues_derivatives(rvec: &Vector3<f64>) -> [Matrix3<f64>; 3] {
    let theta2 = rvec.norm_squared();
    let theta = theta2.sqrt();
    // R = I + α K + β K², K = [r]×; γ = α'(θ)/θ, δ = β'(θ)/θ.
    let (alpha, beta, gamma, delta) = if theta < SERIES_THETA {
        let t4 = theta2 * theta2;
        (
            1.0 - theta2 / 6.0 + t4 / 120.0,
            0.5 - theta2 / 24.0 + t4 / 720.0,
            -1.0 / 3.0 + theta2 / 30.0 - t4 / 840.0,
            -1.0 / 12.0 + theta2 / 180.0 - t4 / 6720.0,
        )
    } else {
        let (s, c) = theta.sin_cos();
        let half = (0.5 * theta).sin();
        let one_minus_cos = 2.0 * half * half;
        let theta3 = theta2 * theta;
        (
            s / theta,
            one_minus_cos / theta2,
            (theta * c - s) / theta3,
            (theta * s - 2.0 * one_minus_cos) / (theta2 * theta2),
        )
    };
    let k = skew(rvec);
    let k2 = k * k;
    let mut out = [Matrix3::zeros(); 3];
    for (i, di) in out.iter_mut().enumerate() {
        let e = skew(&Vector3::ith(i, 1.0));
        *di = e * alpha + (e * k + k * e) * beta + (k * gamma + k2 * delta) * rvec[i];
    }
    out
}

/// The Rodrigues vector (axis × angle, radians, |r| ≤ π) of a rotation matrix, as OpenCV's
/// `cv::Rodrigues` from a matrix but accurate near 0 and π (see the module doc).
///
/// A slightly non-orthogonal matrix is first replaced by the nearest rotation (SVD, R ← UVᵀ).
///
/// # Errors
/// [`GeometryError::NotFinite`] for NaN/∞, [`GeometryError::EntryOutOfRange`] for an entry outside
/// [−100, 100] (OpenCV returns zeros), [`GeometryError::NotARotation`] for det ≤ 0 (OpenCV returns
/// an arbitrary vector), [`GeometryError::SvdNoConvergence`] if the projection fails.
pub fn rodrigues_from_rotation(r: &Matrix3<f64>) -> Result<Vector3<f64>, GeometryError> {
    if !r.iter().all(|v| v.is_finite()) {
        return Err(GeometryError::NotFinite {
            what: "rotation matrix",
        });
    }
    for row in 0..3 {
        for col in 0..3 {
            let value = r[(row, col)];
            if value.abs() > ROTATION_ENTRY_LIMIT {
                return Err(GeometryError::EntryOutOfRange {
                    row,
                    col,
                    value,
                    limit: ROTATION_ENTRY_LIMIT,
                });
            }
        }
    }
    let determinant = r.determinant();
    if determinant.is_nan() || determinant <= 0.0 {
        return Err(GeometryError::NotARotation { determinant });
    }
    let orthonormality = (r.transpose() * r - Matrix3::identity()).amax();
    if orthonormality <= ORTHONORMAL_TOLERANCE {
        return Ok(rodrigues_from_orthonormal(r));
    }
    let svd = r
        .try_svd(true, true, f64::EPSILON, SVD_MAX_ITERATIONS)
        .ok_or(GeometryError::SvdNoConvergence {
            iterations: SVD_MAX_ITERATIONS,
        })?;
    let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
        return Err(GeometryError::SvdNoConvergence {
            iterations: SVD_MAX_ITERATIONS,
        });
    };
    let projected = u * v_t;
    let det = projected.determinant();
    if det.is_nan() || det <= 0.0 {
        return Err(GeometryError::NotARotation { determinant });
    }
    Ok(rodrigues_from_orthonormal(&projected))
}

/// The Rodrigues vector of a matrix that is already a rotation to rounding (no checks, no
/// projection): the core of [`rodrigues_from_rotation`].
pub(crate) fn rodrigues_from_orthonormal(r: &Matrix3<f64>) -> Vector3<f64> {
    // vee(R − Rᵀ) = 2 sin θ · k.
    let v = Vector3::new(
        r[(2, 1)] - r[(1, 2)],
        r[(0, 2)] - r[(2, 0)],
        r[(1, 0)] - r[(0, 1)],
    );
    let s = 0.5 * v.norm();
    let c = ((r[(0, 0)] + r[(1, 1)] + r[(2, 2)] - 1.0) * 0.5).clamp(-1.0, 1.0);
    let theta = s.atan2(c);
    if c >= 0.0 {
        if s == 0.0 {
            return Vector3::zeros();
        }
        // θ/(2s) → 1/2 as θ → 0: no cancellation.
        return v * (theta / (2.0 * s));
    }
    // θ > π/2: the symmetric part (R + Rᵀ)/2 − c·I = (1 − c)·kkᵀ gives the axis to rounding.
    let sym = (r + r.transpose()) * 0.5 - Matrix3::identity() * c;
    let j = (0..3)
        .max_by(|&a, &b| sym[(a, a)].total_cmp(&sym[(b, b)]))
        .unwrap_or(0);
    let column = sym.column(j).into_owned();
    let norm = column.norm();
    if norm.is_nan() || norm <= 0.0 {
        return Vector3::zeros();
    }
    let mut axis = column / norm;
    let along = axis.dot(&v);
    // Rounding noise in v is a few ulps of entries of size 1.
    let sign_is_known = along.abs() > 16.0 * f64::EPSILON;
    if sign_is_known {
        if along < 0.0 {
            axis = -axis;
        }
    } else if let Some(first) = axis
        .iter()
        .copied()
        .find(|x| x.abs() > AXIS_COMPONENT_NEGLIGIBLE)
    {
        if first < 0.0 {
            axis = -axis;
        }
    }
    axis * theta
}

/// Roll, pitch and yaw (radians): rotations about x, y and z, composed as
/// R = Rz(yaw)·Ry(pitch)·Rx(roll).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EulerAngles {
    /// Rotation about x (radians, (−π, π]).
    pub roll: f64,
    /// Rotation about y (radians, [−π/2, π/2]).
    pub pitch: f64,
    /// Rotation about z (radians, (−π, π]).
    pub yaw: f64,
}

/// When cos(pitch) (= ‖(R00, R10)‖) is below this, yaw and roll are not separable (gimbal
/// lock, |pitch| within ~1e-10 rad of 90°): yaw is set to 0 and roll carries the rotation.
pub const GIMBAL_LOCK_COS: f64 = 1e-10;

/// Roll/pitch/yaw of a rotation matrix (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
///
/// yaw = atan2(R10, R00) and pitch = atan2(−R20, sqrt(R21² + R22²)) (0-based indices). Roll is
/// computed after removing the yaw, roll = atan2(sin y·R02 − cos y·R12, cos y·R11 − sin y·R01),
/// which equals atan2(R21, R22) for an exact rotation but stays accurate next to gimbal lock,
/// where R21 and R22 both vanish. At gimbal lock (cos pitch < [`GIMBAL_LOCK_COS`]) yaw is 0
/// and roll absorbs the whole rotation about the vertical axis (roll − yaw for pitch = +90°,
/// roll + yaw for −90°).
///
/// The matrix is assumed to be a rotation (non-finite entries give non-finite angles).
pub fn euler_from_rotation(r: &Matrix3<f64>) -> EulerAngles {
    let cos_pitch_from_yaw = r[(0, 0)].hypot(r[(1, 0)]);
    let yaw = if cos_pitch_from_yaw < GIMBAL_LOCK_COS {
        0.0
    } else {
        r[(1, 0)].atan2(r[(0, 0)])
    };
    let pitch = (-r[(2, 0)]).atan2(r[(2, 1)].hypot(r[(2, 2)]));
    let (sy, cy) = yaw.sin_cos();
    let roll = (sy * r[(0, 2)] - cy * r[(1, 2)]).atan2(cy * r[(1, 1)] - sy * r[(0, 1)]);
    EulerAngles { roll, pitch, yaw }
}

/// The rotation matrix Rz(yaw)·Ry(pitch)·Rx(roll) of roll/pitch/yaw angles (radians).
pub fn rotation_from_euler(angles: &EulerAngles) -> Matrix3<f64> {
    let (sr, cr) = angles.roll.sin_cos();
    let (sp, cp) = angles.pitch.sin_cos();
    let (sy, cy) = angles.yaw.sin_cos();
    Matrix3::new(
        cy * cp,
        cy * sp * sr - sy * cr,
        cy * sp * cr + sy * sr,
        sy * cp,
        sy * sp * sr + cy * cr,
        sy * sp * cr - cy * sr,
        -sp,
        cp * sr,
        cp * cr,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn rot_x(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    }
    fn rot_y(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    }
    fn rot_z(a: f64) -> Matrix3<f64> {
        let (s, c) = a.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    #[test]
    fn quarter_turn_about_z_maps_x_to_y() {
        let r = rotation_from_rodrigues(&Vector3::new(0.0, 0.0, FRAC_PI_2));
        let y = r * Vector3::x();
        assert!((y - Vector3::y()).norm() < 1e-15, "{y}");
    }

    #[test]
    fn tiny_vector_is_identity_below_epsilon() {
        let r = rotation_from_rodrigues(&Vector3::new(1e-17, 0.0, 0.0));
        assert_eq!(r, Matrix3::identity());
    }

    #[test]
    fn matches_nalgebra_axis_angle() {
        let rvec = Vector3::new(0.3, -1.2, 0.7);
        let ours = rotation_from_rodrigues(&rvec);
        let theirs = nalgebra::Rotation3::new(rvec).into_inner();
        assert!((ours - theirs).amax() < 1e-15);
    }

    #[test]
    fn jacobian_matches_central_differences() {
        for rvec in [
            Vector3::new(0.3, -1.2, 0.7),
            Vector3::new(1e-3, 2e-3, -5e-4),
            Vector3::new(2e-5, -1e-5, 3e-5),
            Vector3::new(0.0, 0.0, 0.0),
            Vector3::new(3.0, 0.5, -0.2),
        ] {
            let (_, jac) = rotation_from_rodrigues_with_jacobian(&rvec);
            let h = 1e-6;
            for i in 0..3 {
                let mut plus = rvec;
                plus[i] += h;
                let mut minus = rvec;
                minus[i] -= h;
                // The nalgebra form has no θ < ε cut-off, so the difference is smooth at 0.
                let rp = nalgebra::Rotation3::new(plus).into_inner();
                let rm = nalgebra::Rotation3::new(minus).into_inner();
                let fd = (rp - rm) / (2.0 * h);
                for a in 0..3 {
                    for b in 0..3 {
                        let got = jac[(i, 3 * a + b)];
                        let want = fd[(a, b)];
                        assert!(
                            (got - want).abs() < 1e-9,
                            "rvec {rvec:?} d/dr{i} R[{a}][{b}]: {got} vs {want}"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn jacobian_series_and_closed_form_agree_at_switch() {
        let axis = Vector3::new(0.48, -0.6, 0.64);
        let below = rodrigues_derivatives(&(axis * (SERIES_THETA * (1.0 - 1e-12))));
        let above = rodrigues_derivatives(&(axis * (SERIES_THETA * (1.0 + 1e-12))));
        for i in 0..3 {
            assert!(
                (below[i] - above[i]).amax() < 1e-15,
                "{i} {}",
                (below[i] - above[i]).amax()
            );
        }
    }

    #[test]
    fn small_rotation_keeps_its_angle() -> Result<(), GeometryError> {
        // OpenCV returns 0 here (sin θ < 1e-5).
        let rvec = Vector3::new(3e-7, -1e-6, 2e-6);
        let back = rodrigues_from_rotation(&rotation_from_rodrigues(&rvec))?;
        assert!((back - rvec).norm() < 1e-20, "{back:?}");
        Ok(())
    }

    #[test]
    fn half_turn_axis_is_exact_and_canonical() -> Result<(), GeometryError> {
        let axis = Vector3::new(-2.0, 3.0, 6.0) / 7.0;
        let r = rotation_from_rodrigues(&(axis * PI));
        let back = rodrigues_from_rotation(&r)?;
        // Either sign is the same rotation; the canonical one has x ≥ 0.
        assert!((back + axis * PI).norm() < 1e-14, "{back:?}");
        Ok(())
    }

    #[test]
    fn near_half_turn_keeps_its_sign() -> Result<(), GeometryError> {
        let axis = Vector3::new(-2.0, 3.0, 6.0) / 7.0;
        for delta in [1e-3, 1e-6, 1e-9] {
            let rvec = axis * (PI - delta);
            let back = rodrigues_from_rotation(&rotation_from_rodrigues(&rvec))?;
            assert!((back - rvec).norm() < 1e-14, "{delta}: {back:?}");
        }
        Ok(())
    }

    #[test]
    fn non_orthogonal_matrix_is_projected() -> Result<(), GeometryError> {
        let rvec = Vector3::new(0.2, 0.1, -0.4);
        let mut r = rotation_from_rodrigues(&rvec);
        r[(0, 1)] += 1e-4;
        let back = rodrigues_from_rotation(&r)?;
        assert!((back - rvec).norm() < 1e-4, "{back:?}");
        Ok(())
    }

    #[test]
    fn bad_matrices_are_errors() {
        assert!(matches!(
            rodrigues_from_rotation(&Matrix3::from_element(f64::NAN)),
            Err(GeometryError::NotFinite { .. })
        ));
        let mut big = Matrix3::identity();
        big[(1, 2)] = 101.0;
        assert!(matches!(
            rodrigues_from_rotation(&big),
            Err(GeometryError::EntryOutOfRange { row: 1, col: 2, .. })
        ));
        let reflection = Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, -1.0));
        assert!(matches!(
            rodrigues_from_rotation(&reflection),
            Err(GeometryError::NotARotation { .. })
        ));
        assert!(matches!(
            rodrigues_from_rotation(&Matrix3::zeros()),
            Err(GeometryError::NotARotation { .. })
        ));
        assert!(try_rotation_from_rodrigues(&Vector3::new(f64::INFINITY, 0.0, 0.0)).is_err());
    }

    #[test]
    fn euler_matches_elementary_rotations() {
        let e = EulerAngles {
            roll: 0.3,
            pitch: -0.2,
            yaw: 1.1,
        };
        let want = rot_z(e.yaw) * rot_y(e.pitch) * rot_x(e.roll);
        assert!((rotation_from_euler(&e) - want).amax() < 1e-15);
        let back = euler_from_rotation(&want);
        assert!((back.roll - e.roll).abs() < 1e-15);
        assert!((back.pitch - e.pitch).abs() < 1e-15);
        assert!((back.yaw - e.yaw).abs() < 1e-15);
    }

    #[test]
    fn gimbal_lock_sets_yaw_to_zero_and_keeps_the_rotation() {
        for pitch in [FRAC_PI_2, -FRAC_PI_2] {
            let r = rot_z(0.7) * rot_y(pitch) * rot_x(-0.4);
            let e = euler_from_rotation(&r);
            assert_eq!(e.yaw, 0.0);
            assert!((e.pitch - pitch).abs() < 1e-8);
            let back = rotation_from_euler(&e);
            assert!((back - r).amax() < 1e-15, "{e:?}");
            let expected_roll = if pitch > 0.0 { -0.4 - 0.7 } else { -0.4 + 0.7 };
            assert!((e.roll - expected_roll).abs() < 1e-15, "{e:?}");
        }
    }

    #[test]
    fn near_gimbal_lock_reconstructs_accurately() {
        let r = rot_z(0.7) * rot_y(FRAC_PI_2 - 1e-9) * rot_x(-0.4);
        let e = euler_from_rotation(&r);
        assert!((rotation_from_euler(&e) - r).amax() < 1e-15, "{e:?}");
    }

    use crate::test_strategies::unit_axis;

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn rodrigues_round_trip(axis in unit_axis(), theta in 0.0..PI) {
            let rvec = axis * theta;
            let back = rodrigues_from_rotation(&rotation_from_rodrigues(&rvec)).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((back - rvec).norm() < 1e-13, "{:?} vs {:?}", back, rvec);
        }

        #[test]
        fn rodrigues_round_trip_tiny_angles(axis in unit_axis(), exponent in -14.0..-2.0f64) {
            let rvec = axis * 10f64.powf(exponent);
            let back = rodrigues_from_rotation(&rotation_from_rodrigues(&rvec)).map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((back - rvec).norm() <= 1e-15 * rvec.norm(), "{:?} vs {:?}", back, rvec);
        }

        #[test]
        fn euler_round_trip(roll in -3.1..3.1f64, pitch in -1.5..1.5f64, yaw in -3.1..3.1f64) {
            let e = EulerAngles { roll, pitch, yaw };
            let r = rotation_from_euler(&e);
            let back = euler_from_rotation(&r);
            // The original system's formulas, which the stable roll equals away from lock.
            prop_assert!((back.roll - r[(2, 1)].atan2(r[(2, 2)])).abs() < 1e-12);
            prop_assert!((back.roll - roll).abs() < 1e-12);
            prop_assert!((back.pitch - pitch).abs() < 1e-12);
            prop_assert!((back.yaw - yaw).abs() < 1e-12);
        }
    }
}
