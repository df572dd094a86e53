// The demo against hostile input (issue 16), in headless Chromium: a dropped file whose name is
// HTML runs no script and shows as text; a corrupt PNG and a bad share link are said on the
// page, which stays usable; a corrupt model in the Cache API is dropped and fetched anew; and
// 10,000 rejected calls of the JS API in the page leave its wasm instance working.
import test from 'node:test';
import assert from 'node:assert/strict';
import fs from 'node:fs';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath } from 'node:url';
import { launch } from './serve.mjs';

const root = path.join(path.dirname(fileURLToPath(import.meta.url)), '..', '..');
const ism = createRequire(import.meta.url)(path.join(root, 'pkg-node', 'radar_ism.js'));
const index = JSON.parse(fs.readFileSync(path.join(root, 'www', 'models', 'index.json'), 'utf8'));
const shipped = index.variants.find((v) => v.name === index.default);

async function open(t) {
  const { url, browser } = await launch(t, ['--disable-gpu']);
  const page = await browser.newPage({ viewport: { width: 1440, height: 1100 } });
  const errors = [];
  page.on('pageerror', (e) => errors.push(e.message));
  page.on('dialog', (d) => {
    errors.push(`a dialog opened: ${d.message()}`);
    d.dismiss();
  });
  return { url, page, errors };
}

const mapDrawn = () => window.radarIsm?.last?.pValues;

async function drop(page, bytes, name) {
  const dataTransfer = await page.evaluateHandle(
    ([b, n]) => {
      const dt = new DataTransfer();
      dt.items.add(new File([new Uint8Array(b)], n, { type: 'image/png' }));
      return dt;
    },
    [[...bytes], name],
  );
  await page.dispatchEvent('#drop', 'drop', { dataTransfer });
}

test('a hostile file name is text, a corrupt PNG is said, and the page goes on', async (t) => {
  const { url, page, errors } = await open(t);
  await page.goto(url);
  await page.waitForFunction(mapDrawn, null, { timeout: 120_000 });
  const name = '<img src=x onerror="window.__pwned=1">.png';
  const frames = await page.evaluate(() => window.radarIsm.frames);
  await drop(page, new ism.Drive(3, {}).frame(5).navtechPng(), name);
  await page.waitForFunction(
    ([n, f]) => window.radarIsm.frames > f && window.radarIsm.last.name === n,
    [name, frames],
    { timeout: 30_000 },
  );
  assert.equal(await page.evaluate(() => window.__pwned), undefined, 'the file name ran as HTML');
  assert.equal(await page.locator('#iou img').count(), 0);
  assert.ok((await page.textContent('#iou tbody')).includes(name), 'the name is shown as text');

  const junk = Buffer.concat([Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]), Buffer.alloc(64, 7)]);
  await drop(page, junk, 'corrupt.png');
  await page.waitForFunction(() => window.radarIsm.notices.length > 0, null, { timeout: 30_000 });
  assert.ok(await page.isVisible('#notices'), 'the error is on screen');
  assert.match(await page.textContent('#notices'), /PNG|png/);
  const after = await page.evaluate(() => window.radarIsm.frames);
  await page.click('#step');
  await page.waitForFunction((n) => window.radarIsm.frames > n, after, { timeout: 30_000 });
  assert.deepEqual(errors, []);
});

test('a bad share link and an unknown model are said, and the default model draws', async (t) => {
  const { url, page, errors } = await open(t);
  await page.goto(`${url}#model=bogus&frame=abc&seed=-4&gamma=NaN&speed=9`);
  await page.waitForFunction(mapDrawn, null, { timeout: 120_000 });
  const said = await page.textContent('#notices');
  for (const needle of ['frame="abc"', 'seed="-4"', 'gamma="NaN"', 'speed="9"', 'no model "bogus"'])
    assert.ok(said.includes(needle), `${needle} not said in: ${said}`);
  assert.equal(await page.textContent('#backend'), 'CPU');
  assert.equal(await page.inputValue('#model'), index.default);
  assert.deepEqual(errors, []);
});

test('a corrupt model in the cache is dropped and fetched anew', async (t) => {
  const { url, page, errors } = await open(t);
  await page.goto(`${url}favicon.svg`);
  const key = `models/${shipped.weights}?sha256=${shipped.sha256}`;
  // What an error page served with status 200, or a truncated download, would have left.
  await page.evaluate(async (k) => {
    const c = await caches.open('radar-ism-models-v2');
    await c.put(new URL(k, location.href).href, new Response('<html>502 Bad Gateway</html>'));
  }, key);
  await page.goto(url);
  await page.waitForFunction(mapDrawn, null, { timeout: 120_000 });
  assert.notEqual(await page.textContent('#backend'), 'no model');
  const cached = await page.evaluate(async (k) => {
    const r = await (await caches.open('radar-ism-models-v2')).match(new URL(k, location.href).href);
    return r ? (await r.arrayBuffer()).byteLength : -1;
  }, key);
  assert.equal(
    cached,
    fs.statSync(path.join(root, 'www', 'models', shipped.weights)).size,
    'the good weights replaced the bad entry',
  );
  assert.deepEqual(errors, []);
});

test('10,000 rejected calls of the JS API in the page leave the instance working', async (t) => {
  const { url, page, errors } = await open(t);
  await page.goto(`${url}favicon.svg`);
  const result = await page.evaluate(async () => {
    const m = await import('./pkg/radar_ism.js');
    await m.default();
    const scan = new Float32Array(400 * 300).fill(0.2);
    const kinds = {
      cfarTrain: () => m.cfarPolar(scan, 400, 300, 1, 2 ** 31, 1e-3),
      detectTrain: () => m.detect(scan, { method: 'cfar-1d-polar', guard: 2, train: 2 ** 31, pfa: 1e-3 }),
      colorizeNumber: () => m.colorize(scan, 5, 0, 1),
      probitObjects: () => m.probitAnalytic({}, {}),
      legendNaN: () => m.colormapLegend('inferno', NaN, 2, 5),
      driveGetter: () =>
        new m.Drive(1, {
          get speckle() {
            throw new Error('boom');
          },
        }),
      driveUnknown: () => new m.Drive(1, { speckel: false }),
    };
    const bad = [];
    for (const [k, call] of Object.entries(kinds)) {
      for (let i = 0; i < 10_000; i++) {
        try {
          call();
          bad.push(`${k}: no error`);
          break;
        } catch (e) {
          if (!(e instanceof Error) || /unreachable|out of bounds/.test(e.message)) {
            bad.push(`${k} #${i}: ${e}`);
            break;
          }
        }
      }
    }
    const p = m.probitAnalytic(Float32Array.of(0.5), Float32Array.of(1))[0];
    const hits = m.detect(scan, { method: 'cfar-1d-polar', guard: 2, train: 16, pfa: 1e-3 }).length;
    return { bad, p, hits };
  });
  assert.deepEqual(result.bad, []);
  assert.ok(Math.abs(result.p - 0.6044) < 1e-3);
  assert.equal(result.hits, 600 * 600);
  assert.deepEqual(errors, []);
});
