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
//! every sampled pixel of seven cameras. Rows are computed in parallel (rayon, 8 rows per
//! task). On x86-64 with AVX2 and FMA, models without thin-prism terms, tilt or perspective
//! rows (every default `calibrateCamera` model, with or without the rational terms) use an
//! explicit AVX2 kernel, four pixels per step straight into the output planes, with y hoisted
//! per row when iR[1][0] = 0 (no rotation); every other case uses scalar loops specialised for
//! the non-zero terms (autovectorised). A unit test checks the AVX2 kernel bit for bit against
//! the scalar one. The output planes are not zeroed first and are advised for transparent huge
//! pages on Linux (`uninit_plane`): on the benchmark machine the 4 KB page faults of a fresh
//! 16 MB map cost about as much as computing it.
//!
//! A fisheye camera ([`LensModel::Fisheye`](super::LensModel)) gets
//! `cv::fisheye::initUndistortRectifyMap`'s map instead (scalar, in `f64`): rays behind the new
//! camera (w ≤ 0, where OpenCV writes ±∞) and beyond the lens's field are [`OUTSIDE_COORD`].
//!
//! Divergence from OpenCV: the skew entry K[0][1] of the *distorting* camera is used
//! (u = fx x + skew y + cx, as [`CameraModel::pixel_from_normalized`]); OpenCV ignores it. Its
//! calibration always yields skew 0, where both agree.
//!
//! A coordinate that is not finite (a rational model whose denominator vanishes) is stored as
//! [`OUTSIDE_COORD`], far outside every image, so NaN never reaches a map.

use super::{CameraError, CameraModel, ImageSize, Intrinsics};
use nalgebra::{Matrix3, Vector2};
use rayon::prelude::*;
use std::mem::MaybeUninit;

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
    /// The fisheye model's k1..k4 and largest angle (radians) instead of the standard model.
    fisheye: Option<([f64; 4], f64)>,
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
            fisheye: model
                .distortion
                .fisheye_coeffs()
                .map(|k| (k, model.distortion.fisheye_max_theta())),
        })
    }
}

/// Map rows per rayon task: 8 rows of 1080p (15k pixels) amortise the task overhead and still
/// leave 135 tasks to balance across threads.
const ROWS_PER_TASK: usize = 8;

/// A plane of `n` values that the caller writes whole before [`assume_init_plane`]: no
/// zeroing pass, and on Linux the kernel is asked for 2 MB pages ([`advise_huge_pages`]).
pub(crate) fn uninit_plane<T>(n: usize) -> Vec<MaybeUninit<T>> {
    let mut v = Vec::with_capacity(n);
    // SAFETY: `MaybeUninit` values need no initialisation, and the capacity is `n`.
    unsafe { v.set_len(n) };
    advise_huge_pages(&mut v);
    v
}

/// The plane of [`uninit_plane`] once written.
///
/// # Safety
/// Every element of `v` must have been written.
pub(crate) unsafe fn assume_init_plane<T>(v: Vec<MaybeUninit<T>>) -> Vec<T> {
    let mut v = std::mem::ManuallyDrop::new(v);
    // SAFETY: `MaybeUninit<T>` has the layout of `T`, the allocation is the vector's own and
    // the caller guarantees that every element is initialised.
    unsafe { Vec::from_raw_parts(v.as_mut_ptr().cast::<T>(), v.len(), v.capacity()) }
}

/// Asks Linux to back the 2 MB-aligned part of a fresh plane with transparent huge pages
/// (`madvise(MADV_HUGEPAGE)`, as numpy does for large arrays, so OpenCV's Python maps get
/// them too). A map or table plane is megabytes that are written once: with 4 KB pages the
/// page faults of the first write cost as much as computing the map. Only a hint: nothing
/// changes when the kernel declines, and planes under 2 MB are left alone.
#[cfg(target_os = "linux")]
fn advise_huge_pages<T>(v: &mut [MaybeUninit<T>]) {
    const HUGE_PAGE: usize = 2 << 20;
    let start = v.as_mut_ptr() as usize;
    let end = start + std::mem::size_of_val(v);
    let (lo, hi) = (start.next_multiple_of(HUGE_PAGE), end & !(HUGE_PAGE - 1));
    if hi > lo {
        // SAFETY: [lo, hi) is page-aligned and inside the vector's allocation; the advice
        // changes how pages are backed, never their contents. The result is only a hint.
        unsafe { libc::madvise(lo as *mut libc::c_void, hi - lo, libc::MADV_HUGEPAGE) };
    }
}

#[cfg(not(target_os = "linux"))]
fn advise_huge_pages<T>(_: &mut [MaybeUninit<T>]) {}

/// Per-task scratch of the scalar kernels: the `f64` coordinates of one row.
#[derive(Default)]
pub(crate) struct Scratch {
    us: Vec<f64>,
    vs: Vec<f64>,
}

impl Scratch {
    fn rows(&mut self, width: usize) -> (&mut [f64], &mut [f64]) {
        self.us.resize(width, 0.0);
        self.vs.resize(width, 0.0);
        (&mut self.us, &mut self.vs)
    }
}

/// The row constants of [`pixel`]: (x, y, w) = iR (0, i, 1) and 1/w.
#[derive(Debug, Clone, Copy)]
struct RowStart {
    x0: f64,
    y0: f64,
    w0: f64,
    inv_w: f64,
}

impl RowStart {
    #[inline(always)]
    fn new(k: &MapKernel, i: usize) -> Self {
        let ir = &k.ir;
        let fi = i as i32 as f64;
        let w0 = fi * ir[7] + ir[8];
        Self {
            x0: fi * ir[1] + ir[2],
            y0: fi * ir[4] + ir[5],
            w0,
            inv_w: 1.0 / w0,
        }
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

/// The source pixel of column `j` of a row: (x, y, w) = iR (j, i, 1), then the distortion of
/// (x/w, y/w) in OpenCV's Horner order, then K. The flags drop the rational denominator, the
/// thin-prism terms, the tilt and the per-column 1/w when they are not needed; `F` fuses the
/// multiply-adds where OpenCV's SIMD code (`v_muladd`) fuses them. The AVX2 kernel
/// ([`simd`]) performs exactly these operations, four columns at a time.
#[inline(always)]
fn pixel<
    const RATIONAL: bool,
    const PRISM: bool,
    const TILT: bool,
    const PERSP: bool,
    const F: bool,
>(
    k: &MapKernel,
    row: &RowStart,
    j: usize,
) -> (f64, f64) {
    let ir = &k.ir;
    let [k1, k2, p1, p2, k3, k4, k5, k6, s1, s2, s3, s4, _, _] = k.k;
    // Through i32: a vector usize-to-f64 conversion is a slow emulation on x86-64.
    let fj = j as i32 as f64;
    let (xh, yh) = (row.x0 + fj * ir[0], row.y0 + fj * ir[3]);
    let inv_w = if PERSP {
        1.0 / (row.w0 + fj * ir[6])
    } else {
        row.inv_w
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
        let t = k
            .tilt
            .unwrap_or([1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]);
        let z = madd::<F>(t[6], xd, madd::<F>(t[7], yd, t[8]));
        let iz = if z != 0.0 { 1.0 / z } else { 1.0 };
        (
            madd::<F>(t[0], xd, madd::<F>(t[1], yd, t[2])) * iz,
            madd::<F>(t[3], xd, madd::<F>(t[4], yd, t[5])) * iz,
        )
    } else {
        (xd, yd)
    };
    (
        madd::<F>(k.fx, xt, madd::<F>(k.skew, yt, k.cx)),
        madd::<F>(k.fy, yt, k.cy),
    )
}

/// Columns `j0..` of row `i` into `us`, `vs` (one [`pixel`] each; a branch-free loop that
/// vectorises).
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
    j0: usize,
    us: &mut [f64],
    vs: &mut [f64],
) {
    let row = RowStart::new(k, i);
    for (j, (u, v)) in us.iter_mut().zip(vs.iter_mut()).enumerate() {
        (*u, *v) = pixel::<RATIONAL, PRISM, TILT, PERSP, F>(k, &row, j0 + j);
    }
}

/// Picks the loop without the terms that are zero (each is a compile-time flag, so every
/// loop is branch-free and vectorises).
#[inline(always)]
fn row_dispatch<const F: bool>(k: &MapKernel, i: usize, j0: usize, us: &mut [f64], vs: &mut [f64]) {
    if let Some((coeffs, max_theta)) = &k.fisheye {
        return fisheye_row(k, coeffs, *max_theta, i, j0, us, vs);
    }
    match (k.rational, k.prism, k.tilt.is_some(), k.affine_rows) {
        (false, false, false, true) => row_impl::<false, false, false, false, F>(k, i, j0, us, vs),
        (true, false, false, true) => row_impl::<true, false, false, false, F>(k, i, j0, us, vs),
        (_, _, _, true) => row_impl::<true, true, true, false, F>(k, i, j0, us, vs),
        (false, false, false, false) => row_impl::<false, false, false, true, F>(k, i, j0, us, vs),
        (_, _, _, false) => row_impl::<true, true, true, true, F>(k, i, j0, us, vs),
    }
}

/// Columns `j0..` of row `i` for the fisheye model (`cv::fisheye::initUndistortRectifyMap`):
/// (x, y, w) = iR (j, i, 1); w ≤ 0 (a ray behind the new camera) and angles beyond the lens's
/// field give NaN, which the entries turn into [`OUTSIDE_COORD`].
fn fisheye_row(
    k: &MapKernel,
    coeffs: &[f64; 4],
    max_theta: f64,
    i: usize,
    j0: usize,
    us: &mut [f64],
    vs: &mut [f64],
) {
    let ir = &k.ir;
    let fi = i as f64;
    for (n, (u, v)) in us.iter_mut().zip(vs.iter_mut()).enumerate() {
        let fj = (j0 + n) as f64;
        let xh = fj * ir[0] + fi * ir[1] + ir[2];
        let yh = fj * ir[3] + fi * ir[4] + ir[5];
        let w = fj * ir[6] + fi * ir[7] + ir[8];
        if w.is_nan() || w <= 0.0 {
            (*u, *v) = (f64::NAN, f64::NAN);
            continue;
        }
        let d = super::fisheye::distort_normalized(coeffs, max_theta, Vector2::new(xh / w, yh / w));
        *u = k.fx * d.x + k.skew * d.y + k.cx;
        *v = k.fy * d.y + k.cy;
    }
}

/// A float map entry: `f32`, or [`OUTSIDE_COORD`] for both when either is not finite.
#[inline(always)]
fn float_entry(u: f64, v: f64) -> (f32, f32) {
    let (fu, fv) = (u as f32, v as f32);
    if fu.is_finite() && fv.is_finite() {
        (fu, fv)
    } else {
        (OUTSIDE_COORD, OUTSIDE_COORD)
    }
}

/// Columns `j0..` of a float map row with the scalar kernels.
#[inline(always)]
fn float_row_scalar<const F: bool>(
    k: &MapKernel,
    i: usize,
    j0: usize,
    s: &mut Scratch,
    mx: &mut [MaybeUninit<f32>],
    my: &mut [MaybeUninit<f32>],
) {
    let (us, vs) = s.rows(mx.len());
    row_dispatch::<F>(k, i, j0, us, vs);
    for (((mx, my), &u), &v) in mx.iter_mut().zip(my.iter_mut()).zip(&*us).zip(&*vs) {
        let (fu, fv) = float_entry(u, v);
        mx.write(fu);
        my.write(fv);
    }
}

/// Columns `j0..` of a fixed-point map row with the scalar kernels.
#[inline(always)]
fn fixed_row_scalar<const F: bool>(
    k: &MapKernel,
    i: usize,
    j0: usize,
    s: &mut Scratch,
    xy: &mut [MaybeUninit<[i16; 2]>],
    fr: &mut [MaybeUninit<u16>],
) {
    let (us, vs) = s.rows(xy.len());
    row_dispatch::<F>(k, i, j0, us, vs);
    for (((p, f), &u), &v) in xy.iter_mut().zip(fr.iter_mut()).zip(&*us).zip(&*vs) {
        let (pp, ff) = fixed_from_coords(u, v);
        p.write(pp);
        f.write(ff);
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
    let c = if v.is_nan() {
        -FIXED_LIMIT
    } else {
        v.clamp(-FIXED_LIMIT, FIXED_LIMIT)
    };
    let r = (c + MAGIC) - MAGIC;
    // SAFETY: `r` is an integer in [-1e9, 1e9] (clamped, NaN replaced), so it is finite and
    // representable in i32; the unchecked conversion vectorises, the saturating `as` does not.
    unsafe { r.to_int_unchecked::<i32>() }
}

/// Where [`round_fixed`] saturates (1/32 pixels): far outside any image, inside `i32`.
const FIXED_LIMIT: f64 = 1.0e9;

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

/// The map kernels for one kernel and width: the AVX2 one when the CPU has it and the model
/// fits it (no thin prism, no tilt, 1/w constant along rows: every model `calibrateCamera`
/// fits by default, with or without the rational terms), the scalar ones otherwise.
#[derive(Debug, Clone)]
pub(crate) struct MapRows {
    kernel: MapKernel,
    #[cfg(target_arch = "x86_64")]
    simd: Option<simd::Columns>,
}

impl MapRows {
    fn from_kernel(kernel: MapKernel, width: usize) -> Self {
        Self {
            #[cfg(target_arch = "x86_64")]
            simd: simd::Columns::new(&kernel, width),
            kernel,
        }
    }

    /// Row `i` of the float map.
    fn float_row(
        &self,
        i: usize,
        s: &mut Scratch,
        mx: &mut [MaybeUninit<f32>],
        my: &mut [MaybeUninit<f32>],
    ) {
        #[cfg(target_arch = "x86_64")]
        if let Some(cols) = &self.simd {
            // SAFETY: `Columns::new` returns `Some` only on CPUs with AVX2 and FMA.
            unsafe { cols.float_row(&self.kernel, i, s, mx, my) };
            return;
        }
        float_row_scalar::<false>(&self.kernel, i, 0, s, mx, my);
    }

    /// Row `i` of the fixed-point map.
    pub(crate) fn fixed_row(
        &self,
        i: usize,
        s: &mut Scratch,
        xy: &mut [MaybeUninit<[i16; 2]>],
        fr: &mut [MaybeUninit<u16>],
    ) {
        #[cfg(target_arch = "x86_64")]
        if let Some(cols) = &self.simd {
            // SAFETY: `Columns::new` returns `Some` only on CPUs with AVX2 and FMA.
            unsafe { cols.fixed_row(&self.kernel, i, s, xy, fr) };
            return;
        }
        fixed_row_scalar::<false>(&self.kernel, i, 0, s, xy, fr);
    }
}

/// Explicit AVX2 + FMA kernels: four columns per step in OpenCV's operation order, straight
/// into the output planes (no intermediate `f64` rows). Models outside the fast path (thin
/// prism, tilt, perspective rows) use the scalar kernels compiled for AVX2 + FMA, so that
/// every pixel gets the same fused operations on every AVX2 machine.
#[cfg(target_arch = "x86_64")]
mod simd {
    use super::{
        fixed_row_scalar, float_row_scalar, MapKernel, RowStart, Scratch, FIXED_LIMIT, INTER_BITS,
        INTER_TAB_SIZE, OUTSIDE_COORD,
    };
    use std::arch::x86_64::*;
    use std::mem::MaybeUninit;

    /// Per-map column terms j·iR[0][0] and j·iR[1][0] (the same products the scalar kernel
    /// forms per pixel), and which kernel applies.
    #[derive(Debug, Clone)]
    pub(super) struct Columns {
        jx: Vec<f64>,
        jy: Vec<f64>,
        /// The AVX2 fast path applies (else: scalar kernels compiled for AVX2 + FMA).
        fast: bool,
    }

    impl Columns {
        /// `None` on CPUs without AVX2 and FMA.
        pub(super) fn new(k: &MapKernel, width: usize) -> Option<Self> {
            if crate::simd::level() < crate::simd::CpuLevel::Avx2Fma {
                return None;
            }
            if k.fisheye.is_some() {
                return None;
            }
            let fast = !k.prism && k.tilt.is_none() && k.affine_rows;
            let col = |c: f64| -> Vec<f64> {
                if fast {
                    (0..width).map(|j| j as i32 as f64 * c).collect()
                } else {
                    Vec::new()
                }
            };
            Some(Self {
                jx: col(k.ir[0]),
                jy: col(k.ir[3]),
                fast,
            })
        }

        /// Row `i` of the float map.
        ///
        /// # Safety
        /// The CPU must have AVX2 and FMA.
        #[target_feature(enable = "avx2,fma")]
        pub(super) unsafe fn float_row(
            &self,
            k: &MapKernel,
            i: usize,
            s: &mut Scratch,
            mx: &mut [MaybeUninit<f32>],
            my: &mut [MaybeUninit<f32>],
        ) {
            let n = if self.fast {
                mx.len().min(my.len()) / 4 * 4
            } else {
                0
            };
            // SAFETY: AVX2 and FMA (caller); n <= both lengths.
            unsafe {
                self.dispatch::<false>(k, i, n, mx.as_mut_ptr().cast(), my.as_mut_ptr().cast())
            };
            float_row_scalar::<true>(k, i, n, s, &mut mx[n..], &mut my[n..]);
        }

        /// Row `i` of the fixed-point map.
        ///
        /// # Safety
        /// The CPU must have AVX2 and FMA.
        #[target_feature(enable = "avx2,fma")]
        pub(super) unsafe fn fixed_row(
            &self,
            k: &MapKernel,
            i: usize,
            s: &mut Scratch,
            xy: &mut [MaybeUninit<[i16; 2]>],
            fr: &mut [MaybeUninit<u16>],
        ) {
            let n = if self.fast {
                xy.len().min(fr.len()) / 4 * 4
            } else {
                0
            };
            // SAFETY: AVX2 and FMA (caller); n <= both lengths.
            unsafe {
                self.dispatch::<true>(k, i, n, xy.as_mut_ptr().cast(), fr.as_mut_ptr().cast())
            };
            fixed_row_scalar::<true>(k, i, n, s, &mut xy[n..], &mut fr[n..]);
        }

        /// [`Columns::row`] for the model's flags.
        ///
        /// # Safety
        /// As [`Columns::row`].
        #[target_feature(enable = "avx2,fma")]
        unsafe fn dispatch<const FIXED: bool>(
            &self,
            k: &MapKernel,
            i: usize,
            n: usize,
            a: *mut u8,
            b: *mut u8,
        ) {
            // SAFETY: forwarded from the caller.
            unsafe {
                match (k.rational, k.ir[3] == 0.0) {
                    (false, true) => self.row::<false, true, FIXED>(k, i, n, a, b),
                    (false, false) => self.row::<false, false, FIXED>(k, i, n, a, b),
                    (true, true) => self.row::<true, true, FIXED>(k, i, n, a, b),
                    (true, false) => self.row::<true, false, FIXED>(k, i, n, a, b),
                }
            }
        }

        /// Columns 0..n (a multiple of 4, at most the width of the column terms) of row `i`:
        /// [`super::pixel`]`::<RATIONAL, false, false, false, true>` four columns at a time, stored
        /// as float map entries into the `f32` planes `a`, `b` or, when `FIXED`, as
        /// fixed-point entries into the `[i16; 2]` and `u16` planes `a`, `b`.
        ///
        /// `ROW_Y`: iR[1][0] is zero (no rotation), so y = (y0 + j·iR[1][0]) / w is the same
        /// for the whole row (j·0 is the same signed zero for every j ≥ 0): y and y² are
        /// computed once, with the same roundings.
        ///
        /// # Safety
        /// AVX2 and FMA; `a` and `b` point to planes of at least `n` entries of their type.
        #[target_feature(enable = "avx2,fma")]
        #[inline]
        unsafe fn row<const RATIONAL: bool, const ROW_Y: bool, const FIXED: bool>(
            &self,
            k: &MapKernel,
            i: usize,
            n: usize,
            a: *mut u8,
            b: *mut u8,
        ) {
            debug_assert!(n.is_multiple_of(4) && n <= self.jx.len());
            let r = RowStart::new(k, i);
            let [k1, k2, p1, p2, k3, k4, k5, k6, ..] = k.k;
            let s = _mm256_set1_pd;
            let (x0, y0, inv_w) = (s(r.x0), s(r.y0), s(r.inv_w));
            let (one, two) = (s(1.0), s(2.0));
            let (k1, k2, k3, k4, k5, k6) = (s(k1), s(k2), s(k3), s(k4), s(k5), s(k6));
            let (p1, p2) = (s(p1), s(p2));
            let (fx, fy, cx, cy, skew) = (s(k.fx), s(k.fy), s(k.cx), s(k.cy), s(k.skew));
            let y_row = (r.y0 + 0.0 * k.ir[3]) * r.inv_w;
            let (y_row, y2_row) = (s(y_row), s(y_row * y_row));
            let n = n.min(self.jx.len()) / 4 * 4;
            let mut j = 0;
            while j < n {
                // SAFETY: j + 4 <= n <= jx.len() == jy.len().
                let jx = unsafe { _mm256_loadu_pd(self.jx.as_ptr().add(j)) };
                let x = _mm256_mul_pd(_mm256_add_pd(x0, jx), inv_w);
                let (y, y2) = if ROW_Y {
                    (y_row, y2_row)
                } else {
                    // SAFETY: as above.
                    let jy = unsafe { _mm256_loadu_pd(self.jy.as_ptr().add(j)) };
                    let y = _mm256_mul_pd(_mm256_add_pd(y0, jy), inv_w);
                    (y, _mm256_mul_pd(y, y))
                };
                let x2 = _mm256_mul_pd(x, x);
                let r2 = _mm256_add_pd(x2, y2);
                let xy2 = _mm256_mul_pd(_mm256_mul_pd(two, x), y);
                let mut kr = _mm256_fmadd_pd(
                    _mm256_fmadd_pd(_mm256_fmadd_pd(k3, r2, k2), r2, k1),
                    r2,
                    one,
                );
                if RATIONAL {
                    let den = _mm256_fmadd_pd(
                        _mm256_fmadd_pd(_mm256_fmadd_pd(k6, r2, k5), r2, k4),
                        r2,
                        one,
                    );
                    kr = _mm256_div_pd(kr, den);
                }
                let (xk, yk) = (_mm256_mul_pd(x, kr), _mm256_mul_pd(y, kr));
                let xd = _mm256_fmadd_pd(
                    p1,
                    xy2,
                    _mm256_fmadd_pd(_mm256_fmadd_pd(two, x2, r2), p2, xk),
                );
                let yd = _mm256_fmadd_pd(
                    p2,
                    xy2,
                    _mm256_fmadd_pd(_mm256_fmadd_pd(two, y2, r2), p1, yk),
                );
                let u = _mm256_fmadd_pd(fx, xd, _mm256_fmadd_pd(skew, yd, cx));
                let v = _mm256_fmadd_pd(fy, yd, cy);
                // SAFETY: j + 4 <= n, within both planes (caller).
                unsafe {
                    if FIXED {
                        store_fixed(a.cast(), b.cast(), j, u, v);
                    } else {
                        store_float(a.cast(), b.cast(), j, u, v);
                    }
                }
                j += 4;
            }
        }
    }

    /// Stores four float map entries at column `j` ([`super::float_entry`], vectorised).
    ///
    /// # Safety
    /// AVX2; `mx` and `my` hold at least `j + 4` values.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn store_float(mx: *mut f32, my: *mut f32, j: usize, u: __m256d, v: __m256d) {
        let (fu, fv) = (_mm256_cvtpd_ps(u), _mm256_cvtpd_ps(v));
        let abs = _mm_castsi128_ps(_mm_set1_epi32(0x7fff_ffff));
        let inf = _mm_set1_ps(f32::INFINITY);
        // Ordered "less than infinity": false for ±inf and NaN.
        let ok = _mm_and_ps(
            _mm_cmplt_ps(_mm_and_ps(fu, abs), inf),
            _mm_cmplt_ps(_mm_and_ps(fv, abs), inf),
        );
        let outside = _mm_set1_ps(OUTSIDE_COORD);
        // SAFETY: j + 4 values fit (caller); unaligned stores.
        unsafe {
            _mm_storeu_ps(mx.add(j), _mm_blendv_ps(outside, fu, ok));
            _mm_storeu_ps(my.add(j), _mm_blendv_ps(outside, fv, ok));
        }
    }

    /// Stores four fixed-point map entries at column `j` ([`super::fixed_from_coords`],
    /// vectorised: the same clamp, ties-to-even rounding and saturation).
    ///
    /// # Safety
    /// AVX2; `xy` and `fr` hold at least `j + 4` values.
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn store_fixed(xy: *mut [i16; 2], fr: *mut u16, j: usize, u: __m256d, v: __m256d) {
        // SAFETY: AVX2 (caller), all `fixed_round` needs.
        let (iu, iv) = unsafe { (fixed_round(u), fixed_round(v)) };
        let mask = _mm_set1_epi32(INTER_TAB_SIZE - 1);
        let frac = _mm_or_si128(
            _mm_slli_epi32::<{ INTER_BITS as i32 }>(_mm_and_si128(iv, mask)),
            _mm_and_si128(iu, mask),
        );
        let (hu, hv) = (
            _mm_srai_epi32::<{ INTER_BITS as i32 }>(iu),
            _mm_srai_epi32::<{ INTER_BITS as i32 }>(iv),
        );
        // (u0, v0, u1, v1, u2, v2, u3, v3), saturated to i16.
        let pairs = _mm_packs_epi32(_mm_unpacklo_epi32(hu, hv), _mm_unpackhi_epi32(hu, hv));
        // SAFETY: j + 4 values fit (caller): 16 bytes of pairs, 8 bytes of fractions (below
        // 1024, so the signed saturation keeps them).
        unsafe {
            _mm_storeu_si128(xy.add(j).cast(), pairs);
            _mm_storel_epi64(fr.add(j).cast(), _mm_packs_epi32(frac, frac));
        }
    }

    /// [`super::round_fixed`] of `v · 32` for four lanes: NaN to -1e9, clamp to ±1e9, round
    /// to nearest even (the default MXCSR mode, as the scalar magic-number rounding assumes).
    #[target_feature(enable = "avx2,fma")]
    #[inline]
    unsafe fn fixed_round(v: __m256d) -> __m128i {
        let scaled = _mm256_mul_pd(v, _mm256_set1_pd(INTER_TAB_SIZE as f64));
        // maxpd returns its second operand when the first is NaN.
        let c = _mm256_max_pd(scaled, _mm256_set1_pd(-FIXED_LIMIT));
        _mm256_cvtpd_epi32(_mm256_min_pd(c, _mm256_set1_pd(FIXED_LIMIT)))
    }
}

/// Fills two per-pixel planes of rows `width` long, [`ROWS_PER_TASK`] rows per rayon task;
/// `row(i, scratch, a_row, b_row)` writes row `i`.
fn fill_rows<A: Send, B: Send>(
    width: usize,
    a: &mut [MaybeUninit<A>],
    b: &mut [MaybeUninit<B>],
    row: impl Fn(usize, &mut Scratch, &mut [MaybeUninit<A>], &mut [MaybeUninit<B>]) + Sync,
) {
    let chunk = width * ROWS_PER_TASK;
    a.par_chunks_mut(chunk)
        .zip(b.par_chunks_mut(chunk))
        .enumerate()
        .for_each_init(Scratch::default, |s, (c, (ca, cb))| {
            for (r, (ra, rb)) in ca.chunks_mut(width).zip(cb.chunks_mut(width)).enumerate() {
                row(c * ROWS_PER_TASK + r, s, ra, rb);
            }
        });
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
        let rows = MapRows::from_kernel(kernel, width);
        let mut map_x = uninit_plane(size.area());
        let mut map_y = uninit_plane(size.area());
        fill_rows(width, &mut map_x, &mut map_y, |i, s, row_x, row_y| {
            rows.float_row(i, s, row_x, row_y)
        });
        // SAFETY: `fill_rows` wrote every row of both planes.
        let (map_x, map_y) = unsafe { (assume_init_plane(map_x), assume_init_plane(map_y)) };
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

impl MapRows {
    /// The map kernels of `initUndistortRectifyMap` for rows `width` pixels wide (for building
    /// a remap table in one pass, without an intermediate map).
    pub(crate) fn new(
        model: &CameraModel,
        new_intrinsics: &Intrinsics,
        rectification: Option<&Matrix3<f64>>,
        width: usize,
    ) -> Result<Self, CameraError> {
        Ok(Self::from_kernel(
            MapKernel::new(model, new_intrinsics, rectification)?,
            width,
        ))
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
        let size = ImageSize::new(size.width, size.height)?;
        let width = size.width as usize;
        let rows = MapRows::new(model, new_intrinsics, rectification, width)?;
        let mut xy = uninit_plane(size.area());
        let mut frac = uninit_plane(size.area());
        fill_rows(width, &mut xy, &mut frac, |i, s, row_xy, row_f| {
            rows.fixed_row(i, s, row_xy, row_f)
        });
        // SAFETY: `fill_rows` wrote every row of both planes.
        let (xy, frac) = unsafe { (assume_init_plane(xy), assume_init_plane(frac)) };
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

    /// Float map x, y and fixed-point map xy, frac.
    type Planes = (Vec<f32>, Vec<f32>, Vec<[i16; 2]>, Vec<u16>);

    /// Every row of both maps through the scalar kernel with fused multiply-adds (the
    /// reference the AVX2 kernel must equal bit for bit).
    fn scalar_maps(
        model: &CameraModel,
        size: ImageSize,
        new_k: &Intrinsics,
        r: Option<&Matrix3<f64>>,
    ) -> Result<Planes, CameraError> {
        let k = MapKernel::new(model, new_k, r)?;
        let (w, n) = (size.width as usize, size.area());
        let mut s = Scratch::default();
        let (mut mx, mut my) = (uninit_plane(n), uninit_plane(n));
        let (mut xy, mut fr) = (uninit_plane(n), uninit_plane(n));
        for i in 0..size.height as usize {
            let row = i * w..(i + 1) * w;
            float_row_scalar::<true>(&k, i, 0, &mut s, &mut mx[row.clone()], &mut my[row.clone()]);
            fixed_row_scalar::<true>(&k, i, 0, &mut s, &mut xy[row.clone()], &mut fr[row]);
        }
        // SAFETY: every row was written.
        unsafe {
            Ok((
                assume_init_plane(mx),
                assume_init_plane(my),
                assume_init_plane(xy),
                assume_init_plane(fr),
            ))
        }
    }

    #[test]
    fn every_kernel_equals_the_fused_scalar_kernel() -> Result<(), CameraError> {
        let coeffs = [
            -0.34, 0.12, -0.001, -0.0004, -0.024, 0.01, -0.005, 0.002, 0.001, -0.001, 0.002,
            0.0005, 0.01, -0.02,
        ];
        // In-plane rotation: iR[1][0] != 0 with 1/w still constant along rows.
        let (c, s) = (0.03f64.cos(), 0.03f64.sin());
        let rz = Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0);
        let tilted = nalgebra::Rotation3::from_euler_angles(0.05, -0.03, 0.02).into_inner();
        for n in [4, 5, 8, 12, 14] {
            let model = camera(&coeffs[..n])?;
            for new_k in [
                model.intrinsics,
                Intrinsics::new(400.0, 420.0, 150.0, 125.0, 3.0)?,
            ] {
                for r in [None, Some(&rz), Some(&tilted)] {
                    // 4k + 3 columns: the AVX2 kernel and the scalar tail both run.
                    let size = ImageSize::new(39, 7)?;
                    let (mx, my, xy, fr) = scalar_maps(&model, size, &new_k, r)?;
                    let map = UndistortMap::new(&model, size, &new_k, r)?;
                    let fixed = FixedPointMap::new(&model, size, &new_k, r)?;
                    let same = |a: &[f32], b: &[f32]| {
                        a.iter().zip(b).all(|(a, b)| a.to_bits() == b.to_bits())
                    };
                    assert!(
                        same(map.map_x(), &mx) && same(map.map_y(), &my),
                        "n={n} r={r:?}"
                    );
                    assert_eq!(fixed.xy(), &xy[..], "n={n} r={r:?}");
                    assert_eq!(fixed.frac(), &fr[..], "n={n} r={r:?}");
                }
            }
        }
        Ok(())
    }

    #[test]
    fn plane_is_written_whole_at_any_size() {
        for n in [0, 1, 5000, (4 << 20) + 3] {
            let mut v = uninit_plane::<u32>(n);
            for (i, x) in v.iter_mut().enumerate() {
                x.write(i as u32);
            }
            // SAFETY: every element was written.
            let v = unsafe { assume_init_plane(v) };
            assert_eq!(v.len(), n);
            assert!(v.iter().enumerate().all(|(i, &x)| x == i as u32));
        }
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
