//! ROS `camera_info` YAML, as camera_calibration_parsers (`parse_yml.cpp`) reads and writes it.
//!
//! Reading: `camera_matrix` and `distortion_coefficients` are `{rows, cols, data}` maps (block
//! or flow); `camera_name` is optional; a missing `distortion_model` means `plumb_bob`.
//! `plumb_bob` takes 4 or 5 coefficients (k1 k2 p1 p2 [k3]) and `rational_polynomial` 8, 12 or
//! 14 (OpenCV's longer vectors, which ROS's image_geometry hands to OpenCV unchanged); an empty
//! vector means no distortion. `equidistant` is the fisheye model (`cv::fisheye`, which ROS's
//! image_geometry uses for it) and takes exactly k1 k2 k3 k4; `fisheye` is read as a synonym.
//! Other models are rejected.
//! `rectification_matrix` and `projection_matrix` are not read (a monocular camera has R = I).
//! A `sensor_msgs/CameraInfo` message saved with `rostopic echo` / `ros2 topic echo` is read
//! too: the message's fields `height`, `width`, `distortion_model` and the flat lists `D`, `K`
//! (ROS 1) or `d`, `k` (ROS 2's lower-case names); `header`, `r`, `p`, `binning_*` and `roi`
//! are ignored, and a width and height of 0 mean unknown. `ros2 topic echo` ends every message
//! with `---`, so a file holds one YAML document per message: the file is read when its
//! documents are all the same calibration (`--once`, or a driver's repeated message), and
//! refused, naming the count, when they differ ([`super::one_calibration`]).
//!
//! Writing uses the key order of camera_calibration_parsers, with `rectification_matrix` = I
//! and `projection_matrix` = [K′ | 0] as ROS's calibrator (`camera_calibration`'s
//! `calibrator.py`, `set_alpha(0.0)` after calibrating, in every ROS 1 and ROS 2 branch) writes
//! it, because `image_proc` rectifies into P, so [K | 0] would give rectified images with black
//! borders and a different camera than ROS's own file:
//! - the standard model: K′ = [`crate::camera::optimal_new_camera_matrix`] with alpha 0 at the
//!   calibration's image size (`cv2.getOptimalNewCameraMatrix(K, D, size, 0)`: only valid
//!   pixels);
//! - the fisheye model: K′ = K; ROS's fisheye branch does not call
//!   `estimateNewCameraMatrixForUndistortRectify` (its comment says it gave improper results)
//!   but divides fx and fy by (1 + alpha), which is K itself at alpha 0;
//! - without an image size (or when the distortion has no valid new camera matrix), K′ = K:
//!   the unrectified monocular camera.
//!
//! `projection_matrix` is not read: K and D are the camera. The model name is `plumb_bob` for
//! up to 5 coefficients, `rational_polynomial` for more, and `equidistant` for a fisheye
//! camera. `image_width`/`image_height` and `camera_name` are left out when unknown; ROS has no
//! field for the calibration's RMS error, so `rms_px` is not written. Numbers are the shortest
//! text that reads back to the same f64.

use super::node::{parse_documents, Ctx, Node};
use super::{
    camera_from, distortion_values, image_size, read_mat, shortest_float, Calibration,
    DeclaredLens, Mat,
};
use crate::camera::{optimal_new_camera_matrix, CalibFileError, ImageSize, LensModel};
use std::fmt::Write;

/// The top-level fields of a ROS file (excluded from "did you mean" suggestions).
const KNOWN: [&str; 8] = [
    "image_width",
    "image_height",
    "camera_name",
    "camera_matrix",
    "distortion_model",
    "distortion_coefficients",
    "rectification_matrix",
    "projection_matrix",
];

pub(crate) fn parse(text: &str, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    let docs = parse_documents(text, ctx.path, "ROS camera_info YAML")?;
    super::one_calibration(ctx, &docs, |tree| parse_node(tree, ctx))
}

/// One document: a camera_calibration_parsers file or an echoed `CameraInfo` message.
fn parse_node(tree: &Node, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    if !matches!(tree, Node::Map(_)) {
        return Err(super::not_calibration(ctx, tree));
    }
    let model_name = match tree.get("distortion_model") {
        Some(n) => ctx.string(n, "distortion_model")?,
        None => "plumb_bob".to_string(),
    };
    let declared_by = format!("distortion_model: {model_name}");
    let (allowed, lens): (&[usize], DeclaredLens) = match model_name.as_str() {
        "plumb_bob" => (&[0, 4, 5], DeclaredLens::standard(declared_by)),
        "rational_polynomial" => (&[0, 8, 12, 14], DeclaredLens::standard(declared_by)),
        // The count is checked with the fisheye model's own message.
        "equidistant" | "fisheye" => (&[], DeclaredLens::fisheye(declared_by)),
        _ => {
            return Err(CalibFileError::DistortionModel {
                path: ctx.path.to_path_buf(),
                model: model_name,
                reason: "unknown model; overcam supports plumb_bob, rational_polynomial and \
                         equidistant (fisheye)"
                    .to_string(),
            })
        }
    };
    let message_k = ["k", "K"].into_iter().find(|f| tree.get(f).is_some());
    let (k, k_field, d, d_field, size) = match message_k {
        Some(k_field) if tree.get("camera_matrix").is_none() => message_form(ctx, tree, k_field)?,
        _ => {
            let k = read_mat(
                ctx,
                ctx.required(tree, "", "camera_matrix", &KNOWN)?,
                "camera_matrix",
            )?;
            let d_node = ctx.required(tree, "", "distortion_coefficients", &KNOWN)?;
            let d = distortion_values(
                ctx,
                read_mat(ctx, d_node, "distortion_coefficients")?,
                "distortion_coefficients",
            )?;
            let size = image_size(ctx, tree, &KNOWN)?;
            (k, "camera_matrix", d, "distortion_coefficients", size)
        }
    };
    // A count OpenCV does not know is reported by camera_from with the full list; a count
    // OpenCV knows but the model does not take is a model mismatch.
    if lens.model == LensModel::Standard
        && matches!(d.len(), 0 | 4 | 5 | 8 | 12 | 14)
        && !allowed.contains(&d.len())
    {
        return Err(CalibFileError::DistortionModel {
            path: ctx.path.to_path_buf(),
            model: model_name.clone(),
            reason: format!(
                "distortion_coefficients has {} values, but {model_name} takes {}",
                d.len(),
                if model_name == "plumb_bob" {
                    "4 or 5 (k1 k2 p1 p2 [k3]); use rational_polynomial for 8"
                } else {
                    "8 (k1 k2 p1 p2 k3 k4 k5 k6), or OpenCV's 12 or 14"
                }
            ),
        });
    }
    let model = camera_from(ctx, &k, k_field, &d, d_field, &lens)?;
    let camera_name = match tree.get("camera_name") {
        Some(n) => Some(ctx.string(n, "camera_name")?),
        None => None,
    };
    Ok(Calibration {
        model,
        image_size: size,
        rms_px: None,
        camera_name,
    })
}

/// The fields of a `sensor_msgs/CameraInfo` message as `rostopic echo` prints it: flat lists
/// `K` (9 values) and `D` (`k`/`d` in ROS 2), and `width`/`height` (0 x 0 means unknown).
#[allow(clippy::type_complexity)]
fn message_form(
    ctx: Ctx<'_>,
    tree: &Node,
    k_field: &'static str,
) -> Result<(Mat, &'static str, Vec<f64>, &'static str, Option<ImageSize>), CalibFileError> {
    let list = |field: &str| -> Result<Vec<f64>, CalibFileError> {
        match tree.get(field) {
            Some(Node::Seq(items)) => items
                .iter()
                .enumerate()
                .map(|(i, v)| ctx.number(v, &format!("{field}[{i}]")))
                .collect(),
            Some(other) => Err(ctx.err_type(field, "a list of numbers", other)),
            None => Err(CalibFileError::MissingField {
                path: ctx.path.to_path_buf(),
                field: field.to_string(),
                similar: None,
            }),
        }
    };
    let k = list(k_field)?;
    if k.len() != 9 {
        return Err(CalibFileError::BadShape {
            path: ctx.path.to_path_buf(),
            field: k_field.to_string(),
            rows: 1,
            cols: k.len() as u64,
            expected: "a camera matrix is 9 values (3x3, row-major)".to_string(),
        });
    }
    let d_field = if k_field == "K" { "D" } else { "d" };
    let d = list(d_field)?;
    let side = |field: &str| -> Result<u32, CalibFileError> {
        match tree.get(field) {
            None => Ok(0),
            Some(n) => {
                let v = ctx.count(n, field)?;
                u32::try_from(v).map_err(|_| ctx.err_type(field, "a size below 2^32 pixels", n))
            }
        }
    };
    let (w, h) = (side("width")?, side("height")?);
    let size = if (w, h) == (0, 0) {
        None
    } else {
        Some(
            ImageSize::new(w, h).map_err(|source| CalibFileError::InvalidField {
                path: ctx.path.to_path_buf(),
                field: "width/height".to_string(),
                source,
            })?,
        )
    };
    let k = Mat {
        rows: 3,
        cols: 3,
        data: k,
    };
    Ok((k, k_field, d, d_field, size))
}

/// A `{rows, cols, data}` block map, `data` a flow list.
fn matrix(out: &mut String, key: &str, rows: usize, cols: usize, data: &[f64]) {
    let items: Vec<String> = data.iter().map(|&v| shortest_float(v)).collect();
    let _ = writeln!(out, "{key}:");
    let _ = writeln!(out, "  rows: {rows}");
    let _ = writeln!(out, "  cols: {cols}");
    let _ = writeln!(out, "  data: [{}]", items.join(", "));
}

/// A YAML double-quoted string when `s` is not safe as a plain scalar.
fn yaml_string(s: &str) -> String {
    let plain = !s.is_empty()
        && s.chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '_' | '-' | '/' | '.'))
        && s.chars().next().is_some_and(|c| c.is_ascii_alphabetic())
        && !super::node::is_yaml_keyword(s);
    if plain {
        return s.to_string();
    }
    super::node::quoted(s)
}

pub(crate) fn format(cal: &Calibration) -> String {
    let mut out = String::new();
    if let Some(size) = cal.image_size {
        let _ = writeln!(out, "image_width: {}", size.width);
        let _ = writeln!(out, "image_height: {}", size.height);
    }
    if let Some(name) = &cal.camera_name {
        let _ = writeln!(out, "camera_name: {}", yaml_string(name));
    }
    let k_data = cal.model.intrinsics.matrix_row_major();
    matrix(&mut out, "camera_matrix", 3, 3, &k_data);
    let d = cal.model.distortion.coeffs();
    let model = if cal.model.distortion.is_fisheye() {
        "equidistant"
    } else if d.len() <= 5 {
        "plumb_bob"
    } else {
        "rational_polynomial"
    };
    let _ = writeln!(out, "distortion_model: {model}");
    matrix(&mut out, "distortion_coefficients", 1, d.len(), d);
    let identity = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    matrix(&mut out, "rectification_matrix", 3, 3, &identity);
    matrix(&mut out, "projection_matrix", 3, 4, &projection(cal));
    out
}

/// The projection matrix P = [K′ | 0] (3x4, row-major, pixels) that ROS's calibrator writes
/// for a monocular camera (see the module doc for K′).
pub(crate) fn projection(cal: &Calibration) -> [f64; 12] {
    let k = match (cal.model.distortion.lens(), cal.image_size) {
        (LensModel::Standard, Some(size)) => {
            optimal_new_camera_matrix(&cal.model, size, 0.0, size, false)
                .map_or(cal.model.intrinsics, |(k, _)| k)
        }
        _ => cal.model.intrinsics,
    };
    let k = k.matrix_row_major();
    let mut p = [0.0; 12];
    for r in 0..3 {
        p[4 * r..4 * r + 3].copy_from_slice(&k[3 * r..3 * r + 3]);
    }
    p
}
