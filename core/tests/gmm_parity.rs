//! Parity with scikit-learn's `GaussianMixture` and numpy's Mahalanobis distances, on fixtures
//! written by `tests/fixtures/gmm/make_fixtures.py` (run by hand, outputs committed).

use rgmp::gmm::{Data, Dims, FitParams, Gmm, Init, RefineMode, Refiner};
use serde_json::Value;
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/gmm")
        .join(name)
}

fn load(name: &str) -> Value {
    let text = std::fs::read_to_string(fixture(name)).unwrap();
    serde_json::from_str(&text).unwrap()
}

fn f64s(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn rows(v: &Value) -> Vec<Vec<f64>> {
    v.as_array().unwrap().iter().map(f64s).collect()
}

fn usizes(v: &Value) -> Vec<usize> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as usize)
        .collect()
}

/// Largest |a − b| relative to the largest |b| of the block (at least 1e-300).
fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    assert_eq!(a.len(), b.len());
    let scale = b.iter().fold(1e-300f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs() / scale)
        .fold(0.0, f64::max)
}

/// Fit from the fixture's start and compare every output with scikit-learn's.
fn check_case(name: &str, data: &Data, init: Init, case: &Value) {
    let exp = &case["expected"];
    let params = FitParams::new(case["k"].as_u64().unwrap() as usize)
        .with_reg_covar(case["reg_covar"].as_f64().unwrap())
        .with_tol(case["tol"].as_f64().unwrap())
        .with_max_iter(case["max_iter"].as_u64().unwrap() as usize)
        .with_init(init);
    let gmm = Gmm::fit(data, &params).unwrap();
    let info = gmm.fit_info().unwrap();
    assert_eq!(
        info.n_iter as u64,
        exp["n_iter"].as_u64().unwrap(),
        "{name}: n_iter"
    );
    assert_eq!(
        info.converged,
        exp["converged"].as_bool().unwrap(),
        "{name}: converged"
    );

    let lb = exp["lower_bound"].as_f64().unwrap();
    let d_lb = (info.lower_bound - lb).abs() / lb.abs();
    assert!(
        d_lb <= 1e-6,
        "{name}: lower bound {} vs {lb}",
        info.lower_bound
    );

    let mut worst = 0.0f64;
    let mut check = |what: &str, a: &[f64], b: &[f64]| {
        let e = rel_err(a, b);
        worst = worst.max(e);
        assert!(e <= 1e-5, "{name}: {what} differs by {e:e} (relative)");
    };
    check("weights", gmm.weights(), &f64s(&exp["weights"]));
    let d = gmm.dim();
    for c in 0..gmm.k() {
        check("mean", gmm.mean(c), &f64s(&exp["means"][c]));
        let cov: Vec<f64> = rows(&exp["covariances"][c]).concat();
        check("covariance", gmm.covariance(c), &cov);
        let pc: Vec<f64> = rows(&exp["precisions_cholesky"][c]).concat();
        assert_eq!(pc.len(), d * d);
        check("precision cholesky", gmm.precision_cholesky(c), &pc);
    }
    let n_head = data.n_samples().min(50);
    let head = Data::from_row_major(d, data.as_slice()[..n_head * d].to_vec()).unwrap();
    check(
        "score_samples",
        &gmm.score_samples(&head).unwrap(),
        &f64s(&exp["score_samples_head"]),
    );
    let score = exp["score"].as_f64().unwrap();
    assert!((gmm.score(data).unwrap() - score).abs() <= 1e-9 * score.abs().max(1.0));
    let bic = exp["bic"].as_f64().unwrap();
    assert!(
        (gmm.bic(data).unwrap() - bic).abs() <= 1e-6 * bic.abs().max(1.0),
        "{name}: bic"
    );
    let aic = exp["aic"].as_f64().unwrap();
    assert!(
        (gmm.aic(data).unwrap() - aic).abs() <= 1e-6 * aic.abs().max(1.0),
        "{name}: aic"
    );
    assert_eq!(
        gmm.predict(data).unwrap(),
        usizes(&exp["predict"]),
        "{name}: predict"
    );
    eprintln!("{name}: lower bound Δ {d_lb:.1e}, worst parameter Δ {worst:.1e} (relative)");
}

#[test]
fn em_matches_sklearn_from_the_same_responsibilities() {
    let fx = load("parity.json");
    let cases = fx["cases"].as_array().unwrap();
    assert!(cases.len() >= 4);
    for case in cases {
        let name = case["name"].as_str().unwrap();
        let data = Data::from_rows(&rows(&case["x"])).unwrap();
        let resp = rows(&case["resp_init"]);
        check_case(name, &data, Init::Responsibilities(resp), case);
    }
}

#[test]
fn em_matches_sklearn_on_5000x6_from_labels() {
    let fx = load("parity.json");
    let case = &fx["large"];
    let text = std::fs::read_to_string(fixture(case["csv"].as_str().unwrap())).unwrap();
    let rows: Vec<Vec<f64>> = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').map(|v| v.parse().unwrap()).collect())
        .collect();
    assert_eq!(rows.len(), 5000);
    let data = Data::from_rows(&rows).unwrap();
    let labels = usizes(&case["labels_init"]);
    check_case("large_5000x6", &data, Init::Labels(labels), case);
}

#[test]
fn snap_picks_numpys_mahalanobis_argmin_on_1000_queries() {
    let fx = load("snap_queries.json");
    let gmm = Gmm::new(
        &f64s(&fx["weights"]),
        &rows(&fx["means"]),
        &fx["covariances"]
            .as_array()
            .unwrap()
            .iter()
            .map(rows)
            .collect::<Vec<_>>(),
    )
    .unwrap();
    let queries = rows(&fx["queries"]);
    assert_eq!(queries.len(), 1000);
    for key in ["all", "subset"] {
        let dims = usizes(&fx[key]["dims"]);
        let refiner = Refiner::new(&gmm, &Dims::Subset(dims.clone())).unwrap();
        let argmin = usizes(&fx[key]["argmin"]);
        let dists = rows(&fx[key]["distances"]);
        for (i, q) in queries.iter().enumerate() {
            let r = refiner.refine(q, RefineMode::Snap).unwrap();
            assert_eq!(r.component, argmin[i], "{key}: query {i}");
            let e = rel_err(&r.distances, &dists[i]);
            assert!(e <= 1e-8, "{key}: query {i} distances differ by {e:e}");
            for (&j, m) in dims
                .iter()
                .zip(dims.iter().map(|&j| gmm.mean(r.component)[j]))
            {
                assert_eq!(r.refined[j], m);
            }
        }
    }
}
