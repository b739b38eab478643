//! overcam's verification of identified markers: a check OpenCV does not make, on by default
//! ([`DetectorParameters::min_one_dimensional_module_px`]) and off in
//! [`DetectorParameters::opencv_parity`].
//!
//! **One-dimensional codes.** A code whose rows are all equal (or whose columns are) carries
//! no information across one axis: a filled rectangle, a rectangular frame or a bar of any
//! aspect ratio, squashed into the marker grid, reads as such a code. Of the predefined
//! dictionaries only `aruco_original` has them (ids 0, 341, 682 and 1023: one of its four row
//! words repeated five times), and it accepts them with no error correction, so clutter of
//! rectangles produces them: on 200 marker-free clutter views (`render_views --empty 200`)
//! every false positive of OpenCV 4.14's detector, with any of the five dictionaries
//! searched, is aruco_original id 0 or 1023, with mean cells of 0.7 to 2.7 pixels. A
//! one-dimensional code is therefore accepted only when its mean cell (module) is at least
//! `min_one_dimensional_module_px` pixels; every other code passes unchanged, so no
//! dictionary without such codes is affected at all.
//!
//! The check runs on accepted markers only (a few per frame) and costs one pass over the
//! code's cells and the four side lengths: nothing measurable next to the candidate stage.

use super::dictionary::{Dictionary, MarkerBits};
use super::params::DetectorParameters;
use super::refine::module_size;
use nalgebra::Point2;

/// Default [`DetectorParameters::min_one_dimensional_module_px`] (pixels per cell): above the
/// largest false positive found on the marker-free clutter views (2.7 px) and below the
/// smallest aruco_original marker the rendered views hold (2.8 px, ids other than the four).
pub const DEFAULT_MIN_ONE_DIMENSIONAL_MODULE_PX: f64 = 3.0;

impl DetectorParameters {
    /// These parameters with overcam's own verification off and OpenCV's float arithmetic on
    /// ([`DetectorParameters::opencv_arithmetic`]), so the detector returns exactly what
    /// OpenCV's `detectMarkers` returns.
    pub fn opencv_parity(self) -> Self {
        Self {
            min_one_dimensional_module_px: 0.0,
            opencv_arithmetic: true,
            ..self
        }
    }
}

/// True when every row of the code equals the first row, or every column the first column.
pub fn is_one_dimensional(bits: &MarkerBits) -> bool {
    let n = bits.size();
    let rows_equal = (1..n).all(|r| (0..n).all(|c| bits.get(r, c) == bits.get(0, c)));
    let cols_equal = (1..n).all(|c| (0..n).all(|r| bits.get(r, c) == bits.get(r, 0)));
    rows_equal || cols_equal
}

/// overcam's verification of marker `id` of `dictionary` found at `corners` (pixels, any
/// order): false when its code is one-dimensional and its mean module is below
/// `params.min_one_dimensional_module_px`. A limit that is not a positive number (0, NaN)
/// turns the check off.
pub fn accepts(
    dictionary: &Dictionary,
    id: usize,
    corners: &[Point2<f32>; 4],
    params: &DetectorParameters,
) -> bool {
    let limit = params.min_one_dimensional_module_px;
    if limit.is_nan() || limit <= 0.0 {
        return true;
    }
    let Ok(bits) = dictionary.bits(id) else {
        return true;
    };
    if !is_one_dimensional(&bits) {
        return true;
    }
    let border = params.marker_border_bits.max(1) as usize;
    f64::from(module_size(corners, dictionary.marker_size(), border)) >= limit
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(side: f32) -> [Point2<f32>; 4] {
        [
            Point2::new(10.0, 10.0),
            Point2::new(10.0 + side, 10.0),
            Point2::new(10.0 + side, 10.0 + side),
            Point2::new(10.0, 10.0 + side),
        ]
    }

    #[test]
    fn only_aruco_original_has_one_dimensional_codes() {
        for name in Dictionary::predefined_names() {
            let d = Dictionary::predefined(name).unwrap();
            let ids: Vec<usize> = (0..d.len())
                .filter(|&i| is_one_dimensional(&d.bits(i).unwrap()))
                .collect();
            // Found by generating every marker with cv2.aruco.generateImageMarker.
            let expected: &[usize] = if name == "aruco_original" {
                &[0, 341, 682, 1023]
            } else {
                &[]
            };
            assert_eq!(ids, expected, "{name}");
        }
    }

    #[test]
    fn one_dimensional_code_needs_large_cells() {
        let d = Dictionary::predefined("aruco_original").unwrap();
        let p = DetectorParameters::default();
        // 7 cells per side: 3 px cells from a 21 px side.
        assert!(accepts(d, 1023, &square(21.0), &p));
        assert!(!accepts(d, 1023, &square(20.0), &p));
        assert!(!accepts(d, 0, &square(8.0), &p));
        // Any other code of the same size passes.
        assert!(accepts(d, 1022, &square(8.0), &p));
        // OpenCV parity, or a limit that is not a positive number, turns the check off.
        assert!(accepts(d, 1023, &square(8.0), &p.clone().opencv_parity()));
        let nan = DetectorParameters {
            min_one_dimensional_module_px: f64::NAN,
            ..p
        };
        assert!(accepts(d, 1023, &square(8.0), &nan));
    }

    #[test]
    fn default_is_on_and_parity_is_off() {
        let p = DetectorParameters::default();
        assert_eq!(
            p.min_one_dimensional_module_px,
            DEFAULT_MIN_ONE_DIMENSIONAL_MODULE_PX
        );
        assert_eq!(p.opencv_parity().min_one_dimensional_module_px, 0.0);
    }
}
