// --extract: import, analyse, write the model folder, the FAPs and report.json.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <string>

#include "fapstream/common/builtin_face.hpp"
#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_file.hpp"
#include "fapstream/common/fapu.hpp"
#include "fapstream/common/fat_file.hpp"
#include "fapstream/common/files.hpp"
#include "fapstream/encoder/extract.hpp"
#include "fapstream/encoder/fdp_auto.hpp"
#include "fapstream/encoder/import.hpp"
#include "fapstream/encoder/livelink.hpp"
#include "fapstream/encoder/training.hpp"
#include "fapstream/protocol/preamble.hpp"

#include <tiny_gltf.h>
#include <Eigen/Dense>

namespace fapstream {
namespace {

AnalysisOptions analysis_options(const EncoderOptions& o) {
  AnalysisOptions a;
  a.neutral_frame = o.neutral_frame;
  a.head_motion = o.head_motion == "three-point" ? HeadMotionMethod::kThreePoint
                                                 : HeadMotionMethod::kLeastSquares;
  a.fat_fit = o.fat_fit == "paper" ? FatFitMethod::kPaper : FatFitMethod::kLeastSquares;
  a.progress = !o.quiet;
  const std::string eye_axes = resolve_eye_axes(o);
  a.fit_eye_axes = eye_axes != "head";
  a.eye_axes_from_clip = eye_axes == "clip";
  a.fat_foreign_ridge = o.fat_ridge_foreign;
  a.fat_foreign_below = o.fat_ridge_foreign_below;
  a.fap_fit_mesh = o.fap_fit != "fdp";
  return a;
}

// --neutral-frame auto: a rigged glTF's rest pose (morph weights 0, node rest TRS) is the face
// the rig was built from, while its animation's frame 0 may be an expression (Face Cap's is).
// Skinned files are left out: the importer's rest pose does not apply skins.
bool is_gltf(const std::string& path) {
  const auto ends_with = [&](const std::string& t) {
    return path.size() >= t.size() && path.compare(path.size() - t.size(), t.size(), t) == 0;
  };
  return ends_with(".glb") || ends_with(".gltf");
}

bool gltf_rest_is_neutral(const std::string& path, const std::vector<std::string>& meshes) {
  if (!is_gltf(path)) return false;
  tinygltf::Model m;
  load_gltf_model(path, m, meshes);
  if (!m.skins.empty()) return false;
  for (const tinygltf::Mesh& mesh : m.meshes)
    for (const tinygltf::Primitive& p : mesh.primitives)
      if (!p.targets.empty()) return true;
  return false;
}

// A glTF target name as a JSON string body: quotes, backslashes and control bytes escaped.
std::string json_escape(const std::string& in) {
  std::string out;
  for (const char c : in) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (static_cast<unsigned char>(c) < 0x20) {
      char buf[8];
      std::snprintf(buf, sizeof buf, "\\u%04x", static_cast<unsigned>(c));
      out += buf;
    } else {
      out += c;
    }
  }
  return out;
}

std::string num(double v) {
  char buf[64];
  std::snprintf(buf, sizeof buf, "%.9g", v);
  return buf;
}

}  // namespace

namespace {

// The stream's FAPs fitted through the FAT (AnalysisOptions::fap_fit_mesh) against `clip`
// (head frame, head motion removed); the FAT itself stays as fitted on the FDP readings.
void fit_faps_through_fat(AnalysisResult& r, const AnimatedMesh& clip, const AnalysisOptions& ao) {
  if (!ao.fap_fit_mesh) {
    r.fap_fit = "fdp";
    return;
  }
  const auto t0 = std::chrono::steady_clock::now();
  FapRefineOptions ro;
  ro.threads = ao.threads;
  ro.prior = ao.fap_fit_prior;
  r.fap_refine = refine_faps_in_mesh(r.model, r.faps, clip, ro);
  r.fap_fit = "mesh";
  r.seconds.reconstruction +=
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
}

// The clip's frames outside the FAT's fitted ranges: there the FAT extrapolates.
void count_outside(AnalysisResult& r) {
  FatRangeCounter outside(r.model.fat);
  for (const FapFrame& fr : r.faps.frames) outside.add(fr);
  r.frames_outside_fat_range = outside.frames_outside();
}

}  // namespace

AnalysisResult analyse_animation(AnimatedMesh& anim, const FdpMap& fdps, AnalysisOptions ao,
                                 bool rest) {
  // Rest-pose neutral: the rest pose (mesh.positions, same world space as the frames) goes in
  // as an extra frame 0 and is the analysis' neutral frame; it is dropped again afterwards so
  // anim.fap keeps the source's frame count, and the reconstruction check is redone without
  // it (the model reproduces it exactly, which would dilute the error).
  if (rest) {
    ao.neutral_frame = 0;
    anim.frames.insert(anim.frames.begin(), anim.mesh.positions.begin(), anim.mesh.positions.end());
  }
  AnalysisResult r = analyse(anim, fdps, ao);
  r.training_frames = anim.frame_count();
  r.fat_ridge = ao.fat_ridge;
  r.neutral_rest = rest;
  if (!rest) {
    if (ao.fap_fit_mesh) {
      fit_faps_through_fat(r, anim, ao);
      const auto [rms, worst] = reconstruction_error(r.model, r.faps, anim, ao.threads);
      r.recon_rms_pct_es0 = 100.0 * rms / r.model.fapu.ES0;
      r.recon_max_pct_es0 = 100.0 * worst / r.model.fapu.ES0;
    }
    count_outside(r);
    return r;
  }
  const auto nv = static_cast<std::ptrdiff_t>(anim.vertex_count());
  anim.frames.erase(anim.frames.begin(), anim.frames.begin() + nv);
  r.faps.frames.erase(r.faps.frames.begin());
  if (!r.faps.head_translation.empty())
    r.faps.head_translation.erase(r.faps.head_translation.begin());
  r.head_motion.erase(r.head_motion.begin());
  fit_faps_through_fat(r, anim, ao);
  const auto t1 = std::chrono::steady_clock::now();
  const auto [rms, worst] = reconstruction_error(r.model, r.faps, anim, ao.threads);
  r.recon_rms_pct_es0 = 100.0 * rms / r.model.fapu.ES0;
  r.recon_max_pct_es0 = 100.0 * worst / r.model.fapu.ES0;
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  r.seconds.reconstruction += dt;
  r.seconds.total += dt;
  count_outside(r);
  return r;
}

namespace {

// The clip's FAPs and head motion become the result's, with its reconstruction error.
void take_clip(AnalysisResult& r, FapSequence faps, std::vector<RigidMotion> head,
               const AnimatedMesh& clip, const AnalysisOptions& ao) {
  r.faps = std::move(faps);
  r.head_motion = std::move(head);
  fit_faps_through_fat(r, clip, ao);
  r.active_faps = moving_faps(r.faps, r.model.fapu);
  const auto [rms, worst] = reconstruction_error(r.model, r.faps, clip, ao.threads);
  r.recon_rms_pct_es0 = 100.0 * rms / r.model.fapu.ES0;
  r.recon_max_pct_es0 = 100.0 * worst / r.model.fapu.ES0;
  count_outside(r);
}

// The mesh entries of r.model.fat refitted inside the span of r.model.targets: column (table,
// entry, interval) = sum_j C[col][j] T_j. The drive's frames are exactly sum_j w_j(f) T_j on
// the skin (the eyeballs turn with the rigid entries), so with the design a_f (each column's
// interval weight x FAPU at the frame's FAPs) the least-squares fit over every vertex is the
// per-target regression of w_j on a_f: C = (A^T A + ridge)^-1 A^T W (Eigen's LDLT), no
// per-vertex solve. An entry's vertices become the union of its targets' supports (the payload
// drops what rounds to 0). Leaves the FAT as it is when the drive and the FAPs do not line up.
void fit_fat_in_target_span(AnalysisResult& r, const ShapeTraining& tr, double ridge) {
  const std::size_t nt = tr.drive.targets.size(), nf = r.faps.frames.size();
  const std::size_t nb = r.model.targets.size();
  if (nt == 0 || nb == 0 || tr.drive.weights.size() != nf * nt || tr.target_index.size() != nb)
    return;
  struct Col {
    std::size_t table, entry, k;
  };
  std::vector<Col> cols;
  for (std::size_t t = 0; t < r.model.fat.tables.size(); ++t)
    for (std::size_t e = 0; e < r.model.fat.tables[t].meshes.size(); ++e)
      for (std::size_t k = 0; k < r.model.fat.tables[t].meshes[e].intervals(); ++k)
        cols.push_back({t, e, k});
  const std::size_t nc = cols.size();
  if (nc == 0) return;
  Eigen::MatrixXd g = Eigen::MatrixXd::Zero(Eigen::Index(nc), Eigen::Index(nc));
  Eigen::MatrixXd rhs = Eigen::MatrixXd::Zero(Eigen::Index(nc), Eigen::Index(nb));
  Eigen::VectorXd a(static_cast<Eigen::Index>(nc));
  std::vector<float> w;
  for (std::size_t f = 0; f < nf; ++f) {
    const FapFrame& frame = r.faps.frames[f];
    for (std::size_t c = 0; c < nc; ++c) {
      const FatTable& t = r.model.fat.tables[cols[c].table];
      const FatMeshEntry& m = t.meshes[cols[c].entry];
      a[Eigen::Index(c)] = 0;
      if (!frame.has(t.fap)) continue;
      w.assign(m.intervals(), 0.f);
      // Whole units, as build_fat fits (the drive's FAPs keep their fractions for the stream).
      fat_interval_weights(m.borders, std::nearbyint(frame.get(t.fap)), w);
      a[Eigen::Index(c)] = double(w[cols[c].k]) * r.model.fapu.unit_of_fap(t.fap);
    }
    g.noalias() += a * a.transpose();
    for (std::size_t j = 0; j < nb; ++j)
      rhs.col(Eigen::Index(j)) += a * double(tr.drive.weights[f * nt + tr.target_index[j]]);
  }
  // Relative ridge on the diagonal; a column no frame excites gets 1 (and coefficients 0).
  for (Eigen::Index c = 0; c < Eigen::Index(nc); ++c)
    g(c, c) = g(c, c) > 0 ? g(c, c) * (1 + ridge) : 1;
  const Eigen::LDLT<Eigen::MatrixXd> solver(g);
  if (solver.info() != Eigen::Success) return;
  const Eigen::MatrixXd coef = solver.solve(rhs);  // nc x nb: column (c) = sum_j coef(c, j) T_j
  // Rebuild each entry on the union of its targets' supports.
  const std::size_t nv = r.model.mesh.positions.size();
  std::size_t c0 = 0;
  for (FatTable& t : r.model.fat.tables)
    for (FatMeshEntry& m : t.meshes) {
      const std::size_t n = m.intervals();
      std::vector<glm::dvec3> d(nv * n, glm::dvec3(0));
      std::vector<char> in(nv, 0);
      for (std::size_t k = 0; k < n; ++k)
        for (std::size_t j = 0; j < nb; ++j) {
          const double x = coef(Eigen::Index(c0 + k), Eigen::Index(j));
          if (x == 0) continue;
          const MorphTarget& mt = r.model.targets[j];
          for (std::size_t i = 0; i < mt.vertices.size(); ++i) {
            d[mt.vertices[i] * n + k] += x * glm::dvec3(mt.offsets[i]);
            in[mt.vertices[i]] = 1;
          }
        }
      m.vertices.clear();
      m.displacements.clear();
      for (std::size_t v = 0; v < nv; ++v) {
        if (!in[v]) continue;
        m.vertices.push_back(static_cast<std::uint32_t>(v));
        for (std::size_t k = 0; k < n; ++k) m.displacements.push_back(glm::vec3(d[v * n + k]));
      }
      c0 += n;
    }
}

}  // namespace

AnalysisResult analyse_shapes(const std::string& gltf_path, const FdpMap& fdps,
                              const AnalysisOptions& ao,
                              const ShapeTrainingOptions& training_options, AnimatedMesh* clip,
                              const MorphDrive* clip_drive) {
  const ShapeTraining training = make_shape_training(gltf_path, fdps, training_options);
  AnimatedMesh train = import_gltf_driven(gltf_path, training.drive, training_options.meshes);
  AnalysisOptions sao = ao;
  sao.neutral_frame = 0;  // the drive's frame 0 is the rest pose
  sao.head_motion = HeadMotionMethod::kNone;
  sao.intervals_per_side = training_options.intervals_per_side;
  sao.fat_ridge = training_options.ridge;
  sao.fat_coverage = training_options.coverage;
  AnalysisResult r = analyse(train, fdps, sao);
  r.fat_source = "shapes";
  r.fat_ridge = sao.fat_ridge;
  r.training_frames = train.frame_count();
  r.empty_targets = training.empty;
  r.neutral_rest = true;
  // The targets into the head frame (a displacement turns with the pose, the origin drops),
  // without the vertices they move by less than kTargetPruneEs0: each such entry costs the
  // Fat payload's basis ~4 bits and moves the face by less than the FAT's own prune bound.
  // They are rounded to the grid the Fat payload sends them on (basis_step): a FAT fitted
  // on the rounded targets is then exactly what the payload's basis predicts, up to the
  // gains' rounding, and its columns cost next to nothing (docs/codec.md, protocol 5).
  constexpr double kTargetPruneEs0 = 2e-4;
  const double prune = kTargetPruneEs0 * r.model.fapu.ES0;
  const double grid = basis_step(r.model.fapu.ES0);
  r.model.targets.clear();
  for (const MorphTarget& t : training.targets) {
    MorphTarget& out = r.model.targets.emplace_back();
    for (std::size_t i = 0; i < t.vertices.size(); ++i) {
      glm::vec3 d = r.pose.rotation * t.offsets[i];
      if (!(glm::length(d) >= prune)) continue;
      for (int a = 0; a < 3; ++a)
        d[a] = static_cast<float>(std::nearbyint(double(d[a]) / grid) * grid);
      out.vertices.push_back(t.vertices[i]);
      out.offsets.push_back(d);
    }
  }
  if (!clip) {
    if (training_options.in_target_span) {
      fit_fat_in_target_span(r, training, sao.fat_ridge);
      // analyse() left `train` in the head frame: the training error of the refitted FAT.
      const auto [rms, worst] = reconstruction_error(r.model, r.faps, train, ao.threads);
      r.recon_rms_pct_es0 = 100.0 * rms / r.model.fapu.ES0;
      r.recon_max_pct_es0 = 100.0 * worst / r.model.fapu.ES0;
    }
    // Until a clip is played: the training motion without its rest frame is the stream.
    r.faps.frames.erase(r.faps.frames.begin());
    r.head_motion.erase(r.head_motion.begin());
    count_outside(r);
    return r;
  }
  // The clip in the model's head frame, then the FAT refitted on the drive and the clip
  // together: the clip's own detail without losing what the rest of the rig does.
  const auto t1 = std::chrono::steady_clock::now();
  std::vector<RigidMotion> head;
  std::vector<EyeInfo> clip_eyes;
  FapSequence faps = analyse_clip(*clip, r.model, r.pose, r.eyes, ao, &head,
                                  ao.eye_axes_from_clip ? &clip_eyes : nullptr);
  // --eye-axes clip: the eyes turn about the clip's axes where they explain its eyes far better
  // than the drive's (a clip that turns its eyes in the other order: Face Cap's own
  // animation); the drive's eye angles are then read again in them, so that both halves of
  // the FAT's data agree.
  bool eyes_moved = false;
  for (std::size_t e = 0; e < clip_eyes.size() && e < r.eyes.size(); ++e)
    eyes_moved = eyes_moved || clip_eyes[e].axes != r.eyes[e].axes;
  if (eyes_moved) {
    r.eyes = clip_eyes;
    const FapSequence drive_eyes = extract_faps(train, r.model.mesh.positions, fdps, r.model.fapu,
                                                {}, r.eyes, ao.threads, false);
    for (std::size_t f = 0; f < r.faps.frames.size() && f < drive_eyes.frames.size(); ++f)
      for (const EyeInfo& e : r.eyes)
        for (const int fap : {e.yaw_fap, e.pitch_fap})
          if (drive_eyes.frames[f].has(fap))
            r.faps.frames[f].set(fap, drive_eyes.frames[f].get(fap));
  }
  AnimatedMesh both;
  both.mesh = train.mesh;
  both.fps = train.fps;
  both.frames = std::move(train.frames);
  both.frames.insert(both.frames.end(), clip->frames.begin(), clip->frames.end());
  FapSequence both_faps = r.faps;
  both_faps.frames.insert(both_faps.frames.end(), faps.frames.begin(), faps.frames.end());
  r.model.fat = build_fat(both, r.model.mesh.positions, r.model.mesh, fdps, r.model.fapu, both_faps,
                          r.eyes, sao, r.seconds);
  // Not with the foreign-direction ridge (retargeting, --fat-ridge-foreign): the in-span
  // refit has no such term.
  if (clip_drive && training_options.in_target_span && !(ao.fat_foreign_ridge > 0) &&
      clip_drive->frames() == clip->frame_count()) {
    // The clip is the same rig driven by known weights: refit in the targets' span on both,
    // the drive's weights followed by the clip's (by name; a target the clip lacks stays 0).
    // Only what the refit reads: the drive's names, weights and the targets' index in them.
    ShapeTraining both_training;
    both_training.target_index = training.target_index;
    MorphDrive& bd = both_training.drive;
    bd.targets = training.drive.targets;
    bd.weights = training.drive.weights;
    const std::size_t nt = bd.targets.size(), nc = clip_drive->targets.size();
    std::vector<std::ptrdiff_t> from(nt, -1);
    for (std::size_t t = 0; t < nt; ++t)
      for (std::size_t c = 0; c < nc; ++c)
        if (clip_drive->targets[c] == bd.targets[t]) from[t] = static_cast<std::ptrdiff_t>(c);
    for (std::size_t f = 0; f < clip_drive->frames(); ++f)
      for (std::size_t t = 0; t < nt; ++t)
        bd.weights.push_back(from[t] < 0 ? 0.f
                                         : clip_drive->weights[f * nc + std::size_t(from[t])]);
    // Kept only where it reproduces the clip at least as well: a rig whose frames are not
    // sums of its targets (skinned jaws: Ready Player Me) is better served by the free fit.
    Fat free = r.model.fat;
    const double free_rms = reconstruction_error(r.model, faps, *clip, ao.threads).first;
    std::swap(r.faps, both_faps);
    fit_fat_in_target_span(r, both_training, sao.fat_ridge);
    std::swap(r.faps, both_faps);
    const double span_rms = reconstruction_error(r.model, faps, *clip, ao.threads).first;
    if (!(span_rms <= 1.05 * free_rms)) r.model.fat = std::move(free);
  }
  r.fat_source = "both";
  r.training_frames = both.frame_count();
  take_clip(r, std::move(faps), std::move(head), *clip, ao);
  r.seconds.fat_fit += std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  return r;
}

void play_clip(AnalysisResult& r, AnimatedMesh& clip, const AnalysisOptions& ao) {
  const auto t1 = std::chrono::steady_clock::now();
  std::vector<RigidMotion> head;
  FapSequence faps = analyse_clip(clip, r.model, r.pose, r.eyes, ao, &head);
  take_clip(r, std::move(faps), std::move(head), clip, ao);
  const double dt = std::chrono::duration<double>(std::chrono::steady_clock::now() - t1).count();
  r.seconds.reconstruction += dt;
  r.seconds.total += dt;
}

std::string resolve_eye_axes(const EncoderOptions& o) {
  if (o.eye_axes != "auto") return o.eye_axes;
  // Streaming the clip it analyses, the model serves that clip: its eyes on the clip's axes.
  const bool streams_clip = !o.input.empty() && o.synth_out.empty() && o.extract.empty() &&
                            o.livelink.empty() &&
                            (!o.listen.empty() || !o.publish.empty() || !o.http.empty());
  return streams_clip ? "clip" : "fitted";
}

std::string resolve_fat_source(const EncoderOptions& o) {
  if (o.input.empty()) return "animation";  // the built-in face: its performance
  const bool gltf = is_gltf(o.input);
  if (o.fat_source == "shapes" || o.fat_source == "both") {
    if (!gltf)
      throw Error("--fat-source " + o.fat_source + ": " + o.input +
                  " is not a glTF with morph targets");
    return o.fat_source;
  }
  if (o.fat_source == "animation") return "animation";
  if (!gltf || inspect_gltf_rig(o.input, o.meshes).targets.empty()) return "animation";  // auto
  // Both: the drive spans the rig, the clip (capture or the file's own animation) brings a real
  // performance's mix of shapes (docs/extraction.md "FAT source", items 9-10).
  return "both";
}

std::array<std::string, 2> set_capture_eye_faps(FapSequence& faps, std::span<const EyeInfo> eyes,
                                                const glm::mat3& head_rotation,
                                                std::span<const glm::vec3> left_eye,
                                                std::span<const glm::vec3> right_eye,
                                                const std::string& mode) {
  if (mode != "auto" && mode != "mesh" && mode != "capture")
    throw Error("--eye-faps '" + mode + "': expected auto, mesh or capture");
  const bool have = !left_eye.empty() || !right_eye.empty();
  if (have && (left_eye.size() != faps.frames.size() || right_eye.size() != faps.frames.size()))
    throw Error("capture eye angles: " + std::to_string(left_eye.size()) + " left and " +
                std::to_string(right_eye.size()) + " right for " +
                std::to_string(faps.frames.size()) + " frames");
  std::array<std::string, 2> source{"none", "none"};
  for (int side = 0; side < 2; ++side) {
    const int yaw = 23 + side, pitch = 25 + side;
    const EyeInfo* eye = nullptr;
    for (const EyeInfo& e : eyes)
      if (e.yaw_fap == yaw) eye = &e;
    if (eye) source[static_cast<std::size_t>(side)] = "mesh";
    const bool use = have && (mode == "capture" || (mode == "auto" && !eye));
    if (!use) continue;
    // An eyeball's own axes keep the angles comparable with its FAT's rigid entries; without
    // one the head's axes are the only frame the gaze can be read in.
    const glm::mat3 axes = eye ? eye->axes : glm::mat3(1.f);
    const std::span<const glm::vec3> angles = side == 0 ? left_eye : right_eye;
    for (std::size_t f = 0; f < faps.frames.size(); ++f) {
      const glm::vec2 yp = livelink_eye_fap_angles(angles[f], head_rotation, axes);
      faps.frames[f].set(yaw, static_cast<float>(std::nearbyint(yp.x / kAngleUnit)));
      faps.frames[f].set(pitch, static_cast<float>(std::nearbyint(yp.y / kAngleUnit)));
    }
    source[static_cast<std::size_t>(side)] = "capture";
  }
  return source;
}

AnalysisResult extract(const EncoderOptions& o) {
  const auto t0 = std::chrono::steady_clock::now();
  AnimatedMesh anim;
  FdpMap fdps;
  std::string name = "fapstream";
  std::size_t face_lost = 0;
  std::vector<glm::vec3> capture_left_eye, capture_right_eye;  // --weights: for --eye-faps
  // The weights that make the clip (--weights, or a glTF's own animation with both): both's
  // in-span refit.
  MorphDrive clip_drive;
  const std::string source = resolve_fat_source(o);
  // No --fdp (or --fdp auto) for an input: the FDPs are placed from its ARKit shapes, before the
  // long import, so a head that is not a face is refused early; or, without ARKit names, from
  // its animation right after the import. Either way a refusal writes nothing.
  const bool auto_fdp = !o.input.empty() && (o.fdp.empty() || o.fdp == "auto");
  FdpPlacement placement;
  // Without ARKit-named targets (OBJ + PC2/MDD, OBJ sequences, an unnamed glTF) the FDPs come
  // from the animation's motion, so they are placed after the import.
  const bool motion_fdp = auto_fdp && (!is_gltf(o.input) || !has_arkit_targets(o.input, o.meshes));
  auto report_placement = [&] {
    if (!o.quiet)
      std::fprintf(stderr,
                   "FDPs placed automatically: %zu points, %zu needed ones missing, %.2f s\n",
                   placement.points.size(), placement.missing.size(), placement.seconds);
  };
  if (auto_fdp && !motion_fdp) {
    // Timed whole (the probe import of every shape and the rules): what --fdp auto costs.
    const auto tp = std::chrono::steady_clock::now();
    placement = place_fdps_auto(o.input, o.meshes);
    placement.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - tp).count();
    report_placement();
  }
  if (o.input.empty()) {
    const BuiltinFace face = make_builtin_face(o.vertices, o.seed);
    const FapSequence perf =
        make_builtin_performance(face, o.seconds, o.fps > 0 ? o.fps : o.synth_fps, o.seed);
    anim = builtin_animated(face, perf);
    // The built-in face brings its own FDPs (--fdp auto changes nothing for it).
    fdps = o.fdp.empty() || o.fdp == "auto" ? face.model.fdps
                                            : read_fdp_map(o.fdp, anim.vertex_count());
    name = "builtin";
  } else {
    if (!o.weights.empty()) {
      // Live Link Face capture driving the glTF's morph targets, at the capture's own rate.
      const LiveLinkCapture cap = read_livelink_csv(o.weights);
      face_lost = cap.face_lost_frames;
      capture_left_eye = cap.left_eye;
      capture_right_eye = cap.right_eye;
      clip_drive = drive_from_livelink(cap);
      if (o.fps > 0) clip_drive.fps = o.fps;
      anim = import_gltf_driven(o.input, clip_drive, o.meshes);
    } else {
      anim = source == "both" && is_gltf(o.input)
                 ? import_gltf(o.input, o.fps, o.meshes, &clip_drive)
                 : import_animated(o.input, o.cache, o.fps, o.meshes);
    }
    if (!auto_fdp) {
      fdps = read_fdp_map(o.fdp, anim.vertex_count());
    } else {
      if (motion_fdp) {
        const auto tp = std::chrono::steady_clock::now();
        try {
          placement = place_fdps_from_motion(anim);
        } catch (const Error& e) {
          throw Error(o.input +
                      ": --fdp auto (no ARKit-named blendshapes: placement from the "
                      "animation): " +
                      e.what());
        }
        placement.seconds =
            std::chrono::duration<double>(std::chrono::steady_clock::now() - tp).count();
        report_placement();
      }
      for (const auto& [id, v] : placement.map.points)
        if (v >= anim.vertex_count())
          throw Error(o.input + ": automatic FDP " + id.str() + " = vertex " + std::to_string(v) +
                      " is outside the imported " + std::to_string(anim.vertex_count()) +
                      " vertices");
      fdps = placement.map;
    }
  }
  // The motion path's placement ran after the import; it is counted as seconds.fdp_auto only.
  const double import_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() -
      (motion_fdp ? placement.seconds : 0.0);
  const AnalysisOptions ao = analysis_options(o);
  AnalysisResult r;
  const bool clip = anim.frame_count() > 1 || !o.weights.empty();
  ShapeTrainingOptions training;
  training.meshes = o.meshes;
  if (o.fat_ridge > 0) training.ridge = o.fat_ridge;
  if (source == "both" && clip) {
    // The drive and the capture together: the rig's whole space, and a real performance's
    // mix of shapes (bench_generalisation: better than either alone on every held-out clip).
    // The clip's weights are known (the capture's, or the glTF animation's), so the FAT stays
    // in the targets' span (a third of the preamble, and better on held-out clips:
    // docs/extraction.md item 10).
    r = analyse_shapes(o.input, fdps, ao, training, &anim,
                       clip_drive.frames() ? &clip_drive : nullptr);
  } else if (source != "animation") {
    // The FAT from the head's own shapes; the clip (capture or own animation) only makes the
    // FAP stream, measured on that FAT. A file without animation streams the training motion.
    r = analyse_shapes(o.input, fdps, ao, training);
    if (clip) play_clip(r, anim, ao);
    if (o.eye_axes == "clip" && !o.quiet)  // asked for, not auto
      std::fprintf(stderr,
                   "note: --eye-axes clip has no clip to fit on with --fat-source shapes (the "
                   "FAT is the drive's); the drive's eye axes are kept\n");
  } else {
    const bool rest = o.neutral_frame == EncoderOptions::kNeutralRest ||
                      (o.neutral_frame == EncoderOptions::kNeutralAuto &&
                       gltf_rest_is_neutral(o.input, o.meshes));
    AnalysisOptions a = ao;
    a.neutral_frame = rest ? 0 : std::max(o.neutral_frame, 0);
    r = analyse_animation(anim, fdps, a, rest);
  }
  r.eye_fap_source = set_capture_eye_faps(r.faps, r.eyes, r.pose.rotation, capture_left_eye,
                                          capture_right_eye, o.eye_faps);
  bool replaced_eyeball = false;
  for (const EyeInfo& e : r.eyes)
    replaced_eyeball |= r.eye_fap_source[static_cast<std::size_t>(e.yaw_fap - 23)] == "capture";
  if (!capture_left_eye.empty()) {
    // The stream gained or changed FAPs: what moves, and the ranges, are counted again; the
    // reconstruction only changes where a FAT turns an eyeball by them (--eye-faps capture).
    r.active_faps = moving_faps(r.faps, r.model.fapu);
    count_outside(r);
    if (replaced_eyeball) {
      const auto [rms, worst] = reconstruction_error(r.model, r.faps, anim, ao.threads);
      r.recon_rms_pct_es0 = 100.0 * rms / r.model.fapu.ES0;
      r.recon_max_pct_es0 = 100.0 * worst / r.model.fapu.ES0;
    }
  }
  r.seconds.import = import_s;
  r.seconds.total += import_s;
  r.faps.name = name;
  r.face_lost_frames = face_lost;
  if (auto_fdp) {
    r.fdp_method = "auto";
    r.fdp_points = placement.points;
    r.fdp_missing = placement.missing;
    r.fdp_seconds = placement.seconds;
  }
  return r;
}

void write_extraction(const std::string& dir, const AnalysisResult& r, const EncoderOptions& o) {
  make_dirs(dir);
  save_model_dir(dir, r.model);
  write_file_atomic(dir + "/face.wrl", format_fat_vrml(r.model.fat, r.model.mesh));
  write_fap_file(dir + "/anim.fap", o.fap_integers ? whole_units(r.faps) : r.faps);
  // The FDPs drawn on the neutral (head frame), whichever way they were chosen; with --fdp auto
  // face.fdp also carries each point's rule and the missing points as comments.
  write_file_atomic(dir + "/fdp.png",
                    render_fdp_png(r.model.mesh, r.model.mesh.positions, r.model.fdps));
  if (r.fdp_method == "auto") {
    FdpPlacement pl;
    pl.map = r.model.fdps;
    pl.points = r.fdp_points;
    pl.missing = r.fdp_missing;
    write_file_atomic(dir + "/face.fdp", format_placement(pl, o.input));
  }
  std::ostringstream j;
  const FapuValues& u = r.model.fapu;
  j << "{\n";
  j << "  \"vertices\": " << r.model.mesh.vertex_count() << ",\n";
  j << "  \"frames\": " << r.faps.frames.size() << ",\n";
  j << "  \"fps\": " << num(r.faps.fps) << ",\n";
  j << "  \"fapu\": {\"ES0\": " << num(u.ES0) << ", \"IRISD0\": " << num(u.IRISD0)
    << ", \"ENS0\": " << num(u.ENS0) << ", \"MNS0\": " << num(u.MNS0) << ", \"MW0\": " << num(u.MW0)
    << "},\n";
  j << "  \"active_faps\": [";
  for (std::size_t i = 0; i < r.active_faps.size(); ++i) j << (i ? ", " : "") << r.active_faps[i];
  j << "],\n  \"fat_vertices\": {";
  bool first = true;
  for (const FatTable& t : r.model.fat.tables) {
    std::size_t n = 0;
    for (const FatMeshEntry& e : t.meshes) n += e.vertices.size();
    for (const FatRigidEntry& e : t.rigids) n += e.vertex_count;
    j << (first ? "" : ", ") << "\"" << t.fap << "\": " << n;
    first = false;
  }
  j << "},\n";
  j << "  \"eyes\": [";
  for (std::size_t i = 0; i < r.eyes.size(); ++i) {
    const EyeInfo& e = r.eyes[i];
    auto vec = [&](glm::vec3 v) {
      std::ostringstream s;
      s << "[" << num(v.x) << ", " << num(v.y) << ", " << num(v.z) << "]";
      return s.str();
    };
    // Angle of the fitted eye frame against the head frame (0 = the head's axes).
    const float c = std::clamp((e.axes[0][0] + e.axes[1][1] + e.axes[2][2] - 1.f) / 2.f, -1.f, 1.f);
    j << (i ? ", " : "") << "{\"yaw_fap\": " << e.yaw_fap << ", \"pitch_fap\": " << e.pitch_fap
      << ", \"centre\": " << vec(e.centre) << ", \"yaw_axis\": " << vec(e.axes[1])
      << ", \"pitch_axis\": " << vec(e.axes[0])
      << ", \"axes_tilt_deg\": " << num(std::acos(c) * 180.0 / 3.14159265358979) << "}";
  }
  j << "],\n";
  j << "  \"eye_faps\": {\"mode\": \"" << json_escape(o.eye_faps) << "\", \"left\": \""
    << r.eye_fap_source[0] << "\", \"right\": \"" << r.eye_fap_source[1] << "\", \"axes\": \""
    << resolve_eye_axes(o) << "\"},\n";
  j << "  \"fat_source\": \"" << r.fat_source << "\",\n";
  j << "  \"training_frames\": " << r.training_frames << ",\n";
  j << "  \"fat_ridge\": " << num(r.fat_ridge) << ",\n";
  if (o.fat_ridge_foreign > 0)
    j << "  \"fat_ridge_foreign\": " << num(o.fat_ridge_foreign) << ",\n"
      << "  \"fat_ridge_foreign_below\": " << num(o.fat_ridge_foreign_below) << ",\n";
  if (r.fat_source != "animation") {
    j << "  \"empty_targets\": [";
    for (std::size_t i = 0; i < r.empty_targets.size(); ++i)
      j << (i ? ", " : "") << "\"" << json_escape(r.empty_targets[i]) << "\"";
    j << "],\n";
  }
  // Per FAP the value range the FAT was fitted on: outside it the FAT extrapolates.
  j << "  \"fat_fitted_range\": {";
  first = true;
  for (const FatTable& t : r.model.fat.tables) {
    const FatRange fr = fat_range(t);
    if (!fr.covered) continue;
    j << (first ? "" : ", ") << "\"" << t.fap << "\": [" << fr.lo << ", " << fr.hi << "]";
    first = false;
  }
  j << "},\n";
  j << "  \"frames_outside_fat_range\": " << r.frames_outside_fat_range << ",\n";
  // Where the FDPs came from: per point its vertex (and, when placed automatically, which
  // evidence decided it and how clearly), and the needed points that are not mapped.
  j << "  \"fdp\": {\"method\": \"" << r.fdp_method << "\", \"points\": {";
  first = true;
  if (r.fdp_method == "auto") {
    for (const PlacedFdp& p : r.fdp_points) {
      j << (first ? "" : ", ") << "\"" << p.id.str() << "\": {\"vertex\": " << p.vertex
        << ", \"from\": \"" << p.from << "\", \"confidence\": " << num(p.confidence) << "}";
      first = false;
    }
  } else {
    for (const auto& [id, v] : r.model.fdps.points) {
      j << (first ? "" : ", ") << "\"" << id.str() << "\": {\"vertex\": " << v << "}";
      first = false;
    }
  }
  j << "}, \"missing\": [";
  if (r.fdp_method == "auto") {
    for (std::size_t i = 0; i < r.fdp_missing.size(); ++i)
      j << (i ? ", " : "") << "{\"fdp\": \"" << r.fdp_missing[i].id.str() << "\", \"why\": \""
        << json_escape(r.fdp_missing[i].why) << "\"}";
  } else {
    first = true;
    for (const FdpId id : fdps_needed())
      if (!r.model.fdps.vertex(id)) {
        j << (first ? "" : ", ") << "{\"fdp\": \"" << id.str()
          << "\", \"why\": \"not in the map\"}";
        first = false;
      }
  }
  j << "]},\n";
  {
    // How the stream's FAPs were made: read at the FDPs, then (mesh) fitted through the FAT.
    const double es0 = r.model.fapu.ES0 > 0 ? r.model.fapu.ES0 : 1.0;
    const FapRefineStats& fs = r.fap_refine;
    j << "  \"fap_fit\": {\"method\": \"" << r.fap_fit << "\"";
    if (r.fap_fit == "mesh")
      j << ", \"fdp_rms_pct_es0\": " << num(100.0 * fs.rms_before / es0)
        << ", \"mesh_rms_pct_es0\": " << num(100.0 * fs.rms_after / es0)
        << ", \"frames_moved\": " << fs.frames_moved
        << ", \"fdp_shift_rms_pct_es0\": " << num(100.0 * fs.shift_rms / es0)
        << ", \"fdp_motion_rms_pct_es0\": " << num(100.0 * fs.value_rms / es0);
    j << "},\n";
  }
  j << "  \"recon_rms_pct_es0\": " << num(r.recon_rms_pct_es0) << ",\n";
  j << "  \"recon_max_pct_es0\": " << num(r.recon_max_pct_es0) << ",\n";
  const StageSeconds& s = r.seconds;
  j << "  \"seconds\": {\"import\": " << num(s.import) << ", \"neutral\": " << num(s.neutral)
    << ", \"head_motion\": " << num(s.head_motion) << ", \"faps\": " << num(s.faps)
    << ", \"fat_stage1\": " << num(s.fat_stage1) << ", \"fat_stage2\": " << num(s.fat_stage2)
    << ", \"fat_fit\": " << num(s.fat_fit) << ", \"reconstruction\": " << num(s.reconstruction)
    << ", \"fdp_auto\": " << num(r.fdp_seconds) << ", \"total\": " << num(s.total) << "},\n";
  j << "  \"fat_fit\": \"" << (o.fat_fit == "paper" ? "paper" : "lsq") << "\",\n";
  j << "  \"head_motion\": \"" << (o.head_motion == "three-point" ? "three-point" : "lsq")
    << "\",\n";
  if (!o.weights.empty()) j << "  \"face_lost_frames\": " << r.face_lost_frames << ",\n";
  if (r.neutral_rest)
    j << "  \"neutral_frame\": \"rest\"\n";
  else
    j << "  \"neutral_frame\": " << std::max(o.neutral_frame, 0) << "\n";
  j << "}\n";
  write_file_atomic(dir + "/report.json", j.str());
}

int run_extract(const EncoderOptions& o) {
  const AnalysisResult r = extract(o);
  write_extraction(o.extract, r, o);
  if (!o.quiet)
    std::fprintf(
        stderr,
        "extracted %zu vertices x %zu frames: %zu active FAPs, %zu FAT tables, reconstruction "
        "rms %.3f%% / max %.3f%% of ES0, %.2f s -> %s\n",
        r.model.mesh.vertex_count(), r.faps.frames.size(), r.active_faps.size(),
        r.model.fat.tables.size(), r.recon_rms_pct_es0, r.recon_max_pct_es0, r.seconds.total,
        o.extract.c_str());
  if (!o.quiet)
    std::fprintf(stderr, "FAT fitted on: %s (%zu frames)\n", r.fat_source.c_str(),
                 r.training_frames);
  if (!o.quiet && r.fap_fit == "mesh")
    std::fprintf(stderr,
                 "FAPs fitted through the FAT: %.3f%% -> %.3f%% ES0 where it moves the mesh "
                 "(%zu frames; the FDPs' motion moved by %.3f%% ES0 rms)\n",
                 100.0 * r.fap_refine.rms_before / r.model.fapu.ES0,
                 100.0 * r.fap_refine.rms_after / r.model.fapu.ES0, r.fap_refine.frames_moved,
                 100.0 * r.fap_refine.shift_rms / r.model.fapu.ES0);
  if (!o.quiet && r.frames_outside_fat_range > 0)
    std::fprintf(stderr, "%zu of %zu frames have a FAP outside the FAT's fitted range\n",
                 r.frames_outside_fat_range, r.faps.frames.size());
  if (!o.quiet && !o.weights.empty())
    std::fprintf(stderr, "Live Link capture: %zu face-lost frames held\n", r.face_lost_frames);
  return 0;
}

}  // namespace fapstream
