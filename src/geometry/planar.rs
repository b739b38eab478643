//! Planar poses on the floor: position in metres, heading in radians counter-clockwise positive
//! (the world frame's z is up), and angle wrapping. The odometry conversion and the tracker
//! above use them; the bounds a pose must meet there are theirs (`localize::odometry`).

use nalgebra::Vector2;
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
