// End-to-end test of the browser demo: serves www/ (with the pkg/ that `make pkg` builds),
// drives Debian's Chromium headless through playwright-core (no browser download) and checks
// what a visitor sees. Screenshots go to tests/e2e/artifacts/ (git-ignored).
//
// Measurements (time to first drawn map, frame rate while playing, memory over a stream) are
// printed and written to tests/e2e/artifacts/measurements.json; `E2E_FRAMES=1000` streams
// that many frames for the memory check (default 40, to keep the test command short);
// `E2E_SENSOR=radiate` (or any of the page's sensors) streams drives of that sensor.
import test from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import { launch } from './serve.mjs';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const www = path.join(root, 'www');
const artifacts = path.join(root, 'tests', 'e2e', 'artifacts');
const ism = createRequire(import.meta.url)(path.join(root, 'pkg-node', 'radar_ism.js'));
const STREAM_FRAMES = Number(process.env.E2E_FRAMES ?? 40);
const SENSOR = process.env.E2E_SENSOR ? `&sensor=${encodeURIComponent(process.env.E2E_SENSOR)}` : '';

// A signature of every canvas: a hash of its pixels and whether it holds more than one colour.
const signatures = () =>
  Object.fromEntries(
    [...document.querySelectorAll('main canvas')].map((c) => {
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      let h = 2166136261;
      let first = -1;
      let varied = false;
      for (let i = 0; i < d.length; i += 4) {
        const v = (d[i] << 16) | (d[i + 1] << 8) | d[i + 2];
        if (first < 0) first = v;
        else if (v !== first) varied = true;
        h = Math.imul(h ^ v, 16777619);
      }
      return [c.id, { hash: h >>> 0, varied }];
    }),
  );

test('the demo streams, draws every map and teaches', async (t) => {
  fs.mkdirSync(artifacts, { recursive: true });
  assert.ok(fs.existsSync(path.join(www, 'pkg', 'radar_ism.js')), 'www/pkg is missing: run `make pkg`');
  const { url, browser } = await launch(t, ['--disable-gpu']);
  const page = await browser.newPage({ viewport: { width: 1440, height: 1100 } });
  const problems = [];
  // The one warning the test itself causes (its repeated getImageData) is not the page's.
  const ours = /Canvas2D: Multiple readback operations using getImageData/;
  page.on('console', (m) => {
    if ((m.type() === 'error' || m.type() === 'warning') && !ours.test(m.text()))
      problems.push(`${m.type()}: ${m.text()}`);
  });
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  const measurements = {};

  // A bare address streams at once; this test takes the paused frame a share link asks for.
  const t0 = Date.now();
  await page.goto(`${url}#play=0${SENSOR}`);
  await page.waitForFunction(() => window.radarIsm?.last?.pValues, null, { timeout: 120_000 });
  measurements.first_map_ms = Date.now() - t0;
  assert.equal(await page.evaluate(() => window.radarIsm.playing), false);
  await page.screenshot({ path: path.join(artifacts, '1-first-frame.png'), fullPage: true });

  // No GPU here: the badge says CPU and why.
  const badge = await page.textContent('#backend');
  assert.match(badge, /^CPU/, `backend badge: ${badge}`);
  assert.match(await page.getAttribute('#backend', 'title'), /fell back to the CPU: .+/);

  // Every map is drawn and the next frame changes every one of them.
  const before = await page.evaluate(signatures);
  for (const [id, s] of Object.entries(before)) assert.ok(s.varied, `${id} is blank`);
  const frames0 = await page.evaluate(() => window.radarIsm.frames);
  await page.click('#step');
  await page.waitForFunction((n) => window.radarIsm.frames > n, frames0);
  const after = await page.evaluate(signatures);
  for (const id of Object.keys(before))
    assert.notEqual(after[id].hash, before[id].hash, `${id} did not change with the frame`);
  const iouRows = await page.$$eval('#iou tbody tr', (rows) => rows.map((r) => r.textContent));
  assert.equal(iouRows.length, 2, iouRows.join(' | '));
  assert.match(iouRows[0], /^CFAR(0\.\d{3}){3}$/);
  assert.match(iouRows[1], /^deep ISM(0\.\d{3}){3}$/);

  // The gamma slider changes the segmentation.
  const seg0 = (await page.evaluate(signatures))['c-seg'].hash;
  await page.$eval('#gamma', (el) => {
    el.value = '0.05';
    el.dispatchEvent(new Event('input'));
  });
  const seg1 = (await page.evaluate(signatures))['c-seg'].hash;
  assert.notEqual(seg1, seg0, 'moving the gamma threshold left the segmentation unchanged');
  assert.equal(await page.textContent('#gamma-value'), '0.05');
  await page.$eval('#gamma', (el) => {
    el.value = '1';
    el.dispatchEvent(new Event('input'));
  });
  assert.equal(
    (await page.evaluate(signatures))['c-seg'].hash,
    seg0,
    'the threshold back at 1 gives the first segmentation again',
  );

  // Hovering a map reads a cell.
  const box = await page.locator('#c-p').boundingBox();
  await page.mouse.move(box.x + box.width * 0.75, box.y + box.height * 0.5);
  assert.match(
    await page.textContent('#hover'),
    /range 4\d\.\d m · azimuth (89|90)\.\d° · p 0\.\d{3} · μ -?\d+\.\d\d · γ \d+\.\d\d · label \w+/,
  );

  // The teaching panel shows what the library computes.
  await page.$eval('#t-mu', (el) => {
    el.value = '0.7';
    el.dispatchEvent(new Event('input'));
  });
  await page.$eval('#t-gamma', (el) => {
    el.value = '3.5';
    el.dispatchEvent(new Event('input'));
  });
  const shown = await page.evaluate(() => ({
    a: document.getElementById('t-a').textContent,
    mc: document.getElementById('t-mc').textContent,
    q: document.getElementById('t-q').textContent,
    L: window.radarIsmTeach.L,
  }));
  assert.equal(shown.a, ism.probitAnalytic(Float32Array.of(0.7), Float32Array.of(3.5))[0].toFixed(4));
  assert.equal(shown.q, ism.probitQuadrature(0.7, 3.5).toFixed(4));
  assert.equal(shown.mc, ism.probitMonteCarlo(0.7, 3.5, shown.L, 1).toFixed(4));
  await page.locator('#teach').screenshot({ path: path.join(artifacts, '2-teaching-panel.png') });

  // Playing streams at the radar's rate or better; memory stays flat over the stream.
  await page.click('#play');
  // Warm-up: every worker has run frames and sized its heap (the page sums their memory, null
  // until each has reported), then the rate and the memory are measured over the stream.
  const warm = await page.evaluate(() => window.radarIsm.frames);
  await page.waitForFunction(
    (n) => window.radarIsm.frames >= n && window.radarIsm.last.memory.wasmBytes !== null,
    warm + 6,
    { timeout: 60_000, polling: 100 },
  );
  // The page's JS heap after a full garbage collection, through the DevTools protocol (the
  // workers' JS heaps are not reachable this way; their wasm memory is in the frames).
  const cdp = await page.context().newCDPSession(page);
  await cdp.send('Performance.enable');
  const jsHeap = async () => {
    await cdp.send('HeapProfiler.collectGarbage');
    return (await cdp.send('Performance.getMetrics')).metrics.find((m) => m.name === 'JSHeapUsedSize').value;
  };
  const heapBefore = await jsHeap();
  const start = await page.evaluate(() => ({
    frames: window.radarIsm.frames,
    t: performance.now(),
    memory: window.radarIsm.last.memory,
    workers: window.radarIsm.workers,
  }));
  await page.waitForFunction((n) => window.radarIsm.frames >= n, start.frames + STREAM_FRAMES, {
    timeout: 60_000 + STREAM_FRAMES * 2_000,
    polling: 200,
  });
  const stop = await page.evaluate(() => ({
    frames: window.radarIsm.frames,
    t: performance.now(),
    memory: window.radarIsm.last.memory,
    model: window.radarIsm.last.timings.model,
  }));
  // At 2x the page asks for 8 frames a second: what it delivers is the most it can do.
  await page.selectOption('#speed', '2');
  const fast = await page.evaluate(() => ({ frames: window.radarIsm.frames, t: performance.now() }));
  await page.waitForFunction((n) => window.radarIsm.frames >= n, fast.frames + 20, { timeout: 60_000, polling: 100 });
  const fastStop = await page.evaluate(() => ({ frames: window.radarIsm.frames, t: performance.now() }));
  measurements.max_frames_per_s = (fastStop.frames - fast.frames) / ((fastStop.t - fast.t) / 1000);
  await page.selectOption('#speed', '1');
  await page.click('#play');
  measurements.workers = start.workers;
  measurements.frames_streamed = stop.frames - start.frames;
  measurements.stream_frames_per_s = (stop.frames - start.frames) / ((stop.t - start.t) / 1000);
  measurements.model_ms_last_frame = stop.model;
  measurements.memory_before_stream = start.memory;
  measurements.memory_after_stream = stop.memory;
  measurements.page_js_heap_before_stream = heapBefore;
  measurements.page_js_heap_after_stream = await jsHeap();
  // A retained frame (six 600 x 600 RGBA images, 8.6 MB) would show; allow a few MB of noise.
  assert.ok(
    measurements.page_js_heap_after_stream <= heapBefore + 4e6,
    `page JS heap grew from ${heapBefore} to ${measurements.page_js_heap_after_stream} bytes over ${measurements.frames_streamed} frames`,
  );
  // wasm memory never shrinks, so a leak of even one map per frame shows as growth here.
  assert.ok(
    stop.memory.wasmBytes <= start.memory.wasmBytes * 1.1,
    `wasm memory grew from ${start.memory.wasmBytes} to ${stop.memory.wasmBytes} bytes over ${measurements.frames_streamed} frames`,
  );
  await page.screenshot({ path: path.join(artifacts, '3-after-stream.png'), fullPage: true });

  // The map of the drive grew over the stream, one update per frame shown; a new drive starts
  // a new map, and so does the switch to the CFAR beam ISM.
  const grown = await page.evaluate(() => ({ ...window.radarIsm.map, frames_shown: window.radarIsm.frames }));
  // By default it fuses the index's model for maps, run beside the model shown on every
  // `mapModelEvery`-th frame of the drive.
  const index = JSON.parse(fs.readFileSync(path.join(www, 'models', 'index.json'), 'utf8'));
  const every = await page.evaluate(() => window.radarIsm.mapModelEvery);
  assert.equal(grown.source, 'maps');
  assert.ok(
    grown.frames >= Math.floor(STREAM_FRAMES / every) && grown.frames <= grown.frames_shown / every + 1,
    `map after the stream, fused every ${every} frames: ${JSON.stringify(grown)}`,
  );
  assert.ok(grown.known > 50_000, `map after the stream: ${JSON.stringify(grown)}`);
  assert.match(await page.textContent('#map-stats'), new RegExp(`frames fused from ${index.maps} `));
  await page.locator('#mapping').screenshot({ path: path.join(artifacts, '3b-map-of-the-drive.png') });
  // The map saved as ROS users load it: the map_server pair and the OccupancyGrid message.
  const downloads = [];
  page.on('download', (d) => downloads.push(d));
  await page.click('#map-ros');
  const waitFor = async (n) => {
    for (let i = 0; i < 100 && downloads.length < n; i++) await new Promise((r) => setTimeout(r, 50));
  };
  await waitFor(2);
  const read = async (d) => {
    const p = await d.path();
    return fs.readFileSync(p);
  };
  const byName = Object.fromEntries(
    await Promise.all(downloads.map(async (d) => [d.suggestedFilename(), await read(d)])),
  );
  assert.ok(byName['map.pgm'] && byName['map.yaml'], `downloads: ${Object.keys(byName)}`);
  assert.equal(byName['map.pgm'].subarray(0, 2).toString(), 'P5');
  const yaml = byName['map.yaml'].toString();
  assert.match(yaml, /image: map\.pgm/);
  assert.match(yaml, /resolution: 0\.3/);
  assert.match(yaml, /occupied_thresh: 0\.65/);
  await page.click('#map-grid');
  await waitFor(3);
  const grid = JSON.parse((await read(downloads[2])).toString());
  assert.equal(downloads[2].suggestedFilename(), 'occupancy_grid.json');
  assert.equal(grid.info.width, 1200);
  assert.equal(grid.data.length, 1200 * 1200);
  assert.ok(grid.data.some((v) => v === -1) && grid.data.some((v) => v >= 0), 'known and unknown cells');
  const mapHash = async () =>
    page.evaluate(() => {
      const c = document.getElementById('c-map');
      const d = c.getContext('2d').getImageData(0, 0, c.width, c.height).data;
      let h = 2166136261;
      for (let i = 0; i < d.length; i += 16) h = Math.imul(h ^ d[i], 16777619);
      return h >>> 0;
    });
  const grownHash = await mapHash();
  // The reset button empties the map at once (the click handler runs before any next frame).
  const afterReset = await page.evaluate(() => {
    document.getElementById('map-reset').click();
    return { ...window.radarIsm.map };
  });
  assert.equal(afterReset.frames, 0, `after reset: ${JSON.stringify(afterReset)}`);
  assert.equal(afterReset.known, 0);
  const seedFrames = await page.evaluate(() => window.radarIsm.frames);
  await page.$eval('#seed', (el) => {
    el.value = '8';
    el.dispatchEvent(new Event('change'));
  });
  await page.waitForFunction((n) => window.radarIsm.frames > n, seedFrames);
  const fresh = await page.evaluate(() => window.radarIsm.map);
  assert.equal(fresh.frames, 1, `a new drive starts a new map: ${JSON.stringify(fresh)}`);
  assert.ok(fresh.known < grown.known);
  assert.notEqual(await mapHash(), grownHash);
  // Picking the sensor the drive imitates renders it at that sensor's bins.
  const sensorFrames = await page.evaluate(() => window.radarIsm.frames);
  await page.selectOption('#sensor', 'radiate');
  await page.waitForFunction(
    (n) => window.radarIsm.frames > n && window.radarIsm.last.native && window.radarIsm.last.native.binM === 0.1736,
    sensorFrames,
    { timeout: 30_000 },
  );
  assert.match(await page.textContent('#sensor-info'), /^\d+ bins of 0\.1736 m$/);
  await page.selectOption('#sensor', '');
  await page.selectOption('#map-source', 'cfar');
  assert.equal(await page.evaluate(() => window.radarIsm.map.frames), 0);
  const cfarFrames = await page.evaluate(() => window.radarIsm.frames);
  await page.click('#step');
  await page.waitForFunction((n) => window.radarIsm.frames > n && window.radarIsm.map.frames === 1, cfarFrames);
  await page.selectOption('#map-source', 'deep');

  // Dropping a Navtech PNG made by the simulator runs CFAR and the model on it.
  const png = new ism.Drive(3, {}).frame(5).navtechPng();
  const dataTransfer = await page.evaluateHandle(
    (bytes) => {
      const dt = new DataTransfer();
      dt.items.add(new File([new Uint8Array(bytes)], 'dropped-scan.png', { type: 'image/png' }));
      return dt;
    },
    [...png],
  );
  const dropFrames = await page.evaluate(() => window.radarIsm.frames);
  await page.dispatchEvent('#drop', 'drop', { dataTransfer });
  await page.waitForFunction(
    (n) => window.radarIsm.frames > n && window.radarIsm.last.name === 'dropped-scan.png',
    dropFrames,
    { timeout: 30_000 },
  );
  const dropped = await page.evaluate(signatures);
  for (const id of ['c-polar', 'c-cart', 'c-p', 'c-gamma', 'c-seg', 'c-cfar'])
    assert.ok(dropped[id].varied, `${id} blank after the drop`);
  assert.match(await page.textContent('#iou tbody'), /dropped-scan\.png: no labels/);
  await page.screenshot({ path: path.join(artifacts, '4-dropped-png.png'), fullPage: true });

  // The real Oxford scans are a ready choice, their licence shown beside them.
  assert.match(await page.textContent('#real-licence'), /CC BY-NC-SA 4\.0/);
  assert.equal(await page.locator('#real-scan option').count(), 12);
  const realFrames = await page.evaluate(() => window.radarIsm.frames);
  await page.selectOption('#real-scan', { index: 1 });
  await page.waitForFunction(
    (n) => window.radarIsm.frames > n && /^Oxford \d+\.png$/.test(window.radarIsm.last.name),
    realFrames,
    { timeout: 30_000 },
  );
  const real = await page.evaluate(signatures);
  for (const id of ['c-polar', 'c-cart', 'c-p', 'c-gamma', 'c-seg', 'c-cfar'])
    assert.ok(real[id].varied, `${id} blank on a real scan`);
  await page.screenshot({ path: path.join(artifacts, '5-real-scan.png'), fullPage: true });

  // The Oxford sample as a drive: its 11 scans fused with their radar odometry.
  await page.click('#real-drive');
  await page.waitForFunction(() => window.radarIsm.map.frames === 11, null, { timeout: 120_000, polling: 200 });
  assert.ok((await page.evaluate(() => window.radarIsm.map.known)) > 50_000);
  await page.locator('#mapping').screenshot({ path: path.join(artifacts, '6-oxford-drive-map.png') });

  fs.writeFileSync(path.join(artifacts, 'measurements.json'), JSON.stringify(measurements, null, 2));
  console.log('demo measurements:', JSON.stringify(measurements));
  assert.deepEqual(problems, [], `console errors or warnings:\n${problems.join('\n')}`);
});

test('with a WebGPU adapter the demo loads the WebGPU build and draws on it', async (t) => {
  assert.ok(fs.existsSync(path.join(www, 'pkg-webgpu', 'radar_ism.js')), 'www/pkg-webgpu is missing: run `make pkg`');
  // SwiftShader's software WebGPU adapter, as in the wasm browser tests.
  const { url, browser } = await launch(t, ['--enable-unsafe-webgpu']);
  const page = await browser.newPage({ viewport: { width: 1440, height: 1100 } });
  const problems = [];
  page.on('pageerror', (e) => problems.push(`page error: ${e.message}`));
  page.on('console', (m) => {
    if (m.type() === 'error') problems.push(`error: ${m.text()}`);
  });
  const t0 = Date.now();
  await page.goto(url);
  await page.waitForFunction(() => window.radarIsm?.last?.pValues, null, { timeout: 240_000 });
  const firstMapMs = Date.now() - t0;
  assert.equal(await page.textContent('#backend'), 'WebGPU');
  const s = await page.evaluate(signatures);
  for (const id of ['c-p', 'c-gamma', 'c-seg']) assert.ok(s[id].varied, `${id} is blank on WebGPU`);
  await page.screenshot({ path: path.join(artifacts, '5-webgpu.png'), fullPage: true });
  const model = await page.evaluate(() => window.radarIsm.last.timings.model);
  console.log('webgpu (SwiftShader) measurements:', JSON.stringify({ first_map_ms: firstMapMs, model_ms: model }));
  assert.deepEqual(problems, []);
});
