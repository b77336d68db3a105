// Fuzz target: FapFrameDecoder, both codecs. The first 13 bytes give the CodecParams:
//   u8 codec (bit 0: 1 = mpeg4, 0 = fapstream), u8 fap_quant (1 + b % 31), u16 intra period
//   (1 + v % 65535), 9 bytes FAP mask (bit n-1 = FAP n; empty -> FAP 3 only);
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
  params.codec = (in.u8() & 1) ? CodecId::kMpeg4 : CodecId::kFapstream;
  params.fap_quant = 1 + in.u8() % kMaxFapQuant;
  params.intra_period = 1 + in.u16() % kMaxIntraPeriod;
  for (int b = 0; b < 9; ++b) {
    const std::uint8_t byte = in.u8();
    for (int i = 0; i < 8; ++i)
      if (b * 8 + i < kNumFaps && (byte >> i & 1)) params.mask.set(static_cast<std::size_t>(b * 8 + i));
  }
  if (params.mask.none()) params.mask.set(2);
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
