//! A physics execution replayed in Rerun: every body (arm links, fingers, objects) logged once
//! with its primitives in its own frame, then its pose per timeline frame on the `sim_time`
//! timeline, so the viewer plays the motion back.

use rerun::{Quaternion, RecordingStream, Transform3D};
use rgmp::physics::{BodyKind, Execution};

use crate::error::log_at;
use crate::{log_shapes, log_text, RerunError};

/// The timeline the motion is logged on (seconds of simulated time).
pub const SIM_TIME: &str = "sim_time";

/// Entity of a timeline body named `name` under `root`; `i` numbers the objects in scene order
/// (ignored for the arm's links).
pub fn body_entity(root: &str, kind: BodyKind, i: usize, name: &str) -> String {
    match kind {
        BodyKind::Object => format!("{root}/objects/{i}_{name}"),
        BodyKind::Link | BodyKind::Finger => format!("{root}/arm/{name}"),
    }
}

/// Logs `run`'s timeline under `root` (e.g. `execution`) and a summary text at `root/outcome`.
/// Fails when the execution was run without a timeline.
pub fn log_execution(rec: &RecordingStream, root: &str, run: &Execution) -> Result<(), RerunError> {
    let tl = &run.timeline;
    if tl.frames.is_empty() {
        return Err(RerunError::data(
            root,
            "the execution has no timeline (run it with PhysicsOptions::timeline_hz)",
        ));
    }
    let mut objects = 0;
    let entities: Vec<String> = tl
        .bodies
        .iter()
        .map(|b| {
            let e = body_entity(root, b.kind, objects, &b.name);
            objects += usize::from(b.kind == BodyKind::Object);
            e
        })
        .collect();
    rec.set_duration_secs(SIM_TIME, 0.0);
    for (b, entity) in tl.bodies.iter().zip(&entities) {
        let shapes: Vec<(&str, _)> = b.shapes.iter().map(|s| (b.name.as_str(), *s)).collect();
        let c = b.color.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8);
        log_shapes(rec, entity, &shapes, [c[0], c[1], c[2], 255])?;
    }
    for f in &tl.frames {
        rec.set_duration_secs(SIM_TIME, f.t);
        for (pose, entity) in f.poses.iter().zip(&entities) {
            let t = pose.translation.vector;
            let q = pose.rotation.coords;
            let tf = Transform3D::from_translation_rotation(
                [t.x as f32, t.y as f32, t.z as f32],
                Quaternion::from_xyzw([q.x as f32, q.y as f32, q.z as f32, q.w as f32]),
            );
            log_at(rec, entity, &tf)?;
        }
    }
    let verdict = if run.success { "success" } else { "failure" };
    let mut md = format!(
        "**{verdict}** ({}): target rose {:.1} mm, held {}",
        run.skill,
        run.lift_m * 1e3,
        run.held
    );
    for r in run.reasons() {
        md.push_str(&format!("\n- {r}"));
    }
    log_text(rec, &format!("{root}/outcome"), &md)
}
