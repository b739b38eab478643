//! The detector's first stage, from a grey image to OpenCV 4.14's candidate tree
//! (`_detectInitialCandidates`, `_reorderCandidatesCorners`, `filterTooCloseCandidates` in
//! `objdetect/src/aruco/aruco_detector.cpp`).
//!
//! Per threshold window win = min + i·step (made odd), spread over threads as the
//! [`Plan`] of [`Execution::plan_for`] says (one window after another, shared with a helper
//! thread ([`super::pair`]), as claimed tasks ([`super::split`]), or each threshold in row
//! bands; the same output whichever):
//! [`adaptive_threshold_mean_inv`](super::adaptive_threshold_mean_inv), contours
//! ([`find_contours`](super::find_contours)), and per contour of n points:
//! - keep n in [⌊minMarkerPerimeterRate·max(W, H)⌋, ⌊maxMarkerPerimeterRate·max(W, H)⌋]
//!   (OpenCV casts to `unsigned`);
//! - approxPolyDP with ε = polygonalApproxAccuracyRate·n must give 4 vertices and be convex;
//! - the shortest squared side (f64, starting from max(W, H)²) must be ≥
//!   (minCornerDistanceRate·n)².
//!
//! The windows' candidates are concatenated in window order and each made clockwise (y down)
//! by swapping corners 1 and 3 when (p1 − p0) × (p2 − p0) < 0 (f64).
//!
//! Grouping, all in `f32` as OpenCV (`Point2f`, `float` perimeters):
//! - perimeter = Σ sqrt(side²); stable sort by perimeter, largest first;
//! - distance(a, b) = sqrt(min over the 4 cyclic shifts of the mean squared corner distance);
//! - for i < j, link when distance < perimeter_j·(float)minMarkerDistanceRate: a new group if
//!   neither has one, else the one without a group joins the other's; two grouped candidates
//!   are not merged; a candidate linked to nothing is a group of its own;
//! - a group's members in ascending index order (descending with detectInvertedMarker); the
//!   first is the representative; a group whose representative has a corner closer than
//!   minDistanceToBorder to the edge (x < d, y < d, x > W−1−d, y > H−1−d) is dropped whole;
//! - walking the other members, one whose distance to the current reference exceeds
//!   minGroupDistance·moduleSize(member) becomes an alternate and the new reference;
//!   moduleSize = perimeter/(4·(markerSize + 2·markerBorderBits));
//! - representatives in sorted order; from the last to the first, the parent is the nearest
//!   earlier representative containing all 4 corners (`pointPolygonTest ≥ 0`), and the
//!   parent's depth becomes max(its depth, child depth + 1).
//!
//! `useAruco3Detection` is not implemented here (the detector rejects it); this follows
//! OpenCV's path with it off, where `detectMarkers` zeroes `minSideLengthCanonicalImg`.

use super::pair::Pair;
use super::params::DetectorParameters;
use super::split;
use super::types::{Candidate, CandidateGroup, Pixel};
use crate::imgproc::contours::{trace_labels, ContourScratch};
use crate::imgproc::polygon::{approx_poly_dp_closed_into, is_contour_convex, ApproxScratch};
use crate::imgproc::threshold::{adaptive_threshold_into, ThresholdScratch, MAX_THRESHOLD_WINDOW};
use crate::schedule::{Execution, Plan};
use image::GrayImage;
use nalgebra::Point2;
use rayon::prelude::*;

/// Per-window buffers (running sums, contour labels that the threshold writes directly,
/// polygon stack).
#[derive(Debug, Default, Clone)]
pub(super) struct ScaleScratch {
    threshold: ThresholdScratch,
    contours: ContourScratch,
    approx: ApproxScratch,
    polygon: Vec<Pixel>,
    /// The current contour's points (only built for contours of a candidate's length).
    points: Vec<Pixel>,
}

/// Buffers reused across frames by [`find_candidates`], one set per threshold window, so a
/// video stream allocates little per frame; under [`Plan::Paired`], also the helper thread
/// that shares the windows ([`super::pair`]).
#[derive(Debug, Default)]
pub struct CandidateScratch {
    scales: Vec<ScaleScratch>,
    pair: Option<Pair>,
}

impl Clone for CandidateScratch {
    /// The buffers; a clone starts its own helper thread when it needs one.
    fn clone(&self) -> Self {
        Self {
            scales: self.scales.clone(),
            pair: None,
        }
    }
}

impl CandidateScratch {
    /// Empty scratch; buffers grow on first use.
    pub fn new() -> Self {
        Self::default()
    }
}

/// The threshold windows OpenCV runs (in order), or `None` when OpenCV would assert
/// (min < 3, max < min, step ≤ 0) or max exceeds [`MAX_THRESHOLD_WINDOW`] (overcam's limit,
/// which also bounds the number of windows).
pub fn threshold_windows(params: &DetectorParameters) -> Option<Vec<u32>> {
    let (min, max, step) = (
        params.adaptive_thresh_win_size_min,
        params.adaptive_thresh_win_size_max,
        params.adaptive_thresh_win_size_step,
    );
    if min < 3 || max < min || step <= 0 || max as i64 >= i64::from(MAX_THRESHOLD_WINDOW) {
        return None;
    }
    let n = (max - min) / step + 1;
    Some(
        (0..n)
            .map(|i| {
                let w = (min + i * step) as u32;
                if w.is_multiple_of(2) {
                    w + 1
                } else {
                    w
                }
            })
            .collect(),
    )
}

/// OpenCV 4.14's grouped candidate tree for `gray` (see the module docs), in OpenCV's order.
///
/// `marker_size` is the dictionary's cells per side (for the module size). Parameters OpenCV
/// asserts on (threshold windows, see [`threshold_windows`]; a negative
/// minMarkerDistanceRate or minDistanceToBorder) give no candidates: the detector validates
/// them first. An empty image gives no candidates. Runs as [`Execution::current`] plans it;
/// see [`find_candidates_with`].
pub fn find_candidates(
    gray: &GrayImage,
    marker_size: usize,
    params: &DetectorParameters,
    scratch: &mut CandidateScratch,
) -> Vec<CandidateGroup> {
    find_candidates_with(gray, marker_size, params, scratch, &Execution::current())
}

/// [`find_candidates`] spread over threads as `execution` plans it for this image
/// ([`Execution::plan_for`]); every plan gives the same groups, bit for bit.
pub fn find_candidates_with(
    gray: &GrayImage,
    marker_size: usize,
    params: &DetectorParameters,
    scratch: &mut CandidateScratch,
    execution: &Execution,
) -> Vec<CandidateGroup> {
    let (w, h) = gray.dimensions();
    if w == 0
        || h == 0
        || params.min_marker_distance_rate < 0.0
        || params.min_distance_to_border < 0
    {
        return Vec::new();
    }
    let Some(windows) = threshold_windows(params) else {
        return Vec::new();
    };
    let plan = execution.plan_for(w, h, windows.len());
    let found = initial_candidates(gray, &windows, params, scratch, plan);
    group_candidates(found, (w, h), marker_size, params)
}

/// Contour limits of `_findMarkerContours`, in points.
#[derive(Debug, Clone, Copy)]
pub(super) struct Limits {
    min_len: usize,
    max_len: usize,
    accuracy: f64,
    min_corner_rate: f64,
    max_dim: f64,
}

impl Limits {
    /// The limits for an image whose larger side is `max_dim` pixels.
    fn new(params: &DetectorParameters, max_dim: u32) -> Self {
        Self {
            min_len: unsigned_cast(params.min_marker_perimeter_rate * f64::from(max_dim)),
            max_len: unsigned_cast(params.max_marker_perimeter_rate * f64::from(max_dim)),
            accuracy: params.polygonal_approx_accuracy_rate,
            min_corner_rate: params.min_corner_distance_rate,
            max_dim: f64::from(max_dim),
        }
    }
}

/// Threshold + contours + polygon filters per window, run as `plan` says; concatenated in
/// window order, corners made clockwise.
fn initial_candidates(
    gray: &GrayImage,
    windows: &[u32],
    params: &DetectorParameters,
    scratch: &mut CandidateScratch,
    plan: Plan,
) -> Vec<Candidate> {
    let limits = Limits::new(params, gray.width().max(gray.height()));
    if scratch.scales.len() < windows.len() {
        scratch
            .scales
            .resize_with(windows.len(), ScaleScratch::default);
    }
    let c = params.adaptive_thresh_constant;
    let scales = &mut scratch.scales[..windows.len()];
    let per_scale: Vec<Vec<Candidate>> = match plan {
        Plan::Serial => each_window(gray, windows, c, &limits, scales),
        Plan::Paired => {
            if scratch
                .pair
                .as_ref()
                .is_none_or(|p| p.windows() < windows.len())
            {
                scratch.pair = Pair::new(windows.len());
            }
            // Without a helper (none could be started, or it failed once), the windows run
            // here.
            match scratch
                .pair
                .as_mut()
                .and_then(|p| p.run(gray, windows, c, &limits))
            {
                Some(found) => found,
                None => each_window(gray, windows, c, &limits, scales),
            }
        }
        Plan::PerWindow { workers } => {
            split::claimed_windows(gray, windows, c, &limits, scales, workers)
        }
        Plan::Banded { bands } => {
            // Two phases, each parallel without nesting big tasks inside small ones: the
            // thresholds one after another, each split into row bands; then the contours of
            // all windows in parallel. (Running whole windows in parallel with banded
            // thresholds inside was slower on 2 threads than on 1: a thread waiting for its
            // bands steals a whole window.)
            for (s, &win) in scales.iter_mut().zip(windows) {
                threshold_scale(gray, win, c, bands, s);
            }
            scales
                .par_iter_mut()
                .map(|s| scale_candidates(&limits, s))
                .collect()
        }
    };
    let mut all: Vec<Candidate> = per_scale.into_iter().flatten().collect();
    for c in &mut all {
        make_clockwise(&mut c.corners);
    }
    all
}

/// C++'s `(unsigned int)` of a double: truncation; negative or NaN gives 0 here.
fn unsigned_cast(v: f64) -> usize {
    if v.is_nan() || v <= 0.0 {
        0
    } else {
        v.min(f64::from(u32::MAX)) as u32 as usize
    }
}

/// The threshold of one window in `bands` row bands, written straight into the contour labels
/// (0/1 with one pixel of padding).
pub(super) fn threshold_scale(
    gray: &GrayImage,
    win: u32,
    c: f64,
    bands: usize,
    s: &mut ScaleScratch,
) {
    let (w, h) = (gray.width() as usize, gray.height() as usize);
    let rows = s.contours.label_rows(w, h);
    adaptive_threshold_into(gray, win, c, rows, w + 2, 1, 1, bands, &mut s.threshold);
}

/// Every window, one after another on this thread, threshold (one band) then contours (the
/// labels are still in cache when they are traced).
fn each_window(
    gray: &GrayImage,
    windows: &[u32],
    c: f64,
    limits: &Limits,
    scales: &mut [ScaleScratch],
) -> Vec<Vec<Candidate>> {
    scales
        .iter_mut()
        .zip(windows)
        .map(|(s, &win)| scale_candidates_for(gray, win, c, limits, s))
        .collect()
}

/// One window from the grey image to its candidates, on this thread.
pub(super) fn scale_candidates_for(
    gray: &GrayImage,
    win: u32,
    c: f64,
    limits: &Limits,
    s: &mut ScaleScratch,
) -> Vec<Candidate> {
    threshold_scale(gray, win, c, 1, s);
    scale_candidates(limits, s)
}

/// One thresholded window: contours and the shape filters of `_findMarkerContours`.
pub(super) fn scale_candidates(limits: &Limits, s: &mut ScaleScratch) -> Vec<Candidate> {
    let mut out = Vec::new();
    let (approx, polygon, points) = (&mut s.approx, &mut s.polygon, &mut s.points);
    trace_labels(&mut s.contours, |border| {
        let n = border.len();
        if n < limits.min_len || n > limits.max_len {
            return;
        }
        border.points_into(points);
        let contour = &points[..];
        approx_poly_dp_closed_into(contour, n as f64 * limits.accuracy, approx, polygon);
        if polygon.len() != 4 || !is_contour_convex(polygon) {
            return;
        }
        let mut min_dist_sq = limits.max_dim * limits.max_dim;
        for j in 0..4 {
            let (a, b) = (polygon[j], polygon[(j + 1) % 4]);
            let dx = f64::from(a.x) - f64::from(b.x);
            let dy = f64::from(a.y) - f64::from(b.y);
            min_dist_sq = min_dist_sq.min(dx * dx + dy * dy);
        }
        let min_corner = n as f64 * limits.min_corner_rate;
        if min_dist_sq < min_corner * min_corner {
            return;
        }
        let corner = |p: Pixel| Point2::new(p.x as f32, p.y as f32);
        out.push(Candidate {
            corners: [
                corner(polygon[0]),
                corner(polygon[1]),
                corner(polygon[2]),
                corner(polygon[3]),
            ],
            contour: contour.to_vec(),
        });
    });
    // trace_labels visits in discovery order; OpenCV lists contours in reverse.
    out.reverse();
    out
}

/// `_reorderCandidatesCorners`: swap corners 1 and 3 when the turn 0→1→2 is anticlockwise.
fn make_clockwise(c: &mut [Point2<f32>; 4]) {
    let dx1 = f64::from(c[1].x) - f64::from(c[0].x);
    let dy1 = f64::from(c[1].y) - f64::from(c[0].y);
    let dx2 = f64::from(c[2].x) - f64::from(c[0].x);
    let dy2 = f64::from(c[2].y) - f64::from(c[0].y);
    if dx1 * dy2 - dy1 * dx2 < 0.0 {
        c.swap(1, 3);
    }
}

/// Squared norm in f32, as `normL2Sqr<float>`.
#[inline]
fn norm_sq(a: Point2<f32>, b: Point2<f32>) -> f32 {
    let (dx, dy) = (a.x - b.x, a.y - b.y);
    dx * dx + dy * dy
}

/// Sum of the 4 side lengths (f32, in order), OpenCV's candidate perimeter.
fn perimeter(c: &[Point2<f32>; 4]) -> f32 {
    let mut p = 0.0f32;
    for i in 0..4 {
        p += norm_sq(c[i], c[(i + 1) % 4]).sqrt();
    }
    p
}

/// True when centroids this far apart prove `average_distance ≥ link` (pixels); false (not
/// known) near the limit and for a NaN limit.
fn too_far_to_link(a: (f64, f64), b: (f64, f64), link: f32) -> bool {
    let (dx, dy) = (a.0 - b.0, a.1 - b.1);
    let bound = f64::from(link) * 1.001 + 0.01;
    dx * dx + dy * dy > bound * bound
}

/// Mean of the 4 corners (pixels).
fn centroid(c: &[Point2<f32>; 4]) -> (f64, f64) {
    let sx: f64 = c.iter().map(|p| f64::from(p.x)).sum();
    let sy: f64 = c.iter().map(|p| f64::from(p.y)).sum();
    (sx / 4.0, sy / 4.0)
}

/// `getAverageDistance`: sqrt of the smallest mean squared corner distance over the 4 cyclic
/// alignments (f32).
fn average_distance(a: &[Point2<f32>; 4], b: &[Point2<f32>; 4]) -> f32 {
    let mut min_sq = f32::MAX;
    for fc in 0..4 {
        let mut d = 0.0f32;
        for c in 0..4 {
            d += norm_sq(a[(c + fc) % 4], b[c]);
        }
        d /= 4.0;
        min_sq = min_sq.min(d);
    }
    min_sq.sqrt()
}

/// `getAverageModuleSize` (f32): perimeter / (4·(markerSize + 2·borderBits)).
fn module_size(c: &[Point2<f32>; 4], marker_size: usize, border_bits: i32) -> f32 {
    let modules = marker_size as i64 + 2 * i64::from(border_bits);
    perimeter(c) / (4.0f32 * modules as f32)
}

/// `pointPolygonTest(polygon, p, false)` for float polygons: 1 inside, 0 on an edge, −1 out.
fn point_polygon_test(poly: &[Point2<f32>; 4], pt: Point2<f32>) -> i32 {
    let mut counter = 0;
    let mut v = poly[3];
    for &next in poly {
        let v0 = v;
        v = next;
        if (v0.y <= pt.y && v.y <= pt.y)
            || (v0.y > pt.y && v.y > pt.y)
            || (v0.x < pt.x && v.x < pt.x)
        {
            if pt.y == v.y
                && (pt.x == v.x
                    || (pt.y == v0.y
                        && ((v0.x <= pt.x && pt.x <= v.x) || (v.x <= pt.x && pt.x <= v0.x))))
            {
                return 0;
            }
            continue;
        }
        let mut dist = f64::from(pt.y - v0.y) * f64::from(v.x - v0.x)
            - f64::from(pt.x - v0.x) * f64::from(v.y - v0.y);
        if dist == 0.0 {
            return 0;
        }
        if v.y < v0.y {
            dist = -dist;
        }
        if dist > 0.0 {
            counter += 1;
        }
    }
    if counter % 2 == 0 {
        -1
    } else {
        1
    }
}

/// `filterTooCloseCandidates`: sort, group, pick representatives and alternates, hierarchy.
fn group_candidates(
    found: Vec<Candidate>,
    (width, height): (u32, u32),
    marker_size: usize,
    params: &DetectorParameters,
) -> Vec<CandidateGroup> {
    let mut tree: Vec<(f32, Candidate)> = found
        .into_iter()
        .map(|c| (perimeter(&c.corners), c))
        .collect();
    // Stable, descending perimeter (OpenCV's operator< is `perimeter > other.perimeter`).
    tree.sort_by(|a, b| b.0.partial_cmp(&a.0).unwrap_or(std::cmp::Ordering::Equal));
    let n = tree.len();
    let rate = params.min_marker_distance_rate as f32;
    let mut group_id: Vec<Option<usize>> = vec![None; n];
    let mut groups: Vec<Vec<usize>> = Vec::new();
    let mut unlinked = vec![true; n];
    // The mean squared corner distance of any alignment is at least the squared distance of
    // the centroids (the mean of |x|² is |mean x|² plus a variance), so pairs whose centroids
    // are clearly farther apart than the link distance cannot link: skipped without the 16
    // corner distances (the margin covers f32 rounding of the exact test many times over).
    let centroids: Vec<(f64, f64)> = tree.iter().map(|(_, c)| centroid(&c.corners)).collect();
    for i in 0..n {
        for j in i + 1..n {
            if too_far_to_link(centroids[i], centroids[j], tree[j].0 * rate) {
                continue;
            }
            let d = average_distance(&tree[i].1.corners, &tree[j].1.corners);
            if d < tree[j].0 * rate {
                unlinked[i] = false;
                unlinked[j] = false;
                match (group_id[i], group_id[j]) {
                    (None, None) => {
                        group_id[i] = Some(groups.len());
                        group_id[j] = Some(groups.len());
                        groups.push(vec![i, j]);
                    }
                    (Some(g), None) => {
                        group_id[j] = Some(g);
                        groups[g].push(j);
                    }
                    (None, Some(g)) => {
                        group_id[i] = Some(g);
                        groups[g].push(i);
                    }
                    (Some(_), Some(_)) => {}
                }
            }
        }
        if unlinked[i] {
            unlinked[i] = false;
            group_id[i] = Some(groups.len());
            groups.push(vec![i]);
        }
    }

    let border = params.min_distance_to_border;
    let (min_b, max_x, max_y) = (
        border as f32,
        (width as i64 - 1 - i64::from(border)) as f32,
        (height as i64 - 1 - i64::from(border)) as f32,
    );
    let mut selected = vec![false; n];
    let mut alternates: Vec<Vec<usize>> = vec![Vec::new(); n];
    for g in &mut groups {
        if params.detect_inverted_marker {
            g.sort_by(|a, b| b.cmp(a));
        } else {
            g.sort();
        }
        let rep = g[0];
        let too_near = tree[rep]
            .1
            .corners
            .iter()
            .any(|p| p.x < min_b || p.y < min_b || p.x > max_x || p.y > max_y);
        if too_near {
            continue;
        }
        selected[rep] = true;
        let mut reference = rep;
        for &id in &g[1..] {
            let d = average_distance(&tree[id].1.corners, &tree[reference].1.corners);
            let m = module_size(&tree[id].1.corners, marker_size, params.marker_border_bits);
            if d > params.min_group_distance * m {
                reference = id;
                alternates[rep].push(id);
            }
        }
    }

    // Alternates are copies taken before the representatives move out.
    let alt_copies: Vec<Vec<Candidate>> = (0..n)
        .map(|i| alternates[i].iter().map(|&a| tree[a].1.clone()).collect())
        .collect();
    let mut out: Vec<CandidateGroup> = Vec::new();
    for ((i, (_, cand)), alts) in tree.into_iter().enumerate().zip(alt_copies) {
        if selected[i] {
            out.push(CandidateGroup {
                candidate: cand,
                alternates: alts,
                parent: None,
                depth: 0,
            });
        }
    }
    for i in (0..out.len()).rev() {
        for j in (0..i).rev() {
            let inner = out[i].candidate.corners;
            let outer = out[j].candidate.corners;
            if inner.iter().all(|&p| point_polygon_test(&outer, p) >= 0) {
                out[i].parent = Some(j);
                out[j].depth = out[j].depth.max(out[i].depth + 1);
                break;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square_image(w: u32, h: u32, squares: &[(u32, u32, u32)]) -> GrayImage {
        let mut img = GrayImage::from_pixel(w, h, image::Luma([220]));
        for &(x0, y0, side) in squares {
            for y in y0..y0 + side {
                for x in x0..x0 + side {
                    img.put_pixel(x, y, image::Luma([20]));
                }
            }
        }
        img
    }

    proptest::proptest! {
        #![proptest_config(crate::test_seed::config(256))]

        #[test]
        fn the_centroid_bound_never_skips_a_pair_that_links(
            a in proptest::collection::vec(-50.0f32..50.0, 8),
            b in proptest::collection::vec(-50.0f32..50.0, 8),
            shift in 0.0f32..120.0,
            scale in 0.9f32..1.1,
        ) {
            let quad = |v: &[f32], dx: f32| {
                [0, 1, 2, 3].map(|i| Point2::new(1000.0 + v[2 * i] + dx, 700.0 + v[2 * i + 1]))
            };
            let (qa, qb) = (quad(&a, 0.0), quad(&b, shift));
            let (ca, cb) = (centroid(&qa), centroid(&qb));
            // Link limits around the centroid distance, where the bound is tightest.
            let cd = (((ca.0 - cb.0).powi(2) + (ca.1 - cb.1).powi(2)).sqrt()) as f32;
            for link in [cd * scale, cd * 0.999, cd, cd * 1.001, cd + 0.01] {
                if too_far_to_link(ca, cb, link) {
                    proptest::prop_assert!(average_distance(&qa, &qb) >= link);
                }
            }
        }
    }

    #[test]
    fn black_square_gives_one_clockwise_group() {
        let img = square_image(200, 150, &[(50, 40, 60)]);
        let groups = find_candidates(
            &img,
            4,
            &DetectorParameters::default(),
            &mut CandidateScratch::new(),
        );
        assert_eq!(groups.len(), 1, "{groups:?}");
        let c = &groups[0].candidate.corners;
        let cross = (c[1].x - c[0].x) * (c[2].y - c[0].y) - (c[1].y - c[0].y) * (c[2].x - c[0].x);
        assert!(cross > 0.0);
        for p in c {
            assert!(
                (p.x - 50.0).abs() <= 1.0 || (p.x - 109.0).abs() <= 1.0,
                "{p:?}"
            );
        }
    }

    #[test]
    fn nested_squares_form_a_hierarchy() {
        // A black frame with a white inside holding a black square.
        let mut img = square_image(300, 300, &[(50, 50, 200)]);
        for y in 80..220 {
            for x in 80..220 {
                img.put_pixel(x, y, image::Luma([220]));
            }
        }
        for y in 120..180 {
            for x in 120..180 {
                img.put_pixel(x, y, image::Luma([20]));
            }
        }
        let groups = find_candidates(
            &img,
            4,
            &DetectorParameters::default(),
            &mut CandidateScratch::new(),
        );
        assert!(groups.len() >= 2, "{groups:?}");
        let last = groups.len() - 1;
        assert!(groups[last].parent.is_some());
        assert!(groups[0].depth >= 1);
    }

    #[test]
    fn degenerate_images_give_no_candidates() {
        let p = DetectorParameters::default();
        let mut s = CandidateScratch::new();
        assert!(find_candidates(&GrayImage::new(0, 0), 4, &p, &mut s).is_empty());
        assert!(find_candidates(&GrayImage::new(1, 1), 4, &p, &mut s).is_empty());
        assert!(find_candidates(&GrayImage::new(64, 48), 4, &p, &mut s).is_empty());
        let white = GrayImage::from_pixel(64, 48, image::Luma([255]));
        assert!(find_candidates(&white, 4, &p, &mut s).is_empty());
        let mut seed = 1u64;
        let noise = GrayImage::from_fn(320, 240, |_, _| {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            image::Luma([(seed >> 56) as u8])
        });
        let _ = find_candidates(&noise, 4, &p, &mut s);
    }

    #[test]
    fn invalid_windows_give_no_candidates() {
        let img = square_image(200, 150, &[(50, 40, 60)]);
        let mut s = CandidateScratch::new();
        for (min, max, step) in [(2, 23, 10), (13, 3, 10), (3, 23, 0), (3, i32::MAX, 1)] {
            let p = DetectorParameters {
                adaptive_thresh_win_size_min: min,
                adaptive_thresh_win_size_max: max,
                adaptive_thresh_win_size_step: step,
                ..DetectorParameters::default()
            };
            assert!(threshold_windows(&p).is_none());
            assert!(find_candidates(&img, 4, &p, &mut s).is_empty());
        }
        assert_eq!(
            threshold_windows(&DetectorParameters::default()),
            Some(vec![3, 13, 23])
        );
    }

    /// Squares on a noisy background: plenty of contours in every window.
    fn busy_image(w: u32, h: u32, seed: u64) -> GrayImage {
        let mut state = seed;
        let mut img = square_image(w, h, &[(w / 4, h / 4, w.min(h) / 3)]);
        for p in img.pixels_mut() {
            state = state
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let noise = (state >> 58) as u8; // 0..63
            p.0[0] = p.0[0].saturating_sub(noise);
        }
        img
    }

    #[test]
    fn the_helper_thread_gives_the_windows_of_one_thread() {
        let params = DetectorParameters::default();
        let windows = threshold_windows(&params).unwrap();
        let mut pair = Pair::new(windows.len()).expect("a helper thread");
        // Back to back, then gaps between SPIN and 2·SPIN (a parked helper is woken), then
        // gaps longer than 2·SPIN (the caller runs the frame alone).
        let gaps_us = [0u64, 0, 0, 0, 300, 300, 300, 1000, 1000, 0, 0, 1000, 0];
        for (k, &gap) in gaps_us.iter().cycle().take(40).enumerate() {
            std::thread::sleep(std::time::Duration::from_micros(gap));
            let (w, h) = (120 + 7 * (k as u32 % 5), 90 + 11 * (k as u32 % 3));
            let gray = busy_image(w, h, k as u64);
            let limits = Limits::new(&params, w.max(h));
            let c = params.adaptive_thresh_constant;
            let both = pair.run(&gray, &windows, c, &limits).expect("helper ran");
            let alone: Vec<Vec<Candidate>> = windows
                .iter()
                .map(|&win| {
                    scale_candidates_for(&gray, win, c, &limits, &mut ScaleScratch::default())
                })
                .collect();
            assert!(alone.iter().map(Vec::len).sum::<usize>() > 0, "frame {k}");
            assert_eq!(both, alone, "frame {k} ({w}x{h}, gap {gap} µs)");
        }
        drop(pair); // joins the helper thread
    }

    #[test]
    fn claimed_tasks_give_the_windows_of_one_thread() {
        let params = DetectorParameters::default();
        let c = params.adaptive_thresh_constant;
        for threads in [2, 3, 5] {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            // 2 to 6 windows, on mid-sized images of several shapes.
            for (k, max_win) in [13, 23, 33, 53].into_iter().enumerate() {
                let p = DetectorParameters {
                    adaptive_thresh_win_size_max: max_win,
                    ..params.clone()
                };
                let windows = threshold_windows(&p).unwrap();
                let (w, h) = (640 - 37 * k as u32, 480 + 23 * k as u32);
                let gray = busy_image(w, h, k as u64 + 7);
                let limits = Limits::new(&p, w.max(h));
                let mut scales = vec![ScaleScratch::default(); windows.len()];
                let claimed = pool.install(|| {
                    split::claimed_windows(&gray, &windows, c, &limits, &mut scales, threads)
                });
                let alone: Vec<Vec<Candidate>> = windows
                    .iter()
                    .map(|&win| {
                        scale_candidates_for(&gray, win, c, &limits, &mut ScaleScratch::default())
                    })
                    .collect();
                assert!(alone.iter().map(Vec::len).sum::<usize>() > 0);
                assert_eq!(
                    claimed,
                    alone,
                    "{threads} threads, {} windows",
                    windows.len()
                );
            }
        }
    }

    #[test]
    fn point_polygon_test_inside_edge_outside() {
        let sq = [
            Point2::new(0.0f32, 0.0),
            Point2::new(10.0, 0.0),
            Point2::new(10.0, 10.0),
            Point2::new(0.0, 10.0),
        ];
        assert_eq!(point_polygon_test(&sq, Point2::new(5.0, 5.0)), 1);
        assert_eq!(point_polygon_test(&sq, Point2::new(10.0, 5.0)), 0);
        assert_eq!(point_polygon_test(&sq, Point2::new(0.0, 0.0)), 0);
        assert_eq!(point_polygon_test(&sq, Point2::new(11.0, 5.0)), -1);
    }
}
