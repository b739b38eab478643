//! The library stays a library: `cargo add overcam` must compile no plotting, font, PDF,
//! Python or command-line crate (those belong to `crates/overcam-sim`, `crates/overcam-cli`
//! and `crates/overcam-py`). Asks `cargo tree --offline` (Cargo.lock and the crates already
//! downloaded, no network) for the library's own dependency tree on this platform: normal and
//! build dependencies, every feature of the library on (`camera` included), the features
//! resolved for the library alone as `cargo add overcam` would (`cargo metadata` would unify
//! them with the other members').

use crate::common;
use std::collections::BTreeSet;
use std::process::Command;

/// Crates of the command line, the plots, the fonts and the Python bindings, by name (prefixes end in `-` or `_`).
const FORBIDDEN: &[&str] = &[
    "clap",
    "clap_",
    "anyhow",
    "indicatif",
    "console",
    "plotters",
    "plotters-",
    "font8x8",
    "pdf-writer",
    "ab_glyph",
    "ab_glyph_",
    "ttf-parser",
    "owned_ttf_parser",
    "fontdue",
    "rusttype",
    "font-kit",
    "freetype",
    "fontconfig",
    "overcam-sim",
    "overcam-cli",
    "overcam-tools",
    "overcam-py",
    "pyo3",
    "pyo3-",
    "numpy",
    "jpeg-encoder",
];

fn forbidden(name: &str) -> bool {
    FORBIDDEN.iter().any(|f| {
        if f.ends_with('-') || f.ends_with('_') {
            name.starts_with(f)
        } else {
            name == *f
        }
    })
}

/// The names of the packages the library needs to build.
fn library_tree() -> BTreeSet<String> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(cargo)
        .args(["tree", "--offline", "-p", "overcam", "-e", "normal,build"])
        .args(["--all-features", "--prefix", "none", "--format", "{p}"])
        .arg("--manifest-path")
        .arg(common::root().join("Cargo.toml"))
        .output()
        .expect("run cargo tree");
    assert!(
        out.status.success(),
        "cargo tree failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.split_whitespace().next())
        .map(str::to_owned)
        .collect()
}

#[test]
fn the_library_compiles_no_plotting_font_or_cli_crate() {
    let tree = library_tree();
    // The tree is the library's: its own dependencies are in it.
    for needed in ["overcam", "image", "nalgebra", "serde_json", "nokhwa"] {
        assert!(tree.contains(needed), "{needed} missing from {tree:?}");
    }
    let bad: Vec<&String> = tree.iter().filter(|n| forbidden(n)).collect();
    assert!(
        bad.is_empty(),
        "the overcam library depends on {bad:?}: that use belongs in overcam-sim or overcam-cli"
    );
}
