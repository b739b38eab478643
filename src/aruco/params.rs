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
    /// overcam only, not in OpenCV: a marker whose code is one-dimensional (all rows or all
    /// columns equal, e.g. aruco_original ids 0, 341, 682, 1023) is accepted only when its mean
    /// cell is at least this many pixels, since rectangles and frames read as such codes
    /// (`aruco::verify`; default 3 px, 0 turns it off as [`DetectorParameters::opencv_parity`]).
    pub min_one_dimensional_module_px: f64,
    /// overcam only: reproduce the float arithmetic of OpenCV's pip wheel where it is not
    /// plain `f64` (CORNER_REFINE_CONTOUR's line fit: `f32` normal equations summed in the
    /// order of the CPU's OpenBLAS kernel, `parity::refine::LineFit::OpenCvParity`). Off by
    /// default, so that the output is the same on every CPU; on in
    /// [`DetectorParameters::opencv_parity`].
    pub opencv_arithmetic: bool,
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
            // OpenCV computes 10·CV_PI/180 in double and stores it as float.
            april_tag_critical_rad: (10.0 * std::f64::consts::PI / 180.0) as f32,
            april_tag_max_line_fit_mse: 10.0,
            april_tag_min_white_black_diff: 5,
            april_tag_deglitch: 0,
            detect_inverted_marker: false,
            use_aruco3_detection: false,
            min_side_length_canonical_img: 32,
            min_marker_length_ratio_original_img: 0.0,
            valid_bit_id_threshold: 0.49,
            min_one_dimensional_module_px: super::verify::DEFAULT_MIN_ONE_DIMENSIONAL_MODULE_PX,
            opencv_arithmetic: false,
        }
    }
}

/// A detector-parameter file that cannot be read.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ParamsFileError {
    /// The file is not YAML, or not a map of `key: value` fields.
    #[error("{path}: {message}")]
    Parse {
        /// The file (or `<text>`).
        path: std::path::PathBuf,
        /// What is wrong, with the line and column for a YAML syntax error.
        message: String,
    },
    /// A known key holds a value of the wrong kind.
    #[error("{path}:{line}: {key} must be {expected}, found '{value}'")]
    BadValue {
        /// The file.
        path: std::path::PathBuf,
        /// 1-based line number.
        line: usize,
        /// OpenCV's key.
        key: &'static str,
        /// What the key holds.
        expected: &'static str,
        /// The value found.
        value: String,
    },
    /// The file cannot be opened or read (or is not UTF-8).
    #[error("cannot read {path}: {reason}")]
    Unreadable {
        /// The file.
        path: std::path::PathBuf,
        /// The system's reason.
        reason: String,
    },
    /// The file holds more than [`MAX_PARAMS_FILE_BYTES`].
    #[error("{path}: more than the {limit}-byte limit for a detector-parameters file")]
    TooLarge {
        /// The file.
        path: std::path::PathBuf,
        /// The limit, bytes.
        limit: u64,
    },
}

/// The largest detector-parameters file read, bytes (OpenCV writes about 1 kB).
pub const MAX_PARAMS_FILE_BYTES: u64 = 1 << 20;

/// How one key is stored, for reading and writing OpenCV's file.
#[derive(Clone, Copy)]
enum Slot {
    Int(fn(&mut DetectorParameters) -> &mut i32),
    Double(fn(&mut DetectorParameters) -> &mut f64),
    Float(fn(&mut DetectorParameters) -> &mut f32),
    Bool(fn(&mut DetectorParameters) -> &mut bool),
    Method,
}

/// The keys OpenCV 4.14's `readDetectorParameters`/`writeDetectorParameters` handle, in its
/// order (the AprilTag fields, `detectInvertedMarker` and `validBitIdThreshold` are not in it).
const KEYS: [(&str, Slot); 25] = [
    (
        "adaptiveThreshWinSizeMin",
        Slot::Int(|p| &mut p.adaptive_thresh_win_size_min),
    ),
    (
        "adaptiveThreshWinSizeMax",
        Slot::Int(|p| &mut p.adaptive_thresh_win_size_max),
    ),
    (
        "adaptiveThreshWinSizeStep",
        Slot::Int(|p| &mut p.adaptive_thresh_win_size_step),
    ),
    (
        "adaptiveThreshConstant",
        Slot::Double(|p| &mut p.adaptive_thresh_constant),
    ),
    (
        "minMarkerPerimeterRate",
        Slot::Double(|p| &mut p.min_marker_perimeter_rate),
    ),
    (
        "maxMarkerPerimeterRate",
        Slot::Double(|p| &mut p.max_marker_perimeter_rate),
    ),
    (
        "polygonalApproxAccuracyRate",
        Slot::Double(|p| &mut p.polygonal_approx_accuracy_rate),
    ),
    (
        "minCornerDistanceRate",
        Slot::Double(|p| &mut p.min_corner_distance_rate),
    ),
    (
        "minDistanceToBorder",
        Slot::Int(|p| &mut p.min_distance_to_border),
    ),
    (
        "minMarkerDistanceRate",
        Slot::Double(|p| &mut p.min_marker_distance_rate),
    ),
    ("cornerRefinementMethod", Slot::Method),
    (
        "cornerRefinementWinSize",
        Slot::Int(|p| &mut p.corner_refinement_win_size),
    ),
    (
        "relativeCornerRefinmentWinSize",
        Slot::Float(|p| &mut p.relative_corner_refinment_win_size),
    ),
    (
        "cornerRefinementMaxIterations",
        Slot::Int(|p| &mut p.corner_refinement_max_iterations),
    ),
    (
        "cornerRefinementMinAccuracy",
        Slot::Double(|p| &mut p.corner_refinement_min_accuracy),
    ),
    ("markerBorderBits", Slot::Int(|p| &mut p.marker_border_bits)),
    (
        "perspectiveRemovePixelPerCell",
        Slot::Int(|p| &mut p.perspective_remove_pixel_per_cell),
    ),
    (
        "perspectiveRemoveIgnoredMarginPerCell",
        Slot::Double(|p| &mut p.perspective_remove_ignored_margin_per_cell),
    ),
    (
        "maxErroneousBitsInBorderRate",
        Slot::Double(|p| &mut p.max_erroneous_bits_in_border_rate),
    ),
    ("minOtsuStdDev", Slot::Double(|p| &mut p.min_otsu_std_dev)),
    (
        "errorCorrectionRate",
        Slot::Double(|p| &mut p.error_correction_rate),
    ),
    (
        "minGroupDistance",
        Slot::Float(|p| &mut p.min_group_distance),
    ),
    (
        "useAruco3Detection",
        Slot::Bool(|p| &mut p.use_aruco3_detection),
    ),
    (
        "minSideLengthCanonicalImg",
        Slot::Int(|p| &mut p.min_side_length_canonical_img),
    ),
    (
        "minMarkerLengthRatioOriginalImg",
        Slot::Float(|p| &mut p.min_marker_length_ratio_original_img),
    ),
];

/// A YAML number as OpenCV's FileStorage reads it (`.nan`, `.inf` included).
fn parse_real(v: &str) -> Option<f64> {
    match v.to_ascii_lowercase().as_str() {
        ".nan" => Some(f64::NAN),
        ".inf" | "+.inf" => Some(f64::INFINITY),
        "-.inf" => Some(f64::NEG_INFINITY),
        s => s.parse::<f64>().ok(),
    }
}

/// An integer key: integers as they are, reals rounded half to even (FileNode's `cvRound`).
fn parse_int(v: &str) -> Option<i32> {
    if let Ok(i) = v.parse::<i64>() {
        return i32::try_from(i).ok();
    }
    let r = parse_real(v)?;
    let r = r.round_ties_even();
    (r.is_finite() && r >= f64::from(i32::MIN) && r <= f64::from(i32::MAX)).then_some(r as i32)
}

/// C's `%.17g` with OpenCV's integer rule (`7.`), as FileStorage writes doubles.
fn opencv_real(v: f64) -> String {
    if v.is_nan() {
        return ".Nan".into();
    }
    if v.is_infinite() {
        return if v > 0.0 {
            ".Inf".into()
        } else {
            "-.Inf".into()
        };
    }
    if v == v.round_ties_even() && v.abs() < 2_147_483_648.0 {
        return format!("{}.", v as i64);
    }
    let e = format!("{v:.16e}");
    let (mantissa, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let negative = mantissa.starts_with('-');
    let digits: String = mantissa.chars().filter(|c| c.is_ascii_digit()).collect();
    let sign = if negative { "-" } else { "" };
    let trim = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if (-4..17).contains(&exp) {
        let s = if exp >= 0 {
            let (int, frac) = digits.split_at((exp + 1) as usize);
            format!("{int}.{frac}")
        } else {
            format!("0.{}{digits}", "0".repeat((-exp - 1) as usize))
        };
        format!("{sign}{}", trim(s))
    } else {
        let (first, rest) = digits.split_at(1);
        let m = trim(format!("{first}.{rest}"));
        let es = if exp < 0 { '-' } else { '+' };
        format!("{sign}{m}e{es}{:02}", exp.abs())
    }
}

impl DetectorParameters {
    /// Reads the detector-parameter file `path` (see
    /// [`DetectorParameters::from_opencv_yaml`]), at most [`MAX_PARAMS_FILE_BYTES`] of it.
    ///
    /// # Errors
    /// [`ParamsFileError::Unreadable`], [`ParamsFileError::TooLarge`], or the parse errors.
    pub fn load(path: &std::path::Path) -> Result<Self, ParamsFileError> {
        use crate::bounded_read::{read_text, BoundedReadError};
        let text = read_text(path, MAX_PARAMS_FILE_BYTES).map_err(|e| match e {
            BoundedReadError::Io(e) => ParamsFileError::Unreadable {
                path: path.to_path_buf(),
                reason: e.to_string(),
            },
            BoundedReadError::TooLarge { .. } => ParamsFileError::TooLarge {
                path: path.to_path_buf(),
                limit: MAX_PARAMS_FILE_BYTES,
            },
        })?;
        Self::from_opencv_yaml(&text, path)
    }

    /// Reads OpenCV's detector-parameter YAML (`readDetectorParameters`): starting from the
    /// defaults, the 25 keys OpenCV knows are read, others are ignored. `path` names the file
    /// in errors. Use [`DetectorParameters::from_opencv_yaml_with_ignored`] to list the ignored
    /// keys.
    pub fn from_opencv_yaml(text: &str, path: &std::path::Path) -> Result<Self, ParamsFileError> {
        Self::from_opencv_yaml_with_ignored(text, path).map(|(p, _)| p)
    }

    /// [`DetectorParameters::from_opencv_yaml`] that also returns the keys it ignored (OpenCV
    /// ignores them silently: e.g. `detectInvertedMarker`, `aprilTag*`, keys of older versions).
    ///
    /// The text is read as YAML (serde-saphyr; OpenCV's `%YAML:1.0` header accepted); the
    /// fields of a nested map are read as if they stood at the top, and an empty value is
    /// skipped. Integer keys round real values as FileStorage does; booleans are integers
    /// (non-zero = true); numbers may be quoted and NaN or infinity may be spelt as OpenCV
    /// writes them (`.Nan`, `-.Inf`); `cornerRefinementMethod` 3 (AprilTag) is refused.
    pub fn from_opencv_yaml_with_ignored(
        text: &str,
        path: &std::path::Path,
    ) -> Result<(Self, Vec<String>), ParamsFileError> {
        use crate::camera::YamlNode as Node;
        let fields =
            crate::camera::flat_fields(text).map_err(|message| ParamsFileError::Parse {
                path: path.to_path_buf(),
                message,
            })?;
        let mut params = Self::default();
        let mut ignored = Vec::new();
        for field in fields {
            if field.value == Node::Null {
                continue;
            }
            let Some((name, slot)) = KEYS.iter().find(|(k, _)| *k == field.key) else {
                ignored.push(field.key);
                continue;
            };
            // The scalar's text, as OpenCV's FileNode conversions read it.
            let text = match &field.value {
                Node::Str(s) => Some(s.trim().to_string()),
                Node::Int(i) => Some(i.to_string()),
                Node::Float(f) if f.is_nan() => Some(".nan".to_string()),
                Node::Float(f) if f.is_infinite() => {
                    Some(if *f > 0.0 { ".inf" } else { "-.inf" }.to_string())
                }
                Node::Float(f) => Some(format!("{f:?}")),
                _ => None,
            };
            let bad = |expected: &'static str| ParamsFileError::BadValue {
                path: path.to_path_buf(),
                line: usize::try_from(field.line).unwrap_or(usize::MAX),
                key: name,
                expected,
                value: match &field.value {
                    Node::Str(s) => s.clone(),
                    Node::Bool(b) => b.to_string(),
                    other => text.clone().unwrap_or_else(|| other.describe()),
                },
            };
            let int = || text.as_deref().and_then(parse_int);
            let real = || text.as_deref().and_then(parse_real);
            match slot {
                Slot::Int(f) => *f(&mut params) = int().ok_or_else(|| bad("an integer"))?,
                Slot::Double(f) => *f(&mut params) = real().ok_or_else(|| bad("a number"))?,
                Slot::Float(f) => *f(&mut params) = real().ok_or_else(|| bad("a number"))? as f32,
                Slot::Bool(f) => *f(&mut params) = int().ok_or_else(|| bad("0 or 1"))? != 0,
                Slot::Method => {
                    params.corner_refinement_method = int()
                        .and_then(CornerRefine::from_opencv_code)
                        .ok_or_else(|| bad("0 (none), 1 (subpix) or 2 (contour)"))?
                }
            }
        }
        Ok((params, ignored))
    }

    /// The YAML OpenCV's `writeDetectorParameters` writes: the same 25 keys, in its order and
    /// number format (`%.17g`, integral reals as `7.`, `f32` fields widened to `f64`).
    pub fn to_opencv_yaml(&self) -> String {
        let mut p = self.clone();
        let mut out = String::from("%YAML:1.0\n---\n");
        for (key, slot) in KEYS {
            let value = match slot {
                Slot::Int(f) => f(&mut p).to_string(),
                Slot::Double(f) => opencv_real(*f(&mut p)),
                Slot::Float(f) => opencv_real(f64::from(*f(&mut p))),
                Slot::Bool(f) => u8::from(*f(&mut p)).to_string(),
                Slot::Method => p.corner_refinement_method.opencv_code().to_string(),
            };
            out.push_str(&format!("{key}: {value}\n"));
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::path::Path;

    #[test]
    fn reals_print_like_percent_17g() {
        assert_eq!(opencv_real(0.03), "0.029999999999999999");
        assert_eq!(opencv_real(0.13), "0.13");
        assert_eq!(opencv_real(7.0), "7.");
        assert_eq!(opencv_real(f64::from(0.3f32)), "0.30000001192092896");
        assert_eq!(opencv_real(1e-7), "9.9999999999999995e-08");
        assert_eq!(opencv_real(-2.5), "-2.5");
        assert_eq!(opencv_real(f64::NAN), ".Nan");
    }

    #[test]
    fn written_text_reads_back_to_the_same_parameters() {
        let p = DetectorParameters {
            min_group_distance: 0.3,
            corner_refinement_method: CornerRefine::Contour,
            use_aruco3_detection: true,
            ..Default::default()
        };
        let text = p.to_opencv_yaml();
        let (q, ignored) =
            DetectorParameters::from_opencv_yaml_with_ignored(&text, Path::new("<text>")).unwrap();
        assert_eq!(q, p);
        assert!(ignored.is_empty());
    }

    #[test]
    fn unknown_keys_are_listed_and_bad_values_named() {
        let text = "%YAML:1.0\ndetectInvertedMarker: 1\nminOtsuStdDev: 3 # comment\nfoo: bar\n";
        let (p, ignored) =
            DetectorParameters::from_opencv_yaml_with_ignored(text, Path::new("x.yml")).unwrap();
        assert_eq!(p.min_otsu_std_dev, 3.0);
        assert!(!p.detect_inverted_marker);
        assert_eq!(ignored, ["detectInvertedMarker", "foo"]);
        let err = DetectorParameters::from_opencv_yaml("markerBorderBits: two", Path::new("x.yml"))
            .unwrap_err();
        assert!(matches!(
            err,
            ParamsFileError::BadValue {
                key: "markerBorderBits",
                line: 1,
                ..
            }
        ));
        let err = DetectorParameters::from_opencv_yaml("cornerRefinementMethod: 3", Path::new("x"))
            .unwrap_err();
        assert!(matches!(err, ParamsFileError::BadValue { .. }));
        assert!(DetectorParameters::from_opencv_yaml("no colon", Path::new("x")).is_err());
        let p =
            DetectorParameters::from_opencv_yaml("markerBorderBits: 2.5", Path::new("x")).unwrap();
        assert_eq!(p.marker_border_bits, 2);
    }

    #[test]
    fn yaml_syntax_nesting_quotes_and_opencv_spellings() {
        let text = "%YAML:1.0\n---\ndetector:\n  minOtsuStdDev: \"3.5\"\n  \
                    adaptiveThreshConstant: .Nan\n  errorCorrectionRate: -.Inf\n\
                    markerBorderBits:\n";
        let (p, ignored) =
            DetectorParameters::from_opencv_yaml_with_ignored(text, Path::new("x")).unwrap();
        assert_eq!(p.min_otsu_std_dev, 3.5);
        assert!(p.adaptive_thresh_constant.is_nan());
        assert_eq!(p.error_correction_rate, f64::NEG_INFINITY);
        assert_eq!(p.marker_border_bits, 1);
        assert!(ignored.is_empty(), "{ignored:?}");
        let err = DetectorParameters::from_opencv_yaml("a: 1\nb: [1, 2\n", Path::new("p.yml"))
            .unwrap_err()
            .to_string();
        assert!(err.starts_with("p.yml: not valid YAML at line"), "{err}");
        let err = DetectorParameters::from_opencv_yaml("x: 1\nminOtsuStdDev: [1]", Path::new("p"))
            .unwrap_err();
        assert!(matches!(
            err,
            ParamsFileError::BadValue {
                key: "minOtsuStdDev",
                line: 2,
                ..
            }
        ));
        let err = DetectorParameters::from_opencv_yaml("no colon", Path::new("p.yml"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("not `key: value` fields"), "{err}");
    }

    proptest::proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn arbitrary_text_never_panics(text in "\\PC{0,200}") {
            let _ = DetectorParameters::from_opencv_yaml(&text, Path::new("x"));
        }
    }
}
