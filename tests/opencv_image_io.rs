//! `image_io::open_gray` against OpenCV's `imread(IMREAD_GRAYSCALE)` on the shared photos:
//! the grey images of the chessboard fixture (`tests/opencv/xc_chessboard.py` writes the
//! pixels OpenCV saw as `images/<set>__<stem>.png`) against ours decoded from the same JPEG.
//! For a colour JPEG OpenCV takes libjpeg's Y channel, and so do we; the previous grey of
//! `calibrate` and `chessboard` (the `image` crate's RGB decode and its Rec. 709 `to_luma8`)
//! is measured beside it and the new one must be at least as close. A grey JPEG goes through
//! the same zune-jpeg luma decode as before, so its pixels must be unchanged.
//!
//! Tolerances:
//! - [`MAX_DIFF`]: largest grey-level difference from OpenCV (zune-jpeg's integer IDCT
//!   rounds differently from libjpeg-turbo's by one level on about 0.6 % of a grey JPEG's
//!   pixels).

use crate::common;

use image::GrayImage;
use overcam::image_io::open_gray;

/// Largest |ours − OpenCV|, grey levels.
const MAX_DIFF: i32 = 1;

/// (largest difference, pixels that differ) between two grey images of one size.
fn diff(a: &GrayImage, b: &GrayImage) -> (i32, usize) {
    assert_eq!(a.dimensions(), b.dimensions());
    a.pixels()
        .zip(b.pixels())
        .map(|(p, q)| (i32::from(p[0]) - i32::from(q[0])).abs())
        .fold((0, 0), |(m, n), d| (m.max(d), n + usize::from(d > 0)))
}

#[cfg_attr(
    any(overcam_missing = "data", overcam_missing = "opencv:chessboard"),
    ignore = "needs the shared photographs (OVERCAM_DATA) and target/opencv/chessboard: bash tests/run.sh"
)]
#[test]
fn grey_decoding_matches_opencv_imread_grayscale() {
    let (Some(fixtures), Some(data)) = (common::opencv_dir("chessboard"), common::data_dir())
    else {
        return;
    };
    let mut checked = 0;
    let mut entries: Vec<_> = std::fs::read_dir(fixtures.join("images"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    entries.sort();
    for png in entries {
        let name = png.file_stem().unwrap().to_str().unwrap().to_string();
        let Some((set, stem)) = name.split_once("__") else {
            continue;
        };
        let Some(source) = ["jpg", "jpeg", "png"]
            .iter()
            .map(|ext| data.join(set).join(format!("{stem}.{ext}")))
            .find(|p| p.is_file())
        else {
            continue;
        };
        let opencv = image::open(&png).unwrap().to_luma8();
        let ours = open_gray(&source).unwrap_or_else(|e| panic!("{}: {e}", source.display()));
        let (max, count) = diff(&ours, &opencv);
        let old = image::open(&source).unwrap();
        let colour = old.color().has_color();
        let (old_max, old_count) = diff(&old.to_luma8(), &opencv);
        println!(
            "{name}: ours max {max} ({count} px differ), previous max {old_max} ({old_count} px), {} px",
            opencv.len()
        );
        assert!(
            max <= MAX_DIFF,
            "{name}: ours differs from OpenCV by {max} levels ({count} px); previous {old_max}"
        );
        if colour {
            assert!(
                count <= old_count,
                "{name}: ours {count} px differ from OpenCV, previous {old_count}"
            );
        } else {
            assert_eq!(
                ours,
                old.to_luma8(),
                "{name}: grey image, pixels must not change"
            );
        }
        checked += 1;
    }
    assert!(checked >= 40, "only {checked} fixture images found");
}
