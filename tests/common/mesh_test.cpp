#include <gtest/gtest.h>

#include <cmath>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/mesh.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

// Two sub-meshes: a unit square in z=0 (2 triangles) and a lone triangle, plus an isolated
// vertex at the end of the second.
Mesh two_parts() {
  Mesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0},
                 {5, 0, 0}, {6, 0, 0}, {5, 0, 1}, {9, 9, 9}};
  m.triangles = {{0, 1, 2}, {0, 2, 3}, {4, 5, 6}};
  m.submeshes = {{"skin", 0, 4, 0, 2}, {"eye", 4, 4, 2, 1}};
  return m;
}

TEST(Mesh, ValidatesTiling) {
  Mesh m = two_parts();
  EXPECT_NO_THROW(validate_mesh(m, "m"));
  EXPECT_EQ(m.submesh_of_vertex(3), 0);
  EXPECT_EQ(m.submesh_of_vertex(4), 1);
  EXPECT_EQ(m.submesh_of_vertex(8), -1);
  EXPECT_EQ(m.find_submesh("eye"), 1);
  EXPECT_EQ(m.find_submesh("teeth"), -1);
  Mesh bad = m;
  bad.triangles[0][2] = 8;
  expect_error([&] { validate_mesh(bad, "m.obj"); }, "m.obj: mesh: triangle 0 uses vertex 8 of 8");
  bad = m;
  bad.triangles[1][2] = 5;
  expect_error([&] { validate_mesh(bad, "m"); },
               "triangle 1 of mesh: sub-mesh 0 'skin' uses vertex 5 of another sub-mesh");
  bad = m;
  bad.submeshes[1].first_vertex = 5;
  expect_error([&] { validate_mesh(bad, "m"); }, "starts at vertex 5, expected 4");
  bad = m;
  bad.submeshes[1].vertex_count = 3;
  expect_error([&] { validate_mesh(bad, "m"); }, "sub-meshes cover 7 of 8 vertices");
  bad = m;
  bad.submeshes.clear();
  expect_error([&] { validate_mesh(bad, "m"); }, "no sub-mesh");
  EXPECT_NO_THROW(validate_mesh(Mesh{}, "empty"));
}

TEST(Mesh, AdjacencyCsrSortedUnique) {
  const Mesh m = two_parts();
  const Adjacency a = build_adjacency(m);
  ASSERT_EQ(a.offsets.size(), 9u);
  auto nb = [&](std::uint32_t v) {
    auto s = a.of(v);
    return std::vector<std::uint32_t>(s.begin(), s.end());
  };
  EXPECT_EQ(nb(0), (std::vector<std::uint32_t>{1, 2, 3}));
  EXPECT_EQ(nb(1), (std::vector<std::uint32_t>{0, 2}));
  EXPECT_EQ(nb(2), (std::vector<std::uint32_t>{0, 1, 3}));
  EXPECT_EQ(nb(3), (std::vector<std::uint32_t>{0, 2}));
  EXPECT_EQ(nb(4), (std::vector<std::uint32_t>{5, 6}));
  EXPECT_TRUE(nb(7).empty());
  EXPECT_EQ(a.neighbours.size(), 16u);  // 5 edges x2 + 3 edges x2
}

TEST(Mesh, ConnectedComponentsInFirstVertexOrder) {
  const Mesh m = two_parts();
  std::vector<std::uint32_t> c;
  EXPECT_EQ(connected_components(m, c), 3u);
  EXPECT_EQ(c, (std::vector<std::uint32_t>{0, 0, 0, 0, 1, 1, 1, 2}));
}

TEST(Mesh, AreaWeightedNormals) {
  Mesh m;
  // Vertex 0 shared by a large triangle facing +z and a small one facing +x: the normal tilts
  // toward +z in proportion to the areas (8 vs 0.5).
  m.positions = {{0, 0, 0}, {4, 0, 0}, {0, 4, 0}, {0, 1, 0}, {0, 0, 1}};
  m.triangles = {{0, 1, 2}, {0, 3, 4}};
  m.submeshes = {{"s", 0, 5, 0, 2}};
  std::vector<glm::vec3> n(5);
  compute_normals(m, m.positions, n);
  const float len = std::sqrt(8.f * 8.f + 0.5f * 0.5f);
  EXPECT_NEAR(n[0].x, 0.5f / len, 1e-6f);
  EXPECT_NEAR(n[0].z, 8.f / len, 1e-6f);
  EXPECT_NEAR(n[1].z, 1.f, 1e-6f);
  EXPECT_NEAR(n[3].x, 1.f, 1e-6f);
  Mesh iso = m;
  iso.positions.push_back({1, 1, 1});
  iso.submeshes[0].vertex_count = 6;
  std::vector<glm::vec3> n2(6, glm::vec3(7.f));
  compute_normals(iso, iso.positions, n2);
  EXPECT_EQ(n2[5], glm::vec3(0.f));
}

TEST(Mesh, FanTriangulation) {
  std::vector<Triangle> out;
  const std::uint32_t quad[] = {4, 5, 6, 7};
  triangulate_polygon(quad, out);
  const std::uint32_t pent[] = {0, 1, 2, 3, 9};
  triangulate_polygon(pent, out);
  const std::uint32_t line[] = {0, 1};
  triangulate_polygon(line, out);
  ASSERT_EQ(out.size(), 5u);
  EXPECT_EQ(out[0], (Triangle{4, 5, 6}));
  EXPECT_EQ(out[1], (Triangle{4, 6, 7}));
  EXPECT_EQ(out[4], (Triangle{0, 3, 9}));
}

}  // namespace
}  // namespace fapstream
