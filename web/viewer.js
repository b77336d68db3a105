// The viewer page's own script: draws the face that the decoder worker (decode_worker.js: the
// encoder's WebSocket endpoint, same host and port as the page, path /ws, and the WASM decoder)
// deforms (scene.js Drawer), and keeps the overlay, #stats, refusal messages and the orbit
// camera's input. With draw=worker (and OffscreenCanvas) the render worker (render_worker.js)
// draws instead, on the canvas index.html transferred to it, and this script forwards the
// input. docs/web.md.
//
// URL parameters: token=SECRET (the encoder's --token), ws=PATH (default /ws), record=1 (keep
// every decoded frame in window.fapstreamFrames, for tests), hold=N (show frame N and stop
// there, for screenshots), overlay=0 (no overlay), size=WxH (fixed canvas size in CSS pixels),
// aa=0|1 (MSAA off or on; default: on unless WebGL is a software rasteriser), draw=worker
// (draw in a worker on an OffscreenCanvas).
const params = new URLSearchParams(location.search);
const overlayEl = document.getElementById('overlay');
const statsEl = document.getElementById('stats');
const messageEl = document.getElementById('message');
if (params.get('overlay') === '0') overlayEl.classList.add('hidden');

// For scripts and tests: decoded frames (record=1), timings, renderer.
window.fapstreamFrames = [];
window.fapstreamPerf = { firstFrameMs: null, frameIntervalsMs: [], renderedFrames: 0, marks: {},
                         connections: 0 };
const perf = window.fapstreamPerf;
const mark = (k) => { perf.marks[k] ??= Math.round(performance.now()); };
mark('script');

// The workers: index.html starts them (and gives the render worker the canvas) before
// anything else and queues what they post until this script takes over (window.fapstreamBoot).
const boot = window.fapstreamBoot ?? { worker: null, render: null, queue: [],
                                       failed: 'no boot script', canvas: document.getElementById('view') };
const canvas = boot.canvas;
window.fapstreamRenderer = null;
window.fapstreamDrawing = boot.render ? 'worker' : 'page';

let state = 'connecting';
let refusal = '';
let shownIndex = -1;
let stats = null;    // the decoder's figures, as the decoder worker last sent them
let renderFps = 0;

function showMessage(text) {
  messageEl.textContent = text;
  messageEl.style.display = text ? 'block' : 'none';
}

function figures() {
  const s = stats ?? { frames: 0, fps: 0, fap_bits_per_frame: 0, fap_kbit_per_s: 0,
                       preamble_bytes: 0, frames_skipped: 0 };
  return { ...s, state, frame: shownIndex, render_fps: renderFps, error: refusal };
}

let lastStats = 0;
function updateOverlay(force = false) {
  const now = performance.now();
  if (!force && now - lastStats < 200 && state === 'streaming') return;
  lastStats = now;
  const f = figures();
  statsEl.textContent = JSON.stringify(f);
  overlayEl.textContent =
      `${f.state}${f.error ? ': ' + f.error : ''}\n` +
      `frame ${f.frame}   ${f.render_fps.toFixed(0)} fps (stream ${f.fps} fps)\n` +
      `${f.fap_bits_per_frame.toFixed(1)} bits/frame   ${f.fap_kbit_per_s.toFixed(2)} kbit/s\n` +
      `preamble ${f.preamble_bytes} B`;
}

// Frames drawn (by the render worker, or here): index on screen, rAF intervals since the last
// report, their count, `at` (epoch ms) of the last draw.
function drawn(index, intervals, count, at) {
  if (perf.firstFrameMs === null) {
    perf.firstFrameMs = at - performance.timeOrigin;
    perf.marks.first_drawn ??= Math.round(perf.firstFrameMs);
  }
  shownIndex = index;
  perf.renderedFrames += count;
  for (const dt of intervals) {
    if (perf.frameIntervalsMs.length < 100000) perf.frameIntervalsMs.push(dt);
    renderFps = 0.9 * renderFps + 0.1 * (1000 / Math.max(dt, 1e-3));
  }
  updateOverlay(perf.renderedFrames === count);
}

// ---- the page draws (the default): the same Drawer as the render worker's ----
let local = null;       // Drawer, once scene.js is loaded
let pending = [];       // the decoder's model and newest frame, before the Drawer
const cssSize = () => ({ width: canvas.clientWidth, height: canvas.clientHeight,
                         dpr: devicePixelRatio });
const release = (f) => boot.worker.postMessage({ type: 'release', positions: f.positions,
                                                normals: f.normals },
                                              [f.positions.buffer, f.normals.buffer]);

async function startLocal() {
  const [{ Drawer }, { wantMsaa }] = await Promise.all([boot.scene ?? import('./scene.js'),
                                                       import('./gl_context.js')]);
  mark('modules');
  const d = new Drawer(canvas, { ...cssSize(), aa: wantMsaa(params.get('aa')) },
                       { release, drawn, mark });
  window.fapstreamRenderer = d.view.rendererName;
  mark('gl');
  local = d;
  for (const m of pending.splice(0)) d.message(m);
  const frame = d.frame.bind(d);
  d.frame = (now) => {  // the page's canvas follows its CSS size
    const s = cssSize();
    d.view.resize(s.width, s.height, s.dpr);
    frame(now);
  };
  await d.start();
}

// ---- the worker's messages ----
function onWorker(m) {
  switch (m.type) {
    case 'mark':
      perf.marks[m.key] ??= Math.round(m.at - performance.timeOrigin);
      // index.html: three.js once the decoder's WebSocket is open (when this page draws).
      if (m.key === 'open' && !boot.render) boot.loadScene?.();
      break;
    case 'open':
      perf.connections++;
      break;
    case 'renderer':
      window.fapstreamRenderer = m.name;
      break;
    case 'state':
      state = m.state;
      refusal = m.refusal;
      if (m.message) showMessage(m.message);
      if (state === 'ended') mark('ended');
      updateOverlay(true);  // now, not at the next frame
      break;
    case 'drawn':
      drawn(m.index, m.intervals, m.frames, m.at);
      break;
    case 'error':
      workerFailed(m.message);
      break;
    case 'held':
      window.fapstreamHeld = { index: m.index, positions: Array.from(m.positions) };
      break;
    case 'model':
    case 'frame':
      if (m.type === 'frame') stats = m.stats;
      if (local) {
        local.message(m);
        break;
      }
      // Before the Drawer: the model and only the newest frame wait (older frames go back to
      // the decoder's pool).
      for (const f of pending.filter((x) => x.type === 'frame')) release(f);
      pending = pending.filter((x) => x.type === 'model' && m.type === 'frame');
      pending.push(m);
      break;
    case 'record':
      window.fapstreamFrames.push(...m.frames);
      break;
    case 'stats':
      stats = m.stats;
      updateOverlay(true);
      break;
    case 'closed':
      perf.preamble = m.timings;
      break;
  }
}
function workerFailed(e) {
  state = 'error';
  refusal = `a worker failed: ${e?.message ?? e}`;
  showMessage(`Could not start the viewer: ${e?.message ?? e}`);
  updateOverlay(true);
}
for (const m of boot.queue) onWorker(m);
boot.queue.length = 0;
for (const w of [boot.worker, boot.render]) {
  if (!w) continue;
  w.onmessage = (e) => onWorker(e.data);
  w.onerror = workerFailed;
}
if (boot.failed || !boot.worker) workerFailed(boot.failed ?? 'no worker');
else if (!boot.render) startLocal().catch(workerFailed);

// ---- input: the orbit camera (window.cpp's rules), and the canvas's size ----
const toView = (m) => {
  if (boot.render) boot.render.postMessage(m);
  else if (m.type === 'rotate') local?.view.rotate(m.dx, m.dy);
  else if (m.type === 'zoom') local?.view.zoom(m.steps);
  else local?.view.home();
};
let drag = null;
canvas.addEventListener('pointerdown', (e) => {
  if (e.button !== 0) return;
  drag = { x: e.clientX, y: e.clientY };
  canvas.setPointerCapture(e.pointerId);
});
canvas.addEventListener('pointermove', (e) => {
  if (!drag) return;
  toView({ type: 'rotate', dx: e.clientX - drag.x, dy: e.clientY - drag.y });
  drag = { x: e.clientX, y: e.clientY };
});
canvas.addEventListener('pointerup', () => { drag = null; });
canvas.addEventListener('pointercancel', () => { drag = null; });
canvas.addEventListener('wheel', (e) => {
  e.preventDefault();
  toView({ type: 'zoom', steps: -Math.sign(e.deltaY) });
}, { passive: false });
canvas.addEventListener('dblclick', () => toView({ type: 'home' }));
window.addEventListener('keydown', (e) => { if (e.key === 'r') toView({ type: 'home' }); });
if (boot.render) {
  new ResizeObserver(() => boot.render.postMessage({ type: 'resize', ...cssSize() }))
      .observe(canvas);
}
updateOverlay(true);
