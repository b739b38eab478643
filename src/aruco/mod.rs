//! ArUco markers: dictionaries, identification and printable marker images.

mod dictionary;
mod error;
mod marker_image;

pub use dictionary::{Dictionary, Identified, MarkerBits, MAX_MARKER_SIZE, MIN_MARKER_SIZE};
pub use error::DictionaryError;
pub use marker_image::{marker_image, marker_svg, DEFAULT_QUIET_ZONE_CELLS};
