// The Face Cap head end to end: its FDP map, Live Link Face CSV input, extraction accuracy.
// Head and animation: Face Cap (Bannaflak, Niels Jansson); CSVs: Alexandre Donciu-Julin (MIT).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>

#include <gtest/gtest.h>
#include <glm/gtc/quaternion.hpp>

#include "encoder/facecap_data.hpp"

#include "fapstream/common/error.hpp"
#include "fapstream/common/fapu.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

using namespace test_data;

std::string temp_dir(const std::string& name) { return test_data::fresh_temp_dir("facecap", name); }

// The header + the first `rows` data rows of a capture.
std::string csv_prefix(const std::string& file, std::size_t rows) {
  std::istringstream in(read_text_file(kCsvDir + file));
  std::string line, out;
  for (std::size_t i = 0; i <= rows && std::getline(in, line); ++i) out += line + "\n";
  return out;
}

std::string error_of(std::string_view text) {
  try {
    parse_livelink_csv(text, "bad.csv");
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

TEST(FacecapFdp, MapLoadsAndGivesPlausibleFapus) {
  REQUIRE_FACECAP();
  const AnimatedMesh a = import_gltf(kGlb);
  ASSERT_EQ(a.vertex_count(), 4368u);
  const FdpMap map = read_fdp_map(kFdp, a.vertex_count());
  EXPECT_EQ(map.points.size(), 44u);
  // The pupils sit on the eye meshes: 3.5 (face's left, +x) on node eyeRight.
  EXPECT_EQ(
      a.mesh.submeshes[static_cast<std::size_t>(a.mesh.submesh_of_vertex(*map.vertex("3.5")))].name,
      "eyeRight");
  EXPECT_EQ(
      a.mesh.submeshes[static_cast<std::size_t>(a.mesh.submesh_of_vertex(*map.vertex("3.6")))].name,
      "eyeLeft");
  EXPECT_EQ(
      a.mesh.submeshes[static_cast<std::size_t>(a.mesh.submesh_of_vertex(*map.vertex("2.1")))].name,
      "head");
  // Rest pose (world space, the head is upright: x left, y up): FAPUs from it directly.
  const FapuValues u = compute_fapus(fdp_positions(map, a.mesh.positions));
  EXPECT_NEAR(u.ES0, 0.6545, 0.002);  // pupils 0.65 units apart (head 1.90 wide)
  EXPECT_NEAR(u.MW0, 0.445, 0.01);    // mouth width ~ 0.68 ES0
  EXPECT_GT(u.IRISD0, 0.05 * u.ES0);  // open eyelids
  EXPECT_LT(u.IRISD0, 0.3 * u.ES0);
  EXPECT_GT(u.ENS0, 0.5 * u.ES0);  // eyes to nose base
  EXPECT_LT(u.ENS0, 1.0 * u.ES0);
  EXPECT_GT(u.MNS0, 0.15 * u.ES0);  // nose base to mouth
  EXPECT_LT(u.MNS0, 0.6 * u.ES0);
}

TEST(LiveLink, NameMapping) {
  EXPECT_EQ(arkit_to_facecap_name("EyeBlinkLeft"), "eyeBlink_L");
  EXPECT_EQ(arkit_to_facecap_name("MouthSmileRight"), "mouthSmile_R");
  EXPECT_EQ(arkit_to_facecap_name("JawOpen"), "jawOpen");
  EXPECT_EQ(arkit_to_facecap_name("JawLeft"), "jawLeft");
  EXPECT_EQ(arkit_to_facecap_name("MouthRight"), "mouthRight");
  EXPECT_EQ(arkit_to_facecap_name("CheekPuff"), "cheekPuff");
  EXPECT_EQ(arkit_to_facecap_name("BrowOuterUpLeft"), "browOuterUp_L");
}

TEST(LiveLink, ParsesCaptureHoldsAndCountsFaceLostRows) {
  REQUIRE_FACECAP();
  const LiveLinkCapture c = read_livelink_csv(kCsvDir + "S88-001.csv");
  EXPECT_EQ(c.rows(), 1939u);
  EXPECT_EQ(c.face_lost_frames, 277u);
  EXPECT_EQ(c.timecode_rate, 60.0);
  EXPECT_NEAR(c.fps, 30.0, 0.1);
  ASSERT_EQ(c.shapes.size(), kArkitShapes);
  EXPECT_EQ(c.shapes[0], "EyeBlinkLeft");
  // First data row: EyeBlinkLeft and HeadYaw as written in the file.
  std::istringstream in(read_text_file(kCsvDir + "S88-001.csv"));
  std::string header, row;
  std::getline(in, header);
  std::getline(in, row);
  std::vector<std::string> f;
  std::stringstream ss(row);
  for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
  ASSERT_EQ(f.size(), 63u);
  EXPECT_FLOAT_EQ(c.weights[0], std::stof(f[2]));
  EXPECT_FLOAT_EQ(c.head[0].x, std::stof(f[54]));
  EXPECT_FLOAT_EQ(c.right_eye[0].z, std::stof(f[62]));
  // Every face-lost row repeats the previous good row.
  std::size_t held = 0;
  for (std::size_t r = 1; r < c.rows(); ++r) {
    bool same = c.head[r] == c.head[r - 1];
    for (std::size_t k = 0; k < kArkitShapes && same; ++k)
      same = c.weights[r * kArkitShapes + k] == c.weights[(r - 1) * kArkitShapes + k];
    held += same;
  }
  EXPECT_GE(held, 277u);
}

// Live Link's eyes turn yaw first, then pitch (R = Rx(p) Ry(-y), the FAT's order): the roll it
// writes is that order's Euler by-product, which livelink_eye_angles reproduces.
TEST(LiveLink, EyeRollIsTheByProductOfYawThenPitch) {
  REQUIRE_FACECAP();
  // The rotation has no (0, 1) element, as Rx Ry has none, and is Rx(p) Ry(-y) in full.
  for (const auto& [y, p] : {std::pair{0.5f, 0.4f}, std::pair{-0.3f, 0.2f}, {0.1f, -0.35f}}) {
    const glm::mat3 r = glm::mat3_cast(livelink_rotation(livelink_eye_angles(y, p), true));
    const glm::vec2 yp = eye_yaw_pitch(r);  // the FAT's (yaw, pitch) of Rx Ry
    const glm::mat3 want = axis_angle({1, 0, 0}, yp.y) * axis_angle({0, 1, 0}, yp.x);
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) EXPECT_NEAR(r[c][k], want[c][k], 1e-6f) << y << " " << p;
    EXPECT_NEAR(r[1][0], 0.f, 1e-6f);
  }
  // The captures' own rolls, both eyes of every row.
  for (const auto& [name, rms_max] : {std::pair{"S07-001.csv", 0.0015}, {"S88-001.csv", 0.0005}}) {
    const LiveLinkCapture c = read_livelink_csv(kCsvDir + name);
    double sum = 0, roll = 0;
    std::size_t n = 0;
    for (const auto* eye : {&c.left_eye, &c.right_eye})
      for (const glm::vec3& a : *eye) {
        const double d = a.z - livelink_eye_angles(a.x, a.y).z;
        sum += d * d;
        roll += double(a.z) * a.z;
        ++n;
      }
    ASSERT_GT(n, 1000u);
    EXPECT_LT(std::sqrt(sum / n), rms_max) << name;
    EXPECT_GT(std::sqrt(roll / n), 5 * rms_max) << name;  // the roll is not noise-level
  }
}
TEST(LiveLink, ErrorsNameFileAndLine) {
  REQUIRE_FACECAP();
  const std::string good = csv_prefix("S07-001.csv", 5);
  ASSERT_EQ(error_of(good), "");
  const std::string header = good.substr(0, good.find('\n') + 1);
  const std::string row1 =
      good.substr(header.size(), good.find('\n', header.size()) - header.size() + 1);
  EXPECT_NE(error_of("Time,Count\n").find("bad.csv:1: header must start"), std::string::npos);
  std::string unknown = header;
  unknown.replace(unknown.find("JawOpen"), 7, "JawOpn");
  EXPECT_NE(error_of(unknown + row1).find("bad.csv:1: unknown column 'JawOpn'"), std::string::npos);
  std::string dup = header;
  dup.replace(dup.find("JawOpen"), 7, "JawLeft");
  EXPECT_NE(error_of(dup).find("bad.csv:1: duplicate column 'JawLeft'"), std::string::npos);
  const std::string short_row = row1.substr(0, row1.rfind(',')) + "\n";
  EXPECT_NE(error_of(header + row1 + short_row).find("bad.csv:3: row has 62 fields, expected 63"),
            std::string::npos);
  std::string nan_row = row1;
  nan_row.replace(nan_row.find(",61,") + 4, 1, "x");
  EXPECT_NE(error_of(header + nan_row).find("bad.csv:2: column 3: "), std::string::npos);
  EXPECT_NE(error_of(header + "12:27:47:4x.169,0\n").find("bad.csv:2: bad timecode"),
            std::string::npos);
  EXPECT_NE(error_of(header + row1 + row1).find("bad.csv:3: timecode does not increase"),
            std::string::npos);
  EXPECT_NE(error_of(header + "12:27:47:47.169,0\n").find("every row is face-lost"),
            std::string::npos);
  // A malformed copy written to disk: the reader names the file and the line.
  const std::string dir = temp_dir("errors");
  write_file_atomic(dir + "/short.csv", header + row1 + short_row);
  try {
    read_livelink_csv(dir + "/short.csv");
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find(dir + "/short.csv:3: row has 62 fields"),
              std::string::npos)
        << e.what();
  }
}

TEST(LiveLink, DriveMovesTheNamedTargetsAndTheHead) {
  REQUIRE_FACECAP();
  // Frame 0 rest, frame 1 jawOpen = 1, frame 2 head yaw 0.2 rad.
  MorphDrive d;
  d.targets = {"jawOpen"};
  d.weights = {0.f, 1.f, 0.f};
  d.head = {glm::vec3(0.f), glm::vec3(0.f), glm::vec3(0.2f, 0.f, 0.f)};
  const AnimatedMesh a = import_gltf_driven(kGlb, d);
  ASSERT_EQ(a.frame_count(), 3u);
  const FdpMap map = read_fdp_map(kFdp, a.vertex_count());
  const std::uint32_t chin = *map.vertex("2.1"), top = *map.vertex("11.4");
  for (std::uint32_t v = 0; v < a.vertex_count(); v += 97)
    EXPECT_LT(glm::length(a.frame(0)[v] - a.mesh.positions[v]), 1e-5f);
  EXPECT_LT(a.frame(1)[chin].y, a.frame(0)[chin].y - 0.1f);  // jaw opens downward
  EXPECT_LT(glm::length(a.frame(1)[top] - a.frame(0)[top]), 1e-5f);
  // Yaw +0.2 rad about +y turns the nose tip (+z) toward +x (the face's left).
  const std::uint32_t nose = *map.vertex("9.3");
  EXPECT_GT(a.frame(2)[nose].x - a.frame(0)[nose].x, 0.1f);
  d.targets = {"noSuchShape"};
  EXPECT_THROW(import_gltf_driven(kGlb, d), Error);
}

// import_gltf hands out the weights of the file's own animation (what --fat-source both fits
// in the targets' span): one frame per sampled frame, named as the rig names its targets, and
// re-driving the head with them gives the animation's skin up to the head node's rigid motion.
TEST(LiveLink, OwnAnimationWeightsRedriveTheSkin) {
  REQUIRE_FACECAP();
  MorphDrive w;
  const AnimatedMesh own = import_gltf(kGlb, 0, {}, &w);
  ASSERT_EQ(w.targets, inspect_gltf_rig(kGlb).targets);
  ASSERT_EQ(w.frames(), own.frame_count());
  ASSERT_EQ(w.frames(), 335u);
  EXPECT_TRUE(w.head.empty() && w.left_eye.empty() && w.right_eye.empty());
  float peak = 0;
  for (float x : w.weights) {
    EXPECT_GE(x, 0.f);
    EXPECT_LE(x, 1.f);
    peak = std::max(peak, x);
  }
  EXPECT_GT(peak, 0.5f);
  const AnimatedMesh again = import_gltf_driven(kGlb, w);
  ASSERT_EQ(again.frame_count(), own.frame_count());
  const SubMesh* skin = nullptr;
  for (const SubMesh& sm : own.mesh.submeshes)
    if (sm.name == "head") skin = &sm;
  ASSERT_NE(skin, nullptr);
  const FdpMap map = read_fdp_map(kFdp, own.vertex_count());
  const double size = glm::length(own.mesh.positions[*map.vertex("3.5")] -
                                  own.mesh.positions[*map.vertex("3.6")]);  // the eyes' distance
  double worst = 0;
  for (std::size_t f = 0; f < own.frame_count(); f += 37) {
    const auto a = again.frame(f), b = own.frame(f);
    std::vector<glm::vec3> pa(a.begin() + skin->first_vertex,
                              a.begin() + skin->first_vertex + skin->vertex_count),
        pb(b.begin() + skin->first_vertex, b.begin() + skin->first_vertex + skin->vertex_count);
    const RigidMotion m = fit_rigid(pa, pb);
    double sum = 0;
    for (std::size_t v = 0; v < pa.size(); ++v) {
      const glm::vec3 d = m.rotation * pa[v] + m.translation - pb[v];
      sum += glm::dot(d, d);
    }
    worst = std::max(worst, std::sqrt(sum / double(pa.size())) / size);
  }
  std::printf("re-driven skin: worst frame %.2e of the eye distance off after a rigid fit\n",
              worst);
  EXPECT_LT(worst, 1e-4);
}

double report_value(const std::string& dir, const std::string& key) {
  const std::string j = read_text_file(dir + "/report.json");
  const std::size_t p = j.find("\"" + key + "\": ");
  if (p == std::string::npos) return -1;
  return std::stod(j.substr(p + key.size() + 4));
}

EncoderOptions facecap_options(const std::string& dir, const std::string& fit) {
  EncoderOptions o;
  o.input = kGlb;
  o.fdp = kFdp;
  o.fat_fit = fit;
  o.fat_source = "animation";  // these measure the fit on the clip itself (shapes: shapes_fat_test)
  o.quiet = true;
  o.extract = dir;
  return o;
}

TEST(FacecapExtract, OwnAnimationLsqBeatsPaper) {
  REQUIRE_FACECAP();
  const std::string dir = temp_dir("own");
  ASSERT_EQ(run_extract(facecap_options(dir + "/lsq", "lsq")), 0);
  ASSERT_EQ(run_extract(facecap_options(dir + "/paper", "paper")), 0);
  const double lsq = report_value(dir + "/lsq", "recon_rms_pct_es0");
  const double paper = report_value(dir + "/paper", "recon_rms_pct_es0");
  EXPECT_EQ(report_value(dir + "/lsq", "frames"), 335);
  // Default neutral = the glTF rest pose: measured 0.046 (lsq) and 964 (paper); with
  // --neutral-frame 0 (an expression) 0.055 / 872. The 1% goal holds (docs/facecap.md).
  // Before the eyes got their own fitted axes lsq was 0.171.
  EXPECT_LT(lsq, 0.08);
  EXPECT_GT(lsq, 0.02);
  EXPECT_LT(lsq, 0.5 * paper);
}

TEST(FacecapExtract, LiveLinkPrefixWithFaceLostRows) {
  REQUIRE_FACECAP();
  const std::string dir = temp_dir("livelink");
  // The first 480 rows of S88 include its first face-lost run.
  write_file_atomic(dir + "/cap.csv", csv_prefix("S88-001.csv", 480));
  const LiveLinkCapture cap = read_livelink_csv(dir + "/cap.csv");
  ASSERT_EQ(cap.rows(), 480u);
  EncoderOptions o = facecap_options(dir + "/lsq", "lsq");
  o.weights = dir + "/cap.csv";
  ASSERT_EQ(run_extract(o), 0);
  EXPECT_EQ(report_value(dir + "/lsq", "frames"), 480);
  EXPECT_EQ(report_value(dir + "/lsq", "face_lost_frames"),
            static_cast<double>(cap.face_lost_frames));
  EXPECT_NEAR(report_value(dir + "/lsq", "fps"), cap.fps, 1e-3);
  const double lsq = report_value(dir + "/lsq", "recon_rms_pct_es0");
  o.fat_fit = "paper";
  o.extract = dir + "/paper";
  ASSERT_EQ(run_extract(o), 0);
  const double paper = report_value(dir + "/paper", "recon_rms_pct_es0");
  EXPECT_GT(lsq, 0.0);
  // Rest-pose neutral (default): measured 0.236 (frame 0 as neutral: 0.159; whole S07
  // capture: 0.177 rest, 0.201 frame 0).
  EXPECT_LT(lsq, 0.4);
  EXPECT_LT(lsq, 0.5 * paper);  // paper: 121
  EXPECT_EQ(cap.face_lost_frames, 98u);
}

}  // namespace
}  // namespace fapstream
