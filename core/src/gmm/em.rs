//! Expectation–maximisation for full-covariance mixtures, following scikit-learn's
//! `GaussianMixture` step for step (same initialisation from responsibilities, same `nk + 10ε`,
//! same lower bound and stopping rule), and the blocked E-step kernel shared with scoring.
//!
//! Layout for speed: samples are transposed block by block ([`Blocked`]: `BLOCK` samples,
//! dimension-major inside a block) and responsibilities are stored the same way
//! (component-major inside a block), so the inner loops run over contiguous samples and
//! vectorise. Blocks are processed in parallel with rayon; their partial sums are added in block
//! order, so results do not depend on the number of threads.

use rayon::prelude::*;

use super::chol::precision_cholesky;
use super::data::Data;
use super::error::{GmmError, Result};

/// Samples per block.
pub(crate) const BLOCK: usize = 256;

/// `ln(2π)`.
const LN_2PI: f64 = 1.837_877_066_409_345_5;

/// Samples transposed block by block: block `b` holds samples `b·BLOCK ..` as `d` rows of
/// `len` values (`len = BLOCK` except for the last block).
pub(crate) struct Blocked {
    n: usize,
    d: usize,
    xt: Vec<f64>,
}

impl Blocked {
    pub(crate) fn new(data: &Data) -> Self {
        let (n, d) = (data.n_samples(), data.dim());
        let mut xt = vec![0.0; n * d];
        for (bi, chunk) in xt.chunks_mut(d * BLOCK).enumerate() {
            let start = bi * BLOCK;
            let len = chunk.len() / d;
            for i in 0..len {
                let row = data.row(start + i);
                for (j, &v) in row.iter().enumerate() {
                    chunk[j * len + i] = v;
                }
            }
        }
        Blocked { n, d, xt }
    }

    fn blocks(&self) -> rayon::slice::Chunks<'_, f64> {
        self.xt.par_chunks(self.d * BLOCK)
    }
}

/// The parameters of a mixture in the flat layout the kernels use.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Params {
    pub k: usize,
    pub d: usize,
    /// `K`.
    pub weights: Vec<f64>,
    /// `K × D`.
    pub means: Vec<f64>,
    /// `K × D × D`.
    pub covariances: Vec<f64>,
    /// `K × D × D`, upper triangular (see [`super::chol`]).
    pub prec_chol: Vec<f64>,
    /// `K`: `log det P_k`.
    pub log_det: Vec<f64>,
}

impl Params {
    /// From weights, means and covariances: factorises every covariance.
    pub(crate) fn from_covariances(
        k: usize,
        d: usize,
        weights: Vec<f64>,
        means: Vec<f64>,
        covariances: Vec<f64>,
        context: &str,
    ) -> Result<Self> {
        let mut prec_chol = Vec::with_capacity(k * d * d);
        let mut log_det = Vec::with_capacity(k);
        for (c, cov) in covariances.chunks_exact(d * d).enumerate() {
            let (p, ld) =
                precision_cholesky(cov, d).ok_or_else(|| GmmError::SingularCovariance {
                    component: c,
                    context: context.to_string(),
                })?;
            prec_chol.extend_from_slice(&p);
            log_det.push(ld);
        }
        Ok(Params {
            k,
            d,
            weights,
            means,
            covariances,
            prec_chol,
            log_det,
        })
    }

    /// `ln w_k + log det P_k − ½ D ln 2π` for every component.
    fn constants(&self) -> Vec<f64> {
        let half = 0.5 * self.d as f64 * LN_2PI;
        self.weights
            .iter()
            .zip(&self.log_det)
            .map(|(w, ld)| w.ln() + ld - half)
            .collect()
    }
}

/// Scratch buffers of one block job.
struct Scratch {
    diff: Vec<f64>,
    y: Vec<f64>,
    q: Vec<f64>,
}

impl Scratch {
    fn new(d: usize) -> Self {
        Scratch {
            diff: vec![0.0; d * BLOCK],
            y: vec![0.0; BLOCK],
            q: vec![0.0; BLOCK],
        }
    }
}

/// `out[k·len + i] = ln w_k + ln N(x_i | μ_k, Σ_k)` for the samples of one block.
fn weighted_log_prob_block(
    p: &Params,
    consts: &[f64],
    xt: &[f64],
    len: usize,
    s: &mut Scratch,
    out: &mut [f64],
) {
    let d = p.d;
    let diff = &mut s.diff[..d * len];
    let y = &mut s.y[..len];
    let q = &mut s.q[..len];
    for k in 0..p.k {
        let mu = &p.means[k * d..(k + 1) * d];
        let pc = &p.prec_chol[k * d * d..(k + 1) * d * d];
        for (l, m) in mu.iter().enumerate() {
            let src = &xt[l * len..(l + 1) * len];
            for (o, x) in diff[l * len..(l + 1) * len].iter_mut().zip(src) {
                *o = x - m;
            }
        }
        q.fill(0.0);
        for j in 0..d {
            // y = Σ_{l ≤ j} diff_l · P[l][j]  (a column of Pᵀ (x − μ)).
            let c0 = pc[j];
            for (o, x) in y.iter_mut().zip(&diff[..len]) {
                *o = x * c0;
            }
            for l in 1..=j {
                let c = pc[l * d + j];
                for (o, x) in y.iter_mut().zip(&diff[l * len..(l + 1) * len]) {
                    *o += x * c;
                }
            }
            for (acc, v) in q.iter_mut().zip(y.iter()) {
                *acc += v * v;
            }
        }
        let ck = consts[k];
        for (o, qi) in out[k * len..(k + 1) * len].iter_mut().zip(q.iter()) {
            *o = ck - 0.5 * qi;
        }
    }
}

/// In place: weighted log-probabilities (`K × len`) → responsibilities; returns `Σ_i ln p(x_i)`.
fn normalise_block(k: usize, len: usize, wlp: &mut [f64], lse: &mut [f64]) -> f64 {
    let lse = &mut lse[..len];
    lse.copy_from_slice(&wlp[..len]);
    for c in 1..k {
        for (m, v) in lse.iter_mut().zip(&wlp[c * len..(c + 1) * len]) {
            *m = m.max(*v);
        }
    }
    // wlp ← exp(wlp − max); lse ← Σ exp(...)
    let max: Vec<f64> = lse.to_vec();
    lse.fill(0.0);
    for c in 0..k {
        for ((v, s), m) in wlp[c * len..(c + 1) * len]
            .iter_mut()
            .zip(lse.iter_mut())
            .zip(&max)
        {
            *v = (*v - m).exp();
            *s += *v;
        }
    }
    let mut total = 0.0;
    for (s, m) in lse.iter_mut().zip(&max) {
        let inv = 1.0 / *s;
        total += m + s.ln();
        *s = inv;
    }
    for c in 0..k {
        for (v, inv) in wlp[c * len..(c + 1) * len].iter_mut().zip(lse.iter()) {
            *v *= inv;
        }
    }
    total
}

/// Per-sample `ln p(x_i)` (log-sum-exp over components) for any data set.
pub(crate) fn score_samples(p: &Params, data: &Data) -> Vec<f64> {
    let blocked = Blocked::new(data);
    let consts = p.constants();
    let d = p.d;
    let mut out = vec![0.0; data.n_samples()];
    blocked
        .blocks()
        .zip(out.par_chunks_mut(BLOCK))
        .for_each(|(xt, o)| {
            let len = xt.len() / d;
            let mut s = Scratch::new(d);
            let mut wlp = vec![0.0; p.k * len];
            weighted_log_prob_block(p, &consts, xt, len, &mut s, &mut wlp);
            for (i, oi) in o.iter_mut().enumerate() {
                let m = (0..p.k).map(|c| wlp[c * len + i]).fold(f64::MIN, f64::max);
                let sum: f64 = (0..p.k).map(|c| (wlp[c * len + i] - m).exp()).sum();
                *oi = m + sum.ln();
            }
        });
    out
}

/// Row-major `n × K` responsibilities for any data set.
pub(crate) fn responsibilities(p: &Params, data: &Data) -> Vec<f64> {
    let blocked = Blocked::new(data);
    let consts = p.constants();
    let (d, k) = (p.d, p.k);
    let mut out = vec![0.0; data.n_samples() * k];
    blocked
        .blocks()
        .zip(out.par_chunks_mut(BLOCK * k))
        .for_each(|(xt, o)| {
            let len = xt.len() / d;
            let mut s = Scratch::new(d);
            let mut wlp = vec![0.0; k * len];
            let mut lse = vec![0.0; len];
            weighted_log_prob_block(p, &consts, xt, len, &mut s, &mut wlp);
            normalise_block(k, len, &mut wlp, &mut lse);
            for i in 0..len {
                for c in 0..k {
                    o[i * k + c] = wlp[c * len + i];
                }
            }
        });
    out
}

/// Sufficient statistics of one block: `Σ r`, `Σ r x` (and, from the E-step, `Σ ln p(x)`).
struct Stats {
    log_lik: f64,
    nk: Vec<f64>,
    sx: Vec<f64>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (a4, ar) = a.split_at(a.len() / 4 * 4);
    let (b4, br) = b.split_at(a4.len());
    for (ca, cb) in a4.chunks_exact(4).zip(b4.chunks_exact(4)) {
        for t in 0..4 {
            acc[t] += ca[t] * cb[t];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ar.iter().zip(br) {
        tail += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + tail
}

fn sum(a: &[f64]) -> f64 {
    let mut acc = [0.0f64; 4];
    let (a4, ar) = a.split_at(a.len() / 4 * 4);
    for c in a4.chunks_exact(4) {
        for t in 0..4 {
            acc[t] += c[t];
        }
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3]) + ar.iter().sum::<f64>()
}

fn block_stats(k: usize, d: usize, xt: &[f64], len: usize, resp: &[f64]) -> (Vec<f64>, Vec<f64>) {
    let mut nk = vec![0.0; k];
    let mut sx = vec![0.0; k * d];
    for c in 0..k {
        let r = &resp[c * len..(c + 1) * len];
        nk[c] = sum(r);
        for l in 0..d {
            sx[c * d + l] = dot(r, &xt[l * len..(l + 1) * len]);
        }
    }
    (nk, sx)
}

/// Σ_i r_ik (x_i − μ_k)(x_i − μ_k)ᵀ of one block, upper triangles (`K × D × D`).
fn block_scatter(
    k: usize,
    d: usize,
    means: &[f64],
    xt: &[f64],
    len: usize,
    resp: &[f64],
    diff: &mut [f64],
    wdiff: &mut [f64],
) -> Vec<f64> {
    let mut acc = vec![0.0; k * d * d];
    let diff = &mut diff[..d * len];
    let wdiff = &mut wdiff[..d * len];
    for c in 0..k {
        let r = &resp[c * len..(c + 1) * len];
        for l in 0..d {
            let m = means[c * d + l];
            let src = &xt[l * len..(l + 1) * len];
            let dl = &mut diff[l * len..(l + 1) * len];
            let wl = &mut wdiff[l * len..(l + 1) * len];
            for (((o, w), x), ri) in dl.iter_mut().zip(wl.iter_mut()).zip(src).zip(r) {
                *o = x - m;
                *w = *o * ri;
            }
        }
        let a = &mut acc[c * d * d..(c + 1) * d * d];
        for l in 0..d {
            let wl = &wdiff[l * len..(l + 1) * len];
            for m in l..d {
                a[l * d + m] = dot(wl, &diff[m * len..(m + 1) * len]);
            }
        }
    }
    acc
}

/// How the M-step normalises the weights: the initial step divides `nk` by `n`, the loop's
/// steps by `Σ nk` (exactly as scikit-learn).
#[derive(Clone, Copy)]
enum WeightNorm {
    BySampleCount,
    BySum,
}

/// EM over one data set; owns the blocked samples and the responsibilities buffer.
pub(crate) struct Em {
    blocked: Blocked,
    k: usize,
    reg_covar: f64,
    /// Block-major responsibilities: block `b` holds `K × len` values.
    resp: Vec<f64>,
}

/// What one EM run returns.
pub(crate) struct EmRun {
    pub params: Params,
    pub converged: bool,
    pub n_iter: usize,
    pub lower_bound: f64,
}

impl Em {
    pub(crate) fn new(data: &Data, k: usize, reg_covar: f64) -> Self {
        let n = data.n_samples();
        Em {
            blocked: Blocked::new(data),
            k,
            reg_covar,
            resp: vec![0.0; n * k],
        }
    }

    /// Load row-major `n × K` responsibilities into the blocked buffer.
    pub(crate) fn set_responsibilities(&mut self, resp_rows: &[f64]) {
        let k = self.k;
        for (bi, chunk) in self.resp.chunks_mut(k * BLOCK).enumerate() {
            let len = chunk.len() / k;
            for i in 0..len {
                for c in 0..k {
                    chunk[c * len + i] = resp_rows[(bi * BLOCK + i) * k + c];
                }
            }
        }
    }

    /// E-step: responsibilities into `self.resp`; returns the mean log-likelihood and the
    /// statistics for the M-step.
    fn e_step(&mut self, p: &Params) -> (f64, Vec<f64>, Vec<f64>) {
        let (k, d, n) = (self.k, self.blocked.d, self.blocked.n);
        let consts = p.constants();
        let parts: Vec<Stats> = self
            .blocked
            .blocks()
            .zip(self.resp.par_chunks_mut(k * BLOCK))
            .map(|(xt, r)| {
                let len = xt.len() / d;
                let mut s = Scratch::new(d);
                let mut lse = vec![0.0; len];
                weighted_log_prob_block(p, &consts, xt, len, &mut s, r);
                let log_lik = normalise_block(k, len, r, &mut lse);
                let (nk, sx) = block_stats(k, d, xt, len, r);
                Stats { log_lik, nk, sx }
            })
            .collect();
        let (ll, nk, sx) = reduce(parts, k, d);
        (ll / n as f64, nk, sx)
    }

    /// Statistics of the responsibilities currently in `self.resp` (for the initial M-step).
    fn stats(&self) -> (Vec<f64>, Vec<f64>) {
        let (k, d) = (self.k, self.blocked.d);
        let parts: Vec<Stats> = self
            .blocked
            .blocks()
            .zip(self.resp.par_chunks(k * BLOCK))
            .map(|(xt, r)| {
                let len = xt.len() / d;
                let (nk, sx) = block_stats(k, d, xt, len, r);
                Stats {
                    log_lik: 0.0,
                    nk,
                    sx,
                }
            })
            .collect();
        let (_, nk, sx) = reduce(parts, k, d);
        (nk, sx)
    }

    /// M-step from the responsibilities in `self.resp` and their statistics.
    fn m_step(
        &self,
        mut nk: Vec<f64>,
        sx: Vec<f64>,
        norm: WeightNorm,
        iteration: usize,
    ) -> Result<Params> {
        let (k, d, n) = (self.k, self.blocked.d, self.blocked.n);
        for v in &mut nk {
            *v += 10.0 * f64::EPSILON;
        }
        let mut means = sx;
        for c in 0..k {
            for v in &mut means[c * d..(c + 1) * d] {
                *v /= nk[c];
            }
        }
        let parts: Vec<Vec<f64>> = self
            .blocked
            .blocks()
            .zip(self.resp.par_chunks(k * BLOCK))
            .map(|(xt, r)| {
                let len = xt.len() / d;
                let mut diff = vec![0.0; d * len];
                let mut wdiff = vec![0.0; d * len];
                block_scatter(k, d, &means, xt, len, r, &mut diff, &mut wdiff)
            })
            .collect();
        let mut cov = vec![0.0; k * d * d];
        for part in &parts {
            for (a, b) in cov.iter_mut().zip(part) {
                *a += b;
            }
        }
        for c in 0..k {
            let m = &mut cov[c * d * d..(c + 1) * d * d];
            for l in 0..d {
                for j in l..d {
                    let v = m[l * d + j] / nk[c];
                    m[l * d + j] = v;
                    m[j * d + l] = v;
                }
                m[l * d + l] += self.reg_covar;
            }
        }
        let total = match norm {
            WeightNorm::BySampleCount => n as f64,
            WeightNorm::BySum => nk.iter().sum(),
        };
        let weights = nk.iter().map(|v| v / total).collect();
        let context = if iteration == 0 {
            " in the initial M-step".to_string()
        } else {
            format!(" at EM iteration {iteration}")
        };
        Params::from_covariances(k, d, weights, means, cov, &context)
    }

    /// One EM run from the responsibilities in `self.resp` (scikit-learn's `_initialize`, then
    /// its loop): stops when the mean log-likelihood changes by less than `tol`.
    pub(crate) fn run(&mut self, tol: f64, max_iter: usize) -> Result<EmRun> {
        let (nk, sx) = self.stats();
        let mut params = self.m_step(nk, sx, WeightNorm::BySampleCount, 0)?;
        let mut lower_bound = f64::NEG_INFINITY;
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=max_iter {
            n_iter = it;
            let prev = lower_bound;
            let (ll, nk, sx) = self.e_step(&params);
            if !ll.is_finite() {
                return Err(GmmError::Degenerate {
                    reason: format!("log-likelihood is {ll} at EM iteration {it}"),
                });
            }
            params = self.m_step(nk, sx, WeightNorm::BySum, it)?;
            lower_bound = ll;
            if (lower_bound - prev).abs() < tol {
                converged = true;
                break;
            }
        }
        Ok(EmRun {
            params,
            converged,
            n_iter,
            lower_bound,
        })
    }
}

fn reduce(parts: Vec<Stats>, k: usize, d: usize) -> (f64, Vec<f64>, Vec<f64>) {
    let mut ll = 0.0;
    let mut nk = vec![0.0; k];
    let mut sx = vec![0.0; k * d];
    for p in parts {
        ll += p.log_lik;
        for (a, b) in nk.iter_mut().zip(&p.nk) {
            *a += b;
        }
        for (a, b) in sx.iter_mut().zip(&p.sx) {
            *a += b;
        }
    }
    (ll, nk, sx)
}
