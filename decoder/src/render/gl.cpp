#include "gl.hpp"

#include <algorithm>
#include <cctype>
#include <cmath>
#include <mutex>
#include <string>

#include <glm/geometric.hpp>
#include <glm/gtc/type_ptr.hpp>

#include "fapstream/common/error.hpp"

namespace fapstream::gl {
namespace {

std::mutex g_mutex;
int g_refs = 0;
std::string g_last_error;

void on_glfw_error(int code, const char* text) {
  g_last_error = "GLFW error " + std::to_string(code) + ": " + (text ? text : "?");
}

const char* kMeshVs = R"(#version 330 core
layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_nrm;
layout(location = 2) in vec3 a_col;
uniform mat4 u_view;
uniform mat4 u_proj;
out vec3 v_pos;
out vec3 v_nrm;
out vec3 v_col;
void main() {
  vec4 p = u_view * vec4(a_pos, 1.0);
  v_pos = p.xyz;
  v_nrm = mat3(u_view) * a_nrm;
  v_col = a_col;
  gl_Position = u_proj * p;
}
)";

// Lighting in view space, linear colours, gamma at the end. Headlight (from the eye, slightly
// above so the nose casts shading downward) + a cool fill from the left + a dim rim from
// behind-right so the silhouette separates from the background.
const char* kMeshFs = R"(#version 330 core
in vec3 v_pos;
in vec3 v_nrm;
in vec3 v_col;
out vec4 frag;
void main() {
  vec3 n = normalize(v_nrm);
  if (!gl_FrontFacing) n = -n;
  vec3 v = normalize(-v_pos);
  vec3 l_head = normalize(v + vec3(0.0, 0.35, 0.0));
  vec3 l_fill = normalize(vec3(-0.8, 0.3, 0.5));
  vec3 l_rim = normalize(vec3(0.7, 0.4, -0.6));
  float d_head = max(dot(n, l_head), 0.0);
  float d_fill = max(dot(n, l_fill), 0.0);
  float rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * max(dot(n, l_rim) + 0.5, 0.0);
  float spec = pow(max(dot(n, normalize(l_head + v)), 0.0), 48.0);
  vec3 c = v_col * (0.10 + 0.85 * d_head + vec3(0.22, 0.25, 0.32) * d_fill)
         + vec3(0.10) * spec + vec3(0.25, 0.27, 0.32) * rim;
  frag = vec4(pow(clamp(c, 0.0, 1.0), vec3(1.0 / 2.2)), 1.0);
}
)";

const char* kBackgroundVs = R"(#version 330 core
out float v_t;
void main() {
  vec2 p = vec2((gl_VertexID == 1) ? 3.0 : -1.0, (gl_VertexID == 2) ? 3.0 : -1.0);
  v_t = p.y * 0.5 + 0.5;
  gl_Position = vec4(p, 0.999, 1.0);
}
)";
const char* kBackgroundFs = R"(#version 330 core
in float v_t;
out vec4 frag;
void main() {
  vec3 top = vec3(0.36, 0.40, 0.47);
  vec3 bottom = vec3(0.10, 0.11, 0.14);
  frag = vec4(mix(bottom, top, clamp(v_t, 0.0, 1.0)), 1.0);
}
)";

GLuint compile(GLenum type, const char* src) {
  const GLuint s = glCreateShader(type);
  glShaderSource(s, 1, &src, nullptr);
  glCompileShader(s);
  GLint ok = 0;
  glGetShaderiv(s, GL_COMPILE_STATUS, &ok);
  if (!ok) {
    char log[2048] = {};
    glGetShaderInfoLog(s, sizeof log, nullptr, log);
    glDeleteShader(s);
    throw Error(std::string("OpenGL: shader compile failed: ") + log);
  }
  return s;
}

GLuint link(const char* vs, const char* fs) {
  const GLuint v = compile(GL_VERTEX_SHADER, vs);
  const GLuint f = compile(GL_FRAGMENT_SHADER, fs);
  const GLuint p = glCreateProgram();
  glAttachShader(p, v);
  glAttachShader(p, f);
  glLinkProgram(p);
  glDeleteShader(v);
  glDeleteShader(f);
  GLint ok = 0;
  glGetProgramiv(p, GL_LINK_STATUS, &ok);
  if (!ok) {
    char log[2048] = {};
    glGetProgramInfoLog(p, sizeof log, nullptr, log);
    glDeleteProgram(p);
    throw Error(std::string("OpenGL: program link failed: ") + log);
  }
  return p;
}

std::string lower(std::string s) {
  for (char& c : s) c = static_cast<char>(std::tolower(static_cast<unsigned char>(c)));
  return s;
}

// sRGB 0..255 to linear, so the shader's gamma gives back the intended tone.
glm::vec3 srgb(int r, int g, int b) {
  auto lin = [](int c) { return std::pow(static_cast<float>(c) / 255.f, 2.2f); };
  return {lin(r), lin(g), lin(b)};
}

}  // namespace

void glfw_acquire() {
  std::lock_guard lock(g_mutex);
  if (g_refs == 0) {
    glfwSetErrorCallback(on_glfw_error);
    if (!glfwInit())
      throw Error("OpenGL: cannot initialise GLFW (" + g_last_error +
                  "); is there a display? run under xvfb-run, or dump obj/ply");
  }
  ++g_refs;
}

void glfw_release() {
  std::lock_guard lock(g_mutex);
  if (g_refs > 0 && --g_refs == 0) glfwTerminate();
}

GLFWwindow* create_window(int width, int height, const char* title, bool visible, int samples) {
  glfwDefaultWindowHints();
  glfwWindowHint(GLFW_CONTEXT_VERSION_MAJOR, 3);
  glfwWindowHint(GLFW_CONTEXT_VERSION_MINOR, 3);
  glfwWindowHint(GLFW_OPENGL_PROFILE, GLFW_OPENGL_CORE_PROFILE);
  glfwWindowHint(GLFW_OPENGL_FORWARD_COMPAT, GLFW_TRUE);
  glfwWindowHint(GLFW_VISIBLE, visible ? GLFW_TRUE : GLFW_FALSE);
  glfwWindowHint(GLFW_SAMPLES, samples);
  GLFWwindow* w = glfwCreateWindow(width, height, title, nullptr, nullptr);
  if (!w) throw Error("OpenGL: cannot create an OpenGL 3.3 core context (" + g_last_error + ")");
  glfwMakeContextCurrent(w);
  return w;
}

std::vector<glm::vec3> vertex_colours(const Mesh& mesh, std::span<const glm::vec3> neutral,
                                      const FdpMap* fdps) {
  std::vector<glm::vec3> col(neutral.size(), srgb(226, 170, 140));
  const glm::vec3 sclera = srgb(238, 234, 228), iris = srgb(78, 112, 140), pupil = srgb(12, 10, 10);
  for (const SubMesh& s : mesh.submeshes) {
    const std::string name = lower(s.name);
    const std::size_t end =
        std::min<std::size_t>(neutral.size(), std::size_t{s.first_vertex} + s.vertex_count);
    if (s.first_vertex >= end) continue;
    if (name.find("eye") != std::string::npos && name.find("brow") == std::string::npos &&
        name.find("lash") == std::string::npos && name.find("lid") == std::string::npos) {
      // Paint the iris and pupil around the eyeball's +z pole (the MPEG-4 gaze direction):
      // the colours ride with the vertices when the eye rotates.
      glm::vec3 c(0.f);
      for (std::size_t v = s.first_vertex; v < end; ++v) c += neutral[v];
      c /= static_cast<float>(end - s.first_vertex);
      for (std::size_t v = s.first_vertex; v < end; ++v) {
        const glm::vec3 d = neutral[v] - c;
        const float len = glm::length(d);
        const float z = len > 0.f ? d.z / len : 0.f;
        col[v] = z > 0.965f ? pupil : z > 0.86f ? iris : sclera;
      }
    } else if (name.find("teeth") != std::string::npos || name.find("tooth") != std::string::npos) {
      for (std::size_t v = s.first_vertex; v < end; ++v) col[v] = srgb(236, 230, 212);
    } else if (name.find("tongue") != std::string::npos) {
      for (std::size_t v = s.first_vertex; v < end; ++v) col[v] = srgb(196, 96, 100);
    } else if (name.find("hair") != std::string::npos || name.find("brow") != std::string::npos) {
      for (std::size_t v = s.first_vertex; v < end; ++v) col[v] = srgb(70, 50, 38);
    }
  }
  // Lips: an ellipse through the outer lip points, on the front of the skin sub-mesh.
  if (fdps && !mesh.submeshes.empty()) {
    auto at = [&](const char* id) -> const glm::vec3* {
      const auto v = fdps->vertex(id);
      return v && *v < neutral.size() ? &neutral[*v] : nullptr;
    };
    const glm::vec3 *top = at("8.1"), *bottom = at("8.2"), *left = at("8.3"), *right = at("8.4");
    if (top && bottom && left && right && left->x > right->x && top->y > bottom->y) {
      const glm::vec3 c(0.5f * (left->x + right->x), 0.5f * (top->y + bottom->y),
                        0.25f * (top->z + bottom->z + left->z + right->z));
      const float ax = 0.5f * (left->x - right->x) * 1.04f,
                  ay = 0.5f * (top->y - bottom->y) * 1.08f;
      const glm::vec3 lip = srgb(190, 100, 96);
      const SubMesh& skin = mesh.submeshes[0];
      for (std::size_t v = skin.first_vertex;
           v < std::size_t{skin.first_vertex} + skin.vertex_count && v < neutral.size(); ++v) {
        const glm::vec3 p = neutral[v];
        if (p.z < c.z - ax) continue;  // the back of the head
        const float u = (p.x - c.x) / ax, w = (p.y - c.y) / ay;
        const float r = std::sqrt(u * u + w * w);
        if (r >= 1.f) continue;
        const float t = std::clamp((1.f - r) / 0.3f, 0.f, 1.f);  // soft edge
        col[v] = col[v] + (lip - col[v]) * (t * t * (3.f - 2.f * t));
      }
    }
  }
  return col;
}

MeshDrawer::MeshDrawer() {
  program_ = link(kMeshVs, kMeshFs);
  background_ = link(kBackgroundVs, kBackgroundFs);
  u_view_ = glGetUniformLocation(program_, "u_view");
  u_proj_ = glGetUniformLocation(program_, "u_proj");
  glGenVertexArrays(1, &vao_);
  glGenVertexArrays(1, &empty_vao_);
  glGenBuffers(1, &vbo_pos_);
  glGenBuffers(1, &vbo_nrm_);
  glGenBuffers(1, &vbo_col_);
  glGenBuffers(1, &ebo_);
}

MeshDrawer::~MeshDrawer() {
  glDeleteBuffers(1, &ebo_);
  glDeleteBuffers(1, &vbo_col_);
  glDeleteBuffers(1, &vbo_nrm_);
  glDeleteBuffers(1, &vbo_pos_);
  glDeleteVertexArrays(1, &empty_vao_);
  glDeleteVertexArrays(1, &vao_);
  glDeleteProgram(background_);
  glDeleteProgram(program_);
}

void MeshDrawer::set_mesh(const Mesh& mesh, std::span<const glm::vec3> neutral,
                          const FdpMap* fdps) {
  vertex_count_ = neutral.size();
  const auto bytes = static_cast<GLsizeiptr>(vertex_count_ * sizeof(glm::vec3));
  glBindVertexArray(vao_);
  auto attrib = [&](GLuint vbo, GLuint loc, const void* data, GLenum usage) {
    glBindBuffer(GL_ARRAY_BUFFER, vbo);
    glBufferData(GL_ARRAY_BUFFER, bytes, data, usage);
    glEnableVertexAttribArray(loc);
    glVertexAttribPointer(loc, 3, GL_FLOAT, GL_FALSE, sizeof(glm::vec3), nullptr);
  };
  std::vector<glm::vec3> normals(vertex_count_);
  compute_normals(mesh, neutral, normals);
  const std::vector<glm::vec3> colours = vertex_colours(mesh, neutral, fdps);
  attrib(vbo_pos_, 0, neutral.data(), GL_STREAM_DRAW);
  attrib(vbo_nrm_, 1, normals.data(), GL_STREAM_DRAW);
  attrib(vbo_col_, 2, colours.data(), GL_STATIC_DRAW);
  glBindBuffer(GL_ELEMENT_ARRAY_BUFFER, ebo_);
  glBufferData(GL_ELEMENT_ARRAY_BUFFER,
               static_cast<GLsizeiptr>(mesh.triangles.size() * sizeof(Triangle)),
               mesh.triangles.data(), GL_STATIC_DRAW);
  index_count_ = static_cast<GLsizei>(mesh.triangles.size() * 3);
  glBindVertexArray(0);
}

void MeshDrawer::update(std::span<const glm::vec3> positions, std::span<const glm::vec3> normals) {
  if (positions.size() != vertex_count_ || normals.size() != vertex_count_)
    throw Error("render: frame has " + std::to_string(positions.size()) + " positions / " +
                std::to_string(normals.size()) + " normals for a mesh of " +
                std::to_string(vertex_count_) + " vertices");
  const auto bytes = static_cast<GLsizeiptr>(vertex_count_ * sizeof(glm::vec3));
  glBindBuffer(GL_ARRAY_BUFFER, vbo_pos_);
  glBufferSubData(GL_ARRAY_BUFFER, 0, bytes, positions.data());
  glBindBuffer(GL_ARRAY_BUFFER, vbo_nrm_);
  glBufferSubData(GL_ARRAY_BUFFER, 0, bytes, normals.data());
}

void MeshDrawer::draw(const glm::mat4& view, const glm::mat4& projection, int width, int height) {
  glViewport(0, 0, width, height);
  glDisable(GL_CULL_FACE);
  glClearColor(0.1f, 0.11f, 0.14f, 1.f);
  glClear(GL_COLOR_BUFFER_BIT | GL_DEPTH_BUFFER_BIT);
  glDisable(GL_DEPTH_TEST);
  glUseProgram(background_);
  glBindVertexArray(empty_vao_);
  glDrawArrays(GL_TRIANGLES, 0, 3);
  glEnable(GL_DEPTH_TEST);
  glDepthFunc(GL_LESS);
  glUseProgram(program_);
  glUniformMatrix4fv(u_view_, 1, GL_FALSE, glm::value_ptr(view));
  glUniformMatrix4fv(u_proj_, 1, GL_FALSE, glm::value_ptr(projection));
  glBindVertexArray(vao_);
  glDrawElements(GL_TRIANGLES, index_count_, GL_UNSIGNED_INT, nullptr);
  glBindVertexArray(0);
}

}  // namespace fapstream::gl
