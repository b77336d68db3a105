// The software renderer of picture.hpp: one copy for the encoder's fdp.png and the benches.
#include "fapstream/encoder/picture.hpp"

#include <array>
#include <map>

#include <glm/geometric.hpp>

#include <stb_image_write.h>  // Debian libstb: the implementation is in libstb

namespace fapstream {
namespace {

// 3x5 glyphs: rows top to bottom, 3 bits each.
const std::map<char, std::array<int, 5>> kFont = {
    {'0', {7, 5, 5, 5, 7}}, {'1', {2, 6, 2, 2, 7}}, {'2', {7, 1, 7, 4, 7}}, {'3', {7, 1, 7, 1, 7}},
    {'4', {5, 5, 7, 1, 1}}, {'5', {7, 4, 7, 1, 7}}, {'6', {7, 4, 7, 5, 7}}, {'7', {7, 1, 1, 1, 1}},
    {'8', {7, 5, 7, 5, 7}}, {'9', {7, 5, 7, 1, 7}}, {'.', {0, 0, 0, 0, 2}}, {'%', {5, 1, 2, 4, 5}},
    {'-', {0, 0, 7, 0, 0}}};

}  // namespace

void Canvas::text(int x, int y, const std::string& s, int scale, glm::vec3 c) {
  for (char ch : s) {
    const auto it = kFont.find(ch);
    if (it != kFont.end())
      for (int row = 0; row < 5; ++row)
        for (int col = 0; col < 3; ++col)
          if (it->second[static_cast<std::size_t>(row)] & (4 >> col))
            for (int a = 0; a < scale; ++a)
              for (int b = 0; b < scale; ++b) px(x + col * scale + a, y + row * scale + b, c);
    x += 4 * scale;
  }
}

std::vector<std::uint8_t> Canvas::png() const {
  std::vector<std::uint8_t> bytes;
  stbi_write_png_to_func(
      [](void* ctx, void* data, int n) {
        auto* b = static_cast<std::vector<std::uint8_t>*>(ctx);
        b->insert(b->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + n);
      },
      &bytes, w, h, 3, rgb.data(), w * 3);
  return bytes;
}

void draw_front(Canvas& img, const Mesh& mesh, const std::vector<glm::vec3>& pos,
                const std::vector<glm::vec3>& colour, int x0, int y0, int size, glm::vec3 lo,
                glm::vec3 hi) {
  const glm::vec3 c = 0.5f * (lo + hi);
  const float extent = std::max(hi.x - lo.x, hi.y - lo.y) * 0.53f;
  const float k = static_cast<float>(size) / (2 * extent);
  std::vector<glm::vec3> nrm(pos.size());
  compute_normals(mesh, pos, nrm);
  const glm::vec3 light = glm::normalize(glm::vec3(0.3f, 0.5f, 1.f));
  std::vector<glm::vec3> sp(pos.size()), col(pos.size());
  for (std::size_t v = 0; v < pos.size(); ++v) {
    const glm::vec3 q = pos[v] - c;
    sp[v] = glm::vec3(static_cast<float>(x0) + static_cast<float>(size) / 2 + q.x * k,
                      static_cast<float>(y0) + static_cast<float>(size) / 2 - q.y * k, q.z);
    col[v] = colour[v] * (0.35f + 0.65f * std::max(0.f, glm::dot(nrm[v], light)));
  }
  for (const Triangle& tr : mesh.triangles)
    raster_triangle(sp[tr[0]], sp[tr[1]], sp[tr[2]], x0, y0, x0 + size, y0 + size, img.z.data(),
                    static_cast<std::size_t>(img.w),
                    [&](int x, int y, float w0, float w1, float w2) {
                      img.px(x, y, w0 * col[tr[0]] + w1 * col[tr[1]] + w2 * col[tr[2]]);
                    });
}

}  // namespace fapstream
