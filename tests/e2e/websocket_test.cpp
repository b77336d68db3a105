// `encoder --http` from outside, with raw sockets: a WebSocket viewer gets the same messages as
// a TCP decoder, one per binary message; malformed HTTP / WebSocket input (plain HTTP to the
// WebSocket path, an unmasked client frame, a 2 GiB length, a close in the middle of a frame,
// a path outside the web root) is answered with a clean refusal or close frame and leaves the
// encoder serving the others.
#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <fstream>
#include <string>
#include <vector>

#include "e2e/e2e_util.hpp"
#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"

namespace fapstream::e2e {
namespace {

const std::string kJoy = std::string(FAPSTREAM_DATA_DIR) + "/xface/Faps/joy.fap";

std::string text_of(const std::vector<std::uint8_t>& b) { return std::string(b.begin(), b.end()); }

const char* kUpgrade =
    "GET /ws HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
    "Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n";

// A masked client frame (RFC 6455 section 5.2), mask key 1 2 3 4.
std::vector<std::uint8_t> client_frame(std::uint8_t op, const std::vector<std::uint8_t>& payload,
                                       bool fin = true) {
  std::vector<std::uint8_t> f = {static_cast<std::uint8_t>((fin ? 0x80 : 0) | op)};
  if (payload.size() < 126) {
    f.push_back(static_cast<std::uint8_t>(0x80 | payload.size()));
  } else {
    f.push_back(0x80 | 126);
    f.push_back(static_cast<std::uint8_t>(payload.size() >> 8));
    f.push_back(static_cast<std::uint8_t>(payload.size()));
  }
  const std::uint8_t key[4] = {1, 2, 3, 4};
  f.insert(f.end(), key, key + 4);
  for (std::size_t i = 0; i < payload.size(); ++i) f.push_back(payload[i] ^ key[i % 4]);
  return f;
}

// Connects, upgrades, and checks the 101 answer. Returns the socket (-1 on failure).
int upgraded(int port) {
  const int fd = connect_tcp(port);
  if (fd < 0 || !send_all(fd, kUpgrade, std::strlen(kUpgrade))) return -1;
  // Read the 101 head byte by byte, so no frame byte after it is consumed.
  std::string head;
  const double end = now_s() + 10;
  while (head.find("\r\n\r\n") == std::string::npos && now_s() < end && head.size() < 4096) {
    char c;
    if (::read(fd, &c, 1) != 1) return -1;
    head += c;
  }
  if (head.rfind("HTTP/1.1 101 ", 0) != 0 ||
      head.find("Sec-WebSocket-Accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n") == std::string::npos)
    return -1;
  return fd;
}

// Server frames in `b` (unmasked): the payloads of binary messages and the close code (0 when
// no close frame).
struct ServerFrames {
  std::vector<std::vector<std::uint8_t>> binary;
  int close_code = 0;
  bool partial = false;
};
ServerFrames parse_server(const std::vector<std::uint8_t>& b) {
  ServerFrames out;
  std::size_t pos = 0;
  while (pos + 2 <= b.size()) {
    const std::uint8_t op = b[pos] & 0x0F;
    std::uint64_t len = b[pos + 1] & 0x7F;
    std::size_t at = pos + 2;
    if (len == 126) {
      if (at + 2 > b.size()) break;
      len = std::uint64_t{b[at]} << 8 | b[at + 1];
      at += 2;
    } else if (len == 127) {
      if (at + 8 > b.size()) break;
      len = 0;
      for (int k = 0; k < 8; ++k) len = len << 8 | b[at + k];
      at += 8;
    }
    if (at + len > b.size()) {
      out.partial = true;
      break;
    }
    std::vector<std::uint8_t> p(b.begin() + at, b.begin() + at + len);
    if (op == 0x2) out.binary.push_back(std::move(p));
    if (op == 0x8 && p.size() >= 2) out.close_code = p[0] << 8 | p[1];
    pos = at + len;
  }
  return out;
}

TEST(WebSocket, ViewersGetOneMessagePerBinaryMessageAndBadInputNeverDisturbsThem) {
  const std::string dir = fresh_dir();
  // A web root of our own: the test does not depend on the build's web target.
  std::filesystem::create_directories(dir + "/www");
  { std::ofstream(dir + "/www/index.html") << "<!doctype html><title>t</title>\n"; }
  Encoder enc =
      start_encoder(dir, {"--fap", kJoy, "--http", "127.0.0.1:0", "--web-root", dir + "/www",
                          "--live", "--realtime", "--loop", "--max-clients", "8"});
  ASSERT_GT(enc.port, 0) << enc.child->log();
  ASSERT_TRUE(wait_for_file(dir + "/encoder.port.http", 10, enc.child.get())) << enc.child->log();
  const int port = std::stoi(read_file(dir + "/encoder.port.http"));

  // The good viewer: Hello in two fragments with a ping between them.
  const int good = upgraded(port);
  ASSERT_GE(good, 0);
  Hello hello;
  const Bytes h = frame_message(MsgType::kHello, encode_hello(hello));
  std::vector<std::uint8_t> out = client_frame(0x2, {h.begin(), h.begin() + 4}, false);
  const auto ping = client_frame(0x9, {'h', 'i'});
  const auto rest = client_frame(0x0, {h.begin() + 4, h.end()});
  out.insert(out.end(), ping.begin(), ping.end());
  out.insert(out.end(), rest.begin(), rest.end());
  ASSERT_TRUE(send_all(good, out.data(), out.size()));
  bool closed = false;
  std::vector<std::uint8_t> got = read_until_closed(good, 1.0, &closed);
  ASSERT_FALSE(closed);
  // The pong comes first (answered while reading the Hello), then SessionInfo.
  ASSERT_GE(got.size(), 4u);
  EXPECT_EQ(got[0], 0x8A);
  EXPECT_EQ(got[1], 2);
  got.erase(got.begin(), got.begin() + 4);
  ServerFrames f = parse_server(got);
  ASSERT_GE(f.binary.size(), 3u);
  EXPECT_EQ(f.binary[0][0], static_cast<std::uint8_t>(MsgType::kSessionInfo));
  for (const auto& m : f.binary) {
    // One fapstream message per binary message: header length + 9 == message size.
    ASSERT_GE(m.size(), kFrameHeaderSize);
    EXPECT_EQ(get_u32(m, 1) + kFrameHeaderSize, m.size());
  }
  const std::size_t frames_before = f.binary.size();

  // (a) plain HTTP to the WebSocket path: 426 and a close.
  {
    const int fd = connect_tcp(port);
    const std::string req = "GET /ws HTTP/1.1\r\nHost: x\r\n\r\n";
    ASSERT_TRUE(send_all(fd, req.data(), req.size()));
    bool c = false;
    const std::string r = text_of(read_until_closed(fd, 5, &c));
    EXPECT_TRUE(c);
    EXPECT_EQ(r.rfind("HTTP/1.1 426 Upgrade Required\r\n", 0), 0u) << r;
    ::close(fd);
  }
  // (b) an unmasked client frame: close 1002.
  {
    const int fd = upgraded(port);
    ASSERT_GE(fd, 0);
    const std::uint8_t frame[] = {0x82, 0x03, 'a', 'b', 'c'};
    ASSERT_TRUE(send_all(fd, frame, sizeof frame));
    bool c = false;
    const ServerFrames r = parse_server(read_until_closed(fd, 5, &c));
    EXPECT_TRUE(c);
    EXPECT_EQ(r.close_code, 1002);
    ::close(fd);
  }
  // (c) a 2 GiB length: close 1009 before any payload is sent.
  {
    const int fd = upgraded(port);
    ASSERT_GE(fd, 0);
    const std::uint8_t frame[] = {0x82, 0xFF, 0, 0, 0, 0, 0x80, 0, 0, 0, 1, 2, 3, 4};
    ASSERT_TRUE(send_all(fd, frame, sizeof frame));
    bool c = false;
    const ServerFrames r = parse_server(read_until_closed(fd, 5, &c));
    EXPECT_TRUE(c);
    EXPECT_EQ(r.close_code, 1009);
    ::close(fd);
  }
  // (d) a close frame in the middle of a fragmented message is answered with a close; a TCP
  // close in the middle of a frame just ends that connection.
  {
    const int fd = upgraded(port);
    ASSERT_GE(fd, 0);
    std::vector<std::uint8_t> b = client_frame(0x2, {h.begin(), h.begin() + 3}, false);
    const auto close = client_frame(0x8, {0x03, 0xE8});
    b.insert(b.end(), close.begin(), close.end());
    ASSERT_TRUE(send_all(fd, b.data(), b.size()));
    bool c = false;
    const ServerFrames r = parse_server(read_until_closed(fd, 5, &c));
    EXPECT_TRUE(c);
    EXPECT_EQ(r.close_code, 1000);
    ::close(fd);
    const int cut = upgraded(port);
    ASSERT_GE(cut, 0);
    const auto half = client_frame(0x2, {h.begin(), h.end()});
    ASSERT_TRUE(send_all(cut, half.data(), half.size() / 2));
    ::close(cut);
  }
  // (e) files: outside the root, another method, an oversized head.
  {
    auto ask = [port](const std::string& req) {
      const int fd = connect_tcp(port);
      send_all(fd, req.data(), req.size());
      bool c = false;
      std::string r = text_of(read_until_closed(fd, 5, &c));
      ::close(fd);
      return r.substr(0, r.find("\r\n"));
    };
    EXPECT_EQ(ask("GET /../CMakeCache.txt HTTP/1.1\r\nHost: x\r\n\r\n"), "HTTP/1.1 404 Not Found");
    EXPECT_EQ(ask("GET /%2e%2e/CMakeCache.txt HTTP/1.1\r\nHost: x\r\n\r\n"),
              "HTTP/1.1 404 Not Found");
    EXPECT_EQ(ask("DELETE / HTTP/1.1\r\nHost: x\r\n\r\n"), "HTTP/1.1 405 Method Not Allowed");
    EXPECT_EQ(ask("GET / HTTP/1.1\r\nX: " + std::string(9000, 'a')),
              "HTTP/1.1 431 Request Header Fields Too Large");
    EXPECT_EQ(ask("GET / HTTP/1.1\r\nHost: x\r\n\r\n"), "HTTP/1.1 200 OK");
    EXPECT_EQ(ask("GET /index.html/ HTTP/1.1\r\nHost: x\r\n\r\n"), "HTTP/1.1 404 Not Found");
  }

  // The good viewer kept streaming throughout, and a new one is served.
  got = read_until_closed(good, 1.0, &closed);
  EXPECT_FALSE(closed);
  f = parse_server(got);
  std::size_t fap_frames = 0;
  for (const auto& m : f.binary)
    fap_frames += m[0] == static_cast<std::uint8_t>(MsgType::kFapFrame);
  EXPECT_GE(fap_frames, 10u) << "the good viewer stalled (" << frames_before << " before)";
  // A TCP decoder joins the same live timeline (--listen and --http: one hub): it starts
  // where the WebSocket viewer's timeline has reached (bridged to its next intra frame), not at
  // frame 0.
  auto tcp =
      start_decoder(dir, enc.port, {"--frames", "10", "--stats-json", dir + "/tcp.json"}, "tcp");
  ASSERT_EQ(tcp->wait(30), 0) << tcp->log();
  const std::string js = read_file(dir + "/tcp.json");
  EXPECT_GT(json_number(js, "first_frame_index"), 0) << js;
  const int late = upgraded(port);
  ASSERT_GE(late, 0);
  const auto lh = client_frame(0x2, {h.begin(), h.end()});
  ASSERT_TRUE(send_all(late, lh.data(), lh.size()));
  f = parse_server(read_until_closed(late, 1.0, &closed));
  ASSERT_FALSE(f.binary.empty());
  EXPECT_EQ(f.binary[0][0], static_cast<std::uint8_t>(MsgType::kSessionInfo));
  ::close(late);
  ::close(good);
  enc.child->signal(SIGTERM);
  EXPECT_EQ(enc.child->wait(10), 0) << enc.child->log();
}

}  // namespace
}  // namespace fapstream::e2e
