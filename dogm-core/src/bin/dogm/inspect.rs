//! `dogm inspect` (owned by the dataset module's author).

/// Subcommands of `dogm inspect`.
#[derive(Debug, clap::Subcommand)]
pub enum Command {
    /// Decode one radar `.pcd`.
    Pcd {},
}

pub fn run(_cmd: Command) -> anyhow::Result<()> {
    anyhow::bail!("dogm inspect is not built yet")
}
