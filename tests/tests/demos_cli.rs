//! `rgmp demos info|recover|import` end to end: the binary on real files.

use rgmp_tests::{rgmp, run_err, run_ok};
use serde_json::Value;
use std::path::Path;

/// A folder of PNGs named by joint angles in degrees, as the reference implementation stores
/// its demonstrations. Returns the names' angles in file-name order.
fn make_images(dir: &Path, n: usize) -> Vec<[f64; 6]> {
    std::fs::create_dir_all(dir).unwrap();
    let mut angles: Vec<(String, [f64; 6])> = (0..n)
        .map(|i| {
            let a = [10.0 * i as f64, -20.5, 30.0, 0.0, 45.0 + i as f64, 90.0];
            let name = a.map(|v| v.to_string()).join(",") + ".png";
            (name, a)
        })
        .collect();
    for (k, (name, _)) in angles.iter().enumerate() {
        // Noisy enough that the images, not the schemas and summary, make up the file.
        let img = image::RgbImage::from_fn(160, 120, |x, y| {
            let n = (x * 7919 + y * 104_729 + k as u32 * 15_485_863).wrapping_mul(2_654_435_761);
            image::Rgb([(n >> 24) as u8, (n >> 16) as u8, (k * 40) as u8])
        });
        img.save_with_format(dir.join(name), image::ImageFormat::Png)
            .unwrap();
    }
    angles.sort_by(|a, b| a.0.cmp(&b.0));
    angles.into_iter().map(|(_, a)| a).collect()
}

fn info_json(dir: &Path, files: &[&str]) -> (Option<i32>, Value) {
    let out = rgmp(dir)
        .args(["demos", "info", "--json"])
        .args(files)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    let json = serde_json::from_str(&text).unwrap_or_else(|e| {
        panic!(
            "not JSON ({e}):\n{text}\nstderr:\n{}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    (out.status.code(), json)
}

fn import(dir: &Path, n: usize) -> Vec<[f64; 6]> {
    let angles = make_images(&dir.join("images"), n);
    let out = run_ok(
        dir,
        &[
            "demos",
            "import",
            "images",
            "--skill",
            "lift_up",
            "--out",
            "demos.mcap",
            "--object",
            "fanta",
            "--instruction",
            "lift the can",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains(&format!("imported {n} episodes")), "{text}");
    angles
}

#[test]
fn import_then_info_lists_every_episode() {
    let dir = tempfile::tempdir().unwrap();
    let angles = import(dir.path(), 4);
    let (code, json) = info_json(dir.path(), &["demos.mcap"]);
    assert_eq!(code, Some(0), "{json:#}");
    assert_eq!(json["problems"].as_array().unwrap().len(), 0);
    let eps = json["episodes"].as_array().unwrap();
    assert_eq!(eps.len(), 4);
    for (i, (e, a)) in eps.iter().zip(&angles).enumerate() {
        assert_eq!(e["index"], i);
        assert_eq!(e["skill"], "lift_up");
        assert_eq!(e["object"], "fanta");
        assert_eq!(e["instruction"], "lift the can");
        assert_eq!(e["frames"], 1);
        assert_eq!(e["duration_s"], 0.0);
        assert_eq!(e["file"], "demos.mcap");
        let label: Vec<f64> = serde_json::from_value(e["label"].clone()).unwrap();
        for (l, d) in label.iter().zip(a) {
            assert!((l - d.to_radians()).abs() < 1e-12, "{label:?} vs {a:?}");
        }
    }
    let file = &json["files"][0];
    assert_eq!(file["finished"], true);
    assert_eq!(file["profile"], "ros2");
    assert_eq!(file["filter_keys"]["train"].as_array().unwrap().len(), 4);

    // The text view shows the same table.
    let out = run_ok(dir.path(), &["demos", "info", "demos.mcap"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("demos.mcap: 4 episodes, finished"), "{text}");
    assert_eq!(text.matches("lift_up").count(), 4, "{text}");
}

#[test]
fn info_lists_bad_files_under_problems_and_still_reports_the_good_ones() {
    let dir = tempfile::tempdir().unwrap();
    import(dir.path(), 4);
    let bytes = std::fs::read(dir.path().join("demos.mcap")).unwrap();
    std::fs::write(dir.path().join("torn.mcap"), &bytes[..bytes.len() * 3 / 4]).unwrap();
    std::fs::write(dir.path().join("notes.mcap"), "not a recording").unwrap();
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x04;
    std::fs::write(dir.path().join("flipped.mcap"), &flipped).unwrap();

    let files = [
        "demos.mcap",
        "notes.mcap",
        "torn.mcap",
        "flipped.mcap",
        "missing.mcap",
    ];
    let (code, json) = info_json(dir.path(), &files);
    assert_eq!(code, Some(2), "problems give exit status 2");
    let eps = json["episodes"].as_array().unwrap();
    let from = |f: &str| eps.iter().filter(|e| e["file"] == f).count();
    assert_eq!(from("demos.mcap"), 4);
    assert!(from("torn.mcap") < 4);
    assert!(from("flipped.mcap") < 4);
    let problems = json["problems"].as_array().unwrap();
    let kinds = |f: &str| -> Vec<&str> {
        problems
            .iter()
            .filter(|p| p["file"] == f)
            .map(|p| p["kind"].as_str().unwrap())
            .collect()
    };
    assert!(kinds("demos.mcap").is_empty());
    assert_eq!(kinds("notes.mcap"), ["not_mcap"]);
    assert_eq!(kinds("missing.mcap"), ["io"]);
    assert!(kinds("torn.mcap").contains(&"truncated"), "{problems:#?}");
    assert!(!kinds("flipped.mcap").is_empty(), "{problems:#?}");
    for p in problems {
        let msg = p["message"].as_str().unwrap();
        assert!(msg.contains(p["file"].as_str().unwrap()), "{msg}");
    }
    let torn = problems.iter().find(|p| p["file"] == "torn.mcap").unwrap();
    assert!(torn["offset"].as_u64().unwrap() > 0);
}

#[test]
fn recover_rebuilds_a_torn_file_from_its_complete_episodes() {
    let dir = tempfile::tempdir().unwrap();
    import(dir.path(), 5);
    let bytes = std::fs::read(dir.path().join("demos.mcap")).unwrap();
    std::fs::write(dir.path().join("torn.mcap"), &bytes[..bytes.len() * 2 / 3]).unwrap();
    let (_, full) = info_json(dir.path(), &["demos.mcap"]);
    let (_, torn) = info_json(dir.path(), &["torn.mcap"]);
    let kept = torn["episodes"].as_array().unwrap().len();
    assert!((1..5).contains(&kept), "{torn:#}");

    let out = run_ok(
        dir.path(),
        &["demos", "recover", "torn.mcap", "--out", "fixed.mcap"],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        text.contains(&format!("recovered {kept} episodes")),
        "{text}"
    );

    let (code, fixed) = info_json(dir.path(), &["fixed.mcap"]);
    assert_eq!(code, Some(0), "{fixed:#}");
    assert_eq!(fixed["files"][0]["finished"], true);
    let fixed_eps = fixed["episodes"].as_array().unwrap();
    assert_eq!(fixed_eps.len(), kept);
    for (a, b) in fixed_eps.iter().zip(full["episodes"].as_array().unwrap()) {
        assert_eq!(a["label"], b["label"]);
        assert_eq!(a["start_ns"], b["start_ns"]);
    }

    // Recover never overwrites.
    let err = run_err(
        dir.path(),
        &["demos", "recover", "torn.mcap", "--out", "fixed.mcap"],
    );
    assert!(
        err.contains("fixed.mcap") && err.contains("already exists"),
        "{err}"
    );
}

#[test]
fn import_errors_name_the_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    make_images(&dir.path().join("images"), 2);
    std::fs::write(dir.path().join("images/1,2,3.png"), b"x").unwrap();
    let err = run_err(
        dir.path(),
        &[
            "demos",
            "import",
            "images",
            "--skill",
            "side_grasp",
            "--out",
            "x.mcap",
        ],
    );
    assert!(
        err.contains("1,2,3.png") && err.contains("expected 6 joint angles"),
        "{err}"
    );
    assert!(!dir.path().join("x.mcap").exists());

    let err = run_err(
        dir.path(),
        &[
            "demos", "import", "images", "--skill", "grab", "--out", "x.mcap",
        ],
    );
    assert!(err.contains("grab"), "{err}");

    let err = run_err(
        dir.path(),
        &[
            "demos",
            "import",
            "nowhere",
            "--skill",
            "side_grasp",
            "--out",
            "x.mcap",
        ],
    );
    assert!(err.contains("nowhere"), "{err}");
}
