//! Errors of the localization stage.

use crate::aruco::DetectError;
use crate::pose::PoseError;
use thiserror::Error;

/// A number for a message: exponent form when large or tiny (`1e308`, not 309 digits).
fn short_number(v: f64) -> String {
    if v != 0.0 && v.is_finite() && !(1e-3..1e6).contains(&v.abs()) {
        format!("{v:e}")
    } else {
        format!("{v}")
    }
}

/// A localizer that cannot be built or a frame that cannot be processed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LocalizeError {
    /// The detector failed on the frame.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// A pose could not be computed.
    #[error(transparent)]
    Pose(#[from] PoseError),
    /// A rotation or rigid transform could not be computed.
    #[error(transparent)]
    Geometry(#[from] crate::geometry::GeometryError),
    /// A marker the configuration uses has no side length.
    #[error(
        "no marker length for id {id} (give --marker-length {id}=METRES or one length for all)"
    )]
    NoMarkerLength {
        /// The marker id.
        id: u32,
    },
    /// The configuration is inconsistent.
    #[error("bad localizer configuration: {0}")]
    BadConfig(String),
    /// A floor map is malformed.
    #[error("bad world map: {reason}")]
    BadMap {
        /// What is wrong.
        reason: String,
    },
    /// A floor map file cannot be read.
    #[error("cannot read world map {path}: {reason}")]
    MapFile {
        /// The file.
        path: String,
        /// The I/O error.
        reason: String,
    },
    /// An input value was NaN or infinite.
    #[error("{what} is not finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
    },
    /// A pose given to the odometry conversion is NaN, infinite or beyond the bounds of
    /// [`crate::localize::odometry`] ([`crate::localize::odometry::MAX_POSITION_M`],
    /// [`crate::localize::odometry::MAX_YAW_RAD`]), where the conversion's answer would be
    /// meaningless.
    #[error(
        "{pose} {field} = {} is not usable: it must be finite and at most {} {unit} in \
         magnitude",
        short_number(*value),
        short_number(*limit)
    )]
    PoseOutOfRange {
        /// Which pose ("odometry pose", "world pose").
        pose: &'static str,
        /// Which field: x, y or yaw.
        field: &'static str,
        /// The value given.
        value: f64,
        /// The bound on its magnitude.
        limit: f64,
        /// The unit of the value and the bound: m or rad.
        unit: &'static str,
    },
}
