//! Unit tests of the formats: every bad input gives an error that names the file and the
//! problem; in-memory round trips are bit-exact (proptest), for the standard and the fisheye
//! model.
// Expected values are the files' own digits, written as OpenCV wrote them (17 significant).
#![allow(clippy::excessive_precision)]

use super::*;
use proptest::prelude::*;

const PATH: &str = "some/dir/cam.yml";

/// An OpenCV calibration as `cv2.FileStorage` writes it (values from the shared webcam file).
const OPENCV: &str = "%YAML:1.0
---
image_width: 1920
image_height: 1080
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 1358.6135773923263, 0., 974.28346450029835, 0.,
       1345.1450913247304, 587.12559509506332, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.34193187556196247, 0.12012323381126476,
       -0.0010301652345876711, -0.00039851262738623146,
       -0.024117646630521856 ]
";

const ROS: &str = "image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [628.158, 0, 324.099, 0, 628.156, 260.908, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [0.0995485, -0.206384, 0.00754589, 0.00336531, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [628.158, 0, 324.099, 0, 0, 628.156, 260.908, 0, 0, 0, 1, 0]
";

const JSON: &str = r#"{
  "schema_version": 1,
  "image_size": { "width": 640, "height": 480 },
  "camera_matrix": [[628.158, 0, 324.099], [0, 628.156, 260.908], [0, 0, 1]],
  "dist_coeffs": [0.0995485, -0.206384, 0.00754589, 0.00336531, 0],
  "rms_px": 0.25,
  "camera_name": "overhead"
}"#;

/// A `cv::fisheye` calibration in the layout of OpenCV's calibration tutorial
/// (`camera_calibration.cpp`, `saveCameraParams`), as `cv2.FileStorage` 4.14 writes it:
/// `flags` 10 = fisheye::CALIB_FIX_SKEW | CALIB_RECOMPUTE_EXTRINSIC, `fisheye_model: 1`, and
/// the distortion as the 4x1 column `cv2.fisheye.calibrate` returns.
const OPENCV_FISHEYE: &str = "%YAML:1.0
---
calibration_time: \"Sat 13 Dec 2025 10:00:00 AM UTC\"
nr_of_frames: 25
image_width: 848
image_height: 800
board_width: 9
board_height: 6
square_size: 25.
# flags: +fix_skew +recompute_extrinsic
flags: 10
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 286.18000000000001, 0., 421.37, 0., 286.48000000000002,
       403.92000000000002, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.0112, 0.049799999999999997, -0.047100000000000003,
       0.0092999999999999992 ]
avg_reprojection_error: 0.27450000000000002
";

/// The same calibration as `cv2.FileStorage` 4.14 writes it in XML.
const XML_FISHEYE: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<calibration_time>"Sat 13 Dec 2025 10:00:00 AM UTC"</calibration_time>
<nr_of_frames>25</nr_of_frames>
<image_width>848</image_width>
<image_height>800</image_height>
<board_width>9</board_width>
<board_height>6</board_height>
<square_size>25.</square_size>
<!-- flags: +fix_skew +recompute_extrinsic -->
<flags>10</flags>
<fisheye_model>1</fisheye_model>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    286.18000000000001 0. 421.37 0. 286.48000000000002
    403.92000000000002 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>4</rows>
  <cols>1</cols>
  <dt>d</dt>
  <data>
    -0.0112 0.049799999999999997 -0.047100000000000003
    0.0092999999999999992</data></distortion_coefficients>
<avg_reprojection_error>0.27450000000000002</avg_reprojection_error>
</opencv_storage>
"#;

/// The fisheye coefficients of [`OPENCV_FISHEYE`], as the file's text gives them.
const FISHEYE_K: [f64; 4] = [-0.0112, 0.0498, -0.0471, 0.0093];

/// A ROS `camera_info` file of a fisheye camera (camera_calibration_parsers' layout,
/// `distortion_model: equidistant`, D = k1 k2 k3 k4).
const ROS_FISHEYE: &str = "image_width: 848
image_height: 800
camera_name: t265_fisheye1
camera_matrix:
  rows: 3
  cols: 3
  data: [286.18, 0, 421.37, 0, 286.48, 403.92, 0, 0, 1]
distortion_model: equidistant
distortion_coefficients:
  rows: 1
  cols: 4
  data: [-0.0112, 0.0498, -0.0471, 0.0093]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [286.18, 0, 421.37, 0, 0, 286.48, 403.92, 0, 0, 0, 1, 0]
";

/// A Kalibr camchain of two cameras in the layout of Kalibr's documentation (`cam0` a
/// `pinhole-equi` fisheye, `cam1` a `pinhole-radtan` camera with its baseline), cam1 first to
/// show that the chain's first camera, not the file's, is read.
const KALIBR: &str = "cam1:
  T_cn_cnm1:
  - [0.9999, 0.0004, 0.0123, -0.0640]
  - [-0.0004, 1.0, -0.0001, 0.0001]
  - [-0.0123, 0.0001, 0.9999, 0.0004]
  - [0.0, 0.0, 0.0, 1.0]
  cam_overlaps: [0]
  camera_model: pinhole
  distortion_coeffs: [-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
  distortion_model: radtan
  intrinsics: [458.654, 457.296, 367.215, 248.375]
  resolution: [752, 480]
  rostopic: /cam1/image_raw
cam0:
  cam_overlaps: [1]
  camera_model: pinhole
  distortion_coeffs: [-0.0112, 0.0498, -0.0471, 0.0093]
  distortion_model: equidistant
  intrinsics: [286.18, 286.48, 421.37, 403.92]
  resolution: [848, 800]
  rostopic: /cam0/image_raw
";

fn parse(text: &str) -> Result<(Calibration, CalibFormat), CalibFileError> {
    parse_calibration(text, Path::new(PATH))
}

/// The error message for `text`, checked to name the file and to contain every `needles`.
#[track_caller]
fn error_says(text: &str, needles: &[&str]) -> String {
    let msg = match parse(text) {
        Ok((cal, format)) => panic!("expected an error, got {format}: {cal:?}"),
        Err(e) => e.to_string(),
    };
    assert!(msg.contains(PATH), "message does not name the file: {msg}");
    for n in needles {
        assert!(msg.contains(n), "message lacks {n:?}: {msg}");
    }
    msg
}

#[test]
fn opencv_sample_reads_exact_values() {
    let (cal, format) = parse(OPENCV).unwrap();
    assert_eq!(format, CalibFormat::OpenCvYaml);
    let k = cal.model.intrinsics;
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy, k.skew),
        (
            1358.6135773923263,
            1345.1450913247304,
            974.28346450029835,
            587.12559509506332,
            0.0
        )
    );
    assert_eq!(
        cal.model.distortion.coeffs(),
        &[
            -0.34193187556196247,
            0.12012323381126476,
            -0.0010301652345876711,
            -0.00039851262738623146,
            -0.024117646630521856
        ]
    );
    assert_eq!(cal.image_size, Some(ImageSize::new(1920, 1080).unwrap()));
    assert_eq!((cal.rms_px, cal.camera_name), (None, None));
}

#[test]
fn opencv_tolerates_every_extra_field_the_samples_write() {
    let text = "%YAML:1.0
---
calibration_time: \"Wed 08 Dec 2021 05:13:09 PM MSK\"
nr_of_frames: 25
nframes: 25
image_width: 640
image_height: 480
board_width: 9
board_height: 6
square_size: 25.
# flags:  +fix_aspect_ratio +zero_tangent_dist
flags: 14
fisheye_model: 0
aspectRatio: 1.
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: f
   data: [ 900., 0., 319.5, 0., 900., 239.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 8
   cols: 1
   dt: d
   data: [ 1.e-01, -2.5e-1, 0., 0., .5, 0., 0., 0. ]
avg_reprojection_error: 4.1e-01
per_view_reprojection_errors: !!opencv-matrix
   rows: 2
   cols: 1
   dt: f
   data: [ 0.3, .Nan ]
extrinsic_parameters: !!opencv-matrix
   rows: 1
   cols: 6
   dt: d
   data: [ 0.1, 0.2, 0.3, 1., 2., 3. ]
image_points: !!opencv-matrix
   rows: 1
   cols: 2
   dt: \"2f\"
   data: [ 1., 2., 3., 4. ]
grid_points: [ 0., 0., 0., 25., 0., 0. ]
info: \"obtained from 4 images\"
";
    let (cal, format) = parse(text).unwrap();
    assert_eq!(format, CalibFormat::OpenCvYaml);
    assert_eq!(cal.model.intrinsics.fx, 900.0);
    assert_eq!(cal.model.intrinsics.cx, 319.5);
    assert_eq!(cal.model.distortion.coeffs().len(), 8);
    assert_eq!(cal.model.distortion.coeffs()[4], 0.5);
    assert_eq!(cal.rms_px, Some(0.41));
}

#[test]
fn opencv_dt_f_values_are_rounded_to_f32_as_opencv_stores_them() {
    let text = OPENCV.replacen("dt: d", "dt: f", 1);
    let (cal, _) = parse(&text).unwrap();
    assert_eq!(cal.model.intrinsics.fx, f64::from(1358.6135773923263_f32));
}

#[test]
fn opencv_without_document_marker_and_with_a_column_vector_reads() {
    let text = "%YAML:1.0
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 628.158, 0., 324.099,
       0., 628.156, 260.908,
       0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 5
   cols: 1
   dt: d
   data: [ 0.0995485, -0.206384,
       0.00754589, 0.00336531, 0 ]
";
    let (cal, _) = parse(text).unwrap();
    assert_eq!(cal.image_size, None);
    assert_eq!(
        cal.model.distortion.coeffs(),
        &[0.0995485, -0.206384, 0.00754589, 0.00336531, 0.0]
    );
}

#[test]
fn ros_block_and_flow_maps_read() {
    let (cal, format) = parse(ROS).unwrap();
    assert_eq!(format, CalibFormat::RosYaml);
    assert_eq!(cal.camera_name.as_deref(), Some("narrow_stereo"));
    assert_eq!(cal.model.intrinsics.fy, 628.156);
    assert_eq!(cal.model.distortion.coeffs()[1], -0.206384);

    let flow = "camera_matrix: {rows: 3, cols: 3, data: [500, 0, 320, 0, 510, 240, 0, 0, 1]}
distortion_coefficients: {rows: 1, cols: 8, data: [0.1, 0.01, 0, 0, 0.001, 0.2, 0.02, 0.002]}
distortion_model: rational_polynomial
";
    let (cal, format) = parse(flow).unwrap();
    assert_eq!(format, CalibFormat::RosYaml);
    assert_eq!(cal.model.distortion.coeffs().len(), 8);
    assert_eq!(cal.model.intrinsics.fy, 510.0);
    assert_eq!((cal.camera_name, cal.image_size), (None, None));
}

#[test]
fn ros_camera_info_messages_read() {
    let ros2 = "header:
  stamp: {sec: 0, nanosec: 0}
  frame_id: camera
height: 480
width: 640
distortion_model: plumb_bob
d: [0.1, -0.2, 0.001, 0.002, 0.0]
k: [500.0, 0.0, 320.0, 0.0, 510.0, 240.0, 0.0, 0.0, 1.0]
r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
p: [500.0, 0.0, 320.0, 0.0, 0.0, 510.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0]
binning_x: 0
";
    let (cal, format) = parse(ros2).unwrap();
    assert_eq!(format, CalibFormat::RosYaml);
    assert_eq!(cal.model.intrinsics.fy, 510.0);
    assert_eq!(cal.model.distortion.coeffs()[3], 0.002);
    assert_eq!(cal.image_size, Some(ImageSize::new(640, 480).unwrap()));
    let ros1 = ros2
        .replace("\nd:", "\nD:")
        .replace("\nk:", "\nK:")
        .replace("height: 480", "height: 0")
        .replace("width: 640", "width: 0");
    let (cal, _) = parse(&ros1).unwrap();
    assert_eq!(cal.image_size, None);
    error_says(
        &ros2.replace("0.0, 0.0, 1.0]\nr:", "0.0, 1.0]\nr:"),
        &["`k` is 1x8", "9 values"],
    );
    error_says(&ros2.replace("\nd: [", "\ndd: ["), &["missing field `d`"]);
}

#[test]
fn ros_missing_distortion_model_means_plumb_bob() {
    let text = ROS.replace("distortion_model: plumb_bob\n", "");
    let (cal, format) = parse(&text).unwrap();
    assert_eq!(format, CalibFormat::RosYaml);
    assert_eq!(cal.model.distortion.coeffs().len(), 5);
}

#[test]
fn json_reads() {
    let (cal, format) = parse(JSON).unwrap();
    assert_eq!(format, CalibFormat::Json);
    assert_eq!(cal.model.intrinsics.cx, 324.099);
    assert_eq!(cal.rms_px, Some(0.25));
    assert_eq!(cal.camera_name.as_deref(), Some("overhead"));
    assert_eq!(cal.image_size, Some(ImageSize::new(640, 480).unwrap()));
}

// ---- bad input: OpenCV ----

#[test]
fn misspelt_camera_matrix_is_suggested() {
    let msg = error_says(
        &OPENCV.replace("camera_matrix", "camera_matix"),
        &[
            "missing field `camera_matrix`",
            "camera_matix",
            "did you mean",
        ],
    );
    assert!(!msg.contains('\n'), "one line: {msg}");
    error_says(
        &OPENCV.replace("distortion_coefficients", "distortion_coeficients"),
        &[
            "missing field `distortion_coefficients`",
            "distortion_coeficients",
        ],
    );
}

#[test]
fn missing_distortion_is_named() {
    let text = OPENCV.split("distortion_coefficients").next().unwrap();
    error_says(text, &["missing field `distortion_coefficients`"]);
}

#[test]
fn camera_matrix_not_3x3_is_rejected() {
    let text = OPENCV
        .replacen("rows: 3", "rows: 1", 1)
        .replacen("cols: 3", "cols: 9", 1);
    error_says(&text, &["`camera_matrix` is 1x9", "3x3"]);
}

#[test]
fn data_length_must_match_rows_times_cols() {
    let text = OPENCV.replace(", 0., 0., 1. ]", ", 0., 0. ]");
    error_says(&text, &["camera_matrix", "3x3 = 9", "has 8"]);
    let text = OPENCV.replace("cols: 5", "cols: 6");
    error_says(&text, &["distortion_coefficients", "1x6 = 6", "has 5"]);
}

#[test]
fn nan_and_inf_are_rejected_with_their_position() {
    error_says(
        &OPENCV.replace("1345.1450913247304", ".Nan"),
        &["camera_matrix.data[4]", ".Nan", "not a finite number"],
    );
    error_says(
        &OPENCV.replace("0.12012323381126476", "-.Inf"),
        &["distortion_coefficients.data[1]", "-inf"],
    );
    error_says(
        &OPENCV.replace("0.12012323381126476", ".nan"),
        &["distortion_coefficients.data[1]", "NaN"],
    );
    error_says(
        &OPENCV.replace("0.12012323381126476", "1e999"),
        &["distortion_coefficients.data[1]", "not a finite number"],
    );
}

#[test]
fn zero_or_negative_focal_length_is_rejected() {
    error_says(
        &OPENCV.replace("1358.6135773923263", "0."),
        &["camera_matrix", "fx = 0", "positive"],
    );
    error_says(
        &OPENCV.replace("1345.1450913247304", "-5."),
        &["camera_matrix", "fy = -5", "positive"],
    );
}

#[test]
fn unknown_distortion_counts_are_rejected() {
    for n in [1usize, 2, 3, 6, 7, 9, 13, 15] {
        let data: Vec<&str> = vec!["0.01"; n];
        let text = format!(
            "{}distortion_coefficients: !!opencv-matrix\n   rows: 1\n   cols: {n}\n   dt: d\n   data: [ {} ]\n",
            OPENCV.split("distortion_coefficients").next().unwrap(),
            data.join(", ")
        );
        error_says(
            &text,
            &[
                "distortion_coefficients",
                &format!("{n} distortion coefficients"),
                "4, 5, 8, 12 or 14",
            ],
        );
    }
}

#[test]
fn distortion_must_be_a_row_or_a_column() {
    let text = OPENCV
        .replace("rows: 1\n   cols: 5", "rows: 2\n   cols: 3")
        .replace("-0.024117646630521856 ]", "-0.024117646630521856, 0. ]");
    error_says(&text, &["distortion_coefficients", "2x3", "1xN"]);
}

#[test]
fn third_row_must_be_0_0_1() {
    error_says(
        &OPENCV.replace("0., 0., 1. ]", "0., 0., 2. ]"),
        &["camera_matrix[2][2] = 2", "has 1 there"],
    );
    error_says(
        &OPENCV.replace("0., 0., 1. ]", "0.5, 0., 1. ]"),
        &["camera_matrix[2][0] = 0.5", "has 0 there"],
    );
    error_says(
        &OPENCV.replace("974.28346450029835, 0.,", "974.28346450029835, 3.,"),
        &["camera_matrix[1][0] = 3"],
    );
}

#[test]
fn wrong_value_types_are_named() {
    error_says(
        &OPENCV.replace("1358.6135773923263", "fx"),
        &["camera_matrix.data[0]", "must be a number", "\"fx\""],
    );
    error_says(
        &OPENCV.replacen("rows: 3", "rows: three", 1),
        &["camera_matrix.rows", "non-negative integer"],
    );
    error_says(
        &OPENCV.replacen("dt: d", "dt: \"2d\"", 1),
        &["camera_matrix.dt", "single-channel"],
    );
    error_says(
        &OPENCV.replacen("dt: d", "dt: q", 1),
        &["camera_matrix.dt", "OpenCV element type"],
    );
    error_says(
        "%YAML:1.0\ncamera_matrix: 5\ndistortion_coefficients: 3\n",
        &["`camera_matrix` must be a matrix"],
    );
}

#[test]
fn image_size_must_be_positive_and_complete() {
    error_says(
        &OPENCV.replace("image_width: 1920", "image_width: 0"),
        &["image_width", "zero side"],
    );
    error_says(
        &OPENCV.replace("image_height: 1080\n", ""),
        &["missing field `image_height`"],
    );
    error_says(
        &OPENCV.replace("image_width: 1920", "image_width: -3"),
        &["image_width", "non-negative integer"],
    );
}

#[test]
fn non_calibrations_are_rejected_with_what_they_are() {
    error_says(
        "%YAML:1.0\nnmarkers: 35\nmarkersize: 6\nmarker_0: \"1010\"\n",
        &["not a camera calibration", "ArUco dictionary"],
    );
    error_says(
        "%YAML:1.0\nadaptiveThreshWinSizeMin: 3\nadaptiveThreshWinSizeMax: 23\n",
        &["not a camera calibration", "detector parameter"],
    );
    error_says(
        "foo: 1\nbar: 2\n",
        &["not a camera calibration", "foo, bar"],
    );
    error_says("- 1\n- 2\n", &["not a camera calibration", "list"]);
    error_says("just some words\n", &["not a camera calibration"]);
    error_says(
        "<?xml version=\"1.0\"?>\n<html><body>hi</body></html>\n",
        &["not a camera calibration", "<html>"],
    );
    error_says(
        "<?xml version=\"1.0\"?>\n<opencv_storage>\n<flags>0</flags>\n</opencv_storage>\n",
        &["not a camera calibration", "flags"],
    );
}

#[test]
fn empty_and_broken_text_is_rejected() {
    error_says("", &["empty"]);
    error_says("  \n\n\t\n", &["empty"]);
    error_says(
        "%YAML:1.0\ncamera_matrix: !!opencv-matrix\n   rows: [3\n",
        &["not valid OpenCV FileStorage YAML", "line"],
    );
    error_says("{\"schema_version\": 1,", &["not valid JSON", "line 1"]);
}

// ---- bad input: ROS ----

#[test]
fn ros_bad_models_and_counts_are_rejected() {
    // Five values are not the fisheye model's k1..k4.
    error_says(
        &ROS.replace("plumb_bob", "equidistant"),
        &[
            "`distortion_coefficients` has 5 values",
            "fisheye model (distortion_model: equidistant)",
            "exactly 4",
        ],
    );
    error_says(
        &ROS.replace("plumb_bob", "kannala"),
        &[
            "distortion_model `kannala`",
            "unknown model",
            "plumb_bob, rational_polynomial and equidistant",
        ],
    );
    error_says(
        &ROS.replace("plumb_bob", "rational_polynomial"),
        &["rational_polynomial", "has 5 values"],
    );
    error_says(
        &ROS.replace("cols: 5", "cols: 3")
            .replace(", 0.00336531, 0]", "]"),
        &["3 distortion coefficients"],
    );
}

#[test]
fn ros_missing_and_misspelt_fields_are_named() {
    error_says(
        &ROS.replace("camera_matrix:", "camera_matrx:"),
        &["missing field `camera_matrix`", "camera_matrx"],
    );
    error_says(
        &ROS.replacen("  data: [628.158", "  dta: [628.158", 1),
        &["missing field `camera_matrix.data`", "dta"],
    );
    error_says(
        &ROS.replacen(
            "rows: 3\n  cols: 3\n  data: [628",
            "rows: 3\n  cols: 4\n  data: [628",
            1,
        ),
        &["camera_matrix", "3x4 = 12", "has 9"],
    );
}

// ---- bad input: JSON ----

#[test]
fn json_bad_inputs_are_named() {
    error_says(
        &JSON.replace("dist_coeffs", "dist_coefs"),
        &["unknown field `dist_coefs`", "did you mean `dist_coeffs`"],
    );
    error_says(
        &JSON.replace("\"schema_version\": 1", "\"schema_version\": 7"),
        &["schema_version 7", "reads schema_version 1"],
    );
    error_says(
        &JSON.replace("\"schema_version\": 1,", ""),
        &["missing field `schema_version`"],
    );
    error_says(
        &JSON.replace("[0, 0, 1]]", "[0, 0, 1], [0, 0, 0]]"),
        &["camera_matrix", "3 rows of 3"],
    );
    error_says(
        &JSON.replace("[0, 628.156, 260.908]", "[0, 628.156]"),
        &["camera_matrix", "3x2"],
    );
    error_says(
        &JSON.replace("628.156", "-1"),
        &["camera_matrix", "fy = -1"],
    );
    error_says(
        &JSON.replace("0.0995485, -0.206384, ", ""),
        &["dist_coeffs", "3 distortion coefficients"],
    );
    error_says(
        &JSON.replace("0.25", "\"fast\""),
        &["rms_px", "must be a number"],
    );
    error_says(
        &JSON.replace("\"width\": 640", "\"widht\": 640"),
        &["image_size.widht", "did you mean `image_size.width`"],
    );
}

#[test]
fn json_and_ros_non_finite_and_non_pinhole_values_are_named() {
    error_says(
        &JSON.replace("324.099", "NaN"),
        &["camera_matrix[0][2]", "NaN", "not a finite number"],
    );
    error_says(
        &JSON.replace("-0.206384", "Infinity"),
        &["dist_coeffs[1]", "Infinity"],
    );
    error_says(
        &JSON.replace("[0, 0, 1]]", "[0, 0.5, 1]]"),
        &["camera_matrix[2][1] = 0.5"],
    );
    error_says(&JSON.replace("628.158", "0"), &["fx = 0"]);
    error_says(
        &ROS.replacen("628.156", ".nan", 1),
        &["camera_matrix.data[4]", "NaN"],
    );
    error_says(
        &ROS.replacen(
            "0, 0, 1]\ndistortion_model",
            "0, 1, 1]\ndistortion_model",
            1,
        ),
        &["camera_matrix[2][1] = 1"],
    );
    error_says(&ROS.replacen("628.158", "-628.158", 1), &["fx = -628.158"]);
    error_says(
        "{camera_matrix: {rows: 3, cols: 3, data: [1, 0, 0, 0, 1, 0, 0, 0, 1]}}",
        &["missing field `distortion_coefficients`"],
    );
}

// ---- the lens model ----

/// The fisheye coefficients read, failing when the model read is the standard one.
#[track_caller]
fn fisheye_of(cal: &Calibration) -> [f64; 4] {
    cal.model
        .distortion
        .fisheye_coeffs()
        .unwrap_or_else(|| panic!("read as the standard model: {cal:?}"))
}

#[test]
fn opencv_tutorial_fisheye_file_reads_as_fisheye() {
    for text in [OPENCV_FISHEYE, XML_FISHEYE] {
        let (cal, format) = parse(text).unwrap();
        assert_eq!(format, CalibFormat::OpenCvYaml);
        assert_eq!(fisheye_of(&cal), FISHEYE_K);
        let k = cal.model.intrinsics;
        assert_eq!(
            (k.fx, k.fy, k.cx, k.cy, k.skew),
            (286.18, 286.48, 421.37, 403.92, 0.0)
        );
        assert_eq!(cal.image_size, Some(ImageSize::new(848, 800).unwrap()));
        assert_eq!(cal.rms_px, Some(0.2745));
    }
    // As a 1x4 row too.
    let row = OPENCV_FISHEYE.replace("rows: 4\n   cols: 1", "rows: 1\n   cols: 4");
    assert_eq!(fisheye_of(&parse(&row).unwrap().0), FISHEYE_K);
}

#[test]
fn opencv_four_coefficients_without_the_marker_are_the_standard_model() {
    // OpenCV's calibration sample writes no marker, and the tutorial writes fisheye_model: 0:
    // both are k1 k2 p1 p2.
    for text in [
        OPENCV_FISHEYE.replace("fisheye_model: 1\n", ""),
        OPENCV_FISHEYE.replace("fisheye_model: 1", "fisheye_model: 0"),
    ] {
        let (cal, _) = parse(&text).unwrap();
        assert!(!cal.model.distortion.is_fisheye());
        assert_eq!(cal.model.distortion.coeffs(), &FISHEYE_K);
    }
}

#[test]
fn opencv_distortion_model_names_declare_the_model() {
    let unmarked = OPENCV_FISHEYE.replace("fisheye_model: 1\n", "");
    let with_name = |name: &str| {
        unmarked.replace(
            "flags: 10\n",
            &format!("flags: 10\ndistortion_model: {name}\n"),
        )
    };
    for name in [
        "fisheye",
        "equidistant",
        "kannala_brandt",
        "Kannala-Brandt",
        "FISHEYE",
    ] {
        let (cal, _) = parse(&with_name(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(fisheye_of(&cal), FISHEYE_K, "{name}");
    }
    for name in ["standard", "plumb_bob", "rational_polynomial", "pinhole"] {
        let (cal, _) = parse(&with_name(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert!(!cal.model.distortion.is_fisheye(), "{name}");
    }
    // With both markers, they must agree.
    let both = |flag: u8, name: &str| {
        OPENCV_FISHEYE.replace(
            "fisheye_model: 1\n",
            &format!("fisheye_model: {flag}\ndistortion_model: {name}\n"),
        )
    };
    assert_eq!(
        fisheye_of(&parse(&both(1, "equidistant")).unwrap().0),
        FISHEYE_K
    );
    assert!(!parse(&both(0, "plumb_bob"))
        .unwrap()
        .0
        .model
        .distortion
        .is_fisheye());
    error_says(
        &both(0, "fisheye"),
        &[
            "distortion_model `fisheye`",
            "fisheye_model: 0",
            "standard model",
        ],
    );
    error_says(
        &both(1, "plumb_bob"),
        &[
            "distortion_model `plumb_bob`",
            "fisheye_model: 1",
            "fisheye model",
        ],
    );
    error_says(
        &with_name("omnidir"),
        &[
            "distortion_model `omnidir`",
            "unknown model",
            "kannala_brandt",
        ],
    );
}

#[test]
fn opencv_fisheye_model_must_be_0_or_1() {
    for bad in ["2", "-1", "yes please", "0.5"] {
        error_says(
            &OPENCV_FISHEYE.replace("fisheye_model: 1", &format!("fisheye_model: {bad}")),
            &["`fisheye_model` must be 0 (the standard model) or 1"],
        );
    }
    // A YAML boolean is read as 0/1.
    let t = OPENCV_FISHEYE.replace("fisheye_model: 1", "fisheye_model: true");
    assert_eq!(fisheye_of(&parse(&t).unwrap().0), FISHEYE_K);
}

/// `text` with its 4 fisheye coefficients replaced by `data` (a flow list's items).
fn opencv_fisheye_with(data: &str, n: usize) -> String {
    OPENCV_FISHEYE
        .replace("rows: 4\n   cols: 1", &format!("rows: {n}\n   cols: 1"))
        .replace(
            "[ -0.0112, 0.049799999999999997, -0.047100000000000003,\n       0.0092999999999999992 ]",
            &format!("[ {data} ]"),
        )
}

#[test]
fn a_fisheye_file_needs_exactly_four_coefficients() {
    for (data, n) in [
        ("-0.0112, 0.0498, -0.0471, 0.0093, 0.001", 5usize),
        ("-0.0112, 0.0498, -0.0471", 3),
        ("-0.0112, 0.0498, -0.0471, 0.0093, 0., 0., 0., 0.", 8),
    ] {
        error_says(
            &opencv_fisheye_with(data, n),
            &[
                &format!("`distortion_coefficients` has {n} values"),
                "fisheye model (fisheye_model: 1)",
                "exactly 4: k1 k2 k3 k4",
            ],
        );
    }
    let empty = OPENCV_FISHEYE
        .replace("rows: 4\n   cols: 1", "rows: 0\n   cols: 0")
        .replace(
            "[ -0.0112, 0.049799999999999997, -0.047100000000000003,\n       0.0092999999999999992 ]",
            "[]",
        );
    error_says(&empty, &["has 0 values", "exactly 4"]);
    error_says(
        &ROS_FISHEYE.replace(
            "cols: 4\n  data: [-0.0112, 0.0498, -0.0471, 0.0093]",
            "cols: 5\n  data: [-0.0112, 0.0498, -0.0471, 0.0093, 0]",
        ),
        &[
            "`distortion_coefficients` has 5 values",
            "distortion_model: equidistant",
        ],
    );
    error_says(
        &json_fisheye().replace("0.0093]", "0.0093, 0.0]"),
        &["`dist_coeffs` has 5 values", "\"model\": \"fisheye\""],
    );
    error_says(
        &KALIBR.replace("0.0093]", "0.0093, 0.001]"),
        &[
            "`cam0.distortion_coeffs` has 5 values",
            "distortion_model: equidistant",
        ],
    );
}

#[test]
fn non_monotonic_fisheye_coefficients_are_rejected_with_the_file_named() {
    // θ_d = θ - 3θ³ stops rising where 1 - 9θ² = 0, at θ = 1/3 rad = 19.1°, short of the 20°
    // a lens model must cover.
    let bad = "-3., 0., 0., 0.";
    for text in [
        opencv_fisheye_with(bad, 4),
        ROS_FISHEYE.replace("-0.0112, 0.0498, -0.0471, 0.0093", bad),
        json_fisheye().replace("-0.0112, 0.0498, -0.0471, 0.0093", bad),
        KALIBR.replace("-0.0112, 0.0498, -0.0471, 0.0093", bad),
    ] {
        error_says(
            &text,
            &[
                "fisheye coefficients",
                "stop rising at 19.1 degrees",
                "monotonic",
            ],
        );
    }
    // The same numbers are a valid standard (k1 k2 p1 p2) camera.
    let standard = opencv_fisheye_with(bad, 4).replace("fisheye_model: 1", "fisheye_model: 0");
    assert!(parse(&standard).is_ok());
}

#[test]
fn ros_equidistant_reads_as_fisheye() {
    let (cal, format) = parse(ROS_FISHEYE).unwrap();
    assert_eq!(format, CalibFormat::RosYaml);
    assert_eq!(fisheye_of(&cal), FISHEYE_K);
    assert_eq!(cal.camera_name.as_deref(), Some("t265_fisheye1"));
    assert_eq!(cal.model.intrinsics.cy, 403.92);
    // As a camera_info message (ROS 2 `ros2 topic echo`).
    let message = "height: 800
width: 848
distortion_model: equidistant
d: [-0.0112, 0.0498, -0.0471, 0.0093]
k: [286.18, 0.0, 421.37, 0.0, 286.48, 403.92, 0.0, 0.0, 1.0]
";
    assert_eq!(fisheye_of(&parse(message).unwrap().0), FISHEYE_K);
    // `fisheye` is read as a synonym.
    let synonym = ROS_FISHEYE.replace("equidistant", "fisheye");
    assert_eq!(fisheye_of(&parse(&synonym).unwrap().0), FISHEYE_K);
}

fn json_fisheye() -> String {
    r#"{
  "schema_version": 1,
  "model": "fisheye",
  "image_size": { "width": 848, "height": 800 },
  "camera_matrix": [[286.18, 0, 421.37], [0, 286.48, 403.92], [0, 0, 1]],
  "dist_coeffs": [-0.0112, 0.0498, -0.0471, 0.0093]
}"#
    .to_string()
}

#[test]
fn json_model_field_declares_the_model() {
    let (cal, format) = parse(&json_fisheye()).unwrap();
    assert_eq!(format, CalibFormat::Json);
    assert_eq!(fisheye_of(&cal), FISHEYE_K);
    // Absent, null or "standard": the standard model (files from before the field read).
    for text in [
        json_fisheye().replace("  \"model\": \"fisheye\",\n", ""),
        json_fisheye().replace("\"fisheye\"", "null"),
        json_fisheye().replace("\"fisheye\"", "\"standard\""),
    ] {
        let (cal, _) = parse(&text).unwrap();
        assert!(!cal.model.distortion.is_fisheye(), "{text}");
        assert_eq!(cal.model.distortion.coeffs(), &FISHEYE_K);
    }
    assert!(!parse(JSON).unwrap().0.model.distortion.is_fisheye());
    for bad in ["\"Fisheye\"", "\"equidistant\"", "1", "true"] {
        error_says(
            &json_fisheye().replace("\"fisheye\"", bad),
            &["`model` must be \"standard\" or \"fisheye\""],
        );
    }
    error_says(
        &json_fisheye().replace("\"model\"", "\"modle\""),
        &["unknown field `modle`", "did you mean `model`"],
    );
}

#[test]
fn kalibr_camchain_reads_its_first_camera() {
    let (cal, format) = parse(KALIBR).unwrap();
    assert_eq!(format, CalibFormat::Kalibr);
    assert_eq!(fisheye_of(&cal), FISHEYE_K);
    let k = cal.model.intrinsics;
    assert_eq!(
        (k.fx, k.fy, k.cx, k.cy, k.skew),
        (286.18, 286.48, 421.37, 403.92, 0.0)
    );
    assert_eq!(cal.image_size, Some(ImageSize::new(848, 800).unwrap()));
    assert_eq!((cal.rms_px, cal.camera_name), (None, None));

    // cam1 alone: pinhole-radtan is the standard model's k1 k2 p1 p2.
    let cam1 = KALIBR.split("cam0:").next().unwrap();
    let (cal, format) = parse(cam1).unwrap();
    assert_eq!(format, CalibFormat::Kalibr);
    assert!(!cal.model.distortion.is_fisheye());
    assert_eq!(
        cal.model.distortion.coeffs(),
        &[-0.28340811, 0.07395907, 0.00019359, 1.76187114e-05]
    );
    assert_eq!(cal.model.intrinsics.fx, 458.654);

    // A single camera with its fields at the top level, and Kalibr's CLI model names.
    let single = "camera_model: pinhole-equi
intrinsics: [286.18, 286.48, 421.37, 403.92]
distortion_coeffs: [-0.0112, 0.0498, -0.0471, 0.0093]
resolution: [848, 800]
";
    let (cal, format) = parse(single).unwrap();
    assert_eq!(format, CalibFormat::Kalibr);
    assert_eq!(fisheye_of(&cal), FISHEYE_K);
    let none = "cam0:
  camera_model: pinhole
  distortion_model: none
  distortion_coeffs: []
  intrinsics: [500, 500, 320, 240]
";
    let (cal, _) = parse(none).unwrap();
    assert!(cal.model.distortion.is_identity());
    assert_eq!(cal.image_size, None);
    let radtan = KALIBR
        .replace(
            "camera_model: pinhole\n  distortion_coeffs: [-0.0112",
            "camera_model: pinhole-radtan\n  distortion_coeffs: [-0.0112",
        )
        .replace("  distortion_model: equidistant\n", "");
    let (cal, _) = parse(&radtan).unwrap();
    assert!(!cal.model.distortion.is_fisheye());
}

#[test]
fn kalibr_bad_inputs_are_named() {
    error_says(
        &KALIBR.replace(
            "camera_model: pinhole\n  distortion_coeffs: [-0.0112",
            "camera_model: omni\n  distortion_coeffs: [-0.0112",
        ),
        &["`cam0.camera_model` must be pinhole", "\"omni\""],
    );
    error_says(
        &KALIBR.replace("distortion_model: equidistant", "distortion_model: fov"),
        &["distortion_model `fov`", "not one of OpenCV's"],
    );
    error_says(
        &KALIBR.replace("distortion_model: equidistant", "distortion_model: kb4"),
        &[
            "distortion_model `kb4`",
            "unknown model",
            "radtan, equidistant and none",
        ],
    );
    error_says(
        &KALIBR
            .replace("distortion_model: equidistant", "distortion_model: radtan")
            .replace("0.0093]", "0.0093, 0.001]"),
        &[
            "distortion_model `radtan`",
            "`cam0.distortion_coeffs` has 5 values",
            "4 (k1 k2 p1 p2)",
        ],
    );
    error_says(
        &KALIBR.replace(
            "camera_model: pinhole\n  distortion_coeffs: [-0.0112",
            "camera_model: pinhole-radtan\n  distortion_coeffs: [-0.0112",
        ),
        &[
            "distortion_model `equidistant`",
            "pinhole-radtan, which means radtan",
        ],
    );
    error_says(
        &KALIBR.replace(
            "[286.18, 286.48, 421.37, 403.92]",
            "[286.18, 286.48, 421.37]",
        ),
        &["`cam0.intrinsics` is 1x3", "[fu, fv, pu, pv]"],
    );
    error_says(
        &KALIBR.replace(
            "[286.18, 286.48, 421.37, 403.92]",
            "[0.0, 286.48, 421.37, 403.92]",
        ),
        &["`cam0.intrinsics`", "fx = 0"],
    );
    error_says(
        &KALIBR.replace("[286.18, 286.48", "[.nan, 286.48"),
        &["`cam0.intrinsics[0]`", "not a finite number"],
    );
    error_says(
        &KALIBR.replace("resolution: [848, 800]", "resolution: [848]"),
        &["`cam0.resolution` must be [width, height]"],
    );
    error_says(
        &KALIBR.replace("resolution: [848, 800]", "resolution: [848, 0]"),
        &["`cam0.resolution`", "zero side"],
    );
    error_says(
        &KALIBR.replace("  distortion_model: equidistant\n", ""),
        &["missing field `cam0.distortion_model`"],
    );
    error_says(
        &KALIBR.replace(
            "  distortion_coeffs: [-0.0112, 0.0498, -0.0471, 0.0093]\n",
            "",
        ),
        &["missing field `cam0.distortion_coeffs`"],
    );
    error_says(
        &KALIBR.replace("  intrinsics: [286.18", "  intrinsic: [286.18"),
        &["missing field `cam0.intrinsics`", "intrinsic"],
    );
    error_says(
        "cam0: 5\ncam1:\n  intrinsics: [1, 1, 1, 1]\n",
        &["`cam0` must be a Kalibr camera"],
    );
}

#[test]
fn writers_mark_the_fisheye_model_as_each_tool_does() {
    let (fisheye, _) = parse(OPENCV_FISHEYE).unwrap();
    let opencv = format_calibration(&fisheye, CalibFormat::OpenCvYaml);
    assert!(
        opencv.contains("fisheye_model: 1\ncamera_matrix:"),
        "{opencv}"
    );
    assert!(
        opencv.contains(
            "distortion_coefficients: !!opencv-matrix\n   rows: 4\n   cols: 1\n   dt: d\n"
        ),
        "{opencv}"
    );
    let ros = format_calibration(&fisheye, CalibFormat::RosYaml);
    assert!(
        ros.contains(
            "distortion_model: equidistant\ndistortion_coefficients:\n  rows: 1\n  cols: 4\n"
        ),
        "{ros}"
    );
    let json = format_calibration(&fisheye, CalibFormat::Json);
    assert!(json.contains("\n  \"model\": \"fisheye\",\n"), "{json}");
    let kalibr = format_calibration(&fisheye, CalibFormat::Kalibr);
    assert_eq!(
        kalibr,
        "cam0:
  cam_overlaps: []
  camera_model: pinhole
  distortion_coeffs: [-0.0112, 0.0498, -0.0471, 0.0093]
  distortion_model: equidistant
  intrinsics: [286.18, 286.48, 421.37, 403.92]
  resolution: [848, 800]
"
    );
    // The standard model's text has no marker (and reads in builds without the field).
    let (standard, _) = parse(OPENCV).unwrap();
    assert!(!format_calibration(&standard, CalibFormat::OpenCvYaml).contains("fisheye_model"));
    assert!(!format_calibration(&standard, CalibFormat::Json).contains("\"model\""));
    assert!(format_calibration(&standard, CalibFormat::RosYaml)
        .contains("distortion_model: plumb_bob\n"));
}

#[test]
fn kalibr_refuses_what_it_cannot_hold() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("camchain.yaml");
    let (cal, _) = parse(OPENCV).unwrap(); // 5 coefficients, k3 = -0.024
    let refuse = |cal: &Calibration, needle: &str| {
        let err = write_calibration(&path, cal, CalibFormat::Kalibr).unwrap_err();
        let msg = err.to_string();
        assert!(
            msg.contains(&path.display().to_string())
                && msg.contains("Kalibr camchain YAML cannot hold this calibration")
                && msg.contains(needle),
            "{msg}"
        );
        assert!(!path.exists());
    };
    refuse(&cal, "5 standard coefficients");
    let mut skewed = parse(OPENCV_FISHEYE).unwrap().0;
    skewed.model.intrinsics.skew = 0.5;
    refuse(&skewed, "no skew");
    let mut sizeless = parse(OPENCV_FISHEYE).unwrap().0;
    sizeless.image_size = None;
    refuse(&sizeless, "no image size");
    // k3 fixed at zero is radtan's camera.
    let mut k3_zero = cal;
    let mut d = k3_zero.model.distortion.coeffs().to_vec();
    d[4] = 0.0;
    k3_zero.model.distortion = Distortion::from_coeffs(&d).unwrap();
    write_calibration(&path, &k3_zero, CalibFormat::Kalibr).unwrap();
    let back = read_calibration(&path).unwrap();
    assert_eq!(back.model.distortion.coeffs(), &d[..4]);
    assert_eq!(format_limitation(&k3_zero, CalibFormat::OpenCvYaml), None);
}

// ---- files ----

#[test]
fn file_level_problems_name_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let check = |path: &Path, needle: &str| {
        let msg = read_calibration(path).unwrap_err().to_string();
        assert!(msg.contains(&path.display().to_string()), "{msg}");
        assert!(msg.contains(needle), "lacks {needle:?}: {msg}");
    };
    check(&dir.path().join("absent.yml"), "No such file");
    check(dir.path(), "is a directory");
    let p = dir.path().join("garbage.bin");
    std::fs::write(&p, [0x89u8, b'P', b'N', b'G', 0, 0, 0, 13, 0xff, 0xfe]).unwrap();
    check(&p, "binary data");
    let p = dir.path().join("latin1.yml");
    std::fs::write(&p, b"camera_name: caf\xe9\n").unwrap();
    check(&p, "not UTF-8");
    let p = dir.path().join("empty.yml");
    std::fs::write(&p, b"").unwrap();
    check(&p, "empty");
    let p = dir.path().join("bom.yml");
    std::fs::write(&p, [b"\xEF\xBB\xBF".as_slice(), OPENCV.as_bytes()].concat()).unwrap();
    assert!(read_calibration(&p).is_ok());
}

#[test]
fn write_is_atomic_and_leaves_no_temporary_file() {
    let dir = tempfile::tempdir().unwrap();
    let (cal, _) = parse(OPENCV).unwrap();
    let path = dir.path().join("out.yml");
    std::fs::write(&path, "old contents").unwrap();
    write_calibration(&path, &cal, CalibFormat::OpenCvYaml).unwrap();
    assert_eq!(read_calibration(&path).unwrap(), cal);
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, vec![std::ffi::OsString::from("out.yml")]);
    let err = write_calibration(dir.path(), &cal, CalibFormat::Json).unwrap_err();
    assert!(err.to_string().contains("is a directory"), "{err}");
    let err = write_calibration(
        &dir.path().join("no/such/dir/x.yml"),
        &cal,
        CalibFormat::Json,
    )
    .unwrap_err();
    assert!(err.to_string().contains("no/such/dir"), "{err}");
}

#[test]
fn write_rejects_invalid_values() {
    let (mut cal, _) = parse(OPENCV).unwrap();
    cal.model.intrinsics.fx = f64::NAN;
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("x.json");
    let err = write_calibration(&path, &cal, CalibFormat::Json).unwrap_err();
    assert!(err.to_string().contains("fx"), "{err}");
    assert!(!path.exists());
    let (mut cal, _) = parse(OPENCV).unwrap();
    cal.rms_px = Some(-1.0);
    assert!(write_calibration(&path, &cal, CalibFormat::Json).is_err());
}

#[test]
fn opencv_writer_matches_the_sample_text() {
    // OPENCV is cv2.FileStorage's own output for these values.
    let (cal, _) = parse(OPENCV).unwrap();
    assert_eq!(format_calibration(&cal, CalibFormat::OpenCvYaml), OPENCV);
}

#[test]
fn shortest_float_reads_back_in_every_yaml_reader() {
    assert_eq!(shortest_float(1.0), "1.0");
    assert_eq!(shortest_float(-0.0), "-0.0");
    assert_eq!(shortest_float(1e-7), "1.0e-07");
    assert_eq!(shortest_float(1.5e300), "1.5e+300");
    assert_eq!(shortest_float(0.1), "0.1");
    assert_eq!(shortest_float(123456.789), "123456.789");
}

#[test]
fn awkward_camera_names_round_trip_in_every_format() {
    let (mut cal, _) = parse(OPENCV).unwrap();
    for name in [
        "tab\there \"q\" back\\slash it's",
        "new\nline\r\u{1}\u{1f}\u{7f}\u{85}\u{feff}",
        "ünïcødé カメラ",
        " padded ",
        "null",
        "- dash",
        "#hash: colon",
        "",
    ] {
        cal.camera_name = Some(name.to_string());
        for format in [
            CalibFormat::OpenCvYaml,
            CalibFormat::RosYaml,
            CalibFormat::Json,
        ] {
            let text = format_calibration(&cal, format);
            let (back, _) =
                parse(&text).unwrap_or_else(|e| panic!("{format} {name:?}: {e}\n{text}"));
            assert_eq!(back.camera_name.as_deref(), Some(name), "{format}\n{text}");
        }
    }
}

// ---- round trips ----

use crate::test_strategies::{finite, kb_coefficient, positive};

/// A fisheye coefficient: [`kb_coefficient`], or an exact zero of either sign, or the smallest
/// subnormal.
fn fisheye_coeff() -> impl Strategy<Value = f64> {
    prop_oneof![
        4 => kb_coefficient(0..60),
        1 => prop::sample::select(vec![0.0, -0.0, 5e-324]),
    ]
}

/// A distortion of either model: the standard one with any OpenCV count and arbitrary finite
/// values, or the fisheye one with four coefficients.
fn distortion() -> impl Strategy<Value = Option<Distortion>> {
    prop_oneof![
        (
            prop::sample::select(vec![0usize, 4, 5, 8, 12, 14]),
            prop::collection::vec(finite(), 14),
        )
            // A huge tilt can make the tilt matrix singular: such a vector is not a camera.
            .prop_map(|(n, coeffs)| Distortion::from_coeffs(&coeffs[..n]).ok()),
        prop::array::uniform4(fisheye_coeff()).prop_map(|k| Distortion::fisheye(k).ok()),
    ]
}

prop_compose! {
    fn calibration()(
        fx in positive(), fy in positive(), cx in finite(), cy in finite(),
        skew in prop_oneof![Just(0.0), finite()],
        distortion in distortion(),
        size in prop::option::of((1u32.., 1u32..)),
        rms in prop::option::of(positive()),
        name in prop::option::of("[ -~]{0,20}"),
    ) -> Option<Calibration> {
        let intrinsics = Intrinsics::new(fx, fy, cx, cy, skew).ok()?;
        Some(Calibration {
            model: CameraModel::new(intrinsics, distortion?).ok()?,
            image_size: size.map(|(w, h)| ImageSize::new(w, h).unwrap()),
            rms_px: rms,
            camera_name: name,
        })
    }
}

/// Bit-level equality, so that -0.0 and 0.0 differ; the lens model must match too.
fn same_bits(a: &Calibration, b: &Calibration) -> bool {
    let bits = |c: &Calibration| {
        let k = c.model.intrinsics;
        let mut v: Vec<u64> = [k.fx, k.fy, k.cx, k.cy, k.skew]
            .iter()
            .map(|x| x.to_bits())
            .collect();
        v.extend(c.model.distortion.coeffs().iter().map(|x| x.to_bits()));
        v.push(c.model.distortion.coeffs().len() as u64);
        v
    };
    a.model.distortion.lens() == b.model.distortion.lens()
        && bits(a) == bits(b)
        && a.image_size == b.image_size
        && a.rms_px.map(f64::to_bits) == b.rms_px.map(f64::to_bits)
        && a.camera_name == b.camera_name
}

/// What a Kalibr file holds of `cal` (which Kalibr can hold): no skew (a -0.0 skew reads back
/// as 0.0), the standard model's k1 k2 p1 p2 without its zero tail, no RMS, no name.
fn as_kalibr_holds_it(cal: &Calibration) -> Calibration {
    let mut out = cal.clone();
    out.model.intrinsics.skew = 0.0;
    let d = cal.model.distortion;
    if !d.is_fisheye() && d.coeffs().len() > 4 {
        out.model.distortion = Distortion::from_coeffs(&d.coeffs()[..4]).unwrap();
    }
    out.rms_px = None;
    out.camera_name = None;
    out
}

const ALL_FORMATS: [CalibFormat; 4] = [
    CalibFormat::OpenCvYaml,
    CalibFormat::RosYaml,
    CalibFormat::Json,
    CalibFormat::Kalibr,
];

/// Writes `cal` in `format` and checks it reads back bit for bit, with its lens model.
fn check_round_trip(cal: &Calibration, format: CalibFormat) -> Result<(), TestCaseError> {
    let text = format_calibration(cal, format);
    let (back, detected) =
        parse(&text).map_err(|e| TestCaseError::fail(format!("{format}: {e}\n{text}")))?;
    prop_assert_eq!(detected, format);
    let expected = match format {
        CalibFormat::RosYaml => Calibration {
            rms_px: None, // ROS files have no RMS field
            ..cal.clone()
        },
        CalibFormat::Kalibr => as_kalibr_holds_it(cal),
        CalibFormat::OpenCvYaml | CalibFormat::Json => cal.clone(),
    };
    prop_assert!(
        same_bits(&back, &expected),
        "{}:\n{}\n{:?}\n{:?}",
        format,
        text,
        back,
        expected
    );
    Ok(())
}

proptest! {
    #![proptest_config(crate::test_seed::config(400))]

    #[test]
    fn every_format_round_trips_bit_exactly(cal in calibration()) {
        let Some(cal) = cal else { return Ok(()) };
        for format in ALL_FORMATS {
            if format_limitation(&cal, format).is_some() {
                // Refused by write_calibration (see kalibr_refuses_what_it_cannot_hold).
                prop_assert_eq!(format, CalibFormat::Kalibr);
                continue;
            }
            check_round_trip(&cal, format)?;
        }
    }

    /// Cameras Kalibr can hold (no skew, radtan or fisheye, an image size), which the test
    /// above draws only now and then.
    #[test]
    fn kalibr_round_trips_bit_exactly(
        fx in positive(), fy in positive(), cx in finite(), cy in finite(),
        negative_zero_skew in any::<bool>(),
        fisheye in prop::array::uniform4(fisheye_coeff()),
        radtan in prop::collection::vec(finite(), 4),
        tail in prop::sample::select(vec![None, Some(0.0), Some(-0.0)]),
        which in 0usize..3,
        size in (1u32.., 1u32..),
    ) {
        let skew = if negative_zero_skew { -0.0 } else { 0.0 };
        let distortion = match which {
            0 => Distortion::fisheye(fisheye).unwrap(),
            1 => {
                let mut d = radtan.clone();
                d.extend(tail); // OpenCV's 5-vector with k3 fixed at zero
                Distortion::from_coeffs(&d).unwrap()
            }
            _ => Distortion::none(),
        };
        let cal = Calibration {
            model: CameraModel::new(Intrinsics::new(fx, fy, cx, cy, skew).unwrap(), distortion)
                .unwrap(),
            image_size: Some(ImageSize::new(size.0, size.1).unwrap()),
            rms_px: Some(0.5),
            camera_name: Some("cam".into()),
        };
        prop_assert_eq!(format_limitation(&cal, CalibFormat::Kalibr), None);
        check_round_trip(&cal, CalibFormat::Kalibr)?;
    }
}

proptest! {
    #![proptest_config(crate::test_seed::config(500))]

    #[test]
    fn mangled_files_give_errors_not_panics(
        which in 0usize..8,
        cuts in prop::collection::vec((0.0f64..1.0, 0usize..8, "[ -~\n]{0,3}"), 1..4),
    ) {
        let mut text = [
            OPENCV, ROS, JSON, XML_SAMPLE, OPENCV_FISHEYE, XML_FISHEYE, ROS_FISHEYE, KALIBR,
        ][which]
            .to_string();
        for (at, len, insert) in cuts {
            let mut start = ((text.len() as f64) * at) as usize;
            while !text.is_char_boundary(start) {
                start -= 1;
            }
            let mut end = (start + len).min(text.len());
            while !text.is_char_boundary(end) {
                end += 1;
            }
            text.replace_range(start..end, &insert);
        }
        // Either outcome is fine; an error must name the file.
        if let Err(e) = parse(&text) {
            prop_assert!(e.to_string().contains(PATH), "{}", e);
        }
    }

    #[test]
    fn arbitrary_text_gives_errors_not_panics(text in "\\PC{0,200}") {
        if let Err(e) = parse(&text) {
            prop_assert!(e.to_string().contains(PATH), "{}", e);
        }
    }
}

const XML_SAMPLE: &str = r#"<?xml version="1.0"?>
<opencv_storage>
<image_width>640</image_width>
<image_height>480</image_height>
<camera_matrix type_id="opencv-matrix">
  <rows>3</rows>
  <cols>3</cols>
  <dt>d</dt>
  <data>
    800.5 0. 319.5 0. 801.25 239.5 0. 0. 1.</data></camera_matrix>
<distortion_coefficients type_id="opencv-matrix">
  <rows>1</rows>
  <cols>5</cols>
  <dt>d</dt>
  <data>
    0.1 -0.2 1e-05 0. 0.5</data></distortion_coefficients>
</opencv_storage>
"#;
