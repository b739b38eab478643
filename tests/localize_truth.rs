//! Issue 6 (part 1): robot poses in the world frame against the exact truth of the rendered
//! arena (`overcam_sim::arena`: 1920x1080 with distortion, camera 1.5 m up, tilted 8° and
//! turned 20°, 5 cm DICT_4X4_50 markers, world marker id 0 at the origin, robot id 1 with its
//! marker 6 cm up driving a figure of eight, world marker covered in frames 600-629).
//!
//! Detection uses overcam's `Detector` with `CORNER_REFINE_SUBPIX` (OpenCV's parameters
//! otherwise); errors are position `hypot(dx, dy)` (mm) and |yaw| (degrees) of frames where
//! the robot is fully in view.
//!
//! - `the_scripts_subtraction_is_wrong_on_a_tilted_camera`: exact truth, no rendering; the
//!   original script's camera-frame subtraction against the rigid transform.
//! - `default_arena_meets_the_targets`: every frame of 0..`SEQ_END`, the hidden stretch
//!   600-629 included.
//!   The default localizer (planar, edge-refined corners, fused world) must reach the issue's
//!   `MEDIAN_POS_MM`, `MEDIAN_YAW_DEG` and `FLIP_DEG`; frames 600-629 must use the remembered
//!   world and still report the robot. Full-3D and planar, with and without fusion and edge
//!   refinement, are printed side by side.
//! - `floor_map_keeps_the_world_when_the_world_marker_is_hidden`: three more floor markers;
//!   with the world marker hidden the world comes from the others (seen, not remembered).
//! - `covariance_matches_the_spread_under_gaussian_corner_noise`: predicted σ of x, y, yaw
//!   against the spread of 400 estimates from exact corners plus Gaussian noise, within
//!   `COV_FACTOR` (measured 0.98-1.07). `covariance_against_the_spread_of_a_still_robot_on_renders`
//!   prints the same ratio on 48 renders of a still robot, not asserted: the residual σ
//!   over-predicts the frame-to-frame spread there by 3-5x (measured 0.20-0.39), because the
//!   edge-refined corners' residuals are mostly systematic, not noise.
//! - `overcam_is_at_least_as_accurate_as_opencv`: the frames of `crates/overcam-tools/src/bin/render_arena.rs`
//!   (target/renders/arena) against `tests/opencv/xc_localize.py`'s OpenCV pipelines on the
//!   same PNGs.
//!
//! Measured (every frame of 0..1020, default localizer): position median 0.29 mm, p95 0.53,
//! max 0.57; yaw median 0.022°, p95 0.086°, max 0.27° (full 3-D: max 2.4 mm). OpenCV subpix +
//! IPPE + rigid on the 150 shared frames: 3.26 mm / 0.19° median, 3.4° max yaw; the script's
//! subtraction: 438 mm / 92°. The long test takes ~140 s on two quiet cores at the test
//! profile (opt-level 1), mostly rendering.
//!
//! Tolerances: `MEDIAN_POS_MM` = 3 mm, `MEDIAN_YAW_DEG` = 0.5°, `FLIP_DEG` = 10° (the issue's
//! targets); `HIDDEN_POS_MM` = 10 mm (a remembered or map world must stay in the
//! millimetre regime; measured 0.6 mm worst); `COV_FACTOR` = 2 (the brief's calibration band);
//! `SCRIPT_MIN_ERR_MM` = 10 mm (the subtraction must be visibly wrong on this camera).

use crate::common;

use nalgebra::{Point2, Vector3};
use overcam::aruco::{CornerRefine, Detection, Detector, DetectorParameters, Dictionary};
use overcam::localize::{
    refine_corners_by_edges, Estimator, FrameEstimate, Localizer, LocalizerConfig, Pose2,
    RobotSpec, WorldSource,
};
use overcam::pose::{euler_from_rotation, MarkerLengths, Se3};
use overcam_sim::arena::{
    Arena, ArenaConfig, ArenaFrame, RobotPath, ARENA_MARKER_SIDE_M, ARENA_ROBOT_HEIGHT_M,
    ARENA_ROBOT_ID, ARENA_WORLD_ID,
};
use rayon::prelude::*;
use std::time::Instant;

const MEDIAN_POS_MM: f64 = 3.0;
const MEDIAN_YAW_DEG: f64 = 0.5;
const FLIP_DEG: f64 = 10.0;
const HIDDEN_POS_MM: f64 = 10.0;
const COV_FACTOR: f64 = 2.0;
const SCRIPT_MIN_ERR_MM: f64 = 10.0;
/// The sequence covers frames 0..SEQ_END (34 s at 30 fps; the issue asks for 1000+ frames).
const SEQ_END: u64 = 1020;
/// Frames rendered in parallel at once (memory: 2 MB each).
const CHUNK: usize = 32;

/// The frames of the long test: every frame of 0..SEQ_END (rendering is ~0.1-0.4 s of CPU
/// per frame in the test profile, depending on load).
fn frames() -> Vec<u64> {
    (0..SEQ_END).collect()
}

fn detector() -> Detector {
    let params = DetectorParameters {
        corner_refinement_method: CornerRefine::Subpix,
        ..DetectorParameters::default()
    };
    Detector::new(Dictionary::load("4x4_50").unwrap(), params).unwrap()
}

fn config(arena: &ArenaConfig) -> LocalizerConfig {
    let robots = arena
        .robots
        .iter()
        .map(|r| RobotSpec::new(r.id, r.height_m))
        .collect();
    LocalizerConfig::new(
        ARENA_WORLD_ID,
        robots,
        MarkerLengths::uniform(ARENA_MARKER_SIDE_M).unwrap(),
    )
}

fn localizer(arena: &Arena, f: impl FnOnce(&mut LocalizerConfig)) -> Localizer {
    let mut c = config(arena.config());
    f(&mut c);
    Localizer::new(*arena.camera(), detector(), c).unwrap()
}

/// Errors of one frame's robot estimates: (frame, position mm, |yaw| degrees).
fn errors(frame: &ArenaFrame, est: &FrameEstimate) -> Vec<(u64, f64, f64)> {
    frame
        .robots
        .iter()
        .filter(|t| t.visible)
        .filter_map(|t| {
            let r = est.robots.iter().find(|r| r.id == t.id)?;
            let pos = (r.pose.x - t.pose.x).hypot(r.pose.y - t.pose.y) * 1e3;
            let yaw = overcam::localize::odometry::wrap_angle(r.pose.yaw - t.pose.yaw)
                .abs()
                .to_degrees();
            Some((frame.index, pos, yaw))
        })
        .collect()
}

fn quantile(v: &[f64], q: f64) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        return f64::NAN;
    }
    s[((s.len() - 1) as f64 * q).round() as usize]
}

/// (median, p95, max) of position (mm) and yaw (degrees).
fn stats(e: &[(u64, f64, f64)]) -> [f64; 6] {
    let p: Vec<f64> = e.iter().map(|v| v.1).collect();
    let y: Vec<f64> = e.iter().map(|v| v.2).collect();
    [
        quantile(&p, 0.5),
        quantile(&p, 0.95),
        quantile(&p, 1.0),
        quantile(&y, 0.5),
        quantile(&y, 0.95),
        quantile(&y, 1.0),
    ]
}

fn row(name: &str, e: &[(u64, f64, f64)]) -> String {
    let s = stats(e);
    format!(
        "{name:<34} n {:>4}  pos mm median {:.3} p95 {:.3} max {:.3}  yaw deg median {:.3} p95 {:.3} max {:.3}",
        e.len(),
        s[0],
        s[1],
        s[2],
        s[3],
        s[4],
        s[5]
    )
}

/// Detects once, with the corners of every marker edge-refined too.
fn detect_both(det: &mut Detector, arena: &Arena, frame: &ArenaFrame) -> (Detection, Detection) {
    let raw = det.detect(&frame.image).unwrap();
    let mut refined = raw.clone();
    for m in &mut refined.markers {
        m.corners = refine_corners_by_edges(&frame.image, arena.camera(), &m.corners, 6);
    }
    (raw, refined)
}

#[test]
fn the_scripts_subtraction_is_wrong_on_a_tilted_camera() {
    let arena = ArenaConfig::default_1080p().unwrap();
    let t_cam_world = arena.T_world_cam.inverse();
    let robot = arena.robots[0];
    let (mut worst_script, mut worst_ours) = (0.0f64, 0.0f64);
    let mut worst_yaw = 0.0f64;
    for i in (0..1200).step_by(10) {
        let truth = robot.path.pose(i as f64 / arena.fps);
        let t_world_robot = Se3::new(
            nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), truth.yaw),
            Vector3::new(truth.x, truth.y, robot.height_m),
        )
        .unwrap();
        let t_cam_robot = t_cam_world.compose(&t_world_robot);
        // The script: camera-frame tvec difference and Euler angle difference.
        let d = t_cam_robot.translation() - t_cam_world.translation();
        let yaw = euler_from_rotation(t_cam_robot.rotation_matrix()).yaw
            - euler_from_rotation(t_cam_world.rotation_matrix()).yaw;
        let script = (d.x - truth.x).hypot(d.y - truth.y) * 1e3;
        let ours_t = t_cam_world.inverse().compose(&t_cam_robot);
        let ours = (ours_t.translation().x - truth.x).hypot(ours_t.translation().y - truth.y) * 1e3;
        worst_script = worst_script.max(script);
        worst_ours = worst_ours.max(ours);
        worst_yaw = worst_yaw.max(
            overcam::localize::odometry::wrap_angle(yaw - truth.yaw)
                .abs()
                .to_degrees(),
        );
    }
    println!(
        "script subtraction: worst position error {worst_script:.1} mm, yaw {worst_yaw:.1}°; rigid transform {worst_ours:.2e} mm"
    );
    assert!(worst_script > SCRIPT_MIN_ERR_MM, "{worst_script} mm");
    assert!(worst_ours < 1e-9, "{worst_ours} mm");
}

#[test]
fn default_arena_meets_the_targets() {
    let arena = Arena::default_1080p().unwrap();
    let start = Instant::now();
    let mut default = localizer(&arena, |_| {});
    let variants: Vec<(&str, bool, LocalizerConfig)> = vec![
        ("full3d, fused, edges", true, {
            let mut c = config(arena.config());
            c.estimator = Estimator::Full3d;
            c
        }),
        ("planar, per frame, edges", true, {
            let mut c = config(arena.config());
            c.fuse_world = false;
            c
        }),
        ("full3d, per frame, edges", true, {
            let mut c = config(arena.config());
            c.fuse_world = false;
            c.estimator = Estimator::Full3d;
            c
        }),
        ("planar, fused, subpix corners", false, {
            let mut c = config(arena.config());
            c.refine_edges = false;
            c
        }),
        ("full3d, per frame, subpix (naive)", false, {
            let mut c = config(arena.config());
            c.refine_edges = false;
            c.fuse_world = false;
            c.estimator = Estimator::Full3d;
            c
        }),
    ];
    let mut others: Vec<(&str, bool, Localizer)> = variants
        .into_iter()
        .map(|(n, e, c)| {
            (
                n,
                e,
                Localizer::new(*arena.camera(), detector(), c).unwrap(),
            )
        })
        .collect();
    let mut det = detector();
    let list = frames();
    let mut errs_default = Vec::new();
    let mut errs_other = vec![Vec::new(); others.len()];
    let mut hidden_checked = 0;
    for chunk in list.chunks(CHUNK) {
        let rendered: Vec<ArenaFrame> =
            chunk.par_iter().map(|&i| arena.frame(i).unwrap()).collect();
        for frame in &rendered {
            let est = default.process(&frame.image).unwrap();
            let e = errors(frame, &est);
            if arena.world_hidden(frame.index) {
                assert_eq!(
                    est.world_source,
                    WorldSource::Remembered,
                    "frame {}",
                    frame.index
                );
                assert!(!est.world_visible());
                if frame.robots[0].visible {
                    assert_eq!(e.len(), 1, "frame {}: robot not reported", frame.index);
                    assert!(e[0].1 < HIDDEN_POS_MM, "frame {}: {:?}", frame.index, e[0]);
                    hidden_checked += 1;
                }
            } else {
                assert!(est.world_visible(), "frame {}", frame.index);
            }
            errs_default.extend(e);
            let (raw, refined) = detect_both(&mut det, &arena, frame);
            for (k, (_, edges, loc)) in others.iter_mut().enumerate() {
                let d = if *edges { refined.clone() } else { raw.clone() };
                errs_other[k].extend(errors(frame, &loc.estimate(d)));
            }
        }
    }
    println!(
        "{} frames of 0..{SEQ_END} in {:.1} s",
        list.len(),
        start.elapsed().as_secs_f64()
    );
    println!("{}", row("planar, fused, edges (default)", &errs_default));
    for (k, (name, _, _)) in others.iter().enumerate() {
        println!("{}", row(name, &errs_other[k]));
    }
    let s = stats(&errs_default);
    assert_eq!(hidden_checked, 30, "hidden frames with the robot in view");
    assert!(s[0] <= MEDIAN_POS_MM, "median position {} mm", s[0]);
    assert!(s[3] <= MEDIAN_YAW_DEG, "median yaw {}°", s[3]);
    assert!(s[5] <= FLIP_DEG, "max yaw {}°", s[5]);
}

#[test]
fn floor_map_keeps_the_world_when_the_world_marker_is_hidden() {
    let mut cfg = ArenaConfig::default_1080p().unwrap().with_floor_map();
    // A second robot parked far outside the view: never reported.
    cfg.robots.push(overcam_sim::arena::ArenaRobot {
        id: 9,
        height_m: ARENA_ROBOT_HEIGHT_M,
        side_m: ARENA_MARKER_SIDE_M,
        path: RobotPath::Still(Pose2::new(4.0, 3.0, 0.0)),
    });
    let map = cfg.world_map();
    let arena = Arena::new(cfg).unwrap();
    let mut fused = localizer(&arena, |c| c.map = Some(map.clone()));
    let mut single = localizer(&arena, |c| {
        c.map = Some(map.clone());
        c.fuse_world = false;
    });
    let list: Vec<u64> = (560..600).step_by(8).chain(600..630).collect();
    let rendered: Vec<ArenaFrame> = list.par_iter().map(|&i| arena.frame(i).unwrap()).collect();
    let (mut e_fused, mut e_single) = (Vec::new(), Vec::new());
    for frame in &rendered {
        assert!(!frame.robots[1].visible);
        for (loc, errs) in [(&mut fused, &mut e_fused), (&mut single, &mut e_single)] {
            let est = loc.process(&frame.image).unwrap();
            assert!(est.world_visible(), "frame {}", frame.index);
            assert!(
                est.robots.iter().all(|r| r.id != 9),
                "frame {}",
                frame.index
            );
            let hidden = arena.world_hidden(frame.index);
            assert_eq!(
                est.floor_markers_seen.contains(&ARENA_WORLD_ID),
                !hidden,
                "frame {}: {:?}",
                frame.index,
                est.floor_markers_seen
            );
            assert!(
                est.floor_markers_seen.len() >= 3,
                "{:?}",
                est.floor_markers_seen
            );
            if hidden {
                errs.extend(errors(frame, &est));
            }
        }
    }
    println!("{}", row("map, world marker hidden, fused", &e_fused));
    println!("{}", row("map, world marker hidden, per frame", &e_single));
    for e in [&e_fused, &e_single] {
        assert_eq!(e.len(), 30);
        assert!(stats(e)[2] < HIDDEN_POS_MM, "{:?}", stats(e));
        assert!(stats(e)[5] < FLIP_DEG, "{:?}", stats(e));
    }
}

/// Where the floor board's bottom-left corner lies in the arena's world, metres: the board is
/// centred on the crossing of the robot's figure of eight (0.45, 0.3), so the robot drives
/// over it at the start and at frame 600.
const BOARD_ORIGIN: (f64, f64) = (0.335, 0.215);

/// Issue 19, `localize --world-board`: a 4x3 grid board of 5 cm markers (ids 10-21, 1 cm
/// apart) printed on the floor defines the world frame ([`WorldMap::from_board`]: origin at
/// its bottom-left corner). The robot drives across it, covering markers, and in frames
/// 600-629 its first marker is hidden too. The world must stay seen (not remembered) and
/// match the truth, the per-frame world must equal the board pose of `GridBoard::pose`
/// (OpenCV's `estimatePoseBoard`, cross-checked in `opencv_charuco.rs`) moved by
/// `world_from_board`, and the robot must meet the same targets as with a single marker.
/// Measured: see the printed rows.
#[test]
fn a_floor_board_defines_the_world_while_the_robot_covers_it() {
    use overcam::aruco::{Board, GridBoard};
    use overcam::localize::{world_from_board, WorldMap};
    let board = GridBoard::new(
        (4, 3),
        ARENA_MARKER_SIDE_M,
        0.01,
        Dictionary::load("4x4_50").unwrap(),
    )
    .unwrap()
    .with_first_id(10)
    .unwrap();
    let board = Board::Grid(board);
    let map = WorldMap::from_board(&board);
    let (x0, y0) = BOARD_ORIGIN;
    let mut cfg = ArenaConfig::default_1080p().unwrap();
    cfg.floor_markers = map
        .markers
        .iter()
        .map(|m| overcam_sim::arena::FloorMarker {
            id: m.id,
            side_m: ARENA_MARKER_SIDE_M,
            pose: Pose2::new(m.x + x0, m.y + y0, m.yaw),
        })
        .collect();
    let t_arena_board_world =
        Se3::new(nalgebra::Rotation3::identity(), Vector3::new(x0, y0, 0.0)).unwrap();
    let truth_cam_world = cfg.T_world_cam.inverse().compose(&t_arena_board_world);
    let arena = Arena::new(cfg).unwrap();
    let robot = RobotSpec::new(ARENA_ROBOT_ID, ARENA_ROBOT_HEIGHT_M);
    let make = |fuse: bool| {
        let mut c = LocalizerConfig::new(
            0,
            vec![robot],
            MarkerLengths::uniform(ARENA_MARKER_SIDE_M).unwrap(),
        );
        c.map = Some(map.clone());
        c.fuse_world = fuse;
        Localizer::new(*arena.camera(), detector(), c).unwrap()
    };
    let (mut fused, mut single) = (make(true), make(false));
    let list: Vec<u64> = (0..40).step_by(2).chain((590..640).step_by(2)).collect();
    let rendered: Vec<ArenaFrame> = list.par_iter().map(|&i| arena.frame(i).unwrap()).collect();
    let (mut e_fused, mut e_single) = (Vec::new(), Vec::new());
    let (mut covered, mut worst_world_deg, mut worst_world_mm) = (0, [0f64; 2], [0f64; 2]);
    let (mut worst_vs_board, mut rejected) = (0f64, 0);
    let Board::Grid(grid) = &board else {
        unreachable!()
    };
    for frame in &rendered {
        for (loc, errs) in [(&mut fused, &mut e_fused), (&mut single, &mut e_single)] {
            let est = loc.process(&frame.image).unwrap();
            assert_eq!(est.world_source, WorldSource::Seen, "frame {}", frame.index);
            let world = est.T_cam_world.unwrap();
            let rot = (world.rotation().inverse() * truth_cam_world.rotation()).angle();
            let mm = (world.translation() - truth_cam_world.translation()).norm() * 1e3;
            let k = usize::from(!loc.config().fuse_world);
            worst_world_deg[k] = worst_world_deg[k].max(rot.to_degrees());
            worst_world_mm[k] = worst_world_mm[k].max(mm);
            // The truth is in the arena's world; the board's world is shifted by its origin.
            let mut shifted = frame.clone();
            for t in &mut shifted.robots {
                t.pose = Pose2::new(t.pose.x - x0, t.pose.y - y0, t.pose.yaw);
            }
            errs.extend(errors(&shifted, &est));
            if !loc.config().fuse_world {
                if est.floor_markers_seen.len() < 12 {
                    covered += 1;
                }
                rejected += est.floor_markers_rejected.len();
                let kept: Vec<_> = est
                    .detection
                    .markers
                    .iter()
                    .filter(|m| !est.floor_markers_rejected.contains(&m.id))
                    .cloned()
                    .collect();
                let pose = grid.pose(&kept, arena.camera()).unwrap();
                let from_board = pose
                    .se3()
                    .unwrap()
                    .compose(&world_from_board(&board).inverse());
                let d = (from_board.rotation().inverse() * world.rotation()).angle()
                    + (from_board.translation() - world.translation()).norm();
                worst_vs_board = worst_vs_board.max(d);
            }
        }
    }
    println!("{}", row("floor board, fused world", &e_fused));
    println!("{}", row("floor board, per-frame world", &e_single));
    println!(
        "floor board: {covered} of {} frames with board markers covered or hidden, {rejected} \
         partly covered markers rejected; world vs truth worst fused {:.4}° {:.3} mm, per frame \
         {:.4}° {:.3} mm; per-frame world vs the board pose {worst_vs_board:.2e}",
        rendered.len(),
        worst_world_deg[0],
        worst_world_mm[0],
        worst_world_deg[1],
        worst_world_mm[1],
    );
    assert!(
        covered >= 20,
        "only {covered} frames had a board marker covered"
    );
    assert!(
        rejected > 0,
        "no covered marker was rejected: the test lost its point"
    );
    assert!(
        worst_world_deg[0] < BOARD_WORLD_FUSED_DEG,
        "{worst_world_deg:?}°"
    );
    assert!(worst_world_deg[1] < BOARD_WORLD_DEG, "{worst_world_deg:?}°");
    for mm in worst_world_mm {
        assert!(mm < BOARD_WORLD_MM, "{mm} mm");
    }
    assert!(worst_vs_board < 1e-6, "{worst_vs_board}");
    for e in [&e_fused, &e_single] {
        assert!(e.len() >= 40, "{} robot estimates", e.len());
        let s = stats(e);
        assert!(s[0] <= MEDIAN_POS_MM && s[2] < HIDDEN_POS_MM, "{s:?}");
        assert!(s[3] <= MEDIAN_YAW_DEG && s[5] < FLIP_DEG, "{s:?}");
    }
}

/// The floor board's world frame against the truth, per frame: rotation, degrees (a 23 x 17 cm
/// board 1.5 m away constrains its tilt to about 0.1°; measured worst 0.21°, and 2.1° before
/// partly covered markers were rejected).
const BOARD_WORLD_DEG: f64 = 0.3;
/// The same for the fused world (measured worst 0.066°).
const BOARD_WORLD_FUSED_DEG: f64 = 0.1;
/// The floor board's world origin against the truth, millimetres.
const BOARD_WORLD_MM: f64 = 3.0;

/// splitmix64 uniform in (0, 1) and Box–Muller normals.
struct Rng(u64);

impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64 + 0.5 / (1u64 << 53) as f64
    }

    fn normal(&mut self) -> f64 {
        let (a, b) = (self.uniform(), self.uniform());
        (-2.0 * a.ln()).sqrt() * (2.0 * std::f64::consts::PI * b).cos()
    }
}

/// Spread of (x, y, yaw) over estimates against the RMS predicted σ: the ratios.
fn spread_ratios(poses: &[[f64; 3]], var: &[f64; 3]) -> [f64; 3] {
    let n = poses.len() as f64;
    std::array::from_fn(|k| {
        let mean = poses.iter().map(|p| p[k]).sum::<f64>() / n;
        let spread = (poses.iter().map(|p| (p[k] - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
        spread / (var[k] / n).sqrt()
    })
}

/// The covariance's math under its noise model: exact world corners, robot corners with
/// Gaussian noise σ = 0.2 px, 400 trials; spread against the predicted σ (from the residuals
/// and from the stated σ) within `COV_FACTOR`.
#[test]
fn covariance_matches_the_spread_under_gaussian_corner_noise() {
    use overcam::aruco::Marker;
    use overcam::camera::project_points;
    use overcam::pose::marker_object_points;
    let arena = ArenaConfig::default_1080p().unwrap();
    let t_cam_world = arena.T_world_cam.inverse();
    let project = |t: &Se3| {
        let (rv, tv) = t.to_rvec_tvec();
        let px = project_points(
            &arena.camera,
            &rv,
            &tv,
            &marker_object_points(0.05).unwrap(),
        )
        .unwrap();
        std::array::from_fn::<Point2<f64>, 4, _>(|k| Point2::from(px[k]))
    };
    let world = project(&t_cam_world);
    let truth = Pose2::new(0.62, 0.34, 0.7);
    let t_world_robot = Se3::new(
        nalgebra::Rotation3::from_axis_angle(&Vector3::z_axis(), truth.yaw),
        Vector3::new(truth.x, truth.y, ARENA_ROBOT_HEIGHT_M),
    )
    .unwrap();
    let robot = project(&t_cam_world.compose(&t_world_robot));
    const SIGMA: f64 = 0.2;
    for estimator in [Estimator::Planar, Estimator::Full3d] {
        for stated in [None, Some(SIGMA)] {
            let mut c = config(&arena);
            c.estimator = estimator;
            c.corner_sigma_px = stated;
            let mut loc = Localizer::new(arena.camera, detector(), c).unwrap();
            let mut rng = Rng(42);
            let (mut poses, mut var) = (Vec::new(), [0.0; 3]);
            for _ in 0..400 {
                let noisy =
                    robot.map(|p| p + nalgebra::Vector2::new(rng.normal(), rng.normal()) * SIGMA);
                let marker = |id, corners| Marker {
                    id,
                    corners,
                    hamming: 0,
                    inverted: false,
                };
                let det = Detection {
                    markers: vec![marker(ARENA_WORLD_ID, world), marker(ARENA_ROBOT_ID, noisy)],
                    rejected: vec![],
                };
                let est = loc.estimate(det);
                let r = &est.robots[0];
                let cov = r.covariance.expect("covariance");
                for k in 0..3 {
                    var[k] += cov[(k, k)];
                }
                poses.push([r.pose.x, r.pose.y, r.pose.yaw]);
            }
            let ratios = spread_ratios(&poses, &var);
            println!("{estimator:?}, σ {stated:?}: spread / predicted (x, y, yaw) = {ratios:.2?}");
            for r in ratios {
                assert!(
                    (1.0 / COV_FACTOR..=COV_FACTOR).contains(&r),
                    "{estimator:?} {stated:?}: {ratios:?}"
                );
            }
        }
    }
}

/// On renders of a still robot (48 noisy frames, the fused world warmed up on them first):
/// the spread against the predicted σ, printed. The residual σ over-predicts the frame-to-frame
/// spread here: the edge-refined corners' residuals are mostly systematic (the same in every
/// frame), not noise, so `corner_sigma_px` should be set when a calibrated σ is needed.
#[test]
fn covariance_against_the_spread_of_a_still_robot_on_renders() {
    let mut cfg = ArenaConfig::default_1080p().unwrap();
    cfg.robots[0].path = RobotPath::Still(Pose2::new(0.62, 0.34, 0.7));
    let arena = Arena::new(cfg).unwrap();
    let rendered: Vec<ArenaFrame> = (0..48u64)
        .into_par_iter()
        .map(|i| arena.frame(i).unwrap())
        .collect();
    for estimator in [Estimator::Planar, Estimator::Full3d] {
        let mut loc = localizer(&arena, |c| c.estimator = estimator);
        for frame in &rendered {
            loc.process(&frame.image).unwrap();
        }
        let (mut poses, mut var) = (Vec::new(), [0.0; 3]);
        for frame in &rendered {
            let est = loc.process(&frame.image).unwrap();
            let r = &est.robots[0];
            let c = r.covariance.expect("covariance");
            for k in 0..3 {
                var[k] += c[(k, k)];
            }
            poses.push([r.pose.x, r.pose.y, r.pose.yaw]);
        }
        let ratios = spread_ratios(&poses, &var);
        println!(
            "renders, {estimator:?}, residual σ: spread / predicted (x, y, yaw) = {ratios:.2?}"
        );
    }
}

/// (frame, position mm, |yaw| degrees) per robot estimate.
type Errors = Vec<(u64, f64, f64)>;

/// (median, p95, max) rows for one pipeline's poses from `poses.json`.
fn opencv_errors(
    poses: &serde_json::Value,
    truth: &serde_json::Value,
    key: &str,
) -> Vec<(u64, f64, f64)> {
    let mut out = Vec::new();
    for (p, t) in poses["frames"]
        .as_array()
        .unwrap()
        .iter()
        .zip(truth["frames"].as_array().unwrap())
    {
        for r in t["robots"].as_array().unwrap() {
            if !r["visible"].as_bool().unwrap() {
                continue;
            }
            let id = r["id"].as_u64().unwrap().to_string();
            if let Some(v) = p[key].get(&id) {
                let (x, y, yaw) = (
                    v[0].as_f64().unwrap(),
                    v[1].as_f64().unwrap(),
                    v[2].as_f64().unwrap(),
                );
                let (tx, ty, tyaw) = (
                    r["x"].as_f64().unwrap(),
                    r["y"].as_f64().unwrap(),
                    r["yaw"].as_f64().unwrap(),
                );
                let pos = (x - tx).hypot(y - ty) * 1e3;
                let dyaw = overcam::localize::odometry::wrap_angle(yaw - tyaw)
                    .abs()
                    .to_degrees();
                out.push((t["index"].as_u64().unwrap(), pos, dyaw));
            }
        }
    }
    out
}

#[cfg_attr(
    overcam_missing = "opencv:localize",
    ignore = "needs target/opencv/localize: bash tests/run.sh"
)]
#[test]
fn overcam_is_at_least_as_accurate_as_opencv() {
    let Some(dir) = common::opencv_dir("localize") else {
        return;
    };
    let renders = common::root().join("target/renders/arena");
    let read = |p: std::path::PathBuf| -> serde_json::Value {
        serde_json::from_str(
            &std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display())),
        )
        .unwrap()
    };
    let truth = read(renders.join("truth.json"));
    let poses = read(dir.join("poses.json"));
    let arena = Arena::default_1080p().unwrap();
    let frames = truth["frames"].as_array().unwrap();
    let images: Vec<image::GrayImage> = frames
        .par_iter()
        .map(|f| {
            let p = renders.join(f["file"].as_str().unwrap());
            image::open(&p)
                .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
                .to_luma8()
        })
        .collect();
    let mut ours_all = Vec::new();
    let mut by_variant: Vec<(&str, Localizer, Errors)> = vec![
        (
            "overcam (planar, fused, edges)",
            localizer(&arena, |_| {}),
            Vec::new(),
        ),
        (
            "overcam full3d, per frame, edges",
            localizer(&arena, |c| {
                c.estimator = Estimator::Full3d;
                c.fuse_world = false;
            }),
            Vec::new(),
        ),
    ];
    for (f, img) in frames.iter().zip(&images) {
        let index = f["index"].as_u64().unwrap();
        let robots: Vec<_> = f["robots"].as_array().unwrap().iter().collect();
        for (k, (_, loc, errs)) in by_variant.iter_mut().enumerate() {
            let est = loc.process(img).unwrap();
            for r in &robots {
                if !r["visible"].as_bool().unwrap() {
                    continue;
                }
                let id = r["id"].as_u64().unwrap() as u32;
                if let Some(e) = est.robots.iter().find(|e| e.id == id) {
                    let pos = (e.pose.x - r["x"].as_f64().unwrap())
                        .hypot(e.pose.y - r["y"].as_f64().unwrap())
                        * 1e3;
                    let yaw = overcam::localize::odometry::wrap_angle(
                        e.pose.yaw - r["yaw"].as_f64().unwrap(),
                    )
                    .abs()
                    .to_degrees();
                    if k == 0 {
                        ours_all.push((index, pos, yaw));
                    }
                    if poses["frames"]
                        .as_array()
                        .unwrap()
                        .iter()
                        .any(|p| p["index"] == index && p["world_seen"] == true)
                    {
                        errs.push((index, pos, yaw));
                    }
                }
            }
        }
    }
    let cv_rigid = opencv_errors(&poses, &truth, "rigid");
    let cv_script = opencv_errors(&poses, &truth, "script");
    println!(
        "{} frames of target/renders/arena (stride {})",
        frames.len(),
        truth["stride"]
    );
    for (name, _, e) in &by_variant {
        println!("{}", row(name, e));
    }
    println!("{}", row("opencv subpix + IPPE + rigid", &cv_rigid));
    println!("{}", row("opencv subpix + IPPE + script", &cv_script));
    println!(
        "{}",
        row("overcam, all frames (world hidden too)", &ours_all)
    );
    let (ours, cv) = (stats(&by_variant[0].2), stats(&cv_rigid));
    assert!(
        by_variant[0].2.len() >= cv_rigid.len(),
        "overcam reported fewer robots"
    );
    assert!(
        ours[0] <= cv[0],
        "median position: overcam {} mm vs OpenCV {} mm",
        ours[0],
        cv[0]
    );
    assert!(
        ours[3] <= cv[3],
        "median yaw: overcam {}° vs OpenCV {}°",
        ours[3],
        cv[3]
    );
    assert!(
        ours_all.len() > by_variant[0].2.len(),
        "hidden-world frames must be reported"
    );
}
