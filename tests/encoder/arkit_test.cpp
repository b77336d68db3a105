// ARKit names in the spellings of the heads in the wild, and driving heads other than Face Cap
// (Ready Player Me: targets on four meshes; ICT-FaceKit: split unsided shapes) by them.
#include <algorithm>
#include <string>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

const std::string kHeads = std::string(FAPSTREAM_DATA_DIR) + "/heads/";

int shape(std::string_view canonical) {
  for (int s = 0; s < kArkitShapeCount; ++s)
    if (arkit_shape_name(s) == canonical) return s;
  return -1;
}

TEST(ArkitNames, EverySpellingFound) {
  const int blink = shape("EyeBlinkLeft");
  ASSERT_GE(blink, 0);
  for (const char* n : {"EyeBlinkLeft", "eyeBlinkLeft", "eyeBlink_L", "eyeblink_l", "EyeBlink_Left",
                        "blendShape1.eyeBlinkLeft", "Face:eyeBlink_L", "eyeBlink.L"})
    EXPECT_EQ(match_arkit_name(n), (ArkitMatch{blink, 0})) << n;
  EXPECT_EQ(match_arkit_name("mouthSmile_R"), (ArkitMatch{shape("MouthSmileRight"), 0}));
  // After a one-word stem Left/Right is a direction, not a side.
  EXPECT_EQ(match_arkit_name("jawLeft"), (ArkitMatch{shape("JawLeft"), 0}));
  EXPECT_EQ(match_arkit_name("mouthRight"), (ArkitMatch{shape("MouthRight"), 0}));
  // Halves of unsided shapes (ICT-FaceKit).
  EXPECT_EQ(match_arkit_name("browInnerUp_L"), (ArkitMatch{shape("BrowInnerUp"), 1}));
  EXPECT_EQ(match_arkit_name("cheekPuff_R"), (ArkitMatch{shape("CheekPuff"), -1}));
  EXPECT_EQ(match_arkit_name("browInnerUp"), (ArkitMatch{shape("BrowInnerUp"), 0}));
  // Not ARKit: Ready Player Me's and VRoid's extras, visemes, garbage.
  for (const char* n : {"mouthOpen", "mouthSmile", "eyesClosed", "eyesLookUp", "Fcl_EYE_Close",
                        "viseme_aa", "", "_L", "eyeBlink_X", "blink_L"})
    EXPECT_EQ(match_arkit_name(n).shape, -1) << n;
  // Every canonical name, and its Face Cap spelling, maps back to itself.
  for (int s = 0; s < kArkitShapeCount; ++s) {
    EXPECT_EQ(match_arkit_name(arkit_shape_name(s)), (ArkitMatch{s, 0})) << arkit_shape_name(s);
    EXPECT_EQ(match_arkit_name(arkit_to_facecap_name(arkit_shape_name(s))), (ArkitMatch{s, 0}))
        << arkit_shape_name(s);
  }
  EXPECT_EQ(arkit_shape_name(52), "");
}

// Largest displacement of sub-mesh `name` between the rest pose and frame 0.
float moved(const AnimatedMesh& a, const char* name, float side = 0) {
  const int i = a.mesh.find_submesh(name);
  EXPECT_GE(i, 0) << name;
  if (i < 0) return 0;
  const SubMesh& s = a.mesh.submeshes[static_cast<std::size_t>(i)];
  float worst = 0;
  for (std::uint32_t v = s.first_vertex; v < s.first_vertex + s.vertex_count; ++v)
    if (side == 0 || a.mesh.positions[v].x * side > 0)
      worst = std::max(worst, glm::length(a.frame(0)[v] - a.mesh.positions[v]));
  return worst;
}

TEST(ArkitDrive, ReadyPlayerMeHeadAndTeethFollowOneName) {
  MorphDrive d;
  d.targets = {"JawOpen", "TongueOut"};  // Live Link's spelling; RPM says jawOpen, tongueOut
  d.weights = {1.f, 0.f};
  const AnimatedMesh a = import_gltf_driven(kHeads + "rpm-visage-male/male.glb", d);
  EXPECT_GT(moved(a, "Wolf3D_Head"), 0.005f);   // metres: the chin drops
  EXPECT_GT(moved(a, "Wolf3D_Teeth"), 0.003f);  // the lower teeth with it (a second mesh)
  // Only the face meshes of the full-body avatar are imported (bind pose, skin applied).
  std::vector<std::string> names;
  for (const SubMesh& s : a.mesh.submeshes) names.push_back(s.name);
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names,
            (std::vector<std::string>{"EyeLeft", "EyeRight", "Wolf3D_Head", "Wolf3D_Teeth"}));
  EXPECT_EQ(a.vertex_count(), 2162u + 2 * 120u + 84u);
}

TEST(ArkitDrive, MeshesFlagOverridesTheFaceChoice) {
  const std::string rpm = kHeads + "rpm-visage-male/male.glb";
  const AnimatedMesh head = import_gltf(rpm, 0, {"Wolf3D_Head"});
  ASSERT_EQ(head.mesh.submeshes.size(), 1u);
  EXPECT_EQ(head.vertex_count(), 2162u);
  // The hair (no morph targets, left out by default) when asked for.
  const AnimatedMesh with_hair = import_gltf(rpm, 0, {"Wolf3D_Head", "Wolf3D_Hair"});
  EXPECT_EQ(with_hair.mesh.submeshes.size(), 2u);
  EXPECT_GT(with_hair.vertex_count(), 2162u);
  try {
    import_gltf(rpm, 0, {"Wolf3D_Head", "Beard"});
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("--meshes: no mesh or node named 'Beard'"), std::string::npos) << what;
    EXPECT_NE(what.find("Wolf3D_Teeth"), std::string::npos) << what;  // what the file has
  }
}

TEST(ArkitDrive, IctSplitBrowFollowsTheWholeShape) {
  MorphDrive d;
  d.targets = {"browInnerUp", "TongueOut"};  // ICT has no TongueOut: left out, not an error
  d.weights = {1.f, 1.f};
  const AnimatedMesh a = import_gltf_driven(kHeads + "ict-facekit/ict_facekit_53.glb", d);
  ASSERT_EQ(a.mesh.submeshes.size(), 1u);
  const char* name = a.mesh.submeshes[0].name.c_str();
  // Both halves (browInnerUp_L and browInnerUp_R) rise.
  EXPECT_GT(moved(a, name, +1.f), 0.004f);  // metres (6.3 mm each side)
  EXPECT_GT(moved(a, name, -1.f), 0.004f);
  d.targets = {"noSuchShape"};
  d.weights = {1.f};
  EXPECT_THROW(import_gltf_driven(kHeads + "ict-facekit/ict_facekit_53.glb", d), Error);
}

}  // namespace
}  // namespace fapstream
