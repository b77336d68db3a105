// Fuzz target: the .fap reader (parse_fap), input = the file text.
// Checks: only fapstream::Error escapes (std::bad_alloc or a sanitizer report is a finding);
// an accepted file survives format_fap + parse_fap with the same frames and masks.
#include <cstdint>
#include <cstdlib>

#include "fapstream/common/fap_file.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  fuzz::expect_error_or_ok([&] {
    const FapSequence seq = parse_fap(fuzz::as_text(bytes), "fuzz.fap");
    // What we accept, we write and read back with the same frame count and masks.
    const FapSequence again = parse_fap(format_fap(seq), "again.fap");
    if (again.frames.size() != seq.frames.size()) std::abort();
    for (std::size_t k = 0; k < seq.frames.size(); ++k)
      if (again.frames[k].mask != seq.frames[k].mask) std::abort();
  });
  return 0;
}
