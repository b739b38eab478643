//! Errors of the localization stage.

use crate::aruco::DetectError;
use crate::pose::PoseError;
use thiserror::Error;

/// A localizer that cannot be built or a frame that cannot be processed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum LocalizeError {
    /// The detector failed on the frame.
    #[error(transparent)]
    Detect(#[from] DetectError),
    /// A pose could not be computed.
    #[error(transparent)]
    Pose(#[from] PoseError),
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
}
