//! OpenCV's `adaptiveThreshold(src, 255, ADAPTIVE_THRESH_MEAN_C, THRESH_BINARY_INV, win, C)` on
//! 8-bit images, bit-exact.
//!
//! What OpenCV computes (imgproc `thresh.cpp` and the box filter of `box_filter.simd.hpp`):
//! - mean = `boxFilter(src, CV_8U, win×win, normalize, BORDER_REPLICATE)`, an **8-bit rounded**
//!   mean. For a window area ≤ 256 the sums are 16-bit and the division is a fixed-point
//!   multiply with 23 fractional bits: d = area, divScale = ⌊2²³/d⌋, divDelta = ⌊d/2⌋, and
//!   whichever of the two the fractional part of 2²³/d favours is incremented (divDelta when
//!   the fraction is < 0.5, divScale otherwise); mean = ((sum + divDelta)·divScale) >> 23.
//!   Larger areas use 32-bit sums multiplied by `(float)(1/area)` and rounded to nearest even.
//! - dst = 255 where src − mean ≤ −⌊C⌋ (BINARY_INV uses the floor of C), else 0.
//!
//! The pip wheel's IPP build follows exactly these rules: this model matched every pixel of all
//! 47 photos of the shared ArUco sets at windows 3, 13 and 23 (216 M pixels), and this code
//! matches OpenCV bit for bit on the fixture's 7 photos (`tests/opencv_candidates.rs`).
//!
//! Implementation: for every window up to [`FAST_MAX_WIN`] (the detector's 3, 13 and 23 among
//! them) OpenCV's mean equals round-half-up of sum/area for every reachable sum (checked
//! exhaustively in the tests), so the test becomes one integer comparison per pixel,
//! `sum + (A − 1)/2 ≥ A·(v + ⌊C⌋)`. Per band of rows, 16-bit column sums are updated with one
//! add and one subtract per pixel; per row, the horizontal box sum is built by doubling (sums
//! of 1, 2, 4, … adjacent columns, picked at consecutive offsets), in 16-bit lanes when the
//! whole sum fits (windows 3 and 13) and 32-bit for the final sums otherwise. Every loop is an
//! element-wise zip the compiler vectorises; an AVX2 copy is picked at run time. Other windows
//! use OpenCV's division rules on running sums.
//!
//! The number of row bands is the caller's (a [`Plan`](crate::schedule::Plan) of the
//! scheduling module): one band runs on the calling thread, more run in parallel with rayon,
//! and the output does not depend on it.

use crate::schedule::Execution;
use image::GrayImage;
use rayon::prelude::*;

/// Fractional bits of OpenCV's fixed-point division for window areas ≤ 256.
const DIV_SHIFT: u32 = 23;
/// Largest window area OpenCV sums in 16 bits (and divides in fixed point).
const MAX_U16_AREA: u64 = 256;
/// Largest window side handled (pixels). Sums stay exact in `u32`/`i32` and allocation stays
/// bounded; larger requests are clamped to it (OpenCV would accept them, but nothing useful
/// needs a window wider than a 1080p image's height times two).
pub const MAX_THRESHOLD_WINDOW: u32 = 2047;

/// Reusable buffers for [`adaptive_threshold_mean_inv_with`], so a video stream does not
/// allocate per frame.
#[derive(Debug, Default, Clone)]
pub struct ThresholdScratch {
    /// Per band: the padded column sums of the current row (width + 2·(win/2) entries).
    cols: Vec<u32>,
    /// Per band, for the exact kernel: 16-bit column sums and two doubling levels.
    levels: Vec<u16>,
    /// Per band, the row of box sums in 16-bit lanes.
    narrow: Vec<u16>,
    /// The same in 32-bit lanes.
    wide: Vec<u32>,
}

impl ThresholdScratch {
    /// Empty scratch; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

/// The window OpenCV's detector actually uses for a requested size: at least 3, and odd
/// (even sizes are incremented, as `_threshold` in aruco_detector.cpp does); at most
/// [`MAX_THRESHOLD_WINDOW`].
pub fn effective_window(win: u32) -> u32 {
    let w = win.clamp(3, MAX_THRESHOLD_WINDOW);
    if w.is_multiple_of(2) {
        w.saturating_add(1)
    } else {
        w
    }
}

/// OpenCV's `⌊C⌋` for BINARY_INV, clamped to the range where it still changes the result
/// (|src − mean| ≤ 255); NaN behaves like OpenCV's (cvFloor(NaN) = INT_MIN: nothing is set).
fn integer_delta(c: f64) -> i32 {
    if c.is_nan() {
        return 256;
    }
    c.floor().clamp(-256.0, 256.0) as i32
}

/// `cv2.adaptiveThreshold(src, 255, ADAPTIVE_THRESH_MEAN_C, THRESH_BINARY_INV, win, c)`,
/// bit-exact. `win` is the window side in pixels (made odd and ≥ 3 by [`effective_window`]);
/// `c` is in grey levels. `dst` is resized to `src` when its size differs. Allocates a
/// scratch per call; use [`adaptive_threshold_mean_inv_with`] in loops.
pub fn adaptive_threshold_mean_inv(src: &GrayImage, win: u32, c: f64, dst: &mut GrayImage) {
    let mut scratch = ThresholdScratch::new();
    adaptive_threshold_mean_inv_with(src, win, c, dst, &mut scratch);
}

/// [`adaptive_threshold_mean_inv`] with caller-owned buffers. Split into row bands as
/// [`Execution::threshold_bands`] chooses for the calling thread's pool.
pub fn adaptive_threshold_mean_inv_with(
    src: &GrayImage,
    win: u32,
    c: f64,
    dst: &mut GrayImage,
    scratch: &mut ThresholdScratch,
) {
    let (w, h) = src.dimensions();
    if dst.dimensions() != (w, h) {
        *dst = GrayImage::new(w, h);
    }
    let out = Output {
        buf: dst.as_mut(),
        stride: w as usize,
        x_off: 0,
        on: 255,
    };
    let bands = Execution::current().threshold_bands(w, h);
    dispatch(src, win, c, out, bands, scratch);
}

/// The threshold written as 0/`on` into `rows` (the image's rows at `stride` bytes each,
/// starting `x_off` bytes into each row): how the detector fills the padded contour labels
/// directly, without an intermediate image. `rows` must hold `height · stride` bytes. `bands`
/// row bands (1: on this thread; more: over rayon), as the caller's plan says.
#[allow(clippy::too_many_arguments)] // the public function's five plus the output layout and bands
pub(crate) fn adaptive_threshold_into(
    src: &GrayImage,
    win: u32,
    c: f64,
    rows: &mut [u8],
    stride: usize,
    x_off: usize,
    on: u8,
    bands: usize,
    scratch: &mut ThresholdScratch,
) {
    let out = Output {
        buf: rows,
        stride,
        x_off,
        on,
    };
    dispatch(src, win, c, out, bands, scratch);
}

/// Where and how the threshold is written.
struct Output<'a> {
    /// `height` rows of `stride` bytes.
    buf: &'a mut [u8],
    stride: usize,
    /// Offset of pixel 0 in each row.
    x_off: usize,
    /// Value written for "src ≤ mean − δ" (0 otherwise).
    on: u8,
}

/// Picks the exact integer kernel when it applies (every window the detector uses by
/// default), else OpenCV's division rule for the window area, then runs the filter in `bands`
/// row bands.
fn dispatch(
    src: &GrayImage,
    win: u32,
    c: f64,
    out: Output<'_>,
    bands: usize,
    scratch: &mut ThresholdScratch,
) {
    let (w, h) = src.dimensions();
    if w == 0
        || h == 0
        || out.stride < out.x_off + w as usize
        || out.buf.len() < out.stride * h as usize
    {
        return;
    }
    let win = effective_window(win);
    let delta = integer_delta(c);
    if let Some(fast) = FastTest::new(win, delta) {
        run_fast(src, &fast, out, bands, scratch);
        return;
    }
    run_division(src, win, delta, out, bands, scratch);
}

/// OpenCV's own division rules (fixed point for areas ≤ 256, f32 above) applied to running
/// sums: the general path, for windows and constants outside [`FastTest`]'s range.
fn run_division(
    src: &GrayImage,
    win: u32,
    delta: i32,
    out: Output<'_>,
    bands: usize,
    scratch: &mut ThresholdScratch,
) {
    match MeanRule::new(win) {
        MeanRule::Fixed { dd, ds } => run(src, win, delta, out, bands, scratch, move |s: u32| {
            ((s + dd).wrapping_mul(ds) >> DIV_SHIFT) as i32
        }),
        MeanRule::Float { scale } => run(src, win, delta, out, bands, scratch, move |s: u32| {
            // s ≤ 255·area fits i32; signed conversion is one instruction.
            round_half_even((s as i32) as f32 * scale)
        }),
    }
}

/// OpenCV's 8-bit box mean for one window: which division it uses and its constants.
#[derive(Debug, Clone, Copy)]
enum MeanRule {
    /// Area ≤ 256: mean = ((sum + dd)·ds) >> 23.
    Fixed { dd: u32, ds: u32 },
    /// Larger areas: mean = round-half-even(sum · (f32)(1/area)).
    Float { scale: f32 },
}

impl MeanRule {
    fn new(win: u32) -> Self {
        let area = u64::from(win) * u64::from(win);
        if area <= MAX_U16_AREA {
            let d = area;
            let exact = f64::from(1u32 << DIV_SHIFT) / d as f64;
            let mut div_scale = exact.floor() as u64;
            let mut div_delta = d / 2;
            if exact - (div_scale as f64) < 0.5 {
                div_delta += 1;
            } else {
                div_scale += 1;
            }
            // (sum + divDelta)·divScale < 2³² for every area ≤ 256 (≈ 255·2²³ + small terms).
            MeanRule::Fixed {
                dd: div_delta as u32,
                ds: div_scale as u32,
            }
        } else {
            MeanRule::Float {
                scale: (1.0 / area as f64) as f32,
            }
        }
    }

    /// The mean of a window sum, as OpenCV rounds it.
    #[cfg(test)]
    fn mean(self, s: u32) -> i32 {
        match self {
            MeanRule::Fixed { dd, ds } => ((s + dd).wrapping_mul(ds) >> DIV_SHIFT) as i32,
            MeanRule::Float { scale } => round_half_even((s as i32) as f32 * scale),
        }
    }
}

/// 1.5·2²³: adding and subtracting it rounds an f32 below 2²² to the nearest integer, ties to
/// even (the FPU's default mode), which is what OpenCV's `v_round` does; `round_ties_even`
/// is a library call on baseline x86-64.
const ROUND_MAGIC: f32 = 12_582_912.0;

/// Round to nearest, ties to even, for 0 ≤ v < 2²²: after adding 1.5·2²³ the integer sits in
/// the low mantissa bits, so the difference of the bit patterns is the rounded value (no
/// float-to-int conversion, which vectorises badly).
#[inline]
fn round_half_even(v: f32) -> i32 {
    (v + ROUND_MAGIC).to_bits() as i32 - ROUND_MAGIC.to_bits() as i32
}

/// The running-sum box filter plus the threshold in `bands` row bands, generic over the mean
/// rule.
fn run<M: Fn(u32) -> i32 + Sync>(
    src: &GrayImage,
    win: u32,
    delta: i32,
    out: Output<'_>,
    bands: usize,
    scratch: &mut ThresholdScratch,
    mean: M,
) {
    let Output {
        buf,
        stride,
        x_off,
        on,
    } = out;
    let (w, h) = (src.width() as usize, src.height() as usize);
    let k = (win / 2) as usize;
    let padded = w + 2 * k;
    // Per band: padded column sums, then one row of box sums.
    let per_band = padded + w;
    let band_rows = h.div_ceil(bands.clamp(1, h));
    let bands = h.div_ceil(band_rows);
    scratch.cols.resize(bands * per_band, 0);
    let src_raw: &[u8] = src.as_raw();
    let row = |y: isize| -> &[u8] {
        let y = y.clamp(0, h as isize - 1) as usize;
        &src_raw[y * w..(y + 1) * w]
    };
    let win_len = win as usize;
    let work = |band: usize, out: &mut [u8], buf: &mut [u32]| {
        let (cols, sums) = buf.split_at_mut(padded);
        let y0 = band * band_rows;
        // cols[k..k + w] are the column sums; k replicated entries pad each side.
        let mid = &mut cols[k..k + w];
        mid.fill(0);
        for dy in -(k as isize)..=(k as isize) {
            for (c, &p) in mid.iter_mut().zip(row(y0 as isize + dy)) {
                *c += u32::from(p);
            }
        }
        for (yi, out_row) in out.chunks_mut(stride).enumerate() {
            let out_row = &mut out_row[x_off..x_off + w];
            let y = (y0 + yi) as isize;
            if yi > 0 {
                let add = row(y + k as isize);
                let sub = row(y - k as isize - 1);
                for ((c, &a), &s) in cols[k..k + w].iter_mut().zip(add).zip(sub) {
                    *c = *c + u32::from(a) - u32::from(s);
                }
            }
            let (first, last) = (cols[k], cols[k + w - 1]);
            cols[..k].fill(first);
            cols[k + w..].fill(last);
            horizontal(cols, win_len, sums, row(y), out_row, delta, on, &mean);
        }
    };
    if bands == 1 {
        work(0, &mut buf[..h * stride], &mut scratch.cols[..per_band]);
    } else {
        buf[..h * stride]
            .par_chunks_mut(band_rows * stride)
            .zip(scratch.cols.par_chunks_mut(per_band))
            .enumerate()
            .for_each(|(band, (out, buf))| work(band, out, buf));
    }
}

/// One output row: the horizontal running sum over the padded column sums (serial), then the
/// mean and the BINARY_INV test `src − mean ≤ −delta` (a separate loop the compiler can
/// vectorise).
#[allow(clippy::too_many_arguments)] // the hot inner loop: plain slices, no struct
#[inline]
fn horizontal<M: Fn(u32) -> i32>(
    cols: &[u32],
    win: usize,
    sums: &mut [u32],
    srow: &[u8],
    out: &mut [u8],
    delta: i32,
    on: u8,
    mean: &M,
) {
    if win == 3 {
        // The detector's smallest window: three shifted adds vectorise, a running sum does not.
        for (((sum, &a), &b), &c) in sums.iter_mut().zip(cols).zip(&cols[1..]).zip(&cols[2..]) {
            *sum = a + b + c;
        }
    } else {
        let mut s: u32 = cols[..win].iter().sum();
        sums[0] = s;
        for ((sum, &add), &sub) in sums[1..].iter_mut().zip(&cols[win..]).zip(cols.iter()) {
            s = s + add - sub;
            *sum = s;
        }
    }
    for ((o, &v), &sum) in out.iter_mut().zip(srow).zip(sums.iter()) {
        *o = if i32::from(v) + delta <= mean(sum) {
            on
        } else {
            0
        };
    }
}

/// Largest window the exact integer kernel handles. For every odd window up to it, OpenCV's
/// mean (fixed point up to area 256, f32 above) equals round-half-up of sum/area for every
/// reachable sum (`opencv_mean_is_round_half_up` checks all of them); beyond it f32 rounding
/// can differ and the general path runs.
const FAST_MAX_WIN: u32 = 127;

/// The threshold test as one integer comparison, exact for the windows of [`FAST_MAX_WIN`]:
/// with A = win² (odd) and mean = ⌊(2s + A)/(2A)⌋ (round half up), `v + δ ≤ mean` holds iff
/// 2s + A ≥ 2A(v + δ), i.e. iff s + (A − 1)/2 ≥ A·(v + δ). Written with non-negative sides:
/// `s + add_s ≥ (v + add_v)·area`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FastTest {
    win: u32,
    area: u32,
    add_s: u32,
    add_v: u32,
    /// Both sides stay ≤ 65535, so 16-bit lanes suffice.
    narrow: bool,
}

impl FastTest {
    /// The test for an effective window and integer δ, or `None` outside the proven range.
    fn new(win: u32, delta: i32) -> Option<Self> {
        if !(3..=FAST_MAX_WIN).contains(&win) || win.is_multiple_of(2) {
            return None;
        }
        let area = win * win;
        let add_s = (area - 1) / 2 + delta.min(0).unsigned_abs() * area;
        let add_v = delta.max(0).unsigned_abs();
        let max_left = 255 * area + add_s;
        let max_right = (255 + add_v) * area;
        Some(Self {
            win,
            area,
            add_s,
            add_v,
            narrow: max_left.max(max_right) <= u32::from(u16::MAX),
        })
    }
}

/// Unsigned lanes of the exact kernel: `u16` (twice the SIMD width) when the sums fit.
trait Lane: Copy + Default + Send + Sync {
    fn of(v: u32) -> Self;
    fn wide(v: u16) -> Self;
    fn byte(v: u8) -> Self;
    fn add(self, o: Self) -> Self;
    fn mul(self, o: Self) -> Self;
    fn ge(self, o: Self) -> bool;
}

impl Lane for u16 {
    #[inline(always)]
    fn of(v: u32) -> Self {
        v as u16
    }
    #[inline(always)]
    fn wide(v: u16) -> Self {
        v
    }
    #[inline(always)]
    fn byte(v: u8) -> Self {
        u16::from(v)
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.wrapping_add(o)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.wrapping_mul(o)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
}

impl Lane for u32 {
    #[inline(always)]
    fn of(v: u32) -> Self {
        v
    }
    #[inline(always)]
    fn wide(v: u16) -> Self {
        u32::from(v)
    }
    #[inline(always)]
    fn byte(v: u8) -> Self {
        u32::from(v)
    }
    #[inline(always)]
    fn add(self, o: Self) -> Self {
        self.wrapping_add(o)
    }
    #[inline(always)]
    fn mul(self, o: Self) -> Self {
        self.wrapping_mul(o)
    }
    #[inline(always)]
    fn ge(self, o: Self) -> bool {
        self >= o
    }
}

/// The exact kernel in `bands` row bands, in 16- or 32-bit lanes.
fn run_fast(
    src: &GrayImage,
    test: &FastTest,
    out: Output<'_>,
    bands: usize,
    scratch: &mut ThresholdScratch,
) {
    let levels = &mut scratch.levels;
    if test.narrow {
        run_fast_lanes::<u16>(src, test, out, bands, levels, &mut scratch.narrow);
    } else {
        run_fast_lanes::<u32>(src, test, out, bands, levels, &mut scratch.wide);
    }
}

/// Per band: the padded column sums and two doubling levels (16-bit: a column sums at most
/// 255·127), and the row of box sums in `L`.
fn run_fast_lanes<L: Lane>(
    src: &GrayImage,
    test: &FastTest,
    out: Output<'_>,
    bands: usize,
    levels: &mut Vec<u16>,
    sums: &mut Vec<L>,
) {
    let Output {
        buf,
        stride,
        x_off,
        on,
    } = out;
    let (w, h) = (src.width() as usize, src.height() as usize);
    let k = (test.win / 2) as usize;
    let padded = w + 2 * k;
    let per_band = 3 * padded;
    let band_rows = h.div_ceil(bands.clamp(1, h));
    let bands = h.div_ceil(band_rows);
    levels.resize(bands * per_band, 0);
    sums.resize(bands * w, L::default());
    let src_raw: &[u8] = src.as_raw();
    let work = |band: usize, out: &mut [u8], tmp: &mut [u16], acc: &mut [L]| {
        let job = Band {
            src: src_raw,
            w,
            h,
            y0: band * band_rows,
            k,
            test,
            stride,
            x_off,
            on,
        };
        run_band(&job, out, tmp, acc);
    };
    if bands == 1 {
        work(
            0,
            &mut buf[..h * stride],
            &mut levels[..per_band],
            &mut sums[..w],
        );
    } else {
        buf[..h * stride]
            .par_chunks_mut(band_rows * stride)
            .zip(levels.par_chunks_mut(per_band).zip(sums.par_chunks_mut(w)))
            .enumerate()
            .for_each(|(band, (out, (tmp, acc)))| work(band, out, tmp, acc));
    }
}

/// One band's inputs.
struct Band<'a> {
    src: &'a [u8],
    w: usize,
    h: usize,
    /// First output row of the band.
    y0: usize,
    /// Half window.
    k: usize,
    test: &'a FastTest,
    stride: usize,
    x_off: usize,
    on: u8,
}

impl Band<'_> {
    /// Source row `y`, replicated past the top and bottom edges.
    #[inline(always)]
    fn row(&self, y: isize) -> &[u8] {
        let y = y.clamp(0, self.h as isize - 1) as usize;
        &self.src[y * self.w..(y + 1) * self.w]
    }
}

crate::simd::twin! {
    /// [`band_fast`], compiled for AVX2 + FMA when the CPU has them.
    fn run_band[L: Lane](job: &Band<'_>, out: &mut [u8], tmp: &mut [u16], acc: &mut [L]) {
        band_fast(job, out, tmp, acc)
    }
}

/// One band of output rows: vertical running sums per column, then per row the horizontal
/// box sum by doubling (sums of 1, 2, 4, … adjacent columns, the window's binary digits picked
/// at consecutive offsets), then the integer test. Every loop is a plain element-wise zip
/// the compiler vectorises.
#[inline(always)]
fn band_fast<L: Lane>(job: &Band<'_>, out: &mut [u8], tmp: &mut [u16], acc: &mut [L]) {
    let (w, k) = (job.w, job.k);
    let padded = w + 2 * k;
    let (cols, rest) = tmp.split_at_mut(padded);
    let (lvl_a, rest) = rest.split_at_mut(padded);
    let lvl_b = &mut rest[..padded];
    let acc = &mut acc[..w];
    let win = job.test.win as usize;
    let max_level = max_level(win, job.test.narrow);
    let y0 = job.y0 as isize;
    {
        let mid = &mut cols[k..k + w];
        mid.fill(0);
        for dy in -(k as isize)..=(k as isize) {
            for (c, &p) in mid.iter_mut().zip(job.row(y0 + dy)) {
                *c = c.wrapping_add(u16::from(p));
            }
        }
    }
    let area = L::of(job.test.area);
    let add_s = L::of(job.test.add_s);
    let add_v = L::of(job.test.add_v);
    let on = job.on;
    for (yi, out_row) in out.chunks_mut(job.stride).enumerate() {
        let y = y0 + yi as isize;
        if yi > 0 {
            let add = job.row(y + k as isize);
            let sub = job.row(y - k as isize - 1);
            for ((c, &a), &s) in cols[k..k + w].iter_mut().zip(add).zip(sub) {
                *c = c.wrapping_add(u16::from(a)).wrapping_sub(u16::from(s));
            }
        }
        let (first, last) = (cols[k], cols[k + w - 1]);
        cols[..k].fill(first);
        cols[k + w..].fill(last);
        box_sums(cols, win, max_level, lvl_a, lvl_b, acc);
        let out_row = &mut out_row[job.x_off..job.x_off + w];
        for ((o, &v), &s) in out_row.iter_mut().zip(job.row(y)).zip(acc.iter()) {
            let pass = s.add(add_s).ge(L::byte(v).add(add_v).mul(area));
            *o = if pass { on } else { 0 };
        }
    }
}

/// The largest doubling level (a power of two ≤ `win`) whose 16-bit sums cannot overflow:
/// any when the whole box sum fits 16 bits (`narrow`), else m with 255·win·m ≤ 65535.
fn max_level(win: usize, narrow: bool) -> usize {
    let top = 1usize << (usize::BITS - 1 - win.leading_zeros());
    if narrow {
        return top;
    }
    let mut m = 1;
    while m * 2 <= top && 255 * win * m * 2 <= usize::from(u16::MAX) {
        m *= 2;
    }
    m
}

/// `acc[x] = Σ cols[x .. x + win]` for x < acc.len() (cols holds acc.len() + win − 1 entries):
/// level m holds sums of m = 1, 2, 4, … adjacent entries (16-bit, up to `max_level`); with
/// win = q·max_level + r, each binary digit of r adds its level at the running offset, then
/// the top level is added q times (widened to `L`).
#[inline(always)]
fn box_sums<L: Lane>(
    cols: &[u16],
    win: usize,
    max_level: usize,
    lvl_a: &mut [u16],
    lvl_b: &mut [u16],
    acc: &mut [L],
) {
    let w = acc.len();
    let (q, r) = (win / max_level, win % max_level);
    let mut started = false;
    let mut off = 0;
    let mut take = |level: &[u16], off: usize| {
        if started {
            for (a, &c) in acc.iter_mut().zip(&level[off..off + w]) {
                *a = a.add(L::wide(c));
            }
        } else {
            for (a, &c) in acc.iter_mut().zip(&level[off..off + w]) {
                *a = L::wide(c);
            }
            started = true;
        }
    };
    if max_level == 1 {
        for _ in 0..q {
            take(cols, off);
            off += 1;
        }
        return;
    }
    if r & 1 == 1 {
        take(cols, off);
        off += 1;
    }
    let mut len = cols.len();
    for (n, (&a, &b)) in lvl_a[..len - 1]
        .iter_mut()
        .zip(cols.iter().zip(&cols[1..len]))
    {
        *n = a.wrapping_add(b);
    }
    len -= 1;
    let mut size = 2;
    let (mut cur, mut nxt) = (lvl_a, lvl_b);
    loop {
        if size == max_level {
            for _ in 0..q {
                take(cur, off);
                off += size;
            }
            return;
        }
        if r & size != 0 {
            take(cur, off);
            off += size;
        }
        for (n, (&a, &b)) in nxt[..len - size]
            .iter_mut()
            .zip(cur.iter().zip(&cur[size..len]))
        {
            *n = a.wrapping_add(b);
        }
        len -= size;
        size *= 2;
        std::mem::swap(&mut cur, &mut nxt);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Straightforward reference: replicate border, exact OpenCV division rules.
    fn reference(src: &GrayImage, win: u32, c: f64) -> GrayImage {
        let win = effective_window(win);
        let (w, h) = src.dimensions();
        let k = (win / 2) as i64;
        let area = u64::from(win * win);
        let delta = integer_delta(c);
        GrayImage::from_fn(w, h, |x, y| {
            let mut s = 0u64;
            for dy in -k..=k {
                for dx in -k..=k {
                    let xx = (x as i64 + dx).clamp(0, w as i64 - 1) as u32;
                    let yy = (y as i64 + dy).clamp(0, h as i64 - 1) as u32;
                    s += u64::from(src.get_pixel(xx, yy)[0]);
                }
            }
            let m = if area <= 256 {
                let exact = f64::from(1u32 << 23) / area as f64;
                let (mut ds, mut dd) = (exact.floor() as u64, area / 2);
                if exact - (ds as f64) < 0.5 {
                    dd += 1
                } else {
                    ds += 1
                }
                (((s + dd) * ds) >> 23) as i32
            } else {
                ((s as f32) * ((1.0 / area as f64) as f32)).round_ties_even() as i32
            };
            let v = i32::from(src.get_pixel(x, y)[0]);
            image::Luma([if v + delta <= m { 255 } else { 0 }])
        })
    }

    fn noise(w: u32, h: u32, seed: u64) -> GrayImage {
        let mut s = seed;
        GrayImage::from_fn(w, h, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            image::Luma([(s >> 56) as u8])
        })
    }

    #[test]
    fn fixed_point_division_matches_rounding_for_small_areas() {
        // 3×3: OpenCV's constants give round-half-up of sum/9 for every reachable sum.
        for s in 0..=(9 * 255u32) {
            let exact = f64::from(1u32 << 23) / 9.0;
            let (mut ds, mut dd) = (exact.floor() as u64, 4u64);
            if exact - (ds as f64) < 0.5 {
                dd += 1
            } else {
                ds += 1
            }
            let m = ((u64::from(s) + dd) * ds) >> 23;
            assert_eq!(m, (u64::from(s) * 2 + 9) / 18, "sum {s}");
        }
    }

    #[test]
    fn opencv_mean_is_round_half_up() {
        // The exact kernel's premise, for every window it takes and every reachable sum.
        for win in (3..=FAST_MAX_WIN).step_by(2) {
            let area = win * win;
            let rule = MeanRule::new(win);
            for s in 0..=255 * area {
                let m = (2 * s + area) / (2 * area);
                assert_eq!(rule.mean(s), m as i32, "window {win}, sum {s}");
            }
        }
    }

    #[test]
    fn doubling_levels_stay_in_16_bits() {
        for win in (3..=FAST_MAX_WIN as usize).step_by(2) {
            for narrow in [false, true] {
                let m = max_level(win, narrow);
                assert!(m.is_power_of_two() && m <= win, "window {win}");
                if !narrow {
                    assert!(255 * win * m <= 65535, "window {win}");
                }
            }
        }
        assert_eq!(max_level(23, false), 8);
        assert_eq!(max_level(13, true), 8);
    }

    #[test]
    fn fast_test_covers_the_default_windows_in_16_bits_where_it_can() {
        let t = |win| FastTest::new(win, 7).map(|f| f.narrow);
        assert_eq!(t(3), Some(true));
        assert_eq!(t(13), Some(true));
        assert_eq!(t(23), Some(false));
        assert_eq!(t(FAST_MAX_WIN + 2), None);
        assert_eq!(FastTest::new(15, -256).map(|f| f.narrow), Some(false));
    }

    /// The general path (OpenCV's division rules) on the same image.
    fn by_division(src: &GrayImage, win: u32, c: f64) -> GrayImage {
        let (w, h) = src.dimensions();
        let mut dst = GrayImage::new(w, h);
        let out = Output {
            buf: dst.as_mut(),
            stride: w as usize,
            x_off: 0,
            on: 255,
        };
        run_division(
            src,
            effective_window(win),
            integer_delta(c),
            out,
            1,
            &mut ThresholdScratch::new(),
        );
        dst
    }

    #[test]
    fn exact_kernel_equals_opencv_division_for_every_window_it_takes() {
        let img = noise(61, 37, 11);
        let mut smooth = img.clone();
        for (x, y, p) in smooth.enumerate_pixels_mut() {
            p[0] = ((x * 3 + y * 5) % 256) as u8;
        }
        for win in (3..=FAST_MAX_WIN).step_by(2) {
            for c in [7.0, 0.0, -3.5, 40.0, 300.0, -300.0] {
                for im in [&img, &smooth] {
                    let mut dst = GrayImage::new(0, 0);
                    adaptive_threshold_mean_inv(im, win, c, &mut dst);
                    assert!(dst == by_division(im, win, c), "window {win}, c {c}");
                }
            }
        }
    }

    #[test]
    fn the_public_threshold_is_the_same_in_a_pool_of_one() {
        let img = noise(203, 151, 5);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        for win in [3, 13, 23] {
            let mut one = GrayImage::new(0, 0);
            pool.install(|| adaptive_threshold_mean_inv(&img, win, 7.0, &mut one));
            let mut many = GrayImage::new(0, 0);
            adaptive_threshold_mean_inv(&img, win, 7.0, &mut many);
            assert!(one == many, "window {win}");
            assert!(one == reference(&img, win, 7.0), "window {win}");
        }
    }

    /// The threshold of `img` in `bands` row bands, as the detector writes it (padded rows).
    fn in_bands(img: &GrayImage, win: u32, c: f64, bands: usize) -> Vec<u8> {
        let (w, h) = (img.width() as usize, img.height() as usize);
        let mut rows = vec![0u8; (w + 2) * h];
        let mut scratch = ThresholdScratch::new();
        adaptive_threshold_into(img, win, c, &mut rows, w + 2, 1, 1, bands, &mut scratch);
        rows
    }

    #[test]
    fn every_band_count_equals_one_band_in_pools_of_2_and_4() {
        // The exact kernel (16- and 32-bit lanes) and the division path (a window or a
        // constant the exact kernel does not take), on a small and a large image, with more
        // bands than rows too.
        for threads in [2, 4] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            for (img, seed) in [(noise(203, 151, 5), 5), (noise(700, 400, 9), 9)] {
                let h = img.height() as usize;
                for (win, c) in [(3, 7.0), (23, 7.0), (131, 7.0), (13, 2.5)] {
                    let one = in_bands(&img, win, c, 1);
                    for bands in [2, 3, 8, 16, h, h + 5] {
                        let banded = pool.install(|| in_bands(&img, win, c, bands));
                        assert!(
                            banded == one,
                            "image {seed}, window {win}, c {c}, {bands} bands, {threads} threads"
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn empty_and_tiny_images_do_not_panic() {
        let mut dst = GrayImage::new(3, 3);
        adaptive_threshold_mean_inv(&GrayImage::new(0, 0), 3, 7.0, &mut dst);
        assert_eq!(dst.dimensions(), (0, 0));
        let one = GrayImage::from_pixel(1, 1, image::Luma([9]));
        adaptive_threshold_mean_inv(&one, 23, 7.0, &mut dst);
        assert_eq!(dst.as_raw(), &vec![0u8]);
    }

    #[test]
    fn huge_windows_are_clamped_not_allocated() {
        let img = noise(9, 7, 3);
        let mut dst = GrayImage::new(0, 0);
        adaptive_threshold_mean_inv(&img, u32::MAX, 7.0, &mut dst);
        assert_eq!(dst.dimensions(), (9, 7));
        assert_eq!(effective_window(u32::MAX), MAX_THRESHOLD_WINDOW);
        assert_eq!(effective_window(4), 5);
        assert_eq!(effective_window(0), 3);
    }

    #[test]
    fn uniform_images_are_background_and_negative_c_marks_everything() {
        for v in [0u8, 255] {
            let img = GrayImage::from_pixel(17, 9, image::Luma([v]));
            let mut dst = GrayImage::new(0, 0);
            adaptive_threshold_mean_inv(&img, 13, 7.0, &mut dst);
            assert!(dst.pixels().all(|p| p[0] == 0));
            adaptive_threshold_mean_inv(&img, 13, -0.5, &mut dst);
            assert!(dst.pixels().all(|p| p[0] == 255), "src ≤ mean + 1");
            adaptive_threshold_mean_inv(&img, 13, f64::NAN, &mut dst);
            assert!(dst.pixels().all(|p| p[0] == 0));
        }
    }

    #[test]
    fn dark_square_on_white_is_marked_at_its_border() {
        let mut img = GrayImage::from_pixel(40, 40, image::Luma([200]));
        for y in 10..30 {
            for x in 10..30 {
                img.put_pixel(x, y, image::Luma([20]));
            }
        }
        let mut dst = GrayImage::new(0, 0);
        adaptive_threshold_mean_inv(&img, 7, 7.0, &mut dst);
        assert_eq!(dst.get_pixel(10, 20)[0], 255);
        assert_eq!(dst.get_pixel(20, 20)[0], 0);
        assert_eq!(dst.get_pixel(5, 5)[0], 0);
        assert_eq!(dst, reference(&img, 7, 7.0));
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn strided_output_equals_the_image_output(
            w in 1u32..30, h in 1u32..20, win in 3u32..25, bands in 1usize..8, seed in any::<u64>()
        ) {
            let img = noise(w, h, seed);
            let mut dst = GrayImage::new(0, 0);
            adaptive_threshold_mean_inv(&img, win, 7.0, &mut dst);
            let stride = w as usize + 2;
            let mut rows = vec![9u8; stride * h as usize];
            adaptive_threshold_into(&img, win, 7.0, &mut rows, stride, 1, 1, bands, &mut ThresholdScratch::new());
            for (y, row) in rows.chunks_exact(stride).enumerate() {
                prop_assert_eq!(row[0], 9);
                prop_assert_eq!(row[stride - 1], 9);
                for x in 0..w as usize {
                    prop_assert_eq!(row[x + 1] * 255, dst.get_pixel(x as u32, y as u32)[0]);
                }
            }
        }

        #[test]
        fn banded_running_sums_equal_the_direct_box_mean(
            w in 1u32..40, h in 1u32..40, win in 0u32..30, c in -10.0f64..20.0,
            bands in 1usize..12, seed in any::<u64>()
        ) {
            let img = noise(w, h, seed);
            let mut dst = GrayImage::new(0, 0);
            let mut scratch = ThresholdScratch::new();
            adaptive_threshold_mean_inv_with(&img, win, c, &mut dst, &mut scratch);
            let want = reference(&img, win, c);
            prop_assert_eq!(&dst, &want);
            let banded = in_bands(&img, win, c, bands);
            for (y, row) in banded.chunks_exact(w as usize + 2).enumerate() {
                for x in 0..w as usize {
                    prop_assert_eq!(row[x + 1] * 255, want.get_pixel(x as u32, y as u32)[0]);
                }
            }
        }
    }
}
