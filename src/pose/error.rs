//! Errors of the pose stage.

use thiserror::Error;

/// A rotation or pose that cannot be computed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PoseError {
    /// An input value was NaN or infinite.
    #[error("{what} contains a value that is not finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
    },
}
