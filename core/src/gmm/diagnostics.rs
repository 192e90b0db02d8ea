//! Per-component health of a fitted mixture: how ill-conditioned each covariance is, how many
//! samples it really rests on, and whether `reg_covar` rather than the data sets its thinnest
//! direction — the normal case with ~40 demonstrations in 6-D.

use serde::{Deserialize, Serialize};

use super::chol::symmetric_eigenvalues;
use super::error::{GmmError, Result};
use super::Gmm;

/// Diagnostics of one component.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ComponentDiagnostics {
    /// Mixture weight.
    pub weight: f64,
    /// Effective number of samples, `Σ_i r_ik` (= weight × samples fitted); `None` for a model
    /// that was not fitted.
    pub effective_samples: Option<f64>,
    /// Smallest covariance eigenvalue.
    pub min_eigenvalue: f64,
    /// Largest covariance eigenvalue.
    pub max_eigenvalue: f64,
    /// `max / min` eigenvalue (2-norm condition number of the covariance).
    pub condition_number: f64,
    /// Share of the variance along the thinnest direction that comes from `reg_covar`:
    /// `reg_covar / min_eigenvalue` (in `[0, 1]`). `None` if the model was not fitted.
    pub regularisation_share: Option<f64>,
    /// The regulariser contributes at least as much as the data along some direction
    /// (`regularisation_share ≥ ½`, i.e. the data's own smallest variance ≤ `reg_covar`), as it
    /// must when a component rests on `D` or fewer samples (their scatter matrix is singular).
    pub regularisation_dominated: Option<bool>,
}

impl Gmm {
    /// Diagnostics of every component, in component order.
    pub fn diagnostics(&self) -> Result<Vec<ComponentDiagnostics>> {
        let d = self.dim();
        (0..self.k())
            .map(|c| {
                let eig = symmetric_eigenvalues(self.covariance(c), d).ok_or_else(|| {
                    GmmError::InvalidModel {
                        field: format!("covariances[{c}]"),
                        reason: "eigenvalue decomposition failed".into(),
                    }
                })?;
                let min = eig.iter().copied().fold(f64::INFINITY, f64::min);
                let max = eig.iter().copied().fold(f64::NEG_INFINITY, f64::max);
                let weight = self.weights()[c];
                let fit = self.fit_info();
                let share = fit.map(|f| (f.reg_covar / min).clamp(0.0, 1.0));
                Ok(ComponentDiagnostics {
                    weight,
                    effective_samples: fit.map(|f| weight * f.n_samples as f64),
                    min_eigenvalue: min,
                    max_eigenvalue: max,
                    condition_number: max / min,
                    regularisation_share: share,
                    regularisation_dominated: share.map(|s| s >= 0.5),
                })
            })
            .collect()
    }
}
