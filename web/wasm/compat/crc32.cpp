// crc32() for the WebAssembly build (compat/zlib.h says why there is no zlib). The same
// polynomial and conditioning as zlib's, so CRCs match the native build bit for bit
// (tests/protocol checks the native CRC against golden bytes; the browser test decodes a
// whole native stream through this one).
#include "zlib.h"

#include <array>
#include <cstdint>

namespace {

std::array<std::uint32_t, 256> make_table() {
  std::array<std::uint32_t, 256> t{};
  for (std::uint32_t n = 0; n < 256; ++n) {
    std::uint32_t c = n;
    for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
    t[n] = c;
  }
  return t;
}

}  // namespace

uLong crc32(uLong crc, const Bytef* buf, uInt len) {
  static const std::array<std::uint32_t, 256> table = make_table();
  if (buf == nullptr) return 0;
  std::uint32_t c = static_cast<std::uint32_t>(crc) ^ 0xFFFFFFFFu;
  for (uInt i = 0; i < len; ++i) c = table[(c ^ buf[i]) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}
