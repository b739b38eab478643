//! Errors of the pose stage.

use crate::camera::CameraError;
use thiserror::Error;

/// A rotation or pose that cannot be computed.
#[derive(Debug, Error, Clone, PartialEq)]
pub enum PoseError {
    /// A marker-length spec (`METRES` or `ID=METRES`) that cannot be used.
    #[error("marker length '{spec}': {problem}")]
    BadMarkerLengthSpec {
        /// The spec as given.
        spec: String,
        /// What is wrong with it.
        problem: String,
    },
    /// An input value was NaN or infinite.
    #[error("{what} contains a value that is not finite")]
    NotFinite {
        /// Which input.
        what: &'static str,
    },
    /// Fewer points than the solver needs.
    #[error("{count} points given; at least {required} are needed")]
    TooFewPoints {
        /// Number of points given.
        count: usize,
        /// The minimum.
        required: usize,
    },
    /// Object and image point lists of different lengths.
    #[error("{object} object points but {image} image points")]
    PointCountMismatch {
        /// Number of object points.
        object: usize,
        /// Number of image points.
        image: usize,
    },
    /// A square marker side that is not finite and positive.
    #[error("marker side length {side_m} m must be finite and positive")]
    BadSideLength {
        /// The side length given (metres).
        side_m: f64,
    },
    /// Two points (image or object) coincide, so they do not constrain the pose.
    #[error("{what} points {first} and {second} coincide")]
    RepeatedPoints {
        /// `"image"` or `"object"`.
        what: &'static str,
        /// Index of the first point.
        first: usize,
        /// Index of the second point.
        second: usize,
    },
    /// The points lie (nearly) on one line: the spread across the line is below
    /// `limit` times the spread along it.
    #[error("{what} points are collinear: spread ratio {ratio:e} is below {limit:e}")]
    Collinear {
        /// `"image"` or `"object"`.
        what: &'static str,
        /// Smaller over larger standard deviation of the points about their centroid.
        ratio: f64,
        /// The smallest ratio accepted.
        limit: f64,
    },
    /// The object points of the planar solver are not on one plane.
    #[error("object points are not coplanar: a point is {distance:e} from the best plane, more than {limit:e} (object units)")]
    NotPlanar {
        /// Largest distance of a point from the plane.
        distance: f64,
        /// The largest distance accepted.
        limit: f64,
    },
    /// The plane-to-image homography is degenerate: a marker seen edge-on, three corners on
    /// one line, or a crossed quadrilateral.
    #[error(
        "degenerate homography ({reason}): the plane is seen edge-on or the points are collinear"
    )]
    DegenerateHomography {
        /// Which test failed.
        reason: &'static str,
    },
    /// Every candidate pose puts some object point at or behind the camera.
    #[error("no solution puts every object point in front of the camera (point {index} at depth {depth_m} m)")]
    BehindCamera {
        /// A point behind the camera in the best candidate.
        index: usize,
        /// Its depth (metres, ≤ 0).
        depth_m: f64,
    },
    /// Accurate undistortion could not invert the distortion at an image point.
    #[error("image point {index} could not be undistorted (residual {residual_px:.3e} px): it lies where the distortion model folds")]
    UndistortFailed {
        /// Index of the point.
        index: usize,
        /// Reprojection residual of the best estimate (pixels).
        residual_px: f64,
    },
    /// Bad refinement settings.
    #[error("refinement setting {name} = {value} must be {requirement}")]
    BadCriteria {
        /// Which setting.
        name: &'static str,
        /// The value given.
        value: f64,
        /// What it must be.
        requirement: &'static str,
    },
    /// A computation produced a non-finite value (ill-conditioned input).
    #[error("pose computation became non-finite at {stage}")]
    NumericalFailure {
        /// Where.
        stage: &'static str,
    },
    /// The camera model or a projection failed.
    #[error(transparent)]
    Camera(#[from] CameraError),
    /// A rotation or rigid transform that cannot be computed.
    #[error(transparent)]
    Geometry(#[from] crate::geometry::GeometryError),
}
