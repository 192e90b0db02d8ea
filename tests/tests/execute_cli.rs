//! `rgmp execute` through the binary: the expert's targets (from `rgmp scene --json`) lift their
//! objects on scenes the expert was never shown; the same targets perturbed fail; `--rrd`
//! records the motion; bad input is refused naming the field.

use rgmp_tests::{run_err, run_ok, scene_json};
use std::path::Path;

/// The expert's target for object `index` of the scene (seed, objects), as `q1,..,q6`.
fn expert_target(dir: &Path, seed: &str, objects: &str, index: usize) -> Vec<f64> {
    let v = scene_json(dir, seed, objects);
    v["objects"][index]["expert_target"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn joined(q: &[f64]) -> String {
    q.iter()
        .map(|v| format!("{v}"))
        .collect::<Vec<_>>()
        .join(",")
}

fn execute(dir: &Path, seed: &str, objects: &str, target: &str, q: &[f64]) -> serde_json::Value {
    let out = run_ok(
        dir,
        &[
            "execute",
            "--seed",
            seed,
            "--objects",
            objects,
            "--target",
            target,
            "--joints",
            &joined(q),
            "--json",
        ],
    );
    serde_json::from_slice(&out.stdout).unwrap()
}

#[test]
fn expert_targets_succeed_and_perturbed_ones_fail() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    for (seed, objects, target, index) in [
        ("80001", "coke,cup", "coke", 0),
        ("80002", "box,squashed_coke", "squashed_coke", 1),
        ("80003", "spray,sprite", "spray", 0),
    ] {
        let q = expert_target(p, seed, objects, index);
        let ok = execute(p, seed, objects, target, &q);
        let e = &ok["execution"];
        assert_eq!(e["success"], true, "{ok}");
        assert!(e["lift_m"].as_f64().unwrap() > 0.03, "{ok}");
        assert_eq!(e["held"], true);
        assert!(ok["explain"].as_array().unwrap().is_empty(), "{ok}");
        // The first joint turned by 0.1 rad: the gripper lands ~4 cm to the side.
        let mut off = q.clone();
        off[0] += 0.1;
        let bad = execute(p, seed, objects, target, &off);
        assert_eq!(bad["execution"]["success"], false, "{bad}");
        assert!(!bad["execution"]["failures"].as_array().unwrap().is_empty());
    }
}

#[test]
fn text_output_and_a_recording_of_the_motion() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    let q = expert_target(p, "80011", "fanta", 0);
    let out = run_ok(
        p,
        &[
            "execute",
            "--seed",
            "80011",
            "--objects",
            "fanta",
            "--target",
            "fanta",
            "--joints",
            &joined(&q),
            "--rrd",
            "x.rrd",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.starts_with("SUCCESS side_grasp on the fanta"),
        "{text}"
    );
    assert!(text.contains("contact: left_finger – fanta"), "{text}");
    let paths = rgmp_rerun::entity_paths(&p.join("x.rrd")).unwrap();
    for e in [
        "execution/arm/left_finger",
        "execution/arm/gripper_base",
        "execution/objects/0_fanta",
        "execution/outcome",
    ] {
        assert!(
            paths
                .iter()
                .any(|x| x.trim_start_matches('/').starts_with(e)),
            "{e} not in {paths:?}"
        );
    }
}

#[test]
fn bad_input_is_refused_naming_the_field() {
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    let q = "0.1,0.2,0.3,0.0,0.5,0.0";
    let base = |objects: &str, target: &str, joints: &str| -> Vec<String> {
        [
            "execute",
            "--seed",
            "3",
            "--objects",
            objects,
            "--target",
            target,
            "--joints",
            joints,
        ]
        .iter()
        .map(|s| s.to_string())
        .collect()
    };
    let err = |args: Vec<String>| {
        let a: Vec<&str> = args.iter().map(String::as_str).collect();
        run_err(p, &a)
    };
    let e = err(base("fanta,pepsi", "fanta", q));
    assert!(e.contains("pepsi") && e.contains("known objects"), "{e}");
    let e = err(base("fanta", "coke", q));
    assert!(e.contains("--target") && e.contains("coke"), "{e}");
    let e = err(base("fanta", "fanta", "0.1,0.2,0.3"));
    assert!(e.contains("--joints") && e.contains("got 3"), "{e}");
    let e = err(base("fanta", "fanta", "0.1,NaN,0.3,0,0,0"));
    assert!(e.contains("--joints") && e.contains("shoulder_lift"), "{e}");
    let e = err(base("fanta", "fanta", "0.1,x,0.3,0,0,0"));
    assert!(e.contains("--joints"), "{e}");
}
