// encoder --listen and decoder --connect as processes over loopback TCP.
#include <signal.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"
#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/protocol/fap_codec.hpp"
#include "fapstream/protocol/session.hpp"

namespace fapstream::e2e {
namespace {

// Small model and short animation: most of each test is process start-up.
const std::vector<std::string> kSmall = {"--vertices", "2000", "--seconds", "2"};

// A framed Hello written by hand (docs/protocol.md): type 1, u32 length, u32 CRC-32, payload
// "FAPS", u16 version, u8 mode, u16 token length, token.
std::vector<std::uint8_t> raw_hello(unsigned version, const std::string& token) {
  std::vector<std::uint8_t> payload = {'F', 'A', 'P', 'S'};
  put_u16(payload, version);
  payload.push_back(0);  // lower mode
  put_u16(payload, static_cast<unsigned>(token.size()));
  payload.insert(payload.end(), token.begin(), token.end());
  std::vector<std::uint8_t> frame = {1};
  put_u32(frame, static_cast<std::uint32_t>(payload.size()));
  put_u32(frame,
          static_cast<std::uint32_t>(crc32(0, payload.data(), static_cast<uInt>(payload.size()))));
  frame.insert(frame.end(), payload.begin(), payload.end());
  return frame;
}

// Checks that `reply` is exactly one well-formed Error frame and returns its code (-1 if not).
int error_code_of(const std::vector<std::uint8_t>& reply) {
  if (reply.size() < 9 + 4 || reply[0] != 3) return -1;
  const std::uint32_t len = get_u32(reply, 1);
  if (reply.size() != 9 + len) return -1;
  if (get_u32(reply, 5) != crc32(0, reply.data() + 9, len)) return -1;
  const unsigned text_len = reply[11] | (reply[12] << 8);
  if (4 + text_len != len) return -1;
  return reply[9] | (reply[10] << 8);
}

// The scalar codec's bounds (each FAP within the hold of the truth): --fap-transform off; the
// transform-coded default is FacecapStream.TransformCodedStreamStaysOnTheMesh.
TEST(Stream, ThreeDecodersReceiveIdenticalFapsWithinTheQuantiserStep) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(
      dir, join(kSmall, {"--clients", "3", "--fap-quant", "2", "--fap-transform", "off"}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  std::vector<std::unique_ptr<Child>> decs;
  for (int i = 0; i < 3; ++i) {
    const std::string n = std::to_string(i);
    decs.push_back(start_decoder(
        dir, enc.port,
        {"--save-fap", dir + "/d" + n + ".fap", "--stats-json", dir + "/s" + n + ".json"},
        "dec" + n));
  }
  for (auto& d : decs) ASSERT_EQ(d->wait(60), 0) << d->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();

  const std::string fap0 = read_file(dir + "/d0.fap");
  ASSERT_FALSE(fap0.empty());
  EXPECT_EQ(read_file(dir + "/d1.fap"), fap0);
  EXPECT_EQ(read_file(dir + "/d2.fap"), fap0);
  const std::string stats = read_file(dir + "/s0.json");
  EXPECT_EQ(json_number(stats, "frames"), 50);
  // Not --realtime: sent as fast as read, so the decoder says its latency is queueing.
  EXPECT_NE(stats.find("\"paced\": false"), std::string::npos) << stats;
  EXPECT_EQ(json_number(stats, "fap_quant"), 2);
  EXPECT_GT(json_number(stats, "preamble_bytes"), 1000);
  EXPECT_GT(json_number(stats, "fap_bits_per_frame"), 8);
  EXPECT_LT(json_number(stats, "fap_bits_per_frame"), 68 * 16);
  EXPECT_GT(json_number(stats, "total_bytes"),
            json_number(stats, "preamble_bytes") + json_number(stats, "fap_payload_bytes"));

  // The received values are the truth quantised with step QP x fap_quant (closed loop).
  const FapSequence got = read_fap_file(dir + "/d0.fap");
  const BuiltinFace face = make_builtin_face(2000, 1);
  EXPECT_EQ(json_number(stats, "vertex_count"), double(face.model.mesh.vertex_count()));
  const FapSequence truth = make_builtin_performance(face, 2.0, 25.0, 1);
  ASSERT_EQ(got.frames.size(), truth.frames.size());
  EXPECT_EQ(got.fps, 25.0);
  ASSERT_EQ(got.head_translation.size(), truth.head_translation.size());
  // The quantiser's closed-loop reference with the encoder's default hold and the ranges and
  // predictors it fits to the clip (so nothing is clamped): compare with it bit for bit.
  CodecParams params;
  params.codec = CodecId::kFapstream;
  params.fap_quant = 2;
  params.intra_period = intra_period_for(25.0, 2.0);
  params.mask = sequence_mask(truth);
  QuantTuning tuning;
  tuning.hold = kDefaultHold;
  fit_codec(params, truth.frames, tuning);
  const std::vector<FapFrame> expected = reconstruct_sequence(params, truth.frames, tuning);
  int held = 0;
  int checked = 0;
  for (std::size_t k = 0; k < truth.frames.size(); ++k) {
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      if (!truth.frames[k].has(fap)) continue;
      ASSERT_TRUE(got.frames[k].has(fap)) << "frame " << k << " FAP " << fap;
      EXPECT_EQ(got.frames[k].get(fap), expected[k].get(fap)) << "frame " << k << " FAP " << fap;
      // And the reference itself is within the hold (one quantiser step) of the truth.
      const double step = fap_info(fap).quant_step * 2.0;
      const double e = std::abs(expected[k].get(fap) - truth.frames[k].get(fap));
      EXPECT_LE(e, kDefaultHold * step + 1e-3) << "frame " << k << " FAP " << fap;
      held += e > step / 2 + 1e-3;
      ++checked;
    }
    if (!truth.head_translation.empty()) {
      for (int c = 0; c < 3; ++c) {
        EXPECT_NEAR(got.head_translation[k][c], truth.head_translation[k][c], 1e-5);
      }
    }
  }
  EXPECT_GT(checked, 50 * 20);
  EXPECT_GT(held, 0);  // the default hold is in effect: some values are off by more than step/2
  const std::string log = enc.child->log();
  EXPECT_NE(log.find("listening on 127.0.0.1:" + std::to_string(enc.port)), std::string::npos);
  EXPECT_NE(log.find("served 3 streams"), std::string::npos) << log;
}

TEST(Stream, LowerModeGetsNoPreambleAndTheSameFaps) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, join(kSmall, {"--clients", "2", "--codec", "mpeg4"}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto hi = start_decoder(dir, enc.port, {"--save-fap", dir + "/hi.fap"}, "hi");
  auto lo = start_decoder(
      dir, enc.port, {"--lower", "--save-fap", dir + "/lo.fap", "--stats-json", dir + "/lo.json"},
      "lo");
  ASSERT_EQ(hi->wait(60), 0) << hi->log();
  ASSERT_EQ(lo->wait(60), 0) << lo->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const std::string stats = read_file(dir + "/lo.json");
  EXPECT_EQ(json_number(stats, "preamble_bytes"), 0);
  EXPECT_EQ(json_number(stats, "Model"), 0);
  EXPECT_EQ(json_number(stats, "frames"), 50);
  EXPECT_NE(stats.find("\"mode\": \"lower\""), std::string::npos);
  EXPECT_NE(stats.find("\"codec\": \"mpeg4\""), std::string::npos);
  // Lower mode animates the decoder's own built-in face.
  EXPECT_GT(json_number(stats, "vertex_count"), 10000);
  const std::string a = read_file(dir + "/hi.fap");
  ASSERT_FALSE(a.empty());
  EXPECT_EQ(read_file(dir + "/lo.fap"), a);
}

// A decoder joins a shared timeline (25 fps, 3 s = 75 frames, intra every `intra_period` s)
// once the first has shown frame 12: it starts at the next frame broadcast, bridged to the
// timeline's next intra frame by a coder of its own, and decodes the same values throughout.
void late_joiner_starts_at_once(const char* intra_period) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--seconds", "3", "--live",
                                    "--intra-period", intra_period, "--clients", "2"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto first = start_decoder(dir, enc.port,
                             {"--dump", dir + "/first", "--format", "obj", "--save-fap",
                              dir + "/first.fap", "--stats-json", dir + "/first.json"},
                             "first");
  // Join once the first decoder has shown frame 12 (past the intra frames 0 and 10).
  ASSERT_TRUE(wait_for_file(dir + "/first/frame_000012.obj", 30, first.get())) << first->log();
  auto late = start_decoder(
      dir, enc.port, {"--save-fap", dir + "/late.fap", "--stats-json", dir + "/late.json"}, "late");
  ASSERT_EQ(first->wait(60), 0) << first->log();
  ASSERT_EQ(late->wait(60), 0) << late->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();

  const std::string fs = read_file(dir + "/first.json"), ls = read_file(dir + "/late.json");
  EXPECT_EQ(json_number(fs, "first_frame_index"), 0);
  EXPECT_EQ(json_number(fs, "frames"), 75);
  const double start = json_number(ls, "first_frame_index");
  EXPECT_GE(start, 13);
  EXPECT_LT(start, 75);
  EXPECT_EQ(json_number(ls, "frames_skipped"), 0);
  EXPECT_EQ(json_number(ls, "frames"), 75 - start);

  const FapSequence a = read_fap_file(dir + "/first.fap");
  const FapSequence b = read_fap_file(dir + "/late.fap");
  ASSERT_EQ(a.frames.size(), 75u);
  ASSERT_EQ(b.frames.size(), 75u - static_cast<std::size_t>(start));
  for (std::size_t k = 0; k < b.frames.size(); ++k) {
    const FapFrame& x = a.frames[k + static_cast<std::size_t>(start)];
    const FapFrame& y = b.frames[k];
    ASSERT_EQ(x.mask, y.mask) << k;
    for (int fap = 3; fap <= kNumFaps; ++fap)
      if (x.has(fap)) {
        ASSERT_EQ(x.get(fap), y.get(fap)) << "late frame " << k << " FAP " << fap;
      }
  }
}

// Intra every 0.4 s: the bridge lasts until the next multiple of 10.
TEST(Stream, LiveLateJoinerStartsAtOnceWithTheSameValues) { late_joiner_starts_at_once("0.4"); }

// Intra every 10 s: no intra frame after frame 0 in the 75, so a joiner that waited for one
// would get no frame at all.
TEST(Stream, LiveLateJoinerOfALongIntraPeriodStartsAtOnce) { late_joiner_starts_at_once("10"); }

// --live-wait 3: the shared timeline waits for the third decoder, so all three see every frame
// from frame 0, although the second and third connect only after the first is streaming.
TEST(Stream, LiveWaitStartsTheTimelineForTheFirstDecodersTogether) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--seconds", "2", "--live", "--realtime",
                                    "--live-wait", "3", "--clients", "3"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  std::vector<std::unique_ptr<Child>> decs;
  for (int i = 0; i < 3; ++i) {
    const std::string n = std::to_string(i);
    decs.push_back(
        start_decoder(dir, enc.port, {"--stats-json", dir + "/s" + n + ".json"}, "d" + n));
    // The next one connects once this one is streaming (the encoder logs it).
    const auto streaming = [&] {
      const std::string log = enc.child->log();
      std::size_t n = 0;
      for (auto at = log.find("streaming ("); at != std::string::npos;
           at = log.find("streaming (", at + 1))
        ++n;
      return n >= static_cast<std::size_t>(i + 1);
    };
    ASSERT_GE(wait_until(streaming, 30), 0) << enc.child->log();
  }
  for (auto& d : decs) ASSERT_EQ(d->wait(60), 0) << d->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  for (int i = 0; i < 3; ++i) {
    const std::string js = read_file(dir + "/s" + std::to_string(i) + ".json");
    EXPECT_EQ(json_number(js, "first_frame_index"), 0) << i;
    EXPECT_EQ(json_number(js, "frames"), 50) << i;  // 2 s at 25 fps, none skipped
    EXPECT_EQ(json_number(js, "frames_skipped"), 0) << i;
    EXPECT_NE(js.find("\"paced\": true"), std::string::npos) << js;  // --realtime
  }
}

TEST(Stream, LiveWaitIsCheckedAgainstLiveAndMaxClients) {
  const std::string dir = fresh_dir();
  for (const std::vector<std::string>& bad :
       {std::vector<std::string>{"--live-wait", "2"},
        std::vector<std::string>{"--live", "--live-wait", "0"},
        std::vector<std::string>{"--live", "--live-wait", "5", "--max-clients", "4"}}) {
    Encoder enc = start_encoder(dir, bad);
    EXPECT_EQ(enc.port, 0);
    EXPECT_EQ(enc.child->wait(30), 1) << enc.child->log();
    EXPECT_NE(enc.child->log().find("--live-wait"), std::string::npos) << enc.child->log();
  }
}

TEST(Stream, DecoderKilledMidStreamDoesNotDisturbTheOthers) {
  const std::string dir = fresh_dir();
  Encoder enc =
      start_encoder(dir, {"--vertices", "2000", "--seconds", "3", "--realtime", "--clients", "3"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto victim =
      start_decoder(dir, enc.port, {"--dump", dir + "/victim", "--format", "obj"}, "victim");
  auto a = start_decoder(dir, enc.port, {"--stats-json", dir + "/a.json"}, "a");
  auto b = start_decoder(dir, enc.port, {"--stats-json", dir + "/b.json"}, "b");
  ASSERT_TRUE(wait_for_file(dir + "/victim/frame_000005.obj", 30, victim.get())) << victim->log();
  victim->signal(SIGKILL);
  EXPECT_EQ(victim->wait(10), 128 + SIGKILL);
  ASSERT_EQ(a->wait(60), 0) << a->log();
  ASSERT_EQ(b->wait(60), 0) << b->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  EXPECT_EQ(json_number(read_file(dir + "/a.json"), "frames"), 75);
  EXPECT_EQ(json_number(read_file(dir + "/b.json"), "frames"), 75);
  const std::string log = enc.child->log();
  // Two clean ends and one drop ("closed the connection", a failed write, or a reset: a process
  // killed with unread data in its socket makes the kernel answer with RST).
  std::size_t ends = 0;
  for (auto p = log.find("disconnected: end of stream"); p != std::string::npos;
       p = log.find("disconnected: end of stream", p + 1))
    ++ends;
  EXPECT_EQ(ends, 2u) << log;
  EXPECT_TRUE(log.find("disconnected: client closed the connection") != std::string::npos ||
              log.find("disconnected: write failed") != std::string::npos ||
              log.find("disconnected: read failed: Connection reset by peer") != std::string::npos)
      << log;
}

TEST(Stream, VersionMismatchIsAnsweredWithAnErrorMessage) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, join(kSmall, {"--clients", "1"}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  const int fd = connect_tcp(enc.port);
  ASSERT_GE(fd, 0);
  const auto hello = raw_hello(99, "");
  ASSERT_TRUE(send_all(fd, hello.data(), hello.size()));
  bool closed = false;
  const auto reply = read_until_closed(fd, 10, &closed);
  ::close(fd);
  EXPECT_TRUE(closed);
  EXPECT_EQ(error_code_of(reply), 1) << reply.size() << " bytes";  // kVersionMismatch
  // The right version on the same server still works.
  auto d = start_decoder(dir, enc.port, {"--stats-json", dir + "/s.json"}, "dec");
  ASSERT_EQ(d->wait(60), 0) << d->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  EXPECT_EQ(json_number(read_file(dir + "/s.json"), "frames"), 50);
  EXPECT_NE(enc.child->log().find("version mismatch"), std::string::npos) << enc.child->log();
}

TEST(Stream, GarbageHttpAndSilentClientsAreRefusedWhileADecoderIsUnaffected) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--seconds", "3", "--realtime",
                                    "--clients", "1", "--handshake-timeout", "1"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto good = start_decoder(dir, enc.port, {"--stats-json", dir + "/good.json"}, "good");
  const int garbage = connect_tcp(enc.port), http = connect_tcp(enc.port),
            silent = connect_tcp(enc.port);
  ASSERT_GE(garbage, 0);
  ASSERT_GE(http, 0);
  ASSERT_GE(silent, 0);
  std::vector<std::uint8_t> junk(64);
  for (std::size_t i = 0; i < junk.size(); ++i) junk[i] = static_cast<std::uint8_t>(0xff - i * 37);
  ASSERT_TRUE(send_all(garbage, junk.data(), junk.size()));
  const std::string get = "GET / HTTP/1.1\r\nHost: localhost\r\n\r\n";
  ASSERT_TRUE(send_all(http, get.data(), get.size()));
  const double t0 = now_s();
  for (int fd : {garbage, http}) {
    bool closed = false;
    const auto reply = read_until_closed(fd, 5, &closed);
    EXPECT_TRUE(closed);
    EXPECT_EQ(error_code_of(reply), 4) << reply.size();  // kBadMessage
    ::close(fd);
  }
  EXPECT_LT(now_s() - t0, 4.0);
  bool closed = false;
  const auto reply = read_until_closed(silent, 8, &closed);
  const double silent_s = now_s() - t0;
  ::close(silent);
  EXPECT_TRUE(closed);
  EXPECT_EQ(error_code_of(reply), 4);
  EXPECT_GT(silent_s, 0.8);  // the 1 s handshake timeout, not earlier
  EXPECT_LT(silent_s, 4.0);
  ASSERT_EQ(good->wait(60), 0) << good->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  EXPECT_EQ(json_number(read_file(dir + "/good.json"), "frames"), 75);
  EXPECT_NE(enc.child->log().find("handshake timeout"), std::string::npos);
}

TEST(Stream, WrongOrMissingTokenIsRefused) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, join(kSmall, {"--clients", "1", "--token", "s3cret"}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto wrong = start_decoder(dir, enc.port, {"--token", "s3creT"}, "wrong");
  EXPECT_EQ(wrong->wait(60), 1);
  EXPECT_NE(wrong->log().find("bad token"), std::string::npos) << wrong->log();
  auto none = start_decoder(dir, enc.port, {}, "none");
  EXPECT_EQ(none->wait(60), 1);
  EXPECT_NE(none->log().find("bad token"), std::string::npos) << none->log();
  auto right =
      start_decoder(dir, enc.port, {"--token", "s3cret", "--stats-json", dir + "/s.json"}, "right");
  ASSERT_EQ(right->wait(60), 0) << right->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  EXPECT_EQ(json_number(read_file(dir + "/s.json"), "frames"), 50);
}

TEST(Stream, TooManyClientsAreRefused) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--seconds", "3", "--realtime",
                                    "--clients", "1", "--max-clients", "1"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto first = start_decoder(dir, enc.port, {"--dump", dir + "/first", "--format", "obj"}, "first");
  ASSERT_TRUE(wait_for_file(dir + "/first/frame_000001.obj", 30, first.get())) << first->log();
  auto second = start_decoder(dir, enc.port, {}, "second");
  EXPECT_EQ(second->wait(60), 1);
  EXPECT_NE(second->log().find("too many clients"), std::string::npos) << second->log();
  ASSERT_EQ(first->wait(60), 0) << first->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
}

TEST(Stream, SigtermSendsShuttingDownAndTheDecoderFailsClearly) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--live", "--loop"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto d =
      start_decoder(dir, enc.port,
                    {"--dump", dir + "/d", "--format", "obj", "--save-fap", dir + "/d.fap"}, "dec");
  ASSERT_TRUE(wait_for_file(dir + "/d/frame_000003.obj", 30, d.get())) << d->log();
  enc.child->signal(SIGTERM);
  EXPECT_EQ(enc.child->wait(10), 0) << enc.child->log();
  EXPECT_EQ(d->wait(30), 1);
  EXPECT_NE(d->log().find("server shutting down"), std::string::npos) << d->log();
  // What was received is still saved, whole.
  const FapSequence got = read_fap_file(dir + "/d.fap");
  EXPECT_GE(got.frames.size(), 4u);
}

TEST(Stream, EncoderDyingMidStreamIsReportedAndDumpsStayWhole) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--live", "--loop"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto d = start_decoder(dir, enc.port, {"--dump", dir + "/d", "--format", "obj"}, "dec");
  ASSERT_TRUE(wait_for_file(dir + "/d/frame_000003.obj", 30, d.get())) << d->log();
  enc.child->signal(SIGKILL);
  EXPECT_EQ(enc.child->wait(10), 128 + SIGKILL);
  EXPECT_EQ(d->wait(30), 1);
  EXPECT_NE(d->log().find("mid-stream"), std::string::npos) << d->log();
  const auto v = obj_positions(dir + "/d/frame_000003.obj");
  EXPECT_EQ(v.size(), obj_positions(dir + "/d/frame_000000.obj").size());
  EXPECT_GT(v.size(), 3u * 2000u - 1);
}

TEST(Stream, ReconnectResumesALiveStreamOnARestartedEncoder) {
  const std::string dir = fresh_dir();
  Encoder one = start_encoder(dir, {"--vertices", "2000", "--live", "--loop"}, "one");
  ASSERT_GT(one.port, 0) << one.child->log();
  auto d = start_decoder(dir, one.port,
                         {"--reconnect", "--dump", dir + "/d", "--format", "obj", "--stats-json",
                          dir + "/d.json", "--save-fap", dir + "/d.fap"},
                         "dec");
  ASSERT_TRUE(wait_for_file(dir + "/d/frame_000003.obj", 30, d.get())) << d->log();
  one.child->signal(SIGTERM);
  ASSERT_EQ(one.child->wait(10), 0) << one.child->log();
  // Same port, a finite live stream this time (intra every 0.4 s): the decoder comes back.
  Encoder two = start_encoder(
      dir,
      {"--vertices", "2000", "--live", "--seconds", "1", "--intra-period", "0.4", "--clients", "1"},
      "two", "127.0.0.1:" + std::to_string(one.port));
  ASSERT_EQ(two.port, one.port) << two.child->log();
  ASSERT_EQ(d->wait(60), 0) << d->log();
  ASSERT_EQ(two.child->wait(30), 0) << two.child->log();
  const std::string stats = read_file(dir + "/d.json");
  EXPECT_GE(json_number(stats, "reconnects"), 1);
  const double frames = json_number(stats, "frames");
  EXPECT_GE(frames, 4 + 1);
  EXPECT_EQ(read_fap_file(dir + "/d.fap").frames.size(), static_cast<std::size_t>(frames));
  EXPECT_NE(d->log().find("reconnecting"), std::string::npos) << d->log();
}

TEST(Stream, ObjDumpFromConnectMatchesPlayOfTheSavedFap) {
  const std::string dir = fresh_dir();
  // The decoder's --play uses its built-in face (20000 vertices, seed 1): stream that face.
  Encoder enc = start_encoder(dir, {"--vertices", "20000", "--seconds", "0.4", "--clients", "1"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto d = start_decoder(dir, enc.port,
                         {"--dump", dir + "/net", "--format", "obj", "--save-fap", dir + "/r.fap"},
                         "net");
  ASSERT_EQ(d->wait(120), 0) << d->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  Child play({FAPSTREAM_DECODER_EXE, "--play", dir + "/r.fap", "--dump", dir + "/file", "--format",
              "obj", "--quiet"},
             dir + "/play.log");
  ASSERT_EQ(play.wait(120), 0) << play.log();
  for (int k = 0; k < 10; ++k) {
    char name[32];
    std::snprintf(name, sizeof name, "/frame_%06d.obj", k);
    const auto a = obj_positions(dir + "/net" + name);
    const auto b = obj_positions(dir + "/file" + name);
    ASSERT_EQ(a.size(), b.size()) << name;
    ASSERT_GT(a.size(), 3u * 10000u);
    double worst = 0;
    for (std::size_t i = 0; i < a.size(); ++i)
      worst = std::max(worst, double(std::abs(a[i] - b[i])));
    EXPECT_LE(worst, 1e-5) << name;
  }
  EXPECT_FALSE(file_exists(dir + "/net/frame_000010.obj"));
}

}  // namespace
}  // namespace fapstream::e2e
