// The viewer page: shows the face that its decoder worker (decode_worker.js: the encoder's
// WebSocket endpoint, same host and port as the page, path /ws, and the WASM decoder) deforms,
// with three.js and an orbit camera, and reports what it sees (docs/web.md).
//
// URL parameters: token=SECRET (the encoder's --token), ws=PATH (default /ws), record=1 (keep
// every decoded frame in window.fapstreamFrames, for tests), hold=N (show frame N and stop
// there, for screenshots), overlay=0 (no overlay), size=WxH (fixed canvas size in CSS pixels).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

const params = new URLSearchParams(location.search);
const overlayEl = document.getElementById('overlay');
const statsEl = document.getElementById('stats');
const messageEl = document.getElementById('message');
if (params.get('overlay') === '0') overlayEl.classList.add('hidden');

// For scripts and tests: decoded frames (record=1), timings, renderer.
window.fapstreamFrames = [];
window.fapstreamPerf = { firstFrameMs: null, frameIntervalsMs: [], renderedFrames: 0, marks: {},
                         connections: 0 };
const mark = (k) => { window.fapstreamPerf.marks[k] ??= Math.round(performance.now()); };
mark('modules');  // three.js and the page's modules fetched, parsed and run

const canvas = document.getElementById('view');
const fixed = params.get('size')?.match(/^(\d+)x(\d+)$/);
if (fixed) {
  canvas.style.width = `${fixed[1]}px`;
  canvas.style.height = `${fixed[2]}px`;
}
// aa=0: no MSAA (a software rasteriser's fill rate is what limits the frame rate).
const renderer = new THREE.WebGLRenderer({ canvas, antialias: params.get('aa') !== '0', alpha: true,
                                           preserveDrawingBuffer: true });
renderer.setClearColor(0x000000, 0);
const gl = renderer.getContext();
const dbg = gl.getExtension('WEBGL_debug_renderer_info');
window.fapstreamRenderer = dbg ? gl.getParameter(dbg.UNMASKED_RENDERER_WEBGL)
                               : gl.getParameter(gl.RENDERER);
mark('gl');  // the WebGL context

const scene = new THREE.Scene();
// fov_y 0.6 rad, as the native OrbitCamera (decoder/include/fapstream/decoder/render.hpp).
const camera = new THREE.PerspectiveCamera(THREE.MathUtils.radToDeg(0.6), 1, 0.01, 100);
const controls = new OrbitControls(camera, canvas);
controls.enableDamping = false;

// The native decoder's shading (decoder/src/render/gl.cpp kMeshFs): headlight + cool fill +
// rim, in view space, linear colours with gamma 2.2 at the end; so a screenshot compares with
// `decoder --dump` PNGs. One skin colour (the native one also paints eyes, teeth and lips).
const lin = (c) => Math.pow(c / 255, 2.2);
const material = new THREE.ShaderMaterial({
  glslVersion: THREE.GLSL3,
  side: THREE.DoubleSide,
  uniforms: { u_col: { value: new THREE.Vector3(lin(226), lin(170), lin(140)) } },
  vertexShader: `
    out vec3 v_pos;
    out vec3 v_nrm;
    void main() {
      vec4 p = modelViewMatrix * vec4(position, 1.0);
      v_pos = p.xyz;
      v_nrm = normalMatrix * normal;
      gl_Position = projectionMatrix * p;
    }`,
  fragmentShader: `
    uniform vec3 u_col;
    in vec3 v_pos;
    in vec3 v_nrm;
    out vec4 frag;
    void main() {
      vec3 n = normalize(v_nrm);
      if (!gl_FrontFacing) n = -n;
      vec3 v = normalize(-v_pos);
      vec3 l_head = normalize(v + vec3(0.0, 0.35, 0.0));
      vec3 l_fill = normalize(vec3(-0.8, 0.3, 0.5));
      vec3 l_rim = normalize(vec3(0.7, 0.4, -0.6));
      float d_head = max(dot(n, l_head), 0.0);
      float d_fill = max(dot(n, l_fill), 0.0);
      float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * max(dot(n, l_rim) + 0.5, 0.0);
      float spec = pow(max(dot(n, normalize(l_head + v)), 0.0), 48.0);
      vec3 c = u_col * (0.10 + 0.85 * d_head + vec3(0.22, 0.25, 0.32) * d_fill)
             + vec3(0.10) * spec + vec3(0.25, 0.27, 0.32) * rim;
      frag = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
    }`,
});

let mesh = null;
let state = 'connecting';
let refusal = '';
let shownIndex = -1;
let shown = null;    // the newest frame from the worker, not yet copied to the GPU buffers
let stats = null;    // the decoder's figures, as the worker last sent them

// Fits the camera as the native OrbitCamera::fit does: front view of the neutral bounding box
// with a 12% margin, from its front face.
function fitCamera(pos) {
  const box = new THREE.Box3().setFromArray(pos);
  const target = box.getCenter(new THREE.Vector3());
  const half = box.getSize(new THREE.Vector3()).multiplyScalar(0.5);
  const radius = Math.max(half.length(), 1e-6);
  const t = Math.tan(0.3);
  const need = Math.max(half.y / t, half.x / (t * Math.max(camera.aspect, 1e-3)));
  const distance = 1.12 * need + half.z;
  camera.position.set(target.x, target.y, target.z + distance);
  camera.near = Math.max(distance - 2 * radius, distance * 0.01);
  camera.far = distance + 2 * radius;
  camera.updateProjectionMatrix();
  controls.target.copy(target);
  controls.update();
}

function buildMesh(model) {
  if (mesh) {
    scene.remove(mesh);
    mesh.geometry.dispose();
  }
  const geometry = new THREE.BufferGeometry();
  geometry.setAttribute('position', new THREE.BufferAttribute(model.positions, 3));
  geometry.setAttribute('normal', new THREE.BufferAttribute(model.normals, 3));
  geometry.setIndex(new THREE.BufferAttribute(model.index, 1));
  geometry.attributes.position.setUsage(THREE.DynamicDrawUsage);
  geometry.attributes.normal.setUsage(THREE.DynamicDrawUsage);
  mesh = new THREE.Mesh(geometry, material);
  mesh.frustumCulled = false;
  scene.add(mesh);
  geometry.computeBoundingSphere();
  fitCamera(geometry.attributes.position.array);
}

// A deformed frame from the worker into the GPU buffers; its buffers go back to the worker's
// pool (CPU deformation in WASM: the same DeformJob as the native decoder, docs/web.md says why
// not morph targets).
function copyFace(f) {
  const g = mesh.geometry;
  if (f.positions.length === g.attributes.position.array.length) {
    g.attributes.position.array.set(f.positions);
    g.attributes.normal.array.set(f.normals);
    g.attributes.position.needsUpdate = true;
    g.attributes.normal.needsUpdate = true;
  }
  release(f);
}

function resize() {
  const w = canvas.clientWidth, h = canvas.clientHeight;
  if (canvas.width !== Math.round(w * devicePixelRatio) ||
      canvas.height !== Math.round(h * devicePixelRatio)) {
    renderer.setPixelRatio(devicePixelRatio);
    renderer.setSize(w, h, false);
    camera.aspect = w / Math.max(h, 1);
    camera.updateProjectionMatrix();
  }
}

function showMessage(text) {
  messageEl.textContent = text;
  messageEl.style.display = text ? 'block' : 'none';
}

function figures() {
  const s = stats ?? { frames: 0, fps: 0, fap_bits_per_frame: 0, fap_kbit_per_s: 0,
                       preamble_bytes: 0, frames_skipped: 0 };
  return { ...s, state, frame: shownIndex, render_fps: renderFps, error: refusal };
}

let renderFps = 0;
let lastStats = 0;
function updateOverlay(now, force = false) {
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

// The decoder worker: index.html starts it before three.js loads and queues what it posts
// until this script takes over (window.fapstreamBoot); started here if the page did not.
const boot = window.fapstreamBoot ?? (() => {
  const worker = new Worker(`./decode_worker.js${location.search}`, { type: 'module' });
  const queue = [];
  worker.onmessage = (e) => queue.push(e.data);
  return { worker, queue, failed: null };
})();
const release = (f) => boot.worker.postMessage({ type: 'release', positions: f.positions,
                                                normals: f.normals },
                                              [f.positions.buffer, f.normals.buffer]);

function onWorker(m) {
  const perf = window.fapstreamPerf;
  switch (m.type) {
    case 'mark':
      perf.marks[m.key] ??= Math.round(m.at - performance.timeOrigin);
      break;
    case 'open':
      perf.connections++;
      break;
    case 'state':
      state = m.state;
      refusal = m.refusal;
      if (m.message) showMessage(m.message);
      if (state === 'ended') mark('ended');
      updateOverlay(performance.now(), true);  // now, not at the next animation frame
      break;
    case 'model':
      buildMesh(m);
      mark('mesh');
      shownIndex = -1;
      if (shown) release(shown);
      shown = null;
      break;
    case 'frame':
      if (shown) release(shown);  // never drawn: a newer one is here
      shown = m;
      shownIndex = m.index;
      stats = m.stats;
      break;
    case 'record':
      window.fapstreamFrames.push(...m.frames);
      break;
    case 'stats':
      stats = m.stats;
      break;
    case 'closed':
      perf.preamble = m.timings;
      break;
  }
}
function workerFailed(e) {
  state = 'error';
  refusal = `the decoder worker failed: ${e?.message ?? e}`;
  showMessage(`Could not start the decoder: ${e?.message ?? e}`);
  updateOverlay(performance.now(), true);
}
for (const m of boot.queue) onWorker(m);
boot.queue.length = 0;
if (boot.worker) {
  boot.worker.onmessage = (e) => onWorker(e.data);
  boot.worker.onerror = workerFailed;
}
if (boot.failed || !boot.worker) workerFailed(boot.failed ?? 'no worker');

let lastFrameTime = 0;
function animate(now) {
  requestAnimationFrame(animate);
  resize();
  if (shown && mesh) {
    copyFace(shown);
    shown = null;
  }
  controls.update();
  // Nothing to draw before the mesh (the page's background shows through): a software GL's
  // clears would take CPU from the worker's preamble decode.
  if (!mesh) {
    updateOverlay(now);
    return;
  }
  renderer.render(scene, camera);
  mark('mesh_drawn');
  if (mesh && shownIndex >= 0) {
    const perf = window.fapstreamPerf;
    if (perf.firstFrameMs === null) {
      perf.firstFrameMs = performance.now();
      updateOverlay(now, true);
    }
    perf.renderedFrames++;
    if (lastFrameTime) {
      const dt = now - lastFrameTime;
      if (perf.frameIntervalsMs.length < 100000) perf.frameIntervalsMs.push(dt);
      renderFps = 0.9 * renderFps + 0.1 * (1000 / Math.max(dt, 1e-3));
    }
    lastFrameTime = now;
  }
  updateOverlay(now);
}

mark('script');
// One indexed draw at the canvas's real size, as the face's will be: a software GL (SwiftShader)
// compiles the program, and its vertex and pixel routines at the first draw that covers pixels
// with a state, hundreds of ms; done here it runs while the worker fetches and decodes the
// preamble. The triangle covers a few pixels at the centre for one frame (the next render clears
// it); gl.finish() makes the page wait here for the compile rather than at a later draw.
resize();
{
  const warm = new THREE.Mesh(new THREE.BufferGeometry(), material);
  const d = 0.005;  // ~4 px at 480 px high, 1 unit in front of the camera
  warm.geometry.setAttribute('position', new THREE.BufferAttribute(
      new Float32Array([-d, -d, -1, d, -d, -1, 0, d, -1]), 3));
  warm.geometry.setAttribute('normal', new THREE.BufferAttribute(
      new Float32Array([0, 0, 1, 0, 0, 1, 0, 0, 1]), 3));
  warm.geometry.setIndex(new THREE.BufferAttribute(new Uint32Array([0, 1, 2]), 1));
  const warmScene = new THREE.Scene();
  warmScene.add(warm);
  renderer.render(warmScene, camera);
  gl.finish();
  warm.geometry.dispose();
  mark('program');
}
requestAnimationFrame(animate);
