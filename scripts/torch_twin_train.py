#!/usr/bin/env python3
"""The PyTorch twin of a radar-ism *training step* (same layers, shapes, paddings, skips and
loss; random weights and targets), timed on the CPU, so that our burn autodiff step can be
compared with the best-known training framework on exactly our network in one run
(`scripts/train_bench.sh` runs it beside `cargo bench --bench train_step`).

    bash scripts/train_bench.sh        # makes the venv (pinned torch, CPU use only) and runs both
    radar-ism-lab plan www/models/fast.json > plan.json
    python3 scripts/torch_twin_train.py plan.json [--batch 4] [--samples 4,25] [--threads 2] [--steps 7]

It reads the network's plan (`radar-ism-lab plan`: the structure as the Rust code walks it, written
once in `src/model/plan.rs`) instead of re-deriving it from the config, and mirrors
`Ism::forward_tensor` and `loss::variational_loss`:
- input `(x - input_offset) * input_scale`; per encoder level a 2x2 max pool (floor) when
  `pooled`, then its convolutions: `circular_rows` azimuth rows (dim 2) wrapped around, then
  the zero padding `zero_rows` / `zero_cols`, a ReLU when `relu`;
- each level's output resampled onto its Cartesian `skip` grid by the fixed bilinear
  polar-to-Cartesian sampler, the same four taps and weights as `PolarToCartesian::new`
  (`--sampler gather`: index_select + weights + sum, as the Rust tensor path does it;
  `--sampler grid`: `grid_sample` at the same points, one wrapped azimuth row appended so that
  the last row blends with row 0 exactly as the table does);
- decoder levels coarsest first: nearest 2x upsampling of the coarser output, concatenated
  before the skip on channels, its convolutions; the 1x1 head: `mu` = channel 0,
  `gamma = softplus(channel 1) + gamma_floor`;
- the loss with L samples `z = mu + gamma * eps` (eps drawn inside the loss, as in Rust): the
  alpha-weighted BCE from logits, averaged over the samples, on observed cells, times
  omega / #observed of the frame; the KL to N(0, 1) on unobserved cells over H * W; the mean
  over the batch; alpha 0.5, omega 1 (`LossConfig::default`);
- Adam at lr 1e-3 with burn's defaults (betas 0.9 / 0.999, epsilon 1e-5).

Targets are random with a fixed seed: ~5 % of cells occupied, ~60 % observed, ~30 % unobserved
(the rest partially observed: no loss). Each step is timed in four parts (forward, loss,
backward, optimiser = Adam step + zero_grad) after 2 warm-up steps; the medians are printed as
one JSON line per samples value on stdout, notes on stderr. `peak_rss_mb` is the process's
peak so far (ru_maxrss), so a later samples value's line includes the earlier ones' peak.
"""
import argparse
import json
import math
import resource
import statistics
import sys
import time

import numpy as np
import torch
import torch.nn.functional as F

ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
ap.add_argument("plan", help="JSON written by `radar-ism-lab plan CONFIG`")
ap.add_argument("--batch", type=int, default=4)
ap.add_argument("--samples", default="4", help="L, or a comma-separated list of L values")
ap.add_argument("--threads", type=int, default=2)
ap.add_argument("--steps", type=int, default=7, help="timed steps (after 2 warm-up steps)")
ap.add_argument("--sampler", choices=["gather", "grid"], default="gather")
ap.add_argument("--layout", choices=["channels_last", "contiguous"], default="channels_last",
                help="memory format of the activations (channels_last: PyTorch's advice for CNNs on CPU, oneDNN's fast path)")
ap.add_argument("--seed", type=int, default=0)
ap.add_argument("--check", action="store_true", help="check that both samplers agree first")
args = ap.parse_args()
torch.set_num_threads(args.threads)
torch.set_num_interop_threads(args.threads)


def note(*what):
    print(*what, file=sys.stderr, flush=True)


plan = json.load(open(args.plan))
ALPHA, OMEGA, LR = 0.5, 1.0, 1e-3
LAYOUT = {"channels_last": torch.channels_last, "contiguous": torch.contiguous_format}[args.layout]


def sampler_table(polar, cart):
    """`PolarToCartesian::new`: four flat polar indices and bilinear weights per Cartesian cell
    (weights 0 past the maximum range), and the fractional (row, bin) of each cell."""
    A, R, bin_m, az0 = polar["azimuths"], polar["range_bins"], polar["bin_size_m"], polar["azimuth0_rad"]
    H, W, cell_m = cart["height"], cart["width"], cart["cell_size_m"]
    row, col = np.meshgrid(np.arange(H, dtype=np.float64), np.arange(W, dtype=np.float64), indexing="ij")
    x = (H * 0.5 - 0.5 - row) * cell_m  # forward
    y = (col - (W * 0.5 - 0.5)) * cell_m  # right
    r = np.sqrt(x * x + y * y)
    a = np.arctan2(y, x)
    a = np.where(a < 0, a + 2 * np.pi, a)
    inside = r <= R * bin_m
    v = np.mod((a - az0) / (2 * np.pi / A), A)
    u = np.clip(r / bin_m - 0.5, 0.0, R - 1)
    u0 = np.minimum(np.floor(u), R - 1).astype(np.int64)
    u1 = np.minimum(u0 + 1, R - 1)
    fu = (u - u0).astype(np.float32)
    v0 = np.floor(v).astype(np.int64) % A
    v1 = (v0 + 1) % A
    fv = (v - np.floor(v)).astype(np.float32)
    index = np.stack([v0 * R + u0, v0 * R + u1, v1 * R + u0, v1 * R + u1], -1)
    weight = np.stack([(1 - fv) * (1 - fu), (1 - fv) * fu, fv * (1 - fu), fv * fu], -1)
    index = np.where(inside[..., None], index, 0)
    weight = np.where(inside[..., None], weight, np.float32(0)).astype(np.float32)
    return index.reshape(-1), weight.reshape(1, H * W, 4), v, u, inside


class Sampler(torch.nn.Module):
    """The fixed polar-to-Cartesian bilinear sampler (a polar transformer unit)."""

    def __init__(self, polar, cart, mode):
        super().__init__()
        index, weight, v, u, inside = sampler_table(polar, cart)
        self.mode, self.out = mode, (cart["height"], cart["width"])
        self.register_buffer("index", torch.from_numpy(index))
        self.register_buffer("weight", torch.from_numpy(weight))
        # grid_sample, align_corners=True: -1 and 1 are the centres of the first and last pixel.
        # The input gets row 0 appended as row A, so v in (A - 1, A) blends rows A - 1 and 0.
        A, R = polar["azimuths"], polar["range_bins"]
        gx = u / max(R - 1, 1) * 2 - 1
        gy = v / A * 2 - 1
        gx = np.where(inside, gx, -3.0)  # outside the range: zeros
        self.register_buffer("grid", torch.from_numpy(np.stack([gx, gy], -1)[None].astype(np.float32)))

    def forward(self, x):
        b, c, a, r = x.shape
        if self.mode == "gather" and x.is_contiguous(memory_format=torch.channels_last):
            # NHWC: gather whole channel vectors; the result is channels-last [b, c, H, W].
            nhwc = x.permute(0, 2, 3, 1).reshape(b, a * r, c)
            picked = nhwc.index_select(1, self.index).view(b, -1, 4, c)
            return picked.mul(self.weight.unsqueeze(-1)).sum(2).view(b, *self.out, c).permute(0, 3, 1, 2)
        if self.mode == "gather":
            picked = x.reshape(b * c, a * r).index_select(1, self.index).view(b * c, -1, 4)
            return picked.mul(self.weight).sum(2).view(b, c, *self.out)
        wrapped = torch.cat([x, x[:, :, :1]], 2)
        return F.grid_sample(wrapped, self.grid.expand(b, -1, -1, -1), mode="bilinear", padding_mode="zeros", align_corners=True)


def conv_layer(c):
    # nn.Conv2d's default initialisation is burn's Conv2dConfig default (Kaiming uniform, bound
    # 1 / sqrt(fan_in) for weight and bias). The zero padding is the layer's own.
    return torch.nn.Conv2d(c["c_in"], c["c_out"], c["kernel"], padding=(c["zero_rows"], c["zero_cols"]))


def apply(layer, c, x):
    p = c["circular_rows"]
    if p:
        x = torch.cat([x[:, :, -p:], x, x[:, :, :p]], 2)
    y = layer(x)
    return F.relu(y) if c["relu"] else y


class Twin(torch.nn.Module):
    def __init__(self, plan, sampler, layout):
        super().__init__()
        self.plan, self.layout = plan, layout
        self.encoder = torch.nn.ModuleList([conv_layer(c) for level in plan["encoder"] for c in level["convs"]])
        self.decoder = torch.nn.ModuleList([conv_layer(c) for level in plan["decoder"] for c in level["convs"]])
        self.head = conv_layer(plan["head"])
        with torch.no_grad():  # the prior of a typical map, as `IsmConfig::init` starts from
            self.head.bias.copy_(torch.tensor([-3.0, -0.433]))
        self.samplers = torch.nn.ModuleList([Sampler(level["polar"], level["skip"], sampler) for level in plan["encoder"]])

    def forward(self, scan):
        plan = self.plan
        x = (scan - plan["input_offset"]) * plan["input_scale"]
        x = x.contiguous(memory_format=self.layout)
        layers, skips = iter(self.encoder), []
        for level, sampler in zip(plan["encoder"], self.samplers):
            if level["pooled"]:
                x = F.max_pool2d(x, 2, 2)
            for c in level["convs"]:
                x = apply(next(layers), c, x)
            skips.append(sampler(x))
        layers, y = iter(self.decoder), None
        for level in plan["decoder"]:
            z = skips[level["level"]]
            if y is not None:
                z = torch.cat([F.interpolate(y, size=(2 * y.shape[2], 2 * y.shape[3]), mode="nearest"), z], 1)
            for c in level["convs"]:
                z = apply(next(layers), c, z)
            y = z
        out = apply(self.head, plan["head"], y)
        return out[:, 0:1], F.softplus(out[:, 1:2]) + plan["gamma_floor"]


def variational_loss(mu, gamma, occupied, observed, unobserved, samples, gen):
    b, _, h, w = mu.shape
    eps = torch.randn((samples, b, 1, h, w), generator=gen)
    z = mu.unsqueeze(0) + gamma.unsqueeze(0) * eps
    y = occupied.unsqueeze(0)
    bce = (F.softplus(-z) * y * ALPHA + F.softplus(z) * (1 - y) * (1 - ALPHA)).mean(0)
    weight = OMEGA / observed.sum((2, 3)).view(b).clamp_min(1.0)
    likelihood = (bce * observed).sum((2, 3)).view(b).mul(weight).mean()
    kl = ((gamma.square() + mu.square() - 1) * 0.5 - gamma.log()) * unobserved
    return likelihood + (kl.sum((2, 3)).view(b) / (h * w)).mean()


def count_flops(plan):
    convs = [c for level in plan["encoder"] + plan["decoder"] for c in level["convs"]] + [plan["head"]]
    macs = sum(c["c_in"] * c["c_out"] * c["kernel"] ** 2 * c["out"][0] * c["out"][1] for c in convs)
    samplers = sum(8 * l["skip_channels"] * l["skip"]["height"] * l["skip"]["width"] for l in plan["encoder"])
    return 2 * macs + samplers


assert count_flops(plan) == plan["flops"], f"the twin counts {count_flops(plan)} FLOPs, the plan {plan['flops']}"
A, R = plan["encoder"][0]["polar"]["azimuths"], plan["encoder"][0]["polar"]["range_bins"]
H, W = plan["head"]["out"]
B = args.batch
note(f"PyTorch {torch.__version__} twin of {plan['name']} training: {plan['flops'] / 1e9:.2f} GFLOP per frame forward "
     f"(the plan's count), batch {B}, {args.threads} thread(s), sampler {args.sampler}, {args.layout}, {args.steps} timed steps")

if args.check:
    torch.manual_seed(args.seed)
    for level in plan["encoder"]:
        p = level["polar"]
        feat = torch.randn(2, 3, p["azimuths"], p["range_bins"])
        g, s = (Sampler(p, level["skip"], m)(feat) for m in ("gather", "grid"))
        cl = Sampler(p, level["skip"], "gather")(feat.contiguous(memory_format=torch.channels_last))
        note(f"sampler {p['azimuths']}x{p['range_bins']} -> {level['skip']['height']}x{level['skip']['width']}: "
             f"max |diff| gather vs grid_sample {(g - s).abs().max().item():.2e}, vs channels-last gather {(g - cl).abs().max().item():.2e}")

gen = torch.Generator().manual_seed(args.seed)
scan = torch.rand((B, 1, A, R), generator=gen) * 0.4 + 0.1  # scans sit mostly in [0.1, 0.5]
occupied = (torch.rand((B, 1, H, W), generator=gen) < 0.05).float()
o = torch.rand((B, 1, H, W), generator=gen)
observed = (o < 0.6).float()
unobserved = ((o >= 0.6) & (o < 0.9)).float()

for samples in [int(s) for s in args.samples.split(",")]:
    torch.manual_seed(args.seed)
    model = Twin(plan, args.sampler, LAYOUT).to(memory_format=LAYOUT)
    opt = torch.optim.Adam(model.parameters(), lr=LR, betas=(0.9, 0.999), eps=1e-5)
    parts, losses = {k: [] for k in ("forward", "loss", "backward", "optimiser", "step")}, []
    for step in range(2 + args.steps):
        t0 = time.perf_counter()
        mu, gamma = model(scan)
        t1 = time.perf_counter()
        loss = variational_loss(mu, gamma, occupied, observed, unobserved, samples, gen)
        t2 = time.perf_counter()
        loss.backward()
        t3 = time.perf_counter()
        opt.step()
        opt.zero_grad(set_to_none=True)
        t4 = time.perf_counter()
        losses.append(loss.item())
        if step >= 2:
            for k, (a, b) in zip(parts, [(t0, t1), (t1, t2), (t2, t3), (t3, t4), (t0, t4)]):
                parts[k].append((b - a) * 1e3)
    assert all(math.isfinite(l) for l in losses), losses
    ms = {k: statistics.median(v) for k, v in parts.items()}
    note(f"L = {samples}: loss {losses[0]:.4f} -> {losses[-1]:.4f}; step ms " + " ".join(f"{t:.0f}" for t in parts["step"]))
    print(json.dumps({
        "who": "pytorch", "torch": torch.__version__, "threads": args.threads, "batch": B, "samples": samples,
        "forward_ms": round(ms["forward"], 2), "loss_ms": round(ms["loss"], 2), "backward_ms": round(ms["backward"], 2),
        "optimiser_ms": round(ms["optimiser"], 2), "step_ms": round(ms["step"], 2),
        "frames_per_s": round(B / (ms["step"] / 1e3), 3),
        "peak_rss_mb": round(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024, 1),
    }), flush=True)
