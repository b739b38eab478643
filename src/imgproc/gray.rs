//! RGB to grey exactly as OpenCV's `cvtColor(COLOR_BGR2GRAY)` does for 8-bit images, which is
//! what `ArucoDetector::detectMarkers` runs on colour input.
//!
//! OpenCV's 8-bit path is fixed point with 14 fractional bits (`yuv_shift`):
//! Y = (R·4899 + G·9617 + B·1868 + 2¹³) >> 14, the 0.299/0.587/0.114 weights rounded to Q14 (they
//! sum to 2¹⁴, so white stays 255). OpenCV stores pixels as BGR; the `image` crate stores RGB, so
//! channel 0 here is red.

use image::{GrayImage, RgbImage};
use rayon::prelude::*;

/// Q14 weight of red (0.299·2¹⁴ rounded).
const R_WEIGHT: u32 = 4899;
/// Q14 weight of green (0.587·2¹⁴ rounded).
const G_WEIGHT: u32 = 9617;
/// Q14 weight of blue (0.114·2¹⁴ rounded).
const B_WEIGHT: u32 = 1868;
/// Fixed-point fractional bits.
const SHIFT: u32 = 14;

/// Grey level of one RGB pixel, bit-exact with OpenCV (public for callers whose pixels are
/// not an [`RgbImage`], such as the Python bindings' BGR numpy arrays).
#[inline]
pub fn gray_level(r: u8, g: u8, b: u8) -> u8 {
    let y = (u32::from(r) * R_WEIGHT
        + u32::from(g) * G_WEIGHT
        + u32::from(b) * B_WEIGHT
        + (1 << (SHIFT - 1)))
        >> SHIFT;
    // The weights sum to 2¹⁴, so y ≤ 255.
    y as u8
}

/// Converts an RGB image to grey with OpenCV's fixed-point weights (bit-exact with
/// `cv2.cvtColor(bgr, cv2.COLOR_BGR2GRAY)` on the same pixels), rows in parallel.
pub fn gray_from_rgb(rgb: &RgbImage) -> GrayImage {
    let (w, h) = rgb.dimensions();
    let mut out = GrayImage::new(w, h);
    let width = w as usize;
    if width == 0 || h == 0 {
        return out;
    }
    let src: &[u8] = rgb.as_raw();
    out.as_mut()
        .par_chunks_mut(width)
        .zip(src.par_chunks(width * 3))
        .for_each(|(dst, row)| {
            for (d, p) in dst.iter_mut().zip(row.chunks_exact(3)) {
                *d = gray_level(p[0], p[1], p[2]);
            }
        });
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn weights_sum_to_one_in_q14() {
        assert_eq!(R_WEIGHT + G_WEIGHT + B_WEIGHT, 1 << SHIFT);
        assert_eq!(gray_level(255, 255, 255), 255);
        assert_eq!(gray_level(0, 0, 0), 0);
    }

    #[test]
    fn red_and_blue_are_not_swapped() {
        // Pure red weighs 0.299, pure blue 0.114.
        assert_eq!(gray_level(255, 0, 0), 76);
        assert_eq!(gray_level(0, 0, 255), 29);
        assert_eq!(gray_level(0, 255, 0), 150);
    }

    #[test]
    fn empty_image_gives_empty_image() {
        assert_eq!(gray_from_rgb(&RgbImage::new(0, 0)).dimensions(), (0, 0));
        assert_eq!(gray_from_rgb(&RgbImage::new(5, 0)).dimensions(), (5, 0));
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn grey_of_grey_pixel_is_itself(v in 0u8..=255) {
            prop_assert_eq!(gray_level(v, v, v), v);
        }

        #[test]
        fn image_matches_pixel_formula(w in 1u32..20, h in 1u32..20, seed in any::<u64>()) {
            let mut s = seed;
            let img = RgbImage::from_fn(w, h, |_, _| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                let b = s.to_le_bytes();
                image::Rgb([b[5], b[6], b[7]])
            });
            let g = gray_from_rgb(&img);
            for (x, y, p) in img.enumerate_pixels() {
                prop_assert_eq!(g.get_pixel(x, y)[0], gray_level(p[0], p[1], p[2]));
            }
        }
    }
}
