//! Border following on a binary image, giving exactly OpenCV's
//! `findContours(img, RETR_LIST, CHAIN_APPROX_NONE)`: the same contours, in the same order, each
//! starting at the same pixel and running in the same direction.
//!
//! This is Suzuki and Abe's border following (1985) as OpenCV implements it:
//! - the image is padded with one zero pixel on every side, so blobs touching the edge close;
//! - a raster scan starts an **outer** border at a not-yet-visited foreground pixel whose left
//!   neighbour is background, and a **hole** border at a foreground pixel (not marked as the
//!   right edge of a border already followed) whose right neighbour is background;
//! - the first step searches clockwise from the background neighbour (west for outer borders,
//!   east for holes); every later step searches counter-clockwise starting just after the
//!   previous pixel (OpenCV's chain code 0 = east, 1 = north-east, …, counting
//!   counter-clockwise on screen);
//! - a border pixel whose east neighbour was examined and found to be background is marked as a
//!   right edge (it starts no hole border later); other visited pixels are marked visited;
//! - every step is written (CHAIN_APPROX_NONE), so a pixel crossed twice appears twice;
//! - RETR_LIST returns the contours in the **reverse** order of discovery.
//!
//! The contour length OpenCV's detector filters on is the number of points written here.

use super::Pixel;
use image::GrayImage;

/// Background.
const BG: u8 = 0;
/// Foreground, not yet on a followed border. Every foreground label is odd (bit 0 alone tells
/// foreground from background) and marking only sets bits: FG | 2 = VISITED, any | 6 =
/// RIGHT_EDGE.
const FG: u8 = 1;
/// On a followed border.
const VISITED: u8 = 3;
/// On a followed border, and its east neighbour is background ("right edge"; OpenCV's
/// negative mark).
const RIGHT_EDGE: u8 = 7;

/// Chain-code steps (OpenCV's order: east, then counter-clockwise on screen).
const STEPS: [(i32, i32); 8] = [
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Reusable buffers for contour extraction (the padded label image, its neighbour masks, the
/// step table and one contour).
#[derive(Debug, Default, Clone)]
pub struct ContourScratch {
    labels: Vec<u8>,
    /// Per padded pixel, which of its 8 neighbours are foreground (bit d for chain direction d);
    /// filled in one pass only when a trace finds the image dense ([`MaskMode`]).
    masks: Vec<u8>,
    /// How traces get the neighbour masks (tests force each way).
    mask_mode: MaskMode,
    /// [`step_table`] for `table_stride`.
    table: Option<Box<[u64; TABLE_LEN]>>,
    table_stride: usize,
    /// Image size the labels are laid out for (their zero padding stays valid between calls:
    /// border following never marks a background pixel).
    dims: (usize, usize),
    /// One border's chain codes (one per point).
    dirs: Vec<u8>,
    /// One border's points, for [`for_each_contour`].
    points: Vec<Pixel>,
}

impl ContourScratch {
    /// Empty scratch; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Lays the padded labels out for a `w`×`h` image and returns its rows 1..=h (each
    /// `w + 2` bytes, pixel x at byte x + 1), for the caller to fill with 0/1 (the first and
    /// last byte of each row are padding: [`trace_labels`] zeroes them again). The padding
    /// rows are zero.
    pub(crate) fn label_rows(&mut self, w: usize, h: usize) -> &mut [u8] {
        let stride = w + 2;
        let len = stride * (h + 2);
        if self.dims != (w, h) || self.labels.len() != len {
            self.labels.clear();
            self.labels.resize(len, BG);
            self.masks.clear();
            self.masks.resize(len, 0);
            self.dims = (w, h);
        }
        &mut self.labels[stride..stride * (h + 1)]
    }
}

/// Every contour of a binary image (non-zero = foreground), exactly as OpenCV's
/// `findContours(RETR_LIST, CHAIN_APPROX_NONE)` returns them (points in pixels).
pub fn find_contours(binary: &GrayImage) -> Vec<Vec<Pixel>> {
    let mut scratch = ContourScratch::new();
    let mut all = Vec::new();
    for_each_contour(binary, &mut scratch, |c| all.push(c.to_vec()));
    all.reverse();
    all
}

/// Calls `f` on every contour in **discovery** order (the reverse of OpenCV's output order).
/// The slice is only valid during the call.
pub fn for_each_contour<F: FnMut(&[Pixel])>(
    binary: &GrayImage,
    scratch: &mut ContourScratch,
    mut f: F,
) {
    let (w, h) = (binary.width() as usize, binary.height() as usize);
    if w == 0 || h == 0 {
        return;
    }
    let stride = w + 2;
    let rows = scratch.label_rows(w, h);
    for (dst, row) in rows
        .chunks_exact_mut(stride)
        .zip(binary.as_raw().chunks_exact(w))
    {
        for (d, &v) in dst[1..=w].iter_mut().zip(row) {
            *d = u8::from(v != 0);
        }
    }
    let mut points = std::mem::take(&mut scratch.points);
    trace_labels(scratch, |border| {
        border.points_into(&mut points);
        f(&points);
    });
    scratch.points = points;
}

/// One followed border as its start pixel and chain codes, valid during the callback of
/// [`trace_labels`]: its points are only computed when asked for.
pub(crate) struct Border<'a> {
    origin: Pixel,
    /// Chain code of the step after each point (the last one returns to the start).
    dirs: &'a [u8],
}

impl Border<'_> {
    /// Number of points (OpenCV's contour size).
    pub(crate) fn len(&self) -> usize {
        self.dirs.len()
    }

    /// The points in traversal order, written into `out` (cleared first).
    pub(crate) fn points_into(&self, out: &mut Vec<Pixel>) {
        out.clear();
        let mut pt = pack(self.origin);
        out.extend(self.dirs.iter().map(|&d| {
            let p = unpack(pt);
            pt = pt.wrapping_add(PACKED_STEPS[usize::from(d & 7)]);
            p
        }));
    }
}

/// Follows every border of labels filled through [`ContourScratch::label_rows`], calling `f`
/// in discovery order.
///
/// The raster scan tests 16 or 32 positions at once for OpenCV's two start conditions (outer:
/// left neighbour background and the pixel unvisited foreground; hole: the pixel background
/// and its left neighbour foreground but not a right edge). When position x is examined,
/// OpenCV's `prev` equals the label at x − 1 (a border followed from x − 1 has already
/// re-marked it), so the conditions read the labels directly; after each border the scan
/// resumes just after its start, since the border may have re-marked labels further right.
pub(crate) fn trace_labels<F: FnMut(&Border<'_>)>(scratch: &mut ContourScratch, mut f: F) {
    let (w, h) = scratch.dims;
    if w == 0 || h == 0 {
        return;
    }
    let stride = w + 2;
    let len = stride * (h + 2);
    if scratch.labels.len() != len || scratch.masks.len() != len {
        return;
    }
    // Padding columns must be background (the follower relies on it to stay inside).
    for row in scratch.labels[stride..stride * (h + 1)].chunks_exact_mut(stride) {
        row[0] = BG;
        row[stride - 1] = BG;
    }
    if scratch.table_stride != stride || scratch.table.is_none() {
        scratch.table = Some(step_table(stride));
        scratch.table_stride = stride;
    }
    trace(scratch, &mut f);
}

crate::simd::twin! {
    /// [`trace_body`], compiled for AVX2 + FMA with the 32-position scan when the CPU has
    /// them, else with the 16-position one.
    fn trace[F: FnMut(&Border<'_>)](scratch: &mut ContourScratch, f: &mut F) where const AVX2 {
        trace_body::<AVX2, F>(scratch, f)
    }
}

/// Neighbour masks, then the scan and the borders. `AVX2` selects the 32-position scan (only
/// instantiated in the AVX2 copy of [`trace`]). The labels, masks and table are laid out for the
/// scratch's dims (checked by [`trace_labels`]).
#[inline(always)]
fn trace_body<const AVX2: bool, F: FnMut(&Border<'_>)>(scratch: &mut ContourScratch, f: &mut F) {
    let (w, h) = scratch.dims;
    let stride = w + 2;
    let ContourScratch {
        labels,
        masks,
        mask_mode,
        table,
        dirs,
        ..
    } = scratch;
    let Some(table) = table.as_deref() else {
        return;
    };
    let (labels, masks) = (&mut labels[..], &mut masks[..]);
    // Sparse frames (a flat floor: about 0.001 border steps per pixel) follow with masks
    // computed per step, which skips the one-pass masks; dense ones (textured photos:
    // 0.05-0.17 steps per pixel), where per-step masks are slower, get the pass first. The
    // density is guessed from the foreground changes along every 16th row; a wrong guess only
    // costs time: a sparse trace switches to the pass once its steps exceed 1/MASK_PASS_STEPS
    // of the pixels. The borders are the same either way.
    let budget = match mask_mode {
        MaskMode::PerStep => usize::MAX,
        _ => w * h / MASK_PASS_STEPS,
    };
    let mut steps = 0usize;
    let mut precomputed = match mask_mode {
        MaskMode::Guess => sampled_changes(labels, stride, h) * SPARSE_CHANGES > w * h.div_ceil(16),
        MaskMode::PerStep => false,
        MaskMode::OnePass => true,
    };
    if precomputed {
        neighbour_masks(labels, masks, w, h);
    }
    let mut at = (1, 1);
    while let Some((y, xx)) = next_start::<AVX2>(labels, stride, h, at) {
        let row = y * stride;
        // Outer when the pixel is unvisited foreground, else a hole ending at xx − 1.
        let (sx, hole) = if labels[row + xx] == FG {
            (xx, false)
        } else {
            (xx - 1, true)
        };
        if precomputed {
            follow::<true>(labels, masks, table, stride, row + sx, hole, dirs);
        } else {
            follow::<false>(labels, masks, table, stride, row + sx, hole, dirs);
            steps += dirs.len();
            if steps > budget {
                neighbour_masks(labels, masks, w, h);
                precomputed = true;
            }
        }
        f(&Border {
            origin: Pixel {
                x: sx as i32 - 1,
                y: y as i32 - 1,
            },
            dirs,
        });
        at = (y, xx + 1);
    }
}

/// The first border start at or after `(y, x)` in raster order (rows 1..=h, positions
/// 1..stride − 1), 16 or 32 positions per test. `labels` holds `(h + 2)·stride` bytes.
#[inline(always)]
fn next_start<const AVX2: bool>(
    labels: &[u8],
    stride: usize,
    h: usize,
    (mut y, mut x): (usize, usize),
) -> Option<(usize, usize)> {
    let width = if AVX2 { 32 } else { 16 };
    assert!(labels.len() >= stride * (h + 2));
    while y <= h {
        let row = y * stride;
        while x < stride {
            let (m, span) = if x + width <= stride {
                // SAFETY: 1 ≤ x and x + width ≤ stride with y ≤ h, so the bytes from
                // row + x − 1 to row + x + width stay inside the (h + 2)·stride labels.
                (unsafe { starts_at::<AVX2>(labels, row + x) }, width)
            } else if stride > width {
                // The last positions of the row, as a full block minus what was scanned.
                let first = stride - width;
                // SAFETY: as above, with first ≥ 1 and first + width = stride.
                let m = unsafe { starts_at::<AVX2>(labels, row + first) };
                (m >> (x - first), stride - x)
            } else {
                let p = row + x;
                (u32::from(is_start(labels[p - 1], labels[p])), 1)
            };
            if m != 0 {
                return Some((y, x + m.trailing_zeros() as usize));
            }
            x += span;
        }
        y += 1;
        x = 1;
    }
    None
}

/// OpenCV's border start test at one position (`prev` = left neighbour's label).
#[inline(always)]
fn is_start(prev: u8, p: u8) -> bool {
    (prev == BG && p == FG) || (p == BG && (prev == FG || prev == VISITED))
}

/// [`is_start`] at the 16 (32 with `AVX2`) positions from `i` (bit j for position i + j).
///
/// # Safety
/// `i ≥ 1` and `i + 16` (`i + 32` with `AVX2`) ≤ `labels.len()`; `AVX2` only on a CPU with
/// AVX2.
#[inline(always)]
unsafe fn starts_at<const AVX2: bool>(labels: &[u8], i: usize) -> u32 {
    debug_assert!(i >= 1 && i + if AVX2 { 32 } else { 16 } <= labels.len());
    #[cfg(target_arch = "x86_64")]
    {
        // SAFETY: the caller's bounds.
        let window = unsafe { labels.as_ptr().add(i - 1) };
        if AVX2 {
            // SAFETY: the caller's bounds; the CPU has AVX2 (`AVX2` is only true in the AVX2
            // copy of `trace`).
            return unsafe { starts32(window) };
        }
        // SAFETY: the caller's bounds.
        unsafe { starts16(window) }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let _ = AVX2;
        let mut m = 0;
        for j in 0..16 {
            m |= u32::from(is_start(labels[i + j - 1], labels[i + j])) << j;
        }
        m
    }
}

/// [`is_start`] on the bytes `window + 1 .. window + 17`, with left neighbours from `window`.
///
/// # Safety
/// The 17 bytes from `window` must be readable.
#[cfg(target_arch = "x86_64")]
#[inline(always)]
unsafe fn starts16(window: *const u8) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: loads of 16 bytes at offsets 0 and 1 (caller); SSE2 is part of x86-64.
    unsafe {
        let b = _mm_loadu_si128(window as *const __m128i);
        let a = _mm_loadu_si128(window.add(1) as *const __m128i);
        let bg = _mm_setzero_si128();
        let fg = _mm_set1_epi8(FG as i8);
        let visited = _mm_set1_epi8(VISITED as i8);
        let outer = _mm_and_si128(_mm_cmpeq_epi8(b, bg), _mm_cmpeq_epi8(a, fg));
        // b ∈ {FG, VISITED} ⇔ b | 2 = VISITED (labels are 0, FG, VISITED, RIGHT_EDGE).
        let b_open = _mm_cmpeq_epi8(_mm_or_si128(b, _mm_set1_epi8(2)), visited);
        let hole = _mm_and_si128(_mm_cmpeq_epi8(a, bg), b_open);
        _mm_movemask_epi8(_mm_or_si128(outer, hole)) as u32
    }
}

/// [`starts16`] for 32 positions (33 bytes from `window`).
///
/// # Safety
/// The CPU must support AVX2 and the 33 bytes from `window` must be readable.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn starts32(window: *const u8) -> u32 {
    use std::arch::x86_64::*;
    // SAFETY: loads of 32 bytes at offsets 0 and 1 (caller).
    unsafe {
        let b = _mm256_loadu_si256(window as *const __m256i);
        let a = _mm256_loadu_si256(window.add(1) as *const __m256i);
        let bg = _mm256_setzero_si256();
        let fg = _mm256_set1_epi8(FG as i8);
        let visited = _mm256_set1_epi8(VISITED as i8);
        let outer = _mm256_and_si256(_mm256_cmpeq_epi8(b, bg), _mm256_cmpeq_epi8(a, fg));
        let b_open = _mm256_cmpeq_epi8(_mm256_or_si256(b, _mm256_set1_epi8(2)), visited);
        let hole = _mm256_and_si256(_mm256_cmpeq_epi8(a, bg), b_open);
        _mm256_movemask_epi8(_mm256_or_si256(outer, hole)) as u32
    }
}

/// How a trace gets each border pixel's neighbour mask.
#[derive(Debug, Default, Clone, Copy, PartialEq, Eq)]
enum MaskMode {
    /// One pass first when every 16th row looks dense, else per step until the steps pass
    /// 1/[`MASK_PASS_STEPS`] of the pixels, then one pass.
    #[default]
    Guess,
    /// Per step throughout (tests).
    #[cfg_attr(not(test), allow(dead_code))]
    PerStep,
    /// One pass before the first border (tests).
    #[cfg_attr(not(test), allow(dead_code))]
    OnePass,
}

/// Pixels per border step above which a trace fills the neighbour masks in one pass
/// ([`trace_body`]).
const MASK_PASS_STEPS: usize = 64;

/// Sampled pixels per foreground change above which a trace starts with per-step masks
/// ([`trace_body`]; measured: the rendered arena 1300-1600, textured photos 9-11, the 1280x960
/// ubiquity photos 24-143).
const SPARSE_CHANGES: usize = 256;

/// Foreground changes (bit 0 differing from the left neighbour) along rows 1, 17, 33, ... of
/// the padded labels.
fn sampled_changes(labels: &[u8], stride: usize, h: usize) -> usize {
    (1..=h)
        .step_by(16)
        .map(|y| {
            let row = &labels[y * stride..(y + 1) * stride];
            // Byte sums per 128 positions (at most 128 changes each, no overflow), then usize.
            row[1..]
                .chunks(128)
                .zip(row[..stride - 1].chunks(128))
                .map(|(a, b)| {
                    let c: u8 = a.iter().zip(b).map(|(p, q)| (p ^ q) & 1).sum();
                    usize::from(c)
                })
                .sum::<usize>()
        })
        .sum()
}

/// The [`neighbour_masks`] entry of padded index `i`, from the labels: one byte read per
/// neighbour. (Wider reads would overlap the byte the follower has just marked, and a load
/// that only partly overlaps a pending store waits for it: that stall made dense photos 10 %
/// slower.)
///
/// # Safety
/// `stride + 1 ≤ i` and `i + stride + 1 <` the length of the buffer behind `labels`.
#[inline(always)]
unsafe fn neighbour_mask(labels: *const u8, i: usize, stride: usize) -> u8 {
    // SAFETY: the caller's bounds cover bytes i − stride − 1 ..= i + stride + 1.
    let at = |p: usize| unsafe { *labels.add(p) } & 1;
    // Directions: 0 E, 1 NE, 2 N, 3 NW, 4 W, 5 SW, 6 S, 7 SE.
    at(i + 1)
        | at(i - stride + 1) << 1
        | at(i - stride) << 2
        | at(i - stride - 1) << 3
        | at(i - 1) << 4
        | at(i + stride - 1) << 5
        | at(i + stride) << 6
        | at(i + stride + 1) << 7
}

/// `masks[i]` = bit d set when the neighbour of pixel i in chain direction d is foreground
/// (bit 0 of its label), for the interior pixels. Foreground-ness never changes while borders
/// are followed (marks only set bits 1-2), so one vectorised pass serves every step.
#[inline(always)]
fn neighbour_masks(labels: &[u8], masks: &mut [u8], w: usize, h: usize) {
    let stride = w + 2;
    for y in 1..=h {
        let (up, mid, dn) = (
            &labels[(y - 1) * stride..y * stride],
            &labels[y * stride..(y + 1) * stride],
            &labels[(y + 1) * stride..(y + 2) * stride],
        );
        let out = &mut masks[y * stride + 1..y * stride + 1 + w];
        let (nw, n, ne) = (&up[..w], &up[1..w + 1], &up[2..w + 2]);
        let (wst, est) = (&mid[..w], &mid[2..w + 2]);
        let (sw, s, se) = (&dn[..w], &dn[1..w + 1], &dn[2..w + 2]);
        for x in 0..w {
            // Horner on bytes (x + x never carries out of a byte): bit d = direction d.
            let mut m = se[x] & 1;
            m = m + m + (s[x] & 1);
            m = m + m + (sw[x] & 1);
            m = m + m + (wst[x] & 1);
            m = m + m + (nw[x] & 1);
            m = m + m + (n[x] & 1);
            m = m + m + (ne[x] & 1);
            out[x] = m + m + (est[x] & 1);
        }
    }
}

/// Entries of [`step_table`]: 8 search starts × 256 neighbour masks.
const TABLE_LEN: usize = 8 * 256;

/// OpenCV's counter-clockwise search of one step, precomputed for a row stride. Entry
/// `(s << 8) | mask` (the search examines s + 1, s + 2, … of the foreground neighbours in
/// `mask`): bits 0-7 the first foreground direction d; bits 8-10 the next step's start
/// d + 4 (mod 8), ready to OR with the next mask; bits 16-23 the mark to OR into the pixel
/// (2 = visited; 6 = right edge: the east neighbour was examined on the way and was
/// background); bits 24-63 the index offset of direction d (signed).
fn step_table(stride: usize) -> Box<[u64; TABLE_LEN]> {
    let offset = |d: usize| STEPS[d].0 as i64 + STEPS[d].1 as i64 * stride as i64;
    let mut t = Box::new([0u64; TABLE_LEN]);
    for s in 0..8 {
        for mask in 0..256usize {
            // No foreground neighbour cannot happen inside a border (the previous pixel is
            // one); the entry then stays put.
            let (mut d, mut mark) = (s, 2u64);
            for j in 1..=8 {
                let dd = (s + j) & 7;
                if mask & (1 << dd) != 0 {
                    d = dd;
                    mark = if s + j > 8 { 6 } else { 2 };
                    break;
                }
            }
            let off = if mask == 0 { 0 } else { offset(d) };
            t[(s << 8) | mask] =
                d as u64 | ((((d + 4) & 7) as u64) << 8) | (mark << 16) | ((off as u64) << 24);
        }
    }
    t
}

/// A pixel packed as y·2³² + x, so one add moves it (x stays ≥ 0 inside the image).
#[inline(always)]
fn pack(p: Pixel) -> u64 {
    (u64::from(p.y as u32) << 32) | u64::from(p.x as u32)
}

#[inline(always)]
fn unpack(v: u64) -> Pixel {
    Pixel {
        x: v as u32 as i32,
        y: (v >> 32) as u32 as i32,
    }
}

/// [`STEPS`] packed like [`pack`] (two's complement).
const PACKED_STEPS: [u64; 8] = {
    let mut t = [0u64; 8];
    let mut s = 0;
    while s < 8 {
        t[s] = ((STEPS[s].1 as i64) << 32).wrapping_add(STEPS[s].0 as i64) as u64;
        s += 1;
    }
    t
};

/// Per (hole, mask): the first foreground direction of OpenCV's first search, clockwise from
/// the background neighbour (west for outer borders, east for holes), examined last itself.
static FIRST: [u8; 512] = {
    let mut t = [0u8; 512];
    let mut i = 0;
    while i < 512 {
        let (hole, mask) = (i >> 8, i & 0xFF);
        let first_dir = if hole == 1 { 0 } else { 4 };
        let mut s = first_dir;
        loop {
            s = (s + 7) & 7;
            if mask & (1 << s) != 0 || s == first_dir {
                break;
            }
        }
        t[i] = s as u8;
        i += 1;
    }
    t
};

/// Follows one border from `i0` (index into the padded labels), writing the chain code of
/// each step into `dirs` (cleared first). A step is one mask read and one table look-up (no
/// data-dependent branch per examined neighbour).
///
/// Every index stays inside the labels: the walk only moves to neighbours whose mask bit is
/// set, i.e. whose label has bit 0 set, and those are interior pixels (the padding rows and
/// columns are zero, and [`neighbour_masks`] only computes interior masks).
#[inline(never)]
fn follow<const PRECOMPUTED: bool>(
    labels: &mut [u8],
    masks: &[u8],
    table: &[u64; TABLE_LEN],
    stride: usize,
    i0: usize,
    hole: bool,
    dirs: &mut Vec<u8>,
) {
    dirs.clear();
    // Interior pixels only (see above): in bounds of the masks, and the per-step mask reads
    // (the 8 neighbours) stay inside the labels.
    let len = masks.len();
    assert!(i0 > stride && i0 + stride + 1 < labels.len() && i0 < len);
    let mask0 = if PRECOMPUTED {
        masks[i0]
    } else {
        // SAFETY: just checked.
        unsafe { neighbour_mask(labels.as_ptr(), i0, stride) }
    };
    if mask0 == 0 {
        // An isolated pixel: OpenCV's first search examines east last and finds nothing.
        labels[i0] = RIGHT_EDGE;
        dirs.push(0);
        return;
    }
    let s = usize::from(FIRST[(usize::from(hole) << 8) | usize::from(mask0)]);
    let (dx, dy) = STEPS[s];
    let i1 = (i0 as isize + dx as isize + dy as isize * stride as isize) as usize;
    // The search of the first step from i0 starts after s (the direction of i1).
    let (mut i3, mut state, mut mask) = (i0, s << 8, mask0);
    let (labels, masks) = (labels.as_mut_ptr(), masks.as_ptr());
    loop {
        // Room for a block of steps, then steps without a capacity check.
        dirs.reserve(1024);
        let start = dirs.len();
        let out = dirs.spare_capacity_mut();
        let mut n = 0;
        let mut done = false;
        while n < out.len() {
            let e = table[(state | usize::from(mask)) & (TABLE_LEN - 1)];
            debug_assert!(i3 < len);
            // SAFETY: i3 is a foreground pixel, hence interior (see above).
            unsafe { *labels.add(i3) |= (e >> 16) as u8 };
            out[n].write(e as u8);
            n += 1;
            let i4 = i3.wrapping_add((e as i64 >> 24) as usize);
            if i4 == i0 {
                // Rare: only the step from i1 back to i0 ends the walk.
                if i3 == i1 {
                    done = true;
                    break;
                }
            }
            i3 = i4;
            state = e as usize & 0x700;
            debug_assert!(i3 < len);
            mask = if PRECOMPUTED {
                // SAFETY: as above (mask bit d was set, so i4 is foreground, hence interior).
                unsafe { *masks.add(i3) }
            } else {
                // SAFETY: i3 is interior as above, so its 8 neighbours are inside the labels.
                unsafe { neighbour_mask(labels, i3, stride) }
            };
        }
        // SAFETY: the first n spare entries were written just above.
        unsafe { dirs.set_len(start + n) };
        if done {
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// OpenCV's follower one neighbour at a time (the reference for the table-driven one).
    fn follow_reference(
        labels: &mut [u8],
        offsets: &[isize; 8],
        i0: usize,
        origin: Pixel,
        hole: bool,
        points: &mut Vec<Pixel>,
    ) {
        let at = |i: usize, s: usize| (i as isize + offsets[s]) as usize;
        let first_dir = if hole { 0 } else { 4 };
        let mut s = first_dir;
        let mut found = None;
        loop {
            s = (s + 7) & 7;
            let i1 = at(i0, s);
            if labels[i1] != BG {
                found = Some(i1);
                break;
            }
            if s == first_dir {
                break;
            }
        }
        let Some(i1) = found else {
            labels[i0] = RIGHT_EDGE;
            points.push(origin);
            return;
        };
        let mut i3 = i0;
        let mut pt = origin;
        loop {
            let s_end = s;
            let mut i4;
            loop {
                s += 1;
                i4 = at(i3, s & 7);
                if labels[i4] != BG {
                    break;
                }
            }
            s &= 7;
            if s >= 1 && s <= s_end {
                labels[i3] = RIGHT_EDGE;
            } else if labels[i3] == FG {
                labels[i3] = VISITED;
            }
            points.push(pt);
            if i4 == i0 && i3 == i1 {
                break;
            }
            i3 = i4;
            pt.x += STEPS[s].0;
            pt.y += STEPS[s].1;
            s = (s + 4) & 7;
        }
    }

    /// Foreground with probability `density / out_of` per pixel (`out_of` a power of two).
    fn noise(w: u32, h: u32, seed: u64, density: u64, out_of: u64) -> GrayImage {
        let shift = 64 - out_of.trailing_zeros();
        let mut s = seed;
        GrayImage::from_fn(w, h, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            image::Luma([if (s >> shift) < density { 255 } else { 0 }])
        })
    }

    /// `find_contours` with the neighbour masks got each way (they must agree).
    fn checked_contours(binary: &GrayImage) -> Vec<Vec<Pixel>> {
        let guessed = find_contours(binary);
        for mode in [MaskMode::PerStep, MaskMode::OnePass] {
            let mut scratch = ContourScratch {
                mask_mode: mode,
                ..ContourScratch::default()
            };
            let mut all = Vec::new();
            for_each_contour(binary, &mut scratch, |c| all.push(c.to_vec()));
            all.reverse();
            assert_eq!(all, guessed, "{mode:?}");
        }
        guessed
    }

    /// The scan one position at a time with the reference follower, as OpenCV writes it.
    fn scalar_contours(binary: &GrayImage) -> Vec<Vec<Pixel>> {
        let (w, h) = (binary.width() as usize, binary.height() as usize);
        let stride = w + 2;
        let mut labels = vec![BG; stride * (h + 2)];
        for y in 0..h {
            for x in 0..w {
                labels[(y + 1) * stride + x + 1] =
                    u8::from(binary.get_pixel(x as u32, y as u32)[0] != 0);
            }
        }
        let offsets: [isize; 8] = STEPS.map(|(dx, dy)| dx as isize + dy as isize * stride as isize);
        let mut all = Vec::new();
        for y in 1..=h {
            let row = y * stride;
            let mut prev = labels[row];
            for x in 1..stride {
                let p = labels[row + x];
                if p != prev {
                    let start = if prev == BG && p == FG {
                        Some((x, false))
                    } else if p == BG && (prev == FG || prev == VISITED) {
                        Some((x - 1, true))
                    } else {
                        None
                    };
                    if let Some((sx, hole)) = start {
                        let mut pts = Vec::new();
                        let origin = Pixel {
                            x: sx as i32 - 1,
                            y: y as i32 - 1,
                        };
                        follow_reference(&mut labels, &offsets, row + sx, origin, hole, &mut pts);
                        all.push(pts);
                        prev = labels[row + x];
                        continue;
                    }
                }
                prev = p;
            }
        }
        all.reverse();
        all
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn fast_scan_and_follower_equal_the_reference(
            w in 1u32..70, h in 1u32..24, density in 1u64..15, seed in any::<u64>()
        ) {
            let im = noise(w, h, seed, density, 16);
            prop_assert_eq!(checked_contours(&im), scalar_contours(&im));
        }

        #[test]
        fn wide_sparse_rows_equal_the_reference(
            w in 60u32..400, h in 1u32..12, density in 0u64..3, seed in any::<u64>()
        ) {
            // Mostly background rows with a few isolated pixels and short runs.
            let im = noise(w, h, seed, density, 64);
            prop_assert_eq!(checked_contours(&im), scalar_contours(&im));
        }

        #[test]
        fn fast_follower_equals_the_reference_on_blobs_and_frames(
            w in 20u32..140, h in 10u32..60,
            rects in prop::collection::vec((0u32..140, 0u32..60, 1u32..40, 1u32..30, any::<bool>()), 1..12),
        ) {
            // Filled and cleared rectangles: long borders, holes, nesting, blobs at the edges.
            let mut im = GrayImage::new(w, h);
            for &(x0, y0, rw, rh, on) in &rects {
                for y in y0..(y0 + rh).min(h) {
                    for x in x0..(x0 + rw).min(w) {
                        im.put_pixel(x, y, image::Luma([if on { 255 } else { 0 }]));
                    }
                }
            }
            prop_assert_eq!(checked_contours(&im), scalar_contours(&im));
        }
    }

    #[test]
    fn a_wrong_sparse_guess_switches_to_one_pass_masks_mid_trace() {
        // Noise only on rows the guess does not sample (image rows 16k + 4 .. 16k + 12), so
        // the trace starts with per-step masks and switches once its steps pass the budget.
        let (w, h) = (256u32, 128u32);
        let mut im = noise(w, h, 11, 3, 8);
        for (_, y, p) in im.enumerate_pixels_mut() {
            if !(4..12).contains(&(y % 16)) {
                p[0] = 0;
            }
        }
        let mut labels = vec![BG; (w as usize + 2) * (h as usize + 2)];
        for (y, row) in im.rows().enumerate() {
            for (x, p) in row.enumerate() {
                labels[(y + 1) * (w as usize + 2) + x + 1] = u8::from(p[0] != 0);
            }
        }
        assert_eq!(sampled_changes(&labels, w as usize + 2, h as usize), 0);
        let steps: usize = scalar_contours(&im).iter().map(Vec::len).sum();
        assert!(steps > (w * h) as usize / MASK_PASS_STEPS, "{steps} steps");
        assert_eq!(checked_contours(&im), scalar_contours(&im));
    }

    #[test]
    fn reused_scratch_gives_the_same_contours() {
        let mut s = 3u64;
        let im = GrayImage::from_fn(57, 33, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            image::Luma([if (s >> 60) < 6 { 255 } else { 0 }])
        });
        let other = GrayImage::from_fn(57, 33, |x, y| {
            image::Luma([((x / 5 + y / 4) % 2 * 255) as u8])
        });
        let mut scratch = ContourScratch::new();
        for img in [&im, &other, &im] {
            let mut got = Vec::new();
            for_each_contour(img, &mut scratch, |c| got.push(c.to_vec()));
            got.reverse();
            assert_eq!(got, scalar_contours(img));
        }
    }

    fn img(rows: &[&str]) -> GrayImage {
        let h = rows.len() as u32;
        let w = rows.first().map_or(0, |r| r.len()) as u32;
        GrayImage::from_fn(w, h, |x, y| {
            image::Luma([if rows[y as usize].as_bytes()[x as usize] == b'#' {
                255
            } else {
                0
            }])
        })
    }

    fn pts(v: &[(i32, i32)]) -> Vec<Pixel> {
        v.iter().map(|&(x, y)| Pixel { x, y }).collect()
    }

    #[test]
    fn ring_gives_hole_then_outer_like_opencv() {
        // Expected values from cv2.findContours on the same 5×5 image.
        let c = find_contours(&img(&[".....", ".###.", ".#.#.", ".###.", "....."]));
        assert_eq!(
            c,
            vec![
                pts(&[(1, 2), (2, 1), (3, 2), (2, 3)]),
                pts(&[
                    (1, 1),
                    (1, 2),
                    (1, 3),
                    (2, 3),
                    (3, 3),
                    (3, 2),
                    (3, 1),
                    (2, 1)
                ]),
            ]
        );
    }

    #[test]
    fn blob_filling_the_image_closes_through_the_padding() {
        // cv2: [[0,0],[0,1],[0,2],[1,2],[2,2],[2,1],[2,0],[1,0]].
        let c = find_contours(&img(&["###", "###", "###"]));
        assert_eq!(
            c,
            vec![pts(&[
                (0, 0),
                (0, 1),
                (0, 2),
                (1, 2),
                (2, 2),
                (2, 1),
                (2, 0),
                (1, 0)
            ])]
        );
    }

    #[test]
    fn single_pixels_and_empty_images() {
        assert!(find_contours(&GrayImage::new(0, 0)).is_empty());
        assert!(find_contours(&GrayImage::new(4, 3)).is_empty());
        assert_eq!(find_contours(&img(&["#"])), vec![pts(&[(0, 0)])]);
        let c = find_contours(&img(&["#.#"]));
        assert_eq!(c, vec![pts(&[(2, 0)]), pts(&[(0, 0)])]);
    }

    #[test]
    fn thin_line_repeats_pixels() {
        let c = find_contours(&img(&["###"]));
        assert_eq!(c, vec![pts(&[(0, 0), (1, 0), (2, 0), (1, 0)])]);
    }

    #[test]
    fn every_contour_pixel_is_foreground_on_noise() {
        let mut s = 7u64;
        let im = GrayImage::from_fn(37, 23, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            image::Luma([if (s >> 60) < 7 { 255 } else { 0 }])
        });
        for c in find_contours(&im) {
            assert!(!c.is_empty());
            for p in c {
                assert_eq!(im.get_pixel(p.x as u32, p.y as u32)[0], 255);
            }
        }
    }
}
