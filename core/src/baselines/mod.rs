//! The baselines the paper compares RGMP with, trained in the same harness as ARGN (the same
//! split, preprocessing, normalisation, augmentation, schedule and early stopping:
//! [`crate::argn::train`]) and saved the same way (`model.safetensors`, `config.json`,
//! `normalization.json`):
//!
//! - [`cnn`]: a ResNet-18-style regressor (the paper's ResNet-50 row, scaled to 128² and a CPU);
//! - [`vit`]: a small ViT regressor (the paper's Transformer row);
//! - [`diffusion`]: a Diffusion Policy-style conditional denoiser over the joint target: a
//!   GroupNorm CNN encoder with a spatial softmax, ε-prediction trained as DDPM, sampled with
//!   DDIM in [`DEFAULT_SAMPLE_STEPS`] steps.
//!
//! The `mask-poly` baseline lives with ARGN ([`crate::argn::ReadoutMode::MaskPoly`]): it is a
//! readout of the same network. Errors are [`ArgnError`]s: the networks share its layers,
//! checkpoints and training.
//!
//! ```
//! use rgmp::argn::{Sample, TrainConfig};
//! use rgmp::baselines::{train, BaselineConfig, BaselineKind};
//! use rgmp::JointTarget;
//! let data: Vec<Sample> = (0..6)
//!     .map(|i| Sample {
//!         image: image::RgbImage::from_pixel(40, 40, image::Rgb([40 * i as u8, 90, 200])),
//!         mask: None,
//!         geometry: None,
//!         target: JointTarget([0.1 * i as f64; 6]),
//!     })
//!     .collect();
//! let cfg = BaselineConfig::tiny(BaselineKind::Cnn);
//! let tc = TrainConfig { epochs: 1, batch_size: 2, progress: false, ..Default::default() };
//! let (model, report) = train(&cfg, &tc, &data).unwrap();
//! assert_eq!(report.history.len(), 1);
//! assert!(model.predict(&data[0].image, None).unwrap().is_finite());
//! ```

pub mod cnn;
pub mod diffusion;
pub mod vit;

use crate::argn::checkpoint::{
    read_tensors, write_folder, CONFIG_FILE, MODEL_FILE, NORMALIZATION_FILE,
};
use crate::argn::data::{check_mask, to_planes};
use crate::argn::model::{Builder, NamedVars};
use crate::argn::train::{check_common, fit, split_and_prepare, Trainable};
use crate::argn::{ArgnError, Normalization, Sample, TrainConfig, TrainReport};
use crate::types::{JointTarget, DOF};
use candle::{DType, Device, Tensor, Var};
use image::{GrayImage, RgbImage};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;
use std::str::FromStr;

/// DDIM steps of the diffusion baseline at inference (Diffusion Policy samples with 10–16).
pub const DEFAULT_SAMPLE_STEPS: usize = 10;

/// Which baseline network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaselineKind {
    /// ResNet-18-style CNN regressor.
    Cnn,
    /// ViT regressor.
    Transformer,
    /// Diffusion Policy-style denoiser.
    Diffusion,
}

impl BaselineKind {
    /// Every baseline, in a fixed order.
    pub const ALL: [BaselineKind; 3] = [
        BaselineKind::Cnn,
        BaselineKind::Transformer,
        BaselineKind::Diffusion,
    ];

    /// The name used by `--method` and in files.
    pub fn as_str(self) -> &'static str {
        match self {
            BaselineKind::Cnn => "cnn",
            BaselineKind::Transformer => "transformer",
            BaselineKind::Diffusion => "diffusion",
        }
    }
}

impl fmt::Display for BaselineKind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for BaselineKind {
    type Err = ArgnError;
    fn from_str(s: &str) -> Result<Self, ArgnError> {
        BaselineKind::ALL
            .into_iter()
            .find(|k| k.as_str() == s)
            .ok_or_else(|| ArgnError::Config {
                field: "kind".into(),
                problem: format!("unknown baseline {s:?} (expected cnn, transformer or diffusion)"),
            })
    }
}

/// The architecture of one baseline network, saved as `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaselineConfig {
    pub kind: BaselineKind,
    /// Side S of the square input; images are resized to S×S. A multiple of 32.
    pub input_size: usize,
    /// The base width: the CNNs' first stage channels (doubling per stage), the ViT's token
    /// dimension. A positive multiple of 8.
    pub width: usize,
    /// A fourth input channel with the GSS target mask.
    pub target_channel: bool,
    /// DDIM steps at inference (diffusion only; ignored by the regressors).
    pub sample_steps: usize,
}

impl BaselineConfig {
    /// The configuration the paper's tables use: 128² input, RGB and the target mask (as
    /// ARGN's shipped skills), base width 16 for the CNNs and 96 for the ViT.
    pub fn standard(kind: BaselineKind) -> Self {
        BaselineConfig {
            kind,
            input_size: 128,
            width: match kind {
                BaselineKind::Transformer => 96,
                _ => 16,
            },
            target_channel: true,
            sample_steps: DEFAULT_SAMPLE_STEPS,
        }
    }

    /// A small RGB-only network on 32² input, for tests and examples.
    pub fn tiny(kind: BaselineKind) -> Self {
        BaselineConfig {
            kind,
            input_size: 32,
            width: match kind {
                BaselineKind::Transformer => 32,
                _ => 8,
            },
            target_channel: false,
            sample_steps: DEFAULT_SAMPLE_STEPS,
        }
    }

    /// Number of input channels (3, or 4 with the target mask).
    pub fn input_channels(&self) -> usize {
        3 + usize::from(self.target_channel)
    }

    /// Checks the sizes fit together; names the offending field.
    pub fn validate(&self) -> Result<(), ArgnError> {
        let bad = |field: &str, problem: String| {
            Err(ArgnError::Config {
                field: field.into(),
                problem,
            })
        };
        if self.input_size < 32 || !self.input_size.is_multiple_of(32) {
            return bad(
                "input_size",
                format!("{} must be a multiple of 32", self.input_size),
            );
        }
        if self.width == 0 || !self.width.is_multiple_of(8) {
            return bad(
                "width",
                format!("{} is not a positive multiple of 8", self.width),
            );
        }
        if self.kind == BaselineKind::Diffusion
            && !(1..=diffusion::TRAIN_STEPS).contains(&self.sample_steps)
        {
            return bad(
                "sample_steps",
                format!(
                    "{} must be between 1 and {}",
                    self.sample_steps,
                    diffusion::TRAIN_STEPS
                ),
            );
        }
        Ok(())
    }

    /// Reads and validates a `config.json`.
    pub fn from_json_file(path: &Path) -> Result<Self, ArgnError> {
        let text = std::fs::read_to_string(path).map_err(|source| ArgnError::Io {
            path: path.to_owned(),
            source,
        })?;
        let cfg: BaselineConfig =
            serde_json::from_str(&text).map_err(|source| ArgnError::Json {
                path: path.to_owned(),
                source,
            })?;
        cfg.validate()?;
        Ok(cfg)
    }
}

/// The network of one baseline.
enum Net {
    Cnn(cnn::ResNet),
    Transformer(vit::Vit),
    Diffusion(diffusion::Policy),
}

/// A baseline network with its normalisation: ready to train, predict or save.
pub struct Baseline {
    cfg: BaselineConfig,
    net: Net,
    norm: Normalization,
    params: NamedVars,
    buffers: NamedVars,
}

impl Baseline {
    /// A freshly initialised f32 network.
    pub fn new(cfg: &BaselineConfig, norm: Normalization, seed: u64) -> Result<Self, ArgnError> {
        Self::build(cfg, norm, Builder::init(seed, DType::F32))
    }

    fn build(cfg: &BaselineConfig, norm: Normalization, mut b: Builder) -> Result<Self, ArgnError> {
        cfg.validate()?;
        norm.validate()?;
        let c = cfg.input_channels();
        let net = match cfg.kind {
            BaselineKind::Cnn => Net::Cnn(cnn::ResNet::new(&mut b, c, cfg.width, DOF)?),
            BaselineKind::Transformer => {
                Net::Transformer(vit::Vit::new(&mut b, c, cfg.input_size, cfg.width, DOF)?)
            }
            BaselineKind::Diffusion => Net::Diffusion(diffusion::Policy::new(
                &mut b,
                c,
                cfg.width,
                DOF,
                cfg.sample_steps,
            )?),
        };
        let (params, buffers) = b.finish()?;
        Ok(Baseline {
            cfg: cfg.clone(),
            net,
            norm,
            params,
            buffers,
        })
    }

    pub fn config(&self) -> &BaselineConfig {
        &self.cfg
    }

    pub fn normalization(&self) -> &Normalization {
        &self.norm
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.params.iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// Standardised joint targets `(B, 6)` of a normalised `(B, C, S, S)` batch, inference mode
    /// (the diffusion baseline samples from fixed noise, so the answer is deterministic).
    pub fn forward(&self, x: &Tensor) -> Result<Tensor, ArgnError> {
        Ok(self.infer(x)?)
    }

    /// The joint target for an image (and, with the target channel, its GSS mask).
    pub fn predict(
        &self,
        image: &RgbImage,
        mask: Option<&GrayImage>,
    ) -> Result<JointTarget, ArgnError> {
        let s = self.cfg.input_size;
        check_mask(self.cfg.target_channel, mask.is_some())?;
        let mut planes = to_planes(image, mask, s as u32)?;
        self.norm.apply(&mut planes, s * s);
        let x = Tensor::from_vec(planes, (1, self.cfg.input_channels(), s, s), &Device::Cpu)?
            .to_dtype(self.dtype())?;
        let z = self
            .infer(&x)?
            .to_dtype(DType::F64)?
            .flatten_all()?
            .to_vec1::<f64>()?;
        let z: [f64; DOF] = z
            .try_into()
            .map_err(|_| ArgnError::Data("network output is not 6 values".into()))?;
        Ok(self.norm.destandardize(&z))
    }

    /// The trainable parameters (for an optimiser in a custom loop or a benchmark).
    pub fn trainable_vars(&self) -> Vec<Var> {
        self.vars()
    }

    /// The training loss of a normalised batch `x` `(B, C, S, S)` against standardised targets
    /// `y` `(B, 6)`, as the harness computes it (the diffusion baseline draws its steps and
    /// noise from `seed`). For custom loops and benchmarks; [`train`] is the harness.
    pub fn loss(&self, x: &Tensor, y: &Tensor, seed: u64) -> Result<Tensor, ArgnError> {
        let mut rng: ChaCha8Rng = rand::SeedableRng::seed_from_u64(seed);
        Ok(self.train_loss(x, y, &mut rng)?)
    }

    /// Writes the checkpoint folder `dir` (created if needed).
    pub fn save(&self, dir: &Path) -> Result<(), ArgnError> {
        let tensors = self
            .params
            .iter()
            .chain(&self.buffers)
            .map(|(n, v)| (n.as_str(), v.as_tensor()));
        write_folder(dir, &self.cfg, &self.norm, tensors)
    }

    /// Reads and checks the checkpoint folder `dir`: every tensor present, of the right shape
    /// and dtype, finite, and none left over.
    pub fn load(dir: &Path) -> Result<Self, ArgnError> {
        let cfg = BaselineConfig::from_json_file(&dir.join(CONFIG_FILE))?;
        let norm = Normalization::from_json_file(&dir.join(NORMALIZATION_FILE))?;
        let path = dir.join(MODEL_FILE);
        let bytes = std::fs::read(&path).map_err(|source| ArgnError::Io {
            path: path.clone(),
            source,
        })?;
        let (tensors, dtype) = read_tensors(&bytes, &path)?;
        Self::build(&cfg, norm, Builder::load(&path, tensors, dtype))
    }
}

impl Trainable for Baseline {
    fn label(&self) -> &'static str {
        match self.cfg.kind {
            BaselineKind::Cnn => "cnn",
            BaselineKind::Transformer => "transformer",
            BaselineKind::Diffusion => "diffusion",
        }
    }
    fn input_size(&self) -> usize {
        self.cfg.input_size
    }
    fn input_channels(&self) -> usize {
        self.cfg.input_channels()
    }
    fn dtype(&self) -> DType {
        self.params
            .first()
            .map_or(DType::F32, |(_, v)| v.as_tensor().dtype())
    }
    fn normalization(&self) -> &Normalization {
        &self.norm
    }
    fn vars(&self) -> Vec<Var> {
        self.params.iter().map(|(_, v)| v.clone()).collect()
    }
    fn train_loss(&self, x: &Tensor, y: &Tensor, rng: &mut ChaCha8Rng) -> candle::Result<Tensor> {
        match &self.net {
            Net::Cnn(n) => (n.forward(x, true)? - y)?.sqr()?.mean_all(),
            Net::Transformer(n) => (n.forward(x)? - y)?.sqr()?.mean_all(),
            Net::Diffusion(n) => n.loss(x, y, rng),
        }
    }
    fn infer(&self, x: &Tensor) -> candle::Result<Tensor> {
        match &self.net {
            Net::Cnn(n) => n.forward(x, false),
            Net::Transformer(n) => n.forward(x),
            Net::Diffusion(n) => n.sample(x),
        }
    }
    fn snapshot(&self) -> candle::Result<Vec<Tensor>> {
        self.params
            .iter()
            .chain(&self.buffers)
            .map(|(_, v)| v.as_tensor().copy())
            .collect()
    }
    fn restore(&self, values: &[Tensor]) -> candle::Result<()> {
        for ((_, v), t) in self.params.iter().chain(&self.buffers).zip(values) {
            v.set(t)?;
        }
        Ok(())
    }
}

/// Trains a new baseline of `cfg` on `data` in ARGN's harness; returns it with the best
/// validation weights and the same report ARGN gives (no readout refit).
pub fn train(
    cfg: &BaselineConfig,
    tc: &TrainConfig,
    data: &[Sample],
) -> Result<(Baseline, TrainReport), ArgnError> {
    // As ARGN's training: its parallel operations start from a worker ([`crate::parallel`]).
    crate::parallel::on_worker(|| train_on_worker(cfg, tc, data))
}

fn train_on_worker(
    cfg: &BaselineConfig,
    tc: &TrainConfig,
    data: &[Sample],
) -> Result<(Baseline, TrainReport), ArgnError> {
    cfg.validate()?;
    check_common(tc, data, cfg.target_channel)?;
    let (train_set, val_set, norm) = split_and_prepare(tc, data, cfg.input_size)?;
    let model = Baseline::new(cfg, norm, tc.seed)?;
    let fitted = fit(&model, tc, tc.epochs, &train_set, &val_set)?;
    let report = TrainReport {
        history: fitted.history,
        best_epoch: fitted.best_epoch,
        best_val_mse: fitted.best_score.filter(|_| !val_set.planes.is_empty()),
        mean_baseline_val_mse: fitted.mean_baseline_val_mse,
        train_samples: train_set.planes.len(),
        val_samples: val_set.planes.len(),
        stopped_early: fitted.stopped_early,
        readout: None,
    };
    Ok((model, report))
}

/// Shared pieces of the baseline networks.
pub(crate) mod layers {
    use crate::argn::model::{Builder, Init, Linear};
    use crate::argn::ArgnError;
    use candle::{Tensor, Var, D};

    /// A linear layer over the last dimension of a tensor of any rank.
    pub(crate) fn linear_nd(l: &Linear, x: &Tensor) -> candle::Result<Tensor> {
        let dims = x.dims().to_vec();
        let last = *dims.last().expect("a tensor of rank ≥ 1");
        let rows: usize = dims[..dims.len() - 1].iter().product();
        let y = l.forward(&x.reshape((rows, last))?)?;
        let mut out = dims;
        *out.last_mut().expect("rank ≥ 1") = y.dim(1)?;
        y.reshape(out)
    }

    /// LayerNorm over the last dimension, from tensor ops (so autodiff handles it).
    pub(crate) struct TokenNorm {
        gamma: Var,
        beta: Var,
    }

    impl TokenNorm {
        pub(crate) fn new(b: &mut Builder, name: &str, d: usize) -> Result<Self, ArgnError> {
            Ok(TokenNorm {
                gamma: b.param(&format!("{name}.weight"), &[d], Init::Const(1.0))?,
                beta: b.param(&format!("{name}.bias"), &[d], Init::Const(0.0))?,
            })
        }

        pub(crate) fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
            let mean = x.mean_keepdim(D::Minus1)?;
            let xc = x.broadcast_sub(&mean)?;
            let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
            let xn = xc.broadcast_div(&(var + 1e-5)?.sqrt()?)?;
            xn.broadcast_mul(&self.gamma)?.broadcast_add(&self.beta)
        }
    }

    /// GroupNorm over `(B, C, H, W)` maps (Diffusion Policy replaces BatchNorm with it).
    pub(crate) struct GroupNorm {
        groups: usize,
        gamma: Var,
        beta: Var,
    }

    impl GroupNorm {
        pub(crate) fn new(
            b: &mut Builder,
            name: &str,
            c: usize,
            groups: usize,
        ) -> Result<Self, ArgnError> {
            Ok(GroupNorm {
                groups: groups.min(c).max(1),
                gamma: b.param(&format!("{name}.weight"), &[c], Init::Const(1.0))?,
                beta: b.param(&format!("{name}.bias"), &[c], Init::Const(0.0))?,
            })
        }

        pub(crate) fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
            let (b, c, h, w) = x.dims4()?;
            let g = self.groups;
            let xg = x.reshape((b, g, (c / g) * h * w))?;
            let mean = xg.mean_keepdim(D::Minus1)?;
            let xc = xg.broadcast_sub(&mean)?;
            let var = xc.sqr()?.mean_keepdim(D::Minus1)?;
            let xn = xc
                .broadcast_div(&(var + 1e-5)?.sqrt()?)?
                .reshape((b, c, h, w))?;
            xn.broadcast_mul(&self.gamma.reshape((1, c, 1, 1))?)?
                .broadcast_add(&self.beta.reshape((1, c, 1, 1))?)
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::argn::Augment;

    /// Images whose label is a smooth function of where a bright square is.
    pub(crate) fn squares(n: usize) -> Vec<Sample> {
        (0..n)
            .map(|i| {
                let (x0, y0) = ((i * 7) % 26, (i * 11) % 26);
                let image = RgbImage::from_fn(40, 40, |x, y| {
                    let inside = (x0..x0 + 12).contains(&(x as usize))
                        && (y0..y0 + 12).contains(&(y as usize));
                    if inside {
                        image::Rgb([230, 200, 40])
                    } else {
                        image::Rgb([40, 60, 90])
                    }
                });
                let (u, v) = (x0 as f64 / 26.0, y0 as f64 / 26.0);
                Sample {
                    image,
                    mask: None,
                    geometry: None,
                    target: JointTarget([u, v, u + v, u - v, 0.5 * u, -v]),
                }
            })
            .collect()
    }

    #[test]
    fn every_baseline_has_six_outputs_and_gradients_for_every_parameter() {
        for kind in BaselineKind::ALL {
            let cfg = BaselineConfig::tiny(kind);
            let model = Baseline::new(&cfg, Normalization::default(), 2).unwrap();
            let x = Tensor::randn(0f32, 1.0, (3, 3, 32, 32), &Device::Cpu).unwrap();
            assert_eq!(model.forward(&x).unwrap().dims(), &[3, DOF], "{kind}");
            let y = Tensor::randn(0f32, 1.0, (3, DOF), &Device::Cpu).unwrap();
            let mut rng = rand::SeedableRng::seed_from_u64(1);
            let loss = model.train_loss(&x, &y, &mut rng).unwrap();
            let grads = loss.backward().unwrap();
            for (name, var) in &model.params {
                let g = grads
                    .get(var)
                    .unwrap_or_else(|| panic!("{kind}: no gradient for {name}"));
                let norm = g
                    .sqr()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                assert!(
                    norm > 0.0 && norm.is_finite(),
                    "{kind}: {name}: |g|² = {norm}"
                );
            }
        }
    }

    #[test]
    fn every_baseline_learns_a_simple_regression() {
        let data = squares(64);
        for kind in BaselineKind::ALL {
            let tc = TrainConfig {
                epochs: 60,
                batch_size: 8,
                learning_rate: 1e-3,
                patience: 60,
                val_fraction: 0.25,
                augment: Augment::NONE,
                progress: false,
                seed: 4,
                ..Default::default()
            };
            let (_, report) = train(&BaselineConfig::tiny(kind), &tc, &data).unwrap();
            let (val, mean) = (
                report.best_val_mse.unwrap(),
                report.mean_baseline_val_mse.unwrap(),
            );
            eprintln!("{kind}: validation MSE {val:.3}, the mean's {mean:.3}");
            assert!(
                val <= 0.5 * mean,
                "{kind}: validation MSE {val} against the mean's {mean}"
            );
        }
    }

    #[test]
    fn checkpoints_round_trip_and_bad_ones_name_the_tensor() {
        let dir = tempfile::tempdir().unwrap();
        let data = squares(8);
        for kind in BaselineKind::ALL {
            let tc = TrainConfig {
                epochs: 1,
                batch_size: 4,
                progress: false,
                ..Default::default()
            };
            let (model, _) = train(&BaselineConfig::tiny(kind), &tc, &data).unwrap();
            let sub = dir.path().join(kind.as_str());
            model.save(&sub).unwrap();
            let back = Baseline::load(&sub).unwrap();
            assert_eq!(back.config(), model.config());
            let (a, b) = (
                model.predict(&data[1].image, None).unwrap(),
                back.predict(&data[1].image, None).unwrap(),
            );
            assert_eq!(a, b, "{kind}");
            assert!(model
                .predict(&data[1].image, Some(&GrayImage::new(4, 4)))
                .is_err());
        }
        // A NaN in the weights is named.
        let sub = dir.path().join("cnn");
        let path = sub.join(MODEL_FILE);
        let mut t = candle::safetensors::load(&path, &Device::Cpu).unwrap();
        let name = t.keys().min().unwrap().clone();
        let bad = (t[&name].ones_like().unwrap() * f64::NAN).unwrap();
        t.insert(name.clone(), bad);
        candle::safetensors::save(&t, &path).unwrap();
        let err = Baseline::load(&sub).err().unwrap().to_string();
        assert!(err.contains(&name) && err.contains("NaN"), "{err}");
        // So is a config of the wrong kind for the weights.
        let cfg = sub.join(CONFIG_FILE);
        let text = std::fs::read_to_string(&cfg)
            .unwrap()
            .replace("\"cnn\"", "\"transformer\"");
        std::fs::write(&cfg, text).unwrap();
        assert!(Baseline::load(&sub).is_err());
    }

    #[test]
    fn kinds_parse_and_configs_validate() {
        for kind in BaselineKind::ALL {
            assert_eq!(kind.as_str().parse::<BaselineKind>().unwrap(), kind);
            BaselineConfig::standard(kind).validate().unwrap();
        }
        assert!("resnet".parse::<BaselineKind>().is_err());
        let mut cfg = BaselineConfig::tiny(BaselineKind::Diffusion);
        cfg.sample_steps = 0;
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("sample_steps"));
        cfg = BaselineConfig::tiny(BaselineKind::Cnn);
        cfg.input_size = 48;
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("input_size"));
    }
}
