// The GLB container around the two decoders: split into JSON + BIN, decode, join again.
#include <algorithm>
#include <cstring>
#include <string>
#include <vector>

#include "fapstream/common/error.hpp"
#include "gltf_compression.hpp"

namespace fapstream {
namespace {

std::uint32_t u32(std::span<const std::uint8_t> b, std::size_t at) {
  std::uint32_t v;
  std::memcpy(&v, b.data() + at, 4);  // GLB is little-endian, as is every target we build for
  return v;
}
void put_u32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  const auto* p = reinterpret_cast<const std::uint8_t*>(&v);
  out.insert(out.end(), p, p + 4);
}

}  // namespace

bool gltf_uses(const nlohmann::json& doc, const char* ext) {
  const auto it = doc.find("extensionsUsed");
  if (it == doc.end() || !it->is_array()) return false;
  return std::any_of(it->begin(), it->end(),
                     [&](const nlohmann::json& e) { return e.is_string() && e == ext; });
}

void gltf_erase_extension(nlohmann::json& doc, const char* key, const char* ext) {
  const auto it = doc.find(key);
  if (it == doc.end() || !it->is_array()) return;
  nlohmann::json kept = nlohmann::json::array();
  for (const nlohmann::json& e : *it)
    if (!(e.is_string() && e == ext)) kept.push_back(e);
  if (kept.empty())
    doc.erase(key);
  else
    *it = kept;
}

std::vector<std::uint8_t> decode_compressed_glb(std::span<const std::uint8_t> glb,
                                                const std::string& source) {
  if (glb.size() < 20 || std::memcmp(glb.data(), "glTF", 4) != 0) return {};
  if (u32(glb, 4) != 2)
    throw Error(source + ": GLB version " + std::to_string(u32(glb, 4)) + ", not 2");
  const std::uint64_t json_len = u32(glb, 12);
  if (u32(glb, 16) != 0x4E4F534Au || 20 + json_len > glb.size())
    throw Error(source + ": GLB: the first chunk is not a JSON chunk inside the file");
  Glb g;
  g.max_bytes =
      std::min(kMaxDecodedGltfBytes,
               std::max<std::uint64_t>(std::uint64_t{16} << 20, kMaxGltfExpansion * glb.size()));
  g.doc = nlohmann::json::parse(glb.begin() + 20,
                                glb.begin() + 20 + static_cast<std::ptrdiff_t>(json_len), nullptr,
                                /*allow_exceptions=*/false);
  if (g.doc.is_discarded() || !g.doc.is_object())
    throw Error(source + ": GLB: the JSON chunk does not parse");
  const bool meshopt = gltf_uses(g.doc, "EXT_meshopt_compression");
  const bool draco = gltf_uses(g.doc, "KHR_draco_mesh_compression");
  if (!meshopt && !draco) return {};

  const std::size_t at = 20 + static_cast<std::size_t>((json_len + 3) & ~std::uint64_t{3});
  if (at + 8 <= glb.size()) {
    const std::uint64_t len = u32(glb, at);
    if (u32(glb, at + 4) == 0x004E4942u && at + 8 + len <= glb.size())
      g.bin.assign(glb.begin() + static_cast<std::ptrdiff_t>(at + 8),
                   glb.begin() + static_cast<std::ptrdiff_t>(at + 8 + len));
  }
  if (meshopt) decode_meshopt(g, source);
  if (draco) decode_draco(g, source);  // after meshopt: Draco's own view may have been one
  if (g.doc.contains("buffers") && g.doc["buffers"].is_array() && !g.doc["buffers"].empty() &&
      g.doc["buffers"][0].is_object() && !g.doc["buffers"][0].contains("uri"))
    g.doc["buffers"][0]["byteLength"] = g.bin.size();

  std::string text = g.doc.dump();
  while (text.size() % 4) text.push_back(' ');
  while (g.bin.size() % 4) g.bin.push_back(0);
  std::vector<std::uint8_t> out;
  out.reserve(28 + text.size() + g.bin.size());
  out.insert(out.end(), {'g', 'l', 'T', 'F'});
  put_u32(out, 2);
  put_u32(out, static_cast<std::uint32_t>(28 + text.size() + g.bin.size()));
  put_u32(out, static_cast<std::uint32_t>(text.size()));
  put_u32(out, 0x4E4F534Au);
  out.insert(out.end(), text.begin(), text.end());
  put_u32(out, static_cast<std::uint32_t>(g.bin.size()));
  put_u32(out, 0x004E4942u);
  out.insert(out.end(), g.bin.begin(), g.bin.end());
  return out;
}

}  // namespace fapstream
