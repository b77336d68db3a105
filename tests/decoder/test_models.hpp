// Hand-made face models for the decoder tests: a flat "skin" grid with the FDPs the FAPUs
// need, plus a small "left_eye" octahedron, and random FATs on top.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <random>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fdp.hpp"

namespace fapstream::test {

inline constexpr int kGrid = 11;  // skin grid kGrid x kGrid, x and y in [-1, 1], step 0.2

// Index of the grid vertex at column i, row j (x = -1 + 0.2 i, y = -1 + 0.2 j).
inline std::uint32_t grid_vertex(int i, int j) { return static_cast<std::uint32_t>(j * kGrid + i); }

// Skin grid (z = 0.1 * (1 - x^2 - y^2), so normals vary) + eye octahedron of radius 0.1 at
// (0.4, 0.4, 0.3). FDPs: 3.5 (0.4,0.4), 3.6 (-0.4,0.4), 3.1 (0.4,0.6), 3.3 (0.4,0.2),
// 9.15 (0,0), 2.2 (0,-0.4), 8.3 (0.4,-0.4), 8.4 (-0.4,-0.4), 7.1 (0,0.2) and 2.1 (0,-0.8).
// FAPUs computed from them: ES0 = 0.8, IRISD0 = 0.4, ENS0 = 0.4, MNS0 = 0.4, MW0 = 0.8.
inline FaceModel make_grid_model() {
  FaceModel m;
  Mesh& mesh = m.mesh;
  for (int j = 0; j < kGrid; ++j)
    for (int i = 0; i < kGrid; ++i) {
      const float x = -1.f + 0.2f * static_cast<float>(i), y = -1.f + 0.2f * static_cast<float>(j);
      mesh.positions.push_back({x, y, 0.1f * (1.f - x * x - y * y)});
    }
  for (int j = 0; j + 1 < kGrid; ++j)
    for (int i = 0; i + 1 < kGrid; ++i) {
      const std::uint32_t a = grid_vertex(i, j), b = grid_vertex(i + 1, j),
                          c = grid_vertex(i + 1, j + 1), d = grid_vertex(i, j + 1);
      mesh.triangles.push_back({a, b, c});
      mesh.triangles.push_back({a, c, d});
    }
  const auto skin_tris = static_cast<std::uint32_t>(mesh.triangles.size());
  mesh.submeshes.push_back({"skin", 0, kGrid * kGrid, 0, skin_tris});
  const glm::vec3 c(0.4f, 0.4f, 0.3f);
  const std::uint32_t e = kGrid * kGrid;
  const float r = 0.1f;
  for (glm::vec3 d : {glm::vec3(r, 0, 0), glm::vec3(-r, 0, 0), glm::vec3(0, r, 0),
                      glm::vec3(0, -r, 0), glm::vec3(0, 0, r), glm::vec3(0, 0, -r)})
    mesh.positions.push_back(c + d);
  // Octahedron faces, counter-clockwise seen from outside.
  const std::uint32_t px = e, nx = e + 1, py = e + 2, ny = e + 3, pz = e + 4, nz = e + 5;
  for (Triangle t :
       {Triangle{px, py, pz}, Triangle{py, nx, pz}, Triangle{nx, ny, pz}, Triangle{ny, px, pz},
        Triangle{py, px, nz}, Triangle{nx, py, nz}, Triangle{ny, nx, nz}, Triangle{px, ny, nz}})
    mesh.triangles.push_back(t);
  mesh.submeshes.push_back({"left_eye", e, 6, skin_tris, 8});

  auto map = [&](const char* id, int i, int j) {
    m.fdps.set(*FdpId::parse(id), grid_vertex(i, j));
  };
  map("3.5", 7, 7);
  map("3.6", 3, 7);
  map("3.1", 7, 8);
  map("3.3", 7, 6);
  map("9.15", 5, 5);
  map("2.2", 5, 3);
  map("8.3", 7, 3);
  map("8.4", 3, 3);
  map("7.1", 5, 6);
  map("2.1", 5, 1);
  m.fapu = compute_fapus(fdp_positions(m.fdps, mesh.positions));
  return m;
}

// A random FaceDefMesh over `vertices` with `intervals` intervals around 0.
inline FatMeshEntry random_entry(std::mt19937& rng, std::vector<std::uint32_t> vertices,
                                 int intervals, float scale) {
  std::uniform_int_distribution<int> step(50, 600);
  std::uniform_int_distribution<int> zero_at(0, intervals);
  std::uniform_real_distribution<float> d(-scale, scale);
  FatMeshEntry e;
  const int z = zero_at(rng);
  int b = 0;
  for (int k = 0; k < z; ++k) b -= step(rng);
  for (int k = 0; k <= intervals; ++k) {
    e.borders.push_back(b);
    b += step(rng);
  }
  // Ascending borders; shifting by the z-th one makes exactly that one 0.
  const int shift = e.borders[static_cast<std::size_t>(z)];
  for (auto& x : e.borders) x -= shift;
  e.vertices = std::move(vertices);
  for (std::size_t i = 0; i < e.vertices.size() * static_cast<std::size_t>(intervals); ++i)
    e.displacements.push_back({d(rng), d(rng), d(rng)});
  return e;
}

// Random FAT on `model`: every FAP in `faps` gets 1-2 mesh entries mixing a contiguous run
// of vertices (>= 8, the dense path) and scattered ones; FAPs 23 and 25 (left eyeball yaw /
// pitch) get a rigid entry for the eye sub-mesh when `with_eye_rigid`.
inline Fat random_fat(const FaceModel& model, std::uint32_t seed, const std::vector<int>& faps,
                      bool with_eye_rigid) {
  std::mt19937 rng(seed);
  const auto skin = static_cast<std::uint32_t>(model.mesh.submeshes[0].vertex_count);
  Fat fat;
  std::uniform_int_distribution<int> intervals(1, 4);
  std::uniform_int_distribution<std::uint32_t> pick(0, skin - 1);
  std::bernoulli_distribution coin(0.5);
  for (int fap : faps) {
    FatTable& t = fat.get_or_add(fap);
    const int entries = coin(rng) ? 2 : 1;
    for (int n = 0; n < entries; ++n) {
      std::vector<std::uint32_t> v;
      const std::uint32_t start = pick(rng) % (skin - 20);
      for (std::uint32_t i = start; i < start + 12; ++i) v.push_back(i);  // dense run
      for (int k = 0; k < 10; ++k) {                                      // scattered
        const std::uint32_t x = pick(rng);
        if (std::find(v.begin(), v.end(), x) == v.end()) v.push_back(x);
      }
      t.meshes.push_back(random_entry(rng, std::move(v), intervals(rng), 1e-3f));
    }
  }
  if (with_eye_rigid && model.mesh.submeshes.size() > 1) {
    const SubMesh& eye = model.mesh.submeshes[1];
    glm::vec3 c(0.f);
    for (std::uint32_t v = eye.first_vertex; v < eye.first_vertex + eye.vertex_count; ++v)
      c += model.mesh.positions[v];
    c /= static_cast<float>(eye.vertex_count);
    fat.get_or_add(23).rigids.push_back(
        {eye.first_vertex, eye.vertex_count, c, {0.f, 1.f, 0.f}, 1.f});
    fat.get_or_add(25).rigids.push_back(
        {eye.first_vertex, eye.vertex_count, c, {1.f, 0.f, 0.f}, 1.f});
  }
  return fat;
}

}  // namespace fapstream::test
