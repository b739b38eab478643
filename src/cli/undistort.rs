//! `overcam undistort` (being written).

use std::process::ExitCode;

/// Arguments of `overcam undistort`.
#[derive(Debug, clap::Args)]
pub struct Args {}

/// Runs the subcommand.
pub fn run(_args: &Args) -> anyhow::Result<ExitCode> {
    anyhow::bail!("not implemented yet")
}
