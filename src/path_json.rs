//! File names in JSON output.
//!
//! A Unix file name is bytes and need not be UTF-8, but a JSON string must be, so serializing
//! such a `Path` fails (and `serde_json::json!` panics on it). Every path the commands and the
//! tracker print goes through [`insert`]: it is shown with U+FFFD in place of each invalid
//! byte (`to_string_lossy`), and the object holding it gets `"path_lossy": true`, so a reader
//! knows that this name cannot be used to open the file.

use serde_json::Value;
use std::path::Path;

/// The field set to `true` in an object whose path was shown lossily.
pub const LOSSY_FIELD: &str = "path_lossy";

/// The path as a JSON string (lossy when it is not UTF-8, see the module doc).
pub fn to_json(path: &Path) -> Value {
    Value::String(path.to_string_lossy().into_owned())
}

/// True when `path` is not valid UTF-8, so that [`to_json`] changes it.
pub fn is_lossy(path: &Path) -> bool {
    path.to_str().is_none()
}

/// Sets `obj[key]` to `path` ([`to_json`]) and, when the path is not UTF-8,
/// `obj["path_lossy"]` to `true`. `obj` should be an object; anything else is left as it is.
pub fn insert(obj: &mut Value, key: &str, path: &Path) {
    let Some(map) = obj.as_object_mut() else {
        return;
    };
    map.insert(key.to_string(), to_json(path));
    if is_lossy(path) {
        map.insert(LOSSY_FIELD.to_string(), Value::Bool(true));
    }
}

/// `fields` with `path` inserted under `key` ([`insert`]).
pub fn with(mut fields: Value, key: &str, path: &Path) -> Value {
    insert(&mut fields, key, path);
    fields
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_utf8_path_is_shown_as_is_and_not_flagged() {
        let v = with(serde_json::json!({"n": 1}), "image", Path::new("a/b.png"));
        assert_eq!(v, serde_json::json!({"n": 1, "image": "a/b.png"}));
    }

    #[cfg(unix)]
    #[test]
    fn a_non_utf8_path_is_shown_lossily_and_flagged() {
        use std::os::unix::ffi::OsStrExt;
        let p = Path::new(std::ffi::OsStr::from_bytes(b"x\xff.png"));
        let v = with(serde_json::json!({}), "image", p);
        assert_eq!(
            v,
            serde_json::json!({"image": "x\u{FFFD}.png", "path_lossy": true})
        );
    }
}
