// Live Link Face UDP packets (the strict parser) and the per-packet analysis against the CSV
// path on the Face Cap head. Head: Face Cap (Bannaflak); capture S07: Alexandre Donciu-Julin (MIT).
#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <limits>
#include <sstream>
#include <string>

#include <gtest/gtest.h>

#include "encoder/facecap_data.hpp"

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/live_frame.hpp"
#include "fapstream/encoder/livelink.hpp"
#include "fapstream/encoder/livelink_packet.hpp"
#include "fapstream/protocol/fap_codec.hpp"

namespace fapstream {
namespace {

using namespace test_data;

std::vector<std::uint8_t> hex(std::string_view h) {
  std::vector<std::uint8_t> out;
  for (std::size_t i = 0; i + 1 < h.size(); i += 2)
    out.push_back(static_cast<std::uint8_t>(std::stoi(std::string(h.substr(i, 2)), nullptr, 16)));
  return out;
}

// The test vector of shared/formats.md, completed to a full packet with 60 more values.
std::vector<std::uint8_t> phone_packet() {
  std::vector<std::uint8_t> b = hex("0600000024");
  const std::string id = "1EACAA6D-D06B-4A50-9463-283791062EB9", name = "Ahmeds_iPhone";
  b.insert(b.end(), id.begin(), id.end());
  const auto len = hex("0000000d");
  b.insert(b.end(), len.begin(), len.end());
  b.insert(b.end(), name.begin(), name.end());
  const auto rest = hex("0010b89b3eb0cb800000003c000000013d3e7a4b77");
  b.insert(b.end(), rest.begin(), rest.end());
  for (int i = 1; i < 61; ++i) b.insert(b.end(), {0x3d, 0xcc, 0xcc, 0xcd});  // 0.1
  return b;
}

TEST(LiveLinkPacket, ParsesThePhoneTestVector) {
  const auto b = phone_packet();
  ASSERT_EQ(b.size(), 306u + 13u);
  LiveLinkPacket p;
  ASSERT_EQ(parse_livelink_packet(b, p), LiveLinkParse::kOk);
  EXPECT_EQ(p.device_id, "1EACAA6D-D06B-4A50-9463-283791062EB9");
  EXPECT_EQ(p.subject, "Ahmeds_iPhone");
  EXPECT_EQ(p.frame, 1095835);
  EXPECT_NEAR(p.subframe, 0.3453, 1e-4);
  EXPECT_EQ(p.fps_num, 60);
  EXPECT_EQ(p.fps_den, 1);
  EXPECT_NEAR(p.values[0], 0.244429, 1e-6);  // EyeBlinkLeft
  EXPECT_NEAR(p.values[60], 0.1, 1e-7);
  EXPECT_NEAR(p.seconds(), (1095835 + 0.3453) / 60.0, 1e-5);
  // Round trip through the writer.
  EXPECT_EQ(encode_livelink_packet(p), b);
}

TEST(LiveLinkPacket, NamesMapByNameNotPosition) {
  const auto n = livelink_packet_value_names();
  ASSERT_EQ(n.size(), 61u);
  EXPECT_EQ(n[15], "JawLeft");  // the CSV writes JawRight first
  EXPECT_EQ(n[21], "MouthLeft");
  EXPECT_EQ(n[51], "TongueOut");
  EXPECT_EQ(n[52], "HeadYaw");
  EXPECT_EQ(n[60], "RightEyeRoll");
  const LiveLinkCapture cap = read_livelink_csv(kCsvDir + "S07-001.csv", 50);
  ASSERT_EQ(cap.shapes[15], "JawRight");
  const LiveLinkSample s = sample_from_capture(cap, 40);
  EXPECT_EQ(s.weights[15], cap.weights[40 * 52 + 16]);  // JawLeft is column 16 of the CSV
  EXPECT_EQ(s.weights[16], cap.weights[40 * 52 + 15]);
  EXPECT_EQ(s.left_eye, cap.left_eye[40]);
}

TEST(LiveLinkPacket, RejectsEveryMalformedShape) {
  const auto good = phone_packet();
  LiveLinkPacket p;
  auto parse = [&](std::vector<std::uint8_t> b) { return parse_livelink_packet(b, p); };
  // Header-only (no face): 25 + L bytes.
  EXPECT_EQ(parse({good.begin(), good.begin() + 25 + 49}), LiveLinkParse::kNoFace);
  EXPECT_FALSE(p.has_face);
  // Every truncation is counted as such, never read past.
  for (std::size_t n = 0; n < good.size(); ++n) {
    if (n == 25 + 49) continue;
    const LiveLinkParse r = parse({good.begin(), good.begin() + static_cast<std::ptrdiff_t>(n)});
    EXPECT_TRUE(r == LiveLinkParse::kTruncated || r == LiveLinkParse::kBadCount) << n;
  }
  auto longer = good;
  longer.push_back(0);
  EXPECT_EQ(parse(longer), LiveLinkParse::kOversized);
  EXPECT_EQ(parse(std::vector<std::uint8_t>(kLiveLinkMaxPacket + 1, 6)), LiveLinkParse::kOversized);
  auto b = good;
  b[0] = 5;
  EXPECT_EQ(parse(b), LiveLinkParse::kBadVersion);
  b = good;
  b[1] = 0x80;  // negative device-id length
  EXPECT_EQ(parse(b), LiveLinkParse::kBadLength);
  b = good;
  b[3] = 0x01;  // 256 + 36 bytes
  EXPECT_EQ(parse(b), LiveLinkParse::kBadLength);
  b = good;
  b[5 + 36 + 4 + 13 + 16] = 52;  // value count
  EXPECT_EQ(parse(b), LiveLinkParse::kBadCount);
  b = good;
  b[5 + 36 + 4 + 13 + 8 + 3] = 0;  // fps numerator 0
  EXPECT_EQ(parse(b), LiveLinkParse::kBadRate);
  b = good;
  for (int k = 0; k < 4; ++k) b[5 + 36 + 4 + 13 + 17 + static_cast<std::size_t>(k)] = 0xff;  // NaN
  EXPECT_EQ(parse(b), LiveLinkParse::kNonFinite);
  b = good;
  b[5 + 36 + 4 + 13 + 17] = 0x42;  // EyeBlinkLeft ~ 50
  EXPECT_EQ(parse(b), LiveLinkParse::kOutOfRange);
  EXPECT_STREQ(livelink_parse_name(LiveLinkParse::kOversized), "oversized");
}

// The CSV path and the per-packet path on the same capture, frame for frame.
TEST(LiveFrame, EqualsTheCsvPathWithinOneStep) {
  REQUIRE_FACECAP();
  EncoderOptions o;
  o.input = kGlb;
  o.fdp = kFdp;
  o.quiet = true;
  // A 600-row prefix keeps the test short; the model is built from it, as --weights does.
  std::istringstream in(read_text_file(kCsvDir + "S07-001.csv"));
  std::string line, text;
  for (int i = 0; i <= 600 && std::getline(in, line); ++i) text += line + "\n";
  const std::string csv = ::testing::TempDir() + "/live_frame_s07_600.csv";
  write_file_atomic(csv, text);
  o.weights = csv;
  const AnalysisResult r = extract(o);
  const LiveLinkCapture cap = parse_livelink_csv(text, "s07");
  ASSERT_EQ(r.faps.frames.size(), cap.rows());

  const LiveFrameAnalyser live(kGlb, r.model);
  std::size_t compared = 0, exact = 0;
  int worst_steps = 0, worst_fap = 0;
  for (std::size_t f = 0; f < cap.rows(); ++f) {
    const FapFrame got = live.frame(sample_from_capture(cap, f));
    const FapFrame& want = r.faps.frames[f];
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      ASSERT_EQ(got.has(fap), want.has(fap)) << "FAP " << fap;
      if (!want.has(fap)) continue;
      const double d = std::abs(double(got.get(fap)) - want.get(fap));
      const int steps = static_cast<int>(std::ceil(d / fap_step(fap, 1)));
      if (steps > worst_steps) {
        worst_steps = steps;
        worst_fap = fap;
      }
      ++compared;
      exact += d == 0;
    }
  }
  EXPECT_LE(worst_steps, 1) << "FAP " << worst_fap;
  EXPECT_GT(compared, 600u * 40);
  EXPECT_GT(double(exact) / compared, 0.5);
  std::printf("live vs CSV path: %zu values, %.1f%% identical, worst %d step (FAP %d)\n", compared,
              100.0 * exact / compared, worst_steps, worst_fap);

  // Ranges widened for live input cover any weights in [0, 1].
  CodecParams params;
  params.mask = live.mask();
  live.widen_ranges(params);
  LiveLinkSample all;
  all.weights.fill(1.f);
  const FapFrame big = live.frame(all);
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (big.has(fap) && fap < 48) {
      EXPECT_LE(std::abs(big.get(fap)) / fap_info(fap).quant_step, intra_range(params, fap)) << fap;
    }

  // Head angles: a pure yaw shows up as head_yaw (49), the face FAPs unchanged.
  LiveLinkSample s = sample_from_capture(cap, 100);
  const FapFrame base = live.frame(s);
  s.head = {0.2f, 0.f, 0.f};
  glm::vec3 t(0.f);
  const FapFrame turned = live.frame(s, &t);
  // The head frame (eyelids vertical) is tilted against the glTF's world by a few degrees,
  // so a world yaw is mostly head_yaw plus a little pitch; the angle is the same.
  EXPECT_NEAR(std::hypot(turned.get(48), turned.get(49), turned.get(50)), 20000, 30);
  EXPECT_GT(turned.get(49), 19000);
  for (int fap = 3; fap < 48; ++fap)
    if (base.has(fap)) {
      EXPECT_EQ(turned.get(fap), base.get(fap)) << fap;
    }
  EXPECT_GT(glm::length(t), 0.f);
}

// Head angles through both paths: the CSV path fits the head motion (lsq over the stable
// vertices) where the live path reads it from the angles.
TEST(LiveFrame, HeadAnglesMatchTheFittedHeadMotion) {
  REQUIRE_FACECAP();
  std::istringstream in(read_text_file(kCsvDir + "S07-001.csv"));
  std::string line, text;
  std::getline(in, line);
  text = line + "\n";
  std::vector<std::string> header;
  {
    std::stringstream h(line);
    for (std::string f; std::getline(h, f, ',');) header.push_back(f);
  }
  const auto col = [&](const char* name) {
    return static_cast<std::size_t>(std::find(header.begin(), header.end(), name) - header.begin());
  };
  const std::size_t yaw = col("HeadYaw"), pitch = col("HeadPitch"), roll = col("HeadRoll");
  for (int i = 0; i < 200 && std::getline(in, line); ++i) {
    std::vector<std::string> f;
    std::stringstream r(line);
    for (std::string x; std::getline(r, x, ',');) f.push_back(x);
    if (f.size() == header.size()) {
      f[yaw] = std::to_string(0.3 * std::sin(i * 0.05));
      f[pitch] = std::to_string(0.15 * std::sin(i * 0.08));
      f[roll] = std::to_string(0.1 * std::cos(i * 0.04));
    }
    for (std::size_t k = 0; k < f.size(); ++k) text += (k ? "," : "") + f[k];
    text += "\n";
  }
  const std::string csv = ::testing::TempDir() + "/live_frame_s07_head.csv";
  write_file_atomic(csv, text);
  EncoderOptions o;
  o.input = kGlb;
  o.fdp = kFdp;
  o.weights = csv;
  o.quiet = true;
  const AnalysisResult r = extract(o);
  const LiveLinkCapture cap = parse_livelink_csv(text, "s07 head");
  const LiveFrameAnalyser live(kGlb, r.model);
  int worst_head = 0, worst_face = 0;
  double worst_t = 0;
  for (std::size_t f = 0; f < cap.rows(); ++f) {
    glm::vec3 t;
    const FapFrame got = live.frame(sample_from_capture(cap, f), &t);
    const FapFrame& want = r.faps.frames[f];
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      if (!want.has(fap)) continue;
      const int steps = static_cast<int>(
          std::ceil(std::abs(double(got.get(fap)) - want.get(fap)) / fap_step(fap, 1)));
      (fap >= 48 && fap <= 50 ? worst_head : worst_face) =
          std::max(fap >= 48 && fap <= 50 ? worst_head : worst_face, steps);
    }
    worst_t = std::max<double>(worst_t, glm::length(t - r.faps.head_translation[f]));
  }
  std::printf("head angles: worst head FAP %d step(s), face FAP %d, translation %.2g%% ES0\n",
              worst_head, worst_face, 100 * worst_t / r.model.fapu.ES0);
  EXPECT_LE(worst_head, 1);
  EXPECT_LE(worst_face, 1);
  EXPECT_LT(worst_t, 0.01 * r.model.fapu.ES0);
}

TEST(LiveFrame, RefusesAModelOfAnotherFace) {
  if (!std::filesystem::exists(kGlb)) GTEST_SKIP() << "no Face Cap head";
  EncoderOptions o;  // the built-in face
  o.vertices = 2000;
  o.seconds = 1;
  o.quiet = true;
  const AnalysisResult r = extract(o);
  EXPECT_THROW(LiveFrameAnalyser(kGlb, r.model), Error);
}

}  // namespace
}  // namespace fapstream
