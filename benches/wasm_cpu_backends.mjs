// Which CPU backend (burn's flex or ndarray) and which wasm build (with or without +simd128)
// the browser's fallback should use: model inference of the shipped model, interleaved in one
// run so that machine noise hits every candidate alike.
//
//   node benches/wasm_cpu_backends.mjs [EXTRA_PKG_DIR ...]
//
// burn's ndarray backend is behind the crate's `ndarray` feature (off by default): time it in a
// build with it, e.g. `wasm-pack build --target nodejs --release --out-dir /tmp/pkg-node-nd --
// --features ndarray`; a build without it is timed with flex only.
// pkg-node/ (SIMD128, .cargo/config.toml) is always timed; pass another nodejs build to
// compare, e.g. one without SIMD128 (which runs the plain-loop convolution kernel):
//   CARGO_TARGET_DIR=/var/cache/radar-ism/target-nosimd RUSTFLAGS="-C target-feature=-simd128" \
//     wasm-pack build --target nodejs --release --out-dir /tmp/pkg-node-nosimd
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import fs from 'node:fs';
import path from 'node:path';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..');
const require = createRequire(import.meta.url);
const dirs = [path.join(root, 'pkg-node'), ...process.argv.slice(2).map((d) => path.resolve(d))];
const models = path.join(root, 'www', 'models');
const index = JSON.parse(fs.readFileSync(path.join(models, 'index.json'), 'utf8'));
const v = index.variants.find((x) => x.name === index.default);
const weights = new Uint8Array(fs.readFileSync(path.join(models, v.weights)));
const config = JSON.parse(fs.readFileSync(path.join(models, v.config), 'utf8'));
const candidates = [];
for (const dir of dirs) {
  const ism = require(path.join(dir, 'radar_ism.js'));
  for (const backend of ['cpu', 'cpu-ndarray']) {
    let net;
    try {
      net = await ism.Ism.create(weights, { backend, config });
    } catch (e) {
      console.log(`${path.basename(dir)}: no ${backend} (${e.message})`);
      continue;
    }
    candidates.push({ name: `${path.basename(dir)} ${backend === 'cpu' ? 'flex' : 'ndarray'}`, net, times: [] });
  }
}
const scan = new (require(path.join(dirs[0], 'radar_ism.js')).Drive)(7, {}).frame(3).scan;
const rounds = Number(process.env.ROUNDS ?? 6);
for (let r = 0; r <= rounds; r++) {
  for (const c of candidates) {
    const t = performance.now();
    (await c.net.infer(scan, 400, 300)).free();
    if (r > 0) c.times.push(performance.now() - t); // round 0 warms up
  }
}
const base = candidates[0];
const median = (t) => [...t].sort((a, b) => a - b)[Math.floor(t.length / 2)];
for (const c of candidates)
  console.log(
    `${c.name}: median ${median(c.times).toFixed(1)} ms per frame (${(median(base.times) / median(c.times)).toFixed(2)}x the speed of ${base.name})`,
  );
