// Fuzz target: the preamble decoders (preamble.hpp: protocol 5, the Fat payload with its basis of
// morph targets first, seed builtin_fat_basis), without framing or CRC in the way. Byte 0
// picks the decoder: even - decode_model, odd - decode_fat_message (vertex count 0: the
// payload states its own, no triangles; byte 0 >> 1 & 1 set: the stated count must be that of
// the built-in face asked for 2000 vertices (2027), with its triangles, as the seeds').
// The rest is the payload.
// Checks: only fapstream::Error escapes; a decoded mesh is valid (the FAT is validated by
// the decoder against its stated count) and no larger than the coded decisions the payload can
// carry (the bound the decoders enforce before they allocate).
#include <cstdint>
#include <cstdlib>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/protocol/preamble.hpp"
#include "fuzz/fuzz_util.hpp"

namespace fapstream {
namespace {

void check(bool ok) {
  if (!ok) std::abort();
}

}  // namespace
}  // namespace fapstream

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace fapstream;
  fuzz::Input in(data, size);
  const std::uint8_t mode = in.u8();
  const auto p = in.rest();
  const std::uint64_t budget = kPreambleMaxDecisionsPerByte * (p.size() + 8);
  fuzz::expect_error_or_ok([&] {
    if ((mode & 1) == 0) {
      const Mesh mesh = decode_model(p);
      validate_mesh(mesh, "fuzz");
      check(3 * (mesh.positions.size() + mesh.triangles.size()) <= budget);
    } else {
      static const Mesh seed_mesh = make_builtin_face(2000).model.mesh;
      static const std::vector<Triangle>& seed_triangles = seed_mesh.triangles;
      const std::uint32_t nv =
          (mode & 2) ? static_cast<std::uint32_t>(seed_mesh.positions.size()) : 0;
      const Fat fat = decode_fat_message(
          p, nv,
          (mode & 2) ? std::span<const Triangle>(seed_triangles) : std::span<const Triangle>());
      std::uint64_t slots = 0;
      for (const FatTable& t : fat.tables)
        for (const FatMeshEntry& m : t.meshes) slots += m.displacements.size();
      check(3 * slots <= budget);
    }
  });
  return 0;
}
