// The FAT built from a head's own shapes (--fat-source shapes) on the Face Cap head: the
// training drive, and a model that plays captures it was not fitted on (docs/extraction.md).
// Head: Face Cap (Bannaflak, Niels Jansson); captures: Alexandre Donciu-Julin (MIT).
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <string>

#include <gtest/gtest.h>

#include "encoder/facecap_data.hpp"

#include "fapstream/common/error.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"
#include "fapstream/encoder/training.hpp"
#include "fapstream/protocol/preamble.hpp"

namespace fapstream {
namespace {

using namespace test_data;

FdpMap facecap_fdps() { return read_fdp_map(kFdp, import_gltf(kGlb).vertex_count()); }

std::size_t target(const MorphDrive& d, const std::string& name) {
  const auto it = std::find(d.targets.begin(), d.targets.end(), name);
  return static_cast<std::size_t>(it - d.targets.begin());
}

TEST(ShapeTraining, FacecapDriveCoversEveryTargetAndCouplesTheGaze) {
  REQUIRE_FACECAP();
  const ShapeTraining t = make_shape_training(kGlb, facecap_fdps());
  const MorphDrive& d = t.drive;
  const std::size_t nt = d.targets.size(), nf = d.frames();
  ASSERT_EQ(nt, 52u);
  // tongueOut moves nothing on this head.
  ASSERT_EQ(t.empty, std::vector<std::string>{"tongueOut"});
  // 51 live targets less the 8 gaze shapes, alone at 1/4 .. 1; 48 mixtures each; a 5 x 5
  // gaze grid without its centre; frame 0 the rest pose.
  EXPECT_EQ(t.singles, 43u * 4);
  EXPECT_EQ(t.random, 43u * 48);
  EXPECT_EQ(t.eye_frames, 24u);
  EXPECT_GT(t.pairs, 0u);
  EXPECT_EQ(nf, 1 + t.singles + t.pairs + t.random + t.eye_frames);
  ASSERT_EQ(d.left_eye.size(), nf);
  ASSERT_EQ(d.right_eye.size(), nf);
  for (std::size_t k = 0; k < nt; ++k) EXPECT_EQ(d.weights[k], 0.f);
  for (float w : d.weights) {
    EXPECT_GE(w, 0.f);
    EXPECT_LE(w, 1.f);
  }
  // The last frame of the grid looks right and down (yaw 0.5, pitch 0.4 rad): the left eye
  // looks in, the right one out, both down; the gaze shapes follow with ARKit's gains.
  const std::size_t last = nf - 1;
  EXPECT_FLOAT_EQ(d.left_eye[last].x, 0.5f);
  EXPECT_FLOAT_EQ(d.left_eye[last].y, 0.4f);
  const float* w = d.weights.data() + last * nt;
  EXPECT_FLOAT_EQ(w[target(d, "eyeLookIn_L")], 1.f);  // 2.2 x 0.5, capped
  EXPECT_FLOAT_EQ(w[target(d, "eyeLookOut_R")], 0.55f);
  EXPECT_FLOAT_EQ(w[target(d, "eyeLookOut_L")], 0.f);
  EXPECT_NEAR(w[target(d, "eyeLookDown_L")], 0.652f, 1e-6);
  EXPECT_FLOAT_EQ(w[target(d, "eyeLookUp_R")], 0.f);
  // The mixtures that look somewhere turn the right eye in by ARKit's vergence (LeftEyeYaw -
  // RightEyeYaw = -0.063 rad in every capture), +-0.03, and pitch it +-0.01 apart; each eye's
  // gaze shapes follow its own angles.
  std::size_t verged = 0;
  for (std::size_t f = 0; f < nf; ++f) {
    const glm::vec3 l = d.left_eye[f], r = d.right_eye[f];
    if (l == r) continue;
    ++verged;
    EXPECT_GE(r.x - l.x, 0.033f - 1e-6f) << f;
    EXPECT_LE(r.x - l.x, 0.093f + 1e-6f) << f;
    EXPECT_LE(std::fabs(r.y - l.y), 0.01f + 1e-6f) << f;
    const float* wf = d.weights.data() + f * nt;
    EXPECT_FLOAT_EQ(wf[target(d, "eyeLookOut_R")], std::min(1.f, 1.1f * std::max(r.x, 0.f)));
    EXPECT_FLOAT_EQ(wf[target(d, "eyeLookIn_L")], std::min(1.f, 2.2f * std::max(l.x, 0.f)));
  }
  EXPECT_GT(verged, t.random / 3);
  EXPECT_LT(verged, t.random * 2 / 3);
  // Same options, same drive.
  EXPECT_EQ(make_shape_training(kGlb, facecap_fdps()).drive.weights, d.weights);
}

TEST(ShapeTraining, RefusesAHeadWithoutNamedTargets) {
  REQUIRE_FACECAP();
  const std::string dir = ::testing::TempDir() + "/fapstream_shapes_none";
  std::filesystem::create_directories(dir);
  // A glTF triangle without morph targets.
  const std::string tri =
      R"({"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],)"
      R"("meshes":[{"primitives":[{"attributes":{"POSITION":0}}]}],)"
      R"("accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3",)"
      R"("min":[0,0,0],"max":[1,1,0]}],"bufferViews":[{"buffer":0,"byteLength":36}],)"
      R"("buffers":[{"byteLength":36,"uri":"data:application/octet-stream;base64,)"
      R"(AAAAAAAAAAAAAAAAAACAPwAAAAAAAAAAAAAAAAAAgD8AAAAA"}]})";
  write_file_atomic(dir + "/tri.gltf", tri);
  FdpMap none;
  try {
    make_shape_training(dir + "/tri.gltf", none);
    FAIL() << "no error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("no named morph targets"), std::string::npos) << e.what();
  }
  std::filesystem::remove_all(dir);
}

// R = RMS(played - direct) / RMS(neutral - direct) of `clip` played on `model`.
double ratio(AnalysisResult model, AnimatedMesh clip) {
  AnalysisOptions ao;
  ao.progress = false;
  play_clip(model, clip, ao);
  return 0.01 * model.recon_rms_pct_es0 * model.model.fapu.ES0 /
         motion_rms(model.model.mesh.positions, clip);
}

// The promise of the higher mode: a model made once plays a capture it has never seen. S88's
// first 600 frames (eye angles kept, head still) on the shapes FAT, on the FAT fitted to the
// head's own animation and on the drive + own animation together (the default without
// --weights, in the targets' span; measured R 0.020, 1.55 and 0.021; the last was 0.90 while
// the drive's eyes had no vergence and the fit was free, docs/extraction.md items 9-10; the
// whole matrix: bench_generalisation).
TEST(ShapesFat, PlaysACaptureItWasNotFittedOn) {
  REQUIRE_FACECAP();
  const FdpMap fdps = facecap_fdps();
  AnalysisOptions ao;
  ao.progress = false;
  MorphDrive d = drive_from_livelink(read_livelink_csv(kCsvDir + "S88-001.csv", 600));
  d.head.clear();
  const AnimatedMesh s88 = import_gltf_driven(kGlb, d);
  const AnalysisResult shapes = analyse_shapes(kGlb, fdps, ao);
  EXPECT_EQ(shapes.fat_source, "shapes");
  AnimatedMesh own = import_gltf(kGlb);
  const AnalysisResult own_fat = analyse_animation(own, fdps, ao, true);
  const double r_shapes = ratio(shapes, s88);
  const double r_own = ratio(own_fat, s88);
  EXPECT_LT(r_shapes, 0.12);
  EXPECT_LT(r_shapes, 0.3 * r_own) << "own-animation FAT: R " << r_own;
  MorphDrive own_weights;  // as the encoder fits it: in the targets' span
  AnimatedMesh own_clip = import_gltf(kGlb, 0, {}, &own_weights);
  const AnalysisResult both = analyse_shapes(kGlb, fdps, ao, {}, &own_clip, &own_weights);
  EXPECT_EQ(both.fat_source, "both");
  const double r_both = ratio(both, s88);
  EXPECT_LT(r_both, 0.06);
  std::printf("R on S88's first 600 frames: shapes %.4f, own animation %.4f, both %.4f\n", r_shapes,
              r_own, r_both);
  // Every FAP of the capture stays inside the range the shapes FAT was fitted on.
  AnalysisResult played = shapes;
  AnimatedMesh clip = s88;
  play_clip(played, clip, ao);
  FatRangeCounter range(played.model.fat);
  for (const FapFrame& f : played.faps.frames) range.add(f);
  EXPECT_EQ(range.frames_outside(), 0u);
}

// Face Cap's own animation turns its eyes pitch first, the drive (Live Link) yaw first: with
// --eye-axes clip the `both` model's eyes take the clip's axes (tilted ~14 degrees, which
// absorb the other order's roll) and the clip plays at 0.026% ES0 instead of 0.102 (measured;
// the eyeballs 0.011 / 0.010% against 0.061 / 0.079), and a capture's eyes pay for it (S88's
// first 600 frames, eyes kept: R 0.076 against 0.021; docs/extraction.md).
TEST(ShapesFat, EyeAxesFromTheClipPlayItsOwnEyes) {
  REQUIRE_FACECAP();
  const FdpMap fdps = facecap_fdps();
  AnalysisOptions ao;
  ao.progress = false;
  MorphDrive own_weights;
  AnimatedMesh own_clip = import_gltf(kGlb, 0, {}, &own_weights);
  AnimatedMesh again = own_clip;
  const AnalysisResult drive_axes = analyse_shapes(kGlb, fdps, ao, {}, &own_clip, &own_weights);
  ao.eye_axes_from_clip = true;
  const AnalysisResult clip_axes = analyse_shapes(kGlb, fdps, ao, {}, &again, &own_weights);
  EXPECT_GT(drive_axes.recon_rms_pct_es0, 0.08);
  EXPECT_LT(clip_axes.recon_rms_pct_es0, 0.035);
  ASSERT_EQ(clip_axes.eyes.size(), 2u);
  for (std::size_t e = 0; e < 2; ++e) {
    // The yaw axis (column 1) leans back: ~7 degrees on the drive, ~14 on the clip.
    const double tilt_drive = std::acos(drive_axes.eyes[e].axes[1][1]) * 180 / 3.14159265;
    const double tilt_clip = std::acos(clip_axes.eyes[e].axes[1][1]) * 180 / 3.14159265;
    EXPECT_NEAR(tilt_drive, 7.3, 1.0) << "eye " << e;
    EXPECT_NEAR(tilt_clip, 14.2, 1.0) << "eye " << e;
    // The centre is the drive's either way (the FAT's pivot, fitted on the larger turns).
    EXPECT_EQ(clip_axes.eyes[e].centre, drive_axes.eyes[e].centre);
  }
  std::printf("own animation on both: %.4f%% ES0 (drive's eye axes), %.4f%% (the clip's)\n",
              drive_axes.recon_rms_pct_es0, clip_axes.recon_rms_pct_es0);
}

// --eye-axes auto: the clip's axes only where the run streams the clip it analyses.
TEST(ShapesFat, EyeAxesAutoFollowTheRun) {
  EncoderOptions o;
  o.input = "head.glb";
  EXPECT_EQ(resolve_eye_axes(o), "fitted");  // no mode: nothing is streamed
  o.listen = "127.0.0.1:0";
  EXPECT_EQ(resolve_eye_axes(o), "clip");
  o.extract = "out";  // --extract wins: its model may serve a phone later
  EXPECT_EQ(resolve_eye_axes(o), "fitted");
  o.extract.clear();
  o.livelink = "127.0.0.1:11111";  // live input speaks the captures' convention
  EXPECT_EQ(resolve_eye_axes(o), "fitted");
  o.livelink.clear();
  o.listen.clear();
  o.publish = "nats://127.0.0.1:4222";
  EXPECT_EQ(resolve_eye_axes(o), "clip");
  o.publish.clear();
  o.http = "127.0.0.1:0";
  EXPECT_EQ(resolve_eye_axes(o), "clip");
  for (const char* given : {"fitted", "clip", "head"}) {
    o.eye_axes = given;
    EXPECT_EQ(resolve_eye_axes(o), given);
  }
}

// --fat-source both with --weights: the capture's weights are known, so the FAT fitted on the
// drive and the capture is refitted in the targets' span too. Measured on S07's first 300
// frames (head still, eyes kept): Fat payload 109,731 against 357,972 bytes, the capture's own
// error 0.046 against 0.051% ES0, S88's first 300 (never seen) R 0.025 against 0.034
// (docs/extraction.md item 10); 0.030% / R 0.0128 with the FAPs fitted through the FAT, and
// 0.0138% / R 0.0118 since the drive's eyes turn as Live Link's (its roll; the bounds below
// fail with the drive's old roll 0).
TEST(ShapesFat, BothWithKnownWeightsStaysInTheTargetsSpan) {
  REQUIRE_FACECAP();
  const FdpMap fdps = facecap_fdps();
  AnalysisOptions ao;
  ao.progress = false;
  auto capture = [](const char* csv) {
    MorphDrive d = drive_from_livelink(read_livelink_csv(kCsvDir + csv, 300));
    d.head.clear();
    return d;
  };
  const MorphDrive s07 = capture("S07-001.csv");
  const AnimatedMesh s88 = import_gltf_driven(kGlb, capture("S88-001.csv"));
  AnimatedMesh clip = import_gltf_driven(kGlb, s07), clip2 = clip;
  const AnalysisResult span = analyse_shapes(kGlb, fdps, ao, {}, &clip, &s07);
  const AnalysisResult free = analyse_shapes(kGlb, fdps, ao, {}, &clip2);
  ASSERT_EQ(span.fat_source, "both");
  const std::size_t span_bytes = code_preamble(span.model).fat_payload.size();
  const std::size_t free_bytes = code_preamble(free.model).fat_payload.size();
  const double r_span = ratio(span, s88), r_free = ratio(free, s88);
  std::printf("Fat payload %zu / %zu B, S07 %.4f / %.4f%% ES0, S88 R %.4f / %.4f\n", span_bytes,
              free_bytes, span.recon_rms_pct_es0, free.recon_rms_pct_es0, r_span, r_free);
  EXPECT_LT(span_bytes, free_bytes / 2);
  EXPECT_LE(span.recon_rms_pct_es0, 1.05 * free.recon_rms_pct_es0);
  EXPECT_LT(span.recon_rms_pct_es0, 0.02);
  EXPECT_LT(r_span, 0.0125);
}

// The shapes FAT is refitted inside the span of the head's targets (rounded to the Fat
// payload's basis grid), and the model carries them: the Fat payload with them as its basis
// is a fraction of protocol 4's coding of the same FAT and decodes to the same FAT bit for bit
// (measured: 107,726 against 354,439 bytes; docs/codec.md, protocol 5).
TEST(ShapesFat, LiesInTheTargetsSpanAndCodesWithThemAsItsBasis) {
  REQUIRE_FACECAP();
  AnalysisOptions ao;
  ao.progress = false;
  const AnalysisResult shapes = analyse_shapes(kGlb, facecap_fdps(), ao);
  const FaceModel& m = shapes.model;
  ASSERT_EQ(m.targets.size(), 51u);  // 52 minus the empty tongueOut
  // Each target on the basis grid, in the head frame, on vertices it really moves.
  const double grid = basis_step(m.fapu.ES0);
  std::size_t entries = 0;
  for (const MorphTarget& t : m.targets) {
    ASSERT_EQ(t.vertices.size(), t.offsets.size());
    EXPECT_TRUE(std::is_sorted(t.vertices.begin(), t.vertices.end()));
    entries += t.vertices.size();
    for (const glm::vec3& d : t.offsets) {
      EXPECT_GE(glm::length(d), 2e-4 * m.fapu.ES0 * 0.999);
      for (int a = 0; a < 3; ++a)
        EXPECT_NEAR(double(d[a]) / grid, std::nearbyint(double(d[a]) / grid), 1e-3);
    }
  }
  EXPECT_GT(entries, 10000u);
  const auto nv = static_cast<std::uint32_t>(m.mesh.positions.size());
  const std::vector<std::uint8_t> without = encode_fat_message(m.fat, nv, m.mesh.triangles, m.fapu);
  const CodedPreamble c = code_preamble(m);
  EXPECT_LT(c.fat_payload.size(), without.size() / 2);
  const Fat plain = decode_fat_message(without, nv, m.mesh.triangles);
  ASSERT_EQ(c.model.fat.tables.size(), plain.tables.size());
  for (std::size_t t = 0; t < plain.tables.size(); ++t) {
    ASSERT_EQ(c.model.fat.tables[t].meshes.size(), plain.tables[t].meshes.size());
    for (std::size_t e = 0; e < plain.tables[t].meshes.size(); ++e) {
      EXPECT_EQ(c.model.fat.tables[t].meshes[e].vertices, plain.tables[t].meshes[e].vertices);
      EXPECT_EQ(c.model.fat.tables[t].meshes[e].displacements,
                plain.tables[t].meshes[e].displacements);
    }
  }
}

// --weights with the default FAT source ("both"): the FAT is fitted on the shapes drive and
// the capture together; with "shapes" the capture makes only the FAP stream. The report says
// which and lists the fitted ranges.
TEST(ShapesFat, ExtractReportsSourceAndRanges) {
  REQUIRE_FACECAP();
  const std::string dir = ::testing::TempDir() + "/fapstream_shapes_extract";
  std::filesystem::remove_all(dir);
  EncoderOptions o;
  o.input = kGlb;
  o.fdp = kFdp;
  o.weights = kCsvDir + "S07-001.csv";
  o.quiet = true;
  o.extract = dir;
  ASSERT_EQ(resolve_fat_source(o), "both");  // auto: named morph targets and a capture
  const AnalysisResult r = extract(o);
  write_extraction(dir, r, o);
  EXPECT_EQ(r.fat_source, "both");
  EXPECT_EQ(r.faps.frames.size(), 2028u);
  EXPECT_GT(r.training_frames, 2028u + 1000u);
  // Measured 0.040% ES0 in the targets' span with the FDP readings (the free fit 0.047%; on S07
  // alone 0.035%), 0.031% with the FAPs fitted through the FAT.
  std::printf("S07: %.4f%% ES0\n", r.recon_rms_pct_es0);
  EXPECT_LT(r.recon_rms_pct_es0, 0.05);
  const std::string report = read_text_file(dir + "/report.json");
  EXPECT_NE(report.find("\"fat_source\": \"both\""), std::string::npos);
  EXPECT_NE(report.find("\"empty_targets\": [\"tongueOut\"]"), std::string::npos);
  EXPECT_NE(report.find("\"fat_ridge\": 1e-07,"), std::string::npos);  // --fat-ridge default
  EXPECT_NE(report.find("\"fat_fitted_range\": {\"3\": ["), std::string::npos);
  EXPECT_NE(
      report.find("\"frames_outside_fat_range\": " + std::to_string(r.frames_outside_fat_range)),
      std::string::npos);
  // The stream's FAPs fitted through the FAT (--fap-fit mesh, the default): report.json says
  // how far, and the error it states is the fitted one (measured 0.029 -> 0.015% ES0 where the
  // FAT moves the mesh; the FDPs' motion moved by 0.008% ES0 rms of its 4.85%).
  EXPECT_EQ(r.fap_fit, "mesh");
  EXPECT_GT(r.fap_refine.frames_moved, 2000u);
  EXPECT_LT(r.fap_refine.rms_after, 0.8 * r.fap_refine.rms_before);
  EXPECT_LT(r.fap_refine.shift_rms, 0.01 * r.fap_refine.value_rms);
  EXPECT_NE(report.find("\"fap_fit\": {\"method\": \"mesh\", \"fdp_rms_pct_es0\": "),
            std::string::npos);
  // Without --weights the file's own animation is the clip: both again, in the targets' span
  // (measured 0.091% ES0 on the own clip, 0.117% with the FDP readings, the shapes FAT 0.307%;
  // preamble 139,511 B).
  o.weights.clear();
  ASSERT_EQ(resolve_fat_source(o), "both");
  const AnalysisResult own = extract(o);
  EXPECT_EQ(own.fat_source, "both");
  EXPECT_EQ(own.faps.frames.size(), 335u);
  const CodedPreamble c = code_preamble(own.model);
  std::printf("own animation: %.4f%% ES0, preamble %zu B\n", own.recon_rms_pct_es0,
              c.model_payload.size() + c.fat_payload.size());
  EXPECT_LT(own.recon_rms_pct_es0, 0.15);
  EXPECT_LT(c.model_payload.size() + c.fat_payload.size(), 166000u);
  o.fat_source = "shapes";
  EXPECT_EQ(resolve_fat_source(o), "shapes");
  o.fat_source = "animation";
  EXPECT_EQ(resolve_fat_source(o), "animation");
  o.input = "head.obj";
  o.fat_source = "shapes";
  EXPECT_THROW(resolve_fat_source(o), Error);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace fapstream
