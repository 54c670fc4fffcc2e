//! The `bipose` command line: argument parsing and progress display only.

use clap::Parser;

/// bipose: 6D object pose estimation from an RGB-D crop and the object's CAD model.
#[derive(Parser, Debug)]
#[command(version, about)]
struct Cli {}

fn main() -> anyhow::Result<()> {
    let _cli = Cli::parse();
    Ok(())
}
