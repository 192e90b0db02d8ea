//! The `diffusion` baseline, after Diffusion Policy (Chi et al., 2023), for a single 6-DoF
//! joint target rather than an action sequence:
//!
//! - **Encoder**: a ResNet-style CNN with GroupNorm in place of BatchNorm (as Diffusion Policy
//!   does, for stable training with EMA-free small batches): a 7×7 stride-2 stem, a max-pool,
//!   three stages of two residual blocks (widths w, 2w, 4w), then a 1×1 convolution to
//!   [`KEYPOINTS`] maps and a spatial softmax (each map's expected image position), and a
//!   linear layer to the conditioning vector.
//! - **Denoiser**: an MLP over the noisy target, a sinusoidal embedding of the diffusion step
//!   (through a small MLP) and the conditioning. Diffusion Policy's 1-D temporal U-Net mixes
//!   along an action sequence; with one target there is no sequence, and an MLP is its
//!   one-step form.
//! - **Training**: DDPM with ε-prediction, [`TRAIN_STEPS`] steps on the squared-cosine
//!   schedule (Diffusion Policy's default), MSE on the noise.
//! - **Inference**: deterministic DDIM (η = 0) in `sample_steps` steps (10 by default: 10
//!   denoiser passes and one encoder pass per image), from noise drawn with a fixed seed, so
//!   a prediction is reproducible. The predicted clean target is clipped to ±[`CLIP`]
//!   standard deviations at each step, as Diffusion Policy clips to its action range.

use super::layers::GroupNorm;
use crate::argn::model::{Builder, Conv, Linear};
use crate::argn::ops;
use crate::argn::ArgnError;
use candle::{DType, Device, Tensor, D};
use rand::Rng;
use rand_chacha::ChaCha8Rng;

/// Diffusion steps of the training schedule.
pub const TRAIN_STEPS: usize = 100;
/// Spatial-softmax keypoint maps of the encoder.
pub const KEYPOINTS: usize = 32;
/// Width of the conditioning vector.
const COND: usize = 64;
/// Sinusoidal frequencies of the step embedding (the embedding has twice as many values).
const TIME_FREQS: usize = 16;
/// Width of the denoiser's hidden layers.
const HIDDEN: usize = 256;
/// Bound on the predicted clean target, in standard deviations.
pub const CLIP: f64 = 5.0;
/// Seed of the inference noise.
const SAMPLE_SEED: u64 = 0x5eed;

/// The noise schedule: ᾱ_t for t = 0..T.
#[derive(Debug, Clone, PartialEq)]
pub struct Schedule {
    alpha_bar: Vec<f64>,
}

impl Schedule {
    /// Nichol & Dhariwal's squared-cosine schedule with `steps` steps (offset 0.008, each β
    /// capped at 0.999).
    pub fn squared_cosine(steps: usize) -> Self {
        let s = 0.008;
        let f = |t: f64| {
            (((t / steps as f64) + s) / (1.0 + s) * std::f64::consts::FRAC_PI_2)
                .cos()
                .powi(2)
        };
        let mut alpha_bar = Vec::with_capacity(steps);
        let mut prod = 1.0;
        for t in 0..steps {
            let beta = (1.0 - f(t as f64 + 1.0) / f(t as f64)).min(0.999);
            prod *= 1.0 - beta;
            alpha_bar.push(prod);
        }
        Schedule { alpha_bar }
    }

    /// Steps of the schedule.
    pub fn len(&self) -> usize {
        self.alpha_bar.len()
    }

    /// Never true: a schedule has at least one step.
    pub fn is_empty(&self) -> bool {
        self.alpha_bar.is_empty()
    }

    /// ᾱ_t.
    pub fn alpha_bar(&self, t: usize) -> f64 {
        self.alpha_bar[t]
    }

    /// The `steps` DDIM timesteps, evenly spaced and ending at the last step (the "trailing"
    /// spacing: sampling starts where the schedule is pure noise), in the order they are
    /// visited (descending).
    pub fn ddim_timesteps(&self, steps: usize) -> Vec<usize> {
        let n = self.len();
        let steps = steps.clamp(1, n);
        (0..steps).rev().map(|i| (i + 1) * n / steps - 1).collect()
    }
}

/// Deterministic DDIM sampling: from `x` (noise at the last step) down to a clean sample in
/// `steps` steps, calling `eps(x_t, t)` for the predicted noise.
///
/// ```
/// use candle::{Device, Tensor};
/// use rgmp::baselines::diffusion::{ddim, Schedule};
/// // With the exact noise of a point mass at 1, every path ends at 1.
/// let sched = Schedule::squared_cosine(100);
/// let x = Tensor::new(&[[0.3f64], [-2.0]], &Device::Cpu).unwrap();
/// let out = ddim(&sched, 10, x, |x, t| {
///     let a = sched.alpha_bar(t);
///     (x - a.sqrt())? / (1.0 - a).sqrt()
/// })
/// .unwrap();
/// for v in out.flatten_all().unwrap().to_vec1::<f64>().unwrap() {
///     assert!((v - 1.0).abs() < 1e-6);
/// }
/// ```
pub fn ddim<F>(sched: &Schedule, steps: usize, mut x: Tensor, mut eps: F) -> candle::Result<Tensor>
where
    F: FnMut(&Tensor, usize) -> candle::Result<Tensor>,
{
    let ts = sched.ddim_timesteps(steps);
    for (i, &t) in ts.iter().enumerate() {
        let a = sched.alpha_bar(t);
        let a_prev = ts.get(i + 1).map_or(1.0, |&p| sched.alpha_bar(p));
        let e = eps(&x, t)?;
        let x0 = ((&x - (&e * (1.0 - a).sqrt())?)? / a.sqrt())?.clamp(-CLIP, CLIP)?;
        x = ((x0 * a_prev.sqrt())? + (e * (1.0 - a_prev).sqrt())?)?;
    }
    Ok(x)
}

/// `n` standard normal values (Box–Muller).
fn normals(rng: &mut impl Rng, n: usize) -> Vec<f64> {
    let mut out = Vec::with_capacity(n + 1);
    while out.len() < n {
        let u1: f64 = rng.gen_range(f64::EPSILON..1.0);
        let u2: f64 = rng.gen();
        let r = (-2.0 * u1.ln()).sqrt();
        let a = std::f64::consts::TAU * u2;
        out.push(r * a.cos());
        out.push(r * a.sin());
    }
    out.truncate(n);
    out
}

/// The sinusoidal embedding `(B, 2 TIME_FREQS)` of diffusion steps.
fn step_embedding(ts: &[usize], dtype: DType) -> candle::Result<Tensor> {
    let data: Vec<f64> = ts
        .iter()
        .flat_map(|&t| {
            (0..TIME_FREQS).flat_map(move |k| {
                let f = (-(1000f64.ln()) * k as f64 / TIME_FREQS as f64).exp();
                let a = t as f64 * f;
                [a.sin(), a.cos()]
            })
        })
        .collect();
    Tensor::from_vec(data, (ts.len(), 2 * TIME_FREQS), &Device::Cpu)?.to_dtype(dtype)
}

/// A residual block with GroupNorm.
struct Block {
    conv1: Conv,
    norm1: GroupNorm,
    conv2: Conv,
    norm2: GroupNorm,
    shortcut: Option<Conv>,
}

/// GroupNorm groups (Diffusion Policy uses `channels / 16`; with 16 channels per group at the
/// widths here, 8 groups is the same or finer).
const GROUPS: usize = 8;

impl Block {
    fn new(
        b: &mut Builder,
        name: &str,
        cin: usize,
        cout: usize,
        stride: usize,
    ) -> Result<Self, ArgnError> {
        let shortcut = if stride != 1 || cin != cout {
            Some(Conv::new(
                b,
                &format!("{name}.down"),
                cin,
                cout,
                1,
                stride,
                true,
            )?)
        } else {
            None
        };
        Ok(Block {
            conv1: Conv::new(b, &format!("{name}.conv1"), cin, cout, 3, stride, false)?,
            norm1: GroupNorm::new(b, &format!("{name}.norm1"), cout, GROUPS)?,
            conv2: Conv::new(b, &format!("{name}.conv2"), cout, cout, 3, 1, false)?,
            norm2: GroupNorm::new(b, &format!("{name}.norm2"), cout, GROUPS)?,
            shortcut,
        })
    }

    fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
        let h = self.norm1.forward(&self.conv1.forward(x)?)?.relu()?;
        let h = self.norm2.forward(&self.conv2.forward(&h)?)?;
        let skip = match &self.shortcut {
            Some(conv) => conv.forward(x)?,
            None => x.clone(),
        };
        (h + skip)?.relu()
    }
}

/// The observation encoder: image to conditioning vector.
struct Encoder {
    stem: Conv,
    stem_norm: GroupNorm,
    blocks: Vec<Block>,
    keypoints: Conv,
    proj: Linear,
}

impl Encoder {
    fn new(b: &mut Builder, cin: usize, w: usize) -> Result<Self, ArgnError> {
        let stem = Conv::new(b, "encoder.stem", cin, w, 7, 2, false)?;
        let stem_norm = GroupNorm::new(b, "encoder.stem_norm", w, GROUPS)?;
        let mut blocks = vec![];
        let mut c = w;
        for stage in 0..3 {
            let cout = w << stage;
            for j in 0..2 {
                let stride = if stage > 0 && j == 0 { 2 } else { 1 };
                let name = format!("encoder.stage{}.block{j}", stage + 1);
                blocks.push(Block::new(b, &name, c, cout, stride)?);
                c = cout;
            }
        }
        Ok(Encoder {
            stem,
            stem_norm,
            blocks,
            keypoints: Conv::new(b, "encoder.keypoints", c, KEYPOINTS, 1, 1, true)?,
            proj: Linear::new(b, "encoder.proj", 2 * KEYPOINTS, COND)?,
        })
    }

    /// `(B, COND)` for a normalised `(B, cin, S, S)` batch.
    fn forward(&self, x: &Tensor) -> candle::Result<Tensor> {
        let x = self.stem_norm.forward(&self.stem.forward(x)?)?.relu()?;
        let mut x = ops::max_pool2d(&x)?;
        for block in &self.blocks {
            x = block.forward(&x)?;
        }
        let maps = self.keypoints.forward(&x)?;
        let (bsz, k, h, w) = maps.dims4()?;
        // Spatial softmax: each map's expected (x, y) in [-1, 1].
        let p = candle_nn::ops::softmax(&maps.reshape((bsz * k, h * w))?, D::Minus1)?;
        let coord = |i: usize, n: usize| (2.0 * i as f64 + 1.0) / n as f64 - 1.0;
        let grid: Vec<f64> = (0..h * w)
            .flat_map(|c| [coord(c % w, w), coord(c / w, h)])
            .collect();
        let grid = Tensor::from_vec(grid, (h * w, 2), x.device())?.to_dtype(x.dtype())?;
        let points = p.matmul(&grid)?.reshape((bsz, 2 * k))?;
        self.proj.forward(&points)?.relu()
    }
}

/// The noise predictor ε(x_t, t, cond).
pub(crate) struct Denoiser {
    time1: Linear,
    time2: Linear,
    fc1: Linear,
    fc2: Linear,
    fc3: Linear,
    out: Linear,
    dim: usize,
}

impl Denoiser {
    /// Over `dim`-dimensional targets with a `cond`-wide conditioning vector (0 for none).
    pub(crate) fn new(b: &mut Builder, dim: usize, cond: usize) -> Result<Self, ArgnError> {
        let t = 2 * TIME_FREQS;
        Ok(Denoiser {
            time1: Linear::new(b, "denoiser.time1", t, 2 * t)?,
            time2: Linear::new(b, "denoiser.time2", 2 * t, t)?,
            fc1: Linear::new(b, "denoiser.fc1", dim + t + cond, HIDDEN)?,
            fc2: Linear::new(b, "denoiser.fc2", HIDDEN, HIDDEN)?,
            fc3: Linear::new(b, "denoiser.fc3", HIDDEN, HIDDEN)?,
            out: Linear::new(b, "denoiser.out", HIDDEN, dim)?,
            dim,
        })
    }

    /// The predicted noise `(B, dim)` of noisy targets `x` at steps `ts` (one per row).
    pub(crate) fn forward(
        &self,
        x: &Tensor,
        ts: &[usize],
        cond: Option<&Tensor>,
    ) -> candle::Result<Tensor> {
        let te = step_embedding(ts, x.dtype())?;
        let te = self.time2.forward(&self.time1.forward(&te)?.gelu()?)?;
        let mut parts = vec![x.clone(), te];
        parts.extend(cond.cloned());
        let h = Tensor::cat(&parts, 1)?;
        let h = self.fc1.forward(&h)?.gelu()?;
        let h = (self.fc2.forward(&h)?.gelu()? + &h)?;
        let h = (self.fc3.forward(&h)?.gelu()? + &h)?;
        self.out.forward(&h)
    }

    /// DDPM's ε-prediction loss on clean targets `y` `(B, dim)`: a random step and noise per
    /// row from `rng`.
    pub(crate) fn loss(
        &self,
        sched: &Schedule,
        y: &Tensor,
        cond: Option<&Tensor>,
        rng: &mut impl Rng,
    ) -> candle::Result<Tensor> {
        let (bsz, dim) = y.dims2()?;
        let ts: Vec<usize> = (0..bsz).map(|_| rng.gen_range(0..sched.len())).collect();
        let eps = Tensor::from_vec(normals(rng, bsz * dim), (bsz, dim), y.device())?
            .to_dtype(y.dtype())?;
        let coef = |f: &dyn Fn(f64) -> f64| -> candle::Result<Tensor> {
            let v: Vec<f64> = ts.iter().map(|&t| f(sched.alpha_bar(t))).collect();
            Tensor::from_vec(v, (bsz, 1), y.device())?.to_dtype(y.dtype())
        };
        let xt = (y.broadcast_mul(&coef(&|a| a.sqrt())?)?
            + eps.broadcast_mul(&coef(&|a| (1.0 - a).sqrt())?)?)?;
        (self.forward(&xt, &ts, cond)? - eps)?.sqr()?.mean_all()
    }

    /// DDIM samples `(B, dim)` from seeded noise, for the conditioning of each row.
    pub(crate) fn sample(
        &self,
        sched: &Schedule,
        steps: usize,
        bsz: usize,
        cond: Option<&Tensor>,
        dtype: DType,
        seed: u64,
    ) -> candle::Result<Tensor> {
        let mut rng: ChaCha8Rng = rand::SeedableRng::seed_from_u64(seed);
        let dim = self.dim;
        let x = Tensor::from_vec(normals(&mut rng, bsz * dim), (bsz, dim), &Device::Cpu)?
            .to_dtype(dtype)?;
        ddim(sched, steps, x, |x, t| self.forward(x, &vec![t; bsz], cond))
    }
}

/// The diffusion policy: encoder, denoiser and schedule.
pub(crate) struct Policy {
    encoder: Encoder,
    denoiser: Denoiser,
    schedule: Schedule,
    sample_steps: usize,
}

impl Policy {
    /// `cin` input channels, encoder base width `w`, `dim`-dimensional targets.
    pub(crate) fn new(
        b: &mut Builder,
        cin: usize,
        w: usize,
        dim: usize,
        sample_steps: usize,
    ) -> Result<Self, ArgnError> {
        Ok(Policy {
            encoder: Encoder::new(b, cin, w)?,
            denoiser: Denoiser::new(b, dim, COND)?,
            schedule: Schedule::squared_cosine(TRAIN_STEPS),
            sample_steps,
        })
    }

    /// The training loss of a normalised batch `x` against standardised targets `y`.
    pub(crate) fn loss(
        &self,
        x: &Tensor,
        y: &Tensor,
        rng: &mut ChaCha8Rng,
    ) -> candle::Result<Tensor> {
        let cond = self.encoder.forward(x)?;
        self.denoiser.loss(&self.schedule, y, Some(&cond), rng)
    }

    /// One sample per row of a normalised batch (seeded noise: deterministic).
    pub(crate) fn sample(&self, x: &Tensor) -> candle::Result<Tensor> {
        let cond = self.encoder.forward(x)?;
        let bsz = x.dim(0)?;
        self.denoiser.sample(
            &self.schedule,
            self.sample_steps,
            bsz,
            Some(&cond),
            x.dtype(),
            SAMPLE_SEED,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::optim::AdamW;
    use candle_nn::{Optimizer, ParamsAdamW};
    use rand::SeedableRng;

    /// The baselines' default DDIM steps.
    const DEFAULT_STEPS_FOR_TESTS: usize = super::super::DEFAULT_SAMPLE_STEPS;

    /// A two-component Gaussian mixture in 2-D: weights, means, covariances.
    struct Mixture {
        w: [f64; 2],
        mu: [[f64; 2]; 2],
        cov: [[[f64; 2]; 2]; 2],
    }

    const MIX: Mixture = Mixture {
        w: [0.35, 0.65],
        mu: [[-1.2, 0.6], [1.0, -0.4]],
        cov: [[[0.20, 0.08], [0.08, 0.15]], [[0.10, -0.03], [-0.03, 0.25]]],
    };

    impl Mixture {
        fn mean(&self) -> [f64; 2] {
            std::array::from_fn(|d| self.w[0] * self.mu[0][d] + self.w[1] * self.mu[1][d])
        }
        fn covariance(&self) -> [[f64; 2]; 2] {
            let m = self.mean();
            std::array::from_fn(|i| {
                std::array::from_fn(|j| {
                    (0..2)
                        .map(|k| self.w[k] * (self.cov[k][i][j] + self.mu[k][i] * self.mu[k][j]))
                        .sum::<f64>()
                        - m[i] * m[j]
                })
            })
        }
        /// The exact noise prediction at x_t: −√(1−ᾱ) ∇ log p_t(x).
        fn eps(&self, x: [f64; 2], a: f64) -> [f64; 2] {
            let mut resp = [0.0; 2];
            let mut grads = [[0.0; 2]; 2];
            for k in 0..2 {
                let m = [a.sqrt() * self.mu[k][0], a.sqrt() * self.mu[k][1]];
                let c =
                    |i: usize, j: usize| a * self.cov[k][i][j] + if i == j { 1.0 - a } else { 0.0 };
                let det = c(0, 0) * c(1, 1) - c(0, 1) * c(1, 0);
                let inv = [
                    [c(1, 1) / det, -c(0, 1) / det],
                    [-c(1, 0) / det, c(0, 0) / det],
                ];
                let d = [x[0] - m[0], x[1] - m[1]];
                let q = d[0] * (inv[0][0] * d[0] + inv[0][1] * d[1])
                    + d[1] * (inv[1][0] * d[0] + inv[1][1] * d[1]);
                resp[k] = self.w[k] * (-0.5 * q).exp() / det.sqrt();
                grads[k] = [
                    -(inv[0][0] * d[0] + inv[0][1] * d[1]),
                    -(inv[1][0] * d[0] + inv[1][1] * d[1]),
                ];
            }
            let total = resp[0] + resp[1];
            std::array::from_fn(|d| {
                let score = (resp[0] * grads[0][d] + resp[1] * grads[1][d]) / total;
                -(1.0 - a).sqrt() * score
            })
        }
        fn draw(&self, rng: &mut impl Rng, n: usize) -> Vec<[f64; 2]> {
            (0..n)
                .map(|_| {
                    let k = usize::from(rng.gen::<f64>() >= self.w[0]);
                    let z = normals(rng, 2);
                    // Cholesky of the 2×2 covariance.
                    let c = self.cov[k];
                    let l00 = c[0][0].sqrt();
                    let l10 = c[1][0] / l00;
                    let l11 = (c[1][1] - l10 * l10).sqrt();
                    [
                        self.mu[k][0] + l00 * z[0],
                        self.mu[k][1] + l10 * z[0] + l11 * z[1],
                    ]
                })
                .collect()
        }
    }

    fn moments(points: &[[f64; 2]]) -> ([f64; 2], [[f64; 2]; 2]) {
        let n = points.len() as f64;
        let m: [f64; 2] = std::array::from_fn(|d| points.iter().map(|p| p[d]).sum::<f64>() / n);
        let c = std::array::from_fn(|i| {
            std::array::from_fn(|j| {
                points
                    .iter()
                    .map(|p| (p[i] - m[i]) * (p[j] - m[j]))
                    .sum::<f64>()
                    / n
            })
        });
        (m, c)
    }

    fn close(got: ([f64; 2], [[f64; 2]; 2]), want: ([f64; 2], [[f64; 2]; 2]), tol: (f64, f64)) {
        for d in 0..2 {
            assert!(
                (got.0[d] - want.0[d]).abs() < tol.0,
                "mean {:?} vs {:?}",
                got.0,
                want.0
            );
            for e in 0..2 {
                assert!(
                    (got.1[d][e] - want.1[d][e]).abs() < tol.1,
                    "cov {:?} vs {:?}",
                    got.1,
                    want.1
                );
            }
        }
    }

    #[test]
    fn schedule_falls_from_one_to_almost_zero() {
        let s = Schedule::squared_cosine(TRAIN_STEPS);
        assert!(s.alpha_bar(0) > 0.999 && s.alpha_bar(TRAIN_STEPS - 1) < 1e-3);
        assert!((1..TRAIN_STEPS).all(|t| s.alpha_bar(t) < s.alpha_bar(t - 1)));
        assert_eq!(
            s.ddim_timesteps(10),
            vec![99, 89, 79, 69, 59, 49, 39, 29, 19, 9]
        );
    }

    /// DDIM samples of [`MIX`] in `steps` steps with the exact noise prediction.
    fn exact_samples(steps: usize, n: usize) -> Vec<[f64; 2]> {
        let sched = Schedule::squared_cosine(TRAIN_STEPS);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let x = Tensor::from_vec(normals(&mut rng, 2 * n), (n, 2), &Device::Cpu).unwrap();
        let out = ddim(&sched, steps, x, |x, t| {
            let a = sched.alpha_bar(t);
            let rows = x.to_vec2::<f64>()?;
            let e: Vec<f64> = rows.iter().flat_map(|r| MIX.eps([r[0], r[1]], a)).collect();
            Tensor::from_vec(e, (rows.len(), 2), &Device::Cpu)
        })
        .unwrap();
        out.to_vec2::<f64>()
            .unwrap()
            .iter()
            .map(|r| [r[0], r[1]])
            .collect()
    }

    #[test]
    fn ddim_with_the_exact_noise_recovers_a_known_mixture() {
        let n = 4000;
        let want = (MIX.mean(), MIX.covariance());
        // On the full schedule, the sampler reproduces the mixture's moments.
        let full = exact_samples(TRAIN_STEPS, n);
        close(moments(&full), want, (0.05, 0.05));
        let left = full.iter().filter(|p| p[0] < 0.0).count() as f64 / n as f64;
        assert!((left - MIX.w[0]).abs() < 0.04, "{left}");
        // In the shipped 10 steps, the mean holds and the spread shrinks a little (about 15 %
        // here): DDIM's large steps pull samples toward the modes' centres.
        let (m, c) = moments(&exact_samples(DEFAULT_STEPS_FOR_TESTS, n));
        close((m, want.1), want, (0.05, 1e-9));
        for (i, j) in [(0, 0), (1, 1)] {
            let ratio = c[i][j] / want.1[i][j];
            assert!(
                (0.75..1.0).contains(&ratio),
                "variance {i}: {ratio:.3} of the mixture's"
            );
        }
        let corr = c[0][1] / (c[0][0] * c[1][1]).sqrt();
        let want_corr = want.1[0][1] / (want.1[0][0] * want.1[1][1]).sqrt();
        assert!((corr - want_corr).abs() < 0.05, "{corr} vs {want_corr}");
    }

    #[test]
    fn a_trained_denoiser_samples_the_mixture_it_was_trained_on() {
        let sched = Schedule::squared_cosine(TRAIN_STEPS);
        let mut b = Builder::init(7, DType::F32);
        let den = Denoiser::new(&mut b, 2, 0).unwrap();
        let (params, _) = b.finish().unwrap();
        let mut opt = AdamW::new(
            params.into_iter().map(|(_, v)| v).collect(),
            ParamsAdamW {
                lr: 2e-3,
                weight_decay: 0.0,
                ..Default::default()
            },
        )
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let data = MIX.draw(&mut rng, 4096);
        let steps = 2000;
        for step in 0..steps {
            // Cosine decay of the learning rate, to settle the noise estimate.
            let cos = (std::f64::consts::PI * step as f64 / steps as f64).cos();
            opt.set_learning_rate(1e-4 + (2e-3 - 1e-4) * 0.5 * (1.0 + cos));
            let batch: Vec<f32> = (0..128)
                .flat_map(|i| data[(step * 128 + i) % data.len()].map(|v| v as f32))
                .collect();
            let y = Tensor::from_vec(batch, (128, 2), &Device::Cpu).unwrap();
            let loss = den.loss(&sched, &y, None, &mut rng).unwrap();
            opt.backward_step(&loss).unwrap();
        }
        let out = den
            .sample(&sched, TRAIN_STEPS, 3000, None, DType::F32, 1)
            .unwrap();
        let points: Vec<[f64; 2]> = out
            .to_vec2::<f32>()
            .unwrap()
            .iter()
            .map(|r| [r[0] as f64, r[1] as f64])
            .collect();
        // A small denoiser trained for seconds: the mean, both modes in about their
        // proportions, and the spread within 40 %.
        let (m, c) = moments(&points);
        let want = MIX.covariance();
        close((m, want), (MIX.mean(), want), (0.12, 1e-9));
        for d in 0..2 {
            let ratio = c[d][d] / want[d][d];
            assert!(
                (0.6..1.4).contains(&ratio),
                "variance {d}: {ratio:.3} of the mixture's"
            );
        }
        let left = points.iter().filter(|p| p[0] < 0.0).count() as f64 / points.len() as f64;
        assert!((left - MIX.w[0]).abs() < 0.1, "{left}");
    }
}
