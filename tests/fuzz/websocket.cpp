// Fuzz target: the socket-free WebSocket codec of `encoder --http` (websocket_codec.hpp).
// Byte 0 picks the mode:
//   bit 7 set   - the rest is an HTTP request head for parse_request_head; a parsed request is
//                 checked as an upgrade, answered, and its path resolved;
//   bit 7 clear - the rest is a client byte stream for FrameReader (message limit 274 bytes,
//                 the largest client message: a framed Hello), fed in chunks of
//                 (byte0 & 63) + 1 bytes.
// Checks: nothing throws or crashes; the reader never yields more payload bytes than it was
// fed, control payloads stay <= 125 bytes, a failure carries a close code a server may send;
// a resolved path never contains a "." segment or a backslash; the data read re-framed as one
// masked message is read back unchanged.
#include <cstdint>
#include <cstdlib>
#include <string>

#include "fuzz/fuzz_util.hpp"
#include "websocket_codec.hpp"

namespace {

void check(bool ok) {
  if (!ok) std::abort();
}

constexpr std::uint64_t kLimit = 274;

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  using namespace fapstream::ws;
  fuzz::Input in(data, size);
  const std::uint8_t mode = in.u8();
  if (mode & 0x80) {
    const auto bytes = in.rest();
    const HttpParse p = parse_request_head(bytes);
    if (p.status == HttpParse::Status::kOk) {
      check(p.head_size <= bytes.size() && p.head_size <= kMaxRequestHead);
      if (check_upgrade(p.request).empty()) check(!upgrade_response(p.request).empty());
      if (const auto path = resolve_path(p.request.path)) {
        check(path->find('\\') == std::string::npos && path->find('\0') == std::string::npos);
        check(("/" + *path + "/").find("/.") == std::string::npos);
        content_type_for(*path);
      }
    } else if (p.status == HttpParse::Status::kError) {
      check(p.http_status >= 400 && p.http_status < 600);
      check(!error_response(p.http_status).empty());
    }
    return 0;
  }
  const std::size_t chunk = (mode & 63) + 1;
  FrameReader reader(kLimit);
  Bytes out;
  std::vector<ControlFrame> controls;
  std::size_t fed = 0;
  bool ok = true;
  while (!in.empty() && ok) {
    const auto bytes = in.take(chunk);
    fed += bytes.size();
    ok = reader.feed(bytes, out, controls);
    check(out.size() <= fed);
  }
  for (const ControlFrame& c : controls) check(c.payload.size() <= kMaxControlPayload);
  if (!ok) {
    const std::uint16_t c = reader.close_code();
    check(c == kCloseProtocolError || c == kCloseUnsupportedData || c == kCloseInvalidPayload ||
          c == kCloseTooBig);
    return 0;
  }
  if (out.size() <= kLimit) {
    Bytes again;
    append_client_frame(again, Opcode::kBinary, out, {1, 2, 3, 4});
    FrameReader r2(kLimit);
    Bytes out2;
    std::vector<ControlFrame> c2;
    check(r2.feed(again, out2, c2) && out2 == out && c2.empty());
  }
  return 0;
}
