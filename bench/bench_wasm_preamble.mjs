// The page's WASM decoder on a real stream's preamble (docs/benchmarks.md §13): the Face Cap
// head's Model, Fdps and Fat messages as `encoder --listen` sends them, fed to the page's
// module (build/web/wasm/fapstream.mjs through web/fapstream.js, as the page does) in node,
// one fresh node process per run so that the first decode is cold (V8 compiles the module
// with its baseline compiler, Liftoff, and moves a function to optimised code, TurboFan, only
// once that function has run long enough, and only from its next call on).
//
//   node bench/bench_wasm_preamble.mjs BUILD_DIR [--runs 5] [--decodes 4]
//        [--fat-source animation|shapes] [--wasm PATH/fapstream.mjs] [--stream FILE]
//
// Prints, per run, the ms of each decode of the Model and the Fat message (`FapClient.feed`:
// the copy into the WASM heap, framing and CRC, the decode; the Fat's also includes what
// fs_feed does once the preamble is complete, copying the model and building the FaceAnimator,
// which the page waits for too), then cold (the first decode of each run) and warm (the
// others) medians and minima: on a shared machine the minimum is the steadiest figure. The stream is recorded
// once per FAT source into BUILD_DIR/test-tmp/bench-wasm/ (an encoder start-up with the
// analysis: ~10-20 s) and reused; --stream names another recording (raw TCP bytes).
import { spawn, spawnSync } from 'node:child_process';
import fs from 'node:fs';
import net from 'node:net';
import path from 'node:path';
import { createRequire } from 'node:module';
import { fileURLToPath, pathToFileURL } from 'node:url';

import { parseArgs } from '../tests/web/harness.mjs';

const here = path.dirname(fileURLToPath(import.meta.url));
const root = path.resolve(here, '..');
const { argv, opt, build } = parseArgs();
const wasmUrl = pathToFileURL(path.resolve(opt('--wasm', path.join(build, 'web/wasm/fapstream.mjs')))).href;
// The page's script as the build serves it (build/web has no package.json to type it).
const clientUrl = pathToFileURL(path.join(build, 'web/fapstream.js')).href;

async function load() {
  // Debian's emcc 3.1.6 writes an ES module whose node path still uses CommonJS globals.
  globalThis.__dirname = path.dirname(fileURLToPath(wasmUrl));
  globalThis.require = createRequire(import.meta.url);
  const { FapClient, splitMessages } = await import(clientUrl);
  const { default: createFapstream } = await import(wasmUrl);
  // The bytes handed over (node's fetch has no file: URLs); compiled as the page's are.
  const m = await createFapstream({ wasmBinary: fs.readFileSync(fileURLToPath(wasmUrl).replace(/\.mjs$/, '.wasm')) });
  return { FapClient, splitMessages, m };
}

// ---- child: one process, `decodes` decodes of the recorded preamble, times as JSON ----
if (argv.includes('--child')) {
  const { FapClient, splitMessages, m } = await load();
  const msgs = splitMessages(new Uint8Array(fs.readFileSync(opt('--stream'))));
  const out = [];
  for (let i = 0; i < Number(opt('--decodes', '4')); i++) {
    const c = new FapClient(m, { deform: false });
    for (const msg of msgs) {
      if (msg[0] === 7) break;
      if (!(await c.feed(msg))) throw new Error(`decode failed: ${c.error()}`);
    }
    if (!m._fs_model_ready(c.d)) throw new Error('the preamble did not complete');
    out.push({ model: c.timings.feed_4, fat: c.timings.feed_6 });
    c.close();
  }
  process.stdout.write(JSON.stringify(out));
  process.exit(0);
}

// ---- parent: record the stream once, then run the children ----
const source = opt('--fat-source', 'animation');
const dir = path.join(build, 'test-tmp/bench-wasm');
fs.mkdirSync(dir, { recursive: true });
const stream = path.resolve(opt('--stream', path.join(dir, `facecap-${source}.bin`)));

async function record() {
  const portFile = path.join(dir, 'port');
  fs.rmSync(portFile, { force: true });
  const logFd = fs.openSync(path.join(dir, 'encoder.log'), 'w');
  const enc = spawn(path.join(build, 'encoder/encoder'),
                    ['--input', path.join(root, 'data/threejs-facecap/facecap_decoded.glb'),
                     '--fdp', path.join(root, 'examples/facecap/facecap.fdp'),
                     '--fat-source', source, '--listen', '127.0.0.1:0', '--port-file', portFile,
                     '--quiet'], { stdio: ['ignore', logFd, logFd] });
  const exited = new Promise((r) => enc.on('exit', r));
  try {
    // The encoder writes the port file once it listens (after its analysis).
    const deadline = Date.now() + 300000;
    while (!fs.existsSync(portFile) || fs.readFileSync(portFile, 'utf8').trim() === '') {
      if (enc.exitCode !== null) throw new Error(`encoder exited: ${fs.readFileSync(path.join(dir, 'encoder.log'), 'utf8')}`);
      if (Date.now() > deadline) throw new Error('encoder did not listen within 300 s');
      await new Promise((r) => setTimeout(r, 100));
    }
    const { FapClient, m } = await load();
    const hello = new FapClient(m).hello();
    const bytes = await new Promise((resolve, reject) => {
      const chunks = [];
      const sock = net.connect(Number(fs.readFileSync(portFile, 'utf8')), '127.0.0.1', () =>
        sock.write(hello));
      // Everything up to the first FapFrame: SessionInfo, Model, Fdps, Fat.
      sock.on('data', (d) => {
        chunks.push(d);
        const all = Buffer.concat(chunks);
        for (let pos = 0; all.length - pos >= 9;) {
          const len = all.readUInt32LE(pos + 1);
          if (all[pos] === 7) {
            sock.destroy();
            resolve(all.subarray(0, pos));
            return;
          }
          pos += 9 + len;
        }
      });
      sock.on('error', reject);
      sock.on('close', () => reject(new Error('the encoder closed before the first frame')));
    });
    fs.writeFileSync(stream, bytes);
  } finally {
    enc.kill('SIGTERM');
    await exited;
  }
}
if (!fs.existsSync(stream)) await record();

const runs = Number(opt('--runs', '5'));
const decodes = Number(opt('--decodes', '4'));
const uptime = () => fs.readFileSync('/proc/loadavg', 'utf8').split(' ').slice(0, 3).join(' ');
const sizes = {};
{
  const { splitMessages } = await import(clientUrl);
  for (const msg of splitMessages(new Uint8Array(fs.readFileSync(stream)))) sizes[msg[0]] = msg.length - 9;
}
console.log(`stream ${path.relative(process.cwd(), stream)}: Model ${sizes[4]} B, Fat ${sizes[6]} B; ` +
            `module ${path.relative(process.cwd(), fileURLToPath(wasmUrl))}; load ${uptime()}`);
const cold = { model: [], fat: [] }, warm = { model: [], fat: [] };
for (let r = 0; r < runs; r++) {
  const child = spawnSync(process.execPath, [fileURLToPath(import.meta.url), build, '--child',
                          '--stream', stream, '--decodes', String(decodes),
                          '--wasm', fileURLToPath(wasmUrl)], { encoding: 'utf8' });
  if (child.status !== 0) throw new Error(`run ${r}: ${child.stderr}`);
  const t = JSON.parse(child.stdout);
  t.forEach((d, i) => {
    for (const k of ['model', 'fat']) (i === 0 ? cold : warm)[k].push(d[k]);
  });
  console.log(`run ${r}: Fat ${t.map((d) => d.fat.toFixed(1)).join(', ')} ms; ` +
              `Model ${t.map((d) => d.model.toFixed(1)).join(', ')} ms`);
}
const median = (v) => {
  const s = [...v].sort((a, b) => a - b);
  return s.length ? (s.length % 2 ? s[(s.length - 1) / 2] : (s[s.length / 2 - 1] + s[s.length / 2]) / 2) : NaN;
};
const fmt = (v) => `median ${median(v).toFixed(1)} min ${Math.min(...v).toFixed(1)}`;
console.log(`Fat: cold ${fmt(cold.fat)} ms, warm ${fmt(warm.fat)} ms; ` +
            `Model: cold ${fmt(cold.model)} ms, warm ${fmt(warm.model)} ms; load ${uptime()}`);
