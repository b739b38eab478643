//! ArUco markers: dictionaries ([`Dictionary`]: OpenCV's predefined ones and custom YAML),
//! identification, printable marker images ([`marker_image`], [`marker_svg`]), and the detector
//! ([`Detector`]: grey image → candidates → decoded, refined markers) with its parameters
//! ([`DetectorParameters`], OpenCV's YAML files included). [`DictionarySearch`] finds which
//! dictionary a set of photos uses. Boards of markers: [`CharucoBoard`] (found by
//! [`CharucoDetector`]) and [`GridBoard`], described in files by [`BoardSpec`].

pub(crate) mod bits;
mod board;
mod board_file;
mod board_guess;
mod board_pose;
pub(crate) mod candidates;
mod charuco;
mod charuco_accurate;
mod detector;
mod dictionary;
mod dictionary_search;
mod error;
mod marker_image;
mod pair;
mod params;
pub(crate) mod refine;
mod split;
mod types;
pub mod verify;

pub use board::{
    chessboard_image, chessboard_svg, BoardError, CharucoBoard, GridBoard, MatchedPoints,
};
pub use board_file::{Board, BoardFileError, BoardSpec, MAX_BOARD_FILE_BYTES};
pub use board_guess::{
    guess_board, round_ratio, BoardCandidate, BoardGuess, GuessError, GuessedBoard,
    MIN_GUESS_MARKERS,
};
pub use board_pose::MIN_BOARD_POSE_POINTS;
pub use charuco::{CharucoDetection, CharucoDetector, CharucoParameters};
pub use detector::{validate as validate_parameters, Detector, MAX_CANONICAL_SIDE};
pub use dictionary::{
    Dictionary, Identified, MarkerBits, MAX_DICTIONARY_FILE_BYTES, MAX_MARKER_SIZE, MIN_MARKER_SIZE,
};
pub use dictionary_search::{DictionarySearch, DictionarySearchError, DictionaryTally};
pub use error::{DetectError, DictionaryError};
pub use marker_image::{marker_image, marker_svg, DEFAULT_QUIET_ZONE_CELLS};
pub use params::{CornerRefine, DetectorParameters, ParamsFileError, MAX_PARAMS_FILE_BYTES};
pub use types::{Candidate, CandidateGroup, Detection, Marker};
// The generic image operations the detector is built on live in `imgproc`; the grey
// conversion of colour photos and the contour pixel of [`Candidate`] are re-exported here.
pub use crate::imgproc::{gray_from_rgb, Pixel};
