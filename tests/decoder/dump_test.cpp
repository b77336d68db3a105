#include "fapstream/decoder/dump.hpp"

#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <random>
#include <string>
#include <vector>

#include <gtest/gtest.h>
#include <stb/stb_image.h>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/decoder/render.hpp"
#include "fapstream/decoder/sink.hpp"
#include "test_models.hpp"

namespace fapstream {
namespace {

namespace fs = std::filesystem;

std::string fresh_dir(const std::string& name) {
  const fs::path p = fs::path(::testing::TempDir()) / ("fapstream_dump_" + name);
  fs::remove_all(p);
  fs::create_directories(p);
  return p.string();
}

FaceModel animated_grid() {
  FaceModel model = test::make_grid_model();
  model.fat = test::random_fat(model, 21, {3, 4, 5, 31, 32, 33}, true);
  return model;
}

FapFrame some_frame() {
  FapFrame f;
  f.set(3, 600.f);
  f.set(31, -300.f);
  f.set(23, 20000.f);
  f.set(49, 5000.f);
  return f;
}

TEST(Dump, FramePathHasSixDigits) {
  EXPECT_EQ(dump_frame_path("out", 0, "png"), "out/frame_000000.png");
  EXPECT_EQ(dump_frame_path("out/", 42, "obj"), "out/frame_000042.obj");
  EXPECT_EQ(dump_frame_path("d", 1234567, "ply"), "d/frame_1234567.ply");
}

TEST(Dump, ObjRoundTripsToTheDeformedPositions) {
  const FaceModel model = animated_grid();
  FaceAnimator anim(model);
  const std::string dir = fresh_dir("obj") + "/sub";  // begin() creates it
  auto sink = make_mesh_dump_sink(dir, "obj");
  sink->begin(model, 25.0);
  anim.update(FapFrame{});
  ASSERT_TRUE(sink->frame({0, 25, 0}, anim.positions(), anim.normals()));
  anim.update(some_frame());
  ASSERT_TRUE(sink->frame({1, 25, 0}, anim.positions(), anim.normals()));
  sink->end();
  EXPECT_EQ(sink->frames_done(), 2u);

  const Mesh m0 = read_obj(dir + "/frame_000000.obj");
  const Mesh m1 = read_obj(dir + "/frame_000001.obj");
  ASSERT_EQ(m1.positions.size(), model.mesh.positions.size());
  EXPECT_EQ(m0.positions, model.mesh.positions);
  std::size_t moved = 0;
  for (std::size_t v = 0; v < m1.positions.size(); ++v) {
    EXPECT_EQ(m1.positions[v], anim.positions()[v]) << "vertex " << v;  // %.9g: exact
    moved += m1.positions[v] != model.mesh.positions[v];
  }
  EXPECT_GT(moved, 100u);  // the head turned: every vertex moved
  EXPECT_EQ(m1.triangles, model.mesh.triangles);
  ASSERT_EQ(m1.submeshes.size(), 2u);
  EXPECT_EQ(m1.submeshes[1].name, "left_eye");
  EXPECT_EQ(m1.submeshes[1].first_vertex, model.mesh.submeshes[1].first_vertex);
  EXPECT_EQ(m1.submeshes[1].vertex_count, 6u);
  // Written atomically: no temp files left behind.
  for (const auto& e : fs::directory_iterator(dir))
    EXPECT_EQ(e.path().extension(), ".obj") << e.path();
}

TEST(Dump, PlyIsBinaryLittleEndianWithNormals) {
  const FaceModel model = animated_grid();
  FaceAnimator anim(model);
  anim.update(some_frame());
  const std::string dir = fresh_dir("ply");
  auto sink = make_mesh_dump_sink(dir, "ply");
  sink->begin(model, 30.0);
  ASSERT_TRUE(sink->frame({0, 30, 0}, anim.positions(), anim.normals()));
  sink->end();
  const std::vector<std::uint8_t> bytes = read_binary_file(dir + "/frame_000000.ply");
  const std::string text(bytes.begin(), bytes.end());
  const std::size_t header_end = text.find("end_header\n");
  ASSERT_NE(header_end, std::string::npos);
  const std::string header = text.substr(0, header_end);
  const std::size_t nv = model.mesh.positions.size(), nt = model.mesh.triangles.size();
  EXPECT_EQ(header.rfind("ply\nformat binary_little_endian 1.0\n", 0), 0u);
  EXPECT_NE(header.find("element vertex " + std::to_string(nv) + "\n"), std::string::npos);
  EXPECT_NE(header.find("property float nz\n"), std::string::npos);
  EXPECT_NE(header.find("element face " + std::to_string(nt) + "\n"), std::string::npos);
  EXPECT_NE(header.find("comment submesh left_eye 121 6 200 8\n"), std::string::npos);
  const std::size_t body = header_end + std::strlen("end_header\n");
  ASSERT_EQ(bytes.size(), body + nv * 24 + nt * 13);
  auto f32 = [&](std::size_t at) {
    const std::uint32_t u = std::uint32_t(bytes[at]) | std::uint32_t(bytes[at + 1]) << 8 |
                            std::uint32_t(bytes[at + 2]) << 16 | std::uint32_t(bytes[at + 3]) << 24;
    float f;
    std::memcpy(&f, &u, 4);
    return f;
  };
  for (std::size_t v = 0; v < nv; ++v)
    for (int c = 0; c < 3; ++c) {
      ASSERT_EQ(f32(body + v * 24 + std::size_t(c) * 4), anim.positions()[v][c]);
      ASSERT_EQ(f32(body + v * 24 + 12 + std::size_t(c) * 4), anim.normals()[v][c]);
    }
  const std::size_t faces = body + nv * 24;
  for (std::size_t t = 0; t < nt; ++t) {
    ASSERT_EQ(bytes[faces + t * 13], 3);
    for (int c = 0; c < 3; ++c) {
      const std::size_t at = faces + t * 13 + 1 + std::size_t(c) * 4;
      const std::uint32_t idx = std::uint32_t(bytes[at]) | std::uint32_t(bytes[at + 1]) << 8 |
                                std::uint32_t(bytes[at + 2]) << 16 |
                                std::uint32_t(bytes[at + 3]) << 24;
      ASSERT_EQ(idx, model.mesh.triangles[t][std::size_t(c)]);
    }
  }
}

TEST(Dump, RejectsWrongSizesAndFormats) {
  const FaceModel model = animated_grid();
  std::vector<glm::vec3> short_positions(5);
  EXPECT_THROW(encode_ply(model.mesh, short_positions), Error);
  EXPECT_THROW(make_mesh_dump_sink("x", "gif"), Error);
  std::vector<std::uint8_t> rgb(10);
  EXPECT_THROW(encode_png(4, 4, rgb), Error);
}

TEST(Dump, PngEncodesAndDecodesExactly) {
  const int w = 5, h = 3;
  std::vector<std::uint8_t> rgb(w * h * 3);
  for (std::size_t i = 0; i < rgb.size(); ++i) rgb[i] = std::uint8_t(i * 17);
  const auto png = encode_png(w, h, rgb);
  ASSERT_GT(png.size(), 8u);
  EXPECT_EQ(std::memcmp(png.data(), "\x89PNG\r\n\x1a\n", 8), 0);
  int dw = 0, dh = 0, dc = 0;
  unsigned char* px = stbi_load_from_memory(png.data(), int(png.size()), &dw, &dh, &dc, 3);
  ASSERT_NE(px, nullptr);
  EXPECT_EQ(dw, w);
  EXPECT_EQ(dh, h);
  EXPECT_EQ(std::vector<std::uint8_t>(px, px + rgb.size()), rgb);
  stbi_image_free(px);
}

TEST(Sink, MakeSinkPicksByOptions) {
  DecoderOptions o;
  o.dump = fresh_dir("make_sink");
  o.format = "obj";
  auto s = make_sink(o);
  ASSERT_NE(s, nullptr);
  o.format = "tga";
  EXPECT_THROW(make_sink(o), Error);

  // No dump, no --window, no display: a clear error instead of a crash.
  const char* display = std::getenv("DISPLAY");
  const std::string saved = display ? display : "";
  const char* wl = std::getenv("WAYLAND_DISPLAY");
  const std::string saved_wl = wl ? wl : "";
  unsetenv("DISPLAY");
  unsetenv("WAYLAND_DISPLAY");
  DecoderOptions none;
  try {
    make_sink(none);
    ADD_FAILURE() << "expected an Error";
  } catch (const Error& e) {
    EXPECT_NE(std::string(e.what()).find("--dump"), std::string::npos) << e.what();
  }
  if (display) setenv("DISPLAY", saved.c_str(), 1);
  if (wl) setenv("WAYLAND_DISPLAY", saved_wl.c_str(), 1);
}

bool have_display() {
  const char* d = std::getenv("DISPLAY");
  return d && *d;
}

// Pixels that differ from the top-left (background) pixel by more than 24 in some channel.
std::size_t foreground_pixels(const std::vector<std::uint8_t>& rgb) {
  std::size_t n = 0;
  for (std::size_t i = 0; i + 2 < rgb.size(); i += 3) {
    int diff = 0;
    for (int c = 0; c < 3; ++c)
      diff = std::max(diff, std::abs(int(rgb[i + std::size_t(c)]) - int(rgb[std::size_t(c)])));
    n += diff > 24;
  }
  return n;
}

TEST(Render, BuiltinFacePngIsNotBlankAndShowsTheOpenJaw) {
  if (!have_display())
    GTEST_SKIP() << "no X display ($DISPLAY unset): run the tests under xvfb-run -a";
  const BuiltinFace face = make_builtin_face(8000);
  const FaceModel& model = face.model;
  ASSERT_NE(model.fat.find(3), nullptr) << "the built-in face should come with a FAT for open_jaw";
  FaceAnimator anim(model);
  const int w = 160, h = 200;
  OffscreenRenderer r(w, h);
  r.set_mesh(model.mesh, model.mesh.positions, &model.fdps);
  std::vector<std::uint8_t> neutral, jaw;
  anim.update(FapFrame{});
  r.render(anim.positions(), anim.normals(), neutral);
  FapFrame open;
  open.set(3, 900.f);
  anim.update(open);
  r.render(anim.positions(), anim.normals(), jaw);
  ASSERT_EQ(neutral.size(), std::size_t(w * h * 3));
  const std::size_t fg = foreground_pixels(neutral);
  EXPECT_GT(fg, std::size_t(w * h / 5)) << "the face should fill a good part of the frame";
  EXPECT_LT(fg, std::size_t(w * h * 95 / 100)) << "the frame should show some background";
  std::size_t changed = 0, changed_top = 0, changed_bottom = 0;
  for (int y = 0; y < h; ++y)
    for (int x = 0; x < w; ++x) {
      const std::size_t i = (std::size_t(y) * w + std::size_t(x)) * 3;
      int diff = 0;
      for (int c = 0; c < 3; ++c)
        diff = std::max(diff,
                        std::abs(int(neutral[i + std::size_t(c)]) - int(jaw[i + std::size_t(c)])));
      if (diff > 16) {
        ++changed;
        (y < h / 2 ? changed_top : changed_bottom)++;
      }
    }
  EXPECT_GT(changed, std::size_t(w * h / 200)) << "opening the jaw must change the picture";
  EXPECT_GT(changed_bottom, 4 * changed_top) << "rows are top-first: the jaw is in the lower half";

  // Same pipeline through the PNG sink: the file decodes to exactly the rendered pixels.
  const std::string dir = fresh_dir("png");
  auto sink = make_png_dump_sink(dir, w, h);
  sink->begin(model, 25);
  ASSERT_TRUE(sink->frame({0, 25, 0}, anim.positions(), anim.normals()));
  sink->end();
  const auto png = read_binary_file(dir + "/frame_000000.png");
  int dw = 0, dh = 0, dc = 0;
  unsigned char* px = stbi_load_from_memory(png.data(), int(png.size()), &dw, &dh, &dc, 3);
  ASSERT_NE(px, nullptr);
  EXPECT_EQ(dw, w);
  EXPECT_EQ(dh, h);
  std::size_t mismatched = 0;
  for (std::size_t i = 0; i < jaw.size(); ++i) mismatched += px[i] != jaw[i];
  stbi_image_free(px);
  EXPECT_EQ(mismatched, 0u);
}

TEST(Render, CameraFramesTheNeutralBoxFromTheFront) {
  std::vector<glm::vec3> box = {{-1, -2, -0.5f}, {1, 2, 0.5f}};
  OrbitCamera cam;
  cam.fit(box, 1.f);
  EXPECT_EQ(cam.target, glm::vec3(0.f));
  const glm::vec3 eye = cam.eye();
  EXPECT_NEAR(eye.x, 0.f, 1e-6f);
  EXPECT_NEAR(eye.y, 0.f, 1e-6f);
  EXPECT_GT(eye.z, 0.5f);  // in front of the face (+z), looking down -z
  // The box's corners project inside the view.
  const glm::mat4 vp = cam.projection(1.f) * cam.view();
  for (glm::vec3 c : {glm::vec3(-1, -2, 0.5f), glm::vec3(1, 2, 0.5f), glm::vec3(1, -2, -0.5f)}) {
    const glm::vec4 p = vp * glm::vec4(c, 1.f);
    EXPECT_LT(std::abs(p.x / p.w), 1.f);
    EXPECT_LT(std::abs(p.y / p.w), 1.f);
    EXPECT_GT(std::abs(p.y / p.w), 0.6f);  // fits tightly, not a speck
  }
}

}  // namespace
}  // namespace fapstream
