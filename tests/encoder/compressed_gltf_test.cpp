// Compressed glTF as users have it: EXT_meshopt_compression (+ KHR_mesh_quantization) and
// KHR_draco_mesh_compression import to the same surface as the uncompressed file.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

const std::string kData = FAPSTREAM_DATA_DIR;

float extent(std::span<const glm::vec3> p) {
  glm::vec3 lo(1e30f), hi(-1e30f);
  for (const glm::vec3& q : p) {
    lo = glm::min(lo, q);
    hi = glm::max(hi, q);
  }
  return glm::length(hi - lo);
}

// Largest distance from a point of `a` to its nearest point of `b` (brute force: small heads).
float one_sided(std::span<const glm::vec3> a, std::span<const glm::vec3> b) {
  float worst = 0;
  for (const glm::vec3& p : a) {
    float best = 1e30f;
    for (const glm::vec3& q : b) best = std::min(best, glm::dot(p - q, p - q));
    worst = std::max(worst, best);
  }
  return std::sqrt(worst);
}
float hausdorff(std::span<const glm::vec3> a, std::span<const glm::vec3> b) {
  return std::max(one_sided(a, b), one_sided(b, a));
}

TEST(CompressedGltf, MeshoptFaceCapIsTheDecodedSurface) {
  const AnimatedMesh plain = import_gltf(kData + "/threejs-facecap/facecap_decoded.glb");
  const AnimatedMesh packed = import_gltf(kData + "/threejs-facecap/facecap.meshopt.glb");
  ASSERT_EQ(packed.mesh.submeshes.size(), plain.mesh.submeshes.size());
  for (const char* name : {"head", "eyeLeft", "eyeRight", "teeth"}) {
    const int a = plain.mesh.find_submesh(name), b = packed.mesh.find_submesh(name);
    ASSERT_GE(a, 0) << name;
    ASSERT_GE(b, 0) << name;
    const SubMesh& sa = plain.mesh.submeshes[static_cast<std::size_t>(a)];
    const SubMesh& sb = packed.mesh.submeshes[static_cast<std::size_t>(b)];
    EXPECT_EQ(sb.triangle_count, sa.triangle_count) << name;
    // gltfpack re-quantises positions to 14 bits of each mesh's extent and may weld or reorder
    // vertices: the same surface within a quantisation step, measured both ways.
    const std::span<const glm::vec3> pa(plain.mesh.positions.data() + sa.first_vertex,
                                        sa.vertex_count);
    const std::span<const glm::vec3> pb(packed.mesh.positions.data() + sb.first_vertex,
                                        sb.vertex_count);
    const float step = extent(pa) / 16383.f;
    EXPECT_LT(hausdorff(pa, pb), 2.f * step) << name << ": extent " << extent(pa);
  }
}

TEST(CompressedGltf, MeshoptMorphTargetsDecode) {
  // jawOpen at full weight on both files: the compressed target deltas move the same surface.
  MorphDrive d;
  d.targets = {"jawOpen"};
  d.weights = {1.f};
  const AnimatedMesh plain = import_gltf_driven(kData + "/threejs-facecap/facecap_decoded.glb", d);
  const AnimatedMesh packed = import_gltf_driven(kData + "/threejs-facecap/facecap.meshopt.glb", d);
  const int a = plain.mesh.find_submesh("head"), b = packed.mesh.find_submesh("head");
  ASSERT_GE(a, 0);
  ASSERT_GE(b, 0);
  const SubMesh& sa = plain.mesh.submeshes[static_cast<std::size_t>(a)];
  const SubMesh& sb = packed.mesh.submeshes[static_cast<std::size_t>(b)];
  const std::span<const glm::vec3> pa = plain.frame(0).subspan(sa.first_vertex, sa.vertex_count);
  const std::span<const glm::vec3> pb = packed.frame(0).subspan(sb.first_vertex, sb.vertex_count);
  // The open jaw really moved (so the comparison below is about the target, not the rest pose).
  float moved = 0;
  for (std::uint32_t v = 0; v < sa.vertex_count; ++v)
    moved = std::max(moved, glm::length(pa[v] - plain.mesh.positions[sa.first_vertex + v]));
  const float step = extent(pa) / 16383.f;
  EXPECT_GT(moved, 100.f * step);
  EXPECT_LT(hausdorff(pa, pb), 3.f * step);
}

TEST(CompressedGltf, DracoFaceIsTheObjSurface) {
  const Mesh obj = read_obj(kData + "/mediapipe-canonical-face/canonical_face_model.obj");
  const AnimatedMesh draco =
      import_gltf(kData + "/mediapipe-canonical-face/canonical_face_model.draco.glb");
  EXPECT_EQ(draco.mesh.triangles.size(), obj.triangles.size());
  EXPECT_EQ(draco.vertex_count(), 468u);
  // draco_transcoder's default: 11-bit positions over the extent.
  const float step = extent(obj.positions) / 2047.f;
  EXPECT_LT(hausdorff(obj.positions, draco.mesh.positions), step);
  EXPECT_GT(hausdorff(obj.positions, draco.mesh.positions), 0.f);  // quantised: not a copy
}

TEST(CompressedGltf, CorruptMeshoptDataIsNamed) {
  std::vector<std::uint8_t> bytes =
      read_binary_file(kData + "/threejs-facecap/facecap.meshopt.glb");
  // Overwrite the middle of the BIN chunk: the meshopt streams there no longer decode.
  const std::size_t json_len = bytes[12] | (bytes[13] << 8) | (bytes[14] << 16) | (bytes[15] << 24);
  const std::size_t bin = 20 + ((json_len + 3) & ~std::size_t{3}) + 8;
  ASSERT_LT(bin + 4096, bytes.size());
  std::fill(bytes.begin() + static_cast<std::ptrdiff_t>(bin),
            bytes.begin() + static_cast<std::ptrdiff_t>(bin + 4096), std::uint8_t{0xff});
  try {
    import_gltf_memory(bytes, "broken.glb");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string what = e.what();
    EXPECT_NE(what.find("broken.glb: bufferView"), std::string::npos) << what;
    EXPECT_NE(what.find("corrupt meshopt data"), std::string::npos) << what;
  }
}

TEST(CompressedGltf, CorruptDracoDataIsNamed) {
  std::vector<std::uint8_t> bytes =
      read_binary_file(kData + "/mediapipe-canonical-face/canonical_face_model.draco.glb");
  const std::size_t json_len = bytes[12] | (bytes[13] << 8) | (bytes[14] << 16) | (bytes[15] << 24);
  const std::size_t bin = 20 + ((json_len + 3) & ~std::size_t{3}) + 8;
  ASSERT_LT(bin + 64, bytes.size());
  std::fill(bytes.begin() + static_cast<std::ptrdiff_t>(bin),
            bytes.begin() + static_cast<std::ptrdiff_t>(bin + 64), std::uint8_t{0});
  try {
    import_gltf_memory(bytes, "broken.glb");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("broken.glb: mesh 0 primitive 0: "
                                         "KHR_draco_mesh_compression: corrupt Draco data"),
              std::string::npos)
        << e.what();
  }
}

#ifdef FAPSTREAM_SHARED_VROID
// The upstream VRoid head (non-commercial licence: read from the shared data folder, never
// copied into the repository; compiled only where that folder exists) against its decoded twin,
// vertex for vertex: the meshopt decode is lossless.
TEST(CompressedGltf, VroidUpstreamEqualsItsDecodedTwin) {
  const std::string dir = FAPSTREAM_SHARED_VROID;
  const AnimatedMesh packed = import_gltf(dir + "/vroid.glb");
  const AnimatedMesh twin = import_gltf(dir + "/vroid.meshopt-decoded.glb");
  ASSERT_EQ(packed.vertex_count(), twin.vertex_count());
  ASSERT_EQ(packed.mesh.triangles, twin.mesh.triangles);
  ASSERT_EQ(packed.frames.size(), twin.frames.size());
  for (std::size_t i = 0; i < packed.frames.size(); ++i)
    ASSERT_EQ(packed.frames[i], twin.frames[i]) << "position " << i;
}
#endif

}  // namespace
}  // namespace fapstream
