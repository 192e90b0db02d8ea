//! `rgmp gmm fit|score|snap` end to end: a CSV with a header is fitted, scored and refined in
//! every mode; bad CSVs and models fail naming the file and line.

use rgmp_tests::{run_err, run_ok};
use serde_json::Value;
use std::path::Path;

/// 40 six-joint samples around two poses, with a header line.
fn write_demo_csv(path: &Path) -> Vec<Vec<f64>> {
    let poses = [
        [0.1, -0.4, 0.9, 0.0, 1.2, -0.3],
        [1.0, 0.4, -0.5, 0.7, 0.2, 0.5],
    ];
    let mut rows = Vec::new();
    let mut text = String::from("j1,j2,j3,j4,j5,j6\n");
    for i in 0..40 {
        let pose = poses[i % 2];
        let row: Vec<f64> = pose
            .iter()
            .enumerate()
            .map(|(j, p)| {
                let t = (i * 7 + j * 13) as f64;
                let v = p + 0.05 * (0.37 * t).sin() + 0.03 * (1.91 * t + j as f64).cos();
                (v * 1e6).round() / 1e6
            })
            .collect();
        let fields: Vec<String> = row.iter().map(|v| v.to_string()).collect();
        text.push_str(&fields.join(","));
        text.push('\n');
        rows.push(row);
    }
    std::fs::write(path, text).unwrap();
    rows
}

fn json_stdout(out: &std::process::Output) -> Value {
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "stdout is not JSON ({e}): {}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn matrix(v: &Value) -> Vec<Vec<f64>> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|r| {
            r.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap())
                .collect()
        })
        .collect()
}

#[test]
fn fit_score_and_snap_a_csv() {
    let dir = tempfile::tempdir().unwrap();
    let rows = write_demo_csv(&dir.path().join("demo.csv"));
    let out = run_ok(
        dir.path(),
        &[
            "gmm", "fit", "--csv", "demo.csv", "--k", "2", "--seed", "3", "--out", "gmm.json",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains("converged") && text.contains("demo.csv"),
        "{text}"
    );

    let model: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("gmm.json")).unwrap())
            .unwrap();
    assert_eq!(model["version"], 1);
    assert_eq!(model["weights"].as_array().unwrap().len(), 2);
    assert_eq!(model["covariances"][0].as_array().unwrap().len(), 6);
    let means = matrix(&model["means"]);

    // Score: EM never lowers the likelihood, so the final model scores at least its lower bound.
    let out = run_ok(
        dir.path(),
        &[
            "gmm", "score", "--model", "gmm.json", "--csv", "demo.csv", "--json",
        ],
    );
    let score = json_stdout(&out);
    assert_eq!(score["n"], 40);
    let mll = score["mean_log_likelihood"].as_f64().unwrap();
    assert!(
        mll >= model["lower_bound"].as_f64().unwrap() - 1e-9,
        "{mll}"
    );
    let out = run_ok(
        dir.path(),
        &["gmm", "score", "--model", "gmm.json", "--csv", "demo.csv"],
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("40 samples"));

    let snap = |mode: &str| {
        json_stdout(&run_ok(
            dir.path(),
            &[
                "gmm", "snap", "--model", "gmm.json", "--csv", "demo.csv", "--mode", mode, "--json",
            ],
        ))
    };
    // snap: each sample becomes its component's mean; alternating rows alternate components.
    let s = snap("snap");
    let comps: Vec<usize> = s["components"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c.as_u64().unwrap() as usize)
        .collect();
    assert_eq!(comps.len(), 40);
    assert_ne!(comps[0], comps[1]);
    assert!(comps.iter().enumerate().all(|(i, c)| *c == comps[i % 2]));
    let dists = matrix(&s["distances"]);
    let refined = matrix(&s["refined"]);
    for i in 0..40 {
        assert_eq!(dists[i].len(), 2);
        let nearest = if dists[i][0] <= dists[i][1] { 0 } else { 1 };
        assert_eq!(comps[i], nearest);
        assert_eq!(refined[i], means[comps[i]]);
    }
    // none: unchanged, same components and distances.
    let n = snap("none");
    assert_eq!(n["components"], s["components"]);
    assert_eq!(n["distances"], s["distances"]);
    assert_eq!(matrix(&n["refined"]), rows);
    // project: unchanged inside the 95 % radius, moved (toward the mean) outside it.
    let radius = 12.591_587_243_743_977f64.sqrt();
    let p = snap("project");
    let proj = matrix(&p["refined"]);
    for i in 0..40 {
        let inside = dists[i][comps[i]] <= radius;
        assert_eq!(proj[i] == rows[i], inside, "row {i}");
    }
    // Human-readable output.
    let out = run_ok(
        dir.path(),
        &["gmm", "snap", "--model", "gmm.json", "--csv", "demo.csv"],
    );
    assert_eq!(String::from_utf8_lossy(&out.stdout).lines().count(), 40);
}

#[test]
fn bad_csvs_and_models_fail_naming_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("nan.csv"), "a,b\n1,2\n3,4\nNaN,5\n6,7\n").unwrap();
    std::fs::write(dir.path().join("ragged.csv"), "1,2\n3,4\n5\n6,7\n").unwrap();
    for (file, line) in [("nan.csv", "line 4"), ("ragged.csv", "line 3")] {
        let err = run_err(
            dir.path(),
            &["gmm", "fit", "--csv", file, "--k", "1", "--out", "m.json"],
        );
        assert!(err.contains(file) && err.contains(line), "{err}");
    }
    assert!(!dir.path().join("m.json").exists());
    // Fewer samples than components.
    std::fs::write(dir.path().join("few.csv"), "1,2\n3,5\n").unwrap();
    let err = run_err(
        dir.path(),
        &[
            "gmm", "fit", "--csv", "few.csv", "--k", "3", "--out", "m.json",
        ],
    );
    assert!(err.contains("few.csv") && err.contains("too few"), "{err}");
    // A corrupt model, and a model of another dimension.
    std::fs::write(dir.path().join("bad.json"), "{\"format\": \"rgmp.gmm\"").unwrap();
    let err = run_err(
        dir.path(),
        &["gmm", "score", "--model", "bad.json", "--csv", "few.csv"],
    );
    assert!(err.contains("bad.json"), "{err}");
    std::fs::write(
        dir.path().join("three.csv"),
        "1,2,0\n3,5,1\n2,2,2\n0,1,0.5\n",
    )
    .unwrap();
    run_ok(
        dir.path(),
        &[
            "gmm",
            "fit",
            "--csv",
            "three.csv",
            "--k",
            "1",
            "--out",
            "m3.json",
        ],
    );
    let err = run_err(
        dir.path(),
        &["gmm", "snap", "--model", "m3.json", "--csv", "few.csv"],
    );
    assert!(
        err.contains("few.csv") && err.contains("dimension"),
        "{err}"
    );
    let err = run_err(
        dir.path(),
        &["gmm", "snap", "--model", "m3.json", "--csv", "missing.csv"],
    );
    assert!(err.contains("missing.csv"), "{err}");
}
