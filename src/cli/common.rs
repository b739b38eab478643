//! Helpers shared by the subcommands: per-input error reports and exit codes.

use std::path::Path;
use std::process::ExitCode;

/// True when the error chain contains a broken pipe (`overcam ... | head`), which is not a
/// failure.
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

/// Collects per-input failures so that one bad input is reported and the rest still run.
#[derive(Debug, Default)]
pub struct Failures {
    count: usize,
}

impl Failures {
    /// Reports one failed input on stderr, naming it.
    pub fn report(&mut self, input: &Path, err: &dyn std::fmt::Display) {
        eprintln!("overcam: {}: {err:#}", input.display());
        self.count += 1;
    }

    /// Exit code 1 if any input failed, else 0.
    pub fn exit_code(&self) -> ExitCode {
        if self.count == 0 {
            ExitCode::SUCCESS
        } else {
            ExitCode::from(1)
        }
    }
}
