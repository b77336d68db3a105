#include <gtest/gtest.h>

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <random>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fat_file.hpp"
#include "fapstream/common/files.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

const std::string kGolden = std::string(FAPSTREAM_SOURCE_DIR) + "/tests/common/golden/small.fat";

// Fixed content of the golden file: never change it without regenerating (see below).
Fat small_fat() {
  Fat fat;
  FatMeshEntry jaw;
  jaw.borders = {0, 512, 1024};
  jaw.vertices = {1, 3};
  jaw.displacements = {{0, -1, 0}, {0, -0.5f, 0.25f}, {0, -0.75f, 0}, {0.125f, -0.5f, 0}};
  fat.get_or_add(3).meshes.push_back(jaw);
  FatRigidEntry eye;
  eye.first_vertex = 4;
  eye.vertex_count = 2;
  eye.pivot = {1.5f, 2, 0.5f};
  eye.axis = {0, 1, 0};
  eye.angle_per_unit = 1;
  fat.get_or_add(23).rigids.push_back(eye);
  return fat;
}

Mesh small_mesh() {
  Mesh m;
  m.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}, {1.5f, 2, 1}, {1.5f, 2, 0.5f}};
  m.triangles = {{0, 1, 2}, {1, 3, 2}};
  m.submeshes = {{"skin", 0, 4, 0, 2}, {"left eye", 4, 2, 2, 0}};
  return m;
}

// Generation step, run by hand only: FAPSTREAM_WRITE_GOLDEN=1 tests_common
// --gtest_filter=FatGolden.*
TEST(FatGolden, WriteGoldenWhenAsked) {
  if (!std::getenv("FAPSTREAM_WRITE_GOLDEN"))
    GTEST_SKIP() << "set FAPSTREAM_WRITE_GOLDEN=1 to (re)write " << kGolden;
  write_fat(kGolden, small_fat(), 6);
}

TEST(FatBinary, MatchesGoldenBytes) {
  if (!std::filesystem::exists(kGolden)) FAIL() << "golden file missing: " << kGolden;
  const auto golden = read_binary_file(kGolden);
  const auto bytes = encode_fat(small_fat(), 6);
  EXPECT_EQ(bytes, golden);
  // Header by hand: "FATB", version 1, 6 vertices, 2 tables, then FAP 3 with 1 mesh entry.
  ASSERT_GE(bytes.size(), 24u);
  EXPECT_EQ(std::memcmp(bytes.data(), "FATB", 4), 0);
  EXPECT_EQ(
      (std::vector<std::uint8_t>(bytes.begin() + 4, bytes.begin() + 24)),
      (std::vector<std::uint8_t>{1, 0, 0, 0, 6, 0, 0, 0, 2, 0, 0, 0, 3, 0, 1, 0, 0, 0, 0, 0}));
  // 16 header + table 3 (8 + 4 + 12 + 4 + 8 + 48) + table 23 (8 + 36) + CRC 4.
  EXPECT_EQ(bytes.size(), 16u + 84u + 44u + 4u);
}

TEST(FatBinary, RoundTrip) {
  Fat fat = small_fat();
  fat.get_or_add(50);  // an empty table survives too
  const std::string path = testing_util::fresh_temp_dir() + "/f.fat";
  write_fat(path, fat, 6);
  std::uint32_t vc = 0;
  const Fat back = read_fat(path, &vc);
  EXPECT_EQ(vc, 6u);
  ASSERT_EQ(back.tables.size(), 3u);
  EXPECT_EQ(back.tables[0].fap, 3);
  EXPECT_EQ(back.tables[0].meshes[0].borders, fat.tables[0].meshes[0].borders);
  EXPECT_EQ(back.tables[0].meshes[0].vertices, fat.tables[0].meshes[0].vertices);
  EXPECT_EQ(back.tables[0].meshes[0].displacements, fat.tables[0].meshes[0].displacements);
  const FatRigidEntry& r = back.tables[1].rigids.at(0);
  EXPECT_EQ(r.first_vertex, 4u);
  EXPECT_EQ(r.pivot, glm::vec3(1.5f, 2, 0.5f));
  EXPECT_EQ(r.axis, glm::vec3(0, 1, 0));
  EXPECT_EQ(back.tables[2].fap, 50);
}

// Rewrites the CRC so that a deliberately edited body reaches the field checks.
std::vector<std::uint8_t> with_crc(std::vector<std::uint8_t> b);

TEST(FatBinary, CorruptAndTruncatedBytesGiveErrors) {
  const auto good = encode_fat(small_fat(), 6);
  expect_error([&] { decode_fat(std::span(good).first(10), "f.fat"); },
               "f.fat: offset 0: FAT file needs at least 20 bytes");
  auto bad = good;
  bad[1] = 'B';
  expect_error([&] { decode_fat(bad, "f.fat"); }, "offset 0: not a fapstream FAT file");
  bad = good;
  bad[40] ^= 0x10;
  expect_error([&] { decode_fat(bad, "f.fat"); }, "f.fat: offset 144: CRC-32 mismatch");
  // Every truncation fails cleanly (CRC or size), never crashes.
  for (std::size_t n = 0; n < good.size(); ++n)
    EXPECT_THROW(decode_fat(std::span(good).first(n), "t"), Error) << n;
  // Field checks behind a valid CRC.
  auto edit = [&](std::size_t at, std::vector<std::uint8_t> v) {
    auto b = std::vector<std::uint8_t>(good.begin(), good.end() - 4);
    for (std::size_t i = 0; i < v.size(); ++i) b[at + i] = v[i];
    return with_crc(b);
  };
  expect_error([&] { decode_fat(edit(4, {2}), "f.fat"); }, "f.fat: offset 4: FAT version 2");
  expect_error(
      [&] {
        decode_fat(edit(12, {0xFF, 0xFF, 0xFF, 0xFF}), "f.fat");
      },
      "offset 12: 4294967295 tables cannot fit");
  expect_error([&] { decode_fat(edit(16, {2}), "f.fat"); }, "offset 16: FAP number 2 not in 3..68");
  expect_error([&] { decode_fat(edit(22, {1}), "f.fat"); }, "offset 22: reserved field is not 0");
  expect_error(
      [&] {
        decode_fat(edit(24, {0xFF, 0xFF, 0xFF, 0x0F}), "f.fat");
      },
      "offset 24: 268435455 borders cannot fit");
  expect_error(
      [&] {
        decode_fat(edit(40, {0xFF, 0xFF, 0xFF, 0xFF}), "f.fat");
      },
      "offset 40: 4294967295 vertices cannot fit");
  expect_error(
      [&] { decode_fat(edit(44, {6}), "f.fat"); },
      "f.fat: offset 16: FAT table for FAP 3, mesh entry 0: vertex 6 out of range (6 vertices)");
  expect_error([&] { decode_fat(edit(28, {1}), "f.fat"); },
               "exactly one interval border must be 0");
  auto longer = std::vector<std::uint8_t>(good.begin(), good.end() - 4);
  longer.push_back(0);
  expect_error([&] { decode_fat(with_crc(longer), "f.fat"); }, "1 unexpected bytes before the CRC");
}

std::vector<std::uint8_t> with_crc(std::vector<std::uint8_t> b) {
  // Reuse the encoder's CRC by encoding an empty FAT is not possible for arbitrary bodies, so
  // compute CRC-32 (IEEE, reflected, as zlib) by hand here: an independent check of the writer.
  std::uint32_t crc = 0xFFFFFFFFu;
  for (std::uint8_t byte : b) {
    crc ^= byte;
    for (int k = 0; k < 8; ++k) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
  }
  crc ^= 0xFFFFFFFFu;
  for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(crc >> (8 * i)));
  return b;
}

TEST(FatBinary, HandWrittenCrcMatchesZlib) {
  const auto good = encode_fat(small_fat(), 6);
  EXPECT_EQ(with_crc(std::vector<std::uint8_t>(good.begin(), good.end() - 4)), good);
}

TEST(FatVrml, ExactTextForTinyCase) {
  const std::string want =
      "FaceDefTables {\n"
      "  fapID 3\n"
      "  highLevelSelect 1\n"
      "  faceDefMesh [\n"
      "    FaceDefMesh {\n"
      "      faceSceneGraphNode USE skin\n"
      "      intervalBorders [ 0 512 1024 ]\n"
      "      coordIndex [ 1 3 ]\n"
      "      displacements [ 0 -1 0, 0 -0.5 0.25, 0 -0.75 0, 0.125 -0.5 0 ]\n"
      "    }\n"
      "  ]\n"
      "  faceDefTransform [\n"
      "  ]\n"
      "}\n"
      "FaceDefTables {\n"
      "  fapID 23\n"
      "  highLevelSelect 1\n"
      "  faceDefMesh [\n"
      "  ]\n"
      "  faceDefTransform [\n"
      "    FaceDefTransform {\n"
      "      faceSceneGraphNode USE left_eye\n"
      "      fieldId 1\n"
      "      rotationDef 0 1 0 1\n"
      "      # rotation centre (Transform.center): 1.5 2 0.5\n"
      "    }\n"
      "  ]\n"
      "}\n";
  EXPECT_EQ(format_fat_vrml(small_fat(), small_mesh()), want);
}

TEST(FatVrml, EntrySpanningTwoSubMeshesIsSplitWithLocalIndices) {
  Fat fat;
  FatMeshEntry e;
  e.borders = {-1, 0};
  e.vertices = {5, 2};  // eye vertex first, then a skin vertex
  e.displacements = {{1, 0, 0}, {0, 2, 0}};
  fat.get_or_add(19).meshes.push_back(e);
  const std::string text = format_fat_vrml(fat, small_mesh());
  const auto skin = text.find(
      "USE skin\n      intervalBorders [ -1 0 ]\n      coordIndex [ 2 ]\n      displacements [ 0 2 "
      "0 ]");
  const auto eye = text.find(
      "USE left_eye\n      intervalBorders [ -1 0 ]\n      coordIndex [ 1 ]\n      displacements [ "
      "1 0 0 ]");
  EXPECT_NE(skin, std::string::npos) << text;
  EXPECT_NE(eye, std::string::npos) << text;
  EXPECT_LT(skin, eye);  // sub-mesh order
}

}  // namespace
}  // namespace fapstream

namespace fapstream {
namespace {

// Mutated bodies behind a valid CRC reach every field check: each must end in a clean
// Error or a valid FAT, never a crash or another exception type (run under ASan in CI).
TEST(FatBinary, RandomMutationsBehindValidCrc) {
  const auto good = encode_fat(small_fat(), 6);
  const std::vector<std::uint8_t> body(good.begin(), good.end() - 4);
  std::mt19937 rng(12345);
  int errors = 0, ok = 0;
  for (int i = 0; i < 3000; ++i) {
    auto b = body;
    const int edits = 1 + static_cast<int>(rng() % 3);
    for (int e = 0; e < edits; ++e) b[rng() % b.size()] = static_cast<std::uint8_t>(rng());
    try {
      std::uint32_t vc = 0;
      const Fat f = decode_fat(with_crc(b), "m", &vc);
      validate_fat(f, vc, "m");  // whatever decodes is valid for its stored count
      ++ok;
    } catch (const Error&) {
      ++errors;
    }
  }
  EXPECT_EQ(errors + ok, 3000);
  EXPECT_GT(errors, 1000);  // most single-byte edits break a count, a border or an index
}

}  // namespace
}  // namespace fapstream
