//! `rgmp-gui-bench --skills DIR`: the app's performance figures (a bench binary, not a test).
//!
//! 1. Median CPU time to build and tessellate one frame of the full layout at 1600×1000 with
//!    a trace loaded (goal ≤ 8 ms).
//! 2. Frame time p99 while pipeline steps run in the background (goal ≤ 33 ms).
//! 3. Teleop with recording for `--seconds` (default 60) of wall-clock time at 60 UI frames per
//!    second, drawing the full layout: joint states at 100 Hz and frames at 30 Hz, none
//!    dropped, read back from the file.
//!
//! First it profiles what a recorded frame costs (render at the scene's size, PNG encode), and
//! during 3. where the UI frame goes (tick, build + tessellate).

use anyhow::{bail, Context, Result};
use image::ImageEncoder as _;
use rgmp_gui::state::{Action, Library, RecordAction, Tab, TeleopAction};
use rgmp_gui::teleop::Jog;
use rgmp_gui::{AppOptions, RgmpApp};
use std::path::PathBuf;
use std::time::{Duration, Instant};

fn arg(name: &str) -> Option<String> {
    let args: Vec<String> = std::env::args().collect();
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1).cloned())
}

fn input(t: f64) -> egui::RawInput {
    egui::RawInput {
        screen_rect: Some(egui::Rect::from_min_size(
            egui::Pos2::ZERO,
            egui::vec2(1600.0, 1000.0),
        )),
        time: Some(t),
        predicted_dt: 1.0 / 60.0,
        focused: true,
        ..Default::default()
    }
}

/// Builds and tessellates one frame; returns its CPU time.
fn frame(ctx: &egui::Context, app: &mut RgmpApp, t: f64) -> Duration {
    let start = Instant::now();
    let mut out = ctx.run_ui(input(t), |ui| app.frame(ui));
    // No renderer here: the texture uploads are dropped on purpose.
    out.textures_delta.clear();
    let prims = ctx.tessellate(out.shapes, out.pixels_per_point);
    std::hint::black_box(prims);
    start.elapsed()
}

fn percentile(v: &mut [Duration], p: f64) -> Duration {
    v.sort();
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn wait(app: &mut RgmpApp, what: &str, done: impl Fn(&RgmpApp) -> bool) -> Result<()> {
    let start = Instant::now();
    while !done(app) {
        app.state.poll();
        if start.elapsed() > Duration::from_secs(600) {
            bail!("timed out waiting for {what}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    Ok(())
}

fn main() -> Result<()> {
    let skills = arg("--skills").context("usage: rgmp-gui-bench --skills DIR [--seconds S]")?;
    let seconds: f64 = arg("--seconds").map_or(Ok(60.0), |s| s.parse())?;
    let opts = AppOptions {
        skills: Some(PathBuf::from(&skills)),
        seed: 1,
        ..Default::default()
    };
    let mut app = RgmpApp::headless(&opts)?;
    app.start(&opts);
    wait(&mut app, "the skill library", |a| {
        !matches!(a.state.library, Library::Loading(_))
    })?;
    if let Library::Failed(e) = &app.state.library {
        bail!("{e}");
    }
    app.state.apply(Action::Step);
    wait(&mut app, "the step", |a| a.state.step_running.is_none())?;
    if let Some(e) = &app.state.step_error {
        bail!("step: {e}");
    }
    let ctx = egui::Context::default();
    let mut t = 0.0;
    // Warm up (fonts, textures, the 3-D mesh).
    for _ in 0..10 {
        t += 1.0 / 60.0;
        frame(&ctx, &mut app, t);
    }

    // 0. What one recorded frame costs, off the UI thread.
    {
        let st = &app.state;
        let (w, h) = st.observation.rgb.dimensions();
        let opts = rgmp::scene::RenderOptions::default();
        let (scene, robot): (&rgmp::scene::Scene, &rgmp::robot::Robot) = (&st.scene, &st.robot);
        let mut render2 = Vec::new();
        for _ in 0..15 {
            let t0 = Instant::now();
            std::hint::black_box(scene.render(robot, &opts));
            render2.push(t0.elapsed());
        }
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build()?;
        let mut render1 = Vec::new();
        for _ in 0..15 {
            let t0 = Instant::now();
            std::hint::black_box(one.install(|| scene.render(robot, &opts)));
            render1.push(t0.elapsed());
        }
        // What the recorder does: the arm-free layer once, then only the arm's tiles.
        let background = rgmp::scene::render::Background::new(
            std::sync::Arc::new(scene.clone()),
            robot,
            Vec::new(),
        );
        let q = robot.home();
        let mut layered1 = Vec::new();
        for _ in 0..15 {
            let t0 = Instant::now();
            std::hint::black_box(one.install(|| background.render(robot, q, 0.06)));
            layered1.push(t0.elapsed());
        }
        let rgb = scene.render(robot, &opts).rgb;
        let mut encode = Vec::new();
        let mut bytes = 0;
        for _ in 0..15 {
            let t0 = Instant::now();
            let mut buf = Vec::new();
            image::codecs::png::PngEncoder::new_with_quality(
                &mut buf,
                image::codecs::png::CompressionType::Fast,
                image::codecs::png::FilterType::Adaptive,
            )
            .write_image(rgb.as_raw(), w, h, image::ExtendedColorType::Rgb8)?;
            encode.push(t0.elapsed());
            bytes = buf.len();
        }
        let (r2, r1, l1, e) = (
            percentile(&mut render2, 0.5).as_secs_f64() * 1e3,
            percentile(&mut render1, 0.5).as_secs_f64() * 1e3,
            percentile(&mut layered1, 0.5).as_secs_f64() * 1e3,
            percentile(&mut encode, 0.5).as_secs_f64() * 1e3,
        );
        println!(
            "profile: one recorded frame at {w}x{h}: full render median {r2:.1} ms on {} threads ({r1:.1} ms on one), layered render (the recorder's) {l1:.1} ms on one, PNG encode {e:.1} ms ({} kB); at 30 Hz the recorder needs {:.2} cores of {}",
            rayon::current_num_threads(),
            bytes / 1024,
            (l1 + e) * 30.0 / 1e3,
            std::thread::available_parallelism().map_or(1, |n| n.get())
        );
    }

    // 1. Full layout, trace loaded, each tab.
    let mut times = Vec::new();
    for tab in Tab::ALL {
        app.state.apply(Action::Tab(tab));
        for _ in 0..3 {
            t += 1.0 / 60.0;
            frame(&ctx, &mut app, t);
        }
        for _ in 0..40 {
            t += 1.0 / 60.0;
            times.push(frame(&ctx, &mut app, t));
        }
    }
    let median = percentile(&mut times, 0.5);
    let p99_idle = percentile(&mut times, 0.99);
    println!(
        "frame build+tessellate, 1600x1000, trace loaded, all tabs: median {:.2} ms, p99 {:.2} ms (goal median <= 8 ms)",
        median.as_secs_f64() * 1e3,
        p99_idle.as_secs_f64() * 1e3
    );

    // 2. Frames while steps run in the background.
    app.state.apply(Action::Tab(Tab::Gss));
    let mut times = Vec::new();
    let mut steps = 0;
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(10) {
        if app.state.step_running.is_none() {
            app.state.apply(Action::Step);
            steps += 1;
        }
        let f0 = Instant::now();
        t += 1.0 / 60.0;
        frame(&ctx, &mut app, t);
        times.push(f0.elapsed());
        std::thread::sleep(Duration::from_millis(16).saturating_sub(f0.elapsed()));
    }
    let p99 = percentile(&mut times, 0.99);
    println!(
        "frame time while {steps} steps ran in the background: p99 {:.2} ms, max {:.2} ms over {} frames (goal p99 <= 33 ms)",
        p99.as_secs_f64() * 1e3,
        times.last().unwrap().as_secs_f64() * 1e3,
        times.len()
    );
    wait(&mut app, "the last step", |a| {
        a.state.step_running.is_none()
    })?;

    // 3. Teleop with recording, real time.
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("bench.mcap");
    app.state.apply(Action::Tab(Tab::Record));
    app.state.apply(Action::Record(RecordAction::Path(
        path.display().to_string(),
    )));
    app.state.apply(Action::Record(RecordAction::Start));
    app.state.apply(Action::Teleop(TeleopAction::Select(0)));
    app.state
        .apply(Action::Teleop(TeleopAction::JointSpeed(10.0)));
    let start = Instant::now();
    let mut last = Instant::now();
    let mut frame_times = Vec::new();
    let mut tick_times = Vec::new();
    let mut gaps = Vec::new();
    let mut k = 0u64;
    while start.elapsed().as_secs_f64() < seconds {
        let now = Instant::now();
        let dt = now.duration_since(last).as_secs_f64();
        last = now;
        // Sweep joint 1 back and forth.
        let dir_sign = if (k / 180).is_multiple_of(2) {
            1.0
        } else {
            -1.0
        };
        k += 1;
        gaps.push(dt);
        // What `RgmpApp::frame` does, with the jog given here rather than read from keys.
        let k0 = Instant::now();
        app.state.poll();
        app.state.apply(Action::Tick {
            dt,
            jog: Jog {
                joint: dir_sign,
                ..Jog::default()
            },
        });
        tick_times.push(k0.elapsed());
        let f0 = Instant::now();
        t += dt;
        // The full layout on the Record tab, as the operator sees it.
        let mut out = ctx.run_ui(input(t), |ui| app.draw(ui));
        out.textures_delta.clear();
        std::hint::black_box(ctx.tessellate(out.shapes, out.pixels_per_point));
        frame_times.push(f0.elapsed());
        std::thread::sleep(Duration::from_micros(16_667).saturating_sub(now.elapsed()));
    }
    let (jhz, fhz, dropped, joints, frames, backlog) = {
        let s = app.state.record.session.as_ref().context("the session")?;
        let (j, f, d) = s.rates(&app.state.teleop);
        (
            j,
            f,
            d,
            s.joints_sent,
            s.frames_sent,
            s.handle
                .max_backlog
                .load(std::sync::atomic::Ordering::SeqCst),
        )
    };
    app.state.apply(Action::Teleop(TeleopAction::ToggleGripper));
    app.state.apply(Action::Record(RecordAction::Stop));
    wait(&mut app, "the recording to finish", |a| {
        a.state
            .record
            .message
            .as_deref()
            .is_some_and(|m| m.contains("finished"))
    })?;
    let eps = rgmp::record::read_episodes(&path, &Default::default())?;
    let ep = &eps.first().context("no episode in the file")?.episode;
    println!(
        "teleop + recording for {seconds:.0} s: sent {joints} joint states ({jhz:.1} Hz) and {frames} frames ({fhz:.1} Hz); dropped {dropped}; recorder backlog max {backlog} of {}; file has {} joint states and {} frames",
        rgmp_gui::record::FRAME_QUEUE,
        ep.joints.len(),
        ep.frames.len()
    );
    let f = ep.frames.first().context("no frame in the episode")?;
    println!(
        "  frames recorded at {}x{} (the observation: {}x{})",
        f.rgb.width(),
        f.rgb.height(),
        ep.rgb.width(),
        ep.rgb.height()
    );
    let long = gaps
        .iter()
        .filter(|g| **g > rgmp_gui::teleop::MAX_FRAME_S)
        .count();
    let max_gap = gaps.iter().copied().fold(0.0, f64::max);
    let tick99 = percentile(&mut tick_times, 0.99);
    let p50 = percentile(&mut frame_times, 0.5);
    let p99 = percentile(&mut frame_times, 0.99);
    println!(
        "  UI frame during recording (full layout): tick p99 {:.2} ms, build+tessellate median {:.2} ms, p99 {:.2} ms; frame-to-frame max {:.1} ms, {long} over {:.0} ms; wall time {:.1} s",
        tick99.as_secs_f64() * 1e3,
        p50.as_secs_f64() * 1e3,
        p99.as_secs_f64() * 1e3,
        max_gap * 1e3,
        rgmp_gui::teleop::MAX_FRAME_S * 1e3,
        start.elapsed().as_secs_f64()
    );
    Ok(())
}
