//! `hvs`: whole-body hybrid visual servoing of a mobile manipulator, from the command line.

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = hvs::cli::Cli::parse();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match hvs::run(&cli, &mut out) {
        Ok(outcome) => {
            let _ = out.flush();
            ExitCode::from(outcome.exit_code())
        }
        Err(e) => {
            let _ = out.flush();
            eprintln!("hvs: error: {e:#}");
            ExitCode::from(hvs::ERROR_EXIT_CODE)
        }
    }
}
