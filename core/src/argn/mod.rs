//! ARGN, the Adaptive Recursive Gaussian Network (paper Sec. "Adaptive Recursive Gaussian
//! Network", Eq. 2–7): an RWKV-style vision network that regresses a 6-DoF joint target from
//! an RGB image (optionally with a target mask), on candle with custom CPU ops.

pub mod config;
pub mod ops;

pub use config::{ArgnConfig, Head, Preset};

use std::path::PathBuf;

/// Everything that can go wrong in ARGN: bad config, bad checkpoint, bad data, tensor errors.
#[derive(Debug, thiserror::Error)]
pub enum ArgnError {
    /// A config field has an unusable value.
    #[error("ARGN config: field `{field}`: {problem}")]
    Config { field: String, problem: String },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A JSON file does not parse.
    #[error("{}: {source}", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    /// A checkpoint tensor is missing, unexpected, or has the wrong shape, dtype or values.
    #[error("{}: tensor `{tensor}`: {problem}", path.display())]
    Checkpoint {
        path: PathBuf,
        tensor: String,
        problem: String,
    },
    /// A dataset or input image is unusable.
    #[error("ARGN data: {0}")]
    Data(String),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle::Error),
}
