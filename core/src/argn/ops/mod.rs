//! Custom CPU ops for ARGN, each with a forward and a hand-written backward.
//!
//! candle's stock CPU kernels are either missing what ARGN needs (a linear-time WKV scan,
//! a padded 3×3/stride-2 max-pool with backward) or too slow for training (conv2d backward goes
//! through a naive transposed-convolution loop). This module owns:
//!
//! - [`wkv`]: the RWKV-style recurrence of Eq. 3, one sequential scan per (batch, channel),
//!   parallel over (batch, channel); [`wkv_reference`] is a slow O(N²) tensor version for tests.
//! - [`conv2d`]: im2col + `gemm` forward and backward (bias fused).
//! - [`max_pool2d`]: 3×3, stride 2, padding 1.
//! - [`channel_layer_norm`] and [`batch_norm`]: normalisations fused into one pass each.
//! - [`Rope2d`]: 2-D axial rotary embedding (no parameters, backward = inverse rotation).
//! - [`sigmoid`], [`srelu`], [`gated_residual`]: the block's elementwise chains, fused.
//!
//! Every op accepts f32 and f64 tensors on the CPU device.
//!
//! ```
//! use candle::{Device, Tensor};
//! use rgmp::argn::ops;
//! let x = Tensor::ones((1, 2, 5, 5), candle::DType::F32, &Device::Cpu).unwrap();
//! let w = Tensor::ones((3, 2, 3, 3), candle::DType::F32, &Device::Cpu).unwrap();
//! let y = ops::conv2d(&x, &w, None, 1, 1).unwrap();
//! assert_eq!(y.dims(), &[1, 3, 5, 5]);
//! assert_eq!(ops::max_pool2d(&y).unwrap().dims(), &[1, 3, 3, 3]);
//! ```

mod conv2d;
mod fused;
mod max_pool2d;
mod norm;
mod rope;
mod wkv;

#[cfg(test)]
pub(crate) mod gradcheck;

pub use conv2d::conv2d;
pub use fused::{gated_residual, sigmoid, srelu, Activation};
pub use max_pool2d::max_pool2d;
#[allow(unused_imports)]
pub(crate) use norm::channel_moments;
pub use norm::{batch_norm, channel_layer_norm, BatchNormStats};
pub use rope::Rope2d;
pub use wkv::{wkv, wkv_packed, wkv_packed_grads, wkv_reference};

use candle::backend::BackendStorage;
use candle::{CpuStorage, Layout, Result, Storage, WithDType};
use std::cell::RefCell;

/// The float types the ops run on (f32 and f64), with the few functions they need.
pub(crate) trait Real: WithDType + Send + Sync {
    fn sqrt(self) -> Self;
    /// `e^x` for `x ≤ 0`, written so that a loop over lanes vectorises (f32: polynomial,
    /// a few ulp; f64: the library `exp`).
    fn exp_nonpos(self) -> Self;
    /// Calls `f` with a scratch buffer of `len` elements whose content is unspecified.
    ///
    /// The buffer is thread-local and reused; if it is already in use on this thread (a nested
    /// call through rayon work stealing), a fresh one is allocated instead.
    fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [Self]) -> R) -> R;
}

macro_rules! impl_real {
    ($t:ty, $tls:ident, $exp_nonpos:path) => {
        thread_local! {
            static $tls: RefCell<Vec<$t>> = const { RefCell::new(Vec::new()) };
        }
        impl Real for $t {
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn exp_nonpos(self) -> Self {
                $exp_nonpos(self)
            }
            fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [Self]) -> R) -> R {
                $tls.with(|cell| match cell.try_borrow_mut() {
                    Ok(mut buf) => {
                        if buf.len() < len {
                            buf.resize(len, 0.0);
                        }
                        f(&mut buf[..len])
                    }
                    Err(_) => f(&mut vec![0.0; len]),
                })
            }
        }
    };
}
impl_real!(f32, SCRATCH_F32, exp_nonpos_f32);
impl_real!(f64, SCRATCH_F64, f64::exp);

/// `e^x` for `x ≤ 0` in f32 without branches or calls: `x = n·ln2 + r`, a degree-6 Taylor
/// polynomial for `e^r` on |r| ≤ ln2/2 (relative error < 2e-7), times `2^n` built from bits.
/// Arguments below −87 (results under the smallest normal) give `e^−87`.
#[inline(always)]
fn exp_nonpos_f32(x: f32) -> f32 {
    const LOG2E: f32 = std::f32::consts::LOG2_E;
    const LN2_HI: f32 = 0.693_145_75;
    const LN2_LO: f32 = 1.428_606_8e-6;
    const ROUND: f32 = 12_582_912.0; // 1.5 · 2^23: adding and subtracting rounds to integer
    let x = x.clamp(-87.0, 0.0);
    let t = x * LOG2E + ROUND;
    let n = t - ROUND;
    let r = (x - n * LN2_HI) - n * LN2_LO;
    let p = 1.0
        + r * (1.0
            + r * (0.5
                + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0 + r * (1.0 / 720.0))))));
    // The low mantissa bits of `t` hold n in two's complement: 2^n without a float→int
    // conversion (whose saturating semantics would not vectorise).
    let n_bits = t.to_bits().wrapping_sub(ROUND.to_bits());
    p * f32::from_bits(n_bits.wrapping_add(127) << 23)
}

/// The contiguous data of one op input, or an error naming the op.
pub(crate) fn input<'a, T: Real>(
    op: &str,
    storage: &'a CpuStorage,
    layout: &Layout,
) -> Result<&'a [T]> {
    let (start, end) = layout
        .contiguous_offsets()
        .ok_or_else(|| candle::Error::Msg(format!("{op}: input must be contiguous")))?;
    Ok(&storage.as_slice::<T>()?[start..end])
}

/// The contiguous CPU data behind the storage guard of a contiguous tensor (from
/// `t.contiguous()?.storage_and_layout()`).
pub(crate) fn cpu_slice<'a, T: Real>(storage: &'a Storage, layout: &Layout) -> Result<&'a [T]> {
    match storage {
        Storage::Cpu(cpu) => input::<T>("tensor", cpu, layout),
        _ => candle::bail!("ARGN ops run on the CPU device only"),
    }
}

/// Wraps an owned result vector as the output of a custom op.
pub(crate) fn output<T: Real>(data: Vec<T>) -> CpuStorage {
    T::to_cpu_storage_owned(data)
}

/// Checks that every input is f32 or f64 and that all share one dtype.
pub(crate) fn float_dtype(op: &str, storages: &[&CpuStorage]) -> Result<candle::DType> {
    let dtype = storages[0].dtype();
    if !matches!(dtype, candle::DType::F32 | candle::DType::F64) {
        candle::bail!("{op}: only f32 and f64 are supported, got {dtype:?}");
    }
    if let Some(s) = storages.iter().find(|s| s.dtype() != dtype) {
        candle::bail!("{op}: mixed dtypes {dtype:?} and {:?}", s.dtype());
    }
    Ok(dtype)
}

/// A row-major strided matrix view: element (i, j) is at `data[i * rs + j * cs]`.
#[derive(Clone, Copy)]
pub(crate) struct Mat<'a, T> {
    pub data: &'a [T],
    pub rs: usize,
    pub cs: usize,
}

impl<'a, T> Mat<'a, T> {
    /// A contiguous row-major matrix with `cols` columns.
    pub fn rows(data: &'a [T], cols: usize) -> Self {
        Mat {
            data,
            rs: cols,
            cs: 1,
        }
    }
    /// The transpose of a contiguous row-major matrix with `cols` columns.
    pub fn transposed(data: &'a [T], cols: usize) -> Self {
        Mat {
            data,
            rs: 1,
            cs: cols,
        }
    }
    fn check(&self, rows: usize, cols: usize) {
        if rows > 0 && cols > 0 {
            let last = (rows - 1) * self.rs + (cols - 1) * self.cs;
            assert!(last < self.data.len(), "gemm operand out of bounds");
        }
    }
}

/// `dst (m×n, contiguous rows) = [dst +] a (m×k) · b (k×n)`; `parallel` lets gemm use rayon.
pub(crate) fn gemm<T: Real>(
    (m, n, k): (usize, usize, usize),
    dst: &mut [T],
    accumulate: bool,
    a: Mat<'_, T>,
    b: Mat<'_, T>,
    parallel: bool,
) {
    assert!(dst.len() >= m * n, "gemm destination too small");
    a.check(m, k);
    b.check(k, n);
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst[..m * n].fill(T::zero());
        }
        return;
    }
    let threads = rayon::current_num_threads();
    let parallelism = if parallel && threads > 1 {
        gemm::Parallelism::Rayon(threads)
    } else {
        gemm::Parallelism::None
    };
    // SAFETY: the bounds of all three operands were checked above for the given strides, and
    // `dst` does not alias `a` or `b` (it is a distinct `&mut`).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            a.data.as_ptr(),
            a.cs as isize,
            a.rs as isize,
            b.data.as_ptr(),
            b.cs as isize,
            b.rs as isize,
            if accumulate { T::one() } else { T::zero() },
            T::one(),
            false,
            false,
            false,
            parallelism,
        )
    }
}

/// Whether a batch should be split across rayon threads (one image per task) rather than
/// letting each gemm use all threads.
pub(crate) fn split_batch(batch: usize) -> bool {
    batch >= 2 && rayon::current_num_threads() > 1
}

/// Number of contiguous chunks a batch is cut into when it is split across threads.
pub(crate) fn batch_chunks(batch: usize) -> usize {
    batch.min(rayon::current_num_threads()).max(1)
}

#[cfg(test)]
mod tests {
    #[test]
    fn fast_exp_is_accurate_on_its_domain() {
        let mut worst = 0f64;
        for i in 0..=200_000 {
            let x = -87.0 * i as f64 / 200_000.0;
            let got = super::exp_nonpos_f32(x as f32) as f64;
            let want = (x as f32 as f64).exp();
            worst = worst.max((got - want).abs() / want);
        }
        assert!(worst < 5e-7, "worst relative error {worst}");
        assert_eq!(super::exp_nonpos_f32(0.0), 1.0);
        assert!(super::exp_nonpos_f32(-1e4) > 0.0);
    }
}
