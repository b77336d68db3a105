// A small software renderer for the pictures fapstream writes without a GPU or a display
// (the encoder's DIR/fdp.png, the benches' heat maps and retargeting frames): an RGB + depth
// canvas, a 3x5 digit font, one z-buffered triangle rasteriser, a front view, PNG encoding.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/mesh.hpp"

namespace fapstream {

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
  // Draws s (the characters "0123456789.%-"; others leave a gap) with its top-left at (x, y),
  // each font pixel scale x scale canvas pixels.
  void text(int x, int y, const std::string& s, int scale, glm::vec3 c = glm::vec3(0.f));
  // The canvas as PNG file bytes (empty when encoding failed).
  std::vector<std::uint8_t> png() const;
};

// Fills screen triangle (a, b, d) (x, y in pixels, z = depth, larger is nearer) clipped to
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

// Front view (+x right, +y up, +z toward the viewer) of `pos` (model units) in the square
// [x0, x0 + size) x [y0, y0 + size) of img, framed on the box lo..hi; `colour` per vertex
// (0..255, interpolated) times a Lambert shade.
void draw_front(Canvas& img, const Mesh& mesh, const std::vector<glm::vec3>& pos,
                const std::vector<glm::vec3>& colour, int x0, int y0, int size, glm::vec3 lo,
                glm::vec3 hi);

}  // namespace fapstream
