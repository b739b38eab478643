//! Rotations and rigid transforms, the geometry every stage above shares: Rodrigues vectors
//! (OpenCV's `Rodrigues`, both ways, with the Jacobian), Euler angles, [`Se3`], and the floor's
//! planar poses ([`Pose2`], [`wrap_angle`]).
//!
//! The bottom layer with `imgproc`: it names no other module of the crate.

mod error;
mod planar;
mod rigid;
mod rotation;

pub use error::GeometryError;
pub use planar::{wrap_angle, Pose2};
pub use rigid::Se3;
pub(crate) use rotation::rodrigues_derivatives;
pub use rotation::{
    euler_from_rotation, rodrigues_from_rotation, rotation_from_euler, rotation_from_rodrigues,
    rotation_from_rodrigues_with_jacobian, try_rotation_from_rodrigues, EulerAngles,
    RodriguesJacobian, GIMBAL_LOCK_COS, ROTATION_ENTRY_LIMIT, SERIES_THETA,
};
