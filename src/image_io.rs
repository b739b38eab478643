//! Reading image files and frames, with decoder limits, as grey or as decoded (the one place
//! the commands, the frame sources and the webcam decode images).
//!
//! Grey follows OpenCV's `imread(IMREAD_GRAYSCALE)`: a JPEG is decoded straight to its luma
//! (Y) channel, as libjpeg does for `JCS_GRAYSCALE` output (no chroma IDCT, no upsampling, no
//! colour conversion, which is also the fast path); other formats are decoded and colour is
//! weighted as OpenCV's `COLOR_BGR2GRAY` ([`crate::aruco::gray_from_rgb`]). [`open`] and
//! [`decode`] keep the colour for the commands that need it (`detect` converts colour itself
//! as `cvtColor(BGR2GRAY)`, `undistort` writes colour).
//!
//! Every decode is bounded by [`MAX_IMAGE_SIDE_PX`] and [`MAX_DECODE_ALLOC_BYTES`], so a
//! forged header cannot make the decoder allocate gigabytes; errors are one line.

use crate::aruco::gray_from_rgb;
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
fn limits() -> image::Limits {
    let mut limits = image::Limits::default();
    limits.max_image_width = Some(MAX_IMAGE_SIDE_PX);
    limits.max_image_height = Some(MAX_IMAGE_SIDE_PX);
    limits.max_alloc = Some(MAX_DECODE_ALLOC_BYTES);
    limits
}

/// Decodes with the `image` crate (format from the content), limits applied.
fn decode_reader<R: BufRead + std::io::Seek>(reader: R) -> Result<DynamicImage, ImageReadError> {
    let mut reader = image::ImageReader::new(reader)
        .with_guessed_format()
        .map_err(|reason| ImageReadError::Read { reason })?;
    reader.limits(limits());
    reader.decode().map_err(|e| ImageReadError::Decode {
        message: one_line(&e.to_string()),
    })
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
fn jpeg_luma(bytes: &[u8]) -> Result<Option<GrayImage>, ImageReadError> {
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
/// # Errors
/// [`ImageReadError::TooLarge`] beyond [`MAX_IMAGE_SIDE_PX`], [`ImageReadError::Decode`]
/// for data the decoders refuse.
pub fn decode_gray(bytes: &[u8]) -> Result<GrayImage, ImageReadError> {
    if bytes.starts_with(&JPEG_MAGIC) {
        if let Some(gray) = jpeg_luma(bytes)? {
            return Ok(gray);
        }
    }
    decode(bytes).map(to_gray)
}

/// Decodes an image held in memory, keeping its colour (format guessed from the content).
///
/// # Errors
/// As [`decode_gray`].
pub fn decode(bytes: &[u8]) -> Result<DynamicImage, ImageReadError> {
    decode_reader(std::io::Cursor::new(bytes))
}

/// Opens and decodes an image file, keeping its colour (format guessed from the content, not
/// the extension), with the decoder limits.
///
/// # Errors
/// [`ImageReadError::Open`], [`ImageReadError::Read`], or as [`decode_gray`].
pub fn open(path: &Path) -> Result<DynamicImage, ImageReadError> {
    let file = std::fs::File::open(path).map_err(|reason| ImageReadError::Open { reason })?;
    decode_reader(BufReader::new(file))
}

/// Opens and decodes an image file as grey (see [`decode_gray`]), with the decoder limits.
/// Only a JPEG is read whole into memory (at most [`MAX_DECODE_ALLOC_BYTES`]); other formats
/// are decoded as they are read.
///
/// # Errors
/// [`ImageReadError::Open`], [`ImageReadError::Read`], [`ImageReadError::FileTooLarge`], or
/// as [`decode_gray`].
pub fn open_gray(path: &Path) -> Result<GrayImage, ImageReadError> {
    let file = std::fs::File::open(path).map_err(|reason| ImageReadError::Open { reason })?;
    let mut reader = BufReader::new(file);
    let read_error = |reason| ImageReadError::Read { reason };
    if !reader
        .fill_buf()
        .map_err(read_error)?
        .starts_with(&JPEG_MAGIC)
    {
        return decode_reader(reader).map(to_gray);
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
    decode_gray(&bytes)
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
