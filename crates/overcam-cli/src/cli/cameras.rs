//! `overcam cameras`: the webcams nokhwa can open, one JSON line each. Without the `camera`
//! cargo feature the subcommand is still there, so that it says which build it needs (exit
//! code 2) instead of clap's "unrecognized subcommand".

use std::process::ExitCode;

/// Arguments of `overcam cameras` (none yet).
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Without the `camera` feature: the build it needs.
#[cfg(not(feature = "camera"))]
pub fn run(_args: &Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!(
        "overcam cameras needs overcam built with the `camera` feature: cargo build --release \
         --features camera (needs libclang-dev)"
    )
}

/// Lists the cameras as JSON lines `{"index": .., "name": .., "description": ..}`.
#[cfg(feature = "camera")]
pub fn run(_args: &Args) -> anyhow::Result<ExitCode> {
    use anyhow::Context;
    use nokhwa::utils::ApiBackend;
    use std::io::Write;

    let cameras = nokhwa::query(ApiBackend::Auto).context("cannot list cameras")?;
    let mut out = std::io::stdout().lock();
    for cam in &cameras {
        let line = serde_json::json!({
            "index": cam.index().to_string(),
            "name": cam.human_name(),
            "description": cam.description(),
        });
        writeln!(out, "{line}")?;
    }
    if cameras.is_empty() {
        eprintln!("overcam: no cameras found");
    }
    Ok(ExitCode::SUCCESS)
}
