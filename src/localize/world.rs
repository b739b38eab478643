//! Robot poses in the world frame from one frame's marker detections.
//!
//! Per frame ([`Localizer::process`]):
//! 1. **Detect** with the configured [`Detector`]; the corners of the floor and robot markers
//!    are re-measured from their edges ([`super::refine_corners_by_edges`], on by default):
//!    the detector's `cornerSubPix` corners sit 0.15-0.3 px inside a blurred marker, which
//!    tilts a 5 cm world marker by ~0.7° and moves robots by millimetres.
//! 2. **World frame** `T_cam_world` from every visible floor marker of the [`WorldMap`]
//!    together: IPPE (`solve_planar`) on all their corners, both solutions refined by LM.
//!    *World ambiguity*: the lower pixel error wins, except when the two are within
//!    [`WORLD_AMBIGUITY_RATIO`] and a previous world exists: then the one whose rotation is
//!    nearer the previous world wins (temporal consistency; with several floor markers the
//!    pose is rarely ambiguous at all).
//! 3. **Fusion** (on by default; the camera and the floor are static): each floor marker's
//!    corners are averaged over the last [`LocalizerConfig::fusion_window`] frames and the
//!    world is solved from the averages of every floor marker seen so far. A frame whose
//!    floor corners move more than `jump_px` from their averages keeps the fused world; after
//!    `jump_frames` such frames in a row the averages restart from the new view (a bumped
//!    camera). A frame without floor markers uses the last world ([`WorldSource::Remembered`]).
//! 4. **Robots**: IPPE on the robot marker; of its two mirror solutions the one whose marker
//!    normal agrees best with the world's z axis (`R_cam_world·e_z`) is taken, since a
//!    robot's marker lies parallel to the floor — this removes the flips that picking the
//!    lower reprojection error makes on small markers. The pose is then refined by LM
//!    ([`Estimator::Full3d`]: `T_world_robot = T_cam_world⁻¹ · T_cam_robot`, a proper rigid
//!    transform; the original script subtracted camera-frame translations and Euler angles,
//!    which is only right for a camera looking straight down along the world axes) or fitted
//!    on the plane z = robot height ([`Estimator::Planar`], the default: 3 parameters against
//!    8 corner coordinates). The covariance of (x, y, yaw) comes from the reprojection
//!    Jacobian.

use super::planar;
use super::{refine_corners_by_edges, LocalizeError, WorldMap};
use crate::aruco::{Detection, Detector, Marker};
use crate::camera::{project_points, CameraModel, UndistortMode};
use crate::pose::{
    euler_from_rotation, marker_object_points, refine_pair, refine_pose_lm, rotation_of,
    solve_planar, solve_square, MarkerLengths, PoseSolution, RefineCriteria, Se3,
};
use image::GrayImage;
use nalgebra::{Matrix3, Vector2, Vector3};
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

/// How a robot's (x, y, yaw) is estimated from its marker.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Estimator {
    /// The marker's full 6-DoF pose (IPPE, floor-normal choice, LM refinement), then
    /// `T_world_cam · T_cam_robot`.
    Full3d,
    /// x, y, yaw on the plane z = robot height, the marker parallel to the floor, fitted to
    /// the four corners (3-DoF LM from the chosen IPPE pose). More accurate on the arena
    /// (see `tests/localize_truth.rs`), so the default.
    #[default]
    Planar,
}

impl std::str::FromStr for Estimator {
    type Err = LocalizeError;

    /// `full3d` or `planar` (case-insensitive), for command lines.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s.to_ascii_lowercase().as_str() {
            "full3d" | "full-3d" | "3d" => Ok(Estimator::Full3d),
            "planar" => Ok(Estimator::Planar),
            _ => Err(LocalizeError::BadConfig(format!(
                "unknown estimator {s:?} (use full3d or planar)"
            ))),
        }
    }
}

/// Where a frame's world frame came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum WorldSource {
    /// Floor markers were seen in this frame (the world may still be the fused estimate).
    Seen,
    /// No floor marker was seen: the last (fused) world frame is used.
    Remembered,
    /// No world frame yet.
    #[default]
    Unknown,
}

/// Whether this frame's floor markers moved against the fused world (see
/// [`LocalizerConfig::jump_px`]): a moved or bumped camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum WorldJump {
    /// No floor marker moved (or no fusion).
    #[default]
    None,
    /// Floor markers moved but fewer than `jump_frames` frames in a row: the frame keeps the
    /// fused world, so its poses may be wrong if the camera really moved.
    Held,
    /// The fused world restarted from this frame's view.
    Reanchored,
}

impl WorldJump {
    /// `held` / `reanchored` (the output line's `"world_jump"`); `None` for no jump.
    pub fn name(self) -> Option<&'static str> {
        match self {
            WorldJump::None => None,
            WorldJump::Held => Some("held"),
            WorldJump::Reanchored => Some("reanchored"),
        }
    }
}

/// What the localizer needs besides the camera and the detector.
#[derive(Debug, Clone, PartialEq)]
pub struct LocalizerConfig {
    /// Id of the floor marker that defines the world frame (at the origin, axes along the
    /// world's), used when `map` is `None`.
    pub world_marker: u32,
    /// The robots to report.
    pub robots: Vec<RobotSpec>,
    /// Marker side lengths (metres) for the world marker and every robot.
    pub lengths: MarkerLengths,
    /// How marker corners are undistorted before IPPE.
    pub undistort: UndistortMode,
    /// How robots are estimated (default [`Estimator::Planar`]).
    pub estimator: Estimator,
    /// Floor markers at known poses that together define the world frame; `None` is the
    /// world marker alone at the origin.
    pub map: Option<WorldMap>,
    /// Re-measure the corners of the floor and robot markers from their edges
    /// ([`super::refine_corners_by_edges`]) before the pose (default on: removes the
    /// detector's inward corner bias).
    pub refine_edges: bool,
    /// Fuse the world frame over frames (default on): the camera and the floor are taken as
    /// static, so the floor markers' corners are averaged over the last `fusion_window`
    /// frames and the world is solved from the averages.
    pub fuse_world: bool,
    /// Frames in the running average of the floor corners (≥ 1).
    pub fusion_window: u32,
    /// A floor marker whose corners move more than this (RMS, pixels) from their average is a
    /// jump: the frame keeps the fused world; after `jump_frames` such frames in a row the
    /// average restarts (the camera was moved).
    pub jump_px: f64,
    /// Consecutive jumping frames that re-anchor the fused world (≥ 1).
    pub jump_frames: u32,
    /// Corner noise σ (pixels per coordinate) for the covariances; `None` estimates it from
    /// each marker's residuals.
    pub corner_sigma_px: Option<f64>,
}

/// Default [`LocalizerConfig::fusion_window`]: 10 s at 30 fps.
pub const DEFAULT_FUSION_WINDOW: u32 = 300;
/// Default [`LocalizerConfig::jump_px`]: far above the corner noise (0.05-0.2 px) and below a
/// bumped camera's shift.
pub const DEFAULT_JUMP_PX: f64 = 1.5;
/// Default [`LocalizerConfig::jump_frames`].
pub const DEFAULT_JUMP_FRAMES: u32 = 3;
/// When the two world poses' pixel errors are within this ratio, the one nearer the previous
/// world wins over the lower error (temporal consistency of the world marker's ambiguity).
pub const WORLD_AMBIGUITY_RATIO: f64 = 3.0;
/// A floor marker whose RMS corner error under the world fitted to all floor markers exceeds
/// this (pixels) and [`FLOOR_OUTLIER_RATIO`] times the median marker's is left out of the
/// world (far above the 0.05-0.2 px corner noise, below a covered corner's error).
pub const FLOOR_OUTLIER_PX: f64 = 1.0;
/// See [`FLOOR_OUTLIER_PX`].
pub const FLOOR_OUTLIER_RATIO: f64 = 4.0;

impl LocalizerConfig {
    /// A configuration with overcam's defaults for everything not given (accurate
    /// undistortion, planar estimator, edge refinement, world fusion). Build configurations
    /// with this and set fields afterwards, so new fields keep their defaults.
    pub fn new(world_marker: u32, robots: Vec<RobotSpec>, lengths: MarkerLengths) -> Self {
        Self {
            world_marker,
            robots,
            lengths,
            undistort: UndistortMode::accurate(),
            estimator: Estimator::default(),
            map: None,
            refine_edges: true,
            fuse_world: true,
            fusion_window: DEFAULT_FUSION_WINDOW,
            jump_px: DEFAULT_JUMP_PX,
            jump_frames: DEFAULT_JUMP_FRAMES,
            corner_sigma_px: None,
        }
    }

    /// The floor map in use: `map`, or the world marker alone at the origin.
    pub fn world_map(&self) -> WorldMap {
        self.map
            .clone()
            .unwrap_or_else(|| WorldMap::single(self.world_marker, None))
    }

    /// Checks that every marker has a length, robots are listed once with finite heights and
    /// do not reuse floor ids, and the fusion settings are in range.
    ///
    /// # Errors
    /// [`LocalizeError::NoMarkerLength`], [`LocalizeError::BadConfig`] or
    /// [`LocalizeError::BadMap`].
    pub fn validate(&self) -> Result<(), LocalizeError> {
        let map = self.world_map();
        map.validate()?;
        let mut ids: Vec<u32> = map.markers.iter().map(|m| m.id).collect();
        for robot in &self.robots {
            if !robot.height_m.is_finite() || !robot.yaw_offset_rad.is_finite() {
                return Err(LocalizeError::BadConfig(format!(
                    "robot {} has a height or yaw offset that is not finite",
                    robot.id
                )));
            }
            if ids.contains(&robot.id) {
                return Err(LocalizeError::BadConfig(format!(
                    "marker id {} is used twice (floor markers and robots must differ)",
                    robot.id
                )));
            }
            ids.push(robot.id);
        }
        for m in &map.markers {
            map.corners_world(m, &self.lengths)?;
        }
        for robot in &self.robots {
            if self.lengths.get(robot.id).is_none() {
                return Err(LocalizeError::NoMarkerLength { id: robot.id });
            }
        }
        if self.fusion_window == 0 || self.jump_frames == 0 {
            return Err(LocalizeError::BadConfig(
                "fusion_window and jump_frames must be at least 1".into(),
            ));
        }
        if !(self.jump_px.is_finite() && self.jump_px > 0.0) {
            return Err(LocalizeError::BadConfig(format!(
                "jump_px is {} (must be positive pixels)",
                self.jump_px
            )));
        }
        if let Some(s) = self.corner_sigma_px {
            if !(s.is_finite() && s > 0.0) {
                return Err(LocalizeError::BadConfig(format!(
                    "corner_sigma_px is {s} (must be positive pixels)"
                )));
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
    /// Its pose in the world frame (heading includes the robot's yaw offset). With
    /// [`Estimator::Planar`], x, y and yaw are the planar fit and z, roll, pitch those of the
    /// unconstrained 3-D pose (a check of the flat-floor assumption).
    pub pose: WorldPose,
    /// The robot marker's pose in the camera frame (the chosen, refined 3-D pose).
    pub T_cam_robot: Se3,
    /// Covariance of (x, y, yaw) in metres² and radians² from the corner noise (the world
    /// frame's own error is not included), if computed.
    pub covariance: Option<Matrix3<f64>>,
    /// RMS reprojection error of the estimate, pixels (over the 8 corner coordinates).
    pub reprojection_error_px: f64,
    /// The IPPE ambiguity ratio of the robot marker (see [`crate::pose::PosePair::ambiguity`]).
    pub ambiguity: f64,
    /// True when the floor normal chose IPPE's second (higher-error) solution: the flip
    /// that picking the lower error would have made.
    pub ippe_second: bool,
}

/// What one frame says about the world and the robots.
#[derive(Debug, Clone, PartialEq, Default)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct FrameEstimate {
    /// The world frame in the camera frame used for this frame (seen or remembered).
    pub T_cam_world: Option<Se3>,
    /// Where `T_cam_world` came from.
    pub world_source: WorldSource,
    /// Whether the floor markers jumped against the fused world in this frame.
    pub world_jump: WorldJump,
    /// Floor markers seen in this frame (ids).
    pub floor_markers_seen: Vec<u32>,
    /// Floor markers seen in this frame but left out of its world (ids): they moved against
    /// their average while most did not, or did not fit the others (a robot covering part
    /// of a marker; see [`FLOOR_OUTLIER_PX`]).
    pub floor_markers_rejected: Vec<u32>,
    /// Robots seen in this frame (only when a world is known), in configuration order.
    pub robots: Vec<RobotEstimate>,
    /// The detector's output for the frame (corners of floor and robot markers edge-refined
    /// when the configuration says so).
    pub detection: Detection,
}

impl FrameEstimate {
    /// True when floor markers were seen in this frame and gave the world frame.
    pub fn world_visible(&self) -> bool {
        self.world_source == WorldSource::Seen
    }
}

/// Running averages of the floor markers' corners (static camera).
#[derive(Debug, Clone, Default)]
struct Fusion {
    /// Per floor marker id: frames averaged (capped at the window) and the mean corners.
    means: Vec<(u32, u32, [Vector2<f64>; 4])>,
    /// Consecutive frames whose corners jumped.
    jumping: u32,
}

/// One floor marker's observation: world corners and pixels.
type FloorObs = (u32, [Vector3<f64>; 4], [Vector2<f64>; 4]);

/// Frame → world frame and robot poses. Owns a [`Detector`] (and its scratch buffers) and the
/// fused world frame.
///
/// [`Localizer::process`] takes grey frames; [`Localizer::estimate`] takes detections, here
/// made by projecting the markers of a known scene: the world marker (id 0) on the floor
/// under a camera 1.5 m up looking straight down, and a robot (marker 7, 0.1 m above the
/// floor) at x = 0.3 m, y = 0.2 m.
///
/// ```
/// # fn main() -> Result<(), overcam::Error> {
/// use nalgebra::{Point2, Vector3};
/// use overcam::aruco::{Detection, Detector, DetectorParameters, Dictionary, Marker};
/// use overcam::camera::{project_points, read_calibration};
/// use overcam::localize::{Localizer, LocalizerConfig, RobotSpec};
/// use overcam::pose::{marker_object_points, MarkerLengths};
///
/// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/calib/opencv-samples-left.yaml");
/// let camera = read_calibration(std::path::Path::new(path))?.model;
/// let detector = Detector::new(
///     Dictionary::predefined("4x4_50")?.clone(),
///     DetectorParameters::default(),
/// )?;
/// let robots = vec![RobotSpec::new(7, 0.1)];
/// let config = LocalizerConfig::new(0, robots, MarkerLengths::uniform(0.1)?);
/// let mut localizer = Localizer::new(camera, detector, config)?;
///
/// // Camera looking down: X_cam = Rx(π)·X_world + (0, 0, 1.5).
/// let rvec = Vector3::new(std::f64::consts::PI, 0.0, 0.0);
/// let tvec = Vector3::new(0.0, 0.0, 1.5);
/// let seen = |id: u32, at: Vector3<f64>| -> Result<Marker, overcam::Error> {
///     let corners = marker_object_points(0.1)?.map(|c| c + at);
///     let px = project_points(&camera, &rvec, &tvec, &corners)?;
///     let corners = [0, 1, 2, 3].map(|i| Point2::from(px[i]));
///     Ok(Marker { id, corners, hamming: 0, inverted: false })
/// };
/// let detection = Detection {
///     markers: vec![seen(0, Vector3::zeros())?, seen(7, Vector3::new(0.3, 0.2, 0.1))?],
///     rejected: Vec::new(),
/// };
///
/// let frame = localizer.estimate(detection);
/// assert!(frame.world_visible());
/// let robot = &frame.robots[0].pose;
/// assert!((robot.x - 0.3).abs() < 1e-3 && (robot.y - 0.2).abs() < 1e-3);
/// assert!(robot.yaw.abs() < 1e-3);
/// # Ok(())
/// # }
/// ```
#[derive(Debug)]
pub struct Localizer {
    camera: CameraModel,
    detector: Detector,
    config: LocalizerConfig,
    /// Floor markers with their world corners.
    floor: Vec<(u32, [Vector3<f64>; 4])>,
    fusion: Fusion,
    /// The last world frame used (fused or per frame).
    world: Option<Se3>,
}

impl Localizer {
    /// A localizer for `camera` with `detector` (its dictionary holds the floor and robot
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
        let map = config.world_map();
        let floor = map
            .markers
            .iter()
            .map(|m| Ok((m.id, map.corners_world(m, &config.lengths)?)))
            .collect::<Result<Vec<_>, LocalizeError>>()?;
        Ok(Self {
            camera,
            detector,
            config,
            floor,
            fusion: Fusion::default(),
            world: None,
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

    /// The current world frame (fused, or the last seen), if any.
    #[allow(non_snake_case)]
    pub fn T_cam_world(&self) -> Option<Se3> {
        self.world
    }

    /// Forgets the fused and remembered world frame (e.g. after moving the camera on
    /// purpose).
    pub fn reset_world(&mut self) {
        self.fusion = Fusion::default();
        self.world = None;
    }

    /// Detects markers in a grey frame, refines the corners of the markers in use from their
    /// edges (when configured) and estimates the world frame and robots.
    ///
    /// # Errors
    /// [`LocalizeError::Detect`] when the detector rejects the frame.
    pub fn process(&mut self, gray: &GrayImage) -> Result<FrameEstimate, LocalizeError> {
        let mut detection = self.detector.detect(gray)?;
        if self.config.refine_edges {
            let border = self.detector.params().marker_border_bits.max(1) as usize;
            let cells = self.detector.dictionary().marker_size() + 2 * border;
            for m in &mut detection.markers {
                if self.uses(m.id) {
                    m.corners = refine_corners_by_edges(gray, &self.camera, &m.corners, cells);
                }
            }
        }
        Ok(self.estimate(detection))
    }

    fn uses(&self, id: u32) -> bool {
        self.floor.iter().any(|f| f.0 == id) || self.config.robots.iter().any(|r| r.id == id)
    }

    /// Estimates the world frame and robots from detections (from this crate's detector or
    /// any other, corners in OpenCV's order and pixel convention; no edge refinement here),
    /// updating the fused world. Markers whose pose fails are left out.
    pub fn estimate(&mut self, detection: Detection) -> FrameEstimate {
        let obs: Vec<FloorObs> = self
            .floor
            .iter()
            .filter_map(|(id, world)| {
                find(&detection.markers, *id).map(|m| (*id, *world, m.corners.map(|p| p.coords)))
            })
            .collect();
        let floor_markers_seen = obs.iter().map(|o| o.0).collect();
        let (world, world_source, world_jump, floor_markers_rejected) = self.update_world(&obs);
        let mut robots = Vec::new();
        if let Some(t_cam_world) = world {
            for spec in &self.config.robots {
                if let Some(marker) = find(&detection.markers, spec.id) {
                    if let Some(r) = self.robot(&t_cam_world, spec, marker) {
                        robots.push(r);
                    }
                }
            }
        }
        FrameEstimate {
            T_cam_world: world,
            world_source,
            world_jump,
            floor_markers_seen,
            floor_markers_rejected,
            robots,
            detection,
        }
    }

    /// This frame's world frame, where it came from, whether the floor jumped and the floor
    /// markers left out of it; updates the fusion.
    fn update_world(
        &mut self,
        obs: &[FloorObs],
    ) -> (Option<Se3>, WorldSource, WorldJump, Vec<u32>) {
        if obs.is_empty() {
            return (self.world, self.remembered(), WorldJump::None, Vec::new());
        }
        if !self.config.fuse_world {
            let frame = self.solve_world_robust(obs, self.world.as_ref());
            return match frame {
                Some((w, dropped)) => {
                    self.world = Some(w);
                    (Some(w), WorldSource::Seen, WorldJump::None, dropped)
                }
                None => (self.world, self.remembered(), WorldJump::None, Vec::new()),
            };
        }
        // Jump test against the running averages. When only a minority of the floor markers
        // with an average moved, those are outliers of this frame (a robot covering part of
        // a marker), not a moved camera: they are left out of this frame.
        let moved: Vec<bool> = obs
            .iter()
            .map(|(id, _, px)| {
                self.fusion.means.iter().any(|(mid, _, mean)| {
                    mid == id && {
                        let ss: f64 = (0..4).map(|k| (px[k] - mean[k]).norm_squared()).sum();
                        (ss / 4.0).sqrt() > self.config.jump_px
                    }
                })
            })
            .collect();
        let known = obs
            .iter()
            .filter(|o| self.fusion.means.iter().any(|m| m.0 == o.0))
            .count();
        let n_moved = moved.iter().filter(|&&m| m).count();
        let mut rejected = Vec::new();
        let steady: Vec<FloorObs>;
        let (obs, jump) = if n_moved > 0 && 2 * n_moved < known {
            let (out, kept): (Vec<_>, Vec<_>) = obs.iter().zip(&moved).partition(|(_, &m)| m);
            rejected = out.iter().map(|(o, _)| o.0).collect();
            steady = kept.iter().map(|(o, _)| **o).collect();
            (&steady[..], false)
        } else {
            (obs, n_moved > 0)
        };
        let mut world_jump = WorldJump::None;
        if jump {
            self.fusion.jumping += 1;
            if self.fusion.jumping < self.config.jump_frames {
                if self.world.is_some() {
                    return (self.world, WorldSource::Seen, WorldJump::Held, rejected);
                }
            } else {
                self.fusion = Fusion::default();
                self.world = None;
                world_jump = WorldJump::Reanchored;
            }
        } else {
            self.fusion.jumping = 0;
        }
        let window = self.config.fusion_window;
        for (id, _, px) in obs {
            match self.fusion.means.iter_mut().find(|m| m.0 == *id) {
                Some((_, n, mean)) => {
                    *n = (*n + 1).min(window);
                    let w = 1.0 / f64::from(*n);
                    for k in 0..4 {
                        mean[k] += (px[k] - mean[k]) * w;
                    }
                }
                None => self.fusion.means.push((*id, 1, *px)),
            }
        }
        let fused_obs: Vec<FloorObs> = self
            .fusion
            .means
            .iter()
            .filter_map(|(id, _, mean)| {
                self.floor
                    .iter()
                    .find(|f| f.0 == *id)
                    .map(|f| (*id, f.1, *mean))
            })
            .collect();
        let reference = self.world;
        let fused = self.solve_world_robust(&fused_obs, reference.as_ref());
        if let Some((_, dropped)) = &fused {
            // An average that does not fit the others (first seen while partly covered)
            // starts again from the next view.
            self.fusion.means.retain(|m| !dropped.contains(&m.0));
            rejected.extend(
                dropped
                    .iter()
                    .copied()
                    .filter(|id| obs.iter().any(|o| o.0 == *id)),
            );
        }
        match fused
            .map(|(w, _)| w)
            .or_else(|| self.solve_world(obs, reference.as_ref()))
        {
            Some(w) => {
                self.world = Some(w);
                (Some(w), WorldSource::Seen, world_jump, rejected)
            }
            None => (self.world, self.remembered(), world_jump, rejected),
        }
    }

    fn remembered(&self) -> WorldSource {
        if self.world.is_some() {
            WorldSource::Remembered
        } else {
            WorldSource::Unknown
        }
    }

    /// `T_cam_world` from floor observations: IPPE on all their corners together, both
    /// solutions refined by LM; the lower pixel error wins unless the two are within
    /// [`WORLD_AMBIGUITY_RATIO`] and a previous world exists, then the nearer rotation wins.
    fn solve_world(&self, obs: &[FloorObs], reference: Option<&Se3>) -> Option<Se3> {
        self.solve_world_robust(obs, reference).map(|(w, _)| w)
    }

    /// [`Self::solve_world_once`], then, while at least three floor markers remain, the one
    /// that fits worst is dropped and the world solved again if its RMS corner error exceeds
    /// [`FLOOR_OUTLIER_PX`] and [`FLOOR_OUTLIER_RATIO`] times the median marker's: a floor
    /// marker partly covered by a robot is still detected, with a corner on the robot's edge,
    /// and would tilt the world by degrees. Returns the world and the ids dropped.
    fn solve_world_robust(
        &self,
        obs: &[FloorObs],
        reference: Option<&Se3>,
    ) -> Option<(Se3, Vec<u32>)> {
        let mut kept = obs.to_vec();
        let mut dropped = Vec::new();
        loop {
            let world = self.solve_world_once(&kept, reference)?;
            if kept.len() < 3 {
                return Some((world, dropped));
            }
            let (rvec, tvec) = world.to_rvec_tvec();
            let mut errors = Vec::with_capacity(kept.len());
            for o in &kept {
                let px = project_points(&self.camera, &rvec, &tvec, &o.1).ok()?;
                let ss: f64 = px
                    .iter()
                    .zip(&o.2)
                    .map(|(a, b)| (a - b).norm_squared())
                    .sum();
                errors.push((ss / 4.0).sqrt());
            }
            let (worst, &worst_px) = errors
                .iter()
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(b.1))?;
            let mut sorted = errors.clone();
            sorted.sort_by(f64::total_cmp);
            let median = sorted[sorted.len() / 2];
            if worst_px <= FLOOR_OUTLIER_PX.max(FLOOR_OUTLIER_RATIO * median) {
                return Some((world, dropped));
            }
            dropped.push(kept.remove(worst).0);
        }
    }

    fn solve_world_once(&self, obs: &[FloorObs], reference: Option<&Se3>) -> Option<Se3> {
        let object: Vec<Vector3<f64>> = obs.iter().flat_map(|o| o.1).collect();
        let image: Vec<Vector2<f64>> = obs.iter().flat_map(|o| o.2).collect();
        let pair = solve_planar(&self.camera, &object, &image, self.config.undistort).ok()?;
        let pair = refine_pair(
            &self.camera,
            &object,
            &image,
            &pair,
            &RefineCriteria::default(),
        )
        .unwrap_or(pair);
        let best = pair.best.se3().ok()?;
        let (Some(reference), Some(second)) = (reference, pair.second) else {
            return Some(best);
        };
        if pair.ambiguity() > WORLD_AMBIGUITY_RATIO {
            return Some(best);
        }
        let second = second.se3().ok()?;
        let dist = |t: &Se3| (t.rotation().inverse() * reference.rotation()).angle();
        Some(if dist(&second) < dist(&best) {
            second
        } else {
            best
        })
    }

    /// One robot from its marker: IPPE, the solution whose normal agrees best with the
    /// world's z axis, then the configured estimator.
    fn robot(&self, t_cam_world: &Se3, spec: &RobotSpec, marker: &Marker) -> Option<RobotEstimate> {
        let side = self.config.lengths.get(marker.id)?;
        let corners: [Vector2<f64>; 4] = marker.corners.map(|p| p.coords);
        let pair = solve_square(&self.camera, side, &corners, self.config.undistort).ok()?;
        let up = t_cam_world.rotation() * Vector3::z();
        let agreement = |s: &PoseSolution| (rotation_of(s) * Vector3::z()).dot(&up);
        let (chosen, ippe_second) = match pair.second {
            Some(second) if agreement(&second) > agreement(&pair.best) => (second, true),
            _ => (pair.best, false),
        };
        let object = marker_object_points(side).ok()?;
        let refined = refine_pose_lm(
            &self.camera,
            &object,
            &corners,
            &chosen.rvec,
            &chosen.tvec,
            &RefineCriteria::default(),
        )
        .map(|r| r.solution)
        .unwrap_or(chosen);
        let t_cam_robot = refined.se3().ok()?;
        let t_world_cam = t_cam_world.inverse();
        let full = WorldPose::from_se3(&t_world_cam.compose(&t_cam_robot));
        let (mut pose, covariance, error_px) = match self.config.estimator {
            Estimator::Full3d => {
                let var = planar::noise_variance(
                    self.config.corner_sigma_px,
                    8.0 * refined.reprojection_error_px.powi(2),
                    6,
                );
                let cov = planar::full3d_covariance(
                    &self.camera,
                    &t_world_cam,
                    &t_cam_robot,
                    &object,
                    var,
                );
                (full, cov, refined.reprojection_error_px)
            }
            Estimator::Planar => {
                // The planar fit starts from the 3-D pose's heading (its x axis on the floor).
                let xa = (t_world_cam.compose(&t_cam_robot)).rotation() * Vector3::x();
                let start = super::Pose2::new(full.x, full.y, xa.y.atan2(xa.x));
                let fit = planar::fit_planar(
                    &self.camera,
                    t_cam_world,
                    &object,
                    &corners,
                    spec.height_m,
                    start,
                )?;
                let var = planar::noise_variance(self.config.corner_sigma_px, fit.ssr, 3);
                let cov = fit.jtj.try_inverse().map(|inv| inv * var);
                let pose = WorldPose {
                    x: fit.pose.x,
                    y: fit.pose.y,
                    yaw: fit.pose.yaw,
                    ..full
                };
                (pose, cov, fit.rms_px)
            }
        };
        pose.yaw = super::odometry::wrap_angle(pose.yaw + spec.yaw_offset_rad);
        let finite = [pose.x, pose.y, pose.z, pose.yaw, pose.pitch, pose.roll]
            .iter()
            .all(|v| v.is_finite());
        finite.then(|| RobotEstimate {
            id: spec.id,
            pose,
            T_cam_robot: t_cam_robot,
            covariance: covariance.filter(|c| c.iter().all(|v| v.is_finite())),
            reprojection_error_px: error_px,
            ambiguity: pair.ambiguity(),
            ippe_second,
        })
    }
}

fn find(markers: &[Marker], id: u32) -> Option<&Marker> {
    markers.iter().find(|m| m.id == id)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::{DetectorParameters, Dictionary};
    use crate::camera::{project_points, Distortion, Intrinsics};
    use nalgebra::{Point2, Rotation3};

    fn camera() -> CameraModel {
        CameraModel::new(
            Intrinsics::new(1400.0, 1400.0, 959.5, 539.5, 0.0).unwrap(),
            Distortion::from_coeffs(&[-0.12, 0.08, 0.0, 0.0, 0.0]).unwrap(),
        )
        .unwrap()
    }

    /// `T_cam_world` of a camera `height` metres up, looking down, tilted by `tilt` radians.
    fn t_cam_world(x: f64, tilt: f64) -> Se3 {
        let down = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI + tilt);
        Se3::new(down, Vector3::new(x, 0.1, 1.5)).unwrap().inverse()
    }

    fn corners(t_cam_marker: &Se3) -> [Point2<f64>; 4] {
        let (rv, tv) = t_cam_marker.to_rvec_tvec();
        let px = project_points(&camera(), &rv, &tv, &marker_object_points(0.05).unwrap()).unwrap();
        std::array::from_fn(|k| Point2::from(px[k]))
    }

    fn marker(id: u32, corners: [Point2<f64>; 4]) -> Marker {
        Marker {
            id,
            corners,
            hamming: 0,
            inverted: false,
        }
    }

    fn localizer(config: LocalizerConfig) -> Localizer {
        let det = Detector::new(
            Dictionary::load("4x4_50").unwrap(),
            DetectorParameters::default(),
        )
        .unwrap();
        Localizer::new(camera(), det, config).unwrap()
    }

    fn config() -> LocalizerConfig {
        let mut robot = RobotSpec::new(1, 0.06);
        robot.yaw_offset_rad = 0.5;
        LocalizerConfig::new(0, vec![robot], MarkerLengths::uniform(0.05).unwrap())
    }

    fn robot_at(world: &Se3, x: f64, y: f64, yaw: f64) -> Marker {
        let t = Se3::new(
            Rotation3::from_axis_angle(&Vector3::z_axis(), yaw),
            Vector3::new(x, y, 0.06),
        )
        .unwrap();
        marker(1, corners(&world.compose(&t)))
    }

    fn detection(markers: Vec<Marker>) -> Detection {
        Detection {
            markers,
            rejected: vec![],
        }
    }

    #[test]
    fn exact_corners_give_the_exact_robot_pose_with_both_estimators() {
        let world = t_cam_world(0.3, 0.1);
        for estimator in [Estimator::Planar, Estimator::Full3d] {
            let mut c = config();
            c.estimator = estimator;
            let mut loc = localizer(c);
            let est = loc.estimate(detection(vec![
                marker(0, corners(&world)),
                robot_at(&world, 0.4, 0.2, 1.0),
            ]));
            assert_eq!(est.world_source, WorldSource::Seen);
            let r = &est.robots[0];
            assert!((r.pose.x - 0.4).abs() < 1e-7, "{estimator:?} {:?}", r.pose);
            assert!((r.pose.y - 0.2).abs() < 1e-7, "{estimator:?} {:?}", r.pose);
            assert!((r.pose.z - 0.06).abs() < 1e-6, "{estimator:?} {:?}", r.pose);
            // The yaw offset is added to the marker's heading.
            assert!(
                (r.pose.yaw - 1.5).abs() < 1e-7,
                "{estimator:?} {:?}",
                r.pose
            );
            assert!(r.pose.roll.abs() < 1e-6 && r.pose.pitch.abs() < 1e-6);
        }
    }

    #[test]
    fn a_hidden_world_is_remembered_and_unknown_before_any() {
        let world = t_cam_world(0.3, 0.1);
        let mut loc = localizer(config());
        let robot = robot_at(&world, 0.1, -0.1, 0.0);
        let first = loc.estimate(detection(vec![robot.clone()]));
        assert_eq!(first.world_source, WorldSource::Unknown);
        assert!(first.robots.is_empty() && first.T_cam_world.is_none());
        loc.estimate(detection(vec![marker(0, corners(&world))]));
        let later = loc.estimate(detection(vec![robot]));
        assert_eq!(later.world_source, WorldSource::Remembered);
        assert!(!later.world_visible());
        assert_eq!(later.robots.len(), 1);
        assert!((later.robots[0].pose.x - 0.1).abs() < 1e-6);
    }

    #[test]
    fn a_moved_camera_re_anchors_the_fused_world_after_jump_frames() {
        let (a, b) = (t_cam_world(0.3, 0.1), t_cam_world(0.35, 0.12));
        let mut loc = localizer(config());
        for _ in 0..5 {
            loc.estimate(detection(vec![marker(0, corners(&a))]));
        }
        let near = |t: Option<Se3>, to: &Se3| {
            t.is_some_and(|t| (t.translation() - to.translation()).norm() < 1e-6)
        };
        for k in 1..=DEFAULT_JUMP_FRAMES {
            let est = loc.estimate(detection(vec![marker(0, corners(&b))]));
            assert_eq!(est.world_source, WorldSource::Seen);
            if k < DEFAULT_JUMP_FRAMES {
                assert!(near(est.T_cam_world, &a), "frame {k} keeps the fused world");
                assert_eq!(est.world_jump, WorldJump::Held);
            } else {
                assert!(near(est.T_cam_world, &b), "frame {k} re-anchors");
                assert_eq!(est.world_jump, WorldJump::Reanchored);
            }
        }
        let settled = loc.estimate(detection(vec![marker(0, corners(&b))]));
        assert_eq!(settled.world_jump, WorldJump::None);
    }

    #[test]
    fn estimators_parse_from_their_names() {
        assert_eq!("planar".parse::<Estimator>(), Ok(Estimator::Planar));
        assert_eq!("Full3d".parse::<Estimator>(), Ok(Estimator::Full3d));
        assert!("flat".parse::<Estimator>().is_err());
    }

    #[test]
    fn bad_configurations_are_rejected() {
        let mut c = config();
        c.map = Some(WorldMap::single(1, Some(0.05)));
        assert!(matches!(c.validate(), Err(LocalizeError::BadConfig(_))));
        let mut c = config();
        c.fusion_window = 0;
        assert!(c.validate().is_err());
        let mut c = config();
        c.jump_px = f64::NAN;
        assert!(c.validate().is_err());
        let mut c = config();
        c.lengths = MarkerLengths::parse(&["0=0.05"]).unwrap();
        assert_eq!(c.validate(), Err(LocalizeError::NoMarkerLength { id: 1 }));
    }
}
