//! Expectation–maximisation for full-covariance mixtures, following scikit-learn's
//! `GaussianMixture` step for step (same initialisation from responsibilities, same `nk + 10ε`,
//! same lower bound and stopping rule), and the blocked E-step kernel shared with scoring.
//!
//! Layout for speed: samples are transposed block by block ([`Blocked`]: `BLOCK` samples,
//! dimension-major inside a block) and responsibilities are stored the same way
//! (component-major inside a block), so the inner loops run over contiguous samples and
//! vectorise. Blocks are processed in parallel with rayon; their partial sums are added in block
//! order, so results do not depend on the number of threads.
//!
//! One pass per iteration: the E-step also sums the moments of every component about its
//! *current* mean `m` (`Σr`, `Σr(x−m)`, `Σr(x−m)(x−m)ᵀ`), and the M-step shifts them to the new
//! mean `μ` exactly (`S − sδᵀ − δsᵀ + nk·δδᵀ`, `δ = μ − m`). That equals scikit-learn's
//! two-pass formula in exact arithmetic; when a mean moves so far that the shift would cost
//! precision (`|δ|² > 10³ · min variance`), the scatter is recomputed about `μ` in a second pass.
//! The initial M-step (from given responsibilities) always uses two passes.

use rayon::prelude::*;

use super::chol::precision_cholesky;
use super::data::Data;
use super::error::{GmmError, Result};

/// Samples per block.
pub(crate) const BLOCK: usize = 128;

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

/// Samples per inner-loop chunk (8 independent lanes keep the add chains busy).
const LANES: usize = 8;

/// Scratch buffers of one block job.
struct Scratch {
    /// `K × D × BLOCK`: `x − μ_k` for every component.
    diff: Vec<f64>,
    /// `D × BLOCK`: responsibility-weighted differences.
    w: Vec<f64>,
    /// `BLOCK`: per-sample maxima / sums in the log-sum-exp.
    lse: Vec<f64>,
    /// `BLOCK`.
    max: Vec<f64>,
}

impl Scratch {
    fn new(k: usize, d: usize) -> Self {
        Scratch {
            diff: vec![0.0; k * d * BLOCK],
            w: vec![0.0; d * BLOCK],
            lse: vec![0.0; BLOCK],
            max: vec![0.0; BLOCK],
        }
    }
}

/// `diff[l·len + i] = x_i[l] − mu[l]`.
#[inline(always)]
fn fill_diff(mu: &[f64], xt: &[f64], len: usize, diff: &mut [f64]) {
    for (l, m) in mu.iter().enumerate() {
        let src = &xt[l * len..(l + 1) * len];
        for (o, x) in diff[l * len..(l + 1) * len].iter_mut().zip(src) {
            *o = x - m;
        }
    }
}

/// `q[i] = |Pᵀ diff_i|²` for the `len` samples of `diff` (`D × len`).
#[inline(always)]
fn quad_form(d: usize, pc: &[f64], diff: &[f64], len: usize, q: &mut [f64]) {
    let full = len / LANES * LANES;
    for i0 in (0..full).step_by(LANES) {
        let mut qv = [0.0f64; LANES];
        for j in 0..d {
            // y = Σ_{l ≤ j} diff_l · P[l][j]: one entry of Pᵀ (x − μ), for LANES samples.
            let mut yv = [0.0f64; LANES];
            for l in 0..=j {
                let c = pc[l * d + j];
                let src = &diff[l * len + i0..l * len + i0 + LANES];
                for (y, x) in yv.iter_mut().zip(src) {
                    *y += x * c;
                }
            }
            for (qq, y) in qv.iter_mut().zip(&yv) {
                *qq += y * y;
            }
        }
        q[i0..i0 + LANES].copy_from_slice(&qv);
    }
    for (i, qi) in q.iter_mut().enumerate().take(len).skip(full) {
        let mut acc = 0.0;
        for j in 0..d {
            let mut y = 0.0;
            for l in 0..=j {
                y += diff[l * len + i] * pc[l * d + j];
            }
            acc += y * y;
        }
        *qi = acc;
    }
}

/// `out[k·len + i] = ln w_k + ln N(x_i | μ_k, Σ_k)`; leaves `x − μ_k` in `s.diff`.
#[inline(always)]
fn weighted_log_prob_block(
    p: &Params,
    consts: &[f64],
    xt: &[f64],
    len: usize,
    s: &mut Scratch,
    out: &mut [f64],
) {
    let d = p.d;
    for k in 0..p.k {
        let diff = &mut s.diff[k * d * len..(k + 1) * d * len];
        fill_diff(&p.means[k * d..(k + 1) * d], xt, len, diff);
        let o = &mut out[k * len..(k + 1) * len];
        quad_form(d, &p.prec_chol[k * d * d..(k + 1) * d * d], diff, len, o);
        let ck = consts[k];
        for v in o.iter_mut() {
            *v = ck - 0.5 * *v;
        }
    }
}

/// `eˣ` for `x ≤ 0` (0 below −708), to about 1 ulp; branch-free so that loops over it
/// vectorise: `x = n ln 2 + r`, `|r| ≤ ln 2 / 2`, a degree-13 Taylor polynomial for `eʳ`, and
/// `2ⁿ` built from its bits.
#[inline(always)]
fn exp_nonpositive(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2_HI: f64 = 6.931_471_803_691_238e-1;
    const LN2_LO: f64 = 1.908_214_929_270_587_7e-10;
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5 · 2⁵², rounds to an integer
    let xc = x.max(-708.0);
    let t = xc * LOG2E + SHIFT;
    let n = t - SHIFT;
    let r = (xc - n * LN2_HI) - n * LN2_LO;
    let mut p = 1.0 / 6_227_020_800.0; // 1/13!
    for c in [
        1.0 / 479_001_600.0,
        1.0 / 39_916_800.0,
        1.0 / 3_628_800.0,
        1.0 / 362_880.0,
        1.0 / 40_320.0,
        1.0 / 5_040.0,
        1.0 / 720.0,
        1.0 / 120.0,
        1.0 / 24.0,
        1.0 / 6.0,
        0.5,
        1.0,
        1.0,
    ] {
        p = p * r + c;
    }
    // The low bits of t hold n; shift (n + 1023) into the exponent field.
    let scale = f64::from_bits((t.to_bits().wrapping_add(1023)) << 52);
    let v = p * scale;
    if x < -708.0 {
        0.0
    } else {
        v
    }
}

/// In place: weighted log-probabilities (`K × len`) → responsibilities; returns `Σ_i ln p(x_i)`.
#[inline(always)]
fn normalise_block(k: usize, len: usize, wlp: &mut [f64], s: &mut Scratch) -> f64 {
    let max = &mut s.max[..len];
    let sum = &mut s.lse[..len];
    max.copy_from_slice(&wlp[..len]);
    for c in 1..k {
        for (m, v) in max.iter_mut().zip(&wlp[c * len..(c + 1) * len]) {
            *m = m.max(*v);
        }
    }
    sum.fill(0.0);
    for c in 0..k {
        for ((v, sm), m) in wlp[c * len..(c + 1) * len]
            .iter_mut()
            .zip(sum.iter_mut())
            .zip(max.iter())
        {
            *v = exp_nonpositive(*v - m);
            *sm += *v;
        }
    }
    let mut total = 0.0;
    for (sm, m) in sum.iter_mut().zip(max.iter()) {
        total += m + sm.ln();
        *sm = 1.0 / *sm;
    }
    for c in 0..k {
        for (v, inv) in wlp[c * len..(c + 1) * len].iter_mut().zip(sum.iter()) {
            *v *= inv;
        }
    }
    total
}

/// Per-sample `ln p(x_i)` (log-sum-exp over components) for any data set.
pub(crate) fn score_samples(p: &Params, data: &Data) -> Vec<f64> {
    let blocked = Blocked::new(data);
    let consts = p.constants();
    let (d, k) = (p.d, p.k);
    let mut out = vec![0.0; data.n_samples()];
    blocked
        .blocks()
        .zip(out.par_chunks_mut(BLOCK))
        .for_each_init(
            || (Scratch::new(k, d), vec![0.0; k * BLOCK]),
            |(s, wlp), (xt, o)| {
                let len = xt.len() / d;
                let wlp = &mut wlp[..k * len];
                weighted_log_prob_block(p, &consts, xt, len, s, wlp);
                for (i, oi) in o.iter_mut().enumerate() {
                    let m = (0..k).map(|c| wlp[c * len + i]).fold(f64::MIN, f64::max);
                    let sum: f64 = (0..k).map(|c| (wlp[c * len + i] - m).exp()).sum();
                    *oi = m + sum.ln();
                }
            },
        );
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
        .for_each_init(
            || (Scratch::new(k, d), vec![0.0; k * BLOCK]),
            |(s, wlp), (xt, o)| {
                let len = xt.len() / d;
                let wlp = &mut wlp[..k * len];
                weighted_log_prob_block(p, &consts, xt, len, s, wlp);
                normalise_block(k, len, wlp, s);
                for i in 0..len {
                    for c in 0..k {
                        o[i * k + c] = wlp[c * len + i];
                    }
                }
            },
        );
    out
}

/// `Σ a_i b_i` with `LANES` independent partial sums.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let (mut lo, mut hi) = ([0.0f64; 4], [0.0f64; 4]);
    let full = a.len() / LANES * LANES;
    for (ca, cb) in a[..full]
        .chunks_exact(LANES)
        .zip(b[..full].chunks_exact(LANES))
    {
        for t in 0..4 {
            lo[t] += ca[t] * cb[t];
        }
        for t in 0..4 {
            hi[t] += ca[4 + t] * cb[4 + t];
        }
    }
    let mut tail = 0.0;
    for (x, y) in a[full..].iter().zip(&b[full..]) {
        tail += x * y;
    }
    reduce8(lo, hi) + tail
}

/// `Σ lo + Σ hi` in a fixed order.
#[inline(always)]
fn reduce8(lo: [f64; 4], hi: [f64; 4]) -> f64 {
    let v = [lo[0] + hi[0], lo[1] + hi[1], lo[2] + hi[2], lo[3] + hi[3]];
    (v[0] + v[2]) + (v[1] + v[3])
}

/// `Σ a_i` with `LANES` independent partial sums.
#[inline(always)]
fn sum(a: &[f64]) -> f64 {
    let (mut lo, mut hi) = ([0.0f64; 4], [0.0f64; 4]);
    let full = a.len() / LANES * LANES;
    for c in a[..full].chunks_exact(LANES) {
        for t in 0..4 {
            lo[t] += c[t];
        }
        for t in 0..4 {
            hi[t] += c[4 + t];
        }
    }
    reduce8(lo, hi) + a[full..].iter().sum::<f64>()
}

/// Moments of one component about a reference point `m`, summed over samples:
/// `nk = Σ r`, `s = Σ r (x − m)`, `S = Σ r (x − m)(x − m)ᵀ` (upper triangle).
struct Moments<'a> {
    nk: &'a mut f64,
    s: &'a mut [f64],
    scatter: &'a mut [f64],
}

/// Add one block's moments (`r`: `len` responsibilities, `diff`: `D × len` of `x − m`).
#[inline(always)]
fn accumulate(d: usize, len: usize, r: &[f64], diff: &[f64], w: &mut [f64], out: Moments<'_>) {
    *out.nk += sum(r);
    let w = &mut w[..d * len];
    for l in 0..d {
        for ((o, x), ri) in w[l * len..(l + 1) * len]
            .iter_mut()
            .zip(&diff[l * len..(l + 1) * len])
            .zip(r)
        {
            *o = x * ri;
        }
        out.s[l] += sum(&w[l * len..(l + 1) * len]);
    }
    for l in 0..d {
        let wl = &w[l * len..(l + 1) * len];
        for m in l..d {
            out.scatter[l * d + m] += dot(wl, &diff[m * len..(m + 1) * len]);
        }
    }
}

/// Moments of all components, flat: `[log_lik, nk (K), s (K·D), S (K·D·D)]`.
struct Sums {
    k: usize,
    d: usize,
    v: Vec<f64>,
}

impl Sums {
    fn new(k: usize, d: usize) -> Self {
        Sums {
            k,
            d,
            v: vec![0.0; 1 + k + k * d + k * d * d],
        }
    }
    fn log_lik(&self) -> f64 {
        self.v[0]
    }
    fn nk(&self, c: usize) -> f64 {
        self.v[1 + c]
    }
    fn s(&self, c: usize) -> &[f64] {
        let o = 1 + self.k + c * self.d;
        &self.v[o..o + self.d]
    }
    fn scatter(&self, c: usize) -> &[f64] {
        let dd = self.d * self.d;
        let o = 1 + self.k + self.k * self.d + c * dd;
        &self.v[o..o + dd]
    }
    fn moments(&mut self, c: usize) -> Moments<'_> {
        let (k, d) = (self.k, self.d);
        let (head, rest) = self.v.split_at_mut(1 + k);
        let (s, scatter) = rest.split_at_mut(k * d);
        Moments {
            nk: &mut head[1 + c],
            s: &mut s[c * d..(c + 1) * d],
            scatter: &mut scatter[c * d * d..(c + 1) * d * d],
        }
    }
    /// Add another block's sums (in block order, so results do not depend on threads).
    fn add(mut self, other: &Sums) -> Self {
        for (a, b) in self.v.iter_mut().zip(&other.v) {
            *a += b;
        }
        self
    }
}

/// One E-step block: responsibilities into `r` (`K × len`), and the moments about the current
/// means for the M-step.
#[inline(always)]
fn e_block_generic(p: &Params, consts: &[f64], xt: &[f64], s: &mut Scratch, r: &mut [f64]) -> Sums {
    let (k, d) = (p.k, p.d);
    let len = xt.len() / d;
    weighted_log_prob_block(p, consts, xt, len, s, r);
    let mut sums = Sums::new(k, d);
    sums.v[0] = normalise_block(k, len, r, s);
    for c in 0..k {
        let diff = &s.diff[c * d * len..(c + 1) * d * len];
        let rc = &r[c * len..(c + 1) * len];
        accumulate(d, len, rc, diff, &mut s.w, sums.moments(c));
    }
    sums
}

/// [`e_block_generic`] compiled for AVX2: the same operations in the same order (no FMA), so
/// the results are bit-identical, only wider vectors.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn e_block_avx2(p: &Params, consts: &[f64], xt: &[f64], s: &mut Scratch, r: &mut [f64]) -> Sums {
    e_block_generic(p, consts, xt, s, r)
}

fn e_block(p: &Params, consts: &[f64], xt: &[f64], s: &mut Scratch, r: &mut [f64]) -> Sums {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        // SAFETY: the running CPU supports AVX2, checked just above.
        return unsafe { e_block_avx2(p, consts, xt, s, r) };
    }
    e_block_generic(p, consts, xt, s, r)
}

/// How the M-step normalises the weights: the initial step divides `nk` by `n`, the loop's
/// steps by `Σ nk` (exactly as scikit-learn).
#[derive(Clone, Copy)]
enum WeightNorm {
    BySampleCount,
    BySum,
}

/// The shifted covariance formula loses about `ε·|δ|²/σ²` relative precision when the mean moves
/// by `δ`; past this ratio the scatter is recomputed about the new means.
const SHIFT_GUARD: f64 = 1e3;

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

    /// E-step: responsibilities into `self.resp`, fused with the M-step's moments about the
    /// current means (one pass over the data).
    fn e_step(&mut self, p: &Params) -> Sums {
        let (k, d) = (self.k, self.blocked.d);
        let consts = p.constants();
        let parts: Vec<Sums> = self
            .blocked
            .blocks()
            .zip(self.resp.par_chunks_mut(k * BLOCK))
            .map_init(
                || Scratch::new(k, d),
                |s, (xt, r)| e_block(p, &consts, xt, s, r),
            )
            .collect();
        parts.iter().fold(Sums::new(k, d), Sums::add)
    }

    /// Moments of the responsibilities in `self.resp` about `reference` (`K × D`).
    fn moments_about(&self, reference: &[f64]) -> Sums {
        let (k, d) = (self.k, self.blocked.d);
        let parts: Vec<Sums> = self
            .blocked
            .blocks()
            .zip(self.resp.par_chunks(k * BLOCK))
            .map_init(
                || Scratch::new(k, d),
                |s, (xt, r)| {
                    let len = xt.len() / d;
                    let mut sums = Sums::new(k, d);
                    for c in 0..k {
                        let diff = &mut s.diff[..d * len];
                        fill_diff(&reference[c * d..(c + 1) * d], xt, len, diff);
                        let rc = &r[c * len..(c + 1) * len];
                        accumulate(d, len, rc, &s.diff[..d * len], &mut s.w, sums.moments(c));
                    }
                    sums
                },
            )
            .collect();
        parts.iter().fold(Sums::new(k, d), Sums::add)
    }

    /// `μ_k = Σ r x / (nk + 10ε)` from moments about `reference`.
    fn means(&self, reference: &[f64], sums: &Sums) -> Vec<f64> {
        let d = self.blocked.d;
        let mut means = vec![0.0; self.k * d];
        for c in 0..self.k {
            let nk = sums.nk(c);
            let nkp = nk + 10.0 * f64::EPSILON;
            for l in 0..d {
                means[c * d + l] = (sums.s(c)[l] + nk * reference[c * d + l]) / nkp;
            }
        }
        means
    }

    /// `Σ_k = Σ r (x − μ_k)(x − μ_k)ᵀ / (nk + 10ε) + reg_covar·I` from moments about
    /// `reference` (shifted by `δ = μ − reference`); also whether the shift lost precision.
    fn covariances(&self, reference: &[f64], sums: &Sums, means: &[f64]) -> (Vec<f64>, bool) {
        let d = self.blocked.d;
        let mut cov = vec![0.0; self.k * d * d];
        let mut lossy = false;
        let mut delta = vec![0.0; d];
        for c in 0..self.k {
            let nk = sums.nk(c);
            let nkp = nk + 10.0 * f64::EPSILON;
            for l in 0..d {
                delta[l] = means[c * d + l] - reference[c * d + l];
            }
            let (s, sc) = (sums.s(c), sums.scatter(c));
            let m = &mut cov[c * d * d..(c + 1) * d * d];
            let mut min_var = f64::INFINITY;
            for l in 0..d {
                for j in l..d {
                    let v = (sc[l * d + j] - s[l] * delta[j] - delta[l] * s[j]
                        + nk * delta[l] * delta[j])
                        / nkp;
                    m[l * d + j] = v;
                    m[j * d + l] = v;
                }
                m[l * d + l] += self.reg_covar;
                min_var = min_var.min(m[l * d + l]);
            }
            let shift: f64 = delta.iter().map(|x| x * x).sum();
            if shift > SHIFT_GUARD * min_var {
                lossy = true;
            }
        }
        (cov, lossy)
    }

    fn params(
        &self,
        sums: &Sums,
        means: Vec<f64>,
        cov: Vec<f64>,
        norm: WeightNorm,
        iteration: usize,
    ) -> Result<Params> {
        let (k, d, n) = (self.k, self.blocked.d, self.blocked.n);
        let nk: Vec<f64> = (0..k).map(|c| sums.nk(c) + 10.0 * f64::EPSILON).collect();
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
        let (k, d, n) = (self.k, self.blocked.d, self.blocked.n);
        // Initial M-step, two passes: means, then the scatter about them.
        let zeros = vec![0.0; k * d];
        let first = self.moments_about(&zeros);
        let means = self.means(&zeros, &first);
        let about = self.moments_about(&means);
        let (cov, _) = self.covariances(&means, &about, &means);
        let mut params = self.params(&first, means, cov, WeightNorm::BySampleCount, 0)?;
        let mut lower_bound = f64::NEG_INFINITY;
        let mut converged = false;
        let mut n_iter = 0;
        for it in 1..=max_iter {
            n_iter = it;
            let prev = lower_bound;
            let sums = self.e_step(&params);
            let ll = sums.log_lik() / n as f64;
            if !ll.is_finite() {
                return Err(GmmError::Degenerate {
                    reason: format!("log-likelihood is {ll} at EM iteration {it}"),
                });
            }
            let means = self.means(&params.means, &sums);
            let (mut cov, lossy) = self.covariances(&params.means, &sums, &means);
            if lossy {
                let about = self.moments_about(&means);
                cov = self.covariances(&means, &about, &means).0;
            }
            params = self.params(&sums, means, cov, WeightNorm::BySum, it)?;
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_nonpositive_is_accurate_and_underflows_to_zero() {
        let mut worst = 0.0f64;
        for i in 0..=200_000 {
            let x = -708.0 * i as f64 / 200_000.0;
            let (got, want) = (exp_nonpositive(x), x.exp());
            worst = worst.max(((got - want) / want).abs());
        }
        assert!(worst < 1e-15, "worst relative error {worst:e}");
        assert_eq!(exp_nonpositive(0.0), 1.0);
        assert_eq!(exp_nonpositive(-709.0), 0.0);
        assert_eq!(exp_nonpositive(f64::NEG_INFINITY), 0.0);
    }

    fn toy() -> (Data, Params) {
        let rows: Vec<[f64; 3]> = (0..300)
            .map(|i| {
                let t = i as f64;
                [
                    (0.3 * t).sin() * 2.0,
                    (0.7 * t).cos(),
                    (i % 3) as f64 + 0.1 * (1.3 * t).sin(),
                ]
            })
            .collect();
        let data = Data::from_rows(&rows).unwrap();
        let cov = vec![1.0, 0.2, 0.0, 0.2, 1.0, 0.1, 0.0, 0.1, 0.5];
        let p = Params::from_covariances(
            2,
            3,
            vec![0.4, 0.6],
            vec![0.0, 0.0, 0.0, 1.0, 0.5, 2.0],
            [cov.clone(), cov].concat(),
            "",
        )
        .unwrap();
        (data, p)
    }

    #[test]
    fn dispatched_and_generic_e_steps_agree_bit_for_bit() {
        let (data, p) = toy();
        let blocked = Blocked::new(&data);
        let consts = p.constants();
        let d = 3;
        for xt in blocked.xt.chunks(d * BLOCK) {
            let len = xt.len() / d;
            let (mut s1, mut s2) = (Scratch::new(2, d), Scratch::new(2, d));
            let (mut r1, mut r2) = (vec![0.0; 2 * len], vec![0.0; 2 * len]);
            let a = e_block(&p, &consts, xt, &mut s1, &mut r1);
            let b = e_block_generic(&p, &consts, xt, &mut s2, &mut r2);
            assert_eq!(a.v, b.v);
            assert_eq!(r1, r2);
        }
    }

    #[test]
    fn fused_moments_equal_a_two_pass_m_step() {
        let (data, p) = toy();
        let mut em = Em::new(&data, 2, 1e-6);
        let fused = em.e_step(&p);
        let means = em.means(&p.means, &fused);
        let (cov, _) = em.covariances(&p.means, &fused, &means);
        // Two-pass: scatter about the new means.
        let about = em.moments_about(&means);
        let (exact, _) = em.covariances(&means, &about, &means);
        for (a, b) in cov.iter().zip(&exact) {
            assert!((a - b).abs() <= 1e-13 * b.abs().max(1.0), "{a} vs {b}");
        }
        // Means from moments about zero (scikit-learn's Σ r x / nk) agree too.
        let zeros = vec![0.0; 6];
        let direct = em.means(&zeros, &em.moments_about(&zeros));
        for (a, b) in means.iter().zip(&direct) {
            assert!((a - b).abs() <= 1e-13 * b.abs().max(1.0));
        }
        // Means far from the data: the shift is flagged, so run() rescatters about μ.
        let mut far = p.clone();
        for m in &mut far.means {
            *m += 50.0;
        }
        let fused = em.e_step(&far);
        let means_far = em.means(&far.means, &fused);
        assert!(em.covariances(&far.means, &fused, &means_far).1);
    }
}
