// Automatic FDP placement (fdp_auto.hpp, `encoder --fdp auto`): the named-shape path on the
// repository's ARKit heads (Face Cap by Bannaflak, Niels Jansson; ICT-FaceKit, MIT; Ready Player
// Me, MIT), frame invariance, non-face refusal, the extraction's outputs and report keys.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <functional>
#include <numeric>
#include <random>
#include <string>
#include <tuple>

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>

#include <gtest/gtest.h>

#include "encoder/facecap_data.hpp"
#include "encoder/fdp_compare.hpp"

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/fdp_auto.hpp"
#include "fapstream/encoder/import.hpp"

namespace fapstream {
namespace {

using namespace test_data;

[[maybe_unused]] const std::string kIct = kData + "/heads/ict-facekit/ict_facekit_53.glb";
[[maybe_unused]] const std::string kRpm = kData + "/heads/rpm-visage-male/male.glb";

[[maybe_unused]] std::string temp_dir(const std::string& name) {
  return test_data::fresh_temp_dir("fdpauto", name);
}

const ArkitHead& facecap_head() {
  static const ArkitHead h = load_arkit_head(kGlb, {});
  return h;
}

// Face Cap: the generalised rules give the hand map's points (the map was made by the same
// rules in the file's own axes; the face frame from the shapes is tilted a little against
// them, so a few points land on a neighbour).
TEST(FdpAuto, FacecapNamedShapesMatchTheHandMap) {
  REQUIRE_FACECAP();
  const ArkitHead& h = facecap_head();
  const FdpPlacement pl = place_fdps_from_shapes(h.rest, h.shapes);
  const FdpMap hand = read_fdp_map(kFdp, h.rest.positions.size());
  std::size_t same = 0, near = 0;
  double worst = 0;
  for (const auto& [id, v] : hand.points) {
    const auto got = pl.map.vertex(id);
    if (!got) {
      ADD_FAILURE() << id.str() << " not placed";
      continue;
    }
    const double d = glm::length(h.rest.positions[*got] - h.rest.positions[v]) / pl.scale;
    same += *got == v;
    near += d < 0.02;
    worst = std::max(worst, d);
    if (*got != v)
      std::printf("%s: hand %u auto %u, %.4f of the skin width\n", id.str().c_str(), v, *got, d);
  }
  std::printf("Face Cap: %zu of %zu identical, %zu within 2%% of the width, worst %.4f; %.3f s\n",
              same, hand.points.size(), near, worst, pl.seconds);
  EXPECT_EQ(pl.points.size(), hand.points.size());
  EXPECT_GE(same, 39u);
  EXPECT_GE(near, 41u);
  EXPECT_LT(worst, 0.12);  // 2.1: the chin's lowest midline vertex, one row further under
  // What no ARKit shape can show: the tongue (6.x) and the ears (10.x).
  std::vector<std::string> missing;
  for (const MissingFdp& m : pl.missing) missing.push_back(m.id.str());
  EXPECT_EQ(missing, (std::vector<std::string>{"6.1", "6.2", "10.1", "10.2", "10.3", "10.4"}));
}

// The same head rotated, scaled from its units to a thousandth of them, moved, and with the
// vertices of every sub-mesh in a random order: the same surface points.
TEST(FdpAuto, FrameScaleAndVertexOrderDoNotMatter) {
  REQUIRE_FACECAP();
  const ArkitHead& h = facecap_head();
  const FdpPlacement ref = place_fdps_from_shapes(h.rest, h.shapes);
  const std::size_t nv = h.rest.positions.size();
  std::mt19937 rng(7);
  for (const auto& [axis, deg, scale] : {std::tuple{glm::vec3(0.3f, 1.f, -0.2f), 73.f, 1e-3f},
                                         std::tuple{glm::vec3(1.f, 0.f, 0.f), -90.f, 1000.f},
                                         std::tuple{glm::vec3(-0.5f, 0.2f, 1.f), 180.f, 0.0254f}}) {
    const glm::mat3 r(glm::rotate(glm::mat4(1.f), glm::radians(deg), glm::normalize(axis)));
    const glm::vec3 t(5.f, -2.f, 11.f);
    const auto [new_of, old_of] = test_data::shuffle_within_submeshes(h.rest, rng);
    ArkitHead m;
    m.rest = h.rest;
    for (std::uint32_t v = 0; v < nv; ++v)
      m.rest.positions[new_of[v]] = scale * (r * h.rest.positions[v]) + t;
    for (Triangle& tr : m.rest.triangles)
      for (auto& i : tr) i = new_of[i];
    for (const ArkitShapeDelta& sd : h.shapes) {
      ArkitShapeDelta d{sd.shape, std::vector<glm::vec3>(nv)};
      for (std::uint32_t v = 0; v < nv; ++v) d.delta[new_of[v]] = scale * (r * sd.delta[v]);
      m.shapes.push_back(std::move(d));
    }
    const FdpPlacement got = place_fdps_from_shapes(m.rest, m.shapes);
    char label[64];
    std::snprintf(label, sizeof label, "rotation %.0f deg, scale %g", deg, scale);
    test_data::expect_same_placement(ref, got, scale, h.rest.positions, old_of, label);
  }
}

// The other ARKit heads of data/heads: ICT-FaceKit (one mesh, split brow/cheek shapes, `_L/_R`)
// and Ready Player Me (skinned, camelCase `Left/Right`, separate eye meshes). Every point the
// FAPUs and the head pivot need is placed, on the side it belongs to.
TEST(FdpAuto, IctAndReadyPlayerMeHeads) {
  for (const std::string& file : {kIct, kRpm}) {
    ASSERT_TRUE(std::filesystem::exists(file)) << file;
    const auto t0 = std::chrono::steady_clock::now();
    const ArkitHead h = load_arkit_head(file, {});
    const FdpPlacement pl = place_fdps_from_shapes(h.rest, h.shapes);
    const double total =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    std::printf(
        "%s: %zu vertices, %zu placed, %zu missing, rules %.3f s, with the probe import "
        "%.3f s:",
        file.c_str(), h.rest.positions.size(), pl.points.size(), pl.missing.size(), pl.seconds,
        total);
    for (const MissingFdp& m : pl.missing)
      std::printf(" %s (%s)", m.id.str().c_str(), m.why.c_str());
    std::printf("\n");
    auto q = [&](const char* id) {
      const auto v = pl.map.vertex(id);
      EXPECT_TRUE(v) << file << ": " << id;
      return v ? glm::transpose(pl.axes) * (h.rest.positions[*v] - pl.origin) : glm::vec3(0.f);
    };
    for (const char* id : {"3.5", "3.6", "3.1", "3.3", "9.15", "2.2", "8.3", "8.4", "7.1"}) q(id);
    EXPECT_GT(q("3.5").x, 0.f);
    EXPECT_LT(q("3.6").x, 0.f);
    EXPECT_GT(q("3.1").y, q("3.3").y);
    EXPECT_GT(q("9.15").y, q("2.2").y);
    EXPECT_GT(q("8.3").x, q("8.4").x);
    EXPECT_GT(q("9.3").z, q("7.1").z);
  }
}

// ICT-FaceKit is one mesh whose parts include lashes, teeth and eye bands (no eyeballs), and
// its jawOpen drags the throat as far as the chin. Pinned, in each head's frame
// (find_neutral_pose, as the extraction measures FAPs): the chin point 2.1 is on the chin
// (below the lower lip 8.2, and not further behind it than half its height below it; it was on
// the neck, 0.14 of the skin width behind 8.2 for 0.17 below), the lower lid 3.3 is under the
// upper lid 3.1 (it was on a lash strip, a third of the eye inward), the pupil 3.5 is below the
// upper lid (it was a lash's front-most vertex, level with 3.1), and the head frame is upright
// (within 10 degrees of the file's +y; 69 degrees before the lid check, 18 with these lids
// trusted). RPM (2.1 was under its jaw) and Face Cap (unchanged) pass the same checks.
TEST(FdpAuto, IctChinIsOnTheChinAndLowerLidUnderTheUpper) {
  REQUIRE_FACECAP();
  for (const std::string& file : {kIct, kRpm, kGlb}) {
    ASSERT_TRUE(std::filesystem::exists(file)) << file;
    const ArkitHead h = load_arkit_head(file, {});
    const FdpPlacement pl = place_fdps_from_shapes(h.rest, h.shapes);
    const NeutralPose pose = find_neutral_pose(h.rest.positions, pl.map);
    auto q = [&](const char* id) {
      const auto v = pl.map.vertex(id);
      EXPECT_TRUE(v) << file << ": " << id;
      return v ? pose.apply(h.rest.positions[*v]) / pl.scale : glm::vec3(0.f);
    };
    const glm::vec3 c21 = q("2.1"), c82 = q("8.2"), l31 = q("3.1"), l33 = q("3.3");
    std::printf(
        "%s: 2.1 (%.3f %.3f %.3f), 8.2 (%.3f %.3f %.3f), 3.1 (%.3f %.3f %.3f), "
        "3.3 (%.3f %.3f %.3f) of the skin width\n",
        file.c_str(), c21.x, c21.y, c21.z, c82.x, c82.y, c82.z, l31.x, l31.y, l31.z, l33.x, l33.y,
        l33.z);
    EXPECT_LT(c21.y, c82.y - 0.1f) << file;
    EXPECT_LT(c82.z - c21.z, 0.5f * (c82.y - c21.y)) << file;
    EXPECT_GT(l31.y, l33.y + 0.02f) << file;
    EXPECT_LT(std::abs(l31.x - l33.x), 0.45f * (l31.y - l33.y)) << file;
    EXPECT_GT(l31.y - q("3.5").y, 0.005f) << file;
    if (file == kIct) {
      EXPECT_LT(std::abs(l31.x - l33.x), 0.25f * (l31.y - l33.y));
      const glm::vec3 up = glm::transpose(pose.rotation)[1];
      EXPECT_GT(up.y, std::cos(10.f * 3.14159265f / 180.f)) << "head frame tilted";
    }
  }
}

// A closed box or ball (with ARKit shapes that move it anyhow), a single triangle: not faces.
TEST(FdpAuto, NonFacesAreRefused) {
  Mesh tri;
  tri.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  tri.triangles = {{0, 1, 2}};
  EXPECT_NE(test_data::error_of([&] { place_fdps_from_shapes(tri, {}); }).find("not a face"),
            std::string::npos);
  // A UV sphere of 40 x 20 quads.
  Mesh ball;
  const int nu = 40, nvv = 20;
  for (int j = 0; j <= nvv; ++j)
    for (int i = 0; i < nu; ++i) {
      const float th = 3.14159265f * static_cast<float>(j) / nvv,
                  ph = 6.2831853f * static_cast<float>(i) / nu;
      ball.positions.push_back(
          {std::sin(th) * std::cos(ph), std::cos(th), std::sin(th) * std::sin(ph)});
    }
  for (int j = 0; j < nvv; ++j)
    for (int i = 0; i < nu; ++i) {
      const auto a = static_cast<std::uint32_t>(j * nu + i),
                 b = static_cast<std::uint32_t>(j * nu + (i + 1) % nu);
      ball.triangles.push_back({a, b, a + nu});
      ball.triangles.push_back({b, b + nu, a + nu});
    }
  ball.submeshes = {{"ball", 0, static_cast<std::uint32_t>(ball.positions.size()), 0,
                     static_cast<std::uint32_t>(ball.triangles.size())}};
  // Without shapes; then with "blinks" and "jaw" that all push the same cap outward.
  EXPECT_NE(test_data::error_of([&] { place_fdps_from_shapes(ball, {}); }).find("not a face"),
            std::string::npos);
  std::vector<ArkitShapeDelta> shapes;
  for (const char* n : {"EyeBlinkLeft", "EyeBlinkRight", "JawOpen"}) {
    ArkitShapeDelta d{match_arkit_name(n).shape, std::vector<glm::vec3>(ball.positions.size())};
    for (std::size_t v = 0; v < ball.positions.size(); ++v)
      if (ball.positions[v].y > 0.8f) d.delta[v] = 0.1f * ball.positions[v];
    shapes.push_back(std::move(d));
  }
  EXPECT_NE(test_data::error_of([&] { place_fdps_from_shapes(ball, shapes); }).find("not a face"),
            std::string::npos);
  // Through the encoder: an OBJ cube without --fdp is refused before anything is written.
  const std::string dir = temp_dir("cube");
  Mesh cube;
  cube.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                    {0, 0, 1}, {1, 0, 1}, {1, 1, 1}, {0, 1, 1}};
  cube.triangles = {{0, 2, 1}, {0, 3, 2}, {4, 5, 6}, {4, 6, 7}, {0, 1, 5}, {0, 5, 4},
                    {2, 3, 7}, {2, 7, 6}, {1, 2, 6}, {1, 6, 5}, {0, 4, 7}, {0, 7, 3}};
  write_obj(dir + "/cube.obj", cube);
  EncoderOptions o;
  o.input = dir + "/cube.obj";
  o.extract = dir + "/out";
  o.quiet = true;
  const std::string e = test_data::error_of([&] { run_extract(o); });
  EXPECT_NE(e.find("cube.obj"), std::string::npos) << e;
  EXPECT_NE(e.find("--fdp"), std::string::npos) << e;
  EXPECT_FALSE(std::filesystem::exists(dir + "/out"));
}

// A shape the head lacks: its points are listed as missing with the reason, the rest placed.
TEST(FdpAuto, AnEmptyShapeLeavesItsPointsMissingWithTheReason) {
  REQUIRE_FACECAP();
  const ArkitHead& h = facecap_head();
  std::vector<ArkitShapeDelta> shapes;
  for (const ArkitShapeDelta& sd : h.shapes)
    if (sd.shape != match_arkit_name("CheekPuff").shape) shapes.push_back(sd);
  const FdpPlacement pl = place_fdps_from_shapes(h.rest, shapes);
  EXPECT_FALSE(pl.map.vertex("5.1"));
  EXPECT_FALSE(pl.map.vertex("5.2"));
  bool listed = false;
  for (const MissingFdp& m : pl.missing)
    if (m.id.str() == "5.1") {
      listed = true;
      EXPECT_NE(m.why.find("CheekPuff"), std::string::npos) << m.why;
    }
  EXPECT_TRUE(listed);
  EXPECT_TRUE(pl.map.vertex("2.1"));
}

// encoder --input FACECAP.glb (no --fdp): face.fdp (rules as comments, readable as a map),
// fdp.png, and report.json's fdp key; the FDPs read back are the placed ones, and the
// reconstruction is as good as with the hand map (docs/benchmarks.md §13: 0.335% vs 0.358% ES0).
TEST(FdpAuto, ExtractWritesMapPictureAndReport) {
  REQUIRE_FACECAP();
  const std::string dir = temp_dir("extract");
  EncoderOptions o;
  o.input = kGlb;
  o.extract = dir + "/auto";
  o.quiet = true;
  ASSERT_EQ(run_extract(o), 0);
  const FdpMap map = read_fdp_map(dir + "/auto/face.fdp", 4368);
  const FdpPlacement pl = place_fdps_auto(kGlb, {});
  EXPECT_EQ(map.points.size(), pl.map.points.size());
  for (const auto& [id, v] : pl.map.points) EXPECT_EQ(map.vertex(id), v) << id.str();
  const std::string fdp_text = read_text_file(dir + "/auto/face.fdp");
  EXPECT_NE(fdp_text.find("#   6.1: "), std::string::npos);
  const std::string png = read_text_file(dir + "/auto/fdp.png");
  ASSERT_GT(png.size(), 1000u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  const std::string report = read_text_file(dir + "/auto/report.json");
  EXPECT_NE(report.find("\"fdp\": {\"method\": \"auto\", \"points\": {\"3.5\": {\"vertex\": " +
                        std::to_string(*pl.map.vertex("3.5")) +
                        ", \"from\": \"geometry\", \"confidence\": 1}"),
            std::string::npos);
  EXPECT_NE(report.find("\"2.1\": {\"vertex\": " + std::to_string(*pl.map.vertex("2.1")) +
                        ", \"from\": \"shapes\", \"confidence\": "),
            std::string::npos);
  EXPECT_NE(report.find("\"missing\": [{\"fdp\": \"6.1\", \"why\": "), std::string::npos);
  // The hand map: method file, its 44 points, and the same reconstruction quality.
  o.fdp = kFdp;
  o.extract = dir + "/hand";
  ASSERT_EQ(run_extract(o), 0);
  const std::string hand = read_text_file(dir + "/hand/report.json");
  EXPECT_NE(hand.find("\"fdp\": {\"method\": \"file\", \"points\": {\"3.5\": {\"vertex\": 552}"),
            std::string::npos);
  auto rms = [](const std::string& r) {
    const auto at = r.find("\"recon_rms_pct_es0\": ");
    return std::stod(r.substr(at + 21));
  };
  std::printf("recon rms %% ES0: auto %.4f, hand map %.4f\n", rms(report), rms(hand));
  EXPECT_LE(rms(report), 1.1 * rms(hand));
}

}  // namespace
}  // namespace fapstream

#ifdef FAPSTREAM_SHARED_VROID
namespace fapstream {
namespace {

// The VRoid head (../shared only: its licence keeps it out of the repository): 14 of its ARKit
// shapes are empty, jawOpen among them. Fcl_MTH_A stands in for the jaw; what cannot be placed
// is listed with the reason.
TEST(FdpAuto, VroidPlacesWhatItCanAndSaysWhatIsMissing) {
  const FdpPlacement pl = place_fdps_auto(std::string(FAPSTREAM_SHARED_VROID) + "/vroid.glb", {});
  ASSERT_EQ(pl.notes.size(), 1u);
  EXPECT_EQ(pl.notes[0], "JawOpen is empty: Fcl_MTH_A stands in");
  for (const char* id : {"3.5", "3.6", "3.1", "3.3", "9.15", "2.2", "8.3", "8.4", "7.1"})
    EXPECT_TRUE(pl.map.vertex(id)) << id;
  bool cheek = false;
  for (const MissingFdp& m : pl.missing)
    if (m.id.str() == "5.1") cheek = m.why == "CheekPuff is missing or moves nothing";
  EXPECT_TRUE(cheek);
  EXPECT_GE(pl.missing.size(), 10u);
}

}  // namespace
}  // namespace fapstream
#endif
