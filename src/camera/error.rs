//! Errors of the camera stage.

use std::path::PathBuf;
use thiserror::Error;

/// A camera model that cannot be built or used.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum CameraError {
    /// A focal length was zero, negative or not finite.
    #[error("focal length {name} = {value} must be finite and positive (pixels)")]
    BadFocalLength {
        /// `fx` or `fy`.
        name: &'static str,
        /// The value given.
        value: f64,
    },
    /// An intrinsic or distortion value was NaN or infinite.
    #[error("{name} = {value} is not a finite number")]
    NotFinite {
        /// Which parameter.
        name: String,
        /// The value given.
        value: f64,
    },
    /// OpenCV's distortion vector has 0, 4, 5, 8, 12 or 14 coefficients.
    #[error("{count} distortion coefficients given; OpenCV's model takes 0, 4, 5, 8, 12 or 14 (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]])")]
    BadDistortionCount {
        /// The number given.
        count: usize,
    },
    /// An image size with a zero side.
    #[error("image size {width}x{height} has a zero side")]
    EmptyImageSize {
        /// Width in pixels.
        width: u32,
        /// Height in pixels.
        height: u32,
    },
    /// Two images (or an image and a map) whose sizes must agree do not.
    #[error("size mismatch: expected {expected}, got {actual}")]
    SizeMismatch {
        /// The size required.
        expected: ImageSize,
        /// The size given.
        actual: ImageSize,
    },
    /// A numeric parameter outside its allowed range.
    #[error("{name} = {value} must be {requirement}")]
    BadParameter {
        /// Which parameter.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// The distortion folds the image border so badly that no valid new camera matrix
    /// exists (OpenCV would return a non-positive or non-finite focal length).
    #[error("no valid new camera matrix: fx = {fx}, fy = {fy}, cx = {cx}, cy = {cy} (pixels); the distortion model is not invertible near the image border")]
    DegenerateNewCamera {
        /// Focal length x that came out (pixels).
        fx: f64,
        /// Focal length y (pixels).
        fy: f64,
        /// Principal point x (pixels).
        cx: f64,
        /// Principal point y (pixels).
        cy: f64,
    },
    /// A map plane whose length is not the number of pixels of its size.
    #[error("map plane has {actual} values; its size needs {expected}")]
    MapLength {
        /// width x height of the map.
        expected: usize,
        /// The length given.
        actual: usize,
    },
    /// An image too large for a remap table, whose offsets are 32-bit and whose fixed-point
    /// coordinates are 16-bit (OpenCV's limit too: sides below 32767 pixels).
    #[error("image size {size} is too large to remap (each side must be below 32767 pixels)")]
    ImageTooLarge {
        /// The size given.
        size: ImageSize,
    },
    /// A matrix that must be inverted is singular.
    #[error("{what} is singular and cannot be inverted")]
    Singular {
        /// Which matrix.
        what: &'static str,
    },
    /// An object point lies on or behind the camera's image plane (depth z ≤ 0 in the camera
    /// frame), where the pinhole projection divides by zero or mirrors the point (OpenCV's
    /// `projectPoints` divides anyway).
    #[error("object point {index} is at depth {depth} m in the camera frame; only points in front of the camera (depth > 0) can be projected")]
    PointBehindCamera {
        /// Index of the point in the input.
        index: usize,
        /// Its z coordinate in the camera frame (metres).
        depth: f64,
    },
    /// Fisheye coefficients whose θ_d(θ) stops rising so close to the optical axis that they
    /// cannot describe a lens (θ_d must grow with θ over the field).
    #[error("fisheye coefficients k1..k4 = {k:?} make theta_d stop rising at {max_theta_deg:.1} degrees from the axis; a lens model must be monotonic over at least 20 degrees")]
    FisheyeNotMonotonic {
        /// k1, k2, k3, k4.
        k: [f64; 4],
        /// Where θ_d(θ) stops rising (degrees).
        max_theta_deg: f64,
    },
    /// A fisheye camera given to a path that implements only the standard model.
    #[error("{what} supports only the standard (pinhole) camera model, not fisheye")]
    FisheyeUnsupported {
        /// The operation.
        what: &'static str,
    },
    /// An object point lies outside the field the fisheye model describes (its angle from the
    /// optical axis is beyond where θ_d(θ) stops rising).
    #[error("object point {index} is {theta_deg:.1} degrees from the optical axis, outside the fisheye model's field of {max_deg:.1} degrees")]
    PointOutsideField {
        /// Index of the point in the input.
        index: usize,
        /// Its angle from the optical axis (degrees).
        theta_deg: f64,
        /// The model's largest angle (degrees).
        max_deg: f64,
    },
    /// An object point projects to a non-finite pixel: a non-finite coordinate, a depth so
    /// small that the division overflows, or a rational-model denominator of zero.
    #[error("object point {index} projects to a non-finite pixel (non-finite coordinates, overflow at tiny depth, or a zero distortion denominator)")]
    ProjectionNotFinite {
        /// Index of the point in the input.
        index: usize,
    },
}

use super::ImageSize;

/// A calibration file that cannot be read or written.
#[derive(Debug, Error)]
pub enum CalibFileError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file is not valid YAML or JSON, or not a calibration in any known format.
    #[error("{path}: {message}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// What is wrong, naming the field where possible.
        message: String,
    },
    /// The values parse but do not make a valid camera.
    #[error("{path}: {source}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong with the camera.
        source: CameraError,
    },
    /// One field's values do not make a valid camera (focal length, distortion count, size).
    #[error("{path}: `{field}`: {source}")]
    InvalidField {
        /// The file.
        path: PathBuf,
        /// The field, e.g. `camera_matrix`.
        field: String,
        /// What is wrong with the camera.
        source: CameraError,
    },
    /// A field the format requires is absent.
    #[error("{path}: missing field `{field}`{}", misspelt(.field, .similar))]
    MissingField {
        /// The file.
        path: PathBuf,
        /// The field required, e.g. `camera_matrix` or `camera_matrix.rows`.
        field: String,
        /// A field present in the file whose name is close (a probable misspelling).
        similar: Option<String>,
    },
    /// A field our own JSON schema does not define (probably misspelt).
    #[error("{path}: unknown field `{field}` in an overcam JSON calibration{}", did_you_mean(.similar))]
    UnknownField {
        /// The file.
        path: PathBuf,
        /// The field found.
        field: String,
        /// The schema field whose name is close.
        similar: Option<String>,
    },
    /// A field holds the wrong kind of value (a string where a number belongs, ...).
    #[error("{path}: `{field}` must be {expected}, found {found}")]
    WrongType {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// What the format requires there.
        expected: String,
        /// What the file has.
        found: String,
    },
    /// A number is NaN or infinite (`.Nan`, `.Inf`, or too large for f64).
    #[error("{path}: `{field}` is {text}, not a finite number")]
    NotFinite {
        /// The file.
        path: PathBuf,
        /// The field and index, e.g. `camera_matrix.data[4]`.
        field: String,
        /// The value as written.
        text: String,
    },
    /// A matrix whose rows x cols is not what the field needs.
    #[error("{path}: `{field}` is {rows}x{cols}; {expected}")]
    BadShape {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// Rows declared.
        rows: u64,
        /// Columns declared.
        cols: u64,
        /// The shape required.
        expected: String,
    },
    /// A matrix whose data length disagrees with its declared rows x cols.
    #[error("{path}: `{field}` declares rows x cols = {rows}x{cols} = {expected} values but its data has {len}")]
    DataLength {
        /// The file.
        path: PathBuf,
        /// The field.
        field: String,
        /// Rows declared.
        rows: u64,
        /// Columns declared.
        cols: u64,
        /// rows x cols x channels.
        expected: u64,
        /// Values found in `data`.
        len: usize,
    },
    /// A camera matrix entry that must be 0 or 1 in a pinhole camera matrix is not.
    #[error("{path}: camera_matrix[{row}][{col}] = {value}, but a pinhole camera matrix [[fx s cx] [0 fy cy] [0 0 1]] has {expected} there")]
    NotPinhole {
        /// The file.
        path: PathBuf,
        /// Row index (0-based).
        row: usize,
        /// Column index (0-based).
        col: usize,
        /// The value found.
        value: f64,
        /// The value required (0 or 1).
        expected: f64,
    },
    /// A ROS `distortion_model` overcam cannot use, or one whose coefficient count is wrong.
    #[error("{path}: distortion_model `{model}`: {reason}")]
    DistortionModel {
        /// The file.
        path: PathBuf,
        /// The model named in the file.
        model: String,
        /// Why it cannot be used.
        reason: String,
    },
    /// The JSON `schema_version` is not one this build reads.
    #[error("{path}: schema_version {found} is not supported; this overcam reads schema_version {supported}")]
    SchemaVersion {
        /// The file.
        path: PathBuf,
        /// The version found.
        found: String,
        /// The version this build reads and writes.
        supported: u32,
    },
    /// The file parses but is not a camera calibration in any known format.
    #[error("{path}: not a camera calibration: {reason}")]
    NotCalibration {
        /// The file.
        path: PathBuf,
        /// What was found instead.
        reason: String,
    },
    /// The file is empty or only whitespace.
    #[error("{path}: the file is empty")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The file is not UTF-8 text.
    #[error("{path}: not UTF-8 text (invalid byte at offset {offset}); calibration files are UTF-8 YAML or JSON")]
    NotUtf8 {
        /// The file.
        path: PathBuf,
        /// Byte offset of the first invalid byte.
        offset: usize,
    },
    /// The file holds binary data (a NUL or other control byte).
    #[error("{path}: binary data{looks_like} (control byte 0x{byte:02x} at offset {offset}), not a YAML or JSON calibration")]
    Binary {
        /// What the first bytes suggest, e.g. " (a NumPy .npy array)", or empty.
        looks_like: String,
        /// The file.
        path: PathBuf,
        /// The control byte found.
        byte: u8,
        /// Its byte offset.
        offset: usize,
    },
    /// The path names a directory.
    #[error("{path}: is a directory, not a calibration file")]
    IsDirectory {
        /// The path.
        path: PathBuf,
    },
    /// The file is too large to be a calibration.
    #[error("{path}: {size} bytes is more than the {limit}-byte limit for a calibration file")]
    TooLarge {
        /// The file.
        path: PathBuf,
        /// Its size in bytes.
        size: u64,
        /// The limit in bytes.
        limit: u64,
    },
    /// A fisheye calibration whose distortion is not the four coefficients k1..k4 (read as
    /// the standard model's k1 k2 p1 p2 they would give a different camera).
    #[error("{path}: `{field}` has {count} values, but the fisheye model ({declared_by}) has exactly 4: k1 k2 k3 k4")]
    FisheyeCoefficients {
        /// The file.
        path: PathBuf,
        /// The distortion field.
        field: String,
        /// Values found.
        count: usize,
        /// What in the file declares the fisheye model, e.g. `fisheye_model: 1`.
        declared_by: String,
    },
    /// A YAML stream of several documents (`---` between them, as `ros2 topic echo` writes a
    /// message after message) whose documents are not all the same calibration.
    #[error("{path}: {count} YAML documents (separated by `---`), and {reason}; keep one (`ros2 topic echo --once` writes one message)")]
    Documents {
        /// The file.
        path: PathBuf,
        /// How many non-empty documents it has.
        count: usize,
        /// Which document differs from the first, and how.
        reason: String,
    },
    /// The same matrix under two of its accepted names (`K` and `camera_matrix`).
    #[error("{path}: both `{first}` and `{second}` are given, which are two names for the same {what}; keep one")]
    DuplicateField {
        /// The file.
        path: PathBuf,
        /// The first name found.
        first: String,
        /// The second.
        second: String,
        /// What both name ("camera matrix", "distortion vector").
        what: String,
    },
    /// A gzip-compressed file that does not decompress.
    #[error("{path}: gzip-compressed, but {reason}")]
    Gzip {
        /// The file.
        path: PathBuf,
        /// What went wrong (corrupt data, more than the size limit decompressed).
        reason: String,
    },
    /// A calibration the chosen format cannot hold without changing the camera (Kalibr's
    /// pinhole camera has no skew and at most k1 k2 p1 p2).
    #[error("{path}: {format} cannot hold this calibration: {reason}")]
    NotRepresentable {
        /// The file.
        path: PathBuf,
        /// The format asked for.
        format: String,
        /// What it cannot hold.
        reason: String,
    },
}

/// The tail of a missing-field message when the file has a near miss.
fn misspelt(field: &str, similar: &Option<String>) -> String {
    match similar {
        Some(s) => format!(" (the file has `{s}`: did you mean `{field}`?)"),
        None => String::new(),
    }
}

/// The tail of an unknown-field message when the schema has a near miss.
fn did_you_mean(similar: &Option<String>) -> String {
    match similar {
        Some(s) => format!(" (did you mean `{s}`?)"),
        None => String::new(),
    }
}
