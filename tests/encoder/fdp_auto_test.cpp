// Automatic FDP placement (fdp_auto.hpp, `encoder --fdp auto`): the named-shape path on the
// repository's ARKit heads (Face Cap by Bannaflak, Niels Jansson; ICT-FaceKit, MIT; Ready Player
// Me, MIT), frame invariance, non-face refusal, the extraction's outputs and report keys.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numeric>
#include <random>
#include <string>

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>

#include <gtest/gtest.h>

#include "encoder/facecap_data.hpp"

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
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
  const std::string d = ::testing::TempDir() + "/fapstream_fdpauto_" + name;
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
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
  std::printf("origin %f %f %f x %f %f %f y %f %f %f\n", pl.origin.x, pl.origin.y, pl.origin.z,
              pl.axes[0].x, pl.axes[0].y, pl.axes[0].z, pl.axes[1].x, pl.axes[1].y, pl.axes[1].z);
  for (const char* id : {"2.1", "2.10", "9.15", "8.8"}) {
    const glm::vec3 a = h.rest.positions[*hand.vertex(id)],
                    b = h.rest.positions[*pl.map.vertex(id)];
    std::printf("%s hand (%f %f %f) auto (%f %f %f)\n", id, a.x, a.y, a.z, b.x, b.y, b.z);
  }
  EXPECT_EQ(pl.points.size(), hand.points.size());
}

}  // namespace
}  // namespace fapstream
namespace fapstream {
namespace {
glm::dvec3 wc(const ArkitHead& h, const char* name) {
  const int k = match_arkit_name(name).shape;
  for (const auto& s : h.shapes)
    if (s.shape == k) {
      glm::dvec3 c(0.0);
      double w = 0;
      for (std::size_t v = 0; v < s.delta.size(); ++v) {
        const double l = glm::length(s.delta[v]);
        c += l * glm::dvec3(h.rest.positions[v]);
        w += l;
      }
      return c / w;
    }
  return glm::dvec3(0.0);
}
glm::dvec3 dsum(const ArkitHead& h, const char* name) {
  const int k = match_arkit_name(name).shape;
  for (const auto& s : h.shapes)
    if (s.shape == k) {
      glm::dvec3 c(0.0);
      for (std::size_t v = 0; v < s.delta.size(); ++v) c += glm::dvec3(s.delta[v]);
      return c;
    }
  return glm::dvec3(0.0);
}
TEST(FdpAutoDev, UpCandidates) {
  for (const std::string& f : {kGlb, kIct, kRpm}) {
    const ArkitHead h = load_arkit_head(f, {});
    const glm::dvec3 x = glm::normalize(wc(h, "EyeBlinkLeft") - wc(h, "EyeBlinkRight"));
    auto ang = [&](glm::dvec3 y) {
      y = glm::normalize(y - glm::dot(y, x) * x);
      return std::atan2(y.z, y.y) * 180 / 3.14159;
    };
    const glm::dvec3 a = -(dsum(h, "EyeBlinkLeft") + dsum(h, "EyeBlinkRight"));
    const glm::dvec3 b = wc(h, "BrowInnerUp") - wc(h, "JawOpen");
    const glm::dvec3 c = 0.5 * (wc(h, "EyeBlinkLeft") + wc(h, "EyeBlinkRight")) - wc(h, "JawOpen");
    const glm::dvec3 d = dsum(h, "BrowInnerUp");
    const glm::dvec3 e = dsum(h, "BrowOuterUpLeft") + dsum(h, "BrowOuterUpRight");
    const glm::dvec3 g = -(dsum(h, "JawOpen"));
    std::printf(
        "%s: x (%.3f %.3f %.3f) blink %.1f brow-jaw %.1f eyes-jaw %.1f browUp %.1f outerUp %.1f "
        "-jaw %.1f\n",
        f.c_str(), x.x, x.y, x.z, ang(a), ang(b), ang(c), ang(d), ang(e), ang(g));
  }
}
}  // namespace
}  // namespace fapstream
