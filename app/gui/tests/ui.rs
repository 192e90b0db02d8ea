//! UI tests: the real app in egui_kittest with the wgpu renderer (lavapipe in CI), driven by
//! its widgets and keys, asserting on the state. A tiny skill library is built once per run.

use egui::Key;
use egui_kittest::kittest::Queryable;
use egui_kittest::{Harness, SnapshotOptions, SnapshotResults};
use rgmp::robot::Robot;
use rgmp_gui::headless::{harness, type_instruction, wait};
use rgmp_gui::state::{
    Action, Library, RecordAction, RecordEvent, RerunOf, Tab, TeleopAction, LABEL_TOLERANCE_DEG,
};
use rgmp_gui::{AppOptions, RgmpApp};
use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

/// A skill library (tiny network, 8 demonstrations, 3 epochs per skill), built once.
fn library() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = tempfile::tempdir().unwrap().keep();
        let mut cfg = rgmp::library::LibraryBuild::quick(&dir, 7);
        cfg.demos_per_skill = 8;
        cfg.epochs = 3;
        let robot = Robot::default_arm().unwrap();
        let skills = dir.join("skills");
        let (lib, _) =
            rgmp::library::build_library(&cfg, &robot, &rgmp::gss::Gss::offline(), &skills, |_| {})
                .unwrap();
        lib.save(&skills).unwrap();
        skills
    })
}

fn app_with_skills() -> Harness<'static, RgmpApp> {
    let opts = AppOptions {
        skills: Some(library().to_path_buf()),
        seed: 1,
        ..Default::default()
    };
    let mut h = harness(&opts).unwrap();
    wait(&mut h, "the library", Duration::from_secs(120), |a| {
        !matches!(a.state.library, Library::Loading(_))
    })
    .unwrap();
    assert!(
        matches!(h.state().state.library, Library::Ready { .. }),
        "{:?}",
        h.state().state.library
    );
    h
}

fn app_without_skills() -> Harness<'static, RgmpApp> {
    let opts = AppOptions {
        skills: Some(PathBuf::from("/nonexistent/rgmp-skills")),
        seed: 1,
        ..Default::default()
    };
    let mut h = harness(&opts).unwrap();
    wait(
        &mut h,
        "the library to fail",
        Duration::from_secs(30),
        |a| !matches!(a.state.library, Library::Loading(_)),
    )
    .unwrap();
    h
}

fn stepped() -> Harness<'static, RgmpApp> {
    let mut h = app_with_skills();
    type_instruction(&mut h, "I want Fanta");
    wait(&mut h, "the trace", Duration::from_secs(120), |a| {
        a.state.step_running.is_none()
    })
    .unwrap();
    h
}

#[test]
fn typing_an_instruction_and_enter_yields_a_trace_in_the_panels() {
    let mut h = stepped();
    let s = &h.state().state;
    assert_eq!(s.step_error, None);
    let t = s.trace.clone().expect("a trace");
    assert_eq!(t.instruction, "I want Fanta");
    assert_eq!(t.gss.target.label, "fanta");
    assert_eq!(t.skill, rgmp::Skill::SideGrasp);
    assert!(
        t.truth.is_some(),
        "the scene has the fanta: the trace is scored"
    );
    // The panels show it.
    h.state_mut().state.apply(Action::Tab(Tab::Gss));
    h.run_steps(2);
    h.get_by_label("fired rule");
    h.get_by_label(&format!("fanta (score {:.2})", t.gss.target.score));
    h.state_mut().state.apply(Action::Tab(Tab::Argn));
    h.run_steps(2);
    h.get_by_label("a_in (ARGN)");
    h.state_mut().state.apply(Action::Tab(Tab::Gmm));
    h.run_steps(2);
    h.get_by_label("Mahalanobis distance of a_in to each component");
    // The GMM switch re-runs only the refinement.
    h.get_by_label("snap").click();
    h.run_steps(2);
    let s = &h.state().state;
    let r = s.refinement().unwrap();
    assert_eq!(r.mode, rgmp::gmm::RefineMode::Snap);
    let model = s.pipeline.as_ref().unwrap().skills.get(t_skill(s)).unwrap();
    let mean = model.gmm.mean(r.component);
    assert_eq!(&r.refined[..], mean, "snap puts a* on the nearest mean");
}

fn t_skill(s: &rgmp_gui::state::AppState) -> rgmp::Skill {
    s.trace.as_ref().unwrap().skill
}

#[test]
fn a_jog_key_moves_that_joint_and_stops_at_its_limit() {
    let mut h = app_without_skills();
    let robot = Robot::default_arm().unwrap();
    let start = h.state().state.teleop.joints;
    h.key_press(Key::Num6);
    h.step();
    assert_eq!(h.state().state.teleop.selected, 5);
    h.key_down(Key::Plus);
    h.run_steps(30);
    h.key_up(Key::Plus);
    h.step();
    let q = h.state().state.teleop.joints;
    assert!(q.0[5] > start.0[5] + 0.05, "{:?} -> {:?}", start, q);
    for i in 0..5 {
        assert_eq!(q.0[i], start.0[i], "joint {} moved", i + 1);
    }
    // Full speed until the limit; it must stop there, never past.
    h.state_mut()
        .state
        .apply(Action::Teleop(TeleopAction::JointSpeed(90.0)));
    let upper = robot.limits()[5].upper;
    h.key_down(Key::Plus);
    for _ in 0..600 {
        h.step();
        assert!(h.state().state.teleop.joints.0[5] <= upper + 1e-12);
    }
    h.key_up(Key::Plus);
    h.step();
    let t = &h.state().state.teleop;
    assert!(
        (t.joints.0[5] - upper).abs() < 1e-9,
        "{} vs {upper}",
        t.joints.0[5]
    );
    assert_eq!(t.at_limit, Some(5));
    assert!(
        t.message.as_deref().unwrap_or("").contains("limit"),
        "{:?}",
        t.message
    );
}

#[test]
fn space_stops_motion_until_reset() {
    let mut h = app_without_skills();
    let robot = Robot::default_arm().unwrap();
    let mut to = robot.home();
    to.0[0] += 0.8;
    h.state_mut().state.teleop.go_to(&robot, "test", &to);
    h.run_steps(10);
    let moving = h.state().state.teleop.joints;
    assert!(moving.0[0] > robot.home().0[0], "the move started");
    h.key_press(Key::Space);
    h.step();
    let frozen = h.state().state.teleop.joints;
    h.key_down(Key::Minus);
    h.run_steps(30);
    h.key_up(Key::Minus);
    let t = &h.state().state.teleop;
    assert!(t.estop);
    assert!(t.path.is_none());
    assert_eq!(t.joints, frozen, "nothing moves under the e-stop");
    h.state_mut().state.apply(Action::Tab(Tab::Teleop));
    h.run_steps(2);
    h.get_by_label("ENGAGED");
    h.get_by_label("Reset e-stop").click();
    h.step();
    assert!(!h.state().state.teleop.estop);
}

#[test]
fn a_colliding_move_is_refused() {
    let mut h = app_without_skills();
    h.state_mut()
        .state
        .apply(Action::Teleop(TeleopAction::CartSpeed(250.0)));
    h.key_down(Key::F);
    let start = Instant::now();
    while h.state().state.teleop.refusals == 0 && start.elapsed() < Duration::from_secs(60) {
        h.step();
    }
    h.key_up(Key::F);
    h.step();
    let s = &h.state().state;
    let t = &s.teleop;
    assert!(
        t.refusals > 0,
        "driving the TCP down never hit anything: {:?}",
        t.message
    );
    assert!(
        t.message
            .as_deref()
            .unwrap()
            .starts_with("refused: collision"),
        "{:?}",
        t.message
    );
    // The arm stayed where it was free.
    let hits = s
        .robot
        .collisions(&s.robot.fk(&t.joints, t.opening), &s.world, None);
    assert!(hits.is_empty(), "{hits:?}");
}

#[test]
fn a_recorded_episode_reads_back_with_the_recording_reader() {
    let mut h = app_without_skills();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("teleop.mcap");
    h.state_mut().state.apply(Action::Tab(Tab::Record));
    h.state_mut().state.apply(Action::Record(RecordAction::Path(
        path.display().to_string(),
    )));
    h.step();
    h.get_by_label("Start recording").click();
    h.step();
    assert!(h.state().state.record.session.is_some());
    h.key_press(Key::Num2);
    h.step();
    h.key_down(Key::Minus);
    h.run_steps(60); // one second at 60 frames/s
    h.key_up(Key::Minus);
    h.key_press(Key::G);
    h.step();
    let label = h.state().state.teleop.joints;
    h.run_steps(5);
    // The test's clock runs faster than real time, so the frame queue can fill; the requests
    // it refused are counted (the real-time rate is the bench's check).
    let dropped = h
        .state()
        .state
        .record
        .session
        .as_ref()
        .map_or(0, |s| s.handle.dropped());
    h.key_press(Key::ArrowRight);
    h.run_steps(3);
    h.key_press(Key::Escape);
    wait(&mut h, "the file to finish", Duration::from_secs(60), |a| {
        a.state
            .record
            .last_file
            .as_ref()
            .is_some_and(|(_, n)| *n == 1)
            && a.state
                .record
                .message
                .as_deref()
                .is_some_and(|m| m.contains("finished"))
    })
    .unwrap();
    let eps = rgmp::record::read_episodes(&path, &Default::default()).unwrap();
    assert_eq!(
        eps.len(),
        1,
        "the second episode had no label and was dropped at Esc"
    );
    let e = &eps[0].episode;
    assert_eq!(e.label, label);
    assert_eq!(e.meta.object.as_deref(), Some("fanta"));
    assert_eq!(e.meta.skill, rgmp::Skill::SideGrasp);
    // 100 Hz joints and 30 Hz frames on the simulated clock over ~1.1 s.
    let secs = (e.joints.last().unwrap().stamp.nanos() - e.joints[0].stamp.nanos()) as f64 * 1e-9;
    assert!(secs > 0.9, "{secs}");
    let jhz = (e.joints.len() - 1) as f64 / secs;
    assert!((jhz - 100.0).abs() < 2.0, "{jhz} Hz");
    let fhz = (e.frames.len() + dropped) as f64 / secs;
    assert!(
        (fhz - 30.0).abs() < 2.0,
        "{fhz} Hz requested ({} frames recorded, {dropped} dropped)",
        e.frames.len()
    );
    assert!(
        e.frames.len() >= 15,
        "only {} of the requested frames were recorded ({dropped} dropped)",
        e.frames.len()
    );
    let info = rgmp::record::inspect(&path);
    assert!(
        info.finished && info.problems.is_empty(),
        "{:?}",
        info.problems
    );
}

#[test]
fn a_corrupt_mcap_in_the_timeline_shows_an_error_and_the_app_keeps_running() {
    let mut h = app_without_skills();
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("broken.mcap");
    std::fs::write(&bad, b"\x89MCAP0\r\n garbage garbage garbage").unwrap();
    h.state_mut().state.apply(Action::Tab(Tab::Timeline));
    h.step();
    h.get_by_label("file").click();
    h.step();
    h.get_by_label("file").type_text(&bad.display().to_string());
    h.step();
    h.get_by_label("Open").click();
    wait(&mut h, "the error", Duration::from_secs(30), |a| {
        a.state.timeline.error.is_some()
    })
    .unwrap();
    let e = h.state().state.timeline.error.clone().unwrap();
    assert!(e.contains("broken.mcap"), "{e}");
    assert!(h.state().state.timeline.opened.is_none());
    // Still running: tabs switch, keys move the arm.
    h.get_by_label("Teleop").click();
    h.step();
    assert_eq!(h.state().state.tab, Tab::Teleop);
    let before = h.state().state.teleop.joints;
    h.key_down(Key::Plus);
    h.run_steps(10);
    h.key_up(Key::Plus);
    assert_ne!(h.state().state.teleop.joints, before);
}

fn snapshot_options() -> SnapshotOptions {
    SnapshotOptions::new().threshold(2.0).max_failed_pixels(400)
}

#[test]
fn snapshots_of_the_main_panels() {
    // Deterministic panels only (no timings, no trained weights): GSS, camera, teleop.
    let mut h = stepped();
    let state_trace = h.state().state.trace.clone().unwrap();
    let mut app = RgmpApp::headless(&AppOptions {
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    app.state.trace = Some(state_trace);
    // Only what GSS decided (deterministic): no TCP points from the trained network.
    app.state.layers.tcp_points = false;
    app.state.trace_scene_id = app.state.scene_id;
    let mut p = Harness::builder()
        .with_size(egui::vec2(560.0, 900.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut RgmpApp| {
                rgmp_gui::panels::gss::show(&app.state, &mut app.cache, ui);
            },
            app,
        );
    let mut results = SnapshotResults::new();
    p.run_steps(2);
    p.snapshot_options("gss_panel", &snapshot_options());
    results.extend_harness(&mut p);
    let mut p = Harness::builder()
        .with_size(egui::vec2(700.0, 560.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut RgmpApp| {
                rgmp_gui::panels::camera::show(&app.state, &mut app.cache, ui);
            },
            p.into_state(),
        );
    p.run_steps(2);
    p.snapshot_options("camera_panel", &snapshot_options());
    results.extend_harness(&mut p);
    let mut p = Harness::builder()
        .with_size(egui::vec2(560.0, 760.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut RgmpApp| {
                rgmp_gui::panels::teleop::show(&app.state, &mut app.cache, ui);
            },
            p.into_state(),
        );
    p.run_steps(2);
    p.snapshot_options("teleop_panel", &snapshot_options());
    results.extend_harness(&mut p);
    h.step();
    results.unwrap();
}

/// The ARGN and GMM panels draw what the trained network says. To snapshot them the same on
/// any machine, the network's outputs are fixed: a_in is the expert's target plus a fixed
/// offset, the decay maps are fixed patterns; everything else is computed from them by core
/// (a* by the library's mixture, whose EM does not depend on the thread count; the physics
/// runs of a* and a_in; the explanations; the poses).
fn fixed_network_trace(app: &RgmpApp) -> rgmp::pipeline::Trace {
    let s = &app.state;
    let p = s.pipeline.as_ref().expect("a pipeline");
    let robot = &s.robot;
    let mut t = (**s.trace.as_ref().expect("a trace")).clone();
    let skill = t.skill;
    let expert = t
        .truth
        .as_ref()
        .and_then(|x| x.expert)
        .expect("the expert's target");
    let offsets_deg = [3.0, -2.0, 1.5, -4.0, 2.5, -1.0];
    t.a_in = robot.clamp(&rgmp::JointTarget(std::array::from_fn(|i| {
        expert.0[i] + f64::to_radians(offsets_deg[i])
    })));
    t.refinement = p
        .skills
        .get(skill)
        .unwrap()
        .refine(&t.a_in, rgmp::gmm::RefineMode::PROJECT)
        .unwrap();
    t.a_star = rgmp::JointTarget(std::array::from_fn(|i| t.refinement.refined[i]));
    t.tcp_a_in = robot.tcp(&t.a_in).translation.vector.into();
    t.tcp_a_star = robot.tcp(&t.a_star).translation.vector.into();
    let opening = rgmp::pipeline::skill_opening(robot, skill);
    t.poses.a_in = robot.fk(&t.a_in, opening);
    t.poses.a_star = robot.fk(&t.a_star, opening);
    t.decay_maps = (1..=3)
        .map(|stage| {
            let n = 32 >> (stage - 1);
            let mean = (0..n * n)
                .map(|k| {
                    let (x, y) = ((k % n) as f32 / n as f32, (k / n) as f32 / n as f32);
                    0.1 * stage as f32 + 0.5 * x * y + 0.2 * (6.0 * x).sin().abs()
                })
                .collect();
            rgmp::argn::DecayMap {
                stage,
                height: n,
                width: n,
                channels: 1,
                mean,
                per_channel: None,
            }
        })
        .collect();
    let scene = &s.scene;
    let object = scene.find("fanta").expect("the fanta is on the table");
    let truth = t.truth.as_mut().unwrap();
    let run = |q: &rgmp::JointTarget| {
        rgmp::physics::execute(scene, robot, object, skill, q, &p.config.physics).unwrap()
    };
    truth.execution = run(&t.a_star);
    truth.execution_a_in = run(&t.a_in);
    truth.explain = rgmp::eval::explain(scene, robot, object, skill, &t.a_star);
    truth.explain_a_in = rgmp::eval::explain(scene, robot, object, skill, &t.a_in);
    t
}

#[test]
fn snapshots_of_the_argn_and_gmm_panels() {
    let h = stepped();
    let trace = fixed_network_trace(h.state());
    let mut app = RgmpApp::headless(&AppOptions {
        seed: 1,
        ..Default::default()
    })
    .unwrap();
    // No pipeline: the ARGN header (training figures) stays out of the picture.
    app.state.gmm_views = h.state().state.gmm_views.clone();
    app.state.trace = Some(std::sync::Arc::new(trace));
    app.state.trace_scene_id = app.state.scene_id;
    // The state the panels read is what the trace says.
    assert_eq!(app.state.refinement().unwrap().mode.name(), "project");
    assert!(app.state.expert().is_some());
    let mut results = SnapshotResults::new();
    let mut p = Harness::builder()
        .with_size(egui::vec2(560.0, 620.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut RgmpApp| {
                rgmp_gui::panels::argn::show(&app.state, &mut app.cache, ui);
            },
            app,
        );
    p.run_steps(2);
    p.get_by_label("a_in (ARGN)");
    p.get_by_label("stage 1 (32×32) 0.100 … 0.697");
    p.snapshot_options("argn_panel", &snapshot_options());
    results.extend_harness(&mut p);
    let mut p = Harness::builder()
        .with_size(egui::vec2(560.0, 620.0))
        .wgpu()
        .build_ui_state(
            |ui, app: &mut RgmpApp| {
                rgmp_gui::panels::gmm::show(&app.state, &mut app.cache, ui);
            },
            p.into_state(),
        );
    p.run_steps(2);
    p.get_by_label("Mahalanobis distance of a_in to each component");
    p.snapshot_options("gmm_panel", &snapshot_options());
    results.extend_harness(&mut p);
    results.unwrap();
}

#[test]
fn a_recorded_frame_reruns_and_is_compared_with_the_stored_label() {
    let mut h = app_with_skills();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("teleop.mcap");
    // Record one episode by keys: jog joint 2, close the gripper (the label), save, stop.
    let s = &mut h.state_mut().state;
    s.apply(Action::Tab(Tab::Record));
    s.apply(Action::Record(RecordAction::Path(
        path.display().to_string(),
    )));
    s.apply(Action::Record(RecordAction::Start));
    h.key_press(Key::Num2);
    h.step();
    h.key_down(Key::Minus);
    h.run_steps(30);
    h.key_up(Key::Minus);
    h.key_press(Key::G);
    h.step();
    let label = h.state().state.teleop.joints;
    h.run_steps(3);
    h.key_press(Key::ArrowRight);
    h.step();
    h.key_press(Key::Escape);
    wait(&mut h, "the file to finish", Duration::from_secs(60), |a| {
        a.state
            .record
            .message
            .as_deref()
            .is_some_and(|m| m.contains("finished"))
    })
    .unwrap();
    // Open it in the timeline by its widgets.
    h.state_mut().state.apply(Action::Tab(Tab::Timeline));
    h.step();
    h.get_by_label("file").click();
    h.step();
    h.get_by_label("file")
        .type_text(&path.display().to_string());
    h.step();
    h.get_by_label("Open").click();
    wait(&mut h, "the recording", Duration::from_secs(30), |a| {
        !a.state.timeline.loading
    })
    .unwrap();
    assert_eq!(h.state().state.timeline.error, None);
    let ep = match &h.state().state.timeline.opened {
        Some(rgmp_gui::timeline::Opened::Recording { episodes, .. }) => episodes[0].episode.clone(),
        _ => panic!("not a recording"),
    };
    assert_eq!(ep.label, label);

    // The observation: the recorded image, instruction and depth.
    h.get_by_label("Re-run on the observation").click();
    wait(&mut h, "the re-run", Duration::from_secs(120), |a| {
        !a.state.timeline.comparing
    })
    .unwrap();
    let s = &h.state().state;
    assert_eq!(s.timeline.error, None);
    let c = s.timeline.comparison.clone().expect("a comparison");
    assert_eq!(
        c.of,
        RerunOf::Frame {
            episode: 0,
            frame: None
        }
    );
    let t = s.trace.clone().expect("the re-run's trace");
    assert_eq!(t.instruction, ep.meta.instruction);
    // The recorded image, corrected for the camera's mounting error as the skills were
    // trained on it.
    let nominal = ep
        .meta
        .provenance
        .camera
        .unwrap_or_else(|| rgmp::scene::Camera::head(ep.rgb.width(), ep.rgb.height()));
    let corrected = |rgb: &image::RgbImage, depth: Option<&[f32]>| {
        rgmp::calib::stabilize(rgb, depth, &nominal, &rgmp::calib::TableEdges::SIMULATED)
            .unwrap()
            .rgb
    };
    assert!(t.stabilization.is_some());
    assert_eq!(
        t.image,
        corrected(&ep.rgb, ep.depth.as_ref().map(|d| d.as_raw().as_slice())),
        "it ran on the recorded image"
    );
    assert!(s.observation.depth.is_some(), "with the recorded depth");
    assert!(s.observation_from.is_some());
    assert!(
        t.truth.is_none(),
        "a recorded image has no ground truth in the app"
    );
    let row = |what: &str| {
        c.lines
            .iter()
            .find(|l| l.0 == what)
            .unwrap_or_else(|| panic!("no {what} row in {:?}", c.lines))
            .clone()
    };
    let deg = |q: &rgmp::JointTarget| {
        q.to_degrees()
            .iter()
            .map(|v| format!("{v:.1}"))
            .collect::<Vec<_>>()
            .join(" ")
    };
    let (_, stored, rerun, same) = row("label vs a* (deg)");
    assert_eq!(stored, deg(&label));
    assert!(rerun.starts_with(&deg(&t.a_star)), "{rerun}");
    assert_eq!(
        same,
        label.max_abs_diff(&t.a_star).to_degrees() <= LABEL_TOLERANCE_DEG
    );
    let (_, stored, rerun, same) = row("skill");
    assert_eq!(stored, ep.meta.skill.to_string());
    assert_eq!(rerun, t.skill.to_string());
    assert_eq!(same, ep.meta.skill == t.skill);
    // The comparison is on screen.
    h.get_by_label("label vs a* (deg)");

    // A motion frame (RGB only).
    let n = ep.frames.len();
    assert!(n > 10, "{n} frames");
    h.state_mut()
        .state
        .apply(Action::Timeline(rgmp_gui::state::TimelineAction::Frame(10)));
    h.step();
    h.get_by_label("Re-run on frame 10").click();
    wait(&mut h, "the re-run", Duration::from_secs(120), |a| {
        !a.state.timeline.comparing
    })
    .unwrap();
    let s = &h.state().state;
    let c = s.timeline.comparison.clone().expect("a comparison");
    assert_eq!(
        c.of,
        RerunOf::Frame {
            episode: 0,
            frame: Some(10)
        }
    );
    assert_eq!(
        s.trace.as_ref().unwrap().image,
        corrected(&ep.frames[10].rgb, None)
    );
    assert!(s.observation.depth.is_none());
    // A step now runs on the recorded frame, unscored; a new scene returns to the live view.
    h.state_mut().state.apply(Action::Step);
    wait(&mut h, "the step", Duration::from_secs(120), |a| {
        a.state.step_running.is_none()
    })
    .unwrap();
    let s = &h.state().state;
    assert_eq!(
        s.trace.as_ref().unwrap().image,
        corrected(&ep.frames[10].rgb, None)
    );
    assert!(s.trace.as_ref().unwrap().truth.is_none());
    h.state_mut().state.apply(Action::NewScene);
    h.step();
    assert!(h.state().state.observation_from.is_none());
}

/// The child of the SIGKILL test: records two finished episodes, then keeps a third open
/// until it is killed. Runs only when the parent sets `RGMP_KILL_CHILD_MCAP`.
#[test]
#[ignore = "run by sigkill_mid_episode_loses_at_most_that_episode"]
fn kill_child_records_until_killed() {
    let Some(path) = std::env::var_os("RGMP_KILL_CHILD_MCAP") else {
        return;
    };
    let mut app = RgmpApp::headless(&AppOptions::default()).unwrap();
    let s = &mut app.state;
    s.apply(Action::Record(RecordAction::Path(
        PathBuf::from(path).display().to_string(),
    )));
    s.apply(Action::Record(RecordAction::Start));
    let jog = rgmp_gui::teleop::Jog {
        joint: 1.0,
        ..Default::default()
    };
    let mut saved = 0;
    for _ in 0..2 {
        for _ in 0..30 {
            s.apply(Action::Tick {
                dt: 1.0 / 60.0,
                jog,
            });
        }
        s.apply(Action::Teleop(TeleopAction::ToggleGripper));
        s.apply(Action::Record(RecordAction::Next));
    }
    let start = Instant::now();
    while saved < 2 && start.elapsed() < Duration::from_secs(60) {
        for a in s.workers.drain() {
            if let Action::RecordEvent(RecordEvent::Saved { .. }) = &a {
                saved += 1;
            }
            s.apply(a);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    println!("READY {saved}");
    loop {
        s.apply(Action::Tick {
            dt: 1.0 / 60.0,
            jog,
        });
        std::thread::sleep(Duration::from_millis(16));
    }
}

#[test]
fn sigkill_mid_episode_loses_at_most_that_episode() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let mut child = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            "kill_child_records_until_killed",
            "--ignored",
            "--nocapture",
        ])
        .env("RGMP_KILL_CHILD_MCAP", &path)
        .stdout(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let mut ready = None;
    for line in std::io::BufReader::new(stdout).lines() {
        let line = line.unwrap();
        if let Some(n) = line.strip_prefix("READY ") {
            ready = Some(n.trim().parse::<usize>().unwrap());
            break;
        }
    }
    assert_eq!(ready, Some(2), "the child did not save its two episodes");
    std::thread::sleep(Duration::from_millis(300)); // mid third episode
    child.kill().unwrap(); // SIGKILL on Unix
    child.wait().unwrap();
    let out = dir.path().join("recovered.mcap");
    let report = rgmp::record::recover(&path, &out).unwrap();
    assert_eq!(report.kept, vec![0, 1]);
    let eps = rgmp::record::read_episodes(&out, &Default::default()).unwrap();
    assert_eq!(eps.len(), 2);
    assert!(eps
        .iter()
        .all(|e| !e.episode.joints.is_empty() && !e.episode.frames.is_empty()));
}
