#!/usr/bin/env bash
# Assembles the npm package npm/radar-ism/ from the three wasm-pack builds (`make pkg`): the
# browser CPU build (web/, ES module), the WebGPU build (webgpu/) and the Node build (node/,
# CommonJS), one package.json whose `exports` picks the right one.
set -euo pipefail
cd "$(dirname "$0")/.."
out=npm/radar-ism
version=$(sed -n 's/^version = "\(.*\)"$/\1/p' Cargo.toml | head -1)
description=$(sed -n 's/^description = "\(.*\)"$/\1/p' Cargo.toml | head -1)
rm -rf "$out"
mkdir -p "$out"
for build in web:pkg webgpu:pkg-webgpu node:pkg-node; do
  dir=${build%%:*} src=${build#*:}
  [ -f "$src/radar_ism_bg.wasm" ] || { echo "$src/ is missing: run make pkg" >&2; exit 1; }
  mkdir -p "$out/$dir"
  cp "$src"/radar_ism.js "$src"/radar_ism.d.ts "$src"/radar_ism_bg.wasm "$src"/radar_ism_bg.wasm.d.ts "$out/$dir/"
done
# Each build says its module system (the Node build is CommonJS, the browser builds ES modules).
echo '{ "type": "module" }' > "$out/web/package.json"
echo '{ "type": "module" }' > "$out/webgpu/package.json"
echo '{ "type": "commonjs" }' > "$out/node/package.json"
cp npm/README.md LICENSE-MIT LICENSE-APACHE "$out/"
cat > "$out/package.json" <<JSON
{
  "name": "radar-ism",
  "version": "$version",
  "description": "$description",
  "license": "MIT OR Apache-2.0",
  "keywords": ["radar", "occupancy-grid", "inverse-sensor-model", "robotics", "webassembly", "webgpu"],
  "exports": {
    ".": {
      "node": { "types": "./node/radar_ism.d.ts", "default": "./node/radar_ism.js" },
      "default": { "types": "./web/radar_ism.d.ts", "default": "./web/radar_ism.js" }
    },
    "./webgpu": { "types": "./webgpu/radar_ism.d.ts", "default": "./webgpu/radar_ism.js" },
    "./package.json": "./package.json"
  },
  "main": "./node/radar_ism.js",
  "types": "./web/radar_ism.d.ts",
  "files": ["web/", "webgpu/", "node/", "README.md", "LICENSE-MIT", "LICENSE-APACHE"],
  "sideEffects": false,
  "engines": { "node": ">=16.4" }
}
JSON
echo "npm package in $out ($(du -sh "$out" | cut -f1))"
