//! The crate-wide error: one variant per area, each wrapping that area's own error enum.

use thiserror::Error;

/// Any error overcam's library returns.
#[derive(Debug, Error)]
pub enum Error {
    /// A camera model or undistortion problem.
    #[error(transparent)]
    Camera(#[from] crate::camera::CameraError),
    /// A calibration file could not be read or written.
    #[error(transparent)]
    CalibFile(#[from] crate::camera::CalibFileError),
    /// A marker dictionary problem.
    #[error(transparent)]
    Dictionary(#[from] crate::aruco::DictionaryError),
    /// A rotation or pose problem.
    #[error(transparent)]
    Pose(#[from] crate::pose::PoseError),
    /// A rotation or rigid transform could not be computed.
    #[error(transparent)]
    Geometry(#[from] crate::geometry::GeometryError),
    /// A localization problem.
    #[error(transparent)]
    Localize(#[from] crate::localize::LocalizeError),
    /// A camera calibration problem.
    #[error(transparent)]
    Calib(#[from] crate::calib::CalibError),
    /// A chessboard detection problem.
    #[error(transparent)]
    Chessboard(#[from] crate::calib::ChessboardError),
    /// A frame source failed (unreadable image, camera error).
    #[error(transparent)]
    Source(#[from] crate::localize::SourceError),
    /// The pose server could not start.
    #[error(transparent)]
    Server(#[from] crate::localize::server::ServerError),
}
