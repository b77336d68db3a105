// The socket-free half of `encoder --http`: the HTTP/1.1 request head parser, static-file path
// resolution, the RFC 6455 opening handshake (SHA-1 + base64 for Sec-WebSocket-Accept) and
// WebSocket framing (server side: client frames must be masked, server frames are not). The
// Asio adapter (websocket.cpp) only moves bytes between sockets and these functions; they
// are unit-tested (tests/websocket) and fuzzed (tests/fuzz/websocket.cpp).
//
// Every function takes untrusted bytes: nothing here throws on bad input or allocates more
// than the stated bounds (kMaxRequestHead, the FrameReader's message limit, 125-byte control
// payloads).
#pragma once
#include <array>
#include <cstddef>
#include <cstdint>
#include <optional>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fapstream::ws {

using Bytes = std::vector<std::uint8_t>;

// ---- Primitives ----

// SHA-1 (FIPS 180-4) of `data`: the 20-byte digest.
std::array<std::uint8_t, 20> sha1(std::span<const std::uint8_t> data);
// Standard base64 (RFC 4648 section 4, with '=' padding).
std::string base64(std::span<const std::uint8_t> data);
// Sec-WebSocket-Accept for a Sec-WebSocket-Key: base64(sha1(key + RFC 6455 GUID)).
std::string accept_key(std::string_view client_key);

// ---- HTTP request head ----

// Largest request head (request line + headers + blank line) we read, in bytes. A browser's
// upgrade request is ~500 bytes; anything longer is answered 431 and closed.
inline constexpr std::size_t kMaxRequestHead = 8192;

struct HttpRequest {
  std::string method;  // "GET", "HEAD", ...
  std::string path;    // the target up to '?', still percent-encoded ("/ws", "/index.html")
  std::string query;   // after '?', without it ("" when none)
  // The headers the server looks at (names case-insensitive; repeated ones joined by ", ").
  std::string host, upgrade, connection, ws_key, ws_version;
};

// Result of parsing a request head.
struct HttpParse {
  enum class Status { kNeedMore, kOk, kError } status = Status::kNeedMore;
  int http_status = 0;        // kError: the status to answer (400, 431, 505)
  std::size_t head_size = 0;  // kOk: bytes of the head, blank line included
  HttpRequest request;        // kOk
};
// Parses the request head at the start of `bytes` (which may hold more, or not all of it).
// kNeedMore while no "\r\n\r\n" is in the first kMaxRequestHead bytes; kError (431) once
// kMaxRequestHead bytes hold none; kError (400) for a malformed request line or header,
// (505) for a version other than HTTP/1.1 or 1.0. Bare "\n" line ends are rejected.
HttpParse parse_request_head(std::span<const std::uint8_t> bytes);

// Whether `req` is a valid RFC 6455 upgrade (GET, HTTP/1.1 semantics, Upgrade: websocket,
// Connection containing the token "upgrade", a Sec-WebSocket-Key that is base64 of 16 bytes,
// Sec-WebSocket-Version 13). Returns "" when it is, else the reason for the 400 answer.
std::string check_upgrade(const HttpRequest& req);

// The "101 Switching Protocols" response for a checked upgrade request.
std::string upgrade_response(const HttpRequest& req);
// A complete response head: status line, Content-Type (when not empty), Content-Length,
// Connection: close, the extra header lines given (each "Name: value\r\n"), blank line.
std::string response_head(int status, std::string_view content_type, std::uint64_t content_length,
                          std::string_view extra = {});
// A short error response (head + text body "<status> <reason>\n"); `head_only` for HEAD.
std::string error_response(int status, bool head_only = false, std::string_view extra = {});
// "Not Found" for 404 etc.; "Error" for codes it does not know.
std::string_view reason_phrase(int status);

// Maps a request path to a file below the web root: percent-decodes it, answers "/" and
// paths ending in "/" with "index.html", and returns the relative path ("index.html",
// "wasm/fapstream.wasm"). nullopt for anything that could leave the root or is not a plain
// name: "..", ".", empty segments, NUL, backslash, a bad %-escape, a segment starting with
// '.', a path longer than 1024 bytes.
std::optional<std::string> resolve_path(std::string_view path);
// Content-Type for a file name by its extension (html, js, mjs, wasm, json, css, png, ...;
// application/octet-stream otherwise).
std::string_view content_type_for(std::string_view name);

// ---- Frames ----

enum class Opcode : std::uint8_t {
  kContinuation = 0x0,
  kText = 0x1,
  kBinary = 0x2,
  kClose = 0x8,
  kPing = 0x9,
  kPong = 0xA,
};

// Close status codes (RFC 6455 section 7.4.1).
inline constexpr std::uint16_t kCloseNormal = 1000;
inline constexpr std::uint16_t kCloseGoingAway = 1001;
inline constexpr std::uint16_t kCloseProtocolError = 1002;
inline constexpr std::uint16_t kCloseUnsupportedData = 1003;
inline constexpr std::uint16_t kCloseNoStatus = 1005;  // never sent: "no code in the frame"
inline constexpr std::uint16_t kCloseInvalidPayload = 1007;
inline constexpr std::uint16_t kClosePolicy = 1008;
inline constexpr std::uint16_t kCloseTooBig = 1009;
inline constexpr std::uint16_t kCloseInternal = 1011;

// Largest control-frame payload (RFC 6455 section 5.5).
inline constexpr std::size_t kMaxControlPayload = 125;

// Appends one unmasked server frame (FIN set unless `fin` is false) to `out`.
void append_frame(Bytes& out, Opcode op, std::span<const std::uint8_t> payload, bool fin = true);
// Appends a masked client frame (for tests and the fuzzer's round trip) with `mask_key`.
void append_client_frame(Bytes& out, Opcode op, std::span<const std::uint8_t> payload,
                         std::array<std::uint8_t, 4> mask_key, bool fin = true);
// A close frame's payload: u16 code big-endian + reason (cut to 123 bytes).
Bytes close_payload(std::uint16_t code, std::string_view reason = {});

// Appends framed fapstream messages (protocol/framing.hpp: [u8 type][u32 len][u32 crc]
// [payload]) to `out` as one binary WebSocket message each. Returns false (and appends
// nothing) when `framed` does not split exactly into whole fapstream frames.
bool append_fapstream_messages(Bytes& out, std::span<const std::uint8_t> framed);

// A control frame a FrameReader completed.
struct ControlFrame {
  Opcode op = Opcode::kPing;  // kPing, kPong or kClose
  Bytes payload;              // <= kMaxControlPayload bytes, unmasked
  // kClose: the peer's code (kCloseNoStatus when the payload is empty).
  std::uint16_t close_code = kCloseNoStatus;
};

// Incremental reader of client frames. Binary message payloads are unmasked and passed
// through as they arrive (never buffered whole), so memory is bounded by 14 header bytes
// plus one control payload whatever the lengths say; `max_message_bytes` bounds the sum of a
// (possibly fragmented) binary message's frames. Any violation is final and carries the close
// code to send: unmasked frame, reserved bits, unknown opcode, a control frame that is
// fragmented or longer than 125 bytes, a continuation with no message open or a new message
// while one is open, a non-minimal or >= 2^63 length, a bad close payload (1002); a text
// message (1003: this endpoint carries binary messages only); a message above the limit
// (1009). Bytes after a close frame are ignored.
class FrameReader {
 public:
  explicit FrameReader(std::uint64_t max_message_bytes);

  // Consumes all of `in`: appends binary payload bytes to `data` and completed control frames
  // to `controls`. Returns false on a violation (then and forever: close_code(), error()).
  bool feed(std::span<const std::uint8_t> in, Bytes& data, std::vector<ControlFrame>& controls);

  bool failed() const { return close_code_ != 0; }
  std::uint16_t close_code() const { return close_code_; }
  const std::string& error() const { return error_; }
  // A close frame was read (everything after it is ignored).
  bool closed() const { return closed_; }
  // True when a frame or a fragmented message is incomplete (the peer's EOF now is abrupt).
  bool in_message() const;

 private:
  bool fail(std::uint16_t code, std::string why);
  std::uint64_t max_message_;
  std::array<std::uint8_t, 14> head_{};
  std::size_t head_have_ = 0;
  bool in_frame_ = false;  // header parsed, payload in progress
  Opcode op_ = Opcode::kBinary;
  bool fin_ = false;
  std::array<std::uint8_t, 4> mask_{};
  std::uint64_t left_ = 0;      // payload bytes left in the frame
  std::uint64_t mask_pos_ = 0;  // payload bytes of this frame already unmasked
  bool fragmented_ = false;     // a binary message has started and not ended
  std::uint64_t message_bytes_ = 0;
  Bytes control_;
  bool closed_ = false;
  std::uint16_t close_code_ = 0;
  std::string error_;
};

}  // namespace fapstream::ws
