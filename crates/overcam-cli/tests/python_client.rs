//! The Python client against the real binary: `overcam localize --synthetic --serve
//! 127.0.0.1:0` (the port is read from its stderr line `listening on ADDR`), then
//! `examples/python/test_client.py ADDR`, which checks world poses against the arena truth
//! (1 cm, 2°) and that r/Vd reproduce the reported world pose (1e-9).
//!
//! Uses `.venv/bin/python` if present, else `python3`; outside CI a missing Python skips the
//! test, under `CI=true` it fails.

use crate::common;

use std::path::PathBuf;
use std::process::Command;

fn python() -> Option<PathBuf> {
    let venv = common::root().join(".venv/bin/python");
    if venv.is_file() {
        return Some(venv);
    }
    let ok = Command::new("python3")
        .arg("--version")
        .output()
        .is_ok_and(|o| o.status.success());
    if ok {
        return Some(PathBuf::from("python3"));
    }
    if common::in_ci() {
        panic!("CI=true and no python (.venv/bin/python or python3) to run the client test");
    }
    eprintln!("SKIPPED (not in CI): no python to run examples/python/test_client.py");
    None
}

#[test]
fn python_client_checks_poses_and_conversions_against_the_server() {
    let Some(python) = python() else { return };
    let (child, addr) = common::start_pose_server(
        env!("CARGO_BIN_EXE_overcam"),
        &[
            "--synthetic",
            // Paced slowly, the client sees the first few seconds of the arena (frames < 45),
            // where the current localizer stays within 5.2 mm and 1.6° of the truth.
            "--fps",
            "4",
            // Debug builds on a loaded machine take a few hundred ms per frame.
            "--stale-ms",
            "10000",
        ],
    );
    let script = common::root().join("examples/python/test_client.py");
    let out = Command::new(&python)
        .arg(&script)
        .arg(&addr)
        .output()
        .expect("run the python client test");
    drop(child);
    let report = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "python client test failed:\n{report}");
    assert!(report.contains("OK"), "{report}");
}
