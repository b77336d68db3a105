// Wavefront OBJ that keeps the file's vertex order (FDP indices depend on it).
#pragma once
#include <span>
#include <string>
#include <string_view>

#include <glm/vec3.hpp>

#include "fapstream/common/mesh.hpp"

namespace fapstream {

// Reads `v` (x y z [w]) and `f` lines (v, v/vt, v//vn, v/vt/vn; 1-based or negative) and
// starts a sub-mesh at every `o` or `g` line that is followed by vertices. A sub-mesh owns
// the `v` lines that follow it and the faces that follow them; polygons are triangulated
// as fans. Other statements (vt, vn, usemtl, s, mtllib, l) are ignored.
// Throws Error("<source>:<line>: <reason>") on bad numbers, bad or out-of-range indices,
// or a face that uses vertices of two sub-meshes.
Mesh parse_obj(std::string_view text, std::string_view source);
Mesh read_obj(const std::string& path);

// Writes one `o` per sub-mesh with its vertices and triangles. `positions` overrides the
// mesh's positions when not empty (same size). `%.9g` precision, so floats round-trip.
std::string format_obj(const Mesh& mesh, std::span<const glm::vec3> positions = {});
void write_obj(const std::string& path, const Mesh& mesh,
               std::span<const glm::vec3> positions = {});

}  // namespace fapstream
