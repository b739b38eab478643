//! Errors of the marker stage.

use thiserror::Error;

/// A dictionary that cannot be loaded or a marker that cannot be drawn.
#[derive(Debug, Error)]
pub enum DictionaryError {
    /// No predefined dictionary has this name.
    #[error("unknown dictionary '{name}'")]
    UnknownName {
        /// The name given.
        name: String,
    },
}
