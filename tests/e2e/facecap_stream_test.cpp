// The Face Cap head end to end over loopback: `encoder --input facecap_decoded.glb --fdp ...
// --listen` (its own animation, and a Live Link capture through --weights) to `decoder
// --connect`. Head, targets and animation by Face Cap (Bannaflak); Live Link capture S88 by
// Alexandre Donciu-Julin (MIT).
#include <cmath>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"
#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/protocol/fap_codec.hpp"

namespace fapstream::e2e {
namespace {

const std::string kGlb = std::string(FAPSTREAM_DATA_DIR) + "/threejs-facecap/facecap_decoded.glb";
const std::string kFdp = std::string(FAPSTREAM_SOURCE_DIR) + "/examples/facecap/facecap.fdp";

#define REQUIRE_FACECAP() \
  if (!std::filesystem::exists(kGlb)) FAIL() << "missing data: " << kGlb

// The decoded stream of the own animation equals the extraction's FAPs to the default hold
// (one quantiser step; fitted ranges: nothing clamped), with the whole model sent in higher
// mode, within the 4 kbit/s goal at 30 fps.
TEST(FacecapStream, OwnAnimationDecodesToTheExtractedFaps) {
  REQUIRE_FACECAP();
  const std::string dir = fresh_dir();
  auto ex = std::make_unique<Child>(
      std::vector<std::string>{FAPSTREAM_ENCODER_EXE, "--input", kGlb, "--fdp", kFdp,
                               "--fat-source", "animation", "--extract", dir + "/ex", "--quiet"},
      dir + "/extract.log");
  ASSERT_EQ(ex->wait(120), 0) << ex->log();
  // The FAT fitted on the clip itself (the stream's figure of docs/benchmarks.md §5); the FAP
  // stream does not depend on the FAT but the hold's exemptions do.
  // The scalar codec (every FAP on its own grid): --fap-transform off.
  Encoder enc = start_encoder(dir, {"--input", kGlb, "--fdp", kFdp, "--fat-source", "animation",
                                    "--clients", "1", "--fap-transform", "off"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto dec = start_decoder(
      dir, enc.port, {"--save-fap", dir + "/got.fap", "--stats-json", dir + "/s.json"}, "dec");
  ASSERT_EQ(dec->wait(120), 0) << dec->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();

  const std::string js = read_file(dir + "/s.json");
  EXPECT_EQ(json_number(js, "frames"), 335);
  EXPECT_EQ(json_number(js, "vertex_count"), 4368);
  EXPECT_NEAR(json_number(js, "fps"), 30.0, 1e-3);
  // Measured 124.8 bits/frame (docs/benchmarks.md §5); 4 kbit/s at 30 fps is 133.3.
  EXPECT_GT(json_number(js, "fap_bits_per_frame"), 100);
  EXPECT_LT(json_number(js, "fap_bits_per_frame"), 4000.0 / 30.0);
  const FapSequence want = read_fap_file(dir + "/ex/anim.fap");
  const FapSequence got = read_fap_file(dir + "/got.fap");
  ASSERT_EQ(got.frames.size(), want.frames.size());
  // anim.fap holds the FAPs rounded to integers (within 1/2 of the extracted value), the
  // stream multiples of the quantiser step (QP x fap_quant 1) within kDefaultHold steps of it.
  int differ = 0;
  for (std::size_t k = 0; k < want.frames.size(); ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      if (!want.frames[k].has(fap)) continue;
      ASSERT_TRUE(got.frames[k].has(fap)) << "frame " << k << " FAP " << fap;
      const double step = fap_info(fap).quant_step;
      const double d = std::abs(got.frames[k].get(fap) - want.frames[k].get(fap));
      ASSERT_LE(d, kDefaultHold * step + 0.5 + 1e-3) << "frame " << k << " FAP " << fap;
      differ += d > 0;
    }
  EXPECT_GT(differ, 0);  // the stream is quantised (steps 2, 4, 128, 170 show)
}

// The default stream of a long capture (Live Link S88 through --weights, 1,939 frames): the
// encoder keeps the transform (docs/codec.md "Transform"; the 335 frames of the own animation
// do not pay its 4 KB table back, so they stay FAP by FAP). Its FAPs no longer sit on per-FAP
// grids, so it is judged where it matters, on the mesh: the extracted model deformed by the
// received FAPs against the same model deformed by the extraction's, RMS over every vertex and
// frame (bench_rate_distortion: 46.4 bits/frame at 0.063% ES0 end to end with the model's own
// 0.036%; this is the codec's share alone), at about half the scalar codec's 85.6 bits/frame.
TEST(FacecapStream, TransformCodedStreamStaysOnTheMesh) {
  REQUIRE_FACECAP();
  const std::string dir = fresh_dir();
  const std::string csv = std::string(FAPSTREAM_DATA_DIR) + "/livelinkface-csv/S88-001.csv";
  const std::vector<std::string> head = {"--input",   kGlb, "--fdp",        kFdp,
                                         "--weights", csv,  "--fat-source", "animation"};
  std::vector<std::string> ex_args = {FAPSTREAM_ENCODER_EXE};
  ex_args.insert(ex_args.end(), head.begin(), head.end());
  ex_args.insert(ex_args.end(), {"--extract", dir + "/ex", "--quiet"});
  auto ex = std::make_unique<Child>(ex_args, dir + "/extract.log");
  ASSERT_EQ(ex->wait(120), 0) << ex->log();
  // The extraction's model and FAPs (the same analysis the encoder would run again: half this
  // test's time under ASan): the .fap holds the analysis's fractions exactly.
  Encoder enc =
      start_encoder(dir, {"--fap", dir + "/ex/anim.fap", "--model", dir + "/ex", "--clients", "2"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  EXPECT_NE(enc.child->log().find("FAPs transform-coded"), std::string::npos) << enc.child->log();
  auto dec = start_decoder(
      dir, enc.port, {"--save-fap", dir + "/got.fap", "--stats-json", dir + "/s.json"}, "dec");
  auto whole =
      start_decoder(dir, enc.port, {"--save-fap", dir + "/int.fap", "--fap-integers"}, "int");
  ASSERT_EQ(dec->wait(120), 0) << dec->log();
  ASSERT_EQ(whole->wait(120), 0) << whole->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const std::string js = read_file(dir + "/s.json");
  EXPECT_EQ(json_number(js, "frames"), 1939);
  EXPECT_LT(json_number(js, "fap_bits_per_frame"), 60);
  EXPECT_GT(json_number(js, "fap_bits_per_frame"), 25);
  const FaceModel model = load_model_dir(dir + "/ex");
  const FapSequence want = read_fap_file(dir + "/ex/anim.fap");
  const FapSequence got = read_fap_file(dir + "/got.fap");
  ASSERT_EQ(got.frames.size(), want.frames.size());
  const double rms_pct = mesh_rms_pct_es0(model, want.frames, got.frames);
  EXPECT_LT(rms_pct, 0.07);
  EXPECT_GT(rms_pct, 0.005);  // quantised
  // The decoded values carry the transform's 1/256 fractions; --fap-integers writes them
  // rounded to whole units (what an integer-only .fap reader wants).
  const FapSequence ints = read_fap_file(dir + "/int.fap");
  ASSERT_EQ(ints.frames.size(), got.frames.size());
  std::size_t fractional = 0, values = 0;
  for (std::size_t k = 0; k < got.frames.size(); ++k)
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      if (!got.frames[k].has(fap)) continue;
      ++values;
      const float v = got.frames[k].get(fap);
      fractional += v != std::nearbyint(v);
      ASSERT_EQ(ints.frames[k].get(fap), std::nearbyint(v)) << k << " " << fap;
    }
  EXPECT_GT(fractional, values / 2);
}

// A Live Link capture drives the head; the decoder dumps every frame of the received model.
TEST(FacecapStream, LiveLinkCaptureDumpsEveryFrame) {
  REQUIRE_FACECAP();
  const std::string dir = fresh_dir();
  {  // The header and first 40 rows of S88 (all with a face).
    std::ifstream in(std::string(FAPSTREAM_DATA_DIR) + "/livelinkface-csv/S88-001.csv");
    std::ofstream out(dir + "/cap.csv");
    std::string line;
    for (int i = 0; i < 41 && std::getline(in, line); ++i) out << line << "\n";
  }
  Encoder enc = start_encoder(
      dir, {"--input", kGlb, "--weights", dir + "/cap.csv", "--fdp", kFdp, "--clients", "1"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto dec = start_decoder(
      dir, enc.port,
      {"--dump", dir + "/frames", "--format", "obj", "--stats-json", dir + "/s.json"}, "dec");
  ASSERT_EQ(dec->wait(120), 0) << dec->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  EXPECT_EQ(json_number(read_file(dir + "/s.json"), "frames"), 40);
  std::size_t files = 0;
  for (const auto& e : std::filesystem::directory_iterator(dir + "/frames"))
    files += e.path().extension() == ".obj";
  EXPECT_EQ(files, 40u);
  const std::vector<float> first = obj_positions(dir + "/frames/frame_000000.obj");
  const std::vector<float> last = obj_positions(dir + "/frames/frame_000039.obj");
  ASSERT_EQ(first.size(), 3u * 4368);
  ASSERT_EQ(last.size(), first.size());
  double moved = 0;  // the face moves between the first and the last frame
  for (std::size_t i = 0; i < first.size(); ++i)
    moved = std::max(moved, double(std::abs(last[i] - first[i])));
  EXPECT_GT(moved, 1e-3);
  for (float x : last) ASSERT_TRUE(std::isfinite(x));
}

// A model made from a short clip knows only that clip's FAP ranges: the decoder counts the
// frames of another stream that leave them, the same count as FatRangeCounter on the model.
TEST(FacecapStream, DecoderCountsFramesOutsideTheFatRange) {
  REQUIRE_FACECAP();
  const std::string dir = fresh_dir();
  auto prefix = [&](const std::string& csv, int rows, const std::string& out_path) {
    std::ifstream in(std::string(FAPSTREAM_DATA_DIR) + "/livelinkface-csv/" + csv);
    std::ofstream out(out_path);
    std::string line;
    for (int i = 0; i <= rows && std::getline(in, line); ++i) out << line << "\n";
  };
  prefix("S88-001.csv", 40, dir + "/narrow.csv");  // a narrow range of motion
  prefix("S07-001.csv", 60, dir + "/other.csv");
  for (const std::string name : {"narrow", "other"}) {
    auto ex = std::make_unique<Child>(
        std::vector<std::string>{FAPSTREAM_ENCODER_EXE, "--input", kGlb, "--weights",
                                 dir + "/" + name + ".csv", "--fdp", kFdp, "--fat-source",
                                 "animation", "--extract", dir + "/" + name, "--quiet"},
        dir + "/extract_" + name + ".log");
    ASSERT_EQ(ex->wait(120), 0) << ex->log();
  }
  const FaceModel narrow = load_model_dir(dir + "/narrow");
  const FapSequence other = read_fap_file(dir + "/other/anim.fap");
  FatRangeCounter want(narrow.fat);
  for (const FapFrame& f : other.frames) want.add(f);
  ASSERT_GT(want.frames_outside(), 0u);  // S07's start leaves S88's first 40 frames' ranges
  auto dec = std::make_unique<Child>(
      std::vector<std::string>{FAPSTREAM_DECODER_EXE, "--play", dir + "/other/anim.fap", "--model",
                               dir + "/narrow", "--dump", dir + "/f", "--format", "ply"},
      dir + "/play.log");
  ASSERT_EQ(dec->wait(120), 0) << dec->log();
  const std::string expect = std::to_string(want.frames_outside()) + " of " +
                             std::to_string(other.frames.size()) +
                             " frames have a FAP outside the range the FAT was fitted on";
  EXPECT_NE(dec->log().find(expect), std::string::npos) << dec->log();
  // Its own clip stays inside: no line.
  auto self = std::make_unique<Child>(
      std::vector<std::string>{FAPSTREAM_DECODER_EXE, "--play", dir + "/narrow/anim.fap", "--model",
                               dir + "/narrow", "--dump", dir + "/g", "--format", "ply"},
      dir + "/self.log");
  ASSERT_EQ(self->wait(120), 0) << self->log();
  EXPECT_EQ(self->log().find("outside the range"), std::string::npos) << self->log();
}

}  // namespace
}  // namespace fapstream::e2e
