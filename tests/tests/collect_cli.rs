//! `rgmp collect` end to end: scripted demonstrations recorded, read back by `rgmp demos info`,
//! with labels that pass the execution check; and the committed sample recording is readable.

use rgmp_tests::{run_err, run_ok};
use std::path::Path;

fn info_json(dir: &Path, file: &str) -> serde_json::Value {
    let out = run_ok(dir, &["demos", "info", file, "--json"]);
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn collect_records_episodes_that_read_back() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    run_ok(
        d,
        &[
            "collect",
            "--skill",
            "lift_up",
            "--object",
            "squashed_coke",
            "--episodes",
            "3",
            "--seed",
            "5",
            "--width",
            "160",
            "--height",
            "120",
            "--quiet",
            "--out",
            "demo.mcap",
        ],
    );
    let info = info_json(d, "demo.mcap");
    assert!(info["problems"].as_array().unwrap().is_empty(), "{info}");
    let eps = info["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 3);
    for (k, e) in eps.iter().enumerate() {
        assert_eq!(e["skill"], "lift_up");
        assert_eq!(e["object"], "squashed_coke");
        assert_eq!(e["scene_seed"], 5 + k as u64);
        assert_eq!(e["label"].as_array().unwrap().len(), 6);
        assert!(
            e["joint_states"].as_u64().unwrap() > 50,
            "a trajectory at 100 Hz: {e}"
        );
        assert!(e["duration_s"].as_f64().unwrap() >= 1.0);
        assert_eq!(e["depth"], true);
    }
    // Never overwrites.
    let err = run_err(
        d,
        &[
            "collect",
            "--skill",
            "lift_up",
            "--object",
            "squashed_coke",
            "--episodes",
            "1",
            "--out",
            "demo.mcap",
        ],
    );
    assert!(err.contains("already exists"), "{err}");
}

#[test]
fn collect_rejects_bad_requests() {
    let dir = tempfile::tempdir().unwrap();
    let err = run_err(
        dir.path(),
        &[
            "collect",
            "--skill",
            "side_grasp",
            "--object",
            "pepsi",
            "--out",
            "x.mcap",
        ],
    );
    assert!(err.contains("unknown object"), "{err}");
    let err = run_err(
        dir.path(),
        &[
            "collect", "--skill", "grab", "--object", "fanta", "--out", "x.mcap",
        ],
    );
    assert!(err.contains("unknown skill"), "{err}");
    assert!(!dir.path().join("x.mcap").exists());
}

#[test]
fn committed_sample_recording_is_readable() {
    let dir = tempfile::tempdir().unwrap();
    let sample = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/fanta_side_grasp.mcap");
    let info = info_json(dir.path(), sample.to_str().unwrap());
    assert!(info["problems"].as_array().unwrap().is_empty(), "{info}");
    let eps = info["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 20);
    assert!(eps
        .iter()
        .all(|e| e["skill"] == "side_grasp" && e["object"] == "fanta"));
}
