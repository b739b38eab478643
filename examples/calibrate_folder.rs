//! Calibrates a camera from a folder of chessboard photos: finds the inner corners of every
//! photo, refines them, fits OpenCV's standard model (k1, k2, p1, p2, k3) and prints the
//! intrinsics, the distortion and the RMS reprojection error; with OUT, writes the calibration
//! (OpenCV YAML; `.json` for overcam's JSON).
//!
//! ```text
//! cargo run --release --example calibrate_folder -- FOLDER COLSxROWS SQUARE_M [OUT]
//! cargo run --release --example calibrate_folder -- opencv-samples-left 9x6 0.025 left.yaml
//! ```

use overcam::calib::{
    board_object_points, calibrate, find_chessboard, refine_corners_adaptive, BoardSize,
    CalibrationOptions, CalibrationResult, ChessboardParams, View, CALIB_SUBPIX_CRITERIA,
};
use overcam::camera::{write_calibration, CalibFormat, Calibration, ImageSize};
use overcam::localize::ImageFolder;
use std::path::Path;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// The calibration from the photos of `folder` in which the whole `board` is found (squares
/// of `square_m` metres), and how many photos that was.
fn calibrate_folder(
    folder: &Path,
    board: BoardSize,
    square_m: f64,
) -> Result<(CalibrationResult, usize)> {
    let object_points = board_object_points(board.cols, board.rows, square_m);
    let mut views = Vec::new();
    let mut size = None;
    for photo in ImageFolder::open(folder, None)?.files() {
        let gray = overcam::image_io::open_gray(photo)?;
        let Some(mut corners) = find_chessboard(&gray, board, &ChessboardParams::default())? else {
            eprintln!("{}: board not found", photo.display());
            continue;
        };
        refine_corners_adaptive(&gray, &mut corners, board, CALIB_SUBPIX_CRITERIA)?;
        size = Some(ImageSize::new(gray.width(), gray.height())?);
        views.push(View {
            object_points: object_points.clone(),
            image_points: corners.iter().map(|p| p.coords).collect(),
        });
    }
    let size = size.ok_or("no photo shows the board")?;
    let result = calibrate(&views, size, &CalibrationOptions::default())?;
    Ok((result, views.len()))
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let (Some(folder), Some(board), Some(square)) = (args.first(), args.get(1), args.get(2)) else {
        return Err("usage: calibrate_folder FOLDER COLSxROWS SQUARE_M [OUT]".into());
    };
    let (cols, rows) = board
        .split_once('x')
        .ok_or("the board is COLSxROWS, e.g. 9x6")?;
    let board = BoardSize {
        cols: cols.parse()?,
        rows: rows.parse()?,
    };
    let (result, photos) = calibrate_folder(Path::new(folder), board, square.parse()?)?;
    let k = result.model.intrinsics;
    println!("{photos} photos, RMS {:.4} px", result.rms);
    println!(
        "fx {:.2} fy {:.2} cx {:.2} cy {:.2}",
        k.fx, k.fy, k.cx, k.cy
    );
    println!("distortion {:?}", result.model.distortion.coeffs());
    if let Some(out) = args.get(3) {
        let format = if out.ends_with(".json") {
            CalibFormat::Json
        } else {
            CalibFormat::OpenCvYaml
        };
        let calibration = Calibration {
            model: result.model,
            image_size: Some(result.image_size),
            rms_px: Some(result.rms),
            camera_name: None,
        };
        write_calibration(Path::new(out), &calibration, format)?;
        println!("wrote {out}");
    }
    Ok(())
}

#[cfg(test)]
#[path = "../tests/common/mod.rs"]
mod common;

#[cfg(test)]
mod tests {
    use overcam::calib::BoardSize;

    /// OpenCV's left01-14 samples (9x6): the calibration agrees with the one shipped in
    /// `calib/` (made by `overcam calibrate` from the same photos) to 0.1 % in the focal lengths.
    #[test]
    fn calibrates_the_opencv_samples_as_the_shipped_file() {
        let Some(data) = super::common::data_dir() else {
            return;
        };
        let board = BoardSize { cols: 9, rows: 6 };
        let (result, photos) =
            super::calibrate_folder(&data.join("opencv-samples-left"), board, 1.0).unwrap();
        assert_eq!(photos, 13);
        assert!(result.rms < 0.3, "RMS {}", result.rms);
        let shipped = super::common::root().join("calib/opencv-samples-left.yaml");
        let shipped = overcam::camera::read_calibration(&shipped).unwrap().model;
        let (ours, theirs) = (result.model.intrinsics, shipped.intrinsics);
        for (a, b) in [(ours.fx, theirs.fx), (ours.fy, theirs.fy)] {
            assert!((a / b - 1.0).abs() < 1e-3, "{a} against {b}");
        }
    }
}
