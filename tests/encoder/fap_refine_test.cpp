// refine_faps_in_mesh: FAP values fitted through the FAT in mesh space (analysis.hpp).
#include <cmath>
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
