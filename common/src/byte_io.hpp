// Private little/big-endian byte reader and writer for the binary formats in common/src.
#pragma once
#include <cstdint>
#include <cstring>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fapstream/common/error.hpp"

namespace fapstream::bytes {

// Every read checks the bytes left and throws Error("<source>: offset N: ...") when short.
class Reader {
 public:
  Reader(std::span<const std::uint8_t> b, std::string_view source, bool big_endian = false)
      : b_(b), source_(source), big_(big_endian) {}
  std::size_t offset() const { return pos_; }
  std::size_t left() const { return b_.size() - pos_; }
  void need(std::size_t n, std::string_view what) const {
    if (n > left())
      fail_at_offset(source_, pos_,
                     std::string(what) + ": needs " + std::to_string(n) + " bytes, " +
                         std::to_string(left()) + " left");
  }
  std::uint32_t u32(std::string_view what) {
    need(4, what);
    std::uint32_t v = 0;
    for (int i = 0; i < 4; ++i) {
      const std::uint32_t byte = b_[pos_ + static_cast<std::size_t>(i)];
      v |= big_ ? byte << (8 * (3 - i)) : byte << (8 * i);
    }
    pos_ += 4;
    return v;
  }
  std::uint16_t u16(std::string_view what) {
    need(2, what);
    const std::uint16_t v = big_ ? static_cast<std::uint16_t>(b_[pos_] << 8 | b_[pos_ + 1])
                                 : static_cast<std::uint16_t>(b_[pos_] | b_[pos_ + 1] << 8);
    pos_ += 2;
    return v;
  }
  std::int32_t i32(std::string_view what) { return static_cast<std::int32_t>(u32(what)); }
  float f32(std::string_view what) {
    const std::uint32_t u = u32(what);
    float f;
    std::memcpy(&f, &u, 4);
    return f;
  }
  [[noreturn]] void fail(std::size_t at, std::string_view reason) const {
    fail_at_offset(source_, at, reason);
  }

 private:
  std::span<const std::uint8_t> b_;
  std::string_view source_;
  bool big_;
  std::size_t pos_ = 0;
};

class Writer {
 public:
  std::vector<std::uint8_t> out;
  void u32(std::uint32_t v) {
    for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
  }
  void u16(std::uint16_t v) {
    out.push_back(static_cast<std::uint8_t>(v));
    out.push_back(static_cast<std::uint8_t>(v >> 8));
  }
  void i32(std::int32_t v) { u32(static_cast<std::uint32_t>(v)); }
  void f32(float f) {
    std::uint32_t u;
    std::memcpy(&u, &f, 4);
    u32(u);
  }
  void raw(std::string_view s) { out.insert(out.end(), s.begin(), s.end()); }
};

}  // namespace fapstream::bytes
