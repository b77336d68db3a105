#include "fapstream/common/mesh.hpp"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>

#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"

namespace fapstream {

int Mesh::submesh_of_vertex(std::uint32_t v) const {
  for (std::size_t i = 0; i < submeshes.size(); ++i) {
    const SubMesh& s = submeshes[i];
    if (v >= s.first_vertex && v - s.first_vertex < s.vertex_count) return static_cast<int>(i);
  }
  return -1;
}

int Mesh::find_submesh(std::string_view name) const {
  for (std::size_t i = 0; i < submeshes.size(); ++i)
    if (submeshes[i].name == name) return static_cast<int>(i);
  return -1;
}

void validate_mesh(const Mesh& mesh, std::string_view source) {
  const std::size_t nv = mesh.positions.size();
  const std::size_t nt = mesh.triangles.size();
  if (nv > 0xFFFFFFFFu || nt > 0xFFFFFFFFu)
    fail_at(source, 0, "mesh: more than 2^32-1 vertices or triangles");
  if (mesh.submeshes.empty()) {
    if (nv > 0 || nt > 0) fail_at(source, 0, "mesh: vertices or triangles but no sub-mesh");
    return;
  }
  std::uint64_t next_v = 0, next_t = 0;
  for (std::size_t i = 0; i < mesh.submeshes.size(); ++i) {
    const SubMesh& s = mesh.submeshes[i];
    const std::string who = "mesh: sub-mesh " + std::to_string(i) + " '" + s.name + "'";
    if (s.first_vertex != next_v)
      fail_at(source, 0,
              who + " starts at vertex " + std::to_string(s.first_vertex) + ", expected " +
                  std::to_string(next_v));
    if (s.first_triangle != next_t)
      fail_at(source, 0,
              who + " starts at triangle " + std::to_string(s.first_triangle) + ", expected " +
                  std::to_string(next_t));
    next_v += s.vertex_count;
    next_t += s.triangle_count;
    if (next_v > nv || next_t > nt) fail_at(source, 0, who + " runs past the end of the arrays");
    for (std::uint64_t t = s.first_triangle; t < next_t; ++t) {
      for (std::uint32_t c : mesh.triangles[t]) {
        if (c >= nv)
          fail_at(source, 0,
                  "mesh: triangle " + std::to_string(t) + " uses vertex " + std::to_string(c) +
                      " of " + std::to_string(nv));
        if (c < s.first_vertex || c >= next_v)
          fail_at(source, 0,
                  "mesh: triangle " + std::to_string(t) + " of " + who + " uses vertex " +
                      std::to_string(c) + " of another sub-mesh");
      }
    }
  }
  if (next_v != nv || next_t != nt)
    fail_at(source, 0,
            "mesh: sub-meshes cover " + std::to_string(next_v) + " of " + std::to_string(nv) +
                " vertices and " + std::to_string(next_t) + " of " + std::to_string(nt) +
                " triangles");
  for (const glm::vec3& p : mesh.positions)
    if (!std::isfinite(p.x) || !std::isfinite(p.y) || !std::isfinite(p.z))
      fail_at(source, 0, "mesh: vertex position is not finite");
}

Adjacency build_adjacency(const Mesh& mesh) {
  const std::size_t nv = mesh.positions.size();
  Adjacency adj;
  adj.offsets.assign(nv + 1, 0);
  // Two passes (count, fill) over directed edges, then sort+unique each row in place: no
  // per-vertex containers, so large meshes stay cheap.
  for (const Triangle& t : mesh.triangles)
    for (int e = 0; e < 3; ++e) {
      const std::uint32_t a = t[e], b = t[(e + 1) % 3];
      if (a == b || a >= nv || b >= nv) continue;
      ++adj.offsets[a + 1];
      ++adj.offsets[b + 1];
    }
  for (std::size_t v = 0; v < nv; ++v) adj.offsets[v + 1] += adj.offsets[v];
  std::vector<std::uint32_t> raw(adj.offsets[nv]);
  std::vector<std::uint32_t> fill(adj.offsets.begin(), adj.offsets.end() - 1);
  for (const Triangle& t : mesh.triangles)
    for (int e = 0; e < 3; ++e) {
      const std::uint32_t a = t[e], b = t[(e + 1) % 3];
      if (a == b || a >= nv || b >= nv) continue;
      raw[fill[a]++] = b;
      raw[fill[b]++] = a;
    }
  adj.neighbours.reserve(raw.size());
  std::uint32_t out_begin = 0;
  for (std::size_t v = 0; v < nv; ++v) {
    auto first = raw.begin() + adj.offsets[v], last = raw.begin() + adj.offsets[v + 1];
    std::sort(first, last);
    last = std::unique(first, last);
    adj.neighbours.insert(adj.neighbours.end(), first, last);
    adj.offsets[v] = out_begin;
    out_begin = static_cast<std::uint32_t>(adj.neighbours.size());
  }
  adj.offsets[nv] = out_begin;
  return adj;
}

std::uint32_t connected_components(const Mesh& mesh, std::vector<std::uint32_t>& component_out) {
  const std::size_t nv = mesh.positions.size();
  std::vector<std::uint32_t> parent(nv);
  std::iota(parent.begin(), parent.end(), 0u);
  auto find = [&](std::uint32_t x) {
    while (parent[x] != x) {
      parent[x] = parent[parent[x]];  // path halving
      x = parent[x];
    }
    return x;
  };
  for (const Triangle& t : mesh.triangles)
    for (int e = 1; e < 3; ++e) {
      if (t[0] >= nv || t[e] >= nv) continue;
      const std::uint32_t a = find(t[0]), b = find(t[e]);
      if (a != b) parent[std::max(a, b)] = std::min(a, b);
    }
  // Number roots in order of their first vertex.
  constexpr std::uint32_t kUnset = 0xFFFFFFFFu;
  std::vector<std::uint32_t> id_of_root(nv, kUnset);
  component_out.assign(nv, 0);
  std::uint32_t count = 0;
  for (std::uint32_t v = 0; v < nv; ++v) {
    const std::uint32_t r = find(v);
    if (id_of_root[r] == kUnset) id_of_root[r] = count++;
    component_out[v] = id_of_root[r];
  }
  return count;
}

void compute_normals(const Mesh& mesh, std::span<const glm::vec3> positions,
                     std::span<glm::vec3> normals_out) {
  const std::size_t n = std::min(positions.size(), normals_out.size());
  for (auto& v : normals_out) v = glm::vec3(0.f);
  for (const Triangle& t : mesh.triangles) {
    if (t[0] >= n || t[1] >= n || t[2] >= n) continue;
    // The cross product's length is twice the triangle area: summing it weights by area.
    const glm::vec3 c =
        glm::cross(positions[t[1]] - positions[t[0]], positions[t[2]] - positions[t[0]]);
    normals_out[t[0]] += c;
    normals_out[t[1]] += c;
    normals_out[t[2]] += c;
  }
  for (auto& v : normals_out) {
    const float len = glm::length(v);
    v = len > 1e-30f ? v / len : glm::vec3(0.f);
  }
}

void triangulate_polygon(std::span<const std::uint32_t> corners, std::vector<Triangle>& out) {
  for (std::size_t i = 2; i < corners.size(); ++i)
    out.push_back({corners[0], corners[i - 1], corners[i]});
}

}  // namespace fapstream
