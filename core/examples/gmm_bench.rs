//! EM timing for `bench/gmm_bench.py` (not a test): fits a full-covariance GMM from given
//! initial responsibilities and prints the wall times as JSON.
//!
//! ```text
//! RAYON_NUM_THREADS=1 cargo run --release -p rgmp --example gmm_bench -- \
//!     DATA.csv RESP.csv [--max-iter 100] [--repeat 5]
//! ```
//! Both CSVs have no header: DATA is `n × D`, RESP is `n × K`. `tol = 0`, so every iteration runs.

use rgmp::gmm::{Data, FitParams, Gmm, Init};
use std::time::Instant;

fn read(path: &str) -> Vec<Vec<f64>> {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    text.lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            l.split(',')
                .map(|v| {
                    v.trim()
                        .parse()
                        .unwrap_or_else(|e| panic!("{path}:{}: {e}", i + 1))
                })
                .collect()
        })
        .collect()
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let flag = |name: &str, default: usize| {
        args.iter()
            .position(|a| a == name)
            .map(|i| args[i + 1].parse().expect("a number"))
            .unwrap_or(default)
    };
    let (max_iter, repeat) = (flag("--max-iter", 100), flag("--repeat", 5));
    let data = Data::from_rows(&read(&args[0])).expect("data");
    let resp = read(&args[1]);
    let k = resp[0].len();
    let params = FitParams::new(k)
        .with_tol(0.0)
        .with_max_iter(max_iter)
        .with_init(Init::Responsibilities(resp));
    let mut seconds = Vec::new();
    let mut gmm = None;
    for _ in 0..repeat {
        let t = Instant::now();
        let g = Gmm::fit(&data, &params).expect("fit");
        seconds.push(t.elapsed().as_secs_f64());
        gmm = Some(g);
    }
    let info = *gmm.expect("repeat >= 1").fit_info().expect("fitted");
    println!(
        "{}",
        serde_json::json!({
            "seconds": seconds,
            "n_iter": info.n_iter,
            "lower_bound": info.lower_bound,
            "threads": rayon::current_num_threads(),
        })
    );
}
