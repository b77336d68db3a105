// Internal to fapstream_render: GLFW setup and the shared mesh drawer used by the window and
// the offscreen renderer. The only header that pulls in GLFW / OpenGL.
#pragma once
#define GLFW_INCLUDE_GLCOREARB
#include <GLFW/glfw3.h>

#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <glm/mat4x4.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/fdp_map.hpp"
#include "fapstream/common/mesh.hpp"

namespace fapstream::gl {

// glfwInit with a reference count (several renderers may live in one process, one after the
// other or together); throws Error with GLFW's own message on failure.
void glfw_acquire();
void glfw_release();

// Creates a window with an OpenGL 3.3 core context (made current). visible=false for
// offscreen use. samples: MSAA of the default framebuffer (0 for offscreen). Throws Error.
GLFWwindow* create_window(int width, int height, const char* title, bool visible, int samples);

// Per-vertex base colour: skin tone, eyes painted with iris and pupil around each eyeball's
// +z pole, teeth ivory, tongue pink (by sub-mesh name), lips tinted inside the ellipse of the
// outer lip FDPs 8.1-8.4 when `fdps` maps them.
std::vector<glm::vec3> vertex_colours(const Mesh& mesh, std::span<const glm::vec3> neutral,
                                      const FdpMap* fdps);

// Lit, two-sided, per-vertex-normal mesh drawing plus a gradient background. Needs a current
// context for every call, including the destructor.
class MeshDrawer {
 public:
  MeshDrawer();
  ~MeshDrawer();
  MeshDrawer(const MeshDrawer&) = delete;
  MeshDrawer& operator=(const MeshDrawer&) = delete;

  void set_mesh(const Mesh& mesh, std::span<const glm::vec3> neutral, const FdpMap* fdps);
  void update(std::span<const glm::vec3> positions, std::span<const glm::vec3> normals);
  // Clears and draws into the bound framebuffer of size width x height.
  void draw(const glm::mat4& view, const glm::mat4& projection, int width, int height);

 private:
  GLuint program_ = 0, background_ = 0;
  GLuint vao_ = 0, empty_vao_ = 0, vbo_pos_ = 0, vbo_nrm_ = 0, vbo_col_ = 0, ebo_ = 0;
  GLint u_view_ = -1, u_proj_ = -1;
  GLsizei index_count_ = 0;
  std::size_t vertex_count_ = 0;
};

}  // namespace fapstream::gl
