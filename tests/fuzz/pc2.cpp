// Fuzz target: the PC2 point-cache reader (parse_pc2), input = the file bytes.
// Checks: only fapstream::Error escapes (std::bad_alloc or a sanitizer report is a finding);
// an accepted file with points re-encodes to the same bytes.
#include <cstdint>
#include <cstdlib>

#include "fapstream/common/pc2.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  fuzz::expect_error_or_ok([&] {
    const PointCache c = parse_pc2(bytes, "fuzz.pc2");
    // With 0 points any sample count fits in 32 bytes and the count is not kept (samples()
    // is 0): only caches with points must round-trip byte for byte.
    if (c.points > 0 && encode_pc2(c) != std::vector<std::uint8_t>(bytes.begin(), bytes.end()))
      std::abort();
  });
  return 0;
}
