//! The `bipose` command line: [`args`] (clap derive, `--help`), [`commands`] (options → the
//! application crate `bipose_app` → the printed report) and [`progress`] (bars and epoch lines).

mod args;
mod commands;
mod progress;

use clap::Parser;

fn main() -> std::process::ExitCode {
    commands::run(args::Cli::parse())
}
