// DIR/fdp.png (fdp_auto.hpp): a small software rasteriser (flat-shaded z-buffer, orthographic),
// so the encoder draws its FDP picture without OpenGL or a display.
#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <map>
#include <string>
#include <vector>

#include <glm/geometric.hpp>

#include <stb_image_write.h>  // Debian libstb: the implementation is in libstb

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/fdp_auto.hpp"

namespace fapstream {
namespace {

// 3x5 glyphs for the labels ("3.5"): rows top to bottom, 3 bits each.
const std::map<char, std::array<int, 5>> kFont = {
    {'0', {7, 5, 5, 5, 7}}, {'1', {2, 6, 2, 2, 7}}, {'2', {7, 1, 7, 4, 7}}, {'3', {7, 1, 7, 1, 7}},
    {'4', {5, 5, 7, 1, 1}}, {'5', {7, 4, 7, 1, 7}}, {'6', {7, 4, 7, 5, 7}}, {'7', {7, 1, 1, 1, 1}},
    {'8', {7, 5, 7, 5, 7}}, {'9', {7, 5, 7, 1, 7}}, {'.', {0, 0, 0, 0, 2}}};

struct Canvas {
  int w, h;
  std::vector<std::uint8_t> rgb;
  std::vector<float> z;
  Canvas(int w_, int h_)
      : w(w_),
        h(h_),
        rgb(static_cast<std::size_t>(w_) * static_cast<std::size_t>(h_) * 3, 255),
        z(static_cast<std::size_t>(w_) * static_cast<std::size_t>(h_), -1e30f) {}
  void px(int x, int y, glm::vec3 c) {
    if (x < 0 || y < 0 || x >= w || y >= h) return;
    const std::size_t i =
        (static_cast<std::size_t>(y) * static_cast<std::size_t>(w) + static_cast<std::size_t>(x)) *
        3;
    for (int k = 0; k < 3; ++k)
      rgb[i + static_cast<std::size_t>(k)] =
          static_cast<std::uint8_t>(std::clamp(c[k], 0.f, 255.f));
  }
  void text(int x, int y, const std::string& s, int scale, glm::vec3 c) {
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
};

// Fills the screen triangle (x, y in pixels, z larger = nearer) inside the viewport.
template <class Plot>
void raster(glm::vec3 a, glm::vec3 b, glm::vec3 d, int x0, int y0, int x1, int y1, Canvas& img,
            Plot&& plot) {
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
      float& zb = img.z[static_cast<std::size_t>(y) * static_cast<std::size_t>(img.w) +
                        static_cast<std::size_t>(x)];
      if (z <= zb) continue;
      zb = z;
      plot(x, y);
    }
}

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
    raster(a, b, d, vp.x0, vp.y0, vp.x0 + vp.w, vp.y0 + vp.h, img,
           [&](int x, int y) { img.px(x, y, rgb); });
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
  std::vector<std::uint8_t> bytes;
  stbi_write_png_to_func(
      [](void* ctx, void* data, int n) {
        auto* b = static_cast<std::vector<std::uint8_t>*>(ctx);
        b->insert(b->end(), static_cast<std::uint8_t*>(data), static_cast<std::uint8_t*>(data) + n);
      },
      &bytes, img.w, img.h, 3, img.rgb.data(), img.w * 3);
  if (bytes.empty()) throw Error("fdp.png: PNG encoding failed");
  return bytes;
}

}  // namespace fapstream
