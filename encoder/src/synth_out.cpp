// --synth-out writers: the built-in face as OBJ + PC2 + FDP map + truth .fap + glTF rig.
#include "fapstream/encoder/synth_out.hpp"

#include <cmath>
#include <cstdio>
#include <cstring>
#include <filesystem>
#include <sstream>
#include <string>
#include <vector>

#include <tiny_gltf.h>
#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/mesh.hpp"
#include "fapstream/common/obj.hpp"
#include "fapstream/common/pc2.hpp"

namespace fapstream {
namespace {

// Appends raw bytes to the single buffer (4-byte aligned) and returns a new buffer view.
int add_view(tinygltf::Model& m, const void* data, std::size_t bytes, int target) {
  auto& buf = m.buffers[0].data;
  while (buf.size() % 4) buf.push_back(0);
  const std::size_t offset = buf.size();
  buf.resize(offset + bytes);
  std::memcpy(buf.data() + offset, data, bytes);
  tinygltf::BufferView v;
  v.buffer = 0;
  v.byteOffset = offset;
  v.byteLength = bytes;
  v.target = target;
  m.bufferViews.push_back(v);
  return int(m.bufferViews.size()) - 1;
}

int add_accessor(tinygltf::Model& m, int view, int component, int type, std::size_t count,
                 std::vector<double> min = {}, std::vector<double> max = {}) {
  tinygltf::Accessor a;
  a.bufferView = view;
  a.byteOffset = 0;
  a.componentType = component;
  a.type = type;
  a.count = count;
  a.minValues = std::move(min);
  a.maxValues = std::move(max);
  m.accessors.push_back(a);
  return int(m.accessors.size()) - 1;
}

int add_vec3(tinygltf::Model& m, const std::vector<glm::vec3>& v, bool bounds, int target) {
  const int view = add_view(m, v.data(), v.size() * sizeof(glm::vec3), target);
  std::vector<double> lo, hi;
  if (bounds) {
    glm::vec3 a(v.empty() ? glm::vec3(0.f) : v[0]), b = a;
    for (const auto& p : v) a = glm::min(a, p), b = glm::max(b, p);
    lo = {a.x, a.y, a.z};
    hi = {b.x, b.y, b.z};
  }
  return add_accessor(m, view, TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC3, v.size(), lo, hi);
}

std::string human_size(std::uintmax_t bytes) {
  char buf[32];
  if (bytes >= 1 << 20)
    std::snprintf(buf, sizeof buf, "%.1f MB", double(bytes) / (1 << 20));
  else
    std::snprintf(buf, sizeof buf, "%.1f kB", double(bytes) / 1024);
  return buf;
}

}  // namespace

float builtin_morph_unit(const BuiltinFace& face, int fap) {
  const auto r = builtin_fap_range(face, fap);
  return r[1] != 0.f ? r[1] : r[0];
}

std::vector<int> builtin_morph_faps(const BuiltinFace& face) {
  std::vector<int> out;
  for (int fap : face.supported_faps)
    if (fap < 48 || fap > 50) out.push_back(fap);
  return out;
}

void write_builtin_gltf(const std::string& path, const BuiltinFace& face, const FapSequence& seq) {
  const Mesh& mesh = face.model.mesh;
  const std::size_t n = mesh.vertex_count();
  tinygltf::Model m;
  m.asset.version = "2.0";
  m.asset.generator = "fapstream built-in face";
  m.buffers.resize(1);

  const int a_pos = add_vec3(m, mesh.positions, true, TINYGLTF_TARGET_ARRAY_BUFFER);
  std::vector<glm::vec3> normals(n);
  compute_normals(mesh, mesh.positions, normals);
  const int a_nrm = add_vec3(m, normals, false, TINYGLTF_TARGET_ARRAY_BUFFER);
  // Vertex colours: skin tone; eyeballs white with an iris and a black pupil (by angle from
  // the gaze axis: the pupil is a third of the iris, the iris as wide as the lid opening).
  std::vector<glm::vec4> colors(n, glm::vec4(0.86f, 0.66f, 0.55f, 1.f));
  const float iris_r = 0.5f * float(face.model.fapu.IRISD0);
  for (int eye = 0; eye < 2; ++eye) {
    const SubMesh& s =
        mesh.submeshes[std::size_t(mesh.find_submesh(eye ? "right_eye" : "left_eye"))];
    const glm::vec3 c = face.rig.eye_centre[std::size_t(eye)];
    for (std::uint32_t v = s.first_vertex; v < s.first_vertex + s.vertex_count; ++v) {
      const glm::vec3 d = mesh.positions[v] - c;
      const float lateral = std::sqrt(d.x * d.x + d.y * d.y);
      colors[v] = d.z <= 0.f || lateral > iris_r * 1.02f ? glm::vec4(0.95f, 0.95f, 0.93f, 1.f)
                  : lateral > iris_r / 3 * 1.02f         ? glm::vec4(0.25f, 0.42f, 0.55f, 1.f)
                                                         : glm::vec4(0.02f, 0.02f, 0.02f, 1.f);
    }
  }
  const int a_col = add_accessor(
      m,
      add_view(m, colors.data(), colors.size() * sizeof(glm::vec4), TINYGLTF_TARGET_ARRAY_BUFFER),
      TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, n);

  // Morph targets: the rig's displacement at each FAP's unit value.
  const std::vector<int> faps = builtin_morph_faps(face);
  std::vector<int> a_targets;
  std::vector<glm::vec3> disp(n);
  tinygltf::Value::Array names;
  for (int fap : faps) {
    builtin_fap_displacement(face, fap, builtin_morph_unit(face, fap), disp);
    a_targets.push_back(add_vec3(m, disp, true, TINYGLTF_TARGET_ARRAY_BUFFER));
    names.emplace_back(std::string(fap_info(fap).name));
  }

  // Materials and one primitive per sub-mesh, all on the shared vertex arrays.
  tinygltf::Mesh gm;
  gm.name = "builtin_face";
  for (const SubMesh& s : mesh.submeshes) {
    tinygltf::Material mat;
    mat.name = s.name;
    mat.pbrMetallicRoughness.metallicFactor = 0.0;
    mat.pbrMetallicRoughness.roughnessFactor = s.name == "skin" ? 0.6 : 0.2;
    m.materials.push_back(mat);
    std::vector<std::uint32_t> idx;
    idx.reserve(std::size_t(s.triangle_count) * 3);
    for (std::uint32_t t = s.first_triangle; t < s.first_triangle + s.triangle_count; ++t)
      for (std::uint32_t c : mesh.triangles[t]) idx.push_back(c);
    const int view = add_view(m, idx.data(), idx.size() * 4, TINYGLTF_TARGET_ELEMENT_ARRAY_BUFFER);
    tinygltf::Primitive p;
    p.attributes["POSITION"] = a_pos;
    p.attributes["NORMAL"] = a_nrm;
    p.attributes["COLOR_0"] = a_col;
    p.indices = add_accessor(m, view, TINYGLTF_COMPONENT_TYPE_UNSIGNED_INT, TINYGLTF_TYPE_SCALAR,
                             idx.size());
    p.material = int(m.materials.size()) - 1;
    p.mode = TINYGLTF_MODE_TRIANGLES;
    for (int a : a_targets) p.targets.push_back({{"POSITION", a}});
    gm.primitives.push_back(p);
  }
  gm.weights.assign(faps.size(), 0.0);
  tinygltf::Value::Object extras;
  extras["targetNames"] = tinygltf::Value(names);
  gm.extras = tinygltf::Value(extras);
  m.meshes.push_back(gm);

  // Nodes: world placement > head (animated about 7.1) > face mesh offset by -pivot.
  const glm::vec3 pivot = face.model.mesh.positions[*face.model.fdps.vertex("7.1")];
  const glm::quat wq = glm::quat_cast(face.world_rotation);
  tinygltf::Node world, head, node;
  world.name = "world";
  world.rotation = {wq.x, wq.y, wq.z, wq.w};
  world.translation = {face.world_translation.x, face.world_translation.y,
                       face.world_translation.z};
  world.children = {1};
  head.name = "head";
  head.translation = {pivot.x, pivot.y, pivot.z};
  head.children = {2};
  node.name = "face";
  node.mesh = 0;
  node.translation = {-pivot.x, -pivot.y, -pivot.z};
  m.nodes = {world, head, node};
  tinygltf::Scene scene;
  scene.name = "fapstream";
  scene.nodes = {0};
  m.scenes.push_back(scene);
  m.defaultScene = 0;

  // Animation: one key per frame; weights = value / unit value (linear in the FAP).
  const std::size_t frames = seq.frames.size();
  std::vector<float> times(frames), weights;
  std::vector<glm::vec3> trans(frames);
  std::vector<glm::vec4> rots(frames);
  weights.reserve(frames * faps.size());
  for (std::size_t k = 0; k < frames; ++k) {
    const FapFrame& f = seq.frames[k];
    times[k] = float(double(k) / seq.fps);
    for (int fap : faps)
      weights.push_back(f.has(fap) ? f.get(fap) / builtin_morph_unit(face, fap) : 0.f);
    auto v = [&](int fap) { return f.has(fap) ? f.get(fap) : 0.f; };
    const glm::quat q = glm::quat_cast(head_rotation(v(48), v(49), v(50)));
    rots[k] = {q.x, q.y, q.z, q.w};
    trans[k] = pivot + (k < seq.head_translation.size() ? seq.head_translation[k] : glm::vec3(0.f));
  }
  const int a_time =
      add_accessor(m, add_view(m, times.data(), frames * 4, 0), TINYGLTF_COMPONENT_TYPE_FLOAT,
                   TINYGLTF_TYPE_SCALAR, frames, {times.front()}, {times.back()});
  const int a_w = add_accessor(m, add_view(m, weights.data(), weights.size() * 4, 0),
                               TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_SCALAR, weights.size());
  const int a_t = add_vec3(m, trans, false, 0);
  const int a_r = add_accessor(m, add_view(m, rots.data(), frames * 16, 0),
                               TINYGLTF_COMPONENT_TYPE_FLOAT, TINYGLTF_TYPE_VEC4, frames);
  tinygltf::Animation anim;
  anim.name = "performance";
  const int outs[3] = {a_w, a_t, a_r};
  const char* paths[3] = {"weights", "translation", "rotation"};
  const int targets[3] = {2, 1, 1};
  for (int i = 0; i < 3; ++i) {
    tinygltf::AnimationSampler s;
    s.input = a_time;
    s.output = outs[i];
    s.interpolation = "LINEAR";
    anim.samplers.push_back(s);
    tinygltf::AnimationChannel c;
    c.sampler = i;
    c.target_node = targets[i];
    c.target_path = paths[i];
    anim.channels.push_back(c);
  }
  m.animations.push_back(anim);
  m.buffers[0].data.resize((m.buffers[0].data.size() + 3) / 4 * 4, 0);

  tinygltf::TinyGLTF gltf;
  std::ostringstream out;
  if (!gltf.WriteGltfSceneToStream(&m, out, false, true))
    throw Error(path + ": glTF writer failed");
  write_file_atomic(path, out.str());
}

int run_synth_out(const EncoderOptions& o) {
  const std::string& dir = o.synth_out;
  const double fps = o.fps > 0 ? o.fps : (o.synth_fps > 0 ? o.synth_fps : 25.0);
  const BuiltinFace face = make_builtin_face(o.vertices, o.seed);
  const FapSequence seq = make_builtin_performance(face, o.seconds, fps, o.seed);
  PointCache pc;
  pc.points = std::uint32_t(face.model.mesh.vertex_count());
  pc.start_frame = 0.f;
  pc.sample_rate = 1.f;
  pc.positions = pose_builtin_sequence(face, seq, true);
  make_dirs(dir);
  const std::string obj = dir + "/neutral.obj", pc2 = dir + "/anim.pc2", fdp = dir + "/face.fdp",
                    fap = dir + "/truth.fap", glb = dir + "/face.glb";
  write_obj(obj, face.model.mesh, std::span<const glm::vec3>(pc.positions.data(), pc.points));
  write_pc2(pc2, pc);
  write_fdp_map(fdp, face.model.fdps);
  write_fap_file(fap, seq);
  write_builtin_gltf(glb, face, seq);
  if (!o.quiet) {
    std::printf(
        "built-in face: %zu vertices, %zu triangles, %zu frames at %g fps, %zu FAPs (seed %llu)\n",
        face.model.mesh.vertex_count(), face.model.mesh.triangles.size(), seq.frames.size(), fps,
        face.supported_faps.size(), static_cast<unsigned long long>(o.seed));
    for (const std::string& f : {obj, pc2, fdp, fap, glb})
      std::printf("  wrote %s (%s)\n", f.c_str(),
                  human_size(std::filesystem::file_size(f)).c_str());
  }
  return 0;
}

}  // namespace fapstream
