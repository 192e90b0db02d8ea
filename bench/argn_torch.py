"""PyTorch copy of rgmp's ARGN (core/src/argn/model.rs), for a CPU speed comparison.

Same architecture, sizes and initialisation as the Rust network: stem (conv 7x7/2, BN, ReLU,
max-pool 3x3/2/1), three stages of ARGN blocks (pre-LayerNorm over channels, spatial mixing
with ADM decay, 2-D axial RoPE and the WKV recurrence, channel mixing), conv 3x3/2 + BN + ReLU
between stages, fusion with learned alphas, spatial head. The WKV recurrence is a C++
extension (the same max-tracking scan and hand-written backward as rgmp's op, parallel over
(batch, channel) with at::parallel_for), compiled on first use with torch.utils.cpp_extension.
A second set of timings replaces WKV by a trivial elementwise surrogate that still carries
gradients to w, k, v and u: a lower bound on what any PyTorch WKV could cost.

    pip install torch ninja
    python3 bench/argn_torch.py [--preset paper] [--threads 2] [--iters 10] [--json] [--check]
"""

import argparse
import json
import time

import torch
import torch.nn as nn
import torch.nn.functional as F

PRESETS = {
    "paper": (128, (64, 128, 256), 32),
    "small": (128, (32, 64, 128), 16),
    "tiny": (64, (8, 16, 32), 8),
}

WKV_CPP = r"""
#include <torch/extension.h>
#include <ATen/Parallel.h>
#include <cmath>
#include <vector>

static inline void merge(float x, float y, float &e1, float &e2, float &m) {
    if (x >= y) { e1 = 1.f; e2 = std::exp(y - x); m = x; }
    else { e1 = std::exp(x - y); e2 = 1.f; m = y; }
}

torch::Tensor wkv_forward(torch::Tensor w, torch::Tensor k, torch::Tensor v, torch::Tensor u) {
    auto out = torch::empty_like(k);
    const int64_t C = k.size(1), N = k.size(2), S = k.size(0) * C;
    const float *W = w.data_ptr<float>(), *K = k.data_ptr<float>(), *V = v.data_ptr<float>();
    const float *U = u.data_ptr<float>();
    float *O = out.data_ptr<float>();
    at::parallel_for(0, S, 1, [&](int64_t s0, int64_t s1) {
        for (int64_t s = s0; s < s1; ++s) {
            const float *ws = W + s * N, *ks = K + s * N, *vs = V + s * N;
            float *o = O + s * N;
            const float uu = U[s % C];
            o[0] = vs[0];
            float a = vs[0], b = 1.f, p = ks[0];
            for (int64_t i = 1; i < N; ++i) {
                float e1, e2, q, f1, f2;
                merge(p, uu + ks[i], e1, e2, q);
                o[i] = (e1 * a + e2 * vs[i]) / (e1 * b + e2);
                merge(p - ws[i], ks[i], f1, f2, q);
                a = f1 * a + f2 * vs[i];
                b = f1 * b + f2;
                p = q;
            }
        }
    });
    return out;
}

std::vector<torch::Tensor> wkv_backward(torch::Tensor w, torch::Tensor k, torch::Tensor v,
                                        torch::Tensor u, torch::Tensor g) {
    auto dw = torch::zeros_like(w), dk = torch::zeros_like(k), dv = torch::zeros_like(v);
    const int64_t B = k.size(0), C = k.size(1), N = k.size(2), S = B * C;
    auto du_seq = torch::zeros({B, C}, k.options());
    const float *W = w.data_ptr<float>(), *K = k.data_ptr<float>(), *V = v.data_ptr<float>();
    const float *U = u.data_ptr<float>(), *G = g.data_ptr<float>();
    float *DW = dw.data_ptr<float>(), *DK = dk.data_ptr<float>(), *DV = dv.data_ptr<float>();
    float *DU = du_seq.data_ptr<float>();
    at::parallel_for(0, S, 1, [&](int64_t s0, int64_t s1) {
        std::vector<float> st(6 * N);
        for (int64_t s = s0; s < s1; ++s) {
            const float *ws = W + s * N, *ks = K + s * N, *vs = V + s * N, *gs = G + s * N;
            float *dws = DW + s * N, *dks = DK + s * N, *dvs = DV + s * N;
            const float uu = U[s % C];
            float a = vs[0], b = 1.f, p = ks[0], du = 0.f;
            dvs[0] = gs[0];
            for (int64_t i = 1; i < N; ++i) {
                float e1, e2, q, f1, f2;
                merge(p, uu + ks[i], e1, e2, q);
                const float inv = 1.f / (e1 * b + e2);
                const float out = (e1 * a + e2 * vs[i]) * inv;
                const float c2 = gs[i] * e2 * inv;
                dvs[i] = c2;
                dks[i] = c2 * (vs[i] - out);
                du += dks[i];
                merge(p - ws[i], ks[i], f1, f2, q);
                float *r = &st[6 * i];
                r[0] = e1 * inv; r[1] = out; r[2] = f1; r[3] = f2; r[4] = a; r[5] = b;
                a = f1 * a + f2 * vs[i];
                b = f1 * b + f2;
                p = q;
            }
            float an = 0.f, ad = 0.f;
            for (int64_t i = N - 1; i >= 1; --i) {
                const float *r = &st[6 * i];
                dvs[i] += r[3] * an;
                dks[i] += r[3] * (an * vs[i] + ad);
                dws[i] = -r[2] * (an * r[4] + ad * r[5]);
                const float gc = gs[i] * r[0];
                an = gc + r[2] * an;
                ad = r[2] * ad - gc * r[1];
            }
            dvs[0] += an;
            dks[0] += an * vs[0] + ad;
            DU[s] = du;
        }
    });
    return {dw, dk, dv, du_seq.sum(0)};
}
"""

_ext = None


def wkv_ext():
    global _ext
    if _ext is None:
        from torch.utils.cpp_extension import load_inline

        _ext = load_inline(
            name="argn_wkv",
            cpp_sources=WKV_CPP,
            functions=["wkv_forward", "wkv_backward"],
            extra_cflags=["-O3"],
            verbose=False,
        )
    return _ext


class WKV(torch.autograd.Function):
    @staticmethod
    def forward(ctx, w, k, v, u):
        w, k, v, u = (t.contiguous() for t in (w, k, v, u))
        ctx.save_for_backward(w, k, v, u)
        return wkv_ext().wkv_forward(w, k, v, u)

    @staticmethod
    def backward(ctx, g):
        w, k, v, u = ctx.saved_tensors
        return tuple(wkv_ext().wkv_backward(w, k, v, u, g.contiguous()))


def wkv_cpp(w, k, v, u):
    return WKV.apply(w, k, v, u)


def wkv_surrogate(w, k, v, u):
    """Not WKV: three elementwise ops that reach every input (a lower bound on cost)."""
    return v + w * k * u[None, :, None]


def wkv_loop(w, k, v, u):
    """Direct recurrence in float64, for --check."""
    w, k, v, u = (t.double() for t in (w, k, v, u))
    B, C, N = k.shape
    out = torch.empty_like(k)
    out[:, :, 0] = v[:, :, 0]
    n = torch.exp(k[:, :, 0]) * v[:, :, 0]
    d = torch.exp(k[:, :, 0])
    for i in range(1, N):
        e = torch.exp(u[None, :] + k[:, :, i])
        out[:, :, i] = (n + e * v[:, :, i]) / (d + e)
        decay = torch.exp(-w[:, :, i])
        n = n * decay + torch.exp(k[:, :, i]) * v[:, :, i]
        d = d * decay + torch.exp(k[:, :, i])
    return out


class LayerNorm2d(nn.Module):
    def __init__(self, c):
        super().__init__()
        self.weight = nn.Parameter(torch.ones(c))
        self.bias = nn.Parameter(torch.zeros(c))

    def forward(self, x):
        y = F.layer_norm(x.permute(0, 2, 3, 1), x.shape[1:2], self.weight, self.bias, 1e-5)
        return y.permute(0, 3, 1, 2)


class Rope2d(nn.Module):
    def __init__(self, c, h, w):
        super().__init__()
        pairs, half = c // 2, c // 4
        cos = torch.empty(pairs, h, w)
        sin = torch.empty(pairs, h, w)
        ys = torch.arange(h, dtype=torch.float64)[:, None].expand(h, w)
        xs = torch.arange(w, dtype=torch.float64)[None, :].expand(h, w)
        for j in range(pairs):
            t, pos = (j, ys) if j < half else (j - half, xs)
            theta = 100.0 ** (-t / half)
            cos[j] = torch.cos(pos * theta).float()
            sin[j] = torch.sin(pos * theta).float()
        self.register_buffer("cos", cos[None])
        self.register_buffer("sin", sin[None])

    def forward(self, x):
        b, c, h, w = x.shape
        x0, x1 = x[:, 0::2], x[:, 1::2]
        y0 = x0 * self.cos - x1 * self.sin
        y1 = x0 * self.sin + x1 * self.cos
        return torch.stack((y0, y1), dim=2).reshape(b, c, h, w)


def srelu(x):
    return torch.relu(x).square()


class Block(nn.Module):
    def __init__(self, c, h, w, wkv, rope=True, adm=True):
        super().__init__()
        self.wkv = wkv
        self.norm1 = LayerNorm2d(c)
        self.adm = adm
        if adm:
            self.decay3 = nn.Conv2d(c, c, 3, padding=1)
            self.decay1 = nn.Conv2d(c, c, 1)
        else:
            self.decay = nn.Parameter(torch.zeros(c))
        self.key_value = nn.Conv2d(c, 2 * c, 1)
        self.receptance = nn.Conv2d(c, c, 1)
        self.bonus = nn.Parameter(torch.zeros(c))
        self.rope = Rope2d(c, h, w) if rope else None
        self.norm2 = LayerNorm2d(c)
        self.gate = nn.Conv2d(c, c, 1)
        self.cvalue = nn.Conv2d(c, c, 3, padding=1)

    def forward(self, x):
        b, c, h, w = x.shape
        f0 = self.norm1(x)
        if self.adm:
            wd = torch.sigmoid(self.decay1(srelu(self.decay3(f0))))
        else:
            wd = torch.sigmoid(self.decay)[None, :, None, None].expand(b, c, h, w)
        fr = self.rope(f0) if self.rope is not None else f0
        k, v = self.key_value(fr).reshape(b, 2 * c, h * w).chunk(2, dim=1)
        r = torch.sigmoid(self.receptance(f0))
        y = self.wkv(wd.reshape(b, c, h * w), k, v, torch.sigmoid(self.bonus))
        x = x + r * y.reshape(b, c, h, w)
        f = self.norm2(x)
        return x + torch.sigmoid(self.gate(f)) * srelu(self.cvalue(f))


class Argn(nn.Module):
    """PyTorch's default conv/linear init is U(+-1/sqrt(fan_in)), as in rgmp."""

    def __init__(self, preset="paper", wkv=wkv_cpp):
        super().__init__()
        s, (c1, c2, c3), hc = PRESETS[preset]
        self.stem = nn.Sequential(
            nn.Conv2d(3, c1, 7, 2, 3, bias=False),
            nn.BatchNorm2d(c1),
            nn.ReLU(),
            nn.MaxPool2d(3, 2, 1),
        )
        widths = (c1, c2, c3)
        side = s // 4
        self.stages = nn.ModuleList()
        self.downs = nn.ModuleList()
        for i, c in enumerate(widths):
            if i > 0:
                self.downs.append(
                    nn.Sequential(
                        nn.Conv2d(widths[i - 1], c, 3, 2, 1, bias=False),
                        nn.BatchNorm2d(c),
                        nn.ReLU(),
                    )
                )
            sd = side >> i
            self.stages.append(nn.Sequential(Block(c, sd, sd, wkv), Block(c, sd, sd, wkv)))
        self.proj1 = nn.Conv2d(c1, c3, 1)
        self.proj2 = nn.Conv2d(c2, c3, 1)
        self.alpha = nn.Parameter(torch.ones(3))
        self.head_conv = nn.Conv2d(c3, hc, 3, 2, 1)
        self.head = nn.Linear(hc * (side // 2) ** 2, 6)

    def forward(self, x):
        x = self.stem(x)
        feats = []
        for i, stage in enumerate(self.stages):
            if i > 0:
                x = self.downs[i - 1](x)
            x = stage(x)
            feats.append(x)
        f1, f2, f3 = feats
        p2 = F.interpolate(self.proj2(f2), scale_factor=2, mode="nearest")
        p3 = F.interpolate(f3, scale_factor=4, mode="nearest")
        fused = self.alpha[0] * self.proj1(f1) + self.alpha[1] * p2 + self.alpha[2] * p3
        return self.head(self.head_conv(fused).flatten(1))


def best_ms(iters, fn, warmup=2):
    """(best wall ms, mean process CPU ms) of `iters` runs: on a shared machine the fastest run
    is the least disturbed; CPU time counts all threads."""
    for _ in range(warmup):
        fn()
    t = []
    iters = max(1, iters)
    c0 = time.process_time()
    for _ in range(iters):
        s = time.perf_counter()
        fn()
        t.append((time.perf_counter() - s) * 1e3)
    return min(t), (time.process_time() - c0) * 1e3 / iters


def bench_model(preset, wkv, iters):
    torch.manual_seed(0)
    s = PRESETS[preset][0]
    model = Argn(preset, wkv)
    x1 = torch.rand(1, 3, s, s) * 2 - 1
    x8 = torch.rand(8, 3, s, s) * 2 - 1
    y8 = torch.rand(8, 6) * 2 - 1
    model.eval()

    def fwd():
        with torch.no_grad():
            model(x1)

    forward = best_ms(iters, fwd)
    model.train()
    opt = torch.optim.AdamW(model.parameters(), lr=1e-3, weight_decay=0.01)

    def step():
        opt.zero_grad(set_to_none=True)
        loss = F.mse_loss(model(x8), y8)
        loss.backward()
        opt.step()

    train = best_ms(iters, step)
    params = sum(p.numel() for p in model.parameters())
    return forward, train, params


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--preset", default="paper", choices=sorted(PRESETS))
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--iters", type=int, default=10)
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--check", action="store_true", help="check the C++ WKV against a loop")
    a = ap.parse_args()
    torch.set_num_threads(a.threads)
    torch.set_num_interop_threads(1)

    if a.check:
        torch.manual_seed(1)
        B, C, N = 2, 3, 50
        w = torch.rand(B, C, N, dtype=torch.float32, requires_grad=True)
        k = ((torch.rand(B, C, N) * 2 - 1) * 50).requires_grad_()
        v = (torch.rand(B, C, N) * 2 - 1).requires_grad_()
        u = torch.rand(C, requires_grad=True)
        ref = wkv_loop(w, k, v, u)
        out = wkv_cpp(w, k, v, u)
        print("max |cpp - loop| forward:", (out.double() - ref).abs().max().item())
        r = torch.rand(B, C, N)
        g1 = torch.autograd.grad((out * r).sum(), (w, k, v, u))
        g2 = torch.autograd.grad((ref * r.double()).sum(), (w, k, v, u))
        for name, x, y in zip("wkvu", g1, g2):
            print(f"max |grad {name}| diff:", (x.double() - y).abs().max().item())

    results = {"torch_version": torch.__version__, "threads": a.threads, "preset": a.preset}
    fwd, train, params = bench_model(a.preset, wkv_cpp, a.iters)
    results.update(forward_b1_ms=fwd[0], forward_b1_cpu_ms=fwd[1])
    results.update(train_step_b8_ms=train[0], train_step_b8_cpu_ms=train[1], parameters=params)
    fwd_s, train_s, _ = bench_model(a.preset, wkv_surrogate, a.iters)
    results.update(forward_b1_surrogate_wkv_ms=fwd_s[0], forward_b1_surrogate_wkv_cpu_ms=fwd_s[1])
    results.update(
        train_step_b8_surrogate_wkv_ms=train_s[0], train_step_b8_surrogate_wkv_cpu_ms=train_s[1]
    )

    B, C, N = 8, 64, 1024
    torch.manual_seed(2)
    w = torch.rand(B, C, N) * 0.5 + 0.5
    k = torch.rand(B, C, N) * 2 - 1
    v = torch.rand(B, C, N) * 2 - 1
    u = torch.rand(C) * 0.5 + 0.5
    g = torch.rand(B, C, N)
    fwd = best_ms(a.iters, lambda: wkv_ext().wkv_forward(w, k, v, u))

    def fwd_bwd():
        wkv_ext().wkv_forward(w, k, v, u)
        wkv_ext().wkv_backward(w, k, v, u, g)

    op = best_ms(a.iters, fwd_bwd)
    results.update(wkv_fwd_ms=fwd[0], wkv_fwd_cpu_ms=fwd[1])
    results.update(wkv_fwd_bwd_ms=op[0], wkv_fwd_bwd_cpu_ms=op[1])
    if a.json:
        print(json.dumps(results))
    else:
        for key, val in results.items():
            print(f"{key:>38}: {val:.2f}" if isinstance(val, float) else f"{key:>38}: {val}")


if __name__ == "__main__":
    main()
