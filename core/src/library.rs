//! Building a skill library from nothing in the simulated world: per skill, scripted
//! demonstrations recorded to MCAP and read back (the path `rgmp train` takes), then ARGN (with
//! the GSS target mask) and the GMM trained. One implementation serves `rgmp demo` and the
//! app's "build a quick library".

use crate::argn::pretrain::Backbone;
use crate::argn::{ArgnConfig, Augment, Head, Preset, TrainConfig};
use crate::collect::{collect, CollectConfig, CollectError, Distractors};
use crate::gss::Gss;
use crate::record::{read_episodes, EpisodeFilter, RecordError, Recorder};
use crate::robot::Robot;
use crate::scene::OBJECT_NAMES;
use crate::skills::{
    demo_samples, train_skill, DemoSamples, Method, SkillError, SkillLibrary, SkillModel,
    SkillTraining,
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
    /// Keep what an interrupted build of the same settings in `out` finished (see
    /// [`resume_state`]) instead of starting over.
    pub resume: bool,
    /// ARGN's readout reads the network's own features only, and an overhead skill's labels
    /// are measured from GSS's top of the target ([`SkillTraining::top_anchored`]): GSS's
    /// numbers shape the labels' frames but never enter the readout. `mask-poly` reads GSS's
    /// geometry either way (it is what that baseline is).
    pub network_readout: bool,
    /// The backbone ARGN's training starts from; `None`: fresh weights. A shipped backbone
    /// of another architecture than the build's is left out ([`Self::backbone_fits`]).
    pub backbone: Option<Backbone>,
}

/// The most epochs `rgmp demo` and `rgmp paper` train a skill for. 30, not 40: with 40 the
/// demo took 668 s on a 2-core EPYC (training 529 s of it, `lift_up` and `top_pinch` never
/// stopping early), over its 10-minute budget; with 30, 564 s, and Acc within a trial or two
/// per object of the 40-epoch run's (the README's evaluation, 2026-12-22).
pub const DEFAULT_EPOCHS: usize = 30;

impl LibraryBuild {
    /// `rgmp demo --quick`'s sizes: 20 demonstrations, 20 epochs, the tiny network, from
    /// fresh weights (no backbone is shipped for `tiny`), its readout reading GSS's geometry
    /// beside the network's features.
    pub fn quick(out: impl Into<PathBuf>, seed: u64) -> Self {
        LibraryBuild {
            out: out.into(),
            seed,
            demos_per_skill: 20,
            epochs: 20,
            preset: Preset::Tiny,
            head: Head::Keypoints,
            progress_bars: false,
            resume: false,
            network_readout: false,
            backbone: None,
        }
    }
}

impl LibraryBuild {
    /// How the build trains each skill by `method`: the preset's ARGN with the GSS target mask
    /// channel and the build's head, its epochs (patience half of them), batches of 8, the
    /// default augmentation, GMM K = 6.
    pub fn training(&self, method: Method) -> SkillTraining {
        let argn = self.argn_config();
        let epochs = self.epochs;
        let argn_only = method == Method::Argn;
        let network_readout = self.network_readout && argn_only;
        SkillTraining {
            method,
            argn,
            train: TrainConfig {
                epochs,
                batch_size: 8,
                seed: self.seed,
                patience: epochs.max(10) / 2,
                warmup_epochs: 2.min(epochs.saturating_sub(1)),
                progress: self.progress_bars,
                augment: Augment::default(),
                gss_in_readout: !network_readout,
                ..Default::default()
            },
            gmm_k: 6,
            gmm_seed: self.seed,
            tool_space: true,
            geometry: true,
            anchored: true,
            top_anchored: network_readout,
            stabilize: Some(crate::calib::TableEdges::SIMULATED),
            init: self
                .backbone
                .clone()
                .filter(|_| argn_only && self.backbone_fits()),
        }
    }

    /// The build's ARGN: the preset with the GSS target mask channel and the build's head.
    pub fn argn_config(&self) -> ArgnConfig {
        let mut argn = ArgnConfig::preset(self.preset);
        argn.target_channel = true;
        argn.head = self.head;
        argn
    }

    /// Whether the build's backbone is of its ARGN's architecture: a checkpoint folder is
    /// taken to be (training checks it), the shipped one only for the `small` preset with
    /// the keypoint head.
    pub fn backbone_fits(&self) -> bool {
        match &self.backbone {
            Some(Backbone::Shipped) => {
                Backbone::shipped_config().is_ok_and(|c| c == self.argn_config())
            }
            _ => true,
        }
    }

    /// How the build's ARGN reads out and where it starts, e.g. "the network's own readout,
    /// from the shipped backbone" (printed by `rgmp demo`, kept in `build.json`).
    pub fn argn_summary(&self) -> String {
        let init = self.training(Method::Argn).init.map(|b| b.to_string());
        format!(
            "{} readout, from {}",
            if self.network_readout {
                "the network's own"
            } else {
                "network + GSS geometry"
            },
            crate::skills::backbone_summary(init.as_deref())
        )
    }

    /// `rgmp demo`'s default: 40 demonstrations, [`DEFAULT_EPOCHS`] epochs, the small network
    /// started from the shipped backbone ([`Backbone::Shipped`]), ARGN's readout on the
    /// network's own features ([`Self::network_readout`]).
    pub fn default_demo(out: impl Into<PathBuf>, seed: u64) -> Self {
        LibraryBuild {
            out: out.into(),
            seed,
            demos_per_skill: 40,
            epochs: DEFAULT_EPOCHS,
            preset: Preset::Small,
            head: Head::Keypoints,
            progress_bars: false,
            resume: false,
            network_readout: true,
            backbone: Some(Backbone::Shipped),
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
    /// `resume` was asked for on a folder an earlier build with other settings wrote.
    #[error("{}: {problem}", path.display())]
    Resume { path: PathBuf, problem: String },
}

/// File in `out` naming the settings of the build that wrote the folder.
pub const BUILD_STAMP_FILE: &str = "build.json";

/// The settings a build's outputs depend on, written to `out/build.json` when a build starts.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
struct BuildStamp {
    rgmp_version: String,
    seed: u64,
    demos_per_skill: usize,
    epochs: usize,
    preset: String,
    head: String,
    /// [`LibraryBuild::argn_summary`] (older stamps: none, i.e. GSS's geometry in the readout
    /// and fresh weights).
    #[serde(default = "default_readout_stamp")]
    readout: String,
}

fn default_readout_stamp() -> String {
    "network + GSS geometry readout, from fresh weights".into()
}

impl BuildStamp {
    fn of(cfg: &LibraryBuild) -> Self {
        BuildStamp {
            rgmp_version: env!("CARGO_PKG_VERSION").to_string(),
            seed: cfg.seed,
            demos_per_skill: cfg.demos_per_skill,
            epochs: cfg.epochs,
            preset: cfg.preset.as_str().to_string(),
            head: cfg.head.as_str().to_string(),
            readout: cfg.argn_summary(),
        }
    }
}

/// How far an earlier build got with one skill.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkillProgress {
    /// Nothing usable: collect and train.
    ToDo,
    /// Its demonstrations are recorded (`out/demos/SKILL.mcap`, renamed into place when
    /// finished): train only.
    Recorded,
    /// Its skill folder loads (`SKILL_ROOT/SKILL`, saved atomically when trained): nothing to do.
    Trained,
}

/// What an interrupted build in `cfg.out` finished, per skill, in [`Skill::ALL`]'s order; the
/// second value is false when the folder has no `build.json` (nothing to resume). Errors when
/// `build.json` names other settings than `cfg`'s, naming the first that differs.
pub fn resume_state(
    cfg: &LibraryBuild,
    skills_root: &Path,
) -> Result<(Vec<(Skill, SkillProgress)>, bool), BuildError> {
    let stamp_path = cfg.out.join(BUILD_STAMP_FILE);
    let todo = || Skill::ALL.map(|s| (s, SkillProgress::ToDo)).to_vec();
    let text = match std::fs::read_to_string(&stamp_path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((todo(), false)),
        Err(source) => {
            return Err(BuildError::Io {
                path: stamp_path,
                source,
            })
        }
    };
    let bad = |problem: String| BuildError::Resume {
        path: stamp_path.clone(),
        problem,
    };
    let earlier: BuildStamp =
        serde_json::from_str(&text).map_err(|e| bad(format!("not a build stamp: {e}")))?;
    let now = BuildStamp::of(cfg);
    let fields = [
        (
            "rgmp version",
            earlier.rgmp_version.clone(),
            now.rgmp_version.clone(),
        ),
        ("seed", earlier.seed.to_string(), now.seed.to_string()),
        (
            "demonstrations per skill",
            earlier.demos_per_skill.to_string(),
            now.demos_per_skill.to_string(),
        ),
        ("epochs", earlier.epochs.to_string(), now.epochs.to_string()),
        ("preset", earlier.preset.clone(), now.preset.clone()),
        ("head", earlier.head.clone(), now.head.clone()),
        ("readout", earlier.readout.clone(), now.readout.clone()),
    ];
    if let Some((field, was, is)) = fields.iter().find(|(_, a, b)| a != b) {
        return Err(bad(format!(
            "the interrupted build used {field} {was}, this one asks for {is}; resume with the \
             same settings, or start over without resuming"
        )));
    }
    let demos_dir = cfg.out.join("demos");
    let state = Skill::ALL
        .into_iter()
        .map(|skill| {
            let progress = if SkillModel::load(&skills_root.join(skill.as_str()))
                .is_ok_and(|m| m.skill() == skill)
            {
                SkillProgress::Trained
            } else if demos_dir.join(format!("{skill}.mcap")).is_file() {
                SkillProgress::Recorded
            } else {
                SkillProgress::ToDo
            };
            (skill, progress)
        })
        .collect();
    Ok((state, true))
}

/// Writes `text` to `path` through a temporary sibling and a rename: a reader (or a process
/// killed part-way) sees the old file or the new one, never half of one.
pub fn write_atomically(path: &Path, text: &[u8]) -> Result<(), BuildError> {
    let io = |source| BuildError::Io {
        path: path.to_path_buf(),
        source,
    };
    let name = path.file_name().unwrap_or_default().to_string_lossy();
    let tmp = path.with_file_name(format!(".{name}.partial"));
    std::fs::write(&tmp, text).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(io)
}

/// The demonstrations of each skill: the objects the expert grasps with it, in the order the
/// episodes take them (episode `k` grasps entry `k % len`), **balanced by shape** rather than
/// by name. Objects of one shape (Fanta, Sprite and Coke are one can in three liveries: the
/// same parts and grasp) share a turn, so each shape gets the same share of the
/// demonstrations: for `side_grasp` the can, the spray bottle and the hand a third each
/// (14, 13, 13 of 40), where a turn per name gave the cans 24 and the hand 8. The readout
/// fits each shape's grasp offset from that shape's demonstrations alone.
///
/// ```
/// use rgmp::library::skill_targets;
/// use rgmp::Skill;
/// let t = skill_targets(Skill::SideGrasp);
/// let hands = t.iter().filter(|n| *n == "hand").count();
/// let cans = t.iter().filter(|n| ["fanta", "sprite", "coke"].contains(&n.as_str())).count();
/// assert_eq!(hands, cans);
/// ```
pub fn skill_targets(skill: Skill) -> Vec<String> {
    use crate::scene::catalog::{entry, CatalogEntry};
    let same_shape = |a: &CatalogEntry, b: &CatalogEntry| {
        a.grasp == b.grasp
            && a.parts.len() == b.parts.len()
            && a.parts
                .iter()
                .zip(&b.parts)
                .all(|(p, q)| p.shape == q.shape)
    };
    let mut classes: Vec<(CatalogEntry, Vec<String>)> = Vec::new();
    for name in OBJECT_NAMES {
        let Some(e) = entry(name).filter(|e| e.skill == skill) else {
            continue;
        };
        if matches!(name, "cup" | "box") {
            continue;
        }
        match classes.iter_mut().find(|(c, _)| same_shape(c, &e)) {
            Some((_, names)) => names.push(name.to_string()),
            None => classes.push((e, vec![name.to_string()])),
        }
    }
    // One cycle visits every class once per turn and every member of every class equally:
    // `classes × lcm(class sizes)` entries.
    let gcd = |mut a: usize, mut b: usize| {
        while b != 0 {
            (a, b) = (b, a % b);
        }
        a
    };
    let lcm = classes
        .iter()
        .fold(1, |l, (_, m)| l / gcd(l, m.len()) * m.len());
    (0..classes.len() * lcm)
        .map(|j| {
            let members = &classes[j % classes.len()].1;
            members[(j / classes.len()) % members.len()].clone()
        })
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
    let state = if cfg.resume {
        resume_state(cfg, skills_root)?.0
    } else {
        Skill::ALL.map(|s| (s, SkillProgress::ToDo)).to_vec()
    };
    let stamp = serde_json::to_string_pretty(&BuildStamp::of(cfg)).expect("a stamp serialises");
    write_atomically(&cfg.out.join(BUILD_STAMP_FILE), (stamp + "\n").as_bytes())?;
    let mut times = BuildTimes::default();
    let mut models: Vec<SkillModel> = Vec::new();
    for (skill, done) in state {
        let skill_dir = skills_root.join(skill.as_str());
        if done == SkillProgress::Trained {
            models.push(SkillModel::load(&skill_dir)?);
            continue;
        }
        let t = Instant::now();
        let path = demos_dir.join(format!("{skill}.mcap"));
        if done == SkillProgress::ToDo {
            record_skill_demos(cfg, robot, skill, &path, &mut progress)?;
        }
        let data = read_demos(cfg, &path, skill, gss, &mut progress)?;
        times.collect_s += t.elapsed().as_secs_f64();

        let t = Instant::now();
        progress(BuildProgress::Training {
            skill,
            demos: data.samples.len(),
        });
        let model = train_one(cfg, robot, skill, &data, &path, Method::Argn)?;
        times.train_s += t.elapsed().as_secs_f64();
        // Saved as soon as trained (atomically), so an interrupted build keeps it.
        model.save(&skill_dir)?;
        models.push(model);
    }
    Ok((SkillLibrary::from_models(skills_root, models), times))
}

/// Trains `method` on the demonstrations a finished build recorded in `cfg.out/demos/` (the
/// same samples, masks and settings ARGN was trained with): how `rgmp demo` puts a baseline
/// beside ARGN. Returns the library (in memory, rooted at `skills_root`) and the seconds spent.
pub fn train_from_recorded(
    cfg: &LibraryBuild,
    robot: &Robot,
    gss: &Gss,
    skills_root: &Path,
    method: Method,
    mut progress: impl FnMut(BuildProgress),
) -> Result<(SkillLibrary, f64), BuildError> {
    let t = Instant::now();
    let mut models = Vec::new();
    for skill in Skill::ALL {
        let path = cfg.out.join("demos").join(format!("{skill}.mcap"));
        let data = read_demos(cfg, &path, skill, gss, &mut progress)?;
        progress(BuildProgress::Training {
            skill,
            demos: data.samples.len(),
        });
        models.push(train_one(cfg, robot, skill, &data, &path, method)?);
    }
    Ok((
        SkillLibrary::from_models(skills_root, models),
        t.elapsed().as_secs_f64(),
    ))
}

/// The training samples of `skill`'s recording (GSS masks, as at run time).
fn read_demos(
    cfg: &LibraryBuild,
    path: &Path,
    skill: Skill,
    gss: &Gss,
    progress: &mut impl FnMut(BuildProgress),
) -> Result<DemoSamples, BuildError> {
    let episodes = read_episodes(path, &EpisodeFilter::default().skill(skill))?;
    // Stabilised as the build's training says (and so its skills, at run time).
    let stabilize = cfg.training(Method::Argn).stabilize;
    let data = demo_samples(&episodes, Some(gss), stabilize.as_ref());
    for s in &data.skipped {
        progress(BuildProgress::Skipped {
            skill,
            what: s.to_string(),
        });
    }
    Ok(data)
}

/// Trains one skill of the build by `method`.
fn train_one(
    cfg: &LibraryBuild,
    robot: &Robot,
    skill: Skill,
    data: &DemoSamples,
    path: &Path,
    method: Method,
) -> Result<SkillModel, BuildError> {
    Ok(train_skill(
        robot,
        skill,
        &data.samples,
        &data.objects,
        &[path.display().to_string()],
        &cfg.training(method),
    )?)
}

/// Records `skill`'s scripted demonstrations of the build (its targets, `demos_per_skill`
/// episodes, scene seeds from the build's seed and the skill) to `path`, through
/// [`record_demos`]: `path` exists only when complete.
pub fn record_skill_demos(
    cfg: &LibraryBuild,
    robot: &Robot,
    skill: Skill,
    path: &Path,
    mut progress: impl FnMut(BuildProgress),
) -> Result<(), BuildError> {
    let i = Skill::ALL.iter().position(|s| *s == skill).unwrap_or(0);
    let targets = skill_targets(skill);
    let collect_cfg = CollectConfig::new(
        skill,
        &targets.iter().map(String::as_str).collect::<Vec<_>>(),
        cfg.demos_per_skill,
        cfg.seed * 100_000 + i as u64 * 10_000,
    );
    record_demos(robot, collect_cfg, path, |done, total| {
        progress(BuildProgress::Collecting { skill, done, total })
    })
}

/// Records the scripted demonstrations of `collect_cfg` (with up to two random distractors per
/// scene, and depth, as every build does) to `path`: into a temporary sibling first, renamed
/// into place once finished, so `path` exists only when complete. `progress(done, total)`
/// follows the episodes.
pub fn record_demos(
    robot: &Robot,
    mut collect_cfg: CollectConfig,
    path: &Path,
    mut progress: impl FnMut(usize, usize),
) -> Result<(), BuildError> {
    let skill = collect_cfg.skill;
    let partial = path.with_extension("partial.mcap");
    for p in [path, partial.as_path()] {
        if p.exists() {
            std::fs::remove_file(p).map_err(|source| BuildError::Io {
                path: p.to_path_buf(),
                source,
            })?;
        }
    }
    collect_cfg.distractors = Distractors::Random {
        pool: OBJECT_NAMES.iter().map(|s| s.to_string()).collect(),
        max: 2,
    };
    // Depth is recorded so that training masks come from the same GSS path, with the same
    // depth use, as the evaluation's.
    collect_cfg.depth = true;
    let mut rec = Recorder::create(&partial)?;
    let collected = collect(robot, &collect_cfg, &mut rec, &mut progress);
    let finished = rec.finish();
    collected.map_err(|source| BuildError::Collect { skill, source })?;
    finished?;
    std::fs::rename(&partial, path).map_err(|source| BuildError::Io {
        path: path.to_path_buf(),
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The default demo trains ARGN from the shipped backbone with the network's own readout,
    /// and leaves `mask-poly` (GSS's geometry is what it reads) and `--quick` as they were; a
    /// build of another architecture does not get the shipped backbone.
    #[test]
    fn the_default_build_starts_argn_from_the_shipped_backbone() {
        let build = LibraryBuild::default_demo("unused", 1);
        let argn = build.training(Method::Argn);
        assert_eq!(argn.init, Some(Backbone::Shipped));
        assert!(!argn.train.gss_in_readout && argn.top_anchored);
        let shipped = Backbone::Shipped.load().unwrap();
        assert_eq!(shipped.config(), &argn.argn);

        let poly = build.training(Method::MaskPoly);
        assert_eq!(poly.init, None);
        assert!(poly.train.gss_in_readout && !poly.top_anchored);

        let quick = LibraryBuild::quick("unused", 1).training(Method::Argn);
        assert_eq!(quick.init, None);
        assert!(quick.train.gss_in_readout);

        let mut tiny = LibraryBuild::default_demo("unused", 1);
        tiny.preset = Preset::Tiny;
        assert!(!tiny.backbone_fits());
        assert_eq!(tiny.training(Method::Argn).init, None);
        let mut folder = tiny.clone();
        folder.backbone = Some(Backbone::Folder("some/ckpt".into()));
        assert!(
            folder.backbone_fits(),
            "a folder is checked when training loads it"
        );
    }
}
