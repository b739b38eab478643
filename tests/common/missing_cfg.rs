//! Build-script half of the skip rule: which inputs of the cross-checks are missing on this
//! machine, as `cfg(overcam_missing = "...")`, so that a test whose inputs are missing is
//! compiled `#[ignore]`d with the reason and `cargo test` counts it as ignored, never as passed.
//! Under `CI=true` nothing is marked missing: the test runs and fails on the missing input
//! (`common::missing`). Included by path from the build scripts of `crates/overcam-tests`
//! and `crates/overcam-cli`.
//!
//! Values: `data` (the shared photographs, `OVERCAM_DATA`), `venv` (`.venv/bin/python`, the
//! pinned OpenCV), `opencv:<area>` (`target/opencv/<area>/done`, or under `OVERCAM_OPENCV`),
//! one per `tests/opencv/xc_<area>.py`.

use std::path::{Path, PathBuf};

/// Prints the `cargo::` lines for a crate whose manifest is in `manifest_dir`.
pub fn emit(manifest_dir: &Path) {
    let root = manifest_dir
        .ancestors()
        .find(|dir| dir.join("Cargo.lock").is_file())
        .unwrap_or(manifest_dir)
        .to_path_buf();
    for var in ["CI", "OVERCAM_DATA", "OVERCAM_OPENCV"] {
        println!("cargo::rerun-if-env-changed={var}");
    }
    let mut areas: Vec<String> = std::fs::read_dir(root.join("tests/opencv"))
        .map(|dir| {
            dir.filter_map(|e| e.ok()?.file_name().into_string().ok())
                .filter_map(|n| Some(n.strip_prefix("xc_")?.strip_suffix(".py")?.to_string()))
                .collect()
        })
        .unwrap_or_default();
    areas.sort();
    println!(
        "cargo::rerun-if-changed={}",
        root.join("tests/opencv").display()
    );
    let values: Vec<String> = ["data".to_string(), "venv".to_string()]
        .into_iter()
        .chain(areas.iter().map(|a| format!("opencv:{a}")))
        .map(|v| format!("\"{v}\""))
        .collect();
    println!(
        "cargo::rustc-check-cfg=cfg(overcam_missing, values({}))",
        values.join(", ")
    );

    let in_ci = std::env::var("CI").is_ok_and(|v| v == "true");
    let data = std::env::var_os("OVERCAM_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/data"));
    let fixtures = std::env::var_os("OVERCAM_OPENCV")
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("target/opencv"));
    // Watched so that a fixture run (which rewrites this folder) re-evaluates everything; it
    // is created empty so that the watch does not make cargo rerun this script on every build
    // (a missing watched path counts as changed). The data and the venv are watched where they
    // exist; they are made before the fixtures, whose run then triggers the re-evaluation.
    let _ = std::fs::create_dir_all(&fixtures);
    println!("cargo::rerun-if-changed={}", fixtures.display());
    let venv = root.join(".venv/bin/python");
    for watched in [data.join("README.md"), venv.clone()] {
        if watched.is_file() {
            println!("cargo::rerun-if-changed={}", watched.display());
        }
    }
    if in_ci {
        return;
    }
    let mut missing = Vec::new();
    if !data.join("README.md").is_file() {
        missing.push("data".to_string());
    }
    if !venv.is_file() {
        missing.push("venv".to_string());
    }
    for area in &areas {
        if !fixtures.join(area).join("done").is_file() {
            missing.push(format!("opencv:{area}"));
        }
    }
    for m in &missing {
        println!("cargo::rustc-cfg=overcam_missing=\"{m}\"");
    }
    if !missing.is_empty() {
        println!(
            "cargo::warning={} cross-check input(s) missing ({}): the tests that need them are \
             ignored; `bash tests/run.sh` makes them all",
            missing.len(),
            missing.join(", ")
        );
    }
}
