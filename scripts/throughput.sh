#!/usr/bin/env bash
# Batch inference throughput with 1, 2 and all cores: the native CLI (threads inside one
# process, and one single-threaded process per core through --shard, as a cluster job runs it)
# and the Node CLI's worker threads, on the same scans. Prints a markdown table.
#   bash scripts/throughput.sh [SCANS]   (default 48 simulated Oxford-resolution scans)
# Needs a release build (cargo build --release) and the Node package (make pkg-node).
set -euo pipefail
cd "$(dirname "$0")/.."
count=${1:-48}
bin=${CARGO_TARGET_DIR:-target}/release/radar-ism
cores=$(nproc)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
"$bin" simulate --split test --count "$count" --out "$work/sim" > /dev/null
mkdir -p "$work/scans"
# The native-resolution scans, as a sensor writes them (the Oxford layout's 0.0438 m bins).
python3 - "$work" <<'PY'
import json, shutil, sys
work = sys.argv[1]
m = json.load(open(f"{work}/sim/manifest.json"))
kept = 0
for f in m["frames"]:
    if abs(f["native_range_resolution_m"] - 0.0438) < 1e-4:
        shutil.copy(f"{work}/sim/{f['native_png']}", f"{work}/scans/{f['scan_png']}")
        kept += 1
if kept == 0:
    for f in m["frames"]:
        shutil.copy(f"{work}/sim/{f['scan_png']}", f"{work}/scans/{f['scan_png']}")
PY
n=$(ls "$work/scans" | wc -l)
res=0.0438
[ "$(ls "$work/scans" | head -1)" ] || { echo "no scans" >&2; exit 1; }
if ! python3 -c "import json,sys;m=json.load(open('$work/sim/manifest.json'));sys.exit(0 if any(abs(f['native_range_resolution_m']-0.0438)<1e-4 for f in m['frames']) else 1)"; then res=0.3; fi
seconds() { local t0 t1; t0=$(date +%s.%N); "$@" > /dev/null 2>&1; t1=$(date +%s.%N); echo "$t1 - $t0" | bc -l; }
row() { printf '| %s | %s | %.2f | %.1f |\n' "$1" "$2" "$3" "$(echo "$n / $3" | bc -l)"; }
echo "Batch inference of $n scans ($res m bins, $(date -u +%F\ %H:%M) UTC, $(nproc) cores, commit $(git rev-parse --short HEAD))"
echo
echo '| tool | cores | seconds | scans/s |'
echo '|---|---|---|---|'
for k in $(printf '%s\n' 1 2 "$cores" | awk '!seen[$0]++'); do
  [ "$k" -le "$cores" ] || continue
  rm -rf "$work/out"
  t=$(RAYON_NUM_THREADS=$k seconds "$bin" infer "$work/scans" --out "$work/out" --range-resolution "$res")
  row "radar-ism infer, $k thread(s)" "$k" "$t"
  if [ "$k" -gt 1 ]; then
    rm -rf "$work/out"
    t0=$(date +%s.%N)
    for s in $(seq 0 $((k - 1))); do
      RAYON_NUM_THREADS=1 "$bin" infer "$work/scans" --out "$work/out" --range-resolution "$res" --shard "$s/$k" > /dev/null 2>&1 &
    done
    wait
    t=$(echo "$(date +%s.%N) - $t0" | bc -l)
    row "radar-ism infer --shard K/$k, $k processes of 1 thread" "$k" "$t"
  fi
  rm -rf "$work/out"
  t=$(seconds node www/cli.mjs infer "$work/scans" --out "$work/out" --workers "$k" --range-resolution "$res")
  row "node www/cli.mjs infer --workers $k" "$k" "$t"
done
