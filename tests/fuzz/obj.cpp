// Fuzz target: the OBJ reader (parse_obj), input = the file text.
// Checks: only fapstream::Error escapes (std::bad_alloc or a sanitizer report is a finding);
// an accepted mesh is valid and survives format_obj + parse_obj with the same topology.
#include <cstdint>
#include <cstdlib>

#include "fapstream/common/obj.hpp"
#include "fuzz/fuzz_util.hpp"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  const std::span<const std::uint8_t> bytes(data, size);
  fuzz::expect_error_or_ok([&] {
    const Mesh mesh = parse_obj(fuzz::as_text(bytes), "fuzz.obj");
    validate_mesh(mesh, "fuzz.obj");  // what the reader returns is a valid mesh
    const Mesh again = parse_obj(format_obj(mesh), "again.obj");
    if (again.positions.size() != mesh.positions.size() || again.triangles != mesh.triangles)
      std::abort();
  });
  return 0;
}
