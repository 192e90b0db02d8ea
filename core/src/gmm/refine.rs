//! Refinement of a predicted action `a_in` by the mixture (paper Eq. 9–10): the component at
//! the smallest Mahalanobis distance, computed through the Cholesky factor of `Σ_k^{ω,ω}` over
//! all dimensions or a chosen subset `ω`, and what to do with it ([`RefineMode`]).

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

use super::chol::{mahalanobis_sq, precision_cholesky};
use super::error::{GmmError, Result};
use super::{argmax, argmin, Gmm};
use crate::types::{JointTarget, DOF};

/// What refinement does with `a_in` once the nearest component is known. A plain value: the
/// pipeline and the app can switch it per call.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RefineMode {
    /// Leave `a_in` as it is (distances and components are still reported).
    None,
    /// The paper's rule: replace `a_in` (on the refined dimensions) by the nearest mean.
    #[default]
    Snap,
    /// Move `a_in` along the line to the nearest mean just far enough to lie within the given
    /// Mahalanobis radius of it; unchanged when already inside. This is the point of the
    /// component's radius-`r` ellipsoid closest to `a_in` in that component's own metric.
    Project(ProjectRadius),
}

/// The Mahalanobis radius of [`RefineMode::Project`].
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProjectRadius {
    /// `√χ²_m(p)`: the radius holding probability `p` of a Gaussian in the `m` refined
    /// dimensions (default `p = 0.95`).
    Chi2(f64),
    /// A fixed Mahalanobis distance (> 0).
    Distance(f64),
}

impl Default for ProjectRadius {
    fn default() -> Self {
        ProjectRadius::Chi2(0.95)
    }
}

impl RefineMode {
    /// Projection to the default radius (chi-square 95 % quantile).
    pub const PROJECT: RefineMode = RefineMode::Project(ProjectRadius::Chi2(0.95));

    /// `none`, `snap` or `project`.
    pub fn name(self) -> &'static str {
        match self {
            RefineMode::None => "none",
            RefineMode::Snap => "snap",
            RefineMode::Project(_) => "project",
        }
    }
}

impl fmt::Display for RefineMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for RefineMode {
    type Err = GmmError;
    /// `none`, `snap`, or `project` (default radius).
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "none" => Ok(RefineMode::None),
            "snap" => Ok(RefineMode::Snap),
            "project" => Ok(RefineMode::PROJECT),
            other => Err(GmmError::InvalidParam {
                name: "mode",
                reason: format!("{other:?} is not one of snap, project, none"),
            }),
        }
    }
}

/// Which dimensions the distance uses (the paper's `ω`).
#[derive(Debug, Clone, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Dims {
    /// Every dimension.
    #[default]
    All,
    /// These dimensions (distinct, each below `D`), in this order.
    Subset(Vec<usize>),
}

/// The outcome of refining one `a_in`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Refinement {
    /// The mode applied.
    pub mode: RefineMode,
    /// The Mahalanobis-nearest component (the paper's choice).
    pub component: usize,
    /// Mahalanobis distance (not squared) to every component, over the refined dimensions.
    pub distances: Vec<f64>,
    /// The refined action (all `D` dimensions; those outside the subset are `a_in`'s).
    pub refined: Vec<f64>,
    /// The component with the largest posterior probability for `a_in` (weights and volumes
    /// count here, unlike for `component`), from the marginal mixture on the same dimensions.
    pub most_responsible: usize,
    /// The radius used by `project`, else `None`.
    pub radius: Option<f64>,
    /// Whether `refined` differs from `a_in`.
    pub moved: bool,
}

/// Precomputed marginal factors for refining over a fixed set of dimensions. Build once per
/// model and dimension set; [`Refiner::refine`] is then allocation-light and cheap.
///
/// ```
/// use rgmp::gmm::{Dims, Gmm, RefineMode, Refiner};
/// let gmm = Gmm::new(
///     &[0.5, 0.5],
///     &[vec![0.0, 0.0], vec![4.0, 4.0]],
///     &[vec![vec![1.0, 0.0], vec![0.0, 1.0]], vec![vec![1.0, 0.0], vec![0.0, 1.0]]],
/// )
/// .unwrap();
/// let refiner = Refiner::new(&gmm, &Dims::All).unwrap();
/// let r = refiner.refine(&[3.0, 3.5], RefineMode::Snap).unwrap();
/// assert_eq!((r.component, r.refined.clone()), (1, vec![4.0, 4.0]));
/// // Project: already within the 95 % radius (√5.99 ≈ 2.45) of component 1, so unchanged.
/// let p = refiner.refine(&[3.0, 3.5], RefineMode::PROJECT).unwrap();
/// assert_eq!(p.refined, vec![3.0, 3.5]);
/// // Only dimension 0: distance |a₀ − μ₀| / σ₀.
/// let sub = Refiner::new(&gmm, &Dims::Subset(vec![0])).unwrap();
/// assert_eq!(sub.refine(&[1.0, 9.0], RefineMode::None).unwrap().distances, vec![1.0, 3.0]);
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct Refiner {
    d: usize,
    k: usize,
    dims: Vec<usize>,
    /// `K × m` marginal means.
    means: Vec<f64>,
    /// `K × m × m` precision Cholesky factors of `Σ^{ω,ω}`.
    prec: Vec<f64>,
    /// `K`: `ln w + log det P − ½ m ln 2π`.
    consts: Vec<f64>,
}

impl Refiner {
    /// Factorise the marginal covariances of `gmm` on `dims`.
    pub fn new(gmm: &Gmm, dims: &Dims) -> Result<Self> {
        let d = gmm.dim();
        let dims: Vec<usize> = match dims {
            Dims::All => (0..d).collect(),
            Dims::Subset(s) => {
                if s.is_empty() {
                    return Err(GmmError::InvalidParam {
                        name: "dims",
                        reason: "the subset is empty".into(),
                    });
                }
                for (i, &j) in s.iter().enumerate() {
                    if j >= d {
                        return Err(GmmError::InvalidParam {
                            name: "dims",
                            reason: format!("dimension {j} is not below D = {d}"),
                        });
                    }
                    if s[..i].contains(&j) {
                        return Err(GmmError::InvalidParam {
                            name: "dims",
                            reason: format!("dimension {j} is listed twice"),
                        });
                    }
                }
                s.clone()
            }
        };
        let m = dims.len();
        let k = gmm.k();
        let mut means = Vec::with_capacity(k * m);
        let mut prec = Vec::with_capacity(k * m * m);
        let mut consts = Vec::with_capacity(k);
        let mut sub = vec![0.0; m * m];
        let half = 0.5 * m as f64 * (std::f64::consts::TAU).ln();
        for c in 0..k {
            let mu = gmm.mean(c);
            let cov = gmm.covariance(c);
            means.extend(dims.iter().map(|&j| mu[j]));
            for (a, &i) in dims.iter().enumerate() {
                for (b, &j) in dims.iter().enumerate() {
                    sub[a * m + b] = cov[i * d + j];
                }
            }
            let (p, log_det) =
                precision_cholesky(&sub, m).ok_or_else(|| GmmError::SingularCovariance {
                    component: c,
                    context: format!(" on dimensions {dims:?}"),
                })?;
            prec.extend_from_slice(&p);
            consts.push(gmm.weights()[c].ln() + log_det - half);
        }
        Ok(Refiner {
            d,
            k,
            dims,
            means,
            prec,
            consts,
        })
    }

    /// The refined dimensions.
    pub fn dims(&self) -> &[usize] {
        &self.dims
    }

    /// The Mahalanobis radius a [`ProjectRadius`] stands for on these dimensions.
    pub fn radius(&self, r: ProjectRadius) -> Result<f64> {
        match r {
            ProjectRadius::Chi2(p) => Ok(chi2_quantile(p, self.dims.len())?.sqrt()),
            ProjectRadius::Distance(v) if v.is_finite() && v > 0.0 => Ok(v),
            ProjectRadius::Distance(v) => Err(GmmError::InvalidParam {
                name: "radius",
                reason: format!("must be finite and > 0, got {v}"),
            }),
        }
    }

    fn check(&self, a_in: &[f64]) -> Result<()> {
        if a_in.len() != self.d {
            return Err(GmmError::DimensionMismatch {
                field: "a_in".into(),
                expected: self.d,
                found: a_in.len(),
            });
        }
        if let Some(j) = a_in.iter().position(|v| !v.is_finite()) {
            return Err(GmmError::NonFinite {
                row: 0,
                dim: j,
                value: a_in[j],
            });
        }
        Ok(())
    }

    /// Squared Mahalanobis distances to every component, written into `out` (length `K`).
    fn squared_distances(&self, a_in: &[f64], diff: &mut [f64], out: &mut [f64]) {
        let m = self.dims.len();
        for (c, o) in out.iter_mut().enumerate() {
            let mu = &self.means[c * m..(c + 1) * m];
            for ((dv, &j), mj) in diff.iter_mut().zip(&self.dims).zip(mu) {
                *dv = a_in[j] - mj;
            }
            *o = mahalanobis_sq(diff, &self.prec[c * m * m..(c + 1) * m * m]);
        }
    }

    /// Mahalanobis distances of `a_in` (all `D` values) to every component.
    pub fn distances(&self, a_in: &[f64]) -> Result<Vec<f64>> {
        self.check(a_in)?;
        let mut diff = vec![0.0; self.dims.len()];
        let mut q = vec![0.0; self.k];
        self.squared_distances(a_in, &mut diff, &mut q);
        Ok(q.into_iter().map(f64::sqrt).collect())
    }

    /// Refine `a_in` (all `D` values; only the refined dimensions are read and changed).
    pub fn refine(&self, a_in: &[f64], mode: RefineMode) -> Result<Refinement> {
        self.check(a_in)?;
        let m = self.dims.len();
        let mut diff = vec![0.0; m];
        let mut q = vec![0.0; self.k];
        self.squared_distances(a_in, &mut diff, &mut q);
        let component = argmin(&q);
        let log_post: Vec<f64> = q
            .iter()
            .zip(&self.consts)
            .map(|(qi, c)| c - 0.5 * qi)
            .collect();
        let most_responsible = argmax(&log_post);
        let distances: Vec<f64> = q.iter().map(|v| v.sqrt()).collect();
        let mu = &self.means[component * m..(component + 1) * m];
        let mut refined = a_in.to_vec();
        let mut radius = None;
        match mode {
            RefineMode::None => {}
            RefineMode::Snap => {
                for (&j, mj) in self.dims.iter().zip(mu) {
                    refined[j] = *mj;
                }
            }
            RefineMode::Project(r) => {
                let r = self.radius(r)?;
                radius = Some(r);
                let dist = distances[component];
                if dist > r {
                    let t = r / dist;
                    for (&j, mj) in self.dims.iter().zip(mu) {
                        refined[j] = mj + (a_in[j] - mj) * t;
                    }
                }
            }
        }
        let moved = refined != a_in;
        Ok(Refinement {
            mode,
            component,
            distances,
            refined,
            most_responsible,
            radius,
            moved,
        })
    }

    /// [`Refiner::refine`] for a joint target (the model must be 6-dimensional).
    ///
    /// ```
    /// use rgmp::gmm::{Data, Dims, FitParams, Gmm, RefineMode, Refiner};
    /// use rgmp::JointTarget;
    /// let demos: Vec<[f64; 6]> = (0..30)
    ///     .map(|i| {
    ///         let t = i as f64;
    ///         [0.1 * t.sin(), 0.5 + 0.05 * t.cos(), -0.3, 0.2 * (0.7 * t).sin(), 1.0, 0.01 * t]
    ///             .map(|v| v + 0.001 * (1.7 * t).cos())
    ///     })
    ///     .collect();
    /// let gmm = Gmm::fit(&Data::from_rows(&demos).unwrap(), &FitParams::new(2)).unwrap();
    /// let refiner = Refiner::new(&gmm, &Dims::All).unwrap();
    /// let a_in = JointTarget([0.0, 0.5, -0.3, 0.0, 1.0, 0.1]);
    /// let (a_star, info) = refiner.refine_joint(&a_in, RefineMode::Snap).unwrap();
    /// assert_eq!(a_star.0.to_vec(), gmm.mean(info.component).to_vec());
    /// ```
    pub fn refine_joint(
        &self,
        a_in: &JointTarget,
        mode: RefineMode,
    ) -> Result<(JointTarget, Refinement)> {
        if self.d != DOF {
            return Err(GmmError::DimensionMismatch {
                field: "model (joint targets)".into(),
                expected: DOF,
                found: self.d,
            });
        }
        let r = self.refine(&a_in.0, mode)?;
        let mut out = [0.0; DOF];
        out.copy_from_slice(&r.refined);
        Ok((JointTarget(out), r))
    }
}

impl Gmm {
    /// Refine `a_in` over all dimensions (builds a [`Refiner`]; keep one to refine many).
    pub fn refine(&self, a_in: &[f64], mode: RefineMode) -> Result<Refinement> {
        Refiner::new(self, &Dims::All)?.refine(a_in, mode)
    }

    /// The paper's refinement over all dimensions: nearest component, its mean as `a*`, and
    /// all `K` distances.
    pub fn snap(&self, a_in: &[f64]) -> Result<Refinement> {
        self.refine(a_in, RefineMode::Snap)
    }
}

/// The `p` quantile of the chi-square distribution with `dof` degrees of freedom (a squared
/// Mahalanobis radius): e.g. `chi2_quantile(0.95, 6) ≈ 12.59`.
///
/// ```
/// let q = rgmp::gmm::chi2_quantile(0.95, 1).unwrap();
/// assert!((q - 3.841_458_820_694_124).abs() < 1e-9);
/// ```
pub fn chi2_quantile(p: f64, dof: usize) -> Result<f64> {
    if !(p > 0.0 && p < 1.0) {
        return Err(GmmError::InvalidParam {
            name: "probability",
            reason: format!("must be in (0, 1), got {p}"),
        });
    }
    if dof == 0 {
        return Err(GmmError::InvalidParam {
            name: "dof",
            reason: "must be at least 1".into(),
        });
    }
    let a = dof as f64 / 2.0;
    let cdf = |x: f64| lower_regularised_gamma(a, x / 2.0);
    let mut hi = dof as f64 + 10.0;
    while cdf(hi) < p {
        hi *= 2.0;
    }
    let mut lo = 0.0;
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if cdf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo <= 1e-15 * hi {
            break;
        }
    }
    Ok(0.5 * (lo + hi))
}

/// `ln Γ(a)` for `a` a positive multiple of ½ (what chi-square needs), exactly by recurrence.
fn ln_gamma_half_integer(a: f64) -> f64 {
    let (mut x, mut acc) = if (a.fract() - 0.5).abs() < 1e-12 {
        (0.5, 0.5 * std::f64::consts::PI.ln())
    } else {
        (1.0, 0.0)
    };
    while x < a - 1e-9 {
        acc += x.ln();
        x += 1.0;
    }
    acc
}

/// `P(a, x) = γ(a, x) / Γ(a)`: power series below `a + 1`, continued fraction above.
fn lower_regularised_gamma(a: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    let log_prefactor = -x + a * x.ln() - ln_gamma_half_integer(a);
    if x < a + 1.0 {
        // Σ xⁿ / (a (a+1) … (a+n)), times e^{−x} xᵃ / Γ(a).
        let mut term = 1.0 / a;
        let mut total = term;
        let mut denom = a;
        for _ in 0..1000 {
            denom += 1.0;
            term *= x / denom;
            total += term;
            if term.abs() < total.abs() * 1e-17 {
                break;
            }
        }
        (total.ln() + log_prefactor).exp()
    } else {
        // Q(a, x) by Lentz's method on its continued fraction.
        let tiny = 1e-300;
        let mut b = x + 1.0 - a;
        let mut c = 1.0 / tiny;
        let mut d = 1.0 / b;
        let mut h = d;
        for i in 1..1000 {
            let an = -(i as f64) * (i as f64 - a);
            b += 2.0;
            d = an * d + b;
            if d.abs() < tiny {
                d = tiny;
            }
            c = b + an / c;
            if c.abs() < tiny {
                c = tiny;
            }
            d = 1.0 / d;
            let delta = d * c;
            h *= delta;
            if (delta - 1.0).abs() < 1e-16 {
                break;
            }
        }
        1.0 - (log_prefactor.exp() * h)
    }
}
