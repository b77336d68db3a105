#include "fapstream/common/face_model.hpp"

#include <cmath>
#include <string>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fat_file.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/common/obj.hpp"

namespace fapstream {
namespace {

const FdpId kHeadCentre{7, 1};

float value_or_zero(const FapFrame& f, int fap) { return f.has(fap) ? f.get(fap) : 0.f; }

}  // namespace

glm::vec3 FaceModel::head_pivot() const {
  const auto v = fdps.vertex(kHeadCentre);
  if (!v) throw Error("face model: FDP 7.1 (head rotation centre) is not mapped");
  if (*v >= mesh.positions.size())
    throw Error("face model: FDP 7.1 is vertex " + std::to_string(*v) + " of " +
                std::to_string(mesh.positions.size()));
  return mesh.positions[*v];
}

void validate_face_model(const FaceModel& model, std::string_view source) {
  validate_mesh(model.mesh, source);
  const std::size_t nv = model.mesh.positions.size();
  for (const auto& [id, v] : model.fdps.points)
    if (v >= nv)
      fail_at(source, 0,
              "FDP " + id.str() + " is vertex " + std::to_string(v) + " of " + std::to_string(nv));
  for (std::size_t i = 0; i < model.fdps.points.size(); ++i)
    for (std::size_t j = 0; j < i; ++j)
      if (model.fdps.points[i].first == model.fdps.points[j].first)
        fail_at(source, 0, "FDP " + model.fdps.points[i].first.str() + " mapped twice");
  const double units[] = {model.fapu.ES0, model.fapu.IRISD0, model.fapu.ENS0, model.fapu.MNS0,
                          model.fapu.MW0};
  for (double u : units)
    if (!std::isfinite(u) || u < 0) fail_at(source, 0, "FAPU distance negative or not finite");
  validate_fat(model.fat, nv, source);
}

void apply_rigid_entries(const FaceModel& model, const FapFrame& frame, std::span<glm::vec3> pos,
                         bool head_faps) {
  for (const FatTable& t : model.fat.tables) {
    const float p = value_or_zero(frame, t.fap);
    if (p == 0.f || t.rigids.empty() || (!head_faps && t.fap >= 48 && t.fap <= 50)) continue;
    const double unit = model.fapu.unit_of_fap(t.fap);
    for (const FatRigidEntry& r : t.rigids) {
      const glm::mat3 rot =
          axis_angle(r.axis, static_cast<float>(double(r.angle_per_unit) * p * unit));
      const std::size_t end =
          std::min<std::size_t>(pos.size(), std::size_t{r.first_vertex} + r.vertex_count);
      for (std::size_t v = r.first_vertex; v < end; ++v)
        pos[v] = rot * (pos[v] - r.pivot) + r.pivot;
    }
  }
}

void deform_reference(const FaceModel& model, const FapFrame& frame,
                      const glm::vec3* head_translation, std::span<glm::vec3> out) {
  const auto& neutral = model.mesh.positions;
  const std::size_t n = std::min(neutral.size(), out.size());
  for (std::size_t i = 0; i < n; ++i) out[i] = neutral[i];

  // 1. Rigid entries (eyeballs...).
  apply_rigid_entries(model, frame, out.first(n));
  // 2. FaceDefMesh displacements superpose.
  for (const FatTable& t : model.fat.tables) {
    const float p = value_or_zero(frame, t.fap);
    if (p == 0.f || t.meshes.empty()) continue;
    const double unit = model.fapu.unit_of_fap(t.fap);
    for (const FatMeshEntry& e : t.meshes)
      for (std::size_t m = 0; m < e.vertices.size(); ++m)
        if (e.vertices[m] < n) out[e.vertices[m]] += fat_eval(e, m, p, unit);
  }
  // 3. Head rotation about 7.1, then translation. The pivot is only needed (and 7.1 only
  // required) when the head actually turns.
  const float pitch = value_or_zero(frame, 48), yaw = value_or_zero(frame, 49),
              roll = value_or_zero(frame, 50);
  if (pitch != 0.f || yaw != 0.f || roll != 0.f) {
    const glm::mat3 rot = head_rotation(pitch, yaw, roll);
    const glm::vec3 pivot = model.head_pivot();
    for (std::size_t v = 0; v < n; ++v) out[v] = rot * (out[v] - pivot) + pivot;
  }
  if (head_translation)
    for (std::size_t v = 0; v < n; ++v) out[v] += *head_translation;
}

FaceModel load_model_dir(const std::string& dir) {
  FaceModel model;
  model.mesh = read_obj(dir + "/model.obj");
  const std::size_t nv = model.mesh.positions.size();
  model.fdps = read_fdp_map(dir + "/face.fdp", nv);
  std::uint32_t stored = 0;
  const std::string fat_path = dir + "/face.fat";
  model.fat = read_fat(fat_path, &stored);
  if (stored != nv)
    throw Error(fat_path + ": FAT is for " + std::to_string(stored) +
                " vertices but model.obj has " + std::to_string(nv));
  model.fapu = compute_fapus(fdp_positions(model.fdps, model.mesh.positions));
  validate_face_model(model, dir);
  return model;
}

void save_model_dir(const std::string& dir, const FaceModel& model) {
  validate_face_model(model, dir);
  make_dirs(dir);
  write_obj(dir + "/model.obj", model.mesh);
  write_fdp_map(dir + "/face.fdp", model.fdps);
  write_fat(dir + "/face.fat", model.fat, static_cast<std::uint32_t>(model.mesh.positions.size()));
}

}  // namespace fapstream
