// Framing of messages on a byte stream: [u8 type][u32 length][u32 CRC-32 of payload][payload].
#pragma once
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fapstream/protocol/wire.hpp"

namespace fapstream {

// One complete, CRC-checked message.
struct Message {
  MsgType type = MsgType::kHello;
  std::vector<std::uint8_t> payload;
};

// Header + payload in one contiguous buffer, so the transport writes a frame in one call.
// Throws Error when payload.size() > max_payload(type).
std::vector<std::uint8_t> frame_message(MsgType type, std::span<const std::uint8_t> payload);
// Same, appended to `out` (to batch several frames into one write).
void append_frame(std::vector<std::uint8_t>& out, MsgType type,
                  std::span<const std::uint8_t> payload);

// Incremental parser: feed() any chunking of the stream, then pop() until kNeedMore.
// The header is validated as soon as its 9 bytes are in: unknown type, a type not allowed in
// this direction, or a length above max_payload(type) is an error before the payload is
// buffered. Buffered bytes are bounded by one frame plus the last fed chunk.
// After an error the parser stays failed (every pop() returns kError with the same reason).
class FrameParser {
 public:
  enum class Result { kMessage, kNeedMore, kError };

  explicit FrameParser(Direction dir, std::string source = "stream");
  void feed(std::span<const std::uint8_t> bytes);
  // kMessage: `out` holds the next message. kNeedMore: wait for more bytes.
  Result pop(Message& out);
  // Call at end of input: returns false (and sets error()) when a partial frame is buffered.
  bool finish();
  bool failed() const { return failed_; }
  // "<source>: offset N: <reason>", N = stream offset of the bad frame's header or byte.
  const std::string& error() const { return error_; }
  // Bytes fed so far, and bytes of complete messages popped so far (frame headers included).
  std::uint64_t bytes_fed() const { return fed_; }
  std::uint64_t bytes_consumed() const { return consumed_; }
  // Partial frame bytes held.
  std::size_t buffered() const { return buf_.size() - pos_; }

 private:
  Result fail(std::uint64_t offset, std::string_view reason);
  Direction dir_;
  std::string source_;
  std::vector<std::uint8_t> buf_;
  std::size_t pos_ = 0;  // start of the unparsed part of buf_
  std::uint64_t fed_ = 0;
  std::uint64_t consumed_ = 0;  // stream offset of buf_[pos_]
  bool failed_ = false;
  std::string error_;
};

}  // namespace fapstream
