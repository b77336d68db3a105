#include <gtest/gtest.h>

#include <limits>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/byte_io.hpp"
#include "fapstream/protocol/crc32.hpp"
#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/wire.hpp"
#include "test_util.hpp"

namespace fapstream {
namespace {

using B = std::vector<std::uint8_t>;

TEST(ByteIo, LittleEndianGolden) {
  B out;
  ByteWriter w(out);
  w.u8(0x01);
  w.u16(0x0302);
  w.u32(0x07060504);
  w.u64(0x0F0E0D0C0B0A0908ull);
  w.f32(1.0f);  // 0x3F800000
  w.str16("hi", 8);
  const B want = {1,  2,  3,  4, 5, 6,    7,    8, 9, 10,  11, 12,
                  13, 14, 15, 0, 0, 0x80, 0x3F, 2, 0, 'h', 'i'};
  EXPECT_EQ(out, want);
  ByteReader r(out, "golden");
  EXPECT_EQ(r.u8(), 1);
  EXPECT_EQ(r.u16(), 0x0302);
  EXPECT_EQ(r.u32(), 0x07060504u);
  EXPECT_EQ(r.u64(), 0x0F0E0D0C0B0A0908ull);
  EXPECT_EQ(r.f32(), 1.0f);
  EXPECT_EQ(r.str16(8, "text"), "hi");
  r.expect_end();
}

TEST(ByteIo, TruncationAndLimitsNameTheOffset) {
  const B data = {1, 2, 3};
  ByteReader r(data, "buf", 100);
  r.u8();
  try {
    r.u32();
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "buf: offset 101: truncated: u32 needs 4 bytes, 2 left");
  }
  const B big = {0xFF, 0xFF, 0xFF, 0x7F};
  ByteReader r2(big, "buf");
  try {
    r2.count32(4, 1000, "vertex");
    FAIL();
  } catch (const Error& e) {
    EXPECT_STREQ(e.what(), "buf: offset 0: vertex count 2147483647 exceeds the limit of 1000");
  }
  const B c = {10, 0, 0, 0, 1, 2};
  ByteReader r3(c, "buf");
  EXPECT_THROW(r3.count32(4, 1000, "vertex"), Error);  // 40 bytes needed, 2 left
  ByteReader r4(c, "buf");
  EXPECT_THROW(r4.expect_end(), Error);
}

TEST(Wire, FactsAreFixed) {
  EXPECT_EQ(static_cast<int>(MsgType::kHello), 1);
  EXPECT_EQ(static_cast<int>(MsgType::kEndOfStream), 8);
  EXPECT_EQ(max_payload(MsgType::kFapFrame), 4096u);
  EXPECT_EQ(max_payload(MsgType::kModel), 256u << 20);
  EXPECT_EQ(max_payload(static_cast<MsgType>(0)), 0u);
  EXPECT_TRUE(allowed_direction(MsgType::kHello, Direction::kToEncoder));
  EXPECT_FALSE(allowed_direction(MsgType::kFapFrame, Direction::kToEncoder));
  EXPECT_FALSE(allowed_direction(MsgType::kHello, Direction::kToDecoder));
}

TEST(Messages, HelloGoldenBytes) {
  const B p = encode_hello(Hello{kProtocolVersion, ClientMode::kHigher, "ab"});
  const B want = {'F', 'A', 'P', 'S', 9, 0, 1, 2, 0, 'a', 'b'};  // version 9
  EXPECT_EQ(p, want);
  const B f = frame_message(MsgType::kHello, p);
  ASSERT_EQ(f.size(), 9 + p.size());
  EXPECT_EQ(f[0], 1);
  EXPECT_EQ(f[1], 11);
  EXPECT_EQ(f[2], 0);
  const std::uint32_t crc = crc32_of(p);
  EXPECT_EQ(f[5], crc & 0xFF);
  EXPECT_EQ(f[8], crc >> 24);
  const Hello h = decode_hello(p);
  EXPECT_EQ(h.mode, ClientMode::kHigher);
  EXPECT_EQ(h.token, "ab");
}

TEST(Messages, HelloVersionMismatchAndBadInput) {
  B p = {'F', 'A', 'P', 'S', 10, 0, 0xEE, 0xEE};  // foreign version: the rest is not parsed
  EXPECT_EQ(decode_hello(p).version, 10);
  B bad = {'F', 'A', 'P', 'X', 1, 0, 0, 0, 0};
  EXPECT_THROW(decode_hello(bad), Error);
  constexpr auto v = static_cast<std::uint8_t>(kProtocolVersion);  // the current version
  B mode = {'F', 'A', 'P', 'S', v, 0, 7, 0, 0};
  EXPECT_THROW(decode_hello(mode), Error);
  EXPECT_THROW(encode_hello(Hello{1, ClientMode::kLower, std::string(257, 'x')}), Error);
  B longtok = {'F', 'A', 'P', 'S', v, 0, 0, 0x01, 0x01};  // token length 257
  longtok.resize(longtok.size() + 257, 'x');
  EXPECT_THROW(decode_hello(longtok), Error);
}

TEST(Messages, SessionInfoRoundTrip) {
  SessionInfo s;
  s.fps = 29.97;
  s.frame_count = 108;
  s.codec.codec = CodecId::kMpeg4;
  s.codec.fap_quant = 4;
  s.codec.intra_period = 60;
  s.codec.mask.set(2).set(47).set(67);
  s.fapu = {1.5, 0.25, 2.0, 1.0, 3.0};
  s.has_head_translation = true;
  s.vertex_count = 1234;
  const B p = encode_session_info(s);
  // No ranges, predictors, transform or trained priors.
  EXPECT_EQ(p.size(), 8 + 4 + 1 + 1 + 2 + 9 + 40 + 1 + 4 + 1 + 1 + 1 + 1u);
  EXPECT_EQ(p[70], 0);
  EXPECT_EQ(p[71], 0);
  EXPECT_EQ(p[72], 0);
  EXPECT_EQ(p[73], 0);
  EXPECT_EQ(p[16], 0x04);      // FAP 3 -> bit 2 of mask byte 0
  EXPECT_EQ(p[16 + 5], 0x80);  // FAP 48 -> bit 7 of byte 5
  EXPECT_EQ(p[16 + 8], 0x08);  // FAP 68 -> bit 3 of byte 8
  EXPECT_TRUE(decode_session_info(p) == s);
  B bad = p;
  bad[16 + 8] |= 0x10;  // FAP 69 does not exist
  EXPECT_THROW(decode_session_info(bad), Error);
  bad = p;
  bad[13] = 0;  // fap_quant 0
  EXPECT_THROW(decode_session_info(bad), Error);
  bad = p;
  bad.push_back(0);
  EXPECT_THROW(decode_session_info(bad), Error);
}

// SessionInfo payload `p` with byte `at` set to `v` is refused with an error naming `what`.
void expect_refused(const B& p, std::size_t at, std::uint8_t v, const char* what) {
  B b = p;
  b[at] = v;
  try {
    decode_session_info(b);
    ADD_FAILURE() << "accepted " << what;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

// SessionInfo payload `p` is refused with an error naming `what`.
void expect_message(const B& p, const char* what) {
  try {
    decode_session_info(p);
    ADD_FAILURE() << "accepted " << what;
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(what), std::string::npos) << e.what();
  }
}

TEST(Messages, SessionInfoRangeOverrides) {
  SessionInfo s;
  s.codec.mask.set(2).set(17).set(47);  // FAPs 3, 18, 48
  s.codec.intra_max[17] = 2280;         // FAP 18: 38 x 60
  s.codec.inter_max[17] = 1140;         // 19 x 60
  s.codec.inter_max[47] = 3600;         // FAP 48: inter only, the largest allowed
  const B p = encode_session_info(s);
  // 2 overrides, 0 predictors, no transform, no priors
  const B tail = {2, 18, 38, 19, 48, 0, 60, 0, 0, 0};
  ASSERT_EQ(p.size(), 70u + tail.size());
  EXPECT_EQ(B(p.end() - static_cast<long>(tail.size()), p.end()), tail);
  const SessionInfo d = decode_session_info(p);
  EXPECT_TRUE(d == s);
  EXPECT_EQ(intra_range(d.codec, 18), 2280);
  EXPECT_EQ(inter_range(d.codec, 48), 3600);
  EXPECT_EQ(intra_range(d.codec, 48), 1860);  // the table's default
  auto bad = [&](std::size_t at, std::uint8_t v, const char* what) {
    expect_refused(p, at, v, what);
  };
  bad(74, 18, "ascending");  // FAP order not ascending
  bad(71, 4, "not in the mask");
  bad(72, 61, "exceeds 3600");  // 61 x 60
  bad(70, 67, "range overrides");
  B cut = p;
  cut.pop_back();
  EXPECT_THROW(decode_session_info(cut), Error);
  bad(77, 67, "67 predictors");
  CodecParams odd = s.codec;
  odd.intra_max[2] = 100;  // not a multiple of 60
  EXPECT_THROW(check_codec_params(odd), Error);
}

TEST(Messages, SessionInfoPredictors) {
  SessionInfo s;
  s.codec.codec = CodecId::kFapstream;
  s.codec.mask.set(3).set(7).set(8);  // FAPs 4, 8, 9
  s.codec.predict[7].ref = {4, 0};    // FAP 8 = 1.0 x FAP 4
  s.codec.predict[7].gain = {256, 0};
  s.codec.predict[8].ref = {8, 4};  // FAP 9 = 0.98 x FAP 8 - 0.5 x FAP 4
  s.codec.predict[8].gain = {251, -128};
  const B p = encode_session_info(s);
  const B tail = {0, 2, 8, 4, 0x00, 0x01, 0, 0, 0, 9, 8, 251, 0, 4, 0x80, 0xFF, 0, 0};
  ASSERT_EQ(p.size(), 70u + tail.size());
  EXPECT_EQ(B(p.begin() + 70, p.end()), tail);
  EXPECT_TRUE(decode_session_info(p) == s);
  auto refused = [&](std::size_t at, std::uint8_t v, const char* what) {
    expect_refused(p, at, v, what);
  };
  refused(73, 9, "reference FAP 9");  // FAP 8 predicted from FAP 9: not earlier
  refused(73, 5, "reference FAP 5");  // not in the mask
  refused(73, 0, "empty reference");
  refused(80, 4, "reference FAP 4");  // FAP 9 from FAP 4 twice
  refused(75, 0x05, "gain 1280");     // 5 x 256 > 4.0
  refused(79, 8, "ascending");        // FAP 8 twice
  SessionInfo m4 = s;
  m4.codec.codec = CodecId::kMpeg4;
  EXPECT_THROW(encode_session_info(m4), Error);  // only fapstream predicts
}

// A transform of FAPs 3, 4, 5 (protocol 6): its FAPs with their coefficient ranges (u16 each,
// not in the override list), then the basis as zigzag varints, row by row.
TEST(Messages, SessionInfoTransform) {
  SessionInfo s;
  s.codec.codec = CodecId::kFapstream;
  s.codec.mask.set(2).set(3).set(4).set(17);  // FAPs 3, 4, 5 transformed, 18 scalar
  s.codec.transform.faps = {3, 4, 5};
  s.codec.transform.basis = {2560, 0, 0, -1280, 2560, 0, 0, 0, 5120};
  for (int fap : {3, 4, 5}) {
    s.codec.intra_max[static_cast<std::size_t>(fap - 1)] = static_cast<std::uint16_t>(300 + fap);
    s.codec.inter_max[static_cast<std::size_t>(fap - 1)] = 7;
  }
  s.codec.intra_max[17] = 120;  // FAP 18: an ordinary override
  const B p = encode_session_info(s);
  // Protocol 8: the ranges as before, then (protocol 9) the table flags, 0: no priors, then the
  // basis range-coded column by column (column 0 is 10 and -5 x 2^8, column 1 5 x 2^9, column
  // 2 5 x 2^10): 10 bytes where protocol 7's varints took 13.
  const B tail = {1,    18,   2,    0,    0,    3,    3,    0x2F, 0x01, 0x07, 0x00,
                  4,    0x30, 0x01, 0x07, 0x00, 5,    0x31, 0x01, 0x07, 0x00, 0x00,
                  0xE3, 0x72, 0xE9, 0xE9, 0xEF, 0x74, 0x23, 0x44, 0xAF, 0xFB};
  ASSERT_EQ(p.size(), 70u + tail.size());
  EXPECT_EQ(B(p.begin() + 70, p.end()), tail);
  const SessionInfo d = decode_session_info(p);
  EXPECT_TRUE(d == s);
  EXPECT_EQ(intra_range(d.codec, 3), 303);  // a coefficient's range: not divided, not x 60
  EXPECT_EQ(inter_range(d.codec, 5), 7);
  EXPECT_TRUE(is_transformed(d.codec, 4));
  EXPECT_FALSE(is_transformed(d.codec, 18));
  auto refused = [&](std::size_t at, std::uint8_t v, const char* what) {
    expect_refused(p, at, v, what);
  };
  refused(76, 6, "not in the mask");      // FAP 3 -> 6
  refused(81, 3, "ascending");            // FAP 4 -> 3: FAP 3 twice
  refused(79, 0, "coefficient range 0");  // FAP 3's inter range (u16, little endian)
  refused(75, 4, "FAP 0");                // a 4th transformed FAP: the table flags byte
  refused(91, 2, "table flags 2");        // an unknown table
  B longer = p;                           // a byte after the coded basis
  longer.push_back(0);
  expect_message(longer, "trailing bytes after the session tables");
  for (std::size_t n = 92; n < p.size(); ++n) {  // cut anywhere inside the basis
    const B cut(p.begin(), p.begin() + static_cast<std::ptrdiff_t>(n));
    EXPECT_THROW(decode_session_info(cut), Error) << n << " bytes";
  }
  // Any bytes in the basis: a basis within the bounds, or an error; never more than T^2 entries.
  for (int v = 0; v < 256; ++v) {
    B bad = p;
    bad[94] = static_cast<std::uint8_t>(v);
    try {
      const SessionInfo got = decode_session_info(bad);
      ASSERT_EQ(got.codec.transform.basis.size(), 9u);
      for (const std::int32_t b : got.codec.transform.basis)
        EXPECT_LE(std::abs(b), kMaxTransformEntry);
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("offset"), std::string::npos) << e.what();
    }
  }
  SessionInfo m4 = s;
  m4.codec.codec = CodecId::kMpeg4;
  EXPECT_THROW(encode_session_info(m4), Error);  // only fapstream transforms
}

// Trained context priors (protocol 9): table flag bit 0, then after the basis (none here) per
// context a "trained" flag and the index's distance from the default's.
TEST(Messages, SessionInfoPriors) {
  SessionInfo s;
  s.codec.codec = CodecId::kFapstream;
  s.codec.mask.set(2).set(3);
  s.codec.priors.assign(kTrainedContexts, 0);
  s.codec.priors[0] = 40;
  s.codec.priors[321] = 5;
  s.codec.priors[509] = 63;
  const B p = encode_session_info(s);
  std::string hex;
  for (std::size_t i = 70; i < p.size(); ++i)
    hex += "0123456789abcdef"[p[i] >> 4], hex += "0123456789abcdef"[p[i] & 15];
  EXPECT_EQ(hex, "00000001dd3ff800006706cdde0000000000001865c2c11a00");
  const SessionInfo d = decode_session_info(p);
  EXPECT_TRUE(d == s);
  EXPECT_EQ(d.codec.priors, s.codec.priors);
  B longer = p;
  longer.push_back(0);
  expect_message(longer, "trailing bytes after the session tables");
  for (std::size_t n = 74; n < p.size(); ++n) {  // cut anywhere inside the priors
    const B cut(p.begin(), p.begin() + static_cast<std::ptrdiff_t>(n));
    EXPECT_THROW(decode_session_info(cut), Error) << n << " bytes";
  }
  // Any value of any coded byte: 510 priors within 0..63, or an error naming an offset.
  for (std::size_t at = 74; at < p.size(); ++at)
    for (int v = 0; v < 256; ++v) {
      B bad = p;
      bad[at] = static_cast<std::uint8_t>(v);
      try {
        const SessionInfo got = decode_session_info(bad);
        ASSERT_EQ(got.codec.priors.size(), kTrainedContexts);
        for (const std::uint8_t x : got.codec.priors) EXPECT_LE(x, kMaxPriorIndex);
      } catch (const Error& e) {
        EXPECT_NE(std::string(e.what()).find("offset"), std::string::npos) << e.what();
      }
    }
  SessionInfo m4 = s;
  m4.codec.codec = CodecId::kMpeg4;
  EXPECT_THROW(encode_session_info(m4), Error);  // only fapstream has priors
}

TEST(Messages, FdpsRoundTrip) {
  const FaceModel m = testing_util::small_model();
  const FdpMap fdps = decode_fdps(encode_fdps(m.fdps), 72);
  EXPECT_EQ(fdps.points, m.fdps.points);
  EXPECT_THROW(decode_fdps(encode_fdps(m.fdps), 30), Error);  // vertex 40 >= 30
}

TEST(Messages, FapFrameAndEndOfStream) {
  FapFrameMessage m;
  m.index = 7;
  m.send_time_us = 123456789;
  m.intra = true;
  m.payload = {1, 2, 3};
  m.head_translation = glm::vec3(0.5f, -1, 2);
  const B p = encode_fap_frame(m);
  EXPECT_EQ(p.size(), 4 + 8 + 1 + 2 + 3 + 12u);
  EXPECT_EQ(p[12], kFrameFlagIntra | kFrameFlagHeadTranslation);
  EXPECT_TRUE(decode_fap_frame(p) == m);
  B bad = p;
  bad[12] |= 0x80;
  EXPECT_THROW(decode_fap_frame(bad), Error);
  bad = p;
  bad[13] = 4;  // payload length 4: the rest no longer adds up
  EXPECT_THROW(decode_fap_frame(bad), Error);
  EXPECT_EQ(decode_end_of_stream(encode_end_of_stream({42})).frames_sent, 42u);
  const ErrorMessage e = decode_error(encode_error({ErrorCode::kBadToken, "nope"}));
  EXPECT_EQ(e.code, ErrorCode::kBadToken);
  EXPECT_EQ(e.text, "nope");
}

TEST(Framing, AnyChunkingGivesTheSameMessages) {
  B stream;
  append_frame(stream, MsgType::kSessionInfo, B(5, 1));
  append_frame(stream, MsgType::kFapFrame, B{});
  append_frame(stream, MsgType::kFapFrame, B(300, 9));
  for (std::size_t chunk : {1u, 2u, 7u, 9u, 10u, 1000u}) {
    FrameParser p(Direction::kToDecoder);
    std::vector<Message> got;
    for (std::size_t i = 0; i < stream.size(); i += chunk) {
      p.feed(std::span(stream).subspan(i, std::min(chunk, stream.size() - i)));
      Message m;
      while (p.pop(m) == FrameParser::Result::kMessage) got.push_back(m);
      ASSERT_FALSE(p.failed()) << p.error();
    }
    EXPECT_TRUE(p.finish());
    ASSERT_EQ(got.size(), 3u);
    EXPECT_EQ(got[0].type, MsgType::kSessionInfo);
    EXPECT_EQ(got[1].payload.size(), 0u);
    EXPECT_EQ(got[2].payload, B(300, 9));
    EXPECT_EQ(p.bytes_consumed(), stream.size());
  }
}

TEST(Framing, RejectsBadHeadersBeforeBuffering) {
  {
    FrameParser p(Direction::kToDecoder, "s");
    const B b = {0x17};
    p.feed(b);
    Message m;
    EXPECT_EQ(p.pop(m), FrameParser::Result::kError);
    EXPECT_EQ(p.error(), "s: offset 0: unknown message type 23");
  }
  {
    FrameParser p(Direction::kToDecoder, "s");
    B b = frame_message(MsgType::kEndOfStream, B{1, 0, 0, 0});
    b.push_back(static_cast<std::uint8_t>(MsgType::kFapFrame));
    for (std::uint8_t x : {0x01, 0x10, 0x00, 0x00}) b.push_back(x);  // 4097 bytes > 4 KiB
    p.feed(b);
    Message m;
    EXPECT_EQ(p.pop(m), FrameParser::Result::kMessage);
    EXPECT_EQ(p.pop(m), FrameParser::Result::kError);
    EXPECT_EQ(p.error(), "s: offset 14: FapFrame payload length 4097 exceeds the limit of 4096");
    EXPECT_EQ(p.buffered(), 0u);
  }
  {
    FrameParser p(Direction::kToEncoder, "s");
    p.feed(frame_message(MsgType::kFapFrame, B{}));
    Message m;
    EXPECT_EQ(p.pop(m), FrameParser::Result::kError);
    EXPECT_NE(p.error().find("not allowed"), std::string::npos);
  }
  {
    FrameParser p(Direction::kToDecoder, "s");
    B b = frame_message(MsgType::kFapFrame, B{1, 2, 3});
    b.back() ^= 0x40;
    p.feed(b);
    Message m;
    EXPECT_EQ(p.pop(m), FrameParser::Result::kError);
    EXPECT_NE(p.error().find("CRC mismatch"), std::string::npos) << p.error();
  }
  {
    FrameParser p(Direction::kToDecoder, "s");
    B b = frame_message(MsgType::kFapFrame, B{1, 2, 3});
    b.pop_back();
    p.feed(b);
    Message m;
    EXPECT_EQ(p.pop(m), FrameParser::Result::kNeedMore);
    EXPECT_FALSE(p.finish());
    EXPECT_EQ(p.error(),
              "s: offset 0: stream ended inside a frame (11 bytes of an incomplete frame)");
  }
  EXPECT_THROW(frame_message(MsgType::kFapFrame, B(4097)), Error);
}

}  // namespace
}  // namespace fapstream
