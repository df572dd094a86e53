// `node www/cli.mjs map` on the Oxford sample (11 real scans with their radar odometry) and on
// bad input: it writes the ROS pair, the OccupancyGrid JSON and a PNG (the native `radar-ism
// map` is tested on the same drive and on a `simulate` manifest in cli/tests/bad_cli.rs; the wasm
// Mapper equals the native one in tests/wasm_node.rs). Needs pkg-node/ (`make pkg-node`).
import test from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const cli = path.join(root, 'www', 'cli.mjs');
const sample = path.join(root, 'www', 'samples', 'oxford-radar-robotcar');

function run(args) {
  const r = spawnSync(process.execPath, [cli, ...args], { encoding: 'utf8', timeout: 600_000 });
  return { code: r.status, stdout: r.stdout, stderr: r.stderr };
}

test('the Oxford sample drive fuses into a map ROS can load', () => {
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-map-'));
  const r = run(['map', sample, '--poses', path.join(sample, 'radar_odometry.csv'), '--out', out]);
  assert.equal(r.code, 0, r.stderr);
  assert.match(r.stdout, /fused 11 scans/);
  const yaml = fs.readFileSync(path.join(out, 'map.yaml'), 'utf8');
  assert.match(yaml, /^image: map\.pgm$/m);
  assert.match(yaml, /^resolution: 0\.3$/m);
  const grid = JSON.parse(fs.readFileSync(path.join(out, 'map.json'), 'utf8'));
  const { width, height, resolution } = grid.info;
  assert.equal(resolution, 0.3);
  assert.equal(grid.data.length, width * height);
  const known = grid.data.filter((v) => v >= 0);
  // (The maps model's fusion cuts cells whose gamma exceeds 0.9: 0.19 of the grid is known.)
  assert.ok(known.length > 0.15 * grid.data.length, `${known.length} known cells`);
  assert.ok(known.some((v) => v > 65) && known.some((v) => v < 20), 'occupied and free cells');
  assert.ok(grid.data.every((v) => v === -1 || (v >= 0 && v <= 100)));
  const pgm = fs.readFileSync(path.join(out, 'map.pgm'));
  assert.equal(pgm.subarray(0, 3).toString(), 'P5\n');
  assert.equal(fs.readFileSync(path.join(out, 'map.png')).subarray(1, 4).toString(), 'PNG');
  // Hits win: a wall is never blended away, so no fewer cells are occupied than without (both
  // --plain: the maps model's own fusion, which the default run used, is set aside).
  const fused = (extra) => {
    const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-map-plain-'));
    const r = run([
      'map',
      sample,
      '--poses',
      path.join(sample, 'radar_odometry.csv'),
      '--out',
      dir,
      '--plain',
      ...extra,
    ]);
    assert.equal(r.code, 0, r.stderr);
    return JSON.parse(fs.readFileSync(path.join(dir, 'map.json'), 'utf8'));
  };
  const occupied = (g) => g.data.filter((v) => v > 65).length;
  const [plain, withHits] = [fused([]), fused(['--hit-p', '0.65'])];
  assert.equal(withHits.data.length, grid.data.length);
  assert.ok(
    occupied(withHits) > occupied(plain),
    `${occupied(withHits)} occupied cells with hits winning, ${occupied(plain)} without`,
  );
  // The default run applied the maps model's own fusion (index.json's map_fusion), not plain.
  assert.notDeepEqual(grid.data, plain.data, "the model's fusion is applied by default");
});

test('bad poses are usage errors and leave nothing', () => {
  const out = path.join(fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-map-')), 'out');
  let r = run(['map', sample, '--out', out]);
  assert.equal(r.code, 2);
  assert.match(r.stderr, /--poses/);
  const bad = path.join(os.tmpdir(), `radar-ism-bad-odometry-${process.pid}.csv`);
  fs.writeFileSync(bad, 'source_radar_timestamp,destination_radar_timestamp,x,y,yaw\n11,10,abc,0,0\n');
  r = run(['map', sample, '--poses', bad, '--out', out]);
  assert.notEqual(r.code, 0);
  assert.match(r.stderr, /line 2/);
  const elsewhere = path.join(os.tmpdir(), `radar-ism-manifest-${process.pid}.json`);
  fs.writeFileSync(
    elsewhere,
    JSON.stringify({ frames: [{ scan_png: '../secret.png', pose: { x_m: 0, y_m: 0, heading_rad: 0 } }] }),
  );
  r = run(['map', sample, '--poses', elsewhere, '--out', out]);
  assert.equal(r.code, 2);
  assert.match(r.stderr, /none of the 1 scans/);
  r = run(['map', sample, '--poses', path.join(sample, 'radar_odometry.csv'), '--out', out, '--hit-p', '0.4']);
  assert.equal(r.code, 2);
  assert.match(r.stderr, /--hit-p 0\.4: expected a probability in \(0\.5, 1\)/);
  // A margin needs hits, which --plain sets aside: the library says so.
  r = run([
    'map',
    sample,
    '--poses',
    path.join(sample, 'radar_odometry.csv'),
    '--out',
    out,
    '--plain',
    '--free-margin',
    '0.6',
  ]);
  assert.notEqual(r.code, 0);
  assert.match(r.stderr, /free_margin_m/);
  assert.ok(!fs.existsSync(out), 'nothing is written');
});
