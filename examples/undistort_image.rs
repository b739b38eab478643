//! Undistorts a photo with a calibration file (OpenCV YAML, ROS YAML or overcam's JSON) and
//! writes the result: the whole undistorted field kept (`alpha` = 1, black where no source
//! pixel falls), at the photo's size.
//!
//! ```text
//! cargo run --release --example undistort_image -- CALIB PHOTO OUT.png
//! cargo run --release --example undistort_image -- calib/opencv-samples-left.yaml left01.jpg out.png
//! ```

use overcam::camera::{optimal_new_camera_matrix, read_calibration, ImageSize, Undistorter};
use std::path::Path;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// `photo` undistorted with the calibration in `calib`, colour kept.
fn undistort(calib: &Path, photo: &Path) -> Result<image::RgbImage> {
    let model = read_calibration(calib)?.model;
    let image = overcam::image_io::open(photo)?.to_rgb8();
    let size = ImageSize::new(image.width(), image.height())?;
    let (new_k, _valid) = optimal_new_camera_matrix(&model, size, 1.0, size, false)?;
    Ok(Undistorter::new(&model, size, &new_k)?.undistort_rgb(&image)?)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let [calib, photo, out] = args.as_slice() else {
        return Err("usage: undistort_image CALIB PHOTO OUT.png".into());
    };
    undistort(Path::new(calib), Path::new(photo))?.save(out)?;
    println!("wrote {out}");
    Ok(())
}

#[cfg(test)]
#[path = "../tests/common/mod.rs"]
mod common;

#[cfg(test)]
mod tests {
    /// OpenCV's left01 sample undistorted with the shipped calibration of its camera: same
    /// size, the straight board edges come out differently from the input, written as PNG.
    #[test]
    fn undistorts_a_sample_with_its_shipped_calibration() {
        let Some(data) = super::common::data_dir() else {
            return;
        };
        let calib = super::common::root().join("calib/opencv-samples-left.yaml");
        let photo = data.join("opencv-samples-left/left01.jpg");
        let out = super::undistort(&calib, &photo).unwrap();
        let input = overcam::image_io::open(&photo).unwrap().to_rgb8();
        assert_eq!(out.dimensions(), input.dimensions());
        assert_ne!(out.as_raw(), input.as_raw());
        let dir = tempfile::tempdir().unwrap();
        out.save(dir.path().join("left01.png")).unwrap();
    }
}
