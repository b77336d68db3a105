// DIR/fdp.png (fdp_auto.hpp): drawn with the software renderer of picture.hpp (flat-shaded,
// orthographic), so the encoder draws its FDP picture without OpenGL or a display.
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/fdp_auto.hpp"
#include "fapstream/encoder/picture.hpp"

namespace fapstream {
namespace {

struct Viewport {
  int x0, y0, w, h;
};

void draw(Canvas& img, const Mesh& mesh, std::span<const glm::vec3> pos, Viewport vp,
          glm::vec3 right, glm::vec3 up, glm::vec3 toward, const FdpMap& fdps, glm::vec3 lo,
          glm::vec3 hi) {
  const glm::vec3 c = 0.5f * (lo + hi);
  const float extent =
      std::max({std::abs(glm::dot(hi - lo, right)), std::abs(glm::dot(hi - lo, up)), 1e-12f}) *
      0.55f;
  const float k = static_cast<float>(std::min(vp.w, vp.h)) / (2 * extent);
  auto proj = [&](glm::vec3 p) {
    const glm::vec3 q = p - c;
    return glm::vec3(
        static_cast<float>(vp.x0) + static_cast<float>(vp.w) / 2 + glm::dot(q, right) * k,
        static_cast<float>(vp.y0) + static_cast<float>(vp.h) / 2 - glm::dot(q, up) * k,
        glm::dot(q, toward));
  };
  auto inside = [&](int x, int y) {
    return x >= vp.x0 && y >= vp.y0 && x < vp.x0 + vp.w && y < vp.y0 + vp.h;
  };
  const glm::vec3 light = glm::normalize(toward + 0.5f * up + 0.3f * right);
  for (const Triangle& tr : mesh.triangles) {
    const glm::vec3 a = proj(pos[tr[0]]), b = proj(pos[tr[1]]), d = proj(pos[tr[2]]);
    glm::vec3 n = glm::cross(pos[tr[1]] - pos[tr[0]], pos[tr[2]] - pos[tr[0]]);
    const float nl = glm::length(n);
    n = nl > 0 ? n / nl : n;
    // Two-sided: artists' meshes do not always wind outward.
    const float shade = 0.25f + 0.75f * std::abs(glm::dot(n, light));
    const glm::vec3 rgb = glm::floor(glm::vec3(235, 200, 175) * shade);
    raster_triangle(a, b, d, vp.x0, vp.y0, vp.x0 + vp.w, vp.y0 + vp.h, img.z.data(),
                    static_cast<std::size_t>(img.w),
                    [&](int x, int y, float, float, float) { img.px(x, y, rgb); });
  }
  // Markers coloured by FDP group; a ring = behind the surface.
  const std::map<int, glm::vec3> colours = {
      {2, {220, 0, 0}},   {3, {0, 90, 255}},  {4, {150, 0, 200}},
      {5, {0, 160, 0}},   {6, {255, 120, 0}}, {7, {0, 0, 0}},
      {8, {255, 0, 150}}, {9, {0, 170, 170}}, {11, {90, 60, 0}}};
  for (const auto& [id, v] : fdps.points) {
    if (v >= pos.size()) continue;
    const glm::vec3 p = proj(pos[v]);
    const int px = static_cast<int>(p.x), py = static_cast<int>(p.y);
    if (!inside(px, py)) continue;
    const bool visible = p.z >= img.z[static_cast<std::size_t>(py * img.w + px)] - 0.02f * extent;
    const glm::vec3 col = colours.count(id.group) ? colours.at(id.group) : glm::vec3(0.f);
    for (int dy = -4; dy <= 4; ++dy)
      for (int dx = -4; dx <= 4; ++dx) {
        const int rr = dx * dx + dy * dy;
        if (rr <= 16 && (visible || rr >= 9) && inside(px + dx, py + dy))
          img.px(px + dx, py + dy, col);
      }
    img.text(px + 6, py - 5, id.str(), 2, col);
  }
}

}  // namespace

std::vector<std::uint8_t> render_fdp_png(const Mesh& mesh, std::span<const glm::vec3> pos,
                                         const FdpMap& fdps) {
  glm::vec3 lo(1e30f), hi(-1e30f);
  for (const glm::vec3& p : pos) {
    lo = glm::min(lo, p);
    hi = glm::max(hi, p);
  }
  Canvas img(1600, 800);
  // Front (the face looks along +z, its left (+x) on the viewer's right) and right profile
  // (viewer at -x, the face toward the image's right).
  const glm::vec3 X(1, 0, 0), Y(0, 1, 0), Z(0, 0, 1);
  draw(img, mesh, pos, {0, 0, 800, 800}, X, Y, Z, fdps, lo, hi);
  draw(img, mesh, pos, {800, 0, 800, 800}, Z, Y, -X, fdps, lo, hi);
  const std::vector<std::uint8_t> bytes = img.png();
  if (bytes.empty()) throw Error("fdp.png: PNG encoding failed");
  return bytes;
}

}  // namespace fapstream
