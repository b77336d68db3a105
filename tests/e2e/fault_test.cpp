// Faults over loopback TCP (docs/reliability.md): peers that die, misbehave, never read, or
// lie about sizes. stream_test.cpp covers the basic cases (decoder killed with --realtime,
// garbage / HTTP / silent clients, bad token, too many clients, SIGTERM, encoder SIGKILL with
// two dump files checked, --reconnect on a restarted encoder); these tests add the rest and
// check more of what survives. All waits are bounded; ports are ephemeral.
#include <arpa/inet.h>
#include <netinet/in.h>
#include <poll.h>
#include <signal.h>
#include <sys/socket.h>
#include <unistd.h>
#include <zlib.h>

#include <cmath>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <regex>
#include <set>
#include <string>
#include <thread>
#include <utility>
#include <vector>

#include <gtest/gtest.h>

#include "e2e/e2e_util.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/protocol/wire.hpp"

namespace fapstream::e2e {
namespace {

namespace fs = std::filesystem;

// A framed message written by hand (docs/protocol.md): u8 type, u32 length, u32 CRC-32.
std::vector<std::uint8_t> frame(std::uint8_t type, const std::vector<std::uint8_t>& payload) {
  std::vector<std::uint8_t> f = {type};
  put_u32(f, static_cast<std::uint32_t>(payload.size()));
  put_u32(f,
          static_cast<std::uint32_t>(crc32(0, payload.data(), static_cast<uInt>(payload.size()))));
  f.insert(f.end(), payload.begin(), payload.end());
  return f;
}
// Hello: "FAPS", u16 version, u8 mode (1 = higher), u16 token length 0.
std::vector<std::uint8_t> hello(bool higher) {
  std::vector<std::uint8_t> p = {'F', 'A', 'P', 'S'};
  put_u16(p, fapstream::kProtocolVersion);
  p.push_back(higher ? 1 : 0);
  put_u16(p, 0);
  return frame(1, p);
}

// The code of `reply` when it is exactly one well-formed Error frame, else -1.
int error_code_of(const std::vector<std::uint8_t>& reply) {
  if (reply.size() < 9 + 4 || reply[0] != 3) return -1;
  const std::uint32_t len = get_u32(reply, 1);
  if (reply.size() != 9 + len) return -1;
  if (get_u32(reply, 5) != crc32(0, reply.data() + 9, len)) return -1;
  return reply[9] | (reply[10] << 8);
}

// VmRSS of a process in KiB (-1 when it cannot be read).
long rss_kib(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line))
    if (line.rfind("VmRSS:", 0) == 0) return std::strtol(line.c_str() + 6, nullptr, 10);
  return -1;
}

std::size_t count(const std::string& text, const std::string& what) {
  std::size_t n = 0;
  for (auto p = text.find(what); p != std::string::npos; p = text.find(what, p + 1)) ++n;
  return n;
}

// A face whose higher-mode preamble (Model + Fdps + Fat, 1.9 MB in protocol 3: bench_preamble
// --vertices 300000) is larger than the viewer socket's send buffer (--send-buffer 65536, which
// the kernel doubles) plus the stuck client's small receive window: a client that never reads
// then blocks the server's writes. (Protocol 2's 9 MB preamble outgrew even the kernel's
// autotuned 4 MiB buffer, net.ipv4.tcp_wmem max; protocol 3's fits in it.)
const std::vector<std::string> kBigFace = {"--vertices", "300000", "--send-buffer", "65536"};

// Under ASan/UBSan the executables run several times slower and ASan's quarantine holds freed
// memory, so time bounds stretch and resident-memory bounds are checked only in plain builds.
#if defined(__SANITIZE_ADDRESS__)
constexpr bool kSanitized = true;
#else
constexpr bool kSanitized = false;
#endif
constexpr double kSlow = kSanitized ? 4.0 : 1.0;

// A one-shot fake encoder on 127.0.0.1: accepts one connection, reads the Hello (up to 5 s),
// sends `reply`, then closes (or keeps the socket open `hold_s` seconds). For decoder faults.
class FakeServer {
 public:
  explicit FakeServer(std::vector<std::uint8_t> reply) : reply_(std::move(reply)) {
    fd_ = ::socket(AF_INET, SOCK_STREAM | SOCK_CLOEXEC, 0);
    sockaddr_in a{};
    a.sin_family = AF_INET;
    a.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (fd_ < 0 || ::bind(fd_, reinterpret_cast<sockaddr*>(&a), sizeof a) != 0 ||
        ::listen(fd_, 4) != 0)
      return;
    socklen_t len = sizeof a;
    ::getsockname(fd_, reinterpret_cast<sockaddr*>(&a), &len);
    port_ = ntohs(a.sin_port);
    thread_ = std::thread([this] { serve(); });
  }
  ~FakeServer() {
    if (thread_.joinable()) thread_.join();
    if (fd_ >= 0) ::close(fd_);
  }
  int port() const { return port_; }
  std::size_t hello_bytes() const { return got_; }

 private:
  void serve() {
    pollfd p{fd_, POLLIN, 0};
    if (::poll(&p, 1, 30000) <= 0) return;
    const int c = ::accept(fd_, nullptr, nullptr);
    if (c < 0) return;
    pollfd q{c, POLLIN, 0};
    if (::poll(&q, 1, 5000) > 0) {
      char buf[512];
      const ssize_t k = ::recv(c, buf, sizeof buf, 0);
      got_ = k > 0 ? static_cast<std::size_t>(k) : 0;
    }
    send_all(c, reply_.data(), reply_.size());
    ::shutdown(c, SHUT_WR);
    // Wait for the decoder to close its side (bounded), so it reads everything first.
    bool closed = false;
    read_until_closed(c, 10, &closed);
    ::close(c);
  }
  std::vector<std::uint8_t> reply_;
  int fd_ = -1;
  int port_ = 0;
  std::size_t got_ = 0;
  std::thread thread_;
};

// ---------------------------------------------------------------------------------------

TEST(Fault, EncoderKilledMidStreamLeavesOnlyWholeFramesAndAWholeFapFile) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--live", "--loop"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto d = start_decoder(dir, enc.port,
                         {"--dump", dir + "/d", "--format", "obj", "--save-fap", dir + "/d.fap",
                          "--stats-json", dir + "/d.json"},
                         "dec");
  ASSERT_TRUE(wait_for_file(dir + "/d/frame_000008.obj", 30, d.get())) << d->log();
  enc.child->signal(SIGKILL);
  EXPECT_EQ(enc.child->wait(10), 128 + SIGKILL);
  EXPECT_EQ(d->wait(30), 1);
  EXPECT_NE(d->log().find("mid-stream"), std::string::npos) << d->log();
  // Every file in the dump is a whole frame: no temp file left, names contiguous from 0, and
  // each OBJ has all 2000+ vertices of frame 0.
  const std::regex name(R"(frame_(\d{6})\.obj)");
  std::set<int> numbers;
  for (const auto& e : fs::directory_iterator(dir + "/d")) {
    const std::string f = e.path().filename().string();
    std::smatch m;
    ASSERT_TRUE(std::regex_match(f, m, name)) << "unexpected file " << f;
    numbers.insert(std::stoi(m[1]));
  }
  ASSERT_GE(numbers.size(), 9u);
  EXPECT_EQ(*numbers.begin(), 0);
  EXPECT_EQ(*numbers.rbegin(), static_cast<int>(numbers.size()) - 1);
  const std::size_t v0 = obj_positions(dir + "/d/frame_000000.obj").size();
  EXPECT_GE(v0, 3u * 2000u);
  for (int k : numbers) {
    char f[64];
    std::snprintf(f, sizeof f, "/d/frame_%06d.obj", k);
    EXPECT_EQ(obj_positions(dir + f).size(), v0) << f;
  }
  // The saved FAPs and the stats agree with the dump: nothing half-written, nothing lost.
  const FapSequence got = read_fap_file(dir + "/d.fap");
  EXPECT_EQ(got.frames.size(), numbers.size());
  EXPECT_EQ(json_number(read_file(dir + "/d.json"), "frames"), static_cast<double>(numbers.size()));
}

TEST(Fault, DecoderKilledInALiveStreamIsLoggedAndTheOthersFinish) {
  const std::string dir = fresh_dir();
  Encoder enc =
      start_encoder(dir, {"--vertices", "2000", "--live", "--seconds", "3", "--clients", "3"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto victim = start_decoder(dir, enc.port, {"--dump", dir + "/v", "--format", "obj"}, "victim");
  auto a = start_decoder(dir, enc.port, {"--stats-json", dir + "/a.json"}, "a");
  auto b = start_decoder(dir, enc.port, {"--lower", "--stats-json", dir + "/b.json"}, "b");
  ASSERT_TRUE(wait_for_file(dir + "/v/frame_000004.obj", 30, victim.get())) << victim->log();
  victim->signal(SIGKILL);
  EXPECT_EQ(victim->wait(10), 128 + SIGKILL);
  ASSERT_EQ(a->wait(60), 0) << a->log();
  ASSERT_EQ(b->wait(60), 0) << b->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const std::string log = enc.child->log();
  EXPECT_EQ(count(log, "disconnected: end of stream"), 2u) << log;
  EXPECT_EQ(count(log, "disconnected:"), 3u) << log;
  // The victim's line: which side of the dead socket the encoder sees first is a race (an
  // orderly close, a failed write, or the kernel's reset of unread data on a read).
  EXPECT_TRUE(log.find("client closed the connection") != std::string::npos ||
              log.find("write failed") != std::string::npos ||
              log.find("read failed: Connection reset by peer") != std::string::npos)
      << log;
  // Live: both survivors got the stream from their first (intra) frame to the end (frame 74).
  for (const char* s : {"/a.json", "/b.json"}) {
    const std::string j = read_file(dir + s);
    const double first = json_number(j, "first_frame_index");
    EXPECT_EQ(json_number(j, "frames"), 75 - first) << s;
    EXPECT_EQ(json_number(j, "frames_skipped"), 0) << s;
  }
}

TEST(Fault, ClientsBreakingTheHelloAreRefusedAndADecoderIsUnaffected) {
  const std::string dir = fresh_dir();
  // No --clients: whether client 1's Hello counts as a stream depends on how TCP splits its
  // bytes, so the encoder is stopped with SIGTERM once the good decoder is done.
  Encoder enc = start_encoder(
      dir, {"--vertices", "2000", "--seconds", "3", "--realtime", "--handshake-timeout", "2"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  auto good = start_decoder(dir, enc.port, {"--stats-json", dir + "/good.json"}, "good");
  // 1) a valid Hello followed by random bytes; 2) random bytes with a valid frame header
  // (type Hello, CRC right) but a payload that is not a Hello; 3) half a Hello, then EOF.
  std::uint32_t x = 12345;
  std::vector<std::uint8_t> junk(300);
  for (auto& c : junk) c = static_cast<std::uint8_t>((x = x * 1103515245u + 12345u) >> 24);
  std::vector<std::uint8_t> one = hello(false);
  one.insert(one.end(), junk.begin(), junk.end());
  const std::vector<std::uint8_t> two =
      frame(1, std::vector<std::uint8_t>(junk.begin(), junk.begin() + 40));
  const std::vector<std::uint8_t> h = hello(false);
  const std::vector<std::uint8_t> three(h.begin(), h.begin() + 7);
  int n = 0;
  for (const std::vector<std::uint8_t>* bytes : {&std::as_const(one), &two, &three}) {
    ++n;
    const int fd = connect_tcp(enc.port);
    ASSERT_GE(fd, 0);
    ASSERT_TRUE(send_all(fd, bytes->data(), bytes->size()));
    if (bytes == &three) ::shutdown(fd, SHUT_WR);
    bool closed = false;
    const auto reply = read_until_closed(fd, 10, &closed);
    ::close(fd);
    EXPECT_TRUE(closed) << "client " << n;
    if (bytes == &one) {
      // SessionInfo (and nothing else) may come first; the last frame must be Error(kBadMessage).
      int last_code = -1;
      std::size_t at = 0;
      while (at + 9 <= reply.size()) {
        const std::size_t end = at + 9 + get_u32(reply, at + 1);
        ASSERT_LE(end, reply.size()) << "client " << n << ": cut frame";
        ASSERT_TRUE(reply[at] == 2 || reply[at] == 3) << "type " << int(reply[at]);
        last_code =
            reply[at] == 3
                ? error_code_of(std::vector<std::uint8_t>(reply.begin() + static_cast<long>(at),
                                                          reply.begin() + static_cast<long>(end)))
                : -1;
        at = end;
      }
      EXPECT_EQ(at, reply.size());
      EXPECT_EQ(last_code, 4) << "client " << n;
    } else if (bytes == &two) {
      EXPECT_EQ(error_code_of(reply), 4) << "client " << n;  // kBadMessage
    } else {
      EXPECT_TRUE(reply.empty() || error_code_of(reply) == 4) << "client " << n;
    }
  }
  ASSERT_EQ(good->wait(60), 0) << good->log();
  enc.child->signal(SIGTERM);
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  EXPECT_EQ(json_number(read_file(dir + "/good.json"), "frames"), 75);
  EXPECT_GE(count(enc.child->log(), "refused: "), 2u) << enc.child->log();
}

TEST(Fault, OversizedLengthIsRefusedBeforeAllocation) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--seconds", "2", "--clients", "1"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  const long before = rss_kib(enc.child->pid());
  ASSERT_GT(before, 0);
  // A Hello header claiming 2 GiB, then a trickle of payload bytes.
  std::vector<std::uint8_t> header = {1};
  put_u32(header, 0x80000000u);
  put_u32(header, 0);
  header.resize(header.size() + 1000, 0xAB);
  const int fd = connect_tcp(enc.port);
  ASSERT_GE(fd, 0);
  const double t0 = now_s();
  send_all(fd, header.data(), header.size());  // may fail once the server has closed: fine
  bool closed = false;
  const auto reply = read_until_closed(fd, 10, &closed);
  ::close(fd);
  EXPECT_TRUE(closed);
  EXPECT_LT(now_s() - t0, 3.0 * kSlow);
  EXPECT_EQ(error_code_of(reply), 4) << reply.size();  // kBadMessage
  const long after = rss_kib(enc.child->pid());
  EXPECT_LT(after - before, 16 * 1024) << before << " KiB -> " << after << " KiB";
  EXPECT_GT(
      wait_until([&] { return enc.child->log().find("exceeds the limit") != std::string::npos; },
                 10),
      0)
      << enc.child->log();
  // The server still serves.
  auto d = start_decoder(dir, enc.port, {"--stats-json", dir + "/s.json"}, "dec");
  ASSERT_EQ(d->wait(60), 0) << d->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  EXPECT_EQ(json_number(read_file(dir + "/s.json"), "frames"), 50);
}

TEST(Fault, DecoderRefusesAServerFrameClaiming2GiB) {
  const std::string dir = fresh_dir();
  // SessionInfo header with a 2 GiB length (its limit is 128 bytes), then some bytes.
  std::vector<std::uint8_t> reply = {2};
  put_u32(reply, 0x80000000u);
  put_u32(reply, 0);
  reply.resize(reply.size() + 4096, 0x55);
  FakeServer server(reply);
  ASSERT_GT(server.port(), 0);
  const double t0 = now_s();
  auto d = start_decoder(dir, server.port(), {"--lower"}, "dec");
  EXPECT_EQ(d->wait(30), 1) << d->log();
  EXPECT_LT(now_s() - t0, 10.0 * kSlow);
  EXPECT_NE(d->log().find("exceeds the limit"), std::string::npos) << d->log();
  EXPECT_EQ(d->log().find("Sanitizer"), std::string::npos) << d->log();
}

TEST(Fault, DecoderFedRandomBytesFailsWithAClearMessage) {
  const std::string dir = fresh_dir();
  std::uint32_t x = 99;
  std::vector<std::uint8_t> junk(2000);
  for (auto& c : junk) c = static_cast<std::uint8_t>((x = x * 1664525u + 1013904223u) >> 24);
  junk[0] = 2;  // a known type, so the length / CRC checks are what refuse it
  FakeServer server(junk);
  ASSERT_GT(server.port(), 0);
  auto d = start_decoder(dir, server.port(), {"--lower", "--stats-json", dir + "/s.json"}, "dec");
  EXPECT_EQ(d->wait(30), 1) << d->log();
  EXPECT_NE(d->log().find("offset"), std::string::npos) << d->log();
  EXPECT_EQ(d->log().find("Sanitizer"), std::string::npos) << d->log();
  EXPECT_GT(server.hello_bytes(), 9u);  // it did send its Hello first
}

TEST(Fault, NeverReadingClientIsDroppedByTheWriteTimeoutWhileAnotherFinishes) {
  const std::string dir = fresh_dir();
  // As fast as each client reads, and long enough (600 s of frames) that only the write
  // timeout can end the stuck client's stream.
  Encoder enc = start_encoder(dir, join(kBigFace, {"--seconds", "600", "--clients", "2"}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  const long start_rss = rss_kib(enc.child->pid());
  const int stuck = connect_tcp(enc.port, 4096);
  ASSERT_GE(stuck, 0);
  const auto h = hello(true);  // higher mode: the preamble alone fills the small window
  ASSERT_TRUE(send_all(stuck, h.data(), h.size()));
  const double t0 = now_s();
  auto good = start_decoder(dir, enc.port, {"--lower", "--stats-json", dir + "/good.json"}, "good");
  ASSERT_EQ(good->wait(120), 0) << good->log();
  EXPECT_EQ(json_number(read_file(dir + "/good.json"), "frames"), 600 * 25);
  long peak = 0;
  const double dropped = wait_until(
      [&] {
        peak = std::max(peak, rss_kib(enc.child->pid()));
        return enc.child->log().find("dropped: write timeout") != std::string::npos;
      },
      30);
  ASSERT_GT(dropped, 0) << enc.child->log();
  const double at = now_s() - t0;
  EXPECT_GT(at, 9.0);           // kWriteTimeoutSeconds = 10 of no progress...
  EXPECT_LT(at, 20.0 * kSlow);  // ...and not much more
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  // Nothing piles up for the stuck client: one queued preamble write, no frame backlog.
  if (!kSanitized) {
    EXPECT_LT(peak - start_rss, 64 * 1024)
        << "encoder VmRSS " << start_rss << " -> peak " << peak << " KiB";
  }
  ::close(stuck);
}

TEST(Fault, NeverReadingClientInRealtimeIsDroppedWhileAnotherPlaysInRealTime) {
  const std::string dir = fresh_dir();
  Encoder enc =
      start_encoder(dir, join(kBigFace, {"--seconds", "8", "--realtime", "--clients", "2"}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  const int stuck = connect_tcp(enc.port, 4096);
  ASSERT_GE(stuck, 0);
  const auto h = hello(true);
  ASSERT_TRUE(send_all(stuck, h.data(), h.size()));
  const double t0 = now_s();
  auto good = start_decoder(dir, enc.port, {"--lower", "--stats-json", dir + "/good.json"}, "good");
  // The stuck client's preamble write cannot finish, so its timeline never starts: the write
  // timeout (10 s without progress) drops it. A client that read the preamble and then fell
  // behind would be dropped earlier, when its ~2 s queue fills ("too slow for --realtime").
  const double dropped = wait_until(
      [&] {
        const std::string log = enc.child->log();
        return log.find("dropped: write timeout") != std::string::npos ||
               log.find("too slow for --realtime") != std::string::npos;
      },
      30);
  ASSERT_GT(dropped, 0) << enc.child->log();
  EXPECT_LT(now_s() - t0, 15.0 * kSlow);
  ASSERT_EQ(good->wait(60), 0) << good->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const std::string j = read_file(dir + "/good.json");
  EXPECT_EQ(json_number(j, "frames"), 200);
  EXPECT_GT(json_number(j, "seconds"), 7.5);  // real time: 200 frames at 25 fps
  EXPECT_NE(enc.child->log().find("(0 frames sent)"), std::string::npos) << enc.child->log();
  ::close(stuck);
}

TEST(Fault, NeverReadingClientInALiveStreamSkipsAndIsDropped) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(
      dir, join(kBigFace, {"--live", "--seconds", "14", "--fps", "50", "--clients", "2"}));
  ASSERT_GT(enc.port, 0) << enc.child->log();
  const int stuck = connect_tcp(enc.port, 4096);
  ASSERT_GE(stuck, 0);
  const auto h = hello(true);
  ASSERT_TRUE(send_all(stuck, h.data(), h.size()));
  auto good = start_decoder(dir, enc.port, {"--lower", "--stats-json", dir + "/good.json"}, "good");
  ASSERT_EQ(good->wait(60), 0) << good->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
  const std::string log = enc.child->log();
  EXPECT_NE(log.find("too slow: skipping to the next intra frame"), std::string::npos) << log;
  EXPECT_NE(log.find("dropped: write timeout"), std::string::npos) << log;
  const std::string j = read_file(dir + "/good.json");
  EXPECT_EQ(json_number(j, "frames"), 700 - json_number(j, "first_frame_index"));
  EXPECT_EQ(json_number(j, "frames_skipped"), 0);
  ::close(stuck);
}

TEST(Fault, DefaultBindIsLoopback) {
  const std::string dir = fresh_dir();
  Encoder enc = start_encoder(dir, {"--vertices", "2000", "--seconds", "1", "--clients", "1"},
                              "encoder", "0");  // port only: the host is the default
  ASSERT_GT(enc.port, 0) << enc.child->log();
  EXPECT_NE(enc.child->log().find("listening on 127.0.0.1:" + std::to_string(enc.port)),
            std::string::npos)
      << enc.child->log();
  auto d = start_decoder(dir, enc.port, {"--stats-json", dir + "/s.json"}, "dec");
  ASSERT_EQ(d->wait(60), 0) << d->log();
  ASSERT_EQ(enc.child->wait(30), 0) << enc.child->log();
}

}  // namespace
}  // namespace fapstream::e2e
