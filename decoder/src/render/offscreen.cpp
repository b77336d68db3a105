#include <algorithm>
#include <cstring>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/decoder/dump.hpp"
#include "fapstream/decoder/render.hpp"
#include "gl.hpp"

namespace fapstream {

struct OffscreenRenderer::Impl {
  int width = 0, height = 0;
  GLFWwindow* window = nullptr;
  std::unique_ptr<gl::MeshDrawer> drawer;
  GLuint msaa_fbo = 0, msaa_colour = 0, msaa_depth = 0, resolve_fbo = 0, resolve_colour = 0;
  OrbitCamera camera;
  std::vector<std::uint8_t> readback;
  bool has_mesh = false;

  ~Impl() {
    if (window) {
      glfwMakeContextCurrent(window);
      drawer.reset();
      glDeleteFramebuffers(1, &resolve_fbo);
      glDeleteRenderbuffers(1, &resolve_colour);
      glDeleteFramebuffers(1, &msaa_fbo);
      glDeleteRenderbuffers(1, &msaa_depth);
      glDeleteRenderbuffers(1, &msaa_colour);
      glfwMakeContextCurrent(nullptr);
      glfwDestroyWindow(window);
      gl::glfw_release();
    }
  }
};

OffscreenRenderer::OffscreenRenderer(int width, int height) : impl_(std::make_unique<Impl>()) {
  if (width < 1 || height < 1 || width > 8192 || height > 8192)
    throw Error("render: image size " + std::to_string(width) + "x" + std::to_string(height) +
                " out of range");
  impl_->width = width;
  impl_->height = height;
  gl::glfw_acquire();
  try {
    // A hidden window only provides the context; its own framebuffer size is irrelevant.
    impl_->window = gl::create_window(64, 64, "fapstream offscreen", false, 0);
  } catch (...) {
    gl::glfw_release();
    throw;
  }
  Impl& m = *impl_;
  m.drawer = std::make_unique<gl::MeshDrawer>();
  GLint max_samples = 0;
  glGetIntegerv(GL_MAX_SAMPLES, &max_samples);
  const GLsizei samples = std::clamp(max_samples, 0, 4);
  // Multisampled FBO for smooth edges, resolved into a plain one for glReadPixels.
  glGenRenderbuffers(1, &m.msaa_colour);
  glBindRenderbuffer(GL_RENDERBUFFER, m.msaa_colour);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_RGBA8, width, height);
  glGenRenderbuffers(1, &m.msaa_depth);
  glBindRenderbuffer(GL_RENDERBUFFER, m.msaa_depth);
  glRenderbufferStorageMultisample(GL_RENDERBUFFER, samples, GL_DEPTH_COMPONENT24, width, height);
  glGenFramebuffers(1, &m.msaa_fbo);
  glBindFramebuffer(GL_FRAMEBUFFER, m.msaa_fbo);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER, m.msaa_colour);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_DEPTH_ATTACHMENT, GL_RENDERBUFFER, m.msaa_depth);
  if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
    throw Error("OpenGL: multisampled framebuffer incomplete");
  glGenRenderbuffers(1, &m.resolve_colour);
  glBindRenderbuffer(GL_RENDERBUFFER, m.resolve_colour);
  glRenderbufferStorage(GL_RENDERBUFFER, GL_RGBA8, width, height);
  glGenFramebuffers(1, &m.resolve_fbo);
  glBindFramebuffer(GL_FRAMEBUFFER, m.resolve_fbo);
  glFramebufferRenderbuffer(GL_FRAMEBUFFER, GL_COLOR_ATTACHMENT0, GL_RENDERBUFFER,
                            m.resolve_colour);
  if (glCheckFramebufferStatus(GL_FRAMEBUFFER) != GL_FRAMEBUFFER_COMPLETE)
    throw Error("OpenGL: resolve framebuffer incomplete");
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  m.readback.resize(static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3);
}

OffscreenRenderer::~OffscreenRenderer() = default;

int OffscreenRenderer::width() const { return impl_->width; }
int OffscreenRenderer::height() const { return impl_->height; }

void OffscreenRenderer::set_mesh(const Mesh& mesh, std::span<const glm::vec3> neutral,
                                 const FdpMap* fdps) {
  glfwMakeContextCurrent(impl_->window);
  impl_->drawer->set_mesh(mesh, neutral, fdps);
  impl_->camera.fit(neutral, static_cast<float>(impl_->width) / static_cast<float>(impl_->height));
  impl_->has_mesh = true;
}

void OffscreenRenderer::render(std::span<const glm::vec3> positions,
                               std::span<const glm::vec3> normals,
                               std::vector<std::uint8_t>& rgb_out) {
  Impl& m = *impl_;
  if (!m.has_mesh) throw Error("render: render() before set_mesh()");
  glfwMakeContextCurrent(m.window);
  m.drawer->update(positions, normals);
  glBindFramebuffer(GL_FRAMEBUFFER, m.msaa_fbo);
  const float aspect = static_cast<float>(m.width) / static_cast<float>(m.height);
  m.drawer->draw(m.camera.view(), m.camera.projection(aspect), m.width, m.height);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, m.msaa_fbo);
  glBindFramebuffer(GL_DRAW_FRAMEBUFFER, m.resolve_fbo);
  glBlitFramebuffer(0, 0, m.width, m.height, 0, 0, m.width, m.height, GL_COLOR_BUFFER_BIT,
                    GL_NEAREST);
  glBindFramebuffer(GL_READ_FRAMEBUFFER, m.resolve_fbo);
  glPixelStorei(GL_PACK_ALIGNMENT, 1);
  glReadPixels(0, 0, m.width, m.height, GL_RGB, GL_UNSIGNED_BYTE, m.readback.data());
  glBindFramebuffer(GL_FRAMEBUFFER, 0);
  if (const GLenum err = glGetError(); err != GL_NO_ERROR)
    throw Error("OpenGL: error 0x" + std::to_string(err) + " while rendering");
  // OpenGL's first row is the bottom one; images start at the top.
  const std::size_t row = static_cast<std::size_t>(m.width) * 3;
  rgb_out.resize(m.readback.size());
  for (int y = 0; y < m.height; ++y)
    std::memcpy(rgb_out.data() + static_cast<std::size_t>(y) * row,
                m.readback.data() + static_cast<std::size_t>(m.height - 1 - y) * row, row);
}

namespace {

class PngDumpSink final : public FrameSink {
 public:
  PngDumpSink(std::string dir, int width, int height)
      : dir_(std::move(dir)), width_(width), height_(height) {}
  void begin(const FaceModel& model, double /*fps*/) override {
    make_dirs(dir_);
    renderer_ = std::make_unique<OffscreenRenderer>(width_, height_);
    renderer_->set_mesh(model.mesh, model.mesh.positions, &model.fdps);
  }
  bool frame(const FrameStats& /*stats*/, std::span<const glm::vec3> positions,
             std::span<const glm::vec3> normals) override {
    if (!renderer_) throw Error("dump: frame() before begin()");
    renderer_->render(positions, normals, rgb_);
    write_file_atomic(dump_frame_path(dir_, done_, "png"), encode_png(width_, height_, rgb_));
    ++done_;
    return true;
  }
  void end() override { renderer_.reset(); }
  std::uint64_t frames_done() const override { return done_; }

 private:
  std::string dir_;
  int width_, height_;
  std::unique_ptr<OffscreenRenderer> renderer_;
  std::vector<std::uint8_t> rgb_;
  std::uint64_t done_ = 0;
};

}  // namespace

std::unique_ptr<FrameSink> make_png_dump_sink(const std::string& dir, int width, int height) {
  return std::make_unique<PngDumpSink>(dir, width, height);
}

}  // namespace fapstream
