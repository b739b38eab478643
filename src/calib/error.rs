//! Why a calibration cannot run.

use thiserror::Error;

/// A calibration input or option that cannot give a camera model.
#[derive(Debug, Error, PartialEq)]
pub enum CalibError {
    /// Zhang's method needs at least three views of the plane for fx, fy, cx, cy (and more
    /// for a stable distortion).
    #[error("{count} view(s) given, a calibration needs at least {required}")]
    TooFewViews {
        /// Views given.
        count: usize,
        /// Views required.
        required: usize,
    },
    /// A view needs at least four points for its homography.
    #[error("view {view} has {count} point(s), at least {required} are needed")]
    TooFewPoints {
        /// Index of the view.
        view: usize,
        /// Points given.
        count: usize,
        /// Points required.
        required: usize,
    },
    /// Object and image point lists differ in length.
    #[error("view {view} has {object} object point(s) but {image} image point(s)")]
    PointCountMismatch {
        /// Index of the view.
        view: usize,
        /// Object points.
        object: usize,
        /// Image points.
        image: usize,
    },
    /// A NaN or infinite coordinate.
    #[error("view {view}: a {what} coordinate is not finite")]
    NotFinite {
        /// Index of the view.
        view: usize,
        /// "object point" or "image point".
        what: &'static str,
    },
    /// The calibration target must be planar with z = 0 (as OpenCV without an intrinsic
    /// guess).
    #[error("view {view}: object point {index} has z = {z} m, the board must lie in z = 0")]
    NotPlanar {
        /// Index of the view.
        view: usize,
        /// Index of the point.
        index: usize,
        /// Its z, metres.
        z: f64,
    },
    /// The homography of a view cannot be estimated (collinear or repeated points).
    #[error("view {view}: no homography (points collinear or repeated)")]
    DegenerateHomography {
        /// Index of the view.
        view: usize,
    },
    /// The closed-form intrinsics are undetermined, e.g. every board parallel to the image
    /// plane (its tilt is what reveals the focal length).
    #[error("degenerate views: {reason}")]
    DegenerateViews {
        /// What is wrong.
        reason: String,
    },
    /// Too few views are left once the unusable ones are set aside.
    #[error("only {usable} usable views, {required} required; rejected: {rejected}")]
    TooFewUsableViews {
        /// Views left.
        usable: usize,
        /// Views required.
        required: usize,
        /// Each rejected view's index and reason, joined.
        rejected: String,
    },
    /// Options that do not go together (e.g. the rational model with the fisheye lens).
    #[error("options do not go together: {reason}")]
    IncompatibleOptions {
        /// Which and why.
        reason: &'static str,
    },
    /// More free parameters than observations.
    #[error("{free} free parameters but only {observations} observations (2 per point)")]
    TooManyParameters {
        /// Free parameters.
        free: usize,
        /// 2 × points.
        observations: usize,
    },
    /// An option outside its range.
    #[error("option {name} = {value}: {requirement}")]
    BadOption {
        /// Option name.
        name: &'static str,
        /// Value given.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// The model could not be evaluated at the start or end (points behind the camera,
    /// non-finite projections).
    #[error("view {view}: the camera model cannot be evaluated ({reason})")]
    Evaluation {
        /// Index of the view (or 0 when global).
        view: usize,
        /// Why.
        reason: String,
    },
}
