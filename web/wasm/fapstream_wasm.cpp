// The page's decoder: protocol/'s StreamClient (framing, CRC, SessionInfo, preamble, the FAP
// codecs) and decoder/'s FaceAnimator (missing-FAP rules + FAT deformation + normals),
// compiled to WebAssembly by web/wasm/build-wasm, behind a C API the page calls
// (web/fapstream.js). One decoder object per connection; every pointer it returns points into
// the WASM heap and stays valid until the next call on that object.
//
// Units: FAP values in their own FAP units (as FapFrame), positions in model units.
#include <emscripten/emscripten.h>

#include <cstdint>
#include <cstring>
#include <memory>
#include <span>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream {

namespace {

struct Decoder {
  explicit Decoder(Hello h) : client(std::move(h), "websocket"), hello(client.hello_bytes()) {}
  StreamClient client;
  Bytes hello;
  std::unique_ptr<FaceModel> model;  // copied from the client once the preamble is in
  std::unique_ptr<FaceAnimator> animator;
  DecodedFrame frame;
  std::array<float, kNumFaps> values{};  // the popped frame's FAPs (0 where not in the mask)
  std::array<std::uint8_t, kNumFaps> mask{};
  std::string text;  // last string returned
};

}  // namespace
}  // namespace fapstream

using fapstream::Decoder;

extern "C" {

// A decoder whose Hello asks for `higher` (1: model + FDPs + FAT first) with `token` (UTF-8,
// `token_len` bytes, <= 256). Never null.
EMSCRIPTEN_KEEPALIVE Decoder* fs_new(int higher, const char* token, int token_len) {
  fapstream::Hello h;
  h.mode = higher ? fapstream::ClientMode::kHigher : fapstream::ClientMode::kLower;
  h.token.assign(token, static_cast<std::size_t>(token_len));
  return new Decoder(std::move(h));
}
EMSCRIPTEN_KEEPALIVE void fs_delete(Decoder* d) { delete d; }

// The framed Hello to send first (one WebSocket message).
EMSCRIPTEN_KEEPALIVE const std::uint8_t* fs_hello(Decoder* d) { return d->hello.data(); }
EMSCRIPTEN_KEEPALIVE int fs_hello_size(Decoder* d) { return static_cast<int>(d->hello.size()); }

// A buffer of `size` bytes on the WASM heap for the page to copy input into (fs_free it).
EMSCRIPTEN_KEEPALIVE std::uint8_t* fs_alloc(int size) {
  return new std::uint8_t[static_cast<std::size_t>(size > 0 ? size : 1)];
}
EMSCRIPTEN_KEEPALIVE void fs_free(std::uint8_t* p) { delete[] p; }

// Bytes received from the encoder. Returns 1, or 0 once the stream has failed (fs_error).
// Builds the animator as soon as the preamble is complete.
EMSCRIPTEN_KEEPALIVE int fs_feed(Decoder* d, const std::uint8_t* p, int size) {
  const bool ok = d->client.feed({p, static_cast<std::size_t>(size)});
  if (ok && !d->animator && d->client.model()) {
    try {
      d->model = std::make_unique<fapstream::FaceModel>(*d->client.model());
      d->animator = std::make_unique<fapstream::FaceAnimator>(*d->model);
    } catch (const std::exception& e) {
      d->model.reset();
      return 0;
    }
  }
  return ok ? 1 : 0;
}

// StreamClient::State: 0 await SessionInfo, 1 preamble, 2 streaming, 3 ended, 4 failed.
EMSCRIPTEN_KEEPALIVE int fs_state(Decoder* d) { return static_cast<int>(d->client.state()); }
EMSCRIPTEN_KEEPALIVE const char* fs_error(Decoder* d) {
  d->text = d->client.error();
  return d->text.c_str();
}
// The server's Error code (1 version mismatch, 2 bad token, ...), 0 when it sent none.
EMSCRIPTEN_KEEPALIVE int fs_server_error_code(Decoder* d) {
  const auto& e = d->client.server_error();
  return e ? static_cast<int>(e->code) : 0;
}
EMSCRIPTEN_KEEPALIVE const char* fs_server_error_text(Decoder* d) {
  const auto& e = d->client.server_error();
  d->text = e ? e->text : "";
  return d->text.c_str();
}
// The connection ended: 1 when the stream was complete (EndOfStream, counts matching).
EMSCRIPTEN_KEEPALIVE int fs_finish(Decoder* d) { return d->client.finish() ? 1 : 0; }

// SessionInfo (valid from state 1 on): fps, frame count (0 = live), vertex count.
EMSCRIPTEN_KEEPALIVE double fs_fps(Decoder* d) {
  return d->client.session_info() ? d->client.session_info()->fps : 0;
}
EMSCRIPTEN_KEEPALIVE int fs_frame_count(Decoder* d) {
  return d->client.session_info() ? static_cast<int>(d->client.session_info()->frame_count) : 0;
}
EMSCRIPTEN_KEEPALIVE int fs_frames_skipped(Decoder* d) {
  return static_cast<int>(d->client.frames_skipped());
}
// Bytes received per message type 1..8, frame headers included.
EMSCRIPTEN_KEEPALIVE double fs_bytes_by_type(Decoder* d, int type) {
  if (type < 1 || type > fapstream::kMaxMsgType) return 0;
  return static_cast<double>(d->client.bytes_by_message()[static_cast<std::size_t>(type)]);
}

// The model (once the animator exists): vertex count, triangles (3 u32 each), and the
// deformed positions / normals of the last fs_pop (3 f32 per vertex; the neutral face before).
EMSCRIPTEN_KEEPALIVE int fs_model_ready(Decoder* d) { return d->animator ? 1 : 0; }
EMSCRIPTEN_KEEPALIVE int fs_vertex_count(Decoder* d) {
  return d->model ? static_cast<int>(d->model->mesh.vertex_count()) : 0;
}
EMSCRIPTEN_KEEPALIVE int fs_triangle_count(Decoder* d) {
  return d->model ? static_cast<int>(d->model->mesh.triangles.size()) : 0;
}
EMSCRIPTEN_KEEPALIVE const void* fs_triangles(Decoder* d) {
  return d->model ? d->model->mesh.triangles.data() : nullptr;
}
EMSCRIPTEN_KEEPALIVE const float* fs_positions(Decoder* d) {
  return d->animator ? &d->animator->positions()[0].x : nullptr;
}
EMSCRIPTEN_KEEPALIVE const float* fs_normals(Decoder* d) {
  return d->animator ? &d->animator->normals()[0].x : nullptr;
}

// Takes the next decoded frame: returns 1 and (with `deform`) runs the FAT on it, or 0 when
// none is pending. Its index and FAPs: fs_frame_index, fs_frame_values (68 f32, FAP n at
// n-1, 0 where not in the mask), fs_frame_mask (68 bytes, 1 = in the frame).
EMSCRIPTEN_KEEPALIVE int fs_pop(Decoder* d, int deform) {
  if (!d->client.pop_frame(d->frame)) return 0;
  for (int i = 0; i < fapstream::kNumFaps; ++i) {
    const bool in = d->frame.frame.mask.test(static_cast<std::size_t>(i));
    d->mask[static_cast<std::size_t>(i)] = in ? 1 : 0;
    d->values[static_cast<std::size_t>(i)] =
        in ? d->frame.frame.value[static_cast<std::size_t>(i)] : 0.f;
  }
  if (deform && d->animator) {
    const glm::vec3* ht = d->frame.head_translation ? &*d->frame.head_translation : nullptr;
    d->animator->update(d->frame.frame, ht);
  }
  return 1;
}
// Decoded frames waiting to be popped.
EMSCRIPTEN_KEEPALIVE int fs_pending(Decoder* d) {
  return static_cast<int>(d->client.pending_frames());
}
// Runs the FAT on the last popped frame (when fs_pop was told not to).
EMSCRIPTEN_KEEPALIVE void fs_deform_current(Decoder* d) {
  if (!d->animator) return;
  const glm::vec3* ht = d->frame.head_translation ? &*d->frame.head_translation : nullptr;
  d->animator->update(d->frame.frame, ht);
}
EMSCRIPTEN_KEEPALIVE double fs_frame_index(Decoder* d) { return d->frame.index; }
EMSCRIPTEN_KEEPALIVE double fs_frame_send_time_us(Decoder* d) {
  return static_cast<double>(d->frame.send_time_us);
}
EMSCRIPTEN_KEEPALIVE const float* fs_frame_values(Decoder* d) { return d->values.data(); }
EMSCRIPTEN_KEEPALIVE const std::uint8_t* fs_frame_mask(Decoder* d) { return d->mask.data(); }
// Viseme (FAP 1) and expression (FAP 2) fields of the popped frame, packed
// select1 | select2 << 8 | blend << 16 | def << 24, and select1 | intensity1 << 6 |
// select2 << 12 | intensity2 << 18 | init_face << 24 | def << 25.
EMSCRIPTEN_KEEPALIVE int fs_frame_viseme(Decoder* d) {
  const auto& v = d->frame.frame.viseme;
  return v.select1 | v.select2 << 8 | v.blend << 16 | v.def << 24;
}
EMSCRIPTEN_KEEPALIVE int fs_frame_expression(Decoder* d) {
  const auto& e = d->frame.frame.expression;
  return e.select1 | e.intensity1 << 6 | e.select2 << 12 | e.intensity2 << 18 | e.init_face << 24 |
         e.def << 25;
}

}  // extern "C"
