//! The default viewer layout of an rgmp recording: camera and decay maps on the left, the 3-D
//! GMM + robot view and the decision text and per-trial scalars on the right.

use rerun::blueprint::{
    Blueprint, Horizontal, Spatial2DView, Spatial3DView, TextDocumentView, TimeSeriesView, Vertical,
};

use crate::paths;

/// The layout [`crate::Logger::new`] sends:
///
/// ```text
/// +----------------------------+---------------------------+
/// | camera: image, target box, |  world: GMM points and    |
/// | mask, instances, decay     |  ellipsoids, robot at     |
/// | overlay                    |  a_in / a* / expert       |
/// +---------+--------+---------+-------------+-------------+
/// | stage 1 | stage2 | stage 3 | gss/decision|  scalars    |
/// +---------+--------+---------+-------------+-------------+
/// ```
pub fn default_blueprint() -> Blueprint {
    let camera = Spatial2DView::new("camera")
        .with_origin(paths::CAMERA)
        .with_contents(["$origin/**"]);
    let stages = Horizontal::new((1..=3).map(|stage| {
        let path = paths::argn_decay_stage(stage);
        Spatial2DView::new(format!("decay stage {stage}"))
            .with_origin(path.as_str())
            .with_contents(["$origin/**"])
            .into()
    }));
    let world = Spatial3DView::new("world").with_origin("/").with_contents([
        format!("/{}/**", paths::GMM),
        format!("/{}/**", paths::ROBOT),
    ]);
    let decision = TextDocumentView::new("GSS decision").with_origin(paths::GSS_DECISION);
    let scalars = TimeSeriesView::new("per trial").with_origin(paths::SCALARS);
    let left = Vertical::new([camera.into(), stages.into()]).with_row_shares([2.0, 1.0]);
    let right = Vertical::new([
        world.into(),
        Horizontal::new([decision.into(), scalars.into()]).into(),
    ])
    .with_row_shares([2.0, 1.0]);
    Blueprint::new(Horizontal::new([left.into(), right.into()]))
        .with_auto_views(false)
        .with_auto_layout(false)
}
