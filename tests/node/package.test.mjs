// The npm package (`scripts/npm-package.sh`, `make npm`) as a user installs it: resolved by
// name from a node_modules folder, through its `exports`, from CommonJS and from an ES module;
// `npm pack` ships the three builds, the README and the licences, nothing else.
import test from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync } from 'node:child_process';
import { fileURLToPath } from 'node:url';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const pkg = path.join(root, 'npm', 'radar-ism');

function project() {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-npm-'));
  fs.mkdirSync(path.join(dir, 'node_modules'));
  fs.symlinkSync(pkg, path.join(dir, 'node_modules', 'radar-ism'), 'dir');
  return dir;
}

function node(dir, file, source) {
  fs.writeFileSync(path.join(dir, file), source);
  return spawnSync(process.execPath, [file], { cwd: dir, encoding: 'utf8', timeout: 120_000 });
}

test('the package resolves by name from require and import, and runs', () => {
  const dir = project();
  const cjs = node(
    dir,
    'a.cjs',
    `const ism = require('radar-ism');
const g = ism.modelGrids();
console.log(JSON.stringify([g.azimuths, g.rangeBins, g.width, ism.probitQuadrature(0, 1).toFixed(3)]));`,
  );
  assert.equal(cjs.status, 0, cjs.stderr);
  assert.deepEqual(JSON.parse(cjs.stdout), [400, 300, 600, '0.500']);
  const esm = node(
    dir,
    'b.mjs',
    `import ism from 'radar-ism';
try { ism.mapImage(new Float32Array(3), 'greys', 0, 1); } catch (e) { console.log(e.message); }`,
  );
  assert.equal(esm.status, 0, esm.stderr);
  assert.match(esm.stdout, /values has 3 values, expected 360000/);
  const manifest = JSON.parse(fs.readFileSync(path.join(pkg, 'package.json'), 'utf8'));
  const cargo = fs.readFileSync(path.join(root, 'Cargo.toml'), 'utf8');
  assert.equal(manifest.version, cargo.match(/^version = "(.*)"$/m)[1]);
  for (const target of ['./web/radar_ism.js', './webgpu/radar_ism.js', './node/radar_ism.d.ts']) {
    assert.ok(fs.existsSync(path.join(pkg, target)), target);
  }
});

test('npm pack ships the builds, the README and the licences only', () => {
  const r = spawnSync('npm', ['pack', '--dry-run', '--json'], { cwd: pkg, encoding: 'utf8', timeout: 120_000 });
  assert.equal(r.status, 0, r.stderr);
  const files = JSON.parse(r.stdout)[0]
    .files.map((f) => f.path)
    .sort();
  for (const f of [
    'README.md',
    'LICENSE-MIT',
    'LICENSE-APACHE',
    'package.json',
    'node/radar_ism.js',
    'node/radar_ism_bg.wasm',
    'web/radar_ism.js',
    'web/radar_ism_bg.wasm',
    'webgpu/radar_ism_bg.wasm',
  ]) {
    assert.ok(files.includes(f), `${f} missing from ${files.join(', ')}`);
  }
  assert.ok(
    files.every((f) =>
      /^(README\.md|LICENSE-(MIT|APACHE)|package\.json|(web|webgpu|node)\/(radar_ism(_bg)?\.(js|d\.ts|wasm)|radar_ism_bg\.wasm\.d\.ts|package\.json))$/.test(
        f,
      ),
    ),
    files.join(', '),
  );
});
