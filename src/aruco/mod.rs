//! ArUco markers: dictionaries, identification, printable marker images, the detector's
//! shared types and parameters, and its first stage (grey image → candidate tree).

mod candidates;
mod contours;
mod dictionary;
mod error;
mod gray;
mod marker_image;
mod params;
mod polygon;
mod threshold;
mod types;

pub use candidates::{find_candidates, threshold_windows, CandidateScratch};
pub use contours::{find_contours, for_each_contour, ContourScratch};
pub use dictionary::{Dictionary, Identified, MarkerBits, MAX_MARKER_SIZE, MIN_MARKER_SIZE};
pub use error::DictionaryError;
pub use gray::gray_from_rgb;
pub use marker_image::{marker_image, marker_svg, DEFAULT_QUIET_ZONE_CELLS};
pub use params::{CornerRefine, DetectorParameters};
pub use polygon::{
    approx_poly_dp_closed, approx_poly_dp_closed_into, is_contour_convex, ApproxScratch,
};
pub use threshold::{
    adaptive_threshold_mean_inv, adaptive_threshold_mean_inv_with, effective_window,
    ThresholdScratch, MAX_THRESHOLD_WINDOW,
};
pub use types::{Candidate, CandidateGroup, Detection, Marker, Pixel};
