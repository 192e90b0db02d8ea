//! The bad-input suite: a corpus of malformed files for every subcommand that reads one. Each
//! case must exit non-zero with an `error:` line that names the file (or the field) at fault,
//! and never panic. The corpus is made here, from the committed sample recording and a skill
//! library trained in a few seconds, so every case is a real file of the kind a user might hand
//! the tool by mistake.

use rgmp_tests::{rgmp, run_ok};
use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// Bytes that are no format at all.
const NOISE: &[u8] = b"\x00\x17\xffnot a file of any kind\xfe\x01\x02";

fn sample_mcap() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/fanta_side_grasp.mcap")
}

/// A folder with the corpus and a good skill library (`lib/`), shared by the cases.
fn corpus() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let d = dir.as_path();
        let sample = sample_mcap();
        run_ok(
            d,
            &[
                "train",
                "--demos",
                sample.to_str().unwrap(),
                "--skill",
                "side_grasp",
                "--out",
                "lib",
                "--preset",
                "tiny",
                "--size",
                "32",
                "--epochs",
                "1",
                "--quiet",
            ],
        );
        run_ok(
            d,
            &[
                "scene",
                "--seed",
                "4",
                "--objects",
                "fanta,cup",
                "--width",
                "160",
                "--height",
                "120",
                "--out",
                "good.png",
                "--json",
                "scene.json",
            ],
        );
        let w = |name: &str, bytes: &[u8]| std::fs::write(d.join(name), bytes).unwrap();
        // Recordings.
        let mcap = std::fs::read(&sample).unwrap();
        w("noise.mcap", NOISE);
        w("empty.mcap", b"");
        w("magic_only.mcap", &mcap[..8]);
        let mut flipped = mcap.clone();
        for i in (100..flipped.len()).step_by(97) {
            flipped[i] ^= 0x5a;
        }
        w("flipped.mcap", &flipped);
        // Images.
        w("text.png", b"this is not a png\n");
        w("empty.png", b"");
        let png = std::fs::read(d.join("good.png")).unwrap();
        w("cut.png", &png[..png.len() / 2]);
        // A valid PNG whose header claims 100000 x 100000 pixels (CRC fixed up).
        let mut huge = png.clone();
        huge[16..20].copy_from_slice(&100_000u32.to_be_bytes());
        huge[20..24].copy_from_slice(&100_000u32.to_be_bytes());
        let crc = crc32fast::hash(&huge[12..29]);
        huge[29..33].copy_from_slice(&crc.to_be_bytes());
        w("huge.png", &huge);
        image::GrayImage::new(7, 5)
            .save(d.join("small_depth.png"))
            .unwrap();
        // Rules.
        w("syntax.toml", b"[[rule]\nname = ");
        w(
            "fields.toml",
            b"[[rule]]\nname = \"r\"\nskill = \"juggle\"\n",
        );
        // Cameras.
        w("camera_noise.json", NOISE);
        w("camera_fields.json", br#"{"fx": "wide"}"#);
        // GMM inputs.
        w("letters.csv", b"a,b,c\n1,2,x\n");
        w("ragged.csv", b"1,2,3\n4,5\n");
        w("gmm_noise.json", NOISE);
        w(
            "rows.csv",
            b"0.1,0.2,0.3,0.4,0.5,0.6\n0.2,0.1,0.3,0.5,0.4,0.6\n",
        );
        // ONNX.
        w("model.onnx", NOISE);
        // Skill libraries broken one file at a time.
        for (name, file, bytes) in [
            ("lib_config", "config.json", &b"{\"stages\": "[..]),
            ("lib_norm", "normalization.json", &b"[1, 2"[..]),
            ("lib_gmm", "gmm.json", &b"{\"weights\": [1.0]}"[..]),
            ("lib_meta", "skill.json", NOISE),
            (
                "lib_weights",
                "model.safetensors",
                &b"\xff\xff\xff\xff\xff\xff\xff\x7f{"[..],
            ),
        ] {
            copy_dir(&d.join("lib/side_grasp"), &d.join(name).join("side_grasp"));
            w(&format!("{name}/side_grasp/{file}"), bytes);
        }
        // A checkpoint whose weights hold a NaN: the header is intact, one value is not.
        copy_dir(&d.join("lib/side_grasp"), &d.join("lib_nan/side_grasp"));
        let st = d.join("lib_nan/side_grasp/model.safetensors");
        let mut bytes = std::fs::read(&st).unwrap();
        let header = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        let at = 8 + header;
        bytes[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
        std::fs::write(&st, bytes).unwrap();
        dir
    })
}

fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        std::fs::copy(e.path(), to.join(e.file_name())).unwrap();
    }
}

/// Runs one case: it must fail cleanly with an `error:` line that contains `names`.
fn refuses(args: &[&str], names: &str) -> Result<(), String> {
    let out = rgmp(corpus())
        .args(args)
        .output()
        .map_err(|e| e.to_string())?;
    let stderr = String::from_utf8_lossy(&out.stderr);
    let case = format!("rgmp {}", args.join(" "));
    if out.status.success() {
        return Err(format!("{case}: exited 0\n{stderr}"));
    }
    if stderr.contains("panicked") {
        return Err(format!("{case}: panicked\n{stderr}"));
    }
    let Some(line) = stderr.lines().find(|l| l.starts_with("error:")) else {
        return Err(format!("{case}: no `error:` line\n{stderr}"));
    };
    if !line.contains(names) {
        return Err(format!("{case}: the error does not name {names:?}: {line}"));
    }
    Ok(())
}

#[test]
fn every_malformed_input_is_refused_with_an_error_naming_it() {
    let img = ["--instruction", "I want Fanta", "--image"];
    let gss = |rest: &[&'static str]| -> Vec<&'static str> {
        let mut v = vec!["gss"];
        v.extend(img);
        v.extend(rest);
        v
    };
    let run = |lib: &'static str, image: &'static str| -> Vec<&'static str> {
        let mut v = vec!["run"];
        v.extend(img);
        v.extend([image, "--skills", lib]);
        v
    };
    let cases: Vec<(Vec<&str>, &str)> = vec![
        // Recordings: info, recover and train read them.
        (
            vec!["demos", "recover", "noise.mcap", "--out", "x.mcap"],
            "noise.mcap",
        ),
        (
            vec!["demos", "recover", "empty.mcap", "--out", "x.mcap"],
            "empty.mcap",
        ),
        (
            vec![
                "train",
                "--demos",
                "noise.mcap",
                "--skill",
                "side_grasp",
                "--out",
                "o",
            ],
            "noise.mcap",
        ),
        (
            vec![
                "train",
                "--demos",
                "empty.mcap",
                "--skill",
                "side_grasp",
                "--out",
                "o",
            ],
            "empty.mcap",
        ),
        (
            vec![
                "train",
                "--demos",
                "magic_only.mcap",
                "--skill",
                "side_grasp",
                "--out",
                "o",
            ],
            "magic_only.mcap",
        ),
        (
            vec![
                "train",
                "--demos",
                "flipped.mcap",
                "--skill",
                "side_grasp",
                "--out",
                "o",
            ],
            "flipped.mcap",
        ),
        (
            vec![
                "train",
                "--demos",
                "missing.mcap",
                "--skill",
                "side_grasp",
                "--out",
                "o",
            ],
            "missing.mcap",
        ),
        // Images, depth, camera, rules, YOLO for gss.
        (gss(&["text.png"]), "text.png"),
        (gss(&["empty.png"]), "empty.png"),
        (gss(&["cut.png"]), "cut.png"),
        (gss(&["huge.png"]), "huge.png"),
        (gss(&["missing.png"]), "missing.png"),
        (
            gss(&["good.png", "--depth", "small_depth.png"]),
            "small_depth.png",
        ),
        (gss(&["good.png", "--depth", "text.png"]), "text.png"),
        (
            gss(&["good.png", "--camera", "camera_noise.json"]),
            "camera_noise.json",
        ),
        (
            gss(&["good.png", "--camera", "camera_fields.json"]),
            "camera_fields.json",
        ),
        (gss(&["good.png", "--rules", "syntax.toml"]), "syntax.toml"),
        (gss(&["good.png", "--rules", "fields.toml"]), "fields.toml"),
        (gss(&["good.png", "--yolo", "model.onnx"]), "model.onnx"),
        // GMM files.
        (
            vec![
                "gmm",
                "fit",
                "--csv",
                "letters.csv",
                "--k",
                "2",
                "--out",
                "g.json",
            ],
            "letters.csv",
        ),
        (
            vec![
                "gmm",
                "fit",
                "--csv",
                "ragged.csv",
                "--k",
                "2",
                "--out",
                "g.json",
            ],
            "ragged.csv",
        ),
        (
            vec![
                "gmm",
                "score",
                "--model",
                "gmm_noise.json",
                "--csv",
                "rows.csv",
            ],
            "gmm_noise.json",
        ),
        (
            vec![
                "gmm",
                "snap",
                "--model",
                "gmm_noise.json",
                "--csv",
                "rows.csv",
            ],
            "gmm_noise.json",
        ),
        // Skill libraries, one broken file each, and a bad image against a good library.
        (run("lib_config", "good.png"), "config.json"),
        (run("lib_norm", "good.png"), "normalization.json"),
        (run("lib_gmm", "good.png"), "gmm.json"),
        (run("lib_meta", "good.png"), "skill.json"),
        (run("lib_weights", "good.png"), "model.safetensors"),
        (run("lib_nan", "good.png"), "model.safetensors"),
        (run("no_such_lib", "good.png"), "no_such_lib"),
        (run("lib", "text.png"), "text.png"),
        (run("lib", "huge.png"), "huge.png"),
        (
            vec![
                "eval",
                "--skills",
                "lib_gmm",
                "--objects",
                "fanta",
                "--trials",
                "1",
                "--seed",
                "0",
            ],
            "gmm.json",
        ),
    ];
    let failures: Vec<String> = cases
        .iter()
        .filter_map(|(args, names)| refuses(args, names).err())
        .collect();
    assert!(
        failures.is_empty(),
        "{} of {} bad inputs were not refused cleanly:\n\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n\n")
    );
}
