// Browser tests of the viewer (docs/web.md), in Debian's chromium (headless) driven by
// playwright-core (web/node_modules, npm ci). Every server and browser here is started and
// stopped by this script; everything it writes is under $TMPDIR (ctest: <build>/test-tmp).
//
//   node tests/web/viewer_test.mjs BUILD_DIR [--bench]
//
// 1. exact: the Face Cap head streamed by `encoder --http --listen` to the page and to
//    `decoder --save-fap` at once: every FAP of every frame the page decoded (WASM) equals the
//    native decoder's; the page's #stats agree with `decoder --stats-json`.
//    The same for a transform-coded stream (protocol 6: the head driven by a Live Link capture
//    through --weights); and the page's deformed vertices of a held frame equal the native
//    decoder's OBJ dump of it, for both streams.
// 2. render: the page holding frame 100 vs `decoder --dump` frame 100 (same size, same camera
//    and shading): mean colour difference inside the face (pixels the native image does not
//    leave at the background) below kMaxFaceDiff; drawn on the page's thread (the default) and
//    in the render worker (?draw=worker, OffscreenCanvas).
// 3. refusal + reconnect: a wrong ?token= shows the refusal and does not reconnect; a page
//    whose encoder is restarted on the same port reconnects and decodes again.
// 4. (--bench, also printed) page load to first rendered frame, render frame-time p50/p99 at
//    the display rate (with and without MSAA), WASM decode time per frame (in the page's own
//    module).
// WebGL must be software (SwiftShader or Mesa llvmpipe): the renderer string is asserted.
import { spawn } from 'node:child_process';
import fs from 'node:fs';
import path from 'node:path';
import zlib from 'node:zlib';
import { fileURLToPath } from 'node:url';

import { launchChromium } from './harness.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '../..');
const build = path.resolve(process.argv[2] ?? 'build');
const bench = process.argv.includes('--bench');

const encoderExe = path.join(build, 'encoder/encoder');
const decoderExe = path.join(build, 'decoder/decoder');
const glb = path.join(root, 'data/threejs-facecap/facecap_decoded.glb');
const fdp = path.join(root, 'examples/facecap/facecap.fdp');
const tmp = fs.mkdtempSync(path.join(process.env.TMPDIR ?? path.join(build, 'test-tmp'), 'web-'));

// Mean |RGB| difference (0..255 per channel) inside the face that the page may show against
// the native PNG of the same frame. Both draw the same mesh, camera and shading
// (web/viewer.js copies decoder/src/render/gl.cpp's shader and OrbitCamera::fit); they differ
// in the native decoder's painted eyes, teeth and lips (the page has one skin colour), the
// rasteriser (SwiftShader vs llvmpipe, MSAA edge pixels) and float rounding. Measured 1.72
// with MSAA, 2.18 without (the page's default on SwiftShader since 2026-12-18;
// docs/benchmarks.md §12); 4 is about twice that: room for another software rasteriser's
// edges, tight enough that a changed camera, shading or a different frame shows.
const kMaxFaceDiff = 4;
const kHoldFrame = 100;

const children = [];
let failures = 0;
function check(ok, what) {
  console.log(`${ok ? 'ok  ' : 'FAIL'} ${what}`);
  if (!ok) failures++;
}

function run(exe, args, name) {
  const log = fs.openSync(path.join(tmp, `${name}.log`), 'w');
  const child = spawn(exe, args, { stdio: ['ignore', log, log] });
  child.exitCode_ = null;
  child.done = new Promise((resolve) => child.on('exit', (code, sig) => resolve(code ?? sig)));
  children.push(child);
  return child;
}
const log = (name) => fs.readFileSync(path.join(tmp, `${name}.log`), 'utf8');

async function until(pred, timeoutMs, what) {
  const end = Date.now() + timeoutMs;
  while (Date.now() < end) {
    const v = await pred();
    if (v) return v;
    await new Promise((r) => setTimeout(r, 50));
  }
  throw new Error(`timed out after ${timeoutMs} ms waiting for ${what}`);
}

async function startEncoder(args, name, portFile) {
  fs.rmSync(portFile, { force: true });
  fs.rmSync(portFile + '.http', { force: true });
  const enc = run(encoderExe, args, name);
  const httpFile = args.includes('--listen') ? portFile + '.http' : portFile;
  // The Live Link capture's analysis takes 10-30 s on an idle machine.
  await until(() => fs.existsSync(httpFile) || enc.exitCode !== null, 180000, `${name} port`);
  if (!fs.existsSync(httpFile)) throw new Error(`${name} exited: ${log(name)}`);
  const tcp = args.includes('--listen') ? Number(fs.readFileSync(portFile, 'utf8')) : 0;
  return { enc, http: Number(fs.readFileSync(httpFile, 'utf8')), tcp };
}

// .fap text (common/src/fap_file.cpp format_fap): per frame a mask line and a value line.
function readFap(file) {
  const lines = fs.readFileSync(file, 'utf8').split('\n').filter((l) => l && !l.startsWith('#'));
  const frames = [];
  for (let i = 1; i + 1 < lines.length; i += 2) {
    const mask = lines[i].trim().split(/\s+/).map(Number);
    const vals = lines[i + 1].trim().split(/\s+/).map(Number).slice(1);
    const values = new Array(68).fill(0);
    let k = 0;
    for (let fap = 1; fap <= 68; fap++) {
      if (!mask[fap - 1]) continue;
      if (fap === 1) k += 4;
      else if (fap === 2) k += 6;
      // The writer prints the shortest decimal that reads back as the same float32.
      else values[fap - 1] = Math.fround(vals[k++]);
    }
    frames.push({ mask, values });
  }
  return frames;
}

// Minimal PNG reader (8-bit RGB/RGBA, non-interlaced: what stb and chromium write).
function readPng(buf) {
  let pos = 8, w = 0, h = 0, channels = 0;
  const idat = [];
  while (pos < buf.length) {
    const len = buf.readUInt32BE(pos);
    const type = buf.toString('latin1', pos + 4, pos + 8);
    const data = buf.subarray(pos + 8, pos + 8 + len);
    if (type === 'IHDR') {
      w = data.readUInt32BE(0);
      h = data.readUInt32BE(4);
      if (data[8] !== 8 || data[12] !== 0) throw new Error('PNG: only 8-bit non-interlaced');
      channels = { 2: 3, 6: 4 }[data[9]];
      if (!channels) throw new Error(`PNG: colour type ${data[9]}`);
    } else if (type === 'IDAT') {
      idat.push(data);
    }
    pos += 12 + len;
  }
  const raw = zlib.inflateSync(Buffer.concat(idat));
  const stride = w * channels;
  const out = new Uint8Array(w * h * 3);
  let prev = new Uint8Array(stride), cur = new Uint8Array(stride);
  for (let y = 0; y < h; y++) {
    const f = raw[y * (stride + 1)];
    const line = raw.subarray(y * (stride + 1) + 1, (y + 1) * (stride + 1));
    for (let x = 0; x < stride; x++) {
      const a = x >= channels ? cur[x - channels] : 0, b = prev[x];
      const c = x >= channels ? prev[x - channels] : 0;
      let p = line[x];
      if (f === 1) p += a;
      else if (f === 2) p += b;
      else if (f === 3) p += (a + b) >> 1;
      else if (f === 4) {
        const pa = Math.abs(b - c), pb = Math.abs(a - c), pc = Math.abs(a + b - 2 * c);
        p += pa <= pb && pa <= pc ? a : pb <= pc ? b : c;
      }
      cur[x] = p & 255;
    }
    for (let x = 0; x < w; x++)
      for (let k = 0; k < 3; k++) out[(y * w + x) * 3 + k] = cur[x * channels + k];
    [prev, cur] = [cur, prev];
  }
  return { w, h, rgb: out };
}

// The vertex positions of a decoder --dump OBJ (common/src/obj.cpp: %.9g, exact for a float).
function readObjPositions(file) {
  const out = [];
  for (const line of fs.readFileSync(file, 'utf8').split('\n'))
    if (line.startsWith('v ')) out.push(...line.slice(2).trim().split(/\s+/).map(Number));
  return out;
}

// Every FAP of every frame the page recorded against decoder --save-fap: [compared, differ,
// values with a fraction (a transform-coded stream's 1/256 units)].
function compareFaps(got, want) {
  let mismatches = 0, compared = 0, fractional = 0;
  for (let i = 0; i < Math.min(got.length, want.length); i++) {
    if (got[i].index !== i) mismatches++;
    for (let f = 3; f <= 68; f++) {
      if (got[i].mask[f - 1] !== want[i].mask[f - 1]) mismatches++;
      if (!want[i].mask[f - 1]) continue;
      compared++;
      if (!Number.isInteger(want[i].values[f - 1])) fractional++;
      if (got[i].values[f - 1] !== want[i].values[f - 1]) mismatches++;
    }
  }
  return [compared, mismatches, fractional];
}

// The held frame's vertices in the page (decode_worker.js `held`, float32) against the native
// decoder's OBJ of the same frame: every coordinate must be the same float.
async function compareHeld(page, objFile, what) {
  const held = await until(() => page.evaluate(() => window.fapstreamHeld), 30000, 'held vertices');
  const want = readObjPositions(objFile);
  let differ = 0, maxd = 0;
  for (let i = 0; i < want.length; i++) {
    const d = Math.abs(Math.fround(want[i]) - held.positions[i]);
    if (d !== 0) differ++;
    maxd = Math.max(maxd, d);
  }
  check(held.positions.length === want.length && want.length > 0 && differ === 0,
        `${what}: frame ${held.index}, all ${want.length / 3} vertices identical to decoder ` +
        `--dump obj (${differ} coordinates differ, max ${maxd})`);
}

function percentile(v, p) {
  const s = [...v].sort((a, b) => a - b);
  return s.length ? s[Math.min(s.length - 1, Math.max(0, Math.ceil((p / 100) * s.length) - 1))] : 0;
}

const browser = await launchChromium();

try {
  // ---- the model: the Face Cap head's own animation, extracted once (~8 s) ----
  const ex = run(encoderExe, ['--input', glb, '--fdp', fdp, '--fat-source', 'animation',
                              '--extract', path.join(tmp, 'fc'), '--quiet'], 'extract');
  check((await ex.done) === 0, 'Face Cap head extracted');
  const model = ['--fap', path.join(tmp, 'fc/anim.fap'), '--model', path.join(tmp, 'fc')];

  // ---- 1 + 2: exact decode and the rendered frame ----
  const portFile = path.join(tmp, 'port');
  const s1 = await startEncoder([...model, '--listen', '127.0.0.1:0', '--http', '127.0.0.1:0',
                                 '--port-file', portFile], 'enc1', portFile);
  const dec = run(decoderExe, ['--connect', `127.0.0.1:${s1.tcp}`, '--save-fap',
                               path.join(tmp, 'native.fap'), '--stats-json',
                               path.join(tmp, 'native.json'), '--quiet'], 'dec');
  const dump = run(decoderExe, ['--connect', `127.0.0.1:${s1.tcp}`, '--dump', path.join(tmp, 'png'),
                                '--format', 'png', '--size', '320x240', '--frames',
                                String(kHoldFrame + 1), '--quiet'], 'dump');
  const dumpObj = run(decoderExe, ['--connect', `127.0.0.1:${s1.tcp}`, '--dump', path.join(tmp, 'obj'),
                                   '--format', 'obj', '--frames', String(kHoldFrame + 1), '--quiet'],
                      'dump-obj');
  // Small and without MSAA: this page is about decoding, and a software rasteriser busy with
  // large frames slows everything else on the page's main thread.
  const page = await browser.newPage({ viewport: { width: 320, height: 240 } });
  const t0 = Date.now();
  await page.goto(`http://127.0.0.1:${s1.http}/?record=1&aa=0`);
  // The render worker reports its renderer once three.js is loaded there.
  const renderer = await until(() => page.evaluate(() => window.fapstreamRenderer), 30000,
                               'the WebGL renderer');
  check(/SwiftShader|llvmpipe|Mesa/i.test(renderer), `software WebGL renderer: ${renderer}`);
  await until(async () => JSON.parse(await page.textContent('#stats')).state === 'ended', 60000,
              'the page to end the stream');
  const stats = JSON.parse(await page.textContent('#stats'));
  const got = await page.evaluate(() => window.fapstreamFrames);
  const perf1 = await page.evaluate(() => window.fapstreamPerf);
  check((await dec.done) === 0, 'decoder --save-fap finished');
  const want = readFap(path.join(tmp, 'native.fap'));
  const nativeStats = JSON.parse(fs.readFileSync(path.join(tmp, 'native.json'), 'utf8'));
  check(got.length === want.length && got.length === 335,
        `page decoded ${got.length} frames, decoder ${want.length}`);
  const [compared, mismatches] = compareFaps(got, want);
  check(mismatches === 0 && compared > 0,
        `every FAP value identical to decoder --save-fap (${compared} values, ${mismatches} differ)`);
  for (const k of ['frames', 'preamble_bytes'])
    check(stats[k] === nativeStats[k], `stats.${k} = ${stats[k]} (decoder: ${nativeStats[k]})`);
  for (const k of ['fps', 'fap_bits_per_frame', 'fap_kbit_per_s'])
    check(Math.abs(stats[k] - nativeStats[k]) <= 1e-4 * Math.max(1, nativeStats[k]),
          `stats.${k} = ${stats[k].toFixed(3)} (decoder: ${nativeStats[k]})`);
  console.log(`     page load to first rendered frame: ${perf1.firstFrameMs.toFixed(0)} ms ` +
              `(the page ended the stream at ${perf1.marks.ended} ms; ` +
              `test part 1 took ${Date.now() - t0} ms; ` +
              `marks ${JSON.stringify(perf1.marks)})`);
  // The 1 s goal is a benchmark figure (--bench, docs/benchmarks.md), not asserted here: on a
  // shared 2-core runner parsing three.js and decoding the Face Cap head's preamble take longer.
  check(perf1.firstFrameMs > 0, 'a frame was rendered');

  check((await dump.done) === 0, `decoder --dump finished`);
  check((await dumpObj.done) === 0, 'decoder --dump obj finished');
  const nativePng = readPng(fs.readFileSync(path.join(tmp, 'png', `frame_${String(kHoldFrame).padStart(6, '0')}.png`)));
  // Drawn on the page's thread (the default) and in the render worker on an OffscreenCanvas.
  for (const [how, q] of [['page', ''], ['worker', '&draw=worker']]) {
    const shot = await browser.newPage({ viewport: { width: 320, height: 240 } });
    await shot.goto(`http://127.0.0.1:${s1.http}/?hold=${kHoldFrame}&overlay=0${q}`);
    await until(async () => (await shot.evaluate(() => window.fapstreamPerf.renderedFrames)) > 3 &&
                            JSON.parse(await shot.textContent('#stats')).frame === kHoldFrame,
                30000, 'the held frame on screen');
    check((await shot.evaluate(() => window.fapstreamDrawing)) === how, `drawn by the ${how}`);
    const png = await shot.screenshot({ type: 'png' });
    const pagePng = readPng(png);
    fs.writeFileSync(path.join(tmp, `page-${how}.png`), png);
    await compareHeld(shot, path.join(tmp, 'obj', `frame_${String(kHoldFrame).padStart(6, '0')}.obj`),
                      'own animation');
    check(pagePng.w === nativePng.w && pagePng.h === nativePng.h, `image sizes ${pagePng.w}x${pagePng.h}`);
    // The face: pixels the native image does not leave at its background gradient
    // (decoder/src/render/gl.cpp kBackgroundFs: bottom (0.10, 0.11, 0.14) to top (0.36, 0.40, 0.47)).
    let face = 0, diff = 0;
    for (let y = 0; y < nativePng.h; y++) {
      const t = 1 - (y + 0.5) / nativePng.h;
      const bg = [0.10 + 0.26 * t, 0.11 + 0.29 * t, 0.14 + 0.33 * t].map((c) => c * 255);
      for (let x = 0; x < nativePng.w; x++) {
        const i = (y * nativePng.w + x) * 3;
        const n = nativePng.rgb.subarray(i, i + 3);
        if (Math.abs(n[0] - bg[0]) + Math.abs(n[1] - bg[1]) + Math.abs(n[2] - bg[2]) < 24) continue;
        face++;
        diff += (Math.abs(n[0] - pagePng.rgb[i]) + Math.abs(n[1] - pagePng.rgb[i + 1]) +
                 Math.abs(n[2] - pagePng.rgb[i + 2])) / 3;
      }
    }
    const meanDiff = face ? diff / face : Infinity;
    check(face > 0.1 * nativePng.w * nativePng.h && meanDiff < kMaxFaceDiff,
          `frame ${kHoldFrame} (${how}): mean colour difference inside the face ` +
          `${meanDiff.toFixed(2)} (${face} px) < ${kMaxFaceDiff}`);
    await shot.close();
  }
  await page.close();
  s1.enc.kill('SIGTERM');
  check((await s1.enc.done) === 0, 'encoder 1 exited cleanly on SIGTERM');

  // ---- 1b: a transform-coded stream (protocol 6) ----
  // The head driven by a Live Link capture (--weights, 2,028 frames): the encoder codes its FAPs
  // as coefficients of a basis sent in SessionInfo (docs/codec.md "Transform"; the own animation
  // above stays FAP by FAP). The page must reconstruct the FAPs and the mesh as the native
  // decoder does, bit for bit.
  {
    const csv = path.join(root, 'data/livelinkface-csv/S07-001.csv');
    const head = ['--input', glb, '--fdp', fdp, '--weights', csv];
    const st = await startEncoder([...head, '--listen', '127.0.0.1:0', '--http', '127.0.0.1:0',
                                   '--port-file', portFile], 'enc-transform', portFile);
    await until(() => /FAPs (transform-coded|exempt)/.test(log('enc-transform')), 10000, 'the hub log');
    check(/\d+ FAPs transform-coded/.test(log('enc-transform')),
          `the encoder transform-codes the capture: "${log('enc-transform').match(/\d+ FAPs [a-z-]+/)?.[0]}"`);
    const hold = 1000;
    const decT = run(decoderExe, ['--connect', `127.0.0.1:${st.tcp}`, '--save-fap',
                                  path.join(tmp, 'native-t.fap'), '--stats-json',
                                  path.join(tmp, 'native-t.json'), '--quiet'], 'dec-t');
    const objT = run(decoderExe, ['--connect', `127.0.0.1:${st.tcp}`, '--dump', path.join(tmp, 'obj-t'),
                                  '--format', 'obj', '--frames', String(hold + 1), '--quiet'], 'obj-t');
    const pt = await browser.newPage({ viewport: { width: 320, height: 240 } });
    await pt.goto(`http://127.0.0.1:${st.http}/?record=1&aa=0`);
    await until(async () => JSON.parse(await pt.textContent('#stats')).state === 'ended', 90000,
                'the page to end the transform-coded stream');
    const statsT = JSON.parse(await pt.textContent('#stats'));
    const gotT = await pt.evaluate(() => window.fapstreamFrames);
    check((await decT.done) === 0, 'decoder --save-fap finished (transform-coded)');
    const wantT = readFap(path.join(tmp, 'native-t.fap'));
    const nativeT = JSON.parse(fs.readFileSync(path.join(tmp, 'native-t.json'), 'utf8'));
    check(gotT.length === wantT.length && gotT.length === 2028,
          `transform-coded: page decoded ${gotT.length} frames, decoder ${wantT.length}`);
    const [comparedT, differT, fracT] = compareFaps(gotT, wantT);
    check(differT === 0 && comparedT > 0 && fracT > comparedT / 2,
          `transform-coded: every FAP value identical to decoder --save-fap (${comparedT} values, ` +
          `${fracT} with a fraction, ${differT} differ)`);
    for (const k of ['frames', 'preamble_bytes'])
      check(statsT[k] === nativeT[k], `transform-coded: stats.${k} = ${statsT[k]} (decoder: ${nativeT[k]})`);
    check(Math.abs(statsT.fap_bits_per_frame - nativeT.fap_bits_per_frame) <= 1e-4 * nativeT.fap_bits_per_frame,
          `transform-coded: stats.fap_bits_per_frame = ${statsT.fap_bits_per_frame.toFixed(3)} ` +
          `(decoder: ${nativeT.fap_bits_per_frame})`);
    await pt.close();
    const ph = await browser.newPage({ viewport: { width: 320, height: 240 } });
    await ph.goto(`http://127.0.0.1:${st.http}/?hold=${hold}&overlay=0&aa=0`);
    check((await objT.done) === 0, 'decoder --dump obj finished (transform-coded)');
    await compareHeld(ph, path.join(tmp, 'obj-t', `frame_${String(hold).padStart(6, '0')}.obj`),
                      'transform-coded');
    await ph.close();
    st.enc.kill('SIGTERM');
    check((await st.enc.done) === 0, 'encoder (transform-coded) exited cleanly on SIGTERM');
  }

  // ---- 3: a token refusal; a restart of the encoder on the same port ----
  const s2 = await startEncoder([...model, '--http', '127.0.0.1:0', '--port-file', portFile,
                                 '--token', 'sesame', '--realtime', '--loop'], 'enc2', portFile);
  const bad = await browser.newPage();
  await bad.goto(`http://127.0.0.1:${s2.http}/?token=wrong`);
  await until(async () => JSON.parse(await bad.textContent('#stats')).state === 'refused', 30000,
              'the refusal');
  const msg = await bad.textContent('#message');
  check(/bad token/.test(msg) && (await bad.isVisible('#message')), `refusal shown: "${msg}"`);
  const live = await browser.newPage({ viewport: { width: 320, height: 240 } });
  await live.goto(`http://127.0.0.1:${s2.http}/?token=sesame&aa=0`);
  await until(async () => JSON.parse(await live.textContent('#stats')).frames > 30, 30000, 'frames');
  const connections = await live.evaluate(() => window.fapstreamPerf.connections);
  s2.enc.kill('SIGTERM');
  await s2.enc.done;
  await until(async () => JSON.parse(await live.textContent('#stats')).state !== 'streaming',
              30000, 'the page to see the encoder go');
  const s3 = await startEncoder([...model, '--http', `127.0.0.1:${s2.http}`, '--port-file',
                                 portFile, '--token', 'sesame', '--realtime', '--loop'],
                                'enc3', portFile);
  await until(async () => {
    const s = JSON.parse(await live.textContent('#stats'));
    const n = await live.evaluate(() => window.fapstreamPerf.connections);
    return n > connections && s.state === 'streaming' && s.frames > 10;
  }, 30000, 'the page to reconnect');
  check(true, 'the page reconnected to the restarted encoder and streams again');
  check(JSON.parse(await bad.textContent('#stats')).state === 'refused',
        'the refused page stayed refused (no reconnect loop)');
  await bad.close();
  await live.close();
  if (bench) {
    // Frame times at the display rate with the head animating (30 fps stream, looping): with
    // MSAA (aa=1), the default (no MSAA on a software GL), at two sizes, drawn on the page and
    // in the render worker. No other page is open (each page draws at the display rate, on
    // the same two cores).
    for (const [w, h, q] of [[640, 480, '&aa=1'], [640, 480, ''], [320, 240, ''],
                             [640, 480, '&draw=worker'], [320, 240, '&draw=worker']]) {
      const p = await browser.newPage({ viewport: { width: w, height: h } });
      await p.goto(`http://127.0.0.1:${s3.http}/?token=sesame${q}`);
      await until(async () => JSON.parse(await p.textContent('#stats')).frames > 30, 15000, 'frames');
      await p.evaluate(() => { window.fapstreamPerf.frameIntervalsMs.length = 0; });
      await new Promise((r) => setTimeout(r, 5000));
      const iv = await p.evaluate(() => window.fapstreamPerf.frameIntervalsMs);
      console.log(`     render ${w}x${h}${q}: ${(iv.length / 5).toFixed(1)} fps, frame time ` +
                  `p50 ${percentile(iv, 50).toFixed(2)} ms p99 ${percentile(iv, 99).toFixed(2)} ms`);
      await p.close();
    }
  }
  if (bench) {
    // WASM decode per frame: the page's module decoding a recorded stream (no deformation,
    // then with the FAT applied), 20 passes.
    // In a page of the web root that draws nothing (a script file shown as text).
    const wp = await browser.newPage({ viewport: { width: 320, height: 240 } });
    await wp.goto(`http://127.0.0.1:${s3.http}/fapstream.js`);
    const r = await wp.evaluate(async () => {
      const { FapClient, loadModule } = await import('./fapstream.js');
      const m = await loadModule(new URL('./wasm/fapstream.mjs', location.href).href);
      const ws = new WebSocket(`ws://${location.host}/ws`);
      ws.binaryType = 'arraybuffer';
      const msgs = [];
      const rec = new FapClient(m, { token: 'sesame' });
      await new Promise((ok) => { ws.onopen = () => ws.send(rec.hello()); ws.onmessage = (e) => {
        msgs.push(new Uint8Array(e.data));
        if (msgs.length > 400) { ws.close(); ok(); } }; });
      const out = {};
      for (const deform of [false, true]) {
        let frames = 0, ms = 0;
        for (let pass = 0; pass < 20; pass++) {
          const c = new FapClient(m, { token: 'sesame', deform });
          let k = 0;
          for (; k < msgs.length && msgs[k][0] !== 7; k++) await c.feed(msgs[k]);
          const t = performance.now();
          for (; k < msgs.length; k++) {
            if (msgs[k][0] !== 7) continue;
            // One message per drain, so every frame is decoded (and deformed) on its own.
            await c.feed(msgs[k]);
            frames++;
          }
          ms += performance.now() - t;
          c.close();
        }
        out[deform ? 'deform' : 'decode'] = (ms * 1000) / frames;
      }
      return out;
    });
    console.log(`     WASM per frame: decode ${r.decode.toFixed(1)} us, decode + FAT + normals ` +
                `${r.deform.toFixed(1)} us (Face Cap head, 4368 vertices)`);
    await wp.close();
  }
  s3.enc.kill('SIGTERM');
  await s3.enc.done;

  if (bench) {
    // Page load to first rendered frame, 5 loads each: the built-in face (joy.fap) and the
    // Face Cap head.
    for (const [name, args] of [['built-in face, joy.fap', ['--fap', path.join(root, 'data/xface/Faps/joy.fap')]],
                                ['Face Cap head', model]]) {
      const s = await startEncoder([...args, '--http', '127.0.0.1:0', '--port-file', portFile,
                                    '--realtime', '--loop'], 'enc-bench', portFile);
      const times = [];
      let marks = null;
      for (let i = 0; i < 5; i++) {
        const p = await browser.newPage({ viewport: { width: 640, height: 480 } });
        await p.goto(`http://127.0.0.1:${s.http}/`);
        await until(() => p.evaluate(() => window.fapstreamPerf.firstFrameMs), 30000, 'first frame');
        const perf = await p.evaluate(() => window.fapstreamPerf);
        times.push(perf.firstFrameMs);
        marks = perf.marks;
        await p.close();
      }
      console.log(`     first frame, ${name}: median ${percentile(times, 50).toFixed(0)} ms ` +
                  `(${times.map((t) => t.toFixed(0)).join(', ')}); last marks ${JSON.stringify(marks)}`);
      s.enc.kill('SIGTERM');
      await s.enc.done;
    }
  }
} catch (e) {
  console.log(`FAIL ${e.stack ?? e}`);
  failures++;
} finally {
  await browser.close();
  for (const c of children) if (c.exitCode === null && c.signalCode === null) c.kill('SIGKILL');
}
if (failures) {
  console.log(`viewer_test: ${failures} failed; logs in ${tmp}`);
  process.exit(1);
}
fs.rmSync(tmp, { recursive: true, force: true });
console.log('viewer_test: all passed');
