// Clear errors for bad analysis inputs, and the rigid-fit / Euler helpers.
#include <array>
#include <cmath>
#include <string>

#include <gtest/gtest.h>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/tuning.hpp"
#include "fapstream/protocol/messages.hpp"

namespace fapstream {
namespace {

TEST(AnalysisHelpers, HeadAnglesInvertHeadRotation) {
  const glm::mat3 r = head_rotation(12000, -25000, 7000);  // AU
  const glm::vec3 a = head_angles(r);
  EXPECT_NEAR(a.x, 0.12, 1e-5);
  EXPECT_NEAR(a.y, -0.25, 1e-5);
  EXPECT_NEAR(a.z, 0.07, 1e-5);
}

TEST(AnalysisHelpers, FitRigidRecoversMotion) {
  const glm::mat3 r = head_rotation(5000, 20000, -3000);
  const glm::vec3 t(0.01f, -0.02f, 0.03f);
  std::vector<glm::vec3> a{
      {0, 0, 0}, {0.1f, 0, 0}, {0, 0.1f, 0}, {0, 0, 0.1f}, {0.05f, 0.07f, -0.02f}};
  std::vector<glm::vec3> b;
  for (glm::vec3 p : a) b.push_back(r * p + t);
  const RigidMotion m = fit_rigid(a, b);
  for (int c = 0; c < 3; ++c)
    for (int k = 0; k < 3; ++k) EXPECT_NEAR(m.rotation[c][k], r[c][k], 1e-5);
  EXPECT_NEAR(m.translation.x, t.x, 1e-6);
  EXPECT_NEAR(m.translation.z, t.z, 1e-6);
}

// Eye rotations R = T Rx(p) Ry(y) T^T over a capture-like gaze path (yaw up to 0.4 rad, pitch
// up to 0.2), in a frame T tilted like Face Cap's eye groups.
std::vector<glm::mat3> eye_path(const glm::mat3& t, int frames) {
  std::vector<glm::mat3> r;
  for (int f = 0; f < frames; ++f) {
    const float y = 0.4f * std::sin(0.05f * f), p = 0.2f * std::sin(0.031f * f + 1.f);
    r.push_back(t * axis_angle({1, 0, 0}, p) * axis_angle({0, 1, 0}, y) * glm::transpose(t));
  }
  return r;
}

TEST(AnalysisHelpers, EyeAxesRecoverATiltedEyeFrame) {
  // Tilted about x (Face Cap's eye groups: 9.6 degrees) and y; no roll about the gaze, which
  // the fit does not search (below).
  const glm::mat3 t = axis_angle({1, 0, 0}, 0.15f) * axis_angle({0, 1, 0}, 0.08f);
  const std::vector<glm::mat3> r = eye_path(t, 600);
  const glm::mat3 got = fit_eye_axes(r);
  // Pitch and yaw axes within 0.02 degree (0.3 while the search composed float steps onto its
  // frame, which drifted in scale and reached this tilt only approximately; measured < 0.01).
  for (int c = 0; c < 2; ++c)
    EXPECT_GT(glm::dot(got[c], t[c]), std::cos(0.02 * 3.14159265 / 180)) << "axis " << c;
  // The angles in the fitted frame are the path's, to 3 mrad (the axes' error times the yaw).
  const glm::vec2 yp = eye_yaw_pitch(glm::transpose(got) * r[40] * got);
  EXPECT_NEAR(yp.x, 0.4f * std::sin(0.05f * 40), 3e-3);
  EXPECT_NEAR(yp.y, 0.2f * std::sin(0.031f * 40 + 1.f), 3e-3);
  // In the head frame the same path leaves a roll the FAPs cannot carry: the fit removes it.
  const glm::vec2 head = eye_yaw_pitch(r[40]);
  EXPECT_GT(std::abs(head.x - yp.x) + std::abs(head.y - yp.y), 0.005f);
}

// A rig that turns its eyes in Live Link's order, R = T Ry(y) Rx(p) T^T, over a training-like
// grid (yaw +-0.5, pitch +-0.4 rad): the FAT's order Rx Ry cannot match it exactly, and a roll
// of the frame about the gaze changes nothing to first order, so a search over rolls drifted to
// its limit (Face Cap: 29 degrees, yaw read partly as pitch). The fit searches tilts about x and
// y only, over the small turns (<= 0.3 rad): it finds T's axes within half a degree.
TEST(AnalysisHelpers, EyeAxesDoNotRollForARigOfAnotherOrder) {
  const glm::mat3 t = axis_angle({1, 0, 0}, 0.17f);  // ~9.7 degrees, as Face Cap's eye groups
  std::vector<glm::mat3> r;
  for (int i = -2; i <= 2; ++i)
    for (int k = -2; k <= 2; ++k)
      r.push_back(t * axis_angle({0, 1, 0}, 0.25f * i) * axis_angle({1, 0, 0}, 0.2f * k) *
                  glm::transpose(t));
  const glm::mat3 got = fit_eye_axes(r);
  for (int c = 0; c < 3; ++c)
    EXPECT_GT(glm::dot(got[c], t[c]), std::cos(0.5 * 3.14159265 / 180)) << "axis " << c;
  // A pure yaw of the rig reads as a pure yaw: nothing leaks into the pitch.
  const glm::vec2 yp =
      eye_yaw_pitch(glm::transpose(got) * r[(1 + 2) * 5 + (0 + 2)] * got);  // i = 1, k = 0
  EXPECT_NEAR(yp.x, 0.25f, 2e-3);
  EXPECT_NEAR(yp.y, 0.f, 2e-3);
}

TEST(AnalysisHelpers, EyeAxesStayTheHeadsWhenTheyFit) {
  // Rotations that the head axes explain exactly, and a still eye: the identity, exactly.
  for (const auto& r : {eye_path(glm::mat3(1.f), 300), std::vector<glm::mat3>(50, glm::mat3(1.f)),
                        std::vector<glm::mat3>{}}) {
    const glm::mat3 got = fit_eye_axes(r);
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) EXPECT_EQ(got[c][k], c == k ? 1.f : 0.f);
  }
}

// The hold's exemptions: a FAP whose one step moves a vertex further than the bound is rounded
// plainly.
TEST(HoldTuning, ExemptsFapsWhoseStepMovesTheMeshFar) {
  FaceModel m;
  m.fapu.ES0 = 1.0;
  m.fapu.MNS0 = 1.024;  // FAPU = 1e-3 model units
  m.mesh.positions = {{0, 0, 0}, {0.5f, 0, 0}, {0, 0.2f, 0}};
  FatTable jaw;  // open_jaw, QP 4: one step = 4 FAPU = 4e-3 x |D|
  jaw.fap = 3;
  FatMeshEntry e;
  e.borders = {0, 1000};
  e.vertices = {0, 1};
  e.displacements = {{0.f, 0.3f, 0.f}, {0.f, -1.f, 0.f}};  // the longest: 1 -> 0.4% ES0
  jaw.meshes.push_back(e);
  FatTable eye;  // yaw_l_eyeball, QP 128 AU: one step = 1.28e-3 rad about the pivot
  eye.fap = 23;
  FatRigidEntry r;
  r.first_vertex = 1;
  r.vertex_count = 2;
  r.pivot = {0.5f, 0.1f, 0.f};  // farthest vertex: (0, 0.2) at 0.51
  eye.rigids.push_back(r);
  m.fat.tables = {jaw, eye};
  EXPECT_NEAR(fap_step_motion(m, 3, 1), 4e-3, 1e-7);
  EXPECT_NEAR(fap_step_motion(m, 3, 2), 8e-3, 1e-7);
  EXPECT_NEAR(fap_step_motion(m, 23, 1), std::sqrt(0.26) * 1.28e-3, 1e-7);
  EXPECT_EQ(fap_step_motion(m, 4, 1), 0.0);  // no table
  // Bound 0.5% of ES0 = 5e-3: at q1 nothing is exempt, at q2 and q4 the jaw (8e-3, 16e-3),
  // at q8 the eye too (5.2e-3).
  EXPECT_TRUE(hold_tuning(m, 1, 1.0).exempt.none());
  const QuantTuning q2 = hold_tuning(m, 2, 1.0);
  EXPECT_EQ(q2.hold, 1.0);
  EXPECT_EQ(q2.exempt.count(), 1u);
  EXPECT_TRUE(q2.exempt.test(3 - 1));
  EXPECT_EQ(hold_tuning(m, 4, 1.0).exempt.count(), 1u);
  EXPECT_EQ(hold_tuning(m, 8, 1.0).exempt.count(), 2u);
  EXPECT_EQ(hold_tuning(m, 1, 1.0, 0.3).exempt.count(), 1u);  // tighter bound
  EXPECT_THROW(hold_tuning(m, 1, 2.5), Error);
  // And the codec honours it (q2's mask on q1 params): an exempt FAP is rounded plainly
  // although the hold would keep it.
  CodecParams p;
  p.mask.set(3 - 1);
  ReconState st;
  FapFrame f;
  f.set(3, 400.f);
  reconstruct(p, f, true, st, nullptr, q2);
  f.set(3, 403.5f);  // 0.875 steps: held without the exemption
  ReconState held = st;
  EXPECT_EQ(reconstruct(p, f, false, st, nullptr, q2).get(3), 404.f);
  QuantTuning plain_hold;
  plain_hold.hold = 1.0;
  EXPECT_EQ(reconstruct(p, f, false, held, nullptr, plain_hold).get(3), 400.f);
}

// A FAT table moving one vertex along y by dy per FAPU, the same slope on both sides of 0.
FatTable one_vertex_table(int fap, std::uint32_t vertex, float dy) {
  FatTable t;
  t.fap = fap;
  FatMeshEntry e;
  e.borders = {-1000, 0, 1000};
  e.vertices = {vertex};
  e.displacements = {{0.f, dy, 0.f}, {0.f, dy, 0.f}};
  t.meshes.push_back(e);
  return t;
}

// fit_transform on a model whose three FAPs each move one vertex (FAPU 1e-3 model units):
// FAPs 3 and 4 always move together in the session, 5 on its own, 19 has no table and 48 is
// the head. The transform covers 3, 4, 5; the decoder's basis and the encoder's analysis are
// exact inverses; one coefficient level moves the mesh by kTransformStepEs0 x q x ES0 (RMS
// over the vertices) in every direction; the direction FAPs 3 and 4 never take (their
// difference) gets the last slot and never a level; the reconstruction stays within a step
// of the mesh.
TEST(TransformFit, MeshWhitenedBasisOfTheSessionsMotion) {
  FaceModel m;
  m.fapu.ES0 = 1.0;
  m.fapu.MNS0 = 1.024;  // FAPs 3, 4, 5: 1e-3 model units per FAP unit
  m.mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  m.fat.tables = {one_vertex_table(3, 0, -1.f), one_vertex_table(4, 1, 2.f),
                  one_vertex_table(5, 2, 1.f)};
  std::vector<FapFrame> frames;
  for (int k = 0; k < 120; ++k) {
    FapFrame f;
    const double t = k * 0.1;
    f.set(3, static_cast<float>(std::round(100 * std::sin(t))));
    f.set(4, f.get(3));
    f.set(5, static_cast<float>(std::round(30 * std::cos(0.7 * t))));
    f.set(19, 50.f);
    f.set(48, static_cast<float>(k * 10));
    frames.push_back(f);
  }
  for (int q : {1, 2}) {
    CodecParams p;
    p.fap_quant = q;
    p.intra_period = 30;
    for (int fap : {3, 4, 5, 19, 48}) p.mask.set(static_cast<std::size_t>(fap - 1));
    ASSERT_TRUE(fit_transform(p, m, frames));
    const FapTransform& t = p.transform;
    ASSERT_EQ(t.faps, (std::vector<std::uint8_t>{3, 4, 5}));
    for (int r = 0; r < 3; ++r)
      for (int c = 0; c < 3; ++c) {
        double s = 0;
        for (int j = 0; j < 3; ++j)
          s += t.analysis[static_cast<std::size_t>(r * 3 + j)] *
               t.basis[static_cast<std::size_t>(j * 3 + c)] / 256.0;
        EXPECT_NEAR(s, r == c ? 1.0 : 0.0, 1e-9) << r << "," << c;
      }
    // Column k of the basis: FAP units per level of coefficient k -> vertex motion, RMS.
    const std::array<double, 3> dy{-1e-3, 2e-3, 1e-3};
    for (int k = 0; k < 3; ++k) {
      double sq = 0;
      for (int j = 0; j < 3; ++j) {
        const double d =
            dy[static_cast<std::size_t>(j)] * t.basis[static_cast<std::size_t>(j * 3 + k)] / 256.0;
        sq += d * d;
      }
      EXPECT_NEAR(std::sqrt(sq / 4), kTransformStepEs0 * q, 0.02 * kTransformStepEs0 * q)
          << "q" << q << " coefficient " << k;
    }
    fit_codec(p, frames);
    EXPECT_EQ(p.intra_max[4], 1) << "q" << q;  // slot 3 (FAP 5's): the unused difference
    EXPECT_EQ(p.inter_max[4], 1) << "q" << q;
    const std::vector<FapFrame> rec = reconstruct_sequence(p, frames);
    double sq = 0;
    for (std::size_t f = 0; f < frames.size(); ++f)
      for (int j = 0; j < 3; ++j) {
        const int fap = 3 + j;
        const double d = dy[static_cast<std::size_t>(j)] * (rec[f].get(fap) - frames[f].get(fap));
        sq += d * d;
      }
    EXPECT_LT(std::sqrt(sq / (4.0 * frames.size())), kTransformStepEs0 * q) << "q" << q;
    EXPECT_EQ(rec[7].get(19), 50.f);  // scalar FAPs as ever
  }
  CodecParams m4;
  m4.codec = CodecId::kMpeg4;
  m4.mask.set(2).set(3);
  EXPECT_FALSE(fit_transform(m4, m, frames));
  EXPECT_TRUE(m4.transform.empty());
  // choose_transform keeps one of the two fits, each exactly as fit_transform + fit_codec or
  // fit_codec alone make it: here the transform (one level moves a vertex 2.2e-4 model units,
  // a scalar step of FAP 3 4e-3), and FAP by FAP for the mpeg4 codec. For the clip it knows in
  // full it drops the coefficient the clip never codes (the difference of FAPs 3 and 4, slot
  // 3): its column is sent as zeros, its analysis row is zero, and every reconstruction is what
  // the full basis gives.
  CodecParams c;
  c.intra_period = 30;
  for (int fap : {3, 4, 5, 19, 48}) c.mask.set(static_cast<std::size_t>(fap - 1));
  CodecParams want = c;
  ASSERT_TRUE(fit_transform(want, m, frames));
  CodecParams full = want;
  for (int j = 0; j < 3; ++j) {
    want.transform.basis[static_cast<std::size_t>(j * 3 + 2)] = 0;
    want.transform.analysis[static_cast<std::size_t>(2 * 3 + j)] = 0;
  }
  fit_codec(want, frames);
  fit_codec(full, frames);
  EXPECT_TRUE(choose_transform(c, m, frames, {}));
  EXPECT_TRUE(c == want);
  for (int j = 0; j < 3; ++j) {
    EXPECT_EQ(c.transform.basis[static_cast<std::size_t>(j * 3 + 2)], 0) << j;
    EXPECT_EQ(c.transform.analysis[static_cast<std::size_t>(2 * 3 + j)], 0.0) << j;
    EXPECT_NE(c.transform.basis[static_cast<std::size_t>(j * 3)], 0) << j;  // the first kept
  }
  const std::vector<FapFrame> dropped = reconstruct_sequence(c, frames);
  const std::vector<FapFrame> kept = reconstruct_sequence(full, frames);
  for (std::size_t f = 0; f < frames.size(); ++f)
    for (int fap : {3, 4, 5, 19})
      EXPECT_EQ(dropped[f].get(fap), kept[f].get(fap)) << f << " " << fap;
  SessionInfo with, without;
  with.codec = c;
  without.codec = full;
  EXPECT_LT(encode_session_info(with).size(), encode_session_info(without).size());
  CodecParams m4c = m4, m4want = m4;
  fit_codec(m4want, frames);
  EXPECT_FALSE(choose_transform(m4c, m, frames, {}));
  EXPECT_TRUE(m4c == m4want);
  EXPECT_TRUE(m4c.transform.empty());
}

// One steep FAP (FAP 6 moves its vertex 200x as far per unit as the others: the steep, cancelling
// columns of an in-span refit) leaves the other directions' levels as they were: one level of
// each still moves the mesh by kTransformStepEs0 x ES0. A floor scaled by the metric's trace
// (before 2026-12-24) gave them 0.71-0.85 of that, and so finer steps and more bits than the mesh
// needs.
TEST(TransformFit, OneSteepFapDoesNotRefineTheOthers) {
  FaceModel m;
  m.fapu.ES0 = 1.0;
  m.fapu.MNS0 = 1.024;  // 1e-3 model units per FAP unit (FAPs 3-5)
  m.fapu.MW0 = 1.024;   // FAP 6
  m.mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {1, 1, 0}};
  const std::array<double, 4> dy{1e-3, 2e-3, 1e-3, 0.2};  // model units per FAP unit
  m.fat.tables = {one_vertex_table(3, 0, 1.f), one_vertex_table(4, 1, 2.f),
                  one_vertex_table(5, 2, 1.f), one_vertex_table(6, 3, 200.f)};
  std::vector<FapFrame> frames;
  for (int k = 0; k < 200; ++k) {
    FapFrame f;
    const double t = k * 0.1;
    f.set(3, static_cast<float>(std::round(100 * std::sin(t))));
    f.set(4, static_cast<float>(std::round(60 * std::sin(1.3 * t + 1))));
    f.set(5, static_cast<float>(std::round(30 * std::cos(0.7 * t))));
    f.set(6, static_cast<float>(std::round(20 * std::sin(0.45 * t + 2))));
    frames.push_back(f);
  }
  CodecParams p;
  p.intra_period = 30;
  for (int fap : {3, 4, 5, 6}) p.mask.set(static_cast<std::size_t>(fap - 1));
  ASSERT_TRUE(fit_transform(p, m, frames));
  const FapTransform& t = p.transform;
  ASSERT_EQ(t.faps, (std::vector<std::uint8_t>{3, 4, 5, 6}));
  // Column k: FAP units per level -> vertex motion RMS. Slot 0 is FAP 6's (largest motion), its
  // basis entry ~0.56/256 FAP units rounds coarsely; the other three are the gentle FAPs'.

  int gentle = 0;
  for (int k = 0; k < 4; ++k) {
    if (t.basis[static_cast<std::size_t>(3 * 4 + k)] != 0) continue;  // moves FAP 6
    double sq = 0;
    for (int j = 0; j < 4; ++j) {
      const double d =
          dy[static_cast<std::size_t>(j)] * t.basis[static_cast<std::size_t>(j * 4 + k)] / 256.0;
      sq += d * d;
    }
    EXPECT_NEAR(std::sqrt(sq / 4), kTransformStepEs0, 0.02 * kTransformStepEs0)
        << "coefficient " << k;
    ++gentle;
  }
  EXPECT_EQ(gentle, 3);
}

TEST(AnalysisErrors, MissingFdpsAndBadNeutralFrame) {
  const BuiltinFace face = make_builtin_face(2000, 1);
  const FapSequence perf = make_builtin_performance(face, 0.4, 25.0, 1);
  AnalysisOptions o;
  o.progress = false;
  {
    FdpMap fdps;
    for (const auto& p : face.model.fdps.points)
      if (p.first.str() != "7.1") fdps.points.push_back(p);
    AnimatedMesh anim = builtin_animated(face, perf);
    try {
      analyse(anim, fdps, o);
      FAIL() << "expected an error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("missing FDPs 7.1"), std::string::npos) << e.what();
    }
  }
  {
    AnimatedMesh anim = builtin_animated(face, perf);
    o.neutral_frame = 99;
    try {
      analyse(anim, face.model.fdps, o);
      FAIL() << "expected an error";
    } catch (const Error& e) {
      EXPECT_NE(std::string(e.what()).find("--neutral-frame 99"), std::string::npos) << e.what();
    }
  }
}

}  // namespace
}  // namespace fapstream
