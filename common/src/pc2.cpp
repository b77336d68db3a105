#include "fapstream/common/pc2.hpp"

#include <cstring>
#include <string>

#include "byte_io.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"

namespace fapstream {
namespace {

constexpr char kMagic[12] = {'P', 'O', 'I', 'N', 'T', 'C', 'A', 'C', 'H', 'E', '2', '\0'};
constexpr std::size_t kHeader = 32;

}  // namespace

PointCache parse_pc2(std::span<const std::uint8_t> data, std::string_view source) {
  if (data.size() < kHeader)
    fail_at_offset(source, data.size(),
                   "PC2 header needs 32 bytes, file has " + std::to_string(data.size()));
  if (std::memcmp(data.data(), kMagic, sizeof kMagic) != 0)
    fail_at_offset(source, 0, "not a PC2 file (magic is not POINTCACHE2)");
  bytes::Reader r(data, source);
  r.need(12, "magic");
  for (int i = 0; i < 3; ++i) r.u32("magic");
  const std::int32_t version = r.i32("version");
  if (version != 1) r.fail(12, "PC2 version " + std::to_string(version) + ", expected 1");
  const std::int32_t points = r.i32("points");
  if (points < 0) r.fail(16, "negative point count " + std::to_string(points));
  PointCache c;
  c.points = static_cast<std::uint32_t>(points);
  c.start_frame = r.f32("start frame");
  c.sample_rate = r.f32("sample rate");
  const std::int32_t samples = r.i32("samples");
  if (samples < 0) r.fail(28, "negative sample count " + std::to_string(samples));
  // Both counts are < 2^31, so the product below fits in 64 bits.
  const std::uint64_t want = kHeader + 12ull * std::uint64_t(points) * std::uint64_t(samples);
  if (want != data.size())
    r.fail(data.size(), "file is " + std::to_string(data.size()) + " bytes, " +
                            std::to_string(points) + " points x " + std::to_string(samples) +
                            " samples need " + std::to_string(want));
  c.positions.resize(std::size_t(points) * std::size_t(samples));
  for (auto& p : c.positions) {
    p.x = r.f32("position");
    p.y = r.f32("position");
    p.z = r.f32("position");
  }
  return c;
}

PointCache read_pc2(const std::string& path) { return parse_pc2(read_binary_file(path), path); }

std::vector<std::uint8_t> encode_pc2(const PointCache& c) {
  if (c.points == 0 ? !c.positions.empty() : c.positions.size() % c.points != 0)
    throw Error("encode_pc2: " + std::to_string(c.positions.size()) +
                " positions is not a multiple of " + std::to_string(c.points) + " points");
  if (c.points > 0x7FFFFFFFu || c.samples() > 0x7FFFFFFFu)
    throw Error("encode_pc2: counts exceed int32");
  bytes::Writer w;
  w.out.reserve(kHeader + 12 * c.positions.size());
  w.raw(std::string_view(kMagic, sizeof kMagic));
  w.i32(1);
  w.i32(static_cast<std::int32_t>(c.points));
  w.f32(c.start_frame);
  w.f32(c.sample_rate);
  w.i32(static_cast<std::int32_t>(c.samples()));
  for (const auto& p : c.positions) {
    w.f32(p.x);
    w.f32(p.y);
    w.f32(p.z);
  }
  return std::move(w.out);
}

void write_pc2(const std::string& path, const PointCache& cache) {
  write_file_atomic(path, encode_pc2(cache));
}

PointCache parse_mdd(std::span<const std::uint8_t> data, std::string_view source) {
  bytes::Reader r(data, source, /*big_endian=*/true);
  const std::int32_t frames = r.i32("MDD frame count");
  const std::int32_t points = r.i32("MDD point count");
  if (frames < 0) r.fail(0, "negative frame count " + std::to_string(frames));
  if (points < 0) r.fail(4, "negative point count " + std::to_string(points));
  const std::uint64_t want =
      8 + 4ull * std::uint64_t(frames) + 12ull * std::uint64_t(frames) * std::uint64_t(points);
  if (want != data.size())
    r.fail(data.size(), "file is " + std::to_string(data.size()) + " bytes, " +
                            std::to_string(frames) + " frames x " + std::to_string(points) +
                            " points need " + std::to_string(want));
  PointCache c;
  c.points = static_cast<std::uint32_t>(points);
  // MDD stores a time per frame; frames are taken as consecutive samples from frame 0.
  for (std::int32_t i = 0; i < frames; ++i) r.f32("time");
  c.positions.resize(std::size_t(frames) * std::size_t(points));
  for (auto& p : c.positions) {
    p.x = r.f32("position");
    p.y = r.f32("position");
    p.z = r.f32("position");
  }
  return c;
}

}  // namespace fapstream
