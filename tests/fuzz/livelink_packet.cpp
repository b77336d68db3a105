// Fuzz target: the Live Link Face UDP packet parser (parse_livelink_packet), the bytes one
// datagram carries. Checks: never a crash, an out-of-bounds read or an exception; a packet it
// accepts has the documented invariants and is re-encoded to exactly the same bytes.
#include <cmath>
#include <cstdint>
#include <cstdlib>

#include "fapstream/encoder/livelink_packet.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  LiveLinkPacket p;
  const LiveLinkParse r = parse_livelink_packet(bytes, p);
  if (r != LiveLinkParse::kOk && r != LiveLinkParse::kNoFace) return 0;
  if (p.device_id.size() > kLiveLinkMaxName || p.subject.size() > kLiveLinkMaxName) std::abort();
  if (!(p.fps_num > 0 && p.fps_den > 0 && p.frame >= 0 && p.subframe >= 0 && p.subframe < 1))
    std::abort();
  if (!std::isfinite(p.seconds())) std::abort();
  if ((r == LiveLinkParse::kOk) != p.has_face) std::abort();
  if (p.has_face) {
    for (float v : p.values)
      if (!std::isfinite(v)) std::abort();
    (void)sample_from_packet(p);
  }
  const std::vector<std::uint8_t> again = encode_livelink_packet(p);
  if (again.size() != size || !std::equal(again.begin(), again.end(), data)) std::abort();
  return 0;
}
