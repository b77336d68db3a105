// --synth-out: the five files round-trip through our readers and tinygltf.
#include <unistd.h>

#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <string>
#include <vector>

#include <tiny_gltf.h>
#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/common/pc2.hpp"
#include "fapstream/encoder/synth_out.hpp"

namespace fapstream {
namespace {

// One folder per process: ctest runs each test of this suite in its own process, in parallel,
// and every process writes the suite's files in SetUpTestSuite.
std::string fresh_dir(const std::string& name) {
  const std::string d =
      ::testing::TempDir() + "/fapstream_synth_" + name + "_" + std::to_string(::getpid());
  std::filesystem::remove_all(d);
  std::filesystem::create_directories(d);
  return d;
}

class SynthOut : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new std::string(fresh_dir("files"));
    EncoderOptions o;
    o.synth_out = *dir_;
    o.vertices = 3000;
    o.seconds = 1.2;
    o.fps = 10;
    o.seed = 4;
    o.quiet = true;
    ASSERT_EQ(run_synth_out(o), 0);
    face_ = new BuiltinFace(make_builtin_face(3000, 4));
    seq_ = new FapSequence(make_builtin_performance(*face_, 1.2, 10, 4));
    world_ = new std::vector<glm::vec3>(pose_builtin_sequence(*face_, *seq_, true));
  }
  static void TearDownTestSuite() {
    std::error_code ec;
    std::filesystem::remove_all(*dir_, ec);
    delete dir_;
    delete face_;
    delete seq_;
    delete world_;
  }
  static std::string* dir_;
  static BuiltinFace* face_;
  static FapSequence* seq_;
  static std::vector<glm::vec3>* world_;
};
std::string* SynthOut::dir_ = nullptr;
BuiltinFace* SynthOut::face_ = nullptr;
FapSequence* SynthOut::seq_ = nullptr;
std::vector<glm::vec3>* SynthOut::world_ = nullptr;

TEST_F(SynthOut, NeutralObjIsFrameZeroInTheWorldPlacement) {
  const Mesh m = read_obj(*dir_ + "/neutral.obj");
  const std::size_t n = face_->model.mesh.vertex_count();
  ASSERT_EQ(m.positions.size(), n);
  EXPECT_EQ(m.triangles, face_->model.mesh.triangles);
  ASSERT_EQ(m.submeshes.size(), 3u);
  EXPECT_EQ(m.submeshes[1].name, "left_eye");
  for (std::size_t v = 0; v < n; ++v) ASSERT_EQ(m.positions[v], (*world_)[v]) << v;
  // World placement: not the head frame, but a rigid motion of it (frame 0 is neutral).
  const glm::mat3 Rt = glm::transpose(face_->world_rotation);
  float back = 0;
  for (std::size_t v = 0; v < n; ++v)
    back = std::max(back, glm::length(Rt * (m.positions[v] - face_->world_translation) -
                                      face_->model.mesh.positions[v]));
  EXPECT_LT(back, 1e-6f);
  EXPECT_GT(glm::length(m.positions[0] - face_->model.mesh.positions[0]), 1.f);
}

TEST_F(SynthOut, Pc2HoldsEveryFrame) {
  const PointCache pc = read_pc2(*dir_ + "/anim.pc2");
  ASSERT_EQ(pc.points, face_->model.mesh.vertex_count());
  ASSERT_EQ(pc.samples(), 12u);
  EXPECT_EQ(pc.sample_rate, 1.f);
  EXPECT_EQ(pc.positions, *world_);
}

TEST_F(SynthOut, FdpMapAndTruthFapRoundTrip) {
  const FdpMap map = read_fdp_map(*dir_ + "/face.fdp", face_->model.mesh.vertex_count());
  EXPECT_EQ(map.points, face_->model.fdps.points);
  const FapSequence s = read_fap_file(*dir_ + "/truth.fap");
  ASSERT_EQ(s.frames.size(), seq_->frames.size());
  EXPECT_DOUBLE_EQ(s.fps, 10.0);
  for (std::size_t k = 0; k < s.frames.size(); ++k) {
    EXPECT_EQ(s.frames[k].mask, seq_->frames[k].mask);
    EXPECT_EQ(s.frames[k].value, seq_->frames[k].value);
  }
  ASSERT_EQ(s.head_translation.size(), seq_->head_translation.size());
  for (std::size_t k = 0; k < s.frames.size(); ++k)
    EXPECT_LT(glm::length(s.head_translation[k] - seq_->head_translation[k]), 1e-8f);
}

TEST_F(SynthOut, GltfLoadsWithOneMorphTargetPerFapAndOneKeyPerFrame) {
  tinygltf::TinyGLTF loader;
  tinygltf::Model m;
  std::string err, warn;
  ASSERT_TRUE(loader.LoadBinaryFromFile(&m, &err, &warn, *dir_ + "/face.glb")) << err;
  const std::vector<int> faps = builtin_morph_faps(*face_);
  EXPECT_EQ(faps.size(), face_->supported_faps.size() - 3);
  ASSERT_EQ(m.meshes.size(), 1u);
  ASSERT_EQ(m.meshes[0].primitives.size(), 3u);
  for (const auto& p : m.meshes[0].primitives) EXPECT_EQ(p.targets.size(), faps.size());
  ASSERT_EQ(m.nodes.size(), 3u);
  EXPECT_EQ(m.nodes[2].mesh, 0);
  ASSERT_EQ(m.animations.size(), 1u);
  const std::size_t frames = seq_->frames.size();
  int weights_sampler = -1;
  for (const auto& c : m.animations[0].channels)
    if (c.target_path == "weights") weights_sampler = c.sampler;
  ASSERT_GE(weights_sampler, 0);
  const auto& s = m.animations[0].samplers[std::size_t(weights_sampler)];
  EXPECT_EQ(m.accessors[std::size_t(s.input)].count, frames);
  const auto& out = m.accessors[std::size_t(s.output)];
  ASSERT_EQ(out.count, frames * faps.size());
  // The weight of open_jaw on the last frame is value / unit value.
  const auto& view = m.bufferViews[std::size_t(out.bufferView)];
  const float* w =
      reinterpret_cast<const float*>(m.buffers[0].data.data() + view.byteOffset + out.byteOffset);
  const std::size_t jaw = std::size_t(std::find(faps.begin(), faps.end(), 3) - faps.begin());
  EXPECT_FLOAT_EQ(w[(frames - 1) * faps.size() + jaw],
                  seq_->frames.back().get(3) / builtin_morph_unit(*face_, 3));
  // open_jaw's target moves the chin by its unit value straight down.
  const auto& ta = m.accessors[std::size_t(m.meshes[0].primitives[0].targets[jaw].at("POSITION"))];
  const auto& tv = m.bufferViews[std::size_t(ta.bufferView)];
  const glm::vec3* t =
      reinterpret_cast<const glm::vec3*>(m.buffers[0].data.data() + tv.byteOffset + ta.byteOffset);
  const glm::vec3 chin = t[*face_->model.fdps.vertex("2.1")];
  EXPECT_NEAR(chin.y, -builtin_morph_unit(*face_, 3) * face_->model.fapu.unit_of_fap(3), 1e-7);
  EXPECT_NEAR(chin.z, 0.f, 1e-7f);
}

TEST(SynthOutCli, EncoderWritesTheFiveFiles) {
  const std::string d = fresh_dir("cli");
  const std::string cmd = std::string(FAPSTREAM_ENCODER_EXE) + " --synth-out " + d +
                          " --vertices 2000 --seconds 0.4 --seed 2 -q";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  for (const char* f : {"neutral.obj", "anim.pc2", "face.fdp", "truth.fap", "face.glb"})
    EXPECT_GT(std::filesystem::file_size(d + "/" + f), 100u) << f;
  EXPECT_EQ(read_pc2(d + "/anim.pc2").samples(), 10u);  // 0.4 s at the default 25 fps
}

}  // namespace
}  // namespace fapstream
