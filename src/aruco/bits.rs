//! Reading a candidate's cells, bit-exact with OpenCV 4.14's `_extractCellPixelRatio`,
//! `_getBorderErrors` and the inverted-marker branch of `_identifyOneCandidate`.
//!
//! 1. `getPerspectiveTransform` (8×8 LU with partial pivoting, in `f64`) maps the 4 corners to
//!    the **centres** of the outer pixels of an `S = (n + 2b)·c` canonical image.
//! 2. `warpPerspective(INTER_NEAREST, BORDER_CONSTANT = 0)`: the matrix is inverted with the
//!    closed-form 3×3 inverse, every canonical pixel is mapped in `f64` (OpenCV's 32-pixel block
//!    bookkeeping included, since it changes the rounding) and rounded half-to-even.
//! 3. Uniform content (population std-dev of the inner region below `minOtsuStdDev`) gives all
//!    cells white (mean > 127) or black; otherwise Otsu over the whole canonical image.
//! 4. Each cell's white ratio is counted inside the cell minus `int(margin·c)` pixels per side,
//!    as an `f32` division.
//! 5. A border cell is an error when its ratio is > `validBitIdThreshold` (an inverted-marker
//!    error when it is < `1 − validBitIdThreshold`, in `f32`).

use super::dictionary::{Dictionary, Identified};
use super::params::DetectorParameters;
use image::GrayImage;
use nalgebra::Point2;

/// How cells are read: the geometry of the canonical image and the thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CellReader {
    /// Data cells per side (the dictionary's marker size).
    pub marker_size: usize,
    /// Black border width in cells (`markerBorderBits`, ≥ 1).
    pub border_bits: usize,
    /// Canonical pixels per cell (`perspectiveRemovePixelPerCell`, ≥ 1).
    pub cell_size: usize,
    /// Fraction of a cell ignored on each side (`perspectiveRemoveIgnoredMarginPerCell`).
    pub margin_rate: f64,
    /// Below this std-dev the canonical image is taken as uniform (grey levels).
    pub min_otsu_std_dev: f64,
}

impl CellReader {
    /// The reader for a dictionary's marker size and the detector parameters.
    pub fn new(marker_size: usize, params: &DetectorParameters) -> Self {
        Self {
            marker_size,
            border_bits: params.marker_border_bits.max(1) as usize,
            cell_size: params.perspective_remove_pixel_per_cell.max(1) as usize,
            margin_rate: params.perspective_remove_ignored_margin_per_cell,
            min_otsu_std_dev: params.min_otsu_std_dev,
        }
    }

    /// Cells per side including the border.
    pub fn cells_per_side(&self) -> usize {
        self.marker_size + 2 * self.border_bits
    }

    /// Side of the canonical image, pixels.
    pub fn canonical_side(&self) -> usize {
        self.cells_per_side() * self.cell_size
    }
}

/// Reusable buffers for reading one candidate.
#[derive(Debug, Clone, Default)]
pub struct BitsScratch {
    /// The canonical image (grey, then binarised), row-major, `S×S`.
    pub canonical: Vec<u8>,
    /// White ratio per cell, row-major, `(n+2b)²`, border included.
    pub ratios: Vec<f32>,
}

/// What decoding one candidate found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Decoded {
    /// Id, stored rotation and Hamming distance from the dictionary.
    pub identified: Identified,
    /// True when read as a white-on-black marker.
    pub inverted: bool,
}

/// OpenCV's `getPerspectiveTransform(src, dst)` (DECOMP_LU): the homography (row-major, `h[8]`
/// = 1) mapping `src[i]` to `dst[i]`. A singular system gives OpenCV's zero matrix with `h[8]` = 1.
pub fn perspective_transform(src: &[Point2<f32>; 4], dst: &[Point2<f32>; 4]) -> [f64; 9] {
    let mut a = [[0.0f64; 8]; 8];
    let mut b = [0.0f64; 8];
    for i in 0..4 {
        let (sx, sy) = (f64::from(src[i].x), f64::from(src[i].y));
        let (dx, dy) = (f64::from(dst[i].x), f64::from(dst[i].y));
        a[i][0] = sx;
        a[i + 4][3] = sx;
        a[i][1] = sy;
        a[i + 4][4] = sy;
        a[i][2] = 1.0;
        a[i + 4][5] = 1.0;
        a[i][6] = -sx * dx;
        a[i][7] = -sy * dx;
        a[i + 4][6] = -sx * dy;
        a[i + 4][7] = -sy * dy;
        b[i] = dx;
        b[i + 4] = dy;
    }
    let mut h = [0.0; 9];
    if lu_solve(&mut a, &mut b) {
        h[..8].copy_from_slice(&b);
    }
    h[8] = 1.0;
    h
}

/// OpenCV's `LUImpl` on an 8×8 system: Gaussian elimination with partial pivoting (first
/// largest |pivot|), singular below `100·DBL_EPSILON`, back substitution dividing by the
/// pivot. Leaves the solution in `b`.
fn lu_solve(a: &mut [[f64; 8]; 8], b: &mut [f64; 8]) -> bool {
    const M: usize = 8;
    let eps = f64::EPSILON * 100.0;
    for i in 0..M {
        let mut k = i;
        for j in i + 1..M {
            if a[j][i].abs() > a[k][i].abs() {
                k = j;
            }
        }
        if a[k][i].abs() < eps {
            return false;
        }
        if k != i {
            a.swap(i, k);
            b.swap(i, k);
        }
        let d = -1.0 / a[i][i];
        for j in i + 1..M {
            let alpha = a[j][i] * d;
            let pivot_row = a[i];
            for (x, &y) in a[j].iter_mut().zip(&pivot_row).skip(i + 1) {
                *x += alpha * y;
            }
            b[j] += alpha * b[i];
        }
    }
    for i in (0..M).rev() {
        let mut s = b[i];
        for k in i + 1..M {
            s -= a[i][k] * b[k];
        }
        b[i] = s / a[i][i];
    }
    true
}

/// OpenCV's `invert(M, DECOMP_LU)` for a 3×3 `f64` matrix: the closed-form adjugate over the
/// determinant; a zero determinant gives the zero matrix (what `warpPerspective` then uses).
pub fn invert3(m: &[f64; 9]) -> [f64; 9] {
    let s = |r: usize, c: usize| m[r * 3 + c];
    let det = s(0, 0) * (s(1, 1) * s(2, 2) - s(1, 2) * s(2, 1))
        - s(0, 1) * (s(1, 0) * s(2, 2) - s(1, 2) * s(2, 0))
        + s(0, 2) * (s(1, 0) * s(2, 1) - s(1, 1) * s(2, 0));
    if det == 0.0 || !det.is_finite() {
        return [0.0; 9];
    }
    let d = 1.0 / det;
    [
        (s(1, 1) * s(2, 2) - s(1, 2) * s(2, 1)) * d,
        (s(0, 2) * s(2, 1) - s(0, 1) * s(2, 2)) * d,
        (s(0, 1) * s(1, 2) - s(0, 2) * s(1, 1)) * d,
        (s(1, 2) * s(2, 0) - s(1, 0) * s(2, 2)) * d,
        (s(0, 0) * s(2, 2) - s(0, 2) * s(2, 0)) * d,
        (s(0, 2) * s(1, 0) - s(0, 0) * s(1, 2)) * d,
        (s(1, 0) * s(2, 1) - s(1, 1) * s(2, 0)) * d,
        (s(0, 1) * s(2, 0) - s(0, 0) * s(2, 1)) * d,
        (s(0, 0) * s(1, 1) - s(0, 1) * s(1, 0)) * d,
    ]
}

/// `saturate_cast<short>(cvRound(clamp(v, INT_MIN, INT_MAX)))`, NaN going to `INT_MAX` as
/// OpenCV's `std::min`/`std::max` order does.
#[inline]
fn round_coordinate(v: f64) -> i32 {
    let clamped = if v.is_nan() {
        f64::from(i32::MAX)
    } else {
        v.clamp(f64::from(i32::MIN), f64::from(i32::MAX))
    };
    (round_half_even(clamped) as i64).clamp(i64::from(i16::MIN), i64::from(i16::MAX)) as i32
}

/// Round half to even without a libm call: adding and removing 1.5·2⁵² rounds in the FPU's
/// default mode (to nearest, ties to even) for |v| < 2⁵¹; larger values are integers already.
#[inline]
fn round_half_even(v: f64) -> f64 {
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    if v.abs() < 2_251_799_813_685_248.0 {
        (v + MAGIC) - MAGIC
    } else {
        v
    }
}

/// OpenCV's `warpPerspective(src, dst, M, S×S, INTER_NEAREST, BORDER_CONSTANT, 0)` with the
/// forward matrix `m` (canonical = M · image). `out` receives `side²` pixels.
///
/// With AVX2 four pixels are mapped at once: the same `f64` operations in the same order
/// (no fused multiply-add), so the result is identical to the scalar path.
pub fn warp_nearest(gray: &GrayImage, m: &[f64; 9], side: usize, out: &mut Vec<u8>) {
    #[cfg(target_arch = "x86_64")]
    {
        // The vector path computes `y·w + x` in `i32`.
        let small = (gray.width() as u64) * (gray.height() as u64) < (1u64 << 31);
        if small && crate::simd::level() >= crate::simd::CpuLevel::Avx2Fma {
            // SAFETY: AVX2 is available (level checked above).
            warp_blocks(gray, m, side, out, |a, o| unsafe { warp_row_avx2(a, o) });
            return;
        }
    }
    warp_blocks(gray, m, side, out, warp_row_scalar);
}

/// One row segment of a warp block: the mapped origin and the matrix terms along x.
struct RowArgs<'a> {
    src: &'a [u8],
    width: i32,
    height: i32,
    /// Numerators and denominator at the segment's first pixel.
    x0: f64,
    y0: f64,
    w0: f64,
    /// Their steps per pixel along x (`inv[0]`, `inv[3]`, `inv[6]`).
    dx: f64,
    dy: f64,
    dw: f64,
}

/// OpenCV's block walk of `warpPerspective`: the x origin of a block enters the arithmetic,
/// so the blocks are reproduced; `row` maps one row segment.
#[inline(always)]
fn warp_blocks(
    gray: &GrayImage,
    m: &[f64; 9],
    side: usize,
    out: &mut Vec<u8>,
    mut row: impl FnMut(&RowArgs<'_>, &mut [u8]),
) {
    const BLOCK: usize = 32;
    let inv = invert3(m);
    out.clear();
    out.resize(side * side, 0);
    if side == 0 {
        return;
    }
    let mut args = RowArgs {
        src: gray.as_raw(),
        width: gray.width() as i32,
        height: gray.height() as i32,
        x0: 0.0,
        y0: 0.0,
        w0: 0.0,
        dx: inv[0],
        dy: inv[3],
        dw: inv[6],
    };
    let bh0 = (BLOCK / 2).min(side);
    let bw0 = (BLOCK * BLOCK / bh0).min(side);
    let bh0 = (BLOCK * BLOCK / bw0).min(side);
    let mut y = 0;
    while y < side {
        let bh = bh0.min(side - y);
        let mut x = 0;
        while x < side {
            let bw = bw0.min(side - x);
            for y1 in 0..bh {
                let yy = (y + y1) as f64;
                let xf = x as f64;
                args.x0 = inv[0] * xf + inv[1] * yy + inv[2];
                args.y0 = inv[3] * xf + inv[4] * yy + inv[5];
                args.w0 = inv[6] * xf + inv[7] * yy + inv[8];
                let start = (y + y1) * side + x;
                row(&args, &mut out[start..start + bw]);
            }
            x += bw;
        }
        y += bh;
    }
}

/// One pixel of a row segment, `x1` pixels from its start (OpenCV's per-pixel formula).
#[inline(always)]
fn warp_pixel(a: &RowArgs<'_>, x1: usize) -> u8 {
    let x1f = x1 as f64;
    let ww = a.w0 + a.dw * x1f;
    let ww = if ww != 0.0 { 1.0 / ww } else { 0.0 };
    let sx = round_coordinate((a.x0 + a.dx * x1f) * ww);
    let sy = round_coordinate((a.y0 + a.dy * x1f) * ww);
    if sx >= 0 && sx < a.width && sy >= 0 && sy < a.height {
        a.src[sy as usize * a.width as usize + sx as usize]
    } else {
        0
    }
}

fn warp_row_scalar(a: &RowArgs<'_>, out: &mut [u8]) {
    for (x1, px) in out.iter_mut().enumerate() {
        *px = warp_pixel(a, x1);
    }
}

/// [`warp_row_scalar`] four pixels at a time. Per lane the same IEEE operations: `w0 + dw·x1`,
/// `1/w` (0 where w = 0, NaN kept), `(x0 + dx·x1)·w`; then the clamp to the `i16` range, which
/// equals OpenCV's clamp to `int`, `cvRound` and `saturate_cast<short>` because rounding is
/// monotone (`minpd` returns its second operand for NaN, giving `i16::MAX` as OpenCV's
/// `std::min(INT_MAX, NaN)` does), and `cvtpd2dq` rounds half to even.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn warp_row_avx2(a: &RowArgs<'_>, out: &mut [u8]) {
    use std::arch::x86_64::*;
    let n4 = out.len() / 4 * 4;
    let lanes = _mm256_set_pd(3.0, 2.0, 1.0, 0.0);
    let (zero, one) = (_mm256_setzero_pd(), _mm256_set1_pd(1.0));
    let (lo, hi) = (
        _mm256_set1_pd(f64::from(i16::MIN)),
        _mm256_set1_pd(f64::from(i16::MAX)),
    );
    let (dx, dy, dw) = (
        _mm256_set1_pd(a.dx),
        _mm256_set1_pd(a.dy),
        _mm256_set1_pd(a.dw),
    );
    let (x0, y0, w0) = (
        _mm256_set1_pd(a.x0),
        _mm256_set1_pd(a.y0),
        _mm256_set1_pd(a.w0),
    );
    let (wv, hv) = (_mm_set1_epi32(a.width), _mm_set1_epi32(a.height));
    let minus1 = _mm_set1_epi32(-1);
    let three = _mm_set1_epi32(3);
    let zero_i = _mm_setzero_si128();
    // Byte 3 of each 32-bit lane into bytes 0..4.
    let pick = _mm_setr_epi8(3, 7, 11, 15, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
    let base = a.src.as_ptr().wrapping_sub(3).cast::<i32>();
    let mut x1 = 0;
    while x1 < n4 {
        let xv = _mm256_add_pd(_mm256_set1_pd(x1 as f64), lanes);
        let ww = _mm256_add_pd(w0, _mm256_mul_pd(dw, xv));
        let nz = _mm256_cmp_pd::<_CMP_NEQ_UQ>(ww, zero);
        let r = _mm256_and_pd(_mm256_div_pd(one, ww), nz);
        let fx = _mm256_mul_pd(_mm256_add_pd(x0, _mm256_mul_pd(dx, xv)), r);
        let fy = _mm256_mul_pd(_mm256_add_pd(y0, _mm256_mul_pd(dy, xv)), r);
        let sx = _mm256_cvtpd_epi32(_mm256_max_pd(_mm256_min_pd(fx, hi), lo));
        let sy = _mm256_cvtpd_epi32(_mm256_max_pd(_mm256_min_pd(fy, hi), lo));
        let inside = _mm_and_si128(
            _mm_and_si128(_mm_cmpgt_epi32(sx, minus1), _mm_cmpgt_epi32(wv, sx)),
            _mm_and_si128(_mm_cmpgt_epi32(sy, minus1), _mm_cmpgt_epi32(hv, sy)),
        );
        let k = _mm_add_epi32(_mm_mullo_epi32(sy, wv), sx);
        // The gather reads the 4 bytes ending at each pixel, so pixels 0 to 2 of the image
        // (rarely sampled) take the scalar formula.
        let low = _mm_and_si128(inside, _mm_cmpgt_epi32(three, k));
        if _mm_movemask_epi8(low) != 0 {
            warp_pixels_cold(a, x1, &mut out[x1..x1 + 4]);
        } else {
            // SAFETY: only inside lanes are read (mask), where 3 ≤ k < width·height, so bytes
            // k − 3 ..= k of `src` are read.
            let words = unsafe { _mm_mask_i32gather_epi32::<1>(zero_i, base, k, inside) };
            let bytes = _mm_cvtsi128_si32(_mm_shuffle_epi8(words, pick)) as u32;
            out[x1..x1 + 4].copy_from_slice(&bytes.to_le_bytes());
        }
        x1 += 4;
    }
    warp_pixels_cold(a, n4, &mut out[n4..]);
}

/// The scalar formula for the pixels `first..` of a row segment, out of the vector loop.
#[cold]
#[inline(never)]
fn warp_pixels_cold(a: &RowArgs<'_>, first: usize, out: &mut [u8]) {
    for (l, px) in out.iter_mut().enumerate() {
        *px = warp_pixel(a, first + l);
    }
}

/// The canonical image of a candidate (before binarisation), as the detector computes it.
pub fn canonical_image(
    gray: &GrayImage,
    corners: &[Point2<f32>; 4],
    side: usize,
    out: &mut Vec<u8>,
) {
    let last = side.saturating_sub(1) as f32;
    let dst = [
        Point2::new(0.0, 0.0),
        Point2::new(last, 0.0),
        Point2::new(last, last),
        Point2::new(0.0, last),
    ];
    let m = perspective_transform(corners, &dst);
    warp_nearest(gray, &m, side, out);
}

/// OpenCV's Otsu threshold (`getThreshVal_Otsu_8u`): the first level maximising the
/// between-class variance, bins whose class weight is within `FLT_EPSILON` of 0 or 1 skipped.
pub fn otsu_threshold(pixels: &[u8]) -> u8 {
    let mut hist = [0u32; 256];
    for &p in pixels {
        hist[p as usize] += 1;
    }
    otsu_from_histogram(&hist, pixels.len())
}

/// [`otsu_threshold`] from the histogram of `n` pixels. Only the bins from the lowest to the
/// highest non-empty one are visited: below, the class weight stays exactly 0 (skipped, state
/// unchanged); from the highest on, it is 1 within far less than `FLT_EPSILON` (skipped, and
/// the state is never read again). The result is the full loop's.
fn otsu_from_histogram(hist: &[u32; 256], n: usize) -> u8 {
    if n == 0 {
        return 0;
    }
    let scale = 1.0 / n as f64;
    // Σ i·hᵢ is an exact integer in f64 as well, whatever the order.
    let total: u64 = hist
        .iter()
        .enumerate()
        .map(|(i, &c)| i as u64 * u64::from(c))
        .sum();
    let mu = total as f64 * scale;
    let lo = hist.iter().position(|&c| c != 0).unwrap_or(0);
    let hi = hist.iter().rposition(|&c| c != 0).unwrap_or(0);
    let (mut mu1, mut q1) = (0.0f64, 0.0f64);
    let (mut max_sigma, mut max_val) = (0.0f64, 0u8);
    let eps = f64::from(f32::EPSILON);
    for (i, &c) in hist.iter().enumerate().take(hi + 1).skip(lo) {
        let p_i = f64::from(c) * scale;
        mu1 *= q1;
        q1 += p_i;
        let q2 = 1.0 - q1;
        if q1.min(q2) < eps || q1.max(q2) > 1.0 - eps {
            continue;
        }
        mu1 = (mu1 + i as f64 * p_i) / q1;
        let mu2 = (mu - q1 * mu1) / q2;
        let sigma = q1 * q2 * (mu1 - mu2) * (mu1 - mu2);
        if sigma > max_sigma {
            max_sigma = sigma;
            max_val = i as u8;
        }
    }
    max_val
}

/// OpenCV's `meanStdDev` of the square `[lo, hi)²` of a `side`-wide image: (mean, population
/// std-dev), computed as `sum·(1/n)` and `sqrt(max(sqsum·(1/n) − mean², 0))`. The sums are
/// exact integers, so the order of summation does not matter.
fn mean_std_dev(img: &[u8], side: usize, lo: usize, hi: usize) -> (f64, f64) {
    let (mut sum, mut sq) = (0u64, 0u64);
    for r in lo..hi {
        let row = &img[r * side + lo..r * side + hi];
        // At most 1024 pixels of 255² per row: u32 does not overflow.
        sum += u64::from(row.iter().map(|&p| u32::from(p)).sum::<u32>());
        sq += u64::from(
            row.iter()
                .map(|&p| u32::from(p) * u32::from(p))
                .sum::<u32>(),
        );
    }
    let n = (hi.saturating_sub(lo)) * (hi.saturating_sub(lo));
    let scale = if n > 0 { 1.0 / n as f64 } else { 0.0 };
    let mean = sum as f64 * scale;
    let var = (sq as f64 * scale - mean * mean).max(0.0);
    (mean, var.sqrt())
}

/// Widest canonical image whose rows fit one `u64` bit mask (the fast cell count).
const MASK_SIDE: usize = 64;

/// Bit `x` of row `r` set when canonical pixel `(x, r)` is above `t` (white after Otsu).
fn row_masks(img: &[u8], side: usize, t: u8, masks: &mut [u64]) {
    for (mask, row) in masks.iter_mut().zip(img.chunks_exact(side)) {
        let mut bits = 0u64;
        let mut x = 0;
        #[cfg(target_arch = "x86_64")]
        {
            use std::arch::x86_64::*;
            // SSE2 is part of x86_64: unsigned p > t as a signed compare of p ^ 0x80.
            // SAFETY: the loads read 16 bytes inside `row` (x + 16 ≤ side).
            unsafe {
                let bias = _mm_set1_epi8(i8::MIN);
                let tv = _mm_set1_epi8((t ^ 0x80) as i8);
                while x + 16 <= side {
                    let p = _mm_loadu_si128(row.as_ptr().add(x).cast());
                    let gt = _mm_cmpgt_epi8(_mm_xor_si128(p, bias), tv);
                    bits |= u64::from(_mm_movemask_epi8(gt) as u16) << x;
                    x += 16;
                }
            }
        }
        for (i, &p) in row.iter().enumerate().skip(x) {
            bits |= u64::from(p > t) << i;
        }
        *mask = bits;
    }
}

/// White pixels per cell from the row masks: cell `(x, y)` counts rows `y·c + margin ..` and
/// columns `x·c + margin ..`, `inner` of each.
#[inline(always)]
fn count_cells(
    masks: &[u64],
    cells: usize,
    c: usize,
    margin: usize,
    inner: usize,
    out: &mut [f32],
) {
    let keep = if inner >= 64 {
        u64::MAX
    } else {
        (1u64 << inner) - 1
    };
    let total = (inner * inner) as f32;
    for (y, out_row) in out.chunks_exact_mut(cells).enumerate() {
        let rows = &masks[y * c + margin..y * c + margin + inner];
        for (x, r) in out_row.iter_mut().enumerate() {
            let shift = x * c + margin;
            let white: u32 = rows
                .iter()
                .map(|&m| ((m >> shift) & keep).count_ones())
                .sum();
            *r = white as f32 / total;
        }
    }
}

crate::simd::twin! {
    Ssse3Popcnt =>
    /// [`count_cells`], compiled with POPCNT when the CPU has it.
    fn count_cells_any(
        masks: &[u64],
        cells: usize,
        c: usize,
        margin: usize,
        inner: usize,
        out: &mut [f32],
    ) {
        count_cells(masks, cells, c, margin, inner, out)
    }
}

/// The white ratio of every cell (border included, row-major) of the candidate, OpenCV's
/// `_extractCellPixelRatio` on the Otsu-binarised canonical image. Leaves the grey canonical
/// image in `scratch.canonical`.
pub fn cell_ratios<'a>(
    gray: &GrayImage,
    corners: &[Point2<f32>; 4],
    reader: &CellReader,
    scratch: &'a mut BitsScratch,
) -> &'a [f32] {
    let cells = reader.cells_per_side();
    let c = reader.cell_size;
    let side = reader.canonical_side();
    canonical_image(gray, corners, side, &mut scratch.canonical);
    scratch.ratios.clear();
    scratch.ratios.resize(cells * cells, 0.0);
    let img = &scratch.canonical;
    let (mean, std) = mean_std_dev(img, side, c / 2, side - c / 2);
    if std < reader.min_otsu_std_dev {
        let v = if mean > 127.0 { 1.0 } else { 0.0 };
        scratch.ratios.iter_mut().for_each(|r| *r = v);
        return &scratch.ratios;
    }
    let t = otsu_threshold(img);
    let margin = (reader.margin_rate * c as f64) as i64;
    let inner = c as i64 - 2 * margin;
    if inner <= 0 {
        // OpenCV's empty Rect: countNonZero 0 / total 0 = NaN in float.
        scratch.ratios.iter_mut().for_each(|r| *r = f32::NAN);
        return &scratch.ratios;
    }
    let (margin, inner) = (margin as usize, inner as usize);
    if side <= MASK_SIDE {
        let mut masks = [0u64; MASK_SIDE];
        row_masks(img, side, t, &mut masks[..side]);
        let masks = &masks[..side];
        count_cells_any(masks, cells, c, margin, inner, &mut scratch.ratios);
        return &scratch.ratios;
    }
    let total = (inner * inner) as f32;
    for y in 0..cells {
        for x in 0..cells {
            let (x0, y0) = (x * c + margin, y * c + margin);
            let mut white = 0u32;
            for r in y0..y0 + inner {
                white += img[r * side + x0..r * side + x0 + inner]
                    .iter()
                    .filter(|&&p| p > t)
                    .count() as u32;
            }
            scratch.ratios[y * cells + x] = white as f32 / total;
        }
    }
    &scratch.ratios
}

/// OpenCV's `_getBorderErrors`: (border cells with ratio > `threshold`, border cells with ratio
/// < `1 − threshold`), the second counting errors of a white-on-black marker.
pub fn border_errors(ratios: &[f32], reader: &CellReader, threshold: f32) -> (u32, u32) {
    let n = reader.cells_per_side();
    let b = reader.border_bits;
    let inv = 1.0f32 - threshold;
    let (mut err, mut inv_err) = (0u32, 0u32);
    let mut count = |r: f32| {
        if r > threshold {
            err += 1;
        }
        if r < inv {
            inv_err += 1;
        }
    };
    for y in 0..n {
        for k in 0..b {
            count(ratios[y * n + k]);
            count(ratios[y * n + n - 1 - k]);
        }
    }
    for x in b..n.saturating_sub(b) {
        for k in 0..b {
            count(ratios[k * n + x]);
            count(ratios[(n - 1 - k) * n + x]);
        }
    }
    (err, inv_err)
}

/// OpenCV's `_identifyOneCandidate` for the classic detector: reads the cells, checks the
/// border (and the inverted reading when `params.detect_inverted_marker`), identifies the inner
/// cells with [`Dictionary::identify_ratios`]. `None` means "not a marker".
pub fn decode_candidate(
    gray: &GrayImage,
    corners: &[Point2<f32>; 4],
    dictionary: &Dictionary,
    params: &DetectorParameters,
    scratch: &mut BitsScratch,
) -> Option<Decoded> {
    let reader = CellReader::new(dictionary.marker_size(), params);
    cell_ratios(gray, corners, &reader, scratch);
    let n = dictionary.marker_size();
    let max_border = (((n * n) as f64) * params.max_erroneous_bits_in_border_rate) as i64;
    let threshold = params.valid_bit_id_threshold;
    let (mut errors, inv_errors) = border_errors(&scratch.ratios, &reader, threshold);
    let mut inverted = false;
    if params.detect_inverted_marker && inv_errors < errors {
        errors = inv_errors;
        scratch.ratios.iter_mut().for_each(|r| *r = 1.0f32 - *r);
        inverted = true;
    }
    if i64::from(errors) > max_border {
        return None;
    }
    let cells = reader.cells_per_side();
    let b = reader.border_bits;
    let mut inner = [0.0f32; 64];
    for r in 0..n {
        for c in 0..n {
            inner[r * n + c] = scratch.ratios[(r + b) * cells + c + b];
        }
    }
    dictionary
        .identify_ratios(&inner[..n * n], params.error_correction_rate, threshold)
        .map(|identified| Decoded {
            identified,
            inverted,
        })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn homography_maps_corners_to_targets() {
        let src = [
            Point2::new(10.0f32, 12.0),
            Point2::new(50.0, 8.0),
            Point2::new(55.0, 60.0),
            Point2::new(5.0, 50.0),
        ];
        let dst = [
            Point2::new(0.0f32, 0.0),
            Point2::new(23.0, 0.0),
            Point2::new(23.0, 23.0),
            Point2::new(0.0, 23.0),
        ];
        let h = perspective_transform(&src, &dst);
        for (s, d) in src.iter().zip(&dst) {
            let (x, y) = (f64::from(s.x), f64::from(s.y));
            let w = h[6] * x + h[7] * y + h[8];
            let u = (h[0] * x + h[1] * y + h[2]) / w;
            let v = (h[3] * x + h[4] * y + h[5]) / w;
            assert!((u - f64::from(d.x)).abs() < 1e-9 && (v - f64::from(d.y)).abs() < 1e-9);
        }
        let inv = invert3(&h);
        let mut prod = [0.0; 9];
        for r in 0..3 {
            for c in 0..3 {
                prod[r * 3 + c] = (0..3).map(|k| h[r * 3 + k] * inv[k * 3 + c]).sum();
            }
        }
        for (i, p) in prod.iter().enumerate() {
            let expected = if i % 4 == 0 { 1.0 } else { 0.0 };
            assert!((p - expected).abs() < 1e-9, "{prod:?}");
        }
    }

    #[test]
    fn degenerate_corners_give_zero_matrix() {
        let p = Point2::new(3.0f32, 3.0);
        let h = perspective_transform(&[p; 4], &[p; 4]);
        assert_eq!(h, [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0]);
        let gray = GrayImage::from_pixel(4, 4, image::Luma([9]));
        let mut out = Vec::new();
        warp_nearest(&gray, &h, 6, &mut out);
        // Zero inverse: every pixel maps to (0, 0).
        assert!(out.iter().all(|&v| v == 9));
    }

    #[test]
    fn nasty_corners_and_images_never_panic() {
        let d = Dictionary::predefined("4x4_50").unwrap();
        let params = DetectorParameters::default();
        let mut scratch = BitsScratch::default();
        let images = [
            GrayImage::new(0, 0),
            GrayImage::new(1, 1),
            GrayImage::from_pixel(50, 40, image::Luma([0])),
            GrayImage::from_pixel(50, 40, image::Luma([255])),
            GrayImage::from_fn(50, 40, |x, y| {
                image::Luma([((x * 7919 + y * 104729) % 251) as u8])
            }),
        ];
        let p = |x: f32, y: f32| Point2::new(x, y);
        let quads = [
            [p(1.0, 1.0), p(30.0, 2.0), p(31.0, 30.0), p(2.0, 29.0)],
            [p(f32::NAN, 0.0), p(1.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)],
            [
                p(-1e30, 0.0),
                p(1e30, 0.0),
                p(1e30, 1e30),
                p(0.0, f32::INFINITY),
            ],
            [p(5.0, 5.0); 4],
        ];
        for img in &images {
            for q in &quads {
                let _ = decode_candidate(img, q, d, &params, &mut scratch);
                assert!(scratch.ratios.iter().all(|r| !r.is_nan()));
            }
        }
    }

    /// Deterministic pseudo-random numbers in [0, 1) (xorshift).
    fn rng(state: &mut u64) -> f32 {
        *state ^= *state << 13;
        *state ^= *state >> 7;
        *state ^= *state << 17;
        (*state >> 40) as f32 / (1u64 << 24) as f32
    }

    fn noise(w: u32, h: u32) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| {
            image::Luma([((x * 7919 + y * 104729 + x * y) % 251) as u8])
        })
    }

    #[test]
    fn vector_warp_equals_scalar_warp() {
        let gray = noise(61, 47);
        let mut state = 0x9e37_79b9_7f4a_7c15u64;
        let (mut fast, mut slow) = (Vec::new(), Vec::new());
        let p = |x: f32, y: f32| Point2::new(x, y);
        let mut quads = vec![
            // Pixels 0 to 2 of the image sampled (the gather's scalar case).
            [p(-0.4, -0.4), p(3.0, 0.0), p(3.0, 3.0), p(0.0, 3.0)],
            [p(f32::NAN, 0.0), p(1.0, 0.0), p(1.0, 1.0), p(0.0, 1.0)],
            [
                p(-1e30, 0.0),
                p(1e30, 0.0),
                p(1e30, 1e30),
                p(0.0, f32::INFINITY),
            ],
            [p(5.0, 5.0); 4],
            [p(0.0, 0.0), p(1e6, 0.0), p(1e6, 1e6), p(0.0, 1e6)],
        ];
        for _ in 0..300 {
            quads.push(std::array::from_fn(|_| {
                p(rng(&mut state) * 90.0 - 15.0, rng(&mut state) * 80.0 - 15.0)
            }));
        }
        for (k, q) in quads.iter().enumerate() {
            let side = [32, 24, 30, 7, 3, 1, 70][k % 7];
            let last = (side - 1) as f32;
            let dst = [p(0.0, 0.0), p(last, 0.0), p(last, last), p(0.0, last)];
            let m = perspective_transform(q, &dst);
            warp_nearest(&gray, &m, side, &mut fast);
            warp_blocks(&gray, &m, side, &mut slow, warp_row_scalar);
            assert_eq!(fast, slow, "quad {k}: {q:?}");
        }
    }

    /// OpenCV's full Otsu loop over all 256 bins, as `getThreshVal_Otsu_8u` runs it.
    fn otsu_full_loop(pixels: &[u8]) -> u8 {
        let mut hist = [0u32; 256];
        for &v in pixels {
            hist[v as usize] += 1;
        }
        let scale = 1.0 / pixels.len() as f64;
        let mut mu = 0.0;
        for (i, &n) in hist.iter().enumerate() {
            mu += i as f64 * f64::from(n);
        }
        mu *= scale;
        let (mut mu1, mut q1, mut max_sigma, mut max_val) = (0.0f64, 0.0f64, 0.0f64, 0u8);
        let eps = f64::from(f32::EPSILON);
        for (i, &n) in hist.iter().enumerate() {
            let p_i = f64::from(n) * scale;
            mu1 *= q1;
            q1 += p_i;
            let q2 = 1.0 - q1;
            if q1.min(q2) < eps || q1.max(q2) > 1.0 - eps {
                continue;
            }
            mu1 = (mu1 + i as f64 * p_i) / q1;
            let mu2 = (mu - q1 * mu1) / q2;
            let sigma = q1 * q2 * (mu1 - mu2) * (mu1 - mu2);
            if sigma > max_sigma {
                max_sigma = sigma;
                max_val = i as u8;
            }
        }
        max_val
    }

    #[test]
    fn otsu_over_the_used_bins_equals_the_full_loop() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for k in 0..2000 {
            let n = 1 + (rng(&mut state) * 1200.0) as usize;
            let (lo, span) = (rng(&mut state) * 256.0, rng(&mut state) * 256.0);
            let levels = 1 + k % 5;
            let px: Vec<u8> = (0..n)
                .map(|_| {
                    let l = (rng(&mut state) * levels as f32).floor() / levels as f32;
                    (lo + span * l + rng(&mut state) * 12.0).min(255.0) as u8
                })
                .collect();
            assert_eq!(otsu_threshold(&px), otsu_full_loop(&px), "case {k}");
        }
    }

    #[test]
    fn mask_cell_counts_equal_pixel_counts() {
        let gray = noise(80, 80);
        let q = [
            Point2::new(3.2f32, 4.1),
            Point2::new(70.0, 6.0),
            Point2::new(75.5, 72.0),
            Point2::new(5.0, 69.0),
        ];
        let mut scratch = BitsScratch::default();
        for (n, cell, margin) in [
            (4, 4, 0.13),
            (6, 4, 0.0),
            (5, 7, 0.3),
            (4, 12, 0.2),
            (6, 9, 0.1),
        ] {
            let reader = CellReader {
                marker_size: n,
                border_bits: 1,
                cell_size: cell,
                margin_rate: margin,
                min_otsu_std_dev: 5.0,
            };
            let got = cell_ratios(&gray, &q, &reader, &mut scratch).to_vec();
            let side = reader.canonical_side();
            let img = &scratch.canonical;
            let t = otsu_threshold(img);
            let m = (margin * cell as f64) as usize;
            let inner = cell - 2 * m;
            let cells = reader.cells_per_side();
            let expected: Vec<f32> = (0..cells * cells)
                .map(|i| {
                    let (x0, y0) = ((i % cells) * cell + m, (i / cells) * cell + m);
                    let white = (y0..y0 + inner)
                        .flat_map(|r| &img[r * side + x0..r * side + x0 + inner])
                        .filter(|&&p| p > t)
                        .count();
                    white as f32 / (inner * inner) as f32
                })
                .collect();
            assert_eq!(got, expected, "n {n} cell {cell} margin {margin}");
        }
    }

    #[test]
    fn otsu_splits_two_levels() {
        let mut px = vec![20u8; 100];
        px.extend(vec![200u8; 50]);
        assert_eq!(otsu_threshold(&px), 20);
        assert_eq!(otsu_threshold(&[7u8; 10]), 0);
        assert_eq!(otsu_threshold(&[]), 0);
    }

    #[test]
    fn rounding_is_half_to_even_and_saturating() {
        assert_eq!(round_coordinate(2.5), 2);
        assert_eq!(round_coordinate(3.5), 4);
        assert_eq!(round_coordinate(-0.5), 0);
        assert_eq!(round_coordinate(f64::NAN), i32::from(i16::MAX));
        assert_eq!(round_coordinate(-1e300), i32::from(i16::MIN));
        for v in [
            0.5,
            1.5,
            -1.5,
            -2.5,
            1e15 + 0.5,
            123.49999999999999,
            -0.49999999999999994,
        ] {
            assert_eq!(round_half_even(v), v.round_ties_even(), "{v}");
        }
    }

    #[test]
    fn border_counts_white_and_black_cells() {
        let reader = CellReader {
            marker_size: 2,
            border_bits: 1,
            cell_size: 4,
            margin_rate: 0.0,
            min_otsu_std_dev: 5.0,
        };
        let mut r = vec![0.0f32; 16];
        r[0] = 1.0; // one white border cell
        r[5] = 1.0; // inner cell, ignored
        r[1] = 0.5; // ambiguous: error for both readings
        assert_eq!(border_errors(&r, &reader, 0.49), (2, 11));
    }
}
