// The benches' software renderer (bench_rate_distortion's
// heat maps): an RGB + z canvas, a 3x5 digit font, PNG encoding and one triangle rasteriser, so
// pictures need no GPU and no display.
#pragma once
#include <algorithm>
#include <array>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <stb/stb_image_write.h>
#include <glm/geometric.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/mesh.hpp"

namespace fapstream::bench {

// 3x5 glyphs for "0123456789.%-" (rows top to bottom, 3 bits each).
inline const std::map<char, std::array<int, 5>> kFont = {
    {'0', {7, 5, 5, 5, 7}}, {'1', {2, 6, 2, 2, 7}}, {'2', {7, 1, 7, 4, 7}}, {'3', {7, 1, 7, 1, 7}},
    {'4', {5, 5, 7, 1, 1}}, {'5', {7, 4, 7, 1, 7}}, {'6', {7, 4, 7, 5, 7}}, {'7', {7, 1, 1, 1, 1}},
    {'8', {7, 5, 7, 5, 7}}, {'9', {7, 5, 7, 1, 7}}, {'.', {0, 0, 0, 0, 2}}, {'%', {5, 1, 2, 4, 5}},
    {'-', {0, 0, 7, 0, 0}}};

// W x H RGB pixels (white) and a depth buffer (-inf: nothing drawn; larger = nearer).
struct Canvas {
  int w, h;
  std::vector<std::uint8_t> rgb;
  std::vector<float> z;
  Canvas(int w_, int h_)
      : w(w_),
        h(h_),
        rgb(static_cast<std::size_t>(w_) * static_cast<std::size_t>(h_) * 3, 255),
        z(static_cast<std::size_t>(w_) * static_cast<std::size_t>(h_), -1e30f) {}
  // Sets pixel (x, y) to c (0..255 per channel, clamped); outside the canvas does nothing.
  void px(int x, int y, glm::vec3 c) {
    if (x < 0 || y < 0 || x >= w || y >= h) return;
    const std::size_t i =
        (static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)) *
        3;
    for (int k = 0; k < 3; ++k)
      rgb[i + static_cast<std::size_t>(k)] =
          static_cast<std::uint8_t>(std::clamp(c[k], 0.f, 255.f));
  }
  // Draws s (characters of kFont; others leave a gap) with its top-left at (x, y), each font
  // pixel scale x scale canvas pixels.
  void text(int x, int y, const std::string& s, int scale, glm::vec3 c = glm::vec3(0.f)) {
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
  // The canvas as PNG file bytes (empty when encoding failed).
  std::vector<std::uint8_t> png() const {
    std::vector<std::uint8_t> bytes;
    stbi_write_png_to_func(
        [](void* ctx, void* data, int n) {
          auto* b = static_cast<std::vector<std::uint8_t>*>(ctx);
          b->insert(b->end(), static_cast<std::uint8_t*>(data),
                    static_cast<std::uint8_t*>(data) + n);
        },
        &bytes, w, h, 3, rgb.data(), w * 3);
    return bytes;
  }
};

// Fills screen triangle (a, b, d) — x, y in pixels, z = depth, larger is nearer — clipped to
// pixels [x0, x1) x [y0, y1). For each pixel whose centre it covers and that is nearer than
// zbuf[y * stride + x], stores z there and calls plot(x, y, w0, w1, w2) with the barycentric
// weights of a, b, d. Degenerate (zero-area) triangles draw nothing.
template <class Plot>
void raster_triangle(glm::vec3 a, glm::vec3 b, glm::vec3 d, int x0, int y0, int x1, int y1,
                     float* zbuf, std::size_t stride, Plot&& plot) {
  const float area = (b.x - a.x) * (d.y - a.y) - (b.y - a.y) * (d.x - a.x);
  if (std::abs(area) < 1e-8f) return;
  const int minx = std::max(x0, static_cast<int>(std::floor(std::min({a.x, b.x, d.x}))));
  const int maxx = std::min(x1 - 1, static_cast<int>(std::ceil(std::max({a.x, b.x, d.x}))));
  const int miny = std::max(y0, static_cast<int>(std::floor(std::min({a.y, b.y, d.y}))));
  const int maxy = std::min(y1 - 1, static_cast<int>(std::ceil(std::max({a.y, b.y, d.y}))));
  for (int y = miny; y <= maxy; ++y)
    for (int x = minx; x <= maxx; ++x) {
      const float px = static_cast<float>(x) + 0.5f, py = static_cast<float>(y) + 0.5f;
      const float w0 = ((b.x - px) * (d.y - py) - (b.y - py) * (d.x - px)) / area;
      const float w1 = ((d.x - px) * (a.y - py) - (d.y - py) * (a.x - px)) / area;
      const float w2 = 1 - w0 - w1;
      if (w0 < 0 || w1 < 0 || w2 < 0) continue;
      const float z = w0 * a.z + w1 * b.z + w2 * d.z;
      float& zb = zbuf[static_cast<std::size_t>(y) * stride + static_cast<std::size_t>(x)];
      if (z <= zb) continue;
      zb = z;
      plot(x, y, w0, w1, w2);
    }
}

// Front view (+x right, +y up, +z toward the viewer) of `pos` in the box [x0, x0+size)^2,
// framed on lo/hi; colour per vertex (interpolated) times a Lambert shade.
inline void draw_front(Canvas& img, const Mesh& mesh, const std::vector<glm::vec3>& pos,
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
  for (const Triangle& tr : mesh.triangles) {
    raster_triangle(sp[tr[0]], sp[tr[1]], sp[tr[2]], x0, y0, x0 + size, y0 + size, img.z.data(),
                    static_cast<std::size_t>(img.w),
                    [&](int x, int y, float w0, float w1, float w2) {
                      img.px(x, y, w0 * col[tr[0]] + w1 * col[tr[1]] + w2 * col[tr[2]]);
                    });
  }
}

}  // namespace fapstream::bench
