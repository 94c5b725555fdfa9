//! `dogm run` (owned by the filter module's author).

/// Arguments of `dogm run`.
#[derive(Debug, clap::Args)]
pub struct Args {}

pub fn run(_args: Args) -> anyhow::Result<()> {
    anyhow::bail!("dogm run is not built yet")
}
