// EXT_meshopt_compression: every compressed buffer view is decoded with meshoptimizer into the
// BIN chunk and the extension removed (tinygltf 2.7 knows nothing of it and refuses its fallback
// buffer). The decoded bytes are what a renderer would upload; KHR_mesh_quantization accessors
// that point at them are read by the ordinary accessor code.
#include <algorithm>
#include <cstdint>
#include <cstring>
#include <string>
#include <vector>

#include <meshoptimizer.h>

#include "fapstream/common/error.hpp"
#include "gltf_compression.hpp"

namespace fapstream {
namespace {

[[noreturn]] void fail(const std::string& source, const std::string& why) {
  throw Error(source + ": " + why);
}

std::uint64_t number(const nlohmann::json& o, const char* key, const std::string& where,
                     const std::string& source, std::uint64_t fallback = UINT64_MAX) {
  const auto it = o.find(key);
  if (it == o.end()) {
    if (fallback != UINT64_MAX) return fallback;
    fail(source, where + ": EXT_meshopt_compression lacks '" + key + "'");
  }
  if (!it->is_number_unsigned())
    fail(source, where + ": EXT_meshopt_compression '" + key + "' is not an unsigned integer");
  return it->get<std::uint64_t>();
}

}  // namespace

void decode_meshopt(Glb& glb, const std::string& source) {
  nlohmann::json& doc = glb.doc;
  // Compressed streams are read from the BIN chunk as it came; decoded views are appended.
  const std::vector<std::uint8_t> original = glb.bin;
  const std::span<const std::uint8_t> bin(original);
  std::vector<std::uint8_t>& out_bin = glb.bin;

  nlohmann::json& views = doc["bufferViews"];
  nlohmann::json& buffers = doc["buffers"];
  if (!views.is_array() || !buffers.is_array() || buffers.empty())
    fail(source, "EXT_meshopt_compression used but no bufferViews/buffers");
  for (std::size_t i = 0; i < views.size(); ++i) {
    nlohmann::json& v = views[i];
    const std::string where = "bufferView " + std::to_string(i);
    if (!v.is_object() || !v.contains("extensions") ||
        !v["extensions"].contains("EXT_meshopt_compression"))
      continue;
    const nlohmann::json& e = v["extensions"]["EXT_meshopt_compression"];
    if (!e.is_object()) fail(source, where + ": EXT_meshopt_compression is not an object");
    const std::uint64_t buf = number(e, "buffer", where, source);
    if (buf != 0 || buffers[0].contains("uri"))
      fail(source, where + ": compressed data outside the GLB's BIN chunk is not supported");
    const std::uint64_t off = number(e, "byteOffset", where, source, 0);
    const std::uint64_t len = number(e, "byteLength", where, source);
    const std::uint64_t stride = number(e, "byteStride", where, source);
    const std::uint64_t count = number(e, "count", where, source);
    if (off > bin.size() || len > bin.size() - off)
      fail(source, where + ": compressed bytes beyond the BIN chunk");
    const std::string mode = e.value("mode", std::string());
    const std::string filter = e.value("filter", std::string("NONE"));
    if (stride == 0 || stride > 256 || count > (std::uint64_t{1} << 32))
      fail(source, where + ": byteStride " + std::to_string(stride) + " or count " +
                       std::to_string(count) + " out of range");
    const std::uint64_t size = stride * count;
    if (glb.bin.size() + size > glb.max_bytes)
      fail(source,
           "meshopt data decodes to more than " + std::to_string(glb.max_bytes >> 20) + " MiB");
    std::vector<std::uint8_t> dst(static_cast<std::size_t>(size));
    const unsigned char* src = bin.data() + off;
    int rc = -1;
    if (mode == "ATTRIBUTES") {
      if (stride % 4 != 0) fail(source, where + ": ATTRIBUTES byteStride must be a multiple of 4");
      rc = meshopt_decodeVertexBuffer(dst.data(), count, stride, src, len);
    } else if (mode == "TRIANGLES" || mode == "INDICES") {
      if (stride != 2 && stride != 4) fail(source, where + ": index byteStride must be 2 or 4");
      if (mode == "TRIANGLES" && count % 3 != 0)
        fail(source, where + ": TRIANGLES count is not a multiple of 3");
      rc = mode == "TRIANGLES" ? meshopt_decodeIndexBuffer(dst.data(), count, stride, src, len)
                               : meshopt_decodeIndexSequence(dst.data(), count, stride, src, len);
    } else {
      fail(source, where + ": unknown EXT_meshopt_compression mode '" + mode + "'");
    }
    if (rc != 0) fail(source, where + ": corrupt meshopt data (" + mode + ")");
    if (filter == "OCTAHEDRAL") {
      if (stride != 4 && stride != 8) fail(source, where + ": OCTAHEDRAL needs byteStride 4 or 8");
      meshopt_decodeFilterOct(dst.data(), count, stride);
    } else if (filter == "QUATERNION") {
      if (stride != 8) fail(source, where + ": QUATERNION needs byteStride 8");
      meshopt_decodeFilterQuat(dst.data(), count, stride);
    } else if (filter == "EXPONENTIAL") {
      meshopt_decodeFilterExp(dst.data(), count, stride);
    } else if (filter != "NONE") {
      fail(source, where + ": unknown EXT_meshopt_compression filter '" + filter + "'");
    }
    while (out_bin.size() % 4) out_bin.push_back(0);
    v["buffer"] = 0;
    v["byteOffset"] = out_bin.size();
    v["byteLength"] = size;
    if (mode == "ATTRIBUTES")
      v["byteStride"] = stride;
    else
      v.erase("byteStride");
    v["extensions"].erase("EXT_meshopt_compression");
    if (v["extensions"].empty()) v.erase("extensions");
    out_bin.insert(out_bin.end(), dst.begin(), dst.end());
  }

  // Fallback buffers no view uses any more are dropped, the others renumbered.
  std::vector<std::int64_t> renumber(buffers.size(), -1);
  std::vector<char> used(buffers.size(), 0);
  used[0] = 1;
  for (const nlohmann::json& v : views)
    if (v.is_object() && v.contains("buffer") && v["buffer"].is_number_unsigned() &&
        v["buffer"].get<std::uint64_t>() < buffers.size())
      used[v["buffer"].get<std::size_t>()] = 1;
  nlohmann::json kept = nlohmann::json::array();
  for (std::size_t b = 0; b < buffers.size(); ++b)
    if (used[b]) {
      renumber[b] = static_cast<std::int64_t>(kept.size());
      kept.push_back(buffers[b]);
    }
  for (nlohmann::json& v : views)
    if (v.is_object() && v.contains("buffer") && v["buffer"].is_number_unsigned() &&
        v["buffer"].get<std::uint64_t>() < buffers.size())
      v["buffer"] = renumber[v["buffer"].get<std::size_t>()];

  buffers = kept;
  gltf_erase_extension(doc, "extensionsUsed", "EXT_meshopt_compression");
  gltf_erase_extension(doc, "extensionsRequired", "EXT_meshopt_compression");
}

}  // namespace fapstream
