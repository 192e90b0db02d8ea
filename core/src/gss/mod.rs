//! GSS, the geometric-prior skill selector (the paper's first contribution): choose the skill
//! for the instructed target from its geometry, not its name — a squashed Coke can needs
//! `lift_up` although it is "a can".
//!
//! [`Gss::select`] runs, and records, every step:
//! 1. [`segmenter`]: image → instance masks (built-in classical segmenter, or YOLOv8-seg);
//! 2. [`shape`]: masks + camera (+ depth) → [`Cues`] for every instance;
//! 3. [`grounder`]: instruction + image → target (offline lexicon/appearance matching, or a VLM);
//! 4. [`rules`]: target cues → skill (geometric-prior rules; or the paper's second VLM call; or
//!    the names-only baseline), with the trace of every rule tested.
//!
//! Nothing falls back silently: an instruction that names nothing known, a target that is not
//! found or is ambiguous, an unparsable VLM reply, a rule set where nothing fires — each is an
//! error that says so.
//!
//! ```
//! use rgmp::gss::Gss;
//! use rgmp::robot::Robot;
//! use rgmp::scene::{RenderOptions, Scene, SceneConfig};
//! let robot = Robot::default_arm().unwrap();
//! let scene = Scene::generate(&SceneConfig::new(7, &["fanta", "tissue"]), &robot).unwrap();
//! let frame = scene.render(&robot, &RenderOptions::default());
//! let d = Gss::offline().select("hand me the tissue", &frame.rgb, &scene.camera).unwrap();
//! assert_eq!(d.target.label, "tissue");
//! assert_eq!(d.skill, rgmp::Skill::TopPinch);
//! ```

pub mod grounder;
pub mod mask;
pub mod rules;
pub mod segmenter;
pub mod shape;
pub mod vlm;
#[cfg(feature = "yolo")]
pub mod yolo;

pub use grounder::{
    parse_instruction, Appearance, Candidate, Category, Colour, GroundError, Grounder, Grounding,
    GroundingContext, OfflineGrounder, RelPosition, Target, TargetQuery,
};
pub use mask::{box_iou, Mask};
pub use rules::{
    NamesOnlySelector, RuleEval, RuleSelector, RuleSet, RulesError, SelectError, Selection,
    SelectionInput, SkillSelector, VlmSkillSelector,
};
pub use segmenter::{ClassicalSegmenter, Instance, SegmentError, Segmentation, Segmenter};
pub use shape::{Cues, MetricSource, Posture, ShapeParams};
pub use vlm::{BoxConvention, VlmClient, VlmConfig, VlmError, VlmGrounder};

use crate::scene::{BoxPx, Camera};
use crate::types::Skill;
use image::RgbImage;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Why GSS could not decide.
#[derive(Debug, thiserror::Error)]
pub enum GssError {
    #[error("segmentation ({segmenter}): {source}")]
    Segment {
        segmenter: String,
        source: SegmentError,
    },
    #[error("grounding ({grounder}): {source}")]
    Ground {
        grounder: String,
        source: GroundError,
    },
    #[error("skill selection ({selector}): {source}")]
    Select {
        selector: String,
        source: SelectError,
    },
    #[error("no object fits {instruction:?}; candidates: {}", describe(candidates))]
    NotFound {
        instruction: String,
        candidates: Vec<Candidate>,
    },
    #[error(
        "{instruction:?} fits several objects equally well: {}",
        describe(candidates)
    )]
    Ambiguous {
        instruction: String,
        candidates: Vec<Candidate>,
    },
    #[error(
        "the target box {bbox_px:?} from the {grounder} grounder contains no segmented object"
    )]
    EmptyTarget { grounder: String, bbox_px: BoxPx },
    #[error(
        "the image is {image_w}x{image_h} but the camera is calibrated for {camera_w}x{camera_h} \
         (a different aspect ratio)"
    )]
    CameraMismatch {
        image_w: u32,
        image_h: u32,
        camera_w: u32,
        camera_h: u32,
    },
    #[error("the depth image has {got} values; the {width}x{height} image needs {}", width * height)]
    DepthSize {
        got: usize,
        width: usize,
        height: usize,
    },
}

fn describe(c: &[Candidate]) -> String {
    if c.is_empty() {
        return "none (nothing was segmented)".into();
    }
    c.iter()
        .take(6)
        .map(|c| {
            format!(
                "{} at [{:.0}, {:.0}, {:.0}, {:.0}] (score {:.2})",
                c.label, c.bbox_px[0], c.bbox_px[1], c.bbox_px[2], c.bbox_px[3], c.score
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// Wall-clock time of each step, milliseconds.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    pub segment_ms: f64,
    pub cues_ms: f64,
    pub ground_ms: f64,
    pub select_ms: f64,
    pub total_ms: f64,
}

/// What GSS saw in one image, before any instruction: instances, their cues and colours.
#[derive(Debug, Clone, Serialize)]
pub struct Perception {
    pub segmentation: Segmentation,
    pub cues: Vec<Cues>,
    pub appearance: Vec<Appearance>,
    /// The camera as used (intrinsics scaled to the image when needed).
    pub camera: Camera,
    pub segment_ms: f64,
    pub cues_ms: f64,
}

impl Perception {
    /// The instance whose box overlaps `bbox` most, when that overlap (IoU) is at least
    /// `min_iou`: how a scene's object is found among the segments (tests, tuning aids).
    pub fn instance_at(&self, bbox: &BoxPx, min_iou: f64) -> Option<usize> {
        self.segmentation
            .instances
            .iter()
            .enumerate()
            .map(|(i, inst)| (i, box_iou(&inst.bbox_px, bbox)))
            .filter(|(_, iou)| *iou >= min_iou)
            .max_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i)
    }
}

/// One segmented object as reported in a decision.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct InstanceSummary {
    pub bbox_px: BoxPx,
    /// The instance's pixels (run-length encoded in JSON, see [`Mask`]).
    pub mask: Mask,
    /// The segmenter's confidence (1 for the classical segmenter).
    pub score: f32,
    /// The segmenter's class name (YOLO), if any.
    pub class: Option<String>,
    /// What it looks like (the lexicon entry its colours and posture match best) and how well.
    pub looks_like: String,
    pub looks_like_score: f32,
    pub cues: Cues,
}

/// Everything GSS decided for one instruction and image; what a trace stores and the views
/// draw (target box and mask, every instance, the cues, the rule trace). Serialises to JSON and
/// back without loss.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GssDecision {
    pub instruction: String,
    /// `[width, height]` of the image the decision was made on (boxes and masks are in its
    /// pixels).
    pub image_size: [u32; 2],
    pub target: Target,
    /// The target's mask (run-length encoded in JSON, see [`Mask`]).
    pub mask: Mask,
    pub cues: Cues,
    pub skill: Skill,
    /// The rule that fired (rule selector).
    pub fired_rule: Option<String>,
    pub reason: String,
    /// Every rule tested, with its inputs.
    pub rule_trace: Vec<RuleEval>,
    /// The second VLM call's reply (VLM selector).
    pub selector_reply: Option<String>,
    pub segmenter: String,
    pub grounder: String,
    pub selector: String,
    /// Every segmented object, in the segmenter's order (`target.instance` indexes this).
    pub instances: Vec<InstanceSummary>,
    pub timings: Timings,
}

/// The skill selector pipeline.
pub struct Gss {
    pub segmenter: Box<dyn Segmenter>,
    pub grounder: Box<dyn Grounder>,
    pub selector: Box<dyn SkillSelector>,
    pub shape: ShapeParams,
}

impl std::fmt::Debug for Gss {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Gss")
            .field("segmenter", &self.segmenter.name())
            .field("grounder", &self.grounder.name())
            .field("selector", &self.selector.name())
            .finish()
    }
}

impl Gss {
    /// Classical segmenter, offline grounder, the shipped rules: no model, no network.
    pub fn offline() -> Gss {
        Gss {
            segmenter: Box::new(ClassicalSegmenter::default()),
            grounder: Box::new(OfflineGrounder::default()),
            selector: Box::new(RuleSelector::default()),
            shape: ShapeParams::default(),
        }
    }

    pub fn with_segmenter(mut self, s: impl Segmenter + 'static) -> Self {
        self.segmenter = Box::new(s);
        self
    }

    pub fn with_grounder(mut self, g: impl Grounder + 'static) -> Self {
        self.grounder = Box::new(g);
        self
    }

    pub fn with_selector(mut self, s: impl SkillSelector + 'static) -> Self {
        self.selector = Box::new(s);
        self
    }

    /// Segment the image and measure every instance; with `depth`, the segmenter may use it to
    /// separate overlapping objects and the metric cues are measured on it.
    pub fn perceive(
        &self,
        image: &RgbImage,
        camera: &Camera,
        depth: Option<&[f32]>,
    ) -> Result<Perception, GssError> {
        let camera = camera_for(image, camera)?;
        let (w, h) = (image.width() as usize, image.height() as usize);
        if let Some(d) = depth {
            if d.len() != w * h {
                return Err(GssError::DepthSize {
                    got: d.len(),
                    width: w,
                    height: h,
                });
            }
        }
        let t = Instant::now();
        let segmentation = self
            .segmenter
            .segment_with_depth(image, depth, None)
            .map_err(|source| GssError::Segment {
                segmenter: self.segmenter.name().to_string(),
                source,
            })?;
        let segment_ms = ms(t);
        let t = Instant::now();
        let masks: Vec<&Mask> = segmentation.instances.iter().map(|i| &i.mask).collect();
        let cues = shape::cues_for_all(
            image,
            &masks,
            &camera,
            depth,
            segmentation.robot.as_ref(),
            &self.shape,
        );
        let appearance = segmentation
            .instances
            .par_iter()
            .map(|i| Appearance::measure(image, &i.mask))
            .collect();
        Ok(Perception {
            segmentation,
            cues,
            appearance,
            camera,
            segment_ms,
            cues_ms: ms(t),
        })
    }

    /// Instruction + image + camera → target, cues and skill.
    pub fn select(
        &self,
        instruction: &str,
        image: &RgbImage,
        camera: &Camera,
    ) -> Result<GssDecision, GssError> {
        self.select_with_depth(instruction, image, camera, None)
    }

    /// [`Gss::select`] with a depth image (camera z in metres, row-major) for the metric cues.
    pub fn select_with_depth(
        &self,
        instruction: &str,
        image: &RgbImage,
        camera: &Camera,
        depth: Option<&[f32]>,
    ) -> Result<GssDecision, GssError> {
        let t0 = Instant::now();
        let p = self.perceive(image, camera, depth)?;
        let mut d = self.decide(instruction, image, &p, depth)?;
        d.timings.total_ms = ms(t0);
        Ok(d)
    }

    /// Ground and choose a skill on an existing [`Perception`] (e.g. to compare selectors on
    /// one image).
    pub fn decide(
        &self,
        instruction: &str,
        image: &RgbImage,
        p: &Perception,
        depth: Option<&[f32]>,
    ) -> Result<GssDecision, GssError> {
        let t0 = Instant::now();
        let ctx = GroundingContext {
            image,
            instances: &p.segmentation.instances,
            cues: &p.cues,
            appearance: &p.appearance,
        };
        let grounding =
            self.grounder
                .ground(instruction, &ctx)
                .map_err(|source| GssError::Ground {
                    grounder: self.grounder.name().to_string(),
                    source,
                })?;
        let mut target = match grounding {
            Grounding::Found(t) => t,
            Grounding::NotFound { candidates } => {
                return Err(GssError::NotFound {
                    instruction: instruction.to_string(),
                    candidates,
                })
            }
            Grounding::Ambiguous { candidates } => {
                return Err(GssError::Ambiguous {
                    instruction: instruction.to_string(),
                    candidates,
                })
            }
        };
        let ground_ms = ms(t0);
        let t = Instant::now();
        let (mask, cues) = self.target_mask_and_cues(&mut target, image, p, depth)?;
        let cues_ms = ms(t);
        let t = Instant::now();
        let sel = self
            .selector
            .select(&SelectionInput {
                instruction,
                image,
                target: &target,
                cues: &cues,
            })
            .map_err(|source| GssError::Select {
                selector: self.selector.name().to_string(),
                source,
            })?;
        let select_ms = ms(t);
        let instances = p
            .segmentation
            .instances
            .iter()
            .enumerate()
            .map(|(i, inst)| {
                let (entry, score) = grounder::best_label(&p.appearance[i], &p.cues[i]);
                InstanceSummary {
                    bbox_px: inst.bbox_px,
                    mask: inst.mask.clone(),
                    score: inst.score,
                    class: inst.class.clone(),
                    looks_like: entry.key.into(),
                    looks_like_score: score,
                    cues: p.cues[i].clone(),
                }
            })
            .collect();
        Ok(GssDecision {
            instruction: instruction.to_string(),
            image_size: [image.width(), image.height()],
            target,
            mask,
            cues,
            skill: sel.skill,
            fired_rule: sel.fired_rule,
            reason: sel.reason,
            rule_trace: sel.rule_trace,
            selector_reply: sel.raw_reply,
            segmenter: self.segmenter.name().to_string(),
            grounder: self.grounder.name().to_string(),
            selector: self.selector.name().to_string(),
            instances,
            timings: Timings {
                segment_ms: p.segment_ms,
                cues_ms: p.cues_ms + cues_ms,
                ground_ms,
                select_ms,
                total_ms: ms(t0) + p.segment_ms + p.cues_ms,
            },
        })
    }

    /// The target's mask and cues: the matched instance's, or — for a box from a VLM — the
    /// instance that box covers best, else the segmenter run inside the box.
    fn target_mask_and_cues(
        &self,
        target: &mut Target,
        image: &RgbImage,
        p: &Perception,
        depth: Option<&[f32]>,
    ) -> Result<(Mask, Cues), GssError> {
        let insts = &p.segmentation.instances;
        if target.instance.is_none() {
            let best = insts
                .iter()
                .enumerate()
                .map(|(i, inst)| (i, box_iou(&inst.bbox_px, &target.bbox_px)))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((i, iou)) = best {
                if iou >= 0.3 {
                    target.instance = Some(i);
                }
            }
        }
        if let Some(i) = target.instance {
            return Ok((insts[i].mask.clone(), p.cues[i].clone()));
        }
        let inside = self
            .segmenter
            .segment_with_depth(image, depth, Some(&target.bbox_px))
            .map_err(|source| GssError::Segment {
                segmenter: self.segmenter.name().to_string(),
                source,
            })?;
        let Some(biggest) = inside.instances.into_iter().max_by_key(|i| i.mask.area()) else {
            return Err(GssError::EmptyTarget {
                grounder: self.grounder.name().to_string(),
                bbox_px: target.bbox_px,
            });
        };
        let mut masks: Vec<&Mask> = vec![&biggest.mask];
        masks.extend(insts.iter().map(|i| &i.mask));
        let cues = shape::cues_for_all(
            image,
            &masks,
            &p.camera,
            depth,
            p.segmentation.robot.as_ref(),
            &self.shape,
        );
        Ok((biggest.mask.clone(), cues[0].clone()))
    }
}

/// The camera for this image: the same when sizes match, intrinsics scaled when only the
/// resolution differs, an error when the aspect ratio differs.
fn camera_for(image: &RgbImage, camera: &Camera) -> Result<Camera, GssError> {
    let k = &camera.intrinsics;
    let (w, h) = (image.width(), image.height());
    if (k.width, k.height) == (w, h) {
        return Ok(*camera);
    }
    let a = w as f64 / h as f64;
    let b = k.width as f64 / k.height as f64;
    if (a / b - 1.0).abs() > 0.01 {
        return Err(GssError::CameraMismatch {
            image_w: w,
            image_h: h,
            camera_w: k.width,
            camera_h: k.height,
        });
    }
    Ok(Camera {
        intrinsics: k.resized(w, h),
        world_from_camera: camera.world_from_camera,
    })
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
