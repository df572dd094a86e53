// The page: controls, canvases, hover read-out, share links and the teaching panel. Inference
// runs in worker.js.
import init, * as ism from './pkg/radar_ism.js';

const $ = (id) => document.getElementById(id);
const params = new URLSearchParams(location.hash.slice(1));
// Share-link parameters are checked, not trusted: a value out of its range is replaced by the
// default and said so on the page (a NaN frame once froze the stream).
const linkProblems = [];
function intParam(key, fallback, min, max) {
  const raw = params.get(key);
  if (raw === null) return fallback;
  const v = Number(raw);
  if (raw.trim() !== '' && Number.isInteger(v) && v >= min && v <= max) return v;
  linkProblems.push(`${key}=${JSON.stringify(raw)} is not an integer in [${min}, ${max}]`);
  return fallback;
}
function choiceParam(key, fallback, choices) {
  const raw = params.get(key);
  if (raw === null) return fallback;
  const v = Number(raw);
  if (choices.includes(v)) return v;
  linkProblems.push(`${key}=${JSON.stringify(raw)} is not one of ${choices.join(', ')}`);
  return fallback;
}
const SENSORS = ['', 'oxford', 'boreas-early', 'boreas-late', 'radiate', 'simulated'];
function sensorParam() {
  const raw = params.get('sensor');
  if (raw === null || SENSORS.includes(raw)) return raw || '';
  linkProblems.push(`sensor=${JSON.stringify(raw)} is not one of ${SENSORS.filter(Boolean).join(', ')}`);
  return '';
}
function gammaParam() {
  const raw = params.get('gamma');
  if (raw === null) return 1;
  const v = Number(raw);
  if (raw.trim() !== '' && Number.isFinite(v) && v >= 0.05 && v <= 3) return v;
  linkProblems.push(`gamma=${JSON.stringify(raw)} is not a number in [0.05, 3]`);
  return 1;
}
const state = {
  // A first-time visitor sees the stream at once; a share link of a paused frame says play=0.
  seed: intParam('seed', 7, 0, 4294967295),
  frame: intParam('frame', 0, 0, 99999),
  playing: params.get('play') !== '0',
  speed: choiceParam('speed', 1, [0.5, 1, 2]),
  gamma: gammaParam(),
  model: params.get('model') || null,
  sensor: sensorParam(),
  artefacts: Object.fromEntries(
    ['speckle', 'saturation', 'phaseNoise', 'ghosts', 'secondReturns'].map((k) => [k, params.get(k) !== '0']),
  ),
  busy: false,
  last: null,
  frames: 0,
  started: performance.now(),
  notices: [],
  map: { frames: 0, known: 0, source: 'maps' },
};
window.radarIsm = state; // for the end-to-end test and the curious

// Problems the user must see (a model that did not load, a scan that did not decode, a bad
// share link): a visible line each, always as text (never HTML: a file name is user input).
function notice(text) {
  state.notices.push(text);
  const li = document.createElement('li');
  li.textContent = text;
  const list = $('notices');
  list.append(li);
  while (list.children.length > 5) list.firstElementChild.remove();
  list.hidden = false;
}

function progress(fraction, text) {
  $('bar').style.width = `${Math.round(fraction * 100)}%`;
  $('progress-text').textContent = text;
  $('progress').style.display = fraction >= 1 ? 'none' : 'block';
}

function draw(id, rgba, w, h) {
  const c = $(id);
  if (c.width !== w) c.width = w;
  if (c.height !== h) c.height = h;
  c.getContext('2d').putImageData(new ImageData(rgba, w, h), 0, 0);
}

// The colour of cells with nothing to show (the panel's), for the "no labels" panel.
const PANEL = 'rgb(27,30,35)';

// The segmentation rule and the radar's reach are the library's (segmentationImage): the page
// only says which threshold.
function redrawSegmentation() {
  const f = state.last;
  if (f && f.pValues) {
    const [w, h] = f.size.map;
    draw('c-seg', new Uint8ClampedArray(ism.segmentationImage(f.pValues, f.gammaValues, state.gamma).buffer), w, h);
  }
}

function showFrame(f) {
  state.last = f;
  // The box and share links name the frame on screen, not the one a worker is computing.
  if (f.index >= 0) $('frame').value = f.index;
  // Which bins the simulated radar rendered at (the sensor drawn for this drive, or picked).
  $('sensor-info').textContent = f.native ? `${f.native.bins} bins of ${f.native.binM} m` : '';
  const [pw, ph] = f.size.polar;
  const [w, h] = f.size.map;
  draw('c-polar', f.polar, pw, ph);
  draw('c-cart', f.cart, w, h);
  if (f.labels) draw('c-labels', f.labels, w, h);
  else {
    // A dropped real scan has no lidar: say so instead of leaving the last frame's labels.
    const g = $('c-labels').getContext('2d');
    g.fillStyle = PANEL;
    g.fillRect(0, 0, w, h);
    g.fillStyle = '#8a8f98';
    g.font = '28px system-ui, sans-serif';
    g.textAlign = 'center';
    g.fillText('no lidar labels for this scan', w / 2, h / 2);
  }
  draw('c-cfar', f.cfar, w, h);
  if (f.p) {
    draw('c-p', f.p, w, h);
    draw('c-gamma', f.gamma, w, h);
    redrawSegmentation();
  }
  if (f.pose) fuseIntoMap(f);
  const body = $('iou').tBodies[0];
  body.replaceChildren();
  const row = (cells, span) => {
    const tr = body.insertRow();
    for (const c of cells) {
      const td = tr.insertCell();
      td.textContent = c;
      if (span) td.colSpan = span;
    }
  };
  const fmt = (v) => (v === undefined ? '–' : v.toFixed(3));
  if (f.iouCfar) row(['CFAR', ...f.iouCfar.slice(0, 3).map(fmt)]);
  if (f.iouModel) row(['deep ISM', ...f.iouModel.slice(0, 3).map(fmt)]);
  if (!f.iouCfar) row([`${f.name ?? 'dropped scan'}: no labels`], 4);
  state.frames += 1;
  // Rate over the last frames only, so pauses and drops do not dilute it.
  const now = performance.now();
  state.recent = [...(state.recent ?? []), now].slice(-9);
  const fps = state.recent.length > 1 ? (state.recent.length - 1) / ((now - state.recent[0]) / 1000) : 0;
  $('timing').textContent =
    `frame ${f.index >= 0 ? f.index : '–'} · model ${f.timings.model ? f.timings.model.toFixed(0) + ' ms' : 'n/a'} · CFAR ${f.timings.cfar.toFixed(0)} ms · ${fps.toFixed(1)} frames/s`;
}

// ---- The map of the drive: the library's Mapper (the binary Bayes filter, as natively) on
// this thread, fed every simulated frame in the order shown. 1200 x 1200 cells round the car (a
// rolling window: `Mapper.recentre`); dropped scans have no pose and are not fused.
const MAP_SIDE = 1200;
let mapper = null;
let modelMapFusion = null; // the shown model's `map_fusion` from index.json (worker.js)
let shownModel = null; // the shown model's name
// The index's model for maps (`maps` in index.json, what `radar-ism map` fuses by default):
// its name and `map_fusion` (worker.js runs it beside the shown model while the panel asks).
let mapModel = null;
let mapOrigin = null;
let mapTrail = [];
let mapLastIndex = -1;
function resetMap() {
  if (mapper) mapper.free();
  mapper = null;
  mapTrail = [];
  mapLastIndex = -1;
  state.map = { frames: 0, known: 0, source: state.map.source };
  const c = $('c-map'),
    g = c.getContext('2d');
  g.fillStyle = PANEL;
  g.fillRect(0, 0, c.width, c.height);
  $('map-stats').textContent = 'no frame fused yet';
}
// The deep ISM's cells whose gamma is near the prior's 1 carry no evidence (the paper's
// "unknown", Fig. 5(d)): the map drops them, as `radar-ism-lab map-eval` shows it should
// (results/mapping/: without the cut, unobserved space drifts to grey over the frames).
const MAP_GAMMA_MAX = 0.9;
// Hits win above this p (both ISMs): a thin wall is not blended away with the free space in
// front of it (MODEL.md, "Maps of whole drives").
const MAP_HIT_P = 0.65;
// The model for maps runs beside the shown one on every 4th frame of a drive (one map update a
// second at the radar's 4 Hz), on every real scan: on every frame the second inference cost a
// third of the stream's rate (BENCHMARKS.md). The other sources fuse every frame.
const MAP_MODEL_EVERY = 4;
state.mapModelEvery = MAP_MODEL_EVERY;
// The ISM maps the panel fuses from frame `f`, or null where the frame has none for it: the
// model for maps (the shown model's own maps when it is that model), the shown model, or the
// CFAR beam ISM.
function mapInput(f) {
  const [w, h] = f.size.map;
  const deepMaps = (m) => (m.probability ? { ...m, width: w, height: h, resolution: f.size.cellSizeM } : null);
  const shown = f.pValues ? deepMaps({ probability: f.pValues, mu: f.muValues, gamma: f.gammaValues }) : null;
  switch (state.map.source) {
    case 'cfar':
      return f.beamP ?? null;
    case 'maps':
      if (f.mapModel) return deepMaps(f.mapModel);
      // Only where the shown model is the model for maps: a frame computed before the model
      // for maps was loaded carries another model's maps.
      return mapModel && mapModel.name === shownModel ? shown : null;
    default:
      return shown;
  }
}
// The fusion of the panel's source: a deep model's own (`map_fusion`, chosen by
// `radar-ism-lab map-eval`), else the gamma cut and hits win above.
function mapFusion() {
  const own = state.map.source === 'maps' ? mapModel?.mapFusion : modelMapFusion;
  if (state.map.source === 'cfar') return { hitP: MAP_HIT_P };
  return own ? { fusion: own } : { hitP: MAP_HIT_P, gammaMax: MAP_GAMMA_MAX };
}
function fuseIntoMap(f) {
  const values = mapInput(f);
  if (!values) return;
  // Going back in the drive starts a new map: the filter assumes each frame is new evidence.
  // Real scans (index -1) carry their place in their drive instead.
  const order = f.index >= 0 ? f.index : f.driveIndex;
  if (order <= mapLastIndex) resetMap();
  const [x, y, yaw] = f.pose;
  const cell = f.size.cellSizeM;
  if (!mapper) {
    mapOrigin = [x - (MAP_SIDE / 2) * cell, y - (MAP_SIDE / 2) * cell];
    const fusion = mapFusion();
    mapper = new ism.Mapper({
      width: MAP_SIDE,
      height: MAP_SIDE,
      cellSizeM: cell,
      originM: mapOrigin,
      maxRangeM: f.size.maxRangeM,
      ...fusion,
    });
  }
  // The window follows the car: when the radar's reach would cross its edge, it is slid (by
  // whole cells, keeping what it shares with the old one) to centre on the car.
  const half = (MAP_SIDE / 2) * cell - f.size.maxRangeM;
  const [cx, cy] = [mapOrigin[0] + (MAP_SIDE / 2) * cell, mapOrigin[1] + (MAP_SIDE / 2) * cell];
  if (Math.abs(x - cx) > half || Math.abs(y - cy) > half) {
    mapper.recentre(x, y);
    mapOrigin = mapper.originM;
    state.map.recentred = (state.map.recentred ?? 0) + 1;
  }
  try {
    mapper.update(values, { x, y, yaw });
  } catch (e) {
    notice(`map: ${e.message}`);
    return;
  }
  mapLastIndex = order;
  mapTrail.push([x, y]);
  draw('c-map', new Uint8ClampedArray(mapper.rgba().buffer), MAP_SIDE, MAP_SIDE);
  const g = $('c-map').getContext('2d');
  g.fillStyle = 'rgb(230,60,50)';
  for (const [px, py] of mapTrail)
    g.fillRect((px - mapOrigin[0]) / cell - 2, MAP_SIDE - (py - mapOrigin[1]) / cell - 2, 4, 4);
  const l = mapper.logOdds();
  let known = 0;
  for (let i = 0; i < l.length; i++) if (l[i] !== 0) known += 1;
  state.map = { frames: mapper.frames, known, source: state.map.source, recentred: state.map.recentred ?? 0 };
  const from = { maps: mapModel?.name, deep: shownModel, cfar: 'CFAR beam ISM' }[state.map.source];
  $('map-stats').textContent =
    `${mapper.frames} frames fused from ${from} · ${((known * cell * cell) / 1e4).toFixed(2)} ha observed`;
}
function setMapSource(source) {
  state.map.source = source;
  $('map-source').value = source;
  broadcast({ type: 'mapModel', enabled: source === 'maps', every: MAP_MODEL_EVERY });
  resetMap();
}
$('map-source').onchange = () => setMapSource($('map-source').value);
$('map-reset').onclick = () => resetMap();
// The fused map as robotics users load it: the map_server pair (what `map_saver` writes) and
// the OccupancyGrid message as JSON, made by the library (`Mapper.toMapServer` /
// `toOccupancyGrid`: the same code as `radar-ism map`).
function save(name, bytes, type) {
  const a = document.createElement('a');
  a.href = URL.createObjectURL(new Blob([bytes], { type }));
  a.download = name;
  a.click();
  setTimeout(() => URL.revokeObjectURL(a.href), 1000);
}
$('map-ros').onclick = () => {
  if (!mapper) {
    notice('map: no frame fused yet');
    return;
  }
  const { pgm, yaml } = mapper.toMapServer('map.pgm');
  save('map.pgm', pgm, 'image/x-portable-graymap');
  save('map.yaml', yaml, 'text/yaml');
};
$('map-grid').onclick = () => {
  if (!mapper) {
    notice('map: no frame fused yet');
    return;
  }
  save('occupancy_grid.json', JSON.stringify(mapper.toOccupancyGrid('map')), 'application/json');
};

// Two workers on two or more cores, each with its own module, drive and model, take
// alternate frames: one frame's simulation and inference then overlaps the next one's, which
// is what lets the CPU fallback keep up with the radar's 4 Hz. Frames are shown in order; one
// that arrives after a newer one is dropped.
const WORKERS = Math.max(1, Math.min(2, navigator.hardwareConcurrency || 1));
const workers = Array.from({ length: WORKERS }, (_, id) => {
  const w = new Worker('./worker.js', { type: 'module' });
  w.id = id;
  w.busy = false;
  w.ready = false;
  w.memory = null;
  w.onmessage = (e) => onWorkerMessage(w, e.data);
  return w;
});
state.workers = WORKERS;
const broadcast = (message) => workers.forEach((w) => w.postMessage(message));
let pending = false; // a frame was asked for while every worker was busy
let shownIndex = -Infinity; // the newest frame index drawn since the last seek
let seekId = 0; // bumped by seeks, so frames asked for before one are not drawn after it

function onWorkerMessage(w, m) {
  if (m.error) {
    console.warn(`worker ${w.id}:`, m.error);
    notice(m.error);
    progress(1, '');
    w.busy = false;
    state.busy = workers.every((x) => x.busy);
    if (pending) requestFrame();
    return;
  }
  // Its module is loaded: give it the drive (the model is loading meanwhile).
  if (m.status === 'ready')
    w.postMessage({ type: 'drive', seed: state.seed, artefacts: state.artefacts, sensor: state.sensor });
  // The model for maps that the workers run beside the shown one (worker 0 speaks for them).
  if (m.status === 'mapModel') {
    if (w.id !== 0) return;
    if (!m.info) {
      mapModel = null;
      notice(`the model for maps did not load: ${m.reason || 'unknown error'}`);
    } else if (JSON.stringify(m.info) !== JSON.stringify(mapModel)) {
      mapModel = m.info;
      resetMap();
    }
    return;
  }
  if (w.id !== 0 && (m.status === 'progress' || m.status === 'model')) {
    if (m.status === 'model') {
      w.ready = true;
      if (pending) requestFrame();
    }
    return; // worker 0 speaks for the model and the badge
  }
  if (m.status === 'progress') progress(0.3 + 0.7 * m.fraction, `loading ${m.what}…`);
  if (m.status === 'ready') {
    progress(0.3, 'module ready, loading the model…');
  }
  if (m.status === 'model') {
    w.ready = true;
    progress(1, '');
    const b = $('backend');
    if (m.info) {
      if (JSON.stringify(m.info.mapFusion ?? null) !== JSON.stringify(modelMapFusion) || m.info.name !== shownModel) {
        modelMapFusion = m.info.mapFusion ?? null;
        shownModel = m.info.name;
        resetMap();
      }
      b.textContent = m.info.backend === 'webgpu' ? 'WebGPU' : 'CPU';
      b.className = `badge ${m.info.backend === 'webgpu' ? '' : 'cpu'}`;
      b.title = m.info.fallbackReason ? `fell back to the CPU: ${m.info.fallbackReason}` : 'running on WebGPU';
      $('backend-why').textContent = m.info.fallbackReason ? `CPU fallback: ${m.info.fallbackReason}` : '';
      $('backend-why').title = m.info.fallbackReason ?? '';
      const sel = $('model');
      sel.replaceChildren(...m.info.variants.map((v) => new Option(v, v, v === m.info.name, v === m.info.name)));
      if (m.info.warning) notice(m.info.warning);
    } else {
      // No model: the scans, CFAR and labels still stream; the page says why.
      b.textContent = 'no model';
      b.className = 'badge cpu';
      b.title = m.reason || '';
      notice(`the model did not load: ${m.reason || 'unknown error'}`);
    }
    requestFrame();
  }
  if (m.frame) {
    w.busy = false;
    state.busy = workers.every((x) => x.busy);
    w.memory = m.frame.memory;
    // The memory of every worker together, so that growth in any of them shows.
    const sum = (k) =>
      workers.every((x) => x.memory && x.memory[k] !== null) ? workers.reduce((a, x) => a + x.memory[k], 0) : null;
    m.frame.memory = {
      wasmBytes: sum('wasmBytes'),
      jsHeapBytes: sum('jsHeapBytes'),
      perWorker: workers.map((x) => x.memory),
    };
    const current = m.frame.seek === seekId;
    if (current && (m.frame.index === -1 || m.frame.index > shownIndex)) {
      if (m.frame.index >= 0) shownIndex = m.frame.index;
      showFrame(m.frame);
    }
    if (pending) requestFrame();
    else advance();
  }
}

// The free worker that was sent a frame least recently: turns alternate even when one worker
// alone keeps up (then both stay warm, and both report their memory).
let sent = 0;
function idleWorker() {
  const free = workers.filter((w) => !w.busy && w.ready);
  if (!free.length) return null;
  const w = free.reduce((a, b) => ((a.turn ?? -1) <= (b.turn ?? -1) ? a : b));
  w.turn = sent++;
  return w;
}

// Shows `state.frame` (a seek: step, seed, artefacts, frame box).
function requestFrame() {
  shownIndex = -Infinity;
  seekId += 1;
  sendFrame(state.frame);
}

function sendFrame(index) {
  const w = idleWorker();
  if (!w) {
    pending = true;
    return false;
  }
  pending = false;
  w.busy = true;
  state.busy = workers.every((x) => x.busy);
  w.postMessage({ type: 'frame', index, seek: seekId });
  return true;
}

function newDrive() {
  resetMap();
  broadcast({ type: 'drive', seed: state.seed, artefacts: state.artefacts, sensor: state.sensor });
}

let timer = null;
function setPlaying(on) {
  state.playing = on;
  $('play').textContent = on ? '⏸ pause' : '▶ play';
  clearInterval(timer);
  // Playing advances without seeking: frames in flight on the other worker still count.
  if (on) timer = setInterval(advance, 250 / state.speed);
}

// The next frame of the stream, if a worker is free and the radar's clock (250 ms a frame at
// 1x) says it is due. Called by the timer and whenever a worker finishes, so a free worker
// does not wait for the next tick.
// Frames fall due on an even cadence, not 250 ms after the last send: a tick that fires late
// (the page busy drawing) must not make the timer's next tick look early and skip a slot.
// After a wait longer than a frame (no worker free) the cadence starts again from now.
let due = 0;
function advance() {
  if (!state.playing || !workers.some((w) => !w.busy && w.ready)) return;
  const now = performance.now();
  const period = 250 / state.speed;
  if (now < due - 4) return;
  due = now - due > period ? now + period : due + period;
  state.frame += 1;
  sendFrame(state.frame);
}

$('play').onclick = () => setPlaying(!state.playing);
$('step').onclick = () => {
  state.frame += 1;
  requestFrame();
};
$('seed').value = state.seed;
$('seed').onchange = () => {
  state.seed = Number($('seed').value) >>> 0;
  state.frame = 0;
  newDrive();
  requestFrame();
};
$('frame').onchange = () => {
  state.frame = Math.max(0, Number($('frame').value) | 0);
  requestFrame();
};
$('sensor').value = state.sensor;
$('sensor').onchange = () => {
  state.sensor = $('sensor').value;
  state.frame = 0;
  newDrive();
  requestFrame();
};
$('speed').value = String(state.speed);
$('speed').onchange = () => {
  state.speed = Number($('speed').value);
  setPlaying(state.playing);
};
for (const k of Object.keys(state.artefacts)) {
  $(k).checked = state.artefacts[k];
  $(k).onchange = () => {
    state.artefacts[k] = $(k).checked;
    newDrive();
    requestFrame();
  };
}
$('model').onchange = () => {
  resetMap();
  workers.forEach((w) => {
    w.ready = false;
  });
  broadcast({ type: 'model', name: $('model').value });
};
$('gamma').value = state.gamma;
$('gamma-value').textContent = state.gamma.toFixed(2);
$('gamma').oninput = () => {
  state.gamma = Number($('gamma').value);
  $('gamma-value').textContent = state.gamma.toFixed(2);
  redrawSegmentation();
};
$('share').onclick = async () => {
  const p = new URLSearchParams({
    seed: state.seed,
    frame: state.last && state.last.index >= 0 ? state.last.index : state.frame,
    gamma: state.gamma,
    speed: state.speed,
    model: $('model').value || '',
    play: state.playing ? '1' : '0',
  });
  for (const [k, v] of Object.entries(state.artefacts)) if (!v) p.set(k, '0');
  if (state.sensor) p.set('sensor', state.sensor);
  location.hash = p.toString();
  try {
    await navigator.clipboard.writeText(location.href);
    $('share').textContent = 'link copied';
  } catch {
    $('share').textContent = 'link in the address bar';
  }
};

// Hover read-out.
for (const id of ['c-cart', 'c-labels', 'c-p', 'c-gamma', 'c-seg', 'c-cfar']) {
  $(id).addEventListener('mousemove', (e) => {
    const f = state.last;
    if (!f) return;
    const r = e.target.getBoundingClientRect();
    const [w, h] = f.size.map;
    const col = Math.floor(((e.clientX - r.left) / r.width) * w);
    const row = Math.floor(((e.clientY - r.top) / r.height) * h);
    // Forward is up, right is right (the map's convention, `geometry::CartesianGrid`).
    const x = ((h - 1) / 2 - row) * f.size.cellSizeM,
      y = (col - (w - 1) / 2) * f.size.cellSizeM;
    const range = Math.hypot(x, y);
    const az = ((Math.atan2(y, x) * 180) / Math.PI + 360) % 360;
    const i = row * w + col;
    const lab = f.obsValues
      ? ['unobserved', f.labelValues[i] ? 'occupied' : 'free', 'partially observed'][f.obsValues[i]]
      : 'no label';
    const model = f.pValues
      ? ` · p ${f.pValues[i].toFixed(3)} · μ ${f.muValues[i].toFixed(2)} · γ ${f.gammaValues[i].toFixed(2)}`
      : '';
    $('hover').textContent = `range ${range.toFixed(1)} m · azimuth ${az.toFixed(1)}°${model} · label ${lab}`;
  });
}

// Drop a Navtech PNG.
const drop = $('drop');
drop.ondragover = (e) => {
  e.preventDefault();
  drop.classList.add('over');
};
drop.ondragleave = () => drop.classList.remove('over');
drop.ondrop = async (e) => {
  e.preventDefault();
  drop.classList.remove('over');
  const file = e.dataTransfer.files[0];
  if (!file) return;
  setPlaying(false);
  pngToWorker(await file.arrayBuffer(), file.name);
};
function pngToWorker(bytes, name, pose = null, driveIndex = -1) {
  seekId += 1;
  workers[0].busy = true;
  workers[0].postMessage({ type: 'png', bytes, name, seek: seekId, pose, driveIndex });
}
window.radarIsmDropPng = (bytes, name) => {
  setPlaying(false);
  pngToWorker(bytes, name);
};

// Real Oxford scans shipped with the demo (their own licence, shown beside the chooser).
const REAL = 'samples/oxford-radar-robotcar/';
async function loadRealList() {
  const sel = $('real-scan');
  try {
    const res = await fetch(REAL + 'index.json');
    if (!res.ok) throw new Error(`HTTP ${res.status}`);
    const list = await res.json();
    for (const name of list.scans) {
      const o = document.createElement('option');
      o.value = name;
      o.textContent = `${name} (${list.scans.indexOf(name) + 1} of ${list.scans.length})`;
      sel.append(o);
    }
    $('real-licence').textContent = `Real scans: ${list.name}. Licence ${list.licence}`;
    const link = document.createElement('a');
    link.href = REAL + list.licence_file;
    link.textContent = ' (licence file)';
    $('real-licence').append(link);
  } catch (e) {
    $('real-licence').textContent = `The real scans could not be listed (${e.message}).`;
  }
}
async function showReal(name) {
  if (!name) return;
  setPlaying(false);
  try {
    const res = await fetch(REAL + encodeURIComponent(name));
    if (!res.ok) throw new Error(`HTTP ${res.status}`);
    pngToWorker(await res.arrayBuffer(), `Oxford ${name}`);
    $('real-next').disabled = false;
  } catch (e) {
    $('real-licence').textContent = `Could not load ${name}: ${e.message}`;
  }
}
$('real-scan').onchange = () => showReal($('real-scan').value);
// The Oxford sample as a drive: its radar odometry chained into poses by the library, each scan
// run and fused in turn into a new map.
$('real-drive').onclick = async () => {
  setPlaying(false);
  try {
    const res = await fetch(REAL + 'radar_odometry.csv');
    if (!res.ok) throw new Error(`HTTP ${res.status}`);
    const posed = ism.posesFromOdometry(await res.text());
    const names = new Set([...$('real-scan').options].map((o) => o.value));
    const drive = posed.filter((s) => names.has(`${s.name}.png`));
    if (!drive.length) throw new Error('no scan of the sample has a pose');
    if (state.map.source === 'cfar') setMapSource('maps');
    else resetMap();
    for (const [k, s] of drive.entries()) {
      const png = await (await fetch(REAL + encodeURIComponent(`${s.name}.png`))).arrayBuffer();
      const shown = state.frames;
      pngToWorker(png, `Oxford ${s.name}.png`, [s.x, s.y, s.yaw], k);
      // One at a time, in order: the next scan goes once this one is drawn and fused.
      const asked = performance.now();
      await new Promise((resolve, reject) => {
        const t = setInterval(() => {
          if (state.frames > shown) {
            clearInterval(t);
            resolve();
          } else if (performance.now() - asked > 30_000) {
            clearInterval(t);
            reject(new Error(`${s.name}.png was not drawn within 30 s`));
          }
        }, 50);
      });
    }
  } catch (e) {
    notice(`the Oxford drive could not be mapped: ${e.message}`);
  }
};
$('real-next').onclick = () => {
  const sel = $('real-scan');
  sel.selectedIndex = (sel.selectedIndex % (sel.options.length - 1)) + 1;
  showReal(sel.value);
};
loadRealList();

// Teaching panel (main thread: cheap).
const MUS = [-1, -0.3, 0.01, 0.3, 1];
const COLOURS = ['#d9b310', '#888', '#7b3fa0', '#2a6fd6', '#d23c3c'];
function teach() {
  const mu = Number($('t-mu').value),
    gamma = Number($('t-gamma').value),
    L = 10 ** Number($('t-l').value);
  $('t-mu-v').textContent = mu.toFixed(2);
  $('t-gamma-v').textContent = gamma.toFixed(2);
  $('t-l-v').textContent = $('t-l').value;
  const a = ism.probitAnalytic(Float32Array.of(mu), Float32Array.of(gamma))[0];
  const q = ism.probitQuadrature(mu, gamma);
  const mc = ism.probitMonteCarlo(mu, gamma, L, 1);
  $('t-a').textContent = a.toFixed(4);
  $('t-mc').textContent = mc.toFixed(4);
  $('t-q').textContent = q.toFixed(4);
  window.radarIsmTeach = { mu, gamma, L, analytic: a, monteCarlo: mc, quadrature: q };
  const c = $('c-teach'),
    g = c.getContext('2d');
  g.clearRect(0, 0, c.width, c.height);
  const X = (v) => 40 + (v / 10) * (c.width - 60),
    Y = (p) => c.height - 30 - ((p - 0.2) / 0.6) * (c.height - 50);
  g.strokeStyle = '#999';
  g.beginPath();
  g.moveTo(40, 10);
  g.lineTo(40, c.height - 30);
  g.lineTo(c.width - 20, c.height - 30);
  g.stroke();
  g.fillStyle = '#333';
  g.font = '11px sans-serif';
  for (const p of [0.3, 0.5, 0.7]) g.fillText(p.toFixed(1), 12, Y(p) + 4);
  for (const v of [0, 2, 4, 6, 8, 10]) g.fillText(String(v), X(v) - 3, c.height - 14);
  g.fillText('γ', c.width - 14, c.height - 34);
  MUS.forEach((m, k) => {
    const gs = Float32Array.from({ length: 101 }, (_, i) => i / 10);
    const ps = ism.probitAnalytic(new Float32Array(101).fill(m), gs);
    g.strokeStyle = COLOURS[k];
    g.beginPath();
    gs.forEach((gv, i) => (i ? g.lineTo(X(gv), Y(ps[i])) : g.moveTo(X(gv), Y(ps[i]))));
    g.stroke();
    g.fillStyle = COLOURS[k];
    for (let i = 0; i <= 10; i++) {
      const p = ism.probitMonteCarlo(m, i, Math.min(L, 100000), 10 + i);
      g.beginPath();
      g.arc(X(i), Y(p), 3, 0, 2 * Math.PI);
      g.fill();
    }
  });
  g.strokeStyle = '#000';
  g.beginPath();
  g.arc(X(gamma), Y(a), 5, 0, 2 * Math.PI);
  g.stroke();
}

(async () => {
  await init();
  for (const id of ['t-mu', 't-gamma', 't-l']) $(id).oninput = teach;
  teach();
  const legend = ism.colormapLegend('inferno', 0, 2, 5);
  const legendParts = [];
  for (let i = 0; i < legend.length; i += 4) {
    const sw = document.createElement('i');
    sw.className = 'sw';
    sw.style.background = `rgb(${legend[i + 1]},${legend[i + 2]},${legend[i + 3]})`;
    legendParts.push(sw, legend[i].toFixed(1));
  }
  $('legend-gamma').replaceChildren(...legendParts);
  for (const p of linkProblems) notice(`share link: ${p}; using the default`);
  let baselines = { method: 'cfar-1d-polar', guard: 1, train: 32, pfa: 1e-3 };
  try {
    const tuned = await (await fetch('models/baselines.json')).json();
    const d = tuned.detectors.find((x) => x.method === 'cfar-1d-polar');
    if (d) baselines = d;
  } catch {
    /* the defaults above */
  }
  // The CFAR beam ISM's p_occ / p_free, as `radar-ism-lab map-eval` tuned them.
  let beamModel = null;
  try {
    beamModel = (await (await fetch('models/beam-model.json')).json()).beam_model ?? null;
  } catch {
    notice('models/beam-model.json could not be read: the map panel offers the deep ISM only');
  }
  resetMap();
  broadcast({
    type: 'init',
    baselines,
    beamModel,
    model: state.model,
    mapModel: state.map.source === 'maps',
    mapModelEvery: MAP_MODEL_EVERY,
  });
  setPlaying(state.playing);
})();
