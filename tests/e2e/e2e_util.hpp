// Helpers for the end-to-end tests: child processes (posix_spawn, always reaped), polling
// files with deadlines, raw TCP sockets, and tiny JSON / OBJ readers. No Asio, no protocol
// library: these tests see the executables from outside.
#pragma once
#include <poll.h>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "fapstream/common/face_model.hpp"
#include "fapstream/common/fap_frame.hpp"

#include <sys/types.h>

namespace fapstream::e2e {

// A child process; the destructor kills (SIGKILL) and reaps it if it is still running.
class Child {
 public:
  // Runs argv[0] with argv, stdout and stderr appended to `log_path`, and an environment
  // without DISPLAY / WAYLAND_DISPLAY (no windows in tests). Throws std::runtime_error.
  Child(const std::vector<std::string>& argv, const std::string& log_path);
  ~Child();
  Child(const Child&) = delete;
  Child& operator=(const Child&) = delete;

  // Waits up to timeout_s for the exit. Returns the exit code, 128 + signal when killed by a
  // signal, or -1 on timeout (then the child is killed and reaped).
  int wait(double timeout_s);
  bool running();  // reaps when it has exited
  void signal(int sig);
  pid_t pid() const { return pid_; }
  const std::string& log_path() const { return log_; }
  std::string log() const;  // what it has printed so far

 private:
  pid_t pid_ = -1;
  bool reaped_ = false;
  int status_ = 0;
  std::string log_;
};

std::string read_file(const std::string& path);  // "" when missing
bool file_exists(const std::string& path);
// Polls until `path` exists and is non-empty (or `alive` has exited): true when it appeared.
bool wait_for_file(const std::string& path, double timeout_s, Child* alive = nullptr);

// A fresh, empty folder under ::testing::TempDir() named after the running test; removed after
// the test when it passed, kept when it failed.
std::string fresh_dir();

// Starts `encoder --listen 127.0.0.1:0 --port-file DIR/port <extra>` and returns its port
// (0 when it did not start within 180 s, the log says why: an ASan build of the Face Cap
// head takes over a minute to extract, fit and code its protocol 4 preamble twice).
struct Encoder {
  std::unique_ptr<Child> child;
  int port = 0;
};
Encoder start_encoder(const std::string& dir, const std::vector<std::string>& extra,
                      const std::string& name = "encoder",
                      const std::string& listen = "127.0.0.1:0");

// `decoder --connect 127.0.0.1:PORT <extra>`, log in DIR/<name>.log.
std::unique_ptr<Child> start_decoder(const std::string& dir, int port,
                                     const std::vector<std::string>& extra,
                                     const std::string& name);

// Raw TCP client on 127.0.0.1:port (-1 on failure); rcvbuf > 0 sets SO_RCVBUF before the
// connect, so the window stays that small (a client that never reads then stalls the server
// after a few KiB). send_all returns false on error; read_until_closed collects bytes until
// EOF, error or timeout (sets *closed when EOF/reset came before the timeout).
int connect_tcp(int port, int rcvbuf = 0);
bool send_all(int fd, const void* data, std::size_t n);
std::vector<std::uint8_t> read_until_closed(int fd, double timeout_s, bool* closed);

// Little-endian bytes for hand-written wire messages (docs/protocol.md).
void put_u16(std::vector<std::uint8_t>& b, unsigned v);
void put_u32(std::vector<std::uint8_t>& b, std::uint32_t v);
std::uint32_t get_u32(const std::vector<std::uint8_t>& b, std::size_t at);

// a followed by b (command-line argument lists).
std::vector<std::string> join(std::vector<std::string> a, const std::vector<std::string>& b);

// The number after "\"key\":" in a JSON text (NaN when absent).
double json_number(const std::string& json, const std::string& key);

// "v x y z" lines of an OBJ file.
std::vector<float> obj_positions(const std::string& path);

// Monotonic seconds.
double now_s();

// RMS over every vertex and frame of `model` deformed by `a` against it deformed by `b`, head
// FAPs 48-50 left out (head rotation is not a codec's mesh error), in % of ES0. The frames are
// paired by index; `a` and `b` must have the same count.
double mesh_rms_pct_es0(const FaceModel& model, const std::vector<FapFrame>& a,
                        const std::vector<FapFrame>& b);

// Polls `pred` every 20 ms until it holds or `timeout_s` passes; returns the seconds waited
// (or a negative value on timeout). Polling a log is how these tests see the encoder's view.
template <class P>
double wait_until(P pred, double timeout_s) {
  const double t0 = now_s();
  while (now_s() - t0 < timeout_s) {
    if (pred()) return now_s() - t0;
    pollfd none{};
    ::poll(&none, 0, 20);
  }
  return -1;
}

}  // namespace fapstream::e2e
