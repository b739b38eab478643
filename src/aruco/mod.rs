//! ArUco markers: dictionaries, identification, printable marker images, and the detector's
//! shared types and parameters.

pub mod bits;
mod detector;
mod dictionary;
mod error;
mod marker_image;
mod params;
pub mod refine;
mod types;

pub use detector::{validate as validate_parameters, Detector, MAX_CANONICAL_SIDE};
pub use dictionary::{Dictionary, Identified, MarkerBits, MAX_MARKER_SIZE, MIN_MARKER_SIZE};
pub use error::{DetectError, DictionaryError};
pub use marker_image::{marker_image, marker_svg, DEFAULT_QUIET_ZONE_CELLS};
pub use params::{CornerRefine, DetectorParameters, ParamsFileError};
pub use types::{Candidate, CandidateGroup, Detection, Marker, Pixel};
