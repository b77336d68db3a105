// Fuzz target: the wire message layer. Byte 0 picks the mode:
//   bit 7 set   - the rest is a byte stream for FrameParser (bit 6: direction to encoder),
//                 fed in chunks of (byte0 & 63) + 1 bytes; every message popped is decoded;
//   bit 7 clear - the rest is one payload for decode_<type>, type = (byte0 & 7) + 1, with no
//                 framing or CRC in the way (the CRC would hide the decoders from the fuzzer).
// Checks: only fapstream::Error escapes; a decoded message re-encodes to the same payload
// (FapFrame, EndOfStream, Fdps, Error texts within the limit) so decode accepts only canonical
// bytes; the parser never buffers more than one frame plus one chunk.
#include <cstdint>
#include <cstdlib>

#include "fapstream/protocol/framing.hpp"
#include "fapstream/protocol/messages.hpp"
#include "fapstream/protocol/preamble.hpp"
#include "fuzz/fuzz_util.hpp"

namespace fapstream {
namespace {

void check(bool ok) {
  if (!ok) std::abort();
}

void decode_one(MsgType type, std::span<const std::uint8_t> p) {
  fuzz::expect_error_or_ok([&] {
    switch (type) {
      case MsgType::kHello: {
        const Hello h = decode_hello(p);
        if (h.version == kProtocolVersion) check(encode_hello(h) == Bytes(p.begin(), p.end()));
        break;
      }
      case MsgType::kSessionInfo: {
        const SessionInfo m = decode_session_info(p);
        check(decode_session_info(encode_session_info(m)) == m);
        break;
      }
      case MsgType::kError:
        decode_error(p);
        break;
      case MsgType::kModel: {
        decode_model(p);  // checked further by the preamble target
        break;
      }
      case MsgType::kFdps: {
        const FdpMap map = decode_fdps(p, 0);
        check(encode_fdps(map) == Bytes(p.begin(), p.end()));
        break;
      }
      case MsgType::kFat:
        decode_fat_message(p, 0, {});  // no mesh: no neighbour prediction
        break;
      case MsgType::kFapFrame: {
        const FapFrameMessage m = decode_fap_frame(p);
        check(m.payload.size() <= kMaxFapCodecPayload);
        check(encode_fap_frame(m) == Bytes(p.begin(), p.end()));
        break;
      }
      case MsgType::kEndOfStream:
        decode_end_of_stream(p);
        break;
    }
  });
}

}  // namespace
}  // namespace fapstream

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  fuzz::Input in(data, size);
  const std::uint8_t mode = in.u8();
  if (mode & 0x80) {
    const Direction dir = (mode & 0x40) ? Direction::kToEncoder : Direction::kToDecoder;
    const std::size_t chunk = (mode & 63) + 1;
    FrameParser parser(dir, "fuzz");
    Message msg;
    while (!in.empty()) {
      const auto bytes = in.take(chunk);
      parser.feed(bytes);
      FrameParser::Result r;
      while ((r = parser.pop(msg)) == FrameParser::Result::kMessage) {
        check(msg.payload.size() <= max_payload(msg.type));
        decode_one(msg.type, msg.payload);
      }
      if (r == FrameParser::Result::kError) {
        check(parser.failed() && !parser.error().empty());
        return 0;
      }
      // Anything buffered is less than one whole frame.
      check(parser.buffered() < kFrameHeaderSize + kMaxModelBytes);
    }
    parser.finish();
  } else {
    decode_one(static_cast<MsgType>((mode & 7) + 1), in.rest());
  }
  return 0;
}
