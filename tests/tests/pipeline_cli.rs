//! The pipeline end to end through the binary: `rgmp demo --quick` (collect, train, fit,
//! evaluate, report, Rerun recording), then `rgmp run` and `rgmp eval` on its skills, and the
//! bad inputs they must refuse clearly.

use rgmp_tests::{run_err, run_ok, scene_json};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// One quick demo shared by the tests of this file (a folder that lives for the process).
fn demo() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let out = run_ok(&dir, &["demo", "--no-window", "--quick", "--out", "demo"]);
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(stdout.contains("| object |"), "{stdout}");
        dir.join("demo")
    })
}

#[test]
fn demo_writes_skills_report_and_a_recording_with_every_view() {
    let d = demo();
    for skill in ["side_grasp", "lift_up", "top_pinch"] {
        for f in [
            "model.safetensors",
            "config.json",
            "normalization.json",
            "gmm.json",
            "skill.json",
        ] {
            assert!(
                d.join("skills").join(skill).join(f).is_file(),
                "{skill}/{f}"
            );
        }
        assert!(d.join(format!("curves_{skill}.png")).is_file());
    }
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    for object in ["fanta", "coke", "spray", "hand", "squashed_coke", "tissue"] {
        assert!(
            report.contains(&format!("| {object} |")),
            "{object} missing:\n{report}"
        );
    }
    assert!(report.contains("decay_overlay.png"));
    assert!(d.join("decay_overlay.png").is_file());
    // Camera frames and the decay overlay are stored as JPEG: about 0.12 MB a trial (raw
    // frames made it 1 MB). The quick demo runs 3 trials on each of 6 objects.
    let rrd_bytes = std::fs::metadata(d.join("demo.rrd")).unwrap().len();
    assert!(
        rrd_bytes < 18 * 250_000,
        "demo.rrd is {rrd_bytes} B for 18 trials"
    );
    let paths = rgmp_rerun::entity_paths(&d.join("demo.rrd")).unwrap();
    for p in [
        "camera/image",
        "camera/target",
        "camera/mask",
        "camera/instances",
        "camera/decay_overlay",
        "argn/decay/stage1",
        "argn/decay/stage2",
        "argn/decay/stage3",
        "gss/decision",
    ] {
        assert!(
            paths.iter().any(|e| e.trim_start_matches('/') == p),
            "{p} not in {paths:?}"
        );
    }
    for prefix in [
        "gmm/",
        "robot/a_in",
        "robot/a_star",
        "robot/expert",
        "scalars/",
    ] {
        assert!(
            paths
                .iter()
                .any(|e| e.trim_start_matches('/').starts_with(prefix)),
            "nothing under {prefix} in {paths:?}"
        );
    }
}

/// The demo trains the mask-poly baseline on the same demonstrations and reports it beside
/// ARGN; each library records its method and readout, and `rgmp eval --method` checks it.
#[test]
fn demo_reports_the_mask_poly_baseline_beside_argn() {
    let d = demo();
    let meta = |root: &Path, skill: &str| -> serde_json::Value {
        let text = std::fs::read_to_string(root.join(skill).join("skill.json")).unwrap();
        serde_json::from_str(&text).unwrap()
    };
    let baseline = d.join("baselines").join("mask-poly");
    for skill in ["side_grasp", "lift_up", "top_pinch"] {
        let argn = meta(&d.join("skills"), skill);
        assert_eq!(argn["method"], "argn", "{argn}");
        // ARGN's readout, when refit, reads the network's features, never the mask alone.
        if !argn["readout"].is_null() {
            assert_ne!(
                argn["readout"]["inputs"], "target",
                "{skill}: {}",
                argn["readout"]
            );
        }
        let poly = meta(&baseline, skill);
        assert_eq!(poly["method"], "mask-poly", "{poly}");
        assert_eq!(poly["readout"]["inputs"], "target", "{poly}");
        assert_eq!(poly["epochs"], 0, "the baseline trains no network");
    }
    let report = std::fs::read_to_string(d.join("report.md")).unwrap();
    assert!(report.contains("Beside the baselines"), "{report}");
    assert!(
        report.contains("| object | argn Acc | mask-poly Acc |"),
        "{report}"
    );
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("eval-mask-poly.json")).unwrap())
            .unwrap();
    check_scores(&r);
    assert_eq!(r["objects"].as_array().unwrap().len(), 6);

    let dir = tempfile::tempdir().unwrap();
    let wrong = run_err(
        dir.path(),
        &[
            "eval",
            "--skills",
            d.join("skills").to_str().unwrap(),
            "--method",
            "mask-poly",
        ],
    );
    assert!(wrong.contains("trained by argn, not mask-poly"), "{wrong}");
    let out = run_ok(
        dir.path(),
        &[
            "eval",
            "--skills",
            baseline.to_str().unwrap(),
            "--method",
            "mask-poly",
            "--objects",
            "fanta",
            "--trials",
            "1",
            "--quiet",
        ],
    );
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains("method: mask-poly"), "{stdout}");
}

fn iou(a: &[f64], b: &[f64]) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let i = ix * iy;
    i / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - i)
}

fn boxed(v: &serde_json::Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

#[test]
fn run_finds_the_target_and_picks_its_skill() {
    let skills = demo().join("skills");
    let dir = tempfile::tempdir().unwrap();
    for (seed, objects, instruction, skill) in [
        ("21", "fanta,cup", "I want Fanta", "side_grasp"),
        (
            "22",
            "squashed_coke,sprite",
            "pick up the crushed can",
            "lift_up",
        ),
        ("23", "tissue,box", "hand me the tissue", "top_pinch"),
    ] {
        let truth = scene_json(dir.path(), seed, objects);
        let out = run_ok(
            dir.path(),
            &[
                "run",
                "--instruction",
                instruction,
                "--image",
                "s.png",
                "--skills",
                skills.to_str().unwrap(),
                "--json",
            ],
        );
        let t: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let got = boxed(&t["gss"]["target"]["bbox_px"]);
        let want = boxed(&truth["objects"][0]["bbox_px"]);
        assert!(
            iou(&got, &want) >= 0.7,
            "{instruction}: {got:?} vs {want:?}"
        );
        assert_eq!(t["skill"], skill, "{instruction}");
        let a_star = t["a_star"].as_array().unwrap();
        assert_eq!(a_star.len(), 6);
        assert!(t["refinement"]["component"].as_u64().is_some());
    }
    // The human summary names every stage.
    let out = run_ok(
        dir.path(),
        &[
            "run",
            "--instruction",
            "hand me the tissue",
            "--image",
            "s.png",
            "--skills",
            skills.to_str().unwrap(),
            "--rrd",
            "one.rrd",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    for key in ["target", "skill", "a_in", "a*", "timings"] {
        assert!(text.contains(key), "{key} missing:\n{text}");
    }
    let paths = rgmp_rerun::entity_paths(&dir.path().join("one.rrd")).unwrap();
    assert!(paths
        .iter()
        .any(|p| p.trim_start_matches('/') == "camera/target"));
}

/// The CI floor on `rgmp demo --quick`'s evaluation (18 trials, 6 objects): GSS picks the right
/// skill in at least 90 % of the trials (measured 18/18; it is deterministic) and at least 16
/// trials in 18 lift their object end to end in physics (17/18 on 2026-12-22 with the home
/// pose that hides no object, 16/18 before it; 16/18 and 17/18 on 2026-12-21
/// with the hand's demonstrations one grasp and GSS's approach turn and near-reach kink in the
/// readout; 13/18 and 11/18 on
/// 2026-12-20 with GSS's geometry and the faster physics; 8/18 with the tool-space label and
/// the camera correction alone; 3/18 before them). The floor is what a broken pipeline (wrong
/// camera, masks, label space, geometry, physics or skills) would miss, with room for the
/// quick training's variation. The scores must also agree with the trials.
#[test]
fn demo_quick_evaluation_reaches_its_floor() {
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(demo().join("eval.json")).unwrap()).unwrap();
    check_scores(&r);
    let objects = r["objects"].as_array().unwrap();
    let total = |key: &str| -> (u64, u64) {
        objects.iter().fold((0, 0), |(k, n), o| {
            (
                k + o[key]["successes"].as_u64().unwrap(),
                n + o[key]["trials"].as_u64().unwrap(),
            )
        })
    };
    let (right, n) = total("acc_s");
    let (lifted, n2) = total("acc");
    assert_eq!((n, n2), (18, 18), "{r}");
    assert!(right as f64 >= 0.9 * n as f64, "Acc_s {right}/{n}");
    assert!(
        lifted >= 16,
        "Acc {lifted}/{n}: fewer than 16 trials lifted their object"
    );
}

#[test]
fn eval_prints_accuracy_per_object() {
    let skills = demo().join("skills");
    let dir = tempfile::tempdir().unwrap();
    let out = run_ok(
        dir.path(),
        &[
            "eval",
            "--skills",
            skills.to_str().unwrap(),
            "--objects",
            "fanta,tissue",
            "--trials",
            "2",
            "--seed",
            "5",
            "--json",
            "--quiet",
        ],
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    let objects = r["objects"].as_array().unwrap();
    let trials = r["trials"].as_array().unwrap();
    assert_eq!(objects.len(), 2);
    assert_eq!(trials.len(), 4);
    check_scores(&r);
    // Every trial that had a step carries its physics outcome and its scene seed.
    for t in trials {
        assert!(t["scene_seed"].as_u64().is_some(), "{t}");
        if t["chosen_skill"].is_string() {
            let p = &t["physics"];
            assert!(p["lift_m"].as_f64().is_some(), "{t}");
            // A trial succeeds when the skill is right and physics lifted the target.
            let want = t["skill_ok"] == true && p["success"] == true;
            assert_eq!(t["executed"].as_bool().unwrap(), want, "{t}");
        }
    }
}

/// The scores agree with the trials they summarise: Acc_s counts the right skills, Acc_t the
/// physics successes among them, Acc the successes among all; every Wilson interval contains
/// its rate; every failed trial has a reason that is counted.
fn check_scores(r: &serde_json::Value) {
    let trials = r["trials"].as_array().unwrap();
    for o in r["objects"].as_array().unwrap() {
        let name = o["object"].as_str().unwrap();
        let mine: Vec<_> = trials.iter().filter(|t| t["object"] == name).collect();
        let n = mine.len();
        let right = mine.iter().filter(|t| t["skill_ok"] == true).count();
        let lifted = mine
            .iter()
            .filter(|t| t["skill_ok"] == true && t["physics"]["success"] == true)
            .count();
        let lifted_a_in = mine
            .iter()
            .filter(|t| t["skill_ok"] == true && t["physics_a_in"]["success"] == true)
            .count();
        assert_eq!(o["trials"].as_u64().unwrap() as usize, n, "{o}");
        assert_eq!(
            o["acc_s"]["successes"].as_u64().unwrap() as usize,
            right,
            "{o}"
        );
        assert_eq!(
            o["acc"]["successes"].as_u64().unwrap() as usize,
            lifted,
            "{o}"
        );
        assert_eq!(
            o["acc_a_in"]["successes"].as_u64().unwrap() as usize,
            lifted_a_in,
            "{o}"
        );
        if right > 0 {
            assert_eq!(
                o["acc_t"]["trials"].as_u64().unwrap() as usize,
                right,
                "{o}"
            );
            assert_eq!(
                o["acc_t"]["successes"].as_u64().unwrap() as usize,
                lifted,
                "{o}"
            );
        } else {
            assert!(o["acc_t"].is_null(), "{o}");
        }
        for key in ["acc_s", "acc_t", "acc", "acc_a_in"] {
            let rate = &o[key];
            if rate.is_null() {
                continue;
            }
            let v = rate["value"].as_f64().unwrap();
            let [lo, hi] = [
                rate["ci95"][0].as_f64().unwrap(),
                rate["ci95"][1].as_f64().unwrap(),
            ];
            assert!(
                lo <= v && v <= hi && (0.0..=1.0).contains(&lo) && hi <= 1.0,
                "{key}: {o}"
            );
        }
        let failed = n - lifted;
        let counted: u64 = o["failure_counts"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum();
        assert!(
            counted as usize >= failed,
            "{failed} failures, {counted} counted: {o}"
        );
    }
}

#[test]
fn bad_inputs_are_refused_clearly() {
    let skills = demo().join("skills");
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path();
    scene_json(p, "31", "fanta,cup");
    let s = skills.to_str().unwrap();
    // A missing skill folder.
    let err = run_err(
        p,
        &[
            "run",
            "--instruction",
            "I want Fanta",
            "--image",
            "s.png",
            "--skills",
            "nope",
        ],
    );
    assert!(
        err.contains("nope") && err.contains("does not exist"),
        "{err}"
    );
    // Not an image.
    std::fs::write(p.join("bad.png"), b"not a png").unwrap();
    let err = run_err(
        p,
        &[
            "run",
            "--instruction",
            "I want Fanta",
            "--image",
            "bad.png",
            "--skills",
            s,
        ],
    );
    assert!(err.contains("bad.png"), "{err}");
    // An image whose shape does not fit the camera.
    image::RgbImage::new(300, 300)
        .save(p.join("square.png"))
        .unwrap();
    let err = run_err(
        p,
        &[
            "run",
            "--instruction",
            "I want Fanta",
            "--image",
            "square.png",
            "--camera",
            "s.json",
            "--skills",
            s,
        ],
    );
    assert!(err.contains("300") && err.contains("640"), "{err}");
    // Nothing in view matches.
    let err = run_err(
        p,
        &[
            "run",
            "--instruction",
            "I want the hand",
            "--image",
            "s.png",
            "--skills",
            s,
        ],
    );
    assert!(err.to_lowercase().contains("hand"), "{err}");
    // Weights with a NaN, and a GMM of another dimension, in a copy of the library.
    let broken = p.join("broken");
    copy_dir(&skills, &broken);
    let model = broken.join("side_grasp/model.safetensors");
    let mut bytes = std::fs::read(&model).unwrap();
    let n = bytes.len();
    bytes[n - 4..].copy_from_slice(&f32::NAN.to_le_bytes());
    std::fs::write(&model, bytes).unwrap();
    let err = run_err(
        p,
        &[
            "run",
            "--instruction",
            "I want Fanta",
            "--image",
            "s.png",
            "--skills",
            broken.to_str().unwrap(),
        ],
    );
    assert!(
        err.contains("model.safetensors") || err.contains("side_grasp"),
        "{err}"
    );
    assert!(
        err.to_lowercase().contains("finite") || err.contains("NaN"),
        "{err}"
    );
    copy_dir(&skills.join("side_grasp"), &broken.join("side_grasp"));
    std::fs::write(p.join("two.csv"), "0,0\n1,1\n0,1\n1,0\n2,2\n").unwrap();
    run_ok(
        p,
        &[
            "gmm", "fit", "--csv", "two.csv", "--k", "1", "--out", "two.json",
        ],
    );
    std::fs::copy(p.join("two.json"), broken.join("lift_up/gmm.json")).unwrap();
    let err = run_err(
        p,
        &[
            "run",
            "--instruction",
            "I want Fanta",
            "--image",
            "s.png",
            "--skills",
            broken.to_str().unwrap(),
        ],
    );
    assert!(
        err.contains("gmm.json") && err.contains("dimension 2"),
        "{err}"
    );
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}
