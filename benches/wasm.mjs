// Times the wasm build (pkg-node/, the same code as the browser's CPU path) in Node:
// simulator frames, 1D CA-CFAR on a full-resolution Navtech scan, Navtech PNG decode +
// resample, model inference, and the batch CLI with 1 and 2 workers.
// `node benches/wasm.mjs` (after `make pkg-node`); `scripts/bench.sh` runs it beside the native
// benches in one go so that ratios come from one run.
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import { spawnSync } from 'node:child_process';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..');
// RADAR_ISM_PKG=DIR times another build (e.g. one with +simd128); the CLI part needs pkg-node/.
const pkgDir = process.env.RADAR_ISM_PKG ?? path.join(root, 'pkg-node');
const ism = createRequire(import.meta.url)(path.join(path.resolve(pkgDir), 'radar_ism.js'));
console.log(`build: ${pkgDir}`);

async function medianMs(runs, f) {
  await f();
  const t = [];
  for (let i = 0; i < runs; i++) {
    const s = performance.now();
    await f();
    t.push(performance.now() - s);
  }
  t.sort((a, b) => a - b);
  return t[Math.floor(runs / 2)];
}

const out = {};
const drive = new ism.Drive(7, {});
let i = 0;
out.simulator_frame_ms = await medianMs(15, () => {
  drive.frame(i++).free();
});
console.log(
  `wasm simulator, default frame: ${out.simulator_frame_ms.toFixed(1)} ms = ${(1e3 / out.simulator_frame_ms).toFixed(1)} frames/s`,
);
// Per sensor (the demo's "sensor" choice): the native bins set most of a frame's cost.
out.simulator_frame_ms_by_sensor = {};
for (const sensor of ['oxford', 'boreas-early', 'boreas-late', 'radiate', 'simulated']) {
  const d = new ism.Drive(7, { sensor });
  let k = 0;
  const ms = await medianMs(7, () => {
    d.frame(k++).free();
  });
  out.simulator_frame_ms_by_sensor[sensor] = ms;
  console.log(
    `wasm simulator, ${sensor} (${d.nativeRangeBins} bins of ${d.nativeBinSizeM} m): ${ms.toFixed(1)} ms = ${(1e3 / ms).toFixed(1)} frames/s`,
  );
  d.free();
}

// A full-resolution Navtech scan: 400 rows of 11 metadata bytes + 3768 bins of speckle.
const [rows, bins] = [400, 3768];
const raw = new Uint8Array(rows * (bins + 11));
let seed = 12345;
const rand = () => (seed = (Math.imul(seed, 1103515245) + 12345) >>> 0) / 2 ** 32;
for (let r = 0; r < rows; r++) {
  const o = r * (bins + 11);
  const enc = Math.round((r * 5600) / rows);
  raw[o + 8] = enc & 255;
  raw[o + 9] = enc >> 8;
  raw[o + 10] = 255;
  for (let b = 0; b < bins; b++)
    raw[o + 11 + b] = Math.min(255, Math.round(60 + 20 * -Math.log(1 - rand()) + (b % 500 === 7 ? 150 : 0)));
}
const scanFull = new Float32Array(rows * bins);
for (let r = 0; r < rows; r++)
  for (let b = 0; b < bins; b++) scanFull[r * bins + b] = raw[r * (bins + 11) + 11 + b] / 255;
out.cfar_1d_full_resolution_ms = await medianMs(11, () => ism.cfarPolar(scanFull, rows, bins, 2, 16, 1e-3));
console.log(
  `wasm CA-CFAR 1D on a full-resolution Navtech scan (400 x 3768): ${out.cfar_1d_full_resolution_ms.toFixed(2)} ms`,
);
const png = ism.encodePngGrey(raw, bins + 11, rows);
out.navtech_decode_resample_ms = await medianMs(11, () => ism.decodeNavtechPng(png, 0));
console.log(
  `wasm Navtech PNG decode + resample to 400 x 300 (${(png.length / 1024).toFixed(0)} KB PNG): ${out.navtech_decode_resample_ms.toFixed(2)} ms`,
);

const models = path.join(root, 'www', 'models');
const index = JSON.parse(fs.readFileSync(path.join(models, 'index.json'), 'utf8'));
const v = index.variants.find((x) => x.name === index.default);
const net = await ism.Ism.create(new Uint8Array(fs.readFileSync(path.join(models, v.weights))), {
  backend: 'cpu',
  config: JSON.parse(fs.readFileSync(path.join(models, v.config), 'utf8')),
});
const scan = drive.frame(3).scan;
out.model_inference_ms = await medianMs(5, async () => {
  (await net.infer(scan, 400, 300)).free();
});
console.log(
  `wasm model inference (${v.name}, CPU, batch 1): ${out.model_inference_ms.toFixed(1)} ms = ${(1e3 / out.model_inference_ms).toFixed(2)} Hz`,
);

// One 600 x 600 ISM map fused into a 1200 x 1200 drive map, as natively (benches/pipeline.rs).
{
  const p = Float32Array.from({ length: 600 * 600 }, (_, k) => 0.5 + 0.45 * Math.sin(k * 1e-3));
  const mapper = new ism.Mapper({ width: 1200, height: 1200, originM: [-180, -180] });
  let k = 0;
  out.mapping_update_ms = await medianMs(21, () => {
    k += 1;
    mapper.update(p, { x: 0.1 * k, y: 0, yaw: 0.37 });
  });
  mapper.free();
  console.log(
    `wasm mapping: one 600 x 600 ISM map fused into the drive map: ${out.mapping_update_ms.toFixed(2)} ms (${(out.mapping_update_ms / out.model_inference_ms).toFixed(3)} of one inference)`,
  );
  const hits = new ism.Mapper({ width: 1200, height: 1200, originM: [-180, -180], hitP: 0.65 });
  out.mapping_update_hits_ms = await medianMs(21, () => {
    k += 1;
    hits.update(p, { x: 0.1 * k, y: 0, yaw: 0.37 });
  });
  hits.free();
  console.log(
    `wasm mapping: the same with hits winning above p 0.65: ${out.mapping_update_hits_ms.toFixed(2)} ms (${(out.mapping_update_hits_ms / out.model_inference_ms).toFixed(3)} of one inference)`,
  );
}

// The batch CLI over a folder of simulated scans, with 1 and 2 workers.
const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-bench-'));
const count = Number(process.env.BENCH_SCANS ?? 16);
for (let k = 0; k < count; k++)
  fs.writeFileSync(path.join(dir, `s${String(k).padStart(3, '0')}.png`), drive.frame(100 + k).navtechPng());
for (const workers of process.env.RADAR_ISM_PKG ? [] : [1, 2]) {
  const dest = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-bench-out-'));
  const r = spawnSync(
    process.execPath,
    [path.join(root, 'www', 'cli.mjs'), 'infer', dir, '--out', dest, '--workers', String(workers)],
    { encoding: 'utf8' },
  );
  if (r.status !== 0) throw new Error(`cli failed: ${r.stderr}`);
  const s = JSON.parse(fs.readFileSync(path.join(dest, 'summary.json'), 'utf8'));
  out[`cli_${workers}_workers_frames_per_s`] = s.run.frames_per_s;
  console.log(
    `node batch CLI, ${count} scans, ${workers} worker(s): ${s.run.frames_per_s.toFixed(2)} frames/s (wall, including start-up)`,
  );
}
console.log(JSON.stringify(out));
