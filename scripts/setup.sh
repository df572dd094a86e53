#!/usr/bin/env bash
# Installs what the demo and the tests need, skipping what is already there. Nothing downloads a
# prebuilt binary: wasm-pack and wasm-bindgen-cli are built from crates.io, Chromium comes from
# Debian (see ../shared/TOOLCHAIN.md).
set -euo pipefail
bindgen_version="${1:-0.2.130}"

if ! rustup target list --installed | grep -q '^wasm32-unknown-unknown$'; then
  rustup target add wasm32-unknown-unknown
fi
# The lint gate of `make test` (rustfmt, clippy): components of the toolchain.
for component in rustfmt clippy; do
  if ! rustup component list --installed | grep -q "^$component"; then
    rustup component add "$component"
  fi
done
if ! command -v chromium >/dev/null || ! command -v chromedriver >/dev/null; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q chromium chromium-driver mesa-vulkan-drivers
fi
# wabt's wasm-strip drops the name section from the packages (1 MB of the WebGPU build's gzip).
if ! command -v wasm-strip >/dev/null; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q wabt
fi
if ! command -v node >/dev/null || ! command -v npm >/dev/null; then
  apt-get update -q
  DEBIAN_FRONTEND=noninteractive apt-get install -y -q nodejs npm
fi
# wasm-pack and wasm-bindgen-cli: built side by side, each in a target dir of its own (one dir
# would lock them into one at a time), at opt-level 1: a cold CI run pays for their compile,
# while what they do (run cargo, rewrite a few wasm files) takes seconds at any level.
tools_target="${CARGO_TARGET_DIR:-$PWD/target}/tools"
export CARGO_PROFILE_RELEASE_OPT_LEVEL=1
builds=()
if ! command -v wasm-pack >/dev/null; then
  CARGO_TARGET_DIR="$tools_target/wasm-pack" cargo install --locked wasm-pack --version 0.15.1 &
  builds+=($!)
fi
if ! wasm-bindgen --version 2>/dev/null | grep -q "$bindgen_version"; then
  # Not --locked: its lock file pins a webpki-roots version the registry no longer has.
  CARGO_TARGET_DIR="$tools_target/wasm-bindgen" cargo install wasm-bindgen-cli --version "$bindgen_version" --force &
  builds+=($!)
fi
for build in "${builds[@]}"; do
  wait "$build"
done
