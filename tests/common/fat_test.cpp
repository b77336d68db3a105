#include <gtest/gtest.h>

#include <cmath>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fat.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

const std::vector<std::int32_t> kBorders = {-1000, -400, 0, 500, 1000};

std::vector<float> weights(float p) {
  std::vector<float> w(4, -99.f);
  fat_interval_weights(kBorders, p, w);
  return w;
}

TEST(FatWeights, WorkedExample) {
  EXPECT_EQ(weights(700), (std::vector<float>{0, 0, 500, 200}));
  EXPECT_EQ(weights(300), (std::vector<float>{0, 0, 300, 0}));
  EXPECT_EQ(weights(-700), (std::vector<float>{-300, -400, 0, 0}));
  EXPECT_EQ(weights(0), (std::vector<float>{0, 0, 0, 0}));
  EXPECT_EQ(weights(500), (std::vector<float>{0, 0, 500, 0}));
  EXPECT_EQ(weights(-400), (std::vector<float>{0, -400, 0, 0}));
}

// The fitted range of a table is its outermost borders over all mesh entries; a rigid-only
// table has none; the counter counts frames, and the FAP most often outside.
TEST(FatRange, OutermostBordersAndFramesOutside) {
  Fat fat;
  FatMeshEntry a, b;
  a.borders = {0, 100, 300};  // a FAP only ever seen positive
  b.borders = {-50, 0, 200};
  fat.get_or_add(3).meshes = {a, b};
  fat.get_or_add(23).rigids.push_back(FatRigidEntry{});
  const FatRange r3 = fat_range(*fat.find(3));
  EXPECT_TRUE(r3.covered);
  EXPECT_EQ(r3.lo, -50);
  EXPECT_EQ(r3.hi, 300);
  EXPECT_TRUE(r3.contains(-50.f));
  EXPECT_TRUE(r3.contains(300.f));
  EXPECT_TRUE(
      r3.contains(300.4f));  // a fraction that rounds into the range (fitted on whole units)
  EXPECT_TRUE(r3.contains(-50.5f));
  EXPECT_FALSE(r3.contains(300.6f));
  EXPECT_FALSE(r3.contains(-51.f));
  EXPECT_FALSE(fat_range(*fat.find(23)).covered);
  EXPECT_TRUE(fat_range(*fat.find(23)).contains(1e6f));

  FatRangeCounter counter(fat);
  FapFrame in, out, absent;
  in.set(3, 250.f);
  out.set(3, 400.f);
  out.set(23, 99999.f);     // rigid only: never outside
  absent.set(23, 99999.f);  // FAP 3 absent: not outside
  EXPECT_FALSE(counter.add(in));
  EXPECT_TRUE(counter.add(out));
  EXPECT_FALSE(counter.add(absent));
  EXPECT_TRUE(counter.add(out));
  EXPECT_EQ(counter.frames_outside(), 2u);
  EXPECT_EQ(counter.most_often(), (std::pair<int, std::uint64_t>{3, 2}));
  EXPECT_EQ(FatRangeCounter(Fat{}).most_often(), (std::pair<int, std::uint64_t>{0, 0}));
}

// Each side of a FAP scales from the source's fitted range to the target's; a side either FAT
// never fitted, a FAP only one FAT has, a rigid-only table and the eyeball angles pass unchanged.
TEST(FapRangeMap, ScalesEachSideBetweenFittedRanges) {
  auto entry = [](std::vector<std::int32_t> borders) {
    FatMeshEntry m;
    m.borders = std::move(borders);
    return m;
  };
  Fat source, target;
  source.get_or_add(3).meshes = {entry({-100, 0, 400})};
  target.get_or_add(3).meshes = {entry({-300, 0, 100}), entry({0, 50, 200})};  // hi = 200
  source.get_or_add(19).meshes = {entry({0, 500})};  // never negative on the source
  target.get_or_add(19).meshes = {entry({-80, 0, 1000})};
  source.get_or_add(31).meshes = {entry({0, 10})};  // only the source has 31
  target.get_or_add(23).rigids.push_back(FatRigidEntry{});
  source.get_or_add(23).rigids.push_back(FatRigidEntry{});
  // Eyeball angles pass whatever the ranges (the lids' mesh entries give 24 a range on both).
  source.get_or_add(24).meshes = {entry({-1000, 0, 1000})};
  target.get_or_add(24).meshes = {entry({-4000, 0, 3000})};
  const FapRangeMap map(source, target);
  EXPECT_FLOAT_EQ(map.gain(24, true), 1.f);
  EXPECT_FLOAT_EQ(map.gain(24, false), 1.f);
  EXPECT_FLOAT_EQ(map.gain(3, true), 0.5f);  // 200 / 400
  EXPECT_FLOAT_EQ(map.gain(3, false), 3.f);  // -300 / -100
  EXPECT_FLOAT_EQ(map.gain(19, true), 2.f);
  EXPECT_FLOAT_EQ(map.gain(19, false), 1.f);
  EXPECT_FLOAT_EQ(map.gain(31, true), 1.f);
  EXPECT_FLOAT_EQ(map.gain(23, true), 1.f);
  EXPECT_FLOAT_EQ(map.gain(0, true), 1.f);
  EXPECT_FLOAT_EQ(map.gain(69, false), 1.f);
  FapFrame f;
  f.set(3, 400.f);
  f.set(19, -40.f);
  f.set(23, 777.f);
  map.apply(f);
  EXPECT_FLOAT_EQ(f.get(3), 200.f);
  EXPECT_FLOAT_EQ(f.get(19), -40.f);
  EXPECT_FLOAT_EQ(f.get(23), 777.f);
  EXPECT_FALSE(f.has(4));
  f.set(3, -50.f);
  map.apply(f);
  EXPECT_FLOAT_EQ(f.get(3), -150.f);
}

TEST(FatWeights, ExtrapolatesBeyondBothEnds) {
  EXPECT_EQ(weights(1600), (std::vector<float>{0, 0, 500, 1100}));
  EXPECT_EQ(weights(-1500), (std::vector<float>{-1100, -400, 0, 0}));
  // Zero as an end border: the single side still extrapolates the other way.
  const std::vector<std::int32_t> pos_only = {0, 100, 300};
  std::vector<float> w(2);
  fat_interval_weights(pos_only, -50, w);
  EXPECT_EQ(w, (std::vector<float>{-50, 0}));
  fat_interval_weights(pos_only, 450, w);
  EXPECT_EQ(w, (std::vector<float>{100, 350}));
}

TEST(FatEval, AppliesFapuAndSlot) {
  FatMeshEntry e;
  e.borders = kBorders;
  e.vertices = {7, 9};
  // D(m, k): slot 0 moves along +y with magnitude k+1, slot 1 along +x.
  for (int m = 0; m < 2; ++m)
    for (int k = 0; k < 4; ++k)
      e.displacements.push_back(m == 0 ? glm::vec3(0, k + 1, 0) : glm::vec3(k + 1, 0, 0));
  const double unit = 0.01;
  // P = 700: 500 * D2 + 200 * D3 = 500*3 + 200*4 = 2300 -> x 0.01 = 23.
  glm::vec3 d = fat_eval(e, 0, 700, unit);
  EXPECT_NEAR(d.y, 23.f, 1e-4f);
  EXPECT_EQ(d.x, 0.f);
  d = fat_eval(e, 1, -700, unit);  // -300*1 - 400*2 = -1100 -> -11
  EXPECT_NEAR(d.x, -11.f, 1e-4f);
  EXPECT_EQ(fat_eval(e, 1, 0, unit), glm::vec3(0.f));
}

TEST(HeadRotation, SignsAndAngles) {
  const float a = 0.3f;
  const float au = a / 1e-5f;
  // +pitch nods down: a point in front (+z) of the pivot moves down (-y).
  glm::vec3 p = head_rotation(au, 0, 0) * glm::vec3(0, 0, 1);
  EXPECT_NEAR(p.y, -std::sin(a), 1e-5f);
  EXPECT_NEAR(p.z, std::cos(a), 1e-5f);
  // +yaw turns to the face's left (+x).
  p = head_rotation(0, au, 0) * glm::vec3(0, 0, 1);
  EXPECT_NEAR(p.x, std::sin(a), 1e-5f);
  EXPECT_NEAR(p.z, std::cos(a), 1e-5f);
  // +roll tips the top of the head to the face's right (-x).
  p = head_rotation(0, 0, au) * glm::vec3(0, 1, 0);
  EXPECT_NEAR(p.x, -std::sin(a), 1e-5f);
  EXPECT_NEAR(p.y, std::cos(a), 1e-5f);
  // Order R = Ry * Rx * Rz: roll first, then pitch, then yaw.
  const glm::mat3 r = head_rotation(20000, 30000, 10000);
  const glm::mat3 want =
      axis_angle({0, 1, 0}, 0.3f) * axis_angle({1, 0, 0}, 0.2f) * axis_angle({0, 0, 1}, 0.1f);
  for (int c = 0; c < 3; ++c)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(r[c][k], want[c][k], 1e-6f);
  EXPECT_EQ(head_rotation(0, 0, 0), glm::mat3(1.f));
}

TEST(AxisAngle, RightHandedAndOrthonormal) {
  const glm::vec3 axis = glm::normalize(glm::vec3(1, 2, 3));
  const glm::mat3 r = axis_angle(axis, 1.1f);
  const glm::vec3 on_axis = r * axis;
  EXPECT_NEAR(glm::length(on_axis - axis), 0.f, 1e-6f);
  const glm::mat3 i = glm::transpose(r) * r;
  for (int c = 0; c < 3; ++c)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(i[c][k], c == k ? 1.f : 0.f, 1e-6f);
  const glm::vec3 x = axis_angle({0, 0, 1}, float(M_PI / 2)) * glm::vec3(1, 0, 0);  // x -> y
  EXPECT_NEAR(x.x, 0.f, 1e-6f);
  EXPECT_NEAR(x.y, 1.f, 1e-6f);
}

TEST(Fat, FindAndGetOrAddKeepOrder) {
  Fat fat;
  fat.get_or_add(19).rigids.push_back({});
  fat.get_or_add(3);
  fat.get_or_add(50);
  fat.get_or_add(19);  // existing
  ASSERT_EQ(fat.tables.size(), 3u);
  EXPECT_EQ(fat.tables[0].fap, 3);
  EXPECT_EQ(fat.tables[1].fap, 19);
  EXPECT_EQ(fat.tables[1].rigids.size(), 1u);
  EXPECT_EQ(fat.tables[2].fap, 50);
  ASSERT_NE(fat.find(19), nullptr);
  EXPECT_EQ(fat.find(19)->fap, 19);
  EXPECT_EQ(fat.find(4), nullptr);
  EXPECT_EQ(fat.find(99), nullptr);
}

Fat valid_fat() {
  Fat fat;
  FatMeshEntry e;
  e.borders = {-10, 0, 10};
  e.vertices = {0, 2};
  e.displacements = {{0, 1, 0}, {0, 1, 0}, {1, 0, 0}, {1, 0, 0}};
  fat.get_or_add(3).meshes.push_back(e);
  FatRigidEntry r;
  r.first_vertex = 1;
  r.vertex_count = 2;
  fat.get_or_add(23).rigids.push_back(r);
  return fat;
}

TEST(Fat, ValidateRejectsEachInconsistency) {
  EXPECT_NO_THROW(validate_fat(valid_fat(), 3, "f"));
  auto with = [](auto&& edit) {
    Fat f = valid_fat();
    edit(f);
    return f;
  };
  expect_error([&] { validate_fat(valid_fat(), 2, "f.fat"); },
               "f.fat: FAT table for FAP 3, mesh entry 0: vertex 2 out of range");
  expect_error(
      [&] {
        validate_fat(with([](Fat& f) { f.tables[0].meshes[0].borders = {-10, 5, 10}; }), 3, "f");
      },
      "exactly one interval border must be 0");
  expect_error(
      [&] {
        validate_fat(with([](Fat& f) { f.tables[0].meshes[0].borders = {0, 0, 10}; }), 3, "f");
      },
      "not strictly ascending");
  expect_error(
      [&] {
        validate_fat(with([](Fat& f) { f.tables[0].meshes[0].displacements.pop_back(); }), 3, "f");
      },
      "3 displacements for 2 vertices x 2 intervals");
  expect_error(
      [&] { validate_fat(with([](Fat& f) { f.tables[0].meshes[0].vertices[1] = 0; }), 3, "f"); },
      "vertex 0 repeated");
  expect_error(
      [&] {
        validate_fat(with([](Fat& f) { f.tables[0].meshes[0].displacements[0].x = NAN; }), 3, "f");
      },
      "not finite");
  expect_error(
      [&] { validate_fat(with([](Fat& f) { f.tables[1].rigids[0].vertex_count = 3; }), 3, "f"); },
      "vertex range 1 + 3 exceeds 3 vertices");
  expect_error(
      [&] {
        validate_fat(with([](Fat& f) { f.tables[1].rigids[0].axis = {0, 2, 0}; }), 3, "f");
      },
      "axis is not a unit vector");
  expect_error([&] { validate_fat(with([](Fat& f) { f.tables[0].fap = 2; }), 3, "f"); },
               "not in 3..68");
  expect_error([&] { validate_fat(with([](Fat& f) { f.tables[1].fap = 3; }), 3, "f"); },
               "FAP repeated");
  expect_error(
      [&] { validate_fat(with([](Fat& f) { std::swap(f.tables[0], f.tables[1]); }), 3, "f"); },
      "ascending FAP order");
}

}  // namespace
}  // namespace fapstream
