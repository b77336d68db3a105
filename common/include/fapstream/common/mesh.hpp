// Triangle mesh with named sub-meshes as ranges of one vertex array.
#pragma once
#include <array>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace fapstream {

using Triangle = std::array<std::uint32_t, 3>;

// A named part (skin, eyeball, teeth...). Its vertices are [first_vertex, first_vertex +
// vertex_count) and its triangles [first_triangle, first_triangle + triangle_count).
// Sub-meshes tile both arrays in order, without gaps or overlap.
struct SubMesh {
  std::string name;
  std::uint32_t first_vertex = 0;
  std::uint32_t vertex_count = 0;
  std::uint32_t first_triangle = 0;
  std::uint32_t triangle_count = 0;
};

struct Mesh {
  std::vector<glm::vec3> positions;  // model units
  std::vector<Triangle> triangles;   // indices into positions, counter-clockwise = front
  std::vector<SubMesh> submeshes;    // at least one when the mesh is not empty

  std::size_t vertex_count() const { return positions.size(); }
  // Index of the sub-mesh holding vertex v, or -1.
  int submesh_of_vertex(std::uint32_t v) const;
  // Index of the sub-mesh named `name`, or -1.
  int find_submesh(std::string_view name) const;
};

// Throws Error naming `source` when indices are out of range, sub-meshes do not tile the
// arrays, or a triangle crosses sub-meshes.
void validate_mesh(const Mesh& mesh, std::string_view source);

// Vertex adjacency in CSR form: neighbours of v are neighbours[offsets[v] .. offsets[v+1]),
// sorted ascending, without duplicates or v itself.
struct Adjacency {
  std::vector<std::uint32_t> offsets;  // vertex_count + 1
  std::vector<std::uint32_t> neighbours;
  std::span<const std::uint32_t> of(std::uint32_t v) const {
    return {neighbours.data() + offsets[v], neighbours.data() + offsets[v + 1]};
  }
};
Adjacency build_adjacency(const Mesh& mesh);

// Connected component id per vertex (0..count-1, numbered in order of first vertex);
// returns the number of components.
std::uint32_t connected_components(const Mesh& mesh, std::vector<std::uint32_t>& component_out);

// Area-weighted vertex normals of `positions` (same size as mesh.positions), unit length
// (zero for isolated vertices). `normals_out` must have positions.size() elements.
void compute_normals(const Mesh& mesh, std::span<const glm::vec3> positions,
                     std::span<glm::vec3> normals_out);

// Splits polygons (fan from the first corner) into triangles; corners index positions.
void triangulate_polygon(std::span<const std::uint32_t> corners, std::vector<Triangle>& out);

}  // namespace fapstream
