//! Cholesky factors through `faer`, and the Mahalanobis quadratic form computed from them.
//!
//! Conventions (scikit-learn's): a covariance `Σ = L Lᵀ` (L lower triangular); the *precision
//! Cholesky factor* is `P = L⁻ᵀ`, upper triangular, so `Σ⁻¹ = P Pᵀ` and the squared Mahalanobis
//! distance of `x` is `|Pᵀ (x − μ)|²`. Matrices are `D × D`, row-major.

use faer::{Mat, Side};

/// The precision Cholesky factor `P = L⁻ᵀ` of a covariance (row-major `D × D`) and
/// `log det P = Σ log P_ii` (= −½ log det Σ). `None` if `cov` is not positive definite.
pub(crate) fn precision_cholesky(cov: &[f64], d: usize) -> Option<(Vec<f64>, f64)> {
    debug_assert_eq!(cov.len(), d * d);
    let a = Mat::<f64>::from_fn(d, d, |i, j| cov[i * d + j]);
    let llt = a.llt(Side::Lower).ok()?;
    let l = llt.L();
    let mut inv = Mat::<f64>::identity(d, d);
    l.solve_lower_triangular_in_place(inv.as_mut());
    let mut p = vec![0.0; d * d];
    let mut log_det = 0.0;
    for i in 0..d {
        for j in i..d {
            // P = inv(L)ᵀ: P[i][j] = inv(L)[j][i], zero below the diagonal.
            p[i * d + j] = inv[(j, i)];
        }
        let pii = p[i * d + i];
        if !(pii.is_finite() && pii > 0.0) {
            return None;
        }
        log_det += pii.ln();
    }
    Some((p, log_det))
}

/// Eigenvalues of a symmetric matrix (row-major `D × D`), ascending.
pub(crate) fn symmetric_eigenvalues(m: &[f64], d: usize) -> Option<Vec<f64>> {
    let a = Mat::<f64>::from_fn(d, d, |i, j| m[i * d + j]);
    a.self_adjoint_eigenvalues(Side::Lower).ok()
}

/// `|Pᵀ diff|²` for an upper-triangular `P` (row-major `D × D`).
#[inline]
pub(crate) fn mahalanobis_sq(diff: &[f64], p: &[f64]) -> f64 {
    let d = diff.len();
    let mut q = 0.0;
    for j in 0..d {
        let mut y = 0.0;
        for l in 0..=j {
            y += diff[l] * p[l * d + j];
        }
        q += y * y;
    }
    q
}

/// The `L` of `Σ = L Lᵀ` from the precision factor: `L = P⁻ᵀ` (used for sampling).
pub(crate) fn covariance_cholesky(cov: &[f64], d: usize) -> Option<Vec<f64>> {
    let a = Mat::<f64>::from_fn(d, d, |i, j| cov[i * d + j]);
    let llt = a.llt(Side::Lower).ok()?;
    let l = llt.L();
    let mut out = vec![0.0; d * d];
    for i in 0..d {
        for j in 0..=i {
            out[i * d + j] = l[(i, j)];
        }
    }
    Some(out)
}
