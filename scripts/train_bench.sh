#!/usr/bin/env bash
# One training step of ours (burn autodiff on the CPU: `cargo bench --bench train_step`) beside
# its PyTorch twin (scripts/torch_twin_train.py: the same network read from `radar-ism-lab plan`,
# the same loss, Adam) at the same batch and samples, on this machine, with a table and the
# ratio of frames per second. `scripts/bench.sh` runs it; alone:
#
#     bash scripts/train_bench.sh [CONFIG [BATCH [SAMPLES]]]     # defaults: fast 4 4
#
# PyTorch goes into its own venv outside the repo. PyPI has no CPU-only torch wheel for Linux
# x86_64 and the CUDA wheel will not import without the CUDA libraries it links to, so the
# recipe is the wheel without its dependencies plus exactly the nvidia-* wheels that must load
# (no GPU is used; triton, cuda-bindings, cuSOLVER and nvJitLink are left out): about 1.9 GB to
# download, 4 GB on disk, once.
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/cache/radar-ism/target}"
config=${1:-fast} batch=${2:-4} samples=${3:-4} threads=2
venv=/var/cache/radar-ism/torch-venv
recipe=(
  torch==2.15.0
  nvidia-cuda-runtime==13.2.86 nvidia-cuda-cupti==13.2.86 nvidia-cuda-nvrtc==13.2.86
  nvidia-cublas==13.4.1.3 nvidia-cudnn-cu13==9.26.0.51 nvidia-cufft==12.2.0.57
  nvidia-cufile==1.17.1.22 nvidia-cusparse==12.7.10.12 nvidia-cusparselt-cu13==0.8.1
  nvidia-nccl-cu13==2.30.7 nvidia-nvshmem-cu13==3.7.2
  filelock==4.7.0 typing_extensions==4.16.0 sympy==1.14.0 mpmath==1.3.0 networkx==3.6.1
  jinja2==3.1.6 markupsafe==3.0.4 fsspec==2026.9.0 setuptools==84.2.1 numpy==2.4.6
)
if ! "$venv/bin/python" -c 'import torch, numpy' 2>/dev/null; then
  echo "== installing PyTorch into $venv (once)" >&2
  python3 -m venv "$venv"
  "$venv/bin/pip" install -q --no-deps "${recipe[@]}"
fi

plan="$venv/$config-plan.json"
cargo run -q --release -p radar-ism-lab -- plan "www/models/$config.json" > "$plan"
echo "== ours: cargo bench --bench train_step -- $config $batch $samples" >&2
ours_ok=1
ours=$(cargo bench -q --bench train_step -- "$config" "$batch" "$samples" | grep -m1 '^{.*"who"') || ours_ok=0
echo "== the twin: PyTorch, $threads threads" >&2
twin=$("$venv/bin/python" scripts/torch_twin_train.py "$plan" --batch "$batch" --samples "$samples" --threads "$threads" | grep -m1 '^{')

echo "== training step, $config, batch $batch, L = $samples: $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs), $(date -u +%Y-%m-%dT%H:%MZ), commit $(git rev-parse --short HEAD)$(git diff --quiet HEAD 2>/dev/null || echo '-dirty')"
"$venv/bin/python" - "${ours:-}" "$twin" <<'EOF'
import json, sys
rows = [json.loads(a) for a in sys.argv[1:] if a.strip()]
cols = [("forward_ms", "forward ms"), ("loss_ms", "loss ms"), ("backward_ms", "backward ms"),
        ("optimiser_ms", "optimiser ms"), ("step_ms", "step ms"), ("frames_per_s", "frames/s"),
        ("peak_rss_mb", "peak RSS MB")]
def cell(v):
    return "n/a" if v is None else f"{v:.1f}" if v >= 10 else f"{v:.2f}"
print("| who | " + " | ".join(name for _, name in cols) + " |")
print("|---|" + "---:|" * len(cols))
for r in rows:
    who = r["who"] + (f" (torch {r['torch']}, {r['threads']} threads)" if "torch" in r else "")
    print(f"| {who} | " + " | ".join(cell(r.get(k)) for k, _ in cols) + " |")
by = {r["who"]: r for r in rows}
if "ours" in by and "pytorch" in by:
    print(f"\nours / pytorch, frames/s: {by['ours']['frames_per_s'] / by['pytorch']['frames_per_s']:.2f}x")
else:
    print("\nours / pytorch, frames/s: n/a (no line from the train_step bench)")
EOF
[ "$ours_ok" = 1 ] || { echo "the train_step bench failed or printed no JSON line" >&2; exit 1; }
