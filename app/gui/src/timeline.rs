//! What the timeline opens: a recording (its episodes, frames and joint states, read with
//! `core::record`'s reader) or an evaluation run (`rgmp eval --traces FILE`: one JSON line per
//! trial with its trace). Loading runs on a worker; a bad file is an error naming it.

use rgmp::gmm::Refinement;
use rgmp::gss::GssDecision;
use rgmp::record::{read_episodes, EpisodeFilter, StoredEpisode};
use rgmp::{JointTarget, Skill};
use serde::Deserialize;
use std::path::{Path, PathBuf};

/// One trial as `rgmp eval --traces` writes it (the fields the app reads).
#[derive(Debug, Clone, Deserialize)]
pub struct TrialLine {
    pub object: String,
    pub trial: usize,
    pub scene_seed: u64,
    pub instruction: String,
    #[serde(default)]
    pub distractors: Vec<String>,
    pub expected_skill: Skill,
    pub chosen_skill: Option<Skill>,
    pub skill_ok: bool,
    pub executed: bool,
    pub iou: Option<f64>,
    pub position_error_m: Option<f64>,
    pub failure: Option<String>,
}

/// The stored part of a trace (images, decay maps and poses are not stored).
#[derive(Debug, Clone, Deserialize)]
pub struct StoredTrace {
    pub instruction: String,
    pub gss: GssDecision,
    pub skill: Skill,
    pub a_in: JointTarget,
    pub a_star: JointTarget,
    pub refinement: Refinement,
}

/// One line of an evaluation traces file.
#[derive(Debug, Clone, Deserialize)]
pub struct EvalLine {
    pub trial: TrialLine,
    pub trace: Option<StoredTrace>,
    /// `[width, height]` of the protocol's images.
    #[serde(default)]
    pub image_size: Option<[u32; 2]>,
}

impl EvalLine {
    pub fn ok(&self) -> bool {
        self.trial.skill_ok && self.trial.executed
    }
}

/// Something the timeline has open.
#[derive(Debug, Clone)]
pub enum Opened {
    Recording {
        path: PathBuf,
        episodes: Vec<StoredEpisode>,
    },
    Eval {
        path: PathBuf,
        lines: Vec<EvalLine>,
    },
}

impl Opened {
    pub fn path(&self) -> &Path {
        match self {
            Opened::Recording { path, .. } | Opened::Eval { path, .. } => path,
        }
    }
}

/// One line of `rgmp eval --traces FILE` (JSON): the trial, its trace when the step produced
/// one, and the protocol's image size. [`open_eval`] reads it back.
pub fn trace_line(
    trial: &rgmp::eval::TrialResult,
    trace: Option<&rgmp::pipeline::Trace>,
    image_size: [u32; 2],
) -> String {
    serde_json::json!({ "trial": trial, "trace": trace, "image_size": image_size }).to_string()
}

/// Opens a file by its kind: `.mcap` is a recording, anything else an evaluation run.
pub fn open(path: &Path) -> Result<Opened, String> {
    let is_mcap = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    if is_mcap {
        let episodes = read_episodes(path, &EpisodeFilter::default()).map_err(|e| e.to_string())?;
        Ok(Opened::Recording {
            path: path.to_path_buf(),
            episodes,
        })
    } else {
        open_eval(path).map(|lines| Opened::Eval {
            path: path.to_path_buf(),
            lines,
        })
    }
}

/// Reads an evaluation traces file (JSON lines).
pub fn open_eval(path: &Path) -> Result<Vec<EvalLine>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut lines = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let l: EvalLine = serde_json::from_str(line).map_err(|e| {
            format!(
                "{}: line {}: not an `rgmp eval --traces` record: {e}",
                path.display(),
                i + 1
            )
        })?;
        lines.push(l);
    }
    if lines.is_empty() {
        return Err(format!("{}: no trials in it", path.display()));
    }
    Ok(lines)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn garbage_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let mcap = dir.path().join("bad.mcap");
        std::fs::write(&mcap, b"this is not mcap").unwrap();
        let e = open(&mcap).unwrap_err();
        assert!(e.contains("bad.mcap"), "{e}");
        let jsonl = dir.path().join("bad.jsonl");
        std::fs::write(&jsonl, "{\"trial\": 3}\n").unwrap();
        let e = open(&jsonl).unwrap_err();
        assert!(e.contains("bad.jsonl") && e.contains("line 1"), "{e}");
    }
}
