//! Max-pooling 3×3, stride 2, padding 1 (the stem's pool), forward and backward.
//!
//! candle's own max-pool has no padding and its backward needs kernel == stride. Padding never
//! wins (it acts as −∞). The backward sends each output gradient to the first maximum of its
//! window in row-major order, as the forward found it.

use super::{cpu_slice, float_dtype, input, output, Real};
use candle::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

const K: usize = 3;
const S: usize = 2;
const P: usize = 1;

/// 3×3 / stride 2 / padding 1 max-pool of `(B, C, H, W)` → `(B, C, ⌊(H−1)/2⌋+1, ⌊(W−1)/2⌋+1)`.
pub fn max_pool2d(x: &Tensor) -> Result<Tensor> {
    let (_, _, h, w) = x.dims4()?;
    if h == 0 || w == 0 {
        candle::bail!("max_pool2d: empty input {:?}", x.dims());
    }
    x.contiguous()?.apply_op1(MaxPool)
}

fn out_size(n: usize) -> usize {
    (n + 2 * P - K) / S + 1
}

/// Index within the plane of the (first) maximum of the window of output `(oy, ox)`.
#[inline]
fn argmax<T: Real>(plane: &[T], h: usize, w: usize, oy: usize, ox: usize) -> usize {
    let y0 = (oy * S).saturating_sub(P);
    let y1 = (oy * S + K - P).min(h);
    let x0 = (ox * S).saturating_sub(P);
    let x1 = (ox * S + K - P).min(w);
    let mut best = y0 * w + x0;
    for y in y0..y1 {
        for x in x0..x1 {
            let i = y * w + x;
            if plane[i] > plane[best] {
                best = i;
            }
        }
    }
    best
}

/// The pooled plane `y (Ho, Wo)` of `x (H, W)`, separably: the maximum of each window's
/// columns along every row, then of those along each window's rows (the same values as
/// [`argmax`]'s windows for finite inputs; the forward keeps no indices).
fn pool_plane<T: Real>(x: &[T], h: usize, w: usize, y: &mut [T]) {
    let wo = out_size(w);
    let span = |o: usize, n: usize| (o * S).saturating_sub(P)..(o * S + K - P).min(n);
    let max = |a: T, b: T| if b > a { b } else { a };
    let mut across = vec![T::zero(); h * wo];
    for (row, out) in x.chunks_exact(w).zip(across.chunks_exact_mut(wo)) {
        for (ox, o) in out.iter_mut().enumerate() {
            let r = &row[span(ox, w)];
            *o = r[1..].iter().fold(r[0], |m, &v| max(m, v));
        }
    }
    for (oy, out) in y.chunks_exact_mut(wo).enumerate() {
        let rows = span(oy, h);
        out.copy_from_slice(&across[rows.start * wo..(rows.start + 1) * wo]);
        for r in rows.start + 1..rows.end {
            for (o, &v) in out.iter_mut().zip(&across[r * wo..(r + 1) * wo]) {
                *o = max(*o, v);
            }
        }
    }
}

struct MaxPool;

impl CustomOp1 for MaxPool {
    fn name(&self) -> &'static str {
        "argn-max-pool-3x3s2p1"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        fn run<T: Real>(x: &[T], h: usize, w: usize) -> Vec<T> {
            let (ho, wo) = (out_size(h), out_size(w));
            let mut y = vec![T::zero(); x.len() / (h * w) * ho * wo];
            y.par_chunks_mut(ho * wo)
                .zip(x.par_chunks(h * w))
                .for_each(|(y, x)| pool_plane(x, h, w, y));
            y
        }
        let (b, c, h, w) = l.shape().dims4()?;
        let shape = Shape::from((b, c, out_size(h), out_size(w)));
        let out = match float_dtype("max_pool2d", &[s])? {
            candle::DType::F32 => output(run::<f32>(input("max_pool2d", s, l)?, h, w)),
            _ => output(run::<f64>(input("max_pool2d", s, l)?, h, w)),
        };
        Ok((out, shape))
    }

    fn bwd(&self, x: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        fn run<T: Real>(x: &Tensor, grad: &Tensor) -> Result<Tensor> {
            let (_, _, h, w) = x.dims4()?;
            let (ho, wo) = (out_size(h), out_size(w));
            let grad = grad.contiguous()?;
            let (xs, xl) = x.storage_and_layout();
            let (gs, gl) = grad.storage_and_layout();
            let (xd, gd) = (cpu_slice::<T>(&xs, xl)?, cpu_slice::<T>(&gs, gl)?);
            let mut dx = vec![T::zero(); xd.len()];
            dx.par_chunks_mut(h * w)
                .zip(xd.par_chunks(h * w).zip(gd.par_chunks(ho * wo)))
                .for_each(|(dx, (x, g))| {
                    for oy in 0..ho {
                        for ox in 0..wo {
                            dx[argmax(x, h, w, oy, ox)] += g[oy * wo + ox];
                        }
                    }
                });
            Tensor::from_vec(dx, x.shape(), x.device())
        }
        let dx = match x.dtype() {
            candle::DType::F32 => run::<f32>(x, grad)?,
            _ => run::<f64>(x, grad)?,
        };
        Ok(Some(dx))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::ops::gradcheck::{check_gradients, random_tensor};
    use candle::{DType, Device};

    #[test]
    fn max_pool_matches_direct_windows() {
        // Direct definition: the max over the in-bounds part of each padded 3x3 window.
        let dev = Device::Cpu;
        for (h, w) in [(8, 8), (7, 9), (1, 4), (64, 64)] {
            let x = random_tensor((2, 3, h, w), -1.0, 1.0, (h * w) as u64, DType::F32, &dev);
            let xv = x.flatten_all().unwrap().to_vec1::<f32>().unwrap();
            let (ho, wo) = (out_size(h), out_size(w));
            let mut expect = vec![];
            for plane in 0..6 {
                for oy in 0..ho {
                    for ox in 0..wo {
                        let mut m = f32::NEG_INFINITY;
                        for ky in 0..3 {
                            for kx in 0..3 {
                                let (y, xx) =
                                    ((oy * 2 + ky) as isize - 1, (ox * 2 + kx) as isize - 1);
                                if (0..h as isize).contains(&y) && (0..w as isize).contains(&xx) {
                                    m = m.max(xv[plane * h * w + y as usize * w + xx as usize]);
                                }
                            }
                        }
                        expect.push(m);
                    }
                }
            }
            let got = max_pool2d(&x).unwrap();
            assert_eq!(got.dims(), &[2, 3, ho, wo]);
            assert_eq!(got.flatten_all().unwrap().to_vec1::<f32>().unwrap(), expect);
        }
    }

    #[test]
    fn max_pool_gradient_check_f64() {
        let x = random_tensor((2, 3, 9, 10), -1.0, 1.0, 4, DType::F64, &Device::Cpu);
        let err = check_gradients(&[x], |t| max_pool2d(&t[0]), 60);
        assert!(err <= 1e-6, "relative gradient error {err}");
    }
}
