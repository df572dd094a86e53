// The Node batch-inference CLI (www/cli.mjs), run by node's own test runner on a folder the test
// generates with the wasm simulator: good scans (PNG with labels, .npy), a corrupt PNG and a
// wrongly shaped .npy. Needs pkg-node/ (`make pkg-node`).
import test from 'node:test';
import assert from 'node:assert/strict';
import { spawnSync, execFileSync } from 'node:child_process';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import fs from 'node:fs';
import os from 'node:os';
import path from 'node:path';
import { readNpy, npyBytes, listScans, outputFolder } from '../../www/cli.mjs';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const cli = path.join(root, 'www', 'cli.mjs');
const ism = createRequire(import.meta.url)(path.join(root, 'pkg-node', 'radar_ism.js'));

// A scan's folder, as both CLIs write it (cli/tests/batch_layout.rs asserts the same natively).
const OUTPUTS = ['gamma.npy', 'infer.json', 'occupancy.png', 'p.npy', 'segmentation.png', 'uncertainty.png'];

// `preload`: a CommonJS file run first in the CLI's process and its workers (node --require),
// to break a file operation the test cannot break from outside (the tests may run as root).
function run(args, { preload, env, timeout = 600_000 } = {}) {
  const r = spawnSync(process.execPath, [...(preload ? ['--require', preload] : []), cli, ...args], {
    encoding: 'utf8',
    timeout,
    env: { ...process.env, ...env },
  });
  return { code: r.status, stdout: r.stdout, stderr: r.stderr };
}

function preloadFile(source) {
  const file = path.join(fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-preload-')), 'preload.cjs');
  fs.writeFileSync(file, source);
  return file;
}

/** One Oxford sample scan and a manifest.json posing it, for `map`. */
function makeMapInput() {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-map-'));
  const scan = '1547131046353776.png';
  fs.copyFileSync(path.join(root, 'www', 'samples', 'oxford-radar-robotcar', scan), path.join(dir, scan));
  const poses = path.join(dir, 'manifest.json');
  fs.writeFileSync(poses, JSON.stringify({ frames: [{ scan_png: scan, pose: { x_m: 0, y_m: 0, heading_rad: 0 } }] }));
  return { dir, poses };
}

const MAP_FILES = ['map.json', 'map.pgm', 'map.png', 'map.yaml'];

function makeFolder() {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-'));
  const drive = new ism.Drive(11, {});
  const frames = [0, 3, 6].map((i) => drive.frame(i));
  frames.slice(0, 2).forEach((f, k) => {
    const stem = `frame_${k}`;
    fs.writeFileSync(path.join(dir, `${stem}.png`), f.navtechPng());
    fs.writeFileSync(path.join(dir, `${stem}.labels.png`), ism.encodePngGrey(f.labels, 600, 600));
    fs.writeFileSync(path.join(dir, `${stem}.observability.png`), ism.encodePngGrey(f.observability, 600, 600));
    fs.writeFileSync(path.join(dir, `${stem}.truth.png`), ism.encodePngGrey(f.truth, 600, 600));
    // `simulate` also writes the scan at its sensor's native bins: not a second scan.
    fs.writeFileSync(path.join(dir, `${stem}.native.png`), f.navtechPng());
  });
  fs.writeFileSync(path.join(dir, 'frame_2.npy'), npyBytes([400, 300], frames[2].scan));
  const junk = new Uint8Array(3000).map((_, i) => (i * 37) % 251);
  fs.writeFileSync(
    path.join(dir, 'corrupt.png'),
    Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), Buffer.from(junk)]),
  );
  fs.writeFileSync(path.join(dir, 'wrong.npy'), npyBytes([10, 10], new Float32Array(100)));
  return { dir, frames };
}

test('npy round trip and bad headers', () => {
  const data = Float32Array.from({ length: 12 }, (_, i) => i / 7);
  const back = readNpy(npyBytes([3, 4], data));
  assert.deepEqual(back.shape, [3, 4]);
  assert.deepEqual([...back.data], [...data]);
  const edit = (bytes, from, to) =>
    new Uint8Array(Buffer.from(Buffer.from(bytes).toString('latin1').replace(from, to), 'latin1'));
  assert.throws(
    () => readNpy(edit(npyBytes([3, 4], data), "'fortran_order': False", "'fortran_order': True ")),
    /Fortran/,
  );
  assert.throws(() => readNpy(new Uint8Array([1, 2, 3])), /magic/);
  assert.throws(() => readNpy(edit(npyBytes([3, 4], data), '<f4', '<f8')), /dtype <f8/);
  assert.throws(() => readNpy(npyBytes([3, 4], data).subarray(0, 100)), /truncated/);
});

test('batch inference with 2 workers: maps, IoU table, bad files named and skipped', () => {
  const { dir } = makeFolder();
  assert.deepEqual(
    listScans(dir).map((s) => s.file),
    ['corrupt.png', 'frame_0.png', 'frame_1.png', 'frame_2.npy', 'wrong.npy'],
  );
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-out-'));
  const r = run(['infer', dir, '--out', out, '--workers', '2']);
  assert.equal(r.code, 1, `exit code says some failed\n${r.stderr}`);
  assert.match(r.stderr, /corrupt\.png: FAILED: .*PNG/);
  assert.match(r.stderr, /wrong\.npy: FAILED: .*shape \(10, 10\): expected \(400, 300\)/);
  const summary = JSON.parse(fs.readFileSync(path.join(out, 'summary.json'), 'utf8'));
  // The library's summary, as the native `infer` writes it: the model's id and each written
  // scan's infer.json, by scan; the run's own figures under `run`.
  assert.equal(summary.model, 'deep-ism');
  assert.equal(summary.count, 3);
  assert.deepEqual(
    summary.scans.map((e) => e.outputs),
    ['frame_0', 'frame_1', 'frame_2'],
  );
  for (const e of summary.scans)
    assert.deepEqual(e, JSON.parse(fs.readFileSync(path.join(out, e.outputs, 'infer.json'), 'utf8')));
  assert.equal(summary.run.processed, 3);
  assert.deepEqual(
    summary.run.failed.map((f) => f.file),
    ['corrupt.png', 'wrong.npy'],
  );
  assert.equal(summary.run.workers, 2);
  assert.equal(summary.run.backend, 'cpu');
  assert.equal(summary.iou.frames, 2);
  for (const row of [...summary.iou.observed, ...summary.iou.truth, ...summary.iou.occluded]) {
    for (const k of ['occupied', 'free', 'mean'])
      assert.ok(row[k] >= 0 && row[k] <= 1, `${row.method} ${k} = ${row[k]}`);
  }
  assert.match(r.stdout, /\| cfar-1d-polar \| 0\.\d{3} \| 0\.\d{3} \| 0\.\d{3} \|/);
  const written = fs.readdirSync(out).sort();
  assert.deepEqual(written, ['frame_0', 'frame_1', 'frame_2', 'summary.json', 'summary.md']);
  for (const stem of ['frame_0', 'frame_1', 'frame_2']) {
    assert.deepEqual(fs.readdirSync(path.join(out, stem)).sort(), OUTPUTS, stem);
  }
  const p = readNpy(new Uint8Array(fs.readFileSync(path.join(out, 'frame_2', 'p.npy'))));
  assert.deepEqual(p.shape, [600, 600]);
  assert.ok(p.data.every((v) => v >= 0 && v <= 1));
});

test('the CLI writes what the library computes for the same scan', async () => {
  const { dir, frames } = makeFolder();
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-out-'));
  fs.rmSync(path.join(dir, 'corrupt.png'));
  fs.rmSync(path.join(dir, 'wrong.npy'));
  const r = run(['infer', dir, '--out', out]);
  assert.equal(r.code, 0, r.stderr);
  const models = path.join(root, 'www', 'models');
  const index = JSON.parse(fs.readFileSync(path.join(models, 'index.json'), 'utf8'));
  const v = index.variants.find((x) => x.name === index.default);
  const net = await ism.Ism.create(new Uint8Array(fs.readFileSync(path.join(models, v.weights))), {
    backend: 'cpu',
    config: JSON.parse(fs.readFileSync(path.join(models, v.config), 'utf8')),
  });
  const direct = (await net.infer(frames[2].scan, 400, 300)).gamma;
  const fromCli = readNpy(new Uint8Array(fs.readFileSync(path.join(out, 'frame_2', 'gamma.npy')))).data;
  assert.equal(fromCli.length, direct.length);
  let worst = 0;
  for (let i = 0; i < direct.length; i++) worst = Math.max(worst, Math.abs(direct[i] - fromCli[i]));
  assert.equal(worst, 0);
});

test('usage errors exit with 2 and say what was expected', () => {
  const { dir } = makeFolder();
  let r = run(['infer', dir]);
  assert.equal(r.code, 2);
  assert.match(r.stderr, /--out OUT_DIR is required/);
  r = run(['infer', dir, '--out', os.tmpdir(), '--workers', '0']);
  assert.equal(r.code, 2);
  assert.match(r.stderr, /--workers 0: expected an integer from 1 to 64/);
  r = run(['infer', dir, '--out', os.tmpdir(), '--model', 'nope']);
  assert.equal(r.code, 2);
  assert.match(r.stderr, /--model nope .*expected deep-ism or deep-ism:NAME/);
  r = run(['infer', dir, '--out', os.tmpdir(), '--bogus']);
  assert.equal(r.code, 2);
  r = run(['infer', path.join(dir, 'missing'), '--out', os.tmpdir()]);
  assert.equal(r.code, 2);
  assert.match(r.stderr, /is not a folder/);
});

test('hostile file names, a dangling symlink and bad labels: nothing outside --out, no partial set', () => {
  const { dir, frames } = makeFolder();
  fs.rmSync(path.join(dir, 'corrupt.png'));
  fs.rmSync(path.join(dir, 'wrong.npy'));
  const png = frames[0].navtechPng();
  for (const name of ['.png', '..png', '...png']) fs.writeFileSync(path.join(dir, name), png);
  fs.symlinkSync(path.join(dir, 'nowhere.png'), path.join(dir, 'dangling.png'));
  // A scan whose labels are bad: its outputs must not be left behind.
  fs.writeFileSync(path.join(dir, 'badlabels.png'), png);
  for (const k of ['labels', 'truth'])
    fs.writeFileSync(path.join(dir, `badlabels.${k}.png`), ism.encodePngGrey(frames[0].labels, 600, 600));
  fs.writeFileSync(
    path.join(dir, 'badlabels.observability.png'),
    ism.encodePngGrey(new Uint8Array(600 * 600).fill(7), 600, 600),
  );
  const parent = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-parent-'));
  const out = path.join(parent, 'a', 'out');
  const r = run(['infer', dir, '--out', out, '--workers', '2']);
  assert.equal(r.code, 1, r.stderr);
  // Not scans by the library's rule (a stem with no dot): never listed, never written.
  for (const name of ['.png', '..png', '...png'])
    assert.doesNotMatch(r.stderr, new RegExp(` ${name.replace(/\./g, '\\.')}: `));
  assert.match(r.stderr, /dangling\.png: FAILED: .*ENOENT/);
  assert.match(r.stderr, /badlabels\.png: FAILED: .*observability\[0\] is 7/);
  const summary = JSON.parse(fs.readFileSync(path.join(out, 'summary.json'), 'utf8'));
  assert.equal(summary.run.processed, 3, 'the good scans are still processed');
  assert.deepEqual(fs.readdirSync(parent), ['a']);
  assert.deepEqual(fs.readdirSync(path.join(parent, 'a')), ['out']);
  assert.deepEqual(fs.readdirSync(out).sort(), ['frame_0', 'frame_1', 'frame_2', 'summary.json', 'summary.md']);
  assert.throws(() => outputFolder(out, '..'), /cannot name a folder/);
  assert.throws(() => outputFolder(out, ''), /cannot name a folder/);
  assert.equal(outputFolder(out, 'scan.v2'), path.join(out, 'scan.v2'));
  // The library's rule, as the native CLI's: hidden names are refused (no folder listing
  // offers one), and so are the run's own files.
  assert.throws(() => outputFolder(out, '..scan'), /cannot name a folder/);
  assert.throws(() => outputFolder(out, '.radar-ism-partial-x'), /cannot name a folder/);
  assert.throws(() => outputFolder(out, 'summary.json'), /the run's own summary.json needs/);
  assert.throws(() => outputFolder(out, 'Summary.MD'), /the run's own Summary.MD needs/);
});

test('a run killed midway leaves whole sets only, and the next run tidies up', async () => {
  const { dir } = makeFolder();
  fs.rmSync(path.join(dir, 'corrupt.png'));
  fs.rmSync(path.join(dir, 'wrong.npy'));
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-kill-'));
  const { spawn } = await import('node:child_process');
  const child = spawn(process.execPath, [cli, 'infer', dir, '--out', out], { stdio: ['ignore', 'ignore', 'pipe'] });
  // Killed as soon as the first scan is reported done, while the next is being written.
  await new Promise((resolve) => {
    child.stderr.on('data', (d) => {
      if (/\[1\/3\]/.test(String(d))) child.kill('SIGKILL');
    });
    child.on('exit', resolve);
  });
  for (const n of fs.readdirSync(out)) {
    if (n.startsWith('.radar-ism-partial-')) continue; // hidden, and removed by the next run
    assert.deepEqual(fs.readdirSync(path.join(out, n)).sort(), OUTPUTS, `${n} is a whole set`);
  }
  const r = run(['infer', dir, '--out', out]);
  assert.equal(r.code, 0, r.stderr);
  assert.ok(!fs.readdirSync(out).some((n) => n.startsWith('.radar-ism-partial-')));
});

test('usage: a range resolution out of (0, 10] is a usage error', () => {
  const { dir } = makeFolder();
  const r = run(['infer', dir, '--out', os.tmpdir(), '--range-resolution', '20']);
  assert.equal(r.code, 2, r.stderr);
  assert.match(r.stderr, /--range-resolution 20: expected metres per range bin in \(0, 10\]/);
});

test('map: a folder, link or FIFO in the way is refused before anything is replaced, and no temporary is left', () => {
  const { dir, poses } = makeMapInput();
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-map-out-'));
  fs.writeFileSync(path.join(out, 'map.pgm'), 'previous');
  fs.mkdirSync(path.join(out, 'map.png', 'x'), { recursive: true });
  let r = run(['map', dir, '--poses', poses, '--out', out]);
  assert.equal(r.code, 1, r.stderr);
  assert.match(
    r.stderr,
    new RegExp(
      `${path.join(out, 'map.png').replace(/[.\\/]/g, '\\$&')} is a folder, not a regular file: refusing to replace it`,
    ),
  );
  assert.equal(fs.readFileSync(path.join(out, 'map.pgm'), 'utf8'), 'previous', 'nothing was replaced');
  assert.deepEqual(fs.readdirSync(out).sort(), ['map.pgm', 'map.png']);
  fs.rmSync(path.join(out, 'map.png'), { recursive: true });
  // A link is not followed nor replaced: what it points at is not ours.
  const target = path.join(dir, 'elsewhere.json');
  fs.writeFileSync(target, 'not the map');
  fs.symlinkSync(target, path.join(out, 'map.json'));
  r = run(['map', dir, '--poses', poses, '--out', out]);
  assert.equal(r.code, 1, r.stderr);
  assert.match(r.stderr, /map\.json is a symbolic link, not a regular file/);
  assert.ok(fs.lstatSync(path.join(out, 'map.json')).isSymbolicLink());
  assert.equal(fs.readFileSync(target, 'utf8'), 'not the map');
  assert.deepEqual(fs.readdirSync(out).sort(), ['map.json', 'map.pgm']);
  fs.rmSync(path.join(out, 'map.json'));
  execFileSync('mkfifo', [path.join(out, 'map.yaml')]);
  r = run(['map', dir, '--poses', poses, '--out', out], { timeout: 120_000 });
  assert.equal(r.code, 1, r.stderr);
  assert.match(r.stderr, /map\.yaml is a FIFO, not a regular file/);
  assert.deepEqual(fs.readdirSync(out).sort(), ['map.pgm', 'map.yaml']);
  assert.equal(fs.readFileSync(path.join(out, 'map.pgm'), 'utf8'), 'previous');
});

test('map: a rename failing halfway names what was replaced and leaves no temporary', () => {
  const { dir, poses } = makeMapInput();
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-map-out-'));
  // The third rename of the set (map.json) fails as a full disk or a racing process would make it.
  const preload = preloadFile(`const fs = require('fs'); const rename = fs.renameSync; let n = 0;
fs.renameSync = (from, to) => { if (String(to).includes('map.') && ++n === 3) { const e = new Error('EIO: injected, rename'); e.code = 'EIO'; throw e; } return rename(from, to); };`);
  const r = run(['map', dir, '--poses', poses, '--out', out], { preload });
  assert.equal(r.code, 1, r.stderr);
  assert.match(
    r.stderr,
    /EIO: injected, rename \(already replaced: .*map\.pgm, .*map\.yaml; the rest of the set is unchanged\)/,
  );
  assert.deepEqual(fs.readdirSync(out).sort(), ['map.pgm', 'map.yaml'], 'no temporary is left');
});

test('map: temporaries cannot be redirected by links planted under guessable names', () => {
  const { dir, poses } = makeMapInput();
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-map-out-'));
  const victim = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-victim-'));
  // Planted, as another user of a shared --out could, under the name PID and thread make.
  const preload = preloadFile(`const fs = require('fs'); const path = require('path');
for (const n of ${JSON.stringify(MAP_FILES)}) fs.symlinkSync(path.join(${JSON.stringify(victim)}, n), path.join(${JSON.stringify(out)}, n + '.tmp-' + process.pid + '-0'));`);
  const r = run(['map', dir, '--poses', poses, '--out', out], { preload });
  assert.equal(r.code, 0, r.stderr);
  assert.deepEqual(fs.readdirSync(victim), [], 'nothing was written through the links');
  for (const n of MAP_FILES) assert.ok(fs.lstatSync(path.join(out, n)).isFile(), `${n} is a regular file`);
});

test('inputs: oversized files and FIFOs are refused unread, named with size and cap', () => {
  const { dir } = makeFolder();
  fs.rmSync(path.join(dir, 'corrupt.png'));
  fs.rmSync(path.join(dir, 'wrong.npy'));
  // Sparse: a 64 MiB + 1 byte "scan" costs no disk, and must cost no memory either.
  fs.writeFileSync(path.join(dir, 'big.png'), '');
  fs.truncateSync(path.join(dir, 'big.png'), 64 * 2 ** 20 + 1);
  // A FIFO would block the worker for good.
  fs.rmSync(path.join(dir, 'frame_1.truth.png'));
  execFileSync('mkfifo', [path.join(dir, 'frame_1.truth.png')]);
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-out-'));
  let r = run(['infer', dir, '--out', out], { timeout: 120_000 });
  assert.equal(r.code, 1, r.stderr);
  assert.match(
    r.stderr,
    /big\.png: FAILED: .*big\.png is 67108865 bytes \(64\.0 MiB\): a scan or label image may be at most 64 MiB/,
  );
  assert.match(r.stderr, /frame_1\.png: FAILED: .*frame_1\.truth\.png is not a regular file \(a FIFO\)/);
  assert.deepEqual(fs.readdirSync(out).sort(), ['frame_0', 'frame_2', 'summary.json', 'summary.md']);
  const { dir: mapDir, poses } = makeMapInput();
  const fifo = path.join(mapDir, 'fifo.json');
  execFileSync('mkfifo', [fifo]);
  r = run(['map', mapDir, '--poses', fifo, '--out', path.join(mapDir, 'out')], { timeout: 120_000 });
  assert.equal(r.code, 1, r.stderr);
  assert.match(r.stderr, /fifo\.json is not a regular file \(a FIFO\)/);
  const weights = path.join(mapDir, 'big.bpk');
  fs.writeFileSync(weights, '');
  fs.truncateSync(weights, 256 * 2 ** 20 + 1);
  fs.copyFileSync(
    path.join(
      root,
      'www',
      'models',
      JSON.parse(fs.readFileSync(path.join(root, 'www', 'models', 'index.json'), 'utf8')).variants[0].config,
    ),
    path.join(mapDir, 'big.json'),
  );
  r = run(['map', mapDir, '--poses', poses, '--out', path.join(mapDir, 'out'), '--model', weights]);
  assert.equal(r.code, 1, r.stderr);
  assert.match(r.stderr, /big\.bpk is 268435457 bytes \(256\.0 MiB\): a weights file may be at most 256 MiB/);
  assert.ok(!fs.existsSync(path.join(mapDir, 'out')));
});

test('usage: an --out that is a file, or inside one, says --out must be a folder', () => {
  const { dir } = makeFolder();
  const file = path.join(dir, 'frame_2.npy');
  let r = run(['infer', dir, '--out', file]);
  assert.equal(r.code, 2, r.stderr);
  assert.match(r.stderr, /--out .*frame_2\.npy is a file: --out must be a folder/);
  assert.match(r.stderr, /usage: node www\/cli\.mjs/);
  const { dir: mapDir, poses } = makeMapInput();
  r = run(['map', mapDir, '--poses', poses, '--out', path.join(poses, 'out')]);
  assert.equal(r.code, 2, r.stderr);
  assert.match(r.stderr, /manifest\.json is a file, so --out cannot be a folder inside it/);
});

test('infer: a set failing halfway leaves none of its files, and a previous set stays whole', () => {
  const { dir } = makeFolder();
  fs.rmSync(path.join(dir, 'corrupt.png'));
  fs.rmSync(path.join(dir, 'wrong.npy'));
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-out-'));
  // The third of frame_1's five files fails to write.
  const failWrite = preloadFile(`const fs = require('fs'); const write = fs.writeFileSync;
fs.writeFileSync = (f, ...rest) => { if (String(f).includes('frame_1') && String(f).endsWith('occupancy.png')) { const e = new Error('ENOSPC: injected, write'); e.code = 'ENOSPC'; throw e; } return write(f, ...rest); };`);
  let r = run(['infer', dir, '--out', out], { preload: failWrite });
  assert.equal(r.code, 1, r.stderr);
  assert.match(r.stderr, /frame_1\.png: FAILED: ENOSPC: injected, write/);
  assert.deepEqual(fs.readdirSync(out).sort(), ['frame_0', 'frame_2', 'summary.json', 'summary.md']);
  r = run(['infer', dir, '--out', out]);
  assert.equal(r.code, 0, r.stderr);
  const before = fs.readFileSync(path.join(out, 'frame_1', 'p.npy'));
  // A rerun whose new set cannot be renamed into place keeps the previous set, not none (another
  // gamma threshold, so that the finished scans are inferred again rather than skipped).
  const failRename = preloadFile(`const fs = require('fs'); const path = require('path'); const rename = fs.renameSync;
fs.renameSync = (from, to) => { if (/^\\.radar-ism-partial-frame_1-\\d+-\\d+$/.test(path.basename(String(from))) && path.basename(String(to)) === 'frame_1') { const e = new Error('EIO: injected, rename'); e.code = 'EIO'; throw e; } return rename(from, to); };`);
  r = run(['infer', dir, '--out', out, '--gamma-threshold', '0.9'], { preload: failRename });
  assert.equal(r.code, 1, r.stderr);
  assert.match(r.stderr, /frame_1\.png: FAILED: EIO: injected, rename/);
  assert.deepEqual(fs.readdirSync(out).sort(), ['frame_0', 'frame_1', 'frame_2', 'summary.json', 'summary.md']);
  assert.deepEqual(fs.readdirSync(path.join(out, 'frame_1')).sort(), OUTPUTS);
  assert.deepEqual(fs.readFileSync(path.join(out, 'frame_1', 'p.npy')), before);
});

test("a reader that has gone, a user's file under a scan's name, /proc and lenient numbers", () => {
  const { dir } = makeFolder();
  const out = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-pipe-'));
  // stderr and stdout closed at once (`2>&1 | head -c 1`): an unhandled EPIPE ended the batch.
  const r = spawnSync(
    'sh',
    ['-c', `("${process.execPath}" "${cli}" infer "${dir}" --out "${out}" 2>&1) | head -c 1 >/dev/null`],
    { encoding: 'utf8', timeout: 600_000 },
  );
  assert.equal(r.status, 0, r.stderr);
  assert.ok(fs.existsSync(path.join(out, 'summary.json')), 'the batch ran to its summary');
  // A file of the user's bearing a scan's name is kept, and that scan fails naming it.
  const clobber = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-keep-'));
  fs.writeFileSync(path.join(clobber, 'frame_0'), 'precious');
  const k = run(['infer', dir, '--out', clobber]);
  assert.equal(k.code, 1);
  assert.match(k.stdout, /frame_0 is a file, not a previous run's outputs/);
  assert.equal(fs.readFileSync(path.join(clobber, 'frame_0'), 'utf8'), 'precious');
  // Node's recursive mkdir never returned under /proc.
  if (fs.existsSync('/proc/self')) {
    const p = run(['infer', dir, '--out', '/proc/radar-ism-no-such/x'], { timeout: 60_000 });
    assert.notEqual(p.code, null, 'the run returned');
    assert.match(p.stderr, /\/proc\/radar-ism-no-such/);
  }
  for (const [flag, value] of [
    ['--gamma-threshold', ''],
    ['--range-resolution', '0x1'],
    ['--workers', '1e1'],
    ['--workers', ' 2 '],
  ]) {
    const u = run(['infer', dir, '--out', out, flag, value]);
    assert.equal(u.code, 2, `${flag} ${JSON.stringify(value)}: ${u.stderr}`);
  }
});

test('a custom model whose config is not JSON is named, and no --out is made for it', () => {
  const { dir } = makeFolder();
  const models = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-model-'));
  fs.copyFileSync(path.join(root, 'www', 'models', 'fast.bpk'), path.join(models, 'mine.bpk'));
  fs.writeFileSync(path.join(models, 'mine.json'), '{ bad');
  const out = path.join(models, 'out');
  const r = run(['infer', dir, '--out', out, '--model', path.join(models, 'mine.bpk')]);
  assert.equal(r.code, 1);
  assert.match(r.stderr, /mine\.json: /);
  assert.ok(!fs.existsSync(out), 'an empty --out was left');
});

test('infer on the Oxford sample: the native layout, and a rerun skips what the same model made', () => {
  const dir = fs.mkdtempSync(path.join(os.tmpdir(), 'radar-ism-cli-layout-'));
  const sample = path.join(root, 'www', 'samples', 'oxford-radar-robotcar');
  for (const n of ['1547131046353776.png', '1547131046606586.png'])
    fs.copyFileSync(path.join(sample, n), path.join(dir, n));
  // Not scans by the rule both CLIs take from the library (cli/tests/batch_layout.rs: the same).
  fs.copyFileSync(path.join(sample, '1547131046353776.png'), path.join(dir, '1547131046353776.native.png'));
  fs.writeFileSync(path.join(dir, '.hidden.png'), 'x');
  fs.writeFileSync(path.join(dir, 'notes.txt'), 'x');
  assert.deepEqual(
    listScans(dir).map((s) => s.stem),
    ['1547131046353776', '1547131046606586'],
  );
  const out = path.join(dir, 'out');
  let r = run(['infer', dir, '--out', out]);
  assert.equal(r.code, 0, r.stderr);
  assert.deepEqual(fs.readdirSync(out).sort(), ['1547131046353776', '1547131046606586', 'summary.json', 'summary.md']);
  for (const stem of ['1547131046353776', '1547131046606586'])
    assert.deepEqual(fs.readdirSync(path.join(out, stem)).sort(), OUTPUTS, stem);
  const before = fs.readFileSync(path.join(out, '1547131046353776', 'p.npy'));
  r = run(['infer', dir, '--out', out]);
  assert.equal(r.code, 0, r.stderr);
  assert.equal(JSON.parse(fs.readFileSync(path.join(out, 'summary.json'), 'utf8')).run.already_done, 2);
  // Another model, or a map cut short, is inferred again.
  fs.writeFileSync(path.join(out, '1547131046606586', 'p.npy'), before.subarray(0, 100));
  r = run(['infer', dir, '--out', out, '--model', 'deep-ism']);
  assert.equal(r.code, 0, r.stderr);
  assert.equal(JSON.parse(fs.readFileSync(path.join(out, 'summary.json'), 'utf8')).run.already_done, 1);
  assert.deepEqual(fs.readFileSync(path.join(out, '1547131046353776', 'p.npy')), before);
});

test('the library gives the batch contract: listing, limits, layout and the model lookup', () => {
  assert.deepEqual(
    ism.scansInFolder(['b.png', 'b.scan.npy', 'a.npy', 'a.labels.png', '.x.png']).map((s) => s.file),
    ['a.npy', 'b.png'],
  );
  assert.throws(() => ism.checkBatchOptions({ rangeResolutionM: 20 }), /range bin in \(0, 10\]/);
  assert.throws(() => ism.checkBatchOptions({ hitP: 0.4 }), /hit_p/);
  assert.throws(() => ism.checkBatchOptions({ freeMarginM: 0.6 }), /free_margin_m|hit/);
  assert.throws(() => ism.checkBatchOptions({ bogus: 1 }), /bogus/);
  assert.deepEqual(ism.checkBatchOptions({ hitP: 0.65, freeMarginM: 0.6 }).fusion, { hit_p: 0.65, free_margin_m: 0.6 });
  assert.deepEqual([...ism.occupiedCells(new Float32Array([0.5, 0.51]))], [0, 1]);
  assert.equal(ism.batchLayout().entryFile, 'infer.json');
  const text = fs.readFileSync(path.join(root, 'www', 'models', 'index.json'), 'utf8');
  const index = JSON.parse(text);
  const v = ism.modelInIndex(text);
  assert.equal(v.name, index.default);
  assert.equal(v.id, 'deep-ism');
  assert.equal(ism.modelInIndex(text, `deep-ism:${index.default}`).name, index.default);
  if (index.maps) assert.equal(ism.modelInIndex(text, undefined, true).name, index.maps);
  assert.throws(() => ism.modelInIndex(text, 'nope'), /expected deep-ism or deep-ism:NAME/);
});
