#include "fapstream/protocol/byte_io.hpp"

#include <bit>
#include <cstring>
#include <string>

#include "fapstream/common/error.hpp"

namespace fapstream {

void ByteWriter::u16(std::uint16_t v) {
  out_.push_back(static_cast<std::uint8_t>(v));
  out_.push_back(static_cast<std::uint8_t>(v >> 8));
}
void ByteWriter::u32(std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out_.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void ByteWriter::u64(std::uint64_t v) {
  for (int i = 0; i < 8; ++i) out_.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void ByteWriter::f32(float v) { u32(std::bit_cast<std::uint32_t>(v)); }
void ByteWriter::f64(double v) { u64(std::bit_cast<std::uint64_t>(v)); }
void ByteWriter::bytes(std::span<const std::uint8_t> b) {
  out_.insert(out_.end(), b.begin(), b.end());
}
void ByteWriter::str16(std::string_view text, std::size_t max_len) {
  if (text.size() > max_len || text.size() > 0xFFFF) {
    throw Error("string of " + std::to_string(text.size()) + " bytes exceeds the limit of " +
                std::to_string(max_len));
  }
  u16(static_cast<std::uint16_t>(text.size()));
  out_.insert(out_.end(), text.begin(), text.end());
}
void ByteWriter::patch_u32(std::size_t pos, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out_.at(pos + i) = static_cast<std::uint8_t>(v >> (8 * i));
}

void ByteReader::fail(std::string_view reason) const { fail_at_offset(source_, offset(), reason); }

void ByteReader::require(std::size_t n, std::string_view what) const {
  if (n > remaining()) {
    fail("truncated: " + std::string(what) + " needs " + std::to_string(n) + " bytes, " +
         std::to_string(remaining()) + " left");
  }
}

std::uint8_t ByteReader::u8() {
  require(1, "u8");
  return data_[pos_++];
}
std::uint16_t ByteReader::u16() {
  require(2, "u16");
  std::uint16_t v = static_cast<std::uint16_t>(data_[pos_] | (data_[pos_ + 1] << 8));
  pos_ += 2;
  return v;
}
std::uint32_t ByteReader::u32() {
  require(4, "u32");
  std::uint32_t v = 0;
  for (int i = 0; i < 4; ++i) v |= static_cast<std::uint32_t>(data_[pos_ + i]) << (8 * i);
  pos_ += 4;
  return v;
}
std::uint64_t ByteReader::u64() {
  require(8, "u64");
  std::uint64_t v = 0;
  for (int i = 0; i < 8; ++i) v |= static_cast<std::uint64_t>(data_[pos_ + i]) << (8 * i);
  pos_ += 8;
  return v;
}
float ByteReader::f32() { return std::bit_cast<float>(u32()); }
double ByteReader::f64() { return std::bit_cast<double>(u64()); }

std::span<const std::uint8_t> ByteReader::bytes(std::size_t n) {
  require(n, "byte string");
  auto s = data_.subspan(pos_, n);
  pos_ += n;
  return s;
}

std::string ByteReader::str16(std::size_t max_len, std::string_view what) {
  const std::size_t at = pos_;
  const std::uint16_t n = u16();
  if (n > max_len) {
    pos_ = at;
    fail(std::string(what) + " length " + std::to_string(n) + " exceeds the limit of " +
         std::to_string(max_len));
  }
  auto b = bytes(n);
  return std::string(b.begin(), b.end());
}

void ByteReader::need(std::size_t n, std::size_t elem_size, std::string_view what) const {
  // Division instead of n * elem_size so a huge count cannot overflow.
  if (elem_size != 0 && n > remaining() / elem_size) {
    fail(std::string(what) + " count " + std::to_string(n) + " needs " +
         std::to_string(static_cast<unsigned long long>(n) * elem_size) + " bytes, " +
         std::to_string(remaining()) + " left");
  }
}

std::uint32_t ByteReader::count32(std::size_t elem_size, std::uint32_t max_count,
                                  std::string_view what) {
  const std::size_t at = pos_;
  const std::uint32_t n = u32();
  if (n > max_count) {
    pos_ = at;
    fail(std::string(what) + " count " + std::to_string(n) + " exceeds the limit of " +
         std::to_string(max_count));
  }
  need(n, elem_size, what);
  return n;
}

void ByteReader::expect_end() const {
  if (remaining() != 0) fail(std::to_string(remaining()) + " trailing bytes");
}

}  // namespace fapstream
