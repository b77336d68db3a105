// Accuracy of the analysis on the built-in face, whose truth is known: FAPs, head rotation,
// FAT support and reconstruction (docs/extraction.md lists the measured numbers).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <set>
#include <vector>

#include <gtest/gtest.h>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/import.hpp"

namespace fapstream {
namespace {

struct BuiltinRun {
  BuiltinFace face;
  FapSequence truth;
  AnalysisResult result;
};

BuiltinRun run_builtin(HeadMotionMethod head, FatFitMethod fit, std::uint32_t vertices = 12000,
                       double keep_pct_es0 = AnalysisOptions{}.fat_keep_pct_es0) {
  BuiltinRun r{make_builtin_face(vertices, 3), {}, {}};
  r.truth = make_builtin_performance(r.face, 10.0, 25.0, 3);
  AnimatedMesh anim = builtin_animated(r.face, r.truth);
  AnalysisOptions o;
  o.head_motion = head;
  o.fat_fit = fit;
  o.fat_keep_pct_es0 = keep_pct_es0;
  o.progress = false;
  r.result = analyse(anim, r.face.model.fdps, o);
  return r;
}

const BuiltinRun& lsq_run() {
  static const BuiltinRun r =
      run_builtin(HeadMotionMethod::kLeastSquares, FatFitMethod::kLeastSquares);
  return r;
}

// Worst ratio (RMS error / peak |truth|) over the supported low-level FAPs except 48-50.
double worst_fap_ratio(const BuiltinRun& r, int* worst_fap) {
  double worst = 0;
  for (int fap : r.face.supported_faps) {
    if (fap >= 48 && fap <= 50) continue;
    double se = 0, peak = 0;
    for (std::size_t f = 0; f < r.truth.frames.size(); ++f) {
      const double t = r.truth.frames[f].get(fap);
      const double e = r.result.faps.frames[f].get(fap);
      EXPECT_TRUE(r.result.faps.frames[f].has(fap)) << "FAP " << fap;
      se += (e - t) * (e - t);
      peak = std::max(peak, std::abs(t));
    }
    if (peak == 0) continue;
    const double ratio = std::sqrt(se / static_cast<double>(r.truth.frames.size())) / peak;
    if (std::getenv("FAPSTREAM_VERBOSE"))
      std::printf("  FAP %d: rms %.2f%% of peak %.0f\n", fap, 100 * ratio, peak);
    if (ratio > worst) {
      worst = ratio;
      if (worst_fap) *worst_fap = fap;
    }
  }
  return worst;
}

// Worst angle (degrees) between the true and the extracted head rotation.
double worst_head_degrees(const BuiltinRun& r) {
  double worst = 0;
  for (std::size_t f = 0; f < r.truth.frames.size(); ++f) {
    const FapFrame& t = r.truth.frames[f];
    const FapFrame& e = r.result.faps.frames[f];
    const glm::mat3 rt = head_rotation(t.get(48), t.get(49), t.get(50));
    const glm::mat3 re = head_rotation(e.get(48), e.get(49), e.get(50));
    const glm::mat3 d = glm::transpose(rt) * re;
    const double c =
        std::clamp((static_cast<double>(d[0][0]) + d[1][1] + d[2][2] - 1) / 2, -1.0, 1.0);
    worst = std::max(worst, std::acos(c) * 180 / 3.14159265358979);
  }
  return worst;
}

// The built-in rig is MPEG-4-clean at the FDPs (each FDP moved only by its own FAPs,
// docs/synth.md), so eq. 1 is exact up to integer rounding: every FAP within 2% of its peak.
TEST(AnalysisBuiltin, AllFapsWithinTwoPercentOfPeak) {
  const BuiltinRun& r = lsq_run();
  int fap = 0;
  const double worst = worst_fap_ratio(r, &fap);
  std::printf(
      "worst FAP RMS error: %.4f%% of peak (FAP %d) over all %zu supported FAPs but 48-50\n",
      100 * worst, fap, r.face.supported_faps.size() - 3);
  EXPECT_LE(worst, 0.02) << "FAP " << fap;
}

// --eye-axes head (AnalysisOptions::fit_eye_axes false): the eyeballs turn about the head's own
// axes, and the built-in rig turns them about exactly those, so the gaze FAPs 23-26 read in the
// head frame are the truth within 2% of each one's peak, and the axes are the identity.
TEST(AnalysisBuiltin, HeadEyeAxesReadTheTrueGaze) {
  BuiltinRun r{make_builtin_face(8000, 3), {}, {}};
  r.truth = make_builtin_performance(r.face, 6.0, 25.0, 3);
  AnimatedMesh anim = builtin_animated(r.face, r.truth);
  AnalysisOptions o;
  o.progress = false;
  o.fit_eye_axes = false;
  r.result = analyse(anim, r.face.model.fdps, o);
  ASSERT_EQ(r.result.eyes.size(), 2u);
  for (const EyeInfo& e : r.result.eyes)
    for (int c = 0; c < 3; ++c)
      for (int k = 0; k < 3; ++k) EXPECT_EQ(e.axes[c][k], c == k ? 1.f : 0.f);
  int checked = 0;
  for (int fap = 23; fap <= 26; ++fap) {
    if (!std::count(r.face.supported_faps.begin(), r.face.supported_faps.end(), fap)) continue;
    double se = 0, peak = 0;
    for (std::size_t f = 0; f < r.truth.frames.size(); ++f) {
      const double t = r.truth.frames[f].get(fap), got = r.result.faps.frames[f].get(fap);
      se += (got - t) * (got - t);
      peak = std::max(peak, std::abs(t));
    }
    ASSERT_GT(peak, 0) << "FAP " << fap;
    EXPECT_LE(std::sqrt(se / static_cast<double>(r.truth.frames.size())), 0.02 * peak)
        << "FAP " << fap;
    ++checked;
  }
  EXPECT_EQ(checked, 4);
}

// --fat-ridge-foreign damps only the directions the training motion hardly excites, so the
// same clip's reconstruction stays close to the plain fit's (and the FAT keeps its tables).
TEST(AnalysisBuiltin, ForeignRidgeKeepsTheOwnFit) {
  const BuiltinRun& plain = lsq_run();
  BuiltinRun r{make_builtin_face(12000, 3), {}, {}};
  r.truth = make_builtin_performance(r.face, 10.0, 25.0, 3);
  AnimatedMesh anim = builtin_animated(r.face, r.truth);
  AnalysisOptions o;
  o.progress = false;
  o.fat_foreign_ridge = 1e-2;
  o.fat_foreign_below = 1e-3;  // the first threshold
  r.result = analyse(anim, r.face.model.fdps, o);
  // The recommended setting for retargeting (docs/retargeting.md): X 1e-1 at the default
  // threshold 1e-1 damps more directions, harder.
  AnalysisOptions rec;
  rec.progress = false;
  rec.fat_foreign_ridge = 1e-1;
  const AnalysisResult recommended = analyse(anim, r.face.model.fdps, rec);
  std::printf(
      "own reconstruction: %.4f%% ES0 plain, %.4f%% with the foreign ridge 1e-2 below "
      "1e-3, %.4f%% with 1e-1 below 1e-1\n",
      plain.result.recon_rms_pct_es0, r.result.recon_rms_pct_es0, recommended.recon_rms_pct_es0);
  EXPECT_EQ(r.result.model.fat.tables.size(), plain.result.model.fat.tables.size());
  EXPECT_LE(r.result.recon_rms_pct_es0, 1.1 * plain.result.recon_rms_pct_es0);  // 0.0168 / 0.0167
  EXPECT_EQ(recommended.model.fat.tables.size(), plain.result.model.fat.tables.size());
  // 0.0750 / 0.0167: this clip is the face's whole training, so every damped direction is its
  // own; the real heads' own captures pay far less (docs/retargeting.md: 0.20-0.36% ES0).
  EXPECT_LE(recommended.recon_rms_pct_es0, 5.0 * plain.result.recon_rms_pct_es0);
}

// The foreign ridge is X on the diagonal-normalised Gram's directions below fat_foreign_below
// of its largest eigenvalue. With a threshold above every eigenvalue each direction is foreign:
// D (X I) D = X diag(G), exactly a uniform relative ridge X (then fat_ridge on top:
// (1 + X)(1 + ridge) - 1). Pins the threshold's use and the normalisation.
TEST(AnalysisBuiltin, ForeignRidgeOnEveryDirectionIsTheUniformRidge) {
  const BuiltinFace face = make_builtin_face(4000, 3);
  const FapSequence truth = make_builtin_performance(face, 4.0, 25.0, 3);
  AnimatedMesh anim = builtin_animated(face, truth);
  AnalysisOptions o;
  o.progress = false;
  o.fat_foreign_ridge = 1e-2;
  o.fat_foreign_below = 2;  // above the largest eigenvalue itself: every direction
  const AnalysisResult every = analyse(anim, face.model.fdps, o);
  AnalysisOptions u;
  u.progress = false;
  u.fat_ridge = (1 + 1e-2) * (1 + o.fat_ridge) - 1;
  const AnalysisResult uniform = analyse(anim, face.model.fdps, u);
  o.fat_foreign_below = AnalysisOptions{}.fat_foreign_below;
  const AnalysisResult foreign = analyse(anim, face.model.fdps, o);
  std::printf(
      "own reconstruction: %.5f%% ES0 every direction, %.5f%% uniform ridge, %.5f%% "
      "foreign directions only\n",
      every.recon_rms_pct_es0, uniform.recon_rms_pct_es0, foreign.recon_rms_pct_es0);
  ASSERT_EQ(every.model.fat.tables.size(), uniform.model.fat.tables.size());
  double worst = 0, peak = 0;
  for (std::size_t t = 0; t < every.model.fat.tables.size(); ++t) {
    const FatTable& a = every.model.fat.tables[t];
    const FatTable& b = uniform.model.fat.tables[t];
    ASSERT_EQ(a.fap, b.fap);
    ASSERT_EQ(a.meshes.size(), b.meshes.size()) << "FAP " << a.fap;
    for (std::size_t e = 0; e < a.meshes.size(); ++e) {
      ASSERT_EQ(a.meshes[e].vertices, b.meshes[e].vertices) << "FAP " << a.fap;
      for (std::size_t i = 0; i < a.meshes[e].displacements.size(); ++i)
        for (int k = 0; k < 3; ++k) {
          worst = std::max(worst, double(std::abs(a.meshes[e].displacements[i][k] -
                                                  b.meshes[e].displacements[i][k])));
          peak = std::max(peak, double(std::abs(b.meshes[e].displacements[i][k])));
        }
    }
  }
  // Equal up to the solver's rounding (the Gram blocks' columns differ in scale by orders of
  // magnitude; measured 3e-5 of the largest entry); a threshold that were ignored would leave
  // most directions at the plain ridge, 1e-2 apart.
  std::printf("largest FAT entry difference %.3g of %.3g\n", worst, peak);
  EXPECT_GT(peak, 0);
  EXPECT_LE(worst, 1e-3 * peak);
  EXPECT_NEAR(every.recon_rms_pct_es0, uniform.recon_rms_pct_es0, 1e-4 * uniform.recon_rms_pct_es0);
  // The default threshold damps fewer directions: the own clip is reconstructed better.
  EXPECT_LT(foreign.recon_rms_pct_es0, every.recon_rms_pct_es0);
}

TEST(AnalysisBuiltin, HeadRotationWithinHalfDegree) {
  const BuiltinRun& r = lsq_run();
  const double lsq = worst_head_degrees(r);
  const BuiltinRun three =
      run_builtin(HeadMotionMethod::kThreePoint, FatFitMethod::kLeastSquares, 4000);
  const double tp = worst_head_degrees(three);
  std::printf("worst head rotation error: lsq %.4f deg, three-point %.4f deg\n", lsq, tp);
  EXPECT_LE(lsq, 0.5);
  // The default must be at least as accurate (both are ~0.03 deg on the clean rig).
  EXPECT_LE(lsq, tp + 0.01);
}

// FAT support per FAP against the truth: the vertices the rig moves by > 0.5% ES0 at the FAP's
// extreme values in the performance (builtin_fap_displacement with that FAP alone).
struct SupportScore {
  int fap = 0;
  std::size_t chosen = 0, truth = 0, both = 0;
  double precision() const {
    return chosen ? static_cast<double>(both) / static_cast<double>(chosen) : 1.0;
  }
  double recall() const {
    return truth ? static_cast<double>(both) / static_cast<double>(truth) : 1.0;
  }
};

std::vector<SupportScore> support_scores(const BuiltinRun& r) {
  const std::size_t nv = r.face.model.mesh.vertex_count();
  const double es0 = r.face.model.fapu.ES0;
  std::vector<glm::vec3> disp(nv);
  std::vector<SupportScore> out;
  for (int fap : r.face.supported_faps) {
    if ((fap >= 48 && fap <= 50) || (fap >= 23 && fap <= 26)) continue;  // rotations: no support
    SupportScore s;
    s.fap = fap;
    std::set<std::uint32_t> mine;
    if (const FatTable* t = r.result.model.fat.find(fap))
      for (const FatMeshEntry& e : t->meshes) mine.insert(e.vertices.begin(), e.vertices.end());
    float lo = 0, hi = 0;
    for (const FapFrame& f : r.truth.frames) {
      lo = std::min(lo, f.get(fap));
      hi = std::max(hi, f.get(fap));
    }
    std::set<std::uint32_t> truth;
    for (float v : {lo, hi}) {
      if (v == 0) continue;
      builtin_fap_displacement(r.face, fap, v, disp);
      for (std::uint32_t i = 0; i < nv; ++i)
        if (glm::length(disp[i]) > 0.005 * es0) truth.insert(i);
    }
    if (std::getenv("FAPSTREAM_DEBUG_FAP") &&
        std::atoi(std::getenv("FAPSTREAM_DEBUG_FAP")) == fap) {
      for (std::uint32_t v : truth) {
        if (mine.count(v)) continue;
        double m = 0;
        for (float val : {lo, hi}) {
          if (val == 0) continue;
          builtin_fap_displacement(r.face, fap, val, disp);
          m = std::max<double>(m, glm::length(disp[v]));
        }
        std::printf("  missed %u: %.3f%% ES0\n", v, 100 * m / es0);
      }
    }
    s.chosen = mine.size();
    s.truth = truth.size();
    for (std::uint32_t v : mine) s.both += truth.count(v);
    out.push_back(s);
  }
  return out;
}

// The support threshold set to the truth's definition (0.5% ES0; the default 0.35 keeps more
// of the small motions for the reconstruction and scores precision 0.78 on FAP 61).
TEST(AnalysisBuiltin, FatSupportPrecisionRecall) {
  static const BuiltinRun r =
      run_builtin(HeadMotionMethod::kLeastSquares, FatFitMethod::kLeastSquares, 12000, 0.5);
  double worst_p = 1, worst_r = 1;
  int wp = 0, wr = 0;
  const bool verbose = std::getenv("FAPSTREAM_VERBOSE") != nullptr;
  if (verbose)
    std::printf("  | FAP | chosen | true | precision | recall |\n  |---|---|---|---|---|\n");
  for (const SupportScore& s : support_scores(r)) {
    if (verbose)
      std::printf("  | %d | %zu | %zu | %.3f | %.3f |\n", s.fap, s.chosen, s.truth, s.precision(),
                  s.recall());
    if (s.truth == 0 && s.chosen == 0) continue;
    if (s.precision() < worst_p) {
      worst_p = s.precision();
      wp = s.fap;
    }
    if (s.recall() < worst_r) {
      worst_r = s.recall();
      wr = s.fap;
    }
    EXPECT_GE(s.precision(), 0.9) << "FAP " << s.fap << " precision (" << s.chosen << " chosen, "
                                  << s.truth << " true)";
    EXPECT_GE(s.recall(), 0.9) << "FAP " << s.fap << " recall (" << s.chosen << " chosen, "
                               << s.truth << " true)";
  }
  std::printf("worst FAT support precision %.3f (FAP %d), recall %.3f (FAP %d)\n", worst_p, wp,
              worst_r, wr);
}

// reconstruction_error evaluates the FAT its own (faster) way: it must agree with
// deform_reference. Frames = deform_reference of 40 extracted frames plus known offsets.
TEST(AnalysisBuiltin, ReconstructionErrorMatchesDeformReference) {
  const BuiltinRun& r = lsq_run();
  const FaceModel& model = r.result.model;
  const std::size_t nv = model.mesh.vertex_count();
  FapSequence faps;
  for (std::size_t f = 0; f < 40; ++f) faps.frames.push_back(r.result.faps.frames[f * 5]);
  AnimatedMesh frames;
  frames.mesh = model.mesh;
  frames.frames.resize(faps.frames.size() * nv);
  std::vector<glm::vec3> out(nv);
  double sum = 0, worst = 0;
  for (std::size_t f = 0; f < faps.frames.size(); ++f) {
    FapFrame fr = faps.frames[f];
    for (int h : {48, 49, 50}) fr.clear(h);
    deform_reference(model, fr, nullptr, out);
    for (std::size_t v = 0; v < nv; ++v) {
      // A known error on every 97th vertex, growing with the frame.
      const glm::vec3 off =
          v % 97 == 0 ? glm::vec3(1e-4f * static_cast<float>(f + 1), 0.f, -5e-5f) : glm::vec3(0.f);
      frames.frames[f * nv + v] = out[v] + off;
      sum += glm::dot(glm::dvec3(off), glm::dvec3(off));
      worst = std::max(worst, glm::length(glm::dvec3(off)));
    }
  }
  const auto [rms, max] = reconstruction_error(model, faps, frames, 2);
  const double want = std::sqrt(sum / static_cast<double>(nv * faps.frames.size()));
  EXPECT_NEAR(rms, want, 1e-3 * want);
  EXPECT_NEAR(max, worst, 2e-3 * worst);
}

TEST(AnalysisBuiltin, ReconstructionLsqBeatsPaper) {
  const BuiltinRun& r = lsq_run();
  const BuiltinRun paper = run_builtin(HeadMotionMethod::kLeastSquares, FatFitMethod::kPaper);
  std::printf("reconstruction rms/max %% ES0: lsq %.4f / %.4f, paper %.4f / %.4f (ratio %.1f)\n",
              r.result.recon_rms_pct_es0, r.result.recon_max_pct_es0,
              paper.result.recon_rms_pct_es0, paper.result.recon_max_pct_es0,
              paper.result.recon_rms_pct_es0 / r.result.recon_rms_pct_es0);
  EXPECT_LE(r.result.recon_rms_pct_es0, 0.5);
  EXPECT_LT(r.result.recon_rms_pct_es0, paper.result.recon_rms_pct_es0);
}

}  // namespace
}  // namespace fapstream
