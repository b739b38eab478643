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

use super::LocalizeError;
use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// A planar pose: position (metres) and heading (radians, counter-clockwise positive).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Pose2 {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// Heading, radians.
    pub yaw: f64,
}

impl Pose2 {
    /// A pose from its parts (metres, metres, radians).
    pub fn new(x: f64, y: f64, yaw: f64) -> Self {
        Self { x, y, yaw }
    }

    /// The position as a vector (metres).
    pub fn position(&self) -> Vector2<f64> {
        Vector2::new(self.x, self.y)
    }

    fn check(&self, what: &'static str) -> Result<(), LocalizeError> {
        if self.x.is_finite() && self.y.is_finite() && self.yaw.is_finite() {
            Ok(())
        } else {
            Err(LocalizeError::NotFinite { what })
        }
    }
}

/// Wraps an angle to `(−π, π]` (radians).
pub fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(2.0 * PI);
    if w > PI {
        w - 2.0 * PI
    } else {
        w
    }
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
    /// [`LocalizeError::NotFinite`] for a NaN or infinite input.
    pub fn from_pair(world: Pose2, odom: Pose2) -> Result<Self, LocalizeError> {
        world.check("world pose")?;
        odom.check("odometry pose")?;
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
    pub fn to_world(&self, odom: Pose2) -> Pose2 {
        let p = rotation2(self.r) * odom.position() + self.vd;
        Pose2::new(p.x, p.y, wrap_angle(odom.yaw + self.r))
    }

    /// A world pose in the odometry frame: `S(W→C)·(world − Vd)`, `θc = θw − r`.
    pub fn to_odom(&self, world: Pose2) -> Pose2 {
        let p = rotation2(self.r).transpose() * (world.position() - self.vd);
        Pose2::new(p.x, p.y, wrap_angle(world.yaw - self.r))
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
    use std::f64::consts::{FRAC_1_SQRT_2, FRAC_PI_4};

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
        let w = conv.to_world(odom);
        assert!((w.x - world.x).abs() < EPS && (w.y - world.y).abs() < EPS);
        assert!(wrap_angle(w.yaw - world.yaw).abs() < EPS);
        let o = conv.to_odom(world);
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
            let (a, b) = (conv.to_world(start), conv.to_world(moved));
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
            let q = conv.to_odom(conv.to_world(p));
            assert!((q.position() - p.position()).norm() < 1e-12);
            assert!(wrap_angle(q.yaw - p.yaw).abs() < 1e-12);
            let q = conv.to_world(conv.to_odom(p));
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
}
