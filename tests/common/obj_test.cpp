#include <gtest/gtest.h>

#include <filesystem>
#include <sstream>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/obj.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

TEST(Obj, SubMeshesQuadsNegativeIndicesAndIgnoredStatements) {
  const std::string text =
      "mtllib x.mtl\n# comment\no skin\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0 1.0\nvt 0 0\nvn 0 0 1\n"
      "usemtl m\ns 1\nf 1/1/1 2/1/1 3/1/1 4/1/1\ng left_eye\nv 5 5 5\r\nv 6 5 5\nv 5 6 5\n"
      "f -3//1 -2//1 -1//1\nl 1 2\n";
  const Mesh m = parse_obj(text, "t.obj");
  ASSERT_NO_THROW(validate_mesh(m, "t.obj"));
  ASSERT_EQ(m.positions.size(), 7u);
  EXPECT_EQ(m.positions[3], glm::vec3(0, 1, 0));
  EXPECT_EQ(m.positions[4], glm::vec3(5, 5, 5));
  ASSERT_EQ(m.submeshes.size(), 2u);
  EXPECT_EQ(m.submeshes[0].name, "skin");
  EXPECT_EQ(m.submeshes[0].vertex_count, 4u);
  EXPECT_EQ(m.submeshes[0].triangle_count, 2u);
  EXPECT_EQ(m.submeshes[1].name, "left_eye");
  EXPECT_EQ(m.submeshes[1].first_vertex, 4u);
  ASSERT_EQ(m.triangles.size(), 3u);
  EXPECT_EQ(m.triangles[0], (Triangle{0, 1, 2}));
  EXPECT_EQ(m.triangles[1], (Triangle{0, 2, 3}));
  EXPECT_EQ(m.triangles[2], (Triangle{4, 5, 6}));
}

TEST(Obj, FacesListedAfterLaterObjectsStayInTheirSubMesh) {
  const Mesh m = parse_obj(
      "o a\nv 0 0 0\nv 1 0 0\nv 0 1 0\no b\nv 2 0 0\nv 3 0 0\nv 2 1 0\nf 4 5 6\nf 1 2 3\n", "x");
  ASSERT_NO_THROW(validate_mesh(m, "x"));
  EXPECT_EQ(m.triangles[0], (Triangle{0, 1, 2}));
  EXPECT_EQ(m.submeshes[1].first_triangle, 1u);
  // A group line without vertices after it (faces grouped by material) starts nothing.
  const Mesh g = parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\ng lips\nf 1 2 3\n", "y");
  ASSERT_EQ(g.submeshes.size(), 1u);
  EXPECT_EQ(g.submeshes[0].name, "mesh");
  EXPECT_EQ(g.submeshes[0].triangle_count, 1u);
}

TEST(Obj, RoundTripKeepsVertexOrderAndSubMeshes) {
  Mesh m;
  m.positions = {{0.1f, -2.5f, 3e-7f}, {1, 0, 0}, {0, 1, 0}, {1, 1, 1},
                 {123456.789f, 1, 2},  {2, 2, 2}, {3, 3, 3}};
  m.triangles = {{2, 1, 0}, {3, 2, 1}, {6, 5, 4}};
  m.submeshes = {{"skin", 0, 4, 0, 2}, {"teeth", 4, 3, 2, 1}};
  const std::string dir = testing_util::fresh_temp_dir();
  write_obj(dir + "/m.obj", m);
  const Mesh b = read_obj(dir + "/m.obj");
  EXPECT_EQ(b.positions, m.positions);  // %.9g: bit-exact floats
  EXPECT_EQ(b.triangles, m.triangles);
  ASSERT_EQ(b.submeshes.size(), 2u);
  EXPECT_EQ(b.submeshes[1].name, "teeth");
  EXPECT_EQ(b.submeshes[1].first_vertex, 4u);
  EXPECT_EQ(b.submeshes[1].triangle_count, 1u);
  // Overriding positions.
  std::vector<glm::vec3> moved(m.positions.size(), glm::vec3(9.f));
  const Mesh c = parse_obj(format_obj(m, moved), "c");
  EXPECT_EQ(c.positions, moved);
  EXPECT_THROW(format_obj(m, std::vector<glm::vec3>(3)), Error);
}

TEST(Obj, ErrorsCarryLineNumbers) {
  expect_error([] { parse_obj("v 0 0 0\nv 1 x 0\n", "e.obj"); },
               "e.obj:2: 'x' is not a finite number");
  expect_error([] { parse_obj("v 0 0\n", "e.obj"); }, "e.obj:1: 'v' needs x y z");
  expect_error([] { parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\n\nf 1 2 4\n", "e.obj"); },
               "e.obj:5: vertex index 4 out of range (3 vertices so far)");
  expect_error([] { parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 0 1 2\n", "e.obj"); },
               "e.obj:4: vertex index 0");
  expect_error([] { parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -4 1 2\n", "e.obj"); },
               "e.obj:4: vertex index -4");
  expect_error([] { parse_obj("v 0 0 0\nv 1 0 0\nf 1 2\n", "e.obj"); },
               "e.obj:3: a face needs at least 3 corners");
  expect_error([] { parse_obj("v 0 0 0\nv 1 0 0\nf 1 2 a/1\n", "e.obj"); },
               "e.obj:3: 'a/1' is not a vertex reference");
  expect_error([] { parse_obj("o a\nv 0 0 0\nv 1 0 0\no b\nv 0 1 0\nf 1 2 3\n", "e.obj"); },
               "e.obj:6: face uses vertices of sub-meshes 'a' and 'b'");
}

TEST(Obj, MediaPipeCanonicalFaceKeepsFileOrder) {
  const std::string path =
      testing_util::data_dir() + "/mediapipe-canonical-face/canonical_face_model.obj";
  if (!std::filesystem::exists(path)) FAIL() << "missing data: " << path;
  const Mesh m = read_obj(path);
  ASSERT_EQ(m.positions.size(), 468u);
  EXPECT_EQ(m.triangles.size(), 898u);
  ASSERT_NO_THROW(validate_mesh(m, path));
  // Compare a few vertices with the raw `v` lines, read here independently.
  std::istringstream in(testing_util::slurp(path));
  std::string line;
  std::vector<glm::vec3> raw;
  while (std::getline(in, line))
    if (line.rfind("v ", 0) == 0) {
      std::istringstream t(line.substr(2));
      glm::vec3 p;
      t >> p.x >> p.y >> p.z;
      raw.push_back(p);
    }
  ASSERT_EQ(raw.size(), 468u);
  EXPECT_EQ(m.positions[0], glm::vec3(0.f, -3.406404f, 5.979507f));
  EXPECT_EQ(m.positions[7], glm::vec3(-4.253081f, 2.577646f, 3.279702f));
  for (std::size_t i : {0u, 1u, 100u, 233u, 467u}) EXPECT_EQ(m.positions[i], raw[i]) << i;
}

}  // namespace
}  // namespace fapstream
