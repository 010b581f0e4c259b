//! `hvs`: whole-body hybrid visual servoing of a mobile manipulator, from the command line.

use std::io::Write;
use std::process::ExitCode;

use clap::Parser;

fn main() -> ExitCode {
    let cli = hvs::cli::Cli::parse();
    let stdout = std::io::stdout();
    let mut out = stdout.lock();
    match hvs::run(&cli, &mut out) {
        Ok(()) => {
            let _ = out.flush();
            ExitCode::SUCCESS
        }
        Err(e) => {
            let _ = out.flush();
            eprintln!("hvs: error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
