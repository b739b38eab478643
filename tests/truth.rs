//! Accuracy against rendered ground truth (overcam and OpenCV measured on the same rendered
//! views), the simulator's renderer against its own truth, and the experiment end to end.
//!
//! One test binary per group (fewer link steps than one per file); each module is a file of
//! `tests/`. Filter by module: `cargo test -p overcam-tests --test truth -- calibrate_truth::`.

#[path = "common/mod.rs"]
mod common;

#[path = "calibrate_truth.rs"]
mod calibrate_truth;
#[path = "charuco_truth.rs"]
mod charuco_truth;
#[path = "detect_truth.rs"]
mod detect_truth;
#[path = "experiment.rs"]
mod experiment;
#[path = "fisheye_truth.rs"]
mod fisheye_truth;
#[path = "localize_truth.rs"]
mod localize_truth;
#[path = "pose_truth.rs"]
mod pose_truth;
#[path = "sim_render.rs"]
mod sim_render;
