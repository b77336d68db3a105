// The viewer page: connects to the encoder's WebSocket endpoint (same host and port as the
// page, path /ws), decodes with the WASM decoder (fapstream.js), shows the deformed face with
// three.js and an orbit camera, and reports what it sees (docs/web.md).
//
// URL parameters: token=SECRET (the encoder's --token), ws=PATH (default /ws), record=1 (keep
// every decoded frame in window.fapstreamFrames, for tests), hold=N (show frame N and stop
// there, for screenshots), overlay=0 (no overlay), size=WxH (fixed canvas size in CSS pixels).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

import { FapClient, State, loadModule } from './fapstream.js';

const params = new URLSearchParams(location.search);
const token = params.get('token') ?? '';
const wsPath = params.get('ws') ?? '/ws';
const record = params.get('record') === '1';
const hold = params.has('hold') ? Number(params.get('hold')) : -1;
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
let dirty = false;
let client = null;
let state = 'connecting';
let refusal = '';
let shownIndex = -1;
let retryMs = 500;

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
  const n = model.vertexCount;
  geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(3 * n), 3));
  geometry.setAttribute('normal', new THREE.BufferAttribute(new Float32Array(3 * n), 3));
  geometry.setIndex(new THREE.BufferAttribute(model.index, 1));
  geometry.attributes.position.setUsage(THREE.DynamicDrawUsage);
  geometry.attributes.normal.setUsage(THREE.DynamicDrawUsage);
  mesh = new THREE.Mesh(geometry, material);
  mesh.frustumCulled = false;
  scene.add(mesh);
  copyFace();
  geometry.computeBoundingSphere();
  fitCamera(geometry.attributes.position.array);
}

// Positions and normals from the WASM heap into the GPU buffers (CPU deformation in WASM:
// the same DeformJob as the native decoder, docs/web.md says why not morph targets).
function copyFace() {
  const g = mesh.geometry;
  g.attributes.position.array.set(client.positions());
  g.attributes.normal.array.set(client.normals());
  g.attributes.position.needsUpdate = true;
  g.attributes.normal.needsUpdate = true;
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

const kRefusals = { 1: 'version mismatch', 2: 'bad token', 3: 'too many clients',
                    6: 'unsupported mode' };

function showMessage(text) {
  messageEl.textContent = text;
  messageEl.style.display = text ? 'block' : 'none';
}

function figures() {
  const s = client ? client.stats() : { frames: 0, fps: 0, fap_bits_per_frame: 0,
                                       fap_kbit_per_s: 0, preamble_bytes: 0 };
  return { ...s, state, frame: shownIndex, render_fps: renderFps,
           frames_skipped: client ? client.framesSkipped() : 0, error: refusal };
}

let renderFps = 0;
let lastStats = 0;
function updateOverlay(now) {
  if (now - lastStats < 200 && state === 'streaming') return;
  lastStats = now;
  const f = figures();
  statsEl.textContent = JSON.stringify(f);
  overlayEl.textContent =
      `${f.state}${f.error ? ': ' + f.error : ''}\n` +
      `frame ${f.frame}   ${f.render_fps.toFixed(0)} fps (stream ${f.fps} fps)\n` +
      `${f.fap_bits_per_frame.toFixed(1)} bits/frame   ${f.fap_kbit_per_s.toFixed(2)} kbit/s\n` +
      `preamble ${f.preamble_bytes} B`;
}

// Opens the WebSocket at once, in parallel with the WASM module's download and compile;
// messages wait in the decode chain until the module is there.
function connect(modulePromise) {
  state = 'connecting';
  const url = `${location.protocol === 'https:' ? 'wss' : 'ws'}://${location.host}${wsPath}`;
  const ws = new WebSocket(url);
  ws.binaryType = 'arraybuffer';
  let c = null;
  let chain = modulePromise.then((module) => {
    c = new FapClient(module, { higher: true, token, deform: hold < 0 });
    client = c;
    c.onModel = (model) => {
      mark('model');
      buildMesh(model);
      mark('mesh');
    };
    c.onFrame = (f) => {
      mark('first_frame');
      if (record) window.fapstreamFrames.push({ index: f.index, values: Array.from(f.values),
                                                mask: Array.from(f.mask), viseme: f.viseme,
                                                expression: f.expression });
      if (hold >= 0) {
        if (f.index !== hold) return;
        c.deformCurrent();
      }
      if (hold < 0 || shownIndex < 0) {
        shownIndex = f.index;
        dirty = true;
      }
    };
    return true;
  });
  ws.onopen = () => {
    state = 'handshake';
    mark('open');
    window.fapstreamPerf.connections++;
    retryMs = 500;
    chain = chain.then((ok) => {
      if (ok) ws.send(c.hello());
      return ok;
    });
  };
  ws.onmessage = (ev) => {
    const msg = new Uint8Array(ev.data);
    if (msg[0] === 4) mark('model_message');
    if (msg[0] === 7) mark('first_frame_message');
    if (msg[0] === 8) mark('end_message');
    // Messages are decoded strictly in order (feed() is async).
    chain = chain.then(async (ok) => {
      if (!ok) return false;
      const fed = await c.feed(msg);
      const s = c.state();
      if (s === State.kPreamble) state = 'preamble';
      if (s === State.kStreaming) state = 'streaming';
      if (!fed) {
        const code = c.serverErrorCode();
        refusal = code ? `${kRefusals[code] ?? 'error ' + code}: ${c.serverErrorText()}` : c.error();
        state = kRefusals[code] ? 'refused' : 'error';
        if (state === 'refused') showMessage(`The encoder refused this viewer (${refusal}).` +
                                             (code === 2 ? ' Add ?token=... to the page URL.' : ''));
        updateOverlay(performance.now());
        ws.close();
      }
      return fed;
    });
  };
  ws.onclose = () => {
    mark('closed');
    chain.then(() => {
      if (!c || client !== c) return;
      window.fapstreamPerf.preamble = c.timings;
      if (state === 'refused') return;  // a refusal is final: reconnecting would be refused again
      if (c.state() === State.kEnded && c.finish()) {
        state = 'ended';
        mark('ended');
        updateOverlay(performance.now());  // now, not at the next animation frame
        return;
      }
      // The encoder went away (restart, network): try again, backing off to 5 s.
      state = 'disconnected';
      updateOverlay(performance.now());
      setTimeout(() => connect(modulePromise), retryMs);
      retryMs = Math.min(retryMs * 2, 5000);
    });
  };
}

let lastFrameTime = 0;
function animate(now) {
  requestAnimationFrame(animate);
  resize();
  if (dirty && mesh) {
    copyFace();
    dirty = false;
  }
  controls.update();
  renderer.render(scene, camera);
  if (mesh) mark('mesh_drawn');
  if (mesh && shownIndex >= 0) {
    const perf = window.fapstreamPerf;
    if (perf.firstFrameMs === null) perf.firstFrameMs = performance.now();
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
// The WebSocket and the WASM module first, so that the preamble is on its way meanwhile.
const modulePromise = loadModule(new URL('./wasm/fapstream.mjs', import.meta.url).href);
modulePromise.then(() => mark('wasm'), (e) => {
  state = 'error';
  refusal = String(e);
  showMessage(`Could not load the decoder: ${e}`);
  updateOverlay(performance.now());
});
connect(modulePromise);
// One indexed draw at the canvas's real size, as the face's will be: a software GL (SwiftShader)
// compiles the program and then a pipeline at the first draw with a state, hundreds of ms; done
// here it is off the path from the preamble to the first frame.
resize();
{
  const warm = new THREE.Mesh(new THREE.BufferGeometry(), material);
  warm.geometry.setAttribute('position', new THREE.BufferAttribute(new Float32Array(9), 3));
  warm.geometry.setAttribute('normal', new THREE.BufferAttribute(new Float32Array(9), 3));
  warm.geometry.setIndex(new THREE.BufferAttribute(new Uint32Array([0, 1, 2]), 1));
  const warmScene = new THREE.Scene();
  warmScene.add(warm);
  renderer.render(warmScene, camera);
  warm.geometry.dispose();
  mark('program');
}
requestAnimationFrame(animate);
