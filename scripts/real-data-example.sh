#!/usr/bin/env bash
# The real-data path end to end on simulated drives written in Boreas' layout, as a researcher
# runs it on their own: export (stands in for the dataset), label, Table I on a held-out drive
# with the detectors tuned on the training drives, a short fine-tune from the shipped model
# through `train --data`, Table I again. Then the label throughput at 1 and 2 threads.
#
#   bash scripts/real-data-example.sh [WORK_DIR (default /tmp/radar-ism-example)] [MINUTES (5)]
set -euo pipefail
cd "$(dirname "$0")/.."
work=${1:-/tmp/radar-ism-example}
minutes=${2:-5}
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-/var/cache/radar-ism/target}"
cargo build -q --release -p radar-ism-cli
bin="$CARGO_TARGET_DIR/release/radar-ism"
echo "== $(date -u +%Y-%m-%dT%H:%MZ) on $(nproc) cores: $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | xargs)"
rm -rf "$work" && mkdir -p "$work"
"$bin" simulate --export boreas --split train --count 120 --out "$work/boreas-train"
"$bin" simulate --export boreas --split test --count 40 --out "$work/boreas-test"
"$bin" label --dataset boreas "$work/boreas-train" --out "$work/labelled-train"
"$bin" label --dataset boreas "$work/boreas-test" --out "$work/labelled-test"
train_dirs=()
for d in "$work"/labelled-train/drive-*; do train_dirs+=(--data "$d" ); done
tune_dirs=()
for d in "$work"/labelled-train/drive-*; do tune_dirs+=(--tune-data "$d"); done
echo "== Table I on the held-out drive, shipped model"
"$bin" eval --data "$work/labelled-test/drive-000" "${tune_dirs[@]}" \
  --methods cfar-1d-polar,cfar-2d-cartesian,os-cfar-1d,static-threshold,deep-ism --json "$work/before.json"
echo "== fine-tune for $minutes minutes on the labelled training drives"
"$bin" train --variant fast --init www/models/fast.bpk --lr 0.0003 --samples 8 --alpha 0.6 \
  --minutes "$minutes" --epoch-frames 100 "${train_dirs[@]}" --out "$work/run"
mkdir -p "$work/models"
cp www/models/* "$work/models/"
cp "$work/run/model.bpk" "$work/models/tuned.bpk"
python3 - "$work/models" <<'PY'
import hashlib, json, sys
d = sys.argv[1]
index = json.load(open(f"{d}/index.json"))
base = next(v for v in index["variants"] if v["name"] == index["default"])
tuned = dict(base, name="tuned", weights="tuned.bpk",
             sha256=hashlib.sha256(open(f"{d}/tuned.bpk", "rb").read()).hexdigest())
index["variants"].append(tuned)
json.dump(index, open(f"{d}/index.json", "w"), indent=2)
PY
echo "== Table I on the held-out drive, after the fine-tune"
"$bin" eval --data "$work/labelled-test/drive-000" "${tune_dirs[@]}" --index "$work/models/index.json" \
  --methods cfar-1d-polar,deep-ism,deep-ism:tuned --json "$work/after.json"
echo "== label throughput (40 scans of the test drive)"
for threads in 1 2; do
  rm -rf "$work/throughput"
  start=$(date +%s.%N)
  RAYON_NUM_THREADS=$threads "$bin" label --dataset boreas "$work/boreas-test" --out "$work/throughput" 2>/dev/null
  end=$(date +%s.%N)
  python3 -c "print(f'label, $threads thread(s): {40 / ($end - $start):.2f} scans/s')"
done
