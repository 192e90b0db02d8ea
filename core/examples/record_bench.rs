//! Recording benchmark (not a test). Run on one core, in release:
//!
//! ```text
//! cargo build --release -p rgmp --example record_bench
//! taskset -c 1 target/release/examples/record_bench [OUT_DIR]
//! ```
//!
//! 1. PNG levels: encode time and size of a 640×480 camera-like frame at each level.
//! 2. Live: 60 s of teleoperation — 640×480 RGB at 30 Hz plus joint states at 100 Hz — pushed
//!    as fast as possible into one episode, then ended (written + fsync). Keeping up means the
//!    whole thing takes well under 60 s of wall time, and no 1/30 s period's work exceeds 1/30 s.
//! 3. Per-episode cost: 200 episodes of 1 s (30 frames, 100 joint states) into one file; the
//!    time of episode 200 against episode 1. Writing 2.6 GiB to a disk soon runs into the
//!    kernel's dirty-page throttling, which has nothing to do with rgmp: pass a tmpfs folder
//!    (`/dev/shm`) as OUT_DIR to see rgmp's own per-episode cost.
//!
//! `record_bench OUT_DIR --episodes N [--frame-width W]` runs phase 3 only, over N episodes of
//! frames cropped to W×(3W/4) (RELIABILITY.md: 1,000 episodes at 160×120), and prints the
//! thread's CPU time and the median wall time per tenth of the run against the first tenth.

use image::codecs::png::CompressionType;
use image::{ImageEncoder, Rgb, RgbImage};
use rgmp::record::{
    DepthImage, EpisodeMeta, JointSample, Recorder, RecorderOptions, Timestamp, ARM_JOINT_NAMES,
};
use rgmp::scene::Camera;
use rgmp::{JointTarget, Skill};
use std::time::{Duration, Instant};

const W: u32 = 640;
const H: u32 = 480;

/// One block of episodes: CPU time of the recording thread (when known) and median wall time.
type Block = (Option<f64>, f64);

/// A camera-like frame: a lit table, two objects that move with `t`, and sensor noise.
fn frame(t: usize) -> RgbImage {
    let mut state = 0x9e37_79b9_7f4a_7c15u64 ^ (t as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    let ox = 200 + (t * 3 % 200) as u32;
    RgbImage::from_fn(W, H, |x, y| {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        let noise = (state % 7) as i32 - 3;
        let shade = 90 + (y * 80 / H) as i32 + (x * 20 / W) as i32;
        let (r, g, b) = if (ox..ox + 60).contains(&x) && (200..330).contains(&y) {
            (200, 60, 20) // a can
        } else if (100..190).contains(&x) && (300..340).contains(&y) {
            (230, 230, 235) // a tissue
        } else {
            (shade, shade - 10, shade - 25)
        };
        let c = |v: i32| (v + noise).clamp(0, 255) as u8;
        Rgb([c(r), c(g), c(b)])
    })
}

fn meta() -> EpisodeMeta {
    let mut m = EpisodeMeta::new(Skill::SideGrasp, "grasp the fanta can");
    m.object = Some("fanta".into());
    m.box_px = Some([200.0, 200.0, 260.0, 330.0]);
    m.provenance.camera = Some(Camera::head(W, H));
    m
}

fn joint(stamp: Timestamp, k: usize) -> JointSample {
    let s = k as f64 * 0.01;
    JointSample {
        stamp,
        position: [s.sin(), s.cos(), 0.3 * s, 0.0, -s, 0.1],
        velocity: [s.cos(), -s.sin(), 0.3, 0.0, -1.0, 0.0],
    }
}

fn pct(sorted: &[Duration], p: f64) -> Duration {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn ms(d: Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

fn main() {
    // `record_bench [OUT_DIR] [--episodes N] [--frame-width W]`: with --episodes (phase 3 only)
    // the per-episode cost over N episodes, on frames cropped to W pixels wide (4:3), so that
    // 1,000 episodes fit a tmpfs folder.
    let mut args = std::env::args().skip(1);
    let (mut out_dir, mut episodes, mut crop) = (None, None, None);
    while let Some(a) = args.next() {
        let mut num = |name: &str| -> usize {
            args.next()
                .and_then(|v| v.parse().ok())
                .unwrap_or_else(|| panic!("{name} takes a number"))
        };
        match a.as_str() {
            "--episodes" => episodes = Some(num("--episodes")),
            "--frame-width" => crop = Some(num("--frame-width") as u32),
            _ => out_dir = Some(std::path::PathBuf::from(a)),
        }
    }
    let out_dir = out_dir.unwrap_or_else(std::env::temp_dir);
    let frames: Vec<RgbImage> = (0..30).map(frame).collect();
    assert_eq!(ARM_JOINT_NAMES.len(), 6);
    if let Some(n) = episodes {
        let w = crop.unwrap_or(W).min(W);
        let frames: Vec<RgbImage> = frames
            .iter()
            .map(|f| image::imageops::crop_imm(f, 0, 0, w, w * 3 / 4).to_image())
            .collect();
        for sync in [true, false] {
            per_episode_cost(&out_dir, &frames, sync, n);
        }
        return;
    }

    println!("== 1. PNG level for one 640x480 frame (mean of 20 encodes)");
    for (name, level) in [
        ("Fast", CompressionType::Fast),
        ("Default", CompressionType::Default),
        ("Best", CompressionType::Best),
    ] {
        let mut bytes = 0;
        let t = Instant::now();
        for f in frames.iter().take(20) {
            let mut buf = Vec::new();
            image::codecs::png::PngEncoder::new_with_quality(
                &mut buf,
                level,
                image::codecs::png::FilterType::Adaptive,
            )
            .write_image(f.as_raw(), W, H, image::ExtendedColorType::Rgb8)
            .unwrap();
            bytes += buf.len();
        }
        println!(
            "  {name:8} {:7.2} ms/frame  {:6.0} KiB/frame",
            ms(t.elapsed()) / 20.0,
            bytes as f64 / 20.0 / 1024.0
        );
    }

    println!("== 2. 60 s live: 640x480 RGB @ 30 Hz + joint states @ 100 Hz, one episode");
    let path = out_dir.join(format!("record_bench_live_{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let mut rec = Recorder::create_with(&path, RecorderOptions::default()).unwrap();
    let t0 = Timestamp::now();
    let depth = DepthImage::from_pixel(W, H, image::Luma([0.8]));
    let start = Instant::now();
    rec.begin_episode(meta(), t0, &frames[0], Some(&depth))
        .unwrap();
    let mut periods = Vec::with_capacity(1800);
    let mut joints_sent = 0usize;
    for i in 0..1800 {
        let p = Instant::now();
        let stamp = t0.add_secs(i as f64 / 30.0);
        rec.push_frame(stamp, &frames[i % frames.len()]).unwrap();
        // Joint states due up to the next frame (100 Hz).
        let due = ((i + 1) * 100).div_ceil(30);
        while joints_sent < due {
            let s = t0.add_secs(joints_sent as f64 / 100.0);
            rec.push_joint_state(&joint(s, joints_sent)).unwrap();
            joints_sent += 1;
        }
        periods.push(p.elapsed());
    }
    let pushed = start.elapsed();
    let e = Instant::now();
    rec.end_episode(JointTarget([0.1; 6])).unwrap();
    let end_time = e.elapsed();
    rec.finish().unwrap();
    let total = start.elapsed();
    let size = std::fs::metadata(&path).unwrap().len();
    periods.sort();
    println!(
        "  1800 frames + {joints_sent} joint states: pushed in {:.2} s, end_episode (write + fsync) {:.2} s",
        pushed.as_secs_f64(),
        end_time.as_secs_f64()
    );
    println!(
        "  wall {:.2} s for 60 s of data = {:.1}% of real time; per 1/30 s period: median {:.2} ms, p99 {:.2} ms, max {:.2} ms (budget 33.3 ms)",
        total.as_secs_f64(),
        total.as_secs_f64() / 60.0 * 100.0,
        ms(pct(&periods, 0.5)),
        ms(pct(&periods, 0.99)),
        ms(*periods.last().unwrap()),
    );
    println!(
        "  file {:.1} MiB ({:.0} KiB per frame), write rate {:.0} MiB/s during end_episode",
        size as f64 / (1 << 20) as f64,
        size as f64 / 1800.0 / 1024.0,
        size as f64 / (1 << 20) as f64 / end_time.as_secs_f64()
    );
    std::fs::remove_file(&path).unwrap();

    for sync in [true, false] {
        per_episode_cost(&out_dir, &frames, sync, 200);
    }
}

/// Phase 3: `n` one-second episodes; prints the first episodes against the last.
fn per_episode_cost(out_dir: &std::path::Path, frames: &[RgbImage], sync: bool, n: usize) {
    assert!(n >= 20, "at least 20 episodes");
    let (fw, fh) = frames[0].dimensions();
    println!(
        "== 3. {n} episodes of 1 s (30 {fw}x{fh} frames + 100 joint states) in one file, fsync per episode: {sync}"
    );
    let path = out_dir.join(format!("record_bench_{n}_{}.mcap", std::process::id()));
    let _ = std::fs::remove_file(&path);
    let options = RecorderOptions {
        sync,
        ..RecorderOptions::default()
    };
    let mut rec = Recorder::create_with(&path, options).unwrap();
    let (mut times, mut ends) = (Vec::with_capacity(n), Vec::with_capacity(n));
    let mut cpu = Vec::with_capacity(n + 1);
    cpu.push(thread_cpu_secs());
    for ep in 0..n {
        let t0 = Timestamp::now();
        let start = Instant::now();
        rec.begin_episode(meta(), t0, &frames[ep % 30], None)
            .unwrap();
        for i in 0..30 {
            rec.push_frame(t0.add_secs(i as f64 / 30.0), &frames[(ep + i) % 30])
                .unwrap();
        }
        for k in 0..100 {
            rec.push_joint_state(&joint(t0.add_secs(k as f64 / 100.0), k))
                .unwrap();
        }
        let e = Instant::now();
        rec.end_episode(JointTarget([0.01 * ep as f64; 6])).unwrap();
        ends.push(e.elapsed());
        times.push(start.elapsed());
        cpu.push(thread_cpu_secs());
    }
    let f = Instant::now();
    rec.finish().unwrap();
    let finish = f.elapsed();
    let median = |s: &[Duration]| {
        let mut v = s.to_vec();
        v.sort();
        ms(pct(&v, 0.5))
    };
    let (first, last) = (times[0], times[n - 1]);
    println!(
        "  episode 1: {:.1} ms, episode {n}: {:.1} ms (ratio {:.3})",
        ms(first),
        ms(last),
        last.as_secs_f64() / first.as_secs_f64(),
    );
    println!(
        "  median of episodes 1-10: {:.1} ms (end_episode {:.1} ms), of {}-{n}: {:.1} ms (end_episode {:.1} ms): ratio {:.3}",
        median(&times[..10]),
        median(&ends[..10]),
        n - 9,
        median(&times[n - 10..]),
        median(&ends[n - 10..]),
        median(&times[n - 10..]) / median(&times[..10])
    );
    // Blocks of a tenth of the run: CPU time of this thread (immune to other load, 10 ms
    // resolution) and the median wall time, each against the first block.
    let block = n / 10;
    let blocks: Vec<Block> = (0..10)
        .map(|b| {
            let (a, z) = (b * block, (b + 1) * block);
            let cpu = cpu[a].zip(cpu[z]).map(|(a, z)| z - a);
            (cpu, median(&times[a..z]))
        })
        .collect();
    let line = |pick: &dyn Fn(&Block) -> Option<f64>| -> String {
        let base = pick(&blocks[0]);
        blocks
            .iter()
            .map(|b| match (pick(b), base) {
                (Some(v), Some(b0)) if b0 > 0.0 => format!("{:.3}", v / b0),
                _ => "-".into(),
            })
            .collect::<Vec<_>>()
            .join(" ")
    };
    println!(
        "  per block of {block} episodes, against the first block: CPU time of this thread {}",
        line(&|b| b.0)
    );
    println!(
        "  per block of {block} episodes, against the first block: median wall time {}",
        line(&|b| Some(b.1))
    );
    if let (Some(a), Some(b), Some(c), Some(d)) = (cpu[0], cpu[block], cpu[n - block], cpu[n]) {
        println!(
            "  CPU time of this thread: episodes 1-{block} {:.2} s, {}-{n} {:.2} s: ratio {:.3}",
            b - a,
            n - block + 1,
            d - c,
            (d - c) / (b - a)
        );
    }
    let mut sorted = times.clone();
    sorted.sort();
    println!(
        "  all {n}: median {:.1} ms, min {:.1} ms, max {:.1} ms; finish {:.1} ms; file {:.0} MiB",
        ms(pct(&sorted, 0.5)),
        ms(sorted[0]),
        ms(sorted[n - 1]),
        ms(finish),
        std::fs::metadata(&path).unwrap().len() as f64 / (1 << 20) as f64
    );
    std::fs::remove_file(&path).unwrap();
}

/// User + system CPU time of the calling thread, from `/proc/thread-self/stat` (Linux; 10 ms
/// resolution), or `None` elsewhere.
fn thread_cpu_secs() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/thread-self/stat").ok()?;
    // Fields after the parenthesised command name: state is field 3, utime 14, stime 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = f.get(11)?.parse::<f64>().ok()? + f.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
