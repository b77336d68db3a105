// Small helpers shared by the fuzz targets: a cursor over the fuzzer's bytes (reads past the
// end return zeros, so every input is usable) and the run-a-reader-expecting-Error pattern.
#pragma once
#include <cstddef>
#include <cstdint>
#include <span>
#include <string_view>

#include "fapstream/common/error.hpp"

namespace fapstream::fuzz {

class Input {
 public:
  Input(const std::uint8_t* data, std::size_t size) : data_(data), size_(size) {}
  std::uint8_t u8() { return pos_ < size_ ? data_[pos_++] : 0; }
  std::uint16_t u16() {
    const std::uint16_t lo = u8();
    return static_cast<std::uint16_t>(lo | (u8() << 8));
  }
  // Up to n bytes (fewer at the end of the input).
  std::span<const std::uint8_t> take(std::size_t n) {
    const std::size_t k = n < size_ - pos_ ? n : size_ - pos_;
    std::span<const std::uint8_t> out(data_ + pos_, k);
    pos_ += k;
    return out;
  }
  std::span<const std::uint8_t> rest() { return take(size_ - pos_); }
  bool empty() const { return pos_ >= size_; }

 private:
  const std::uint8_t* data_;
  std::size_t size_;
  std::size_t pos_ = 0;
};

inline std::string_view as_text(std::span<const std::uint8_t> b) {
  return {reinterpret_cast<const char*>(b.data()), b.size()};
}

// Runs f(); fapstream::Error is the expected outcome for bad input and is swallowed. Any other
// exception escapes and libFuzzer reports it as a crash (std::bad_alloc included: a reader
// must check its bounds before allocating).
template <class F>
void expect_error_or_ok(F&& f) {
  try {
    f();
  } catch (const Error&) {
  }
}

}  // namespace fapstream::fuzz
