// Importers: glTF (hand-built file and the Face Cap capture), OBJ + PC2, OBJ sequences.
#include <cmath>
#include <cstring>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "encoder/facecap_data.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/common/pc2.hpp"
#include "fapstream/encoder/import.hpp"

namespace fapstream {
namespace {

std::string temp_dir(const std::string& name) { return test_data::fresh_temp_dir("import", name); }

std::string base64(const std::vector<std::uint8_t>& b) {
  static const char* k = "ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
  std::string out;
  for (std::size_t i = 0; i < b.size(); i += 3) {
    const std::uint32_t n = (std::uint32_t{b[i]} << 16) |
                            (i + 1 < b.size() ? std::uint32_t{b[i + 1]} << 8 : 0) |
                            (i + 2 < b.size() ? b[i + 2] : 0);
    out += k[(n >> 18) & 63];
    out += k[(n >> 12) & 63];
    out += i + 1 < b.size() ? k[(n >> 6) & 63] : '=';
    out += i + 2 < b.size() ? k[n & 63] : '=';
  }
  return out;
}

void put_floats(std::vector<std::uint8_t>& buf, std::initializer_list<float> v) {
  for (float f : v) {
    std::uint8_t b[4];
    std::memcpy(b, &f, 4);
    buf.insert(buf.end(), b, b + 4);
  }
}

// One triangle with a morph target under a scaled root; the child node has a STEP
// translation, a LINEAR rotation (slerp) and LINEAR morph weights, keys at t = 0 and 1.
std::string tiny_gltf_text(const std::string& extra_top_level = "") {
  std::vector<std::uint8_t> buf;
  put_floats(buf, {0, 0, 0, 1, 0, 0, 0, 1, 0});  // 0: positions
  put_floats(buf, {0, 0, 1, 0, 0, 1, 0, 0, 1});  // 36: morph deltas
  for (std::uint16_t i : {0, 1, 2, 0}) {
    buf.push_back(static_cast<std::uint8_t>(i));
    buf.push_back(0);
  }                                     // 72: indices + pad
  put_floats(buf, {0, 1});              // 80: times
  put_floats(buf, {0, 1});              // 88: weights
  put_floats(buf, {0, 0, 0, 1, 0, 0});  // 96: translations
  const float s = std::sqrt(0.5f);
  put_floats(buf, {0, 0, 0, 1, 0, 0, s, s});  // 120: rotations (identity, 90 deg about z)
  std::string j = R"({"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],
   "nodes":[{"name":"root","scale":[2,2,2],"children":[1]},{"name":"face","mesh":0}],
   "meshes":[{"name":"tri","primitives":[{"attributes":{"POSITION":0},"indices":2,"targets":[{"POSITION":1}]}],"weights":[0]}],
   "buffers":[{"byteLength":152,"uri":"data:application/octet-stream;base64,)" +
                  base64(buf) + R"("}],
   "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":72},{"buffer":0,"byteOffset":72,"byteLength":6},
                  {"buffer":0,"byteOffset":80,"byteLength":72}],
   "accessors":[{"bufferView":0,"byteOffset":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
                {"bufferView":0,"byteOffset":36,"componentType":5126,"count":3,"type":"VEC3"},
                {"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"},
                {"bufferView":2,"byteOffset":0,"componentType":5126,"count":2,"type":"SCALAR","min":[0],"max":[1]},
                {"bufferView":2,"byteOffset":8,"componentType":5126,"count":2,"type":"SCALAR"},
                {"bufferView":2,"byteOffset":16,"componentType":5126,"count":2,"type":"VEC3"},
                {"bufferView":2,"byteOffset":40,"componentType":5126,"count":2,"type":"VEC4"}],
   "animations":[{"samplers":[{"input":3,"output":4},{"input":3,"output":5,"interpolation":"STEP"},{"input":3,"output":6}],
                  "channels":[{"sampler":0,"target":{"node":1,"path":"weights"}},
                              {"sampler":1,"target":{"node":1,"path":"translation"}},
                              {"sampler":2,"target":{"node":1,"path":"rotation"}}]}])" +
                  extra_top_level + "}";
  return j;
}

void expect_vec(glm::vec3 a, glm::vec3 b, float tol = 1e-5f) {
  EXPECT_NEAR(a.x, b.x, tol);
  EXPECT_NEAR(a.y, b.y, tol);
  EXPECT_NEAR(a.z, b.z, tol);
}

TEST(ImportGltf, MorphTrsAndHierarchySampled) {
  const std::string d = temp_dir("tiny");
  write_file_atomic(d + "/tri.gltf", tiny_gltf_text());
  const AnimatedMesh a = import_gltf(d + "/tri.gltf", 2.0);
  ASSERT_EQ(a.vertex_count(), 3u);
  ASSERT_EQ(a.frame_count(), 3u);  // t = 0, 0.5, 1
  ASSERT_EQ(a.mesh.submeshes.size(), 1u);
  EXPECT_EQ(a.mesh.submeshes[0].name, "face");
  EXPECT_DOUBLE_EQ(a.fps, 2.0);
  // t = 0: identity, weight 0, root scale 2.
  expect_vec(a.frame(0)[1], {2, 0, 0});
  // t = 0.5: weight 0.5, rotation slerped to 45 deg, translation still the first key (STEP).
  const float h = std::sqrt(0.5f);
  expect_vec(a.frame(1)[1], {2 * h, 2 * h, 1});
  // t = 1: weight 1, 90 deg, translation (1,0,0): (1,0,1) -> (0,1,1) -> (1,1,1) -> x2.
  expect_vec(a.frame(2)[1], {2, 2, 2});
  expect_vec(a.frame(2)[2], {2 - 2, 0, 2});  // (0,1,1) -> (-1,0,1) -> (0,0,1) -> x2
  // Own key rate: keys 1 s apart -> 1 fps, 2 frames.
  const AnimatedMesh own = import_gltf(d + "/tri.gltf");
  EXPECT_DOUBLE_EQ(own.fps, 1.0);
  EXPECT_EQ(own.frame_count(), 2u);
}

TEST(ImportGltf, NamesUnsupportedRequiredExtension) {
  const std::string d = temp_dir("instancing");
  write_file_atomic(
      d + "/tri.gltf",
      tiny_gltf_text(
          R"(,"extensionsUsed":["EXT_mesh_gpu_instancing"],"extensionsRequired":["EXT_mesh_gpu_instancing"])"));
  try {
    import_gltf(d + "/tri.gltf");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("EXT_mesh_gpu_instancing"), std::string::npos) << e.what();
  }
}

TEST(ImportGltf, FaceCapCapture) {
  const std::string path = std::string(FAPSTREAM_DATA_DIR) + "/threejs-facecap/facecap_decoded.glb";
  if (!std::filesystem::exists(path)) FAIL() << "missing data: " << path;
  const AnimatedMesh a = import_gltf(path);
  ASSERT_EQ(a.mesh.submeshes.size(), 4u);
  EXPECT_EQ(a.mesh.submeshes[0].vertex_count, 530u);
  EXPECT_EQ(a.mesh.submeshes[1].vertex_count, 530u);
  EXPECT_EQ(a.mesh.submeshes[2].vertex_count, 2694u);
  EXPECT_EQ(a.mesh.submeshes[3].vertex_count, 614u);
  EXPECT_EQ(a.vertex_count(), 530u + 530u + 2694u + 614u);
  EXPECT_EQ(a.frame_count(), 335u);
  EXPECT_NEAR(a.fps, 30.0, 0.05);
  // World space: the integer-valued positions (up to thousands) are scaled by 0.00194938,
  // so the head is a couple of units tall, not thousands.
  glm::vec3 lo(1e9f), hi(-1e9f);
  for (glm::vec3 p : a.frame(0)) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  const glm::vec3 size = hi - lo;
  EXPECT_GT(size.y, 1.0f);
  EXPECT_LT(size.y, 10.0f);
  // The morph weights animate the head: some head vertex moves between frames.
  float moved = 0;
  const SubMesh& head = a.mesh.submeshes[2];
  for (std::uint32_t v = head.first_vertex; v < head.first_vertex + head.vertex_count; ++v)
    moved = std::max(moved, glm::length(a.frame(100)[v] - a.frame(0)[v]));
  EXPECT_GT(moved, 1e-3f);
}

Mesh quad_mesh() {
  return parse_obj("o quad\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n", "quad.obj");
}

TEST(ImportObjCache, Pc2FramesAndVertexCountCheck) {
  const std::string d = temp_dir("pc2");
  write_obj(d + "/n.obj", quad_mesh());
  PointCache c;
  c.points = 4;
  for (int s = 0; s < 3; ++s)
    for (int v = 0; v < 4; ++v) c.positions.push_back({float(v), float(s), 0.5f});
  write_pc2(d + "/a.pc2", c);
  const AnimatedMesh a = import_obj_cache(d + "/n.obj", d + "/a.pc2", 24);
  ASSERT_EQ(a.frame_count(), 3u);
  EXPECT_EQ(a.fps, 24);
  expect_vec(a.frame(2)[3], {3, 2, 0.5f});
  c.points = 3;
  c.positions.resize(9);
  write_pc2(d + "/b.pc2", c);
  try {
    import_obj_cache(d + "/n.obj", d + "/b.pc2");
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("3 points"), std::string::npos) << m;
    EXPECT_NE(m.find("4 vertices"), std::string::npos) << m;
  }
}

TEST(ImportObjSequence, NaturalOrderAndTopologyCheck) {
  const std::string d = temp_dir("seq");
  for (int f : {1, 2, 10}) {
    Mesh m = quad_mesh();
    for (auto& p : m.positions) p.z = float(f);
    write_obj(d + "/frame_" + std::to_string(f) + ".obj", m);
  }
  const AnimatedMesh a = import_obj_sequence(d + "/frame_*.obj", 0);
  ASSERT_EQ(a.frame_count(), 3u);
  EXPECT_EQ(a.fps, 30);
  EXPECT_EQ(a.frame(0)[0].z, 1.f);
  EXPECT_EQ(a.frame(1)[0].z, 2.f);
  EXPECT_EQ(a.frame(2)[0].z, 10.f);  // natural order: 10 after 2
  // frame_3 has another face: the error names the file and its line.
  write_file_atomic(d + "/frame_3.obj", "o quad\nv 0 0 3\nv 1 0 3\nv 1 1 3\nv 0 1 3\nf 1 2 4\n");
  try {
    import_obj_sequence(d + "/frame_*.obj", 0);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    const std::string m = e.what();
    EXPECT_NE(m.find("frame_3.obj:6:"), std::string::npos) << m;
  }
  try {
    import_obj_sequence(d + "/nothing_*.obj", 0);
    FAIL() << "expected an error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no file matches"), std::string::npos);
  }
}

}  // namespace
}  // namespace fapstream
