#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/decoder/dump.hpp"
#include "fapstream/decoder/render.hpp"
#include "gl.hpp"

namespace fapstream {
namespace {

using Clock = std::chrono::steady_clock;

class WindowSink final : public FrameSink {
 public:
  WindowSink(int width, int height, bool quiet) : width_(width), height_(height), quiet_(quiet) {}
  ~WindowSink() override { end(); }

  void begin(const FaceModel& model, double fps) override {
    gl::glfw_acquire();
    try {
      window_ = gl::create_window(width_, height_, "fapstream decoder", true, 4);
    } catch (...) {
      gl::glfw_release();
      throw;
    }
    glfwSetWindowUserPointer(window_, this);
    glfwSetMouseButtonCallback(window_, on_mouse_button);
    glfwSetCursorPosCallback(window_, on_cursor);
    glfwSetScrollCallback(window_, on_scroll);
    glfwSetKeyCallback(window_, on_key);
    glfwSwapInterval(1);
    drawer_ = std::make_unique<gl::MeshDrawer>();
    drawer_->set_mesh(model.mesh, model.mesh.positions, &model.fdps);
    int fw = 0, fh = 0;
    glfwGetFramebufferSize(window_, &fw, &fh);
    camera_.fit(model.mesh.positions, fh > 0 ? static_cast<float>(fw) / fh : 1.f);
    home_ = camera_;
    period_ = std::chrono::duration_cast<Clock::duration>(
        std::chrono::duration<double>(1.0 / (fps > 0 ? fps : 25.0)));
    next_ = Clock::now();
    if (!quiet_)
      std::fputs(
          "decoder: window: left drag orbits, scroll zooms, space pauses, R resets, Esc quits\n",
          stderr);
  }

  bool frame(const FrameStats& stats, std::span<const glm::vec3> positions,
             std::span<const glm::vec3> normals) override {
    if (!window_) throw Error("window: frame() before begin()");
    glfwMakeContextCurrent(window_);
    drawer_->update(positions, normals);
    stats_ = stats;
    ++done_;
    // Show the frame, then keep handling input (redrawing) until its display time is over,
    // or for as long as the user keeps playback paused.
    for (;;) {
      set_title();
      draw();
      glfwPollEvents();
      if (glfwWindowShouldClose(window_)) return false;
      const auto now = Clock::now();
      if (!paused_ && now >= next_ + period_) break;
      const double wait =
          paused_ ? 0.1 : std::chrono::duration<double>(next_ + period_ - now).count();
      glfwWaitEventsTimeout(std::max(wait, 0.0));
      if (glfwWindowShouldClose(window_)) return false;
      if (!paused_ && Clock::now() >= next_ + period_) break;
    }
    next_ += period_;
    // A late producer (slow network, pause) must not cause a burst of catch-up frames.
    if (const auto now = Clock::now(); next_ < now - period_) next_ = now - period_;
    return true;
  }

  void end() override {
    if (!window_) return;
    glfwMakeContextCurrent(window_);
    drawer_.reset();
    glfwMakeContextCurrent(nullptr);
    glfwDestroyWindow(window_);
    window_ = nullptr;
    gl::glfw_release();
  }
  std::uint64_t frames_done() const override { return done_; }

 private:
  void draw() {
    int fw = 0, fh = 0;
    glfwGetFramebufferSize(window_, &fw, &fh);
    if (fw <= 0 || fh <= 0) return;  // minimised
    const float aspect = static_cast<float>(fw) / static_cast<float>(fh);
    glBindFramebuffer(GL_FRAMEBUFFER, 0);
    drawer_->draw(camera_.view(), camera_.projection(aspect), fw, fh);
    glfwSwapBuffers(window_);
  }

  void set_title() {
    char title[160];
    std::snprintf(title, sizeof title, "fapstream  frame %llu  %.1f fps  %.1f kbit/s%s",
                  static_cast<unsigned long long>(stats_.frame), stats_.fps, stats_.kbit_per_s,
                  paused_ ? "  [paused]" : "");
    glfwSetWindowTitle(window_, title);
  }

  static WindowSink* self(GLFWwindow* w) {
    return static_cast<WindowSink*>(glfwGetWindowUserPointer(w));
  }
  static void on_mouse_button(GLFWwindow* w, int button, int action, int /*mods*/) {
    if (button != GLFW_MOUSE_BUTTON_LEFT) return;
    WindowSink* s = self(w);
    s->dragging_ = action == GLFW_PRESS;
    glfwGetCursorPos(w, &s->last_x_, &s->last_y_);
  }
  static void on_cursor(GLFWwindow* w, double x, double y) {
    WindowSink* s = self(w);
    if (s->dragging_) {
      s->camera_.yaw -= static_cast<float>(x - s->last_x_) * 0.008f;
      s->camera_.pitch =
          std::clamp(s->camera_.pitch + static_cast<float>(y - s->last_y_) * 0.008f, -1.5f, 1.5f);
    }
    s->last_x_ = x;
    s->last_y_ = y;
  }
  static void on_scroll(GLFWwindow* w, double /*dx*/, double dy) {
    WindowSink* s = self(w);
    const float lo = s->camera_.radius * 0.3f, hi = s->home_.distance * 6.f;
    s->camera_.distance =
        std::clamp(s->camera_.distance * std::pow(0.9f, static_cast<float>(dy)), lo, hi);
  }
  static void on_key(GLFWwindow* w, int key, int /*scancode*/, int action, int /*mods*/) {
    if (action != GLFW_PRESS) return;
    WindowSink* s = self(w);
    if (key == GLFW_KEY_SPACE) {
      s->paused_ = !s->paused_;
      if (!s->paused_) s->next_ = Clock::now() - s->period_;  // resume without a catch-up burst
    } else if (key == GLFW_KEY_R) {
      s->camera_ = s->home_;
    } else if (key == GLFW_KEY_ESCAPE || key == GLFW_KEY_Q) {
      glfwSetWindowShouldClose(w, GLFW_TRUE);
    }
  }

  int width_, height_;
  bool quiet_;
  GLFWwindow* window_ = nullptr;
  std::unique_ptr<gl::MeshDrawer> drawer_;
  OrbitCamera camera_, home_;
  FrameStats stats_;
  bool paused_ = false, dragging_ = false;
  double last_x_ = 0, last_y_ = 0;
  Clock::duration period_{};
  Clock::time_point next_;
  std::uint64_t done_ = 0;
};

}  // namespace

std::unique_ptr<FrameSink> make_window_sink(int width, int height, bool quiet) {
  return std::make_unique<WindowSink>(width, height, quiet);
}

std::unique_ptr<FrameSink> make_sink(const DecoderOptions& o) {
  if (!o.dump.empty()) {
    if (o.format == "png") return make_png_dump_sink(o.dump, o.width, o.height);
    return make_mesh_dump_sink(o.dump, o.format);
  }
  const char* x = std::getenv("DISPLAY");
  const char* wl = std::getenv("WAYLAND_DISPLAY");
  if (!o.window && !(x && *x) && !(wl && *wl))
    throw Error(
        "no display for a window ($DISPLAY is not set): use --dump DIR [--format png|obj|ply], or "
        "run under xvfb-run");
  return make_window_sink(o.width, o.height, o.quiet);
}

}  // namespace fapstream
