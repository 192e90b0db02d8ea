//! Gaussian mixture models for the last stage of RGMP: fit `K` full-covariance Gaussians to
//! demonstrations' joint targets (EM, as scikit-learn's `GaussianMixture`), then refine a
//! predicted joint target by Mahalanobis distance (paper Eq. 8–10).
//!
//! - [`Data`] — the validated sample matrix (one sample per row) every fit and score takes.
//! - [`Gmm::fit`] with [`FitParams`] / [`Init`] — EM exactly as scikit-learn's (same start,
//!   same steps, same stopping rule), from a seeded k-means start or given responsibilities;
//!   then [`Gmm::score_samples`], [`Gmm::predict`], [`Gmm::sample`], [`Gmm::bic`], [`Gmm::aic`].
//! - [`Refiner`], [`RefineMode`] — snap / project / none over all dimensions or a subset.
//! - [`Gmm::diagnostics`] / [`ComponentDiagnostics`] — condition numbers, effective sample
//!   counts, whether regularisation dominated; [`Refinement::most_responsible`] beside the
//!   Mahalanobis-nearest component.
//! - [`Gmm::to_json`] / [`Gmm::from_json`] — the versioned JSON file format.
//!
//! All computation is in `f64`; covariances are factorised with `faer`'s Cholesky.

mod chol;
mod data;
mod diagnostics;
mod em;
mod error;
mod io;
mod kmeans;
mod refine;

use rand::distributions::{Distribution, WeightedIndex};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

pub use data::Data;
pub use diagnostics::ComponentDiagnostics;
pub use error::{GmmError, Result};
pub use io::FORMAT_VERSION;
pub use refine::{chi2_quantile, Dims, ProjectRadius, RefineMode, Refinement, Refiner};

use em::{Em, Params};

/// How EM starts.
#[derive(Debug, Clone, PartialEq, Default)]
pub enum Init {
    /// k-means (greedy k-means++ seeding + Lloyd) hard labels, seeded by [`FitParams::seed`]:
    /// scikit-learn's default `init_params="kmeans"` (with rgmp's own RNG).
    #[default]
    KMeans,
    /// One sample per component chosen by greedy k-means++ (scikit-learn's `"k-means++"`).
    KMeansPlusPlus,
    /// Given responsibilities: `n` rows of `K` non-negative values (rows need not sum to 1;
    /// they are used as given, like scikit-learn's `_initialize(X, resp)`).
    Responsibilities(Vec<Vec<f64>>),
    /// Given hard labels, one per sample in `0..K` (one-hot responsibilities).
    Labels(Vec<usize>),
}

/// EM settings. Defaults are scikit-learn's: `reg_covar = 1e-6`, `tol = 1e-3`,
/// `max_iter = 100`, `n_init = 1`, k-means initialisation.
#[derive(Debug, Clone, PartialEq)]
pub struct FitParams {
    /// Number of components `K` (≥ 1, ≤ number of samples).
    pub k: usize,
    /// Added to every covariance's diagonal (≥ 0).
    pub reg_covar: f64,
    /// EM stops when the mean log-likelihood changes by less than this (≥ 0; 0 runs all
    /// `max_iter` iterations).
    pub tol: f64,
    /// Most EM iterations per initialisation (≥ 1).
    pub max_iter: usize,
    /// Initialisations; the one with the highest lower bound is kept. Given
    /// responsibilities/labels are deterministic, so they run once whatever `n_init` says.
    pub n_init: usize,
    /// How to start.
    pub init: Init,
    /// Seed for the k-means initialisation.
    pub seed: u64,
    /// Accept a dimension in which all samples are equal (its variance is then `reg_covar`).
    /// Off by default: a constant joint usually means a wrong column, and its Mahalanobis
    /// distances would be dominated by `1/reg_covar`.
    pub allow_zero_variance: bool,
}

impl FitParams {
    /// `k` components, everything else at its default.
    pub fn new(k: usize) -> Self {
        FitParams {
            k,
            reg_covar: 1e-6,
            tol: 1e-3,
            max_iter: 100,
            n_init: 1,
            init: Init::KMeans,
            seed: 0,
            allow_zero_variance: false,
        }
    }

    /// With this seed.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// With this initialisation.
    pub fn with_init(mut self, init: Init) -> Self {
        self.init = init;
        self
    }

    /// With this diagonal regularisation.
    pub fn with_reg_covar(mut self, reg_covar: f64) -> Self {
        self.reg_covar = reg_covar;
        self
    }

    /// With this convergence tolerance.
    pub fn with_tol(mut self, tol: f64) -> Self {
        self.tol = tol;
        self
    }

    /// With at most this many iterations.
    pub fn with_max_iter(mut self, max_iter: usize) -> Self {
        self.max_iter = max_iter;
        self
    }

    /// With this many initialisations.
    pub fn with_n_init(mut self, n_init: usize) -> Self {
        self.n_init = n_init;
        self
    }

    fn validate(&self) -> Result<()> {
        let bad = |name, reason: &str| {
            Err(GmmError::InvalidParam {
                name,
                reason: reason.to_string(),
            })
        };
        if self.k == 0 {
            return bad("k", "must be at least 1");
        }
        if !(self.reg_covar.is_finite() && self.reg_covar >= 0.0) {
            return bad(
                "reg_covar",
                &format!("must be finite and >= 0, got {}", self.reg_covar),
            );
        }
        if !(self.tol.is_finite() && self.tol >= 0.0) {
            return bad("tol", &format!("must be finite and >= 0, got {}", self.tol));
        }
        if self.max_iter == 0 {
            return bad("max_iter", "must be at least 1");
        }
        if self.n_init == 0 {
            return bad("n_init", "must be at least 1");
        }
        Ok(())
    }
}

/// How a model came out of EM (absent for a model built from parameters).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitInfo {
    /// EM stopped because the change fell below `tol`.
    pub converged: bool,
    /// EM iterations of the kept initialisation.
    pub n_iter: usize,
    /// Mean log-likelihood per sample from the last E-step, i.e. of the parameters *before* the
    /// last M-step (scikit-learn's `lower_bound_`).
    pub lower_bound: f64,
    /// Samples fitted (for effective sample counts).
    pub n_samples: usize,
    /// The `reg_covar` used (for the regularisation diagnostics).
    pub reg_covar: f64,
}

/// A mixture of `K` full-covariance Gaussians in `D` dimensions.
///
/// Parameters are kept in one validated place: every covariance has a Cholesky factor, weights
/// are positive, dimensions agree. Build one with [`Gmm::fit`], [`Gmm::new`] or
/// [`Gmm::from_json`].
#[derive(Debug, Clone, PartialEq)]
pub struct Gmm {
    params: Params,
    fit: Option<FitInfo>,
}

impl Gmm {
    /// Fit by EM.
    ///
    /// ```
    /// use rgmp::gmm::{Data, FitParams, Gmm};
    /// // Two clusters in 2-D, around (0, 0) and (5, 5).
    /// let rows: Vec<[f64; 2]> = (0..40)
    ///     .map(|i| {
    ///         let c = if i % 2 == 0 { 0.0 } else { 5.0 };
    ///         let t = i as f64 * 0.7;
    ///         [c + 0.3 * t.sin(), c + 0.3 * (1.3 * t).cos()]
    ///     })
    ///     .collect();
    /// let data = Data::from_rows(&rows).unwrap();
    /// let gmm = Gmm::fit(&data, &FitParams::new(2).with_seed(7)).unwrap();
    /// assert!(gmm.fit_info().unwrap().converged);
    /// let labels = gmm.predict(&data).unwrap();
    /// assert_ne!(labels[0], labels[1]);
    /// assert!(gmm.bic(&data).unwrap() < Gmm::fit(&data, &FitParams::new(1)).unwrap().bic(&data).unwrap());
    /// ```
    pub fn fit(data: &Data, params: &FitParams) -> Result<Gmm> {
        params.validate()?;
        let (n, k) = (data.n_samples(), params.k);
        if n < k || n < 2 {
            return Err(GmmError::TooFewSamples { n_samples: n, k });
        }
        if !params.allow_zero_variance {
            if let Some((dim, value)) = data.constant_dimension() {
                return Err(GmmError::ZeroVariance { dim, value });
            }
        }
        let given = match &params.init {
            Init::Responsibilities(r) => Some(check_responsibilities(r, n, k)?),
            Init::Labels(l) => Some(one_hot(l, n, k)?),
            Init::KMeans | Init::KMeansPlusPlus => None,
        };
        let runs = if given.is_some() { 1 } else { params.n_init };
        let mut rng = ChaCha8Rng::seed_from_u64(params.seed);
        let mut em = Em::new(data, k, params.reg_covar);
        let mut best: Option<em::EmRun> = None;
        for _ in 0..runs {
            let resp = match &given {
                Some(r) => r.clone(),
                None => {
                    let mut r = vec![0.0; n * k];
                    if params.init == Init::KMeans {
                        for (i, l) in kmeans::kmeans_labels(data, k, &mut rng)
                            .into_iter()
                            .enumerate()
                        {
                            r[i * k + l] = 1.0;
                        }
                    } else {
                        for (c, i) in kmeans::kmeans_plusplus(data, k, &mut rng)
                            .into_iter()
                            .enumerate()
                        {
                            r[i * k + c] = 1.0;
                        }
                    }
                    r
                }
            };
            em.set_responsibilities(&resp);
            let run = em.run(params.tol, params.max_iter)?;
            if best
                .as_ref()
                .is_none_or(|b| run.lower_bound > b.lower_bound)
            {
                best = Some(run);
            }
        }
        let best = best.expect("n_init >= 1");
        Ok(Gmm {
            params: best.params,
            fit: Some(FitInfo {
                converged: best.converged,
                n_iter: best.n_iter,
                lower_bound: best.lower_bound,
                n_samples: n,
                reg_covar: params.reg_covar,
            }),
        })
    }

    /// From parameters: `weights` `[K]` (positive, summing to 1 within 1e-6), `means` `[K][D]`,
    /// `covariances` `[K][D][D]` (symmetric positive definite).
    pub fn new(weights: &[f64], means: &[Vec<f64>], covariances: &[Vec<Vec<f64>>]) -> Result<Gmm> {
        Self::from_parts(weights, means, covariances, None)
    }

    pub(crate) fn from_parts(
        weights: &[f64],
        means: &[Vec<f64>],
        covariances: &[Vec<Vec<f64>>],
        fit: Option<FitInfo>,
    ) -> Result<Gmm> {
        let invalid = |field: String, reason: String| GmmError::InvalidModel { field, reason };
        let k = weights.len();
        if k == 0 {
            return Err(invalid("weights".into(), "no components".into()));
        }
        for (c, w) in weights.iter().enumerate() {
            if !(w.is_finite() && *w > 0.0) {
                return Err(invalid(
                    format!("weights[{c}]"),
                    format!("must be > 0, got {w}"),
                ));
            }
        }
        let total: f64 = weights.iter().sum();
        if (total - 1.0).abs() > 1e-6 {
            return Err(invalid("weights".into(), format!("sum to {total}, not 1")));
        }
        if means.len() != k {
            return Err(GmmError::DimensionMismatch {
                field: "means".into(),
                expected: k,
                found: means.len(),
            });
        }
        if covariances.len() != k {
            return Err(GmmError::DimensionMismatch {
                field: "covariances".into(),
                expected: k,
                found: covariances.len(),
            });
        }
        let d = means[0].len();
        if d == 0 {
            return Err(invalid("means[0]".into(), "zero dimensions".into()));
        }
        let mut flat_means = Vec::with_capacity(k * d);
        let mut flat_cov = Vec::with_capacity(k * d * d);
        for c in 0..k {
            let m = &means[c];
            if m.len() != d {
                return Err(GmmError::DimensionMismatch {
                    field: format!("means[{c}]"),
                    expected: d,
                    found: m.len(),
                });
            }
            if let Some(j) = m.iter().position(|v| !v.is_finite()) {
                return Err(invalid(
                    format!("means[{c}][{j}]"),
                    format!("not finite ({})", m[j]),
                ));
            }
            flat_means.extend_from_slice(m);
            let cov = &covariances[c];
            if cov.len() != d {
                return Err(GmmError::DimensionMismatch {
                    field: format!("covariances[{c}]"),
                    expected: d,
                    found: cov.len(),
                });
            }
            for (i, row) in cov.iter().enumerate() {
                if row.len() != d {
                    return Err(GmmError::DimensionMismatch {
                        field: format!("covariances[{c}][{i}]"),
                        expected: d,
                        found: row.len(),
                    });
                }
                if let Some(j) = row.iter().position(|v| !v.is_finite()) {
                    return Err(invalid(
                        format!("covariances[{c}][{i}][{j}]"),
                        format!("not finite ({})", row[j]),
                    ));
                }
            }
            let scale = (0..d).map(|i| cov[i][i].abs()).fold(0.0, f64::max);
            for (i, row) in cov.iter().enumerate() {
                for (j, v) in row.iter().enumerate().take(i) {
                    if (v - cov[j][i]).abs() > 1e-9 * scale {
                        return Err(invalid(
                            format!("covariances[{c}]"),
                            format!("not symmetric at [{i}][{j}]"),
                        ));
                    }
                }
            }
            flat_cov.extend(cov.iter().flatten().copied());
        }
        let params = Params::from_covariances(k, d, weights.to_vec(), flat_means, flat_cov, "")
            .map_err(|e| match e {
                GmmError::SingularCovariance { component, .. } => invalid(
                    format!("covariances[{component}]"),
                    "not positive definite".into(),
                ),
                other => other,
            })?;
        Ok(Gmm { params, fit })
    }

    /// Number of components `K`.
    pub fn k(&self) -> usize {
        self.params.k
    }

    /// Dimension `D`.
    pub fn dim(&self) -> usize {
        self.params.d
    }

    /// Mixture weights, `K` values summing to 1.
    pub fn weights(&self) -> &[f64] {
        &self.params.weights
    }

    /// Mean of component `c` (`D` values). Panics if `c >= k()`.
    pub fn mean(&self, c: usize) -> &[f64] {
        let d = self.params.d;
        &self.params.means[c * d..(c + 1) * d]
    }

    /// Covariance of component `c`, row-major `D × D`. Panics if `c >= k()`.
    pub fn covariance(&self, c: usize) -> &[f64] {
        let dd = self.params.d * self.params.d;
        &self.params.covariances[c * dd..(c + 1) * dd]
    }

    /// Precision Cholesky factor of component `c`: upper-triangular `P` (row-major `D × D`)
    /// with `Σ⁻¹ = P Pᵀ` (scikit-learn's `precisions_cholesky_`). Panics if `c >= k()`.
    pub fn precision_cholesky(&self, c: usize) -> &[f64] {
        let dd = self.params.d * self.params.d;
        &self.params.prec_chol[c * dd..(c + 1) * dd]
    }

    /// All means, `[K][D]`.
    pub fn means(&self) -> Vec<Vec<f64>> {
        (0..self.k()).map(|c| self.mean(c).to_vec()).collect()
    }

    /// All covariances, `[K][D][D]`.
    pub fn covariances(&self) -> Vec<Vec<Vec<f64>>> {
        let d = self.dim();
        (0..self.k())
            .map(|c| self.covariance(c).chunks(d).map(<[f64]>::to_vec).collect())
            .collect()
    }

    /// How EM went; `None` for a model built with [`Gmm::new`].
    pub fn fit_info(&self) -> Option<&FitInfo> {
        self.fit.as_ref()
    }

    fn check_dim(&self, data: &Data) -> Result<()> {
        if data.dim() != self.dim() {
            return Err(GmmError::DimensionMismatch {
                field: "data".into(),
                expected: self.dim(),
                found: data.dim(),
            });
        }
        Ok(())
    }

    /// `ln p(x)` of every sample.
    pub fn score_samples(&self, data: &Data) -> Result<Vec<f64>> {
        self.check_dim(data)?;
        Ok(em::score_samples(&self.params, data))
    }

    /// Mean `ln p(x)` per sample.
    pub fn score(&self, data: &Data) -> Result<f64> {
        let s = self.score_samples(data)?;
        Ok(s.iter().sum::<f64>() / s.len() as f64)
    }

    /// Posterior probabilities of the components, `[n][K]`.
    pub fn predict_proba(&self, data: &Data) -> Result<Vec<Vec<f64>>> {
        self.check_dim(data)?;
        let k = self.k();
        Ok(em::responsibilities(&self.params, data)
            .chunks(k)
            .map(<[f64]>::to_vec)
            .collect())
    }

    /// The most responsible component of every sample (first one on ties).
    pub fn predict(&self, data: &Data) -> Result<Vec<usize>> {
        self.check_dim(data)?;
        let k = self.k();
        Ok(em::responsibilities(&self.params, data)
            .chunks(k)
            .map(argmax)
            .collect())
    }

    /// Free parameters: `K·D(D+1)/2 + K·D + K − 1`.
    pub fn n_parameters(&self) -> usize {
        let (k, d) = (self.k(), self.dim());
        k * d * (d + 1) / 2 + k * d + k - 1
    }

    /// Bayesian information criterion on `data` (lower is better).
    pub fn bic(&self, data: &Data) -> Result<f64> {
        let n = data.n_samples() as f64;
        Ok(-2.0 * self.score(data)? * n + self.n_parameters() as f64 * n.ln())
    }

    /// Akaike information criterion on `data` (lower is better).
    pub fn aic(&self, data: &Data) -> Result<f64> {
        let n = data.n_samples() as f64;
        Ok(-2.0 * self.score(data)? * n + 2.0 * self.n_parameters() as f64)
    }

    /// `n` samples drawn from the mixture (seeded) and the component each came from.
    pub fn sample(&self, n: usize, seed: u64) -> Result<(Data, Vec<usize>)> {
        if n == 0 {
            return Err(GmmError::InvalidParam {
                name: "n",
                reason: "must be at least 1".into(),
            });
        }
        let d = self.dim();
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let pick = WeightedIndex::new(self.weights()).map_err(|e| GmmError::InvalidModel {
            field: "weights".into(),
            reason: e.to_string(),
        })?;
        let factors: Vec<Vec<f64>> = (0..self.k())
            .map(|c| {
                chol::covariance_cholesky(self.covariance(c), d).ok_or(
                    GmmError::SingularCovariance {
                        component: c,
                        context: String::new(),
                    },
                )
            })
            .collect::<Result<_>>()?;
        let mut values = Vec::with_capacity(n * d);
        let mut labels = Vec::with_capacity(n);
        let mut z = vec![0.0; d];
        for _ in 0..n {
            let c = pick.sample(&mut rng);
            for v in z.iter_mut() {
                *v = standard_normal(&mut rng);
            }
            let l = &factors[c];
            let mu = self.mean(c);
            for i in 0..d {
                let s: f64 = (0..=i).map(|j| l[i * d + j] * z[j]).sum();
                values.push(mu[i] + s);
            }
            labels.push(c);
        }
        Ok((Data::from_row_major(d, values)?, labels))
    }
}

/// Index of the largest value (first on ties).
fn argmax(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if *x > v[best] {
            best = i;
        }
    }
    best
}

/// Index of the smallest value (first on ties).
fn argmin(v: &[f64]) -> usize {
    let mut best = 0;
    for (i, x) in v.iter().enumerate() {
        if *x < v[best] {
            best = i;
        }
    }
    best
}

/// A standard normal draw (Box–Muller).
fn standard_normal<R: Rng>(rng: &mut R) -> f64 {
    let u1: f64 = 1.0 - rng.gen::<f64>(); // (0, 1]
    let u2: f64 = rng.gen();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

fn check_responsibilities(r: &[Vec<f64>], n: usize, k: usize) -> Result<Vec<f64>> {
    let bad = |field: String, reason: String| GmmError::InvalidResponsibilities { field, reason };
    if r.len() != n {
        return Err(bad(
            "rows".into(),
            format!("{} rows for {n} samples", r.len()),
        ));
    }
    let mut flat = Vec::with_capacity(n * k);
    for (i, row) in r.iter().enumerate() {
        if row.len() != k {
            return Err(bad(
                format!("row {i}"),
                format!("{} values for k = {k}", row.len()),
            ));
        }
        if let Some(c) = row.iter().position(|v| !(v.is_finite() && *v >= 0.0)) {
            return Err(bad(
                format!("row {i}, component {c}"),
                format!("must be finite and >= 0, got {}", row[c]),
            ));
        }
        flat.extend_from_slice(row);
    }
    Ok(flat)
}

fn one_hot(labels: &[usize], n: usize, k: usize) -> Result<Vec<f64>> {
    if labels.len() != n {
        return Err(GmmError::InvalidResponsibilities {
            field: "labels".into(),
            reason: format!("{} labels for {n} samples", labels.len()),
        });
    }
    let mut flat = vec![0.0; n * k];
    for (i, &l) in labels.iter().enumerate() {
        if l >= k {
            return Err(GmmError::InvalidResponsibilities {
                field: format!("label {i}"),
                reason: format!("{l} is not below k = {k}"),
            });
        }
        flat[i * k + l] = 1.0;
    }
    Ok(flat)
}
