#include <gtest/gtest.h>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/crc32.hpp"
#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/nats_wire.hpp"

namespace fapstream {
namespace {

using B = std::vector<std::uint8_t>;

// A framed FapFrame with the given index and intra flag and a 3-byte codec payload.
B fap_frame(std::uint32_t index, bool intra) {
  FapFrameMessage m;
  m.index = index;
  m.send_time_us = 1234;
  m.intra = intra;
  m.payload = {1, 2, 3};
  return frame_message(MsgType::kFapFrame, encode_fap_frame(m));
}

TEST(NatsSubject, AcceptsLiteralSubjects) {
  EXPECT_NO_THROW(check_nats_subject("demo.face", "--subject"));
  EXPECT_NO_THROW(check_nats_subject("studio-1.face_2.A", "--subject"));
}

TEST(NatsSubject, RejectsWildcardsEmptyTokensAndOurSuffixes) {
  for (const char* bad :
       {"", "a.*", "a.>", ".a", "a.", "a..b", "a b", "a\tb", "face.session", "x.preamble", "ü"}) {
    try {
      check_nats_subject(bad, "--subject");
      FAIL() << "accepted '" << bad << "'";
    } catch (const Error& e) {
      EXPECT_EQ(std::string(e.what()).rfind("--subject: ", 0), 0u) << e.what();
    }
  }
  EXPECT_THROW(check_nats_subject(std::string(kMaxNatsSubjectBytes + 1, 'a'), "--subject"), Error);
}

TEST(NatsUrls, ParsesOneOrSeveral) {
  EXPECT_EQ(parse_nats_urls("nats://127.0.0.1:4222", "--publish"),
            std::vector<std::string>{"nats://127.0.0.1:4222"});
  EXPECT_EQ(parse_nats_urls("nats://a:1,nats://b:65535", "--publish"),
            (std::vector<std::string>{"nats://a:1", "nats://b:65535"}));
  for (const char* bad : {"127.0.0.1:4222", "nats://host", "nats://:4222", "nats://h:0",
                          "nats://h:65536", "nats://h:42x", "nats://a:1,", "tls://h:1"})
    EXPECT_THROW(parse_nats_urls(bad, "--publish"), Error) << bad;
}

TEST(NatsSubject, SubjectsAndStreamName) {
  EXPECT_EQ(nats_session_subject("demo.face"), "demo.face.session");
  EXPECT_EQ(nats_preamble_subject("demo.face", 12), "demo.face.preamble.12");
  EXPECT_EQ(nats_preamble_wildcard("demo.face"), "demo.face.preamble.*");
  EXPECT_EQ(nats_stream_name("demo.face"), "FAPSTREAM_demo_face");
}

TEST(NatsFrame, RoundTripAndGoldenEnvelope) {
  const B framed = fap_frame(7, true);
  const B msg = encode_nats_frame({0x11223344, 5, true}, framed);
  ASSERT_EQ(msg.size(), kNatsFrameEnvelopeBytes + framed.size());
  EXPECT_EQ(B(msg.begin(), msg.begin() + 10), (B{0xF5, 0x01, 0x44, 0x33, 0x22, 0x11, 5, 0, 0, 0}));
  NatsFrameEnvelope env;
  std::span<const std::uint8_t> inner;
  std::string why;
  ASSERT_TRUE(decode_nats_frame(msg, env, inner, why)) << why;
  EXPECT_EQ(env.session, 0x11223344u);
  EXPECT_EQ(env.seq, 5u);
  EXPECT_TRUE(env.intra);
  EXPECT_EQ(B(inner.begin(), inner.end()), framed);
}

TEST(NatsFrame, RejectsEverythingButOneValidFrame) {
  const B framed = fap_frame(7, false);
  const B good = encode_nats_frame({1, 2, false}, framed);
  NatsFrameEnvelope env;
  std::span<const std::uint8_t> inner;
  std::string why;
  ASSERT_TRUE(decode_nats_frame(good, env, inner, why)) << why;

  auto rejects = [&](B m, const std::string& what) {
    why.clear();
    EXPECT_FALSE(decode_nats_frame(m, env, inner, why)) << what;
    EXPECT_FALSE(why.empty()) << what;
  };
  rejects({}, "empty");
  rejects(B(good.begin(), good.begin() + 9), "short envelope");
  B bad = good;
  bad[0] = 0;
  rejects(bad, "magic");
  bad = good;
  bad[1] = 0x80;
  rejects(bad, "flags");
  bad = good;
  bad[1] = kNatsFlagIntra;  // envelope says intra, the frame does not
  rejects(bad, "intra mismatch");
  bad = good;
  bad.back() ^= 1;
  rejects(bad, "crc");
  bad = good;
  bad.push_back(0);
  rejects(bad, "trailing byte");
  rejects(B(good.begin(), good.end() - 1), "truncated");
  rejects(encode_nats_frame({1, 2, false}, frame_message(MsgType::kSessionInfo, B(72, 0))),
          "SessionInfo on the frame subject");
  // Every single-bit flip of the framed part is caught (CRC or header checks).
  for (std::size_t i = kNatsFrameEnvelopeBytes; i < good.size(); ++i) {
    for (int bit = 0; bit < 8; ++bit) {
      bad = good;
      bad[i] ^= static_cast<std::uint8_t>(1 << bit);
      EXPECT_FALSE(decode_nats_frame(bad, env, inner, why)) << "byte " << i << " bit " << bit;
    }
  }
  // EndOfStream and Error are frame-subject messages too.
  EXPECT_TRUE(decode_nats_frame(
      encode_nats_frame({1, 3, false},
                        frame_message(MsgType::kEndOfStream, encode_end_of_stream({8}))),
      env, inner, why))
      << why;
}

NatsManifest manifest_for(const B& preamble, std::uint32_t chunk_bytes) {
  NatsManifest m;
  m.session = 99;
  m.chunk_bytes = chunk_bytes;
  m.preamble_bytes = preamble.size();
  m.chunks = static_cast<std::uint32_t>((preamble.size() + chunk_bytes - 1) / chunk_bytes);
  m.preamble_crc = crc32_of(preamble);
  m.session_info = frame_message(MsgType::kSessionInfo, B(72, 0));
  return m;
}

TEST(NatsManifest, RoundTripAndChunks) {
  B preamble(2500);
  for (std::size_t i = 0; i < preamble.size(); ++i) preamble[i] = static_cast<std::uint8_t>(i * 7);
  const NatsManifest m = manifest_for(preamble, 1024);
  ASSERT_EQ(m.chunks, 3u);
  std::string why;
  const auto back = decode_nats_manifest(encode_nats_manifest(m), why);
  ASSERT_TRUE(back) << why;
  EXPECT_EQ(back->session, 99u);
  EXPECT_EQ(back->chunks, 3u);
  EXPECT_EQ(back->preamble_bytes, 2500u);
  EXPECT_EQ(back->preamble_crc, m.preamble_crc);
  EXPECT_EQ(back->session_info, m.session_info);

  B joined;
  for (std::uint32_t k = 0; k < m.chunks; ++k) {
    const std::size_t begin = k * 1024u, end = std::min<std::size_t>(begin + 1024, 2500);
    const B c = encode_nats_chunk(
        99, k, std::span<const std::uint8_t>(preamble).subspan(begin, end - begin));
    const auto bytes = decode_nats_chunk(c, *back, k, why);
    ASSERT_TRUE(bytes) << why;
    joined.insert(joined.end(), bytes->begin(), bytes->end());
  }
  EXPECT_EQ(joined, preamble);
  // Wrong session, wrong index, wrong size.
  EXPECT_FALSE(decode_nats_chunk(encode_nats_chunk(98, 0, B(1024)), *back, 0, why));
  EXPECT_FALSE(decode_nats_chunk(encode_nats_chunk(99, 1, B(1024)), *back, 0, why));
  EXPECT_FALSE(decode_nats_chunk(encode_nats_chunk(99, 2, B(453)), *back, 2, why));
  EXPECT_FALSE(decode_nats_chunk(encode_nats_chunk(99, 3, B(0)), *back, 3, why));
  EXPECT_TRUE(decode_nats_chunk(encode_nats_chunk(99, 2, B(452)), *back, 2, why)) << why;
}

TEST(NatsManifest, RejectsBadCountsBeforeAllocating) {
  const B preamble(5000);
  std::string why;
  NatsManifest m = manifest_for(preamble, 1024);
  m.chunks = 4;  // ceil(5000 / 1024) = 5
  EXPECT_FALSE(decode_nats_manifest(encode_nats_manifest(m), why));
  m = manifest_for(preamble, 1024);
  m.preamble_bytes = kMaxNatsPreambleBytes + 1;
  EXPECT_FALSE(decode_nats_manifest(encode_nats_manifest(m), why));
  EXPECT_NE(why.find("exceeds the limit"), std::string::npos) << why;
  m = manifest_for(preamble, 1024);
  m.chunk_bytes = 10;
  EXPECT_FALSE(decode_nats_manifest(encode_nats_manifest(m), why));
  m = manifest_for(preamble, 1024);
  m.session_info.back() ^= 1;  // CRC
  EXPECT_FALSE(decode_nats_manifest(encode_nats_manifest(m), why));
  B cut = encode_nats_manifest(manifest_for(preamble, 1024));
  for (std::size_t n = 0; n < cut.size(); ++n)
    EXPECT_FALSE(decode_nats_manifest(std::span<const std::uint8_t>(cut).first(n), why)) << n;
}

}  // namespace
}  // namespace fapstream
