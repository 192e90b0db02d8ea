//! Kill tests: SIGKILL a long job at spread-out points and check that nothing is lost but the
//! piece in progress. A killed `rgmp train` leaves either no skill folder or one that loads
//! (never a half-written one); a killed `rgmp collect` leaves a recording whose finished
//! episodes `rgmp demos recover` keeps.

use rgmp_tests::{rgmp, rgmp_bin, run_ok};
use std::io::Read as _;
use std::path::Path;
use std::process::Stdio;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Starts `rgmp ARGS` in `dir` and SIGKILLs it as soon as `when(stderr so far)` holds; true
/// if it was killed before it finished. Kill points follow the job's own progress (its log
/// lines, the files it writes), not the clock, so a slow or busy machine does not move them.
fn kill_when(dir: &Path, args: &[&str], when: impl Fn(&str) -> bool) -> bool {
    let mut child = rgmp(dir)
        .args(args)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("spawn rgmp");
    let log = Arc::new(Mutex::new(String::new()));
    let mut stderr = child.stderr.take().unwrap();
    let sink = Arc::clone(&log);
    let reader = std::thread::spawn(move || {
        let mut buf = [0u8; 4096];
        while let Ok(n) = stderr.read(&mut buf) {
            if n == 0 {
                break;
            }
            sink.lock()
                .unwrap()
                .push_str(&String::from_utf8_lossy(&buf[..n]));
        }
    });
    let deadline = Instant::now() + Duration::from_secs(300);
    let killed = loop {
        if child.try_wait().unwrap().is_some() {
            break false;
        }
        if when(&log.lock().unwrap()) {
            child.kill().unwrap(); // SIGKILL on Unix
            break true;
        }
        assert!(Instant::now() < deadline, "rgmp {args:?} ran for 5 minutes");
        std::thread::sleep(Duration::from_micros(300));
    };
    child.wait().unwrap();
    reader.join().unwrap();
    killed
}

#[test]
fn a_killed_train_leaves_no_half_written_skill_folder() {
    let _ = rgmp_bin();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let demos = Path::new(env!("CARGO_MANIFEST_DIR")).join("../recordings/fanta_side_grasp.mcap");
    let demos = demos.to_str().unwrap();
    let args = [
        "train",
        "--demos",
        demos,
        "--skill",
        "side_grasp",
        "--out",
        "lib",
        "--preset",
        "tiny",
        "--size",
        "32",
        "--epochs",
        "4",
    ];
    let lib = d.join("lib");
    let loads = |when: &str| {
        if lib.join("side_grasp").exists() {
            if let Err(e) = rgmp::skills::SkillLibrary::load(&lib) {
                panic!("after a kill {when}, the skill folder does not load: {e}");
            }
        }
    };
    // Before any folder exists: a kill mid-training leaves none.
    assert!(kill_when(d, &args, |log| log.contains("epoch   2/")));
    assert!(
        !lib.join("side_grasp").exists(),
        "a killed first run left a folder"
    );
    run_ok(d, &args);
    loads("(none: a full run)");
    // With a finished folder in place: kills during training, and while the new folder is
    // being written (the temporary folder beside it exists), leave the old or the new one.
    let mut killed = 0;
    for epoch in 1..=4 {
        let line = format!("epoch {epoch:>3}/");
        killed += usize::from(kill_when(d, &args, |log| log.contains(&line)));
        loads(&format!("after epoch {epoch}"));
    }
    let saving = || {
        std::fs::read_dir(&lib).unwrap().any(|e| {
            let name = e.unwrap().file_name();
            name.to_string_lossy().starts_with(".side_grasp.")
        })
    };
    for _ in 0..5 {
        killed += usize::from(kill_when(d, &args, |_| saving()));
        loads("while saving");
    }
    assert!(
        killed >= 4,
        "only {killed} of 9 runs were killed before they ended"
    );
}

#[test]
fn a_killed_collect_keeps_every_finished_episode() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = [
        "collect",
        "--skill",
        "lift_up",
        "--object",
        "squashed_coke",
        "--episodes",
        "60",
        "--seed",
        "3",
        "--width",
        "320",
        "--height",
        "240",
        "--no-depth",
        "--out",
        "c.mcap",
        "--quiet",
    ];
    run_ok(d, &args);
    let full = std::fs::metadata(d.join("c.mcap")).unwrap().len();
    std::fs::remove_file(d.join("c.mcap")).unwrap();
    let mut killed = 0;
    for (i, frac) in [0.2, 0.5, 0.8].into_iter().enumerate() {
        let _ = std::fs::remove_file(d.join("c.mcap"));
        let file = d.join("c.mcap");
        let grown =
            |_: &str| std::fs::metadata(&file).is_ok_and(|m| m.len() as f64 > frac * full as f64);
        if !kill_when(d, &args, grown) {
            continue;
        }
        killed += 1;
        let fixed = format!("fixed{i}.mcap");
        run_ok(d, &["demos", "recover", "c.mcap", "--out", &fixed]);
        let out = run_ok(d, &["demos", "info", &fixed, "--json"]);
        let info: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
        let episodes = info["episodes"].as_array().map_or(0, Vec::len);
        // Episodes are flushed one by one: a file past a fifth of its full size holds finished
        // ones, and the one being written when the kill came is not among them.
        let expect = (frac * 60.0 * 0.8) as usize;
        assert!(
            (expect.max(1)..60).contains(&episodes),
            "killed at {frac} of the file, recovered {episodes} of 60 (expected at least {expect})"
        );
    }
    assert!(
        killed >= 2,
        "only {killed} of 3 runs were killed before they ended"
    );
}
