//! The renderer: markers placed in 3-D, seen through a distorted camera, on a textured plane,
//! with lighting, blur and noise, and the exact projected corners as ground truth.
//!
//! # Image formation
//! 1. **Rays.** Each output pixel has `supersampling²` sub-samples on a regular grid, at
//!    `(x + (i + ½)/s − ½, y + (j + ½)/s − ½)` (pixel-centre convention). [`Renderer::new`]
//!    inverts the distortion of every sub-sample once (exactly on a 2-pixel grid with
//!    [`UndistortMode::accurate`], then Newton steps from the interpolated grid to a
//!    reprojection residual ≤ [`RAY_TOLERANCE_PX`]) and keeps, per sub-sample, the
//!    difference between the undistorted normalized ray and the pinhole one as two `f32`
//!    (8 bytes per sub-sample; the `f32` rounding is |difference| · f · 6e-8 px, about 1e-5
//!    px at the corners of a strongly distorted 1080p image). A camera without distortion
//!    needs no map. Sub-samples where the model cannot be inverted (beyond the fold
//!    of a strong barrel polynomial) see the background's `outside` reflectance and are
//!    counted by [`Renderer::unmapped_samples`].
//!
//!    A fisheye camera ([`Distortion::is_fisheye`]) has no pinhole coordinate past 90° from
//!    the axis, so its map keeps the unit ray of every sub-sample instead, from
//!    [`ray_from_pixel`] (exact, any angle within the lens's field), as three `f32` (12 bytes
//!    per sub-sample; the rounding is under 1e-7 rad, 3e-5 px at f = 330 px). Sub-samples
//!    beyond the lens's field (the model's [`Distortion::fisheye_max_theta`], or the narrower
//!    field stop of [`Renderer::with_field_stop`]) receive no light: they add nothing to the
//!    pixel's reflectance nor to its black level, so a pixel wholly outside the image circle
//!    is 0 before noise, as the black border of a circular fisheye, and a pixel on the rim is
//!    lit in proportion to its sub-samples inside. Every surface test below takes rays in any
//!    direction (depths are then distances along the unit ray), so boards and markers beside
//!    or behind the camera plane are seen where the lens sees them.
//! 2. **Surfaces.** A ray hits every front-facing marker plane (the camera on the marker's +z
//!    side); the hit nearest the camera that falls inside a marker's drawn area (its black
//!    square plus the white quiet zone) wins, and its cell gives the reflectance: 0 in the
//!    black border and the 0-bits, 1 in the 1-bits and the quiet zone, exactly as
//!    `generateImageMarker` draws the marker plus a white margin. A ray also enters every
//!    [`Block`] it meets (slab intersection in the block frame): the nearest of the marker
//!    and block hits wins; a marker lying on a block's top face (the same depth within a
//!    relative `SAME_SURFACE_REL` = 1e-9) is drawn over the block. A block shows its
//!    `reflectance` on the top face and `reflectance · side_shade` on the others; a camera
//!    inside a block does not see it. Otherwise the ray hits the background plane
//!    ([`Background`]), which never hides a marker or a block.
//!    A background-only pixel whose texture is smooth at the pixel's scale (finest feature at
//!    least `SMOOTH_FEATURE_PX` = 4 pixels: uniform, coarse value noise, coarse wood) is
//!    sampled once at its mean ray instead; checker and clutter edges are always
//!    supersampled.
//!    Markers and blocks are only cast inside their image bounds: the projected outline of a
//!    marker's drawn area or of a block's 12 edges (through the distortion, padded by
//!    `BOUND_PAD_PX`); an object crossing the camera plane is cast over the whole image, one
//!    wholly behind it is skipped.
//! 3. **Pixel value.** The mean reflectance over the sub-samples (a box filter), mapped to
//!    grey by [`Lighting`] (black level, white level, a linear gradient and vignetting as a
//!    multiplicative gain), then a separable Gaussian blur of `blur_sigma_px`, additive
//!    Gaussian noise of `noise_sigma` grey levels (from `seed`, one random stream per row, so
//!    the image does not depend on the thread count), rounded and clamped to `u8`.
//!    The noise is Box–Muller on the row's stream, evaluated with polynomials and checked:
//!    a sum that lands within 1e-9 (relative) of a rounding boundary is evaluated again with
//!    the library's `ln` and `sin_cos`, so the image is bit-identical to the plain formula.
//!
//! # Cached rendering
//! [`Renderer::cache`] keeps a static scene's radiance and its lit and blurred image;
//! [`Renderer::render_over`] casts only the image bounds of the moving markers and blocks
//! and, with the cache's lighting and blur, lights and blurs only those bounds grown by the
//! blur radius (each pixel by the same operations in the same order as a full render, so the
//! result is bit-identical to [`Renderer::render`]).
//!
//! # Ground truth
//! [`MarkerTruth::corners`] are the outer corners of the black square, (−s/2, +s/2, 0),
//! (+s/2, +s/2, 0), (+s/2, −s/2, 0), (−s/2, −s/2, 0) in the marker frame, projected with
//! [`project_points`] (the forward model: no iteration, bit-identical to OpenCV's). The marker
//! frame is OpenCV's `SOLVEPNP_IPPE_SQUARE` one: origin at the centre, x right, y up, z out of
//! the marker towards the camera, so the order is OpenCV's top-left, top-right, bottom-right,
//! bottom-left of the marker as `generateImageMarker` draws it. The renderer never reads
//! these numbers: it goes the other way (pixel → ray through the inverted distortion), so the
//! tests in `tests/sim_render.rs` compare two independent code paths. Through a fisheye,
//! `project_points` projects corners past 90° from the axis too (by atan2), and a marker with
//! a corner beyond the rendered field is [`Visibility::OutsideField`]; the fisheye tests in
//! this module and in `boards.rs` check the ray map and rendered boards against that forward
//! model.
//!
//! [`Distortion::is_fisheye`]: overcam::camera::Distortion::is_fisheye
//! [`Distortion::fisheye_max_theta`]: overcam::camera::Distortion::fisheye_max_theta

use super::error::{non_negative, positive, reflectance, SimError};
use super::rng::SimRng;
use super::texture::{floor_fast, CompiledTexture, Texture};
use image::GrayImage;
use nalgebra::{Matrix2, Matrix3, Point2, Vector2, Vector3};
use overcam::aruco::{Dictionary, MarkerBits};
use overcam::camera::fisheye::ray_from_pixel;
use overcam::camera::{
    project_points, undistort_point, undistort_points, CameraError, CameraModel, ImageSize,
    Projector, UndistortMode,
};
use overcam::pose::Se3;
use rayon::prelude::*;

/// Largest supersampling factor (sub-samples per pixel side).
pub const MAX_SUPERSAMPLING: u32 = 16;

/// Largest blur standard deviation, pixels (the kernel has 8σ + 1 taps).
pub const MAX_BLUR_SIGMA_PX: f64 = 64.0;

/// Largest ray map, in sub-samples (8 bytes each: 1 GiB).
pub const MAX_RAY_SAMPLES: u64 = 1 << 27;

/// Largest fisheye ray map, in sub-samples (12 bytes each: the same 1 GiB).
const MAX_FISHEYE_RAY_SAMPLES: u64 = MAX_RAY_SAMPLES / 3 * 2;

/// Points per side of a marker's drawn outline used to bound it in the image. The outline is
/// a curve under distortion; 32 points and [`BOUND_PAD_PX`] keep the bound conservative for
/// any realistic lens.
const BOUND_POINTS_PER_SIDE: usize = 32;

/// Padding of a marker's image bound (pixels): covers the curve between outline points and
/// the sub-samples up to half a pixel away from a pixel centre.
const BOUND_PAD_PX: f64 = 3.0;

/// Spacing of the ray map's exactly inverted nodes, pixels. Interpolating between nodes this
/// close is within about 1e-3 px of the inverse even at strong distortion, so one or two
/// Newton steps reach [`RAY_TOLERANCE_PX`].
const RAY_GRID_PX: usize = 2;

/// Reprojection residual every ray of the map meets, pixels.
pub const RAY_TOLERANCE_PX: f64 = 1e-7;

/// Relative depth difference under which a marker and a block surface are the same surface
/// (a marker lying on a block's top face; the plane and slab formulas differ by rounding,
/// about 1e-16 relative): the marker is drawn. 1e-9 of 1.5 m is 1.5 nm.
const SAME_SURFACE_REL: f64 = 1e-9;

/// Most bound points along one projected block edge: edges are sampled every
/// `BLOCK_EDGE_STEP_PX` pixels (at least [`BOUND_POINTS_PER_SIDE`] points) up to this many.
const MAX_BLOCK_EDGE_POINTS: usize = 4096;

/// Spacing of the bound points along a projected block edge, pixels (a long wall's edge is
/// sampled densely enough that its curve under distortion stays inside [`BOUND_PAD_PX`]).
const BLOCK_EDGE_STEP_PX: f64 = 4.0;

/// Newton steps tried from the interpolated start before a sub-sample is solved on its own.
const RAY_NEWTON_STEPS: usize = 4;

/// The undistorted normalized ray of `target` (pixels) from the grid nodes around it, or
/// `None` when a node is missing or Newton does not reach [`RAY_TOLERANCE_PX`].
#[inline]
fn solve_from_grid(
    camera: &CameraModel,
    nodes: &[Option<Vector2<f64>>],
    nx: usize,
    ny: usize,
    target: Vector2<f64>,
) -> Option<Vector2<f64>> {
    let g = RAY_GRID_PX as f64;
    let (gx, gy) = ((target.x + 0.5) / g, (target.y + 0.5) / g);
    let i = (gx.floor().max(0.0) as usize).min(nx - 2);
    let j = (gy.floor().max(0.0) as usize).min(ny - 2);
    let (tx, ty) = (gx - i as f64, gy - j as f64);
    let n00 = nodes[j * nx + i]?;
    let n10 = nodes[j * nx + i + 1]?;
    let n01 = nodes[(j + 1) * nx + i]?;
    let n11 = nodes[(j + 1) * nx + i + 1]?;
    let mut n = n00 * ((1.0 - tx) * (1.0 - ty))
        + n10 * (tx * (1.0 - ty))
        + n01 * ((1.0 - tx) * ty)
        + n11 * (tx * ty);
    // d(normalized)/d(pixel) over the cell: the inverse of the forward Jacobian.
    let du = ((n10 - n00) + (n11 - n01)) * (0.5 / g);
    let dv = ((n01 - n00) + (n11 - n10)) * (0.5 / g);
    let j_inv = Matrix2::from_columns(&[du, dv]);
    for _ in 0..RAY_NEWTON_STEPS {
        let residual = camera.pixel_from_normalized(n) - target;
        if !(residual.x.is_finite() && residual.y.is_finite()) {
            return None;
        }
        if residual.norm() <= RAY_TOLERANCE_PX {
            return Some(n);
        }
        n -= j_inv * residual;
    }
    let residual = camera.pixel_from_normalized(n) - target;
    (residual.norm() <= RAY_TOLERANCE_PX).then_some(n)
}

/// A background pixel whose texture's finest feature spans at least this many pixels is
/// sampled once at its centre instead of `supersampling²` times: the box average over the
/// pixel then differs from the centre value by under 3 % of that feature's contrast.
const SMOOTH_FEATURE_PX: f64 = 4.0;

/// A marker placed in the scene.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct PlacedMarker {
    /// The marker's id (reported in the truth).
    pub id: usize,
    /// Its cells (1 = white), row 0 at the top of the marker as drawn.
    pub bits: MarkerBits,
    /// Side of the black square (data cells plus border), metres.
    pub side_m: f64,
    /// Black border width, cells (at least 1; OpenCV's default is 1).
    pub border_bits: u32,
    /// White quiet zone around the black square, cells (0 puts the border directly on the
    /// background).
    pub margin_cells: u32,
    /// Pose of the marker in the camera frame (`X_cam = T_cam_marker · X_marker`), marker
    /// frame as in the module doc.
    pub T_cam_marker: Se3,
}

impl PlacedMarker {
    /// Marker `id` of `dictionary` with a black square of `side_m` metres at `T_cam_marker`,
    /// border 1 cell, quiet zone 1 cell.
    ///
    /// # Errors
    /// [`SimError::Dictionary`] for an id outside the dictionary.
    #[allow(non_snake_case)]
    pub fn new(
        dictionary: &Dictionary,
        id: usize,
        side_m: f64,
        T_cam_marker: Se3,
    ) -> Result<Self, SimError> {
        Ok(Self {
            id,
            bits: dictionary.bits(id)?,
            side_m,
            border_bits: 1,
            margin_cells: 1,
            T_cam_marker,
        })
    }

    /// The 3-D outer corners of the black square in the marker frame (metres), in OpenCV's
    /// order: top-left, top-right, bottom-right, bottom-left.
    pub fn object_corners(&self) -> [Vector3<f64>; 4] {
        let h = 0.5 * self.side_m;
        [
            Vector3::new(-h, h, 0.0),
            Vector3::new(h, h, 0.0),
            Vector3::new(h, -h, 0.0),
            Vector3::new(-h, -h, 0.0),
        ]
    }

    /// Cells per side of the black square (data cells plus two borders).
    pub fn cells(&self) -> usize {
        self.bits.size() + 2 * self.border_bits as usize
    }

    fn validate(&self) -> Result<(), SimError> {
        positive("marker side_m", self.side_m)?;
        if self.border_bits == 0 {
            return Err(SimError::BorderTooThin { id: self.id });
        }
        Ok(())
    }
}

/// The background: a texture on a plane (the plane's z = 0, texture coordinates its x and y
/// in metres). It is drawn behind every marker.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct Background {
    /// The texture.
    pub texture: Texture,
    /// Pose of the plane in the camera frame.
    pub T_cam_plane: Se3,
    /// Reflectance seen by rays that miss the plane (or that the lens cannot map).
    pub outside: f64,
}

impl Background {
    /// A texture on the plane parallel to the image at `depth_m` metres, texture x along the
    /// camera's x, texture y along the camera's −y (up in the image).
    pub fn fronto_parallel(texture: Texture, depth_m: f64) -> Self {
        let outside = match texture {
            Texture::Uniform { reflectance } => reflectance,
            _ => 0.5,
        };
        Self {
            texture,
            T_cam_plane: facing_pose(depth_m),
            outside,
        }
    }

    /// A uniform grey background.
    pub fn uniform(reflectance: f64) -> Self {
        Self::fronto_parallel(Texture::uniform(reflectance), 1.0)
    }
}

/// A pose at depth `depth_m` on the optical axis whose z axis points back at the camera.
fn facing_pose(depth_m: f64) -> Se3 {
    let r = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(&Vector3::new(
        1.0, -1.0, -1.0,
    )));
    Se3::new(r, Vector3::new(0.0, 0.0, depth_m)).unwrap_or_default()
}

/// Illumination and sensor response: reflectance → grey level.
///
/// `grey = gain(p) · (black_level + (white_level − black_level) · reflectance)` with
/// `gain(p) = max(0, 1 + gradient · d) · max(0, 1 − vignetting · |d|²)`, where
/// `d = (p − image centre) / half-diagonal` (so `|d| = 1` at the image corners).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lighting {
    /// Grey of reflectance 0 at gain 1 (black ink), grey levels.
    pub black_level: f64,
    /// Grey of reflectance 1 at gain 1 (white paper), grey levels.
    pub white_level: f64,
    /// Linear gain change per half-diagonal along image x and y (e.g. (0.3, 0) makes the
    /// right edge 30 % brighter and the left edge 30 % darker).
    pub gradient: Vector2<f64>,
    /// Gain lost at the image corners (0: none, 0.4: corners at 60 %), quadratic in radius.
    pub vignetting: f64,
}

impl Default for Lighting {
    /// Ideal: reflectance 0 → 0, 1 → 255, uniform.
    fn default() -> Self {
        Self {
            black_level: 0.0,
            white_level: 255.0,
            gradient: Vector2::zeros(),
            vignetting: 0.0,
        }
    }
}

impl Lighting {
    /// A plausible room: ink at 25, paper at 225, a 25 % left-to-right gradient, 30 %
    /// vignetting.
    pub fn room() -> Self {
        Self {
            black_level: 25.0,
            white_level: 225.0,
            gradient: Vector2::new(0.25, 0.1),
            vignetting: 0.3,
        }
    }

    fn validate(&self) -> Result<(), SimError> {
        for (name, v) in [
            ("lighting black_level", self.black_level),
            ("lighting white_level", self.white_level),
            ("lighting gradient x", self.gradient.x),
            ("lighting gradient y", self.gradient.y),
        ] {
            if !v.is_finite() {
                return Err(SimError::BadParameter {
                    name,
                    value: v,
                    requirement: "finite",
                });
            }
        }
        non_negative("lighting vignetting", self.vignetting)
    }
}

/// A solid box of one reflectance (a brick, a wall, a robot's body, a cube), standing on its
/// bottom face. It hides the background and any marker behind it; a marker lying on its top
/// face (at the same depth) is drawn over it.
#[derive(Debug, Clone, PartialEq)]
#[allow(non_snake_case)] // frame-pair names, `T_to_from`
pub struct Block {
    /// Pose of the block frame in the camera frame (`X_cam = T_cam_block · X_block`). Block
    /// frame: origin at the centre of the bottom face, x along the length, z up through the
    /// top face.
    pub T_cam_block: Se3,
    /// Extent along the block's x axis, metres.
    pub length_m: f64,
    /// Extent along the block's y axis, metres.
    pub width_m: f64,
    /// Extent along the block's z axis (height above its bottom face), metres.
    pub height_m: f64,
    /// Reflectance of the top face in `[0, 1]`; the side faces are drawn darker
    /// (`side_shade` times it), as under overhead light.
    pub reflectance: f64,
    /// Brightness of the side faces relative to the top, in `[0, 1]`.
    pub side_shade: f64,
}

impl Block {
    fn validate(&self) -> Result<(), SimError> {
        positive("block length_m", self.length_m)?;
        positive("block width_m", self.width_m)?;
        positive("block height_m", self.height_m)?;
        reflectance("block reflectance", self.reflectance)?;
        reflectance("block side_shade", self.side_shade)
    }

    /// The 8 corners in the block frame (metres): bit 0 of the index picks +x, bit 1 +y,
    /// bit 2 the top.
    fn corners(&self) -> [Vector3<f64>; 8] {
        let (hl, hw) = (0.5 * self.length_m, 0.5 * self.width_m);
        std::array::from_fn(|i| {
            Vector3::new(
                if i & 1 == 0 { -hl } else { hl },
                if i & 2 == 0 { -hw } else { hw },
                if i & 4 == 0 { 0.0 } else { self.height_m },
            )
        })
    }
}

/// What to render: everything but the camera (which belongs to the [`Renderer`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Scene {
    /// The textured plane behind the markers.
    pub background: Background,
    /// The markers.
    pub markers: Vec<PlacedMarker>,
    /// Solid boxes (drawn with the markers; the nearest surface wins).
    pub blocks: Vec<Block>,
    /// Reflectance → grey.
    pub lighting: Lighting,
    /// Standard deviation of the Gaussian blur, pixels (0: none).
    pub blur_sigma_px: f64,
    /// Standard deviation of the additive noise, grey levels (0: none).
    pub noise_sigma: f64,
    /// Seed of the noise (textures carry their own seeds).
    pub seed: u64,
}

impl Scene {
    /// Markers on a background, ideal lighting, no blur, no noise.
    pub fn new(background: Background, markers: Vec<PlacedMarker>) -> Self {
        Self {
            background,
            markers,
            blocks: Vec::new(),
            lighting: Lighting::default(),
            blur_sigma_px: 0.0,
            noise_sigma: 0.0,
            seed: 0,
        }
    }
}

/// Why a marker is not fully visible (or that it is).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Visibility {
    /// All four corners inside the image, front-facing, not covered by another marker.
    Visible,
    /// Some corner at depth ≤ 0: the marker crosses or lies behind the camera plane.
    BehindCamera,
    /// The camera sees the marker's back (it is not drawn).
    BackFacing,
    /// Some corner projects outside `[-0.5, W − 0.5] × [-0.5, H − 0.5]`.
    PartlyOutside,
    /// Another marker (or its quiet zone) or a block nearer the camera covers part of this
    /// one's drawn area, as rendered.
    Occluded,
    /// Fisheye: some corner lies beyond the lens's field (the model's, or the renderer's
    /// field stop), where the image is black.
    OutsideField,
}

/// The ground truth of one marker.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarkerTruth {
    /// The marker's id.
    pub id: usize,
    /// The projected outer corners of the black square (pixels, OpenCV's order, see the
    /// module doc); `None` when a corner is behind the camera (standard model) or beyond the
    /// fisheye model's field.
    pub corners: Option<[Point2<f64>; 4]>,
    /// The projected marker centre (pixels); `None` when it cannot be projected (as
    /// `corners`).
    pub centre: Option<Point2<f64>>,
    /// Whether a detector should find it.
    pub visibility: Visibility,
}

impl MarkerTruth {
    /// True when [`Visibility::Visible`]: every corner in front and inside the image.
    pub fn visible(&self) -> bool {
        self.visibility == Visibility::Visible
    }

    /// True when visible and every corner is at least `margin_px` pixels inside the pixel
    /// centres of an image of `size` (`[margin, W − 1 − margin]`): detectors reject markers
    /// touching the border (OpenCV's `minDistanceToBorder` is 3 px), so a test that expects a
    /// detection should ask for that margin.
    pub fn visible_with_margin(&self, size: ImageSize, margin_px: f64) -> bool {
        let (w, h) = (f64::from(size.width), f64::from(size.height));
        self.visible()
            && self.corners.is_some_and(|c| {
                c.iter().all(|p| {
                    p.x >= margin_px
                        && p.y >= margin_px
                        && p.x <= w - 1.0 - margin_px
                        && p.y <= h - 1.0 - margin_px
                })
            })
    }
}

/// A rendered image and its ground truth.
#[derive(Debug, Clone)]
pub struct RenderedScene {
    /// The grey image.
    pub image: GrayImage,
    /// One entry per scene marker, in the scene's order.
    pub truth: Vec<MarkerTruth>,
}

/// The radiance (before lighting, blur and noise) of a scene's parts that stay put, from
/// [`Renderer::cache`], reused by [`Renderer::render_over`]; also that radiance lit and
/// blurred with the cached scene's own lighting and blur.
#[derive(Debug, Clone)]
pub struct RadianceCache {
    radiance: Vec<f32>,
    background: Background,
    markers: Vec<PlacedMarker>,
    blocks: Vec<Block>,
    occluded: Vec<bool>,
    /// The background compiled (a clutter texture's shape grid is built once).
    plane: PlaneCaster,
    /// `None` when the cached scene's lighting or blur is invalid (render_over then takes the
    /// full path).
    lit: Option<LitImage>,
}

/// A radiance image after lighting and blur, with the parameters that made it.
#[derive(Debug, Clone)]
struct LitImage {
    lighting: Lighting,
    blur_sigma_px: f64,
    values: Vec<f32>,
}

/// A pixel rectangle `[x0, x1) × [y0, y1)`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct Rect {
    x0: usize,
    x1: usize,
    y0: usize,
    y1: usize,
}

impl Rect {
    /// An inclusive image bound (as casters keep it, possibly −1 or the size) clipped to a
    /// `w` × `h` image; `None` when nothing is left.
    fn clipped(x_range: (i64, i64), y_range: (i64, i64), w: usize, h: usize) -> Option<Self> {
        let clip = |a: i64, b: i64, n: usize| {
            let lo = a.clamp(0, n as i64) as usize;
            let hi = (b + 1).clamp(0, n as i64) as usize;
            (lo < hi).then_some((lo, hi))
        };
        let (x0, x1) = clip(x_range.0, x_range.1, w)?;
        let (y0, y1) = clip(y_range.0, y_range.1, h)?;
        Some(Self { x0, x1, y0, y1 })
    }

    /// Grown by `r` pixels on every side, clipped to a `w` × `h` image.
    fn dilated(&self, r: usize, w: usize, h: usize) -> Self {
        Self {
            x0: self.x0.saturating_sub(r),
            x1: (self.x1 + r).min(w),
            y0: self.y0.saturating_sub(r),
            y1: (self.y1 + r).min(h),
        }
    }

    fn overlaps(&self, o: &Rect) -> bool {
        self.x0 < o.x1 && o.x0 < self.x1 && self.y0 < o.y1 && o.y0 < self.y1
    }

    fn union(&self, o: &Rect) -> Rect {
        Rect {
            x0: self.x0.min(o.x0),
            x1: self.x1.max(o.x1),
            y0: self.y0.min(o.y0),
            y1: self.y1.max(o.y1),
        }
    }

    fn width(&self) -> usize {
        self.x1 - self.x0
    }

    fn height(&self) -> usize {
        self.y1 - self.y0
    }

    fn has_row(&self, y: usize) -> bool {
        y >= self.y0 && y < self.y1
    }
}

/// Merges overlapping rectangles into their bounding boxes until none overlap.
fn merge_rects(mut rects: Vec<Rect>) -> Vec<Rect> {
    'again: loop {
        for i in 0..rects.len() {
            for j in i + 1..rects.len() {
                if rects[i].overlaps(&rects[j]) {
                    let merged = rects[i].union(&rects[j]);
                    rects.swap_remove(j);
                    rects[i] = merged;
                    continue 'again;
                }
            }
        }
        return rects;
    }
}

/// The lit and blurred values of one rectangle of a frame.
struct Patch {
    rect: Rect,
    values: Vec<f32>,
}

/// A camera ready to render many scenes: owns the per-sub-sample ray map.
#[derive(Debug, Clone)]
pub struct Renderer {
    camera: CameraModel,
    size: ImageSize,
    supersampling: u32,
    /// Per sub-sample (pixel-major, then sub-row, then sub-column): undistorted normalized
    /// ray minus the pinhole one; NaN where the lens cannot be inverted. `None` without
    /// distortion and for a fisheye camera.
    deltas: Option<Vec<[f32; 2]>>,
    /// The fisheye camera's unit rays (replaces `deltas`).
    fisheye: Option<FisheyeMap>,
    unmapped: u64,
}

/// The ray map of a fisheye camera.
#[derive(Debug, Clone)]
struct FisheyeMap {
    /// Per sub-sample (the order of `Renderer::deltas`): the unit ray, NaN beyond the field.
    rays: Vec<[f32; 3]>,
    /// Per pixel: the fraction of its sub-samples within the field; `None` when every
    /// sub-sample of the image is.
    coverage: Option<Vec<f32>>,
    /// The field's half-angle from the optical axis, radians.
    max_theta: f64,
}

/// A marker prepared for ray casting.
struct MarkerCaster {
    /// Rows of R^T (marker axes in camera coordinates).
    ax: Vector3<f64>,
    ay: Vector3<f64>,
    /// Plane normal (marker z) in camera coordinates.
    n: Vector3<f64>,
    /// R^T t.
    b: Vector3<f64>,
    /// n · t (negative when front-facing).
    nt: f64,
    half: f64,
    inv_cell_m: f64,
    cells: i64,
    margin: i64,
    border: i64,
    bits: MarkerBits,
    /// Image bound: pixel x range and y range (inclusive).
    x_range: (i64, i64),
    y_range: (i64, i64),
}

impl MarkerCaster {
    /// Hit depth and reflectance for the ray (x, y, 1), if inside the drawn area.
    #[inline]
    fn hit(&self, r: &Vector3<f64>) -> Option<(f64, f64)> {
        let nr = self.n.dot(r);
        if nr >= 0.0 {
            return None;
        }
        let depth = self.nt / nr;
        let lx = depth * self.ax.dot(r) - self.b.x;
        let ly = depth * self.ay.dot(r) - self.b.y;
        let col = floor_fast((lx + self.half) * self.inv_cell_m);
        let row = floor_fast((self.half - ly) * self.inv_cell_m);
        let lo = -(self.margin as f64);
        let hi = (self.cells + self.margin) as f64;
        if !(col >= lo && col < hi && row >= lo && row < hi) {
            return None;
        }
        let (col, row) = (col as i64, row as i64);
        let inside = |v: i64| v >= 0 && v < self.cells;
        let value = if !(inside(col) && inside(row)) {
            1.0
        } else {
            let (dr, dc) = (row - self.border, col - self.border);
            let n = self.bits.size() as i64;
            if dr >= 0 && dr < n && dc >= 0 && dc < n && self.bits.get(dr as usize, dc as usize) {
                1.0
            } else {
                0.0
            }
        };
        Some((depth, value))
    }
}

/// A block prepared for ray casting.
struct BlockCaster {
    /// Block axes in camera coordinates (columns of R): a camera ray `r` has direction
    /// `(ax·r, ay·r, az·r)` in the block frame.
    ax: Vector3<f64>,
    ay: Vector3<f64>,
    az: Vector3<f64>,
    /// The camera centre in the block frame, −Rᵀt (metres).
    origin: Vector3<f64>,
    /// The box is `lo ≤ p ≤ hi` in the block frame (metres).
    lo: Vector3<f64>,
    hi: Vector3<f64>,
    /// Reflectance of the top face and of the other faces.
    top: f64,
    side: f64,
    /// Image bound: pixel x range and y range (inclusive).
    x_range: (i64, i64),
    y_range: (i64, i64),
}

impl BlockCaster {
    /// Depth of the ray (x, y, 1)'s entry into the box and the reflectance of the face it
    /// enters through; `None` when it misses or starts inside (slab method).
    #[inline]
    fn hit(&self, r: &Vector3<f64>) -> Option<(f64, f64)> {
        let d = [self.ax.dot(r), self.ay.dot(r), self.az.dot(r)];
        let mut near = f64::NEG_INFINITY;
        let mut far = f64::INFINITY;
        let mut near_axis = 0;
        for (i, &di) in d.iter().enumerate() {
            let (o, lo, hi) = (self.origin[i], self.lo[i], self.hi[i]);
            if di == 0.0 {
                if o < lo || o > hi {
                    return None;
                }
                continue;
            }
            let inv = 1.0 / di;
            let (t0, t1) = ((lo - o) * inv, (hi - o) * inv);
            let (enter, exit) = if t0 <= t1 { (t0, t1) } else { (t1, t0) };
            if enter > near {
                near = enter;
                near_axis = i;
            }
            far = far.min(exit);
        }
        if !(near <= far && near > 0.0) {
            return None;
        }
        // Entering along z while going down (block z) is entering through the top face.
        let value = if near_axis == 2 && d[2] < 0.0 {
            self.top
        } else {
            self.side
        };
        Some((near, value))
    }
}

/// The background plane prepared for ray casting.
#[derive(Debug, Clone)]
struct PlaneCaster {
    ax: Vector3<f64>,
    ay: Vector3<f64>,
    n: Vector3<f64>,
    b: Vector3<f64>,
    nt: f64,
    texture: CompiledTexture,
    finest_feature_m: f64,
    outside: f64,
}

impl PlaneCaster {
    #[inline]
    fn sample(&self, r: &Vector3<f64>) -> f64 {
        let nr = self.n.dot(r);
        // Either side of the plane is textured; a ray parallel to it or going away misses.
        let depth = self.nt / nr;
        if !(depth > 0.0 && depth.is_finite()) {
            return self.outside;
        }
        let u = depth * self.ax.dot(r) - self.b.x;
        let v = depth * self.ay.dot(r) - self.b.y;
        self.texture.sample(u, v)
    }

    /// Plane coordinates (metres) of the ray's hit, if it hits.
    #[inline]
    fn point(&self, r: &Vector3<f64>) -> Option<Vector2<f64>> {
        let depth = self.nt / self.n.dot(r);
        (depth > 0.0 && depth.is_finite()).then(|| {
            Vector2::new(
                depth * self.ax.dot(r) - self.b.x,
                depth * self.ay.dot(r) - self.b.y,
            )
        })
    }

    /// One sample at the mean of a pixel's `ss²` rays when the texture's finest feature spans
    /// at least `SMOOTH_FEATURE_PX` = 4 pixels there; `None` otherwise.
    #[inline]
    fn smooth_sample(&self, rays: &[Option<Vector3<f64>>], ss: usize) -> Option<f64> {
        let finest = self.finest_feature_m;
        if finest <= 0.0 {
            return None;
        }
        let first = self.point(rays.first()?.as_ref()?)?;
        let last = self.point(rays.last()?.as_ref()?)?;
        // The first and last sub-samples are (ss − 1)/ss of a pixel apart along each axis.
        let pixel_m =
            (last - first).norm() * ss as f64 / ((ss - 1) as f64 * std::f64::consts::SQRT_2);
        if !(finest.is_infinite() || finest >= SMOOTH_FEATURE_PX * pixel_m) {
            return None;
        }
        let mut mean = Vector3::zeros();
        for r in rays {
            mean += r.as_ref()?;
        }
        let p = self.point(&(mean / rays.len() as f64))?;
        Some(self.texture.sample(p.x, p.y))
    }
}

/// Plane axes of a pose: (rows of Rᵀ for x and y, the normal, Rᵀt, n·t).
fn plane_frame(t: &Se3) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>, Vector3<f64>, f64) {
    let r = t.rotation_matrix();
    let tr = t.translation();
    let ax = r.column(0).into_owned();
    let ay = r.column(1).into_owned();
    let n = r.column(2).into_owned();
    let b = r.transpose() * tr;
    (ax, ay, n, b, n.dot(tr))
}

impl Renderer {
    /// Prepares `camera` at `size` with `supersampling` sub-samples per pixel side
    /// (`1..=MAX_SUPERSAMPLING`); inverts the distortion once per sub-sample (in parallel).
    /// A fisheye camera sees its model's whole field ([`Distortion::fisheye_max_theta`]);
    /// [`Renderer::with_field_stop`] narrows it to a real lens's image circle.
    ///
    /// [`Distortion::fisheye_max_theta`]: overcam::camera::Distortion::fisheye_max_theta
    ///
    /// # Errors
    /// [`SimError::BadSupersampling`], [`SimError::TooManySamples`], or the camera's
    /// validation errors.
    pub fn new(camera: CameraModel, size: ImageSize, supersampling: u32) -> Result<Self, SimError> {
        Self::build(camera, size, supersampling, None)
    }

    /// A fisheye renderer whose lens sees `field_of_view_deg` degrees across (a field stop, as
    /// the circular image of a real fisheye): sub-samples more than half of it from the
    /// optical axis are black. Without it the field is the model's
    /// ([`Distortion::fisheye_max_theta`]), which for a fitted polynomial can reach well past
    /// the lens's real one.
    ///
    /// [`Distortion::fisheye_max_theta`]: overcam::camera::Distortion::fisheye_max_theta
    ///
    /// # Errors
    /// As [`Renderer::new`]; [`SimError::BadParameter`] for a standard camera, or a field
    /// that is not positive or wider than the model's.
    pub fn with_field_stop(
        camera: CameraModel,
        size: ImageSize,
        supersampling: u32,
        field_of_view_deg: f64,
    ) -> Result<Self, SimError> {
        if !camera.distortion.is_fisheye() {
            return Err(SimError::BadParameter {
                name: "field_of_view_deg",
                value: field_of_view_deg,
                requirement: "used with a fisheye camera only",
            });
        }
        let half = 0.5 * field_of_view_deg.to_radians();
        let model = camera.distortion.fisheye_max_theta();
        if !(half > 0.0 && half <= model) {
            return Err(SimError::BadParameter {
                name: "field_of_view_deg",
                value: field_of_view_deg,
                requirement: "positive and at most twice the fisheye model's field \
                              (Distortion::fisheye_max_theta)",
            });
        }
        Self::build(camera, size, supersampling, Some(half))
    }

    fn build(
        camera: CameraModel,
        size: ImageSize,
        supersampling: u32,
        field_stop: Option<f64>,
    ) -> Result<Self, SimError> {
        camera.intrinsics.validate()?;
        ImageSize::new(size.width, size.height)?;
        if !(1..=MAX_SUPERSAMPLING).contains(&supersampling) {
            return Err(SimError::BadSupersampling {
                supersampling,
                max: MAX_SUPERSAMPLING,
            });
        }
        let ss = u64::from(supersampling);
        let samples = size.area() as u64 * ss * ss;
        let fisheye = camera.distortion.is_fisheye();
        let max_samples = if fisheye {
            MAX_FISHEYE_RAY_SAMPLES
        } else {
            MAX_RAY_SAMPLES
        };
        if samples > max_samples {
            return Err(SimError::TooManySamples {
                width: size.width,
                height: size.height,
                supersampling,
                samples,
                max_samples,
            });
        }
        let mut renderer = Self {
            camera,
            size,
            supersampling,
            deltas: None,
            fisheye: None,
            unmapped: 0,
        };
        if fisheye {
            let max_theta = field_stop.unwrap_or(camera.distortion.fisheye_max_theta());
            renderer.build_fisheye_map(max_theta)?;
        } else if !camera.distortion.is_identity() {
            renderer.build_ray_map()?;
        }
        Ok(renderer)
    }

    /// Fills the fisheye ray map: [`ray_from_pixel`] of every sub-sample (a 1-D inversion of
    /// θ_d(θ), exact to f64), NaN beyond `max_theta` radians from the axis, and the per-pixel
    /// coverage of the field.
    fn build_fisheye_map(&mut self, max_theta: f64) -> Result<(), SimError> {
        let (w, h) = (self.size.width as usize, self.size.height as usize);
        let ss = self.supersampling as usize;
        let per_pixel = ss * ss;
        let camera = self.camera;
        let offsets = self.offsets();
        let mut rays = vec![[0f32; 3]; w * h * per_pixel];
        let mut coverage = vec![0f32; w * h];
        rays.par_chunks_mut(w * per_pixel)
            .zip(coverage.par_chunks_mut(w))
            .enumerate()
            .for_each(|(y, (row, cov))| {
                for (x, (pixel, c)) in row.chunks_mut(per_pixel).zip(cov.iter_mut()).enumerate() {
                    let mut inside = 0usize;
                    let mut slots = pixel.iter_mut();
                    for oy in &offsets {
                        for ox in &offsets {
                            let target = Vector2::new(x as f64 + ox, y as f64 + oy);
                            let ray = ray_from_pixel(&camera, target)
                                .ok()
                                .filter(|r| r.x.hypot(r.y).atan2(r.z) <= max_theta);
                            if let Some(slot) = slots.next() {
                                *slot = match ray {
                                    Some(r) => {
                                        inside += 1;
                                        [r.x as f32, r.y as f32, r.z as f32]
                                    }
                                    None => [f32::NAN; 3],
                                };
                            }
                        }
                    }
                    *c = (inside as f64 / per_pixel as f64) as f32;
                }
            });
        let full = coverage.iter().all(|&c| c == 1.0);
        self.unmapped = coverage
            .iter()
            .map(|&c| per_pixel as u64 - (f64::from(c) * per_pixel as f64).round() as u64)
            .sum();
        self.fisheye = Some(FisheyeMap {
            rays,
            coverage: (!full).then_some(coverage),
            max_theta,
        });
        Ok(())
    }

    /// Fills the ray map. The distortion is inverted exactly ([`UndistortMode::accurate`])
    /// only on a coarse grid of nodes every [`RAY_GRID_PX`] pixels; each sub-sample starts
    /// from the bilinear interpolation of its cell's nodes and takes Newton steps on the
    /// forward model with the cell's finite-difference Jacobian until it reprojects within
    /// [`RAY_TOLERANCE_PX`]. A sub-sample that does not get there (a cell touching a node the
    /// lens cannot invert) is solved on its own with the accurate mode, and flagged NaN if
    /// that fails too.
    fn build_ray_map(&mut self) -> Result<(), SimError> {
        let (w, h) = (self.size.width as usize, self.size.height as usize);
        let ss = self.supersampling as usize;
        let g = RAY_GRID_PX as f64;
        // Nodes at pixel coordinates (−0.5 + i·g, −0.5 + j·g), covering every sub-sample.
        let (nx, ny) = (w.div_ceil(RAY_GRID_PX) + 1, h.div_ceil(RAY_GRID_PX) + 1);
        let node_pixels: Vec<Vector2<f64>> = (0..ny)
            .flat_map(|j| {
                (0..nx).map(move |i| Vector2::new(i as f64 * g - 0.5, j as f64 * g - 0.5))
            })
            .collect();
        let camera = self.camera;
        let nodes: Vec<Option<Vector2<f64>>> =
            undistort_points(&camera, &node_pixels, UndistortMode::accurate())?
                .into_iter()
                .map(|s| s.converged.then_some(s.normalized))
                .collect();
        let per_row = w * ss * ss;
        let mut deltas = vec![[0f32; 2]; h * per_row];
        let offsets = self.offsets();
        let unmapped: Result<Vec<u64>, CameraError> = deltas
            .par_chunks_mut(per_row)
            .enumerate()
            .map(|(y, row)| {
                let mut bad = 0;
                let mut slots = row.iter_mut();
                for x in 0..w {
                    for oy in &offsets {
                        for ox in &offsets {
                            let target = Vector2::new(x as f64 + ox, y as f64 + oy);
                            let solved = match solve_from_grid(&camera, &nodes, nx, ny, target) {
                                Some(n) => Some(n),
                                None => {
                                    let s = undistort_point(
                                        &camera,
                                        target,
                                        UndistortMode::accurate(),
                                    )?;
                                    s.converged.then_some(s.normalized)
                                }
                            };
                            let slot = slots.next().ok_or(CameraError::BadParameter {
                                name: "ray map row",
                                value: per_row as f64,
                                requirement: "as long as the sub-samples of one row",
                            })?;
                            *slot = match solved {
                                Some(n) => {
                                    let d = n - camera.intrinsics.normalized_from_pixel(target);
                                    [d.x as f32, d.y as f32]
                                }
                                None => {
                                    bad += 1;
                                    [f32::NAN; 2]
                                }
                            };
                        }
                    }
                }
                Ok(bad)
            })
            .collect();
        self.unmapped = unmapped?.iter().sum();
        self.deltas = Some(deltas);
        Ok(())
    }

    /// Sub-sample offsets from the pixel centre along one axis, pixels.
    fn offsets(&self) -> Vec<f64> {
        let s = f64::from(self.supersampling);
        (0..self.supersampling)
            .map(|i| (f64::from(i) + 0.5) / s - 0.5)
            .collect()
    }

    /// The camera.
    pub fn camera(&self) -> &CameraModel {
        &self.camera
    }

    /// The image size, pixels.
    pub fn size(&self) -> ImageSize {
        self.size
    }

    /// Sub-samples per pixel side.
    pub fn supersampling(&self) -> u32 {
        self.supersampling
    }

    /// Sub-samples where the distortion could not be inverted (they see the background's
    /// `outside` reflectance). 0 for any well-behaved calibration. For a fisheye camera: the
    /// sub-samples beyond the lens's field (black).
    pub fn unmapped_samples(&self) -> u64 {
        self.unmapped
    }

    /// Fisheye: the half-angle of the rendered field from the optical axis, radians (the
    /// field stop, or the model's field); `None` for a standard camera.
    pub fn field_max_theta(&self) -> Option<f64> {
        self.fisheye.as_ref().map(|f| f.max_theta)
    }

    /// The ground truth of `scene` without rendering it.
    ///
    /// # Errors
    /// An invalid marker ([`SimError::BadParameter`], [`SimError::BorderTooThin`]) or a
    /// projection that fails for another reason than depth.
    pub fn truth(&self, scene: &Scene) -> Result<Vec<MarkerTruth>, SimError> {
        scene
            .markers
            .iter()
            .map(|m| self.marker_truth(m, false))
            .collect()
    }

    fn marker_truth(&self, m: &PlacedMarker, occluded: bool) -> Result<MarkerTruth, SimError> {
        m.validate()?;
        let (rvec, tvec) = m.T_cam_marker.to_rvec_tvec();
        let project = |pts: &[Vector3<f64>]| match project_points(&self.camera, &rvec, &tvec, pts) {
            Ok(p) => Ok(Some(p)),
            Err(CameraError::PointBehindCamera { .. } | CameraError::PointOutsideField { .. }) => {
                Ok(None)
            }
            Err(e) => Err(SimError::from(e)),
        };
        let corners = project(&m.object_corners())?
            .map(|p| [0, 1, 2, 3].map(|i| Point2::new(p[i].x, p[i].y)));
        let centre = project(&[Vector3::zeros()])?.map(|p| Point2::new(p[0].x, p[0].y));
        let (_, _, _, _, nt) = plane_frame(&m.T_cam_marker);
        let (w, h) = (f64::from(self.size.width), f64::from(self.size.height));
        let outside_field = self.fisheye.as_ref().is_some_and(|f| {
            m.object_corners().iter().any(|c| {
                let p = m.T_cam_marker.apply(c);
                let theta = p.x.hypot(p.y).atan2(p.z);
                theta.is_nan() || theta > f.max_theta
            })
        });
        let visibility = match corners {
            None if outside_field => Visibility::OutsideField,
            None => Visibility::BehindCamera,
            Some(_) if nt >= 0.0 => Visibility::BackFacing,
            Some(_) if outside_field => Visibility::OutsideField,
            Some(c)
                if !c
                    .iter()
                    .all(|p| p.x >= -0.5 && p.x <= w - 0.5 && p.y >= -0.5 && p.y <= h - 0.5) =>
            {
                Visibility::PartlyOutside
            }
            Some(_) if occluded => Visibility::Occluded,
            Some(_) => Visibility::Visible,
        };
        Ok(MarkerTruth {
            id: m.id,
            corners,
            centre,
            visibility,
        })
    }

    fn caster(&self, m: &PlacedMarker) -> Result<Option<MarkerCaster>, SimError> {
        m.validate()?;
        let (ax, ay, n, b, nt) = plane_frame(&m.T_cam_marker);
        if nt >= 0.0 {
            return Ok(None);
        }
        let cells = m.cells() as i64;
        let cell_m = m.side_m / cells as f64;
        let half = 0.5 * m.side_m;
        let outer = half + f64::from(m.margin_cells) * cell_m;
        // Image bound from the projected outline of the drawn area.
        let (rvec, tvec) = m.T_cam_marker.to_rvec_tvec();
        let projector = Projector::new(&self.camera, &rvec, &tvec)?;
        let k = BOUND_POINTS_PER_SIDE;
        let outline = (0..4).flat_map(|side| {
            (0..k).map(move |i| {
                let t = -outer + 2.0 * outer * i as f64 / k as f64;
                match side {
                    0 => Vector3::new(t, outer, 0.0),
                    1 => Vector3::new(outer, -t, 0.0),
                    2 => Vector3::new(-t, -outer, 0.0),
                    _ => Vector3::new(-outer, t, 0.0),
                }
            })
        });
        let (x_range, y_range) = self.image_bound(&projector, outline);
        Ok(Some(MarkerCaster {
            ax,
            ay,
            n,
            b,
            nt,
            half,
            inv_cell_m: 1.0 / cell_m,
            cells,
            margin: i64::from(m.margin_cells),
            border: i64::from(m.border_bits),
            bits: m.bits,
            x_range,
            y_range,
        }))
    }

    /// The padded pixel bounds (inclusive x and y ranges, clamped to `[-1, size]`) of the
    /// projections of `points` (object frame of `projector`); the whole image when one of
    /// them cannot be projected (behind the camera).
    fn image_bound(
        &self,
        projector: &Projector,
        points: impl Iterator<Item = Vector3<f64>>,
    ) -> ((i64, i64), (i64, i64)) {
        let (w, h) = (i64::from(self.size.width), i64::from(self.size.height));
        let mut lo = Vector2::new(f64::INFINITY, f64::INFINITY);
        let mut hi = -lo;
        for p in points {
            match projector.project(0, &p) {
                Ok(px) => {
                    lo = lo.inf(&px);
                    hi = hi.sup(&px);
                }
                Err(_) => return ((0, w - 1), (0, h - 1)),
            }
        }
        let clamp_range = |a: f64, b: f64, n: i64| -> (i64, i64) {
            let a = (a - BOUND_PAD_PX).floor().max(-1.0).min(n as f64) as i64;
            let b = (b + BOUND_PAD_PX).ceil().max(-1.0).min(n as f64) as i64;
            (a, b)
        };
        (clamp_range(lo.x, hi.x, w), clamp_range(lo.y, hi.y, h))
    }

    fn block_caster(&self, block: &Block) -> Result<Option<BlockCaster>, SimError> {
        block.validate()?;
        let r = block.T_cam_block.rotation_matrix();
        let t = block.T_cam_block.translation();
        let corners = block.corners();
        // Rays only see depths z > 0 (but a fisheye's may look past 90°): a box with every
        // corner at z ≤ 0 cannot be hit.
        let behind_seen = self
            .field_max_theta()
            .is_some_and(|m| m > std::f64::consts::FRAC_PI_2);
        if !behind_seen && corners.iter().all(|c| (r * c + t).z <= 0.0) {
            return Ok(None);
        }
        let (rvec, tvec) = block.T_cam_block.to_rvec_tvec();
        let projector = Projector::new(&self.camera, &rvec, &tvec)?;
        // The 12 edges join corners that differ in one bit.
        let edges: Vec<(Vector3<f64>, Vector3<f64>)> = (0..8)
            .flat_map(|i| [1, 2, 4].map(move |bit| (i, i | bit)))
            .filter(|&(i, j)| i != j)
            .map(|(i, j)| (corners[i], corners[j]))
            .collect();
        let mut points = Vec::new();
        for (a, b) in edges {
            let n = match (projector.project(0, &a), projector.project(0, &b)) {
                (Ok(pa), Ok(pb)) => ((pa - pb).norm() / BLOCK_EDGE_STEP_PX)
                    .ceil()
                    .clamp(BOUND_POINTS_PER_SIDE as f64, MAX_BLOCK_EDGE_POINTS as f64)
                    as usize,
                // A corner behind the camera: image_bound falls back to the whole image.
                _ => 1,
            };
            points.extend((0..=n).map(|s| a + (b - a) * (s as f64 / n as f64)));
        }
        let (x_range, y_range) = self.image_bound(&projector, points.into_iter());
        let rt = r.transpose();
        Ok(Some(BlockCaster {
            ax: r.column(0).into_owned(),
            ay: r.column(1).into_owned(),
            az: r.column(2).into_owned(),
            origin: -(rt * t),
            lo: Vector3::new(-0.5 * block.length_m, -0.5 * block.width_m, 0.0),
            hi: Vector3::new(0.5 * block.length_m, 0.5 * block.width_m, block.height_m),
            top: block.reflectance,
            side: block.reflectance * block.side_shade,
            x_range,
            y_range,
        }))
    }

    /// Renders `scene`.
    ///
    /// # Errors
    /// Invalid scene parameters ([`SimError::BadParameter`] naming the field, texture limits)
    /// or invalid markers or blocks.
    pub fn render(&self, scene: &Scene) -> Result<RenderedScene, SimError> {
        self.check_finish(scene)?;
        let plane = self.plane_caster(&scene.background)?;
        let (radiance, occluded) = self.radiance(scene, &plane)?;
        let truth = self.truths(scene, &occluded)?;
        let lit = self.light_and_blur(radiance, &scene.lighting, scene.blur_sigma_px);
        let image = self.quantise(scene, |y| RowSource::Whole(&lit[y * self.width()..]))?;
        Ok(RenderedScene { image, truth })
    }

    /// The radiance of `scene` before lighting, blur and noise: build it once for the parts
    /// of a sequence that do not move (the floor, floor markers, walls) and render each frame
    /// with [`Renderer::render_over`]. The cache also keeps the scene lit and blurred with its
    /// own lighting and blur, so that frames with the same ones only light and blur the
    /// pixels near the moving objects.
    ///
    /// # Errors
    /// As [`Renderer::render`] (except that invalid lighting or blur is only reported by the
    /// renders that use it).
    pub fn cache(&self, scene: &Scene) -> Result<RadianceCache, SimError> {
        let plane = self.plane_caster(&scene.background)?;
        let (radiance, occluded) = self.radiance(scene, &plane)?;
        let lit = self.check_finish(scene).is_ok().then(|| LitImage {
            lighting: scene.lighting,
            blur_sigma_px: scene.blur_sigma_px,
            values: self.light_and_blur(radiance.clone(), &scene.lighting, scene.blur_sigma_px),
        });
        Ok(RadianceCache {
            radiance,
            background: scene.background.clone(),
            markers: scene.markers.clone(),
            blocks: scene.blocks.clone(),
            occluded,
            plane,
            lit,
        })
    }

    /// The radiance image of `scene` and which markers something nearer covers.
    fn radiance(
        &self,
        scene: &Scene,
        plane: &PlaneCaster,
    ) -> Result<(Vec<f32>, Vec<bool>), SimError> {
        let casters = self.casters(&scene.markers)?;
        let blocks = self.block_casters(&scene.blocks)?;
        let (w, h) = (self.size.width as usize, self.size.height as usize);
        let mut radiance = vec![0f32; w * h];
        let occluded_rows: Vec<Vec<usize>> = radiance
            .par_chunks_mut(w)
            .enumerate()
            .map(|(y, row)| self.render_span(y, 0, w, row, &casters, &blocks, plane))
            .collect();
        let mut occluded = vec![false; scene.markers.len()];
        for i in occluded_rows.into_iter().flatten() {
            occluded[i] = true;
        }
        Ok((radiance, occluded))
    }

    /// Renders `scene`, whose background equals the cache's, whose markers start with the
    /// cache's markers and whose blocks start with the cache's blocks; only the pixels the
    /// other (moving) markers and blocks may cover are cast again. When the scene's lighting
    /// and blur are the cached scene's, only the pixels within the blur radius of those are
    /// lit and blurred again (the others reuse the cached lit image); otherwise the whole
    /// frame is. The image and truth are the ones [`Renderer::render`] gives for `scene`
    /// (the same pixels: each is computed by the same code, in the same order); a cached
    /// marker that a moving object covers is reported [`Visibility::Occluded`].
    ///
    /// # Errors
    /// [`SimError::CacheMismatch`] when the scene does not extend the cached one, and
    /// [`Renderer::render`]'s errors.
    pub fn render_over(
        &self,
        cache: &RadianceCache,
        scene: &Scene,
    ) -> Result<RenderedScene, SimError> {
        self.check_finish(scene)?;
        let (n_markers, n_blocks) = (cache.markers.len(), cache.blocks.len());
        if scene.background != cache.background
            || scene.markers.len() < n_markers
            || scene.markers[..n_markers] != cache.markers[..]
            || scene.blocks.len() < n_blocks
            || scene.blocks[..n_blocks] != cache.blocks[..]
        {
            return Err(SimError::CacheMismatch);
        }
        let casters = self.casters(&scene.markers)?;
        let blocks = self.block_casters(&scene.blocks)?;
        // Same background: its compiled texture is the cache's.
        let plane = &cache.plane;
        let (w, h) = (self.size.width as usize, self.size.height as usize);
        // The image bounds of the moving objects: the only pixels whose radiance changes.
        let moving: Vec<Rect> = casters[n_markers..]
            .iter()
            .flatten()
            .map(|c| (c.x_range, c.y_range))
            .chain(
                blocks[n_blocks..]
                    .iter()
                    .flatten()
                    .map(|b| (b.x_range, b.y_range)),
            )
            .filter_map(|(xr, yr)| Rect::clipped(xr, yr, w, h))
            .collect();
        let ctx = CastContext {
            moving: &moving,
            markers: &casters,
            blocks: &blocks,
            plane,
        };
        let mut occluded = cache.occluded.clone();
        occluded.resize(scene.markers.len(), false);
        let lit = cache
            .lit
            .as_ref()
            .filter(|l| l.lighting == scene.lighting && l.blur_sigma_px == scene.blur_sigma_px);
        let Some(lit) = lit else {
            // Other lighting or blur: cast the moving objects into a copy of the radiance and
            // light, blur and quantise the whole frame.
            let mut radiance = cache.radiance.clone();
            let hidden: Vec<Vec<usize>> = radiance
                .par_chunks_mut(w)
                .enumerate()
                .map(|(y, row)| self.render_moving(y, 0, row, &ctx))
                .collect();
            for i in hidden.into_iter().flatten() {
                occluded[i] = true;
            }
            let truth = self.truths(scene, &occluded)?;
            let lit = self.light_and_blur(radiance, &scene.lighting, scene.blur_sigma_px);
            let image = self.quantise(scene, |y| RowSource::Whole(&lit[y * w..]))?;
            return Ok(RenderedScene { image, truth });
        };
        // A pixel's blurred value depends on the radiance up to the kernel radius away, so
        // the pixels to recompute are the moving bounds grown by it.
        let radius = blur_radius(scene.blur_sigma_px);
        let groups = merge_rects(moving.iter().map(|r| r.dilated(radius, w, h)).collect());
        let mut patches = Vec::with_capacity(groups.len());
        for rect in groups {
            let (patch, hidden) = self.patch(rect, radius, cache, scene, &ctx);
            for i in hidden {
                occluded[i] = true;
            }
            patches.push(patch);
        }
        let truth = self.truths(scene, &occluded)?;
        let cached = &lit.values;
        let image = self.quantise(scene, |y| {
            let row = &cached[y * w..(y + 1) * w];
            let here: Vec<&Patch> = patches.iter().filter(|p| p.rect.has_row(y)).collect();
            if here.is_empty() {
                RowSource::Whole(row)
            } else {
                let mut owned = row.to_vec();
                for p in here {
                    let pw = p.rect.width();
                    let start = (y - p.rect.y0) * pw;
                    owned[p.rect.x0..p.rect.x1].copy_from_slice(&p.values[start..start + pw]);
                }
                RowSource::Owned(owned)
            }
        })?;
        Ok(RenderedScene { image, truth })
    }

    /// The lit and blurred values of `rect` (a group of moving bounds grown by the blur
    /// `radius`) and the markers found covered there: the radiance within `radius` of it is
    /// copied from the cache, the moving bounds cast again, lit, and blurred exactly as
    /// [`gaussian_blur`] does for the whole image.
    fn patch(
        &self,
        rect: Rect,
        radius: usize,
        cache: &RadianceCache,
        scene: &Scene,
        ctx: &CastContext,
    ) -> (Patch, Vec<usize>) {
        let (w, h) = (self.size.width as usize, self.size.height as usize);
        let outer = rect.dilated(radius, w, h);
        let ow = outer.width();
        let mut radiance = vec![0f32; ow * outer.height()];
        let hidden: Vec<usize> = radiance
            .par_chunks_mut(ow)
            .enumerate()
            .flat_map_iter(|(j, row)| {
                let y = outer.y0 + j;
                row.copy_from_slice(&cache.radiance[y * w + outer.x0..y * w + outer.x1]);
                let hidden = self.render_moving(y, outer.x0, row, ctx);
                self.light_row(row, y, outer.x0, &scene.lighting);
                hidden
            })
            .collect();
        let values = if radius == 0 {
            radiance
        } else {
            let kernel = blur_kernel(scene.blur_sigma_px);
            let rw = rect.width();
            // Horizontal pass over the rows within the radius of `rect`, its columns only.
            let mut tmp = vec![0f32; rw * outer.height()];
            tmp.par_chunks_mut(rw)
                .zip(radiance.par_chunks(ow))
                .for_each(|(out, inp)| {
                    for (o, x) in out.iter_mut().zip(rect.x0..rect.x1) {
                        let mut acc = 0f32;
                        for (k, &wk) in kernel.iter().enumerate() {
                            let sx = (x + k).saturating_sub(radius).min(w - 1);
                            acc += wk * inp[sx - outer.x0];
                        }
                        *o = acc;
                    }
                });
            // Vertical pass over `rect`.
            let mut values = vec![0f32; rw * rect.height()];
            values.par_chunks_mut(rw).enumerate().for_each(|(j, out)| {
                let y = rect.y0 + j;
                out.iter_mut().for_each(|o| *o = 0.0);
                for (k, &wk) in kernel.iter().enumerate() {
                    let sy = (y + k).saturating_sub(radius).min(h - 1) - outer.y0;
                    let line = &tmp[sy * rw..(sy + 1) * rw];
                    for (o, &v) in out.iter_mut().zip(line) {
                        *o += wk * v;
                    }
                }
            });
            values
        };
        (Patch { rect, values }, hidden)
    }

    /// Casts the moving bounds of `ctx` that cross row `y` into `row`, which holds the pixels
    /// `x0..x0 + row.len()` of that row; returns the markers found covered.
    fn render_moving(&self, y: usize, x0: usize, row: &mut [f32], ctx: &CastContext) -> Vec<usize> {
        let x1 = x0 + row.len();
        let mut spans: Vec<(usize, usize)> = ctx
            .moving
            .iter()
            .filter(|r| r.has_row(y))
            .map(|r| (r.x0.max(x0), r.x1.min(x1)))
            .filter(|(lo, hi)| lo < hi)
            .collect();
        spans.sort_unstable();
        let mut merged: Vec<(usize, usize)> = Vec::with_capacity(spans.len());
        for (lo, hi) in spans {
            match merged.last_mut() {
                Some(last) if lo <= last.1 => last.1 = last.1.max(hi),
                _ => merged.push((lo, hi)),
            }
        }
        let mut hidden = Vec::new();
        for (lo, hi) in merged {
            hidden.extend(self.render_span(
                y,
                lo,
                hi,
                &mut row[lo - x0..hi - x0],
                ctx.markers,
                ctx.blocks,
                ctx.plane,
            ));
        }
        hidden
    }

    fn width(&self) -> usize {
        self.size.width as usize
    }

    fn check_finish(&self, scene: &Scene) -> Result<(), SimError> {
        non_negative("blur_sigma_px", scene.blur_sigma_px)?;
        if scene.blur_sigma_px > MAX_BLUR_SIGMA_PX {
            return Err(SimError::BadParameter {
                name: "blur_sigma_px",
                value: scene.blur_sigma_px,
                requirement: "at most 64 pixels",
            });
        }
        non_negative("noise_sigma", scene.noise_sigma)?;
        scene.lighting.validate()
    }

    fn casters(&self, markers: &[PlacedMarker]) -> Result<Vec<Option<MarkerCaster>>, SimError> {
        markers.iter().map(|m| self.caster(m)).collect()
    }

    fn block_casters(&self, blocks: &[Block]) -> Result<Vec<Option<BlockCaster>>, SimError> {
        blocks.iter().map(|b| self.block_caster(b)).collect()
    }

    fn plane_caster(&self, background: &Background) -> Result<PlaneCaster, SimError> {
        reflectance("background outside", background.outside)?;
        let (ax, ay, n, b, nt) = plane_frame(&background.T_cam_plane);
        let texture = background.texture.compile()?;
        Ok(PlaneCaster {
            ax,
            ay,
            n,
            b,
            nt,
            finest_feature_m: texture.finest_feature_m(),
            texture,
            outside: background.outside,
        })
    }

    /// The truth of every marker of `scene`, `occluded` as rendered.
    fn truths(&self, scene: &Scene, occluded: &[bool]) -> Result<Vec<MarkerTruth>, SimError> {
        scene
            .markers
            .iter()
            .zip(occluded)
            .map(|(m, &o)| self.marker_truth(m, o))
            .collect()
    }

    /// Lighting and blur of a whole radiance image.
    fn light_and_blur(&self, mut radiance: Vec<f32>, lighting: &Lighting, sigma: f64) -> Vec<f32> {
        let (w, h) = (self.size.width as usize, self.size.height as usize);
        radiance
            .par_chunks_mut(w)
            .enumerate()
            .for_each(|(y, row)| self.light_row(row, y, 0, lighting));
        if sigma > 0.0 {
            gaussian_blur(&mut radiance, w, h, sigma);
        }
        radiance
    }

    /// Noise and quantisation: row `y` of the output from the lit values `source(y)` gives.
    fn quantise<'a>(
        &self,
        scene: &Scene,
        source: impl Fn(usize) -> RowSource<'a> + Sync,
    ) -> Result<GrayImage, SimError> {
        let w = self.size.width as usize;
        let h = self.size.height as usize;
        let mut data = vec![0u8; w * h];
        data.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
            let src = source(y);
            let inp = match &src {
                RowSource::Whole(r) => &r[..w],
                RowSource::Owned(v) => &v[..],
            };
            quantise_row(out, inp, scene.noise_sigma, scene.seed, y);
        });
        GrayImage::from_raw(self.size.width, self.size.height, data).ok_or(SimError::Camera(
            CameraError::EmptyImageSize {
                width: self.size.width,
                height: self.size.height,
            },
        ))
    }

    /// Mean reflectance of the pixels `x0..x1` of row `y` (`span` holds exactly those);
    /// returns the markers found hidden behind a nearer marker or block.
    #[allow(clippy::too_many_arguments)]
    fn render_span(
        &self,
        y: usize,
        x0: usize,
        x1: usize,
        span: &mut [f32],
        casters: &[Option<MarkerCaster>],
        blocks: &[Option<BlockCaster>],
        plane: &PlaneCaster,
    ) -> Vec<usize> {
        let ss = self.supersampling as usize;
        let offsets = self.offsets();
        let k = &self.camera.intrinsics;
        let (inv_fx, inv_fy) = (1.0 / k.fx, 1.0 / k.fy);
        let inv = 1.0 / (ss * ss) as f64;
        let yi = y as i64;
        let row_markers: Vec<(usize, &MarkerCaster)> = casters
            .iter()
            .enumerate()
            .filter_map(|(i, c)| c.as_ref().map(|c| (i, c)))
            .filter(|(_, c)| yi >= c.y_range.0 && yi <= c.y_range.1)
            .collect();
        let row_blocks: Vec<&BlockCaster> = blocks
            .iter()
            .flatten()
            .filter(|b| yi >= b.y_range.0 && yi <= b.y_range.1)
            .collect();
        let mut occluded = vec![false; casters.len()];
        let mut here: Vec<(usize, &MarkerCaster)> = Vec::with_capacity(row_markers.len());
        let mut here_blocks: Vec<&BlockCaster> = Vec::with_capacity(row_blocks.len());
        let mut rays: Vec<Option<Vector3<f64>>> = Vec::with_capacity(ss * ss);
        let unmapped_value = if self.fisheye.is_some() {
            0.0
        } else {
            plane.outside
        };
        let w = self.size.width as usize;
        debug_assert_eq!(span.len(), x1 - x0);
        for (x, out) in (x0..x1).zip(span.iter_mut()) {
            let xi = x as i64;
            here.clear();
            here.extend(
                row_markers
                    .iter()
                    .filter(|(_, c)| xi >= c.x_range.0 && xi <= c.x_range.1),
            );
            here_blocks.clear();
            here_blocks.extend(
                row_blocks
                    .iter()
                    .filter(|b| xi >= b.x_range.0 && xi <= b.x_range.1),
            );
            let base = (y * w + x) * ss * ss;
            rays.clear();
            let mut mapped = true;
            if let Some(f) = &self.fisheye {
                for &[rx, ry, rz] in &f.rays[base..base + ss * ss] {
                    let ray = (!rx.is_nan())
                        .then(|| Vector3::new(f64::from(rx), f64::from(ry), f64::from(rz)));
                    mapped &= ray.is_some();
                    rays.push(ray);
                }
            } else {
                for (j, oy) in offsets.iter().enumerate() {
                    let yn = (y as f64 + oy - k.cy) * inv_fy;
                    for (i, ox) in offsets.iter().enumerate() {
                        let xn = (x as f64 + ox - k.cx - k.skew * yn) * inv_fx;
                        let ray = match &self.deltas {
                            None => Some(Vector3::new(xn, yn, 1.0)),
                            Some(d) => {
                                let [dx, dy] = d[base + j * ss + i];
                                (!dx.is_nan()).then(|| {
                                    Vector3::new(xn + f64::from(dx), yn + f64::from(dy), 1.0)
                                })
                            }
                        };
                        mapped &= ray.is_some();
                        rays.push(ray);
                    }
                }
            }
            // Fast path: a pixel that only sees a texture smooth at its scale is sampled once,
            // at the mean ray (the box average differs from it by a small fraction of the
            // finest feature's contrast).
            if here.is_empty() && here_blocks.is_empty() && mapped && ss > 1 {
                if let Some(value) = plane.smooth_sample(&rays, ss) {
                    *out = value as f32;
                    continue;
                }
            }
            let mut sum = 0.0;
            for ray in &rays {
                let Some(r) = ray else {
                    // Beyond a fisheye's field no light arrives; elsewhere the lens model
                    // could not be inverted.
                    sum += unmapped_value;
                    continue;
                };
                let mut best: Option<(f64, f64, usize)> = None;
                for &(index, c) in &here {
                    if let Some((depth, value)) = c.hit(r) {
                        match best {
                            Some((d, _, _)) if d <= depth => occluded[index] = true,
                            Some((_, _, nearer_before)) => {
                                occluded[nearer_before] = true;
                                best = Some((depth, value, index));
                            }
                            None => best = Some((depth, value, index)),
                        }
                    }
                }
                let mut nearest_block: Option<(f64, f64)> = None;
                for b in &here_blocks {
                    if let Some((depth, value)) = b.hit(r) {
                        if nearest_block.is_none_or(|(d, _)| depth < d) {
                            nearest_block = Some((depth, value));
                        }
                    }
                }
                sum += match (best, nearest_block) {
                    (Some((md, mv, mi)), Some((bd, bv))) => {
                        if md <= bd * (1.0 + SAME_SURFACE_REL) {
                            mv
                        } else {
                            occluded[mi] = true;
                            bv
                        }
                    }
                    (Some((_, mv, _)), None) => mv,
                    (None, Some((_, bv))) => bv,
                    (None, None) => plane.sample(r),
                };
            }
            *out = (sum * inv) as f32;
        }
        occluded
            .iter()
            .enumerate()
            .filter_map(|(i, &o)| o.then_some(i))
            .collect()
    }

    /// Lighting of the pixels `x0..x0 + row.len()` of row `y` (reflectance → grey, in place).
    fn light_row(&self, row: &mut [f32], y: usize, x0: usize, lighting: &Lighting) {
        let (w, h) = (self.size.width as usize, self.size.height as usize);
        let centre = Vector2::new((w as f64 - 1.0) * 0.5, (h as f64 - 1.0) * 0.5);
        let half_diag = (0.5 * (w as f64).hypot(h as f64)).max(1.0);
        let l = *lighting;
        // A fisheye's pixels on and beyond the image circle: only the sub-samples inside it
        // receive light, so only they add the black level.
        let coverage = self
            .fisheye
            .as_ref()
            .and_then(|f| f.coverage.as_ref())
            .map(|c| &c[y * w + x0..y * w + x0 + row.len()]);
        for (i, (x, v)) in (x0..).zip(row.iter_mut()).enumerate() {
            let d = (Vector2::new(x as f64, y as f64) - centre) / half_diag;
            let gain = (1.0 + l.gradient.dot(&d)).max(0.0)
                * (1.0 - l.vignetting * d.norm_squared()).max(0.0);
            let grey = match coverage {
                None => l.black_level + (l.white_level - l.black_level) * f64::from(*v),
                Some(c) => {
                    f64::from(c[i]) * l.black_level
                        + (l.white_level - l.black_level) * f64::from(*v)
                }
            };
            *v = (gain * grey) as f32;
        }
    }
}

/// What [`Renderer::render_over`] casts again: the moving bounds and every caster.
struct CastContext<'a> {
    moving: &'a [Rect],
    markers: &'a [Option<MarkerCaster>],
    blocks: &'a [Option<BlockCaster>],
    plane: &'a PlaneCaster,
}

/// One row of lit values for the quantiser: borrowed (from the image's start at that row)
/// or assembled.
enum RowSource<'a> {
    Whole(&'a [f32]),
    Owned(Vec<f32>),
}

/// Adds the noise of row `y` (its own random stream of `seed`: a Box–Muller pair per two
/// pixels) to the lit values `inp` and rounds them into `out`.
///
/// Bit-identical to rounding `v + noise_sigma · n` with `n` from [`SimRng::gaussian_pair`],
/// but faster: the pair is first evaluated with polynomials ([`gaussian_pair_fast`], within
/// [`FAST_NORMAL_TOL`] of the library functions), and only a pair whose sum lands within a
/// safe margin of a rounding boundary (k + ½) is evaluated again exactly (a few per
/// million). Rounding is [`quantise`], the exact equivalent of `round().clamp(0, 255)`.
fn quantise_row(out: &mut [u8], inp: &[f32], noise_sigma: f64, seed: u64, y: usize) {
    if noise_sigma > 0.0 {
        let mut rng = SimRng::stream(seed, y as u64);
        let mut u = [[0f64; NOISE_BLOCK]; 2];
        let mut noise = [0f64; 2 * NOISE_BLOCK];
        let mut clear = [false; 2 * NOISE_BLOCK];
        for (out, inp) in out
            .chunks_mut(2 * NOISE_BLOCK)
            .zip(inp.chunks(2 * NOISE_BLOCK))
        {
            // The two uniforms of SimRng::gaussian_pair per pair, drawn in its order; a short
            // last block leaves stale uniforms at its end, evaluated and ignored.
            let [u1, u2] = &mut u;
            for (u1, u2) in u1.iter_mut().zip(u2.iter_mut()).take(inp.len().div_ceil(2)) {
                *u1 = 1.0 - rng.uniform();
                *u2 = rng.uniform();
            }
            if !noise_block(&u, &mut noise, out, inp, noise_sigma, &mut clear) {
                for (i, (o, v)) in out.chunks_mut(2).zip(inp.chunks(2)).enumerate() {
                    if !(clear[2 * i] && (v.len() < 2 || clear[2 * i + 1])) {
                        quantise_pair_exact(o, v, noise_sigma, u[0][i], u[1][i]);
                    }
                }
            }
        }
    } else {
        for (o, &v) in out.iter_mut().zip(inp) {
            *o = quantise(f64::from(v));
        }
    }
}

/// Box–Muller pairs evaluated per block by [`quantise_row`]: the uniforms are drawn first (in
/// the random stream's order), then the pairs in a branch-free loop the compiler vectorizes.
const NOISE_BLOCK: usize = 64;

overcam::simd::twin! {
    /// One block of [`quantise_row`]: the fast normals of the uniforms `u` (interleaved into
    /// `noise`), then `out[j]` = the rounding of `inp[j] + noise_sigma · noise[j]` and
    /// `clear[j]` whether that rounding is certain (see [`quantise_checked`]). Returns whether
    /// every one is. With AVX2 + FMA (the same operations, 4 lanes) when the CPU has them.
    fn noise_block(
        u: &[[f64; NOISE_BLOCK]; 2],
        noise: &mut [f64; 2 * NOISE_BLOCK],
        out: &mut [u8],
        inp: &[f32],
        noise_sigma: f64,
        clear: &mut [bool; 2 * NOISE_BLOCK],
    ) -> bool {
        noise_block_generic(u, noise, out, inp, noise_sigma, clear)
    }
}

/// [`noise_block`] in branch-free loops the compiler vectorizes.
#[inline(always)]
fn noise_block_generic(
    u: &[[f64; NOISE_BLOCK]; 2],
    noise: &mut [f64; 2 * NOISE_BLOCK],
    out: &mut [u8],
    inp: &[f32],
    noise_sigma: f64,
    clear: &mut [bool; 2 * NOISE_BLOCK],
) -> bool {
    for (n, (&u1, &u2)) in noise.chunks_exact_mut(2).zip(u[0].iter().zip(&u[1])) {
        (n[0], n[1]) = gaussian_pair_fast(u1, u2);
    }
    let mut all = true;
    for (((o, &v), &n), c) in out
        .iter_mut()
        .zip(inp)
        .zip(noise.iter())
        .zip(clear.iter_mut())
    {
        let (q, ok) = quantise_checked(f64::from(v) + noise_sigma * n, noise_sigma);
        *o = q;
        *c = ok;
        all &= ok;
    }
    all
}

/// The rounding of a pair of noisy values with the library's `ln` and `sin_cos`. Kept out
/// of line: the compiler may otherwise evaluate those pure functions for every pair.
#[cold]
#[inline(never)]
fn quantise_pair_exact(out: &mut [u8], inp: &[f32], noise_sigma: f64, u1: f64, u2: f64) {
    let (n0, n1) = gaussian_pair_exact(u1, u2);
    for ((o, &v), n) in out.iter_mut().zip(inp).zip([n0, n1]) {
        *o = quantise(f64::from(v) + noise_sigma * n);
    }
}

/// `v.round().clamp(0.0, 255.0) as u8` without the library call `round` is on baseline
/// x86-64: for v ≥ ½, `v + ½` is exact or rounds without crossing an integer, so its
/// truncation is `round(v)` (half away from zero); below ½ the result is 0; the cast
/// saturates at 255 (and maps NaN to 0, as the original does).
#[inline]
fn quantise(v: f64) -> u8 {
    if v < 0.5 {
        0
    } else {
        (v + 0.5) as u8
    }
}

/// Bound on |fast − exact| of each normal of [`gaussian_pair_fast`] used to decide whether
/// its rounding is safe. The polynomials are good to about 1e-13 (radius ≤ 8.6); the unit
/// test measures the worst difference over a million pairs and the edge cases.
const FAST_NORMAL_TOL: f64 = 1e-9;

/// Taylor coefficients of sin φ after φ: (−1)ᵏ/(2k + 1)!, k = 1..7.
const SIN_TAYLOR: [f64; 7] = [
    -1.0 / 6.0,
    1.0 / 120.0,
    -1.0 / 5040.0,
    1.0 / 362_880.0,
    -1.0 / 39_916_800.0,
    1.0 / 6_227_020_800.0,
    -1.0 / 1_307_674_368_000.0,
];

/// Taylor coefficients of cos φ after 1: (−1)ᵏ/(2k)!, k = 1..8.
const COS_TAYLOR: [f64; 8] = [
    -1.0 / 2.0,
    1.0 / 24.0,
    -1.0 / 720.0,
    1.0 / 40_320.0,
    -1.0 / 3_628_800.0,
    1.0 / 479_001_600.0,
    -1.0 / 87_178_291_200.0,
    1.0 / 20_922_789_888_000.0,
];

/// `quantise(x)` and whether it equals `quantise(v + σ·n)` for every sum within the error
/// bound of the fast sum `x = v + σ·n'` (false: too close to a boundary k + ½, decide
/// exactly). Branch-free.
#[inline(always)]
fn quantise_checked(x: f64, sigma: f64) -> (u8, bool) {
    // |σ·(n − n')| plus the rounding of the products and sums (a few ulp of |x| and σ).
    let margin = FAST_NORMAL_TOL * (1.0 + sigma + x.abs());
    // Below ½ the result is 0 and above 254.5 it is 255; between, floor(x + ½) (as in
    // `quantise`), certain when x + ½ is more than the margin away from an integer.
    let t = x + 0.5;
    let t = t.clamp(0.0, 256.0);
    let i = t as i32;
    let r = t - f64::from(i);
    let ok = ((r > margin) & (r < 1.0 - margin)) | (x < 0.5 - margin) | (x > 254.5 + margin);
    (i.min(255) as u8, ok)
}

/// [`SimRng::gaussian_pair`] from its two uniforms (`u1` in (0, 1], `u2` in [0, 1)), with
/// the library's `ln` and `sin_cos`.
#[inline]
fn gaussian_pair_exact(u1: f64, u2: f64) -> (f64, f64) {
    let radius = (-2.0 * u1.ln()).sqrt();
    let (sin, cos) = (std::f64::consts::TAU * u2).sin_cos();
    (radius * cos, radius * sin)
}

/// The Box–Muller pair of [`gaussian_pair_exact`] from polynomials, within
/// [`FAST_NORMAL_TOL`] of it (about 1e-13 in practice).
///
/// `ln u1 = e·ln 2 + 2·atanh(s)` with `u1 = m·2^e`, `m` in [√½, √2], `s = (m − 1)/(m + 1)`
/// (|s| ≤ 0.1716; the series to s¹⁵ leaves 1e-14); `2π·u2 = q·π/2 + φ` with q the nearest
/// quarter turn and |φ| ≤ π/4 (exact: 4·u2 − q is exact), sine and cosine of φ by Taylor
/// series to φ¹⁵ and φ¹⁶ (remainders below 1e-16), then turned by q quarters.
#[inline(always)]
fn gaussian_pair_fast(u1: f64, u2: f64) -> (f64, f64) {
    use std::f64::consts::{FRAC_PI_2, LN_2, SQRT_2};
    // Branch-free (selects and bit operations only) so that a loop of it vectorizes.
    // u1 ≥ 2⁻⁵³ is a normal number: its biased exponent as a float (2⁵² + b − 2⁵² exactly),
    // and its mantissa in [1, 2), moved to [√½, √2].
    const TWO_52: f64 = 4_503_599_627_370_496.0;
    let bits = u1.to_bits();
    let biased = f64::from_bits((bits >> 52) | TWO_52.to_bits()) - TWO_52;
    let m1 = f64::from_bits((bits & 0x000f_ffff_ffff_ffff) | 0x3ff0_0000_0000_0000);
    let big = m1 > SQRT_2;
    let m = if big { 0.5 * m1 } else { m1 };
    let e = biased - 1023.0 + if big { 1.0 } else { 0.0 };
    let s = (m - 1.0) / (m + 1.0);
    let s2 = s * s;
    // 2·atanh(s) = 2·(s + s³/3 + … + s¹⁵/15).
    let series = 1.0
        + s2 * (1.0 / 3.0
            + s2 * (1.0 / 5.0
                + s2 * (1.0 / 7.0
                    + s2 * (1.0 / 9.0
                        + s2 * (1.0 / 11.0 + s2 * (1.0 / 13.0 + s2 * (1.0 / 15.0)))))));
    let ln = e * LN_2 + 2.0 * s * series;
    let r2 = -2.0 * ln;
    let radius = if r2 > 0.0 { r2 } else { 0.0 }.sqrt();
    // The nearest quarter turn q by the 1.5·2⁵² rounding trick; its low bits are q's.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    let quarter = 4.0 * u2;
    let rounded = quarter + ROUND;
    let q = rounded.to_bits();
    let phi = (quarter - (rounded - ROUND)) * FRAC_PI_2;
    let p2 = phi * phi;
    let sin = phi
        + phi
            * p2
            * (SIN_TAYLOR[0]
                + p2 * (SIN_TAYLOR[1]
                    + p2 * (SIN_TAYLOR[2]
                        + p2 * (SIN_TAYLOR[3]
                            + p2 * (SIN_TAYLOR[4] + p2 * (SIN_TAYLOR[5] + p2 * SIN_TAYLOR[6]))))));
    let cos = 1.0
        + p2 * (COS_TAYLOR[0]
            + p2 * (COS_TAYLOR[1]
                + p2 * (COS_TAYLOR[2]
                    + p2 * (COS_TAYLOR[3]
                        + p2 * (COS_TAYLOR[4]
                            + p2 * (COS_TAYLOR[5] + p2 * (COS_TAYLOR[6] + p2 * COS_TAYLOR[7])))))));
    // Turn by q quarters: (cos, sin), (−sin, cos), (−cos, −sin), (sin, −cos): swap for odd
    // q, negate the first for q mod 4 in {1, 2} and the second for {2, 3} (sign bits).
    let odd = q & 1 == 1;
    let (a, b) = (if odd { sin } else { cos }, if odd { cos } else { sin });
    let c = f64::from_bits(a.to_bits() ^ (((q + 1) & 2) << 62));
    let s = f64::from_bits(b.to_bits() ^ ((q & 2) << 62));
    (radius * c, radius * s)
}

/// Radius of the blur kernel of `sigma` pixels, ⌈4σ⌉ (0 without blur).
fn blur_radius(sigma: f64) -> usize {
    if sigma > 0.0 {
        (4.0 * sigma).ceil() as usize
    } else {
        0
    }
}

/// The normalised Gaussian taps of `sigma` pixels, `2·radius + 1` of them.
fn blur_kernel(sigma: f64) -> Vec<f32> {
    let radius = blur_radius(sigma);
    let mut kernel: Vec<f32> = (0..=2 * radius)
        .map(|i| {
            let d = i as f64 - radius as f64;
            (-0.5 * d * d / (sigma * sigma)).exp() as f32
        })
        .collect();
    let total: f32 = kernel.iter().sum();
    kernel.iter_mut().for_each(|k| *k /= total);
    kernel
}

/// Separable Gaussian blur in place (edges replicated), kernel radius ⌈4σ⌉.
fn gaussian_blur(img: &mut [f32], w: usize, h: usize, sigma: f64) {
    let radius = blur_radius(sigma);
    let kernel = blur_kernel(sigma);
    let mut tmp = vec![0f32; w * h];
    // Horizontal pass.
    tmp.par_chunks_mut(w)
        .zip(img.par_chunks(w))
        .for_each(|(out, inp)| {
            for (x, o) in out.iter_mut().enumerate() {
                let mut acc = 0f32;
                for (k, &wk) in kernel.iter().enumerate() {
                    let sx = (x + k).saturating_sub(radius).min(w - 1);
                    acc += wk * inp[sx];
                }
                *o = acc;
            }
        });
    // Vertical pass, row by row so the inner loop runs along memory.
    let src = &tmp;
    img.par_chunks_mut(w).enumerate().for_each(|(y, out)| {
        out.iter_mut().for_each(|o| *o = 0.0);
        for (k, &wk) in kernel.iter().enumerate() {
            let sy = (y + k).saturating_sub(radius).min(h - 1);
            let line = &src[sy * w..(sy + 1) * w];
            for (o, &v) in out.iter_mut().zip(line) {
                *o += wk * v;
            }
        }
    });
}

/// Renders one scene with a throw-away [`Renderer`] (convenient for a single image; build a
/// `Renderer` to render many scenes with the same camera).
///
/// # Errors
/// As [`Renderer::new`] and [`Renderer::render`].
pub fn render(
    camera: &CameraModel,
    size: ImageSize,
    supersampling: u32,
    scene: &Scene,
) -> Result<RenderedScene, SimError> {
    Renderer::new(*camera, size, supersampling)?.render(scene)
}

#[cfg(test)]
mod tests {
    use super::*;
    use overcam::camera::{Distortion, Intrinsics};

    fn strong_camera() -> CameraModel {
        let k = Intrinsics::new(500.0, 505.0, 161.0, 119.0, 0.4).unwrap();
        let d =
            Distortion::from_coeffs(&[-0.38, 0.17, 0.003, -0.002, -0.035, 0.01, 0.0, 0.0]).unwrap();
        CameraModel::new(k, d).unwrap()
    }

    #[test]
    fn ray_map_reprojects_onto_its_sub_samples() -> Result<(), SimError> {
        let cam = strong_camera();
        let ss = 3;
        let r = Renderer::new(cam, ImageSize::new(320, 240)?, ss)?;
        assert_eq!(r.unmapped_samples(), 0);
        let deltas = r.deltas.as_ref().ok_or(SimError::BadParameter {
            name: "ray map",
            value: 0.0,
            requirement: "present",
        })?;
        let offsets = r.offsets();
        let mut worst: f64 = 0.0;
        let mut rng = SimRng::new(5);
        for _ in 0..20_000 {
            let (x, y) = (
                (rng.uniform() * 320.0) as usize,
                (rng.uniform() * 240.0) as usize,
            );
            let (i, j) = (
                (rng.uniform() * 3.0) as usize,
                (rng.uniform() * 3.0) as usize,
            );
            let target = Vector2::new(x as f64 + offsets[i], y as f64 + offsets[j]);
            let [dx, dy] = deltas[(y * 320 + x) * 9 + j * 3 + i];
            let n = cam.intrinsics.normalized_from_pixel(target)
                + Vector2::new(f64::from(dx), f64::from(dy));
            worst = worst.max((cam.pixel_from_normalized(n) - target).norm());
        }
        // f32 storage of the ray difference: |difference| · f · 2⁻²⁴ ≈ 0.3 · 500 · 6e-8.
        assert!(worst < 2e-5, "worst reprojection {worst} px");
        Ok(())
    }

    #[test]
    fn grid_solver_meets_its_tolerance_or_gives_up() -> Result<(), SimError> {
        let cam = strong_camera();
        // Nodes where the renderer puts them: pixel (−0.5 + 2i, −0.5 + 2j).
        let nodes_px: Vec<Vector2<f64>> = (0..3)
            .flat_map(|j| {
                (0..3).map(move |i| Vector2::new(2.0 * i as f64 - 0.5, 2.0 * j as f64 - 0.5))
            })
            .collect();
        let nodes: Vec<Option<Vector2<f64>>> =
            undistort_points(&cam, &nodes_px, UndistortMode::accurate())?
                .iter()
                .map(|s| s.converged.then_some(s.normalized))
                .collect();
        let target = Vector2::new(1.3, 2.7);
        let n = solve_from_grid(&cam, &nodes, 3, 3, target).ok_or(SimError::BadParameter {
            name: "grid solve",
            value: 0.0,
            requirement: "converged",
        })?;
        assert!((cam.pixel_from_normalized(n) - target).norm() <= RAY_TOLERANCE_PX);
        let mut missing = nodes.clone();
        missing[4] = None;
        assert!(solve_from_grid(&cam, &missing, 3, 3, target).is_none());
        Ok(())
    }

    /// The noise and rounding as first written: `SimRng::gaussian_pair` and `f64::round`.
    fn quantise_row_reference(out: &mut [u8], inp: &[f32], sigma: f64, seed: u64, y: usize) {
        let quantise = |v: f64| v.round().clamp(0.0, 255.0) as u8;
        if sigma > 0.0 {
            let mut rng = SimRng::stream(seed, y as u64);
            for (o, v) in out.chunks_mut(2).zip(inp.chunks(2)) {
                let (n0, n1) = rng.gaussian_pair();
                for ((o, &v), n) in o.iter_mut().zip(v).zip([n0, n1]) {
                    *o = quantise(f64::from(v) + sigma * n);
                }
            }
        } else {
            for (o, &v) in out.iter_mut().zip(inp) {
                *o = quantise(f64::from(v));
            }
        }
    }

    #[test]
    fn quantise_is_round_and_clamp() {
        let mut rng = SimRng::new(11);
        let mut values: Vec<f64> = vec![
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -0.0,
            0.0,
            0.49999999999999994,
            0.5,
            254.49999999999997,
            254.5,
            255.5,
            1e300,
            -1e300,
        ];
        for k in -3..260 {
            let h = f64::from(k) + 0.5;
            values.extend([h, h.next_up(), h.next_down(), f64::from(k)]);
        }
        values.extend((0..100_000).map(|_| rng.range(-20.0, 280.0)));
        for v in values {
            assert_eq!(quantise(v), v.round().clamp(0.0, 255.0) as u8, "{v:e}");
        }
    }

    #[test]
    fn fast_gaussian_pair_is_within_its_tolerance() {
        let mut rng = SimRng::new(12);
        let mut cases: Vec<(f64, f64)> = (0..1_000_000)
            .map(|_| (1.0 - rng.uniform(), rng.uniform()))
            .collect();
        let tiny = 1.0 / (1u64 << 53) as f64;
        for u1 in [
            1.0,
            1.0 - tiny,
            0.5,
            std::f64::consts::FRAC_1_SQRT_2,
            tiny,
            2.0 * tiny,
        ] {
            for u2 in [0.0, 0.125, 0.25 - tiny, 0.375, 0.625, 0.875, 1.0 - tiny] {
                cases.push((u1, u2));
            }
        }
        let mut worst: f64 = 0.0;
        for (u1, u2) in cases {
            let (a0, a1) = gaussian_pair_fast(u1, u2);
            let (e0, e1) = gaussian_pair_exact(u1, u2);
            worst = worst.max((a0 - e0).abs()).max((a1 - e1).abs());
        }
        // Far inside FAST_NORMAL_TOL (which the rounding margin relies on).
        assert!(worst < 1e-12, "worst |fast − exact| {worst:e}");
    }

    #[test]
    fn fast_noise_rounds_exactly_as_the_reference() {
        // Rows of values that put many noisy sums within 1e-12 of a rounding boundary, so
        // the exact fallback is taken, plus ordinary values, odd and even widths.
        for (w, sigma, seed) in [(641usize, 1.5, 3u64), (640, 2.0, 4), (33, 40.0, 5)] {
            for y in 0..40 {
                let mut rng = SimRng::stream(seed, y as u64);
                let mut pick = SimRng::new(seed ^ y as u64);
                let mut inp = vec![0f32; w];
                for pair in inp.chunks_mut(2) {
                    let (n0, n1) = rng.gaussian_pair();
                    for (v, n) in pair.iter_mut().zip([n0, n1]) {
                        let k = (pick.uniform() * 250.0).floor() + 0.5;
                        *v = if pick.uniform() < 0.5 {
                            // The f32 nearest to a boundary minus the noise.
                            (k - sigma * n) as f32
                        } else {
                            pick.range(-10.0, 270.0) as f32
                        };
                    }
                }
                let (mut fast, mut reference) = (vec![0u8; w], vec![0u8; w]);
                quantise_row(&mut fast, &inp, sigma, seed, y);
                quantise_row_reference(&mut reference, &inp, sigma, seed, y);
                assert_eq!(fast, reference, "width {w}, sigma {sigma}, row {y}");
                quantise_row(&mut fast, &inp, 0.0, seed, y);
                quantise_row_reference(&mut reference, &inp, 0.0, seed, y);
                assert_eq!(fast, reference, "no noise, width {w}, row {y}");
            }
        }
    }

    #[test]
    fn noise_sums_on_a_rounding_boundary_take_the_exact_path() {
        // Per row, a sigma that puts pixel 0's noisy sum on k + ½ (within an ulp): the fast
        // check must hand it to the exact evaluation, which rounds as the reference.
        for y in 0..200usize {
            let seed = 21;
            let (n0, _) = SimRng::stream(seed, y as u64).gaussian_pair();
            let v0 = 100.25f32;
            let k = 100.0 + (y % 7) as f64 - 3.0;
            let sigma = ((k + 0.5 - f64::from(v0)) / n0).abs();
            let mut inp = vec![v0; 9];
            inp[3] = 254.5;
            let (mut fast, mut reference) = (vec![0u8; 9], vec![0u8; 9]);
            quantise_row(&mut fast, &inp, sigma, seed, y);
            quantise_row_reference(&mut reference, &inp, sigma, seed, y);
            assert_eq!(fast, reference, "row {y}, sigma {sigma}");
        }
    }

    #[test]
    fn quantise_checked_is_only_sure_away_from_boundaries() {
        let sigma = 1.5;
        for k in -3..260 {
            let h = f64::from(k) + 0.5;
            for d in [0.0, 1e-12, -1e-12, 1e-9, -1e-9] {
                // Only the boundaries between 0 and 255 matter (clamping hides the others).
                let (q, ok) = quantise_checked(h + d, sigma);
                if (0..=254).contains(&k) {
                    assert!(!ok, "{h} + {d:e} is not certain");
                } else {
                    assert!(ok && q == quantise(h + d), "{h} + {d:e}");
                }
            }
            for d in [1e-4, -1e-4, 0.3, -0.3] {
                let (q, ok) = quantise_checked(h + d, sigma);
                assert!(
                    ok && q == quantise(h + d),
                    "{h} + {d}: {q} vs {}",
                    quantise(h + d)
                );
            }
        }
        let mut rng = SimRng::new(8);
        for _ in 0..100_000 {
            let x = rng.range(-30.0, 290.0);
            let (q, ok) = quantise_checked(x, sigma);
            if ok {
                let m = 0.99 * FAST_NORMAL_TOL * (1.0 + sigma + x.abs());
                for xe in [x, x - m, x + m] {
                    assert_eq!(q, quantise(xe), "{x}");
                }
            }
        }
    }

    /// FNV-1a of a rendered image and its truth (corner bits and visibility).
    fn digest(r: &RenderedScene) -> u64 {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |b: u8| {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        };
        r.image.as_raw().iter().for_each(|&b| eat(b));
        for t in &r.truth {
            for c in t.corners.iter().flatten() {
                c.x.to_bits().to_le_bytes().into_iter().for_each(&mut eat);
                c.y.to_bits().to_le_bytes().into_iter().for_each(&mut eat);
            }
            eat(t.visibility as u8);
        }
        h
    }

    /// Scenes for the standard-model regression digests: markers (one tilted, one crossing
    /// the image border), a block, a chessboard background, room lighting, blur and noise.
    fn regression_scene(moving: bool) -> Result<Scene, SimError> {
        let dict = Dictionary::predefined("4x4_50")?;
        let down = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(
            &Vector3::new(1.0, -1.0, -1.0),
        ));
        let tilt = nalgebra::Rotation3::from_euler_angles(0.5, 0.2, 0.3);
        let mut markers = vec![
            PlacedMarker::new(dict, 3, 0.2, Se3::new(down, Vector3::new(-0.1, 0.05, 1.2))?)?,
            PlacedMarker::new(
                dict,
                9,
                0.25,
                Se3::new(down * tilt, Vector3::new(0.35, -0.2, 1.4))?,
            )?,
        ];
        if moving {
            markers.push(PlacedMarker::new(
                dict,
                11,
                0.15,
                Se3::new(down, Vector3::new(0.05, 0.25, 1.0))?,
            )?);
        }
        let blocks = vec![Block {
            T_cam_block: Se3::new(down, Vector3::new(-0.35, -0.25, 1.8))?,
            length_m: 0.3,
            width_m: 0.2,
            height_m: 0.25,
            reflectance: 0.7,
            side_shade: 0.6,
        }];
        let texture = Texture::Chessboard {
            cols: 9,
            rows: 6,
            square_m: 0.12,
            margin_m: 0.1,
            dark: 0.1,
            light: 0.8,
        };
        let background = Background {
            texture,
            T_cam_plane: Se3::new(down, Vector3::new(-0.5, 0.3, 2.0))?,
            outside: 0.4,
        };
        let mut scene = Scene::new(background, markers);
        scene.blocks = blocks;
        scene.lighting = Lighting::room();
        scene.blur_sigma_px = 0.7;
        scene.noise_sigma = 2.0;
        scene.seed = 17;
        Ok(scene)
    }

    /// The standard model's output is bit-identical to what the renderer gave before the
    /// fisheye path existed (digests recorded at main ef98064 with this test's scenes): the
    /// strongly distorted camera with its ray map, a pinhole camera without one, and the
    /// cached path.
    #[test]
    fn standard_renders_are_unchanged() -> Result<(), SimError> {
        let pinhole = CameraModel::new(
            Intrinsics::new(260.0, 260.0, 160.0, 120.0, 0.0)?,
            Distortion::none(),
        )?;
        let mut digests = Vec::new();
        for (camera, ss) in [(strong_camera(), 3), (pinhole, 2)] {
            let r = Renderer::new(camera, ImageSize::new(320, 240)?, ss)?;
            let still = regression_scene(false)?;
            let moving = regression_scene(true)?;
            let seen = r.truth(&moving)?;
            assert!(seen.iter().filter(|t| t.visible()).count() >= 2, "{seen:?}");
            digests.push(digest(&r.render(&still)?));
            digests.push(digest(&r.render(&moving)?));
            let cache = r.cache(&still)?;
            digests.push(digest(&r.render_over(&cache, &moving)?));
        }
        let expected: [u64; 6] = [
            7373199344929743092,
            10722129248683524902,
            10722129248683524902,
            11051606021719279287,
            16395116467134788692,
            16395116467134788692,
        ];
        assert_eq!(digests, expected);
        Ok(())
    }

    /// A small fisheye that sees far past 90°: T265's coefficients (θ_d rises up to 180°),
    /// f = 45 px on 200×160.
    fn wide_fisheye() -> CameraModel {
        let k = Intrinsics::new(45.0, 46.0, 99.3, 80.2, 0.0).unwrap();
        let d = Distortion::fisheye([-0.0045, 0.038, -0.036, 0.0061]).unwrap();
        CameraModel::new(k, d).unwrap()
    }

    /// Every stored fisheye ray projects (the forward model, `project_points`, an independent
    /// code path) back onto its sub-sample, past 90° included; the rays that are missing are
    /// exactly the sub-samples beyond the field stop.
    #[test]
    fn fisheye_ray_map_reprojects_past_ninety_degrees() -> Result<(), SimError> {
        let cam = wide_fisheye();
        let (w, h, ss) = (200usize, 160usize, 3usize);
        let stop_deg = 210.0;
        let r = Renderer::with_field_stop(
            cam,
            ImageSize::new(w as u32, h as u32)?,
            ss as u32,
            stop_deg,
        )?;
        let map = r.fisheye.as_ref().ok_or(SimError::CacheMismatch)?;
        let offsets = r.offsets();
        let kd = cam
            .distortion
            .fisheye_coeffs()
            .ok_or(SimError::CacheMismatch)?;
        // The image circle: normalized distorted radius θ_d(stop).
        let rim = overcam::camera::fisheye::theta_d(&kd, (0.5 * stop_deg).to_radians());
        let (mut worst, mut behind, mut missing) = (0.0f64, 0usize, 0u64);
        for y in 0..h {
            for x in 0..w {
                for (j, oy) in offsets.iter().enumerate() {
                    for (i, ox) in offsets.iter().enumerate() {
                        let target = Vector2::new(x as f64 + ox, y as f64 + oy);
                        let [rx, ry, rz] = map.rays[(y * w + x) * ss * ss + j * ss + i];
                        let radius = cam.intrinsics.normalized_from_pixel(target).norm();
                        if rx.is_nan() {
                            missing += 1;
                            assert!(radius > rim * (1.0 - 1e-12), "{target:?}");
                            continue;
                        }
                        assert!(radius <= rim * (1.0 + 1e-12), "{target:?}");
                        let ray = Vector3::new(f64::from(rx), f64::from(ry), f64::from(rz));
                        behind += usize::from(ray.z < 0.0);
                        let p = project_points(&cam, &Vector3::zeros(), &Vector3::zeros(), &[ray])?;
                        worst = worst.max((p[0] - target).norm());
                    }
                }
            }
        }
        assert_eq!(missing, r.unmapped_samples());
        assert!(
            missing > 0 && behind > 1000,
            "missing {missing}, behind {behind}"
        );
        // f32 rays: direction error ≲ 1e-7 rad, times the image scale (≈ 50 px/rad).
        assert!(worst < 1e-4, "worst reprojection {worst} px");
        Ok(())
    }

    /// Beyond the image circle a fisheye image is black (0 before noise, whatever the
    /// lighting's black level); inside it is lit; on the rim in between.
    #[test]
    fn fisheye_pixels_outside_the_field_are_black() -> Result<(), SimError> {
        let cam = wide_fisheye();
        let (w, h, ss) = (200u32, 160u32, 2u32);
        let stop_deg = 190.0;
        let r = Renderer::with_field_stop(cam, ImageSize::new(w, h)?, ss, stop_deg)?;
        let mut scene = Scene::new(Background::uniform(0.6), Vec::new());
        scene.lighting = Lighting::room();
        let img = r.render(&scene)?.image;
        let kd = cam
            .distortion
            .fisheye_coeffs()
            .ok_or(SimError::CacheMismatch)?;
        let rim = overcam::camera::fisheye::theta_d(&kd, (0.5 * stop_deg).to_radians());
        let offsets = r.offsets();
        let (mut dark, mut lit) = (0, 0);
        for y in 0..h {
            for x in 0..w {
                let radii: Vec<f64> = offsets
                    .iter()
                    .flat_map(|oy| offsets.iter().map(move |ox| (ox, oy)))
                    .map(|(ox, oy)| {
                        let p = Vector2::new(f64::from(x) + ox, f64::from(y) + oy);
                        cam.intrinsics.normalized_from_pixel(p).norm()
                    })
                    .collect();
                let v = img.get_pixel(x, y)[0];
                if radii.iter().all(|&q| q > rim) {
                    assert_eq!(v, 0, "({x}, {y}) outside the field");
                    dark += 1;
                } else if radii.iter().all(|&q| q < rim) {
                    // Room lighting's darkest gain (vignetting 0.3, gradient) on 0.6 paper.
                    assert!(v > 60, "({x}, {y}) inside the field: {v}");
                    lit += 1;
                }
            }
        }
        assert!(dark > 1000 && lit > 10_000, "dark {dark}, lit {lit}");
        Ok(())
    }

    /// A board past 90° from the axis (beside and partly behind the camera) is drawn where
    /// the forward model puts it: each square's centre, projected, lands on a pixel of the
    /// square's colour. (There the lens compresses radially about 5:1, θ_d′ = 0.32 against
    /// θ_d / sin θ = 1.5, so the squares are narrow: f = 120 px.)
    #[test]
    fn fisheye_sees_a_board_behind_the_camera_plane() -> Result<(), SimError> {
        let cam = CameraModel::new(
            Intrinsics::new(120.0, 121.0, 239.3, 200.2, 0.0)?,
            Distortion::fisheye([-0.0045, 0.038, -0.036, 0.0061])?,
        )?;
        let r = Renderer::with_field_stop(cam, ImageSize::new(480, 400)?, 2, 240.0)?;
        // The board's centre 95° from the axis, to the right; it nearly faces the camera.
        let t = (95.0f64).to_radians();
        let dir = Vector3::new(t.sin(), 0.0, t.cos());
        let px = project_points(&cam, &Vector3::zeros(), &Vector3::zeros(), &[dir])?[0];
        let (cols, rows, sq) = (3u32, 4u32, 0.08);
        let centre_pose = crate::View::facing(0.6, Point2::new(px.x, px.y))
            .tilted(10.0, 30.0)
            .pose(&cam)?;
        let centre = Vector3::new(
            f64::from(cols - 1) * sq / 2.0,
            f64::from(rows - 1) * sq / 2.0,
            0.0,
        );
        let pose = centre_pose.compose(&Se3::new(nalgebra::Rotation3::identity(), -centre)?);
        let texture = Texture::Chessboard {
            cols,
            rows,
            square_m: sq,
            margin_m: sq,
            dark: 0.05,
            light: 0.95,
        };
        let scene = Scene::new(
            Background {
                texture,
                T_cam_plane: pose,
                outside: 0.5,
            },
            Vec::new(),
        );
        let img = r.render(&scene)?.image;
        let (rvec, tvec) = pose.to_rvec_tvec();
        let (mut checked, mut behind) = (0, 0);
        // Squares (i, j) span [(i − 1)s, i·s] × [(j − 1)s, j·s]; (0, 0) is dark.
        for j in 0..=rows {
            for i in 0..=cols {
                let c = Vector3::new((f64::from(i) - 0.5) * sq, (f64::from(j) - 0.5) * sq, 0.0);
                behind += usize::from(pose.apply(&c).z < 0.0);
                let p = project_points(&cam, &rvec, &tvec, &[c])?[0];
                let v = f64::from(img.get_pixel(p.x.round() as u32, p.y.round() as u32)[0]);
                let dark = (i + j) % 2 == 0;
                assert!(
                    if dark { v < 60.0 } else { v > 190.0 },
                    "square ({i}, {j}) at {p:?}: {v}"
                );
                checked += 1;
            }
        }
        assert!(
            checked == 20 && behind >= 10,
            "{checked} squares, {behind} behind"
        );
        Ok(())
    }

    /// The cached path gives the full render's image for a fisheye too (the rim's partial
    /// coverage is lit the same way in both), with a marker moving past 90° from the axis.
    #[test]
    fn fisheye_render_over_equals_render() -> Result<(), SimError> {
        let cam = wide_fisheye();
        let r = Renderer::with_field_stop(cam, ImageSize::new(200, 160)?, 2, 220.0)?;
        let dict = Dictionary::predefined("4x4_50")?;
        let mut still = regression_scene(false)?;
        still.markers.truncate(1);
        let mut moving = still.clone();
        let t = (97.0f64).to_radians();
        let dir = Vector3::new(-t.sin(), 0.0, t.cos());
        let px = project_points(&cam, &Vector3::zeros(), &Vector3::zeros(), &[dir])?[0];
        let pose = crate::View::facing(0.5, Point2::new(px.x, px.y)).pose(&cam)?;
        moving.markers.push(PlacedMarker::new(dict, 5, 0.15, pose)?);
        let full = r.render(&moving)?;
        let cache = r.cache(&still)?;
        let over = r.render_over(&cache, &moving)?;
        assert_eq!(full.image, over.image);
        assert_eq!(full.truth, over.truth);
        assert_eq!(full.truth[1].visibility, Visibility::Visible);
        Ok(())
    }

    /// A marker reaching beyond the field stop is reported outside the field, one inside it
    /// visible; `with_field_stop` refuses a standard camera and a field wider than the model.
    #[test]
    fn fisheye_truth_knows_the_field() -> Result<(), SimError> {
        let cam = wide_fisheye();
        let size = ImageSize::new(200, 160)?;
        let r = Renderer::with_field_stop(cam, size, 1, 160.0)?;
        let dict = Dictionary::predefined("4x4_50")?;
        let at = |deg: f64| -> Result<PlacedMarker, SimError> {
            let t = deg.to_radians();
            let dir = Vector3::new(0.0, t.sin(), t.cos());
            let px = project_points(&cam, &Vector3::zeros(), &Vector3::zeros(), &[dir])?[0];
            let pose = crate::View::facing(0.4, Point2::new(px.x, px.y)).pose(&cam)?;
            PlacedMarker::new(dict, 1, 0.1, pose)
        };
        let scene = Scene::new(Background::uniform(0.5), vec![at(30.0)?, at(78.0)?]);
        let truth = r.render(&scene)?.truth;
        assert_eq!(truth[0].visibility, Visibility::Visible);
        assert_eq!(truth[1].visibility, Visibility::OutsideField);
        assert!(Renderer::with_field_stop(strong_camera(), size, 1, 100.0).is_err());
        assert!(Renderer::with_field_stop(cam, size, 1, 361.0).is_err());
        assert!(Renderer::with_field_stop(cam, size, 1, 0.0).is_err());
        Ok(())
    }

    #[test]
    fn block_ray_enters_through_the_face_it_meets_first() -> Result<(), SimError> {
        let r = Renderer::new(strong_camera(), ImageSize::new(32, 24)?, 1)?;
        // Block z towards the camera, bottom at 2 m, top at 1.5 m, x from 0.5 m to 1.5 m.
        let down = nalgebra::Rotation3::from_matrix_unchecked(Matrix3::from_diagonal(
            &Vector3::new(1.0, -1.0, -1.0),
        ));
        let block = Block {
            T_cam_block: Se3::new(down, Vector3::new(1.0, 0.0, 2.0))?,
            length_m: 1.0,
            width_m: 0.6,
            height_m: 0.5,
            reflectance: 0.8,
            side_shade: 0.5,
        };
        let c = r.block_caster(&block)?.ok_or(SimError::CacheMismatch)?;
        let hit = |x: f64, y: f64| c.hit(&Vector3::new(x, y, 1.0));
        // Steep enough to reach the top at 1.5 m.
        let (depth, value) = hit(0.5, 0.1).ok_or(SimError::CacheMismatch)?;
        assert!(
            (depth - 1.5).abs() < 1e-12 && value == 0.8,
            "{depth} {value}"
        );
        // Below the top's edge: the side face x = 0.5 m, met at depth 0.5 / 0.3.
        let (depth, value) = hit(0.3, 0.0).ok_or(SimError::CacheMismatch)?;
        assert!(
            (depth - 0.5 / 0.3).abs() < 1e-12 && value == 0.4,
            "{depth} {value}"
        );
        // Past the bottom, beside it, straight ahead.
        assert!(hit(0.2, 0.0).is_none());
        assert!(hit(0.5, 0.4).is_none());
        assert!(hit(0.0, 0.0).is_none());
        Ok(())
    }
}
