//! `rgmp`: the command-line entry point. Each subcommand lives in its own module under
//! `cmd/`; this file only parses arguments and dispatches.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod cmd;
mod plot;
mod report;

/// RGMP: geometric-prior skill selection + ARGN + GMM for robot manipulation.
#[derive(Parser, Debug)]
#[command(name = "rgmp", version, about, long_about = None)]
struct Cli {
    /// Never open a window (headless; for CI and machines without a display).
    #[arg(long, global = true)]
    no_window: bool,
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand, Debug)]
enum Command {
    /// Render a simulated tabletop scene to PNG (+ JSON with ground truth).
    Scene(cmd::scene::Args),
    /// Geometric-prior skill selection: instruction + image → target, shape cues, rule trace
    /// and skill.
    Gss(cmd::gss::Args),
    /// Gaussian mixtures of joint data: fit, score, snap.
    Gmm(cmd::gmm::Args),
    /// Record scripted demonstrations in the simulated world to MCAP.
    Collect(cmd::collect::Args),
    /// Inspect, recover and import demonstration recordings (MCAP).
    Demos(cmd::demos::Args),
    /// Train a skill (ARGN + GMM) from demonstrations into a skill library.
    Train(cmd::train::Args),
    /// Pretrain an ARGN backbone on auxiliary targets (grasp point, height, grasp axis) from
    /// simulated scenes, for `rgmp train --init`.
    Pretrain(cmd::pretrain::Args),
    /// One GSS → ARGN → GMM step on an image with a skill library.
    Run(cmd::run::Args),
    /// Execute a joint target on a generated scene in physics: does the grasp lift and hold?
    Execute(cmd::execute::Args),
    /// The paper's protocol in the simulated world: Acc_s, Acc_t, Acc per object.
    Eval(cmd::eval::Args),
    /// The main job: collect demonstrations, train every skill, evaluate, write a report and a
    /// Rerun recording.
    Demo(cmd::demo::Args),
    /// The paper's five tables re-run: every method in the same harness, ours beside the
    /// paper's numbers, in DIR/paper.md.
    Paper(cmd::paper::Args),
    /// The interactive debugger and teleop station (the default with no subcommand).
    App(cmd::app::Args),
}

fn main() {
    rgmp::argn::ops::tame_candle_workers();
    let cli = Cli::parse();
    let no_window = cli.no_window;
    let command = cli
        .command
        .unwrap_or_else(|| Command::App(cmd::app::Args::default()));
    let result: Result<()> = match command {
        Command::Scene(args) => cmd::scene::run(args),
        Command::Gss(args) => cmd::gss::run(args),
        Command::Gmm(args) => cmd::gmm::run(args),
        Command::Collect(args) => cmd::collect::run(args),
        Command::Demos(args) => cmd::demos::run(args),
        Command::Train(args) => cmd::train::run(args),
        Command::Pretrain(args) => cmd::pretrain::run(args),
        Command::Run(args) => cmd::run::run(args),
        Command::Execute(args) => cmd::execute::run(args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Demo(args) => cmd::demo::run(args, no_window),
        Command::Paper(args) => cmd::paper::run(args),
        Command::App(args) => cmd::app::run(args, no_window),
    };
    if let Err(err) = result {
        eprintln!("error: {}", error_chain(&err));
        std::process::exit(1);
    }
}

/// The error and its causes joined by ": ", leaving out a cause whose text the message already
/// ends with (library errors often print their source themselves).
fn error_chain(err: &anyhow::Error) -> String {
    let mut msg = err.to_string();
    for cause in err.chain().skip(1) {
        let c = cause.to_string();
        if !msg.ends_with(&c) {
            msg.push_str(": ");
            msg.push_str(&c);
        }
    }
    msg
}

#[cfg(test)]
mod tests {
    #[test]
    fn error_chain_skips_causes_already_printed() {
        #[derive(Debug, thiserror::Error)]
        #[error("inner")]
        struct Inner;
        #[derive(Debug, thiserror::Error)]
        #[error("outer: {source}")]
        struct Outer {
            source: Inner,
        }
        let e = anyhow::Error::new(Outer { source: Inner }).context("doing it");
        assert_eq!(super::error_chain(&e), "doing it: outer: inner");
        let plain = anyhow::Error::new(Inner).context("step");
        assert_eq!(super::error_chain(&plain), "step: inner");
    }
}
