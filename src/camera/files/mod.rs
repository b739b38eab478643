//! Calibration files: OpenCV FileStorage YAML, ROS `camera_info` YAML, Kalibr camchain YAML
//! and overcam's JSON (read and write), and OpenCV FileStorage XML and JSON (read only), each
//! also gzip-compressed (`.yml.gz`, read by content; written for a name ending in `.gz`, as
//! `cv2.FileStorage` does).
//!
//! Every format carries the lens model ([`LensModel`]): the fisheye model's four coefficients
//! k1..k4 would otherwise read back as the standard model's k1 k2 p1 p2, a different camera.
//! OpenCV files mark it with `fisheye_model: 1` (as OpenCV's calibration tutorial writes it),
//! ROS files with `distortion_model: equidistant`, Kalibr with `distortion_model: equidistant`
//! and overcam's JSON with `"model": "fisheye"`; a file without a marker is the standard model.
//!
//! [`read_calibration`] detects the format (see [`detect_format`]); every reader checks the
//! values as strictly as [`CameraModel`] does and names the file, the field and the problem in
//! its [`CalibFileError`], with a "did you mean" hint for a misspelt field, and never with the
//! YAML or JSON parser's Rust names (`node::parser_message`). A YAML file of several
//! documents is one calibration when they all agree ([`one_calibration`]).
//! [`write_calibration`] writes atomically (a temporary file in the same folder, then a rename),
//! so a reader never sees half a file.
//!
//! Every writer round-trips f64 values bit-exactly through its own reader (`-0.0` included):
//! OpenCV YAML with OpenCV's own 17-significant-digit format, ROS YAML and JSON with the
//! shortest text that reads back to the same double. `tests/calib_files.rs` checks this for
//! every coefficient count and checks against `cv2.FileStorage` in both directions.

mod json;
mod kalibr;
pub(crate) mod node;
mod opencv;
mod ros;
mod xml;

use super::{
    CalibFileError, CameraError, CameraModel, Distortion, ImageSize, Intrinsics, LensModel,
};
use node::{Ctx, Node};
use std::fmt;
use std::path::Path;

pub use json::JSON_SCHEMA_VERSION;

/// A camera calibration as stored in a file.
#[derive(Debug, Clone, PartialEq)]
pub struct Calibration {
    /// Intrinsics and OpenCV's distortion vector.
    pub model: CameraModel,
    /// The image size the calibration was made at (`image_width`/`image_height`), when the
    /// file has it.
    pub image_size: Option<ImageSize>,
    /// RMS reprojection error of the calibration in pixels (OpenCV's
    /// `avg_reprojection_error`, JSON `rms_px`), when present.
    pub rms_px: Option<f64>,
    /// The ROS `camera_name` (also kept in the JSON format), when present.
    pub camera_name: Option<String>,
}

impl Calibration {
    /// A calibration with only a camera model.
    pub fn new(model: CameraModel) -> Self {
        Self {
            model,
            image_size: None,
            rms_px: None,
            camera_name: None,
        }
    }

    /// Checks what a file cannot hold: intrinsics valid (finite, positive focal lengths) and a
    /// finite, non-negative `rms_px`.
    pub fn validate(&self) -> Result<(), CameraError> {
        self.model.intrinsics.validate()?;
        if let Some(rms) = self.rms_px {
            if !(rms.is_finite() && rms >= 0.0) {
                return Err(CameraError::NotFinite {
                    name: "rms_px (must be finite and >= 0)".to_string(),
                    value: rms,
                });
            }
        }
        Ok(())
    }
}

/// A calibration file format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CalibFormat {
    /// OpenCV FileStorage YAML (`%YAML:1.0`, `!!opencv-matrix`), as OpenCV's calibration
    /// sample and `cv2.FileStorage` write it. Also what [`parse_calibration`] reports for
    /// OpenCV FileStorage XML and JSON, which overcam reads but writes as YAML.
    OpenCvYaml,
    /// ROS `camera_info` YAML (camera_calibration_parsers): `plumb_bob`,
    /// `rational_polynomial`, or `equidistant` (the fisheye model).
    RosYaml,
    /// overcam's own JSON (see [`JSON_SCHEMA_VERSION`] for the schema).
    Json,
    /// Kalibr's camchain YAML (`cam0:` with `camera_model: pinhole`, `intrinsics`,
    /// `distortion_model` radtan / equidistant / none, `distortion_coeffs`, `resolution`).
    /// The first camera of the chain is read. Kalibr has no skew, no k3 and no RMS field:
    /// [`write_calibration`] refuses a camera it cannot hold.
    Kalibr,
}

impl CalibFormat {
    /// The format a file name suggests for writing: `.json` (or `.json.gz`) is JSON, anything
    /// else is OpenCV YAML (ROS files are `.yaml` too, so ROS must be asked for explicitly).
    pub fn from_extension(path: &Path) -> Self {
        let path = if is_gzip_name(path) {
            Path::new(path.file_stem().unwrap_or_default())
        } else {
            path
        };
        match path.extension().and_then(|e| e.to_str()) {
            Some(e) if e.eq_ignore_ascii_case("json") => CalibFormat::Json,
            _ => CalibFormat::OpenCvYaml,
        }
    }
}

impl fmt::Display for CalibFormat {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            CalibFormat::OpenCvYaml => "OpenCV FileStorage YAML",
            CalibFormat::RosYaml => "ROS camera_info YAML",
            CalibFormat::Json => "overcam JSON",
            CalibFormat::Kalibr => "Kalibr camchain YAML",
        })
    }
}

/// The largest file accepted as a calibration (bytes). OpenCV's calibration sample with
/// `image_points` for 100 views of a 20x20 board is well under 2 MB.
pub const MAX_CALIBRATION_FILE_BYTES: u64 = 64 << 20;

/// True when a file name ends in `.gz`: [`write_calibration`] compresses it, as
/// `cv2.FileStorage` does.
fn is_gzip_name(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("gz"))
}

/// The bytes every gzip stream starts with.
const GZIP_MAGIC: [u8; 2] = [0x1f, 0x8b];

/// The content of gzip-compressed bytes, at most [`MAX_CALIBRATION_FILE_BYTES`] of it.
fn gunzip(bytes: &[u8], path: &Path) -> Result<Vec<u8>, CalibFileError> {
    use std::io::Read;
    let mut out = Vec::new();
    flate2::read::MultiGzDecoder::new(bytes)
        .take(MAX_CALIBRATION_FILE_BYTES + 1)
        .read_to_end(&mut out)
        .map_err(|e| CalibFileError::Gzip {
            path: path.to_path_buf(),
            reason: format!("it does not decompress ({e})"),
        })?;
    if out.len() as u64 > MAX_CALIBRATION_FILE_BYTES {
        return Err(CalibFileError::Gzip {
            path: path.to_path_buf(),
            reason: format!(
                "it decompresses to more than the {MAX_CALIBRATION_FILE_BYTES}-byte limit for a \
                 calibration file"
            ),
        });
    }
    Ok(out)
}

/// Reads a calibration file in any of the formats (detected from the content, not the
/// extension). A gzip-compressed file (`.yml.gz`, `.json.gz`, `.xml.gz`, as `cv2.FileStorage`
/// writes them for a name ending in `.gz`) is decompressed first, by its content too.
pub fn read_calibration(path: &Path) -> Result<Calibration, CalibFileError> {
    let io = |source| CalibFileError::Io {
        path: path.to_path_buf(),
        source,
    };
    let meta = std::fs::metadata(path).map_err(io)?;
    if meta.is_dir() {
        return Err(CalibFileError::IsDirectory {
            path: path.to_path_buf(),
        });
    }
    if meta.len() > MAX_CALIBRATION_FILE_BYTES {
        return Err(CalibFileError::TooLarge {
            path: path.to_path_buf(),
            size: meta.len(),
            limit: MAX_CALIBRATION_FILE_BYTES,
        });
    }
    let bytes =
        crate::bounded_read::read_bytes(path, MAX_CALIBRATION_FILE_BYTES).map_err(|e| match e {
            crate::bounded_read::BoundedReadError::Io(e) => io(e),
            crate::bounded_read::BoundedReadError::TooLarge { size } => CalibFileError::TooLarge {
                path: path.to_path_buf(),
                size,
                limit: MAX_CALIBRATION_FILE_BYTES,
            },
        })?;
    let bytes = if bytes.starts_with(&GZIP_MAGIC) {
        gunzip(&bytes, path)?
    } else {
        bytes
    };
    let text = text_from_bytes(&bytes, path)?;
    parse_calibration(text, path).map(|(cal, _)| cal)
}

/// Checks that file bytes are UTF-8 text without control bytes (a UTF-8 BOM is skipped).
fn text_from_bytes<'a>(bytes: &'a [u8], path: &Path) -> Result<&'a str, CalibFileError> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    if let Some(offset) = bytes
        .iter()
        .position(|&b| b < 0x20 && !matches!(b, b'\n' | b'\r' | b'\t'))
    {
        let looks_like = if bytes.starts_with(b"\x93NUMPY") {
            " (a NumPy .npy array; save it with cv2.FileStorage or as overcam JSON)"
        } else if bytes.starts_with(b"PK\x03\x04") {
            " (a zip archive, e.g. a NumPy .npz)"
        } else if bytes.starts_with(b"\x89PNG") || bytes.starts_with(b"\xFF\xD8\xFF") {
            " (an image)"
        } else {
            ""
        };
        return Err(CalibFileError::Binary {
            looks_like: looks_like.to_string(),
            path: path.to_path_buf(),
            byte: bytes[offset],
            offset,
        });
    }
    std::str::from_utf8(bytes).map_err(|e| CalibFileError::NotUtf8 {
        path: path.to_path_buf(),
        offset: e.valid_up_to(),
    })
}

/// Parses calibration text, detecting its format; `path` is only used in error messages.
pub fn parse_calibration(
    text: &str,
    path: &Path,
) -> Result<(Calibration, CalibFormat), CalibFileError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let format = detect_format(text, path)?;
    let ctx = Ctx { path };
    let cal = match format {
        CalibFormat::Json => json::parse(text, ctx)?,
        CalibFormat::OpenCvYaml if text.trim_start().starts_with('<') => xml::parse(text, ctx)?,
        CalibFormat::OpenCvYaml if text.trim_start().starts_with('{') => {
            opencv::parse_json(text, ctx)?
        }
        CalibFormat::OpenCvYaml => opencv::parse(text, ctx)?,
        CalibFormat::RosYaml => ros::parse(text, ctx)?,
        CalibFormat::Kalibr => kalibr::parse(text, ctx)?,
    };
    Ok((cal, format))
}

/// Decides the format of calibration text:
/// - OpenCV FileStorage JSON (reported as [`CalibFormat::OpenCvYaml`]) when the text is a JSON
///   object with an `"type_id": "opencv-matrix"` matrix, as `cv2.FileStorage` writes `.json`;
/// - overcam JSON when it is any other JSON object;
/// - OpenCV YAML when it starts with OpenCV's `%YAML:` header or has an `!!opencv-matrix` tag,
///   or has a matrix map under one of OpenCV users' other names (`K`, `cameraMatrix`);
///   also OpenCV FileStorage XML, when the text starts with `<`;
/// - Kalibr when the YAML map has no `camera_matrix` and has `cam0:`-style camera entries
///   (or, for a single camera, `intrinsics` at the top level);
/// - ROS YAML when the YAML map has `distortion_model` or `projection_matrix`, or a
///   `camera_matrix` without OpenCV's tag, or the flat `k`/`K` list of an echoed
///   `sensor_msgs/CameraInfo` message;
/// - otherwise a [`CalibFileError::NotCalibration`] (or the YAML syntax error) naming the file.
pub fn detect_format(text: &str, path: &Path) -> Result<CalibFormat, CalibFileError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let trimmed = text.trim_start();
    if trimmed.is_empty() {
        return Err(CalibFileError::Empty {
            path: path.to_path_buf(),
        });
    }
    let mut json_error = None;
    if trimmed.starts_with('{') {
        match serde_json::from_str::<serde_json::Map<String, serde_json::Value>>(text) {
            Ok(map) => {
                let opencv_matrix = map.values().any(|v| {
                    v.get("type_id").and_then(serde_json::Value::as_str) == Some("opencv-matrix")
                });
                return Ok(if opencv_matrix {
                    CalibFormat::OpenCvYaml
                } else {
                    CalibFormat::Json
                });
            }
            // Maybe a YAML flow map (a ROS file), or our JSON with a NaN: decided below.
            Err(e) => json_error = Some(e),
        }
    }
    if trimmed.starts_with("%YAML:") || text.contains("!!opencv-matrix") {
        return Ok(CalibFormat::OpenCvYaml);
    }
    if trimmed.starts_with('<') {
        // OpenCV FileStorage XML; xml::parse_tree reports any other XML.
        return Ok(CalibFormat::OpenCvYaml);
    }
    let tree = match (node::parse_tree(text, path, "YAML"), json_error) {
        (Ok(tree), _) => tree,
        // Starts like JSON and is neither JSON nor YAML: JSON's message is the useful one.
        (Err(_), Some(e)) => {
            return Err(CalibFileError::Parse {
                path: path.to_path_buf(),
                message: format!("not valid JSON: {e}"),
            })
        }
        (Err(e), None) => return Err(e),
    };
    if opencv::has_other_matrix_names(&tree)
        || matches!(tree.get("dist_coeffs"), Some(Node::Map(_)))
    {
        return Ok(CalibFormat::OpenCvYaml);
    }
    if tree.get("schema_version").is_some() || tree.get("dist_coeffs").is_some() {
        // Our JSON schema with something JSON cannot hold (NaN): the JSON reader names it.
        return Ok(CalibFormat::Json);
    }
    if kalibr::looks_like(&tree) {
        return Ok(CalibFormat::Kalibr);
    }
    let message_k = ["k", "K"]
        .iter()
        .any(|k| matches!(tree.get(k), Some(Node::Seq(_))));
    if tree.get("distortion_model").is_some()
        || tree.get("projection_matrix").is_some()
        || tree.get("camera_matrix").is_some()
        || message_k
    {
        return Ok(CalibFormat::RosYaml);
    }
    Err(not_calibration(Ctx { path }, &tree))
}

/// The one calibration of a YAML stream's documents (empty ones already left out), each read
/// with `read`: a single document, or several that are all the same calibration (what
/// `ros2 topic echo /camera_info > cam.yaml` writes while it runs: the same message again and
/// again, each followed by `---`). Several documents that differ are refused, naming the count
/// and the first that differs, rather than one being picked silently.
pub(crate) fn one_calibration(
    ctx: Ctx<'_>,
    docs: &[Node],
    read: impl Fn(&Node) -> Result<Calibration, CalibFileError>,
) -> Result<Calibration, CalibFileError> {
    let Some((first, rest)) = docs.split_first() else {
        return Err(CalibFileError::Empty {
            path: ctx.path.to_path_buf(),
        });
    };
    let cal = read(first)?;
    for (i, doc) in rest.iter().enumerate() {
        let number = i + 2;
        let documents = |reason: String| CalibFileError::Documents {
            path: ctx.path.to_path_buf(),
            count: docs.len(),
            reason,
        };
        match read(doc) {
            Ok(other) if other == cal => {}
            Ok(_) => {
                return Err(documents(format!(
                    "document {number} is a different calibration from document 1"
                )))
            }
            Err(e) => {
                // The inner message without its leading path, which the outer one has.
                let text = e.to_string();
                let prefix = format!("{}: ", ctx.path.display());
                let detail = text.strip_prefix(&prefix).unwrap_or(&text);
                return Err(documents(format!(
                    "document {number} cannot be read: {detail}"
                )));
            }
        }
    }
    Ok(cal)
}

/// The error for a document that has none of the calibration fields, saying what it looks
/// like instead.
fn not_calibration(ctx: Ctx<'_>, tree: &Node) -> CalibFileError {
    let keys = tree.keys();
    let reason = if !matches!(tree, Node::Map(_)) {
        format!("the document is {}, not a map of fields", tree.describe())
    } else if keys.contains(&"nmarkers") || keys.contains(&"markersize") {
        "it is an ArUco dictionary (nmarkers, markersize, marker_0...), not a calibration"
            .to_string()
    } else if keys.iter().any(|k| k.starts_with("adaptiveThresh")) {
        "it is an ArUco detector parameter file (adaptiveThreshWinSizeMin...), not a calibration"
            .to_string()
    } else {
        let shown: Vec<&str> = keys.iter().take(6).copied().collect();
        let more = if keys.len() > shown.len() {
            ", ..."
        } else {
            ""
        };
        format!(
            "it has no camera_matrix (fields: {}{more})",
            if shown.is_empty() {
                "none".to_string()
            } else {
                shown.join(", ")
            }
        )
    };
    CalibFileError::NotCalibration {
        path: ctx.path.to_path_buf(),
        reason,
    }
}

/// The calibration as text in `format`. Values are written as given; [`write_calibration`]
/// validates first (NaN would come out as `.Nan` in OpenCV YAML and `null` in JSON), and
/// checks with [`format_limitation`] that the format can hold the camera (Kalibr cannot hold
/// a skew or more than four standard coefficients; this function leaves them out).
pub fn format_calibration(cal: &Calibration, format: CalibFormat) -> String {
    match format {
        CalibFormat::OpenCvYaml => opencv::format(cal),
        CalibFormat::RosYaml => ros::format(cal),
        CalibFormat::Json => json::format(cal),
        CalibFormat::Kalibr => kalibr::format(cal),
    }
}

/// Why `format` cannot hold `cal` without changing the camera, or `None` when it can. Only
/// Kalibr has such limits (no skew, radtan's four coefficients, a required resolution); the
/// other formats hold every valid calibration (ROS drops only the RMS error, which is not part
/// of the camera).
pub fn format_limitation(cal: &Calibration, format: CalibFormat) -> Option<String> {
    match format {
        CalibFormat::Kalibr => kalibr::limitation(cal),
        CalibFormat::OpenCvYaml | CalibFormat::RosYaml | CalibFormat::Json => None,
    }
}

/// Writes a calibration file atomically ([`crate::output_file::write_atomically`]: a
/// temporary file in the same folder, renamed over `path`; a device such as `/dev/full` is
/// written directly, never replaced). The calibration is validated first. A name ending in
/// `.gz` is written gzip-compressed, as `cv2.FileStorage` writes it (and reads it back).
pub fn write_calibration(
    path: &Path,
    cal: &Calibration,
    format: CalibFormat,
) -> Result<(), CalibFileError> {
    cal.validate().map_err(|source| CalibFileError::Invalid {
        path: path.to_path_buf(),
        source,
    })?;
    if let Some(reason) = format_limitation(cal, format) {
        return Err(CalibFileError::NotRepresentable {
            path: path.to_path_buf(),
            format: format.to_string(),
            reason,
        });
    }
    if path.is_dir() {
        return Err(CalibFileError::IsDirectory {
            path: path.to_path_buf(),
        });
    }
    let text = format_calibration(cal, format);
    let bytes = if is_gzip_name(path) {
        gzip(text.as_bytes())
    } else {
        text.into_bytes()
    };
    let io = |source| CalibFileError::Io {
        path: path.to_path_buf(),
        source,
    };
    crate::output_file::write_atomically(path, &bytes).map_err(io)
}

/// `bytes` gzip-compressed (in memory, so it cannot fail).
fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut encoder = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    // Writing to a Vec cannot fail.
    let _ = std::io::Write::write_all(&mut encoder, bytes);
    encoder.finish().unwrap_or_default()
}

/// A matrix node as both YAML formats store it: `rows`, `cols`, optional OpenCV `dt`, `data`.
pub(crate) struct Mat {
    pub(crate) rows: u64,
    pub(crate) cols: u64,
    pub(crate) data: Vec<f64>,
}

/// How OpenCV stores the elements of a matrix with a given `dt`, which decides how the text
/// values are rounded on reading (OpenCV parses each value as a double, then converts it).
#[derive(Clone, Copy)]
enum ElemType {
    F64,
    F32,
    Int { min: f64, max: f64 },
}

/// Parses an OpenCV `dt` code: an optional channel count then one of u c w s i f d.
fn elem_type(ctx: Ctx<'_>, field: &str, dt: &str) -> Result<(u64, ElemType), CalibFileError> {
    let digits: String = dt.chars().take_while(char::is_ascii_digit).collect();
    let rest = &dt[digits.len()..];
    let channels: u64 = if digits.is_empty() {
        1
    } else {
        digits.parse().unwrap_or(0)
    };
    let ty = match rest {
        "d" => Some(ElemType::F64),
        "f" => Some(ElemType::F32),
        "u" => Some(ElemType::Int {
            min: 0.0,
            max: 255.0,
        }),
        "c" => Some(ElemType::Int {
            min: -128.0,
            max: 127.0,
        }),
        "w" => Some(ElemType::Int {
            min: 0.0,
            max: 65535.0,
        }),
        "s" => Some(ElemType::Int {
            min: -32768.0,
            max: 32767.0,
        }),
        "i" => Some(ElemType::Int {
            min: i32::MIN as f64,
            max: i32::MAX as f64,
        }),
        _ => None,
    };
    match ty {
        Some(ty) if channels == 1 => Ok((channels, ty)),
        Some(_) => Err(CalibFileError::WrongType {
            path: ctx.path.to_path_buf(),
            field: format!("{field}.dt"),
            expected: "a single-channel element type (d, f, i, ...)".to_string(),
            found: format!("\"{dt}\" ({channels} channels)"),
        }),
        None => Err(CalibFileError::WrongType {
            path: ctx.path.to_path_buf(),
            field: format!("{field}.dt"),
            expected: "an OpenCV element type: d (f64), f (f32), i, s, w, c or u \
                       (h, half floats, is not supported)"
                .to_string(),
            found: format!("\"{dt}\""),
        }),
    }
}

/// Reads a matrix node `{rows, cols, [dt], data}` (block or flow map). Values are converted as
/// OpenCV converts them for the `dt` given (rounded to f32 for `f`, to integers for `i`...).
pub(crate) fn read_mat(ctx: Ctx<'_>, node: &Node, field: &str) -> Result<Mat, CalibFileError> {
    if !matches!(node, Node::Map(_)) {
        return Err(ctx.err_type(field, "a matrix {rows, cols, data}", node));
    }
    let prefix = format!("{field}.");
    const KEYS: [&str; 4] = ["rows", "cols", "dt", "data"];
    let rows = ctx.count(
        ctx.required(node, &prefix, "rows", &KEYS)?,
        &format!("{field}.rows"),
    )?;
    let cols = ctx.count(
        ctx.required(node, &prefix, "cols", &KEYS)?,
        &format!("{field}.cols"),
    )?;
    let (channels, ty) = match node.get("dt") {
        Some(dt) => elem_type(ctx, field, &ctx.string(dt, &format!("{field}.dt"))?)?,
        None => (1, ElemType::F64),
    };
    let data = ctx.required(node, &prefix, "data", &KEYS)?;
    let items = match data {
        Node::Seq(items) => items,
        other => return Err(ctx.err_type(&format!("{field}.data"), "a list of numbers", other)),
    };
    let expected = rows.checked_mul(cols).and_then(|n| n.checked_mul(channels));
    if expected != Some(items.len() as u64) {
        return Err(CalibFileError::DataLength {
            path: ctx.path.to_path_buf(),
            field: field.to_string(),
            rows,
            cols,
            expected: expected.unwrap_or(u64::MAX),
            len: items.len(),
        });
    }
    let mut values = Vec::with_capacity(items.len());
    for (i, item) in items.iter().enumerate() {
        let v = ctx.number(item, &format!("{field}.data[{i}]"))?;
        values.push(match ty {
            ElemType::F64 => v,
            ElemType::F32 => {
                let f = v as f32;
                if !f.is_finite() {
                    return Err(CalibFileError::NotFinite {
                        path: ctx.path.to_path_buf(),
                        field: format!("{field}.data[{i}]"),
                        text: format!("{v} (infinite as the f32 that dt f stores)"),
                    });
                }
                f64::from(f)
            }
            ElemType::Int { min, max } => v.round_ties_even().clamp(min, max),
        });
    }
    Ok(Mat {
        rows,
        cols,
        data: values,
    })
}

/// The lens model a file declares, with the text that declared it, for error messages
/// (`fisheye_model: 1`, `distortion_model: equidistant`, ...).
#[derive(Debug, Clone)]
pub(crate) struct DeclaredLens {
    pub(crate) model: LensModel,
    pub(crate) declared_by: String,
}

impl DeclaredLens {
    /// The standard model, declared by `declared_by` (or by the absence of a marker).
    pub(crate) fn standard(declared_by: impl Into<String>) -> Self {
        Self {
            model: LensModel::Standard,
            declared_by: declared_by.into(),
        }
    }

    /// The fisheye model, declared by `declared_by`.
    pub(crate) fn fisheye(declared_by: impl Into<String>) -> Self {
        Self {
            model: LensModel::Fisheye,
            declared_by: declared_by.into(),
        }
    }
}

/// The camera model from a camera matrix and a distortion vector (both already read), with
/// OpenCV's checks: K is 3x3 `[[fx s cx] [0 fy cy] [0 0 1]]`; the distortion is 1xN or Nx1
/// with N in {0, 4, 5, 8, 12, 14} for the standard model, exactly k1..k4 for the fisheye one.
pub(crate) fn camera_from(
    ctx: Ctx<'_>,
    k: &Mat,
    k_field: &str,
    d: &[f64],
    d_field: &str,
    lens: &DeclaredLens,
) -> Result<CameraModel, CalibFileError> {
    if (k.rows, k.cols) != (3, 3) {
        return Err(CalibFileError::BadShape {
            path: ctx.path.to_path_buf(),
            field: k_field.to_string(),
            rows: k.rows,
            cols: k.cols,
            expected: "a camera matrix is 3x3".to_string(),
        });
    }
    camera_from_k(ctx, &k.data, k_field, d, d_field, lens)
}

/// As [`camera_from`] with K given as 9 row-major values.
pub(crate) fn camera_from_k(
    ctx: Ctx<'_>,
    k: &[f64],
    k_field: &str,
    d: &[f64],
    d_field: &str,
    lens: &DeclaredLens,
) -> Result<CameraModel, CalibFileError> {
    for (i, expected) in [(3usize, 0.0), (6, 0.0), (7, 0.0), (8, 1.0)] {
        if k[i] != expected {
            return Err(CalibFileError::NotPinhole {
                path: ctx.path.to_path_buf(),
                row: i / 3,
                col: i % 3,
                value: k[i],
                expected,
            });
        }
    }
    let intrinsics = Intrinsics::new(k[0], k[4], k[2], k[5], k[1]).map_err(|source| {
        CalibFileError::InvalidField {
            path: ctx.path.to_path_buf(),
            field: k_field.to_string(),
            source,
        }
    })?;
    let distortion = distortion_from(ctx, d, d_field, lens)?;
    CameraModel::new(intrinsics, distortion).map_err(|source| CalibFileError::InvalidField {
        path: ctx.path.to_path_buf(),
        field: k_field.to_string(),
        source,
    })
}

/// The distortion of the declared lens model from its coefficients: the standard model takes
/// OpenCV's counts, the fisheye model exactly k1..k4 whose θ_d(θ) rises over the field
/// ([`Distortion::fisheye`]).
pub(crate) fn distortion_from(
    ctx: Ctx<'_>,
    d: &[f64],
    d_field: &str,
    lens: &DeclaredLens,
) -> Result<Distortion, CalibFileError> {
    let invalid = |source| CalibFileError::InvalidField {
        path: ctx.path.to_path_buf(),
        field: d_field.to_string(),
        source,
    };
    match lens.model {
        LensModel::Standard => Distortion::from_coeffs(d).map_err(invalid),
        LensModel::Fisheye => {
            let k: [f64; 4] = d
                .try_into()
                .map_err(|_| CalibFileError::FisheyeCoefficients {
                    path: ctx.path.to_path_buf(),
                    field: d_field.to_string(),
                    count: d.len(),
                    declared_by: lens.declared_by.clone(),
                })?;
            Distortion::fisheye(k).map_err(invalid)
        }
    }
}

/// The distortion vector of a matrix node, which must be a row or a column.
pub(crate) fn distortion_values(
    ctx: Ctx<'_>,
    d: Mat,
    field: &str,
) -> Result<Vec<f64>, CalibFileError> {
    if d.rows > 1 && d.cols > 1 {
        return Err(CalibFileError::BadShape {
            path: ctx.path.to_path_buf(),
            field: field.to_string(),
            rows: d.rows,
            cols: d.cols,
            expected: "distortion coefficients are a 1xN row or an Nx1 column".to_string(),
        });
    }
    Ok(d.data)
}

/// `image_width`/`image_height` of a YAML map: both or neither.
pub(crate) fn image_size(
    ctx: Ctx<'_>,
    map: &Node,
    known: &[&str],
) -> Result<Option<ImageSize>, CalibFileError> {
    let (w, h) = (map.get("image_width"), map.get("image_height"));
    if w.is_none() && h.is_none() {
        return Ok(None);
    }
    let w = ctx.required(map, "", "image_width", known)?;
    let h = ctx.required(map, "", "image_height", known)?;
    let side = |node: &Node, field: &str| -> Result<u32, CalibFileError> {
        let v = ctx.count(node, field)?;
        u32::try_from(v).map_err(|_| ctx.err_type(field, "a size in pixels below 2^32", node))
    };
    let (w, h) = (side(w, "image_width")?, side(h, "image_height")?);
    ImageSize::new(w, h)
        .map(Some)
        .map_err(|source| CalibFileError::InvalidField {
            path: ctx.path.to_path_buf(),
            field: "image_width/image_height".to_string(),
            source,
        })
}

/// An optional RMS reprojection error (pixels): finite and non-negative.
pub(crate) fn rms(
    ctx: Ctx<'_>,
    node: Option<&Node>,
    field: &str,
) -> Result<Option<f64>, CalibFileError> {
    let Some(node) = node else { return Ok(None) };
    if matches!(node, Node::Null) {
        return Ok(None);
    }
    let v = ctx.number(node, field)?;
    if v < 0.0 {
        return Err(ctx.err_type(field, "a non-negative RMS error in pixels", node));
    }
    Ok(Some(v))
}

/// The shortest decimal text that reads back to exactly `v` and is a float for every YAML
/// reader (YAML 1.1's float needs a `.` and a signed exponent): `1.0`, `0.25`, `1.0e-07`,
/// `-0.0`. Used by the ROS writer and the JSON writer.
pub(crate) fn shortest_float(v: f64) -> String {
    if !v.is_finite() {
        return if v.is_nan() {
            ".nan".to_string()
        } else if v > 0.0 {
            ".inf".to_string()
        } else {
            "-.inf".to_string()
        };
    }
    let e = format!("{v:e}");
    let (mantissa, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    if (-5..17).contains(&exp) {
        let s = format!("{v}");
        if s.contains('.') {
            s
        } else {
            s + ".0"
        }
    } else {
        let mantissa = if mantissa.contains('.') {
            mantissa.to_string()
        } else {
            format!("{mantissa}.0")
        };
        let sign = if exp < 0 { '-' } else { '+' };
        format!("{mantissa}e{sign}{:02}", exp.unsigned_abs())
    }
}

#[cfg(test)]
mod tests;
