//! `rgmp app` (and `rgmp` with no subcommand): the interactive debugger and teleop station in a
//! window, or with `--no-window --screenshots DIR` the scripted session offscreen that writes
//! one PNG per panel state.

use anyhow::{bail, Context, Result};
use rgmp_gui::AppOptions;
use std::path::PathBuf;

#[derive(clap::Args, Debug, Default)]
pub struct Args {
    /// Skill library folder (default: rgmp-demo/skills when it exists).
    #[arg(long)]
    pub skills: Option<PathBuf>,
    /// Recordings (MCAP) to open in the timeline.
    #[arg(long, num_args = 1..)]
    pub demos: Vec<PathBuf>,
    /// An `rgmp eval --traces` file to open in the timeline.
    #[arg(long)]
    pub eval: Option<PathBuf>,
    /// Seed of the app's scenes.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// With --no-window: run the scripted session offscreen and write PNGs here.
    #[arg(long)]
    pub screenshots: Option<PathBuf>,
    /// Where "build a quick library" writes (demos/ and skills/ under it).
    #[arg(long, default_value = "rgmp-demo")]
    pub quick_out: PathBuf,
}

pub fn run(args: Args, no_window: bool) -> Result<()> {
    for p in args.demos.iter().chain(&args.eval) {
        if !p.exists() {
            bail!("{}: no such file", p.display());
        }
    }
    let opts = AppOptions {
        skills: args.skills,
        demos: args.demos,
        eval: args.eval,
        seed: args.seed,
        quick_out: Some(args.quick_out),
        quick_demos: None,
        quick_epochs: None,
    };
    match (no_window, args.screenshots) {
        (true, Some(dir)) => {
            let shots = rgmp_gui::headless::run(&opts, &dir).with_context(|| {
                format!("the scripted session (screenshots in {})", dir.display())
            })?;
            println!("wrote {} screenshots to {}", shots.len(), dir.display());
            Ok(())
        }
        (true, None) => bail!(
            "--no-window never opens a window: give --screenshots DIR to run the scripted \
             session offscreen"
        ),
        (false, Some(_)) => bail!("--screenshots needs --no-window"),
        (false, None) => {
            if !rgmp_gui::display_available() {
                bail!("no display (DISPLAY / WAYLAND_DISPLAY unset): use --no-window --screenshots DIR");
            }
            rgmp_gui::run_window(opts)
        }
    }
}
