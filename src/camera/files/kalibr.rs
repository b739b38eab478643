//! Kalibr's camchain YAML, as `kalibr_calibrate_cameras` writes it and Kalibr's other tools
//! read it (`kalibr_common/ConfigReader.py`):
//!
//! ```yaml
//! cam0:
//!   cam_overlaps: []
//!   camera_model: pinhole
//!   distortion_coeffs: [-0.0134, 0.0023, -0.0011, 0.0002]
//!   distortion_model: equidistant
//!   intrinsics: [461.6, 460.2, 362.7, 246.0]
//!   resolution: [752, 480]
//!   rostopic: /cam0/image_raw
//! ```
//!
//! Reading takes the first camera of the chain (the lowest `camN`), or a single camera whose
//! fields are at the top level. Only Kalibr's `pinhole` camera model is OpenCV's camera:
//! `intrinsics` are `[fu, fv, pu, pv]` (no skew), and the distortion models map to overcam's
//! as Kalibr's own equations do:
//! - `radtan`: the standard model with k1 k2 p1 p2 (exactly 4 coefficients);
//! - `equidistant`: the fisheye model (`cv::fisheye`'s equations, exactly k1 k2 k3 k4);
//! - `none`: the standard model without distortion.
//!
//! `fov`, and the `omni`, `ds` and `eucm` camera models, are not OpenCV models and are
//! rejected by name. Kalibr's command-line names (`pinhole-radtan`, `pinhole-equi`,
//! `pinhole-none`) are accepted as `camera_model` too. Every other field (`rostopic`,
//! `cam_overlaps`, `T_cn_cnm1`, `T_cam_imu`, `timeshift_cam_imu`) is ignored.
//!
//! Writing gives `cam0` with the fields in the sorted order of Kalibr's `yaml.dump` and the
//! lists in flow style. Kalibr has no field for the camera name or the RMS error, so those are
//! not written, and no `rostopic` (add it for `kalibr_calibrate_imu_camera`). A camera Kalibr
//! cannot hold (a skew, a standard model beyond k1 k2 p1 p2, no image size) is refused by
//! [`limitation`] before anything is written. Numbers are the shortest text that reads back to
//! the same f64, with a `.` so that YAML 1.1 readers (PyYAML) take them as floats.

use super::node::{parse_documents, Ctx, Node};
use super::{camera_from_k, shortest_float, Calibration, DeclaredLens};
use crate::camera::{CalibFileError, ImageSize, LensModel};
use std::fmt::Write;

/// The fields of one Kalibr camera (excluded from "did you mean" suggestions).
const KNOWN: [&str; 10] = [
    "camera_model",
    "intrinsics",
    "distortion_model",
    "distortion_coeffs",
    "resolution",
    "rostopic",
    "cam_overlaps",
    "T_cn_cnm1",
    "T_cam_imu",
    "timeshift_cam_imu",
];

/// The fields whose presence makes a map a Kalibr camera.
const CAMERA_MARKERS: [&str; 4] = [
    "camera_model",
    "intrinsics",
    "distortion_model",
    "distortion_coeffs",
];

/// N for a chain key `camN`.
fn camera_index(key: &str) -> Option<u64> {
    let digits = key.strip_prefix("cam")?;
    if digits.is_empty() || !digits.bytes().all(|b| b.is_ascii_digit()) {
        return None;
    }
    digits.parse().ok()
}

fn is_camera(node: &Node) -> bool {
    CAMERA_MARKERS.iter().any(|k| node.get(k).is_some())
}

/// True when a parsed YAML map is a Kalibr camchain (`camN` entries that are cameras) or a
/// single Kalibr camera (`intrinsics` at the top level); a map with `camera_matrix` is an
/// OpenCV or ROS file.
pub(crate) fn looks_like(tree: &Node) -> bool {
    let Node::Map(entries) = tree else {
        return false;
    };
    if tree.get("camera_matrix").is_some() {
        return false;
    }
    tree.get("intrinsics").is_some()
        || entries
            .iter()
            .any(|(k, v)| camera_index(k).is_some() && is_camera(v))
}

pub(crate) fn parse(text: &str, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    let docs = parse_documents(text, ctx.path, "Kalibr camchain YAML")?;
    super::one_calibration(ctx, &docs, |tree| parse_node(tree, ctx))
}

fn parse_node(tree: &Node, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    let Node::Map(entries) = tree else {
        return Err(super::not_calibration(ctx, tree));
    };
    let first = entries
        .iter()
        .filter_map(|(k, v)| camera_index(k).map(|i| (i, k, v)))
        .min_by_key(|(i, _, _)| *i);
    let (prefix, camera) = match first {
        Some((_, key, node)) => {
            if !matches!(node, Node::Map(_)) {
                return Err(ctx.err_type(
                    key,
                    "a Kalibr camera {camera_model, intrinsics, distortion_model, ...}",
                    node,
                ));
            }
            (format!("{key}."), node)
        }
        None if tree.get("intrinsics").is_some() => (String::new(), tree),
        None => return Err(super::not_calibration(ctx, tree)),
    };
    read_camera(ctx, camera, &prefix)
}

/// A list of numbers under `field` (its full name, e.g. `cam0.intrinsics`).
fn numbers(ctx: Ctx<'_>, node: &Node, field: &str) -> Result<Vec<f64>, CalibFileError> {
    match node {
        Node::Seq(items) => items
            .iter()
            .enumerate()
            .map(|(i, v)| ctx.number(v, &format!("{field}[{i}]")))
            .collect(),
        other => Err(ctx.err_type(field, "a list of numbers", other)),
    }
}

/// The distortion model a camera declares: from `distortion_model`, or from the command-line
/// form of `camera_model` (`pinhole-equi`); when both are given they must agree.
fn distortion_model(
    ctx: Ctx<'_>,
    camera: &Node,
    prefix: &str,
) -> Result<(String, &'static str), CalibFileError> {
    let model_field = format!("{prefix}camera_model");
    let model_node = ctx.required(camera, prefix, "camera_model", &KNOWN)?;
    let model = ctx.string(model_node, &model_field)?;
    let implied = match model.as_str() {
        "pinhole" => None,
        "pinhole-radtan" => Some("radtan"),
        "pinhole-equi" => Some("equidistant"),
        "pinhole-none" => Some("none"),
        _ => {
            return Err(ctx.err_type(
                &model_field,
                "pinhole (overcam reads Kalibr's pinhole-radtan, pinhole-equi and \
                 pinhole-none; omni, ds and eucm are not OpenCV camera models)",
                model_node,
            ))
        }
    };
    let field = format!("{prefix}distortion_model");
    let named = match camera.get("distortion_model") {
        Some(node) => Some(ctx.string(node, &field)?),
        None => None,
    };
    let name = match (named, implied) {
        (Some(name), Some(implied)) => {
            let same = name == implied || (implied == "equidistant" && name == "equi");
            if !same {
                return Err(CalibFileError::DistortionModel {
                    path: ctx.path.to_path_buf(),
                    model: name,
                    reason: format!("`{model_field}` is {model}, which means {implied}"),
                });
            }
            name
        }
        (Some(name), None) => name,
        (None, Some(implied)) => implied.to_string(),
        (None, None) => {
            return Err(CalibFileError::MissingField {
                path: ctx.path.to_path_buf(),
                field,
                similar: None,
            })
        }
    };
    let canonical = match name.as_str() {
        "radtan" => "radtan",
        "equidistant" | "equi" => "equidistant",
        "none" => "none",
        "fov" => {
            return Err(CalibFileError::DistortionModel {
                path: ctx.path.to_path_buf(),
                model: name,
                reason: "the FOV (Devernay-Faugeras) model is not one of OpenCV's; overcam \
                         reads radtan, equidistant and none"
                    .to_string(),
            })
        }
        _ => {
            return Err(CalibFileError::DistortionModel {
                path: ctx.path.to_path_buf(),
                model: name,
                reason: "unknown model; overcam reads Kalibr's radtan, equidistant and none"
                    .to_string(),
            })
        }
    };
    Ok((name, canonical))
}

fn read_camera(ctx: Ctx<'_>, camera: &Node, prefix: &str) -> Result<Calibration, CalibFileError> {
    let (name, canonical) = distortion_model(ctx, camera, prefix)?;
    let k_field = format!("{prefix}intrinsics");
    let intrinsics = numbers(
        ctx,
        ctx.required(camera, prefix, "intrinsics", &KNOWN)?,
        &k_field,
    )?;
    let [fu, fv, pu, pv] = intrinsics[..] else {
        return Err(CalibFileError::BadShape {
            path: ctx.path.to_path_buf(),
            field: k_field,
            rows: 1,
            cols: intrinsics.len() as u64,
            expected: "Kalibr's pinhole intrinsics are 4 values [fu, fv, pu, pv]".to_string(),
        });
    };
    let d_field = format!("{prefix}distortion_coeffs");
    let d = match camera.get("distortion_coeffs") {
        Some(node) => numbers(ctx, node, &d_field)?,
        // Kalibr writes `[]` for `none`; an absent list says the same.
        None if canonical == "none" => Vec::new(),
        None => {
            return Err(CalibFileError::MissingField {
                path: ctx.path.to_path_buf(),
                field: d_field,
                similar: None,
            })
        }
    };
    let declared_by = format!("distortion_model: {name}");
    let lens = match canonical {
        "equidistant" => DeclaredLens::fisheye(declared_by),
        _ => {
            let want = if canonical == "radtan" { 4 } else { 0 };
            if d.len() != want {
                return Err(CalibFileError::DistortionModel {
                    path: ctx.path.to_path_buf(),
                    model: name,
                    reason: format!(
                        "`{d_field}` has {} values, but {canonical} takes {}",
                        d.len(),
                        if want == 4 { "4 (k1 k2 p1 p2)" } else { "none" }
                    ),
                });
            }
            DeclaredLens::standard(declared_by)
        }
    };
    let k = [fu, 0.0, pu, 0.0, fv, pv, 0.0, 0.0, 1.0];
    let model = camera_from_k(ctx, &k, &k_field, &d, &d_field, &lens)?;
    let image_size = match camera.get("resolution") {
        None | Some(Node::Null) => None,
        Some(node) => Some(resolution(ctx, node, &format!("{prefix}resolution"))?),
    };
    Ok(Calibration {
        model,
        image_size,
        rms_px: None,
        camera_name: None,
    })
}

/// `resolution: [w, h]` in pixels.
fn resolution(ctx: Ctx<'_>, node: &Node, field: &str) -> Result<ImageSize, CalibFileError> {
    let Node::Seq(items) = node else {
        return Err(ctx.err_type(field, "[width, height] in pixels", node));
    };
    let [w, h] = &items[..] else {
        return Err(ctx.err_type(field, "[width, height] in pixels", node));
    };
    let side = |n: &Node, i: usize| -> Result<u32, CalibFileError> {
        let f = format!("{field}[{i}]");
        let v = ctx.count(n, &f)?;
        u32::try_from(v).map_err(|_| ctx.err_type(&f, "a size below 2^32 pixels", n))
    };
    ImageSize::new(side(w, 0)?, side(h, 1)?).map_err(|source| CalibFileError::InvalidField {
        path: ctx.path.to_path_buf(),
        field: field.to_string(),
        source,
    })
}

/// The standard coefficients Kalibr's radtan can hold: k1 k2 p1 p2, when every later one is
/// zero (OpenCV's 5-vector with k3 fixed at 0 is the same camera).
fn radtan(coeffs: &[f64]) -> Option<&[f64]> {
    match coeffs.len() {
        0 => Some(coeffs),
        n if n >= 4 && coeffs[4..].iter().all(|&c| c == 0.0) => Some(&coeffs[..4]),
        _ => None,
    }
}

/// Why Kalibr cannot hold `cal`, or `None` when it can.
pub(crate) fn limitation(cal: &Calibration) -> Option<String> {
    let k = cal.model.intrinsics;
    if k.skew != 0.0 {
        return Some(format!(
            "Kalibr's pinhole camera has no skew, and this camera's is {}",
            k.skew
        ));
    }
    let d = &cal.model.distortion;
    if !d.is_fisheye() && radtan(d.coeffs()).is_none() {
        return Some(format!(
            "Kalibr's pinhole camera takes radtan (k1 k2 p1 p2) or equidistant (fisheye) \
             distortion, and this camera has {} standard coefficients with a nonzero one \
             beyond p2 (calibrate with k3 fixed at zero for Kalibr)",
            d.coeffs().len()
        ));
    }
    if cal.image_size.is_none() {
        return Some(
            "Kalibr requires the resolution, and this calibration has no image size".into(),
        );
    }
    None
}

fn list(values: &[f64]) -> String {
    let items: Vec<String> = values.iter().map(|&v| shortest_float(v)).collect();
    format!("[{}]", items.join(", "))
}

pub(crate) fn format(cal: &Calibration) -> String {
    let k = cal.model.intrinsics;
    let d = &cal.model.distortion;
    let (model, coeffs) = match d.lens() {
        LensModel::Fisheye => ("equidistant", d.coeffs()),
        LensModel::Standard => match radtan(d.coeffs()) {
            Some([]) => ("none", &[][..]),
            Some(c) => ("radtan", c),
            // Not representable (see `limitation`): the first four, as radtan reads them.
            None => ("radtan", &d.coeffs()[..4.min(d.coeffs().len())]),
        },
    };
    let mut out = String::from("cam0:\n");
    out.push_str("  cam_overlaps: []\n");
    out.push_str("  camera_model: pinhole\n");
    let _ = writeln!(out, "  distortion_coeffs: {}", list(coeffs));
    let _ = writeln!(out, "  distortion_model: {model}");
    let _ = writeln!(out, "  intrinsics: {}", list(&[k.fx, k.fy, k.cx, k.cy]));
    if let Some(size) = cal.image_size {
        let _ = writeln!(out, "  resolution: [{}, {}]", size.width, size.height);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chain_keys_are_cam_and_digits() {
        assert_eq!(camera_index("cam0"), Some(0));
        assert_eq!(camera_index("cam12"), Some(12));
        for key in ["cam", "cam+1", "cam-1", "camera0", "cam0a", "Cam0"] {
            assert_eq!(camera_index(key), None, "{key}");
        }
    }

    #[test]
    fn radtan_holds_trailing_zeros_only() {
        assert_eq!(radtan(&[]), Some(&[][..]));
        assert_eq!(
            radtan(&[0.1, 0.2, 0.3, 0.4]),
            Some(&[0.1, 0.2, 0.3, 0.4][..])
        );
        assert_eq!(
            radtan(&[0.1, 0.2, 0.3, 0.4, -0.0]),
            Some(&[0.1, 0.2, 0.3, 0.4][..])
        );
        assert_eq!(radtan(&[0.1, 0.2, 0.3, 0.4, 1e-9]), None);
    }
}
