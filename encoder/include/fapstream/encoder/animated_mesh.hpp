// An animated face as every importer delivers it: one topology, many frames of positions.
#pragma once
#include <cstddef>
#include <span>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/mesh.hpp"

namespace fapstream {

struct AnimatedMesh {
  // Topology: one vertex array with sub-meshes in file order. mesh.positions holds the rest
  // pose of the file (bind pose / OBJ / first sample); frames carry the animation.
  Mesh mesh;
  // frame_count() x vertex_count() positions, frame-major (all vertices of frame 0, then of
  // frame 1, ...), model units. One contiguous float array: the analysis streams over it.
  std::vector<glm::vec3> frames;
  double fps = 30.0;  // frames per second

  std::size_t vertex_count() const { return mesh.positions.size(); }
  std::size_t frame_count() const {
    return mesh.positions.empty() ? 0 : frames.size() / mesh.positions.size();
  }
  std::span<const glm::vec3> frame(std::size_t f) const {
    return {frames.data() + f * vertex_count(), vertex_count()};
  }
  std::span<glm::vec3> frame(std::size_t f) {
    return {frames.data() + f * vertex_count(), vertex_count()};
  }
};

}  // namespace fapstream
