//! Bilinear remap of 8-bit images with OpenCV's exact arithmetic (`cv::remap`, INTER_LINEAR,
//! BORDER_CONSTANT with value 0).
//!
//! Two bilinear kernels for 8-bit images:
//! - fixed point ([`Interpolation::FixedPoint`], [`Interpolation::FixedPointFromFloatMap`]),
//!   bit-exact with OpenCV 4.14's `undistort` and `remap` (`tests/opencv_remap.rs`): maps in
//!   the `CV_16SC2` + `CV_16UC1` form, which is what `cv::undistort` builds, and what 4.14
//!   converts float maps to. Coordinates are quantised to 1/32 pixel and the four weights are
//!   15-bit integers `32 (32 - ax)(32 - ay)`, ...; the output is
//!   `(Σ wᵢ pᵢ + 2¹⁴) >> 15`. That equals `(S + 512) >> 10` with
//!   `S = (32 - ay)((32 - ax) p00 + ax p01) + ay((32 - ax) p10 + ax p11)`, which is what is
//!   computed here. (OpenCV's table stores 32767 and 1 instead of 32768 and 0 for the zero
//!   fraction; that never changes an 8-bit result.)
//! - [`Interpolation::Float`]: the float kernel of OpenCV's newer `warp_kernels` source (not
//!   what opencv-python 4.14.0 runs for 8-bit images, see the variant): α = x − ⌊x⌋ in `f32`,
//!   `v0 = fma(α, p01 − p00, p00)`,
//!   `v1 = fma(α, p11 − p10, p10)`, `v = fma(β, v1 − v0, v0)`, rounded half to even. Fused
//!   multiply-adds are what OpenCV's AVX2 and NEON code uses; on x86-64 the kernel is
//!   compiled for FMA and chosen at run time, otherwise `f32::mul_add` (correctly rounded,
//!   slower) keeps it exact.
//!
//! Borders (both kernels, as OpenCV): a pixel whose 2x2 neighbourhood lies entirely inside the
//! source is interpolated normally; one whose top-left neighbour (⌊x⌋, ⌊y⌋) is left of -1,
//! above -1, or at/after the last column/row is the border value 0; in between, the missing
//! neighbours count as 0 and are interpolated with the others.
//!
//! Speed: a [`RemapTable`] is built once per map and source size. It holds, per destination
//! pixel, the source offset of the top-left neighbour (or a sentinel for the border cases) and
//! the weights, so the per-frame loop does no floor and no address arithmetic; the few border
//! pixels are fixed in a second, checked pass per row. For grey images the fixed-point table
//! also groups destination pixels in blocks of 8 whose top-left neighbours fit in one 16-byte
//! window of three source rows (all of a typical undistortion map): per block, three vector
//! loads and `pshufb` byte shuffles replace the per-pixel gathers, and `pmaddubsw`/`pmaddwd`
//! do OpenCV's integer blend exactly (SSSE3, chosen at run time; x86-64 only). RGB images use
//! a per-pixel SSSE3 kernel (two 8-byte loads per pixel, the three channels blended together)
//! with a software prefetch of the source rows 128 pixels ahead, which halved its time on the
//! benchmark machine; an RGB variant of the window kernel was no faster than this kernel
//! without the prefetch. The RGB kernel is bound by memory traffic, so it takes its source
//! addresses from the grey windows (block base plus one `rel` byte per pixel: 3.5 table bytes
//! per pixel instead of 6) and, for destinations larger than the last-level cache, writes with
//! non-temporal stores (no read of the destination lines before they are overwritten). RGBA
//! images and other CPUs use a scalar gather plus a vectorised blend. AVX2 gathers were tried
//! and were slower than scalar loads on the AMD Zen 1 machine the benchmarks ran on.
//!
//! `unsafe` is confined to the inner loops (unchecked loads whose bounds the table
//! construction guarantees, and the SIMD intrinsics); each block states its invariant.

#[cfg(test)]
use super::map::fixed_from_coords;
use super::map::{
    assume_init_plane, uninit_plane, FixedPointMap, MapRows, Scratch, UndistortMap, INTER_BITS,
    INTER_TAB_SIZE,
};
use super::{CameraError, CameraModel, ImageSize, Intrinsics};
use image::{GrayImage, ImageBuffer, Pixel, RgbImage, RgbaImage};
use nalgebra::Matrix3;
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// Rows per rayon task: 16 rows of 1080p (30k pixels) amortise the task overhead while
/// leaving 68 tasks to balance across threads.
const ROWS_PER_TASK: usize = 16;
/// Offset sentinel: the pixel is entirely outside the source (border value).
const OUTSIDE: u32 = u32::MAX;
/// Offset sentinel: part of the 2x2 neighbourhood is outside; fixed in the border pass.
const PARTIAL: u32 = u32::MAX - 1;
/// Pixels (of one byte) the fast paths may read from the bottom-left neighbour onwards.
const FAST_READ_SLACK: i64 = 8;
/// Largest side a table accepts: OpenCV's `SHRT_MAX` limit, and it keeps offsets in 32 bits.
const MAX_SIDE: u32 = i16::MAX as u32 - 1;

/// Which bilinear arithmetic to use (and which OpenCV call to reproduce bit for bit).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Interpolation {
    /// 1/32-pixel coordinates rounded from the `f64` map, 15-bit integer weights:
    /// `cv::undistort`, and `cv::remap` with `initUndistortRectifyMap(..., CV_16SC2)` maps.
    /// The fastest; bit-exact with OpenCV 4.14.
    #[default]
    FixedPoint,
    /// The same kernel on coordinates first rounded to the `f32` map: `cv::remap` with
    /// `initUndistortRectifyMap(..., CV_32FC1)` maps (OpenCV 4.14 converts them with
    /// `convertMaps` semantics). Bit-exact with OpenCV 4.14; about 2 % of the pixels differ
    /// by a grey level or two from [`Interpolation::FixedPoint`].
    FixedPointFromFloatMap,
    /// `f32` coordinates and fused multiply-adds, no 1/32-pixel quantisation: the float
    /// kernel of OpenCV's newer `warp_kernels` source (read in the 4.x development tree).
    /// opencv-python 4.14.0 does not use it for 8-bit images (measured: its float-map
    /// remap equals the fixed-point one), so this mode is not cross-checked against a
    /// release; it is the most accurate.
    Float,
}

/// Per-pixel weights, in the form each kernel consumes.
#[derive(Debug, Clone, PartialEq)]
enum Weights {
    /// Fraction index `ay * 32 + ax` (1/32 pixel).
    Fixed(Vec<u16>),
    /// (α, β): the fractional parts of the `f32` coordinates.
    Float(Vec<[f32; 2]>),
}

/// A destination pixel whose neighbourhood is partly outside the source.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Partial {
    /// Destination column.
    x: u32,
    /// Top-left neighbour column (may be -1).
    ix: i32,
    /// Top-left neighbour row (may be -1).
    iy: i32,
}

/// A remap prepared for one map and one source image size: per destination pixel, the source
/// offset and the bilinear weights. Build it once, then remap every frame with it.
#[derive(Debug, Clone, PartialEq)]
pub struct RemapTable {
    src_size: ImageSize,
    dst_size: ImageSize,
    /// Offset (in pixels) of the top-left neighbour, or [`OUTSIDE`] / [`PARTIAL`].
    ofs: Vec<u32>,
    weights: Weights,
    /// Partial pixels in row-major order.
    partial: Vec<Partial>,
    /// `partial[partial_rows[y]..partial_rows[y + 1]]` are the partial pixels of row y.
    partial_rows: Vec<u32>,
    /// Source windows of blocks of destination pixels (fixed-point tables only).
    windows: Option<Windows>,
}

/// Destination pixels per grey block: their top-left neighbours must lie in a 16-byte window.
const GRAY_BLOCK: usize = 8;
/// Pixels ahead of the current one whose source rows the RGB kernel prefetches (64 to 256
/// measured alike on the benchmark machine).
const PREFETCH_AHEAD: usize = 128;
/// Destination size (bytes) from which the RGB kernel writes with non-temporal stores: the
/// source, table and destination of such an image exceed the last-level cache (8 MB on the
/// benchmark machine), so reading the destination lines in before overwriting them (what a
/// normal store does) is wasted memory traffic.
const STREAM_MIN_BYTES: usize = 4 << 20;
/// Block sentinel: the block's pixels are not all interior or do not share a window.
const NO_WINDOW: u32 = u32::MAX;
/// Flag on a block base: some top-left neighbours are one row below the window's first row.
const TWO_ROWS: u32 = 1 << 31;

/// For blocks of consecutive destination pixels whose source neighbourhoods all fall in one
/// 16-byte window of three source rows (nearly all of an undistortion map, whose scale is
/// close to 1 and whose rows are gently curved), the window start and each pixel's position
/// in it: three vector loads and byte shuffles replace eight scalar gathers.
#[derive(Debug, Clone, PartialEq)]
struct Windows {
    /// Per row, `width / GRAY_BLOCK` blocks: the offset of the window's first pixel (first
    /// row and column of the block's top-left neighbours), or [`NO_WINDOW`].
    gray_base: Vec<u32>,
    /// Per pixel: column minus its grey block's first column (0..=14), plus [`NEXT_ROW`].
    gray_rel: Vec<u8>,
}

/// Bit of a `rel` byte that says "the top-left neighbour is one source row below the
/// window's first row"; `pshufb` ignores bits 4 to 6 of an index, so it rides along.
const NEXT_ROW: u8 = 0x40;

/// Fills one destination row's window bases and positions for blocks of `B` pixels whose
/// top-left neighbours span at most `max_dx` columns and two rows and whose window start `b`
/// passes `fits(b)`.
#[allow(clippy::too_many_arguments)]
#[inline(always)]
fn row_windows<const B: usize>(
    ofs: &[u32],
    xy: &[[i16; 2]],
    src_width: u32,
    max_dx: i16,
    fits: impl Fn(u64) -> bool,
    base: &mut [u32],
    rel: &mut [u8],
) {
    for (((b, bxy), r), base) in ofs
        .chunks_exact(B)
        .zip(xy.chunks_exact(B))
        .zip(rel.chunks_exact_mut(B))
        .zip(base.iter_mut())
    {
        *base = NO_WINDOW;
        let (Ok(b), Ok(bxy)): (Result<&[u32; B], _>, Result<&[[i16; 2]; B], _>) =
            (b.try_into(), bxy.try_into())
        else {
            continue;
        };
        let mut bad = false;
        let (mut x0, mut x1, mut y0, mut y1) = (i16::MAX, i16::MIN, i16::MAX, i16::MIN);
        for k in 0..B {
            bad |= b[k] >= PARTIAL;
            x0 = x0.min(bxy[k][0]);
            x1 = x1.max(bxy[k][0]);
            y0 = y0.min(bxy[k][1]);
            y1 = y1.max(bxy[k][1]);
        }
        if bad || x1.wrapping_sub(x0) > max_dx || y1.wrapping_sub(y0) > 1 {
            continue;
        }
        // Interior pixels have x, y >= 0.
        let start = y0 as u64 * src_width as u64 + x0 as u64;
        if fits(start) {
            // Source areas are below 2^31 pixels (MAX_SIDE), so bit 31 is free.
            *base = start as u32 | if y1 > y0 { TWO_ROWS } else { 0 };
            for (r, p) in r.iter_mut().zip(bxy) {
                // y is y0 or y0 + 1: the second term is 0 or NEXT_ROW, without a branch.
                *r = (p[0] - x0) as u8 | (((p[1] - y0) as u8) * NEXT_ROW);
            }
        }
    }
}

/// Where a top-left neighbour (ix, iy) falls in a `w` x `h` source. Interior pixels are
/// those whose 2x2 neighbourhood is inside and whose fast-path reads (8 bytes from the
/// bottom-left neighbour of a grey image, [`FAST_READ_SLACK`] pixels) stay inside too; the
/// handful of pixels at the very end of the image that fail the second test are computed by
/// the checked path, with identical results.
#[inline(always)]
fn classify(ix: i32, iy: i32, w: i32, h: i32) -> u32 {
    // Sides are below 2^15 (MAX_SIDE), so none of this overflows; unsigned comparisons test
    // both bounds at once.
    let (w, h) = (w as u32, h as u32);
    let (x, y) = (ix as u32, iy as u32);
    let interior = x < w - 1 && y < h - 1;
    let o = y.wrapping_mul(w).wrapping_add(x);
    let fast = interior & (o.wrapping_add(w + FAST_READ_SLACK as u32) <= w * h);
    let outside = (ix.wrapping_add(1) as u32 > w) | (iy.wrapping_add(1) as u32 > h);
    // Selects, not branches, so that the classification of a row vectorises.
    let border = if outside { OUTSIDE } else { PARTIAL };
    if fast {
        o
    } else {
        border
    }
}

fn check_size(size: ImageSize) -> Result<(), CameraError> {
    if size.width > MAX_SIDE || size.height > MAX_SIDE {
        return Err(CameraError::ImageTooLarge { size });
    }
    Ok(())
}

impl RemapTable {
    /// A fixed-point table from OpenCV's fixed-point maps (what `cv::undistort` uses), for
    /// source images of `src_size`.
    pub fn from_fixed_point(map: &FixedPointMap, src_size: ImageSize) -> Result<Self, CameraError> {
        let width = map.size().width as usize;
        Self::fixed_from_rows(src_size, map.size(), |i, _, xy, frac| {
            let row = i * width..(i + 1) * width;
            for (d, s) in xy.iter_mut().zip(&map.xy()[row.clone()]) {
                d.write(*s);
            }
            for (d, s) in frac.iter_mut().zip(&map.frac()[row]) {
                d.write(*s);
            }
        })
    }

    /// A fixed-point table straight from the camera (as [`FixedPointMap::new`] then
    /// [`RemapTable::from_fixed_point`], in one pass and without the intermediate map).
    pub(crate) fn fixed_from_camera(
        model: &CameraModel,
        size: ImageSize,
        new_intrinsics: &Intrinsics,
        rectification: Option<&Matrix3<f64>>,
    ) -> Result<Self, CameraError> {
        let size = ImageSize::new(size.width, size.height)?;
        let rows = MapRows::new(model, new_intrinsics, rectification, size.width as usize)?;
        Self::fixed_from_rows(size, size, |i, s, xy, frac| rows.fixed_row(i, s, xy, frac))
    }

    /// The fixed-point table, [`ROWS_PER_TASK`] destination rows per rayon task:
    /// `produce(i, scratch, xy, frac)` writes row i of the fixed-point map into `xy` and
    /// `frac` (every entry).
    fn fixed_from_rows(
        src_size: ImageSize,
        dst_size: ImageSize,
        produce: impl Fn(usize, &mut Scratch, &mut [MaybeUninit<[i16; 2]>], &mut [MaybeUninit<u16>])
            + Sync,
    ) -> Result<Self, CameraError> {
        check_size(src_size)?;
        check_size(dst_size)?;
        let (w, h) = (src_size.width as i32, src_size.height as i32);
        let (sw, area) = (src_size.width as u64, src_size.area() as u64);
        let width = dst_size.width as usize;
        let n = dst_size.area();
        let gpr = (width / GRAY_BLOCK).max(1);
        let height = dst_size.height as usize;
        // Planes written whole below (no zeroing pass; large pages, see `uninit_plane`).
        let mut ofs = uninit_plane::<u32>(n);
        let mut frac = uninit_plane::<u16>(n);
        let mut gray_base = uninit_plane::<u32>(gpr * height);
        let mut gray_rel = uninit_plane::<u8>(n);
        let rows = ROWS_PER_TASK;
        let partials: Vec<(Vec<Partial>, Vec<u32>)> = ofs
            .par_chunks_mut(width * rows)
            .zip(frac.par_chunks_mut(width * rows))
            .zip(gray_rel.par_chunks_mut(width * rows))
            .zip(gray_base.par_chunks_mut(gpr * rows))
            .enumerate()
            .map_init(
                || (Scratch::default(), vec![MaybeUninit::uninit(); width]),
                |(s, xy), (c, (((o, f), gr), gb))| {
                    let mut part = Vec::new();
                    let mut counts = Vec::with_capacity(rows);
                    for (r, (((o, f), gr), gb)) in o
                        .chunks_mut(width)
                        .zip(f.chunks_mut(width))
                        .zip(gr.chunks_mut(width))
                        .zip(gb.chunks_mut(gpr))
                        .enumerate()
                    {
                        produce(c * rows + r, s, xy, f);
                        // SAFETY: `produce` wrote every entry of the row.
                        let xy: &[[i16; 2]] =
                            unsafe { std::slice::from_raw_parts(xy.as_ptr().cast(), width) };
                        // SAFETY: every entry is written here, without reading it first
                        // (`MaybeUninit<u32>` has the layout of `u32`).
                        let o: &mut [u32] = unsafe {
                            for (o, p) in o.iter_mut().zip(xy.iter()) {
                                o.write(classify(p[0] as i32, p[1] as i32, w, h));
                            }
                            std::slice::from_raw_parts_mut(o.as_mut_ptr().cast(), width)
                        };
                        let before = part.len();
                        for (x, (o, p)) in o.iter().zip(xy.iter()).enumerate() {
                            if *o == PARTIAL {
                                part.push(Partial {
                                    x: x as u32,
                                    ix: p[0] as i32,
                                    iy: p[1] as i32,
                                });
                            }
                        }
                        counts.push((part.len() - before) as u32);
                        // SAFETY: written whole before `row_windows` reads them.
                        let (gb, gr): (&mut [u32], &mut [u8]) = unsafe {
                            for b in gb.iter_mut() {
                                b.write(NO_WINDOW);
                            }
                            for r in gr.iter_mut() {
                                r.write(0);
                            }
                            (
                                std::slice::from_raw_parts_mut(gb.as_mut_ptr().cast(), gb.len()),
                                std::slice::from_raw_parts_mut(gr.as_mut_ptr().cast(), gr.len()),
                            )
                        };
                        // Three source rows are loaded per block (16 bytes from each).
                        row_windows::<GRAY_BLOCK>(
                            o,
                            xy,
                            src_size.width,
                            14,
                            |b| b + 2 * sw + 16 <= area,
                            gb,
                            gr,
                        );
                    }
                    (part, counts)
                },
            )
            .collect();
        let mut partial_rows = Vec::with_capacity(height + 1);
        let mut partial = Vec::new();
        for (p, counts) in partials {
            let mut start = partial.len() as u32;
            for c in counts {
                partial_rows.push(start);
                start += c;
            }
            partial.extend(p);
        }
        partial_rows.push(partial.len() as u32);
        // SAFETY: every row of every plane was written above.
        let (ofs, frac, gray_base, gray_rel) = unsafe {
            (
                assume_init_plane(ofs),
                assume_init_plane(frac),
                assume_init_plane(gray_base),
                assume_init_plane(gray_rel),
            )
        };
        Ok(Self {
            src_size,
            dst_size,
            ofs,
            weights: Weights::Fixed(frac),
            partial,
            partial_rows,
            windows: Some(Windows {
                gray_base,
                gray_rel,
            }),
        })
    }

    /// A table from float maps (`CV_32FC1`), for source images of `src_size`. With either
    /// fixed-point mode the `f32` coordinates are rounded to 1/32 pixel as OpenCV's
    /// `convertMaps` (and 4.14's `remap`) does.
    pub fn from_float(
        map: &UndistortMap,
        src_size: ImageSize,
        interpolation: Interpolation,
    ) -> Result<Self, CameraError> {
        match interpolation {
            Interpolation::FixedPoint | Interpolation::FixedPointFromFloatMap => {
                Self::from_fixed_point(&FixedPointMap::from_float(map), src_size)
            }
            Interpolation::Float => {
                check_size(src_size)?;
                check_size(map.size())?;
                let (w, h) = (src_size.width as i32, src_size.height as i32);
                // Coordinates beyond ±2^30 are far outside any image; clamping keeps the
                // floor in range (OpenCV's conversion saturates the same way).
                let floor_i = |v: f32| v.floor().clamp(-1.0e9, 1.0e9) as i32;
                let (ofs, wts): (Vec<u32>, Vec<[f32; 2]>) = map
                    .map_x()
                    .par_iter()
                    .zip(map.map_y().par_iter())
                    .map(|(&sx, &sy)| {
                        let (ix, iy) = (floor_i(sx), floor_i(sy));
                        let o = classify(ix, iy, w, h);
                        let a = if o == OUTSIDE {
                            [0.0, 0.0]
                        } else {
                            [sx - ix as f32, sy - iy as f32]
                        };
                        (o, a)
                    })
                    .unzip();
                let (mx, my) = (map.map_x(), map.map_y());
                Ok(Self::with_partials(
                    src_size,
                    map.size(),
                    ofs,
                    Weights::Float(wts),
                    |i| (floor_i(mx[i]), floor_i(my[i])),
                ))
            }
        }
    }

    fn with_partials(
        src_size: ImageSize,
        dst_size: ImageSize,
        ofs: Vec<u32>,
        weights: Weights,
        top_left: impl Fn(usize) -> (i32, i32),
    ) -> Self {
        let width = dst_size.width as usize;
        let mut partial = Vec::new();
        let mut partial_rows = Vec::with_capacity(dst_size.height as usize + 1);
        for (y, row) in ofs.chunks(width).enumerate() {
            partial_rows.push(partial.len() as u32);
            for (x, &o) in row.iter().enumerate() {
                if o == PARTIAL {
                    let (ix, iy) = top_left(y * width + x);
                    partial.push(Partial {
                        x: x as u32,
                        ix,
                        iy,
                    });
                }
            }
        }
        partial_rows.push(partial.len() as u32);
        let windows = None;
        Self {
            src_size,
            dst_size,
            ofs,
            weights,
            partial,
            partial_rows,
            windows,
        }
    }

    /// Size of the source images this table reads (pixels).
    pub fn src_size(&self) -> ImageSize {
        self.src_size
    }

    /// Size of the images it writes (pixels).
    pub fn dst_size(&self) -> ImageSize {
        self.dst_size
    }

    /// True for the float kernel, false for the fixed-point one.
    pub fn is_float(&self) -> bool {
        matches!(self.weights, Weights::Float(_))
    }

    /// Remaps a grey image into a new image of [`RemapTable::dst_size`].
    pub fn remap_gray(&self, src: &GrayImage) -> Result<GrayImage, CameraError> {
        let mut dst = GrayImage::new(self.dst_size.width, self.dst_size.height);
        self.remap_gray_into(src, &mut dst)?;
        Ok(dst)
    }

    /// Remaps a grey image into `dst`, which must already have [`RemapTable::dst_size`].
    pub fn remap_gray_into(&self, src: &GrayImage, dst: &mut GrayImage) -> Result<(), CameraError> {
        self.remap_image::<1, _>(src, dst)
    }

    /// Remaps an RGB image into a new image of [`RemapTable::dst_size`].
    pub fn remap_rgb(&self, src: &RgbImage) -> Result<RgbImage, CameraError> {
        let mut dst = RgbImage::new(self.dst_size.width, self.dst_size.height);
        self.remap_rgb_into(src, &mut dst)?;
        Ok(dst)
    }

    /// Remaps an RGB image into `dst`, which must already have [`RemapTable::dst_size`].
    pub fn remap_rgb_into(&self, src: &RgbImage, dst: &mut RgbImage) -> Result<(), CameraError> {
        self.remap_image::<3, _>(src, dst)
    }

    /// Remaps an RGBA image into a new image of [`RemapTable::dst_size`].
    pub fn remap_rgba(&self, src: &RgbaImage) -> Result<RgbaImage, CameraError> {
        let mut dst = RgbaImage::new(self.dst_size.width, self.dst_size.height);
        self.remap_rgba_into(src, &mut dst)?;
        Ok(dst)
    }

    /// Remaps an RGBA image into `dst`, which must already have [`RemapTable::dst_size`].
    pub fn remap_rgba_into(&self, src: &RgbaImage, dst: &mut RgbaImage) -> Result<(), CameraError> {
        self.remap_image::<4, _>(src, dst)
    }

    fn remap_image<const CN: usize, P: Pixel<Subpixel = u8>>(
        &self,
        src: &ImageBuffer<P, Vec<u8>>,
        dst: &mut ImageBuffer<P, Vec<u8>>,
    ) -> Result<(), CameraError> {
        let src_size = ImageSize {
            width: src.width(),
            height: src.height(),
        };
        if src_size != self.src_size {
            return Err(CameraError::SizeMismatch {
                expected: self.src_size,
                actual: src_size,
            });
        }
        let dst_size = ImageSize {
            width: dst.width(),
            height: dst.height(),
        };
        if dst_size != self.dst_size {
            return Err(CameraError::SizeMismatch {
                expected: self.dst_size,
                actual: dst_size,
            });
        }
        let src_px: &[u8] = src;
        let dst_px: &mut [u8] = dst;
        self.remap_slices::<CN>(src_px, dst_px);
        Ok(())
    }

    /// The core: `src` holds `src_size` pixels of CN bytes, `dst` holds `dst_size` pixels.
    fn remap_slices<const CN: usize>(&self, src: &[u8], dst: &mut [u8]) {
        let width = self.dst_size.width as usize;
        let row_len = width * CN;
        let src = Source::<CN> {
            px: &src[..self.src_size.area() * CN],
            width: self.src_size.width as usize,
            height: self.src_size.height as usize,
        };
        #[cfg(target_arch = "x86_64")]
        let use_ssse3 = crate::simd::level() >= crate::simd::CpuLevel::Ssse3Popcnt;
        #[cfg(target_arch = "x86_64")]
        let stream = row_len * self.dst_size.height as usize >= STREAM_MIN_BYTES;
        dst[..row_len * self.dst_size.height as usize]
            .par_chunks_mut(row_len * ROWS_PER_TASK)
            .enumerate()
            .for_each(|(band, rows)| {
                // Scratch of the portable fixed-point kernel, allocated only if it runs.
                let mut packed = Vec::new();
                for (k, row) in rows.chunks_exact_mut(row_len).enumerate() {
                    let y = band * ROWS_PER_TASK + k;
                    let range = y * width..(y + 1) * width;
                    let ofs = &self.ofs[range.clone()];
                    match &self.weights {
                        Weights::Fixed(w) => {
                            let w = &w[range.clone()];
                            #[cfg(target_arch = "x86_64")]
                            let done = match &self.windows {
                                _ if use_ssse3 && CN == 3 => {
                                    let src3 = Source::<3> {
                                        px: src.px,
                                        width: src.width,
                                        height: src.height,
                                    };
                                    let win = self.windows.as_ref().map(|win| {
                                        let blocks = width / GRAY_BLOCK;
                                        (
                                            &win.gray_base[y * blocks..(y + 1) * blocks],
                                            &win.gray_rel[range.clone()],
                                        )
                                    });
                                    // SAFETY: the CPU has SSSE3 (checked before the loop);
                                    // `ofs` comes from `classify` and the windows from
                                    // `fixed_from_rows` for this table's source size (checked
                                    // against the image by `remap_image`), as
                                    // `ssse3::rgb_row` requires.
                                    unsafe { ssse3::rgb_row(&src3, ofs, w, win, stream, row) };
                                    true
                                }
                                Some(win) if use_ssse3 && CN == 1 => {
                                    let base = &win.gray_base
                                        [y * (width / GRAY_BLOCK)..(y + 1) * (width / GRAY_BLOCK)];
                                    // SAFETY: the CPU has SSSE3 (checked before the loop), and
                                    // the windows were built by `fixed_from_rows` for this
                                    // table's source size (checked against the image by
                                    // `remap_image`), as `ssse3::fixed_row` requires.
                                    unsafe {
                                        ssse3::fixed_row::<CN>(
                                            &src,
                                            ofs,
                                            w,
                                            base,
                                            &win.gray_rel[range.clone()],
                                            row,
                                        )
                                    };
                                    true
                                }
                                _ => false,
                            };
                            #[cfg(not(target_arch = "x86_64"))]
                            let done = false;
                            if !done {
                                if packed.len() < row_len {
                                    packed.resize(row_len, 0);
                                }
                                fixed_row_any::<CN>(&src, ofs, w, row, &mut packed);
                            }
                        }
                        Weights::Float(w) => {
                            let w = &w[range.clone()];
                            float_row_any::<CN>(&src, ofs, w, row);
                        }
                    }
                    let parts = &self.partial
                        [self.partial_rows[y] as usize..self.partial_rows[y + 1] as usize];
                    for p in parts {
                        let i = y * width + p.x as usize;
                        let out = &mut row[p.x as usize * CN..(p.x as usize + 1) * CN];
                        match &self.weights {
                            Weights::Fixed(w) => src.fixed_checked(p.ix, p.iy, w[i], out),
                            Weights::Float(w) => src.float_checked(p.ix, p.iy, w[i], out),
                        }
                    }
                }
            });
    }
}

/// A source image as a slice of `width * height` pixels of CN bytes.
struct Source<'a, const CN: usize> {
    px: &'a [u8],
    width: usize,
    height: usize,
}

impl<const CN: usize> Source<'_, CN> {
    /// True when some pixel has its whole 2x2 neighbourhood inside (width, height >= 2).
    #[inline(always)]
    fn has_interior(&self) -> bool {
        self.width >= 2 && self.height >= 2
    }

    /// The four neighbours of channel c of top-left pixel offset `o` (pixels).
    ///
    /// # Safety
    /// `o` must be `iy * width + ix` with `0 <= ix < width - 1` and `0 <= iy < height - 1`,
    /// and `px.len() == width * height * CN`: then the bottom-right neighbour's last byte,
    /// `((iy + 1) * width + ix + 1) * CN + CN - 1`, is at most `width * height * CN - 1`.
    #[inline(always)]
    unsafe fn quad(&self, o: usize, c: usize) -> [u32; 4] {
        let a = o * CN + c;
        let b = a + self.width * CN;
        debug_assert!(b + CN < self.px.len());
        // SAFETY: guaranteed by the caller, see above.
        unsafe {
            [
                *self.px.get_unchecked(a) as u32,
                *self.px.get_unchecked(a + CN) as u32,
                *self.px.get_unchecked(b) as u32,
                *self.px.get_unchecked(b + CN) as u32,
            ]
        }
    }

    /// Packs the 2x2 neighbourhood of each channel of top-left pixel offset `o` (pixels) into
    /// `out[c]` = p00 | p01 << 8 | p10 << 16 | p11 << 24.
    ///
    /// # Safety
    /// As [`Source::quad`].
    #[inline(always)]
    unsafe fn gather(&self, o: usize, out: &mut [u32]) {
        let a = o * CN;
        let b = a + self.width * CN;
        debug_assert!(b + 2 * CN <= self.px.len());
        let p = self.px.as_ptr();
        if CN == 1 {
            // SAFETY: bytes a, a + 1, b, b + 1 are inside `px` (the caller's guarantee, see
            // `quad`); unaligned reads of u16 are allowed by `read_unaligned`.
            let (t, d) = unsafe {
                (
                    (p.add(a) as *const u16).read_unaligned(),
                    (p.add(b) as *const u16).read_unaligned(),
                )
            };
            out[0] = u16::from_le(t) as u32 | (u16::from_le(d) as u32) << 16;
        } else if b + 8 <= self.px.len() {
            // SAFETY: a + 8 <= b + 8 <= px.len() was just checked, so both 8-byte reads are
            // inside `px`; `read_unaligned` has no alignment requirement.
            let (t, d) = unsafe {
                (
                    u64::from_le((p.add(a) as *const u64).read_unaligned()),
                    u64::from_le((p.add(b) as *const u64).read_unaligned()),
                )
            };
            for (c, v) in out.iter_mut().enumerate() {
                let (s0, s1) = (8 * c as u32, 8 * (c + CN) as u32);
                *v = ((t >> s0) & 0xff) as u32
                    | (((t >> s1) & 0xff) as u32) << 8
                    | (((d >> s0) & 0xff) as u32) << 16
                    | (((d >> s1) & 0xff) as u32) << 24;
            }
        } else {
            for (c, v) in out.iter_mut().enumerate() {
                // SAFETY: as in `quad`, whose contract the caller upholds.
                let [p00, p01, p10, p11] = unsafe { self.quad(o, c) };
                *v = p00 | p01 << 8 | p10 << 16 | p11 << 24;
            }
        }
    }

    /// Neighbour value with the constant border 0.
    #[inline]
    fn at(&self, x: i32, y: i32, c: usize) -> u32 {
        if x >= 0 && y >= 0 && (x as usize) < self.width && (y as usize) < self.height {
            self.px[(y as usize * self.width + x as usize) * CN + c] as u32
        } else {
            0
        }
    }

    fn checked_quad(&self, ix: i32, iy: i32, c: usize) -> [u32; 4] {
        [
            self.at(ix, iy, c),
            self.at(ix + 1, iy, c),
            self.at(ix, iy + 1, c),
            self.at(ix + 1, iy + 1, c),
        ]
    }

    fn fixed_checked(&self, ix: i32, iy: i32, frac: u16, out: &mut [u8]) {
        for (c, o) in out.iter_mut().enumerate() {
            *o = fixed_blend(self.checked_quad(ix, iy, c), frac);
        }
    }

    fn float_checked(&self, ix: i32, iy: i32, ab: [f32; 2], out: &mut [u8]) {
        for (c, o) in out.iter_mut().enumerate() {
            *o = float_blend(self.checked_quad(ix, iy, c), ab);
        }
    }
}

/// OpenCV's fixed-point bilinear blend of p00, p01, p10, p11 at fraction index `frac`.
#[inline(always)]
fn fixed_blend(p: [u32; 4], frac: u16) -> u8 {
    let mask = (INTER_TAB_SIZE - 1) as u32;
    let one = INTER_TAB_SIZE as u32;
    let ax = frac as u32 & mask;
    let ay = (frac as u32 >> INTER_BITS) & mask;
    let h0 = (one - ax) * p[0] + ax * p[1];
    let h1 = (one - ax) * p[2] + ax * p[3];
    let s = (one - ay) * h0 + ay * h1;
    // s <= 1024 * 255, so the shifted value is at most 255.
    ((s + (1 << (2 * INTER_BITS - 1))) >> (2 * INTER_BITS)) as u8
}

/// OpenCV ≥ 4.11's float bilinear blend (fused multiply-adds, round half to even).
#[inline(always)]
fn float_blend(p: [u32; 4], [alpha, beta]: [f32; 2]) -> u8 {
    let [p00, p01, p10, p11] = p.map(|v| v as f32);
    let v0 = alpha.mul_add(p01 - p00, p00);
    let v1 = alpha.mul_add(p11 - p10, p10);
    let v = beta.mul_add(v1 - v0, v0);
    v.round_ties_even().clamp(0.0, 255.0) as u8
}

/// The interior pass of one row, in two phases so that the arithmetic vectorises:
/// 1. gather: per pixel and channel, the 2x2 neighbourhood packed into one `u32`
///    (p00 | p01 << 8 | p10 << 16 | p11 << 24), 0 for pixels that are not interior (the
///    border pass fixes the partial ones);
/// 2. blend: lane-wise integer arithmetic over the packed values and the fractions.
///
/// `packed` is scratch space of at least `ofs.len() * CN` values.
#[inline(always)]
fn fixed_row<const CN: usize>(
    src: &Source<CN>,
    ofs: &[u32],
    frac: &[u16],
    row: &mut [u8],
    packed: &mut [u32],
) {
    if !src.has_interior() {
        row.fill(0);
        return;
    }
    let packed = &mut packed[..ofs.len() * CN];
    for (quad, &o) in packed.chunks_exact_mut(CN).zip(ofs) {
        if o < PARTIAL {
            // SAFETY: offsets below PARTIAL come from `classify`, which returns them only for
            // 0 <= ix < width - 1 and 0 <= iy < height - 1 of this source size (checked against
            // the image by `remap_image`), as `gather` requires.
            unsafe { src.gather(o as usize, quad) };
        } else {
            quad.fill(0);
        }
    }
    for ((out, quad), &f) in row
        .chunks_exact_mut(CN)
        .zip(packed.chunks_exact(CN))
        .zip(frac)
    {
        for (v, &q) in out.iter_mut().zip(quad) {
            *v = fixed_blend_packed(q, f);
        }
    }
}

/// [`fixed_blend`] on a packed neighbourhood (p00 | p01 << 8 | p10 << 16 | p11 << 24), written
/// with differences so that it is a handful of lane-wise operations.
#[inline(always)]
fn fixed_blend_packed(q: u32, frac: u16) -> u8 {
    let p00 = (q & 0xff) as i32;
    let p01 = ((q >> 8) & 0xff) as i32;
    let p10 = ((q >> 16) & 0xff) as i32;
    let p11 = (q >> 24) as i32;
    let ax = (frac & 31) as i32;
    let ay = ((frac >> INTER_BITS) & 31) as i32;
    let h0 = (p00 << INTER_BITS) + ax * (p01 - p00);
    let h1 = (p10 << INTER_BITS) + ax * (p11 - p10);
    let s = (h0 << INTER_BITS) + ay * (h1 - h0);
    // 0 <= s <= 1024 * 255: the result is in 0..=255.
    ((s + (1 << (2 * INTER_BITS - 1))) >> (2 * INTER_BITS)) as u8
}

crate::simd::twin! {
    /// [`fixed_row`], compiled for AVX2 + FMA when the CPU has them.
    fn fixed_row_any[const CN: usize](
        src: &Source<CN>,
        ofs: &[u32],
        frac: &[u16],
        row: &mut [u8],
        packed: &mut [u32],
    ) {
        fixed_row::<CN>(src, ofs, frac, row, packed)
    }
}

#[inline(always)]
fn float_row<const CN: usize>(src: &Source<CN>, ofs: &[u32], ab: &[[f32; 2]], row: &mut [u8]) {
    for ((out, &o), &w) in row.chunks_exact_mut(CN).zip(ofs).zip(ab) {
        if o < PARTIAL {
            for (c, v) in out.iter_mut().enumerate() {
                // SAFETY: as in `fixed_row`.
                *v = float_blend(unsafe { src.quad(o as usize, c) }, w);
            }
        } else {
            out.fill(0);
        }
    }
}

crate::simd::twin! {
    /// [`float_row`], compiled for AVX2 + FMA (hardware fused multiply-add) when the CPU has
    /// them.
    fn float_row_any[const CN: usize](
        src: &Source<CN>,
        ofs: &[u32],
        ab: &[[f32; 2]],
        row: &mut [u8],
    ) {
        float_row::<CN>(src, ofs, ab, row)
    }
}

/// The fixed-point interior pass with SSSE3 byte shuffles on source windows.
#[cfg(target_arch = "x86_64")]
mod ssse3 {
    use super::{
        fixed_blend_packed, Source, GRAY_BLOCK, NEXT_ROW, NO_WINDOW, PARTIAL, PREFETCH_AHEAD,
        TWO_ROWS,
    };
    use std::arch::x86_64::*;

    /// OpenCV's blend of eight values: `top`/`bottom` hold byte pairs (p00, p01) / (p10, p11),
    /// `wx` byte pairs (32 - ax, ax), `wy` 16-bit values (32 - ay) and ay for the low and high
    /// four values. Returns 8 results as 16-bit lanes.
    #[inline(always)]
    unsafe fn blend8(
        top: __m128i,
        bottom: __m128i,
        wx: __m128i,
        wy_lo: __m128i,
        wy_hi: __m128i,
    ) -> __m128i {
        // SAFETY: plain SSSE3 arithmetic; the caller runs with SSSE3 enabled.
        unsafe {
            // Unsigned pixel times signed weight: p00 (32 - ax) + p01 ax <= 8160, no saturation.
            let h0 = _mm_maddubs_epi16(top, wx);
            let h1 = _mm_maddubs_epi16(bottom, wx);
            let lo = _mm_madd_epi16(_mm_unpacklo_epi16(h0, h1), wy_lo);
            let hi = _mm_madd_epi16(_mm_unpackhi_epi16(h0, h1), wy_hi);
            let round = _mm_set1_epi32(512);
            let lo = _mm_srli_epi32::<10>(_mm_add_epi32(lo, round));
            let hi = _mm_srli_epi32::<10>(_mm_add_epi32(hi, round));
            _mm_packs_epi32(lo, hi)
        }
    }

    /// (32 - a) | a << 8 and the (32 - a, a) 16-bit pairs for eight 5-bit fractions.
    #[inline(always)]
    unsafe fn weights(a: __m128i) -> (__m128i, __m128i, __m128i) {
        // SAFETY: plain SSE2 arithmetic.
        unsafe {
            let na = _mm_sub_epi16(_mm_set1_epi16(32), a);
            (
                _mm_or_si128(na, _mm_slli_epi16::<8>(a)),
                _mm_unpacklo_epi16(na, a),
                _mm_unpackhi_epi16(na, a),
            )
        }
    }

    /// One pixel by the scalar path.
    #[inline(always)]
    fn pixel<const CN: usize>(src: &Source<CN>, o: u32, f: u16, out: &mut [u8]) {
        if o < PARTIAL {
            let mut quad = [0u32; 4];
            // SAFETY: interior offset from `classify`, as `Source::gather` requires.
            unsafe { src.gather(o as usize, &mut quad[..CN]) };
            for (v, &q) in out.iter_mut().zip(&quad[..CN]) {
                *v = fixed_blend_packed(q, f);
            }
        } else {
            out.fill(0);
        }
    }

    /// Byte offsets from an RGB window start, indexed by a `rel` byte (column in the window
    /// plus [`NEXT_ROW`]): `3 * column`, plus `stride` for the second row.
    #[inline(always)]
    fn rel_offsets(stride: usize) -> [usize; 256] {
        let mut lut = [0usize; 256];
        for (r, v) in lut.iter_mut().enumerate() {
            let r = r as u8;
            *v = 3 * (r & !NEXT_ROW) as usize + if r & NEXT_ROW != 0 { stride } else { 0 };
        }
        lut
    }

    /// Bilinear weights of eight pixels from their fraction indices `f` (eight `u16`): `wy`
    /// holds per pixel the bytes (32 - ay, ay), `wx[h]` the word pairs (32 - ax, ax) of
    /// pixels 4h..4h + 4.
    struct Weights8 {
        wy: __m128i,
        wx: [__m128i; 2],
    }

    #[inline(always)]
    unsafe fn weights8(f: __m128i) -> Weights8 {
        // SAFETY: plain SSE2 arithmetic.
        unsafe {
            let m31 = _mm_set1_epi16(31);
            let c32 = _mm_set1_epi16(32);
            let ax = _mm_and_si128(f, m31);
            let ay = _mm_and_si128(_mm_srli_epi16::<5>(f), m31);
            let nx = _mm_sub_epi16(c32, ax);
            Weights8 {
                wy: _mm_or_si128(_mm_sub_epi16(c32, ay), _mm_slli_epi16::<8>(ay)),
                wx: [_mm_unpacklo_epi16(nx, ax), _mm_unpackhi_epi16(nx, ax)],
            }
        }
    }

    /// OpenCV's blend of four RGB pixels, pixels 4H..4H + 4 of the eight of `w`: per pixel
    /// i, `p + a[i]` is its top-left neighbour (the 8 bytes there are the top-left and
    /// top-right neighbours) and `p + a[i] + stride` its bottom-left one. The 8-byte loads
    /// are interleaved into vertical byte pairs (p00, p10), `pmaddubsw` with (32 - ay, ay)
    /// gives the column blends, `pshufb` pairs them per channel and `pmaddwd` with
    /// (32 - ax, ax) gives OpenCV's sum `S` (the same integer in either order, bilinear
    /// weights being products), then `(S + 2⁹) >> 10`. Returns the twelve result bytes in
    /// pixel order; bytes 12..16 are zero.
    ///
    /// # Safety
    /// SSSE3; the 8 bytes at `p + a[i]` and at `p + a[i] + stride` must be readable.
    #[inline(always)]
    unsafe fn rgb4<const H: usize>(
        p: *const u8,
        a: [usize; 4],
        stride: usize,
        w: &Weights8,
    ) -> __m128i {
        // SAFETY: the loads are readable by the caller's guarantee; the rest is SSSE3
        // arithmetic, available by the caller's guarantee.
        unsafe {
            let round = _mm_set1_epi32(512);
            // From words v0r v0g v0b v1r v1g v1b: the pairs (v0c, v1c) of the first k channels
            // at the start of a register (lo) or of the last k at its end (hi).
            let pair_lo3 = _mm_setr_epi8(0, 1, 6, 7, 2, 3, 8, 9, 4, 5, 10, 11, -1, -1, -1, -1);
            let pair_hi1 =
                _mm_setr_epi8(-1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, 0, 1, 6, 7);
            let pair_lo2 = _mm_setr_epi8(2, 3, 8, 9, 4, 5, 10, 11, -1, -1, -1, -1, -1, -1, -1, -1);
            let pair_hi2 = _mm_setr_epi8(-1, -1, -1, -1, -1, -1, -1, -1, 0, 1, 6, 7, 2, 3, 8, 9);
            let pair_lo1 =
                _mm_setr_epi8(4, 5, 10, 11, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1, -1);
            let pair_hi3 = _mm_setr_epi8(-1, -1, -1, -1, 0, 1, 6, 7, 2, 3, 8, 9, 4, 5, 10, 11);
            // Column blends of pixel i: words v0r v0g v0b v1r v1g v1b (and two unused); the
            // `pshufb` repeats pixel k's (32 - ay, ay) in every byte pair.
            let cols = |i: usize| {
                let k = (4 * H + i) as i16;
                let wy = _mm_shuffle_epi8(w.wy, _mm_set1_epi16((2 * k) | (2 * k + 1) << 8));
                let t = _mm_loadl_epi64(p.add(a[i]) as *const __m128i);
                let b = _mm_loadl_epi64(p.add(a[i] + stride) as *const __m128i);
                _mm_maddubs_epi16(_mm_unpacklo_epi8(t, b), wy)
            };
            let (va, vb, vc, vd) = (cols(0), cols(1), cols(2), cols(3));
            // The twelve (v0, v1) pairs in output order, four per register, so that three
            // `pmaddwd` give the sums of A.rgb B.r | B.gb C.rg | C.b D.rgb.
            let sh = _mm_shuffle_epi8;
            let r1 = _mm_or_si128(sh(va, pair_lo3), sh(vb, pair_hi1));
            let r2 = _mm_or_si128(sh(vb, pair_lo2), sh(vc, pair_hi2));
            let r3 = _mm_or_si128(sh(vc, pair_lo1), sh(vd, pair_hi3));
            let sum = |r: __m128i, w: __m128i| {
                _mm_srli_epi32::<10>(_mm_add_epi32(_mm_madd_epi16(r, w), round))
            };
            let wx = w.wx[H];
            let s1 = sum(r1, _mm_shuffle_epi32::<0x40>(wx));
            let s2 = sum(r2, _mm_shuffle_epi32::<0xa5>(wx));
            let s3 = sum(r3, _mm_shuffle_epi32::<0xfe>(wx));
            let s4 = _mm_setzero_si128();
            _mm_packus_epi16(_mm_packs_epi32(s1, s2), _mm_packs_epi32(s3, s4))
        }
    }

    /// Four pixels x..x + 4 from their table offsets (the scalar path for any that is not
    /// interior), stored at `row[3 x..]` (16-byte store when it fits: bytes 12..16 land on
    /// the next pixel, rewritten later).
    ///
    /// # Safety
    /// As [`rgb_row`]; `x + 4 <= ofs.len(), frac.len(), row.len() / 3`.
    #[inline(always)]
    unsafe fn rgb4_ofs(src: &Source<3>, ofs: &[u32], frac: &[u16], row: &mut [u8], x: usize) {
        let o = [ofs[x], ofs[x + 1], ofs[x + 2], ofs[x + 3]];
        if o[0].max(o[1]).max(o[2]).max(o[3]) >= PARTIAL {
            for k in x..x + 4 {
                pixel(src, ofs[k], frac[k], &mut row[k * 3..k * 3 + 3]);
            }
            return;
        }
        let p = src.px.as_ptr();
        let stride = src.width * 3;
        // SAFETY: interior offsets (the caller's guarantee, see `rgb_row`), `frac` indices
        // x..x + 4 are in range; the store is checked against `row.len()`.
        unsafe {
            // A prefetch is only a hint, any address is allowed.
            if let Some(&q) = ofs.get(x + PREFETCH_AHEAD) {
                if q < PARTIAL {
                    let a = p.wrapping_add(q as usize * 3);
                    _mm_prefetch::<_MM_HINT_T0>(a as *const i8);
                    _mm_prefetch::<_MM_HINT_T0>(a.wrapping_add(stride) as *const i8);
                }
            }
            let w = weights8(_mm_loadl_epi64(frac.as_ptr().add(x) as *const __m128i));
            let out = rgb4::<0>(p, o.map(|o| o as usize * 3), stride, &w);
            let dst = row.as_mut_ptr().add(x * 3);
            if x * 3 + 16 <= row.len() {
                _mm_storeu_si128(dst as *mut __m128i, out);
            } else {
                let mut tmp = [0u8; 16];
                _mm_storeu_si128(tmp.as_mut_ptr() as *mut __m128i, out);
                row[x * 3..x * 3 + 12].copy_from_slice(&tmp[..12]);
            }
        }
    }

    /// The interior pass of one RGB row. With the table's grey windows (`win`: this row's
    /// block bases and `rel` bytes) the pixels of two blocks (16 pixels, 48 output bytes) are
    /// done at a time, their source addresses taken from the window base and the `rel`
    /// byte (3.5 table bytes per pixel instead of the 6 of offset plus fraction: the kernel is
    /// bound by memory traffic); with `stream` and a 16-byte aligned row, those 48 bytes are
    /// written with non-temporal stores, which skip reading the destination lines into the
    /// cache first. Blocks without a window, the row's tail and tables without windows go
    /// four pixels at a time through the offsets. Source rows are prefetched
    /// [`PREFETCH_AHEAD`] pixels ahead: without it the loads wait on memory (measured: about
    /// twice as slow).
    ///
    /// # Safety
    /// The CPU must support SSSE3; every offset below `PARTIAL` in `ofs` must come from
    /// `classify` for this source size: then `o + width + FAST_READ_SLACK <= width * height`
    /// (pixels), so the 8-byte reads at bytes `3 o` and `3 o + 3 width` are inside `src.px`.
    /// `win`, if given, must be this row's entries of the table's `Windows`: a block base
    /// other than `NO_WINDOW` means all 8 pixels of the block are interior and, for each,
    /// `(base & !TWO_ROWS) + (rel & !NEXT_ROW) + width * (rel has NEXT_ROW)` is its offset.
    #[target_feature(enable = "ssse3")]
    pub(super) unsafe fn rgb_row(
        src: &Source<3>,
        ofs: &[u32],
        frac: &[u16],
        win: Option<(&[u32], &[u8])>,
        stream: bool,
        row: &mut [u8],
    ) {
        let n = ofs.len().min(frac.len()).min(row.len() / 3);
        let stride = src.width * 3;
        let p = src.px.as_ptr();
        let mut x = 0;
        if let Some((base, rel)) = win {
            let lut = rel_offsets(stride);
            let group = 2 * GRAY_BLOCK;
            let n16 = n.min(rel.len()).min(base.len() * GRAY_BLOCK);
            let aligned = stream && (row.as_ptr() as usize).is_multiple_of(16);
            while x + group <= n16 {
                let j = x / GRAY_BLOCK;
                let (b0, b1) = (base[j], base[j + 1]);
                if b0 == NO_WINDOW || b1 == NO_WINDOW {
                    for k in (x..x + group).step_by(4) {
                        // SAFETY: as this function, k + 4 <= n.
                        unsafe { rgb4_ofs(src, ofs, frac, row, k) };
                    }
                    x += group;
                    continue;
                }
                // SAFETY: SSSE3 is available (the caller's guarantee). Windowed blocks hold
                // interior pixels whose offsets are `base + lut[rel]` (the function's
                // contract), so the loads are those `rgb4_ofs` would do; `frac` and `rel`
                // reads cover x..x + 16 <= n16; the 48-byte store is at 3 x..3 x + 48 <=
                // row.len(), aligned to 16 bytes when streamed (row start aligned, 3 x a
                // multiple of 48).
                unsafe {
                    // A prefetch is only a hint, any address is allowed.
                    if let Some(&q) = base.get(j + PREFETCH_AHEAD / GRAY_BLOCK) {
                        if q != NO_WINDOW {
                            let a = p.wrapping_add((q & !TWO_ROWS) as usize * 3);
                            _mm_prefetch::<_MM_HINT_T0>(a as *const i8);
                            _mm_prefetch::<_MM_HINT_T0>(a.wrapping_add(stride) as *const i8);
                            if q & TWO_ROWS != 0 {
                                let a2 = a.wrapping_add(2 * stride);
                                _mm_prefetch::<_MM_HINT_T0>(a2 as *const i8);
                            }
                        }
                    }
                    let at = |b: u32, k: usize| {
                        let a = (b & !TWO_ROWS) as usize * 3 + lut[*rel.get_unchecked(k) as usize];
                        debug_assert_eq!(a, ofs[k] as usize * 3);
                        a
                    };
                    let w0 = weights8(_mm_loadu_si128(frac.as_ptr().add(x) as *const __m128i));
                    let w1 = weights8(_mm_loadu_si128(frac.as_ptr().add(x + 8) as *const __m128i));
                    let q0 = rgb4::<0>(
                        p,
                        [at(b0, x), at(b0, x + 1), at(b0, x + 2), at(b0, x + 3)],
                        stride,
                        &w0,
                    );
                    let q1 = rgb4::<1>(
                        p,
                        [at(b0, x + 4), at(b0, x + 5), at(b0, x + 6), at(b0, x + 7)],
                        stride,
                        &w0,
                    );
                    let q2 = rgb4::<0>(
                        p,
                        [at(b1, x + 8), at(b1, x + 9), at(b1, x + 10), at(b1, x + 11)],
                        stride,
                        &w1,
                    );
                    let q3 = rgb4::<1>(
                        p,
                        [
                            at(b1, x + 12),
                            at(b1, x + 13),
                            at(b1, x + 14),
                            at(b1, x + 15),
                        ],
                        stride,
                        &w1,
                    );
                    // Four 12-byte results into three 16-byte registers (their bytes 12..16
                    // are zero).
                    let o0 = _mm_or_si128(q0, _mm_slli_si128::<12>(q1));
                    let o1 = _mm_or_si128(_mm_srli_si128::<4>(q1), _mm_slli_si128::<8>(q2));
                    let o2 = _mm_or_si128(_mm_srli_si128::<8>(q2), _mm_slli_si128::<4>(q3));
                    let dst = row.as_mut_ptr().add(x * 3) as *mut __m128i;
                    if aligned {
                        _mm_stream_si128(dst, o0);
                        _mm_stream_si128(dst.add(1), o1);
                        _mm_stream_si128(dst.add(2), o2);
                    } else {
                        _mm_storeu_si128(dst, o0);
                        _mm_storeu_si128(dst.add(1), o1);
                        _mm_storeu_si128(dst.add(2), o2);
                    }
                }
                x += group;
            }
            if aligned {
                // Orders the streamed stores before the border pass and before the row is
                // handed back to other threads. (Newer compilers call it safely from this
                // `target_feature` function; the oldest of rust-version needs the block.)
                #[allow(unused_unsafe)]
                // SAFETY: SSE2 is part of x86-64; a fence has no precondition.
                unsafe {
                    _mm_sfence()
                };
            }
        }
        while x + 4 <= n {
            // SAFETY: as this function, x + 4 <= n.
            unsafe { rgb4_ofs(src, ofs, frac, row, x) };
            x += 4;
        }
        for k in x..n {
            pixel(src, ofs[k], frac[k], &mut row[k * 3..k * 3 + 3]);
        }
    }

    /// The interior pass of one grey row (see `super::fixed_row`); CN must be 1.
    ///
    /// # Safety
    /// The CPU must support SSSE3; `base` and `rel` must be this row's entries of a
    /// `Windows` built for this table and source size: then every window start `b` satisfies
    /// `(b + 2 * width) * CN + 16 <= src.px.len()`, so the three 16-byte loads per block are
    /// inside `src.px`, and every shuffle index is below 16.
    #[target_feature(enable = "ssse3")]
    pub(super) unsafe fn fixed_row<const CN: usize>(
        src: &Source<CN>,
        ofs: &[u32],
        frac: &[u16],
        base: &[u32],
        rel: &[u8],
        row: &mut [u8],
    ) {
        let block = GRAY_BLOCK;
        let n = ofs.len().min(frac.len()).min(rel.len()).min(row.len() / CN);
        let stride = src.width * CN;
        let p = src.px.as_ptr();
        let mut x = 0;
        for &b in base {
            if x + block > n {
                break;
            }
            if b == NO_WINDOW {
                for k in x..x + block {
                    pixel(src, ofs[k], frac[k], &mut row[k * CN..(k + 1) * CN]);
                }
                x += block;
                continue;
            }
            // SAFETY: SSSE3 is available (the caller's guarantee); the three 16-byte loads
            // start at `b * CN + {0, 1, 2} * stride`, inside `src.px` by the function's
            // contract; `rel` and `frac` reads are at x..x + block <= n; stores are checked
            // against `row.len()`.
            unsafe {
                let two_rows = b & TWO_ROWS != 0;
                let a = (b & !TWO_ROWS) as usize * CN;
                let row0 = _mm_loadu_si128(p.add(a) as *const __m128i);
                let row1 = _mm_loadu_si128(p.add(a + stride) as *const __m128i);
                let row2 = if two_rows {
                    _mm_loadu_si128(p.add(a + 2 * stride) as *const __m128i)
                } else {
                    row1
                };
                let next = _mm_set1_epi8(NEXT_ROW as i8);
                // Pairs (p00, p01) and (p10, p11) picked by `idx`, whose NEXT_ROW bits choose
                // rows (1, 2) instead of (0, 1).
                let pick = |idx: __m128i| {
                    if !two_rows {
                        return (_mm_shuffle_epi8(row0, idx), _mm_shuffle_epi8(row1, idx));
                    }
                    let m = _mm_cmpeq_epi8(_mm_and_si128(idx, next), next);
                    let (a0, a1, a2) = (
                        _mm_shuffle_epi8(row0, idx),
                        _mm_shuffle_epi8(row1, idx),
                        _mm_shuffle_epi8(row2, idx),
                    );
                    (
                        _mm_or_si128(_mm_andnot_si128(m, a0), _mm_and_si128(m, a1)),
                        _mm_or_si128(_mm_andnot_si128(m, a1), _mm_and_si128(m, a2)),
                    )
                };
                let m31 = _mm_set1_epi16(31);
                let r = _mm_loadl_epi64(rel.as_ptr().add(x) as *const __m128i);
                let idx = _mm_unpacklo_epi8(r, _mm_add_epi8(r, _mm_set1_epi8(1)));
                let f = _mm_loadu_si128(frac.as_ptr().add(x) as *const __m128i);
                let (wx, _, _) = weights(_mm_and_si128(f, m31));
                let (_, wy_lo, wy_hi) = weights(_mm_and_si128(_mm_srli_epi16::<5>(f), m31));
                let (top, bot) = pick(idx);
                let v = blend8(top, bot, wx, wy_lo, wy_hi);
                _mm_storel_epi64(
                    row.as_mut_ptr().add(x) as *mut __m128i,
                    _mm_packus_epi16(v, v),
                );
            }
            x += block;
        }
        for k in x..n {
            pixel(src, ofs[k], frac[k], &mut row[k * CN..(k + 1) * CN]);
        }
    }
}

/// Rounds one float coordinate pair to OpenCV's fixed point and gives the interpolation of
/// a 2x2 patch `p` there: used by the tests to state the formula independently.
#[cfg(test)]
fn fixed_at(p: [u32; 4], u: f64, v: f64) -> u8 {
    let (_, frac) = fixed_from_coords(u, v);
    fixed_blend(p, frac)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::map::OUTSIDE_COORD;

    /// OpenCV's weight table (`initInterTab2D`, INTER_LINEAR, fixed point) built the way
    /// OpenCV builds it, including the 32767/1 quirk of the zero fraction.
    fn opencv_table(frac: u16) -> [i32; 4] {
        let (ax, ay) = ((frac & 31) as f32 / 32.0, (frac >> 5) as f32 / 32.0);
        let tx = [1.0 - ax, ax];
        let ty = [1.0 - ay, ay];
        let mut w = [0i32; 4];
        for k1 in 0..2 {
            for k2 in 0..2 {
                w[k1 * 2 + k2] = ((ty[k1] * tx[k2] * 32768.0).round() as i32).min(32767);
            }
        }
        let sum: i32 = w.iter().sum();
        if sum != 32768 {
            w[3] += 32768 - sum;
        }
        w
    }

    #[test]
    fn fixed_blend_equals_opencv_table_for_every_fraction_and_patch() {
        let patches = [
            [0, 255, 255, 0],
            [255, 255, 255, 255],
            [17, 200, 3, 99],
            [1, 0, 0, 0],
            [0, 0, 0, 255],
        ];
        for frac in 0..1024u16 {
            let w = opencv_table(frac);
            for p in patches {
                let s: i32 = (0..4).map(|k| w[k] * p[k] as i32).sum();
                let expect = ((s + (1 << 14)) >> 15).clamp(0, 255) as u8;
                assert_eq!(fixed_blend(p, frac), expect, "frac {frac} patch {p:?}");
            }
        }
    }

    fn ramp(w: u32, h: u32) -> GrayImage {
        GrayImage::from_fn(w, h, |x, y| image::Luma([(x * 20 + y * 7) as u8]))
    }

    fn map_from(size: ImageSize, f: impl Fn(u32, u32) -> (f32, f32)) -> UndistortMap {
        let mut mx = Vec::new();
        let mut my = Vec::new();
        for y in 0..size.height {
            for x in 0..size.width {
                let (a, b) = f(x, y);
                mx.push(a);
                my.push(b);
            }
        }
        UndistortMap::from_planes(size, mx, my).expect("test map")
    }

    #[test]
    fn identity_map_copies_the_image() -> Result<(), CameraError> {
        let size = ImageSize::new(9, 6)?;
        let src = ramp(9, 6);
        let map = map_from(size, |x, y| (x as f32, y as f32));
        for interp in [Interpolation::FixedPoint, Interpolation::Float] {
            let t = RemapTable::from_float(&map, size, interp)?;
            assert_eq!(t.remap_gray(&src)?, src, "{interp:?}");
        }
        Ok(())
    }

    #[test]
    fn half_pixel_shift_averages_neighbours() -> Result<(), CameraError> {
        let size = ImageSize::new(6, 4)?;
        let src = ramp(6, 4);
        let map = map_from(size, |x, y| (x as f32 + 0.5, y as f32));
        for interp in [Interpolation::FixedPoint, Interpolation::Float] {
            let out = RemapTable::from_float(&map, size, interp)?.remap_gray(&src)?;
            for x in 0..5 {
                // (a + a + 20) / 2 = a + 10: exact, no rounding question.
                assert_eq!(out.get_pixel(x, 1)[0], src.get_pixel(x, 1)[0] + 10);
            }
            // The last column blends with the border 0: (v + 0) / 2 rounded.
            let v = src.get_pixel(5, 1)[0] as u32;
            let expect = match interp {
                Interpolation::FixedPoint | Interpolation::FixedPointFromFloatMap => {
                    fixed_at([v, 0, 0, 0], 5.5, 1.0)
                }
                Interpolation::Float => (v as f32 / 2.0).round_ties_even() as u8,
            };
            assert_eq!(out.get_pixel(5, 1)[0], expect, "{interp:?}");
        }
        Ok(())
    }

    #[test]
    fn borders_follow_opencv_rules() -> Result<(), CameraError> {
        let size = ImageSize::new(4, 4)?;
        let src = GrayImage::from_pixel(4, 4, image::Luma([200]));
        let cases: [(f32, f32, u8); 6] = [
            (-0.5, 1.0, 100), // half on the left border
            (-1.0, 1.0, 0),   // ix = -1, weight all on the border
            (-1.01, 1.0, 0),  // ix = -2: outside
            (3.0, 1.0, 200),  // last column, zero fraction: the pixel itself
            (3.5, 1.0, 100),  // half beyond the last column
            (4.0, 1.0, 0),    // ix = width: outside
        ];
        for interp in [Interpolation::FixedPoint, Interpolation::Float] {
            for &(x, y, expect) in &cases {
                let map = map_from(size, |_, _| (x, y));
                let out = RemapTable::from_float(&map, size, interp)?.remap_gray(&src)?;
                assert_eq!(out.get_pixel(0, 0)[0], expect, "{interp:?} at ({x}, {y})");
            }
            let map = map_from(size, |_, _| (OUTSIDE_COORD, 1.0));
            let out = RemapTable::from_float(&map, size, interp)?.remap_gray(&src)?;
            assert!(out.pixels().all(|p| p[0] == 0));
        }
        Ok(())
    }

    #[test]
    fn colour_channels_are_remapped_like_grey_planes() -> Result<(), CameraError> {
        let size = ImageSize::new(21, 13)?;
        let rgb = RgbImage::from_fn(21, 13, |x, y| {
            image::Rgb([(x * 11) as u8, (y * 17) as u8, ((x * y) % 251) as u8])
        });
        let map = map_from(size, |x, y| {
            (
                x as f32 * 1.07 - 0.7 + 0.013 * y as f32,
                y as f32 * 0.93 + 0.4,
            )
        });
        for interp in [Interpolation::FixedPoint, Interpolation::Float] {
            let t = RemapTable::from_float(&map, size, interp)?;
            let out = t.remap_rgb(&rgb)?;
            let rgba = image::DynamicImage::ImageRgb8(rgb.clone()).to_rgba8();
            let out4 = t.remap_rgba(&rgba)?;
            for c in 0..3 {
                let plane =
                    GrayImage::from_fn(21, 13, |x, y| image::Luma([rgb.get_pixel(x, y)[c]]));
                let g = t.remap_gray(&plane)?;
                for (x, y, p) in g.enumerate_pixels() {
                    assert_eq!(out.get_pixel(x, y)[c], p[0], "{interp:?} c{c} ({x},{y})");
                    assert_eq!(out4.get_pixel(x, y)[c], p[0]);
                }
            }
        }
        Ok(())
    }

    #[test]
    fn size_mismatch_is_an_error() -> Result<(), CameraError> {
        let size = ImageSize::new(5, 5)?;
        let map = map_from(size, |x, y| (x as f32, y as f32));
        let t = RemapTable::from_float(&map, size, Interpolation::FixedPoint)?;
        assert!(matches!(
            t.remap_gray(&ramp(6, 5)),
            Err(CameraError::SizeMismatch { .. })
        ));
        let mut dst = GrayImage::new(5, 4);
        assert!(matches!(
            t.remap_gray_into(&ramp(5, 5), &mut dst),
            Err(CameraError::SizeMismatch { .. })
        ));
        Ok(())
    }
}

#[cfg(test)]
mod proptests {
    use super::*;
    use proptest::prelude::*;

    /// The fixed-point remap computed the plain way: per pixel and channel, checked reads with
    /// the border 0 and [`fixed_blend`]; the reference for every fast path.
    fn reference(map: &FixedPointMap, src: &[u8], w: usize, h: usize, cn: usize) -> Vec<u8> {
        let mut out = Vec::with_capacity(map.xy().len() * cn);
        for (&[x, y], &f) in map.xy().iter().zip(map.frac()) {
            let (x, y) = (x as i64, y as i64);
            let outside = x < -1 || y < -1 || x >= w as i64 || y >= h as i64;
            for c in 0..cn {
                let at = |xx: i64, yy: i64| {
                    if xx >= 0 && yy >= 0 && (xx as usize) < w && (yy as usize) < h {
                        src[(yy as usize * w + xx as usize) * cn + c] as u32
                    } else {
                        0
                    }
                };
                let p = [at(x, y), at(x + 1, y), at(x, y + 1), at(x + 1, y + 1)];
                out.push(if outside { 0 } else { fixed_blend(p, f) });
            }
        }
        out
    }

    /// A destination of at least [`STREAM_MIN_BYTES`] takes the RGB kernel's streaming
    /// stores (the proptest images are far smaller): still equal to the reference.
    #[test]
    fn large_rgb_remap_with_streaming_stores_equals_the_reference() {
        let (w, h) = (1280usize, 1100usize);
        assert!(w * h * 3 >= STREAM_MIN_BYTES);
        let size = ImageSize::new(w as u32, h as u32).expect("size");
        let (cx, cy) = (w as f32 / 2.0, h as f32 / 2.0);
        let (mut mx, mut my) = (Vec::new(), Vec::new());
        for y in 0..h {
            for x in 0..w {
                // Barrel distortion: curved source rows, borders on every side.
                let (u, v) = ((x as f32 - cx) / cx, (y as f32 - cy) / cx);
                let k = 1.0 + 0.12 * (u * u + v * v);
                mx.push(cx + (x as f32 - cx) * k);
                my.push(cy + (y as f32 - cy) * k);
            }
        }
        let map = UndistortMap::from_planes(size, mx, my).expect("map");
        let fixed = FixedPointMap::from_float(&map);
        let table = RemapTable::from_fixed_point(&fixed, size).expect("table");
        let rgb = RgbImage::from_fn(w as u32, h as u32, |x, y| {
            image::Rgb([(x * 7 + y) as u8, (x ^ y) as u8, (x * y % 253) as u8])
        });
        let out = table.remap_rgb(&rgb).expect("remap").into_raw();
        let want = reference(&fixed, rgb.as_raw(), w, h, 3);
        let diff = out.iter().zip(&want).position(|(a, b)| a != b);
        assert_eq!(diff, None, "first differing byte");
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        /// Smooth maps (an affine map plus a small curvature, as undistortion maps are) and
        /// random images: grey, RGB and RGBA remaps equal the reference, so the window, gather
        /// and border paths agree with the formula everywhere, including across source rows.
        #[test]
        fn fast_paths_equal_the_reference(
            (w, h) in (2usize..70, 2usize..40),
            (dw, dh) in (1usize..70, 1usize..40),
            a in 0.6f32..1.4, b in -0.2f32..0.2, c in -3.0f32..3.0,
            d in -0.2f32..0.2, e in 0.6f32..1.4, f in -3.0f32..3.0,
            k in -0.002f32..0.002,
            seed in any::<u64>(),
        ) {
            let size = ImageSize::new(dw as u32, dh as u32).expect("size");
            let src_size = ImageSize::new(w as u32, h as u32).expect("size");
            let mut mx = Vec::new();
            let mut my = Vec::new();
            for y in 0..dh {
                for x in 0..dw {
                    let (xf, yf) = (x as f32, y as f32);
                    let r2 = (xf - dw as f32 / 2.0).powi(2) + (yf - dh as f32 / 2.0).powi(2);
                    mx.push(a * xf + b * yf + c + k * r2 * xf / 10.0);
                    my.push(d * xf + e * yf + f + k * r2 * yf / 10.0);
                }
            }
            let map = UndistortMap::from_planes(size, mx, my).expect("map");
            let fixed = FixedPointMap::from_float(&map);
            let table = RemapTable::from_fixed_point(&fixed, src_size).expect("table");
            let mut state = seed | 1;
            let mut next = || {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                (state >> 24) as u8
            };
            let rgba: Vec<u8> = (0..w * h * 4).map(|_| next()).collect();
            let rgba = RgbaImage::from_raw(w as u32, h as u32, rgba).expect("image");
            let rgb = image::DynamicImage::ImageRgba8(rgba.clone()).to_rgb8();
            let gray = GrayImage::from_fn(w as u32, h as u32, |x, y| image::Luma([rgba.get_pixel(x, y)[1]]));
            prop_assert_eq!(table.remap_gray(&gray).expect("remap").into_raw(), reference(&fixed, gray.as_raw(), w, h, 1));
            prop_assert_eq!(table.remap_rgb(&rgb).expect("remap").into_raw(), reference(&fixed, rgb.as_raw(), w, h, 3));
            prop_assert_eq!(table.remap_rgba(&rgba).expect("remap").into_raw(), reference(&fixed, rgba.as_raw(), w, h, 4));
        }
    }
}
