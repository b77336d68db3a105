// Bounds-checked little-endian byte writer and reader for wire payloads.
#pragma once
#include <cstddef>
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

namespace fapstream {

// Appends little-endian values to a byte vector it does not own. Never fails (except
// std::bad_alloc); string/bytes helpers throw Error when a length does not fit its prefix.
class ByteWriter {
 public:
  explicit ByteWriter(std::vector<std::uint8_t>& out) : out_(out) {}
  void u8(std::uint8_t v) { out_.push_back(v); }
  void u16(std::uint16_t v);
  void u32(std::uint32_t v);
  void u64(std::uint64_t v);
  void i32(std::int32_t v) { u32(static_cast<std::uint32_t>(v)); }
  void f32(float v);  // IEEE-754 bits, little-endian
  void f64(double v);
  void bytes(std::span<const std::uint8_t> b);
  // u16 length + bytes; throws Error when text.size() > max_len (max_len <= 65535).
  void str16(std::string_view text, std::size_t max_len);
  std::size_t size() const { return out_.size(); }
  // Overwrites a u32 written earlier at byte `pos` (for back-patched lengths).
  void patch_u32(std::size_t pos, std::uint32_t v);

 private:
  std::vector<std::uint8_t>& out_;
};

// Reads little-endian values from a span it does not own. Every read checks the bytes left and
// throws Error("<source>: offset N: <reason>") (N = absolute offset: base_offset + position)
// when the input is too short or a value is out of range.
class ByteReader {
 public:
  ByteReader(std::span<const std::uint8_t> data, std::string_view source,
             std::size_t base_offset = 0)
      : data_(data), source_(source), base_(base_offset) {}
  std::uint8_t u8();
  std::uint16_t u16();
  std::uint32_t u32();
  std::uint64_t u64();
  std::int32_t i32() { return static_cast<std::int32_t>(u32()); }
  float f32();  // any bit pattern (callers check finiteness where it matters)
  double f64();
  // Next n bytes as a view into the input.
  std::span<const std::uint8_t> bytes(std::size_t n);
  // u16 length (must be <= max_len) + that many bytes.
  std::string str16(std::size_t max_len, std::string_view what);
  // Reads a u32 element count, checks count <= max_count and count * elem_size <= remaining()
  // BEFORE the caller allocates; throws naming `what` otherwise.
  std::uint32_t count32(std::size_t elem_size, std::uint32_t max_count, std::string_view what);
  // Checks n * elem_size <= remaining() for a count read some other way.
  void need(std::size_t n, std::size_t elem_size, std::string_view what) const;
  std::size_t remaining() const { return data_.size() - pos_; }
  std::size_t position() const { return pos_; }
  std::size_t offset() const { return base_ + pos_; }  // absolute, for messages
  // Throws "<n> trailing bytes" unless everything was read.
  void expect_end() const;
  // Throws Error("<source>: offset <offset()>: <reason>").
  [[noreturn]] void fail(std::string_view reason) const;
  std::string_view source() const { return source_; }

 private:
  void require(std::size_t n, std::string_view what) const;
  std::span<const std::uint8_t> data_;
  std::string source_;
  std::size_t base_ = 0;
  std::size_t pos_ = 0;
};

}  // namespace fapstream
