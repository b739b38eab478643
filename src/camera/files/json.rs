//! overcam's JSON calibration format.
//!
//! ```json
//! {
//!   "schema_version": 1,
//!   "image_size": { "width": 1920, "height": 1080 },
//!   "camera_matrix": [[1358.61, 0.0, 974.28], [0.0, 1345.15, 587.13], [0.0, 0.0, 1.0]],
//!   "dist_coeffs": [-0.3419, 0.1201, -0.0010, -0.0004, -0.0241],
//!   "rms_px": 0.41,
//!   "camera_name": "overhead"
//! }
//! ```
//! - `schema_version` (required): 1.
//! - `model` (optional, may be null): `"standard"` (OpenCV's `calibrateCamera` model, the
//!   default) or `"fisheye"` (`cv::fisheye`, Kannala-Brandt). Written only for a fisheye
//!   camera, so that standard files stay readable by builds that predate the field (which
//!   reject unknown fields, and so also refuse a fisheye file rather than misread it).
//! - `camera_matrix` (required): K as 3 rows of 3 numbers, `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]`
//!   in pixels.
//! - `dist_coeffs` (required): for the standard model OpenCV's vector, 0, 4, 5, 8, 12 or 14
//!   numbers (k1 k2 p1 p2 [k3 [k4 k5 k6 [s1 s2 s3 s4 [tau_x tau_y]]]]); for the fisheye model
//!   exactly 4 (k1 k2 k3 k4).
//! - `image_size` (optional, may be null): pixels.
//! - `rms_px` (optional, may be null): RMS reprojection error of the calibration, pixels.
//! - `camera_name` (optional, may be null).
//!
//! Any other field is an error (with a "did you mean" hint), so that a misspelt optional field
//! is not silently dropped. Numbers are written as the shortest text that reads back to the
//! same f64.

use super::node::{closest, parse_tree, Ctx, Node};
use super::{camera_from_k, rms, shortest_float, Calibration, DeclaredLens};
use crate::camera::{CalibFileError, ImageSize, LensModel};
use std::fmt::Write;

/// The `schema_version` this build reads and writes.
pub const JSON_SCHEMA_VERSION: u32 = 1;

const FIELDS: [&str; 7] = [
    "schema_version",
    "model",
    "image_size",
    "camera_matrix",
    "dist_coeffs",
    "rms_px",
    "camera_name",
];

pub(crate) fn parse(text: &str, ctx: Ctx<'_>) -> Result<Calibration, CalibFileError> {
    // JSON is YAML 1.2 flow syntax; serde-saphyr parses floats exactly (see node.rs).
    let tree = parse_tree(text, ctx.path, "JSON")?;
    if tree.get("camera_matrix").is_none() && tree.get("schema_version").is_none() {
        // Some other JSON document (a marker layout, a config): say what it has.
        return Err(super::not_calibration(ctx, &tree));
    }
    if let Node::Map(entries) = &tree {
        for (key, _) in entries {
            if !FIELDS.contains(&key.as_str()) {
                return Err(CalibFileError::UnknownField {
                    path: ctx.path.to_path_buf(),
                    field: key.clone(),
                    similar: closest(key, FIELDS),
                });
            }
        }
    } else {
        return Err(super::not_calibration(ctx, &tree));
    }
    let version = ctx.required(&tree, "", "schema_version", &FIELDS)?;
    if !matches!(version, Node::Int(v) if *v == i128::from(JSON_SCHEMA_VERSION)) {
        return Err(CalibFileError::SchemaVersion {
            path: ctx.path.to_path_buf(),
            found: match version {
                Node::Int(v) => v.to_string(),
                other => other.describe(),
            },
            supported: JSON_SCHEMA_VERSION,
        });
    }

    let k_node = ctx.required(&tree, "", "camera_matrix", &FIELDS)?;
    let rows = match k_node {
        Node::Seq(rows) => rows,
        other => {
            return Err(ctx.err_type("camera_matrix", "3 rows of 3 numbers", other));
        }
    };
    let shape_err = |cols: u64| CalibFileError::BadShape {
        path: ctx.path.to_path_buf(),
        field: "camera_matrix".to_string(),
        rows: rows.len() as u64,
        cols,
        expected: "a camera matrix is 3 rows of 3 numbers".to_string(),
    };
    let mut k = Vec::with_capacity(9);
    for (r, row) in rows.iter().enumerate() {
        let Node::Seq(cols) = row else {
            return Err(ctx.err_type(&format!("camera_matrix[{r}]"), "a row of 3 numbers", row));
        };
        if rows.len() != 3 || cols.len() != 3 {
            return Err(shape_err(cols.len() as u64));
        }
        for (c, v) in cols.iter().enumerate() {
            k.push(ctx.number(v, &format!("camera_matrix[{r}][{c}]"))?);
        }
    }
    if rows.len() != 3 {
        return Err(shape_err(0));
    }

    let d = match ctx.required(&tree, "", "dist_coeffs", &FIELDS)? {
        Node::Seq(items) => items
            .iter()
            .enumerate()
            .map(|(i, v)| ctx.number(v, &format!("dist_coeffs[{i}]")))
            .collect::<Result<Vec<f64>, _>>()?,
        other => return Err(ctx.err_type("dist_coeffs", "a list of numbers", other)),
    };
    let lens = match tree.get("model") {
        None | Some(Node::Null) => DeclaredLens::standard("no \"model\" field"),
        Some(Node::Str(s)) if s == LensModel::Standard.name() => {
            DeclaredLens::standard("\"model\": \"standard\"")
        }
        Some(Node::Str(s)) if s == LensModel::Fisheye.name() => {
            DeclaredLens::fisheye("\"model\": \"fisheye\"")
        }
        Some(other) => {
            return Err(ctx.err_type("model", "\"standard\" or \"fisheye\"", other));
        }
    };
    let model = camera_from_k(ctx, &k, "camera_matrix", &d, "dist_coeffs", &lens)?;

    let image_size = match tree.get("image_size") {
        None | Some(Node::Null) => None,
        Some(node @ Node::Map(_)) => {
            const SIZE: [&str; 2] = ["width", "height"];
            for key in node.keys() {
                if !SIZE.contains(&key) {
                    return Err(CalibFileError::UnknownField {
                        path: ctx.path.to_path_buf(),
                        field: format!("image_size.{key}"),
                        similar: closest(key, SIZE).map(|s| format!("image_size.{s}")),
                    });
                }
            }
            let side = |name: &str| -> Result<u32, CalibFileError> {
                let field = format!("image_size.{name}");
                let n = ctx.required(node, "image_size.", name, &SIZE)?;
                let v = ctx.count(n, &field)?;
                u32::try_from(v).map_err(|_| ctx.err_type(&field, "a size below 2^32 pixels", n))
            };
            let (w, h) = (side("width")?, side("height")?);
            Some(
                ImageSize::new(w, h).map_err(|source| CalibFileError::InvalidField {
                    path: ctx.path.to_path_buf(),
                    field: "image_size".to_string(),
                    source,
                })?,
            )
        }
        Some(other) => {
            return Err(ctx.err_type("image_size", "{\"width\": W, \"height\": H}", other))
        }
    };
    let camera_name = match tree.get("camera_name") {
        None | Some(Node::Null) => None,
        Some(Node::Str(s)) => Some(s.clone()),
        Some(other) => return Err(ctx.err_type("camera_name", "a string", other)),
    };
    Ok(Calibration {
        model,
        image_size,
        rms_px: rms(ctx, tree.get("rms_px"), "rms_px")?,
        camera_name,
    })
}

/// A JSON number (non-finite values, which JSON cannot hold, become `null`).
fn number(v: f64) -> String {
    if v.is_finite() {
        shortest_float(v)
    } else {
        "null".to_string()
    }
}

pub(crate) fn format(cal: &Calibration) -> String {
    let mut out = String::from("{\n");
    let _ = writeln!(out, "  \"schema_version\": {JSON_SCHEMA_VERSION},");
    if cal.model.distortion.is_fisheye() {
        let _ = writeln!(out, "  \"model\": \"{}\",", LensModel::Fisheye.name());
    }
    if let Some(size) = cal.image_size {
        let _ = writeln!(
            out,
            "  \"image_size\": {{ \"width\": {}, \"height\": {} }},",
            size.width, size.height
        );
    }
    let k = cal.model.intrinsics.matrix();
    let rows: Vec<String> = (0..3)
        .map(|r| {
            let cols: Vec<String> = (0..3).map(|c| number(k[(r, c)])).collect();
            format!("    [{}]", cols.join(", "))
        })
        .collect();
    let _ = writeln!(out, "  \"camera_matrix\": [\n{}\n  ],", rows.join(",\n"));
    let d: Vec<String> = cal
        .model
        .distortion
        .coeffs()
        .iter()
        .map(|&v| number(v))
        .collect();
    let mut tail = vec![format!("  \"dist_coeffs\": [{}]", d.join(", "))];
    if let Some(rms) = cal.rms_px {
        tail.push(format!("  \"rms_px\": {}", number(rms)));
    }
    if let Some(name) = &cal.camera_name {
        let quoted = super::node::quoted(name);
        tail.push(format!("  \"camera_name\": {quoted}"));
    }
    out.push_str(&tail.join(",\n"));
    out.push_str("\n}\n");
    out
}
