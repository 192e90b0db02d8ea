//! Training ARGN on (image, joint target) samples: AdamW with linear warm-up and cosine decay,
//! augmentation ([`Augment`]), a validation split with early stopping on validation MSE, the
//! keypoint head's closed-form readout refit ([`ReadoutFit`]), a progress bar and a CSV of
//! epochs. Seeded: the same data, config and seed give the same weights (on the same thread
//! count: parallel reductions are chunked per thread).

use super::data::{to_planes, Augment, Normalization, Sample};
use super::geometry::{
    GeometryReadout, TargetGeometry, BEARING_AXIS, FEATURE_SCALE_FLOOR, GEOMETRY_FEATURES,
};
use super::optim::AdamW;
use super::predict::Argn;
use super::{ArgnConfig, ArgnError};
use crate::types::DOF;
use candle::{DType, Device, Tensor};
use candle_nn::{Optimizer, ParamsAdamW};
use indicatif::{ProgressBar, ProgressStyle};
use k::nalgebra::DMatrix;
use rand::{seq::SliceRandom, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::PathBuf;
use std::time::Instant;

/// Optimisation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    /// Maximum number of epochs.
    pub epochs: usize,
    /// Samples per step (a last batch of one sample is dropped: BatchNorm needs two).
    pub batch_size: usize,
    /// Peak learning rate.
    pub learning_rate: f64,
    /// AdamW decoupled weight decay.
    pub weight_decay: f64,
    /// Epochs of linear warm-up from ~0 to the peak learning rate.
    pub warmup_epochs: usize,
    /// Learning rate at the end of the cosine, as a fraction of the peak.
    pub min_lr_fraction: f64,
    /// Fraction of the samples held out for validation (0 = none, no early stopping).
    pub val_fraction: f64,
    /// Stop after this many epochs without a better validation MSE.
    pub patience: usize,
    /// Seed of initialisation, split, shuffling and augmentation.
    pub seed: u64,
    pub augment: Augment,
    /// Show an indicatif progress bar on stderr.
    pub progress: bool,
    /// Write one CSV line per epoch here.
    pub csv: Option<PathBuf>,
    /// What the keypoint head's closed-form readout may use: the network's features (ARGN),
    /// or only the GSS mask's (the `mask-poly` baseline).
    #[serde(default)]
    pub readout: ReadoutMode,
    /// The first two outputs are the world x and y of a position (the tool-pose labels of
    /// [`crate::tool_space`]): their readouts leave out GSS's bearing-frame axis features
    /// ([`super::geometry::BEARING_AXIS`]), which shift a world position only through their
    /// world-frame parts (also features) and, for objects near bearing 0, are collinear with
    /// them. Fitted on ~8 hands per skill, the two sets' weights grew large and opposite and
    /// put a hand at bearing −38° 40–65 mm off.
    #[serde(default)]
    pub world_xy_outputs: bool,
    /// Let ARGN's refit readout read the target mask's own features (its centroid's cubic,
    /// size and spread) and GSS's geometry beside the network's. Off, the mask reaches the
    /// prediction only through the network: its input channel, and the head's layer over the
    /// keypoints and those features. The `mask-poly` baseline reads them either way.
    #[serde(default = "default_true")]
    pub gss_in_readout: bool,
}

fn default_true() -> bool {
    true
}

/// What the keypoint head's joint readout is fitted on.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadoutMode {
    /// ARGN: the network is trained and its readout refit over its own features (the hidden
    /// layer and the keypoints, with the target mask's features beside them). A refit that
    /// uses only the mask's features is never considered.
    #[default]
    Network,
    /// The `mask-poly` baseline: no gradient training; a ridge fit of the joints on the GSS
    /// target mask's features alone (a cubic in its centroid, its size and spread) and, when
    /// the samples have it, GSS's measured geometry ([`super::geometry`]). The
    /// network's weights play no part. Needs the keypoint head with the target channel and a
    /// validation split (it picks the ridge strength).
    MaskPoly,
}

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig {
            epochs: 60,
            batch_size: 8,
            learning_rate: 1e-3,
            weight_decay: 1e-4,
            warmup_epochs: 3,
            min_lr_fraction: 0.02,
            val_fraction: 0.2,
            patience: 15,
            seed: 0,
            augment: Augment::default(),
            progress: true,
            csv: None,
            readout: ReadoutMode::Network,
            world_xy_outputs: false,
            gss_in_readout: true,
        }
    }
}

/// Figures of one epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    /// 1-based.
    pub epoch: usize,
    /// Mean training loss (MSE on standardised targets) over the epoch's steps.
    pub train_loss: f64,
    /// MSE on standardised targets of the validation split, without augmentation.
    pub val_mse: Option<f64>,
    /// Learning rate of the epoch's last step.
    pub learning_rate: f64,
    pub seconds: f64,
}

/// The outcome of [`train`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainReport {
    pub history: Vec<EpochStats>,
    /// Epoch whose weights were kept (best validation MSE, or the last without validation).
    pub best_epoch: usize,
    /// The kept model's estimated error on new samples (standardised units): the best epoch's
    /// validation MSE, or the readout refit's leave-one-out MSE when it was refit.
    pub best_val_mse: Option<f64>,
    /// Validation MSE of always predicting the training mean (standardised units).
    pub mean_baseline_val_mse: Option<f64>,
    pub train_samples: usize,
    pub val_samples: usize,
    pub stopped_early: bool,
    /// The keypoint head's closed-form readout, when it was refit (see [`ReadoutFit`]).
    #[serde(default)]
    pub readout: Option<ReadoutFit>,
}

/// After gradient training, the keypoint head's joints are a linear function of its features;
/// that map is refit by ridge regression (a few hundred SGD steps leave the readout far from
/// its least-squares optimum). The feature set and ridge strength are chosen honestly: each
/// candidate is fitted on the training split only and scored on the validation split, which
/// trained neither the backbone nor the candidate; the refit is kept only when that score beats
/// the gradient-trained readout's on the same split. The kept candidate is then fitted again on
/// every demonstration (with ~40 of them, 8 more samples matter for a cubic in position).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReadoutFit {
    /// Ridge strength, relative to the mean squared feature (of the network's features, when
    /// the target mask's have their own).
    pub lambda: f64,
    /// The target mask's features' own ridge strength, when they have one: a readout over the
    /// network's features and the mask's may shrink the two by different amounts, so that
    /// noisy keypoints can be held back without holding back where GSS says the target is.
    #[serde(default)]
    pub lambda_target: Option<f64>,
    /// Which features the refit readout uses (the others get weight 0).
    #[serde(default)]
    pub inputs: ReadoutInputs,
    /// Validation MSE of the gradient-trained readout (`None` for [`ReadoutMode::MaskPoly`],
    /// which trains none).
    pub val_mse_before: Option<f64>,
    /// Validation MSE of the kept readout fitted on the training split (the mean over the six
    /// outputs of each one's): the refit's estimate of the error on new samples.
    pub val_mse: f64,
    /// Samples of the final fit (training and validation split).
    pub samples: usize,
    /// The weights of GSS's measured target geometry ([`super::geometry`]), when every
    /// sample had it: the readout reads it beside the other features.
    #[serde(default)]
    pub geometry: Option<GeometryReadout>,
    /// The features and ridge strengths each of the six outputs was fitted with (each output
    /// is its own regression, and picks its own on the validation split); `lambda`,
    /// `lambda_target` and `inputs` above are the single choice best over all six. Older
    /// files: empty (all six used that choice).
    #[serde(default)]
    pub per_output: Vec<OutputReadout>,
    /// The target mask's features and GSS's geometry could join the network's
    /// ([`TrainConfig::gss_in_readout`]). Older files: they could.
    #[serde(default = "default_true")]
    pub gss_in_readout: bool,
}

/// How one output of a refit readout was fitted.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct OutputReadout {
    pub inputs: ReadoutInputs,
    pub lambda: f64,
    pub lambda_target: Option<f64>,
    /// Its validation MSE (standardised units).
    pub val_mse: f64,
    /// The share of its variance over the demonstrations that the network's own features
    /// make, against the target mask's and GSS's geometry's (0 to 1; `None`: not recorded).
    #[serde(default)]
    pub network_share: Option<f64>,
}

/// The feature columns a refit readout may use.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ReadoutInputs {
    /// The hidden layer, the keypoints and (with the target channel) the target's position;
    /// GSS's geometry when the samples have it (as with the others).
    #[default]
    All,
    /// Only the target mask's features and GSS's geometry (the `mask-poly` baseline; never
    /// for ARGN).
    Target,
    /// The keypoints' monomials (and the target mask's position), not the hidden layer.
    Keypoints,
}

/// Relative ridge strengths tried by the readout refit.
const RIDGE_LAMBDAS: [f64; 7] = [1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0];

/// The network's features may also be shrunk harder: with ~32 training samples and a hundred
/// features, an output the features say little about is best left to the rest.
const NETWORK_LAMBDAS: [f64; 9] = [1e-6, 1e-5, 1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0];

/// A readout design matrix (rows: samples) and its standardised targets `(rows, 6)`.
type Design = (DMatrix<f64>, DMatrix<f64>);

/// Mean and standard deviation of each geometry feature over a training split.
type GeometryScale = ([f64; GEOMETRY_FEATURES], [f64; GEOMETRY_FEATURES]);

/// Readout features (the network's, then GSS's geometry standardised by `geometry_scale` when
/// given, then a trailing 1 for the bias) and targets of the prepared sets, their samples in
/// order, or `None` when the network's head has no linear readout.
fn readout_design(
    argn: &Argn,
    sets: &[&Prepared],
    batch: usize,
    geometry_scale: Option<&GeometryScale>,
) -> Result<Option<Design>, ArgnError> {
    let mut rows: Vec<Vec<f64>> = Vec::new();
    let mut targets: Vec<[f64; DOF]> = Vec::new();
    for set in sets {
        let idx: Vec<usize> = (0..set.planes.len()).collect();
        for chunk in idx.chunks(batch) {
            let (x, _) = batch_tensors(argn, set, chunk, None)?;
            let Some(f) = argn.net.readout_features(&x)? else {
                return Ok(None);
            };
            let mut chunk_rows = f.to_dtype(DType::F64)?.to_vec2::<f64>()?;
            if let Some((mean, std)) = geometry_scale {
                for (row, &i) in chunk_rows.iter_mut().zip(chunk) {
                    let g = set.geometry[i].ok_or_else(|| {
                        ArgnError::Data(format!("sample {i} has no target geometry"))
                    })?;
                    row.extend((0..GEOMETRY_FEATURES).map(|k| (g.features[k] - mean[k]) / std[k]));
                }
            }
            rows.extend(chunk_rows);
        }
        targets.extend_from_slice(&set.targets);
    }
    let n = rows.first().map_or(0, |r| r.len()) + 1;
    let bias = n - 1;
    let phi = DMatrix::from_fn(
        rows.len(),
        n,
        |r, c| {
            if c == bias {
                1.0
            } else {
                rows[r][c]
            }
        },
    );
    let y = DMatrix::from_fn(targets.len(), DOF, |r, c| targets[r][c]);
    Ok(Some((phi, y)))
}

/// Ridge solution `(k, 6)` of `p w ≈ y` with a strength per column (relative to the mean
/// squared feature; the last column, the bias, is not shrunk), or `None` when the system is
/// singular.
fn ridge_per_column(p: &DMatrix<f64>, y: &DMatrix<f64>, lambdas: &[f64]) -> Option<DMatrix<f64>> {
    let k = p.ncols();
    let pt = p.transpose();
    let mut a = &pt * p;
    let scale = a.trace() / k as f64;
    for i in 0..k - 1 {
        a[(i, i)] += lambdas[i] * scale;
    }
    let w = a.cholesky()?.solve(&(&pt * y));
    w.iter().all(|v| v.is_finite()).then_some(w)
}

/// Mean squared error of `p w` against `y`, per column of `y`.
fn column_mse(p: &DMatrix<f64>, w: &DMatrix<f64>, y: &DMatrix<f64>) -> Vec<f64> {
    let r = y - p * w;
    let rows = r.nrows().max(1) as f64;
    r.column_iter()
        .map(|c| c.iter().map(|v| v * v).sum::<f64>() / rows)
        .collect()
}

/// Mean of a list (0 for none).
fn mean(values: &[f64]) -> f64 {
    values.iter().sum::<f64>() / values.len().max(1) as f64
}

/// Mean and (population) variance of a list.
fn mean_and_variance(values: &[f64]) -> (f64, f64) {
    let m = mean(values);
    (
        m,
        mean(&values.iter().map(|v| (v - m).powi(2)).collect::<Vec<_>>()),
    )
}

/// The ridge refit of [`ReadoutFit`] (or, for [`ReadoutMode::MaskPoly`], the baseline's only
/// fit), by `tc`'s readout settings; leaves the network unchanged when it does not help.
fn refit_readout(
    argn: &Argn,
    train_set: &Prepared,
    val_set: &Prepared,
    val_mse_before: Option<f64>,
    tc: &TrainConfig,
) -> Result<Option<ReadoutFit>, ArgnError> {
    let (batch, mode) = (tc.batch_size, tc.readout);
    let (world_xy_outputs, gss_in_readout) = (tc.world_xy_outputs, tc.gss_in_readout);
    // GSS's geometry joins when every sample has it, each feature standardised over the
    // training split so that one ridge strength means the same for all of them.
    let with_geometry = (gss_in_readout || mode == ReadoutMode::MaskPoly)
        && train_set
            .geometry
            .iter()
            .chain(&val_set.geometry)
            .all(Option::is_some)
        && !train_set.geometry.is_empty();
    let geometry_scale: Option<GeometryScale> = with_geometry.then(|| {
        let stats: [(f64, f64); GEOMETRY_FEATURES] = std::array::from_fn(|k| {
            let column: Vec<f64> = train_set
                .geometry
                .iter()
                .flatten()
                .map(|g| g.features[k])
                .collect();
            mean_and_variance(&column)
        });
        (
            stats.map(|(m, _)| m),
            std::array::from_fn(|k| stats[k].1.sqrt().max(FEATURE_SCALE_FLOOR[k])),
        )
    });
    let Some((p_all, y_all)) =
        readout_design(argn, &[train_set, val_set], batch, geometry_scale.as_ref())?
    else {
        return Ok(None);
    };
    let (nt, nv) = (train_set.planes.len(), val_set.planes.len());
    let (p_train, y_train) = (p_all.rows(0, nt), y_all.rows(0, nt));
    let (p_val, y_val) = (p_all.rows(nt, nv), y_all.rows(nt, nv));
    // Candidate column sets. ARGN: every feature; or the keypoints' monomials and the target's
    // features without the hidden layer (a cubic in where things are, far fewer numbers to
    // fit; with a shaken camera, keypoints on fixed parts of the scene can undo the shake).
    // The baseline: only the target mask's features (and GSS's geometry). Either may add the
    // geometry's columns (when the samples have it), which sit before the bias.
    let n = p_train.ncols();
    let geometry_cols = if with_geometry {
        n - 1 - GEOMETRY_FEATURES..n - 1
    } else {
        n - 1..n - 1
    };
    let keypoints = argn.net.readout_hidden_columns().end;
    // What GSS says about the target, for ARGN's readouts to leave out when told to.
    let gss_own: Vec<usize> = argn
        .net
        .readout_target_columns()
        .into_iter()
        .flatten()
        .chain(geometry_cols.clone())
        .collect();
    let network_only = |cols: std::ops::Range<usize>| -> Vec<usize> {
        cols.filter(|c| gss_in_readout || !gss_own.contains(c))
            .collect()
    };
    let subsets: Vec<(ReadoutInputs, Vec<usize>)> = match mode {
        ReadoutMode::Network => vec![
            (ReadoutInputs::All, network_only(0..n)),
            (ReadoutInputs::Keypoints, network_only(keypoints..n)),
        ],
        ReadoutMode::MaskPoly => {
            let Some(target) = argn.net.readout_target_columns() else {
                return Err(ArgnError::Config {
                    field: "target_channel".into(),
                    problem: "the mask-poly readout needs the GSS target mask channel".into(),
                });
            };
            vec![(
                ReadoutInputs::Target,
                target.chain(geometry_cols.clone()).chain([n - 1]).collect(),
            )]
        }
    };
    /// A candidate readout and its validation error, over all outputs or one.
    #[derive(Clone, Copy)]
    struct Candidate<'a> {
        lambda: f64,
        lambda_target: Option<f64>,
        val_mse: f64,
        inputs: ReadoutInputs,
        cols: &'a [usize],
    }
    // The target mask's columns and the geometry's: what GSS says about the target.
    let target_cols: Option<Vec<usize>> = match argn.net.readout_target_columns() {
        None if !with_geometry => None,
        t => Some(
            t.into_iter()
                .flatten()
                .chain(geometry_cols.clone())
                .collect(),
        ),
    };
    // ARGN's readouts may shrink the target mask's columns by their own strength.
    let target_lambdas: Vec<Option<f64>> = match (mode, &target_cols) {
        (ReadoutMode::Network, Some(_)) if gss_in_readout => std::iter::once(None)
            .chain(RIDGE_LAMBDAS.map(Some))
            .collect(),
        _ => vec![None],
    };
    let strengths = |cols: &[usize], lambda: f64, lambda_target: Option<f64>| -> Vec<f64> {
        cols[..cols.len() - 1]
            .iter()
            .map(|c| match (&target_cols, lambda_target) {
                (Some(t), Some(lt)) if t.contains(c) => lt,
                _ => lambda,
            })
            .collect()
    };
    // Each output is its own ridge regression: the best candidate over all of them (what the
    // summary reports), and the best for each (what the fit uses: a position may lean on
    // GSS's geometry while a rotation leans on the network).
    let mut best: Option<Candidate> = None;
    let mut best_out: [Option<Candidate>; DOF] = [None; DOF];
    let lambdas: &[f64] = match mode {
        ReadoutMode::Network => &NETWORK_LAMBDAS,
        ReadoutMode::MaskPoly => &RIDGE_LAMBDAS,
    };
    let (yt, yv) = (y_train.into_owned(), y_val.into_owned());
    // The columns outputs 0 and 1 read, per subset: without the bearing-frame axis features
    // when they are a world position.
    let xy_subsets: Vec<Vec<usize>> = subsets
        .iter()
        .map(|(_, cols)| {
            cols.iter()
                .copied()
                .filter(|&c| {
                    !(world_xy_outputs
                        && geometry_cols.contains(&c)
                        && BEARING_AXIS.contains(&(c - geometry_cols.start)))
                })
                .collect()
        })
        .collect();
    for ((inputs, all_cols), xy_cols) in subsets.iter().zip(&xy_subsets) {
        // Every output from `all_cols`; outputs 0 and 1 again from `xy_cols` when it differs.
        let fits: &[(&[usize], std::ops::Range<usize>)] = if xy_cols.len() == all_cols.len() {
            &[(all_cols, 0..DOF)]
        } else {
            &[(xy_cols, 0..2), (all_cols, 2..DOF)]
        };
        for (cols, outputs) in fits {
            let cols: &[usize] = cols;
            let (pt, pv) = (p_train.select_columns(cols), p_val.select_columns(cols));
            for &lambda in lambdas {
                for &lambda_target in &target_lambdas {
                    let Some(w) =
                        ridge_per_column(&pt, &yt, &strengths(cols, lambda, lambda_target))
                    else {
                        continue;
                    };
                    let per = column_mse(&pv, &w, &yv);
                    let candidate = |val_mse| Candidate {
                        lambda,
                        lambda_target,
                        val_mse,
                        inputs: *inputs,
                        cols,
                    };
                    // The summary's single best: over all six outputs, from the full set.
                    let val_mse = mean(&per);
                    if cols.len() == all_cols.len()
                        && val_mse.is_finite()
                        && best.as_ref().is_none_or(|b| val_mse < b.val_mse)
                    {
                        best = Some(candidate(val_mse));
                    }
                    for j in outputs.clone() {
                        if per[j].is_finite() && best_out[j].is_none_or(|b| per[j] < b.val_mse) {
                            best_out[j] = Some(candidate(per[j]));
                        }
                    }
                }
            }
        }
    }
    let (Some(best), Some(per_output)) = (best, best_out.into_iter().collect::<Option<Vec<_>>>())
    else {
        return Ok(None);
    };
    let val_mse = mean(&per_output.iter().map(|c| c.val_mse).collect::<Vec<_>>());
    // A readout told to leave GSS out is kept either way: the gradient-trained head's skip
    // layer reads the target mask's features too.
    if gss_in_readout && val_mse_before.is_some_and(|before| val_mse >= before) {
        return Ok(None);
    }
    // Each output's candidate, fitted again on every demonstration.
    let mut full = DMatrix::zeros(n, DOF);
    for (j, c) in per_output.iter().enumerate() {
        let Some(w) = ridge_per_column(
            &p_all.select_columns(c.cols),
            &y_all.columns(j, 1).into_owned(),
            &strengths(c.cols, c.lambda, c.lambda_target),
        ) else {
            return Ok(None);
        };
        for (r, &col) in c.cols.iter().enumerate() {
            full[(col, j)] = w[(r, 0)];
        }
    }
    // How much of each output's spread over the demonstrations the network's own features make
    // (the rest: the target mask's and the geometry's).
    let gss_cols: Vec<usize> = target_cols.clone().unwrap_or_default();
    let spread = |cols: &[usize], j: usize| -> f64 {
        let part: Vec<f64> = (0..p_all.nrows())
            .map(|r| cols.iter().map(|&c| p_all[(r, c)] * full[(c, j)]).sum())
            .collect();
        mean_and_variance(&part).1
    };
    let net_cols: Vec<usize> = (0..n - 1).filter(|c| !gss_cols.contains(c)).collect();
    let network_share: [f64; DOF] = std::array::from_fn(|j| {
        let (a, b) = (spread(&net_cols, j), spread(&gss_cols, j));
        if a + b > 0.0 {
            a / (a + b)
        } else {
            0.0
        }
    });
    // The geometry's rows leave for the skill's readout, turned from standardised features
    // and targets into raw ones (each weight over the feature's std, times the target's; the
    // mean's share moved into the network's bias); the network keeps the rest. `net` is
    // (n_net + 1, 6) column-major, so its storage is the (6, n_net + 1) row-major readout.
    let geometry = geometry_scale.map(|(mean, std)| {
        let weights = geometry_cols
            .clone()
            .enumerate()
            .map(|(k, c)| std::array::from_fn(|j| full[(c, j)] / std[k] * argn.norm.joint_std[j]))
            .collect();
        for (k, c) in geometry_cols.clone().enumerate() {
            for j in 0..DOF {
                full[(n - 1, j)] -= full[(c, j)] * mean[k] / std[k];
            }
        }
        let mut range = vec![[f64::INFINITY, f64::NEG_INFINITY]; GEOMETRY_FEATURES];
        for g in train_set.geometry.iter().chain(&val_set.geometry).flatten() {
            for (r, v) in range.iter_mut().zip(g.features) {
                *r = [r[0].min(v), r[1].max(v)];
            }
        }
        GeometryReadout { weights, range }
    });
    let keep: Vec<usize> = (0..n).filter(|c| !geometry_cols.contains(c)).collect();
    let net = full.select_rows(&keep);
    argn.net.set_readout(net.as_slice())?;
    Ok(Some(ReadoutFit {
        lambda: best.lambda,
        lambda_target: best.lambda_target,
        inputs: best.inputs,
        val_mse_before,
        val_mse,
        samples: p_all.nrows(),
        geometry,
        gss_in_readout: gss_in_readout || mode == ReadoutMode::MaskPoly,
        per_output: per_output
            .iter()
            .zip(network_share)
            .map(|(c, network_share)| OutputReadout {
                inputs: c.inputs,
                lambda: c.lambda,
                lambda_target: c.lambda_target,
                val_mse: c.val_mse,
                network_share: Some(network_share),
            })
            .collect(),
    }))
}

/// Preprocessed samples: `[C, S, S]` planes in [0, 1] and standardised targets.
pub(crate) struct Prepared {
    pub(crate) planes: Vec<Vec<f32>>,
    pub(crate) targets: Vec<[f64; DOF]>,
    pub(crate) geometry: Vec<Option<TargetGeometry>>,
}

/// A network the harness trains: ARGN or one of the baselines ([`crate::baselines`]). Every
/// method goes through the same split, preprocessing, normalisation, augmentation, schedule
/// and early stopping, so that their numbers compare.
pub(crate) trait Trainable {
    /// Prefix of the progress bar and of the per-epoch log lines.
    fn label(&self) -> &'static str;
    /// Side of the square input.
    fn input_size(&self) -> usize;
    /// 3 (RGB) or 4 (RGB and the target mask).
    fn input_channels(&self) -> usize;
    fn dtype(&self) -> DType;
    fn normalization(&self) -> &Normalization;
    fn vars(&self) -> Vec<candle::Var>;
    /// Training loss of a normalised batch `x` against standardised targets `y` (a regressor's
    /// MSE; the diffusion baseline's noise-prediction error). Updates BatchNorm statistics;
    /// `rng` draws whatever the loss samples (noise, diffusion steps).
    fn train_loss(&self, x: &Tensor, y: &Tensor, rng: &mut ChaCha8Rng) -> candle::Result<Tensor>;
    /// Standardised predictions `(B, 6)` of a normalised batch, inference mode, deterministic.
    fn infer(&self, x: &Tensor) -> candle::Result<Tensor>;
    /// Values of every parameter and buffer.
    fn snapshot(&self) -> candle::Result<Vec<Tensor>>;
    /// Restores values taken by `snapshot`.
    fn restore(&self, values: &[Tensor]) -> candle::Result<()>;
}

impl Trainable for Argn {
    fn label(&self) -> &'static str {
        "ARGN"
    }
    fn input_size(&self) -> usize {
        self.config().input_size
    }
    fn input_channels(&self) -> usize {
        self.config().input_channels()
    }
    fn dtype(&self) -> DType {
        self.net.dtype()
    }
    fn normalization(&self) -> &Normalization {
        &self.norm
    }
    fn vars(&self) -> Vec<candle::Var> {
        self.trainable_vars()
    }
    fn train_loss(&self, x: &Tensor, y: &Tensor, _: &mut ChaCha8Rng) -> candle::Result<Tensor> {
        (self.net.forward(x, true)?.joints - y)?.sqr()?.mean_all()
    }
    fn infer(&self, x: &Tensor) -> candle::Result<Tensor> {
        Ok(self.net.forward(x, false)?.joints)
    }
    fn snapshot(&self) -> candle::Result<Vec<Tensor>> {
        self.net.snapshot()
    }
    fn restore(&self, values: &[Tensor]) -> candle::Result<()> {
        self.net.restore(values)
    }
}

/// Learning rate at `step` of `total`: linear warm-up, then cosine down to the floor.
fn learning_rate(tc: &TrainConfig, step: usize, warmup: usize, total: usize) -> f64 {
    let peak = tc.learning_rate;
    if step < warmup {
        return peak * (step + 1) as f64 / warmup as f64;
    }
    let span = (total - warmup).max(1) as f64;
    let t = ((step - warmup) as f64 / span).min(1.0);
    let floor = peak * tc.min_lr_fraction;
    floor + (peak - floor) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
}

/// Checks of the optimisation settings and the data that hold for every method; `mask`
/// says whether the network takes the target mask.
pub(crate) fn check_common(tc: &TrainConfig, data: &[Sample], mask: bool) -> Result<(), ArgnError> {
    let bad = |field: &str, problem: &str| {
        Err(ArgnError::Config {
            field: format!("train.{field}"),
            problem: problem.into(),
        })
    };
    if tc.batch_size < 2 {
        return bad("batch_size", "must be at least 2 (BatchNorm)");
    }
    if !(0.0..1.0).contains(&tc.val_fraction) {
        return bad("val_fraction", "must be in [0, 1)");
    }
    if !(tc.learning_rate > 0.0 && tc.learning_rate.is_finite()) {
        return bad("learning_rate", "must be positive");
    }
    if tc.epochs == 0 {
        return bad("epochs", "must be at least 1");
    }
    let a = &tc.augment;
    for (field, v) in [
        ("view_shift_px", a.view_shift_px),
        ("brightness", a.brightness),
        ("contrast", a.contrast),
        ("hue", a.hue),
        ("noise", a.noise),
    ] {
        if !(v.is_finite() && v >= 0.0) {
            return bad(&format!("augment.{field}"), "must be finite and at least 0");
        }
    }
    if data.len() < 3 {
        return Err(ArgnError::Data(format!(
            "{} samples: at least 3 are needed",
            data.len()
        )));
    }
    for (i, s) in data.iter().enumerate() {
        if !s.target.is_finite() {
            return Err(ArgnError::Data(format!(
                "sample {i}: non-finite joint target"
            )));
        }
        match (mask, s.mask.is_some()) {
            (true, false) => {
                return Err(ArgnError::Data(format!(
                    "sample {i}: the config has a target channel but the sample has no mask"
                )))
            }
            (false, true) => {
                return Err(ArgnError::Data(format!(
                    "sample {i}: has a mask but the config has no target channel"
                )))
            }
            _ => {}
        }
    }
    Ok(())
}

fn check(cfg: &ArgnConfig, tc: &TrainConfig, data: &[Sample]) -> Result<(), ArgnError> {
    check_common(tc, data, cfg.target_channel)?;
    if tc.readout == ReadoutMode::MaskPoly {
        let bad = |field: &str, problem: &str| {
            Err(ArgnError::Config {
                field: format!("train.{field}"),
                problem: problem.into(),
            })
        };
        if tc.val_fraction <= 0.0 {
            return bad(
                "val_fraction",
                "the mask-poly readout picks its ridge strength on the validation split: must be above 0",
            );
        }
        if !cfg.target_channel || cfg.head != super::Head::Keypoints {
            return bad(
                "readout",
                "mask-poly needs the keypoint head with the target mask channel",
            );
        }
    }
    Ok(())
}

/// The seeded split of `data` into training and validation samples, preprocessed to `side`²
/// planes, with the normalisation fitted on the training split only.
pub(crate) fn split_and_prepare(
    tc: &TrainConfig,
    data: &[Sample],
    side: usize,
) -> Result<(Prepared, Prepared, Normalization), ArgnError> {
    let plane = side * side;
    let mut rng = ChaCha8Rng::seed_from_u64(tc.seed);
    let mut order: Vec<usize> = (0..data.len()).collect();
    order.shuffle(&mut rng);
    let val_count = if tc.val_fraction > 0.0 {
        ((data.len() as f64 * tc.val_fraction).round() as usize).clamp(1, data.len() - 2)
    } else {
        0
    };
    let (val_idx, train_idx) = order.split_at(val_count);
    let planes: Vec<Vec<f32>> = data
        .par_iter()
        .enumerate()
        .map(|(i, smp)| {
            to_planes(&smp.image, smp.mask.as_ref(), side as u32)
                .map_err(|e| ArgnError::Data(format!("sample {i}: {e}")))
        })
        .collect::<Result<_, _>>()?;
    let pick =
        |idx: &[usize]| -> Vec<Vec<f32>> { idx.iter().map(|&i| planes[i].clone()).collect() };
    let train_planes = pick(train_idx);
    let train_targets: Vec<_> = train_idx.iter().map(|&i| data[i].target).collect();
    let norm = Normalization::fit(&train_planes, plane, &train_targets);
    let prepare = |idx: &[usize], planes: Vec<Vec<f32>>| Prepared {
        planes,
        targets: idx
            .iter()
            .map(|&i| norm.standardize(&data[i].target))
            .collect(),
        geometry: idx.iter().map(|&i| data[i].geometry).collect(),
    };
    let train_set = prepare(train_idx, train_planes);
    let val_set = prepare(val_idx, pick(val_idx));
    Ok((train_set, val_set, norm))
}

/// What the gradient phase of [`fit`] produced (the model holds the kept weights).
pub(crate) struct Fitted {
    pub(crate) history: Vec<EpochStats>,
    pub(crate) best_epoch: usize,
    /// Validation MSE of the kept epoch (the training loss without a validation split).
    pub(crate) best_score: Option<f64>,
    pub(crate) mean_baseline_val_mse: Option<f64>,
    pub(crate) stopped_early: bool,
}

/// Trains `model` for up to `epochs` epochs with AdamW, warm-up and cosine decay, and early
/// stopping on the validation MSE; leaves it with the best epoch's weights.
pub(crate) fn fit<M: Trainable>(
    model: &M,
    tc: &TrainConfig,
    epochs: usize,
    train_set: &Prepared,
    val_set: &Prepared,
) -> Result<Fitted, ArgnError> {
    let mut opt = AdamW::new(
        model.vars(),
        ParamsAdamW {
            lr: tc.learning_rate,
            weight_decay: tc.weight_decay,
            ..Default::default()
        },
    )?;
    let n_train = train_set.planes.len();
    let mut steps_per_epoch = n_train / tc.batch_size;
    if n_train % tc.batch_size >= 2 {
        steps_per_epoch += 1;
    }
    let steps_per_epoch = steps_per_epoch.max(1);
    let total = steps_per_epoch * epochs;
    let warmup = (tc.warmup_epochs * steps_per_epoch).min(total / 2);
    let label = model.label();

    let bar = if tc.progress {
        let bar = ProgressBar::new(total as u64);
        bar.set_style(
            ProgressStyle::with_template("{prefix} [{bar:30}] {pos}/{len} steps, ETA {eta} {msg}")
                .expect("valid template")
                .progress_chars("=> "),
        );
        bar.set_prefix(label);
        bar
    } else {
        ProgressBar::hidden()
    };
    let mut csv = match &tc.csv {
        Some(path) => {
            let mut f = std::fs::File::create(path).map_err(|source| ArgnError::Io {
                path: path.clone(),
                source,
            })?;
            writeln!(f, "epoch,train_loss,val_mse,learning_rate,seconds").map_err(|source| {
                ArgnError::Io {
                    path: path.clone(),
                    source,
                }
            })?;
            Some((path.clone(), f))
        }
        None => None,
    };

    let mean_baseline_val_mse = mse_of_zero(&val_set.targets);
    let mut history = vec![];
    let mut best: Option<(f64, usize, Vec<Tensor>)> = None;
    let mut stale = 0;
    let mut step = 0;
    let mut stopped_early = false;
    for epoch in 1..=epochs {
        let t0 = Instant::now();
        let mut ep_rng =
            ChaCha8Rng::seed_from_u64(tc.seed ^ (epoch as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let mut perm: Vec<usize> = (0..n_train).collect();
        perm.shuffle(&mut ep_rng);
        let mut loss_sum = 0.0;
        let mut lr = tc.learning_rate;
        for batch in perm.chunks(tc.batch_size).filter(|b| b.len() >= 2) {
            lr = learning_rate(tc, step, warmup, total);
            opt.set_learning_rate(lr);
            let (x, y) = batch_tensors(model, train_set, batch, Some((&tc.augment, &mut ep_rng)))?;
            let loss = model.train_loss(&x, &y, &mut ep_rng)?;
            let l = loss.to_dtype(DType::F64)?.to_scalar::<f64>()?;
            if !l.is_finite() {
                return Err(ArgnError::Data(format!(
                    "training diverged at epoch {epoch} (loss {l}); lower the learning rate"
                )));
            }
            opt.backward_step(&loss)?;
            loss_sum += l;
            step += 1;
            bar.inc(1);
            bar.set_message(format!("epoch {epoch} loss {l:.4}"));
        }
        let train_loss = loss_sum / steps_per_epoch as f64;
        let val_mse = if val_set.planes.is_empty() {
            None
        } else {
            Some(evaluate(model, val_set, tc.batch_size)?)
        };
        let stats = EpochStats {
            epoch,
            train_loss,
            val_mse,
            learning_rate: lr,
            seconds: t0.elapsed().as_secs_f64(),
        };
        if let Some((path, f)) = &mut csv {
            writeln!(
                f,
                "{},{:.6},{},{:.6e},{:.3}",
                stats.epoch,
                stats.train_loss,
                stats.val_mse.map(|v| format!("{v:.6}")).unwrap_or_default(),
                stats.learning_rate,
                stats.seconds
            )
            .map_err(|source| ArgnError::Io {
                path: path.clone(),
                source,
            })?;
        }
        history.push(stats);
        let score = val_mse.unwrap_or(train_loss);
        if best.as_ref().is_none_or(|(b, _, _)| score < *b) {
            best = Some((score, epoch, model.snapshot()?));
            stale = 0;
        } else {
            stale += 1;
        }
        if tc.progress {
            let line = format!(
                "epoch {epoch:>3}/{}: train {train_loss:.4}{}  lr {lr:.2e}  {:.1} s",
                tc.epochs,
                val_mse.map(|v| format!("  val {v:.4}")).unwrap_or_default(),
                t0.elapsed().as_secs_f64()
            );
            // indicatif hides the bar (and drops its println) when stderr is not a terminal:
            // a CI log still gets a line per epoch.
            if bar.is_hidden() {
                eprintln!("[{label}] {line}");
            } else {
                bar.println(line);
            }
        }
        if val_mse.is_some() && stale > tc.patience {
            stopped_early = true;
            break;
        }
    }
    bar.finish_and_clear();
    // No epoch (the mask-poly baseline): nothing to restore.
    let (best_score, best_epoch) = match best {
        Some((score, epoch, weights)) => {
            model.restore(&weights)?;
            (Some(score), epoch)
        }
        None => (None, 0),
    };
    Ok(Fitted {
        history,
        best_epoch,
        best_score,
        mean_baseline_val_mse,
        stopped_early,
    })
}

/// Trains a new network of `config` on `data`; returns it with the best validation weights.
pub fn train(
    config: &ArgnConfig,
    tc: &TrainConfig,
    data: &[Sample],
) -> Result<(Argn, TrainReport), ArgnError> {
    // Thousands of parallel operations: start them from a worker ([`crate::parallel`]).
    crate::parallel::on_worker(|| train_on_worker(config, tc, data, None))
}

/// Trains a network that starts from `init`'s weights (a pretrained backbone,
/// [`super::pretrain`]) on `data`: the same architecture, `init`'s pixel normalisation (its
/// features were learnt on it), targets standardised over `data`. `init` is unchanged.
pub fn train_from(
    init: &Argn,
    tc: &TrainConfig,
    data: &[Sample],
) -> Result<(Argn, TrainReport), ArgnError> {
    crate::parallel::on_worker(|| train_on_worker(init.config(), tc, data, Some(init)))
}

fn train_on_worker(
    config: &ArgnConfig,
    tc: &TrainConfig,
    data: &[Sample],
    init: Option<&Argn>,
) -> Result<(Argn, TrainReport), ArgnError> {
    config.validate()?;
    check(config, tc, data)?;
    let (train_set, val_set, mut norm) = split_and_prepare(tc, data, config.input_size)?;
    if let Some(init) = init {
        norm.pixel_mean = init.norm.pixel_mean;
        norm.pixel_std = init.norm.pixel_std;
    }
    let argn = Argn::new(config, norm, tc.seed)?;
    if let Some(init) = init {
        argn.restore(&init.snapshot()?)?;
    }
    let fitted = fit(&argn, tc, trained_epochs(tc), &train_set, &val_set)?;
    let mut best_score = fitted.best_score;
    let readout = if val_set.planes.is_empty() {
        None
    } else {
        refit_readout(&argn, &train_set, &val_set, best_score, tc)?
    };
    if let Some(r) = &readout {
        best_score = Some(r.val_mse);
    }
    Ok((
        argn,
        TrainReport {
            history: fitted.history,
            best_epoch: fitted.best_epoch,
            best_val_mse: best_score.filter(|_| !val_set.planes.is_empty()),
            mean_baseline_val_mse: fitted.mean_baseline_val_mse,
            train_samples: train_set.planes.len(),
            val_samples: val_set.planes.len(),
            stopped_early: fitted.stopped_early,
            readout,
        },
    ))
}

/// Epochs of gradient training: none for the mask-poly baseline.
fn trained_epochs(tc: &TrainConfig) -> usize {
    match tc.readout {
        ReadoutMode::Network => tc.epochs,
        ReadoutMode::MaskPoly => 0,
    }
}

/// MSE of predicting 0 in standardised units (the training mean), or `None` for no samples.
fn mse_of_zero(targets: &[[f64; DOF]]) -> Option<f64> {
    if targets.is_empty() {
        return None;
    }
    let sum: f64 = targets.iter().flat_map(|t| t.iter()).map(|z| z * z).sum();
    Some(sum / (targets.len() * DOF) as f64)
}

/// Input and target tensors of the samples `idx`, augmented when asked.
pub(crate) fn batch_tensors<M: Trainable>(
    model: &M,
    set: &Prepared,
    idx: &[usize],
    augment: Option<(&Augment, &mut ChaCha8Rng)>,
) -> Result<(Tensor, Tensor), ArgnError> {
    let s = model.input_size();
    let plane = s * s;
    let c = model.input_channels();
    let norm = model.normalization();
    let mut x = Vec::with_capacity(idx.len() * c * plane);
    let mut y = Vec::with_capacity(idx.len() * DOF);
    let mut augment = augment;
    for &i in idx {
        let start = x.len();
        x.extend_from_slice(&set.planes[i]);
        let img = &mut x[start..];
        if let Some((a, rng)) = augment.as_mut() {
            a.apply(img, plane, *rng);
        }
        norm.apply(img, plane);
        y.extend_from_slice(&set.targets[i]);
    }
    let dtype = model.dtype();
    let x = Tensor::from_vec(x, (idx.len(), c, s, s), &Device::Cpu)?.to_dtype(dtype)?;
    let y = Tensor::from_vec(y, (idx.len(), DOF), &Device::Cpu)?.to_dtype(dtype)?;
    Ok((x, y))
}

/// MSE on standardised targets over a prepared set, inference mode.
pub(crate) fn evaluate<M: Trainable>(
    model: &M,
    set: &Prepared,
    batch: usize,
) -> Result<f64, ArgnError> {
    let idx: Vec<usize> = (0..set.planes.len()).collect();
    let mut sum = 0.0;
    for chunk in idx.chunks(batch) {
        let (x, y) = batch_tensors(model, set, chunk, None)?;
        let out = model.infer(&x)?;
        sum += (out - y)?
            .sqr()?
            .sum_all()?
            .to_dtype(DType::F64)?
            .to_scalar::<f64>()?;
    }
    Ok(sum / (idx.len() * DOF) as f64)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::argn::Preset;
    use crate::types::JointTarget;
    use image::RgbImage;

    /// Images whose label is their mean brightness: quick to learn a bit of.
    fn samples(n: usize) -> Vec<Sample> {
        (0..n)
            .map(|i| {
                let v = (i * 37 % 200) as u8 + 20;
                Sample {
                    image: RgbImage::from_pixel(40, 40, image::Rgb([v, v / 2, 255 - v])),
                    mask: None,
                    geometry: None,
                    target: JointTarget([v as f64 / 100.0; DOF]),
                }
            })
            .collect()
    }

    fn small_cfg() -> ArgnConfig {
        let mut cfg = ArgnConfig::preset(Preset::Tiny);
        cfg.input_size = 32;
        cfg
    }

    #[test]
    fn schedule_warms_up_then_decays() {
        let tc = TrainConfig::default();
        let lr: Vec<f64> = (0..100).map(|s| learning_rate(&tc, s, 10, 100)).collect();
        assert!(lr[0] < lr[5] && lr[5] < lr[9]);
        assert!((lr[9] - tc.learning_rate).abs() < 1e-12);
        assert!(lr[10] > lr[50] && lr[50] > lr[99]);
        assert!(lr[99] >= tc.learning_rate * tc.min_lr_fraction);
    }

    #[test]
    fn training_is_deterministic_and_writes_csv() {
        let dir = tempfile::tempdir().unwrap();
        let data = samples(10);
        let run = |csv: Option<PathBuf>| {
            let tc = TrainConfig {
                epochs: 2,
                batch_size: 4,
                progress: false,
                csv,
                ..Default::default()
            };
            train(&small_cfg(), &tc, &data).unwrap()
        };
        let csv = dir.path().join("epochs.csv");
        let (a, ra) = run(Some(csv.clone()));
        let (b, rb) = run(None);
        assert_eq!(ra.history.len(), 2);
        assert_eq!(ra.val_samples, 2);
        for (ha, hb) in ra.history.iter().zip(&rb.history) {
            assert_eq!((ha.train_loss, ha.val_mse), (hb.train_loss, hb.val_mse));
        }
        let img = &data[0].image;
        assert_eq!(
            a.predict(img).unwrap().joints,
            b.predict(img).unwrap().joints
        );
        let text = std::fs::read_to_string(&csv).unwrap();
        let lines: Vec<_> = text.lines().collect();
        assert_eq!(lines[0], "epoch,train_loss,val_mse,learning_rate,seconds");
        assert_eq!(lines.len(), 3);
        assert!(lines[1].starts_with("1,"));
    }

    #[test]
    fn training_from_weights_starts_from_them() {
        let data = samples(10);
        let tc = TrainConfig {
            epochs: 2,
            batch_size: 4,
            progress: false,
            ..Default::default()
        };
        let (init, _) = train(&small_cfg(), &tc, &data).unwrap();
        // No step moves an f32 weight by a learning rate of 1e-30 (nor the decoupled decay):
        // the trained network's parameters are the initial ones, not a fresh initialisation's.
        let frozen = TrainConfig {
            learning_rate: 1e-30,
            val_fraction: 0.0,
            seed: 9,
            ..tc.clone()
        };
        let values = |a: &Argn| -> Vec<Vec<f32>> {
            a.trainable_vars()
                .iter()
                .map(|v| v.flatten_all().unwrap().to_vec1::<f32>().unwrap())
                .collect()
        };
        let (from, _) = train_from(&init, &frozen, &data).unwrap();
        assert_eq!(values(&from), values(&init));
        assert_eq!(
            from.normalization().pixel_mean,
            init.normalization().pixel_mean
        );
        let (fresh, _) = train(&small_cfg(), &frozen, &data).unwrap();
        assert_ne!(values(&fresh), values(&init));
    }

    #[test]
    fn ridge_solves_the_shrunk_normal_equations() {
        // A noisy linear problem: 12 samples, 3 features plus the bias column, 2 targets.
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (m, k) = (12, 4);
        let p = DMatrix::from_fn(m, k, |_, c| {
            if c == k - 1 {
                1.0
            } else {
                rand::Rng::gen_range(&mut rng, -1.0..1.0)
            }
        });
        let y = DMatrix::from_fn(m, 2, |r, c| {
            p[(r, 0)] * (1.0 + c as f64) - 0.5 * p[(r, 1)]
                + 0.3
                + rand::Rng::gen_range(&mut rng, -0.1..0.1)
        });
        // A strength per feature column (the bias is not shrunk).
        let lambdas = [0.01, 0.05, 0.01];
        let w = ridge_per_column(&p, &y, &lambdas).unwrap();
        // The gradient of |p w - y|² + s Σ λ_d |w_d|² (bias excluded) vanishes at the solution.
        let scale = (p.transpose() * &p).trace() / k as f64;
        let mut grad = p.transpose() * (&p * &w - &y);
        for d in 0..k - 1 {
            for c in 0..2 {
                grad[(d, c)] += lambdas[d] * scale * w[(d, c)];
            }
        }
        assert!(grad.norm() < 1e-9, "{grad}");
        // Near the true weights (1 and 2 on x, -0.5 on y, bias 0.3).
        assert!(
            (w[(0, 0)] - 1.0).abs() < 0.15 && (w[(0, 1)] - 2.0).abs() < 0.15,
            "{w}"
        );
        assert!((w[(3, 0)] - 0.3).abs() < 0.1, "{w}");
        assert!(mean(&column_mse(&p, &w, &y)) < 0.01);
    }

    #[test]
    fn keypoint_readout_refit_is_scored_on_the_validation_split() {
        let mut cfg = small_cfg();
        cfg.head = crate::argn::Head::Keypoints;
        let tc = TrainConfig {
            epochs: 3,
            batch_size: 4,
            progress: false,
            ..Default::default()
        };
        let (argn, report) = train(&cfg, &tc, &samples(16)).unwrap();
        let fit = report.readout.clone().expect("a linear readout to refit");
        let before = fit.val_mse_before.expect("ARGN was trained");
        assert!(fit.val_mse < before, "{fit:?}");
        assert_eq!(report.best_val_mse, Some(fit.val_mse));
        assert_ne!(
            fit.inputs,
            ReadoutInputs::Target,
            "ARGN never reads only the mask"
        );
        assert_eq!(fit.samples, 16);
        assert!(argn
            .predict(&samples(1)[0].image)
            .unwrap()
            .joints
            .is_finite());
        // The spatial head has no linear readout to refit.
        let (_, spatial) = train(&small_cfg(), &tc, &samples(16)).unwrap();
        assert!(spatial.readout.is_none());
    }

    /// Samples whose label is where a square mask is; the image says nothing (one colour).
    fn square_mask_samples(n: usize) -> Vec<Sample> {
        (0..n)
            .map(|i| {
                let (x0, y0) = (2 + (i * 7) % 24, 3 + (i * 5) % 22);
                let mask = image::GrayImage::from_fn(40, 40, |x, y| {
                    let inside = (x0..x0 + 10).contains(&(x as usize))
                        && (y0..y0 + 10).contains(&(y as usize));
                    image::Luma([if inside { 255 } else { 0 }])
                });
                let (cx, cy) = (x0 as f64 + 4.5, y0 as f64 + 4.5);
                Sample {
                    image: RgbImage::from_pixel(40, 40, image::Rgb([90, 120, 150])),
                    mask: Some(mask),
                    geometry: None,
                    target: JointTarget([cx / 40.0, cy / 40.0, 0.3, cx * cy / 1600.0, 0.1, 0.2]),
                }
            })
            .collect()
    }

    #[test]
    fn a_readout_told_to_leave_gss_out_reads_the_networks_features_only() {
        let data = square_mask_samples(20);
        let mut cfg = small_cfg();
        cfg.head = crate::argn::Head::Keypoints;
        cfg.target_channel = true;
        let tc = |gss_in_readout: bool| TrainConfig {
            epochs: 2,
            batch_size: 4,
            progress: false,
            gss_in_readout,
            ..Default::default()
        };
        let shares = |fit: &ReadoutFit| -> Vec<f64> {
            fit.per_output
                .iter()
                .map(|o| o.network_share.unwrap())
                .collect()
        };
        let (_, alone) = train(&cfg, &tc(false), &data).unwrap();
        let fit = alone.readout.expect("kept, better or not");
        assert!(!fit.gss_in_readout);
        assert!(shares(&fit).iter().all(|&s| s == 1.0), "{:?}", shares(&fit));
        // Beside the mask's features, the network's lose the labels that are where the mask is.
        let (_, beside) = train(&cfg, &tc(true), &data).unwrap();
        let fit = beside.readout.expect("a refit");
        assert!(fit.gss_in_readout);
        assert!(shares(&fit).iter().any(|&s| s < 0.5), "{:?}", shares(&fit));
    }

    #[test]
    fn mask_poly_fits_only_the_mask_and_trains_no_epoch() {
        let data = square_mask_samples(20);
        let mut cfg = small_cfg();
        cfg.head = crate::argn::Head::Keypoints;
        cfg.target_channel = true;
        let tc = TrainConfig {
            epochs: 5,
            batch_size: 4,
            progress: false,
            readout: ReadoutMode::MaskPoly,
            ..Default::default()
        };
        let (argn, report) = train(&cfg, &tc, &data).unwrap();
        assert!(report.history.is_empty(), "no gradient training");
        let fit = report.readout.expect("the baseline is its readout");
        assert_eq!(
            (fit.inputs, fit.val_mse_before),
            (ReadoutInputs::Target, None)
        );
        // A cubic in the centroid fits these labels closely (predicting the mean scores 1).
        assert!(fit.val_mse < 0.02, "{fit:?}");
        let p = argn
            .predict_with(&data[3].image, data[3].mask.as_ref(), Default::default())
            .unwrap();
        // The same prediction from the image resized beforehand (the pipeline resizes it
        // beside GSS); a resize to another size is refused, naming both.
        let s = argn.config().input_size as u32;
        let resized = crate::argn::ResizedImage::new(&data[3].image, s).unwrap();
        let q = argn
            .predict_resized(&resized, data[3].mask.as_ref(), Default::default())
            .unwrap();
        assert_eq!(p.joints, q.joints);
        let other = crate::argn::ResizedImage::new(&data[3].image, s / 2).unwrap();
        let e = argn
            .predict_resized(&other, data[3].mask.as_ref(), Default::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains(&format!("resized to {0}×{0}", s / 2)), "{e}");
        // Within a sixth of the labels' spread (each output picks its own ridge strength on
        // 4 validation samples, and may shrink a little more than the best would).
        for (a, b) in p.joints.0.iter().zip(data[3].target.0) {
            assert!(
                (a - b).abs() < 0.04,
                "{:?} vs {:?}",
                p.joints,
                data[3].target
            );
        }
        // Without the mask channel there is nothing to fit.
        let mut plain = small_cfg();
        plain.head = crate::argn::Head::Keypoints;
        let err = train(&plain, &tc, &samples(8)).err().unwrap().to_string();
        assert!(err.contains("readout"), "{err}");
    }

    #[test]
    fn bad_training_input_is_rejected_with_a_reason() {
        let cfg = small_cfg();
        let tc = TrainConfig {
            progress: false,
            ..Default::default()
        };
        let err = train(&cfg, &tc, &samples(2)).err().unwrap().to_string();
        assert!(err.contains("at least 3"), "{err}");
        let mut data = samples(5);
        data[3].target.0[2] = f64::NAN;
        let err = train(&cfg, &tc, &data).err().unwrap().to_string();
        assert!(err.contains("sample 3"), "{err}");
        let tc1 = TrainConfig {
            batch_size: 1,
            ..tc.clone()
        };
        let err = train(&cfg, &tc1, &samples(5)).err().unwrap().to_string();
        assert!(err.contains("batch_size"), "{err}");
        let mut shifted = tc.clone();
        shifted.augment.view_shift_px = f32::INFINITY;
        let err = train(&cfg, &shifted, &samples(5))
            .err()
            .unwrap()
            .to_string();
        assert!(err.contains("augment.view_shift_px"), "{err}");
        let mut masked = cfg.clone();
        masked.target_channel = true;
        let err = train(&masked, &tc, &samples(5)).err().unwrap().to_string();
        assert!(err.contains("no mask"), "{err}");
    }
}
