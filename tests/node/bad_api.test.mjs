// The JS API against hostile and careless callers (issue 16), in Node on pkg-node/: every bad
// call throws an Error that names the argument and what was expected, none traps, and 10,000
// rejected calls of each kind leave the instance working (a trap or a panic caught by JS once
// leaked the shadow stack until every later call failed). Needs pkg-node/ (`make pkg-node`).
import test from 'node:test';
import assert from 'node:assert/strict';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import fs from 'node:fs';
import path from 'node:path';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const ism = createRequire(import.meta.url)(path.join(root, 'pkg-node', 'radar_ism.js'));
const models = path.join(root, 'www', 'models');
const index = JSON.parse(fs.readFileSync(path.join(models, 'index.json'), 'utf8'));
const shipped = index.variants.find((v) => v.name === index.default);
const weights = new Uint8Array(fs.readFileSync(path.join(models, shipped.weights)));
const config = JSON.parse(fs.readFileSync(path.join(models, shipped.config), 'utf8'));

const scan = new Float32Array(400 * 300).fill(0.2);
const map = () => new Uint8Array(600 * 600);
const cfar = { method: 'cfar-1d-polar', guard: 2, train: 16, pfa: 1e-3 };
// Built once: a drive holds a town, and JS does not free wasm objects it drops.
const drive = new ism.Drive(1, {});
const accumulator = new ism.IouAccumulator();
const mapper = new ism.Mapper({ width: 40, height: 40, cellSizeM: 0.5, originM: [-10, -10], maxRangeM: 5 });
const onePFrame = new Float32Array(600 * 600).fill(0.7);
const manyPoses = Array.from({ length: 100_001 }, (_, i) => ({ x: i * 1e-3, y: 0, yaw: 0 }));

// What a working instance answers, checked after each storm of rejected calls.
function stillWorks() {
  const p = ism.probitAnalytic(Float32Array.of(0.5), Float32Array.of(1));
  assert.ok(Math.abs(p[0] - 0.6044) < 1e-3, `probitAnalytic still answers (${p[0]})`);
  assert.equal(ism.detect(scan, cfar).length, 600 * 600);
  const f = drive.frame(1);
  assert.equal(f.scan.length, 400 * 300);
  f.free();
  // The mapper the rejected calls hit still fuses (and was not changed by them).
  const before = mapper.frames;
  mapper.update(onePFrame, { x: 0, y: 0, yaw: 0.3 });
  assert.equal(mapper.frames, before + 1);
  assert.ok(
    mapper.logOdds().some((l) => l > 0),
    'the frame was fused',
  );
}

function isError(e, pattern) {
  return (
    e instanceof Error &&
    pattern.test(e.message) &&
    !/unreachable|memory access out of bounds|RuntimeError/.test(`${e.name} ${e.message}`)
  );
}

// Each case: a call that must throw, and what its message must say.
const cases = [
  ['probitAnalytic of plain objects', () => ism.probitAnalytic({}, {}), /mu: expected a Float32Array, got an Object/],
  [
    'probitAnalytic of unequal lengths',
    () => ism.probitAnalytic(new Float32Array(3), new Float32Array(2)),
    /gamma has 2 values, expected 3/,
  ],
  ['probitAnalytic of NaN', () => ism.probitAnalytic(Float32Array.of(NaN), Float32Array.of(1)), /finite/],
  ['probitMonteCarlo of 2.9 samples', () => ism.probitMonteCarlo(0, 1, 2.9, 1), /samples: expected an integer/],
  [
    'probitMonteCarlo of 2**32 + 400 samples',
    () => ism.probitMonteCarlo(0, 1, 2 ** 32 + 400, 1),
    /samples: expected an integer in \[1, 100000000\]/,
  ],
  [
    'probitMonteCarlo of "abc"',
    () => ism.probitMonteCarlo(0, 1, 'abc', 1),
    /samples: expected a number, got a string of 3 characters/,
  ],
  // What the glue would coerce into a number (`"400"` to 400, `null` to 0, `true` to 1).
  [
    'probitMonteCarlo of "400" samples',
    () => ism.probitMonteCarlo(0, 1, '400', 1),
    /samples: expected a number, got a string/,
  ],
  [
    'polarToCartesian with null azimuths',
    () => ism.polarToCartesian(scan, null, 300, 0.3, 600, 0.3),
    /azimuths: expected a number, got null/,
  ],
  [
    'polarToCartesian without a cell size',
    () => ism.polarToCartesian(scan, 400, 300, 0.3, 600),
    /cellSizeM: expected a number, got undefined/,
  ],
  ['new Drive with a seed of true', () => new ism.Drive(true, {}), /seed: expected a number, got a boolean/],
  ['Drive.frame of [7]', () => drive.frame([7]), /index: expected a number, got an Array/],
  ['Drive.frame of a BigInt', () => drive.frame(7n), /index: expected a number, got a bigint/],
  ['colorize with "1" for vmax', () => ism.colorize(scan, 'greys', 0, '1'), /vmax: expected a number, got a string/],
  ['Mapper.recentre at "3"', () => mapper.recentre('3', 0), /x: expected a number, got a string/],
  [
    'segmentationImage with a null gamma cut',
    () => ism.segmentationImage(onePFrame, onePFrame, null),
    /gammaThreshold: expected a number, got null/,
  ],
  ['probitQuadrature of NaN', () => ism.probitQuadrature(NaN, 1), /mu: expected a finite number/],
  ['detect with train 2**31', () => ism.detect(scan, { ...cfar, train: 2 ** 31 }), /guard \+ train/],
  [
    'detect with guard 2**31 - 1 and train 2**31',
    () => ism.detect(scan, { ...cfar, guard: 2 ** 31 - 1, train: 2 ** 31 }),
    /guard \+ train|expected/,
  ],
  [
    'detect os-cfar with train 2**31',
    () => ism.detect(scan, { method: 'os-cfar-1d', guard: 1, train: 2 ** 31, rank: 0.75, pfa: 1e-3 }),
    /guard \+ train/,
  ],
  ['detect with an unknown key', () => ism.detect(scan, { ...cfar, pfaa: 1 }), /unknown field `pfaa`/],
  ['detect with an unknown method', () => ism.detect(scan, { method: 'magic' }), /unknown variant `magic`/],
  ['detect without options', () => ism.detect(scan), /detector options: expected an object/],
  [
    'detect on raw bytes as floats',
    () => ism.detect(new Float32Array(400 * 300).fill(200), cfar),
    /scan\[0\] is 200, expected a value in \[0, 1\]/,
  ],
  ['detect on a short scan', () => ism.detect(new Float32Array(10), cfar), /scan has 10 values, expected 120000/],
  [
    'detect on a Uint8Array',
    () => ism.detect(new Uint8Array(120000), cfar),
    /scan: expected a Float32Array, got a Uint8Array/,
  ],
  [
    'framePictures on raw bytes as floats',
    () => ism.framePictures(new Float32Array(400 * 300).fill(200), cfar, null, null, null, null),
    /scan\[0\] is 200, expected a value in \[0, 1\]/,
  ],
  [
    'framePictures on a short scan',
    () => ism.framePictures(new Float32Array(10), cfar, null, null, null, null),
    /scan has 10 values, expected 120000/,
  ],
  [
    'framePictures without a detector',
    () => ism.framePictures(scan, undefined, null, null, null, null),
    /detector options: expected an object/,
  ],
  [
    'framePictures with an unknown beam-model key',
    () =>
      ism.framePictures(
        scan,
        cfar,
        { p_occ: 0.8, p_free: 0.2, later_detections: true, p_ocupied: 1 },
        null,
        null,
        null,
      ),
    /unknown field `p_ocupied`/,
  ],
  [
    'framePictures with labels but no observability',
    () => ism.framePictures(scan, cfar, null, map(), undefined, map()),
    /observability: expected a Uint8Array/,
  ],
  [
    'framePictures with a short truth',
    () => ism.framePictures(scan, cfar, null, map(), map(), new Uint8Array(5)),
    /truth has 5 values/,
  ],
  [
    'decodeDatasetScan of an unknown dataset',
    () => ism.decodeDatasetScan(new Uint8Array(8), 'navtech', 0),
    /dataset: expected oxford, boreas or radiate/,
  ],
  [
    'decodeDatasetScan at a fractional time',
    () => ism.decodeDatasetScan(new Uint8Array(8), 'boreas', 0.5),
    /timestampUs: expected whole microseconds/,
  ],
  [
    'decodeDatasetScan at 2**60 us',
    () => ism.decodeDatasetScan(new Uint8Array(8), 'boreas', 2 ** 60),
    /timestampUs: expected whole microseconds/,
  ],
  [
    'decodeDatasetScan of eight bytes',
    () => ism.decodeDatasetScan(new Uint8Array(8), 'radiate', 0),
    /PNG|png|signature|expected/,
  ],
  ['cfarPolar with train 2**31', () => ism.cfarPolar(scan, 400, 300, 1, 2 ** 31, 1e-3), /train: expected an integer/],
  ['cfarPolar with NaN pfa', () => ism.cfarPolar(scan, 400, 300, 1, 8, NaN), /pfa: expected a finite number/],
  [
    'cfarPolar with NaN values',
    () => ism.cfarPolar(new Float32Array(400 * 300).fill(NaN), 400, 300, 1, 8, 1e-3),
    /expected a value in \[0, 1\]/,
  ],
  [
    'cfarPolar with a wrong shape',
    () => ism.cfarPolar(scan, 401, 300, 1, 8, 1e-3),
    /scan has 120000 values, expected 120300/,
  ],
  ['colorize with a number for the map', () => ism.colorize(scan, 5, 0, 1), /map: expected a string, got a number/],
  ['colorize with an unknown map', () => ism.colorize(scan, 'rainbow', 0, 1), /rainbow/],
  ['colorize with reversed bounds', () => ism.colorize(scan, 'greys', 1, 0), /vmax > vmin/],
  ['colormapLegend with NaN', () => ism.colormapLegend('inferno', NaN, 2, 5), /vmin: expected a finite number/],
  ['colormapLegend with reversed bounds', () => ism.colormapLegend('inferno', 2, 0, 5), /expected vmin < vmax/],
  ['colormapLegend with n = 0', () => ism.colormapLegend('inferno', 0, 2, 0), /n: expected an integer in \[2, 256\]/],
  [
    'polarToCartesian with a negative bin size',
    () => ism.polarToCartesian(scan, 400, 300, -0.3, 600, 0.3),
    /bin_size_m/,
  ],
  [
    'polarToCartesian with 2**32 + 400 azimuths',
    () => ism.polarToCartesian(scan, 2 ** 32 + 400, 300, 0.3, 600, 0.3),
    /azimuths: expected an integer/,
  ],
  [
    'polarToCartesian with a 65536-cell-wide map',
    () => ism.polarToCartesian(scan, 400, 300, 0.3, 65536, 0.3),
    /width: expected an integer in \[2, 4096\]/,
  ],
  [
    'labelsRgba of unequal lengths',
    () => ism.labelsRgba(new Uint8Array(4), new Uint8Array(3)),
    /observability has 3 values, expected 4/,
  ],
  ['segmentationRgba of class 7', () => ism.segmentationRgba(Uint8Array.of(0, 7)), /classes\[1\] is 7/],
  [
    'frameIou of a short map',
    () => ism.frameIou(new Uint8Array(5), map(), map(), map()),
    /map has 5 values, expected 360000/,
  ],
  ['frameIou with observability 9', () => ism.frameIou(map(), map(), map().fill(9), map()), /observability\[0\] is 9/],
  [
    'encodePngGrey with a wrong length',
    () => ism.encodePngGrey(new Uint8Array(10), 4, 4),
    /grey has 10 values, expected 16/,
  ],
  [
    'encodePngRgba with a 2**31-pixel side',
    () => ism.encodePngRgba(new Uint8Array(4), 2 ** 31, 1),
    /width: expected an integer in \[1, 16384\]/,
  ],
  ['decodeGreyPng of junk', () => ism.decodeGreyPng(Uint8Array.of(1, 2, 3)), /PNG|png/],
  ['decodeNavtechPng of junk', () => ism.decodeNavtechPng(Uint8Array.of(1, 2, 3), 0), /PNG|png/],
  [
    'decodeNavtechPng with a range resolution of 20 m',
    () => ism.decodeNavtechPng(Uint8Array.of(1), 20),
    /rangeResolutionM: expected 0/,
  ],
  [
    'decodeNavtechPng of a string',
    () => ism.decodeNavtechPng('scan.png', 0),
    /png: expected a Uint8Array, got a string/,
  ],
  ['new Drive with an unknown option', () => new ism.Drive(1, { speckel: false }), /unknown field `speckel`/],
  ['new Drive with a seed of -1', () => new ism.Drive(-1, {}), /seed: expected an integer in \[0, 4294967295\]/],
  [
    'new Drive with an option that is not a boolean',
    () => new ism.Drive(1, { speckle: 'no' }),
    /invalid type: string "no", expected a boolean/,
  ],
  [
    'new Drive with a throwing getter',
    () =>
      new ism.Drive(1, {
        get speckle() {
          throw new Error('boom');
        },
      }),
    /drive options: expected a plain object/,
  ],
  [
    'new Drive of an unknown sensor',
    () => new ism.Drive(1, { sensor: 'cts351' }),
    /unknown variant `cts351`, expected one of `oxford`, `boreas-early`, `boreas-late`, `radiate`, `simulated`/,
  ],
  ['Drive.frame of NaN', () => drive.frame(NaN), /index: expected an integer/],
  ['Drive.frame past the drive', () => drive.frame(100000), /index: expected an integer in \[0, 99999\]/],
  [
    'IouAccumulator.add of a short map',
    () => accumulator.add(new Uint8Array(1), map(), map(), map()),
    /map has 1 values/,
  ],
  ['sha256Hex of a number', () => ism.sha256Hex(5), /bytes: expected a Uint8Array, got a number/],
  [
    'new Mapper with a prior of 1.5',
    () => new ism.Mapper({ prior: 1.5 }),
    /prior: expected a probability in \(0, 1\), got 1.5/,
  ],
  ['new Mapper with an unknown option', () => new ism.Mapper({ widht: 3 }), /unknown field `widht`/],
  [
    'Mapper.update of a short p',
    () => mapper.update(new Float32Array(10), { x: 0, y: 0, yaw: 0 }),
    /p has 10 values, expected 360000/,
  ],
  [
    'Mapper.update without a yaw',
    () => mapper.update(new Float32Array(10), { x: 0, y: 0 }),
    /pose: missing field `yaw`/,
  ],
  [
    'Mapper.update at a NaN pose',
    () => mapper.update(onePFrame, { x: NaN, y: 0, yaw: 0 }),
    /pose: x is NaN, expected a finite number/,
  ],
  [
    'Mapper.update of a string',
    () => mapper.update('p', { x: 0, y: 0, yaw: 0 }),
    /ism: expected an OccupancyMap or a Float32Array of p, got a string/,
  ],
  ['Mapper.recentre at NaN', () => mapper.recentre(NaN, 0), /recentre at \(NaN, 0\): expected finite metres/],
  ['Mapper.covering of no poses', () => ism.Mapper.covering([], 90, 0.3), /no poses/],
  [
    'Mapper.covering with cells of 0 m',
    () => ism.Mapper.covering([{ x: 0, y: 0, yaw: 0 }], 90, 0),
    /cell_size_m: expected a positive, finite cell size/,
  ],
  [
    'Mapper.covering with an infinite reach',
    () => ism.Mapper.covering([{ x: 0, y: 0, yaw: 0 }], Infinity, 0.3),
    /reachM: expected a finite number/,
  ],
  [
    'decodeNavtechPng at 11 m a bin',
    () => ism.decodeNavtechPng(new Uint8Array(8), 11),
    /rangeResolutionM: expected 0 .* \(0, 10\], got 11/,
  ],
  // Objects that pass `instanceof` but are no typed arrays: the glue's getters would throw
  // through Rust's frames and leave the object they were called on borrowed for good.
  [
    'probitAnalytic of a Proxy of a Float32Array',
    () => ism.probitAnalytic(new Proxy(new Float32Array(3), {}), new Float32Array(3)),
    /mu: expected a Float32Array, got/,
  ],
  [
    'Mapper.update of a Proxy of p',
    () => mapper.update(new Proxy(new Float32Array(600 * 600), {}), { x: 0, y: 0, yaw: 0 }),
    /expected .*Float32Array/,
  ],
  [
    'IouAccumulator.add of an object made from the Uint8Array prototype',
    () => accumulator.add(map(), map(), map(), Object.create(Uint8Array.prototype)),
    /truth: expected a Uint8Array, got/,
  ],
  [
    'Mapper.toOccupancyGrid with a number for the frame',
    () => mapper.toOccupancyGrid(5),
    /frameId: expected a string, got a number/,
  ],
  [
    'Mapper.toMapServer with an object for the image',
    () => mapper.toMapServer({}),
    /image: expected a string, got an Object/,
  ],
  [
    'Mapper.toMapServer with a YAML key in the image',
    () => mapper.toMapServer('a.pgm\nnegate: 1'),
    /image: expected 1 to 255 of letters/,
  ],
  [
    'new Mapper with NaN cells',
    () => new ism.Mapper({ cellSizeM: NaN }),
    /mapper options: cellSizeM is NaN, expected a finite number/,
  ],
  [
    'new Mapper with an Infinity gamma cut',
    () => new ism.Mapper({ gammaMax: Infinity }),
    /gammaMax is Infinity, expected a finite number/,
  ],
  [
    'new Mapper of an array',
    () => new ism.Mapper([0.3, 50, 50]),
    /mapper options: expected a plain object, got an Array/,
  ],
  [
    'Mapper.covering of 100,001 poses',
    () => ism.Mapper.covering(manyPoses, 90, 0.3),
    /poses: 100001 poses, expected at most 100000/,
  ],
  [
    'frameIou of labels stored as 0 / 255',
    () => ism.frameIou(map(), map().fill(255), map(), map()),
    /labels\[0\] is 255, expected 0 \(free\) or 1 \(occupied\)/,
  ],
  [
    'labelsRgba of observability 7',
    () => ism.labelsRgba(new Uint8Array(4), new Uint8Array(4).fill(7)),
    /observability\[0\] is 7/,
  ],
  ['colormapLegend beyond 32-bit floats', () => ism.colormapLegend('greys', 0, 1e39, 3), /32-bit floats/],
  ['probitMonteCarlo of 1e308 samples', () => ism.probitMonteCarlo(0, 1, 1e308, 1), /got 1e308/],
];

test('a drive renders at the bins of the sensor it is given, and draws one when given none', () => {
  for (const [sensor, binM] of [
    ['oxford', 0.0438],
    ['boreas-early', 0.0596],
    ['boreas-late', 0.04381],
    ['radiate', 0.1736],
    ['simulated', 0.3],
  ]) {
    const d = new ism.Drive(3, { sensor });
    assert.equal(d.nativeBinSizeM, binM, sensor);
    assert.ok(d.nativeRangeBins * binM >= 88 && d.nativeRangeBins * binM < 100, `${sensor}: ${d.nativeRangeBins} bins`);
    const f = d.frame(0);
    assert.equal(f.scan.length, 400 * 300, `${sensor}: resampled to the model's grid`);
    f.free();
    d.free();
  }
  const drawn = new Set();
  for (let seed = 0; seed < 12; seed++) {
    const d = new ism.Drive(seed, {});
    drawn.add(d.nativeBinSizeM);
    d.free();
  }
  assert.ok(drawn.size >= 3, `seeds 0-11 drew ${[...drawn]}`);
});

test('a sensor beyond the edge of the map updates nothing and the map goes on working', () => {
  const m = new ism.Mapper();
  // The default map spans -150 to 150 m: 400 m east, west, north, south of it is outside.
  for (const [x, y] of [
    [400, 0],
    [-400, 0],
    [0, 400],
    [0, -400],
  ]) {
    m.update(onePFrame, { x, y, yaw: 0.2 });
  }
  assert.ok(
    m.logOdds().every((l) => l === 0),
    'a sensor out of reach of the map changed it',
  );
  m.update(onePFrame, { x: 180, y: 0, yaw: 0.2 }); // 30 m east of the edge: reaches a strip
  assert.ok(
    m.logOdds().some((l) => l > 0),
    'a sensor just past the edge updated nothing',
  );
  assert.equal(m.frames, 5);
  m.free();
});

for (const [name, call, pattern] of cases) {
  test(`rejected: ${name}`, () => {
    try {
      call();
    } catch (e) {
      assert.ok(isError(e, pattern), `${name}: threw ${e && e.name}: ${e && e.message}; expected ${pattern}`);
      return;
    }
    assert.fail(`${name}: did not throw`);
  });
}

test('10,000 rejected calls of each kind leave the instance working', () => {
  for (const [name, call, pattern] of cases) {
    // Drives are costly to build: the kinds that reach one are repeated less, but still
    // beyond the ~330 that once poisoned the instance.
    const n = /new Drive/.test(name) ? 1000 : 10_000;
    for (let i = 0; i < n; i++) {
      try {
        call();
      } catch (e) {
        if (!isError(e, pattern)) assert.fail(`${name} #${i}: ${e && e.message}`);
        continue;
      }
      assert.fail(`${name} #${i}: did not throw`);
    }
  }
  stillWorks();
});

test('a 2 GiB Float32Array is refused before it is copied', () => {
  let big;
  try {
    big = new Float32Array(2 ** 29);
  } catch {
    return;
  } // this Node cannot allocate it: nothing to test
  assert.throws(() => ism.probitAnalytic(big, big), /mu has 536870912 values, expected at most 67108864/);
  assert.throws(() => ism.colorize(big, 'greys', 0, 1), /values has 536870912 values/);
  big = null;
  stillWorks();
});

test('typed arrays of another realm are read; a detached one is an error, not a dead promise', async () => {
  const { runInNewContext } = await import('node:vm');
  const foreign = runInNewContext('[new Float32Array([0.5]), new Float32Array([1])]');
  assert.ok(!(foreign[0] instanceof Float32Array), 'the vm context has its own Float32Array');
  const p = ism.probitAnalytic(foreign[0], foreign[1]);
  assert.ok(Math.abs(p[0] - 0.6044) < 1e-3, `read across realms (${p[0]})`);
  const detached = weights.slice();
  structuredClone(detached.buffer, { transfer: [detached.buffer] });
  assert.equal(detached.length, 0, 'the buffer was transferred');
  await assert.rejects(ism.Ism.create(detached, { config, backend: 'cpu' }), /weights: the Uint8Array cannot be read/);
  await assert.rejects(
    ism.Ism.create(new Proxy(weights, {}), { config, backend: 'cpu' }),
    /weights: expected a Uint8Array/,
  );
  assert.throws(() => ism.sha256Hex(detached), /bytes: the Uint8Array cannot be read/);
  stillWorks();
});

test('Ism.create: unknown options, a flipped byte, a foreign architecture, a huge grid', async () => {
  const create = (w, o) => ism.Ism.create(w, o);
  await assert.rejects(create(weights, { varaint: 'large' }), /unknown field `varaint`/);
  await assert.rejects(
    create(weights, { config: { ...config, polar: { ...config.polar, bin_size_mm: 3 } } }),
    /unknown option "config.polar.bin_size_mm"/,
  );
  await assert.rejects(create(weights, { config, variant: 'fast' }), /config or variant, not both/);
  for (const bin of [-0.3, 0, 1e9]) {
    await assert.rejects(
      create(weights, { config: { ...config, polar: { ...config.polar, bin_size_m: bin } } }),
      /bin_size_m/,
    );
  }
  await assert.rejects(
    create(weights, { config: { ...config, polar: { ...config.polar, azimuth0_rad: null } } }),
    /azimuth0_rad|invalid type/,
  );
  await assert.rejects(
    create(weights, { config: { ...config, polar: { ...config.polar, azimuths: 65536, range_bins: 65537 } } }),
    /azimuths|polar/,
  );
  await assert.rejects(
    create(weights, { config: { ...config, cartesian: { ...config.cartesian, height: 4096, width: 4096 } } }),
    /cartesian: expected at most 1048576 cells/,
  );
  const flipped = weights.slice();
  flipped[flipped.length >> 1] ^= 1;
  await assert.rejects(create(flipped, { config, sha256: shipped.sha256 }), /sha256 .*expected/);
  await assert.rejects(create(weights, { config, sha256: 'abc' }), /sha256: expected 64 hexadecimal digits/);
  await assert.rejects(create(weights, { variant: 'tiny' }), /do not fit|architecture/);
  await assert.rejects(create({}, { config }), /weights: expected a Uint8Array, got an Object/);
  const net = await create(weights, { config, sha256: shipped.sha256, backend: 'cpu' });
  assert.equal(ism.sha256Hex(weights), shipped.sha256);
  await assert.rejects(net.infer(scan, 2 ** 32 + 400, 300), /azimuths: expected an integer/);
  await assert.rejects(net.infer(scan, 400.5, 300), /azimuths: expected an integer/);
  await assert.rejects(net.infer(scan, '400', 300), /azimuths: expected a number, got a string/);
  await assert.rejects(net.infer(scan, 400, null), /rangeBins: expected a number, got null/);
  await assert.rejects(net.infer(new Float32Array(10), 400, 300), /scan has 10 values, expected 120000/);
  await assert.rejects(net.infer([1, 2], 400, 300), /got an Array/);
  await assert.rejects(net.infer(new Float32Array(120000).fill(2), 400, 300), /expected a value in \[0, 1\]/);
  for (let i = 0; i < 2000; i++) await assert.rejects(net.infer(new Float32Array(3), 400, 300));
  const out = await net.infer(scan, 400, 300);
  assert.equal(out.probability.length, 600 * 600);
  assert.throws(() => out.segment(NaN), /gammaThreshold: expected a finite number/);
  stillWorks();
});

test('Ism.free() while an inference is pending: the inference completes, the handle is dead', async () => {
  for (let i = 0; i < 3; i++) {
    const net = await ism.Ism.create(weights, { config, backend: 'cpu' });
    const pending = net.infer(scan, 400, 300);
    const frame = net.framePictures(scan, cfar);
    // wasm-bindgen's free() threw "attempted to take ownership of Rust value while it was
    // borrowed" while an async method held the object, and the model was never released.
    net.free();
    const out = await pending;
    assert.equal(out.probability.length, 600 * 600);
    assert.equal((await frame).pValues.length, 600 * 600);
    out.free();
    assert.throws(() => net.backend, /null pointer/);
  }
  stillWorks();
});
