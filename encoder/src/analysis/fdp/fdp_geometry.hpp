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

// A part of the mesh fitted by a sphere (sphere_centre): centre and radius (mean distance of the
// vertices from the centre) in input units, misfit = rms distance from that sphere over the
// radius (1 when the radius is 0). An eyeball (a ball or a front cap) has a misfit well under
// 0.3; a lash strip or a lid band does not, or has the wrong radius.
struct Ball {
  std::vector<std::uint32_t> verts;
  glm::dvec3 centre{0.0};
  double radius = 0;
  double misfit = 1;
};

// fit_ball(m, verts): the Ball of the vertices `verts` of `m` (non-empty).
Ball fit_ball(const Mesh& m, std::vector<std::uint32_t> verts);

}  // namespace fapstream::fdp_detail
