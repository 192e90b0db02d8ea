//! `rgmp app --no-window --screenshots DIR`: a scripted session through the real UI code,
//! offscreen (egui_kittest with its wgpu renderer). It loads (or builds) the skills, types an
//! instruction and presses Enter, shows each panel, jogs the arm into a refusal, presses the
//! e-stop, records a short episode to a temporary MCAP, opens it in the timeline and re-runs
//! the pipeline on its observation, opens a corrupt file, runs a tiny evaluation and re-runs a
//! trial, saves an `.rrd`, and writes one PNG per panel state into DIR.

use crate::app::{AppOptions, RgmpApp};
use crate::state::{Action, CameraLayers, DecayLayer, Library, RecordAction, Tab};
use crate::state::{RerunAction, TeleopAction, TimelineAction};
use anyhow::{bail, Context, Result};
use egui::Key;
use egui_kittest::kittest::Queryable;
use egui_kittest::Harness;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Window size of the screenshots.
pub const SIZE: [f32; 2] = [1600.0, 1000.0];

/// A harness around the real app, rendering with wgpu.
pub fn harness(opts: &AppOptions) -> Result<Harness<'static, RgmpApp>> {
    // Fail with an error (not a panic inside the builder) if the app cannot start.
    RgmpApp::headless(opts).context("starting the app")?;
    let opts = opts.clone();
    let mut h = Harness::builder()
        .with_size(egui::Vec2::from(SIZE))
        .with_step_dt(1.0 / 60.0)
        .wgpu()
        .build_eframe(move |cc| RgmpApp::new(cc, &opts).expect("checked above"));
    h.set_render_cursor(false);
    Ok(h)
}

/// Steps the harness until `done` holds, or fails after `timeout` naming `what`.
pub fn wait(
    h: &mut Harness<'_, RgmpApp>,
    what: &str,
    timeout: Duration,
    done: impl Fn(&RgmpApp) -> bool,
) -> Result<()> {
    let start = Instant::now();
    loop {
        h.step();
        if done(h.state()) {
            // One more frame so the answer is drawn.
            h.step();
            return Ok(());
        }
        if start.elapsed() > timeout {
            bail!("timed out after {:?} waiting for {what}", timeout);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
}

fn apply(h: &mut Harness<'_, RgmpApp>, a: Action) {
    h.state_mut().state.apply(a);
    h.step();
}

/// Types `text` into the instruction field and presses Enter.
pub fn type_instruction(h: &mut Harness<'_, RgmpApp>, text: &str) {
    {
        let field = h.get_by_label("Instruction");
        field.click();
    }
    h.step();
    // Select what is there and type over it.
    h.key_press_modifiers(egui::Modifiers::COMMAND, Key::A);
    h.step();
    h.get_by_label("Instruction").type_text(text);
    h.step();
    h.key_press(Key::Enter);
    h.step();
}

struct Shots {
    dir: PathBuf,
    written: Vec<PathBuf>,
}

impl Shots {
    fn take(&mut self, h: &mut Harness<'_, RgmpApp>, name: &str) -> Result<()> {
        h.run_steps(2);
        let img = h
            .render()
            .map_err(anyhow::Error::msg)
            .with_context(|| format!("rendering {name}"))?;
        let path = self.dir.join(format!("{name}.png"));
        img.save(&path)
            .with_context(|| format!("writing {}", path.display()))?;
        eprintln!("[app] wrote {}", path.display());
        self.written.push(path);
        Ok(())
    }
}

/// Runs the scripted session; returns the PNGs written.
pub fn run(opts: &AppOptions, dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let tmp = tempfile::tempdir().context("creating a temporary folder")?;
    let mut shots = Shots {
        dir: dir.to_path_buf(),
        written: Vec::new(),
    };
    let mut h = harness(opts)?;
    let lib_settled = |a: &RgmpApp| {
        !matches!(
            a.state.library,
            Library::Loading(_) | Library::Building { .. }
        )
    };
    wait(
        &mut h,
        "the skill library to load",
        Duration::from_secs(120),
        lib_settled,
    )?;
    if !matches!(h.state().state.library, Library::Ready { .. }) {
        shots.take(&mut h, "01-no-skill-library")?;
        h.get_by_label("Build a quick library").click();
        wait(
            &mut h,
            "the quick build to start",
            Duration::from_secs(60),
            |a| matches!(&a.state.library, Library::Building { fraction, .. } if *fraction > 0.0),
        )?;
        shots.take(&mut h, "02-building-quick-library")?;
        wait(
            &mut h,
            "the quick library",
            Duration::from_secs(1800),
            lib_settled,
        )?;
    }
    if let Library::Failed(e) = &h.state().state.library {
        bail!("the skill library did not load: {e}");
    }

    // A step from the instruction bar.
    type_instruction(&mut h, "I want Fanta");
    wait(&mut h, "the step's trace", Duration::from_secs(120), |a| {
        a.state.step_running.is_none() && (a.state.trace.is_some() || a.state.step_error.is_some())
    })?;
    if let Some(e) = &h.state().state.step_error {
        bail!("the scripted step failed: {e}");
    }
    apply(&mut h, Action::Tab(Tab::Gss));
    shots.take(&mut h, "03-gss-decision")?;
    let mut layers = CameraLayers {
        decay: DecayLayer::Mean,
        decay_opacity: 0.7,
        ..CameraLayers::default()
    };
    apply(&mut h, Action::Layers(layers));
    apply(&mut h, Action::Tab(Tab::Argn));
    shots.take(&mut h, "04-argn-decay-maps")?;
    layers.decay = DecayLayer::Off;
    apply(&mut h, Action::Layers(layers));
    apply(&mut h, Action::Tab(Tab::Gmm));
    // The default refinement is none; show what projection does.
    h.get_by_label("project").click();
    h.step();
    shots.take(&mut h, "05-gmm-project")?;
    h.get_by_label("snap").click();
    h.step();
    shots.take(&mut h, "06-gmm-snap")?;
    let mut v = h.state().state.view3d;
    v.yaw_deg = 60.0;
    v.pitch_deg = 20.0;
    v.distance = 1.3;
    apply(&mut h, Action::View3d(v));
    shots.take(&mut h, "07-view3d-orbit")?;
    apply(&mut h, Action::View3d(crate::state::View3d::default()));

    // Teleop: jog joint 1 with the keys, then drive the TCP down into the table.
    apply(&mut h, Action::Tab(Tab::Teleop));
    h.key_press(Key::Num1);
    h.step();
    h.key_down(Key::Plus);
    h.run_steps(60);
    h.key_up(Key::Plus);
    h.step();
    shots.take(&mut h, "08-teleop-joint-jog")?;
    apply(&mut h, Action::Teleop(TeleopAction::CartSpeed(250.0)));
    h.key_down(Key::F);
    let start = Instant::now();
    while !h
        .state()
        .state
        .teleop
        .message
        .as_deref()
        .is_some_and(|m| m.starts_with("refused") || m.starts_with("no IK"))
        && start.elapsed() < Duration::from_secs(60)
    {
        h.step();
    }
    h.key_up(Key::F);
    h.step();
    shots.take(&mut h, "09-teleop-collision-refused")?;
    h.key_press(Key::Space);
    h.step();
    shots.take(&mut h, "10-teleop-estop")?;
    apply(&mut h, Action::Teleop(TeleopAction::Reset));

    // Record one short episode.
    let mcap = tmp.path().join("teleop.mcap");
    apply(&mut h, Action::Tab(Tab::Record));
    apply(
        &mut h,
        Action::Record(RecordAction::Path(mcap.display().to_string())),
    );
    h.get_by_label("Start recording").click();
    h.step();
    h.key_press(Key::Num2);
    h.step();
    h.key_down(Key::Minus);
    h.run_steps(40);
    h.key_up(Key::Minus);
    h.key_press(Key::G);
    h.run_steps(10);
    shots.take(&mut h, "11-record-episode")?;
    h.key_press(Key::ArrowRight);
    h.run_steps(5);
    h.key_press(Key::Escape);
    wait(
        &mut h,
        "the recording to finish",
        Duration::from_secs(60),
        |a| {
            a.state.record.session.is_none()
                && a.state
                    .record
                    .message
                    .as_deref()
                    .is_some_and(|m| m.contains("finished"))
        },
    )?;
    shots.take(&mut h, "12-record-finished")?;

    // The timeline: the recording, a corrupt file, an evaluation run.
    apply(&mut h, Action::Tab(Tab::Timeline));
    apply(&mut h, Action::Timeline(TimelineAction::Open(mcap.clone())));
    wait(
        &mut h,
        "the recording to open",
        Duration::from_secs(60),
        |a| !a.state.timeline.loading,
    )?;
    apply(&mut h, Action::Timeline(TimelineAction::Frame(20)));
    // Re-run the pipeline on the episode's observation and compare with its label.
    h.get_by_label("Re-run on the observation").click();
    wait(
        &mut h,
        "the re-run of the recorded observation",
        Duration::from_secs(120),
        |a| !a.state.timeline.comparing,
    )?;
    if h.state().state.timeline.comparison.is_none() {
        bail!(
            "the re-run of the recorded observation failed: {:?}",
            h.state().state.timeline.error
        );
    }
    shots.take(&mut h, "13-timeline-recording")?;
    let bad = tmp.path().join("corrupt.mcap");
    let mut bytes = std::fs::read(&mcap).context("reading back the recording")?;
    bytes.truncate(bytes.len() / 2);
    for b in bytes.iter_mut().skip(64).step_by(97) {
        *b ^= 0x5a;
    }
    std::fs::write(&bad, &bytes).context("writing the corrupt copy")?;
    apply(&mut h, Action::Timeline(TimelineAction::Open(bad)));
    wait(
        &mut h,
        "the corrupt file's error",
        Duration::from_secs(60),
        |a| !a.state.timeline.loading,
    )?;
    shots.take(&mut h, "14-timeline-corrupt-file")?;
    let traces = tmp.path().join("eval.jsonl");
    write_small_eval(h.state(), &traces)?;
    apply(&mut h, Action::Timeline(TimelineAction::Open(traces)));
    wait(
        &mut h,
        "the evaluation to open",
        Duration::from_secs(60),
        |a| !a.state.timeline.loading,
    )?;
    apply(&mut h, Action::Timeline(TimelineAction::Rerun));
    wait(&mut h, "the re-run", Duration::from_secs(120), |a| {
        !a.state.timeline.comparing
    })?;
    shots.take(&mut h, "15-timeline-eval-rerun")?;

    // Rerun: save the trace to an .rrd.
    apply(&mut h, Action::Tab(Tab::Rerun));
    let rrd = tmp.path().join("trace.rrd");
    apply(
        &mut h,
        Action::Rerun(RerunAction::RrdPath(rrd.display().to_string())),
    );
    h.get_by_label("Save .rrd").click();
    wait(&mut h, "the .rrd", Duration::from_secs(120), |a| {
        !a.state.rerun.busy && a.state.rerun.result.is_some()
    })?;
    shots.take(&mut h, "16-rerun-saved")?;
    Ok(shots.written)
}

/// A two-trial evaluation with the app's pipeline, written as `rgmp eval --traces` does.
fn write_small_eval(app: &RgmpApp, path: &Path) -> Result<()> {
    use std::io::Write as _;
    let Some(p) = &app.state.pipeline else {
        bail!("no pipeline");
    };
    let protocol = rgmp::eval::Protocol::new(&["fanta", "squashed_coke"], 1, 5);
    let mut out =
        std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut lines = Vec::new();
    rgmp::eval::evaluate(p, &protocol, |trial, trace| {
        lines.push(crate::timeline::trace_line(
            trial,
            trace,
            [protocol.width, protocol.height],
        ));
    })
    .context("evaluating")?;
    for l in lines {
        writeln!(out, "{l}").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}
