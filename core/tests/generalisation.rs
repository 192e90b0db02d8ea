//! The paper's Table 2 protocol (`tb:grasp`): `side_grasp` trained on 40 Fanta demonstrations
//! only, evaluated on Fanta and on three objects it never saw (Coke, spray, hand), 20 trials
//! each, in physics, with GSS masks and the nominal camera. ARGN (the demo's settings: the
//! network's own readout, from the shipped backbone) and the `mask-poly` baseline on the same
//! demonstrations and scenes. The paper: 0.98 / 0.78 / 0.81 /
//! 0.90. Slow (several minutes on 2 cores): behind `#[ignore]`.
//!
//! ```text
//! cargo test --release -p rgmp --test generalisation -- --ignored --nocapture
//! ```
//!
//! With `RGMP_TABLE2_TRACES=DIR` every trial and its trace go to `DIR/<method>.jsonl`.

use rgmp::collect::{collect, CollectConfig, Distractors};
use rgmp::eval::{evaluate, EvalReport, Protocol};
use rgmp::gss::Gss;
use rgmp::library::LibraryBuild;
use rgmp::pipeline::Rgmp;
use rgmp::record::{read_episodes, EpisodeFilter, Recorder};
use rgmp::robot::Robot;
use rgmp::scene::OBJECT_NAMES;
use rgmp::skills::{demo_samples, train_skill, Method, SkillLibrary};
use rgmp::Skill;

const OBJECTS: [&str; 4] = ["fanta", "coke", "spray", "hand"];

fn run(method: Method, library: SkillLibrary) -> EvalReport {
    let rgmp = Rgmp::new(Gss::offline(), library, Robot::default_arm().unwrap());
    let mut protocol = Protocol::new(&OBJECTS, 20, 7_000);
    protocol.keep_trials = false;
    // RGMP_TABLE2_TRACES=DIR: every trial with its trace, one JSON line each, to
    // DIR/<method>.jsonl (for looking into the misses).
    let traces_dir = std::env::var_os("RGMP_TABLE2_TRACES").map(std::path::PathBuf::from);
    let mut lines: Vec<String> = Vec::new();
    let report = evaluate(&rgmp, &protocol, |trial, trace| {
        if traces_dir.is_some() {
            let line = serde_json::json!({ "trial": trial, "trace": trace });
            lines.push(line.to_string());
        }
    })
    .unwrap();
    if let Some(dir) = traces_dir {
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join(format!("{method}.jsonl")), lines.join("\n")).unwrap();
    }
    println!(
        "{method}, trained on 40 fanta side grasps:\n{}",
        report.table()
    );
    report
}

#[test]
#[ignore = "minutes: the paper's Table 2 protocol (run with --release -- --ignored)"]
fn side_grasp_trained_on_fanta_generalises_to_unseen_objects() {
    let dir = tempfile::tempdir().unwrap();
    let robot = Robot::default_arm().unwrap();
    let mcap = dir.path().join("fanta.mcap");
    let mut cfg = CollectConfig::new(Skill::SideGrasp, &["fanta"], 40, 9_100_000);
    cfg.distractors = Distractors::Random {
        pool: OBJECT_NAMES.iter().map(|s| s.to_string()).collect(),
        max: 2,
    };
    cfg.depth = true;
    let mut rec = Recorder::create(&mcap).unwrap();
    collect(&robot, &cfg, &mut rec, |_, _| {}).unwrap();
    rec.finish().unwrap();
    let episodes = read_episodes(&mcap, &EpisodeFilter::default().skill(Skill::SideGrasp)).unwrap();
    let data = demo_samples(
        &episodes,
        Some(&Gss::offline()),
        Some(&rgmp::calib::TableEdges::SIMULATED),
    );
    assert!(data.samples.len() >= 38, "{} samples", data.samples.len());
    assert_eq!(data.objects, vec!["fanta".to_string()]);

    let build = LibraryBuild::default_demo(dir.path(), 1);
    let mut acc = Vec::new();
    for method in [Method::Argn, Method::MaskPoly] {
        let model = train_skill(
            &robot,
            Skill::SideGrasp,
            &data.samples,
            &data.objects,
            &[mcap.display().to_string()],
            &build.training(method),
        )
        .unwrap();
        println!("{method} regresses {}", model.meta.target_space.describe());
        if let Some(out) = std::env::var_os("RGMP_TABLE2_TRACES") {
            let out = std::path::Path::new(&out).join(format!("{method}-skill"));
            model.save(&out).unwrap();
        }
        let library = SkillLibrary::from_models(dir.path(), vec![model]);
        let report = run(method, library);
        acc.push((method, report));
    }
    // RGMP_TABLE2_INIT=CKPT: also ARGN as the demo trains it but started from another
    // backbone, CKPT (`rgmp pretrain`), printed beside the others; not asserted, it is not
    // the default.
    if let Some(init) = std::env::var_os("RGMP_TABLE2_INIT") {
        let mut training = build.training(Method::Argn);
        training.init = Some(rgmp::argn::pretrain::Backbone::Folder(init.into()));
        let model = train_skill(
            &robot,
            Skill::SideGrasp,
            &data.samples,
            &data.objects,
            &[mcap.display().to_string()],
            &training,
        )
        .unwrap();
        println!(
            "ARGN, the network's readout alone from a pretrained backbone: {}",
            rgmp::skills::readout_summary(model.meta.readout.as_ref())
        );
        run(
            Method::Argn,
            SkillLibrary::from_models(dir.path(), vec![model]),
        );
    }
    let (_, argn) = &acc[0];
    let rate = |o: &str| {
        let s = argn.objects.iter().find(|x| x.object == o).unwrap();
        s.acc.value
    };
    assert!(rate("fanta") >= 0.9, "ARGN on fanta: {}", rate("fanta"));
    for o in ["coke", "spray", "hand"] {
        assert!(rate(o) >= 0.8, "ARGN on the unseen {o}: {}", rate(o));
    }
}
