// The one triangle rasteriser of the benches' software renderers (bench_facecap_fdp_tool's FDP
// pictures, bench_rate_distortion's heat maps): pictures without a GPU or a display.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>

#include <glm/vec3.hpp>

namespace fapstream::bench {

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

}  // namespace fapstream::bench
