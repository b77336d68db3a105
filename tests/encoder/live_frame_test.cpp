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
#include "fapstream/common/fapu.hpp"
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

// The CSV path and the per-packet path on the same capture, frame for frame: the FDP readings
// (--fap-fit fdp) within one quantiser step, and the FAPs fitted through the FAT (--fap-fit mesh,
// the default: the CSV path projects the driven mesh, the live path the weights' precomputed
// projection; the same fit on the same numbers up to summation order) within `mesh_steps`.
struct LivePathDiff {
  std::size_t compared = 0, exact = 0;
  int worst_steps = 0, worst_fap = 0;
};
LivePathDiff compare_live(const AnalysisResult& r, const LiveLinkCapture& cap,
                          const LiveFrameAnalyser& live) {
  LivePathDiff out;
  for (std::size_t f = 0; f < cap.rows(); ++f) {
    const FapFrame got = live.frame(sample_from_capture(cap, f));
    const FapFrame& want = r.faps.frames[f];
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      EXPECT_EQ(got.has(fap), want.has(fap)) << "FAP " << fap;
      if (!want.has(fap)) continue;
      const double d = std::abs(double(got.get(fap)) - want.get(fap));
      const int steps = static_cast<int>(std::ceil(d / fap_step(fap, 1)));
      if (steps > out.worst_steps) {
        out.worst_steps = steps;
        out.worst_fap = fap;
      }
      ++out.compared;
      out.exact += d <= 1e-3;  // the two paths sum the same shapes in another order
    }
  }
  return out;
}

TEST(LiveFrame, EqualsTheCsvPathWithinOneStep) {
  REQUIRE_FACECAP();
  EncoderOptions o;
  o.input = kGlb;
  o.fdp = kFdp;
  o.quiet = true;
  o.fap_fit = "fdp";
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
  EXPECT_EQ(r.fap_fit, "fdp");

  const LiveFrameAnalyser live(kGlb, r.model);
  const LivePathDiff fdp = compare_live(r, cap, live);
  EXPECT_LE(fdp.worst_steps, 1) << "FAP " << fdp.worst_fap;
  EXPECT_GT(fdp.compared, 600u * 40);
  EXPECT_GT(double(fdp.exact) / fdp.compared, 0.5);
  std::printf(
      "live vs CSV path (fdp): %zu values, %.1f%% within 1e-3 units, worst %d step (FAP %d)\n",
      fdp.compared, 100.0 * fdp.exact / fdp.compared, fdp.worst_steps, fdp.worst_fap);

  // Fitted through the FAT on both paths (the same model: the fit never changes the FAT).
  EncoderOptions om = o;
  om.fap_fit = "mesh";
  const AnalysisResult rm = extract(om);
  EXPECT_EQ(rm.fap_fit, "mesh");
  EXPECT_LT(rm.recon_rms_pct_es0, 0.8 * r.recon_rms_pct_es0);
  FapRefineOptions fit;
  fit.prior = AnalysisOptions{}.fap_fit_prior;
  const LiveFrameAnalyser live_fit(kGlb, rm.model, {}, &fit);
  const LivePathDiff mesh = compare_live(rm, cap, live_fit);
  std::printf(
      "live vs CSV path (mesh): %zu values, %.1f%% within 1e-3 units, worst %d step (FAP %d)\n",
      mesh.compared, 100.0 * mesh.exact / mesh.compared, mesh.worst_steps, mesh.worst_fap);
  EXPECT_LE(mesh.worst_steps, 1) << "FAP " << mesh.worst_fap;
  EXPECT_EQ(r.eye_fap_source[0], "mesh");  // Face Cap has eyeballs: --eye-faps auto keeps them
  EXPECT_EQ(r.eye_fap_source[1], "mesh");

  // --eye-faps capture on a head with eyeballs: the capture's angles in the eyeball's axes are
  // the angles its mesh turned by (same sign, same units), within a few AU of rounding and fit.
  {
    FapSequence from_capture = r.faps;
    const auto src = set_capture_eye_faps(from_capture, r.eyes, r.pose.rotation, cap.left_eye,
                                          cap.right_eye, "capture");
    EXPECT_EQ(src[0], "capture");
    EXPECT_EQ(src[1], "capture");
    double worst_au = 0, peak = 0;
    for (std::size_t f = 0; f < cap.rows(); ++f)
      for (int fap = 23; fap <= 26; ++fap) {
        worst_au =
            std::max(worst_au,
                     double(std::abs(from_capture.frames[f].get(fap) - r.faps.frames[f].get(fap))));
        peak = std::max(peak, double(std::abs(r.faps.frames[f].get(fap))));
      }
    EXPECT_GT(peak, 5000);  // the gaze moves (0.05 rad) in this prefix
    // Within one quantiser step of the codec (as the live path against the CSV path above).
    EXPECT_LE(worst_au, fap_step(23, 1));
    std::printf("capture vs mesh eye FAPs: worst %.0f AU of peak %.0f\n", worst_au, peak);
  }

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

// FAPs 23-26 of a head without eyeballs from a capture's eye angles (--eye-faps auto): Live
// Link's yaw is positive toward the performer's right, FAP yaw toward the face's left, both
// pitches positive looking down; with the rotation Ry(-yaw) Rx(pitch) read in the FAT's order
// Rx Ry (FAP yaw = atan2(R02, R00), pitch = atan2(-R12, R22)), worked out here by hand.
TEST(CaptureEyeFaps, HeadWithoutEyeballsTakesTheCaptureAngles) {
  FapSequence faps;
  faps.frames.resize(4);
  const std::vector<glm::vec3> left{
      {0.2f, 0.f, 0.f}, {0.f, -0.1f, 0.f}, {0.1f, 0.05f, 0.f}, {0.f, 0.f, 0.f}};
  const std::vector<glm::vec3> right{
      {-0.3f, 0.f, 0.f}, {0.f, 0.25f, 0.f}, {-0.15f, -0.2f, 0.f}, {0.f, 0.f, 0.f}};
  const auto src = set_capture_eye_faps(faps, {}, glm::mat3(1.f), left, right, "auto");
  EXPECT_EQ(src[0], "capture");
  EXPECT_EQ(src[1], "capture");
  auto yaw_au = [](glm::vec3 a) {
    return std::atan2(-std::cos(a.y) * std::sin(a.x), std::cos(a.x)) / 1e-5;
  };
  auto pitch_au = [](glm::vec3 a) {
    return std::atan2(std::sin(a.y), std::cos(a.y) * std::cos(a.x)) / 1e-5;
  };
  // Pure yaw and pure pitch: the angles themselves (0.2 rad = 20,000 AU).
  EXPECT_NEAR(faps.frames[0].get(23), -20000, 0.01);
  EXPECT_NEAR(faps.frames[0].get(25), 0, 0.01);
  EXPECT_NEAR(faps.frames[1].get(23), 0, 0.01);
  EXPECT_NEAR(faps.frames[1].get(25), -10000, 0.01);
  EXPECT_NEAR(faps.frames[0].get(24), 30000, 0.01);
  EXPECT_NEAR(faps.frames[1].get(26), 25000, 0.01);
  for (std::size_t f = 0; f < 4; ++f) {
    EXPECT_NEAR(faps.frames[f].get(23), yaw_au(left[f]), 1.0) << f;
    EXPECT_NEAR(faps.frames[f].get(25), pitch_au(left[f]), 1.0) << f;
    EXPECT_NEAR(faps.frames[f].get(24), yaw_au(right[f]), 1.0) << f;
    EXPECT_NEAR(faps.frames[f].get(26), pitch_au(right[f]), 1.0) << f;
  }
  // A head turned against the file: the gaze is read in the head frame. A 90-degree turn about
  // the file's z maps its yaw axis (y) onto the head's x, so a capture yaw becomes a pitch.
  FapSequence turned;
  turned.frames.resize(1);
  const glm::mat3 q(glm::vec3(0, 1, 0), glm::vec3(-1, 0, 0), glm::vec3(0, 0, 1));  // columns
  const std::vector<glm::vec3> one{{0.2f, 0.f, 0.f}};
  set_capture_eye_faps(turned, {}, q, one, one, "auto");
  EXPECT_NEAR(turned.frames[0].get(23), 0, 1.0);
  EXPECT_NEAR(std::abs(turned.frames[0].get(25)), 20000, 1.0);
}

// Which eyes take the capture: auto only an eye without an eyeball, capture both, mesh none; no
// capture angles leave the stream as measured. Bad input is refused with a message.
TEST(CaptureEyeFaps, ModesAndErrors) {
  EyeInfo left_ball;
  left_ball.yaw_fap = 23;
  left_ball.pitch_fap = 25;
  const std::vector<EyeInfo> eyes{left_ball};
  const std::vector<glm::vec3> angles{{0.1f, 0.f, 0.f}, {0.1f, 0.f, 0.f}};
  auto measured = [] {
    FapSequence s;
    s.frames.resize(2);
    for (FapFrame& fr : s.frames) {
      fr.set(23, 777);  // as the eyeball's rotation gave it
      fr.set(25, -55);
    }
    return s;
  };
  FapSequence a = measured();
  auto src = set_capture_eye_faps(a, eyes, glm::mat3(1.f), angles, angles, "auto");
  EXPECT_EQ(src[0], "mesh");
  EXPECT_EQ(src[1], "capture");
  EXPECT_NEAR(a.frames[1].get(23), 777, 0.01);
  EXPECT_NEAR(a.frames[1].get(24), -10000, 0.01);

  FapSequence c = measured();
  src = set_capture_eye_faps(c, eyes, glm::mat3(1.f), angles, angles, "capture");
  EXPECT_EQ(src[0], "capture");
  EXPECT_NEAR(c.frames[1].get(23), -10000, 0.01);
  EXPECT_NEAR(c.frames[1].get(25), 0, 0.01);

  FapSequence m = measured();
  src = set_capture_eye_faps(m, eyes, glm::mat3(1.f), angles, angles, "mesh");
  EXPECT_EQ(src[0], "mesh");
  EXPECT_EQ(src[1], "none");
  EXPECT_FALSE(m.frames[0].has(24));
  EXPECT_EQ(m.frames[0].get(23), 777);

  FapSequence n = measured();
  src = set_capture_eye_faps(n, {}, glm::mat3(1.f), {}, {}, "auto");
  EXPECT_EQ(src[0], "none");
  EXPECT_EQ(src[1], "none");
  EXPECT_EQ(n.frames[0].get(23), 777);

  FapSequence e = measured();
  const std::vector<glm::vec3> short_angles{{0.1f, 0.f, 0.f}};
  try {
    set_capture_eye_faps(e, eyes, glm::mat3(1.f), short_angles, short_angles, "auto");
    FAIL() << "no error for 1 angle on 2 frames";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("for 2 frames"), std::string::npos) << err.what();
  }
  try {
    set_capture_eye_faps(e, eyes, glm::mat3(1.f), angles, angles, "phone");
    FAIL() << "no error for an unknown mode";
  } catch (const Error& err) {
    EXPECT_NE(std::string(err.what()).find("auto, mesh or capture"), std::string::npos)
        << err.what();
  }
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
  o.fap_fit = "fdp";  // the readings: the fit through the FAT is EqualsTheCsvPathWithinOneStep's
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
