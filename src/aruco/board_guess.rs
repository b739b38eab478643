//! Which board is this? Given only the markers detected in one or more photos and their
//! dictionary, the ChArUco board ([`CharucoBoard`](super::board::CharucoBoard): squares across, legacy layout, first id,
//! marker/square ratio) or grid board ([`GridBoard`](super::board::GridBoard): markers across, first id,
//! separation/marker ratio) that best explains them ([`guess_board`]).
//!
//! The ids alone cannot tell a board: ids 0..80 fit 18x9 squares as well as 9x18 or 27x6. So
//! every candidate layout is tested on the geometry. A layout puts each id at a board position
//! (in pitches: squares for ChArUco, marker + separation for a grid); for each detected marker,
//! an affine map fitted to its nearest neighbours in the image (their board positions to their
//! image centres) must predict where the marker itself is, and must map its four corners into
//! the right quadrants (TL, TR, BR, BL as printed: no mirror, no quarter turn). Neighbours
//! only, never one homography for the whole view, because the photos come from wide lenses:
//! over two or three squares barrel distortion is small, over the whole board it is not.
//! The layout that predicts the most markers wins; the marker side in the fitted map gives the
//! ratio.
//!
//! What the photos cannot say: the rows beyond the last marker seen and the markers before the
//! first. The guess is the *smallest* board that holds every id seen (rows and first id from
//! the smallest and largest ids); a board with more rows, or one that starts earlier, explains
//! the same photos. [`BoardGuess::caveat`] says so in words.

use super::board_file::BoardSpec;
use super::dictionary::Dictionary;
use super::types::Marker;
use nalgebra::{Matrix2, Point2, Vector2};
use std::collections::{BTreeMap, HashMap, HashSet};
use std::fmt;
use thiserror::Error;

/// Fewest markers a guess needs predicted by their neighbours: below this a layout can agree
/// with the photos by chance.
pub const MIN_GUESS_MARKERS: usize = 8;

/// Neighbours fitted around each marker: a ChArUco marker has 4 diagonal neighbours at √2
/// squares and 4 at 2 squares, a grid marker 4 at one pitch and 4 diagonal ones.
const NEIGHBOURS: usize = 6;

/// Neighbours farther than this many marker sides (image, √area) are not neighbours: with a
/// ratio of 0.5 the second ring of a ChArUco board is 4 sides away.
const NEIGHBOUR_RADIUS_SIDES: f64 = 5.0;

/// A marker is predicted when its centre is within this many of its sides of where its
/// neighbours put it. A wrong layout misplaces a neighbour by a whole square (1.25 sides or
/// more); perspective over the neighbourhood moves the right prediction by a few hundredths.
const INLIER_SIDES: f64 = 0.3;

/// A runner-up whose [`BoardCandidate::net`] is this fraction of the best's makes the guess
/// ambiguous.
const AMBIGUOUS_FRACTION: f64 = 0.9;

/// The best layout must predict at least this fraction of the markers it could test.
const MIN_INLIER_FRACTION: f64 = 0.5;

/// Neighbour id differences looked at to propose column counts (the most frequent ones).
const PROPOSING_DIFFERENCES: usize = 6;

/// Candidates kept after the first pass on a sample of markers, and the sample size.
const SHORTLIST: usize = 24;
const SAMPLE_MARKERS: usize = 160;

/// A board as the photos show it (no lengths: the photos give only ratios).
#[derive(Debug, Clone, PartialEq)]
pub enum GuessedBoard {
    /// A ChArUco board.
    Charuco {
        /// Squares across and down (down: the fewest rows that hold the largest id seen).
        squares: (u32, u32),
        /// OpenCV's legacy layout (the top-left square holds a marker; even rows only).
        legacy: bool,
        /// Id of the first marker (the smallest board that holds the smallest id seen).
        first_id: u32,
        /// Marker side / square side, measured in the photos.
        marker_ratio: f64,
    },
    /// A grid of markers.
    Grid {
        /// Markers across and down (down: the fewest rows that hold the largest id seen).
        markers: (u32, u32),
        /// Id of the first marker.
        first_id: u32,
        /// Gap between markers / marker side, measured in the photos.
        separation_ratio: f64,
    },
}

impl GuessedBoard {
    /// The board description (`overcam charuco --board` reads it): `length_m` is the side of
    /// a ChArUco square or of a grid marker, metres (the photos do not give the scale; corner
    /// detection does not need it, poses do). `dictionary` is written as given.
    pub fn spec(&self, dictionary: &str, length_m: f64) -> BoardSpec {
        match *self {
            GuessedBoard::Charuco {
                squares,
                legacy,
                first_id,
                marker_ratio,
            } => BoardSpec::Charuco {
                squares: [squares.0, squares.1],
                square_length: length_m,
                marker_length: round_ratio(marker_ratio) * length_m,
                dictionary: dictionary.to_string(),
                legacy,
                first_id,
            },
            GuessedBoard::Grid {
                markers,
                first_id,
                separation_ratio,
            } => BoardSpec::Grid {
                markers: [markers.0, markers.1],
                marker_length: length_m,
                separation: round_ratio(separation_ratio) * length_m,
                dictionary: dictionary.to_string(),
                first_id,
            },
        }
    }

    /// Markers on the board.
    fn marker_count(&self) -> u64 {
        match *self {
            GuessedBoard::Charuco { squares, .. } => {
                u64::from(squares.0) * u64::from(squares.1) / 2
            }
            GuessedBoard::Grid { markers, .. } => u64::from(markers.0) * u64::from(markers.1),
        }
    }

    fn first_id(&self) -> u32 {
        match *self {
            GuessedBoard::Charuco { first_id, .. } | GuessedBoard::Grid { first_id, .. } => {
                first_id
            }
        }
    }
}

/// A guessed length ratio as board descriptions carry it (three decimals: ratios are measured
/// to about a percent); the CLI derives a square length from a marker length with it.
pub fn round_ratio(r: f64) -> f64 {
    (r * 1000.0).round() / 1000.0
}

impl fmt::Display for GuessedBoard {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GuessedBoard::Charuco {
                squares,
                legacy,
                first_id,
                marker_ratio,
            } => write!(
                f,
                "ChArUco {}x{} squares{}, first id {first_id}, marker/square {marker_ratio:.3}",
                squares.0,
                squares.1,
                if *legacy { " (legacy layout)" } else { "" }
            ),
            GuessedBoard::Grid {
                markers,
                first_id,
                separation_ratio,
            } => write!(
                f,
                "grid {}x{} markers, first id {first_id}, separation/marker {separation_ratio:.3}",
                markers.0, markers.1
            ),
        }
    }
}

/// One layout and how well it explains the photos.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardCandidate {
    /// The board.
    pub board: GuessedBoard,
    /// Markers whose neighbours predict them under this layout.
    pub inliers: usize,
    /// Markers that could be tested (enough neighbours, not all on one board line).
    pub tested: usize,
    /// RMS distance of the predicted inlier centres from the detected ones, marker sides.
    pub rms_sides: f64,
}

impl BoardCandidate {
    /// Markers predicted less markers missed: what candidates are ranked by.
    pub fn net(&self) -> i64 {
        2 * self.inliers as i64 - self.tested as i64
    }

    /// Fraction of the tested markers that this layout predicts, 0 to 1.
    pub fn score(&self) -> f64 {
        if self.tested == 0 {
            0.0
        } else {
            self.inliers as f64 / self.tested as f64
        }
    }
}

/// The board that best explains the photos, and the others tried.
#[derive(Debug, Clone, PartialEq)]
pub struct BoardGuess {
    /// The best layout.
    pub best: BoardCandidate,
    /// The next best layouts, best first (other column counts, kinds or first ids).
    pub runners_up: Vec<BoardCandidate>,
    /// Distinct ids detected over all photos.
    pub ids_seen: usize,
    /// Smallest and largest id detected.
    pub id_range: (u32, u32),
}

impl BoardGuess {
    /// What the photos cannot tell, in words (for the user).
    pub fn caveat(&self) -> String {
        let (lo, hi) = self.id_range;
        let rows = match self.best.board {
            GuessedBoard::Charuco { squares, .. } => squares.1,
            GuessedBoard::Grid { markers, .. } => markers.1,
        };
        format!(
            "rows ({rows}) and first id ({}) are the smallest board that holds the ids seen \
             ({lo}..={hi}, {} distinct): a board with more rows, or whose ids start earlier, \
             explains the same photos",
            self.best.board.first_id(),
            self.ids_seen
        )
    }
}

/// Why no board could be named.
#[derive(Debug, Error, PartialEq)]
pub enum GuessError {
    /// Too few markers to test any layout.
    #[error(
        "{found} distinct markers detected, a board guess needs at least {need} (photograph more of the board)"
    )]
    TooFewMarkers {
        /// Distinct ids detected.
        found: usize,
        /// Needed.
        need: usize,
    },
    /// A detected id is not in the dictionary (the markers came from another dictionary).
    #[error("marker id {id} is not in {dictionary} (ids 0..{len})")]
    IdOutOfRange {
        /// The id.
        id: u32,
        /// The dictionary's label.
        dictionary: String,
        /// Its size.
        len: usize,
    },
    /// The markers seen lie along one line in every photo (one row of the board): any board
    /// with room for the row fits.
    #[error(
        "the markers seen lie along one row of the board: any ChArUco board of at least {} \
         squares across, or grid of at least {markers_in_row} markers across, fits; photograph \
         two rows or more", 2 * markers_in_row
    )]
    OneRow {
        /// Ids from the smallest to the largest seen.
        markers_in_row: u32,
    },
    /// No layout predicts enough markers from their neighbours.
    #[error(
        "no ChArUco or grid layout explains the markers: the best, {best}, predicts {inliers} of \
         {tested} from their neighbours (needs {need} and half); are they one flat board?"
    )]
    NoLayout {
        /// The best layout tried (text).
        best: String,
        /// Markers it predicts.
        inliers: usize,
        /// Markers it tested.
        tested: usize,
        /// Markers needed.
        need: usize,
    },
    /// Two different boards explain the photos about as well.
    #[error(
        "ambiguous: {best} predicts {best_inliers} markers and {other} predicts {other_inliers}; \
         the photos do not tell them apart (show more rows, or the board's right edge)"
    )]
    Ambiguous {
        /// The best layout (text).
        best: String,
        /// Its predicted markers.
        best_inliers: usize,
        /// The runner-up (text).
        other: String,
        /// Its predicted markers.
        other_inliers: usize,
    },
}

/// One detected marker, reduced to what the layouts are tested on.
#[derive(Debug, Clone, Copy)]
struct Seen {
    id: u32,
    /// Intersection of the diagonals: the image of the marker centre under any homography.
    centre: Point2<f64>,
    corners: [Point2<f64>; 4],
    /// √(image area), pixels.
    side: f64,
}

/// A layout family member before rows and first id are settled: board position of an id in
/// pitches, relative to an arbitrary origin.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
enum Layout {
    /// ChArUco of `columns` squares, current layout, first id ≡ `offset` (mod columns).
    Charuco { columns: u32, offset: u32 },
    /// Grid of `columns` markers, first id ≡ `offset` (mod columns).
    Grid { columns: u32, offset: u32 },
}

impl Layout {
    /// (column, row) of `id`, rows possibly negative (the origin is the block of `offset`).
    fn cell(self, id: u32) -> (i64, i64) {
        match self {
            Layout::Charuco { columns, offset } => {
                let w = i64::from(columns);
                let idx = i64::from(id) - i64::from(offset);
                let (block, k) = (idx.div_euclid(w), idx.rem_euclid(w));
                // Current layout: even rows hold the odd columns (⌊W/2⌋ markers), odd rows
                // the even columns.
                let n0 = w / 2;
                if k < n0 {
                    (2 * k + 1, 2 * block)
                } else {
                    (2 * (k - n0), 2 * block + 1)
                }
            }
            Layout::Grid { columns, offset } => {
                let w = i64::from(columns);
                let idx = i64::from(id) - i64::from(offset);
                (idx.rem_euclid(w), idx.div_euclid(w))
            }
        }
    }

    /// Board position of the marker centre, pitches (ChArUco: squares).
    fn position(self, id: u32) -> Vector2<f64> {
        let (x, y) = self.cell(id);
        Vector2::new(x as f64, y as f64)
    }

    /// The smallest board of this layout that holds `ids`, or `None` if it would need ids
    /// below 0 (the layout is impossible) or beyond the dictionary.
    fn board(self, ids: &[u32], ratio: f64, dictionary_len: usize) -> Option<GuessedBoard> {
        let rows: Vec<i64> = ids.iter().map(|&id| self.cell(id).1).collect();
        let (ymin, ymax) = (*rows.iter().min()?, *rows.iter().max()?);
        let span = u32::try_from(ymax - ymin + 1).ok()?;
        let board = match self {
            Layout::Charuco { columns, offset } => {
                let w = i64::from(columns);
                // First id of row ymin: rows come in blocks of two (⌊W/2⌋ then ⌈W/2⌉).
                let block_first = i64::from(offset) + w * ymin.div_euclid(2);
                let (first, legacy, rows) = if ymin.rem_euclid(2) == 0 {
                    (block_first, false, span.max(2))
                } else {
                    // The first row seen holds the even columns: the legacy layout, whose
                    // rows are even in number (with odd rows both layouts are the same).
                    (block_first + w / 2, true, (span + span % 2).max(2))
                };
                GuessedBoard::Charuco {
                    squares: (columns, rows),
                    legacy,
                    first_id: u32::try_from(first).ok()?,
                    marker_ratio: ratio,
                }
            }
            Layout::Grid { columns, offset } => {
                let first = i64::from(offset) + i64::from(columns) * ymin;
                GuessedBoard::Grid {
                    markers: (columns, span),
                    first_id: u32::try_from(first).ok()?,
                    separation_ratio: 1.0 / ratio - 1.0,
                }
            }
        };
        // A marker as large as its square (or pitch) is no board.
        if !(ratio > 0.0 && ratio < 1.0) {
            return None;
        }
        let end = u64::from(board.first_id()) + board.marker_count();
        (end <= dictionary_len as u64).then_some(board)
    }
}

/// The markers of one photo with, for each, its nearest neighbours (indices into `seen`).
struct View {
    seen: Vec<Seen>,
    neighbours: Vec<Vec<usize>>,
}

/// The ChArUco board (or grid board) that best explains `views`, the markers detected in each
/// photo of one board (ids of `dictionary`, corners in pixels as the detector gives them).
/// Markers whose id appears twice in one photo are left out (a board has each id once).
pub fn guess_board(
    views: &[Vec<Marker>],
    dictionary: &Dictionary,
) -> Result<BoardGuess, GuessError> {
    let views: Vec<View> = views.iter().map(|m| view(m)).collect();
    let mut ids: Vec<u32> = views
        .iter()
        .flat_map(|v| v.seen.iter().map(|s| s.id))
        .collect::<HashSet<_>>()
        .into_iter()
        .collect();
    ids.sort_unstable();
    if let Some(&id) = ids.iter().find(|&&id| id as usize >= dictionary.len()) {
        return Err(GuessError::IdOutOfRange {
            id,
            dictionary: dictionary.label().to_string(),
            len: dictionary.len(),
        });
    }
    if ids.len() < MIN_GUESS_MARKERS {
        return Err(GuessError::TooFewMarkers {
            found: ids.len(),
            need: MIN_GUESS_MARKERS,
        });
    }
    let layouts = proposed_layouts(&views, &ids)?;
    // First pass on a sample of markers spread over the views, then the shortlist on all.
    let total: usize = views.iter().map(|v| v.seen.len()).sum();
    let stride = total.div_ceil(SAMPLE_MARKERS).max(1);
    let mut first: Vec<(Tally, Layout)> = layouts
        .iter()
        .map(|&l| (tally(&views, l, stride), l))
        .collect();
    first.sort_by(|a, b| b.0.rank_cmp(&a.0));
    let mut scored: Vec<(Tally, Layout)> = first
        .into_iter()
        .take(SHORTLIST)
        .map(|(_, l)| (tally(&views, l, 1), l))
        .collect();
    scored.sort_by(|a, b| b.0.rank_cmp(&a.0).then(a.1.cmp(&b.1)));
    let mut candidates: Vec<BoardCandidate> = Vec::new();
    for (t, layout) in scored {
        let Some(board) = layout.board(&ids, t.ratio(), dictionary.len()) else {
            continue;
        };
        if candidates.iter().any(|c| c.board == board) {
            continue;
        }
        candidates.push(BoardCandidate {
            board,
            inliers: t.inliers,
            tested: t.tested,
            rms_sides: t.rms(),
        });
    }
    let mut candidates = candidates.into_iter();
    let Some(best) = candidates.next() else {
        return Err(GuessError::NoLayout {
            best: "none".into(),
            inliers: 0,
            tested: 0,
            need: MIN_GUESS_MARKERS,
        });
    };
    if best.inliers < MIN_GUESS_MARKERS || best.score() < MIN_INLIER_FRACTION {
        return Err(GuessError::NoLayout {
            best: best.board.to_string(),
            inliers: best.inliers,
            tested: best.tested,
            need: MIN_GUESS_MARKERS,
        });
    }
    let runners_up: Vec<BoardCandidate> = candidates.take(5).collect();
    if let Some(other) = runners_up.first() {
        if other.net() as f64 >= AMBIGUOUS_FRACTION * best.net() as f64 {
            return Err(GuessError::Ambiguous {
                best: best.board.to_string(),
                best_inliers: best.inliers,
                other: other.board.to_string(),
                other_inliers: other.inliers,
            });
        }
    }
    Ok(BoardGuess {
        best,
        runners_up,
        ids_seen: ids.len(),
        id_range: (ids[0], ids[ids.len() - 1]),
    })
}

/// The usable markers of one photo and their neighbours.
fn view(markers: &[Marker]) -> View {
    let mut count: HashMap<u32, usize> = HashMap::new();
    for m in markers {
        *count.entry(m.id).or_default() += 1;
    }
    let seen: Vec<Seen> = markers
        .iter()
        .filter(|m| count.get(&m.id) == Some(&1))
        .filter_map(seen)
        .collect();
    let neighbours = seen
        .iter()
        .enumerate()
        .map(|(a, s)| {
            let mut near: Vec<(f64, usize)> = seen
                .iter()
                .enumerate()
                .filter(|&(b, _)| b != a)
                .map(|(b, t)| ((t.centre - s.centre).norm(), b))
                .filter(|&(d, _)| d <= NEIGHBOUR_RADIUS_SIDES * s.side)
                .collect();
            near.sort_by(|x, y| x.0.total_cmp(&y.0));
            near.into_iter().take(NEIGHBOURS).map(|(_, b)| b).collect()
        })
        .collect();
    View { seen, neighbours }
}

/// A marker's centre and size, or `None` for a degenerate or non-finite quadrilateral.
fn seen(m: &Marker) -> Option<Seen> {
    let c = m.corners;
    if c.iter().any(|p| !(p.x.is_finite() && p.y.is_finite())) {
        return None;
    }
    // Shoelace area; the detector's corners are clockwise in the image (positive with y down).
    let area = 0.5
        * (0..4)
            .map(|k| {
                let (p, q) = (c[k], c[(k + 1) % 4]);
                p.x * q.y - q.x * p.y
            })
            .sum::<f64>();
    if area.abs() < 1.0 {
        return None;
    }
    // Diagonals 0–2 and 1–3: p0 + s·(p2 − p0) = p1 + u·(p3 − p1).
    let (d0, d1) = (c[2] - c[0], c[3] - c[1]);
    let det = d0.x * (-d1.y) - d0.y * (-d1.x);
    if det.abs() < 1e-9 {
        return None;
    }
    let r = c[1] - c[0];
    let s = (r.x * (-d1.y) - r.y * (-d1.x)) / det;
    Some(Seen {
        id: m.id,
        centre: c[0] + d0 * s,
        corners: c,
        side: area.abs().sqrt(),
    })
}

/// Layouts worth testing: column counts from the id differences of neighbouring markers (a
/// ChArUco marker's diagonal neighbours differ by about W/2, the one below by W; a grid
/// marker's neighbour below by W), each with every first-id offset.
fn proposed_layouts(views: &[View], ids: &[u32]) -> Result<Vec<Layout>, GuessError> {
    let mut differences: BTreeMap<u32, usize> = BTreeMap::new();
    for v in views {
        for (a, near) in v.neighbours.iter().enumerate() {
            for &b in near.iter().take(4) {
                let d = v.seen[a].id.abs_diff(v.seen[b].id);
                if d >= 2 {
                    *differences.entry(d).or_default() += 1;
                }
            }
        }
    }
    if differences.is_empty() || along_one_line(views) {
        return Err(GuessError::OneRow {
            markers_in_row: (ids[ids.len() - 1] - ids[0] + 1).min(u32::MAX / 2),
        });
    }
    let mut frequent: Vec<(u32, usize)> = differences.into_iter().collect();
    frequent.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
    // Beyond twice the id span every seen marker is in one row of any layout.
    let widest = (ids[ids.len() - 1] - ids[0] + 1).saturating_mul(2) + 2;
    let mut charuco = HashSet::new();
    let mut grid = HashSet::new();
    for &(d, _) in frequent.iter().take(PROPOSING_DIFFERENCES) {
        for w in [
            2 * d - 2,
            2 * d - 1,
            2 * d,
            2 * d + 1,
            2 * d + 2,
            d - 1,
            d,
            d + 1,
        ] {
            if (2..=widest).contains(&w) {
                charuco.insert(w);
            }
        }
        for w in [d - 1, d, d + 1] {
            if (1..=widest).contains(&w) {
                grid.insert(w);
            }
        }
    }
    let mut layouts = Vec::new();
    for &columns in &charuco {
        layouts.extend((0..columns).map(|offset| Layout::Charuco { columns, offset }));
    }
    for &columns in &grid {
        layouts.extend((0..columns).map(|offset| Layout::Grid { columns, offset }));
    }
    layouts.sort_unstable();
    Ok(layouts)
}

/// Whether (nearly) every marker and its neighbours lie on one image line: one row seen. Local,
/// so that a row bent by a wide lens still counts as a line.
fn along_one_line(views: &[View]) -> bool {
    let (mut lines, mut total) = (0usize, 0usize);
    for v in views {
        for (a, near) in v.neighbours.iter().enumerate() {
            if near.len() < 2 {
                continue;
            }
            total += 1;
            let pts: Vec<Vector2<f64>> = std::iter::once(a)
                .chain(near.iter().copied())
                .map(|k| v.seen[k].centre.coords)
                .collect();
            let mean = pts.iter().sum::<Vector2<f64>>() / pts.len() as f64;
            let scatter = pts
                .iter()
                .map(|p| (p - mean) * (p - mean).transpose())
                .sum::<Matrix2<f64>>()
                / pts.len() as f64;
            let (tr, det) = (scatter.trace(), scatter.determinant());
            let small = tr / 2.0 - (tr * tr / 4.0 - det).max(0.0).sqrt();
            // Two rows of a ChArUco board are √2 squares apart: about a side of spread.
            if small.max(0.0).sqrt() < 0.2 * v.seen[a].side {
                lines += 1;
            }
        }
    }
    total > 0 && lines * 10 >= total * 9
}

/// How one layout fares on the markers.
#[derive(Debug, Clone, Default)]
struct Tally {
    inliers: usize,
    tested: usize,
    squared_sides: f64,
    /// Marker side / pitch of each inlier, in the fitted map.
    ratios: Vec<f64>,
}

impl Tally {
    /// Predicted markers less missed ones: a layout that tests more markers only gains by
    /// predicting them.
    fn net(&self) -> i64 {
        2 * self.inliers as i64 - self.tested as i64
    }

    fn rank_cmp(&self, other: &Tally) -> std::cmp::Ordering {
        self.net()
            .cmp(&other.net())
            .then(other.rms().total_cmp(&self.rms()))
    }

    fn rms(&self) -> f64 {
        if self.inliers == 0 {
            f64::INFINITY
        } else {
            (self.squared_sides / self.inliers as f64).sqrt()
        }
    }

    /// Median ratio of the inliers.
    fn ratio(&self) -> f64 {
        let mut r = self.ratios.clone();
        if r.is_empty() {
            return 0.0;
        }
        r.sort_by(f64::total_cmp);
        r[r.len() / 2]
    }
}

/// Tests `layout` on every `stride`-th marker of the views.
fn tally(views: &[View], layout: Layout, stride: usize) -> Tally {
    let mut t = Tally::default();
    let mut k = 0usize;
    for v in views {
        for a in 0..v.seen.len() {
            k += 1;
            if !(k - 1).is_multiple_of(stride) {
                continue;
            }
            match predict(v, a, layout) {
                Prediction::Untestable => {}
                Prediction::Miss => t.tested += 1,
                Prediction::Hit { error_sides, ratio } => {
                    t.tested += 1;
                    t.inliers += 1;
                    t.squared_sides += error_sides * error_sides;
                    t.ratios.push(ratio);
                }
            }
        }
    }
    t
}

enum Prediction {
    /// Too few neighbours, or all on one board line.
    Untestable,
    Miss,
    Hit {
        /// Distance of the prediction from the detected centre, marker sides.
        error_sides: f64,
        /// Marker side / pitch in the fitted map.
        ratio: f64,
    },
}

/// Whether marker `a`'s neighbours, placed by `layout`, predict where it is and how it faces.
fn predict(v: &View, a: usize, layout: Layout) -> Prediction {
    let me = v.seen[a];
    let q_me = layout.position(me.id);
    let mut pts: Vec<(Vector2<f64>, Vector2<f64>)> = v.neighbours[a]
        .iter()
        .map(|&b| (layout.position(v.seen[b].id), v.seen[b].centre.coords))
        .collect();
    // A neighbour that the layout puts where the marker is (or farther than a local
    // neighbourhood reaches) cannot be its neighbour: the layout is wrong here.
    if pts
        .iter()
        .any(|(q, _)| (q - q_me).norm() < 0.5 || (q - q_me).norm() > 6.0)
    {
        return if pts.len() >= 3 {
            Prediction::Miss
        } else {
            Prediction::Untestable
        };
    }
    let Some(mut fit) = Affine::fit(&pts) else {
        return Prediction::Untestable;
    };
    // One neighbour may be a false detection: drop the worst if it is off, and refit.
    if pts.len() >= 4 {
        let (worst, err) = pts
            .iter()
            .enumerate()
            .map(|(k, (q, p))| (k, (fit.apply(q) - p).norm()))
            .max_by(|x, y| x.1.total_cmp(&y.1))
            .unwrap_or((0, 0.0));
        if err > INLIER_SIDES * me.side {
            pts.remove(worst);
            match Affine::fit(&pts) {
                Some(f) => fit = f,
                None => return Prediction::Miss,
            }
        }
    }
    let error_sides = (fit.apply(&q_me) - me.centre.coords).norm() / me.side;
    if error_sides > INLIER_SIDES {
        return Prediction::Miss;
    }
    // The corners in board units around the centre: TL (−,−), TR (+,−), BR (+,+), BL (−,+).
    let Some(inv) = fit.linear.try_inverse() else {
        return Prediction::Miss;
    };
    let signs = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
    let mut size = 0.0;
    for (c, (sx, sy)) in me.corners.iter().zip(signs) {
        let u = inv * (c - me.centre);
        if u.x * sx <= 0.0 || u.y * sy <= 0.0 {
            return Prediction::Miss;
        }
        size += u.x.abs() + u.y.abs();
    }
    Prediction::Hit {
        error_sides,
        ratio: size / 4.0,
    }
}

/// An affine map from board positions (pitches) to image points (pixels).
struct Affine {
    linear: Matrix2<f64>,
    board_mean: Vector2<f64>,
    image_mean: Vector2<f64>,
}

impl Affine {
    /// Least squares; `None` for fewer than 3 points or points along one board line.
    fn fit(pts: &[(Vector2<f64>, Vector2<f64>)]) -> Option<Self> {
        if pts.len() < 3 {
            return None;
        }
        let n = pts.len() as f64;
        let qm = pts.iter().map(|(q, _)| q).sum::<Vector2<f64>>() / n;
        let pm = pts.iter().map(|(_, p)| p).sum::<Vector2<f64>>() / n;
        let (mut qq, mut pq) = (Matrix2::zeros(), Matrix2::zeros());
        for (q, p) in pts {
            let (dq, dp) = (q - qm, p - pm);
            qq += dq * dq.transpose();
            pq += dp * dq.transpose();
        }
        // Collinear board points: the smaller eigenvalue of the scatter vanishes.
        let (tr, det) = (qq.trace(), qq.determinant());
        let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
        let (small, large) = (tr / 2.0 - disc, tr / 2.0 + disc);
        if large.is_nan() || large <= 0.0 || small < 0.02 * large {
            return None;
        }
        let linear = pq * qq.try_inverse()?;
        Some(Self {
            linear,
            board_mean: qm,
            image_mean: pm,
        })
    }

    fn apply(&self, q: &Vector2<f64>) -> Vector2<f64> {
        self.image_mean + self.linear * (q - self.board_mean)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::board::{CharucoBoard, GridBoard};
    use crate::aruco::{Detector, DetectorParameters};
    use image::{GrayImage, Luma};
    use nalgebra::Matrix3;

    /// `src` seen through the homography `h` (source pixel → output pixel) and then a barrel
    /// distortion of strength `k` about the output centre (r' = r / (1 + k·r²), r in units of
    /// the half diagonal), bilinear, grey 128 outside the source.
    fn warp(src: &GrayImage, h: &Matrix3<f64>, size: (u32, u32), k: f64) -> GrayImage {
        let inv = h.try_inverse().unwrap();
        let (cx, cy) = (f64::from(size.0) / 2.0, f64::from(size.1) / 2.0);
        let half = cx.hypot(cy);
        GrayImage::from_fn(size.0, size.1, |u, v| {
            // Output (distorted) → ideal: undo r' = r / (1 + k r²) by fixed point.
            let (du, dv) = ((f64::from(u) - cx) / half, (f64::from(v) - cy) / half);
            let rd = du.hypot(dv);
            let mut r = rd;
            for _ in 0..20 {
                r = rd * (1.0 + k * r * r);
            }
            let s = if rd > 0.0 { r / rd } else { 1.0 };
            let (x, y) = (cx + du * s * half, cy + dv * s * half);
            let p = inv * nalgebra::Vector3::new(x, y, 1.0);
            let (sx, sy) = (p.x / p.z, p.y / p.z);
            if !(sx >= 0.0 && sy >= 0.0)
                || sx >= f64::from(src.width() - 1)
                || sy >= f64::from(src.height() - 1)
            {
                return Luma([128]);
            }
            let (x0, y0) = (sx.floor() as u32, sy.floor() as u32);
            let (fx, fy) = (sx - f64::from(x0), sy - f64::from(y0));
            let g = |x, y| f64::from(src.get_pixel(x, y)[0]);
            let top = g(x0, y0) * (1.0 - fx) + g(x0 + 1, y0) * fx;
            let bottom = g(x0, y0 + 1) * (1.0 - fx) + g(x0 + 1, y0 + 1) * fx;
            Luma([(top * (1.0 - fy) + bottom * fy).round() as u8])
        })
    }

    /// A homography that puts the `w` x `h` source into the output quadrilateral `quad`
    /// (TL, TR, BR, BL).
    fn homography(w: f64, h: f64, quad: [(f64, f64); 4]) -> Matrix3<f64> {
        let v = |(x, y): (f64, f64)| nalgebra::Vector2::new(x, y);
        let src = [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)].map(v);
        crate::calib::zhang::find_homography(&src, &quad.map(v), false).unwrap()
    }

    fn detect(img: &GrayImage, dict: &Dictionary) -> Vec<Marker> {
        let mut det = Detector::new(dict.clone(), DetectorParameters::default()).unwrap();
        det.detect(img).unwrap().markers
    }

    /// Two views of a board image: tilted one way, and tilted the other way with distortion.
    fn views_of(board: &GrayImage, dict: &Dictionary) -> Vec<Vec<Marker>> {
        let (w, h) = (f64::from(board.width()), f64::from(board.height()));
        let a = homography(
            w,
            h,
            [(60.0, 40.0), (780.0, 90.0), (740.0, 560.0), (90.0, 600.0)],
        );
        let b = homography(
            w,
            h,
            [(120.0, 70.0), (700.0, 30.0), (760.0, 620.0), (40.0, 520.0)],
        );
        vec![
            detect(&warp(board, &a, (820, 660), 0.0), dict),
            detect(&warp(board, &b, (820, 660), 0.25), dict),
        ]
    }

    fn dict(name: &str) -> Dictionary {
        Dictionary::predefined(name).unwrap().clone()
    }

    #[test]
    fn rendered_charuco_boards_are_recovered() {
        // (squares, ratio, legacy, first id, dictionary)
        let cases = [
            ((7, 5), 0.75, false, 0, "DICT_5X5_100"),
            ((8, 6), 0.8, true, 0, "DICT_4X4_50"),
            ((6, 4), 0.6, false, 13, "DICT_4X4_50"),
            ((5, 4), 0.7, true, 10, "DICT_6X6_250"),
            ((9, 6), 0.7, false, 0, "DICT_4X4_50"),
        ];
        for (squares, ratio, legacy, first, name) in cases {
            let d = dict(name);
            let board = CharucoBoard::new(squares, 1.0, ratio, d.clone())
                .unwrap()
                .with_first_id(first)
                .unwrap()
                .legacy(legacy);
            let px = 90;
            let img = board.image(squares.0 * px, squares.1 * px, 20, 1).unwrap();
            let views = views_of(&img, &d);
            let found: usize = views.iter().map(Vec::len).sum();
            let guess = guess_board(&views, &d)
                .unwrap_or_else(|e| panic!("{squares:?} {legacy} {first}: {e} ({found} markers)"));
            let GuessedBoard::Charuco {
                squares: s,
                legacy: l,
                first_id: f,
                marker_ratio: r,
            } = guess.best.board
            else {
                panic!("{squares:?}: not ChArUco: {}", guess.best.board);
            };
            // Every marker is in the views, so the smallest board is the board; with an odd
            // row count both layouts are the same board and the guess says "current".
            let same_layout = legacy && squares.1 % 2 == 0;
            assert_eq!(
                (s, l, f),
                (squares, same_layout, first),
                "{}",
                guess.best.board
            );
            assert!(
                (r - ratio).abs() < 0.03,
                "{squares:?}: ratio {r} for {ratio}"
            );
            eprintln!(
                "{squares:?}: {:?} next {:?}",
                guess.best,
                guess.runners_up.first()
            );
            assert!(guess.best.score() > 0.8, "{squares:?}: {:?}", guess.best);
        }
    }

    #[test]
    fn a_rendered_grid_board_is_recovered() {
        let d = dict("DICT_6X6_250");
        let board = GridBoard::new((5, 4), 1.0, 0.25, d.clone())
            .unwrap()
            .with_first_id(3)
            .unwrap();
        // 5 markers and 4 gaps across: 6 units; 4 markers and 3 gaps down: 4.75 units.
        let img = board.image(620, 495, 10, 1).unwrap();
        let guess = guess_board(&views_of(&img, &d), &d).unwrap();
        let GuessedBoard::Grid {
            markers,
            first_id,
            separation_ratio,
        } = guess.best.board
        else {
            panic!("not a grid: {}", guess.best.board);
        };
        assert_eq!((markers, first_id), ((5, 4), 3), "{}", guess.best.board);
        assert!((separation_ratio - 0.25).abs() < 0.04, "{separation_ratio}");
        // The description builds the board it names.
        let spec = guess.best.board.spec("DICT_6X6_250", 0.05);
        let crate::aruco::Board::Grid(b) = spec.build().unwrap() else {
            panic!("not a grid");
        };
        assert_eq!((b.markers(), b.ids()[0]), ((5, 4), 3));
    }

    fn rendered_18x9() -> (Dictionary, Vec<Vec<Marker>>) {
        let d = dict("DICT_4X4_250");
        let board = CharucoBoard::new((18, 9), 1.0, 0.8, d.clone()).unwrap();
        let img = board.image(18 * 50, 9 * 50, 10, 1).unwrap();
        let views = views_of(&img, &d);
        (d, views)
    }

    #[test]
    fn too_little_evidence_is_refused_with_the_reason() {
        let (d, views) = rendered_18x9();
        assert!(views[0].len() >= 70, "{} markers", views[0].len());
        // A handful of markers.
        let few = vec![views[0].iter().take(5).cloned().collect::<Vec<_>>()];
        assert_eq!(
            guess_board(&few, &d),
            Err(GuessError::TooFewMarkers {
                found: 5,
                need: MIN_GUESS_MARKERS
            })
        );
        // The first row only (ids 0-8): any column count from 18 on fits.
        let row: Vec<Vec<Marker>> = views
            .iter()
            .map(|v| v.iter().filter(|m| m.id < 9).cloned().collect())
            .collect();
        assert_eq!(
            guess_board(&row, &d),
            Err(GuessError::OneRow { markers_in_row: 9 })
        );
        // The left part of the first two rows (ids 0-5 and 9-14): 18 and 19 columns both put
        // them where they are (row 1 starts at id 9 in both); only the right edge or a third
        // row tells them apart.
        let strip: Vec<Vec<Marker>> = views
            .iter()
            .map(|v| {
                v.iter()
                    .filter(|m| m.id < 6 || (9..15).contains(&m.id))
                    .cloned()
                    .collect()
            })
            .collect();
        let e = guess_board(&strip, &d).unwrap_err();
        let GuessError::Ambiguous { best, other, .. } = &e else {
            panic!("{e}");
        };
        let both = format!("{best} / {other}");
        assert!(both.contains("18x2") && both.contains("19x2"), "{e}");
        // Markers of another dictionary.
        let small = dict("DICT_4X4_50");
        assert!(matches!(
            guess_board(&views, &small),
            Err(GuessError::IdOutOfRange { id, len: 50, .. }) if id >= 50
        ));
        // Scattered markers that are no board: every id moved to a random place.
        let mut scrambled = views[0].clone();
        let n = scrambled.len();
        for k in 0..n {
            let j = (k * 37 + 11) % n;
            let id = scrambled[k].id;
            scrambled[k].id = scrambled[j].id;
            scrambled[j].id = id;
        }
        assert!(matches!(
            guess_board(&[scrambled], &d),
            Err(GuessError::NoLayout { .. })
        ));
    }

    #[test]
    fn the_guess_of_the_18x9_board_is_the_board() {
        let (d, views) = rendered_18x9();
        let guess = guess_board(&views, &d).unwrap();
        let GuessedBoard::Charuco {
            squares,
            legacy,
            first_id,
            marker_ratio,
        } = guess.best.board
        else {
            panic!("{}", guess.best.board);
        };
        assert_eq!((squares, legacy, first_id), ((18, 9), false, 0));
        assert!((marker_ratio - 0.8).abs() < 0.03, "{marker_ratio}");
        assert!(guess.caveat().contains("rows (9)"), "{}", guess.caveat());
        // Only the lower rows seen: the smallest board that holds them starts at the first
        // row seen. From id 18 (row 2, odd columns) that is the current layout, 7 rows; from
        // id 27 (row 3, even columns) it is the legacy layout of 6 rows, whose top row holds
        // the even columns.
        for (from, squares, legacy) in [(18, (18, 7), false), (27, (18, 6), true)] {
            let lower: Vec<Vec<Marker>> = views
                .iter()
                .map(|v| v.iter().filter(|m| m.id >= from).cloned().collect())
                .collect();
            let guess = guess_board(&lower, &d).unwrap();
            let want = (squares, legacy, from);
            let GuessedBoard::Charuco {
                squares,
                legacy,
                first_id,
                ..
            } = guess.best.board
            else {
                panic!("{}", guess.best.board);
            };
            assert_eq!((squares, legacy, first_id), want, "{}", guess.best.board);
        }
    }
}
