//! The paper's evaluation protocol in the simulated world: per target object, trials in new
//! seeded scenes (the target plus up to two distractors), an instruction naming the target, one
//! pipeline step each; Acc_s (GSS chose the object's skill), Acc_t (the execution check passes,
//! among the trials with the right skill) and Acc = Acc_s × Acc_t (the share of trials that
//! succeed end to end).

use crate::collect::{distractors_for, Distractors};
use crate::pipeline::{GroundTruth, Observation, Rgmp, Trace};
use crate::scene::{Scene, SceneConfig, SceneError, OBJECT_NAMES};
use crate::types::Skill;
use serde::Serialize;
use std::fmt::Write as _;

/// What to evaluate.
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    pub objects: Vec<String>,
    pub trials: usize,
    pub seed: u64,
    /// At most this many distractors per scene (drawn per trial, never confusable with the
    /// target, e.g. no squashed Coke beside "the coke").
    pub max_distractors: usize,
    pub width: u32,
    pub height: u32,
}

impl Protocol {
    pub fn new(objects: &[&str], trials: usize, seed: u64) -> Self {
        Protocol {
            objects: objects.iter().map(|s| s.to_string()).collect(),
            trials,
            seed,
            max_distractors: 2,
            width: 640,
            height: 480,
        }
    }
}

/// One trial's outcome.
#[derive(Debug, Clone, Serialize)]
pub struct TrialResult {
    pub object: String,
    pub trial: usize,
    pub scene_seed: u64,
    pub instruction: String,
    pub distractors: Vec<String>,
    pub expected_skill: Skill,
    /// The skill GSS chose (`None` when the step failed before choosing).
    pub chosen_skill: Option<Skill>,
    pub skill_ok: bool,
    /// IoU of the GSS box with the target's.
    pub iou: Option<f64>,
    pub executed: bool,
    pub position_error_m: Option<f64>,
    /// Why the trial failed: the step's error or the check's reasons.
    pub failure: Option<String>,
}

/// Accuracy on one object.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectScore {
    pub object: String,
    pub trials: usize,
    pub acc_s: f64,
    /// `None` when no trial chose the right skill.
    pub acc_t: Option<f64>,
    pub acc: f64,
}

/// The whole evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub objects: Vec<ObjectScore>,
    pub trials: Vec<TrialResult>,
    /// Median wall time of a step, milliseconds.
    pub median_step_ms: f64,
}

/// Errors that stop an evaluation (a failing trial does not).
#[derive(Debug, thiserror::Error)]
pub enum ProtocolError {
    #[error("eval: {0}")]
    Config(String),
    #[error("eval: {object}, trial {trial}: {source}")]
    Scene {
        object: String,
        trial: usize,
        source: SceneError,
    },
}

/// How the instruction of trial `trial` names `object`.
pub fn instruction(object: &str, trial: usize) -> String {
    let (brand, plain) = match object {
        "fanta" => ("Fanta", "Fanta can"),
        "sprite" => ("Sprite", "Sprite can"),
        "coke" => ("Coke", "Coke can"),
        "squashed_coke" => ("the squashed Coke can", "crushed can"),
        "tissue" => ("a tissue", "tissue"),
        "spray" => ("the spray bottle", "spray bottle"),
        "hand" => ("to shake the hand", "hand"),
        "cup" => ("the cup", "cup"),
        "box" => ("the box", "box"),
        other => (other, other),
    };
    match trial % 3 {
        0 => format!("I want {brand}"),
        1 => format!("pick up the {plain}"),
        _ => format!("hand me the {plain}"),
    }
}

/// Scene seed of trial `trial` of object number `index`.
fn trial_seed(seed: u64, index: usize, trial: usize) -> u64 {
    seed.wrapping_mul(1_000_003)
        .wrapping_add(index as u64 * 10_007)
        .wrapping_add(trial as u64)
}

/// Runs the protocol. `on_trial` sees every trial with its trace (when the step produced one),
/// e.g. to log it.
pub fn evaluate(
    rgmp: &Rgmp,
    protocol: &Protocol,
    mut on_trial: impl FnMut(&TrialResult, Option<&Trace>),
) -> Result<EvalReport, ProtocolError> {
    if protocol.objects.is_empty() || protocol.trials == 0 {
        return Err(ProtocolError::Config(
            "need at least one object and one trial".into(),
        ));
    }
    for o in &protocol.objects {
        if !OBJECT_NAMES.contains(&o.as_str()) {
            return Err(ProtocolError::Config(format!(
                "unknown object {o:?}; known objects: {}",
                OBJECT_NAMES.join(", ")
            )));
        }
    }
    let mut trials = Vec::new();
    let mut step_ms = Vec::new();
    for (index, object) in protocol.objects.iter().enumerate() {
        let distractors = Distractors::Random {
            pool: OBJECT_NAMES.iter().map(|n| n.to_string()).collect(),
            max: protocol.max_distractors,
        };
        for trial in 0..protocol.trials {
            let scene_seed = trial_seed(protocol.seed, index, trial);
            let others = distractors_for(&distractors, object, scene_seed);
            let mut names = vec![object.as_str()];
            names.extend(others.iter().map(String::as_str));
            let cfg =
                SceneConfig::new(scene_seed, &names).with_size(protocol.width, protocol.height);
            let scene =
                Scene::generate(&cfg, &rgmp.robot).map_err(|source| ProtocolError::Scene {
                    object: object.clone(),
                    trial,
                    source,
                })?;
            let expected_skill = scene.objects[0].grasp.skill;
            let text = instruction(object, trial);
            let obs = Observation::of_scene(&scene, &rgmp.robot);
            let truth = GroundTruth {
                scene: &scene,
                object: 0,
            };
            let outcome = rgmp.step_with_truth(&text, &obs, Some(truth));
            let mut result = TrialResult {
                object: object.clone(),
                trial,
                scene_seed,
                instruction: text,
                distractors: others,
                expected_skill,
                chosen_skill: None,
                skill_ok: false,
                iou: None,
                executed: false,
                position_error_m: None,
                failure: None,
            };
            match &outcome {
                Ok(trace) => {
                    step_ms.push(trace.timings.total_ms);
                    result.chosen_skill = Some(trace.skill);
                    result.skill_ok = trace.skill == expected_skill;
                    if let Some(t) = &trace.truth {
                        result.iou = Some(t.iou);
                        result.executed = t.check.success;
                        result.position_error_m = Some(t.check.position_error_m);
                        if !t.check.success {
                            result.failure = Some(t.check.reasons.join("; "));
                        }
                    }
                    if !result.skill_ok {
                        result.executed = false;
                        result.failure = Some(format!(
                            "chose {} for a {expected_skill} object",
                            trace.skill
                        ));
                    }
                }
                Err(e) => result.failure = Some(e.to_string()),
            }
            on_trial(&result, outcome.as_ref().ok());
            trials.push(result);
        }
    }
    let objects = protocol.objects.iter().map(|o| score(o, &trials)).collect();
    step_ms.sort_by(f64::total_cmp);
    let median_step_ms = step_ms.get(step_ms.len() / 2).copied().unwrap_or(f64::NAN);
    Ok(EvalReport {
        objects,
        trials,
        median_step_ms,
    })
}

fn score(object: &str, trials: &[TrialResult]) -> ObjectScore {
    let mine: Vec<&TrialResult> = trials.iter().filter(|t| t.object == object).collect();
    let n = mine.len();
    let right = mine.iter().filter(|t| t.skill_ok).count();
    let executed = mine.iter().filter(|t| t.skill_ok && t.executed).count();
    ObjectScore {
        object: object.to_string(),
        trials: n,
        acc_s: right as f64 / n.max(1) as f64,
        acc_t: (right > 0).then(|| executed as f64 / right as f64),
        acc: executed as f64 / n.max(1) as f64,
    }
}

impl EvalReport {
    /// The per-object table (Markdown).
    pub fn table(&self) -> String {
        let mut s =
            String::from("| object | trials | Acc_s | Acc_t | Acc |\n|---|---|---|---|---|\n");
        for o in &self.objects {
            let acc_t = o.acc_t.map_or("–".to_string(), |v| format!("{v:.2}"));
            let _ = writeln!(
                s,
                "| {} | {} | {:.2} | {} | {:.2} |",
                o.object, o.trials, o.acc_s, acc_t, o.acc
            );
        }
        s
    }
}
