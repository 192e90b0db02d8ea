//! ARGN, the Adaptive Recursive Gaussian Network (paper Sec. "Adaptive Recursive Gaussian
//! Network", Eq. 2–7): an RWKV-style vision network that regresses a 6-DoF joint target from
//! an RGB image (optionally with a target mask), on candle with custom CPU ops.

//!
//! - [`config`]: [`ArgnConfig`] (presets, input, ablation switches), saved as JSON.
//! - [`ops`]: custom CPU ops with hand-written backward passes (WKV scan, conv2d, max-pool,
//!   normalisations, RoPE).
//! - the network itself (stem, stages of ARGN blocks, fusion, head) behind [`Argn`];
//! - [`train()`](train::train): AdamW ([`optim`]), warm-up + cosine, photometric augmentation
//!   (and an optional view shift), early stopping, the keypoint readout's ridge refit scored
//!   on the validation split, and the `mask-poly` baseline ([`ReadoutMode`]);
//! - [`geometry`]: GSS's measured target geometry, a named input of the readout;
//! - [`checkpoint`]: `model.safetensors` + `config.json` + `normalization.json`.
//!
//! ```
//! use rgmp::argn::{train, Argn, ArgnConfig, Preset, Sample, TrainConfig};
//! use rgmp::JointTarget;
//! let mut cfg = ArgnConfig::preset(Preset::Tiny);
//! cfg.input_size = 32;
//! let data: Vec<Sample> = (0..6)
//!     .map(|i| Sample {
//!         image: image::RgbImage::from_pixel(48, 36, image::Rgb([40 * i as u8, 90, 200])),
//!         mask: None,
//!         geometry: None,
//!         target: JointTarget([0.1 * i as f64; 6]),
//!     })
//!     .collect();
//! let tc = TrainConfig { epochs: 1, batch_size: 2, progress: false, ..Default::default() };
//! let (argn, report) = train(&cfg, &tc, &data).unwrap();
//! assert_eq!(report.history.len(), 1);
//! let p = argn.predict(&data[0].image).unwrap();
//! assert!(p.joints.is_finite());
//! ```

pub mod checkpoint;
pub mod config;
pub(crate) mod data;
pub mod geometry;
pub(crate) mod model;
pub mod ops;
pub mod optim;
mod predict;
pub mod pretrain;
pub mod train;
mod view;

pub use view::{colormap, stages_overlay};

pub use config::{ArgnConfig, Head, Preset};
pub use data::{Augment, Normalization, ResizedImage, Sample};
pub use predict::{Argn, DecayMap, PredictOptions, Prediction, Timings};
pub use train::{
    train, train_from, EpochStats, OutputReadout, ReadoutFit, ReadoutInputs, ReadoutMode,
    TrainConfig, TrainReport,
};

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
    /// A file exists but cannot be used.
    #[error("{}: {problem}", path.display())]
    File { path: PathBuf, problem: String },
    /// A dataset or input image is unusable.
    #[error("ARGN data: {0}")]
    Data(String),
    /// A tensor operation failed.
    #[error(transparent)]
    Candle(#[from] candle::Error),
}
