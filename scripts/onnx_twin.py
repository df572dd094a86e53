#!/usr/bin/env python3
"""The ONNX twin of a radar-ism model (same layers, shapes and FLOPs; random weights), timed in
onnxruntime on the CPU, so that our burn kernels can be compared with the best-known runtime on
exactly our network in one run (`scripts/bench.sh` runs it beside `cargo bench --bench model_step`).

    pip install numpy onnx onnxruntime
    radar-ism-lab plan www/models/fast.json > plan.json
    python3 scripts/onnx_twin.py plan.json [--threads 1,2] [--runs 7]

It reads the network's plan (`radar-ism-lab plan`: the structure as the Rust code walks it, written
once in `src/model/plan.rs`) instead of re-deriving it from the config. The polar transformer
units become GridSample nodes (bilinear, the sampler's cost), circular azimuth padding a Concat
of wrapped rows, and the decoder's nearest upsampling a Resize.
"""
import argparse
import json
import time

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

ap = argparse.ArgumentParser()
ap.add_argument("plan", help="JSON written by `radar-ism-lab plan CONFIG`")
ap.add_argument("--threads", default="1,2")
ap.add_argument("--runs", type=int, default=7)
args = ap.parse_args()
plan = json.load(open(args.plan))
A, R = plan["encoder"][0]["polar"]["azimuths"], plan["encoder"][0]["polar"]["range_bins"]
H, W = plan["head"]["out"]
rng = np.random.default_rng(0)
nodes, inits = [], []
flops = 0
counter = 0


def fresh(prefix):
    global counter
    counter += 1
    return f"{prefix}{counter}"


def const(array, prefix="k"):
    name = fresh(prefix)
    inits.append(numpy_helper.from_array(np.asarray(array), name))
    return name


def conv(x, c):
    """One convolution of the plan: wrapped rows first, then the zero padding."""
    global flops
    cin, cout, size = c["c_in"], c["c_out"], c["kernel"]
    rows, cols = c["out"]
    if c["circular_rows"]:
        x = circular_pad(x, rows, c["circular_rows"])
    w = const((rng.standard_normal((cout, cin, size, size)) * np.sqrt(2 / (cin * size * size))).astype(np.float32), "w")
    b = const(np.zeros(cout, np.float32), "b")
    y = fresh("conv")
    pads = [c["zero_rows"], c["zero_cols"], c["zero_rows"], c["zero_cols"]]
    nodes.append(helper.make_node("Conv", [x, w, b], [y], pads=pads, kernel_shape=[size, size]))
    flops += 2 * cin * cout * size * size * rows * cols
    if not c["relu"]:
        return y
    r = fresh("relu")
    nodes.append(helper.make_node("Relu", [y], [r]))
    return r


def circular_pad(x, rows, p):
    top, bottom, out = fresh("top"), fresh("bottom"), fresh("wrapped")
    nodes.append(helper.make_node("Slice", [x, const(np.array([rows - p])), const(np.array([rows])), const(np.array([2]))], [top]))
    nodes.append(helper.make_node("Slice", [x, const(np.array([0])), const(np.array([p])), const(np.array([2]))], [bottom]))
    nodes.append(helper.make_node("Concat", [top, x, bottom], [out], axis=2))
    return out


def sampler_grid(size):
    # Normalised grid_sample coordinates: x across range bins, y across azimuths (forward up).
    c = (np.arange(size) + 0.5) / size * 2 - 1
    yy, xx = np.meshgrid(c, -c)
    r = np.sqrt(xx**2 + yy**2)
    az = np.mod(np.arctan2(yy, xx), 2 * np.pi)
    grid = np.stack([r * 2 - 1, az / np.pi - 1], -1)[None].astype(np.float32)
    return const(grid, "grid")


x, skips = "scan", []
for level in plan["encoder"]:
    if level["pooled"]:
        pooled = fresh("pool")
        nodes.append(helper.make_node("MaxPool", [x], [pooled], kernel_shape=[2, 2], strides=[2, 2]))
        x = pooled
    for c in level["convs"]:
        x = conv(x, c)
    size = level["skip"]["height"]
    skip = fresh("ptu")
    nodes.append(helper.make_node("GridSample", [x, sampler_grid(size)], [skip], mode="bilinear", padding_mode="zeros", align_corners=0))
    flops += 8 * level["skip_channels"] * level["skip"]["height"] * level["skip"]["width"]
    skips.append(skip)

y = None
for level in plan["decoder"]:
    z = skips[level["level"]]
    if level["upsampled_channels"]:
        up, cat = fresh("up"), fresh("cat")
        nodes.append(helper.make_node("Resize", [y, "", const(np.array([1, 1, 2, 2], np.float32))], [up], mode="nearest"))
        nodes.append(helper.make_node("Concat", [up, z], [cat], axis=1))
        z = cat
    for c in level["convs"]:
        z = conv(z, c)
    y = z
out = conv(y, plan["head"])
nodes.append(helper.make_node("Identity", [out], ["mu_gamma"]))
graph = helper.make_graph(nodes, "radar_ism_twin", [helper.make_tensor_value_info("scan", TensorProto.FLOAT, [1, 1, A, R])], [helper.make_tensor_value_info("mu_gamma", TensorProto.FLOAT, [1, 2, H, W])], inits)
model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 16)])
model.ir_version = 8
onnx.checker.check_model(model)
assert flops == plan["flops"], f"the twin counts {flops} FLOPs, the plan {plan['flops']}"
print(f"ONNX twin of {plan['name']}: {flops / 1e9:.2f} GFLOP per frame (the plan's count)")
scan = rng.random((1, 1, A, R), dtype=np.float32)
for threads in [int(t) for t in args.threads.split(",")]:
    so = ort.SessionOptions()
    so.intra_op_num_threads = threads
    session = ort.InferenceSession(model.SerializeToString(), so, providers=["CPUExecutionProvider"])
    session.run(None, {"scan": scan})
    times = []
    for _ in range(args.runs):
        t = time.perf_counter()
        session.run(None, {"scan": scan})
        times.append((time.perf_counter() - t) * 1e3)
    print(f"onnxruntime {ort.__version__} CPU, {threads} thread(s): median {sorted(times)[len(times) // 2]:.1f} ms per frame")
