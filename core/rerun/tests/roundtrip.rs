//! Logs every primitive through a [`Logger`] into an `.rrd` (file and memory sinks), reads the
//! entity paths back and checks they are exactly those logged; plus the logger's behaviour
//! (non-blocking submit, error and panic reporting, flush on drop) and bad input.

use std::collections::BTreeSet;
use std::sync::atomic::{AtomicBool, AtomicUsize, Ordering};
use std::sync::{mpsc, Arc};
use std::time::Duration;

use rgmp::argn::DecayMap;
use rgmp::geometry::ShapeKind;
use rgmp::robot::Robot;
use rgmp::JointTarget;
use rgmp_rerun::{
    blueprint_entity_paths, entity_paths, entity_paths_from_bytes, log_box, log_boxes,
    log_decay_maps, log_decay_maps_over, log_gmm_ee, log_image, log_mask, log_robot, log_scalar,
    log_text, paths, EeComponent, ImageCodec, Logger, RerunError, Sink,
};

fn decay_maps() -> Vec<DecayMap> {
    (1..=3)
        .map(|stage| {
            let (w, h) = (16 >> (stage - 1), 12 >> (stage - 1));
            DecayMap {
                stage,
                height: h,
                width: w,
                channels: 8,
                mean: (0..w * h).map(|i| i as f32 / (w * h) as f32).collect(),
                per_channel: None,
            }
        })
        .collect()
}

fn components() -> Vec<EeComponent> {
    vec![
        EeComponent {
            mean: [0.4, 0.0, 0.2],
            covariance: [[1e-3, 2e-4, 0.0], [2e-4, 5e-4, 0.0], [0.0, 0.0, 2e-4]],
            weight: 0.6,
            label: "c0".into(),
        },
        EeComponent {
            mean: [0.3, 0.2, 0.25],
            covariance: [[4e-4, 0.0, 0.0], [0.0, 4e-4, 0.0], [0.0, 0.0, 4e-4]],
            weight: 0.4,
            label: "c1".into(),
        },
    ]
}

/// The robot's sub-entities under `root`, from the kinds of primitives its links have.
fn robot_entities(robot: &Robot, root: &str) -> Vec<String> {
    let kinds: BTreeSet<&str> = robot
        .links()
        .iter()
        .flat_map(|l| &l.shapes)
        .map(|s| match s.kind {
            ShapeKind::Box { .. } => "boxes",
            ShapeKind::Sphere { .. } => "spheres",
            ShapeKind::Cylinder { rx, ry, .. } if rx == ry => "cylinders",
            ShapeKind::Cylinder { .. } => "elliptic_cylinders",
        })
        .collect();
    kinds.into_iter().map(|k| format!("{root}/{k}")).collect()
}

/// Logs one of everything over two trials; returns the entity paths it wrote.
fn log_everything(logger: &Logger) -> BTreeSet<String> {
    let robot = Arc::new(Robot::default_arm().unwrap());
    let mut expected: BTreeSet<String> = [
        paths::CAMERA_IMAGE,
        paths::CAMERA_TARGET,
        paths::CAMERA_INSTANCES,
        paths::CAMERA_MASK,
        paths::CAMERA_DECAY_OVERLAY,
        "argn/decay/stage1",
        "argn/decay/stage2",
        "argn/decay/stage3",
        "gmm/points",
        "gmm/components",
        paths::GSS_DECISION,
        "scalars/acc_t",
    ]
    .into_iter()
    .map(String::from)
    .collect();
    for root in [paths::ROBOT_A_IN, paths::ROBOT_A_STAR, paths::ROBOT_EXPERT] {
        expected.extend(robot_entities(&robot, root));
    }
    assert!(
        expected.iter().any(|p| p.starts_with("robot/a_in/")),
        "the default arm has primitives"
    );
    for trial in 0..2_i64 {
        let robot = robot.clone();
        logger.submit(move |rec| {
            rec.set_time_sequence(paths::TRIAL, trial);
            let image = image::RgbImage::from_fn(64, 48, |x, y| image::Rgb([x as u8, y as u8, 0]));
            log_image(rec, paths::CAMERA_IMAGE, &image, ImageCodec::default())?;
            log_box(rec, paths::CAMERA_TARGET, [10.0, 8.0, 30.0, 40.0], "fanta")?;
            log_boxes(
                rec,
                paths::CAMERA_INSTANCES,
                &[
                    ([10.0, 8.0, 30.0, 40.0], "fanta"),
                    ([40.0, 5.0, 60.0, 20.0], "coke"),
                ],
            )?;
            let mask: Vec<u8> = (0..64 * 48)
                .map(|i| if i % 64 < 20 { 255 } else { 0 })
                .collect();
            log_mask(rec, paths::CAMERA_MASK, 64, 48, &mask, "fanta")?;
            log_decay_maps(rec, &decay_maps(), [64, 48])?;
            let q = JointTarget([0.1 * trial as f64, -0.4, 1.2, 0.0, 0.8, 0.0]);
            for root in [paths::ROBOT_A_IN, paths::ROBOT_A_STAR, paths::ROBOT_EXPERT] {
                log_robot(rec, root, &robot, &robot.fk(&q, 0.02), [200, 120, 40, 160])?;
            }
            log_gmm_ee(
                rec,
                paths::GMM,
                &[[0.4, 0.01, 0.2], [0.41, -0.02, 0.21], [0.3, 0.2, 0.25]],
                &components(),
                Some(1),
            )?;
            log_text(
                rec,
                paths::GSS_DECISION,
                "**cues:** cylinder\n\n**rule:** side_grasp",
            )?;
            log_scalar(rec, "scalars/acc_t", 0.5 * trial as f64)
        });
    }
    expected
}

#[test]
fn every_primitive_reads_back_from_a_file() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("all.rrd");
    let logger = Logger::new("rgmp_test", Sink::File(rrd.clone())).unwrap();
    let expected = log_everything(&logger);
    assert_eq!(logger.finish().unwrap(), None);
    assert_eq!(entity_paths(&rrd).unwrap(), expected);
}

#[test]
fn memory_sink_returns_the_same_recording() {
    let logger = Logger::new("rgmp_test", Sink::Memory).unwrap();
    let expected = log_everything(&logger);
    let bytes = logger.finish().unwrap().expect("memory sinks return bytes");
    assert_eq!(entity_paths_from_bytes(&bytes).unwrap(), expected);
}

#[test]
fn the_default_blueprint_is_saved_with_the_recording() {
    let dir = tempfile::tempdir().unwrap();
    let with = dir.path().join("with.rrd");
    let logger = Logger::new("rgmp_test", Sink::File(with.clone())).unwrap();
    logger.submit(|rec| log_scalar(rec, "scalars/x", 1.0));
    logger.finish().unwrap();
    let bp = blueprint_entity_paths(&with).unwrap();
    // `view/<id>` and `container/<id>` (views also have `view/<id>/ViewContents`).
    let count = |prefix: &str| {
        bp.iter()
            .filter(|p| p.strip_prefix(prefix).is_some_and(|id| !id.contains('/')))
            .count()
    };
    assert!(bp.contains("viewport"), "{bp:?}");
    // camera, three decay stages, world, decision, scalars; five containers.
    assert_eq!(count("view/"), 7, "{bp:?}");
    assert_eq!(count("container/"), 5, "{bp:?}");
    // The blueprint is not part of the recording's entities.
    assert_eq!(
        entity_paths(&with).unwrap(),
        BTreeSet::from(["scalars/x".to_owned()])
    );

    let without = dir.path().join("without.rrd");
    let logger = Logger::with_blueprint("rgmp_test", Sink::File(without.clone()), None).unwrap();
    logger.submit(|rec| log_scalar(rec, "scalars/x", 1.0));
    logger.finish().unwrap();
    assert!(blueprint_entity_paths(&without).unwrap().is_empty());
}

#[test]
fn corrupt_or_missing_rrd_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let garbage = dir.path().join("garbage.rrd");
    std::fs::write(&garbage, b"this is not a rerun recording at all, just text").unwrap();
    let err = entity_paths(&garbage).unwrap_err();
    assert!(err.to_string().contains("garbage.rrd"), "{err}");

    let empty = dir.path().join("empty.rrd");
    std::fs::write(&empty, b"").unwrap();
    assert!(matches!(entity_paths(&empty), Err(RerunError::Read { .. })));

    let missing = dir.path().join("missing.rrd");
    let err = entity_paths(&missing).unwrap_err();
    assert!(err.to_string().contains("missing.rrd"), "{err}");

    // A real recording cut in half: an error, not a panic and not a silent partial read.
    let logger = Logger::new("rgmp_test", Sink::Memory).unwrap();
    log_everything(&logger);
    let bytes = logger.finish().unwrap().unwrap();
    let cut = &bytes[..bytes.len() / 2];
    assert!(matches!(
        entity_paths_from_bytes(cut),
        Err(RerunError::Read { .. })
    ));
}

#[test]
fn bad_data_is_reported_with_its_entity_and_later_jobs_still_run() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("bad.rrd");
    let logger = Logger::new("rgmp_test", Sink::File(rrd.clone())).unwrap();
    logger.submit(|rec| log_mask(rec, paths::CAMERA_MASK, 4, 4, &[1, 0, 1], "fanta"));
    logger.submit(|rec| log_text(rec, paths::GSS_DECISION, "still logged"));
    let err = logger.finish().unwrap_err();
    assert!(
        matches!(&err, RerunError::Data { entity, .. } if entity == paths::CAMERA_MASK),
        "{err}"
    );
    assert!(err.to_string().contains("needs 16 bytes, got 3"), "{err}");
    assert_eq!(
        entity_paths(&rrd).unwrap(),
        BTreeSet::from([paths::GSS_DECISION.to_owned()])
    );
}

#[test]
fn bad_inputs_of_each_primitive_are_errors() {
    let (rec, _storage) = rgmp_rerun::rerun::RecordingStreamBuilder::new("rgmp_test")
        .memory()
        .unwrap();
    let is_data = |r: Result<(), RerunError>, want: &str| match r {
        Err(RerunError::Data { entity, .. }) => assert_eq!(entity, want),
        other => panic!("expected a data error for {want}, got {other:?}"),
    };
    is_data(log_box(&rec, "b", [5.0, 0.0, 1.0, 3.0], "x"), "b");
    is_data(
        log_boxes(&rec, "bs", &[([0.0, f64::NAN, 1.0, 1.0], "x")]),
        "bs",
    );
    is_data(
        log_image(&rec, "img", &image::RgbImage::new(0, 0), ImageCodec::Raw),
        "img",
    );
    let mut maps = decay_maps();
    maps[1].mean.pop();
    is_data(log_decay_maps(&rec, &maps, [64, 48]), "argn/decay/stage2");
    let mut maps = decay_maps();
    maps[0].stage = 4;
    is_data(log_decay_maps(&rec, &maps, [64, 48]), "argn/decay/stage4");
    is_data(
        log_decay_maps(&rec, &decay_maps(), [0, 48]),
        paths::CAMERA_DECAY_OVERLAY,
    );
    let mut comps = components();
    comps[0].covariance[0][1] = 1.0;
    is_data(log_gmm_ee(&rec, "gmm", &[], &comps, None), "gmm/components");
    is_data(
        log_gmm_ee(&rec, "gmm", &[], &components(), Some(2)),
        "gmm/components",
    );
    is_data(
        log_gmm_ee(&rec, "gmm", &[[f64::INFINITY, 0.0, 0.0]], &[], None),
        "gmm/points",
    );
    let robot = Robot::default_arm().unwrap();
    let mut poses = robot.fk(&JointTarget::default(), 0.0);
    poses.world_from_link.pop();
    is_data(
        log_robot(&rec, "robot/x", &robot, &poses, [0, 0, 0, 255]),
        "robot/x",
    );
}

/// A rendered camera frame of the simulated world (what every trace logs).
fn scene_frame() -> image::RgbImage {
    use rgmp::scene::{RenderOptions, Scene, SceneConfig};
    let robot = Robot::default_arm().unwrap();
    let scene = Scene::generate(&SceneConfig::new(3, &["fanta", "cup"]), &robot).unwrap();
    scene.render(&robot, &RenderOptions::default()).rgb
}

/// Bytes of a memory recording holding `frames` copies of `image` logged with `codec`.
fn recording_size(image: &image::RgbImage, codec: ImageCodec, frames: i64) -> usize {
    let logger = Logger::new("rgmp_test", Sink::Memory).unwrap();
    for trial in 0..frames {
        let image = image.clone();
        logger.submit(move |rec| {
            rec.set_time_sequence(paths::TRIAL, trial);
            log_image(rec, paths::CAMERA_IMAGE, &image, codec)
        });
    }
    let bytes = logger.finish().unwrap().unwrap();
    assert!(entity_paths_from_bytes(&bytes)
        .unwrap()
        .contains(paths::CAMERA_IMAGE));
    bytes.len()
}

#[test]
fn encoded_camera_frames_are_far_smaller_than_raw_ones() {
    let frame = scene_frame();
    let raw = recording_size(&frame, ImageCodec::Raw, 3);
    let jpeg = recording_size(&frame, ImageCodec::default(), 3);
    let png = recording_size(&frame, ImageCodec::Png, 3);
    assert!(jpeg * 5 <= raw, "JPEG {jpeg} B against raw {raw} B");
    assert!(png < raw, "PNG {png} B against raw {raw} B");
}

#[test]
fn the_blended_overlay_is_smaller_than_the_transparent_one() {
    let frame = Arc::new(scene_frame());
    let (w, h) = frame.dimensions();
    let size = |blend: bool| {
        let logger = Logger::new("rgmp_test", Sink::Memory).unwrap();
        let frame = Arc::clone(&frame);
        logger.submit(move |rec| {
            if blend {
                log_decay_maps_over(rec, &decay_maps(), &frame, ImageCodec::default())
            } else {
                log_decay_maps(rec, &decay_maps(), [w, h])
            }
        });
        let bytes = logger.finish().unwrap().unwrap();
        assert!(entity_paths_from_bytes(&bytes)
            .unwrap()
            .contains(paths::CAMERA_DECAY_OVERLAY));
        bytes.len()
    };
    let (transparent, blended) = (size(false), size(true));
    // Blocky test maps are JPEG's worst case; the demo's smooth maps gain far more (see the
    // per-trial bound in tests/pipeline_cli.rs).
    assert!(
        blended < transparent,
        "blended {blended} B, transparent {transparent} B"
    );
}

#[test]
fn a_jpeg_quality_out_of_range_is_an_error_naming_the_entity() {
    let (rec, _storage) = rgmp_rerun::rerun::RecordingStreamBuilder::new("rgmp_test")
        .memory()
        .unwrap();
    let image = image::RgbImage::new(8, 8);
    for quality in [0, 101] {
        let err = log_image(&rec, "cam", &image, ImageCodec::Jpeg { quality }).unwrap_err();
        assert!(
            err.to_string().contains("cam") && err.to_string().contains("quality"),
            "{err}"
        );
    }
}

#[test]
fn an_unparsable_viewer_address_is_an_error_naming_it() {
    let err = Logger::new("rgmp_test", Sink::Connect(Some("not a url".into()))).unwrap_err();
    assert!(matches!(err, RerunError::Sink { .. }), "{err}");
    assert!(err.to_string().contains("not a url"), "{err}");
}

#[test]
fn an_unwritable_file_is_an_error_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("no/such/dir/out.rrd");
    let err = Logger::new("rgmp_test", Sink::File(rrd)).unwrap_err();
    assert!(err.to_string().contains("out.rrd"), "{err}");
}

#[test]
fn submit_returns_while_the_worker_is_busy() {
    let logger = Logger::new("rgmp_test", Sink::Memory).unwrap();
    let (release, gate) = mpsc::channel::<()>();
    let first_done = Arc::new(AtomicBool::new(false));
    let ran = Arc::new(AtomicUsize::new(0));
    {
        let (first_done, ran) = (first_done.clone(), ran.clone());
        logger.submit(move |rec| {
            // Blocks until the test has submitted everything; a submit that waited for this
            // job would make it time out and the test fail below.
            gate.recv_timeout(Duration::from_secs(20))
                .expect("released by the test");
            first_done.store(true, Ordering::SeqCst);
            ran.fetch_add(1, Ordering::SeqCst);
            log_scalar(rec, "scalars/first", 1.0)
        });
    }
    for i in 0..100 {
        let ran = ran.clone();
        logger.submit(move |rec| {
            std::thread::sleep(Duration::from_millis(1));
            ran.fetch_add(1, Ordering::SeqCst);
            log_scalar(rec, "scalars/busy", i as f64)
        });
    }
    assert!(
        !first_done.load(Ordering::SeqCst),
        "submit waited for the worker"
    );
    assert_eq!(ran.load(Ordering::SeqCst), 0);
    release.send(()).unwrap();
    let bytes = logger.finish().unwrap().unwrap();
    assert_eq!(ran.load(Ordering::SeqCst), 101);
    assert_eq!(
        entity_paths_from_bytes(&bytes).unwrap(),
        BTreeSet::from(["scalars/busy".to_owned(), "scalars/first".to_owned()])
    );
}

#[test]
fn a_panicking_job_is_reported_and_does_not_stop_the_worker() {
    let logger = Logger::new("rgmp_test", Sink::Memory).unwrap();
    logger.submit(|_| panic!("boom in a job"));
    logger.submit(|rec| log_scalar(rec, "scalars/after", 2.0));
    let err = logger.finish().unwrap_err();
    assert!(
        matches!(&err, RerunError::JobPanicked { message } if message.contains("boom")),
        "{err}"
    );
}

#[test]
fn dropping_the_logger_flushes_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("dropped.rrd");
    {
        let logger = Logger::new("rgmp_test", Sink::File(rrd.clone())).unwrap();
        logger.submit(|rec| log_text(rec, paths::GSS_DECISION, "dropped, not finished"));
    }
    assert_eq!(
        entity_paths(&rrd).unwrap(),
        BTreeSet::from([paths::GSS_DECISION.to_owned()])
    );
}

/// Not a timed check: prints what a trial-sized logging job costs inline and what submitting
/// it costs the caller. Run with
/// `cargo test -p rgmp-rerun --test roundtrip -- --ignored --nocapture`.
#[test]
#[ignore]
fn measure_submit_versus_inline_logging() {
    use std::time::Instant;
    let robot = Arc::new(Robot::default_arm().unwrap());
    let image = Arc::new(image::RgbImage::from_fn(640, 480, |x, y| {
        image::Rgb([x as u8, y as u8, 7])
    }));
    let maps: Arc<Vec<DecayMap>> = Arc::new(
        (1..=3)
            .map(|stage| {
                let side = 32 >> (stage - 1);
                DecayMap {
                    stage,
                    height: side,
                    width: side,
                    channels: 1,
                    mean: (0..side * side).map(|i| (i % 7) as f32).collect(),
                    per_channel: None,
                }
            })
            .collect(),
    );
    let job = |robot: Arc<Robot>, image: Arc<image::RgbImage>, maps: Arc<Vec<DecayMap>>| {
        move |rec: &rgmp_rerun::rerun::RecordingStream| {
            log_image(rec, paths::CAMERA_IMAGE, &image, ImageCodec::default())?;
            log_decay_maps(rec, &maps, [640, 480])?;
            let poses = robot.fk(&JointTarget([0.1, -0.4, 1.2, 0.0, 0.8, 0.0]), 0.02);
            log_robot(
                rec,
                paths::ROBOT_A_STAR,
                &robot,
                &poses,
                [200, 120, 40, 160],
            )
        }
    };
    let n = 50;
    let (rec, _storage) = rgmp_rerun::rerun::RecordingStreamBuilder::new("rgmp_bench")
        .memory()
        .unwrap();
    let t = Instant::now();
    for i in 0..n {
        rec.set_time_sequence(paths::TRIAL, i);
        job(robot.clone(), image.clone(), maps.clone())(&rec).unwrap();
    }
    let inline = t.elapsed() / n as u32;
    let logger = Logger::new("rgmp_bench", Sink::Memory).unwrap();
    let t = Instant::now();
    for _ in 0..n {
        logger.submit(job(robot.clone(), image.clone(), maps.clone()));
    }
    let submit = t.elapsed() / n as u32;
    logger.finish().unwrap();
    println!(
        "per trial-sized job: inline {inline:?}, submit {submit:?} ({:.0}x)",
        inline.as_secs_f64() / submit.as_secs_f64()
    );
}
