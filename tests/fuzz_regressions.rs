//! Replays the fuzz regression corpus on the stable toolchain: every file in
//! `fuzz/regressions/<target>/` goes through `overcam::fuzzing::<target>` (the body of the
//! cargo-fuzz target of that name), and none may panic. The corpus holds the minimized
//! inputs of fuzzing runs and hand-made inputs for bugs fixed earlier (see
//! `fuzz/regressions/README.md`); `scripts/fuzz.sh` is how it grows.
//!
//! No tolerances: the check is "no panic", per file, and every failing file is named.

use crate::common;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};

fn regressions_dir() -> PathBuf {
    common::root().join("fuzz/regressions")
}

/// The files of one target's folder, sorted by name.
fn inputs(dir: &Path) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|entry| entry.expect("directory entry").path())
        .filter(|p| p.is_file())
        .collect();
    files.sort();
    files
}

#[test]
fn every_fuzz_regression_input_runs_without_panic() {
    let root = regressions_dir();
    let mut failures = Vec::new();
    let mut replayed = 0;
    for &(name, run) in overcam::fuzzing::TARGETS {
        let dir = root.join(name);
        let files = inputs(&dir);
        assert!(!files.is_empty(), "{}: no regression inputs", dir.display());
        for file in files {
            let data = std::fs::read(&file).unwrap_or_else(|e| panic!("{}: {e}", file.display()));
            if catch_unwind(AssertUnwindSafe(|| run(&data))).is_err() {
                failures.push(format!(
                    "{name}/{}",
                    file.file_name().unwrap().to_string_lossy()
                ));
            }
            replayed += 1;
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {replayed} fuzz regression inputs panicked: {}",
        failures.len(),
        failures.join(", ")
    );
}

#[test]
fn every_regression_folder_is_a_fuzz_target() {
    for entry in std::fs::read_dir(regressions_dir()).expect("fuzz/regressions") {
        let path = entry.expect("directory entry").path();
        if path.is_dir() {
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            assert!(
                overcam::fuzzing::target(&name).is_some(),
                "fuzz/regressions/{name} has no target in overcam::fuzzing::TARGETS"
            );
        }
    }
}
