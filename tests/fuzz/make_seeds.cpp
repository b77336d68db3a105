// Writes the seed corpora of the fuzz targets into OUT/<target>/ (default tests/fuzz/corpus):
// valid inputs made by the project's own encoders (protocol messages, codec payloads of the
// Xface joy.fap clip, sessions recorded from EncoderSession, the FAT/PC2/OBJ/FDP writers, a
// tiny glTF) plus two Xface .fap clips and tests/common/golden/small.fat copied as they are.
// One command rebuilds the committed corpus:
//   fuzz_make_seeds [OUT]        (reads the Xface clips from FAPSTREAM_DATA_DIR)
#include <algorithm>
#include <bit>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <string>
#include <vector>

#include "decoder/test_models.hpp"
#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fat_file.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/common/pc2.hpp"
#include "fapstream/encoder/livelink_packet.hpp"
#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/preamble.hpp"
#include "fapstream/protocol/session.hpp"
#include "websocket_codec.hpp"

namespace fapstream {
namespace {

std::string g_out;

void put(const std::string& target, const std::string& name, const Bytes& b) {
  make_dirs(g_out + "/" + target);
  write_file_atomic(g_out + "/" + target + "/" + name, b);
}
void put(const std::string& target, const std::string& name, const std::string& s) {
  put(target, name, Bytes(s.begin(), s.end()));
}
Bytes cat(std::initializer_list<Bytes> parts) {
  Bytes out;
  for (const Bytes& p : parts) out.insert(out.end(), p.begin(), p.end());
  return out;
}
void u16(Bytes& b, unsigned v) {
  b.push_back(static_cast<std::uint8_t>(v));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}
void be32(Bytes& b, std::uint32_t v) {
  for (int i = 3; i >= 0; --i) b.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void be_f32(Bytes& b, float f) {
  std::uint32_t v;
  std::memcpy(&v, &f, 4);
  be32(b, v);
}

// Splits a framed stream into the stream_client harness's records [u8 type][u16 len][payload].
Bytes to_records(const Bytes& framed) {
  FrameParser p(Direction::kToDecoder);
  p.feed(framed);
  Bytes out;
  Message m;
  while (p.pop(m) == FrameParser::Result::kMessage) {
    if (m.payload.size() > 0xffff) throw Error("record too large for the harness");
    out.push_back(static_cast<std::uint8_t>(m.type));
    u16(out, static_cast<unsigned>(m.payload.size()));
    out.insert(out.end(), m.payload.begin(), m.payload.end());
  }
  return out;
}

CodecParams params_for(CodecId codec, int quant, int intra, const std::bitset<kNumFaps>& mask) {
  CodecParams p;
  p.codec = codec;
  p.fap_quant = quant;
  p.intra_period = intra;
  p.mask = mask;
  return p;
}

// The fap_codec harness header: codec (+ flags), quant, intra period, 9 mask bytes.
Bytes codec_header(const CodecParams& p, std::uint8_t flags = 0) {
  Bytes b = {static_cast<std::uint8_t>((p.codec == CodecId::kMpeg4 ? 1 : 0) | flags),
             static_cast<std::uint8_t>(p.fap_quant - 1)};
  u16(b, static_cast<unsigned>(p.intra_period - 1));
  for (int i = 0; i < 9; ++i) {
    std::uint8_t byte = 0;
    for (int k = 0; k < 8; ++k)
      if (i * 8 + k < kNumFaps && p.mask.test(static_cast<std::size_t>(i * 8 + k))) byte |= 1u << k;
    b.push_back(byte);
  }
  return b;
}

// Appends the fap_codec harness's frame records of `frames` coded with `p` (intra every 5th):
// u8 intra, u16 length, payload.
void append_codec_frames(Bytes& seed, const CodecParams& p, const std::vector<FapFrame>& frames) {
  FapFrameEncoder enc(p);
  Bytes out;
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const bool intra = enc.encode(frames[k], k % 5 == 0, out);
    seed.push_back(intra ? 1 : 0);
    u16(seed, static_cast<unsigned>(out.size()));
    seed.insert(seed.end(), out.begin(), out.end());
  }
}

std::string base64(const Bytes& in) {
  static const char* t = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < in.size(); i += 3) {
    const std::uint32_t n = (in[i] << 16) | (i + 1 < in.size() ? in[i + 1] << 8 : 0) |
                            (i + 2 < in.size() ? in[i + 2] : 0);
    out += t[n >> 18 & 63];
    out += t[n >> 12 & 63];
    out += i + 1 < in.size() ? t[n >> 6 & 63] : '=';
    out += i + 2 < in.size() ? t[n & 63] : '=';
  }
  return out;
}
void put_floats(Bytes& b, std::initializer_list<float> fs) {
  for (float f : fs) {
    std::uint8_t x[4];
    std::memcpy(x, &f, 4);
    b.insert(b.end(), x, x + 4);
  }
}

// One triangle with a morph target and a TRS + weights animation (as in import_test.cpp).
Bytes gltf_buffer() {
  Bytes buf;
  put_floats(buf, {0, 0, 0, 1, 0, 0, 0, 1, 0});
  put_floats(buf, {0, 0, 1, 0, 0, 1, 0, 0, 1});
  for (std::uint8_t i : {0, 1, 2, 0}) {
    buf.push_back(i);
    buf.push_back(0);
  }
  put_floats(buf, {0, 1});
  put_floats(buf, {0, 1});
  put_floats(buf, {0, 0, 0, 1, 0, 0});
  const float s = std::sqrt(0.5f);
  put_floats(buf, {0, 0, 0, 1, 0, 0, s, s});
  return buf;
}
std::string gltf_json(const std::string& buffer) {
  return R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],
"nodes":[{"name":"root","scale":[2,2,2],"children":[1]},{"name":"face","mesh":0}],
"meshes":[{"name":"tri","primitives":[{"attributes":{"POSITION":0},"indices":2,"targets":[{"POSITION":1}]}],"weights":[0]}],
"buffers":[)" +
         buffer + R"(],
"bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":72},{"buffer":0,"byteOffset":72,"byteLength":6},{"buffer":0,"byteOffset":80,"byteLength":72}],
"accessors":[{"bufferView":0,"byteOffset":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
{"bufferView":0,"byteOffset":36,"componentType":5126,"count":3,"type":"VEC3"},
{"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"},
{"bufferView":2,"byteOffset":0,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[1]},
{"bufferView":2,"byteOffset":8,"componentType":5126,"count":2,"type":"SCALAR"},
{"bufferView":2,"byteOffset":16,"componentType":5126,"count":2,"type":"VEC3"},
{"bufferView":2,"byteOffset":40,"componentType":5126,"count":2,"type":"VEC4"}],
"animations":[{"samplers":[{"input":3,"output":4},{"input":3,"output":5,"interpolation":"STEP"},{"input":3,"output":6}],
"channels":[{"sampler":0,"target":{"node":1,"path":"weights"}},{"sampler":1,"target":{"node":1,"path":"translation"}},{"sampler":2,"target":{"node":1,"path":"rotation"}}]}]})";
}
Bytes glb(const std::string& json, const Bytes& bin) {
  std::string j = json;
  while (j.size() % 4) j += ' ';
  Bytes b2 = bin;
  while (b2.size() % 4) b2.push_back(0);
  Bytes out = {'g', 'l', 'T', 'F'};
  auto le32 = [&](std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  };
  le32(2);
  le32(static_cast<std::uint32_t>(12 + 8 + j.size() + 8 + b2.size()));
  le32(static_cast<std::uint32_t>(j.size()));
  le32(0x4E4F534A);  // JSON
  out.insert(out.end(), j.begin(), j.end());
  le32(static_cast<std::uint32_t>(b2.size()));
  le32(0x004E4942);  // BIN
  out.insert(out.end(), b2.begin(), b2.end());
  return out;
}

void run(const std::string& data) {
  const FaceModel model = test::make_grid_model();
  FaceModel full = model;
  full.fat = test::random_fat(model, 7, {3, 4, 5, 19, 20, 23, 25, 53}, true);
  const auto nv = static_cast<std::uint32_t>(model.mesh.positions.size());
  const std::string xface = data + "/xface/Faps";
  const FapSequence joy = read_fap_file(xface + "/joy.fap");
  std::vector<FapFrame> frames(joy.frames.begin(), joy.frames.begin() + 12);

  // ---- file readers ----
  for (const char* clip : {"joy.fap", "anger.fap"})
    put("fap_file", std::string("xface_") + clip, read_text_file(xface + "/" + clip));
  FapSequence small;
  small.name = "grid";
  small.fps = 30;
  small.frames.assign(frames.begin(), frames.begin() + 4);
  small.frames[1].set(1, 0.f);
  small.frames[1].viseme = {3, 7, 40, 1};
  small.frames[2].set(2, 0.f);
  small.frames[2].expression = {1, 30, 4, 10, 0, 1};
  for (int k = 0; k < 4; ++k) small.head_translation.push_back({0.1f * k, 0.f, -0.5f});
  put("fap_file", "own_head_translation.fap", format_fap(small));
  put("fdp_map", "grid.fdp", format_fdp_map(model.fdps));
  put("fdp_map", "comments.fdp", "# FDP map\r\n2.1 12   # chin\n\n3.5 7\n9.15 60\n");
  put("obj", "grid.obj", format_obj(model.mesh));
  put("obj", "mediapipe_canonical_face.obj",
      read_text_file(data + "/mediapipe-canonical-face/canonical_face_model.obj"));
  put("obj", "groups.obj",
      "# two groups, a quad, negative and slashed indices\nmtllib x.mtl\ng skin\nv 0 0 0\n"
      "v 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvt 0 0\nvn 0 0 1\nusemtl m\ns off\nf 1/1/1 2/1/1 3/1/1 "
      "4/1/1\n"
      "o eye\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf -3//1 -2//1 -1//1\nl 1 2\n");
  PointCache pc;
  pc.points = nv;
  pc.start_frame = 1;
  pc.sample_rate = 1;
  for (int s = 0; s < 3; ++s)
    for (const glm::vec3& p : model.mesh.positions)
      pc.positions.push_back(p + glm::vec3(0, 0, 0.01f * s));
  put("pc2", "grid.pc2", encode_pc2(pc));
  PointCache tiny = pc;
  tiny.points = 2;
  tiny.positions.resize(4);
  put("pc2", "tiny.pc2", encode_pc2(tiny));
  Bytes mdd;
  be32(mdd, 3);
  be32(mdd, 4);
  for (int f = 0; f < 3; ++f) be_f32(mdd, static_cast<float>(f) / 30.f);
  for (int f = 0; f < 3; ++f)
    for (int p = 0; p < 4; ++p) {
      be_f32(mdd, static_cast<float>(p));
      be_f32(mdd, 0.5f * static_cast<float>(f));
      be_f32(mdd, -1.f);
    }
  put("mdd", "tiny.mdd", mdd);
  put("fat", "grid.fat", encode_fat(full.fat, nv));
  put("fat", "small.fat",
      read_binary_file(std::string(FAPSTREAM_SOURCE_DIR_FOR_SEEDS) +
                       "/tests/common/golden/small.fat"));
  const Bytes buf = gltf_buffer();
  put("gltf", "tri.gltf",
      gltf_json(R"({"byteLength":152,"uri":"data:application/octet-stream;base64,)" + base64(buf) +
                "\"}"));
  put("gltf", "tri.glb", glb(gltf_json(R"({"byteLength":152})"), buf));

  // ---- Live Link Face UDP packets: the phone's test vector (docs/livelink.md) with 60 more
  // values, and the same header alone (no face tracked) ----
  {
    LiveLinkPacket p;
    p.device_id = "1EACAA6D-D06B-4A50-9463-283791062EB9";
    p.subject = "Ahmeds_iPhone";
    p.frame = 1095835;
    p.subframe = std::bit_cast<float>(0x3eb0cb80u);
    p.has_face = true;
    p.values.fill(0.1f);
    p.values[0] = std::bit_cast<float>(0x3e7a4b77u);
    p.values[52] = 0.25f;  // HeadYaw
    put("livelink_packet", "phone_full", encode_livelink_packet(p));
    p.has_face = false;
    put("livelink_packet", "phone_no_face", encode_livelink_packet(p));
  }

  // ---- WebSocket (tests/fuzz/websocket.cpp): a browser's upgrade request, a static-file
  // request, and a client stream (a masked Hello split in two frames, a ping, a close) ----
  put("websocket", "upgrade",
      "\x80GET /ws?token=ab HTTP/1.1\r\nHost: 127.0.0.1:8080\r\nUpgrade: websocket\r\n"
      "Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
      "Sec-WebSocket-Version: 13\r\n\r\n");
  put("websocket", "get_file", "\x80GET /wasm/fapstream.wasm HTTP/1.1\r\nHost: x\r\n\r\n");
  {
    const Bytes hello = frame_message(MsgType::kHello, encode_hello(Hello{}));
    Bytes s = {6};
    ws::append_client_frame(s, ws::Opcode::kBinary, std::span(hello).first(5), {1, 2, 3, 4}, false);
    ws::append_client_frame(s, ws::Opcode::kPing, Bytes{'p'}, {5, 6, 7, 8});
    ws::append_client_frame(s, ws::Opcode::kContinuation, std::span(hello).subspan(5),
                            {9, 9, 9, 9});
    ws::append_client_frame(s, ws::Opcode::kClose, ws::close_payload(1000, "bye"), {0, 1, 0, 1});
    put("websocket", "client_stream", s);
  }

  // ---- codec ----
  std::bitset<kNumFaps> mask;
  for (const FapFrame& f : frames) mask |= f.mask;
  for (CodecId codec : {CodecId::kFapstream, CodecId::kMpeg4})
    for (int quant : {1, 5}) {
      const CodecParams p = params_for(codec, quant, 5, mask);
      Bytes seed = codec_header(p);
      append_codec_frames(seed, p, frames);
      put("fap_codec", std::string(codec_name(codec)) + "_q" + std::to_string(quant) + "_joy",
          seed);
    }
  {  // widest ranges and a predictor on every FAP (each from the one before, gain 1.0)
    CodecParams p = params_for(CodecId::kFapstream, 1, 5, mask);
    Bytes seed = codec_header(p, 2 | 4);
    int prev = 0;
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      const auto i = static_cast<std::size_t>(fap - 1);
      if (!mask.test(i)) continue;
      p.intra_max[i] = p.inter_max[i] = kMaxRange;
      if (prev) {
        p.predict[i] = FapPredictor{{static_cast<std::uint8_t>(prev), 0}, {256, 0}};
        seed.push_back(32);  // 32 x 8 = 256
      }
      prev = fap;
    }
    append_codec_frames(seed, p, frames);
    put("fap_codec", "fapstream_q1_joy_predicted", seed);
  }
  {  // a transform of the first 4 masked FAPs: 10 FAP units per level each, ranges 1000
    CodecParams p = params_for(CodecId::kFapstream, 1, 5, mask);
    Bytes seed = codec_header(p, 8);
    seed.push_back(3);  // 1 + 3 FAPs
    for (int fap = 3; fap <= kNumFaps && p.transform.faps.size() < 4; ++fap)
      if (mask.test(static_cast<std::size_t>(fap - 1)))
        p.transform.faps.push_back(static_cast<std::uint8_t>(fap));
    const std::size_t n = p.transform.faps.size();
    for (std::size_t j = 0; j < n; ++j)
      for (std::size_t k = 0; k < n; ++k) {
        p.transform.basis.push_back(j == k ? 10 * 256 : 0);
        p.transform.analysis.push_back(j == k ? 0.1 : 0.0);
        u16(seed, j == k ? 10u : 0u);
      }
    for (const std::uint8_t fap : p.transform.faps) {
      p.intra_max[fap - 1u] = p.inter_max[fap - 1u] = 1000;
      u16(seed, 999);
      u16(seed, 999);
    }
    append_codec_frames(seed, p, frames);
    put("fap_codec", "fapstream_transform", seed);
  }
  {  // FAPs 1 and 2 (viseme, expression) in the mask
    std::bitset<kNumFaps> m2 = mask;
    m2.set(0);
    m2.set(1);
    for (CodecId codec : {CodecId::kFapstream, CodecId::kMpeg4}) {
      const CodecParams p = params_for(codec, 2, 3, m2);
      FapFrameEncoder enc(p);
      Bytes seed = codec_header(p), out;
      for (const FapFrame& f0 : small.frames) {
        const bool intra = enc.encode(f0, false, out);
        seed.push_back(intra ? 1 : 0);
        u16(seed, static_cast<unsigned>(out.size()));
        seed.insert(seed.end(), out.begin(), out.end());
      }
      put("fap_codec", std::string(codec_name(codec)) + "_viseme", seed);
    }
  }

  // ---- messages and sessions, recorded from EncoderSession ----
  ServerConfig cfg;
  cfg.codec = params_for(CodecId::kFapstream, 1, 4, mask);
  fit_ranges(cfg.codec, frames);  // as the encoder: SessionInfo carries ranges and predictors
  fit_predictors(cfg.codec, frames);
  cfg.fps = 25;
  cfg.frame_count = 6;
  cfg.has_head_translation = true;
  const auto preamble = build_preamble(full);
  for (ClientMode mode : {ClientMode::kLower, ClientMode::kHigher}) {
    for (CodecId codec : {CodecId::kFapstream, CodecId::kMpeg4}) {
      ServerConfig c = cfg;
      c.codec.codec = codec;
      fit_predictors(c.codec, frames);  // none for mpeg4
      EncoderSession s(c, &full, preamble);
      Hello h;
      h.mode = mode;
      Bytes out;
      s.on_received(frame_message(MsgType::kHello, encode_hello(h)), out);
      for (std::uint32_t k = 0; k < 6; ++k) {
        const glm::vec3 t(0.f, 0.01f * static_cast<float>(k), 0.f);
        s.append_frame(k, frames[k], &t, 1000 * k, out);
      }
      s.append_end_of_stream(out);
      const std::string name = std::string(mode == ClientMode::kHigher ? "higher_" : "lower_") +
                               std::string(codec_name(codec));
      // stream_client: records, chunk 8 (byte0 = 7 << 2 | higher bit); raw, chunk 64.
      const std::uint8_t hb = mode == ClientMode::kHigher ? 1 : 0;
      put("stream_client", name + "_records",
          cat({Bytes{static_cast<std::uint8_t>(7 << 2 | hb)}, to_records(out)}));
      if (codec == CodecId::kFapstream)
        put("stream_client", name + "_raw",
            cat({Bytes{static_cast<std::uint8_t>(63 << 2 | 2 | hb)}, out}));
      if (mode == ClientMode::kHigher && codec == CodecId::kFapstream)
        put("messages", "stream_to_decoder", cat({Bytes{0x80 | 31}, out}));
    }
  }
  // Late join: a live session whose first frames are inter (skipped until the intra one).
  {
    ServerConfig c = cfg;
    c.frame_count = 0;
    c.has_head_translation = false;
    EncoderSession s(c, nullptr, nullptr);
    Bytes out;
    s.on_received(frame_message(MsgType::kHello, encode_hello(Hello{})), out);
    for (std::uint32_t k = 8; k < 12; ++k) s.append_frame(k, frames[k], nullptr, 5000 + k, out);
    s.append_error(ErrorCode::kShuttingDown, "server shutting down", out);
    put("stream_client", "live_shutdown_records", cat({Bytes{3 << 2}, to_records(out)}));
  }
  Hello hello;
  hello.mode = ClientMode::kHigher;
  hello.token = "s3cret";
  put("messages", "stream_to_encoder",
      cat({Bytes{0xC0 | 3}, frame_message(MsgType::kHello, encode_hello(hello))}));
  const SessionInfo info = make_session_info(cfg, &full);
  SessionInfo transformed = info;  // protocol 6: a transform of the first 3 masked FAPs
  for (int fap = 3; fap <= kNumFaps && transformed.codec.transform.faps.size() < 3; ++fap)
    if (transformed.codec.mask.test(static_cast<std::size_t>(fap - 1))) {
      transformed.codec.transform.faps.push_back(static_cast<std::uint8_t>(fap));
      transformed.codec.intra_max[static_cast<std::size_t>(fap - 1)] = 700;
      transformed.codec.inter_max[static_cast<std::size_t>(fap - 1)] = 90;
    }
  transformed.codec.predict.fill(FapPredictor{});
  transformed.codec.transform.basis = {2560, 0, 0, -1280, 2560, 0, 300000, 7, 5120};
  FapFrameEncoder enc(cfg.codec);
  FapFrameMessage fm;
  fm.index = 3;
  fm.send_time_us = 123456;
  fm.intra = enc.encode(frames[0], true, fm.payload);
  fm.head_translation = glm::vec3(0.f, 0.1f, 0.f);
  const std::vector<std::pair<MsgType, Bytes>> payloads = {
      {MsgType::kHello, encode_hello(hello)},
      {MsgType::kSessionInfo, encode_session_info(info)},
      {MsgType::kError, encode_error({ErrorCode::kBadToken, "the token does not match"})},
      {MsgType::kModel, encode_model(full.mesh, full.fapu.ES0)},
      {MsgType::kFdps, encode_fdps(full.fdps)},
      {MsgType::kFat, encode_fat_message(full.fat, nv, full.mesh.triangles, full.fapu)},
      {MsgType::kFapFrame, encode_fap_frame(fm)},
      {MsgType::kEndOfStream, encode_end_of_stream({6})},
  };
  // preamble: byte 0 even - Model, odd - Fat (bit 1: the stated vertex count and triangles
  // must be those of make_builtin_face(2000), 2027 vertices).
  put("preamble", "model", cat({Bytes{0}, encode_model(full.mesh, full.fapu.ES0)}));
  // Mode 1 decodes without triangles: the seed is coded without them too.
  put("preamble", "fat", cat({Bytes{1}, encode_fat_message(full.fat, nv, {}, full.fapu)}));
  {
    const FaceModel b = make_builtin_face(2000).model;
    const auto n = static_cast<std::uint32_t>(b.mesh.positions.size());
    put("preamble", "builtin_model", cat({Bytes{0}, encode_model(b.mesh, b.fapu.ES0)}));
    put("preamble", "builtin_fat",
        cat({Bytes{3}, encode_fat_message(b.fat, n, b.mesh.triangles, b.fapu)}));
    // Protocol 5: a Fat payload with a basis (each table's first entry at its top border, as
    // morph targets), so the fuzzer starts inside the basis decoder too.
    std::vector<MorphTarget> targets;
    for (const FatTable& t : b.fat.tables) {
      if (t.meshes.empty()) continue;
      const FatMeshEntry& e = t.meshes[0];
      std::vector<std::pair<std::uint32_t, glm::vec3>> rows;
      for (std::size_t i = 0; i < e.vertices.size(); ++i)
        rows.emplace_back(e.vertices[i],
                          fat_eval(e, i, float(e.borders.back()), b.fapu.unit_of_fap(t.fap)));
      std::sort(rows.begin(), rows.end(),
                [](const auto& x, const auto& y) { return x.first < y.first; });
      MorphTarget mt;
      for (const auto& [v, d] : rows) mt.vertices.push_back(v), mt.offsets.push_back(d);
      targets.push_back(std::move(mt));
    }
    if (!targets.empty())
      put("preamble", "builtin_fat_basis",
          cat({Bytes{3}, encode_fat_message(b.fat, n, b.mesh.triangles, b.fapu, {}, targets)}));
  }
  for (const auto& [type, p] : payloads)
    put("messages", "payload_" + std::string(msg_type_name(type)),
        cat({Bytes{static_cast<std::uint8_t>(static_cast<int>(type) - 1)}, p}));
  put("messages", "payload_SessionInfo_transform",
      cat({Bytes{static_cast<std::uint8_t>(static_cast<int>(MsgType::kSessionInfo) - 1)},
           encode_session_info(transformed)}));
  // Protocol 9: trained priors after the basis, some in every family.
  SessionInfo primed = transformed;
  primed.codec.priors.assign(kTrainedContexts, 0);
  for (std::size_t i = 0; i < kTrainedContexts; i += 7)
    primed.codec.priors[i] = static_cast<std::uint8_t>(1 + (i * 13) % kMaxPriorIndex);
  put("messages", "payload_SessionInfo_priors",
      cat({Bytes{static_cast<std::uint8_t>(static_cast<int>(MsgType::kSessionInfo) - 1)},
           encode_session_info(primed)}));
}

}  // namespace
}  // namespace fapstream

int main(int argc, char** argv) {
  fapstream::g_out =
      argc > 1 ? argv[1] : std::string(FAPSTREAM_SOURCE_DIR_FOR_SEEDS) + "/tests/fuzz/corpus";
  try {
    fapstream::run(FAPSTREAM_DATA_DIR);
  } catch (const std::exception& e) {
    std::fprintf(stderr, "fuzz_make_seeds: %s\n", e.what());
    return 1;
  }
  std::printf("seeds written to %s\n", fapstream::g_out.c_str());
  return 0;
}
