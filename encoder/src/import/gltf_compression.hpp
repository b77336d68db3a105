// glTF mesh compression the importer decodes before tinygltf reads the file (import/gltf.cpp):
// EXT_meshopt_compression (meshoptimizer) and KHR_draco_mesh_compression (Draco). Debian's
// tinygltf 2.7 is built without its Draco hook, refuses meshopt's fallback buffer and Draco's
// accessors without a bufferView, so a compressed GLB is rewritten as a plain one first.
#pragma once
#include <cstdint>
#include <span>
#include <string>
#include <vector>

#include <nlohmann/json.hpp>

namespace fapstream {

// Bytes a compressed file may decode to in all (a bound for untrusted input): at most
// kMaxDecodedGltfBytes, and at most kMaxGltfExpansion times the file's size (real files
// expand 5-10x; a few kilobytes never ask for hundreds of megabytes), but always 16 MiB.
inline constexpr std::uint64_t kMaxDecodedGltfBytes = std::uint64_t{512} << 20;
inline constexpr std::uint64_t kMaxGltfExpansion = 64;

// A GLB taken apart: its JSON and its BIN chunk (buffer 0).
struct Glb {
  nlohmann::json doc;
  std::vector<std::uint8_t> bin;
  std::uint64_t max_bytes = kMaxDecodedGltfBytes;  // bound on bin.size() while decoding
};

// A GLB using EXT_meshopt_compression and/or KHR_draco_mesh_compression, rewritten as a plain
// GLB: compressed views and primitives decoded into the BIN chunk as ordinary accessors,
// fallback buffers dropped, the extensions removed from extensionsUsed/Required. Returns an
// empty vector for bytes that are not a GLB or use neither extension. Throws
// Error("<source>: <reason>") for a malformed container, compressed data outside the BIN
// chunk, corrupt data, or more decoded bytes than the bound above.
std::vector<std::uint8_t> decode_compressed_glb(std::span<const std::uint8_t> glb,
                                                const std::string& source);

// The two decoders (gltf_meshopt.cpp, gltf_draco.cpp), on a GLB taken apart.
void decode_meshopt(Glb& glb, const std::string& source);
void decode_draco(Glb& glb, const std::string& source);

// Whether `doc`'s extensionsUsed names `ext`; removes `ext` from the array `key`.
bool gltf_uses(const nlohmann::json& doc, const char* ext);
void gltf_erase_extension(nlohmann::json& doc, const char* key, const char* ext);

}  // namespace fapstream
