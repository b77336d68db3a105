// The analysis pipeline: pose -> FAPUs -> head motion -> FAPs -> FAT -> reconstruction check.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <mutex>
#include <string>
#include <vector>

#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/common/progress.hpp"
#include "fapstream/encoder/analysis.hpp"

namespace fapstream {
namespace {
using Clock = std::chrono::steady_clock;
double since(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

// Every frame (and the rest positions) into the head frame, in place.
void to_head_frame(AnimatedMesh& anim, const NeutralPose& pose, int threads) {
  parallel_for(anim.frame_count(), threads, [&](std::size_t b, std::size_t e) {
    for (std::size_t f = b; f < e; ++f)
      for (glm::vec3& p : anim.frame(f)) p = pose.apply(p);
  });
  for (glm::vec3& p : anim.mesh.positions) p = pose.apply(p);
}

// posed = R neutral + T undone per frame, in place.
void remove_head_motion(AnimatedMesh& anim, std::span<const RigidMotion> head, int threads) {
  parallel_for(anim.frame_count(), threads, [&](std::size_t b, std::size_t e) {
    for (std::size_t f = b; f < e; ++f) {
      const glm::mat3 rt = glm::transpose(head[f].rotation);
      const glm::vec3 tr = head[f].translation;
      for (glm::vec3& p : anim.frame(f)) p = rt * (p - tr);
    }
  });
}
}  // namespace

std::pair<double, double> reconstruction_error(const FaceModel& model, const FapSequence& faps,
                                               const AnimatedMesh& frames, int threads) {
  const std::size_t nv = std::min(model.mesh.vertex_count(), frames.vertex_count());
  const std::size_t nf = std::min(frames.frame_count(), faps.frames.size());
  const auto& neutral = model.mesh.positions;
  double sum = 0, worst = 0;
  std::mutex mu;
  Progress progress("reconstruction check", nf);
  // deform_reference's rules (rigid entries first, in FAP order; then the mesh entries add up;
  // head rotation and translation left out), but the interval weights of each entry are
  // computed once per frame instead of once per vertex: this check costs as much as a fit pass.
  parallel_for(nf, threads, [&](std::size_t b, std::size_t e) {
    std::vector<glm::vec3> out(nv);
    std::vector<float> wf;
    std::vector<double> w;
    double s = 0, m = 0;
    for (std::size_t f = b; f < e; ++f) {
      const FapFrame& fr = faps.frames[f];
      std::copy(neutral.begin(), neutral.begin() + static_cast<std::ptrdiff_t>(nv), out.begin());
      apply_rigid_entries(model, fr, out, /*head_faps=*/false);
      for (const FatTable& t : model.fat.tables) {
        if (t.meshes.empty() || (t.fap >= 48 && t.fap <= 50) || !fr.has(t.fap) ||
            fr.get(t.fap) == 0.f)
          continue;
        const double unit = model.fapu.unit_of_fap(t.fap);
        for (const FatMeshEntry& me : t.meshes) {
          const std::size_t n = me.intervals();
          if (n == 0) continue;
          wf.resize(n);
          fat_interval_weights(me.borders, fr.get(t.fap), wf);
          w.resize(n);
          std::size_t k0 = n, k1 = 0;
          for (std::size_t k = 0; k < n; ++k) {
            w[k] = static_cast<double>(wf[k]) * unit;
            if (wf[k] != 0.f) {
              k0 = std::min(k0, k);
              k1 = k + 1;
            }
          }
          for (std::size_t i = 0; i < me.vertices.size(); ++i) {
            if (me.vertices[i] >= nv) continue;
            const glm::vec3* d = me.displacements.data() + i * n;
            glm::dvec3 acc(0.0);
            for (std::size_t k = k0; k < k1; ++k) acc += w[k] * glm::dvec3(d[k]);
            out[me.vertices[i]] += glm::vec3(acc);
          }
        }
      }
      const glm::vec3* src = frames.frames.data() + f * frames.vertex_count();
      for (std::size_t v = 0; v < nv; ++v) {
        const glm::vec3 d = out[v] - src[v];
        const double q = glm::dot(d, d);
        s += q;
        m = std::max(m, q);
      }
      if (b == 0) progress.update(f + 1);
    }
    const std::lock_guard<std::mutex> lock(mu);
    sum += s;
    worst = std::max(worst, m);
  });
  const double n = static_cast<double>(nv) * static_cast<double>(std::max<std::size_t>(nf, 1));
  return {std::sqrt(sum / n), std::sqrt(worst)};
}

std::vector<int> moving_faps(const FapSequence& faps, const FapuValues& fapu) {
  std::vector<int> out;
  if (faps.frames.empty()) return out;
  for (int fap = 3; fap <= kNumFaps; ++fap) {
    if (!faps.frames[0].has(fap)) continue;
    double peak = 0;
    for (const FapFrame& fr : faps.frames)
      peak = std::max(peak, std::abs(static_cast<double>(fr.get(fap))));
    const double unit = fapu.unit_of_fap(fap);
    const bool angle = fap_info(fap).fapu == Fapu::kAU;
    // Moving: 0.1% of ES0 for translations, 0.1 degree for rotations.
    if (angle ? peak * unit >= 0.1 * 3.14159265358979 / 180 : peak * unit >= 1e-3 * fapu.ES0)
      out.push_back(fap);
  }
  return out;
}

double motion_rms(std::span<const glm::vec3> neutral, const AnimatedMesh& frames) {
  const std::size_t nv = std::min(neutral.size(), frames.vertex_count());
  double sum = 0;
  for (std::size_t f = 0; f < frames.frame_count(); ++f) {
    const auto p = frames.frame(f);
    for (std::size_t v = 0; v < nv; ++v) {
      const glm::vec3 d = p[v] - neutral[v];
      sum += static_cast<double>(glm::dot(d, d));
    }
  }
  const double n = static_cast<double>(nv) * static_cast<double>(frames.frame_count());
  return n > 0 ? std::sqrt(sum / n) : 0.0;
}

FapSequence analyse_clip(AnimatedMesh& anim, const FaceModel& model, const NeutralPose& pose,
                         std::span<const EyeInfo> eyes, const AnalysisOptions& options,
                         std::vector<RigidMotion>* head_motion, std::vector<EyeInfo>* clip_eyes) {
  const std::size_t nv = anim.vertex_count();
  const std::size_t nf = anim.frame_count();
  if (nv == 0 || nf == 0) throw Error("analysis: the clip has no vertices or no frames");
  if (nv != model.mesh.vertex_count())
    throw Error("analysis: the clip has " + std::to_string(nv) + " vertices but the model " +
                std::to_string(model.mesh.vertex_count()));
  const int threads = std::max(options.threads, 1);
  // Same head frame as the model: the pose was found on the model's neutral, and the clip
  // shares its world space (the same file driven another way).
  to_head_frame(anim, pose, threads);
  const std::span<const glm::vec3> neutral = model.mesh.positions;
  std::vector<int> eye_sub;
  for (const EyeInfo& e : eyes) eye_sub.push_back(e.submesh);
  std::vector<RigidMotion> head =
      estimate_head_motion(anim, neutral, model.fdps, options.head_motion, eye_sub, threads);
  remove_head_motion(anim, head, threads);
  std::vector<EyeInfo> fixed(eyes.begin(), eyes.end());
  FapSequence faps = extract_faps(anim, neutral, model.fdps, model.fapu, head, fixed, threads,
                                  false, true, clip_eyes != nullptr);
  faps.fps = anim.fps;
  if (head_motion) *head_motion = std::move(head);
  if (clip_eyes) *clip_eyes = std::move(fixed);
  return faps;
}

AnalysisResult analyse(AnimatedMesh& anim, const FdpMap& fdps, const AnalysisOptions& options) {
  const auto t_total = Clock::now();
  AnalysisResult res;
  const std::size_t nv = anim.vertex_count();
  const std::size_t nf = anim.frame_count();
  if (nv == 0 || nf == 0) throw Error("analysis: the input has no vertices or no frames");
  if (options.neutral_frame < 0 || static_cast<std::size_t>(options.neutral_frame) >= nf)
    throw Error("--neutral-frame " + std::to_string(options.neutral_frame) + " is outside 0.." +
                std::to_string(nf - 1));
  for (const auto& [id, v] : fdps.points)
    if (v >= nv)
      throw Error("FDP " + id.str() + " is vertex " + std::to_string(v) + " but the model has " +
                  std::to_string(nv) + " vertices");
  const int threads = std::max(options.threads, 1);

  // 1. Neutral pose; every frame into the head frame, in place.
  auto t = Clock::now();
  res.pose = find_neutral_pose(anim.frame(static_cast<std::size_t>(options.neutral_frame)), fdps);
  to_head_frame(anim, res.pose, threads);
  std::vector<glm::vec3> neutral(
      anim.frame(static_cast<std::size_t>(options.neutral_frame)).begin(),
      anim.frame(static_cast<std::size_t>(options.neutral_frame)).end());
  res.seconds.neutral = since(t);

  // 2. FAPUs.
  const FdpPositions fdp_pos = fdp_positions(fdps, neutral);
  res.model.fapu = compute_fapus(fdp_pos);
  res.model.fdps = fdps;
  res.model.mesh = anim.mesh;
  res.model.mesh.positions = neutral;

  // 3. Head motion, then removed in place.
  t = Clock::now();
  std::vector<EyeInfo> eyes = find_eyes(anim.mesh, fdps);
  std::vector<int> eye_sub;
  for (const EyeInfo& e : eyes) eye_sub.push_back(e.submesh);
  res.head_motion =
      estimate_head_motion(anim, neutral, fdps, options.head_motion, eye_sub, threads);
  remove_head_motion(anim, res.head_motion, threads);
  res.seconds.head_motion = since(t);

  // 4. FAPs.
  t = Clock::now();
  res.faps = extract_faps(anim, neutral, fdps, res.model.fapu, res.head_motion, eyes, threads, true,
                          options.fit_eye_axes);
  res.faps.fps = anim.fps;
  res.seconds.faps = since(t);
  res.eyes = eyes;
  const double es0 = res.model.fapu.ES0;
  res.active_faps = moving_faps(res.faps, res.model.fapu);

  // 5. FAT.
  res.model.fat = build_fat(anim, neutral, res.model.mesh, fdps, res.model.fapu, res.faps, eyes,
                            options, res.seconds);

  // 6. Reconstruction check against the head-removed source.
  t = Clock::now();
  const auto [rms, worst] = reconstruction_error(res.model, res.faps, anim, threads);
  res.recon_rms_pct_es0 = 100.0 * rms / es0;
  res.recon_max_pct_es0 = 100.0 * worst / es0;
  res.seconds.reconstruction = since(t);
  res.seconds.total = since(t_total);
  return res;
}

}  // namespace fapstream
