#include "fapstream/decoder/deform.hpp"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <string>

#include <glm/mat3x3.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/mesh.hpp"

namespace fapstream {
namespace {

// FAP value the job uses: 0 when absent or not finite (a NaN must not poison the mesh).
float fap_value(const FapFrame& f, int fap) {
  if (!f.has(fap)) return 0.f;
  const float v = f.get(fap);
  return std::isfinite(v) ? v : 0.f;
}

// out[j] += scale * in[j]. Blocked by 8 so that g++ -O2 (whose "very cheap" vectoriser cost
// model refuses loops needing an epilogue) still packs the fixed-size inner block with SLP.
void axpy(float* __restrict out, const float* __restrict in, float scale, std::size_t n) {
  std::size_t j = 0;
  for (; j + 8 <= n; j += 8) {
    for (std::size_t l = 0; l < 8; ++l) out[j + l] += scale * in[j + l];
  }
  for (; j < n; ++j) out[j] += scale * in[j];
}

}  // namespace

DeformPlan::DeformPlan(const FaceModel& model) {
  const Mesh& mesh = model.mesh;
  const std::size_t vcount = mesh.positions.size();
  neutral_.resize(vcount * 3);
  for (std::size_t v = 0; v < vcount; ++v) {
    neutral_[3 * v + 0] = mesh.positions[v].x;
    neutral_[3 * v + 1] = mesh.positions[v].y;
    neutral_[3 * v + 2] = mesh.positions[v].z;
  }
  if (auto pivot = model.fdps.vertex("7.1"); pivot && *pivot < vcount) {
    head_pivot_ = mesh.positions[*pivot];
    has_head_pivot_ = true;
  }

  std::vector<const FatTable*> sorted;
  for (const FatTable& t : model.fat.tables) sorted.push_back(&t);
  // The reference applies rigid entries in ascending FAP order; rotations do not commute.
  std::stable_sort(sorted.begin(), sorted.end(),
                   [](const FatTable* a, const FatTable* b) { return a->fap < b->fap; });

  const std::string where = "deform plan: FAP ";
  for (const FatTable* src : sorted) {
    if (src->fap < 1 || src->fap > kNumFaps)
      throw Error(where + std::to_string(src->fap) + ": out of range");
    Table t;
    t.fap = src->fap;
    t.fapu = static_cast<float>(model.fapu.unit_of_fap(src->fap));
    for (const FatMeshEntry& e : src->meshes) {
      const std::size_t n = e.intervals();
      const std::size_t m = e.vertices.size();
      if (n == 0 || e.displacements.size() != m * n)
        throw Error(where + std::to_string(t.fap) +
                    ": displacement count disagrees with borders x vertices");
      MeshEntry out;
      out.borders = e.borders;
      out.slots = static_cast<std::uint32_t>(m);
      max_intervals_ = std::max(max_intervals_, n);
      // Interval-major: one interval's M vectors contiguous, so a frame touches only the
      // intervals with a non-zero weight, streaming through memory. Appended in that order
      // rather than resized and scattered into: no clearing first (in the page's WASM build,
      // clearing the Face Cap head's plan cost more than filling it).
      for (std::size_t s = 0; s < m; ++s)
        if (e.vertices[s] >= vcount)
          throw Error(where + std::to_string(t.fap) + ": vertex " + std::to_string(e.vertices[s]) +
                      " >= vertex count " + std::to_string(vcount));
      out.d.reserve(n * m * 3);
      for (std::size_t k = 0; k < n; ++k)
        for (std::size_t s = 0; s < m; ++s) {
          // push_back, not insert of a list: libc++'s insert is a memcpy call per vector.
          const glm::vec3 d = e.displacements[s * n + k];
          out.d.push_back(d.x);
          out.d.push_back(d.y);
          out.d.push_back(d.z);
        }
      // Split slots into runs of consecutive vertices (dense loops) and scattered leftovers.
      std::size_t s = 0;
      while (s < m) {
        std::size_t e2 = s + 1;
        while (e2 < m && e.vertices[e2] == e.vertices[e2 - 1] + 1) ++e2;
        if (e2 - s >= kMinRun) {
          out.runs.push_back(
              {e.vertices[s], static_cast<std::uint32_t>(e2 - s), static_cast<std::uint32_t>(s)});
        } else {
          for (std::size_t i = s; i < e2; ++i) {
            out.scattered_slots.push_back(static_cast<std::uint32_t>(i));
            out.scattered_vertices.push_back(e.vertices[i]);
          }
        }
        s = e2;
      }
      t.meshes.push_back(std::move(out));
    }
    for (const FatRigidEntry& r : src->rigids) {
      if (std::uint64_t{r.first_vertex} + r.vertex_count > vcount)
        throw Error(where + std::to_string(t.fap) + ": rigid range exceeds vertex count");
      t.rigids.push_back({r.first_vertex, r.vertex_count, r.pivot, r.axis, r.angle_per_unit});
    }
    tables_.push_back(std::move(t));
  }
}

std::size_t DeformPlan::mesh_slots(int fap) const {
  std::size_t n = 0;
  for (const Table& t : tables_) {
    if (t.fap != fap) continue;
    for (const MeshEntry& e : t.meshes) n += e.slots;
  }
  return n;
}

DeformContext::DeformContext(const DeformPlan& plan) : weights(plan.max_intervals(), 0.f) {}

bool DeformJob::validate() const {
  if (!plan || !frame || !context) return false;
  const std::size_t n = plan->vertex_count();
  if (positions.size() != n) return false;
  if (context->weights.size() < plan->max_intervals()) return false;
  if (!normals.empty() && (normals.size() != n || !mesh || mesh->positions.size() != n))
    return false;
  return true;
}

bool DeformJob::run() const {
  if (!validate()) return false;
  const DeformPlan& p = *plan;
  const std::size_t vcount = p.vertex_count();
  float* out = &positions[0].x;
  static_assert(sizeof(glm::vec3) == 3 * sizeof(float), "glm::vec3 must be packed");
  if (vcount) std::memcpy(out, p.neutral().data(), vcount * 3 * sizeof(float));

  // 1. Rigid entries on the neutral positions, ascending FAP order (tables are sorted).
  for (const DeformPlan::Table& t : p.tables()) {
    if (t.rigids.empty()) continue;
    const float value = fap_value(*frame, t.fap);
    if (value == 0.f) continue;
    for (const DeformPlan::Rigid& r : t.rigids) {
      const glm::mat3 rot = axis_angle(r.axis, r.angle_per_unit * value * t.fapu);
      glm::vec3* v = positions.data() + r.first;
      for (std::uint32_t i = 0; i < r.count; ++i) v[i] = rot * (v[i] - r.pivot) + r.pivot;
    }
  }

  // 2. FaceDefMesh displacements: weights once per entry, then one streaming pass per
  //    interval with a non-zero weight (usually one or two).
  float* w = context->weights.data();
  for (const DeformPlan::Table& t : p.tables()) {
    if (t.meshes.empty()) continue;
    const float value = fap_value(*frame, t.fap);
    if (value == 0.f) continue;
    for (const DeformPlan::MeshEntry& e : t.meshes) {
      const std::size_t n = e.borders.size() - 1;
      fat_interval_weights(e.borders, value, std::span<float>(w, n));
      for (std::size_t k = 0; k < n; ++k) {
        if (w[k] == 0.f) continue;
        const float scale = w[k] * t.fapu;
        const float* dk = e.d.data() + k * std::size_t{e.slots} * 3;
        for (const DeformPlan::Run& run : e.runs)
          axpy(out + std::size_t{run.first} * 3, dk + std::size_t{run.slot} * 3, scale,
               std::size_t{run.count} * 3);
        const std::size_t ns = e.scattered_slots.size();
        const std::uint32_t* ss = e.scattered_slots.data();
        const std::uint32_t* sv = e.scattered_vertices.data();
        for (std::size_t i = 0; i < ns; ++i) {
          float* o = out + std::size_t{sv[i]} * 3;
          const float* d = dk + std::size_t{ss[i]} * 3;
          o[0] += scale * d[0];
          o[1] += scale * d[1];
          o[2] += scale * d[2];
        }
      }
    }
  }

  // 3. Head rotation about FDP 7.1, then the optional translation.
  const float pitch = fap_value(*frame, 48), yaw = fap_value(*frame, 49),
              roll = fap_value(*frame, 50);
  if (pitch != 0.f || yaw != 0.f || roll != 0.f) {
    const glm::mat3 rot = head_rotation(pitch, yaw, roll);
    const glm::vec3 c = p.head_pivot();
    // p' = R p + (c - R c): one matrix-vector product and an add per vertex.
    const glm::vec3 shift = c - rot * c + (head_translation ? *head_translation : glm::vec3(0.f));
    for (glm::vec3& v : positions) v = rot * v + shift;
  } else if (head_translation && *head_translation != glm::vec3(0.f)) {
    const glm::vec3 tr = *head_translation;
    for (glm::vec3& v : positions) v += tr;
  }

  if (!normals.empty()) compute_normals(*mesh, positions, normals);
  return true;
}

const FapFrame& FapHold::apply(const FapFrame& received) {
  auto usable = [&](int fap) {
    return fap >= 1 && received.has(fap) && std::isfinite(received.get(fap));
  };
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    if (usable(fap)) {
      state_.set(fap, received.get(fap));
      continue;
    }
    const int twin = fap_info(fap).twin;
    if (twin != 0 && usable(twin)) state_.set(fap, received.get(twin));
    // else: keep the last value (mask type 1 semantics).
  }
  if (received.has(1)) {
    state_.mask.set(0);
    state_.viseme = received.viseme;
  }
  if (received.has(2)) {
    state_.mask.set(1);
    state_.expression = received.expression;
  }
  return state_;
}

FaceAnimator::FaceAnimator(const FaceModel& model)
    : model_(model),
      plan_(model),
      context_(plan_),
      positions_(model.mesh.positions),
      normals_(model.mesh.positions.size()) {
  compute_normals(model_.mesh, positions_, normals_);
}

void FaceAnimator::update(const FapFrame& received, const glm::vec3* head_translation) {
  const FapFrame& frame = hold_.apply(received);
  DeformJob job;
  job.plan = &plan_;
  job.frame = &frame;
  job.head_translation = head_translation;
  job.context = &context_;
  job.positions = positions_;
  job.mesh = &model_.mesh;
  job.normals = normals_;
  job.run();  // sizes fixed at construction: validate() cannot fail here
}

void FaceAnimator::reset() {
  hold_.reset();
  std::copy(model_.mesh.positions.begin(), model_.mesh.positions.end(), positions_.begin());
  compute_normals(model_.mesh, positions_, normals_);
}

}  // namespace fapstream
