// glTF 2.0 importer: merges every primitive of the scene into one vertex array and samples
// morph weights, skins and node TRS animation into world-space frames.
#include <algorithm>
#include <cmath>
#include <cstring>
#include <filesystem>
#include <map>
#include <span>
#include <string>
#include <vector>

#include <tiny_gltf.h>
#include <glm/gtc/matrix_transform.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/gtc/type_precision.hpp>
#include <glm/gtc/type_ptr.hpp>
#include <glm/mat4x4.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/progress.hpp"
#include "fapstream/encoder/arkit.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"
#include "gltf_compression.hpp"

namespace fapstream {
namespace {

[[noreturn]] void fail(const std::string& path, const std::string& reason) {
  throw Error(path + ": " + reason);
}

// Reads accessor `index` as `count` x `comps` floats (normalised integers scaled per the
// spec, plain integers converted). Every byte range is checked before it is read, since
// tinygltf does not check accessor bounds against the buffers.
std::vector<float> read_accessor(const tinygltf::Model& m, int index, int comps,
                                 const std::string& path, const char* what) {
  if (index < 0 || static_cast<std::size_t>(index) >= m.accessors.size())
    fail(path, std::string(what) + ": accessor " + std::to_string(index) + " does not exist");
  const tinygltf::Accessor& a = m.accessors[static_cast<std::size_t>(index)];
  const int nc = tinygltf::GetNumComponentsInType(static_cast<std::uint32_t>(a.type));
  const int cs = tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(a.componentType));
  const std::string where = std::string(what) + " (accessor " + std::to_string(index) + ")";
  if (nc != comps)
    fail(path,
         where + ": has " + std::to_string(nc) + " components, expected " + std::to_string(comps));
  if (cs <= 0) fail(path, where + ": bad component type");
  if (a.count > (std::size_t{1} << 28)) fail(path, where + ": count too large");
  std::vector<float> out(a.count * static_cast<std::size_t>(comps), 0.f);

  auto convert = [&](const std::uint8_t* p, int type, bool normalized) -> float {
    switch (type) {
      case TINYGLTF_COMPONENT_TYPE_FLOAT: {
        float f;
        std::memcpy(&f, p, 4);
        return f;
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_BYTE:
        return normalized ? *p / 255.f : *p;
      case TINYGLTF_COMPONENT_TYPE_BYTE: {
        const auto v = static_cast<std::int8_t>(*p);
        return normalized ? std::max(v / 127.f, -1.f) : static_cast<float>(v);
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_SHORT: {
        std::uint16_t v;
        std::memcpy(&v, p, 2);
        return normalized ? v / 65535.f : v;
      }
      case TINYGLTF_COMPONENT_TYPE_SHORT: {
        std::int16_t v;
        std::memcpy(&v, p, 2);
        return normalized ? std::max(v / 32767.f, -1.f) : static_cast<float>(v);
      }
      case TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT: {
        std::uint32_t v;
        std::memcpy(&v, p, 4);
        return static_cast<float>(v);
      }
      default:
        fail(path, where + ": unsupported component type " + std::to_string(type));
    }
  };
  // Reads `n` elements of `nc` components from a buffer view into dst rows given by `row`.
  auto read_view = [&](int view, std::size_t offset, std::size_t n, int type, int ncomp,
                       bool normalized, std::size_t stride_hint, auto&& store) {
    if (view < 0 || static_cast<std::size_t>(view) >= m.bufferViews.size())
      fail(path, where + ": buffer view " + std::to_string(view) + " does not exist");
    const tinygltf::BufferView& bv = m.bufferViews[static_cast<std::size_t>(view)];
    if (bv.buffer < 0 || static_cast<std::size_t>(bv.buffer) >= m.buffers.size())
      fail(path, where + ": buffer " + std::to_string(bv.buffer) + " does not exist");
    const auto& buf = m.buffers[static_cast<std::size_t>(bv.buffer)].data;
    const int csize = tinygltf::GetComponentSizeInBytes(static_cast<std::uint32_t>(type));
    if (csize <= 0) fail(path, where + ": bad component type");
    const std::size_t elem = static_cast<std::size_t>(csize) * static_cast<std::size_t>(ncomp);
    const std::size_t stride = bv.byteStride ? bv.byteStride : (stride_hint ? stride_hint : elem);
    if (n == 0) return;
    const std::size_t need = offset + (n - 1) * stride + elem;
    if (bv.byteOffset > buf.size() || bv.byteLength > buf.size() - bv.byteOffset ||
        need > bv.byteLength || need < offset)
      fail(path, where + ": reads past its buffer view");
    const std::uint8_t* base = buf.data() + bv.byteOffset + offset;
    for (std::size_t i = 0; i < n; ++i)
      for (int c = 0; c < ncomp; ++c)
        store(i, c,
              convert(base + i * stride + static_cast<std::size_t>(c * csize), type, normalized));
  };
  if (a.bufferView >= 0) {
    read_view(a.bufferView, a.byteOffset, a.count, a.componentType, nc, a.normalized, 0,
              [&](std::size_t i, int c, float v) {
                out[i * static_cast<std::size_t>(comps) + static_cast<std::size_t>(c)] = v;
              });
  }
  if (a.sparse.isSparse) {
    const std::size_t n = static_cast<std::size_t>(std::max(a.sparse.count, 0));
    std::vector<std::size_t> idx(n);
    read_view(a.sparse.indices.bufferView,
              static_cast<std::size_t>(std::max(a.sparse.indices.byteOffset, 0)), n,
              a.sparse.indices.componentType, 1, false, 0,
              [&](std::size_t i, int, float v) { idx[i] = static_cast<std::size_t>(v); });
    for (std::size_t i : idx)
      if (i >= a.count) fail(path, where + ": sparse index " + std::to_string(i) + " out of range");
    read_view(a.sparse.values.bufferView,
              static_cast<std::size_t>(std::max(a.sparse.values.byteOffset, 0)), n, a.componentType,
              nc, a.normalized, 0, [&](std::size_t i, int c, float v) {
                out[idx[i] * static_cast<std::size_t>(comps) + static_cast<std::size_t>(c)] = v;
              });
  }
  return out;
}

struct Trs {
  glm::vec3 t{0.f};
  glm::quat r{1.f, 0.f, 0.f, 0.f};
  glm::vec3 s{1.f};
  bool has_matrix = false;
  glm::mat4 matrix{1.f};
  glm::mat4 local() const {
    if (has_matrix) return matrix;
    return glm::translate(glm::mat4(1.f), t) * glm::mat4_cast(r) * glm::scale(glm::mat4(1.f), s);
  }
};

struct Channel {
  int node = -1;
  enum Path { kT, kR, kS, kW } target = kT;
  enum Interp { kLinear, kStep, kCubic } interp = kLinear;
  std::vector<float> times;
  std::vector<float> values;  // per key: comps (x3 for cubic: in, value, out)
  int comps = 3;
};

// Samples a channel at time t into out[comps].
void sample_channel(const Channel& ch, float t, float* out) {
  const std::size_t n = ch.times.size();
  const std::size_t c = static_cast<std::size_t>(ch.comps);
  const std::size_t per_key = ch.interp == Channel::kCubic ? 3 * c : c;
  const std::size_t vofs = ch.interp == Channel::kCubic ? c : 0;
  auto value = [&](std::size_t k, std::size_t j) { return ch.values[k * per_key + vofs + j]; };
  if (t <= ch.times.front() || n == 1) {
    for (std::size_t j = 0; j < c; ++j) out[j] = value(0, j);
    return;
  }
  if (t >= ch.times.back()) {
    for (std::size_t j = 0; j < c; ++j) out[j] = value(n - 1, j);
    return;
  }
  const std::size_t k1 = static_cast<std::size_t>(
      std::upper_bound(ch.times.begin(), ch.times.end(), t) - ch.times.begin());
  const std::size_t k0 = k1 - 1;
  const float dt = ch.times[k1] - ch.times[k0];
  const float u = dt > 0 ? (t - ch.times[k0]) / dt : 0.f;
  if (ch.interp == Channel::kStep) {
    for (std::size_t j = 0; j < c; ++j) out[j] = value(k0, j);
    return;
  }
  if (ch.interp == Channel::kCubic) {
    const float u2 = u * u, u3 = u2 * u;
    for (std::size_t j = 0; j < c; ++j) {
      const float p0 = value(k0, j), p1 = value(k1, j);
      const float m0 = ch.values[k0 * per_key + 2 * c + j] * dt;  // out-tangent of k0
      const float m1 = ch.values[k1 * per_key + j] * dt;          // in-tangent of k1
      out[j] = (2 * u3 - 3 * u2 + 1) * p0 + (u3 - 2 * u2 + u) * m0 + (-2 * u3 + 3 * u2) * p1 +
               (u3 - u2) * m1;
    }
    if (ch.target == Channel::kR) {
      glm::quat q(out[3], out[0], out[1], out[2]);
      q = glm::normalize(q);
      out[0] = q.x;
      out[1] = q.y;
      out[2] = q.z;
      out[3] = q.w;
    }
    return;
  }
  if (ch.target == Channel::kR) {
    const glm::quat q0(value(k0, 3), value(k0, 0), value(k0, 1), value(k0, 2));
    const glm::quat q1(value(k1, 3), value(k1, 0), value(k1, 1), value(k1, 2));
    const glm::quat q = glm::normalize(glm::slerp(q0, q1, u));  // glm::slerp takes the short way
    out[0] = q.x;
    out[1] = q.y;
    out[2] = q.z;
    out[3] = q.w;
    return;
  }
  for (std::size_t j = 0; j < c; ++j) out[j] = value(k0, j) + u * (value(k1, j) - value(k0, j));
}

struct Part {  // one primitive instance in the merged array
  int node = -1;
  int skin = -1;
  std::uint32_t first = 0, count = 0;
  std::vector<glm::vec3> base;
  std::vector<std::vector<glm::vec3>> targets;  // morph POSITION deltas
  std::vector<float> default_weights;
  std::vector<glm::u16vec4> joints;
  std::vector<glm::vec4> weights;
};

// Sub-meshes [first, end) share the vertex range of submeshes[first]. Give each its own
// vertex range (from its lowest index to the next one's) when their triangles allow it;
// otherwise merge them into one sub-mesh.
void split_shared_group(Mesh& mesh, std::size_t first) {
  const std::size_t end = mesh.submeshes.size();
  if (end - first < 2) return;
  const std::uint32_t v0 = mesh.submeshes[first].first_vertex,
                      vn = v0 + mesh.submeshes[first].vertex_count;
  std::vector<std::uint32_t> lo(end - first, vn), hi(end - first, v0);
  for (std::size_t s = first; s < end; ++s) {
    const SubMesh& sm = mesh.submeshes[s];
    for (std::uint32_t t = sm.first_triangle; t < sm.first_triangle + sm.triangle_count; ++t)
      for (std::uint32_t c : mesh.triangles[t]) {
        lo[s - first] = std::min(lo[s - first], c);
        hi[s - first] = std::max(hi[s - first], c);
      }
  }
  bool ok = lo[0] >= v0;
  std::vector<std::uint32_t> start(end - first);
  for (std::size_t i = 0; i < start.size(); ++i) {
    start[i] = i == 0 ? v0 : lo[i];
    if (i > 0 && !(lo[i] > hi[i - 1])) ok = false;
  }
  if (ok) {
    for (std::size_t i = 0; i < start.size(); ++i) {
      SubMesh& sm = mesh.submeshes[first + i];
      sm.first_vertex = start[i];
      sm.vertex_count = (i + 1 < start.size() ? start[i + 1] : vn) - start[i];
    }
    return;
  }
  SubMesh merged = mesh.submeshes[first];
  merged.triangle_count = 0;
  for (std::size_t s = first; s < end; ++s)
    merged.triangle_count += mesh.submeshes[s].triangle_count;
  mesh.submeshes.resize(first);
  mesh.submeshes.push_back(merged);
}

}  // namespace

namespace {

// Required extensions after decompression: what the accessor code reads, or what does not
// touch the geometry (textures are not decoded).
void check_required(const tinygltf::Model& m, const std::string& source) {
  for (const std::string& ext : m.extensionsRequired) {
    if (ext == "KHR_mesh_quantization") continue;  // plain normalised accessors, handled
    if (ext == "EXT_texture_webp" || ext == "KHR_texture_basisu") continue;  // images unread
    fail(source, "required extension " + ext + " is not supported");
  }
}

// A full-body avatar (skinned, with ARKit-named morph targets on some meshes, like Ready
// Player Me's Wolf3D_Head, Wolf3D_Teeth, EyeLeft, EyeRight): only the nodes of those meshes
// are imported, in their bind pose with the skin applied; body, outfit and hair are left out.
// A head-only file (no skin, or every mesh a face mesh) is imported whole.
void keep_face_meshes(tinygltf::Model& m, const std::vector<std::string>& meshes,
                      const std::string& source) {
  if (!meshes.empty()) {
    std::vector<char> found(meshes.size(), 0);
    auto listed = [&](const std::string& name) {
      for (std::size_t i = 0; i < meshes.size(); ++i)
        if (!name.empty() && meshes[i] == name) {
          found[i] = 1;
          return true;
        }
      return false;
    };
    std::string have;
    for (tinygltf::Node& n : m.nodes) {
      if (n.mesh < 0 || static_cast<std::size_t>(n.mesh) >= m.meshes.size()) continue;
      const std::string& mesh_name = m.meshes[static_cast<std::size_t>(n.mesh)].name;
      have += (have.empty() ? "" : ", ") + (n.name.empty() ? mesh_name : n.name);
      const bool a = listed(n.name), b = listed(mesh_name);
      if (!a && !b) n.mesh = -1;
    }
    for (std::size_t i = 0; i < meshes.size(); ++i)
      if (!found[i])
        fail(source,
             "--meshes: no mesh or node named '" + meshes[i] + "' (the file has: " + have + ")");
    return;
  }
  if (m.skins.empty()) return;
  std::vector<char> face(m.meshes.size(), 0);
  for (std::size_t i = 0; i < m.meshes.size(); ++i) {
    const tinygltf::Value& tn = m.meshes[i].extras.Get("targetNames");
    if (!tn.IsArray()) continue;
    for (std::size_t k = 0; k < tn.ArrayLen() && !face[i]; ++k) {
      const tinygltf::Value& n = tn.Get(static_cast<int>(k));
      face[i] = n.IsString() && match_arkit_name(n.Get<std::string>()).shape >= 0;
    }
  }
  bool any = false, all = true;
  for (const tinygltf::Node& n : m.nodes)
    if (n.mesh >= 0 && static_cast<std::size_t>(n.mesh) < m.meshes.size()) {
      any = any || face[static_cast<std::size_t>(n.mesh)];
      all = all && face[static_cast<std::size_t>(n.mesh)];
    }
  if (!any || all) return;
  for (tinygltf::Node& n : m.nodes)
    if (n.mesh >= 0 && static_cast<std::size_t>(n.mesh) < m.meshes.size() &&
        !face[static_cast<std::size_t>(n.mesh)])
      n.mesh = -1;
}

bool is_glb(std::span<const std::uint8_t> b) {
  return b.size() >= 4 && std::memcmp(b.data(), "glTF", 4) == 0;
}

}  // namespace

void load_gltf_model(const std::string& path, tinygltf::Model& m,
                     const std::vector<std::string>& meshes) {
  tinygltf::TinyGLTF loader;
  std::string err, warn;
  // Textures are irrelevant to the analysis; skip decoding them.
  loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int,
                           const unsigned char*, int, void*) { return true; },
                        nullptr);
  const bool binary = path.size() >= 4 && (path.compare(path.size() - 4, 4, ".glb") == 0 ||
                                           path.compare(path.size() - 4, 4, ".GLB") == 0);
  bool ok = false;
  if (binary) {
    // Read once: a meshopt-compressed GLB is rewritten before tinygltf sees it.
    const std::vector<std::uint8_t> bytes = read_binary_file(path);
    const std::vector<std::uint8_t> plain = decode_compressed_glb(bytes, path);
    const std::vector<std::uint8_t>& use = plain.empty() ? bytes : plain;
    if (use.size() > 0xffffffffu) fail(path, "larger than 4 GiB");
    const std::string dir = std::filesystem::path(path).parent_path().string();
    ok = loader.LoadBinaryFromMemory(&m, &err, &warn, use.data(),
                                     static_cast<unsigned int>(use.size()), dir);
  } else {
    ok = loader.LoadASCIIFromFile(&m, &err, &warn, path);
  }
  if (!ok) fail(path, "cannot load glTF: " + (err.empty() ? std::string("unknown error") : err));
  for (const std::string& ext : m.extensionsRequired)
    if (ext == "EXT_meshopt_compression" || ext == "KHR_draco_mesh_compression")
      fail(path, ext + " is supported in .glb files only (gltfpack -i " + path +
                     " -o out.glb repacks it)");
  check_required(m, path);
  keep_face_meshes(m, meshes, path);
}

AnimatedMesh import_gltf(const std::string& path, double fps,
                         const std::vector<std::string>& meshes, MorphDrive* weights_out) {
  tinygltf::Model m;
  load_gltf_model(path, m, meshes);
  return import_gltf_model(m, path, fps, weights_out);
}

AnimatedMesh import_gltf_model(const tinygltf::Model& m, const std::string& path, double fps,
                               MorphDrive* weights_out) {
  if (m.scenes.empty()) fail(path, "no scene");
  const int scene =
      m.defaultScene >= 0 && static_cast<std::size_t>(m.defaultScene) < m.scenes.size()
          ? m.defaultScene
          : 0;

  // Node traversal order: roots in order, depth-first pre-order; parent per node.
  std::vector<int> order, parent(m.nodes.size(), -1);
  std::vector<char> seen(m.nodes.size(), 0);
  std::vector<int> stack;
  for (auto it = m.scenes[static_cast<std::size_t>(scene)].nodes.rbegin();
       it != m.scenes[static_cast<std::size_t>(scene)].nodes.rend(); ++it)
    stack.push_back(*it);
  while (!stack.empty()) {
    const int n = stack.back();
    stack.pop_back();
    if (n < 0 || static_cast<std::size_t>(n) >= m.nodes.size())
      fail(path, "node " + std::to_string(n) + " does not exist");
    if (seen[static_cast<std::size_t>(n)])
      fail(path, "node " + std::to_string(n) + " appears twice in the hierarchy");
    seen[static_cast<std::size_t>(n)] = 1;
    order.push_back(n);
    const auto& ch = m.nodes[static_cast<std::size_t>(n)].children;
    for (auto it = ch.rbegin(); it != ch.rend(); ++it) {
      if (*it < 0 || static_cast<std::size_t>(*it) >= m.nodes.size())
        fail(path, "child node " + std::to_string(*it) + " does not exist");
      parent[static_cast<std::size_t>(*it)] = n;
      stack.push_back(*it);
    }
  }

  std::vector<Trs> rest(m.nodes.size());
  for (std::size_t i = 0; i < m.nodes.size(); ++i) {
    const tinygltf::Node& nd = m.nodes[i];
    if (nd.matrix.size() == 16) {
      rest[i].has_matrix = true;
      for (int k = 0; k < 16; ++k)
        glm::value_ptr(rest[i].matrix)[k] =
            static_cast<float>(nd.matrix[static_cast<std::size_t>(k)]);
    }
    if (nd.translation.size() == 3)
      rest[i].t = {nd.translation[0], nd.translation[1], nd.translation[2]};
    if (nd.rotation.size() == 4)
      rest[i].r = glm::quat(static_cast<float>(nd.rotation[3]), static_cast<float>(nd.rotation[0]),
                            static_cast<float>(nd.rotation[1]), static_cast<float>(nd.rotation[2]));
    if (nd.scale.size() == 3) rest[i].s = {nd.scale[0], nd.scale[1], nd.scale[2]};
  }

  AnimatedMesh out;
  std::vector<Part> parts;
  for (int n : order) {
    const tinygltf::Node& nd = m.nodes[static_cast<std::size_t>(n)];
    if (nd.mesh < 0) continue;
    if (static_cast<std::size_t>(nd.mesh) >= m.meshes.size())
      fail(path,
           "node " + std::to_string(n) + ": mesh " + std::to_string(nd.mesh) + " does not exist");
    const tinygltf::Mesh& mesh = m.meshes[static_cast<std::size_t>(nd.mesh)];
    // Primitives that share one POSITION accessor (one vertex array, several materials)
    // share their vertices: they are read once, and split into sub-meshes by index range.
    int prev_pos = -1;
    std::size_t group_sub = out.mesh.submeshes.size();
    for (std::size_t pi = 0; pi < mesh.primitives.size(); ++pi) {
      const tinygltf::Primitive& prim = mesh.primitives[pi];
      std::string base_name = !nd.name.empty() ? nd.name : mesh.name;
      for (int a = parent[static_cast<std::size_t>(n)]; base_name.empty() && a >= 0;
           a = parent[static_cast<std::size_t>(a)])
        base_name = m.nodes[static_cast<std::size_t>(a)].name;  // e.g. Face Cap's grp_eyeLeft
      if (base_name.empty()) base_name = "node" + std::to_string(n);
      const std::string pname = base_name + (pi ? "/" + std::to_string(pi) : std::string());
      for (const auto& [ext, v] : prim.extensions) {
        (void)v;
        fail(path, "mesh '" + mesh.name + "' uses extension " + ext + ", which is not supported");
      }
      if (prim.mode != TINYGLTF_MODE_TRIANGLES && prim.mode != -1)
        fail(path, "mesh '" + mesh.name + "': primitive mode " + std::to_string(prim.mode) +
                       " is not supported (triangles only)");
      auto pos_it = prim.attributes.find("POSITION");
      if (pos_it == prim.attributes.end())
        fail(path, "mesh '" + mesh.name + "': primitive without POSITION");
      if (pi > 0 && pos_it->second == prev_pos && !parts.empty()) {
        const Part& shared = parts.back();
        SubMesh sm;
        sm.name = pname;
        sm.first_triangle = static_cast<std::uint32_t>(out.mesh.triangles.size());
        if (prim.indices < 0)
          fail(path, "mesh '" + mesh.name + "': shared vertices without indices");
        const std::vector<float> idx = read_accessor(m, prim.indices, 1, path, "indices");
        if (idx.size() % 3)
          fail(path, "mesh '" + mesh.name + "': index count is not a multiple of 3");
        for (std::size_t i = 0; i < idx.size(); i += 3) {
          Triangle t;
          for (int k = 0; k < 3; ++k) {
            const float f = idx[i + static_cast<std::size_t>(k)];
            if (!(f >= 0) || f >= static_cast<float>(shared.count))
              fail(path, "mesh '" + mesh.name + "': index out of range");
            t[static_cast<std::size_t>(k)] = shared.first + static_cast<std::uint32_t>(f);
          }
          out.mesh.triangles.push_back(t);
        }
        sm.triangle_count =
            static_cast<std::uint32_t>(out.mesh.triangles.size()) - sm.first_triangle;
        out.mesh.submeshes.push_back(sm);
        continue;
      }
      prev_pos = pos_it->second;
      group_sub = out.mesh.submeshes.size();
      Part part;
      part.node = n;
      part.skin = nd.skin;
      const std::vector<float> pos = read_accessor(m, pos_it->second, 3, path, "POSITION");
      const std::size_t nv = pos.size() / 3;
      if (out.mesh.positions.size() + nv > (std::size_t{1} << 31)) fail(path, "too many vertices");
      part.first = static_cast<std::uint32_t>(out.mesh.positions.size());
      part.count = static_cast<std::uint32_t>(nv);
      part.base.resize(nv);
      for (std::size_t v = 0; v < nv; ++v)
        part.base[v] = {pos[3 * v], pos[3 * v + 1], pos[3 * v + 2]};
      for (std::size_t ti = 0; ti < prim.targets.size(); ++ti) {
        std::vector<glm::vec3> d(nv, glm::vec3(0.f));
        auto tp = prim.targets[ti].find("POSITION");
        if (tp != prim.targets[ti].end()) {
          const std::vector<float> dv =
              read_accessor(m, tp->second, 3, path, "morph target POSITION");
          if (dv.size() != pos.size())
            fail(path, "mesh '" + mesh.name + "': morph target " + std::to_string(ti) +
                           " has a different vertex count");
          for (std::size_t v = 0; v < nv; ++v) d[v] = {dv[3 * v], dv[3 * v + 1], dv[3 * v + 2]};
        }
        part.targets.push_back(std::move(d));
      }
      part.default_weights.assign(part.targets.size(), 0.f);
      const std::vector<double>& dw = !nd.weights.empty() ? nd.weights : mesh.weights;
      for (std::size_t i = 0; i < std::min(dw.size(), part.default_weights.size()); ++i)
        part.default_weights[i] = static_cast<float>(dw[i]);
      if (part.skin >= 0) {
        if (static_cast<std::size_t>(part.skin) >= m.skins.size())
          fail(path, "skin " + std::to_string(part.skin) + " does not exist");
        auto j = prim.attributes.find("JOINTS_0");
        auto w = prim.attributes.find("WEIGHTS_0");
        if (j == prim.attributes.end() || w == prim.attributes.end())
          fail(path, "skinned mesh '" + mesh.name + "' lacks JOINTS_0/WEIGHTS_0");
        const std::vector<float> jv = read_accessor(m, j->second, 4, path, "JOINTS_0");
        const std::vector<float> wv = read_accessor(m, w->second, 4, path, "WEIGHTS_0");
        if (jv.size() != 4 * nv || wv.size() != 4 * nv)
          fail(path, "skinned mesh '" + mesh.name +
                         "': joint/weight count differs from the vertex count");
        const std::size_t nj = m.skins[static_cast<std::size_t>(part.skin)].joints.size();
        part.joints.resize(nv);
        part.weights.resize(nv);
        for (std::size_t v = 0; v < nv; ++v) {
          for (int k = 0; k < 4; ++k) {
            const float ji = jv[4 * v + static_cast<std::size_t>(k)];
            if (!(ji >= 0) || static_cast<std::size_t>(ji) >= nj)
              fail(path, "skinned mesh '" + mesh.name + "': joint index out of range");
            part.joints[v][k] = static_cast<std::uint16_t>(ji);
            part.weights[v][k] = wv[4 * v + static_cast<std::size_t>(k)];
          }
        }
      }
      // Triangles.
      SubMesh sm;
      sm.name = pname;
      sm.first_vertex = part.first;
      sm.vertex_count = part.count;
      sm.first_triangle = static_cast<std::uint32_t>(out.mesh.triangles.size());
      if (prim.indices >= 0) {
        const std::vector<float> idx = read_accessor(m, prim.indices, 1, path, "indices");
        if (idx.size() % 3)
          fail(path, "mesh '" + mesh.name + "': index count is not a multiple of 3");
        for (std::size_t i = 0; i < idx.size(); i += 3) {
          Triangle t;
          for (int k = 0; k < 3; ++k) {
            const float f = idx[i + static_cast<std::size_t>(k)];
            if (!(f >= 0) || f >= static_cast<float>(nv))
              fail(path, "mesh '" + mesh.name + "': index out of range");
            t[static_cast<std::size_t>(k)] = part.first + static_cast<std::uint32_t>(f);
          }
          out.mesh.triangles.push_back(t);
        }
      } else {
        if (nv % 3)
          fail(path, "mesh '" + mesh.name + "': non-indexed vertex count is not a multiple of 3");
        for (std::uint32_t i = 0; i < nv; i += 3)
          out.mesh.triangles.push_back({part.first + i, part.first + i + 1, part.first + i + 2});
      }
      sm.triangle_count = static_cast<std::uint32_t>(out.mesh.triangles.size()) - sm.first_triangle;
      out.mesh.submeshes.push_back(sm);
      out.mesh.positions.resize(out.mesh.positions.size() + nv);
      parts.push_back(std::move(part));
    }
    split_shared_group(out.mesh, group_sub);
  }
  if (parts.empty()) fail(path, "the scene has no mesh");

  // Animation channels (all animations play together: Face Cap splits one take into four).
  std::vector<Channel> channels;
  for (const tinygltf::Animation& an : m.animations) {
    for (const tinygltf::AnimationChannel& c : an.channels) {
      if (c.sampler < 0 || static_cast<std::size_t>(c.sampler) >= an.samplers.size())
        fail(path, "animation '" + an.name + "': bad sampler index");
      if (c.target_node < 0) continue;  // e.g. KHR_animation_pointer: not ours
      if (static_cast<std::size_t>(c.target_node) >= m.nodes.size())
        fail(path, "animation '" + an.name + "': target node does not exist");
      const tinygltf::AnimationSampler& s = an.samplers[static_cast<std::size_t>(c.sampler)];
      Channel ch;
      ch.node = c.target_node;
      if (c.target_path == "translation") {
        ch.target = Channel::kT;
        ch.comps = 3;
      } else if (c.target_path == "rotation") {
        ch.target = Channel::kR;
        ch.comps = 4;
      } else if (c.target_path == "scale") {
        ch.target = Channel::kS;
        ch.comps = 3;
      } else if (c.target_path == "weights") {
        ch.target = Channel::kW;
        const int mi = m.nodes[static_cast<std::size_t>(c.target_node)].mesh;
        std::size_t nt = 0;
        if (mi >= 0 && static_cast<std::size_t>(mi) < m.meshes.size())
          for (const auto& p : m.meshes[static_cast<std::size_t>(mi)].primitives)
            nt = std::max(nt, p.targets.size());
        if (nt == 0) continue;
        ch.comps = static_cast<int>(nt);
      } else
        fail(path, "animation '" + an.name + "': unknown target path '" + c.target_path + "'");
      if (s.interpolation == "STEP")
        ch.interp = Channel::kStep;
      else if (s.interpolation == "CUBICSPLINE")
        ch.interp = Channel::kCubic;
      else if (s.interpolation == "LINEAR" || s.interpolation.empty())
        ch.interp = Channel::kLinear;
      else
        fail(path, "animation '" + an.name + "': interpolation '" + s.interpolation +
                       "' is not supported");
      ch.times = read_accessor(m, s.input, 1, path, "animation input");
      if (ch.times.empty()) continue;
      for (std::size_t i = 1; i < ch.times.size(); ++i)
        if (!(ch.times[i] > ch.times[i - 1]))
          fail(path, "animation '" + an.name + "': key times are not increasing");
      const std::vector<float> vals = read_accessor(
          m, s.output, ch.target == Channel::kW ? 1 : ch.comps, path, "animation output");
      const std::size_t per_key =
          static_cast<std::size_t>(ch.comps) * (ch.interp == Channel::kCubic ? 3 : 1);
      if (vals.size() != per_key * ch.times.size())
        fail(path, "animation '" + an.name + "': output has " + std::to_string(vals.size()) +
                       " values for " + std::to_string(ch.times.size()) + " keys, expected " +
                       std::to_string(per_key * ch.times.size()));
      ch.values = vals;
      channels.push_back(std::move(ch));
    }
  }

  // Time line: from the first to the last key of all channels.
  double t0 = 0, t1 = 0;
  bool any = false;
  for (const Channel& ch : channels) {
    if (!any) {
      t0 = ch.times.front();
      t1 = ch.times.back();
      any = true;
    }
    t0 = std::min<double>(t0, ch.times.front());
    t1 = std::max<double>(t1, ch.times.back());
  }
  if (fps <= 0) {
    fps = 30;
    // The animation's own key rate when every channel has the same regular spacing.
    double step = -1;
    bool regular = any;
    for (const Channel& ch : channels) {
      if (ch.times.size() < 2) continue;
      const double s = (static_cast<double>(ch.times.back()) - ch.times.front()) /
                       static_cast<double>(ch.times.size() - 1);
      for (std::size_t i = 1; i < ch.times.size() && regular; ++i)
        if (std::abs((ch.times[i] - ch.times[i - 1]) - s) > 0.05 * s) regular = false;
      if (step < 0)
        step = s;
      else if (std::abs(s - step) > 1e-3 * step)
        regular = false;
    }
    if (regular && step > 0 && 1.0 / step <= 1000) fps = 1.0 / step;
  }
  // Bound the sample count in floating point first: key times come from the file.
  const double span = any ? std::floor((t1 - t0) * fps + 1e-3) : 0.0;
  if (!(span >= 0.0) || span > 1e7)
    fail(path, "animation too long to sample (key times span " + std::to_string(t1 - t0) + " s)");
  const std::size_t frames = static_cast<std::size_t>(span) + 1;
  const std::size_t nv = out.mesh.positions.size();
  if (frames * nv > (std::size_t{1} << 33) / 12)
    fail(path, "animation too large to sample (" + std::to_string(frames) + " frames)");
  out.fps = fps;
  out.frames.resize(frames * nv);

  std::vector<Trs> pose(m.nodes.size());
  std::vector<glm::mat4> world(m.nodes.size());
  std::vector<std::vector<float>> weights(m.nodes.size());
  std::vector<glm::mat4> joint_mats;
  std::vector<std::vector<glm::mat4>> inv_bind(m.skins.size());
  for (std::size_t s = 0; s < m.skins.size(); ++s) {
    const tinygltf::Skin& sk = m.skins[s];
    for (int j : sk.joints)
      if (j < 0 || static_cast<std::size_t>(j) >= m.nodes.size())
        fail(path, "skin joint node does not exist");
    inv_bind[s].assign(sk.joints.size(), glm::mat4(1.f));
    if (sk.inverseBindMatrices >= 0) {
      const std::vector<float> ib =
          read_accessor(m, sk.inverseBindMatrices, 16, path, "inverseBindMatrices");
      if (ib.size() < 16 * sk.joints.size())
        fail(path, "skin '" + sk.name + "': too few inverse bind matrices");
      for (std::size_t j = 0; j < sk.joints.size(); ++j)
        std::memcpy(glm::value_ptr(inv_bind[s][j]), ib.data() + 16 * j, 64);
    }
  }
  // The weights handed out: those of the first part whose mesh names its targets.
  const Part* named = nullptr;
  if (weights_out) {
    *weights_out = MorphDrive{};
    weights_out->fps = fps;
    for (const Part& part : parts) {
      const tinygltf::Node& nd = m.nodes[static_cast<std::size_t>(part.node)];
      const tinygltf::Value& tn =
          m.meshes[static_cast<std::size_t>(nd.mesh)].extras.Get("targetNames");
      if (part.targets.empty() || !tn.IsArray() || tn.ArrayLen() != part.targets.size()) continue;
      for (std::size_t k = 0; k < tn.ArrayLen(); ++k) {
        const tinygltf::Value& n = tn.Get(static_cast<int>(k));
        weights_out->targets.push_back(n.IsString() ? n.Get<std::string>() : std::string());
      }
      named = &part;
      weights_out->weights.reserve(frames * part.targets.size());
      break;
    }
  }
  Progress progress("glTF sampling", frames);
  std::vector<float> tmp(64);
  for (std::size_t f = 0; f < frames; ++f) {
    const float t = static_cast<float>(t0 + static_cast<double>(f) / fps);
    pose = rest;
    for (std::size_t i = 0; i < m.nodes.size(); ++i) {
      const tinygltf::Node& nd = m.nodes[i];
      weights[i].clear();
      if (nd.mesh >= 0 && static_cast<std::size_t>(nd.mesh) < m.meshes.size()) {
        std::size_t nt = 0;
        for (const auto& p : m.meshes[static_cast<std::size_t>(nd.mesh)].primitives)
          nt = std::max(nt, p.targets.size());
        weights[i].assign(nt, 0.f);
        const std::vector<double>& dw =
            !nd.weights.empty() ? nd.weights : m.meshes[static_cast<std::size_t>(nd.mesh)].weights;
        for (std::size_t k = 0; k < std::min(nt, dw.size()); ++k)
          weights[i][k] = static_cast<float>(dw[k]);
      }
    }
    for (const Channel& ch : channels) {
      tmp.resize(static_cast<std::size_t>(ch.comps));
      sample_channel(ch, t, tmp.data());
      Trs& p = pose[static_cast<std::size_t>(ch.node)];
      switch (ch.target) {
        case Channel::kT:
          p.t = {tmp[0], tmp[1], tmp[2]};
          p.has_matrix = false;
          break;
        case Channel::kR:
          p.r = glm::quat(tmp[3], tmp[0], tmp[1], tmp[2]);
          p.has_matrix = false;
          break;
        case Channel::kS:
          p.s = {tmp[0], tmp[1], tmp[2]};
          p.has_matrix = false;
          break;
        case Channel::kW: {
          auto& w = weights[static_cast<std::size_t>(ch.node)];
          for (std::size_t k = 0; k < std::min(w.size(), tmp.size()); ++k) w[k] = tmp[k];
          break;
        }
      }
    }
    // Parents come before children in `order`.
    for (int n : order) {
      const glm::mat4 local = pose[static_cast<std::size_t>(n)].local();
      const int p = parent[static_cast<std::size_t>(n)];
      world[static_cast<std::size_t>(n)] =
          p >= 0 ? world[static_cast<std::size_t>(p)] * local : local;
    }
    if (named) {
      const std::vector<float>& w = weights[static_cast<std::size_t>(named->node)];
      for (std::size_t k = 0; k < named->targets.size(); ++k)
        weights_out->weights.push_back(k < w.size() ? w[k] : 0.f);
    }
    glm::vec3* dst = out.frames.data() + f * nv;
    for (const Part& part : parts) {
      const std::vector<float>& w = weights[static_cast<std::size_t>(part.node)];
      if (part.skin >= 0) {
        const tinygltf::Skin& sk = m.skins[static_cast<std::size_t>(part.skin)];
        joint_mats.resize(sk.joints.size());
        for (std::size_t j = 0; j < sk.joints.size(); ++j)
          joint_mats[j] = world[static_cast<std::size_t>(sk.joints[j])] *
                          inv_bind[static_cast<std::size_t>(part.skin)][j];
      }
      const glm::mat4& node_world = world[static_cast<std::size_t>(part.node)];
      for (std::uint32_t v = 0; v < part.count; ++v) {
        glm::vec3 p = part.base[v];
        for (std::size_t k = 0; k < part.targets.size() && k < w.size(); ++k)
          if (w[k] != 0.f) p += w[k] * part.targets[k][v];
        glm::vec4 q;
        if (part.skin >= 0) {
          glm::mat4 sm(0.f);
          for (int k = 0; k < 4; ++k) sm += part.weights[v][k] * joint_mats[part.joints[v][k]];
          q = sm * glm::vec4(p, 1.f);  // skinned meshes ignore their node's transform (spec)
        } else {
          q = node_world * glm::vec4(p, 1.f);
        }
        dst[part.first + v] = glm::vec3(q);
      }
    }
    progress.update(f + 1);
  }
  // Rest pose = the scene without animation, also in world space.
  {
    pose = rest;
    for (int n : order) {
      const glm::mat4 local = pose[static_cast<std::size_t>(n)].local();
      const int p = parent[static_cast<std::size_t>(n)];
      world[static_cast<std::size_t>(n)] =
          p >= 0 ? world[static_cast<std::size_t>(p)] * local : local;
    }
    for (const Part& part : parts)
      for (std::uint32_t v = 0; v < part.count; ++v)
        out.mesh.positions[part.first + v] =
            glm::vec3(world[static_cast<std::size_t>(part.node)] * glm::vec4(part.base[v], 1.f));
  }
  validate_mesh(out.mesh, path);
  return out;
}

// In-memory import (fuzzing, embedding): same checks as import_gltf. External URIs are refused
// through file-system callbacks that read nothing, so untrusted bytes never name a local file.
AnimatedMesh import_gltf_memory(std::span<const std::uint8_t> bytes, const std::string& name,
                                double fps) {
  if (bytes.size() > 0xffffffffu) fail(name, "larger than 4 GiB");
  tinygltf::TinyGLTF loader;
  loader.SetImageLoader([](tinygltf::Image*, const int, std::string*, std::string*, int, int,
                           const unsigned char*, int, void*) { return true; },
                        nullptr);
  tinygltf::FsCallbacks no_files{};
  no_files.FileExists = [](const std::string&, void*) { return false; };
  no_files.ExpandFilePath = [](const std::string& p, void*) { return p; };
  no_files.ReadWholeFile = [](std::vector<unsigned char>*, std::string* err, const std::string& p,
                              void*) {
    if (err) *err += "external file " + p + " not allowed in memory import\n";
    return false;
  };
  no_files.WriteWholeFile = [](std::string*, const std::string&, const std::vector<unsigned char>&,
                               void*) { return false; };
  no_files.user_data = nullptr;
  loader.SetFsCallbacks(no_files);
  tinygltf::Model m;
  std::string err, warn;
  const bool binary = is_glb(bytes);
  const std::vector<std::uint8_t> plain =
      binary ? decode_compressed_glb(bytes, name) : std::vector<std::uint8_t>{};
  const std::span<const std::uint8_t> use = plain.empty() ? bytes : std::span(plain);
  if (use.size() > 0xffffffffu) fail(name, "larger than 4 GiB");
  const auto len = static_cast<unsigned int>(use.size());
  const bool ok = binary ? loader.LoadBinaryFromMemory(&m, &err, &warn, use.data(), len, "")
                         : loader.LoadASCIIFromString(
                               &m, &err, &warn, reinterpret_cast<const char*>(use.data()), len, "");
  if (!ok) fail(name, "cannot load glTF: " + (err.empty() ? std::string("unknown error") : err));
  check_required(m, name);
  keep_face_meshes(m, {}, name);
  return import_gltf_model(m, name, fps);
}

}  // namespace fapstream
