//! `overcam cameras` (feature `camera`): runs on a machine with or without webcams, prints one
//! JSON object per camera and exits 0.
#![cfg(feature = "camera")]

use std::process::Command;

#[test]
fn cameras_lists_json_lines_and_exits_zero() {
    let out = Command::new(env!("CARGO_BIN_EXE_overcam"))
        .arg("cameras")
        .output()
        .expect("run overcam");
    let stdout = String::from_utf8_lossy(&out.stdout);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        out.status.success(),
        "exit {:?}; stderr: {stderr}",
        out.status
    );
    for line in stdout.lines() {
        let v: serde_json::Value =
            serde_json::from_str(line).unwrap_or_else(|e| panic!("not JSON: {line}: {e}"));
        assert!(
            v.get("index").is_some() && v.get("name").is_some(),
            "{line}"
        );
    }
    if stdout.is_empty() {
        assert!(stderr.contains("no cameras found"), "stderr: {stderr}");
    }
}
