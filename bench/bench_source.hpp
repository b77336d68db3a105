// Shared by the benches that compare a decoded face with its source (bench_rate_distortion,
// bench_retarget, bench_generalisation --codec): the source frames as the analysis saw them,
// the error of a FAP sequence deformed by the decoder against them, and a checked coding.
#pragma once
#include <algorithm>
#include <cmath>
#include <cstddef>
#include <cstdint>
#include <span>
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
#include "fapstream/protocol/fap_codec.hpp"

namespace fapstream::bench {

// The eye axes `encoder --listen` gives options `o` by default (--eye-axes auto, resolved by the
// encoder's own rule): the benches measure what a streamed file gets.
inline std::string eye_axes_as_listen(EncoderOptions o) {
  o.eye_axes = "auto";
  o.listen = "127.0.0.1:0";
  return resolve_eye_axes(o);
}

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

// RMS / max / worst frame of per-vertex distances, accumulated one frame at a time.
struct ErrorStats {
  double rms = 0, max = 0;  // over all vertices and frames, model units
  std::size_t worst_frame = 0;
  double worst_frame_rms = 0;
};
class ErrorAccumulator {
 public:
  // Adds frame f: the distances between a[v] and b[v] for v < nv.
  void add(std::size_t f, const glm::vec3* a, const glm::vec3* b, std::size_t nv) {
    double fs = 0;
    for (std::size_t v = 0; v < nv; ++v) {
      const glm::vec3 d = a[v] - b[v];
      const double q = glm::dot(d, d);
      fs += q;
      s_.max = std::max(s_.max, q);
    }
    sum_ += fs;
    count_ += nv;
    if (nv && fs / static_cast<double>(nv) > s_.worst_frame_rms) {
      s_.worst_frame_rms = fs / static_cast<double>(nv);
      s_.worst_frame = f;
    }
  }
  ErrorStats result() const {
    ErrorStats s = s_;
    s.rms = std::sqrt(sum_ / static_cast<double>(std::max<std::size_t>(count_, 1)));
    s.max = std::sqrt(s.max);
    s.worst_frame_rms = std::sqrt(s.worst_frame_rms);
    return s;
  }

 private:
  ErrorStats s_;
  double sum_ = 0;
  std::size_t count_ = 0;
};

// `plan` deformed by `frame` with the head FAPs 48-50 cleared (no head rotation or
// translation) into `pos` (plan.vertex_count() elements). Throws Error when the job is refused.
inline void deform_without_head(const DeformPlan& plan, DeformContext& ctx, FapFrame frame,
                                std::span<glm::vec3> pos) {
  for (int h = 48; h <= 50; ++h) frame.clear(h);
  DeformJob job;
  job.plan = &plan;
  job.frame = &frame;
  job.context = &ctx;
  job.positions = pos;
  if (!job.run()) throw Error("deform job rejected");
}

// Error of `plan` deformed by every frame of `faps` (deform_without_head: the source has the
// head motion removed) against `src`. per_vertex_frame >= 0: also returns that frame's
// per-vertex error and positions in `vert_err` / `frame_pos`.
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
  ErrorAccumulator acc;
  for (std::size_t f = 0; f < faps.size(); ++f) {
    deform_without_head(plan, ctx, faps[f], pos);
    const glm::vec3* p = src.frames.data() + f * nv;
    acc.add(f, pos.data(), p, nv);
    if (static_cast<long>(f) == per_vertex_frame && vert_err && frame_pos) {
      vert_err->resize(nv);
      for (std::size_t v = 0; v < nv; ++v) (*vert_err)[v] = glm::length(pos[v] - p[v]);
      *frame_pos = pos;
    }
  }
  return acc.result();
}

// Encodes + decodes the whole sequence; returns payload bytes, fills `decoded`. Throws when a
// decode fails or differs from the encoder's reconstruction.
inline std::size_t code(const CodecParams& p, const QuantTuning& tuning,
                        const std::vector<FapFrame>& frames, std::vector<FapFrame>& decoded) {
  FapFrameEncoder enc(p, tuning);
  FapFrameDecoder dec(p);
  std::vector<std::uint8_t> payload;
  std::size_t bytes = 0;
  decoded.assign(frames.size(), FapFrame{});
  for (std::size_t k = 0; k < frames.size(); ++k) {
    const bool intra = enc.encode(frames[k], is_intra_index(k, p.intra_period), payload);
    bytes += payload.size();
    const Status st = dec.decode(payload, intra, decoded[k]);
    if (!st) throw Error("decode failed at frame " + std::to_string(k) + ": " + st.reason);
    const FapFrame& ref = enc.reconstructed();
    if (decoded[k].mask != ref.mask || decoded[k].value != ref.value)
      throw Error("decode differs from the encoder's reconstruction at frame " + std::to_string(k));
  }
  return bytes;
}

}  // namespace fapstream::bench
