// Fuzz target: a whole decoder-side session (StreamClient) fed arbitrary bytes.
// Byte 0: bit 0 = Hello mode (higher when set); bit 1 = raw (the rest is the byte stream as
// is); otherwise the rest is records [u8 type][u16 length][payload] that this harness frames
// with a correct CRC, so the fuzzer reaches the session logic behind the framing. Bytes are
// fed in chunks of (byte0 >> 2) + 1, then finish().
// Checks: only the documented outcomes (no crash, no exception); frames pop in order with
// the session mask; a failed client stays failed; finish() true only in state kEnded.
#include <cstdint>
#include <cstdlib>

#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/session.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  fuzz::Input in(data, size);
  const std::uint8_t mode = in.u8();
  Hello hello;
  hello.mode = (mode & 1) ? ClientMode::kHigher : ClientMode::kLower;
  StreamClient client(hello, "fuzz");
  Bytes stream;
  if (mode & 2) {
    const auto rest = in.rest();
    stream.assign(rest.begin(), rest.end());
  } else {
    while (!in.empty()) {
      const std::uint8_t type = in.u8();
      const auto payload = in.take(in.u16());
      // Types outside 1..8 are written raw so the parser's refusal is reached too.
      stream.push_back(type);
      const std::uint32_t len = static_cast<std::uint32_t>(payload.size());
      const Bytes framed = is_known_msg_type(type) && len <= max_payload(static_cast<MsgType>(type))
                               ? frame_message(static_cast<MsgType>(type), payload)
                               : Bytes{};
      if (!framed.empty()) {
        stream.pop_back();
        stream.insert(stream.end(), framed.begin(), framed.end());
      }
    }
  }
  const std::size_t chunk = (mode >> 2) + 1;
  bool alive = true;
  std::int64_t last = -1;
  DecodedFrame f;
  for (std::size_t at = 0; at < stream.size(); at += chunk) {
    const std::size_t n = std::min(chunk, stream.size() - at);
    const bool ok = client.feed(std::span<const std::uint8_t>(stream).subspan(at, n));
    if (!alive && ok) std::abort();  // failed stays failed
    alive = ok;
    if (ok != !client.failed()) std::abort();
    while (client.pop_frame(f)) {
      if (static_cast<std::int64_t>(f.index) <= last) std::abort();
      last = f.index;
      if (!client.session_info() || f.frame.mask != client.session_info()->codec.mask) std::abort();
    }
    if (!ok && client.error().empty()) std::abort();
  }
  const bool complete = client.finish();
  if (complete && !client.ended()) std::abort();
  if (!complete && client.error().empty()) std::abort();
  return 0;
}
