//! PNG plots of the experiment: the arena from above with the paths of one seed
//! ([`arena_image`]), and the localization error against time for every run
//! ([`error_image`]).
//!
//! Drawn with plotters' bitmap backend into an RGB buffer and encoded with `image`, so no
//! system library (fontconfig, freetype) is needed. Labels use DejaVu Sans, embedded in the
//! binary (`crates/overcam-sim/assets/DejaVuSans.ttf`, license beside it). Non-finite samples
//! are skipped, never drawn; results without the data a plot needs give a [`PlotError`].

use super::course::{Course, ObstacleKind, Rect};
use super::experiment::{Condition, ExperimentResults, RunResult, TraceSample};
use image::RgbImage;
use nalgebra::{Vector2, Vector3};
use overcam::camera::{undistort_points, UndistortMode};
use overcam::localize::odometry::wrap_angle;
use overcam::localize::Pose2;
use plotters::backend::{BitMapBackend, RGBPixel};
use plotters::coord::Shift;
use plotters::prelude::*;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use thiserror::Error;

/// Size of [`arena_image`], pixels (width, height): the map and a legend panel on its right.
pub const ARENA_PLOT_SIZE_PX: (u32, u32) = (1600, 800);
/// Size of [`error_image`], pixels (width, height): position error above, heading error below.
pub const ERROR_PLOT_SIZE_PX: (u32, u32) = (1200, 900);

/// True path of the odometry-only run (RGB).
pub const ODOMETRY_TRUE_RGB: [u8; 3] = [214, 39, 40];
/// Path the odometry-only run believed it drove (RGB, dashed).
pub const ODOMETRY_BELIEVED_RGB: [u8; 3] = [255, 127, 14];
/// True path of the camera-corrected run (RGB).
pub const CAMERA_TRUE_RGB: [u8; 3] = [31, 119, 180];
/// Corrected path the camera run navigated by (RGB, dashed).
pub const CAMERA_BELIEVED_RGB: [u8; 3] = [23, 190, 207];
/// Walls (RGB, filled).
pub const WALL_RGB: [u8; 3] = [127, 127, 127];
/// Gateway bricks (RGB, filled).
pub const GATEWAY_RGB: [u8; 3] = [140, 86, 75];
/// The cube at its start position (RGB, filled).
pub const CUBE_RGB: [u8; 3] = [148, 103, 189];
/// The start pose (RGB).
pub const START_RGB: [u8; 3] = [44, 160, 44];

/// Errors on the log axes are drawn no lower than this, millimetres (a zero error has no
/// logarithm).
pub const POSITION_FLOOR_MM: f64 = 0.1;
/// Heading errors are drawn no lower than this, degrees.
pub const HEADING_FLOOR_DEG: f64 = 0.01;

/// Family name the embedded font is registered under (plotters' default for labels).
const FONT_FAMILY: &str = "sans-serif";
static FONT_TTF: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Points along each image side when the camera's view is traced on the floor.
const FOOTPRINT_POINTS_PER_SIDE: u32 = 24;
/// Extra floor shown around the course and the paths, metres.
const ARENA_MARGIN_M: f64 = 0.05;
/// Width of the legend panel of the arena plot, pixels.
const LEGEND_PANEL_PX: u32 = 330;
/// Height of the legend in that panel; the zoom on the start fills the rest, pixels.
const LEGEND_INSET_TOP_PX: u32 = 500;
/// Smallest and largest half side of the zoom on the start, millimetres.
const INSET_MIN_HALF_MM: f64 = 5.0;
const INSET_MAX_HALF_MM: f64 = 150.0;

/// A plot that could not be drawn or written.
#[derive(Debug, Error)]
pub enum PlotError {
    /// The results hold no run of the requested seed.
    #[error("no run with seed {seed} in the results (seeds run: {available:?})")]
    MissingSeed {
        /// The seed asked for.
        seed: u64,
        /// The seeds that were run.
        available: Vec<u64>,
    },
    /// No run has a finite trace sample, so there is nothing to plot against time.
    #[error("no run has a trace sample to plot ({runs} runs)")]
    NoTraces {
        /// Runs in the results.
        runs: usize,
    },
    /// The embedded font could not be parsed.
    #[error("the embedded font assets/DejaVuSans.ttf could not be loaded")]
    Font,
    /// plotters failed while drawing.
    #[error("drawing the {plot} plot failed: {message}")]
    Draw {
        /// Which plot.
        plot: &'static str,
        /// plotters' message.
        message: String,
    },
    /// The PNG could not be encoded or written.
    #[error("cannot write {}: {source}", path.display())]
    Write {
        /// The file.
        path: PathBuf,
        /// The encoder's or the file system's error.
        source: image::ImageError,
    },
}

/// Draws [`arena_image`] for `seed` and writes it as a PNG.
///
/// # Errors
/// As [`arena_image`], or the file cannot be written.
pub fn arena_plot(results: &ExperimentResults, seed: u64, path: &Path) -> Result<(), PlotError> {
    save_png(&arena_image(results, seed)?, path)
}

/// Draws [`error_image`] and writes it as a PNG.
///
/// # Errors
/// As [`error_image`], or the file cannot be written.
pub fn error_plot(results: &ExperimentResults, path: &Path) -> Result<(), PlotError> {
    save_png(&error_image(results)?, path)
}

/// Writes an image as a PNG (whatever the file's extension).
///
/// # Errors
/// [`PlotError::Write`] naming the file.
pub fn save_png(image: &RgbImage, path: &Path) -> Result<(), PlotError> {
    image
        .save_with_format(path, image::ImageFormat::Png)
        .map_err(|source| PlotError::Write {
            path: path.to_path_buf(),
            source,
        })
}

/// The seed whose odometry-only run has the median final position error (the lower middle
/// one for an even count): a typical run to show in [`arena_image`]. Falls back to the first
/// run's seed without odometry runs; `None` without runs.
pub fn typical_seed(results: &ExperimentResults) -> Option<u64> {
    let mut odo: Vec<&RunResult> = results
        .runs
        .iter()
        .filter(|r| r.condition == Condition::Odometry)
        .collect();
    if odo.is_empty() {
        return results.runs.first().map(|r| r.seed);
    }
    odo.sort_by(|a, b| {
        a.final_position_error_m
            .total_cmp(&b.final_position_error_m)
    });
    Some(odo[(odo.len() - 1) / 2].seed)
}

/// The arena from above, world metres with equal scales on both axes: walls and gateway bricks
/// filled, the cube at its start, the start pose, the world marker and the camera's view on
/// the floor; for `seed`, the true and believed paths of the odometry run and the true and
/// corrected paths of the camera run (whichever of the two runs exist), with a legend.
/// [`ARENA_PLOT_SIZE_PX`] pixels.
///
/// # Errors
/// [`PlotError::MissingSeed`] when no run has `seed`; [`PlotError::Font`] or
/// [`PlotError::Draw`] when drawing fails.
pub fn arena_image(results: &ExperimentResults, seed: u64) -> Result<RgbImage, PlotError> {
    register_font()?;
    let odo = find_run(results, seed, Condition::Odometry);
    let cam = find_run(results, seed, Condition::Camera);
    if odo.is_none() && cam.is_none() {
        let mut available: Vec<u64> = results.runs.iter().map(|r| r.seed).collect();
        available.dedup();
        return Err(PlotError::MissingSeed { seed, available });
    }
    let course = &results.config.course;
    let paths = arena_paths(odo, cam);
    let footprint = camera_footprint(course);
    let (w, h) = ARENA_PLOT_SIZE_PX;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = bitmap_area(&mut buf, ARENA_PLOT_SIZE_PX, "arena")?;
        draw_arena(&root, results, seed, course, &paths, &footprint).map_err(|message| {
            PlotError::Draw {
                plot: "arena",
                message,
            }
        })?;
        root.present().map_err(|e| draw_error("arena", e))?;
    }
    buffer_image(buf, ARENA_PLOT_SIZE_PX, "arena")
}

/// Localization error against time for every run: |true − believed| position (millimetres,
/// log scale) above and |true − believed| heading (degrees, log scale) below, one thin line
/// per run coloured by condition, with a legend. [`ERROR_PLOT_SIZE_PX`] pixels. Errors below
/// [`POSITION_FLOOR_MM`] and [`HEADING_FLOOR_DEG`] are drawn at the floor.
///
/// # Errors
/// [`PlotError::NoTraces`] when no run has a finite sample; [`PlotError::Font`] or
/// [`PlotError::Draw`] when drawing fails.
pub fn error_image(results: &ExperimentResults) -> Result<RgbImage, PlotError> {
    register_font()?;
    let series: Vec<ErrorSeries> = results.runs.iter().map(error_series).collect();
    let t_max = series
        .iter()
        .flat_map(|s| s.position.iter().map(|p| p.0))
        .fold(f64::NEG_INFINITY, f64::max);
    if !t_max.is_finite() {
        return Err(PlotError::NoTraces {
            runs: results.runs.len(),
        });
    }
    let (w, h) = ERROR_PLOT_SIZE_PX;
    let mut buf = vec![255u8; w as usize * h as usize * 3];
    {
        let root = bitmap_area(&mut buf, ERROR_PLOT_SIZE_PX, "error")?;
        draw_errors(&root, results, &series, t_max.max(1e-3)).map_err(|message| {
            PlotError::Draw {
                plot: "error",
                message,
            }
        })?;
        root.present().map_err(|e| draw_error("error", e))?;
    }
    buffer_image(buf, ERROR_PLOT_SIZE_PX, "error")
}

type Area<'a> = DrawingArea<BitMapBackend<'a, RGBPixel>, Shift>;

fn register_font() -> Result<(), PlotError> {
    static REGISTERED: OnceLock<bool> = OnceLock::new();
    let ok = *REGISTERED.get_or_init(|| {
        plotters::style::register_font(FONT_FAMILY, FontStyle::Normal, FONT_TTF).is_ok()
    });
    if ok {
        Ok(())
    } else {
        Err(PlotError::Font)
    }
}

fn bitmap_area<'a>(
    buf: &'a mut [u8],
    size: (u32, u32),
    plot: &'static str,
) -> Result<Area<'a>, PlotError> {
    let backend = BitMapBackend::<RGBPixel>::with_buffer_and_format(buf, size).map_err(|e| {
        PlotError::Draw {
            plot,
            message: e.to_string(),
        }
    })?;
    let root = backend.into_drawing_area();
    root.fill(&WHITE).map_err(|e| draw_error(plot, e))?;
    Ok(root)
}

fn buffer_image(
    buf: Vec<u8>,
    (w, h): (u32, u32),
    plot: &'static str,
) -> Result<RgbImage, PlotError> {
    RgbImage::from_raw(w, h, buf).ok_or(PlotError::Draw {
        plot,
        message: "the pixel buffer does not match the image size".into(),
    })
}

fn draw_error(plot: &'static str, e: impl std::fmt::Display) -> PlotError {
    PlotError::Draw {
        plot,
        message: e.to_string(),
    }
}

/// plotters' errors as text, for `?` inside the drawing functions.
fn de<E: std::fmt::Display>(e: E) -> String {
    e.to_string()
}

fn plural(n: usize) -> &'static str {
    if n == 1 {
        ""
    } else {
        "s"
    }
}

fn rgb(c: [u8; 3]) -> RGBColor {
    RGBColor(c[0], c[1], c[2])
}

fn find_run(results: &ExperimentResults, seed: u64, condition: Condition) -> Option<&RunResult> {
    results
        .runs
        .iter()
        .find(|r| r.seed == seed && r.condition == condition)
}

/// One path of the arena plot.
struct PathLine {
    label: &'static str,
    colour: [u8; 3],
    dashed: bool,
    /// Line width, pixels.
    width: u32,
    /// Drawing order, lowest first: the paths that usually coincide (the camera run's, the
    /// odometry run's belief) are stacked so that each stays visible.
    layer: u8,
    points: Vec<(f64, f64)>,
}

fn finite_xy(trace: &[TraceSample], pose: impl Fn(&TraceSample) -> Pose2) -> Vec<(f64, f64)> {
    trace
        .iter()
        .map(pose)
        .filter(|p| p.x.is_finite() && p.y.is_finite())
        .map(|p| (p.x, p.y))
        .collect()
}

fn arena_paths(odo: Option<&RunResult>, cam: Option<&RunResult>) -> Vec<PathLine> {
    let mut out = Vec::new();
    if let Some(r) = odo {
        out.push(PathLine {
            label: "odometry run: true path",
            colour: ODOMETRY_TRUE_RGB,
            dashed: false,
            width: 2,
            layer: 2,
            points: finite_xy(&r.trace, |s| s.truth),
        });
        out.push(PathLine {
            label: "odometry run: believed path",
            colour: ODOMETRY_BELIEVED_RGB,
            dashed: true,
            width: 2,
            layer: 3,
            points: finite_xy(&r.trace, |s| s.believed),
        });
    }
    if let Some(r) = cam {
        out.push(PathLine {
            label: "camera run: true path",
            colour: CAMERA_TRUE_RGB,
            dashed: false,
            width: 4,
            layer: 0,
            points: finite_xy(&r.trace, |s| s.truth),
        });
        out.push(PathLine {
            label: "camera run: corrected path",
            colour: CAMERA_BELIEVED_RGB,
            dashed: true,
            width: 2,
            layer: 1,
            points: finite_xy(&r.trace, |s| s.believed),
        });
    }
    out
}

/// The four corners of a footprint, counter-clockwise, world metres.
fn rect_corners(r: &Rect) -> Vec<(f64, f64)> {
    let (s, c) = r.centre.yaw.sin_cos();
    let (hl, hw) = (0.5 * r.length_m, 0.5 * r.width_m);
    [(hl, hw), (-hl, hw), (-hl, -hw), (hl, -hw)]
        .iter()
        .map(|&(a, b)| (r.centre.x + a * c - b * s, r.centre.y + a * s + b * c))
        .collect()
}

fn square(centre: Pose2, side_m: f64) -> Vec<(f64, f64)> {
    rect_corners(&Rect {
        centre,
        length_m: side_m,
        width_m: side_m,
    })
}

/// The outline of the camera's image on the floor (z = 0), world metres: the image border
/// undistorted and intersected with the floor. Empty when any border ray misses the floor.
fn camera_footprint(course: &Course) -> Vec<(f64, f64)> {
    let a = &course.arena;
    let (w, h) = (
        f64::from(a.size.width) - 1.0,
        f64::from(a.size.height) - 1.0,
    );
    let n = FOOTPRINT_POINTS_PER_SIDE;
    let mut border = Vec::with_capacity(4 * n as usize);
    for i in 0..n {
        let f = f64::from(i) / f64::from(n);
        border.push(Vector2::new(f * w, 0.0));
    }
    for i in 0..n {
        let f = f64::from(i) / f64::from(n);
        border.push(Vector2::new(w, f * h));
    }
    for i in 0..n {
        let f = f64::from(i) / f64::from(n);
        border.push(Vector2::new(w - f * w, h));
    }
    for i in 0..n {
        let f = f64::from(i) / f64::from(n);
        border.push(Vector2::new(0.0, h - f * h));
    }
    let Ok(undistorted) = undistort_points(&a.camera, &border, UndistortMode::accurate()) else {
        return Vec::new();
    };
    let t = a.T_world_cam;
    let origin = *t.translation();
    let mut out = Vec::with_capacity(undistorted.len());
    for u in &undistorted {
        if !u.converged {
            return Vec::new();
        }
        let d = t.rotation() * Vector3::new(u.normalized.x, u.normalized.y, 1.0);
        if d.z >= -1e-9 {
            return Vec::new();
        }
        let lambda = -origin.z / d.z;
        let p = origin + lambda * d;
        if !(p.x.is_finite() && p.y.is_finite()) {
            return Vec::new();
        }
        out.push((p.x, p.y));
    }
    out
}

/// Bounding box (x0, x1, y0, y1) of the course's fixed parts and the paths.
fn arena_bounds(course: &Course, paths: &[PathLine]) -> (f64, f64, f64, f64) {
    let mut pts: Vec<(f64, f64)> = Vec::new();
    for o in &course.obstacles {
        pts.extend(rect_corners(&o.footprint));
    }
    pts.extend(square(course.cube, course.cube_side_m));
    pts.push((course.start.x, course.start.y));
    for m in &course.arena.floor_markers {
        pts.extend(square(m.pose, m.side_m));
    }
    pts.extend(course.outbound.iter().map(|p| (p.x, p.y)));
    for p in paths {
        pts.extend(p.points.iter().copied());
    }
    let mut b = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in pts
        .into_iter()
        .filter(|p| p.0.is_finite() && p.1.is_finite())
    {
        b = (b.0.min(x), b.1.max(x), b.2.min(y), b.3.max(y));
    }
    if !(b.0.is_finite() && b.2.is_finite()) {
        return (-0.5, 0.5, -0.5, 0.5);
    }
    (
        b.0 - ARENA_MARGIN_M,
        b.1 + ARENA_MARGIN_M,
        b.2 - ARENA_MARGIN_M,
        b.3 + ARENA_MARGIN_M,
    )
}

/// The part of segment `a`–`b` inside the box (x0, x1, y0, y1) (Liang–Barsky), if any:
/// plotters would draw points outside its ranges on the plot's border.
fn clip_segment(
    a: (f64, f64),
    b: (f64, f64),
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> Option<((f64, f64), (f64, f64))> {
    let (dx, dy) = (b.0 - a.0, b.1 - a.1);
    let (mut t0, mut t1) = (0.0f64, 1.0f64);
    for (p, q) in [
        (-dx, a.0 - x0),
        (dx, x1 - a.0),
        (-dy, a.1 - y0),
        (dy, y1 - a.1),
    ] {
        if p == 0.0 {
            if q < 0.0 {
                return None;
            }
        } else {
            let r = q / p;
            if p < 0.0 {
                t0 = t0.max(r);
            } else {
                t1 = t1.min(r);
            }
        }
    }
    // Unclipped ends are returned exactly, so that consecutive pieces can be joined.
    let at = |t: f64| match t {
        0.0 => a,
        1.0 => b,
        _ => (a.0 + t * dx, a.1 + t * dy),
    };
    (t0 <= t1).then(|| (at(t0), at(t1)))
}

/// An axis label in metres without "-0.0".
fn tick(v: f64) -> String {
    let v = if v.abs() < 5e-4 { 0.0 } else { v };
    format!("{v:.1}")
}

/// Grows the box about its centre until metres per pixel are the same along x and y in a
/// plotting area of `px` pixels.
fn equal_scale(b: (f64, f64, f64, f64), px: (u32, u32)) -> (f64, f64, f64, f64) {
    let (pw, ph) = (f64::from(px.0.max(1)), f64::from(px.1.max(1)));
    let (dx, dy) = ((b.1 - b.0).max(1e-3), (b.3 - b.2).max(1e-3));
    let m_per_px = (dx / pw).max(dy / ph);
    let (cx, cy) = (0.5 * (b.0 + b.1), 0.5 * (b.2 + b.3));
    let (hx, hy) = (0.5 * m_per_px * pw, 0.5 * m_per_px * ph);
    (cx - hx, cx + hx, cy - hy, cy + hy)
}

/// A chart builder with fixed margin and label areas (pixels), so that its plotting area can
/// be measured before the ranges are chosen.
fn map_chart_builder<'a, 'b>(
    area: &'a Area<'b>,
    (margin, x_labels, y_labels): (u32, u32, u32),
) -> ChartBuilder<'a, 'b, BitMapBackend<'b, RGBPixel>> {
    let mut b = ChartBuilder::on(area);
    b.margin(margin)
        .x_label_area_size(x_labels)
        .y_label_area_size(y_labels);
    b
}

fn draw_arena(
    root: &Area<'_>,
    results: &ExperimentResults,
    seed: u64,
    course: &Course,
    paths: &[PathLine],
    footprint: &[(f64, f64)],
) -> Result<(), String> {
    let (w, _) = ARENA_PLOT_SIZE_PX;
    let (map, legend) = root.split_horizontally(w - LEGEND_PANEL_PX);
    let map = map
        .titled(
            &format!("Arena from above, seed {seed}"),
            (FONT_FAMILY, 26).into_font(),
        )
        .map_err(de)?;
    // The layout does not depend on the ranges: measure the plotting area, then choose ranges
    // with equal metres per pixel.
    let probe = map_chart_builder(&map, (20, 50, 70))
        .build_cartesian_2d(0f64..1f64, 0f64..1f64)
        .map_err(de)?;
    let px = probe.plotting_area().dim_in_pixel();
    let (x0, x1, y0, y1) = equal_scale(arena_bounds(course, paths), px);
    let mut chart = map_chart_builder(&map, (20, 50, 70))
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_desc("world x, m")
        .y_desc("world y, m")
        .x_label_formatter(&|v| tick(*v))
        .y_label_formatter(&|v| tick(*v))
        .label_style((FONT_FAMILY, 16))
        .axis_desc_style((FONT_FAMILY, 18))
        .light_line_style(RGBColor(235, 235, 235))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(de)?;
    if footprint.len() > 2 {
        let view = (x0, x1, y0, y1);
        let style = RGBColor(160, 160, 160).stroke_width(1);
        let closing = std::iter::once((footprint[footprint.len() - 1], footprint[0]));
        let segments = footprint.windows(2).map(|w| (w[0], w[1])).chain(closing);
        for (a, b) in segments.filter_map(|(a, b)| clip_segment(a, b, view)) {
            chart
                .draw_series(DashedLineSeries::new([a, b], 6, 4, style))
                .map_err(de)?;
        }
    }
    for o in &course.obstacles {
        let colour = match o.kind {
            ObstacleKind::Wall => WALL_RGB,
            ObstacleKind::Gateway => GATEWAY_RGB,
        };
        chart
            .draw_series(std::iter::once(Polygon::new(
                rect_corners(&o.footprint),
                rgb(colour).filled(),
            )))
            .map_err(de)?;
    }
    if let Some(m) = course.arena.floor_markers.first() {
        chart
            .draw_series(std::iter::once(Polygon::new(
                square(m.pose, m.side_m),
                BLACK.filled(),
            )))
            .map_err(de)?;
    }
    chart
        .draw_series(std::iter::once(Polygon::new(
            square(course.cube, course.cube_side_m),
            rgb(CUBE_RGB).filled(),
        )))
        .map_err(de)?;
    let s = course.start;
    let arrow = 0.06;
    let tip = (s.x + arrow * s.yaw.cos(), s.y + arrow * s.yaw.sin());
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(s.x, s.y), tip],
            rgb(START_RGB).stroke_width(3),
        )))
        .map_err(de)?;
    chart
        .draw_series(std::iter::once(Circle::new(
            (s.x, s.y),
            6,
            rgb(START_RGB).filled(),
        )))
        .map_err(de)?;
    draw_paths(&mut chart, paths, (x0, x1, y0, y1), &|p| p, 6)?;
    let (legend, inset) = legend.split_vertically(LEGEND_INSET_TOP_PX);
    draw_arena_legend(&legend, results, seed, paths, !footprint.is_empty())?;
    draw_end_inset(&inset, course, paths)
}

type XyChart<'a, 'b> = ChartContext<
    'a,
    BitMapBackend<'b, RGBPixel>,
    Cartesian2d<plotters::coord::types::RangedCoordf64, plotters::coord::types::RangedCoordf64>,
>;

/// The pieces of a polyline inside `view` (each a run of consecutive points).
fn clipped_runs(points: &[(f64, f64)], view: (f64, f64, f64, f64)) -> Vec<Vec<(f64, f64)>> {
    let mut runs: Vec<Vec<(f64, f64)>> = Vec::new();
    let mut open = false;
    for w in points.windows(2) {
        match clip_segment(w[0], w[1], view) {
            Some((a, b)) => {
                let run_continues = open && a == w[0];
                match runs.last_mut() {
                    Some(run) if run_continues => run.push(b),
                    _ => runs.push(vec![a, b]),
                }
                open = b == w[1];
            }
            None => open = false,
        }
    }
    runs
}

/// Draws the paths in layer order, clipped to `view` (coordinates after `to`), with a cross
/// of `cross_px` pixels where each path ends (when that is in view).
fn draw_paths(
    chart: &mut XyChart<'_, '_>,
    paths: &[PathLine],
    view: (f64, f64, f64, f64),
    to: &dyn Fn((f64, f64)) -> (f64, f64),
    cross_px: i32,
) -> Result<(), String> {
    let mut order: Vec<&PathLine> = paths.iter().collect();
    order.sort_by_key(|p| p.layer);
    for p in order {
        let style = rgb(p.colour).stroke_width(p.width);
        let points: Vec<(f64, f64)> = p.points.iter().map(|&q| to(q)).collect();
        for run in clipped_runs(&points, view) {
            if p.dashed {
                chart
                    .draw_series(DashedLineSeries::new(run, 8, 10, style))
                    .map_err(de)?;
            } else {
                chart.draw_series(LineSeries::new(run, style)).map_err(de)?;
            }
        }
        if let Some(&end) = points.last() {
            if clip_segment(end, end, view).is_some() {
                chart
                    .draw_series(std::iter::once(Cross::new(
                        end,
                        cross_px,
                        rgb(p.colour).stroke_width(2),
                    )))
                    .map_err(de)?;
            }
        }
    }
    Ok(())
}

/// A zoom on the start, where every path ends: millimetres from the start pose, equal scales.
fn draw_end_inset(area: &Area<'_>, course: &Course, paths: &[PathLine]) -> Result<(), String> {
    let s = course.start;
    let to_mm = |p: (f64, f64)| ((p.0 - s.x) * 1e3, (p.1 - s.y) * 1e3);
    let reach = paths
        .iter()
        .filter_map(|p| p.points.last())
        .map(|&e| {
            let q = to_mm(e);
            q.0.abs().max(q.1.abs())
        })
        .filter(|v| v.is_finite())
        .fold(0.0, f64::max);
    let half = (1.4 * reach).clamp(INSET_MIN_HALF_MM, INSET_MAX_HALF_MM);
    let area = area
        .titled(
            "zoom: where the runs end (mm from the start)",
            (FONT_FAMILY, 15).into_font(),
        )
        .map_err(de)?;
    let probe = map_chart_builder(&area, (10, 25, 45))
        .build_cartesian_2d(0f64..1f64, 0f64..1f64)
        .map_err(de)?;
    let view = equal_scale(
        (-half, half, -half, half),
        probe.plotting_area().dim_in_pixel(),
    );
    let mut chart = map_chart_builder(&area, (10, 25, 45))
        .build_cartesian_2d(view.0..view.1, view.2..view.3)
        .map_err(de)?;
    chart
        .configure_mesh()
        .x_labels(5)
        .y_labels(5)
        .x_label_formatter(&|v| format!("{v:.0}"))
        .y_label_formatter(&|v| format!("{v:.0}"))
        .label_style((FONT_FAMILY, 12))
        .light_line_style(RGBColor(240, 240, 240))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()
        .map_err(de)?;
    let arrow = 0.4 * half;
    chart
        .draw_series(std::iter::once(PathElement::new(
            vec![(0.0, 0.0), (arrow * s.yaw.cos(), arrow * s.yaw.sin())],
            rgb(START_RGB).stroke_width(2),
        )))
        .map_err(de)?;
    chart
        .draw_series(std::iter::once(Circle::new(
            (0.0, 0.0),
            4,
            rgb(START_RGB).filled(),
        )))
        .map_err(de)?;
    draw_paths(&mut chart, paths, view, &to_mm, 5)?;
    Ok(())
}

/// One entry of the arena legend.
enum Swatch {
    Line([u8; 3], bool),
    Fill([u8; 3]),
    Dot([u8; 3]),
}

fn draw_arena_legend(
    area: &Area<'_>,
    results: &ExperimentResults,
    seed: u64,
    paths: &[PathLine],
    footprint: bool,
) -> Result<(), String> {
    let mut entries: Vec<(Swatch, String)> = paths
        .iter()
        .map(|p| (Swatch::Line(p.colour, p.dashed), p.label.to_string()))
        .collect();
    for (kind, colour, label) in [
        (ObstacleKind::Wall, WALL_RGB, "wall"),
        (ObstacleKind::Gateway, GATEWAY_RGB, "gateway brick"),
    ] {
        if results
            .config
            .course
            .obstacles
            .iter()
            .any(|o| o.kind == kind)
        {
            entries.push((Swatch::Fill(colour), label.into()));
        }
    }
    entries.push((Swatch::Fill(CUBE_RGB), "cube (start position)".into()));
    entries.push((Swatch::Fill([0, 0, 0]), "world marker".into()));
    entries.push((Swatch::Dot(START_RGB), "start pose".into()));
    if footprint {
        entries.push((Swatch::Line([160, 160, 160], true), "camera's view".into()));
    }
    let text = (FONT_FAMILY, 17).into_font().color(&BLACK);
    let x = 10;
    let mut y = 70;
    for (swatch, label) in &entries {
        let mid = y + 9;
        match *swatch {
            Swatch::Line(c, dashed) => {
                if dashed {
                    for k in 0..3 {
                        area.draw(&PathElement::new(
                            vec![(x + k * 14, mid), (x + k * 14 + 9, mid)],
                            rgb(c).stroke_width(3),
                        ))
                        .map_err(de)?;
                    }
                } else {
                    area.draw(&PathElement::new(
                        vec![(x, mid), (x + 38, mid)],
                        rgb(c).stroke_width(3),
                    ))
                    .map_err(de)?;
                }
            }
            Swatch::Fill(c) => {
                area.draw(&Rectangle::new(
                    [(x + 8, y + 1), (x + 30, y + 17)],
                    rgb(c).filled(),
                ))
                .map_err(de)?;
            }
            Swatch::Dot(c) => {
                area.draw(&Circle::new((x + 19, mid), 6, rgb(c).filled()))
                    .map_err(de)?;
            }
        }
        area.draw(&Text::new(label.clone(), (x + 50, y), text.clone()))
            .map_err(de)?;
        y += 30;
    }
    y += 20;
    let small = (FONT_FAMILY, 16).into_font().color(&BLACK);
    for c in Condition::ALL {
        if let Some(r) = find_run(results, seed, c) {
            let line = end_caption(c, seed, r);
            area.draw(&Text::new(line, (x, y), small.clone()))
                .map_err(de)?;
            y += 24;
        }
    }
    area.draw(&Text::new(
        "crosses: where each path ends".to_string(),
        (x, y + 10),
        small,
    ))
    .map_err(de)?;
    Ok(())
}

/// The arena plot's caption line of one run, at the demo table's precision (0.1 mm, 0.01°),
/// so that a one-seed table and the plot show the same numbers.
fn end_caption(c: Condition, seed: u64, r: &RunResult) -> String {
    format!(
        "{}, seed {seed}: end {:.1} mm, {:.2}° off",
        c.name(),
        r.final_position_error_m * 1e3,
        r.final_heading_error_rad.to_degrees()
    )
}

/// A run's errors against time: (t, mm) and (t, degrees), finite samples only, clamped to
/// the log-axis floors.
struct ErrorSeries {
    condition: Condition,
    position: Vec<(f64, f64)>,
    heading: Vec<(f64, f64)>,
}

impl ErrorSeries {
    fn values(&self, heading: bool) -> &[(f64, f64)] {
        if heading {
            &self.heading
        } else {
            &self.position
        }
    }
}

fn error_series(run: &RunResult) -> ErrorSeries {
    let mut position = Vec::with_capacity(run.trace.len());
    let mut heading = Vec::with_capacity(run.trace.len());
    for s in &run.trace {
        let e_mm = (s.truth.x - s.believed.x).hypot(s.truth.y - s.believed.y) * 1e3;
        let e_deg = wrap_angle(s.truth.yaw - s.believed.yaw).abs().to_degrees();
        if s.t_s.is_finite() && e_mm.is_finite() {
            position.push((s.t_s, e_mm.max(POSITION_FLOOR_MM)));
        }
        if s.t_s.is_finite() && e_deg.is_finite() {
            heading.push((s.t_s, e_deg.max(HEADING_FLOOR_DEG)));
        }
    }
    ErrorSeries {
        condition: run.condition,
        position,
        heading,
    }
}

fn condition_rgb(c: Condition) -> [u8; 3] {
    match c {
        Condition::Odometry => ODOMETRY_TRUE_RGB,
        Condition::Camera => CAMERA_TRUE_RGB,
    }
}

fn draw_errors(
    root: &Area<'_>,
    results: &ExperimentResults,
    series: &[ErrorSeries],
    t_max: f64,
) -> Result<(), String> {
    let seeds = results.config.seeds.len();
    let root = root
        .titled(
            &format!(
                "Localization error against time ({seeds} seed{}, both conditions)",
                plural(seeds)
            ),
            (FONT_FAMILY, 26).into_font(),
        )
        .map_err(de)?;
    let panels = root.split_evenly((2, 1));
    let specs = [
        (
            "position error |true − believed|, mm",
            POSITION_FLOOR_MM,
            false,
        ),
        (
            "heading error |true − believed|, °",
            HEADING_FLOOR_DEG,
            true,
        ),
    ];
    for (panel, (desc, floor, heading)) in panels.iter().zip(specs) {
        let top = series
            .iter()
            .flat_map(|s| s.values(heading).iter().map(|p| p.1))
            .fold(floor, f64::max);
        let hi = (top * 1.5).max(floor * 10.0);
        let mut chart = ChartBuilder::on(panel)
            .margin(15)
            .x_label_area_size(45)
            .y_label_area_size(80)
            .build_cartesian_2d(0f64..t_max, (floor..hi).log_scale())
            .map_err(de)?;
        chart
            .configure_mesh()
            .x_desc("time, s")
            .y_desc(desc)
            .y_label_formatter(&|v| format!("{v}"))
            .label_style((FONT_FAMILY, 15))
            .axis_desc_style((FONT_FAMILY, 17))
            .light_line_style(RGBColor(238, 238, 238))
            .bold_line_style(RGBColor(215, 215, 215))
            .draw()
            .map_err(de)?;
        for c in Condition::ALL {
            let runs: Vec<&ErrorSeries> = series.iter().filter(|s| s.condition == c).collect();
            let colour = rgb(condition_rgb(c));
            for (i, s) in runs.iter().enumerate() {
                let pts = s.values(heading).to_vec();
                if pts.is_empty() {
                    continue;
                }
                let drawn = chart
                    .draw_series(LineSeries::new(pts, colour.stroke_width(1)))
                    .map_err(de)?;
                if i == 0 {
                    let label = format!("{} ({} run{})", c.name(), runs.len(), plural(runs.len()));
                    drawn.label(label).legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(3))
                    });
                }
            }
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::UpperLeft)
            .label_font((FONT_FAMILY, 16))
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .draw()
            .map_err(de)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::course::{CubeState, Obstacle};
    use crate::experiment::ExperimentConfig;

    fn config(seeds: Vec<u64>) -> ExperimentConfig {
        let mut c = ExperimentConfig::default_demo(0).unwrap();
        c.seeds = seeds;
        c
    }

    /// A run out along y = 0.25 and back, the believed path offset by `offset_m` sideways
    /// (growing with time for odometry, constant for the camera).
    fn run(seed: u64, condition: Condition, offset_m: f64) -> RunResult {
        let n = 200;
        let trace: Vec<TraceSample> = (0..n)
            .map(|i| {
                let f = i as f64 / (n - 1) as f64;
                let out = if f < 0.5 { 2.0 * f } else { 2.0 - 2.0 * f };
                let x = 0.05 + 0.75 * out;
                let drift = match condition {
                    Condition::Odometry => offset_m * f,
                    Condition::Camera => offset_m,
                };
                let truth = Pose2::new(x, 0.25 - 2.0 * drift, 0.1 * f);
                let believed = Pose2::new(x, 0.25 + drift, 0.0);
                TraceSample {
                    t_s: 30.0 * f,
                    truth,
                    believed,
                    odometry: believed,
                    seen: condition == Condition::Camera,
                    clearance_m: 0.1,
                    cube: CubeState::OnFloor,
                }
            })
            .collect();
        RunResult {
            seed,
            condition,
            completed: true,
            final_position_error_m: offset_m,
            final_heading_error_rad: 0.1,
            heading_error_after_turns_rad: 0.05,
            min_clearance_m: 0.05,
            collisions: 0,
            frames: 100,
            frames_seen: 90,
            duration_s: 30.0,
            trace,
        }
    }

    fn results() -> ExperimentResults {
        let mut runs = Vec::new();
        for (seed, odo) in [(1u64, 0.04), (2, 0.08), (3, 0.06)] {
            runs.push(run(seed, Condition::Odometry, odo));
            runs.push(run(seed, Condition::Camera, 0.004));
        }
        let mut config = config(vec![1, 2, 3]);
        for (kind, x, y, length_m) in [
            (ObstacleKind::Wall, 0.45, 0.42, 0.8),
            (ObstacleKind::Gateway, 0.5, 0.08, 0.06),
        ] {
            config.course.obstacles.push(Obstacle {
                kind,
                footprint: Rect {
                    centre: Pose2::new(x, y, 0.0),
                    length_m,
                    width_m: 0.04,
                },
                height_m: 0.05,
                reflectance: 0.5,
            });
        }
        ExperimentResults { config, runs }
    }

    fn count_rgb(img: &RgbImage, c: [u8; 3]) -> usize {
        img.pixels().filter(|p| p.0 == c).count()
    }

    fn assert_not_uniform(img: &RgbImage) {
        let first = img.get_pixel(0, 0);
        assert!(img.pixels().any(|p| p != first), "uniform image");
    }

    #[test]
    fn the_end_caption_has_the_tables_precision() {
        // The demo table prints 0.3 mm and 0.12°; the caption once rounded them to "0 mm".
        let mut r = run(4, Condition::Camera, 0.0003);
        r.final_heading_error_rad = 0.12f64.to_radians();
        assert_eq!(
            end_caption(Condition::Camera, 4, &r),
            "camera, seed 4: end 0.3 mm, 0.12° off"
        );
    }

    #[test]
    fn arena_png_has_the_stated_size_and_every_path_colour() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("arena.png");
        arena_plot(&results(), 2, &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), ARENA_PLOT_SIZE_PX);
        assert_not_uniform(&img);
        for (name, c) in [
            ("odometry true", ODOMETRY_TRUE_RGB),
            ("odometry believed", ODOMETRY_BELIEVED_RGB),
            ("camera true", CAMERA_TRUE_RGB),
            ("camera believed", CAMERA_BELIEVED_RGB),
            ("cube", CUBE_RGB),
            ("wall", WALL_RGB),
            ("gateway", GATEWAY_RGB),
            ("start", START_RGB),
        ] {
            let n = count_rgb(&img, c);
            // Legend swatches alone are about 100 pixels; a drawn path adds hundreds more.
            assert!(n > 200, "{name}: {n} pixels of {c:?}");
        }
    }

    #[test]
    fn arena_axes_have_equal_metres_per_pixel() {
        let b = equal_scale((0.0, 1.0, 0.0, 0.2), (800, 600));
        let sx = (b.1 - b.0) / 800.0;
        let sy = (b.3 - b.2) / 600.0;
        assert!((sx - sy).abs() < 1e-12 * sx, "{sx} vs {sy}");
        assert!(
            b.0 <= 0.0 && b.1 >= 1.0 && b.2 <= 0.0 && b.3 >= 0.2,
            "{b:?}"
        );
    }

    #[test]
    fn segments_are_clipped_to_the_view() {
        let view = (0.0, 1.0, 0.0, 1.0);
        assert_eq!(
            clip_segment((-1.0, 0.5), (2.0, 0.5), view),
            Some(((0.0, 0.5), (1.0, 0.5)))
        );
        assert_eq!(clip_segment((-1.0, 2.0), (2.0, 2.0), view), None);
        assert_eq!(
            clip_segment((0.2, 0.2), (0.4, 0.6), view),
            Some(((0.2, 0.2), (0.4, 0.6)))
        );
    }

    #[test]
    fn polylines_are_clipped_into_runs() {
        let view = (0.0, 1.0, 0.0, 1.0);
        let pts = [
            (0.5, 0.5),
            (0.6, 0.5),
            (2.0, 0.5),
            (3.0, 0.5),
            (0.7, 0.5),
            (0.8, 0.5),
        ];
        let runs = clipped_runs(&pts, view);
        assert_eq!(
            runs,
            vec![
                vec![(0.5, 0.5), (0.6, 0.5), (1.0, 0.5)],
                vec![(1.0, 0.5), (0.7, 0.5), (0.8, 0.5)]
            ]
        );
        assert!(clipped_runs(&[(0.5, 0.5)], view).is_empty());
    }

    #[test]
    fn camera_footprint_surrounds_the_camera_nadir() {
        let course = Course::default_course().unwrap();
        let ring = camera_footprint(&course);
        assert_eq!(ring.len(), 4 * FOOTPRINT_POINTS_PER_SIDE as usize);
        let t = course.arena.T_world_cam.translation();
        let (xs, ys): (Vec<f64>, Vec<f64>) = ring.iter().copied().unzip();
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(
            min(&xs) < t.x && t.x < max(&xs),
            "x {:?}",
            (min(&xs), max(&xs))
        );
        assert!(
            min(&ys) < t.y && t.y < max(&ys),
            "y {:?}",
            (min(&ys), max(&ys))
        );
    }

    #[test]
    fn error_png_has_the_stated_size_and_both_condition_colours() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("errors.png");
        error_plot(&results(), &path).unwrap();
        let img = image::open(&path).unwrap().to_rgb8();
        assert_eq!(img.dimensions(), ERROR_PLOT_SIZE_PX);
        assert_not_uniform(&img);
        for c in [ODOMETRY_TRUE_RGB, CAMERA_TRUE_RGB] {
            let n = count_rgb(&img, c);
            assert!(n > 200, "{n} pixels of {c:?}");
        }
    }

    #[test]
    fn typical_seed_is_the_median_odometry_run() {
        assert_eq!(typical_seed(&results()), Some(3));
        let empty = ExperimentResults {
            config: config(vec![]),
            runs: vec![],
        };
        assert_eq!(typical_seed(&empty), None);
    }

    #[test]
    fn a_missing_seed_is_an_error() {
        let err = arena_image(&results(), 99).unwrap_err();
        assert!(
            matches!(err, PlotError::MissingSeed { seed: 99, .. }),
            "{err}"
        );
    }

    #[test]
    fn empty_traces_give_an_arena_plot_and_an_error_plot_error() {
        let mut r = results();
        r.runs.truncate(1);
        r.runs[0].trace.clear();
        let img = arena_image(&r, 1).unwrap();
        assert_eq!(img.dimensions(), ARENA_PLOT_SIZE_PX);
        assert!(matches!(
            error_image(&r).unwrap_err(),
            PlotError::NoTraces { runs: 1 }
        ));
    }

    #[test]
    fn a_single_run_or_single_sample_plots() {
        let mut r = results();
        r.runs.truncate(1);
        assert_eq!(arena_image(&r, 1).unwrap().dimensions(), ARENA_PLOT_SIZE_PX);
        assert_eq!(error_image(&r).unwrap().dimensions(), ERROR_PLOT_SIZE_PX);
        r.runs[0].trace.truncate(1);
        assert_eq!(arena_image(&r, 1).unwrap().dimensions(), ARENA_PLOT_SIZE_PX);
        assert_eq!(error_image(&r).unwrap().dimensions(), ERROR_PLOT_SIZE_PX);
    }

    #[test]
    fn non_finite_samples_are_skipped() {
        let mut r = results();
        r.runs[0].trace[5].truth.x = f64::NAN;
        r.runs[0].trace[6].t_s = f64::INFINITY;
        r.runs[1].trace[7].believed.yaw = f64::NAN;
        assert!(arena_image(&r, 1).is_ok());
        assert!(error_image(&r).is_ok());
    }

    #[test]
    fn unwritable_path_names_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("missing").join("arena.png");
        let err = arena_plot(&results(), 1, &path).unwrap_err();
        assert!(err.to_string().contains("missing"), "{err}");
    }
}
