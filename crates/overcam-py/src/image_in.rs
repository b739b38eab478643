//! numpy images in: the arrays `cv2.aruco` accepts (uint8 grey HxW or HxWx1, BGR HxWx3, BGRA
//! HxWx4), C-contiguous or any strided view, made into the grey image the detector reads.
//! Colour goes to grey with OpenCV's `cvtColor(COLOR_BGR2GRAY)` weights (the library's
//! `gray_level`, bit-exact with cv2; alpha is ignored as `COLOR_BGRA2GRAY` does).

use crate::ImageError;
use image::GrayImage;
use numpy::ndarray::{ArrayViewD, Axis};
use numpy::{PyArrayDescrMethods, PyArrayDyn, PyUntypedArray, PyUntypedArrayMethods};
use overcam::imgproc::gray_level;
use pyo3::prelude::*;
use rayon::prelude::*;

/// What the array holds, checked before the GIL is released.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Layout {
    /// HxW or HxWx1.
    Gray { width: u32, height: u32 },
    /// HxWx3 (BGR) or HxWx4 (BGRA).
    Color {
        width: u32,
        height: u32,
        channels: usize,
    },
}

fn shape_text(shape: &[usize]) -> String {
    let parts: Vec<String> = shape.iter().map(usize::to_string).collect();
    if parts.len() == 1 {
        format!("({},)", parts[0])
    } else {
        format!("({})", parts.join(", "))
    }
}

/// `obj` as a uint8 numpy array with an image's shape, or `overcam.ImageError` saying what it is.
pub(crate) fn image_array<'py>(
    what: &str,
    obj: &Bound<'py, PyAny>,
) -> PyResult<(Bound<'py, PyArrayDyn<u8>>, Layout)> {
    let py = obj.py();
    let Ok(untyped) = obj.cast::<PyUntypedArray>() else {
        return Err(ImageError::new_err(format!(
            "{what}: the image must be a numpy.ndarray of uint8, got {}",
            obj.get_type().name()?
        )));
    };
    let shape = untyped.shape().to_vec();
    let dtype = untyped.dtype();
    if !dtype.is_equiv_to(&numpy::dtype::<u8>(py)) {
        return Err(ImageError::new_err(format!(
            "{what}: the image must have dtype uint8 (as cv2.imread returns), got a {} array of shape {}",
            dtype.str()?,
            shape_text(&shape)
        )));
    }
    let layout = layout(&shape).ok_or_else(|| {
        ImageError::new_err(format!(
            "{what}: the image must be HxW or HxWx1 (grey), HxWx3 (BGR) or HxWx4 (BGRA), got shape {}",
            shape_text(&shape)
        ))
    })?;
    let array = untyped
        .cast::<PyArrayDyn<u8>>()
        .map_err(|e| ImageError::new_err(format!("{what}: {e}")))?
        .clone();
    Ok((array, layout))
}

fn layout(shape: &[usize]) -> Option<Layout> {
    let side = |n: usize| u32::try_from(n).ok();
    match *shape {
        [h, w] | [h, w, 1] => Some(Layout::Gray {
            width: side(w)?,
            height: side(h)?,
        }),
        [h, w, c @ (3 | 4)] => Some(Layout::Color {
            width: side(w)?,
            height: side(h)?,
            channels: c,
        }),
        _ => None,
    }
}

/// The grey image of `view` (shape as `layout` says): one copy of a grey array, one pass
/// through the channels of a colour one. Runs without the GIL.
pub(crate) fn to_gray(view: &ArrayViewD<'_, u8>, layout: Layout) -> Option<GrayImage> {
    match layout {
        Layout::Gray { width, height } => {
            let pixels = match view.as_slice() {
                Some(s) => s.to_vec(),
                // A strided view: logical (row-major) order
                None => view.iter().copied().collect(),
            };
            GrayImage::from_raw(width, height, pixels)
        }
        Layout::Color {
            width,
            height,
            channels,
        } => {
            // Straight from BGR(A) to grey, rows in parallel when the array is C-contiguous
            // (no RGB copy in between).
            let w = width as usize;
            let mut gray = vec![0u8; w.checked_mul(height as usize)?];
            if w == 0 {
                return GrayImage::from_raw(width, height, gray);
            }
            match view.as_slice() {
                Some(s) if channels == 3 => bgr_rows_to_gray::<3>(s, &mut gray, w),
                Some(s) => bgr_rows_to_gray::<4>(s, &mut gray, w),
                None => {
                    for (d, p) in gray.iter_mut().zip(view.lanes(Axis(2))) {
                        *d = gray_level(p[2], p[1], p[0]);
                    }
                }
            }
            GrayImage::from_raw(width, height, gray)
        }
    }
}

/// C-contiguous BGR (`C` = 3) or BGRA (`C` = 4) rows of `w` pixels to grey, rows in parallel;
/// `C` known at compile time, so the loop has no bounds checks and vectorizes.
fn bgr_rows_to_gray<const C: usize>(src: &[u8], gray: &mut [u8], w: usize) {
    gray.par_chunks_mut(w)
        .zip(src.par_chunks(w * C))
        .for_each(|(dst, row)| {
            for (d, p) in dst.iter_mut().zip(row.chunks_exact(C)) {
                *d = gray_level(p[2], p[1], p[0]);
            }
        });
}
