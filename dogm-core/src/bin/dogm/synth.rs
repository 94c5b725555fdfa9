//! `dogm synth` (owned by the synth module's author).

/// Arguments of `dogm synth`.
#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("dogm synth is not built yet")
}
