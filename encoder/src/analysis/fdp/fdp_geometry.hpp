// Geometry helpers the two automatic FDP paths share (place_shapes.cpp, place_motion.cpp);
// internal to analysis/fdp/.
#pragma once
#include <cstdint>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/mesh.hpp"

namespace fapstream::fdp_detail {

// The connected part of every vertex (union-find over the triangles): returns, per vertex, a
// representative vertex index shared by all vertices of its part (eyeballs, teeth, skin).
std::vector<std::uint32_t> components(const Mesh& m);

// Least-squares sphere centre (input units) of the vertices `verts` of `m` (|p|^2 = 2 c.p + k,
// linear in c and k): an eyeball's centre whatever its vertex density. The vertex mean when
// the points do not determine a sphere.
glm::dvec3 sphere_centre(const Mesh& m, const std::vector<std::uint32_t>& verts);

}  // namespace fapstream::fdp_detail
