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

use super::types::Pixel;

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

    // 3. Clean-up pass, in place, as OpenCV's loop does it.
    let n = out.len();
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

    proptest! {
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
