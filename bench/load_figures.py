"""Load figures for RELIABILITY.md (not a test; takes minutes).

eval:   runs `rgmp eval` over 1,000 trials (4 objects x 250) and samples the process's resident
        set (VmRSS in /proc/PID/status) each time a trial line appears on stderr; prints the
        RSS at trials 1, 10, 100, 200, ..., 1,000 and the growth between trial 100 and 1,000.
record: runs core/examples/record_bench with --episodes 1000 (per-episode recording cost over
        1,000 one-second episodes into one file) in a tmpfs folder.

    export CARGO_TARGET_DIR=$HOME/.cache/rgmp-ci-target
    cargo build --workspace --bins --examples
    rgmp demo --no-window --quick --out /tmp/rgmp-demo        # a skill library
    python3 bench/load_figures.py eval --rgmp $CARGO_TARGET_DIR/debug/rgmp --skills /tmp/rgmp-demo/skills
    python3 bench/load_figures.py record --bench $CARGO_TARGET_DIR/debug/examples/record_bench
"""

import argparse
import json
import subprocess
import sys
import time


def rss_kib(pid):
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    return None


def eval_memory(args):
    objects = args.objects.split(",")
    per_object = -(-args.trials // len(objects))
    total = per_object * len(objects)
    cmd = [
        args.rgmp, "eval", "--skills", args.skills,
        "--objects", ",".join(objects), "--trials", str(per_object),
        "--seed", str(args.seed),
    ]
    print("running:", " ".join(cmd), file=sys.stderr)
    start = time.time()
    p = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    marks = {1, 10} | set(range(100, total + 1, 100))
    samples = {}
    n = 0
    for line in p.stderr:
        if " trial " not in line:
            continue
        n += 1
        if n in marks:
            samples[n] = rss_kib(p.pid)
            print(f"trial {n:>5}: RSS {samples[n] / 1024:.1f} MiB, {time.time() - start:.0f} s",
                  file=sys.stderr, flush=True)
    rc = p.wait()
    if rc != 0:
        sys.exit(f"rgmp eval exited {rc} after {n} trials")
    a, z = samples.get(100), samples.get(total)
    result = {
        "trials": n,
        "seconds": round(time.time() - start, 1),
        "rss_mib": {str(k): round(v / 1024, 1) for k, v in sorted(samples.items())},
        "growth_100_to_last_percent": round(100.0 * (z - a) / a, 2) if a and z else None,
    }
    print(json.dumps(result, indent=2))


def record_cost(args):
    cmd = [args.bench, args.out, "--episodes", str(args.episodes), "--frame-width",
           str(args.frame_width)]
    print("running:", " ".join(cmd), file=sys.stderr)
    subprocess.run(cmd, check=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="what", required=True)
    e = sub.add_parser("eval")
    e.add_argument("--rgmp", required=True)
    e.add_argument("--skills", required=True)
    e.add_argument("--objects", default="fanta,coke,spray,hand")
    e.add_argument("--trials", type=int, default=1000, help="total trials")
    e.add_argument("--seed", type=int, default=3)
    r = sub.add_parser("record")
    r.add_argument("--bench", required=True)
    r.add_argument("--out", default="/dev/shm")
    r.add_argument("--episodes", type=int, default=1000)
    r.add_argument("--frame-width", type=int, default=160)
    args = ap.parse_args()
    {"eval": eval_memory, "record": record_cost}[args.what](args)


if __name__ == "__main__":
    main()
