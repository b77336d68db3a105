// Fuzz target: the FDP map reader (parse_fdp_map), input = the file text.
// Checks: only fapstream::Error escapes (std::bad_alloc or a sanitizer report is a finding);
// an accepted map survives format_fdp_map + parse_fdp_map unchanged.
#include <cstdint>
#include <cstdlib>

#include "fapstream/common/fdp_map.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  fuzz::expect_error_or_ok([&] {
    const FdpMap map = parse_fdp_map(fuzz::as_text(bytes), "fuzz.fdp");
    const FdpMap again = parse_fdp_map(format_fdp_map(map), "again.fdp");
    if (again.points != map.points) std::abort();
  });
  return 0;
}
