//! Fused elementwise ops of the ARGN block: each is one pass forward and one pass backward,
//! where the same expression from candle's ops costs several passes (and as many gradient
//! buffers) each way.
//!
//! - [`sigmoid`]: `σ(x)`, with a branch-free exponential;
//! - [`srelu`]: squared ReLU `max(x, 0)²`;
//! - [`gated_residual`]: `x + σ(gate) ⊙ act(y)` with `act` the identity (spatial mixing,
//!   `F_res = F0 + σ(R) ⊙ WKV`) or squared ReLU (channel mixing, Eq. 5);
//! - [`upsampled_sum`]: `p1 + up(q2) + up(q3)`, the three-stage fusion's sum of maps of three
//!   resolutions.

use super::{cpu_slice, float_dtype, input, output, Real};
use candle::{CpuStorage, CustomOp1, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// Elements per parallel task.
const CHUNK: usize = 1 << 14;

#[inline(always)]
fn sig<T: Real>(x: T) -> T {
    // σ(x) = 1/(1 + e^−x) for x ≥ 0 and e^x/(1 + e^x) otherwise: e^{−|x|} never overflows.
    let e = T::exp_nonpos(if x >= T::zero() { T::zero() - x } else { x });
    let one = T::one();
    if x >= T::zero() {
        one / (one + e)
    } else {
        e / (one + e)
    }
}

#[inline(always)]
fn relu<T: Real>(x: T) -> T {
    if x > T::zero() {
        x
    } else {
        T::zero()
    }
}

/// Elementwise map of one input in parallel chunks.
fn map1<T: Real>(x: &[T], f: impl Fn(T) -> T + Sync) -> Vec<T> {
    let mut y = vec![T::zero(); x.len()];
    y.par_chunks_mut(CHUNK)
        .zip(x.par_chunks(CHUNK))
        .for_each(|(y, x)| y.iter_mut().zip(x).for_each(|(y, &x)| *y = f(x)));
    y
}

/// Elementwise map of two inputs (same length) in parallel chunks.
fn map2<T: Real>(a: &[T], b: &[T], f: impl Fn(T, T) -> T + Sync) -> Vec<T> {
    let mut y = vec![T::zero(); a.len()];
    y.par_chunks_mut(CHUNK)
        .zip(a.par_chunks(CHUNK).zip(b.par_chunks(CHUNK)))
        .for_each(|(y, (a, b))| {
            for ((y, &a), &b) in y.iter_mut().zip(a).zip(b) {
                *y = f(a, b);
            }
        });
    y
}

/// Runs `$run::<T>` for the float dtype of `$t` (f32 or f64).
macro_rules! by_dtype {
    ($t:expr, $op:literal, $run:ident ( $($arg:expr),* )) => {
        match $t.dtype() {
            candle::DType::F32 => $run::<f32>($($arg),*),
            candle::DType::F64 => $run::<f64>($($arg),*),
            d => candle::bail!("{}: only f32 and f64 are supported, got {d:?}", $op),
        }
    };
}

// ---------------------------------------------------------------------------------------------

#[derive(Clone, Copy)]
enum Unary {
    Sigmoid,
    SquaredRelu,
}

impl CustomOp1 for Unary {
    fn name(&self) -> &'static str {
        match self {
            Unary::Sigmoid => "argn-sigmoid",
            Unary::SquaredRelu => "argn-srelu",
        }
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        fn run<T: Real>(op: Unary, x: &[T]) -> CpuStorage {
            output(match op {
                Unary::Sigmoid => map1(x, sig),
                Unary::SquaredRelu => map1(x, |x| relu(x) * relu(x)),
            })
        }
        let name = self.name();
        let out = match float_dtype(name, &[s])? {
            candle::DType::F32 => run::<f32>(*self, input(name, s, l)?),
            _ => run::<f64>(*self, input(name, s, l)?),
        };
        Ok((out, l.shape().clone()))
    }

    fn bwd(&self, x: &Tensor, res: &Tensor, grad: &Tensor) -> Result<Option<Tensor>> {
        fn run<T: Real>(op: Unary, x: &Tensor, res: &Tensor, g: &Tensor) -> Result<Tensor> {
            let g = g.contiguous()?;
            let (gs, gl) = g.storage_and_layout();
            let gd = cpu_slice::<T>(&gs, gl)?;
            let dx = match op {
                Unary::Sigmoid => {
                    let (ys, yl) = res.storage_and_layout();
                    map2(cpu_slice::<T>(&ys, yl)?, gd, |y, g| g * y * (T::one() - y))
                }
                Unary::SquaredRelu => {
                    let (xs, xl) = x.storage_and_layout();
                    let two = T::from_f64(2.0);
                    map2(cpu_slice::<T>(&xs, xl)?, gd, |x, g| g * two * relu(x))
                }
            };
            Tensor::from_vec(dx, x.shape(), x.device())
        }
        Ok(Some(by_dtype!(x, "argn-unary", run(*self, x, res, grad))?))
    }
}

/// `σ(x)`, elementwise; differentiable.
pub fn sigmoid(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Unary::Sigmoid)
}

/// `max(x, 0)²`, elementwise; differentiable.
pub fn srelu(x: &Tensor) -> Result<Tensor> {
    x.contiguous()?.apply_op1(Unary::SquaredRelu)
}

// ---------------------------------------------------------------------------------------------

/// What [`gated_residual`] applies to its third input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Activation {
    Identity,
    SquaredRelu,
}

struct GatedResidual(Activation);

impl GatedResidual {
    #[inline(always)]
    fn act<T: Real>(&self, y: T) -> (T, T) {
        // (act(y), act'(y))
        match self.0 {
            Activation::Identity => (y, T::one()),
            Activation::SquaredRelu => {
                let r = relu(y);
                (r * r, T::from_f64(2.0) * r)
            }
        }
    }
}

impl CustomOp3 for GatedResidual {
    fn name(&self) -> &'static str {
        "argn-gated-residual"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sg: &CpuStorage,
        lg: &Layout,
        sy: &CpuStorage,
        ly: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        fn run<T: Real>(op: &GatedResidual, x: &[T], g: &[T], y: &[T]) -> Vec<T> {
            let mut out = vec![T::zero(); x.len()];
            out.par_chunks_mut(CHUNK)
                .zip(x.par_chunks(CHUNK))
                .zip(g.par_chunks(CHUNK).zip(y.par_chunks(CHUNK)))
                .for_each(|((o, x), (g, y))| {
                    for i in 0..o.len() {
                        o[i] = x[i] + sig(g[i]) * op.act(y[i]).0;
                    }
                });
            out
        }
        let name = self.name();
        let out = match float_dtype(name, &[sx, sg, sy])? {
            candle::DType::F32 => output(run::<f32>(
                self,
                input(name, sx, lx)?,
                input(name, sg, lg)?,
                input(name, sy, ly)?,
            )),
            _ => output(run::<f64>(
                self,
                input(name, sx, lx)?,
                input(name, sg, lg)?,
                input(name, sy, ly)?,
            )),
        };
        Ok((out, lx.shape().clone()))
    }

    fn bwd(
        &self,
        _x: &Tensor,
        gate: &Tensor,
        y: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        fn run<T: Real>(
            op: &GatedResidual,
            gate: &Tensor,
            y: &Tensor,
            grad: &Tensor,
        ) -> Result<[Tensor; 2]> {
            let grad_c = grad.contiguous()?;
            let (ds, dl) = grad_c.storage_and_layout();
            let (gs, gl) = gate.storage_and_layout();
            let (ys, yl) = y.storage_and_layout();
            let (d, g, yv) = (
                cpu_slice::<T>(&ds, dl)?,
                cpu_slice::<T>(&gs, gl)?,
                cpu_slice::<T>(&ys, yl)?,
            );
            let mut dg = vec![T::zero(); d.len()];
            let mut dy = vec![T::zero(); d.len()];
            dg.par_chunks_mut(CHUNK)
                .zip(dy.par_chunks_mut(CHUNK))
                .zip(d.par_chunks(CHUNK))
                .zip(g.par_chunks(CHUNK).zip(yv.par_chunks(CHUNK)))
                .for_each(|(((dg, dy), d), (g, y))| {
                    for i in 0..d.len() {
                        let s = sig(g[i]);
                        let (a, da) = op.act(y[i]);
                        dg[i] = d[i] * a * s * (T::one() - s);
                        dy[i] = d[i] * s * da;
                    }
                });
            let dev = gate.device();
            Ok([
                Tensor::from_vec(dg, gate.shape(), dev)?,
                Tensor::from_vec(dy, y.shape(), dev)?,
            ])
        }
        let [dg, dy] = by_dtype!(gate, "argn-gated-residual", run(self, gate, y, grad))?;
        Ok((Some(grad.clone()), Some(dg), Some(dy)))
    }
}

/// `x + σ(gate) ⊙ act(y)` for three tensors of one shape; differentiable in all three.
pub fn gated_residual(x: &Tensor, gate: &Tensor, y: &Tensor, act: Activation) -> Result<Tensor> {
    if x.dims() != gate.dims() || x.dims() != y.dims() {
        candle::bail!(
            "gated_residual: shapes {:?}, {:?}, {:?} differ",
            x.dims(),
            gate.dims(),
            y.dims()
        );
    }
    x.contiguous()?
        .apply_op3(&gate.contiguous()?, &y.contiguous()?, GatedResidual(act))
}

// ---------------------------------------------------------------------------------------------

/// The integer factor by which `q (B, C, h, w)` is upsampled to `(B, C, H, W)`.
fn factor(q: &[usize], (b, c, h, w): (usize, usize, usize, usize)) -> Option<usize> {
    match *q {
        [qb, qc, qh, qw] if (qb, qc) == (b, c) && qh > 0 && qw > 0 => {
            (h % qh == 0 && w % qw == 0 && h / qh == w / qw).then_some(h / qh)
        }
        _ => None,
    }
}

/// The op, with the upsampling factors of `q2` and `q3` ([`upsampled_sum`] checks them).
struct UpsampledSum {
    factors: [usize; 2],
}

impl CustomOp3 for UpsampledSum {
    fn name(&self) -> &'static str {
        "argn-upsampled-sum"
    }

    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
        s3: &CpuStorage,
        l3: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        fn run<T: Real>(
            dims: (usize, usize),
            [f2, f3]: [usize; 2],
            p: &[T],
            a: &[T],
            z: &[T],
        ) -> Vec<T> {
            let (h, w) = dims;
            let (w2, w3) = (w / f2, w / f3);
            let (n2, n3) = ((h / f2) * w2, (h / f3) * w3);
            let mut out = vec![T::zero(); p.len()];
            out.par_chunks_mut(h * w)
                .zip(p.par_chunks(h * w))
                .enumerate()
                .for_each(|(k, (o, p))| {
                    let (a, z) = (&a[k * n2..(k + 1) * n2], &z[k * n3..(k + 1) * n3]);
                    for y in 0..h {
                        let (ar, zr) = (&a[y / f2 * w2..][..w2], &z[y / f3 * w3..][..w3]);
                        for x in 0..w {
                            // In the order of `(p1 + up(q2)) + up(q3)`.
                            o[y * w + x] = (p[y * w + x] + ar[x / f2]) + zr[x / f3];
                        }
                    }
                });
            out
        }
        let name = self.name();
        let (_, _, h, w) = l1.shape().dims4()?;
        let (hw, f) = ((h, w), self.factors);
        let out = match float_dtype(name, &[s1, s2, s3])? {
            candle::DType::F32 => output(run::<f32>(
                hw,
                f,
                input(name, s1, l1)?,
                input(name, s2, l2)?,
                input(name, s3, l3)?,
            )),
            _ => output(run::<f64>(
                hw,
                f,
                input(name, s1, l1)?,
                input(name, s2, l2)?,
                input(name, s3, l3)?,
            )),
        };
        Ok((out, l1.shape().clone()))
    }

    fn bwd(
        &self,
        p1: &Tensor,
        q2: &Tensor,
        q3: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        /// The gradient of an upsampled input: each of its pixels sums its `f × f` block.
        fn pooled<T: Real>(
            g: &[T],
            (h, w): (usize, usize),
            f: usize,
            q: &Tensor,
        ) -> Result<Tensor> {
            let (hq, wq) = (h / f, w / f);
            let mut d = vec![T::zero(); q.elem_count()];
            d.par_chunks_mut(hq * wq)
                .zip(g.par_chunks(h * w))
                .for_each(|(d, g)| {
                    for y in 0..h {
                        let row = &mut d[y / f * wq..][..wq];
                        for (x, &v) in g[y * w..(y + 1) * w].iter().enumerate() {
                            row[x / f] += v;
                        }
                    }
                });
            Tensor::from_vec(d, q.shape(), q.device())
        }
        fn run<T: Real>(
            [f2, f3]: [usize; 2],
            p1: &Tensor,
            q2: &Tensor,
            q3: &Tensor,
            grad: &Tensor,
        ) -> Result<[Tensor; 2]> {
            let (_, _, h, w) = p1.dims4()?;
            let grad = grad.contiguous()?;
            let (gs, gl) = grad.storage_and_layout();
            let g = cpu_slice::<T>(&gs, gl)?;
            Ok([pooled(g, (h, w), f2, q2)?, pooled(g, (h, w), f3, q3)?])
        }
        let [d2, d3] = by_dtype!(
            p1,
            "argn-upsampled-sum",
            run(self.factors, p1, q2, q3, grad)
        )?;
        Ok((Some(grad.clone()), Some(d2), Some(d3)))
    }
}

/// `p1 + up(q2) + up(q3)` in one pass: `p1 (B, C, H, W)` plus `q2` and `q3`, each `(B, C, H/f,
/// W/f)` for an integer factor `f`, upsampled to `H × W` by nearest neighbour (ARGN's
/// three-stage fusion; the same values as candle's `upsample_nearest2d` and adds, bit for bit).
/// Differentiable in all three.
pub fn upsampled_sum(p1: &Tensor, q2: &Tensor, q3: &Tensor) -> Result<Tensor> {
    let dims = p1.dims4()?;
    let factor_of = |q: &Tensor| {
        factor(q.dims(), dims).ok_or_else(|| {
            candle::Error::Msg(format!(
                "upsampled_sum: {:?} does not upsample to {:?} by an integer factor",
                q.dims(),
                p1.dims()
            ))
        })
    };
    let factors = [factor_of(q2)?, factor_of(q3)?];
    p1.contiguous()?.apply_op3(
        &q2.contiguous()?,
        &q3.contiguous()?,
        UpsampledSum { factors },
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::ops::gradcheck::{check_gradients, random_tensor};
    use candle::{DType, Device};

    fn max_diff(a: &Tensor, b: &Tensor) -> f64 {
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
            .to_scalar()
            .unwrap()
    }

    #[test]
    fn fused_ops_match_candle_expressions() {
        let dev = Device::Cpu;
        for dtype in [DType::F32, DType::F64] {
            let x = random_tensor((2, 3, 40, 50), -30.0, 30.0, 1, dtype, &dev);
            let g = random_tensor((2, 3, 40, 50), -5.0, 5.0, 2, dtype, &dev);
            let y = random_tensor((2, 3, 40, 50), -2.0, 2.0, 3, dtype, &dev);
            let want = candle_nn::ops::sigmoid(&x).unwrap();
            assert!(max_diff(&sigmoid(&x).unwrap(), &want) < 1e-6);
            let want = x.relu().unwrap().sqr().unwrap();
            assert!(max_diff(&srelu(&x).unwrap(), &want) < 1e-9);
            let sg = candle_nn::ops::sigmoid(&g).unwrap();
            let want = (&x + (&sg * &y).unwrap()).unwrap();
            let got = gated_residual(&x, &g, &y, Activation::Identity).unwrap();
            assert!(max_diff(&got, &want) < 1e-5);
            let want = (&x + (&sg * y.relu().unwrap().sqr().unwrap()).unwrap()).unwrap();
            let got = gated_residual(&x, &g, &y, Activation::SquaredRelu).unwrap();
            assert!(max_diff(&got, &want) < 1e-5);
        }
    }

    #[test]
    fn upsampled_sum_is_candles_upsample_and_adds_bit_for_bit() {
        let dev = Device::Cpu;
        for dtype in [DType::F32, DType::F64] {
            let p1 = random_tensor((2, 3, 8, 8), -1.0, 1.0, 11, dtype, &dev);
            let q2 = random_tensor((2, 3, 4, 4), -1.0, 1.0, 12, dtype, &dev);
            let q3 = random_tensor((2, 3, 2, 2), -1.0, 1.0, 13, dtype, &dev);
            let want = ((&p1 + q2.upsample_nearest2d(8, 8).unwrap()).unwrap()
                + q3.upsample_nearest2d(8, 8).unwrap())
            .unwrap();
            let got = upsampled_sum(&p1, &q2, &q3).unwrap();
            assert_eq!(max_diff(&got, &want), 0.0);
        }
        // Factors must be integers, and equal across rows and columns.
        let t = |d: (usize, usize, usize, usize)| Tensor::zeros(d, DType::F32, &dev).unwrap();
        for bad in [(1, 2, 3, 3), (1, 2, 4, 2), (1, 3, 4, 4)] {
            let e = upsampled_sum(&t((1, 2, 8, 8)), &t(bad), &t((1, 2, 2, 2))).unwrap_err();
            assert!(e.to_string().contains("integer factor"), "{e}");
        }
    }

    #[test]
    fn upsampled_sum_gradient_check_f64() {
        let dev = Device::Cpu;
        let t = |d: (usize, usize, usize, usize), seed| {
            random_tensor(d, -1.0, 1.0, seed, DType::F64, &dev)
        };
        let (p1, q2, q3) = (
            t((2, 2, 8, 8), 21),
            t((2, 2, 4, 4), 22),
            t((2, 2, 1, 1), 23),
        );
        let err = check_gradients(&[p1, q2, q3], |x| upsampled_sum(&x[0], &x[1], &x[2]), 40);
        assert!(err <= 1e-6, "relative gradient error {err}");
    }

    #[test]
    fn fused_ops_gradient_check_f64() {
        let dev = Device::Cpu;
        let t = |seed| random_tensor((2, 3, 4, 5), -2.0, 2.0, seed, DType::F64, &dev);
        let err = check_gradients(&[t(1)], |x| sigmoid(&x[0]), 40);
        assert!(err <= 1e-6, "sigmoid: {err}");
        let err = check_gradients(&[t(2)], |x| srelu(&x[0]), 40);
        assert!(err <= 1e-6, "srelu: {err}");
        for act in [Activation::Identity, Activation::SquaredRelu] {
            let err = check_gradients(
                &[t(3), t(4), t(5)],
                |x| gated_residual(&x[0], &x[1], &x[2], act),
                40,
            );
            assert!(err <= 1e-6, "gated residual {act:?}: {err}");
        }
    }
}
