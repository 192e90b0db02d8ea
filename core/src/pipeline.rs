//! One RGMP step, end to end: instruction + observation → GSS decision → the selected skill's
//! ARGN (given the target mask when the skill was trained with it) → `a_in` → GMM refinement →
//! `a*` → the arm's link poses at both, and, where the world's ground truth is known, the
//! physics execution of both (Acc_t) and the geometric explanation. Every intermediate value lands in a [`Trace`]; views (Rerun, the app, the
//! report, JSON) read traces and never call back into the pipeline.

use crate::argn::geometry::TargetGeometry;
use crate::argn::{ArgnError, DecayMap, PredictOptions, ResizedImage};
use crate::eval::{self, Explanation};
use crate::expert;
use crate::gmm::{RefineMode, Refinement};
use crate::gss::{box_iou, Gss, GssDecision, GssError};
use crate::physics::{self, Execution, PhysicsOptions};
use crate::robot::{LinkPoses, Robot};
use crate::scene::{BoxPx, Camera, RenderOptions, Scene};
use crate::skills::{SkillError, SkillLibrary};
use crate::types::{JointTarget, Skill};
use image::RgbImage;
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// What the robot sees: an RGB image, optional depth (camera z in metres, row-major, same size)
/// and the camera's calibration.
#[derive(Debug, Clone)]
pub struct Observation {
    pub rgb: RgbImage,
    pub depth: Option<Vec<f32>>,
    pub camera: Camera,
}

impl Observation {
    /// The head camera's view of a simulated scene (arm at home), with depth, and the camera's
    /// *nominal* calibration: the scene's mounting error (camera shake) is in the world and the
    /// image, never in what the pipeline is told, as on a real robot.
    pub fn of_scene(scene: &Scene, robot: &Robot) -> Observation {
        let frame = scene.render(robot, &RenderOptions::default());
        let (w, h) = frame.rgb.dimensions();
        Observation {
            rgb: frame.rgb,
            depth: Some(frame.depth),
            camera: Camera::head(w, h),
        }
    }
}

/// The simulated world's answer for a step, when there is one.
#[derive(Debug, Clone, Copy)]
pub struct GroundTruth<'a> {
    pub scene: &'a Scene,
    /// Index of the object the instruction names.
    pub object: usize,
}

/// The GMM refinement the pipeline, the CLI and the app use unless told otherwise: none.
/// Measured on `rgmp demo`'s default skills (2026-12-18, the same 60 evaluation scenes, Acc
/// summed over the six objects): ARGN 6/60 with `none`, 6/60 with `project`, 0/60 with
/// `snap`; the `mask-poly` baseline 16/60, 8/60 and 0/60. Components fitted on about 7
/// demonstrations each pull good targets away more often than they rescue bad ones. The
/// mixture is still fitted, and the distances, components and the other modes are reported.
pub const DEFAULT_REFINE: RefineMode = RefineMode::None;

/// Settings of the pipeline.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PipelineConfig {
    /// What GMM refinement does with `a_in`.
    pub refine: RefineMode,
    /// How a step with ground truth is executed in physics.
    pub physics: PhysicsOptions,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        PipelineConfig {
            refine: DEFAULT_REFINE,
            physics: PhysicsOptions::default(),
        }
    }
}

/// Wall-clock time of each stage, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize)]
pub struct StepTimings {
    /// Measuring the camera's mounting error and warping the image ([`crate::calib`]).
    pub calib_ms: f64,
    /// GSS, with the image's resize to the network's input beside it.
    pub gss_ms: f64,
    /// The image's resize to the network's input ([`ResizedImage`]), run beside GSS.
    pub resize_ms: f64,
    /// The network and its readout to a_in in joints ([`crate::skills::SkillModel::predict`]).
    pub argn_ms: f64,
    /// Of `argn_ms`, the network: assembling its input and the forward pass; the rest is the
    /// geometry readout and, for a tool-pose skill, the IK to joints.
    pub argn_network_ms: f64,
    /// Of `argn_network_ms`, assembling the network's input: the resized image, the target
    /// mask's plane, the normalisation (and the resize, when it could not run beside GSS).
    pub argn_preprocess_ms: f64,
    pub gmm_ms: f64,
    pub fk_ms: f64,
    /// Physics execution of `a*` and `a_in` and the explanations (steps with ground truth).
    pub check_ms: f64,
    pub total_ms: f64,
}

/// The arm at the three configurations a view draws.
#[derive(Debug, Clone)]
pub struct TracePoses {
    pub a_in: LinkPoses,
    pub a_star: LinkPoses,
    pub expert: Option<LinkPoses>,
}

/// What the world knew about the step, and how the prediction fared.
#[derive(Debug, Clone, Serialize)]
pub struct TraceTruth {
    pub object: String,
    /// The object's box from the renderer.
    pub bbox_px: BoxPx,
    /// IoU of the GSS target box with it.
    pub iou: f64,
    /// The catalog's skill for the object.
    pub skill: Skill,
    /// The scripted expert's joint target for the chosen skill, when it has one.
    pub expert: Option<JointTarget>,
    /// `a*` executed in physics: its `success` is the paper's Acc_t for this trial.
    pub execution: Execution,
    /// `a_in` executed the same way, to see what refinement changed.
    pub execution_a_in: Execution,
    /// The geometric explanation of `a*` (why it fails; it does not decide).
    pub explain: Explanation,
    pub explain_a_in: Explanation,
}

/// Everything one step computed.
#[derive(Debug, Clone, Serialize)]
pub struct Trace {
    pub instruction: String,
    /// The image the pipeline saw: the observation's, warped to the nominal camera's view
    /// when the skills were trained so ([`crate::calib`]).
    #[serde(skip)]
    pub image: RgbImage,
    /// The camera's mounting error measured from the table's edges, when it was corrected.
    pub stabilization: Option<crate::calib::Stabilization>,
    /// Why the image could not be corrected when the skills expected it to be (the step then
    /// ran on the image as it was).
    pub stabilization_failed: Option<String>,
    pub camera: Camera,
    pub gss: GssDecision,
    /// The skill that ran (the GSS decision's).
    pub skill: Skill,
    /// Whether ARGN was given the GSS target mask.
    pub used_mask: bool,
    /// ARGN's regression.
    pub a_in: JointTarget,
    /// ARGN's decay maps, one per stage (mean over channels).
    #[serde(skip)]
    pub decay_maps: Vec<DecayMap>,
    pub refinement: Refinement,
    /// The refined joint target.
    pub a_star: JointTarget,
    /// TCP positions (world, metres) at `a_in`, `a*` and the expert's target.
    pub tcp_a_in: [f64; 3],
    pub tcp_a_star: [f64; 3],
    #[serde(skip)]
    pub poses: TracePoses,
    pub truth: Option<TraceTruth>,
    pub timings: StepTimings,
}

/// Why a step failed.
#[derive(Debug, thiserror::Error)]
pub enum PipelineError {
    #[error("GSS: {0}")]
    Gss(#[from] GssError),
    #[error(transparent)]
    Skill(#[from] SkillError),
    #[error("ARGN ({skill}): {source}")]
    Argn { skill: Skill, source: ArgnError },
    #[error("observation: {0}")]
    Observation(String),
    #[error("ground truth: {0}")]
    Truth(String),
}

/// The RGMP policy: GSS, a skill library and the arm.
#[derive(Debug)]
pub struct Rgmp {
    pub gss: Gss,
    pub skills: SkillLibrary,
    /// Shared with views that draw the arm (e.g. a background logger).
    pub robot: Arc<Robot>,
    pub config: PipelineConfig,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Rgmp {
    pub fn new(gss: Gss, skills: SkillLibrary, robot: Robot) -> Self {
        Rgmp {
            gss,
            skills,
            robot: Arc::new(robot),
            config: PipelineConfig::default(),
        }
    }

    /// One step on an observation.
    pub fn step(&self, instruction: &str, obs: &Observation) -> Result<Trace, PipelineError> {
        self.step_with_truth(instruction, obs, None)
    }

    /// One step, scored against the world's ground truth when given.
    pub fn step_with_truth(
        &self,
        instruction: &str,
        obs: &Observation,
        truth: Option<GroundTruth<'_>>,
    ) -> Result<Trace, PipelineError> {
        // The step's parallel operations start from one of rayon's workers, not from the
        // caller's thread ([`crate::parallel`]): ARGN's forward took 8.7–9.2 ms from `main`
        // and 7.0–7.4 ms from a worker (the demo's side grasp, 2 threads, 2026-12-24).
        crate::parallel::on_worker(|| self.step_on_worker(instruction, obs, truth))
    }

    fn step_on_worker(
        &self,
        instruction: &str,
        obs: &Observation,
        truth: Option<GroundTruth<'_>>,
    ) -> Result<Trace, PipelineError> {
        let t0 = Instant::now();
        let (w, h) = obs.rgb.dimensions();
        if let Some(d) = &obs.depth {
            if d.len() != (w * h) as usize {
                return Err(PipelineError::Observation(format!(
                    "depth has {} values, the {w}×{h} image needs {}",
                    d.len(),
                    w * h
                )));
            }
        }
        let mut timings = StepTimings::default();

        // The skills were trained on images seen as the nominal camera would: so is this one.
        let t = Instant::now();
        let (stabilized, stabilization_failed) = match self.skills.stabilize() {
            None => (None, None),
            Some(table) => {
                match crate::calib::stabilize(&obs.rgb, obs.depth.as_deref(), &obs.camera, &table) {
                    Ok(s) => (Some(s), None),
                    // The step goes on with the image as it is, and says so.
                    Err(e) => (None, Some(e.to_string())),
                }
            }
        };
        let (rgb, depth) = match &stabilized {
            Some(s) => (&s.rgb, s.depth.as_deref()),
            None => (&obs.rgb, obs.depth.as_deref()),
        };
        timings.calib_ms = ms(t);

        // The image's resize to ARGN's input needs nothing from GSS: it runs beside it (on
        // the other core; a failed resize is redone, and reported, by the prediction).
        let t = Instant::now();
        let (gss, (resized, resize_ms)) = rayon::join(
            || {
                self.gss
                    .select_with_depth(instruction, rgb, &obs.camera, depth)
            },
            || {
                let t = Instant::now();
                let resized = self
                    .skills
                    .argn_input_size()
                    .and_then(|s| ResizedImage::new(rgb, s as u32).ok());
                (resized, ms(t))
            },
        );
        let gss = gss?;
        timings.gss_ms = ms(t);
        timings.resize_ms = resize_ms;

        let skill = gss.skill;
        let model = self.skills.get(skill)?;
        let t = Instant::now();
        let used_mask = model.meta.target_channel;
        let mask = used_mask.then(|| gss.mask.to_image());
        let prediction = model
            .predict_resized(
                &self.robot,
                rgb,
                resized.as_ref(),
                mask.as_ref(),
                TargetGeometry::from_cues(&gss.cues).as_ref(),
                PredictOptions::default(),
            )
            .map_err(|source| PipelineError::Argn { skill, source })?;
        timings.argn_ms = ms(t);
        timings.argn_network_ms = prediction.timings.total.as_secs_f64() * 1e3;
        timings.argn_preprocess_ms = prediction.timings.preprocess.as_secs_f64() * 1e3;
        let a_in = prediction.joints;
        if !a_in.is_finite() {
            return Err(PipelineError::Argn {
                skill,
                source: ArgnError::Data(format!(
                    "the network predicted non-finite joints {a_in:?}"
                )),
            });
        }

        let t = Instant::now();
        let refinement = model.refine(&a_in, self.config.refine)?;
        let a_star = JointTarget(std::array::from_fn(|i| refinement.refined[i]));
        timings.gmm_ms = ms(t);

        let t = Instant::now();
        let opening = skill_opening(&self.robot, skill);
        let pose_in = self.robot.fk(&a_in, opening);
        let pose_star = self.robot.fk(&a_star, opening);
        timings.fk_ms = ms(t);

        let t = Instant::now();
        let (truth, expert_poses) = match truth {
            None => (None, None),
            Some(gt) => {
                let (tt, poses) = self.score(
                    gt,
                    stabilized
                        .as_ref()
                        .and_then(|s| s.stabilization.raw_box(&obs.camera, &gss.target.bbox_px))
                        .unwrap_or(gss.target.bbox_px),
                    skill,
                    &a_in,
                    &a_star,
                    opening,
                )?;
                (Some(tt), poses)
            }
        };
        timings.check_ms = ms(t);
        timings.total_ms = ms(t0);

        Ok(Trace {
            instruction: instruction.to_string(),
            stabilization: stabilized.as_ref().map(|s| s.stabilization),
            // The corrected view is moved into the trace; only a raw image is copied.
            image: match stabilized {
                Some(s) => s.rgb,
                None => obs.rgb.clone(),
            },
            stabilization_failed,
            camera: obs.camera,
            tcp_a_in: pose_in.world_from_tcp.translation.vector.into(),
            tcp_a_star: pose_star.world_from_tcp.translation.vector.into(),
            poses: TracePoses {
                a_in: pose_in,
                a_star: pose_star,
                expert: expert_poses,
            },
            gss,
            skill,
            used_mask,
            a_in,
            decay_maps: prediction.decay_maps,
            refinement,
            a_star,
            truth,
            timings,
        })
    }

    fn score(
        &self,
        gt: GroundTruth<'_>,
        // GSS's target box in the image as taken (not the corrected view).
        target_box: BoxPx,
        skill: Skill,
        a_in: &JointTarget,
        a_star: &JointTarget,
        opening: f64,
    ) -> Result<(TraceTruth, Option<LinkPoses>), PipelineError> {
        let o = gt.scene.objects.get(gt.object).ok_or_else(|| {
            PipelineError::Truth(format!(
                "object {} out of range (the scene has {})",
                gt.object,
                gt.scene.objects.len()
            ))
        })?;
        let expert = expert::plan(gt.scene, &self.robot, gt.object, skill)
            .ok()
            .map(|p| p.joints);
        let poses = expert.map(|q| self.robot.fk(&q, opening));
        let run = |q: &JointTarget| {
            physics::execute(
                gt.scene,
                &self.robot,
                gt.object,
                skill,
                q,
                &self.config.physics,
            )
            .map_err(|e| PipelineError::Truth(e.to_string()))
        };
        let execution = run(a_star)?;
        let execution_a_in = run(a_in)?;
        let explain = eval::explain(gt.scene, &self.robot, gt.object, skill, a_star);
        let explain_a_in = eval::explain(gt.scene, &self.robot, gt.object, skill, a_in);
        Ok((
            TraceTruth {
                object: o.name.clone(),
                bbox_px: o.bbox_px,
                iou: box_iou(&target_box, &o.bbox_px),
                skill: o.grasp.skill,
                expert,
                execution,
                execution_a_in,
                explain,
                explain_a_in,
            },
            poses,
        ))
    }
}

/// The gripper opening drawn for a skill (the expert's nominal opening, within the gripper's).
pub fn skill_opening(robot: &Robot, skill: Skill) -> f64 {
    expert::skill_opening(skill).min(robot.gripper_max_opening())
}
