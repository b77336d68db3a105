// Private to the protocol library: the adaptive binary range coder of the v3 preamble (Model
// and Fat payloads, docs/protocol.md §3.5) and the integer binarisations built on it. Written
// for this project: 32-bit range, 12-bit probabilities that move 1/32 of the way to each
// coded bit, carries propagated through a cached byte. Plain C++ so it builds with emcc too.
#pragma once
#include <bit>
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace fapstream::rc {

inline constexpr int kProbBits = 12;
inline constexpr std::uint16_t kProbOne = 1u << kProbBits;
inline constexpr int kAdaptShift = 5;
inline constexpr std::uint32_t kTop = 1u << 24;

// Probability (of a 0) of one binary context; starts at 1/2.
struct Bit {
  std::uint16_t p = kProbOne / 2;
};

// Largest number of binary decisions one payload byte can carry: the most probable symbol of
// a context costs at least -log2((4096 - 31) / 4096) = 0.011 bits, so at most ~730 decisions
// fit in 8 bits. The decoders bound every count by this before they allocate.
inline constexpr std::uint64_t kMaxDecisionsPerByte = 800;

class Encoder {
 public:
  explicit Encoder(std::vector<std::uint8_t>& out) : out_(out) {}

  void bit(Bit& b, unsigned v) {
    const std::uint32_t bound = (range_ >> kProbBits) * b.p;
    if (v == 0) {
      range_ = bound;
      b.p = static_cast<std::uint16_t>(b.p + ((kProbOne - b.p) >> kAdaptShift));
    } else {
      low_ += bound;
      range_ -= bound;
      b.p = static_cast<std::uint16_t>(b.p - (b.p >> kAdaptShift));
    }
    while (range_ < kTop) {
      range_ <<= 8;
      shift_low();
    }
  }
  // `count` (<= 32) equiprobable bits of v, most significant first.
  void direct(std::uint32_t v, int count) {
    for (int i = count - 1; i >= 0; --i) {
      range_ >>= 1;
      if ((v >> i) & 1u) low_ += range_;
      while (range_ < kTop) {
        range_ <<= 8;
        shift_low();
      }
    }
  }
  // Writes the last bytes; the decoder then ends exactly at the end of the output.
  void finish() {
    for (int i = 0; i < 5; ++i) shift_low();
  }

 private:
  void shift_low() {
    // A byte is final once no carry can reach it: low's top byte is not 0xFF, or a carry
    // has just happened (bit 32). Runs of 0xFF wait in pending_ until then.
    if (static_cast<std::uint32_t>(low_) < 0xFF000000u || (low_ >> 32) != 0) {
      const auto carry = static_cast<std::uint8_t>(low_ >> 32);
      if (started_) out_.push_back(static_cast<std::uint8_t>(cache_ + carry));
      started_ = true;
      for (; pending_ > 0; --pending_) out_.push_back(static_cast<std::uint8_t>(0xFF + carry));
      cache_ = static_cast<std::uint8_t>(low_ >> 24);
    } else {
      ++pending_;
    }
    low_ = (low_ & 0x00FFFFFFu) << 8;
  }

  std::vector<std::uint8_t>& out_;
  std::uint64_t low_ = 0;
  std::uint32_t range_ = 0xFFFFFFFFu;
  std::uint8_t cache_ = 0;
  bool started_ = false;  // the first cached byte is always 0 and is not written
  std::uint64_t pending_ = 0;
};

class Decoder {
 public:
  explicit Decoder(std::span<const std::uint8_t> data) : data_(data) {
    for (int i = 0; i < 4; ++i) code_ = (code_ << 8) | next();
  }

  // The decoding functions are always inlined: in the FAT's per-column loop the coder's state
  // then stays in registers (WebAssembly locals) instead of memory.
  [[gnu::always_inline]] unsigned bit(Bit& b) {
    const std::uint32_t bound = (range_ >> kProbBits) * b.p;
    unsigned v;
    if (code_ < bound) {
      range_ = bound;
      b.p = static_cast<std::uint16_t>(b.p + ((kProbOne - b.p) >> kAdaptShift));
      v = 0;
    } else {
      code_ -= bound;
      range_ -= bound;
      b.p = static_cast<std::uint16_t>(b.p - (b.p >> kAdaptShift));
      v = 1;
    }
    while (range_ < kTop) {
      range_ <<= 8;
      code_ = (code_ << 8) | next();
    }
    return v;
  }
  [[gnu::always_inline]] std::uint32_t direct(int count) {
    std::uint32_t v = 0;
    for (int i = 0; i < count; ++i) {
      range_ >>= 1;
      unsigned b = 0;
      if (code_ >= range_) {
        code_ -= range_;
        b = 1;
      }
      v = (v << 1) | b;
      while (range_ < kTop) {
        range_ <<= 8;
        code_ = (code_ << 8) | next();
      }
    }
    return v;
  }
  // Bytes read so far (may exceed the size: past the end the decoder reads zeros).
  std::size_t position() const { return pos_; }
  std::size_t size() const { return data_.size(); }
  // True once the decoder has read more than a few bytes past the end: the stream is cut or
  // the counts it stated are lies. Callers check it inside every loop.
  bool overrun() const { return pos_ > data_.size() + 8; }

 private:
  [[gnu::always_inline]] std::uint32_t next() {
    const std::size_t at = pos_++;
    return at < data_.size() ? data_[at] : 0u;
  }
  std::span<const std::uint8_t> data_;
  std::size_t pos_ = 0;
  std::uint32_t range_ = 0xFFFFFFFFu;
  std::uint32_t code_ = 0;
};

// Adaptive Exp-Golomb code of an unsigned value: the exponent e = floor(log2(v + 1)) in unary
// (one context per position), then the e bits below the leading one, the top two of them with
// contexts per exponent and the rest equiprobable.
struct UInt {
  static constexpr int kMaxExp = 32;
  Bit exp[kMaxExp + 1];
  Bit mant[kMaxExp + 1][3];

  void put(Encoder& e, std::uint32_t v) {
    const std::uint64_t x = std::uint64_t{v} + 1;
    const int n = std::bit_width(x) - 1;  // 0..32
    for (int i = 0; i < n; ++i) e.bit(exp[i], 1);
    if (n < kMaxExp) e.bit(exp[n], 0);
    int i = n - 1;
    if (i >= 0) {
      const unsigned b1 = (x >> i) & 1u;
      e.bit(mant[n][0], b1);
      --i;
      if (i >= 0) {
        e.bit(mant[n][1 + b1], (x >> i) & 1u);
        --i;
      }
    }
    for (; i >= 0; --i) e.direct(static_cast<std::uint32_t>((x >> i) & 1u), 1);
  }
  // Returns false when the exponent exceeds `max_exp` (the value would not fit its field).
  [[gnu::always_inline]] bool get(Decoder& d, std::uint32_t& v, int max_exp = kMaxExp) {
    int n = 0;
    while (n < kMaxExp && d.bit(exp[n]) == 1) {
      ++n;
      if (n > max_exp) return false;
    }
    std::uint64_t x = 1;
    int i = n - 1;
    if (i >= 0) {
      const unsigned b1 = d.bit(mant[n][0]);
      x = (x << 1) | b1;
      --i;
      if (i >= 0) {
        x = (x << 1) | d.bit(mant[n][1 + b1]);
        --i;
      }
    }
    if (i >= 0) x = (x << (i + 1)) | d.direct(i + 1);  // the rest: i + 1 <= 30 equiprobable bits
    if (x - 1 > 0xFFFFFFFFu) return false;
    v = static_cast<std::uint32_t>(x - 1);
    return true;
  }
};

// Signed value: a zero flag, a sign, then |v| - 1 as a UInt.
struct SInt {
  Bit zero, sign;
  UInt mag;
  void put(Encoder& e, std::int32_t v) {
    e.bit(zero, v != 0);
    if (v == 0) return;
    e.bit(sign, v < 0);
    const std::uint32_t m = v < 0 ? static_cast<std::uint32_t>(-static_cast<std::int64_t>(v))
                                  : static_cast<std::uint32_t>(v);
    mag.put(e, m - 1);
  }
  // Returns false when |v| would exceed 2^30 (no field of the preamble is larger).
  [[gnu::always_inline]] bool get(Decoder& d, std::int32_t& v) {
    if (d.bit(zero) == 0) {
      v = 0;
      return true;
    }
    const bool neg = d.bit(sign) == 1;
    std::uint32_t m = 0;
    if (!mag.get(d, m, 30) || m >= (1u << 30)) return false;
    v = neg ? -static_cast<std::int32_t>(m + 1) : static_cast<std::int32_t>(m + 1);
    return true;
  }
};

}  // namespace fapstream::rc
