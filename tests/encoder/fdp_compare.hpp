// What the two frame-invariance tests of automatic FDP placement share (fdp_auto_test.cpp,
// the named shapes; fdp_motion_test.cpp, an unnamed animation): a vertex shuffle that keeps
// every vertex in its sub-mesh, and the comparison of a placement on the transformed head with
// the reference placement.
#pragma once
#include <algorithm>
#include <cstdint>
#include <cstdio>
#include <functional>
#include <numeric>
#include <random>
#include <span>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/mesh.hpp"
#include "fapstream/encoder/fdp_auto.hpp"

namespace fapstream::test_data {

// new_of[old vertex] and old_of[new vertex]: a random permutation within each sub-mesh's range.
struct VertexShuffle {
  std::vector<std::uint32_t> new_of, old_of;
};

inline VertexShuffle shuffle_within_submeshes(const Mesh& mesh, std::mt19937& rng) {
  const std::size_t nv = mesh.positions.size();
  VertexShuffle s{std::vector<std::uint32_t>(nv), std::vector<std::uint32_t>(nv)};
  for (const SubMesh& sm : mesh.submeshes) {
    std::vector<std::uint32_t> idx(sm.vertex_count);
    std::iota(idx.begin(), idx.end(), sm.first_vertex);
    std::shuffle(idx.begin(), idx.end(), rng);
    for (std::uint32_t i = 0; i < sm.vertex_count; ++i) {
      s.new_of[sm.first_vertex + i] = idx[i];
      s.old_of[idx[i]] = sm.first_vertex + i;
    }
  }
  return s;
}

// `got` was placed on the head transformed by uniform `scale` and shuffled by `old_of`; `rest`
// are the untransformed positions `ref` was placed on. Expects the same points, at most two of
// them on another vertex, none further than 1% of the head width from the reference; prints
// the counts with `label`.
inline void expect_same_placement(const FdpPlacement& ref, const FdpPlacement& got, float scale,
                                  std::span<const glm::vec3> rest,
                                  const std::vector<std::uint32_t>& old_of, const char* label) {
  EXPECT_NEAR(got.scale, scale * ref.scale, 1e-3 * scale * ref.scale);
  ASSERT_EQ(got.points.size(), ref.points.size());
  std::size_t same = 0;
  double worst = 0;
  for (const auto& [id, v] : ref.map.points) {
    const auto g = got.map.vertex(id);
    ASSERT_TRUE(g) << id.str();
    same += old_of[*g] == v;
    worst =
        std::max(worst, static_cast<double>(glm::length(rest[old_of[*g]] - rest[v])) / ref.scale);
  }
  std::printf("%s: %zu of %zu on the same vertex, worst %.4f width\n", label, same,
              ref.map.points.size(), worst);
  EXPECT_LT(worst, 0.01);
  EXPECT_GE(same, ref.map.points.size() - 2);
}

// The message of the Error that f throws ("" when it throws none).
inline std::string error_of(const std::function<void()>& f) {
  try {
    f();
  } catch (const Error& e) {
    return e.what();
  }
  return "";
}

}  // namespace fapstream::test_data
