//! Pinhole intrinsics and OpenCV's distortion model (radial, tangential, thin prism, tilt).
//!
//! The forward model is OpenCV's (`projectPoints`, `initUndistortRectifyMap`): for a normalized
//! point (x', y') = (X/Z, Y/Z) and r² = x'² + y'²,
//! radial = (1 + k1 r² + k2 r⁴ + k3 r⁶) / (1 + k4 r² + k5 r⁴ + k6 r⁶),
//! x'' = x' radial + 2 p1 x'y' + p2 (r² + 2x'²) + s1 r² + s2 r⁴,
//! y'' = y' radial + p1 (r² + 2y'²) + 2 p2 x'y' + s3 r² + s4 r⁴,
//! then the tilt (τx, τy) as a projective map, then u = fx x''' + skew y''' + cx, v = fy y''' + cy.
//!
//! A [`Distortion`] can instead be OpenCV's `cv::fisheye` (Kannala-Brandt) model, whose four
//! coefficients mean something else entirely: see [`LensModel::Fisheye`] and
//! [`fisheye`](super::fisheye).

use super::CameraError;
use nalgebra::{Matrix3, Vector2, Vector3};
use serde::{Deserialize, Serialize};
use std::fmt;

/// An image size in pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct ImageSize {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
}

impl ImageSize {
    /// A size; rejects a zero side because no map or image can have one.
    pub fn new(width: u32, height: u32) -> Result<Self, CameraError> {
        if width == 0 || height == 0 {
            return Err(CameraError::EmptyImageSize { width, height });
        }
        Ok(Self { width, height })
    }

    /// Number of pixels.
    pub fn area(&self) -> usize {
        self.width as usize * self.height as usize
    }
}

impl fmt::Display for ImageSize {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}x{}", self.width, self.height)
    }
}

/// Pinhole intrinsics in pixels. OpenCV's calibration always gives `skew = 0`; it is kept so
/// that cameras from other tools round-trip.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    /// Focal length along x (pixels).
    pub fx: f64,
    /// Focal length along y (pixels).
    pub fy: f64,
    /// Principal point x (pixels, pixel-centre convention).
    pub cx: f64,
    /// Principal point y (pixels).
    pub cy: f64,
    /// Skew: the K(0, 1) entry (pixels).
    #[serde(default)]
    pub skew: f64,
}

impl Intrinsics {
    /// Validated intrinsics: focal lengths finite and positive, everything finite.
    pub fn new(fx: f64, fy: f64, cx: f64, cy: f64, skew: f64) -> Result<Self, CameraError> {
        let k = Self {
            fx,
            fy,
            cx,
            cy,
            skew,
        };
        k.validate()?;
        Ok(k)
    }

    /// Checks the invariants that [`Intrinsics::new`] enforces (for values built by hand or
    /// deserialized).
    pub fn validate(&self) -> Result<(), CameraError> {
        for (name, value) in [("fx", self.fx), ("fy", self.fy)] {
            if !(value.is_finite() && value > 0.0) {
                return Err(CameraError::BadFocalLength { name, value });
            }
        }
        for (name, value) in [("cx", self.cx), ("cy", self.cy), ("skew", self.skew)] {
            if !value.is_finite() {
                return Err(CameraError::NotFinite {
                    name: name.to_string(),
                    value,
                });
            }
        }
        Ok(())
    }

    /// From a 3x3 camera matrix `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`.
    pub fn from_matrix(k: &Matrix3<f64>) -> Result<Self, CameraError> {
        Self::new(k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)], k[(0, 1)])
    }

    /// The 3x3 camera matrix K.
    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        )
    }

    /// The camera matrix K as 9 values, row by row (the `data` of calibration files).
    pub fn matrix_row_major(&self) -> [f64; 9] {
        [
            self.fx, self.skew, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0,
        ]
    }

    /// Normalized image coordinates to pixels (no distortion).
    #[inline]
    pub fn pixel_from_normalized(&self, p: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            self.fx * p.x + self.skew * p.y + self.cx,
            self.fy * p.y + self.cy,
        )
    }

    /// Pixels to normalized image coordinates (no distortion).
    #[inline]
    pub fn normalized_from_pixel(&self, p: Vector2<f64>) -> Vector2<f64> {
        let y = (p.y - self.cy) / self.fy;
        Vector2::new((p.x - self.cx - self.skew * y) / self.fx, y)
    }
}

/// The number of coefficients in OpenCV's longest distortion vector.
pub const MAX_DISTORTION_COEFFS: usize = 14;

/// Which lens model a [`Distortion`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum LensModel {
    /// OpenCV's standard model (`calibrateCamera`, `projectPoints`): radial (polynomial or
    /// rational), tangential, thin prism and tilt on the pinhole point (X/Z, Y/Z).
    #[default]
    Standard,
    /// OpenCV's `cv::fisheye` (Kannala-Brandt, equidistant with a polynomial): the angle θ
    /// from the optical axis becomes θ_d = θ (1 + k1 θ² + k2 θ⁴ + k3 θ⁶ + k4 θ⁸), and the
    /// pixel lies θ_d focal lengths from the principal point. Valid beyond 90° here (OpenCV's
    /// own functions stop short of it), up to [`Distortion::fisheye_max_theta`].
    Fisheye,
}

impl LensModel {
    /// The name used in files and the CLI (`standard`, `fisheye`).
    pub fn name(self) -> &'static str {
        match self {
            LensModel::Standard => "standard",
            LensModel::Fisheye => "fisheye",
        }
    }
}

impl fmt::Display for LensModel {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// OpenCV's distortion vector `k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [τx τy]]]]`, or the four
/// coefficients `k1 k2 k3 k4` of the fisheye model ([`LensModel::Fisheye`]).
///
/// The length given is kept (0, 4, 5, 8, 12 or 14) so that files are written back with the
/// count they were read with; missing trailing coefficients are zero. Code that reads the
/// coefficients by position must check [`Distortion::lens`] first: a fisheye vector also has
/// four numbers.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Distortion {
    coeffs: [f64; MAX_DISTORTION_COEFFS],
    len: usize,
    lens: LensModel,
    /// Fisheye only: the largest angle from the axis (radians) up to which θ_d(θ) rises.
    max_theta: f64,
    /// The tilt map M_tilt (identity when τx = τy = 0) and its inverse, cached because every
    /// pixel of a map uses them.
    tilt: Option<(Matrix3<f64>, Matrix3<f64>)>,
}

/// Index of each coefficient in OpenCV's vector.
#[allow(missing_docs)]
pub mod coeff {
    pub const K1: usize = 0;
    pub const K2: usize = 1;
    pub const P1: usize = 2;
    pub const P2: usize = 3;
    pub const K3: usize = 4;
    pub const K4: usize = 5;
    pub const K5: usize = 6;
    pub const K6: usize = 7;
    pub const S1: usize = 8;
    pub const S2: usize = 9;
    pub const S3: usize = 10;
    pub const S4: usize = 11;
    pub const TAU_X: usize = 12;
    pub const TAU_Y: usize = 13;
}

impl Default for Distortion {
    fn default() -> Self {
        Self::none()
    }
}

impl Distortion {
    /// No distortion (an empty vector, as OpenCV's `noArray()`).
    pub fn none() -> Self {
        Self {
            coeffs: [0.0; MAX_DISTORTION_COEFFS],
            len: 0,
            lens: LensModel::Standard,
            max_theta: 0.0,
            tilt: None,
        }
    }

    /// OpenCV's fisheye model with `k = [k1, k2, k3, k4]` (`cv::fisheye`'s `D`).
    ///
    /// Every coefficient must be finite, and θ_d(θ) must rise at least up to
    /// [`super::fisheye::MIN_FIELD_THETA`] (about 20° from the axis); beyond the angle where it
    /// stops rising ([`Distortion::fisheye_max_theta`]) points cannot be projected or
    /// undistorted and are reported as outside the lens's field.
    pub fn fisheye(k: [f64; 4]) -> Result<Self, CameraError> {
        const NAMES: [&str; 4] = ["k1", "k2", "k3", "k4"];
        for (name, &v) in NAMES.iter().zip(&k) {
            if !v.is_finite() {
                return Err(CameraError::NotFinite {
                    name: (*name).to_string(),
                    value: v,
                });
            }
        }
        let max_theta = super::fisheye::max_theta(&k);
        if max_theta < super::fisheye::MIN_FIELD_THETA {
            return Err(CameraError::FisheyeNotMonotonic {
                k,
                max_theta_deg: max_theta.to_degrees(),
            });
        }
        let mut coeffs = [0.0; MAX_DISTORTION_COEFFS];
        coeffs[..4].copy_from_slice(&k);
        Ok(Self {
            coeffs,
            len: 4,
            lens: LensModel::Fisheye,
            max_theta,
            tilt: None,
        })
    }

    /// Which model the coefficients belong to.
    pub fn lens(&self) -> LensModel {
        self.lens
    }

    /// True for the fisheye model.
    pub fn is_fisheye(&self) -> bool {
        self.lens == LensModel::Fisheye
    }

    /// The fisheye coefficients `[k1, k2, k3, k4]`, or `None` for the standard model.
    pub fn fisheye_coeffs(&self) -> Option<[f64; 4]> {
        self.is_fisheye().then(|| {
            [
                self.coeffs[0],
                self.coeffs[1],
                self.coeffs[2],
                self.coeffs[3],
            ]
        })
    }

    /// Fisheye only: the angle from the optical axis (radians, at most π) up to which θ_d
    /// rises with θ, i.e. the field the model can describe. 0 for the standard model.
    pub fn fisheye_max_theta(&self) -> f64 {
        self.max_theta
    }

    /// An error when this is the fisheye model, for a path that implements only the
    /// standard one; `what` names that path.
    pub fn require_standard(&self, what: &'static str) -> Result<(), CameraError> {
        if self.is_fisheye() {
            return Err(CameraError::FisheyeUnsupported { what });
        }
        Ok(())
    }

    /// From OpenCV's vector; the length must be 0, 4, 5, 8, 12 or 14 and every value finite.
    pub fn from_coeffs(values: &[f64]) -> Result<Self, CameraError> {
        if !matches!(values.len(), 0 | 4 | 5 | 8 | 12 | 14) {
            return Err(CameraError::BadDistortionCount {
                count: values.len(),
            });
        }
        const NAMES: [&str; MAX_DISTORTION_COEFFS] = [
            "k1", "k2", "p1", "p2", "k3", "k4", "k5", "k6", "s1", "s2", "s3", "s4", "tau_x",
            "tau_y",
        ];
        let mut coeffs = [0.0; MAX_DISTORTION_COEFFS];
        for (i, &v) in values.iter().enumerate() {
            if !v.is_finite() {
                return Err(CameraError::NotFinite {
                    name: NAMES[i].to_string(),
                    value: v,
                });
            }
            coeffs[i] = v;
        }
        let tilt = if coeffs[coeff::TAU_X] != 0.0 || coeffs[coeff::TAU_Y] != 0.0 {
            let m = tilt_matrix(coeffs[coeff::TAU_X], coeffs[coeff::TAU_Y]);
            let inv = m.try_inverse().ok_or(CameraError::Singular {
                what: "the tilt matrix",
            })?;
            Some((m, inv))
        } else {
            None
        };
        Ok(Self {
            coeffs,
            len: values.len(),
            lens: LensModel::Standard,
            max_theta: 0.0,
            tilt,
        })
    }

    /// The coefficients as given (length 0, 4, 5, 8, 12 or 14; 4 for fisheye).
    pub fn coeffs(&self) -> &[f64] {
        &self.coeffs[..self.len]
    }

    /// All 14 coefficients, zero-padded.
    pub fn all_coeffs(&self) -> &[f64; MAX_DISTORTION_COEFFS] {
        &self.coeffs
    }

    /// True when the model is the identity: the standard model with every coefficient zero.
    /// The fisheye model never is (with k = 0 it is the equidistant projection).
    pub fn is_identity(&self) -> bool {
        !self.is_fisheye() && self.coeffs.iter().all(|&c| c == 0.0)
    }

    /// The tilt matrix and its inverse, or `None` when τx = τy = 0.
    pub fn tilt(&self) -> Option<&(Matrix3<f64>, Matrix3<f64>)> {
        self.tilt.as_ref()
    }

    /// Applies the forward model to a normalized point (x', y') = (X/Z, Y/Z), giving the
    /// distorted normalized point (before the camera matrix). For the fisheye model this is
    /// `cv::fisheye::distortPoints`; a point beyond [`Distortion::fisheye_max_theta`] gives
    /// non-finite coordinates (callers that can report it use
    /// [`super::fisheye::distort_ray`]).
    #[inline]
    pub fn distort(&self, p: Vector2<f64>) -> Vector2<f64> {
        if self.is_fisheye() {
            let k = [
                self.coeffs[0],
                self.coeffs[1],
                self.coeffs[2],
                self.coeffs[3],
            ];
            return super::fisheye::distort_normalized(&k, self.max_theta, p);
        }
        let c = &self.coeffs;
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let r4 = r2 * r2;
        let r6 = r4 * r2;
        let num = 1.0 + c[coeff::K1] * r2 + c[coeff::K2] * r4 + c[coeff::K3] * r6;
        let den = 1.0 + c[coeff::K4] * r2 + c[coeff::K5] * r4 + c[coeff::K6] * r6;
        let radial = num / den;
        let a1 = 2.0 * x * y;
        let a2 = r2 + 2.0 * x * x;
        let a3 = r2 + 2.0 * y * y;
        let xd = x * radial
            + c[coeff::P1] * a1
            + c[coeff::P2] * a2
            + c[coeff::S1] * r2
            + c[coeff::S2] * r4;
        let yd = y * radial
            + c[coeff::P1] * a3
            + c[coeff::P2] * a1
            + c[coeff::S3] * r2
            + c[coeff::S4] * r4;
        match &self.tilt {
            None => Vector2::new(xd, yd),
            Some((m, _)) => {
                let v = m * Vector3::new(xd, yd, 1.0);
                let inv_z = if v.z != 0.0 { 1.0 / v.z } else { 1.0 };
                Vector2::new(v.x * inv_z, v.y * inv_z)
            }
        }
    }
}

/// OpenCV's `computeTiltProjectionMatrix(τx, τy)`: the projective map that models a sensor
/// tilted by τx about x and τy about y (radians).
pub fn tilt_matrix(tau_x: f64, tau_y: f64) -> Matrix3<f64> {
    let (sx, cx) = tau_x.sin_cos();
    let (sy, cy) = tau_y.sin_cos();
    let rot_x = Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, sx, 0.0, -sx, cx);
    let rot_y = Matrix3::new(cy, 0.0, -sy, 0.0, 1.0, 0.0, sy, 0.0, cy);
    let rot = rot_y * rot_x;
    let proj_z = Matrix3::new(
        rot[(2, 2)],
        0.0,
        -rot[(0, 2)],
        0.0,
        rot[(2, 2)],
        -rot[(1, 2)],
        0.0,
        0.0,
        1.0,
    );
    proj_z * rot
}

/// A calibrated pinhole camera: intrinsics plus distortion.
///
/// Project camera-frame points to pixels and undistort pixels back to rays:
///
/// ```
/// # fn main() -> Result<(), overcam::Error> {
/// use nalgebra::{Vector2, Vector3};
/// use overcam::camera::{project_points, read_calibration, undistort_point, UndistortMode};
///
/// // An OpenCV calibration file (cv2.FileStorage YAML) of a 640x480 camera.
/// let path = concat!(env!("CARGO_MANIFEST_DIR"), "/calib/opencv-samples-left.yaml");
/// let camera = read_calibration(std::path::Path::new(path))?.model;
///
/// // A point 2 m in front of the camera, 0.3 m to the right and 0.1 m up (camera frame:
/// // x right, y down, z forward), seen from the camera itself (rvec = tvec = 0).
/// let point = Vector3::new(0.3, -0.1, 2.0);
/// let pixels = project_points(&camera, &Vector3::zeros(), &Vector3::zeros(), &[point])?;
/// assert!(pixels[0].x > 320.0 && pixels[0].y < 240.0);
///
/// // Back from the distorted pixel to the ray (x/z, y/z).
/// let ray = undistort_point(&camera, pixels[0], UndistortMode::accurate())?;
/// assert!(ray.converged);
/// assert!((ray.normalized - Vector2::new(0.15, -0.05)).norm() < 1e-9);
/// # Ok(())
/// # }
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraModel {
    /// Pinhole intrinsics (pixels).
    pub intrinsics: Intrinsics,
    /// OpenCV's distortion vector.
    pub distortion: Distortion,
}

impl CameraModel {
    /// A camera from validated parts.
    pub fn new(intrinsics: Intrinsics, distortion: Distortion) -> Result<Self, CameraError> {
        intrinsics.validate()?;
        Ok(Self {
            intrinsics,
            distortion,
        })
    }

    /// Distorts a normalized point and maps it to pixels (the last two steps of
    /// `projectPoints`).
    #[inline]
    pub fn pixel_from_normalized(&self, p: Vector2<f64>) -> Vector2<f64> {
        self.intrinsics
            .pixel_from_normalized(self.distortion.distort(p))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distortion_counts_are_opencvs() {
        for n in [0, 4, 5, 8, 12, 14] {
            assert!(Distortion::from_coeffs(&vec![0.0; n]).is_ok(), "{n}");
        }
        for n in [1, 2, 3, 6, 7, 9, 13, 15] {
            assert_eq!(
                Distortion::from_coeffs(&vec![0.0; n]),
                Err(CameraError::BadDistortionCount { count: n })
            );
        }
    }

    #[test]
    fn nan_coefficient_is_named() {
        let err = Distortion::from_coeffs(&[0.1, f64::NAN, 0.0, 0.0]).unwrap_err();
        assert!(err.to_string().contains("k2"), "{err}");
    }

    #[test]
    fn bad_focal_lengths_are_rejected() {
        assert!(Intrinsics::new(0.0, 1.0, 0.0, 0.0, 0.0).is_err());
        assert!(Intrinsics::new(1.0, -5.0, 0.0, 0.0, 0.0).is_err());
        assert!(Intrinsics::new(f64::NAN, 1.0, 0.0, 0.0, 0.0).is_err());
        assert!(Intrinsics::new(1.0, 1.0, f64::INFINITY, 0.0, 0.0).is_err());
    }

    #[test]
    fn zero_tilt_is_identity() {
        let m = tilt_matrix(0.0, 0.0);
        assert!((m - Matrix3::identity()).abs().max() < 1e-15);
    }

    #[test]
    fn identity_distortion_leaves_points() {
        let d = Distortion::none();
        let p = Vector2::new(0.3, -0.2);
        assert_eq!(d.distort(p), p);
    }

    #[test]
    fn pixel_normalized_round_trip_with_skew() -> Result<(), CameraError> {
        let k = Intrinsics::new(800.0, 790.0, 320.0, 240.0, 1.5)?;
        let p = Vector2::new(0.12, -0.07);
        let back = k.normalized_from_pixel(k.pixel_from_normalized(p));
        assert!((back - p).norm() < 1e-15);
        Ok(())
    }
}
