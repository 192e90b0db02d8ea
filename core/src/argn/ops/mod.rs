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
pub use fused::{gated_residual, sigmoid, srelu, upsampled_sum, Activation};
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
    /// Writes the transpose of the 16×16 tile `src[r * src_stride + c]` to
    /// `dst[c * dst_stride + r]` with SIMD shuffles and returns true, or returns false (and
    /// writes nothing) when there is no fast path for this type and CPU.
    fn transpose16(
        _src: &[Self],
        _src_stride: usize,
        _dst: &mut [Self],
        _dst_stride: usize,
    ) -> bool {
        false
    }
    /// Calls `f` with a scratch buffer of `len` elements whose content is unspecified.
    ///
    /// The buffer is thread-local and reused; if it is already in use on this thread (a nested
    /// call through rayon work stealing), a fresh one is allocated instead.
    fn with_scratch<R>(len: usize, f: impl FnOnce(&mut [Self]) -> R) -> R;
}

macro_rules! impl_real {
    ($t:ty, $tls:ident, $exp_nonpos:path, $transpose16:path) => {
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
            fn transpose16(src: &[Self], ss: usize, dst: &mut [Self], ds: usize) -> bool {
                $transpose16(src, ss, dst, ds)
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
impl_real!(f32, SCRATCH_F32, exp_nonpos_f32, transpose16_f32);
impl_real!(f64, SCRATCH_F64, f64::exp, no_transpose16);

fn no_transpose16(_: &[f64], _: usize, _: &mut [f64], _: usize) -> bool {
    false
}

/// 16×16 f32 transpose in four butterfly rounds of two-source permutes (AVX-512F).
fn transpose16_f32(src: &[f32], src_stride: usize, dst: &mut [f32], dst_stride: usize) -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        if std::arch::is_x86_feature_detected!("avx512f") {
            assert!(src.len() > 15 * src_stride + 15 && dst.len() > 15 * dst_stride + 15);
            // SAFETY: the CPU has AVX-512F, and all 16 rows of 16 values on both sides are in
            // bounds (checked above).
            unsafe { transpose16_avx512(src.as_ptr(), src_stride, dst.as_mut_ptr(), dst_stride) };
            return true;
        }
    }
    let _ = (src, src_stride, dst, dst_stride);
    false
}

/// Permute indices of the butterfly rounds: `[lo, hi]` for strides 8, 4, 2, 1. Round `s`
/// exchanges, between rows `i` and `i + s` (bit `s` of `i` clear), the columns with bit `s`
/// set in row `i` and clear in row `i + s` (indices ≥ 16 pick from the second row).
#[cfg(target_arch = "x86_64")]
const BUTTERFLY: [[[i32; 16]; 2]; 4] = {
    let mut t = [[[0i32; 16]; 2]; 4];
    let mut round = 0;
    while round < 4 {
        let s = 8 >> round;
        let mut j = 0;
        while j < 16 {
            let set = j & s != 0;
            t[round][0][j] = if set { (j - s + 16) as i32 } else { j as i32 };
            t[round][1][j] = if set { (j + 16) as i32 } else { (j + s) as i32 };
            j += 1;
        }
        round += 1;
    }
    t
};

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f")]
unsafe fn transpose16_avx512(src: *const f32, ss: usize, dst: *mut f32, ds: usize) {
    use std::arch::x86_64::*;
    let mut r: [__m512; 16] = [_mm512_setzero_ps(); 16];
    for (i, row) in r.iter_mut().enumerate() {
        *row = _mm512_loadu_ps(src.add(i * ss));
    }
    macro_rules! round {
        ($k:expr, $s:expr, [$($i:expr),*]) => {{
            let lo = _mm512_loadu_si512(BUTTERFLY[$k][0].as_ptr().cast());
            let hi = _mm512_loadu_si512(BUTTERFLY[$k][1].as_ptr().cast());
            $(
                let (a, b) = (r[$i], r[$i + $s]);
                r[$i] = _mm512_permutex2var_ps(a, lo, b);
                r[$i + $s] = _mm512_permutex2var_ps(a, hi, b);
            )*
        }};
    }
    round!(0, 8, [0, 1, 2, 3, 4, 5, 6, 7]);
    round!(1, 4, [0, 1, 2, 3, 8, 9, 10, 11]);
    round!(2, 2, [0, 1, 4, 5, 8, 9, 12, 13]);
    round!(3, 1, [0, 2, 4, 6, 8, 10, 12, 14]);
    for (i, row) in r.iter().enumerate() {
        _mm512_storeu_ps(dst.add(i * ds), *row);
    }
}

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

/// Spins a candle CPU worker makes after an elementwise op before it parks (candle's
/// default is 25,000).
pub const CANDLE_SPIN_LIMIT: u32 = 50;

/// Settles two of candle's thread choices before any thread starts, each unless the user set
/// its variable:
///
/// - candle's elementwise worker threads park as soon as an op ends
///   (`CANDLE_BARRIER_POOL_SPIN_LIMIT`). candle 0.11 runs large elementwise ops on a pool of
///   its own whose workers spin for 25,000 rounds waiting for the next op. Between ARGN's ops
///   that spinning took the second of two cores from the rayon threads gemm and ARGN's own
///   ops run on: a step took as long with two threads as with one (`examples/step_bench`).
/// - `RAYON_NUM_THREADS` is set to the number of threads rayon's pool starts with anyway
///   ([`std::thread::available_parallelism`]). Without it candle works out its matmuls'
///   thread count anew for every product, reading `/proc/cpuinfo` each time; in the
///   pipeline's step (two threads, 2026-12-24) that cost the forward pass 0.3–1 ms.
///
/// Call this first thing in `main`: it sets environment variables, which candle and rayon
/// read when they start their pools.
pub fn tame_candle_workers() {
    const SPIN: &str = "CANDLE_BARRIER_POOL_SPIN_LIMIT";
    if std::env::var_os(SPIN).is_none() {
        std::env::set_var(SPIN, CANDLE_SPIN_LIMIT.to_string());
    }
    const THREADS: &str = "RAYON_NUM_THREADS";
    if std::env::var_os(THREADS).is_none() {
        if let Ok(n) = std::thread::available_parallelism() {
            std::env::set_var(THREADS, n.to_string());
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

    #[test]
    fn fast_transpose_matches_definition() {
        let (ss, ds) = (21, 17);
        let src: Vec<f32> = (0..16 * ss).map(|i| i as f32).collect();
        let mut dst = vec![-1f32; 16 * ds];
        if !super::transpose16_f32(&src, ss, &mut dst, ds) {
            return; // no AVX-512 here: the scalar path is what runs (and is tested via wkv)
        }
        for r in 0..16 {
            for c in 0..16 {
                assert_eq!(dst[c * ds + r], src[r * ss + c], "({r}, {c})");
            }
        }
    }
}
