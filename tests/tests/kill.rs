//! Kill tests: SIGKILL a long job at spread-out points and check that nothing is lost but the
//! piece in progress. A killed `rgmp train` leaves either no skill folder or one that loads
//! (never a half-written one); a killed `rgmp collect` leaves a recording whose finished
//! episodes `rgmp demos recover` keeps; a killed `rgmp demo` resumes with `--resume` without
//! redoing the skills it trained or the demonstrations it recorded; a killed `rgmp paper`
//! resumes without redoing the cells, models or recordings it finished, and ends with the
//! tables an uninterrupted run writes.

use rgmp_tests::{rgmp, rgmp_bin, run_err, run_ok};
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

#[test]
fn a_killed_demo_resumes_without_redoing_finished_work() {
    let _ = rgmp_bin();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = [
        "demo",
        "--no-window",
        "--quick",
        "--out",
        "demo",
        "--demos",
        "8",
        "--epochs",
        "2",
        "--trials",
        "1",
        "--objects",
        "fanta,tissue,coke",
    ];
    let resume: Vec<&str> = args.iter().copied().chain(["--resume"]).collect();
    let out = d.join("demo");
    let skill_json = |s: &str| std::fs::read(out.join("skills").join(s).join("skill.json"));
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();

    // Kill point 1: lift_up's training has started, so side_grasp is trained and lift_up's
    // demonstrations are recorded.
    assert!(kill_when(d, &args, |log| log.contains("[demo] training lift_up")));
    let side = skill_json("side_grasp").expect("side_grasp was saved before lift_up started");
    let lift_demos = std::fs::read(out.join("demos/lift_up.mcap")).unwrap();
    assert!(
        skill_json("top_pinch").is_err(),
        "top_pinch trained before the kill"
    );
    assert!(!out.join("eval.json").exists());
    // Other settings than the interrupted run's are refused, naming the field.
    let changed: Vec<&str> = resume
        .iter()
        .map(|&a| if a == "2" { "3" } else { a })
        .collect();
    let refused = run_err(d, &changed);
    assert!(
        refused.contains("build.json") && refused.contains("epochs 2"),
        "{refused}"
    );
    let log = stderr(&run_ok(d, &resume));
    for kept in [
        "side_grasp: kept the trained skill",
        "lift_up: kept the recorded demonstrations",
        "[demo] training lift_up",
        "[demo] collecting top_pinch",
        "[demo] training top_pinch",
    ] {
        assert!(log.contains(kept), "no {kept:?} in the resumed run:\n{log}");
    }
    for redone in [
        "collecting side_grasp",
        "training side_grasp",
        "collecting lift_up",
    ] {
        assert!(
            !log.contains(redone),
            "the resumed run redid {redone:?}:\n{log}"
        );
    }
    assert_eq!(
        skill_json("side_grasp").unwrap(),
        side,
        "side_grasp rewritten"
    );
    assert_eq!(
        std::fs::read(out.join("demos/lift_up.mcap")).unwrap(),
        lift_demos
    );
    let complete = |when: &str| {
        let lib = rgmp::skills::SkillLibrary::load(&out.join("skills"))
            .unwrap_or_else(|e| panic!("{when}: the skills do not load: {e}"));
        assert_eq!(lib.skills().count(), 3, "{when}");
        let eval: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("eval.json")).unwrap()).unwrap();
        assert!(eval.is_object(), "{when}: eval.json {eval}");
        for f in ["report.md", "demo.rrd", "eval-traces.jsonl"] {
            assert!(out.join(f).is_file(), "{when}: no {f}");
        }
        let traces = std::fs::read_to_string(out.join("eval-traces.jsonl")).unwrap();
        assert_eq!(
            traces.lines().count(),
            3,
            "{when}: one trace line per trial"
        );
    };
    complete("after resuming from kill point 1");

    // Kill point 2: during the evaluation of a fresh run (every skill trained). The resumed
    // run trains and records nothing and only evaluates.
    let eval_started = |log: &str| log.contains("[demo] fanta ");
    if kill_when(d, &args, eval_started) {
        assert!(
            !out.join("eval.json").exists(),
            "a fresh run kept the old eval.json"
        );
        let log = stderr(&run_ok(d, &resume));
        assert!(log.contains("every skill kept"), "{log}");
        assert!(
            !log.contains("collecting") && !log.contains("training"),
            "{log}"
        );
        complete("after resuming from kill point 2");
    }

    // A finished run resumed: nothing is redone or rewritten.
    let eval = std::fs::read(out.join("eval.json")).unwrap();
    let o = run_ok(d, &resume);
    assert!(
        String::from_utf8_lossy(&o.stdout).contains("nothing to resume"),
        "{}",
        String::from_utf8_lossy(&o.stdout)
    );
    assert!(!stderr(&o).contains("collecting") && !stderr(&o).contains("training"));
    assert_eq!(std::fs::read(out.join("eval.json")).unwrap(), eval);
}

#[test]
fn a_killed_paper_resumes_without_redoing_finished_cells() {
    let _ = rgmp_bin();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let args = |out: &'static str| -> Vec<&'static str> {
        vec![
            "paper", "--quick", "--demos", "4", "--epochs", "1", "--trials", "1", "--tables",
            "2,4", "--out", out,
        ]
    };
    // The reference: one uninterrupted run.
    run_ok(d, &args("whole"));
    let whole = std::fs::read_to_string(d.join("whole/paper.md")).unwrap();

    let cut = args("cut");
    let resume: Vec<&str> = cut.iter().copied().chain(["--resume"]).collect();
    let stderr = |o: &std::process::Output| String::from_utf8_lossy(&o.stderr).into_owned();
    // Kill points along the run: while recording, while training, while evaluating, and
    // right after a cell was written. Each resumed run is killed at the next one.
    let points = [
        "recording",
        "training fanta-transformer",
        "evaluating t2/diffusion",
        "evaluating t4/no-rope",
    ];
    let mut killed = 0;
    for (i, point) in points.iter().enumerate() {
        let a: &[&str] = if i == 0 { &cut } else { &resume };
        killed += usize::from(kill_when(d, a, |log| log.contains(point)));
    }
    assert!(
        killed >= 3,
        "only {killed} of {} runs were killed",
        points.len()
    );
    let cells = d.join("cut/cells");
    let done: Vec<String> = std::fs::read_dir(&cells)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with("s0.json"))
        .collect();
    assert!(
        done.iter().any(|n| n.starts_with("t2__cnn")),
        "no finished cell kept: {done:?}"
    );
    let log = stderr(&run_ok(d, &resume));
    for name in &done {
        let id = name.trim_end_matches(".json").replace("__", "/");
        assert!(
            !log.contains(&format!("evaluating {id}")),
            "the resumed run redid {id}:\n{log}"
        );
    }
    assert!(!log.contains("recording"), "recorded again:\n{log}");
    assert_eq!(
        std::fs::read_to_string(d.join("cut/paper.md")).unwrap(),
        whole,
        "the resumed run's tables differ from an uninterrupted run's"
    );
}
