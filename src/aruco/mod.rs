//! ArUco markers: dictionaries, identification, printable marker images, and the detector
//! ([`Detector`]: grey image → candidate tree in [`find_candidates`], decoding in [`bits`], refinement in [`refine`]) with its
//! parameters (OpenCV's YAML files included).

pub mod bits;
mod candidates;
mod detector;
mod dictionary;
mod dictionary_search;
mod error;
mod marker_image;
mod pair;
mod params;
pub mod refine;
mod split;
mod types;
pub mod verify;

pub use candidates::{find_candidates, find_candidates_with, threshold_windows, CandidateScratch};
pub use detector::{validate as validate_parameters, Detector, MAX_CANONICAL_SIDE};
pub use dictionary::{
    Dictionary, Identified, MarkerBits, MAX_DICTIONARY_FILE_BYTES, MAX_MARKER_SIZE, MIN_MARKER_SIZE,
};
pub use dictionary_search::{DictionarySearch, DictionarySearchError, DictionaryTally};
pub use error::{DetectError, DictionaryError};
pub use marker_image::{marker_image, marker_svg, DEFAULT_QUIET_ZONE_CELLS};
pub use params::{CornerRefine, DetectorParameters, ParamsFileError, MAX_PARAMS_FILE_BYTES};
pub use types::{Candidate, CandidateGroup, Detection, Marker};
// The generic image operations the detector is built on live in `imgproc`; re-exported here,
// where detector users and the parity tests look for them.
pub use crate::imgproc::{
    adaptive_threshold_mean_inv, adaptive_threshold_mean_inv_with, approx_poly_dp_closed,
    approx_poly_dp_closed_into, effective_window, find_contours, for_each_contour, gray_from_rgb,
    is_contour_convex, ApproxScratch, ContourScratch, Pixel, ThresholdScratch,
    MAX_THRESHOLD_WINDOW,
};
