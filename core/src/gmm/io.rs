//! The GMM file format: JSON with a format name and version, `weights` [K], `means` [K][D],
//! `covariances` [K][D][D] and the fit summary (`converged`, `n_iter`, `lower_bound`,
//! `n_samples`, `reg_covar`; `null` for a model that was not fitted). Precision factors are
//! recomputed on load, so a file can never hold factors that disagree with its covariances.
//!
//! ```json
//! {"format": "rgmp.gmm", "version": 1, "k": 2, "dim": 6, "weights": [0.4, 0.6],
//!  "means": [[...], [...]], "covariances": [[[...]], [[...]]],
//!  "converged": true, "n_iter": 7, "lower_bound": 3.2, "n_samples": 40, "reg_covar": 1e-6}
//! ```

use serde::{Deserialize, Serialize};
use std::path::Path;

use super::error::{GmmError, Result};
use super::{FitInfo, Gmm};

/// The format version this build writes and reads.
pub const FORMAT_VERSION: u64 = 1;

/// The `format` field of every GMM file.
const FORMAT_NAME: &str = "rgmp.gmm";

#[derive(Serialize, Deserialize)]
struct GmmFile {
    format: String,
    version: u64,
    k: usize,
    dim: usize,
    weights: Vec<f64>,
    means: Vec<Vec<f64>>,
    covariances: Vec<Vec<Vec<f64>>>,
    converged: Option<bool>,
    n_iter: Option<usize>,
    lower_bound: Option<f64>,
    n_samples: Option<usize>,
    reg_covar: Option<f64>,
}

/// Just the header, read first so another version is reported as such.
#[derive(Deserialize)]
struct Header {
    format: Option<String>,
    version: Option<u64>,
}

impl Gmm {
    /// The model as pretty-printed JSON (floats round-trip exactly).
    pub fn to_json(&self) -> String {
        let fit = self.fit_info();
        let file = GmmFile {
            format: FORMAT_NAME.into(),
            version: FORMAT_VERSION,
            k: self.k(),
            dim: self.dim(),
            weights: self.weights().to_vec(),
            means: self.means(),
            covariances: self.covariances(),
            converged: fit.map(|f| f.converged),
            n_iter: fit.map(|f| f.n_iter),
            lower_bound: fit.map(|f| f.lower_bound),
            n_samples: fit.map(|f| f.n_samples),
            reg_covar: fit.map(|f| f.reg_covar),
        };
        serde_json::to_string_pretty(&file).expect("a GMM file serialises")
    }

    /// A model from JSON written by [`Gmm::to_json`]; checks format, version, shapes and that
    /// every covariance is symmetric positive definite.
    pub fn from_json(text: &str) -> Result<Gmm> {
        let header: Header = serde_json::from_str(text)?;
        let invalid = |field: &str, reason: String| GmmError::InvalidModel {
            field: field.into(),
            reason,
        };
        match header.format.as_deref() {
            Some(FORMAT_NAME) => {}
            Some(other) => {
                return Err(invalid(
                    "format",
                    format!("{other:?} is not {FORMAT_NAME:?}"),
                ))
            }
            None => return Err(invalid("format", "missing".into())),
        }
        match header.version {
            Some(FORMAT_VERSION) => {}
            Some(found) => {
                return Err(GmmError::UnsupportedVersion {
                    found,
                    supported: FORMAT_VERSION,
                })
            }
            None => return Err(invalid("version", "missing".into())),
        }
        let f: GmmFile = serde_json::from_str(text)?;
        if f.weights.len() != f.k {
            return Err(GmmError::DimensionMismatch {
                field: "weights".into(),
                expected: f.k,
                found: f.weights.len(),
            });
        }
        if let Some(m) = f.means.first() {
            if m.len() != f.dim {
                return Err(GmmError::DimensionMismatch {
                    field: "means[0]".into(),
                    expected: f.dim,
                    found: m.len(),
                });
            }
        }
        let fit = match (
            f.converged,
            f.n_iter,
            f.lower_bound,
            f.n_samples,
            f.reg_covar,
        ) {
            (
                Some(converged),
                Some(n_iter),
                Some(lower_bound),
                Some(n_samples),
                Some(reg_covar),
            ) => {
                if !lower_bound.is_finite() {
                    return Err(invalid(
                        "lower_bound",
                        format!("not finite ({lower_bound})"),
                    ));
                }
                if !(reg_covar.is_finite() && reg_covar >= 0.0) {
                    return Err(invalid(
                        "reg_covar",
                        format!("must be >= 0, got {reg_covar}"),
                    ));
                }
                Some(FitInfo {
                    converged,
                    n_iter,
                    lower_bound,
                    n_samples,
                    reg_covar,
                })
            }
            (None, None, None, None, None) => None,
            (c, i, l, n, r) => {
                let names = [
                    "converged",
                    "n_iter",
                    "lower_bound",
                    "n_samples",
                    "reg_covar",
                ];
                let present = [
                    c.is_some(),
                    i.is_some(),
                    l.is_some(),
                    n.is_some(),
                    r.is_some(),
                ];
                let missing: Vec<&str> = names
                    .iter()
                    .zip(present)
                    .filter(|(_, p)| !p)
                    .map(|(n, _)| *n)
                    .collect();
                return Err(invalid(
                    &missing.join(", "),
                    "missing or null while other fit fields are set".into(),
                ));
            }
        };
        Gmm::from_parts(&f.weights, &f.means, &f.covariances, fit)
    }

    /// Write [`Gmm::to_json`] to `path`.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        std::fs::write(path, self.to_json()).map_err(|source| GmmError::Io {
            path: path.to_path_buf(),
            source,
        })
    }

    /// Read a model file; errors name the file.
    pub fn load(path: impl AsRef<Path>) -> Result<Gmm> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| GmmError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Gmm::from_json(&text).map_err(|e| GmmError::File {
            path: path.to_path_buf(),
            source: Box::new(e),
        })
    }
}
