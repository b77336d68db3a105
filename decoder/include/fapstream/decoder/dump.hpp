// Per-frame file dumps without OpenGL: OBJ, binary PLY, and PNG encoding of a finished image.
#pragma once
#include <cstdint>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <vector>

#include <glm/vec3.hpp>

#include "fapstream/common/mesh.hpp"
#include "fapstream/decoder/sink.hpp"

namespace fapstream {

// "DIR/frame_000042.ext" (six digits, more when the number needs them).
std::string dump_frame_path(const std::string& dir, std::uint64_t index, std::string_view ext);

// Binary little-endian PLY 1.0: "vertex" with float x y z nx ny nz (normals omitted when
// `normals` is empty), "face" with uchar count + uint vertex_indices, in the mesh's vertex
// and triangle order. positions (and normals if given) have mesh.vertex_count() elements;
// throws Error otherwise. Sub-mesh names go into "comment submesh <name> <first_vertex>
// <vertex_count> <first_triangle> <triangle_count>" header lines.
std::vector<std::uint8_t> encode_ply(const Mesh& mesh, std::span<const glm::vec3> positions,
                                     std::span<const glm::vec3> normals = {});
void write_ply(const std::string& path, const Mesh& mesh, std::span<const glm::vec3> positions,
               std::span<const glm::vec3> normals = {});  // atomic

// PNG (RGB, 8 bits) of `rgb` = width x height x 3 bytes, top row first, via stb_image_write
// into memory. Throws Error when the encoder fails or the size disagrees.
std::vector<std::uint8_t> encode_png(int width, int height, std::span<const std::uint8_t> rgb);

// A sink writing DIR/frame_NNNNNN.obj or .ply (format "obj" or "ply"), one per frame,
// numbered 0, 1, ... in arrival order, each written atomically (temp + rename). begin()
// creates DIR. Throws Error for another format.
std::unique_ptr<FrameSink> make_mesh_dump_sink(const std::string& dir, std::string_view format);

}  // namespace fapstream
