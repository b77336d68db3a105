#include <gtest/gtest.h>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fapu.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/files.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

TEST(FdpMap, ParsesCommentsBlankLinesAndCrlf) {
  const FdpMap m =
      parse_fdp_map("# header\r\n\r\n2.1 10\r\n  3.5\t7   # left pupil\n9.15 0\n", "t.fdp", 11);
  ASSERT_EQ(m.points.size(), 3u);
  EXPECT_EQ(m.points[0].first.str(), "2.1");
  EXPECT_EQ(m.points[0].second, 10u);
  EXPECT_EQ(m.points[1].first.str(), "3.5");
  EXPECT_EQ(m.points[1].second, 7u);
  EXPECT_EQ(m.vertex("9.15"), 0u);
  EXPECT_EQ(m.vertex("2.2"), std::nullopt);
  EXPECT_EQ(m.vertex("nonsense"), std::nullopt);
}

TEST(FdpMap, MalformedLinesGiveFileLineErrors) {
  expect_error([] { parse_fdp_map("2.1 1\n2.1\n", "a.fdp"); },
               "a.fdp:2: expected '<fdp-id> <vertex-index>'");
  expect_error([] { parse_fdp_map("2.1 1 2\n", "a.fdp"); }, "a.fdp:1:");
  expect_error([] { parse_fdp_map("\n\n2.15 1\n", "a.fdp"); },
               "a.fdp:3: '2.15' is not one of the 84");
  expect_error([] { parse_fdp_map("2.1 -1\n", "a.fdp"); }, "a.fdp:1: '-1' is not a vertex index");
  expect_error([] { parse_fdp_map("2.1 1x\n", "a.fdp"); }, "a.fdp:1: '1x'");
  expect_error([] { parse_fdp_map("2.1 1\n3.5 2\n2.1 3\n", "a.fdp"); },
               "a.fdp:3: point 2.1 repeated (first on line 1)");
  expect_error([] { parse_fdp_map("2.1 5\n", "a.fdp", 5); },
               "a.fdp:1: vertex index 5 out of range (mesh has 5 vertices)");
  EXPECT_NO_THROW(parse_fdp_map("2.1 4\n", "a.fdp", 5));
  EXPECT_NO_THROW(parse_fdp_map("2.1 400000\n", "a.fdp", 0));  // 0 = no range check
}

TEST(FdpMap, SetAndRoundTripThroughFile) {
  FdpMap m;
  m.set(*FdpId::parse("7.1"), 3);
  m.set(*FdpId::parse("11.6"), 99);
  m.set(*FdpId::parse("7.1"), 4);  // replace keeps the position
  ASSERT_EQ(m.points.size(), 2u);
  EXPECT_EQ(m.points[0].second, 4u);
  const std::string path = testing_util::fresh_temp_dir() + "/face.fdp";
  write_fdp_map(path, m);
  const FdpMap back = read_fdp_map(path, 100);
  EXPECT_EQ(back.points, m.points);
  EXPECT_EQ(format_fdp_map(m),
            "# fapstream FDP map: <fdp-id> <0-based vertex index>\n7.1 4\n11.6 99\n");
}

TEST(FdpPositions, LooksUpAndChecksRange) {
  FdpMap m;
  m.set(*FdpId::parse("2.1"), 1);
  const std::vector<glm::vec3> pos = {{0, 0, 0}, {1, 2, 3}};
  const FdpPositions p = fdp_positions(m, pos);
  ASSERT_TRUE(p.get("2.1"));
  EXPECT_EQ(*p.get("2.1"), glm::vec3(1, 2, 3));
  EXPECT_FALSE(p.get("2.2"));
  m.set(*FdpId::parse("2.2"), 2);
  expect_error([&] { fdp_positions(m, pos); }, "point 2.2 is vertex 2 but the mesh has 2 vertices");
}

// A hand-built face with known distances (model units = mm).
FdpPositions known_face() {
  FdpPositions p;
  auto add = [&](const char* id, glm::vec3 v) { p.points.emplace_back(*FdpId::parse(id), v); };
  add("3.5", {32, 40, 20});   // left pupil (face's left = +x)
  add("3.6", {-30, 42, 20});  // right pupil
  add("3.1", {32, 46, 21});   // left upper lid
  add("3.3", {32, 34, 21});   // left lower lid: IRISD0 left = 12
  add("9.15", {0, 0, 30});
  add("2.2", {0, -16, 28});
  add("8.3", {25, -18, 22});
  add("8.4", {-25, -18, 22});
  return p;
}

TEST(Fapu, ComputesFromKnownFace) {
  FdpPositions p = known_face();
  FapuValues f = compute_fapus(p);
  EXPECT_DOUBLE_EQ(f.ES0, 62.0);
  EXPECT_DOUBLE_EQ(f.IRISD0, 12.0);
  EXPECT_DOUBLE_EQ(f.ENS0, 41.0);  // mean(40, 42) - 0
  EXPECT_DOUBLE_EQ(f.MNS0, 16.0);
  EXPECT_DOUBLE_EQ(f.MW0, 50.0);
  EXPECT_DOUBLE_EQ(f.unit(Fapu::kES), 62.0 / 1024);
  EXPECT_DOUBLE_EQ(f.unit(Fapu::kAU), 1e-5);
  EXPECT_DOUBLE_EQ(f.unit(Fapu::kNone), 0.0);
  EXPECT_DOUBLE_EQ(f.unit_of_fap(3), 16.0 / 1024);   // open_jaw: MNS
  EXPECT_DOUBLE_EQ(f.unit_of_fap(19), 12.0 / 1024);  // close_t_l_eyelid: IRISD
  EXPECT_DOUBLE_EQ(f.unit_of_fap(53), 50.0 / 1024);  // MW
  // The right eye, when present, is averaged in: (12 + 10) / 2.
  p.points.emplace_back(*FdpId::parse("3.2"), glm::vec3(-30, 47, 21));
  p.points.emplace_back(*FdpId::parse("3.4"), glm::vec3(-30, 37, 21));
  EXPECT_DOUBLE_EQ(compute_fapus(p).IRISD0, 11.0);
}

TEST(Fapu, NamesEveryMissingPoint) {
  FdpPositions p = known_face();
  std::erase_if(p.points,
                [](const auto& e) { return e.first.str() == "3.5" || e.first.str() == "9.15"; });
  expect_error([&] { compute_fapus(p); },
               "FAPU: missing FDPs 3.5, 9.15 (needed for ES0, ENS0, MNS0)");
}

TEST(Fapu, RejectsNonPositiveDistance) {
  FdpPositions p = known_face();
  for (auto& [id, v] : p.points)
    if (id.str() == "8.3" || id.str() == "8.4") v.x = -v.x;  // mirrored face
  expect_error([&] { compute_fapus(p); }, "MW0 (8.3.x - 8.4.x) = -50");
}

}  // namespace
}  // namespace fapstream
