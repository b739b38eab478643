//! Helpers shared by the subcommands: image loading (through `overcam::image_io`), per-input
//! error reports and exit codes, argument ranges, and output files.
//!
//! Outputs: a name ending in `/` is a folder, created when missing ([`output_folder`]);
//! outputs never replace an input nor each other ([`check_outputs`], files compared as
//! resolved paths, and on Unix by device and inode); every file is written through a
//! temporary file and a rename ([`write_output`], [`write_image`]).

use anyhow::{bail, Context};
use image::{DynamicImage, GrayImage};
use overcam::aruco::Dictionary;
use overcam::image_io::ImageLimits;
use overcam::pose::MarkerLengths;
use std::collections::HashMap;
use std::path::Path;
use std::process::ExitCode;

/// The pixel budget of every image this run decodes, from `--max-pixels` (the default budget
/// when not given); `main` passes it to each command that reads images.
///
/// # Errors
/// `--max-pixels 0`.
pub fn image_limits(max_pixels: Option<u64>) -> anyhow::Result<ImageLimits> {
    Ok(match max_pixels {
        Some(0) => anyhow::bail!("--max-pixels must be at least 1"),
        Some(n) => ImageLimits::with_max_pixels(n),
        None => ImageLimits::default(),
    })
}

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

/// True when `path` ends in a path separator: `out/` names a folder, never a file.
pub fn names_folder(path: &Path) -> bool {
    path.as_os_str()
        .as_encoded_bytes()
        .last()
        .is_some_and(|&b| std::path::is_separator(char::from(b)))
}

/// Makes sure the output folder `dir` (of option `option`) exists: an existing folder is used,
/// a name ending in `/` is created with its parents, a missing one without the slash is
/// refused (a typo should not create a folder), and so is a file.
pub fn output_folder(dir: &Path, option: &str) -> anyhow::Result<()> {
    if dir.is_dir() {
        return Ok(());
    }
    if dir.symlink_metadata().is_ok() {
        bail!(
            "{option} {}: not a folder (a file of that name exists)",
            dir.display()
        );
    }
    if names_folder(dir) {
        return std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create the {option} folder {}", dir.display()));
    }
    bail!(
        "{option} folder {} does not exist (create it first, or end it with / to have it \
         created)",
        dir.display()
    )
}

/// Makes sure the folder of the output file `file` (of option `option`) exists.
pub fn output_parent(file: &Path, option: &str) -> anyhow::Result<()> {
    let Some(parent) = file.parent().filter(|p| !p.as_os_str().is_empty()) else {
        return Ok(());
    };
    if parent.is_dir() {
        Ok(())
    } else if parent.symlink_metadata().is_ok() {
        bail!(
            "cannot write {} ({option}): {} is a file, not a folder",
            file.display(),
            parent.display()
        )
    } else {
        bail!(
            "cannot write {} ({option}): output folder {} does not exist",
            file.display(),
            parent.display()
        )
    }
}

/// What a path refers to, to compare files: the device and inode of an existing file on
/// Unix (hard links, symlinks, `a/../a`), else the resolved absolute path.
#[derive(Debug, Clone, PartialEq, Eq, Hash)]
enum FileId {
    #[cfg(unix)]
    Inode(u64, u64),
    Path(std::path::PathBuf),
}

fn file_id(path: &Path) -> FileId {
    #[cfg(unix)]
    if let Ok(meta) = std::fs::metadata(path) {
        use std::os::unix::fs::MetadataExt;
        return FileId::Inode(meta.dev(), meta.ino());
    }
    FileId::Path(resolved(path))
}

/// `path` made absolute with its links resolved, also when the file does not exist yet (its
/// folder is resolved instead).
fn resolved(path: &Path) -> std::path::PathBuf {
    if let Ok(p) = std::fs::canonicalize(path) {
        return p;
    }
    let absolute = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    match (absolute.parent(), absolute.file_name()) {
        (Some(dir), Some(name)) => std::fs::canonicalize(dir)
            .map(|d| d.join(name))
            .unwrap_or(absolute.clone()),
        _ => absolute,
    }
}

/// Refuses an output that is one of `inputs` (any file the command reads).
pub fn check_not_an_input(output: &Path, inputs: &[&Path]) -> anyhow::Result<()> {
    let id = file_id(output);
    if let Some(input) = inputs.iter().find(|i| file_id(i) == id) {
        bail!(
            "refusing to write {}: it is the input {} (outputs never replace inputs; choose \
             another output)",
            output.display(),
            input.display()
        );
    }
    Ok(())
}

/// Refuses a run whose outputs would replace one of `inputs` (every file the command reads)
/// or each other. `plan` pairs each output with the input it is made from; the same input
/// listed twice may give the same output (the same content twice).
pub fn check_outputs(inputs: &[&Path], plan: &[(&Path, &Path)]) -> anyhow::Result<()> {
    let mut seen: HashMap<FileId, (FileId, &Path)> = HashMap::new();
    for &(input, output) in plan {
        check_not_an_input(output, inputs)?;
        let (out_id, in_id) = (file_id(output), file_id(input));
        match seen.get(&out_id) {
            Some((other_id, other)) if *other_id != in_id => bail!(
                "{} and {} would both be written to {}: refusing to overwrite one with the \
                 other (rename one, or run them separately)",
                other.display(),
                input.display(),
                output.display()
            ),
            Some(_) => {}
            None => {
                seen.insert(out_id, (in_id, input));
            }
        }
    }
    Ok(())
}

/// Writes an output file atomically ([`overcam::output_file::write_atomically`]: a temporary
/// file and a rename, a device written directly), naming it in the error.
pub fn write_output(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    overcam::output_file::write_atomically(path, bytes)
        .with_context(|| format!("cannot write {}", path.display()))
}

/// OpenCV's `IMWRITE_JPEG_QUALITY` default.
pub const DEFAULT_JPEG_QUALITY: u8 = 95;

/// Encodes `img` in the format of `path`'s extension, in memory (so that an encoding error
/// touches no file), and writes it with [`write_output`]; JPEG at
/// [`DEFAULT_JPEG_QUALITY`].
pub fn write_image(img: &DynamicImage, path: &Path) -> anyhow::Result<()> {
    write_image_with(img, path, DEFAULT_JPEG_QUALITY)
}

/// [`write_image`] with a JPEG quality of 1 to 100. As OpenCV's `imwrite` defaults: JPEG
/// with 4:2:0 chroma subsampling (`jpeg-encoder`, AVX2 when the CPU has it), PNG at the
/// fastest compression (OpenCV's `IMWRITE_PNG_COMPRESSION` 1); any other extension through
/// the image crate.
pub fn write_image_with(img: &DynamicImage, path: &Path, jpeg_quality: u8) -> anyhow::Result<()> {
    let format = image::ImageFormat::from_path(path).map_err(|_| {
        anyhow::anyhow!(
            "cannot write {}: its extension names no image format (use .png or .jpg)",
            path.display()
        )
    })?;
    let context = || format!("cannot write {}", path.display());
    let mut bytes = Vec::new();
    match format {
        image::ImageFormat::Jpeg => {
            encode_jpeg(img, jpeg_quality, &mut bytes).with_context(context)?
        }
        image::ImageFormat::Png => {
            use image::codecs::png::{CompressionType, FilterType, PngEncoder};
            let encoder = PngEncoder::new_with_quality(
                &mut bytes,
                CompressionType::Fast,
                FilterType::Adaptive,
            );
            img.write_with_encoder(encoder).with_context(context)?;
        }
        _ => img
            .write_to(&mut std::io::Cursor::new(&mut bytes), format)
            .with_context(context)?,
    }
    write_output(path, &bytes)
}

fn encode_jpeg(img: &DynamicImage, quality: u8, out: &mut Vec<u8>) -> anyhow::Result<()> {
    use jpeg_encoder::{ColorType, Encoder, SamplingFactor};
    let too_large = || {
        anyhow::anyhow!(
            "{}x{} pixels is larger than JPEG allows (65535 a side): write .png",
            img.width(),
            img.height()
        )
    };
    let width = u16::try_from(img.width()).map_err(|_| too_large())?;
    let height = u16::try_from(img.height()).map_err(|_| too_large())?;
    let mut encoder = Encoder::new(out, quality.clamp(1, 100));
    encoder.set_sampling_factor(SamplingFactor::F_2_2);
    match img {
        DynamicImage::ImageLuma8(grey) => {
            encoder.encode(grey.as_raw(), width, height, ColorType::Luma)?
        }
        DynamicImage::ImageRgb8(rgb) => {
            encoder.encode(rgb.as_raw(), width, height, ColorType::Rgb)?
        }
        other => encoder.encode(other.to_rgb8().as_raw(), width, height, ColorType::Rgb)?,
    }
    Ok(())
}

/// The `--dict` argument: a predefined name or a dictionary file ([`Dictionary::load`]); a
/// path that is not UTF-8 can only be a file.
pub fn load_dictionary(arg: &std::ffi::OsStr) -> anyhow::Result<Dictionary> {
    Ok(match arg.to_str() {
        Some(name_or_path) => Dictionary::load(name_or_path)?,
        None => Dictionary::load_file(Path::new(arg))?,
    })
}

/// Opens and decodes an image, keeping its colour ([`overcam::image_io::open_with`]: decoder
/// limits and the run's pixel budget `limits`, format guessed from the content, one-line
/// errors).
pub fn open_image(path: &Path, limits: &ImageLimits) -> anyhow::Result<DynamicImage> {
    Ok(overcam::image_io::open_with(path, limits)?)
}

/// Opens and decodes an image as grey, as OpenCV's `imread(IMREAD_GRAYSCALE)`
/// ([`overcam::image_io::open_gray_with`]: a JPEG's luma channel, decoder limits, this run's
/// pixel budget `limits`).
pub fn open_gray(path: &Path, limits: &ImageLimits) -> anyhow::Result<GrayImage> {
    Ok(overcam::image_io::open_gray_with(path, limits)?)
}
