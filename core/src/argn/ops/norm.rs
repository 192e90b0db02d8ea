//! Normalisations of `(B, C, spatial…)` maps, fused into single custom ops.
//!
//! - [`channel_layer_norm`]: LayerNorm over the channels of each pixel (ARGN's pre-norm before
//!   spatial and channel mixing), with a per-channel affine.
//! - [`batch_norm`]: per-channel normalisation with given statistics ([`BatchNormStats`]):
//!   batch statistics in training (the backward then runs through them), running statistics
//!   at inference (a fixed affine map).
//!
//! Composing these from candle's elementwise ops costs ~10 tensor passes forward and ~20
//! backward; each op here is one or two passes.

use super::{cpu_slice, float_dtype, input, output, Real};
use candle::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// Splits a `(B, C, …)` shape into (batch, channels, positions per channel).
fn bcn(dims: &[usize], op: &str) -> Result<(usize, usize, usize)> {
    if dims.len() < 2 {
        candle::bail!("{op}: expected (B, C, ...) input, got {dims:?}");
    }
    Ok((dims[0], dims[1], dims[2..].iter().product()))
}

fn check_affine(op: &str, c: usize, gamma: &Tensor, beta: &Tensor) -> Result<()> {
    if gamma.dims() != [c] || beta.dims() != [c] {
        candle::bail!(
            "{op}: gamma {:?} and beta {:?} must both have shape [{c}]",
            gamma.dims(),
            beta.dims()
        );
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// LayerNorm over channels

/// LayerNorm over dimension 1 of a `(B, C, …)` tensor: each position is normalised across its
/// C channels, then scaled by `gamma` and shifted by `beta` (both `(C,)`).
pub fn channel_layer_norm(x: &Tensor, gamma: &Tensor, beta: &Tensor, eps: f64) -> Result<Tensor> {
    let (_, c, _) = bcn(x.dims(), "channel_layer_norm")?;
    check_affine("channel_layer_norm", c, gamma, beta)?;
    x.contiguous()?.apply_op3(
        &gamma.contiguous()?,
        &beta.contiguous()?,
        ChannelLayerNorm { eps },
    )
}

struct ChannelLayerNorm {
    eps: f64,
}

/// Per-position mean and reciprocal standard deviation across channels of one image `(C, N)`.
fn ln_stats<T: Real>(x: &[T], c: usize, n: usize, eps: f64) -> (Vec<T>, Vec<T>) {
    let inv_c = T::from_f64(1.0 / c as f64);
    let mut mean = vec![T::zero(); n];
    for row in x.chunks(n) {
        mean.iter_mut().zip(row).for_each(|(m, &v)| *m += v);
    }
    mean.iter_mut().for_each(|m| *m *= inv_c);
    let mut rstd = vec![T::zero(); n];
    for row in x.chunks(n) {
        for ((s, &v), &m) in rstd.iter_mut().zip(row).zip(&mean) {
            let d = v - m;
            *s += d * d;
        }
    }
    let eps = T::from_f64(eps);
    rstd.iter_mut()
        .for_each(|s| *s = T::one() / (*s * inv_c + eps).sqrt());
    (mean, rstd)
}

fn ln_forward<T: Real>(x: &[T], gamma: &[T], beta: &[T], c: usize, n: usize, eps: f64) -> Vec<T> {
    let mut y = vec![T::zero(); x.len()];
    y.par_chunks_mut(c * n)
        .zip(x.par_chunks(c * n))
        .for_each(|(y, x)| {
            let (mean, rstd) = ln_stats(x, c, n, eps);
            for (ch, (yr, xr)) in y.chunks_mut(n).zip(x.chunks(n)).enumerate() {
                let (g, b) = (gamma[ch], beta[ch]);
                for (((yv, &xv), &m), &r) in yr.iter_mut().zip(xr).zip(&mean).zip(&rstd) {
                    *yv = (xv - m) * r * g + b;
                }
            }
        });
    y
}

fn ln_backward<T: Real>(
    x: &[T],
    gamma: &[T],
    dy: &[T],
    c: usize,
    n: usize,
    eps: f64,
) -> (Vec<T>, Vec<T>, Vec<T>) {
    let mut dx = vec![T::zero(); x.len()];
    let inv_c = T::from_f64(1.0 / c as f64);
    let partial: Vec<(Vec<T>, Vec<T>)> = dx
        .par_chunks_mut(c * n)
        .zip(x.par_chunks(c * n).zip(dy.par_chunks(c * n)))
        .map(|(dx, (x, dy))| {
            let (mean, rstd) = ln_stats(x, c, n, eps);
            let (mut dgamma, mut dbeta) = (vec![T::zero(); c], vec![T::zero(); c]);
            // sa = Σ_c γ dy, sb = Σ_c γ dy x̂ per position.
            let (mut sa, mut sb) = (vec![T::zero(); n], vec![T::zero(); n]);
            for (ch, (xr, dr)) in x.chunks(n).zip(dy.chunks(n)).enumerate() {
                let g = gamma[ch];
                let (mut dg, mut db) = (T::zero(), T::zero());
                for i in 0..n {
                    let xh = (xr[i] - mean[i]) * rstd[i];
                    dg += dr[i] * xh;
                    db += dr[i];
                    sa[i] += g * dr[i];
                    sb[i] += g * dr[i] * xh;
                }
                dgamma[ch] = dg;
                dbeta[ch] = db;
            }
            for (ch, (dxr, (xr, dr))) in dx
                .chunks_mut(n)
                .zip(x.chunks(n).zip(dy.chunks(n)))
                .enumerate()
            {
                let g = gamma[ch];
                for i in 0..n {
                    let xh = (xr[i] - mean[i]) * rstd[i];
                    dxr[i] = rstd[i] * (g * dr[i] - (sa[i] + xh * sb[i]) * inv_c);
                }
            }
            (dgamma, dbeta)
        })
        .collect();
    let (mut dgamma, mut dbeta) = (vec![T::zero(); c], vec![T::zero(); c]);
    for (g, b) in partial {
        dgamma.iter_mut().zip(&g).for_each(|(a, &v)| *a += v);
        dbeta.iter_mut().zip(&b).for_each(|(a, &v)| *a += v);
    }
    (dx, dgamma, dbeta)
}

impl CustomOp3 for ChannelLayerNorm {
    fn name(&self) -> &'static str {
        "argn-channel-layer-norm"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sg: &CpuStorage,
        lg: &Layout,
        sb: &CpuStorage,
        lb: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (_, c, n) = bcn(lx.dims(), "channel_layer_norm")?;
        let op = "channel_layer_norm";
        let out = match float_dtype(op, &[sx, sg, sb])? {
            candle::DType::F32 => output(ln_forward::<f32>(
                input(op, sx, lx)?,
                input(op, sg, lg)?,
                input(op, sb, lb)?,
                c,
                n,
                self.eps,
            )),
            _ => output(ln_forward::<f64>(
                input(op, sx, lx)?,
                input(op, sg, lg)?,
                input(op, sb, lb)?,
                c,
                n,
                self.eps,
            )),
        };
        Ok((out, lx.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        fn run<T: Real>(x: &Tensor, gamma: &Tensor, dy: &Tensor, eps: f64) -> Result<[Tensor; 3]> {
            let (_, c, n) = bcn(x.dims(), "channel_layer_norm")?;
            let dy = dy.contiguous()?;
            let (xs, xl) = x.storage_and_layout();
            let (gs, gl) = gamma.storage_and_layout();
            let (ds, dl) = dy.storage_and_layout();
            let (dx, dg, db) = ln_backward(
                cpu_slice::<T>(&xs, xl)?,
                cpu_slice::<T>(&gs, gl)?,
                cpu_slice::<T>(&ds, dl)?,
                c,
                n,
                eps,
            );
            let dev = x.device();
            Ok([
                Tensor::from_vec(dx, x.shape(), dev)?,
                Tensor::from_vec(dg, c, dev)?,
                Tensor::from_vec(db, c, dev)?,
            ])
        }
        let [dx, dg, db] = match x.dtype() {
            candle::DType::F32 => run::<f32>(x, gamma, grad, self.eps)?,
            _ => run::<f64>(x, gamma, grad, self.eps)?,
        };
        Ok((Some(dx), Some(dg), Some(db)))
    }
}

// ---------------------------------------------------------------------------------------------
// BatchNorm

/// Per-channel statistics a [`batch_norm`] normalises with.
#[derive(Debug, Clone, PartialEq)]
pub struct BatchNormStats {
    /// Mean per channel.
    pub mean: Vec<f64>,
    /// Biased variance per channel.
    pub var: Vec<f64>,
    /// The statistics are those of the input batch itself (training): gradients then flow
    /// through them. Otherwise they are constants (running statistics, inference).
    pub from_batch: bool,
}

impl BatchNormStats {
    /// Mean and biased variance of each channel of a `(B, C, …)` tensor.
    pub fn of_batch(x: &Tensor) -> Result<Self> {
        let (mean, var) = channel_moments(x)?;
        Ok(BatchNormStats {
            mean,
            var,
            from_batch: true,
        })
    }
}

/// Mean and biased variance of each channel of a `(B, C, …)` tensor, accumulated in f64.
pub(crate) fn channel_moments(x: &Tensor) -> Result<(Vec<f64>, Vec<f64>)> {
    fn run<T: Real>(x: &[T], b: usize, c: usize, n: usize) -> (Vec<f64>, Vec<f64>) {
        let count = (b * n) as f64;
        (0..c)
            .into_par_iter()
            .map(|ch| {
                let planes = || (0..b).map(|i| &x[(i * c + ch) * n..(i * c + ch + 1) * n]);
                let mean = planes()
                    .map(|p| p.iter().map(|v| v.to_f64()).sum::<f64>())
                    .sum::<f64>()
                    / count;
                let var = planes()
                    .map(|p| p.iter().map(|v| (v.to_f64() - mean).powi(2)).sum::<f64>())
                    .sum::<f64>()
                    / count;
                (mean, var)
            })
            .unzip()
    }
    let (b, c, n) = bcn(x.dims(), "batch_norm")?;
    let x = x.contiguous()?;
    let (s, l) = x.storage_and_layout();
    Ok(match x.dtype() {
        candle::DType::F32 => run(cpu_slice::<f32>(&s, l)?, b, c, n),
        candle::DType::F64 => run(cpu_slice::<f64>(&s, l)?, b, c, n),
        d => candle::bail!("batch_norm: only f32 and f64 are supported, got {d:?}"),
    })
}

/// BatchNorm of a `(B, C, …)` tensor with the given statistics and a per-channel affine:
/// `y = (x − mean) / √(var + eps) · gamma + beta`.
pub fn batch_norm(
    x: &Tensor,
    gamma: &Tensor,
    beta: &Tensor,
    stats: &BatchNormStats,
    eps: f64,
) -> Result<Tensor> {
    let (_, c, _) = bcn(x.dims(), "batch_norm")?;
    check_affine("batch_norm", c, gamma, beta)?;
    if stats.mean.len() != c || stats.var.len() != c {
        candle::bail!(
            "batch_norm: statistics for {} channels, input has {c}",
            stats.mean.len()
        );
    }
    let op = BatchNorm {
        mean: stats.mean.clone(),
        rstd: stats.var.iter().map(|v| 1.0 / (v + eps).sqrt()).collect(),
        from_batch: stats.from_batch,
    };
    x.contiguous()?
        .apply_op3(&gamma.contiguous()?, &beta.contiguous()?, op)
}

struct BatchNorm {
    mean: Vec<f64>,
    rstd: Vec<f64>,
    from_batch: bool,
}

impl BatchNorm {
    fn forward<T: Real>(&self, x: &[T], gamma: &[T], beta: &[T], c: usize, n: usize) -> Vec<T> {
        let mut y = vec![T::zero(); x.len()];
        y.par_chunks_mut(n)
            .zip(x.par_chunks(n))
            .enumerate()
            .for_each(|(plane, (y, x))| {
                let ch = plane % c;
                let scale = T::from_f64(self.rstd[ch]) * gamma[ch];
                let shift = beta[ch] - T::from_f64(self.mean[ch]) * scale;
                y.iter_mut()
                    .zip(x)
                    .for_each(|(y, &x)| *y = x * scale + shift);
            });
        y
    }

    fn backward<T: Real>(
        &self,
        x: &[T],
        gamma: &[T],
        dy: &[T],
        (b, c, n): (usize, usize, usize),
    ) -> (Vec<T>, Vec<T>, Vec<T>) {
        // Σ dy and Σ dy·x̂ per channel.
        let (sdy, sdyx): (Vec<f64>, Vec<f64>) = (0..c)
            .into_par_iter()
            .map(|ch| {
                let (m, r) = (self.mean[ch], self.rstd[ch]);
                let (mut s1, mut s2) = (0.0, 0.0);
                for i in 0..b {
                    let range = (i * c + ch) * n..(i * c + ch + 1) * n;
                    for (&xv, &dv) in x[range.clone()].iter().zip(&dy[range]) {
                        let d = dv.to_f64();
                        s1 += d;
                        s2 += d * (xv.to_f64() - m) * r;
                    }
                }
                (s1, s2)
            })
            .unzip();
        let count = (b * n) as f64;
        let mut dx = vec![T::zero(); x.len()];
        dx.par_chunks_mut(n)
            .zip(x.par_chunks(n).zip(dy.par_chunks(n)))
            .enumerate()
            .for_each(|(plane, (dx, (x, dy)))| {
                let ch = plane % c;
                let r = self.rstd[ch];
                let k = T::from_f64(r) * gamma[ch];
                if self.from_batch {
                    let m = T::from_f64(self.mean[ch]);
                    let a = T::from_f64(sdy[ch] / count);
                    let bb = T::from_f64(sdyx[ch] / count * r);
                    for ((d, &xv), &g) in dx.iter_mut().zip(x).zip(dy) {
                        *d = k * (g - a - (xv - m) * bb);
                    }
                } else {
                    dx.iter_mut().zip(dy).for_each(|(d, &g)| *d = k * g);
                }
            });
        let dgamma = sdyx.iter().map(|&v| T::from_f64(v)).collect();
        let dbeta = sdy.iter().map(|&v| T::from_f64(v)).collect();
        (dx, dgamma, dbeta)
    }
}

impl CustomOp3 for BatchNorm {
    fn name(&self) -> &'static str {
        "argn-batch-norm"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sg: &CpuStorage,
        lg: &Layout,
        sb: &CpuStorage,
        lb: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (_, c, n) = bcn(lx.dims(), "batch_norm")?;
        let op = "batch_norm";
        let out = match float_dtype(op, &[sx, sg, sb])? {
            candle::DType::F32 => output(self.forward::<f32>(
                input(op, sx, lx)?,
                input(op, sg, lg)?,
                input(op, sb, lb)?,
                c,
                n,
            )),
            _ => output(self.forward::<f64>(
                input(op, sx, lx)?,
                input(op, sg, lg)?,
                input(op, sb, lb)?,
                c,
                n,
            )),
        };
        Ok((out, lx.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        fn run<T: Real>(
            op: &BatchNorm,
            x: &Tensor,
            gamma: &Tensor,
            dy: &Tensor,
        ) -> Result<[Tensor; 3]> {
            let dims = bcn(x.dims(), "batch_norm")?;
            let dy = dy.contiguous()?;
            let (xs, xl) = x.storage_and_layout();
            let (gs, gl) = gamma.storage_and_layout();
            let (ds, dl) = dy.storage_and_layout();
            let (dx, dg, db) = op.backward(
                cpu_slice::<T>(&xs, xl)?,
                cpu_slice::<T>(&gs, gl)?,
                cpu_slice::<T>(&ds, dl)?,
                dims,
            );
            let dev = x.device();
            Ok([
                Tensor::from_vec(dx, x.shape(), dev)?,
                Tensor::from_vec(dg, dims.1, dev)?,
                Tensor::from_vec(db, dims.1, dev)?,
            ])
        }
        let [dx, dg, db] = match x.dtype() {
            candle::DType::F32 => run::<f32>(self, x, gamma, grad)?,
            _ => run::<f64>(self, x, gamma, grad)?,
        };
        Ok((Some(dx), Some(dg), Some(db)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::ops::gradcheck::{check_gradients, random_tensor};
    use candle::{DType, Device};

    #[test]
    fn layer_norm_normalises_each_position_over_channels() {
        let dev = Device::Cpu;
        let x = random_tensor((2, 5, 3, 4), -2.0, 3.0, 1, DType::F64, &dev);
        let g = Tensor::ones(5, DType::F64, &dev).unwrap();
        let b = Tensor::zeros(5, DType::F64, &dev).unwrap();
        let y = channel_layer_norm(&x, &g, &b, 0.0).unwrap();
        let mean = y.mean_keepdim(1).unwrap().abs().unwrap().max_all().unwrap();
        let var = y.sqr().unwrap().mean_keepdim(1).unwrap();
        assert!(mean.to_scalar::<f64>().unwrap() < 1e-12);
        for v in var.flatten_all().unwrap().to_vec1::<f64>().unwrap() {
            assert!((v - 1.0).abs() < 1e-10);
        }
    }

    #[test]
    fn layer_norm_gradient_check_f64() {
        let dev = Device::Cpu;
        let x = random_tensor((2, 6, 3, 5), -1.0, 1.0, 2, DType::F64, &dev);
        let g = random_tensor(6, 0.5, 1.5, 3, DType::F64, &dev);
        let b = random_tensor(6, -0.5, 0.5, 4, DType::F64, &dev);
        let err = check_gradients(
            &[x, g, b],
            |t| channel_layer_norm(&t[0], &t[1], &t[2], 1e-5),
            40,
        );
        assert!(err <= 1e-6, "relative gradient error {err}");
    }

    #[test]
    fn batch_norm_gradient_check_f64_both_modes() {
        let dev = Device::Cpu;
        let x = random_tensor((3, 4, 5, 5), -1.0, 2.0, 5, DType::F64, &dev);
        let g = random_tensor(4, 0.5, 1.5, 6, DType::F64, &dev);
        let b = random_tensor(4, -0.5, 0.5, 7, DType::F64, &dev);
        let train = check_gradients(
            &[x.clone(), g.clone(), b.clone()],
            |t| batch_norm(&t[0], &t[1], &t[2], &BatchNormStats::of_batch(&t[0])?, 1e-5),
            40,
        );
        assert!(
            train <= 1e-6,
            "batch statistics: relative gradient error {train}"
        );
        let fixed = BatchNormStats {
            mean: vec![0.1, -0.2, 0.3, 0.0],
            var: vec![1.0, 2.0, 0.5, 1.5],
            from_batch: false,
        };
        let eval = check_gradients(
            &[x, g, b],
            |t| batch_norm(&t[0], &t[1], &t[2], &fixed, 1e-5),
            40,
        );
        assert!(
            eval <= 1e-6,
            "running statistics: relative gradient error {eval}"
        );
    }

    #[test]
    fn batch_norm_output_has_zero_mean_unit_variance() {
        let dev = Device::Cpu;
        let x = random_tensor((4, 3, 6, 6), 2.0, 5.0, 8, DType::F32, &dev);
        let g = Tensor::ones(3, DType::F32, &dev).unwrap();
        let b = Tensor::zeros(3, DType::F32, &dev).unwrap();
        let y = batch_norm(&x, &g, &b, &BatchNormStats::of_batch(&x).unwrap(), 0.0).unwrap();
        let (mean, var) = channel_moments(&y).unwrap();
        assert!(mean.iter().all(|m| m.abs() < 1e-5), "{mean:?}");
        assert!(var.iter().all(|v| (v - 1.0).abs() < 1e-4), "{var:?}");
    }
}
