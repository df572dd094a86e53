// The wasm map update of several builds in one process, interleaved (three rounds, median of 41
// updates each, plain and with hits winning), so that builds are compared on one machine at one
// moment: `node benches/mapping_ab.mjs DIR...`, each DIR a `wasm-pack build --target nodejs
// --release --out-dir DIR` of the tree to compare (e.g. of an older src/mapping.rs).
import { createRequire } from 'node:module';
import path from 'node:path';

const req = createRequire(import.meta.url);
const dirs = process.argv.slice(2);
if (!dirs.length) {
  console.error('usage: node benches/mapping_ab.mjs PKG_DIR...');
  process.exit(2);
}
const p = Float32Array.from({ length: 600 * 600 }, (_, k) => 0.5 + 0.45 * Math.sin(k * 1e-3));
function median(f, n) {
  f();
  const t = [];
  for (let i = 0; i < n; i++) {
    const s = performance.now();
    f();
    t.push(performance.now() - s);
  }
  t.sort((a, b) => a - b);
  return t[n >> 1];
}
const res = {};
for (let round = 0; round < 3; round++) {
  for (const dir of dirs) {
    const ism = req(path.resolve(dir, 'radar_ism.js'));
    for (const hitP of [null, 0.65]) {
      const m = new ism.Mapper({ width: 1200, height: 1200, originM: [-180, -180], ...(hitP ? { hitP } : {}) });
      let k = 0;
      const ms = median(() => {
        k += 1;
        m.update(p, { x: 0.1 * k, y: 0, yaw: 0.37 });
      }, 41);
      m.free();
      (res[`${dir} ${hitP ? 'hits win' : 'plain'}`] ??= []).push(Number(ms.toFixed(2)));
    }
  }
}
for (const [k, v] of Object.entries(res)) console.log(`${k}: ${v.join(' / ')} ms`);
