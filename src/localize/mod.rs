//! Localization: robot poses in the world frame defined by a floor marker, and conversion
//! between a robot's drifting odometry frame and the world frame.
//!
//! Data flows one way: a grey frame → [`crate::aruco::Detector`] → edge-refined corners
//! ([`refine_corners_by_edges`]) → marker poses ([`crate::pose`]) → [`FrameEstimate`] (world
//! frame from the floor markers of a [`WorldMap`], fused over frames; robots with the
//! floor-normal flip choice, planar or full 3-D, with covariances). [`odometry`] converts
//! between the world frame and a robot's odometry frame with the original study's method.
//!
//! World frame: origin at the world marker's centre, x along the marker's x axis (its
//! top-left → top-right edge direction), y along its y axis (bottom → top as printed), z up out
//! of the floor; right-handed, metres, yaw counter-clockwise positive (radians) seen from
//! above. A robot's heading is the direction of its marker's x axis, plus the robot's
//! `yaw_offset_rad` for markers mounted another way.

mod edges;
mod error;
mod map;
pub mod odometry;
mod planar;
pub mod server;
pub mod source;
pub mod tracker;
mod world;

pub use edges::{refine_corners_by_edges, EDGE_SPAN, MAX_SHIFT_PX, MIN_CONTRAST};
pub use error::LocalizeError;
pub use map::{world_from_board, MapMarker, WorldMap};
pub use odometry::{OdometryConversion, Pose2};
pub use source::{Frame, FrameSource, ImageFolder, SourceError};
pub use tracker::{State, Tracker, TrackerConfig, TrackerHandle};
pub use world::{
    Estimator, FrameEstimate, Localizer, LocalizerConfig, RobotEstimate, RobotSpec, WorldJump,
    WorldPose, WorldSource, DEFAULT_FUSION_WINDOW, DEFAULT_JUMP_FRAMES, DEFAULT_JUMP_PX,
    DEFAULT_WORLD_MARKER, WORLD_AMBIGUITY_RATIO,
};
