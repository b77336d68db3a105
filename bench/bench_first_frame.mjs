// Page load to first rendered frame in headless chromium (docs/benchmarks.md §12), against a
// careful user's alternative in the same run: three.js's own glTF viewer path (GLTFLoader +
// meshoptimizer's decoder) showing the same head from its meshopt-compressed glTF with all 52
// morph targets (data/threejs-facecap/facecap.meshopt.glb, 175,184 B), served by a plain HTTP
// server over loopback. Each load is a fresh browser context (no HTTP or code cache).
//
//   node bench/bench_first_frame.mjs BUILD_DIR [--loads 5] [--size 640x480] [--aa 0|1|auto]
//        [--fat-source shapes|animation] [--fap FILE (the built-in face instead)] [--live]
//        [--web-root DIR (serve another page, e.g. an older build's web root)]
//        [--worker-draw (also the page with ?draw=worker: drawn in a worker on an OffscreenCanvas)]
//        [--also PATH (also the page at PATH of the same encoder, e.g. /old/ for an older web
//        root copied into build/web/old: interleaved in the same run)]
//
// fapstream: `encoder --input facecap_decoded.glb --fdp examples/facecap/facecap.fdp --http
// 127.0.0.1:0 --realtime --loop` (what a user runs; the analysis happens once, before the
// first load), the page at /; with --live one shared timeline (`--live --loop`) that every load
// joins wherever it is (a late joiner starts at once, docs/protocol.md), else each load's own
// timeline from frame 0. Prints, per side, the median and range of the first frame (ms
// since navigation) and the median of every mark the page sets (web/viewer.js), and the
// preamble's size. Needs the build's web root (build/web: page, three.js, WASM decoder).
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import http from 'node:http';
import path from 'node:path';
import { fileURLToPath } from 'node:url';

import { launchChromium, parseArgs } from '../tests/web/harness.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..');
const { argv, opt, build } = parseArgs();
const loads = Number(opt('--loads', '5'));
const [w, h] = opt('--size', '640x480').split('x').map(Number);
const aa = opt('--aa', '1');
const fatSource = opt('--fat-source', 'shapes');
const fap = opt('--fap', '');
const live = argv.includes('--live');
const webRoot = opt('--web-root', '');  // another page to serve (e.g. an older build's)
const workerDraw = argv.includes('--worker-draw');
const also = opt('--also', '');
// auto: the page's default (no aa= parameter: MSAA unless WebGL is software), the baseline
// without MSAA (what the page picks on SwiftShader).
if (!(loads >= 1 && loads <= 100) || !(w > 0 && h > 0) || !['0', '1', 'auto'].includes(aa) ||
    !['shapes', 'animation'].includes(fatSource)) {
  console.error('bench_first_frame: bad arguments (--loads 1..100, --size WxH, --aa 0|1|auto, ' +
                '--fat-source shapes|animation)');
  process.exit(2);
}

const three = path.join(root, 'web/node_modules/three');
const glbMeshopt = path.join(root, 'data/threejs-facecap/facecap.meshopt.glb');
const glb = path.join(root, 'data/threejs-facecap/facecap_decoded.glb');
const fdp = path.join(root, 'examples/facecap/facecap.fdp');
const encoderExe = path.join(build, 'encoder/encoder');
for (const f of [three, glbMeshopt, glb, encoderExe, path.join(build, 'web/wasm/fapstream.mjs')]) {
  if (!fs.existsSync(f)) {
    console.error(`bench_first_frame: ${f} is missing (scripts/install-deps, cmake --build)`);
    process.exit(2);
  }
}
const tmp = fs.mkdtempSync(path.join(process.env.TMPDIR ?? path.join(build, 'test-tmp'),
                                     'bench-first-frame-'));

// The baseline page: the head as three.js's glTF example shows it (same canvas size, MSAA
// setting and a plain lit material), first frame = the first render with the head in it.
const threeFile = fs.existsSync(path.join(build, 'web/three/three.module.min.js'))
                      ? 'three.module.min.js' : 'three.module.js';
const baselineHtml = `<!doctype html><html><head><meta charset="utf-8">
<script type="importmap">{ "imports": { "three": "/three/build/${threeFile}",
  "three/addons/": "/three/examples/jsm/" } }</script>
<style>html,body{margin:0;height:100%;overflow:hidden}canvas{width:100%;height:100%;display:block}</style>
</head><body><canvas id="view"></canvas><script type="module">
import * as THREE from 'three';
import { GLTFLoader } from 'three/addons/loaders/GLTFLoader.js';
import { MeshoptDecoder } from 'three/addons/libs/meshopt_decoder.module.js';
const marks = {};
const mark = (k) => { marks[k] ??= Math.round(performance.now()); };
window.fapstreamPerf = { firstFrameMs: null, marks };
mark('script');
const canvas = document.getElementById('view');
const renderer = new THREE.WebGLRenderer({ canvas, antialias: ${aa === '1'} });
renderer.setPixelRatio(devicePixelRatio);
renderer.setSize(canvas.clientWidth, canvas.clientHeight, false);
const scene = new THREE.Scene();
scene.add(new THREE.HemisphereLight(0xffffff, 0x404040, 2));
const camera = new THREE.PerspectiveCamera(34, canvas.clientWidth / canvas.clientHeight, 0.01, 100);
const loader = new GLTFLoader().setMeshoptDecoder(MeshoptDecoder);
loader.load('/facecap.meshopt.glb', (gltf) => {
  mark('gltf');
  const box = new THREE.Box3().setFromObject(gltf.scene);
  const c = box.getCenter(new THREE.Vector3()), s = box.getSize(new THREE.Vector3());
  camera.position.set(c.x, c.y, c.z + 1.12 * s.y / Math.tan(0.3) / 2 + s.z / 2);
  camera.lookAt(c);
  scene.add(gltf.scene);
  requestAnimationFrame(() => {
    renderer.render(scene, camera);
    window.fapstreamPerf.firstFrameMs = performance.now();
  });
}, undefined, (e) => { window.fapstreamPerf.error = String(e); });
</script></body></html>`;

const types = { '.js': 'text/javascript', '.mjs': 'text/javascript', '.glb': 'model/gltf-binary',
                '.html': 'text/html' };
const server = http.createServer((req, res) => {
  const url = new URL(req.url, 'http://x').pathname;
  let file = null;
  if (url === '/') {
    res.writeHead(200, { 'content-type': 'text/html' });
    res.end(baselineHtml);
    return;
  }
  if (url === '/facecap.meshopt.glb') file = glbMeshopt;
  else if (url.startsWith('/three/')) file = path.join(three, path.normalize(url.slice(7)));
  if (!file || !file.startsWith(url === '/facecap.meshopt.glb' ? glbMeshopt : three) ||
      !fs.existsSync(file)) {
    res.writeHead(404);
    res.end();
    return;
  }
  res.writeHead(200, { 'content-type': types[path.extname(file)] ?? 'application/octet-stream' });
  fs.createReadStream(file).pipe(res);
});
await new Promise((r) => server.listen(0, '127.0.0.1', r));
const basePort = server.address().port;

const portFile = path.join(tmp, 'port');
const encArgs = fap ? ['--fap', fap] : ['--input', glb, '--fdp', fdp, '--fat-source', fatSource];
const enc = spawn(encoderExe, [...encArgs, '--http', '127.0.0.1:0', '--port-file', portFile,
                               live ? '--live' : '--realtime', '--loop', '--quiet',
                               ...(webRoot ? ['--web-root', webRoot] : [])],
                  { stdio: ['ignore', 'ignore', 'inherit'] });
let encExit = null;
enc.on('exit', (code, sig) => { encExit = code ?? sig; });
process.stderr.write('bench_first_frame: the encoder analyses the head (10-30 s)...\n');
const until = async (pred, ms, what) => {
  const end = Date.now() + ms;
  while (Date.now() < end) {
    const v = await pred();
    if (v) return v;
    if (encExit !== null) throw new Error(`the encoder exited (${encExit})`);
    await new Promise((r) => setTimeout(r, 50));
  }
  throw new Error(`timed out after ${ms} ms waiting for ${what}`);
};

const browser = await launchChromium();
const median = (v) => {
  const s = [...v].sort((a, b) => a - b);
  return s.length ? s[Math.floor((s.length - 1) / 2)] : NaN;
};
const results = {};
let code = 0;
try {
  await until(() => fs.existsSync(portFile), 180000, 'the encoder\'s port file');
  const encPort = Number(fs.readFileSync(portFile, 'utf8'));
  const page = `http://127.0.0.1:${encPort}/?size=${w}x${h}${aa === 'auto' ? '' : '&aa=' + aa}`;
  const sides = [['fapstream', page], ['baseline', `http://127.0.0.1:${basePort}/`]];
  if (workerDraw) sides.push(['fapstream-worker', `${page}&draw=worker`]);
  if (also) sides.push([`fapstream ${also}`, page.replace('/?', `${also}?`)]);
  // Interleaved, so that a change in the machine's load falls on both sides alike.
  for (let i = 0; i < loads; i++) {
    for (const [name, url] of sides) {
      const p = await browser.newPage({ viewport: { width: w, height: h } });
      const errors = [];
      p.on('pageerror', (e) => errors.push(String(e)));
      p.on('console', (m) => m.type() === 'error' && errors.push(m.text()));
      await p.goto(url);
      await until(() => p.evaluate(() => window.fapstreamPerf?.firstFrameMs ??
                                         window.fapstreamPerf?.error), 30000,
                  `${name} first frame${errors.length ? ' (page errors: ' + errors.join('; ') + ')' : ''}`)
          .catch((e) => { throw new Error(`${e.message}${errors.length ? ': ' + errors.join('; ') : ''}`); });
      const perf = await p.evaluate(() => ({ first: window.fapstreamPerf.firstFrameMs,
                                            marks: window.fapstreamPerf.marks,
                                            error: window.fapstreamPerf.error ?? null,
                                            stats: document.getElementById('stats')?.textContent }));
      await p.close();
      if (perf.error) throw new Error(`${name}: ${perf.error}`);
      (results[name] ??= { first: [], marks: {}, stats: null }).first.push(perf.first);
      for (const [k, v] of Object.entries(perf.marks)) (results[name].marks[k] ??= []).push(v);
      results[name].stats = perf.stats;
      process.stderr.write(`  load ${i + 1} ${name}: ${perf.first.toFixed(0)} ms ` +
                           `${JSON.stringify(perf.marks)}\n`);
    }
  }
  for (const [name, r] of Object.entries(results)) {
    const ms = Object.entries(r.marks).map(([k, v]) => [k, median(v)]).sort((a, b) => a[1] - b[1]);
    console.log(`${name}: first frame median ${median(r.first).toFixed(0)} ms ` +
                `(${Math.min(...r.first).toFixed(0)}-${Math.max(...r.first).toFixed(0)}, ${loads} loads); ` +
                `median marks ${ms.map(([k, v]) => `${k} ${v}`).join(', ')}`);
  }
  const stats = JSON.parse(results.fapstream.stats || '{}');
  console.log(`fapstream preamble ${stats.preamble_bytes} B; baseline glTF ` +
              `${fs.statSync(glbMeshopt).size} B; ${w}x${h}, aa=${aa}${live ? ', --live' : ''}, load average ` +
              `${(await import('node:os')).loadavg().map((x) => x.toFixed(1)).join(' ')}`);
} catch (e) {
  console.error(`bench_first_frame: ${e.message ?? e}`);
  code = 1;
} finally {
  await browser.close();
  server.close();
  if (encExit === null) enc.kill('SIGTERM');
  fs.rmSync(tmp, { recursive: true, force: true });
}
process.exit(code);
