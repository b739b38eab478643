//! Border following on a binary image, giving exactly OpenCV's
//! `findContours(img, RETR_LIST, CHAIN_APPROX_NONE)`: the same contours, in the same order, each
//! starting at the same pixel and running in the same direction.
//!
//! This is Suzuki and Abe's border following (1985) as OpenCV implements it:
//! - the image is padded with one zero pixel on every side, so blobs touching the edge close;
//! - a raster scan starts an **outer** border at a not-yet-visited foreground pixel whose left
//!   neighbour is background, and a **hole** border at a foreground pixel (not marked as the
//!   right edge of a border already followed) whose right neighbour is background;
//! - the first step searches clockwise from the background neighbour (west for outer borders,
//!   east for holes); every later step searches counter-clockwise starting just after the
//!   previous pixel (OpenCV's chain code 0 = east, 1 = north-east, …, counting
//!   counter-clockwise on screen);
//! - a border pixel whose east neighbour was examined and found to be background is marked as a
//!   right edge (it starts no hole border later); other visited pixels are marked visited;
//! - every step is written (CHAIN_APPROX_NONE), so a pixel crossed twice appears twice;
//! - RETR_LIST returns the contours in the **reverse** order of discovery.
//!
//! The contour length OpenCV's detector filters on is the number of points written here.

use super::types::Pixel;
use image::GrayImage;

/// Background.
const BG: u8 = 0;
/// Foreground, not yet on a followed border.
const FG: u8 = 1;
/// On a followed border.
const VISITED: u8 = 2;
/// On a followed border, and its east neighbour is background ("right edge"; OpenCV's
/// negative mark).
const RIGHT_EDGE: u8 = 0xFE;
/// Low 7 bits of every byte of a word.
const LOW7: u64 = 0x7F7F_7F7F_7F7F_7F7F;
/// High bit of every byte of a word.
const HIGH: u64 = 0x8080_8080_8080_8080;

/// Chain-code steps (OpenCV's order: east, then counter-clockwise on screen).
const STEPS: [(i32, i32); 8] = [
    (1, 0),
    (1, -1),
    (0, -1),
    (-1, -1),
    (-1, 0),
    (-1, 1),
    (0, 1),
    (1, 1),
];

/// Reusable buffers for contour extraction (the padded label image and one contour's points).
#[derive(Debug, Default, Clone)]
pub struct ContourScratch {
    labels: Vec<u8>,
    /// Image size the labels are laid out for (their zero padding stays valid between calls:
    /// border following never marks a background pixel).
    dims: (usize, usize),
    points: Vec<Pixel>,
}

impl ContourScratch {
    /// Empty scratch; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }

    /// Lays the padded labels out for a `w`×`h` image and returns its rows 1..=h (each
    /// `w + 2` bytes, pixel x at byte x + 1), for the caller to fill with 0/1. The padding is
    /// zero.
    pub(crate) fn label_rows(&mut self, w: usize, h: usize) -> &mut [u8] {
        let stride = w + 2;
        if self.dims != (w, h) || self.labels.len() != stride * (h + 2) {
            self.labels.clear();
            self.labels.resize(stride * (h + 2), BG);
            self.dims = (w, h);
        }
        &mut self.labels[stride..stride * (h + 1)]
    }
}

/// Every contour of a binary image (non-zero = foreground), exactly as OpenCV's
/// `findContours(RETR_LIST, CHAIN_APPROX_NONE)` returns them (points in pixels).
pub fn find_contours(binary: &GrayImage) -> Vec<Vec<Pixel>> {
    let mut scratch = ContourScratch::new();
    let mut all = Vec::new();
    for_each_contour(binary, &mut scratch, |c| all.push(c.to_vec()));
    all.reverse();
    all
}

/// Calls `f` on every contour in **discovery** order (the reverse of OpenCV's output order).
/// The slice is only valid during the call.
pub fn for_each_contour<F: FnMut(&[Pixel])>(
    binary: &GrayImage,
    scratch: &mut ContourScratch,
    f: F,
) {
    let (w, h) = (binary.width() as usize, binary.height() as usize);
    if w == 0 || h == 0 {
        return;
    }
    let stride = w + 2;
    let rows = scratch.label_rows(w, h);
    for (dst, row) in rows
        .chunks_exact_mut(stride)
        .zip(binary.as_raw().chunks_exact(w))
    {
        for (d, &v) in dst[1..=w].iter_mut().zip(row) {
            *d = u8::from(v != 0);
        }
    }
    trace_labels(scratch, f);
}

/// Follows every border of labels filled through [`ContourScratch::label_rows`], calling `f`
/// in discovery order.
pub(crate) fn trace_labels<F: FnMut(&[Pixel])>(scratch: &mut ContourScratch, mut f: F) {
    let (w, h) = scratch.dims;
    if w == 0 || h == 0 {
        return;
    }
    let stride = w + 2;
    let labels = &mut scratch.labels;
    let offsets: [isize; 8] = STEPS.map(|(dx, dy)| dx as isize + dy as isize * stride as isize);
    let points = &mut scratch.points;
    for y in 1..=h {
        let row = y * stride;
        let mut x = 1;
        // Invariant: when position x is examined, OpenCV's `prev` equals labels[row + x − 1]
        // (a border followed from x − 1 has already re-marked it), so only positions where a
        // label differs from its left neighbour can start a border. Eight positions at a time,
        // the bytes of (word ^ word shifted by one) that are non-zero mark those positions.
        while x < stride {
            let (first, mask) = if x + 8 <= stride {
                let d = word(labels, row + x) ^ word(labels, row + x - 1);
                (x, ((((d & LOW7) + LOW7) | d) & HIGH))
            } else {
                let d = u64::from(labels[row + x] != labels[row + x - 1]) << 7;
                (x, d)
            };
            let span = if x + 8 <= stride { 8 } else { 1 };
            let mut m = mask;
            let mut resume = first + span;
            while m != 0 {
                let xx = first + (m.trailing_zeros() / 8) as usize;
                m &= m - 1;
                let (prev, p) = (labels[row + xx - 1], labels[row + xx]);
                let start = if prev == BG && p == FG {
                    Some((xx, false))
                } else if p == BG && (prev == FG || prev == VISITED) {
                    Some((xx - 1, true))
                } else {
                    None
                };
                if let Some((sx, hole)) = start {
                    points.clear();
                    let origin = Pixel {
                        x: sx as i32 - 1,
                        y: y as i32 - 1,
                    };
                    follow(labels, &offsets, row + sx, origin, hole, points);
                    f(points);
                    // Labels to the right may have changed: rescan from the next position.
                    resume = xx + 1;
                    break;
                }
            }
            x = resume;
        }
    }
}

/// Eight labels as a little-endian word (byte 0 = the label at `i`).
#[inline]
fn word(labels: &[u8], i: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&labels[i..i + 8]);
    u64::from_le_bytes(b)
}

/// Follows one border from `i0` (index into the padded labels), writing its pixels.
fn follow(
    labels: &mut [u8],
    offsets: &[isize; 8],
    i0: usize,
    origin: Pixel,
    hole: bool,
    points: &mut Vec<Pixel>,
) {
    let at = |i: usize, s: usize| (i as isize + offsets[s]) as usize;
    // First neighbour: clockwise from the background neighbour.
    let first_dir = if hole { 0 } else { 4 };
    let mut s = first_dir;
    let mut found = None;
    loop {
        s = (s + 7) & 7;
        let i1 = at(i0, s);
        if labels[i1] != BG {
            found = Some(i1);
            break;
        }
        if s == first_dir {
            break;
        }
    }
    let Some(i1) = found else {
        labels[i0] = RIGHT_EDGE;
        points.push(origin);
        return;
    };
    let mut i3 = i0;
    let mut pt = origin;
    loop {
        let s_end = s;
        let mut i4;
        loop {
            s += 1;
            i4 = at(i3, s & 7);
            if labels[i4] != BG {
                break;
            }
        }
        s &= 7;
        if s >= 1 && s <= s_end {
            labels[i3] = RIGHT_EDGE;
        } else if labels[i3] == FG {
            labels[i3] = VISITED;
        }
        points.push(pt);
        if i4 == i0 && i3 == i1 {
            break;
        }
        i3 = i4;
        pt.x += STEPS[s].0;
        pt.y += STEPS[s].1;
        s = (s + 4) & 7;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// The scan one position at a time, as OpenCV writes it (reference for the word scan).
    fn scalar_contours(binary: &GrayImage) -> Vec<Vec<Pixel>> {
        let (w, h) = (binary.width() as usize, binary.height() as usize);
        let stride = w + 2;
        let mut labels = vec![BG; stride * (h + 2)];
        for y in 0..h {
            for x in 0..w {
                labels[(y + 1) * stride + x + 1] =
                    u8::from(binary.get_pixel(x as u32, y as u32)[0] != 0);
            }
        }
        let offsets: [isize; 8] = STEPS.map(|(dx, dy)| dx as isize + dy as isize * stride as isize);
        let mut all = Vec::new();
        for y in 1..=h {
            let row = y * stride;
            let mut prev = labels[row];
            for x in 1..stride {
                let p = labels[row + x];
                if p != prev {
                    let start = if prev == BG && p == FG {
                        Some((x, false))
                    } else if p == BG && (prev == FG || prev == VISITED) {
                        Some((x - 1, true))
                    } else {
                        None
                    };
                    if let Some((sx, hole)) = start {
                        let mut pts = Vec::new();
                        let origin = Pixel {
                            x: sx as i32 - 1,
                            y: y as i32 - 1,
                        };
                        follow(&mut labels, &offsets, row + sx, origin, hole, &mut pts);
                        all.push(pts);
                        prev = labels[row + x];
                        continue;
                    }
                }
                prev = p;
            }
        }
        all.reverse();
        all
    }

    proptest! {
        #[test]
        fn word_scan_equals_the_scalar_scan(
            w in 1u32..40, h in 1u32..12, density in 1u64..15, seed in any::<u64>()
        ) {
            let mut s = seed;
            let im = GrayImage::from_fn(w, h, |_, _| {
                s = s.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
                image::Luma([if (s >> 60) < density { 255 } else { 0 }])
            });
            prop_assert_eq!(find_contours(&im), scalar_contours(&im));
        }
    }

    fn img(rows: &[&str]) -> GrayImage {
        let h = rows.len() as u32;
        let w = rows.first().map_or(0, |r| r.len()) as u32;
        GrayImage::from_fn(w, h, |x, y| {
            image::Luma([if rows[y as usize].as_bytes()[x as usize] == b'#' {
                255
            } else {
                0
            }])
        })
    }

    fn pts(v: &[(i32, i32)]) -> Vec<Pixel> {
        v.iter().map(|&(x, y)| Pixel { x, y }).collect()
    }

    #[test]
    fn ring_gives_hole_then_outer_like_opencv() {
        // Expected values from cv2.findContours on the same 5×5 image.
        let c = find_contours(&img(&[".....", ".###.", ".#.#.", ".###.", "....."]));
        assert_eq!(
            c,
            vec![
                pts(&[(1, 2), (2, 1), (3, 2), (2, 3)]),
                pts(&[
                    (1, 1),
                    (1, 2),
                    (1, 3),
                    (2, 3),
                    (3, 3),
                    (3, 2),
                    (3, 1),
                    (2, 1)
                ]),
            ]
        );
    }

    #[test]
    fn blob_filling_the_image_closes_through_the_padding() {
        // cv2: [[0,0],[0,1],[0,2],[1,2],[2,2],[2,1],[2,0],[1,0]].
        let c = find_contours(&img(&["###", "###", "###"]));
        assert_eq!(
            c,
            vec![pts(&[
                (0, 0),
                (0, 1),
                (0, 2),
                (1, 2),
                (2, 2),
                (2, 1),
                (2, 0),
                (1, 0)
            ])]
        );
    }

    #[test]
    fn single_pixels_and_empty_images() {
        assert!(find_contours(&GrayImage::new(0, 0)).is_empty());
        assert!(find_contours(&GrayImage::new(4, 3)).is_empty());
        assert_eq!(find_contours(&img(&["#"])), vec![pts(&[(0, 0)])]);
        let c = find_contours(&img(&["#.#"]));
        assert_eq!(c, vec![pts(&[(2, 0)]), pts(&[(0, 0)])]);
    }

    #[test]
    fn thin_line_repeats_pixels() {
        let c = find_contours(&img(&["###"]));
        assert_eq!(c, vec![pts(&[(0, 0), (1, 0), (2, 0), (1, 0)])]);
    }

    #[test]
    fn every_contour_pixel_is_foreground_on_noise() {
        let mut s = 7u64;
        let im = GrayImage::from_fn(37, 23, |_, _| {
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            image::Luma([if (s >> 60) < 7 { 255 } else { 0 }])
        });
        for c in find_contours(&im) {
            assert!(!c.is_empty());
            for p in c {
                assert_eq!(im.get_pixel(p.x as u32, p.y as u32)[0], 255);
            }
        }
    }
}
