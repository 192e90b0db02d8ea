//! ARGN speed bench (not a test): forward at batch 1, a training step at batch 8 (forward,
//! backward, AdamW) and the WKV op forward+backward at B=8, C=64, N=1024; optionally the same
//! figures from the PyTorch copy `bench/argn_torch.py`, run in the same process tree, and the
//! ratios.
//!
//! ```text
//! CARGO_TARGET_DIR=... cargo run --release -p rgmp --example argn_bench -- \
//!     [--preset paper] [--threads 2] [--iters 10] [--torch bench/argn_torch.py] \
//!     [--input-size 96] [--widths 24,48,96] [--like-demo]
//! ```

use candle::{Device, Tensor, Var};
use candle_nn::{Optimizer, ParamsAdamW};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rgmp::argn::{ops, optim::AdamW, Argn, ArgnConfig, Normalization, Preset};
use std::process::Command;
use std::time::Instant;

struct Args {
    preset: Preset,
    threads: usize,
    iters: usize,
    warmup: usize,
    torch: Option<String>,
    skip: Vec<String>,
    input_size: Option<usize>,
    widths: Option<[usize; 3]>,
    like_demo: bool,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        preset: Preset::Paper,
        threads: 2,
        iters: 10,
        warmup: 2,
        torch: None,
        skip: vec![],
        input_size: None,
        widths: None,
        like_demo: false,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut val = || it.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--preset" => args.preset = val()?.parse().map_err(|e| format!("{e}"))?,
            "--threads" => args.threads = val()?.parse().map_err(|e| format!("--threads: {e}"))?,
            "--iters" => args.iters = val()?.parse().map_err(|e| format!("--iters: {e}"))?,
            "--warmup" => args.warmup = val()?.parse().map_err(|e| format!("--warmup: {e}"))?,
            "--torch" => args.torch = Some(val()?),
            "--skip" => args.skip.push(val()?),
            "--input-size" => {
                args.input_size = Some(val()?.parse().map_err(|e| format!("--input-size: {e}"))?)
            }
            "--widths" => {
                let v: Vec<usize> = val()?
                    .split(',')
                    .map(|w| w.parse().map_err(|e| format!("--widths: {e}")))
                    .collect::<Result<_, _>>()?;
                args.widths = Some(v.try_into().map_err(|_| "--widths needs A,B,C")?);
            }
            "--like-demo" => args.like_demo = true,
            other => return Err(format!("unknown argument {other}")),
        }
    }
    if args.torch.is_some()
        && (args.input_size.is_some() || args.widths.is_some() || args.like_demo)
    {
        return Err(
            "--torch compares the presets as they are: drop --input-size, --widths and \
             --like-demo"
                .into(),
        );
    }
    Ok(args)
}

fn random(shape: &[usize], seed: u64) -> candle::Result<Tensor> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.gen_range(-1.0..1.0)).collect();
    Tensor::from_vec(v, shape, &Device::Cpu)
}

/// Process CPU time (all threads, user + system) in ms.
fn cpu_ms() -> f64 {
    #[repr(C)]
    struct Timespec {
        sec: i64,
        nsec: i64,
    }
    extern "C" {
        fn clock_gettime(clock: i32, ts: *mut Timespec) -> i32;
    }
    const CLOCK_PROCESS_CPUTIME_ID: i32 = 2;
    let mut ts = Timespec { sec: 0, nsec: 0 };
    // SAFETY: a valid pointer to a timespec; the clock id exists on Linux.
    let rc = unsafe { clock_gettime(CLOCK_PROCESS_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return f64::NAN;
    }
    ts.sec as f64 * 1e3 + ts.nsec as f64 * 1e-6
}

/// Best wall time in ms of `iters` runs after `warmup` runs (the minimum: on a machine shared
/// with builds the fastest run is the least disturbed), and the mean process CPU time per run.
fn time_ms(
    (warmup, iters): (usize, usize),
    mut f: impl FnMut() -> candle::Result<()>,
) -> candle::Result<(f64, f64)> {
    for _ in 0..warmup {
        f()?;
    }
    let mut best = f64::INFINITY;
    let iters = iters.max(1);
    let cpu0 = cpu_ms();
    for _ in 0..iters {
        let s = Instant::now();
        f()?;
        best = best.min(s.elapsed().as_secs_f64() * 1e3);
    }
    Ok((best, (cpu_ms() - cpu0) / iters as f64))
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    rgmp::argn::ops::tame_candle_workers();
    let args = parse_args()?;
    // candle's elementwise kernels use their own thread pool: size it like rayon's.
    // candle reads RAYON_NUM_THREADS on every matmul (else it re-reads /proc/cpuinfo).
    std::env::set_var("CANDLE_NUM_THREADS", args.threads.to_string());
    std::env::set_var("RAYON_NUM_THREADS", args.threads.to_string());
    rayon::ThreadPoolBuilder::new()
        .num_threads(args.threads)
        .build_global()?;
    let mut cfg = ArgnConfig::preset(args.preset);
    if let Some(size) = args.input_size {
        cfg.input_size = size;
    }
    if let Some(widths) = args.widths {
        cfg.widths = widths;
    }
    if args.like_demo {
        // The demo's skills: the GSS target mask as a fourth channel, the keypoint head.
        cfg.target_channel = true;
        cfg.head = rgmp::argn::Head::Keypoints;
    }
    cfg.validate()?;
    let s = cfg.input_size;
    let c = cfg.input_channels();
    let argn = Argn::new(&cfg, Normalization::default(), 0)?;
    println!(
        "ARGN `{}` preset, {s}x{s}, widths {:?}, {:?} head, {c} input channels, {} parameters, {} threads",
        args.preset,
        cfg.widths,
        cfg.head,
        argn.parameter_count(),
        args.threads
    );
    let mut results: Vec<(&str, (f64, f64))> = vec![];

    if !args.skip.iter().any(|s| s == "forward") {
        let x1 = random(&[1, c, s, s], 1)?;
        let ms = time_ms((args.warmup, args.iters), || {
            argn.forward(&x1, false).map_err(candle::Error::wrap)?;
            Ok(())
        })?;
        results.push(("forward_b1_ms", ms));
        println!(
            "forward, batch 1:           {:8.2} ms (CPU {:8.2} ms)",
            ms.0, ms.1
        );
    }

    if !args.skip.iter().any(|s| s == "train") {
        let x8 = random(&[8, c, s, s], 2)?;
        let y8 = random(&[8, 6], 3)?;
        let mut opt = AdamW::new(argn.trainable_vars(), ParamsAdamW::default())?;
        let ms = time_ms((args.warmup, args.iters), || {
            let out = argn.forward(&x8, true).map_err(candle::Error::wrap)?;
            let loss = (out - &y8)?.sqr()?.mean_all()?;
            opt.backward_step(&loss)
        })?;
        results.push(("train_step_b8_ms", ms));
        println!(
            "training step, batch 8:     {:8.2} ms (CPU {:8.2} ms)",
            ms.0, ms.1
        );
    }

    if !args.skip.iter().any(|s| s == "wkv") {
        let (b, c, n) = (8, 64, 1024);
        let w = Var::from_tensor(&(random(&[b, c, n], 4)?.affine(0.5, 0.5))?)?;
        let kv = Var::from_tensor(&random(&[b, 2 * c, n], 5)?)?;
        let u = Var::from_tensor(&(random(&[c], 7)?.affine(0.5, 0.5))?)?;
        let r = random(&[b, c, n], 8)?;
        let fwd = time_ms((args.warmup, args.iters), || {
            ops::wkv_packed(&w, &kv, &u).map(|_| ())
        })?;
        let ms = time_ms((args.warmup, args.iters), || {
            let out = ops::wkv_packed(&w, &kv, &u)?;
            (out * &r)?.sum_all()?.backward().map(|_| ())
        })?;
        let g = random(&[b, c, n], 9)?;
        let op = time_ms((args.warmup, args.iters), || {
            let out = ops::wkv_packed(&w, &kv, &u)?;
            let grads = ops::wkv_packed_grads(&w, &kv, &u, &g)?;
            drop((out, grads));
            Ok(())
        })?;
        results.push(("wkv_fwd_ms", fwd));
        results.push(("wkv_fwd_bwd_ms", op));
        results.push(("wkv_fwd_bwd_autodiff_ms", ms));
        println!(
            "WKV B=8 C=64 N=1024: fwd {:6.2} ms, fwd+bwd {:6.2} ms (CPU {:6.2} ms; goal <= 5 ms), \
             through candle autodiff with a loss {:6.2} ms",
            fwd.0, op.0, op.1, ms.0
        );
    }

    if let Some(script) = &args.torch {
        println!("running {script} ...");
        let out = Command::new("python3")
            .arg(script)
            .args(["--preset", args.preset.as_str()])
            .args(["--threads", &args.threads.to_string()])
            .args(["--iters", &args.iters.to_string()])
            .arg("--json")
            .output()?;
        if !out.status.success() {
            return Err(
                format!("{script} failed: {}", String::from_utf8_lossy(&out.stderr)).into(),
            );
        }
        let text = String::from_utf8(out.stdout)?;
        let line = text
            .lines()
            .rev()
            .find(|l| l.trim_start().starts_with('{'))
            .ok_or("no JSON line from the PyTorch bench")?;
        let torch: serde_json::Value = serde_json::from_str(line)?;
        println!("PyTorch {}:", torch["torch_version"]);
        println!("  (wall: best of runs; CPU: process CPU time per run, all threads)");
        for (key, (ours, ours_cpu)) in &results {
            for variant in ["", "_surrogate_wkv"] {
                let tkey = format!("{}{}", key.trim_end_matches("_ms"), variant) + "_ms";
                let ckey = tkey.trim_end_matches("_ms").to_string() + "_cpu_ms";
                if let (Some(t), Some(tc)) = (torch[&tkey].as_f64(), torch[&ckey].as_f64()) {
                    println!(
                        "  {tkey:<32} wall: torch {t:8.2} rgmp {ours:8.2} ratio {:5.2} | \
                         CPU: torch {tc:8.2} rgmp {ours_cpu:8.2} ratio {:5.2}",
                        ours / t,
                        ours_cpu / tc
                    );
                }
            }
        }
    }
    Ok(())
}
