//! Logging of pipeline traces: [`TraceLogger`] puts the skill library's mixtures up once, then
//! every [`Trace`] (camera image, target box, mask, instances, decay maps and overlay, the arm
//! at a_in / a* / the expert's target, the GMM with the chosen component, the GSS decision) and
//! every evaluation trial's scalars on the `trial` timeline. Reads traces only.

use crate::{
    log_box, log_boxes, log_decay_maps_over, log_gmm_ee, log_image, log_mask, log_robot,
    log_scalar, log_text, paths, EeComponent, ImageCodec, Logger, RerunError, Sink,
};
use rerun::{Color, Points3D, RecordingStream};
use rgmp::eval::TrialResult;
use rgmp::pipeline::Trace;
use rgmp::robot::Robot;
use rgmp::skills::{GmmEeView, SkillLibrary};
use rgmp::Skill;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;
use std::sync::Arc;

/// The sink for `--rrd PATH` and/or `--connect [ADDR]` (an empty address = the default
/// viewer); a file wins when both are given.
pub fn sink(rrd: Option<&Path>, connect: Option<&str>) -> Sink {
    match (rrd, connect) {
        (Some(p), _) => Sink::File(p.to_path_buf()),
        (None, Some(a)) if !a.is_empty() => Sink::Connect(Some(a.to_string())),
        (None, _) => Sink::Connect(None),
    }
}

/// Colours of the three arms.
const A_IN_COLOUR: [u8; 4] = [255, 160, 40, 110];
const A_STAR_COLOUR: [u8; 4] = [40, 200, 90, 160];
const EXPERT_COLOUR: [u8; 4] = [150, 150, 150, 90];

/// Logs traces and trials on a background [`Logger`].
pub struct TraceLogger {
    logger: Logger,
    robot: Arc<Robot>,
    gmm: Arc<BTreeMap<Skill, GmmEeView>>,
    codec: ImageCodec,
}

fn components(view: &GmmEeView) -> Vec<EeComponent> {
    view.components
        .iter()
        .enumerate()
        .map(|(i, c)| EeComponent {
            mean: c.centre,
            covariance: c.covariance,
            weight: c.weight.clamp(0.0, 1.0),
            label: format!("component {i}"),
        })
        .collect()
}

fn gmm_path(skill: Skill) -> String {
    format!("{}/{skill}", paths::GMM)
}

impl TraceLogger {
    /// Opens `sink` and logs every skill's mixture in end-effector space (demonstration TCP
    /// positions and component ellipsoids) as static data.
    pub fn new(sink: Sink, skills: &SkillLibrary, robot: &Arc<Robot>) -> Result<Self, RerunError> {
        let logger = Logger::new("rgmp", sink)?;
        let mut views = BTreeMap::new();
        for skill in skills.skills() {
            let model = skills
                .get(skill)
                .map_err(|e| RerunError::data(&gmm_path(skill), e.to_string()))?;
            views.insert(skill, model.ee_view(robot));
        }
        let gmm = Arc::new(views);
        let all = Arc::clone(&gmm);
        logger.submit(move |rec| {
            for (skill, view) in all.iter() {
                log_gmm_ee(
                    rec,
                    &gmm_path(*skill),
                    &view.points,
                    &components(view),
                    None,
                )?;
            }
            Ok(())
        });
        Ok(TraceLogger {
            logger,
            robot: Arc::clone(robot),
            gmm,
            codec: ImageCodec::default(),
        })
    }

    /// How camera images are stored (default: JPEG at quality 85; [`ImageCodec::Raw`] keeps
    /// exact pixels at about 20× the size).
    pub fn with_image_codec(mut self, codec: ImageCodec) -> Self {
        self.codec = codec;
        self
    }

    /// Queues `trace` for logging at `trial` on the trial timeline; returns at once.
    pub fn log_trace(&self, trial: i64, trace: Arc<Trace>) {
        let robot = Arc::clone(&self.robot);
        let gmm = Arc::clone(&self.gmm);
        let codec = self.codec;
        self.logger
            .submit(move |rec| write_trace(rec, trial, &trace, &robot, &gmm, codec));
    }

    /// Queues an evaluation trial's outcome as scalars (`scalars/skill_ok`, `scalars/executed`,
    /// `scalars/position_error_mm`, `scalars/iou`).
    pub fn log_trial(&self, trial: i64, result: &TrialResult) {
        let r = result.clone();
        self.logger.submit(move |rec| {
            rec.set_time_sequence(paths::TRIAL, trial);
            let s = paths::SCALARS;
            log_scalar(
                rec,
                &format!("{s}/skill_ok"),
                f64::from(u8::from(r.skill_ok)),
            )?;
            log_scalar(
                rec,
                &format!("{s}/executed"),
                f64::from(u8::from(r.executed)),
            )?;
            if let Some(e) = r.position_error_m {
                log_scalar(rec, &format!("{s}/position_error_mm"), e * 1e3)?;
            }
            if let Some(iou) = r.iou {
                log_scalar(rec, &format!("{s}/iou"), iou)?;
            }
            Ok(())
        });
    }

    /// Logs everything queued and closes the sink.
    pub fn finish(self) -> Result<(), RerunError> {
        self.logger.finish().map(|_| ())
    }
}

fn write_trace(
    rec: &RecordingStream,
    trial: i64,
    t: &Trace,
    robot: &Robot,
    gmm: &BTreeMap<Skill, GmmEeView>,
    codec: ImageCodec,
) -> Result<(), RerunError> {
    rec.set_time_sequence(paths::TRIAL, trial);
    log_image(rec, paths::CAMERA_IMAGE, &t.image, codec)?;
    let g = &t.gss;
    log_box(
        rec,
        paths::CAMERA_TARGET,
        g.target.bbox_px,
        &format!("{} → {}", g.target.label, t.skill),
    )?;
    let mask = g.mask.to_image();
    log_mask(
        rec,
        paths::CAMERA_MASK,
        mask.width(),
        mask.height(),
        mask.as_raw(),
        &g.target.label,
    )?;
    let instances: Vec<_> = g
        .instances
        .iter()
        .map(|i| (i.bbox_px, i.looks_like.clone()))
        .collect();
    log_boxes(rec, paths::CAMERA_INSTANCES, &instances)?;
    if !t.decay_maps.is_empty() {
        log_decay_maps_over(rec, &t.decay_maps, &t.image, codec)?;
    }
    log_robot(rec, paths::ROBOT_A_IN, robot, &t.poses.a_in, A_IN_COLOUR)?;
    log_robot(
        rec,
        paths::ROBOT_A_STAR,
        robot,
        &t.poses.a_star,
        A_STAR_COLOUR,
    )?;
    match &t.poses.expert {
        Some(p) => log_robot(rec, paths::ROBOT_EXPERT, robot, p, EXPERT_COLOUR)?,
        None => rec
            .log(paths::ROBOT_EXPERT, &rerun::Clear::recursive())
            .map_err(|e| RerunError::data(paths::ROBOT_EXPERT, e.to_string()))?,
    }
    if let Some(view) = gmm.get(&t.skill) {
        let path = gmm_path(t.skill);
        log_gmm_ee(
            rec,
            &path,
            &view.points,
            &components(view),
            Some(t.refinement.component).filter(|&c| c < view.components.len()),
        )?;
        let tcp = Points3D::new([t.tcp_a_in.map(|v| v as f32), t.tcp_a_star.map(|v| v as f32)])
            .with_colors([
                Color::from_unmultiplied_rgba(255, 160, 40, 255),
                Color::from_unmultiplied_rgba(40, 200, 90, 255),
            ])
            .with_labels(["a_in", "a*"])
            .with_radii([0.008, 0.008]);
        rec.log(format!("{path}/prediction"), &tcp)
            .map_err(|e| RerunError::data(&format!("{path}/prediction"), e.to_string()))?;
    }
    log_text(rec, paths::GSS_DECISION, &decision_markdown(t))?;
    let s = paths::SCALARS;
    let m = &t.timings;
    for (name, v) in [
        ("calib", m.calib_ms),
        ("gss", m.gss_ms),
        ("argn", m.argn_ms),
        ("gmm", m.gmm_ms),
        ("total", m.total_ms),
    ] {
        log_scalar(rec, &format!("{s}/time_ms/{name}"), v)?;
    }
    let r = &t.refinement;
    if let Some(d) = r.distances.get(r.component) {
        log_scalar(rec, &format!("{s}/mahalanobis"), *d)?;
    }
    Ok(())
}

/// The GSS decision as Markdown: target, skill, the rule that fired, every rule tested with its
/// inputs, and the shape cues.
pub fn decision_markdown(t: &Trace) -> String {
    let g = &t.gss;
    let b = g.target.bbox_px;
    let mut md = String::new();
    let _ = writeln!(md, "**instruction** {:?}\n", t.instruction);
    let _ = writeln!(
        md,
        "**target** {} at [{:.0}, {:.0}, {:.0}, {:.0}] (score {:.2}, {})\n",
        g.target.label, b[0], b[1], b[2], b[3], g.target.score, g.grounder
    );
    let _ = writeln!(
        md,
        "**skill** `{}` — rule `{}`: {}\n",
        t.skill,
        g.fired_rule.as_deref().unwrap_or("-"),
        g.reason
    );
    let _ = writeln!(md, "| rule | when | inputs | result |\n|---|---|---|---|");
    for r in &g.rule_trace {
        let inputs = r
            .inputs
            .iter()
            .map(|(k, v)| format!("{k} = {v}"))
            .collect::<Vec<_>>()
            .join(", ");
        let _ = writeln!(
            md,
            "| {}{} | `{}` | {} | {} |",
            r.rule,
            if g.fired_rule.as_deref() == Some(r.rule.as_str()) {
                " ✔"
            } else {
                ""
            },
            r.when,
            inputs,
            if r.result {
                format!("→ {}", r.skill)
            } else {
                "no".into()
            }
        );
    }
    let _ = writeln!(md, "\n**cues**\n");
    if let Ok(serde_json::Value::Object(cues)) = serde_json::to_value(&g.cues) {
        for (k, v) in cues {
            let _ = writeln!(md, "- {k}: {v}");
        }
    }
    let r = &t.refinement;
    let _ = writeln!(
        md,
        "\n**GMM** {} → component {} (Mahalanobis {:.2}){}",
        r.mode,
        r.component,
        r.distances.get(r.component).copied().unwrap_or(f64::NAN),
        if r.moved { "" } else { ", a_in kept" }
    );
    md
}
