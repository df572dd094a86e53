// Inference worker: owns the wasm module, the simulated drive, the detector and the model, so
// the page never stutters. Messages in: {type: 'init'|'drive'|'frame'|'model'|'mapModel'|'png'};
// out: {status}, {frame}, {error}.
//
// Two builds of the same crate: pkg/ (CPU only, ~10x smaller) and pkg-webgpu/ (with burn-wgpu).
// The worker downloads the WebGPU build only where a WebGPU adapter exists, so most visitors
// without one pay for the small build.
let ism = null; // the loaded build's exports
let grids = null; // the model's grids, asked of the library once
let cpuOnlyReason = null; // why the CPU build was chosen, if it was

// A module whose one function uses a SIMD128 instruction (i8x16.splat, then
// i8x16.popcnt): both builds are compiled for SIMD128 (the model's convolution kernel is
// written for it), so an engine without it (before Chrome 91, Firefox 89, Safari 16.4) is told
// so instead of failing with a compile error.
const SIMD_PROBE = new Uint8Array([
  0, 97, 115, 109, 1, 0, 0, 0, 1, 5, 1, 96, 0, 1, 123, 3, 2, 1, 0, 10, 10, 1, 8, 0, 65, 0, 253, 15, 253, 98, 11,
]);

async function loadBuild() {
  if (!WebAssembly.validate(SIMD_PROBE)) {
    throw new Error(
      'this browser runs WebAssembly without SIMD128, which radar-ism needs (Chrome 91+, Firefox 89+, Safari 16.4+)',
    );
  }
  let reason = null;
  if (!('gpu' in navigator) || !navigator.gpu) reason = 'navigator.gpu is missing (no WebGPU in this browser)';
  else {
    try {
      if (!(await navigator.gpu.requestAdapter())) reason = 'no WebGPU adapter found';
    } catch (e) {
      reason = `WebGPU adapter request failed: ${e}`;
    }
  }
  if (!reason) {
    try {
      const mod = await import('./pkg-webgpu/radar_ism.js');
      const exports = await mod.default();
      ism = mod;
      return exports;
    } catch (e) {
      reason = `the WebGPU build did not load: ${e}`;
    }
  }
  const mod = await import('./pkg/radar_ism.js');
  const exports = await mod.default();
  ism = mod;
  cpuOnlyReason = reason;
  return exports;
}

let drive = null;
let model = null;
let baselines = null;
let beamModel = null; // the CFAR beam ISM's p_occ / p_free, as map-eval tuned them
let modelInfo = null;
// The index's model for maps (its `maps` variant, `radar-ism map`'s default), run beside the
// shown one while the map panel fuses it, on the drive's frames whose index is a multiple of
// `mapModelEvery` (the page's rule) and on every real scan; null while it is not asked for,
// or when it is the shown model (whose maps every frame carries already).
let mapModel = null;
let mapModelInfo = null;
let wantMapModel = false;
let mapModelEvery = 1;
let wasm = null; // the module's exports, for its memory size

// Weights are cached by content: the key carries the digest that `models/index.json` gives
// for them, so changed weights are a new key (returning visitors fetch them anew), and bytes
// are checked against that digest before they are cached or used. A bad entry (a truncated
// download, an error page served with status 200, stale bytes) is dropped and fetched again.
const MODEL_CACHE = 'radar-ism-models-v2';

async function download(url, onProgress) {
  const res = await fetch(url, { cache: 'no-cache' });
  if (!res.ok) throw new Error(`${url}: HTTP ${res.status}`);
  const total = Number(res.headers.get('content-length')) || 0;
  const reader = res.body.getReader();
  const chunks = [];
  let got = 0;
  for (;;) {
    const { done, value } = await reader.read();
    if (done) break;
    chunks.push(value);
    got += value.length;
    onProgress(total ? got / total : 0.5);
  }
  const bytes = new Uint8Array(got);
  let o = 0;
  for (const c of chunks) {
    bytes.set(c, o);
    o += c.length;
  }
  return bytes;
}

async function verifiedWeights(url, sha256, onProgress) {
  if (!/^[0-9a-f]{64}$/.test(sha256 ?? '')) throw new Error(`models/index.json gives no valid sha256 for ${url}`);
  const key = `${url}?sha256=${sha256}`;
  let cache = null;
  try {
    cache = 'caches' in self ? await caches.open(MODEL_CACHE) : null;
  } catch {
    cache = null;
  }
  if (cache) {
    const hit = await cache.match(key);
    if (hit) {
      const bytes = new Uint8Array(await hit.arrayBuffer());
      if (ism.sha256Hex(bytes) === sha256) return bytes;
      await cache.delete(key);
    }
  }
  const bytes = await download(url, onProgress);
  const got = ism.sha256Hex(bytes);
  if (got !== sha256)
    throw new Error(
      `${url}: the download (${bytes.length} bytes, sha256 ${got.slice(0, 12)}…) is not the file models/index.json names (sha256 ${sha256.slice(0, 12)}…)`,
    );
  if (cache) {
    try {
      for (const k of await cache.keys())
        if (k.url.split('?')[0] === new URL(url, self.location.href).href) await cache.delete(k);
      await cache.put(key, new Response(bytes.slice()));
    } catch {
      /* a full or unavailable cache only costs a download next time */
    }
  }
  return bytes;
}

async function fetchJson(url) {
  const res = await fetch(url, { cache: 'no-cache' });
  if (!res.ok) throw new Error(`${url}: HTTP ${res.status}`);
  try {
    return await res.json();
  } catch (e) {
    throw new Error(`${url} is not JSON (${e.message})`);
  }
}

// Loads the model `name` (the index's default when none is asked for), found by the library's
// lookup (`modelInIndex`, the native CLI's rule: NAME, deep-ism or deep-ism:NAME). A name the
// index does not have is an error the page shows, with the default model loaded instead.
async function loadModel(name) {
  model = null;
  const res = await fetch('models/index.json', { cache: 'no-cache' });
  if (!res.ok) throw new Error(`models/index.json: HTTP ${res.status}`);
  const text = await res.text();
  let v;
  let warning = null;
  try {
    v = ism.modelInIndex(text, name || undefined);
  } catch (e) {
    if (!name) throw new Error(`models/index.json: ${e.message}`);
    v = ism.modelInIndex(text);
    warning = `there is no model "${name}" (models: ${v.names.join(', ')}); showing ${v.name}`;
  }
  const config = await fetchJson(`models/${v.config}`);
  const weights = await verifiedWeights(`models/${v.weights}`, v.sha256, (f) =>
    postMessage({ status: 'progress', what: `weights ${v.name}`, fraction: f }),
  );
  model = await ism.Ism.create(weights, { backend: cpuOnlyReason ? 'cpu' : 'auto', config, sha256: v.sha256 });
  modelInfo = {
    name: v.name,
    backend: model.backend,
    fallbackReason: cpuOnlyReason ?? model.fallbackReason ?? null,
    variants: v.names,
    omega: v.omega,
    mapFusion: v.mapFusion ?? null,
    warning,
  };
  return modelInfo;
}

// Loads the index's model for maps unless the shown model is it; tells the page its name and
// fusion (`map_fusion`), which the map panel fuses it with.
async function loadMapModel() {
  // Loaded once per shown model (the panel may switch back and forth).
  if (mapModelInfo && mapModelInfo.besideModel === modelInfo?.name) return mapModelInfo;
  // Dropped, not freed: a frame may still be inferring with it (as `loadModel` does).
  mapModel = null;
  mapModelInfo = null;
  const res = await fetch('models/index.json', { cache: 'no-cache' });
  if (!res.ok) throw new Error(`models/index.json: HTTP ${res.status}`);
  const v = ism.modelInIndex(await res.text(), undefined, true);
  if (modelInfo && v.name !== modelInfo.name) {
    const config = await fetchJson(`models/${v.config}`);
    const weights = await verifiedWeights(`models/${v.weights}`, v.sha256, (f) =>
      postMessage({ status: 'progress', what: `weights ${v.name}`, fraction: f }),
    );
    mapModel = await ism.Ism.create(weights, { backend: cpuOnlyReason ? 'cpu' : 'auto', config, sha256: v.sha256 });
  }
  mapModelInfo = { name: v.name, mapFusion: v.mapFusion ?? null, besideModel: modelInfo?.name };
  return mapModelInfo;
}

async function announceMapModel() {
  try {
    postMessage({ status: 'mapModel', info: await loadMapModel() });
  } catch (err) {
    mapModel = null;
    postMessage({ status: 'mapModel', info: null, reason: String(err && err.message ? err.message : err) });
  }
}

// The map model's p, mu and gamma of `scan`, for the map panel; null where the shown model's
// maps serve (it is the model for maps), the panel does not ask for them or `due` is false.
async function mapModelMaps(scan, due) {
  if (!due || !wantMapModel || !mapModel) return null;
  const m = await mapModel.infer(scan, grids.azimuths, grids.rangeBins);
  try {
    return { probability: m.probability, mu: m.mu, gamma: m.gamma };
  } finally {
    m.free();
  }
}

function rgba(bytes) {
  return new Uint8ClampedArray(bytes.buffer, bytes.byteOffset, bytes.length);
}

async function run(scan, labels, observability, truth, t0, mapModelDue) {
  // The grids come from the library (the one place that knows them); so does every rule the
  // pictures follow (colour maps, the radar's reach masked in the map images).
  if (!grids) {
    const m = ism.modelGrids();
    grids = {
      azimuths: m.azimuths,
      rangeBins: m.rangeBins,
      rangeBinM: m.rangeBinM,
      maxRangeM: m.maxRangeM,
      width: m.width,
      height: m.height,
      cellSizeM: m.cellSizeM,
    };
    m.free();
  }
  const g = grids;
  // One call draws the whole frame: the scan crosses into the module once.
  const pictures = model
    ? await model.framePictures(scan, baselines, beamModel, labels, observability, truth)
    : ism.framePictures(scan, baselines, beamModel, labels, observability, truth);
  if (model && model.backend !== modelInfo.backend) {
    // The library moved the model to the CPU itself (WebGPU failed on this frame, which it
    // redid on the CPU): show it on the badge.
    modelInfo = { ...modelInfo, backend: model.backend, fallbackReason: model.fallbackReason };
    postMessage({ status: 'model', info: modelInfo });
  }
  const out = {
    timings: pictures.timings,
    size: {
      polar: [g.rangeBins, g.azimuths],
      map: [g.width, g.height],
      cellSizeM: g.cellSizeM,
      maxRangeM: g.maxRangeM,
    },
  };
  const transfer = [];
  const images = ['polar', 'cart', 'labels', 'cfar', 'p', 'gamma'];
  for (const k of images)
    if (pictures[k]) {
      out[k] = rgba(pictures[k]);
      transfer.push(pictures[k].buffer);
    }
  for (const k of ['beamP', 'pValues', 'gammaValues', 'muValues', 'labelValues', 'obsValues']) {
    if (pictures[k]) {
      out[k] = pictures[k];
      transfer.push(pictures[k].buffer);
    }
  }
  const forMap = await mapModelMaps(scan, mapModelDue);
  if (forMap) {
    out.mapModel = forMap;
    transfer.push(forMap.probability.buffer, forMap.mu.buffer, forMap.gamma.buffer);
  }
  if (pictures.iouCfar) out.iouCfar = Array.from(pictures.iouCfar);
  if (pictures.iouModel) out.iouModel = Array.from(pictures.iouModel);
  out.timings.total = performance.now() - t0;
  // Memory, so that a long stream can be checked for growth (the end-to-end test does).
  out.memory = {
    wasmBytes: wasm ? wasm.memory.buffer.byteLength : null,
    jsHeapBytes: performance.memory ? performance.memory.usedJSHeapSize : null,
  };
  return [out, transfer];
}

self.onmessage = async (e) => {
  const m = e.data;
  try {
    if (m.type === 'init') {
      wasm = await loadBuild();
      baselines = m.baselines;
      beamModel = m.beamModel ?? null;
      postMessage({ status: 'ready' });
      try {
        postMessage({ status: 'model', info: await loadModel(m.model) });
      } catch (err) {
        postMessage({ status: 'model', info: null, reason: String(err && err.message ? err.message : err) });
      }
      wantMapModel = Boolean(m.mapModel);
      mapModelEvery = Math.max(1, m.mapModelEvery | 0);
      if (wantMapModel) await announceMapModel();
    } else if (m.type === 'drive') {
      if (drive) drive.free();
      drive = new ism.Drive(m.seed >>> 0, { ...m.artefacts, ...(m.sensor ? { sensor: m.sensor } : {}) });
    } else if (m.type === 'model') {
      try {
        postMessage({ status: 'model', info: await loadModel(m.name) });
      } catch (err) {
        postMessage({ status: 'model', info: null, reason: String(err && err.message ? err.message : err) });
      }
      if (wantMapModel) await announceMapModel();
    } else if (m.type === 'mapModel') {
      wantMapModel = Boolean(m.enabled);
      mapModelEvery = Math.max(1, m.every | 0);
      if (wantMapModel) await announceMapModel();
    } else if (m.type === 'frame') {
      const t0 = performance.now();
      const f = drive.frame(m.index);
      const due = m.index % mapModelEvery === 0;
      const [out, transfer] = await run(f.scan, f.labels, f.observability, f.truth, t0, due);
      out.pose = Array.from(f.pose);
      out.native = { bins: drive.nativeRangeBins, binM: drive.nativeBinSizeM };
      f.free();
      out.index = m.index;
      out.seek = m.seek;
      postMessage({ frame: out }, transfer);
    } else if (m.type === 'png') {
      const t0 = performance.now();
      const scan = ism.decodeNavtechPng(new Uint8Array(m.bytes), 0);
      const [out, transfer] = await run(scan, null, null, null, t0, true);
      out.index = -1;
      out.seek = m.seek;
      out.name = m.name;
      if (m.pose) {
        out.pose = m.pose;
        out.driveIndex = m.driveIndex;
      }
      postMessage({ frame: out }, transfer);
    }
  } catch (err) {
    postMessage({ error: String(err && err.message ? err.message : err) });
  }
};
