//! Undistortion maps: OpenCV's `initUndistortRectifyMap`.
//!
//! For every destination pixel (j, i) the map holds the source pixel that lands there:
//! (x, y, w) = (newK · R)⁻¹ · (j, i, 1), then (x/w, y/w) goes through the forward distortion
//! model and the camera matrix K. Everything is computed in `f64`, as OpenCV does, and only
//! the result is stored:
//! - [`UndistortMap`]: two `f32` maps (OpenCV's `CV_32FC1` pair), the form `cv2.remap` takes;
//! - [`FixedPointMap`]: OpenCV's `CV_16SC2` + `CV_16UC1` pair (integer source pixel and a
//!   1/32-pixel fraction index), the form `cv2.undistort` builds internally. It is rounded
//!   from the `f64` coordinates, not from the `f32` map, exactly like OpenCV; rounding the
//!   `f32` map instead moves about 0.2 % of the pixels to the neighbouring 1/32 step.
//!
//! The polynomial is evaluated in OpenCV's Horner order and, on CPUs with AVX2 and FMA, with
//! fused multiply-adds where OpenCV's SIMD code fuses them (elsewhere unfused, about 1e-13
//! pixels away). `tests/opencv_remap.rs` measured both maps identical to OpenCV 4.14's at
//! every sampled pixel of seven cameras. Rows are computed in parallel (rayon), each by a
//! loop specialised for the terms that are non-zero, so that it vectorises.
//!
//! Divergence from OpenCV: the skew entry K[0][1] of the *distorting* camera is used
//! (u = fx x + skew y + cx, as [`CameraModel::pixel_from_normalized`]); OpenCV ignores it. Its
//! calibration always yields skew 0, where both agree.
//!
//! A coordinate that is not finite (a rational model whose denominator vanishes) is stored as
//! [`OUTSIDE_COORD`], far outside every image, so NaN never reaches a map.

use super::{CameraError, CameraModel, ImageSize, Intrinsics};
use nalgebra::Matrix3;
use rayon::prelude::*;

/// Bits of sub-pixel precision in a fixed-point map (OpenCV's `INTER_BITS`).
pub const INTER_BITS: u32 = 5;
/// Sub-pixel steps per pixel (OpenCV's `INTER_TAB_SIZE`, 32).
pub const INTER_TAB_SIZE: i32 = 1 << INTER_BITS;
/// The value stored for a source coordinate that is not finite: far outside every image, so a
/// remap writes the border value there.
pub const OUTSIDE_COORD: f32 = -1.0e6;

/// Destination-to-source maps as two `f32` planes (OpenCV's `CV_32FC1` pair), row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct UndistortMap {
    size: ImageSize,
    map_x: Vec<f32>,
    map_y: Vec<f32>,
}

/// Destination-to-source maps in OpenCV's fixed-point form: `xy` is the integer source pixel
/// (`CV_16SC2`, floor of the coordinate at 1/32 pixel), `frac` is the fraction index
/// `(v & 31) * 32 + (u & 31)` (`CV_16UC1`) where u, v are the coordinates in 1/32 pixel.
#[derive(Debug, Clone, PartialEq)]
pub struct FixedPointMap {
    size: ImageSize,
    xy: Vec<[i16; 2]>,
    frac: Vec<u16>,
}

/// Everything the per-pixel kernel needs, flattened once per map.
#[derive(Debug, Clone, Copy)]
struct MapKernel {
    /// (newK[:, :3] · R)⁻¹, row-major.
    ir: [f64; 9],
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    skew: f64,
    k: [f64; 14],
    rational: bool,
    prism: bool,
    tilt: Option<[f64; 9]>,
    /// True when w does not depend on the column (ir[6] == 0), so 1/w is one division per row.
    affine_rows: bool,
}

impl MapKernel {
    fn new(
        model: &CameraModel,
        new_intrinsics: &Intrinsics,
        rectification: Option<&Matrix3<f64>>,
    ) -> Result<Self, CameraError> {
        model.intrinsics.validate()?;
        new_intrinsics.validate()?;
        let r = rectification.copied().unwrap_or_else(Matrix3::identity);
        if let Some((i, v)) = r.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            return Err(CameraError::NotFinite {
                name: format!("rectification R[{}][{}]", i % 3, i / 3),
                value: *v,
            });
        }
        let m = new_intrinsics.matrix() * r;
        let inv = m.try_inverse().ok_or(CameraError::Singular {
            what: "new camera matrix times rectification",
        })?;
        if inv.iter().any(|v| !v.is_finite()) {
            return Err(CameraError::Singular {
                what: "new camera matrix times rectification",
            });
        }
        let mut ir = [0.0; 9];
        for row in 0..3 {
            for col in 0..3 {
                ir[row * 3 + col] = inv[(row, col)];
            }
        }
        let k = *model.distortion.all_coeffs();
        let tilt = model.distortion.tilt().map(|(t, _)| {
            let mut a = [0.0; 9];
            for row in 0..3 {
                for col in 0..3 {
                    a[row * 3 + col] = t[(row, col)];
                }
            }
            a
        });
        let intr = &model.intrinsics;
        Ok(Self {
            ir,
            fx: intr.fx,
            fy: intr.fy,
            cx: intr.cx,
            cy: intr.cy,
            skew: intr.skew,
            k,
            rational: k[5] != 0.0 || k[6] != 0.0 || k[7] != 0.0,
            prism: k[8..12].iter().any(|&c| c != 0.0),
            tilt,
            affine_rows: ir[6] == 0.0,
        })
    }
}

/// One row of a float map: [`MapKernel::row`], then `f32`, non-finite values replaced.
#[inline(always)]
fn float_row_body<const F: bool>(
    k: &MapKernel,
    i: usize,
    us: &mut [f64],
    vs: &mut [f64],
    mx: &mut [f32],
    my: &mut [f32],
) {
    row_dispatch::<F>(k, i, us, vs);
    for (((mx, my), &u), &v) in mx.iter_mut().zip(my.iter_mut()).zip(&*us).zip(&*vs) {
        let (fu, fv) = (u as f32, v as f32);
        let ok = fu.is_finite() && fv.is_finite();
        *mx = if ok { fu } else { OUTSIDE_COORD };
        *my = if ok { fv } else { OUTSIDE_COORD };
    }
}

/// One row of a fixed-point map: [`MapKernel::row`], then rounding to 1/32 pixel.
#[inline(always)]
fn fixed_row_body<const F: bool>(
    k: &MapKernel,
    i: usize,
    us: &mut [f64],
    vs: &mut [f64],
    xy: &mut [[i16; 2]],
    fr: &mut [u16],
) {
    row_dispatch::<F>(k, i, us, vs);
    for (((p, f), &u), &v) in xy.iter_mut().zip(fr.iter_mut()).zip(&*us).zip(&*vs) {
        (*p, *f) = fixed_from_coords(u, v);
    }
}

/// [`float_row_body`] compiled for AVX2 with fused multiply-adds.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn float_row_avx2(
    k: &MapKernel,
    i: usize,
    us: &mut [f64],
    vs: &mut [f64],
    mx: &mut [f32],
    my: &mut [f32],
) {
    float_row_body::<true>(k, i, us, vs, mx, my)
}

/// [`fixed_row_body`] compiled for AVX2 with fused multiply-adds.
///
/// # Safety
/// The CPU must support AVX2 and FMA.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
unsafe fn fixed_row_avx2(
    k: &MapKernel,
    i: usize,
    us: &mut [f64],
    vs: &mut [f64],
    xy: &mut [[i16; 2]],
    fr: &mut [u16],
) {
    fixed_row_body::<true>(k, i, us, vs, xy, fr)
}

/// Picks the loop without the terms that are zero (each is a compile-time flag, so every
/// loop is branch-free and vectorises).
#[inline(always)]
fn row_dispatch<const F: bool>(k: &MapKernel, i: usize, us: &mut [f64], vs: &mut [f64]) {
    match (k.rational, k.prism, k.tilt.is_some(), k.affine_rows) {
        (false, false, false, true) => row_impl::<false, false, false, false, F>(k, i, us, vs),
        (true, false, false, true) => row_impl::<true, false, false, false, F>(k, i, us, vs),
        (_, _, _, true) => row_impl::<true, true, true, false, F>(k, i, us, vs),
        (false, false, false, false) => row_impl::<false, false, false, true, F>(k, i, us, vs),
        (_, _, _, false) => row_impl::<true, true, true, true, F>(k, i, us, vs),
    }
}

/// `a * b + c`, fused when `F` (the kernel is then compiled with FMA enabled; otherwise
/// `mul_add` would be a libm call).
#[inline(always)]
fn madd<const F: bool>(a: f64, b: f64, c: f64) -> f64 {
    if F {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// The map of one row: (x, y, w) = iR (j, i, 1), then the distortion of (x/w, y/w) in OpenCV's
/// Horner order, then K. The flags drop the rational denominator, the thin-prism terms, the
/// tilt and the per-column 1/w when they are not needed; `F` fuses the multiply-adds where
/// OpenCV's SIMD code (`v_muladd`) fuses them.
#[inline(always)]
fn row_impl<
    const RATIONAL: bool,
    const PRISM: bool,
    const TILT: bool,
    const PERSP: bool,
    const F: bool,
>(
    k: &MapKernel,
    i: usize,
    us: &mut [f64],
    vs: &mut [f64],
) {
    let ir = &k.ir;
    let fi = i as i32 as f64;
    let (x0, y0, w0) = (fi * ir[1] + ir[2], fi * ir[4] + ir[5], fi * ir[7] + ir[8]);
    let inv_w_row = 1.0 / w0;
    let [k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, _, _] = k.k;
    let t = k
        .tilt
        .unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
    let (fx, fy, cx, cy, skew) = (k.fx, k.fy, k.cx, k.cy, k.skew);
    for (j, (u, v)) in us.iter_mut().zip(vs.iter_mut()).enumerate() {
        // Through i32: a vector usize-to-f64 conversion is a slow emulation on x86-64.
        let fj = j as i32 as f64;
        let (xh, yh) = (x0 + fj * ir[0], y0 + fj * ir[3]);
        let inv_w = if PERSP {
            1.0 / (w0 + fj * ir[6])
        } else {
            inv_w_row
        };
        let (x, y) = (xh * inv_w, yh * inv_w);
        let (x2, y2) = (x * x, y * y);
        let r2 = x2 + y2;
        let xy2 = 2.0 * x * y;
        let mut kr = madd::<F>(madd::<F>(madd::<F>(k3, r2, k2), r2, k1), r2, 1.0);
        if RATIONAL {
            kr /= madd::<F>(madd::<F>(madd::<F>(k6, r2, k5), r2, k4), r2, 1.0);
        }
        let (xk, yk) = (x * kr, y * kr);
        let mut xd = madd::<F>(p1, xy2, madd::<F>(madd::<F>(2.0, x2, r2), p2, xk));
        let mut yd = madd::<F>(p2, xy2, madd::<F>(madd::<F>(2.0, y2, r2), p1, yk));
        if PRISM {
            let r4 = r2 * r2;
            xd = madd::<F>(s1, r2, madd::<F>(s2, r4, xd));
            yd = madd::<F>(s3, r2, madd::<F>(s4, r4, yd));
        }
        let (xt, yt) = if TILT {
            let z = madd::<F>(t[6], xd, madd::<F>(t[7], yd, t[8]));
            let iz = if z != 0.0 { 1.0 / z } else { 1.0 };
            (
                madd::<F>(t[0], xd, madd::<F>(t[1], yd, t[2])) * iz,
                madd::<F>(t[3], xd, madd::<F>(t[4], yd, t[5])) * iz,
            )
        } else {
            (xd, yd)
        };
        *u = madd::<F>(fx, xt, madd::<F>(skew, yt, cx));
        *v = madd::<F>(fy, yt, cy);
    }
}

/// OpenCV's `cvRound` of a `f64` to `i32`: nearest, ties to even, saturating (at ±1e9,
/// far outside any image); NaN goes to -1e9 so that a remap writes the border value.
/// Branch-free so that map rows vectorise.
#[inline(always)]
fn round_fixed(v: f64) -> i32 {
    /// 1.5 * 2^52: adding and subtracting it rounds to an integer, ties to even, in the
    /// default rounding mode, for |v| < 2^51 (without SSE4.1, `round_ties_even` is a libm
    /// call per pixel).
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    const LIMIT: f64 = 1.0e9;
    let c = if v.is_nan() {
        -LIMIT
    } else {
        v.clamp(-LIMIT, LIMIT)
    };
    let r = (c + MAGIC) - MAGIC;
    // SAFETY: `r` is an integer in [-1e9, 1e9] (clamped, NaN replaced), so it is finite and
    // representable in i32; the unchecked conversion vectorises, the saturating `as` does not.
    unsafe { r.to_int_unchecked::<i32>() }
}

/// One fixed-point entry from a coordinate pair in pixels.
#[inline(always)]
pub(crate) fn fixed_from_coords(u: f64, v: f64) -> ([i16; 2], u16) {
    let iu = round_fixed(u * INTER_TAB_SIZE as f64);
    let iv = round_fixed(v * INTER_TAB_SIZE as f64);
    let mask = INTER_TAB_SIZE - 1;
    let sat = |q: i32| q.clamp(i16::MIN as i32, i16::MAX as i32) as i16;
    (
        [sat(iu >> INTER_BITS), sat(iv >> INTER_BITS)],
        ((iv & mask) * INTER_TAB_SIZE + (iu & mask)) as u16,
    )
}

/// True when the CPU has the AVX2 and FMA instructions the `*_row_avx2` kernels use.
#[cfg(target_arch = "x86_64")]
fn has_avx2_fma() -> bool {
    std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
}

/// Fills two per-pixel planes of rows `width` long, rows in parallel; each rayon task owns two
/// `f64` scratch rows that `row(i, us, vs, a_row, b_row)` may use for row `i`.
fn fill_rows<A: Send, B: Send>(
    width: usize,
    a: &mut [A],
    b: &mut [B],
    row: impl Fn(usize, &mut [f64], &mut [f64], &mut [A], &mut [B]) + Sync,
) {
    a.par_chunks_mut(width)
        .zip(b.par_chunks_mut(width))
        .enumerate()
        .for_each_init(
            || (vec![0.0; width], vec![0.0; width]),
            |(us, vs), (i, (row_a, row_b))| row(i, us, vs, row_a, row_b),
        );
}

impl UndistortMap {
    /// OpenCV's `initUndistortRectifyMap(K, D, R, newK, size, CV_32FC1)`: for each pixel of a
    /// `size` destination image seen by a pinhole camera `new_intrinsics` (rotated by
    /// `rectification`, identity when `None`), the source pixel of `model` that it shows.
    pub fn new(
        model: &CameraModel,
        size: ImageSize,
        new_intrinsics: &Intrinsics,
        rectification: Option<&Matrix3<f64>>,
    ) -> Result<Self, CameraError> {
        let kernel = MapKernel::new(model, new_intrinsics, rectification)?;
        let size = ImageSize::new(size.width, size.height)?;
        let width = size.width as usize;
        #[cfg(target_arch = "x86_64")]
        let avx2 = has_avx2_fma();
        let mut map_x = vec![0.0f32; size.area()];
        let mut map_y = vec![0.0f32; size.area()];
        fill_rows(width, &mut map_x, &mut map_y, |i, us, vs, row_x, row_y| {
            #[cfg(target_arch = "x86_64")]
            if avx2 {
                // SAFETY: the CPU has AVX2 and FMA (checked before the loop).
                unsafe { float_row_avx2(&kernel, i, us, vs, row_x, row_y) };
                return;
            }
            float_row_body::<false>(&kernel, i, us, vs, row_x, row_y);
        });
        Ok(Self { size, map_x, map_y })
    }

    /// Maps from planes computed elsewhere (e.g. OpenCV's); both must have `size.area()`
    /// values. Non-finite values are replaced by [`OUTSIDE_COORD`].
    pub fn from_planes(
        size: ImageSize,
        mut map_x: Vec<f32>,
        mut map_y: Vec<f32>,
    ) -> Result<Self, CameraError> {
        let size = ImageSize::new(size.width, size.height)?;
        for plane in [&map_x, &map_y] {
            if plane.len() != size.area() {
                return Err(CameraError::MapLength {
                    expected: size.area(),
                    actual: plane.len(),
                });
            }
        }
        for v in map_x.iter_mut().chain(map_y.iter_mut()) {
            if !v.is_finite() {
                *v = OUTSIDE_COORD;
            }
        }
        Ok(Self { size, map_x, map_y })
    }

    /// Destination size (pixels).
    pub fn size(&self) -> ImageSize {
        self.size
    }

    /// Source x of each destination pixel (pixels, row-major).
    pub fn map_x(&self) -> &[f32] {
        &self.map_x
    }

    /// Source y of each destination pixel (pixels, row-major).
    pub fn map_y(&self) -> &[f32] {
        &self.map_y
    }

    /// The source pixel of destination pixel (x, y), or `None` outside the map.
    pub fn get(&self, x: u32, y: u32) -> Option<(f32, f32)> {
        if x >= self.size.width || y >= self.size.height {
            return None;
        }
        let i = y as usize * self.size.width as usize + x as usize;
        Some((self.map_x[i], self.map_y[i]))
    }
}

/// Fixed-point map rows on demand (for building a remap table in one pass, without the
/// intermediate map).
pub(crate) struct FixedRows {
    kernel: MapKernel,
    #[cfg(target_arch = "x86_64")]
    avx2: bool,
}

impl FixedRows {
    pub(crate) fn new(
        model: &CameraModel,
        new_intrinsics: &Intrinsics,
        rectification: Option<&Matrix3<f64>>,
    ) -> Result<Self, CameraError> {
        Ok(Self {
            kernel: MapKernel::new(model, new_intrinsics, rectification)?,
            #[cfg(target_arch = "x86_64")]
            avx2: has_avx2_fma(),
        })
    }

    /// Row `i` of the fixed-point map; `us`, `vs` are scratch rows of the same width.
    pub(crate) fn row(
        &self,
        i: usize,
        us: &mut [f64],
        vs: &mut [f64],
        xy: &mut [[i16; 2]],
        frac: &mut [u16],
    ) {
        #[cfg(target_arch = "x86_64")]
        if self.avx2 {
            // SAFETY: the CPU has AVX2 (checked in `new`).
            unsafe { fixed_row_avx2(&self.kernel, i, us, vs, xy, frac) };
            return;
        }
        fixed_row_body::<false>(&self.kernel, i, us, vs, xy, frac);
    }
}

impl FixedPointMap {
    /// OpenCV's `initUndistortRectifyMap(K, D, R, newK, size, CV_16SC2)`: the map of
    /// [`UndistortMap::new`], rounded to 1/32 pixel from the `f64` coordinates.
    pub fn new(
        model: &CameraModel,
        size: ImageSize,
        new_intrinsics: &Intrinsics,
        rectification: Option<&Matrix3<f64>>,
    ) -> Result<Self, CameraError> {
        let rows = FixedRows::new(model, new_intrinsics, rectification)?;
        let size = ImageSize::new(size.width, size.height)?;
        let width = size.width as usize;
        let mut xy = vec![[0i16; 2]; size.area()];
        let mut frac = vec![0u16; size.area()];
        fill_rows(width, &mut xy, &mut frac, |i, us, vs, row_xy, row_f| {
            rows.row(i, us, vs, row_xy, row_f)
        });
        Ok(Self { size, xy, frac })
    }

    /// OpenCV's `convertMaps(map_x, map_y, CV_16SC2)`: rounds the `f32` maps to 1/32 pixel
    /// (what `cv2.remap` does with float maps in OpenCV 4.14, measured in `tests/opencv_remap.rs`).
    pub fn from_float(map: &UndistortMap) -> Self {
        let mut xy = vec![[0i16; 2]; map.size.area()];
        let mut frac = vec![0u16; map.size.area()];
        xy.par_iter_mut()
            .zip(frac.par_iter_mut())
            .zip(map.map_x.par_iter().zip(map.map_y.par_iter()))
            .for_each(|((p, f), (&u, &v))| {
                let (pp, ff) = fixed_from_coords(u as f64, v as f64);
                *p = pp;
                *f = ff;
            });
        Self {
            size: map.size,
            xy,
            frac,
        }
    }

    /// Destination size (pixels).
    pub fn size(&self) -> ImageSize {
        self.size
    }

    /// Integer source pixel (x, y) of each destination pixel (OpenCV's `CV_16SC2` map).
    pub fn xy(&self) -> &[[i16; 2]] {
        &self.xy
    }

    /// Fraction index `(fy * 32 + fx)` in 1/32 pixel of each destination pixel (OpenCV's
    /// `CV_16UC1` map), always below 1024.
    pub fn frac(&self) -> &[u16] {
        &self.frac
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Distortion;
    use nalgebra::Vector2;

    fn camera(coeffs: &[f64]) -> Result<CameraModel, CameraError> {
        CameraModel::new(
            Intrinsics::new(500.0, 510.0, 160.0, 120.0, 0.0)?,
            Distortion::from_coeffs(coeffs)?,
        )
    }

    #[test]
    fn map_agrees_with_forward_model() -> Result<(), CameraError> {
        let coeffs = [
            -0.3, 0.1, 0.001, -0.002, 0.02, 0.01, -0.005, 0.002, 0.001, -0.001, 0.002, 0.0005,
            0.01, -0.02,
        ];
        for n in [0, 4, 5, 8, 12, 14] {
            let model = camera(&coeffs[..n])?;
            let new_k = Intrinsics::new(400.0, 420.0, 150.0, 125.0, 0.0)?;
            let size = ImageSize::new(37, 23)?;
            let map = UndistortMap::new(&model, size, &new_k, None)?;
            for (y, x) in [(0u32, 0u32), (5, 17), (22, 36)] {
                let p = new_k.normalized_from_pixel(Vector2::new(x as f64, y as f64));
                let expect = model.pixel_from_normalized(p);
                let (u, v) = map
                    .get(x, y)
                    .ok_or(CameraError::Singular { what: "test" })?;
                assert!(
                    (u as f64 - expect.x).abs() < 1e-3 && (v as f64 - expect.y).abs() < 1e-3,
                    "n={n} ({x},{y}): map ({u},{v}) vs model {expect:?}"
                );
            }
        }
        Ok(())
    }

    #[test]
    fn identity_camera_maps_each_pixel_to_itself() -> Result<(), CameraError> {
        let model = camera(&[])?;
        let size = ImageSize::new(8, 5)?;
        let map = UndistortMap::new(&model, size, &model.intrinsics, None)?;
        for y in 0..5 {
            for x in 0..8 {
                let (u, v) = map
                    .get(x, y)
                    .ok_or(CameraError::Singular { what: "test" })?;
                assert!((u - x as f32).abs() < 1e-4 && (v - y as f32).abs() < 1e-4);
            }
        }
        let fixed = FixedPointMap::new(&model, size, &model.intrinsics, None)?;
        assert_eq!(fixed.xy()[8 + 3], [3, 1]);
        assert!(fixed.frac().iter().all(|&f| f == 0));
        Ok(())
    }

    #[test]
    fn fixed_point_rounds_like_cv_round() {
        // 2.5/32 rounds to even (2), 3.5/32 to 4; negative coordinates floor.
        assert_eq!(fixed_from_coords(2.5 / 32.0, 0.0), ([0, 0], 2));
        assert_eq!(fixed_from_coords(3.5 / 32.0, 0.0), ([0, 0], 4));
        assert_eq!(
            fixed_from_coords(-1.0 / 32.0, 1.0 + 1.0 / 32.0),
            ([-1, 1], 32 + 31)
        );
        assert_eq!(fixed_from_coords(f64::NAN, 0.0).0, [i16::MIN, 0]);
        assert_eq!(fixed_from_coords(1e12, -1e12).0, [i16::MAX, i16::MIN]);
    }

    #[test]
    fn rotation_changes_the_map_and_singular_is_rejected() -> Result<(), CameraError> {
        let model = camera(&[-0.2, 0.05, 0.0, 0.0])?;
        let size = ImageSize::new(16, 12)?;
        let r = nalgebra::Rotation3::from_euler_angles(0.05, -0.03, 0.02).into_inner();
        let a = UndistortMap::new(&model, size, &model.intrinsics, None)?;
        let b = UndistortMap::new(&model, size, &model.intrinsics, Some(&r))?;
        assert_ne!(a, b);
        let zero = Matrix3::zeros();
        assert!(matches!(
            UndistortMap::new(&model, size, &model.intrinsics, Some(&zero)),
            Err(CameraError::Singular { .. })
        ));
        Ok(())
    }

    #[test]
    fn from_planes_checks_length_and_removes_nan() -> Result<(), CameraError> {
        let size = ImageSize::new(2, 2)?;
        assert!(UndistortMap::from_planes(size, vec![0.0; 3], vec![0.0; 4]).is_err());
        let m = UndistortMap::from_planes(size, vec![f32::NAN; 4], vec![0.0; 4])?;
        assert!(m.map_x().iter().all(|&v| v == OUTSIDE_COORD));
        Ok(())
    }
}
