// A nats-server of the test's own on loopback (Debian's nats-server, JetStream on), started
// and stopped by the test: `-a 127.0.0.1 -p PORT|-1 -m -1 -js -sd DIR --ports_file_dir DIR`,
// ready once its monitoring endpoint /healthz answers {"status":"ok"}. Also a minimal raw
// NATS publisher (the text protocol over a TCP socket) for messages the encoder would never
// send.
#pragma once
#include <memory>
#include <string>
#include <vector>

#include "e2e/e2e_util.hpp"

namespace fapstream::e2e {

class NatsServer {
 public:
  // Starts `nats-server` with its store and ports file in `dir` (created), log in
  // dir/<name>.log; `port` -1 picks a free one (a restart passes the old one). `extra` is
  // appended (cluster flags, -c FILE). Waits up to 30 s for /healthz (unless !wait: the
  // nodes of a JetStream cluster are healthy only once a quorum runs, so they are started
  // first and waited for after); ok() says whether it came.
  NatsServer(const std::string& dir, const std::string& name, int port = -1,
             const std::vector<std::string>& extra = {}, bool wait = true);
  // Waits for the ports file (the client port is open); true when it came. Optionally
  // returns the monitoring port.
  bool wait_listening(double timeout_s, int* monitor_port = nullptr);
  // wait_listening, then /healthz; true when healthy.
  bool wait_ready(double timeout_s);
  ~NatsServer();  // SIGTERM, then SIGKILL after 5 s
  NatsServer(const NatsServer&) = delete;
  NatsServer& operator=(const NatsServer&) = delete;

  bool ok() const { return healthy_; }  // wait_ready succeeded
  int port() const { return port_; }
  std::string url() const { return "nats://127.0.0.1:" + std::to_string(port_); }
  Child& child() { return *child_; }
  void kill();  // SIGKILL now, reaped (a crash)

 private:
  std::unique_ptr<Child> child_;
  std::string ports_file_;
  int port_ = 0;
  bool healthy_ = false;
};

// n distinct free TCP ports on 127.0.0.1 (bound together, then released): the cluster ports of
// a three-node cluster, which JetStream needs to know before any node starts.
std::vector<int> free_tcp_ports(int n);

// `encoder --publish URL --subject SUBJECT <extra>` (log in dir/<name>.log); running once the
// log says "publishing on nats" (nullptr-free: check ->running()). Waits up to 60 s.
std::unique_ptr<Child> start_publisher(const std::string& dir, const std::string& url,
                                       const std::string& subject,
                                       const std::vector<std::string>& extra,
                                       const std::string& name = "encoder");
// `decoder --subscribe URL --subject SUBJECT <extra>`, log in dir/<name>.log.
std::unique_ptr<Child> start_subscriber(const std::string& dir, const std::string& url,
                                        const std::string& subject,
                                        const std::vector<std::string>& extra,
                                        const std::string& name);

// Publishes each payload on `subject` through a plain NATS connection to 127.0.0.1:port and
// waits for the server's PONG (so they have been routed). Returns false on a socket error.
bool nats_publish_raw(int port, const std::string& subject,
                      const std::vector<std::vector<std::uint8_t>>& payloads);

// Times `needle` occurs in `text`.
int count_of(const std::string& text, const std::string& needle);

}  // namespace fapstream::e2e
