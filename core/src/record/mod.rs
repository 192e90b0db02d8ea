//! Demonstrations on disk: crash-safe MCAP recording, reading, recovery and import.
//!
//! A recording is an MCAP file in the ROS 2 profile. Each episode is written as a run of
//! CDR messages — the observation ([`topics::OBSERVATION`], PNG), optional depth, the frames
//! during the motion, `CameraInfo` + `/tf_static` for the calibration, `/joint_states` — closed
//! by rgmp's JSON episode record on [`topics::EPISODE`] (label, skill, instruction, target,
//! provenance). Foxglove and Rerun decode the CDR channels into images and time series.
//!
//! Crash safety: the [`Recorder`] keeps the episode in progress in memory (so it can be
//! discarded or re-recorded) and writes it, finishes its chunk and syncs the file when it ends.
//! A process killed at any point loses at most the episode in progress; [`recover`] rebuilds a
//! file that has no summary (or a torn tail) from its complete episodes. The train/validation
//! split is stored per episode and, as robomimic-style filter keys, in the `rgmp.filter_keys`
//! MCAP metadata record.
//!
//! ```
//! use rgmp::record::{EpisodeFilter, EpisodeMeta, Recorder, Timestamp, read_episodes};
//! use rgmp::{JointTarget, Skill};
//! # let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("demos.mcap");
//! let mut rec = Recorder::create(&path).unwrap();
//! let t0 = Timestamp::now();
//! let rgb = image::RgbImage::from_pixel(8, 6, image::Rgb([10, 20, 30]));
//! rec.begin_episode(EpisodeMeta::new(Skill::SideGrasp, "grasp the can"), t0, &rgb, None).unwrap();
//! rec.end_episode(JointTarget([0.1, 0.2, 0.3, 0.4, 0.5, 0.6])).unwrap();
//! rec.finish().unwrap();
//!
//! let episodes = read_episodes(&path, &EpisodeFilter::default()).unwrap();
//! assert_eq!(episodes.len(), 1);
//! assert_eq!(episodes[0].episode.rgb, rgb);
//! assert_eq!(episodes[0].episode.meta.skill, Skill::SideGrasp);
//! ```

pub mod cdr;
mod episode;
mod import;
mod messages;
mod reader;
mod recover;
mod writer;

pub use episode::{
    sha256_hex, DepthImage, Episode, EpisodeMeta, Frame, JointSample, Provenance, Split,
    StoredEpisode, Timestamp, ARM_JOINT_NAMES, EPISODE_JSON_SCHEMA,
};
pub use import::{import_folder, parse_joint_file_name, ImportOptions, ImportReport};
pub use messages::{topics, CAMERA_FRAME, EPISODE_SCHEMA_NAME, WORLD_FRAME};
pub use reader::{
    inspect, inspect_bytes, read_episodes, EpisodeFilter, EpisodeInfo, EpisodeReader,
    RecordingInfo, FILE_METADATA, FILTER_KEYS_METADATA,
};
pub use recover::{recover, RecoverReport};
pub use writer::{Recorder, RecorderOptions};

use std::path::PathBuf;

/// Everything that can go wrong recording, reading, recovering or importing demonstrations.
/// Errors about a file name it; errors inside a file give the byte offset where known.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{}: already exists (rgmp never overwrites a recording)", path.display())]
    Exists { path: PathBuf },
    #[error("{}: not an MCAP file (no MCAP magic at offset 0)", path.display())]
    NotMcap { path: PathBuf },
    #[error("{}: truncated at offset {offset}: {what}", path.display())]
    Truncated {
        path: PathBuf,
        offset: u64,
        what: String,
    },
    #[error("{}: corrupt at offset {offset}: {what}", path.display())]
    Corrupt {
        path: PathBuf,
        offset: u64,
        what: String,
    },
    #[error(
        "{}: the recording was not finished (no summary or footer after offset {offset}); \
         the episodes before it are intact: `rgmp demos recover` rebuilds the file",
        path.display()
    )]
    Unfinished { path: PathBuf, offset: u64 },
    #[error("{}: episode {} (offset {offset}): {what}", path.display(), episode_label(*.episode))]
    BadEpisode {
        path: PathBuf,
        offset: u64,
        episode: Option<usize>,
        what: String,
    },
    #[error("{}: writing MCAP failed: {source}", path.display())]
    Write {
        path: PathBuf,
        #[source]
        source: mcap::McapError,
    },
    #[error("{}: {what}", path.display())]
    Import { path: PathBuf, what: String },
    #[error("invalid episode: {field}: {why}")]
    InvalidEpisode { field: &'static str, why: String },
    #[error("no episode in progress (call begin_episode first)")]
    NoEpisode,
    #[error("an episode is already in progress (end or discard it first)")]
    EpisodeInProgress,
}

fn episode_label(episode: Option<usize>) -> String {
    match episode {
        Some(i) => i.to_string(),
        None => "?".into(),
    }
}

impl RecordError {
    /// The file the error is about, if any.
    pub fn path(&self) -> Option<&std::path::Path> {
        use RecordError::*;
        match self {
            Io { path, .. }
            | Exists { path }
            | NotMcap { path }
            | Truncated { path, .. }
            | Corrupt { path, .. }
            | Unfinished { path, .. }
            | BadEpisode { path, .. }
            | Write { path, .. }
            | Import { path, .. } => Some(path),
            InvalidEpisode { .. } | NoEpisode | EpisodeInProgress => None,
        }
    }

    /// A short machine-readable name of the kind of error (`truncated`, `not_mcap`, ...).
    pub fn kind(&self) -> &'static str {
        use RecordError::*;
        match self {
            Io { .. } => "io",
            Exists { .. } => "exists",
            NotMcap { .. } => "not_mcap",
            Truncated { .. } => "truncated",
            Corrupt { .. } => "corrupt",
            Unfinished { .. } => "unfinished",
            BadEpisode { .. } => "bad_episode",
            Write { .. } => "write",
            Import { .. } => "import",
            InvalidEpisode { .. } => "invalid_episode",
            NoEpisode => "no_episode",
            EpisodeInProgress => "episode_in_progress",
        }
    }

    /// Byte offset in the file, where known.
    pub fn offset(&self) -> Option<u64> {
        use RecordError::*;
        match self {
            NotMcap { .. } => Some(0),
            Truncated { offset, .. }
            | Corrupt { offset, .. }
            | Unfinished { offset, .. }
            | BadEpisode { offset, .. } => Some(*offset),
            _ => None,
        }
    }
}
