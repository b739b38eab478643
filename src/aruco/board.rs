//! Boards of markers with OpenCV's geometry, ids and images (`cv::aruco::CharucoBoard` and
//! `GridBoard`, 4.14): a ChArUco board is a chessboard with a marker in every white square, so
//! each inner chessboard corner has an id and a partial view still counts; a grid board is a
//! plain grid of markers, a floor frame that survives one marker being covered.
//!
//! Board frame (OpenCV's since 4.6): origin at the outer top-left corner of the board, x to the
//! right, y down, z = 0 on the board (a camera facing the print sees +z pointing away from it).
//! Lengths are in the caller's unit (usually metres). Marker corners are TL, TR, BR, BL as
//! printed (clockwise on the print), ChArUco corner `j·(W−1) + i` sits at `((i+1)s, (j+1)s)`.
//!
//! [`CharucoBoard::image`] and [`GridBoard::image`] draw what `generateImage` draws, pixel for
//! pixel: OpenCV places the squares and markers with `float` arithmetic and `cvRound`, and so
//! does this module (the raster is a print for humans, but users compare it with OpenCV's).

use super::dictionary::Dictionary;
use super::error::DictionaryError;
use super::marker_image::{black_runs, marker_image, num, xml_escape};
use image::{GrayImage, Luma};
use nalgebra::{Point2, Point3};
use std::collections::HashMap;
use std::fmt::Write as _;
use thiserror::Error;

/// Why a board cannot be built, drawn or matched.
#[derive(Debug, Error)]
pub enum BoardError {
    /// A ChArUco board needs at least 2x2 squares (one inner corner).
    #[error("a ChArUco board needs at least 2x2 squares, got {squares_x}x{squares_y}")]
    TooFewSquares {
        /// Squares across.
        squares_x: u32,
        /// Squares down.
        squares_y: u32,
    },
    /// A grid board needs at least one marker.
    #[error("a grid board needs at least 1x1 markers, got {markers_x}x{markers_y}")]
    TooFewMarkers {
        /// Markers across.
        markers_x: u32,
        /// Markers down.
        markers_y: u32,
    },
    /// A length is zero, negative or not finite.
    #[error("{what} must be a positive finite length, got {value}")]
    BadLength {
        /// Which length (`square length`, `marker length`, `marker separation`).
        what: &'static str,
        /// The value given.
        value: f64,
    },
    /// A ChArUco marker must fit inside its square.
    #[error(
        "marker length {marker_length} must be smaller than the square length {square_length}"
    )]
    MarkerNotSmaller {
        /// Square side given.
        square_length: f64,
        /// Marker side given.
        marker_length: f64,
    },
    /// The id list does not have one id per marker.
    #[error("the board has {expected} markers but {given} ids were given")]
    IdCount {
        /// Markers on the board.
        expected: usize,
        /// Ids given.
        given: usize,
    },
    /// A marker id is not in the dictionary.
    #[error("marker id {id} is not in {dictionary} (ids 0..{len})")]
    IdOutOfRange {
        /// The id.
        id: u32,
        /// The dictionary's name.
        dictionary: String,
        /// Markers in the dictionary.
        len: usize,
    },
    /// Two markers of the board have the same id, so a detection could not tell them apart.
    #[error("marker id {id} appears twice on the board")]
    DuplicateId {
        /// The repeated id.
        id: u32,
    },
    /// The picture is too small for the board (OpenCV asserts in the same cases).
    #[error(
        "a {width}x{height} px image with a {margin} px margin has no room for the board ({why})"
    )]
    ImageTooSmall {
        /// Width asked for, pixels.
        width: u32,
        /// Height asked for, pixels.
        height: u32,
        /// Margin asked for, pixels.
        margin: u32,
        /// What did not fit.
        why: String,
    },
    /// The picture asked for is larger than any image overcam reads or writes.
    #[error("a {width}x{height} px board image is larger than {max} px a side")]
    ImageTooLarge {
        /// Width asked for, pixels.
        width: u32,
        /// Height asked for, pixels.
        height: u32,
        /// The largest side, pixels ([`crate::image_io::MAX_IMAGE_SIDE_PX`]).
        max: u32,
    },
    /// A ChArUco corner id is not on the board.
    #[error("ChArUco corner id {id} is not on the board (ids 0..{count})")]
    CornerIdOutOfRange {
        /// The id.
        id: u32,
        /// Inner corners of the board.
        count: usize,
    },
    /// Corner and id lists of different lengths.
    #[error("{corners} corners but {ids} ids")]
    LengthMismatch {
        /// Corners given.
        corners: usize,
        /// Ids given.
        ids: usize,
    },
    /// Drawing a marker failed (its side is below the dictionary's cell count).
    #[error(transparent)]
    Marker(#[from] DictionaryError),
}

/// Board points beside image points, in the same order (what pose and calibration take).
pub type MatchedPoints = (Vec<Point3<f64>>, Vec<Point2<f64>>);

/// A rectangle of a picture: x, y, width, height (pixels).
type Zone = (u32, u32, u32, u32);

fn positive(what: &'static str, value: f64) -> Result<(), BoardError> {
    if value.is_finite() && value > 0.0 {
        Ok(())
    } else {
        Err(BoardError::BadLength { what, value })
    }
}

/// Checks an id list against the dictionary: in range, no repeats.
fn check_ids(ids: &[u32], dictionary: &Dictionary) -> Result<(), BoardError> {
    let mut seen = std::collections::HashSet::with_capacity(ids.len());
    for &id in ids {
        if id as usize >= dictionary.len() {
            return Err(BoardError::IdOutOfRange {
                id,
                dictionary: dictionary.label().to_string(),
                len: dictionary.len(),
            });
        }
        if !seen.insert(id) {
            return Err(BoardError::DuplicateId { id });
        }
    }
    Ok(())
}

/// `first, first + 1, …` for `n` markers, checked against the dictionary.
fn consecutive_ids(first: u32, n: u64, dictionary: &Dictionary) -> Result<Vec<u32>, BoardError> {
    // Refused before anything is allocated: a board of 10^5 x 10^5 squares is one bad number.
    let len = dictionary.len() as u64;
    if u64::from(first) + n > len {
        return Err(BoardError::IdOutOfRange {
            id: u32::try_from(len.max(u64::from(first))).unwrap_or(u32::MAX),
            dictionary: dictionary.label().to_string(),
            len: dictionary.len(),
        });
    }
    let ids: Vec<u32> = (0..n)
        .map(|k| u32::try_from(u64::from(first) + k).unwrap_or(u32::MAX))
        .collect();
    check_ids(&ids, dictionary)?;
    Ok(ids)
}

/// A ChArUco board (`cv::aruco::CharucoBoard`).
#[derive(Debug, Clone, PartialEq)]
pub struct CharucoBoard {
    squares_x: u32,
    squares_y: u32,
    square_length: f64,
    marker_length: f64,
    dictionary: Dictionary,
    legacy: bool,
    /// One id per marker, markers in OpenCV's order (row-major over the marker squares).
    ids: Vec<u32>,
    /// The square (x, y) of each marker.
    marker_squares: Vec<(u32, u32)>,
    /// Marker index by id.
    index_of: HashMap<u32, usize>,
    /// Per ChArUco corner, its two touching markers (see [`CharucoBoard::nearest_markers`]).
    nearest: Vec<[(usize, usize); 2]>,
}

impl CharucoBoard {
    /// A board of `squares_x` x `squares_y` squares with markers `0, 1, …` of `dictionary`, in
    /// the current (4.6+) layout: the top-left square is black.
    pub fn new(
        (squares_x, squares_y): (u32, u32),
        square_length: f64,
        marker_length: f64,
        dictionary: Dictionary,
    ) -> Result<Self, BoardError> {
        if squares_x < 2 || squares_y < 2 {
            return Err(BoardError::TooFewSquares {
                squares_x,
                squares_y,
            });
        }
        positive("square length", square_length)?;
        positive("marker length", marker_length)?;
        if marker_length >= square_length {
            return Err(BoardError::MarkerNotSmaller {
                square_length,
                marker_length,
            });
        }
        // Squares where x + y is odd (either layout has as many markers).
        let markers = u64::from(squares_x) * u64::from(squares_y) / 2;
        let ids = consecutive_ids(0, markers, &dictionary)?;
        let mut board = Self {
            squares_x,
            squares_y,
            square_length,
            marker_length,
            dictionary,
            legacy: false,
            ids,
            marker_squares: Vec::new(),
            index_of: HashMap::new(),
            nearest: Vec::new(),
        };
        board.layout();
        Ok(board)
    }

    /// The markers' ids start at `first` (consecutive, as calib.io and OpenCV's samples number
    /// a second board).
    pub fn with_first_id(mut self, first: u32) -> Result<Self, BoardError> {
        self.ids = consecutive_ids(first, self.ids.len() as u64, &self.dictionary)?;
        self.layout();
        Ok(self)
    }

    /// Explicit marker ids, one per marker in OpenCV's marker order.
    pub fn with_ids(mut self, ids: Vec<u32>) -> Result<Self, BoardError> {
        if ids.len() != self.ids.len() {
            return Err(BoardError::IdCount {
                expected: self.ids.len(),
                given: ids.len(),
            });
        }
        check_ids(&ids, &self.dictionary)?;
        self.ids = ids;
        self.layout();
        Ok(self)
    }

    /// OpenCV's `setLegacyPattern`: with an even number of rows, the layout of OpenCV before
    /// 4.6 (and of calib.io's boards), where the top-left square holds marker 0. It moves only
    /// the markers; corner ids and coordinates stay. With an odd row count both are the same.
    pub fn legacy(mut self, legacy: bool) -> Self {
        self.legacy = legacy;
        self.layout();
        self
    }

    /// True where the layout differs from the current one (legacy and an even row count).
    fn swapped(&self) -> bool {
        self.legacy && self.squares_y.is_multiple_of(2)
    }

    fn squares_with_markers(w: u32, h: u32, swapped: bool) -> Vec<(u32, u32)> {
        let mut out = Vec::with_capacity((w * h / 2 + 1) as usize);
        for y in 0..h {
            for x in 0..w {
                if ((x + y) % 2 == 1) != swapped {
                    out.push((x, y));
                }
            }
        }
        out
    }

    fn layout(&mut self) {
        self.marker_squares =
            Self::squares_with_markers(self.squares_x, self.squares_y, self.swapped());
        self.index_of = self
            .ids
            .iter()
            .enumerate()
            .map(|(k, &id)| (id, k))
            .collect();
        self.nearest = (0..self.corner_count() as u32)
            .map(|id| self.touching_markers(id))
            .collect();
    }

    /// Squares across and down.
    pub fn squares(&self) -> (u32, u32) {
        (self.squares_x, self.squares_y)
    }

    /// Side of a chessboard square (the caller's unit).
    pub fn square_length(&self) -> f64 {
        self.square_length
    }

    /// Side of a marker, black border included (the caller's unit).
    pub fn marker_length(&self) -> f64 {
        self.marker_length
    }

    /// The markers' dictionary.
    pub fn dictionary(&self) -> &Dictionary {
        &self.dictionary
    }

    /// Whether the legacy layout was asked for.
    pub fn is_legacy(&self) -> bool {
        self.legacy
    }

    /// The markers' ids in OpenCV's marker order.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// Index (in [`ids`](Self::ids) order) of the marker with this id, if it is on the board.
    pub fn marker_index(&self, id: u32) -> Option<usize> {
        self.index_of.get(&id).copied()
    }

    /// Whether square (x, y) is black.
    pub fn is_black(&self, x: u32, y: u32) -> bool {
        (x + y).is_multiple_of(2) != self.swapped()
    }

    /// The square (x, y) of marker `index`.
    pub fn marker_square(&self, index: usize) -> Option<(u32, u32)> {
        self.marker_squares.get(index).copied()
    }

    /// Inner chessboard corners, `(W−1)(H−1)`.
    pub fn corner_count(&self) -> usize {
        ((self.squares_x - 1) * (self.squares_y - 1)) as usize
    }

    /// The board-frame position of ChArUco corner `id`, or `None` if it is not on the board.
    pub fn corner(&self, id: u32) -> Option<Point3<f64>> {
        let cols = self.squares_x - 1;
        if id as usize >= self.corner_count() {
            return None;
        }
        let (i, j) = (id % cols, id / cols);
        let s = self.square_length;
        Some(Point3::new(f64::from(i + 1) * s, f64::from(j + 1) * s, 0.0))
    }

    /// Every ChArUco corner in id order (OpenCV's `getChessboardCorners`).
    pub fn corners(&self) -> Vec<Point3<f64>> {
        (0..self.corner_count() as u32)
            .filter_map(|id| self.corner(id))
            .collect()
    }

    /// The four corners (TL, TR, BR, BL) of marker `index` in the board frame.
    pub fn marker_object_corners(&self, index: usize) -> Option<[Point3<f64>; 4]> {
        let (x, y) = self.marker_square(index)?;
        let (s, m) = (self.square_length, self.marker_length);
        let d = (s - m) / 2.0;
        let (x0, y0) = (f64::from(x) * s + d, f64::from(y) * s + d);
        Some(square(x0, y0, m))
    }

    /// The two markers that touch ChArUco corner `id` diagonally, as (marker index, index of the
    /// marker corner that touches it), lower marker index first: OpenCV's `nearestMarkerIdx` and
    /// `nearestMarkerCorners`, from which it interpolates the corner.
    pub fn nearest_markers(&self, id: u32) -> Option<[(usize, usize); 2]> {
        self.nearest.get(id as usize).copied()
    }

    /// Every inner corner touches exactly two white squares, each holding a marker.
    fn touching_markers(&self, id: u32) -> [(usize, usize); 2] {
        let cols = self.squares_x - 1;
        let (cx, cy) = (id % cols + 1, id / cols + 1);
        let mut found = Vec::with_capacity(2);
        // The four squares around the corner, in marker order (row-major).
        for (sx, sy) in [(cx - 1, cy - 1), (cx, cy - 1), (cx - 1, cy), (cx, cy)] {
            if self.is_black(sx, sy) {
                continue;
            }
            let Some(index) = self.marker_index_of_square(sx, sy) else {
                continue;
            };
            // The marker corner nearest (cx, cy): TL 0, TR 1, BR 2, BL 3.
            let corner = match (sx < cx, sy < cy) {
                (true, true) => 2,
                (false, true) => 3,
                (true, false) => 1,
                (false, false) => 0,
            };
            found.push((index, corner));
        }
        // Always two (the chessboard alternates); the fallback only keeps this total.
        let first = found.first().copied().unwrap_or((0, 0));
        [first, found.last().copied().unwrap_or(first)]
    }

    fn marker_index_of_square(&self, x: u32, y: u32) -> Option<usize> {
        self.marker_squares
            .binary_search_by(|&(mx, my)| (my, mx).cmp(&(y, x)))
            .ok()
    }

    /// OpenCV's `matchImagePoints` for ChArUco corners: the board point of each detected corner
    /// beside its image point, in the order given.
    pub fn match_image_points(
        &self,
        ids: &[u32],
        corners: &[Point2<f64>],
    ) -> Result<MatchedPoints, BoardError> {
        if ids.len() != corners.len() {
            return Err(BoardError::LengthMismatch {
                corners: corners.len(),
                ids: ids.len(),
            });
        }
        let object = ids
            .iter()
            .map(|&id| {
                self.corner(id).ok_or(BoardError::CornerIdOutOfRange {
                    id,
                    count: self.corner_count(),
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        Ok((object, corners.to_vec()))
    }

    /// OpenCV's `checkCharucoCornersCollinear`: true when the corners lie on one line (or are
    /// fewer than 3), so they cannot fix a pose or a calibration view. Unknown ids count as
    /// collinear (they give no information).
    pub fn corners_collinear(&self, ids: &[u32]) -> bool {
        let points: Option<Vec<Point3<f64>>> = ids.iter().map(|&id| self.corner(id)).collect();
        let Some(points) = points else {
            return true;
        };
        if points.len() <= 2 {
            return true;
        }
        let (p0, p1) = (points[0], points[1]);
        // The line through the first two points, normalised: a·x + b·y + c = 0.
        let (a, b) = (p0.y - p1.y, p1.x - p0.x);
        let c = p0.x * p1.y - p1.x * p0.y;
        let norm = a.hypot(b);
        if norm == 0.0 {
            return true;
        }
        points[2..]
            .iter()
            .all(|p| ((a * p.x + b * p.y + c) / norm).abs() <= 1e-6)
    }

    /// The markers' corners as OpenCV stores them (`float`), for drawing.
    fn marker_objects_f32(&self) -> Vec<[[f32; 2]; 4]> {
        let (s, m) = (self.square_length as f32, self.marker_length as f32);
        let d = (s - m) / 2.0;
        self.marker_squares
            .iter()
            .map(|&(x, y)| {
                let (x0, y0) = (x as f32 * s + d, y as f32 * s + d);
                square_f32(x0, y0, m)
            })
            .collect()
    }

    /// The board as a `width` x `height` picture (0 black, 255 white) with at least `margin`
    /// white pixels on every side and markers with a black border of `border_bits` cells:
    /// pixel for pixel what `CharucoBoard.generateImage((width, height), marginSize=margin,
    /// borderBits=border_bits)` returns. The board keeps its aspect ratio and is centred.
    pub fn image(
        &self,
        width: u32,
        height: u32,
        margin: u32,
        border_bits: u32,
    ) -> Result<GrayImage, BoardError> {
        let too_small = |why: &str| too_small(width, height, margin, why);
        let (p, zone) = board_zone(self.squares(), width, height, margin)?;
        let (w, h) = (self.squares_x as f32, self.squares_y as f32);
        let pm = (self.marker_length as f32 / self.square_length as f32) * p;
        let pmm = 0.5f32 * (p - pm);
        let x0 = round_f32(pmm);
        let x1 = round_f32(p * (w - 1.0) + pmm + pm);
        let y1 = round_f32(p * (h - 1.0) + pmm + pm);
        if x0 < 0 || x1 <= x0 || y1 <= x0 || x1 as u32 > zone.2 || y1 as u32 > zone.3 {
            return Err(too_small("the marker zone is empty"));
        }
        let mut img = GrayImage::from_pixel(width, height, Luma([255]));
        let area = (
            zone.0 + x0 as u32,
            zone.1 + x0 as u32,
            (x1 - x0) as u32,
            (y1 - x0) as u32,
        );
        paint_markers(
            &mut img,
            area,
            &self.marker_objects_f32(),
            &self.ids,
            &self.dictionary,
            border_bits,
        )
        .map_err(|e| e.unwrap_or_else(|| too_small("a marker leaves its zone")))?;
        fill_black_squares(
            &mut img,
            (width, height, margin),
            zone,
            p,
            self.squares(),
            |x, y| self.is_black(x, y),
        )?;
        Ok(img)
    }

    /// The board as an SVG to print at 100 %: true size with `unit_mm` millimetres per board
    /// unit (1000 for metres), a white quiet zone of `margin_mm` and the parameters printed
    /// below the board (`overcam board charuco`).
    pub fn svg(
        &self,
        unit_mm: f64,
        margin_mm: f64,
        border_bits: u32,
    ) -> Result<String, BoardError> {
        let (s, m) = (self.square_length, self.marker_length);
        let mut squares = Vec::new();
        for y in 0..self.squares_y {
            for x in 0..self.squares_x {
                if self.is_black(x, y) {
                    squares.push((f64::from(x) * s, f64::from(y) * s, s));
                }
            }
        }
        let markers = (0..self.ids.len())
            .filter_map(|k| {
                let c = self.marker_object_corners(k)?;
                Some((self.ids[k], c[0].x, c[0].y, m))
            })
            .collect();
        let caption = format!(
            "ChArUco {}x{} squares, square {} mm, marker {} mm, {}, first id {}{}",
            self.squares_x,
            self.squares_y,
            num(s * unit_mm),
            num(m * unit_mm),
            self.dictionary.label(),
            self.ids.first().copied().unwrap_or(0),
            if self.swapped() {
                ", legacy layout"
            } else {
                ""
            }
        );
        board_svg(
            &SvgLayout {
                width: f64::from(self.squares_x) * s,
                height: f64::from(self.squares_y) * s,
                squares,
                markers,
                dictionary: &self.dictionary,
                caption,
            },
            unit_mm,
            margin_mm,
            border_bits,
        )
    }
}

/// The corners TL, TR, BR, BL of a marker of side `m` whose top-left corner is (x0, y0), on
/// the board (z = 0).
fn square(x0: f64, y0: f64, m: f64) -> [Point3<f64>; 4] {
    [
        Point3::new(x0, y0, 0.0),
        Point3::new(x0 + m, y0, 0.0),
        Point3::new(x0 + m, y0 + m, 0.0),
        Point3::new(x0, y0 + m, 0.0),
    ]
}

/// [`square`] in `float`, as OpenCV stores a board's marker corners (for drawing).
fn square_f32(x0: f32, y0: f32, m: f32) -> [[f32; 2]; 4] {
    [[x0, y0], [x0 + m, y0], [x0 + m, y0 + m], [x0, y0 + m]]
}

/// Refuses pictures no image reader of overcam would accept (and allocations of gigabytes).
fn check_size(width: u32, height: u32) -> Result<(), BoardError> {
    let max = crate::image_io::MAX_IMAGE_SIDE_PX;
    if width > max || height > max {
        return Err(BoardError::ImageTooLarge { width, height, max });
    }
    Ok(())
}

/// The picture inside the margins, pixels: checked for size, and not empty.
fn inner_area(width: u32, height: u32, margin: u32) -> Result<(u32, u32), BoardError> {
    check_size(width, height)?;
    let inner = |side: u32| {
        margin
            .checked_mul(2)
            .and_then(|m| side.checked_sub(m))
            .filter(|&v| v > 0)
    };
    match (inner(width), inner(height)) {
        (Some(iw), Some(ih)) => Ok((iw, ih)),
        _ => Err(too_small(
            width,
            height,
            margin,
            "the margins fill the image",
        )),
    }
}

fn too_small(width: u32, height: u32, margin: u32, why: &str) -> BoardError {
    BoardError::ImageTooSmall {
        width,
        height,
        margin,
        why: why.to_string(),
    }
}

/// OpenCV's layout of a board of `squares` in a `width` x `height` picture with `margin`
/// (`CharucoBoard::generateImage`): pixels per square, and the board's zone (x, y, width,
/// height) in the picture. The limiting side fills the area; the other is rounded and centred.
fn board_zone(
    (squares_x, squares_y): (u32, u32),
    width: u32,
    height: u32,
    margin: u32,
) -> Result<(f32, Zone), BoardError> {
    let (iw, ih) = inner_area(width, height, margin)?;
    let (w, h) = (squares_x as f32, squares_y as f32);
    let (px, py) = (iw as f32 / w, ih as f32 / h);
    let (p, zone) = if px <= py {
        let zh = round_f32(px * h).max(0) as u32;
        (px, (0, ih.saturating_sub(zh) / 2, iw, zh))
    } else {
        let zw = round_f32(py * w).max(0) as u32;
        (py, (iw.saturating_sub(zw) / 2, 0, zw, ih))
    };
    if zone.2 > iw || zone.3 > ih {
        return Err(too_small(
            width,
            height,
            margin,
            "the board is larger than the image",
        ));
    }
    Ok((p, (margin + zone.0, margin + zone.1, zone.2, zone.3)))
}

/// Fills the black squares as OpenCV does: square (x, y) covers the rounded
/// `[p·x, p·(x+1))` in each direction of the board `zone`.
fn fill_black_squares(
    img: &mut GrayImage,
    (width, height, margin): (u32, u32, u32),
    zone: (u32, u32, u32, u32),
    p: f32,
    (squares_x, squares_y): (u32, u32),
    black: impl Fn(u32, u32) -> bool,
) -> Result<(), BoardError> {
    for y in 0..squares_y {
        for x in 0..squares_x {
            if !black(x, y) {
                continue;
            }
            let (sx, sy) = (p * x as f32, p * y as f32);
            let (c0, c1) = (round_f32(sx), round_f32(sx + p));
            let (r0, r1) = (round_f32(sy), round_f32(sy + p));
            if c0 < 0 || r0 < 0 || c1 as u32 > zone.2 || r1 as u32 > zone.3 {
                return Err(too_small(
                    width,
                    height,
                    margin,
                    "a square leaves the board zone",
                ));
            }
            for r in r0..r1 {
                for c in c0..c1 {
                    img.put_pixel(zone.0 + c as u32, zone.1 + r as u32, Luma([0]));
                }
            }
        }
    }
    Ok(())
}

/// `cvRound` of a `float`: to nearest, ties to even (what `lrintf` does in the default mode).
fn round_f32(x: f32) -> i64 {
    x.round_ties_even() as i64
}

/// OpenCV's generic board painter (`Board::Impl::generateImage` without margins): the bounding
/// box of all marker corners is stretched onto `area` (x0, y0, width, height) separately in x
/// and y, each marker drawn at the rounded position of its top-left corner with the rounded
/// length of its top edge as side. `Err(None)` when a marker would leave the area (OpenCV's
/// ROI assertion).
fn paint_markers(
    img: &mut GrayImage,
    (ax, ay, aw, ah): (u32, u32, u32, u32),
    objects: &[[[f32; 2]; 4]],
    ids: &[u32],
    dictionary: &Dictionary,
    border_bits: u32,
) -> Result<(), Option<BoardError>> {
    let Some(first) = objects.first() else {
        return Ok(());
    };
    let (mut min_x, mut max_x, mut min_y, mut max_y) =
        (first[0][0], first[0][0], first[0][1], first[0][1]);
    for o in objects {
        for c in o {
            min_x = min_x.min(c[0]);
            max_x = max_x.max(c[0]);
            min_y = min_y.min(c[1]);
            max_y = max_y.max(c[1]);
        }
    }
    let (size_x, size_y) = (max_x - min_x, max_y - min_y);
    let (cols, rows) = (aw as f32, ah as f32);
    for (o, &id) in objects.iter().zip(ids) {
        let out: Vec<[f32; 2]> = o[..3]
            .iter()
            .map(|c| {
                [
                    (c[0] - min_x) / size_x * cols,
                    (c[1] - min_y) / size_y * rows,
                ]
            })
            .collect();
        let length = |a: [f32; 2], b: [f32; 2]| {
            let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
            (f64::from(dx) * f64::from(dx) + f64::from(dy) * f64::from(dy)).sqrt() as f32
        };
        // OpenCV takes the smaller of the top edge and the diagonal: the top edge.
        let side = round_f32(length(out[0], out[1])).min(round_f32(length(out[0], out[2])));
        let (x0, y0) = (round_f32(out[0][0]), round_f32(out[0][1]));
        if side <= 0 || x0 < 0 || y0 < 0 || x0 + side > i64::from(aw) || y0 + side > i64::from(ah) {
            return Err(None);
        }
        let marker = marker_image(dictionary, id as usize, side as u32, border_bits)
            .map_err(|e| Some(BoardError::from(e)))?;
        for (mx, my, px) in marker.enumerate_pixels() {
            img.put_pixel(ax + x0 as u32 + mx, ay + y0 as u32 + my, *px);
        }
    }
    Ok(())
}

/// A grid of markers (`cv::aruco::GridBoard`).
#[derive(Debug, Clone, PartialEq)]
pub struct GridBoard {
    markers_x: u32,
    markers_y: u32,
    marker_length: f64,
    separation: f64,
    dictionary: Dictionary,
    ids: Vec<u32>,
    index_of: HashMap<u32, usize>,
}

impl GridBoard {
    /// `markers_x` x `markers_y` markers of side `marker_length`, `separation` apart, ids
    /// `0, 1, …` row-major from the top-left.
    pub fn new(
        (markers_x, markers_y): (u32, u32),
        marker_length: f64,
        separation: f64,
        dictionary: Dictionary,
    ) -> Result<Self, BoardError> {
        if markers_x < 1 || markers_y < 1 {
            return Err(BoardError::TooFewMarkers {
                markers_x,
                markers_y,
            });
        }
        positive("marker length", marker_length)?;
        positive("marker separation", separation)?;
        let ids = consecutive_ids(0, u64::from(markers_x) * u64::from(markers_y), &dictionary)?;
        let index_of = ids.iter().enumerate().map(|(k, &id)| (id, k)).collect();
        Ok(Self {
            markers_x,
            markers_y,
            marker_length,
            separation,
            dictionary,
            ids,
            index_of,
        })
    }

    /// The markers' ids start at `first`.
    pub fn with_first_id(self, first: u32) -> Result<Self, BoardError> {
        let ids = consecutive_ids(first, self.ids.len() as u64, &self.dictionary)?;
        self.with_ids(ids)
    }

    /// Explicit marker ids, row-major from the top-left.
    pub fn with_ids(mut self, ids: Vec<u32>) -> Result<Self, BoardError> {
        if ids.len() != self.ids.len() {
            return Err(BoardError::IdCount {
                expected: self.ids.len(),
                given: ids.len(),
            });
        }
        check_ids(&ids, &self.dictionary)?;
        self.index_of = ids.iter().enumerate().map(|(k, &id)| (id, k)).collect();
        self.ids = ids;
        Ok(self)
    }

    /// Markers across and down.
    pub fn markers(&self) -> (u32, u32) {
        (self.markers_x, self.markers_y)
    }

    /// Side of a marker, black border included (the caller's unit).
    pub fn marker_length(&self) -> f64 {
        self.marker_length
    }

    /// Gap between neighbouring markers (the caller's unit).
    pub fn separation(&self) -> f64 {
        self.separation
    }

    /// The markers' dictionary.
    pub fn dictionary(&self) -> &Dictionary {
        &self.dictionary
    }

    /// The markers' ids, row-major from the top-left.
    pub fn ids(&self) -> &[u32] {
        &self.ids
    }

    /// Index of the marker with this id, if it is on the board.
    pub fn marker_index(&self, id: u32) -> Option<usize> {
        self.index_of.get(&id).copied()
    }

    /// The four corners (TL, TR, BR, BL) of marker `index` in the board frame.
    pub fn marker_object_corners(&self, index: usize) -> Option<[Point3<f64>; 4]> {
        if index >= self.ids.len() {
            return None;
        }
        let (x, y) = (index as u32 % self.markers_x, index as u32 / self.markers_x);
        let (m, pitch) = (self.marker_length, self.marker_length + self.separation);
        let (x0, y0) = (f64::from(x) * pitch, f64::from(y) * pitch);
        Some(square(x0, y0, m))
    }

    /// OpenCV's `Board.matchImagePoints`: for each detected marker that is on the board, in the
    /// order given, its four board corners beside its four image corners. Foreign ids are
    /// skipped.
    pub fn match_image_points(
        &self,
        markers: &[(u32, [Point2<f64>; 4])],
    ) -> (Vec<Point3<f64>>, Vec<Point2<f64>>) {
        let (mut object, mut image) = (Vec::new(), Vec::new());
        for (id, corners) in markers {
            if let Some(obj) = self
                .marker_index(*id)
                .and_then(|k| self.marker_object_corners(k))
            {
                object.extend_from_slice(&obj);
                image.extend_from_slice(corners);
            }
        }
        (object, image)
    }

    fn marker_objects_f32(&self) -> Vec<[[f32; 2]; 4]> {
        let (m, g) = (self.marker_length as f32, self.separation as f32);
        (0..self.ids.len() as u32)
            .map(|k| {
                let (x, y) = (k % self.markers_x, k / self.markers_x);
                let (x0, y0) = (x as f32 * (m + g), y as f32 * (m + g));
                square_f32(x0, y0, m)
            })
            .collect()
    }

    /// The board as a `width` x `height` picture with `margin` white pixels on every side:
    /// pixel for pixel `GridBoard.generateImage`. As in OpenCV the grid is stretched to the
    /// area separately in x and y, so give the picture the board's aspect ratio to print it.
    pub fn image(
        &self,
        width: u32,
        height: u32,
        margin: u32,
        border_bits: u32,
    ) -> Result<GrayImage, BoardError> {
        let too_small = |why: &str| too_small(width, height, margin, why);
        let (iw, ih) = inner_area(width, height, margin)?;
        let mut img = GrayImage::from_pixel(width, height, Luma([255]));
        paint_markers(
            &mut img,
            (margin, margin, iw, ih),
            &self.marker_objects_f32(),
            &self.ids,
            &self.dictionary,
            border_bits,
        )
        .map_err(|e| e.unwrap_or_else(|| too_small("a marker leaves the image")))?;
        Ok(img)
    }

    /// The board as an SVG to print at 100 % (see [`CharucoBoard::svg`]).
    pub fn svg(
        &self,
        unit_mm: f64,
        margin_mm: f64,
        border_bits: u32,
    ) -> Result<String, BoardError> {
        let (m, g) = (self.marker_length, self.separation);
        let markers = (0..self.ids.len())
            .filter_map(|k| {
                let c = self.marker_object_corners(k)?;
                Some((self.ids[k], c[0].x, c[0].y, m))
            })
            .collect();
        let caption = format!(
            "ArUco grid {}x{} markers, marker {} mm, separation {} mm, {}, first id {}",
            self.markers_x,
            self.markers_y,
            num(m * unit_mm),
            num(g * unit_mm),
            self.dictionary.label(),
            self.ids.first().copied().unwrap_or(0)
        );
        board_svg(
            &SvgLayout {
                width: f64::from(self.markers_x) * m + f64::from(self.markers_x - 1) * g,
                height: f64::from(self.markers_y) * m + f64::from(self.markers_y - 1) * g,
                squares: Vec::new(),
                markers,
                dictionary: &self.dictionary,
                caption,
            },
            unit_mm,
            margin_mm,
            border_bits,
        )
    }
}

/// What one board SVG shows, in board units (origin at the board's top-left).
struct SvgLayout<'a> {
    width: f64,
    height: f64,
    /// Black squares: (x, y, side).
    squares: Vec<(f64, f64, f64)>,
    /// Markers: (id, x, y, side).
    markers: Vec<(u32, f64, f64, f64)>,
    dictionary: &'a Dictionary,
    caption: String,
}

/// The SVG of a board to print at 100 %: `unit_mm` millimetres per board unit (1000 when the
/// lengths are metres), a white quiet zone of `margin_mm` on every side and a caption with the
/// parameters below it. Width and height are in mm and the viewBox is in mm, so a print at
/// 100 % (no fit to page) has the board's true size.
fn board_svg(
    layout: &SvgLayout,
    unit_mm: f64,
    margin_mm: f64,
    border_bits: u32,
) -> Result<String, BoardError> {
    positive("millimetres per unit", unit_mm)?;
    if !(margin_mm.is_finite() && margin_mm >= 0.0) {
        return Err(BoardError::BadLength {
            what: "margin (mm)",
            value: margin_mm,
        });
    }
    if border_bits == 0 {
        return Err(DictionaryError::BorderTooThin { border_bits }.into());
    }
    let (bw, bh) = (layout.width * unit_mm, layout.height * unit_mm);
    let font = 3.5f64;
    let strip = font * 2.2;
    let (w, h) = (bw + 2.0 * margin_mm, bh + 2.0 * margin_mm + strip);
    let n = layout.dictionary.marker_size();
    let border = border_bits as usize;
    let cells = n + 2 * border;
    let mut svg = String::new();
    let _ = writeln!(svg, r#"<?xml version="1.0" encoding="UTF-8"?>"#);
    let _ = writeln!(
        svg,
        r#"<svg xmlns="http://www.w3.org/2000/svg" width="{}mm" height="{}mm" viewBox="0 0 {} {}">"#,
        num(w),
        num(h),
        num(w),
        num(h)
    );
    let _ = writeln!(
        svg,
        "<!-- {}. Print at 100 % (no fit to page); units of this drawing are millimetres. -->",
        xml_escape(&layout.caption)
    );
    let _ = writeln!(
        svg,
        r##"<rect width="{}" height="{}" fill="#fff"/>"##,
        num(w),
        num(h)
    );
    let _ = writeln!(svg, r##"<g fill="#000" shape-rendering="crispEdges">"##);
    let at = |v: f64| margin_mm + v * unit_mm;
    for &(x, y, s) in &layout.squares {
        let _ = writeln!(
            svg,
            r#"<rect x="{}" y="{}" width="{}" height="{}"/>"#,
            num(at(x)),
            num(at(y)),
            num(s * unit_mm),
            num(s * unit_mm)
        );
    }
    for &(id, x, y, s) in &layout.markers {
        let code = layout.dictionary.bits(id as usize)?.cells();
        let cell = s * unit_mm / cells as f64;
        for (row, start, run) in black_runs(layout.dictionary, code, border) {
            let _ = writeln!(
                svg,
                r#"<path d="M{} {}h{}v{}h-{}z"/>"#,
                num(at(x) + start as f64 * cell),
                num(at(y) + row as f64 * cell),
                num(run as f64 * cell),
                num(cell),
                num(run as f64 * cell)
            );
        }
    }
    let _ = writeln!(svg, "</g>");
    let _ = writeln!(
        svg,
        r##"<text x="{}" y="{}" font-family="sans-serif" font-size="{}" fill="#000">{}</text>"##,
        num(margin_mm),
        num(bh + 2.0 * margin_mm + font * 1.3),
        num(font),
        xml_escape(&layout.caption)
    );
    let _ = writeln!(svg, "</svg>");
    Ok(svg)
}

/// A plain chessboard of `squares` (across, down; top-left square black) as a `width` x
/// `height` picture with `margin` white pixels: laid out as OpenCV lays out a ChArUco board of
/// that size (the limiting side fills the area, the other is centred), without the markers.
pub fn chessboard_image(
    (squares_x, squares_y): (u32, u32),
    width: u32,
    height: u32,
    margin: u32,
) -> Result<GrayImage, BoardError> {
    if squares_x < 2 || squares_y < 2 {
        return Err(BoardError::TooFewSquares {
            squares_x,
            squares_y,
        });
    }
    let (p, zone) = board_zone((squares_x, squares_y), width, height, margin)?;
    let mut img = GrayImage::from_pixel(width, height, Luma([255]));
    fill_black_squares(
        &mut img,
        (width, height, margin),
        zone,
        p,
        (squares_x, squares_y),
        |x, y| (x + y) % 2 == 0,
    )?;
    Ok(img)
}

/// A plain chessboard as an SVG to print at 100 % (see [`CharucoBoard::svg`]); `square_length`
/// in board units, `unit_mm` millimetres per unit.
pub fn chessboard_svg(
    (squares_x, squares_y): (u32, u32),
    square_length: f64,
    unit_mm: f64,
    margin_mm: f64,
) -> Result<String, BoardError> {
    if squares_x < 2 || squares_y < 2 {
        return Err(BoardError::TooFewSquares {
            squares_x,
            squares_y,
        });
    }
    positive("square length", square_length)?;
    let s = square_length;
    let squares = (0..squares_y)
        .flat_map(|y| (0..squares_x).map(move |x| (x, y)))
        .filter(|(x, y)| (x + y) % 2 == 0)
        .map(|(x, y)| (f64::from(x) * s, f64::from(y) * s, s))
        .collect();
    // Any dictionary: a chessboard has no markers.
    let dictionary = Dictionary::predefined("DICT_4X4_50")?;
    let caption = format!(
        "chessboard {squares_x}x{squares_y} squares ({}x{} inner corners), square {} mm",
        squares_x - 1,
        squares_y - 1,
        num(s * unit_mm)
    );
    board_svg(
        &SvgLayout {
            width: f64::from(squares_x) * s,
            height: f64::from(squares_y) * s,
            squares,
            markers: Vec::new(),
            dictionary,
            caption,
        },
        unit_mm,
        margin_mm,
        1,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dict() -> Dictionary {
        Dictionary::predefined("DICT_4X4_50").unwrap().clone()
    }

    #[test]
    fn layouts_place_markers_as_opencv() {
        // 5x4: current layout, markers where x + y is odd; legacy (even rows), where it is even.
        let b = CharucoBoard::new((5, 4), 0.04, 0.03, dict()).unwrap();
        let first: Vec<_> = (0..6).map(|k| b.marker_square(k).unwrap()).collect();
        assert_eq!(first, [(1, 0), (3, 0), (0, 1), (2, 1), (4, 1), (1, 2)]);
        let l = b.clone().legacy(true);
        let first: Vec<_> = (0..6).map(|k| l.marker_square(k).unwrap()).collect();
        assert_eq!(first, [(0, 0), (2, 0), (4, 0), (1, 1), (3, 1), (0, 2)]);
        // Odd row count: both layouts are the same.
        let odd = CharucoBoard::new((5, 3), 0.04, 0.03, dict()).unwrap();
        assert_eq!(odd.clone().legacy(true).marker_squares, odd.marker_squares);
    }

    #[test]
    fn nearest_markers_touch_the_corner() {
        for legacy in [false, true] {
            let b = CharucoBoard::new((6, 4), 1.0, 0.8, dict())
                .unwrap()
                .legacy(legacy);
            for id in 0..b.corner_count() as u32 {
                let c = b.corner(id).unwrap();
                let near = b.nearest_markers(id).unwrap();
                assert!(near[0].0 < near[1].0);
                for (k, corner) in near {
                    let m = b.marker_object_corners(k).unwrap()[corner];
                    // The touching marker corner is (s − m)/2 away in x and in y.
                    assert!(((m.x - c.x).abs() - 0.1).abs() < 1e-12, "{id} {legacy}");
                    assert!(((m.y - c.y).abs() - 0.1).abs() < 1e-12, "{id} {legacy}");
                }
            }
        }
    }

    #[test]
    fn bad_boards_are_refused_with_the_reason() {
        let d = dict();
        assert!(matches!(
            CharucoBoard::new((1, 5), 1.0, 0.5, d.clone()),
            Err(BoardError::TooFewSquares { .. })
        ));
        assert!(matches!(
            CharucoBoard::new((5, 5), 1.0, 1.0, d.clone()),
            Err(BoardError::MarkerNotSmaller { .. })
        ));
        assert!(matches!(
            CharucoBoard::new((5, 5), f64::NAN, 0.5, d.clone()),
            Err(BoardError::BadLength { .. })
        ));
        // 12x9 has 54 markers; DICT_4X4_50 has 50.
        assert!(matches!(
            CharucoBoard::new((12, 9), 1.0, 0.5, d.clone()),
            Err(BoardError::IdOutOfRange { id: 50, .. })
        ));
        // Refused without allocating the ids of 5·10^9 markers.
        assert!(matches!(
            CharucoBoard::new((100_000, 100_000), 1.0, 0.5, d.clone()),
            Err(BoardError::IdOutOfRange { .. })
        ));
        assert!(matches!(
            GridBoard::new((u32::MAX, u32::MAX), 1.0, 0.5, d.clone()),
            Err(BoardError::IdOutOfRange { .. })
        ));
        let b = GridBoard::new((2, 2), 1.0, 0.2, d.clone()).unwrap();
        assert!(matches!(
            b.clone().with_ids(vec![1, 2, 3, 1]),
            Err(BoardError::DuplicateId { id: 1 })
        ));
        assert!(matches!(
            b.clone().with_ids(vec![1, 2]),
            Err(BoardError::IdCount { .. })
        ));
        assert!(matches!(
            b.with_first_id(48),
            Err(BoardError::IdOutOfRange { id: 50, .. })
        ));
        let c = CharucoBoard::new((3, 3), 1.0, 0.5, d).unwrap();
        assert!(matches!(
            c.image(20, 20, 10, 1),
            Err(BoardError::ImageTooSmall { .. })
        ));
        assert!(matches!(
            c.image(20, 20, u32::MAX, 1),
            Err(BoardError::ImageTooSmall { .. })
        ));
        assert!(matches!(
            c.image(100_000, 100, 0, 1),
            Err(BoardError::ImageTooLarge { .. })
        ));
    }

    #[test]
    fn collinear_corners_are_recognised() {
        let b = CharucoBoard::new((6, 5), 1.0, 0.7, dict()).unwrap();
        assert!(b.corners_collinear(&[0, 1]));
        assert!(b.corners_collinear(&[0, 1, 2, 3]));
        assert!(b.corners_collinear(&[0, 5, 10]));
        assert!(!b.corners_collinear(&[0, 1, 5]));
    }
}
