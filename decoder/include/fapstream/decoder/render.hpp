// OpenGL output (fapstream_render library, decoder/src/render/): the window and offscreen PNG
// rendering. Only the .cpp files behind this header touch GLFW / OpenGL.
#pragma once
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <vector>

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/mesh.hpp"
#include "fapstream/decoder/sink.hpp"

namespace fapstream {

// Orbit camera framing a bounding box: looks along -z at the box centre (front view of a
// face in the MPEG-4 head frame, +y up) from a distance that fits the box's bounding sphere
// into the vertical field of view `fov_y` (radians) and the aspect ratio.
struct OrbitCamera {
  glm::vec3 target{0.f};
  float radius = 1.f;            // bounding-sphere radius of the framed box, model units
  float distance = 3.f;          // eye to target, model units
  float yaw = 0.f, pitch = 0.f;  // radians; 0, 0 = front view
  float fov_y = 0.6f;

  // Frames the axis-aligned box of `positions` (fixed afterwards). Empty input: unit box.
  void fit(std::span<const glm::vec3> positions, float aspect);
  glm::vec3 eye() const;
  glm::mat4 view() const;
  glm::mat4 projection(float aspect) const;
};

// Renders a lit mesh into an offscreen framebuffer of a hidden GLFW window (OpenGL 3.3 core).
class OffscreenRenderer {
 public:
  // Throws Error when GLFW or an OpenGL 3.3 core context cannot be created (e.g. no display:
  // run under xvfb-run).
  OffscreenRenderer(int width, int height);
  ~OffscreenRenderer();
  OffscreenRenderer(const OffscreenRenderer&) = delete;
  OffscreenRenderer& operator=(const OffscreenRenderer&) = delete;

  // Uploads the topology and frames the camera on `neutral` (fixed for later frames).
  // fdps (optional) places the lip colour.
  void set_mesh(const Mesh& mesh, std::span<const glm::vec3> neutral, const FdpMap* fdps = nullptr);
  // Draws one frame and reads it back: rgb_out receives width x height x 3 bytes, top row
  // first. Sizes as in FrameSink::frame.
  void render(std::span<const glm::vec3> positions, std::span<const glm::vec3> normals,
              std::vector<std::uint8_t>& rgb_out);
  int width() const;
  int height() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// DIR/frame_NNNNNN.png via OffscreenRenderer (created in begin()).
std::unique_ptr<FrameSink> make_png_dump_sink(const std::string& dir, int width, int height);

// Interactive window (created in begin()): left drag orbits, scroll zooms, space pauses,
// R resets the camera, Esc / close button ends; title shows frame, fps and kbit/s.
// quiet: no messages on stderr.
std::unique_ptr<FrameSink> make_window_sink(int width, int height, bool quiet);

}  // namespace fapstream
