#include "fapstream/common/fat_file.hpp"

#include <zlib.h>

#include <algorithm>
#include <cctype>
#include <map>
#include <string>

#include "byte_io.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "text_util.hpp"

namespace fapstream {
namespace {

std::uint32_t crc_of(const std::uint8_t* p, std::size_t n) {
  uLong crc = crc32(0L, Z_NULL, 0);
  // zlib takes uInt lengths: feed large buffers in chunks.
  while (n > 0) {
    const uInt chunk = static_cast<uInt>(std::min<std::size_t>(n, 1u << 30));
    crc = crc32(crc, p, chunk);
    p += chunk;
    n -= chunk;
  }
  return static_cast<std::uint32_t>(crc);
}

// A VRML identifier: letters, digits, '_' ; not starting with a digit.
std::string vrml_name(const std::string& s) {
  std::string out = s.empty() ? std::string("unnamed") : s;
  for (char& c : out)
    if (!std::isalnum(static_cast<unsigned char>(c)) && c != '_') c = '_';
  if (std::isdigit(static_cast<unsigned char>(out[0]))) out.insert(out.begin(), '_');
  return out;
}

std::string vec(glm::vec3 v) {
  return text::fmt_float(v.x) + " " + text::fmt_float(v.y) + " " + text::fmt_float(v.z);
}

}  // namespace

std::vector<std::uint8_t> encode_fat(const Fat& fat, std::uint32_t vertex_count) {
  validate_fat(fat, vertex_count, "encode_fat");
  bytes::Writer w;
  w.raw("FATB");
  w.u32(kFatFileVersion);
  w.u32(vertex_count);
  w.u32(static_cast<std::uint32_t>(fat.tables.size()));
  for (const FatTable& t : fat.tables) {
    if (t.meshes.size() > 0xFFFF || t.rigids.size() > 0xFFFF)
      throw Error("encode_fat: FAP " + std::to_string(t.fap) + " has more than 65535 entries");
    w.u16(static_cast<std::uint16_t>(t.fap));
    w.u16(static_cast<std::uint16_t>(t.meshes.size()));
    w.u16(static_cast<std::uint16_t>(t.rigids.size()));
    w.u16(0);
    for (const FatMeshEntry& m : t.meshes) {
      w.u32(static_cast<std::uint32_t>(m.borders.size()));
      for (std::int32_t b : m.borders) w.i32(b);
      w.u32(static_cast<std::uint32_t>(m.vertices.size()));
      for (std::uint32_t v : m.vertices) w.u32(v);
      for (const glm::vec3& d : m.displacements) {
        w.f32(d.x);
        w.f32(d.y);
        w.f32(d.z);
      }
    }
    for (const FatRigidEntry& r : t.rigids) {
      w.u32(r.first_vertex);
      w.u32(r.vertex_count);
      for (int k = 0; k < 3; ++k) w.f32(r.pivot[k]);
      for (int k = 0; k < 3; ++k) w.f32(r.axis[k]);
      w.f32(r.angle_per_unit);
    }
  }
  w.u32(crc_of(w.out.data(), w.out.size()));
  return std::move(w.out);
}

Fat decode_fat(std::span<const std::uint8_t> data, std::string_view source,
               std::uint32_t* vertex_count_out) {
  if (data.size() < 20)
    fail_at_offset(source, 0,
                   "FAT file needs at least 20 bytes, has " + std::to_string(data.size()));
  if (std::string_view(reinterpret_cast<const char*>(data.data()), 4) != "FATB")
    fail_at_offset(source, 0, "not a fapstream FAT file (magic is not FATB)");
  // The CRC first: a damaged file is reported as damaged, not as whatever field it hit.
  const std::size_t body = data.size() - 4;
  const std::uint32_t stored = bytes::Reader(data.subspan(body), source).u32("CRC");
  const std::uint32_t actual = crc_of(data.data(), body);
  if (stored != actual) fail_at_offset(source, body, "CRC-32 mismatch (file damaged or truncated)");
  bytes::Reader r(data.first(body), source);
  r.u32("magic");
  const std::uint32_t version = r.u32("version");
  if (version != kFatFileVersion)
    r.fail(4, "FAT version " + std::to_string(version) + ", this reader knows " +
                  std::to_string(kFatFileVersion));
  const std::uint32_t vertex_count = r.u32("vertex count");
  const std::size_t tc_at = r.offset();
  const std::uint32_t table_count = r.u32("table count");
  if (table_count > r.left() / 8)
    r.fail(tc_at, std::to_string(table_count) + " tables cannot fit in the bytes left");
  Fat fat;
  fat.tables.reserve(table_count);
  for (std::uint32_t ti = 0; ti < table_count; ++ti) {
    FatTable t;
    const std::size_t at = r.offset();
    t.fap = r.u16("FAP number");
    const std::uint16_t nm = r.u16("mesh entry count");
    const std::uint16_t nr = r.u16("rigid entry count");
    if (r.u16("reserved") != 0) r.fail(at + 6, "reserved field is not 0");
    if (t.fap < 3 || t.fap > kNumFaps)
      r.fail(at, "FAP number " + std::to_string(t.fap) + " not in 3..68");
    // Smallest entries: mesh 8 bytes (two counts), rigid 36 bytes.
    if (std::uint64_t{nm} * 8 + std::uint64_t{nr} * 36 > r.left())
      r.fail(at + 2, "entry counts cannot fit in the bytes left");
    t.meshes.resize(nm);
    for (FatMeshEntry& m : t.meshes) {
      const std::size_t bat = r.offset();
      const std::uint32_t nb = r.u32("border count");
      if (nb > r.left() / 4)
        r.fail(bat, std::to_string(nb) + " borders cannot fit in the bytes left");
      if (nb < 2) r.fail(bat, "a mesh entry needs at least 2 borders, has " + std::to_string(nb));
      m.borders.resize(nb);
      for (auto& b : m.borders) b = r.i32("border");
      const std::size_t vat = r.offset();
      const std::uint32_t nv = r.u32("vertex count");
      const std::uint64_t intervals = nb - 1;
      // 4 bytes of index + 12 x intervals of displacement per vertex; nb < 2^30 here.
      const std::uint64_t per_vertex = 4 + 12 * intervals;
      if (nv > r.left() / per_vertex)
        r.fail(vat, std::to_string(nv) + " vertices cannot fit in the bytes left");
      m.vertices.resize(nv);
      for (auto& v : m.vertices) v = r.u32("vertex index");
      m.displacements.resize(std::size_t(nv) * intervals);
      for (auto& d : m.displacements) {
        d.x = r.f32("displacement");
        d.y = r.f32("displacement");
        d.z = r.f32("displacement");
      }
    }
    t.rigids.resize(nr);
    for (FatRigidEntry& e : t.rigids) {
      e.first_vertex = r.u32("rigid first vertex");
      e.vertex_count = r.u32("rigid vertex count");
      for (int k = 0; k < 3; ++k) e.pivot[k] = r.f32("pivot");
      for (int k = 0; k < 3; ++k) e.axis[k] = r.f32("axis");
      e.angle_per_unit = r.f32("angle");
    }
    fat.tables.push_back(std::move(t));
  }
  if (r.left() != 0)
    r.fail(r.offset(), std::to_string(r.left()) + " unexpected bytes before the CRC");
  // Semantic checks (border order, index range...) have no single offset: report them at the
  // start of the table section, without repeating the source name.
  try {
    validate_fat(fat, vertex_count, "");
  } catch (const Error& e) {
    std::string_view why = e.what();
    if (why.substr(0, 2) == ": ") why.remove_prefix(2);
    fail_at_offset(source, 16, why);
  }
  if (vertex_count_out) *vertex_count_out = vertex_count;
  return fat;
}

Fat read_fat(const std::string& path, std::uint32_t* vertex_count_out) {
  return decode_fat(read_binary_file(path), path, vertex_count_out);
}

void write_fat(const std::string& path, const Fat& fat, std::uint32_t vertex_count) {
  write_file_atomic(path, encode_fat(fat, vertex_count));
}

std::string format_fat_vrml(const Fat& fat, const Mesh& mesh) {
  validate_fat(fat, mesh.positions.size(), "format_fat_vrml");
  std::string out;
  auto sub_name = [&](int s) {
    return vrml_name(mesh.submeshes[static_cast<std::size_t>(s)].name);
  };
  for (const FatTable& t : fat.tables) {
    out += "FaceDefTables {\n  fapID " + std::to_string(t.fap) + "\n  highLevelSelect 1\n";
    out += "  faceDefMesh [\n";
    for (const FatMeshEntry& m : t.meshes) {
      // coordIndex is local to one IndexedFaceSet: split the entry per sub-mesh, in sub-mesh order.
      std::map<int, std::vector<std::size_t>> by_sub;
      for (std::size_t i = 0; i < m.vertices.size(); ++i)
        by_sub[mesh.submesh_of_vertex(m.vertices[i])].push_back(i);
      const std::size_t n = m.intervals();
      for (const auto& [s, slots] : by_sub) {
        if (s < 0) throw Error("format_fat_vrml: FAT vertex outside every sub-mesh");
        const std::uint32_t base = mesh.submeshes[static_cast<std::size_t>(s)].first_vertex;
        out += "    FaceDefMesh {\n      faceSceneGraphNode USE " + sub_name(s) +
               "\n      intervalBorders [";
        // Two appends rather than out += " " + std::to_string(...): GCC 12 at -O3 reports a
        // false -Wrestrict inside that operator+ (issue #13).
        for (const std::int32_t b : m.borders) {
          out += ' ';
          out += std::to_string(b);
        }
        out += " ]\n      coordIndex [";
        for (std::size_t i : slots) {
          out += ' ';
          out += std::to_string(m.vertices[i] - base);
        }
        out += " ]\n      displacements [";
        bool first = true;
        for (std::size_t i : slots)
          for (std::size_t k = 0; k < n; ++k) {
            out += (first ? " " : ", ") + vec(m.displacements[i * n + k]);
            first = false;
          }
        out += " ]\n    }\n";
      }
    }
    out += "  ]\n  faceDefTransform [\n";
    for (const FatRigidEntry& r : t.rigids) {
      // One FaceDefTransform per sub-mesh the range touches.
      const std::uint64_t end = std::uint64_t{r.first_vertex} + r.vertex_count;
      for (std::size_t s = 0; s < mesh.submeshes.size(); ++s) {
        const SubMesh& sm = mesh.submeshes[s];
        if (sm.vertex_count == 0 || sm.first_vertex >= end ||
            sm.first_vertex + std::uint64_t{sm.vertex_count} <= r.first_vertex)
          continue;
        out += "    FaceDefTransform {\n      faceSceneGraphNode USE " +
               sub_name(static_cast<int>(s)) + "\n      fieldId 1\n      rotationDef " +
               vec(r.axis) + " " + text::fmt_float(r.angle_per_unit) +
               "\n      # rotation centre (Transform.center): " + vec(r.pivot) + "\n    }\n";
      }
    }
    out += "  ]\n}\n";
  }
  return out;
}

}  // namespace fapstream
