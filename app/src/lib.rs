//! The `hvs` command-line program: argument definitions and one module per subcommand.
//!
//! [`run`] executes a parsed command line, writing its output to any `Write`, so tests can run
//! commands in-process.

use std::io::Write;

pub mod cli;
pub mod compare;
pub mod detect;
pub mod frames;
pub mod inspect;
pub mod plots;
pub mod run;
pub mod servo_camera;
pub mod snapshot;

/// Runs one parsed command line.
pub fn run(cli: &cli::Cli, out: &mut dyn Write) -> anyhow::Result<()> {
    match &cli.command {
        cli::Command::Inspect(args) => inspect::run(args, out),
        cli::Command::Detect(args) => detect::run(args, out),
        cli::Command::Snapshot(args) => snapshot::run(args, out),
        cli::Command::ServoCamera(args) => servo_camera::run(args, out),
        cli::Command::Run(args) => run::run(args, out),
        cli::Command::Compare(args) => compare::run(args, out),
    }
}
