// PC2 point caches (3ds Max / Blender), little-endian; layout in shared/formats.md.
#pragma once
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

namespace fapstream {

struct PointCache {
  std::uint32_t points = 0;
  float start_frame = 0.f;
  float sample_rate = 1.f;           // frames per sample, not per second
  std::vector<glm::vec3> positions;  // samples x points, sample-major
  std::uint32_t samples() const {
    return points ? static_cast<std::uint32_t>(positions.size() / points) : 0;
  }
  std::span<const glm::vec3> sample(std::uint32_t s) const {
    return {positions.data() + std::size_t{s} * points, points};
  }
};

// Throws Error("<source>: offset N: <reason>") on a bad magic, version, negative counts, or a
// size that is not 32 + 12 x points x samples.
PointCache parse_pc2(std::span<const std::uint8_t> bytes, std::string_view source);
PointCache read_pc2(const std::string& path);
std::vector<std::uint8_t> encode_pc2(const PointCache& cache);
void write_pc2(const std::string& path, const PointCache& cache);  // atomic

// MDD (big-endian, LightWave / Blender): frames, points, times, positions.
PointCache parse_mdd(std::span<const std::uint8_t> bytes, std::string_view source);

}  // namespace fapstream
