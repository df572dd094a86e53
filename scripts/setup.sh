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
if ! command -v wasm-pack >/dev/null; then
  cargo install --locked wasm-pack --version 0.15.1
fi
if ! wasm-bindgen --version 2>/dev/null | grep -q "$bindgen_version"; then
  # Not --locked: its lock file pins a webpki-roots version the registry no longer has.
  cargo install wasm-bindgen-cli --version "$bindgen_version" --force
fi
