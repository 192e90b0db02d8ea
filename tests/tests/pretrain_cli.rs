//! `rgmp pretrain` makes a backbone that `rgmp train --init` starts from; a backbone of another
//! architecture, or a folder that is none, is refused with the folder named.

use rgmp_tests::{rgmp, run_ok};
use std::path::Path;

fn sample_mcap() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../recordings/fanta_side_grasp.mcap")
        .display()
        .to_string()
}

fn train_args<'a>(sample: &'a str, init: &'a str, preset: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--demos",
        sample,
        "--skill",
        "side_grasp",
        "--out",
        "lib",
        "--preset",
        preset,
        "--size",
        "32",
        "--target-channel",
        "--epochs",
        "2",
        "--network-readout",
        "--init",
        init,
        "--quiet",
    ]
}

/// Runs `rgmp args` in `d`, which must fail; its stderr.
fn refused(d: &Path, args: &[&str]) -> String {
    let out = rgmp(d).args(args).output().unwrap();
    assert!(!out.status.success(), "{args:?} succeeded");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

#[test]
fn a_pretrained_backbone_starts_a_skills_training_and_a_mismatch_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = run_ok(
        d,
        &[
            "pretrain",
            "--out",
            "pre",
            "--scenes",
            "8",
            "--epochs",
            "1",
            "--preset",
            "tiny",
            "--size",
            "32",
            "--batch-size",
            "4",
            "--quiet",
        ],
    );
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("pretrained tiny on"), "{text}");
    for f in ["model.safetensors", "config.json", "normalization.json"] {
        assert!(d.join("pre").join(f).is_file(), "{f}");
    }

    let sample = sample_mcap();
    let out = run_ok(d, &train_args(&sample, "pre", "tiny"));
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("trained side_grasp"), "{text}");
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("lib/side_grasp/skill.json")).unwrap(),
    )
    .unwrap();
    // A refit readout, when kept, read the network's features only.
    if !meta["readout"].is_null() {
        assert_eq!(
            meta["readout"]["gss_in_readout"], false,
            "{}",
            meta["readout"]
        );
    }

    // The backbone is tiny; a small skill cannot start from it.
    let err = refused(d, &train_args(&sample, "pre", "small"));
    assert!(err.contains("pre") && err.contains("architecture"), "{err}");

    // A folder that is no checkpoint.
    std::fs::create_dir(d.join("empty")).unwrap();
    let err = refused(d, &train_args(&sample, "empty", "tiny"));
    assert!(err.contains("empty") && !err.contains("panicked"), "{err}");

    // The shipped backbone is `small` at 128²: a tiny skill at 32² is refused, naming it; its
    // own architecture trains and says where it started.
    let err = refused(d, &train_args(&sample, "shipped", "tiny"));
    assert!(
        err.contains("shipped") && err.contains("architecture"),
        "{err}"
    );
    let mut args = train_args(&sample, "shipped", "small");
    let size = args.iter().position(|a| *a == "32").unwrap();
    args[size] = "128";
    let lib = args.iter().position(|a| *a == "lib").unwrap();
    args[lib] = "lib2";
    let out = run_ok(d, &args);
    assert!(String::from_utf8_lossy(&out.stdout).contains("trained side_grasp"));
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(d.join("lib2/side_grasp/skill.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(meta["backbone"], "shipped");
}
