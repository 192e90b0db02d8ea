//! Recording checks: round trip, discard/re-record, SIGKILL mid-episode + recover, torn tails,
//! bit flips, non-MCAP input, and import of the reference layout.

use image::{Rgb, RgbImage};
use k::nalgebra::{Isometry3, Translation3, UnitQuaternion};
use rgmp::record::{
    import_folder, inspect, inspect_bytes, read_episodes, recover, DepthImage, Episode,
    EpisodeFilter, EpisodeMeta, EpisodeReader, Frame, ImportOptions, JointSample, Provenance,
    RecordError, Recorder, RecorderOptions, Split, Timestamp,
};
use rgmp::scene::Camera;
use rgmp::{JointTarget, Skill};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};

const SKILLS: [Skill; 3] = [Skill::SideGrasp, Skill::LiftUp, Skill::TopPinch];
const OBJECTS: [&str; 2] = ["fanta", "tissue"];

/// A cheap deterministic hash for synthetic pixels.
fn mix(mut x: u64) -> u64 {
    x ^= x >> 33;
    x = x.wrapping_mul(0xff51afd7ed558ccd);
    x ^= x >> 33;
    x = x.wrapping_mul(0xc4ceb9fe1a85ec53);
    x ^ (x >> 33)
}

fn image(seed: u64, w: u32, h: u32) -> RgbImage {
    RgbImage::from_fn(w, h, |x, y| {
        let n = mix(seed * 1_000_003 + (y * w + x) as u64);
        Rgb([
            (x * 4) as u8 ^ (n as u8 & 7),
            (y * 5) as u8,
            (seed as u8).wrapping_mul(37) ^ ((n >> 8) as u8 & 3),
        ])
    })
}

/// Episode `i` of a deterministic test set: real-looking (jittered) capture times, frames,
/// depth on even episodes, a perturbed calibrated camera.
fn episode(i: usize) -> Episode {
    let t0 = Timestamp(1_765_000_000_000_000_000 + i as u64 * 7_000_000_000);
    let (w, h) = (64, 48);
    let jitter = |k: u64| (mix(i as u64 * 977 + k) % 900_000) as f64 * 1e-9;
    let camera = Camera::head(w, h).perturbed(&Isometry3::from_parts(
        Translation3::new(0.001 * i as f64, 0.0, -0.002),
        UnitQuaternion::from_euler_angles(0.01 * i as f64, -0.003, 0.002),
    ));
    let depth = i.is_multiple_of(2).then(|| {
        DepthImage::from_fn(w, h, |x, y| {
            image::Luma([0.5 + 0.001 * x as f32 + 0.002 * y as f32 + i as f32 * 0.01])
        })
    });
    let frames = (0..3)
        .map(|k| Frame {
            stamp: t0.add_secs(0.2 + k as f64 / 30.0 + jitter(k)),
            rgb: image(i as u64 * 10 + k + 1, w, h),
        })
        .collect();
    let joints = (0..12)
        .map(|k| {
            let s = k as f64 * 0.01;
            JointSample {
                stamp: t0.add_secs(0.1 + s + jitter(100 + k)),
                position: [0.1 * s, -0.2 + s, 0.3, i as f64 * 0.01, 0.5 * s, -0.6],
                velocity: [0.1, 1.0, 0.0, 0.0, 0.5, 0.0],
            }
        })
        .collect();
    let mut meta = EpisodeMeta::new(SKILLS[i % 3], format!("grasp the {}", OBJECTS[i % 2]));
    meta.object = Some(OBJECTS[i % 2].to_string());
    meta.box_px = Some([10.0 + i as f64, 12.5, 30.0, 40.25]);
    meta.scene_seed = Some(1000 + i as u64);
    meta.provenance = Provenance::current(Some(camera), Some(b"<robot name='rgmp_arm6'/>"));
    Episode {
        meta,
        stamp: t0,
        rgb: image(i as u64 * 10, w, h),
        depth,
        frames,
        joints,
        label: JointTarget([
            0.1 * i as f64,
            -0.5,
            1.25,
            0.0,
            -1.0 / 3.0,
            std::f64::consts::PI,
        ]),
    }
}

fn options() -> RecorderOptions {
    RecorderOptions {
        valid_fraction: 0.25,
        ..RecorderOptions::default()
    }
}

fn write_file(path: &Path, n: usize) -> Vec<Episode> {
    let mut rec = Recorder::create_with(path, options()).unwrap();
    let eps: Vec<Episode> = (0..n).map(episode).collect();
    for (i, ep) in eps.iter().enumerate() {
        assert_eq!(rec.write_episode(ep).unwrap(), i);
    }
    assert_eq!(rec.finish().unwrap(), n);
    eps
}

fn assert_same(read: &[rgmp::record::StoredEpisode], written: &[Episode]) {
    assert_eq!(read.len(), written.len());
    for (i, (r, w)) in read.iter().zip(written).enumerate() {
        assert_eq!(r.index, i);
        assert_eq!(r.split, Split::for_index(i, options().valid_fraction));
        assert_eq!(r.episode, *w, "episode {i} differs");
    }
}

#[test]
fn round_trip_is_identical() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demos.mcap");
    let written = write_file(&path, 6);
    let read = read_episodes(&path, &EpisodeFilter::default()).unwrap();
    assert_same(&read, &written);

    // Keep a copy for the independent Python check (core/tests/fixtures/record/check_mcap.py).
    let keep = Path::new(env!("CARGO_TARGET_TMPDIR")).join("record_round_trip.mcap");
    let _ = std::fs::remove_file(&keep);
    std::fs::copy(&path, &keep).unwrap();

    // Filters.
    let lift = read_episodes(&path, &EpisodeFilter::default().skill(Skill::LiftUp)).unwrap();
    assert_eq!(lift.iter().map(|e| e.index).collect::<Vec<_>>(), [1, 4]);
    let tissue = read_episodes(&path, &EpisodeFilter::default().object("tissue")).unwrap();
    assert_eq!(
        tissue.iter().map(|e| e.index).collect::<Vec<_>>(),
        [1, 3, 5]
    );
    let valid = read_episodes(&path, &EpisodeFilter::default().split(Split::Valid)).unwrap();
    assert_eq!(valid.iter().map(|e| e.index).collect::<Vec<_>>(), [3]);

    // The info view and the filter keys metadata.
    let info = inspect(&path);
    assert!(info.problems.is_empty(), "{:?}", info.problems);
    assert!(info.finished);
    assert_eq!(info.profile.as_deref(), Some("ros2"));
    assert_eq!(info.metadata["rgmp_version"], env!("CARGO_PKG_VERSION"));
    let keys = info.filter_keys.unwrap();
    assert_eq!(keys["train"], [0, 1, 2, 4, 5]);
    assert_eq!(keys["valid"], [3]);
    assert_eq!(info.episodes.len(), 6);
    let e0 = &info.episodes[0];
    assert_eq!((e0.frames, e0.joint_states, e0.depth), (4, 12, true));
    let w0 = &written[0];
    let joint_end = w0.joints.iter().map(|j| j.stamp);
    let end = joint_end
        .chain(w0.frames.iter().map(|f| f.stamp))
        .max()
        .unwrap();
    assert_eq!(e0.duration_s, (end.0 - written[0].stamp.0) as f64 * 1e-9);
}

#[test]
fn an_independent_mcap_reader_sees_ros2_cdr_channels() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("demos.mcap");
    write_file(&path, 2);
    let bytes = std::fs::read(&path).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let stats = summary.stats.unwrap();
    // Per episode: camera info, tf, observation, depth (even episodes), 3 frames, 12 joints, record.
    assert_eq!(
        stats.message_count,
        (1 + 1 + 1 + 1 + 3 + 12 + 1) + (1 + 1 + 1 + 3 + 12 + 1)
    );
    let mut by_topic = std::collections::BTreeMap::<String, (String, String, usize)>::new();
    let mut last_time = 0;
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        let e = by_topic.entry(m.channel.topic.clone()).or_insert((
            schema.name.clone(),
            m.channel.message_encoding.clone(),
            0,
        ));
        e.2 += 1;
        if m.channel.message_encoding == "cdr" {
            assert_eq!(&m.data[..4], &[0, 1, 0, 0], "{}", m.channel.topic);
        }
        assert!(m.log_time >= last_time, "messages are in time order");
        last_time = m.log_time;
    }
    let want = [
        (
            "/camera/camera_info",
            "sensor_msgs/msg/CameraInfo",
            "cdr",
            2,
        ),
        (
            "/camera/color/compressed",
            "sensor_msgs/msg/CompressedImage",
            "cdr",
            6,
        ),
        ("/camera/depth/image", "sensor_msgs/msg/Image", "cdr", 1),
        (
            "/camera/observation/compressed",
            "sensor_msgs/msg/CompressedImage",
            "cdr",
            2,
        ),
        ("/joint_states", "sensor_msgs/msg/JointState", "cdr", 24),
        ("/rgmp/episode", "rgmp.EpisodeRecord", "json", 2),
        ("/tf_static", "tf2_msgs/msg/TFMessage", "cdr", 2),
    ];
    let got: Vec<(&str, &str, &str, usize)> = by_topic
        .iter()
        .map(|(t, (s, e, n))| (t.as_str(), s.as_str(), e.as_str(), *n))
        .collect();
    assert_eq!(got, want);
}

#[test]
fn discard_and_rerecord_before_the_episode_ends() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("teleop.mcap");
    let mut rec = Recorder::create(&path).unwrap();
    let e0 = episode(0);
    let stamp = e0.stamp;
    assert!(matches!(
        rec.push_frame(stamp, &e0.rgb),
        Err(RecordError::NoEpisode)
    ));
    assert!(matches!(
        rec.end_episode(e0.label),
        Err(RecordError::NoEpisode)
    ));
    // A bad take, thrown away.
    rec.begin_episode(e0.meta.clone(), stamp, &e0.rgb, None)
        .unwrap();
    rec.push_frame(stamp.add_secs(0.03), &image(99, 64, 48))
        .unwrap();
    assert!(matches!(
        rec.begin_episode(e0.meta.clone(), stamp, &e0.rgb, None),
        Err(RecordError::EpisodeInProgress)
    ));
    assert!(rec.discard_episode());
    assert!(!rec.discard_episode());
    // The re-recorded take.
    let e1 = episode(1);
    assert_eq!(rec.write_episode(&e1).unwrap(), 0);
    // A non-finite label is refused and the episode stays open for a corrected label.
    rec.begin_episode(e0.meta.clone(), stamp, &e0.rgb, None)
        .unwrap();
    assert!(matches!(
        rec.end_episode(JointTarget([f64::NAN; 6])),
        Err(RecordError::InvalidEpisode { field: "label", .. })
    ));
    assert!(rec.in_episode());
    // Still in progress at finish: discarded.
    assert_eq!(rec.finish().unwrap(), 1);
    let read = read_episodes(&path, &EpisodeFilter::default()).unwrap();
    assert_eq!(read.len(), 1);
    assert_eq!(read[0].episode, e1);

    // Never overwrite a recording.
    let err = Recorder::create(&path).err().unwrap();
    assert!(matches!(err, RecordError::Exists { .. }), "{err}");
    assert!(err.to_string().contains("teleop.mcap"), "{err}");
}

const CHILD_ENV: &str = "RGMP_RECORD_CHILD";

/// Run by `sigkill_mid_episode_loses_only_that_episode` in a child process: records `k`
/// episodes, starts episode `k`, says so, and keeps recording frames until it is killed.
#[test]
#[ignore = "child process of sigkill_mid_episode_loses_only_that_episode"]
fn sigkill_child() {
    let Ok(spec) = std::env::var(CHILD_ENV) else {
        panic!("run by sigkill_mid_episode_loses_only_that_episode with {CHILD_ENV} set");
    };
    let (path, k) = spec.rsplit_once('|').unwrap();
    let k: usize = k.parse().unwrap();
    let mut rec = Recorder::create_with(path, options()).unwrap();
    for i in 0..k {
        rec.write_episode(&episode(i)).unwrap();
    }
    let ep = episode(k);
    rec.begin_episode(ep.meta.clone(), ep.stamp, &ep.rgb, ep.depth.as_ref())
        .unwrap();
    // Bounded, in case the parent is gone: about a minute of frames.
    for n in 0..20_000u64 {
        rec.push_frame(ep.stamp.add_secs(n as f64 / 30.0), &ep.rgb)
            .unwrap();
        rec.push_joint_state(&ep.joints[0]).unwrap();
        if n == 0 {
            // On its own line: libtest has printed "test sigkill_child ... " already.
            println!("\nIN_EPISODE {k}");
            use std::io::Write;
            std::io::stdout().flush().unwrap();
        }
        std::thread::sleep(std::time::Duration::from_millis(3));
    }
}

#[test]
fn sigkill_mid_episode_loses_only_that_episode() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("killed.mcap");
    let k = 3;
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "sigkill_child",
            "--exact",
            "--ignored",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, format!("{}|{k}", path.display()))
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let stdout = child.stdout.take().unwrap();
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines().map_while(Result::ok) {
            if line.starts_with("IN_EPISODE") {
                let _ = tx.send(line);
            }
        }
    });
    let ready = rx.recv_timeout(std::time::Duration::from_secs(120));
    if ready.is_err() {
        child.kill().unwrap();
        panic!("the child never reached episode {k}");
    }
    assert_eq!(ready.unwrap(), format!("IN_EPISODE {k}"));
    std::thread::sleep(std::time::Duration::from_millis(50));
    child.kill().unwrap(); // SIGKILL on Unix
    let status = child.wait().unwrap();
    assert!(!status.success());

    // Before recovery: k good episodes, the file named as unfinished.
    let info = inspect(&path);
    assert_eq!(info.episodes.len(), k);
    assert!(!info.finished);
    assert!(
        matches!(info.problems[..], [RecordError::Unfinished { .. }]),
        "{:?}",
        info.problems
    );
    let msg = info.problems[0].to_string();
    assert!(
        msg.contains("killed.mcap") && msg.contains("recover"),
        "{msg}"
    );
    let strict = read_episodes(&path, &EpisodeFilter::default());
    assert!(matches!(strict, Err(RecordError::Unfinished { .. })));
    let lenient: Vec<_> = EpisodeReader::open(&path).unwrap().collect();
    assert_eq!(lenient.len(), k + 1);
    assert!(lenient[..k].iter().all(|e| e.is_ok()));

    // After recovery: episodes 0..k identical, the file finished.
    let fixed = dir.path().join("fixed.mcap");
    let report = recover(&path, &fixed).unwrap();
    assert_eq!(report.kept, (0..k).collect::<Vec<_>>());
    let read = read_episodes(&fixed, &EpisodeFilter::default()).unwrap();
    assert_same(&read, &(0..k).map(episode).collect::<Vec<_>>());
    let info = inspect(&fixed);
    assert!(
        info.problems.is_empty() && info.finished,
        "{:?}",
        info.problems
    );
    assert_eq!(info.filter_keys.unwrap()["valid"], [3usize; 0]);
    assert_eq!(info.metadata["recovered_from"], path.display().to_string());
}

#[test]
fn a_torn_tail_loses_only_the_episode_it_cuts() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("full.mcap");
    let written = write_file(&path, 3);
    let bytes = std::fs::read(&path).unwrap();
    let offsets: Vec<u64> = inspect(&path).episodes.iter().map(|e| e.offset).collect();
    let mut last_kept = 0;
    let cuts: Vec<usize> = (0..80).map(|i| 9 + i * (bytes.len() - 10) / 80).collect();
    for cut in cuts {
        let name = format!("cut{cut}.mcap");
        let info = inspect_bytes(&name, &bytes[..cut]);
        assert!(!info.problems.is_empty(), "cut at {cut} found no problem");
        for p in &info.problems {
            assert!(p.to_string().contains(&name), "{p}");
        }
        // Episodes that start after the cut are gone; the ones kept are a growing prefix.
        let kept = info.episodes.len();
        assert!(kept >= last_kept, "cut {cut}: {kept} < {last_kept}");
        assert!(offsets.iter().filter(|&&o| (o as usize) < cut).count() >= kept);
        last_kept = kept;

        let torn = dir.path().join(&name);
        std::fs::write(&torn, &bytes[..cut]).unwrap();
        let fixed = dir.path().join(format!("fixed{cut}.mcap"));
        let report = recover(&torn, &fixed).unwrap();
        assert_eq!(report.kept, (0..kept).collect::<Vec<_>>());
        let read = read_episodes(&fixed, &EpisodeFilter::default()).unwrap();
        assert_same(&read, &written[..kept]);
    }
    assert_eq!(last_kept, 3, "a cut in the summary keeps every episode");
}

#[test]
fn bit_flips_are_detected_and_never_return_wrong_data() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("flip.mcap");
    let written = write_file(&path, 2);
    let bytes = std::fs::read(&path).unwrap();
    let n = 300;
    for i in 0..n {
        let at = i * (bytes.len() - 1) / (n - 1);
        let mut bad = bytes.clone();
        bad[at] ^= 1 << (i % 8);
        let info = inspect_bytes("flip.mcap", &bad);
        assert!(
            !info.problems.is_empty(),
            "flip at byte {at} of {} went unnoticed",
            bytes.len()
        );
        for p in &info.problems {
            assert!(p.to_string().contains("flip.mcap"), "{p}");
        }
        // Whatever still decodes is exactly what was written.
        match EpisodeReader::from_bytes("flip.mcap", &bad) {
            Err(e) => assert!(matches!(e, RecordError::NotMcap { .. }), "{e}"),
            Ok(reader) => {
                let mut saw_err = false;
                for item in reader {
                    match item {
                        Ok(ep) => assert_eq!(ep.episode, written[ep.index], "flip at {at}"),
                        Err(_) => saw_err = true,
                    }
                }
                assert!(saw_err, "flip at {at}: the strict reader reported nothing");
            }
        }
    }
}

#[test]
fn non_mcap_input_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let text = dir.path().join("notes.mcap");
    std::fs::write(&text, "these are not demonstrations").unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, "").unwrap();
    let png = dir.path().join("image.mcap");
    image(1, 8, 8)
        .save_with_format(&png, image::ImageFormat::Png)
        .unwrap();
    for p in [&text, &empty, &png] {
        let err = read_episodes(p, &EpisodeFilter::default()).unwrap_err();
        assert!(matches!(err, RecordError::NotMcap { .. }), "{err}");
        assert!(err
            .to_string()
            .contains(&*p.file_name().unwrap().to_string_lossy()));
        let info = inspect(p);
        assert!(info.episodes.is_empty());
        assert_eq!(info.problems.len(), 1);
        assert_eq!(info.problems[0].offset(), Some(0));
    }
    let missing = dir.path().join("missing.mcap");
    let info = inspect(&missing);
    assert!(matches!(info.problems[..], [RecordError::Io { .. }]));
    assert!(info.problems[0].to_string().contains("missing.mcap"));
    let info = inspect(dir.path());
    assert!(matches!(info.problems[..], [RecordError::Io { .. }]));
    assert!(recover(&text, dir.path().join("out.mcap")).is_err());
}

fn write_png(dir: &Path, name: &str, seed: u64) -> RgbImage {
    let im = image(seed, 40, 30);
    im.save_with_format(dir.join(name), image::ImageFormat::Png)
        .unwrap();
    im
}

#[test]
fn import_reads_the_reference_layout() {
    let dir = tempfile::tempdir().unwrap();
    let src = dir.path().join("images");
    std::fs::create_dir(&src).unwrap();
    let names = [
        "10,-20,30.5,0,45,90.png",
        "-5,0,0,0,0,180.png",
        "0,1,2,3,4,5.PNG",
    ];
    let images: Vec<RgbImage> = names
        .iter()
        .enumerate()
        .map(|(i, n)| write_png(&src, n, i as u64))
        .collect();
    std::fs::write(src.join("README.txt"), "not an image").unwrap();
    let out = dir.path().join("imported.mcap");
    let mut opts = ImportOptions::new(Skill::SideGrasp);
    opts.object = Some("fanta".into());
    opts.instruction = "grasp the can".into();
    let report = import_folder(&src, &out, &opts).unwrap();
    assert_eq!(report.episodes, 3);
    assert_eq!(report.skipped, [src.join("README.txt")]);
    let read = read_episodes(&out, &EpisodeFilter::default()).unwrap();
    // Sorted by file name: "-5,..." < "0,1,..." < "10,...".
    let order = [1, 2, 0];
    let degrees = [
        [-5.0, 0.0, 0.0, 0.0, 0.0, 180.0],
        [0.0, 1.0, 2.0, 3.0, 4.0, 5.0],
        [10.0, -20.0, 30.5, 0.0, 45.0, 90.0],
    ];
    for (k, ep) in read.iter().enumerate() {
        assert_eq!(ep.episode.rgb, images[order[k]]);
        assert_eq!(ep.episode.label, JointTarget::from_degrees(degrees[k]));
        assert_eq!(ep.episode.meta.skill, Skill::SideGrasp);
        assert_eq!(ep.episode.meta.object.as_deref(), Some("fanta"));
        assert!(ep.episode.joints.is_empty() && ep.episode.frames.is_empty());
    }

    // The reference's train/valid folders keep their split.
    let split_src = dir.path().join("dataset");
    for (sub, n) in [("train", 3), ("valid", 1)] {
        std::fs::create_dir_all(split_src.join(sub)).unwrap();
        for i in 0..n {
            write_png(&split_src.join(sub), &format!("{i},0,0,0,0,0.png"), i);
        }
    }
    let out2 = dir.path().join("split.mcap");
    import_folder(&split_src, &out2, &ImportOptions::new(Skill::LiftUp)).unwrap();
    let info = inspect(&out2);
    let splits: Vec<Split> = info.episodes.iter().map(|e| e.split).collect();
    assert_eq!(
        splits,
        [Split::Train, Split::Train, Split::Train, Split::Valid]
    );
    assert_eq!(info.filter_keys.unwrap()["valid"], [3]);
}

#[test]
fn import_names_the_bad_file_and_leaves_no_output() {
    let dir = tempfile::tempdir().unwrap();
    write_png(dir.path(), "1,2,3,4,5,6.png", 0);
    write_png(dir.path(), "1,2,3.png", 1);
    let out = dir.path().join("out.mcap");
    let err = import_folder(dir.path(), &out, &ImportOptions::new(Skill::TopPinch)).unwrap_err();
    assert!(err.to_string().contains("1,2,3.png"), "{err}");
    assert!(!out.exists());

    let dir = tempfile::tempdir().unwrap();
    write_png(dir.path(), "1,2,3,4,5,6.png", 0);
    std::fs::write(dir.path().join("0,0,0,0,0,0.png"), b"not a png").unwrap();
    let err = import_folder(dir.path(), &out, &ImportOptions::new(Skill::TopPinch)).unwrap_err();
    assert!(err.to_string().contains("0,0,0,0,0,0.png"), "{err}");
    assert!(!out.exists());
}

#[test]
fn a_damaged_middle_episode_is_dropped_and_the_rest_kept() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("middle.mcap");
    let written = write_file(&path, 3);
    let offsets: Vec<u64> = inspect(&path).episodes.iter().map(|e| e.offset).collect();
    let mut bytes = std::fs::read(&path).unwrap();
    let at = offsets[1] as usize + 300; // inside episode 1's chunk
    bytes[at] ^= 0x10;
    let bad = dir.path().join("bad.mcap");
    std::fs::write(&bad, &bytes).unwrap();

    let info = inspect(&bad);
    let kept: Vec<usize> = info.episodes.iter().map(|e| e.index).collect();
    assert_eq!(kept, [0, 2], "{:?} {:?}", offsets, info.problems);
    let text: Vec<String> = info.problems.iter().map(|p| p.to_string()).collect();
    assert!(
        text.iter()
            .any(|t| t.contains("chunk is damaged") && t.contains("bad.mcap")),
        "{text:?}"
    );
    assert!(
        info.problems.iter().any(|p| matches!(
            p,
            RecordError::BadEpisode {
                episode: Some(1),
                ..
            }
        )),
        "{text:?}"
    );

    let fixed = dir.path().join("fixed.mcap");
    let report = recover(&bad, &fixed).unwrap();
    assert_eq!(report.kept, [0, 2]);
    let read = read_episodes(&fixed, &EpisodeFilter::default()).unwrap();
    assert_eq!(read.len(), 2);
    assert_eq!(read[0].episode, written[0]);
    assert_eq!((read[1].index, &read[1].episode), (2, &written[2]));
}

#[test]
fn inputs_the_fuzzer_found_are_problems_not_panics() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/record");
    // A record inside an uncompressed chunk claims more bytes than the chunk holds (this
    // overflowed a subtraction in the mcap crate's reader).
    let bytes = std::fs::read(dir.join("fuzz-crash-record-overruns-chunk.mcap")).unwrap();
    let info = inspect_bytes("crash.mcap", &bytes);
    assert!(!info.problems.is_empty());
    let all: Vec<_> = EpisodeReader::from_bytes("crash.mcap", &bytes)
        .unwrap()
        .collect();
    assert!(all.iter().any(|e| e.is_err()));
    // A chunk index record inside a chunk with a ~2 GB string length (allocated before this fix).
    let bytes = std::fs::read(dir.join("fuzz-oom-chunk-index-in-chunk.mcap")).unwrap();
    let info = inspect_bytes("oom.mcap", &bytes);
    assert!(info
        .problems
        .iter()
        .any(|p| p.to_string().contains("record inside a chunk")));
}
