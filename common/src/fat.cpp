#include "fapstream/common/fat.hpp"

#include <algorithm>
#include <cmath>
#include <limits>
#include <string>

#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"

namespace fapstream {
namespace {

// Weight of interval k for value P: the signed length of the overlap of [min(0,P), max(0,P)]
// with the interval, the two end intervals extended to infinity. This is the standard's rule
// (full width for intervals between 0 and P, partial for the one holding P) written as the
// integral of a piecewise-constant D from 0 to P, which also gives linear extrapolation.
double interval_weight(std::span<const std::int32_t> borders, std::size_t k, double p) {
  const std::size_t n = borders.size() - 1;
  const double inf = std::numeric_limits<double>::infinity();
  const double lo = k == 0 ? -inf : borders[k];
  const double hi = k + 1 == n ? inf : borders[k + 1];
  if (p >= 0) {
    const double a = std::max(lo, 0.0), b = std::min(hi, p);
    return b > a ? b - a : 0.0;
  }
  const double a = std::max(lo, p), b = std::min(hi, 0.0);
  return b > a ? -(b - a) : 0.0;
}

bool finite(glm::vec3 v) { return std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z); }

}  // namespace

const FatTable* Fat::find(int fap) const {
  auto it = std::lower_bound(tables.begin(), tables.end(), fap,
                             [](const FatTable& t, int f) { return t.fap < f; });
  return it != tables.end() && it->fap == fap ? &*it : nullptr;
}

FatTable& Fat::get_or_add(int fap) {
  auto it = std::lower_bound(tables.begin(), tables.end(), fap,
                             [](const FatTable& t, int f) { return t.fap < f; });
  if (it != tables.end() && it->fap == fap) return *it;
  FatTable t;
  t.fap = fap;
  return *tables.insert(it, std::move(t));
}

FatRange fat_range(const FatTable& table) {
  FatRange r;
  r.fap = table.fap;
  for (const FatMeshEntry& m : table.meshes) {
    if (m.borders.size() < 2) continue;
    r.lo = r.covered ? std::min(r.lo, m.borders.front()) : m.borders.front();
    r.hi = r.covered ? std::max(r.hi, m.borders.back()) : m.borders.back();
    r.covered = true;
  }
  return r;
}

FatRangeCounter::FatRangeCounter(const Fat& fat) {
  for (const FatTable& t : fat.tables)
    if (const FatRange r = fat_range(t); r.covered) ranges_.push_back(r);
  count_.assign(ranges_.size(), 0);
}

bool FatRangeCounter::add(const FapFrame& frame) {
  bool outside = false;
  for (std::size_t i = 0; i < ranges_.size(); ++i)
    if (frame.has(ranges_[i].fap) && !ranges_[i].contains(frame.get(ranges_[i].fap))) {
      ++count_[i];
      outside = true;
    }
  frames_outside_ += outside;
  return outside;
}

std::pair<int, std::uint64_t> FatRangeCounter::most_often() const {
  std::pair<int, std::uint64_t> best{0, 0};
  for (std::size_t i = 0; i < ranges_.size(); ++i)
    if (count_[i] > best.second) best = {ranges_[i].fap, count_[i]};
  return best;
}

FapRangeMap::FapRangeMap(const Fat& source, const Fat& target) {
  pos_.fill(1.f);
  neg_.fill(1.f);
  for (const FatTable& t : target.tables) {
    // Eyeball yaw and pitch (23-26) are angles (AU), the same gaze on every head: scaling them
    // by the heads' fitted ranges (their training grids) turned the eyes wrong (bench_retarget
    // --map-eyes 0: Face Cap -> RPM 0.409 -> 0.337, RPM -> Face Cap 0.498 -> 0.460).
    if (t.fap >= 23 && t.fap <= 26) continue;
    const FatTable* s = source.find(t.fap);
    if (!s) continue;
    const FatRange a = fat_range(*s), b = fat_range(t);
    if (!a.covered || !b.covered) continue;
    const std::size_t i = static_cast<std::size_t>(t.fap - 1);
    if (a.hi > 0 && b.hi > 0) pos_[i] = static_cast<float>(b.hi) / static_cast<float>(a.hi);
    if (a.lo < 0 && b.lo < 0) neg_[i] = static_cast<float>(b.lo) / static_cast<float>(a.lo);
  }
}

void FapRangeMap::apply(FapFrame& frame) const {
  for (int fap = 1; fap <= kNumFaps; ++fap)
    if (frame.has(fap)) {
      const float v = frame.get(fap);
      frame.set(fap, v * gain(fap, v > 0));
    }
}

float FapRangeMap::gain(int fap, bool positive) const {
  if (fap < 1 || fap > kNumFaps) return 1.f;
  const std::size_t i = static_cast<std::size_t>(fap - 1);
  return positive ? pos_[i] : neg_[i];
}

void validate_fat(const Fat& fat, std::size_t vertex_count, std::string_view source) {
  int prev = 0;
  // Uniqueness by sorting a copy: costs O(M log M) per entry and never allocates by
  // vertex_count, which may come from an untrusted file.
  std::vector<std::uint32_t> sorted;
  for (const FatTable& t : fat.tables) {
    const std::string who = "FAT table for FAP " + std::to_string(t.fap);
    if (t.fap < 3 || t.fap > kNumFaps) fail_at(source, 0, who + ": FAP number not in 3..68");
    if (t.fap == prev) fail_at(source, 0, who + ": FAP repeated");
    if (t.fap < prev) fail_at(source, 0, who + ": tables not in ascending FAP order");
    prev = t.fap;
    for (std::size_t e = 0; e < t.meshes.size(); ++e) {
      const FatMeshEntry& m = t.meshes[e];
      const std::string we = who + ", mesh entry " + std::to_string(e);
      if (m.borders.size() < 2) fail_at(source, 0, we + ": needs at least 2 interval borders");
      int zeros = 0;
      for (std::size_t i = 0; i < m.borders.size(); ++i) {
        zeros += m.borders[i] == 0;
        if (i > 0 && m.borders[i] <= m.borders[i - 1])
          fail_at(source, 0, we + ": interval borders not strictly ascending");
      }
      if (zeros != 1) fail_at(source, 0, we + ": exactly one interval border must be 0");
      const std::size_t n = m.intervals();
      if (m.displacements.size() != m.vertices.size() * n)
        fail_at(source, 0,
                we + ": " + std::to_string(m.displacements.size()) + " displacements for " +
                    std::to_string(m.vertices.size()) + " vertices x " + std::to_string(n) +
                    " intervals");
      for (std::uint32_t v : m.vertices)
        if (v >= vertex_count)
          fail_at(source, 0,
                  we + ": vertex " + std::to_string(v) + " out of range (" +
                      std::to_string(vertex_count) + " vertices)");
      sorted.assign(m.vertices.begin(), m.vertices.end());
      std::sort(sorted.begin(), sorted.end());
      if (auto dup = std::adjacent_find(sorted.begin(), sorted.end()); dup != sorted.end())
        fail_at(source, 0, we + ": vertex " + std::to_string(*dup) + " repeated");
      for (const glm::vec3& d : m.displacements)
        if (!finite(d)) fail_at(source, 0, we + ": displacement is not finite");
    }
    for (std::size_t e = 0; e < t.rigids.size(); ++e) {
      const FatRigidEntry& r = t.rigids[e];
      const std::string we = who + ", rigid entry " + std::to_string(e);
      if (std::uint64_t{r.first_vertex} + r.vertex_count > vertex_count)
        fail_at(source, 0,
                we + ": vertex range " + std::to_string(r.first_vertex) + " + " +
                    std::to_string(r.vertex_count) + " exceeds " + std::to_string(vertex_count) +
                    " vertices");
      if (!finite(r.pivot) || !finite(r.axis) || !std::isfinite(r.angle_per_unit))
        fail_at(source, 0, we + ": pivot, axis or angle is not finite");
      if (std::abs(glm::length(r.axis) - 1.f) > 1e-3f)
        fail_at(source, 0, we + ": axis is not a unit vector");
    }
  }
}

void fat_interval_weights(std::span<const std::int32_t> borders, float value, std::span<float> w) {
  if (borders.size() < 2) return;
  const std::size_t n = std::min(w.size(), borders.size() - 1);
  for (std::size_t k = 0; k < n; ++k) w[k] = static_cast<float>(interval_weight(borders, k, value));
}

glm::vec3 fat_eval(const FatMeshEntry& entry, std::size_t m, float value, double fapu_unit) {
  const std::size_t n = entry.intervals();
  if (n == 0 || value == 0.f) return glm::vec3(0.f);
  // Accumulate in double: weights reach ~1e3 and many slots may add up.
  double dx = 0, dy = 0, dz = 0;
  const glm::vec3* d = entry.displacements.data() + m * n;
  for (std::size_t k = 0; k < n; ++k) {
    const double w = interval_weight(entry.borders, k, value);
    if (w == 0) continue;
    dx += w * d[k].x;
    dy += w * d[k].y;
    dz += w * d[k].z;
  }
  return glm::vec3(static_cast<float>(dx * fapu_unit), static_cast<float>(dy * fapu_unit),
                   static_cast<float>(dz * fapu_unit));
}

glm::mat3 axis_angle(glm::vec3 axis, float angle) {
  // Rodrigues: R = cI + s[a]x + (1-c) a a^T. glm is column-major: m[col][row].
  const double c = std::cos(double(angle)), s = std::sin(double(angle)), t = 1 - c;
  const double x = axis.x, y = axis.y, z = axis.z;
  glm::mat3 r;
  r[0][0] = float(c + t * x * x);
  r[0][1] = float(t * x * y + s * z);
  r[0][2] = float(t * x * z - s * y);
  r[1][0] = float(t * x * y - s * z);
  r[1][1] = float(c + t * y * y);
  r[1][2] = float(t * y * z + s * x);
  r[2][0] = float(t * x * z + s * y);
  r[2][1] = float(t * y * z - s * x);
  r[2][2] = float(c + t * z * z);
  return r;
}

glm::mat3 head_rotation(float pitch_au, float yaw_au, float roll_au) {
  const float k = static_cast<float>(kAngleUnit);
  return axis_angle({0.f, 1.f, 0.f}, yaw_au * k) * axis_angle({1.f, 0.f, 0.f}, pitch_au * k) *
         axis_angle({0.f, 0.f, 1.f}, roll_au * k);
}

}  // namespace fapstream
