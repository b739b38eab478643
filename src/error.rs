//! The crate-wide error: one variant per area, each wrapping that area's own error enum, so
//! that `?` carries any stage's error into one `Result<_, overcam::Error>`.

use crate::localize::tracker::RecvError;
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
    /// A ChArUco or grid board cannot be built, drawn or matched.
    #[error(transparent)]
    Board(#[from] crate::aruco::BoardError),
    /// A board description file cannot be read or describes no valid board.
    #[error(transparent)]
    BoardFile(#[from] crate::aruco::BoardFileError),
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
    /// An image could not be read or decoded.
    #[error(transparent)]
    ImageRead(#[from] crate::image_io::ImageReadError),
    /// cornerSubPix cannot run with this window on this image.
    #[error(transparent)]
    Subpix(#[from] crate::imgproc::SubpixError),
    /// The marker detector cannot be built or cannot run.
    #[error(transparent)]
    Detect(#[from] crate::aruco::DetectError),
    /// A dictionary search cannot be built.
    #[error(transparent)]
    DictionarySearch(#[from] crate::aruco::DictionarySearchError),
    /// A detector-parameters file cannot be read.
    #[error(transparent)]
    ParamsFile(#[from] crate::aruco::ParamsFileError),
    /// No tracker state arrived (timeout, or the tracker has ended).
    #[error(transparent)]
    Recv(#[from] RecvError),
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `?` on each area's error gives the matching variant.
    #[test]
    fn question_mark_converts_every_public_error() {
        fn via<E>(e: E) -> Result<(), Error>
        where
            Error: From<E>,
        {
            Err(e)?
        }
        use std::path::PathBuf;
        let cases: Vec<(Error, &str)> = vec![
            (
                via(crate::image_io::ImageReadError::Open {
                    reason: std::io::Error::other("gone"),
                })
                .unwrap_err(),
                "ImageRead",
            ),
            (
                via(crate::imgproc::SubpixError::EmptyWindow {
                    half_width: 0,
                    half_height: 0,
                })
                .unwrap_err(),
                "Subpix",
            ),
            (
                via(crate::aruco::DetectError::Aruco3Unsupported).unwrap_err(),
                "Detect",
            ),
            (
                via(crate::aruco::DictionarySearchError::Detect(
                    crate::aruco::DetectError::Aruco3Unsupported,
                ))
                .unwrap_err(),
                "DictionarySearch",
            ),
            (
                via(crate::aruco::ParamsFileError::TooLarge {
                    path: PathBuf::from("p.yml"),
                    limit: 1,
                })
                .unwrap_err(),
                "ParamsFile",
            ),
            (
                via(crate::aruco::BoardError::DuplicateId { id: 3 }).unwrap_err(),
                "Board",
            ),
            (via(RecvError::Timeout).unwrap_err(), "Recv"),
            (via(RecvError::Ended).unwrap_err(), "Recv"),
        ];
        for (err, variant) in cases {
            let matched = match &err {
                Error::ImageRead(_) => "ImageRead",
                Error::Subpix(_) => "Subpix",
                Error::Detect(_) => "Detect",
                Error::DictionarySearch(_) => "DictionarySearch",
                Error::ParamsFile(_) => "ParamsFile",
                Error::Recv(_) => "Recv",
                Error::Board(_) => "Board",
                _ => "another",
            };
            assert_eq!(matched, variant, "{err}");
            assert!(!err.to_string().is_empty());
        }
    }
}
