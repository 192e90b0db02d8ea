//! The one error type of [`crate::gmm`]: every way input, parameters or a model file can be wrong.

use std::path::PathBuf;

/// What went wrong in fitting, scoring, refining or (de)serialising a GMM. Each variant names the
/// field, sample or component at fault.
#[derive(Debug, thiserror::Error)]
pub enum GmmError {
    /// The data set has no samples.
    #[error("data has no samples")]
    Empty,
    /// A sample has zero dimensions.
    #[error("samples have zero dimensions")]
    ZeroDimension,
    /// Sample `row` (0-based) has `found` values where the others have `expected`.
    #[error("sample {row} has {found} values, expected {expected} (ragged data)")]
    Ragged {
        /// 0-based index of the offending sample.
        row: usize,
        /// Dimension of the first sample.
        expected: usize,
        /// Dimension of this sample.
        found: usize,
    },
    /// A value is NaN or infinite.
    #[error("sample {row}, dimension {dim} is not finite ({value})")]
    NonFinite {
        /// 0-based sample index.
        row: usize,
        /// 0-based dimension index.
        dim: usize,
        /// The value found.
        value: f64,
    },
    /// Fewer samples than mixture components (or fewer than two).
    #[error(
        "{n_samples} samples are too few for k = {k} components (need at least k and at least 2)"
    )]
    TooFewSamples {
        /// Samples given.
        n_samples: usize,
        /// Components asked for.
        k: usize,
    },
    /// Every sample has the same value in dimension `dim`.
    #[error(
        "dimension {dim} has zero variance (every sample is {value}); drop it, or set \
         allow_zero_variance to fit it with variance reg_covar"
    )]
    ZeroVariance {
        /// 0-based dimension index.
        dim: usize,
        /// The constant value.
        value: f64,
    },
    /// A vector or matrix has the wrong size.
    #[error("{field}: expected dimension {expected}, found {found}")]
    DimensionMismatch {
        /// What was being checked (e.g. `a_in`, `means[2]`).
        field: String,
        /// Size required.
        expected: usize,
        /// Size given.
        found: usize,
    },
    /// A fit or refinement parameter is out of range.
    #[error("parameter {name}: {reason}")]
    InvalidParam {
        /// Parameter name (e.g. `reg_covar`).
        name: &'static str,
        /// Why it is rejected.
        reason: String,
    },
    /// The given initial responsibilities are unusable.
    #[error("initial responsibilities, {field}: {reason}")]
    InvalidResponsibilities {
        /// Which row / value (e.g. `row 3`).
        field: String,
        /// Why.
        reason: String,
    },
    /// A covariance is not positive definite, so it has no Cholesky factor.
    #[error(
        "covariance of component {component} is not positive definite{context}; increase \
         reg_covar, use fewer components, or scale the data"
    )]
    SingularCovariance {
        /// 0-based component index.
        component: usize,
        /// Where it happened (e.g. ` at EM iteration 4`), possibly empty.
        context: String,
    },
    /// EM broke down numerically (e.g. a sample with zero likelihood under every component).
    #[error("EM failed: {reason}")]
    Degenerate {
        /// What happened.
        reason: String,
    },
    /// A model (from JSON or from parts) is inconsistent.
    #[error("model field {field}: {reason}")]
    InvalidModel {
        /// The JSON field at fault (e.g. `weights`, `covariances[1]`).
        field: String,
        /// Why.
        reason: String,
    },
    /// A model file of another format version.
    #[error("unsupported GMM format version {found} (this build reads version {supported})")]
    UnsupportedVersion {
        /// Version in the file.
        found: u64,
        /// Version this build reads and writes.
        supported: u64,
    },
    /// The JSON text is not a GMM model (syntax error, missing or mistyped field).
    #[error("GMM JSON: {0}")]
    Json(#[from] serde_json::Error),
    /// Reading or writing a model file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// An error while handling a particular file.
    #[error("{}: {source}", path.display())]
    File {
        /// The file.
        path: PathBuf,
        /// What was wrong with it.
        source: Box<GmmError>,
    },
}

/// Result alias for [`crate::gmm`].
pub type Result<T, E = GmmError> = std::result::Result<T, E>;
