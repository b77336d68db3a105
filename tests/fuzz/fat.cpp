// Fuzz target: the binary FAT reader (decode_fat), input = the file bytes.
// Checks: only fapstream::Error escapes (std::bad_alloc or a sanitizer report is a finding);
// an accepted file re-encodes to the same bytes.
#include <cstdint>
#include <cstdlib>

#include "fapstream/common/fat_file.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  fuzz::expect_error_or_ok([&] {
    std::uint32_t vertices = 0;
    const Fat fat = decode_fat(bytes, "fuzz.fat", &vertices);
    if (encode_fat(fat, vertices) != std::vector<std::uint8_t>(bytes.begin(), bytes.end()))
      std::abort();
  });
  return 0;
}
