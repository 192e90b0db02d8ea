//! `rgmp scene` end to end: PNG + JSON written, deterministic bytes, ground truth that matches
//! the image, and clear errors.

use rgmp_tests::{run_err, run_ok};

#[test]
fn scene_writes_png_and_json_deterministically() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    run_ok(
        d,
        &[
            "scene",
            "--seed",
            "7",
            "--objects",
            "fanta,tissue",
            "--out",
            "a.png",
            "--json",
            "a.json",
            "--ids",
            "ids.png",
        ],
    );
    run_ok(
        d,
        &[
            "scene",
            "--seed",
            "7",
            "--objects",
            "fanta,tissue",
            "--out",
            "b.png",
        ],
    );
    run_ok(
        d,
        &[
            "scene",
            "--seed",
            "8",
            "--objects",
            "fanta,tissue",
            "--out",
            "c.png",
        ],
    );
    let a = std::fs::read(d.join("a.png")).unwrap();
    assert_eq!(
        a,
        std::fs::read(d.join("b.png")).unwrap(),
        "same seed, same bytes"
    );
    assert_ne!(
        a,
        std::fs::read(d.join("c.png")).unwrap(),
        "different seed, different image"
    );
    let img = image::open(d.join("a.png")).unwrap();
    assert_eq!((img.width(), img.height()), (640, 480));

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(d.join("a.json")).unwrap()).unwrap();
    assert_eq!(json["seed"], 7);
    assert!(json["camera"]["intrinsics"]["fx"].as_f64().unwrap() > 100.0);
    assert!(json["camera"]["world_from_camera"]["translation"].is_array());
    let objects = json["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 2);
    assert_eq!(objects[0]["name"], "fanta");
    assert_eq!(objects[0]["skill"], "side_grasp");
    assert_eq!(objects[1]["skill"], "top_pinch");
    assert_eq!(objects[0]["expert_target"].as_array().unwrap().len(), 6);
    // The box agrees with the instance-id image (the tissue lies flat; nothing occludes it
    // from the head camera in this scene).
    let ids = image::open(d.join("ids.png")).unwrap().into_luma16();
    for (i, o) in objects.iter().enumerate() {
        let b: Vec<f64> = o["bbox_px"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let mut px = [u32::MAX, u32::MAX, 0, 0];
        for (x, y, p) in ids.enumerate_pixels() {
            if p[0] as usize == i + 1 {
                px = [
                    px[0].min(x),
                    px[1].min(y),
                    px[2].max(x + 1),
                    px[3].max(y + 1),
                ];
            }
        }
        for k in 0..4 {
            assert!(
                (px[k] as f64 - b[k]).abs() <= 2.0,
                "{}: ids {px:?} vs json {b:?}",
                o["name"]
            );
        }
    }
}

#[test]
fn scene_size_flags() {
    let dir = tempfile::tempdir().unwrap();
    run_ok(
        dir.path(),
        &[
            "scene",
            "--objects",
            "coke",
            "--out",
            "s.png",
            "--width",
            "320",
            "--height",
            "240",
        ],
    );
    let img = image::open(dir.path().join("s.png")).unwrap();
    assert_eq!((img.width(), img.height()), (320, 240));
}

#[test]
fn scene_errors_are_clear() {
    let dir = tempfile::tempdir().unwrap();
    let err = run_err(
        dir.path(),
        &["scene", "--objects", "fanta,pepsi", "--out", "x.png"],
    );
    assert!(err.contains("unknown object \"pepsi\""), "{err}");
    assert!(!dir.path().join("x.png").exists());
    let crowd = ["hand"; 8].join(",");
    let err = run_err(
        dir.path(),
        &["scene", "--objects", &crowd, "--out", "x.png"],
    );
    assert!(err.contains("cannot place"), "{err}");
}
