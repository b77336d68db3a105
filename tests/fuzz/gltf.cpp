// Fuzz target: the glTF import (import_gltf_memory: .glb when the bytes start with "glTF", else
// JSON). Checks: only fapstream::Error escapes (std::bad_alloc or a sanitizer report is a finding);
// the mesh returned is valid.
#include <cstdint>
#include <cstdlib>

#include "fapstream/encoder/import.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  fuzz::expect_error_or_ok([&] {
    const AnimatedMesh a = import_gltf_memory(bytes, "fuzz.glb");
    validate_mesh(a.mesh, "fuzz.glb");
  });
  return 0;
}
