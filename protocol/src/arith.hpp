// Private to the protocol library: MSB-first bit I/O and the 16-bit integer arithmetic coder of
// the MPEG-4 predictive FAP mode (H.263 Annex E structure), shared by both FAP codecs.
#pragma once
#include <cstddef>
#include <cstdint>
#include <span>
#include <vector>

namespace fapstream {

class BitWriter {
 public:
  explicit BitWriter(std::vector<std::uint8_t>& out) : out_(out) {}
  void put(std::uint32_t v, int bits) {
    for (int b = bits - 1; b >= 0; --b) bit((v >> b) & 1u);
  }
  void bit(std::uint32_t b) {
    cur_ = static_cast<std::uint8_t>((cur_ << 1) | (b & 1u));
    ++bits_;
    if (++n_ == 8) {
      out_.push_back(cur_);
      cur_ = 0;
      n_ = 0;
    }
  }
  std::size_t bit_count() const { return bits_; }
  // Pads the last byte with zero bits.
  void finish() {
    if (n_ > 0) {
      out_.push_back(static_cast<std::uint8_t>(cur_ << (8 - n_)));
      cur_ = 0;
      n_ = 0;
    }
  }

 private:
  std::vector<std::uint8_t>& out_;
  std::uint8_t cur_ = 0;
  int n_ = 0;
  std::size_t bits_ = 0;
};

// Reads zero bits past the end (the encoder trims trailing zero bytes); counts them.
class BitReader {
 public:
  explicit BitReader(std::span<const std::uint8_t> data) : data_(data) {}
  std::uint32_t bit() {
    const std::size_t byte = pos_ >> 3;
    std::uint32_t b = 0;
    if (byte < data_.size()) {
      b = (data_[byte] >> (7 - (pos_ & 7))) & 1u;
    } else {
      ++overrun_;
    }
    ++pos_;
    return b;
  }
  std::uint32_t get(int bits) {
    std::uint32_t v = 0;
    for (int i = 0; i < bits; ++i) v = (v << 1) | bit();
    return v;
  }
  std::size_t overrun_bits() const { return overrun_; }

 private:
  std::span<const std::uint8_t> data_;
  std::size_t pos_ = 0;
  std::size_t overrun_ = 0;
};

inline constexpr std::uint32_t kAcTop = 65535, kAcQ1 = 16384, kAcHalf = 32768, kAcQ3 = 49152;

// Interval coder on 16-bit low/high with pending "opposite" bits. Symbols are given as
// cumulative counts [lo, hi) of total (total <= 16383).
class ArithEncoder {
 public:
  explicit ArithEncoder(BitWriter& w) : w_(w) {}
  void encode(std::uint32_t lo, std::uint32_t hi, std::uint32_t total) {
    const std::uint32_t range = high_ - low_ + 1;
    high_ = low_ + range * hi / total - 1;
    low_ = low_ + range * lo / total;
    for (;;) {
      if (high_ < kAcHalf) {
        emit(0);
      } else if (low_ >= kAcHalf) {
        emit(1);
        low_ -= kAcHalf;
        high_ -= kAcHalf;
      } else if (low_ >= kAcQ1 && high_ < kAcQ3) {
        ++pending_;
        low_ -= kAcQ1;
        high_ -= kAcQ1;
      } else {
        break;
      }
      low_ <<= 1;
      high_ = (high_ << 1) | 1u;
    }
  }
  // Two bits (plus pending) that pin a value inside [low, high] whatever bits follow as zeros
  // (the reference software's flush; the mpeg4 codec keeps it).
  void finish() {
    ++pending_;
    emit(low_ < kAcQ1 ? 0 : 1);
  }
  // The shortest flush for a decoder that reads zeros past the end: the value 1000... (half)
  // always lies in [low, high] here (else the loop above would have shifted), so one 1 and the
  // pending 0s pin it, and those zeros (and the padding) are trimmed with the trailing zero bytes.
  void finish_short() { emit(1); }

 private:
  void emit(std::uint32_t b) {
    w_.bit(b);
    for (; pending_ > 0; --pending_) w_.bit(b ^ 1u);
  }
  BitWriter& w_;
  std::uint32_t low_ = 0, high_ = kAcTop;
  std::uint32_t pending_ = 0;
};

class ArithDecoder {
 public:
  explicit ArithDecoder(BitReader& r) : r_(r) { value_ = r_.get(16); }
  // Cumulative count the next symbol's interval contains; always < total.
  std::uint32_t target(std::uint32_t total) const {
    const std::uint32_t range = high_ - low_ + 1;
    const std::uint32_t t = ((value_ - low_ + 1) * total - 1) / range;
    return t < total ? t : total - 1;
  }
  void consume(std::uint32_t lo, std::uint32_t hi, std::uint32_t total) {
    const std::uint32_t range = high_ - low_ + 1;
    high_ = low_ + range * hi / total - 1;
    low_ = low_ + range * lo / total;
    for (;;) {
      if (high_ < kAcHalf) {
        // nothing to subtract
      } else if (low_ >= kAcHalf) {
        low_ -= kAcHalf;
        high_ -= kAcHalf;
        value_ -= kAcHalf;
      } else if (low_ >= kAcQ1 && high_ < kAcQ3) {
        low_ -= kAcQ1;
        high_ -= kAcQ1;
        value_ -= kAcQ1;
      } else {
        break;
      }
      low_ <<= 1;
      high_ = (high_ << 1) | 1u;
      value_ = ((value_ << 1) | r_.bit()) & 0x1FFFFu;
    }
  }

 private:
  BitReader& r_;
  std::uint32_t low_ = 0, high_ = kAcTop, value_ = 0;
};

}  // namespace fapstream
