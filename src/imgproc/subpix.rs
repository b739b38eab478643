//! OpenCV's `cornerSubPix` (`imgproc/src/cornersubpix.cpp`): each corner moves to the point
//! where the image gradients in a Gaussian-weighted window are orthogonal to the offsets.
//!
//! Per iteration: a `(2w+3)×(2h+3)` float patch is sampled bilinearly around the estimate
//! (`getRectSubPix` semantics, replicated border), central-difference gradients give the 2×2
//! system `Σ m·g·gᵀ · q = Σ m·g·gᵀ · p`, and the estimate moves by its solution. It stops after
//! `max_iterations`, when the step is below `epsilon`, when the system is singular, or when
//! the next estimate would leave the image (keeping the previous one). A corner that ends more
//! than the half-window away from its start is returned unchanged, as OpenCV does.

use image::GrayImage;
use nalgebra::Point2;
use thiserror::Error;

/// Stop rule (OpenCV's `TermCriteria(MAX_ITER | EPS, max_iterations, epsilon)`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SubpixCriteria {
    /// Iterations, clamped to 1..=100 as OpenCV.
    pub max_iterations: u32,
    /// Stop when the corner moves less than this (pixels).
    pub epsilon: f64,
}

impl Default for SubpixCriteria {
    /// The ArUco detector's defaults: 30 iterations, 0.1 px.
    fn default() -> Self {
        Self {
            max_iterations: 30,
            epsilon: 0.1,
        }
    }
}

/// Why `cornerSubPix` cannot run (OpenCV asserts the same conditions).
#[derive(Debug, Clone, PartialEq, Error)]
pub enum SubpixError {
    /// The half-window must be at least 1 pixel each way.
    #[error("cornerSubPix half-window {half_width}x{half_height} must be at least 1x1 pixels")]
    EmptyWindow {
        /// Half-width given, pixels.
        half_width: usize,
        /// Half-height given, pixels.
        half_height: usize,
    },
    /// The image must be at least `2·half + 5` pixels each way.
    #[error("image {width}x{height} is too small for a {half_width}x{half_height} half-window (needs {min_width}x{min_height})")]
    ImageTooSmall {
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
        /// Half-width, pixels.
        half_width: usize,
        /// Half-height, pixels.
        half_height: usize,
        /// 2·half_width + 5.
        min_width: usize,
        /// 2·half_height + 5.
        min_height: usize,
    },
    /// A starting corner lies outside the image (or is not finite).
    #[error("corner {index} at ({x}, {y}) is outside the {width}x{height} image")]
    CornerOutside {
        /// Index in the corner list.
        index: usize,
        /// Column, pixels.
        x: f32,
        /// Row, pixels.
        y: f32,
        /// Image width, pixels.
        width: u32,
        /// Image height, pixels.
        height: u32,
    },
}

/// The Gaussian window weights, `exp(−(i/h)²)·exp(−(j/w)²)` in `f32`, zero zone cleared.
fn window_mask(w: usize, h: usize, zero_zone: Option<(usize, usize)>) -> Vec<f32> {
    let (ww, wh) = (2 * w + 1, 2 * h + 1);
    let mut mask = vec![0.0f32; ww * wh];
    for i in 0..wh {
        let y = (i as f32 - h as f32) / h as f32;
        let vy = (-y * y).exp();
        for j in 0..ww {
            let x = (j as f32 - w as f32) / w as f32;
            mask[i * ww + j] = vy * (-x * x).exp();
        }
    }
    if let Some((zw, zh)) = zero_zone {
        if 2 * zw + 1 < ww && 2 * zh + 1 < wh {
            for i in h - zh..=h + zh {
                for j in w - zw..=w + zw {
                    mask[i * ww + j] = 0.0;
                }
            }
        }
    }
    mask
}

/// `getRectSubPix(src, (pw, ph), centre)` into `f32`: bilinear samples of the patch whose
/// centre is `centre`, coordinates clamped to the image (replicated border).
fn rect_subpix(gray: &GrayImage, pw: usize, ph: usize, centre: Point2<f32>, out: &mut [f32]) {
    let (w, h) = (gray.width() as i64, gray.height() as i64);
    let src = gray.as_raw();
    let cx = centre.x - (pw as f32 - 1.0) * 0.5;
    let cy = centre.y - (ph as f32 - 1.0) * 0.5;
    let (ix, iy) = (cx.floor(), cy.floor());
    let (a, b) = (cx - ix, cy - iy);
    let (ix, iy) = (ix as i64, iy as i64);
    let a11 = (1.0 - a) * (1.0 - b);
    let a12 = a * (1.0 - b);
    let a21 = (1.0 - a) * b;
    let a22 = a * b;
    if ix >= 0 && iy >= 0 && ix + (pw as i64) < w && iy + (ph as i64) < h {
        let weights = [a11, a12, a21, a22];
        let (ix, iy, w) = (ix as usize, iy as usize, w as usize);
        rect_subpix_inside(src, w, (ix, iy), (pw, ph), weights, out);
        return;
    }
    let px = |x: i64, y: i64| -> f32 {
        let x = x.clamp(0, w - 1) as usize;
        let y = y.clamp(0, h - 1) as usize;
        f32::from(src[y * w as usize + x])
    };
    for r in 0..ph {
        let y = iy + r as i64;
        for c in 0..pw {
            let x = ix + c as i64;
            // Summed as two row pairs, the order of IPP's ippiCopySubpixIntersect_8u32f_C1R
            // that cv2 calls (bit-exact on random patches; a left-to-right sum differs by
            // an ulp, which cornerSubPix's 3x3 windows amplify to tenths of a pixel).
            out[r * pw + c] = (px(x, y) * a11 + px(x + 1, y) * a12)
                + (px(x, y + 1) * a21 + px(x + 1, y + 1) * a22);
        }
    }
}

/// [`rect_subpix`] when the `(pw + 1)×(ph + 1)` source block at `(ix, iy)` lies inside the
/// image (the usual case): no clamping, whole rows, the same arithmetic in the same order, so
/// the samples are bit-identical.
fn rect_subpix_inside(
    src: &[u8],
    stride: usize,
    (ix, iy): (usize, usize),
    (pw, ph): (usize, usize),
    [a11, a12, a21, a22]: [f32; 4],
    out: &mut [f32],
) {
    for (r, dst) in out.chunks_exact_mut(pw).take(ph).enumerate() {
        let top = &src[(iy + r) * stride + ix..][..pw + 1];
        let bottom = &src[(iy + r + 1) * stride + ix..][..pw + 1];
        for (c, d) in dst.iter_mut().enumerate() {
            *d = (f32::from(top[c]) * a11 + f32::from(top[c + 1]) * a12)
                + (f32::from(bottom[c]) * a21 + f32::from(bottom[c + 1]) * a22);
        }
    }
}

/// The sums of one iteration over the `(2w+1)×(2h+1)` window of a `(2w+3)`-wide `patch`:
/// `[Σ m·gx², Σ m·gx·gy, Σ m·gy², Σ m·(gx²·x + gx·gy·y), Σ m·(gx·gy·x + gy²·y)]`, with
/// central-difference gradients in `f32` and sums in `f64` in OpenCV's order (row by row).
fn gradient_moments(patch: &[f32], mask: &[f64], (w, h): (usize, usize)) -> [f64; 5] {
    let (ww, wh) = (2 * w + 1, 2 * h + 1);
    let pw = ww + 2;
    let (mut a, mut b, mut c, mut bb1, mut bb2) = (0.0f64, 0.0, 0.0, 0.0, 0.0);
    for (i, m_row) in mask.chunks_exact(ww).take(wh).enumerate() {
        let py = i as f64 - h as f64;
        let up = &patch[i * pw..][..pw];
        let mid = &patch[(i + 1) * pw..][..pw];
        let down = &patch[(i + 2) * pw..][..pw];
        for (j, &m) in m_row.iter().enumerate() {
            let tgx = f64::from(mid[j + 2] - mid[j]);
            let tgy = f64::from(down[j + 1] - up[j + 1]);
            let gxx = tgx * tgx * m;
            let gxy = tgx * tgy * m;
            let gyy = tgy * tgy * m;
            let px = j as f64 - w as f64;
            a += gxx;
            b += gxy;
            c += gyy;
            bb1 += gxx * px + gxy * py;
            bb2 += gxy * px + gyy * py;
        }
    }
    [a, b, c, bb1, bb2]
}

/// One corner between iterations.
#[derive(Clone, Copy)]
struct Track {
    start: Point2<f32>,
    ci: Point2<f32>,
    iter: u32,
}

/// The loop's fixed inputs.
struct Stop {
    max_iters: u32,
    eps2: f64,
    width: u32,
    height: u32,
}

impl Stop {
    fn inside(&self, p: Point2<f32>) -> bool {
        p.x >= 0.0 && p.y >= 0.0 && p.x < self.width as f32 && p.y < self.height as f32
    }
}

impl Track {
    fn new(p: Point2<f32>) -> Self {
        Self {
            start: p,
            ci: p,
            iter: 0,
        }
    }

    /// Applies one iteration's sums (see [`gradient_moments`]); `true` when the corner is done.
    fn step(&mut self, [a, b, c, bb1, bb2]: [f64; 5], stop: &Stop) -> bool {
        let det = a * c - b * b;
        if det.abs() <= f64::EPSILON * f64::EPSILON {
            return true;
        }
        let scale = 1.0 / det;
        let ci = self.ci;
        let next = Point2::new(
            (f64::from(ci.x) + c * scale * bb1 - b * scale * bb2) as f32,
            (f64::from(ci.y) - b * scale * bb1 + a * scale * bb2) as f32,
        );
        // The squared step in f32 as OpenCV's float expression computes it.
        let (dx, dy) = (next.x - ci.x, next.y - ci.y);
        let err = f64::from(dx * dx + dy * dy);
        if !stop.inside(next) {
            return true;
        }
        self.ci = next;
        self.iter += 1;
        self.iter >= stop.max_iters || err <= stop.eps2
    }

    /// The answer: the estimate, or the start when it moved beyond the half-window.
    fn result(&self, (w, h): (usize, usize)) -> Point2<f32> {
        let (ci, start) = (self.ci, self.start);
        if (ci.x - start.x).abs() > w as f32 || (ci.y - start.y).abs() > h as f32 {
            start
        } else {
            ci
        }
    }
}

/// OpenCV's `cornerSubPix(gray, corners, Size(half.0, half.1), zeroZone, criteria)`, refining
/// `corners` in place (pixels, pixel centres at integers).
pub fn corner_subpix(
    gray: &GrayImage,
    corners: &mut [Point2<f32>],
    half: (usize, usize),
    zero_zone: Option<(usize, usize)>,
    criteria: SubpixCriteria,
) -> Result<(), SubpixError> {
    let (w, h) = half;
    if corners.is_empty() {
        return Ok(());
    }
    if w == 0 || h == 0 {
        return Err(SubpixError::EmptyWindow {
            half_width: w,
            half_height: h,
        });
    }
    let (iw, ih) = (gray.width(), gray.height());
    if (iw as usize) < 2 * w + 5 || (ih as usize) < 2 * h + 5 {
        return Err(SubpixError::ImageTooSmall {
            width: iw,
            height: ih,
            half_width: w,
            half_height: h,
            min_width: 2 * w + 5,
            min_height: 2 * h + 5,
        });
    }
    let stop = Stop {
        max_iters: criteria.max_iterations.clamp(1, 100),
        eps2: {
            let eps = criteria.epsilon.max(0.0);
            eps * eps
        },
        width: iw,
        height: ih,
    };
    if let Some((index, p)) = corners.iter().enumerate().find(|(_, p)| !stop.inside(**p)) {
        return Err(SubpixError::CornerOutside {
            index,
            x: p.x,
            y: p.y,
            width: iw,
            height: ih,
        });
    }
    let mask: Vec<f64> = window_mask(w, h, zero_zone)
        .into_iter()
        .map(f64::from)
        .collect();
    #[cfg(target_arch = "x86_64")]
    if corners.len() > 1 && crate::simd::level() >= crate::simd::CpuLevel::Avx2Fma {
        refine_lanes(gray, corners, (w, h), &mask, &stop);
        return Ok(());
    }
    let (pw, ph) = (2 * w + 3, 2 * h + 3);
    let mut patch = vec![0.0f32; pw * ph];
    for corner in corners.iter_mut() {
        let mut t = Track::new(*corner);
        loop {
            rect_subpix(gray, pw, ph, t.ci, &mut patch);
            if t.step(gradient_moments(&patch, &mask, (w, h)), &stop) {
                break;
            }
        }
        *corner = t.result((w, h));
    }
    Ok(())
}

/// Corners refined side by side on the AVX2 path, one per `f64` lane.
#[cfg(target_arch = "x86_64")]
const LANES: usize = 4;

/// [`corner_subpix`]'s loop with [`LANES`] corners in flight: each iteration samples every
/// corner's patch into one lane of an interleaved buffer and sums all lanes at once
/// ([`gradient_moments_lanes`]); a finished corner's lane takes the next corner. Every corner
/// sees the same arithmetic in the same order as the scalar loop, so the results are
/// bit-identical.
#[cfg(target_arch = "x86_64")]
fn refine_lanes(
    gray: &GrayImage,
    corners: &mut [Point2<f32>],
    (w, h): (usize, usize),
    mask: &[f64],
    stop: &Stop,
) {
    let (pw, ph) = (2 * w + 3, 2 * h + 3);
    let mut patch = vec![0.0f32; pw * ph];
    let mut lanes = vec![0.0f32; pw * ph * LANES];
    let mut slots: [Option<(usize, Track)>; LANES] = [None; LANES];
    let mut next = 0;
    loop {
        for s in slots.iter_mut() {
            if s.is_none() && next < corners.len() {
                *s = Some((next, Track::new(corners[next])));
                next += 1;
            }
        }
        if slots.iter().all(Option::is_none) {
            return;
        }
        for (l, s) in slots.iter().enumerate() {
            if let Some((_, t)) = s {
                rect_subpix(gray, pw, ph, t.ci, &mut patch);
                for (d, &v) in lanes[l..].iter_mut().step_by(LANES).zip(&patch) {
                    *d = v;
                }
            }
        }
        // SAFETY: the caller checked that the CPU has AVX2.
        let sums = unsafe { gradient_moments_lanes(&lanes, mask, (w, h)) };
        for (s, m) in slots.iter_mut().zip(sums) {
            if let Some((k, t)) = s {
                if t.step(m, stop) {
                    corners[*k] = t.result((w, h));
                    *s = None;
                }
            }
        }
    }
}

/// [`gradient_moments`] of [`LANES`] patches at once: `lanes[k * LANES + l]` is sample `k` of
/// lane `l`'s patch. Per lane the same `f32` differences and `f64` products and sums in the
/// same order (no fused multiply-add), so each lane's sums equal the scalar ones bit for bit.
///
/// # Safety
/// The CPU must support AVX2.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gradient_moments_lanes(
    lanes: &[f32],
    mask: &[f64],
    (w, h): (usize, usize),
) -> [[f64; 5]; LANES] {
    use std::arch::x86_64::*;
    let (ww, wh) = (2 * w + 1, 2 * h + 1);
    let pw = ww + 2;
    assert!(lanes.len() >= pw * (wh + 2) * LANES && mask.len() >= ww * wh);
    let load = |k: usize| {
        let v = &lanes[k * LANES..k * LANES + LANES];
        // SAFETY: `v` holds 4 floats.
        unsafe { _mm_loadu_ps(v.as_ptr()) }
    };
    let mut acc = [_mm256_setzero_pd(); 5];
    for i in 0..wh {
        let py = _mm256_set1_pd(i as f64 - h as f64);
        let (up, mid, down) = (i * pw, (i + 1) * pw, (i + 2) * pw);
        for j in 0..ww {
            let m = _mm256_set1_pd(mask[i * ww + j]);
            let px = _mm256_set1_pd(j as f64 - w as f64);
            let gx = _mm256_cvtps_pd(_mm_sub_ps(load(mid + j + 2), load(mid + j)));
            let gy = _mm256_cvtps_pd(_mm_sub_ps(load(down + j + 1), load(up + j + 1)));
            let gxx = _mm256_mul_pd(_mm256_mul_pd(gx, gx), m);
            let gxy = _mm256_mul_pd(_mm256_mul_pd(gx, gy), m);
            let gyy = _mm256_mul_pd(_mm256_mul_pd(gy, gy), m);
            acc[0] = _mm256_add_pd(acc[0], gxx);
            acc[1] = _mm256_add_pd(acc[1], gxy);
            acc[2] = _mm256_add_pd(acc[2], gyy);
            acc[3] = _mm256_add_pd(
                acc[3],
                _mm256_add_pd(_mm256_mul_pd(gxx, px), _mm256_mul_pd(gxy, py)),
            );
            acc[4] = _mm256_add_pd(
                acc[4],
                _mm256_add_pd(_mm256_mul_pd(gxy, px), _mm256_mul_pd(gyy, py)),
            );
        }
    }
    let mut sums = [[0.0f64; LANES]; 5];
    for (s, a) in sums.iter_mut().zip(acc) {
        // SAFETY: `s` holds 4 doubles.
        unsafe { _mm256_storeu_pd(s.as_mut_ptr(), a) };
    }
    let mut out = [[0.0f64; 5]; LANES];
    for (l, o) in out.iter_mut().enumerate() {
        for (q, s) in o.iter_mut().zip(&sums) {
            *q = s[l];
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A white square on black with a corner at (20.5, 20.5) between pixel centres.
    fn square() -> GrayImage {
        GrayImage::from_fn(48, 48, |x, y| {
            image::Luma([if x >= 21 && y >= 21 { 220 } else { 30 }])
        })
    }

    #[test]
    fn corner_moves_to_the_edge_crossing() {
        let img = square();
        let mut c = [Point2::new(22.0f32, 19.0)];
        let tight = SubpixCriteria {
            max_iterations: 100,
            epsilon: 1e-4,
        };
        corner_subpix(&img, &mut c, (5, 5), None, tight).unwrap();
        // Bilinear sampling of a hard step biases the fixed point by a few hundredths.
        assert!(
            (c[0].x - 20.5).abs() < 0.1 && (c[0].y - 20.5).abs() < 0.1,
            "{c:?}"
        );
    }

    #[test]
    fn inside_patches_are_bit_identical_to_the_clamped_sampling() {
        let img = GrayImage::from_fn(40, 30, |x, y| {
            image::Luma([((x * 37 + y * 91) % 251) as u8])
        });
        let (w, h) = (img.width() as i64, img.height() as i64);
        let (pw, ph) = (9, 7);
        let mut got = vec![0.0f32; pw * ph];
        for (cx, cy) in [
            (20.3f32, 15.7f32),
            (4.0, 3.0),
            (5.01, 4.5),
            (34.9, 25.2),
            (0.2, 29.0),
            (38.5, 1.5),
        ] {
            rect_subpix(&img, pw, ph, Point2::new(cx, cy), &mut got);
            let x0 = cx - (pw as f32 - 1.0) * 0.5;
            let y0 = cy - (ph as f32 - 1.0) * 0.5;
            let (a, b) = (x0 - x0.floor(), y0 - y0.floor());
            let px = |x: i64, y: i64| {
                f32::from(img.get_pixel(x.clamp(0, w - 1) as u32, y.clamp(0, h - 1) as u32)[0])
            };
            for r in 0..ph {
                for c in 0..pw {
                    let (x, y) = (x0.floor() as i64 + c as i64, y0.floor() as i64 + r as i64);
                    let want = (px(x, y) * ((1.0 - a) * (1.0 - b))
                        + px(x + 1, y) * (a * (1.0 - b)))
                        + (px(x, y + 1) * ((1.0 - a) * b) + px(x + 1, y + 1) * (a * b));
                    assert_eq!(
                        got[r * pw + c].to_bits(),
                        want.to_bits(),
                        "({cx}, {cy}) r {r} c {c}"
                    );
                }
            }
        }
    }

    #[test]
    fn patch_sample_is_bit_exact_with_cv2_get_rect_sub_pix() {
        // 210 0 / 251 140 at (3, 3) on grey 50; cv2.getRectSubPix(img, (1, 1), (3.867, 3.129),
        // patchType=CV_32F) gives 44.291428 (bits 1110518380); a left-to-right sum 44.29143.
        let mut img = GrayImage::from_pixel(8, 8, image::Luma([50]));
        for (x, y, v) in [(3, 3, 210), (4, 3, 0), (3, 4, 251), (4, 4, 140)] {
            img.put_pixel(x, y, image::Luma([v]));
        }
        let mut out = [0.0f32];
        rect_subpix(&img, 1, 1, Point2::new(3.867, 3.129), &mut out);
        assert_eq!(out[0].to_bits(), 1110518380, "{}", out[0]);
    }

    #[test]
    fn flat_image_leaves_corner_unchanged() {
        let img = GrayImage::from_pixel(30, 30, image::Luma([90]));
        let mut c = [Point2::new(12.3f32, 14.7)];
        corner_subpix(&img, &mut c, (3, 3), None, SubpixCriteria::default()).unwrap();
        assert_eq!(c[0], Point2::new(12.3, 14.7));
    }

    #[test]
    fn bad_inputs_are_errors() {
        let img = square();
        let crit = SubpixCriteria::default();
        let mut c = [Point2::new(60.0f32, 1.0)];
        assert!(matches!(
            corner_subpix(&img, &mut c, (3, 3), None, crit),
            Err(SubpixError::CornerOutside { index: 0, .. })
        ));
        let mut c = [Point2::new(f32::NAN, 1.0)];
        assert!(corner_subpix(&img, &mut c, (3, 3), None, crit).is_err());
        let mut c = [Point2::new(5.0f32, 5.0)];
        assert!(matches!(
            corner_subpix(&img, &mut c, (0, 3), None, crit),
            Err(SubpixError::EmptyWindow { .. })
        ));
        let tiny = GrayImage::new(6, 6);
        assert!(matches!(
            corner_subpix(&tiny, &mut c, (3, 3), None, crit),
            Err(SubpixError::ImageTooSmall { .. })
        ));
    }

    #[test]
    fn lane_refinement_is_bit_identical_to_the_scalar_loop() {
        // A blurred checker with noise; many corners, some converging early, some late.
        let img = GrayImage::from_fn(120, 90, |x, y| {
            let (u, v) = (
                x as f32 * 0.9 + y as f32 * 0.2,
                y as f32 * 0.95 - x as f32 * 0.15,
            );
            let s = ((u / 14.0).sin() * (v / 13.0).sin()).tanh() * 4.0;
            let noise = ((x * 7919 + y * 104_729) % 23) as f32;
            image::Luma([(120.0 + 25.0 * s.clamp(-3.0, 3.0) + noise) as u8])
        });
        let start: Vec<Point2<f32>> = (0..37)
            .map(|k| Point2::new(14.0 + (k % 7) as f32 * 13.3, 12.0 + (k / 7) as f32 * 12.7))
            .collect();
        let crit = SubpixCriteria {
            max_iterations: 30,
            epsilon: 0.001,
        };
        for half in [(2, 2), (5, 5), (11, 11), (4, 6)] {
            let mut lanes = start.clone();
            corner_subpix(&img, &mut lanes, half, None, crit).unwrap();
            // One at a time takes the scalar loop.
            for (k, &p) in start.iter().enumerate() {
                let mut one = [p];
                corner_subpix(&img, &mut one, half, None, crit).unwrap();
                assert_eq!(
                    (one[0].x.to_bits(), one[0].y.to_bits()),
                    (lanes[k].x.to_bits(), lanes[k].y.to_bits()),
                    "{half:?} corner {k}: scalar {:?} lanes {:?}",
                    one[0],
                    lanes[k]
                );
            }
        }
    }
}
