//! `rgmp paper`: the paper's five tables re-run in the simulated world, every method trained
//! in the same harness on the same demonstrations and evaluated on the same scenes.
//!
//! - Table 1 (`tb:real`): each backbone (cnn, transformer, diffusion, ARGN) with names-only
//!   skill selection (the paper's "Qwen-VL" rows) and with GSS; Acc_s / Acc_t / Acc on Fanta,
//!   Sprite, tissue, squashed Coke and the hand.
//! - Table 2 (`tb:grasp`): `side_grasp` trained on Fanta demonstrations only; Acc on Fanta,
//!   Coke, spray and hand, for every method.
//! - Table 3 (`tb:abla1`): the GMM off (a_in) and on (a*, `project` refinement) for diffusion
//!   and ARGN, on tissue and squashed Coke (Table 1's models).
//! - Table 4 (`tb:abla2`): ARGN without RoPE, without SMB, without CMB, and complete, under
//!   Table 2's protocol.
//! - Table 5 (`tb:effi`): Fanta side grasps from 1× to 5× the base number of demonstrations,
//!   RGMP against diffusion, also drawn as `table5.png`.
//!
//! Every cell is measured: `--trials` per object for each of `--seeds` training seeds, shown
//! as mean ± a 95 % interval (Student's t over seeds; with one seed, the Wilson interval of its
//! trials). The paper's number sits beside ours, never in our column. Work is kept as it is
//! done (demonstrations, trained models, each cell's scores and trials), so `--resume` picks up
//! where a run stopped.

use crate::plot::{LineChart, Series, BLUE, ORANGE};
use anyhow::{bail, Context, Result};
use rgmp::argn::{ArgnConfig, Head, Preset};
use rgmp::collect::CollectConfig;
use rgmp::eval::{evaluate, Protocol};
use rgmp::gmm::RefineMode;
use rgmp::gss::{Gss, NamesOnlySelector};
use rgmp::library::{
    record_demos, record_skill_demos, train_from_recorded, write_atomically, LibraryBuild,
};
use rgmp::pipeline::{PipelineConfig, Rgmp};
use rgmp::record::{read_episodes, EpisodeFilter};
use rgmp::robot::Robot;
use rgmp::skills::{demo_samples, train_skill, Method, SkillLibrary};
use rgmp::Skill;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Small sizes (≤ 15 min on 2 cores): one seed, the tiny network, few demonstrations,
    /// epochs and trials.
    #[arg(long)]
    pub quick: bool,
    /// Which tables (comma-separated, 1 to 5).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5")]
    pub tables: Vec<u8>,
    /// Training seeds per cell (default 3, quick 1).
    #[arg(long)]
    pub seeds: Option<usize>,
    /// Evaluation trials per object and seed (default 20, quick 4).
    #[arg(long)]
    pub trials: Option<usize>,
    /// Demonstrations per skill, and the smallest size of Table 5 (default 40, quick 12).
    #[arg(long)]
    pub demos: Option<usize>,
    /// Maximum training epochs (default 30: `rgmp::library::DEFAULT_EPOCHS`; quick 8).
    #[arg(long)]
    pub epochs: Option<usize>,
    /// Output folder: `paper.md`, `table5.png`, `trials.jsonl`, and the work kept for
    /// `--resume`.
    #[arg(long, default_value = "rgmp-paper")]
    pub out: PathBuf,
    /// Continue an interrupted run in --out with the same settings: keep what it finished.
    #[arg(long)]
    pub resume: bool,
}

/// The sizes of a run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Settings {
    preset: String,
    demos: usize,
    epochs: usize,
    trials: usize,
    seeds: usize,
    rgmp_version: String,
}

/// What one evaluation measured on one object, for one training seed.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct ObjectCounts {
    object: String,
    trials: usize,
    /// Trials where GSS chose the object's skill.
    skill_ok: usize,
    /// Trials that lifted the object with a* (with the right skill).
    executed: usize,
    /// The same with a_in (GMM off).
    executed_a_in: usize,
}

/// One evaluation: a trained library under one selector and refinement.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct CellResult {
    id: String,
    objects: Vec<ObjectCounts>,
    seconds: f64,
}

/// Skill selection for an evaluation.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Selection {
    Rules,
    Names,
}

/// The methods, as the tables name them, with the paper's row name.
const BACKBONES: [(Method, &str, &str); 4] = [
    (Method::Cnn, "cnn (ResNet-18-style)", "ResNet50"),
    (Method::Transformer, "transformer (ViT)", "Transformer"),
    (
        Method::Diffusion,
        "diffusion (DP-style)",
        "Diffusion Policy",
    ),
    (Method::Argn, "ARGN (RGMP)", "RGMP"),
];

/// The paper's figures, for the columns beside ours.
mod paper_figures {
    /// Table 1: per backbone, names-only then GSS; per object (Fanta, Sprite, tissue,
    /// squashed Coke, hand) Acc_s, Acc_t, Acc. ARGN has no row in the paper's Table 1.
    pub const T1: [(&str, [[[f64; 3]; 5]; 2]); 3] = [
        (
            "cnn",
            [
                [
                    [0.65, 0.54, 0.35],
                    [0.60, 0.42, 0.25],
                    [0.65, 0.46, 0.30],
                    [0.65, 0.46, 0.30],
                    [0.70, 0.57, 0.40],
                ],
                [
                    [0.85, 0.53, 0.45],
                    [0.75, 0.46, 0.35],
                    [0.85, 0.47, 0.40],
                    [0.85, 0.47, 0.40],
                    [0.85, 0.56, 0.48],
                ],
            ],
        ),
        (
            "transformer",
            [
                [
                    [0.60, 0.58, 0.35],
                    [0.65, 0.54, 0.30],
                    [0.70, 0.50, 0.35],
                    [0.60, 0.58, 0.35],
                    [0.65, 0.62, 0.40],
                ],
                [
                    [0.80, 0.56, 0.45],
                    [0.75, 0.53, 0.40],
                    [0.85, 0.53, 0.45],
                    [0.85, 0.53, 0.45],
                    [0.85, 0.64, 0.54],
                ],
            ],
        ),
        (
            "diffusion",
            [
                [
                    [0.65, 0.76, 0.49],
                    [0.65, 0.75, 0.50],
                    [0.65, 0.68, 0.44],
                    [0.65, 0.62, 0.40],
                    [0.70, 0.71, 0.50],
                ],
                [
                    [0.85, 0.76, 0.65],
                    [0.80, 0.77, 0.62],
                    [0.85, 0.69, 0.59],
                    [0.85, 0.65, 0.55],
                    [0.90, 0.83, 0.74],
                ],
            ],
        ),
    ];
    /// Table 2: Fanta, Coke, spray, hand, average.
    pub const T2: [(&str, [f64; 5]); 2] = [
        ("diffusion", [0.75, 0.65, 0.68, 0.72, 0.70]),
        ("argn", [0.98, 0.78, 0.81, 0.90, 0.87]),
    ];
    /// Table 3: per method, GMM off then on; tissue then squashed Coke, Acc_s / Acc_t / Acc.
    pub const T3: [(&str, [[f64; 6]; 2]); 2] = [
        (
            "diffusion",
            [
                [0.85, 0.58, 0.50, 0.80, 0.61, 0.49],
                [0.80, 0.68, 0.56, 0.85, 0.65, 0.55],
            ],
        ),
        (
            "argn",
            [
                [0.80, 0.69, 0.55, 0.85, 0.71, 0.60],
                [0.85, 0.71, 0.60, 0.90, 0.77, 0.69],
            ],
        ),
    ];
    /// Table 4: without RoPE, without SMB, without CMB, complete; Fanta, Coke, spray, hand.
    pub const T4: [[f64; 4]; 4] = [
        [0.86, 0.69, 0.71, 0.77],
        [0.83, 0.75, 0.76, 0.82],
        [0.91, 0.66, 0.65, 0.74],
        [0.98, 0.78, 0.81, 0.90],
    ];
    /// Table 5: 40, 80, 120, 160, 200 demonstrations; diffusion then RGMP.
    pub const T5: [[f64; 5]; 2] = [
        [0.81, 0.89, 0.94, 0.95, 0.98],
        [0.98, 0.98, 0.99, 0.99, 0.99],
    ];
}

/// The ARGN ablations of Table 4: name, label, switch.
type Ablation = (&'static str, &'static str, fn(&mut ArgnConfig));
const ABLATIONS: [Ablation; 4] = [
    ("no-rope", "without RoPE", |c| c.rope = false),
    ("no-smb", "without SMB", |c| c.smb = false),
    ("no-cmb", "without CMB", |c| c.cmb = false),
    ("complete", "complete", |_| {}),
];

struct Runner {
    out: PathBuf,
    settings: Settings,
    build: LibraryBuild,
    robot: Arc<Robot>,
    gss: Gss,
    started: Instant,
    /// Cells finished and to do, for the progress line and its ETA.
    done: usize,
    total: usize,
    /// Seconds spent on cells measured in this run (not resumed ones).
    measured_s: f64,
    measured: usize,
    results: BTreeMap<String, CellResult>,
}

impl Runner {
    fn log(&self, what: &str) {
        let eta = if self.measured > 0 {
            let per = self.measured_s / self.measured as f64;
            format!(
                ", ETA {:.0} min",
                per * (self.total - self.done) as f64 / 60.0
            )
        } else {
            String::new()
        };
        eprintln!(
            "[paper] {}/{} cells, {:.0} s{eta}: {what}",
            self.done,
            self.total,
            self.started.elapsed().as_secs_f64()
        );
    }

    /// The build of training seed `seed` (the demonstrations are the same for every seed).
    fn build_for(&self, seed: usize) -> LibraryBuild {
        LibraryBuild {
            seed: 1 + seed as u64,
            ..self.build.clone()
        }
    }

    /// The three skills' demonstrations (Table 1 and 3), recorded once.
    fn skill_demos(&self) -> Result<()> {
        for skill in Skill::ALL {
            let path = self.build.out.join("demos").join(format!("{skill}.mcap"));
            if path.is_file() {
                continue;
            }
            std::fs::create_dir_all(path.parent().expect("a folder"))?;
            self.log(&format!(
                "recording {} {skill} demonstrations",
                self.build.demos_per_skill
            ));
            record_skill_demos(&self.build, &self.robot, skill, &path, |_| {})
                .with_context(|| format!("recording {}", path.display()))?;
        }
        Ok(())
    }

    /// Fanta side grasps for Tables 2, 4 and 5 (5× the base number), recorded once.
    fn fanta_demos(&self) -> Result<PathBuf> {
        let path = self.out.join("demos-fanta").join("side_grasp.mcap");
        if !path.is_file() {
            std::fs::create_dir_all(path.parent().expect("a folder"))?;
            let n = 5 * self.settings.demos;
            self.log(&format!("recording {n} Fanta side grasps"));
            let cfg = CollectConfig::new(Skill::SideGrasp, &["fanta"], n, 7_700_000);
            record_demos(&self.robot, cfg, &path, |_, _| {})
                .with_context(|| format!("recording {}", path.display()))?;
        }
        Ok(path)
    }

    /// A trained library kept in `models/<id>`, or trained now by `train` and saved.
    fn library(
        &self,
        id: &str,
        train: impl FnOnce(&Path) -> Result<SkillLibrary>,
    ) -> Result<SkillLibrary> {
        let dir = self.out.join("models").join(id);
        // Written after every skill of the library is saved: a folder without it was cut
        // short (a killed run) and is trained again.
        let complete = dir.join("complete");
        if complete.is_file() {
            return SkillLibrary::load(&dir).with_context(|| format!("loading {}", dir.display()));
        }
        self.log(&format!("training {id}"));
        let lib = train(&dir)?;
        lib.save(&dir)
            .with_context(|| format!("saving {}", dir.display()))?;
        write_atomically(&complete, b"")?;
        Ok(lib)
    }

    /// One evaluation cell, kept in `cells/<id>.json` (its trials in `cells/<id>.trials.json`).
    fn cell(
        &mut self,
        id: &str,
        library: impl FnOnce(&Runner) -> Result<SkillLibrary>,
        objects: &[&str],
        selection: Selection,
        refine: RefineMode,
        seed: usize,
    ) -> Result<()> {
        let path = self
            .out
            .join("cells")
            .join(format!("{}.json", id.replace('/', "__")));
        if let Some(r) = std::fs::read_to_string(&path)
            .ok()
            .and_then(|t| serde_json::from_str::<CellResult>(&t).ok())
        {
            self.results.insert(id.to_string(), r);
            self.done += 1;
            return Ok(());
        }
        let t = Instant::now();
        let lib = library(self)?;
        self.log(&format!("evaluating {id}"));
        let mut gss = Gss::offline();
        if selection == Selection::Names {
            gss = gss.with_selector(NamesOnlySelector);
        }
        let rgmp = Rgmp {
            gss,
            skills: lib,
            robot: Arc::clone(&self.robot),
            config: PipelineConfig {
                refine,
                ..PipelineConfig::default()
            },
        };
        let mut protocol = Protocol::new(objects, self.settings.trials, 1_000 + seed as u64);
        protocol.keep_trials = true;
        // A line per trial for the app's timeline (`rgmp app --eval FILE`).
        let mut lines = String::new();
        let size = [protocol.width, protocol.height];
        let report = evaluate(&rgmp, &protocol, |trial, trace| {
            lines.push_str(&rgmp_gui::timeline::trace_line(trial, trace, size));
            lines.push('\n');
        })
        .with_context(|| format!("evaluating {id}"))?;
        let counts = report
            .objects
            .iter()
            .map(|o| {
                let of = |f: fn(&rgmp::eval::TrialResult) -> bool| {
                    report
                        .trials
                        .iter()
                        .filter(|t| t.object == o.object && f(t))
                        .count()
                };
                ObjectCounts {
                    object: o.object.clone(),
                    trials: o.trials,
                    skill_ok: of(|t| t.skill_ok),
                    executed: of(|t| t.skill_ok && t.executed),
                    executed_a_in: of(|t| t.skill_ok && t.executed_a_in),
                }
            })
            .collect();
        let result = CellResult {
            id: id.to_string(),
            objects: counts,
            seconds: t.elapsed().as_secs_f64(),
        };
        std::fs::create_dir_all(path.parent().expect("a folder"))?;
        write_atomically(&path.with_extension("traces.jsonl"), lines.as_bytes())?;
        let trials_path = path.with_extension("trials.json");
        write_atomically(
            &trials_path,
            serde_json::to_string(&report.trials)?.as_bytes(),
        )?;
        write_atomically(&path, serde_json::to_string_pretty(&result)?.as_bytes())?;
        self.measured_s += result.seconds;
        self.measured += 1;
        self.done += 1;
        self.results.insert(id.to_string(), result);
        Ok(())
    }

    /// Trains `method` on the first `n` Fanta side grasps (ARGN edited by `edit`) for seed
    /// `seed`; with `fresh`, from fresh weights whatever the build's backbone (Table 4's
    /// variants: the shipped backbone is the complete network's, and every variant of the
    /// table starts alike).
    fn fanta_library(
        &self,
        dir: &Path,
        method: Method,
        n: usize,
        edit: fn(&mut ArgnConfig),
        seed: usize,
        fresh: bool,
    ) -> Result<SkillLibrary> {
        let path = self.fanta_demos()?;
        let mut episodes = read_episodes(&path, &EpisodeFilter::default().skill(Skill::SideGrasp))
            .with_context(|| format!("reading {}", path.display()))?;
        episodes.truncate(n);
        let mut training = self.build_for(seed).training(method);
        let data = demo_samples(&episodes, Some(&self.gss), training.stabilize.as_ref());
        edit(&mut training.argn);
        if fresh {
            training.init = None;
        }
        let model = train_skill(
            &self.robot,
            Skill::SideGrasp,
            &data.samples,
            &data.objects,
            &[path.display().to_string()],
            &training,
        )?;
        Ok(SkillLibrary::from_models(dir, vec![model]))
    }
}

/// Student's t, 97.5 % quantile, for 1 to 10 degrees of freedom.
const T975: [f64; 10] = [
    12.71, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228,
];

/// Mean ± half-width of the 95 % interval of per-seed rates, or with one seed the Wilson
/// interval of its trials. `None` when nothing was measured.
fn summarise(per_seed: &[(usize, usize)]) -> Option<(f64, f64)> {
    let rates: Vec<f64> = per_seed
        .iter()
        .filter(|(_, n)| *n > 0)
        .map(|&(k, n)| k as f64 / n as f64)
        .collect();
    match rates.len() {
        0 => None,
        1 => {
            let (k, n) = per_seed.iter().find(|(_, n)| *n > 0).copied()?;
            let [lo, hi] = rgmp::eval::protocol::wilson(k, n);
            Some((rates[0], (hi - lo) / 2.0))
        }
        m => {
            let mean = rates.iter().sum::<f64>() / m as f64;
            let var = rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (m - 1) as f64;
            let t = T975.get(m - 2).copied().unwrap_or(1.96);
            Some((mean, t * (var / m as f64).sqrt()))
        }
    }
}

fn fmt(v: Option<(f64, f64)>) -> String {
    v.map_or("—".into(), |(m, h)| format!("{m:.2} ± {h:.2}"))
}

/// What a metric counts, per object count: (successes, trials).
#[derive(Clone, Copy)]
enum Metric {
    AccS,
    AccT,
    Acc,
    AccAIn,
    AccTAIn,
}

impl Metric {
    fn of(self, c: &ObjectCounts) -> (usize, usize) {
        match self {
            Metric::AccS => (c.skill_ok, c.trials),
            Metric::AccT => (c.executed, c.skill_ok),
            Metric::Acc => (c.executed, c.trials),
            Metric::AccAIn => (c.executed_a_in, c.trials),
            Metric::AccTAIn => (c.executed_a_in, c.skill_ok),
        }
    }
}

impl Runner {
    /// A metric on `object` over the seeds of cell `id(seed)`.
    fn value(&self, id: &dyn Fn(usize) -> String, object: &str, m: Metric) -> Option<(f64, f64)> {
        let per_seed: Vec<(usize, usize)> = (0..self.settings.seeds)
            .filter_map(|s| self.results.get(&id(s)))
            .filter_map(|r| r.objects.iter().find(|o| o.object == object))
            .map(|c| m.of(c))
            .collect();
        summarise(&per_seed)
    }

    /// The mean of a metric over `objects` (per seed, then over seeds).
    fn average(
        &self,
        id: &dyn Fn(usize) -> String,
        objects: &[&str],
        m: Metric,
    ) -> Option<(f64, f64)> {
        let per_seed: Vec<f64> = (0..self.settings.seeds)
            .filter_map(|s| self.results.get(&id(s)))
            .map(|r| {
                let rates: Vec<f64> = objects
                    .iter()
                    .filter_map(|o| r.objects.iter().find(|c| c.object == *o))
                    .map(|c| {
                        let (k, n) = m.of(c);
                        k as f64 / n.max(1) as f64
                    })
                    .collect();
                rates.iter().sum::<f64>() / rates.len().max(1) as f64
            })
            .collect();
        let n = per_seed.len();
        if n == 0 {
            return None;
        }
        if n == 1 {
            // One seed: the Wilson interval of its trials pooled over the objects.
            let r = (0..self.settings.seeds).find_map(|s| self.results.get(&id(s)))?;
            let (k, t) = objects
                .iter()
                .filter_map(|o| r.objects.iter().find(|c| c.object == *o))
                .map(|c| m.of(c))
                .fold((0, 0), |(a, b), (k, n)| (a + k, b + n));
            let [lo, hi] = rgmp::eval::protocol::wilson(k, t);
            return Some((per_seed[0], (hi - lo) / 2.0));
        }
        let mean = per_seed.iter().sum::<f64>() / n as f64;
        let half = {
            let var = per_seed.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
            T975.get(n - 2).copied().unwrap_or(1.96) * (var / n as f64).sqrt()
        };
        Some((mean, half))
    }
}

const T1_OBJECTS: [&str; 5] = ["fanta", "sprite", "tissue", "squashed_coke", "hand"];
const T2_OBJECTS: [&str; 4] = ["fanta", "coke", "spray", "hand"];
const T3_OBJECTS: [&str; 2] = ["tissue", "squashed_coke"];

pub fn run(args: Args) -> Result<()> {
    let quick = args.quick;
    if let Some(t) = args.tables.iter().find(|t| !(1..=5).contains(*t)) {
        bail!("--tables: table {t} does not exist (1 to 5)");
    }
    let preset = if quick { Preset::Tiny } else { Preset::Small };
    let settings = Settings {
        preset: preset.as_str().into(),
        demos: args.demos.unwrap_or(if quick { 12 } else { 40 }),
        epochs: args.epochs.unwrap_or(if quick {
            8
        } else {
            rgmp::library::DEFAULT_EPOCHS
        }),
        trials: args.trials.unwrap_or(if quick { 4 } else { 20 }),
        seeds: args.seeds.unwrap_or(if quick { 1 } else { 3 }),
        rgmp_version: env!("CARGO_PKG_VERSION").into(),
    };
    if settings.demos < 4 || settings.trials == 0 || settings.seeds == 0 || settings.epochs == 0 {
        bail!("--demos must be at least 4, and --trials, --seeds and --epochs at least 1");
    }
    let out = args.out.clone();
    std::fs::create_dir_all(&out).with_context(|| format!("creating {}", out.display()))?;
    let stamp = out.join("paper.json");
    match std::fs::read_to_string(&stamp) {
        Ok(text) if args.resume => {
            let earlier: Settings = serde_json::from_str(&text)
                .with_context(|| format!("{}: not the settings of a paper run", stamp.display()))?;
            if earlier != settings {
                bail!(
                    "--resume: {} was made with other settings ({earlier:?}); resume with the same \
                     flags, or use another --out",
                    stamp.display()
                );
            }
        }
        _ => {
            if !args.resume {
                for sub in ["cells", "models", "demos", "demos-fanta"] {
                    let p = out.join(sub);
                    if p.exists() {
                        std::fs::remove_dir_all(&p)
                            .with_context(|| format!("removing {}", p.display()))?;
                    }
                }
            }
        }
    }
    write_atomically(&stamp, serde_json::to_string_pretty(&settings)?.as_bytes())?;

    let mut build = LibraryBuild::default_demo(out.clone(), 1);
    build.preset = preset;
    build.head = Head::Keypoints;
    build.demos_per_skill = settings.demos;
    build.epochs = settings.epochs;
    let tables: Vec<u8> = args.tables.clone();
    let has = |t: u8| tables.contains(&t);
    let seeds = settings.seeds;
    let sizes: Vec<usize> = (1..=5).map(|k| k * settings.demos).collect();
    let total = seeds
        * (usize::from(has(1)) * BACKBONES.len() * 2
            + usize::from(has(2)) * (BACKBONES.len() + 1)
            + usize::from(has(3)) * 2
            + usize::from(has(4)) * 3
            + usize::from(has(5)) * 2 * (sizes.len() - 1));
    let mut r = Runner {
        out: out.clone(),
        settings: settings.clone(),
        build,
        robot: Arc::new(Robot::default_arm().context("loading the embedded robot")?),
        gss: Gss::offline(),
        started: Instant::now(),
        done: 0,
        total,
        measured_s: 0.0,
        measured: 0,
        results: BTreeMap::new(),
    };
    eprintln!(
        "[paper] {} cells: tables {:?}, {} seed(s), {} trials per object, {} demonstrations, {} epochs, the {} network",
        total, tables, seeds, settings.trials, settings.demos, settings.epochs, settings.preset
    );

    // Table 1 (and 3's models): every backbone trained on the three skills' demonstrations.
    if has(1) || has(3) {
        r.skill_demos()?;
    }
    let t1_model = |m: Method, s: usize| format!("t1-{m}-s{s}");
    for s in 0..seeds {
        for (m, _, _) in BACKBONES {
            let wanted_t1 = has(1);
            let wanted_t3 = has(3) && matches!(m, Method::Diffusion | Method::Argn);
            if !wanted_t1 && !wanted_t3 {
                continue;
            }
            let model_id = t1_model(m, s);
            let lib = |r: &Runner| {
                r.library(&model_id, |dir| {
                    Ok(train_from_recorded(&r.build_for(s), &r.robot, &r.gss, dir, m, |_| {})?.0)
                })
            };
            if wanted_t1 {
                for sel in [Selection::Names, Selection::Rules] {
                    let id = format!(
                        "t1/{m}/{}/s{s}",
                        if sel == Selection::Names {
                            "names"
                        } else {
                            "rules"
                        }
                    );
                    r.cell(&id, lib, &T1_OBJECTS, sel, RefineMode::None, s)?;
                }
            }
            if wanted_t3 {
                let id = format!("t3/{m}/s{s}");
                r.cell(
                    &id,
                    lib,
                    &T3_OBJECTS,
                    Selection::Rules,
                    RefineMode::PROJECT,
                    s,
                )?;
            }
        }
    }
    // Tables 2, 4 and 5: side grasps trained on Fanta only.
    let fanta_methods = [
        Method::Cnn,
        Method::Transformer,
        Method::Diffusion,
        Method::MaskPoly,
        Method::Argn,
    ];
    for s in 0..seeds {
        if has(2) {
            for m in fanta_methods {
                let id = format!("t2/{m}/s{s}");
                let model = format!("fanta-{m}-n{}-s{s}", sizes[0]);
                let n = sizes[0];
                r.cell(
                    &id,
                    |r: &Runner| {
                        r.library(&model, |dir| r.fanta_library(dir, m, n, |_| {}, s, false))
                    },
                    &T2_OBJECTS,
                    Selection::Rules,
                    RefineMode::None,
                    s,
                )?;
            }
        }
        if has(4) {
            for (name, _, edit) in ABLATIONS {
                if name == "complete" {
                    continue; // Table 2's ARGN row.
                }
                let id = format!("t4/{name}/s{s}");
                let model = format!("fanta-argn-{name}-n{}-s{s}", sizes[0]);
                let n = sizes[0];
                r.cell(
                    &id,
                    |r: &Runner| {
                        r.library(&model, |dir| {
                            r.fanta_library(dir, Method::Argn, n, edit, s, true)
                        })
                    },
                    &T2_OBJECTS,
                    Selection::Rules,
                    RefineMode::None,
                    s,
                )?;
            }
        }
        if has(5) {
            for m in [Method::Diffusion, Method::Argn] {
                for &n in &sizes[1..] {
                    let id = format!("t5/{m}/n{n}/s{s}");
                    let model = format!("fanta-{m}-n{n}-s{s}");
                    r.cell(
                        &id,
                        |r: &Runner| {
                            r.library(&model, |dir| r.fanta_library(dir, m, n, |_| {}, s, false))
                        },
                        &["fanta"],
                        Selection::Rules,
                        RefineMode::None,
                        s,
                    )?;
                }
            }
        }
    }
    // Tables 4 and 5 reuse Table 2's cells at the base size; measure them when Table 2 was
    // not asked for.
    if !has(2) && (has(4) || has(5)) {
        for s in 0..seeds {
            let ms: &[Method] = if has(5) {
                &[Method::Diffusion, Method::Argn]
            } else {
                &[Method::Argn]
            };
            for &m in ms {
                let id = format!("t2/{m}/s{s}");
                let model = format!("fanta-{m}-n{}-s{s}", sizes[0]);
                let n = sizes[0];
                r.total += 1;
                r.cell(
                    &id,
                    |r: &Runner| {
                        r.library(&model, |dir| r.fanta_library(dir, m, n, |_| {}, s, false))
                    },
                    &T2_OBJECTS,
                    Selection::Rules,
                    RefineMode::None,
                    s,
                )?;
            }
        }
    }

    let md = write_tables(&r, &tables, &sizes)?;
    let md_path = out.join("paper.md");
    write_atomically(&md_path, md.as_bytes())?;
    // Every trial of every cell, one JSON object per line with its cell.
    let mut lines = String::new();
    for id in r.results.keys() {
        let p = out
            .join("cells")
            .join(format!("{}.trials.json", id.replace('/', "__")));
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let trials: Vec<serde_json::Value> = serde_json::from_str(&text)?;
        for t in trials {
            lines.push_str(&serde_json::json!({ "cell": id, "trial": t }).to_string());
            lines.push('\n');
        }
    }
    write_atomically(&out.join("trials.jsonl"), lines.as_bytes())?;
    write_rrd(&out, &r)?;
    println!(
        "wrote {} ({} cells, {:.0} s)",
        md_path.display(),
        r.results.len(),
        r.started.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `paper.md`: each table laid out like the paper's, ours beside the paper's.
fn write_tables(r: &Runner, tables: &[u8], sizes: &[usize]) -> Result<String> {
    let s = &r.settings;
    let mut md = String::new();
    writeln!(md, "# The paper's tables, re-run in the simulated world\n")?;
    writeln!(
        md,
        "`rgmp paper` (rgmp {}): {} training seed(s), {} trials per object and seed, {} \
         demonstrations per skill (Table 5: {:?}), at most {} epochs, ARGN's `{}` network; the \
         baselines train in the same harness on the same demonstrations and image size. Each \
         cell: ours as mean ± half-width of a 95 % interval (Student's t over seeds; with one \
         seed, the Wilson interval of its trials), then the paper's figure in brackets. Acc_t \
         counts the trials with the right skill whose grasp lifted and held the object in \
         physics.\n",
        s.rgmp_version, s.seeds, s.trials, s.demos, sizes, s.epochs, s.preset
    )?;
    let paper = |v: Option<f64>| v.map_or(String::new(), |p| format!(" [{p:.2}]"));

    if tables.contains(&1) {
        writeln!(
            md,
            "## Table 1 (`tb:real`): names-only selection (\"Qwen-VL\") against GSS\n"
        )?;
        let mut head = "| backbone | selector |".to_string();
        let mut sep = "|---|---|".to_string();
        for o in T1_OBJECTS {
            write!(head, " {o} Acc_s | {o} Acc_t | {o} Acc |")?;
            sep.push_str("---|---|---|");
        }
        writeln!(md, "{head}\n{sep}")?;
        let mut gain = vec![];
        for (m, label, _) in BACKBONES {
            let p = paper_figures::T1
                .iter()
                .find(|(k, _)| *k == m.as_str())
                .map(|(_, v)| v);
            for (si, sel) in ["names", "rules"].into_iter().enumerate() {
                let id = |seed: usize| format!("t1/{m}/{sel}/s{seed}");
                let mut row = format!(
                    "| {label} | {} |",
                    if sel == "names" {
                        "names (Qwen-VL)"
                    } else {
                        "GSS"
                    }
                );
                for (oi, o) in T1_OBJECTS.iter().enumerate() {
                    for (k, metric) in [Metric::AccS, Metric::AccT, Metric::Acc]
                        .into_iter()
                        .enumerate()
                    {
                        let ours = fmt(r.value(&id, o, metric));
                        write!(row, " {ours}{} |", paper(p.map(|v| v[si][oi][k])))?;
                    }
                }
                writeln!(md, "{row}")?;
            }
            let names = r.average(
                &|seed| format!("t1/{m}/names/s{seed}"),
                &T1_OBJECTS,
                Metric::AccS,
            );
            let rules = r.average(
                &|seed| format!("t1/{m}/rules/s{seed}"),
                &T1_OBJECTS,
                Metric::AccS,
            );
            if let (Some(a), Some(b)) = (names, rules) {
                gain.push(b.0 - a.0);
            }
        }
        if !gain.is_empty() {
            let g = gain.iter().sum::<f64>() / gain.len() as f64;
            writeln!(
                md,
                "\nGSS changes Acc_s by {:+.2} on average over these objects against names-only \
                 selection (the paper reports +0.15 to +0.25). {}\n",
                g,
                if g >= 0.15 {
                    "This agrees with the paper."
                } else if g > 0.0 {
                    "That is a smaller gain than the paper's."
                } else {
                    "Here GSS does not improve skill selection, unlike the paper's claim."
                }
            )?;
        }
    }

    let fanta_label = |m: Method| -> &'static str {
        match m {
            Method::MaskPoly => "mask-poly (ridge cubic of the mask)",
            _ => BACKBONES
                .iter()
                .find(|(k, _, _)| *k == m)
                .map_or("?", |b| b.1),
        }
    };
    if tables.contains(&2) {
        writeln!(
            md,
            "## Table 2 (`tb:grasp`): trained on {} Fanta side grasps only\n",
            sizes[0]
        )?;
        writeln!(
            md,
            "| method | fanta | coke | spray | hand | average |\n|---|---|---|---|---|---|"
        )?;
        let mut avgs = BTreeMap::new();
        for m in [
            Method::Cnn,
            Method::Transformer,
            Method::Diffusion,
            Method::MaskPoly,
            Method::Argn,
        ] {
            let id = |seed: usize| format!("t2/{m}/s{seed}");
            let p = paper_figures::T2
                .iter()
                .find(|(k, _)| *k == m.as_str())
                .map(|(_, v)| v);
            let mut row = format!("| {} |", fanta_label(m));
            for (oi, o) in T2_OBJECTS.iter().enumerate() {
                write!(
                    row,
                    " {}{} |",
                    fmt(r.value(&id, o, Metric::Acc)),
                    paper(p.map(|v| v[oi]))
                )?;
            }
            let avg = r.average(&id, &T2_OBJECTS, Metric::Acc);
            write!(row, " {}{} |", fmt(avg), paper(p.map(|v| v[4])))?;
            writeln!(md, "{row}")?;
            if let Some(a) = avg {
                avgs.insert(m.as_str(), a.0);
            }
        }
        if let (Some(&a), Some(d)) = (avgs.get("argn"), avgs.get("diffusion")) {
            // The methods strictly above ARGN, best first.
            let mut above: Vec<(&str, f64)> = avgs
                .iter()
                .filter(|(_, v)| **v > a)
                .map(|(k, v)| (*k, *v))
                .collect();
            above.sort_by(|x, y| y.1.total_cmp(&x.1));
            writeln!(
                md,
                "\nAverage Acc: ARGN {a:.2}, diffusion {d:.2} (paper: 0.87 and 0.70). {}\n",
                match above.first() {
                    None => "No method beats ARGN here (ties included), as the paper claims."
                        .to_string(),
                    Some((best, _)) =>
                        format!("`{best}` beats ARGN on these objects, unlike the paper's claim."),
                }
            )?;
        }
    }

    if tables.contains(&3) {
        writeln!(
            md,
            "## Table 3 (`tb:abla1`): the GMM off (a_in) and on (a*, `project` refinement)\n"
        )?;
        writeln!(
            md,
            "| method | GMM | tissue Acc_s | tissue Acc_t | tissue Acc | squashed Acc_s | squashed Acc_t | squashed Acc |\n|---|---|---|---|---|---|---|---|"
        )?;
        let mut effect = vec![];
        for m in [Method::Diffusion, Method::Argn] {
            let id = |seed: usize| format!("t3/{m}/s{seed}");
            let p = paper_figures::T3
                .iter()
                .find(|(k, _)| *k == m.as_str())
                .map(|(_, v)| v);
            for (gi, on) in [false, true].into_iter().enumerate() {
                let mut row = format!("| {} | {} |", fanta_label(m), if on { "✓" } else { "—" });
                for (oi, o) in T3_OBJECTS.iter().enumerate() {
                    let metrics = if on {
                        [Metric::AccS, Metric::AccT, Metric::Acc]
                    } else {
                        [Metric::AccS, Metric::AccTAIn, Metric::AccAIn]
                    };
                    for (k, metric) in metrics.into_iter().enumerate() {
                        write!(
                            row,
                            " {}{} |",
                            fmt(r.value(&id, o, metric)),
                            paper(p.map(|v| v[gi][oi * 3 + k]))
                        )?;
                    }
                }
                writeln!(md, "{row}")?;
            }
            if let (Some(off), Some(on)) = (
                r.average(&id, &T3_OBJECTS, Metric::AccAIn),
                r.average(&id, &T3_OBJECTS, Metric::Acc),
            ) {
                effect.push((m, on.0 - off.0));
            }
        }
        for (m, d) in effect {
            writeln!(
                md,
                "\nFor {m}, the GMM changes the mean Acc by {d:+.2} (the paper: it helps). {}",
                if d > 0.0 {
                    "It helps here too."
                } else if d < 0.0 {
                    "Here it hurts."
                } else {
                    "Here it changes nothing."
                }
            )?;
        }
        writeln!(md)?;
    }

    if tables.contains(&4) {
        writeln!(
            md,
            "## Table 4 (`tb:abla2`): ARGN's components (Table 2's protocol)\n"
        )?;
        writeln!(md, "| RoPE | SMB | CMB | fanta | coke | spray | hand | average |\n|---|---|---|---|---|---|---|---|")?;
        let mut avgs = vec![];
        for (i, (name, label, _)) in ABLATIONS.iter().enumerate() {
            let id = |seed: usize| {
                if *name == "complete" {
                    format!("t2/argn/s{seed}")
                } else {
                    format!("t4/{name}/s{seed}")
                }
            };
            let tick = |off: bool| if off { "—" } else { "✓" };
            let mut row = format!(
                "| {} | {} | {} |",
                tick(*name == "no-rope"),
                tick(*name == "no-smb"),
                tick(*name == "no-cmb")
            );
            for (oi, o) in T2_OBJECTS.iter().enumerate() {
                write!(
                    row,
                    " {}{} |",
                    fmt(r.value(&id, o, Metric::Acc)),
                    paper(Some(paper_figures::T4[i][oi]))
                )?;
            }
            let avg = r.average(&id, &T2_OBJECTS, Metric::Acc);
            write!(row, " {} |", fmt(avg))?;
            writeln!(md, "{row}")?;
            if let Some(a) = avg {
                avgs.push((*label, a.0));
            }
        }
        if let Some(&(_, complete)) = avgs.iter().find(|(l, _)| *l == "complete") {
            let better: Vec<&str> = avgs
                .iter()
                .filter(|(_, v)| *v > complete)
                .map(|(l, _)| *l)
                .collect();
            writeln!(
                md,
                "\n{}\n",
                if better.is_empty() {
                    "No ablation beats the complete network here (ties included), as in the paper."
                        .to_string()
                } else {
                    format!(
                        "ARGN {} beats the complete network here; the paper has the complete \
                         network best.",
                        better.join(" and ")
                    )
                }
            )?;
        }
    }

    if tables.contains(&5) {
        writeln!(
            md,
            "## Table 5 (`tb:effi`): Acc on Fanta against the number of demonstrations\n"
        )?;
        let mut head = "| method |".to_string();
        let mut sep = "|---|".to_string();
        for n in sizes {
            write!(head, " {n} |")?;
            sep.push_str("---|");
        }
        writeln!(md, "{head}\n{sep}")?;
        let mut series = vec![];
        for (pi, (m, colour)) in [(Method::Diffusion, ORANGE), (Method::Argn, BLUE)]
            .into_iter()
            .enumerate()
        {
            let mut row = format!("| {} |", fanta_label(m));
            let mut points = vec![];
            let mut bars = vec![];
            for (k, &n) in sizes.iter().enumerate() {
                let id = |seed: usize| {
                    if k == 0 {
                        format!("t2/{m}/s{seed}")
                    } else {
                        format!("t5/{m}/n{n}/s{seed}")
                    }
                };
                let v = r.value(&id, "fanta", Metric::Acc);
                write!(
                    row,
                    " {}{} |",
                    fmt(v),
                    paper(Some(paper_figures::T5[pi][k]))
                )?;
                if let Some((mean, half)) = v {
                    points.push((n as f64, mean));
                    bars.push(((mean - half).max(0.0), (mean + half).min(1.0)));
                }
            }
            writeln!(md, "{row}")?;
            let mut s = Series::new(fanta_label(m), colour, points);
            s.error = Some(bars);
            series.push(s);
        }
        let chart = LineChart {
            title: "Data efficiency: Acc on Fanta".into(),
            x_label: "demonstrations".into(),
            y_label: "Acc (share of trials lifted)".into(),
            log_y: false,
            series,
        };
        let png = r.out.join("table5.png");
        match chart.render(640, 400) {
            Ok(img) => {
                img.save(&png)
                    .with_context(|| format!("writing {}", png.display()))?;
                writeln!(md, "\n![Table 5](table5.png)\n")?;
            }
            Err(e) => writeln!(md, "\n(no plot: {e})\n")?,
        }
    }
    Ok(md)
}

/// `paper.rrd`: per cell, each trial's outcome as scalars on the `trial` timeline
/// (`paper/<cell>/skill_ok`, `.../executed`, `.../executed_a_in`), for the Rerun viewer.
fn write_rrd(out: &Path, r: &Runner) -> Result<()> {
    let path = out.join("paper.rrd");
    let logger = rgmp_rerun::Logger::with_blueprint(
        "rgmp-paper",
        rgmp_rerun::Sink::File(path.clone()),
        None,
    )?;
    for id in r.results.keys() {
        let p = out
            .join("cells")
            .join(format!("{}.trials.json", id.replace('/', "__")));
        let text =
            std::fs::read_to_string(&p).with_context(|| format!("reading {}", p.display()))?;
        let trials: Vec<serde_json::Value> = serde_json::from_str(&text)?;
        let id = id.clone();
        logger.submit(move |rec| {
            for (i, t) in trials.iter().enumerate() {
                rec.set_time_sequence("trial", i as i64);
                for key in ["skill_ok", "executed", "executed_a_in"] {
                    let v = f64::from(u8::from(t[key].as_bool().unwrap_or(false)));
                    rgmp_rerun::log_scalar(rec, &format!("paper/{id}/{key}"), v)?;
                }
            }
            Ok(())
        });
    }
    logger
        .finish()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}
