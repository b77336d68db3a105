// Fuzz target: the MDD point-cache reader (parse_mdd, big-endian), input = the file bytes.
// Checks: only fapstream::Error escapes (std::bad_alloc or a sanitizer report is a finding);
// an accepted cache holds whole samples.
#include <cstdint>
#include <cstdlib>

#include "fapstream/common/pc2.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  fuzz::expect_error_or_ok([&] {
    const PointCache c = parse_mdd(bytes, "fuzz.mdd");
    if (c.points == 0 ? !c.positions.empty() : c.positions.size() % c.points != 0) std::abort();
  });
  return 0;
}
