//! [`Argn`], a trained (or fresh) network with its normalisation, and inference:
//! [`Argn::predict`] → [`Prediction`] with the joint target, the decay maps and timings.

use super::data::{check_mask, Normalization, ResizedImage};
use super::model::{Builder, Network};
use super::{ArgnConfig, ArgnError};
use crate::types::{JointTarget, DOF};
use candle::{DType, Device, Tensor};
use image::{GrayImage, RgbImage};
use std::time::{Duration, Instant};

/// An ARGN network ready for inference, training or saving.
pub struct Argn {
    pub(crate) net: Network,
    pub(crate) norm: Normalization,
}

/// What to compute besides the joint target.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PredictOptions {
    /// Keep the decay maps of every channel, not only their mean.
    pub per_channel_decay: bool,
}

/// The adaptive decay `W` (Eq. 2) of one stage, averaged over the stage's blocks: how fast
/// each token lets the spatial memory fade (values in (0, 1); small = long memory).
#[derive(Debug, Clone, PartialEq)]
pub struct DecayMap {
    /// Stage number, 1 to 3.
    pub stage: usize,
    pub height: usize,
    pub width: usize,
    pub channels: usize,
    /// Mean over channels, row-major `height × width`.
    pub mean: Vec<f32>,
    /// Per channel, `channels × height × width`, when asked for.
    pub per_channel: Option<Vec<f32>>,
}

/// Wall-clock time of the steps of one prediction.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Timings {
    /// Resizing and normalising the image.
    pub preprocess: Duration,
    /// The network's forward pass.
    pub forward: Duration,
    /// Everything, including reading out the results.
    pub total: Duration,
}

/// One ARGN inference.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// The regressed joint target a_in (radians).
    pub joints: JointTarget,
    /// One map per stage that has spatial mixing (empty when `smb` is off).
    pub decay_maps: Vec<DecayMap>,
    pub timings: Timings,
}

impl Argn {
    /// A freshly initialised f32 network (PyTorch-style init from `seed`).
    ///
    /// ```
    /// use rgmp::argn::{Argn, ArgnConfig, Normalization, Preset};
    /// let mut cfg = ArgnConfig::preset(Preset::Tiny);
    /// cfg.input_size = 32;
    /// let argn = Argn::new(&cfg, Normalization::default(), 0).unwrap();
    /// let image = image::RgbImage::new(64, 48);
    /// let p = argn.predict(&image).unwrap();
    /// assert!(p.joints.is_finite());
    /// assert_eq!(p.decay_maps.len(), 3);
    /// assert_eq!((p.decay_maps[0].height, p.decay_maps[0].width), (8, 8));
    /// ```
    pub fn new(config: &ArgnConfig, norm: Normalization, seed: u64) -> Result<Self, ArgnError> {
        Self::with_dtype(config, norm, seed, DType::F32)
    }

    /// As [`Argn::new`] with a chosen float dtype (f32 or f64).
    pub fn with_dtype(
        config: &ArgnConfig,
        norm: Normalization,
        seed: u64,
        dtype: DType,
    ) -> Result<Self, ArgnError> {
        norm.validate()?;
        let net = Network::build(config, Builder::init(seed, dtype))?;
        Ok(Argn { net, norm })
    }

    pub fn config(&self) -> &ArgnConfig {
        self.net.config()
    }

    pub fn normalization(&self) -> &Normalization {
        &self.norm
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.net.parameter_count()
    }

    /// The network's forward pass on a normalised `(B, Cin, S, S)` batch of the network's
    /// dtype: standardised joint targets `(B, 6)`. `train` uses (and updates) BatchNorm batch
    /// statistics. For custom loops and benchmarks; [`Argn::predict`] does the preprocessing.
    pub fn forward(&self, input: &Tensor, train: bool) -> Result<Tensor, ArgnError> {
        Ok(self.net.forward(input, train)?.joints)
    }

    /// The trainable parameters (for an optimiser in a custom loop).
    pub fn trainable_vars(&self) -> Vec<candle::Var> {
        self.net.params.iter().map(|(_, v)| v.clone()).collect()
    }

    /// Predicts from an RGB image of any size (RGB-only configs).
    pub fn predict(&self, image: &RgbImage) -> Result<Prediction, ArgnError> {
        self.predict_with(image, None, PredictOptions::default())
    }

    /// Predicts from an image and, for `target_channel` configs, the target mask.
    pub fn predict_with(
        &self,
        image: &RgbImage,
        mask: Option<&GrayImage>,
        options: PredictOptions,
    ) -> Result<Prediction, ArgnError> {
        let start = Instant::now();
        check_mask(self.config().target_channel, mask.is_some())?;
        let resized = ResizedImage::new(image, self.config().input_size as u32)?;
        self.predict_from(start, &resized, mask, options)
    }

    /// Predicts from an image resized beforehand to this network's input size and, for
    /// `target_channel` configs, the target mask of the image it was made from. The timings'
    /// `preprocess` is then the mask's plane and the normalisation only.
    pub fn predict_resized(
        &self,
        resized: &ResizedImage,
        mask: Option<&GrayImage>,
        options: PredictOptions,
    ) -> Result<Prediction, ArgnError> {
        let s = self.config().input_size;
        if resized.size() as usize != s {
            return Err(ArgnError::Data(format!(
                "the image was resized to {0}×{0}, the network takes {s}×{s}",
                resized.size()
            )));
        }
        self.predict_from(Instant::now(), resized, mask, options)
    }

    fn predict_from(
        &self,
        start: Instant,
        resized: &ResizedImage,
        mask: Option<&GrayImage>,
        options: PredictOptions,
    ) -> Result<Prediction, ArgnError> {
        let cfg = self.config();
        check_mask(cfg.target_channel, mask.is_some())?;
        let s = cfg.input_size;
        let mut planes = resized.planes(mask)?;
        self.norm.apply(&mut planes, s * s);
        let input = Tensor::from_vec(planes, (1, cfg.input_channels(), s, s), &Device::Cpu)?
            .to_dtype(self.net.dtype())?;
        let preprocess = start.elapsed();
        let out = self.net.forward(&input, false)?;
        let joints = out
            .joints
            .to_dtype(DType::F64)?
            .flatten_all()?
            .to_vec1::<f64>()?;
        let forward = start.elapsed() - preprocess;
        let z: [f64; DOF] = joints
            .try_into()
            .map_err(|_| ArgnError::Data("network output is not 6 values".into()))?;
        let mut decay_maps = vec![];
        for (i, maps) in out.decays.iter().enumerate() {
            if maps.is_empty() {
                continue;
            }
            // (1, C, H, W) per block → mean over blocks → (C, H, W).
            let stacked = Tensor::stack(maps, 0)?
                .mean(0)?
                .squeeze(0)?
                .to_dtype(DType::F32)?;
            let (c, h, w) = stacked.dims3()?;
            let mean = stacked.mean(0)?.flatten_all()?.to_vec1::<f32>()?;
            let per_channel = if options.per_channel_decay {
                Some(stacked.flatten_all()?.to_vec1::<f32>()?)
            } else {
                None
            };
            decay_maps.push(DecayMap {
                stage: i + 1,
                height: h,
                width: w,
                channels: c,
                mean,
                per_channel,
            });
        }
        Ok(Prediction {
            joints: self.norm.destandardize(&z),
            decay_maps,
            timings: Timings {
                preprocess,
                forward,
                total: start.elapsed(),
            },
        })
    }
}
