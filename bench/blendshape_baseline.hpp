// The blendshape baseline of issue 15 (bench_rate_distortion): what a careful user sends instead
// of FAPs. Every channel of the rig (morph weights, eye and head angles) quantised to integer
// levels, temporal deltas of the levels (intra frames send the levels), each channel with its
// own adaptive binary models: a zero flag with the previous delta's zero-ness as context, a
// sign, unary magnitude bins, an Exp-Golomb escape in equiprobable bits.
//
// Two costs of the same symbols and the same models:
// - ideal: sum of -log2 p over the decisions, fractional bits, no termination;
// - real: each frame coded as its own packet by a 32-bit binary arithmetic coder (12-bit
//   probabilities from the same counts, the shortest flush for a decoder that reads zeros past
//   the end, trailing zero bytes dropped: the frame's length travels in its packet, as ours),
//   whole bytes per frame, decoded again and checked. That is what a viewer receiving the
//   stream frame by frame is sent, and what fapstream's FAP frames are measured as.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include "fapstream/common/error.hpp"
#include "fapstream/protocol/fap_codec.hpp"

namespace fapstream::bench {

// Count-based adaptive bit model (KT start, counts halved past 1024 to follow the signal).
struct BitModel {
  double c0 = 0.5, c1 = 0.5;
  double p1() const { return c1 / (c0 + c1); }
  void update(bool bit) {
    (bit ? c1 : c0) += 1;
    if (c0 + c1 > 1024) {
      c0 *= 0.5;
      c1 *= 0.5;
    }
  }
  // Ideal cost of `bit` in bits (then the update).
  double cost(bool bit) {
    const double p = bit ? p1() : 1.0 - p1();
    update(bit);
    return -std::log2(p);
  }
  // The model's probability of a 1 in 1/4096 (1..4095), as the real coder uses it.
  std::uint32_t p1_12() const {
    return static_cast<std::uint32_t>(std::clamp(std::lround(p1() * 4096.0), 1l, 4095l));
  }
};

// Ideal cost: bits accumulate; every decision is the value given.
struct IdealCost {
  double bits = 0;
  bool bit(BitModel& m, bool b) {
    bits += m.cost(b);
    return b;
  }
  bool bypass(bool b) {
    bits += 1;
    return b;
  }
};

// The real coder's interval, shared by its encoder and decoder: 32-bit low/high, a 1 takes the
// lower part [low, split] with probability p1 / 4096; after each decision the interval is
// rescaled (doubled) while it lies in a half (E1/E2: that bit is known) or straddles the middle
// half (E3: the bit is pending), MSB first. Kept apart from the protocol's own coder so that a
// fault in ours cannot favour both sides.
struct RealInterval {
  static constexpr std::uint64_t kHalf = 1ull << 31, kQ1 = 1ull << 30, kQ3 = 3ull << 30;
  std::uint64_t low = 0, high = 0xFFFFFFFFull;
  enum class Shift { kLow, kHigh, kMiddle };
  // Narrows to the decision `b` (true = 1) and rescales, calling on(shift) before each doubling.
  template <class F>
  void narrow(std::uint32_t p1, bool b, F&& on) {
    const std::uint64_t split = this->split(p1);
    if (b)
      high = split;
    else
      low = split + 1;
    for (;;) {
      Shift sh;
      if (high < kHalf) {
        sh = Shift::kLow;
      } else if (low >= kHalf) {
        sh = Shift::kHigh;
        low -= kHalf;
        high -= kHalf;
      } else if (low >= kQ1 && high < kQ3) {
        sh = Shift::kMiddle;
        low -= kQ1;
        high -= kQ1;
      } else {
        break;
      }
      on(sh);
      low <<= 1;
      high = (high << 1) | 1u;
    }
  }
  std::uint64_t split(std::uint32_t p1) const { return low + (((high - low + 1) * p1) >> 12) - 1; }
};

class RealEncoder {
 public:
  explicit RealEncoder(std::vector<std::uint8_t>& out) : out_(out) {}
  bool bit(BitModel& m, bool b) {
    code(m.p1_12(), b);
    m.update(b);
    return b;
  }
  bool bypass(bool b) {
    code(2048, b);
    return b;
  }
  // The value 1000... lies in [low, high] after the rescaling, so one 1 (its pending 0s
  // follow as padding) pins it; then the trailing zero bytes go.
  void finish() {
    emit(1);
    if (n_ > 0) out_.push_back(static_cast<std::uint8_t>(cur_ << (8 - n_)));
    n_ = 0;
    while (out_.size() > start_ && out_.back() == 0) out_.pop_back();
  }

 private:
  void code(std::uint32_t p1, bool b) {
    iv_.narrow(p1, b, [&](RealInterval::Shift sh) {
      if (sh == RealInterval::Shift::kMiddle)
        ++pending_;
      else
        emit(sh == RealInterval::Shift::kHigh ? 1u : 0u);
    });
  }
  void emit(unsigned b) {
    put(b);
    for (; pending_ > 0; --pending_) put(b ^ 1u);
  }
  void put(unsigned b) {
    cur_ = static_cast<std::uint8_t>((cur_ << 1) | b);
    if (++n_ == 8) {
      out_.push_back(cur_);
      n_ = 0;
    }
  }
  std::vector<std::uint8_t>& out_;
  std::size_t start_ = out_.size();
  RealInterval iv_;
  std::uint64_t pending_ = 0;
  std::uint8_t cur_ = 0;
  int n_ = 0;
};

class RealDecoder {
 public:
  explicit RealDecoder(std::span<const std::uint8_t> in) : in_(in) {
    for (int i = 0; i < 32; ++i) value_ = (value_ << 1) | next();
  }
  bool bit(BitModel& m, bool) {
    const bool b = decode(m.p1_12());
    m.update(b);
    return b;
  }
  bool bypass(bool) { return decode(2048); }

 private:
  // Zeros past the end, as the encoder's flush assumes.
  std::uint64_t next() {
    const std::size_t byte = pos_ >> 3;
    const std::uint64_t b = byte < in_.size() ? (in_[byte] >> (7 - (pos_ & 7))) & 1u : 0u;
    ++pos_;
    return b;
  }
  bool decode(std::uint32_t p1) {
    const bool b = value_ <= iv_.split(p1);
    iv_.narrow(p1, b, [&](RealInterval::Shift sh) {
      // value follows low: the same subtraction, then the same doubling with the next bit.
      if (sh == RealInterval::Shift::kHigh) value_ -= RealInterval::kHalf;
      if (sh == RealInterval::Shift::kMiddle) value_ -= RealInterval::kQ1;
      value_ = (value_ << 1) | next();
    });
    return b;
  }
  std::span<const std::uint8_t> in_;
  std::size_t pos_ = 0;
  RealInterval iv_;
  std::uint64_t value_ = 0;
};

// One channel's models. code() codes v (an encoder or the ideal cost) or decodes a value (a
// decoder, which ignores v), and returns the value.
struct ChannelCoder {
  static constexpr unsigned long kBins = 14;
  BitModel zero[2];
  BitModel sign;
  BitModel mag[kBins];
  bool last_zero = true;
  template <class C>
  long code(long v, C& c) {
    const bool z = c.bit(zero[last_zero ? 1 : 0], v == 0);
    last_zero = z;
    if (z) return 0;
    const bool neg = c.bit(sign, v < 0);
    const unsigned long want = static_cast<unsigned long>(v < 0 ? -v : v) - 1;  // |v| - 1
    unsigned long m = 0;
    while (m < kBins && c.bit(mag[m], m < want)) ++m;
    if (m == kBins) {
      // Exp-Golomb order 0 of want - kBins + 1 (>= 1) in equiprobable bits.
      const unsigned long rest = want - kBins + 1;
      int len = 0;
      while (len < 62 && (rest >> len) > 1) ++len;
      int got = 0;
      while (got < 62 && !c.bypass(got >= len)) ++got;
      unsigned long r = 1;
      for (int i = got - 1; i >= 0; --i) r = (r << 1) | (c.bypass((rest >> i) & 1u) ? 1u : 0u);
      m = r + kBins - 1;
    }
    const long mag_v = static_cast<long>(m + 1);
    return neg ? -mag_v : mag_v;
  }
};

// Integer levels of a drive's channels: frames x channels.
struct Levels {
  std::size_t frames = 0, channels = 0;
  std::vector<long> v;
};

// Frame f's channels through `c`: the levels in an intra frame, else the deltas from frame f - 1.
template <class C>
void code_frame(const Levels& l, std::size_t f, bool intra, std::vector<ChannelCoder>& intra_m,
                std::vector<ChannelCoder>& inter_m, C& c) {
  for (std::size_t ch = 0; ch < l.channels; ++ch) {
    const long cur = l.v[f * l.channels + ch];
    if (intra)
      intra_m[ch].code(cur, c);
    else
      inter_m[ch].code(cur - l.v[(f - 1) * l.channels + ch], c);
  }
}

// An intra frame (levels, models restarted when `reset`) at frame 0 and, with `reset`, every
// `intra_period` frames as our stream's (is_intra_index); the others send deltas. Ideal bits of
// the whole clip.
inline double baseline_bits(const Levels& l, bool reset, int intra_period) {
  std::vector<ChannelCoder> inter(l.channels), intra(l.channels);
  IdealCost cost;
  for (std::size_t f = 0; f < l.frames; ++f) {
    const bool i = f == 0 || (reset && is_intra_index(f, intra_period));
    if (i && reset) {
      inter.assign(l.channels, ChannelCoder{});
      intra.assign(l.channels, ChannelCoder{});
    }
    code_frame(l, f, i, intra, inter, cost);
  }
  return cost.bits;
}

// The same symbols coded for real, one packet per frame: total bits (whole bytes) of the clip.
// Every frame is decoded again with a second set of models; a level that differs throws.
inline double baseline_real_bits(const Levels& l, bool reset, int intra_period) {
  std::vector<ChannelCoder> inter(l.channels), intra(l.channels);
  std::vector<ChannelCoder> dinter(l.channels), dintra(l.channels);
  std::vector<std::uint8_t> packet;
  std::vector<long> prev(l.channels, 0);
  std::uint64_t bytes = 0;
  for (std::size_t f = 0; f < l.frames; ++f) {
    const bool i = f == 0 || (reset && is_intra_index(f, intra_period));
    if (i && reset) {
      for (auto* s : {&inter, &intra, &dinter, &dintra}) s->assign(l.channels, ChannelCoder{});
    }
    packet.clear();
    RealEncoder enc(packet);
    code_frame(l, f, i, intra, inter, enc);
    enc.finish();
    bytes += packet.size();
    RealDecoder dec(packet);
    for (std::size_t c = 0; c < l.channels; ++c) {
      const long got = i ? dintra[c].code(0, dec) : prev[c] + dinter[c].code(0, dec);
      if (got != l.v[f * l.channels + c])
        throw Error("blendshape baseline: frame " + std::to_string(f) + " channel " +
                    std::to_string(c) + " decodes " + std::to_string(got) + ", coded " +
                    std::to_string(l.v[f * l.channels + c]));
      prev[c] = got;
    }
  }
  return 8.0 * static_cast<double>(bytes);
}

}  // namespace fapstream::bench
