#!/usr/bin/env python3
"""EM on 10,000 x 6, K = 6, 100 iterations: rgmp (release, one thread) against scikit-learn
(one thread) in one run, from the same initial responsibilities. Not a test.

    pip install scikit-learn numpy threadpoolctl
    python3 bench/gmm_bench.py [--repeat 5]

Both run with tol = 0, so both do all 100 iterations (checked), and start from the same
responsibilities (scikit-learn through its own `_initialize(X, resp)`, as in
core/tests/fixtures/gmm/make_fixtures.py). Each round runs `--repeat` fits of rgmp, then of
scikit-learn; the median and minimum over all rounds are printed, and the final lower bounds are
compared too. Only the fit is timed (not loading the CSVs). numpy runs with OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 and with
OPENBLAS_CORETYPE / OPENBLAS_L2_SIZE unset (they slow a current OpenBLAS; see the machine notes);
the BLAS kernel in use is printed.
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))

SKLEARN = r"""
import json, sys, time, warnings
import numpy as np
from sklearn.mixture import GaussianMixture
from threadpoolctl import threadpool_info

class GaussianMixtureFromResp(GaussianMixture):
    def _initialize_parameters(self, X, random_state, xp=None):
        self._initialize(X, self.resp_init)

X = np.loadtxt(sys.argv[1], delimiter=",")
resp = np.loadtxt(sys.argv[2], delimiter=",")
repeat, max_iter = int(sys.argv[3]), int(sys.argv[4])
warnings.simplefilter("ignore")
seconds = []
for _ in range(repeat):
    g = GaussianMixtureFromResp(n_components=resp.shape[1], covariance_type="full",
                                tol=0.0, max_iter=max_iter)
    g.resp_init = resp
    t = time.perf_counter()
    g.fit(X)
    seconds.append(time.perf_counter() - t)
blas = [(i["internal_api"], i.get("architecture"), i["num_threads"]) for i in threadpool_info()]
print(json.dumps({"seconds": seconds, "n_iter": int(g.n_iter_),
                  "lower_bound": float(g.lower_bound_), "blas": blas}))
"""


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5, help="fits per round and tool")
    ap.add_argument("--rounds", type=int, default=3, help="rounds alternating rgmp / sklearn")
    ap.add_argument("--max-iter", type=int, default=100)
    args = ap.parse_args()

    import numpy as np

    rng = np.random.default_rng(7)
    n, d, k = 10_000, 6, 6
    centers = rng.uniform(-2, 2, size=(k, d))
    labels = rng.integers(0, k, n)
    x = centers[labels] + rng.normal(scale=0.4, size=(n, d)) @ rng.normal(size=(d, d)) * 0.5
    noisy = np.where(rng.random(n) < 0.3, rng.integers(0, k, n), labels)
    resp = 0.6 * np.eye(k)[noisy] + 0.4 * rng.random((n, k))
    resp /= resp.sum(axis=1, keepdims=True)

    with tempfile.TemporaryDirectory() as tmp:
        data_csv, resp_csv = os.path.join(tmp, "x.csv"), os.path.join(tmp, "resp.csv")
        np.savetxt(data_csv, x, delimiter=",", fmt="%.17g")
        np.savetxt(resp_csv, resp, delimiter=",", fmt="%.17g")

        env = dict(os.environ, RAYON_NUM_THREADS="1")
        subprocess.run(["cargo", "build", "--release", "-q", "-p", "rgmp", "--example", "gmm_bench"],
                       cwd=ROOT, check=True, env=env)
        target = env.get("CARGO_TARGET_DIR", os.path.join(ROOT, "target"))
        exe = os.path.join(target, "release", "examples", "gmm_bench")
        py_env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
                      MKL_NUM_THREADS="1")
        py_env.pop("OPENBLAS_CORETYPE", None)
        py_env.pop("OPENBLAS_L2_SIZE", None)
        # Alternate the two so that load from other processes on the machine hits both alike.
        rust_s, sk_s = [], []
        for _ in range(args.rounds):
            rust = json.loads(subprocess.run(
                [exe, data_csv, resp_csv, "--max-iter", str(args.max_iter),
                 "--repeat", str(args.repeat)],
                check=True, env=env, capture_output=True, text=True).stdout)
            sk = json.loads(subprocess.run(
                [sys.executable, "-c", SKLEARN, data_csv, resp_csv, str(args.repeat),
                 str(args.max_iter)],
                check=True, env=py_env, capture_output=True, text=True).stdout)
            rust_s += rust["seconds"]
            sk_s += sk["seconds"]

    assert rust["n_iter"] == sk["n_iter"] == args.max_iter, (rust["n_iter"], sk["n_iter"])
    rel = abs(rust["lower_bound"] - sk["lower_bound"]) / abs(sk["lower_bound"])
    t_rust, t_sk = statistics.median(rust_s), statistics.median(sk_s)
    m_rust, m_sk = min(rust_s), min(sk_s)
    print(f"EM {n}x{d}, K={k}, {args.max_iter} iterations; {len(rust_s)} fits each "
          f"({args.rounds} alternating rounds): median (min)")
    print(f"  rgmp (release, {rust['threads']} rayon thread): {t_rust * 1e3:8.1f} ms "
          f"({m_rust * 1e3:.1f})")
    print(f"  scikit-learn {sk['blas']}: {t_sk * 1e3:8.1f} ms ({m_sk * 1e3:.1f})")
    print(f"  ratio scikit-learn / rgmp: {t_sk / t_rust:.1f}x median, {m_sk / m_rust:.1f}x min")
    print(f"  lower bounds: rgmp {rust['lower_bound']:.12f}, sklearn {sk['lower_bound']:.12f} "
          f"(relative difference {rel:.1e})")


if __name__ == "__main__":
    main()
