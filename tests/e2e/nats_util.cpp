#include "e2e/nats_util.hpp"

#include <algorithm>
#include <csignal>
#include <cstdlib>
#include <filesystem>
#include <string_view>

#include <arpa/inet.h>
#include <netinet/in.h>
#include <sys/socket.h>
#include <unistd.h>

namespace fapstream::e2e {

namespace {

// The number after "<key>":["<scheme>://127.0.0.1: in a ports file (0 when absent).
int port_in(const std::string& json, const std::string& key) {
  const auto at = json.find("\"" + key + "\"");
  if (at == std::string::npos) return 0;
  const auto colon = json.find("127.0.0.1:", at);
  if (colon == std::string::npos) return 0;
  return std::atoi(json.c_str() + colon + 10);
}

// GET /healthz on the monitoring port: true for {"status":"ok"}.
bool healthy(int monitor_port) {
  const int fd = connect_tcp(monitor_port);
  if (fd < 0) return false;
  const std::string req = "GET /healthz HTTP/1.0\r\nHost: 127.0.0.1\r\n\r\n";
  bool closed = false;
  std::string reply;
  if (send_all(fd, req.data(), req.size())) {
    const auto bytes = read_until_closed(fd, 2.0, &closed);
    reply.assign(bytes.begin(), bytes.end());
  }
  ::close(fd);
  return reply.find("\"status\":\"ok\"") != std::string::npos ||
         reply.find("\"status\": \"ok\"") != std::string::npos;
}

}  // namespace

NatsServer::NatsServer(const std::string& dir, const std::string& name, int port,
                       const std::vector<std::string>& extra, bool wait) {
  std::filesystem::create_directories(dir);
  std::vector<std::string> argv = {FAPSTREAM_NATS_SERVER,
                                   "-a",
                                   "127.0.0.1",
                                   "-p",
                                   std::to_string(port),
                                   "-m",
                                   "-1",
                                   "-js",
                                   "-sd",
                                   dir + "/store",
                                   "--ports_file_dir",
                                   dir,
                                   "-n",
                                   name};
  argv.insert(argv.end(), extra.begin(), extra.end());
  child_ = std::make_unique<Child>(argv, dir + "/" + name + ".log");
  ports_file_ = dir + "/" + std::filesystem::path(FAPSTREAM_NATS_SERVER).filename().string() + "_" +
                std::to_string(child_->pid()) + ".ports";
  if (wait) wait_ready(30);
}

bool NatsServer::wait_listening(double timeout_s, int* monitor_port) {
  const double end = now_s() + timeout_s;
  if (!wait_for_file(ports_file_, timeout_s, child_.get())) return false;
  // The file is written once; a partial read (no monitoring entry yet) is retried.
  int nats = 0, monitor = 0;
  wait_until(
      [&] {
        const std::string j = read_file(ports_file_);
        nats = port_in(j, "nats");
        monitor = port_in(j, "monitoring");
        return nats > 0 && monitor > 0;
      },
      std::max(0.1, end - now_s()));
  if (nats <= 0 || monitor <= 0 || !child_->running()) return false;
  port_ = nats;
  if (monitor_port) *monitor_port = monitor;
  return true;
}

bool NatsServer::wait_ready(double timeout_s) {
  const double end = now_s() + timeout_s;
  int monitor = 0;
  if (!wait_listening(timeout_s, &monitor)) return false;
  if (wait_until([&] { return !child_->running() || healthy(monitor); },
                 std::max(0.1, end - now_s())) < 0)
    return false;
  healthy_ = child_->running();
  return healthy_;
}

NatsServer::~NatsServer() {
  if (child_ && child_->running()) {
    child_->signal(SIGTERM);
    child_->wait(5);
  }
}

void NatsServer::kill() {
  child_->signal(SIGKILL);
  child_->wait(5);
}

std::vector<int> free_tcp_ports(int n) {
  std::vector<int> fds, ports;
  for (int i = 0; i < n; ++i) {
    const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    socklen_t len = sizeof a;
    if (fd < 0 || ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len) != 0) {
      if (fd >= 0) ::close(fd);
      continue;
    }
    fds.push_back(fd);
    ports.push_back(ntohs(a.sin_port));
  }
  for (int fd : fds) ::close(fd);
  return ports;
}

std::unique_ptr<Child> start_publisher(const std::string& dir, const std::string& url,
                                       const std::string& subject,
                                       const std::vector<std::string>& extra,
                                       const std::string& name) {
  std::vector<std::string> argv = {FAPSTREAM_ENCODER_EXE, "--publish", url, "--subject", subject};
  argv.insert(argv.end(), extra.begin(), extra.end());
  auto c = std::make_unique<Child>(argv, dir + "/" + name + ".log");
  wait_until(
      [&] { return !c->running() || c->log().find("stored (SessionInfo") != std::string::npos; },
      60);
  return c;
}

std::unique_ptr<Child> start_subscriber(const std::string& dir, const std::string& url,
                                        const std::string& subject,
                                        const std::vector<std::string>& extra,
                                        const std::string& name) {
  std::vector<std::string> argv = {FAPSTREAM_DECODER_EXE, "--subscribe", url, "--subject", subject};
  argv.insert(argv.end(), extra.begin(), extra.end());
  return std::make_unique<Child>(argv, dir + "/" + name + ".log");
}

bool nats_publish_raw(int port, const std::string& subject,
                      const std::vector<std::vector<std::uint8_t>>& payloads) {
  const int fd = connect_tcp(port);
  if (fd < 0) return false;
  std::string out = "CONNECT {\"verbose\":false,\"pedantic\":false,\"name\":\"e2e garbage\"}\r\n";
  for (const auto& p : payloads) {
    out += "PUB " + subject + " " + std::to_string(p.size()) + "\r\n";
    out.append(p.begin(), p.end());
    out += "\r\n";
  }
  out += "PING\r\n";
  bool ok = send_all(fd, out.data(), out.size());
  // INFO first, then our PONG once every PUB before the PING has been processed.
  std::string in;
  const double end = now_s() + 10;
  while (ok && in.find("PONG") == std::string::npos && now_s() < end) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 100) <= 0) continue;
    char buf[4096];
    const ssize_t k = ::recv(fd, buf, sizeof buf, 0);
    if (k <= 0) break;
    in.append(buf, buf + k);
  }
  ::close(fd);
  return ok && in.find("PONG") != std::string::npos;
}

int count_of(const std::string& text, const std::string& needle) {
  int n = 0;
  for (auto at = text.find(needle); at != std::string::npos; at = text.find(needle, at + 1)) ++n;
  return n;
}

}  // namespace fapstream::e2e
