// KHR_draco_mesh_compression: each compressed primitive is decoded with Debian's Draco library
// and its accessors pointed at plain views appended to the BIN chunk (float attributes, uint16
// joints, uint32 indices). Morph targets stay as they are: plain accessors in the vertex order
// the Draco encoder kept (glTF requires it to keep that order when targets exist).
#include <cstdint>
#include <cstring>
#include <memory>
#include <string>
#include <vector>

#include <draco/compression/decode.h>

#include "fapstream/common/error.hpp"
#include "gltf_compression.hpp"

namespace fapstream {
namespace {

using nlohmann::json;

[[noreturn]] void fail(const std::string& source, const std::string& why) {
  throw Error(source + ": " + why);
}

int components(const std::string& type) {
  if (type == "SCALAR") return 1;
  if (type == "VEC2") return 2;
  if (type == "VEC3") return 3;
  if (type == "VEC4") return 4;
  return 0;
}

// Appends `bytes` to the BIN chunk as a new view; returns the view's index.
std::size_t add_view(Glb& g, const std::vector<std::uint8_t>& bytes) {
  while (g.bin.size() % 4) g.bin.push_back(0);
  json view = {{"buffer", 0}, {"byteOffset", g.bin.size()}, {"byteLength", bytes.size()}};
  g.bin.insert(g.bin.end(), bytes.begin(), bytes.end());
  g.doc["bufferViews"].push_back(view);
  return g.doc["bufferViews"].size() - 1;
}

json* index_into(json& arr, const json& idx) {
  if (!arr.is_array() || !idx.is_number_unsigned() || idx.get<std::uint64_t>() >= arr.size())
    return nullptr;
  return &arr[idx.get<std::size_t>()];
}

}  // namespace

void decode_draco(Glb& g, const std::string& source) {
  json& doc = g.doc;
  if (!doc.contains("meshes") || !doc["meshes"].is_array()) return;
  if (!doc.contains("bufferViews")) doc["bufferViews"] = json::array();
  json& accessors = doc["accessors"];
  const bool bin_is_buffer0 = doc.contains("buffers") && doc["buffers"].is_array() &&
                              !doc["buffers"].empty() && doc["buffers"][0].is_object() &&
                              !doc["buffers"][0].contains("uri");
  for (std::size_t mi = 0; mi < doc["meshes"].size(); ++mi) {
    json& mesh_json = doc["meshes"][mi];
    if (!mesh_json.is_object() || !mesh_json.contains("primitives") ||
        !mesh_json["primitives"].is_array())
      continue;
    for (std::size_t pi = 0; pi < mesh_json["primitives"].size(); ++pi) {
      json& p = mesh_json["primitives"][pi];
      if (!p.is_object() || !p.contains("extensions") || !p["extensions"].is_object() ||
          !p["extensions"].contains("KHR_draco_mesh_compression"))
        continue;
      const std::string where = "mesh " + std::to_string(mi) + " primitive " + std::to_string(pi) +
                                ": KHR_draco_mesh_compression";
      const json& e = p["extensions"]["KHR_draco_mesh_compression"];
      if (!e.is_object() || !e.contains("bufferView") || !e.contains("attributes") ||
          !e["attributes"].is_object())
        fail(source, where + " lacks bufferView/attributes");
      const json* view = index_into(doc["bufferViews"], e["bufferView"]);
      if (!view || !view->is_object()) fail(source, where + ": its bufferView does not exist");
      const std::uint64_t buf = view->value("buffer", std::uint64_t{1});
      const std::uint64_t off = view->value("byteOffset", std::uint64_t{0});
      const std::uint64_t len = view->value("byteLength", std::uint64_t{0});
      if (buf != 0 || !bin_is_buffer0)
        fail(source, where + ": data outside the GLB's BIN chunk is not supported");
      if (off > g.bin.size() || len > g.bin.size() - off)
        fail(source, where + ": data beyond the BIN chunk");

      draco::DecoderBuffer db;
      db.Init(reinterpret_cast<const char*>(g.bin.data() + off), len);
      draco::Decoder decoder;
      auto decoded = decoder.DecodeMeshFromBuffer(&db);
      if (!decoded.ok())
        fail(source, where + ": corrupt Draco data (" + decoded.status().error_msg_string() + ")");
      const std::unique_ptr<draco::Mesh> mesh = std::move(decoded).value();
      const std::size_t points = mesh->num_points();

      for (const auto& [name, id] : e["attributes"].items()) {
        if (!p.contains("attributes") || !p["attributes"].contains(name))
          fail(source, where + ": attribute " + name + " is not in the primitive");
        json* acc = index_into(accessors, p["attributes"][name]);
        if (!acc || !acc->is_object())
          fail(source, where + ": attribute " + name + " has no accessor");
        if (!id.is_number_unsigned() || id.get<std::uint64_t>() > 0xffffffffu)
          fail(source, where + ": attribute " + name + " has a bad Draco id");
        const draco::PointAttribute* pa =
            mesh->GetAttributeByUniqueId(static_cast<std::uint32_t>(id.get<std::uint64_t>()));
        if (!pa) fail(source, where + ": attribute " + name + " is not in the Draco data");
        const int comps = components(acc->value("type", std::string()));
        if (acc->value("count", std::uint64_t{0}) != points || comps < 1 ||
            pa->num_components() != comps)
          fail(source, where + ": attribute " + name + " has " + std::to_string(points) +
                           " points x " + std::to_string(pa->num_components()) +
                           " components, its accessor says otherwise");
        const bool joints = name.rfind("JOINTS_", 0) == 0;
        const std::size_t elem = joints ? 2 : 4;
        const std::size_t bytes = points * static_cast<std::size_t>(comps) * elem;
        if (g.bin.size() + bytes > g.max_bytes)
          fail(source,
               "Draco data decodes to more than " + std::to_string(g.max_bytes >> 20) + " MiB");
        std::vector<std::uint8_t> out(bytes);
        for (std::size_t i = 0; i < points; ++i) {
          const auto vi = pa->mapped_index(draco::PointIndex(static_cast<std::uint32_t>(i)));
          std::uint8_t* dst = out.data() + i * static_cast<std::size_t>(comps) * elem;
          bool ok = false;
          if (joints) {
            std::uint16_t v[4] = {};
            ok = pa->ConvertValue<std::uint16_t>(vi, static_cast<std::int8_t>(comps), v);
            std::memcpy(dst, v, static_cast<std::size_t>(comps) * 2);
          } else {
            // Normalised integer attributes (quantised UVs, colours) convert to [0, 1] / [-1, 1].
            float v[4] = {};
            ok = pa->ConvertValue<float>(vi, static_cast<std::int8_t>(comps), v);
            std::memcpy(dst, v, static_cast<std::size_t>(comps) * 4);
          }
          if (!ok) fail(source, where + ": attribute " + name + " does not convert");
        }
        (*acc)["bufferView"] = add_view(g, out);
        (*acc)["byteOffset"] = 0;
        (*acc)["componentType"] = joints ? 5123 : 5126;  // UNSIGNED_SHORT : FLOAT
        acc->erase("normalized");
        acc->erase("sparse");
      }
      if (p.contains("indices")) {
        json* acc = index_into(accessors, p["indices"]);
        if (!acc || !acc->is_object())
          fail(source, where + ": its indices accessor does not exist");
        const std::size_t faces = mesh->num_faces();
        if (acc->value("count", std::uint64_t{0}) != 3 * faces)
          fail(source, where + ": " + std::to_string(faces) +
                           " triangles, the indices accessor says otherwise");
        if (g.bin.size() + faces * 12 > g.max_bytes)
          fail(source,
               "Draco data decodes to more than " + std::to_string(g.max_bytes >> 20) + " MiB");
        std::vector<std::uint8_t> out(faces * 12);
        for (std::size_t f = 0; f < faces; ++f) {
          const draco::Mesh::Face& face =
              mesh->face(draco::FaceIndex(static_cast<std::uint32_t>(f)));
          for (std::size_t k = 0; k < 3; ++k) {
            const std::uint32_t idx = face[k].value();
            std::memcpy(out.data() + (f * 3 + k) * 4, &idx, 4);
          }
        }
        (*acc)["bufferView"] = add_view(g, out);
        (*acc)["byteOffset"] = 0;
        (*acc)["componentType"] = 5125;  // UNSIGNED_INT
      }
      p["extensions"].erase("KHR_draco_mesh_compression");
      if (p["extensions"].empty()) p.erase("extensions");
    }
  }
  gltf_erase_extension(doc, "extensionsUsed", "KHR_draco_mesh_compression");
  gltf_erase_extension(doc, "extensionsRequired", "KHR_draco_mesh_compression");
}

}  // namespace fapstream
