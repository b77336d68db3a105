#include "fapstream/decoder/deform.hpp"

#include <atomic>
#include <cmath>
#include <cstdlib>
#include <new>
#include <random>
#include <vector>

#include <gtest/gtest.h>

#include "fapstream/common/error.hpp"
#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/common/mesh.hpp"
#include "test_models.hpp"

// Counts every allocation of the test executable, to prove the per-frame path allocates nothing.
// The replacement pair is malloc/free on both sides; g++ cannot see that once it inlines them.
// Under AddressSanitizer the replacement is left out: shared libraries then allocate through
// ASan's operator new but would free through ours (alloc-dealloc-mismatch), so only the
// pointer-stability half of the check runs there.
#if defined(__SANITIZE_ADDRESS__)
#define FAPSTREAM_COUNT_ALLOCATIONS 0
#else
#define FAPSTREAM_COUNT_ALLOCATIONS 1
#pragma GCC diagnostic ignored "-Wmismatched-new-delete"
namespace {
std::atomic<std::size_t> g_allocations{0};
}
void* operator new(std::size_t n) {
  g_allocations.fetch_add(1, std::memory_order_relaxed);
  if (void* p = std::malloc(n ? n : 1)) return p;
  throw std::bad_alloc();
}
void* operator new[](std::size_t n) { return operator new(n); }
void operator delete(void* p) noexcept { std::free(p); }
void operator delete[](void* p) noexcept { std::free(p); }
void operator delete(void* p, std::size_t) noexcept { std::free(p); }
void operator delete[](void* p, std::size_t) noexcept { std::free(p); }
#endif

namespace fapstream {
namespace {

using test::grid_vertex;
using test::make_grid_model;

constexpr float kHalfPiAu = 157079.63f;  // pi/2 in AU (1e-5 rad)
// Displacements of ~1e-3 read back as (deformed - neutral) with |neutral| ~ 1: float rounding
// of the positions (6e-8) bounds how exactly the difference can be checked.
constexpr float kTol = 2e-7f;

std::vector<glm::vec3> run_job(const FaceModel& model, const FapFrame& frame,
                               const glm::vec3* translation = nullptr) {
  DeformPlan plan(model);
  DeformContext ctx(plan);
  std::vector<glm::vec3> out(model.mesh.vertex_count());
  DeformJob job;
  job.plan = &plan;
  job.frame = &frame;
  job.head_translation = translation;
  job.context = &ctx;
  job.positions = out;
  EXPECT_TRUE(job.run());
  return out;
}

void expect_near(glm::vec3 a, glm::vec3 b, float tol, const char* what) {
  EXPECT_NEAR(a.x, b.x, tol) << what;
  EXPECT_NEAR(a.y, b.y, tol) << what;
  EXPECT_NEAR(a.z, b.z, tol) << what;
}

// Borders [-1000, -400, 0, 500, 1000] on vertex 2.1 (FAP 3 open_jaw, unit MNS0/1024).
struct WorkedExample : ::testing::Test {
  FaceModel model = make_grid_model();
  std::uint32_t v = grid_vertex(5, 1);
  glm::vec3 d[4] = {{1e-2f, 0, 0}, {0, 1e-2f, 0}, {0, 0, 1e-2f}, {1e-2f, 1e-2f, 0}};
  double unit = 0;
  void SetUp() override {
    FatMeshEntry e;
    e.borders = {-1000, -400, 0, 500, 1000};
    e.vertices = {v, grid_vertex(2, 2)};
    for (int m = 0; m < 2; ++m)
      for (const glm::vec3& x : d) e.displacements.push_back(x * static_cast<float>(m + 1));
    model.fat.get_or_add(3).meshes.push_back(e);
    validate_face_model(model, "worked example");
    unit = model.fapu.unit_of_fap(3);
    ASSERT_NEAR(unit, 0.4 / 1024, 1e-9);
  }
  glm::vec3 moved(float p) {
    FapFrame f;
    f.set(3, p);
    return run_job(model, f)[v] - model.mesh.positions[v];
  }
};

TEST_F(WorkedExample, InsideTheBorders) {
  const float u = static_cast<float>(unit);
  expect_near(moved(700), u * (500.f * d[2] + 200.f * d[3]), kTol, "P=700");
  expect_near(moved(300), u * (300.f * d[2]), kTol, "P=300");
  expect_near(moved(-700), u * (-400.f * d[1] - 300.f * d[0]), kTol, "P=-700");
  expect_near(moved(0), glm::vec3(0.f), 0.f, "P=0");
}

TEST_F(WorkedExample, ExtrapolatesBeyondBothEnds) {
  const float u = static_cast<float>(unit);
  expect_near(moved(1500), u * (500.f * d[2] + 1000.f * d[3]), kTol, "P=1500");
  expect_near(moved(-1600), u * (-400.f * d[1] - 1200.f * d[0]), kTol, "P=-1600");
}

TEST_F(WorkedExample, SecondSlotAndUntouchedVertices) {
  FapFrame f;
  f.set(3, 700);
  const auto out = run_job(model, f);
  const float u = static_cast<float>(unit);
  const std::uint32_t w = grid_vertex(2, 2);
  expect_near(out[w] - model.mesh.positions[w], 2.f * u * (500.f * d[2] + 200.f * d[3]), kTol,
              "slot 1");
  for (std::uint32_t i = 0; i < out.size(); ++i)
    if (i != v && i != w) {
      EXPECT_EQ(out[i], model.mesh.positions[i]) << "vertex " << i;
    }
}

TEST(Deform, TwoFapsOnOneVertexSuperpose) {
  FaceModel model = make_grid_model();
  const std::uint32_t v = grid_vertex(6, 8);
  FatMeshEntry a{{0, 1000}, {v}, {{0.f, 2e-2f, 0.f}}};
  FatMeshEntry b{{-500, 0, 800}, {v}, {{1e-2f, 0.f, 0.f}, {0.f, 0.f, 3e-2f}}};
  model.fat.get_or_add(3).meshes.push_back(a);   // MNS
  model.fat.get_or_add(31).meshes.push_back(b);  // ENS
  FapFrame f;
  f.set(3, 250);
  f.set(31, 400);
  const glm::vec3 got = run_job(model, f)[v] - model.mesh.positions[v];
  const auto mns = static_cast<float>(model.fapu.unit_of_fap(3));
  const auto ens = static_cast<float>(model.fapu.unit_of_fap(31));
  const glm::vec3 want =
      mns * 250.f * glm::vec3(0, 2e-2f, 0) + ens * 400.f * glm::vec3(0, 0, 3e-2f);
  expect_near(got, want, kTol, "superposed");
  EXPECT_GT(std::abs(got.y), 1e-5f);
  EXPECT_GT(std::abs(got.z), 1e-5f);
}

TEST(Deform, RigidEyeballTurnsAboutItsPivot) {
  FaceModel model = make_grid_model();
  const SubMesh& eye = model.mesh.submeshes[1];
  const glm::vec3 c(0.4f, 0.4f, 0.3f);
  model.fat.get_or_add(23).rigids.push_back(
      {eye.first_vertex, eye.vertex_count, c, {0, 1, 0}, 1.f});
  FapFrame f;
  f.set(23, kHalfPiAu);  // 90 degrees about +y: the +z pole swings to +x
  const auto out = run_job(model, f);
  const std::uint32_t pole = eye.first_vertex + 4;  // c + (0, 0, r)
  expect_near(out[pole], c + glm::vec3(0.1f, 0.f, 0.f), 1e-6f, "+z pole");
  expect_near(out[eye.first_vertex], c + glm::vec3(0.f, 0.f, -0.1f), 1e-6f, "+x pole");
  expect_near(out[eye.first_vertex + 2], c + glm::vec3(0.f, 0.1f, 0.f), 1e-6f,
              "+y pole on the axis");
  for (std::uint32_t i = 0; i < eye.first_vertex; ++i) ASSERT_EQ(out[i], model.mesh.positions[i]);
}

TEST(Deform, HeadRotationAboutFdp71AndTranslation) {
  FaceModel model = make_grid_model();
  const glm::vec3 pivot = model.mesh.positions[grid_vertex(5, 6)];
  const std::uint32_t pole = model.mesh.submeshes[1].first_vertex + 4;
  const glm::vec3 p = model.mesh.positions[pole] - pivot;
  {  // +yaw: the point in front of 7.1 moves to +x
    FapFrame f;
    f.set(49, kHalfPiAu);
    const glm::vec3 got = run_job(model, f)[pole];
    expect_near(got, pivot + glm::vec3(p.z, p.y, -p.x), 1e-6f, "yaw 90");
  }
  {  // +pitch by 0.3 rad nods down: y' = y cos - z sin, z' = y sin + z cos
    FapFrame f;
    f.set(48, 30000.f);
    const glm::vec3 t(0.5f, -0.25f, 2.f);
    const glm::vec3 got = run_job(model, f, &t)[pole];
    const float cs = std::cos(0.3f), sn = std::sin(0.3f);
    expect_near(got, pivot + glm::vec3(p.x, p.y * cs - p.z * sn, p.y * sn + p.z * cs) + t, 1e-6f,
                "pitch");
    EXPECT_LT(got.y - t.y, model.mesh.positions[pole].y);
  }
  {  // translation alone
    FapFrame f;
    const glm::vec3 t(0.f, 1.f, 0.f);
    const auto out = run_job(model, f, &t);
    for (std::size_t i = 0; i < out.size(); ++i) ASSERT_EQ(out[i], model.mesh.positions[i] + t);
  }
}

// Random masks and values (some beyond the borders) on a random FAT with rigid eye entries.
FapFrame random_frame(std::mt19937& rng) {
  std::bernoulli_distribution present(0.7);
  std::uniform_real_distribution<float> value(-1500.f, 1500.f), angle(-60000.f, 60000.f);
  FapFrame f;
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    if (!present(rng)) continue;
    const bool au = fap_info(fap).fapu == Fapu::kAU;
    f.set(fap, std::round(au ? angle(rng) : value(rng)));
  }
  return f;
}

std::vector<int> all_low_level_faps() {
  std::vector<int> v;
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (fap < 48 || fap > 50) v.push_back(fap);
  return v;
}

TEST(Deform, FastJobEqualsReferenceOnRandomFat) {
  FaceModel model = make_grid_model();
  model.fat = test::random_fat(model, 7, all_low_level_faps(), true);
  validate_face_model(model, "random");
  DeformPlan plan(model);
  DeformContext ctx(plan);
  std::vector<glm::vec3> fast(model.mesh.vertex_count()), ref(fast.size()), nf(fast.size()),
      nr(fast.size());
  std::mt19937 rng(11);
  std::uniform_real_distribution<float> tr(-0.1f, 0.1f);
  double max_err = 0, max_moved = 0;
  for (int i = 0; i < 60; ++i) {
    const FapFrame f = random_frame(rng);
    const glm::vec3 t(tr(rng), tr(rng), tr(rng));
    const glm::vec3* tp = i % 2 ? &t : nullptr;
    DeformJob job{&plan, &f, tp, &ctx, fast, &model.mesh, nf};
    ASSERT_TRUE(job.run());
    deform_reference(model, f, tp, ref);
    compute_normals(model.mesh, ref, nr);
    for (std::size_t v = 0; v < ref.size(); ++v) {
      for (int c = 0; c < 3; ++c) {
        const double err = std::abs(fast[v][c] - ref[v][c]);
        max_err = std::max(max_err, err / std::max(1.0, double(std::abs(ref[v][c]))));
        max_moved = std::max(max_moved, double(std::abs(ref[v][c] - model.mesh.positions[v][c])));
        ASSERT_LE(err, 1e-5 * std::max(1.f, std::abs(ref[v][c])))
            << "frame " << i << " vertex " << v;
        ASSERT_NEAR(nf[v][c], nr[v][c], 2e-4) << "normal, frame " << i << " vertex " << v;
      }
    }
  }
  EXPECT_GT(max_moved, 1e-3);  // the frames really deform the face
  RecordProperty("max_relative_error", std::to_string(max_err));
}

TEST(Deform, RejectsWrongSizes) {
  FaceModel model = make_grid_model();
  DeformPlan plan(model);
  DeformContext ctx(plan);
  FapFrame f;
  std::vector<glm::vec3> small(3);
  DeformJob job{&plan, &f, nullptr, &ctx, small, nullptr, {}};
  EXPECT_FALSE(job.validate());
  EXPECT_FALSE(job.run());
  std::vector<glm::vec3> ok(model.mesh.vertex_count());
  job.positions = ok;
  EXPECT_TRUE(job.validate());
  job.normals = small;  // wrong size and no mesh
  EXPECT_FALSE(job.validate());
}

TEST(Deform, NonFiniteValueCountsAsZero) {
  FaceModel model = make_grid_model();
  model.fat = test::random_fat(model, 3, {3, 4, 5}, false);
  FapFrame f;
  f.set(3, std::nanf(""));
  f.set(4, INFINITY);
  const auto out = run_job(model, f);
  for (std::size_t i = 0; i < out.size(); ++i) ASSERT_EQ(out[i], model.mesh.positions[i]);
}

TEST(Deform, PlanRejectsBadVertexIndex) {
  FaceModel model = make_grid_model();
  model.fat.get_or_add(3).meshes.push_back({{0, 100}, {99999}, {{0, 0, 1}}});
  EXPECT_THROW(DeformPlan{model}, Error);
}

TEST(FaceAnimator, NoAllocationPerFrame) {
  FaceModel model = make_grid_model();
  model.fat = test::random_fat(model, 5, all_low_level_faps(), true);
  FaceAnimator anim(model);
  std::mt19937 rng(3);
  std::vector<FapFrame> frames;
  for (int i = 0; i < 100; ++i) frames.push_back(random_frame(rng));
  const glm::vec3 t(0.01f, 0.f, 0.f);
  anim.update(frames[0], &t);
  const glm::vec3* pos = anim.positions().data();
  const glm::vec3* nrm = anim.normals().data();
#if FAPSTREAM_COUNT_ALLOCATIONS
  const std::size_t before = g_allocations.load();
#endif
  for (const FapFrame& f : frames) anim.update(f, &t);
  EXPECT_EQ(anim.positions().data(), pos);
  EXPECT_EQ(anim.normals().data(), nrm);
#if FAPSTREAM_COUNT_ALLOCATIONS
  const std::size_t after = g_allocations.load();
  EXPECT_EQ(after - before, 0u);
  // And the counter does count: a vector allocation is seen.
  {
    std::vector<int> probe(10);
    probe[0] = 1;
  }
  EXPECT_GT(g_allocations.load(), after);
#endif
}

TEST(FapHold, KeepsLastValueAndFillsFromTwin) {
  ASSERT_EQ(fap_info(31).twin, 32);
  ASSERT_EQ(fap_info(32).twin, 31);
  FapHold hold;
  FapFrame a;
  a.set(3, 100.f);
  a.set(31, 50.f);
  const FapFrame& s1 = hold.apply(a);
  EXPECT_TRUE(s1.has(3));
  EXPECT_EQ(s1.get(3), 100.f);
  EXPECT_EQ(s1.get(31), 50.f);
  EXPECT_TRUE(s1.has(32));  // filled from its twin
  EXPECT_EQ(s1.get(32), 50.f);
  EXPECT_FALSE(s1.has(4));  // never received, no twin received

  FapFrame b;
  b.set(32, 20.f);
  b.set(3, std::nanf(""));  // unusable: keep 100
  const FapFrame& s2 = hold.apply(b);
  EXPECT_EQ(s2.get(32), 20.f);
  EXPECT_EQ(s2.get(31), 20.f);  // twin of this frame wins over the held 50
  EXPECT_EQ(s2.get(3), 100.f);

  const FapFrame& s3 = hold.apply(FapFrame{});
  EXPECT_EQ(s3.get(3), 100.f);
  EXPECT_EQ(s3.get(31), 20.f);
  EXPECT_EQ(s3.get(32), 20.f);

  FapFrame c;  // both twins present: each keeps its own value
  c.set(31, 7.f);
  c.set(32, -9.f);
  const FapFrame& s4 = hold.apply(c);
  EXPECT_EQ(s4.get(31), 7.f);
  EXPECT_EQ(s4.get(32), -9.f);
  hold.reset();
  EXPECT_FALSE(hold.current().has(3));
}

TEST(FaceAnimator, AppliesHoldBeforeDeforming) {
  FaceModel model = make_grid_model();
  model.fat = test::random_fat(model, 9, {3, 31, 32}, false);
  FaceAnimator anim(model);
  FapFrame first;
  first.set(3, 400.f);
  first.set(31, 300.f);
  anim.update(first);
  FapFrame expect;
  expect.set(3, 400.f);
  expect.set(31, 300.f);
  expect.set(32, 300.f);
  std::vector<glm::vec3> ref(model.mesh.vertex_count());
  deform_reference(model, expect, nullptr, ref);
  for (std::size_t v = 0; v < ref.size(); ++v)
    expect_near(anim.positions()[v], ref[v], 1e-6f, "first");
  anim.update(FapFrame{});  // empty frame: everything held
  for (std::size_t v = 0; v < ref.size(); ++v)
    expect_near(anim.positions()[v], ref[v], 1e-6f, "held");
  for (const glm::vec3& n : anim.normals()) EXPECT_NEAR(glm::length(n), 1.f, 1e-5f);
  anim.reset();
  for (std::size_t v = 0; v < ref.size(); ++v)
    EXPECT_EQ(anim.positions()[v], model.mesh.positions[v]);
}

}  // namespace
}  // namespace fapstream
