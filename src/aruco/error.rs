//! Errors of the marker stage.

use std::path::PathBuf;
use thiserror::Error;

/// A dictionary that cannot be loaded or a marker that cannot be drawn.
#[derive(Debug, Error)]
pub enum DictionaryError {
    /// No predefined dictionary has this name.
    #[error("unknown dictionary '{name}' (valid names: {valid})")]
    UnknownName {
        /// The name given.
        name: String,
        /// The predefined names, comma separated.
        valid: String,
    },
    /// The dictionary file cannot be read.
    #[error("cannot read dictionary file {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The dictionary file is not YAML, or not a map of `key: value` fields.
    #[error("{path}: {message}")]
    Parse {
        /// The file (or `<text>`).
        path: PathBuf,
        /// What is wrong, with the line and column for a YAML syntax error.
        message: String,
    },
    /// A required field of the dictionary YAML is missing.
    #[error("{path}: missing field '{field}'")]
    MissingField {
        /// The file.
        path: PathBuf,
        /// The field name, e.g. `nmarkers` or `marker_3`.
        field: String,
    },
    /// A numeric field does not hold a non-negative integer.
    #[error("{path}: field '{field}' must be a non-negative integer, found '{value}'")]
    BadNumber {
        /// The file.
        path: PathBuf,
        /// The field name.
        field: String,
        /// The value found.
        value: String,
    },
    /// A marker's bit string does not have marker_size² characters.
    #[error("{path}: field '{field}' has {found} bits, a {marker_size}x{marker_size} marker needs {expected}")]
    BitStringLength {
        /// The file.
        path: PathBuf,
        /// The field name (`marker_<id>`).
        field: String,
        /// Cells per side.
        marker_size: usize,
        /// marker_size².
        expected: usize,
        /// Characters found.
        found: usize,
    },
    /// A marker's bit string holds a character other than `0` and `1`.
    #[error("{path}: field '{field}' has the character '{character}'; bits are '0' (black) or '1' (white)")]
    BitStringChar {
        /// The file.
        path: PathBuf,
        /// The field name (`marker_<id>`).
        field: String,
        /// The first bad character.
        character: char,
    },
    /// A marker's bits are not a string (a list, a map, a negative number).
    #[error("{path}: field '{field}' must be a string of '0' and '1' bits, found {found}")]
    BitStringNotText {
        /// The file.
        path: PathBuf,
        /// The field name (`marker_<id>`).
        field: String,
        /// What it holds.
        found: String,
    },
    /// The marker size is outside what overcam supports (codes are stored in 64 bits).
    #[error("marker size {marker_size} cells per side is out of range {min}..={max}")]
    MarkerSizeOutOfRange {
        /// The size given.
        marker_size: usize,
        /// Smallest supported size.
        min: usize,
        /// Largest supported size (8x8 = 64 bits).
        max: usize,
    },
    /// The number of `marker_<i>` fields differs from `nmarkers`.
    #[error("{path}: nmarkers is {nmarkers} but the file has {found} marker_<i> fields")]
    MarkerCountMismatch {
        /// The file.
        path: PathBuf,
        /// The declared count.
        nmarkers: usize,
        /// The `marker_<i>` fields present.
        found: usize,
    },
    /// A dictionary file whose content is refused (the reason names no file by itself).
    #[error("{path}: {reason}")]
    InFile {
        /// The file.
        path: PathBuf,
        /// What is wrong with its content.
        reason: Box<DictionaryError>,
    },
    /// A dictionary needs at least one marker.
    #[error("dictionary '{name}' has no markers")]
    NoMarkers {
        /// The dictionary.
        name: String,
    },
    /// A marker id is not in the dictionary.
    #[error("marker id {id} is out of range: dictionary {dictionary} has {count} markers (ids 0..={last})")]
    IdOutOfRange {
        /// The id asked for.
        id: usize,
        /// The dictionary.
        dictionary: String,
        /// Its marker count.
        count: usize,
        /// The last valid id.
        last: usize,
    },
    /// The bit matrix given is not square.
    #[error("bit matrix is not square: row {row} has {found} cells, expected {expected}")]
    NotSquare {
        /// The first bad row.
        row: usize,
        /// Cells in that row.
        found: usize,
        /// Number of rows.
        expected: usize,
    },
    /// A bit matrix of one size compared with a dictionary of another.
    #[error("bit matrix is {found}x{found} cells but dictionary {dictionary} has {expected}x{expected} markers")]
    SizeMismatch {
        /// The dictionary.
        dictionary: String,
        /// Its cells per side.
        expected: usize,
        /// Cells per side of the matrix given.
        found: usize,
    },
    /// A built-in table failed to parse (a bug in overcam, caught by its tests).
    #[error("built-in dictionary {name} is corrupt: {reason}")]
    CorruptBuiltin {
        /// The dictionary.
        name: String,
        /// What is wrong.
        reason: String,
    },
    /// A marker image cannot be drawn at this size.
    #[error("marker image of {side_pixels} pixels is too small: {cells} cells (marker plus border) need at least {cells} pixels")]
    SideTooSmall {
        /// Side asked for, pixels.
        side_pixels: u32,
        /// Cells per side including the border.
        cells: u32,
    },
    /// The black border must be at least one cell wide (OpenCV asserts this too).
    #[error("border of {border_bits} cells: the black border must be at least 1 cell")]
    BorderTooThin {
        /// Border width given, cells.
        border_bits: u32,
    },
    /// A printed size must be a positive finite number of millimetres.
    #[error("marker side {side_mm} mm: must be a positive finite length")]
    BadSideMm {
        /// Side given, millimetres.
        side_mm: f64,
    },
}

/// Why the detector cannot be built or cannot run.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum DetectError {
    /// A detector parameter is outside the range OpenCV accepts (or is not finite).
    #[error("detector parameter {name} = {value} is invalid: {expected}")]
    BadParameter {
        /// OpenCV's camelCase name of the parameter.
        name: &'static str,
        /// The value given.
        value: String,
        /// The accepted range.
        expected: &'static str,
    },
    /// ArUco3 detection (`useAruco3Detection`) is not implemented by overcam.
    #[error("useAruco3Detection is not supported by overcam's detector; set it to false")]
    Aruco3Unsupported,
    /// The canonical image would be unreasonably large.
    #[error("canonical image of {side} pixels per side ({cells} cells x {cell_size} px) exceeds the {max} px limit")]
    CanonicalTooLarge {
        /// (markerSize + 2·borderBits)·pixelPerCell.
        side: usize,
        /// Cells per side including the border.
        cells: usize,
        /// perspectiveRemovePixelPerCell.
        cell_size: usize,
        /// The limit, pixels.
        max: usize,
    },
    /// The image has no pixels (OpenCV asserts `!image.empty()`).
    #[error("image is {width}x{height}: nothing to detect in")]
    EmptyImage {
        /// Width, pixels.
        width: u32,
        /// Height, pixels.
        height: u32,
    },
}
