//! Robot poses in the world frame from one frame's marker detections.
//!
//! `T_world_robot = T_cam_world⁻¹ · T_cam_robot`, a proper rigid transform (the original
//! script subtracted camera-frame translations and Euler angles, which is only right for a
//! camera looking straight down and aligned with the world marker).

use super::LocalizeError;
use crate::aruco::{Detection, Detector, Marker};
use crate::camera::{CameraModel, UndistortMode};
use crate::pose::{euler_from_rotation, solve_square, MarkerLengths, PosePair, Se3};
use image::GrayImage;
use nalgebra::{Matrix3, Vector2};
use serde::{Deserialize, Serialize};

/// The world marker's id when none is given (DICT_4X4_50 id 0).
pub const DEFAULT_WORLD_MARKER: u32 = 0;

/// A robot to track: its marker id and the marker's height above the floor.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RobotSpec {
    /// Marker id on the robot's top.
    pub id: u32,
    /// Height of the marker's surface above the floor, metres.
    pub height_m: f64,
    /// Added to the marker's heading to give the robot's heading, radians (0 when the
    /// marker's x axis points along the robot's forward direction).
    pub yaw_offset_rad: f64,
}

impl RobotSpec {
    /// A robot with marker `id` at `height_m` metres, marker x axis forward.
    pub fn new(id: u32, height_m: f64) -> Self {
        Self {
            id,
            height_m,
            yaw_offset_rad: 0.0,
        }
    }
}

/// What the localizer needs besides the camera and the detector.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalizerConfig {
    /// Id of the floor marker that defines the world frame.
    pub world_marker: u32,
    /// The robots to report.
    pub robots: Vec<RobotSpec>,
    /// Marker side lengths (metres) for the world marker and every robot.
    pub lengths: MarkerLengths,
    /// How marker corners are undistorted before IPPE.
    pub undistort: UndistortMode,
}

impl LocalizerConfig {
    /// A configuration with overcam's defaults for everything not given (accurate
    /// undistortion). Build configurations with this and set fields afterwards, so new
    /// fields keep their defaults.
    pub fn new(world_marker: u32, robots: Vec<RobotSpec>, lengths: MarkerLengths) -> Self {
        Self {
            world_marker,
            robots,
            lengths,
            undistort: UndistortMode::accurate(),
        }
    }

    /// Checks that every marker has a length and robots are listed once with finite heights.
    ///
    /// # Errors
    /// [`LocalizeError::NoMarkerLength`] or [`LocalizeError::BadConfig`].
    pub fn validate(&self) -> Result<(), LocalizeError> {
        let mut ids = vec![self.world_marker];
        for robot in &self.robots {
            if !robot.height_m.is_finite() || !robot.yaw_offset_rad.is_finite() {
                return Err(LocalizeError::BadConfig(format!(
                    "robot {} has a height or yaw offset that is not finite",
                    robot.id
                )));
            }
            if ids.contains(&robot.id) {
                return Err(LocalizeError::BadConfig(format!(
                    "marker id {} is used twice (world marker and robots must differ)",
                    robot.id
                )));
            }
            ids.push(robot.id);
        }
        for id in ids {
            if self.lengths.get(id).is_none() {
                return Err(LocalizeError::NoMarkerLength { id });
            }
        }
        Ok(())
    }
}

/// A pose in the world frame: metres and radians (yaw counter-clockwise seen from above;
/// `R = Rz(yaw)·Ry(pitch)·Rx(roll)`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct WorldPose {
    /// x, metres.
    pub x: f64,
    /// y, metres.
    pub y: f64,
    /// z (height above the floor), metres.
    pub z: f64,
    /// Heading, radians, (−π, π].
    pub yaw: f64,
    /// Pitch, radians.
    pub pitch: f64,
    /// Roll, radians.
    pub roll: f64,
}

impl WorldPose {
    /// The pose of a rigid transform `T_world_x`.
    pub fn from_se3(t: &Se3) -> Self {
        let e = euler_from_rotation(t.rotation_matrix());
        let p = t.translation();
        Self {
            x: p.x,
            y: p.y,
            z: p.z,
            yaw: e.yaw,
            pitch: e.pitch,
            roll: e.roll,
        }
    }

    /// The planar part (x, y, yaw).
    pub fn pose2(&self) -> super::Pose2 {
        super::Pose2::new(self.x, self.y, self.yaw)
    }
}

/// One robot seen in one frame.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct RobotEstimate {
    /// The robot's marker id.
    pub id: u32,
    /// Its pose in the world frame (heading includes the robot's yaw offset).
    pub pose: WorldPose,
    /// The robot marker's pose in the camera frame.
    pub T_cam_robot: Se3,
    /// Covariance of (x, y, yaw) in metres² and radians², if computed.
    pub covariance: Option<Matrix3<f64>>,
    /// RMS reprojection error of the chosen marker pose, pixels.
    pub reprojection_error_px: f64,
    /// The IPPE ambiguity ratio of the robot marker (see [`PosePair::ambiguity`]).
    pub ambiguity: f64,
}

/// What one frame says about the world and the robots.
#[derive(Debug, Clone, PartialEq, Default)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct FrameEstimate {
    /// The world frame in the camera frame, when the world marker was seen.
    pub T_cam_world: Option<Se3>,
    /// Robots seen in this frame (only when the world is known), in configuration order.
    pub robots: Vec<RobotEstimate>,
    /// The detector's output for the frame.
    pub detection: Detection,
}

impl FrameEstimate {
    /// True when the world marker was seen and its pose computed.
    pub fn world_visible(&self) -> bool {
        self.T_cam_world.is_some()
    }
}

/// Frame → world frame and robot poses. Owns a [`Detector`] (and its scratch buffers).
#[derive(Debug)]
pub struct Localizer {
    camera: CameraModel,
    detector: Detector,
    config: LocalizerConfig,
}

impl Localizer {
    /// A localizer for `camera` with `detector` (its dictionary holds the world and robot
    /// markers).
    ///
    /// # Errors
    /// [`LocalizerConfig::validate`]'s errors.
    pub fn new(
        camera: CameraModel,
        detector: Detector,
        config: LocalizerConfig,
    ) -> Result<Self, LocalizeError> {
        config.validate()?;
        Ok(Self {
            camera,
            detector,
            config,
        })
    }

    /// The camera model.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The configuration.
    pub fn config(&self) -> &LocalizerConfig {
        &self.config
    }

    /// Detects markers in a grey frame and estimates the world frame and robots.
    ///
    /// # Errors
    /// [`LocalizeError::Detect`] when the detector rejects the frame.
    pub fn process(&mut self, gray: &GrayImage) -> Result<FrameEstimate, LocalizeError> {
        let detection = self.detector.detect(gray)?;
        Ok(self.estimate(detection))
    }

    /// Estimates the world frame and robots from detections (from this crate's detector or
    /// any other, corners in OpenCV's order and pixel convention). Markers whose pose fails
    /// are left out.
    pub fn estimate(&self, detection: Detection) -> FrameEstimate {
        let world = find(&detection.markers, self.config.world_marker)
            .and_then(|m| self.marker_pose(m).ok())
            .and_then(|pair| pair.best.se3().ok());
        let mut robots = Vec::new();
        if let Some(t_cam_world) = world {
            let t_world_cam = t_cam_world.inverse();
            for spec in &self.config.robots {
                let Some(marker) = find(&detection.markers, spec.id) else {
                    continue;
                };
                let Ok(pair) = self.marker_pose(marker) else {
                    continue;
                };
                let Ok(t_cam_robot) = pair.best.se3() else {
                    continue;
                };
                let mut pose = WorldPose::from_se3(&t_world_cam.compose(&t_cam_robot));
                pose.yaw = super::odometry::wrap_angle(pose.yaw + spec.yaw_offset_rad);
                robots.push(RobotEstimate {
                    id: spec.id,
                    pose,
                    T_cam_robot: t_cam_robot,
                    covariance: None,
                    reprojection_error_px: pair.best.reprojection_error_px,
                    ambiguity: pair.ambiguity(),
                });
            }
        }
        FrameEstimate {
            T_cam_world: world,
            robots,
            detection,
        }
    }

    fn marker_pose(&self, marker: &Marker) -> Result<PosePair, LocalizeError> {
        let side = self
            .config
            .lengths
            .get(marker.id)
            .ok_or(LocalizeError::NoMarkerLength { id: marker.id })?;
        let corners: Vec<Vector2<f64>> = marker
            .corners
            .iter()
            .map(|p| Vector2::new(p.x, p.y))
            .collect();
        Ok(solve_square(
            &self.camera,
            side,
            &corners,
            self.config.undistort,
        )?)
    }
}

fn find(markers: &[Marker], id: u32) -> Option<&Marker> {
    markers.iter().find(|m| m.id == id)
}
