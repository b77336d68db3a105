#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "common/test_util.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fat_file.hpp"
#include "fapstream/common/files.hpp"

namespace fapstream {
namespace {

using testing_util::expect_error;

// A tiny "face": skin vertices 0..3, an eye 4..5, FDP 7.1 at vertex 3 (the origin), simple FAPUs.
FaceModel tiny_model() {
  FaceModel m;
  m.mesh.positions = {{1, 0, 0}, {0, 1, 0}, {0, 0, 1}, {0, 0, 0}, {2, 1, 1}, {2, 1, 2}};
  m.mesh.triangles = {{0, 1, 2}, {0, 2, 3}};
  m.mesh.submeshes = {{"skin", 0, 4, 0, 2}, {"left_eye", 4, 2, 2, 0}};
  m.fdps.set(*FdpId::parse("7.1"), 3);
  m.fapu.MNS0 = 1024;  // MNS unit = 1 model unit per FAP step
  m.fapu.MW0 = 2048;   // MW unit = 2
  return m;
}

TEST(FaceModel, HeadPivotIsFdp71) {
  FaceModel m = tiny_model();
  EXPECT_EQ(m.head_pivot(), glm::vec3(0, 0, 0));
  m.fdps.points.clear();
  expect_error([&] { (void)m.head_pivot(); }, "FDP 7.1 (head rotation centre) is not mapped");
}

TEST(FaceModel, SuperposesTwoFapsOnOneVertex) {
  FaceModel m = tiny_model();
  FatMeshEntry jaw;  // FAP 3 (MNS): vertex 2 down
  jaw.borders = {0, 100};
  jaw.vertices = {2};
  jaw.displacements = {{0, -0.01f, 0}};
  m.fat.get_or_add(3).meshes.push_back(jaw);
  FatMeshEntry stretch;  // FAP 6 (MW): vertex 2 and 0 to +x
  stretch.borders = {-100, 0, 100};
  stretch.vertices = {0, 2};
  stretch.displacements = {{0.01f, 0, 0}, {0.01f, 0, 0}, {0.005f, 0, 0}, {0.005f, 0, 0}};
  m.fat.get_or_add(6).meshes.push_back(stretch);
  ASSERT_NO_THROW(validate_face_model(m, "tiny"));
  FapFrame f;
  f.set(3, 200);  // extrapolated beyond 100: 200 * -0.01 * 1 = -2 in y
  f.set(6, 50);   // 50 * 0.005 * 2 = 0.5 in x for vertex 2; 50 * 0.01 * 2 = 1 for vertex 0
  std::vector<glm::vec3> out(6);
  deform_reference(m, f, nullptr, out);
  EXPECT_NEAR(out[2].x, 0.5f, 1e-5f);
  EXPECT_NEAR(out[2].y, -2.f, 1e-5f);
  EXPECT_NEAR(out[2].z, 1.f, 1e-6f);
  EXPECT_NEAR(out[0].x, 2.f, 1e-5f);
  EXPECT_EQ(out[1], m.mesh.positions[1]);
  EXPECT_EQ(out[4], m.mesh.positions[4]);
  // A FAP missing from the mask counts as 0 even if value[] holds junk.
  FapFrame g = f;
  g.mask.reset(2);  // FAP 3 off
  deform_reference(m, g, nullptr, out);
  EXPECT_NEAR(out[2].y, 0.f, 1e-6f);
  EXPECT_NEAR(out[2].x, 0.5f, 1e-5f);
}

TEST(FaceModel, RigidEntryRotatesAboutPivot) {
  FaceModel m = tiny_model();
  FatRigidEntry eye;  // yaw_l_eyeball about the eye centre (2,1,1)
  eye.first_vertex = 4;
  eye.vertex_count = 2;
  eye.pivot = {2, 1, 1};
  eye.axis = {0, 1, 0};
  eye.angle_per_unit = 1.f;
  m.fat.get_or_add(23).rigids.push_back(eye);
  FapFrame f;
  const float a = 0.5f;
  f.set(23, a / 1e-5f);  // AU
  std::vector<glm::vec3> out(6);
  deform_reference(m, f, nullptr, out);
  EXPECT_NEAR(out[4].x, 2.f, 1e-5f);  // the pivot itself stays
  EXPECT_NEAR(out[4].z, 1.f, 1e-5f);
  // The front point (gaze +z) turns to the face's left (+x) by a.
  EXPECT_NEAR(out[5].x, 2.f + std::sin(a), 1e-5f);
  EXPECT_NEAR(out[5].z, 1.f + std::cos(a), 1e-5f);
  EXPECT_NEAR(out[5].y, 1.f, 1e-6f);
  EXPECT_EQ(out[0], m.mesh.positions[0]);
}

TEST(FaceModel, HeadRotationAbout71ThenTranslation) {
  FaceModel m = tiny_model();
  m.mesh.positions[3] = {0, -1, 0};  // move the pivot off the origin
  FapFrame f;
  const float a = 0.2f;
  f.set(48, a / 1e-5f);  // pitch: nod down
  std::vector<glm::vec3> out(6);
  const glm::vec3 t(10, 20, 30);
  deform_reference(m, f, &t, out);
  // Vertex 2 = (0,0,1): relative (0,1,1) rotated about +x by a, back, + t.
  const float y = std::cos(a) * 1 - std::sin(a) * 1, z = std::sin(a) * 1 + std::cos(a) * 1;
  EXPECT_NEAR(out[2].x, 10.f, 1e-5f);
  EXPECT_NEAR(out[2].y, y - 1 + 20, 1e-5f);
  EXPECT_NEAR(out[2].z, z + 30, 1e-5f);
  EXPECT_NEAR(out[3].y, -1.f + 20, 1e-5f);  // the pivot only translates
  // A face without 7.1 still plays frames without head rotation.
  FaceModel no71 = tiny_model();
  no71.fdps.points.clear();
  FapFrame plain;
  plain.set(3, 10);
  EXPECT_NO_THROW(deform_reference(no71, plain, nullptr, out));
  expect_error([&] { deform_reference(no71, f, nullptr, out); }, "7.1");
}

TEST(FaceModel, ValidateCatchesBadFdpIndex) {
  FaceModel m = tiny_model();
  m.fdps.set(*FdpId::parse("2.1"), 6);
  expect_error([&] { validate_face_model(m, "tiny"); }, "tiny: FDP 2.1 is vertex 6 of 6");
}

TEST(FaceModel, SaveAndLoadModelDir) {
  FaceModel m = tiny_model();
  // Enough FDPs for the FAPUs to be recomputed on load (same geometry as tiny_model's skin
  // plus extra points appended in a third sub-mesh).
  const std::vector<std::pair<const char*, glm::vec3>> pts = {
      {"3.5", {3, 4, 0}},  {"3.6", {-3, 4, 0}}, {"3.1", {3, 5, 0}},  {"3.3", {3, 3, 0}},
      {"9.15", {0, 1, 0}}, {"2.2", {0, -1, 0}}, {"8.3", {2, -1, 0}}, {"8.4", {-2, -1, 0}}};
  SubMesh extra{"points", 6, static_cast<std::uint32_t>(pts.size()), 2, 0};
  for (const auto& [id, p] : pts) {
    m.fdps.set(*FdpId::parse(id), static_cast<std::uint32_t>(m.mesh.positions.size()));
    m.mesh.positions.push_back(p);
  }
  m.mesh.submeshes.push_back(extra);
  FatMeshEntry e;
  e.borders = {-5, 0, 5};
  e.vertices = {1};
  e.displacements = {{0, 0.5f, 0}, {0, 0.25f, 0}};
  m.fat.get_or_add(4).meshes.push_back(e);
  m.fapu = compute_fapus(fdp_positions(m.fdps, m.mesh.positions));
  const std::string dir = testing_util::fresh_temp_dir() + "/model";
  save_model_dir(dir, m);
  EXPECT_TRUE(std::filesystem::exists(dir + "/model.obj"));
  const FaceModel back = load_model_dir(dir);
  EXPECT_EQ(back.mesh.positions, m.mesh.positions);
  EXPECT_EQ(back.mesh.triangles, m.mesh.triangles);
  ASSERT_EQ(back.mesh.submeshes.size(), 3u);  // the triangle-less "left_eye" and "points" stay
  EXPECT_EQ(back.fdps.points, m.fdps.points);
  EXPECT_DOUBLE_EQ(back.fapu.ES0, 6.0);
  EXPECT_DOUBLE_EQ(back.fapu.MNS0, 2.0);
  ASSERT_NE(back.fat.find(4), nullptr);
  EXPECT_EQ(back.fat.find(4)->meshes[0].displacements, e.displacements);
  // A FAT for another vertex count is refused.
  write_fat(dir + "/face.fat", m.fat, 99);
  expect_error([&] { load_model_dir(dir); }, "FAT is for 99 vertices but model.obj has 14");
}

}  // namespace
}  // namespace fapstream
