// The machine's own loopback fan-out latency, with nothing of fapstream in it: the baseline that
// scripts/measure-latency runs right after the fapstream run, so the doc can say how much
// fapstream adds over the kernel + scheduler jitter of the same machine at the same moment.
// Same pattern as `encoder --listen --live --realtime` with N `decoder --connect`: one writer
// (this process) paced by absolute deadlines, N receiver processes on 127.0.0.1, TCP_NODELAY,
// one write() per receiver per tick stamped with CLOCK_MONOTONIC us just before the write
// (the encoder stamps steady_clock, which is CLOCK_MONOTONIC, just before async_write).
// --stamp tick stamps once per tick, before the first write: the baseline of the live input
// (`encoder --livelink` stamps every decoder's frame with the packet's arrival, so a decoder's
// latency includes the writes to the decoders before it).
// Usage: bench_loopback [--receivers N] [--fps F] [--seconds S] [--bytes M] [--stamp write|tick]
//                       [--json]
#include <netinet/in.h>
#include <netinet/tcp.h>
#include <poll.h>
#include <sys/socket.h>
#include <sys/wait.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <csignal>
#include <cstdint>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <string>
#include <vector>

namespace {

std::vector<pid_t> g_children;  // killed and reaped on failure so nothing outlives the bench

std::uint64_t mono_ns() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return static_cast<std::uint64_t>(ts.tv_sec) * 1000000000ull +
         static_cast<std::uint64_t>(ts.tv_nsec);
}

[[noreturn]] void fail(const std::string& what, bool with_errno = true) {
  std::fprintf(stderr, "bench_loopback: %s%s%s\n", what.c_str(), with_errno ? ": " : "",
               with_errno ? std::strerror(errno) : "");
  for (pid_t p : g_children)
    if (p > 0) kill(p, SIGKILL), waitpid(p, nullptr, 0);  // 0 = already reaped
  std::exit(1);
}

// TCP_NODELAY (the encoder and decoder set it) and a timeout on the blocking socket calls, so
// a stuck peer turns into an error instead of a hang.
bool tune(int fd, int timeout_option, int seconds) {
  int one = 1;
  timeval tv{seconds, 0};
  return setsockopt(fd, IPPROTO_TCP, TCP_NODELAY, &one, sizeof one) == 0 &&
         setsockopt(fd, SOL_SOCKET, timeout_option, &tv, sizeof tv) == 0;
}

// Nearest rank, as ConnectStats::latency_percentile in decoder/src/client/client.cpp.
std::uint32_t percentile(std::vector<std::uint32_t> v, double p) {
  if (v.empty()) return 0;
  const auto rank = static_cast<std::size_t>(std::ceil(p / 100.0 * static_cast<double>(v.size())));
  const std::size_t idx = rank == 0 ? 0 : rank - 1;
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(idx), v.end());
  return v[idx];
}

// Receiver process: connect, read whole messages until EOF, then write the samples (uint32 us)
// to its pipe. _exit, so the parent's stdio buffers and atexit handlers never run twice.
[[noreturn]] void receiver(int index, std::uint16_t port, std::size_t bytes, std::size_t frames,
                           int out) {
  auto die = [index](const char* what) {
    std::fprintf(stderr, "bench_loopback: receiver %d: %s: %s\n", index, what,
                 std::strerror(errno));
    _exit(2);
  };
  const int fd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_port = htons(port);
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  // 15 s: longer than the writer's 10 s accept deadline and than any frame interval.
  if (fd < 0 || !tune(fd, SO_RCVTIMEO, 15)) die("socket");
  if (connect(fd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0) die("connect");
  std::vector<std::uint32_t> samples;
  samples.reserve(frames);
  std::vector<unsigned char> msg(bytes);
  for (;;) {
    std::size_t got = 0;
    while (got < bytes) {  // block until the whole message is here, as a decoder must
      const ssize_t n = read(fd, msg.data() + got, bytes - got);
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) die("read");
      if (n == 0) break;
      got += static_cast<std::size_t>(n);
    }
    if (got == 0) break;  // EOF at a message boundary: the writer is done
    if (got < bytes) errno = EPROTO, die("EOF inside a message");
    const std::uint64_t now = mono_ns() / 1000;
    std::uint64_t stamp = 0;
    std::memcpy(&stamp, msg.data(), sizeof stamp);
    const std::uint64_t lat = now > stamp ? std::min<std::uint64_t>(now - stamp, UINT32_MAX) : 0;
    if (samples.size() < frames) samples.push_back(static_cast<std::uint32_t>(lat));
  }
  const auto* p = reinterpret_cast<const unsigned char*>(samples.data());
  for (std::size_t left = samples.size() * sizeof(std::uint32_t); left > 0;) {
    const ssize_t n = write(out, p, left);
    if (n < 0 && errno == EINTR) continue;
    if (n < 0) die("write to the parent");
    p += n;
    left -= static_cast<std::size_t>(n);
  }
  _exit(0);
}

double number_arg(int argc, char** argv, int& i, double lo, double hi) {
  const std::string name = argv[i];
  if (++i >= argc) fail(name + " needs a value", false);
  char* end = nullptr;
  const double v = std::strtod(argv[i], &end);
  if (end == argv[i] || *end != '\0' || !(v >= lo && v <= hi)) {
    char range[64];
    std::snprintf(range, sizeof range, ": expected a number in [%g, %g]", lo, hi);
    fail(name + " " + argv[i] + range, false);
  }
  return v;
}

}  // namespace

int main(int argc, char** argv) {
  int receivers = 10;
  double fps = 60, seconds = 10, bytes = 40;  // 40 bytes: about one fapstream FapFrame message
  bool json = false, stamp_per_tick = false;
  for (int i = 1; i < argc; ++i) {
    const std::string a = argv[i];
    if (a == "--receivers")
      receivers = static_cast<int>(number_arg(argc, argv, i, 1, 256));
    else if (a == "--fps")
      fps = number_arg(argc, argv, i, 1, 1000);
    else if (a == "--seconds")
      seconds = number_arg(argc, argv, i, 0.1, 3600);
    else if (a == "--bytes")
      bytes = std::floor(number_arg(argc, argv, i, 8, 65536));  // >= stamp
    else if (a == "--json")
      json = true;
    else if (a == "--stamp" && i + 1 < argc &&
             (std::string(argv[i + 1]) == "write" || std::string(argv[i + 1]) == "tick"))
      stamp_per_tick = std::string(argv[++i]) == "tick";
    else if (a == "--stamp")
      fail(std::string("--stamp: expected write or tick, got '") +
               (i + 1 < argc ? argv[i + 1] : "") + "'",
           false);
    else
      fail("unknown argument " + a + " (usage: bench_loopback [--receivers N] [--fps F] " +
               "[--seconds S] [--bytes M] [--stamp write|tick] [--json])",
           false);
  }
  const auto frames = static_cast<std::size_t>(std::llround(fps * seconds));
  const auto size = static_cast<std::size_t>(bytes);
  // The parent holds every sample at the end: bound that memory (1e7 x 4 bytes).
  if (frames == 0 || frames * static_cast<std::size_t>(receivers) > 10'000'000)
    fail("fps x seconds x receivers must be 1..1e7 samples", false);
  std::signal(SIGPIPE, SIG_IGN);  // a receiver that died turns into a write error, not a kill

  const int lfd = socket(AF_INET, SOCK_STREAM, 0);
  sockaddr_in addr{};
  addr.sin_family = AF_INET;
  addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
  socklen_t len = sizeof addr;
  if (lfd < 0 || bind(lfd, reinterpret_cast<sockaddr*>(&addr), sizeof addr) != 0 ||
      listen(lfd, receivers) != 0 ||
      getsockname(lfd, reinterpret_cast<sockaddr*>(&addr), &len) != 0)
    fail("listen on 127.0.0.1:0");

  // One pipe per receiver for its samples. The parent closes each write end right after the
  // fork, so later children never hold it and EOF on pipe r means receiver r is done.
  std::fflush(nullptr);
  std::vector<int> pipes;
  for (int r = 0; r < receivers; ++r) {
    int fds[2];
    if (pipe(fds) != 0) fail("pipe");
    const pid_t pid = fork();
    if (pid < 0) fail("fork");
    if (pid == 0)
      close(lfd), close(fds[0]), receiver(r + 1, ntohs(addr.sin_port), size, frames, fds[1]);
    close(fds[1]);
    g_children.push_back(pid);
    pipes.push_back(fds[0]);
  }

  // Start when every receiver is connected (bounded by 10 s), so each one measures every frame
  // (fapstream's --live timeline does not wait: its late joiners skip to the next intra frame).
  std::vector<int> socks;
  const std::uint64_t accept_deadline = mono_ns() + 10'000'000'000ull;
  while (static_cast<int>(socks.size()) < receivers) {
    const std::uint64_t now = mono_ns();
    pollfd pfd{lfd, POLLIN, 0};
    const int ready =
        poll(&pfd, 1, now < accept_deadline ? int((accept_deadline - now) / 1000000) : 0);
    if (ready < 0 && errno == EINTR) continue;
    if (ready <= 0)
      fail(std::to_string(socks.size()) + " of " + std::to_string(receivers) +
               " receivers connected within 10 s",
           ready < 0);
    const int fd = accept(lfd, nullptr, nullptr);
    if (fd < 0 || !tune(fd, SO_SNDTIMEO, 5)) fail("accept");
    socks.push_back(fd);
  }
  close(lfd);

  // Absolute deadlines from one start: a late wake-up does not shift later frames (no drift).
  std::vector<unsigned char> msg(size, 0x5a);
  const std::uint64_t start = mono_ns();
  for (std::size_t k = 0; k < frames; ++k) {
    const auto due = start + static_cast<std::uint64_t>(std::llround(double(k + 1) * 1e9 / fps));
    const timespec ts{time_t(due / 1000000000ull), long(due % 1000000000ull)};
    while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &ts, nullptr) == EINTR) {
    }
    const std::uint64_t tick_stamp = mono_ns() / 1000;
    for (int fd : socks) {
      const std::uint64_t stamp = stamp_per_tick ? tick_stamp : mono_ns() / 1000;
      std::memcpy(msg.data(), &stamp, sizeof stamp);
      const ssize_t n = write(fd, msg.data(), size);  // one write() per message
      if (n != static_cast<ssize_t>(size)) {
        if (n >= 0) errno = EIO;  // a short write of a tiny message on a blocking socket
        fail("write frame " + std::to_string(k));
      }
    }
  }
  for (int fd : socks) close(fd);  // EOF tells every receiver to report

  bool ok = true;
  std::vector<std::vector<std::uint32_t>> samples(pipes.size());
  std::vector<std::uint32_t> p50, p99, pmax;
  for (std::size_t r = 0; r < pipes.size(); ++r) {
    std::vector<unsigned char> raw;
    unsigned char buf[65536];
    for (ssize_t n; (n = read(pipes[r], buf, sizeof buf)) != 0;) {
      if (n < 0 && errno == EINTR) continue;
      if (n < 0) fail("read receiver " + std::to_string(r + 1));
      raw.insert(raw.end(), buf, buf + n);
    }
    samples[r].resize(raw.size() / sizeof(std::uint32_t));
    std::memcpy(samples[r].data(), raw.data(), samples[r].size() * sizeof(std::uint32_t));
    int status = 0;
    if (waitpid(g_children[r], &status, 0) < 0) fail("waitpid");
    g_children[r] = 0;
    if (!WIFEXITED(status) || WEXITSTATUS(status) != 0 || samples[r].size() != frames) {
      std::fprintf(stderr, "bench_loopback: receiver %zu failed (status %d, %zu of %zu frames)\n",
                   r + 1, status, samples[r].size(), frames);
      ok = false;
    }
    p50.push_back(percentile(samples[r], 50));
    p99.push_back(percentile(samples[r], 99));
    pmax.push_back(percentile(samples[r], 100));
  }
  const std::uint32_t worst = *std::max_element(p99.begin(), p99.end());
  const std::uint32_t median = percentile(p99, 50);  // nearest rank: the lower median for even N
  const std::uint32_t worst_p50 = *std::max_element(p50.begin(), p50.end());
  if (json) {
    std::printf("{\n  \"receivers\": %d,\n  \"fps\": %g,\n  \"seconds\": %g,\n  \"bytes\": %zu,\n",
                receivers, fps, seconds, size);
    std::printf("  \"stamp\": \"%s\",\n", stamp_per_tick ? "tick" : "write");
    std::printf("  \"worst_p99_us\": %u,\n  \"median_p99_us\": %u,\n", worst, median);
    std::printf("  \"worst_p50_us\": %u,\n  \"median_p50_us\": %u,\n  \"per_receiver\": [\n",
                worst_p50, percentile(p50, 50));
    for (std::size_t r = 0; r < pipes.size(); ++r)
      std::printf(
          "    {\"receiver\": %zu, \"frames\": %zu, \"p50_us\": %u, \"p99_us\": %u, "
          "\"max_us\": %u}%s\n",
          r + 1, samples[r].size(), p50[r], p99[r], pmax[r], r + 1 < pipes.size() ? "," : "");
    std::printf("  ]\n}\n");
  } else {
    std::printf(
        "bench_loopback: %d receivers, %g fps, %g s, %zu-byte messages, TCP_NODELAY, "
        "stamped per %s\n",
        receivers, fps, seconds, size, stamp_per_tick ? "tick" : "write");
    std::printf("| receiver | frames | p50 us | p99 us | max us |\n");
    std::printf("|---------:|-------:|-------:|-------:|-------:|\n");
    for (std::size_t r = 0; r < pipes.size(); ++r)
      std::printf("| %8zu | %6zu | %6u | %6u | %6u |\n", r + 1, samples[r].size(), p50[r], p99[r],
                  pmax[r]);
    std::printf("worst p99: %u us, median p99: %u us; worst p50: %u us\n", worst, median,
                worst_p50);
  }
  return ok ? 0 : 1;
}
