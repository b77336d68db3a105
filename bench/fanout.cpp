// bench_fanout: one encoder at 30 fps (the Face Cap head playing its own animation, looping;
// --builtin: the built-in face) and N viewers, through NATS (encoder --publish, one nats-server
// of our own on loopback) and, for comparison, directly over TCP (encoder --listen). All N
// viewers of a run live in this one process: nats.c costs a read thread per connection, so
// the viewers share the library's global delivery pool (natsOptions_UseGlobalMessageDelivery)
// and small I/O buffers; the TCP viewers are plain sockets on one epoll thread.
//
//   bench_fanout [--viewers 100,1000,10000] [--seconds 60] [--tcp-max 1000]
//                [--subs-per-connection K [--grouped-only]] [--delivery-threads T]
//                [--event-loop L] [--builtin]
// --event-loop L reads every NATS connection's socket on L epoll threads of the bench's own
// (nats.c's external event loop API) instead of a read thread per connection.
// --delivery-threads sets the size of nats.c's global delivery pool (its default is 1 thread,
// which then runs every viewer's callback in turn).
//
// Per run: frames published in the measured window, frames delivered, lost (sequence gaps for
// NATS, index gaps for TCP, plus frames a viewer never got in the window), latency p50 / p99
// (encoder send time -> callback, same host), CPU seconds of the server (nats-server or the
// encoder) and of this client process, resident memory per viewer of both.
#include <nats/nats.h>

#include <algorithm>
#include <array>
#include <atomic>
#include <chrono>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <memory>
#include <mutex>
#include <sstream>
#include <string>
#include <thread>
#include <vector>

#include <arpa/inet.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <spawn.h>
#include <sys/epoll.h>
#include <sys/resource.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/session.hpp"

extern char** environ;

namespace {

using namespace fapstream;

double now_s() {
  return std::chrono::duration<double>(std::chrono::steady_clock::now().time_since_epoch()).count();
}
void pause_ms(int ms) { std::this_thread::sleep_for(std::chrono::milliseconds(ms)); }

std::string slurp(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::ostringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

struct Proc {
  pid_t pid = -1;
  std::string log;
  Proc(const std::vector<std::string>& argv, std::string log_path) : log(std::move(log_path)) {
    std::vector<char*> args;
    for (const auto& a : argv) args.push_back(const_cast<char*>(a.c_str()));
    args.push_back(nullptr);
    posix_spawn_file_actions_t fa;
    posix_spawn_file_actions_init(&fa);
    posix_spawn_file_actions_addopen(&fa, 0, "/dev/null", O_RDONLY, 0);
    posix_spawn_file_actions_addopen(&fa, 1, log.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    posix_spawn_file_actions_adddup2(&fa, 1, 2);
    if (posix_spawn(&pid, args[0], &fa, nullptr, args.data(), environ) != 0) pid = -1;
    posix_spawn_file_actions_destroy(&fa);
  }
  ~Proc() { stop(); }
  void stop() {
    if (pid <= 0) return;
    ::kill(pid, SIGTERM);
    for (int i = 0; i < 100; ++i) {
      int st = 0;
      if (::waitpid(pid, &st, WNOHANG) == pid) {
        pid = -1;
        return;
      }
      pause_ms(50);
    }
    ::kill(pid, SIGKILL);
    ::waitpid(pid, nullptr, 0);
    pid = -1;
  }
  bool wait_log(const std::string& needle, double timeout_s) const {
    const double end = now_s() + timeout_s;
    while (now_s() < end) {
      if (slurp(log).find(needle) != std::string::npos) return true;
      if (::kill(pid, 0) != 0) return false;
      pause_ms(50);
    }
    return false;
  }
};

double cpu_seconds(pid_t pid) {
  std::istringstream in(slurp("/proc/" + std::to_string(pid) + "/stat"));
  std::string field;
  double ticks = 0;
  // Fields 14 and 15 (utime, stime) after the ')' of the command name.
  std::string all = in.str();
  const auto close = all.rfind(')');
  if (close == std::string::npos) return 0;
  std::istringstream rest(all.substr(close + 2));
  for (int i = 3; i <= 15 && rest >> field; ++i)
    if (i == 14 || i == 15) ticks += std::atof(field.c_str());
  return ticks / static_cast<double>(sysconf(_SC_CLK_TCK));
}

double rss_mb(pid_t pid) {
  const std::string s = slurp("/proc/" + std::to_string(pid) + "/status");
  const auto at = s.find("VmRSS:");
  return at == std::string::npos ? 0 : std::atof(s.c_str() + at + 6) / 1024.0;
}

// Latency histogram, 10 us buckets up to 1 s (+ overflow), shared by every viewer.
constexpr std::size_t kBuckets = 100001;
std::array<std::atomic<std::uint64_t>, kBuckets> g_hist;
std::atomic<bool> g_measuring{false};

void record_latency(std::uint64_t send_us) {
  const std::uint64_t now = steady_now_us();
  const std::uint64_t lat = now > send_us ? now - send_us : 0;
  g_hist[std::min<std::uint64_t>(lat / 10, kBuckets - 1)].fetch_add(1, std::memory_order_relaxed);
}
double percentile_ms(double p) {
  std::uint64_t total = 0;
  for (auto& b : g_hist) total += b.load();
  if (total == 0) return 0;
  const auto want = static_cast<std::uint64_t>(std::ceil(p / 100.0 * static_cast<double>(total)));
  std::uint64_t seen = 0;
  for (std::size_t i = 0; i < kBuckets; ++i) {
    seen += g_hist[i].load();
    if (seen >= want) return static_cast<double>(i) * 10.0 / 1000.0;
  }
  return 1000;
}
void reset_hist() {
  for (auto& b : g_hist) b.store(0);
}

std::uint32_t u32_at(const std::uint8_t* p) {
  return static_cast<std::uint32_t>(p[0]) | static_cast<std::uint32_t>(p[1]) << 8 |
         static_cast<std::uint32_t>(p[2]) << 16 | static_cast<std::uint32_t>(p[3]) << 24;
}
std::uint64_t u64_at(const std::uint8_t* p) {
  return static_cast<std::uint64_t>(u32_at(p)) | static_cast<std::uint64_t>(u32_at(p + 4)) << 32;
}

// What one viewer saw in the measured window.
struct Count {
  std::int64_t first = -1, last = -1;  // sequence (NATS) or frame index (TCP)
  std::uint64_t received = 0, gaps = 0;
  void add(std::int64_t seq) {
    if (!g_measuring.load(std::memory_order_relaxed)) return;
    if (first < 0) first = seq;
    if (last >= 0 && seq > last + 1) gaps += static_cast<std::uint64_t>(seq - last - 1);
    last = seq;
    ++received;
  }
};

struct Totals {
  std::uint64_t delivered = 0, lost = 0, window_frames = 0;
};
// Lost = gaps + frames of the window a viewer never saw at its start or end (the window is the
// union of what the viewers saw).
Totals totals(const std::vector<Count>& v) {
  Totals t;
  std::int64_t lo = -1, hi = -1;
  for (const auto& c : v)
    if (c.first >= 0) {
      lo = lo < 0 ? c.first : std::min(lo, c.first);
      hi = std::max(hi, c.last);
    }
  if (lo < 0) return t;
  t.window_frames = static_cast<std::uint64_t>(hi - lo + 1);
  for (const auto& c : v) {
    t.delivered += c.received;
    t.lost += t.window_frames - std::min<std::uint64_t>(c.received, t.window_frames);
  }
  return t;
}

struct Result {
  std::string transport;
  int viewers = 0, connected = 0;
  double seconds = 0;
  Totals t;
  double p50 = 0, p99 = 0, server_cpu = 0, client_cpu = 0, server_mb_per_viewer = 0,
         client_mb_per_viewer = 0;
  std::string note;
};

// ---- NATS viewers ----
struct NatsViewer {
  natsConnection* nc = nullptr;  // owned when own_nc (the first viewer of its connection)
  bool own_nc = false;
  natsSubscription* sub = nullptr;
  Count count;
};

void on_nats_msg(natsConnection*, natsSubscription*, natsMsg* msg, void* closure) {
  auto* v = static_cast<NatsViewer*>(closure);
  const auto* d = reinterpret_cast<const std::uint8_t*>(natsMsg_GetData(msg));
  const int n = natsMsg_GetDataLength(msg);
  // Envelope (10) + frame header (9) + index (4) + send time (8).
  if (n >= 31 && d[0] == 0xF5 && d[10] == static_cast<std::uint8_t>(MsgType::kFapFrame)) {
    if (g_measuring.load(std::memory_order_relaxed)) record_latency(u64_at(d + 23));
    v->count.add(u32_at(d + 6));
  }
  natsMsg_Destroy(msg);
}

// ---- nats.c on our own epoll threads (--event-loop L): no read thread per connection ----
// nats.c's external event loop API (natsOptions_SetEventLoop): the library tells us which
// socket to watch for reading / writing and we call natsConnection_Process{Read,Write}Event
// when it is ready. Each connection belongs to one loop thread, so its events never run
// concurrently; the loops are stopped before any connection is closed, so no event can reach a
// destroyed connection.
struct EvLoop;
struct EvConn {
  EvLoop* loop = nullptr;
  natsConnection* nc = nullptr;
  int fd = -1;
  bool read = false, write = false;
};
struct EvLoop {
  int ep = epoll_create1(EPOLL_CLOEXEC);
  std::atomic<bool> stop{false};
  std::thread thread;
  std::mutex m;                                // guards conns (attach runs on nats.c's threads)
  std::vector<std::unique_ptr<EvConn>> conns;  // freed with the loop, after it has stopped
  ~EvLoop() {
    stop = true;
    if (thread.joinable()) thread.join();
    if (ep >= 0) close(ep);
  }
  void watch(EvConn* c, int op) {
    epoll_event ev{};
    ev.events = (c->read ? EPOLLIN : 0u) | (c->write ? EPOLLOUT : 0u);
    ev.data.ptr = c;
    epoll_ctl(ep, op, c->fd, &ev);
  }
  void run() {
    std::array<epoll_event, 512> evs;
    while (!stop.load(std::memory_order_relaxed)) {
      const int n = epoll_wait(ep, evs.data(), static_cast<int>(evs.size()), 50);
      for (int i = 0; i < n; ++i) {
        auto* c = static_cast<EvConn*>(evs[i].data.ptr);
        if (c->fd < 0) continue;  // detached within this batch
        if (evs[i].events & (EPOLLIN | EPOLLERR | EPOLLHUP)) natsConnection_ProcessReadEvent(c->nc);
        if (c->fd >= 0 && (evs[i].events & EPOLLOUT)) natsConnection_ProcessWriteEvent(c->nc);
      }
    }
  }
};
natsStatus ev_attach(void** user, void* loop, natsConnection* nc, natsSock fd) {
  auto* l = static_cast<EvLoop*>(loop);
  auto* c = static_cast<EvConn*>(*user);
  if (!c) {
    auto owned = std::make_unique<EvConn>();
    c = owned.get();
    std::lock_guard<std::mutex> lock(l->m);
    l->conns.push_back(std::move(owned));
  }
  // A reconnect brings a new socket; the old one was closed (and so left the epoll set).
  c->loop = l;
  c->nc = nc;
  c->fd = fd;
  c->read = true;
  c->write = false;
  l->watch(c, EPOLL_CTL_ADD);
  *user = c;
  return NATS_OK;
}
natsStatus ev_read(void* user, bool add) {
  auto* c = static_cast<EvConn*>(user);
  c->read = add;
  if (c->fd >= 0) c->loop->watch(c, EPOLL_CTL_MOD);
  return NATS_OK;
}
natsStatus ev_write(void* user, bool add) {
  auto* c = static_cast<EvConn*>(user);
  c->write = add;
  if (c->fd >= 0) c->loop->watch(c, EPOLL_CTL_MOD);
  return NATS_OK;
}
natsStatus ev_detach(void* user) {
  auto* c = static_cast<EvConn*>(user);
  if (c->fd >= 0) epoll_ctl(c->loop->ep, EPOLL_CTL_DEL, c->fd, nullptr);
  c->fd = -1;
  return NATS_OK;
}

// `per_conn` viewers share one connection (1 = one connection per viewer, as real viewers on
// their own machines; more = what a relay or a leaf node next to many viewers costs the server).
// `loops` > 0: the connections' sockets are read by that many epoll threads of ours instead of
// one nats.c read thread each.
Result run_nats(int n, int per_conn, double seconds, const std::string& url, pid_t server_pid,
                int loops) {
  Result r;
  r.transport = per_conn == 1 ? "nats" : "nats, " + std::to_string(per_conn) + " subs/conn";
  if (loops > 0)
    r.transport += ", " + std::to_string(loops) + " epoll thread" + (loops > 1 ? "s" : "");
  std::vector<std::unique_ptr<EvLoop>> evloops;
  for (int i = 0; i < loops; ++i) {
    evloops.push_back(std::make_unique<EvLoop>());
    EvLoop* l = evloops.back().get();
    l->thread = std::thread([l] { l->run(); });
  }
  r.viewers = n;
  const double rss0 = rss_mb(getpid()), srss0 = rss_mb(server_pid);
  std::vector<std::unique_ptr<NatsViewer>> viewers;
  natsOptions* opts = nullptr;
  natsOptions_Create(&opts);
  natsOptions_SetURL(opts, url.c_str());
  natsOptions_UseGlobalMessageDelivery(opts, true);
  natsOptions_SetIOBufSize(opts, 8 * 1024);
  natsOptions_SetMaxPendingMsgs(opts, 4096);
  natsOptions_SetPingInterval(opts, 60000);
  natsOptions_SetTimeout(opts, 10000);
  // Subscribers publish nothing: no flusher thread per connection.
  natsOptions_SetSendAsap(opts, true);
  for (int i = 0; i < n; ++i) {
    auto v = std::make_unique<NatsViewer>();
    if (i % per_conn == 0) {
      if (loops > 0)
        natsOptions_SetEventLoop(
            opts, evloops[static_cast<std::size_t>(i / per_conn) % evloops.size()].get(), ev_attach,
            ev_read, ev_write, ev_detach);
      if (natsConnection_Connect(&v->nc, opts) != NATS_OK) {
        r.note = "connect " + std::to_string(i) + ": " + nats_GetLastError(nullptr);
        break;
      }
      v->own_nc = true;
    } else {
      v->nc = viewers.back()->nc;
    }
    if (natsConnection_Subscribe(&v->sub, v->nc, "bench.face", on_nats_msg, v.get()) != NATS_OK) {
      r.note = "subscribe " + std::to_string(i) + ": " + nats_GetLastError(nullptr);
      if (v->own_nc) natsConnection_Destroy(v->nc);
      break;
    }
    viewers.push_back(std::move(v));
  }
  natsOptions_Destroy(opts);
  r.connected = static_cast<int>(viewers.size());
  pause_ms(1000);  // let every subscription propagate before the window opens
  reset_hist();
  const double c0 = cpu_seconds(getpid()), s0 = cpu_seconds(server_pid), t0 = now_s();
  g_measuring = true;
  pause_ms(static_cast<int>(seconds * 1000));
  g_measuring = false;
  r.seconds = now_s() - t0;
  r.client_cpu = cpu_seconds(getpid()) - c0;
  r.server_cpu = cpu_seconds(server_pid) - s0;
  r.p50 = percentile_ms(50);
  r.p99 = percentile_ms(99);
  if (r.connected > 0) {
    r.client_mb_per_viewer = (rss_mb(getpid()) - rss0) / r.connected;
    r.server_mb_per_viewer = (rss_mb(server_pid) - srss0) / r.connected;
  }
  std::vector<Count> counts;
  for (auto& v : viewers) counts.push_back(v->count);
  r.t = totals(counts);
  if (loops > 0) {
    // Stop reading first: no event may reach a connection being closed.
    for (auto& l : evloops) {
      l->stop = true;
      l->thread.join();
    }
  } else {
    for (auto& v : viewers) natsSubscription_Unsubscribe(v->sub);
  }
  for (auto& v : viewers)
    if (v->own_nc) natsConnection_Close(v->nc);
  for (auto& v : viewers) natsSubscription_Destroy(v->sub);
  for (auto& v : viewers)
    if (v->own_nc) natsConnection_Destroy(v->nc);
  return r;
}

// ---- TCP viewers: lower-mode Hello, then frames; one epoll thread reads them all ----
struct TcpViewer {
  int fd = -1;
  FrameParser parser{Direction::kToDecoder, "bench"};
  Count count;
};

Result run_tcp(int n, double seconds, int port, pid_t encoder_pid) {
  Result r;
  r.transport = "tcp";
  r.viewers = n;
  const double rss0 = rss_mb(getpid()), srss0 = rss_mb(encoder_pid);
  const Bytes hello =
      frame_message(MsgType::kHello, encode_hello(Hello{kProtocolVersion, ClientMode::kLower, ""}));
  const int ep = epoll_create1(0);
  std::vector<std::unique_ptr<TcpViewer>> viewers;
  for (int i = 0; i < n; ++i) {
    auto v = std::make_unique<TcpViewer>();
    v->fd = ::socket(AF_INET, SOCK_STREAM, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_port = htons(static_cast<std::uint16_t>(port));
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (v->fd < 0 || ::connect(v->fd, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        ::send(v->fd, hello.data(), hello.size(), MSG_NOSIGNAL) !=
            static_cast<ssize_t>(hello.size())) {
      r.note = "connect " + std::to_string(i) + ": " + std::strerror(errno);
      if (v->fd >= 0) ::close(v->fd);
      break;
    }
    const int one = 1;
    ::setsockopt(v->fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one);
    ::fcntl(v->fd, F_SETFL, O_NONBLOCK);
    epoll_event e{};
    e.events = EPOLLIN;
    e.data.ptr = v.get();
    epoll_ctl(ep, EPOLL_CTL_ADD, v->fd, &e);
    viewers.push_back(std::move(v));
  }
  r.connected = static_cast<int>(viewers.size());
  std::atomic<bool> run{true};
  std::uint64_t closed = 0;
  std::thread reader([&] {
    std::vector<epoll_event> evs(1024);
    std::vector<std::uint8_t> buf(64 * 1024);
    Message m;
    while (run) {
      const int k = epoll_wait(ep, evs.data(), static_cast<int>(evs.size()), 100);
      for (int i = 0; i < k; ++i) {
        auto* v = static_cast<TcpViewer*>(evs[static_cast<std::size_t>(i)].data.ptr);
        const ssize_t got = ::recv(v->fd, buf.data(), buf.size(), 0);
        if (got <= 0) {
          if (got == 0 || (errno != EAGAIN && errno != EWOULDBLOCK)) {
            epoll_ctl(ep, EPOLL_CTL_DEL, v->fd, nullptr);
            ++closed;
          }
          continue;
        }
        v->parser.feed(std::span<const std::uint8_t>(buf.data(), static_cast<std::size_t>(got)));
        while (v->parser.pop(m) == FrameParser::Result::kMessage)
          if (m.type == MsgType::kFapFrame && m.payload.size() >= 12) {
            if (g_measuring.load(std::memory_order_relaxed)) record_latency(u64_at(&m.payload[4]));
            v->count.add(u32_at(m.payload.data()));
          }
      }
    }
  });
  pause_ms(1000);
  reset_hist();
  const double c0 = cpu_seconds(getpid()), s0 = cpu_seconds(encoder_pid), t0 = now_s();
  g_measuring = true;
  pause_ms(static_cast<int>(seconds * 1000));
  g_measuring = false;
  r.seconds = now_s() - t0;
  r.client_cpu = cpu_seconds(getpid()) - c0;
  r.server_cpu = cpu_seconds(encoder_pid) - s0;
  r.p50 = percentile_ms(50);
  r.p99 = percentile_ms(99);
  if (r.connected > 0) {
    r.client_mb_per_viewer = (rss_mb(getpid()) - rss0) / r.connected;
    r.server_mb_per_viewer = (rss_mb(encoder_pid) - srss0) / r.connected;
  }
  run = false;
  reader.join();
  if (closed > 0) r.note += std::to_string(closed) + " connections closed by the encoder";
  std::vector<Count> counts;
  for (auto& v : viewers) counts.push_back(v->count);
  r.t = totals(counts);
  for (auto& v : viewers) ::close(v->fd);
  ::close(ep);
  return r;
}

int free_port() {
  const int fd = ::socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in a{};
  a.sin_family = AF_INET;
  a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof a;
  ::bind(fd, reinterpret_cast<sockaddr*>(&a), sizeof a);
  ::getsockname(fd, reinterpret_cast<sockaddr*>(&a), &len);
  ::close(fd);
  return ntohs(a.sin_port);
}

void print(const Result& r) {
  std::printf(
      "| %s | %d | %d | %.0f | %llu | %llu | %llu | %.2f | %.2f | %.1f%% | %.1f%% | %.1f | %.1f | "
      "%s |\n",
      r.transport.c_str(), r.viewers, r.connected, r.seconds,
      static_cast<unsigned long long>(r.t.window_frames),
      static_cast<unsigned long long>(r.t.delivered), static_cast<unsigned long long>(r.t.lost),
      r.p50, r.p99, 100.0 * r.server_cpu / std::max(r.seconds, 1e-9),
      100.0 * r.client_cpu / std::max(r.seconds, 1e-9), r.server_mb_per_viewer * 1024.0,
      r.client_mb_per_viewer * 1024.0, r.note.c_str());
  std::fflush(stdout);
}

}  // namespace

int main(int argc, char** argv) {
  std::vector<int> ns = {100, 1000, 10000};
  double seconds = 60;
  int tcp_max = 1000;
  int per_conn = 1;
  int delivery_threads = 0;   // 0: the library's default
  bool grouped_only = false;  // with K > 1: skip the run of one viewer per connection
  int loops = 0;              // --event-loop L: our epoll threads read the NATS sockets
  bool builtin = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    auto next = [&]() -> std::string {
      if (i + 1 >= argc) {
        std::fprintf(stderr, "bench_fanout: %s needs a value\n", a.c_str());
        std::exit(2);
      }
      return argv[++i];
    };
    if (a == "--viewers") {
      ns.clear();
      std::stringstream ss(next());
      for (std::string t; std::getline(ss, t, ',');) ns.push_back(std::atoi(t.c_str()));
    } else if (a == "--seconds") {
      seconds = std::atof(next().c_str());
    } else if (a == "--tcp-max") {
      tcp_max = std::atoi(next().c_str());
    } else if (a == "--subs-per-connection") {
      per_conn = std::max(1, std::atoi(next().c_str()));
    } else if (a == "--delivery-threads") {
      delivery_threads = std::atoi(next().c_str());
      if (delivery_threads < 1 || delivery_threads > 64) {
        std::fprintf(stderr, "bench_fanout: --delivery-threads must be 1..64\n");
        return 2;
      }
    } else if (a == "--event-loop") {
      loops = std::atoi(next().c_str());
      if (loops < 1 || loops > 16) {
        std::fprintf(stderr, "bench_fanout: --event-loop must be 1..16\n");
        return 2;
      }
    } else if (a == "--grouped-only") {
      grouped_only = true;
    } else if (a == "--builtin") {
      builtin = true;
    } else {
      std::fprintf(stderr,
                   "usage: bench_fanout [--viewers 100,1000,10000] [--seconds 60] [--tcp-max N] "
                   "[--subs-per-connection K [--grouped-only]] [--delivery-threads T] "
                   "[--event-loop L] [--builtin]\n");
      return 2;
    }
  }
  for (int n : ns)
    if (n < 1 || n > 20000) {
      std::fprintf(stderr, "bench_fanout: --viewers values must be 1..20000\n");
      return 2;
    }
  if (!(seconds > 0) || seconds > 3600) {
    std::fprintf(stderr, "bench_fanout: --seconds must be in (0, 3600]\n");
    return 2;
  }
  // Every viewer is a socket here and in the server.
  rlimit fl{};
  getrlimit(RLIMIT_NOFILE, &fl);
  fl.rlim_cur = fl.rlim_max;
  setrlimit(RLIMIT_NOFILE, &fl);

  // TMPDIR when set (the system's temporary folder otherwise): the server's store goes there.
  std::string tmpl = std::filesystem::temp_directory_path().string() + "/bench_fanout_XXXXXX";
  if (!mkdtemp(tmpl.data())) {
    std::fprintf(stderr, "bench_fanout: cannot create %s\n", tmpl.c_str());
    return 1;
  }
  const std::string dir = tmpl;
  const int nats_port = free_port();
  const std::string url = "nats://127.0.0.1:" + std::to_string(nats_port);
  Proc server({FAPSTREAM_NATS_SERVER, "-a", "127.0.0.1", "-p", std::to_string(nats_port), "-js",
               "-sd", dir + "/js"},
              dir + "/nats-server.log");
  if (!server.wait_log("Server is ready", 30)) {
    std::fprintf(stderr, "bench_fanout: nats-server did not start:\n%s\n",
                 slurp(server.log).c_str());
    return 1;
  }
  const std::string data = FAPSTREAM_DATA_DIR;
  std::vector<std::string> source =
      builtin
          ? std::vector<std::string>{"--vertices", "20000", "--seconds", "10", "--fps", "30"}
          : std::vector<std::string>{"--input", data + "/threejs-facecap/facecap_decoded.glb",
                                     "--fdp", FAPSTREAM_SOURCE_DIR "/examples/facecap/facecap.fdp"};
  const int tcp_port = free_port();
  std::vector<std::string> enc = {FAPSTREAM_ENCODER_EXE,
                                  "--publish",
                                  url,
                                  "--subject",
                                  "bench.face",
                                  "--listen",
                                  "127.0.0.1:" + std::to_string(tcp_port),
                                  "--realtime",
                                  "--loop",
                                  "--max-clients",
                                  "20000"};
  enc.insert(enc.end(), source.begin(), source.end());
  const double te = now_s();
  Proc encoder(enc, dir + "/encoder.log");
  if (!encoder.wait_log("stored (SessionInfo", 600)) {
    std::fprintf(stderr, "bench_fanout: the encoder did not publish:\n%s\n",
                 slurp(encoder.log).c_str());
    return 1;
  }
  std::printf("encoder ready after %.1f s (%s), %g s per run, nats-server %s\n\n", now_s() - te,
              builtin ? "built-in face" : "Face Cap head", seconds, url.c_str());
  if (delivery_threads > 0 && nats_SetMessageDeliveryPoolSize(delivery_threads) != NATS_OK) {
    std::fprintf(stderr, "bench_fanout: --delivery-threads %d: %s\n", delivery_threads,
                 nats_GetLastError(nullptr));
    return 1;
  }
  std::printf("nats.c delivery pool: %s\n\n",
              delivery_threads > 0 ? (std::to_string(delivery_threads) + " threads").c_str()
                                   : "the library's default (1 thread)");
  std::printf(
      "| transport | viewers | connected | s | frames in window | delivered | lost | p50 ms | "
      "p99 ms | server CPU | client CPU | server KiB/viewer | client KiB/viewer | note |\n"
      "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n");
  for (int n : ns) {
    if (per_conn == 1 || !grouped_only) print(run_nats(n, 1, seconds, url, server.pid, loops));
    if (per_conn > 1) print(run_nats(n, per_conn, seconds, url, server.pid, loops));
    if (n <= tcp_max) print(run_tcp(n, seconds, tcp_port, encoder.pid));
  }
  encoder.stop();
  server.stop();
  nats_CloseAndWait(5000);
  std::string rm = "rm -rf '" + dir + "'";
  if (std::system(rm.c_str()) != 0)
    std::fprintf(stderr, "bench_fanout: cannot remove %s\n", dir.c_str());
  return 0;
}
