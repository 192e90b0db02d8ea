//! 2-D axial rotary position embedding of a `(B, C, H, W)` map, no learned parameters.
//!
//! Channels are rotated in adjacent pairs `(2j, 2j+1)`. The first half of the pairs rotate by
//! `row · θ_t`, the second half by `col · θ_t`, with `θ_t = 100^{−t/G}` over the `G` pairs of
//! each half, so positions `(h, w)` and `(w, h)` get different rotations (the reference code
//! adds `row·θ + col·θ` with one θ, which makes them collide). The base 100 suits the small
//! maps of ARGN (≤ 64 rows), where 10 000 would leave most pairs almost unrotated.
//! The backward pass is the inverse rotation.

use super::{float_dtype, input, output, Real};
use candle::{CpuStorage, CustomOp1, Layout, Result, Shape, Tensor};
use rayon::prelude::*;
use std::sync::Arc;

/// Frequency base of the rotations.
const BASE: f64 = 100.0;

/// A rotary embedding for maps of `channels × height × width`.
///
/// ```
/// use candle::{Device, Tensor};
/// let rope = rgmp::argn::ops::Rope2d::new(8, 4, 4).unwrap();
/// let x = Tensor::ones((1, 8, 4, 4), candle::DType::F32, &Device::Cpu).unwrap();
/// let y = rope.apply(&x).unwrap();
/// // A rotation keeps the norm of each channel pair.
/// let n = |t: &Tensor| t.sqr().unwrap().sum_all().unwrap().to_scalar::<f32>().unwrap();
/// assert!((n(&x) - n(&y)).abs() < 1e-3);
/// ```
#[derive(Debug, Clone)]
pub struct Rope2d {
    channels: usize,
    height: usize,
    width: usize,
    /// `(cos, sin)` per pair and position: `[pair][y * width + x]`.
    table: Arc<(Vec<f64>, Vec<f64>)>,
}

impl Rope2d {
    /// Tables for `channels` (a multiple of 4) on a `height × width` grid.
    pub fn new(channels: usize, height: usize, width: usize) -> Result<Self> {
        if channels == 0 || !channels.is_multiple_of(4) {
            candle::bail!("rope2d: channels must be a positive multiple of 4, got {channels}");
        }
        let pairs = channels / 2;
        let half = pairs / 2;
        let n = height * width;
        let (mut cos, mut sin) = (Vec::with_capacity(pairs * n), Vec::with_capacity(pairs * n));
        for j in 0..pairs {
            let (t, by_row) = if j < half {
                (j, true)
            } else {
                (j - half, false)
            };
            let theta = BASE.powf(-(t as f64) / half as f64);
            for y in 0..height {
                for x in 0..width {
                    let angle = if by_row { y } else { x } as f64 * theta;
                    cos.push(angle.cos());
                    sin.push(angle.sin());
                }
            }
        }
        Ok(Rope2d {
            channels,
            height,
            width,
            table: Arc::new((cos, sin)),
        })
    }

    /// Rotates `x (B, C, H, W)`; differentiable.
    pub fn apply(&self, x: &Tensor) -> Result<Tensor> {
        let (_, c, h, w) = x.dims4()?;
        if (c, h, w) != (self.channels, self.height, self.width) {
            candle::bail!(
                "rope2d: built for {}x{}x{}, got input {:?}",
                self.channels,
                self.height,
                self.width,
                x.dims()
            );
        }
        x.contiguous()?.apply_op1(RopeOp {
            rope: self.clone(),
            inverse: false,
        })
    }
}

struct RopeOp {
    rope: Rope2d,
    inverse: bool,
}

impl RopeOp {
    fn run<T: Real>(&self, x: &[T]) -> Vec<T> {
        let n = self.rope.height * self.rope.width;
        let pairs = self.rope.channels / 2;
        let (cos, sin) = &*self.rope.table;
        let sign = if self.inverse { -1.0 } else { 1.0 };
        let mut y = vec![T::zero(); x.len()];
        y.par_chunks_mut(2 * n)
            .zip(x.par_chunks(2 * n))
            .enumerate()
            .for_each(|(i, (y, x))| {
                let j = i % pairs;
                let (c, s) = (&cos[j * n..(j + 1) * n], &sin[j * n..(j + 1) * n]);
                let (y0, y1) = y.split_at_mut(n);
                let (x0, x1) = x.split_at(n);
                for p in 0..n {
                    let (cv, sv) = (T::from_f64(c[p]), T::from_f64(sign * s[p]));
                    y0[p] = x0[p] * cv - x1[p] * sv;
                    y1[p] = x0[p] * sv + x1[p] * cv;
                }
            });
        y
    }
}

impl CustomOp1 for RopeOp {
    fn name(&self) -> &'static str {
        "argn-rope2d"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let out = match float_dtype("rope2d", &[s])? {
            candle::DType::F32 => output(self.run::<f32>(input("rope2d", s, l)?)),
            _ => output(self.run::<f64>(input("rope2d", s, l)?)),
        };
        Ok((out, l.shape().clone()))
    }

    fn bwd(&self, _x: &Tensor, _res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        let inverse = RopeOp {
            rope: self.rope.clone(),
            inverse: !self.inverse,
        };
        Ok(Some(grad.contiguous()?.apply_op1_no_bwd(&inverse)?))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::ops::gradcheck::{check_gradients, random_tensor};
    use candle::{DType, Device};

    #[test]
    fn transposed_positions_get_different_codes() {
        // A map that is 1 at one pixel: rotations at (1, 2) and (2, 1) must differ.
        let dev = Device::Cpu;
        let rope = Rope2d::new(8, 4, 4).unwrap();
        let at = |y: usize, x: usize| {
            let mut v = vec![0f64; 8 * 16];
            for c in 0..8 {
                v[c * 16 + y * 4 + x] = 1.0;
            }
            let t = Tensor::from_vec(v, (1, 8, 4, 4), &dev).unwrap();
            let out = rope
                .apply(&t)
                .unwrap()
                .flatten_all()
                .unwrap()
                .to_vec1::<f64>()
                .unwrap();
            (0..8).map(|c| out[c * 16 + y * 4 + x]).collect::<Vec<_>>()
        };
        let (a, b) = (at(1, 2), at(2, 1));
        let diff: f64 = a.iter().zip(&b).map(|(p, q)| (p - q).abs()).sum();
        assert!(diff > 0.1, "(1,2) and (2,1) collide: {a:?} vs {b:?}");
    }

    #[test]
    fn rope_gradient_check_f64() {
        let x = random_tensor((2, 8, 3, 5), -1.0, 1.0, 3, DType::F64, &Device::Cpu);
        let rope = Rope2d::new(8, 3, 5).unwrap();
        let err = check_gradients(&[x], |t| rope.apply(&t[0]), 40);
        assert!(err <= 1e-6, "relative gradient error {err}");
    }
}
