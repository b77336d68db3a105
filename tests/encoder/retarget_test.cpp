// Retargeting (docs/retargeting.md): one head's FAPs played on another head's model, measured
// against that head driven directly by the same capture. Pins the foreign ridge's effect on two
// real rigs (Face Cap and Ready Player Me, Live Link capture S07; credits in data/*/SOURCE.md).
#include <cmath>
#include <cstdio>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

struct Head {
  EncoderOptions opt;
  AnalysisResult r;
  AnimatedMesh direct;  // driven by the capture, head motion removed, head frame
};

// Extracts `glb` with S07 (--fdp auto, the default FAT source `both`) and the foreign ridge X
// (its default threshold), and re-imports the capture's frames in the analysis' head frame.
Head extract_head(const std::string& glb, double foreign) {
  Head h;
  h.opt.input = std::string(FAPSTREAM_DATA_DIR) + "/" + glb;
  h.opt.weights = std::string(FAPSTREAM_DATA_DIR) + "/livelinkface-csv/S07-001.csv";
  h.opt.fdp = "auto";
  h.opt.fat_ridge_foreign = foreign;
  h.opt.quiet = true;
  h.r = extract(h.opt);
  h.direct = import_gltf_driven(h.opt.input, drive_from_livelink(read_livelink_csv(h.opt.weights)),
                                h.opt.meshes);
  EXPECT_EQ(h.direct.frame_count(), h.r.head_motion.size());
  for (std::size_t f = 0; f < h.direct.frame_count(); ++f) {
    const glm::mat3 rt = glm::transpose(h.r.head_motion[f].rotation);
    const glm::vec3 t = h.r.head_motion[f].translation;
    for (glm::vec3& p : h.direct.frame(f)) p = rt * (h.r.pose.apply(p) - t);
  }
  return h;
}

// R = RMS(played - direct) / RMS(neutral - direct) of a's FAPs on b's model through the range
// map (decoder --retarget-from a), head FAPs cleared; every 4th frame of the capture.
double retarget_r(const Head& a, const Head& b) {
  const FapRangeMap map(a.r.model.fat, b.r.model.fat);
  const std::size_t nv = b.direct.vertex_count();
  std::vector<glm::vec3> out(nv);
  double err = 0, motion = 0;
  for (std::size_t f = 0; f < std::min(a.r.faps.frames.size(), b.direct.frame_count()); f += 4) {
    FapFrame fr = a.r.faps.frames[f];
    for (int h = 48; h <= 50; ++h) fr.clear(h);
    map.apply(fr);
    deform_reference(b.r.model, fr, nullptr, out);
    const auto d = b.direct.frame(f);
    for (std::size_t v = 0; v < nv; ++v) {
      err += glm::dot(out[v] - d[v], out[v] - d[v]);
      motion += glm::dot(d[v] - b.r.model.mesh.positions[v], d[v] - b.r.model.mesh.positions[v]);
    }
  }
  return std::sqrt(err / motion);
}

// With --fat-ridge-foreign 1e-1 at its threshold 1e-1 both pairs play under the goal
// R <= 0.3 (bench_retarget, every frame: 0.262 / 0.216; at the old threshold 1e-3 0.301 / 0.238,
// with --fat-ridge 1e-3 instead 0.337 / 0.460),
// and each head's own S07 stays within the goals (0.112% / 0.322% ES0 with the FAPs fitted
// through the FAT, --fap-fit mesh; 0.218% / 0.359% with the FDP readings alone, which played
// the other head at 0.259 / 0.217; docs/extraction.md items 9 and 11).
TEST(Retarget, ForeignRidgeModelsPlayEachOthersStreamsUnderTheGoal) {
  const Head fc = extract_head("threejs-facecap/facecap_decoded.glb", 1e-1);
  const Head rpm = extract_head("heads/rpm-visage-male/male.glb", 1e-1);
  const double fc_rpm = retarget_r(fc, rpm), rpm_fc = retarget_r(rpm, fc);
  std::printf(
      "R with the range map: Face Cap -> RPM %.4f, RPM -> Face Cap %.4f; own %.3f%% / "
      "%.3f%% ES0\n",
      fc_rpm, rpm_fc, fc.r.recon_rms_pct_es0, rpm.r.recon_rms_pct_es0);
  EXPECT_LE(fc_rpm, 0.3);
  EXPECT_LE(rpm_fc, 0.3);
  EXPECT_NEAR(fc_rpm, 0.263, 0.01);  // every 4th frame: 0.2632
  EXPECT_NEAR(rpm_fc, 0.216, 0.01);  // 0.2159
  EXPECT_NEAR(fc.r.recon_rms_pct_es0, 0.112, 0.01);
  EXPECT_NEAR(rpm.r.recon_rms_pct_es0, 0.322, 0.01);
}

}  // namespace
}  // namespace fapstream
