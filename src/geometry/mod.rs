//! Rotations and rigid transforms, the geometry every stage above shares: Rodrigues vectors
//! (OpenCV's `Rodrigues`, both ways, with the Jacobian), Euler angles, and [`Se3`].
//!
//! The bottom layer with `imgproc`: it names no other module of the crate.

mod error;
mod rigid;
mod rotation;

pub use error::GeometryError;
pub use rigid::Se3;
pub(crate) use rotation::rodrigues_derivatives;
pub use rotation::{
    euler_from_rotation, rodrigues_from_rotation, rotation_from_euler, rotation_from_rodrigues,
    rotation_from_rodrigues_with_jacobian, try_rotation_from_rodrigues, EulerAngles,
    RodriguesJacobian, GIMBAL_LOCK_COS, ROTATION_ENTRY_LIMIT, SERIES_THETA,
};
