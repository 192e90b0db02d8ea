//! Building a skill library from nothing in the simulated world: per skill, scripted
//! demonstrations recorded to MCAP and read back (the path `rgmp train` takes), then ARGN (with
//! the GSS target mask) and the GMM trained. One implementation serves `rgmp demo` and the
//! app's "build a quick library".

use crate::argn::{ArgnConfig, Augment, Head, Preset, TrainConfig};
use crate::collect::{collect, CollectConfig, CollectError, Distractors};
use crate::gss::Gss;
use crate::record::{read_episodes, EpisodeFilter, RecordError, Recorder};
use crate::robot::Robot;
use crate::scene::OBJECT_NAMES;
use crate::skills::{
    demo_samples, train_skill, SkillError, SkillLibrary, SkillModel, SkillTraining,
};
use crate::types::Skill;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// What to build.
#[derive(Debug, Clone, PartialEq)]
pub struct LibraryBuild {
    /// Demonstrations go to `out/demos/SKILL.mcap`.
    pub out: PathBuf,
    pub seed: u64,
    pub demos_per_skill: usize,
    pub epochs: usize,
    pub preset: Preset,
    pub head: Head,
    /// Show training progress bars on stderr.
    pub progress_bars: bool,
}

impl LibraryBuild {
    /// `rgmp demo --quick`'s sizes: 20 demonstrations, 20 epochs, the tiny network.
    pub fn quick(out: impl Into<PathBuf>, seed: u64) -> Self {
        LibraryBuild {
            out: out.into(),
            seed,
            demos_per_skill: 20,
            epochs: 20,
            preset: Preset::Tiny,
            head: Head::Keypoints,
            progress_bars: false,
        }
    }
}

/// Where a build is.
#[derive(Debug, Clone, PartialEq)]
pub enum BuildProgress {
    Collecting {
        skill: Skill,
        done: usize,
        total: usize,
    },
    Training {
        skill: Skill,
        demos: usize,
    },
    /// A demonstration left out (GSS found no target in it).
    Skipped {
        skill: Skill,
        what: String,
    },
}

impl BuildProgress {
    /// Fraction of the whole build done, for a progress bar (collecting is counted as a tenth
    /// of each skill's share).
    pub fn fraction(&self) -> f32 {
        let n = Skill::ALL.len() as f32;
        let index = |s: Skill| Skill::ALL.iter().position(|x| *x == s).unwrap_or(0) as f32;
        match *self {
            BuildProgress::Collecting { skill, done, total } => {
                (index(skill) + 0.1 * done as f32 / total.max(1) as f32) / n
            }
            BuildProgress::Training { skill, .. } => (index(skill) + 0.1) / n,
            BuildProgress::Skipped { skill, .. } => (index(skill) + 0.1) / n,
        }
    }
}

/// Time spent, seconds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct BuildTimes {
    pub collect_s: f64,
    pub train_s: f64,
}

/// Why a build stopped.
#[derive(Debug, thiserror::Error)]
pub enum BuildError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error(transparent)]
    Record(#[from] RecordError),
    #[error("collecting {skill}: {source}")]
    Collect { skill: Skill, source: CollectError },
    #[error(transparent)]
    Skill(#[from] SkillError),
}

/// The demonstrations of each skill: the objects the expert grasps with it.
pub fn skill_targets(skill: Skill) -> Vec<String> {
    OBJECT_NAMES
        .iter()
        .filter(|n| crate::scene::catalog::entry(n).is_some_and(|e| e.skill == skill))
        .filter(|n| !matches!(**n, "cup" | "box"))
        .map(|s| s.to_string())
        .collect()
}

/// Collects and trains every skill; returns the library (in memory, rooted at
/// `skills_root`; call [`SkillLibrary::save`]) and the time spent.
pub fn build_library(
    cfg: &LibraryBuild,
    robot: &Robot,
    gss: &Gss,
    skills_root: &Path,
    mut progress: impl FnMut(BuildProgress),
) -> Result<(SkillLibrary, BuildTimes), BuildError> {
    let demos_dir = cfg.out.join("demos");
    std::fs::create_dir_all(&demos_dir).map_err(|source| BuildError::Io {
        path: demos_dir.clone(),
        source,
    })?;
    let mut times = BuildTimes::default();
    let mut models: Vec<SkillModel> = Vec::new();
    for (i, skill) in Skill::ALL.into_iter().enumerate() {
        let t = Instant::now();
        let path = demos_dir.join(format!("{skill}.mcap"));
        if path.exists() {
            std::fs::remove_file(&path).map_err(|source| BuildError::Io {
                path: path.clone(),
                source,
            })?;
        }
        let targets = skill_targets(skill);
        let mut collect_cfg = CollectConfig::new(
            skill,
            &targets.iter().map(String::as_str).collect::<Vec<_>>(),
            cfg.demos_per_skill,
            cfg.seed * 100_000 + i as u64 * 10_000,
        );
        collect_cfg.distractors = Distractors::Random {
            pool: OBJECT_NAMES.iter().map(|s| s.to_string()).collect(),
            max: 2,
        };
        // Depth is recorded so that training masks come from the same GSS path, with the same
        // depth use, as the evaluation's.
        collect_cfg.depth = true;
        let mut rec = Recorder::create(&path)?;
        let collected = collect(robot, &collect_cfg, &mut rec, |done, total| {
            progress(BuildProgress::Collecting { skill, done, total })
        });
        let finished = rec.finish();
        collected.map_err(|source| BuildError::Collect { skill, source })?;
        finished?;
        let episodes = read_episodes(&path, &EpisodeFilter::default().skill(skill))?;
        let data = demo_samples(&episodes, Some(gss));
        for s in &data.skipped {
            progress(BuildProgress::Skipped {
                skill,
                what: s.to_string(),
            });
        }
        times.collect_s += t.elapsed().as_secs_f64();

        let t = Instant::now();
        progress(BuildProgress::Training {
            skill,
            demos: data.samples.len(),
        });
        let mut argn = ArgnConfig::preset(cfg.preset);
        argn.target_channel = true;
        argn.head = cfg.head;
        let epochs = cfg.epochs;
        let training = SkillTraining {
            argn,
            train: TrainConfig {
                epochs,
                batch_size: 8,
                seed: cfg.seed,
                patience: epochs.max(10) / 2,
                warmup_epochs: 2.min(epochs.saturating_sub(1)),
                progress: cfg.progress_bars,
                augment: Augment::default(),
                ..Default::default()
            },
            gmm_k: 6,
            gmm_seed: cfg.seed,
        };
        let model = train_skill(
            skill,
            &data.samples,
            &data.objects,
            &[path.display().to_string()],
            &training,
        )?;
        times.train_s += t.elapsed().as_secs_f64();
        models.push(model);
    }
    Ok((SkillLibrary::from_models(skills_root, models), times))
}
