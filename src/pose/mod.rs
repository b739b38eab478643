//! Marker and planar-target pose (IPPE with
//! Levenberg–Marquardt refinement).

mod error;
mod ippe;
mod marker;
mod refine;

pub use error::PoseError;
pub use ippe::{
    rotation_of, solve_planar, solve_square, PosePair, PoseSolution, COLLINEAR_RATIO,
    EDGE_ON_AREA_REL, IPPE_SMALL, MIRROR_MIN_RAD, NON_CONVEX_FIT_PX, NON_CONVEX_STARTS,
    REPEATED_REL, ROT2VEC_MIN_SIN,
};
pub use marker::{marker_object_points, MarkerLengths};
pub use refine::{refine_pair, refine_pose_lm, RefineCriteria, RefinedPose};
// The rotations and rigid transforms live in `geometry` (below `camera`, which needs them);
// re-exported here, where pose users look for them.
pub use crate::geometry::{
    euler_from_rotation, rodrigues_from_rotation, rotation_from_euler, rotation_from_rodrigues,
    rotation_from_rodrigues_with_jacobian, try_rotation_from_rodrigues, EulerAngles, GeometryError,
    RodriguesJacobian, Se3, GIMBAL_LOCK_COS, ROTATION_ENTRY_LIMIT, SERIES_THETA,
};
