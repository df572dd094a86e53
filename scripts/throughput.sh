#!/usr/bin/env bash
# Batch inference throughput with 1, 2 and all cores, on the same scans: the native CLI (threads
# inside one process, and one single-threaded process per core through --shard, as a cluster
# job runs it) and the Node CLI's worker threads. Prints a markdown table.
#   bash scripts/throughput.sh [SCANS]   (default 48 simulated scans at Oxford's native bins)
# Needs the release binary (cargo build --release -p radar-ism-cli) and the Node package (make pkg-node).
set -euo pipefail
cd "$(dirname "$0")/.."
count=${1:-48}
bin=${CARGO_TARGET_DIR:-target}/release/radar-ism
cores=$(nproc)
work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
echo '{"sensor": {"layouts": ["oxford"], "vary": true}}' > "$work/oxford.json"
"$bin" simulate --split test --count "$count" --config "$work/oxford.json" --out "$work/sim" > /dev/null 2>&1
mkdir -p "$work/scans"
for f in "$work"/sim/*.native.png; do cp "$f" "$work/scans/$(basename "$f" .native.png).png"; done
n=$(ls "$work/scans" | wc -l)
res=0.0438
now() { date +%s.%N; }
row() { printf '| %s | %s | %.1f | %.2f |\n' "$1" "$2" "$3" "$(echo "$n / $3" | bc -l)"; }
echo "Batch inference of $n scans (400 azimuths x $(python3 -c "import struct;d=open('$work/scans/000000.png','rb').read();print(struct.unpack('>I',d[16:20])[0]-11)") bins of $res m), $(date -u '+%F %H:%M') UTC, $cores cores, commit $(git rev-parse --short HEAD)"
echo
echo '| tool | cores | seconds | scans/s |'
echo '|---|---|---|---|'
for k in $(printf '%s\n' 1 2 "$cores" | awk '!seen[$0]++'); do
  [ "$k" -le "$cores" ] || continue
  rm -rf "$work/out"; t0=$(now)
  RAYON_NUM_THREADS=$k "$bin" infer "$work/scans" --out "$work/out" --range-resolution $res > /dev/null 2>&1
  row "\`radar-ism infer\`, $k thread(s)" "$k" "$(echo "$(now) - $t0" | bc -l)"
  if [ "$k" -gt 1 ]; then
    rm -rf "$work/out"; t0=$(now)
    for s in $(seq 0 $((k - 1))); do
      RAYON_NUM_THREADS=1 "$bin" infer "$work/scans" --out "$work/out" --range-resolution $res --shard "$s/$k" > /dev/null 2>&1 &
    done
    wait
    row "\`radar-ism infer --shard K/$k\`, $k processes of 1 thread" "$k" "$(echo "$(now) - $t0" | bc -l)"
  fi
  rm -rf "$work/out"; t0=$(now)
  node www/cli.mjs infer "$work/scans" --out "$work/out" --workers "$k" --range-resolution $res > /dev/null 2>&1
  row "\`node www/cli.mjs infer --workers $k\`" "$k" "$(echo "$(now) - $t0" | bc -l)"
done
