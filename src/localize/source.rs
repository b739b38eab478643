//! Frame sources for the tracker: a folder or glob of images and (cargo feature `camera`) a
//! webcam through nokhwa. Any other source implements [`FrameSource`] (the synthetic arena of
//! `overcam-sim` does).
//!
//! A source hands out grey frames one at a time. It may fail and later succeed (a camera
//! unplugged and plugged back in): the tracker retries a failing source with exponential
//! backoff, so sources need no retry logic of their own, only the ability to reopen.

use super::Pose2;
use image::GrayImage;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};
use thiserror::Error;

/// One captured frame.
#[derive(Debug, Clone)]
pub struct Frame {
    /// Frame number in the source (from 0; skipped inputs keep their number).
    pub index: u64,
    /// When the frame was captured (read, rendered or grabbed).
    pub captured_at: Instant,
    /// The source's time of the frame, seconds since its start (the arena's simulated time
    /// for the synthetic source, wall time since the first frame otherwise).
    pub t_s: f64,
    /// The grey image.
    pub image: GrayImage,
    /// The file the frame was read from (image sources).
    pub path: Option<PathBuf>,
    /// True world poses of the robots (synthetic source): `(marker id, pose)`.
    pub truth: Option<Vec<(u32, Pose2)>>,
}

/// Why a source gave no frame.
#[derive(Debug, Error)]
pub enum SourceError {
    /// One input could not be used; the source carries on with the next one.
    #[error("{}: {reason}", path.display())]
    Skipped {
        /// The input.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// The device failed (camera unplugged, read error); it may come back, so the tracker
    /// retries.
    #[error("camera: {reason}")]
    Device {
        /// What went wrong.
        reason: String,
    },
    /// The source cannot go on (bad configuration); retrying would not help.
    #[error("{reason}")]
    Fatal {
        /// What went wrong.
        reason: String,
    },
    /// A failure of another kind of source, with its own error (the synthetic arena of
    /// `overcam-sim` could not render a frame); retrying would not help.
    #[error(transparent)]
    Other(Box<dyn std::error::Error + Send + Sync + 'static>),
}

impl SourceError {
    /// True when the tracker should retry the source after a pause.
    pub fn is_retryable(&self) -> bool {
        matches!(self, SourceError::Device { .. })
    }
}

/// Something that produces frames.
pub trait FrameSource {
    /// The next frame; `Ok(None)` at the end of the source.
    ///
    /// # Errors
    /// See [`SourceError`]: a [`SourceError::Skipped`] input is reported and the next call
    /// goes on; a [`SourceError::Device`] error may clear on a later call.
    fn next_frame(&mut self) -> Result<Option<Frame>, SourceError>;

    /// True when every frame must be processed, none dropped (recorded inputs that are not
    /// real time). Live sources return false: the tracker then keeps only the newest frame.
    fn every_frame(&self) -> bool {
        false
    }
}

impl<S: FrameSource + ?Sized> FrameSource for Box<S> {
    fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
        (**self).next_frame()
    }
    fn every_frame(&self) -> bool {
        (**self).every_frame()
    }
}

/// Paces frames at a fixed rate: frame `n` is released no earlier than `start + n / fps`.
#[derive(Debug, Clone)]
pub struct Pacer {
    period: Option<Duration>,
    start: Option<Instant>,
}

/// Slowest pace a [`Pacer`] keeps, frames per second (one frame in about 11.6 days): a slower
/// rate is paced at this one, so that no frame period or due time overflows a `Duration` or an
/// `Instant` (`1e-20` made a period that no `Duration` holds, a panic).
pub const MIN_PACED_FPS: f64 = 1e-6;

impl Pacer {
    /// A pacer at `fps` frames per second (at least [`MIN_PACED_FPS`]), or unpaced (as fast
    /// as possible) for `None` or a non-positive or non-finite rate.
    pub fn new(fps: Option<f64>) -> Self {
        let period = fps
            .filter(|f| f.is_finite() && *f > 0.0)
            .map(|f| Duration::from_secs_f64(1.0 / f.max(MIN_PACED_FPS)));
        Self {
            period,
            start: None,
        }
    }

    /// True when frames are paced.
    pub fn is_paced(&self) -> bool {
        self.period.is_some()
    }

    /// Sleeps until frame `n` is due (the first call starts the clock).
    pub fn wait(&mut self, n: u64) {
        let Some(period) = self.period else { return };
        let start = *self.start.get_or_insert_with(Instant::now);
        // Checked: frame n of a slow pace can lie beyond what an Instant holds; it is then
        // released one period from now, never by a panic.
        let due = Duration::try_from_secs_f64(period.as_secs_f64() * n as f64)
            .ok()
            .and_then(|offset| start.checked_add(offset));
        let now = Instant::now();
        match due {
            Some(due) if due > now => std::thread::sleep(due - now),
            Some(_) => {}
            None => std::thread::sleep(period),
        }
    }
}

/// File extensions a folder source reads (lower case).
pub const IMAGE_EXTENSIONS: &[&str] = &["png", "jpg", "jpeg", "bmp", "pgm", "ppm", "tif", "tiff"];

/// Images from a folder, a glob (`frames/*.png`; wildcards `*` and `?` in the file name
/// only) or a single file, in natural name order (`f2` before `f10`). Every frame is
/// processed. Unreadable files (a dangling link among them, and images beyond the pixel
/// budget, see [`ImageFolder::with_limits`]) are skipped with
/// [`SourceError::Skipped`] and counted. Entries that are not frames at all (subfolders,
/// which are not searched, devices, pipes) are left out and listed by [`ImageFolder::ignored`],
/// so that the caller can say so.
#[derive(Debug)]
pub struct ImageFolder {
    files: Vec<PathBuf>,
    ignored: Vec<(PathBuf, String)>,
    next: usize,
    pacer: Pacer,
    started: Option<Instant>,
    skipped: usize,
    limits: crate::image_io::ImageLimits,
}

impl ImageFolder {
    /// The images of `spec` (folder, glob or file), paced at `fps` (or as fast as possible).
    ///
    /// # Errors
    /// [`SourceError::Fatal`] when the folder cannot be listed or nothing matches.
    pub fn open(spec: &Path, fps: Option<f64>) -> Result<Self, SourceError> {
        let (files, ignored) = list_images(spec)?;
        if files.is_empty() {
            return Err(SourceError::Fatal {
                reason: format!("no images in {}", spec.display()),
            });
        }
        Ok(Self {
            ignored,
            ..Self::from_files(files, fps)
        })
    }

    /// A source over exactly these files, in this order.
    pub fn from_files(files: Vec<PathBuf>, fps: Option<f64>) -> Self {
        Self {
            files,
            ignored: Vec::new(),
            next: 0,
            pacer: Pacer::new(fps),
            started: None,
            skipped: 0,
            limits: crate::image_io::ImageLimits::default(),
        }
    }

    /// The same source decoding with `limits` (the pixel budget of each image; by default
    /// [`crate::image_io::DEFAULT_MAX_PIXELS`]).
    pub fn with_limits(mut self, limits: crate::image_io::ImageLimits) -> Self {
        self.limits = limits;
        self
    }

    /// The files, in the order they are read.
    pub fn files(&self) -> &[PathBuf] {
        &self.files
    }

    /// The entries of the folder (or matches of the glob) left out as not frames, with the
    /// reason: subfolders, devices, pipes, entries that could not be listed.
    pub fn ignored(&self) -> &[(PathBuf, String)] {
        &self.ignored
    }

    /// How many files could not be read so far.
    pub fn skipped(&self) -> usize {
        self.skipped
    }
}

impl FrameSource for ImageFolder {
    fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
        let Some(path) = self.files.get(self.next).cloned() else {
            return Ok(None);
        };
        let index = self.next as u64;
        self.next += 1;
        self.pacer.wait(index);
        match read_gray(&path, &self.limits) {
            Ok(image) => {
                let captured_at = Instant::now();
                let start = *self.started.get_or_insert(captured_at);
                Ok(Some(Frame {
                    index,
                    captured_at,
                    t_s: (captured_at - start).as_secs_f64(),
                    image,
                    path: Some(path),
                    truth: None,
                }))
            }
            Err(reason) => {
                self.skipped += 1;
                Err(SourceError::Skipped { path, reason })
            }
        }
    }

    fn every_frame(&self) -> bool {
        true
    }
}

/// Reads an image file as grey ([`crate::image_io::open_gray_with`]: a JPEG's luma channel as
/// OpenCV's `imread(IMREAD_GRAYSCALE)`, decoder limits), the error as one line.
fn read_gray(path: &Path, limits: &crate::image_io::ImageLimits) -> Result<GrayImage, String> {
    crate::image_io::open_gray_with(path, limits).map_err(|e| e.to_string())
}

fn has_wildcard(s: &str) -> bool {
    s.contains(['*', '?'])
}

/// The files of a folder (image extensions only), a glob or a single file, natural order, and
/// the entries left out as not frames, with the reason. A dangling link with an image's name
/// is kept, so that reading it fails and it is reported; a subfolder is left out (not
/// searched), and so is anything else that is not a regular file (a pipe would block).
#[allow(clippy::type_complexity)]
fn list_images(spec: &Path) -> Result<(Vec<PathBuf>, Vec<(PathBuf, String)>), SourceError> {
    let fatal = |reason: String| SourceError::Fatal { reason };
    let name = spec
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let (dir, pattern) = if has_wildcard(&name) {
        let parent = spec.parent().filter(|p| !p.as_os_str().is_empty());
        let dir = parent.unwrap_or(Path::new(".")).to_path_buf();
        if has_wildcard(&dir.to_string_lossy()) {
            return Err(fatal(format!(
                "{}: wildcards are only supported in the file name",
                spec.display()
            )));
        }
        (dir, spec.file_name().map(|n| n.as_encoded_bytes().to_vec()))
    } else if spec.is_dir() {
        (spec.to_path_buf(), None)
    } else if spec.is_file() {
        return Ok((vec![spec.to_path_buf()], Vec::new()));
    } else {
        return Err(fatal(format!("{}: no such file or folder", spec.display())));
    };
    let entries = std::fs::read_dir(&dir)
        .map_err(|e| fatal(format!("cannot list {}: {e}", dir.display())))?;
    let wanted = |p: &Path| {
        let file = p.file_name().unwrap_or_default();
        match &pattern {
            // Bytes of the name, so that a name that is not UTF-8 matches as it is.
            Some(pat) => glob_match(pat, file.as_encoded_bytes()),
            None => p
                .extension()
                .map(|e| e.to_string_lossy().to_ascii_lowercase())
                .is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.as_str())),
        }
    };
    let (mut files, mut ignored) = (Vec::new(), Vec::new());
    for entry in entries {
        let p = match entry {
            Ok(e) => e.path(),
            Err(e) => {
                ignored.push((dir.clone(), format!("an entry could not be listed: {e}")));
                continue;
            }
        };
        match std::fs::metadata(&p) {
            Ok(m) if m.is_dir() => {
                // Every subfolder in a folder listing (frames there are not read), a
                // matching one for a glob.
                if pattern.is_none() || wanted(&p) {
                    let reason = "skipped: a folder (--images does not look into subfolders)";
                    ignored.push((p, reason.to_string()));
                }
            }
            Ok(m) if m.is_file() => {
                if wanted(&p) {
                    files.push(p);
                }
            }
            Ok(_) => {
                if wanted(&p) {
                    let reason = "skipped: not a regular file (a device, pipe or socket)";
                    ignored.push((p, reason.to_string()));
                }
            }
            // A dangling link (or an entry gone since the listing): kept, so that reading it
            // fails and says why.
            Err(_) => {
                if wanted(&p) {
                    files.push(p);
                }
            }
        }
    }
    files.sort_by(|a, b| natural_cmp(&a.to_string_lossy(), &b.to_string_lossy()));
    ignored.sort_by(|a, b| natural_cmp(&a.0.to_string_lossy(), &b.0.to_string_lossy()));
    Ok((files, ignored))
}

/// Shell-style match of `*` (any run) and `?` (one byte).
fn glob_match(pat: &[u8], s: &[u8]) -> bool {
    let (mut p, mut i) = (0, 0);
    let mut star: Option<(usize, usize)> = None;
    while i < s.len() {
        if p < pat.len() && (pat[p] == b'?' || pat[p] == s[i]) {
            p += 1;
            i += 1;
        } else if p < pat.len() && pat[p] == b'*' {
            star = Some((p, i));
            p += 1;
        } else if let Some((sp, si)) = star {
            p = sp + 1;
            i = si + 1;
            star = Some((sp, si + 1));
        } else {
            return false;
        }
    }
    pat[p..].iter().all(|&c| c == b'*')
}

/// Compares names with runs of digits as numbers (`f2` < `f10`).
fn natural_cmp(a: &str, b: &str) -> std::cmp::Ordering {
    use std::cmp::Ordering;
    let (a, b) = (a.as_bytes(), b.as_bytes());
    let (mut i, mut j) = (0, 0);
    while i < a.len() && j < b.len() {
        if a[i].is_ascii_digit() && b[j].is_ascii_digit() {
            let si = i;
            while i < a.len() && a[i].is_ascii_digit() {
                i += 1;
            }
            let sj = j;
            while j < b.len() && b[j].is_ascii_digit() {
                j += 1;
            }
            let na = std::str::from_utf8(&a[si..i])
                .unwrap_or("")
                .trim_start_matches('0');
            let nb = std::str::from_utf8(&b[sj..j])
                .unwrap_or("")
                .trim_start_matches('0');
            let ord = na.len().cmp(&nb.len()).then_with(|| na.cmp(nb));
            if ord != Ordering::Equal {
                return ord;
            }
        } else {
            if a[i] != b[j] {
                return a[i].cmp(&b[j]);
            }
            i += 1;
            j += 1;
        }
    }
    (a.len() - i).cmp(&(b.len() - j))
}

#[cfg(feature = "camera")]
pub use webcam::{PixelFormat, Webcam, WebcamConfig};

#[cfg(feature = "camera")]
mod webcam {
    use super::{Frame, FrameSource, SourceError};
    use image::GrayImage;
    use nokhwa::pixel_format::LumaFormat;
    use nokhwa::utils::{
        CameraFormat, CameraIndex, FrameFormat, RequestedFormat, RequestedFormatType, Resolution,
    };
    use nokhwa::Camera;
    use std::time::Instant;

    /// The pixel format asked of the camera.
    #[derive(Debug, Clone, Copy, PartialEq, Eq)]
    pub enum PixelFormat {
        /// Motion JPEG (decoded to luma by [`crate::image_io::decode_gray`]: nokhwa's MJPEG decoder is C).
        Mjpeg,
        /// YUYV 4:2:2 (decoded with nokhwa's decoder).
        Yuyv,
    }

    /// How to open a webcam.
    #[derive(Debug, Clone, Copy, PartialEq)]
    pub struct WebcamConfig {
        /// Camera index (as `overcam cameras` lists them).
        pub index: u32,
        /// Requested resolution (pixels), or the camera's highest.
        pub resolution: Option<(u32, u32)>,
        /// Requested frame rate, frames per second.
        pub fps: Option<u32>,
        /// Requested pixel format, or whichever the camera offers.
        pub format: Option<PixelFormat>,
    }

    /// A webcam through nokhwa. Opened on the first frame (in the capture thread; nokhwa's
    /// camera is not `Send`) and reopened on the next call after a read error.
    pub struct Webcam {
        config: WebcamConfig,
        camera: Option<Camera>,
        next: u64,
        started: Option<Instant>,
    }

    impl std::fmt::Debug for Webcam {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.debug_struct("Webcam")
                .field("config", &self.config)
                .field("open", &self.camera.is_some())
                .field("next", &self.next)
                .finish()
        }
    }

    impl Webcam {
        /// A webcam source (nothing is opened yet).
        pub fn new(config: WebcamConfig) -> Self {
            Self {
                config,
                camera: None,
                next: 0,
                started: None,
            }
        }

        /// Opens the camera now; a failure is fatal ([`SourceError::Fatal`]): for a camera
        /// that must be there at start. Later read errors are retryable.
        ///
        /// # Errors
        /// The camera cannot be opened.
        pub fn connect(&mut self) -> Result<(), SourceError> {
            if self.camera.is_none() {
                let camera = self.open().map_err(|e| SourceError::Fatal {
                    reason: e.to_string(),
                })?;
                self.camera = Some(camera);
            }
            Ok(())
        }

        fn open(&self) -> Result<Camera, SourceError> {
            let device = |e: nokhwa::NokhwaError| SourceError::Device {
                reason: format!("camera {}: {e}", self.config.index),
            };
            let fourcc = match self.config.format {
                Some(PixelFormat::Mjpeg) => FrameFormat::MJPEG,
                Some(PixelFormat::Yuyv) => FrameFormat::YUYV,
                None => FrameFormat::MJPEG,
            };
            let requested = match (self.config.resolution, self.config.fps) {
                (Some((w, h)), fps) => RequestedFormatType::Closest(CameraFormat::new(
                    Resolution::new(w, h),
                    fourcc,
                    fps.unwrap_or(30),
                )),
                (None, Some(fps)) => RequestedFormatType::HighestFrameRate(fps),
                (None, None) => RequestedFormatType::AbsoluteHighestResolution,
            };
            const ANY: &[FrameFormat] = &[
                FrameFormat::MJPEG,
                FrameFormat::YUYV,
                FrameFormat::NV12,
                FrameFormat::GRAY,
                FrameFormat::RAWRGB,
                FrameFormat::RAWBGR,
            ];
            let allowed: &[FrameFormat] = match self.config.format {
                Some(PixelFormat::Mjpeg) => &[FrameFormat::MJPEG],
                Some(PixelFormat::Yuyv) => &[FrameFormat::YUYV],
                None => ANY,
            };
            let format = RequestedFormat::with_formats(requested, allowed);
            let mut camera =
                Camera::new(CameraIndex::Index(self.config.index), format).map_err(device)?;
            camera.open_stream().map_err(device)?;
            Ok(camera)
        }
    }

    fn decode(buffer: &nokhwa::Buffer) -> Result<GrayImage, String> {
        if buffer.source_frame_format() == FrameFormat::MJPEG {
            // With the decoder limits: the frame's header comes from the device.
            return crate::image_io::decode_gray(buffer.buffer())
                .map_err(|e| format!("bad MJPEG frame: {e}"));
        }
        buffer
            .decode_image::<LumaFormat>()
            .map_err(|e| format!("cannot decode frame: {e}"))
    }

    impl FrameSource for Webcam {
        fn next_frame(&mut self) -> Result<Option<Frame>, SourceError> {
            if self.camera.is_none() {
                self.camera = Some(self.open()?);
            }
            let Some(camera) = self.camera.as_mut() else {
                return Ok(None);
            };
            let buffer = match camera.frame() {
                Ok(b) => b,
                Err(e) => {
                    // Drop the camera: the next call reopens it.
                    self.camera = None;
                    return Err(SourceError::Device {
                        reason: format!("camera {} read failed: {e}", self.config.index),
                    });
                }
            };
            let captured_at = Instant::now();
            let index = self.next;
            self.next += 1;
            let image = decode(&buffer).map_err(|reason| SourceError::Device { reason })?;
            let start = *self.started.get_or_insert(captured_at);
            Ok(Some(Frame {
                index,
                captured_at,
                t_s: (captured_at - start).as_secs_f64(),
                image,
                path: None,
                truth: None,
            }))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn glob_matches_stars_and_question_marks() {
        assert!(glob_match(b"*.png", b"a.png"));
        assert!(glob_match(b"f??.png", b"f01.png"));
        assert!(!glob_match(b"f??.png", b"f1.png"));
        assert!(glob_match(b"*a*b*", b"xxaxxbxx"));
        assert!(!glob_match(b"*.png", b"a.jpg"));
        assert!(glob_match(b"*", b""));
    }

    #[test]
    fn natural_order_compares_numbers_by_value() {
        let mut names = vec!["f10.png", "f2.png", "f1.png", "f02b.png", "e.png"];
        names.sort_by(|a, b| natural_cmp(a, b));
        assert_eq!(names, ["e.png", "f1.png", "f2.png", "f02b.png", "f10.png"]);
    }

    #[test]
    fn folder_source_skips_unreadable_files_and_keeps_order() {
        let dir = tempfile::tempdir().unwrap();
        for (i, name) in ["f1.png", "f3.png", "f10.png"].iter().enumerate() {
            GrayImage::from_pixel(8, 6, image::Luma([i as u8 * 10]))
                .save(dir.path().join(name))
                .unwrap();
        }
        std::fs::write(dir.path().join("f2.png"), b"not a png").unwrap();
        std::fs::write(dir.path().join("notes.txt"), b"ignored").unwrap();
        let mut src = ImageFolder::open(dir.path(), None).unwrap();
        assert!(src.every_frame());
        let mut got = Vec::new();
        let mut skipped = Vec::new();
        loop {
            match src.next_frame() {
                Ok(Some(f)) => got.push((f.index, f.image.get_pixel(0, 0)[0])),
                Ok(None) => break,
                Err(SourceError::Skipped { path, .. }) => skipped.push(path),
                Err(e) => panic!("{e}"),
            }
        }
        assert_eq!(got, [(0, 0), (2, 10), (3, 20)]);
        assert_eq!(skipped, [dir.path().join("f2.png")]);
        assert_eq!(src.skipped(), 1);
        let globbed = ImageFolder::open(&dir.path().join("f1*.png"), None).unwrap();
        assert_eq!(
            globbed.files(),
            [dir.path().join("f1.png"), dir.path().join("f10.png")]
        );
        assert!(ImageFolder::open(&dir.path().join("none*.png"), None).is_err());
    }

    #[test]
    fn pacer_of_an_absurdly_slow_rate_does_not_panic() {
        // 1e-20 frames per second: a period no Duration holds (it panicked).
        let mut p = Pacer::new(Some(1e-20));
        assert!(p.is_paced());
        let t0 = Instant::now();
        p.wait(0);
        assert!(t0.elapsed() < Duration::from_secs(1));
    }

    #[test]
    fn pacer_releases_frames_at_the_rate() {
        let mut p = Pacer::new(Some(200.0));
        let t0 = Instant::now();
        for n in 0..5 {
            p.wait(n);
        }
        assert!(t0.elapsed() >= Duration::from_millis(19));
        assert!(!Pacer::new(None).is_paced() && !Pacer::new(Some(0.0)).is_paced());
    }
}
