//! `rgmp gss` end to end: on a scene `rgmp scene` rendered, the JSON decision names the right
//! target (its box overlaps the scene's ground-truth box) and the geometric skill; `--rules`
//! replaces the shipped rules; `--mask-out` writes the target's mask; bad input is a clear error.

use rgmp_tests::{run_err, run_ok};
use serde_json::Value;
use std::path::Path;

fn boxed(v: &Value) -> [f64; 4] {
    let a: Vec<f64> = v
        .as_array()
        .unwrap_or_else(|| panic!("not a box: {v}"))
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    [a[0], a[1], a[2], a[3]]
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let i = iw * ih;
    let area = |r: [f64; 4]| (r[2] - r[0]) * (r[3] - r[1]);
    i / (area(a) + area(b) - i)
}

/// Renders seed 5 with a crushed can, a Sprite can and a tissue; returns the scene JSON.
fn scene(d: &Path) -> Value {
    run_ok(
        d,
        &[
            "scene",
            "--seed",
            "5",
            "--objects",
            "squashed_coke,sprite,tissue",
            "--out",
            "s.png",
            "--json",
            "s.json",
        ],
    );
    serde_json::from_str(&std::fs::read_to_string(d.join("s.json")).unwrap()).unwrap()
}

fn gss_json(d: &Path, args: &[&str]) -> Value {
    let mut all = vec!["gss", "--image", "s.png", "--json"];
    all.extend_from_slice(args);
    let out = run_ok(d, &all);
    serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "rgmp gss --json printed no JSON ({e}):\n{}",
            String::from_utf8_lossy(&out.stdout)
        )
    })
}

fn object<'a>(scene: &'a Value, name: &str) -> &'a Value {
    scene["objects"]
        .as_array()
        .unwrap()
        .iter()
        .find(|o| o["name"] == name)
        .unwrap_or_else(|| panic!("{name} not in the scene"))
}

#[test]
fn gss_picks_the_target_and_its_geometric_skill() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = scene(d);
    for (instruction, name, skill) in [
        ("hand me the crushed can", "squashed_coke", "lift_up"),
        ("I want the sprite", "sprite", "side_grasp"),
        ("pick up the napkin", "tissue", "top_pinch"),
    ] {
        let j = gss_json(d, &["--instruction", instruction, "--camera", "s.json"]);
        let truth = boxed(&object(&s, name)["bbox_px"]);
        let got = boxed(&j["target"]["bbox_px"]);
        assert!(
            iou(got, truth) >= 0.5,
            "{instruction}: box {got:?} vs {name} {truth:?}"
        );
        assert_eq!(j["skill"], skill, "{instruction}: {}", j["reason"]);
        assert_eq!(j["target"]["label"], name);
        let fired = j["fired_rule"].as_str().expect("a rule fired");
        let trace = j["rule_trace"].as_array().unwrap();
        assert_eq!(trace.last().unwrap()["rule"], fired);
        assert_eq!(trace.last().unwrap()["result"], true);
        assert!(j["cues"]["height_m"].as_f64().is_some(), "{}", j["cues"]);
        assert!(j["cues"]["circularity"].as_f64().unwrap() > 0.0);
        assert_eq!(j["instances"].as_array().unwrap().len(), 3);
    }
    // Without --camera the simulated head camera is assumed: the same decision here.
    let j = gss_json(d, &["--instruction", "hand me the crushed can"]);
    assert_eq!(j["skill"], "lift_up");
}

#[test]
fn gss_rules_file_and_mask_output() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let s = scene(d);
    std::fs::write(
        d.join("mine.toml"),
        r#"
[[rule]]
name = "tall_things_from_the_side"
when = "height_m > 0.08"
skill = "side_grasp"
reason = "tall"

[[rule]]
name = "everything_else_pinched"
when = "true"
skill = "top_pinch"
reason = "my gripper only pinches"
"#,
    )
    .unwrap();
    let j = gss_json(
        d,
        &[
            "--instruction",
            "hand me the crushed can",
            "--rules",
            "mine.toml",
            "--mask-out",
            "mask.png",
        ],
    );
    assert_eq!(j["skill"], "top_pinch");
    assert_eq!(j["fired_rule"], "everything_else_pinched");
    assert_eq!(j["rule_trace"].as_array().unwrap().len(), 2);
    let mask = image::open(d.join("mask.png")).unwrap().into_luma8();
    assert_eq!(mask.dimensions(), (640, 480));
    let on = mask.pixels().filter(|p| p[0] > 0).count();
    let b = boxed(&object(&s, "squashed_coke")["bbox_px"]);
    let box_area = (b[2] - b[0]) * (b[3] - b[1]);
    assert!(
        on as f64 > 0.3 * box_area && (on as f64) < 1.05 * box_area,
        "{on} mask pixels in a box of {box_area}"
    );
    // Human-readable output lists the rules tested.
    let out = run_ok(
        d,
        &[
            "gss",
            "--image",
            "s.png",
            "--instruction",
            "hand me the crushed can",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("skill     lift_up"), "{text}");
    assert!(text.contains("lying"), "{text}");
}

#[test]
fn gss_errors_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    scene(d);
    let err = run_err(
        d,
        &["gss", "--image", "nope.png", "--instruction", "the sprite"],
    );
    assert!(err.contains("nope.png"), "{err}");
    let err = run_err(
        d,
        &[
            "gss",
            "--image",
            "s.png",
            "--instruction",
            "do a little dance",
        ],
    );
    assert!(err.contains("names no object"), "{err}");
    let err = run_err(
        d,
        &[
            "gss",
            "--image",
            "s.png",
            "--instruction",
            "hand me the cup",
        ],
    );
    assert!(err.contains("no object fits"), "{err}");
    std::fs::write(
        d.join("bad.toml"),
        "[[rule]]\nname = \"oops\"\nwhen = \"heigth_m > 1\"\nskill = \"side_grasp\"\nreason = \"x\"\n",
    )
    .unwrap();
    let err = run_err(
        d,
        &[
            "gss",
            "--image",
            "s.png",
            "--instruction",
            "the sprite",
            "--rules",
            "bad.toml",
        ],
    );
    assert!(
        err.contains("bad.toml") && err.contains("oops") && err.contains("heigth_m"),
        "{err}"
    );
    let err = run_err(
        d,
        &[
            "gss",
            "--image",
            "s.png",
            "--instruction",
            "the sprite",
            "--vlm-url",
            "http://127.0.0.1:9",
        ],
    );
    assert!(err.contains("--vlm-model"), "{err}");
}
