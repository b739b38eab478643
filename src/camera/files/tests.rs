//! Unit tests of the three formats: every bad input gives an error that names the file and the
//! problem; in-memory round trips are bit-exact (proptest).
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
    error_says(
        &ROS.replace("plumb_bob", "equidistant"),
        &["distortion_model `equidistant`", "fisheye"],
    );
    error_says(
        &ROS.replace("plumb_bob", "kannala"),
        &[
            "distortion_model `kannala`",
            "plumb_bob and rational_polynomial",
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

fn finite() -> impl Strategy<Value = f64> {
    use proptest::num::f64::{NEGATIVE, NORMAL, POSITIVE, SUBNORMAL, ZERO};
    POSITIVE | NEGATIVE | NORMAL | SUBNORMAL | ZERO
}

fn positive() -> impl Strategy<Value = f64> {
    use proptest::num::f64::{NORMAL, POSITIVE, SUBNORMAL};
    POSITIVE | NORMAL | SUBNORMAL
}

prop_compose! {
    fn calibration()(
        fx in positive(), fy in positive(), cx in finite(), cy in finite(),
        skew in prop_oneof![Just(0.0), finite()],
        n in prop::sample::select(vec![0usize, 4, 5, 8, 12, 14]),
        coeffs in prop::collection::vec(finite(), 14),
        size in prop::option::of((1u32.., 1u32..)),
        rms in prop::option::of(positive()),
        name in prop::option::of("[ -~]{0,20}"),
    ) -> Option<Calibration> {
        let intrinsics = Intrinsics::new(fx, fy, cx, cy, skew).ok()?;
        // A huge tilt can make the tilt matrix singular: such a vector is not a camera.
        let distortion = Distortion::from_coeffs(&coeffs[..n]).ok()?;
        Some(Calibration {
            model: CameraModel::new(intrinsics, distortion).ok()?,
            image_size: size.map(|(w, h)| ImageSize::new(w, h).unwrap()),
            rms_px: rms,
            camera_name: name,
        })
    }
}

/// Bit-level equality, so that -0.0 and 0.0 differ.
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
    bits(a) == bits(b)
        && a.image_size == b.image_size
        && a.rms_px.map(f64::to_bits) == b.rms_px.map(f64::to_bits)
        && a.camera_name == b.camera_name
}

proptest! {
    #![proptest_config(crate::test_seed::config(300))]

    #[test]
    fn every_format_round_trips_bit_exactly(cal in calibration()) {
        let Some(cal) = cal else { return Ok(()) };
        for format in [CalibFormat::OpenCvYaml, CalibFormat::RosYaml, CalibFormat::Json] {
            let text = format_calibration(&cal, format);
            let (back, detected) = parse(&text)
                .map_err(|e| TestCaseError::fail(format!("{format}: {e}\n{text}")))?;
            prop_assert_eq!(detected, format);
            let mut expected = cal.clone();
            if format == CalibFormat::RosYaml {
                expected.rms_px = None; // ROS files have no RMS field
            }
            prop_assert!(same_bits(&back, &expected), "{}:\n{}\n{:?}\n{:?}", format, text, back, expected);
        }
    }
}

proptest! {
    #![proptest_config(crate::test_seed::config(500))]

    #[test]
    fn mangled_files_give_errors_not_panics(
        which in 0usize..4,
        cuts in prop::collection::vec((0.0f64..1.0, 0usize..8, "[ -~\n]{0,3}"), 1..4),
    ) {
        let mut text = [OPENCV, ROS, JSON, XML_SAMPLE][which].to_string();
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
