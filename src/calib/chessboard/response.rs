//! Corner candidates: the working image (box-downsampled when large), a saddle response
//! `Ixy² − Ixx·Iyy` of its binomially blurred copy (positive at X-junctions, ≈ 0 on edges,
//! negative on blobs), strict 3×3 maxima above a threshold, and the ring test that tells a
//! chessboard X-corner (point-symmetric, four sectors) from an L-corner or an edge.

use image::GrayImage;
use rayon::prelude::*;

/// Rows per rayon task for the filters: small images run on one task.
const ROWS_PER_TASK: usize = 32;

/// A float image, row-major.
#[derive(Debug, Clone)]
pub struct FloatImage {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// `width * height` grey values (0..255).
    pub data: Vec<f32>,
}

impl FloatImage {
    /// Bilinear sample at `(x, y)` (pixel centres at integers), clamped to the image.
    #[inline(always)]
    pub fn sample(&self, x: f32, y: f32) -> f32 {
        // Inside the image (the usual case) truncation is the floor and no clamp is needed;
        // the result is the same as below.
        if x >= 0.0 && y >= 0.0 {
            let (x0, y0) = (x as i32 as usize, y as i32 as usize);
            if x < i32::MAX as f32
                && y < i32::MAX as f32
                && x0 + 1 < self.width
                && y0 + 1 < self.height
            {
                let (ax, ay) = (x - x0 as f32, y - y0 as f32);
                let i = y0 * self.width + x0;
                let (t, b) = (
                    &self.data[i..i + 2],
                    &self.data[i + self.width..i + self.width + 2],
                );
                let top = t[0] * (1.0 - ax) + t[1] * ax;
                let bottom = b[0] * (1.0 - ax) + b[1] * ax;
                return top * (1.0 - ay) + bottom * ay;
            }
        }
        let (w, h) = (self.width as i64, self.height as i64);
        let xf = x.floor();
        let yf = y.floor();
        let (ax, ay) = (x - xf, y - yf);
        let (x0, y0) = (xf as i64, yf as i64);
        let px = |xx: i64, yy: i64| -> f32 {
            let xx = xx.clamp(0, w - 1) as usize;
            let yy = yy.clamp(0, h - 1) as usize;
            self.data[yy * self.width + xx]
        };
        let top = px(x0, y0) * (1.0 - ax) + px(x0 + 1, y0) * ax;
        let bottom = px(x0, y0 + 1) * (1.0 - ax) + px(x0 + 1, y0 + 1) * ax;
        top * (1.0 - ay) + bottom * ay
    }
}

/// Integer grey levels of the working image, row-major: the photo's own pixels, or sums of
/// `factor × factor` blocks.
#[derive(Debug, Clone)]
enum Levels<'a> {
    /// `factor = 1`: the photo itself.
    Gray(&'a [u8]),
    /// Block sums (or, above [`MAX_SUM_FACTOR`], block means rounded to whole grey levels).
    Sums(Vec<u16>),
}

/// Largest downsampling factor whose block sums fit in `u16` (`255 · 16² = 65280`); larger
/// factors use block means rounded to whole grey levels.
const MAX_SUM_FACTOR: usize = 16;

/// The working image twice: integer levels for the saddle filter (exact integer arithmetic) and
/// floats for the ring tests, `img.data[k] = levels[k] · scale`.
#[derive(Debug, Clone)]
pub struct Working<'a> {
    /// The working image, grey levels 0..255.
    pub img: FloatImage,
    levels: Levels<'a>,
    /// Grey levels per integer level: `1 / factor²` (1 for the photo itself or rounded means).
    scale: f32,
}

impl Working<'_> {
    /// Grey levels between the darkest and the brightest working pixel (0 when empty).
    pub fn contrast(&self) -> f32 {
        fn span<T: Copy + Ord + Into<u32>>(v: &[T]) -> u32 {
            // 32 lanes of running minima and maxima (vectorised), then across the lanes.
            let Some(&first) = v.first() else {
                return 0;
            };
            let (mut lo, mut hi) = ([first; 32], [first; 32]);
            let chunks = v.chunks_exact(32);
            let tail = chunks.remainder();
            for c in chunks {
                for k in 0..32 {
                    lo[k] = lo[k].min(c[k]);
                    hi[k] = hi[k].max(c[k]);
                }
            }
            let lo = lo.iter().chain(tail).copied().min().unwrap_or(first);
            let hi = hi.iter().chain(tail).copied().max().unwrap_or(first);
            hi.into() - lo.into()
        }
        let levels = match &self.levels {
            Levels::Gray(g) => span(g),
            Levels::Sums(s) => span(s),
        };
        levels as f32 * self.scale
    }
}

/// The working image: `gray` averaged over `factor × factor` blocks (`factor = 1` copies).
/// Working pixel `(u, v)` covers full-resolution pixels `factor·u .. factor·u + factor − 1`,
/// so its centre is at full-resolution `factor·u + (factor − 1)/2`.
pub fn working_image(gray: &GrayImage, factor: usize) -> Working<'_> {
    let (fw, fh) = (gray.width() as usize, gray.height() as usize);
    let f = factor.max(1);
    let (w, h) = (fw / f, fh / f);
    let src = gray.as_raw();
    if f == 1 {
        return Working {
            img: FloatImage {
                width: w,
                height: h,
                data: src.iter().map(|&p| f32::from(p)).collect(),
            },
            levels: Levels::Gray(src),
            scale: 1.0,
        };
    }
    let mut sums = vec![0u16; w * h];
    if w > 0 {
        sums.par_chunks_mut(w * ROWS_PER_TASK)
            .enumerate()
            .for_each_init(
                || vec![0u32; w * f],
                |col, (band, rows)| {
                    for (k, row) in rows.chunks_mut(w).enumerate() {
                        let v = band * ROWS_PER_TASK + k;
                        block_row(src, fw, v, f, col, row);
                    }
                },
            );
    }
    let scale = if f <= MAX_SUM_FACTOR {
        1.0 / (f * f) as f32
    } else {
        1.0
    };
    Working::from_sums(sums, w, h, scale)
}

impl<'a> Working<'a> {
    /// This working image (of downsampling `factor`) at twice the downsampling, from sums of
    /// its 2×2 blocks: the same pixels as [`working_image`] at `2 · factor` computes from the
    /// photo, at a quarter of the reading. `None` where that factor would store rounded means
    /// instead of sums (above [`MAX_SUM_FACTOR`]).
    pub fn halved(&self, factor: usize) -> Option<Working<'a>> {
        let f = 2 * factor.max(1);
        if f > MAX_SUM_FACTOR {
            return None;
        }
        let (fw, fh) = (self.img.width, self.img.height);
        let (w, h) = (fw / 2, fh / 2);
        let mut sums = vec![0u16; w * h];
        let at = |k: usize| -> u16 {
            match &self.levels {
                Levels::Gray(g) => u16::from(g[k]),
                Levels::Sums(s) => s[k],
            }
        };
        for (v, row) in sums.chunks_mut(w.max(1)).enumerate().take(h) {
            let (top, bottom) = (2 * v * fw, (2 * v + 1) * fw);
            for (u, o) in row.iter_mut().enumerate() {
                let x = 2 * u;
                // At most 16² · 255 = 65280: no overflow.
                *o = at(top + x) + at(top + x + 1) + at(bottom + x) + at(bottom + x + 1);
            }
        }
        Some(Working::from_sums(sums, w, h, 1.0 / (f * f) as f32))
    }

    /// A `w × h` working image of block sums (or rounded means, `scale` 1), grey levels
    /// `sums[k] · scale`.
    fn from_sums(sums: Vec<u16>, w: usize, h: usize, scale: f32) -> Working<'a> {
        Working {
            img: FloatImage {
                width: w,
                height: h,
                data: sums.iter().map(|&s| f32::from(s) * scale).collect(),
            },
            levels: Levels::Sums(sums),
            scale,
        }
    }
}

/// Working row `v`: column sums of the `f` photo rows into `col` (`w·f` columns), then sums of
/// `f` adjacent columns (rounded means above [`MAX_SUM_FACTOR`]).
fn block_row(src: &[u8], fw: usize, v: usize, f: usize, col: &mut [u32], out: &mut [u16]) {
    col.fill(0);
    let n = col.len();
    for dy in 0..f {
        let base = (v * f + dy) * fw;
        for (c, &p) in col.iter_mut().zip(&src[base..base + n]) {
            *c += u32::from(p);
        }
    }
    if f == 2 {
        for (o, pair) in out.iter_mut().zip(col.chunks_exact(2)) {
            *o = (pair[0] + pair[1]) as u16;
        }
        return;
    }
    let area = (f * f) as u64;
    for (o, block) in out.iter_mut().zip(col.chunks_exact(f)) {
        let sum: u64 = block.iter().map(|&c| u64::from(c)).sum();
        *o = if f <= MAX_SUM_FACTOR {
            sum as u16
        } else {
            ((sum + area / 2) / area) as u16
        };
    }
}

/// A corner candidate in working-image pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Candidate {
    /// Column, working pixels (sub-pixel peak).
    pub x: f32,
    /// Row, working pixels.
    pub y: f32,
    /// `sqrt` of the saddle response, grey levels per pixel².
    pub strength: f32,
}

/// One band's inputs for [`saddle_band`].
struct SaddleJob<'a> {
    levels: &'a Levels<'a>,
    w: usize,
    h: usize,
    /// Grey levels² per unit of the integer second derivatives, squared: `(scale / 256)²`
    /// is applied as `scale / 256` on each factor.
    unit: f32,
}

/// Saddle response `Ixy² − Ixx·Iyy` of the binomially blurred working image (`[1 4 6 4 1]/16`
/// both ways, σ = 1 pixel, replicated border; zero on a 2-pixel border), and its largest value
/// (at least 0). The blur and the derivatives are integer (exact); the products are `f32`, so
/// the map equals the one computed in floats throughout when `scale` is a power of two.
fn saddle(work: &Working<'_>) -> (Vec<f32>, f32) {
    let (w, h) = (work.img.width, work.img.height);
    let n = w * h;
    let job = SaddleJob {
        levels: &work.levels,
        w,
        h,
        unit: work.scale / 256.0,
    };
    let mut out: Vec<f32> = Vec::with_capacity(n);
    let peaks: Vec<f32> = out.spare_capacity_mut()[..n]
        .par_chunks_mut(w * ROWS_PER_TASK)
        .enumerate()
        .map(|(band, rows)| saddle_band_any(&job, band * ROWS_PER_TASK, rows))
        .collect();
    // SAFETY: `saddle_band` initialises every element of its rows (each of the `n / w` rows
    // is written in full, see there), and the bands cover `out[..n]`.
    unsafe { out.set_len(n) };
    let peak = peaks.into_iter().fold(0.0f32, f32::max);
    (out, peak)
}

crate::simd::twin! {
    /// [`saddle_band`], compiled for AVX2 + FMA when the CPU has them.
    fn saddle_band_any(
        job: &SaddleJob<'_>,
        y0: usize,
        out: &mut [std::mem::MaybeUninit<f32>],
    ) -> f32 {
        saddle_band(job, y0, out)
    }
}

/// Rows `y0..` of the saddle map (`out.len() / w` of them, each written in full); returns their
/// largest value (at least 0).
#[inline(always)]
fn saddle_band(job: &SaddleJob<'_>, y0: usize, out: &mut [std::mem::MaybeUninit<f32>]) -> f32 {
    let (w, h) = (job.w, job.h);
    let mut pad = vec![0u32; w + 4];
    let mut pad16 = vec![0u16; w + 4];
    let mut ring = [vec![0i32; w], vec![0i32; w], vec![0i32; w]];
    let mut row = vec![0.0f32; w];
    let mut peak = 0.0f32;
    let mut next = y0.max(2) - 1;
    let (u, uxy) = (job.unit, 0.25 * job.unit);
    let mut lanes = [0.0f32; 8];
    for (k, o) in out.chunks_mut(w).enumerate() {
        let y = y0 + k;
        if y >= 2 && y + 2 < h && w >= 5 {
            row[..2].fill(0.0);
            row[w - 2..].fill(0.0);
            while next <= y + 1 {
                blur_row(job, next, (&mut pad, &mut pad16), &mut ring[next % 3]);
                next += 1;
            }
            let (up, mid, down) = (&ring[(y - 1) % 3], &ring[y % 3], &ring[(y + 1) % 3]);
            let m = w - 4;
            let (ml, mc, mr) = (&mid[1..m + 1], &mid[2..m + 2], &mid[3..m + 3]);
            let (ul, uc, ur) = (&up[1..m + 1], &up[2..m + 2], &up[3..m + 3]);
            let (dl, dc, dr) = (&down[1..m + 1], &down[2..m + 2], &down[3..m + 3]);
            let r = &mut row[2..m + 2];
            for i in 0..m {
                let ixx = (mr[i] - 2 * mc[i] + ml[i]) as f32 * u;
                let iyy = (dc[i] - 2 * mc[i] + uc[i]) as f32 * u;
                let ixy = (dr[i] - dl[i] - ur[i] + ul[i]) as f32 * uxy;
                r[i] = ixy * ixy - ixx * iyy;
            }
            // Lane-wise maxima (vectorised; the map has no NaN).
            let chunks = r.chunks_exact(8);
            for &v in chunks.remainder() {
                peak = if v > peak { v } else { peak };
            }
            for c in chunks {
                for (l, &v) in lanes.iter_mut().zip(c) {
                    *l = if v > *l { v } else { *l };
                }
            }
        } else {
            row.fill(0.0);
        }
        assert_eq!(o.len(), row.len(), "saddle rows are whole");
        for (d, &v) in o.iter_mut().zip(&row) {
            d.write(v);
        }
    }
    lanes.iter().fold(peak, |p, &v| if v > p { v } else { p })
}

/// Blurred working row `r` (×256, integer): the vertical `[1 4 6 4 1]` of rows `r − 2..=r + 2`
/// (replicated past the edges) into `pad[2..w + 2]`, edges replicated, then the horizontal one.
/// Grey levels of the photo itself take `u16` lanes (at most `16 · 16 · 255 = 65280`, twice as
/// many lanes per instruction); block sums `u32`.
#[inline(always)]
fn blur_row(
    job: &SaddleJob<'_>,
    r: usize,
    (pad, pad16): (&mut [u32], &mut [u16]),
    out: &mut [i32],
) {
    let (w, h) = (job.w, job.h);
    let at = |d: isize| (r as isize + d).clamp(0, h as isize - 1) as usize * w;
    let rows = [at(-2), at(-1), at(0), at(1), at(2)];
    let mid = &mut pad[2..w + 2];
    match job.levels {
        Levels::Gray(g) => return blur_row_gray(rows.map(|o| &g[o..o + w]), pad16, &mut out[..w]),
        Levels::Sums(s) => vertical(rows.map(|o| &s[o..o + w]), mid),
    }
    horizontal(pad, &mut out[..w], |v| v as i32);
}

/// [`blur_row`] of photo rows in `u16` (`pad`: `w + 4` of scratch, `w = out.len()`).
#[inline(always)]
fn blur_row_gray(rows: [&[u8]; 5], pad: &mut [u16], out: &mut [i32]) {
    let w = out.len();
    let [a, b, c, d, e] = rows.map(|r| &r[..w]);
    let mid = &mut pad[2..w + 2];
    for i in 0..w {
        let [a, b, c, d, e] = [a[i], b[i], c[i], d[i], e[i]].map(u16::from);
        mid[i] = a + e + 4 * (b + d) + 6 * c;
    }
    horizontal(pad, out, i32::from);
}

/// The horizontal `[1 4 6 4 1]` of `pad[2..w + 2]` into `out` (`w = out.len()`), in `T`'s
/// arithmetic, after replicating the edges into `pad[..2]` and `pad[w + 2..w + 4]`.
#[inline(always)]
fn horizontal<T>(pad: &mut [T], out: &mut [i32], to_i32: impl Fn(T) -> i32)
where
    T: Copy + From<u8> + std::ops::Add<Output = T> + std::ops::Mul<Output = T>,
{
    let w = out.len();
    let (first, last) = (pad[2], pad[w + 1]);
    pad[..2].fill(first);
    pad[w + 2..w + 4].fill(last);
    let (a, b, c, d, e) = (
        &pad[..w],
        &pad[1..w + 1],
        &pad[2..w + 2],
        &pad[3..w + 3],
        &pad[4..w + 4],
    );
    let (four, six) = (T::from(4), T::from(6));
    for i in 0..w {
        out[i] = to_i32(a[i] + e[i] + four * (b[i] + d[i]) + six * c[i]);
    }
}

/// The vertical `[1 4 6 4 1]` of five rows.
#[inline(always)]
fn vertical<T: Copy + Into<u32>>(rows: [&[T]; 5], out: &mut [u32]) {
    let n = out.len();
    let [a, b, c, d, e] = rows.map(|r| &r[..n]);
    for i in 0..n {
        out[i] = a[i].into() + e[i].into() + 4 * (b[i].into() + d[i].into()) + 6 * c[i].into();
    }
}

/// A local maximum of the saddle map (found row by row, column by column: ties in strength
/// are taken in that order).
#[derive(Clone, Copy)]
struct Peak {
    cand: Candidate,
}

/// Sort key of peak `index` (in image order) of `strength`: ascending keys are strongest
/// first (`f32::total_cmp`, inverted), then image order.
fn strength_key(strength: f32, index: usize) -> u64 {
    let b = strength.to_bits();
    let total = b ^ ((((b as i32) >> 31) as u32) >> 1) ^ 0x8000_0000;
    (u64::from(!total) << 32) | index as u64
}

/// Corner candidates of the working image: strict 3×3 maxima of the saddle response whose
/// square root is at least `max(min_strength, relative · strongest)`, strongest first, at
/// most `max_count`, none within `min_distance` pixels of a stronger one.
/// Also returns the saddle response map (row-major, working pixels).
pub fn candidates(
    work: &Working<'_>,
    min_strength: f32,
    relative: f32,
    min_distance: f32,
    max_count: usize,
) -> (Vec<Candidate>, Vec<f32>) {
    let (w, h) = (work.img.width, work.img.height);
    if w < 7 || h < 7 {
        return (Vec::new(), Vec::new());
    }
    let (s, peak) = saddle(work);
    let floor = min_strength.max(relative * peak.max(0.0).sqrt());
    let t = floor * floor;
    if peak.is_nan() || peak <= t {
        return (Vec::new(), s);
    }
    let bands: Vec<Vec<Peak>> = (3..h - 3)
        .collect::<Vec<usize>>()
        .par_chunks(ROWS_PER_TASK)
        .map(|ys| {
            let mut found = Vec::new();
            maxima(&s, w, ys, t, &mut found);
            found
        })
        .collect();
    let all: Vec<Peak> = bands.into_iter().flatten().collect();
    let kept = suppress(&all, w, h, min_distance, max_count);
    (kept, s)
}

crate::simd::twin! {
    /// [`local_maxima`] of rows `ys`, compiled for AVX2 + FMA when the CPU has them.
    fn maxima(s: &[f32], w: usize, ys: &[usize], t: f32, found: &mut Vec<Peak>) {
        let mut flags = vec![0u8; w];
        for &y in ys {
            local_maxima(s, w, y, t, &mut flags, found);
        }
    }
}

/// Appends the strict 3×3 maxima of row `y` (columns `3..w − 3`) at least `t` to `found`, in
/// column order (`flags`: `w` bytes of scratch).
#[inline(always)]
fn local_maxima(s: &[f32], w: usize, y: usize, t: f32, flags: &mut [u8], found: &mut Vec<Peak>) {
    let r = &s[y * w..(y + 1) * w];
    let up = &s[(y - 1) * w..y * w];
    let down = &s[(y + 1) * w..(y + 2) * w];
    let mut push = |x: usize| {
        let v = r[x];
        let offset = |a: f32, c: f32| {
            let den = 2.0 * v - a - c;
            if den > 0.0 {
                (0.5 * (c - a) / den).clamp(-0.5, 0.5)
            } else {
                0.0
            }
        };
        found.push(Peak {
            cand: Candidate {
                x: x as f32 + offset(r[x - 1], r[x + 1]),
                y: y as f32 + offset(up[x], down[x]),
                strength: v.sqrt(),
            },
        });
    };
    // Most pixels are below the threshold or not a maximum: a flag per column for the whole
    // 3×3 test (vectorised; above and left strictly greater, below and right at least equal),
    // then a peak where 8 flags at a time are not all clear.
    let n = w - 6;
    let (l, c, rr) = (&r[2..n + 2], &r[3..n + 3], &r[4..n + 4]);
    let (ul, uc, ur) = (&up[2..n + 2], &up[3..n + 3], &up[4..n + 4]);
    let (dl, dc, dr) = (&down[2..n + 2], &down[3..n + 3], &down[4..n + 4]);
    let flags = &mut flags[..n];
    for i in 0..n {
        let v = c[i];
        let row = (v >= t) & (v > l[i]) & (v >= rr[i]);
        let above = (v > ul[i]) & (v > uc[i]) & (v > ur[i]);
        let below = (v >= dl[i]) & (v >= dc[i]) & (v >= dr[i]);
        flags[i] = u8::from(row & above & below);
    }
    let chunks = flags.chunks_exact(8);
    let tail = n - chunks.remainder().len();
    for (k, f8) in chunks.enumerate() {
        let mut bits = u64::from_le_bytes([f8[0], f8[1], f8[2], f8[3], f8[4], f8[5], f8[6], f8[7]]);
        while bits != 0 {
            push(3 + 8 * k + bits.trailing_zeros() as usize / 8);
            bits &= bits - 1;
        }
    }
    for (i, &f) in flags.iter().enumerate().skip(tail) {
        if f != 0 {
            push(3 + i);
        }
    }
}

/// The strongest saddle response in the disc `(x, y, r)` as a candidate (sub-pixel peak),
/// if its strength is at least `min_strength`.
pub fn peak_near(
    s: &[f32],
    w: usize,
    h: usize,
    x: f32,
    y: f32,
    r: f32,
    min_strength: f32,
) -> Option<Candidate> {
    if w < 7 || h < 7 || s.len() != w * h {
        return None;
    }
    let x0 = ((x - r).floor().max(1.0) as usize).min(w - 2);
    let x1 = ((x + r).ceil().max(1.0) as usize).min(w - 2);
    let y0 = ((y - r).floor().max(1.0) as usize).min(h - 2);
    let y1 = ((y + r).ceil().max(1.0) as usize).min(h - 2);
    let mut best: Option<(usize, usize, f32)> = None;
    let inside = |xx: usize, dy: f32| {
        let dx = xx as f32 - x;
        dx * dx + dy * dy <= r * r
    };
    for yy in y0..=y1 {
        // The disc's span on this row (the test is monotone in |dx|), then its first maximum.
        let dy = yy as f32 - y;
        let (mut a, mut b) = (x0, x1);
        while a <= b && !inside(a, dy) {
            a += 1;
        }
        while b > a && !inside(b, dy) {
            b -= 1;
        }
        if a > b {
            continue;
        }
        let row = &s[yy * w + a..=yy * w + b];
        let (mut bi, mut bv) = (0, row[0]);
        for (i, &v) in row.iter().enumerate().skip(1) {
            if v > bv {
                (bi, bv) = (i, v);
            }
        }
        if best.is_none_or(|p| bv > p.2) {
            best = Some((a + bi, yy, bv));
        }
    }
    let (bx, by, v) = best?;
    if v.is_nan() || v < min_strength * min_strength {
        return None;
    }
    let offset = |a: f32, c: f32| {
        let den = 2.0 * v - a - c;
        if den > 0.0 {
            (0.5 * (c - a) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        }
    };
    Some(Candidate {
        x: bx as f32 + offset(s[by * w + bx - 1], s[by * w + bx + 1]),
        y: by as f32 + offset(s[(by - 1) * w + bx], s[(by + 1) * w + bx]),
        strength: v.sqrt(),
    })
}

/// Greedy non-maximum suppression: strongest first (ties in image order), a candidate is
/// dropped when a kept one lies within `radius` pixels; at most `max_count` kept. Only as many
/// of the strongest as needed are sorted, a chunk at a time.
fn suppress(peaks: &[Peak], w: usize, h: usize, radius: f32, max_count: usize) -> Vec<Candidate> {
    // Cells of side radius/√2 hold at most one kept candidate; neighbours within `radius`
    // lie in the 5×5 block of cells around.
    let cell = (radius * std::f32::consts::FRAC_1_SQRT_2).max(0.5);
    let cols = (w as f32 / cell).ceil() as usize + 1;
    let rows = (h as f32 / cell).ceil() as usize + 1;
    let mut grid = vec![u32::MAX; cols * rows];
    let mut kept: Vec<Candidate> = Vec::new();
    let r2 = radius * radius;
    // Integer sort keys (faster to sort than the peaks with a two-level comparison).
    let mut keys: Vec<u64> = peaks
        .iter()
        .enumerate()
        .map(|(i, p)| strength_key(p.cand.strength, i))
        .collect();
    debug_assert!(peaks.len() <= u32::MAX as usize);
    let mut rest = &mut keys[..];
    let mut chunk = 2 * max_count.max(1);
    while !rest.is_empty() && kept.len() < max_count {
        let k = chunk.min(rest.len());
        if k < rest.len() {
            rest.select_nth_unstable(k - 1);
        }
        let (head, tail) = rest.split_at_mut(k);
        head.sort_unstable();
        for &key in head.iter() {
            if kept.len() >= max_count {
                break;
            }
            let c = peaks[(key & 0xffff_ffff) as usize].cand;
            let cx = ((c.x / cell) as usize).min(cols - 1);
            let cy = ((c.y / cell) as usize).min(rows - 1);
            let mut clear = true;
            'outer: for gy in cy.saturating_sub(2)..=(cy + 2).min(rows - 1) {
                for gx in cx.saturating_sub(2)..=(cx + 2).min(cols - 1) {
                    let k = grid[gy * cols + gx];
                    if k != u32::MAX {
                        let o = kept[k as usize];
                        if (o.x - c.x).powi(2) + (o.y - c.y).powi(2) < r2 {
                            clear = false;
                            break 'outer;
                        }
                    }
                }
            }
            if clear && grid[cy * cols + cx] == u32::MAX {
                grid[cy * cols + cx] = kept.len() as u32;
                kept.push(c);
            }
        }
        rest = tail;
        chunk *= 2;
    }
    kept
}

/// Ring samples per X-corner test.
const RING: usize = 16;

/// `(cos, sin)` of the ring's sample angles, `2πk/16`.
const RING_DIRS: [(f32, f32); RING] = [
    (1.0, 0.0),
    (0.923_879_5, 0.382_683_43),
    (0.707_106_77, 0.707_106_77),
    (0.382_683_43, 0.923_879_5),
    (0.0, 1.0),
    (-0.382_683_43, 0.923_879_5),
    (-0.707_106_77, 0.707_106_77),
    (-0.923_879_5, 0.382_683_43),
    (-1.0, 0.0),
    (-0.923_879_5, -0.382_683_43),
    (-0.707_106_77, -0.707_106_77),
    (-0.382_683_43, -0.923_879_5),
    (0.0, -1.0),
    (0.382_683_43, -0.923_879_5),
    (0.707_106_77, -0.707_106_77),
    (0.923_879_5, -0.382_683_43),
];

/// Bilinear samples on the ring of `radius` around `(x, y)`.
#[inline(always)]
fn ring_samples(img: &FloatImage, x: f32, y: f32, radius: f32) -> [f32; RING] {
    let mut v = [0.0f32; RING];
    for (s, (c, si)) in v.iter_mut().zip(RING_DIRS) {
        *s = img.sample(x + radius * c, y + radius * si);
    }
    v
}

/// The ring samples of radius `radius` around `(x, y)`, their minimum and maximum and their
/// mean |I(θ) − I(θ+π)|, when the ring has at least `min_contrast` between its extremes.
#[inline(always)]
fn contrasted_ring(
    img: &FloatImage,
    x: f32,
    y: f32,
    radius: f32,
    min_contrast: f32,
) -> Option<([f32; RING], f32, f32, f32)> {
    ring_stats(ring_samples(img, x, y, radius), min_contrast)
}

/// [`contrasted_ring`] from the samples.
#[inline(always)]
fn ring_stats(v: [f32; RING], min_contrast: f32) -> Option<([f32; RING], f32, f32, f32)> {
    let (lo, hi) = v
        .iter()
        .fold((f32::MAX, f32::MIN), |(l, h), &s| (l.min(s), h.max(s)));
    let contrast = hi - lo;
    if contrast.is_nan() || contrast < min_contrast {
        return None;
    }
    let asym: f32 = (0..RING / 2).map(|k| (v[k] - v[k + RING / 2]).abs()).sum();
    Some((v, lo, hi, asym / (RING / 2) as f32))
}

/// [`ring_samples`] with AVX2 gathers, 8 samples at a time, when every sample takes
/// [`FloatImage::sample`]'s inside branch (else the scalar samples): the same `f32`
/// arithmetic in the same order, so the same values.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn ring_samples_avx2(img: &FloatImage, x: f32, y: f32, radius: f32) -> [f32; RING] {
    use std::arch::x86_64::*;
    let (w, h) = (img.width, img.height);
    // Gathers take i32 indices; larger images (never a working image) take the scalar path.
    if w < 2 || h < 2 || w >= 1 << 24 || h >= 1 << 24 || w * h > i32::MAX as usize / 2 {
        return ring_samples(img, x, y, radius);
    }
    let (cos, sin): ([f32; RING], [f32; RING]) = (RING_DIRS.map(|d| d.0), RING_DIRS.map(|d| d.1));
    let (vx, vy, vr) = (_mm256_set1_ps(x), _mm256_set1_ps(y), _mm256_set1_ps(radius));
    let (xmax, ymax) = (
        _mm256_set1_ps((w - 1) as f32),
        _mm256_set1_ps((h - 1) as f32),
    );
    let zero = _mm256_setzero_ps();
    let one = _mm256_set1_ps(1.0);
    let vw = _mm256_set1_epi32(w as i32);
    let mut out = [0.0f32; RING];
    for half in 0..2 {
        // SAFETY: 8 floats from offset 8·half of 16.
        let (c, si) = unsafe {
            (
                _mm256_loadu_ps(cos.as_ptr().add(8 * half)),
                _mm256_loadu_ps(sin.as_ptr().add(8 * half)),
            )
        };
        let xs = _mm256_add_ps(vx, _mm256_mul_ps(vr, c));
        let ys = _mm256_add_ps(vy, _mm256_mul_ps(vr, si));
        // The inside branch: 0 ≤ x < w − 1 and 0 ≤ y < h − 1 (so x0 + 1 < w); NaN fails.
        let ok = _mm256_and_ps(
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GE_OQ>(xs, zero),
                _mm256_cmp_ps::<_CMP_LT_OQ>(xs, xmax),
            ),
            _mm256_and_ps(
                _mm256_cmp_ps::<_CMP_GE_OQ>(ys, zero),
                _mm256_cmp_ps::<_CMP_LT_OQ>(ys, ymax),
            ),
        );
        if _mm256_movemask_ps(ok) != 0xff {
            return ring_samples(img, x, y, radius);
        }
        let (xi, yi) = (_mm256_cvttps_epi32(xs), _mm256_cvttps_epi32(ys));
        let ax = _mm256_sub_ps(xs, _mm256_cvtepi32_ps(xi));
        let ay = _mm256_sub_ps(ys, _mm256_cvtepi32_ps(yi));
        let i = _mm256_add_epi32(_mm256_mullo_epi32(yi, vw), xi);
        let p = img.data.as_ptr();
        // SAFETY: 0 ≤ x0 < w − 1 and 0 ≤ y0 < h − 1, so i, i + 1, i + w, i + w + 1 lie in
        // `data` (w·h floats).
        let (t0, t1, b0, b1) = unsafe {
            (
                _mm256_i32gather_ps::<4>(p, i),
                _mm256_i32gather_ps::<4>(p.add(1), i),
                _mm256_i32gather_ps::<4>(p.add(w), i),
                _mm256_i32gather_ps::<4>(p.add(w + 1), i),
            )
        };
        let (bx, by) = (_mm256_sub_ps(one, ax), _mm256_sub_ps(one, ay));
        let top = _mm256_add_ps(_mm256_mul_ps(t0, bx), _mm256_mul_ps(t1, ax));
        let bottom = _mm256_add_ps(_mm256_mul_ps(b0, bx), _mm256_mul_ps(b1, ax));
        let v = _mm256_add_ps(_mm256_mul_ps(top, by), _mm256_mul_ps(bottom, ay));
        // SAFETY: 8 floats at offset 8·half of 16.
        unsafe { _mm256_storeu_ps(out.as_mut_ptr().add(8 * half), v) };
    }
    out
}

/// The X-corner test on a ring of radius `radius` (working pixels) around `(x, y)`: the ring
/// must have at least `min_contrast` grey levels between its extremes, opposite samples must
/// agree (mean |I(θ) − I(θ+π)| at most `max_asymmetry` of the contrast: an X-junction is
/// point-symmetric, an L-corner or an edge is not) and it must cross its mid level 4 times.
pub fn is_x_corner(
    img: &FloatImage,
    x: f32,
    y: f32,
    radius: f32,
    min_contrast: f32,
    max_asymmetry: f32,
) -> bool {
    x_corner_test(img, x, y, radius, min_contrast, max_asymmetry)
}

#[inline(always)]
fn x_corner_test(
    img: &FloatImage,
    x: f32,
    y: f32,
    radius: f32,
    min_contrast: f32,
    max_asymmetry: f32,
) -> bool {
    x_corner_of(ring_samples(img, x, y, radius), min_contrast, max_asymmetry)
}

/// [`is_x_corner`] from the ring samples.
#[inline(always)]
fn x_corner_of(samples: [f32; RING], min_contrast: f32, max_asymmetry: f32) -> bool {
    let Some((v, lo, hi, asym)) = ring_stats(samples, min_contrast) else {
        return false;
    };
    let contrast = hi - lo;
    if asym > max_asymmetry * contrast {
        return false;
    }
    let mid = 0.5 * (hi + lo);
    let band = 0.1 * contrast;
    let mut classes = [false; RING];
    let mut n = 0;
    for &s in &v {
        if s > mid + band || s < mid - band {
            classes[n] = s > mid + band;
            n += 1;
        }
    }
    let classes = &classes[..n];
    if n < 4 {
        return false;
    }
    let changes = (0..n)
        .filter(|&k| classes[k] != classes[(k + 1) % n])
        .count();
    changes == 4
}

/// The candidates passing [`is_x_corner`] at `radius`, in order.
pub fn x_corners(
    img: &FloatImage,
    cands: &[Candidate],
    radius: f32,
    min_contrast: f32,
    max_asymmetry: f32,
) -> Vec<Candidate> {
    #[cfg(target_arch = "x86_64")]
    if crate::simd::level() >= crate::simd::CpuLevel::Avx2Fma {
        // SAFETY: the running CPU has AVX2 (level checked above).
        return unsafe { x_corners_avx2(img, cands, radius, min_contrast, max_asymmetry) };
    }
    x_corners_in(img, cands, radius, min_contrast, max_asymmetry)
}

/// [`x_corners_in`] compiled for AVX2.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn x_corners_avx2(
    img: &FloatImage,
    cands: &[Candidate],
    radius: f32,
    min_contrast: f32,
    max_asymmetry: f32,
) -> Vec<Candidate> {
    cands
        .iter()
        .filter(|c| {
            // SAFETY: the caller checked that the CPU has AVX2.
            let v = unsafe { ring_samples_avx2(img, c.x, c.y, radius) };
            x_corner_of(v, min_contrast, max_asymmetry)
        })
        .copied()
        .collect()
}

#[inline(always)]
fn x_corners_in(
    img: &FloatImage,
    cands: &[Candidate],
    radius: f32,
    min_contrast: f32,
    max_asymmetry: f32,
) -> Vec<Candidate> {
    cands
        .iter()
        .filter(|c| x_corner_test(img, c.x, c.y, radius, min_contrast, max_asymmetry))
        .copied()
        .collect()
}

/// Point-symmetry test alone: on a ring of radius `radius` the mean |I(θ) − I(θ+π)| is at
/// most `max_asymmetry` of the ring's contrast, which is at least `min_contrast`. An X-corner
/// scores about 0 at any angle between its edges; an L-corner about 0.5.
pub fn is_point_symmetric(
    img: &FloatImage,
    x: f32,
    y: f32,
    radius: f32,
    min_contrast: f32,
    max_asymmetry: f32,
) -> bool {
    contrasted_ring(img, x, y, radius, min_contrast)
        .is_some_and(|(_, lo, hi, asym)| asym <= max_asymmetry * (hi - lo))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn to_float(g: &GrayImage) -> FloatImage {
        working_image(g, 1).img
    }

    /// A 4-square checker crossing at (20, 20) (between pixels 19 and 20 would be 19.5).
    fn x_corner() -> GrayImage {
        GrayImage::from_fn(41, 41, |x, y| {
            image::Luma([if (x < 20) == (y < 20) { 30 } else { 220 }])
        })
    }

    #[test]
    fn halved_equals_the_working_image_at_twice_the_factor() {
        // Odd sizes (truncated blocks), noise over the whole 0..255 range, factors whose
        // doubles store sums (2, 4, 6, 8, 16), and 9, whose double (18) stores rounded means.
        let mut s = 0x2545_f491_4f6c_dd1du64;
        let img = GrayImage::from_fn(203, 141, |_, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            image::Luma([(s >> 56) as u8])
        });
        for factor in [1, 2, 3, 4, 8] {
            let halved = working_image(&img, factor).halved(factor).unwrap();
            let direct = working_image(&img, 2 * factor);
            assert_eq!(halved.img.data, direct.img.data, "factor {factor}");
            assert_eq!(
                (halved.img.width, halved.img.height),
                (direct.img.width, direct.img.height)
            );
            let Levels::Sums(direct_sums) = &direct.levels else {
                panic!("factor {}: sums expected", 2 * factor)
            };
            let Levels::Sums(halved_sums) = &halved.levels else {
                panic!("halved: sums expected")
            };
            assert_eq!(halved_sums, direct_sums, "factor {factor}");
            assert_eq!(halved.scale, direct.scale);
        }
        assert!(working_image(&img, 9).halved(9).is_none());
    }

    #[test]
    fn saddle_peaks_at_an_x_corner() {
        let (c, _) = candidates(&working_image(&x_corner(), 1), 1.0, 0.1, 4.0, 10);
        assert!(!c.is_empty());
        assert!(
            (c[0].x - 19.5).abs() < 0.6 && (c[0].y - 19.5).abs() < 0.6,
            "{c:?}"
        );
    }

    #[test]
    fn ring_accepts_x_and_rejects_l_and_edges() {
        let x = to_float(&x_corner());
        assert!(is_x_corner(&x, 19.5, 19.5, 6.0, 20.0, 0.3));
        let l = to_float(&GrayImage::from_fn(41, 41, |x, y| {
            image::Luma([if x < 20 && y < 20 { 30 } else { 220 }])
        }));
        assert!(!is_x_corner(&l, 19.5, 19.5, 6.0, 20.0, 0.3));
        let e = to_float(&GrayImage::from_fn(41, 41, |x, _| {
            image::Luma([if x < 20 { 30 } else { 220 }])
        }));
        assert!(!is_x_corner(&e, 19.5, 19.5, 6.0, 20.0, 0.3));
    }

    #[test]
    fn ring_directions_are_the_sixteen_angles() {
        for (k, (c, s)) in RING_DIRS.iter().enumerate() {
            let a = k as f32 * std::f32::consts::TAU / RING as f32;
            assert!(
                (c - a.cos()).abs() < 1e-6 && (s - a.sin()).abs() < 1e-6,
                "{k}"
            );
        }
    }

    #[test]
    fn strength_keys_sort_strongest_first_then_in_image_order() {
        let s = [
            3.0f32,
            0.0,
            -0.0,
            7.5,
            3.0,
            f32::MIN_POSITIVE,
            1e30,
            7.5,
            0.25,
        ];
        let mut by_key: Vec<usize> = (0..s.len()).collect();
        by_key.sort_by_key(|&i| strength_key(s[i], i));
        let mut want: Vec<usize> = (0..s.len()).collect();
        want.sort_by(|&a, &b| s[b].total_cmp(&s[a]).then(a.cmp(&b)));
        assert_eq!(by_key, want);
    }

    #[cfg(target_arch = "x86_64")]
    #[test]
    fn gathered_ring_samples_equal_the_scalar_ones() {
        if crate::simd::level() < crate::simd::CpuLevel::Avx2Fma {
            return;
        }
        let g = GrayImage::from_fn(37, 29, |x, y| {
            image::Luma([((x * 37 + y * 91) % 251) as u8])
        });
        let img = to_float(&g);
        for (x, y, r) in [
            (10.3f32, 9.7f32, 3.0f32),
            (3.0, 3.0, 3.0),
            (2.9, 14.2, 3.0),
            (33.0, 25.0, 3.0),
            (33.1, 24.9, 3.5),
            (18.0, 14.0, 1.5),
            (-1.0, 5.0, 3.0),
            (f32::NAN, 5.0, 3.0),
        ] {
            // SAFETY: AVX2 checked above.
            let got = unsafe { ring_samples_avx2(&img, x, y, r) };
            let want = ring_samples(&img, x, y, r);
            assert_eq!(
                got.map(f32::to_bits),
                want.map(f32::to_bits),
                "({x}, {y}, {r})"
            );
        }
    }

    #[test]
    fn uniform_image_has_no_candidates() {
        let u = GrayImage::from_pixel(64, 64, image::Luma([128]));
        assert!(candidates(&working_image(&u, 1), 1.0, 0.1, 4.0, 10)
            .0
            .is_empty());
    }

    #[test]
    fn downsampling_averages_blocks() {
        let g = GrayImage::from_fn(4, 2, |x, _| image::Luma([if x < 2 { 10 } else { 30 }]));
        let w = working_image(&g, 2).img;
        assert_eq!((w.width, w.height), (2, 1));
        assert_eq!(w.data, vec![10.0, 30.0]);
    }
}
