//! Conversion between a robot's odometry frame and the world frame, the original study's
//! method: from one simultaneous pair of poses (world pose from the camera, odometry pose from
//! the robot) compute the rotation difference `r = θw − θc`, the change-of-basis matrices
//! `S(C→W)` and `S(W→C)` and the origin difference vector `Vd = Vw − S(C→W)·Vc`; then
//!
//! - world = S(C→W)·odom + Vd, θw = θc + r;
//! - odom = S(W→C)·(world − Vd), θc = θw − r.
//!
//! **The sign of S.** The paper prints `S(C→W) = [[cos r, sin r, 0], [−sin r, cos r, 0],
//! [0, 0, 1]]`, the rotation by `−r`. That contradicts its own heading rule `θw = θc + r`: a
//! robot driving straight along its odometry heading θc would move in the world along
//! `θc − r` while its heading says `θc + r`. overcam uses the rotation by `+r`,
//! `S(C→W) = [[cos r, −sin r, 0], [sin r, cos r, 0], [0, 0, 1]]`, and `S(W→C)` its transpose,
//! so positions and headings agree. The paper's own worked example (the vector
//! `[1/√2, 1/√2]` is `[0, 1]` in a frame rotated by 45°) holds with this choice, as the tests
//! check.
//!
//! **Bounds.** Every pose given to the conversion must be finite with |x|, |y| at most
//! [`MAX_POSITION_M`] (1000 km) and |yaw| at most [`MAX_YAW_RAD`] (10⁶ rad, about 159 000
//! turns, for odometry that reports its heading unwrapped); anything else is refused with
//! [`LocalizeError::PoseOutOfRange`]. Within them an f64 still resolves 10⁻¹⁰ m and 10⁻¹⁰ rad,
//! so no answer loses precision that matters; beyond them the answer is wrong without looking
//! wrong: a yaw of 10³⁰⁰ wraps to an arbitrary angle (its f64 spacing is 10²⁸⁴ rad), and an x of
//! 10³⁰⁸ overflows to infinity in the rotation.

use super::LocalizeError;
pub use crate::geometry::{wrap_angle, Pose2};
use nalgebra::{Matrix3, Vector2, Vector3};

/// The largest |x| or |y| of a pose the conversion accepts, metres (1000 km: beyond any floor
/// or any odometry drift, and where an f64 still resolves 10⁻¹⁰ m).
pub const MAX_POSITION_M: f64 = 1e6;

/// The largest |yaw| of a pose the conversion accepts, radians (about 159 000 turns of
/// unwrapped heading; an f64 still resolves 10⁻¹⁰ rad there).
pub const MAX_YAW_RAD: f64 = 1e6;

/// Refuses a NaN, infinite or out-of-bounds field of `p` (see the module doc), naming it.
fn check(p: &Pose2, pose: &'static str) -> Result<(), LocalizeError> {
    for (field, value, limit, unit) in [
        ("x", p.x, MAX_POSITION_M, "m"),
        ("y", p.y, MAX_POSITION_M, "m"),
        ("yaw", p.yaw, MAX_YAW_RAD, "rad"),
    ] {
        if !value.is_finite() || value.abs() > limit {
            return Err(LocalizeError::PoseOutOfRange {
                pose,
                field,
                value,
                limit,
                unit,
            });
        }
    }
    Ok(())
}

/// The odometry ↔ world conversion computed from one simultaneous pose pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OdometryConversion {
    /// Rotation difference `r = θw − θc`, radians, wrapped to `(−π, π]`.
    pub r: f64,
    /// Origin difference vector `Vd = Vw − S(C→W)·Vc` (metres): the odometry origin in world
    /// coordinates.
    pub vd: Vector2<f64>,
}

impl OdometryConversion {
    /// The conversion from a world pose (camera) and the odometry pose taken at the same
    /// instant.
    ///
    /// # Errors
    /// [`LocalizeError::PoseOutOfRange`] for a NaN, infinite or out-of-bounds field of either
    /// pose (see the module doc).
    pub fn from_pair(world: Pose2, odom: Pose2) -> Result<Self, LocalizeError> {
        check(&world, "world pose")?;
        check(&odom, "odometry pose")?;
        let r = wrap_angle(world.yaw - odom.yaw);
        let s = rotation2(r);
        Ok(Self {
            r,
            vd: world.position() - s * odom.position(),
        })
    }

    /// `S(C→W)`, the change of basis from odometry to world coordinates (rotation by `+r`;
    /// see the module doc for why not the paper's printed matrix).
    pub fn s_c2w(&self) -> Matrix3<f64> {
        let (s, c) = self.r.sin_cos();
        Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    }

    /// `S(W→C)`, the inverse (transpose) of [`Self::s_c2w`].
    pub fn s_w2c(&self) -> Matrix3<f64> {
        self.s_c2w().transpose()
    }

    /// `Vd` as the paper's 3-vector (z = 0: both frames lie on the floor).
    pub fn vd3(&self) -> Vector3<f64> {
        Vector3::new(self.vd.x, self.vd.y, 0.0)
    }

    /// An odometry pose in the world frame: `S(C→W)·odom + Vd`, `θw = θc + r`.
    ///
    /// # Errors
    /// [`LocalizeError::PoseOutOfRange`] for an odometry pose out of bounds (see the module
    /// doc), [`LocalizeError::NotFinite`] for a conversion with a NaN or infinite field.
    pub fn to_world(&self, odom: Pose2) -> Result<Pose2, LocalizeError> {
        self.check()?;
        check(&odom, "odometry pose")?;
        let p = rotation2(self.r) * odom.position() + self.vd;
        Ok(Pose2::new(p.x, p.y, wrap_angle(odom.yaw + self.r)))
    }

    /// A world pose in the odometry frame: `S(W→C)·(world − Vd)`, `θc = θw − r`.
    ///
    /// # Errors
    /// As [`Self::to_world`], for the world pose.
    pub fn to_odom(&self, world: Pose2) -> Result<Pose2, LocalizeError> {
        self.check()?;
        check(&world, "world pose")?;
        let p = rotation2(self.r).transpose() * (world.position() - self.vd);
        Ok(Pose2::new(p.x, p.y, wrap_angle(world.yaw - self.r)))
    }

    /// Refuses a conversion built by hand with a NaN or infinite `r` or `Vd`.
    fn check(&self) -> Result<(), LocalizeError> {
        if self.r.is_finite() && self.vd.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(LocalizeError::NotFinite {
                what: "the conversion (r, Vd)",
            })
        }
    }

    /// A direction (unit-free vector) in odometry coordinates expressed in world coordinates.
    pub fn direction_to_world(&self, v: Vector2<f64>) -> Vector2<f64> {
        rotation2(self.r) * v
    }
}

fn rotation2(r: f64) -> nalgebra::Matrix2<f64> {
    let (s, c) = r.sin_cos();
    nalgebra::Matrix2::new(c, -s, s, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_4, PI};

    const EPS: f64 = 1e-12;

    #[test]
    fn papers_example_a_diagonal_vector_is_the_y_axis_in_a_frame_rotated_by_45_degrees() {
        let conv = OdometryConversion {
            r: FRAC_PI_4,
            vd: Vector2::zeros(),
        };
        let w = conv.s_c2w() * Vector3::new(FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0);
        assert!((w - Vector3::new(0.0, 1.0, 0.0)).norm() < EPS, "{w}");
        let back = conv.s_w2c() * w;
        assert!((back - Vector3::new(FRAC_1_SQRT_2, FRAC_1_SQRT_2, 0.0)).norm() < EPS);
    }

    #[test]
    fn the_pair_itself_converts_exactly() {
        let world = Pose2::new(0.31, -0.12, 2.9);
        let odom = Pose2::new(-0.05, 0.4, -1.7);
        let conv = OdometryConversion::from_pair(world, odom).unwrap();
        let w = conv.to_world(odom).unwrap();
        assert!((w.x - world.x).abs() < EPS && (w.y - world.y).abs() < EPS);
        assert!(wrap_angle(w.yaw - world.yaw).abs() < EPS);
        let o = conv.to_odom(world).unwrap();
        assert!((o.x - odom.x).abs() < EPS && (o.y - odom.y).abs() < EPS);
        assert!(wrap_angle(o.yaw - odom.yaw).abs() < EPS);
    }

    #[test]
    fn driving_along_the_odometry_heading_moves_along_the_world_heading() {
        // The property the paper's printed matrix breaks: positions and headings agree.
        for (wy, oy) in [(0.3, 1.2), (-2.0, 2.5), (3.0, -3.0), (0.0, 0.0)] {
            let conv =
                OdometryConversion::from_pair(Pose2::new(1.0, 2.0, wy), Pose2::new(0.5, -0.2, oy))
                    .unwrap();
            let start = Pose2::new(0.1, 0.2, 0.7);
            let d = 0.25;
            let moved = Pose2::new(
                start.x + d * start.yaw.cos(),
                start.y + d * start.yaw.sin(),
                start.yaw,
            );
            let (a, b) = (conv.to_world(start).unwrap(), conv.to_world(moved).unwrap());
            let dir = (b.position() - a.position()) / d;
            let heading = Vector2::new(a.yaw.cos(), a.yaw.sin());
            assert!((dir - heading).norm() < EPS, "{dir} vs {heading}");
            assert!(wrap_angle(a.yaw - (start.yaw + conv.r)).abs() < EPS);
        }
    }

    #[test]
    fn the_papers_printed_matrix_would_disagree_with_its_heading_rule() {
        let r = 0.8_f64;
        let (s, c) = r.sin_cos();
        let printed = Matrix3::new(c, s, 0.0, -s, c, 0.0, 0.0, 0.0, 1.0);
        let conv = OdometryConversion {
            r,
            vd: Vector2::zeros(),
        };
        let forward = Vector3::new(1.0, 0.0, 0.0); // odometry heading 0
        let expected = Vector3::new(r.cos(), r.sin(), 0.0); // world heading 0 + r
        assert!((conv.s_c2w() * forward - expected).norm() < EPS);
        assert!((printed * forward - expected).norm() > 0.5);
    }

    #[test]
    fn round_trips_both_ways() {
        let mut seed = 0x1234_5678_u64;
        let mut next = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        };
        for _ in 0..1000 {
            let conv = OdometryConversion::from_pair(
                Pose2::new(next() * 3.0, next() * 3.0, next() * PI),
                Pose2::new(next() * 3.0, next() * 3.0, next() * PI),
            )
            .unwrap();
            let p = Pose2::new(next() * 5.0, next() * 5.0, next() * PI);
            let q = conv.to_odom(conv.to_world(p).unwrap()).unwrap();
            assert!((q.position() - p.position()).norm() < 1e-12);
            assert!(wrap_angle(q.yaw - p.yaw).abs() < 1e-12);
            let q = conv.to_world(conv.to_odom(p).unwrap()).unwrap();
            assert!((q.position() - p.position()).norm() < 1e-12);
            assert!(wrap_angle(q.yaw - p.yaw).abs() < 1e-12);
        }
    }

    #[test]
    fn rotation_difference_is_wrapped_and_non_finite_input_is_rejected() {
        let conv =
            OdometryConversion::from_pair(Pose2::new(0.0, 0.0, 3.0), Pose2::new(0.0, 0.0, -3.0))
                .unwrap();
        assert!((conv.r - (6.0 - 2.0 * PI)).abs() < EPS);
        assert!(
            OdometryConversion::from_pair(Pose2::new(f64::NAN, 0.0, 0.0), Pose2::default())
                .is_err()
        );
        assert!(OdometryConversion::from_pair(
            Pose2::default(),
            Pose2::new(0.0, f64::INFINITY, 0.0)
        )
        .is_err());
    }

    #[test]
    fn absurd_poses_are_refused_by_name_in_every_call() {
        let conv =
            OdometryConversion::from_pair(Pose2::new(1.0, 2.0, 0.5), Pose2::default()).unwrap();
        let absurd = [
            (Pose2::new(1e308, 0.0, 0.0), "x", "m"),
            (Pose2::new(0.0, -1e7, 0.0), "y", "m"),
            (Pose2::new(0.0, 0.0, 1e300), "yaw", "rad"),
            (Pose2::new(0.0, 0.0, f64::NAN), "yaw", "rad"),
            (Pose2::new(f64::NEG_INFINITY, 0.0, 0.0), "x", "m"),
        ];
        for (pose, field, unit) in absurd {
            let errors = [
                OdometryConversion::from_pair(Pose2::default(), pose).map(|c| c.r),
                OdometryConversion::from_pair(pose, Pose2::default()).map(|c| c.r),
                conv.to_world(pose).map(|p| p.x),
                conv.to_odom(pose).map(|p| p.x),
            ];
            for result in errors {
                match result {
                    Err(LocalizeError::PoseOutOfRange {
                        field: f, unit: u, ..
                    }) => assert_eq!((f, u), (field, unit), "{pose:?}"),
                    other => panic!("{pose:?}: {other:?}"),
                }
            }
        }
        let message = conv.to_world(absurd[0].0).unwrap_err().to_string();
        assert_eq!(
            message,
            "odometry pose x = 1e308 is not usable: it must be finite and at most 1e6 m in \
             magnitude"
        );
        // The bounds themselves are accepted, and so is an unwrapped heading of many turns.
        let edge = Pose2::new(MAX_POSITION_M, -MAX_POSITION_M, -MAX_YAW_RAD);
        assert!(conv.to_world(edge).is_ok() && conv.to_odom(edge).is_ok());
        let turned = conv
            .to_world(Pose2::new(0.0, 0.0, 0.3 + 2000.0 * PI))
            .unwrap();
        assert!((turned.yaw - 0.8).abs() < 1e-9, "{turned:?}");
        // A conversion made by hand with a NaN is refused too.
        let bad = OdometryConversion {
            r: f64::NAN,
            vd: Vector2::zeros(),
        };
        assert!(matches!(
            bad.to_world(Pose2::default()),
            Err(LocalizeError::NotFinite { .. })
        ));
    }
}
