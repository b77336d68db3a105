#include <algorithm>
#include <cmath>

#include <glm/ext/matrix_clip_space.hpp>
#include <glm/ext/matrix_transform.hpp>

#include "fapstream/decoder/render.hpp"

namespace fapstream {

void OrbitCamera::fit(std::span<const glm::vec3> positions, float aspect) {
  glm::vec3 lo(-1.f), hi(1.f);
  if (!positions.empty()) {
    lo = hi = positions[0];
    for (const glm::vec3& p : positions) {
      lo = glm::min(lo, p);
      hi = glm::max(hi, p);
    }
  }
  target = 0.5f * (lo + hi);
  const glm::vec3 half = 0.5f * (hi - lo);
  radius = std::max(glm::length(half), 1e-6f);
  // Front view: fit the box's x/y extent into the view (with a margin), measured from the
  // box's front face so nothing pokes out toward the camera.
  const float t = std::tan(0.5f * fov_y);
  const float need = std::max(half.y / t, half.x / (t * std::max(aspect, 1e-3f)));
  distance = 1.12f * need + half.z;
  yaw = pitch = 0.f;
}

glm::vec3 OrbitCamera::eye() const {
  const float cp = std::cos(pitch);
  return target + distance * glm::vec3(std::sin(yaw) * cp, std::sin(pitch), std::cos(yaw) * cp);
}

glm::mat4 OrbitCamera::view() const { return glm::lookAt(eye(), target, glm::vec3(0.f, 1.f, 0.f)); }

glm::mat4 OrbitCamera::projection(float aspect) const {
  const float near_plane = std::max(distance - 2.f * radius, distance * 0.01f);
  const float far_plane = distance + 2.f * radius;
  return glm::perspective(fov_y, aspect, near_plane, far_plane);
}

}  // namespace fapstream
