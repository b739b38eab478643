//! OpenCV FileStorage YAML, as OpenCV's calibration samples and `cv2.FileStorage` write it.
//!
//! Reading takes `camera_matrix` and `distortion_coefficients` (`!!opencv-matrix` nodes with
//! rows, cols, dt, data; also under the names people give them with `fs.write`: `K`/`D`,
//! `cameraMatrix`/`distCoeffs`, `dist_coeffs`, one name each), `image_width`/`image_height`
//! and `avg_reprojection_error` when present,
//! and ignores every other field OpenCV writes (calibration_time, nr_of_frames, flags,
//! per_view_reprojection_errors, extrinsic_parameters, image_points, ...). Values are converted
//! for their `dt` as OpenCV does (a `dt: f` value is rounded to f32), so the f64 values equal
//! what `cv2.FileStorage(...).getNode(...).mat()` gives. The same fields are read from
//! FileStorage JSON (`{"type_id": "opencv-matrix", "rows", "cols", "dt", "data"}` objects, what
//! `cv2.FileStorage("x.json", FILE_STORAGE_WRITE)` writes) and XML (`xml.rs`).
//!
//! The lens model: OpenCV's calibration tutorial (`camera_calibration.cpp`) writes
//! `fisheye_model: 1` for a `cv::fisheye` calibration, and nothing else tells its four
//! coefficients k1..k4 from the standard model's k1 k2 p1 p2, so `fisheye_model` is read
//! before the distortion. Some users write a `distortion_model` name instead (`fisheye`,
//! `equidistant`, `kannala_brandt`; or `standard`, `plumb_bob`, `rational_polynomial`); when
//! both are present they must agree. Neither means the standard model, as for OpenCV's own
//! calibration sample, which writes no marker.
//!
//! Writing reproduces OpenCV 4.14's emitter (`persistence_yml.cpp`, `doubleToString`): a
//! double that is an integer in i32 range is written `N.`, any other as C's `%.17g`; flow
//! sequences wrap when a line would pass column 71, continuing at the indent of the sequence.
//! The one deliberate difference: OpenCV writes `-0.0` as `0.`, overcam writes `-0.` (which
//! OpenCV reads back as `-0.0`), so that every f64 round-trips. `tests/calib_files.rs` compares
//! the written text byte for byte with `cv2.FileStorage`'s. A fisheye camera is written as the
//! tutorial writes it: `fisheye_model: 1` before `camera_matrix`, and the distortion as the
//! 4x1 column `cv::fisheye::calibrate` returns; the standard model's text has no marker.

use super::node::{parse_documents, parse_tree, Ctx, Node};
use super::{camera_from, distortion_values, image_size, read_mat, rms, Calibration, DeclaredLens};
use crate::camera::{CalibFileError, LensModel};
use std::fmt::Write;

/// The names the camera matrix goes by in files written with `cv2.FileStorage`: OpenCV's
/// samples' (first), OpenCV's API argument name, and the textbook `K`.
const K_NAMES: [&str; 3] = ["camera_matrix", "cameraMatrix", "K"];

/// The names of the distortion vector, likewise (`dist_coeffs` is also overcam JSON's name).
const D_NAMES: [&str; 4] = ["distortion_coefficients", "distCoeffs", "dist_coeffs", "D"];

/// The top-level fields this reader uses (excluded from "did you mean" suggestions).
const KNOWN: [&str; 13] = [
    "image_width",
    "image_height",
    "camera_matrix",
    "cameraMatrix",
    "K",
    "distortion_coefficients",
    "distCoeffs",
    "dist_coeffs",
    "D",
    "avg_reprojection_error",
    "camera_name",
    "fisheye_model",
    "distortion_model",
];

/// True when a YAML map holds a matrix map under one of the camera matrix's other names
/// (`K`, `cameraMatrix`): an OpenCV file even without the `!!opencv-matrix` tag. (A flat `K`
/// list is an echoed ROS `CameraInfo` message instead.)
pub(crate) fn has_other_matrix_names(tree: &Node) -> bool {
    K_NAMES[1..]
        .iter()
        .any(|k| matches!(tree.get(k), Some(Node::Map(_))))
}

/// The field of `tree` under one of `names`: `None` when there is none, an error when two
/// are given (which one is the camera?).
fn by_names<'n>(
    ctx: Ctx<'_>,
    tree: &'n Node,
    names: &[&'static str],
    what: &str,
) -> Result<Option<(&'static str, &'n Node)>, CalibFileError> {
    let mut found = names
        .iter()
        .filter_map(|&name| tree.get(name).map(|node| (name, node)));
    let first = found.next();
    if let (Some((a, _)), Some((b, _))) = (first, found.next()) {
        return Err(CalibFileError::DuplicateField {
            path: ctx.path.to_path_buf(),
            first: a.to_string(),
            second: b.to_string(),
            what: what.to_string(),
        });
    }
    Ok(first)
}

/// The field under one of `names`, or the missing-field error for the first name (with a
/// "did you mean" for a misspelling).
fn required_by_names<'n>(
    ctx: Ctx<'_>,
    tree: &'n Node,
    names: &[&'static str],
    what: &str,
) -> Result<(&'static str, &'n Node), CalibFileError> {
    match by_names(ctx, tree, names, what)? {
        Some(found) => Ok(found),
        None => ctx
            .required(tree, "", names[0], &KNOWN)
            .map(|node| (names[0], node)),
    }
}

/// OpenCV's YAML line wrap margin (`FileStorage::Impl::wrap_margin`).
const WRAP_MARGIN: usize = 71;
/// OpenCV's YAML indent step for block structures.
const INDENT: usize = 3;

pub(crate) fn parse(text: &str, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    let text = unescape_single_quotes(text);
    let docs = parse_documents(&text, ctx.path, "OpenCV FileStorage YAML")?;
    super::one_calibration(ctx, &docs, |tree| parse_tree_opencv(tree, ctx))
}

/// OpenCV FileStorage JSON, as `cv2.FileStorage("x.json", FILE_STORAGE_WRITE)` writes it:
/// the same fields as the YAML, matrices as `{"type_id": "opencv-matrix", "rows", "cols",
/// "dt", "data"}` objects.
pub(crate) fn parse_json(text: &str, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    let tree = parse_tree(text, ctx.path, "OpenCV FileStorage JSON")?;
    parse_tree_opencv(&tree, ctx)
}

pub(crate) fn parse_tree_opencv(tree: &Node, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    if !matches!(tree, Node::Map(_))
        || (K_NAMES
            .iter()
            .chain(&D_NAMES)
            .all(|k| tree.get(k).is_none())
            && super::node::closest("camera_matrix", tree.keys()).is_none())
    {
        return Err(super::not_calibration(ctx, tree));
    }
    let (k_field, k_node) = required_by_names(ctx, tree, &K_NAMES, "camera matrix")?;
    let k = read_mat(ctx, k_node, k_field)?;
    let (d_field, d_node) = required_by_names(ctx, tree, &D_NAMES, "distortion vector")?;
    let d = distortion_values(ctx, read_mat(ctx, d_node, d_field)?, d_field)?;
    let lens = declared_lens(ctx, tree)?;
    let model = camera_from(ctx, &k, k_field, &d, d_field, &lens)?;
    let camera_name = match tree.get("camera_name") {
        Some(n) => Some(ctx.string(n, "camera_name")?),
        None => None,
    };
    Ok(Calibration {
        model,
        image_size: image_size(ctx, tree, &KNOWN)?,
        rms_px: rms(
            ctx,
            tree.get("avg_reprojection_error"),
            "avg_reprojection_error",
        )?,
        camera_name,
    })
}

/// The lens model an OpenCV file declares with `fisheye_model` (0 or 1) and/or a
/// `distortion_model` name; neither means the standard model.
fn declared_lens(ctx: Ctx<'_>, tree: &Node) -> Result<DeclaredLens, CalibFileError> {
    let by_flag = match tree.get("fisheye_model") {
        None | Some(Node::Null) => None,
        Some(node) => {
            let value = match node {
                Node::Bool(b) => Some(u64::from(*b)),
                other => ctx.count(other, "fisheye_model").ok(),
            };
            Some(match value {
                Some(0) => DeclaredLens::standard("fisheye_model: 0"),
                Some(1) => DeclaredLens::fisheye("fisheye_model: 1"),
                _ => {
                    return Err(ctx.err_type(
                        "fisheye_model",
                        "0 (the standard model) or 1 (the cv::fisheye model)",
                        node,
                    ))
                }
            })
        }
    };
    let by_name = match tree.get("distortion_model") {
        None | Some(Node::Null) => None,
        Some(node) => {
            let name = ctx.string(node, "distortion_model")?;
            let declared_by = format!("distortion_model: {name}");
            let lens = match name.trim().to_ascii_lowercase().replace('-', "_").as_str() {
                "fisheye" | "equidistant" | "kannala_brandt" => DeclaredLens::fisheye(declared_by),
                "standard" | "pinhole" | "plumb_bob" | "rational_polynomial" => {
                    DeclaredLens::standard(declared_by)
                }
                _ => {
                    return Err(CalibFileError::DistortionModel {
                        path: ctx.path.to_path_buf(),
                        model: name,
                        reason: "unknown model; overcam reads fisheye, equidistant or \
                                 kannala_brandt (the cv::fisheye model) and standard, plumb_bob \
                                 or rational_polynomial (OpenCV's standard model)"
                            .to_string(),
                    })
                }
            };
            Some((name, lens))
        }
    };
    match (by_flag, by_name) {
        (Some(flag), Some((name, lens))) if flag.model != lens.model => {
            Err(CalibFileError::DistortionModel {
                path: ctx.path.to_path_buf(),
                model: name,
                reason: format!(
                    "the file also has `{}`, which declares the {} model",
                    flag.declared_by, flag.model
                ),
            })
        }
        (Some(flag), _) => Ok(flag),
        (None, Some((_, lens))) => Ok(lens),
        (None, None) => Ok(DeclaredLens::standard(
            "no fisheye_model or distortion_model field",
        )),
    }
}

/// OpenCV escapes `'` as `\'` inside double-quoted strings, which YAML does not allow: turn
/// those escapes back into `'` (only inside double quotes, outside comments).
fn unescape_single_quotes(text: &str) -> std::borrow::Cow<'_, str> {
    if !text.contains("\\'") {
        return std::borrow::Cow::Borrowed(text);
    }
    let mut out = String::with_capacity(text.len());
    let (mut in_string, mut in_comment, mut prev) = (false, false, '\n');
    let mut chars = text.chars();
    while let Some(c) = chars.next() {
        if in_comment {
            in_comment = c != '\n';
        } else if in_string {
            if c == '\\' {
                match chars.next() {
                    Some('\'') => out.push('\''),
                    Some(n) => {
                        out.push(c);
                        out.push(n);
                    }
                    None => out.push(c),
                }
                prev = 'x';
                continue;
            }
            in_string = c != '"';
        } else if c == '"' {
            in_string = true;
        } else if c == '#' && prev.is_whitespace() {
            in_comment = true;
        }
        out.push(c);
        prev = c;
    }
    std::borrow::Cow::Owned(out)
}

/// OpenCV's text for a double: `N.` for an integer in i32 range, `%.17g` otherwise, `.Nan`,
/// `.Inf`, `-.Inf` for the specials; `-0.` for negative zero (OpenCV writes `0.`).
pub(crate) fn double_to_string(v: f64) -> String {
    if v.is_nan() {
        return ".Nan".to_string();
    }
    if v.is_infinite() {
        return if v > 0.0 { ".Inf" } else { "-.Inf" }.to_string();
    }
    if v == 0.0 && v.is_sign_negative() {
        return "-0.".to_string();
    }
    if v.fract() == 0.0 && v >= i32::MIN as f64 && v <= i32::MAX as f64 {
        return format!("{}.", v as i32);
    }
    format_g17(v)
}

/// C's `printf("%.17g", v)` for a finite `v`: 17 significant digits, exponent form when the
/// decimal exponent is below -4 or at least 17, trailing zeros removed.
fn format_g17(v: f64) -> String {
    const PRECISION: i32 = 17;
    // Rust's exact formatting rounds correctly, as glibc's printf does.
    let e = format!("{:.*e}", (PRECISION - 1) as usize, v);
    let (mantissa, exp) = e.split_once('e').unwrap_or((&e, "0"));
    let exp: i32 = exp.parse().unwrap_or(0);
    let (sign, mantissa) = match mantissa.strip_prefix('-') {
        Some(m) => ("-", m),
        None => ("", mantissa),
    };
    let digits: String = mantissa.chars().filter(char::is_ascii_digit).collect();
    let strip = |s: String| -> String {
        if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.').to_string()
        } else {
            s
        }
    };
    if !(-4..PRECISION).contains(&exp) {
        let m = strip(format!("{}.{}", &digits[..1], &digits[1..]));
        let esign = if exp < 0 { '-' } else { '+' };
        format!("{sign}{m}e{esign}{:02}", exp.unsigned_abs())
    } else if exp >= 0 {
        let split = exp as usize + 1;
        let s = format!("{}.{}", &digits[..split], &digits[split..]);
        format!("{sign}{}", strip(s))
    } else {
        let zeros = "0".repeat((-exp - 1) as usize);
        format!("{sign}{}", strip(format!("0.{zeros}{digits}")))
    }
}

/// OpenCV's quoting of a string value (`write(key, str, quote = false)`): plain when it is
/// made of letters, digits, space and `_-()/+;` and does not start like a number (overcam also
/// quotes words a YAML reader would take for a boolean or null, such as `Y`, and strings
/// ending in a space, which YAML would strip); otherwise
/// double-quoted with `\\`, `\"` and control characters escaped (OpenCV also escapes `'`).
fn opencv_string(s: &str) -> String {
    let plain_char = |c: char| {
        c.is_ascii_alphanumeric() || matches!(c, '_' | ' ' | '-' | '(' | ')' | '/' | '+' | ';')
    };
    let starts_numeric = s
        .chars()
        .next()
        .is_some_and(|c| c.is_ascii_digit() || matches!(c, '+' | '-' | '.'));
    if !s.is_empty()
        && !s.starts_with(' ')
        && !s.ends_with(' ')
        && s.chars().all(plain_char)
        && !starts_numeric
        && !super::node::is_yaml_keyword(s)
    {
        return s.to_string();
    }
    let mut out = String::from("\"");
    for c in s.chars() {
        match c {
            // OpenCV also escapes `'`, which YAML readers other than OpenCV's reject.
            '\\' | '"' => {
                out.push('\\');
                out.push(c);
            }
            '\n' => out.push_str("\\n"),
            '\r' => out.push_str("\\r"),
            '\t' => out.push_str("\\t"),
            c if (c as u32) < 0x20 || c == '\u{7f}' => {
                let _ = write!(out, "\\x{:02x}", c as u32);
            }
            // Not printable for YAML (C1 controls, BOM): YAML's escape (OpenCV has none).
            c if c.is_control() || c == '\u{feff}' => {
                let _ = write!(out, "\\u{:04x}", c as u32);
            }
            c => out.push(c),
        }
    }
    out.push('"');
    out
}

/// Writes a flow sequence `[ a, b, ... ]` after `head` (e.g. `   data: [`), wrapping as
/// OpenCV's emitter does: before an item, if the line would pass [`WRAP_MARGIN`] (and the item
/// does not start within 10 columns of the indent), a new line indented by `indent` starts.
fn flow_seq(out: &mut String, head: &str, indent: usize, items: &[String]) {
    let mut line = head.to_string();
    for (i, item) in items.iter().enumerate() {
        if i > 0 {
            line.push(',');
        }
        let new_offset = line.len() + item.len();
        if new_offset > WRAP_MARGIN && new_offset - indent > 10 {
            out.push_str(&line);
            out.push('\n');
            line = " ".repeat(indent);
        } else {
            line.push(' ');
        }
        line.push_str(item);
    }
    if !items.is_empty() {
        line.push(' ');
    }
    line.push(']');
    out.push_str(&line);
    out.push('\n');
}

/// An `!!opencv-matrix` node of doubles.
fn matrix(out: &mut String, key: &str, rows: usize, cols: usize, data: &[f64]) {
    let pad = " ".repeat(INDENT);
    let _ = writeln!(out, "{key}: !!opencv-matrix");
    let _ = writeln!(out, "{pad}rows: {rows}");
    let _ = writeln!(out, "{pad}cols: {cols}");
    let _ = writeln!(out, "{pad}dt: d");
    let items: Vec<String> = data.iter().map(|&v| double_to_string(v)).collect();
    // The sequence is a flow node inside a block map: OpenCV indents it by INDENT + 1.
    flow_seq(out, &format!("{pad}data: ["), 2 * INDENT + 1, &items);
}

/// The file as OpenCV's calibration sample writes it: header, image size, camera matrix,
/// distortion as a 1xN row, `avg_reprojection_error`. `camera_name` (not an OpenCV field) is
/// written after the image size when present. A fisheye camera is written as OpenCV's
/// calibration tutorial writes one: `fisheye_model: 1` before the camera matrix and the
/// distortion as a 4x1 column.
pub(crate) fn format(cal: &Calibration) -> String {
    let mut out = String::from("%YAML:1.0\n---\n");
    if let Some(size) = cal.image_size {
        let _ = writeln!(out, "image_width: {}", size.width);
        let _ = writeln!(out, "image_height: {}", size.height);
    }
    if let Some(name) = &cal.camera_name {
        let _ = writeln!(out, "camera_name: {}", opencv_string(name));
    }
    if cal.model.distortion.is_fisheye() {
        out.push_str("fisheye_model: 1\n");
    }
    let k_data = cal.model.intrinsics.matrix_row_major();
    matrix(&mut out, "camera_matrix", 3, 3, &k_data);
    let d = cal.model.distortion.coeffs();
    match cal.model.distortion.lens() {
        LensModel::Standard => matrix(&mut out, "distortion_coefficients", 1, d.len(), d),
        LensModel::Fisheye => matrix(&mut out, "distortion_coefficients", d.len(), 1, d),
    }
    if let Some(rms) = cal.rms_px {
        let _ = writeln!(out, "avg_reprojection_error: {}", double_to_string(rms));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn doubles_are_written_as_opencv_4_14_writes_them() {
        // Expected strings are cv2.FileStorage 4.14's output for the same values.
        let cases: [(f64, &str); 14] = [
            (0.5, "0.5"),
            (1099511627776.0, "1099511627776"),
            (2147483648.0, "2147483648"),
            (2147483647.0, "2147483647."),
            (-2147483648.0, "-2147483648."),
            (-2147483649.0, "-2147483649"),
            (1e17, "1e+17"),
            (1e-5, "1.0000000000000001e-05"),
            (0.1, "0.10000000000000001"),
            (123.456, "123.456"),
            (1e-320, "9.9998886718268301e-321"),
            (f64::MAX, "1.7976931348623157e+308"),
            (0.41, "0.40999999999999998"),
            (1358.6135773923263, "1358.6135773923263"),
        ];
        for (v, want) in cases {
            assert_eq!(double_to_string(v), want, "{v:?}");
        }
        assert_eq!(double_to_string(f64::NAN), ".Nan");
        assert_eq!(double_to_string(f64::NEG_INFINITY), "-.Inf");
        assert_eq!(double_to_string(-0.0), "-0.");
    }

    #[test]
    fn strings_are_quoted_as_opencv_quotes_them() {
        assert_eq!(opencv_string("hello world"), "hello world");
        assert_eq!(opencv_string("cam:0"), "\"cam:0\"");
        assert_eq!(opencv_string("0cam"), "\"0cam\"");
        assert_eq!(opencv_string(""), "\"\"");
        assert_eq!(opencv_string("a\"b"), "\"a\\\"b\"");
    }
}
