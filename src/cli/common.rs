//! Helpers shared by the subcommands: image loading (through `overcam::image_io`), per-input
//! error reports and exit codes.

use anyhow::Context;
use image::{DynamicImage, GrayImage};
use overcam::image_io::ImageLimits;
use std::path::Path;
use std::process::ExitCode;
use std::sync::OnceLock;

/// The image limits of this run (`--max-pixels`), set once by `main` before any command runs.
static IMAGE_LIMITS: OnceLock<ImageLimits> = OnceLock::new();

/// Sets the pixel budget of every image this run decodes from `--max-pixels` (the default
/// budget when not given).
///
/// # Errors
/// `--max-pixels 0`.
pub fn set_image_limits(max_pixels: Option<u64>) -> anyhow::Result<()> {
    let limits = match max_pixels {
        Some(0) => anyhow::bail!("--max-pixels must be at least 1"),
        Some(n) => ImageLimits::with_max_pixels(n),
        None => ImageLimits::default(),
    };
    let _ = IMAGE_LIMITS.set(limits);
    Ok(())
}

/// The image limits of this run (see [`set_image_limits`]).
pub fn image_limits() -> ImageLimits {
    IMAGE_LIMITS.get().copied().unwrap_or_default()
}

/// Sizes rayon's global pool from `--threads` (all cores when not given).
///
/// # Errors
/// `--threads 0`, or a pool that cannot start.
pub fn thread_pool(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
        anyhow::ensure!(n > 0, "--threads must be at least 1");
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build_global()
            .context("cannot start the thread pool")?;
    }
    Ok(())
}

/// True when the error chain contains a broken pipe (`overcam ... | head`), which is not a
/// failure.
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Collects per-input failures so that one bad input is reported and the rest still run.
#[derive(Debug, Default)]
pub struct Failures {
    count: usize,
}

impl Failures {
    /// Reports one failed input on stderr, naming it.
    pub fn report(&mut self, input: &Path, err: &dyn std::fmt::Display) {
        eprintln!("overcam: {}: {err:#}", input.display());
        self.count += 1;
    }

    /// The JSON line of one input: its result, or `{"image", "error"}` (reported on stderr)
    /// when it failed.
    pub fn json_line(
        &mut self,
        input: &Path,
        result: anyhow::Result<serde_json::Value>,
    ) -> serde_json::Value {
        result.unwrap_or_else(|err| {
            self.report(input, &err);
            serde_json::json!({ "image": input, "error": format!("{err:#}") })
        })
    }

    /// Exit code 1 if any input failed, else 0.
    pub fn exit_code(&self) -> ExitCode {
        if self.count == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        }
    }
}

/// Opens and decodes an image, keeping its colour ([`overcam::image_io::open_with`]: decoder
/// limits and this run's pixel budget, format guessed from the content, one-line errors).
pub fn open_image(path: &Path) -> anyhow::Result<DynamicImage> {
    Ok(overcam::image_io::open_with(path, &image_limits())?)
}

/// Opens and decodes an image as grey, as OpenCV's `imread(IMREAD_GRAYSCALE)`
/// ([`overcam::image_io::open_gray_with`]: a JPEG's luma channel, decoder limits, this run's
/// pixel budget).
pub fn open_gray(path: &Path) -> anyhow::Result<GrayImage> {
    Ok(overcam::image_io::open_gray_with(path, &image_limits())?)
}
