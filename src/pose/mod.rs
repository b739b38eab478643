//! Rotations (Rodrigues, Euler angles) and rigid transforms.

mod error;

pub use error::PoseError;
