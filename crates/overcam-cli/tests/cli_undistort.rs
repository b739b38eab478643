//! `overcam undistort` end to end: the written image equals the library's `Undistorter`
//! output (which `tests/opencv_remap.rs` checks against OpenCV), and bad input is reported per
//! file with the right exit code while the other inputs are still processed.

use image::GrayImage;
use overcam::camera::{read_calibration, Undistorter};
use std::path::Path;
use std::process::Command;

const CALIB: &str = "%YAML:1.0
---
image_width: 64
image_height: 48
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 60., 0., 31.5, 0., 60., 23.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 1
   cols: 5
   dt: d
   data: [ -0.3, 0.1, 0.001, -0.002, 0. ]
";

fn overcam(args: &[&std::ffi::OsStr]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .output()
        .expect("run overcam")
}

fn test_image(w: u32, h: u32) -> GrayImage {
    GrayImage::from_fn(w, h, |x, y| image::Luma([((x * 7 + y * 13) % 251) as u8]))
}

fn setup(dir: &Path) {
    std::fs::write(dir.join("cam.yaml"), CALIB).unwrap();
    test_image(64, 48).save(dir.join("a.png")).unwrap();
    test_image(64, 48).save(dir.join("b.png")).unwrap();
    test_image(32, 32).save(dir.join("small.png")).unwrap();
    std::fs::write(dir.join("junk.png"), b"this is not a png").unwrap();
}

#[test]
fn output_equals_the_library_undistorter() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let out_path = dir.path().join("out.png");
    let out = overcam(&[
        "undistort".as_ref(),
        "--calib".as_ref(),
        dir.path().join("cam.yaml").as_os_str(),
        dir.path().join("a.png").as_os_str(),
        "-o".as_ref(),
        out_path.as_os_str(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cal = read_calibration(&dir.path().join("cam.yaml")).unwrap();
    let size = cal.image_size.unwrap();
    let und = Undistorter::new(&cal.model, size, &cal.model.intrinsics).unwrap();
    let expected = und.undistort_gray(&test_image(64, 48)).unwrap();
    let got = image::open(&out_path).unwrap().to_luma8();
    assert_eq!(got, expected);
}

#[test]
fn bad_inputs_are_reported_and_the_rest_processed() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let outdir = dir.path().join("out");
    std::fs::create_dir(&outdir).unwrap();
    let p = |n: &str| dir.path().join(n);
    let out = overcam(&[
        "undistort".as_ref(),
        "--calib".as_ref(),
        p("cam.yaml").as_os_str(),
        p("a.png").as_os_str(),
        p("junk.png").as_os_str(),
        p("missing.png").as_os_str(),
        p("small.png").as_os_str(),
        p("b.png").as_os_str(),
        "-o".as_ref(),
        outdir.as_os_str(),
    ]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "stderr: {stderr}");
    assert!(outdir.join("a.png").is_file() && outdir.join("b.png").is_file());
    for name in ["junk.png", "missing.png", "small.png"] {
        assert!(
            stderr.contains(name),
            "stderr does not name {name}: {stderr}"
        );
        assert!(!outdir.join(name).exists());
    }
    assert!(
        stderr.contains("32x32") && stderr.contains("64x48"),
        "{stderr}"
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(stdout.lines().count(), 5, "{stdout}");
    assert_eq!(stdout.matches("\"error\"").count(), 3, "{stdout}");
}

/// Several images on several threads: the same lines in the same order and the same pixels
/// as on one thread (each size's undistortion built once and shared).
#[test]
fn several_threads_write_the_same_outputs_in_order() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let d = dir.path();
    let mut inputs = vec!["junk.png".to_string(), "small.png".to_string()];
    for k in 0..6 {
        let name = format!("i{k}.png");
        let img = GrayImage::from_fn(64, 48, |x, y| {
            image::Luma([((x * (k + 3) + y * 11) % 253) as u8])
        });
        img.save(d.join(&name)).unwrap();
        inputs.insert(1 + k as usize, name);
    }
    let run = |threads: &str| {
        let outdir = d.join(format!("out{threads}"));
        std::fs::create_dir(&outdir).unwrap();
        let mut args: Vec<std::ffi::OsString> = vec![
            "undistort".into(),
            "--threads".into(),
            threads.into(),
            "--calib".into(),
            d.join("cam.yaml").into_os_string(),
            "-o".into(),
            outdir.clone().into_os_string(),
        ];
        args.extend(inputs.iter().map(|m| d.join(m).into_os_string()));
        let refs: Vec<&std::ffi::OsStr> = args.iter().map(|a| a.as_os_str()).collect();
        let out = overcam(&refs);
        assert_eq!(
            out.status.code(),
            Some(1),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout).replace(&format!("out{threads}"), "out");
        let pixels: Vec<Vec<u8>> = inputs[1..7]
            .iter()
            .map(|m| image::open(outdir.join(m)).unwrap().to_luma8().into_raw())
            .collect();
        (text, pixels)
    };
    let (text, pixels) = run("1");
    let names: Vec<&str> = text
        .lines()
        .map(|l| {
            let v: serde_json::Value = serde_json::from_str(l).unwrap();
            let image = v["image"].as_str().unwrap().to_string();
            inputs
                .iter()
                .find(|m| image.ends_with(m.as_str()))
                .unwrap()
                .as_str()
        })
        .collect();
    assert_eq!(names, inputs.iter().map(String::as_str).collect::<Vec<_>>());
    assert_eq!(run("2"), (text.clone(), pixels.clone()));
    assert_eq!(run("3"), (text, pixels));
}

/// JPEG outputs: OpenCV's default quality 95 (4:2:0), `--jpeg-quality` honoured, the decoded
/// pixels (image crate) close to the undistorted image (measured on this smooth image: mean
/// 0.20 and worst 1 grey level at 95, 1.20 and 5 at 40), a lower quality a smaller file, and
/// a quality outside 1..100 refused.
#[test]
fn jpeg_outputs_follow_the_quality() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let d = dir.path();
    let smooth = GrayImage::from_fn(64, 48, |x, y| {
        let (fx, fy) = (x as f64 / 63.0, y as f64 / 47.0);
        image::Luma([(40.0 + 150.0 * fx * fy + 50.0 * (6.0 * fx).sin().abs()) as u8])
    });
    smooth.save(d.join("smooth.png")).unwrap();
    let cal = read_calibration(&d.join("cam.yaml")).unwrap();
    let und = Undistorter::new(&cal.model, cal.image_size.unwrap(), &cal.model.intrinsics).unwrap();
    let expected = und.undistort_gray(&smooth).unwrap();
    let run = |name: &str, quality: Option<&str>| {
        let out_path = d.join(name);
        let mut args: Vec<&std::ffi::OsStr> = vec!["undistort".as_ref(), "--calib".as_ref()];
        let calib = d.join("cam.yaml");
        let input = d.join("smooth.png");
        args.push(calib.as_os_str());
        if let Some(q) = quality {
            args.push("--jpeg-quality".as_ref());
            args.push(q.as_ref());
        }
        args.push(input.as_os_str());
        args.push("-o".as_ref());
        args.push(out_path.as_os_str());
        let out = overcam(&args);
        (out, out_path)
    };
    let error = |path: &Path| {
        let got = image::open(path).unwrap().to_luma8();
        let diffs: Vec<i32> = got
            .as_raw()
            .iter()
            .zip(expected.as_raw())
            .map(|(a, b)| (*a as i32 - *b as i32).abs())
            .collect();
        let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
        (mean, *diffs.iter().max().unwrap())
    };
    let (out, q95) = run("q95.jpg", None);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (mean, worst) = error(&q95);
    assert!(
        mean < 0.6 && worst <= 4,
        "quality 95: mean {mean}, worst {worst}"
    );
    let (out, q40) = run("q40.jpg", Some("40"));
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let (mean40, worst40) = error(&q40);
    assert!(
        mean40 < 1.5 && worst40 <= 8,
        "quality 40: mean {mean40}, worst {worst40}"
    );
    let size = |p: &Path| std::fs::metadata(p).unwrap().len();
    assert!(size(&q40) < size(&q95), "{} >= {}", size(&q40), size(&q95));
    let (out, _) = run("q0.jpg", Some("0"));
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("--jpeg-quality"));
}

#[test]
fn missing_output_folder_and_bad_calibration_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let p = |n: &str| dir.path().join(n);
    let out = overcam(&[
        "undistort".as_ref(),
        "--calib".as_ref(),
        p("cam.yaml").as_os_str(),
        p("a.png").as_os_str(),
        p("b.png").as_os_str(),
        "-o".as_ref(),
        p("no/such/folder").as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("no/such/folder"));

    std::fs::write(
        p("bad.yaml"),
        CALIB.replace("camera_matrix", "camera_matix"),
    )
    .unwrap();
    let out = overcam(&[
        "undistort".as_ref(),
        "--calib".as_ref(),
        p("bad.yaml").as_os_str(),
        p("a.png").as_os_str(),
        "-o".as_ref(),
        p("x.png").as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("bad.yaml") && stderr.contains("camera_matrix"),
        "{stderr}"
    );
    assert!(!stderr.contains("panicked"), "{stderr}");
}

#[test]
fn alpha_out_of_range_is_rejected() {
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let p = |n: &str| dir.path().join(n);
    let out = overcam(&[
        "undistort".as_ref(),
        "--calib".as_ref(),
        p("cam.yaml").as_os_str(),
        "--alpha".as_ref(),
        "1.5".as_ref(),
        p("a.png").as_os_str(),
        "-o".as_ref(),
        p("x.png").as_os_str(),
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("alpha"));
}

/// A cv::fisheye calibration as the OpenCV tutorial writes it (fisheye_model: 1, 4x1 D).
const FISHEYE_CALIB: &str = "%YAML:1.0
---
image_width: 64
image_height: 48
fisheye_model: 1
camera_matrix: !!opencv-matrix
   rows: 3
   cols: 3
   dt: d
   data: [ 30., 0., 31.5, 0., 30., 23.5, 0., 0., 1. ]
distortion_coefficients: !!opencv-matrix
   rows: 4
   cols: 1
   dt: d
   data: [ -0.01, 0.03, -0.02, 0.004 ]
";

/// A fisheye file goes through the fisheye maps: with the calibration's matrix, with
/// --balance (estimateNewCameraMatrixForUndistortRectify) and with --fov-scale alone; the
/// standard model's --alpha is refused with the reason, as are --balance on a standard file
/// and a balance outside [0, 1].
#[test]
fn fisheye_calibrations_undistort_with_their_own_options() {
    use overcam::camera::fisheye::estimate_new_camera_matrix;
    use overcam::camera::{Intrinsics, UndistortMode};
    let dir = tempfile::tempdir().unwrap();
    setup(dir.path());
    let fish = dir.path().join("fish.yaml");
    std::fs::write(&fish, FISHEYE_CALIB).unwrap();
    let cal = read_calibration(&fish).unwrap();
    assert!(cal.model.distortion.is_fisheye());
    let size = cal.image_size.unwrap();
    let run = |extra: &[&str], out: &Path| {
        let mut args: Vec<&std::ffi::OsStr> =
            vec!["undistort".as_ref(), "--calib".as_ref(), fish.as_os_str()];
        args.extend(extra.iter().map(|a| std::ffi::OsStr::new(*a)));
        args.push(dir.path().join("a.png").into_os_string().leak());
        args.push("-o".as_ref());
        args.push(out.as_os_str());
        overcam(&args)
    };
    let balance = estimate_new_camera_matrix(
        &cal.model,
        size,
        None,
        0.5,
        None,
        1.0,
        UndistortMode::Accurate {
            max_iterations: 50,
            tolerance_px: 1e-9,
        },
    )
    .unwrap();
    let k = cal.model.intrinsics;
    for (extra, new_k) in [
        (&[][..], k),
        (&["--balance", "0.5"][..], balance),
        (
            &["--fov-scale", "2"][..],
            Intrinsics::new(k.fx / 2.0, k.fy / 2.0, k.cx, k.cy, 0.0).unwrap(),
        ),
    ] {
        let out_path = dir.path().join("fish_out.png");
        let out = run(extra, &out_path);
        assert!(
            out.status.success(),
            "{extra:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let und = Undistorter::new(&cal.model, size, &new_k).unwrap();
        let expected = und.undistort_gray(&test_image(64, 48)).unwrap();
        assert_eq!(
            image::open(&out_path).unwrap().to_luma8(),
            expected,
            "{extra:?}"
        );
    }
    let out = run(&["--alpha", "0.5"], &dir.path().join("x.png"));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--balance"));
    let out = run(&["--balance", "1.5"], &dir.path().join("x.png"));
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("outside [0, 1]"));
    let standard = overcam(&[
        "undistort".as_ref(),
        "--calib".as_ref(),
        dir.path().join("cam.yaml").as_os_str(),
        "--balance".as_ref(),
        "0.5".as_ref(),
        dir.path().join("a.png").as_os_str(),
        "-o".as_ref(),
        dir.path().join("y.png").as_os_str(),
    ]);
    assert!(!standard.status.success());
    assert!(String::from_utf8_lossy(&standard.stderr).contains("--alpha"));
}
