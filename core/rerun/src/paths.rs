//! The entity paths of an rgmp recording, in one place: the blueprint lays its views out over
//! them and the pipeline's trace logger writes to them.

/// The camera image (`Image`).
pub const CAMERA_IMAGE: &str = "camera/image";
/// The target's box with its label (`Boxes2D`).
pub const CAMERA_TARGET: &str = "camera/target";
/// The target's mask (`SegmentationImage`).
pub const CAMERA_MASK: &str = "camera/mask";
/// Every detected instance, labelled (`Boxes2D`).
pub const CAMERA_INSTANCES: &str = "camera/instances";
/// The ARGN decay maps upsampled and blended over the image (`Image`, RGBA).
pub const CAMERA_DECAY_OVERLAY: &str = "camera/decay_overlay";
/// Root of the 2-D camera view.
pub const CAMERA: &str = "camera";

/// The ARGN decay heat map of stage `1..=3` (`DepthImage` with a colour map).
pub fn argn_decay_stage(stage: usize) -> String {
    format!("argn/decay/stage{stage}")
}

/// Root of the GMM's 3-D drawing (demonstration points and component ellipsoids).
pub const GMM: &str = "gmm";
/// Root of the robot drawings.
pub const ROBOT: &str = "robot";
/// The arm at ARGN's raw output.
pub const ROBOT_A_IN: &str = "robot/a_in";
/// The arm at the refined target.
pub const ROBOT_A_STAR: &str = "robot/a_star";
/// The arm at the expert's target (where ground truth exists).
pub const ROBOT_EXPERT: &str = "robot/expert";
/// The skill selector's decision: cues, rules tested, rule fired (`TextDocument`, markdown).
pub const GSS_DECISION: &str = "gss/decision";
/// Root of the per-trial scalars (`Scalars`), e.g. `scalars/acc_t`, `scalars/time_ms/argn`.
pub const SCALARS: &str = "scalars";

/// The timeline the pipeline's trials are logged on (`rec.set_time_sequence(TRIAL, i)`).
pub const TRIAL: &str = "trial";
