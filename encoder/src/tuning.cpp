#include "fapstream/encoder/tuning.hpp"

#include <algorithm>

#include <glm/geometric.hpp>

#include "fapstream/common/fap_table.hpp"

namespace fapstream {

double fap_step_motion(const FaceModel& model, int fap, int fap_quant) {
  const FatTable* t = model.fat.find(fap);
  if (!t) return 0;
  const double step = fap_step(fap, fap_quant) * model.fapu.unit_of_fap(fap);
  double worst = 0;
  for (const FatMeshEntry& e : t->meshes)
    for (const glm::vec3& d : e.displacements)
      worst = std::max(worst, static_cast<double>(glm::length(d)) * step);
  const auto& pos = model.mesh.positions;
  for (const FatRigidEntry& r : t->rigids) {
    // A small angle moves a point by about its distance from the pivot times the angle.
    double radius = 0;
    const std::size_t end =
        std::min<std::size_t>(pos.size(), std::size_t{r.first_vertex} + r.vertex_count);
    for (std::size_t v = r.first_vertex; v < end; ++v)
      radius = std::max(radius, static_cast<double>(glm::length(pos[v] - r.pivot)));
    worst = std::max(worst, radius * std::abs(static_cast<double>(r.angle_per_unit)) * step);
  }
  return worst;
}

QuantTuning hold_tuning(const FaceModel& model, int fap_quant, double hold,
                        double max_step_pct_es0) {
  QuantTuning t;
  t.hold = hold;
  check_tuning(t);
  const double es0 = model.fapu.ES0;
  if (!(es0 > 0)) return t;
  // Why: the hold may leave a FAP one step off for many frames; where one step is a visible
  // move of the mesh, plain rounding's half step is the better trade.
  for (int fap = 3; fap <= kNumFaps; ++fap)
    if (fap_step_motion(model, fap, fap_quant) > max_step_pct_es0 / 100.0 * es0)
      t.exempt.set(static_cast<std::size_t>(fap - 1));
  return t;
}

}  // namespace fapstream
