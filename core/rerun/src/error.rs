//! The one error type of this crate: every variant names the entity path, sink or file it is
//! about.

/// What went wrong while recording or reading a Rerun stream.
#[derive(Debug, thiserror::Error)]
pub enum RerunError {
    /// The recording sink (file, viewer address, memory) could not be opened.
    #[error("rerun: cannot open the recording sink {sink}: {source}")]
    Sink {
        sink: String,
        #[source]
        source: rerun::RecordingStreamError,
    },
    /// The SDK refused to log an entity.
    #[error("rerun: cannot log {entity}: {source}")]
    Log {
        entity: String,
        #[source]
        source: rerun::RecordingStreamError,
    },
    /// The data handed to a logging function is inconsistent (sizes, non-finite values, ...).
    #[error("rerun: bad data for {entity}: {reason}")]
    Data { entity: String, reason: String },
    /// Flushing the recording to its sink failed.
    #[error("rerun: flushing the recording to {sink} failed: {reason}")]
    Flush { sink: String, reason: String },
    /// A submitted logging job panicked (the worker caught it and kept going).
    #[error("rerun: a logging job panicked: {message}")]
    JobPanicked { message: String },
    /// The background logging thread could not be started or died.
    #[error("rerun: logging worker thread: {reason}")]
    Worker { reason: String },
    /// An .rrd file (or buffer) could not be read or decoded.
    #[error("rerun: cannot read {file}: {reason}")]
    Read { file: String, reason: String },
}

impl RerunError {
    /// A [`RerunError::Data`] for `entity`.
    pub(crate) fn data(entity: &str, reason: impl Into<String>) -> Self {
        RerunError::Data {
            entity: entity.to_owned(),
            reason: reason.into(),
        }
    }
}

/// Logs `archetype` at `entity`, naming the entity in the error.
pub(crate) fn log_at<AS: ?Sized + rerun::AsComponents>(
    rec: &rerun::RecordingStream,
    entity: &str,
    archetype: &AS,
) -> Result<(), RerunError> {
    rec.log(entity, archetype)
        .map_err(|source| RerunError::Log {
            entity: entity.to_owned(),
            source,
        })
}

/// Like [`log_at`], as static data (valid on every timeline).
pub(crate) fn log_static_at<AS: ?Sized + rerun::AsComponents>(
    rec: &rerun::RecordingStream,
    entity: &str,
    archetype: &AS,
) -> Result<(), RerunError> {
    rec.log_static(entity, archetype)
        .map_err(|source| RerunError::Log {
            entity: entity.to_owned(),
            source,
        })
}
