//! `overcam cameras`: the webcams nokhwa can open, one JSON line each.

use anyhow::Context;
use nokhwa::utils::ApiBackend;
use std::io::Write;
use std::process::ExitCode;

/// Arguments of `overcam cameras` (none yet).
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Lists the cameras as JSON lines `{"index": .., "name": .., "description": ..}`.
pub fn run(_args: &Args) -> anyhow::Result<ExitCode> {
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
