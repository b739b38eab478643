//! Detector parameters: every field of OpenCV 4.14's `cv::aruco::DetectorParameters`, with
//! OpenCV's defaults and OpenCV's types (`f32` where OpenCV stores a C++ `float`, because the
//! rounding of e.g. `minGroupDistance = 0.21f` is part of the behaviour).

use serde::{Deserialize, Serialize};

/// How marker corners are refined after identification (OpenCV's `CornerRefineMethod`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CornerRefine {
    /// Integer contour corners (OpenCV's default, `CORNER_REFINE_NONE` = 0).
    #[default]
    None,
    /// cornerSubPix with OpenCV's 4.9+ window rule (`CORNER_REFINE_SUBPIX` = 1).
    Subpix,
    /// Line fits to the contour runs between corners (`CORNER_REFINE_CONTOUR` = 2).
    Contour,
}

impl CornerRefine {
    /// OpenCV's integer code (as in the detector-parameters YAML).
    pub fn opencv_code(self) -> i32 {
        match self {
            CornerRefine::None => 0,
            CornerRefine::Subpix => 1,
            CornerRefine::Contour => 2,
        }
    }

    /// From OpenCV's integer code; 3 (AprilTag) is not supported.
    pub fn from_opencv_code(code: i32) -> Option<Self> {
        match code {
            0 => Some(CornerRefine::None),
            1 => Some(CornerRefine::Subpix),
            2 => Some(CornerRefine::Contour),
            _ => None,
        }
    }
}

/// Every `DetectorParameters` field, named as in OpenCV (snake case), with OpenCV's default.
///
/// Rates are relative to the quantity named in each field's doc; lengths are in pixels.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DetectorParameters {
    /// Smallest adaptive-threshold window (pixels, default 3).
    pub adaptive_thresh_win_size_min: i32,
    /// Largest adaptive-threshold window (pixels, default 23).
    pub adaptive_thresh_win_size_max: i32,
    /// Step between windows (pixels, default 10: windows 3, 13, 23).
    pub adaptive_thresh_win_size_step: i32,
    /// The C in "pixel ≤ mean − C" (grey levels, default 7).
    pub adaptive_thresh_constant: f64,
    /// Minimum contour length as a fraction of max(width, height) (default 0.03).
    pub min_marker_perimeter_rate: f64,
    /// Maximum contour length as a fraction of max(width, height) (default 4).
    pub max_marker_perimeter_rate: f64,
    /// approxPolyDP epsilon as a fraction of the contour length (default 0.03).
    pub polygonal_approx_accuracy_rate: f64,
    /// Shortest side as a fraction of the contour length (default 0.05).
    pub min_corner_distance_rate: f64,
    /// Corners closer than this to the image edge are rejected (pixels, default 3).
    pub min_distance_to_border: i32,
    /// Grouping threshold relative to the perimeter (default 0.125, OpenCV 4.9+).
    pub min_marker_distance_rate: f64,
    /// Distinct contours kept per group, relative to the module size (default 0.21f).
    pub min_group_distance: f32,
    /// Corner refinement method (default none, as OpenCV).
    pub corner_refinement_method: CornerRefine,
    /// Maximum cornerSubPix half-window (pixels, default 5).
    pub corner_refinement_win_size: i32,
    /// cornerSubPix half-window relative to the module size (default 0.3f, OpenCV 4.9+).
    pub relative_corner_refinment_win_size: f32,
    /// cornerSubPix maximum iterations (default 30).
    pub corner_refinement_max_iterations: i32,
    /// cornerSubPix stop when a corner moves less than this (pixels, default 0.1).
    pub corner_refinement_min_accuracy: f64,
    /// Width of the marker's black border in cells (default 1).
    pub marker_border_bits: i32,
    /// Canonical-image pixels per cell (default 4).
    pub perspective_remove_pixel_per_cell: i32,
    /// Fraction of each cell's margin ignored when counting (default 0.13).
    pub perspective_remove_ignored_margin_per_cell: f64,
    /// Allowed white border cells as a fraction of markerSize² (default 0.35).
    pub max_erroneous_bits_in_border_rate: f64,
    /// Below this standard deviation the cell content is taken as uniform (grey levels, 5).
    pub min_otsu_std_dev: f64,
    /// Fraction of the dictionary's maximum correction bits used (default 0.6).
    pub error_correction_rate: f64,
    /// AprilTag quad detector: decimation (unused by overcam's detector, kept for files).
    pub april_tag_quad_decimate: f32,
    /// AprilTag quad detector: blur sigma (kept for files).
    pub april_tag_quad_sigma: f32,
    /// AprilTag quad detector: minimum cluster pixels (kept for files).
    pub april_tag_min_cluster_pixels: i32,
    /// AprilTag quad detector: maxima considered (kept for files).
    pub april_tag_max_nmaxima: i32,
    /// AprilTag quad detector: critical angle (radians, kept for files).
    pub april_tag_critical_rad: f32,
    /// AprilTag quad detector: maximum line-fit MSE (kept for files).
    pub april_tag_max_line_fit_mse: f32,
    /// AprilTag quad detector: minimum white-black difference (kept for files).
    pub april_tag_min_white_black_diff: i32,
    /// AprilTag quad detector: deglitch (kept for files).
    pub april_tag_deglitch: i32,
    /// Also look for white-on-black markers (default false).
    pub detect_inverted_marker: bool,
    /// ArUco3 fast detection (default false).
    pub use_aruco3_detection: bool,
    /// ArUco3 τc (pixels, default 32).
    pub min_side_length_canonical_img: i32,
    /// ArUco3 τi (default 0).
    pub min_marker_length_ratio_original_img: f32,
    /// A cell counts as white when its white-pixel ratio ≥ 1 − this, black when ≤ this
    /// (default 0.49f, OpenCV 4.13+).
    pub valid_bit_id_threshold: f32,
}

impl Default for DetectorParameters {
    fn default() -> Self {
        Self {
            adaptive_thresh_win_size_min: 3,
            adaptive_thresh_win_size_max: 23,
            adaptive_thresh_win_size_step: 10,
            adaptive_thresh_constant: 7.0,
            min_marker_perimeter_rate: 0.03,
            max_marker_perimeter_rate: 4.0,
            polygonal_approx_accuracy_rate: 0.03,
            min_corner_distance_rate: 0.05,
            min_distance_to_border: 3,
            min_marker_distance_rate: 0.125,
            min_group_distance: 0.21,
            corner_refinement_method: CornerRefine::None,
            corner_refinement_win_size: 5,
            relative_corner_refinment_win_size: 0.3,
            corner_refinement_max_iterations: 30,
            corner_refinement_min_accuracy: 0.1,
            marker_border_bits: 1,
            perspective_remove_pixel_per_cell: 4,
            perspective_remove_ignored_margin_per_cell: 0.13,
            max_erroneous_bits_in_border_rate: 0.35,
            min_otsu_std_dev: 5.0,
            error_correction_rate: 0.6,
            april_tag_quad_decimate: 0.0,
            april_tag_quad_sigma: 0.0,
            april_tag_min_cluster_pixels: 5,
            april_tag_max_nmaxima: 10,
            april_tag_critical_rad: 10.0 * std::f32::consts::PI / 180.0,
            april_tag_max_line_fit_mse: 10.0,
            april_tag_min_white_black_diff: 5,
            april_tag_deglitch: 0,
            detect_inverted_marker: false,
            use_aruco3_detection: false,
            min_side_length_canonical_img: 32,
            min_marker_length_ratio_original_img: 0.0,
            valid_bit_id_threshold: 0.49,
        }
    }
}
