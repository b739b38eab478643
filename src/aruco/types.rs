//! The data that flows between the detector's stages: candidates (quads from the threshold
//! images) and identified markers.

pub use crate::imgproc::Pixel;
use nalgebra::Point2;

/// A quadrilateral candidate: four corners clockwise in the image (y down) with an arbitrary
/// first corner, and the contour it was approximated from.
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Corners in pixels; integer-valued contour pixels until refinement.
    pub corners: [Point2<f32>; 4],
    /// Every pixel of the contour, in traversal order.
    pub contour: Vec<Pixel>,
}

/// One group of near-duplicate candidates (OpenCV 4.9+ candidate tree): the representative,
/// the distinct alternates tried when it fails to decode, and its place in the hierarchy.
#[derive(Debug, Clone, PartialEq)]
pub struct CandidateGroup {
    /// The largest contour of the group (smallest with inverted-marker detection).
    pub candidate: Candidate,
    /// Alternates ("closeContours") in the order OpenCV tries them.
    pub alternates: Vec<Candidate>,
    /// Index of the nearest enclosing group, if any.
    pub parent: Option<usize>,
    /// 0 for groups that enclose no other group; parents have larger depths.
    pub depth: u32,
}

/// An identified marker.
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Index in the dictionary.
    pub id: u32,
    /// Corners in pixels, clockwise from the marker's top-left (OpenCV's order).
    pub corners: [Point2<f64>; 4],
    /// Hamming distance between the read bits and the dictionary code.
    pub hamming: u32,
    /// True when found as a white-on-black (inverted) marker.
    pub inverted: bool,
}

/// The result of detecting markers in one image.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Detection {
    /// Identified markers in OpenCV's output order.
    pub markers: Vec<Marker>,
    /// Candidates that did not decode (OpenCV's `rejectedImgPoints`), corners in pixels.
    pub rejected: Vec<[Point2<f64>; 4]>,
}
