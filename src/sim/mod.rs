//! Simulation: a scene renderer with exact ground truth (markers seen through a distorted
//! camera), used by the tests and, later, the localization experiment.
//!
//! # Entry points
//! - [`Renderer`]: a camera, an image size and a supersampling factor, with the inverted
//!   distortion cached per sub-sample; [`Renderer::render`] turns a [`Scene`] into a
//!   [`RenderedScene`] (grey image plus one [`MarkerTruth`] per marker).
//! - [`Scene`]: [`PlacedMarker`]s (any dictionary, any pose) on a [`Background`] (a
//!   [`Texture`] on a plane), [`Lighting`], blur and noise.
//! - [`View`]: marker poses for sweeps (distance, tilt, roll, image position).
//!
//! The image formation model and the ground-truth conventions are in the doc of
//! [`Renderer`]'s module (`render.rs`); textures are described in [`Texture`].

mod error;
mod render;
mod rng;
mod texture;
mod view;

pub use error::SimError;
pub use render::{
    render, Background, Lighting, MarkerTruth, PlacedMarker, RenderedScene, Renderer, Scene,
    Visibility, MAX_RAY_SAMPLES, MAX_SUPERSAMPLING, RAY_TOLERANCE_PX,
};
pub use rng::SimRng;
pub use texture::{Texture, MAX_CLUTTER_SHAPES, MAX_OCTAVES};
pub use view::{TiltReference, View};
