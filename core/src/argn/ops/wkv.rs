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
    let (b, c, n) = k.dims3()?;
    for (name, t) in [("w", w), ("v", v)] {
        if t.dims() != [b, c, n] {
            candle::bail!("wkv: {name} has shape {:?}, k has {:?}", t.dims(), k.dims());
        }
    }
    if u.dims() != [c] {
        candle::bail!("wkv: u must have shape [{c}], got {:?}", u.dims());
    }
    if n == 0 {
        return v.zeros_like();
    }
    // At most three tensor inputs: u rides along as an extra last column of w.
    let ub = u.reshape((1, c, 1))?.broadcast_as((b, c, 1))?;
    let wu = Tensor::cat(&[w, &ub], D::Minus1)?;
    wu.contiguous()?
        .apply_op3(&k.contiguous()?, &v.contiguous()?, Wkv)
}

struct Wkv;

impl CustomOp3 for Wkv {
    fn name(&self) -> &'static str {
        "argn-wkv"
    }

    fn cpu_fwd(
        &self,
        s_wu: &CpuStorage,
        l_wu: &Layout,
        s_k: &CpuStorage,
        l_k: &Layout,
        s_v: &CpuStorage,
        l_v: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        fn run<T: Real>(wu: &[T], k: &[T], v: &[T], n: usize) -> Vec<T> {
            let mut out = vec![T::zero(); k.len()];
            out.par_chunks_mut(n)
                .zip(wu.par_chunks(n + 1))
                .zip(k.par_chunks(n).zip(v.par_chunks(n)))
                .for_each(|((out, wu), (k, v))| forward_seq(&wu[..n], wu[n], k, v, out));
            out
        }
        let shape = l_k.shape().clone();
        let n = shape.dims()[2];
        let storage = match float_dtype("wkv", &[s_wu, s_k, s_v])? {
            candle::DType::F32 => output(run::<f32>(
                input("wkv", s_wu, l_wu)?,
                input("wkv", s_k, l_k)?,
                input("wkv", s_v, l_v)?,
                n,
            )),
            _ => output(run::<f64>(
                input("wkv", s_wu, l_wu)?,
                input("wkv", s_k, l_k)?,
                input("wkv", s_v, l_v)?,
                n,
            )),
        };
        Ok((storage, shape))
    }

    fn bwd(
        &self,
        wu: &Tensor,
        k: &Tensor,
        v: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        fn run<T: Real>(wu: &Tensor, k: &Tensor, v: &Tensor, g: &Tensor) -> Result<[Tensor; 3]> {
            let n = k.dim(2)?;
            let len = k.elem_count();
            let mut dwu = vec![T::zero(); wu.elem_count()];
            let mut dk = vec![T::zero(); len];
            let mut dv = vec![T::zero(); len];
            let (wu_c, k_c, v_c, g_c) = (
                wu.contiguous()?,
                k.contiguous()?,
                v.contiguous()?,
                g.contiguous()?,
            );
            let (wu_s, wu_l) = wu_c.storage_and_layout();
            let (k_s, k_l) = k_c.storage_and_layout();
            let (v_s, v_l) = v_c.storage_and_layout();
            let (g_s, g_l) = g_c.storage_and_layout();
            let wu_d = cpu_slice::<T>(&wu_s, wu_l)?;
            let k_d = cpu_slice::<T>(&k_s, k_l)?;
            let v_d = cpu_slice::<T>(&v_s, v_l)?;
            let g_d = cpu_slice::<T>(&g_s, g_l)?;
            dwu.par_chunks_mut(n + 1)
                .zip(dk.par_chunks_mut(n).zip(dv.par_chunks_mut(n)))
                .zip(wu_d.par_chunks(n + 1).zip(k_d.par_chunks(n)))
                .zip(v_d.par_chunks(n).zip(g_d.par_chunks(n)))
                .for_each(|(((dwu, (dk, dv)), (wu, k)), (v, g))| {
                    let (dw, du) = dwu.split_at_mut(n);
                    du[0] = backward_seq(&wu[..n], wu[n], k, v, g, dw, dk, dv);
                });
            let dev = k.device();
            Ok([
                Tensor::from_vec(dwu, wu.shape(), dev)?,
                Tensor::from_vec(dk, k.shape(), dev)?,
                Tensor::from_vec(dv, k.shape(), dev)?,
            ])
        }
        let [dwu, dk, dv] = match k.dtype() {
            candle::DType::F32 => run::<f32>(wu, k, v, grad)?,
            _ => run::<f64>(wu, k, v, grad)?,
        };
        Ok((Some(dwu), Some(dk), Some(dv)))
    }
}

/// One merge of two exponent-scaled terms: returns `(e^{x - m}, e^{y - m}, m)`, `m = max(x, y)`.
#[inline(always)]
fn merge<T: Real>(x: T, y: T) -> (T, T, T) {
    if x >= y {
        (T::one(), (y - x).exp(), x)
    } else {
        ((x - y).exp(), T::one(), y)
    }
}

/// Forward scan of one sequence.
fn forward_seq<T: Real>(w: &[T], u: T, k: &[T], v: &[T], out: &mut [T]) {
    out[0] = v[0];
    let (mut a, mut b, mut p) = (v[0], T::one(), k[0]);
    for i in 1..k.len() {
        let (kk, vv) = (k[i], v[i]);
        let (e1, e2, _) = merge(p, u + kk);
        out[i] = (e1 * a + e2 * vv) / (e1 * b + e2);
        let (f1, f2, q) = merge(p - w[i], kk);
        a = f1 * a + f2 * vv;
        b = f1 * b + f2;
        p = q;
    }
}

/// Backward of one sequence: writes `dw`, `dk`, `dv` and returns `du`.
#[allow(clippy::too_many_arguments)]
fn backward_seq<T: Real>(
    w: &[T],
    u: T,
    k: &[T],
    v: &[T],
    g: &[T],
    dw: &mut [T],
    dk: &mut [T],
    dv: &mut [T],
) -> T {
    let n = k.len();
    // Per token i ≥ 1: c1 = e1/den of the output merge, out_i, the update factors f1, f2,
    // and the scaled state (a, b) before token i.
    const F: usize = 6;
    T::with_scratch(F * n, |s| {
        let mut du = T::zero();
        let (mut a, mut b, mut p) = (v[0], T::one(), k[0]);
        dv[0] = g[0];
        dk[0] = T::zero();
        dw[0] = T::zero();
        for i in 1..n {
            let (kk, vv, gg) = (k[i], v[i], g[i]);
            let (e1, e2, _) = merge(p, u + kk);
            let inv = T::one() / (e1 * b + e2);
            let out = (e1 * a + e2 * vv) * inv;
            // Direct terms of out_i in v_i, k_i and u.
            let c2 = gg * e2 * inv;
            dv[i] = c2;
            let dkd = c2 * (vv - out);
            dk[i] = dkd;
            du += dkd;
            let (f1, f2, q) = merge(p - w[i], kk);
            let row = &mut s[F * i..F * i + F];
            row.copy_from_slice(&[e1 * inv, out, f1, f2, a, b]);
            a = f1 * a + f2 * vv;
            b = f1 * b + f2;
            p = q;
        }
        // Walk back with An = ∂L/∂n_i · e^{p_i}, Ad = ∂L/∂d_i · e^{p_i}.
        let (mut an, mut ad) = (T::zero(), T::zero());
        for i in (1..n).rev() {
            let row = &s[F * i..F * i + F];
            let (c1, out, f1, f2, a_prev, b_prev) =
                (row[0], row[1], row[2], row[3], row[4], row[5]);
            dv[i] += f2 * an;
            dk[i] += f2 * (an * v[i] + ad);
            dw[i] = T::zero() - f1 * (an * a_prev + ad * b_prev);
            let gc = g[i] * c1;
            an = gc + f1 * an;
            ad = f1 * ad - gc * out;
        }
        // Token 0: n_0 = e^{k_0} v_0 and d_0 = e^{k_0} with p_0 = k_0.
        dv[0] += an;
        dk[0] += an * v[0] + ad;
        du
    })
}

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
    fn wkv_rejects_bad_shapes() {
        let [w, k, v, _] = inputs(DType::F32, 1, 2, 5, 1.0, 0);
        let bad_u = Tensor::zeros(3, DType::F32, &Device::Cpu).unwrap();
        let err = wkv(&w, &k, &v, &bad_u).unwrap_err().to_string();
        assert!(err.contains("u must have shape"), "{err}");
    }
}
