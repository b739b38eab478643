//! The experiment's course: a corridor of brick walls, a gateway, a cube to fetch, the robot's
//! body, and the overhead camera that watches them; geometry (clearance, collisions) and
//! rendering.
//!
//! # Geometry
//! Every footprint is a [`Rect`] (an oriented rectangle on the floor). [`rect_distance_m`] is
//! the exact signed distance between two of them: the smallest distance between their
//! boundaries when they are apart (the minimum over the vertex-to-edge distances of both, which
//! is exact for convex polygons), zero when they touch, and minus the penetration depth (the
//! shortest translation that separates them, the smallest overlap over the four edge normals:
//! exact for convex polygons by the separating axis theorem) when they overlap.
//! [`Course::clearance_m`] is the smallest of these between the robot's footprint (body, plus
//! the carried cube) and every obstacle.
//!
//! # Rendering
//! [`CourseRenderer`] caches the static scene twice (floor texture, floor markers, walls and
//! gateway as [`Block`]s; once with the cube on the floor, once without it) and renders each
//! frame over the cache with the robot's body as a [`Block`], its marker lying on the body's
//! top face (marker x axis along the robot's heading, so the localizer's heading is the
//! robot's yaw), and the carried cube as a [`Block`] in front of the body at
//! [`COURSE_LIFT_HEIGHT_M`].

use super::arena::{ArenaConfig, FloorMarker};
use super::{Background, Block, Lighting, PlacedMarker, RadianceCache, Renderer, Scene, SimError};
use super::{MarkerTruth, Texture};
use image::GrayImage;
use nalgebra::{Matrix3, Point2, Rotation3, Vector2, Vector3};
use overcam::aruco::Dictionary;
use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics};
use overcam::localize::{LocalizerConfig, Pose2, RobotSpec};
use overcam::pose::{MarkerLengths, Se3};

/// A rectangle on the floor: centre and heading of its length axis (world frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rect {
    /// Centre and the direction of the length axis (metres, radians).
    pub centre: Pose2,
    /// Extent along the heading, metres.
    pub length_m: f64,
    /// Extent across the heading, metres.
    pub width_m: f64,
}

impl Rect {
    /// Unit vectors of the length and width axes (world frame).
    pub fn axes(&self) -> (Vector2<f64>, Vector2<f64>) {
        let (s, c) = self.centre.yaw.sin_cos();
        (Vector2::new(c, s), Vector2::new(-s, c))
    }

    /// The four corners (metres), counter-clockwise from the rear right one.
    pub fn corners(&self) -> [Point2<f64>; 4] {
        let (u, v) = self.axes();
        let c = Point2::new(self.centre.x, self.centre.y);
        let (hl, hw) = (0.5 * self.length_m, 0.5 * self.width_m);
        [
            c - u * hl - v * hw,
            c + u * hl - v * hw,
            c + u * hl + v * hw,
            c - u * hl + v * hw,
        ]
    }

    /// Half of the rectangle's extent along the unit direction `n`, metres.
    fn half_extent(&self, n: &Vector2<f64>) -> f64 {
        let (u, v) = self.axes();
        0.5 * self.length_m * u.dot(n).abs() + 0.5 * self.width_m * v.dot(n).abs()
    }

    /// Whether every number is finite.
    fn is_finite(&self) -> bool {
        [
            self.centre.x,
            self.centre.y,
            self.centre.yaw,
            self.length_m,
            self.width_m,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// Distance from `p` to the segment `a`-`b`, metres.
fn point_segment_distance(p: Point2<f64>, a: Point2<f64>, b: Point2<f64>) -> f64 {
    let ab = b - a;
    let len2 = ab.norm_squared();
    let t = if len2 > 0.0 {
        ((p - a).dot(&ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (p - (a + ab * t)).norm()
}

/// The signed distance between two rectangles, metres: the gap between them when apart, zero
/// when they touch, minus the penetration depth (the shortest separating translation) when
/// they overlap. Symmetric. A rectangle with a non-finite number gives −∞ (counted as
/// contact), so NaN never comes out.
pub fn rect_distance_m(a: &Rect, b: &Rect) -> f64 {
    if !(a.is_finite() && b.is_finite()) {
        return f64::NEG_INFINITY;
    }
    let (ua, va) = a.axes();
    let (ub, vb) = b.axes();
    let ca = Vector2::new(a.centre.x, a.centre.y);
    let cb = Vector2::new(b.centre.x, b.centre.y);
    // Separating axis test on the four edge normals: the largest gap (positive when apart).
    let gap = [ua, va, ub, vb]
        .iter()
        .map(|n| (cb - ca).dot(n).abs() - a.half_extent(n) - b.half_extent(n))
        .fold(f64::NEG_INFINITY, f64::max);
    if gap < 0.0 {
        // Overlap on every axis: the smallest overlap is the penetration depth.
        return gap;
    }
    let (pa, pb) = (a.corners(), b.corners());
    let mut best = f64::INFINITY;
    for (points, edges) in [(&pa, &pb), (&pb, &pa)] {
        for p in points {
            for i in 0..4 {
                best = best.min(point_segment_distance(*p, edges[i], edges[(i + 1) % 4]));
            }
        }
    }
    best
}

/// What an obstacle is (for the plots and the results).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObstacleKind {
    /// A corridor wall.
    Wall,
    /// A brick of the gateway.
    Gateway,
}

/// A fixed obstacle: a box standing on the floor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obstacle {
    /// What it is.
    pub kind: ObstacleKind,
    /// Its footprint.
    pub footprint: Rect,
    /// Its height, metres.
    pub height_m: f64,
    /// Reflectance of its top, `[0, 1]`.
    pub reflectance: f64,
}

/// The robot's body and marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RobotBody {
    /// Body length (along the heading), metres.
    pub length_m: f64,
    /// Body width, metres.
    pub width_m: f64,
    /// Body height (the marker lies on top), metres.
    pub height_m: f64,
    /// Marker id (in the course's dictionary).
    pub marker_id: u32,
    /// Side of the marker's black square, metres.
    pub marker_side_m: f64,
    /// Distance from the body centre to the centre of a carried cube, along the heading,
    /// metres.
    pub cube_offset_m: f64,
}

/// Where the cube is.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CubeState {
    /// On the floor at the course's cube pose.
    OnFloor,
    /// Lifted and carried in front of the robot.
    Carried,
}

/// Everything the experiment's world is made of.
#[derive(Debug, Clone, PartialEq)]
pub struct Course {
    /// Camera, image size, camera pose, dictionary, floor markers (the world marker first),
    /// floor texture, lighting, blur, noise, supersampling. Its `robots` are unused.
    pub arena: ArenaConfig,
    /// The robot's start pose, world frame.
    pub start: Pose2,
    /// The cube's centre and heading on the floor, world frame.
    pub cube: Pose2,
    /// Side of the cube, metres.
    pub cube_side_m: f64,
    /// Walls and gateway bricks.
    pub obstacles: Vec<Obstacle>,
    /// Waypoints from the start to the pick-up point (the last one, where the robot stops with
    /// the cube at `cube_offset_m` ahead); the way back is the same points reversed, then the
    /// start.
    pub outbound: Vec<Point2<f64>>,
    /// The robot.
    pub robot: RobotBody,
}

/// Height of a carried cube's bottom face above the floor, metres (Cozmo's lift raises the
/// cube a little; its top, at 60 mm, stays level with the body's top so that it never hides
/// the robot's marker from the camera).
pub const COURSE_LIFT_HEIGHT_M: f64 = 0.015;
/// Reflectance of the robot body's top (Cozmo's light grey plastic).
pub const COURSE_BODY_REFLECTANCE: f64 = 0.7;
/// Reflectance of the cube's top (a light cube).
pub const COURSE_CUBE_REFLECTANCE: f64 = 0.85;
/// Brightness of the blocks' side faces relative to their tops (overhead light).
pub const COURSE_SIDE_SHADE: f64 = 0.6;
/// Height of the default course's camera above the floor, metres.
pub const COURSE_CAMERA_HEIGHT_M: f64 = 1.5;
/// Point on the floor the default camera's optical axis goes through (world frame, metres):
/// the middle of the course's bounding box, world marker included.
pub const COURSE_CAMERA_AIM: [f64; 2] = [0.5, 0.15];
/// Margin a marker's corners keep from the image border for the frame to call it visible,
/// pixels (OpenCV's `minDistanceToBorder` is 3).
pub const COURSE_VISIBLE_MARGIN_PX: f64 = 3.0;

/// y of the default course's centreline, metres.
const LINE_Y: f64 = 0.25;
/// Default corridor: entrance and exit x, metres.
const CORRIDOR_X: (f64, f64) = (0.25, 0.65);
/// Inner width of the default corridor (robot 55 mm + 2 x 40 mm), metres.
const CORRIDOR_INNER_M: f64 = 0.135;
/// A wall brick: length, width, height (metres), wooden toy bricks.
const BRICK: (f64, f64, f64) = (0.08, 0.03, 0.035);
/// Centre x of the gateway's pillars, metres.
const GATEWAY_X: f64 = 0.80;
/// Gap between the gateway's pillars (robot 55 mm + 2 x 35 mm), metres.
const GATEWAY_GAP_M: f64 = 0.125;
/// A pillar: two bricks stacked, laid across the path: extent along x, along y, height.
const PILLAR: (f64, f64, f64) = (0.03, 0.08, 0.07);
/// Centre x of the cube, metres.
const CUBE_X: f64 = 1.0;

impl Course {
    /// The default course, in the world frame (origin at the world marker's centre, x right,
    /// y up, z up; metres):
    ///
    /// - **Camera**: 1920x1080, f = 1400/1402 px, principal point (962.3, 537.8), distortion
    ///   k1 = −0.12, k2 = 0.08, p1 = 0.0005, p2 = −0.0003, k3 = −0.01; 1.5 m above the floor,
    ///   turned 20° against the world axes and tilted 8° about its x axis, its optical axis
    ///   through the floor point (0.5, 0.15). 2x2 supersampling, room lighting, blur 0.5 px,
    ///   noise 1.5 grey levels, value-noise floor (mean 0.55).
    /// - **World marker**: DICT_4X4_50 id 0, 50 mm, at the origin (0.27 m from the start,
    ///   never driven over).
    /// - **Robot** (Cozmo-like): body 72 mm long, 55 mm wide (treads included), top at 60 mm;
    ///   marker id 1, 40 mm black square (53.3 mm with its one-cell white quiet zone, which
    ///   fits on the 55 mm wide top), marker x axis forward; a carried cube's centre 65 mm
    ///   ahead of the body centre (36 mm half body + 6.5 mm of lift + 22.5 mm half cube), its
    ///   bottom [`COURSE_LIFT_HEIGHT_M`] up.
    /// - **Start**: (0.10, 0.25), heading 0 (along +x). The centreline is y = 0.25.
    /// - **Corridor**: x from 0.25 to 0.65 (0.40 m), two walls of five wooden bricks each
    ///   (80 mm long, 30 mm thick, 35 mm tall, butted end to end, tops alternating
    ///   reflectance 0.32/0.42), inner width 135 mm: 40 mm on each side of the 55 mm robot
    ///   (inner faces at y = 0.1825 and 0.3175).
    /// - **Gateway**: two pillars at x = 0.80 (each two bricks stacked across the path:
    ///   30 mm along x, 80 mm along y, 70 mm tall, reflectance 0.6) with a 125 mm gap
    ///   (35 mm per side; inner faces at y = 0.1875 and 0.3125).
    /// - **Cube**: 45 mm (Cozmo's), centre (1.00, 0.25), heading 0.
    /// - **Outbound waypoints**: corridor entrance (0.25, 0.25), corridor exit (0.65, 0.25),
    ///   gateway (0.80, 0.25), pick-up (0.935, 0.25) = cube − 65 mm; 0.835 m out. The spin at
    ///   the pick-up point sweeps a circle of 90 mm radius (the carried cube's far corners),
    ///   which clears the pillars by 45 mm.
    ///
    /// A heading error θ turns the whole driven path about the start, moving the robot
    /// sideways by about `d·sin θ` after `d` metres: 2° keeps clear, 2.8° (the threshold,
    /// found by bisection in the tests) touches a gateway pillar, 5° touches for sure, while
    /// the camera's millimetre errors keep most of the 35-40 mm clearance. The ideal path's
    /// smallest clearance is 35 mm, in the gateway.
    ///
    /// # Errors
    /// Never in practice (the constants are valid); the camera constructors are fallible.
    pub fn default_course() -> Result<Self, SimError> {
        let mut arena = ArenaConfig::default_1080p()?;
        arena.robots.clear();
        arena.world_hidden.clear();
        let k = Intrinsics::new(1400.0, 1402.0, 962.3, 537.8, 0.0)?;
        let d = Distortion::from_coeffs(&[-0.12, 0.08, 0.0005, -0.0003, -0.01])?;
        arena.camera = CameraModel::new(k, d)?;
        arena.size = ImageSize::new(1920, 1080)?;
        arena.T_world_cam = aimed_camera(
            20f64.to_radians(),
            8f64.to_radians(),
            Point2::new(COURSE_CAMERA_AIM[0], COURSE_CAMERA_AIM[1]),
            COURSE_CAMERA_HEIGHT_M,
        )?;
        arena.floor_markers = vec![FloorMarker {
            id: 0,
            side_m: 0.05,
            pose: Pose2::default(),
        }];
        arena.floor = Texture::ValueNoise {
            feature_m: 0.3,
            octaves: 4,
            mean: 0.55,
            amplitude: 0.2,
            seed: 11,
        };
        arena.lighting = Lighting::room();
        arena.blur_sigma_px = 0.5;
        arena.noise_sigma = 1.5;
        arena.supersampling = 2;
        arena.seed = 3;

        let robot = RobotBody {
            length_m: 0.072,
            width_m: 0.055,
            height_m: 0.06,
            marker_id: 1,
            marker_side_m: 0.04,
            cube_offset_m: 0.065,
        };
        let mut obstacles = Vec::new();
        let (bl, bw, bh) = BRICK;
        let n_bricks = ((CORRIDOR_X.1 - CORRIDOR_X.0) / bl).round() as usize;
        for side in [-1.0, 1.0] {
            let y = LINE_Y + side * 0.5 * (CORRIDOR_INNER_M + bw);
            for i in 0..n_bricks {
                let x = CORRIDOR_X.0 + (i as f64 + 0.5) * bl;
                obstacles.push(Obstacle {
                    kind: ObstacleKind::Wall,
                    footprint: Rect {
                        centre: Pose2::new(x, y, 0.0),
                        length_m: bl,
                        width_m: bw,
                    },
                    height_m: bh,
                    reflectance: if i % 2 == 0 { 0.32 } else { 0.42 },
                });
            }
        }
        let (px, py, ph) = PILLAR;
        for side in [-1.0, 1.0] {
            obstacles.push(Obstacle {
                kind: ObstacleKind::Gateway,
                footprint: Rect {
                    centre: Pose2::new(GATEWAY_X, LINE_Y + side * 0.5 * (GATEWAY_GAP_M + py), 0.0),
                    length_m: px,
                    width_m: py,
                },
                height_m: ph,
                reflectance: 0.6,
            });
        }
        Ok(Self {
            arena,
            start: Pose2::new(0.10, LINE_Y, 0.0),
            cube: Pose2::new(CUBE_X, LINE_Y, 0.0),
            cube_side_m: 0.045,
            obstacles,
            outbound: vec![
                Point2::new(CORRIDOR_X.0, LINE_Y),
                Point2::new(CORRIDOR_X.1, LINE_Y),
                Point2::new(GATEWAY_X, LINE_Y),
                Point2::new(CUBE_X - robot.cube_offset_m, LINE_Y),
            ],
            robot,
        })
    }

    /// The robot's footprint at `pose` (its body, and the cube when carried).
    pub fn robot_footprint(&self, pose: Pose2, carrying: bool) -> Vec<Rect> {
        let mut out = vec![Rect {
            centre: pose,
            length_m: self.robot.length_m,
            width_m: self.robot.width_m,
        }];
        if carrying {
            out.push(self.carried_cube(pose));
        }
        out
    }

    /// The footprint of the cube carried by a robot at `pose`.
    fn carried_cube(&self, pose: Pose2) -> Rect {
        let d = self.robot.cube_offset_m;
        Rect {
            centre: Pose2::new(
                pose.x + d * pose.yaw.cos(),
                pose.y + d * pose.yaw.sin(),
                pose.yaw,
            ),
            length_m: self.cube_side_m,
            width_m: self.cube_side_m,
        }
    }

    /// Smallest distance between the robot's footprint at `pose` and any obstacle, metres;
    /// zero when they touch, minus the deepest penetration when they overlap
    /// ([`rect_distance_m`]); +∞ without obstacles, −∞ for a non-finite pose.
    pub fn clearance_m(&self, pose: Pose2, carrying: bool) -> f64 {
        let robot = self.robot_footprint(pose, carrying);
        self.obstacles
            .iter()
            .flat_map(|o| robot.iter().map(|r| rect_distance_m(r, &o.footprint)))
            .fold(f64::INFINITY, f64::min)
    }

    /// The localizer's configuration for this course (overcam's defaults otherwise): the
    /// floor markers as the world map (the world marker first), the robot's marker id and
    /// height, marker x axis forward, and every marker's side.
    pub fn localizer_config(&self) -> LocalizerConfig {
        let floor = &self.arena.floor_markers;
        let mut lengths = MarkerLengths::default();
        for m in floor {
            lengths.per_id.insert(m.id, m.side_m);
        }
        lengths
            .per_id
            .insert(self.robot.marker_id, self.robot.marker_side_m);
        let world = floor.first().map_or(0, |m| m.id);
        let mut config = LocalizerConfig::new(
            world,
            vec![RobotSpec::new(self.robot.marker_id, self.robot.height_m)],
            lengths,
        );
        config.map = Some(self.arena.world_map());
        config
    }

    /// Checks the course's dimensions: positive sizes, reflectances in `[0, 1]`, the robot's
    /// marker with its quiet zone fitting on the body's top, waypoints present and finite.
    ///
    /// # Errors
    /// [`SimError::BadParameter`] naming the quantity, [`SimError::MarkerDoesNotFit`].
    pub fn validate(&self) -> Result<(), SimError> {
        use super::error::{positive, reflectance};
        let r = &self.robot;
        positive("robot length_m", r.length_m)?;
        positive("robot width_m", r.width_m)?;
        positive("robot height_m", r.height_m)?;
        positive("robot marker_side_m", r.marker_side_m)?;
        positive("robot cube_offset_m", r.cube_offset_m)?;
        positive("cube_side_m", self.cube_side_m)?;
        for o in &self.obstacles {
            positive("obstacle length_m", o.footprint.length_m)?;
            positive("obstacle width_m", o.footprint.width_m)?;
            positive("obstacle height_m", o.height_m)?;
            reflectance("obstacle reflectance", o.reflectance)?;
            if !o.footprint.is_finite() {
                return Err(SimError::BadParameter {
                    name: "obstacle centre",
                    value: f64::NAN,
                    requirement: "finite",
                });
            }
        }
        if self.outbound.is_empty() {
            return Err(SimError::BadParameter {
                name: "course outbound waypoints",
                value: 0.0,
                requirement: "at least one (the pick-up point)",
            });
        }
        let points = self.outbound.iter().flat_map(|p| [p.x, p.y]);
        let poses = [self.start, self.cube]
            .into_iter()
            .flat_map(|p| [p.x, p.y, p.yaw]);
        if let Some(v) = points.chain(poses).find(|v| !v.is_finite()) {
            return Err(SimError::BadParameter {
                name: "course waypoint or pose",
                value: v,
                requirement: "finite",
            });
        }
        let drawn_m = r.marker_side_m * (MARKER_CELLS + 2.0) / MARKER_CELLS;
        let top_m = r.length_m.min(r.width_m);
        if drawn_m > top_m {
            return Err(SimError::MarkerDoesNotFit { drawn_m, top_m });
        }
        Ok(())
    }
}

/// Cells per side of a 4x4 marker's black square (4 data cells plus two border cells); the
/// quiet zone adds one cell on each side.
const MARKER_CELLS: f64 = 6.0;

/// `T_world_cam` of a camera `height_m` above the floor looking down, its x axis turned by
/// `yaw_rad` against the world's x, tilted by `tilt_rad` about its own x axis, placed so that
/// its optical axis goes through the floor point `aim` (as [`ArenaConfig::default_1080p`]
/// builds its rotation).
fn aimed_camera(
    yaw_rad: f64,
    tilt_rad: f64,
    aim: Point2<f64>,
    height_m: f64,
) -> Result<Se3, SimError> {
    let down = Rotation3::from_matrix_unchecked(Matrix3::new(
        1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0,
    ));
    let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw_rad);
    let tilt = Rotation3::from_axis_angle(&Vector3::x_axis(), tilt_rad);
    let r = yaw * down * tilt;
    let axis = r * Vector3::z();
    // The axis points down (z < 0): walk back up it from the aim point to the height.
    let back = height_m / -axis.z;
    let p = Vector3::new(aim.x, aim.y, 0.0) - axis * back;
    Ok(Se3::new(r, p)?)
}

/// `T_world_x` of a frame at `pose` on the floor, raised by `z_m`, its x axis at `pose.yaw`.
fn planar_pose(pose: Pose2, z_m: f64) -> Result<Se3, SimError> {
    Ok(Se3::new(
        Rotation3::from_axis_angle(&Vector3::z_axis(), pose.yaw),
        Vector3::new(pose.x, pose.y, z_m),
    )?)
}

/// One rendered frame of the course.
#[derive(Debug, Clone)]
pub struct CourseFrame {
    /// The grey image.
    pub image: GrayImage,
    /// Whether the world marker is fully in view.
    pub world_visible: bool,
    /// Whether the robot's marker is fully in view.
    pub robot_visible: bool,
}

/// Renders the course with the robot at any pose (the static parts cached).
#[derive(Debug, Clone)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct CourseRenderer {
    camera: CameraModel,
    course: Course,
    renderer: Renderer,
    dictionary: Dictionary,
    T_cam_world: Se3,
    background: Background,
    floor_markers: Vec<PlacedMarker>,
    /// The walls and the gateway, then the cube on the floor.
    blocks_with_cube: Vec<Block>,
    /// The static scene with the cube on the floor, and without it.
    with_cube: RadianceCache,
    without_cube: RadianceCache,
}

impl CourseRenderer {
    /// Builds the renderer and caches the static scene.
    ///
    /// # Errors
    /// An invalid camera, dictionary, marker id or scene parameter; the course's
    /// [`Course::validate`] errors.
    pub fn new(course: &Course) -> Result<Self, SimError> {
        course.validate()?;
        let config = &course.arena;
        let dictionary = Dictionary::load(&config.dictionary)?;
        dictionary.bits(course.robot.marker_id as usize)?;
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
        if floor_markers.is_empty() {
            return Err(SimError::BadParameter {
                name: "course floor markers",
                value: 0.0,
                requirement: "at least one (the world marker)",
            });
        }
        let background = Background {
            texture: config.floor.clone(),
            T_cam_plane: t_cam_world,
            outside: 0.5,
        };
        let mut blocks = course
            .obstacles
            .iter()
            .map(|o| {
                Ok(Block {
                    T_cam_block: t_cam_world.compose(&planar_pose(o.footprint.centre, 0.0)?),
                    length_m: o.footprint.length_m,
                    width_m: o.footprint.width_m,
                    height_m: o.height_m,
                    reflectance: o.reflectance,
                    side_shade: COURSE_SIDE_SHADE,
                })
            })
            .collect::<Result<Vec<_>, SimError>>()?;
        let without = blocks.clone();
        blocks.push(Block {
            T_cam_block: t_cam_world.compose(&planar_pose(course.cube, 0.0)?),
            length_m: course.cube_side_m,
            width_m: course.cube_side_m,
            height_m: course.cube_side_m,
            reflectance: COURSE_CUBE_REFLECTANCE,
            side_shade: COURSE_SIDE_SHADE,
        });
        let scene = |blocks: &[Block]| {
            let mut scene = Scene::new(background.clone(), floor_markers.clone());
            scene.blocks = blocks.to_vec();
            scene.lighting = config.lighting;
            scene.blur_sigma_px = config.blur_sigma_px;
            scene.noise_sigma = config.noise_sigma;
            scene
        };
        let with_cube = renderer.cache(&scene(&blocks))?;
        let without_cube = renderer.cache(&scene(&without))?;
        Ok(Self {
            camera: config.camera,
            course: course.clone(),
            renderer,
            dictionary,
            T_cam_world: t_cam_world,
            background,
            floor_markers,
            blocks_with_cube: blocks,
            with_cube,
            without_cube,
        })
    }

    /// The camera frames are rendered with.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The course it renders.
    pub fn course(&self) -> &Course {
        &self.course
    }

    /// The scene of frame `index` with the robot at `robot` and the cube in state `cube`
    /// (static markers and blocks first, as the caches hold them), and the cache it extends.
    fn scene(
        &self,
        index: u64,
        robot: Pose2,
        cube: CubeState,
    ) -> Result<(Scene, &RadianceCache), SimError> {
        if !(robot.x.is_finite() && robot.y.is_finite() && robot.yaw.is_finite()) {
            return Err(SimError::BadParameter {
                name: "course robot pose",
                value: robot.x + robot.y + robot.yaw,
                requirement: "finite",
            });
        }
        let c = &self.course;
        let b = &c.robot;
        let n_static = self.course.obstacles.len();
        let (cache, mut blocks) = match cube {
            CubeState::OnFloor => (&self.with_cube, self.blocks_with_cube.clone()),
            CubeState::Carried => (
                &self.without_cube,
                self.blocks_with_cube[..n_static].to_vec(),
            ),
        };
        let to_cam =
            |p: Pose2, z: f64| Ok::<_, SimError>(self.T_cam_world.compose(&planar_pose(p, z)?));
        blocks.push(Block {
            T_cam_block: to_cam(robot, 0.0)?,
            length_m: b.length_m,
            width_m: b.width_m,
            height_m: b.height_m,
            reflectance: COURSE_BODY_REFLECTANCE,
            side_shade: COURSE_SIDE_SHADE,
        });
        if cube == CubeState::Carried {
            blocks.push(Block {
                T_cam_block: to_cam(c.carried_cube(robot).centre, COURSE_LIFT_HEIGHT_M)?,
                length_m: c.cube_side_m,
                width_m: c.cube_side_m,
                height_m: c.cube_side_m,
                reflectance: COURSE_CUBE_REFLECTANCE,
                side_shade: COURSE_SIDE_SHADE,
            });
        }
        let mut markers = self.floor_markers.clone();
        markers.push(PlacedMarker::new(
            &self.dictionary,
            b.marker_id as usize,
            b.marker_side_m,
            to_cam(robot, b.height_m)?,
        )?);
        let config = &c.arena;
        let mut scene = Scene::new(self.background.clone(), markers);
        scene.blocks = blocks;
        scene.lighting = config.lighting;
        scene.blur_sigma_px = config.blur_sigma_px;
        scene.noise_sigma = config.noise_sigma;
        scene.seed = config.seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ index;
        Ok((scene, cache))
    }

    /// The exact projected corners of the robot's marker at `robot` (pixels, OpenCV's order:
    /// the marker's top-left, top-right, bottom-right, bottom-left, its x axis along the
    /// robot's heading), without rendering.
    ///
    /// # Errors
    /// A non-finite pose, or a projection error.
    pub fn robot_truth(&self, robot: Pose2) -> Result<MarkerTruth, SimError> {
        let (mut scene, _) = self.scene(0, robot, CubeState::OnFloor)?;
        scene.markers.drain(..self.floor_markers.len());
        self.renderer
            .truth(&scene)?
            .pop()
            .ok_or(SimError::BadParameter {
                name: "robot marker",
                value: 0.0,
                requirement: "present in the scene",
            })
    }

    /// Renders frame `index` (the noise seed) with the robot at `robot` (world frame) and the
    /// cube in state `cube`.
    ///
    /// # Errors
    /// A non-finite pose, or a renderer error.
    pub fn frame(
        &self,
        index: u64,
        robot: Pose2,
        cube: CubeState,
    ) -> Result<CourseFrame, SimError> {
        let (scene, cache) = self.scene(index, robot, cube)?;
        let rendered = self.renderer.render_over(cache, &scene)?;
        let size = self.course.arena.size;
        let margin = |m: &MarkerTruth| m.visible_with_margin(size, COURSE_VISIBLE_MARGIN_PX);
        let n_floor = self.floor_markers.len();
        Ok(CourseFrame {
            image: rendered.image,
            world_visible: rendered.truth.first().is_some_and(margin),
            robot_visible: rendered.truth.get(n_floor).is_some_and(margin),
        })
    }
}

#[cfg(test)]
mod tests {
    //! Tolerances: `EXACT` = 1e-12 m (closed-form distances, rounding only); the brute-force
    //! distance from boundary samples is within one sample spacing of the exact one (the
    //! distance is 1-Lipschitz along a boundary); `CORNER_PX` = 1 px (detected sub-pixel
    //! corners against the rendered truth; measured 0.50 px worst for the robot, 0.35 px for
    //! the world marker: `cornerSubPix` sits a little inside a blurred marker);
    //! `RAW_CORNER_PX` = 2 px (no corner refinement, OpenCV's default; measured 1.04 px);
    //! `POSE_MM` = 3 mm and `YAW_DEG` = 0.5° (the localizer from one frame against the
    //! rendered pose, the issue 6 targets; measured 1.7 mm and 0.17° worst over 7 poses);
    //! `GREY_LEVELS` = 8 (a block's top centre against its lit reflectance; measured 3.2).
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_4, PI};

    const EXACT: f64 = 1e-12;

    fn rect(x: f64, y: f64, yaw: f64, length_m: f64, width_m: f64) -> Rect {
        Rect {
            centre: Pose2::new(x, y, yaw),
            length_m,
            width_m,
        }
    }

    /// Distance from `p` to the filled rectangle `r` (0 inside), in the rectangle's frame:
    /// independent of [`rect_distance_m`].
    fn point_rect_distance(p: Point2<f64>, r: &Rect) -> f64 {
        let (u, v) = r.axes();
        let d = p - Point2::new(r.centre.x, r.centre.y);
        let dx = (d.dot(&u).abs() - 0.5 * r.length_m).max(0.0);
        let dy = (d.dot(&v).abs() - 0.5 * r.width_m).max(0.0);
        dx.hypot(dy)
    }

    /// Whether `p` is strictly inside `r` (by `eps` metres).
    fn strictly_inside(p: Point2<f64>, r: &Rect, eps: f64) -> bool {
        let (u, v) = r.axes();
        let d = p - Point2::new(r.centre.x, r.centre.y);
        d.dot(&u).abs() < 0.5 * r.length_m - eps && d.dot(&v).abs() < 0.5 * r.width_m - eps
    }

    /// `n` points per edge of `r`'s boundary and their spacing (metres).
    fn boundary(r: &Rect, n: usize) -> (Vec<Point2<f64>>, f64) {
        let c = r.corners();
        let mut out = Vec::with_capacity(4 * n);
        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            out.extend((0..n).map(|k| a + (b - a) * (k as f64 / n as f64)));
        }
        (out, r.length_m.max(r.width_m) / n as f64)
    }

    #[test]
    fn axis_aligned_rectangles_are_their_gap_apart() {
        let a = rect(0.0, 0.0, 0.0, 1.0, 1.0);
        let cases = [
            (rect(3.0, 0.0, 0.0, 1.0, 1.0), 2.0),
            (rect(3.0, 3.0, 0.0, 1.0, 1.0), 2f64.hypot(2.0)),
            (rect(0.0, 2.0, 0.0, 2.0, 0.5), 2.0 - 0.5 - 0.25),
            (rect(-0.2, -4.0, 0.0, 0.3, 5.0), 4.0 - 0.5 - 2.5),
        ];
        for (b, want) in cases {
            let d = rect_distance_m(&a, &b);
            assert!((d - want).abs() < EXACT, "{b:?}: {d} vs {want}");
        }
    }

    #[test]
    fn a_rotated_square_reaches_a_wall_with_its_corner() {
        let diamond = rect(0.0, 0.0, FRAC_PI_4, 1.0, 1.0);
        let wall = rect(2.5, 0.0, 0.0, 1.0, 10.0);
        let want = 2.0 - 0.5 * 2f64.sqrt();
        let d = rect_distance_m(&diamond, &wall);
        assert!((d - want).abs() < EXACT, "{d} vs {want}");
        // A wall turned by 90° is the same rectangle.
        let turned = rect(2.5, 0.0, PI / 2.0, 10.0, 1.0);
        assert!((rect_distance_m(&diamond, &turned) - want).abs() < EXACT);
    }

    #[test]
    fn touching_is_zero_and_overlap_is_minus_the_penetration() {
        let a = rect(0.0, 0.0, 0.0, 1.0, 1.0);
        for b in [
            rect(1.0, 0.0, 0.0, 1.0, 1.0),
            rect(1.0, 1.0, 0.0, 1.0, 1.0),
            rect(0.3, -1.0, 0.0, 2.0, 1.0),
        ] {
            let d = rect_distance_m(&a, &b);
            assert!(d.abs() < EXACT, "touching {b:?}: {d}");
        }
        // Overlaps of 0.4 along x and 0.9 along y: pushing apart along x is shorter.
        let d = rect_distance_m(&a, &rect(0.6, 0.1, 0.0, 1.0, 1.0));
        assert!((d + 0.4).abs() < EXACT, "{d}");
        // A rectangle inside another: the shortest way out.
        let d = rect_distance_m(
            &rect(0.0, 0.0, 0.0, 4.0, 2.0),
            &rect(0.5, 0.2, 0.0, 1.0, 1.0),
        );
        assert!((d + (1.0 - 0.2 + 0.5)).abs() < EXACT, "{d}");
    }

    #[test]
    fn non_finite_rectangles_count_as_contact() {
        let a = rect(0.0, 0.0, 0.0, 1.0, 1.0);
        let b = rect(f64::NAN, 0.0, 0.0, 1.0, 1.0);
        assert_eq!(rect_distance_m(&a, &b), f64::NEG_INFINITY);
        let course = Course::default_course().unwrap();
        assert_eq!(
            course.clearance_m(Pose2::new(f64::NAN, 0.0, 0.0), false),
            f64::NEG_INFINITY
        );
    }

    fn any_rect() -> impl Strategy<Value = Rect> {
        (
            -1.0..1.0f64,
            -1.0..1.0f64,
            -PI..PI,
            0.01..0.8f64,
            0.01..0.8f64,
        )
            .prop_map(|(x, y, yaw, l, w)| rect(x, y, yaw, l, w))
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn distance_is_symmetric_and_rigid(a in any_rect(), b in any_rect(), t in -PI..PI,
                                           dx in -2.0..2.0f64, dy in -2.0..2.0f64) {
            let d = rect_distance_m(&a, &b);
            prop_assert!((d - rect_distance_m(&b, &a)).abs() < EXACT);
            let (s, c) = t.sin_cos();
            let moved = |r: &Rect| {
                let (x, y) = (r.centre.x, r.centre.y);
                rect(c * x - s * y + dx, s * x + c * y + dy, r.centre.yaw + t,
                     r.length_m, r.width_m)
            };
            prop_assert!((d - rect_distance_m(&moved(&a), &moved(&b))).abs() < 1e-9);
        }

        #[test]
        fn distance_agrees_with_boundary_samples(a in any_rect(), b in any_rect()) {
            let d = rect_distance_m(&a, &b);
            let n = 2000;
            let (pa, sa) = boundary(&a, n);
            let (pb, sb) = boundary(&b, n);
            if d > 0.0 {
                // Apart: no corner of one strictly inside the other, and the closest
                // boundary samples are d away (within a sample spacing).
                for p in a.corners() {
                    prop_assert!(!strictly_inside(p, &b, 0.0));
                }
                for p in b.corners() {
                    prop_assert!(!strictly_inside(p, &a, 0.0));
                }
                let brute = pa.iter().map(|p| point_rect_distance(*p, &b))
                    .chain(pb.iter().map(|p| point_rect_distance(*p, &a)))
                    .fold(f64::INFINITY, f64::min);
                prop_assert!(brute >= d - 1e-12, "brute {brute} < exact {d}");
                prop_assert!(brute - d <= sa.max(sb), "brute {brute} vs exact {d}");
            } else if d < -sa.max(sb) {
                // Overlapping deeper than a spacing: some boundary sample of one lies inside
                // the other.
                let eps = 1e-12;
                let inside = pa.iter().any(|p| strictly_inside(*p, &b, eps))
                    || pb.iter().any(|p| strictly_inside(*p, &a, eps));
                prop_assert!(inside, "d = {d} but no sample inside");
            }
        }

        #[test]
        fn aligned_overlap_is_the_smaller_axis_overlap(a in any_rect(), dx in -0.5..0.5f64,
                                                       dy in -0.5..0.5f64, l in 0.01..0.8f64,
                                                       w in 0.01..0.8f64) {
            // b shares a's heading, offset by (dx, dy) in a's frame.
            let (u, v) = a.axes();
            let c = Point2::new(a.centre.x, a.centre.y) + u * dx + v * dy;
            let b = rect(c.x, c.y, a.centre.yaw, l, w);
            let ox = 0.5 * (a.length_m + l) - dx.abs();
            let oy = 0.5 * (a.width_m + w) - dy.abs();
            let want = if ox > 0.0 && oy > 0.0 {
                -ox.min(oy)
            } else {
                ox.min(0.0).hypot(oy.min(0.0))
            };
            let d = rect_distance_m(&a, &b);
            prop_assert!((d - want).abs() < 1e-9, "{d} vs {want}");
        }
    }

    /// The intended path: the start, the outbound points (not carrying), the spin of 2.5
    /// turns at the pick-up point plus the half turn to face back (carrying), the outbound
    /// points reversed and the start (carrying), sampled every `step_m` metres and every
    /// degree, each pose rotated about the start by `error_rad` (a heading error of the
    /// odometry turns its whole believed path about the start).
    fn path(course: &Course, step_m: f64, error_rad: f64) -> Vec<(Pose2, bool)> {
        let s = Point2::new(course.start.x, course.start.y);
        let turn = |p: Point2<f64>, yaw: f64| {
            let (sn, cs) = error_rad.sin_cos();
            let d = p - s;
            Pose2::new(
                s.x + cs * d.x - sn * d.y,
                s.y + sn * d.x + cs * d.y,
                yaw + error_rad,
            )
        };
        let mut out = Vec::new();
        let legs = |points: &[Point2<f64>], carrying: bool, out: &mut Vec<(Pose2, bool)>| {
            for w in points.windows(2) {
                let d = w[1] - w[0];
                let n = (d.norm() / step_m).ceil().max(1.0) as usize;
                let yaw = d.y.atan2(d.x);
                for k in 0..=n {
                    out.push((turn(w[0] + d * (k as f64 / n as f64), yaw), carrying));
                }
            }
        };
        let mut forward = vec![s];
        forward.extend(&course.outbound);
        legs(&forward, false, &mut out);
        let pick = *forward.last().unwrap();
        for deg in 0..=(360 * 5 / 2 + 180) {
            out.push((turn(pick, f64::from(deg).to_radians()), true));
        }
        let back: Vec<Point2<f64>> = forward.iter().rev().copied().collect();
        legs(&back, true, &mut out);
        out
    }

    fn min_clearance(course: &Course, path: &[(Pose2, bool)]) -> f64 {
        path.iter()
            .map(|&(p, c)| course.clearance_m(p, c))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn default_course_is_valid_and_cozmo_sized() {
        let c = Course::default_course().unwrap();
        c.validate().unwrap();
        assert_eq!(c.obstacles.len(), 12);
        let out: f64 = std::iter::once(Point2::new(c.start.x, c.start.y))
            .chain(c.outbound.iter().copied())
            .collect::<Vec<_>>()
            .windows(2)
            .map(|w| (w[1] - w[0]).norm())
            .sum();
        assert!((0.8..=1.0).contains(&out), "outbound path {out} m");
        let pick = c.outbound.last().unwrap();
        let to_cube = Point2::new(c.cube.x, c.cube.y) - pick;
        assert!((to_cube.norm() - c.robot.cube_offset_m).abs() < EXACT);
        // The world marker (50 mm, plus its quiet zone) is never driven over.
        let world = rect(0.0, 0.0, 0.0, 0.05 * 8.0 / 6.0, 0.05 * 8.0 / 6.0);
        for (p, carrying) in path(&c, 0.001, 0.0) {
            for r in c.robot_footprint(p, carrying) {
                assert!(rect_distance_m(&r, &world) > 0.1);
            }
        }
        let mut bad = c.clone();
        bad.robot.marker_side_m = 0.045;
        assert!(matches!(
            bad.validate(),
            Err(SimError::MarkerDoesNotFit { .. })
        ));
        bad = c.clone();
        bad.outbound.clear();
        assert!(bad.validate().is_err());
    }

    #[test]
    fn the_ideal_path_never_touches_and_keeps_the_gateway_margin() {
        let c = Course::default_course().unwrap();
        let min = min_clearance(&c, &path(&c, 0.001, 0.0));
        // Independent: the tightest place is the gateway, half the gap minus half the body.
        let want = 0.5 * GATEWAY_GAP_M - 0.5 * c.robot.width_m;
        assert!((min - want).abs() < 1e-9, "min clearance {min} vs {want}");
    }

    #[test]
    fn a_five_degree_heading_error_touches_and_two_degrees_do_not() {
        let c = Course::default_course().unwrap();
        for sign in [-1.0, 1.0] {
            let five = min_clearance(&c, &path(&c, 0.002, sign * 5f64.to_radians()));
            assert!(five <= 0.0, "5° error keeps {five} m");
            let two = min_clearance(&c, &path(&c, 0.002, sign * 2f64.to_radians()));
            assert!(two > 0.0, "2° error touches ({two} m)");
        }
        // The threshold, for the report.
        let (mut lo, mut hi) = (2f64, 5f64);
        for _ in 0..20 {
            let mid = 0.5 * (lo + hi);
            if min_clearance(&c, &path(&c, 0.002, mid.to_radians())) > 0.0 {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        println!("a heading error of {lo:.2}° touches");
    }

    #[test]
    fn the_course_fits_the_camera_view_with_margin() {
        let c = Course::default_course().unwrap();
        let (rvec, tvec) = c.arena.T_world_cam.inverse().to_rvec_tvec();
        let mut points: Vec<Vector3<f64>> = Vec::new();
        for o in &c.obstacles {
            for p in o.footprint.corners() {
                points.push(Vector3::new(p.x, p.y, 0.0));
                points.push(Vector3::new(p.x, p.y, o.height_m));
            }
        }
        let cube = rect(c.cube.x, c.cube.y, c.cube.yaw, c.cube_side_m, c.cube_side_m);
        for p in cube.corners() {
            points.push(Vector3::new(p.x, p.y, c.cube_side_m));
        }
        let h = 0.05 * 4.0 / 6.0;
        for (x, y) in [(-h, -h), (h, -h), (h, h), (-h, h)] {
            points.push(Vector3::new(x, y, 0.0));
        }
        for (p, carrying) in path(&c, 0.01, 0.0) {
            for r in c.robot_footprint(p, carrying) {
                for q in r.corners() {
                    points.push(Vector3::new(q.x, q.y, c.robot.height_m));
                }
            }
        }
        let px = overcam::camera::project_points(&c.arena.camera, &rvec, &tvec, &points).unwrap();
        let (w, hgt) = (
            f64::from(c.arena.size.width),
            f64::from(c.arena.size.height),
        );
        let margin = px
            .iter()
            .map(|p| p.x.min(p.y).min(w - 1.0 - p.x).min(hgt - 1.0 - p.y))
            .fold(f64::INFINITY, f64::min);
        println!("smallest distance of the course to the image border: {margin:.0} px");
        assert!(margin > 100.0, "course reaches {margin} px from the border");
    }

    /// Whether the segment `p0`-`p1` passes through the inside of the box standing on
    /// `footprint` between heights `z0` and `z1` (slab test in the box's frame).
    fn segment_hits_box(
        p0: Vector3<f64>,
        p1: Vector3<f64>,
        footprint: &Rect,
        z0: f64,
        z1: f64,
    ) -> bool {
        let (u, v) = footprint.axes();
        let c = Vector2::new(footprint.centre.x, footprint.centre.y);
        let local = |p: Vector3<f64>| {
            let d = p.xy() - c;
            [d.dot(&u), d.dot(&v), p.z]
        };
        let (a, b) = (local(p0), local(p1));
        let lo = [-0.5 * footprint.length_m, -0.5 * footprint.width_m, z0];
        let hi = [0.5 * footprint.length_m, 0.5 * footprint.width_m, z1];
        let (mut t0, mut t1) = (0f64, 1f64);
        for k in 0..3 {
            let d = b[k] - a[k];
            if d.abs() < 1e-15 {
                if a[k] <= lo[k] || a[k] >= hi[k] {
                    return false;
                }
                continue;
            }
            let (ta, tb) = ((lo[k] - a[k]) / d, (hi[k] - a[k]) / d);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        t1 - t0 > 1e-9
    }

    #[test]
    fn nothing_stands_between_the_camera_and_the_robot_marker_along_the_path() {
        let c = Course::default_course().unwrap();
        let eye = *c.arena.T_world_cam.translation();
        // The marker's drawn area (black square and quiet zone): corners and edge midpoints.
        let h = 0.5 * c.robot.marker_side_m * (MARKER_CELLS + 2.0) / MARKER_CELLS;
        let outline = [-h, 0.0, h];
        let mut worst = 0usize;
        for (pose, carrying) in path(&c, 0.005, 0.0) {
            let (u, v) = Rect {
                centre: pose,
                length_m: 0.0,
                width_m: 0.0,
            }
            .axes();
            let mut boxes: Vec<(Rect, f64, f64)> = c
                .obstacles
                .iter()
                .map(|o| (o.footprint, 0.0, o.height_m))
                .collect();
            if carrying {
                let z = COURSE_LIFT_HEIGHT_M;
                boxes.push((c.carried_cube(pose), z, z + c.cube_side_m));
            } else {
                let cube = rect(c.cube.x, c.cube.y, c.cube.yaw, c.cube_side_m, c.cube_side_m);
                boxes.push((cube, 0.0, c.cube_side_m));
            }
            for dx in outline {
                for dy in outline {
                    let p = Point2::new(pose.x, pose.y) + u * dx + v * dy;
                    let q = Vector3::new(p.x, p.y, c.robot.height_m);
                    let hits = boxes
                        .iter()
                        .filter(|(r, z0, z1)| segment_hits_box(q, eye, r, *z0, *z1))
                        .count();
                    worst = worst.max(hits);
                    assert_eq!(hits, 0, "marker point {q:?} hidden at {pose:?}");
                }
            }
        }
        assert_eq!(worst, 0);
        // The slab test itself: a segment through a unit box and one beside it.
        let unit = rect(0.0, 0.0, 0.3, 1.0, 1.0);
        let (a, b) = (Vector3::new(-2.0, 0.0, 0.5), Vector3::new(2.0, 0.0, 0.5));
        assert!(segment_hits_box(a, b, &unit, 0.0, 1.0));
        assert!(!segment_hits_box(a, b, &unit, 0.6, 1.0));
        let side = Vector3::new(0.0, 2.0, 0.0);
        assert!(!segment_hits_box(a + side, b + side, &unit, 0.0, 1.0));
    }

    // ----- rendering -----

    use overcam::aruco::{CornerRefine, Detector, DetectorParameters};
    use overcam::localize::Localizer;
    use std::sync::OnceLock;
    use std::time::Instant;

    const CORNER_PX: f64 = 1.0;
    /// Corners of the detector without refinement (OpenCV's default `CORNER_REFINE_NONE`):
    /// the contour's polygon, not sub-pixel.
    const RAW_CORNER_PX: f64 = 2.0;
    const POSE_MM: f64 = 3.0;
    const YAW_DEG: f64 = 0.5;
    /// A block's top centre against its lit reflectance, grey levels: noise σ = 1.5 and
    /// rounding (the top is wide enough for blur not to reach its centre).
    const GREY_LEVELS: f64 = 8.0;

    fn shared() -> &'static CourseRenderer {
        static R: OnceLock<CourseRenderer> = OnceLock::new();
        R.get_or_init(|| {
            let t = Instant::now();
            let r = CourseRenderer::new(&Course::default_course().unwrap()).unwrap();
            println!(
                "course renderer built in {:.2} s",
                t.elapsed().as_secs_f64()
            );
            r
        })
    }

    fn detector(refine: CornerRefine) -> Detector {
        let params = DetectorParameters {
            corner_refinement_method: refine,
            ..DetectorParameters::default()
        };
        Detector::new(Dictionary::load("4x4_50").unwrap(), params).unwrap()
    }

    /// Poses along the course: in the corridor, in the gateway, at the cube (on the floor and
    /// carried), mid-spin and heading back through the corridor.
    fn poses() -> Vec<(Pose2, CubeState)> {
        vec![
            (Pose2::new(0.45, 0.25, 0.03), CubeState::OnFloor),
            (Pose2::new(0.80, 0.26, -0.05), CubeState::OnFloor),
            (Pose2::new(0.935, 0.25, 0.0), CubeState::OnFloor),
            (Pose2::new(0.935, 0.25, 0.0), CubeState::Carried),
            (Pose2::new(0.935, 0.25, 2.2), CubeState::Carried),
            (Pose2::new(0.80, 0.25, PI), CubeState::Carried),
            (Pose2::new(0.30, 0.245, PI - 0.02), CubeState::Carried),
        ]
    }

    /// Largest distance between detected and true corners, pixels.
    fn corner_error(found: &[Point2<f64>; 4], truth: &[Point2<f64>; 4]) -> f64 {
        found
            .iter()
            .zip(truth)
            .map(|(a, b)| (a - b).norm())
            .fold(0.0, f64::max)
    }

    #[test]
    fn markers_are_detected_and_localized_along_the_course() {
        let r = shared();
        let course = r.course();
        let world_truth = r
            .renderer
            .truth(&Scene::new(r.background.clone(), r.floor_markers.clone()))
            .unwrap()[0];
        let world_corners = world_truth.corners.unwrap();
        let mut subpix = detector(CornerRefine::Subpix);
        let mut raw = detector(CornerRefine::None);
        let (mut worst_sub, mut worst_raw, mut worst_world) = (0f64, 0f64, 0f64);
        let (mut worst_mm, mut worst_deg) = (0f64, 0f64);
        let mut times = Vec::new();
        for (i, (pose, cube)) in poses().into_iter().enumerate() {
            let t = Instant::now();
            let frame = r.frame(i as u64, pose, cube).unwrap();
            times.push(t.elapsed().as_secs_f64());
            assert!(frame.world_visible && frame.robot_visible, "{pose:?}");
            let truth = r.robot_truth(pose).unwrap().corners.unwrap();
            for (det, worst, tol) in [
                (&mut subpix, &mut worst_sub, CORNER_PX),
                (&mut raw, &mut worst_raw, RAW_CORNER_PX),
            ] {
                let d = det.detect(&frame.image).unwrap();
                let robot = d.markers.iter().find(|m| m.id == course.robot.marker_id);
                let robot = robot.unwrap_or_else(|| panic!("robot not found at {pose:?}"));
                let e = corner_error(&robot.corners, &truth);
                assert!(
                    e < tol,
                    "{pose:?}: corners {:?} vs {truth:?}",
                    robot.corners
                );
                *worst = worst.max(e);
                let world = d.markers.iter().find(|m| m.id == 0).expect("world marker");
                let e = corner_error(&world.corners, &world_corners);
                assert!(e < tol, "world {:?} vs {world_corners:?}", world.corners);
                if tol == CORNER_PX {
                    worst_world = worst_world.max(e);
                }
            }
            // A fresh localizer per frame: the world comes from this frame alone.
            let mut loc = Localizer::new(
                *r.camera(),
                detector(CornerRefine::Subpix),
                course.localizer_config(),
            )
            .unwrap();
            let est = loc.process(&frame.image).unwrap();
            let got = est
                .robots
                .first()
                .unwrap_or_else(|| panic!("no robot at {pose:?}"));
            let mm = (got.pose.x - pose.x).hypot(got.pose.y - pose.y) * 1e3;
            let deg = overcam::localize::odometry::wrap_angle(got.pose.yaw - pose.yaw)
                .abs()
                .to_degrees();
            assert!(
                mm < POSE_MM && deg < YAW_DEG,
                "{pose:?}: got {:?}",
                got.pose
            );
            worst_mm = worst_mm.max(mm);
            worst_deg = worst_deg.max(deg);
        }
        println!(
            "corners: robot subpix {worst_sub:.3} px, raw {worst_raw:.3} px, world subpix \
             {worst_world:.3} px; localizer {worst_mm:.2} mm, {worst_deg:.3}°; frame render \
             times {times:.2?} s"
        );
    }

    /// The grey level of reflectance `rho` at pixel `p` under `lighting` (the model of
    /// [`Lighting`], without blur and noise).
    fn lit(lighting: &Lighting, size: ImageSize, p: Vector2<f64>, rho: f64) -> f64 {
        let (w, h) = (f64::from(size.width), f64::from(size.height));
        let centre = Vector2::new(0.5 * (w - 1.0), 0.5 * (h - 1.0));
        let d = (p - centre) / (0.5 * w.hypot(h));
        let gain = (1.0 + lighting.gradient.dot(&d)).max(0.0)
            * (1.0 - lighting.vignetting * d.norm_squared()).max(0.0);
        gain * (lighting.black_level + (lighting.white_level - lighting.black_level) * rho)
    }

    #[test]
    fn blocks_are_drawn_where_the_course_puts_them() {
        let r = shared();
        let c = r.course();
        let pose = Pose2::new(0.6, 0.25, 0.1);
        let frame = r.frame(99, pose, CubeState::Carried).unwrap();
        let floor = r.frame(99, pose, CubeState::OnFloor).unwrap();
        let (rvec, tvec) = c.arena.T_world_cam.inverse().to_rvec_tvec();
        let grey = |img: &GrayImage, p: &Vector2<f64>| {
            f64::from(img.get_pixel(p.x.round() as u32, p.y.round() as u32)[0])
        };
        // Tops: every obstacle, the carried cube in front of the robot (its top at the lift
        // height plus its side), the floor cube in the other frame, and the body beside its
        // marker.
        let carried = c.carried_cube(pose);
        let (u, _) = Rect {
            centre: pose,
            length_m: 0.0,
            width_m: 0.0,
        }
        .axes();
        let mut tops: Vec<(Vector3<f64>, f64, &GrayImage)> = c
            .obstacles
            .iter()
            .map(|o| {
                let p = o.footprint.centre;
                (
                    Vector3::new(p.x, p.y, o.height_m),
                    o.reflectance,
                    &frame.image,
                )
            })
            .collect();
        tops.push((
            Vector3::new(
                carried.centre.x,
                carried.centre.y,
                COURSE_LIFT_HEIGHT_M + c.cube_side_m,
            ),
            COURSE_CUBE_REFLECTANCE,
            &frame.image,
        ));
        tops.push((
            Vector3::new(c.cube.x, c.cube.y, c.cube_side_m),
            COURSE_CUBE_REFLECTANCE,
            &floor.image,
        ));
        // The body's top between the marker's quiet zone and its front edge (8 mm strip).
        let front = Point2::new(pose.x, pose.y) + u * (0.5 * c.robot.length_m - 0.004);
        tops.push((
            Vector3::new(front.x, front.y, c.robot.height_m),
            COURSE_BODY_REFLECTANCE,
            &frame.image,
        ));
        let points: Vec<Vector3<f64>> = tops.iter().map(|t| t.0).collect();
        let px = overcam::camera::project_points(&c.arena.camera, &rvec, &tvec, &points).unwrap();
        let mut worst = 0f64;
        for ((point, rho, img), p) in tops.iter().zip(&px) {
            let want = lit(&c.arena.lighting, c.arena.size, *p, *rho);
            let got = grey(img, p);
            assert!(
                (got - want).abs() < GREY_LEVELS,
                "top at {point:?} (pixel {p:?}): grey {got}, lit reflectance {want:.1}"
            );
            worst = worst.max((got - want).abs());
        }
        // The floor cube is gone once carried.
        let cube_px = px[px.len() - 2];
        let (gone, there) = (grey(&frame.image, &cube_px), grey(&floor.image, &cube_px));
        assert!(
            (gone - there).abs() > GREY_LEVELS,
            "cube top {there}, without it {gone}"
        );
        println!("block tops against their lit reflectance: worst {worst:.1} grey levels");
    }

    #[test]
    fn a_robot_out_of_view_is_not_visible_and_bad_poses_are_errors() {
        let r = shared();
        let frame = r
            .frame(5, Pose2::new(3.0, 0.25, 0.0), CubeState::Carried)
            .unwrap();
        assert!(frame.world_visible && !frame.robot_visible);
        assert!(r
            .frame(5, Pose2::new(f64::NAN, 0.0, 0.0), CubeState::OnFloor)
            .is_err());
        assert!(r.robot_truth(Pose2::new(0.0, f64::INFINITY, 0.0)).is_err());
    }
}
