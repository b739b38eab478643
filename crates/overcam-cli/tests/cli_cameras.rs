//! `overcam cameras` (feature `camera`): runs on a machine with or without webcams, prints one
//! JSON object per camera and exits 0. Without the feature the subcommand is still there and
//! says which build it needs (exit code 2), instead of "unrecognized subcommand".

use std::process::Command;

#[cfg(not(feature = "camera"))]
#[test]
fn cameras_without_the_feature_names_the_build_it_needs() {
    let out = Command::new(env!("CARGO_BIN_EXE_overcam"))
        .arg("cameras")
        .output()
        .expect("run overcam");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{stderr}");
    assert!(stderr.contains("--features camera"), "{stderr}");
    assert!(!stderr.contains("unrecognized"), "{stderr}");
    assert!(out.stdout.is_empty());
    let help = Command::new(env!("CARGO_BIN_EXE_overcam"))
        .arg("--help")
        .output()
        .expect("run overcam");
    let help = String::from_utf8_lossy(&help.stdout);
    assert!(
        help.lines().any(|l| l.trim_start().starts_with("cameras")),
        "{help}"
    );
}

#[cfg(feature = "camera")]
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
