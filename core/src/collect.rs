//! Scripted demonstrations: a scene per seed, the expert's plan for the target, the observation
//! rendered by the head camera and the minimum-jerk motion, recorded episode by episode to MCAP.
//!
//! One implementation serves `rgmp collect` and `rgmp demo`.
//!
//! ```
//! use rgmp::collect::{collect, CollectConfig};
//! use rgmp::record::{read_episodes, EpisodeFilter, Recorder};
//! use rgmp::robot::Robot;
//! use rgmp::Skill;
//! # let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("demos.mcap");
//! let robot = Robot::default_arm().unwrap();
//! let mut cfg = CollectConfig::new(Skill::SideGrasp, &["fanta"], 2, 1);
//! cfg.width = 64;
//! cfg.height = 48;
//! let mut rec = Recorder::create(&path).unwrap();
//! collect(&robot, &cfg, &mut rec, |_, _| {}).unwrap();
//! assert_eq!(rec.finish().unwrap(), 2);
//! let episodes = read_episodes(&path, &EpisodeFilter::default()).unwrap();
//! assert_eq!(episodes[1].episode.meta.scene_seed, Some(2));
//! ```

use crate::expert::{self, ExpertError};
use crate::record::Timestamp;
use crate::record::{DepthImage, EpisodeMeta, JointSample, Provenance, RecordError, Recorder};
use crate::robot::Robot;
use crate::scene::{Camera, RenderOptions, Scene, SceneConfig, SceneError, OBJECT_NAMES};
use crate::types::Skill;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// Which other objects share the table with the target.
#[derive(Debug, Clone, PartialEq)]
pub enum Distractors {
    /// These, in every episode.
    Fixed(Vec<String>),
    /// Between 0 and `max` drawn from `pool` per episode (from the episode's seed), never the
    /// episode's target nor one [`confusable`] with it.
    Random { pool: Vec<String>, max: usize },
}

/// What to collect.
#[derive(Debug, Clone, PartialEq)]
pub struct CollectConfig {
    pub skill: Skill,
    /// Target objects, used in turn: episode `k` grasps `targets[k % len]`.
    pub targets: Vec<String>,
    pub distractors: Distractors,
    pub episodes: usize,
    /// Seed of the first scene; episode `k` uses `seed + k`.
    pub seed: u64,
    pub width: u32,
    pub height: u32,
    /// Joint-state rate of the recorded motion, Hz.
    pub rate_hz: f64,
    /// Record the depth image with the observation.
    pub depth: bool,
}

impl CollectConfig {
    /// `episodes` demonstrations of `skill` on `targets`, no distractors, 640×480, 100 Hz, with
    /// depth.
    pub fn new(skill: Skill, targets: &[&str], episodes: usize, seed: u64) -> Self {
        CollectConfig {
            skill,
            targets: targets.iter().map(|s| s.to_string()).collect(),
            distractors: Distractors::Fixed(Vec::new()),
            episodes,
            seed,
            width: 640,
            height: 480,
            rate_hz: 100.0,
            depth: true,
        }
    }
}

/// The instruction recorded with a demonstration of grasping `object`.
pub fn instruction_for(object: &str) -> String {
    format!("pick up the {}", object.replace('_', " "))
}

/// Why a collection stopped. Episodes finished before the error are in the recorder.
#[derive(Debug, thiserror::Error)]
pub enum CollectError {
    #[error("collect: {0}")]
    Config(String),
    #[error("episode {episode}: scene seed {seed}: {source}")]
    Scene {
        episode: usize,
        seed: u64,
        source: SceneError,
    },
    #[error("episode {episode}: scene seed {seed}: {source}")]
    Expert {
        episode: usize,
        seed: u64,
        source: ExpertError,
    },
    #[error("episode {episode}: {source}")]
    Record { episode: usize, source: RecordError },
}

/// Records `cfg.episodes` demonstrations into `rec`, calling `progress(done, total)` after each.
/// Returns the number recorded. The recorder is left open (call [`Recorder::finish`]).
pub fn collect(
    robot: &Robot,
    cfg: &CollectConfig,
    rec: &mut Recorder,
    mut progress: impl FnMut(usize, usize),
) -> Result<usize, CollectError> {
    cfg.validate()?;
    for k in 0..cfg.episodes {
        let seed = cfg.seed + k as u64;
        let target = cfg.targets[k % cfg.targets.len()].as_str();
        let mut names = vec![target.to_string()];
        names.extend(distractors_for(&cfg.distractors, target, seed));
        let refs: Vec<&str> = names.iter().map(String::as_str).collect();
        let scene_cfg = SceneConfig::new(seed, &refs).with_size(cfg.width, cfg.height);
        let scene = Scene::generate(&scene_cfg, robot).map_err(|source| CollectError::Scene {
            episode: k,
            seed,
            source,
        })?;
        let plan =
            expert::plan(&scene, robot, 0, cfg.skill).map_err(|source| CollectError::Expert {
                episode: k,
                seed,
                source,
            })?;
        let frame = scene.render(robot, &RenderOptions::default());
        let depth = if cfg.depth {
            Some(
                DepthImage::from_raw(frame.width(), frame.height(), frame.depth.clone())
                    .ok_or_else(|| {
                        CollectError::Config(format!(
                            "episode {k}: the depth image does not match the frame size"
                        ))
                    })?,
            )
        } else {
            None
        };
        let mut meta = EpisodeMeta::new(cfg.skill, instruction_for(target));
        meta.object = Some(target.to_string());
        meta.box_px = Some(scene.objects[0].bbox_px);
        meta.scene_seed = Some(seed);
        // The calibration a user would have: the nominal head camera. The scene's mounting
        // error (camera shake) is in the image, not in what training is told.
        let calibrated = Camera::head(cfg.width, cfg.height);
        meta.provenance = Provenance::current(Some(calibrated), Some(robot.urdf_text().as_bytes()));
        let record = |e| CollectError::Record {
            episode: k,
            source: e,
        };
        // The observation is captured now; the motion follows on the simulated clock.
        let t0 = Timestamp::now();
        rec.begin_episode(meta, t0, &frame.rgb, depth.as_ref())
            .map_err(record)?;
        for p in expert::trajectory(robot, &robot.home(), &plan.joints, cfg.rate_hz) {
            rec.push_joint_state(&JointSample {
                stamp: t0.add_secs(p.t),
                position: p.position.0,
                velocity: p.velocity,
            })
            .map_err(record)?;
        }
        rec.end_episode(plan.joints).map_err(record)?;
        progress(k + 1, cfg.episodes);
    }
    Ok(cfg.episodes)
}

impl CollectConfig {
    /// Checks the object names and the rate (before anything is written).
    pub fn validate(&self) -> Result<(), CollectError> {
        let cfg = self;
        if cfg.targets.is_empty() {
            return Err(CollectError::Config("no target object given".into()));
        }
        let pool: &[String] = match &cfg.distractors {
            Distractors::Fixed(v) => v,
            Distractors::Random { pool, .. } => pool,
        };
        for name in cfg.targets.iter().chain(pool) {
            if !OBJECT_NAMES.contains(&name.as_str()) {
                return Err(CollectError::Config(format!(
                    "unknown object {name:?}; known objects: {}",
                    OBJECT_NAMES.join(", ")
                )));
            }
        }
        if !(cfg.rate_hz > 0.0 && cfg.rate_hz <= 10_000.0) {
            return Err(CollectError::Config(format!(
                "rate must be in (0, 10000] Hz, got {}",
                cfg.rate_hz
            )));
        }
        Ok(())
    }
}

/// Objects that should not share a scene because one instruction names both ("the coke" and
/// the squashed Coke can).
pub fn confusable(a: &str, b: &str) -> bool {
    let pair = |x: &str, y: &str| (a == x && b == y) || (a == y && b == x);
    pair("coke", "squashed_coke")
}

/// The distractors of the episode with scene seed `seed` (deterministic).
pub fn distractors_for(d: &Distractors, target: &str, seed: u64) -> Vec<String> {
    match d {
        Distractors::Fixed(v) => v.clone(),
        Distractors::Random { pool, max } => {
            let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0xD157_AC70);
            let mut candidates: Vec<&String> = pool
                .iter()
                .filter(|n| *n != target && !confusable(n, target))
                .collect();
            candidates.shuffle(&mut rng);
            let n = rng.gen_range(0..=(*max).min(candidates.len()));
            candidates.into_iter().take(n).cloned().collect()
        }
    }
}
