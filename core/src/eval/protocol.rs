//! The paper's evaluation protocol in the simulated world: per target object, trials in new
//! seeded scenes (the target plus up to two distractors), an instruction naming the target, one
//! pipeline step each; Acc_s (GSS chose the object's skill), Acc_t (the grasp lifts and holds
//! the object in physics, [`crate::physics::execute`], among the trials with the right skill)
//! and Acc = Acc_s × Acc_t (the share of trials that succeed end to end), each with its 95 %
//! Wilson interval; the same for `a_in` (before GMM refinement); and a count of failure
//! reasons.

use crate::collect::{distractors_for, Distractors};
use crate::physics::{Contact, Execution};
use crate::pipeline::{GroundTruth, Observation, Rgmp, Trace};
use crate::scene::{Scene, SceneConfig, SceneError, OBJECT_NAMES};
use crate::types::Skill;
use serde::Serialize;
use std::collections::BTreeMap;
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
    /// Keep every [`TrialResult`] in [`EvalReport::trials`] (the default). Off, the report
    /// holds only the per-object scores, so memory stays flat however many trials run; the
    /// `on_trial` callback of [`evaluate`] still sees every trial, e.g. to stream it to a file.
    pub keep_trials: bool,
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
            keep_trials: true,
        }
    }
}

/// What physics made of one joint target.
#[derive(Debug, Clone, Serialize)]
pub struct PhysicsOutcome {
    pub success: bool,
    /// How far the target rose, metres.
    pub lift_m: f64,
    pub held: bool,
    /// Movement of the target in the gripper during lift and hold, metres.
    pub slip_m: Option<f64>,
    /// Every contact of a link, first touch of each pair.
    pub contacts: Vec<Contact>,
    /// Failure categories ([`crate::physics::Failure::kind`]) and sentences.
    pub failure_kinds: Vec<String>,
    pub failures: Vec<String>,
}

impl From<&Execution> for PhysicsOutcome {
    fn from(e: &Execution) -> Self {
        PhysicsOutcome {
            success: e.success,
            lift_m: e.lift_m,
            held: e.held,
            slip_m: e.slip_m,
            contacts: e.contacts.clone(),
            failure_kinds: e.failures.iter().map(|f| f.kind().to_string()).collect(),
            failures: e.reasons(),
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
    /// `a*` lifted the target in physics with the right skill: the trial's success.
    pub executed: bool,
    /// `a_in` (before refinement) would have.
    pub executed_a_in: bool,
    /// Physics of `a*` and of `a_in`.
    pub physics: Option<PhysicsOutcome>,
    pub physics_a_in: Option<PhysicsOutcome>,
    /// The geometric explainer's reasons for `a*` (empty when it looks right).
    pub explain: Vec<String>,
    pub position_error_m: Option<f64>,
    /// Why the trial failed: the step's error, the wrong skill or the physics failures.
    pub failure: Option<String>,
    /// Failure categories of this trial (`wrong_skill`, `step_error` or physics kinds).
    pub failure_kinds: Vec<String>,
}

/// A proportion with its 95 % Wilson score interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Rate {
    pub successes: usize,
    pub trials: usize,
    pub value: f64,
    pub ci95: [f64; 2],
}

impl Rate {
    pub fn new(successes: usize, trials: usize) -> Self {
        Rate {
            successes,
            trials,
            value: successes as f64 / trials.max(1) as f64,
            ci95: wilson(successes, trials),
        }
    }
}

impl std::fmt::Display for Rate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{:.2} [{:.2}, {:.2}]",
            self.value, self.ci95[0], self.ci95[1]
        )
    }
}

/// The 95 % Wilson score interval of `k` successes in `n` trials (`[0, 1]` for `n = 0`).
///
/// ```
/// let [lo, hi] = rgmp::eval::wilson(9, 10);
/// assert!((lo - 0.596).abs() < 1e-3 && (hi - 0.982).abs() < 1e-3);
/// assert_eq!(rgmp::eval::wilson(0, 0), [0.0, 1.0]);
/// assert_eq!(rgmp::eval::wilson(0, 3)[0], 0.0);
/// assert_eq!(rgmp::eval::wilson(3, 3)[1], 1.0);
/// ```
pub fn wilson(k: usize, n: usize) -> [f64; 2] {
    if n == 0 {
        return [0.0, 1.0];
    }
    let z = 1.959_963_984_540_054_f64;
    let (k, n) = (k as f64, n as f64);
    let p = k / n;
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt() / denom;
    // The interval always holds p (rounding can put a bound a hair past it at k = 0 or n).
    [(centre - half).clamp(0.0, p), (centre + half).clamp(p, 1.0)]
}

/// Accuracy on one object.
#[derive(Debug, Clone, Serialize)]
pub struct ObjectScore {
    pub object: String,
    pub trials: usize,
    pub acc_s: Rate,
    /// Among the trials with the right skill (`None` when there were none).
    pub acc_t: Option<Rate>,
    pub acc: Rate,
    /// The same for `a_in`, before GMM refinement.
    pub acc_t_a_in: Option<Rate>,
    pub acc_a_in: Rate,
    /// How many trials failed for each reason (a trial can have several).
    pub failure_counts: BTreeMap<String, usize>,
}

/// The whole evaluation.
#[derive(Debug, Clone, Serialize)]
pub struct EvalReport {
    pub objects: Vec<ObjectScore>,
    /// Every trial, in order; empty when [`Protocol::keep_trials`] is off.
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

/// Scene seed of trial `trial` of object number `index` (its place in the protocol's list).
pub fn trial_seed(seed: u64, index: usize, trial: usize) -> u64 {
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
    let mut tallies: Vec<Tally> = Vec::with_capacity(protocol.objects.len());
    let mut step_ms = Vec::with_capacity(protocol.objects.len() * protocol.trials);
    for (index, object) in protocol.objects.iter().enumerate() {
        let mut tally = Tally::default();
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
                executed_a_in: false,
                physics: None,
                physics_a_in: None,
                explain: Vec::new(),
                position_error_m: None,
                failure: None,
                failure_kinds: Vec::new(),
            };
            match &outcome {
                Ok(trace) => {
                    step_ms.push(trace.timings.total_ms);
                    result.chosen_skill = Some(trace.skill);
                    result.skill_ok = trace.skill == expected_skill;
                    if let Some(t) = &trace.truth {
                        result.iou = Some(t.iou);
                        result.executed = t.execution.success;
                        result.executed_a_in = t.execution_a_in.success;
                        result.physics = Some((&t.execution).into());
                        result.physics_a_in = Some((&t.execution_a_in).into());
                        result.explain = t.explain.reasons.clone();
                        result.position_error_m = Some(t.explain.position_error_m);
                        if !t.execution.success {
                            result.failure = Some(t.execution.reasons().join("; "));
                            result.failure_kinds = t
                                .execution
                                .failures
                                .iter()
                                .map(|f| f.kind().to_string())
                                .collect();
                            result.failure_kinds.dedup();
                        }
                    }
                    if !result.skill_ok {
                        result.executed = false;
                        result.executed_a_in = false;
                        result.failure = Some(format!(
                            "chose {} for a {expected_skill} object",
                            trace.skill
                        ));
                        result.failure_kinds = vec!["wrong_skill".into()];
                    }
                }
                Err(e) => {
                    result.failure = Some(e.to_string());
                    result.failure_kinds = vec!["step_error".into()];
                }
            }
            on_trial(&result, outcome.as_ref().ok());
            tally.add(&result);
            if protocol.keep_trials {
                trials.push(result);
            }
        }
        tallies.push(tally);
    }
    let objects = protocol
        .objects
        .iter()
        .zip(&tallies)
        .map(|(o, t)| t.score(o))
        .collect();
    step_ms.sort_by(f64::total_cmp);
    let median_step_ms = step_ms.get(step_ms.len() / 2).copied().unwrap_or(f64::NAN);
    Ok(EvalReport {
        objects,
        trials,
        median_step_ms,
    })
}

/// One object's running counts: what [`ObjectScore`] is computed from, kept as the trials
/// go so that the scores never need the trials themselves.
#[derive(Debug, Default)]
struct Tally {
    trials: usize,
    right_skill: usize,
    executed: usize,
    executed_a_in: usize,
    failure_counts: BTreeMap<String, usize>,
}

impl Tally {
    fn add(&mut self, t: &TrialResult) {
        self.trials += 1;
        if t.skill_ok {
            self.right_skill += 1;
            self.executed += usize::from(t.executed);
            self.executed_a_in += usize::from(t.executed_a_in);
        }
        let mut kinds: Vec<&String> = t.failure_kinds.iter().collect();
        kinds.sort();
        kinds.dedup();
        for k in kinds {
            match self.failure_counts.get_mut(k) {
                Some(n) => *n += 1,
                None => {
                    self.failure_counts.insert(k.clone(), 1);
                }
            }
        }
    }

    fn score(&self, object: &str) -> ObjectScore {
        let (n, right) = (self.trials, self.right_skill);
        ObjectScore {
            object: object.to_string(),
            trials: n,
            acc_s: Rate::new(right, n),
            acc_t: (right > 0).then(|| Rate::new(self.executed, right)),
            acc: Rate::new(self.executed, n),
            acc_t_a_in: (right > 0).then(|| Rate::new(self.executed_a_in, right)),
            acc_a_in: Rate::new(self.executed_a_in, n),
            failure_counts: self.failure_counts.clone(),
        }
    }
}

impl EvalReport {
    /// The per-object table (Markdown): rates with their 95 % Wilson intervals, `a_in`'s
    /// Acc beside `a*`'s, and the failure counts.
    pub fn table(&self) -> String {
        let mut s = String::from(
            "| object | trials | Acc_s | Acc_t | Acc | Acc (a_in) | failures |\n|---|---|---|---|---|---|---|\n",
        );
        for o in &self.objects {
            let acc_t = o.acc_t.map_or("–".to_string(), |v| v.to_string());
            let failures = if o.failure_counts.is_empty() {
                "–".to_string()
            } else {
                o.failure_counts
                    .iter()
                    .map(|(k, n)| format!("{k} {n}"))
                    .collect::<Vec<_>>()
                    .join(", ")
            };
            let _ = writeln!(
                s,
                "| {} | {} | {} | {} | {} | {} | {} |",
                o.object, o.trials, o.acc_s, acc_t, o.acc, o.acc_a_in, failures
            );
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(
        object: &str,
        skill_ok: bool,
        executed: bool,
        a_in: bool,
        kinds: &[&str],
    ) -> TrialResult {
        TrialResult {
            object: object.into(),
            trial: 0,
            scene_seed: 0,
            instruction: String::new(),
            distractors: Vec::new(),
            expected_skill: Skill::SideGrasp,
            chosen_skill: Some(Skill::SideGrasp),
            skill_ok,
            iou: None,
            executed,
            executed_a_in: a_in,
            physics: None,
            physics_a_in: None,
            explain: Vec::new(),
            position_error_m: None,
            failure: None,
            failure_kinds: kinds.iter().map(|k| k.to_string()).collect(),
        }
    }

    #[test]
    fn the_running_tally_scores_what_the_trials_say() {
        let mut t = Tally::default();
        for r in [
            trial("coke", true, true, false, &[]),
            trial(
                "coke",
                true,
                false,
                true,
                &["slipped", "slipped", "link_contact"],
            ),
            trial("coke", false, false, false, &["wrong_skill"]),
            trial("coke", true, false, false, &["slipped"]),
        ] {
            t.add(&r);
        }
        let s = t.score("coke");
        assert_eq!(s.trials, 4);
        assert_eq!((s.acc_s.successes, s.acc_s.trials), (3, 4));
        let acc_t = s.acc_t.expect("three trials chose the right skill");
        assert_eq!((acc_t.successes, acc_t.trials), (1, 3));
        assert_eq!((s.acc.successes, s.acc.trials), (1, 4));
        assert_eq!(s.acc_a_in.successes, 1);
        // A kind counts once per trial, however often the trial lists it.
        assert_eq!(s.failure_counts["slipped"], 2);
        assert_eq!(s.failure_counts["link_contact"], 1);
        assert_eq!(s.failure_counts["wrong_skill"], 1);
        assert!(Tally::default().score("x").acc_t.is_none());
    }
}
