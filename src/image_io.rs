//! Reading image files and frames, with decoder limits, as grey or as decoded (the one place
//! the commands, the frame sources and the webcam decode images).
//!
//! Grey follows OpenCV's `imread(IMREAD_GRAYSCALE)`: a JPEG is decoded straight to its luma
//! (Y) channel, as libjpeg does for `JCS_GRAYSCALE` output (no chroma IDCT, no upsampling, no
//! colour conversion, which is also the fast path); other formats are decoded and colour is
//! weighted as OpenCV's `COLOR_BGR2GRAY` ([`crate::imgproc::gray_from_rgb`]). [`open`] and
//! [`decode`] keep the colour for the commands that need it (`detect` converts colour itself
//! as `cvtColor(BGR2GRAY)`, `undistort` writes colour).
//!
//! Every decode is bounded by a pixel budget ([`ImageLimits::max_pixels`], by default
//! [`DEFAULT_MAX_PIXELS`]), checked from the header before anything is decoded, and by
//! [`MAX_IMAGE_SIDE_PX`] and [`MAX_DECODE_ALLOC_BYTES`], so neither a forged header nor a small
//! file of a huge uniform picture (a 249 KB PNG can hold 16000x16000 pixels) can make a command
//! allocate gigabytes; errors are one line. The `*_with` functions take the budget as a value;
//! the others use the default.

use crate::imgproc::gray_from_rgb;
use image::{DynamicImage, GrayImage};
use std::io::{BufRead, BufReader, Read};
use std::path::Path;
use thiserror::Error;
use zune_jpeg::zune_core::bytestream::ZCursor;
use zune_jpeg::zune_core::colorspace::ColorSpace;
use zune_jpeg::zune_core::options::DecoderOptions;

/// Largest image side decoded, pixels: beyond any camera (a 16K frame), small enough that a
/// forged header cannot make the decoder allocate gigabytes.
pub const MAX_IMAGE_SIDE_PX: u32 = 16384;

/// Most memory one image decode may allocate, bytes (a 16384x16384 grey image is 256 MiB);
/// also the largest JPEG file read (JPEG is decoded from memory).
pub const MAX_DECODE_ALLOC_BYTES: u64 = 1 << 30;

/// The default pixel budget of one image (width x height), pixels: 64 megapixels. Above an 8K
/// frame (7680x4320, 33 MP) and the largest full-frame camera sensors (61 MP), so that a photo
/// from any current camera or webcam passes, while a decode stays near half a gigabyte (the
/// commands hold a few bytes per pixel: the colour image, grey, thresholded copies; 256 MP took
/// 1.8 GB in `detect`). Raise it with [`ImageLimits::max_pixels`] (`--max-pixels` on the
/// command line) for larger images.
pub const DEFAULT_MAX_PIXELS: u64 = 64_000_000;

/// The most bytes one decoded pixel may take (16-bit RGBA): with a pixel budget raised above
/// the default, the decoder's allocation limit grows to `max_pixels` times this.
const MAX_BYTES_PER_PIXEL: u64 = 8;

/// The limits of one image decode, given to the `*_with` functions.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ImageLimits {
    /// The most pixels (width x height) an image may have; a larger one is refused from its
    /// header with [`ImageReadError::TooManyPixels`], before anything is allocated.
    pub max_pixels: u64,
}

impl Default for ImageLimits {
    /// [`DEFAULT_MAX_PIXELS`].
    fn default() -> Self {
        Self {
            max_pixels: DEFAULT_MAX_PIXELS,
        }
    }
}

impl ImageLimits {
    /// Limits with a pixel budget of `max_pixels` (width x height).
    pub fn with_max_pixels(max_pixels: u64) -> Self {
        Self { max_pixels }
    }

    /// The most bytes one decode may allocate: [`MAX_DECODE_ALLOC_BYTES`], or more when the
    /// pixel budget needs it (8 bytes per pixel).
    fn max_alloc_bytes(&self) -> u64 {
        MAX_DECODE_ALLOC_BYTES.max(self.max_pixels.saturating_mul(MAX_BYTES_PER_PIXEL))
    }

    /// Refuses a `width` x `height` header beyond the pixel budget.
    fn check(&self, width: u32, height: u32) -> Result<(), ImageReadError> {
        if u64::from(width) * u64::from(height) > self.max_pixels {
            return Err(ImageReadError::TooManyPixels {
                width,
                height,
                max_pixels: self.max_pixels,
            });
        }
        Ok(())
    }
}

/// Pixels as megapixels for messages: `256.0`, `64.0`, `0.3`.
fn megapixels(pixels: u64) -> String {
    format!("{:.1}", pixels as f64 / 1e6)
}

/// The bytes every JPEG starts with (SOI marker, then the next marker's `FF`).
const JPEG_MAGIC: [u8; 3] = [0xFF, 0xD8, 0xFF];

/// Why an image could not be read.
#[derive(Debug, Error)]
pub enum ImageReadError {
    /// The file could not be opened.
    #[error("cannot open: {reason}")]
    Open {
        /// The system's reason.
        reason: std::io::Error,
    },
    /// The file could not be read (a folder, an I/O error).
    #[error("cannot read: {reason}")]
    Read {
        /// The system's reason.
        reason: std::io::Error,
    },
    /// The header declares an image beyond [`MAX_IMAGE_SIDE_PX`] (nothing was allocated).
    #[error("not a readable image: {width}x{height} exceeds the decoder limit of {max_side_px} pixels per side")]
    TooLarge {
        /// Declared width, pixels.
        width: u32,
        /// Declared height, pixels.
        height: u32,
        /// The limit, pixels.
        max_side_px: u32,
    },
    /// The header declares more pixels than the pixel budget ([`ImageLimits::max_pixels`];
    /// nothing was allocated).
    /// The message names the flag that raises the budget, as other errors of this library
    /// name the command-line flag that fixes them.
    #[error(
        "not decoded: {width}x{height} is {} megapixels, over the limit of {} megapixels per \
         image (raise it with --max-pixels {})",
        megapixels(u64::from(*width) * u64::from(*height)),
        megapixels(*max_pixels),
        u64::from(*width) * u64::from(*height)
    )]
    TooManyPixels {
        /// Declared width, pixels.
        width: u32,
        /// Declared height, pixels.
        height: u32,
        /// The budget, pixels.
        max_pixels: u64,
    },
    /// A JPEG file larger than [`MAX_DECODE_ALLOC_BYTES`].
    #[error("not a readable image: JPEG file larger than the limit of {limit_bytes} bytes")]
    FileTooLarge {
        /// The limit, bytes.
        limit_bytes: u64,
    },
    /// The decoder refused the data (unknown format, corrupt or truncated data, a limit).
    #[error("not a readable image: {message}")]
    Decode {
        /// The decoder's message, on one line.
        message: String,
    },
}

/// A decoder message on one line: some end in a newline, which would split a per-file report.
fn one_line(message: &str) -> String {
    message.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// The decoder limits as the `image` crate takes them.
fn image_crate_limits(limits: &ImageLimits) -> image::Limits {
    let mut out = image::Limits::default();
    out.max_image_width = Some(MAX_IMAGE_SIDE_PX);
    out.max_image_height = Some(MAX_IMAGE_SIDE_PX);
    out.max_alloc = Some(limits.max_alloc_bytes());
    out
}

/// Decodes with the `image` crate (format from the content), limits applied: the header is
/// read first and checked against the pixel budget before the pixels are decoded.
fn decode_reader<R: BufRead + std::io::Seek>(
    reader: R,
    limits: &ImageLimits,
) -> Result<DynamicImage, ImageReadError> {
    use image::ImageDecoder;
    let decode_error = |e: image::ImageError| ImageReadError::Decode {
        message: one_line(&e.to_string()),
    };
    let mut reader = image::ImageReader::new(reader)
        .with_guessed_format()
        .map_err(|reason| ImageReadError::Read { reason })?;
    reader.limits(image_crate_limits(limits));
    let decoder = reader.into_decoder().map_err(decode_error)?;
    let (width, height) = decoder.dimensions();
    limits.check(width, height)?;
    // What `ImageReader::decode` checks before decoding (`from_decoder` does not).
    let needed = decoder.total_bytes();
    if needed > limits.max_alloc_bytes() {
        return Err(ImageReadError::Decode {
            message: format!(
                "{width}x{height} needs {needed} bytes decoded, over the decoder's memory \
                 limit of {} bytes",
                limits.max_alloc_bytes()
            ),
        });
    }
    DynamicImage::from_decoder(decoder).map_err(decode_error)
}

/// Grey from a decoded image: grey kept as is, colour weighted as `COLOR_BGR2GRAY`.
fn to_gray(img: DynamicImage) -> GrayImage {
    match img {
        DynamicImage::ImageLuma8(g) => g,
        other => gray_from_rgb(&other.to_rgb8()),
    }
}

/// A JPEG's luma channel, or `None` when its colour space has no luma channel to take (CMYK,
/// YCCK, RGB-coded: those go through the `image` crate's colour decode).
fn jpeg_luma(bytes: &[u8], limits: &ImageLimits) -> Result<Option<GrayImage>, ImageReadError> {
    let decode_error = |e: zune_jpeg::errors::DecodeErrors| ImageReadError::Decode {
        message: one_line(&format!("Format error decoding Jpeg: {e}")),
    };
    // Lenient as the `image` crate's JPEG decoder (which decodes the colour images).
    let options = DecoderOptions::default()
        .set_strict_mode(false)
        .set_max_width(usize::from(u16::MAX))
        .set_max_height(usize::from(u16::MAX))
        .jpeg_set_out_colorspace(ColorSpace::Luma);
    let mut decoder = zune_jpeg::JpegDecoder::new_with_options(ZCursor::new(bytes), options);
    decoder.decode_headers().map_err(decode_error)?;
    let Some((width, height)) = decoder.dimensions() else {
        return Err(ImageReadError::Decode {
            message: "JPEG without a frame header".into(),
        });
    };
    let (width, height) = (width as u32, height as u32);
    if width > MAX_IMAGE_SIDE_PX || height > MAX_IMAGE_SIDE_PX {
        return Err(ImageReadError::TooLarge {
            width,
            height,
            max_side_px: MAX_IMAGE_SIDE_PX,
        });
    }
    limits.check(width, height)?;
    if !matches!(
        decoder.input_colorspace(),
        Some(ColorSpace::YCbCr | ColorSpace::Luma)
    ) {
        return Ok(None);
    }
    let pixels = decoder.decode().map_err(decode_error)?;
    GrayImage::from_raw(width, height, pixels)
        .map(Some)
        .ok_or_else(|| ImageReadError::Decode {
            message: format!("JPEG decoder gave the wrong number of pixels for {width}x{height}"),
        })
}

/// Decodes an image held in memory as grey, as OpenCV's `imdecode(IMREAD_GRAYSCALE)`: a
/// JPEG's luma channel, or the decoded image with colour weighted as `COLOR_BGR2GRAY`. The
/// format is guessed from the content.
///
/// The default pixel budget applies ([`decode_gray_with`] takes another).
///
/// # Errors
/// [`ImageReadError::TooLarge`] beyond [`MAX_IMAGE_SIDE_PX`],
/// [`ImageReadError::TooManyPixels`] beyond the pixel budget, [`ImageReadError::Decode`] for
/// data the decoders refuse.
pub fn decode_gray(bytes: &[u8]) -> Result<GrayImage, ImageReadError> {
    decode_gray_with(bytes, &ImageLimits::default())
}

/// [`decode_gray`] with the given limits.
///
/// # Errors
/// As [`decode_gray`].
pub fn decode_gray_with(bytes: &[u8], limits: &ImageLimits) -> Result<GrayImage, ImageReadError> {
    if bytes.starts_with(&JPEG_MAGIC) {
        if let Some(gray) = jpeg_luma(bytes, limits)? {
            return Ok(gray);
        }
    }
    decode_with(bytes, limits).map(to_gray)
}

/// Decodes an image held in memory, keeping its colour (format guessed from the content),
/// with the default pixel budget.
///
/// # Errors
/// As [`decode_gray`].
pub fn decode(bytes: &[u8]) -> Result<DynamicImage, ImageReadError> {
    decode_with(bytes, &ImageLimits::default())
}

/// [`decode`] with the given limits.
///
/// # Errors
/// As [`decode_gray`].
pub fn decode_with(bytes: &[u8], limits: &ImageLimits) -> Result<DynamicImage, ImageReadError> {
    decode_reader(std::io::Cursor::new(bytes), limits)
}

/// Opens and decodes an image file, keeping its colour (format guessed from the content, not
/// the extension), with the decoder limits and the default pixel budget.
///
/// # Errors
/// [`ImageReadError::Open`], [`ImageReadError::Read`], or as [`decode_gray`].
pub fn open(path: &Path) -> Result<DynamicImage, ImageReadError> {
    open_with(path, &ImageLimits::default())
}

/// [`open`] with the given limits.
///
/// # Errors
/// As [`open`].
pub fn open_with(path: &Path, limits: &ImageLimits) -> Result<DynamicImage, ImageReadError> {
    let file = std::fs::File::open(path).map_err(|reason| ImageReadError::Open { reason })?;
    decode_reader(BufReader::new(file), limits)
}

/// Opens and decodes an image file as grey (see [`decode_gray`]), with the decoder limits and
/// the default pixel budget. Only a JPEG is read whole into memory (at most
/// [`MAX_DECODE_ALLOC_BYTES`]); other formats are decoded as they are read.
///
/// # Errors
/// [`ImageReadError::Open`], [`ImageReadError::Read`], [`ImageReadError::FileTooLarge`], or
/// as [`decode_gray`].
pub fn open_gray(path: &Path) -> Result<GrayImage, ImageReadError> {
    open_gray_with(path, &ImageLimits::default())
}

/// [`open_gray`] with the given limits.
///
/// # Errors
/// As [`open_gray`].
pub fn open_gray_with(path: &Path, limits: &ImageLimits) -> Result<GrayImage, ImageReadError> {
    let file = std::fs::File::open(path).map_err(|reason| ImageReadError::Open { reason })?;
    let mut reader = BufReader::new(file);
    let read_error = |reason| ImageReadError::Read { reason };
    if !reader
        .fill_buf()
        .map_err(read_error)?
        .starts_with(&JPEG_MAGIC)
    {
        return decode_reader(reader, limits).map(to_gray);
    }
    let mut bytes = Vec::new();
    reader
        .take(MAX_DECODE_ALLOC_BYTES + 1)
        .read_to_end(&mut bytes)
        .map_err(read_error)?;
    if bytes.len() as u64 > MAX_DECODE_ALLOC_BYTES {
        return Err(ImageReadError::FileTooLarge {
            limit_bytes: MAX_DECODE_ALLOC_BYTES,
        });
    }
    decode_gray_with(&bytes, limits)
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::codecs::jpeg::JpegEncoder;
    use image::{ImageEncoder, Rgb, RgbImage};

    fn jpeg(img: &RgbImage) -> Vec<u8> {
        let mut out = Vec::new();
        JpegEncoder::new_with_quality(&mut out, 95)
            .write_image(
                img.as_raw(),
                img.width(),
                img.height(),
                image::ColorType::Rgb8.into(),
            )
            .unwrap();
        out
    }

    fn gradient() -> RgbImage {
        RgbImage::from_fn(40, 24, |x, y| {
            Rgb([(x * 6) as u8, (y * 10) as u8, (255 - x * 3) as u8])
        })
    }

    #[test]
    fn jpeg_luma_is_close_to_the_weighted_colour() {
        let bytes = jpeg(&gradient());
        let luma = decode_gray(&bytes).unwrap();
        let weighted = gray_from_rgb(&decode(&bytes).unwrap().to_rgb8());
        assert_eq!(luma.dimensions(), (40, 24));
        // Y is what the encoder stored; the weighted colour went through chroma upsampling
        // and rounding to 8 bits per channel, a few levels at most.
        for (a, b) in luma.pixels().zip(weighted.pixels()) {
            assert!(
                (i32::from(a[0]) - i32::from(b[0])).abs() <= 3,
                "{a:?} {b:?}"
            );
        }
    }

    #[test]
    fn png_colour_is_weighted_as_bgr2gray() {
        let img = gradient();
        let mut png = Vec::new();
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(img.as_raw(), 40, 24, image::ColorType::Rgb8.into())
            .unwrap();
        assert_eq!(decode_gray(&png).unwrap(), gray_from_rgb(&img));
    }

    #[test]
    fn grey_jpeg_file_decodes_to_its_pixels() {
        let grey = GrayImage::from_fn(33, 17, |x, y| image::Luma([((x + y) * 7) as u8]));
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("g.jpg");
        grey.save(&path).unwrap();
        let ours = open_gray(&path).unwrap();
        let theirs = image::open(&path).unwrap().to_luma8();
        assert_eq!(ours, theirs);
    }

    #[test]
    fn huge_jpeg_header_is_refused_by_the_side_limit() {
        let mut bytes = jpeg(&gradient());
        let sof = bytes
            .windows(2)
            .position(|w| w == [0xFF, 0xC0])
            .expect("baseline SOF");
        bytes[sof + 5..sof + 7].copy_from_slice(&60000u16.to_be_bytes());
        bytes[sof + 7..sof + 9].copy_from_slice(&50000u16.to_be_bytes());
        let err = decode_gray(&bytes).unwrap_err();
        assert!(
            matches!(
                err,
                ImageReadError::TooLarge {
                    width: 50000,
                    height: 60000,
                    ..
                }
            ),
            "{err}"
        );
        assert!(err.to_string().contains("limit"), "{err}");
    }

    #[test]
    fn the_pixel_budget_is_checked_from_the_header_for_png_and_jpeg() {
        let grey = GrayImage::from_fn(100, 60, |x, y| image::Luma([(x ^ y) as u8]));
        let mut png = Vec::new();
        image::codecs::png::PngEncoder::new(&mut png)
            .write_image(grey.as_raw(), 100, 60, image::ColorType::L8.into())
            .unwrap();
        let jpg = jpeg(&RgbImage::from_fn(100, 60, |x, _| Rgb([x as u8, 9, 200])));
        for bytes in [&png, &jpg] {
            let tight = ImageLimits::with_max_pixels(5999);
            let err = decode_gray_with(bytes, &tight).unwrap_err();
            assert!(
                matches!(
                    err,
                    ImageReadError::TooManyPixels {
                        width: 100,
                        height: 60,
                        max_pixels: 5999
                    }
                ),
                "{err}"
            );
            let message = err.to_string();
            assert!(message.contains("100x60 is 0.0 megapixels"), "{message}");
            assert!(message.contains("limit of 0.0 megapixels"), "{message}");
            assert!(message.contains("--max-pixels 6000"), "{message}");
            assert!(decode_with(bytes, &tight).is_err());
            let exact = ImageLimits::with_max_pixels(6000);
            assert_eq!(
                decode_gray_with(bytes, &exact).unwrap().dimensions(),
                (100, 60)
            );
            assert_eq!(decode_with(bytes, &exact).unwrap().width(), 100);
        }
        assert_eq!(ImageLimits::default().max_pixels, DEFAULT_MAX_PIXELS);
    }

    #[test]
    fn bad_data_and_missing_files_are_one_line_errors() {
        let err = decode_gray(b"not an image\n").unwrap_err();
        assert!(err.to_string().starts_with("not a readable image"), "{err}");
        let err = decode_gray(&[0xFF, 0xD8, 0xFF, 0xE0, 0, 2]).unwrap_err();
        assert!(!err.to_string().contains('\n'), "{err}");
        let err = open_gray(Path::new("/nonexistent/x.jpg")).unwrap_err();
        assert!(err.to_string().starts_with("cannot open"), "{err}");
        let dir = tempfile::tempdir().unwrap();
        let err = open_gray(dir.path()).unwrap_err();
        assert!(err.to_string().starts_with("cannot read"), "{err}");
    }
}
