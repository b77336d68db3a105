// A live face over loopback: Live Link Face UDP packets (built here from a recorded capture,
// byte by byte as docs/livelink.md describes them) -> `encoder --livelink ... --listen` ->
// decoders. Head: Face Cap (Bannaflak); capture S07: Alexandre Donciu-Julin (MIT).
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <sys/socket.h>
#include <unistd.h>

#include <algorithm>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"
#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fap_table.hpp"

namespace fapstream::e2e {
namespace {

const std::string kData = FAPSTREAM_DATA_DIR;
const std::string kGlb = kData + "/threejs-facecap/facecap_decoded.glb";
const std::string kCsv = kData + "/livelinkface-csv/S07-001.csv";
const std::string kFdp = std::string(FAPSTREAM_SOURCE_DIR) + "/examples/facecap/facecap.fdp";
constexpr int kRows = 240;

#define REQUIRE_FACECAP()                                               \
  if (!std::filesystem::exists(kGlb) || !std::filesystem::exists(kCsv)) \
  FAIL() << "Face Cap head / Live Link capture missing under " << kData

// The packet value order (ARKit's enumeration); the CSV's column order differs.
const char* const kNames[61] = {"EyeBlinkLeft",
                                "EyeLookDownLeft",
                                "EyeLookInLeft",
                                "EyeLookOutLeft",
                                "EyeLookUpLeft",
                                "EyeSquintLeft",
                                "EyeWideLeft",
                                "EyeBlinkRight",
                                "EyeLookDownRight",
                                "EyeLookInRight",
                                "EyeLookOutRight",
                                "EyeLookUpRight",
                                "EyeSquintRight",
                                "EyeWideRight",
                                "JawForward",
                                "JawLeft",
                                "JawRight",
                                "JawOpen",
                                "MouthClose",
                                "MouthFunnel",
                                "MouthPucker",
                                "MouthLeft",
                                "MouthRight",
                                "MouthSmileLeft",
                                "MouthSmileRight",
                                "MouthFrownLeft",
                                "MouthFrownRight",
                                "MouthDimpleLeft",
                                "MouthDimpleRight",
                                "MouthStretchLeft",
                                "MouthStretchRight",
                                "MouthRollLower",
                                "MouthRollUpper",
                                "MouthShrugLower",
                                "MouthShrugUpper",
                                "MouthPressLeft",
                                "MouthPressRight",
                                "MouthLowerDownLeft",
                                "MouthLowerDownRight",
                                "MouthUpperUpLeft",
                                "MouthUpperUpRight",
                                "BrowDownLeft",
                                "BrowDownRight",
                                "BrowInnerUp",
                                "BrowOuterUpLeft",
                                "BrowOuterUpRight",
                                "CheekPuff",
                                "CheekSquintLeft",
                                "CheekSquintRight",
                                "NoseSneerLeft",
                                "NoseSneerRight",
                                "TongueOut",
                                "HeadYaw",
                                "HeadPitch",
                                "HeadRoll",
                                "LeftEyeYaw",
                                "LeftEyePitch",
                                "LeftEyeRoll",
                                "RightEyeYaw",
                                "RightEyePitch",
                                "RightEyeRoll"};

// The first `rows` rows of the capture: 61 values each, in packet order.
std::vector<std::vector<float>> capture_rows(int rows) {
  std::ifstream in(kCsv);
  std::string line;
  std::getline(in, line);
  std::map<std::string, std::size_t> col;
  {
    std::stringstream h(line);
    std::size_t i = 0;
    for (std::string f; std::getline(h, f, ',');) col[f] = i++;
  }
  std::vector<std::vector<float>> out;
  while (static_cast<int>(out.size()) < rows && std::getline(in, line)) {
    std::vector<std::string> f;
    std::stringstream r(line);
    for (std::string x; std::getline(r, x, ',');) f.push_back(x);
    std::vector<float> v;
    for (const char* n : kNames) v.push_back(std::stof(f.at(col.at(n))));
    out.push_back(v);
  }
  return out;
}

void put_be32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  for (int s = 24; s >= 0; s -= 8) b.push_back(static_cast<std::uint8_t>(v >> s));
}
std::uint32_t bits(float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}

// A version-6 packet: frame `frame` at 30/1 fps, the values (none: a header-only packet).
std::vector<std::uint8_t> packet(const std::string& subject, int frame,
                                 const std::vector<float>* values) {
  const std::string id = "1EACAA6D-D06B-4A50-9463-283791062EB9";
  std::vector<std::uint8_t> b{6};
  put_be32(b, static_cast<std::uint32_t>(id.size()));
  b.insert(b.end(), id.begin(), id.end());
  put_be32(b, static_cast<std::uint32_t>(subject.size()));
  b.insert(b.end(), subject.begin(), subject.end());
  put_be32(b, static_cast<std::uint32_t>(frame));
  put_be32(b, bits(0.f));
  put_be32(b, 30);
  put_be32(b, 1);
  if (values) {
    b.push_back(61);
    for (float v : *values) put_be32(b, bits(v));
  }
  return b;
}

struct Udp {
  int fd = ::socket(AF_INET, SOCK_DGRAM | SOCK_CLOEXEC, 0);
  sockaddr_in to{};
  explicit Udp(int port) {
    to.sin_family = AF_INET;
    to.sin_port = htons(static_cast<std::uint16_t>(port));
    to.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  }
  ~Udp() { ::close(fd); }
  void send(const std::vector<std::uint8_t>& b) const {
    ::sendto(fd, b.data(), b.size(), 0, reinterpret_cast<const sockaddr*>(&to), sizeof to);
  }
};

// Pacing of the sender (a phone sends a packet per frame; 4 ms keeps the run short while no
// decoder's queue fills). Not a synchronisation: nothing waits on it.
void pace_ms(int ms) { ::poll(nullptr, 0, ms); }

int count_of(const std::string& text, const std::string& what) {
  int n = 0;
  for (std::size_t at = text.find(what); at != std::string::npos; at = text.find(what, at + 1)) ++n;
  return n;
}

// The number before `what` in the encoder's final "livelink: ..." line.
double counter(const std::string& log, const std::string& what) {
  const auto line = log.rfind("livelink: ");
  if (line == std::string::npos) return NAN;
  const auto at = log.find(what, line);
  if (at == std::string::npos) return NAN;
  auto b = log.rfind(' ', at - 2);
  return std::atof(log.c_str() + b + 1);
}

// Largest difference in quantiser steps between two frames' common FAPs.
double worst_steps(const FapFrame& a, const FapFrame& b) {
  double w = 0;
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (a.has(fap) && b.has(fap))
      w = std::max<double>(w, std::abs(a.get(fap) - b.get(fap)) / fap_info(fap).quant_step);
  return w;
}

class LiveInput : public ::testing::Test {
 protected:
  // The CSV path's model and FAPs of the first kRows rows (encoder --weights --extract): the
  // reference, and the model the live encoder starts from (--model), so it starts quickly.
  void SetUp() override {
    if (!std::filesystem::exists(kGlb) || !std::filesystem::exists(kCsv)) return;
    dir = fresh_dir();
    std::ifstream in(kCsv);
    std::ofstream out(dir + "/cap.csv");
    std::string line;
    for (int i = 0; i <= kRows && std::getline(in, line); ++i) out << line << "\n";
    out.close();
    Child ex({FAPSTREAM_ENCODER_EXE, "--input", kGlb, "--weights", dir + "/cap.csv", "--fdp", kFdp,
              "--extract", dir + "/ex", "--quiet"},
             dir + "/extract.log");
    ASSERT_EQ(ex.wait(120), 0) << ex.log();
    rows = capture_rows(kRows);
  }
  Encoder start(const std::vector<std::string>& extra) {
    Encoder e =
        start_encoder(dir, join({"--livelink", "127.0.0.1:0", "--livelink-port-file",
                                 dir + "/udp.port", "--input", kGlb, "--model", dir + "/ex"},
                                extra));
    if (e.port > 0 && wait_for_file(dir + "/udp.port", 30, e.child.get()))
      udp_port = std::atoi(read_file(dir + "/udp.port").c_str());
    return e;
  }
  // Decoder "a": the first kRows frames into a.fap / a.json; returns it once it streams (null
  // if it does not within 60 s).
  std::unique_ptr<Child> start_first_decoder(Encoder& enc) {
    auto a = start_decoder(dir, enc.port,
                           {"--frames", std::to_string(kRows), "--save-fap", dir + "/a.fap",
                            "--stats-json", dir + "/a.json"},
                           "a");
    if (wait_until([&] { return count_of(enc.child->log(), "streaming (") == 1; }, 60) < 0)
      return nullptr;
    return a;
  }
  std::string dir;
  std::vector<std::vector<float>> rows;
  int udp_port = 0;
};

// The capture sent live through the encoder to 3 decoders: every decoder gets every frame, the
// broadcast (--record) equals the CSV path within one quantiser step frame for frame, and the
// decoded FAPs are the broadcast ones to the coder's hold (one step), the same in all three.
TEST_F(LiveInput, ReplayToThreeDecodersEqualsTheCsvPath) {
  REQUIRE_FACECAP();
  // Step bounds hold for the scalar codec (each FAP on its own grid); the transform-coded live
  // stream is judged on the mesh (TransformCodedLiveStreamStaysOnTheMesh).
  Encoder enc = start(
      {"--fps", "30", "--record", dir + "/rec.fap", "--clients", "3", "--fap-transform", "off"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  ASSERT_GT(udp_port, 0) << enc.child->log();
  std::vector<std::unique_ptr<Child>> decs;
  for (int i = 0; i < 3; ++i)
    decs.push_back(start_decoder(
        dir, enc.port,
        {"--frames", std::to_string(kRows), "--save-fap", dir + "/d" + std::to_string(i) + ".fap",
         "--stats-json", dir + "/d" + std::to_string(i) + ".json"},
        "dec" + std::to_string(i)));
  ASSERT_GE(wait_until([&] { return count_of(enc.child->log(), "streaming (higher") == 3; }, 60), 0)
      << enc.child->log();
  const Udp udp(udp_port);
  for (int r = 0; r < kRows; ++r) {
    udp.send(packet("phone", 1000 + r, &rows[static_cast<std::size_t>(r)]));
    pace_ms(4);
  }
  // Each decoder stops after the last frame (--frames), the encoder after 3 streams.
  for (auto& d : decs) ASSERT_EQ(d->wait(60), 0) << d->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const std::string log = enc.child->log();
  EXPECT_EQ(counter(log, "frames,"), kRows) << log;
  EXPECT_EQ(counter(log, "malformed"), 0) << log;

  const FapSequence want = read_fap_file(dir + "/ex/anim.fap");
  const FapSequence rec = read_fap_file(dir + "/rec.fap");
  ASSERT_EQ(rec.frames.size(), static_cast<std::size_t>(kRows));
  EXPECT_NEAR(rec.fps, 30.0, 1e-9);
  double worst = 0;
  for (int k = 0; k < kRows; ++k)
    worst = std::max(worst, worst_steps(rec.frames[k], want.frames[k]));
  EXPECT_LE(worst, 1.0 + 1e-6);
  std::vector<FapSequence> got;
  for (int i = 0; i < 3; ++i) {
    got.push_back(read_fap_file(dir + "/d" + std::to_string(i) + ".fap"));
    ASSERT_EQ(got.back().frames.size(), static_cast<std::size_t>(kRows)) << decs[i]->log();
    const std::string js = read_file(dir + "/d" + std::to_string(i) + ".json");
    EXPECT_EQ(json_number(js, "first_frame_index"), 0);
    EXPECT_EQ(json_number(js, "index_gaps"), 0);
  }
  // The scalar codec rounds the analysis's fractional FAPs to whole units (half a step), then
  // holds within one step of no change.
  for (int k = 0; k < kRows; ++k) {
    EXPECT_LE(worst_steps(got[0].frames[k], rec.frames[k]), 1.5 + 1e-6) << k;
    for (int i = 1; i < 3; ++i)
      for (int fap = 3; fap <= kNumFaps; ++fap)
        ASSERT_EQ(got[i].frames[k].get(fap), got[0].frames[k].get(fap)) << k << " " << fap;
  }
}

// One run with everything a network brings: garbage, truncated, oversized and wrong-version
// datagrams and a second phone on the same port, a decoder joining mid-capture, a 2 s pause
// and a resume; the first decoder's stream is the clean capture, the pause is in its stats.
TEST_F(LiveInput, SurvivesGarbageASecondSubjectALateJoinerAndAPause) {
  REQUIRE_FACECAP();
  Encoder enc = start({"--fps", "30", "--subject", "phone", "--intra-period", "1",
                       "--fap-transform", "off"});  // step bounds: the scalar codec
  ASSERT_GT(enc.port, 0) << enc.child->log();
  ASSERT_GT(udp_port, 0) << enc.child->log();
  auto a = start_first_decoder(enc);
  ASSERT_TRUE(a) << enc.child->log();
  const Udp udp(udp_port);
  const std::vector<std::uint8_t> good = packet("phone", 0, &rows[0]);
  std::vector<float> wide(61, 1.f);
  std::uint32_t seed = 7;
  auto junk = [&] {
    std::vector<std::uint8_t> b(seed % 400);
    for (auto& x : b) x = static_cast<std::uint8_t>((seed = seed * 1103515245u + 12345u) >> 16);
    return b;
  };
  int frame = 5000, garbage = 0, other = 0;
  auto send_rows = [&](int from, int to) {
    for (int r = from; r < to; ++r, ++frame) {
      udp.send(packet("phone", frame, &rows[static_cast<std::size_t>(r)]));
      if (r % 3 == 0) {
        udp.send(packet("other phone", frame + 7, &wide));  // another subject, same port
        ++other;
      }
      if (r % 4 == 1) {
        std::vector<std::uint8_t> b;
        switch ((r / 4) % 5) {
          case 0:
            b = junk();
            b.insert(b.begin(), 6);
            break;  // garbage
          case 1:
            b.assign(good.begin(), good.begin() + 100);
            break;  // truncated
          case 2:
            b = good;
            b.resize(2000, 0);
            break;  // oversized
          case 3:
            b = good;
            b[0] = 5;
            break;  // unknown version
          default:  // a NaN weight
            b = good;
            b[b.size() - 244] = 0x7f;
            b[b.size() - 243] = 0xc0;
        }
        udp.send(b);
        ++garbage;
      }
      pace_ms(4);
    }
  };
  send_rows(0, 100);
  auto b = start_decoder(dir, enc.port,
                         {"--save-fap", dir + "/b.fap", "--stats-json", dir + "/b.json"}, "b");
  ASSERT_GE(wait_until([&] { return count_of(enc.child->log(), "streaming (") == 2; }, 60), 0);
  send_rows(100, 160);
  // The phone pauses for 2 s (60 frames of timecode pass); the encoder keeps serving.
  const double t0 = now_s();
  while (now_s() - t0 < 2.0) pace_ms(50);
  frame += 60;
  send_rows(160, kRows);
  ASSERT_EQ(a->wait(60), 0) << a->log();  // A has every frame
  enc.child->signal(SIGINT);
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  b->wait(30);  // B ends on the server's shutdown Error
  const std::string log = enc.child->log();
  EXPECT_EQ(counter(log, "frames,"), kRows) << log;
  EXPECT_EQ(counter(log, "other subject"), other) << log;
  EXPECT_EQ(counter(log, "malformed"), garbage) << log;

  const FapSequence fa = read_fap_file(dir + "/a.fap");
  const FapSequence fb = read_fap_file(dir + "/b.fap");
  ASSERT_EQ(fa.frames.size(), static_cast<std::size_t>(kRows)) << a->log();
  const FapSequence want = read_fap_file(dir + "/ex/anim.fap");
  for (int k = 0; k < kRows; ++k)  // live within one step, coded within one more
    EXPECT_LE(worst_steps(fa.frames[k], want.frames[k]), 2.0 + 1e-6) << k;
  // The late joiner entered mid-capture, at a refresh frame, and from then on decodes exactly
  // what A decodes (row r has index r before the pause).
  const double first = json_number(read_file(dir + "/b.json"), "first_frame_index");
  ASSERT_GE(first, 100);
  ASSERT_LE(first, 160);
  ASSERT_GT(fb.frames.size(), 60u);
  const auto off = static_cast<std::size_t>(first);
  ASSERT_LE(off + fb.frames.size(), fa.frames.size());
  for (std::size_t k = 0; k < fb.frames.size(); ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap)
      ASSERT_EQ(fb.frames[k].get(fap), fa.frames[off + k].get(fap)) << k << " " << fap;
  const std::string ja = read_file(dir + "/a.json");
  EXPECT_EQ(json_number(ja, "index_gaps"), 1);
  EXPECT_EQ(json_number(ja, "indices_missing"), 60);
  EXPECT_NEAR(json_number(ja, "longest_hold_s"), 61 / 30.0, 1e-4);
}

// By default live input is transform-coded with the basis fitted on the model's training FAPs
// (here the capture's first kRows rows); the phone then sends the next kRows rows, which the
// training never saw. Two decoders, the second joining mid-capture: from its first frame it
// decodes exactly what the first decodes, and on the mesh the decoded stream stays within
// kCodecPct of the broadcast FAPs (--record, the codec's input), the codec's share of the
// error, for fewer bits than the scalar codec (measured in protocol 7: 52.1 bits/frame at 0.064%
// ES0 since the transform metric's floor is absolute, 74.9 at 0.065% before, which the bits bound
// now fails; 84.7 at 0.171% when the 1/256-unit fractions were rounded away; with --fap-transform
// off the same packets take 101.0 bits/frame at 0.453%, failing both bounds).
TEST_F(LiveInput, TransformCodedLiveStreamStaysOnTheMesh) {
  REQUIRE_FACECAP();
  constexpr double kCodecPct = 0.1;
  const std::vector<std::vector<float>> all = capture_rows(2 * kRows);
  ASSERT_EQ(all.size(), static_cast<std::size_t>(2 * kRows));
  Encoder enc = start({"--fps", "30", "--record", dir + "/rec.fap"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  ASSERT_GT(udp_port, 0) << enc.child->log();
  auto a = start_first_decoder(enc);
  ASSERT_TRUE(a) << enc.child->log();
  EXPECT_NE(enc.child->log().find("FAPs transform-coded"), std::string::npos) << enc.child->log();
  const Udp udp(udp_port);
  auto send_rows = [&](int from, int to) {
    for (int r = from; r < to; ++r) {
      udp.send(packet("phone", r, &all[static_cast<std::size_t>(kRows + r)]));
      pace_ms(4);
    }
  };
  send_rows(0, 100);
  auto b = start_decoder(dir, enc.port,
                         {"--save-fap", dir + "/b.fap", "--stats-json", dir + "/b.json"}, "b");
  ASSERT_GE(wait_until([&] { return count_of(enc.child->log(), "streaming (") == 2; }, 60), 0);
  send_rows(100, kRows);
  ASSERT_EQ(a->wait(60), 0) << a->log();
  enc.child->signal(SIGINT);
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  b->wait(30);  // B ends on the server's shutdown Error
  const FapSequence fa = read_fap_file(dir + "/a.fap");
  const FapSequence fb = read_fap_file(dir + "/b.fap");
  const FapSequence rec = read_fap_file(dir + "/rec.fap");
  ASSERT_EQ(fa.frames.size(), static_cast<std::size_t>(kRows)) << a->log();
  ASSERT_EQ(rec.frames.size(), static_cast<std::size_t>(kRows));
  const double first = json_number(read_file(dir + "/b.json"), "first_frame_index");
  ASSERT_GE(first, 100);
  ASSERT_LT(first, kRows);
  const auto off = static_cast<std::size_t>(first);
  ASSERT_GT(fb.frames.size(), 30u);
  ASSERT_LE(off + fb.frames.size(), fa.frames.size());
  for (std::size_t k = 0; k < fb.frames.size(); ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap)
      ASSERT_EQ(fb.frames[k].get(fap), fa.frames[off + k].get(fap)) << k << " " << fap;
  const double bits = json_number(read_file(dir + "/a.json"), "fap_bits_per_frame");
  EXPECT_GT(bits, 35);
  EXPECT_LT(bits, 65);
  const double pct = mesh_rms_pct_es0(load_model_dir(dir + "/ex"), rec.frames, fa.frames);
  std::printf("transform-coded live: %.1f bits/frame, codec error %.3f%% ES0\n", bits, pct);
  EXPECT_LT(pct, kCodecPct);
  EXPECT_GT(pct, 0.005);  // quantised
}

// SIGINT while packets flow: the encoder exits 0 and the recording is a whole .fap file.
TEST_F(LiveInput, SigintWhilePacketsFlowLeavesAWholeRecording) {
  REQUIRE_FACECAP();
  Encoder enc = start({"--fps", "30", "--record", dir + "/rec.fap"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  ASSERT_GT(udp_port, 0) << enc.child->log();
  const Udp udp(udp_port);
  int sent = 0;
  for (int r = 0; r < kRows; ++r, ++sent) {
    if (r == 120) enc.child->signal(SIGINT);
    if (r > 120 && !enc.child->running()) break;
    udp.send(packet("phone", r, &rows[static_cast<std::size_t>(r)]));
    pace_ms(3);
  }
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const FapSequence rec = read_fap_file(dir + "/rec.fap");  // throws if not whole
  EXPECT_GE(rec.frames.size(), 100u);
  EXPECT_LE(rec.frames.size(), static_cast<std::size_t>(sent));
  EXPECT_FALSE(std::filesystem::exists(dir + "/rec.fap.tmp"));
}

// The project's own sender: scripts/livelink-replay plays the CSV at its timecodes' pace (60
// fps timecode, a row every 2 frames); the encoder takes the stream's rate from the packets.
TEST_F(LiveInput, ReplayScriptDrivesTheEncoder) {
  REQUIRE_FACECAP();
  if (std::system("python3 -c pass >/dev/null 2>&1") != 0) GTEST_SKIP() << "no python3";
  Encoder enc = start({"--record", dir + "/rec.fap"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  ASSERT_GT(udp_port, 0) << enc.child->log();
  Child replay({std::string(FAPSTREAM_SOURCE_DIR) + "/scripts/livelink-replay", dir + "/cap.csv",
                "--to", "127.0.0.1:" + std::to_string(udp_port), "--rows", "45"},
               dir + "/replay.log");
  ASSERT_EQ(replay.wait(30), 0) << replay.log();
  ASSERT_GE(
      wait_until([&] { return enc.child->log().find("live input at 60 fps") != std::string::npos; },
                 10),
      0)
      << enc.child->log();
  enc.child->signal(SIGINT);
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const FapSequence rec = read_fap_file(dir + "/rec.fap");
  EXPECT_NEAR(rec.fps, 60.0, 1e-9);
  EXPECT_EQ(rec.frames.size(), 89u);  // 45 rows, every second timecode frame held
  const FapSequence want = read_fap_file(dir + "/ex/anim.fap");
  for (std::size_t r = 0; r < 45; ++r)
    EXPECT_LE(worst_steps(rec.frames[2 * r], want.frames[r]), 1.0 + 1e-6);
}

}  // namespace
}  // namespace fapstream::e2e
