// Fuzz target: FapFrameDecoder, both codecs. The first 13 bytes give the CodecParams:
//   u8 codec (bit 0: 1 = mpeg4, 0 = fapstream; bit 1: every range at kMaxRange; bit 2
//   (fapstream): cross-FAP predictors, see below), u8 fap_quant (1 + b % 31), u16 intra period
//   (1 + v % 65535), 9 bytes FAP mask (bit n-1 = FAP n; empty -> FAP 3 only);
// with bit 2, one byte per masked FAP after the first: gain (int8 x 8, in 1/256) on the
// previous masked FAP; with bit 3 (fapstream, not with bit 2): a transform of the first
// 1 + b % 8 masked FAPs (u8 b), its basis from int16 x 256 each (1/256 FAP units: up to
// +-2^23), both coefficient ranges 1 + u16 % kMaxCoefRange;
// then frames: u8 flags (bit 0 intra), u16 length (% (kMaxFapCodecPayload + 1)), payload.
// Checks: decode never crashes; a decoded frame has the session mask, finite values within
// kReconLimit; after a failure the decoder waits for an intra frame.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fapstream/protocol/fap_codec.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  fuzz::Input in(data, size);
  CodecParams params;
  const std::uint8_t flags = in.u8();
  params.codec = (flags & 1) ? CodecId::kMpeg4 : CodecId::kFapstream;
  params.fap_quant = 1 + in.u8() % kMaxFapQuant;
  params.intra_period = 1 + in.u16() % kMaxIntraPeriod;
  for (int b = 0; b < 9; ++b) {
    const std::uint8_t byte = in.u8();
    for (int i = 0; i < 8; ++i)
      if (b * 8 + i < kNumFaps && (byte >> i & 1))
        params.mask.set(static_cast<std::size_t>(b * 8 + i));
  }
  if (params.mask.none()) params.mask.set(2);
  int prev = 0;
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    const auto i = static_cast<std::size_t>(fap - 1);
    if (!params.mask.test(i)) continue;
    if (flags & 2) params.intra_max[i] = params.inter_max[i] = kMaxRange;
    if ((flags & 4) && params.codec == CodecId::kFapstream && prev) {
      const auto g = static_cast<std::int16_t>(static_cast<std::int8_t>(in.u8()) * 8);
      if (g != 0) params.predict[i] = FapPredictor{{static_cast<std::uint8_t>(prev), 0}, {g, 0}};
    }
    prev = fap;
  }
  if ((flags & 8) && !(flags & 4) && params.codec == CodecId::kFapstream) {
    const std::size_t want = 1 + in.u8() % 8;
    for (int fap = 3; fap <= kNumFaps && params.transform.faps.size() < want; ++fap)
      if (params.mask.test(static_cast<std::size_t>(fap - 1)))
        params.transform.faps.push_back(static_cast<std::uint8_t>(fap));
    const std::size_t n = params.transform.faps.size();
    for (std::size_t e = 0; e < n * n; ++e)
      params.transform.basis.push_back(static_cast<std::int16_t>(in.u16()) * 256);
    for (const std::uint8_t fap : params.transform.faps) {
      params.intra_max[fap - 1u] = static_cast<std::uint16_t>(1 + in.u16() % kMaxCoefRange);
      params.inter_max[fap - 1u] = static_cast<std::uint16_t>(1 + in.u16() % kMaxCoefRange);
    }
  }
  FapFrameDecoder dec(params);
  FapFrame out;
  while (!in.empty()) {
    const bool intra = in.u8() & 1;
    const std::size_t len = in.u16() % (kMaxFapCodecPayload + 1);
    const auto payload = in.take(len);
    const bool had_state = dec.has_state();
    const Status st = dec.decode(payload, intra, out);
    if (!st) {
      if (st.reason.empty() || dec.has_state()) std::abort();
      continue;
    }
    if (!intra && !had_state) std::abort();  // inter before any intra must fail
    if (out.mask != params.mask) std::abort();
    for (int fap = 3; fap <= kNumFaps; ++fap) {
      if (!out.has(fap)) continue;
      const float v = out.get(fap);
      if (!std::isfinite(v) || std::fabs(v) > static_cast<float>(kReconLimit)) std::abort();
    }
  }
  return 0;
}
