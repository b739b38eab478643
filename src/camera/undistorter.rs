//! A reusable image undistorter: the map is built once, every frame is only a remap.
//!
//! With the defaults it reproduces `cv::undistort(src, dst, K, D, newK)` bit for bit
//! (fixed-point map rounded from `f64` coordinates, 1/32-pixel bilinear with 15-bit weights,
//! border 0), which is what `tests/opencv_remap.rs` checks. OpenCV rebuilds the map for every
//! call; building it once is most of the speed-up.

use super::map::UndistortMap;
use super::remap::{Interpolation, RemapTable};
use super::{CameraError, CameraModel, ImageSize, Intrinsics};
use image::{GrayImage, RgbImage, RgbaImage};
use nalgebra::Matrix3;

/// Choices beyond OpenCV's `undistort` defaults.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct UndistortOptions {
    /// Rectification rotation R of `initUndistortRectifyMap` (identity when `None`).
    pub rectification: Option<Matrix3<f64>>,
    /// Which of OpenCV's bilinear kernels to reproduce; the default, fixed point, is
    /// `cv::undistort`'s.
    pub interpolation: Interpolation,
}

/// Undistorts images of one size from one camera into a pinhole camera `new_intrinsics`.
///
/// ```
/// use overcam::camera::{CameraModel, Distortion, ImageSize, Intrinsics, Undistorter};
///
/// let model = CameraModel::new(
///     Intrinsics::new(500.0, 500.0, 159.5, 119.5, 0.0)?,
///     Distortion::from_coeffs(&[-0.3, 0.1, 0.0, 0.0, 0.0])?,
/// )?;
/// let size = ImageSize::new(320, 240)?;
/// let undistorter = Undistorter::new(&model, size, &model.intrinsics)?; // once per camera
/// let frame = image::GrayImage::new(320, 240);
/// let mut out = image::GrayImage::new(320, 240);
/// undistorter.undistort_gray_into(&frame, &mut out)?; // every frame
/// # Ok::<(), overcam::Error>(())
/// ```
#[derive(Debug, Clone)]
pub struct Undistorter {
    table: RemapTable,
    new_intrinsics: Intrinsics,
}

impl Undistorter {
    /// Builds the map for `image_size` images of `model`, undistorted into the pinhole camera
    /// `new_intrinsics` (e.g. from `optimal_new_camera_matrix`, or `model.intrinsics`), with
    /// OpenCV's `undistort` arithmetic.
    pub fn new(
        model: &CameraModel,
        image_size: ImageSize,
        new_intrinsics: &Intrinsics,
    ) -> Result<Self, CameraError> {
        Self::with_options(
            model,
            image_size,
            new_intrinsics,
            &UndistortOptions::default(),
        )
    }

    /// As [`Undistorter::new`], with a rectification rotation and/or the float kernel.
    pub fn with_options(
        model: &CameraModel,
        image_size: ImageSize,
        new_intrinsics: &Intrinsics,
        options: &UndistortOptions,
    ) -> Result<Self, CameraError> {
        let r = options.rectification.as_ref();
        let table = match options.interpolation {
            Interpolation::FixedPoint => {
                RemapTable::fixed_from_camera(model, image_size, new_intrinsics, r)?
            }
            Interpolation::FixedPointFromFloatMap | Interpolation::Float => {
                let map = UndistortMap::new(model, image_size, new_intrinsics, r)?;
                RemapTable::from_float(&map, image_size, options.interpolation)?
            }
        };
        Ok(Self {
            table,
            new_intrinsics: *new_intrinsics,
        })
    }

    /// Size of the images it takes and returns (pixels).
    pub fn image_size(&self) -> ImageSize {
        self.table.src_size()
    }

    /// The pinhole camera of the undistorted images.
    pub fn new_intrinsics(&self) -> &Intrinsics {
        &self.new_intrinsics
    }

    /// The prepared remap (for remapping other pixel types or inspecting it).
    pub fn table(&self) -> &RemapTable {
        &self.table
    }

    /// Undistorts a grey image.
    pub fn undistort_gray(&self, src: &GrayImage) -> Result<GrayImage, CameraError> {
        self.table.remap_gray(src)
    }

    /// Undistorts a grey image into `dst` (same size), reusing its buffer.
    pub fn undistort_gray_into(
        &self,
        src: &GrayImage,
        dst: &mut GrayImage,
    ) -> Result<(), CameraError> {
        self.table.remap_gray_into(src, dst)
    }

    /// Undistorts an RGB image.
    pub fn undistort_rgb(&self, src: &RgbImage) -> Result<RgbImage, CameraError> {
        self.table.remap_rgb(src)
    }

    /// Undistorts an RGB image into `dst` (same size), reusing its buffer.
    pub fn undistort_rgb_into(
        &self,
        src: &RgbImage,
        dst: &mut RgbImage,
    ) -> Result<(), CameraError> {
        self.table.remap_rgb_into(src, dst)
    }

    /// Undistorts an RGBA image.
    pub fn undistort_rgba(&self, src: &RgbaImage) -> Result<RgbaImage, CameraError> {
        self.table.remap_rgba(src)
    }

    /// Undistorts an RGBA image into `dst` (same size), reusing its buffer.
    pub fn undistort_rgba_into(
        &self,
        src: &RgbaImage,
        dst: &mut RgbaImage,
    ) -> Result<(), CameraError> {
        self.table.remap_rgba_into(src, dst)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Distortion;

    fn model() -> Result<CameraModel, CameraError> {
        CameraModel::new(
            Intrinsics::new(300.0, 300.0, 40.0, 30.0, 0.0)?,
            Distortion::from_coeffs(&[-0.25, 0.07, 0.001, -0.001, 0.0])?,
        )
    }

    #[test]
    fn no_distortion_same_camera_is_identity() -> Result<(), CameraError> {
        let m = CameraModel::new(model()?.intrinsics, Distortion::none())?;
        let size = ImageSize::new(80, 60)?;
        let img = GrayImage::from_fn(80, 60, |x, y| image::Luma([(x * 3 + y) as u8]));
        for interpolation in [
            Interpolation::FixedPoint,
            Interpolation::FixedPointFromFloatMap,
            Interpolation::Float,
        ] {
            let opts = UndistortOptions {
                interpolation,
                ..Default::default()
            };
            let u = Undistorter::with_options(&m, size, &m.intrinsics, &opts)?;
            assert_eq!(u.undistort_gray(&img)?, img);
        }
        Ok(())
    }

    #[test]
    fn into_reuses_and_matches_allocating_call() -> Result<(), CameraError> {
        let m = model()?;
        let size = ImageSize::new(80, 60)?;
        let u = Undistorter::new(&m, size, &m.intrinsics)?;
        let img = RgbImage::from_fn(80, 60, |x, y| image::Rgb([x as u8, y as u8, (x ^ y) as u8]));
        let a = u.undistort_rgb(&img)?;
        let mut b = RgbImage::new(80, 60);
        u.undistort_rgb_into(&img, &mut b)?;
        assert_eq!(a, b);
        let mut wrong = RgbImage::new(81, 60);
        assert!(matches!(
            u.undistort_rgb_into(&img, &mut wrong),
            Err(CameraError::SizeMismatch { .. })
        ));
        Ok(())
    }
}
