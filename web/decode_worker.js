// The viewer's stream decoder, in a module worker: opens the WebSocket, feeds every message to
// the WASM decoder (fapstream.js) and sends the deformed frames to whoever draws them: the render
// worker (render_worker.js, over a MessageChannel: the page transferred its canvas there as an
// OffscreenCanvas) or, without OffscreenCanvas, the page itself. Started by index.html at once,
// so the preamble is fetched and decoded while three.js loads and the GL program compiles in
// the drawing thread (docs/web.md).
//
// The worker's URL carries the page's parameters (token, ws, record, hold). The page's first
// message says where frames go: drawer { port } (the render worker's MessageChannel port), or
// drawer {} (the page). Messages to the page ({ type, ... }):
//   mark     { key, at }                 a timing mark, at = timeOrigin + now() (ms, epoch)
//   state    { state, refusal, message } connection state; message: text to show, or ''
//   open     {}                          a WebSocket opened (the page counts connections)
//   record   { frames: [{ index, values, mask, viseme, expression }] }  (record=1)
//   held     { index, positions }        (hold=N) the held frame's deformed vertices, once
//   stats    { stats }                   the decoder's figures
//   closed   { timings }                 the preamble messages' decode times (ms, by type)
// To the drawer (the port or the page):
//   model    { vertexCount, index, positions, normals }  the neutral mesh (Uint32Array,
//            Float32Array x2, transferred)
//   frame    { index, positions, normals, stats }  a deformed frame to show (buffers from the
//            pool, transferred: the drawer gives them back with `release`)
// From the drawer: release { positions, normals } (a shown frame's buffers).
import { FapClient, State, loadModule } from './fapstream.js';

const params = new URLSearchParams(self.location.search);
const token = params.get('token') ?? '';
const wsPath = params.get('ws') ?? '/ws';
const record = params.get('record') === '1';
const hold = params.has('hold') ? Number(params.get('hold')) : -1;

const post = (m, transfer = []) => self.postMessage(m, transfer);
// Where model and frames go: the render worker's port, or the page (set by the page's first
// message, which is posted right after the worker is created: here before any stream message).
let drawer = null;
let setDrawer;
const drawerPromise = new Promise((r) => { setDrawer = r; });
const toDrawer = (m, transfer) => drawer.postMessage(m, transfer);
const mark = (key) => post({ type: 'mark', key, at: performance.timeOrigin + performance.now() });
const kRefusals = { 1: 'version mismatch', 2: 'bad token', 3: 'too many clients',
                    6: 'unsupported mode' };

const modulePromise = loadModule(new URL('./wasm/fapstream.mjs', import.meta.url).href);
modulePromise.then(() => mark('wasm'), (e) => {
  post({ type: 'state', state: 'error', refusal: String(e),
         message: `Could not load the decoder: ${e}` });
});

// Two buffer pairs go back and forth with the page: a frame is copied out of the WASM heap
// only into a free pair, and while the page holds both, the newest deformed frame waits in the
// heap (the page shows the latest frame; older ones are not copied at all).
let client = null;
let free = [];
let waiting = false;  // a deformed frame is in the heap, not yet posted
let vertexCount = 0;

function stats() {
  return client ? { ...client.stats(), frames_skipped: client.framesSkipped() } : null;
}

function sendFrame() {
  if (!client || !free.length) return;
  const { positions, normals } = free.pop();
  positions.set(client.positions());
  normals.set(client.normals());
  waiting = false;
  toDrawer({ type: 'frame', index: shownIndex, positions, normals, stats: stats() },
           [positions.buffer, normals.buffer]);
}

function onRelease(m) {
  if (m?.type !== 'release') return;
  // Buffers of an earlier mesh (a reconnect may bring another model) are dropped.
  if (m.positions.length !== 3 * vertexCount) return;
  free.push({ positions: m.positions, normals: m.normals });
  if (waiting) sendFrame();
}

self.onmessage = (e) => {
  const m = e.data;
  if (m?.type === 'drawer') {
    drawer = m.port ?? self;
    if (m.port) m.port.onmessage = (ev) => onRelease(ev.data);
    setDrawer();
  } else {
    onRelease(m);
  }
};

let shownIndex = -1;
let retryMs = 500;
let statsPosted = 0;

function connect() {
  post({ type: 'state', state: 'connecting', refusal: '', message: '' });
  const url = `${self.location.protocol === 'https:' ? 'wss' : 'ws'}://${self.location.host}${wsPath}`;
  const ws = new WebSocket(url);
  ws.binaryType = 'arraybuffer';
  let c = null;
  let state = 'connecting';
  let refusal = '';
  const setState = (s, message = '') => {
    if (s === state && !message) return;
    state = s;
    post({ type: 'state', state, refusal, message });
  };
  let records = [];
  let chain = Promise.all([modulePromise, drawerPromise]).then(([module]) => {
    if (client) client.close();  // the previous connection's decoder
    c = new FapClient(module, { higher: true, token, deform: hold < 0 });
    client = c;
    shownIndex = -1;
    c.onModel = (model) => {
      mark('model');
      vertexCount = model.vertexCount;
      const n = 3 * vertexCount;
      free = [{ positions: new Float32Array(n), normals: new Float32Array(n) },
              { positions: new Float32Array(n), normals: new Float32Array(n) }];
      const positions = new Float32Array(c.positions());
      const normals = new Float32Array(c.normals());
      toDrawer({ type: 'model', vertexCount, index: model.index, positions, normals },
               [model.index.buffer, positions.buffer, normals.buffer]);
    };
    c.onFrame = (f) => {
      mark('first_frame');
      if (record) records.push({ index: f.index, values: Array.from(f.values),
                                 mask: Array.from(f.mask), viseme: f.viseme,
                                 expression: f.expression });
      if (hold >= 0) {
        if (f.index !== hold || shownIndex >= 0) return;
        c.deformCurrent();
        // For tests: the held frame's vertices, against the native decoder's dump.
        post({ type: 'held', index: f.index, positions: new Float32Array(c.positions()) });
      }
      shownIndex = f.index;
      waiting = true;
    };
    return true;
  }, () => false);
  ws.onopen = () => {
    setState('handshake');
    mark('open');
    post({ type: 'open' });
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
      if (records.length) {
        post({ type: 'record', frames: records });
        records = [];
      }
      if (waiting) sendFrame();
      // The page's figures, when the frames (which carry them) go to the render worker.
      if (drawer !== self && performance.now() - statsPosted >= 200) {
        statsPosted = performance.now();
        post({ type: 'stats', stats: stats() });
      }
      const s = c.state();
      if (s === State.kPreamble) setState('preamble');
      if (s === State.kStreaming) setState('streaming');
      if (!fed) {
        const code = c.serverErrorCode();
        refusal = code ? `${kRefusals[code] ?? 'error ' + code}: ${c.serverErrorText()}` : c.error();
        setState(kRefusals[code] ? 'refused' : 'error',
                 kRefusals[code] ? `The encoder refused this viewer (${refusal}).` +
                                   (code === 2 ? ' Add ?token=... to the page URL.' : '')
                                 : '');
        ws.close();
      }
      return fed;
    });
  };
  ws.onclose = () => {
    mark('closed');
    chain.then(() => {
      if (!c || client !== c) return;
      post({ type: 'stats', stats: stats() });
      post({ type: 'closed', timings: c.timings });
      if (state === 'refused') return;  // a refusal is final: reconnecting would be refused again
      if (c.state() === State.kEnded && c.finish()) {
        setState('ended');
        mark('ended');
        return;
      }
      // The encoder went away (restart, network): try again, backing off to 5 s.
      setState('disconnected');
      setTimeout(connect, retryMs);
      retryMs = Math.min(retryMs * 2, 5000);
    });
  };
}

connect();
