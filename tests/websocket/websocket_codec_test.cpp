// The socket-free WebSocket codec of `encoder --http` (encoder/src/serve/websocket/
// websocket_codec.hpp): SHA-1/base64 against published vectors, the RFC 6455 examples byte for
// byte, the request parser's and the frame reader's refusals with their close codes.
#include <gtest/gtest.h>

#include <string>

#include "fapstream/protocol/framing.hpp"
#include "websocket_codec.hpp"

namespace fapstream::ws {
namespace {

Bytes bytes_of(std::string_view s) { return Bytes(s.begin(), s.end()); }

std::string hex(std::span<const std::uint8_t> b) {
  static constexpr char kHex[] = "0123456789abcdef";
  std::string s;
  for (const std::uint8_t c : b) s += kHex[c >> 4], s += kHex[c & 15];
  return s;
}

TEST(WebSocketCodec, Sha1MatchesFips180Vectors) {
  EXPECT_EQ(hex(sha1(bytes_of(""))), "da39a3ee5e6b4b0d3255bfef95601890afd80709");
  EXPECT_EQ(hex(sha1(bytes_of("abc"))), "a9993e364706816aba3e25717850c26c9cd0d89d");
  // 56 bytes: the padding spills into a second block.
  EXPECT_EQ(hex(sha1(bytes_of("abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"))),
            "84983e441c3bd26ebaae4aa1f95129e5e54670f1");
  EXPECT_EQ(hex(sha1(Bytes(1000000, 'a'))), "34aa973cd4c4daa4f61eeb2bdbad27316534016f");
}

TEST(WebSocketCodec, Base64MatchesRfc4648Vectors) {
  EXPECT_EQ(base64(bytes_of("")), "");
  EXPECT_EQ(base64(bytes_of("f")), "Zg==");
  EXPECT_EQ(base64(bytes_of("fo")), "Zm8=");
  EXPECT_EQ(base64(bytes_of("foo")), "Zm9v");
  EXPECT_EQ(base64(bytes_of("foobar")), "Zm9vYmFy");
}

TEST(WebSocketCodec, AcceptKeyOfRfc6455Example) {
  EXPECT_EQ(accept_key("dGhlIHNhbXBsZSBub25jZQ=="), "s3pPLMBiTxaQ9kYGzzhZRbK+xOo=");
}

const char* kUpgrade =
    "GET /ws?token=ab HTTP/1.1\r\nHost: 127.0.0.1:8080\r\nUpgrade: websocket\r\n"
    "Connection: keep-alive, Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n"
    "sec-websocket-version: 13\r\nOrigin: http://127.0.0.1:8080\r\n\r\nEXTRA";

TEST(WebSocketCodec, ParsesABrowserUpgradeRequest) {
  const Bytes in = bytes_of(kUpgrade);
  const HttpParse p = parse_request_head(in);
  ASSERT_EQ(p.status, HttpParse::Status::kOk);
  EXPECT_EQ(p.head_size, in.size() - 5);  // "EXTRA" is not part of the head
  EXPECT_EQ(p.request.method, "GET");
  EXPECT_EQ(p.request.path, "/ws");
  EXPECT_EQ(p.request.query, "token=ab");
  EXPECT_EQ(p.request.host, "127.0.0.1:8080");
  EXPECT_EQ(check_upgrade(p.request), "");
  EXPECT_EQ(upgrade_response(p.request),
            "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n"
            "Sec-WebSocket-Accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n\r\n");
}

TEST(WebSocketCodec, RequestHeadNeedsMoreUntilTheBlankLine) {
  const std::string full = kUpgrade;
  const std::size_t head = full.find("\r\n\r\n") + 4;
  for (std::size_t n = 0; n < head; ++n) {
    const HttpParse p = parse_request_head(bytes_of(full.substr(0, n)));
    ASSERT_EQ(p.status, HttpParse::Status::kNeedMore) << n;
  }
}

TEST(WebSocketCodec, RefusesMalformedRequests) {
  auto status = [](std::string_view s) {
    const HttpParse p = parse_request_head(bytes_of(s));
    return p.status == HttpParse::Status::kError ? p.http_status : 0;
  };
  EXPECT_EQ(status("GET / HTTP/1.1\r\nHost: x\r\n\r\n"), 0);
  EXPECT_EQ(status("GET  / HTTP/1.1\r\n\r\n"), 400);         // two spaces
  EXPECT_EQ(status("GET http://x/ HTTP/1.1\r\n\r\n"), 400);  // absolute form
  EXPECT_EQ(status("GET / HTTP/2.0\r\n\r\n"), 505);
  EXPECT_EQ(status("GET / FTP/1.1\r\n\r\n"), 400);
  EXPECT_EQ(status("GET / HTTP/1.1\r\nNoColon\r\n\r\n"), 400);
  EXPECT_EQ(status("GET / HTTP/1.1\r\n folded: x\r\n\r\n"), 400);
  EXPECT_EQ(status("G(T / HTTP/1.1\r\n\r\n"), 400);
  EXPECT_EQ(status("GET /a\x01 HTTP/1.1\r\n\r\n"), 400);
  // No blank line within the limit: 431, whatever follows.
  const std::string big = "GET / HTTP/1.1\r\nX: " + std::string(kMaxRequestHead, 'a');
  EXPECT_EQ(status(big), 431);
  // 1 byte short of the limit is still waiting for more.
  EXPECT_EQ(parse_request_head(bytes_of(big.substr(0, kMaxRequestHead - 1))).status,
            HttpParse::Status::kNeedMore);
}

TEST(WebSocketCodec, ChecksEveryUpgradeHeader) {
  HttpRequest ok = parse_request_head(bytes_of(kUpgrade)).request;
  ASSERT_EQ(check_upgrade(ok), "");
  HttpRequest r = ok;
  r.method = "POST";
  EXPECT_NE(check_upgrade(r), "");
  r = ok, r.upgrade = "h2c";
  EXPECT_NE(check_upgrade(r), "");
  r = ok, r.connection = "keep-alive";
  EXPECT_NE(check_upgrade(r), "");
  r = ok, r.ws_version = "8";
  EXPECT_NE(check_upgrade(r), "");
  r = ok, r.ws_key = "dGhlIHNhbXBsZSBub25jZQ";  // no padding
  EXPECT_NE(check_upgrade(r), "");
  r = ok, r.ws_key = "dGhlIHNhbXBsZSBub25jZR==";  // bits past the 16 bytes set
  EXPECT_NE(check_upgrade(r), "");
  r = ok, r.host = "";
  EXPECT_NE(check_upgrade(r), "");
}

TEST(WebSocketCodec, ResolvesPathsInsideTheRootOnly) {
  EXPECT_EQ(resolve_path("/"), "index.html");
  EXPECT_EQ(resolve_path("/index.html"), "index.html");
  EXPECT_EQ(resolve_path("/wasm/fapstream.wasm"), "wasm/fapstream.wasm");
  EXPECT_EQ(resolve_path("/a%20b.js"), "a b.js");
  EXPECT_EQ(resolve_path("/dir/"), "dir/index.html");
  for (const char* bad : {"", "x", "/..", "/../etc/passwd", "/a/../../b", "/%2e%2e/x", "/a//b",
                          "/.git/config", "/a\\b", "/a%00b", "/a%5c..", "/%zz", "/%4", "/a/./b"}) {
    EXPECT_EQ(resolve_path(bad), std::nullopt) << bad;
  }
  EXPECT_EQ(resolve_path("/" + std::string(1100, 'a')), std::nullopt);
}

TEST(WebSocketCodec, ContentTypes) {
  EXPECT_EQ(content_type_for("index.html"), "text/html; charset=utf-8");
  EXPECT_EQ(content_type_for("a/b.JS"), "text/javascript; charset=utf-8");
  EXPECT_EQ(content_type_for("three.module.js"), "text/javascript; charset=utf-8");
  EXPECT_EQ(content_type_for("fapstream.wasm"), "application/wasm");
  EXPECT_EQ(content_type_for("README"), "application/octet-stream");
}

TEST(WebSocketCodec, ResponsesAreComplete) {
  EXPECT_EQ(error_response(404),
            "HTTP/1.1 404 Not Found\r\nContent-Type: text/plain; charset=utf-8\r\n"
            "Content-Length: 14\r\nCache-Control: no-cache\r\nX-Content-Type-Options: nosniff\r\n"
            "Connection: close\r\n\r\n404 Not Found\n");
  const std::string head = error_response(405, true, "Allow: GET, HEAD\r\n");
  EXPECT_NE(head.find("Allow: GET, HEAD\r\n\r\n"), std::string::npos);
  EXPECT_EQ(head.find("405 Method Not Allowed\n", head.size() - 30), std::string::npos);
}

TEST(WebSocketCodec, ServerFramesMatchRfc6455Examples) {
  Bytes out;
  append_frame(out, Opcode::kText, bytes_of("Hello"));
  EXPECT_EQ(hex(out), "810548656c6c6f");
  out.clear();
  append_frame(out, Opcode::kPing, bytes_of("Hello"));
  EXPECT_EQ(hex(out), "890548656c6c6f");
  out.clear();
  append_frame(out, Opcode::kBinary, Bytes(256, 0));
  EXPECT_EQ(hex(std::span(out).first(4)), "827e0100");
  EXPECT_EQ(out.size(), 4u + 256u);
  out.clear();
  append_frame(out, Opcode::kBinary, Bytes(65536, 0));
  EXPECT_EQ(hex(std::span(out).first(10)), "827f0000000000010000");
  out.clear();
  append_client_frame(out, Opcode::kText, bytes_of("Hello"), {0x37, 0xfa, 0x21, 0x3d});
  EXPECT_EQ(hex(out), "818537fa213d7f9f4d5158");
  EXPECT_EQ(hex(close_payload(1000, "bye")), "03e8627965");
}

// Feeds `in` in pieces of `chunk` bytes; returns the reader's verdict.
struct Fed {
  bool ok = true;
  Bytes data;
  std::vector<ControlFrame> controls;
  std::uint16_t code = 0;
};
Fed feed(std::span<const std::uint8_t> in, std::size_t chunk = 1 << 20,
         std::uint64_t max_message = 1024) {
  FrameReader r(max_message);
  Fed f;
  for (std::size_t i = 0; i < in.size() && f.ok; i += chunk) {
    f.ok = r.feed(in.subspan(i, std::min(chunk, in.size() - i)), f.data, f.controls);
  }
  f.code = r.close_code();
  return f;
}

constexpr std::array<std::uint8_t, 4> kMask = {0x37, 0xfa, 0x21, 0x3d};

TEST(WebSocketCodec, ReadsMaskedBinaryAndControlFramesInAnyChunking) {
  Bytes in;
  append_client_frame(in, Opcode::kBinary, bytes_of("abc"), kMask, false);
  append_client_frame(in, Opcode::kPing, bytes_of("p1"), {1, 2, 3, 4});  // inside the message
  append_client_frame(in, Opcode::kContinuation, bytes_of("defg"), {9, 8, 7, 6});
  append_client_frame(in, Opcode::kBinary, Bytes(300, 'x'), kMask);  // 16-bit length
  append_client_frame(in, Opcode::kBinary, {}, kMask);               // empty message
  append_client_frame(in, Opcode::kPong, {}, kMask);
  append_client_frame(in, Opcode::kClose, close_payload(1001, "gone"), kMask);
  append_client_frame(in, Opcode::kBinary, bytes_of("ignored"), kMask);
  for (std::size_t chunk : {1, 2, 3, 7, 13, 1000}) {
    const Fed f = feed(in, chunk);
    ASSERT_TRUE(f.ok) << chunk;
    EXPECT_EQ(std::string(f.data.begin(), f.data.begin() + 7), "abcdefg");
    EXPECT_EQ(f.data.size(), 7u + 300u);
    ASSERT_EQ(f.controls.size(), 3u);
    EXPECT_EQ(f.controls[0].op, Opcode::kPing);
    EXPECT_EQ(f.controls[0].payload, bytes_of("p1"));
    EXPECT_EQ(f.controls[1].op, Opcode::kPong);
    EXPECT_EQ(f.controls[2].op, Opcode::kClose);
    EXPECT_EQ(f.controls[2].close_code, 1001);
  }
}

TEST(WebSocketCodec, ReaderRefusalsCarryTheirCloseCodes) {
  auto code_of = [](const Bytes& in) {
    const Fed f = feed(in);
    return f.ok ? std::uint16_t{0} : f.code;
  };
  Bytes b;
  // Unmasked client frame.
  append_frame(b, Opcode::kBinary, bytes_of("abc"));
  EXPECT_EQ(code_of(b), kCloseProtocolError);
  b.clear();
  append_client_frame(b, Opcode::kText, bytes_of("hi"), kMask);
  EXPECT_EQ(code_of(b), kCloseUnsupportedData);
  b.clear();
  append_client_frame(b, Opcode::kContinuation, bytes_of("hi"), kMask);
  EXPECT_EQ(code_of(b), kCloseProtocolError);
  b.clear();
  append_client_frame(b, Opcode::kBinary, bytes_of("a"), kMask, false);
  append_client_frame(b, Opcode::kBinary, bytes_of("b"), kMask);
  EXPECT_EQ(code_of(b), kCloseProtocolError);
  b.clear();
  append_client_frame(b, Opcode::kPing, Bytes(126, 0), kMask);
  EXPECT_EQ(code_of(b), kCloseProtocolError);
  b.clear();
  append_client_frame(b, Opcode::kPing, {}, kMask, false);
  EXPECT_EQ(code_of(b), kCloseProtocolError);
  b.clear();
  append_client_frame(b, Opcode::kClose, Bytes{3}, kMask);  // 1-byte close payload
  EXPECT_EQ(code_of(b), kCloseProtocolError);
  b.clear();
  append_client_frame(b, Opcode::kClose, close_payload(1005), kMask);  // reserved code
  EXPECT_EQ(code_of(b), kCloseProtocolError);
  b.clear();
  append_client_frame(b, Opcode::kClose, Bytes{0x03, 0xe8, 0xff}, kMask);  // bad UTF-8
  EXPECT_EQ(code_of(b), kCloseInvalidPayload);
  EXPECT_EQ(code_of(Bytes{0xC2, 0x80, 0, 0, 0, 0}), kCloseProtocolError);  // RSV1
  EXPECT_EQ(code_of(Bytes{0x83, 0x80, 0, 0, 0, 0}), kCloseProtocolError);  // opcode 3
  // Non-minimal lengths.
  EXPECT_EQ(code_of(Bytes{0x82, 0xFE, 0x00, 0x10, 0, 0, 0, 0}), kCloseProtocolError);
  EXPECT_EQ(code_of(Bytes{0x82, 0xFF, 0, 0, 0, 0, 0, 0, 0x01, 0x00, 0, 0, 0, 0}),
            kCloseProtocolError);
  // 2^63: the top bit.
  EXPECT_EQ(code_of(Bytes{0x82, 0xFF, 0x80, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0}), kCloseProtocolError);
}

TEST(WebSocketCodec, TwoGibLengthIsRefusedBeforeAnyPayload) {
  // 2 GiB stated, no payload sent: refused at the header with 1009, nothing buffered.
  const Bytes in = {0x82, 0xFF, 0, 0, 0, 0, 0x80, 0, 0, 0, 1, 2, 3, 4};
  const Fed f = feed(in, 1, 4096);
  EXPECT_FALSE(f.ok);
  EXPECT_EQ(f.code, kCloseTooBig);
  EXPECT_TRUE(f.data.empty());
}

TEST(WebSocketCodec, FragmentsCountTowardsTheMessageLimit) {
  Bytes in;
  append_client_frame(in, Opcode::kBinary, Bytes(600, 1), kMask, false);
  append_client_frame(in, Opcode::kContinuation, Bytes(424, 1), kMask, false);  // 1024: fine
  append_client_frame(in, Opcode::kContinuation, Bytes(1, 1), kMask);           // 1025
  const Fed f = feed(in, 1 << 20, 1024);
  EXPECT_FALSE(f.ok);
  EXPECT_EQ(f.code, kCloseTooBig);
  EXPECT_EQ(f.data.size(), 1024u);
  // A new message starts from zero.
  Bytes two;
  append_client_frame(two, Opcode::kBinary, Bytes(1024, 1), kMask);
  append_client_frame(two, Opcode::kBinary, Bytes(1024, 1), kMask);
  EXPECT_TRUE(feed(two, 5, 1024).ok);
}

TEST(WebSocketCodec, InMessageTellsAnAbruptEnd) {
  Bytes in;
  append_client_frame(in, Opcode::kBinary, bytes_of("abcdef"), kMask);
  FrameReader r(1024);
  Bytes data;
  std::vector<ControlFrame> controls;
  ASSERT_TRUE(r.feed(std::span(in).first(8), data, controls));
  EXPECT_TRUE(r.in_message());
  ASSERT_TRUE(r.feed(std::span(in).subspan(8), data, controls));
  EXPECT_FALSE(r.in_message());
  EXPECT_EQ(data, bytes_of("abcdef"));
}

TEST(WebSocketCodec, SplitsFramedFapstreamMessagesOnePerBinaryMessage) {
  Bytes framed;
  append_frame(framed, MsgType::kEndOfStream, Bytes{1, 0, 0, 0});
  append_frame(framed, MsgType::kError, Bytes(300, 'e'));
  Bytes out;
  ASSERT_TRUE(append_fapstream_messages(out, framed));
  // [82 0d | 13 bytes] [82 7e 01 35 | 309 bytes]
  ASSERT_EQ(out.size(), 2 + 13 + 4 + 309u);
  EXPECT_EQ(out[0], 0x82);
  EXPECT_EQ(out[1], 13);
  EXPECT_EQ(hex(std::span(out).subspan(15, 4)), "827e0135");
  EXPECT_TRUE(std::equal(out.begin() + 2, out.begin() + 15, framed.begin()));
  Bytes none;
  EXPECT_FALSE(append_fapstream_messages(none, std::span(framed).first(framed.size() - 1)));
  EXPECT_FALSE(append_fapstream_messages(none, std::span(framed).first(5)));
  EXPECT_TRUE(none.empty());
}

}  // namespace
}  // namespace fapstream::ws
