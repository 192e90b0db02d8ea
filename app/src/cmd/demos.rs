//! `rgmp demos`: inspect, recover and import demonstration recordings (MCAP).

use anyhow::{Context, Result};
use rgmp::record::{self, EpisodeInfo, ImportOptions, RecordingInfo};
use rgmp::scene::Camera;
use rgmp::Skill;
use serde::Serialize;
use std::collections::BTreeMap;
use std::io::Write;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: Demos,
}

#[derive(clap::Subcommand, Debug)]
pub enum Demos {
    /// List the episodes of recordings and every problem found. Exits with status 2 when any
    /// file has a problem (the good files and episodes are still listed).
    Info {
        /// Recordings to inspect.
        #[arg(required = true)]
        files: Vec<PathBuf>,
        /// Print JSON: {"episodes": [...], "problems": [...], "files": [...]}.
        #[arg(long)]
        json: bool,
    },
    /// Rebuild a recording that has no summary or a torn tail (e.g. after a crash): every
    /// complete episode is kept, the rest is dropped.
    Recover {
        /// The damaged or unfinished recording.
        file: PathBuf,
        /// Where to write the rebuilt recording (must not exist).
        #[arg(long)]
        out: PathBuf,
    },
    /// Import a folder of images named by their joint angles in degrees (`a1,...,a6.png`, the
    /// reference implementation's layout; `train/` + `valid/` subfolders keep their split).
    Import {
        /// Folder of PNG images.
        dir: PathBuf,
        /// Skill the demonstrations show (side_grasp, lift_up, top_pinch).
        #[arg(long)]
        skill: Skill,
        /// Output recording (must not exist).
        #[arg(long)]
        out: PathBuf,
        /// Instruction given for these demonstrations.
        #[arg(long, default_value = "")]
        instruction: String,
        /// Name of the target object.
        #[arg(long)]
        object: Option<String>,
        /// Camera calibration as rgmp JSON ({"intrinsics": .., "world_from_camera": ..}).
        #[arg(long)]
        camera: Option<PathBuf>,
    },
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Demos::Info { files, json } => info(&files, json),
        Demos::Recover { file, out } => recover(&file, &out),
        Demos::Import {
            dir,
            skill,
            out,
            instruction,
            object,
            camera,
        } => import(dir, skill, out, instruction, object, camera),
    }
}

#[derive(Serialize)]
struct EpisodeRow<'a> {
    file: String,
    #[serde(flatten)]
    info: &'a EpisodeInfo,
}

#[derive(Serialize)]
struct ProblemRow {
    file: Option<String>,
    kind: &'static str,
    offset: Option<u64>,
    message: String,
}

#[derive(Serialize)]
struct FileRow<'a> {
    file: String,
    episodes: usize,
    finished: bool,
    profile: Option<&'a str>,
    filter_keys: Option<&'a BTreeMap<String, Vec<usize>>>,
    metadata: &'a BTreeMap<String, String>,
}

#[derive(Serialize)]
struct Report<'a> {
    episodes: Vec<EpisodeRow<'a>>,
    problems: Vec<ProblemRow>,
    files: Vec<FileRow<'a>>,
}

fn info(files: &[PathBuf], json: bool) -> Result<()> {
    let infos: Vec<RecordingInfo> = files.iter().map(record::inspect).collect();
    let has_problems = infos.iter().any(|i| !i.problems.is_empty());
    let report = Report {
        episodes: infos
            .iter()
            .flat_map(|i| {
                i.episodes.iter().map(|e| EpisodeRow {
                    file: i.path.display().to_string(),
                    info: e,
                })
            })
            .collect(),
        problems: infos
            .iter()
            .flat_map(|i| i.problems.iter())
            .map(|p| ProblemRow {
                file: p.path().map(|p| p.display().to_string()),
                kind: p.kind(),
                offset: p.offset(),
                message: p.to_string(),
            })
            .collect(),
        files: infos
            .iter()
            .map(|i| FileRow {
                file: i.path.display().to_string(),
                episodes: i.episodes.len(),
                finished: i.finished,
                profile: i.profile.as_deref(),
                filter_keys: i.filter_keys.as_ref(),
                metadata: &i.metadata,
            })
            .collect(),
    };
    let mut out = std::io::stdout().lock();
    if json {
        serde_json::to_writer_pretty(&mut out, &report)?;
        writeln!(out)?;
    } else {
        print_text(&mut out, &infos)?;
    }
    out.flush()?;
    if has_problems {
        drop(out);
        std::process::exit(2);
    }
    Ok(())
}

fn print_text(out: &mut impl Write, infos: &[RecordingInfo]) -> Result<()> {
    for i in infos {
        let state = if i.finished {
            "finished"
        } else {
            "not finished"
        };
        let keys = i
            .filter_keys
            .as_ref()
            .map(|k| {
                k.iter()
                    .map(|(name, ids)| format!("{name}={}", ids.len()))
                    .collect::<Vec<_>>()
                    .join(" ")
            })
            .unwrap_or_else(|| "none".into());
        writeln!(
            out,
            "{}: {} episodes, {state}, filter keys: {keys}",
            i.path.display(),
            i.episodes.len()
        )?;
        if !i.episodes.is_empty() {
            writeln!(
                out,
                "  {:>4}  {:5}  {:10}  {:12}  {:>6}  {:>6}  {:>8}  label (deg)",
                "#", "split", "skill", "object", "frames", "joints", "duration"
            )?;
        }
        for e in &i.episodes {
            let label: Vec<String> = e
                .label
                .to_degrees()
                .iter()
                .map(|d| format!("{d:.1}"))
                .collect();
            writeln!(
                out,
                "  {:>4}  {:5}  {:10}  {:12}  {:>6}  {:>6}  {:>7.2}s  [{}]",
                e.index,
                e.split.as_str(),
                e.skill.as_str(),
                e.object.as_deref().unwrap_or("-"),
                e.frames,
                e.joint_states,
                e.duration_s,
                label.join(", ")
            )?;
        }
        for p in &i.problems {
            writeln!(out, "  problem: {p}")?;
        }
    }
    Ok(())
}

fn recover(file: &PathBuf, out: &PathBuf) -> Result<()> {
    let report = record::recover(file, out)
        .with_context(|| format!("recovering {} into {}", file.display(), out.display()))?;
    let kept: Vec<String> = report.kept.iter().map(|i| i.to_string()).collect();
    println!(
        "recovered {} episodes from {} into {} (kept: {})",
        report.kept.len(),
        file.display(),
        out.display(),
        if kept.is_empty() {
            "none".into()
        } else {
            kept.join(", ")
        }
    );
    for p in &report.problems {
        println!("  dropped/found: {p}");
    }
    Ok(())
}

fn import(
    dir: PathBuf,
    skill: Skill,
    out: PathBuf,
    instruction: String,
    object: Option<String>,
    camera: Option<PathBuf>,
) -> Result<()> {
    let camera = camera
        .map(|p| -> Result<Camera> {
            let text =
                std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
            serde_json::from_str(&text)
                .with_context(|| format!("{} is not an rgmp camera JSON", p.display()))
        })
        .transpose()?;
    let opts = ImportOptions {
        instruction,
        object,
        camera,
        ..ImportOptions::new(skill)
    };
    let report = record::import_folder(&dir, &out, &opts)
        .with_context(|| format!("importing {} into {}", dir.display(), out.display()))?;
    println!(
        "imported {} episodes ({skill}) from {} into {}",
        report.episodes,
        dir.display(),
        out.display()
    );
    if !report.skipped.is_empty() {
        println!(
            "skipped {} files that are not PNG images:",
            report.skipped.len()
        );
        for s in &report.skipped {
            println!("  {}", s.display());
        }
    }
    Ok(())
}
