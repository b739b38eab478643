//! `overcam detect` on the fixtures of `tests/opencv_candidates.rs` (area `candidates`,
//! from `tests/opencv/xc_candidates.py`): the rejected candidates printed are OpenCV's
//! `rejectedImgPoints` exactly, and `--dict auto` picks a dictionary of the set's kind.
use crate::common;

use serde_json::Value;
use std::collections::HashSet;

fn fixture() -> Option<(std::path::PathBuf, Value)> {
    let dir = common::opencv_dir("candidates")?;
    let json = common::read_json(&dir.join("images.json"));
    Some((dir, json))
}

/// The command line's `detect --rejected` prints OpenCV's `rejectedImgPoints` exactly (default
/// parameters, integer corners, the same order), and `--dict auto`, told nothing of the set,
/// picks a dictionary of the set's kind that finds every marker OpenCV finds with the set's.
#[cfg_attr(
    overcam_missing = "opencv:candidates",
    ignore = "needs target/opencv/candidates: bash tests/run.sh"
)]
#[test]
fn detect_cli_rejected_corners_and_dict_auto_agree_with_opencv() {
    let Some((dir, json)) = fixture() else { return };
    let run = |args: &[&std::ffi::OsStr]| -> Value {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_overcam"))
            .arg("detect")
            .args(args)
            .output()
            .expect("run overcam");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8_lossy(&out.stdout);
        serde_json::from_str(text.lines().next().expect("one line")).unwrap()
    };
    let kind = |name: &str| -> String {
        let name = name.to_ascii_lowercase();
        let name = name.trim_start_matches("dict_").to_string();
        match name.split_once('_') {
            Some((size, _)) if size.contains('x') => size.to_string(),
            _ => name,
        }
    };
    for img in json["images"].as_array().unwrap() {
        let name = img["name"].as_str().unwrap();
        let png = dir.join(format!("images/{name}.png"));
        let dict = img["dictionary"].as_str().unwrap();
        let line = run(&[
            "--dict".as_ref(),
            dict.as_ref(),
            "--refine".as_ref(),
            "none".as_ref(),
            "--opencv-parity".as_ref(),
            "--rejected".as_ref(),
            png.as_os_str(),
        ]);
        let as_f64 = |v: &Value| -> Vec<Vec<(f64, f64)>> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|q| {
                    q.as_array()
                        .unwrap()
                        .iter()
                        .map(|p| (p[0].as_f64().unwrap(), p[1].as_f64().unwrap()))
                        .collect()
                })
                .collect()
        };
        let ours = as_f64(&line["rejected_corners"]);
        let theirs = as_f64(&img["rejected"]);
        assert_eq!(ours.len(), theirs.len(), "{name}: rejected count");
        assert_eq!(ours, theirs, "{name}: rejected corners");
        assert_eq!(line["rejected"], theirs.len(), "{name}");

        let auto = run(&["--dict".as_ref(), "auto".as_ref(), png.as_os_str()]);
        let chosen = auto["dictionary"].as_str().unwrap();
        assert_eq!(
            kind(chosen),
            kind(dict),
            "{name}: auto chose {chosen} for a {dict} set"
        );
        let found: HashSet<u64> = auto["markers"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m["id"].as_u64().unwrap())
            .collect();
        for id in img["ids"].as_array().unwrap() {
            let id = id.as_u64().unwrap();
            assert!(
                found.contains(&id),
                "{name}: OpenCV's marker {id} ({dict}) is not found with {chosen}"
            );
        }
        eprintln!(
            "{name}: {} rejected as OpenCV; auto chose {chosen} for {dict}",
            ours.len()
        );
    }
}
