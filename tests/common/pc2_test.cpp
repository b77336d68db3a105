#include <gtest/gtest.h>

#include <cstring>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/pc2.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

PointCache sample_cache() {
  PointCache c;
  c.points = 2;
  c.start_frame = 1.f;
  c.sample_rate = 1.f;
  c.positions = {{1, 2, 3}, {4, 5, 6}, {7, 8, 9}, {-1, -2, -3.5f}, {0.25f, 0, 0}, {0, 0, 1e6f}};
  return c;
}

TEST(Pc2, LayoutAndRoundTrip) {
  const PointCache c = sample_cache();
  const auto bytes = encode_pc2(c);
  ASSERT_EQ(bytes.size(), 32u + 12u * 2 * 3);
  EXPECT_EQ(std::memcmp(bytes.data(), "POINTCACHE2\0", 12), 0);
  EXPECT_EQ(bytes[12], 1);  // version, little-endian
  EXPECT_EQ(bytes[16], 2);  // points
  EXPECT_EQ(bytes[28], 3);  // samples
  float x;
  std::memcpy(&x, bytes.data() + 32, 4);
  EXPECT_EQ(x, 1.f);
  const std::string path = testing_util::fresh_temp_dir() + "/c.pc2";
  write_pc2(path, c);
  const PointCache b = read_pc2(path);
  EXPECT_EQ(b.points, 2u);
  EXPECT_EQ(b.samples(), 3u);
  EXPECT_EQ(b.start_frame, 1.f);
  EXPECT_EQ(b.positions, c.positions);
  EXPECT_EQ(b.sample(2)[1], glm::vec3(0, 0, 1e6f));
}

TEST(Pc2, RejectsTruncatedAndInconsistentFiles) {
  const auto good = encode_pc2(sample_cache());
  auto cut = good;
  cut.pop_back();
  expect_error([&] { parse_pc2(cut, "c.pc2"); },
               "c.pc2: offset 103: file is 103 bytes, 2 points x 3 samples need 104");
  expect_error([&] { parse_pc2(std::span(good).first(20), "c.pc2"); },
               "c.pc2: offset 20: PC2 header needs 32 bytes");
  auto bad = good;
  bad[0] = 'X';
  expect_error([&] { parse_pc2(bad, "c.pc2"); }, "offset 0: not a PC2 file");
  bad = good;
  bad[12] = 2;
  expect_error([&] { parse_pc2(bad, "c.pc2"); }, "offset 12: PC2 version 2");
  bad = good;
  bad[19] = 0x80;  // negative points
  expect_error([&] { parse_pc2(bad, "c.pc2"); }, "offset 16: negative point count");
  bad = good;
  bad[28] = 0xFF;
  bad[29] = 0xFF;
  bad[30] = 0xFF;
  bad[31] = 0x7F;  // 2^31-1 samples: size check, no allocation
  expect_error([&] { parse_pc2(bad, "c.pc2"); }, "need 51539607560");
  PointCache odd = sample_cache();
  odd.positions.pop_back();
  EXPECT_THROW(encode_pc2(odd), Error);
}

std::vector<std::uint8_t> be32(std::initializer_list<std::uint32_t> words) {
  std::vector<std::uint8_t> out;
  for (std::uint32_t w : words)
    for (int i = 3; i >= 0; --i) out.push_back(static_cast<std::uint8_t>(w >> (8 * i)));
  return out;
}

std::uint32_t fbits(float f) {
  std::uint32_t u;
  std::memcpy(&u, &f, 4);
  return u;
}

TEST(Mdd, BigEndianFramesAndPoints) {
  const auto bytes = be32({2, 1, fbits(0.f), fbits(0.04f), fbits(1), fbits(2), fbits(3), fbits(-1),
                           fbits(0.5f), fbits(9)});
  const PointCache c = parse_mdd(bytes, "a.mdd");
  EXPECT_EQ(c.points, 1u);
  EXPECT_EQ(c.samples(), 2u);
  EXPECT_EQ(c.sample(0)[0], glm::vec3(1, 2, 3));
  EXPECT_EQ(c.sample(1)[0], glm::vec3(-1, 0.5f, 9));
  const std::vector<std::uint8_t> cut(bytes.begin(), bytes.end() - 4);
  expect_error([&] { parse_mdd(cut, "a.mdd"); },
               "a.mdd: offset 36: file is 36 bytes, 2 frames x 1 points need 40");
  expect_error([&] { parse_mdd(std::span(bytes).first(6), "a.mdd"); },
               "a.mdd: offset 4: MDD point count");
}

}  // namespace
}  // namespace fapstream
