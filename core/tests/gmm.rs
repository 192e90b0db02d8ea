//! Behaviour of `rgmp::gmm` beyond scikit-learn parity: refinement modes, subsets of
//! dimensions, persistence, diagnostics, model selection and every bad input.

use rgmp::gmm::{
    chi2_quantile, Data, Dims, FitParams, Gmm, GmmError, Init, ProjectRadius, RefineMode, Refiner,
};
use rgmp::JointTarget;

/// A deterministic pseudo-random stream in [0, 1) (tests must not depend on rand's API).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Approximately standard normal (sum of 12 uniforms − 6).
    fn normal(&mut self) -> f64 {
        (0..12).map(|_| self.next()).sum::<f64>() - 6.0
    }
}

/// `n_per` samples around each centre with the given spread; returns the data and true labels.
fn clusters(centres: &[Vec<f64>], spread: f64, n_per: usize, seed: u64) -> (Data, Vec<usize>) {
    let mut rng = Lcg(seed);
    let mut rows = Vec::new();
    let mut labels = Vec::new();
    for i in 0..n_per {
        for (c, mu) in centres.iter().enumerate() {
            let _ = i;
            rows.push(
                mu.iter()
                    .map(|m| m + spread * rng.normal())
                    .collect::<Vec<_>>(),
            );
            labels.push(c);
        }
    }
    (Data::from_rows(&rows).unwrap(), labels)
}

fn well_separated() -> (Data, Vec<usize>) {
    clusters(
        &[
            vec![0.0, 0.0, 0.0],
            vec![8.0, 0.0, 1.0],
            vec![0.0, 9.0, -2.0],
        ],
        0.5,
        60,
        1,
    )
}

/// Two 3-D components with correlated covariances.
fn two_component_model() -> Gmm {
    Gmm::new(
        &[0.3, 0.7],
        &[vec![0.0, 0.0, 0.0], vec![5.0, 5.0, 5.0]],
        &[
            vec![
                vec![4.0, 1.0, 0.5],
                vec![1.0, 2.0, 0.3],
                vec![0.5, 0.3, 1.0],
            ],
            vec![
                vec![1.0, 0.2, 0.0],
                vec![0.2, 1.0, 0.1],
                vec![0.0, 0.1, 0.5],
            ],
        ],
    )
    .unwrap()
}

#[test]
fn kmeans_init_recovers_well_separated_clusters_and_is_seeded() {
    let (data, truth) = well_separated();
    for init in [Init::KMeans, Init::KMeansPlusPlus] {
        let params = FitParams::new(3).with_seed(11).with_init(init.clone());
        let gmm = Gmm::fit(&data, &params).unwrap();
        assert!(gmm.fit_info().unwrap().converged, "{init:?}");
        let pred = gmm.predict(&data).unwrap();
        // The labelling is a permutation of the truth.
        let mut map = [usize::MAX; 3];
        for (p, t) in pred.iter().zip(&truth) {
            if map[*t] == usize::MAX {
                map[*t] = *p;
            }
            assert_eq!(map[*t], *p, "{init:?}: cluster {t} split");
        }
        assert_eq!(
            Gmm::fit(&data, &params).unwrap(),
            gmm,
            "same seed, same model"
        );
    }
}

#[test]
fn n_init_keeps_the_best_lower_bound() {
    let (data, _) = clusters(
        &[
            vec![0.0, 0.0],
            vec![1.5, 0.0],
            vec![0.0, 1.5],
            vec![1.5, 1.5],
        ],
        0.6,
        30,
        3,
    );
    let one = Gmm::fit(&data, &FitParams::new(4).with_seed(5)).unwrap();
    let five = Gmm::fit(&data, &FitParams::new(4).with_seed(5).with_n_init(5)).unwrap();
    // The first of the five initialisations is the single run's.
    assert!(five.fit_info().unwrap().lower_bound >= one.fit_info().unwrap().lower_bound);
}

#[test]
fn max_iter_and_tol_zero_run_every_iteration() {
    let (data, _) = well_separated();
    let gmm = Gmm::fit(&data, &FitParams::new(3).with_tol(0.0).with_max_iter(7)).unwrap();
    let info = gmm.fit_info().unwrap();
    assert_eq!((info.n_iter, info.converged), (7, false));
}

#[test]
fn bic_and_aic_prefer_the_true_k_on_well_separated_data() {
    let (data, _) = well_separated();
    let fit = |k| Gmm::fit(&data, &FitParams::new(k).with_seed(2)).unwrap();
    let (g1, g3) = (fit(1), fit(3));
    assert!(g3.bic(&data).unwrap() < g1.bic(&data).unwrap());
    assert!(g3.aic(&data).unwrap() < g1.aic(&data).unwrap());
    assert_eq!(g3.n_parameters(), 3 * 6 + 3 * 3 + 2);
    // Scores: mean of score_samples; predict_proba rows sum to 1.
    let s = g3.score_samples(&data).unwrap();
    let mean = s.iter().sum::<f64>() / s.len() as f64;
    assert!((g3.score(&data).unwrap() - mean).abs() < 1e-12);
    for row in g3.predict_proba(&data).unwrap() {
        assert!((row.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }
}

#[test]
fn sample_reproduces_weights_means_and_covariances() {
    let gmm = two_component_model();
    let (data, labels) = gmm.sample(20_000, 9).unwrap();
    assert_eq!(data.n_samples(), 20_000);
    assert_eq!(
        gmm.sample(50, 9).unwrap().0.row(3),
        gmm.sample(50, 9).unwrap().0.row(3)
    );
    for c in 0..2 {
        let rows: Vec<&[f64]> = data
            .rows()
            .zip(&labels)
            .filter(|(_, l)| **l == c)
            .map(|(r, _)| r)
            .collect();
        let w = rows.len() as f64 / 20_000.0;
        assert!((w - gmm.weights()[c]).abs() < 0.02, "weight {c}: {w}");
        let n = rows.len() as f64;
        let mean: Vec<f64> = (0..3)
            .map(|j| rows.iter().map(|r| r[j]).sum::<f64>() / n)
            .collect();
        // Within 5 standard errors of the true moments.
        let s = |j: usize, l: usize| gmm.covariance(c)[j * 3 + l];
        for j in 0..3 {
            let se = (s(j, j) / n).sqrt();
            assert!((mean[j] - gmm.mean(c)[j]).abs() < 5.0 * se, "mean {c}/{j}");
            for l in 0..3 {
                let cov = rows
                    .iter()
                    .map(|r| (r[j] - mean[j]) * (r[l] - mean[l]))
                    .sum::<f64>()
                    / n;
                let se = ((s(j, j) * s(l, l) + s(j, l) * s(j, l)) / n).sqrt();
                assert!((cov - s(j, l)).abs() < 5.0 * se, "cov {c}/{j}{l}: {cov}");
            }
        }
    }
}

#[test]
fn snap_takes_the_nearest_mean_and_none_keeps_a_in() {
    let gmm = two_component_model();
    let a = [4.0, 4.5, 5.5];
    let r = gmm.snap(&a).unwrap();
    assert_eq!(r.component, 1);
    assert_eq!(r.refined, gmm.mean(1).to_vec());
    assert!(r.moved);
    assert_eq!(r.distances.len(), 2);
    let n = gmm.refine(&a, RefineMode::None).unwrap();
    assert_eq!((n.refined.as_slice(), n.moved), (&a[..], false));
    assert_eq!(n.distances, r.distances);
}

#[test]
fn project_keeps_points_inside_and_moves_outside_points_onto_the_radius() {
    let gmm = two_component_model();
    let refiner = Refiner::new(&gmm, &Dims::All).unwrap();
    let radius = chi2_quantile(0.95, 3).unwrap().sqrt();
    // Inside: within the 95 % ellipsoid of component 1.
    let inside = [5.5, 4.6, 5.2];
    let r = refiner.refine(&inside, RefineMode::PROJECT).unwrap();
    assert!(r.distances[r.component] < radius);
    assert_eq!((r.refined.as_slice(), r.moved), (&inside[..], false));
    assert_eq!(r.radius, Some(radius));
    // Outside: projected onto the boundary, along the line to the mean.
    let outside = [9.0, 2.0, 7.0];
    let r = refiner.refine(&outside, RefineMode::PROJECT).unwrap();
    let c = r.component;
    assert!(r.distances[c] > radius && r.moved);
    let after = refiner.distances(&r.refined).unwrap()[c];
    assert!(
        (after - radius).abs() < 1e-12 * radius,
        "{after} vs {radius}"
    );
    let mu = gmm.mean(c);
    let t = (r.refined[0] - mu[0]) / (outside[0] - mu[0]);
    assert!(t > 0.0 && t < 1.0);
    for j in 0..3 {
        assert!((r.refined[j] - mu[j] - t * (outside[j] - mu[j])).abs() < 1e-12);
    }
    // A fixed radius.
    let r = refiner
        .refine(&outside, RefineMode::Project(ProjectRadius::Distance(1.0)))
        .unwrap();
    assert!((refiner.distances(&r.refined).unwrap()[c] - 1.0).abs() < 1e-12);
}

#[test]
fn subset_distance_uses_the_marginal_covariance() {
    let gmm = two_component_model();
    // Σ₀ on dims {0, 2}: [[4, .5], [.5, 1]], inverse = [[1, -.5], [-.5, 4]] / 3.75.
    let a = [1.0f64, 100.0, -2.0];
    let (x, z) = (a[0], a[2]);
    let expected = ((x * x - x * z + 4.0 * z * z) / 3.75).sqrt();
    for dims in [vec![0, 2], vec![2, 0]] {
        let refiner = Refiner::new(&gmm, &Dims::Subset(dims.clone())).unwrap();
        let d = refiner.distances(&a).unwrap();
        assert!(
            (d[0] - expected).abs() < 1e-12,
            "{dims:?}: {} vs {expected}",
            d[0]
        );
        // Snap changes only the subset; dimension 1 passes through.
        let r = refiner.refine(&a, RefineMode::Snap).unwrap();
        assert_eq!(r.refined[1], 100.0);
        assert_eq!(
            (r.refined[0], r.refined[2]),
            (gmm.mean(r.component)[0], gmm.mean(r.component)[2])
        );
        let p = refiner
            .refine(&[30.0, 100.0, 30.0], RefineMode::PROJECT)
            .unwrap();
        assert_eq!(p.refined[1], 100.0);
        let radius = chi2_quantile(0.95, 2).unwrap().sqrt();
        assert!((refiner.distances(&p.refined).unwrap()[p.component] - radius).abs() < 1e-12);
    }
    // Over all dims, dimension 1 at 100 puts the point far from both.
    assert!(gmm.snap(&a).unwrap().distances[0] > 10.0 * expected);
}

#[test]
fn most_responsible_can_differ_from_mahalanobis_nearest() {
    let gmm = Gmm::new(
        &[0.99, 0.01],
        &[vec![0.0], vec![1.0]],
        &[vec![vec![1.0]], vec![vec![1.0]]],
    )
    .unwrap();
    let r = gmm.snap(&[0.6]).unwrap();
    assert_eq!((r.component, r.most_responsible), (1, 0));
    let data = Data::from_rows(&[[0.6]]).unwrap();
    assert_eq!(gmm.predict(&data).unwrap(), vec![r.most_responsible]);
}

#[test]
fn joint_target_refinement() {
    let (data, _) = clusters(
        &[
            vec![0.1, -0.4, 0.9, 0.0, 1.2, -0.3],
            vec![1.0, 0.4, -0.5, 0.7, 0.2, 0.5],
        ],
        0.05,
        20,
        4,
    );
    let gmm = Gmm::fit(&data, &FitParams::new(2)).unwrap();
    let refiner = Refiner::new(&gmm, &Dims::All).unwrap();
    let a = JointTarget([0.12, -0.38, 0.88, 0.01, 1.19, -0.31]);
    let (star, r) = refiner.refine_joint(&a, RefineMode::Snap).unwrap();
    assert_eq!(star.0.to_vec(), gmm.mean(r.component).to_vec());
    assert!(star.max_abs_diff(&a) < 0.1);
    let not_joint = Refiner::new(&two_component_model(), &Dims::All).unwrap();
    assert!(matches!(
        not_joint.refine_joint(&a, RefineMode::Snap),
        Err(GmmError::DimensionMismatch { .. })
    ));
}

#[test]
fn refine_mode_parses_and_serialises() {
    assert_eq!("snap".parse::<RefineMode>().unwrap(), RefineMode::Snap);
    assert_eq!("none".parse::<RefineMode>().unwrap(), RefineMode::None);
    assert_eq!(
        "project".parse::<RefineMode>().unwrap(),
        RefineMode::PROJECT
    );
    let e = "nearest".parse::<RefineMode>().unwrap_err().to_string();
    assert!(e.contains("mode") && e.contains("nearest"), "{e}");
    let json = serde_json::to_string(&RefineMode::PROJECT).unwrap();
    assert_eq!(
        serde_json::from_str::<RefineMode>(&json).unwrap(),
        RefineMode::PROJECT
    );
}

#[test]
fn chi2_quantiles_match_tables() {
    let table = [
        (0.95, 1, 3.841458820694124),
        (0.95, 2, 5.991464547107979),
        (0.95, 3, 7.814727903251178),
        (0.95, 4, 9.487729036781154),
        (0.95, 5, 11.070497693516351),
        (0.95, 6, 12.591587243743977),
        (0.99, 6, 16.811893829770927),
        (0.5, 2, 1.3862943611198906),
        (0.05, 6, 1.6353828943279067),
    ];
    for (p, dof, q) in table {
        let got = chi2_quantile(p, dof).unwrap();
        assert!(
            (got - q).abs() < 1e-9 * q,
            "chi2({p}, {dof}) = {got}, expected {q}"
        );
    }
    assert!(chi2_quantile(1.0, 3).is_err());
    assert!(chi2_quantile(0.5, 0).is_err());
}

#[test]
fn json_round_trip_is_exact() {
    let (data, _) = well_separated();
    let gmm = Gmm::fit(&data, &FitParams::new(3).with_seed(1)).unwrap();
    let text = gmm.to_json();
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    for field in [
        "version",
        "weights",
        "means",
        "covariances",
        "converged",
        "n_iter",
        "lower_bound",
    ] {
        assert!(!v[field].is_null(), "field {field} missing");
    }
    assert_eq!(v["means"].as_array().unwrap().len(), 3);
    assert_eq!(Gmm::from_json(&text).unwrap(), gmm);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gmm.json");
    gmm.save(&path).unwrap();
    assert_eq!(Gmm::load(&path).unwrap(), gmm);
    // A model built from parameters has no fit summary, and round-trips too.
    let hand = two_component_model();
    assert_eq!(Gmm::from_json(&hand.to_json()).unwrap(), hand);
}

#[test]
fn corrupt_or_foreign_json_is_an_error_naming_the_problem() {
    let gmm = two_component_model();
    let good: serde_json::Value = serde_json::from_str(&gmm.to_json()).unwrap();
    let edit = |f: &dyn Fn(&mut serde_json::Value)| {
        let mut v = good.clone();
        f(&mut v);
        Gmm::from_json(&v.to_string()).unwrap_err()
    };
    let e = edit(&|v| v["version"] = 2.into());
    assert!(
        matches!(
            e,
            GmmError::UnsupportedVersion {
                found: 2,
                supported: 1
            }
        ),
        "{e}"
    );
    let e = edit(&|v| v["format"] = "sklearn-pickle".into()).to_string();
    assert!(e.contains("format"), "{e}");
    let e = edit(&|v| {
        v.as_object_mut().unwrap().remove("weights");
    })
    .to_string();
    assert!(e.contains("weights"), "{e}");
    let e = edit(&|v| v["weights"] = serde_json::json!([0.3, 0.3])).to_string();
    assert!(e.contains("weights"), "{e}");
    let e = edit(&|v| v["means"][1] = serde_json::json!([1.0, 2.0])).to_string();
    assert!(e.contains("means[1]"), "{e}");
    let e = edit(&|v| v["covariances"][1][2][2] = (-1.0).into()).to_string();
    assert!(
        e.contains("covariances[1]") && e.contains("positive definite"),
        "{e}"
    );
    let e = edit(&|v| v["covariances"][0][0][1] = 3.0.into()).to_string();
    assert!(
        e.contains("covariances[0]") && e.contains("symmetric"),
        "{e}"
    );
    let e = edit(&|v| v["n_iter"] = 4.into()).to_string();
    assert!(e.contains("converged"), "{e}");
    assert!(matches!(
        Gmm::from_json("{\"format\": \"rgmp.gmm\", \"vers"),
        Err(GmmError::Json(_))
    ));
    assert!(matches!(Gmm::from_json("[1, 2]"), Err(GmmError::Json(_))));
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("broken.json");
    std::fs::write(&path, "{").unwrap();
    let e = Gmm::load(&path).unwrap_err().to_string();
    assert!(e.contains("broken.json"), "{e}");
    let e = Gmm::load(dir.path().join("absent.json"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("absent.json"), "{e}");
}

#[test]
fn bad_data_is_an_error_naming_the_sample() {
    assert!(matches!(
        Data::from_rows::<Vec<f64>>(&[]),
        Err(GmmError::Empty)
    ));
    let e = Data::from_rows(&[vec![0.0, 1.0], vec![2.0]]).unwrap_err();
    assert!(
        matches!(
            e,
            GmmError::Ragged {
                row: 1,
                expected: 2,
                found: 1
            }
        ),
        "{e}"
    );
    let e = Data::from_rows(&[[0.0, 1.0], [2.0, f64::NAN]]).unwrap_err();
    assert!(
        matches!(e, GmmError::NonFinite { row: 1, dim: 1, .. }),
        "{e}"
    );
    let e = Data::from_rows(&[[f64::INFINITY, 1.0]]).unwrap_err();
    assert!(
        matches!(e, GmmError::NonFinite { row: 0, dim: 0, .. }),
        "{e}"
    );
    assert!(matches!(
        Data::from_rows(&[[0.0f64; 0]]),
        Err(GmmError::ZeroDimension)
    ));
    assert!(matches!(
        Data::from_row_major(3, vec![1.0; 7]),
        Err(GmmError::Ragged { .. })
    ));
}

#[test]
fn bad_fits_are_errors_not_panics() {
    let (data, _) = well_separated();
    let few = Data::from_rows(&[[0.0, 1.0], [1.0, 0.5], [2.0, 2.0]]).unwrap();
    let e = Gmm::fit(&few, &FitParams::new(4)).unwrap_err();
    assert!(
        matches!(e, GmmError::TooFewSamples { n_samples: 3, k: 4 }),
        "{e}"
    );
    let constant = Data::from_rows(&[[0.0, 1.0], [1.0, 1.0], [2.0, 1.0], [3.0, 1.0]]).unwrap();
    let e = Gmm::fit(&constant, &FitParams::new(1)).unwrap_err();
    assert!(matches!(e, GmmError::ZeroVariance { dim: 1, .. }), "{e}");
    // Documented regularised behaviour when asked for.
    let mut p = FitParams::new(1);
    p.allow_zero_variance = true;
    let g = Gmm::fit(&constant, &p).unwrap();
    assert!((g.covariance(0)[3] - 1e-6).abs() < 1e-12);

    let invalid = |p: FitParams, name: &str| {
        let e = Gmm::fit(&data, &p).unwrap_err();
        assert!(
            matches!(&e, GmmError::InvalidParam { name: n, .. } if *n == name),
            "{e}"
        );
    };
    invalid(FitParams::new(0), "k");
    invalid(FitParams::new(2).with_reg_covar(-1.0), "reg_covar");
    invalid(FitParams::new(2).with_tol(f64::NAN), "tol");
    invalid(FitParams::new(2).with_max_iter(0), "max_iter");
    invalid(FitParams::new(2).with_n_init(0), "n_init");

    let n = data.n_samples();
    let bad_resp = |r: Vec<Vec<f64>>| {
        let e = Gmm::fit(
            &data,
            &FitParams::new(2).with_init(Init::Responsibilities(r)),
        )
        .unwrap_err();
        assert!(matches!(e, GmmError::InvalidResponsibilities { .. }), "{e}");
        e.to_string()
    };
    bad_resp(vec![vec![0.5, 0.5]; n - 1]);
    assert!(bad_resp(vec![vec![1.0, 0.0, 0.0]; n]).contains("row 0"));
    let mut r = vec![vec![0.5, 0.5]; n];
    r[7][1] = -0.1;
    assert!(bad_resp(r.clone()).contains("row 7, component 1"));
    r[7][1] = f64::NAN;
    assert!(bad_resp(r).contains("row 7"));
    let e = Gmm::fit(
        &data,
        &FitParams::new(2).with_init(Init::Labels(vec![2; n])),
    )
    .unwrap_err();
    assert!(e.to_string().contains("label 0"), "{e}");

    // Duplicated points without regularisation: singular, reported, not a panic.
    let dup = Data::from_rows(&[[0.0, 0.0], [0.0, 0.0], [1.0, 2.0], [2.0, 4.0]]).unwrap();
    let e = Gmm::fit(&dup, &FitParams::new(1).with_reg_covar(0.0)).unwrap_err();
    assert!(
        matches!(e, GmmError::SingularCovariance { component: 0, .. }),
        "{e}"
    );
}

#[test]
fn dimension_mismatches_are_errors() {
    let gmm = two_component_model();
    let two_d = Data::from_rows(&[[0.0, 1.0]]).unwrap();
    for e in [
        gmm.score_samples(&two_d).unwrap_err(),
        gmm.predict(&two_d).unwrap_err(),
        gmm.bic(&two_d).unwrap_err(),
        gmm.snap(&[1.0, 2.0]).unwrap_err(),
    ] {
        assert!(
            matches!(
                e,
                GmmError::DimensionMismatch {
                    expected: 3,
                    found: 2,
                    ..
                }
            ),
            "{e}"
        );
    }
    let e = gmm.snap(&[1.0, f64::NAN, 0.0]).unwrap_err();
    assert!(matches!(e, GmmError::NonFinite { dim: 1, .. }), "{e}");
    for dims in [vec![], vec![0, 3], vec![1, 1]] {
        let e = Refiner::new(&gmm, &Dims::Subset(dims)).unwrap_err();
        assert!(
            matches!(e, GmmError::InvalidParam { name: "dims", .. }),
            "{e}"
        );
    }
    let r = Refiner::new(&gmm, &Dims::All).unwrap();
    assert!(r
        .refine(
            &[0.0; 3],
            RefineMode::Project(ProjectRadius::Distance(-1.0))
        )
        .is_err());
    assert!(r
        .refine(&[0.0; 3], RefineMode::Project(ProjectRadius::Chi2(1.5)))
        .is_err());
    let e = Gmm::new(&[1.0], &[vec![0.0, 0.0]], &[vec![vec![1.0, 0.0]]]).unwrap_err();
    assert!(e.to_string().contains("covariances[0]"), "{e}");
}

#[test]
fn diagnostics_flag_a_component_fitted_on_near_duplicates() {
    // Component A: 60 well-spread points. Component B: 12 near-duplicates of one point.
    let mut rng = Lcg(8);
    let mut rows: Vec<Vec<f64>> = (0..60)
        .map(|_| (0..4).map(|_| rng.normal()).collect())
        .collect();
    rows.extend((0..12).map(|_| {
        [20.0, 20.0, 20.0, 20.0]
            .iter()
            .map(|v| v + 1e-5 * rng.normal())
            .collect::<Vec<f64>>()
    }));
    let data = Data::from_rows(&rows).unwrap();
    let gmm = Gmm::fit(&data, &FitParams::new(2).with_seed(3)).unwrap();
    let diag = gmm.diagnostics().unwrap();
    let b = (0..2).find(|&c| gmm.mean(c)[0] > 10.0).unwrap();
    let a = 1 - b;
    assert_eq!(diag[b].regularisation_dominated, Some(true));
    assert!(diag[b].regularisation_share.unwrap() > 0.9);
    assert_eq!(diag[a].regularisation_dominated, Some(false));
    assert!(diag[a].regularisation_share.unwrap() < 1e-3);
    assert!((diag[a].effective_samples.unwrap() - 60.0).abs() < 1e-6);
    assert!((diag[b].effective_samples.unwrap() - 12.0).abs() < 1e-6);
    assert!(diag[a].condition_number >= 1.0 && diag[a].condition_number < 10.0);
    assert!(
        (diag[a].condition_number - diag[a].max_eigenvalue / diag[a].min_eigenvalue).abs()
            < 1e-9 * diag[a].condition_number
    );
    // A hand-built model has no fit summary to judge regularisation by.
    let hand = two_component_model().diagnostics().unwrap();
    assert_eq!(hand[0].regularisation_dominated, None);
    assert!(hand[0].condition_number > 1.0);
}
