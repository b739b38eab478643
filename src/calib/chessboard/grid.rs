//! Lattice growing: from a seed candidate and two neighbours, predict each next lattice
//! position from the ones already found (extrapolation along a row or column, or the
//! parallelogram of three neighbours), accept the nearest unused candidate at least a third as
//! strong as its predictors (or the strongest saddle response there), and repeat until
//! nothing more can be added; then [`clean`] the lattice.
//!
//! Extrapolation along a row or column is local and follows its bending: with three corners
//! behind, the next step is the last one turned and scaled as the step before it was turned
//! and scaled into it ([`turned_step`]); with two, the last step repeated. A fisheye image
//! bends a board's rows into arcs and shrinks its squares towards the rim (steps shrinking by
//! a third from one square to the next on the boofcv set's domes), where repeating the last
//! step lands a quarter of a spacing or more off and then on the corner after the next.

use super::response::{is_point_symmetric, is_x_corner, peak_near, Candidate, FloatImage};
use std::collections::HashMap as StdHashMap;
use std::hash::{BuildHasherDefault, Hasher};

/// Multiplicative hash of lattice positions (SipHash, the default, dominated the growth time;
/// positions come from the lattice, not from an adversary).
#[derive(Default, Clone, Copy)]
pub struct PosHasher(u64);

impl Hasher for PosHasher {
    fn finish(&self) -> u64 {
        self.0
    }

    fn write(&mut self, bytes: &[u8]) {
        for &b in bytes {
            self.write_u64(u64::from(b));
        }
    }

    fn write_i32(&mut self, v: i32) {
        self.write_u64(u64::from(v as u32));
    }

    fn write_u64(&mut self, v: u64) {
        self.0 = (self.0.rotate_left(26) ^ v).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
}

/// Hash map keyed by lattice position, hashed with [`PosHasher`].
pub type HashMap<K, V> = StdHashMap<K, V, BuildHasherDefault<PosHasher>>;

/// Bucketed candidate positions for radius queries.
pub struct SpatialIndex {
    cell: f32,
    cols: usize,
    rows: usize,
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl SpatialIndex {
    /// Buckets `cands` into square cells of `cell` working pixels.
    pub fn new(cands: &[Candidate], width: usize, height: usize, cell: f32) -> Self {
        let cols = (width as f32 / cell).ceil().max(1.0) as usize;
        let rows = (height as f32 / cell).ceil().max(1.0) as usize;
        let key = |c: &Candidate| {
            let cx = ((c.x / cell) as usize).min(cols - 1);
            let cy = ((c.y / cell) as usize).min(rows - 1);
            cy * cols + cx
        };
        let mut counts = vec![0u32; cols * rows + 1];
        for c in cands {
            counts[key(c) + 1] += 1;
        }
        for i in 1..counts.len() {
            counts[i] += counts[i - 1];
        }
        let mut fill = counts.clone();
        let mut items = vec![0u32; cands.len()];
        for (i, c) in cands.iter().enumerate() {
            let k = key(c);
            items[fill[k] as usize] = i as u32;
            fill[k] += 1;
        }
        Self {
            cell,
            cols,
            rows,
            starts: counts,
            items,
        }
    }

    /// Calls `f(index)` for every candidate in the cells touching the disc `(x, y, r)`.
    pub fn for_each_near(&self, x: f32, y: f32, r: f32, mut f: impl FnMut(usize)) {
        let c0 = ((x - r) / self.cell).floor().max(0.0) as usize;
        let r0 = ((y - r) / self.cell).floor().max(0.0) as usize;
        let c1 = ((x + r) / self.cell).floor();
        let r1 = ((y + r) / self.cell).floor();
        if c1 < 0.0 || r1 < 0.0 || !c1.is_finite() || !r1.is_finite() {
            return;
        }
        let c1 = (c1 as usize).min(self.cols - 1);
        let r1 = (r1 as usize).min(self.rows - 1);
        for cy in r0..=r1 {
            for cx in c0..=c1 {
                let k = cy * self.cols + cx;
                for &i in &self.items[self.starts[k] as usize..self.starts[k + 1] as usize] {
                    f(i as usize);
                }
            }
        }
    }
}

/// Knobs of the X-corner test used while growing.
#[derive(Debug, Clone, Copy)]
pub struct RingTest {
    /// Ring radius as a fraction of the local corner spacing.
    pub radius_fraction: f32,
    /// Smallest ring radius, working pixels.
    pub min_radius: f32,
    /// Grey levels between the ring's extremes, at least.
    pub min_contrast: f32,
    /// Largest mean |I(θ) − I(θ+π)| as a fraction of the contrast.
    pub max_asymmetry: f32,
}

impl RingTest {
    fn passes(&self, img: &FloatImage, c: &Candidate, spacing: f32) -> bool {
        let r = (self.radius_fraction * spacing).max(self.min_radius);
        is_x_corner(img, c.x, c.y, r, self.min_contrast, self.max_asymmetry)
    }
}

/// A grown lattice: candidate index per lattice position `(i, j)`.
pub struct Lattice {
    /// Lattice position → candidate index.
    pub cells: HashMap<(i32, i32), usize>,
}

impl Lattice {
    /// `(i_min, i_max, j_min, j_max)` of the filled positions.
    pub fn bounds(&self) -> (i32, i32, i32, i32) {
        let mut b = (i32::MAX, i32::MIN, i32::MAX, i32::MIN);
        for &(i, j) in self.cells.keys() {
            b.0 = b.0.min(i);
            b.1 = b.1.max(i);
            b.2 = b.2.min(j);
            b.3 = b.3.max(j);
        }
        b
    }
}

/// Grows the lattice through the candidates.
pub struct Grower<'a> {
    /// The working image (for the ring test).
    pub img: &'a FloatImage,
    /// All candidates, strongest first.
    pub cands: &'a [Candidate],
    /// Their index.
    pub index: &'a SpatialIndex,
    /// The ring test.
    pub ring: RingTest,
    /// The saddle response map (working pixels), searched where no candidate is found.
    pub saddle: &'a [f32],
    /// Smallest strength of a corner taken from the response map.
    pub fill_strength: f32,
    /// Corners taken from the response map; index `cands.len() + k`.
    pub extra: Vec<Candidate>,
    /// Stop when the lattice spans more than this many positions along either axis.
    pub max_extent: i32,
    /// Search radius as a fraction of the local spacing.
    pub search_fraction: f32,
    stamp: Vec<u32>,
    round: u32,
}

/// A corner taken from the response map (no candidate near the prediction) must be at least
/// this fraction as strong as the corners it was predicted from: an L-corner on the board's
/// outline is about half as strong as an X-corner of the same contrast.
const FILL_RELATIVE: f32 = 0.6;

/// Lattice points weaker than this fraction of the lattice's median strength are dropped
/// (outline L-corners, about 0.5).
const WEAK_RELATIVE: f32 = 0.25;

/// Ring radius of the point-symmetry test of lattice points, fraction of the local spacing.
pub(super) const SYMMETRY_RADIUS: f32 = 0.2;

/// Where the squares around a lattice point are sampled, fraction of a lattice step along
/// both directions (short of the square centres: the outer squares of a board seen at an
/// angle can be narrow).
const SQUARE_OFFSET: f32 = 0.35;

/// A candidate joins the lattice only if at least this fraction as strong as the weakest
/// corner it was predicted from (stops growth into faint texture beyond the board).
const ACCEPT_RELATIVE: f32 = 0.35;

const AXES: [(i32, i32); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];

/// The offsets from a position `q` of every cell its prediction reads (two steps back along
/// each axis, and the diagonal neighbours of the parallelograms).
const STENCIL: [(i32, i32); 12] = [
    (1, 0),
    (-1, 0),
    (0, 1),
    (0, -1),
    (2, 0),
    (-2, 0),
    (0, 2),
    (0, -2),
    (1, 1),
    (1, -1),
    (-1, 1),
    (-1, -1),
];

impl<'a> Grower<'a> {
    /// A grower over `cands`.
    pub fn new(
        img: &'a FloatImage,
        cands: &'a [Candidate],
        index: &'a SpatialIndex,
        ring: RingTest,
        saddle: &'a [f32],
        fill_strength: f32,
        max_extent: i32,
    ) -> Self {
        Self {
            img,
            cands,
            index,
            ring,
            saddle,
            fill_strength,
            extra: Vec::new(),
            max_extent,
            search_fraction: 0.25,
            stamp: vec![0; cands.len()],
            round: 0,
        }
    }

    /// Candidate `i`, from the list or from the response map.
    pub fn point(&self, i: usize) -> Candidate {
        if i < self.cands.len() {
            self.cands[i]
        } else {
            self.extra[i - self.cands.len()]
        }
    }

    fn pos(&self, i: usize) -> (f32, f32) {
        let c = self.point(i);
        (c.x, c.y)
    }

    /// Up to `k` nearest candidates to candidate `seed` within `radius`, nearest first.
    pub fn neighbours(&self, seed: usize, radius: f32, k: usize) -> Vec<(usize, f32)> {
        let (x, y) = self.pos(seed);
        let mut near = Vec::new();
        self.index.for_each_near(x, y, radius, |i| {
            if i == seed {
                return;
            }
            let (dx, dy) = (self.cands[i].x - x, self.cands[i].y - y);
            let d = (dx * dx + dy * dy).sqrt();
            if d <= radius && d > 1.5 {
                near.push((i, d));
            }
        });
        near.sort_by(|a, b| a.1.total_cmp(&b.1));
        near.truncate(k);
        near
    }

    /// Starts a lattice at `seed` with `a` at (1, 0) and `b` at (0, 1), after the ring test
    /// of all three, and grows it. `None` when the start fails the test.
    pub fn grow(&mut self, seed: usize, a: usize, b: usize) -> Option<Lattice> {
        let (sx, sy) = self.pos(seed);
        let da = dist(self.pos(a), (sx, sy));
        let db = dist(self.pos(b), (sx, sy));
        let spacing = da.min(db);
        if self.ring.radius_fraction > 0.0 {
            for &c in &[seed, a, b] {
                if !self.ring.passes(self.img, &self.cands[c], spacing) {
                    return None;
                }
            }
        }
        self.round = self.round.wrapping_add(1);
        if self.round == 0 {
            self.stamp.iter_mut().for_each(|s| *s = 0);
            self.round = 1;
        }
        let round = self.round;
        let mut cells: HashMap<(i32, i32), usize> = HashMap::default();
        let mut order = vec![(0, 0), (1, 0), (0, 1)];
        for (&p, &c) in order.iter().zip(&[seed, a, b]) {
            cells.insert(p, c);
            self.stamp[c] = round;
        }
        let mut bounds = (0, 1, 0, 1);
        let mut failed: HashMap<(i32, i32), u8> = HashMap::default();
        loop {
            let mut added = false;
            let mut k = 0;
            while k < order.len() {
                let (i, j) = order[k];
                k += 1;
                for (di, dj) in AXES {
                    let q = (i + di, j + dj);
                    if cells.contains_key(&q) {
                        continue;
                    }
                    let nb = (
                        bounds.0.min(q.0),
                        bounds.1.max(q.0),
                        bounds.2.min(q.1),
                        bounds.3.max(q.1),
                    );
                    if nb.1 - nb.0 + 1 > self.max_extent || nb.3 - nb.2 + 1 > self.max_extent {
                        continue;
                    }
                    // A failed prediction fails again until a cell it reads is filled
                    // (candidates are only ever taken, bounds only grow).
                    let filled = STENCIL
                        .iter()
                        .filter(|d| cells.contains_key(&(q.0 + d.0, q.1 + d.1)))
                        .count() as u8;
                    if failed.get(&q) == Some(&filled) {
                        continue;
                    }
                    let Some(c) = self.predict_and_match(&cells, q, round) else {
                        failed.insert(q, filled);
                        continue;
                    };
                    cells.insert(q, c);
                    if c < self.stamp.len() {
                        self.stamp[c] = round;
                    }
                    order.push(q);
                    added = true;
                    bounds = nb;
                }
            }
            if !added {
                break;
            }
        }
        Some(Lattice { cells })
    }

    /// Predicts lattice position `q` from its filled neighbours and returns the nearest
    /// unused candidate near the prediction that passes the ring test, else the strongest
    /// response there (see [`Self::take_peak`]).
    ///
    /// Two predictions, the mean of every extrapolation and parallelogram: `bent`, with
    /// [`turned_step`] along the rows and columns that have three corners behind `q`, and
    /// `straight`, with the last step repeated. Where they differ, the bent one is searched
    /// first and the straight one next (candidates near either, then the response map near
    /// either): on a fisheye dome the steps shrink towards the rim, where the straight
    /// prediction overshoots, but grow up to the dome's top, where the bent one does.
    fn predict_and_match(
        &mut self,
        cells: &HashMap<(i32, i32), usize>,
        q: (i32, i32),
        round: u32,
    ) -> Option<usize> {
        let get = |p: (i32, i32)| cells.get(&p).map(|&c| self.pos(c));
        // Sums of the bent and the straight predictions (x, y), and their count.
        let (mut bent, mut straight, mut n) = ((0.0f32, 0.0f32), (0.0f32, 0.0f32), 0usize);
        let mut spacing = f32::MAX;
        let strength = |p: (i32, i32)| cells.get(&p).map_or(f32::MAX, |&c| self.point(c).strength);
        let mut weakest = f32::MAX;
        for (di, dj) in AXES {
            if let (Some(a), Some(b)) =
                (get((q.0 - di, q.1 - dj)), get((q.0 - 2 * di, q.1 - 2 * dj)))
            {
                let last = (a.0 - b.0, a.1 - b.1);
                let turned = match get((q.0 - 3 * di, q.1 - 3 * dj)) {
                    Some(c) => turned_step(last, (b.0 - c.0, b.1 - c.1)),
                    None => last,
                };
                bent.0 += a.0 + turned.0;
                bent.1 += a.1 + turned.1;
                straight.0 += a.0 + last.0;
                straight.1 += a.1 + last.1;
                n += 1;
                weakest = weakest.min(strength((q.0 - di, q.1 - dj)));
                spacing = spacing.min(dist(a, b));
            }
        }
        for (di, dj) in [(1, 1), (1, -1), (-1, 1), (-1, -1)] {
            if let (Some(a), Some(b), Some(c)) = (
                get((q.0 - di, q.1)),
                get((q.0, q.1 - dj)),
                get((q.0 - di, q.1 - dj)),
            ) {
                for sum in [&mut bent, &mut straight] {
                    sum.0 += a.0 + b.0 - c.0;
                    sum.1 += a.1 + b.1 - c.1;
                }
                n += 1;
                weakest = weakest
                    .min(strength((q.0 - di, q.1)))
                    .min(strength((q.0, q.1 - dj)));
                spacing = spacing.min(dist(a, c)).min(dist(b, c));
            }
        }
        if n == 0 || spacing.is_nan() || spacing <= 1.0 {
            return None;
        }
        let k = 1.0 / n as f32;
        let bent = (bent.0 * k, bent.1 * k);
        let straight = (straight.0 * k, straight.1 * k);
        let r = self.search_fraction * spacing;
        // The straight prediction too, where it is not the bent one's search disc.
        let both = dist(bent, straight) > 0.5 * r;
        let predictions: &[(f32, f32)] = if both { &[bent, straight] } else { &[bent] };
        for &p in predictions {
            if let Some(found) =
                self.candidate_near(p, r, ACCEPT_RELATIVE * weakest, spacing, round)
            {
                return Some(found);
            }
        }
        let min_fill = self.fill_strength.max(FILL_RELATIVE * weakest);
        predictions
            .iter()
            .find_map(|&p| self.take_peak(p, r, min_fill, spacing, round))
    }

    /// The nearest unused candidate within `r` of `p` at least `min_strength` strong that
    /// passes the ring test (at `spacing`).
    fn candidate_near(
        &self,
        (px, py): (f32, f32),
        r: f32,
        min_strength: f32,
        spacing: f32,
        round: u32,
    ) -> Option<usize> {
        let mut near: Vec<(usize, f32)> = Vec::new();
        self.index.for_each_near(px, py, r, |i| {
            if self.stamp[i] == round {
                return;
            }
            let d = dist(self.pos(i), (px, py));
            if d <= r {
                near.push((i, d));
            }
        });
        near.sort_by(|a, b| a.1.total_cmp(&b.1));
        near.into_iter().map(|(i, _)| i).find(|&i| {
            self.cands[i].strength >= min_strength
                && (self.ring.radius_fraction <= 0.0
                    || self.ring.passes(self.img, &self.cands[i], spacing))
        })
    }

    /// No candidate near `p`: the strongest response within `r` of it, at least `min_strength`
    /// strong and not within half a `spacing` of a corner already in the lattice, as a new
    /// point (index `cands.len() + k`).
    fn take_peak(
        &mut self,
        (px, py): (f32, f32),
        r: f32,
        min_strength: f32,
        spacing: f32,
        round: u32,
    ) -> Option<usize> {
        let c = peak_near(
            self.saddle,
            self.img.width,
            self.img.height,
            px,
            py,
            r,
            min_strength,
        )?;
        let mut taken = false;
        self.index.for_each_near(c.x, c.y, 0.5 * spacing, |i| {
            if self.stamp[i] == round && dist(self.pos(i), (c.x, c.y)) < 0.5 * spacing {
                taken = true;
            }
        });
        if taken {
            return None;
        }
        self.extra.push(c);
        Some(self.cands.len() + self.extra.len() - 1)
    }
}

/// Largest change of length between two steps along a row or column that [`turned_step`]
/// carries on (a factor): beyond it a step is more likely a wrong corner than the lattice.
const MAX_STEP_RATIO: f32 = 3.0;

/// The step along a row or column after `last`, which followed `before`: `last` turned and
/// scaled as `before` was into it (the complex ratio `last² / before`: the angle between the
/// steps carried on, their length ratio repeated). `last` itself when the two lengths differ
/// by more than [`MAX_STEP_RATIO`] (or `before` is empty).
pub(super) fn turned_step(last: (f32, f32), before: (f32, f32)) -> (f32, f32) {
    let nb = before.0 * before.0 + before.1 * before.1;
    let nl = last.0 * last.0 + last.1 * last.1;
    let limit = MAX_STEP_RATIO * MAX_STEP_RATIO;
    // Also false for NaN.
    if !(nb > 0.0 && nl <= limit * nb && nb <= limit * nl) {
        return last;
    }
    // r = last / before, as complex numbers.
    let rx = (last.0 * before.0 + last.1 * before.1) / nb;
    let ry = (last.1 * before.0 - last.0 * before.1) / nb;
    (last.0 * rx - last.1 * ry, last.0 * ry + last.1 * rx)
}

fn dist(a: (f32, f32), b: (f32, f32)) -> f32 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// Mean grey of five samples around `(x, y)`: the centre and ±`spread` along both vectors.
fn patch(img: &FloatImage, x: f32, y: f32, e: (f32, f32), f: (f32, f32), spread: f32) -> f32 {
    let mut s = img.sample(x, y);
    for (a, b) in [(1.0, 0.0), (-1.0, 0.0), (0.0, 1.0), (0.0, -1.0)] {
        s += img.sample(
            x + spread * (a * e.0 + b * f.0),
            y + spread * (a * e.1 + b * f.1),
        );
    }
    s * 0.2
}

/// The chessboard test at a lattice point: the four squares around it, half a lattice step
/// away along both directions, alternate dark / bright (diagonal squares alike, adjacent ones
/// differing by at least `min_contrast`). Corners on the board's outline fail it (the
/// squares beyond them are the white margin).
pub(super) fn squares_alternate(
    img: &FloatImage,
    p: (f32, f32),
    e: (f32, f32),
    f: (f32, f32),
    min_contrast: f32,
) -> bool {
    squares_alternate_scaled(img, p, e, f, 1.0, min_contrast)
}

/// Pixels a sample of the lattice tests keeps from the image edge (bilinear support).
const EDGE_KEEP: f32 = 1.0;

/// Fewest pixels the squares' samples of [`squares_alternate_near_edge`] may lie from the
/// corner (diagonally): closer, the blur of the working image mixes the squares.
const MIN_SQUARE_REACH_PX: f32 = 3.0;

/// Free pixels around `p` in `img`: its distance to the nearest edge, less [`EDGE_KEEP`].
fn room(img: &FloatImage, p: (f32, f32)) -> f32 {
    let (w, h) = (img.width as f32, img.height as f32);
    p.0.min(p.1).min(w - 1.0 - p.0).min(h - 1.0 - p.1) - EDGE_KEEP
}

/// [`squares_alternate`] (so every corner it passes still passes), or, for a corner near the
/// image edge (a board whose squares the edge cuts), the same test with the squares sampled
/// nearer the corner, scaled down so that every sample stays in the image (down to
/// [`MIN_SQUARE_REACH_PX`]) instead of reading the clamped edge row.
fn squares_alternate_near_edge(
    img: &FloatImage,
    p: (f32, f32),
    e: (f32, f32),
    f: (f32, f32),
    min_contrast: f32,
) -> bool {
    if squares_alternate(img, p, e, f, min_contrast) {
        return true;
    }
    // Farthest sample from p along x or y: a square's centre plus its patch spread.
    let reach =
        |a: f32, b: f32| SQUARE_OFFSET * (a.abs() + b.abs()) + PATCH_SPREAD * a.abs().max(b.abs());
    let needed = reach(e.0, f.0).max(reach(e.1, f.1));
    let free = room(img, p);
    if needed <= free {
        return false;
    }
    let scale = free / needed;
    let diagonal =
        SQUARE_OFFSET * scale * ((e.0 + f.0).hypot(e.1 + f.1)).min((e.0 - f.0).hypot(e.1 - f.1));
    diagonal >= MIN_SQUARE_REACH_PX && squares_alternate_scaled(img, p, e, f, scale, min_contrast)
}

/// Patch spread of the square samples, a fraction of the lattice step.
const PATCH_SPREAD: f32 = 0.08;

/// [`squares_alternate`] with the sample offsets and spreads scaled by `scale` (≤ 1).
fn squares_alternate_scaled(
    img: &FloatImage,
    p: (f32, f32),
    e: (f32, f32),
    f: (f32, f32),
    scale: f32,
    min_contrast: f32,
) -> bool {
    let (e, f) = ((scale * e.0, scale * e.1), (scale * f.0, scale * f.1));
    let at = |si: f32, sj: f32| {
        patch(
            img,
            p.0 + SQUARE_OFFSET * (si * e.0 + sj * f.0),
            p.1 + SQUARE_OFFSET * (si * e.1 + sj * f.1),
            e,
            f,
            PATCH_SPREAD,
        )
    };
    let (a, b, c, d) = (at(1.0, 1.0), at(-1.0, 1.0), at(-1.0, -1.0), at(1.0, -1.0));
    let (lo_pair, hi_pair) = if a + c < b + d {
        ((a, c), (b, d))
    } else {
        ((b, d), (a, c))
    };
    let gap = hi_pair.0.min(hi_pair.1) - lo_pair.0.max(lo_pair.1);
    gap >= min_contrast
}

/// Scale of the squares' sample offsets and of the symmetry radius in [`clean`]'s second try
/// at a corner on the lattice's outline. On the real GoPro HERO4 set (1280x960, 8x6 boards
/// filling the frame) the outer squares are up to half the inner steps: 2 of 30 boards lost
/// outline corners with the inner steps alone; 0.5 to 0.7 find both, and change no other
/// decision on the shared photos and the renders.
const OUTLINE_SCALE: f32 = 0.6;

/// Drops lattice points that fail [`squares_alternate`] (with lattice vectors from their
/// neighbours), then keeps the 4-connected part holding the most points.
pub fn clean(lattice: &mut Lattice, grower: &Grower<'_>, min_contrast: f32) {
    let img = grower.img;
    let pos =
        |cells: &HashMap<(i32, i32), usize>, q: (i32, i32)| cells.get(&q).map(|&c| grower.pos(c));
    let step = |cells: &HashMap<(i32, i32), usize>, q: (i32, i32), d: (i32, i32)| {
        let p = pos(cells, q)?;
        let fwd = pos(cells, (q.0 + d.0, q.1 + d.1));
        let back = pos(cells, (q.0 - d.0, q.1 - d.1));
        match (fwd, back) {
            (Some(a), Some(b)) => Some((0.5 * (a.0 - b.0), 0.5 * (a.1 - b.1))),
            (Some(a), None) => Some((a.0 - p.0, a.1 - p.1)),
            (None, Some(b)) => Some((p.0 - b.0, p.1 - b.1)),
            (None, None) => None,
        }
    };
    let bad: Vec<(i32, i32)> = lattice
        .cells
        .keys()
        .copied()
        .filter(|&q| {
            let (Some(p), Some(e), Some(f)) = (
                pos(&lattice.cells, q),
                step(&lattice.cells, q, (1, 0)),
                step(&lattice.cells, q, (0, 1)),
            ) else {
                return true;
            };
            let spacing = (e.0 * e.0 + e.1 * e.1)
                .sqrt()
                .min((f.0 * f.0 + f.1 * f.1).sqrt());
            // Near the image edge (a board cut by it) both tests look closer to the corner,
            // within the image.
            let r = (SYMMETRY_RADIUS * spacing).max(grower.ring.min_radius);
            let r_inside = r.min(room(img, p)).max(grower.ring.min_radius);
            let asym = grower.ring.max_asymmetry;
            // On the lattice's outline (a neighbour missing along a row or column) both tests
            // also look closer to the corner: there a wide lens shrinks and bends the outer
            // squares, so samples placed by the inner steps miss them.
            let inner = |d: (i32, i32)| {
                lattice.cells.contains_key(&(q.0 + d.0, q.1 + d.1))
                    && lattice.cells.contains_key(&(q.0 - d.0, q.1 - d.1))
            };
            let outline = !(inner((1, 0)) && inner((0, 1)));
            let r_outline = (OUTLINE_SCALE * r).max(grower.ring.min_radius);
            let squares = squares_alternate_near_edge(img, p, e, f, min_contrast)
                || (outline && squares_alternate_scaled(img, p, e, f, OUTLINE_SCALE, min_contrast));
            !squares
                || !(is_point_symmetric(img, p.0, p.1, r, min_contrast, asym)
                    || (r_inside < r
                        && is_point_symmetric(img, p.0, p.1, r_inside, min_contrast, asym))
                    || (outline
                        && is_point_symmetric(img, p.0, p.1, r_outline, min_contrast, asym)))
        })
        .collect();
    for q in bad {
        lattice.cells.remove(&q);
    }
    // L-corners on the outline respond about half as strongly as the X-corners.
    let mut st: Vec<f32> = lattice
        .cells
        .values()
        .map(|&c| grower.point(c).strength)
        .collect();
    if !st.is_empty() {
        st.sort_by(f32::total_cmp);
        let floor = WEAK_RELATIVE * st[st.len() / 2];
        lattice
            .cells
            .retain(|_, c| grower.point(*c).strength >= floor);
    }
    // Largest 4-connected component.
    let mut seen: HashMap<(i32, i32), u32> = HashMap::default();
    let mut best = (0usize, 0u32);
    let keys: Vec<(i32, i32)> = lattice.cells.keys().copied().collect();
    let mut label = 0u32;
    for &k in &keys {
        if seen.contains_key(&k) {
            continue;
        }
        label += 1;
        let mut stack = vec![k];
        seen.insert(k, label);
        let mut size = 0;
        while let Some(q) = stack.pop() {
            size += 1;
            for (di, dj) in AXES {
                let n = (q.0 + di, q.1 + dj);
                if lattice.cells.contains_key(&n) && !seen.contains_key(&n) {
                    seen.insert(n, label);
                    stack.push(n);
                }
            }
        }
        if size > best.0 {
            best = (size, label);
        }
    }
    lattice.cells.retain(|q, _| seen.get(q) == Some(&best.1));
    trim_sparse_sides(lattice);
}

/// Removes outermost rows or columns that are at most half filled (stray outline corners
/// beyond a complete board), one at a time, sparsest first.
fn trim_sparse_sides(lattice: &mut Lattice) {
    while !lattice.cells.is_empty() {
        let (i0, i1, j0, j1) = lattice.bounds();
        let (ni, nj) = (i1 - i0 + 1, j1 - j0 + 1);
        let count = |f: &dyn Fn(&(i32, i32)) -> bool| lattice.cells.keys().filter(|k| f(k)).count();
        let sides = [
            (count(&|k| k.0 == i0), nj, 0),
            (count(&|k| k.0 == i1), nj, 1),
            (count(&|k| k.1 == j0), ni, 2),
            (count(&|k| k.1 == j1), ni, 3),
        ];
        let Some(&(_, _, side)) = sides
            .iter()
            .filter(|s| 2 * s.0 <= s.1 as usize && s.1 > 1)
            .min_by_key(|s| s.0)
        else {
            return;
        };
        lattice.cells.retain(|k, _| match side {
            0 => k.0 != i0,
            1 => k.0 != i1,
            2 => k.1 != j0,
            _ => k.1 != j1,
        });
    }
}
