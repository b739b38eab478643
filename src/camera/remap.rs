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
//! - [`Interpolation::Float`]: the float kernel of OpenCV's newer `warp_kernels` source
//!   (not what opencv-python 4.14.0 runs for 8-bit images, see the variant): α = x − ⌊x⌋ in `f32`, `v0 = fma(α, p01 − p00, p00)`,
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
//! the weights, so the per-frame loop does no floor, no multiplication for the address and no
//! bounds checks; the few border pixels are fixed in a second, checked pass per row.

use super::map::{fixed_from_coords, FixedPointMap, UndistortMap, INTER_BITS, INTER_TAB_SIZE};
use super::{CameraError, ImageSize};
use image::{GrayImage, ImageBuffer, Pixel, RgbImage, RgbaImage};
use rayon::prelude::*;

/// Rows per rayon task: 16 rows of 1080p (30k pixels) amortise the task overhead while
/// leaving 68 tasks to balance across threads.
const ROWS_PER_TASK: usize = 16;
/// Offset sentinel: the pixel is entirely outside the source (border value).
const OUTSIDE: u32 = u32::MAX;
/// Offset sentinel: part of the 2x2 neighbourhood is outside; fixed in the border pass.
const PARTIAL: u32 = u32::MAX - 1;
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
}

/// Where a top-left neighbour (ix, iy) falls in a `w` x `h` source.
#[inline]
fn classify(ix: i32, iy: i32, w: i32, h: i32) -> u32 {
    if ix >= 0 && iy >= 0 && ix < w - 1 && iy < h - 1 {
        (iy as u32) * (w as u32) + ix as u32
    } else if ix < -1 || iy < -1 || ix >= w || iy >= h {
        OUTSIDE
    } else {
        PARTIAL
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
        check_size(src_size)?;
        check_size(map.size())?;
        let (w, h) = (src_size.width as i32, src_size.height as i32);
        let ofs: Vec<u32> = map
            .xy()
            .par_iter()
            .map(|&[x, y]| classify(x as i32, y as i32, w, h))
            .collect();
        let weights = Weights::Fixed(map.frac().to_vec());
        let xy = map.xy();
        Ok(Self::with_partials(
            src_size,
            map.size(),
            ofs,
            weights,
            |i| (xy[i][0] as i32, xy[i][1] as i32),
        ))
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
        Self {
            src_size,
            dst_size,
            ofs,
            weights,
            partial,
            partial_rows,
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
        let use_fma = std::arch::is_x86_feature_detected!("fma");
        dst[..row_len * self.dst_size.height as usize]
            .par_chunks_mut(row_len * ROWS_PER_TASK)
            .enumerate()
            .for_each(|(band, rows)| {
                for (k, row) in rows.chunks_exact_mut(row_len).enumerate() {
                    let y = band * ROWS_PER_TASK + k;
                    let range = y * width..(y + 1) * width;
                    let ofs = &self.ofs[range.clone()];
                    match &self.weights {
                        Weights::Fixed(w) => fixed_row::<CN>(&src, ofs, &w[range.clone()], row),
                        Weights::Float(w) => {
                            let w = &w[range.clone()];
                            #[cfg(target_arch = "x86_64")]
                            if use_fma {
                                // SAFETY: `float_row_fma` only requires the FMA instructions,
                                // and the running CPU has them (checked before the loop).
                                unsafe { float_row_fma::<CN>(&src, ofs, w, row) };
                            } else {
                                float_row::<CN>(&src, ofs, w, row);
                            }
                            #[cfg(not(target_arch = "x86_64"))]
                            float_row::<CN>(&src, ofs, w, row);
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

#[inline(always)]
fn fixed_row<const CN: usize>(src: &Source<CN>, ofs: &[u32], frac: &[u16], row: &mut [u8]) {
    for ((out, &o), &f) in row.chunks_exact_mut(CN).zip(ofs).zip(frac) {
        if o < PARTIAL {
            for (c, v) in out.iter_mut().enumerate() {
                // SAFETY: offsets below PARTIAL come from `classify`, which returns them only
                // for 0 <= ix < width - 1 and 0 <= iy < height - 1 of this source size (checked
                // against the image by `remap_image`), as `quad` requires.
                *v = fixed_blend(unsafe { src.quad(o as usize, c) }, f);
            }
        } else {
            out.fill(0);
        }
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

/// [`float_row`] compiled with hardware fused multiply-add.
///
/// # Safety
/// The CPU must support FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "fma")]
unsafe fn float_row_fma<const CN: usize>(
    src: &Source<CN>,
    ofs: &[u32],
    ab: &[[f32; 2]],
    row: &mut [u8],
) {
    float_row::<CN>(src, ofs, ab, row)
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
