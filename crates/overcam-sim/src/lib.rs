//! overcam-sim: the simulator of overcam, a scene renderer with exact ground truth (markers
//! seen through a distorted camera), the synthetic arena and the localization experiment with
//! its plots. It sits on top of the `overcam` library, which does not depend on it: a library
//! user compiles no renderer, plotting or font crate. The `overcam` command (`demo`,
//! `localize --synthetic`), the fixture renderers of `crates/overcam-tools` and the tests use it.
//!
//! # Entry points
//! - [`Renderer`]: a camera, an image size and a supersampling factor, with the inverted
//!   distortion cached per sub-sample; [`Renderer::render`] turns a [`Scene`] into a
//!   [`RenderedScene`] (grey image plus one [`MarkerTruth`] per marker).
//! - [`Scene`]: [`PlacedMarker`]s (any dictionary, any pose) on a [`Background`] (a
//!   [`Texture`] on a plane), [`Lighting`], blur and noise.
//! - [`View`]: marker poses for sweeps (distance, tilt, roll, image position).
//! - Wide and fisheye cameras: a fisheye [`CameraModel`](overcam::camera::CameraModel) renders
//!   its whole field, past 90° from the axis included, black beyond the lens's field
//!   ([`Renderer::with_field_stop`]); [`FisheyeLens`] are the lenses of the experiments and
//!   [`spread_board_views`] / [`chessboard_scene`] the calibration boards over their field;
//!   [`charuco_scene`] / [`charuco_truth`] a ChArUco board (optionally partly hidden by a
//!   [`CharucoOccluder`]) with its true chessboard corners.
//! - [`arena`]: an overhead camera above a floor with a world marker and robots driving
//!   known paths, rendered frame by frame with the floor cached ([`Renderer::cache`]).
//! - The experiment of the original study, run end to end: [`drive`] (differential-drive
//!   odometry with systematic errors and slip), [`course`] (corridor, gateway, cube, the robot's
//!   body, clearance, rendering), [`controller`] (the robot program), [`experiment`] (both
//!   conditions over seeds, the camera one through the real tracker) and [`plot`] (PNGs).
//!
//! The image formation model and the ground-truth conventions are in the doc of
//! [`Renderer`]'s module (`render.rs`); textures are described in [`Texture`].
//!
//! ```
//! use nalgebra::Point2;
//! use overcam::aruco::Dictionary;
//! use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
//! use overcam_sim::{Background, PlacedMarker, Renderer, Scene, View};
//!
//! let k = Intrinsics::new(300.0, 300.0, 160.0, 120.0, 0.0)?;
//! let camera = CameraModel::new(k, Distortion::from_coeffs(&[-0.2, 0.05, 0.0, 0.0])?)?;
//! let renderer = Renderer::new(camera, ImageSize::new(320, 240)?, 2)?;
//! let pose = View::facing(0.5, Point2::new(160.0, 120.0)).tilted(30.0, 0.0).pose(&camera)?;
//! let marker = PlacedMarker::new(Dictionary::predefined("4x4_50")?, 7, 0.1, pose)?;
//! let rendered = renderer.render(&Scene::new(Background::uniform(0.8), vec![marker]))?;
//! assert!(rendered.truth[0].visible());
//! let corners = rendered.truth[0].corners.ok_or("behind the camera")?;
//! assert!(corners[0].x < corners[1].x); // top-left, then top-right
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # Speed
//! Measured in release on the shared 2-core build machine (other builds running; CPU time
//! per image, which is about twice the wall time on two free cores), 1920x1080 with 2x2
//! supersampling, 12 markers, blur and noise on: uniform background 0.28 s, value noise
//! 0.51 s, clutter 0.68 s, wood 1.2 s (its grain is finer than 4 pixels there, so every
//! sub-sample evaluates it). Building the ray map of that camera: 1.1 s once.
//! Re-rendering a cached floor with moving objects ([`Renderer::render_over`], as the arena and
//! the course do every frame) relights and blurs only near the moving objects: about 28 ms of
//! CPU per 1080p arena frame (100 ms before that change).
//! `benches/sim_render.rs` has the same cases (its wall times at a load average of 7 on the
//! 2 cores: uniform 0.41 s, noise 0.77 s, clutter 1.36 s, wood 1.95 s, ray map 1.86 s).

#![deny(missing_docs)]

pub mod arena;
mod boards;
mod charuco;
pub mod controller;
pub mod course;
pub mod drive;
mod error;
pub mod experiment;
pub mod plot;
mod render;
mod rng;
mod texture;
mod view;

pub use boards::{
    chessboard_scene, spread_board_views, BoardPoseOptions, BoardView, Chessboard, FisheyeLens,
};
pub use charuco::{charuco_scene, charuco_truth, CharucoOccluder, CharucoTruth};
pub use error::SimError;
pub use render::{
    render, Background, Block, Lighting, MarkerTruth, PlacedMarker, RadianceCache, RenderedScene,
    Renderer, Scene, Visibility, MAX_BLUR_SIGMA_PX, MAX_RAY_SAMPLES, MAX_SUPERSAMPLING,
    RAY_TOLERANCE_PX,
};
pub use rng::SimRng;
pub use texture::{Texture, MAX_CLUTTER_SHAPES, MAX_OCTAVES};
pub use view::{TiltReference, View};

#[cfg(test)]
#[allow(dead_code)]
#[path = "../../../src/test_seed.rs"]
mod test_seed;
