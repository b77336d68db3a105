// Shared between builtin_face*.cpp only: what the geometry tells the rig builder.
#pragma once
#include <array>
#include <cstdint>
#include <span>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/builtin_face.hpp"

namespace fapstream::builtin_detail {

// Per skin vertex: which side of the mouth slit / eye slit it is on.
struct SkinInfo {
  bool mouth_lower = false;  // below the lip line (rows under it, or a lower-lip copy)
  std::int8_t eye = -1;      // -1 outside both eye regions, 0 left, 1 right
  bool eye_upper = false;    // in an eye region: above the eye slit (or an upper-lid vertex)
  float eye_u = 0.f;         // in an eye region: -1 (inner corner) .. 1 (outer corner)
  float eye_v = 0.f;         // in an eye region: signed distance from the margin, 0 at it,
                             // 1 at the edge of the lid region
};

struct Geometry {
  std::vector<SkinInfo> info;             // skin vertices only
  float mouth_y = 0.f;                    // height of the lip line (2.2)
  float mouth_inner_x = 0.f;              // |x| of the inner lip corners
  float mouth_outer_x = 0.f;              // |x| of the outer lip corners
  std::array<float, 2> eye_half_width{};  // |x| from eye centre to the corners
};

// Fills face.rig and face.supported_faps from the built mesh, FDPs and FAPUs.
void build_rig(BuiltinFace& face, const Geometry& g);
// Adds FAP `fap`'s displacement field at `value` to `out` (skin FAPs; no-op for the others).
void add_field(const BuiltinFace& face, int fap, float value, std::span<glm::vec3> out);
// Fills face.model.fat by sampling the rig (needs build_rig first).
void build_fat(BuiltinFace& face);

// splitmix64: fixed across libraries and platforms, unlike std::*_distribution.
struct SplitMix {
  std::uint64_t s;
  explicit SplitMix(std::uint64_t seed) : s(seed) {}
  std::uint64_t next() {
    std::uint64_t z = (s += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
  }
  double uniform() { return double(next() >> 11) * (1.0 / 9007199254740992.0); }  // [0,1)
  double range(double a, double b) { return a + (b - a) * uniform(); }
  double sym() { return range(-1.0, 1.0); }
};

inline double smooth01(double t) {
  if (t <= 0) return 0;
  if (t >= 1) return 1;
  return t * t * (3 - 2 * t);
}

}  // namespace fapstream::builtin_detail
