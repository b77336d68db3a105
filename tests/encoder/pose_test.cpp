// The neutral head frame (find_neutral_pose): the eyelid rule, and the brow-lip line that
// replaces a misplaced or missing lid pair.
#include <cmath>
#include <string>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/encoder/analysis.hpp"

using namespace fapstream;

namespace {

// Angle in degrees between the pose's y axis (world) and the world's +y.
double up_error_deg(const NeutralPose& pose) {
  const glm::vec3 y = glm::transpose(pose.rotation)[1];
  return std::acos(std::min(1.f, glm::dot(glm::normalize(y), glm::vec3(0, 1, 0)))) * 180.0 /
         3.14159265358979;
}

FdpMap without(const FdpMap& m, std::initializer_list<const char*> ids) {
  FdpMap out;
  for (const auto& [id, v] : m.points) {
    bool drop = false;
    for (const char* d : ids) drop = drop || id.str() == d;
    if (!drop) out.set(id, v);
  }
  return out;
}

}  // namespace

// The built-in face is modelled with its eyelids vertical in its own frame: the pose is the
// identity there.
TEST(NeutralPose, BuiltinFaceLidsGiveItsOwnFrame) {
  const BuiltinFace face = make_builtin_face(4000);
  const NeutralPose pose = find_neutral_pose(face.model.mesh.positions, face.model.fdps);
  EXPECT_LT(up_error_deg(pose), 0.01);
}

// A lower lid put on the wrong vertex (here the lid's own eye corner, 3.7, behind and beside it)
// tilts the lid line by tens of degrees; the brow-lip check replaces it, and the frame stays
// within a degree of the true one (the built-in face's lid line leans 6.2 degrees past its
// brow-lip line, the rule turns that line by 6.3).
TEST(NeutralPose, MisplacedLidIsCaughtByTheBrowLipLine) {
  const BuiltinFace face = make_builtin_face(4000);
  const auto& pos = face.model.mesh.positions;
  FdpMap bad = face.model.fdps;
  // Both lower lids far below and behind the upper ones: a 40+ degree lid line.
  const glm::vec3 chin = pos[*bad.vertex("2.1")];
  std::uint32_t far = 0;
  float best = 1e30f;
  const glm::vec3 want = pos[*bad.vertex("3.3")] +
                         glm::vec3(0, -0.2f, -0.6f) * glm::length(pos[*bad.vertex("3.5")] - chin);
  for (std::uint32_t v = 0; v < pos.size(); ++v)
    if (const float d = glm::length(pos[v] - want); d < best) best = d, far = v;
  bad.set(*FdpId::parse("3.3"), far);
  bad.set(*FdpId::parse("3.4"), far);
  const NeutralPose pose = find_neutral_pose(pos, bad);
  EXPECT_LT(up_error_deg(pose), 1.0);
  // Without the check the same map would be tilted far: the lid line alone.
  const NeutralPose lids_only = find_neutral_pose(pos, without(bad, {"4.1", "4.2"}));
  EXPECT_GT(up_error_deg(lids_only), 25.0);
}

// No lid points: the brow-lip line alone; no lids and no brows: an error naming the lids.
TEST(NeutralPose, WithoutLidsTheBrowLipLineDecides) {
  const BuiltinFace face = make_builtin_face(4000);
  const auto& pos = face.model.mesh.positions;
  const FdpMap no_lids = without(face.model.fdps, {"3.1", "3.2", "3.3", "3.4"});
  EXPECT_LT(up_error_deg(find_neutral_pose(pos, no_lids)), 0.5);
  const FdpMap neither = without(no_lids, {"4.1", "4.2"});
  try {
    find_neutral_pose(pos, neither);
    FAIL() << "no up direction: expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("3.1, 3.3"), std::string::npos) << e.what();
  }
}
