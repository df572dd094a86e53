#!/usr/bin/env python3
"""The ONNX twin of a radar-ism model config (same layers, shapes and FLOPs; random weights), timed
in onnxruntime on the CPU, so that our burn kernels can be compared with the best-known runtime on
exactly our network in one run (`scripts/bench.sh` runs it beside `cargo bench --bench model_step`).

    pip install numpy onnx onnxruntime
    python3 scripts/onnx_twin.py www/models/fast.json [--threads 1,2] [--runs 7]

The polar transformer units become GridSample nodes (bilinear, the sampler's cost), circular
azimuth padding a Concat of wrapped rows, and the decoder's nearest upsampling a Resize.
"""
import argparse
import json
import time

import numpy as np
import onnx
import onnxruntime as ort
from onnx import TensorProto, helper, numpy_helper

ap = argparse.ArgumentParser()
ap.add_argument("config")
ap.add_argument("--threads", default="1,2")
ap.add_argument("--runs", type=int, default=7)
args = ap.parse_args()
cfg = json.load(open(args.config))
enc_ch, dec_ch = cfg["encoder_channels"], cfg["decoder_channels"]
dec_convs, dec_k, k = cfg["decoder_convs"], cfg["decoder_kernels"], cfg["kernel"]
A, R = cfg["polar"]["azimuths"], cfg["polar"]["range_bins"]
H = cfg["cartesian"]["height"]
levels = len(enc_ch)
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


def conv(x, cin, cout, size, hw, pads, relu=True):
    global flops
    w = const((rng.standard_normal((cout, cin, size, size)) * np.sqrt(2 / (cin * size * size))).astype(np.float32), "w")
    b = const(np.zeros(cout, np.float32), "b")
    y = fresh("conv")
    nodes.append(helper.make_node("Conv", [x, w, b], [y], pads=pads, kernel_shape=[size, size]))
    flops += 2 * cin * cout * size * size * hw[0] * hw[1]
    if not relu:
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


x, hw, cin, skips = "scan", (A, R), 1, []
p = k // 2
for level, c in enumerate(enc_ch):
    if level > 0:
        pooled = fresh("pool")
        nodes.append(helper.make_node("MaxPool", [x], [pooled], kernel_shape=[2, 2], strides=[2, 2]))
        x, hw = pooled, (hw[0] // 2, hw[1] // 2)
    x = conv(circular_pad(x, hw[0], p), cin, c, k, hw, [0, p, 0, p])
    x = conv(circular_pad(x, hw[0], p), c, c, k, hw, [0, p, 0, p])
    cin = c
    size = H // 2**level
    skip = fresh("ptu")
    nodes.append(helper.make_node("GridSample", [x, sampler_grid(size)], [skip], mode="bilinear", padding_mode="zeros", align_corners=0))
    flops += 8 * c * size * size
    skips.append((skip, c, size))

y, ych = None, 0
for level in reversed(range(levels)):
    skip, c, size = skips[level]
    if y is None:
        z, zc = skip, c
    else:
        up, cat = fresh("up"), fresh("cat")
        nodes.append(helper.make_node("Resize", [y, "", const(np.array([1, 1, 2, 2], np.float32))], [up], mode="nearest"))
        nodes.append(helper.make_node("Concat", [up, skip], [cat], axis=1))
        z, zc = cat, ych + c
    kd = dec_k[level]
    for _ in range(dec_convs[level]):
        z = conv(z, zc, dec_ch[level], kd, (size, size), [kd // 2] * 4)
        zc = dec_ch[level]
    y, ych = z, zc
out = conv(y, ych, 2, 1, (H, H), [0, 0, 0, 0], relu=False)
nodes.append(helper.make_node("Identity", [out], ["mu_gamma"]))
graph = helper.make_graph(nodes, "radar_ism_twin", [helper.make_tensor_value_info("scan", TensorProto.FLOAT, [1, 1, A, R])], [helper.make_tensor_value_info("mu_gamma", TensorProto.FLOAT, [1, 2, H, H])], inits)
model = helper.make_model(graph, opset_imports=[helper.make_opsetid("", 16)])
model.ir_version = 8
onnx.checker.check_model(model)
print(f"ONNX twin of {cfg['name']}: {flops / 1e9:.2f} GFLOP per frame")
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
