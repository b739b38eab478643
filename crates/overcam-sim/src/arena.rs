//! A synthetic overhead arena: a 1080p camera with distortion above a textured floor, floor
//! markers that define the world frame, and robots carrying markers at a height, driving
//! known paths. Every frame is rendered by [`Renderer`] with the floor cached, and comes with
//! the exact world poses of the robots.
//!
//! Used by the localization tests, `overcam localize --synthetic` and the experiment. World
//! frame as in [`overcam::localize`]: origin at the world marker's centre, z up, yaw
//! counter-clockwise positive.

use super::{Background, Lighting, PlacedMarker, RadianceCache, Renderer, Scene, SimError};
use super::{MarkerTruth, Texture};
use image::GrayImage;
use nalgebra::{Rotation3, Vector3};
use overcam::aruco::Dictionary;
use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
use overcam::localize::source::{Frame, FrameSource, Pacer, SourceError};
use overcam::localize::Pose2;
use overcam::pose::Se3;
use std::f64::consts::PI;
use std::time::Instant;

/// A closed path driven at constant angular rate, the robot facing along it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RobotPath {
    /// A figure of eight (Gerono lemniscate): `x = cx + a·sin φ`, `y = cy + b·sin 2φ`,
    /// `φ = 2π t / period`.
    FigureEight {
        /// Centre x, metres.
        cx: f64,
        /// Centre y, metres.
        cy: f64,
        /// Half-width along x, metres.
        a: f64,
        /// Half-height along y, metres.
        b: f64,
        /// Time for one loop, seconds.
        period_s: f64,
    },
    /// A circle, counter-clockwise.
    Circle {
        /// Centre x, metres.
        cx: f64,
        /// Centre y, metres.
        cy: f64,
        /// Radius, metres.
        radius: f64,
        /// Time for one loop, seconds.
        period_s: f64,
    },
    /// Standing still.
    Still(Pose2),
}

impl RobotPath {
    /// The pose at time `t_s` (seconds): position and the heading of the path's tangent.
    pub fn pose(&self, t_s: f64) -> Pose2 {
        match *self {
            RobotPath::FigureEight {
                cx,
                cy,
                a,
                b,
                period_s,
            } => {
                let w = 2.0 * PI / period_s;
                let phi = w * t_s;
                let (dx, dy) = (a * w * phi.cos(), 2.0 * b * w * (2.0 * phi).cos());
                Pose2::new(cx + a * phi.sin(), cy + b * (2.0 * phi).sin(), dy.atan2(dx))
            }
            RobotPath::Circle {
                cx,
                cy,
                radius,
                period_s,
            } => {
                let phi = 2.0 * PI * t_s / period_s;
                Pose2::new(
                    cx + radius * phi.cos(),
                    cy + radius * phi.sin(),
                    overcam::localize::odometry::wrap_angle(phi + PI / 2.0),
                )
            }
            RobotPath::Still(p) => p,
        }
    }
}

/// A robot of the arena.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArenaRobot {
    /// Marker id (in the arena's dictionary).
    pub id: u32,
    /// Height of the marker surface above the floor, metres.
    pub height_m: f64,
    /// Side of the marker's black square, metres.
    pub side_m: f64,
    /// The path it drives.
    pub path: RobotPath,
}

/// A marker lying on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorMarker {
    /// Marker id.
    pub id: u32,
    /// Side of the black square, metres.
    pub side_m: f64,
    /// Pose on the floor (world frame).
    pub pose: Pose2,
}

/// Everything that defines an arena sequence.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct ArenaConfig {
    /// The camera (intrinsics and distortion).
    pub camera: CameraModel,
    /// Image size, pixels.
    pub size: ImageSize,
    /// The camera's pose in the world frame (`X_world = T_world_cam · X_cam`).
    pub T_world_cam: Se3,
    /// Dictionary name (overcam's, e.g. `4x4_50`).
    pub dictionary: String,
    /// Floor markers; the first is the world marker (its pose should be the identity).
    pub floor_markers: Vec<FloorMarker>,
    /// The robots.
    pub robots: Vec<ArenaRobot>,
    /// Frames per second of the sequence.
    pub fps: f64,
    /// Frame ranges `[start, end)` in which the world marker is covered (not drawn).
    pub world_hidden: Vec<(u64, u64)>,
    /// Floor texture (world x, y in metres).
    pub floor: Texture,
    /// Lighting.
    pub lighting: Lighting,
    /// Gaussian blur, pixels.
    pub blur_sigma_px: f64,
    /// Sensor noise, grey levels.
    pub noise_sigma: f64,
    /// Supersampling per pixel side.
    pub supersampling: u32,
    /// Seed of the per-frame noise.
    pub seed: u64,
}

/// Id of the default world marker (DICT_4X4_50).
pub const ARENA_WORLD_ID: u32 = 0;
/// Id of the default robot's marker.
pub const ARENA_ROBOT_ID: u32 = 1;
/// Height of the default camera above the floor, metres.
pub const ARENA_CAMERA_HEIGHT_M: f64 = 1.5;
/// Side of the default markers, metres.
pub const ARENA_MARKER_SIDE_M: f64 = 0.05;
/// Height of the default robot's marker above the floor (a Cozmo's top), metres.
pub const ARENA_ROBOT_HEIGHT_M: f64 = 0.06;

impl ArenaConfig {
    /// The default arena: a 1920x1080 webcam (f = 1400 px, k1 = −0.12, k2 = 0.08) 1.5 m above
    /// the floor, tilted 8° and turned 20° against the world marker (so that subtracting
    /// camera-frame vectors is visibly wrong), a 5 cm DICT_4X4_50 world marker (id 0) at the
    /// origin, one robot (id 1, 5 cm marker 6 cm above the floor) driving a 0.7 m x 0.4 m
    /// figure of eight in 40 s, 30 frames per second, room lighting, mild blur and noise, the
    /// world marker covered in frames 600-629.
    ///
    /// # Errors
    /// Never in practice (the constants are valid); the camera constructors are fallible.
    pub fn default_1080p() -> Result<Self, SimError> {
        let k = Intrinsics::new(1400.0, 1400.0, 959.5, 539.5, 0.0)?;
        let d = Distortion::from_coeffs(&[-0.12, 0.08, 0.0005, -0.0003, 0.0])?;
        let camera = CameraModel::new(k, d)?;
        // Camera above (0.45, 0.3): optical axis down (camera z = −world z), camera x along
        // world x turned by 20°, then tilted 8° about the camera's x axis.
        let down = Rotation3::from_matrix_unchecked(nalgebra::Matrix3::new(
            1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
        ));
        let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), 20f64.to_radians());
        let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), 8f64.to_radians());
        let r_world_cam = yaw * down * tilt;
        let t_world_cam = Se3::new(r_world_cam, Vector3::new(0.45, 0.1, ARENA_CAMERA_HEIGHT_M))?;
        Ok(Self {
            camera,
            size: ImageSize::new(1920, 1080)?,
            T_world_cam: t_world_cam,
            dictionary: "4x4_50".into(),
            floor_markers: vec![FloorMarker {
                id: ARENA_WORLD_ID,
                side_m: ARENA_MARKER_SIDE_M,
                pose: Pose2::default(),
            }],
            robots: vec![ArenaRobot {
                id: ARENA_ROBOT_ID,
                height_m: ARENA_ROBOT_HEIGHT_M,
                side_m: ARENA_MARKER_SIDE_M,
                path: RobotPath::FigureEight {
                    cx: 0.45,
                    cy: 0.3,
                    a: 0.35,
                    b: 0.2,
                    period_s: 40.0,
                },
            }],
            fps: 30.0,
            world_hidden: vec![(600, 630)],
            floor: Texture::ValueNoise {
                feature_m: 0.3,
                octaves: 4,
                mean: 0.55,
                amplitude: 0.2,
                seed: 7,
            },
            lighting: Lighting::room(),
            blur_sigma_px: 0.5,
            noise_sigma: 1.5,
            supersampling: 2,
            seed: 1,
        })
    }
}

/// Ids of the floor markers [`ArenaConfig::with_floor_map`] adds.
pub const ARENA_EXTRA_FLOOR_IDS: [u32; 3] = [2, 3, 4];

impl ArenaConfig {
    /// Adds three more 5 cm floor markers (ids [`ARENA_EXTRA_FLOOR_IDS`]) around the robot's
    /// path, turned against the world axes, so that the world frame survives the world
    /// marker being covered.
    pub fn with_floor_map(mut self) -> Self {
        let places = [(0.95, -0.05, 0.4), (0.05, 0.6, -1.2), (0.9, 0.6, 2.5)];
        for (id, (x, y, yaw)) in ARENA_EXTRA_FLOOR_IDS.iter().zip(places) {
            self.floor_markers.push(FloorMarker {
                id: *id,
                side_m: ARENA_MARKER_SIDE_M,
                pose: Pose2::new(x, y, yaw),
            });
        }
        self
    }

    /// The floor markers as a localizer map (world poses and sizes).
    pub fn world_map(&self) -> overcam::localize::WorldMap {
        overcam::localize::WorldMap {
            markers: self
                .floor_markers
                .iter()
                .map(|m| overcam::localize::MapMarker {
                    id: m.id,
                    x: m.pose.x,
                    y: m.pose.y,
                    yaw: m.pose.yaw,
                    size: Some(m.side_m),
                })
                .collect(),
        }
    }
}

/// The truth of one robot in one frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotTruth {
    /// Marker id.
    pub id: u32,
    /// World pose on the floor plane (metres, radians).
    pub pose: Pose2,
    /// Height of the marker surface, metres.
    pub z_m: f64,
    /// Whether the marker is fully in view (a detector should find it).
    pub visible: bool,
}

/// One rendered frame with its truth.
#[derive(Debug, Clone)]
pub struct ArenaFrame {
    /// Frame number (from 0).
    pub index: u64,
    /// Time since the start, seconds.
    pub time_s: f64,
    /// The grey image.
    pub image: GrayImage,
    /// Whether the world marker is drawn and fully in view.
    pub world_visible: bool,
    /// The robots, in configuration order.
    pub robots: Vec<RobotTruth>,
}

/// A configured arena ready to render frames.
#[derive(Debug, Clone)]
pub struct Arena {
    config: ArenaConfig,
    renderer: Renderer,
    dictionary: Dictionary,
    /// Floor with every floor marker, and floor without the world marker.
    with_world: RadianceCache,
    without_world: RadianceCache,
    floor_markers: Vec<PlacedMarker>,
}

impl Arena {
    /// Builds the renderer and caches the floor.
    ///
    /// # Errors
    /// An invalid camera, dictionary, marker id or scene parameter; a non-positive fps; no
    /// floor marker.
    pub fn new(config: ArenaConfig) -> Result<Self, SimError> {
        if !(config.fps.is_finite() && config.fps > 0.0) {
            return Err(SimError::BadParameter {
                name: "arena fps",
                value: config.fps,
                requirement: "positive",
            });
        }
        if config.floor_markers.is_empty() {
            return Err(SimError::BadParameter {
                name: "arena floor markers",
                value: 0.0,
                requirement: "at least one (the world marker)",
            });
        }
        let dictionary = Dictionary::load(&config.dictionary)?;
        let renderer = Renderer::new(config.camera, config.size, config.supersampling)?;
        let t_cam_world = config.T_world_cam.inverse();
        let floor_markers = config
            .floor_markers
            .iter()
            .map(|m| {
                PlacedMarker::new(
                    &dictionary,
                    m.id as usize,
                    m.side_m,
                    t_cam_world.compose(&planar_pose(m.pose, 0.0)?),
                )
            })
            .collect::<Result<Vec<_>, SimError>>()?;
        let background = Background {
            texture: config.floor.clone(),
            T_cam_plane: t_cam_world,
            outside: 0.5,
        };
        let base = |markers: Vec<PlacedMarker>| {
            let mut scene = Scene::new(background.clone(), markers);
            scene.lighting = config.lighting;
            scene.blur_sigma_px = config.blur_sigma_px;
            scene.noise_sigma = config.noise_sigma;
            scene
        };
        let with_world = renderer.cache(&base(floor_markers.clone()))?;
        let without_world = renderer.cache(&base(floor_markers[1..].to_vec()))?;
        Ok(Self {
            config,
            renderer,
            dictionary,
            with_world,
            without_world,
            floor_markers,
        })
    }

    /// The default arena ([`ArenaConfig::default_1080p`]).
    ///
    /// # Errors
    /// As [`Arena::new`].
    pub fn default_1080p() -> Result<Self, SimError> {
        Self::new(ArenaConfig::default_1080p()?)
    }

    /// The configuration.
    pub fn config(&self) -> &ArenaConfig {
        &self.config
    }

    /// The camera model frames are rendered with.
    pub fn camera(&self) -> &CameraModel {
        &self.config.camera
    }

    /// Time of frame `index`, seconds.
    pub fn time_s(&self, index: u64) -> f64 {
        index as f64 / self.config.fps
    }

    /// Whether the world marker is covered in frame `index`.
    pub fn world_hidden(&self, index: u64) -> bool {
        self.config
            .world_hidden
            .iter()
            .any(|&(a, b)| index >= a && index < b)
    }

    /// The robots' true world poses at frame `index` (without rendering).
    pub fn truth(&self, index: u64) -> Vec<(u32, Pose2)> {
        let t = self.time_s(index);
        self.config
            .robots
            .iter()
            .map(|r| (r.id, r.path.pose(t)))
            .collect()
    }

    /// Renders frame `index`.
    ///
    /// # Errors
    /// A robot marker id outside the dictionary, or a renderer error.
    pub fn frame(&self, index: u64) -> Result<ArenaFrame, SimError> {
        let hidden = self.world_hidden(index);
        let (cache, mut markers) = if hidden {
            (&self.without_world, self.floor_markers[1..].to_vec())
        } else {
            (&self.with_world, self.floor_markers.clone())
        };
        let n_floor = markers.len();
        let t_cam_world = self.config.T_world_cam.inverse();
        let t = self.time_s(index);
        for robot in &self.config.robots {
            markers.push(PlacedMarker::new(
                &self.dictionary,
                robot.id as usize,
                robot.side_m,
                t_cam_world.compose(&planar_pose(robot.path.pose(t), robot.height_m)?),
            )?);
        }
        let mut scene = Scene::new(self.with_world_background(), markers);
        scene.lighting = self.config.lighting;
        scene.blur_sigma_px = self.config.blur_sigma_px;
        scene.noise_sigma = self.config.noise_sigma;
        scene.seed = self.config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index;
        let rendered = self.renderer.render_over(cache, &scene)?;
        let margin = |m: &MarkerTruth| m.visible_with_margin(self.config.size, 3.0);
        let world_visible = !hidden && rendered.truth.first().is_some_and(margin);
        let robots = self
            .config
            .robots
            .iter()
            .zip(&rendered.truth[n_floor..])
            .map(|(r, truth)| RobotTruth {
                id: r.id,
                pose: r.path.pose(t),
                z_m: r.height_m,
                visible: margin(truth),
            })
            .collect();
        Ok(ArenaFrame {
            index,
            time_s: t,
            image: rendered.image,
            world_visible,
            robots,
        })
    }

    fn with_world_background(&self) -> Background {
        Background {
            texture: self.config.floor.clone(),
            T_cam_plane: self.config.T_world_cam.inverse(),
            outside: 0.5,
        }
    }
}

/// `T_world_marker` of a marker lying flat at height `z_m` with its x axis at `pose.yaw`.
fn planar_pose(pose: Pose2, z_m: f64) -> Result<Se3, SimError> {
    Ok(Se3::new(
        Rotation3::from_axis_angle(&Vector3::z_axis(), pose.yaw),
        Vector3::new(pose.x, pose.y, z_m),
    )?)
}

/// The synthetic arena as a tracker's frame source: [`Arena`]'s robots drive their paths; every frame
/// carries the true poses. Unpaced, every frame is processed (rendering is not real time);
/// paced at `fps`, it behaves as a live camera (the tracker keeps the newest frame).
#[derive(Debug)]
pub struct SyntheticArena {
    arena: Arena,
    next: u64,
    limit: Option<u64>,
    pacer: Pacer,
}

impl SyntheticArena {
    /// Frames of `arena` from frame 0, at most `frames` of them, paced at `fps`.
    pub fn new(arena: Arena, frames: Option<u64>, fps: Option<f64>) -> Self {
        Self {
            arena,
            next: 0,
            limit: frames,
            pacer: Pacer::new(fps),
        }
    }

    /// The arena.
    pub fn arena(&self) -> &Arena {
        &self.arena
    }
}

impl FrameSource for SyntheticArena {
    fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
        if self.limit.is_some_and(|n| self.next >= n) {
            return Ok(None);
        }
        let index = self.next;
        self.next += 1;
        self.pacer.wait(index);
        let frame = self
            .arena
            .frame(index)
            .map_err(|e| SourceError::Other(Box::new(e)))?;
        Ok(Some(Frame {
            index,
            captured_at: Instant::now(),
            t_s: frame.time_s,
            image: frame.image,
            path: None,
            truth: Some(frame.robots.iter().map(|r| (r.id, r.pose)).collect()),
        }))
    }

    fn every_frame(&self) -> bool {
        !self.pacer.is_paced()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn small() -> ArenaConfig {
        let mut c = ArenaConfig::default_1080p().unwrap();
        // A 480x270 version of the same camera keeps the unit tests quick.
        c.camera = CameraModel::new(
            Intrinsics::new(350.0, 350.0, 239.5, 134.5, 0.0).unwrap(),
            c.camera.distortion,
        )
        .unwrap();
        c.size = ImageSize::new(480, 270).unwrap();
        c.supersampling = 1;
        c
    }

    #[test]
    fn cached_frames_equal_full_renders() {
        let arena = Arena::new(small()).unwrap();
        for index in [0, 123, 610] {
            let frame = arena.frame(index).unwrap();
            let mut markers = if arena.world_hidden(index) {
                arena.floor_markers[1..].to_vec()
            } else {
                arena.floor_markers.clone()
            };
            let t_cam_world = arena.config.T_world_cam.inverse();
            for r in &arena.config.robots {
                let pose = planar_pose(r.path.pose(frame.time_s), r.height_m).unwrap();
                markers.push(
                    PlacedMarker::new(
                        &arena.dictionary,
                        r.id as usize,
                        r.side_m,
                        t_cam_world.compose(&pose),
                    )
                    .unwrap(),
                );
            }
            let mut scene = Scene::new(arena.with_world_background(), markers);
            scene.lighting = arena.config.lighting;
            scene.blur_sigma_px = arena.config.blur_sigma_px;
            scene.noise_sigma = arena.config.noise_sigma;
            scene.seed = arena.config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index;
            let full = arena.renderer.render(&scene).unwrap();
            assert_eq!(full.image, frame.image, "frame {index}");
        }
    }

    #[test]
    fn paths_face_along_their_tangent() {
        let paths = [
            RobotPath::FigureEight {
                cx: 0.1,
                cy: -0.2,
                a: 0.3,
                b: 0.2,
                period_s: 10.0,
            },
            RobotPath::Circle {
                cx: 0.0,
                cy: 0.0,
                radius: 0.5,
                period_s: 7.0,
            },
        ];
        for path in paths {
            for i in 0..100 {
                let t = f64::from(i) * 0.173;
                let (p, q) = (path.pose(t), path.pose(t + 1e-6));
                let dir = (q.y - p.y).atan2(q.x - p.x);
                let err = overcam::localize::odometry::wrap_angle(dir - p.yaw);
                assert!(err.abs() < 1e-4, "{path:?} t {t}: {dir} vs {}", p.yaw);
            }
        }
    }

    #[test]
    fn world_marker_is_hidden_in_the_configured_frames_and_seen_otherwise() {
        let arena = Arena::new(small()).unwrap();
        assert!(arena.frame(0).unwrap().world_visible);
        assert!(!arena.frame(600).unwrap().world_visible);
        assert!(arena.frame(0).unwrap().robots[0].visible);
    }

    #[test]
    fn floor_map_lists_every_floor_marker() {
        let c = small().with_floor_map();
        let map = c.world_map();
        assert_eq!(map.markers.len(), 4);
        assert_eq!(map.markers[0].id, ARENA_WORLD_ID);
        assert!(map.validate().is_ok());
    }

    #[test]
    fn bad_fps_and_no_floor_marker_are_errors() {
        let mut c = small();
        c.fps = 0.0;
        assert!(Arena::new(c).is_err());
        let mut c = small();
        c.floor_markers.clear();
        assert!(Arena::new(c).is_err());
    }
}
