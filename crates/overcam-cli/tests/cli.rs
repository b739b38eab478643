//! The command line as a whole: `--help` lists the subcommands that exist, `--version` works,
//! a bad subcommand is a usage error.

use std::process::Command;

fn overcam(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_overcam"))
        .args(args)
        .output()
        .expect("run overcam")
}

#[test]
fn help_lists_subcommands() {
    let out = overcam(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    // `cameras` too without the `camera` feature: it then says which build it needs.
    for cmd in ["undistort", "marker", "cameras"] {
        assert!(text.contains(cmd), "--help does not list {cmd}:\n{text}");
    }
}

#[test]
fn version_prints_the_crate_version() {
    let out = overcam(&["--version"]);
    assert!(out.status.success());
    assert_eq!(
        String::from_utf8_lossy(&out.stdout).trim(),
        format!("overcam {}", env!("CARGO_PKG_VERSION"))
    );
}

#[test]
fn unknown_subcommand_is_a_usage_error() {
    let out = overcam(&["frobnicate"]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("frobnicate"));
}
