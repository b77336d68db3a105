#include "fapstream/decoder/play.hpp"

#include <sys/wait.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <gtest/gtest.h>

#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/decoder/dump.hpp"
#include "test_models.hpp"

namespace fapstream {
namespace {

namespace fs = std::filesystem;

std::string fresh_dir(const std::string& name) {
  const fs::path p = fs::path(::testing::TempDir()) / ("fapstream_play_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

// Records what the player hands over.
class RecordingSink final : public FrameSink {
 public:
  void begin(const FaceModel& model, double fps) override {
    began = true;
    vertex_count = model.mesh.vertex_count();
    this->fps = fps;
  }
  bool frame(const FrameStats& s, std::span<const glm::vec3> p,
             std::span<const glm::vec3> n) override {
    stats.push_back(s);
    positions.emplace_back(p.begin(), p.end());
    EXPECT_EQ(n.size(), p.size());
    return stats.size() < stop_after;
  }
  void end() override { ++ended; }
  std::uint64_t frames_done() const override { return stats.size(); }

  bool began = false;
  int ended = 0;
  double fps = 0;
  std::size_t vertex_count = 0, stop_after = 1000;
  std::vector<FrameStats> stats;
  std::vector<std::vector<glm::vec3>> positions;
};

TEST(Play, SequenceAppliesHoldAndTranslation) {
  FaceModel model = test::make_grid_model();
  model.fat = test::random_fat(model, 4, {3, 31, 32}, false);
  FapSequence seq;
  seq.fps = 30;
  FapFrame a, b;
  a.set(3, 500.f);
  a.set(31, 200.f);
  b.set(49, 10000.f);  // head turn; 3 and 31/32 held
  seq.frames = {a, b, FapFrame{}};
  seq.head_translation = {{0, 0, 0}, {0.1f, 0, 0}, {0, 0.2f, 0}};
  RecordingSink sink;
  const PlayResult r = play_sequence(model, seq, sink);
  EXPECT_EQ(r.frames, 3u);
  EXPECT_FALSE(r.closed);
  EXPECT_DOUBLE_EQ(r.fps, 30.0);
  EXPECT_TRUE(sink.began);
  EXPECT_EQ(sink.ended, 1);
  EXPECT_DOUBLE_EQ(sink.fps, 30.0);
  ASSERT_EQ(sink.stats.size(), 3u);
  EXPECT_EQ(sink.stats[2].frame, 2u);

  FapFrame full = a;
  full.set(32, 200.f);  // twin fill
  full.set(49, 10000.f);
  std::vector<glm::vec3> ref(model.mesh.vertex_count());
  deform_reference(model, full, &seq.head_translation[2], ref);
  for (std::size_t v = 0; v < ref.size(); ++v)
    for (int c = 0; c < 3; ++c) ASSERT_NEAR(sink.positions[2][v][c], ref[v][c], 1e-5f) << v;
}

TEST(Play, StopsWhenTheSinkIsClosed) {
  FaceModel model = test::make_grid_model();
  FapSequence seq;
  seq.frames.resize(10);
  RecordingSink sink;
  sink.stop_after = 4;
  const PlayResult r = play_sequence(model, seq, sink);
  EXPECT_TRUE(r.closed);
  EXPECT_EQ(r.frames, 3u);  // the 4th frame() returned false
  EXPECT_EQ(sink.ended, 1);
}

int run(const std::string& args, const std::string& log) {
  const std::string cmd =
      std::string("'") + FAPSTREAM_DECODER_EXE + "' " + args + " >'" + log + "' 2>&1";
  const int status = std::system(cmd.c_str());
  return WIFEXITED(status) ? WEXITSTATUS(status) : -1;
}

std::size_t count_files(const std::string& dir, const std::string& ext) {
  std::size_t n = 0;
  for (const auto& e : fs::directory_iterator(dir)) n += e.path().extension() == ext;
  return n;
}

TEST(PlayExe, EveryXfaceClipPlaysOnAModelFolder) {
  const fs::path faps = fs::path(FAPSTREAM_DATA_DIR) / "xface/Faps";
  if (!fs::is_directory(faps)) FAIL() << "missing data: " << faps;
  const std::string root = fresh_dir("xface");
  FaceModel model = test::make_grid_model();
  std::vector<int> all;
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (fap < 48 || fap > 50) all.push_back(fap);
  model.fat = test::random_fat(model, 8, all, true);
  save_model_dir(root + "/model", model);
  int clips = 0;
  for (const auto& e : fs::directory_iterator(faps)) {
    if (e.path().extension() != ".fap") continue;
    ++clips;
    const std::string name = e.path().stem().string();
    const std::string out = root + "/" + name;
    const FapSequence seq = read_fap_file(e.path().string());
    const std::string log = root + "/" + name + ".log";
    ASSERT_EQ(run("--play '" + e.path().string() + "' --model '" + root + "/model' --dump '" + out +
                      "' --format obj",
                  log),
              0)
        << read_text_file(log);
    EXPECT_EQ(count_files(out, ".obj"), seq.frames.size()) << name;
    const std::string summary = read_text_file(log);
    EXPECT_NE(summary.find("played " + std::to_string(seq.frames.size()) + " frames at 25.00 fps"),
              std::string::npos)
        << summary;
    // The last frame equals the library's own deformation of the clip's last (held) frame.
    FaceAnimator anim(model);
    for (const FapFrame& f : seq.frames) anim.update(f);
    const Mesh last = read_obj(dump_frame_path(out, seq.frames.size() - 1, "obj"));
    ASSERT_EQ(last.positions.size(), model.mesh.positions.size());
    for (std::size_t v = 0; v < last.positions.size(); ++v)
      ASSERT_EQ(last.positions[v], anim.positions()[v]) << name;
  }
  EXPECT_GE(clips, 8);
}

TEST(PlayExe, BuiltinFacePlaysAClipAsPly) {
  const fs::path joy = fs::path(FAPSTREAM_DATA_DIR) / "xface/Faps/joy.fap";
  if (!fs::exists(joy)) FAIL() << "missing data: " << joy;
  const std::string root = fresh_dir("builtin");
  FapSequence seq = read_fap_file(joy.string());
  seq.frames.resize(4);  // a few frames keep the dump small (about 1 MB per frame)
  write_fap_file(root + "/joy4.fap", seq);
  const std::string log = root + "/log";
  ASSERT_EQ(run("--play '" + root + "/joy4.fap' --dump '" + root + "/out' --format ply -q", log), 0)
      << read_text_file(log);
  EXPECT_EQ(read_text_file(log), "");  // --quiet
  ASSERT_EQ(count_files(root + "/out", ".ply"), 4u);
  const auto bytes = read_binary_file(root + "/out/frame_000003.ply");
  const std::string head(bytes.begin(), bytes.begin() + std::min<std::size_t>(bytes.size(), 2000));
  EXPECT_NE(head.find("element vertex "), std::string::npos);
  EXPECT_GT(bytes.size(), std::size_t{100000});
}

TEST(PlayExe, MissingFileFailsWithAMessage) {
  const std::string root = fresh_dir("missing");
  const std::string log = root + "/log";
  EXPECT_EQ(run("--play '" + root + "/nope.fap' --dump '" + root + "/out' --format obj", log), 1);
  EXPECT_NE(read_text_file(log).find("nope.fap"), std::string::npos) << read_text_file(log);
}

}  // namespace
}  // namespace fapstream

namespace fapstream {
namespace {

// A one-table FAT for FAP 3 over the grid's vertex 60 with borders lo..hi (one interval each
// side): the fitted range of "a head".
Fat range_fat(std::int32_t lo, std::int32_t hi) {
  Fat fat;
  FatMeshEntry m;
  m.borders = {lo, 0, hi};
  m.vertices = {60};
  m.displacements = {{0, 0.001f, 0}, {0, 0.002f, 0}};
  fat.get_or_add(3).meshes.push_back(m);
  return fat;
}

// --retarget-from: A's extreme of a FAP is played as B's extreme; without it the value passes
// as it is; without --model it is refused.
TEST(PlayExe, RetargetFromScalesEachSideToTheModelsRange) {
  const std::string root = fresh_dir("retarget");
  FaceModel a = test::make_grid_model(), b = test::make_grid_model();
  a.fat = range_fat(-500, 1000);
  b.fat = range_fat(-250, 3000);
  save_model_dir(root + "/a", a);
  save_model_dir(root + "/b", b);
  FapSequence seq;
  seq.fps = 25;
  FapFrame up, down;
  up.set(3, 1000.f);    // A's highest: becomes 3000 on B
  down.set(3, -500.f);  // A's lowest: becomes -250
  seq.frames = {up, down};
  write_fap_file(root + "/a.fap", seq);
  const std::string log = root + "/log";
  ASSERT_EQ(run("--play '" + root + "/a.fap' --model '" + root + "/b' --retarget-from '" + root +
                    "/a' --dump '" + root + "/out' --format obj -q",
                log),
            0)
      << read_text_file(log);
  FaceAnimator anim(b);
  for (const float v : {3000.f, -250.f}) {
    FapFrame f;
    f.set(3, v);
    anim.update(f);
    const Mesh got = read_obj(dump_frame_path(root + "/out", v > 0 ? 0 : 1, "obj"));
    ASSERT_EQ(got.positions.size(), b.mesh.positions.size());
    for (std::size_t k = 0; k < got.positions.size(); ++k)
      ASSERT_NEAR(glm::length(got.positions[k] - anim.positions()[k]), 0.f, 1e-6f) << v << " " << k;
  }
  EXPECT_EQ(run("--play '" + root + "/a.fap' --retarget-from '" + root + "/a' --dump '" + root +
                    "/out2' --format obj",
                log),
            1);
  EXPECT_NE(read_text_file(log).find("--retarget-from needs --play FILE.fap and --model DIR"),
            std::string::npos)
      << read_text_file(log);
}

}  // namespace
}  // namespace fapstream
