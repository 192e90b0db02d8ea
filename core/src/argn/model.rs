//! The ARGN network (paper Eq. 2–7): stem, three stages of ARGN blocks with downsampling
//! between them, multi-scale fusion with learned weights, and the joint-target head.
//!
//! Layout of one ARGN block on a `(B, C, H, W)` map `x`, tokens in raster order:
//!
//! ```text
//! Spatial Mixing (smb):  f0 = LN(x)
//!   W = σ(C1×1(SReLU(C3×3(f0))))       (adm; else σ(θ_c), a learned constant per channel)
//!   [K; V] = C1×1(RoPE(f0)) (one conv, 2C outputs), R = σ(C1×1(f0))  (RoPE only with `rope`)
//!   x ← x + R ⊙ WKV(W, K, V, u = σ(μ_c))
//! Channel Mixing (cmb):  f = LN(x);  x ← x + σ(C1×1(f)) ⊙ SReLU(C3×3(f))
//! ```
//!
//! LN is a LayerNorm over the channels of each pixel, applied before each mixing (pre-norm,
//! as in RWKV); the residual adds to the un-normalised `x`, as in Eq. 5. Fusion computes
//! `C1×1(Up(F2))` as `Up(C1×1(F2))`, which is the same map for nearest upsampling at a quarter
//! of the cost. Parameters are initialised like PyTorch, `U(±1/√fan_in)`, each from its own
//! seeded stream (seed and name), so switching a component off leaves the others' initial
//! weights unchanged.

use super::config::{ArgnConfig, Head};
use super::ops::{self, sigmoid, srelu, Activation, BatchNormStats, Rope2d};
use super::ArgnError;
use candle::{DType, Device, IndexOp, Tensor, Var};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::collections::HashMap;
use std::path::{Path, PathBuf};

const LN_EPS: f64 = 1e-5;
const BN_EPS: f64 = 1e-5;
const BN_MOMENTUM: f64 = 0.1;

/// How a new parameter gets its values.
#[derive(Clone, Copy)]
pub(crate) enum Init {
    Uniform(f64),
    Const(f64),
}

/// Named variables, in creation order.
pub(crate) type NamedVars = Vec<(String, Var)>;

/// Where parameters come from: fresh seeded initialisation, or a loaded checkpoint.
enum Source {
    Init {
        seed: u64,
    },
    Load {
        path: PathBuf,
        tensors: HashMap<String, Tensor>,
    },
}

/// Creates (or loads and checks) the named tensors of a network.
pub(crate) struct Builder {
    source: Source,
    dtype: DType,
    device: Device,
    params: NamedVars,
    buffers: NamedVars,
}

/// FNV-1a of a name, to give each parameter its own random stream.
fn name_hash(name: &str) -> u64 {
    name.bytes().fold(0xcbf2_9ce4_8422_2325, |h, b| {
        (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3)
    })
}

impl Builder {
    /// Fresh parameters from `seed`.
    pub fn init(seed: u64, dtype: DType) -> Self {
        Builder {
            source: Source::Init { seed },
            dtype,
            device: Device::Cpu,
            params: vec![],
            buffers: vec![],
        }
    }

    /// Parameters taken from `tensors` (read from `path`), checked as they are requested.
    pub fn load(path: &Path, tensors: HashMap<String, Tensor>, dtype: DType) -> Self {
        Builder {
            source: Source::Load {
                path: path.to_owned(),
                tensors,
            },
            dtype,
            device: Device::Cpu,
            params: vec![],
            buffers: vec![],
        }
    }

    fn tensor(&mut self, name: &str, shape: &[usize], init: Init) -> Result<Var, ArgnError> {
        let dtype = self.dtype;
        let t = match &mut self.source {
            Source::Init { seed } => {
                let n: usize = shape.iter().product();
                let data: Vec<f64> = match init {
                    Init::Const(c) => vec![c; n],
                    Init::Uniform(bound) => {
                        let mut rng = ChaCha8Rng::seed_from_u64(*seed ^ name_hash(name));
                        (0..n).map(|_| rng.gen_range(-bound..bound)).collect()
                    }
                };
                Tensor::from_vec(data, shape, &self.device)?.to_dtype(dtype)?
            }
            Source::Load { path, tensors } => {
                let bad = |problem: String| ArgnError::Checkpoint {
                    path: path.clone(),
                    tensor: name.to_owned(),
                    problem,
                };
                let t = tensors
                    .remove(name)
                    .ok_or_else(|| bad("missing from the checkpoint".into()))?;
                if t.dims() != shape {
                    return Err(bad(format!("shape {:?}, expected {shape:?}", t.dims())));
                }
                if t.dtype() != dtype {
                    return Err(bad(format!("dtype {:?}, expected {dtype:?}", t.dtype())));
                }
                let values = t.flatten_all()?.to_dtype(DType::F64)?.to_vec1::<f64>()?;
                let bad_values = values.iter().filter(|v| !v.is_finite()).count();
                if bad_values > 0 {
                    return Err(bad(format!(
                        "{bad_values} of {} values are NaN or infinite",
                        values.len()
                    )));
                }
                t
            }
        };
        Ok(Var::from_tensor(&t)?)
    }

    pub(crate) fn param(
        &mut self,
        name: &str,
        shape: &[usize],
        init: Init,
    ) -> Result<Var, ArgnError> {
        let v = self.tensor(name, shape, init)?;
        self.params.push((name.to_owned(), v.clone()));
        Ok(v)
    }

    pub(crate) fn buffer(
        &mut self,
        name: &str,
        shape: &[usize],
        init: Init,
    ) -> Result<Var, ArgnError> {
        let v = self.tensor(name, shape, init)?;
        self.buffers.push((name.to_owned(), v.clone()));
        Ok(v)
    }

    /// Fails if a loaded checkpoint holds tensors the network did not ask for.
    pub(crate) fn finish(self) -> Result<(NamedVars, NamedVars), ArgnError> {
        if let Source::Load { path, tensors } = self.source {
            if let Some(name) = tensors.keys().min() {
                return Err(ArgnError::Checkpoint {
                    path,
                    tensor: name.clone(),
                    problem: "not part of a network with this config (wrong config.json?)".into(),
                });
            }
        }
        Ok((self.params, self.buffers))
    }
}

// ---------------------------------------------------------------------------------------------
// Layers

pub(crate) struct Conv {
    weight: Var,
    bias: Option<Var>,
    stride: usize,
    pad: usize,
}

impl Conv {
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        b: &mut Builder,
        name: &str,
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        bias: bool,
    ) -> Result<Self, ArgnError> {
        let bound = 1.0 / ((cin * k * k) as f64).sqrt();
        let weight = b.param(
            &format!("{name}.weight"),
            &[cout, cin, k, k],
            Init::Uniform(bound),
        )?;
        let bias = if bias {
            Some(b.param(&format!("{name}.bias"), &[cout], Init::Uniform(bound))?)
        } else {
            None
        };
        Ok(Conv {
            weight,
            bias,
            stride,
            pad: k / 2,
        })
    }

    /// The same convolution with `pad` pixels of zero padding instead of `k / 2`.
    pub(crate) fn with_pad(mut self, pad: usize) -> Self {
        self.pad = pad;
        self
    }

    pub(crate) fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
        ops::conv2d(x, &self.weight, self.bias.as_deref(), self.stride, self.pad)
    }
}

pub(crate) struct LayerNorm {
    gamma: Var,
    beta: Var,
}

impl LayerNorm {
    pub(crate) fn new(b: &mut Builder, name: &str, c: usize) -> Result<Self, ArgnError> {
        Ok(LayerNorm {
            gamma: b.param(&format!("{name}.weight"), &[c], Init::Const(1.0))?,
            beta: b.param(&format!("{name}.bias"), &[c], Init::Const(0.0))?,
        })
    }

    pub(crate) fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
        ops::channel_layer_norm(x, &self.gamma, &self.beta, LN_EPS)
    }
}

pub(crate) struct BatchNorm {
    gamma: Var,
    beta: Var,
    running_mean: Var,
    running_var: Var,
}

impl BatchNorm {
    pub(crate) fn new(b: &mut Builder, name: &str, c: usize) -> Result<Self, ArgnError> {
        Ok(BatchNorm {
            gamma: b.param(&format!("{name}.weight"), &[c], Init::Const(1.0))?,
            beta: b.param(&format!("{name}.bias"), &[c], Init::Const(0.0))?,
            running_mean: b.buffer(&format!("{name}.running_mean"), &[c], Init::Const(0.0))?,
            running_var: b.buffer(&format!("{name}.running_var"), &[c], Init::Const(1.0))?,
        })
    }

    /// Training: normalise with the batch statistics and update the running ones (PyTorch's
    /// convention: momentum 0.1, unbiased variance in the running estimate).
    pub(crate) fn forward(&self, x: &Tensor, train: bool) -> candle::Result<Tensor> {
        let read = |v: &Var| v.as_tensor().to_dtype(DType::F64)?.to_vec1::<f64>();
        let stats = if train {
            let stats = BatchNormStats::of_batch(x)?;
            let count = (x.elem_count() / x.dim(1)?) as f64;
            let unbias = if count > 1.0 {
                count / (count - 1.0)
            } else {
                1.0
            };
            let m = BN_MOMENTUM;
            let mean: Vec<f64> = read(&self.running_mean)?
                .iter()
                .zip(&stats.mean)
                .map(|(r, b)| (1.0 - m) * r + m * b)
                .collect();
            let var: Vec<f64> = read(&self.running_var)?
                .iter()
                .zip(&stats.var)
                .map(|(r, b)| (1.0 - m) * r + m * b * unbias)
                .collect();
            let dtype = x.dtype();
            let c = mean.len();
            self.running_mean
                .set(&Tensor::from_vec(mean, c, x.device())?.to_dtype(dtype)?)?;
            self.running_var
                .set(&Tensor::from_vec(var, c, x.device())?.to_dtype(dtype)?)?;
            stats
        } else {
            BatchNormStats {
                mean: read(&self.running_mean)?,
                var: read(&self.running_var)?,
                from_batch: false,
            }
        };
        ops::batch_norm(x, &self.gamma, &self.beta, &stats, BN_EPS)
    }
}

pub(crate) struct Linear {
    weight: Var,
    bias: Var,
}

impl Linear {
    pub(crate) fn new(
        b: &mut Builder,
        name: &str,
        cin: usize,
        cout: usize,
    ) -> Result<Self, ArgnError> {
        let bound = 1.0 / (cin as f64).sqrt();
        Ok(Linear {
            weight: b.param(
                &format!("{name}.weight"),
                &[cout, cin],
                Init::Uniform(bound),
            )?,
            bias: b.param(&format!("{name}.bias"), &[cout], Init::Uniform(bound))?,
        })
    }

    pub(crate) fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
        x.matmul(&self.weight.t()?)?.broadcast_add(&self.bias)
    }
}

/// Width of the keypoint head's hidden layer.
const KEYPOINT_HIDDEN: usize = 64;
/// Features of the target mask's position given to the keypoint head (see `KeypointHead::target`).
const TARGET_FEATURES: usize = MONOMIALS + 4;

/// `(side², 2)`: the x and y coordinate in [-1, 1] of every cell of a `side × side` map, in
/// raster order.
fn coordinate_grid(b: &Builder, side: usize) -> Result<Tensor, ArgnError> {
    let coord = |i: usize| (2.0 * i as f64 + 1.0) / side as f64 - 1.0;
    let cells: Vec<f64> = (0..side * side)
        .flat_map(|n| [coord(n % side), coord(n / side)])
        .collect();
    Ok(Tensor::from_vec(cells, (side * side, 2), &b.device)?.to_dtype(b.dtype)?)
}

/// The monomials of `(x, y)` up to degree 3 but the constant, `(B, 9n)` for `(B, n)` inputs,
/// grouped by monomial: x, y, x², xy, y², x³, x²y, xy², y³. Joint targets are smooth but far
/// from linear in where things are in the image; these let a linear readout fit a cubic.
fn cubic_monomials(x: &Tensor, y: &Tensor) -> candle::Result<Tensor> {
    let (xx, xy, yy) = ((x * x)?, (x * y)?, (y * y)?);
    let cubic = [(&xx * x)?, (&xx * y)?, (&xy * y)?, (&yy * y)?];
    let mut parts = vec![x.clone(), y.clone(), xx, xy, yy];
    parts.extend(cubic);
    Tensor::cat(&parts, 1)
}

/// Monomials per point of [`cubic_monomials`].
const MONOMIALS: usize = 9;

/// The keypoint head: a spatial soft-argmax over each heat map (and, with the target channel,
/// the target mask's position and extent: where GSS says the target is), then
/// `joints = final(ReLU(hidden(f))) + skip(f)` over those features `f`.
struct KeypointHead {
    /// Per map, the softmax's inverse temperature (learned).
    sharpness: Var,
    /// Cell coordinates of the heat maps.
    grid: Tensor,
    /// Cell coordinates of the input, for the target mask (only with `target_channel`).
    input_grid: Option<Tensor>,
    hidden: Linear,
    skip: Linear,
}

impl KeypointHead {
    fn new(b: &mut Builder, cfg: &ArgnConfig, side: usize) -> Result<Self, ArgnError> {
        let maps = cfg.head_channels;
        let sharpness = b.param("head.keypoints.sharpness", &[maps], Init::Const(4.0))?;
        let grid = coordinate_grid(b, side)?;
        let input_grid = if cfg.target_channel {
            Some(coordinate_grid(b, cfg.input_size)?)
        } else {
            None
        };
        let features = MONOMIALS * maps + input_grid.as_ref().map_or(0, |_| TARGET_FEATURES);
        let hidden = Linear::new(b, "head.keypoints.hidden", features, KEYPOINT_HIDDEN)?;
        let skip = Linear::new(b, "head.keypoints.skip", features, crate::types::DOF)?;
        Ok(KeypointHead {
            sharpness,
            grid,
            input_grid,
            hidden,
            skip,
        })
    }

    /// Expected `(x, y)` of each map's softmax, `(B, K, 2)`.
    fn keypoints(&self, maps: &Tensor) -> candle::Result<Tensor> {
        let (b, k, h, w) = maps.dims4()?;
        let logits = maps
            .reshape((b, k, h * w))?
            .broadcast_mul(&self.sharpness.reshape((1, k, 1))?)?;
        let max = logits.max_keepdim(2)?.detach();
        let e = logits.broadcast_sub(&max)?.exp()?;
        let p = e.broadcast_div(&e.sum_keepdim(2)?)?;
        p.broadcast_matmul(&self.grid)
    }

    /// Where the target mask is and its extent, `(B, TARGET_FEATURES)`: the
    /// [`cubic_monomials`] of its centroid, the square root of its area fraction, its standard
    /// deviation along x and along y and the x–y covariance, from the normalised input's fourth
    /// plane (mask 0/1 stored as −1/1). The extent tells a tall bottle from a can or a hand,
    /// whose grasps differ at the same place, and the covariance how an elongated object lies.
    /// An empty mask gives the centre and zeros.
    fn target(&self, input: &Tensor, grid: &Tensor) -> candle::Result<Tensor> {
        let (b, _, h, w) = input.dims4()?;
        let m = ((input.narrow(1, 3, 1)?.reshape((b, h * w))? + 1.0)? * 0.5)?;
        let area = m.sum_keepdim(1)?;
        let mass = (&area + 1e-6)?;
        let centroid = m.matmul(grid)?.broadcast_div(&mass)?;
        let second = m.matmul(&grid.sqr()?)?.broadcast_div(&mass)?;
        let spread = (second - centroid.sqr()?)?.relu()?.sqrt()?;
        let (gx, gy) = (grid.narrow(1, 0, 1)?, grid.narrow(1, 1, 1)?);
        let (cx, cy) = (centroid.narrow(1, 0, 1)?, centroid.narrow(1, 1, 1)?);
        let covariance = (m.matmul(&(gx * gy)?)?.broadcast_div(&mass)? - (&cx * &cy)?)?;
        let size = (area / (h * w) as f64)?.sqrt()?;
        Tensor::cat(&[cubic_monomials(&cx, &cy)?, size, spread, covariance], 1)
    }

    /// The readout's inputs: `(ReLU(hidden(f)), f)`, `f` the [`cubic_monomials`] of the
    /// keypoints (then the target's features).
    fn features(&self, maps: &Tensor, input: &Tensor) -> candle::Result<(Tensor, Tensor)> {
        let kp = self.keypoints(maps)?;
        let (x, y) = (
            kp.narrow(2, 0, 1)?.squeeze(2)?,
            kp.narrow(2, 1, 1)?.squeeze(2)?,
        );
        let mut f = cubic_monomials(&x, &y)?;
        if let Some(grid) = &self.input_grid {
            f = Tensor::cat(&[f, self.target(input, grid)?.detach()], 1)?;
        }
        Ok((self.hidden.forward(&f)?.relu()?, f))
    }

    fn forward(&self, maps: &Tensor, input: &Tensor, last: &Linear) -> candle::Result<Tensor> {
        let (h, f) = self.features(maps, input)?;
        last.forward(&h)? + self.skip.forward(&f)?
    }
}

// ---------------------------------------------------------------------------------------------
// ARGN block

enum Decay {
    /// Eq. 2: a decay per token and channel from the content.
    Adaptive { conv3: Conv, conv1: Conv },
    /// Ablation: one learned decay per channel (pre-sigmoid).
    Constant(Var),
}

struct SpatialMix {
    norm: LayerNorm,
    decay: Decay,
    /// K and V in one 1×1 convolution with 2C outputs (keys first).
    key_value: Conv,
    receptance: Conv,
    /// Pre-sigmoid per-channel bonus u ∈ (0, 1).
    bonus: Var,
    rope: Option<Rope2d>,
}

struct ChannelMix {
    norm: LayerNorm,
    gate: Conv,
    value: Conv,
}

pub(crate) struct Block {
    spatial: Option<SpatialMix>,
    channel: Option<ChannelMix>,
}

impl Block {
    fn new(
        b: &mut Builder,
        name: &str,
        cfg: &ArgnConfig,
        c: usize,
        (h, w): (usize, usize),
    ) -> Result<Self, ArgnError> {
        let spatial = if cfg.smb {
            let p = format!("{name}.spatial");
            let decay = if cfg.adm {
                Decay::Adaptive {
                    conv3: Conv::new(b, &format!("{p}.decay.conv3"), c, c, 3, 1, true)?,
                    conv1: Conv::new(b, &format!("{p}.decay.conv1"), c, c, 1, 1, true)?,
                }
            } else {
                Decay::Constant(b.param(&format!("{p}.decay.constant"), &[c], Init::Const(0.0))?)
            };
            Some(SpatialMix {
                norm: LayerNorm::new(b, &format!("{p}.norm"), c)?,
                decay,
                key_value: Conv::new(b, &format!("{p}.key_value"), c, 2 * c, 1, 1, true)?,
                receptance: Conv::new(b, &format!("{p}.receptance"), c, c, 1, 1, true)?,
                bonus: b.param(&format!("{p}.bonus"), &[c], Init::Const(0.0))?,
                rope: if cfg.rope {
                    Some(Rope2d::new(c, h, w)?)
                } else {
                    None
                },
            })
        } else {
            None
        };
        let channel = if cfg.cmb {
            let p = format!("{name}.channel");
            Some(ChannelMix {
                norm: LayerNorm::new(b, &format!("{p}.norm"), c)?,
                gate: Conv::new(b, &format!("{p}.gate"), c, c, 1, 1, true)?,
                value: Conv::new(b, &format!("{p}.value"), c, c, 3, 1, true)?,
            })
        } else {
            None
        };
        Ok(Block { spatial, channel })
    }

    /// The block output and, with spatial mixing, its decay map `W` (`(B, C, H, W)`, in (0, 1)).
    pub(crate) fn forward(&self, x: &Tensor) -> candle::Result<(Tensor, Option<Tensor>)> {
        let (b, c, h, w) = x.dims4()?;
        let mut x = x.clone();
        let mut decay = None;
        if let Some(s) = &self.spatial {
            let f0 = s.norm.forward(&x)?;
            let wd = match &s.decay {
                Decay::Adaptive { conv3, conv1 } => {
                    sigmoid(&conv1.forward(&srelu(&conv3.forward(&f0)?)?)?)?
                }
                Decay::Constant(theta) => sigmoid(theta)?
                    .reshape((1, c, 1, 1))?
                    .broadcast_as((b, c, h, w))?
                    .contiguous()?,
            };
            let fr = match &s.rope {
                Some(rope) => rope.apply(&f0)?,
                None => f0.clone(),
            };
            let n = h * w;
            let kv = s.key_value.forward(&fr)?.reshape((b, 2 * c, n))?;
            let y = ops::wkv_packed(&wd.reshape((b, c, n))?, &kv, &sigmoid(&s.bonus)?)?;
            let r = s.receptance.forward(&f0)?;
            x = ops::gated_residual(&x, &r, &y.reshape((b, c, h, w))?, Activation::Identity)?;
            decay = Some(wd);
        }
        if let Some(m) = &self.channel {
            let f = m.norm.forward(&x)?;
            let (gate, value) = (m.gate.forward(&f)?, m.value.forward(&f)?);
            x = ops::gated_residual(&x, &gate, &value, Activation::SquaredRelu)?;
        }
        Ok((x, decay))
    }
}

// ---------------------------------------------------------------------------------------------
// Network

/// What one forward pass returns.
pub(crate) struct Output {
    /// `(B, 6)` standardised joint targets.
    pub joints: Tensor,
    /// Per stage, per block with spatial mixing: the decay map `(B, C, H, W)`.
    pub decays: Vec<Vec<Tensor>>,
}

/// The whole ARGN network with its named parameters and buffers.
pub(crate) struct Network {
    cfg: ArgnConfig,
    dtype: DType,
    stem: Conv,
    stem_norm: BatchNorm,
    stages: Vec<Vec<Block>>,
    downs: Vec<(Conv, BatchNorm)>,
    fuse1: Conv,
    fuse2: Conv,
    alpha: Var,
    head_conv: Conv,
    /// The keypoint head's hidden layer and soft-argmax temperatures (only for `Head::Keypoints`).
    keypoints: Option<KeypointHead>,
    head: Linear,
    /// Trainable parameters, by name, in creation order.
    pub params: NamedVars,
    /// Non-trained state (BatchNorm running statistics), by name.
    pub buffers: NamedVars,
}

impl Network {
    /// Builds the network of `cfg`, creating or loading every tensor through `b`.
    pub fn build(cfg: &ArgnConfig, mut b: Builder) -> Result<Self, ArgnError> {
        cfg.validate()?;
        let dtype = b.dtype;
        let [c1, c2, c3] = cfg.widths;
        let s1 = cfg.input_size / 4;
        let stem = Conv::new(&mut b, "stem.conv", cfg.input_channels(), c1, 7, 2, false)?;
        let stem_norm = BatchNorm::new(&mut b, "stem.norm", c1)?;
        let mut stages = vec![];
        let mut downs = vec![];
        for (i, &c) in cfg.widths.iter().enumerate() {
            let side = s1 >> i;
            if i > 0 {
                let cin = cfg.widths[i - 1];
                let name = format!("down{i}");
                downs.push((
                    Conv::new(&mut b, &format!("{name}.conv"), cin, c, 3, 2, false)?,
                    BatchNorm::new(&mut b, &format!("{name}.norm"), c)?,
                ));
            }
            let blocks = (0..cfg.blocks_per_stage)
                .map(|j| {
                    Block::new(
                        &mut b,
                        &format!("stage{}.block{j}", i + 1),
                        cfg,
                        c,
                        (side, side),
                    )
                })
                .collect::<Result<Vec<_>, _>>()?;
            stages.push(blocks);
        }
        let fuse1 = Conv::new(&mut b, "fuse.proj1", c1, c3, 1, 1, true)?;
        let fuse2 = Conv::new(&mut b, "fuse.proj2", c2, c3, 1, 1, true)?;
        let alpha = b.param("fuse.alpha", &[3], Init::Const(1.0))?;
        let head_stride = if cfg.head == Head::Keypoints { 1 } else { 2 };
        let head_conv = Conv::new(
            &mut b,
            "head.conv",
            c3,
            cfg.head_channels,
            3,
            head_stride,
            true,
        )?;
        let keypoints = match cfg.head {
            Head::Keypoints => Some(KeypointHead::new(&mut b, cfg, s1)?),
            _ => None,
        };
        let head_in = match cfg.head {
            Head::Spatial => cfg.head_channels * (s1 / 2) * (s1 / 2),
            Head::Pooled => cfg.head_channels,
            Head::Keypoints => KEYPOINT_HIDDEN,
        };
        let head = Linear::new(&mut b, "head.linear", head_in, crate::types::DOF)?;
        let (params, buffers) = b.finish()?;
        Ok(Network {
            cfg: cfg.clone(),
            dtype,
            stem,
            stem_norm,
            stages,
            downs,
            fuse1,
            fuse2,
            alpha,
            head_conv,
            keypoints,
            head,
            params,
            buffers,
        })
    }

    pub fn config(&self) -> &ArgnConfig {
        &self.cfg
    }

    pub fn dtype(&self) -> DType {
        self.dtype
    }

    /// Number of trainable scalars.
    pub fn parameter_count(&self) -> usize {
        self.params.iter().map(|(_, v)| v.elem_count()).sum()
    }

    /// Forward pass of a `(B, Cin, S, S)` normalised batch. `train` uses (and updates)
    /// BatchNorm batch statistics.
    pub fn forward(&self, x: &Tensor, train: bool) -> candle::Result<Output> {
        let (_, cin, h, w) = x.dims4()?;
        let s = self.cfg.input_size;
        if (cin, h, w) != (self.cfg.input_channels(), s, s) {
            candle::bail!(
                "ARGN input must be (B, {}, {s}, {s}), got {:?}",
                self.cfg.input_channels(),
                x.dims()
            );
        }
        let (head, decays) = self.head_maps(x, train)?;
        let joints = if let Some(kp) = &self.keypoints {
            kp.forward(&head, x, &self.head)?
        } else if self.cfg.head == Head::Pooled {
            self.head.forward(&head.mean((2, 3))?)?
        } else {
            self.head.forward(&head.flatten_from(1)?)?
        };
        Ok(Output { joints, decays })
    }

    /// The keypoint head's readout inputs `(B, KEYPOINT_HIDDEN + F)`: the hidden layer's
    /// activations, then the keypoint (and target) features; `None` for other heads. The joints
    /// are a linear function of these ([`Network::set_readout`]).
    pub fn readout_features(&self, x: &Tensor) -> candle::Result<Option<Tensor>> {
        let Some(kp) = &self.keypoints else {
            return Ok(None);
        };
        let (head, _) = self.head_maps(x, false)?;
        let (h, f) = kp.features(&head, x)?;
        Ok(Some(Tensor::cat(&[h, f], 1)?))
    }

    /// Columns of [`Network::readout_features`] that are the hidden layer's activations (the
    /// keypoints follow them).
    pub fn readout_hidden_columns(&self) -> std::ops::Range<usize> {
        0..KEYPOINT_HIDDEN
    }

    /// Columns of [`Network::readout_features`] that describe the target mask's position (the
    /// last `TARGET_FEATURES`), when the keypoint head has the target channel.
    pub fn readout_target_columns(&self) -> Option<std::ops::Range<usize>> {
        let kp = self.keypoints.as_ref()?;
        kp.input_grid.as_ref()?;
        let n = KEYPOINT_HIDDEN + kp.skip.weight.dims()[1];
        Some(n - TARGET_FEATURES..n)
    }

    /// Sets the keypoint head's linear readout: `weights` is `(6, n + 1)` row-major over the
    /// `n` columns of [`Network::readout_features`] then a bias. No-op for other heads.
    pub fn set_readout(&self, weights: &[f64]) -> candle::Result<()> {
        let Some(kp) = &self.keypoints else {
            return Ok(());
        };
        let hidden = KEYPOINT_HIDDEN;
        let f = kp.skip.weight.dims()[1];
        let n = hidden + f + 1;
        if weights.len() != crate::types::DOF * n {
            candle::bail!(
                "readout needs {} weights, got {}",
                crate::types::DOF * n,
                weights.len()
            );
        }
        let w = Tensor::from_slice(weights, (crate::types::DOF, n), &Device::Cpu)?
            .to_dtype(self.dtype)?;
        self.head
            .weight
            .set(&w.narrow(1, 0, hidden)?.contiguous()?)?;
        kp.skip.weight.set(&w.narrow(1, hidden, f)?.contiguous()?)?;
        self.head
            .bias
            .set(&w.narrow(1, hidden + f, 1)?.flatten_all()?)?;
        kp.skip.bias.set(&kp.skip.bias.zeros_like()?)?;
        Ok(())
    }

    /// Everything before the joint readout: the head conv's maps and the decay maps.
    fn head_maps(&self, x: &Tensor, train: bool) -> candle::Result<(Tensor, Vec<Vec<Tensor>>)> {
        let x = self.stem.forward(x)?;
        let x = self.stem_norm.forward(&x, train)?.relu()?;
        let mut x = ops::max_pool2d(&x)?;
        let mut features = vec![];
        let mut decays = vec![];
        for (i, blocks) in self.stages.iter().enumerate() {
            if i > 0 {
                let (conv, norm) = &self.downs[i - 1];
                x = norm.forward(&conv.forward(&x)?, train)?.relu()?;
            }
            let mut stage_decays = vec![];
            for block in blocks {
                let (y, d) = block.forward(&x)?;
                x = y;
                stage_decays.extend(d);
            }
            decays.push(stage_decays);
            features.push(x.clone());
        }
        let a = |i: usize| self.alpha.i(i);
        // Each coarse map is weighted before it is upsampled (the same values: nearest
        // upsampling copies), so the weighting runs on 1/4 and 1/16 of the pixels, and the
        // upsampling and sum are one pass.
        let p1 = self.fuse1.forward(&features[0])?.broadcast_mul(&a(0)?)?;
        let p2 = self.fuse2.forward(&features[1])?.broadcast_mul(&a(1)?)?;
        let p3 = features[2].broadcast_mul(&a(2)?)?;
        let fused = ops::upsampled_sum(&p1, &p2, &p3)?;
        Ok((self.head_conv.forward(&fused)?, decays))
    }

    /// All tensors to save, by name (parameters and buffers).
    pub fn named_tensors(&self) -> impl Iterator<Item = (&str, &Tensor)> {
        self.params
            .iter()
            .chain(&self.buffers)
            .map(|(n, v)| (n.as_str(), v.as_tensor()))
    }

    /// Values of every parameter and buffer (for restoring the best epoch).
    pub fn snapshot(&self) -> candle::Result<Vec<Tensor>> {
        self.params
            .iter()
            .chain(&self.buffers)
            .map(|(_, v)| v.as_tensor().copy())
            .collect()
    }

    /// Restores values taken by [`Network::snapshot`].
    pub fn restore(&self, values: &[Tensor]) -> candle::Result<()> {
        for ((_, v), t) in self.params.iter().chain(&self.buffers).zip(values) {
            v.set(t)?;
        }
        Ok(())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::argn::config::Preset;
    use crate::argn::ops::gradcheck::{check_var_gradients, random_tensor};

    pub(crate) fn tiny(dtype: DType, edit: impl FnOnce(&mut ArgnConfig)) -> Network {
        let mut cfg = ArgnConfig::preset(Preset::Tiny);
        cfg.input_size = 32;
        edit(&mut cfg);
        Network::build(&cfg, Builder::init(3, dtype)).unwrap()
    }

    fn input(cfg: &ArgnConfig, batch: usize, seed: u64) -> Tensor {
        let s = cfg.input_size;
        random_tensor(
            (batch, cfg.input_channels(), s, s),
            -1.0,
            1.0,
            seed,
            DType::F32,
            &Device::Cpu,
        )
    }

    #[test]
    fn block_gradient_check_f64() {
        let cfg = ArgnConfig::preset(Preset::Tiny);
        let (c, h, w) = (8, 4, 5);
        let mut b = Builder::init(11, DType::F64);
        let block = Block::new(&mut b, "blk", &cfg, c, (h, w)).unwrap();
        let (params, _) = b.finish().unwrap();
        let x = Var::from_tensor(&random_tensor(
            (2, c, h, w),
            -1.0,
            1.0,
            5,
            DType::F64,
            &Device::Cpu,
        ))
        .unwrap();
        let r = random_tensor((2, c, h, w), -1.0, 1.0, 6, DType::F64, &Device::Cpu);
        let mut vars: Vec<Var> = params.into_iter().map(|(_, v)| v).collect();
        vars.push(x.clone());
        let err = check_var_gradients(&vars, || (block.forward(&x)?.0 * &r)?.sum_all(), 12);
        assert!(err <= 1e-6, "relative gradient error {err}");
    }

    #[test]
    fn decay_branch_receives_nonzero_gradients() {
        // The reference implementation never ran the recurrence, so its decay got no gradient.
        for adm in [true, false] {
            let net = tiny(DType::F32, |c| c.adm = adm);
            let x = input(net.config(), 2, 1);
            let out = net.forward(&x, true).unwrap();
            let grads = out
                .joints
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
                .backward()
                .unwrap();
            let decay_params: Vec<_> = net
                .params
                .iter()
                .filter(|(n, _)| n.contains(".decay.") || n.ends_with(".bonus"))
                .collect();
            assert_eq!(decay_params.len(), 3 * 2 * if adm { 5 } else { 2 });
            for (name, var) in decay_params {
                let g = grads
                    .get(var)
                    .unwrap_or_else(|| panic!("no gradient for {name}"));
                let norm = g
                    .sqr()
                    .unwrap()
                    .sum_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap();
                assert!(
                    norm > 0.0 && norm.is_finite(),
                    "{name}: gradient norm² {norm}"
                );
            }
        }
    }

    #[test]
    fn each_ablation_switch_changes_parameter_count_or_output() {
        let base = tiny(DType::F32, |_| {});
        let x = input(base.config(), 2, 4);
        let y0 = base.forward(&x, false).unwrap().joints;
        type Edit = fn(&mut ArgnConfig);
        let switches: [(&str, Edit); 7] = [
            ("rope", |c| c.rope = false),
            ("smb", |c| c.smb = false),
            ("cmb", |c| c.cmb = false),
            ("adm", |c| c.adm = false),
            ("target_channel", |c| c.target_channel = true),
            ("head", |c| c.head = Head::Pooled),
            ("head_keypoints", |c| c.head = Head::Keypoints),
        ];
        for (name, edit) in switches {
            let net = tiny(DType::F32, edit);
            let count_changed = net.parameter_count() != base.parameter_count();
            let output_changed = if net.config().input_channels() == 3 {
                let y = net.forward(&x, false).unwrap().joints;
                let d = (y - &y0).unwrap().abs().unwrap().max_all().unwrap();
                d.to_scalar::<f32>().unwrap() > 1e-6
            } else {
                false
            };
            assert!(
                count_changed || output_changed,
                "switch `{name}` changes nothing"
            );
            if name == "rope" {
                assert!(!count_changed && output_changed, "rope has no parameters");
            }
        }
    }

    #[test]
    fn keypoint_readout_is_linear_in_its_features() {
        let net = tiny(DType::F64, |c| c.head = Head::Keypoints);
        let x = input(net.config(), 3, 5).to_dtype(DType::F64).unwrap();
        let phi = net.readout_features(&x).unwrap().unwrap();
        let n = phi.dims()[1] + 1;
        let w: Vec<f64> = (0..6 * n)
            .map(|i| ((i * 7919) % 13) as f64 / 13.0 - 0.5)
            .collect();
        net.set_readout(&w).unwrap();
        let joints = net
            .forward(&x, false)
            .unwrap()
            .joints
            .to_vec2::<f64>()
            .unwrap();
        let phi = phi.to_vec2::<f64>().unwrap();
        for (row, q) in phi.iter().zip(&joints) {
            for (j, &qj) in q.iter().enumerate() {
                let want: f64 = row
                    .iter()
                    .chain([&1.0])
                    .zip(&w[j * n..])
                    .map(|(a, b)| a * b)
                    .sum();
                assert!((qj - want).abs() < 1e-9, "joint {j}: {qj} vs {want}");
            }
        }
        assert!(net.set_readout(&w[1..]).is_err());
        // Other heads have no linear readout.
        assert!(tiny(DType::F64, |_| {})
            .readout_features(&x)
            .unwrap()
            .is_none());
    }

    #[test]
    fn keypoint_head_sees_where_the_target_mask_is() {
        let net = tiny(DType::F64, |c| {
            c.head = Head::Keypoints;
            c.target_channel = true;
        });
        let s = net.config().input_size;
        // The same RGB, the mask (−1 off, 1 on) in the left or the right half.
        let with_mask = |left: bool| {
            let rgb = input(net.config(), 1, 8).to_dtype(DType::F64).unwrap();
            let m: Vec<f64> = (0..s * s)
                .map(|i| if ((i % s) < s / 2) == left { 1.0 } else { -1.0 })
                .collect();
            let m = Tensor::from_vec(m, (1, 1, s, s), &Device::Cpu).unwrap();
            Tensor::cat(&[rgb.narrow(1, 0, 3).unwrap(), m], 1).unwrap()
        };
        let f = |x: &Tensor| {
            net.readout_features(x)
                .unwrap()
                .unwrap()
                .to_vec2::<f64>()
                .unwrap()
        };
        let (l, r) = (f(&with_mask(true)), f(&with_mask(false)));
        let n = l[0].len();
        // The last thirteen features: x, y, x², xy, y², x³, x²y, xy², y³ of the centroid, then
        // sqrt(area fraction), the standard deviations along x and y, the covariance.
        let t = |v: &[f64]| v[n - TARGET_FEATURES..].to_vec();
        let (tl, tr) = (t(&l[0]), t(&r[0]));
        assert!(
            (tl[0] + 0.5).abs() < 1e-6 && (tr[0] - 0.5).abs() < 1e-6,
            "{tl:?} {tr:?}"
        );
        assert!(tl[1].abs() < 1e-6 && (tl[2] - 0.25).abs() < 1e-6 && (tl[5] + 0.125).abs() < 1e-6);
        assert!((tl[9] - 0.5f64.sqrt()).abs() < 1e-6);
        // A half-width, full-height block: σ of a uniform over widths 1 and 2.
        let (sx, sy) = (tl[10], tl[11]);
        assert!((sx - 1.0 / 12f64.sqrt()).abs() < 2e-3, "{sx}");
        assert!((sy - 1.0 / 3f64.sqrt()).abs() < 2e-3, "{sy}");
        assert!((tr[10] - sx).abs() < 1e-9 && (tr[11] - sy).abs() < 1e-9);
        assert!(tl[12].abs() < 1e-9 && tr[12].abs() < 1e-9);
    }

    #[test]
    fn forward_shapes_and_decay_maps() {
        let net = tiny(DType::F32, |_| {});
        let x = input(net.config(), 3, 2);
        let out = net.forward(&x, false).unwrap();
        assert_eq!(out.joints.dims(), &[3, 6]);
        let sides = [8, 4, 2];
        for (stage, maps) in out.decays.iter().enumerate() {
            assert_eq!(maps.len(), 2);
            let c = net.config().widths[stage];
            assert_eq!(maps[0].dims(), &[3, c, sides[stage], sides[stage]]);
        }
        let smb_off = tiny(DType::F32, |c| c.smb = false);
        assert!(smb_off
            .forward(&x, false)
            .unwrap()
            .decays
            .iter()
            .all(|d| d.is_empty()));
    }

    #[test]
    fn train_mode_updates_batch_norm_statistics() {
        let net = tiny(DType::F32, |_| {});
        let before = net.snapshot().unwrap();
        let x = input(net.config(), 2, 9);
        net.forward(&x, false).unwrap();
        let same = net.snapshot().unwrap();
        net.forward(&x, true).unwrap();
        let after = net.snapshot().unwrap();
        let differs = |a: &[Tensor], b: &[Tensor]| {
            a.iter().zip(b).any(|(p, q)| {
                (p - q)
                    .unwrap()
                    .abs()
                    .unwrap()
                    .max_all()
                    .unwrap()
                    .to_scalar::<f32>()
                    .unwrap()
                    > 0.0
            })
        };
        assert!(!differs(&before, &same), "inference changed the model");
        assert!(
            differs(&before, &after),
            "training forward left running stats unchanged"
        );
    }
}
