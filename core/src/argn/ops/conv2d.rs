//! 2-D convolution by im2col + gemm, forward and backward, with the bias fused.
//!
//! Per image: `Y (Cout × HoWo) = W (Cout × K) · col (K × HoWo)` with `K = Cin·kh·kw`; backward
//! `dcol = Wᵀ · dY` (scattered back by col2im), `dW += dY · colᵀ`, `db += rowsum(dY)`. A 1×1,
//! stride 1, unpadded convolution skips im2col. A batch is split across threads one chunk of
//! images each (gemm single-threaded), a single image lets gemm use every thread.

use super::{batch_chunks, cpu_slice, float_dtype, gemm, input, output, split_batch, Mat, Real};
use candle::{CpuStorage, CustomOp2, CustomOp3, Layout, Result, Shape, Tensor};
use rayon::prelude::*;

/// `conv2d(x (B, Cin, H, W), w (Cout, Cin, kh, kw), bias (Cout,)?)` with a square stride and
/// zero padding on every side. Differentiable in all inputs.
pub fn conv2d(
    x: &Tensor,
    w: &Tensor,
    bias: Option<&Tensor>,
    stride: usize,
    padding: usize,
) -> Result<Tensor> {
    let g = Geom::new(x.dims(), w.dims(), stride, padding)?;
    let op = Conv2d(g);
    let (x, w) = (x.contiguous()?, w.contiguous()?);
    match bias {
        Some(b) => {
            if b.dims() != [g.cout] {
                candle::bail!("conv2d: bias shape {:?}, expected [{}]", b.dims(), g.cout);
            }
            x.apply_op3(&w, &b.contiguous()?, op)
        }
        None => x.apply_op2(&w, op),
    }
}

/// Shapes of one convolution.
#[derive(Debug, Clone, Copy)]
struct Geom {
    b: usize,
    cin: usize,
    h: usize,
    w: usize,
    cout: usize,
    kh: usize,
    kw: usize,
    stride: usize,
    pad: usize,
    ho: usize,
    wo: usize,
}

impl Geom {
    fn new(x: &[usize], w: &[usize], stride: usize, pad: usize) -> Result<Self> {
        let (&[b, cin, h, wd], &[cout, wcin, kh, kw]) = (x, w) else {
            candle::bail!("conv2d: expected 4-D input and weight, got {x:?} and {w:?}");
        };
        if wcin != cin {
            candle::bail!("conv2d: input has {cin} channels, weight expects {wcin}");
        }
        if stride == 0 || h + 2 * pad < kh || wd + 2 * pad < kw {
            candle::bail!(
                "conv2d: kernel {kh}x{kw} (stride {stride}, pad {pad}) does not fit {h}x{wd}"
            );
        }
        Ok(Geom {
            b,
            cin,
            h,
            w: wd,
            cout,
            kh,
            kw,
            stride,
            pad,
            ho: (h + 2 * pad - kh) / stride + 1,
            wo: (wd + 2 * pad - kw) / stride + 1,
        })
    }
    fn k(&self) -> usize {
        self.cin * self.kh * self.kw
    }
    fn in_len(&self) -> usize {
        self.cin * self.h * self.w
    }
    fn out_plane(&self) -> usize {
        self.ho * self.wo
    }
    fn out_len(&self) -> usize {
        self.cout * self.out_plane()
    }
    fn pointwise(&self) -> bool {
        self.kh == 1 && self.kw == 1 && self.stride == 1 && self.pad == 0
    }
    /// Output columns `ox` whose input column `ox·s + kx − p` lies inside the image.
    fn valid_cols(&self, kx: usize) -> (usize, usize) {
        valid_range(self.wo, self.w, kx, self.stride, self.pad)
    }
    fn valid_rows(&self, ky: usize) -> (usize, usize) {
        valid_range(self.ho, self.h, ky, self.stride, self.pad)
    }
}

/// The range `[lo, hi)` of outputs `o < n_out` with `0 ≤ o·s + k − p < n_in`.
fn valid_range(n_out: usize, n_in: usize, k: usize, s: usize, p: usize) -> (usize, usize) {
    let lo = if k >= p { 0 } else { (p - k).div_ceil(s) };
    let hi = if n_in + p > k {
        ((n_in + p - k - 1) / s + 1).min(n_out)
    } else {
        0
    };
    (lo.min(hi), hi)
}

/// Unfolds one image `(Cin, H, W)` into `col (K, Ho·Wo)`, zero where the kernel hits padding;
/// with `par`, one input channel's rows of `col` per rayon task.
fn im2col<T: Real>(g: &Geom, x: &[T], col: &mut [T], par: bool) {
    let rows = g.kh * g.kw * g.out_plane();
    let unfold = |(ci, dst): (usize, &mut [T])| {
        im2col_channel(g, &x[ci * g.h * g.w..(ci + 1) * g.h * g.w], dst);
    };
    let col = &mut col[..g.cin * rows];
    if par && rayon::current_num_threads() > 1 {
        col.par_chunks_mut(rows).enumerate().for_each(unfold);
    } else {
        col.chunks_mut(rows).enumerate().for_each(unfold);
    }
}

/// The `kh·kw` rows of `col` that one input channel `xc (H, W)` unfolds into.
fn im2col_channel<T: Real>(g: &Geom, xc: &[T], col: &mut [T]) {
    let plane = g.out_plane();
    // With a stride and a wide kernel (the stem's 7×7), each input row is first split into
    // its `stride` phases (columns `j·stride + phase`), so that every output row's run of
    // samples is one contiguous copy: 0.87 → 0.34 ms for the stem's unfold on one core. A 3×3
    // kernel reads each input too few times to pay for the split (0.09 → 0.13 ms).
    let split = g.stride > 1 && g.kh * g.kw >= 4 * g.stride * g.stride;
    let phase_w = g.w.div_ceil(g.stride);
    let phases: Vec<T> = if split {
        let mut p = vec![T::zero(); g.stride * g.h * phase_w];
        for (iy, row) in xc.chunks_exact(g.w).enumerate() {
            for (ix, &v) in row.iter().enumerate() {
                p[((ix % g.stride) * g.h + iy) * phase_w + ix / g.stride] = v;
            }
        }
        p
    } else {
        Vec::new()
    };
    for ky in 0..g.kh {
        let (oy0, oy1) = g.valid_rows(ky);
        for kx in 0..g.kw {
            let row = ky * g.kw + kx;
            let dst = &mut col[row * plane..(row + 1) * plane];
            let (ox0, ox1) = g.valid_cols(kx);
            dst[..oy0 * g.wo].fill(T::zero());
            dst[oy1 * g.wo..].fill(T::zero());
            for oy in oy0..oy1 {
                let iy = oy * g.stride + ky - g.pad;
                let src = &xc[iy * g.w..(iy + 1) * g.w];
                let d = &mut dst[oy * g.wo..(oy + 1) * g.wo];
                d[..ox0].fill(T::zero());
                d[ox1..].fill(T::zero());
                if ox1 > ox0 {
                    let ix0 = ox0 * g.stride + kx - g.pad;
                    if g.stride == 1 {
                        d[ox0..ox1].copy_from_slice(&src[ix0..ix0 + ox1 - ox0]);
                    } else if split {
                        let at = ((ix0 % g.stride) * g.h + iy) * phase_w + ix0 / g.stride;
                        d[ox0..ox1].copy_from_slice(&phases[at..at + ox1 - ox0]);
                    } else {
                        for (o, dv) in d[ox0..ox1].iter_mut().enumerate() {
                            *dv = src[ix0 + o * g.stride];
                        }
                    }
                }
            }
        }
    }
}

/// Adds `col (K, Ho·Wo)` back into one image gradient `(Cin, H, W)` (the adjoint of im2col).
fn col2im<T: Real>(g: &Geom, col: &[T], dx: &mut [T]) {
    let plane = g.out_plane();
    dx.fill(T::zero());
    for ci in 0..g.cin {
        let dxc = &mut dx[ci * g.h * g.w..(ci + 1) * g.h * g.w];
        for ky in 0..g.kh {
            let (oy0, oy1) = g.valid_rows(ky);
            for kx in 0..g.kw {
                let row = (ci * g.kh + ky) * g.kw + kx;
                let src = &col[row * plane..(row + 1) * plane];
                let (ox0, ox1) = g.valid_cols(kx);
                if ox1 <= ox0 {
                    continue;
                }
                let ix0 = ox0 * g.stride + kx - g.pad;
                for oy in oy0..oy1 {
                    let iy = oy * g.stride + ky - g.pad;
                    let d = &mut dxc[iy * g.w..(iy + 1) * g.w];
                    let s = &src[oy * g.wo + ox0..oy * g.wo + ox1];
                    if g.stride == 1 {
                        for (dv, &sv) in d[ix0..ix0 + s.len()].iter_mut().zip(s) {
                            *dv += sv;
                        }
                    } else {
                        for (o, &sv) in s.iter().enumerate() {
                            d[ix0 + o * g.stride] += sv;
                        }
                    }
                }
            }
        }
    }
}

/// Forward of one image into `y (Cout, Ho·Wo)`.
fn forward_image<T: Real>(g: &Geom, x: &[T], w: &[T], bias: Option<&[T]>, y: &mut [T], par: bool) {
    let plane = g.out_plane();
    if let Some(b) = bias {
        for (row, &bv) in y.chunks_mut(plane).zip(b) {
            row.fill(bv);
        }
    }
    let dims = (g.cout, plane, g.k());
    let wm = Mat::rows(w, g.k());
    if g.pointwise() {
        gemm(dims, y, bias.is_some(), wm, Mat::rows(x, plane), par);
    } else {
        T::with_scratch(g.k() * plane, |col| {
            im2col(g, x, col, par);
            gemm(dims, y, bias.is_some(), wm, Mat::rows(col, plane), par);
        });
    }
}

fn forward<T: Real>(g: &Geom, x: &[T], w: &[T], bias: Option<&[T]>) -> Vec<T> {
    let mut y = vec![T::zero(); g.b * g.out_len()];
    if split_batch(g.b) {
        y.par_chunks_mut(g.out_len())
            .zip(x.par_chunks(g.in_len()))
            .for_each(|(y, x)| forward_image(g, x, w, bias, y, false));
    } else {
        for (y, x) in y.chunks_mut(g.out_len()).zip(x.chunks(g.in_len())) {
            forward_image(g, x, w, bias, y, true);
        }
    }
    y
}

/// Backward of a run of images: writes their `dx` (when asked) and accumulates `dw`, `db`.
#[allow(clippy::too_many_arguments)]
fn backward_images<T: Real>(
    g: &Geom,
    x: &[T],
    w: &[T],
    dy: &[T],
    mut dx: Option<&mut [T]>,
    dw: &mut [T],
    db: &mut [T],
    par: bool,
) {
    let (plane, k) = (g.out_plane(), g.k());
    let wt = Mat::transposed(w, k); // (K × Cout)
    for (i, (x, dy)) in x.chunks(g.in_len()).zip(dy.chunks(g.out_len())).enumerate() {
        let dx = dx
            .as_deref_mut()
            .map(|dx| &mut dx[i * g.in_len()..(i + 1) * g.in_len()]);
        for (dbv, row) in db.iter_mut().zip(dy.chunks(plane)) {
            let mut s = T::zero();
            for &v in row {
                s += v;
            }
            *dbv += s;
        }
        let dym = Mat::rows(dy, plane);
        let acc = i > 0;
        if g.pointwise() {
            if let Some(dx) = dx {
                gemm((k, plane, g.cout), dx, false, wt, dym, par);
            }
            gemm(
                (g.cout, k, plane),
                dw,
                acc,
                dym,
                Mat::transposed(x, plane),
                par,
            );
        } else {
            let need_dx = dx.is_some();
            T::with_scratch(if need_dx { 2 } else { 1 } * k * plane, |buf| {
                let (col, dcol) = buf.split_at_mut(k * plane);
                im2col(g, x, col, par);
                gemm(
                    (g.cout, k, plane),
                    dw,
                    acc,
                    dym,
                    Mat::transposed(col, plane),
                    par,
                );
                if let Some(dx) = dx {
                    gemm((k, plane, g.cout), dcol, false, wt, dym, par);
                    col2im(g, dcol, dx);
                }
            });
        }
    }
}

/// Gradients `(dx, dw, db)`; `dx` only when `need_dx`.
fn backward<T: Real>(
    g: &Geom,
    x: &[T],
    w: &[T],
    dy: &[T],
    need_dx: bool,
) -> (Option<Vec<T>>, Vec<T>, Vec<T>) {
    let wlen = g.cout * g.k();
    let mut dx = need_dx.then(|| vec![T::zero(); x.len()]);
    if !split_batch(g.b) {
        let mut dw = vec![T::zero(); wlen];
        let mut db = vec![T::zero(); g.cout];
        backward_images(g, x, w, dy, dx.as_deref_mut(), &mut dw, &mut db, true);
        return (dx, dw, db);
    }
    let per = g.b.div_ceil(batch_chunks(g.b));
    let run = |x: &[T], dy: &[T], dx: Option<&mut [T]>| {
        let mut dw = vec![T::zero(); wlen];
        let mut db = vec![T::zero(); g.cout];
        backward_images(g, x, w, dy, dx, &mut dw, &mut db, false);
        (dw, db)
    };
    let xs = x.par_chunks(per * g.in_len());
    let dys = dy.par_chunks(per * g.out_len());
    let partial: Vec<(Vec<T>, Vec<T>)> = match dx.as_deref_mut() {
        Some(dx) => dx
            .par_chunks_mut(per * g.in_len())
            .zip(xs.zip(dys))
            .map(|(dx, (x, dy))| run(x, dy, Some(dx)))
            .collect(),
        None => xs.zip(dys).map(|(x, dy)| run(x, dy, None)).collect(),
    };
    let mut parts = partial.into_iter();
    let (mut dw, mut db) = parts.next().expect("at least one chunk");
    for (pw, pb) in parts {
        dw.iter_mut().zip(&pw).for_each(|(a, &b)| *a += b);
        db.iter_mut().zip(&pb).for_each(|(a, &b)| *a += b);
    }
    (dx, dw, db)
}

struct Conv2d(Geom);

impl Conv2d {
    fn fwd(
        &self,
        x: (&CpuStorage, &Layout),
        w: (&CpuStorage, &Layout),
        b: Option<(&CpuStorage, &Layout)>,
    ) -> Result<(CpuStorage, Shape)> {
        let g = &self.0;
        let mut all = vec![x.0, w.0];
        all.extend(b.map(|b| b.0));
        let shape = Shape::from((g.b, g.cout, g.ho, g.wo));
        let out = match float_dtype("conv2d", &all)? {
            candle::DType::F32 => output(forward::<f32>(
                g,
                input("conv2d", x.0, x.1)?,
                input("conv2d", w.0, w.1)?,
                b.map(|b| input("conv2d", b.0, b.1)).transpose()?,
            )),
            _ => output(forward::<f64>(
                g,
                input("conv2d", x.0, x.1)?,
                input("conv2d", w.0, w.1)?,
                b.map(|b| input("conv2d", b.0, b.1)).transpose()?,
            )),
        };
        Ok((out, shape))
    }

    /// `(dx, dw, db)`; no `dx` when the input does not need a gradient (the network input).
    fn grads(
        &self,
        x: &Tensor,
        w: &Tensor,
        dy: &Tensor,
    ) -> Result<(Option<Tensor>, Tensor, Tensor)> {
        fn run<T: Real>(
            g: &Geom,
            x: &Tensor,
            w: &Tensor,
            dy: &Tensor,
        ) -> Result<(Option<Tensor>, Tensor, Tensor)> {
            let dy = dy.contiguous()?;
            let (xs, xl) = x.storage_and_layout();
            let (ws, wl) = w.storage_and_layout();
            let (ds, dl) = dy.storage_and_layout();
            let (dx, dw, db) = backward(
                g,
                cpu_slice::<T>(&xs, xl)?,
                cpu_slice::<T>(&ws, wl)?,
                cpu_slice::<T>(&ds, dl)?,
                x.track_op(),
            );
            let dev = x.device();
            Ok((
                dx.map(|dx| Tensor::from_vec(dx, x.shape(), dev))
                    .transpose()?,
                Tensor::from_vec(dw, w.shape(), dev)?,
                Tensor::from_vec(db, g.cout, dev)?,
            ))
        }
        match x.dtype() {
            candle::DType::F32 => run::<f32>(&self.0, x, w, dy),
            _ => run::<f64>(&self.0, x, w, dy),
        }
    }
}

impl CustomOp2 for Conv2d {
    fn name(&self) -> &'static str {
        "argn-conv2d"
    }
    fn cpu_fwd(
        &self,
        s1: &CpuStorage,
        l1: &Layout,
        s2: &CpuStorage,
        l2: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        self.fwd((s1, l1), (s2, l2), None)
    }
    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>)> {
        let (dx, dw, _) = self.grads(x, w, grad)?;
        Ok((dx, Some(dw)))
    }
}

impl CustomOp3 for Conv2d {
    fn name(&self) -> &'static str {
        "argn-conv2d-bias"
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
        self.fwd((s1, l1), (s2, l2), Some((s3, l3)))
    }
    fn bwd(
        &self,
        x: &Tensor,
        w: &Tensor,
        _b: &Tensor,
        _res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let (dx, dw, db) = self.grads(x, w, grad)?;
        Ok((dx, Some(dw), Some(db)))
    }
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

    /// (batch, cin, h, w, cout, k, stride, pad)
    type Case = (usize, usize, usize, usize, usize, usize, usize, usize);
    const CASES: [Case; 6] = [
        (2, 3, 9, 8, 4, 3, 1, 1),
        (3, 2, 10, 11, 3, 3, 2, 1),
        (1, 3, 13, 12, 2, 7, 2, 3),
        (2, 4, 5, 6, 5, 1, 1, 0),
        (1, 2, 6, 6, 3, 3, 1, 0),
        (2, 2, 7, 7, 2, 1, 2, 0),
    ];

    #[test]
    fn conv2d_matches_candle_forward() {
        let dev = Device::Cpu;
        for (i, &(b, cin, h, w, cout, k, s, p)) in CASES.iter().enumerate() {
            for dtype in [DType::F32, DType::F64] {
                let x = random_tensor((b, cin, h, w), -1.0, 1.0, i as u64, dtype, &dev);
                let wt = random_tensor((cout, cin, k, k), -1.0, 1.0, 50 + i as u64, dtype, &dev);
                let bias = random_tensor(cout, -1.0, 1.0, 90 + i as u64, dtype, &dev);
                let ours = conv2d(&x, &wt, Some(&bias), s, p).unwrap();
                let theirs = x
                    .conv2d(&wt, p, s, 1, 1)
                    .unwrap()
                    .broadcast_add(&bias.reshape((1, cout, 1, 1)).unwrap())
                    .unwrap();
                assert_eq!(ours.dims(), theirs.dims());
                let err = max_diff(&ours, &theirs);
                assert!(err < 1e-4, "case {i} {dtype:?}: {err}");
            }
        }
    }

    #[test]
    fn conv2d_gradient_check_f64() {
        let dev = Device::Cpu;
        for (i, &(b, cin, h, w, cout, k, s, p)) in CASES.iter().enumerate() {
            let x = random_tensor((b, cin, h, w), -1.0, 1.0, i as u64, DType::F64, &dev);
            let wt = random_tensor((cout, cin, k, k), -1.0, 1.0, 7 + i as u64, DType::F64, &dev);
            let bias = random_tensor(cout, -1.0, 1.0, 9 + i as u64, DType::F64, &dev);
            let err = check_gradients(
                &[x, wt, bias],
                |t| conv2d(&t[0], &t[1], Some(&t[2]), s, p),
                30,
            );
            assert!(err <= 1e-6, "case {i}: relative gradient error {err}");
        }
    }

    #[test]
    fn conv2d_without_bias_gradient_check_f64() {
        let dev = Device::Cpu;
        let x = random_tensor((2, 3, 8, 8), -1.0, 1.0, 1, DType::F64, &dev);
        let wt = random_tensor((4, 3, 3, 3), -1.0, 1.0, 2, DType::F64, &dev);
        let err = check_gradients(&[x, wt], |t| conv2d(&t[0], &t[1], None, 2, 1), 40);
        assert!(err <= 1e-6, "relative gradient error {err}");
    }

    #[test]
    fn conv2d_skips_input_gradient_of_plain_tensors() {
        let dev = Device::Cpu;
        let x = random_tensor((3, 2, 9, 9), -1.0, 1.0, 1, DType::F64, &dev);
        let w =
            candle::Var::from_tensor(&random_tensor((4, 2, 3, 3), -1.0, 1.0, 2, DType::F64, &dev))
                .unwrap();
        let xv = candle::Var::from_tensor(&x).unwrap();
        let loss = |x: &Tensor| {
            conv2d(x, &w, None, 2, 1)
                .unwrap()
                .sqr()
                .unwrap()
                .sum_all()
                .unwrap()
        };
        let g_plain = loss(&x).backward().unwrap();
        let g_var = loss(&xv).backward().unwrap();
        assert!(g_plain.get(&x).is_none());
        assert!(g_var.get(&xv).is_some());
        assert!(max_diff(g_plain.get(&w).unwrap(), g_var.get(&w).unwrap()) < 1e-12);
    }

    #[test]
    fn conv2d_rejects_mismatched_channels() {
        let dev = Device::Cpu;
        let x = Tensor::zeros((1, 3, 8, 8), DType::F32, &dev).unwrap();
        let w = Tensor::zeros((4, 2, 3, 3), DType::F32, &dev).unwrap();
        let err = conv2d(&x, &w, None, 1, 1).unwrap_err().to_string();
        assert!(err.contains("3 channels"), "{err}");
    }
}
