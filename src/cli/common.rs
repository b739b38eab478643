//! Helpers shared by the subcommands: image loading (through `overcam::image_io`), per-input
//! error reports and exit codes.

use anyhow::Context;
use image::{DynamicImage, GrayImage};
use overcam::aruco::Dictionary;
use overcam::pose::MarkerLengths;
use std::path::Path;
use std::process::ExitCode;

/// Most worker threads `--threads` accepts: beyond the cores of any machine overcam runs on.
/// Every thread costs a stack and start-up time (5000 threads took 35 s on one small image).
pub const MAX_THREADS: u64 = 256;

/// Value parser of `--threads`: 1 to [`MAX_THREADS`].
pub fn threads_parser() -> clap::builder::RangedU64ValueParser<usize> {
    clap::builder::RangedU64ValueParser::new().range(1..=MAX_THREADS)
}

/// A value parser for a number in `[min, max]` (so finite); the message gives the range and
/// `unit`, and clap adds the option's name. Checked when the arguments are parsed, before any
/// work: a value out of range is exit code 2, never a panic or a hang deep inside (an `--fps`
/// of 1e-20 made a frame period that no `Duration` holds).
pub fn number_in(
    min: f64,
    max: f64,
    unit: &'static str,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |text: &str| {
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| format!("'{text}' is not a number"))?;
        if (min..=max).contains(&v) {
            Ok(v)
        } else {
            Err(format!("the value is outside [{min}, {max}] ({unit})"))
        }
    }
}

/// Shortest and longest marker side `--marker-length` takes, metres (0.1 mm to 100 m).
pub const MARKER_LENGTH_RANGE_M: (f64, f64) = (1e-4, 100.0);

/// Value parser of one `--marker-length METRES|ID=METRES`: the syntax of
/// [`MarkerLengths::parse`] and a side within [`MARKER_LENGTH_RANGE_M`]; the text is kept for
/// [`MarkerLengths::parse`] to combine the repeats.
pub fn marker_length_spec(text: &str) -> Result<String, String> {
    let parsed = MarkerLengths::parse(&[text]).map_err(|e| e.to_string())?;
    let (min, max) = MARKER_LENGTH_RANGE_M;
    if let Some(v) = parsed
        .all
        .iter()
        .chain(parsed.per_id.values())
        .find(|v| !(min..=max).contains(*v))
    {
        return Err(format!("side {v:e} m is outside [{min}, {max}] (metres)"));
    }
    Ok(text.to_string())
}

/// Sizes rayon's global pool from `--threads` (all cores when not given; the range is
/// checked by [`threads_parser`]).
///
/// # Errors
/// A pool that cannot start.
pub fn thread_pool(threads: Option<usize>) -> anyhow::Result<()> {
    if let Some(n) = threads {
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

/// The error and its causes on one line, `outer: cause: ...`, leaving out a cause whose text
/// the line already holds. Several library errors quote their source in their own message
/// (`"{path}: {source}"`) and also return it as `source()`, so `{:#}` would print it twice
/// ("x.yaml: Permission denied (os error 13): Permission denied (os error 13)").
pub fn error_text(err: &anyhow::Error) -> String {
    let mut text = String::new();
    for cause in err.chain() {
        let part = cause.to_string();
        if text.is_empty() {
            text = part;
        } else if !part.is_empty() && !text.contains(&part) {
            text.push_str(": ");
            text.push_str(&part);
        }
    }
    text
}

/// Collects per-input failures so that one bad input is reported and the rest still run.
#[derive(Debug, Default)]
pub struct Failures {
    count: usize,
}

impl Failures {
    /// Reports one failed input on stderr, naming it.
    pub fn report(&mut self, input: &Path, message: &str) {
        eprintln!("overcam: {}: {message}", input.display());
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
            let message = error_text(&err);
            self.report(input, &message);
            overcam::path_json::with(serde_json::json!({ "error": message }), "image", input)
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

/// The `--dict` argument: a predefined name or a dictionary file ([`Dictionary::load`]); a
/// path that is not UTF-8 can only be a file.
pub fn load_dictionary(arg: &std::ffi::OsStr) -> anyhow::Result<Dictionary> {
    Ok(match arg.to_str() {
        Some(name_or_path) => Dictionary::load(name_or_path)?,
        None => Dictionary::load_file(Path::new(arg))?,
    })
}

/// Opens and decodes an image, keeping its colour ([`overcam::image_io::open`]: decoder
/// limits, format guessed from the content, one-line errors).
pub fn open_image(path: &Path) -> anyhow::Result<DynamicImage> {
    Ok(overcam::image_io::open(path)?)
}

/// Opens and decodes an image as grey, as OpenCV's `imread(IMREAD_GRAYSCALE)`
/// ([`overcam::image_io::open_gray`]: a JPEG's luma channel, decoder limits).
pub fn open_gray(path: &Path) -> anyhow::Result<GrayImage> {
    Ok(overcam::image_io::open_gray(path)?)
}
