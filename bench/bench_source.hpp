// Shared by the benches that compare a decoded face with its source (bench_rate_distortion,
// bench_retarget): the source frames as the analysis saw them, and the error of a FAP sequence
// deformed by the decoder against them.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>
#include <glm/vec3.hpp>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/decoder/deform.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream::bench {

// The source frames of `o` after head-motion removal: the same import as extract() (the
// built-in face, a glTF driven by --weights, or the animated input), then the analysis' head
// frame (r.pose) and the inverse of each frame's rigid head motion. Model units, head frame.
// Throws Error when the re-import's frame count differs from the analysis'.
inline AnimatedMesh head_removed_source(const EncoderOptions& o, const AnalysisResult& r) {
  AnimatedMesh anim;
  if (o.input.empty()) {
    const BuiltinFace face = make_builtin_face(o.vertices, o.seed);
    anim = builtin_animated(face, make_builtin_performance(face, o.seconds, o.synth_fps, o.seed));
  } else if (!o.weights.empty()) {
    anim = import_gltf_driven(o.input, drive_from_livelink(read_livelink_csv(o.weights)), o.meshes);
  } else {
    anim = import_animated(o.input, o.cache, o.fps);
  }
  if (anim.frame_count() != r.head_motion.size())
    throw Error("re-import gave " + std::to_string(anim.frame_count()) +
                " frames, the extraction " + std::to_string(r.head_motion.size()));
  for (std::size_t f = 0; f < anim.frame_count(); ++f) {
    const glm::mat3 rt = glm::transpose(r.head_motion[f].rotation);
    const glm::vec3 t = r.head_motion[f].translation;
    for (glm::vec3& p : anim.frame(f)) p = rt * (r.pose.apply(p) - t);
  }
  return anim;
}

// Error of `plan` deformed by every frame of `faps` (head FAPs 48-50 cleared, no translation:
// the source has the head motion removed) against `src`, model units. per_vertex_frame >= 0:
// also returns that frame's per-vertex error and positions in `vert_err` / `frame_pos`.
struct ErrorStats {
  double rms = 0, max = 0;  // over all vertices and frames
  std::size_t worst_frame = 0;
  double worst_frame_rms = 0;
};
inline ErrorStats measure(const DeformPlan& plan, const std::vector<FapFrame>& faps,
                          const AnimatedMesh& src, long per_vertex_frame = -1,
                          std::vector<float>* vert_err = nullptr,
                          std::vector<glm::vec3>* frame_pos = nullptr) {
  const std::size_t nv = plan.vertex_count();
  if (src.vertex_count() != nv || src.frame_count() < faps.size())
    throw Error("measure: source has " + std::to_string(src.vertex_count()) + " vertices x " +
                std::to_string(src.frame_count()) + " frames, the model " + std::to_string(nv) +
                " x " + std::to_string(faps.size()));
  DeformContext ctx(plan);
  std::vector<glm::vec3> pos(nv);
  ErrorStats s;
  double sum = 0;
  for (std::size_t f = 0; f < faps.size(); ++f) {
    FapFrame fr = faps[f];
    for (int h = 48; h <= 50; ++h) fr.clear(h);
    DeformJob job;
    job.plan = &plan;
    job.frame = &fr;
    job.context = &ctx;
    job.positions = pos;
    if (!job.run()) throw Error("deform job rejected");
    const glm::vec3* p = src.frames.data() + f * nv;
    double fs = 0;
    for (std::size_t v = 0; v < nv; ++v) {
      const glm::vec3 d = pos[v] - p[v];
      const double q = glm::dot(d, d);
      fs += q;
      s.max = std::max(s.max, q);
    }
    sum += fs;
    if (fs / static_cast<double>(nv) > s.worst_frame_rms) {
      s.worst_frame_rms = fs / static_cast<double>(nv);
      s.worst_frame = f;
    }
    if (static_cast<long>(f) == per_vertex_frame && vert_err && frame_pos) {
      vert_err->resize(nv);
      for (std::size_t v = 0; v < nv; ++v) (*vert_err)[v] = glm::length(pos[v] - p[v]);
      *frame_pos = pos;
    }
  }
  s.rms = std::sqrt(
      sum / (static_cast<double>(nv) * static_cast<double>(std::max<std::size_t>(faps.size(), 1))));
  s.max = std::sqrt(s.max);
  s.worst_frame_rms = std::sqrt(s.worst_frame_rms);
  return s;
}

}  // namespace fapstream::bench
