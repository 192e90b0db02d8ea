//! `rgmp gmm fit|score|snap`: fit a mixture to joint data in a CSV file, score samples under a
//! saved model, and refine samples by Mahalanobis distance.
//!
//! CSV: one sample per line, comma-separated numbers, an optional header line first.

use anyhow::{bail, Context, Result};
use rgmp::gmm::{Data, Dims, FitParams, Gmm, RefineMode, Refiner};
use serde_json::json;
use std::path::{Path, PathBuf};

#[derive(clap::Args, Debug)]
pub struct Args {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(clap::Subcommand, Debug)]
pub enum Command {
    /// Fit a Gaussian mixture (EM, full covariances) to the samples of a CSV file.
    Fit(FitArgs),
    /// Mean log-likelihood per sample of a CSV file under a saved model.
    Score(ScoreArgs),
    /// Refine every sample of a CSV file by the nearest component (Mahalanobis distance).
    Snap(SnapArgs),
}

#[derive(clap::Args, Debug)]
pub struct FitArgs {
    /// Samples: one per line, comma-separated, optional header line.
    #[arg(long, value_name = "FILE")]
    pub csv: PathBuf,
    /// Number of components.
    #[arg(long)]
    pub k: usize,
    /// Seed of the k-means initialisation.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Added to every covariance's diagonal.
    #[arg(long, default_value_t = 1e-6)]
    pub reg_covar: f64,
    /// Initialisations; the best lower bound is kept.
    #[arg(long, default_value_t = 1)]
    pub n_init: usize,
    /// Where to write the model (JSON).
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
}

#[derive(clap::Args, Debug)]
pub struct ScoreArgs {
    /// Model written by `rgmp gmm fit`.
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Samples to score.
    #[arg(long, value_name = "FILE")]
    pub csv: PathBuf,
    /// Print `{"mean_log_likelihood": x, "n": n}`.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::Args, Debug)]
pub struct SnapArgs {
    /// Model written by `rgmp gmm fit`.
    #[arg(long, value_name = "FILE")]
    pub model: PathBuf,
    /// Samples to refine.
    #[arg(long, value_name = "FILE")]
    pub csv: PathBuf,
    /// snap: the nearest mean; project: onto the 95 % ellipsoid when outside; none: unchanged.
    #[arg(long, value_enum, default_value_t = Mode::Snap)]
    pub mode: Mode,
    /// Print `{"components": [..], "distances": [[..]], "refined": [[..]]}`.
    #[arg(long)]
    pub json: bool,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum Mode {
    Snap,
    Project,
    None,
}

impl From<Mode> for RefineMode {
    fn from(m: Mode) -> Self {
        match m {
            Mode::Snap => RefineMode::Snap,
            Mode::Project => RefineMode::PROJECT,
            Mode::None => RefineMode::None,
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    match args.command {
        Command::Fit(a) => fit(a),
        Command::Score(a) => score(a),
        Command::Snap(a) => snap(a),
    }
}

fn fit(a: FitArgs) -> Result<()> {
    let data = read_csv(&a.csv)?;
    let params = FitParams::new(a.k)
        .with_seed(a.seed)
        .with_reg_covar(a.reg_covar)
        .with_n_init(a.n_init);
    let gmm = Gmm::fit(&data, &params)
        .with_context(|| format!("fitting a GMM to {}", a.csv.display()))?;
    std::fs::write(&a.out, gmm.to_json())
        .with_context(|| format!("writing {}", a.out.display()))?;
    let info = gmm.fit_info().expect("a fitted model has a fit summary");
    println!(
        "fitted k={} to {} samples of dimension {} from {}: {} after {} iterations, \
         lower bound {:.6}, BIC {:.3}, AIC {:.3}",
        gmm.k(),
        data.n_samples(),
        data.dim(),
        a.csv.display(),
        if info.converged {
            "converged"
        } else {
            "NOT converged"
        },
        info.n_iter,
        info.lower_bound,
        gmm.bic(&data)?,
        gmm.aic(&data)?,
    );
    println!("component  weight  eff.samples  condition  reg.share  reg.dominated");
    for (c, d) in gmm.diagnostics()?.iter().enumerate() {
        println!(
            "{c:>9}  {:>6.3}  {:>11.2}  {:>9.3e}  {:>9.3}  {}",
            d.weight,
            d.effective_samples.unwrap_or(f64::NAN),
            d.condition_number,
            d.regularisation_share.unwrap_or(f64::NAN),
            if d.regularisation_dominated == Some(true) {
                "yes"
            } else {
                "no"
            },
        );
    }
    println!("wrote {}", a.out.display());
    Ok(())
}

fn score(a: ScoreArgs) -> Result<()> {
    let gmm = load_model(&a.model)?;
    let data = read_csv(&a.csv)?;
    let mean = gmm
        .score(&data)
        .with_context(|| format!("scoring {} under {}", a.csv.display(), a.model.display()))?;
    if a.json {
        println!(
            "{}",
            json!({"mean_log_likelihood": mean, "n": data.n_samples()})
        );
    } else {
        println!(
            "mean log-likelihood {mean:.6} per sample over {} samples",
            data.n_samples()
        );
    }
    Ok(())
}

fn snap(a: SnapArgs) -> Result<()> {
    let gmm = load_model(&a.model)?;
    let data = read_csv(&a.csv)?;
    let context = || format!("refining {} with {}", a.csv.display(), a.model.display());
    let refiner = Refiner::new(&gmm, &Dims::All).with_context(context)?;
    let mode = RefineMode::from(a.mode);
    let results = data
        .rows()
        .map(|row| refiner.refine(row, mode))
        .collect::<Result<Vec<_>, _>>()
        .with_context(context)?;
    if a.json {
        let components: Vec<usize> = results.iter().map(|r| r.component).collect();
        let distances: Vec<&[f64]> = results.iter().map(|r| r.distances.as_slice()).collect();
        let refined: Vec<&[f64]> = results.iter().map(|r| r.refined.as_slice()).collect();
        println!(
            "{}",
            json!({"components": components, "distances": distances, "refined": refined})
        );
    } else {
        for (i, r) in results.iter().enumerate() {
            let refined: Vec<String> = r.refined.iter().map(|v| format!("{v:.6}")).collect();
            println!(
                "sample {i}: component {} at distance {:.4} ({mode}) -> [{}]",
                r.component,
                r.distances[r.component],
                refined.join(", ")
            );
        }
    }
    Ok(())
}

fn load_model(path: &Path) -> Result<Gmm> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading model {}", path.display()))?;
    Gmm::from_json(&text).with_context(|| format!("loading model {}", path.display()))
}

/// Parse a CSV of samples. The first line is a header if any of its fields is not a number.
fn read_csv(path: &Path) -> Result<Data> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    parse_csv(&text).with_context(|| format!("reading samples from {}", path.display()))
}

fn parse_csv(text: &str) -> Result<Data> {
    let mut values = Vec::new();
    let mut dim = None;
    for (i, line) in text.lines().enumerate() {
        let line_no = i + 1;
        let line = line.trim();
        if line.is_empty() {
            continue;
        }
        let fields: Vec<&str> = line.split(',').map(str::trim).collect();
        let parsed: Vec<Option<f64>> = fields.iter().map(|f| f.parse::<f64>().ok()).collect();
        if line_no == 1 && parsed.iter().any(Option::is_none) {
            continue; // header
        }
        let d = *dim.get_or_insert(fields.len());
        if fields.len() != d {
            bail!(
                "line {line_no}: {} fields, expected {d} like the first row",
                fields.len()
            );
        }
        for (col, (f, v)) in fields.iter().zip(parsed).enumerate() {
            match v {
                Some(v) if v.is_finite() => values.push(v),
                Some(v) => bail!(
                    "line {line_no}, column {}: value {v} is not finite",
                    col + 1
                ),
                None => bail!("line {line_no}, column {}: {f:?} is not a number", col + 1),
            }
        }
    }
    let Some(d) = dim else {
        bail!("no samples");
    };
    Ok(Data::from_row_major(d, values)?)
}

#[cfg(test)]
mod tests {
    use super::parse_csv;

    #[test]
    fn csv_with_and_without_header() {
        let a = parse_csv("q1,q2\n1,2\n3.5, 4\n\n").unwrap();
        assert_eq!((a.n_samples(), a.dim()), (2, 2));
        assert_eq!(a.row(1), &[3.5, 4.0]);
        let b = parse_csv("1,2\n3,4\n").unwrap();
        assert_eq!(b.n_samples(), 2);
    }

    #[test]
    fn csv_errors_name_the_line() {
        let e = format!("{:#}", parse_csv("a,b\n1,2\n3\n").unwrap_err());
        assert!(e.contains("line 3"), "{e}");
        let e = format!("{:#}", parse_csv("1,2\nNaN,2\n").unwrap_err());
        assert!(e.contains("line 2") && e.contains("column 1"), "{e}");
        let e = format!("{:#}", parse_csv("1,2\n1,x\n").unwrap_err());
        assert!(e.contains("line 2") && e.contains("\"x\""), "{e}");
        assert!(parse_csv("h1,h2\n").is_err());
    }
}
