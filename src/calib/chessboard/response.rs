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
    pub fn sample(&self, x: f32, y: f32) -> f32 {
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

/// The working image: `gray` averaged over `factor × factor` blocks (`factor = 1` copies).
/// Working pixel `(u, v)` covers full-resolution pixels `factor·u .. factor·u + factor − 1`,
/// so its centre is at full-resolution `factor·u + (factor − 1)/2`.
pub fn working_image(gray: &GrayImage, factor: usize) -> FloatImage {
    let (fw, fh) = (gray.width() as usize, gray.height() as usize);
    let f = factor.max(1);
    let (w, h) = (fw / f, fh / f);
    let src = gray.as_raw();
    let mut data = vec![0.0f32; w * h];
    let norm = 1.0 / (f * f) as f32;
    data.par_chunks_mut(w.max(1) * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(band, rows)| {
            for (k, row) in rows.chunks_mut(w.max(1)).enumerate() {
                let v = band * ROWS_PER_TASK + k;
                if f == 1 {
                    for (o, &p) in row.iter_mut().zip(&src[v * fw..v * fw + w]) {
                        *o = f32::from(p);
                    }
                    continue;
                }
                for (u, o) in row.iter_mut().enumerate() {
                    let mut sum = 0u32;
                    for dy in 0..f {
                        let base = (v * f + dy) * fw + u * f;
                        for &p in &src[base..base + f] {
                            sum += u32::from(p);
                        }
                    }
                    *o = sum as f32 * norm;
                }
            }
        });
    FloatImage {
        width: w,
        height: h,
        data,
    }
}

/// Binomial `[1 4 6 4 1]/16` blur in both directions (σ = 1 pixel), replicated border.
fn blur(img: &FloatImage) -> FloatImage {
    let (w, h) = (img.width, img.height);
    let src = &img.data;
    let mut vert = vec![0.0f32; w * h];
    vert.par_chunks_mut(w * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(band, rows)| {
            for (k, row) in rows.chunks_mut(w).enumerate() {
                let y = (band * ROWS_PER_TASK + k) as i64;
                let r = |d: i64| {
                    let yy = (y + d).clamp(0, h as i64 - 1) as usize;
                    &src[yy * w..yy * w + w]
                };
                let (a, b, c, d, e) = (r(-2), r(-1), r(0), r(1), r(2));
                for (o, ((((a, b), c), d), e)) in
                    row.iter_mut().zip(a.iter().zip(b).zip(c).zip(d).zip(e))
                {
                    *o = (a + e + 4.0 * (b + d) + 6.0 * c) * (1.0 / 16.0);
                }
            }
        });
    let mut out = vec![0.0f32; w * h];
    out.par_chunks_mut(w * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(band, rows)| {
            for (k, row) in rows.chunks_mut(w).enumerate() {
                let y = band * ROWS_PER_TASK + k;
                let s = &vert[y * w..y * w + w];
                let at = |x: i64| s[x.clamp(0, w as i64 - 1) as usize];
                let edge = |x: usize| {
                    let xi = x as i64;
                    (at(xi - 2) + at(xi + 2) + 4.0 * (at(xi - 1) + at(xi + 1)) + 6.0 * s[x])
                        * (1.0 / 16.0)
                };
                if w < 5 {
                    for (x, o) in row.iter_mut().enumerate() {
                        *o = edge(x);
                    }
                    continue;
                }
                for x in [0, 1, w - 2, w - 1] {
                    row[x] = edge(x);
                }
                let n = w - 4;
                for (o, ((((a, b), c), d), e)) in row[2..w - 2].iter_mut().zip(
                    s[..n]
                        .iter()
                        .zip(&s[1..n + 1])
                        .zip(&s[2..n + 2])
                        .zip(&s[3..n + 3])
                        .zip(&s[4..n + 4]),
                ) {
                    *o = (a + e + 4.0 * (b + d) + 6.0 * c) * (1.0 / 16.0);
                }
            }
        });
    FloatImage {
        width: w,
        height: h,
        data: out,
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

/// Saddle response `Ixy² − Ixx·Iyy` of the blurred image (zero on a 2-pixel border).
fn saddle(blurred: &FloatImage) -> Vec<f32> {
    let (w, h) = (blurred.width, blurred.height);
    let b = &blurred.data;
    let mut out = vec![0.0f32; w * h];
    out.par_chunks_mut(w * ROWS_PER_TASK)
        .enumerate()
        .for_each(|(band, rows)| {
            for (k, row) in rows.chunks_mut(w).enumerate() {
                let y = band * ROWS_PER_TASK + k;
                if y < 2 || y + 2 >= h {
                    continue;
                }
                let up = &b[(y - 1) * w..y * w];
                let mid = &b[y * w..(y + 1) * w];
                let down = &b[(y + 1) * w..(y + 2) * w];
                if w < 5 {
                    continue;
                }
                let n = w - 4;
                let it = row[2..w - 2]
                    .iter_mut()
                    .zip(mid[1..n + 1].iter().zip(&mid[2..n + 2]).zip(&mid[3..n + 3]))
                    .zip(up[1..n + 1].iter().zip(&up[2..n + 2]).zip(&up[3..n + 3]))
                    .zip(
                        down[1..n + 1]
                            .iter()
                            .zip(&down[2..n + 2])
                            .zip(&down[3..n + 3]),
                    );
                for (((o, ((ml, mc), mr)), ((ul, uc), ur)), ((dl, dc), dr)) in it {
                    let ixx = mr - 2.0 * mc + ml;
                    let iyy = dc - 2.0 * mc + uc;
                    let ixy = 0.25 * (dr - dl - ur + ul);
                    *o = ixy * ixy - ixx * iyy;
                }
            }
        });
    out
}

/// Corner candidates of the working image: strict 3×3 maxima of the saddle response whose
/// square root is at least `max(min_strength, relative · strongest)`, strongest first, at
/// most `max_count`, none within `min_distance` pixels of a stronger one.
/// Also returns the saddle response map (row-major, working pixels).
pub fn candidates(
    work: &FloatImage,
    min_strength: f32,
    relative: f32,
    min_distance: f32,
    max_count: usize,
) -> (Vec<Candidate>, Vec<f32>) {
    let (w, h) = (work.width, work.height);
    if w < 7 || h < 7 {
        return (Vec::new(), Vec::new());
    }
    let s = saddle(&blur(work));
    let peak = s.par_iter().copied().reduce(|| 0.0f32, f32::max);
    let floor = min_strength.max(relative * peak.max(0.0).sqrt());
    let t = floor * floor;
    if peak.is_nan() || peak <= t {
        return (Vec::new(), s);
    }
    let rows: Vec<Vec<Candidate>> = (3..h - 3)
        .into_par_iter()
        .map(|y| {
            let mut found = Vec::new();
            let r = &s[y * w..(y + 1) * w];
            for x in 3..w - 3 {
                let v = r[x];
                if v < t || v <= r[x - 1] || v < r[x + 1] {
                    continue;
                }
                let up = &s[(y - 1) * w..y * w];
                let down = &s[(y + 1) * w..(y + 2) * w];
                if v <= up[x - 1] || v <= up[x] || v <= up[x + 1] {
                    continue;
                }
                if v < down[x - 1] || v < down[x] || v < down[x + 1] {
                    continue;
                }
                let offset = |a: f32, c: f32| {
                    let den = 2.0 * v - a - c;
                    if den > 0.0 {
                        (0.5 * (c - a) / den).clamp(-0.5, 0.5)
                    } else {
                        0.0
                    }
                };
                found.push(Candidate {
                    x: x as f32 + offset(r[x - 1], r[x + 1]),
                    y: y as f32 + offset(up[x], down[x]),
                    strength: v.sqrt(),
                });
            }
            found
        })
        .collect();
    let mut all: Vec<Candidate> = rows.into_iter().flatten().collect();
    all.sort_by(|a, b| b.strength.total_cmp(&a.strength));
    let kept = suppress(&all, w, h, min_distance, max_count);
    (kept, s)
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
    for yy in y0..=y1 {
        for xx in x0..=x1 {
            let (dx, dy) = (xx as f32 - x, yy as f32 - y);
            if dx * dx + dy * dy > r * r {
                continue;
            }
            let v = s[yy * w + xx];
            if best.is_none_or(|b| v > b.2) {
                best = Some((xx, yy, v));
            }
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

/// Greedy non-maximum suppression: strongest first, a candidate is dropped when a kept one
/// lies within `radius` pixels; at most `max_count` kept.
fn suppress(
    sorted: &[Candidate],
    w: usize,
    h: usize,
    radius: f32,
    max_count: usize,
) -> Vec<Candidate> {
    // Cells of side radius/√2 hold at most one kept candidate; neighbours within `radius`
    // lie in the 5×5 block of cells around.
    let cell = (radius * std::f32::consts::FRAC_1_SQRT_2).max(0.5);
    let cols = (w as f32 / cell).ceil() as usize + 1;
    let rows = (h as f32 / cell).ceil() as usize + 1;
    let mut grid = vec![u32::MAX; cols * rows];
    let mut kept: Vec<Candidate> = Vec::new();
    let r2 = radius * radius;
    for c in sorted {
        if kept.len() >= max_count {
            break;
        }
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
            kept.push(*c);
        }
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
fn ring_samples(img: &FloatImage, x: f32, y: f32, radius: f32) -> [f32; RING] {
    let mut v = [0.0f32; RING];
    for (s, (c, si)) in v.iter_mut().zip(RING_DIRS) {
        *s = img.sample(x + radius * c, y + radius * si);
    }
    v
}

/// The ring samples of radius `radius` around `(x, y)`, their minimum and maximum and their
/// mean |I(θ) − I(θ+π)|, when the ring has at least `min_contrast` between its extremes.
fn contrasted_ring(
    img: &FloatImage,
    x: f32,
    y: f32,
    radius: f32,
    min_contrast: f32,
) -> Option<([f32; RING], f32, f32, f32)> {
    let v = ring_samples(img, x, y, radius);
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
    let Some((v, lo, hi, asym)) = contrasted_ring(img, x, y, radius, min_contrast) else {
        return false;
    };
    let contrast = hi - lo;
    if asym > max_asymmetry * contrast {
        return false;
    }
    let mid = 0.5 * (hi + lo);
    let band = 0.1 * contrast;
    let mut classes = Vec::with_capacity(RING);
    for &s in &v {
        if s > mid + band {
            classes.push(true);
        } else if s < mid - band {
            classes.push(false);
        }
    }
    let n = classes.len();
    if n < 4 {
        return false;
    }
    let changes = (0..n)
        .filter(|&k| classes[k] != classes[(k + 1) % n])
        .count();
    changes == 4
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
        working_image(g, 1)
    }

    /// A 4-square checker crossing at (20, 20) (between pixels 19 and 20 would be 19.5).
    fn x_corner() -> GrayImage {
        GrayImage::from_fn(41, 41, |x, y| {
            image::Luma([if (x < 20) == (y < 20) { 30 } else { 220 }])
        })
    }

    #[test]
    fn saddle_peaks_at_an_x_corner() {
        let (c, _) = candidates(&to_float(&x_corner()), 1.0, 0.1, 4.0, 10);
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
    fn uniform_image_has_no_candidates() {
        let u = to_float(&GrayImage::from_pixel(64, 64, image::Luma([128])));
        assert!(candidates(&u, 1.0, 0.1, 4.0, 10).0.is_empty());
    }

    #[test]
    fn downsampling_averages_blocks() {
        let g = GrayImage::from_fn(4, 2, |x, _| image::Luma([if x < 2 { 10 } else { 30 }]));
        let w = working_image(&g, 2);
        assert_eq!((w.width, w.height), (2, 1));
        assert_eq!(w.data, vec![10.0, 30.0]);
    }
}
