//! `rgmp scene`: render a simulated scene and write its ground truth.

use anyhow::Result;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene seed.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

pub fn run(_args: Args) -> Result<()> {
    anyhow::bail!("not yet implemented")
}
