//! Chessboard inner-corner detection, a replacement for OpenCV's `findChessboardCorners`
//! (flags `ADAPTIVE_THRESH | NORMALIZE_IMAGE`) with the same found/not-found rule for a whole
//! board and the same corner order.
//!
//! Not OpenCV's quad linking. Corners are saddle points of the working image (box-downsampled
//! above `max_working_side`, binomially blurred): maxima of `Ixy² − Ixx·Iyy`, thinned by
//! distance and kept when a small ring around them is point-symmetric with four sectors (an
//! X-junction; edges and the L-corners of the board's outline are not). The board is grown as
//! a lattice from a seed (lattice-like candidates first: two opposite neighbour pairs),
//! predicting each next corner from the ones found (extrapolation or parallelogram); where no
//! candidate is near a prediction, the strongest response there is taken if strong enough.
//! The lattice is then cleaned (the four squares around each corner must alternate dark and
//! bright, the corner must be point-symmetric at a quarter of the spacing, stray half-empty
//! outer rows go) and the board is found only when exactly `cols × rows` corners remain
//! (either way round): a partial board, or a larger board than asked for, is not found (OpenCV
//! sometimes returns a sub-board then). Then, as OpenCV: sub-pixel refinement, the monotony
//! check, the 8-pixel border rule, and OpenCV's corner order (module `order`).
//!
//! Early rejection: a flat working image, fewer candidates than corners, or fewer than a
//! quarter of the interior corners' count of lattice-like candidates return `None` before
//! any lattice is grown.
//!
//! Coarse first: when the working image would still be at least `coarse_min_side` pixels
//! with twice the downsampling, the search runs there first (a quarter of the pixel work; the
//! squares of most calibration photos are large). A board found there is kept only when the
//! normal search could not answer otherwise: every corner passes the normal search's lattice
//! tests on the normal working image, and beyond no side do a third of the next corners pass
//! them (a larger or cut pattern). Otherwise, or when nothing is found, the normal search
//! decides. Odd×odd boards skip the coarse search (their order replays pixel-level
//! detail, see `order`).

mod grid;
mod order;
mod response;

use crate::imgproc::{corner_subpix, SubpixCriteria, SubpixError};
use grid::{Grower, RingTest, SpatialIndex};
use image::GrayImage;
use nalgebra::{Point2, Vector2};
use thiserror::Error;

/// Inner-corner counts of a chessboard (OpenCV's patternSize: cols = corners per row).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BoardSize {
    /// Inner corners per row (OpenCV's `patternSize.width`).
    pub cols: usize,
    /// Rows of inner corners (OpenCV's `patternSize.height`).
    pub rows: usize,
}

impl BoardSize {
    /// Inner corners in all, `cols · rows`.
    pub fn corners(&self) -> usize {
        self.cols * self.rows
    }

    fn validate(&self) -> Result<(), ChessboardError> {
        if self.cols <= 2 || self.rows <= 2 || self.cols > MAX_SIDE || self.rows > MAX_SIDE {
            return Err(ChessboardError::BoardSize {
                cols: self.cols,
                rows: self.rows,
            });
        }
        Ok(())
    }
}

/// Largest inner-corner count per side accepted (far beyond any printed board).
const MAX_SIDE: usize = 1000;

impl std::str::FromStr for BoardSize {
    type Err = ChessboardError;

    /// `"9x6"` or `"9X6"`: corners per row, then rows; both must be above 2.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        let bad = || ChessboardError::BoardSizeSyntax {
            text: s.to_string(),
        };
        let (a, b) = s.trim().split_once(['x', 'X']).ok_or_else(bad)?;
        let cols: usize = a.trim().parse().map_err(|_| bad())?;
        let rows: usize = b.trim().parse().map_err(|_| bad())?;
        let size = BoardSize { cols, rows };
        size.validate()?;
        Ok(size)
    }
}

impl std::fmt::Display for BoardSize {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}x{}", self.cols, self.rows)
    }
}

/// Why the chessboard search cannot run.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ChessboardError {
    /// Both inner-corner counts must be above 2 (OpenCV's rule) and at most 1000.
    #[error("board size {cols}x{rows}: both inner-corner counts must be in 3..=1000")]
    BoardSize {
        /// Corners per row given.
        cols: usize,
        /// Rows given.
        rows: usize,
    },
    /// The text is not `COLSxROWS`.
    #[error("board size {text:?} is not COLSxROWS (inner corners, e.g. 9x6)")]
    BoardSizeSyntax {
        /// The text given.
        text: String,
    },
    /// The image is too small to hold a board away from OpenCV's 8-pixel border.
    #[error(
        "image {width}x{height} is too small for a chessboard (needs at least {min}x{min} pixels)"
    )]
    ImageTooSmall {
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
        /// Smallest side accepted, pixels.
        min: u32,
    },
    /// A parameter is out of range.
    #[error("chessboard parameter {name} = {value} is out of range ({limit})")]
    Param {
        /// Field name.
        name: &'static str,
        /// Value given.
        value: f64,
        /// The rule broken.
        limit: &'static str,
    },
    /// The sub-pixel refinement refused the input.
    #[error(transparent)]
    Subpix(#[from] SubpixError),
}

/// Smallest image side accepted, pixels: two 8-pixel borders and room for three squares.
pub const MIN_IMAGE_SIDE: u32 = 24;

/// OpenCV's border rule: a corner within this many pixels of the image edge rejects the board.
pub const OPENCV_BORDER_PX: f64 = 8.0;

/// Half-window of the usual calibration refinement (`cornerSubPix(gray, c, (11, 11), ...)`),
/// pixels: a 23×23 window.
pub const CALIB_SUBPIX_HALF_WINDOW: usize = 11;

/// Smallest half-window of [`adaptive_half_windows`], pixels: below 4 (a 9×9 window) a
/// start that is 2-3 px off, as findChessboardCorners' can be on a fisheye rim, may wander to
/// a wrong corner (up to 3.5 px off on the rendered T265-like set with 2 and 3).
pub const MIN_SUBPIX_HALF_WINDOW: usize = 4;

/// Stop rule of the usual calibration refinement: 30 iterations or 0.001 px.
pub const CALIB_SUBPIX_CRITERIA: SubpixCriteria = SubpixCriteria {
    max_iterations: 30,
    epsilon: 0.001,
};

/// Knobs of [`find_chessboard`]; the defaults match OpenCV's decisions on the test photos.
#[derive(Debug, Clone, PartialEq)]
pub struct ChessboardParams {
    /// Images whose larger side exceeds this are box-downsampled by `ceil(side / this)` for the
    /// search (pixels); corners are refined at full resolution.
    pub max_working_side: u32,
    /// Search a working image of twice the downsampling first when its larger side is still at
    /// least this many pixels (0 = never); see the module doc for when its answer is kept.
    /// Boards with large squares (most calibration photos) then cost about half; boards too
    /// small for the coarse image, and images without a board, cost more (a board-free 1080p
    /// photo about 2.6 ms instead of 2.1 ms). The coarse image is summed from the normal one.
    pub coarse_min_side: u32,
    /// Smallest `sqrt` saddle response of a candidate, grey levels per pixel².
    pub min_strength: f32,
    /// Smallest saddle response relative to the strongest in the image.
    pub relative_strength: f32,
    /// Candidates closer than this to a stronger one are dropped (working pixels); corners
    /// closer than about twice this are not found.
    pub min_distance: f32,
    /// Radius of the X-corner test every candidate must pass before the lattice search,
    /// working pixels.
    pub prefilter_radius: f32,
    /// At most this many candidates (strongest kept).
    pub max_candidates: usize,
    /// At most this many seeds are tried.
    pub max_seeds: usize,
    /// Ring radius of a second X-corner test while growing, as a fraction of the local corner
    /// spacing (0 = off: the candidates already passed the test at `prefilter_radius` and the
    /// lattice is checked square by square).
    pub ring_radius_fraction: f32,
    /// Grey levels between the ring's darkest and brightest sample, at least.
    pub min_contrast: f32,
    /// Largest mean difference of opposite ring samples, as a fraction of the contrast.
    pub max_asymmetry: f32,
    /// Sub-pixel refinement at full resolution: half-window as a fraction of the smallest
    /// corner spacing, clamped to `2..=refine_max_half_window` pixels.
    pub refine_window_fraction: f64,
    /// Largest refinement half-window, pixels.
    pub refine_max_half_window: usize,
    /// Stop rule of that refinement.
    pub refine_criteria: SubpixCriteria,
}

impl Default for ChessboardParams {
    fn default() -> Self {
        Self {
            max_working_side: 1280,
            coarse_min_side: 320,
            min_strength: 2.0,
            relative_strength: 0.06,
            min_distance: 5.0,
            prefilter_radius: 3.0,
            max_candidates: 1500,
            max_seeds: 20,
            ring_radius_fraction: 0.0,
            min_contrast: 12.0,
            max_asymmetry: 0.3,
            refine_window_fraction: 0.2,
            refine_max_half_window: 6,
            refine_criteria: SubpixCriteria {
                max_iterations: 30,
                epsilon: 0.01,
            },
        }
    }
}

impl ChessboardParams {
    fn validate(&self) -> Result<(), ChessboardError> {
        let check = |ok: bool, name: &'static str, value: f64, limit: &'static str| {
            if ok {
                Ok(())
            } else {
                Err(ChessboardError::Param { name, value, limit })
            }
        };
        check(
            self.max_working_side >= 64,
            "max_working_side",
            f64::from(self.max_working_side),
            "at least 64",
        )?;
        check(
            self.min_strength.is_finite() && self.min_strength >= 0.0,
            "min_strength",
            f64::from(self.min_strength),
            "finite, >= 0",
        )?;
        check(
            (0.0..1.0).contains(&self.relative_strength),
            "relative_strength",
            f64::from(self.relative_strength),
            "in [0, 1)",
        )?;
        check(
            (0.0..0.5).contains(&self.ring_radius_fraction),
            "ring_radius_fraction",
            f64::from(self.ring_radius_fraction),
            "in [0, 0.5)",
        )?;
        check(
            self.min_contrast.is_finite() && self.min_contrast >= 0.0,
            "min_contrast",
            f64::from(self.min_contrast),
            "finite, >= 0",
        )?;
        check(
            self.max_asymmetry > 0.0 && self.max_asymmetry <= 1.0,
            "max_asymmetry",
            f64::from(self.max_asymmetry),
            "in (0, 1]",
        )?;
        check(
            self.refine_window_fraction > 0.0 && self.refine_window_fraction < 0.5,
            "refine_window_fraction",
            self.refine_window_fraction,
            "in (0, 0.5)",
        )?;
        check(
            self.refine_max_half_window >= 2,
            "refine_max_half_window",
            self.refine_max_half_window as f64,
            "at least 2",
        )
    }
}

/// Finds the inner corners of a `board` chessboard in `gray`: `Ok(None)` when the whole board
/// is not there, else `cols · rows` corners (pixels, centres at integers), row by row in
/// OpenCV's order (corner 0 and row direction as `findChessboardCorners`; see the module
/// doc for odd×odd boards), refined to sub-pixel precision (cornerSubPix, half-window a fifth
/// of the corner spacing, 2..=6 px).
pub fn find_chessboard(
    gray: &GrayImage,
    board: BoardSize,
    params: &ChessboardParams,
) -> Result<Option<Vec<Point2<f64>>>, ChessboardError> {
    board.validate()?;
    params.validate()?;
    let (w, h) = gray.dimensions();
    if w < MIN_IMAGE_SIDE || h < MIN_IMAGE_SIDE {
        return Err(ChessboardError::ImageTooSmall {
            width: w,
            height: h,
            min: MIN_IMAGE_SIDE,
        });
    }
    let factor = w.max(h).div_ceil(params.max_working_side).max(1) as usize;
    let normal = response::working_image(gray, factor);
    let coarse = 2 * factor;
    // Odd×odd boards stay on the normal search: their order replays rounding-level detail of
    // OpenCV's quads (see `order`), matched against the normal search's candidates.
    let odd_odd = board.cols % 2 == 1 && board.rows % 2 == 1;
    if params.coarse_min_side > 0
        && !odd_odd
        && (w.max(h) as usize) / coarse >= params.coarse_min_side as usize
    {
        let halved = normal
            .halved(factor)
            .unwrap_or_else(|| response::working_image(gray, coarse));
        let verify = Some((factor, &normal));
        match find_at(gray, &halved, board, params, coarse, verify)? {
            Answer::Board(corners) => return Ok(Some(corners)),
            Answer::Unseen(corners) => {
                return Ok(find_at(gray, &normal, board, params, factor, None)?
                    .corners()
                    .or(Some(corners)))
            }
            Answer::None => {}
        }
    }
    Ok(find_at(gray, &normal, board, params, factor, None)?.corners())
}

/// [`find_chessboard`] on `working`, the working image of downsampling `factor`. With
/// `verify` (the coarse search: the normal search's factor and working image), a complete
/// lattice is refined at full resolution first (OpenCV's order is then read from the refined
/// corners: the coarse candidates are too rough for its tie rules), and the board is not
/// found when the normal search might answer otherwise ([`doubtful`]).
fn find_at(
    gray: &GrayImage,
    working: &response::Working<'_>,
    board: BoardSize,
    params: &ChessboardParams,
    factor: usize,
    verify: Option<(usize, &response::Working<'_>)>,
) -> Result<Answer, ChessboardError> {
    if working.contrast() < params.min_contrast {
        return Ok(Answer::None);
    }
    let work = &working.img;
    let (cands, saddle) = response::candidates(
        working,
        params.min_strength,
        params.relative_strength,
        params.min_distance,
        params.max_candidates,
    );
    let cands = response::x_corners(
        work,
        &cands,
        params.prefilter_radius,
        params.min_contrast,
        params.max_asymmetry,
    );
    let n = board.corners();
    if cands.len() < n {
        return Ok(Answer::None);
    }
    let index = SpatialIndex::new(&cands, work.width, work.height, 32.0);
    let ring = RingTest {
        radius_fraction: params.ring_radius_fraction,
        min_radius: 1.5,
        min_contrast: params.min_contrast,
        max_asymmetry: params.max_asymmetry,
    };
    let max_extent = board.cols.max(board.rows) as i32 + 6;
    let mut grower = Grower::new(
        work,
        &cands,
        &index,
        ring,
        &saddle,
        params.min_strength,
        max_extent,
    );
    let mut used = vec![false; cands.len()];
    let reach = work.width.max(work.height) as f32 / 4.0;
    // Seeds: candidates whose nearest neighbours come in opposite pairs (an interior board
    // corner has two) first, strongest first within each group; texture rarely does.
    let nearest: Vec<Vec<(usize, f32)>> = (0..cands.len())
        .map(|i| {
            let mut r = 16.0f32;
            loop {
                let near = grower.neighbours(i, r, 8);
                if near.len() >= 6 || r >= reach {
                    return near;
                }
                r = (2.0 * r).min(reach);
            }
        })
        .collect();
    let mut order: Vec<usize> = (0..cands.len()).collect();
    let pairs: Vec<(usize, usize)> = (0..cands.len())
        .map(|i| opposite_pairs(&cands, i, &nearest[i]))
        .collect();
    order.sort_by_key(|&i| std::cmp::Reverse(pairs[i].0.min(2)));
    // Early rejection: a board has (cols − 2)·(rows − 2) interior corners with two opposite
    // neighbour pairs; fewer than a quarter of that many lattice-like candidates means no board.
    // Either kind of pair counts (a steeply tilted board has few symmetric ones).
    let lattice_like = pairs.iter().filter(|p| p.0.max(p.1) >= 2).count();
    if lattice_like * 4 < (board.cols - 2) * (board.rows - 2) {
        return Ok(Answer::None);
    }
    let mut attempts = 0;
    for seed in order {
        if used[seed] {
            continue;
        }
        attempts += 1;
        if attempts > params.max_seeds {
            break;
        }
        let near = &nearest[seed];
        let Some((a, b)) = pick_axes(&cands, seed, near) else {
            continue;
        };
        if !seed_squares_alternate(work, &cands, seed, a, b, params.min_contrast) {
            continue;
        }
        let Some(mut lattice) = grower.grow(seed, a, b) else {
            continue;
        };
        grid::clean(&mut lattice, &grower, params.min_contrast);
        for &c in lattice.cells.values() {
            if c < used.len() {
                used[c] = true;
            }
        }
        if lattice.cells.len() != n {
            continue;
        }
        let (i0, i1, j0, j1) = lattice.bounds();
        let (ni, nj) = ((i1 - i0 + 1) as usize, (j1 - j0 + 1) as usize);
        if ni * nj != n
            || !((ni == board.cols && nj == board.rows) || (ni == board.rows && nj == board.cols))
        {
            continue;
        }
        // grid[j][i] in working pixels.
        let grid: Vec<Vec<Point2<f32>>> = (j0..=j1)
            .map(|j| {
                (i0..=i1)
                    .map(|i| {
                        let c = grower.point(lattice.cells[&(i, j)]);
                        Point2::new(c.x, c.y)
                    })
                    .collect()
            })
            .collect();
        let (grid, doubt) = match verify {
            Some((fine, fine_work)) => {
                let Ok(full) = refined_grid(gray, factor, &grid, params) else {
                    return Ok(Answer::None);
                };
                let doubt = doubtful(gray, &fine_work.img, work, fine, &full, params);
                if doubt == Doubt::Defer {
                    return Ok(Answer::None);
                }
                let grid = full
                    .iter()
                    .map(|row| row.iter().map(|&p| to_working(p, factor)).collect())
                    .collect();
                (grid, doubt)
            }
            None => (grid, Doubt::None),
        };
        // A blurred board (unseen at the normal resolution) is refined with twice the window:
        // the blur spreads each corner wider than the normal window sees.
        let scale = if doubt == Doubt::Unseen { 2 } else { 1 };
        return Ok(
            match finish(gray, work, factor, board, &grid, params, scale)? {
                None => Answer::None,
                Some(c) if doubt == Doubt::None => Answer::Board(c),
                Some(c) => Answer::Unseen(c),
            },
        );
    }
    Ok(Answer::None)
}

/// What [`find_at`] found.
#[derive(Debug, Clone, PartialEq)]
enum Answer {
    /// No board.
    None,
    /// A board (the normal search's, or the coarse search's where the normal search would
    /// find the same).
    Board(Vec<Point2<f64>>),
    /// The coarse search's board, most of whose corners fail the normal search's tests at the
    /// normal resolution ([`Doubt::Unseen`]): the answer where the normal search finds none.
    Unseen(Vec<Point2<f64>>),
}

impl Answer {
    /// The corners of a board found, either kind.
    fn corners(self) -> Option<Vec<Point2<f64>>> {
        match self {
            Answer::None => None,
            Answer::Board(c) | Answer::Unseen(c) => Some(c),
        }
    }
}

/// Opposite neighbours on a foreshortened board (steep tilt, a fisheye rim): the squares
/// shrink along a row, so the two neighbours of a corner lie on a line through it (within
/// this cosine, 10°) at distances up to [`OPPOSITE_RATIO`] apart.
const OPPOSITE_COS: f32 = 0.985;

/// Largest ratio of the two distances of [`OPPOSITE_COS`]'s opposite neighbours.
const OPPOSITE_RATIO: f32 = 1.6;

/// How many pairs of `near` lie on opposite sides of candidate `i`: (`a + b ≈ 2i` within a
/// fifth of their distance, which orders the seeds; on a line through it at distances within
/// [`OPPOSITE_RATIO`], which also counts foreshortened corners for the early rejection).
fn opposite_pairs(
    cands: &[response::Candidate],
    i: usize,
    near: &[(usize, f32)],
) -> (usize, usize) {
    let s = cands[i];
    let mut n = (0, 0);
    for (k, &(a, da)) in near.iter().enumerate() {
        for &(b, db) in &near[k + 1..] {
            let ex = cands[a].x + cands[b].x - 2.0 * s.x;
            let ey = cands[a].y + cands[b].y - 2.0 * s.y;
            let (ax, ay) = (cands[a].x - s.x, cands[a].y - s.y);
            let (bx, by) = (cands[b].x - s.x, cands[b].y - s.y);
            let cos = (ax * bx + ay * by) / (da * db);
            if (ex * ex + ey * ey).sqrt() < 0.2 * da.min(db) {
                n.0 += 1;
            }
            if cos < -OPPOSITE_COS && da.max(db) < OPPOSITE_RATIO * da.min(db) {
                n.1 += 1;
            }
        }
    }
    n
}

/// The two lattice directions at a seed: its nearest neighbour, and the nearest one not
/// along that direction (angle 45°..135°, length ratio within 1:3).
fn pick_axes(
    cands: &[response::Candidate],
    seed: usize,
    near: &[(usize, f32)],
) -> Option<(usize, usize)> {
    let s = cands[seed];
    for &(a, da) in near.iter().take(2) {
        let (ax, ay) = (cands[a].x - s.x, cands[a].y - s.y);
        for &(b, db) in near {
            if b == a || db > 3.0 * da || da > 3.0 * db {
                continue;
            }
            let (bx, by) = (cands[b].x - s.x, cands[b].y - s.y);
            let cos = (ax * bx + ay * by) / (da * db);
            if cos.abs() < std::f32::consts::FRAC_1_SQRT_2 {
                return Some((a, b));
            }
        }
    }
    None
}

/// Whether the four squares around `seed`, spanned by its neighbours `a` and `b`, alternate
/// dark and bright: every inner corner of a board passes (the cleaning tests it again on the
/// grown lattice), and about half the seeds of a board-free photo full of markers fail, so
/// their lattices are not grown (1280x960 ubiquity `403.jpg`: 39 % fewer instructions).
fn seed_squares_alternate(
    work: &response::FloatImage,
    cands: &[response::Candidate],
    seed: usize,
    a: usize,
    b: usize,
    min_contrast: f32,
) -> bool {
    let (s, a, b) = (cands[seed], cands[a], cands[b]);
    grid::squares_alternate(
        work,
        (s.x, s.y),
        (a.x - s.x, a.y - s.y),
        (b.x - s.x, b.y - s.y),
        min_contrast,
    )
}

/// Working pixels from the edge within which no candidate is searched (the saddle map's 2-pixel
/// border and the maxima's 3-pixel margin).
const CANDIDATE_MARGIN: f32 = 3.0;

/// Working pixels from the edge within which the lattice growth fills in no corner from the
/// response map (its 2-pixel border of zeros).
const FILL_MARGIN: f32 = 2.0;

/// Stop rule of the refinement that locates a possible corner beyond a coarse lattice: a
/// corner within the test's 0.35 spacing converges in a few steps, and a rough position will do.
const LOCATE_CRITERIA: SubpixCriteria = SubpixCriteria {
    max_iterations: 8,
    epsilon: 0.05,
};

/// Full-resolution `p` in working pixels of downsampling `factor`.
fn to_working(p: Point2<f32>, factor: usize) -> Point2<f32> {
    let f = factor as f32;
    let shift = (f - 1.0) * 0.5;
    Point2::new((p.x - shift) / f, (p.y - shift) / f)
}

/// Whether the normal search would answer as the coarse search that found a lattice
/// ([`doubtful`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Doubt {
    /// It would find the same board.
    None,
    /// It cannot see the board: most corners fail its tests at the normal resolution (motion
    /// blur or defocus wider than its filters), and the lattice goes on at neither resolution.
    Unseen,
    /// It might answer otherwise, and decides: some corners fail its tests (as on a board cut
    /// by the image edge, or partly hidden), or the lattice may go on beyond a side (part of
    /// a larger pattern).
    Defer,
}

/// The cleaning's tests of a lattice point at full-resolution `p` with lattice vectors `e`,
/// `g` (full pixels) on `img`, the working image of downsampling `factor`: at least `margin`
/// working pixels inside, the four squares alternating, point symmetry at a fifth of the
/// spacing, and with `prefilter` the candidates' X-corner test (a corner filled in from the
/// response map skips it).
#[allow(clippy::too_many_arguments)]
fn lattice_point_passes(
    img: &response::FloatImage,
    factor: usize,
    p: Point2<f32>,
    e: Vector2<f32>,
    g: Vector2<f32>,
    margin: f32,
    prefilter: bool,
    params: &ChessboardParams,
) -> bool {
    let f = factor as f32;
    let (fw, fh) = (img.width as f32, img.height as f32);
    let q = to_working(p, factor);
    let (e, g) = (e / f, g / f);
    let spacing = e.norm().min(g.norm());
    q.x >= margin
        && q.y >= margin
        && q.x <= fw - 1.0 - margin
        && q.y <= fh - 1.0 - margin
        && (!prefilter
            || response::is_x_corner(
                img,
                q.x,
                q.y,
                params.prefilter_radius,
                params.min_contrast,
                params.max_asymmetry,
            ))
        && grid::squares_alternate(img, (q.x, q.y), (e.x, e.y), (g.x, g.y), params.min_contrast)
        && response::is_point_symmetric(
            img,
            q.x,
            q.y,
            (grid::SYMMETRY_RADIUS * spacing).max(1.5),
            params.min_contrast,
            params.max_asymmetry,
        )
}

/// Lattice vectors at `grid[j][i]` (full-resolution pixels, `grid[j][i]`): central
/// differences, one-sided at the ends; along a row (`along_rows`) or a column.
fn lattice_step(grid: &[Vec<Point2<f32>>], j: usize, i: usize, along_rows: bool) -> Vector2<f32> {
    let (rows, cols) = (grid.len(), grid[0].len());
    let at = |k: usize| if along_rows { grid[j][k] } else { grid[k][i] };
    let (k, n) = if along_rows { (i, cols) } else { (j, rows) };
    let (a, b) = (k.saturating_sub(1), (k + 1).min(n - 1));
    (at(b) - at(a)) / (b - a) as f32
}

/// Whether the normal search (working image `fine` of downsampling `factor`) might answer
/// otherwise than the coarse one (working image `coarse`, twice the downsampling) that found
/// the lattice `grid` (full-resolution pixels, refined, `grid[j][i]`). A corner fails when it
/// fails the tests a normal-search lattice point passes there (inside the candidate margin,
/// the X-corner test at the candidates' radius, the four squares alternating, point symmetry
/// at a fifth of the spacing):
/// - no corner fails and the lattice does not go on ([`may_continue`]): [`Doubt::None`];
/// - at least half the corners fail and the lattice goes on at neither resolution: the board
///   is blurred beyond the normal filters, [`Doubt::Unseen`];
/// - otherwise (a few corners fail, as on a board cut by the image edge, or the lattice may
///   be part of a larger pattern): [`Doubt::Defer`].
fn doubtful(
    gray: &GrayImage,
    fine: &response::FloatImage,
    coarse: &response::FloatImage,
    factor: usize,
    grid: &[Vec<Point2<f32>>],
    params: &ChessboardParams,
) -> Doubt {
    let (rows, cols) = (grid.len(), grid.first().map_or(0, Vec::len));
    if rows < 2 || cols < 2 {
        return Doubt::Defer;
    }
    let failing = (0..rows)
        .flat_map(|j| (0..cols).map(move |i| (j, i)))
        .filter(|&(j, i)| {
            !lattice_point_passes(
                fine,
                factor,
                grid[j][i],
                lattice_step(grid, j, i, true),
                lattice_step(grid, j, i, false),
                CANDIDATE_MARGIN,
                true,
                params,
            )
        })
        .count();
    if failing == 0 {
        if may_continue(gray, fine, factor, grid, params) {
            Doubt::Defer
        } else {
            Doubt::None
        }
    } else if 2 * failing >= rows * cols
        && !may_continue(gray, fine, factor, grid, params)
        && !may_continue(gray, coarse, 2 * factor, grid, params)
    {
        Doubt::Unseen
    } else {
        Doubt::Defer
    }
}

/// Whether the lattice `grid` (full-resolution pixels, refined, `grid[j][i]`, at least 2×2) may
/// go on, as seen on `img`, the working image of downsampling `factor`: beyond a third of the
/// corners of one side, one spacing further (extrapolated and refined), are points that pass
/// the lattice tests ([`lattice_point_passes`]), so the board found may be part of a larger
/// pattern (a board larger than asked for, which OpenCV finds as a sub-board or not at all).
fn may_continue(
    gray: &GrayImage,
    img: &response::FloatImage,
    factor: usize,
    grid: &[Vec<Point2<f32>>],
    params: &ChessboardParams,
) -> bool {
    let (rows, cols) = (grid.len(), grid[0].len());
    let f = factor as f32;
    let (w, h) = gray.dimensions();
    let half = refine_half_window(&grid.concat(), BoardSize { cols, rows }, params);
    let step = |j: usize, i: usize, along_rows: bool| lattice_step(grid, j, i, along_rows);
    // One spacing beyond outer corner `p` (inner neighbour `q`, `along` the side).
    let continues = |p: Point2<f32>, q: Point2<f32>, along: Vector2<f32>| {
        let out = p - q;
        let e = p + out;
        let reach = FILL_MARGIN * f - 0.15 * out.norm();
        if e.x < reach
            || e.y < reach
            || e.x > w as f32 - 1.0 - reach
            || e.y > h as f32 - 1.0 - reach
        {
            // No search looks there.
            return false;
        }
        // The squares first (sampled well away from the point, so the prediction is close
        // enough): beyond a board's outline they do not alternate.
        let qe = to_working(e, factor);
        let (eo, ea) = (out / f, along / f);
        if !grid::squares_alternate(
            img,
            (qe.x, qe.y),
            (eo.x, eo.y),
            (ea.x, ea.y),
            params.min_contrast,
        ) {
            return false;
        }
        let mut c = [Point2::new(
            e.x.clamp(0.0, w as f32 - 1.0),
            e.y.clamp(0.0, h as f32 - 1.0),
        )];
        if corner_subpix(gray, &mut c, (half, half), None, LOCATE_CRITERIA).is_err() {
            return true;
        }
        (c[0] - e).norm() <= 0.35 * out.norm().min(along.norm())
            && lattice_point_passes(img, factor, c[0], out, along, FILL_MARGIN, false, params)
    };
    // A side may go on when a third of the points beyond it pass: the normal search drops an
    // outer row or column at most half filled (`grid::clean`, stray outline corners), and
    // which points it fills in near the image edge is not replayed exactly here.
    let side = |n: usize, at: &dyn Fn(usize) -> (Point2<f32>, Point2<f32>, Vector2<f32>)| {
        let passing = (0..n)
            .filter(|&k| {
                let (p, q, along) = at(k);
                continues(p, q, along)
            })
            .count();
        3 * passing >= n
    };
    side(cols, &|i| (grid[0][i], grid[1][i], step(0, i, true)))
        || side(cols, &|i| {
            (
                grid[rows - 1][i],
                grid[rows - 2][i],
                step(rows - 1, i, true),
            )
        })
        || side(rows, &|j| (grid[j][0], grid[j][1], step(j, 0, false)))
        || side(rows, &|j| {
            (
                grid[j][cols - 1],
                grid[j][cols - 2],
                step(j, cols - 1, false),
            )
        })
}

/// `grid` (working pixels of downsampling `factor`) in full-resolution pixels, refined: the
/// refinement [`finish`] does, with the half-window from this grid's spacing.
fn refined_grid(
    gray: &GrayImage,
    factor: usize,
    grid: &[Vec<Point2<f32>>],
    params: &ChessboardParams,
) -> Result<Vec<Vec<Point2<f32>>>, ChessboardError> {
    let cols = grid.first().map_or(0, Vec::len);
    let layout = BoardSize {
        cols,
        rows: grid.len(),
    };
    let full = refined_full(gray, factor, grid.iter().flatten(), layout, params, 1)?;
    Ok(full.chunks(cols.max(1)).map(<[_]>::to_vec).collect())
}

/// Working-pixel corners `points` (row-major, `layout`) at full resolution (clamped to the
/// image), refined with cornerSubPix at a half-window of [`refine_half_window`].
fn refined_full<'a>(
    gray: &GrayImage,
    factor: usize,
    points: impl Iterator<Item = &'a Point2<f32>>,
    layout: BoardSize,
    params: &ChessboardParams,
    window_scale: usize,
) -> Result<Vec<Point2<f32>>, ChessboardError> {
    let f = factor as f32;
    let shift = (f - 1.0) * 0.5;
    let (w, h) = gray.dimensions();
    let mut full: Vec<Point2<f32>> = points
        .map(|p| {
            Point2::new(
                (p.x * f + shift).clamp(0.0, w as f32 - 1.0),
                (p.y * f + shift).clamp(0.0, h as f32 - 1.0),
            )
        })
        .collect();
    let half = window_scale * refine_half_window(&full, layout, params);
    corner_subpix(gray, &mut full, (half, half), None, params.refine_criteria)?;
    Ok(full)
}

/// Half-window of the full-resolution refinement for corners `c` (row-major, `layout`): the
/// `refine_window_fraction` of their smallest spacing, 2..=`refine_max_half_window` pixels.
fn refine_half_window(c: &[Point2<f32>], layout: BoardSize, params: &ChessboardParams) -> usize {
    ((params.refine_window_fraction * min_spacing(c, layout)).round() as usize)
        .clamp(2, params.refine_max_half_window)
}

/// From a complete lattice to OpenCV's answer: full-resolution coordinates, sub-pixel
/// refinement, OpenCV's order, the monotony check and the border rule.
fn finish(
    gray: &GrayImage,
    work: &response::FloatImage,
    factor: usize,
    board: BoardSize,
    grid: &[Vec<Point2<f32>>],
    params: &ChessboardParams,
    window_scale: usize,
) -> Result<Option<Vec<Point2<f64>>>, ChessboardError> {
    let ordered = order::opencv_order(work, grid, board);
    let full = refined_full(gray, factor, ordered.iter(), board, params, window_scale)?;
    let (w, h) = gray.dimensions();
    let corners: Vec<Point2<f64>> = full
        .iter()
        .map(|p| Point2::new(f64::from(p.x), f64::from(p.y)))
        .collect();
    if corners.iter().any(|p| !p.x.is_finite() || !p.y.is_finite()) {
        return Ok(None);
    }
    if !order::monotone(&corners, board) {
        return Ok(None);
    }
    let (wf, hf) = (f64::from(w), f64::from(h));
    let b = OPENCV_BORDER_PX;
    if corners
        .iter()
        .any(|p| p.x <= b || p.x > wf - b || p.y <= b || p.y > hf - b)
    {
        return Ok(None);
    }
    Ok(Some(corners))
}

/// Smallest distance between neighbouring corners of a row-major board, pixels.
fn min_spacing(c: &[Point2<f32>], board: BoardSize) -> f64 {
    let mut best = f32::MAX;
    for r in 0..board.rows {
        for k in 0..board.cols {
            let p = c[r * board.cols + k];
            if k + 1 < board.cols {
                best = best.min((c[r * board.cols + k + 1] - p).norm());
            }
            if r + 1 < board.rows {
                best = best.min((c[(r + 1) * board.cols + k] - p).norm());
            }
        }
    }
    f64::from(best)
}

/// The usual calibration refinement (OpenCV's `cornerSubPix(gray, corners, (half, half),
/// (-1, -1), criteria)`), in place, on `f64` corners; see [`CALIB_SUBPIX_HALF_WINDOW`] and
/// [`CALIB_SUBPIX_CRITERIA`] for the tutorial's values.
pub fn refine_corners(
    gray: &GrayImage,
    corners: &mut [Point2<f64>],
    half_window: usize,
    criteria: SubpixCriteria,
) -> Result<(), ChessboardError> {
    let mut c32: Vec<Point2<f32>> = corners
        .iter()
        .map(|p| Point2::new(p.x as f32, p.y as f32))
        .collect();
    corner_subpix(gray, &mut c32, (half_window, half_window), None, criteria)?;
    for (o, p) in corners.iter_mut().zip(&c32) {
        *o = Point2::new(f64::from(p.x), f64::from(p.y));
    }
    Ok(())
}

/// Per-corner cornerSubPix half-windows for calibration, pixels: a quarter of the distance from
/// each corner to its nearest neighbour (row and column neighbours, and diagonal neighbours
/// divided by √2, which come closer on sheared fisheye squares), rounded, clamped to
/// [`MIN_SUBPIX_HALF_WINDOW`]..=[`CALIB_SUBPIX_HALF_WINDOW`].
///
/// Why: the tutorial's fixed 11 px half-window reaches the next grid lines once squares are
/// under ~23 px (small or far boards, the rim of a fisheye image), and their gradients pull
/// the corner off, sometimes onto its neighbour; and the larger the window, the more a curved
/// (distorted) grid line biases it. On rendered fisheye sets (OpenCV's findChessboardCorners
/// then cornerSubPix, `render_chessboards --fisheye`) the mean distance to the true corners
/// goes from 0.27 to 0.051 px (190° lens, 1280×960) and from 0.39 to 0.075 px (T265-like
/// lens), the worst corner from 9.4 to 0.25 px and from 13.6 to 0.38 px. A third of the
/// distance scatters a little less (0.049 and 0.065 px mean) but its bias shows in the
/// calibration: over 8 seeds of `tests/fisheye_truth.rs` the lens error reached 0.114 px with
/// a third and 0.077 px with a quarter. Boards whose corners are all 42 px or more apart keep
/// 11 everywhere.
///
/// `corners` are row-major (`board.cols` per row); a count that is not `cols × rows` gets
/// [`CALIB_SUBPIX_HALF_WINDOW`] for every corner.
pub fn adaptive_half_windows(corners: &[Point2<f64>], board: BoardSize) -> Vec<usize> {
    let (cols, rows) = (board.cols, board.rows);
    if corners.len() != cols * rows {
        return vec![CALIB_SUBPIX_HALF_WINDOW; corners.len()];
    }
    let mut near = vec![f64::INFINITY; corners.len()];
    let mut link = |a: usize, b: usize, scale: f64| {
        let d = (corners[a] - corners[b]).norm() * scale;
        near[a] = near[a].min(d);
        near[b] = near[b].min(d);
    };
    let diag = std::f64::consts::FRAC_1_SQRT_2;
    for r in 0..rows {
        for k in 0..cols {
            let i = r * cols + k;
            if k + 1 < cols {
                link(i, i + 1, 1.0);
            }
            if r + 1 < rows {
                link(i, i + cols, 1.0);
                if k + 1 < cols {
                    link(i, i + cols + 1, diag);
                }
                if k > 0 {
                    link(i, i + cols - 1, diag);
                }
            }
        }
    }
    near.iter()
        .map(|&d| {
            // NaN and infinite distances (no usable neighbour) keep the tutorial window.
            let half = (d / 4.0).round();
            if half.is_finite() {
                (half.max(0.0) as usize).clamp(MIN_SUBPIX_HALF_WINDOW, CALIB_SUBPIX_HALF_WINDOW)
            } else {
                CALIB_SUBPIX_HALF_WINDOW
            }
        })
        .collect()
}

/// The calibration refinement with [`adaptive_half_windows`]: each corner refined by
/// cornerSubPix with its own window (corners of one window size in one call), in place.
/// Returns the half-windows used, pixels.
pub fn refine_corners_adaptive(
    gray: &GrayImage,
    corners: &mut [Point2<f64>],
    board: BoardSize,
    criteria: SubpixCriteria,
) -> Result<Vec<usize>, ChessboardError> {
    let halves = adaptive_half_windows(corners, board);
    let mut sizes = halves.clone();
    sizes.sort_unstable();
    sizes.dedup();
    for half in sizes {
        let idx: Vec<usize> = (0..corners.len()).filter(|&i| halves[i] == half).collect();
        let mut group: Vec<Point2<f64>> = idx.iter().map(|&i| corners[i]).collect();
        refine_corners(gray, &mut group, half, criteria)?;
        for (&i, p) in idx.iter().zip(group) {
            corners[i] = p;
        }
    }
    Ok(halves)
}

#[cfg(test)]
mod tests;
