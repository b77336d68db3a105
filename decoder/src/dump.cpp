#include "fapstream/decoder/dump.hpp"

#include <cstdio>
#include <cstring>
#include <string>

#include <stb_image_write.h>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"

namespace fapstream {
namespace {

void put_u32(std::vector<std::uint8_t>& out, std::uint32_t v) {
  for (int i = 0; i < 4; ++i) out.push_back(static_cast<std::uint8_t>(v >> (8 * i)));
}
void put_f32(std::vector<std::uint8_t>& out, float f) {
  std::uint32_t v;
  std::memcpy(&v, &f, 4);
  put_u32(out, v);  // explicit byte order: the file is little-endian on any host
}

class MeshDumpSink final : public FrameSink {
 public:
  MeshDumpSink(std::string dir, bool ply) : dir_(std::move(dir)), ply_(ply) {}
  void begin(const FaceModel& model, double /*fps*/) override {
    make_dirs(dir_);
    mesh_ = &model.mesh;
  }
  bool frame(const FrameStats& /*stats*/, std::span<const glm::vec3> positions,
             std::span<const glm::vec3> normals) override {
    if (!mesh_) throw Error("dump: frame() before begin()");
    const std::string path = dump_frame_path(dir_, done_, ply_ ? "ply" : "obj");
    if (ply_) {
      write_ply(path, *mesh_, positions, normals);
    } else {
      if (positions.size() != mesh_->positions.size())
        throw Error(path + ": " + std::to_string(positions.size()) + " positions for a mesh of " +
                    std::to_string(mesh_->positions.size()) + " vertices");
      write_obj(path, *mesh_, positions);
    }
    ++done_;
    return true;
  }
  void end() override {}
  std::uint64_t frames_done() const override { return done_; }

 private:
  std::string dir_;
  bool ply_;
  const Mesh* mesh_ = nullptr;
  std::uint64_t done_ = 0;
};

}  // namespace

std::string dump_frame_path(const std::string& dir, std::uint64_t index, std::string_view ext) {
  char name[48];
  std::snprintf(name, sizeof name, "frame_%06llu.", static_cast<unsigned long long>(index));
  std::string path = dir;
  if (!path.empty() && path.back() != '/') path += '/';
  path += name;
  path += ext;
  return path;
}

std::vector<std::uint8_t> encode_ply(const Mesh& mesh, std::span<const glm::vec3> positions,
                                     std::span<const glm::vec3> normals) {
  const std::size_t n = mesh.positions.size();
  if (positions.size() != n || (!normals.empty() && normals.size() != n))
    throw Error("PLY: " + std::to_string(positions.size()) + " positions / " +
                std::to_string(normals.size()) + " normals for a mesh of " + std::to_string(n) +
                " vertices");
  std::string header = "ply\nformat binary_little_endian 1.0\ncomment fapstream decoder frame\n";
  for (const SubMesh& s : mesh.submeshes) {
    header += "comment submesh " + (s.name.empty() ? std::string("unnamed") : s.name) + " " +
              std::to_string(s.first_vertex) + " " + std::to_string(s.vertex_count) + " " +
              std::to_string(s.first_triangle) + " " + std::to_string(s.triangle_count) + "\n";
  }
  header += "element vertex " + std::to_string(n) + "\n";
  header += "property float x\nproperty float y\nproperty float z\n";
  if (!normals.empty()) header += "property float nx\nproperty float ny\nproperty float nz\n";
  header += "element face " + std::to_string(mesh.triangles.size()) + "\n";
  header += "property list uchar uint vertex_indices\nend_header\n";

  std::vector<std::uint8_t> out(header.begin(), header.end());
  out.reserve(out.size() + n * (normals.empty() ? 12 : 24) + mesh.triangles.size() * 13);
  for (std::size_t v = 0; v < n; ++v) {
    put_f32(out, positions[v].x);
    put_f32(out, positions[v].y);
    put_f32(out, positions[v].z);
    if (!normals.empty()) {
      put_f32(out, normals[v].x);
      put_f32(out, normals[v].y);
      put_f32(out, normals[v].z);
    }
  }
  for (const Triangle& t : mesh.triangles) {
    out.push_back(3);
    for (std::uint32_t i : t) put_u32(out, i);
  }
  return out;
}

void write_ply(const std::string& path, const Mesh& mesh, std::span<const glm::vec3> positions,
               std::span<const glm::vec3> normals) {
  write_file_atomic(path, encode_ply(mesh, positions, normals));
}

std::vector<std::uint8_t> encode_png(int width, int height, std::span<const std::uint8_t> rgb) {
  if (width <= 0 || height <= 0 ||
      rgb.size() != static_cast<std::size_t>(width) * static_cast<std::size_t>(height) * 3)
    throw Error("PNG: pixel buffer size disagrees with " + std::to_string(width) + "x" +
                std::to_string(height));
  std::vector<std::uint8_t> png;
  auto sink = [](void* ctx, void* data, int size) {
    auto* out = static_cast<std::vector<std::uint8_t>*>(ctx);
    const auto* bytes = static_cast<const std::uint8_t*>(data);
    out->insert(out->end(), bytes, bytes + size);
  };
  if (!stbi_write_png_to_func(sink, &png, width, height, 3, rgb.data(), width * 3) || png.empty())
    throw Error("PNG: stb_image_write failed");
  return png;
}

std::unique_ptr<FrameSink> make_mesh_dump_sink(const std::string& dir, std::string_view format) {
  if (format == "obj") return std::make_unique<MeshDumpSink>(dir, false);
  if (format == "ply") return std::make_unique<MeshDumpSink>(dir, true);
  throw Error("--format '" + std::string(format) + "': expected png, obj or ply");
}

}  // namespace fapstream
