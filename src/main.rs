//! The `overcam` command; everything it does lives in `cli/`, one file per subcommand.

mod cli;

fn main() -> std::process::ExitCode {
    cli::main()
}
