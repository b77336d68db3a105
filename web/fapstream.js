// The page's stream decoder: the project's own protocol/ + deformation compiled to
// WebAssembly (wasm/fapstream.mjs, built by web/wasm/build-wasm), driven one fapstream
// message at a time. No DOM and no WebSocket here, so Node runs it too (tests/web).
//
// Model and Fat payloads (protocol 5 and 6) are range-coded by the project's own coder, which is
// part of the WASM build: every message, the preamble included, goes straight to the WASM
// side and is decoded exactly as the native decoder does (docs/web.md).

const kFapFrame = 7;
const kFrameHeader = 9;
const kFapFrameOverhead = 9 + 15;        // frame header + FapFrame fields (docs/protocol.md)

export const State = Object.freeze({
  kAwaitSessionInfo: 0, kPreamble: 1, kStreaming: 2, kEnded: 3, kFailed: 4,
});

// Loads the WASM module (one per page). `url`: of fapstream.mjs.
export async function loadModule(url = './wasm/fapstream.mjs') {
  const { default: createFapstream } = await import(url);
  return createFapstream();
}

// One connection's decoder. Feed it every binary message in order (feed() is async: await
// it, or chain it, before the next). Frames come out through `onFrame(frame)` with
// { index, intra, values: Float32Array(68) (FAP n at n-1), mask: Uint8Array(68), viseme,
// expression, send_time_us }.
export class FapClient {
  constructor(module, { higher = true, token = '', deform = true } = {}) {
    this.m = module;
    const tok = new TextEncoder().encode(token);
    const p = this.m._fs_alloc(tok.length);
    this.m.HEAPU8.set(tok, p);
    this.d = this.m._fs_new(higher ? 1 : 0, p, tok.length);
    this.m._fs_free(p);
    this.deform = deform;
    this.fapPayloadBytes = 0;
    this.framesDecoded = 0;
    this.onFrame = null;
    this.onModel = null;
    this.modelSeen = false;
    this.timings = {};  // ms spent decoding each preamble message, by type
  }

  close() {
    if (this.d) this.m._fs_delete(this.d);
    this.d = 0;
  }

  // The framed Hello (send it as the first binary message).
  hello() {
    const p = this.m._fs_hello(this.d);
    return this.m.HEAPU8.slice(p, p + this.m._fs_hello_size(this.d));
  }

  // Copies `bytes` into the WASM heap, calls f(ptr, length), frees.
  withHeap(bytes, f) {
    const p = this.m._fs_alloc(bytes.length);
    this.m.HEAPU8.set(bytes, p);
    try {
      return f(p, bytes.length);
    } finally {
      this.m._fs_free(p);
    }
  }

  // One fapstream message (one WebSocket message). Returns false once the stream failed.
  async feed(msg) {
    if (!this.d) return false;
    const type = msg.length >= kFrameHeader ? msg[0] : 0;
    if (type === kFapFrame && msg.length >= kFrameHeader + 15) {
      const flags = msg[kFrameHeader + 12];
      this.fapPayloadBytes += msg.length - kFapFrameOverhead - (flags & 2 ? 12 : 0);
    }
    const t = performance.now();
    const ok = this.withHeap(msg, (p, n) => this.m._fs_feed(this.d, p, n)) === 1;
    if (type !== kFapFrame) this.timings[`feed_${type}`] = performance.now() - t;
    if (!this.modelSeen && this.m._fs_model_ready(this.d)) {
      this.modelSeen = true;
      if (this.onModel) this.onModel(this.model());
    }
    this.drain();
    return ok;
  }

  // Pops every decoded frame; deforms only the last one (what is shown): the session's
  // frames all carry the full session mask, so skipping the hold of earlier ones changes
  // nothing (docs/web.md).
  drain() {
    for (;;) {
      const last = this.m._fs_pending(this.d) <= 1;
      if (!this.m._fs_pop(this.d, this.deform && last ? 1 : 0)) break;
      this.framesDecoded++;
      if (this.onFrame) this.onFrame(this.frame());
    }
  }

  frame() {
    const d = this.d;
    const vp = this.m._fs_frame_values(d) >> 2;
    const mp = this.m._fs_frame_mask(d);
    return {
      index: this.m._fs_frame_index(d),
      values: this.m.HEAPF32.slice(vp, vp + 68),
      mask: this.m.HEAPU8.slice(mp, mp + 68),
      viseme: this.m._fs_frame_viseme(d),
      expression: this.m._fs_frame_expression(d),
      send_time_us: this.m._fs_frame_send_time_us(d),
    };
  }

  // The received mesh (once the preamble is in): { vertexCount, index: Uint32Array }.
  model() {
    const d = this.d;
    const t = this.m._fs_triangle_count(d);
    const tp = this.m._fs_triangles(d) >> 2;
    return { vertexCount: this.m._fs_vertex_count(d), index: this.m.HEAPU32.slice(tp, tp + 3 * t) };
  }

  // Views of the current deformed positions and normals (3 floats per vertex). Views of the
  // WASM heap: use them at once (a later call may grow the heap and detach them).
  positions() {
    const p = this.m._fs_positions(this.d) >> 2;
    return this.m.HEAPF32.subarray(p, p + 3 * this.m._fs_vertex_count(this.d));
  }
  normals() {
    const p = this.m._fs_normals(this.d) >> 2;
    return this.m.HEAPF32.subarray(p, p + 3 * this.m._fs_vertex_count(this.d));
  }

  // Deforms the frame last passed to onFrame (with deform: false, to show a chosen frame).
  deformCurrent() { this.m._fs_deform_current(this.d); }

  state() { return this.m._fs_state(this.d); }
  error() { return this.m.UTF8ToString(this.m._fs_error(this.d)); }
  serverErrorCode() { return this.m._fs_server_error_code(this.d); }
  serverErrorText() { return this.m.UTF8ToString(this.m._fs_server_error_text(this.d)); }
  finish() { return this.m._fs_finish(this.d) === 1; }
  fps() { return this.m._fs_fps(this.d); }
  frameCount() { return this.m._fs_frame_count(this.d); }
  framesSkipped() { return this.m._fs_frames_skipped(this.d); }
  bytesByType(t) { return this.m._fs_bytes_by_type(this.d, t); }

  // The decoder's stats keys (decoder --stats-json): frames, fps (the stream's), FAP payload
  // bits per frame and kbit/s, preamble bytes (Model + Fdps + Fat, frame headers included).
  stats() {
    const frames = this.framesDecoded;
    // Six significant digits, as decoder --stats-json prints it (a .fap's 30 is 29.9999987 as
    // the f64 the encoder derives from its header).
    const fps = Number(this.fps().toPrecision(6));
    const bits = frames ? (this.fapPayloadBytes * 8) / frames : 0;
    return {
      frames,
      fps,
      fap_bits_per_frame: bits,
      fap_kbit_per_s: (bits * fps) / 1000,
      preamble_bytes: this.bytesByType(4) + this.bytesByType(5) + this.bytesByType(6),
    };
  }
}

// Splits a byte stream of framed fapstream messages ([u8 type][u32 len][u32 crc][payload])
// into messages (for Node tests that recorded a TCP stream). A partial tail is returned last.
export function splitMessages(bytes) {
  const out = [];
  let pos = 0;
  while (bytes.length - pos >= kFrameHeader) {
    const len = new DataView(bytes.buffer, bytes.byteOffset + pos).getUint32(1, true);
    if (bytes.length - pos - kFrameHeader < len) break;
    out.push(bytes.subarray(pos, pos + kFrameHeader + len));
    pos += kFrameHeader + len;
  }
  if (pos < bytes.length) out.push(bytes.subarray(pos));
  return out;
}
