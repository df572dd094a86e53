#!/usr/bin/env bash
# Times a cold `bash .ci/run`: a fresh clone of this repository's HEAD with an empty HOME, an
# empty CARGO_HOME (so the crates.io index and every crate are downloaded again, and wasm-pack and
# wasm-bindgen-cli are built from source again), an empty npm cache and an empty cargo target
# dir. Only the Rust toolchain itself (rustup's toolchains) and the Debian packages are reused;
# with `--apt` the Debian packages that setup.sh installs (but Node.js) are downloaded and
# reinstalled first and timed too (needs root).
#
#   bash scripts/time-cold-ci.sh [--apt] [WORKDIR]      (WORKDIR defaults to /tmp/radar-ism-cold)
#
# Prints the times and the total; the whole log, each line time-stamped, is in WORKDIR/ci.log,
# and the cores' use every 30 s in WORKDIR/vmstat.log.
set -euo pipefail
apt=0
if [[ "${1:-}" == "--apt" ]]; then apt=1; shift; fi
work="${1:-/tmp/radar-ism-cold}"
repo_root="$(cd "$(dirname "$0")/.." && pwd)"
rustup_home="${RUSTUP_HOME:-$HOME/.rustup}"
cargo_bin="$(dirname "$(command -v cargo)")"

rm -rf "$work"
mkdir -p "$work/shim" "$work/home"
# The toolchain's own tools, the lint gate's too (rustfmt, clippy); not what `cargo install` put
# beside them (wasm-pack, wasm-bindgen), which a cold run builds again.
for tool in cargo rustc rustdoc rustup cargo-fmt rustfmt cargo-clippy clippy-driver; do
  ln -s "$cargo_bin/$tool" "$work/shim/$tool"
done
git clone -q "$repo_root" "$work/repo"

start=$(date +%s)
if (( apt )); then
  apt-get update -q >"$work/apt.log" 2>&1
  # Node.js is left out: a machine image may ship NodeSource's nodejs (with npm inside, in
  # conflict with Debian's npm), which setup.sh leaves alone.
  DEBIAN_FRONTEND=noninteractive apt-get install --reinstall -y -q chromium chromium-driver mesa-vulkan-drivers wabt >>"$work/apt.log" 2>&1
  echo "Debian packages (download + reinstall): $(( $(date +%s) - start )) s"
fi

ci_start=$(date +%s)
# How busy both cores were, every 30 s (vmstat's us + sy columns; its first line, the average since boot, left out), to see where a lane idles.
vmstat -n 30 | while IFS= read -r line; do printf '%(%H:%M:%S)T %s\n' -1 "$line"; done >"$work/vmstat.log" &
vmstat_pid=$!
trap 'kill $vmstat_pid 2>/dev/null || true' EXIT
(
  cd "$work/repo"
  export HOME="$work/home" RUSTUP_HOME="$rustup_home" CARGO_HOME="$work/cargo-home" \
    CARGO_TARGET_DIR="$work/target" npm_config_cache="$work/npm-cache" \
    PATH="$work/cargo-home/bin:$work/shim:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin"
  # Each line stamped with the time, to see where a cold run spends it.
  bash .ci/run 2>&1 | while IFS= read -r line; do printf '%(%H:%M:%S)T %s\n' -1 "$line"; done
) >"$work/ci.log" 2>&1 || { echo "cold CI failed after $(( $(date +%s) - ci_start )) s: see $work/ci.log"; exit 1; }
end=$(date +%s)
echo "bash .ci/run, cold (crates, tools and every build from scratch): $(( end - ci_start )) s"
echo "total: $(( end - start )) s on $(nproc) cores, $(date -u +%Y-%m-%d)"
awk 'NF >= 17 && $14 ~ /^[0-9]+$/ && seen++ { busy += $14 + $15; n++ } END { if (n) printf "cores busy: %.0f %% on average (%d samples of 30 s, %s)\n", busy / n, n, FILENAME }' "$work/vmstat.log"
