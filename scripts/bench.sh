#!/usr/bin/env bash
# Every benchmark of BENCHMARKS.md in one run on one machine, so that ratios (wasm vs native,
# ours vs CFAR) are measured side by side. Needs `make pkg` first. Prints the machine and date.
set -euo pipefail
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/cache/radar-ism/target}"
echo "== $(date -u +%Y-%m-%dT%H:%MZ) on $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(free -g | awk '/Mem/ {print $2}') GiB"
echo "== native (cargo bench, release)"
cargo bench -q --bench pipeline 2>/dev/null
cargo bench -q --bench model_step -- fast flex 4 2>/dev/null
# burn's ndarray backend is behind a feature (off by default): this line builds the bench with it.
cargo bench -q --features ndarray --bench model_step -- fast ndarray 1 2>/dev/null | grep inference | sed 's/^/ndarray: /'
echo "== wasm in Node (pkg-node, CPU)"
node benches/wasm.mjs
echo "== the peer: onnxruntime on the ONNX twin of the same network (scripts/onnx_twin.py)"
venv=/var/cache/radar-ism/venv
[ -x "$venv/bin/python" ] || { python3 -m venv "$venv" && "$venv/bin/pip" install -q numpy onnx onnxruntime; }
cargo run -q --release -p radar-ism-lab -- plan www/models/fast.json > "$venv/fast-plan.json"
"$venv/bin/python" scripts/onnx_twin.py "$venv/fast-plan.json" --threads 1,2
echo "== download sizes (bytes raw / gzip -9)"
for f in pkg/radar_ism_bg.wasm pkg-webgpu/radar_ism_bg.wasm pkg-node/radar_ism_bg.wasm www/models/*.bpk; do
  [ -f "$f" ] && echo "$f: $(stat -c %s "$f") / $(gzip -9c "$f" | wc -c)"
done
echo "== the training peer: PyTorch on the twin of the same training step (scripts/train_bench.sh)"
bash scripts/train_bench.sh fast 4 4
