//! The WKV recurrence of ARGN's Spatial Mixing Block (paper Eq. 3) as a custom op.
//!
//! Per (batch, channel) sequence of N tokens, with keys made positive as `e^k`:
//!
//! ```text
//! n_0 = e^{k_0} v_0,                 d_0 = e^{k_0}
//! n_i = n_{i-1} e^{-w_i} + e^{k_i} v_i,  d_i = d_{i-1} e^{-w_i} + e^{k_i}
//! out_0 = v_0
//! out_i = (n_{i-1} + e^{u + k_i} v_i) / (d_{i-1} + e^{u + k_i})
//! ```
//!
//! (`w_0` never enters; `out_0 = v_0` whatever the initial state convention.) The scan keeps
//! `n = a·e^p`, `d = b·e^p` with `p` the largest exponent seen, as RWKV-4's kernel does, so keys
//! of any size neither overflow nor divide 0 by 0. Since one of the two factors of each merge is
//! exactly 1, each merge costs one `exp`.
//!
//! The backward pass re-runs the scan, storing the merge factors, then walks back with the
//! state adjoints scaled by `e^p` (which keeps them bounded by the sum of |grad|).

use super::{cpu_slice, float_dtype, input, output, Real};
use candle::{CpuStorage, CustomOp3, Layout, Result, Shape, Tensor, D};
use rayon::prelude::*;

/// WKV over `(B, C, N)` decays `w`, keys `k`, values `v` and a per-channel bonus `u` of shape
/// `(C,)`. Returns `(B, C, N)`. Differentiable in all four inputs.
///
/// ```
/// use candle::{Device, Tensor};
/// let dev = Device::Cpu;
/// let w = Tensor::full(0.5f64, (1, 1, 3), &dev).unwrap();
/// let k = Tensor::zeros((1, 1, 3), candle::DType::F64, &dev).unwrap();
/// let v = Tensor::new(&[[[1.0f64, 2.0, 3.0]]], &dev).unwrap();
/// let u = Tensor::zeros(1, candle::DType::F64, &dev).unwrap();
/// let out = rgmp::argn::ops::wkv(&w, &k, &v, &u).unwrap();
/// let out = out.flatten_all().unwrap().to_vec1::<f64>().unwrap();
/// assert_eq!(out[0], 1.0); // out_0 = v_0
/// assert!((out[1] - 1.5).abs() < 1e-12); // (1 + 2) / (1 + 1)
/// ```
pub fn wkv(w: &Tensor, k: &Tensor, v: &Tensor, u: &Tensor) -> Result<Tensor> {
    if k.dims() != v.dims() {
        candle::bail!("wkv: v has shape {:?}, k has {:?}", v.dims(), k.dims());
    }
    wkv_packed(w, &Tensor::cat(&[k, v], 1)?, u)
}

/// [`wkv`] with keys and values in one `(B, 2C, N)` tensor: channels `0..C` are the keys,
/// `C..2C` the values (what one 1×1 convolution with 2C outputs produces, without a copy).
pub fn wkv_packed(w: &Tensor, kv: &Tensor, u: &Tensor) -> Result<Tensor> {
    let (b, c, n) = w.dims3()?;
    if kv.dims() != [b, 2 * c, n] {
        candle::bail!(
            "wkv: kv must have shape [{b}, {}, {n}] (keys then values), got {:?}",
            2 * c,
            kv.dims()
        );
    }
    if u.dims() != [c] {
        candle::bail!("wkv: u must have shape [{c}], got {:?}", u.dims());
    }
    if n == 0 {
        return w.zeros_like();
    }
    w.contiguous()?
        .apply_op3(&kv.contiguous()?, &u.contiguous()?, Wkv)
}

/// Sequences scanned together, one per SIMD lane (16 f32 fill one AVX-512 register).
const LANES: usize = 16;

struct Wkv;

impl CustomOp3 for Wkv {
    fn name(&self) -> &'static str {
        "argn-wkv"
    }

    fn cpu_fwd(
        &self,
        s_w: &CpuStorage,
        l_w: &Layout,
        s_kv: &CpuStorage,
        l_kv: &Layout,
        s_u: &CpuStorage,
        l_u: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        fn run<T: Real>(w: &[T], kv: &[T], u: &[T], (c, n): (usize, usize)) -> Vec<T> {
            let plane = c * n;
            let mut out = vec![T::zero(); w.len()];
            // Tasks: groups of up to LANES channels of one batch item.
            let groups = c.div_ceil(LANES);
            let mut chunks: Vec<(usize, usize, &mut [T])> =
                Vec::with_capacity(w.len() / plane * groups);
            for (bi, ob) in out.chunks_mut(plane).enumerate() {
                let mut rest = ob;
                for g in 0..groups {
                    let count = LANES.min(c - g * LANES);
                    let (head, tail) = rest.split_at_mut(count * n);
                    chunks.push((bi, g * LANES, head));
                    rest = tail;
                }
            }
            chunks.into_par_iter().for_each(|(bi, c0, out)| {
                let count = out.len() / n;
                let rows = c0 * n..(c0 + count) * n;
                let kb = &kv[2 * bi * plane..(2 * bi + 1) * plane];
                let vb = &kv[(2 * bi + 1) * plane..(2 * bi + 2) * plane];
                let wb = &w[bi * plane..(bi + 1) * plane];
                T::with_scratch(4 * n * LANES, |buf| {
                    let (wt, rest) = buf.split_at_mut(n * LANES);
                    let (kt, rest) = rest.split_at_mut(n * LANES);
                    let (vt, ot) = rest.split_at_mut(n * LANES);
                    to_lanes(n, count, &wb[rows.clone()], wt);
                    to_lanes(n, count, &kb[rows.clone()], kt);
                    to_lanes(n, count, &vb[rows], vt);
                    let u = bonus_lanes(u, c0, count);
                    forward_group(n, wt, kt, vt, &u, ot);
                    from_lanes(n, count, ot, out);
                })
            });
            out
        }
        let shape = l_w.shape().clone();
        let (_, c, n) = shape.dims3()?;
        let rows = (c, n);
        let storage = match float_dtype("wkv", &[s_w, s_kv, s_u])? {
            candle::DType::F32 => output(run::<f32>(
                input("wkv", s_w, l_w)?,
                input("wkv", s_kv, l_kv)?,
                input("wkv", s_u, l_u)?,
                rows,
            )),
            _ => output(run::<f64>(
                input("wkv", s_w, l_w)?,
                input("wkv", s_kv, l_kv)?,
                input("wkv", s_u, l_u)?,
                rows,
            )),
        };
        Ok((storage, shape))
    }

    fn bwd(
        &self,
        w: &Tensor,
        kv: &Tensor,
        u: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let [dw, dkv, du] = wkv_packed_grads(w, kv, u, grad)?;
        Ok((Some(dw), Some(dkv), Some(du)))
    }
}

/// The gradients `[dw, dkv, du]` of [`wkv_packed`] for the output gradient `grad` (what the
/// op's backward pass returns; public for benchmarks).
pub fn wkv_packed_grads(w: &Tensor, kv: &Tensor, u: &Tensor, grad: &Tensor) -> Result<[Tensor; 3]> {
    fn run<T: Real>(w: &Tensor, kv: &Tensor, u: &Tensor, g: &Tensor) -> Result<[Tensor; 3]> {
        let (b, c, n) = w.dims3()?;
        let plane = c * n;
        let mut dw = vec![T::zero(); b * plane];
        let mut dkv = vec![T::zero(); 2 * b * plane];
        let mut du_batch = vec![T::zero(); b * c];
        let (w, kv, u, g) = (
            w.contiguous()?,
            kv.contiguous()?,
            u.contiguous()?,
            g.contiguous()?,
        );
        let (w_s, w_l) = w.storage_and_layout();
        let (kv_s, kv_l) = kv.storage_and_layout();
        let (u_s, u_l) = u.storage_and_layout();
        let (g_s, g_l) = g.storage_and_layout();
        let w_d = cpu_slice::<T>(&w_s, w_l)?;
        let kv_d = cpu_slice::<T>(&kv_s, kv_l)?;
        let u_d = cpu_slice::<T>(&u_s, u_l)?;
        let g_d = cpu_slice::<T>(&g_s, g_l)?;
        // One task per batch item; its channel groups run one after the other.
        dw.par_chunks_mut(plane)
            .zip(dkv.par_chunks_mut(2 * plane))
            .zip(du_batch.par_chunks_mut(c))
            .zip(w_d.par_chunks(plane).zip(g_d.par_chunks(plane)))
            .zip(kv_d.par_chunks(2 * plane))
            .for_each(|((((dw, dkv), du), (w, g)), kv)| {
                let (dk, dv) = dkv.split_at_mut(plane);
                let (k, v) = kv.split_at(plane);
                let nl = n * LANES;
                T::with_scratch(13 * nl, |buf| {
                    let (inputs, rest) = buf.split_at_mut(4 * nl);
                    let (grads, state) = rest.split_at_mut(3 * nl);
                    let (wt, rest) = inputs.split_at_mut(nl);
                    let (kt, rest) = rest.split_at_mut(nl);
                    let (vt, gt) = rest.split_at_mut(nl);
                    let (dwt, rest) = grads.split_at_mut(nl);
                    let (dkt, dvt) = rest.split_at_mut(nl);
                    for c0 in (0..c).step_by(LANES) {
                        let count = LANES.min(c - c0);
                        let rows = c0 * n..(c0 + count) * n;
                        to_lanes(n, count, &w[rows.clone()], wt);
                        to_lanes(n, count, &k[rows.clone()], kt);
                        to_lanes(n, count, &v[rows.clone()], vt);
                        to_lanes(n, count, &g[rows.clone()], gt);
                        let ul = bonus_lanes(u_d, c0, count);
                        let d = backward_group(
                            n,
                            [wt, kt, vt, gt],
                            &ul,
                            [&mut *dwt, &mut *dkt, &mut *dvt],
                            state,
                        );
                        from_lanes(n, count, dwt, &mut dw[rows.clone()]);
                        from_lanes(n, count, dkt, &mut dk[rows.clone()]);
                        from_lanes(n, count, dvt, &mut dv[rows]);
                        du[c0..c0 + count].copy_from_slice(&d[..count]);
                    }
                })
            });
        // du sums over the batch, in order.
        let mut du = vec![T::zero(); c];
        for row in du_batch.chunks(c) {
            du.iter_mut().zip(row).for_each(|(a, &x)| *a += x);
        }
        let dev = w.device();
        Ok([
            Tensor::from_vec(dw, w.shape(), dev)?,
            Tensor::from_vec(dkv, kv.shape(), dev)?,
            Tensor::from_vec(du, c, dev)?,
        ])
    }
    match w.dtype() {
        candle::DType::F32 => run::<f32>(w, kv, u, grad),
        candle::DType::F64 => run::<f64>(w, kv, u, grad),
        d => candle::bail!("wkv: only f32 and f64 are supported, got {d:?}"),
    }
}

/// Tile side of the lane transposes (a 16×16 tile is one AVX-512 transpose).
const TILE: usize = LANES;

/// Gathers `count` consecutive rows of `n` tokens of `src` into lane-major
/// `dst[i * LANES + lane]`; missing lanes get zeros (harmless dummy sequences). Full 16×16
/// tiles go through [`Real::transpose16`] when the CPU has a fast one.
fn to_lanes<T: Real>(n: usize, count: usize, src: &[T], dst: &mut [T]) {
    for i0 in (0..n).step_by(TILE) {
        let i1 = (i0 + TILE).min(n);
        if count == LANES
            && i1 - i0 == TILE
            && T::transpose16(&src[i0..], n, &mut dst[i0 * LANES..], LANES)
        {
            continue;
        }
        for l in 0..LANES {
            if l < count {
                let r = &src[l * n..(l + 1) * n];
                for i in i0..i1 {
                    dst[i * LANES + l] = r[i];
                }
            } else {
                for i in i0..i1 {
                    dst[i * LANES + l] = T::zero();
                }
            }
        }
    }
}

/// Scatters the first `count` lanes of lane-major `src` back to consecutive rows of `n` in
/// `dst`.
fn from_lanes<T: Real>(n: usize, count: usize, src: &[T], dst: &mut [T]) {
    for i0 in (0..n).step_by(TILE) {
        let i1 = (i0 + TILE).min(n);
        if count == LANES
            && i1 - i0 == TILE
            && T::transpose16(&src[i0 * LANES..], LANES, &mut dst[i0..], n)
        {
            continue;
        }
        for l in 0..count {
            let r = &mut dst[l * n..(l + 1) * n];
            for i in i0..i1 {
                r[i] = src[i * LANES + l];
            }
        }
    }
}

/// The bonus u of channels `c0..c0 + count`, one per lane.
fn bonus_lanes<T: Real>(u: &[T], c0: usize, count: usize) -> [T; LANES] {
    std::array::from_fn(|l| if l < count { u[c0 + l] } else { T::zero() })
}

#[inline(always)]
fn lane<T>(s: &[T], i: usize) -> &[T; LANES] {
    s[i * LANES..(i + 1) * LANES]
        .try_into()
        .expect("LANES values")
}

#[inline(always)]
fn lane_mut<T>(s: &mut [T], i: usize) -> &mut [T; LANES] {
    (&mut s[i * LANES..(i + 1) * LANES])
        .try_into()
        .expect("LANES values")
}

/// One merge of two exponent-scaled terms: `(e^{x − m}, e^{y − m}, m)` with `m = max(x, y)`.
/// One of the factors is exactly 1, so one exponential suffices.
#[inline(always)]
fn merge<T: Real>(x: T, y: T) -> (T, T, T) {
    let ge = x >= y;
    let e = T::exp_nonpos(if ge { y - x } else { x - y });
    if ge {
        (T::one(), e, x)
    } else {
        (e, T::one(), y)
    }
}

/// Forward scan of up to [`LANES`] lane-major sequences of `n` tokens.
#[inline(always)]
fn forward_lanes<T: Real>(n: usize, w: &[T], k: &[T], v: &[T], u: &[T; LANES], out: &mut [T]) {
    let mut a = *lane(v, 0);
    let mut b = [T::one(); LANES];
    let mut p = *lane(k, 0);
    *lane_mut(out, 0) = a;
    for i in 1..n {
        let (wi, ki, vi) = (lane(w, i), lane(k, i), lane(v, i));
        let oi = lane_mut(out, i);
        for l in 0..LANES {
            let (e1, e2, _) = merge(p[l], u[l] + ki[l]);
            oi[l] = (e1 * a[l] + e2 * vi[l]) / (e1 * b[l] + e2);
            let (f1, f2, q) = merge(p[l] - wi[l], ki[l]);
            a[l] = f1 * a[l] + f2 * vi[l];
            b[l] = f1 * b[l] + f2;
            p[l] = q;
        }
    }
}

/// Backward of up to [`LANES`] lane-major sequences: writes `[dw, dk, dv]`, returns du per
/// lane. `state` holds 6 values per token and lane.
#[inline(always)]
fn backward_lanes<T: Real>(
    n: usize,
    [w, k, v, g]: [&[T]; 4],
    u: &[T; LANES],
    [dw, dk, dv]: [&mut [T]; 3],
    state: &mut [T],
) -> [T; LANES] {
    const F: usize = 6;
    let mut du = [T::zero(); LANES];
    let mut a = *lane(v, 0);
    let mut b = [T::one(); LANES];
    let mut p = *lane(k, 0);
    *lane_mut(dv, 0) = *lane(g, 0);
    *lane_mut(dk, 0) = [T::zero(); LANES];
    *lane_mut(dw, 0) = [T::zero(); LANES];
    for i in 1..n {
        let (wi, ki, vi, gi) = (lane(w, i), lane(k, i), lane(v, i), lane(g, i));
        let (dki, dvi) = (lane_mut(dk, i), lane_mut(dv, i));
        // Per token and lane: c1 = e1/den of the output merge, out_i, the update factors
        // f1, f2 and the scaled state (a, b) before the token.
        let st: &mut [T; F * LANES] = (&mut state[F * LANES * i..F * LANES * (i + 1)])
            .try_into()
            .expect("state row");
        for l in 0..LANES {
            let (e1, e2, _) = merge(p[l], u[l] + ki[l]);
            let inv = T::one() / (e1 * b[l] + e2);
            let out = (e1 * a[l] + e2 * vi[l]) * inv;
            // Direct terms of out_i in v_i, k_i and u.
            let c2 = gi[l] * e2 * inv;
            dvi[l] = c2;
            let dkd = c2 * (vi[l] - out);
            dki[l] = dkd;
            du[l] += dkd;
            let (f1, f2, q) = merge(p[l] - wi[l], ki[l]);
            st[l] = e1 * inv;
            st[LANES + l] = out;
            st[2 * LANES + l] = f1;
            st[3 * LANES + l] = f2;
            st[4 * LANES + l] = a[l];
            st[5 * LANES + l] = b[l];
            a[l] = f1 * a[l] + f2 * vi[l];
            b[l] = f1 * b[l] + f2;
            p[l] = q;
        }
    }
    // Walk back with An = ∂L/∂n_i · e^{p_i}, Ad = ∂L/∂d_i · e^{p_i} (bounded by Σ|g|).
    let mut an = [T::zero(); LANES];
    let mut ad = [T::zero(); LANES];
    for i in (1..n).rev() {
        let (vi, gi) = (lane(v, i), lane(g, i));
        let (dwi, dki, dvi) = (lane_mut(dw, i), lane_mut(dk, i), lane_mut(dv, i));
        let st: &[T; F * LANES] = state[F * LANES * i..F * LANES * (i + 1)]
            .try_into()
            .expect("state row");
        for l in 0..LANES {
            let (c1, out, f1, f2) = (st[l], st[LANES + l], st[2 * LANES + l], st[3 * LANES + l]);
            let (a_prev, b_prev) = (st[4 * LANES + l], st[5 * LANES + l]);
            dvi[l] += f2 * an[l];
            dki[l] += f2 * (an[l] * vi[l] + ad[l]);
            dwi[l] = T::zero() - f1 * (an[l] * a_prev + ad[l] * b_prev);
            let gc = gi[l] * c1;
            an[l] = gc + f1 * an[l];
            ad[l] = f1 * ad[l] - gc * out;
        }
    }
    // Token 0: n_0 = e^{k_0} v_0 and d_0 = e^{k_0} with p_0 = k_0.
    let (v0, dk0, dv0) = (lane(v, 0), lane_mut(dk, 0), lane_mut(dv, 0));
    for l in 0..LANES {
        dv0[l] += an[l];
        dk0[l] += an[l] * v0[l] + ad[l];
    }
    du
}

/// Runs `$body` (a call of an `#[inline(always)]` lane kernel) compiled for the best SIMD level
/// this CPU has: AVX-512, AVX2, or the baseline.
macro_rules! with_simd {
    ($name:ident, $ret:ty, ($($arg:ident: $ty:ty),*), $body:expr) => {
        fn $name<T: Real>($($arg: $ty),*) -> $ret {
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512<T: Real>($($arg: $ty),*) -> $ret {
                    $body
                }
                #[target_feature(enable = "avx2,fma")]
                fn avx2<T: Real>($($arg: $ty),*) -> $ret {
                    $body
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the CPU has the feature the function was compiled for.
                    return unsafe { avx512::<T>($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2")
                    && std::arch::is_x86_feature_detected!("fma")
                {
                    // SAFETY: as above.
                    return unsafe { avx2::<T>($($arg),*) };
                }
            }
            $body
        }
    };
}

with_simd!(
    forward_group,
    (),
    (n: usize, w: &[T], k: &[T], v: &[T], u: &[T; LANES], out: &mut [T]),
    forward_lanes(n, w, k, v, u, out)
);

with_simd!(
    backward_group,
    [T; LANES],
    (n: usize, inputs: [&[T]; 4], u: &[T; LANES], grads: [&mut [T]; 3], state: &mut [T]),
    backward_lanes(n, inputs, u, grads, state)
);

/// Slow O(N²) WKV written with plain candle tensor ops (attention form with a causal softmax),
/// differentiable through candle's autodiff. For tests only: it allocates `(B, C, N, N)`.
///
/// Token `i` attends to `j < i` with logit `k_j − Σ_{m=j+1}^{i−1} w_m` and to itself with
/// `u + k_i`; the output is the softmax-weighted mean of `v`.
pub fn wkv_reference(w: &Tensor, k: &Tensor, v: &Tensor, u: &Tensor) -> Result<Tensor> {
    let (b, c, n) = k.dims3()?;
    let dev = k.device();
    let s = w.cumsum(D::Minus1)?; // S_i = Σ_{m ≤ i} w_m
                                  // logit(i, j < i) = (k_j + S_j) + (w_i − S_i)
    let col = (k + &s)?.unsqueeze(2)?; // (B, C, 1, N) over j
    let row = (w - &s)?.unsqueeze(3)?; // (B, C, N, 1) over i
    let past = col.broadcast_add(&row)?;
    let diag = k.broadcast_add(&u.reshape((1, c, 1))?)?.unsqueeze(3)?; // (B, C, N, 1)
    let idx = Tensor::arange(0u32, n as u32, dev)?;
    let j_lt_i = idx.unsqueeze(0)?.broadcast_lt(&idx.unsqueeze(1)?)?; // (N, N) [i, j]
    let j_eq_i = idx.unsqueeze(0)?.broadcast_eq(&idx.unsqueeze(1)?)?;
    let shape = (b, c, n, n);
    let very_negative = Tensor::full(-1e30f32, shape, dev)?.to_dtype(k.dtype())?;
    let logits = j_eq_i.broadcast_as(shape)?.where_cond(
        &diag.broadcast_as(shape)?,
        &j_lt_i
            .broadcast_as(shape)?
            .where_cond(&past, &very_negative)?,
    )?;
    let max = logits.max_keepdim(D::Minus1)?.detach();
    let e = logits.broadcast_sub(&max)?.exp()?;
    let weights = e.broadcast_div(&e.sum_keepdim(D::Minus1)?)?;
    weights.matmul(&v.unsqueeze(3)?)?.squeeze(3)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::ops::gradcheck::{check_gradients, random_tensor};
    use candle::{DType, Device};

    fn inputs(
        dtype: DType,
        b: usize,
        c: usize,
        n: usize,
        key_scale: f64,
        seed: u64,
    ) -> [Tensor; 4] {
        let dev = Device::Cpu;
        let w = random_tensor((b, c, n), 0.0, 1.0, seed, dtype, &dev);
        let k = random_tensor((b, c, n), -key_scale, key_scale, seed + 1, dtype, &dev);
        let v = random_tensor((b, c, n), -1.0, 1.0, seed + 2, dtype, &dev);
        let u = random_tensor(c, 0.0, 1.0, seed + 3, dtype, &dev);
        [w, k, v, u]
    }

    fn max_abs_diff(a: &Tensor, b: &Tensor) -> f64 {
        (a - b)
            .unwrap()
            .abs()
            .unwrap()
            .flatten_all()
            .unwrap()
            .max(0)
            .unwrap()
            .to_dtype(DType::F64)
            .unwrap()
            .to_scalar::<f64>()
            .unwrap()
    }

    fn all_finite(t: &Tensor) -> bool {
        t.flatten_all()
            .unwrap()
            .to_dtype(DType::F64)
            .unwrap()
            .to_vec1::<f64>()
            .unwrap()
            .iter()
            .all(|x| x.is_finite())
    }

    #[test]
    fn wkv_matches_reference_f64_and_f32() {
        for (dtype, tol) in [(DType::F64, 1e-11), (DType::F32, 2e-5)] {
            for key_scale in [1.0, 5.0, 50.0] {
                let [w, k, v, u] = inputs(dtype, 2, 3, 41, key_scale, 7);
                let fast = wkv(&w, &k, &v, &u).unwrap();
                let slow = wkv_reference(&w, &k, &v, &u).unwrap();
                assert!(
                    all_finite(&fast),
                    "non-finite wkv output at keys ±{key_scale}"
                );
                let err = max_abs_diff(&fast, &slow);
                assert!(err < tol, "{dtype:?} keys ±{key_scale}: max diff {err}");
            }
        }
    }

    #[test]
    fn wkv_extreme_keys_stay_finite_in_both_passes() {
        // Keys of exactly ±50 alternating, plus a long sequence: e^{±50} overflows nothing.
        let dev = Device::Cpu;
        let n = 300;
        let k: Vec<f32> = (0..n)
            .map(|i| if i % 3 == 0 { 50.0 } else { -50.0 })
            .collect();
        let k = Tensor::from_vec(k, (1, 1, n), &dev).unwrap();
        let [w, _, v, u] = inputs(DType::F32, 1, 1, n, 1.0, 3);
        let vars = [w, k, v, u].map(|t| candle::Var::from_tensor(&t).unwrap());
        let out = wkv(&vars[0], &vars[1], &vars[2], &vars[3]).unwrap();
        assert!(all_finite(&out));
        let refr = wkv_reference(&vars[0], &vars[1], &vars[2], &vars[3]).unwrap();
        assert!(max_abs_diff(&out, &refr) < 1e-4);
        let grads = (out.sqr().unwrap().sum_all().unwrap()).backward().unwrap();
        for var in &vars {
            assert!(all_finite(grads.get(var).unwrap()));
        }
    }

    #[test]
    fn wkv_backward_matches_reference_autodiff() {
        for key_scale in [1.0, 50.0] {
            let t = inputs(DType::F64, 2, 2, 17, key_scale, 11);
            let vars = t.map(|t| candle::Var::from_tensor(&t).unwrap());
            let r = random_tensor((2, 2, 17), -1.0, 1.0, 99, DType::F64, &Device::Cpu);
            let loss = |f: fn(&Tensor, &Tensor, &Tensor, &Tensor) -> Result<Tensor>| {
                let out = f(&vars[0], &vars[1], &vars[2], &vars[3]).unwrap();
                (out * &r).unwrap().sum_all().unwrap().backward().unwrap()
            };
            let (g_fast, g_slow) = (loss(wkv), loss(wkv_reference));
            for (i, var) in vars.iter().enumerate() {
                let err = max_abs_diff(g_fast.get(var).unwrap(), g_slow.get(var).unwrap());
                assert!(err < 1e-9, "input {i}, keys ±{key_scale}: grad diff {err}");
            }
        }
    }

    #[test]
    fn wkv_gradient_check_f64() {
        let t = inputs(DType::F64, 2, 3, 23, 3.0, 5);
        let err = check_gradients(&t, |x| wkv(&x[0], &x[1], &x[2], &x[3]), 40);
        assert!(err <= 1e-6, "relative gradient error {err}");
    }

    #[test]
    fn wkv_f32_lanes_match_f64_across_lane_groups() {
        // 37 channels: two full groups of LANES and a partial one; 50 tokens: three full
        // transpose tiles and a tail. The f32 path uses the polynomial exponential and the
        // SIMD transposes, the f64 path the library exponential and scalar transposes.
        let t64 = inputs(DType::F64, 2, 37, 50, 20.0, 21);
        let t32 = t64.clone().map(|t| t.to_dtype(DType::F32).unwrap());
        let r = random_tensor((2, 37, 50), -1.0, 1.0, 5, DType::F64, &Device::Cpu);
        let run = |t: &[Tensor; 4]| {
            let vars = t.clone().map(|t| candle::Var::from_tensor(&t).unwrap());
            let out = wkv(&vars[0], &vars[1], &vars[2], &vars[3]).unwrap();
            let rr = r.to_dtype(out.dtype()).unwrap();
            let g = (&out * rr).unwrap().sum_all().unwrap().backward().unwrap();
            let mut all = vec![out.to_dtype(DType::F64).unwrap()];
            all.extend(
                vars.iter()
                    .map(|v| g.get(v).unwrap().to_dtype(DType::F64).unwrap()),
            );
            all
        };
        for (i, (a, b)) in run(&t64).iter().zip(&run(&t32)).enumerate() {
            let scale = a.abs().unwrap().flatten_all().unwrap().max(0).unwrap();
            let scale = scale.to_scalar::<f64>().unwrap().max(1.0);
            let err = max_abs_diff(a, b) / scale;
            assert!(
                err < 1e-4,
                "output/gradient {i}: f32 vs f64 relative diff {err}"
            );
        }
    }

    #[test]
    fn wkv_rejects_bad_shapes() {
        let [w, k, v, _] = inputs(DType::F32, 1, 2, 5, 1.0, 0);
        let bad_u = Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap();
        let err = wkv(&w, &k, &v, &bad_u).unwrap_err().to_string();
        assert!(err.contains("u must have shape"), "{err}");
    }
}
