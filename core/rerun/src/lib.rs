//! rgmp-rerun: Rerun logging for rgmp.
//!
//! A [`Logger`] owns a `rerun::RecordingStream` on a background thread and runs submitted jobs
//! there, so the pipeline's loop only pays for a channel send. Jobs compose the primitive
//! functions of this crate ([`log_image`], [`log_box`], [`log_mask`], [`log_decay_maps`],
//! [`log_robot`], [`log_execution`], [`log_gmm_ee`], [`log_text`], [`log_scalar`], ...), each writing one entity
//! (or a few sub-entities) at a path from [`paths`]; [`default_blueprint`] lays the views
//! out over those paths. With feature `read`, [`entity_paths`] decodes an `.rrd` back.
//!
//! ```
//! use rgmp_rerun::{log_box, log_text, paths, Logger, Sink};
//! let logger = Logger::new("rgmp_doc", Sink::Memory)?;
//! logger.submit(|rec| {
//!     rec.set_time_sequence(paths::TRIAL, 0);
//!     log_box(rec, paths::CAMERA_TARGET, [10.0, 20.0, 50.0, 80.0], "fanta")?;
//!     log_text(rec, paths::GSS_DECISION, "**rule fired:** cylinder → side_grasp")
//! });
//! let rrd = logger.finish()?;
//! assert!(rrd.is_some());
//! # Ok::<(), rgmp_rerun::RerunError>(())
//! ```

mod blueprint;
mod camera;
mod decay;
mod error;
mod execution;
mod gmm;
mod logger;
pub mod paths;
#[cfg(feature = "read")]
mod read;
mod robot;
mod text;
mod trace;

pub use blueprint::default_blueprint;
pub use camera::{log_box, log_boxes, log_image, log_mask, ImageCodec, TARGET_COLOUR};
pub use decay::{decay_overlay, log_decay_maps, log_decay_maps_over};
pub use error::RerunError;
pub use execution::{body_entity, log_execution, SIM_TIME};
pub use gmm::{ellipsoid_axes, log_gmm_ee, EeComponent, GMM_SIGMA};
pub use logger::{Job, Logger, Sink, DEFAULT_VIEWER_ADDR};
#[cfg(feature = "read")]
pub use read::{blueprint_entity_paths, entity_paths, entity_paths_from_bytes};
pub use robot::{log_robot, log_shapes};
pub use text::{log_scalar, log_text};
pub use trace::{decision_markdown, sink, TraceLogger};

/// The Rerun SDK this crate is built on (for `RecordingStream` in job signatures).
pub use rerun;
