// --neutral-frame rest / auto (encoder/src/extract.cpp): the input's rest pose as the neutral,
// added as an extra analysis frame and dropped again, so the FAP output keeps the source's frames.
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "fapstream/common/files.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/tuning.hpp"

namespace fapstream {
namespace {

const std::string kGlb = std::string(FAPSTREAM_DATA_DIR) + "/threejs-facecap/facecap_decoded.glb";
const std::string kFdp = std::string(FAPSTREAM_SOURCE_DIR) + "/examples/facecap/facecap.fdp";

EncoderOptions builtin_options() {
  EncoderOptions o;
  o.vertices = 2000;
  o.seconds = 2.0;
  o.seed = 5;
  o.quiet = true;
  return o;
}

// The built-in face's performance starts at its neutral (docs/synth.md) and its rest pose is
// that neutral, so "rest" must give the same analysis as frame 0, with the frame count kept.
TEST(NeutralRest, BuiltinRestEqualsFrameZero) {
  EncoderOptions o = builtin_options();
  o.neutral_frame = 0;
  const AnalysisResult f0 = extract(o);
  o.neutral_frame = EncoderOptions::kNeutralRest;
  const AnalysisResult rest = extract(o);
  EXPECT_TRUE(rest.neutral_rest);
  EXPECT_FALSE(f0.neutral_rest);
  ASSERT_EQ(rest.faps.frames.size(), 50u);  // 2 s at 25 fps
  ASSERT_EQ(f0.faps.frames.size(), rest.faps.frames.size());
  EXPECT_EQ(rest.head_motion.size(), rest.faps.frames.size());
  EXPECT_NEAR(rest.model.fapu.ES0, f0.model.fapu.ES0, 1e-4 * f0.model.fapu.ES0);
  EXPECT_NEAR(rest.recon_rms_pct_es0, f0.recon_rms_pct_es0, 0.05);
  // Frame 0 of the output is the source's frame 0 (neutral): FAPs all (near) zero.
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (rest.faps.frames[0].has(fap) && !(fap >= 48 && fap <= 50)) {
      EXPECT_NEAR(rest.faps.frames[0].get(fap), 0.f, 2.f) << fap;
    }
}

TEST(NeutralRest, AutoIsFrameZeroForTheBuiltinFace) {
  EncoderOptions o = builtin_options();
  ASSERT_EQ(o.neutral_frame, EncoderOptions::kNeutralAuto);  // the default
  EXPECT_FALSE(extract(o).neutral_rest);
}

// Face Cap: frame 0 of the animation is an expression; auto picks the rest pose (morph
// weights 0), so frame 0's FAPs are no longer all zero, and the report says "rest".
TEST(NeutralRest, FacecapAutoUsesTheRestPose) {
  if (!std::filesystem::exists(kGlb)) FAIL() << "missing data: " << kGlb;
  EncoderOptions o;
  o.input = kGlb;
  o.fdp = kFdp;
  o.fat_source = "animation";  // the rest pose as neutral of a clip fit (shapes: always rest)
  o.quiet = true;
  const std::string dir = ::testing::TempDir() + "/fapstream_neutral_rest";
  std::filesystem::remove_all(dir);
  o.extract = dir;
  const AnalysisResult r = extract(o);
  write_extraction(dir, r, o);
  EXPECT_TRUE(r.neutral_rest);
  ASSERT_EQ(r.faps.frames.size(), 335u);
  if (!r.faps.head_translation.empty()) {
    EXPECT_EQ(r.faps.head_translation.size(), 335u);
  }
  // Frame 0 moves the jaw and lowers both upper eyelids relative to the rest pose (measured
  // FAP 3 = -169, FAPs 19 / 20 = 248 / 246); with frame 0 as neutral they would be 0.
  EXPECT_LT(r.faps.frames[0].get(3), -100.f);
  EXPECT_GT(r.faps.frames[0].get(19), 150.f);
  EXPECT_GT(r.faps.frames[0].get(20), 150.f);
  // Measured 0.046% ES0 (docs/facecap.md): the FAT reaches the mouth interior and the lower
  // teeth, which are separate parts of the head mesh, and turns each eye about its own axes.
  EXPECT_GT(r.recon_rms_pct_es0, 0.02);
  EXPECT_LT(r.recon_rms_pct_es0, 0.08);
  // The hold is off for bend_nose only: one step of it moves the mesh 1.7% of ES0 (its
  // least-squares FAT vectors are long; every other FAP is below 0.2%).
  const QuantTuning tuning = hold_tuning(r.model, 1, kDefaultHold);
  EXPECT_EQ(tuning.exempt.count(), 1u);
  EXPECT_TRUE(tuning.exempt.test(64 - 1));
  EXPECT_GT(fap_step_motion(r.model, 64, 1), 0.01 * r.model.fapu.ES0);
  // Face Cap's eye groups are tilted against the head frame: both eyes get fitted axes.
  ASSERT_EQ(r.eyes.size(), 2u);
  for (const EyeInfo& e : r.eyes) EXPECT_LT(e.axes[1][1], std::cos(5.0 * 3.14159265 / 180));
  const std::string report = read_text_file(dir + "/report.json");
  EXPECT_NE(report.find("\"axes_tilt_deg\""), std::string::npos) << report;
  EXPECT_NE(report.find("\"neutral_frame\": \"rest\""), std::string::npos) << report;
}

}  // namespace
}  // namespace fapstream
