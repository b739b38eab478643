//! Detects ArUco markers in a photo and prints each marker's id and corners (pixels, clockwise
//! from the marker's top-left, as OpenCV returns them).
//!
//! ```text
//! cargo run --release --example detect_markers -- PHOTO [DICTIONARY]
//! cargo run --release --example detect_markers -- aruco_near.jpg 4x4_50
//! ```

use overcam::aruco::{CornerRefine, Detector, DetectorParameters, Dictionary, Marker};
use std::path::Path;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

/// The markers of `dictionary` (a predefined name such as `4x4_50`, or a dictionary file) in
/// the photo at `path`, corners refined to subpixel.
fn detect(path: &Path, dictionary: &str) -> Result<Vec<Marker>> {
    let gray = overcam::image_io::open_gray(path)?;
    let params = DetectorParameters {
        corner_refinement_method: CornerRefine::Subpix,
        ..DetectorParameters::default()
    };
    let mut detector = Detector::new(Dictionary::load(dictionary)?, params)?;
    Ok(detector.detect(&gray)?.markers)
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let Some(photo) = args.first() else {
        return Err("usage: detect_markers PHOTO [DICTIONARY, default 4x4_50]".into());
    };
    let dictionary = args.get(1).map_or("4x4_50", String::as_str);
    for marker in detect(Path::new(photo), dictionary)? {
        let corners: Vec<String> = marker
            .corners
            .iter()
            .map(|c| format!("({:.2}, {:.2})", c.x, c.y))
            .collect();
        println!("marker {}: {}", marker.id, corners.join(" "));
    }
    Ok(())
}

#[cfg(test)]
#[path = "../tests/common/mod.rs"]
mod common;

#[cfg(test)]
mod tests {
    /// The webcam photo of the shared data has 4x4_50 markers; every one found is a square of
    /// the dictionary's ids, well inside the image.
    #[test]
    fn finds_the_markers_of_a_webcam_photo() {
        let Some(data) = super::common::data_dir() else {
            return;
        };
        let photo = data.join("kerbaljeb-webcam-aruco-4x4/aruco_near.jpg");
        let markers = super::detect(&photo, "4x4_50").unwrap();
        assert!(!markers.is_empty(), "no marker in {}", photo.display());
        for m in &markers {
            assert!(m.id < 50, "{m:?}");
            let side = (m.corners[1] - m.corners[0]).norm();
            assert!(side > 10.0, "{m:?}");
        }
    }
}
