//! Text and numbers: markdown documents (the skill selector's decision) and scalars over time.

use rerun::{RecordingStream, Scalars, TextDocument};

use crate::error::log_at;
use crate::RerunError;

/// Logs a markdown document.
pub fn log_text(rec: &RecordingStream, entity: &str, markdown: &str) -> Result<(), RerunError> {
    log_at(rec, entity, &TextDocument::from_markdown(markdown))
}

/// Logs one scalar at the current time (set the time first, e.g. the trial number). NaN is
/// logged as is (a gap in the plot).
pub fn log_scalar(rec: &RecordingStream, entity: &str, value: f64) -> Result<(), RerunError> {
    log_at(rec, entity, &Scalars::new([value]))
}
