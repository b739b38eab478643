//! Polygon approximation and convexity exactly as OpenCV's `approxPolyDP(closed = true)` and
//! `isContourConvex` compute them for integer contours (imgproc `approx.cpp`, `shapedescr`).
//!
//! approxPolyDP on a closed curve of n points with tolerance ε:
//! 1. **Seed**: three passes; each starts at a point (pass 1 at point 0, later passes at the
//!    previous pass's farthest point) and finds the point with the largest squared distance
//!    from it (the first maximum wins, and the index is kept when no point is farther than
//!    0). The third pass's start S and farthest point F cut the curve into S→F and F→S. If
//!    that largest squared distance is ≤ ε², the output is the single point S.
//! 2. **Split**: a stack of slices, S→F popped first. For slice (a, b) the interior point with
//!    the largest |cross(p − a, b − a)| (first maximum) splits it when max² > ε²·|b − a|²; the
//!    left half is processed first. A slice that is not split (or has no interior point)
//!    writes its start point.
//! 3. **Clean-up**: one cyclic pass over the output, starting with the last vertex as the
//!    previous one, drops a vertex p between s and e when cross(p − s, e − s)² ≤ ε²/2·|e − s|²,
//!    e − s has both components non-zero, and (p − s)·(e − p) ≥ 0; the pass rewrites the array
//!    in place and, when a vertex is dropped, also skips the check of the next one (OpenCV's
//!    in-place loop, reproduced step by step here, including its wrap-around reads).
//!
//! All arithmetic is in f64 on integer inputs, as OpenCV does, so results are exact.

use super::Pixel;

/// Largest ε OpenCV accepts (`approxPolyDP` raises for ε ≥ 1e30).
const MAX_EPSILON: f64 = 1e30;

/// Reusable buffers for [`approx_poly_dp_closed_into`].
#[derive(Debug, Default, Clone)]
pub struct ApproxScratch {
    stack: Vec<(usize, usize)>,
}

/// OpenCV's `approxPolyDP(contour, epsilon, closed = true)` for integer points (ε in pixels).
/// Returns no vertex for an empty contour or an ε OpenCV rejects (negative, NaN, ≥ 1e30).
pub fn approx_poly_dp_closed(contour: &[Pixel], epsilon: f64) -> Vec<Pixel> {
    let mut out = Vec::new();
    approx_poly_dp_closed_into(contour, epsilon, &mut ApproxScratch::default(), &mut out);
    out
}

/// [`approx_poly_dp_closed`] writing into `out` (cleared first), with reusable buffers.
///
/// Contours with every coordinate within ±16383 (any image up to 16383 pixels
/// wide) take an exact 32-bit integer path whose distance loops vectorise (AVX2 when the CPU
/// has it); others the f64 arithmetic OpenCV uses. Both compute the same integers, so the
/// output is the same.
pub fn approx_poly_dp_closed_into(
    contour: &[Pixel],
    epsilon: f64,
    scratch: &mut ApproxScratch,
    out: &mut Vec<Pixel>,
) {
    out.clear();
    let count = contour.len();
    if count == 0 || !(0.0..MAX_EPSILON).contains(&epsilon) {
        return;
    }
    let eps2 = epsilon * epsilon;
    if small_coordinates(contour) {
        seed_and_split_i32(contour, eps2, scratch, out);
    } else {
        seed_and_split::<F64>(contour, eps2, scratch, out);
    }
    clean_up(out, eps2);
}

/// Largest |coordinate| of the 32-bit path: differences stay below 2¹⁵, so squared distances
/// and cross products stay below 2³¹.
const SMALL_COORD: i32 = (1 << 14) - 1;

/// Whether every coordinate is within ±[`SMALL_COORD`] (one vectorisable pass).
fn small_coordinates(contour: &[Pixel]) -> bool {
    let bound = 2 * SMALL_COORD as u32;
    let worst = contour.iter().fold(0u32, |m, p| {
        m.max((p.x.wrapping_add(SMALL_COORD)) as u32)
            .max((p.y.wrapping_add(SMALL_COORD)) as u32)
    });
    worst <= bound
}

/// The distance arithmetic of the seed and split passes, on contiguous runs of points.
trait Metric {
    /// A distance: squared distance or |cross product|, exact.
    type D: Copy + PartialOrd + Default;
    fn to_f64(d: Self::D) -> f64;
    /// Largest squared distance to `s` in `seg` (0 for none).
    fn max_sq(seg: &[Pixel], s: Pixel) -> Self::D;
    /// Index of the first point of `seg` at squared distance `v` from `s`.
    fn first_sq(seg: &[Pixel], s: Pixel, v: Self::D) -> Option<usize>;
    /// Largest |(p − a) × (dx, dy)| in `seg` (0 for none).
    fn max_cross(seg: &[Pixel], a: Pixel, dx: i32, dy: i32) -> Self::D;
    /// Index of the first point of `seg` whose |cross product| is `v`.
    fn first_cross(seg: &[Pixel], a: Pixel, dx: i32, dy: i32, v: Self::D) -> Option<usize>;
}

/// OpenCV's own f64 arithmetic (exact for integer coordinates below 2²⁶).
struct F64;

impl Metric for F64 {
    type D = f64;
    fn to_f64(d: f64) -> f64 {
        d
    }
    fn max_sq(seg: &[Pixel], s: Pixel) -> f64 {
        seg.iter().map(|&p| sq_f64(p, s)).fold(0.0, f64::max)
    }
    fn first_sq(seg: &[Pixel], s: Pixel, v: f64) -> Option<usize> {
        seg.iter().position(|&p| sq_f64(p, s) == v)
    }
    fn max_cross(seg: &[Pixel], a: Pixel, dx: i32, dy: i32) -> f64 {
        seg.iter()
            .map(|&p| cross_f64(p, a, dx, dy))
            .fold(0.0, f64::max)
    }
    fn first_cross(seg: &[Pixel], a: Pixel, dx: i32, dy: i32, v: f64) -> Option<usize> {
        seg.iter().position(|&p| cross_f64(p, a, dx, dy) == v)
    }
}

#[inline(always)]
fn sq_f64(p: Pixel, s: Pixel) -> f64 {
    let dx = f64::from(p.x - s.x);
    let dy = f64::from(p.y - s.y);
    dx * dx + dy * dy
}

#[inline(always)]
fn cross_f64(p: Pixel, a: Pixel, dx: i32, dy: i32) -> f64 {
    (f64::from(p.y - a.y) * f64::from(dx) - f64::from(p.x - a.x) * f64::from(dy)).abs()
}

/// Exact 32-bit arithmetic for coordinates within ±[`SMALL_COORD`]: the maxima are
/// vectorised reductions, the first index a blockwise search.
struct I32;

/// Points per block of the first-index searches (one vectorised test per block).
const BLOCK: usize = 16;

impl Metric for I32 {
    type D = i32;
    fn to_f64(d: i32) -> f64 {
        f64::from(d)
    }
    #[inline(always)]
    fn max_sq(seg: &[Pixel], s: Pixel) -> i32 {
        seg.iter().map(|&p| sq_i32(p, s)).fold(0, i32::max)
    }
    #[inline(always)]
    fn first_sq(seg: &[Pixel], s: Pixel, v: i32) -> Option<usize> {
        first_where(seg, |p| sq_i32(p, s) == v)
    }
    #[inline(always)]
    fn max_cross(seg: &[Pixel], a: Pixel, dx: i32, dy: i32) -> i32 {
        seg.iter()
            .map(|&p| cross_i32(p, a, dx, dy))
            .fold(0, i32::max)
    }
    #[inline(always)]
    fn first_cross(seg: &[Pixel], a: Pixel, dx: i32, dy: i32, v: i32) -> Option<usize> {
        first_where(seg, |p| cross_i32(p, a, dx, dy) == v)
    }
}

#[inline(always)]
fn sq_i32(p: Pixel, s: Pixel) -> i32 {
    let (dx, dy) = (p.x - s.x, p.y - s.y);
    dx * dx + dy * dy
}

#[inline(always)]
fn cross_i32(p: Pixel, a: Pixel, dx: i32, dy: i32) -> i32 {
    ((p.y - a.y) * dx - (p.x - a.x) * dy).abs()
}

/// First index where `f` holds: a branch-free test per block, then the block searched.
#[inline(always)]
fn first_where(seg: &[Pixel], f: impl Fn(Pixel) -> bool) -> Option<usize> {
    for (b, block) in seg.chunks(BLOCK).enumerate() {
        if block.iter().fold(false, |any, &p| any | f(p)) {
            return block.iter().position(|&p| f(p)).map(|i| b * BLOCK + i);
        }
    }
    None
}

crate::simd::twin! {
    /// [`seed_and_split`] in 32-bit arithmetic, compiled for AVX2 + FMA when the CPU has them.
    fn seed_and_split_i32(
        contour: &[Pixel],
        eps2: f64,
        scratch: &mut ApproxScratch,
        out: &mut Vec<Pixel>,
    ) {
        seed_and_split::<I32>(contour, eps2, scratch, out)
    }
}

/// Steps 1 and 2 (module docs) on a non-empty contour, vertices into `out`. The cyclic runs of
/// points are handled as at most two contiguous slices.
#[inline(always)]
fn seed_and_split<M: Metric>(
    contour: &[Pixel],
    eps2: f64,
    scratch: &mut ApproxScratch,
    out: &mut Vec<Pixel>,
) {
    let count = contour.len();
    // 1. Seed: three farthest-point passes; j counts the steps from the pass's start.
    let mut pos = 0usize;
    let mut far = 0usize;
    let mut start = contour[0];
    let mut le_eps = false;
    for _ in 0..3 {
        pos = (pos + far) % count;
        start = contour[pos];
        let (tail, head) = (&contour[pos + 1..], &contour[..pos]);
        let (m_tail, m_head) = (M::max_sq(tail, start), M::max_sq(head, start));
        let max = if m_head > m_tail { m_head } else { m_tail };
        if max > M::D::default() {
            // The first maximum in traversal order: the tail comes first.
            let found = if m_tail == max {
                M::first_sq(tail, start, max).map(|i| i + 1)
            } else {
                M::first_sq(head, start, max).map(|i| count - pos + i)
            };
            far = found.unwrap_or(far);
        }
        le_eps = M::to_f64(max) <= eps2;
    }
    let stack = &mut scratch.stack;
    stack.clear();
    if le_eps {
        out.push(start);
    } else {
        let s = pos % count;
        let f = (far + s) % count;
        stack.push((f, s));
        stack.push((s, f));
    }

    // 2. Split recursively: the interior of slice (a, b) runs from a + 1 to b − 1, cyclically.
    while let Some((a, b)) = stack.pop() {
        let end = contour[b];
        let sp = contour[a];
        let (first, second): (&[Pixel], &[Pixel]) = if a < b {
            (&contour[a + 1..b], &[])
        } else {
            (&contour[a + 1..], &contour[..b])
        };
        let dx = end.x - sp.x;
        let dy = end.y - sp.y;
        let split = if first.is_empty() && second.is_empty() {
            None
        } else {
            let m1 = M::max_cross(first, sp, dx, dy);
            let m2 = M::max_cross(second, sp, dx, dy);
            let max = if m2 > m1 { m2 } else { m1 };
            let (fdx, fdy) = (f64::from(dx), f64::from(dy));
            let md = M::to_f64(max);
            if md * md <= eps2 * (fdx * fdx + fdy * fdy) {
                None
            } else {
                if m1 == max {
                    M::first_cross(first, sp, dx, dy, max).map(|i| a + 1 + i)
                } else {
                    M::first_cross(second, sp, dx, dy, max)
                }
            }
        };
        match split {
            None => out.push(sp),
            Some(m) => {
                stack.push((m, b));
                stack.push((a, m));
            }
        }
    }
}

/// 3. The clean-up pass, in place, as OpenCV's loop does it.
fn clean_up(out: &mut Vec<Pixel>, eps2: f64) {
    let n = out.len();
    if n == 0 {
        return;
    }
    let mut new_count = n;
    let wrap = |i: usize| if i + 1 >= n { 0 } else { i + 1 };
    let mut pos = n - 1;
    let mut s = out[pos];
    pos = wrap(pos);
    let mut wpos = pos;
    let mut pt = out[pos];
    pos = wrap(pos);
    let mut i = 0;
    while i < n && new_count > 2 {
        let e = out[pos];
        pos = wrap(pos);
        let dx = f64::from(e.x - s.x);
        let dy = f64::from(e.y - s.y);
        let dist = (f64::from(pt.x - s.x) * dy - f64::from(pt.y - s.y) * dx).abs();
        let inner = f64::from(pt.x - s.x) * f64::from(e.x - pt.x)
            + f64::from(pt.y - s.y) * f64::from(e.y - pt.y);
        if dist * dist <= 0.5 * eps2 * (dx * dx + dy * dy) && dx != 0.0 && dy != 0.0 && inner >= 0.0
        {
            new_count -= 1;
            s = e;
            out[wpos] = e;
            wpos = wrap(wpos);
            pt = out[pos];
            pos = wrap(pos);
            i += 2;
            continue;
        }
        s = pt;
        out[wpos] = pt;
        wpos = wrap(wpos);
        pt = e;
        i += 1;
    }
    out.truncate(new_count);
}

/// OpenCV's `isContourConvex` for integer points: every turn has the same strict sign (a
/// straight or repeated vertex makes it non-convex); false for no point.
pub fn is_contour_convex(points: &[Pixel]) -> bool {
    let n = points.len();
    if n == 0 {
        return false;
    }
    let mut prev = points[(2 * n - 2) % n];
    let mut cur = points[n - 1];
    let mut dx0 = i64::from(cur.x) - i64::from(prev.x);
    let mut dy0 = i64::from(cur.y) - i64::from(prev.y);
    let mut orientation = 0u8;
    for &p in points {
        prev = cur;
        cur = p;
        let dx = i64::from(cur.x) - i64::from(prev.x);
        let dy = i64::from(cur.y) - i64::from(prev.y);
        let dxdy0 = dx * dy0;
        let dydx0 = dy * dx0;
        orientation |= if dydx0 > dxdy0 {
            1
        } else if dydx0 < dxdy0 {
            2
        } else {
            3
        };
        if orientation == 3 {
            return false;
        }
        dx0 = dx;
        dy0 = dy;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The original one-point-at-a-time f64 implementation (the reference for both paths).
    fn reference_approx(
        contour: &[Pixel],
        epsilon: f64,
        scratch: &mut ApproxScratch,
        out: &mut Vec<Pixel>,
    ) {
        out.clear();
        let count = contour.len();
        if count == 0 || !(0.0..MAX_EPSILON).contains(&epsilon) {
            return;
        }
        let eps2 = epsilon * epsilon;
        let next = |i: usize| if i + 1 >= count { 0 } else { i + 1 };

        // 1. Seed: three farthest-point passes.
        let mut pos = 0usize;
        let mut far = 0usize;
        let mut start = contour[0];
        let mut le_eps = false;
        for _ in 0..3 {
            pos = (pos + far) % count;
            start = contour[pos];
            let mut max_dist = 0.0f64;
            let mut p = next(pos);
            for j in 1..count {
                let pt = contour[p];
                let dx = f64::from(pt.x - start.x);
                let dy = f64::from(pt.y - start.y);
                let dist = dx * dx + dy * dy;
                if dist > max_dist {
                    max_dist = dist;
                    far = j;
                }
                p = next(p);
            }
            le_eps = max_dist <= eps2;
        }
        let stack = &mut scratch.stack;
        stack.clear();
        if le_eps {
            out.push(start);
        } else {
            let s = pos % count;
            let f = (far + s) % count;
            stack.push((f, s));
            stack.push((s, f));
        }

        // 2. Split recursively.
        while let Some((a, b)) = stack.pop() {
            let end = contour[b];
            let sp = contour[a];
            let mut p = next(a);
            let split;
            if p != b {
                let dx = f64::from(end.x - sp.x);
                let dy = f64::from(end.y - sp.y);
                let mut max_dist = 0.0f64;
                let mut at = a;
                while p != b {
                    let pt = contour[p];
                    let dist = (f64::from(pt.y - sp.y) * dx - f64::from(pt.x - sp.x) * dy).abs();
                    if dist > max_dist {
                        max_dist = dist;
                        at = p;
                    }
                    p = next(p);
                }
                split = if max_dist * max_dist <= eps2 * (dx * dx + dy * dy) {
                    None
                } else {
                    Some(at)
                };
            } else {
                split = None;
            }
            match split {
                None => out.push(sp),
                Some(m) => {
                    stack.push((m, b));
                    stack.push((a, m));
                }
            }
        }

        // 3. The clean-up pass is the production one: the reference checks the seed and the
        // splitting above.
        clean_up(out, eps2);
    }

    fn pts(v: &[(i32, i32)]) -> Vec<Pixel> {
        v.iter().map(|&(x, y)| Pixel { x, y }).collect()
    }

    /// The contour of a filled axis-aligned square, OpenCV's start and direction.
    fn square_contour(x0: i32, y0: i32, side: i32) -> Vec<Pixel> {
        let mut v = Vec::new();
        for y in y0..y0 + side - 1 {
            v.push((x0, y));
        }
        for x in x0..x0 + side - 1 {
            v.push((x, y0 + side - 1));
        }
        for y in (y0 + 1..y0 + side).rev() {
            v.push((x0 + side - 1, y));
        }
        for x in (x0 + 1..x0 + side).rev() {
            v.push((x, y0));
        }
        pts(&v)
    }

    #[test]
    fn square_contour_gives_its_four_corners() {
        let c = square_contour(10, 20, 30);
        let a = approx_poly_dp_closed(&c, 0.03 * c.len() as f64);
        assert_eq!(a.len(), 4);
        let mut sorted = a.clone();
        sorted.sort_by_key(|p| (p.x, p.y));
        assert_eq!(sorted, pts(&[(10, 20), (10, 49), (39, 20), (39, 49)]));
        assert!(is_contour_convex(&a));
    }

    #[test]
    fn degenerate_inputs() {
        assert!(approx_poly_dp_closed(&[], 1.0).is_empty());
        let one = pts(&[(3, 4)]);
        assert_eq!(approx_poly_dp_closed(&one, 1.0), one);
        assert!(approx_poly_dp_closed(&one, f64::NAN).is_empty());
        assert!(approx_poly_dp_closed(&one, -1.0).is_empty());
        let same = pts(&[(3, 4), (3, 4), (3, 4)]);
        assert_eq!(approx_poly_dp_closed(&same, 0.0), pts(&[(3, 4)]));
        assert!(!is_contour_convex(&[]));
        assert!(!is_contour_convex(&pts(&[(0, 0), (1, 0), (2, 0), (1, 1)])));
    }

    /// A closed 8-connected random walk (contour-like: long runs, corners, revisits).
    fn walk(steps: &[(u8, u8)], x0: i32, y0: i32) -> Vec<Pixel> {
        const D: [(i32, i32); 8] = [
            (1, 0),
            (1, -1),
            (0, -1),
            (-1, -1),
            (-1, 0),
            (-1, 1),
            (0, 1),
            (1, 1),
        ];
        let mut p = Pixel { x: x0, y: y0 };
        let mut v = Vec::new();
        for &(d, run) in steps {
            for _ in 0..run {
                v.push(p);
                p.x += D[usize::from(d & 7)].0;
                p.y += D[usize::from(d & 7)].1;
            }
        }
        v
    }

    fn both_paths(c: &[Pixel], eps: f64) -> (Vec<Pixel>, Vec<Pixel>) {
        let mut scratch = ApproxScratch::default();
        let (mut a, mut b) = (Vec::new(), Vec::new());
        seed_and_split::<I32>(c, eps * eps, &mut scratch, &mut a);
        clean_up(&mut a, eps * eps);
        seed_and_split::<F64>(c, eps * eps, &mut scratch, &mut b);
        clean_up(&mut b, eps * eps);
        (a, b)
    }

    #[test]
    fn small_coordinates_bounds() {
        let p = |x, y| Pixel { x, y };
        assert!(small_coordinates(&[p(SMALL_COORD, -SMALL_COORD)]));
        assert!(!small_coordinates(&[p(SMALL_COORD + 1, 0)]));
        assert!(!small_coordinates(&[p(0, -SMALL_COORD - 1)]));
        assert!(!small_coordinates(&[p(i32::MIN, 0)]));
        assert!(small_coordinates(&[]));
    }

    #[test]
    fn extreme_small_coordinates_do_not_overflow() {
        let (m, n) = (SMALL_COORD, -SMALL_COORD);
        let c = pts(&[(n, n), (m, n), (m, m), (n, m), (0, 0), (m, 0), (n, 1)]);
        for eps in [0.0, 1.0, 100.0, 1e5] {
            let (a, b) = both_paths(&c, eps);
            assert_eq!(a, b, "eps {eps}");
        }
    }

    proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn fast_paths_equal_the_reference_on_walks(
            steps in prop::collection::vec((0u8..8, 1u8..12), 1..40),
            x0 in 0i32..200, y0 in 0i32..200, rate in 0.0f64..0.2,
        ) {
            let c = walk(&steps, x0, y0);
            let eps = rate * c.len() as f64;
            let mut expected = Vec::new();
            reference_approx(&c, eps, &mut ApproxScratch::default(), &mut expected);
            prop_assert_eq!(&approx_poly_dp_closed(&c, eps), &expected);
            let (a, b) = both_paths(&c, eps);
            prop_assert_eq!(&a, &expected);
            prop_assert_eq!(&b, &expected);
        }

        #[test]
        fn fast_paths_equal_the_reference_on_point_sets(
            v in prop::collection::vec((-60i32..60, -60i32..60), 1..80), rate in 0.0f64..0.3,
            far in prop::bool::ANY,
        ) {
            // `far` moves the points beyond the 32-bit path's range (the f64 path runs).
            let shift = if far { 1 << 20 } else { 0 };
            let c: Vec<Pixel> = v.iter().map(|&(x, y)| Pixel { x: x + shift, y }).collect();
            let eps = rate * c.len() as f64;
            let mut expected = Vec::new();
            reference_approx(&c, eps, &mut ApproxScratch::default(), &mut expected);
            prop_assert_eq!(approx_poly_dp_closed(&c, eps), expected);
        }

        #[test]
        fn output_vertices_are_contour_points(
            v in prop::collection::vec((0i32..50, 0i32..50), 1..60), rate in 0.0f64..0.2
        ) {
            let c = pts(&v);
            let a = approx_poly_dp_closed(&c, rate * c.len() as f64);
            prop_assert!(!a.is_empty());
            prop_assert!(a.len() <= c.len());
            for p in &a {
                prop_assert!(c.contains(p));
            }
        }
    }
}
