//! Fisheye calibration against ground truth, rendered in-process: a T265-like lens
//! (`overcam_sim::FisheyeLens::T265`, 848×800, f ≈ 286 px, k = [−0.0045, 0.038, −0.036,
//! 0.0061], a 190° image circle), [`VIEWS`] views of a 9×6 board of 40 mm squares spread over
//! the field by `spread_board_views` (a quarter reaching 90 % or more of the way to the image
//! border or circle, outermost corners up to 91° from the axis, tilts up to 60°), 3×3
//! supersampling, room lighting (and again in low light), blur σ = 0.8 px, grey noise σ = 2.
//! Our detector
//! (`find_chessboard`), then `refine_corners_adaptive` (the calibration refinement of
//! `overcam calibrate`: per-corner half-windows of a quarter of the distance to the nearest
//! corner, 4..=11 px; the squares shrink to 9 px near the rim, where the usual 23×23 window reaches
//! the neighbouring corners and biases them), then `calibrate` with the fisheye model.
//!
//! Checks against the truth:
//! - [`FOCAL_REL`]: fx and fy within 0.5 % (issue 17's bound);
//! - [`LENS_MEAN_PX`]: the recovered lens within 0.1 px mean (issue 17): on a 10 px grid over
//!   the image, inside the image circle and no farther from the principal point than the
//!   farthest detected corner, the distance between the pixel and the estimate's projection of
//!   the true model's ray there (`ray_from_pixel` on the truth, `project_points` on the
//!   estimate; as `src/calib/calibrate.rs`'s `lens_error_px`);
//! - [`MIN_FOUND`]: our detector finds at least 18 of the 20 views, and each found view's
//!   corners lie within [`CORNER_MEAN_PX`] mean of the truth (either order: the board's
//!   half-turn symmetry).
//!
//! Measured when written, this seed: 20 of 20 found, corners 0.031–0.091 px mean per view,
//! fx −0.018 %, fy −0.021 %, lens error 0.075 px; about 2 s in the dev profile. Over seeds
//! 1–8 (same settings): 18–20 of 20 found (the misses are all tilted 43–58°, most with the
//! outermost corner at 85–98 % of the way to the image circle), focal within 0.04 %, lens
//! error 0.015–0.077 px. With 12 views the principal point is loose enough (σ ≈ 0.1 px) that
//! the lens error reaches 0.17–0.22 px on some seeds; with a fixed 11×11 refinement window it
//! reaches 0.38 px on this seed (corners biased 0.19 px mean on the 91° view), with a third
//! of the corner distance instead of a quarter 0.114 px on seed 5. In low light (same seed):
//! 19 of 20 found, fx −0.031 %, fy −0.037 %, lens error 0.081 px.

use nalgebra::{Point2, Vector2, Vector3};
use overcam::calib::{
    calibrate, find_chessboard, refine_corners_adaptive, BoardSize, CalibrationOptions,
    ChessboardParams, SubpixCriteria, View,
};
use overcam::camera::fisheye::ray_from_pixel;
use overcam::camera::{project_points, CameraModel, ImageSize, LensModel};
use overcam_sim::{
    chessboard_scene, spread_board_views, BoardPoseOptions, Chessboard, FisheyeLens, Lighting,
    SimRng,
};

/// Relative bound on fx and fy against the truth.
const FOCAL_REL: f64 = 0.005;
/// Bound on the mean lens error over the covered area, pixels.
const LENS_MEAN_PX: f64 = 0.1;
/// Views our detector must find (of [`VIEWS`]).
const MIN_FOUND: usize = 18;
/// Views rendered.
const VIEWS: usize = 20;
/// Sub-samples per pixel side.
const SUPERSAMPLING: u32 = 3;
/// Seed of the poses.
const SEED: u64 = 1;
/// Mean corner error of a found view against the truth (blur, noise, 3×3 supersampling:
/// measured up to 0.11 px over seeds 1–8), pixels.
const CORNER_MEAN_PX: f64 = 0.15;
/// Grid step of the lens error, pixels.
const GRID_PX: usize = 10;

/// Mean distance between detected and true corners, in the true order or reversed.
fn corner_error(found: &[Point2<f64>], truth: &[Point2<f64>]) -> f64 {
    let mean = |rev: bool| {
        (0..truth.len())
            .map(|i| {
                let f = if rev {
                    found[found.len() - 1 - i]
                } else {
                    found[i]
                };
                (f - truth[i]).norm()
            })
            .sum::<f64>()
            / truth.len() as f64
    };
    mean(false).min(mean(true))
}

/// The mean lens error (see the module doc), and the number of grid pixels it covers.
fn lens_error_px(
    truth: &CameraModel,
    estimate: &CameraModel,
    size: ImageSize,
    max_theta: f64,
    views: &[View],
) -> (f64, usize) {
    let c = Vector2::new(truth.intrinsics.cx, truth.intrinsics.cy);
    let seen = views
        .iter()
        .flat_map(|v| &v.image_points)
        .map(|p| (p - c).norm())
        .fold(0.0, f64::max);
    let (mut sum, mut n) = (0.0, 0);
    for y in (0..size.height as usize).step_by(GRID_PX) {
        for x in (0..size.width as usize).step_by(GRID_PX) {
            let p = Vector2::new(x as f64, y as f64);
            if (p - c).norm() > seen {
                continue;
            }
            let Ok(ray) = ray_from_pixel(truth, p) else {
                continue;
            };
            if ray.x.hypot(ray.y).atan2(ray.z) > max_theta {
                continue;
            }
            let q = project_points(estimate, &Vector3::zeros(), &Vector3::zeros(), &[ray])
                .expect("the estimate projects every ray the truth sees");
            sum += (q[0] - p).norm();
            n += 1;
        }
    }
    (sum / n as f64, n)
}

#[test]
fn fisheye_set_calibrates_to_the_truth() -> Result<(), Box<dyn std::error::Error>> {
    calibrates_to_the_truth(Lighting::room())
}

/// The same views in low light: ink 8 and paper 70 grey levels (a fifth of the room's
/// contrast), a lighting gradient and vignetting, as `render_chessboards --dim`.
#[test]
fn low_light_fisheye_set_calibrates_to_the_truth() -> Result<(), Box<dyn std::error::Error>> {
    calibrates_to_the_truth(Lighting {
        black_level: 8.0,
        white_level: 70.0,
        gradient: Vector2::new(0.3, -0.1),
        vignetting: 0.4,
    })
}

fn calibrates_to_the_truth(lighting: Lighting) -> Result<(), Box<dyn std::error::Error>> {
    let lens = FisheyeLens::T265;
    let renderer = lens.renderer(SUPERSAMPLING)?;
    let truth = *renderer.camera();
    let size = renderer.size();
    let max_theta = renderer.field_max_theta().ok_or("a fisheye renderer")?;
    let board = Chessboard::new(9, 6, 0.04)?;
    let poses = spread_board_views(
        &renderer,
        &board,
        VIEWS,
        &BoardPoseOptions::default(),
        &mut SimRng::new(SEED),
    )?;
    let pattern = BoardSize { cols: 9, rows: 6 };
    let criteria = SubpixCriteria {
        max_iterations: 30,
        epsilon: 0.001,
    };
    let mut views = Vec::new();
    let mut missed = Vec::new();
    for (i, pose) in poses.iter().enumerate() {
        let mut scene = chessboard_scene(&board, pose);
        scene.lighting = lighting;
        scene.blur_sigma_px = 0.8;
        scene.noise_sigma = 2.0;
        scene.seed = i as u64;
        let image = renderer.render(&scene)?.image;
        let describe = format!(
            "view {i}: tilt {:.0}°, centre {:.0}° and outermost corner {:.0}° from the axis, \
             reach {:.2}",
            pose.tilt_deg, pose.centre_theta_deg, pose.max_theta_deg, pose.reach
        );
        let Some(mut corners) = find_chessboard(&image, pattern, &ChessboardParams::default())?
        else {
            eprintln!("{describe}: NOT FOUND");
            missed.push(describe);
            continue;
        };
        let halves = refine_corners_adaptive(&image, &mut corners, pattern, criteria)?;
        let error = corner_error(&corners, &pose.corners);
        eprintln!(
            "{describe}: found (half-windows {}..={}), corners {error:.3} px mean from the truth",
            halves.iter().min().unwrap_or(&0),
            halves.iter().max().unwrap_or(&0)
        );
        assert!(
            error < CORNER_MEAN_PX,
            "{describe}: corner error {error} px"
        );
        views.push(View {
            object_points: board.object_points(),
            image_points: corners.iter().map(|p| Vector2::new(p.x, p.y)).collect(),
        });
    }
    eprintln!("our detector found {} of {VIEWS} views", views.len());
    assert!(
        views.len() >= MIN_FOUND,
        "found {} of {VIEWS}; missed {missed:?}",
        views.len()
    );
    let options = CalibrationOptions {
        lens: LensModel::Fisheye,
        ..Default::default()
    };
    let result = calibrate(&views, size, &options)?;
    let (k, t) = (result.model.intrinsics, truth.intrinsics);
    let (efx, efy) = (k.fx / t.fx - 1.0, k.fy / t.fy - 1.0);
    let (lens_px, grid) = lens_error_px(&truth, &result.model, size, max_theta, &views);
    eprintln!(
        "fisheye calibration: rms {:.3} px, fx {:+.4} %, fy {:+.4} %, cx {:+.3} px, cy {:+.3} px, \
         k {:?} (true {:?}), lens error {lens_px:.4} px mean over {grid} grid pixels, \
         {} rejected",
        result.rms,
        100.0 * efx,
        100.0 * efy,
        k.cx - t.cx,
        k.cy - t.cy,
        result.model.distortion.fisheye_coeffs(),
        truth.distortion.fisheye_coeffs(),
        result.rejected.len()
    );
    assert!(result.model.distortion.is_fisheye());
    assert!(
        efx.abs() < FOCAL_REL && efy.abs() < FOCAL_REL,
        "{k:?} vs {t:?}"
    );
    assert!(lens_px < LENS_MEAN_PX, "lens error {lens_px} px");
    Ok(())
}
