//! Corner refinement after identification, as OpenCV 4.14's detector does it.
//!
//! - [`subpix_half_window`]: the 4.9+ rule `min(cornerRefinementWinSize, max(1,
//!   round(relativeCornerRefinmentWinSize · moduleSize)))`, all in `f32` like OpenCV, then
//!   [`crate::imgproc::corner_subpix`].
//! - [`refine_contour_lines`]: `_refineCandidateLines`: the contour is split into the 4 runs
//!   that start at each corner (points before the first corner join the last run), a line is
//!   fitted to each run by least squares (y on x when the run is wider than tall, else x on y),
//!   and each corner becomes the crossing of its two lines. [`LineFit::Accurate`] (the
//!   default) fits and crosses in `f64` about the run's mean, the same on every CPU;
//!   [`LineFit::OpenCvParity`] solves the normal equations in `f32`, summed as OpenCV's pip
//!   wheel sums them, OpenBLAS included, whose order depends on the CPU's sgemm kernel.

use super::types::Pixel;
use crate::imgproc::{corner_subpix, SubpixCriteria};
use image::GrayImage;
use nalgebra::Point2;

/// OpenCV's `getAverageModuleSize`: the mean side length (`f32`) over the cells per side
/// including the border.
pub fn module_size(corners: &[Point2<f32>; 4], marker_size: usize, border_bits: usize) -> f32 {
    let mut sum = 0.0f32;
    for i in 0..4 {
        let d = corners[i] - corners[(i + 1) % 4];
        sum += (d.x * d.x + d.y * d.y).sqrt();
    }
    sum / (4.0 * (marker_size + 2 * border_bits) as f32)
}

/// The cornerSubPix half-window (pixels) for one marker: OpenCV 4.9+'s rule.
pub fn subpix_half_window(
    corners: &[Point2<f32>; 4],
    marker_size: usize,
    border_bits: usize,
    relative_win_size: f32,
    max_win_size: i32,
) -> usize {
    let rel = relative_win_size * module_size(corners, marker_size, border_bits);
    let rounded = if rel.is_finite() {
        rel.round_ties_even()
            .clamp(i32::MIN as f32, i32::MAX as f32) as i32
    } else {
        i32::MIN
    };
    rounded.max(1).min(max_win_size).max(1) as usize
}

/// Refines one marker's corners with cornerSubPix and the aruco window rule. Corners the
/// refinement cannot handle (image too small for the window) are left as they are.
pub fn refine_subpix(
    gray: &GrayImage,
    corners: &mut [Point2<f32>; 4],
    marker_size: usize,
    border_bits: usize,
    relative_win_size: f32,
    max_win_size: i32,
    criteria: SubpixCriteria,
) {
    let w = subpix_half_window(
        corners,
        marker_size,
        border_bits,
        relative_win_size,
        max_win_size,
    );
    let mut refined = *corners;
    if corner_subpix(gray, &mut refined, (w, w), None, criteria).is_ok() {
        *corners = refined;
    }
}

/// A line `a·x + b·y + c = 0` as OpenCV's `_interpolate2Dline` returns it.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    a: f32,
    b: f32,
    c: f32,
}

/// How [`refine_contour_lines`] fits and crosses the lines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LineFit {
    /// Least squares in `f64` about the run's mean, lines crossed in `f64`: the same answer on
    /// every CPU, and the better-conditioned one (the normal equations of pixel coordinates
    /// in `f32` lose about 7 of their 24 bits to the squared coordinates).
    Accurate,
    /// OpenCV 4.14's pip-wheel arithmetic: `f32` normal equations, `Aᵀb` of runs of
    /// [`BLAS_GEMM_MIN_ROWS`] points or more summed in OpenBLAS's depth blocks `(q, unroll)`
    /// ([`opencv_blas_block`] for this CPU's), `f32` Cramer crossing. Bit-exact with cv2 where
    /// the block is the one its OpenBLAS picked.
    OpenCvParity {
        /// OpenBLAS's `SGEMM_DEFAULT_Q` and `SGEMM_DEFAULT_UNROLL_M` on the machine compared.
        block: (usize, usize),
    },
}

impl LineFit {
    /// Parity with cv2 on this CPU (the block its OpenBLAS picks here).
    pub fn opencv() -> Self {
        LineFit::OpenCvParity {
            block: opencv_blas_block(),
        }
    }
}

/// Runs of at least this many points get `Aᵀb` from OpenBLAS in OpenCV's pip wheel: its
/// LAPACK HAL (`lapack_gemm32f`) hands a product to `cblas_sgemm` once the first matrix has
/// 100 rows, and computes smaller ones itself with `f64` sums.
pub const BLAS_GEMM_MIN_ROWS: usize = 100;
/// The depth block (`SGEMM_DEFAULT_Q`) and unroll (`SGEMM_DEFAULT_UNROLL_M`) of the sgemm
/// kernel that the pip wheel's OpenBLAS (0.3.15) picks at run time on this CPU: a product
/// deeper than the block is summed in `f32` chunks of its driver's sizes. Measured against
/// `cv2.gemm` on random integer points of 100–5000 rows, with `OPENBLAS_CORETYPE` forcing
/// each kernel: SkylakeX (Intel with AVX-512) 448 and 16; Haswell and Zen (AMD CPUs, and
/// Intel without AVX-512) 320 and 8. Other CPUs get the latter, unmeasured.
pub fn opencv_blas_block() -> (usize, usize) {
    if crate::simd::intel_with_avx512f() {
        (448, 16)
    } else {
        (320, 8)
    }
}

/// `Σ u·v` and `Σ v` as `cv2.gemm(A, b, GEMM_1_T)` gives them for A = [u 1], on OpenCV's
/// pip wheel: exact `f64` sums rounded to `f32` below [`BLAS_GEMM_MIN_ROWS`] points; above,
/// OpenBLAS's order: per depth chunk a sequential fused multiply-add from 0 in `f32`, the
/// chunks added in order.
fn blas_dot(points: &[(f32, f32)], (q, unroll): (usize, usize)) -> (f32, f32) {
    if points.len() < BLAS_GEMM_MIN_ROWS {
        let (uv, v) = points.iter().fold((0.0f64, 0.0f64), |(uv, sv), &(u, v)| {
            (uv + f64::from(u) * f64::from(v), sv + f64::from(v))
        });
        return (uv as f32, v as f32);
    }
    let (mut total_uv, mut total_v) = (0.0f32, 0.0f32);
    let mut start = 0;
    while start < points.len() {
        let rest = points.len() - start;
        let len = if rest >= 2 * q {
            q
        } else if rest > q {
            (rest / 2).div_ceil(unroll) * unroll
        } else {
            rest
        };
        let (mut uv, mut sv) = (0.0f32, 0.0f32);
        for &(u, v) in &points[start..start + len] {
            uv = u.mul_add(v, uv);
            sv += v;
        }
        total_uv += uv;
        total_v += sv;
        start += len;
    }
    (total_uv, total_v)
}

/// Least squares `v = k·u + m` over `(u, v)` pairs through the normal equations, as OpenCV's
/// float `solve(…, DECOMP_NORMAL)` computes them: `AᵀA` from `mulTransposed` (exact `f64`
/// sums rounded to `f32`), `Aᵀb` from [`blas_dot`], LU with partial pivoting in `f32`. A
/// singular system gives `(0, 0)` as OpenCV's failed solve does.
fn fit(points: &[(f32, f32)], block: (usize, usize)) -> (f32, f32) {
    let (mut suu, mut su) = (0.0f64, 0.0f64);
    for &(u, _) in points {
        let u = f64::from(u);
        suu += u * u;
        su += u;
    }
    let n = points.len() as f64;
    let (suv, sv) = blas_dot(points, block);
    // [suu su; su n] [k; m] = [suv; sv], LU with partial pivoting in f32.
    let mut a = [[suu as f32, su as f32], [su as f32, n as f32]];
    let mut b = [suv, sv];
    if a[1][0].abs() > a[0][0].abs() {
        a.swap(0, 1);
        b.swap(0, 1);
    }
    let eps = f32::EPSILON * 10.0;
    if a[0][0].abs() < eps {
        return (0.0, 0.0);
    }
    let d = -1.0 / a[0][0];
    let alpha = a[1][0] * d;
    a[1][1] += alpha * a[0][1];
    b[1] += alpha * b[0];
    if a[1][1].abs() < eps {
        return (0.0, 0.0);
    }
    let m = b[1] / a[1][1];
    let k = (b[0] - a[0][1] * m) / a[0][0];
    (k, m)
}

/// Whether the run spans more columns than rows (OpenCV then fits y on x, else x on y).
fn wider_than_tall(points: &[Point2<f32>]) -> bool {
    let (mut min_x, mut max_x, mut min_y, mut max_y) =
        (points[0].x, points[0].x, points[0].y, points[0].y);
    for p in points {
        min_x = min_x.min(p.x);
        max_x = max_x.max(p.x);
        min_y = min_y.min(p.y);
        max_y = max_y.max(p.y);
    }
    max_x - min_x > max_y - min_y
}

/// `v = k·u + m` by least squares in `f64` about the mean; `None` when every `u` is the same
/// (OpenCV's solve fails there too) or a sum overflows.
fn fit_accurate(points: &[(f32, f32)]) -> Option<(f64, f64)> {
    let n = points.len() as f64;
    let (mu, mv) = points.iter().fold((0.0f64, 0.0f64), |(a, b), &(u, v)| {
        (a + f64::from(u), b + f64::from(v))
    });
    let (mu, mv) = (mu / n, mv / n);
    let (mut suu, mut suv) = (0.0f64, 0.0f64);
    for &(u, v) in points {
        let (du, dv) = (f64::from(u) - mu, f64::from(v) - mv);
        suu += du * du;
        suv += du * dv;
    }
    let k = suv / suu;
    let m = mv - k * mu;
    (suu > 0.0 && k.is_finite() && m.is_finite()).then_some((k, m))
}

/// A line `a·x + b·y + c = 0` in `f64` ([`LineFit::Accurate`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line64 {
    a: f64,
    b: f64,
    c: f64,
}

/// [`interpolate_line`] in `f64` ([`LineFit::Accurate`]); `None` for a degenerate run.
fn interpolate_line_accurate(
    points: &[Point2<f32>],
    pairs: &mut Vec<(f32, f32)>,
) -> Option<Line64> {
    pairs.clear();
    if wider_than_tall(points) {
        pairs.extend(points.iter().map(|p| (p.x, p.y)));
        let (k, m) = fit_accurate(pairs)?;
        Some(Line64 {
            a: k,
            b: -1.0,
            c: m,
        })
    } else {
        pairs.extend(points.iter().map(|p| (p.y, p.x)));
        let (k, m) = fit_accurate(pairs)?;
        Some(Line64 {
            a: -1.0,
            b: k,
            c: m,
        })
    }
}

/// The crossing of two `f64` lines, rounded to `f32`; `None` when parallel.
fn cross_accurate(l1: Line64, l2: Line64) -> Option<Point2<f32>> {
    let det = l1.a * l2.b - l1.b * l2.a;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let x = (-l1.c * l2.b + l2.c * l1.b) / det;
    let y = (-l2.c * l1.a + l1.c * l2.a) / det;
    let p = Point2::new(x as f32, y as f32);
    (p.x.is_finite() && p.y.is_finite()).then_some(p)
}

fn interpolate_line(
    points: &[Point2<f32>],
    pairs: &mut Vec<(f32, f32)>,
    block: (usize, usize),
) -> Line {
    if wider_than_tall(points) {
        pairs.clear();
        pairs.extend(points.iter().map(|p| (p.x, p.y)));
        let (k, m) = fit(pairs, block);
        Line {
            a: k,
            b: -1.0,
            c: m,
        }
    } else {
        pairs.clear();
        pairs.extend(points.iter().map(|p| (p.y, p.x)));
        let (k, m) = fit(pairs, block);
        Line {
            a: -1.0,
            b: k,
            c: m,
        }
    }
}

/// `Matx22f::solve` of the two lines (Cramer's rule in `f32`); `None` when parallel.
fn cross(l1: Line, l2: Line) -> Option<Point2<f32>> {
    let det = l1.a * l2.b - l1.b * l2.a;
    if det == 0.0 || !det.is_finite() {
        return None;
    }
    let d = 1.0 / det;
    let (b0, b1) = (-l1.c, -l2.c);
    let p = Point2::new((b0 * l2.b - b1 * l1.b) * d, (b1 * l1.a - b0 * l2.a) * d);
    (p.x.is_finite() && p.y.is_finite()).then_some(p)
}

/// OpenCV's `_refineCandidateLines` on a marker's contour and corners (output order), with
/// the arithmetic of `fit`. Returns `false` and leaves the corners unchanged where OpenCV
/// would assert (a corner is not a contour pixel, a run has fewer than 2 points) or would
/// return (0, 0) (parallel lines; in [`LineFit::Accurate`] also a run whose fit is
/// degenerate, where OpenCV's failed solve gives a line through the origin).
pub fn refine_contour_lines(
    contour: &[Pixel],
    corners: &mut [Point2<f32>; 4],
    fit: LineFit,
) -> bool {
    let mut runs: [Vec<Point2<f32>>; 5] = Default::default();
    let mut corner_index = [None::<usize>; 4];
    let mut group = 4;
    for (i, p) in contour.iter().enumerate() {
        let q = Point2::new(p.x as f32, p.y as f32);
        for (j, c) in corners.iter().enumerate() {
            if *c == q {
                corner_index[j] = Some(i);
                group = j;
            }
        }
        runs[group].push(q);
    }
    let [Some(c0), Some(c1), Some(c2), Some(c3)] = corner_index else {
        return false;
    };
    let extra = std::mem::take(&mut runs[4]);
    runs[group].extend(extra);
    let mut inc = 1;
    if c0 > c1 && c3 > c0 {
        inc = -1;
    }
    if c2 > c3 && c1 > c2 {
        inc = -1;
    }
    if runs[..4].iter().any(|r| r.len() < 2) {
        return false;
    }
    let mut pairs = Vec::new();
    let other = |i: usize| if inc < 0 { (i + 1) % 4 } else { (i + 3) % 4 };
    let mut out = *corners;
    match fit {
        LineFit::Accurate => {
            let mut lines = [Line64 {
                a: 0.0,
                b: 0.0,
                c: 0.0,
            }; 4];
            for (l, r) in lines.iter_mut().zip(&runs[..4]) {
                match interpolate_line_accurate(r, &mut pairs) {
                    Some(line) => *l = line,
                    None => return false,
                }
            }
            for (i, o) in out.iter_mut().enumerate() {
                match cross_accurate(lines[i], lines[other(i)]) {
                    Some(p) => *o = p,
                    None => return false,
                }
            }
        }
        LineFit::OpenCvParity { block } => {
            let lines: Vec<Line> = runs[..4]
                .iter()
                .map(|r| interpolate_line(r, &mut pairs, block))
                .collect();
            for (i, o) in out.iter_mut().enumerate() {
                match cross(lines[i], lines[other(i)]) {
                    Some(p) => *o = p,
                    None => return false,
                }
            }
        }
    }
    *corners = out;
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_contour(x0: i32, y0: i32, s: i32) -> Vec<Pixel> {
        let mut c = Vec::new();
        for x in x0..x0 + s {
            c.push(Pixel { x, y: y0 });
        }
        for y in y0..y0 + s {
            c.push(Pixel { x: x0 + s, y });
        }
        for x in (x0 + 1..=x0 + s).rev() {
            c.push(Pixel { x, y: y0 + s });
        }
        for y in (y0 + 1..=y0 + s).rev() {
            c.push(Pixel { x: x0, y });
        }
        c
    }

    #[test]
    fn axis_aligned_square_keeps_its_corners() {
        let contour = square_contour(10, 20, 30);
        let corners = [
            Point2::new(10.0f32, 20.0),
            Point2::new(40.0, 20.0),
            Point2::new(40.0, 50.0),
            Point2::new(10.0, 50.0),
        ];
        let before = corners;
        for fit in [LineFit::Accurate, LineFit::opencv()] {
            let mut c = corners;
            assert!(refine_contour_lines(&contour, &mut c, fit));
            for (a, b) in c.iter().zip(&before) {
                assert!((a - b).norm() < 1e-3, "{fit:?}: {c:?}");
            }
        }
    }

    #[test]
    fn corner_not_on_contour_is_left_alone() {
        let contour = square_contour(0, 0, 10);
        let mut corners = [
            Point2::new(0.5f32, 0.0),
            Point2::new(10.0, 0.0),
            Point2::new(10.0, 10.0),
            Point2::new(0.0, 10.0),
        ];
        let before = corners;
        for fit in [LineFit::Accurate, LineFit::opencv()] {
            assert!(!refine_contour_lines(&contour, &mut corners, fit));
            assert_eq!(corners, before);
            assert!(!refine_contour_lines(&[], &mut corners, fit));
        }
    }

    /// A long, slightly tilted run of integer pixels (v ≈ 0.013·u + 700), as a 1000-pixel
    /// marker side gives.
    fn long_run() -> Vec<(f32, f32)> {
        (0..1000)
            .map(|i| {
                let u = 300.0 + i as f32;
                (
                    u,
                    (0.013 * u + 700.0 + 0.4 * ((i * 7919) % 13) as f32 / 13.0).round(),
                )
            })
            .collect()
    }

    #[test]
    fn accurate_fit_is_the_least_squares_line() {
        let run = long_run();
        let (k, m) = fit_accurate(&run).unwrap();
        // Independent reference: the least-squares solution of [u 1]·[k m]ᵀ = v by SVD.
        let a = nalgebra::DMatrix::from_fn(run.len(), 2, |r, c| {
            if c == 0 {
                f64::from(run[r].0)
            } else {
                1.0
            }
        });
        let b = nalgebra::DVector::from_iterator(run.len(), run.iter().map(|p| f64::from(p.1)));
        let x = a.svd(true, true).solve(&b, 1e-12).unwrap();
        assert!(
            (k - x[0]).abs() < 1e-12 && (m - x[1]).abs() < 1e-9,
            "{k} {m} vs {x}"
        );
        assert_eq!(fit_accurate(&[(3.0, 1.0), (3.0, 2.0)]), None);
    }

    #[test]
    fn parity_sums_depend_on_the_blas_block_and_accurate_has_none() {
        // OpenBLAS's two measured kernels sum a 1000-point run in different chunks, so
        // parity answers depend on the CPU; the accurate fit takes no block at all.
        let run = long_run();
        let intel = blas_dot(&run, (448, 16));
        let amd = blas_dot(&run, (320, 8));
        assert_ne!(intel, amd);
        let exact: f64 = run.iter().map(|&(u, v)| f64::from(u) * f64::from(v)).sum();
        for (uv, _) in [intel, amd] {
            assert!((f64::from(uv) - exact).abs() / exact < 1e-5);
        }
    }

    #[test]
    fn window_rule_follows_module_size() {
        // 4x4 marker, side 60 px: module 10 px, 0.3 * 10 = 3.
        let c = [
            Point2::new(0.0f32, 0.0),
            Point2::new(60.0, 0.0),
            Point2::new(60.0, 60.0),
            Point2::new(0.0, 60.0),
        ];
        assert_eq!(subpix_half_window(&c, 4, 1, 0.3, 5), 3);
        assert_eq!(subpix_half_window(&c, 4, 1, 1.0, 5), 5);
        assert_eq!(subpix_half_window(&c, 4, 1, 0.01, 5), 1);
        assert_eq!(subpix_half_window(&c, 4, 1, f32::NAN, 5), 1);
    }
}
