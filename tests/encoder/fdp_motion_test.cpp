// Automatic FDP placement from an animation without blendshape names (fdp_auto.hpp,
// place_fdps_from_motion; docs/extraction.md "Automatic FDPs"): the Face Cap head (Bannaflak,
// Niels Jansson) as OBJ + PC2 of its own animation against the hand map, frame invariance,
// non-face animations refused, and the encoder's outputs through the command line.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <functional>
#include <numeric>
#include <random>
#include <string>
#include <tuple>

#include <glm/geometric.hpp>
#include <glm/gtc/matrix_transform.hpp>

#include <gtest/gtest.h>

#include "encoder/facecap_data.hpp"
#include "encoder/fdp_compare.hpp"

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/common/pc2.hpp"
#include "fapstream/encoder/fdp_auto.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

using namespace test_data;

std::string temp_dir(const std::string& name) {
  return test_data::fresh_temp_dir("fdpmotion", name);
}

// Face Cap's own animation as an OBJ + PC2 carries it: the rest mesh and every frame's world
// positions (head motion included), no names. The OBJ and PC2 round-trip floats exactly, so
// this is what import_obj_cache gives for the files write_facecap_obj_pc2 writes.
const AnimatedMesh& facecap_clip() {
  static const AnimatedMesh a = import_gltf(kGlb);
  return a;
}

// DIR/facecap.obj + DIR/facecap.pc2 (about 17 MB): what a user exporting Face Cap from a DCC
// tool as a point cache would bring.
// `stride` > 1 keeps every stride-th frame only.
void write_facecap_obj_pc2(const std::string& dir, std::size_t stride = 1) {
  const AnimatedMesh& a = facecap_clip();
  write_obj(dir + "/facecap.obj", a.mesh);
  PointCache pc;
  pc.points = static_cast<std::uint32_t>(a.vertex_count());
  pc.sample_rate = static_cast<float>(stride);
  for (std::size_t f = 0; f < a.frame_count(); f += stride)
    pc.positions.insert(pc.positions.end(), a.frame(f).begin(), a.frame(f).end());
  write_pc2(dir + "/facecap.pc2", pc);
}

// The placement on Face Cap's animation against the hand map (examples/facecap/facecap.fdp,
// made from the named shapes): counts of identical vertices and of points within 2% of the head
// width, and the worst distance.
TEST(FdpMotion, FacecapObjPc2LandsNearTheHandMap) {
  REQUIRE_FACECAP();
  const AnimatedMesh& a = facecap_clip();
  const FdpPlacement pl = place_fdps_from_motion(a);
  const FdpMap hand = read_fdp_map(kFdp, a.vertex_count());
  const auto& p = a.mesh.positions;
  std::size_t same = 0, near = 0, placed = 0;
  double worst = 0;
  for (const auto& [id, v] : hand.points) {
    const auto got = pl.map.vertex(id);
    if (!got) {
      std::printf("%s: not placed\n", id.str().c_str());
      continue;
    }
    ++placed;
    const double d = glm::length(p[*got] - p[v]) / pl.scale;
    same += *got == v;
    near += d < 0.02;
    worst = std::max(worst, d);
    if (*got != v)
      std::printf("%s: hand %u motion %u, %.4f of the head width\n", id.str().c_str(), v, *got, d);
  }
  std::printf(
      "Face Cap OBJ + PC2: %zu of %zu placed, %zu identical, %zu within 2%% of the width, "
      "worst %.4f; %.3f s\n",
      placed, hand.points.size(), same, near, worst, pl.seconds);
  for (const std::string& n : pl.notes) std::printf("  %s\n", n.c_str());
  for (const MissingFdp& m : pl.missing)
    std::printf("  missing %s: %s\n", m.id.str().c_str(), m.why.c_str());
  std::size_t motion = 0;
  for (const PlacedFdp& q : pl.points) {
    EXPECT_TRUE(q.from == "motion" || q.from == "geometry") << q.id.str() << " " << q.from;
    motion += q.from == "motion";
  }
  EXPECT_GT(motion, 10u);
  // Measured: 44 placed, 34 identical, 34 within 2%, worst 0.0995 (the nostrils, cheeks, outer
  // brows and chin, whose pseudo-shapes are the clip's mixtures, not the artist's shapes).
  EXPECT_EQ(placed, hand.points.size());
  EXPECT_GE(same, 32u);
  EXPECT_GE(near, 32u);
  EXPECT_LT(worst, 0.12);
  // The eyes, the mouth's inner contour, the nose and the skull points are the hand map's.
  for (const char* id : {"3.5", "3.6", "3.1", "3.2", "3.3", "3.4", "2.2", "2.3", "2.4", "2.5",
                         "9.3", "9.15", "8.3", "8.4", "7.1", "11.4"})
    if (const auto g = pl.map.vertex(id)) {
      EXPECT_LT(glm::length(p[*g] - p[*hand.vertex(id)]) / pl.scale, 0.02) << id;
    }
  std::vector<std::string> missing;
  for (const MissingFdp& m : pl.missing) missing.push_back(m.id.str());
  EXPECT_EQ(missing, (std::vector<std::string>{"6.1", "6.2", "10.1", "10.2", "10.3", "10.4"}));
}

// The clip rotated, scaled (metres to millimetres and back, inches), moved, and with the vertices
// of every sub-mesh in a random order: the same surface points.
TEST(FdpMotion, FrameScaleAndVertexOrderDoNotMatter) {
  REQUIRE_FACECAP();
  // Every third frame (112): the same question at a third of the cost (the ASan build runs it).
  const AnimatedMesh& full = facecap_clip();
  AnimatedMesh a;
  a.mesh = full.mesh;
  for (std::size_t f = 0; f < full.frame_count(); f += 3)
    a.frames.insert(a.frames.end(), full.frame(f).begin(), full.frame(f).end());
  const FdpPlacement ref = place_fdps_from_motion(a);
  const std::size_t nv = a.vertex_count(), nf = a.frame_count();
  std::mt19937 rng(11);
  for (const auto& [axis, deg, scale] : {std::tuple{glm::vec3(0.3f, 1.f, -0.2f), 73.f, 1e-3f},
                                         std::tuple{glm::vec3(1.f, 0.f, 0.f), -90.f, 1000.f},
                                         std::tuple{glm::vec3(-0.5f, 0.2f, 1.f), 180.f, 0.0254f}}) {
    const glm::mat3 r(glm::rotate(glm::mat4(1.f), glm::radians(deg), glm::normalize(axis)));
    // Moved by about a head width (scaled with the head: a float position far from the head
    // would round the expression's small displacements away).
    const glm::vec3 t = scale * ref.scale * glm::vec3(0.5f, -0.2f, 1.1f);
    const auto [new_of, old_of] = test_data::shuffle_within_submeshes(a.mesh, rng);
    AnimatedMesh m;
    m.mesh = a.mesh;
    m.fps = a.fps;
    m.frames.resize(a.frames.size());
    for (std::uint32_t v = 0; v < nv; ++v)
      m.mesh.positions[new_of[v]] = scale * (r * a.mesh.positions[v]) + t;
    for (std::size_t f = 0; f < nf; ++f)
      for (std::uint32_t v = 0; v < nv; ++v)
        m.frames[f * nv + new_of[v]] = scale * (r * a.frames[f * nv + v]) + t;
    for (Triangle& tr : m.mesh.triangles)
      for (auto& i : tr) i = new_of[i];
    const FdpPlacement got = place_fdps_from_motion(m);
    char label[64];
    std::snprintf(label, sizeof label, "rotation %.0f deg, scale %g", deg, scale);
    test_data::expect_same_placement(ref, got, scale, a.mesh.positions, old_of, label);
  }
}

// Animations that are not of a face: a single triangle, a pulsing ball, Face Cap's head that
// only turns (no expression) and Face Cap without its eyeballs.
TEST(FdpMotion, NonFaceAnimationsAreRefused) {
  AnimatedMesh tri;
  tri.mesh.positions = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}};
  tri.mesh.triangles = {{0, 1, 2}};
  tri.frames = {{0, 0, 0}, {1, 0, 0}, {0, 1, 0}, {0, 0, 0}, {1, 0, 0}, {0, 2, 0}};
  EXPECT_NE(test_data::error_of([&] { place_fdps_from_motion(tri); }).find("not a face"),
            std::string::npos);
  AnimatedMesh ball;
  const int nu = 40, nvv = 20;
  for (int j = 0; j <= nvv; ++j)
    for (int i = 0; i < nu; ++i) {
      const float th = 3.14159265f * static_cast<float>(j) / nvv,
                  ph = 6.2831853f * static_cast<float>(i) / nu;
      ball.mesh.positions.push_back(
          {std::sin(th) * std::cos(ph), std::cos(th), std::sin(th) * std::sin(ph)});
    }
  for (int j = 0; j < nvv; ++j)
    for (int i = 0; i < nu; ++i) {
      const auto p = static_cast<std::uint32_t>(j * nu + i),
                 q = static_cast<std::uint32_t>(j * nu + (i + 1) % nu);
      ball.mesh.triangles.push_back({p, q, p + nu});
      ball.mesh.triangles.push_back({q, q + nu, p + nu});
    }
  for (int f = 0; f < 10; ++f)
    for (const glm::vec3& p : ball.mesh.positions)
      ball.frames.push_back(p * (1.f + 0.05f * static_cast<float>(f) * (p.y > 0.5f ? 1.f : 0.f)));
  const std::string eb = test_data::error_of([&] { place_fdps_from_motion(ball); });
  EXPECT_NE(eb.find("not a face: no pair of eyeballs"), std::string::npos) << eb;
  REQUIRE_FACECAP();
  const AnimatedMesh& a = facecap_clip();
  AnimatedMesh still;
  still.mesh = a.mesh;
  for (int f = 0; f < 8; ++f) {
    const glm::mat3 r(glm::rotate(glm::mat4(1.f), glm::radians(4.f * static_cast<float>(f)),
                                  glm::vec3(0.2f, 1.f, 0.1f)));
    for (const glm::vec3& p : a.mesh.positions) still.frames.push_back(r * p);
  }
  const std::string es = test_data::error_of([&] { place_fdps_from_motion(still); });
  EXPECT_NE(es.find("not a face that moves"), std::string::npos) << es;
  // No eyeballs: the head and teeth only (the sub-meshes whose names do not start with "eye").
  AnimatedMesh noeyes;
  std::vector<std::int64_t> new_index(a.vertex_count(), -1);
  for (const SubMesh& sm : a.mesh.submeshes) {
    if (sm.name.rfind("eye", 0) == 0) continue;
    SubMesh s2 = sm;
    s2.first_vertex = static_cast<std::uint32_t>(noeyes.mesh.positions.size());
    s2.first_triangle = static_cast<std::uint32_t>(noeyes.mesh.triangles.size());
    for (std::uint32_t v = sm.first_vertex; v < sm.first_vertex + sm.vertex_count; ++v) {
      new_index[v] = static_cast<std::int64_t>(noeyes.mesh.positions.size());
      noeyes.mesh.positions.push_back(a.mesh.positions[v]);
    }
    for (std::uint32_t t = sm.first_triangle; t < sm.first_triangle + sm.triangle_count; ++t) {
      Triangle tr = a.mesh.triangles[t];
      for (auto& i : tr) i = static_cast<std::uint32_t>(new_index[i]);
      noeyes.mesh.triangles.push_back(tr);
    }
    noeyes.mesh.submeshes.push_back(s2);
  }
  ASSERT_LT(noeyes.mesh.positions.size(), a.vertex_count());
  for (std::size_t f = 0; f < a.frame_count(); f += 10)
    for (std::uint32_t v = 0; v < a.vertex_count(); ++v)
      if (new_index[v] >= 0) noeyes.frames.push_back(a.frame(f)[v]);
  const std::string en = test_data::error_of([&] { place_fdps_from_motion(noeyes); });
  EXPECT_NE(en.find("not a face"), std::string::npos) << en;
}

double recon_of(const std::string& report) {
  const auto at = report.find("\"recon_rms_pct_es0\": ");
  EXPECT_NE(at, std::string::npos);
  return at == std::string::npos ? 1e9 : std::stod(report.substr(at + 21));
}

// encoder --input facecap.obj --cache facecap.pc2 --extract DIR (no --fdp): the motion path is
// the default; face.fdp (readable as a map), fdp.png and report.json's fdp key; the
// reconstruction (--fat-source animation, what an OBJ + PC2 gets) against the hand map's.
TEST(FdpMotion, EncoderWritesMapPictureAndReportFromObjPc2) {
  REQUIRE_FACECAP();
  const std::string dir = temp_dir("cli");
  // Every eighth frame keeps the test within a few seconds; FDP_MOTION_FULL_CLIP=1 runs the
  // whole clip (the figures of docs/benchmarks.md §14).
  const bool full = std::getenv("FDP_MOTION_FULL_CLIP") != nullptr;
  write_facecap_obj_pc2(dir, full ? 1 : 8);
  const std::string in = " --quiet --input " + dir + "/facecap.obj --cache " + dir + "/facecap.pc2";
  ASSERT_EQ(std::system(
                (std::string(FAPSTREAM_ENCODER_EXE) + in + " --extract " + dir + "/auto").c_str()),
            0);
  ASSERT_EQ(std::system((std::string(FAPSTREAM_ENCODER_EXE) + in + " --fdp " + kFdp +
                         " --extract " + dir + "/hand")
                            .c_str()),
            0);
  const FdpMap map = read_fdp_map(dir + "/auto/face.fdp", facecap_clip().vertex_count());
  EXPECT_GE(map.points.size(), 30u);
  const std::string fdp_text = read_text_file(dir + "/auto/face.fdp");
  EXPECT_NE(fdp_text.find("(motion, "), std::string::npos);
  EXPECT_NE(fdp_text.find("[JawOpen <- "), std::string::npos);
  const std::string png = read_text_file(dir + "/auto/fdp.png");
  ASSERT_GT(png.size(), 1000u);
  EXPECT_EQ(png.substr(1, 3), "PNG");
  const std::string report = read_text_file(dir + "/auto/report.json");
  EXPECT_NE(report.find("\"fdp\": {\"method\": \"auto\", \"points\": {"), std::string::npos);
  EXPECT_NE(report.find("\"from\": \"motion\""), std::string::npos);
  EXPECT_NE(report.find("\"fat_source\": \"animation\""), std::string::npos);
  const std::string hand = read_text_file(dir + "/hand/report.json");
  const double ra = recon_of(report), rh = recon_of(hand);
  const auto at = report.find("\"fdp_auto\": ");
  std::printf(
      "OBJ + PC2 recon rms %% ES0: motion --fdp auto %.4f, hand map %.4f, ratio %.3f; "
      "seconds.fdp_auto %s\n",
      ra, rh, ra / rh, report.substr(at + 12, 8).c_str());
  EXPECT_LE(ra, 1.25 * rh);
  std::filesystem::remove_all(dir);
}

// Held-out heads driven by a Live Link capture, without their names: the motion path against
// the shapes path on the same head (the rules are the same; only the pseudo-shapes differ from
// the artists' shapes). Ready Player Me (skinned, eye caps) with the first 600 rows (10 s) of
// S07; with FDP_MOTION_FULL_CLIP=1 the whole capture (2,028 rows) and ICT-FaceKit (one skin
// mesh, 26,719 vertices) too (docs/benchmarks.md §14). A clip with fewer expressions places
// worse: with 300 rows RPM gets 10 points within 2%.
TEST(FdpMotion, HeldOutHeadsDrivenByACaptureLandNearTheShapesPath) {
  const bool full = std::getenv("FDP_MOTION_FULL_CLIP") != nullptr;
  const LiveLinkCapture cap = read_livelink_csv(kCsvDir + "S07-001.csv", full ? 0 : 600);
  std::vector<std::tuple<std::string, std::size_t>> heads = {
      {kData + "/heads/rpm-visage-male/male.glb", 24u}};
  if (full) heads.emplace_back(kData + "/heads/ict-facekit/ict_facekit_53.glb", 23u);
  for (const auto& [file, min_near] : heads) {
    ASSERT_TRUE(std::filesystem::exists(file)) << file;
    const AnimatedMesh a = import_gltf_driven(file, drive_from_livelink(cap));
    const FdpPlacement ref = place_fdps_auto(file, {});
    const FdpPlacement pl = place_fdps_from_motion(a);
    std::size_t same = 0, near = 0, placed = 0;
    double worst = 0;
    for (const auto& [id, v] : ref.map.points) {
      const auto g = pl.map.vertex(id);
      if (!g) continue;
      ++placed;
      const double d = glm::length(a.mesh.positions[*g] - a.mesh.positions[v]) / ref.scale;
      same += *g == v;
      near += d < 0.02;
      worst = std::max(worst, d);
    }
    std::printf(
        "%s, %zu frames: shapes path %zu points; motion path placed %zu of them, %zu on "
        "the same vertex, %zu within 2%% of the head width, worst %.3f; %.3f s\n",
        file.c_str(), a.frame_count(), ref.map.points.size(), placed, same, near, worst,
        pl.seconds);
    EXPECT_GE(near, min_near) << file;
    for (const char* id : {"3.5", "3.6", "3.1", "3.3", "9.15", "2.2", "8.3", "8.4", "7.1"})
      EXPECT_TRUE(pl.map.vertex(id)) << file << ": " << id;
  }
}

}  // namespace
}  // namespace fapstream
