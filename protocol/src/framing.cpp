#include "fapstream/protocol/framing.hpp"

#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/byte_io.hpp"
#include "fapstream/protocol/crc32.hpp"

namespace fapstream {

void append_frame(std::vector<std::uint8_t>& out, MsgType type,
                  std::span<const std::uint8_t> payload) {
  if (payload.size() > max_payload(type)) {
    throw Error(std::string(msg_type_name(type)) + ": payload of " +
                std::to_string(payload.size()) + " bytes exceeds the limit of " +
                std::to_string(max_payload(type)));
  }
  out.reserve(out.size() + kFrameHeaderSize + payload.size());
  ByteWriter w(out);
  w.u8(static_cast<std::uint8_t>(type));
  w.u32(static_cast<std::uint32_t>(payload.size()));
  w.u32(crc32_of(payload));
  w.bytes(payload);
}

std::vector<std::uint8_t> frame_message(MsgType type, std::span<const std::uint8_t> payload) {
  std::vector<std::uint8_t> out;
  append_frame(out, type, payload);
  return out;
}

FrameParser::FrameParser(Direction dir, std::string source)
    : dir_(dir), source_(std::move(source)) {}

void FrameParser::feed(std::span<const std::uint8_t> bytes) {
  fed_ += bytes.size();
  if (failed_) return;  // nothing after an error is looked at
  // Compact before appending so the buffer never holds much more than one frame + one chunk.
  if (pos_ > 0 && (pos_ == buf_.size() || pos_ >= buf_.size() / 2)) {
    buf_.erase(buf_.begin(), buf_.begin() + static_cast<std::ptrdiff_t>(pos_));
    pos_ = 0;
  }
  buf_.insert(buf_.end(), bytes.begin(), bytes.end());
}

FrameParser::Result FrameParser::fail(std::uint64_t offset, std::string_view reason) {
  failed_ = true;
  error_ = source_ + ": offset " + std::to_string(offset) + ": " + std::string(reason);
  buf_.clear();
  buf_.shrink_to_fit();
  pos_ = 0;
  return Result::kError;
}

FrameParser::Result FrameParser::pop(Message& out) {
  if (failed_) return Result::kError;
  const std::size_t avail = buf_.size() - pos_;
  if (avail == 0) return Result::kNeedMore;
  const std::uint8_t t = buf_[pos_];
  // Check the type as soon as its byte is in, the length as soon as its 4 bytes are in.
  if (!is_known_msg_type(t)) {
    return fail(consumed_, "unknown message type " + std::to_string(t));
  }
  const auto type = static_cast<MsgType>(t);
  if (!allowed_direction(type, dir_)) {
    return fail(consumed_, std::string(msg_type_name(type)) + " is not allowed from this peer");
  }
  if (avail < 5) return Result::kNeedMore;
  ByteReader r(std::span<const std::uint8_t>(buf_).subspan(pos_ + 1, 8 < avail - 1 ? 8 : avail - 1),
               source_, consumed_ + 1);
  const std::uint32_t len = r.u32();
  if (len > max_payload(type)) {
    return fail(consumed_ + 1, std::string(msg_type_name(type)) + " payload length " +
                                   std::to_string(len) + " exceeds the limit of " +
                                   std::to_string(max_payload(type)));
  }
  if (avail < kFrameHeaderSize + len) return Result::kNeedMore;
  const std::uint32_t crc = r.u32();
  auto payload = std::span<const std::uint8_t>(buf_).subspan(pos_ + kFrameHeaderSize, len);
  const std::uint32_t actual = crc32_of(payload);
  if (crc != actual) {
    return fail(consumed_, std::string(msg_type_name(type)) + " CRC mismatch (stated " +
                               std::to_string(crc) + ", computed " + std::to_string(actual) + ")");
  }
  out.type = type;
  out.payload.assign(payload.begin(), payload.end());
  pos_ += kFrameHeaderSize + len;
  consumed_ += kFrameHeaderSize + len;
  return Result::kMessage;
}

bool FrameParser::finish() {
  if (failed_) return false;
  if (buffered() != 0) {
    fail(consumed_, "stream ended inside a frame (" + std::to_string(buffered()) +
                        " bytes of an incomplete frame)");
    return false;
  }
  return true;
}

}  // namespace fapstream
