//! Rotations (Rodrigues, Euler angles) and rigid transforms.

mod error;
mod rigid;
mod rotation;

pub use error::PoseError;
pub use rigid::Se3;
pub(crate) use rotation::rodrigues_derivatives;
pub use rotation::{
    euler_from_rotation, rodrigues_from_rotation, rotation_from_euler, rotation_from_rodrigues,
    rotation_from_rodrigues_with_jacobian, try_rotation_from_rodrigues, EulerAngles,
    RodriguesJacobian, GIMBAL_LOCK_COS, ROTATION_ENTRY_LIMIT, SERIES_THETA,
};
