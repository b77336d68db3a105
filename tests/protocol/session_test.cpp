#include <gtest/gtest.h>

#include <algorithm>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/crc32.hpp"
#include "fapstream/protocol/preamble.hpp"
#include "fapstream/protocol/session.hpp"
#include "test_util.hpp"

namespace fapstream {
namespace {

using B = std::vector<std::uint8_t>;

struct Stream {
  B bytes;  // everything the encoder sent
  std::vector<FapFrame> reference;
};

ServerConfig config_for(const FapSequence& seq, CodecId codec) {
  ServerConfig c;
  c.token = "secret";
  c.codec.codec = codec;
  c.codec.fap_quant = 2;
  c.codec.intra_period = 25;
  c.codec.mask = sequence_mask(seq);
  c.fps = seq.fps;
  c.frame_count = static_cast<std::uint32_t>(seq.frames.size());
  c.has_head_translation = true;
  return c;
}

// Runs a whole session for one client and returns the bytes sent to it.
Stream run_session(const FapSequence& seq, CodecId codec, ClientMode mode, const FaceModel* model) {
  const ServerConfig cfg = config_for(seq, codec);
  auto pre = model ? build_preamble(*model) : nullptr;
  EncoderSession s(cfg, model, pre);
  StreamClient c(Hello{kProtocolVersion, mode, "secret"});
  Stream out;
  s.on_received(c.hello_bytes(), out.bytes);
  EXPECT_EQ(s.state(), EncoderSession::State::kStreaming) << s.close_reason();
  for (std::uint32_t k = 0; k < seq.frames.size(); ++k) {
    const glm::vec3 ht(0.001f * k, 0, -0.5f);
    s.append_frame(k, seq.frames[k], &ht, 1000 + k, out.bytes);
  }
  s.append_end_of_stream(out.bytes);
  out.reference = reconstruct_sequence(cfg.codec, seq.frames);
  return out;
}

TEST(Session, LowerModeStreamDecodesExactly) {
  const FapSequence seq = testing_util::synthetic_sequence(80);
  for (CodecId codec : {CodecId::kMpeg4, CodecId::kFapstream}) {
    const Stream st = run_session(seq, codec, ClientMode::kLower, nullptr);
    StreamClient c(Hello{kProtocolVersion, ClientMode::kLower, "secret"});
    // Feed in odd-sized chunks, as a socket would deliver them.
    for (std::size_t i = 0; i < st.bytes.size(); i += 13) {
      ASSERT_TRUE(
          c.feed(std::span(st.bytes).subspan(i, std::min<std::size_t>(13, st.bytes.size() - i))))
          << c.error();
    }
    ASSERT_TRUE(c.finish()) << c.error();
    ASSERT_TRUE(c.session_info().has_value());
    EXPECT_EQ(c.session_info()->codec.codec, codec);
    EXPECT_EQ(c.session_info()->frame_count, 80u);
    EXPECT_EQ(c.model(), nullptr);
    EXPECT_EQ(c.frames_decoded(), 80u);
    EXPECT_EQ(*c.end_of_stream_count(), 80u);
    DecodedFrame d;
    for (std::uint32_t k = 0; k < 80; ++k) {
      ASSERT_TRUE(c.pop_frame(d));
      EXPECT_EQ(d.index, k);
      EXPECT_EQ(d.send_time_us, 1000u + k);
      EXPECT_EQ(d.intra, k % 25 == 0);
      ASSERT_TRUE(d.head_translation.has_value());
      EXPECT_EQ(d.head_translation->x, 0.001f * k);
      for (int fap = 3; fap <= kNumFaps; ++fap) {
        if (st.reference[k].has(fap)) {
          ASSERT_EQ(d.frame.get(fap), st.reference[k].get(fap)) << k;
        }
      }
      EXPECT_TRUE(d.frame.viseme == st.reference[k].viseme);
    }
    EXPECT_FALSE(c.pop_frame(d));
    std::uint64_t sum = 0;
    for (auto b : c.bytes_by_message()) sum += b;
    EXPECT_EQ(sum, st.bytes.size());
    EXPECT_EQ(c.bytes_by_message(MsgType::kEndOfStream), 9u + 4u);
    EXPECT_EQ(c.bytes_by_message(MsgType::kModel), 0u);
  }
}

// A server frames the payloads code_preamble decoded (the hub codes its model once): the same
// bytes as coding the reconstruction again, and they decode to that reconstruction.
TEST(Session, PreambleFromCodedPayloadsEqualsRecodingTheReconstruction) {
  const CodedPreamble coded = code_preamble(testing_util::small_model());
  const auto once = build_preamble(coded.model, coded.model_payload, coded.fat_payload);
  EXPECT_EQ(*once, *build_preamble(coded.model));
  const FaceModel again = reconstruct_preamble(coded.model);
  EXPECT_EQ(again.mesh.positions, coded.model.mesh.positions);
  ASSERT_EQ(again.fat.tables.size(), coded.model.fat.tables.size());
  EXPECT_GT(coded.fat_payload.size(), 0u);
}

TEST(Session, HigherModeCarriesTheModel) {
  const FapSequence seq = testing_util::synthetic_sequence(30);
  // The encoder streams its reconstruction, which the decoder gets bit for bit.
  const FaceModel model = reconstruct_preamble(testing_util::small_model());
  const Stream st = run_session(seq, CodecId::kFapstream, ClientMode::kHigher, &model);
  StreamClient c(Hello{kProtocolVersion, ClientMode::kHigher, "secret"});
  ASSERT_TRUE(c.feed(st.bytes)) << c.error();
  ASSERT_TRUE(c.finish()) << c.error();
  ASSERT_NE(c.model(), nullptr);
  EXPECT_EQ(c.model()->mesh.positions, model.mesh.positions);
  EXPECT_EQ(c.model()->mesh.triangles, model.mesh.triangles);
  EXPECT_EQ(c.model()->fdps.points, model.fdps.points);
  EXPECT_EQ(c.model()->fapu.MW0, 0.6);
  ASSERT_EQ(c.model()->fat.tables.size(), 2u);
  EXPECT_EQ(c.model()->fat.tables[1].rigids[0].first_vertex, 36u);
  EXPECT_EQ(c.model()->fat.tables[0].meshes[0].vertices, model.fat.tables[0].meshes[0].vertices);
  EXPECT_EQ(c.model()->fat.tables[0].meshes[0].displacements,
            model.fat.tables[0].meshes[0].displacements);
  EXPECT_EQ(c.session_info()->vertex_count, 72u);
  EXPECT_GT(c.bytes_by_message(MsgType::kModel), 9u);
  EXPECT_GT(c.bytes_by_message(MsgType::kFat), 9u);
  EXPECT_EQ(c.bytes_by_message(MsgType::kFdps), 9u + 2 + 3 * 6);
  EXPECT_EQ(c.frames_decoded(), 30u);
}

TEST(Session, FatBeforeModelIsRefused) {
  // Protocol 4 predicts the FAT over the Model's triangles: a Fat ahead of its Model is an
  // error, not a FAT decoded without them.
  const FapSequence seq = testing_util::synthetic_sequence(3);
  const FaceModel model = reconstruct_preamble(testing_util::small_model());
  const Stream st = run_session(seq, CodecId::kFapstream, ClientMode::kHigher, &model);
  std::vector<B> frames;  // u8 type, u32 length, u32 CRC, payload
  for (std::size_t at = 0; at + 9 <= st.bytes.size();) {
    const std::size_t len = st.bytes[at + 1] | (st.bytes[at + 2] << 8) | (st.bytes[at + 3] << 16) |
                            (std::size_t{st.bytes[at + 4]} << 24);
    frames.emplace_back(st.bytes.begin() + std::ptrdiff_t(at),
                        st.bytes.begin() + std::ptrdiff_t(at + 9 + len));
    at += 9 + len;
  }
  auto of_type = [&](int type) {
    return std::find_if(frames.begin(), frames.end(), [&](const B& f) { return f[0] == type; });
  };
  ASSERT_NE(of_type(4), frames.end());
  ASSERT_NE(of_type(6), frames.end());
  std::iter_swap(of_type(4), of_type(6));
  B swapped;
  for (const B& f : frames) swapped.insert(swapped.end(), f.begin(), f.end());
  StreamClient c(Hello{kProtocolVersion, ClientMode::kHigher, "secret"});
  EXPECT_FALSE(c.feed(swapped));
  EXPECT_NE(c.error().find("Fat before Model"), std::string::npos) << c.error();
}

TEST(Session, RefusalsAreErrorMessages) {
  const FapSequence seq = testing_util::synthetic_sequence(3);
  const ServerConfig cfg = config_for(seq, CodecId::kFapstream);
  auto expect_refused = [&](const B& hello, ErrorCode code, ClientMode mode) {
    EncoderSession s(cfg, nullptr, nullptr);
    B out;
    s.on_received(hello, out);
    EXPECT_EQ(s.state(), EncoderSession::State::kClosed);
    StreamClient c(Hello{kProtocolVersion, mode, ""});
    EXPECT_FALSE(c.feed(out));
    ASSERT_TRUE(c.server_error().has_value());
    EXPECT_EQ(c.server_error()->code, code) << c.server_error()->text;
    EXPECT_NE(c.error().find("server error"), std::string::npos) << c.error();
  };
  expect_refused(StreamClient(Hello{kProtocolVersion, ClientMode::kLower, "wrong"}).hello_bytes(),
                 ErrorCode::kBadToken, ClientMode::kLower);
  expect_refused(frame_message(MsgType::kHello,
                               encode_hello(Hello{static_cast<std::uint16_t>(kProtocolVersion + 1),
                                                  ClientMode::kLower, "secret"})),
                 ErrorCode::kVersionMismatch, ClientMode::kLower);
  // A protocol 2 peer (zlib preamble) is refused the same way.
  static_assert(kProtocolVersion == 9);
  expect_refused(frame_message(MsgType::kHello,
                               B{'F', 'A', 'P', 'S', 2, 0, 0, 6, 0, 's', 'e', 'c', 'r', 'e', 't'}),
                 ErrorCode::kVersionMismatch, ClientMode::kLower);
  expect_refused(StreamClient(Hello{kProtocolVersion, ClientMode::kHigher, "secret"}).hello_bytes(),
                 ErrorCode::kUnsupportedMode, ClientMode::kHigher);
  expect_refused(frame_message(MsgType::kHello, B{'N', 'O', 'P', 'E', 1, 0}),
                 ErrorCode::kBadMessage, ClientMode::kLower);
  expect_refused(B{0x07, 0, 0, 0, 0, 0, 0, 0, 0}, ErrorCode::kBadMessage, ClientMode::kLower);
  const B tmc = error_frame(ErrorCode::kTooManyClients, "limit 4");
  StreamClient c(Hello{});
  EXPECT_FALSE(c.feed(tmc));
  EXPECT_EQ(c.server_error()->text, "limit 4");
}

// Every proper prefix of a valid stream is rejected at end of input; only the whole is accepted.
TEST(Session, EveryProperPrefixIsRejected) {
  const FapSequence seq = testing_util::synthetic_sequence(12);
  const FaceModel model = testing_util::small_model();
  const Stream st = run_session(seq, CodecId::kFapstream, ClientMode::kHigher, &model);
  for (std::size_t n = 0; n < st.bytes.size(); ++n) {
    StreamClient c(Hello{kProtocolVersion, ClientMode::kHigher, "secret"});
    c.feed(std::span(st.bytes).first(n));
    ASSERT_FALSE(c.finish()) << "prefix of " << n << " bytes accepted";
    ASSERT_FALSE(c.error().empty());
  }
  StreamClient c(Hello{kProtocolVersion, ClientMode::kHigher, "secret"});
  c.feed(st.bytes);
  EXPECT_TRUE(c.finish()) << c.error();
}

TEST(Session, RandomBitFlipsGiveErrorsNotCrashes) {
  const FapSequence seq = testing_util::synthetic_sequence(20);
  const FaceModel model = testing_util::small_model();
  const Stream st = run_session(seq, CodecId::kMpeg4, ClientMode::kHigher, &model);
  testing_util::Lcg rng(5);
  int rejected = 0;
  for (int trial = 0; trial < 400; ++trial) {
    B b = st.bytes;
    const int flips = 1 + static_cast<int>(rng.next() % 3);
    for (int i = 0; i < flips; ++i)
      b[rng.next() % b.size()] ^= static_cast<std::uint8_t>(1u << (rng.next() % 8));
    StreamClient c(Hello{kProtocolVersion, ClientMode::kHigher, "secret"});
    const bool ok = c.feed(b) && c.finish();
    if (!ok) {
      ++rejected;
      EXPECT_FALSE(c.error().empty());
    }
  }
  // CRC-32 catches every 1-3 bit error inside a frame; a flip can only pass unnoticed where it
  // makes no difference, which these layouts do not have.
  EXPECT_EQ(rejected, 400);
}

// Errors that survive the CRC (a buggy or hostile peer) are still caught by the content checks.
TEST(Session, ValidFramesWithBadContentAreRejected) {
  const FapSequence seq = testing_util::synthetic_sequence(5);
  const ServerConfig cfg = config_for(seq, CodecId::kFapstream);
  SessionInfo info = make_session_info(cfg, nullptr);
  auto run = [&](const B& extra) {
    B b = frame_message(MsgType::kSessionInfo, encode_session_info(info));
    b.insert(b.end(), extra.begin(), extra.end());
    StreamClient c(Hello{});
    c.feed(b);
    EXPECT_FALSE(c.finish());
    return c.error();
  };
  FapFrameMessage m;
  m.index = 0;
  m.intra = false;
  m.payload = {0};
  // An inter frame first is skipped (late join), so the stream then ends without EndOfStream.
  EXPECT_NE(run(frame_message(MsgType::kFapFrame, encode_fap_frame(m))).find("before EndOfStream"),
            std::string::npos);
  m.index = 9;  // >= frame count 5
  m.intra = true;
  EXPECT_NE(run(frame_message(MsgType::kFapFrame, encode_fap_frame(m))).find(">= frame count"),
            std::string::npos);
  EXPECT_NE(run(frame_message(MsgType::kEndOfStream, encode_end_of_stream({3}))).find("3 frames"),
            std::string::npos);
  EXPECT_NE(run(frame_message(MsgType::kFdps, encode_fdps({}))).find("preamble"),
            std::string::npos);
  EXPECT_NE(run(frame_message(MsgType::kSessionInfo, encode_session_info(info))).find("second"),
            std::string::npos);
}

TEST(Session, LateJoinerStartsAtAnIntraFrame) {
  const FapSequence seq = testing_util::synthetic_sequence(60);
  ServerConfig cfg = config_for(seq, CodecId::kFapstream);
  cfg.frame_count = 0;  // live
  EncoderSession s(cfg, nullptr, nullptr);
  StreamClient c(Hello{kProtocolVersion, ClientMode::kLower, "secret"});
  B out;
  s.on_received(c.hello_bytes(), out);
  // Joins at timeline frame 30: its first frame is intra, then intra again at 50.
  for (std::uint32_t k = 30; k < 60; ++k) s.append_frame(k, seq.frames[k], nullptr, k, out);
  s.append_end_of_stream(out);
  ASSERT_TRUE(c.feed(out)) << c.error();
  ASSERT_TRUE(c.finish()) << c.error();
  EXPECT_EQ(c.frames_decoded(), 30u);
  DecodedFrame d;
  ASSERT_TRUE(c.pop_frame(d));
  EXPECT_EQ(d.index, 30u);
  EXPECT_TRUE(d.intra);
  EXPECT_FALSE(d.head_translation.has_value());
}

// Decodes everything in `bytes` with a fresh lower-mode client; returns the frames in order.
std::vector<DecodedFrame> decode_all(const B& bytes) {
  StreamClient c(Hello{kProtocolVersion, ClientMode::kLower, "secret"});
  EXPECT_TRUE(c.feed(bytes)) << c.error();
  EXPECT_TRUE(c.finish()) << c.error();
  std::vector<DecodedFrame> out;
  for (DecodedFrame d; c.pop_frame(d);) out.push_back(d);
  return out;
}

// Feeds `s` a lower-mode Hello; returns what it answered (SessionInfo).
B start_streaming(EncoderSession& s) {
  B out;
  s.on_received(StreamClient(Hello{kProtocolVersion, ClientMode::kLower, "secret"}).hello_bytes(),
                out);
  EXPECT_EQ(s.state(), EncoderSession::State::kStreaming) << s.close_reason();
  return out;
}

TEST(Session, BroadcastCoderSendsWhatASessionCodesForItself) {
  const FapSequence seq = testing_util::synthetic_sequence(80);
  for (CodecId codec : {CodecId::kMpeg4, CodecId::kFapstream}) {
    for (double hold : {0.0, 1.0}) {
      ServerConfig cfg = config_for(seq, codec);
      cfg.frame_count = 0;
      cfg.tuning.hold = hold;
      EncoderSession own(cfg, nullptr, nullptr), fed(cfg, nullptr, nullptr);
      B a = start_streaming(own), b = start_streaming(fed);
      BroadcastCoder coder(cfg);
      for (std::uint32_t k = 0; k < seq.frames.size(); ++k) {
        const glm::vec3 ht(0.001f * k, 0, -0.5f);
        own.append_frame(k, seq.frames[k], &ht, 1000 + k, a);
        const BroadcastCoder::Coded c = coder.code(k, seq.frames[k], &ht, 1000 + k, false);
        EXPECT_EQ(c.intra, k % 25 == 0) << k;
        fed.append_coded(*c.framed, c.intra, b);
      }
      EXPECT_EQ(coder.frames_coded(), 80u);
      EXPECT_EQ(fed.frames_sent(), 80u);
      own.append_end_of_stream(a);
      fed.append_end_of_stream(b);
      EXPECT_EQ(a, b) << "codec " << static_cast<int>(codec) << " hold " << hold;
    }
  }
}

TEST(Session, BroadcastJoinerAtAnIntraFrameDecodesWhatTheFirstViewerDecodes) {
  const FapSequence seq = testing_util::synthetic_sequence(80);
  ServerConfig cfg = config_for(seq, CodecId::kFapstream);
  cfg.frame_count = 0;
  cfg.tuning.hold = 1.0;
  EncoderSession first(cfg, nullptr, nullptr), late(cfg, nullptr, nullptr);
  B a = start_streaming(first), b = start_streaming(late);
  BroadcastCoder coder(cfg);
  for (std::uint32_t k = 0; k < seq.frames.size(); ++k) {
    const BroadcastCoder::Coded c = coder.code(k, seq.frames[k], nullptr, k, false);
    first.append_coded(*c.framed, c.intra, a);
    if (k >= 50) late.append_coded(*c.framed, c.intra, b);  // 50: the intra frame it waited for
  }
  first.append_end_of_stream(a);
  late.append_end_of_stream(b);
  const std::vector<DecodedFrame> da = decode_all(a), db = decode_all(b);
  ASSERT_EQ(da.size(), 80u);
  ASSERT_EQ(db.size(), 30u);
  EXPECT_TRUE(db.front().intra);
  for (std::size_t i = 0; i < db.size(); ++i) {
    ASSERT_EQ(db[i].index, da[50 + i].index);
    for (int fap = 3; fap <= kNumFaps; ++fap)
      ASSERT_EQ(db[i].frame.get(fap), da[50 + i].frame.get(fap)) << "frame " << 50 + i;
  }
}

TEST(Session, AppendCodedRefusesAFirstFrameThatIsNotIntra) {
  const FapSequence seq = testing_util::synthetic_sequence(10);
  ServerConfig cfg = config_for(seq, CodecId::kFapstream);
  cfg.frame_count = 0;
  BroadcastCoder coder(cfg);
  const BroadcastCoder::Coded intra = coder.code(0, seq.frames[0], nullptr, 0, false);
  const BroadcastCoder::Coded inter = coder.code(1, seq.frames[1], nullptr, 1, false);
  ASSERT_TRUE(intra.intra);
  ASSERT_FALSE(inter.intra);
  EncoderSession s(cfg, nullptr, nullptr);
  B out;
  EXPECT_THROW(s.append_coded(*intra.framed, true, out), Error);  // no Hello yet
  out = start_streaming(s);
  const std::size_t before = out.size();
  EXPECT_THROW(s.append_coded(*inter.framed, false, out), Error);
  EXPECT_EQ(out.size(), before);
  EXPECT_EQ(s.frames_sent(), 0u);
  s.append_coded(*intra.framed, true, out);
  s.append_coded(*inter.framed, false, out);
  EXPECT_EQ(s.frames_sent(), 2u);
}

TEST(Session, OwnFramesAfterBroadcastFramesStartIntra) {
  // A session given broadcast frames and then coding for itself: its own coder never saw the
  // broadcast frames, so its first own frame must be intra for the decoder to follow.
  const FapSequence seq = testing_util::synthetic_sequence(12);
  ServerConfig cfg = config_for(seq, CodecId::kFapstream);
  cfg.frame_count = 0;
  BroadcastCoder coder(cfg);
  EncoderSession s(cfg, nullptr, nullptr);
  B out = start_streaming(s);
  for (std::uint32_t k = 0; k < 4; ++k) {
    const BroadcastCoder::Coded c = coder.code(k, seq.frames[k], nullptr, k, false);
    s.append_coded(*c.framed, c.intra, out);
  }
  for (std::uint32_t k = 4; k < 12; ++k) s.append_frame(k, seq.frames[k], nullptr, k, out);
  s.append_end_of_stream(out);
  const std::vector<DecodedFrame> d = decode_all(out);
  ASSERT_EQ(d.size(), 12u);
  for (std::uint32_t k = 0; k < 12; ++k) {
    EXPECT_EQ(d[k].index, k);
    EXPECT_EQ(d[k].intra, k == 0 || k == 4) << k;
  }
  // Frames 4..11 are what a session that starts its own coding at frame 4 sends (the hold of
  // the tuning depends on the coder's history, so the history must be this one).
  EncoderSession own(cfg, nullptr, nullptr);
  B ref = start_streaming(own);
  for (std::uint32_t k = 4; k < 12; ++k) own.append_frame(k, seq.frames[k], nullptr, k, ref);
  own.append_end_of_stream(ref);
  const std::vector<DecodedFrame> r = decode_all(ref);
  ASSERT_EQ(r.size(), 8u);
  for (std::uint32_t k = 4; k < 12; ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap)
      ASSERT_EQ(d[k].frame.get(fap), r[k - 4].frame.get(fap)) << "frame " << k << " fap " << fap;
}

}  // namespace
}  // namespace fapstream
