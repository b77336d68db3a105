#include "e2e/e2e_util.hpp"

#include <glm/geometric.hpp>

#include <algorithm>
#include <cerrno>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <sstream>
#include <stdexcept>
#include <thread>
#include <vector>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <gtest/gtest.h>

extern char** environ;

namespace fapstream::e2e {

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}

namespace {
// Polling interval of every bounded wait below (the condition is re-checked each time).
void poll_pause() { std::this_thread::sleep_for(std::chrono::milliseconds(5)); }
}  // namespace

Child::Child(const std::vector<std::string>& argv, const std::string& log_path) : log_(log_path) {
  std::vector<char*> args;
  for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
  args.push_back(nullptr);
  std::vector<std::string> env_store;
  for (char** e = environ; *e; ++e) {
    const std::string kv = *e;
    if (kv.rfind("DISPLAY=", 0) == 0 || kv.rfind("WAYLAND_DISPLAY=", 0) == 0) continue;
    env_store.push_back(kv);
  }
  std::vector<char*> env;
  for (auto& kv : env_store) env.push_back(kv.data());
  env.push_back(nullptr);

  posix_spawn_file_actions_t fa;
  posix_spawn_file_actions_init(&fa);
  posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
  posix_spawn_file_actions_addopen(&fa, 1, log_path.c_str(), O_WRONLY | O_CREAT | O_APPEND, 0644);
  posix_spawn_file_actions_adddup2(&fa, 1, 2);
  const int rc = posix_spawn(&pid_, args[0], &fa, nullptr, args.data(), env.data());
  posix_spawn_file_actions_destroy(&fa);
  if (rc != 0) throw std::runtime_error("posix_spawn " + argv[0] + ": " + std::strerror(rc));
}

Child::~Child() {
  if (!reaped_ && pid_ > 0) {
    ::kill(pid_, SIGKILL);
    int st = 0;
    ::waitpid(pid_, &st, 0);
  }
}

bool Child::running() {
  if (reaped_) return false;
  int st = 0;
  const pid_t r = ::waitpid(pid_, &st, WNOHANG);
  if (r == pid_) {
    reaped_ = true;
    status_ = st;
    return false;
  }
  return true;
}

int Child::wait(double timeout_s) {
  const double end = now_s() + timeout_s;
  while (running()) {
    if (now_s() > end) {
      ::kill(pid_, SIGKILL);
      ::waitpid(pid_, &status_, 0);
      reaped_ = true;
      return -1;
    }
    poll_pause();
  }
  if (WIFEXITED(status_)) return WEXITSTATUS(status_);
  if (WIFSIGNALED(status_)) return 128 + WTERMSIG(status_);
  return -2;
}

void Child::signal(int sig) {
  if (!reaped_) ::kill(pid_, sig);
}

std::string Child::log() const { return read_file(log_); }

std::string read_file(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return {};
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

bool file_exists(const std::string& path) { return std::filesystem::exists(path); }

bool wait_for_file(const std::string& path, double timeout_s, Child* alive) {
  const double end = now_s() + timeout_s;
  for (;;) {
    std::error_code ec;
    if (std::filesystem::exists(path, ec) && std::filesystem::file_size(path, ec) > 0 && !ec)
      return true;
    if (now_s() > end) return false;
    if (alive && !alive->running()) return false;
    poll_pause();
  }
}

namespace {
// The folders fresh_dir() made for the running test: removed when it passes, kept (their logs
// and files say what happened) when it fails.
std::vector<std::string>& test_dirs() {
  static std::vector<std::string> dirs;
  return dirs;
}
class RemoveDirsOfPassedTests final : public ::testing::EmptyTestEventListener {
  void OnTestEnd(const ::testing::TestInfo& info) override {
    if (info.result()->Passed())
      for (const std::string& d : test_dirs()) {
        std::error_code ec;
        std::filesystem::remove_all(d, ec);
      }
    test_dirs().clear();
  }
};
// Registered before main() runs the tests (gtest_main): the listener list owns it.
const bool kListenerAdded = [] {
  ::testing::UnitTest::GetInstance()->listeners().Append(new RemoveDirsOfPassedTests);
  return true;
}();
}  // namespace

std::string fresh_dir() {
  const auto* info = ::testing::UnitTest::GetInstance()->current_test_info();
  std::string name = std::string("fapstream_e2e_") + info->test_suite_name() + "_" + info->name() +
                     "_" + std::to_string(::getpid());
  const std::string dir = ::testing::TempDir() + name;
  std::filesystem::remove_all(dir);
  std::filesystem::create_directories(dir);
  test_dirs().push_back(dir);
  return dir;
}

Encoder start_encoder(const std::string& dir, const std::vector<std::string>& extra,
                      const std::string& name, const std::string& listen) {
  Encoder e;
  const std::string port_file = dir + "/" + name + ".port";
  std::vector<std::string> argv = {FAPSTREAM_ENCODER_EXE, "--listen", listen, "--port-file",
                                   port_file};
  argv.insert(argv.end(), extra.begin(), extra.end());
  e.child = std::make_unique<Child>(argv, dir + "/" + name + ".log");
  if (!wait_for_file(port_file, 180, e.child.get())) return e;
  e.port = std::atoi(read_file(port_file).c_str());
  return e;
}

std::unique_ptr<Child> start_decoder(const std::string& dir, int port,
                                     const std::vector<std::string>& extra,
                                     const std::string& name) {
  std::vector<std::string> argv = {FAPSTREAM_DECODER_EXE, "--connect",
                                   "127.0.0.1:" + std::to_string(port)};
  argv.insert(argv.end(), extra.begin(), extra.end());
  return std::make_unique<Child>(argv, dir + "/" + name + ".log");
}

int connect_tcp(int port, int rcvbuf) {
  const int fd = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
  if (fd < 0) return -1;
  if (rcvbuf > 0) ::setsockopt(fd, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_port = htons(static_cast<std::uint16_t>(port));
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  if (::connect(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0) {
    ::close(fd);
    return -1;
  }
  return fd;
}

void put_u16(std::vector<std::uint8_t>& b, unsigned v) {
  b.push_back(static_cast<std::uint8_t>(v));
  b.push_back(static_cast<std::uint8_t>(v >> 8));
}
void put_u32(std::vector<std::uint8_t>& b, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) b.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
std::uint32_t get_u32(const std::vector<std::uint8_t>& b, std::size_t at) {
  return b[at] | (b[at + 1] << 8) | (b[at + 2] << 16) |
         (static_cast<std::uint32_t>(b[at + 3]) << 24);
}

std::vector<std::string> join(std::vector<std::string> a, const std::vector<std::string>& b) {
  a.insert(a.end(), b.begin(), b.end());
  return a;
}

bool send_all(int fd, const void* data, std::size_t n) {
  const auto* p = static_cast<const char*>(data);
  while (n > 0) {
    const ssize_t k = ::send(fd, p, n, MSG_NOSIGNAL);
    if (k <= 0) return false;
    p += k;
    n -= static_cast<std::size_t>(k);
  }
  return true;
}

std::vector<std::uint8_t> read_until_closed(int fd, double timeout_s, bool* closed) {
  std::vector<std::uint8_t> out;
  const double end = now_s() + timeout_s;
  *closed = false;
  for (;;) {
    const double left = end - now_s();
    if (left <= 0) return out;
    pollfd p{fd, POLLIN, 0};
    const int r = ::poll(&p, 1, static_cast<int>(left * 1000) + 1);
    if (r <= 0) continue;
    char buf[4096];
    const ssize_t k = ::recv(fd, buf, sizeof buf, 0);
    if (k <= 0) {
      *closed = true;
      return out;
    }
    out.insert(out.end(), buf, buf + k);
  }
}

double json_number(const std::string& json, const std::string& key) {
  const std::string k = "\"" + key + "\":";
  const auto pos = json.find(k);
  if (pos == std::string::npos) return std::nan("");
  return std::strtod(json.c_str() + pos + k.size(), nullptr);
}

std::vector<float> obj_positions(const std::string& path) {
  std::vector<float> v;
  std::istringstream in(read_file(path));
  std::string line;
  while (std::getline(in, line)) {
    if (line.size() < 2 || line[0] != 'v' || line[1] != ' ') continue;
    std::istringstream ls(line.substr(2));
    float x, y, z;
    ls >> x >> y >> z;
    v.insert(v.end(), {x, y, z});
  }
  return v;
}

double mesh_rms_pct_es0(const FaceModel& model, const std::vector<FapFrame>& a,
                        const std::vector<FapFrame>& b) {
  const std::size_t nv = model.mesh.positions.size();
  std::vector<glm::vec3> pa(nv), pb(nv);
  double sq = 0;
  for (std::size_t k = 0; k < a.size() && k < b.size(); ++k) {
    FapFrame fa = a[k], fb = b[k];
    for (int h = 48; h <= 50; ++h) {
      fa.clear(h);
      fb.clear(h);
    }
    deform_reference(model, fa, nullptr, pa);
    deform_reference(model, fb, nullptr, pb);
    for (std::size_t v = 0; v < nv; ++v) sq += glm::dot(pa[v] - pb[v], pa[v] - pb[v]);
  }
  const double n = static_cast<double>(nv * std::min(a.size(), b.size()));
  return n > 0 ? 100.0 * std::sqrt(sq / n) / model.fapu.ES0 : 0.0;
}

}  // namespace fapstream::e2e
