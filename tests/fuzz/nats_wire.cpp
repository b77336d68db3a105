// Fuzz target: the NATS envelopes a subscriber receives from anyone on the subject
// (protocol/nats_wire.hpp). The first byte picks the parser: frame envelope, manifest, or a
// manifest followed by chunks (u32 length-prefixed) checked against it.
// Checks: no crash; an accepted frame views exactly the rest of the input after the envelope;
// an accepted manifest's chunk count matches its sizes; accepted chunks sum to at most the
// announced preamble.
#include <cstdint>
#include <cstdlib>
#include <span>
#include <string>

#include "fapstream/protocol/nats_wire.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  if (size == 0) return 0;
  const std::span<const std::uint8_t> in(data + 1, size - 1);
  std::string why;
  switch (data[0] % 3) {
    case 0: {
      NatsFrameEnvelope env;
      std::span<const std::uint8_t> framed;
      if (decode_nats_frame(in, env, framed, why) &&
          framed.size() != in.size() - kNatsFrameEnvelopeBytes)
        std::abort();
      return 0;
    }
    case 1: {
      const auto m = decode_nats_manifest(in, why);
      if (m && m->preamble_bytes > 0 &&
          m->chunks != (m->preamble_bytes + m->chunk_bytes - 1) / m->chunk_bytes)
        std::abort();
      return 0;
    }
    default: {
      if (in.size() < 4) return 0;
      const std::uint32_t mlen =
          in[0] | in[1] << 8 | in[2] << 16 | static_cast<std::uint32_t>(in[3]) << 24;
      if (mlen > in.size() - 4) return 0;
      const auto m = decode_nats_manifest(in.subspan(4, mlen), why);
      if (!m) return 0;
      std::span<const std::uint8_t> rest = in.subspan(4 + mlen);
      std::uint64_t total = 0;
      for (std::uint32_t k = 0; rest.size() >= 4 && k < m->chunks; ++k) {
        const std::uint32_t n =
            rest[0] | rest[1] << 8 | rest[2] << 16 | static_cast<std::uint32_t>(rest[3]) << 24;
        if (n > rest.size() - 4) break;
        const auto c = decode_nats_chunk(rest.subspan(4, n), *m, k, why);
        if (c) total += c->size();
        rest = rest.subspan(4 + n);
      }
      if (total > m->preamble_bytes) std::abort();
      return 0;
    }
  }
}
