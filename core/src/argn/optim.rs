//! AdamW (decoupled weight decay, as PyTorch's `torch.optim.AdamW` and candle-nn's), updating
//! each parameter in place in one parallel pass instead of ~ten tensor operations.
//!
//! It implements [`candle_nn::Optimizer`] with [`candle_nn::ParamsAdamW`], so it drops in
//! where candle-nn's AdamW is used (`backward_step` included).

use super::ops::Real;
use candle::backprop::GradStore;
use candle::{CpuStorage, InplaceOp2, Layout, Result, Var};
use candle_nn::{Optimizer, ParamsAdamW};
use rayon::prelude::*;
use std::cell::RefCell;

/// First and second moments of one parameter, in its dtype.
enum Moments {
    F32(Vec<f32>, Vec<f32>),
    F64(Vec<f64>, Vec<f64>),
}

/// AdamW over a set of f32/f64 variables.
///
/// ```
/// use candle::{Device, Tensor, Var};
/// use candle_nn::{Optimizer, ParamsAdamW};
/// let x = Var::new(&[3f32, -2.0], &Device::Cpu).unwrap();
/// let mut opt = rgmp::argn::optim::AdamW::new(vec![x.clone()], ParamsAdamW {
///     lr: 0.1,
///     ..Default::default()
/// })
/// .unwrap();
/// for _ in 0..200 {
///     opt.backward_step(&x.as_tensor().sqr().unwrap().sum_all().unwrap()).unwrap();
/// }
/// let v = x.as_tensor().to_vec1::<f32>().unwrap();
/// assert!(v.iter().all(|v| v.abs() < 0.05), "{v:?}");
/// ```
pub struct AdamW {
    vars: Vec<(Var, Moments)>,
    params: ParamsAdamW,
    step: i32,
}

/// Elements per parallel task.
const CHUNK: usize = 1 << 14;

/// One in-place update of a parameter from its gradient.
struct Update<'a> {
    moments: RefCell<&'a mut Moments>,
    lr: f64,
    decay: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    /// 1 / (1 − β1^t), 1 / (1 − β2^t)
    scale_m: f64,
    scale_v: f64,
}

impl Update<'_> {
    fn run<T: Real>(&self, theta: &mut [T], g: &[T], m: &mut [T], v: &mut [T]) {
        let c = |x: f64| T::from_f64(x);
        let (b1, b2, nb1, nb2) = (
            c(self.beta1),
            c(self.beta2),
            c(1.0 - self.beta1),
            c(1.0 - self.beta2),
        );
        let (keep, lr, eps) = (c(1.0 - self.lr * self.decay), c(self.lr), c(self.eps));
        let (sm, sv) = (c(self.scale_m), c(self.scale_v));
        theta
            .par_chunks_mut(CHUNK)
            .zip(g.par_chunks(CHUNK))
            .zip(m.par_chunks_mut(CHUNK).zip(v.par_chunks_mut(CHUNK)))
            .for_each(|((theta, g), (m, v))| {
                for i in 0..theta.len() {
                    let gi = g[i];
                    let mi = b1 * m[i] + nb1 * gi;
                    let vi = b2 * v[i] + nb2 * gi * gi;
                    m[i] = mi;
                    v[i] = vi;
                    theta[i] = theta[i] * keep - lr * (mi * sm) / ((vi * sv).sqrt() + eps);
                }
            });
    }
}

impl InplaceOp2 for Update<'_> {
    fn name(&self) -> &'static str {
        "argn-adamw"
    }

    fn cpu_fwd(
        &self,
        s1: &mut CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<()> {
        if !l1.is_contiguous() || l1.start_offset() != 0 {
            candle::bail!("adamw: parameters must be contiguous");
        }
        let mut moments = self.moments.borrow_mut();
        match (s1, &mut **moments) {
            (CpuStorage::F32(theta), Moments::F32(m, v)) => {
                let g = super::ops::input::<f32>("adamw", s2, l2)?;
                self.run(theta, g, m, v)
            }
            (CpuStorage::F64(theta), Moments::F64(m, v)) => {
                let g = super::ops::input::<f64>("adamw", s2, l2)?;
                self.run(theta, g, m, v)
            }
            _ => candle::bail!("adamw: parameter and moment dtypes differ"),
        }
        Ok(())
    }
}

impl Optimizer for AdamW {
    type Config = ParamsAdamW;

    fn new(vars: Vec<Var>, params: ParamsAdamW) -> Result<Self> {
        let vars = vars
            .into_iter()
            .map(|var| {
                let n = var.elem_count();
                let moments = match var.dtype() {
                    candle::DType::F32 => Moments::F32(vec![0.0; n], vec![0.0; n]),
                    candle::DType::F64 => Moments::F64(vec![0.0; n], vec![0.0; n]),
                    d => candle::bail!("adamw: only f32 and f64 parameters, got {d:?}"),
                };
                Ok((var, moments))
            })
            .collect::<Result<_>>()?;
        Ok(AdamW {
            vars,
            params,
            step: 0,
        })
    }

    fn step(&mut self, grads: &GradStore) -> Result<()> {
        self.step += 1;
        let p = &self.params;
        let scale_m = 1.0 / (1.0 - p.beta1.powi(self.step));
        let scale_v = 1.0 / (1.0 - p.beta2.powi(self.step));
        for (var, moments) in &mut self.vars {
            let Some(g) = grads.get(var) else { continue };
            let g = g.contiguous()?;
            let update = Update {
                moments: RefCell::new(moments),
                lr: p.lr,
                decay: p.weight_decay,
                beta1: p.beta1,
                beta2: p.beta2,
                eps: p.eps,
                scale_m,
                scale_v,
            };
            var.as_tensor().inplace_op2(&g, &update)?;
        }
        Ok(())
    }

    fn learning_rate(&self) -> f64 {
        self.params.lr
    }

    fn set_learning_rate(&mut self, lr: f64) {
        self.params.lr = lr;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::ops::gradcheck::random_tensor;
    use candle::{DType, Device, Tensor};

    #[test]
    fn matches_candle_nn_adamw() {
        let dev = Device::Cpu;
        let init = random_tensor((3, 50_000), -1.0, 1.0, 1, DType::F32, &dev);
        let target = random_tensor((3, 50_000), -1.0, 1.0, 2, DType::F32, &dev);
        let params = ParamsAdamW {
            lr: 0.01,
            weight_decay: 0.1,
            ..Default::default()
        };
        let ours = Var::from_tensor(&init).unwrap();
        let theirs = Var::from_tensor(&init).unwrap();
        let mut a = AdamW::new(vec![ours.clone()], params.clone()).unwrap();
        let mut b = candle_nn::AdamW::new(vec![theirs.clone()], params).unwrap();
        let loss = |x: &Var| {
            (x.as_tensor() - &target)
                .unwrap()
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
        };
        for _ in 0..5 {
            a.backward_step(&loss(&ours)).unwrap();
            b.backward_step(&loss(&theirs)).unwrap();
        }
        let d: Tensor = (ours.as_tensor() - theirs.as_tensor())
            .unwrap()
            .abs()
            .unwrap();
        let d = d.max_all().unwrap().to_scalar::<f32>().unwrap();
        assert!(d < 1e-6, "max difference {d}");
        let moved = (ours.as_tensor() - &init)
            .unwrap()
            .abs()
            .unwrap()
            .max_all()
            .unwrap();
        assert!(moved.to_scalar::<f32>().unwrap() > 0.01);
    }
}
