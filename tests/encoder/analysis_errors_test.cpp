// Clear errors for bad analysis inputs, and the rigid-fit / Euler helpers.
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/import.hpp"

namespace fapstream {
namespace {

TEST(AnalysisHelpers, HeadAnglesInvertHeadRotation) {
  const glm::mat3 r = head_rotation(12000, -25000, 7000);  // AU
  const glm::vec3 a = head_angles(r);
  EXPECT_NEAR(a.x, 0.12, 1e-5);
  EXPECT_NEAR(a.y, -0.25, 1e-5);
  EXPECT_NEAR(a.z, 0.07, 1e-5);
}

TEST(AnalysisHelpers, FitRigidRecoversMotion) {
  const glm::mat3 r = head_rotation(5000, 20000, -3000);
  const glm::vec3 t(0.01f, -0.02f, 0.03f);
  std::vector<glm::vec3> a{
      {0, 0, 0}, {0.1f, 0, 0}, {0, 0.1f, 0}, {0, 0, 0.1f}, {0.05f, 0.07f, -0.02f}};
  std::vector<glm::vec3> b;
  for (glm::vec3 p : a) b.push_back(r * p + t);
  const RigidMotion m = fit_rigid(a, b);
  for (int c = 0; c < 3; ++c)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(m.rotation[c][k], r[c][k], 1e-5);
  EXPECT_NEAR(m.translation.x, t.x, 1e-6);
  EXPECT_NEAR(m.translation.z, t.z, 1e-6);
}

TEST(AnalysisErrors, MissingFdpsAndBadNeutralFrame) {
  const BuiltinFace face = make_builtin_face(2000, 1);
  const FapSequence perf = make_builtin_performance(face, 0.4, 25.0, 1);
  AnalysisOptions o;
  o.progress = false;
  {
    FdpMap fdps;
    for (const auto& p : face.model.fdps.points)
      if (p.first.str() != "7.1") fdps.points.push_back(p);
    AnimatedMesh anim = builtin_animated(face, perf);
    try {
      analyse(anim, fdps, o);
      FAIL() << "expected an error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("missing FDPs 7.1"), std::string::npos) << e.what();
    }
  }
  {
    AnimatedMesh anim = builtin_animated(face, perf);
    o.neutral_frame = 99;
    try {
      analyse(anim, face.model.fdps, o);
      FAIL() << "expected an error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--neutral-frame 99"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace fapstream
