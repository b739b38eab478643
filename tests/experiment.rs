//! The experiment of issue 7 end to end: the course driven by odometry alone and by odometry
//! corrected with the overhead camera, every camera frame rendered and pushed through the real
//! pipeline (detection, pose, world frame, tracker, odometry conversion).
//!
//! What is asserted (camera at [`TEST_CAMERA_FPS`], below the demo's 5 Hz to keep the debug
//! build's test time near one minute; both rates end within 0.35 mm over seeds 1-5):
//! - **Correction**: for each of [`SEEDS`], the camera run completes with a final position
//!   error ≤ [`CAMERA_MAX_ERROR_MM`] and no contact with a wall or the gateway; the median over
//!   the seeds of (odometry error / camera error) is ≥ [`MIN_RATIO`]; the odometry runs end
//!   at least [`ODOMETRY_MIN_ERROR_MM`] off (the "tens of millimetres" of odometry alone).
//! - **Determinism**: one seed under the camera twice gives identical [`RunResult`]s, the
//!   trace included.
//! - **No bypass**: the camera renders the robot with a marker id the localizer does not
//!   track: no frame sees it, and the run is the odometry run (same final errors, clearance,
//!   contacts, duration and true trajectory), so corrections only ever come from detection.

use overcam_sim::experiment::{
    run_experiment, run_once, Condition, ExperimentConfig, ExperimentResults, RunResult,
};

/// The seeds of the correction test.
const SEEDS: [u64; 3] = [1, 2, 3];
/// Camera rate of the tests, hertz (a debug build renders and localizes a 1080p frame in
/// a few tenths of a second).
const TEST_CAMERA_FPS: f64 = 1.0;
/// The bound on the camera run's final position error, millimetres.
const CAMERA_MAX_ERROR_MM: f64 = 10.0;
/// The improvement factor of the camera over odometry alone.
const MIN_RATIO: f64 = 10.0;
/// Odometry alone ends tens of millimetres off (the expectation; the drive model's
/// systematic errors alone give more).
const ODOMETRY_MIN_ERROR_MM: f64 = 10.0;
/// The marker drawn on the robot in the bypass test (in the dictionary, not tracked).
const UNTRACKED_MARKER_ID: u32 = 7;

fn config(seeds: &[u64]) -> ExperimentConfig {
    let mut c = ExperimentConfig::default_demo(0).unwrap();
    c.seeds = seeds.to_vec();
    c.camera_fps = TEST_CAMERA_FPS;
    c
}

fn run(results: &ExperimentResults, seed: u64, condition: Condition) -> &RunResult {
    results
        .runs
        .iter()
        .find(|r| r.seed == seed && r.condition == condition)
        .unwrap()
}

#[test]
fn camera_correction_brings_the_robot_back_within_10_mm_and_10_times_closer() {
    let results = run_experiment(&config(&SEEDS)).unwrap();
    for r in &results.runs {
        println!("{}", r);
    }
    for c in Condition::ALL {
        println!("{}: {:?}", c.name(), results.summary(c));
    }
    let mut ratios = Vec::new();
    for seed in SEEDS {
        let (odo, cam) = (
            run(&results, seed, Condition::Odometry),
            run(&results, seed, Condition::Camera),
        );
        let (e_odo, e_cam) = (
            odo.final_position_error_m * 1e3,
            cam.final_position_error_m * 1e3,
        );
        assert!(cam.completed, "{}", cam);
        assert!(e_cam <= CAMERA_MAX_ERROR_MM, "{}", cam);
        assert_eq!(cam.collisions, 0, "{}", cam);
        assert!(cam.frames_seen > 0, "{}", cam);
        assert!(e_odo >= ODOMETRY_MIN_ERROR_MM, "{}", odo);
        ratios.push(e_odo / e_cam.max(1e-6));
    }
    ratios.sort_by(f64::total_cmp);
    let median = ratios[ratios.len() / 2];
    println!("odometry / camera final position error: {ratios:?}");
    assert!(median >= MIN_RATIO, "median ratio {median}: {ratios:?}");
}

#[test]
fn a_run_is_deterministic_for_its_seed() {
    let mut c = config(&[5]);
    // A short, incomplete run at a higher rate covers the camera path with many frames.
    c.max_time_s = 6.0;
    c.camera_fps = 2.0;
    let a = run_once(&c, 5, Condition::Camera).unwrap();
    let b = run_once(&c, 5, Condition::Camera).unwrap();
    println!("{}", a);
    assert!(a.frames_seen > 0 && !a.trace.is_empty(), "{}", a);
    let seen_samples = a.trace.iter().filter(|s| s.seen).count() as u64;
    assert_eq!(
        seen_samples, a.frames_seen,
        "every seen frame is marked in the trace"
    );
    assert_eq!(a, b);
}

#[test]
fn without_detection_the_camera_run_is_the_odometry_run() {
    let mut c = config(&[2]);
    c.rendered_marker_id = Some(UNTRACKED_MARKER_ID);
    let results = run_experiment(&c).unwrap();
    let (odo, cam) = (
        run(&results, 2, Condition::Odometry),
        run(&results, 2, Condition::Camera),
    );
    println!("{}\n{}", odo, cam);
    assert!(cam.frames > 0);
    assert_eq!(cam.frames_seen, 0, "{}", cam);
    assert!(cam.trace.iter().all(|s| !s.seen));
    let metrics = |r: &RunResult| {
        (
            r.completed,
            r.final_position_error_m,
            r.final_heading_error_rad,
            r.heading_error_after_turns_rad,
            r.min_clearance_m,
            r.collisions,
            r.duration_s,
        )
    };
    assert_eq!(metrics(cam), metrics(odo));
    // The camera trace has the odometry trace's instants (and the camera frames between).
    let mut at = cam.trace.iter();
    for s in &odo.trace {
        let c = at.find(|c| c.t_s == s.t_s).unwrap();
        assert_eq!((c.truth, c.believed), (s.truth, s.believed), "t {}", s.t_s);
    }
}
