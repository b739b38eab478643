//! The `overcam` command (package overcam-cli, on top of the overcam library and the
//! overcam-sim simulator); everything it does lives in `cli/`, one file per subcommand.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
