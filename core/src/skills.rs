//! The skill library on disk: per skill a folder (`side_grasp/`, `lift_up/`, `top_pinch/`) with
//! the ARGN checkpoint (`model.safetensors`, `config.json`, `normalization.json`), the GMM over
//! the demonstrations' joint targets (`gmm.json`) and the training metadata (`skill.json`: data
//! hash, demonstrations, epochs, validation error, the demonstration targets themselves).
//!
//! ```
//! use rgmp::argn::{ArgnConfig, Preset, Sample, TrainConfig};
//! use rgmp::skills::{train_skill, Method, SkillLibrary, SkillTraining};
//! use rgmp::{JointTarget, Skill};
//! let mut argn = ArgnConfig::preset(Preset::Tiny);
//! argn.input_size = 32;
//! let samples: Vec<Sample> = (0..8)
//!     .map(|i| Sample {
//!         image: image::RgbImage::from_pixel(40, 30, image::Rgb([30 * i as u8, 90, 200])),
//!         mask: None,
//!         geometry: None,
//!         target: JointTarget([0.1 * i as f64, 0.2, -0.1 * i as f64, 0.0, 1.0, 0.05 * i as f64]),
//!     })
//!     .collect();
//! let training = SkillTraining {
//!     method: Method::Argn,
//!     argn,
//!     train: TrainConfig { epochs: 1, batch_size: 4, progress: false, ..Default::default() },
//!     gmm_k: 2,
//!     gmm_seed: 0,
//!     tool_space: true,
//!     geometry: true,
//!     anchored: true,
//!     top_anchored: false,
//!     stabilize: None,
//!     init: None,
//! };
//! let robot = rgmp::robot::Robot::default_arm().unwrap();
//! let model = train_skill(&robot, Skill::LiftUp, &samples, &["squashed_coke".into()], &[], &training).unwrap();
//! # let dir = tempfile::tempdir().unwrap();
//! model.save(&dir.path().join("lift_up")).unwrap();
//! let library = SkillLibrary::load(dir.path()).unwrap();
//! assert_eq!(library.skills().collect::<Vec<_>>(), vec![Skill::LiftUp]);
//! assert!(library.get(Skill::SideGrasp).is_err());
//! ```

use crate::argn::geometry::TargetGeometry;
use crate::argn::pretrain::Backbone;
use crate::argn::{
    self, Argn, ArgnConfig, ArgnError, EpochStats, PredictOptions, Prediction, ReadoutFit,
    ReadoutMode, ResizedImage, Sample, Timings, TrainConfig,
};
use crate::baselines::{self, Baseline, BaselineConfig, BaselineKind};
use crate::calib::TableEdges;
use crate::gmm::{Data, Dims, FitParams, Gmm, GmmError, RefineMode, Refinement, Refiner};
use crate::gss::Gss;
use crate::robot::Robot;
use crate::scene::Camera;
use crate::tool_space::{LabelFrame, TargetSpace};
use crate::types::{JointTarget, Skill, DOF};
use k::nalgebra::{Matrix3, Matrix3x6, Matrix6};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// File of the training metadata in a skill folder.
pub const META_FILE: &str = "skill.json";
/// File of the GMM in a skill folder.
pub const GMM_FILE: &str = "gmm.json";
/// Covariance regularisation of the skill mixtures, rad² (see [`train_skill`]).
pub const GMM_REG_COVAR: f64 = 9e-4;
/// Version of `skill.json`.
pub const FORMAT_VERSION: u32 = 1;

/// Errors of the skill library; each names the file or folder concerned.
#[derive(Debug, thiserror::Error)]
pub enum SkillError {
    #[error("{}: {source}", path.display())]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{}: {source}", path.display())]
    Json {
        path: PathBuf,
        source: serde_json::Error,
    },
    #[error("{}: {problem}", path.display())]
    Invalid { path: PathBuf, problem: String },
    #[error("{}: ARGN: {source}", path.display())]
    Argn { path: PathBuf, source: ArgnError },
    #[error("{}: GMM: {source}", path.display())]
    Gmm { path: PathBuf, source: GmmError },
    #[error(
        "{}: no `{skill}` skill in this library (it has: {})",
        root.display(),
        if available.is_empty() { "none".to_string() } else { available.join(", ") }
    )]
    Missing {
        root: PathBuf,
        skill: Skill,
        available: Vec<String>,
    },
    #[error("training `{skill}`: {problem}")]
    Training { skill: Skill, problem: String },
}

/// What `skill.json` records about how a skill was trained.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SkillMeta {
    pub format: u32,
    pub skill: Skill,
    pub rgmp_version: String,
    /// SHA-256 over the training images, masks and targets, in order.
    pub data_sha256: String,
    pub demos: usize,
    /// Target objects of the demonstrations.
    pub objects: Vec<String>,
    /// Where the demonstrations came from (recordings, or "simulated").
    pub sources: Vec<String>,
    /// The network takes the GSS target mask as a fourth channel.
    pub target_channel: bool,
    pub epochs: usize,
    pub best_epoch: usize,
    /// Validation MSE on standardised targets of the kept weights.
    pub val_mse: Option<f64>,
    /// Validation MSE of predicting the training mean, for comparison.
    pub mean_baseline_val_mse: Option<f64>,
    pub train_samples: usize,
    pub val_samples: usize,
    pub train_seconds: f64,
    pub history: Vec<EpochStats>,
    /// The demonstrations' joint targets (the GMM's data), radians.
    pub demo_targets: Vec<JointTarget>,
    /// How a_in is predicted: by ARGN, or by a named baseline. Older files: ARGN.
    #[serde(default)]
    pub method: Method,
    /// The keypoint head's closed-form readout (the features it reads and its validation
    /// error), when it was fitted.
    #[serde(default)]
    pub readout: Option<ReadoutFit>,
    /// What the network regresses: the tool pose (IK gives a_in) or the joints. Older files:
    /// the joints.
    #[serde(default)]
    pub target_space: TargetSpace,
    /// The table whose edges each image was stabilised by ([`crate::calib`]) before GSS and
    /// the network saw it, in training and so at run time; `None`: the raw image. Older
    /// files: `None`.
    #[serde(default)]
    pub stabilize: Option<TableEdges>,
    /// Demonstrations left out of the network's training because their anchored label stood
    /// over [`ANCHOR_OUTLIER_M`] from the others' median (GSS's anchor was not on the near
    /// face: the arm hid it); they stay in the mixture. Older files: 0.
    #[serde(default)]
    pub anchor_outliers: usize,
    /// The backbone ARGN's training started from ([`Backbone`]'s display: `shipped` or a
    /// checkpoint folder); `None`: fresh weights. Older files: `None`.
    #[serde(default)]
    pub backbone: Option<String>,
}

/// How far an anchored side grasp's position label may stand from the median of its skill's
/// labels before the demonstration is left out of the network's training, metres. The labels
/// of every shape lie within 15 mm of each other (the tool 30–33 mm past the near face, up to
/// 12 mm below mid-height: `cargo run --release -p rgmp --example anchor_probe`); where the arm
/// hides a hand's fingertips GSS's near face is its palm and the label is 70–80 mm off. A readout
/// fitted on those learns to follow a perception error, and spreads the others' grasps.
pub const ANCHOR_OUTLIER_M: f64 = 0.03;

/// A short description of a readout fit for tables and logs: the features it reads, its
/// ridge strength and validation MSE (standardised units), or "gradient-trained".
///
/// ```
/// assert_eq!(rgmp::skills::readout_summary(None), "gradient-trained");
/// ```
pub fn readout_summary(fit: Option<&ReadoutFit>) -> String {
    match fit {
        None => "gradient-trained".into(),
        Some(f) => {
            format!(
                "ridge on {}{} features (λ {:.0e}{}, val MSE {:.3}{})",
                match (f.inputs, f.gss_in_readout) {
                    (argn::ReadoutInputs::All, true) => "all",
                    (argn::ReadoutInputs::All, false) => "the network's",
                    (argn::ReadoutInputs::Keypoints, true) => "keypoint",
                    (argn::ReadoutInputs::Keypoints, false) => "the network's keypoint",
                    (argn::ReadoutInputs::Target, _) => "mask-only",
                },
                if f.geometry.is_some() {
                    " + GSS geometry"
                } else {
                    ""
                },
                f.lambda,
                f.lambda_target
                    .map_or(String::new(), |l| format!(", GSS features {l:.0e}")),
                f.val_mse,
                f.val_mse_before
                    .map_or(String::new(), |b| format!(", {b:.3} before"))
            ) + &network_shares(f)
        }
    }
}

/// What a skill's network started from ([`SkillMeta::backbone`]), for the report and the app.
///
/// ```
/// use rgmp::skills::backbone_summary;
/// assert_eq!(backbone_summary(None), "fresh weights");
/// assert_eq!(backbone_summary(Some("shipped")), "the shipped backbone");
/// assert_eq!(backbone_summary(Some("runs/pre")), "the backbone runs/pre");
/// ```
pub fn backbone_summary(backbone: Option<&str>) -> String {
    match backbone {
        None => "fresh weights".into(),
        Some("shipped") => "the shipped backbone".into(),
        Some(dir) => format!("the backbone {dir}"),
    }
}

/// The network's share of each output's variance, when recorded: `"; network 12/40/…%"`.
fn network_shares(f: &ReadoutFit) -> String {
    let shares: Vec<String> = f
        .per_output
        .iter()
        .filter_map(|o| o.network_share)
        .map(|v| format!("{:.0}", v * 100.0))
        .collect();
    if shares.len() == DOF && f.inputs != argn::ReadoutInputs::Target {
        format!("; network's share per output {} %", shares.join("/"))
    } else {
        String::new()
    }
}

/// How a skill predicts its joint target a_in from the image.
///
/// ```
/// use rgmp::skills::Method;
/// assert_eq!("mask-poly".parse::<Method>().unwrap(), Method::MaskPoly);
/// assert_eq!(Method::default().as_str(), "argn");
/// assert!("resnet".parse::<Method>().is_err());
/// ```
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Method {
    /// The method: ARGN's features carry the prediction (the GSS mask's features may join
    /// them in the readout).
    #[default]
    #[serde(rename = "argn")]
    Argn,
    /// A baseline: a cubic in the GSS target mask's centroid plus its size and spread, and GSS's
    /// measured target geometry ([`crate::argn::geometry`]), fitted by ridge regression. No
    /// network; it cannot see shape beyond the mask's extent and footprint.
    #[serde(rename = "mask-poly")]
    MaskPoly,
    /// A baseline: a ResNet-18-style CNN regressor ([`crate::baselines::cnn`]).
    #[serde(rename = "cnn")]
    Cnn,
    /// A baseline: a small ViT regressor ([`crate::baselines::vit`]).
    #[serde(rename = "transformer")]
    Transformer,
    /// A baseline: a Diffusion Policy-style denoiser ([`crate::baselines::diffusion`]).
    #[serde(rename = "diffusion")]
    Diffusion,
}

impl Method {
    pub const ALL: [Method; 5] = [
        Method::Argn,
        Method::MaskPoly,
        Method::Cnn,
        Method::Transformer,
        Method::Diffusion,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Method::Argn => "argn",
            Method::MaskPoly => "mask-poly",
            Method::Cnn => "cnn",
            Method::Transformer => "transformer",
            Method::Diffusion => "diffusion",
        }
    }

    /// The readout training fits for this method (ARGN's for the network baselines, which
    /// have none).
    pub fn readout_mode(self) -> ReadoutMode {
        match self {
            Method::MaskPoly => ReadoutMode::MaskPoly,
            _ => ReadoutMode::Network,
        }
    }

    /// The baseline network this method trains, if it is one of them.
    pub fn baseline(self) -> Option<BaselineKind> {
        match self {
            Method::Cnn => Some(BaselineKind::Cnn),
            Method::Transformer => Some(BaselineKind::Transformer),
            Method::Diffusion => Some(BaselineKind::Diffusion),
            Method::Argn | Method::MaskPoly => None,
        }
    }
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.as_str())
    }
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Method::ALL
            .into_iter()
            .find(|m| m.as_str() == s)
            .ok_or_else(|| {
                format!("unknown method {s:?} (argn, mask-poly, cnn, transformer, diffusion)")
            })
    }
}

impl SkillMeta {
    /// Parses the text of a `skill.json` and checks its format version; `path` names the file
    /// in errors.
    pub fn from_json_str(text: &str, path: &Path) -> Result<SkillMeta, SkillError> {
        let meta: SkillMeta = serde_json::from_str(text).map_err(|source| SkillError::Json {
            path: path.to_path_buf(),
            source,
        })?;
        if meta.format != FORMAT_VERSION {
            return Err(SkillError::Invalid {
                path: path.to_path_buf(),
                problem: format!(
                    "format {} is not supported (this rgmp reads {FORMAT_VERSION})",
                    meta.format
                ),
            });
        }
        Ok(meta)
    }
}

/// How to train a skill.
#[derive(Debug, Clone, PartialEq)]
pub struct SkillTraining {
    /// ARGN or a baseline; it sets `train.readout`.
    pub method: Method,
    pub argn: ArgnConfig,
    pub train: TrainConfig,
    /// Mixture components (the paper's K = 6); lowered to the number of demonstrations when
    /// there are fewer.
    pub gmm_k: usize,
    pub gmm_seed: u64,
    /// Regress the grasp's tool pose and solve IK for the joints (the default), or regress the
    /// joints directly (the paper's output); see [`crate::tool_space`].
    pub tool_space: bool,
    /// Let the readout read GSS's measured geometry of the target (the samples'
    /// [`Sample::geometry`]; see [`crate::argn::geometry`]) beside the network's features.
    pub geometry: bool,
    /// With `geometry` and the tool space, measure a side grasp's tool position from GSS's
    /// grasp anchor in each image ([`TargetSpace::Tool`]'s `anchored`), when every
    /// demonstration has one; otherwise in the world frame.
    pub anchored: bool,
    /// With `geometry` and the tool space, measure an overhead grasp's tool position (and its
    /// closing axis's bearing frame) from GSS's top of the target
    /// ([`crate::tool_space::LabelFrame::top`]), when every demonstration has one; otherwise
    /// in the world frame (the default).
    pub top_anchored: bool,
    /// The table whose edges the demonstrations' images were stabilised by (recorded in
    /// `skill.json`; pass the same to [`demo_samples`]).
    pub stabilize: Option<TableEdges>,
    /// A backbone to start ARGN from instead of fresh weights (pretrained on auxiliary
    /// targets, [`crate::argn::pretrain`]: the shipped one or a checkpoint folder); its
    /// architecture must be `argn`'s. ARGN only.
    pub init: Option<Backbone>,
}

impl Default for SkillTraining {
    fn default() -> Self {
        SkillTraining {
            method: Method::Argn,
            argn: ArgnConfig::default(),
            train: TrainConfig::default(),
            gmm_k: 6,
            gmm_seed: 0,
            tool_space: true,
            geometry: true,
            anchored: true,
            top_anchored: false,
            stabilize: Some(TableEdges::SIMULATED),
            init: None,
        }
    }
}

/// What regresses a skill's a_in: ARGN (the method, and the `mask-poly` readout of its
/// network), or one of the baseline networks.
pub enum Predictor {
    Argn(Argn),
    Baseline(Baseline),
}

impl Predictor {
    /// The joint target for an image and, for networks with the target channel, the GSS mask.
    /// `resized`, the image already resized, is used when it has ARGN's input size and was
    /// made from an image of this one's size. Baselines have no decay maps: theirs is empty.
    pub fn predict_with(
        &self,
        image: &image::RgbImage,
        resized: Option<&ResizedImage>,
        mask: Option<&image::GrayImage>,
        options: PredictOptions,
    ) -> Result<Prediction, ArgnError> {
        match self {
            Predictor::Argn(a) => {
                let fits = |r: &&ResizedImage| {
                    r.size() as usize == a.config().input_size
                        && r.source_size() == [image.width(), image.height()]
                };
                match resized.filter(fits) {
                    Some(r) => a.predict_resized(r, mask, options),
                    None => a.predict_with(image, mask, options),
                }
            }
            Predictor::Baseline(b) => {
                let start = std::time::Instant::now();
                let joints = b.predict(image, mask)?;
                let total = start.elapsed();
                Ok(Prediction {
                    joints,
                    decay_maps: vec![],
                    timings: Timings {
                        preprocess: Default::default(),
                        forward: total,
                        total,
                    },
                })
            }
        }
    }

    /// The ARGN network, when it is one.
    pub fn argn(&self) -> Option<&Argn> {
        match self {
            Predictor::Argn(a) => Some(a),
            Predictor::Baseline(_) => None,
        }
    }

    /// Whether the network takes the GSS target mask.
    pub fn target_channel(&self) -> bool {
        match self {
            Predictor::Argn(a) => a.config().target_channel,
            Predictor::Baseline(b) => b.config().target_channel,
        }
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        match self {
            Predictor::Argn(a) => a.parameter_count(),
            Predictor::Baseline(b) => b.parameter_count(),
        }
    }

    /// Writes the network's checkpoint files into `dir`.
    pub fn save(&self, dir: &Path) -> Result<(), ArgnError> {
        match self {
            Predictor::Argn(a) => a.save(dir),
            Predictor::Baseline(b) => b.save(dir),
        }
    }
}

/// One trained skill: network, mixture, metadata.
pub struct SkillModel {
    pub meta: SkillMeta,
    pub predictor: Predictor,
    pub gmm: Gmm,
    refiner: Refiner,
}

/// Demonstration points and mixture components in end-effector space (the TCP position of
/// each joint configuration, world frame): what the GMM views draw.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct GmmEeView {
    /// TCP position of every demonstration target.
    pub points: Vec<[f64; 3]>,
    /// Most likely component of every demonstration target.
    pub labels: Vec<usize>,
    pub components: Vec<EeComponent>,
}

/// One mixture component mapped to end-effector space.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EeComponent {
    /// TCP position at the component's mean configuration.
    pub centre: [f64; 3],
    /// `J Σ Jᵀ`: the joint covariance pushed through the positional Jacobian at the mean
    /// (first-order), m².
    pub covariance: [[f64; 3]; 3],
    pub weight: f64,
}

impl SkillModel {
    /// Builds a model from its parts, checking that they fit together.
    pub fn new(meta: SkillMeta, predictor: Predictor, gmm: Gmm) -> Result<Self, SkillError> {
        let here = PathBuf::from(meta.skill.as_str());
        if gmm.dim() != DOF {
            return Err(SkillError::Invalid {
                path: here.join(GMM_FILE),
                problem: format!(
                    "the mixture has dimension {}, the arm has {DOF} joints",
                    gmm.dim()
                ),
            });
        }
        if predictor.target_channel() != meta.target_channel {
            return Err(SkillError::Invalid {
                path: here.join(META_FILE),
                problem: "target_channel disagrees with the network's config.json".into(),
            });
        }
        let refiner = Refiner::new(&gmm, &Dims::All).map_err(|source| SkillError::Gmm {
            path: here.join(GMM_FILE),
            source,
        })?;
        if let Some(g) = meta.readout.as_ref().and_then(|r| r.geometry.as_ref()) {
            if !g.is_valid() {
                return Err(SkillError::Invalid {
                    path: here.join(META_FILE),
                    problem: format!(
                        "readout.geometry needs {} finite rows of 6",
                        argn::geometry::GEOMETRY_FEATURES
                    ),
                });
            }
        }
        let baseline = matches!(predictor, Predictor::Baseline(_));
        if baseline != meta.method.baseline().is_some() {
            return Err(SkillError::Invalid {
                path: here.join(META_FILE),
                problem: format!(
                    "method {} disagrees with the network's config.json",
                    meta.method
                ),
            });
        }
        Ok(SkillModel {
            meta,
            predictor,
            gmm,
            refiner,
        })
    }

    pub fn skill(&self) -> Skill {
        self.meta.skill
    }

    /// Loads a skill folder, checking every file (shapes, finiteness, dimensions).
    pub fn load(dir: &Path) -> Result<Self, SkillError> {
        if !dir.is_dir() {
            return Err(SkillError::Invalid {
                path: dir.to_path_buf(),
                problem: "not a skill folder (it does not exist or is not a directory)".into(),
            });
        }
        let meta_path = dir.join(META_FILE);
        let text = std::fs::read_to_string(&meta_path).map_err(|source| SkillError::Io {
            path: meta_path.clone(),
            source,
        })?;
        let meta = SkillMeta::from_json_str(&text, &meta_path)?;
        let argn_err = |source| SkillError::Argn {
            path: dir.to_path_buf(),
            source,
        };
        let predictor = match meta.method.baseline() {
            None => Predictor::Argn(Argn::load(dir).map_err(argn_err)?),
            Some(_) => Predictor::Baseline(Baseline::load(dir).map_err(argn_err)?),
        };
        let gmm_path = dir.join(GMM_FILE);
        let gmm = Gmm::load(&gmm_path).map_err(|source| SkillError::Gmm {
            path: gmm_path.clone(),
            source,
        })?;
        // `new` checks that the parts fit; its errors name the file inside `dir`.
        SkillModel::new(meta, predictor, gmm).map_err(|e| match e {
            SkillError::Invalid { path, problem } => SkillError::Invalid {
                path: dir.join(path.file_name().unwrap_or_default()),
                problem,
            },
            other => other,
        })
    }

    /// Writes the skill folder, replacing any folder already at `dir`.
    ///
    /// The files go to a temporary sibling folder first, which is then renamed into place: a
    /// process killed part-way leaves either the old folder or the new one, never a folder that
    /// loads half-written.
    pub fn save(&self, dir: &Path) -> Result<(), SkillError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| SkillError::Io { path, source }
        };
        let name = dir
            .file_name()
            .ok_or_else(|| SkillError::Invalid {
                path: dir.to_path_buf(),
                problem: "a skill folder needs a name".into(),
            })?
            .to_string_lossy()
            .into_owned();
        let parent = match dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        std::fs::create_dir_all(&parent).map_err(io(&parent))?;
        let pid = std::process::id();
        let tmp = parent.join(format!(".{name}.partial-{pid}"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
        }
        std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
        if let Err(e) = self.write_files(&tmp) {
            let _ = std::fs::remove_dir_all(&tmp);
            return Err(e);
        }
        let old = parent.join(format!(".{name}.old-{pid}"));
        let had_old = dir.exists();
        if had_old {
            std::fs::rename(dir, &old).map_err(io(dir))?;
        }
        if let Err(e) = std::fs::rename(&tmp, dir) {
            if had_old {
                let _ = std::fs::rename(&old, dir);
            }
            return Err(io(dir)(e));
        }
        if had_old {
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        Ok(())
    }

    /// Writes the skill's files into an existing folder `dir`.
    fn write_files(&self, dir: &Path) -> Result<(), SkillError> {
        self.predictor
            .save(dir)
            .map_err(|source| SkillError::Argn {
                path: dir.to_path_buf(),
                source,
            })?;
        let gmm_path = dir.join(GMM_FILE);
        self.gmm.save(&gmm_path).map_err(|source| SkillError::Gmm {
            path: gmm_path,
            source,
        })?;
        let meta_path = dir.join(META_FILE);
        let text = serde_json::to_string_pretty(&self.meta).map_err(|source| SkillError::Json {
            path: meta_path.clone(),
            source,
        })?;
        std::fs::write(&meta_path, text).map_err(|source| SkillError::Io {
            path: meta_path,
            source,
        })
    }

    /// a_in for an image (and, for networks with the target channel, the GSS mask; for a
    /// readout that reads it, GSS's measured target geometry): the network's output, in a
    /// tool-space skill turned into joints by IK on `robot`.
    pub fn predict(
        &self,
        robot: &Robot,
        image: &image::RgbImage,
        mask: Option<&image::GrayImage>,
        geometry: Option<&TargetGeometry>,
        options: PredictOptions,
    ) -> Result<Prediction, ArgnError> {
        self.predict_resized(robot, image, None, mask, geometry, options)
    }

    /// [`SkillModel::predict`] with the image also resized beforehand ([`ResizedImage`],
    /// used when it has the network's input size): the pipeline resizes it while GSS runs.
    pub fn predict_resized(
        &self,
        robot: &Robot,
        image: &image::RgbImage,
        resized: Option<&ResizedImage>,
        mask: Option<&image::GrayImage>,
        geometry: Option<&TargetGeometry>,
        options: PredictOptions,
    ) -> Result<Prediction, ArgnError> {
        let mut p = self.predictor.predict_with(image, resized, mask, options)?;
        if let Some(readout) = self.meta.readout.as_ref().and_then(|r| r.geometry.as_ref()) {
            let Some(g) = geometry else {
                return Err(ArgnError::Data(format!(
                    "the {} skill's readout reads the target's geometry (footprint centre, \
                     height, axis), and GSS measured none for this image",
                    self.meta.skill
                )));
            };
            let add = readout.contribution(g);
            for (q, a) in p.joints.0.iter_mut().zip(add) {
                *q += a;
            }
        }
        if self.meta.target_space != TargetSpace::Joints {
            let frame = geometry.map_or(LabelFrame::default(), TargetGeometry::label_frame);
            p.joints = self
                .meta
                .target_space
                .joints_at(robot, &p.joints.0, &frame)
                .map_err(|e| ArgnError::Data(e.to_string()))?;
        }
        Ok(p)
    }

    /// Mahalanobis refinement of `a_in` by this skill's mixture.
    pub fn refine(&self, a_in: &JointTarget, mode: RefineMode) -> Result<Refinement, SkillError> {
        self.refiner
            .refine(&a_in.0, mode)
            .map_err(|source| SkillError::Gmm {
                path: PathBuf::from(self.meta.skill.as_str()).join(GMM_FILE),
                source,
            })
    }

    /// The demonstrations and mixture components in end-effector space (see [`GmmEeView`]).
    pub fn ee_view(&self, robot: &Robot) -> GmmEeView {
        let points = self
            .meta
            .demo_targets
            .iter()
            .map(|q| robot.tcp(q).translation.vector.into())
            .collect();
        let labels = Data::from_joint_targets(&self.meta.demo_targets)
            .and_then(|d| self.gmm.predict(&d))
            .unwrap_or_default();
        let components = (0..self.gmm.k())
            .map(|c| {
                let mean = self.gmm.mean(c);
                let q = JointTarget(std::array::from_fn(|i| mean[i]));
                let (tcp, jac): (_, Matrix6<f64>) = robot.tcp_and_jacobian(&q);
                let jp: Matrix3x6<f64> = jac.fixed_rows::<3>(0).into_owned();
                let sigma = Matrix6::from_row_slice(self.gmm.covariance(c));
                let cov: Matrix3<f64> = jp * sigma * jp.transpose();
                EeComponent {
                    centre: tcp.translation.vector.into(),
                    covariance: std::array::from_fn(|r| std::array::from_fn(|k| cov[(r, k)])),
                    weight: self.gmm.weights()[c],
                }
            })
            .collect();
        GmmEeView {
            points,
            labels,
            components,
        }
    }
}

/// SHA-256 over the samples' images, masks and targets, in order (hex).
pub fn data_hash(samples: &[Sample]) -> String {
    let mut h = Sha256::new();
    for s in samples {
        h.update(s.image.width().to_le_bytes());
        h.update(s.image.height().to_le_bytes());
        h.update(s.image.as_raw());
        match &s.mask {
            Some(m) => {
                h.update([1u8]);
                h.update(m.as_raw());
            }
            None => h.update([0u8]),
        }
        for v in s.target.0 {
            h.update(v.to_le_bytes());
        }
    }
    h.finalize()
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect::<String>()
}

/// `samples` (anchored labels) without those over [`ANCHOR_OUTLIER_M`] from the median label
/// position (per coordinate); all of them when that would leave fewer than half.
fn without_anchor_outliers(samples: Vec<Sample>) -> Vec<Sample> {
    if samples.is_empty() {
        return samples;
    }
    let m: [f64; 3] = std::array::from_fn(|k| {
        let mut v: Vec<f64> = samples.iter().map(|s| s.target.0[k]).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    });
    let near = |s: &Sample| {
        let d: f64 = (0..3).map(|k| (s.target.0[k] - m[k]).powi(2)).sum();
        d.sqrt() <= ANCHOR_OUTLIER_M
    };
    if samples.iter().filter(|s| near(s)).count() * 2 < samples.len() {
        return samples;
    }
    samples.into_iter().filter(near).collect()
}

/// Trains ARGN on `samples` and fits the mixture on their joint targets.
pub fn train_skill(
    robot: &Robot,
    skill: Skill,
    samples: &[Sample],
    objects: &[String],
    sources: &[String],
    cfg: &SkillTraining,
) -> Result<SkillModel, SkillError> {
    let training = |problem: String| SkillError::Training { skill, problem };
    if samples.is_empty() {
        return Err(training("no demonstrations".into()));
    }
    let with_mask = samples.iter().filter(|s| s.mask.is_some()).count();
    if cfg.argn.target_channel && with_mask != samples.len() {
        return Err(training(format!(
            "the network takes a target mask but {} of {} demonstrations have none",
            samples.len() - with_mask,
            samples.len()
        )));
    }
    let started = std::time::Instant::now();
    let demo_targets: Vec<JointTarget> = samples.iter().map(|s| s.target).collect();
    // With GSS's geometry, a side grasp's rotation is labelled in the approach frame GSS
    // measured in each demonstration's image (see `TargetSpace::Tool`'s `turned`).
    // With an anchor in every one, its position is measured from GSS's grasp anchor.
    let frame_of = |s: &Sample| {
        s.geometry
            .map_or(LabelFrame::default(), |g| g.label_frame())
    };
    let target_space = if cfg.tool_space && cfg.geometry {
        let frames: Vec<LabelFrame> = samples.iter().map(frame_of).collect();
        // Side grasps may be measured from GSS's grasp anchor, overhead grasps from its top of
        // the target; each needs it in every demonstration.
        let overhead = matches!(
            TargetSpace::fit_tool(robot, &demo_targets),
            TargetSpace::Overhead { .. }
        );
        let anchored = if overhead {
            cfg.top_anchored && frames.iter().all(|f| f.top.is_some())
        } else {
            cfg.anchored && frames.iter().all(|f| f.anchor.is_some())
        };
        TargetSpace::fit_tool_framed(robot, &demo_targets, &frames, anchored)
            .map_err(|e| training(e.to_string()))?
    } else if cfg.tool_space {
        TargetSpace::fit_tool(robot, &demo_targets)
    } else {
        TargetSpace::Joints
    };
    let train_cfg = TrainConfig {
        readout: cfg.method.readout_mode(),
        world_xy_outputs: !matches!(
            target_space,
            TargetSpace::Joints
                | TargetSpace::Tool { anchored: true, .. }
                | TargetSpace::Overhead { anchored: true, .. }
        ),
        ..cfg.train.clone()
    };
    // The harness regresses six numbers per sample: here, the label in the skill's space.
    let mut labelled: Vec<Sample>;
    let mut anchor_outliers = 0;
    let train_on: &[Sample] = if target_space == TargetSpace::Joints && cfg.geometry {
        samples
    } else {
        labelled = samples
            .iter()
            .map(|s| {
                let label = target_space
                    .label_at(robot, &s.target, &frame_of(s))
                    .map_err(|e| training(e.to_string()))?;
                Ok(Sample {
                    target: JointTarget(label),
                    geometry: s.geometry.filter(|_| cfg.geometry),
                    ..s.clone()
                })
            })
            .collect::<Result<Vec<_>, SkillError>>()?;
        if matches!(target_space, TargetSpace::Tool { anchored: true, .. }) {
            let before = labelled.len();
            labelled = without_anchor_outliers(labelled);
            anchor_outliers = before - labelled.len();
        }
        &labelled
    };
    let (predictor, report) = match cfg.method.baseline() {
        None => match &cfg.init {
            None => argn::train(&cfg.argn, &train_cfg, train_on),
            Some(backbone) => {
                let init = backbone
                    .load()
                    .map_err(|e| training(format!("the initial weights {backbone}: {e}")))?;
                if init.config() != &cfg.argn {
                    return Err(training(format!(
                        "the initial weights {backbone} are of another architecture than the \
                         skill's (their config.json: {:?})",
                        init.config()
                    )));
                }
                argn::train_from(&init, &train_cfg, train_on)
            }
        }
        .map(|(a, r)| (Predictor::Argn(a), r)),
        Some(kind) => {
            // The same image size and input channels as ARGN's config.
            let bcfg = BaselineConfig {
                input_size: cfg.argn.input_size,
                target_channel: cfg.argn.target_channel,
                ..BaselineConfig::standard(kind)
            };
            baselines::train(&bcfg, &train_cfg, train_on).map(|(b, r)| (Predictor::Baseline(b), r))
        }
    }
    .map_err(|e| training(format!("{}: {e}", cfg.method)))?;
    let train_seconds = started.elapsed().as_secs_f64();
    let targets = demo_targets;
    let data = Data::from_joint_targets(&targets).map_err(|e| training(format!("GMM: {e}")))?;
    let k = cfg.gmm_k.clamp(1, targets.len());
    // A joint the expert never moves for this skill (e.g. the wrist roll of an overhead
    // grasp) is constant: keep it, with the regularisation as its variance.
    // The covariance floor is (0.03 rad)^2 rather than scikit-learn's 1e-6: with ~7
    // demonstrations per component, a joint that barely varies would otherwise get a variance
    // so small that any a_in is thousands of standard deviations away and refinement drags
    // every joint to the mean.
    let mut params = FitParams::new(k)
        .with_seed(cfg.gmm_seed)
        .with_reg_covar(GMM_REG_COVAR);
    params.allow_zero_variance = true;
    let gmm = Gmm::fit(&data, &params).map_err(|e| training(format!("GMM (K = {k}): {e}")))?;
    let meta = SkillMeta {
        format: FORMAT_VERSION,
        skill,
        rgmp_version: env!("CARGO_PKG_VERSION").to_string(),
        data_sha256: data_hash(samples),
        demos: samples.len(),
        anchor_outliers,
        objects: objects.to_vec(),
        sources: sources.to_vec(),
        target_channel: cfg.argn.target_channel,
        epochs: report.history.len(),
        best_epoch: report.best_epoch,
        val_mse: report.best_val_mse,
        mean_baseline_val_mse: report.mean_baseline_val_mse,
        train_samples: report.train_samples,
        val_samples: report.val_samples,
        train_seconds,
        history: report.history,
        demo_targets: targets,
        method: cfg.method,
        readout: report.readout,
        target_space,
        stabilize: cfg.stabilize,
        backbone: cfg
            .init
            .as_ref()
            .filter(|_| cfg.method.baseline().is_none())
            .map(ToString::to_string),
    };
    SkillModel::new(meta, predictor, gmm)
}

impl std::fmt::Debug for SkillModel {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SkillModel")
            .field("skill", &self.meta.skill)
            .field("demos", &self.meta.demos)
            .field("method", &self.meta.method)
            .field("parameters", &self.predictor.parameter_count())
            .field("gmm_k", &self.gmm.k())
            .finish()
    }
}

/// Training samples made from recorded demonstrations.
#[derive(Debug, Clone)]
pub struct DemoSamples {
    pub samples: Vec<Sample>,
    /// Distinct target objects, in order of first appearance.
    pub objects: Vec<String>,
    /// Episodes left out because GSS found no target mask in them, with the reason.
    pub skipped: Vec<String>,
}

/// Turns demonstrations into training samples. With `masks`, each sample gets the target mask
/// GSS finds for the episode's instruction, with the episode's depth when it was recorded (what
/// the pipeline will give the network at run time); an episode where GSS fails is skipped and
/// reported. With `stabilize`, each image (and its depth) is first warped to the nominal
/// camera's view by the table's edges, as the pipeline does at run time; an episode where the
/// edges are not found is skipped and reported.
pub fn demo_samples(
    episodes: &[crate::record::StoredEpisode],
    masks: Option<&Gss>,
    stabilize: Option<&TableEdges>,
) -> DemoSamples {
    let mut out = DemoSamples {
        samples: Vec::with_capacity(episodes.len()),
        objects: Vec::new(),
        skipped: Vec::new(),
    };
    for stored in episodes {
        let e = &stored.episode;
        // The calibration recorded with the episode (the nominal one for simulated
        // demonstrations).
        let camera = e
            .meta
            .provenance
            .camera
            .unwrap_or_else(|| Camera::head(e.rgb.width(), e.rgb.height()));
        let raw_depth = e.depth.as_ref().map(|d| d.as_raw().as_slice());
        let stabilized = match stabilize {
            None => None,
            Some(table) => match crate::calib::stabilize(&e.rgb, raw_depth, &camera, table) {
                Ok(s) => Some(s),
                Err(err) => {
                    out.skipped
                        .push(format!("episode {}: stabilising: {err}", stored.index));
                    continue;
                }
            },
        };
        let (rgb, depth) = match &stabilized {
            Some(s) => (&s.rgb, s.depth.as_deref()),
            None => (&e.rgb, raw_depth),
        };
        let (mask, geometry) = match masks {
            None => (None, None),
            Some(gss) => {
                // Its depth when it has one: the same GSS path, with the same depth use, as
                // the pipeline at run time.
                match gss.select_with_depth(&e.meta.instruction, rgb, &camera, depth) {
                    Ok(d) => (
                        Some(d.mask.to_image()),
                        argn::geometry::TargetGeometry::from_cues(&d.cues),
                    ),
                    Err(err) => {
                        out.skipped.push(format!("episode {}: {err}", stored.index));
                        continue;
                    }
                }
            }
        };
        if let Some(o) = &e.meta.object {
            if !out.objects.contains(o) {
                out.objects.push(o.clone());
            }
        }
        out.samples.push(Sample {
            image: rgb.clone(),
            mask,
            geometry,
            target: e.label,
        });
    }
    out
}

/// A folder of skill folders.
#[derive(Debug)]
pub struct SkillLibrary {
    root: PathBuf,
    models: BTreeMap<Skill, SkillModel>,
}

impl SkillLibrary {
    /// An in-memory library (e.g. straight after training).
    pub fn from_models(root: impl Into<PathBuf>, models: Vec<SkillModel>) -> Self {
        SkillLibrary {
            root: root.into(),
            models: models.into_iter().map(|m| (m.skill(), m)).collect(),
        }
    }

    /// The table whose edges the skills' training images were stabilised by, which the
    /// pipeline then stabilises each observation by (the first skill's that has one).
    pub fn stabilize(&self) -> Option<TableEdges> {
        self.models.values().find_map(|m| m.meta.stabilize)
    }

    /// Loads every skill folder under `root` (`side_grasp/`, `lift_up/`, `top_pinch/`); at
    /// least one must exist. A folder that exists but does not load is an error.
    pub fn load(root: &Path) -> Result<Self, SkillError> {
        if !root.is_dir() {
            return Err(SkillError::Invalid {
                path: root.to_path_buf(),
                problem: "skill library folder does not exist".into(),
            });
        }
        let mut models = BTreeMap::new();
        for skill in Skill::ALL {
            let dir = root.join(skill.as_str());
            if dir.exists() {
                let model = SkillModel::load(&dir)?;
                if model.skill() != skill {
                    return Err(SkillError::Invalid {
                        path: dir.join(META_FILE),
                        problem: format!(
                            "the folder is `{skill}` but the model is `{}`",
                            model.skill()
                        ),
                    });
                }
                models.insert(skill, model);
            }
        }
        if models.is_empty() {
            return Err(SkillError::Invalid {
                path: root.to_path_buf(),
                problem: format!(
                    "no skill folder in it (expected one of {})",
                    Skill::ALL.map(|s| s.as_str()).join(", ")
                ),
            });
        }
        Ok(SkillLibrary {
            root: root.to_path_buf(),
            models,
        })
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The trained skills, in order.
    pub fn skills(&self) -> impl Iterator<Item = Skill> + '_ {
        self.models.keys().copied()
    }

    /// How the library's skills predict a_in: the method they share, or an error naming the
    /// first skill trained by another.
    pub fn method(&self) -> Result<Method, SkillError> {
        let mut models = self.models.iter();
        let Some((_, first)) = models.next() else {
            return Ok(Method::default());
        };
        let method = first.meta.method;
        match models.find(|(_, m)| m.meta.method != method) {
            None => Ok(method),
            Some((skill, m)) => Err(SkillError::Invalid {
                path: self.root.join(skill.as_str()).join(META_FILE),
                problem: format!(
                    "trained by {}, but {} is trained by {method}: a library has one method",
                    m.meta.method, first.meta.skill
                ),
            }),
        }
    }

    /// The input size every ARGN skill's network shares, if they share one (what an
    /// observation is resized to before GSS has picked the skill).
    pub fn argn_input_size(&self) -> Option<usize> {
        let mut sizes = self
            .models
            .values()
            .filter_map(|m| m.predictor.argn())
            .map(|a| a.config().input_size);
        let first = sizes.next()?;
        sizes.all(|s| s == first).then_some(first)
    }

    /// The model of `skill`, or an error naming the library and what it has.
    pub fn get(&self, skill: Skill) -> Result<&SkillModel, SkillError> {
        self.models.get(&skill).ok_or_else(|| SkillError::Missing {
            root: self.root.clone(),
            skill,
            available: self.skills().map(|s| s.as_str().to_string()).collect(),
        })
    }

    /// Saves every skill under `root`.
    pub fn save(&self, root: &Path) -> Result<(), SkillError> {
        for (skill, model) in &self.models {
            model.save(&root.join(skill.as_str()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod save_tests {
    use super::*;
    use crate::argn::Preset;

    /// Anchored labels of three shapes stay; one whose anchor was on the palm goes, unless
    /// most would go with it.
    #[test]
    fn anchor_outliers_are_left_out_of_training() {
        let at = |p: [f64; 3]| Sample {
            image: image::RgbImage::new(1, 1),
            mask: None,
            geometry: None,
            target: JointTarget([p[0], p[1], p[2], 0.0, 0.0, 0.0]),
        };
        let labels = [
            [0.033, 0.0, 0.0],
            [0.033, 0.001, 0.0],
            [0.030, 0.0, 0.005],
            [0.032, -0.002, -0.012],
            [-0.044, 0.0, -0.012],
        ];
        let kept = without_anchor_outliers(labels.iter().map(|&p| at(p)).collect());
        assert_eq!(kept.len(), 4);
        assert!(kept.iter().all(|s| s.target.0[0] > 0.0));
        let scattered = [[0.0, 0.0, 0.0], [0.1, 0.0, 0.0], [0.2, 0.0, 0.0]];
        assert_eq!(
            without_anchor_outliers(scattered.iter().map(|&p| at(p)).collect()).len(),
            3
        );
    }

    fn tiny_model() -> SkillModel {
        let mut argn = ArgnConfig::preset(Preset::Tiny);
        argn.input_size = 32;
        let samples: Vec<Sample> = (0..8)
            .map(|i| Sample {
                image: image::RgbImage::from_pixel(40, 30, image::Rgb([30 * i as u8, 90, 200])),
                mask: None,
                geometry: None,
                target: JointTarget([0.1 * i as f64, 0.2, -0.1 * i as f64, 0.0, 1.0, 0.0]),
            })
            .collect();
        let training = SkillTraining {
            method: Method::Argn,
            argn,
            train: TrainConfig {
                epochs: 1,
                batch_size: 4,
                progress: false,
                ..Default::default()
            },
            gmm_k: 2,
            gmm_seed: 0,
            tool_space: true,
            geometry: true,
            anchored: true,
            top_anchored: false,
            stabilize: None,
            init: None,
        };
        train_skill(
            &Robot::default_arm().unwrap(),
            Skill::LiftUp,
            &samples,
            &[],
            &[],
            &training,
        )
        .unwrap()
    }

    /// The label is a function of where the target stands, which the (uniform) images do not
    /// show: the readout must take it from GSS's geometry, keep its weights in `skill.json`,
    /// and the prediction must add them; a skill trained without geometry cannot fit it.
    #[test]
    fn the_readout_reads_gss_geometry_and_the_saved_skill_adds_it() {
        let geometry = |i: usize| {
            let (x, y) = (
                0.3 + 0.01 * (i * 7 % 20) as f64,
                -0.2 + 0.02 * (i * 3 % 20) as f64,
            );
            TargetGeometry::from_parts([x, y], 0.12, Some([0.0, 0.0]))
        };
        let samples: Vec<Sample> = (0..30)
            .map(|i| {
                let g = geometry(i);
                Sample {
                    image: image::RgbImage::from_pixel(40, 30, image::Rgb([90, 120, 150])),
                    mask: None,
                    geometry: Some(g),
                    target: JointTarget([
                        g.features[0],
                        g.features[1],
                        0.5 * g.features[0] - g.features[1],
                        0.0,
                        1.0,
                        0.0,
                    ]),
                }
            })
            .collect();
        let mut argn = ArgnConfig::preset(Preset::Tiny);
        argn.input_size = 32;
        argn.head = crate::argn::Head::Keypoints;
        let training = |geometry: bool| SkillTraining {
            method: Method::Argn,
            argn: argn.clone(),
            train: TrainConfig {
                epochs: 2,
                batch_size: 4,
                progress: false,
                ..Default::default()
            },
            gmm_k: 2,
            gmm_seed: 0,
            tool_space: false,
            geometry,
            anchored: true,
            top_anchored: false,
            stabilize: None,
            init: None,
        };
        let robot = Robot::default_arm().unwrap();
        let with = train_skill(&robot, Skill::LiftUp, &samples, &[], &[], &training(true)).unwrap();
        let fit = with.meta.readout.clone().expect("refit");
        assert!(
            fit.geometry.is_some() && fit.per_output.len() == DOF,
            "{fit:?}"
        );
        let dir = tempfile::tempdir().unwrap();
        with.save(dir.path()).unwrap();
        let back = SkillModel::load(dir.path()).unwrap();
        let g = geometry(31);
        let predict = |m: &SkillModel, g: Option<&TargetGeometry>| {
            m.predict(
                &robot,
                &samples[0].image,
                None,
                g,
                PredictOptions::default(),
            )
        };
        let p = predict(&back, Some(&g)).unwrap();
        let want = [
            g.features[0],
            g.features[1],
            0.5 * g.features[0] - g.features[1],
        ];
        for j in 0..3 {
            assert!(
                (p.joints.0[j] - want[j]).abs() < 5e-3,
                "{:?} vs {want:?}",
                p.joints
            );
        }
        // It needs the geometry it was fitted on.
        let err = predict(&back, None).unwrap_err().to_string();
        assert!(err.contains("geometry"), "{err}");
        // Without it, the same images cannot tell the samples apart.
        let without =
            train_skill(&robot, Skill::LiftUp, &samples, &[], &[], &training(false)).unwrap();
        let p = predict(&without, Some(&g)).unwrap();
        assert!(
            (p.joints.0[1] - want[1]).abs() > 0.02,
            "{:?} vs {want:?}",
            p.joints
        );
    }

    #[test]
    fn saving_replaces_the_folder_whole_and_leaves_no_temporary_folder() {
        let model = tiny_model();
        let root = tempfile::tempdir().unwrap();
        let dir = root.path().join("lift_up");
        model.save(&dir).unwrap();
        std::fs::write(dir.join("stale.txt"), "from an older run").unwrap();
        // What a killed save leaves behind must not confuse the next load or save.
        std::fs::create_dir(root.path().join(".lift_up.partial-1")).unwrap();
        model.save(&dir).unwrap();
        assert!(
            !dir.join("stale.txt").exists(),
            "the old folder was replaced"
        );
        let names: Vec<String> = std::fs::read_dir(root.path())
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        let mut names = names;
        names.sort();
        assert_eq!(names, vec![".lift_up.partial-1", "lift_up"]);
        let library = SkillLibrary::load(root.path()).unwrap();
        assert_eq!(library.skills().collect::<Vec<_>>(), vec![Skill::LiftUp]);
    }
}
