// refine_faps_in_mesh: FAP values fitted through the FAT in mesh space (analysis.hpp).
#include <cmath>
#include <thread>
#include <vector>

#include <gtest/gtest.h>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/analysis.hpp"

using namespace fapstream;

namespace {

// Four vertices; FAPs 3 (two intervals on the positive side, slopes differ) and 4 overlap on
// vertex 1, so the FDP-measured values are not the mesh's best; FAP 23 turns vertices 2-3
// rigidly and 48 (head pitch) is in every frame: neither may move.
FaceModel model() {
  FaceModel m;
  m.fapu.ES0 = 1.0;
  m.fapu.MNS0 = 1.024;  // FAPs 3, 4: 1e-3 model units per FAP unit
  m.mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  FatTable jaw;
  jaw.fap = 3;
  FatMeshEntry e;
  e.borders = {-1000, 0, 500, 1000};
  e.vertices = {0, 1};
  e.displacements = {{0, 1, 0}, {0, 1, 0}, {0, 2, 0},  // vertex 0: slope 1, 1, then 2
                     {1, 0, 0}, {1, 0, 0}, {1, 0, 0}};
  jaw.meshes.push_back(e);
  FatTable lip;
  lip.fap = 4;
  FatMeshEntry l;
  l.borders = {-800, 0, 800};
  l.vertices = {1};
  l.displacements = {{0, 0, 1}, {0.5f, 0, 1}};
  lip.meshes.push_back(l);
  FatTable eye;
  eye.fap = 23;
  FatRigidEntry r;
  r.first_vertex = 2;
  r.vertex_count = 2;
  r.pivot = {0.5f, 1.f, -0.5f};
  eye.rigids.push_back(r);
  m.fat.tables = {jaw, lip, eye};
  return m;
}

// The frames the FAT itself makes at `truth` (head rotation left out, as the analysis leaves
// the source: head frame, head motion removed).
AnimatedMesh frames_of(const FaceModel& m, const std::vector<FapFrame>& truth) {
  AnimatedMesh a;
  a.mesh = m.mesh;
  std::vector<glm::vec3> out(m.mesh.positions.size());
  for (FapFrame f : truth) {
    f.clear(48);
    deform_reference(m, f, nullptr, out);
    a.frames.insert(a.frames.end(), out.begin(), out.end());
  }
  return a;
}

}  // namespace

TEST(FapRefine, FindsTheValuesTheFatMadeAndLeavesEyesAndHeadAlone) {
  const FaceModel m = model();
  std::vector<FapFrame> truth, measured;
  for (int k = 0; k < 40; ++k) {
    FapFrame t;
    t.set(3, float(-600 + 40 * k));  // crosses the borders 0 and 500
    t.set(4, float(300 - 15 * k));
    t.set(23, float(2000 * std::sin(0.3 * k)));
    t.set(48, float(100 * k));
    truth.push_back(t);
    FapFrame f = t;  // what an FDP reading of an overlapping motion gives: off by tens of units
    f.set(3, t.get(3) + 37.f);
    f.set(4, t.get(4) - 55.f);
    measured.push_back(f);
  }
  const AnimatedMesh src = frames_of(m, truth);
  FapSequence faps;
  faps.frames = measured;
  FapRefineOptions o;
  o.threads = 2;
  o.prior = 0;
  const FapRefineStats st = refine_faps_in_mesh(m, faps, src, o);
  EXPECT_GT(st.rms_before, 1e-2);
  EXPECT_LT(st.rms_after, 1e-5);
  EXPECT_EQ(st.frames_moved, 40u);
  for (std::size_t k = 0; k < truth.size(); ++k) {
    EXPECT_NEAR(faps.frames[k].get(3), truth[k].get(3), 0.05) << k;
    EXPECT_NEAR(faps.frames[k].get(4), truth[k].get(4), 0.05) << k;
    EXPECT_EQ(faps.frames[k].get(23), truth[k].get(23)) << k;
    EXPECT_EQ(faps.frames[k].get(48), truth[k].get(48)) << k;
  }
  // Shift of the FDP motion: |37| and |55| units x 1e-3 mix to this RMS (model units).
  EXPECT_NEAR(st.shift_rms, 1e-3 * std::sqrt((37.0 * 37.0 + 55.0 * 55.0) / 2), 1e-4);
}

TEST(FapRefine, StaysInsideTheFittedRangeAndNeverRaisesTheError) {
  const FaceModel m = model();
  FapFrame t;
  t.set(3, 1400.f);  // beyond the table's last border (1000): the FAT would extrapolate
  t.set(4, 0.f);
  const AnimatedMesh src = frames_of(m, {t});
  FapSequence faps;
  FapFrame f = t;
  f.set(3, 900.f);
  faps.frames = {f};
  FapRefineOptions free;
  free.prior = 0;
  const FapRefineStats st = refine_faps_in_mesh(m, faps, src, free);
  EXPECT_LE(faps.frames[0].get(3), 1000.f);
  EXPECT_GE(faps.frames[0].get(3), 999.f);  // the nearest it may go
  EXPECT_LT(st.rms_after, st.rms_before);
  // Already exact: nothing moves.
  FapSequence exact;
  FapFrame in = t;
  in.set(3, 700.f);
  exact.frames = {in};
  const AnimatedMesh src2 = frames_of(m, {in});
  const FapRefineStats st2 = refine_faps_in_mesh(m, exact, src2, free);
  EXPECT_EQ(st2.frames_moved, 0u);
  EXPECT_EQ(exact.frames[0].get(3), 700.f);
}

TEST(FapRefine, ThePriorKeepsTheFdpMotion) {
  const FaceModel m = model();
  FapFrame t;
  t.set(3, 200.f);
  t.set(4, 100.f);
  const AnimatedMesh src = frames_of(m, {t});
  auto run = [&](double prior) {
    FapSequence faps;
    FapFrame f = t;
    f.set(3, 260.f);
    faps.frames = {f};
    FapRefineOptions o;
    o.prior = prior;
    const FapRefineStats st = refine_faps_in_mesh(m, faps, src, o);
    return std::make_pair(st, faps.frames[0].get(3));
  };
  const auto [free_st, free_v] = run(0);
  const auto [held_st, held_v] = run(1e3);
  EXPECT_NEAR(free_v, 200.f, 0.05);
  // Vertex 0 and 1 move 1e-3 per unit, so a prior of 1,000 vertices' weight keeps the value
  // half-way: (2 x 1e-6 x (v - 200) + 1e3 x 1e-6 x (v - 260)) = 0 -> v = 259.88.
  EXPECT_NEAR(held_v, 259.88f, 0.01);
  EXPECT_LT(held_st.shift_rms, free_st.shift_rms / 20);
}

// refine() keeps factorised normal equations per interval pattern in a per-thread cache: a
// frame refined by a fit that has seen its pattern before (a hit), or after another fit's
// frames (whose factors must not be taken), gives the bits a fresh fit gives.
TEST(FapRefine, TheFactorCacheGivesWhatAFreshFitGives) {
  const FaceModel m = model();
  FaceModel other = m;  // same shape of tables, other displacements: other factors
  for (glm::vec3& d : other.fat.tables[0].meshes[0].displacements) d *= 1.5f;
  std::vector<FapFrame> truth, measured;
  for (int k = 0; k < 24; ++k) {
    FapFrame t;
    t.set(3, float(-500 + 60 * k));  // crosses the borders 0 and 500
    t.set(4, float(200 - 20 * k));   // crosses 0
    truth.push_back(t);
    FapFrame f = t;
    f.set(3, t.get(3) + 23.f);
    f.set(4, t.get(4) - 41.f);
    measured.push_back(f);
  }
  const AnimatedMesh src = frames_of(m, truth);
  FapRefineOptions o;
  o.prior = 1;
  // b = columns^T y and |y|^2 for frame k (no rigid vertices move here: FAP 23 is absent).
  auto inputs = [&](const FapMeshFit& fit, std::size_t k, std::vector<double>& b, double& yy) {
    b.assign(fit.columns(), 0.0);
    yy = 0;
    for (std::size_t v = 0; v < m.mesh.vertex_count(); ++v) {
      const glm::vec3 y = src.frame(k)[v] - m.mesh.positions[v];
      yy += double(glm::dot(y, y));
      for (const auto& [c, d] : fit.by_vertex()[v]) b[c] += double(glm::dot(d, y));
    }
  };
  auto refine_all = [&](const FapMeshFit& fit) {
    std::vector<FapFrame> out;
    std::vector<double> b;
    double yy = 0;
    for (std::size_t k = 0; k < measured.size(); ++k) {
      FapFrame f = measured[k];
      inputs(fit, k, b, yy);
      fit.refine(f, b, yy);
      out.push_back(f);
    }
    return out;
  };
  const FapMeshFit fit(m, o);
  const FapMeshFit fit_other(other, o);
  // A new thread starts with an empty cache: what every call must give.
  std::vector<FapFrame> cold;
  std::thread([&] { cold = refine_all(fit); }).join();
  const std::vector<FapFrame> theirs = refine_all(fit_other);  // same patterns, other factors
  const std::vector<FapFrame> after_other = refine_all(fit);
  const std::vector<FapFrame> warm = refine_all(fit);  // every pattern seen before
  std::size_t moved = 0, differs = 0;
  for (std::size_t k = 0; k < measured.size(); ++k) {
    for (int fap : {3, 4}) {
      EXPECT_EQ(after_other[k].get(fap), cold[k].get(fap)) << k << " " << fap;
      EXPECT_EQ(warm[k].get(fap), cold[k].get(fap)) << k << " " << fap;
      moved += cold[k].get(fap) != measured[k].get(fap);
      differs += theirs[k].get(fap) != cold[k].get(fap);
    }
    // Nearer the truth than the reading (the prior holds it back from reaching it).
    EXPECT_LT(std::abs(cold[k].get(3) - truth[k].get(3)), 0.6 * 23.0) << k;
  }
  EXPECT_GE(moved, 40u);    // the fit did move the readings
  EXPECT_GE(differs, 10u);  // and the other model's fit gives other values
}
