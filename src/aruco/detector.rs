//! The ArUco detector: OpenCV 4.14's `ArucoDetector::detectMarkers` for one dictionary.
//!
//! After the candidate stage (groups in OpenCV's tree order with parents and depths), the
//! groups are decoded **by depth level, innermost first**, the candidates of one level in
//! parallel. A group whose representative fails tries its alternates in order; the first that
//! decodes replaces the representative. After each level, every decoded group marks its
//! ancestors as accounted for, and the loop stops as soon as the count of processed or
//! accounted-for groups reaches the number of groups (OpenCV counts a marked ancestor again
//! when its own level is processed, which can end the loop early; this is reproduced).
//! Accepted markers come out in tree order with corners turned by the identified rotation
//! (`correctCornerPosition`); every other group's representative corners go to `rejected`.
//! overcam's own check ([`super::verify`], off in [`DetectorParameters::opencv_parity`]) moves
//! a marker it does not trust to `rejected`. Then the corners are refined by
//! `corner_refinement_method`.
//!
//! Every per-candidate result is written by index, so the output does not depend on the number
//! of rayon threads. How the stages spread over threads is an [`Execution`], chosen once per
//! image ([`Detector::detect_with`]; [`Detector::detect`] takes the calling thread's pool).

use super::bits::{decode_candidate, BitsScratch, CellReader, Decoded};
use super::candidates::{find_candidates_with, CandidateScratch};
use super::dictionary::Dictionary;
use super::error::DetectError;
use super::params::{CornerRefine, DetectorParameters};
use super::refine::{refine_contour_lines, refine_subpix, LineFit};
use super::types::{Candidate, CandidateGroup, Detection, Marker};
use super::verify;
use crate::imgproc::gray_from_rgb;
use crate::imgproc::SubpixCriteria;
use crate::imgproc::MAX_THRESHOLD_WINDOW;
use crate::schedule::Execution;
use image::{GrayImage, RgbImage};
use nalgebra::Point2;
use rayon::prelude::*;
use std::sync::Arc;

/// Largest canonical image side overcam accepts (pixels): bounds the time per candidate.
pub const MAX_CANONICAL_SIDE: usize = 1024;

/// An ArUco detector for one dictionary, owning its scratch buffers across frames.
///
/// ```
/// # fn main() -> Result<(), overcam::Error> {
/// use overcam::aruco::{marker_image, Detector, DetectorParameters, Dictionary};
///
/// // Marker 3 of DICT_4X4_50, 120 px wide, on a white page (a photo would come from
/// // `overcam::image_io::open_gray`).
/// let dictionary = Dictionary::predefined("4x4_50")?;
/// let marker = marker_image(dictionary, 3, 120, 1)?;
/// let mut page = image::GrayImage::from_pixel(320, 240, image::Luma([255]));
/// image::imageops::overlay(&mut page, &marker, 100, 60);
///
/// let mut detector = Detector::new(dictionary.clone(), DetectorParameters::default())?;
/// let detection = detector.detect(&page)?;
/// assert_eq!(detection.markers.len(), 1);
/// assert_eq!(detection.markers[0].id, 3);
/// // Corners clockwise from the marker's top-left, in pixels (pixel centres).
/// let top_left = detection.markers[0].corners[0];
/// assert!((top_left.x - 100.0).abs() < 2.0 && (top_left.y - 60.0).abs() < 2.0);
/// # Ok(())
/// # }
/// ```
#[derive(Debug)]
pub struct Detector {
    dictionary: Arc<Dictionary>,
    params: DetectorParameters,
    candidates: CandidateScratch,
    results: Vec<Option<(Decoded, Option<usize>)>>,
    visited: Vec<bool>,
    levels: Vec<Vec<usize>>,
    /// Cell-reading buffers for levels decoded on the calling thread.
    bits: BitsScratch,
}

fn bad(name: &'static str, value: impl ToString, expected: &'static str) -> DetectError {
    DetectError::BadParameter {
        name,
        value: value.to_string(),
        expected,
    }
}

/// Checks the parameters against OpenCV's asserts and overcam's limits.
pub fn validate(params: &DetectorParameters, marker_size: usize) -> Result<(), DetectError> {
    let p = params;
    if p.use_aruco3_detection {
        return Err(DetectError::Aruco3Unsupported);
    }
    if p.adaptive_thresh_win_size_min < 3 {
        return Err(bad(
            "adaptiveThreshWinSizeMin",
            p.adaptive_thresh_win_size_min,
            "≥ 3",
        ));
    }
    if p.adaptive_thresh_win_size_max < p.adaptive_thresh_win_size_min {
        return Err(bad(
            "adaptiveThreshWinSizeMax",
            p.adaptive_thresh_win_size_max,
            "≥ adaptiveThreshWinSizeMin",
        ));
    }
    if i64::from(p.adaptive_thresh_win_size_max) >= i64::from(MAX_THRESHOLD_WINDOW) {
        // find_candidates would run no window at all and silently find nothing.
        return Err(bad(
            "adaptiveThreshWinSizeMax",
            p.adaptive_thresh_win_size_max,
            "below overcam's threshold window limit MAX_THRESHOLD_WINDOW (2047 px)",
        ));
    }
    if p.adaptive_thresh_win_size_step <= 0 {
        return Err(bad(
            "adaptiveThreshWinSizeStep",
            p.adaptive_thresh_win_size_step,
            "> 0",
        ));
    }
    let positive = [
        ("minMarkerPerimeterRate", p.min_marker_perimeter_rate),
        ("maxMarkerPerimeterRate", p.max_marker_perimeter_rate),
        (
            "polygonalApproxAccuracyRate",
            p.polygonal_approx_accuracy_rate,
        ),
    ];
    for (name, v) in positive {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(name, v, "a finite number > 0"));
        }
    }
    let non_negative = [
        ("adaptiveThreshConstant", p.adaptive_thresh_constant, false),
        ("minCornerDistanceRate", p.min_corner_distance_rate, true),
        ("minMarkerDistanceRate", p.min_marker_distance_rate, true),
        (
            "maxErroneousBitsInBorderRate",
            p.max_erroneous_bits_in_border_rate,
            true,
        ),
        ("minOtsuStdDev", p.min_otsu_std_dev, true),
        ("errorCorrectionRate", p.error_correction_rate, true),
        ("minGroupDistance", f64::from(p.min_group_distance), true),
        (
            "validBitIdThreshold",
            f64::from(p.valid_bit_id_threshold),
            true,
        ),
    ];
    for (name, v, sign) in non_negative {
        if !v.is_finite() || (sign && v < 0.0) {
            return Err(bad(name, v, "a finite number ≥ 0"));
        }
    }
    if p.min_distance_to_border < 0 {
        return Err(bad("minDistanceToBorder", p.min_distance_to_border, "≥ 0"));
    }
    if p.marker_border_bits <= 0 {
        return Err(bad("markerBorderBits", p.marker_border_bits, "≥ 1"));
    }
    if p.perspective_remove_pixel_per_cell <= 0 {
        return Err(bad(
            "perspectiveRemovePixelPerCell",
            p.perspective_remove_pixel_per_cell,
            "≥ 1",
        ));
    }
    let margin = p.perspective_remove_ignored_margin_per_cell;
    if !(0.0..=0.5).contains(&margin) {
        return Err(bad(
            "perspectiveRemoveIgnoredMarginPerCell",
            margin,
            "in [0, 0.5]",
        ));
    }
    let cells = marker_size + 2 * p.marker_border_bits as usize;
    let cell_size = p.perspective_remove_pixel_per_cell as usize;
    let side = cells.saturating_mul(cell_size);
    if side > MAX_CANONICAL_SIDE {
        return Err(DetectError::CanonicalTooLarge {
            side,
            cells,
            cell_size,
            max: MAX_CANONICAL_SIDE,
        });
    }
    if p.corner_refinement_method == CornerRefine::Subpix {
        if p.corner_refinement_win_size <= 0 {
            return Err(bad(
                "cornerRefinementWinSize",
                p.corner_refinement_win_size,
                "≥ 1",
            ));
        }
        if p.corner_refinement_max_iterations <= 0 {
            return Err(bad(
                "cornerRefinementMaxIterations",
                p.corner_refinement_max_iterations,
                "≥ 1",
            ));
        }
        let acc = p.corner_refinement_min_accuracy;
        if !(acc.is_finite() && acc > 0.0) {
            return Err(bad(
                "cornerRefinementMinAccuracy",
                acc,
                "a finite number > 0",
            ));
        }
        let rel = p.relative_corner_refinment_win_size;
        if !(rel.is_finite() && rel >= 0.0) {
            return Err(bad(
                "relativeCornerRefinmentWinSize",
                rel,
                "a finite number ≥ 0",
            ));
        }
    }
    Ok(())
}

fn to_f64(c: &[Point2<f32>; 4]) -> [Point2<f64>; 4] {
    c.map(|p| Point2::new(f64::from(p.x), f64::from(p.y)))
}

/// OpenCV's `correctCornerPosition`: new[i] = old[(i − r) mod 4].
fn correct_corner_position(c: &[Point2<f32>; 4], rotation: u8) -> [Point2<f32>; 4] {
    let r = rotation as usize % 4;
    std::array::from_fn(|i| c[(i + 4 - r) % 4])
}

impl Detector {
    /// A detector for `dictionary` with `params`, checked as [`validate`] does.
    pub fn new(
        dictionary: impl Into<Arc<Dictionary>>,
        params: DetectorParameters,
    ) -> Result<Self, DetectError> {
        let dictionary = dictionary.into();
        validate(&params, dictionary.marker_size())?;
        Ok(Self {
            dictionary,
            params,
            candidates: CandidateScratch::new(),
            results: Vec::new(),
            visited: Vec::new(),
            levels: Vec::new(),
            bits: BitsScratch::default(),
        })
    }

    /// The dictionary searched.
    pub fn dictionary(&self) -> &Dictionary {
        &self.dictionary
    }

    /// The parameters in use.
    pub fn params(&self) -> &DetectorParameters {
        &self.params
    }

    /// Detects the markers in a grey image (OpenCV's `detectMarkers`): candidates, decoding,
    /// refinement. A 0-pixel image is an error, as in OpenCV. Spread over the calling
    /// thread's rayon pool ([`Execution::current`]); see [`Detector::detect_with`].
    pub fn detect(&mut self, gray: &GrayImage) -> Result<Detection, DetectError> {
        self.detect_with(gray, &Execution::current())
    }

    /// [`Detector::detect`] spread over threads as `execution` plans it for this image; every
    /// plan gives the same detection, bit for bit.
    pub fn detect_with(
        &mut self,
        gray: &GrayImage,
        execution: &Execution,
    ) -> Result<Detection, DetectError> {
        if gray.width() == 0 || gray.height() == 0 {
            return Err(DetectError::EmptyImage {
                width: gray.width(),
                height: gray.height(),
            });
        }
        let groups = find_candidates_with(
            gray,
            self.dictionary.marker_size(),
            &self.params,
            &mut self.candidates,
            execution,
        );
        self.decode_groups_with(gray, &groups, execution)
    }

    /// [`Detector::detect`] on a colour image, converted to grey as OpenCV's `cvtColor` does.
    pub fn detect_rgb(&mut self, rgb: &RgbImage) -> Result<Detection, DetectError> {
        self.detect(&gray_from_rgb(rgb))
    }

    /// The decoding and refinement stages on candidate groups from the candidate stage (tree
    /// order, parents and depths as OpenCV's `filterTooCloseCandidates` builds them), on the
    /// calling thread's pool ([`Execution::current`]).
    pub fn decode_groups(
        &mut self,
        gray: &GrayImage,
        groups: &[CandidateGroup],
    ) -> Result<Detection, DetectError> {
        self.decode_groups_with(gray, groups, &Execution::current())
    }

    /// [`Detector::decode_groups`] as `execution` says: a depth level of groups, and the
    /// markers to refine, go to rayon when [`Execution::parallel_items`] says so.
    pub fn decode_groups_with(
        &mut self,
        gray: &GrayImage,
        groups: &[CandidateGroup],
        execution: &Execution,
    ) -> Result<Detection, DetectError> {
        if gray.width() == 0 || gray.height() == 0 {
            return Err(DetectError::EmptyImage {
                width: gray.width(),
                height: gray.height(),
            });
        }
        let n = groups.len();
        self.results.clear();
        self.results.resize(n, None);
        self.visited.clear();
        self.visited.resize(n, false);
        let max_depth = groups.iter().map(|g| g.depth as usize).max().unwrap_or(0);
        self.levels.iter_mut().for_each(Vec::clear);
        self.levels.resize_with(max_depth + 1, Vec::new);
        for (i, g) in groups.iter().enumerate() {
            self.levels[g.depth as usize].push(i);
        }
        let dictionary = &*self.dictionary;
        let params = &self.params;
        let mut counter = 0usize;
        let mut depth = 0usize;
        while counter < n && depth < self.levels.len() {
            let level = &self.levels[depth];
            if !execution.parallel_items(level.len()) {
                for &v in level {
                    self.results[v] =
                        decode_group(gray, &groups[v], dictionary, params, &mut self.bits);
                }
            } else {
                let decoded: Vec<Option<(Decoded, Option<usize>)>> = level
                    .par_iter()
                    .map_init(BitsScratch::default, |scratch, &v| {
                        decode_group(gray, &groups[v], dictionary, params, scratch)
                    })
                    .collect();
                for (&v, d) in level.iter().zip(decoded) {
                    self.results[v] = d;
                }
            }
            // (A group's parents are at deeper levels, never in its own.)
            for &v in level {
                self.visited[v] = true;
                if self.results[v].is_some() {
                    let mut parent = groups[v].parent;
                    while let Some(p) = parent.filter(|&p| p < n) {
                        if !self.visited[p] {
                            self.visited[p] = true;
                            counter += 1;
                        }
                        parent = groups[p].parent;
                    }
                }
                counter += 1;
            }
            depth += 1;
        }

        let mut detection = Detection::default();
        let mut contours: Vec<&Candidate> = Vec::new();
        let mut corners32: Vec<[Point2<f32>; 4]> = Vec::new();
        for (g, r) in groups.iter().zip(&self.results) {
            // overcam's verification (aruco::verify) after OpenCV's identification.
            let r = r.as_ref().filter(|(dec, alternate)| {
                let cand = alternate.map_or(&g.candidate, |a| &g.alternates[a]);
                verify::accepts(dictionary, dec.identified.id, &cand.corners, params)
            });
            match r {
                Some((dec, alternate)) => {
                    let cand = alternate.map_or(&g.candidate, |a| &g.alternates[a]);
                    let c = correct_corner_position(&cand.corners, dec.identified.rotation);
                    corners32.push(c);
                    contours.push(cand);
                    detection.markers.push(Marker {
                        id: dec.identified.id as u32,
                        corners: to_f64(&c),
                        hamming: dec.identified.hamming,
                        inverted: dec.inverted,
                    });
                }
                None => detection.rejected.push(to_f64(&g.candidate.corners)),
            }
        }
        let parallel = execution.parallel_items(corners32.len());
        match params.corner_refinement_method {
            CornerRefine::None => {}
            CornerRefine::Subpix => {
                let criteria = SubpixCriteria {
                    max_iterations: params.corner_refinement_max_iterations.max(1) as u32,
                    epsilon: params.corner_refinement_min_accuracy,
                };
                let reader = CellReader::new(dictionary.marker_size(), params);
                let refine = |c: &mut [Point2<f32>; 4]| {
                    refine_subpix(
                        gray,
                        c,
                        reader.marker_size,
                        reader.border_bits,
                        params.relative_corner_refinment_win_size,
                        params.corner_refinement_win_size,
                        criteria,
                    )
                };
                if parallel {
                    corners32.par_iter_mut().for_each(refine);
                } else {
                    corners32.iter_mut().for_each(refine);
                }
            }
            CornerRefine::Contour => {
                let fit = if params.opencv_arithmetic {
                    LineFit::opencv()
                } else {
                    LineFit::Accurate
                };
                let refine = |(c, cand): (&mut [Point2<f32>; 4], &&Candidate)| {
                    refine_contour_lines(&cand.contour, c, fit);
                };
                if parallel {
                    corners32
                        .par_iter_mut()
                        .zip(contours.par_iter())
                        .for_each(refine);
                } else {
                    corners32.iter_mut().zip(&contours).for_each(refine);
                }
            }
        }
        for (m, c) in detection.markers.iter_mut().zip(&corners32) {
            m.corners = to_f64(c);
        }
        Ok(detection)
    }
}

/// Decodes a group: the representative, then its alternates in order. The `usize` names the
/// alternate that decoded.
fn decode_group(
    gray: &GrayImage,
    group: &CandidateGroup,
    dictionary: &Dictionary,
    params: &DetectorParameters,
    scratch: &mut BitsScratch,
) -> Option<(Decoded, Option<usize>)> {
    if let Some(d) = decode_candidate(gray, &group.candidate.corners, dictionary, params, scratch) {
        return Some((d, None));
    }
    group.alternates.iter().enumerate().find_map(|(i, a)| {
        decode_candidate(gray, &a.corners, dictionary, params, scratch).map(|d| (d, Some(i)))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::aruco::marker_image;
    use crate::aruco::Pixel;

    fn group(corners: [(f32, f32); 4], parent: Option<usize>, depth: u32) -> CandidateGroup {
        CandidateGroup {
            candidate: Candidate {
                corners: corners.map(|(x, y)| Point2::new(x, y)),
                contour: Vec::<Pixel>::new(),
            },
            alternates: Vec::new(),
            parent,
            depth,
        }
    }

    fn scene() -> GrayImage {
        let d = Dictionary::predefined("4x4_50").unwrap();
        let m = marker_image(d, 7, 60, 1).unwrap();
        let mut img = GrayImage::from_pixel(100, 100, image::Luma([255]));
        image::imageops::overlay(&mut img, &m, 20, 20);
        img
    }

    #[test]
    fn parameters_are_validated() {
        let d = Dictionary::predefined("4x4_50").unwrap().clone();
        let mut p = DetectorParameters::default();
        assert!(Detector::new(d.clone(), p.clone()).is_ok());
        p.use_aruco3_detection = true;
        assert_eq!(
            Detector::new(d.clone(), p).unwrap_err(),
            DetectError::Aruco3Unsupported
        );
        let p = DetectorParameters {
            marker_border_bits: 0,
            ..Default::default()
        };
        assert!(matches!(
            Detector::new(d.clone(), p).unwrap_err(),
            DetectError::BadParameter {
                name: "markerBorderBits",
                ..
            }
        ));
        let p = DetectorParameters {
            perspective_remove_pixel_per_cell: 1000,
            ..Default::default()
        };
        assert!(matches!(
            Detector::new(d.clone(), p).unwrap_err(),
            DetectError::CanonicalTooLarge { .. }
        ));
        let p = DetectorParameters {
            error_correction_rate: f64::NAN,
            ..Default::default()
        };
        assert!(Detector::new(d, p).is_err());
    }

    #[test]
    fn marker_and_enclosing_contour_decode_as_opencv_orders_them() {
        let d = Dictionary::predefined("4x4_50").unwrap().clone();
        let mut det = Detector::new(d, DetectorParameters::default()).unwrap();
        // Tree order: the white margin (parent, depth 1), the marker started at its
        // top-right corner, and an unrelated quad on white.
        let groups = vec![
            group(
                [(5.0, 5.0), (94.0, 5.0), (94.0, 94.0), (5.0, 94.0)],
                None,
                1,
            ),
            group(
                [(79.5, 19.5), (79.5, 79.5), (19.5, 79.5), (19.5, 19.5)],
                Some(0),
                0,
            ),
            group(
                [(2.0, 85.0), (15.0, 85.0), (15.0, 97.0), (2.0, 97.0)],
                None,
                0,
            ),
        ];
        let out = det.decode_groups(&scene(), &groups).unwrap();
        assert_eq!(out.markers.len(), 1);
        let m = &out.markers[0];
        assert_eq!((m.id, m.hamming, m.inverted), (7, 0, false));
        assert_eq!(m.corners[0], Point2::new(19.5, 19.5));
        assert_eq!(m.corners[1], Point2::new(79.5, 19.5));
        // Both other groups are rejected, in tree order.
        assert_eq!(out.rejected.len(), 2);
        assert_eq!(out.rejected[0][0], Point2::new(5.0, 5.0));
    }

    #[test]
    fn empty_image_is_an_error_and_no_groups_is_empty() {
        let d = Dictionary::predefined("4x4_50").unwrap().clone();
        let mut det = Detector::new(d, DetectorParameters::default()).unwrap();
        assert!(matches!(
            det.decode_groups(&GrayImage::new(0, 0), &[]),
            Err(DetectError::EmptyImage { .. })
        ));
        let out = det.decode_groups(&GrayImage::new(1, 1), &[]).unwrap();
        assert_eq!(out, Detection::default());
    }
}
