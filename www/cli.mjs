#!/usr/bin/env node
// Batch inference over a folder of radar scans with the wasm build of radar-ism (pkg-node/,
// built by `make pkg`): the same model code path as the browser demo and the native library.
//
//   node www/cli.mjs infer IN_DIR --out OUT_DIR [--model ID|WEIGHTS.bpk] [--index FILE]
//                    [--workers N] [--gamma-threshold G] [--range-resolution M]
//                    [--backend auto|cpu]
//
//   node www/cli.mjs map IN_DIR --poses FILE --out OUT_DIR [--model ID|WEIGHTS.bpk]
//                    [--index FILE] [--gamma-max G] [--hit-p P] [--free-margin M] [--occlusion-p P]
//                    [--plain]
//                    [--cell M] [--range-resolution M]
//
// The batch contract is the native CLI's (`radar-ism infer` / `map`), each rule asked of the
// wasm library rather than written here: which files of IN_DIR are scans (`scansInFolder`),
// the output layout (`batchLayout`), the flags' limits (`checkBatchOptions`), the model an
// index names (`modelInIndex`: deep-ism, deep-ism:NAME or NAME) and occupied cells.
//
// `map` fuses the scans of IN_DIR that FILE names (the manifest.json `radar-ism simulate`
// writes, or an Oxford Radar RobotCar radar_odometry.csv) into one occupancy grid with the
// binary Bayes filter (the library's Mapper, as natively) and writes map.pgm + map.yaml
// (ROS map_server), map.json (nav_msgs/OccupancyGrid) and map.png into OUT_DIR, each atomically
// and only once every scan has been fused.
//
// Scans: Navtech-layout polar PNGs (Oxford Radar RobotCar / Boreas, and what `radar-ism
// simulate` writes) and `.npy` (f32 or u8, shape (400, 300)). Per scan it writes the folder
// OUT_DIR/STEM/ with p.npy, gamma.npy, occupancy.png, uncertainty.png, segmentation.png and
// infer.json (what read what: a rerun skips a scan whose model, bytes and settings are the
// same and whose files are whole, as the native CLI does), all or nothing: they are written into a hidden temporary folder that one rename makes
// visible, so a scan that fails (a bad label file) or a run that is killed leaves no partial
// set, and no output lands outside OUT_DIR whatever a file is called. When STEM.labels.png,
// STEM.observability.png and
// STEM.truth.png sit beside a scan (simulator output), the summary adds the paper's IoU table
// for the model and the tuned 1D CFAR. Progress goes to stderr; summary.json and summary.md to
// OUT_DIR. Exit code: 0 all scans done, 1 some failed (each named on stderr), 2 bad usage.

import { parseArgs } from 'node:util';
import { Worker, isMainThread, parentPort, workerData, threadId } from 'node:worker_threads';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import fs from 'node:fs';
import path from 'node:path';
import {
  fileKind,
  lexists,
  npyBytes,
  readInput,
  readNpy,
  readText,
  writeAtomic,
  writeFilesAtomic,
} from './cli/files.mjs';

export { npyBytes, readNpy };

const here = path.dirname(fileURLToPath(import.meta.url));
const WORKER_ROLE = 'radar-ism-cli-worker';

const USAGE = `usage: node www/cli.mjs infer IN_DIR --out OUT_DIR [options]
       node www/cli.mjs map IN_DIR --poses FILE --out OUT_DIR [--model M] [--gamma-max G] [--hit-p P] [--free-margin M] [--occlusion-p P] [--plain] [--cell M]

options:
  --model ID|FILE.bpk      a model of the index (deep-ism, deep-ism:NAME or NAME; default: its
                           default, for map its \`maps\` variant)
                           or a weights file with its config FILE.json beside it
  --index FILE             the models' index (default www/models/index.json)
  --workers N              parallel worker threads (default 1)
  --gamma-threshold G      cells with gamma above G are unknown in the segmentation (default 1)
  --range-resolution M     metres per range bin of the PNG scans (default: from the bin count)
  --backend auto|cpu       inference backend (default cpu; Node has no WebGPU)
  --poses FILE             (map) manifest.json of \`radar-ism simulate\` or radar_odometry.csv
  --gamma-max G            (map) cells whose gamma exceeds G are not fused
  --hit-p P                (map) hits win: a cell one of whose four ISM cells has p > P takes the most occupied of them
  --free-margin M          (map) no free evidence within M metres of a hit (needs a hit p)
  --occlusion-p P          (map) shadows: on each bearing, no free evidence beyond the first ISM cell with p > P
                           (these three default to the model's map_fusion in index.json, else none)
  --plain                  (map) fuse p as is: no gamma cut, hits win or margin unless given
  --cell M                 (map) map cell size in metres (default 0.3)
  -h, --help               this text`;

class UsageError extends Error {}

function loadWasm() {
  const require = createRequire(import.meta.url);
  const pkg = path.join(here, '..', 'pkg-node', 'radar_ism.js');
  if (!fs.existsSync(pkg)) throw new UsageError(`${pkg} is missing: build it with \`make pkg\``);
  return require(pkg);
}

let layout;
/** The batch layout's names (`batchLayout`: the outputs, the partial folders' prefix), the library's, read once. */
function batchLayout() {
  layout ??= loadWasm().batchLayout();
  return layout;
}

/**
 * The output folder of a scan stem, or an error when the stem cannot name one inside `outDir`:
 * the library's rule (`checkOutputStem`: empty, hidden, a path separator, the run's own files),
 * then the path itself, which must resolve inside `outDir`.
 */
export function outputFolder(outDir, stem) {
  loadWasm().checkOutputStem(stem);
  const dir = path.join(outDir, stem);
  const rel = path.relative(outDir, dir);
  if (!rel || rel === '..' || rel.startsWith(`..${path.sep}`) || path.isAbsolute(rel))
    throw new Error(`output ${JSON.stringify(stem)} would land outside --out`);
  return dir;
}

/** Writes a scan's outputs (name -> bytes) as the folder `dir`, all or nothing. */
function writeSet(dir, files) {
  const parent = path.dirname(dir);
  const tmp = path.join(parent, `${batchLayout().partialPrefix}${path.basename(dir)}-${process.pid}-${threadId}`);
  fs.rmSync(tmp, { recursive: true, force: true });
  fs.mkdirSync(tmp);
  const old = `${tmp}.old`;
  let movedAside = false;
  try {
    for (const [name, data] of Object.entries(files)) fs.writeFileSync(path.join(tmp, name), data);
    // A previous run's set is moved aside first: a kill in between leaves no set, never half.
    // Only a folder can be one: a file of the user's that bears a scan's name is kept.
    if (lexists(dir)) {
      const st = fs.lstatSync(dir);
      if (!st.isDirectory())
        throw new Error(
          `${dir} is ${st.isFile() ? 'a file' : fileKind(st)}, not a previous run's outputs: move it away or choose another --out`,
        );
      fs.renameSync(dir, old);
      movedAside = true;
    }
    fs.renameSync(tmp, dir);
  } catch (e) {
    fs.rmSync(tmp, { recursive: true, force: true });
    // A failed set leaves the previous one, as `writeFilesAtomic` does.
    if (movedAside && !lexists(dir)) fs.renameSync(old, dir);
    throw e;
  }
  fs.rmSync(old, { recursive: true, force: true });
}

// ---- the folder ---------------------------------------------------------------------------

/**
 * Scans of a folder, { stem, file, kind } sorted by stem, by the library's rule (the native
 * CLI's): `STEM.png`, `STEM.npy` or `STEM.scan.npy` with no dot in STEM, a PNG first.
 */
export function listScans(dir) {
  // A name that cannot be stat'ed (a dangling symlink) stays in the list and fails alone.
  const isFile = (n) => {
    try {
      return !fs.statSync(path.join(dir, n)).isDirectory();
    } catch {
      return true;
    }
  };
  return loadWasm().scansInFolder(fs.readdirSync(dir).filter(isFile));
}

// The model a command uses: one the index names (the library's lookup: deep-ism,
// deep-ism:NAME or a bare NAME; none: the index's default, or for maps its `maps` variant) or
// a weights file.
function resolveModel(spec, indexFile, forMaps = false) {
  if (spec && spec.endsWith('.bpk')) {
    const config = spec.replace(/\.bpk$/, '.json');
    for (const f of [spec, config]) if (!fs.existsSync(f)) throw new UsageError(`--model ${spec}: ${f} does not exist`);
    return {
      id: `file:${path.basename(spec)}`,
      name: path.basename(spec, '.bpk'),
      weights: path.resolve(spec),
      config: path.resolve(config),
    };
  }
  let file = path.resolve(indexFile ?? path.join(here, 'models', 'index.json'));
  if (fs.existsSync(file) && fs.statSync(file).isDirectory()) file = path.join(file, 'index.json');
  let v;
  try {
    v = loadWasm().modelInIndex(readText(file), spec, forMaps);
  } catch (e) {
    throw new UsageError(`--model ${spec ?? '(default)'} in ${file}: ${e.message}${spec ? ' (or a .bpk file)' : ''}`);
  }
  const models = path.dirname(file);
  return {
    id: v.id,
    name: v.name,
    weights: path.join(models, v.weights),
    config: path.join(models, v.config),
    sha256: v.sha256,
    mapFusion: v.mapFusion,
  };
}

/**
 * A flag checked by the library's rule (`checkBatchOptions`); its error a usage error that
 * names the flag as typed.
 */
function checked(flag, text, options) {
  try {
    return loadWasm().checkBatchOptions(options);
  } catch (e) {
    // `invalid hit_p: expected ...` names the library's field: the flag as typed replaces it.
    throw new UsageError(
      text === undefined
        ? `${flag}: ${e.message}`
        : `${flag} ${text}: ${String(e.message).replace(/^invalid [^:]+: /, '')}`,
    );
  }
}

function baselineOptions() {
  const file = path.join(here, 'models', 'baselines.json');
  const tuned = JSON.parse(fs.readFileSync(file, 'utf8'));
  return tuned.detectors.find((d) => d.method === 'cfar-1d-polar');
}

// Shipped weights are checked against the digest the index records for them.
function createNet(ism, model, backend) {
  let config;
  try {
    config = JSON.parse(readText(model.config));
  } catch (e) {
    throw new Error(`${model.config}: ${e.message}`);
  }
  return ism.Ism.create(readInput(model.weights, 'weights'), {
    backend,
    config,
    ...(model.sha256 ? { sha256: model.sha256 } : {}),
  });
}

// ---- worker: one wasm instance and model per thread ------------------------------------------

async function workerMain() {
  const ism = loadWasm();
  // The scan's grid is the library's to say, as are the pictures' rules (colour maps, the
  // radar's reach masked in panel colour, the segmentation).
  const grids = ism.modelGrids();
  const [AZIMUTHS, RANGE_BINS] = [grids.azimuths, grids.rangeBins];
  grids.free();
  const { model, backend, inDir, outDir, gammaThreshold, rangeResolution } = workerData;
  const { outputFiles, entryFile } = batchLayout();
  const net = await createNet(ism, model, backend);
  const cfar = baselineOptions();
  parentPort.postMessage({ type: 'ready', backend: net.backend, fallbackReason: net.fallbackReason ?? null });
  parentPort.on('message', async (job) => {
    if (job.type === 'exit') {
      parentPort.close();
      return;
    }
    const t0 = performance.now();
    try {
      const bytes = readInput(path.join(inDir, job.file), 'scan');
      const folder = outputFolder(outDir, job.stem);
      // What read what, as the native CLI records it: a finished scan is skipped only if the
      // same model read the same bytes the same way and its files are whole.
      const settings = {
        model_sha256: model.sha256,
        scan_sha256: ism.sha256Hex(bytes),
        range_resolution_m: rangeResolution || null,
        gamma_threshold: gammaThreshold,
      };
      const prior = finishedEntry(folder, settings, outputFiles, entryFile);
      let scan;
      if (job.kind === 'png') {
        scan = ism.decodeNavtechPng(bytes, rangeResolution);
      } else {
        const npy = readNpy(bytes);
        if (npy.shape.length !== 2 || npy.shape[0] !== AZIMUTHS || npy.shape[1] !== RANGE_BINS)
          throw new Error(
            `.npy shape (${npy.shape.join(', ')}): expected (${AZIMUTHS}, ${RANGE_BINS}), azimuths x range bins`,
          );
        if (!npy.data.every(Number.isFinite)) throw new Error('.npy scan holds NaN or infinite values');
        scan = npy.data;
      }
      const tDecode = performance.now();
      let map = null;
      let p;
      let gamma;
      let [w, h] = [0, 0];
      if (prior) {
        const saved = readNpy(readInput(path.join(folder, 'p.npy'), 'scan'));
        [h, w] = saved.shape;
        p = saved.data;
      } else {
        map = await net.infer(scan, AZIMUTHS, RANGE_BINS);
        [w, h] = [map.width, map.height];
        p = map.probability;
        gamma = map.gamma;
      }
      const tInfer = performance.now();
      const result = {
        type: 'done',
        file: job.file,
        ok: true,
        skipped: Boolean(prior),
        entry: prior,
        ms: { decode: tDecode - t0, infer: tInfer - tDecode },
      };
      const transfer = [];
      // Everything that can fail (label files included) comes before anything is written.
      const labelFiles = ['labels', 'observability', 'truth'].map((k) => path.join(inDir, `${job.stem}.${k}.png`));
      if (labelFiles.every((f) => fs.existsSync(f))) {
        const [labels, observability, truth] = labelFiles.map((f) => {
          const img = ism.decodeGreyPng(readInput(f, 'scan'));
          if (img.width !== w || img.height !== h)
            throw new Error(`${path.basename(f)} is ${img.width} x ${img.height}, the map ${w} x ${h}`);
          return img.data;
        });
        const occupied = ism.occupiedCells(p);
        const cfarMap = ism.detect(scan, cfar);
        ism.frameIou(occupied, labels, observability, truth); // checks the label values
        result.labelled = { occupied, cfar: cfarMap, labels, observability, truth };
        transfer.push(occupied.buffer, cfarMap.buffer, labels.buffer, observability.buffer, truth.buffer);
      }
      if (!prior) {
        const data = {
          'p.npy': npyBytes([h, w], p),
          'gamma.npy': npyBytes([h, w], gamma),
          'occupancy.png': ism.encodePngRgba(ism.mapImage(p, 'greys', 0, 1), w, h),
          'uncertainty.png': ism.encodePngRgba(ism.mapImage(gamma, 'inferno', 0, 2), w, h),
          'segmentation.png': ism.encodePngRgba(ism.segmentationImage(p, gamma, gammaThreshold), w, h),
        };
        const files = Object.fromEntries(outputFiles.map((n) => [n, data[n]]));
        // The library's entry (`scanEntry`), as the native `infer` writes it.
        const entry = ism.scanEntry(
          {
            scan: job.file,
            outputs: job.stem,
            model: model.id,
            outputBytes: outputFiles.map((n) => data[n].length),
            settings,
          },
          p,
          gamma,
        );
        files[entryFile] = JSON.stringify(entry, null, 2);
        result.entry = entry;
        writeSet(folder, files);
        map.free();
      }
      result.ms.total = performance.now() - t0;
      parentPort.postMessage(result, transfer);
    } catch (e) {
      parentPort.postMessage({
        type: 'done',
        file: job.file,
        ok: false,
        error: String(e?.message ?? e),
        ms: { total: performance.now() - t0 },
      });
    }
  });
}

/**
 * The entry (`infer.json`, native or Node) in a scan's folder if it was written with
 * `settings` and the folder's outputs still have the lengths it recorded.
 */
function finishedEntry(folder, settings, outputFiles, entryFile) {
  let entry;
  try {
    entry = JSON.parse(readText(path.join(folder, entryFile)));
  } catch {
    return null;
  }
  const same = (a, b) =>
    JSON.stringify(Object.entries(a ?? {}).sort()) === JSON.stringify(Object.entries(b ?? {}).sort());
  const whole = outputFiles.every((n) => {
    try {
      const st = fs.lstatSync(path.join(folder, n));
      return st.isFile() && st.size === entry.output_bytes?.[n];
    } catch {
      return false;
    }
  });
  return same(entry.settings, settings) && whole ? entry : null;
}

// ---- main thread ------------------------------------------------------------------------------

function parse(argv) {
  let parsed;
  try {
    parsed = parseArgs({
      args: argv,
      allowPositionals: true,
      options: {
        out: { type: 'string' },
        model: { type: 'string' },
        index: { type: 'string' },
        workers: { type: 'string', default: '1' },
        'gamma-threshold': { type: 'string', default: '1' },
        'range-resolution': { type: 'string', default: '0' },
        backend: { type: 'string', default: 'cpu' },
        poses: { type: 'string' },
        'gamma-max': { type: 'string' },
        'hit-p': { type: 'string' },
        'free-margin': { type: 'string' },
        'occlusion-p': { type: 'string' },
        plain: { type: 'boolean' },
        cell: { type: 'string', default: '0.3' },
        help: { type: 'boolean', short: 'h' },
      },
    });
  } catch (e) {
    throw new UsageError(e.message);
  }
  const { values, positionals } = parsed;
  if (values.help) {
    console.log(USAGE);
    process.exit(0);
  }
  const [command, inDir, ...rest] = positionals;
  if (command !== 'infer' && command !== 'map')
    throw new UsageError(`unknown command ${command ?? '(none)'}: expected \`infer\` or \`map\``);
  if (!inDir || rest.length) throw new UsageError('expected exactly one input folder');
  if (!fs.existsSync(inDir) || !fs.statSync(inDir).isDirectory()) throw new UsageError(`${inDir} is not a folder`);
  if (!values.out) throw new UsageError('--out OUT_DIR is required');
  checkOutDir(values.out);
  const workers = /^\d{1,3}$/.test(values.workers) ? Number(values.workers) : NaN;
  if (!Number.isInteger(workers) || workers < 1 || workers > 64)
    throw new UsageError(`--workers ${values.workers}: expected an integer from 1 to 64`);
  // Each number by the library's rule (NaN, which JSON cannot carry, as a value it refuses).
  const num = (flag) =>
    values[flag] === undefined ? undefined : Number.isNaN(decimal(values[flag])) ? -1 : decimal(values[flag]);
  const gammaThreshold = num('gamma-threshold');
  checked('--gamma-threshold', values['gamma-threshold'], { gammaThreshold });
  // 0 (the default) guesses from the bin count, as leaving the native flag out does.
  const rangeResolution = num('range-resolution');
  if (rangeResolution !== 0)
    checked('--range-resolution', values['range-resolution'], { rangeResolutionM: rangeResolution });
  if (!['auto', 'cpu'].includes(values.backend))
    throw new UsageError(`--backend ${values.backend}: expected auto or cpu`);
  const common = {
    command,
    inDir: path.resolve(inDir),
    outDir: path.resolve(values.out),
    model: resolveModel(values.model, values.index, command === 'map'),
    rangeResolution,
    backend: values.backend,
  };
  if (command === 'map') {
    if (!values.poses) throw new UsageError('map: --poses FILE is required (manifest.json or radar_odometry.csv)');
    if (!fs.existsSync(values.poses)) throw new UsageError(`--poses ${values.poses} does not exist`);
    const cell = num('cell');
    checked('--cell', values.cell, { cellM: cell });
    const [gammaMax, hitP, freeMarginM, occlusionP] = [
      num('gamma-max'),
      num('hit-p'),
      num('free-margin'),
      num('occlusion-p'),
    ];
    if (gammaMax !== undefined) checked('--gamma-max', values['gamma-max'], { gammaMax });
    if (hitP !== undefined) checked('--hit-p', values['hit-p'], { hitP });
    if (occlusionP !== undefined) checked('--occlusion-p', values['occlusion-p'], { occlusionP });
    // The model's own fusion (index.json's map_fusion), each part the flags name replaced,
    // checked whole (a margin needs a hit p) as the map will use it.
    const base = values.plain || !common.model.mapFusion ? {} : { fusion: common.model.mapFusion };
    const { fusion: rule } = checked('map fusion', undefined, { ...base, gammaMax, hitP, freeMarginM, occlusionP });
    return { ...common, poses: path.resolve(values.poses), cell, fusion: { fusion: rule } };
  }
  return { ...common, workers, gammaThreshold };
}

/**
 * A flag's number as the native CLI reads one: plain decimal digits with an optional exponent.
 * `Number()` also takes '' (as 0), '0x1', ' 2 ' and 'Infinity', which are refused here.
 */
function decimal(text) {
  return /^[+-]?(\d+\.?\d*|\.\d+)([eE][+-]?\d+)?$/.test(text ?? '') ? Number(text) : NaN;
}

/**
 * A usage error when `out` cannot be a folder: it, or the nearest of its parents that exists,
 * is a file (or a dangling link), which mkdir would report as a bare EEXIST or ENOTDIR.
 * Checked before any work, so a map is not computed for nothing.
 */
function checkOutDir(out) {
  const full = path.resolve(out);
  for (let p = full; ; p = path.dirname(p)) {
    let st;
    try {
      st = fs.statSync(p);
    } catch (e) {
      if (e.code !== 'ENOENT' && e.code !== 'ENOTDIR') throw e;
      let link = false;
      try {
        link = fs.lstatSync(p).isSymbolicLink();
      } catch {
        /* absent: look at the parent */
      }
      if (link) throw new UsageError(`--out ${out}: ${p} is a dangling symbolic link; --out must be a folder`);
      if (p === path.dirname(p)) return;
      continue;
    }
    if (st.isDirectory()) return;
    const kind = st.isFile() ? 'a file' : fileKind(st);
    throw new UsageError(
      p === full
        ? `--out ${out} is ${kind}: --out must be a folder`
        : `--out ${out}: ${p} is ${kind}, so --out cannot be a folder inside it`,
    );
  }
}

/** Creates --out, with a file in the way (put there since `checkOutDir`) a usage error too. */
function makeOutDir(out) {
  try {
    // Folder by folder: Node's recursive mkdir never returns under /proc (`--out /proc/x`).
    const missing = [];
    for (let p = path.resolve(out); !lexists(p) && p !== path.dirname(p); p = path.dirname(p)) missing.push(p);
    for (const p of missing.reverse()) fs.mkdirSync(p);
  } catch (e) {
    if (e.code === 'EEXIST' || e.code === 'ENOTDIR') checkOutDir(out);
    throw e;
  }
}

function markdownTable(rows) {
  const f = (v) => (Number.isFinite(v) ? v.toFixed(3) : 'n/a');
  return [
    '| Method | Occupied | Free | Mean |',
    '| --- | --- | --- | --- |',
    ...rows.map((r) => `| ${r.method} | ${f(r.occupied)} | ${f(r.free)} | ${f(r.mean)} |`),
  ].join('\n');
}

/** `map`: every posed scan fused in order on this thread, then the four files written. */
async function mapMain(opts) {
  const ism = loadWasm();
  const grids = ism.modelGrids();
  const [AZIMUTHS, RANGE_BINS, REACH] = [grids.azimuths, grids.rangeBins, grids.maxRangeM];
  grids.free();
  const text = readText(opts.poses);
  const posed = opts.poses.toLowerCase().endsWith('.json') ? ism.posesFromManifest(text) : ism.posesFromOdometry(text);
  // The scans the poses name that IN_DIR holds (Rust's rule: plain file names only, so a
  // manifest cannot point elsewhere), and a map covering the radar's reach around them.
  // A dangling link or an unreadable entry is not a scan (as `infer` lists them), not a crash.
  const isFile = (n) => {
    try {
      return fs.statSync(path.join(opts.inDir, n)).isFile();
    } catch {
      return false;
    }
  };
  const scans = ism.scansIn(posed, fs.readdirSync(opts.inDir).filter(isFile));
  if (!scans.length) throw new UsageError(`none of the ${posed.length} scans ${opts.poses} names is in ${opts.inDir}`);
  const mapper = ism.Mapper.covering(scans, REACH, opts.cell, opts.fusion);
  const net = await createNet(ism, opts.model, opts.backend);
  for (const [k, s] of scans.entries()) {
    // A map is one result: the first scan that fails stops it, and says which scan it was.
    try {
      const scan = ism.decodeNavtechPng(readInput(path.join(opts.inDir, s.file), 'scan'), opts.rangeResolution);
      const map = await net.infer(scan, AZIMUTHS, RANGE_BINS);
      mapper.update(map, { x: s.x, y: s.y, yaw: s.yaw });
      map.free();
    } catch (e) {
      throw new Error(`${path.join(opts.inDir, s.file)}: ${e && e.message ? e.message : e}`);
    }
    process.stderr.write(
      `${process.stderr.isTTY ? '\r\x1b[2K' : ''}[${k + 1}/${scans.length}] ${s.file} fused${process.stderr.isTTY ? '' : '\n'}`,
    );
  }
  if (process.stderr.isTTY) process.stderr.write('\n');
  // Everything is encoded before the first file is written.
  const { pgm, yaml } = mapper.toMapServer('map.pgm');
  const files = {
    'map.pgm': pgm,
    'map.yaml': yaml,
    'map.json': JSON.stringify(mapper.toOccupancyGrid('map')),
    'map.png': ism.encodePngRgba(mapper.rgba(), mapper.width, mapper.height),
  };
  makeOutDir(opts.outDir);
  writeFilesAtomic(Object.entries(files).map(([name, data]) => [path.join(opts.outDir, name), data]));
  const summary = `fused ${scans.length} scans into a ${mapper.width} x ${mapper.height} map of ${opts.cell} m cells: ${Object.keys(files).join(', ')} in ${opts.outDir}\n`;
  process.stdout.write(summary);
  return 0;
}

async function main() {
  const opts = parse(process.argv.slice(2));
  if (opts.command === 'map') return mapMain(opts);
  // The model is loaded once here before --out is made: weights that do not load leave no
  // empty output folder behind, and the error names them before any worker starts.
  const probe = loadWasm();
  (await createNet(probe, opts.model, 'cpu')).free();
  // A weights file's own digest names it in the scans' entries, as the index's does.
  opts.model.sha256 ??= probe.sha256Hex(readInput(opts.model.weights, 'weights'));
  makeOutDir(opts.outDir);
  // Sets a killed run left half-written are dropped.
  for (const n of fs.readdirSync(opts.outDir))
    if (n.startsWith(batchLayout().partialPrefix))
      fs.rmSync(path.join(opts.outDir, n), { recursive: true, force: true });
  const scans = listScans(opts.inDir);
  if (!scans.length) throw new UsageError(`${opts.inDir} holds no .png or .npy scans`);
  const ism = loadWasm();
  const acc = { model: new ism.IouAccumulator(), cfar: new ism.IouAccumulator() };
  const results = [];
  const started = performance.now();
  const tty = process.stderr.isTTY;
  let next = 0;
  let done = 0;
  let backendInfo = null;
  const progress = (r) => {
    const line = `[${done}/${scans.length}] ${r.file}: ${r.ok ? `${r.skipped ? 'already done' : 'ok'}, ${r.ms.total.toFixed(0)} ms` : `FAILED: ${r.error}`}`;
    if (tty && r.ok) process.stderr.write(`\r\x1b[2K${line}`);
    else process.stderr.write(`${tty ? '\r\x1b[2K' : ''}${line}\n`);
  };
  const nWorkers = Math.min(opts.workers, scans.length);
  await Promise.all(
    Array.from(
      { length: nWorkers },
      () =>
        new Promise((resolve, reject) => {
          const worker = new Worker(fileURLToPath(import.meta.url), { workerData: { ...opts, role: WORKER_ROLE } });
          const feed = () => {
            if (next < scans.length) worker.postMessage(scans[next++]);
            else worker.postMessage({ type: 'exit' });
          };
          worker.on('message', (m) => {
            if (m.type === 'fatal') {
              reject(new Error(`worker failed to start: ${m.error}`));
              return;
            }
            if (m.type === 'ready') {
              backendInfo ??= { backend: m.backend, fallbackReason: m.fallbackReason };
              feed();
              return;
            }
            done += 1;
            if (m.labelled) {
              const { occupied, cfar, labels, observability, truth } = m.labelled;
              acc.model.add(occupied, labels, observability, truth);
              acc.cfar.add(cfar, labels, observability, truth);
              delete m.labelled;
            }
            results.push(m);
            progress(m);
            feed();
          });
          worker.on('error', reject);
          worker.on('exit', (code) => (code === 0 ? resolve() : reject(new Error(`worker stopped with code ${code}`))));
        }),
    ),
  );
  if (tty) process.stderr.write('\n');
  const seconds = (performance.now() - started) / 1000;
  const failed = results.filter((r) => !r.ok);
  const ok = results.filter((r) => r.ok);
  const row = (method, a, key) => {
    const [occupied, free, mean] = a[key]();
    return { method, occupied, free, mean };
  };
  // The library's summary (`batchSummary`: model, count, the scans' entries by scan), as the
  // native `infer` writes it, and this run's own figures beside it.
  const summary = {
    ...ism.batchSummary(
      opts.model.id,
      ok.map((r) => r.entry),
    ),
    run: {
      backend: backendInfo?.backend ?? null,
      fallback_reason: backendInfo?.fallbackReason ?? null,
      workers: nWorkers,
      listed: scans.length,
      processed: ok.length,
      already_done: ok.filter((r) => r.skipped).length,
      failed: failed.map((r) => ({ file: r.file, error: r.error })),
      seconds,
      frames_per_s: ok.length / seconds,
      mean_infer_ms: ok.some((r) => !r.skipped)
        ? ok.filter((r) => !r.skipped).reduce((s, r) => s + r.ms.infer, 0) / ok.filter((r) => !r.skipped).length
        : null,
      gamma_threshold: opts.gammaThreshold,
      files: results
        .sort((a, b) => a.file.localeCompare(b.file))
        .map(({ file, ok: good, skipped, error, ms }) => ({ file, ok: good, skipped, error, ms })),
    },
  };
  let md = `# Batch inference: ${ok.length} of ${scans.length} scans, model ${opts.model.name} (${summary.run.backend}), ${nWorkers} worker(s), ${summary.run.frames_per_s.toFixed(2)} frames/s\n`;
  if (acc.model.frames > 0) {
    const table = (key) => [row(`deep-ism:${opts.model.name}`, acc.model, key), row('cfar-1d-polar', acc.cfar, key)];
    summary.iou = {
      frames: acc.model.frames,
      counts: 'summed over the frames, not averaged per frame',
      observed: table('observed'),
      truth: table('truth'),
      occluded: table('occluded'),
    };
    md += `\nIoU over the ${acc.model.frames} labelled frames (counts summed over the set), observed cells against the lidar labels:\n\n${markdownTable(summary.iou.observed)}\n`;
    md += `\nAgainst the true occupancy of all cells in range:\n\n${markdownTable(summary.iou.truth)}\n`;
  }
  if (failed.length) md += `\nFailed:\n${failed.map((r) => `- ${r.file}: ${r.error}`).join('\n')}\n`;
  writeAtomic(path.join(opts.outDir, 'summary.json'), JSON.stringify(summary, null, 2));
  writeAtomic(path.join(opts.outDir, 'summary.md'), md);
  process.stdout.write(md);
  return failed.length ? 1 : 0;
}

const invokedDirectly = process.argv[1] && path.resolve(process.argv[1]) === fileURLToPath(import.meta.url);
if (isMainThread && invokedDirectly) {
  // A reader that has gone (`| head -1`, `2>&1 | head`): the notes and the report are dropped,
  // and the run and its files go on (an unhandled EPIPE ended the batch after a scan or two).
  for (const stream of [process.stdout, process.stderr]) {
    stream.on('error', (e) => {
      if (e.code !== 'EPIPE' && e.code !== 'ERR_STREAM_DESTROYED') throw e;
    });
  }
  main().then(
    (code) => {
      process.exitCode = code;
    },
    (e) => {
      process.stderr.write(`error: ${e.message}\n${e instanceof UsageError ? `\n${USAGE}\n` : ''}`);
      process.exitCode = e instanceof UsageError ? 2 : 1;
    },
  );
} else if (!isMainThread && workerData?.role === WORKER_ROLE) {
  workerMain().catch((e) => {
    parentPort.postMessage({ type: 'fatal', error: String(e?.message ?? e) });
    process.exit(3);
  });
}
