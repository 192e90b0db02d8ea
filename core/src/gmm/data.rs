//! [`Data`]: a validated, row-major sample matrix (one sample per row), the only input type the
//! GMM fits and scores.

use super::error::{GmmError, Result};
use crate::types::JointTarget;

/// `n` samples of dimension `d`, stored row-major. A `Data` is never empty, never ragged and
/// never holds NaN or infinity: the constructors check, so every consumer can rely on it.
///
/// ```
/// use rgmp::gmm::Data;
/// let data = Data::from_rows(&[[0.0, 1.0], [2.0, 3.0], [4.0, 5.0]]).unwrap();
/// assert_eq!((data.n_samples(), data.dim()), (3, 2));
/// assert_eq!(data.row(1), &[2.0, 3.0]);
/// assert!(Data::from_rows(&[vec![0.0, 1.0], vec![2.0]]).is_err()); // ragged
/// assert!(Data::from_rows(&[[0.0, f64::NAN]]).is_err());
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Data {
    n: usize,
    d: usize,
    values: Vec<f64>,
}

impl Data {
    /// From rows of equal length (`&[Vec<f64>]`, `&[[f64; D]]`, ...).
    pub fn from_rows<R: AsRef<[f64]>>(rows: &[R]) -> Result<Self> {
        let first = rows.first().ok_or(GmmError::Empty)?;
        let d = first.as_ref().len();
        let mut values = Vec::with_capacity(rows.len() * d);
        for (row, r) in rows.iter().enumerate() {
            let r = r.as_ref();
            if r.len() != d {
                return Err(GmmError::Ragged {
                    row,
                    expected: d,
                    found: r.len(),
                });
            }
            values.extend_from_slice(r);
        }
        Self::from_row_major(d, values)
    }

    /// From `n * d` values, sample after sample.
    pub fn from_row_major(d: usize, values: Vec<f64>) -> Result<Self> {
        if d == 0 {
            return Err(GmmError::ZeroDimension);
        }
        if values.is_empty() {
            return Err(GmmError::Empty);
        }
        if !values.len().is_multiple_of(d) {
            return Err(GmmError::Ragged {
                row: values.len() / d,
                expected: d,
                found: values.len() % d,
            });
        }
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(GmmError::NonFinite {
                row: i / d,
                dim: i % d,
                value: values[i],
            });
        }
        Ok(Data {
            n: values.len() / d,
            d,
            values,
        })
    }

    /// From joint targets (dimension [`crate::types::DOF`]).
    pub fn from_joint_targets(targets: &[JointTarget]) -> Result<Self> {
        let rows: Vec<[f64; crate::types::DOF]> = targets.iter().map(|t| t.0).collect();
        Self::from_rows(&rows)
    }

    /// Number of samples.
    pub fn n_samples(&self) -> usize {
        self.n
    }

    /// Dimension of each sample.
    pub fn dim(&self) -> usize {
        self.d
    }

    /// Sample `i`. Panics if `i >= n_samples()`, like slice indexing.
    pub fn row(&self, i: usize) -> &[f64] {
        &self.values[i * self.d..(i + 1) * self.d]
    }

    /// The samples in order.
    pub fn rows(&self) -> std::slice::ChunksExact<'_, f64> {
        self.values.chunks_exact(self.d)
    }

    /// All values, row-major.
    pub fn as_slice(&self) -> &[f64] {
        &self.values
    }

    /// The samples as nested vectors (for serialisation).
    pub fn to_rows(&self) -> Vec<Vec<f64>> {
        self.rows().map(<[f64]>::to_vec).collect()
    }

    /// The first dimension in which every sample has the same value, with that value.
    pub fn constant_dimension(&self) -> Option<(usize, f64)> {
        let first = self.row(0);
        (0..self.d).find_map(|j| {
            let v = first[j];
            self.rows().all(|r| r[j] == v).then_some((j, v))
        })
    }
}
