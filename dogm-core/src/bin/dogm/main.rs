//! `dogm`: the dogm-core command line — generate the synthetic dataset, inspect data, run the DOGM.

mod inspect;
mod run;
mod synth;

use clap::{Parser, Subcommand};

/// Radar-centric Dynamic Occupancy Grid Mapping on nuScenes-format data.
#[derive(Debug, Parser)]
#[command(name = "dogm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Write a synthetic dataset in the nuScenes on-disk format.
    Synth(synth::Args),
    /// Print decoded `.pcd` points or a scene summary.
    #[command(subcommand)]
    Inspect(inspect::Command),
    /// Run the DOGM over one scene and write grids, images and objects.
    Run(run::Args),
}

fn main() -> anyhow::Result<()> {
    dogm_core::io::init_tracing("info");
    let cli = Cli::parse();
    match cli.command {
        Command::Synth(a) => synth::run(a),
        Command::Inspect(c) => inspect::run(c),
        Command::Run(a) => run::run(a),
    }
}
