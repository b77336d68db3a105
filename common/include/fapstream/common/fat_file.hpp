// FAT files: our compact binary (docs/formats.md) and MPEG-4 VRML FaceDefTables text.
#pragma once
#include <cstdint>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include "fapstream/common/fat.hpp"
#include "fapstream/common/mesh.hpp"

namespace fapstream {

inline constexpr std::uint32_t kFatFileVersion = 1;

// Binary layout (little-endian): "FATB", u32 version, u32 vertex_count, u32 table count,
// then per table: u16 fap, u16 mesh entries, u16 rigid entries, u16 reserved; per mesh entry:
// u32 border count, i32 borders[], u32 vertex count, u32 vertices[], f32 xyz displacements[];
// per rigid entry: u32 first, u32 count, f32 pivot[3], f32 axis[3], f32 angle_per_unit;
// then u32 CRC-32 (zlib) of everything before it.
std::vector<std::uint8_t> encode_fat(const Fat& fat, std::uint32_t vertex_count);
// Checks every count against the bytes left before allocating, then validate_fat().
// Throws Error("<source>: offset N: <reason>"). vertex_count_out receives the stored count.
Fat decode_fat(std::span<const std::uint8_t> bytes, std::string_view source,
               std::uint32_t* vertex_count_out = nullptr);
Fat read_fat(const std::string& path, std::uint32_t* vertex_count_out = nullptr);
void write_fat(const std::string& path, const Fat& fat, std::uint32_t vertex_count);  // atomic

// VRML97-style text: one FaceDefTables node per FAP with FaceDefMesh (coordIndex local to the
// sub-mesh's IndexedFaceSet, named by DEF) and FaceDefTransform (fieldId 1 = rotation) nodes.
std::string format_fat_vrml(const Fat& fat, const Mesh& mesh);

}  // namespace fapstream
