//! Calibration chessboards seen through simulated wide and fisheye lenses, with ground truth:
//! the lenses of issue 17's experiments ([`FisheyeLens`]), board poses spread over the whole
//! field ([`spread_board_views`]: centre, middle, rim, past 90° from the axis where the lens
//! sees that far, tilted up to a bound) and the scene that renders one ([`chessboard_scene`]).
//!
//! ```
//! use overcam_sim::{
//!     chessboard_scene, spread_board_views, BoardPoseOptions, Chessboard, FisheyeLens, SimRng,
//! };
//!
//! let lens = FisheyeLens::T265;
//! let renderer = lens.renderer(1)?;
//! let board = Chessboard::new(9, 6, 0.04)?;
//! let options = BoardPoseOptions::default();
//! let views = spread_board_views(&renderer, &board, 2, &options, &mut SimRng::new(3))?;
//! let rendered = renderer.render(&chessboard_scene(&board, &views[0]))?;
//! assert_eq!(views[0].corners.len(), 54);
//! assert_eq!(rendered.image.dimensions(), (848, 800));
//! # Ok::<(), overcam_sim::SimError>(())
//! ```

use super::error::{positive, SimError};
use super::render::{Background, Renderer, Scene};
use super::rng::SimRng;
use super::texture::Texture;
use super::view::{TiltReference, View};
use nalgebra::{Point2, Rotation3, Vector2, Vector3};
use overcam::calib::board_object_points;
use overcam::camera::{project_points, CameraModel, Distortion, ImageSize, Intrinsics};
use overcam::pose::Se3;

/// Random poses tried per requested view before [`spread_board_views`] gives up.
const MAX_POSE_TRIES: usize = 20_000;

/// The simulated fisheye lenses (OpenCV `cv::fisheye` coefficients, `Distortion::fisheye`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FisheyeLens {
    /// A GoPro-class wide fisheye on a 1280×960 sensor: f = 330 px,
    /// k = [0.02, −0.01, 0.004, −0.001]; 164° across the image's height, a 190° image circle
    /// cut by the top and bottom edges (the image corners and the sides beyond ±95° are
    /// black).
    Wide,
    /// An Intel RealSense T265-like lens on 848×800: fx = 286.2, fy = 286.9,
    /// k = [−0.0045, 0.038, −0.036, 0.0061]; 173° across the height, a 190° image circle
    /// (black image corners).
    T265,
}

impl FisheyeLens {
    /// The lens's camera model.
    ///
    /// # Errors
    /// None in practice (the constants validate); the model's validation errors.
    pub fn camera(self) -> Result<CameraModel, SimError> {
        let (k, d) = match self {
            FisheyeLens::Wide => (
                Intrinsics::new(330.0, 330.0, 639.5, 479.5, 0.0)?,
                Distortion::fisheye([0.02, -0.01, 0.004, -0.001])?,
            ),
            FisheyeLens::T265 => (
                Intrinsics::new(286.2, 286.9, 421.3, 402.8, 0.0)?,
                Distortion::fisheye([-0.0045, 0.038, -0.036, 0.0061])?,
            ),
        };
        Ok(CameraModel::new(k, d)?)
    }

    /// The name used on command lines and in `truth.json` (`wide`, `t265`).
    pub fn name(self) -> &'static str {
        match self {
            FisheyeLens::Wide => "wide",
            FisheyeLens::T265 => "t265",
        }
    }

    /// The sensor's size, pixels.
    pub fn image_size(self) -> ImageSize {
        match self {
            FisheyeLens::Wide => ImageSize {
                width: 1280,
                height: 960,
            },
            FisheyeLens::T265 => ImageSize {
                width: 848,
                height: 800,
            },
        }
    }

    /// The lens's field stop: the image circle's angle across, degrees.
    pub fn field_of_view_deg(self) -> f64 {
        190.0
    }

    /// A renderer of this lens with its field stop, `supersampling` sub-samples per pixel
    /// side.
    ///
    /// # Errors
    /// [`Renderer::with_field_stop`]'s.
    pub fn renderer(self, supersampling: u32) -> Result<Renderer, SimError> {
        Renderer::with_field_stop(
            self.camera()?,
            self.image_size(),
            supersampling,
            self.field_of_view_deg(),
        )
    }
}

/// A chessboard: `cols × rows` inner corners (OpenCV's pattern size), squares of
/// `square_m` metres, object points as [`board_object_points`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Chessboard {
    /// Inner corners per row.
    pub cols: usize,
    /// Rows of inner corners.
    pub rows: usize,
    /// Side of a square, metres.
    pub square_m: f64,
}

impl Chessboard {
    /// A board of at least 2 × 2 inner corners and positive squares.
    ///
    /// # Errors
    /// [`SimError::BadParameter`] otherwise.
    pub fn new(cols: usize, rows: usize, square_m: f64) -> Result<Self, SimError> {
        if cols < 2 || rows < 2 {
            return Err(SimError::BadParameter {
                name: "chessboard inner corners",
                value: cols.min(rows) as f64,
                requirement: "at least 2 per side",
            });
        }
        positive("chessboard square_m", square_m)?;
        Ok(Self {
            cols,
            rows,
            square_m,
        })
    }

    /// The inner corners in the board frame, metres (OpenCV's order).
    pub fn object_points(&self) -> Vec<Vector3<f64>> {
        board_object_points(self.cols, self.rows, self.square_m)
    }

    /// The middle of the inner-corner grid in the board frame, metres.
    pub fn centre(&self) -> Vector3<f64> {
        Vector3::new(
            (self.cols - 1) as f64 * self.square_m / 2.0,
            (self.rows - 1) as f64 * self.square_m / 2.0,
            0.0,
        )
    }
}

/// How [`spread_board_views`] draws poses.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoardPoseOptions {
    /// Distance of the board's centre from the camera, metres (uniform in the range).
    pub distance_m: (f64, f64),
    /// Largest tilt of the board's normal from the viewing ray to its centre, degrees
    /// (uniform in `[0, max]`, about a random axis).
    pub max_tilt_deg: f64,
    /// Every inner corner at least this far inside the image's pixel centres, pixels
    /// (cornerSubPix needs its window inside the image).
    pub margin_px: f64,
    /// Every inner corner at least this far inside the rendered field (fisheye), degrees.
    pub field_margin_deg: f64,
}

impl Default for BoardPoseOptions {
    /// 0.22–0.5 m (a 40 mm-square 9×6 board then spans 40–90° of the field), tilts up to
    /// 60°, corners 8 px inside the image and 3° inside the image circle.
    fn default() -> Self {
        Self {
            distance_m: (0.22, 0.5),
            max_tilt_deg: 60.0,
            margin_px: 8.0,
            field_margin_deg: 3.0,
        }
    }
}

/// One board pose with its ground truth.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct BoardView {
    /// Pose of the board frame in the camera frame (OpenCV's board frame: z into the board,
    /// away from the camera).
    pub T_cam_board: Se3,
    /// The true inner corners, pixels ([`project_points`] of the object points, OpenCV's
    /// order).
    pub corners: Vec<Point2<f64>>,
    /// Angle between the board's normal and the viewing ray to its centre, degrees.
    pub tilt_deg: f64,
    /// Angle of the board's centre from the optical axis, degrees.
    pub centre_theta_deg: f64,
    /// Largest angle of an inner corner from the optical axis, degrees (above 90: the board
    /// reaches behind the camera plane).
    pub max_theta_deg: f64,
    /// How far the outermost inner corner reaches towards the edge of the seen area in its
    /// direction (0: the principal point, 1: the image border or the image circle).
    pub reach: f64,
}

/// `n` board poses spread over the field of `renderer`'s camera. A pose aims the board's
/// centre at a random pixel (uniform over the seen area), at a random distance, tilt, tilt
/// axis and roll; it is kept when every inner corner falls inside the image and the field
/// (with the margins of `options`) and when its outermost corner reaches band `i mod 4` for
/// view `i`: 0–55 %, 55–75 %, 75–90 % or 90–100 % of the way from the principal point to the
/// edge of what the camera sees in that corner's direction (the image border, or the image
/// circle where that is nearer). So a quarter of the views touch the edges of the field.
/// Deterministic for a given `rng` state.
///
/// # Errors
/// [`SimError::BadParameter`] for bad options or when a band cannot be filled in
/// 20 000 draws (a board too large for the lens); projection errors.
pub fn spread_board_views(
    renderer: &Renderer,
    board: &Chessboard,
    n: usize,
    options: &BoardPoseOptions,
    rng: &mut SimRng,
) -> Result<Vec<BoardView>, SimError> {
    let (d0, d1) = options.distance_m;
    positive("board distance_m (near)", d0)?;
    if !(d1 >= d0 && d1.is_finite()) {
        return Err(SimError::BadParameter {
            name: "board distance_m (far)",
            value: d1,
            requirement: "finite and at least the near distance",
        });
    }
    if !(options.max_tilt_deg >= 0.0 && options.max_tilt_deg < 89.0) {
        return Err(SimError::BadParameter {
            name: "board max_tilt_deg",
            value: options.max_tilt_deg,
            requirement: "in [0, 89)",
        });
    }
    for (name, v) in [
        ("board margin_px", options.margin_px),
        ("board field_margin_deg", options.field_margin_deg),
    ] {
        if !(v >= 0.0 && v.is_finite()) {
            return Err(SimError::BadParameter {
                name,
                value: v,
                requirement: "finite and non-negative",
            });
        }
    }
    let camera = renderer.camera();
    let size = renderer.size();
    let (w, h) = (f64::from(size.width), f64::from(size.height));
    let max_theta = renderer
        .field_max_theta()
        .map(|t| t - options.field_margin_deg.to_radians());
    let objects = board.object_points();
    // View's frame has z towards the camera and y up in the image; OpenCV's board frame has
    // z into the board and y down the image (its corner order then runs as the detectors'
    // do, up to the board's half-turn symmetry): turn half about x, then move the origin to
    // the first inner corner.
    let flip = Rotation3::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
    let to_centre = Se3::new(flip, Vector3::zeros())?
        .compose(&Se3::new(Rotation3::identity(), -board.centre())?);
    let pp = Vector2::new(camera.intrinsics.cx, camera.intrinsics.cy);
    let reach = |azimuth: f64| reach_px(camera, size, renderer.field_max_theta(), pp, azimuth);
    let bands = [(0.0, 0.55), (0.55, 0.75), (0.75, 0.9), (0.9, 1.0)];
    let mut views = Vec::with_capacity(n);
    for i in 0..n {
        let (lo, hi) = bands[i % bands.len()];
        let mut found = None;
        for _ in 0..MAX_POSE_TRIES {
            let azimuth = rng.range(0.0, std::f64::consts::TAU);
            let radius = reach(azimuth) * rng.uniform().sqrt();
            let pixel = pp + Vector2::new(azimuth.cos(), azimuth.sin()) * radius;
            let view = View {
                distance_m: rng.range(d0, d1),
                tilt_deg: rng.range(0.0, options.max_tilt_deg),
                tilt_axis_deg: rng.range(0.0, 360.0),
                roll_deg: rng.range(-180.0, 180.0),
                pixel: Point2::new(pixel.x, pixel.y),
                reference: TiltReference::ViewingRay,
            };
            let Ok(t_centre) = view.pose(camera) else {
                continue;
            };
            let pose = t_centre.compose(&to_centre);
            let (rvec, tvec) = pose.to_rvec_tvec();
            let Ok(px) = project_points(camera, &rvec, &tvec, &objects) else {
                continue;
            };
            let m = options.margin_px;
            let inside = px
                .iter()
                .all(|p| p.x >= m && p.y >= m && p.x <= w - 1.0 - m && p.y <= h - 1.0 - m);
            let thetas = objects.iter().map(|o| {
                let p = pose.apply(o);
                p.x.hypot(p.y).atan2(p.z)
            });
            let widest = thetas.fold(0.0, f64::max);
            if !inside || max_theta.is_some_and(|t| widest.is_nan() || widest > t) {
                continue;
            }
            let outermost = px
                .iter()
                .map(|p| {
                    let d = p - pp;
                    d.norm() / reach(d.y.atan2(d.x))
                })
                .fold(0.0, f64::max);
            if !(outermost >= lo && outermost < hi) {
                continue;
            }
            let c = t_centre.translation();
            found = Some(BoardView {
                T_cam_board: pose,
                corners: px.iter().map(|p| Point2::new(p.x, p.y)).collect(),
                tilt_deg: view.tilt_deg,
                centre_theta_deg: c.x.hypot(c.y).atan2(c.z).to_degrees(),
                max_theta_deg: widest.to_degrees(),
                reach: outermost,
            });
            break;
        }
        views.push(found.ok_or(SimError::BadParameter {
            name: "board views: a band of the field could not be filled (band index)",
            value: (i % bands.len()) as f64,
            requirement: "a board small enough for the lens and the margins",
        })?);
    }
    Ok(views)
}

/// How far from the principal point `pp` (pixels) the camera sees along `azimuth`: to the
/// image border, or to the image circle of a field `max_theta` (radians) when that is nearer.
fn reach_px(
    camera: &CameraModel,
    size: ImageSize,
    max_theta: Option<f64>,
    pp: Vector2<f64>,
    azimuth: f64,
) -> f64 {
    let (w, h) = (f64::from(size.width) - 1.0, f64::from(size.height) - 1.0);
    let (c, s) = (azimuth.cos(), azimuth.sin());
    let along = |d: f64, lo: f64, hi: f64, p: f64| {
        if d > 0.0 {
            (hi - p) / d
        } else if d < 0.0 {
            (lo - p) / d
        } else {
            f64::INFINITY
        }
    };
    let border = along(c, 0.0, w, pp.x).min(along(s, 0.0, h, pp.y));
    let circle = max_theta.and_then(|t| {
        // The image of the ray at angle t in this direction.
        let ray = Vector3::new(t.sin() * c, t.sin() * s, t.cos());
        project_points(camera, &Vector3::zeros(), &Vector3::zeros(), &[ray])
            .ok()
            .map(|p| (p[0] - pp).norm())
    });
    circle.map_or(border, |r| r.min(border))
}

/// The scene of one board view: the chessboard on white paper one square wide, on a plane
/// of the light squares' reflectance; dark 0.08, light 0.85 (printed paper), ideal lighting,
/// no blur, no noise (set the scene's fields for those).
pub fn chessboard_scene(board: &Chessboard, view: &BoardView) -> Scene {
    let texture = Texture::Chessboard {
        cols: board.cols as u32,
        rows: board.rows as u32,
        square_m: board.square_m,
        margin_m: board.square_m,
        dark: 0.08,
        light: 0.85,
    };
    Scene::new(
        Background {
            texture,
            T_cam_plane: view.T_cam_board,
            outside: 0.5,
        },
        Vec::new(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use overcam::calib::{
        find_chessboard, refine_corners, BoardSize, ChessboardParams, SubpixCriteria,
    };

    /// Mean and largest distance between detected and true corners, in the true order or
    /// reversed (the 9×6 board's half-turn symmetry: a detector may start at either end).
    fn corner_errors(found: &[Point2<f64>], truth: &[Point2<f64>]) -> (f64, f64) {
        let errors = |rev: bool| -> Vec<f64> {
            (0..truth.len())
                .map(|i| {
                    let f = if rev {
                        found[found.len() - 1 - i]
                    } else {
                        found[i]
                    };
                    (f - truth[i]).norm()
                })
                .collect()
        };
        let (a, b) = (errors(false), errors(true));
        let mean = |e: &[f64]| e.iter().sum::<f64>() / e.len() as f64;
        let e = if mean(&a) <= mean(&b) { a } else { b };
        (mean(&e), e.iter().copied().fold(0.0, f64::max))
    }

    #[test]
    fn lenses_are_valid_and_as_documented() -> Result<(), SimError> {
        for lens in [FisheyeLens::Wide, FisheyeLens::T265] {
            let cam = lens.camera()?;
            assert!(cam.distortion.is_fisheye());
            assert!(
                cam.distortion.fisheye_max_theta() >= 0.5 * lens.field_of_view_deg().to_radians()
            );
        }
        Ok(())
    }

    /// Sharp fisheye renders (4×4 supersampling, no blur or noise): our detector plus the
    /// calibration cornerSubPix (11×11 window) puts the corners where the model projects the
    /// board. Tolerance: mean 0.08 px, worst 0.2 px per view. Measured when written: 0.057 /
    /// 0.13 px (a board tilted 46° near the centre), 0.04 / 0.09 px elsewhere; the error
    /// falls with the supersampling (0.26, 0.10, 0.057, 0.049 px mean at 1, 2, 4, 8 for the
    /// first view), so what remains is cornerSubPix's own bias on small, bent squares, not
    /// the renderer's geometry (which `render.rs`'s ray-map test checks to 1e-4 px). Our
    /// detector finds 3 of the 4 views (it misses the one reaching 90 % of the way to the
    /// image circle, tilted 49°); at least 3 must be found.
    #[test]
    fn detected_fisheye_corners_are_the_projected_ones() -> Result<(), Box<dyn std::error::Error>> {
        let lens = FisheyeLens::T265;
        let renderer = lens.renderer(4)?;
        let board = Chessboard::new(9, 6, 0.04)?;
        let options = BoardPoseOptions::default();
        let views = spread_board_views(&renderer, &board, 4, &options, &mut SimRng::new(7))?;
        let size = BoardSize { cols: 9, rows: 6 };
        let mut found_views = 0;
        for v in &views {
            let img = renderer.render(&chessboard_scene(&board, v))?.image;
            let Some(mut c) = find_chessboard(&img, size, &ChessboardParams::default())? else {
                continue;
            };
            let criteria = SubpixCriteria {
                max_iterations: 30,
                epsilon: 0.001,
            };
            refine_corners(&img, &mut c, 5, criteria)?;
            let (mean, worst) = corner_errors(&c, &v.corners);
            assert!(
                mean < 0.08 && worst < 0.2,
                "tilt {:.0}°, outermost corner {:.0}° from the axis: mean {mean} px, worst {worst} px",
                v.tilt_deg,
                v.max_theta_deg
            );
            found_views += 1;
        }
        assert!(found_views >= 3, "found {found_views} of 4");
        Ok(())
    }

    /// The views spread as documented: one per band of reach, every corner inside the image
    /// and the field with the margins, tilts within the bound.
    #[test]
    fn board_views_cover_the_field_within_the_margins() -> Result<(), SimError> {
        let lens = FisheyeLens::Wide;
        let renderer = lens.renderer(1)?;
        let board = Chessboard::new(9, 6, 0.04)?;
        let options = BoardPoseOptions::default();
        let views = spread_board_views(&renderer, &board, 8, &options, &mut SimRng::new(9))?;
        let size = lens.image_size();
        let half_field = 0.5 * lens.field_of_view_deg();
        let bands = [(0.0, 0.55), (0.55, 0.75), (0.75, 0.9), (0.9, 1.0)];
        for (i, v) in views.iter().enumerate() {
            let (lo, hi) = bands[i % 4];
            assert!(v.reach >= lo && v.reach < hi, "view {i}: reach {}", v.reach);
            assert!(v.tilt_deg <= options.max_tilt_deg);
            assert!(v.max_theta_deg <= half_field - options.field_margin_deg + 1e-9);
            let m = options.margin_px;
            for p in &v.corners {
                assert!(p.x >= m && p.y >= m);
                assert!(p.x <= f64::from(size.width) - 1.0 - m);
                assert!(p.y <= f64::from(size.height) - 1.0 - m);
            }
            // The truth is the forward model of the pose.
            let (rvec, tvec) = v.T_cam_board.to_rvec_tvec();
            let px = project_points(renderer.camera(), &rvec, &tvec, &board.object_points())?;
            assert!(px
                .iter()
                .zip(&v.corners)
                .all(|(a, b)| a.x == b.x && a.y == b.y));
        }
        // The edge views reach past 80° from the axis.
        assert!(views.iter().any(|v| v.max_theta_deg > 80.0));
        Ok(())
    }
}
