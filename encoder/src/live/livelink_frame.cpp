// Per-packet analysis of a live face (live_frame.hpp): the CSV path's arithmetic, restricted to
// the FDP vertices and precomputed per shape, so the readings cost a few thousand multiply-adds;
// the fit through the FAT adds a columns x 52 product and two small solves (FapMeshFit).
#include <algorithm>
#include <array>
#include <cmath>
#include <memory>
#include <string>

#include <glm/geometric.hpp>
#include <glm/gtc/quaternion.hpp>
#include <glm/mat3x3.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/encoder/analysis.hpp"
#include "fapstream/encoder/live_frame.hpp"
#include "fapstream/encoder/livelink.hpp"

namespace fapstream {
namespace {

// The rotation import_gltf_driven applies (livelink_rotation, livelink.hpp).
glm::mat3 angles_matrix(glm::vec3 ypr, bool eye) {
  return glm::mat3_cast(livelink_rotation(ypr, eye));
}

// Not rounded: the analysis keeps fractional FAP values, as analyse_faps does.
float au(double radians) { return static_cast<float>(radians / kAngleUnit); }

int round_up_delta(double levels) {
  const int r = static_cast<int>(std::ceil(levels / kRangeDelta)) * kRangeDelta;
  return std::clamp(r, kRangeDelta, kMaxRange);
}

}  // namespace

LiveFrameAnalyser::~LiveFrameAnalyser() = default;

LiveFrameAnalyser::LiveFrameAnalyser(const std::string& gltf_path, const FaceModel& model,
                                     const std::vector<std::string>& meshes,
                                     const FapRefineOptions* fap_fit) {
  const auto names = livelink_packet_value_names();
  // The head driven through the same importer as the CSV path: frame 0 the rest pose, frame
  // 1 + s shape s alone at weight 1, then two head rotations about different axes (for the
  // pivot). The glTF is linear in the morph weights, so frame 1 + s - frame 0 is the shape's
  // displacement in world space exactly as the CSV path sees it.
  constexpr std::size_t kPivotFrames = 2;
  const std::size_t nf = 1 + kArkitShapes + kPivotFrames;
  MorphDrive drive;
  drive.fps = 30.0;
  for (std::size_t s = 0; s < kArkitShapes; ++s)
    drive.targets.push_back(arkit_to_facecap_name(names[s]));
  drive.weights.assign(nf * kArkitShapes, 0.f);
  for (std::size_t s = 0; s < kArkitShapes; ++s) drive.weights[(1 + s) * kArkitShapes + s] = 1.f;
  drive.head.assign(nf, glm::vec3(0.f));
  drive.head[nf - 2] = {0.5f, 0.f, 0.f};
  drive.head[nf - 1] = {0.f, 0.5f, 0.f};
  const AnimatedMesh anim = import_gltf_driven(gltf_path, drive, meshes);
  const std::size_t nv = anim.vertex_count();
  if (nv != model.mesh.vertex_count())
    throw Error(gltf_path + ": has " + std::to_string(nv) + " vertices, the model " +
                std::to_string(model.mesh.vertex_count()));
  const auto rest = anim.frame(0);
  const NeutralPose pose = find_neutral_pose(rest, model.fdps);
  q_ = pose.rotation;
  const FapuValues& fapu = model.fapu;
  // The model must be this head at its rest pose: the FAPs are displacements from it.
  for (const auto& [id, v] : model.fdps.points) {
    if (v >= nv) throw Error("FDP " + id.str() + " is outside the head's vertices");
    const float d = glm::length(pose.apply(rest[v]) - model.mesh.positions[v]);
    if (!(d <= 1e-3 * fapu.ES0))
      throw Error(gltf_path + ": the model's neutral differs from the head's rest pose at FDP " +
                  id.str() + " (" + std::to_string(100.0 * d / fapu.ES0) +
                  "% ES0): extract it from this head with --neutral-frame rest");
  }

  for (const FapInfo& info : fap_table()) {
    if (info.motion != FapMotion::kTranslation || info.fdp.empty()) continue;
    const auto id = FdpId::parse(info.fdp);
    if (!id) continue;
    const auto v = model.fdps.vertex(*id);
    if (!v || *v >= nv) continue;
    const double unit = fapu.unit_of_fap(info.number);
    if (!(unit > 0)) continue;
    Translation t;
    t.fap = info.number;
    const glm::dvec3 dir(fap_direction(info.number));
    for (std::size_t s = 0; s < kArkitShapes; ++s) {
      const glm::dvec3 d =
          glm::dmat3(q_) * (glm::dvec3(anim.frame(1 + s)[*v]) - glm::dvec3(rest[*v]));
      t.coeff[s] = static_cast<float>(glm::dot(d, dir) / unit);
    }
    tr_.push_back(t);
    mask_.set(static_cast<std::size_t>(info.number - 1));
  }

  // Eyes: the model's own rotation frames, read back from its rigid FAT entries (yaw about
  // y', pitch about x'; build_fat writes them), so the angles are read exactly as
  // extract_faps read them when the model was built.
  for (const EyeInfo& e : find_eyes(model.mesh, model.fdps)) {
    Eye eye;
    eye.yaw_fap = e.yaw_fap;
    eye.pitch_fap = e.pitch_fap;
    eye.left = e.yaw_fap == 23;
    glm::vec3 x(1, 0, 0), y(0, 1, 0);
    for (const FatTable& t : model.fat.tables)
      for (const FatRigidEntry& r : t.rigids)
        if (r.first_vertex ==
            model.mesh.submeshes[static_cast<std::size_t>(e.submesh)].first_vertex) {
          if (t.fap == e.yaw_fap) y = glm::normalize(r.axis);
          if (t.fap == e.pitch_fap) x = glm::normalize(r.axis);
        }
    y = glm::normalize(y - glm::dot(y, x) * x);
    eye.axes = glm::mat3(x, y, glm::cross(x, y));
    eyes_.push_back(eye);
    mask_.set(static_cast<std::size_t>(e.yaw_fap - 1));
    mask_.set(static_cast<std::size_t>(e.pitch_fap - 1));
  }
  // An eye without an eyeball sub-mesh (ICT): its FAPs come from the phone's eye angles in the
  // head's own axes, as extract() does with --eye-faps auto, so a model that has eyeballs can
  // turn them when it plays this stream.
  for (const bool left : {true, false}) {
    const int yaw = left ? 23 : 24;
    if (std::any_of(eyes_.begin(), eyes_.end(), [&](const Eye& e) { return e.yaw_fap == yaw; }))
      continue;
    Eye eye;
    eye.yaw_fap = yaw;
    eye.pitch_fap = yaw + 2;
    eye.left = left;
    eyes_.push_back(eye);
    mask_.set(static_cast<std::size_t>(eye.yaw_fap - 1));
    mask_.set(static_cast<std::size_t>(eye.pitch_fap - 1));
  }
  for (int f = 48; f <= 50; ++f) mask_.set(static_cast<std::size_t>(f - 1));

  // Head pivot: the fixed point of the two rigid rotations of the skull's sub-mesh, solved
  // in least squares from (I - R_k) g = t_k.
  const auto spine = model.fdps.vertex("7.1");
  const int skull = spine ? model.mesh.submesh_of_vertex(*spine) : -1;
  if (skull >= 0) {
    const SubMesh& sm = anim.mesh.submeshes[static_cast<std::size_t>(skull)];
    std::vector<glm::vec3> a, b;
    glm::dmat3 m(0.0);
    glm::dvec3 r(0.0);
    const std::uint32_t stride = std::max<std::uint32_t>(1, sm.vertex_count / 400);
    for (std::uint32_t i = 0; i < sm.vertex_count; i += stride)
      a.push_back(rest[sm.first_vertex + i]);
    for (std::size_t k = nf - kPivotFrames; k < nf; ++k) {
      b.clear();
      for (std::uint32_t i = 0; i < sm.vertex_count; i += stride)
        b.push_back(anim.frame(k)[sm.first_vertex + i]);
      const RigidMotion rm = fit_rigid(a, b);
      const glm::dmat3 ir = glm::dmat3(1.0) - glm::dmat3(rm.rotation);
      m += glm::transpose(ir) * ir;
      r += glm::transpose(ir) * glm::dvec3(rm.translation);
    }
    const glm::dvec3 g = glm::inverse(m) * r;
    if (std::isfinite(g.x) && std::isfinite(g.y) && std::isfinite(g.z))
      pivot_ = pose.apply(glm::vec3(g));
  }

  // The fit through the FAT: the skin is sum_s w_s delta_s (head frame) wherever the FAT moves
  // it, so b = columns^T y is proj_ w. Eyeball vertices (rigid) count as y = 0: the shapes do
  // not move them, and the FAT's rotation is the rigid fit's.
  if (fap_fit) {
    auto fit = std::make_unique<FapMeshFit>(model, *fap_fit);
    if (fit->columns() > 0 && fit->free_faps() > 0) {
      const std::size_t nc = fit->columns();
      proj_.assign(nc * kArkitShapes, 0.0);
      shape_gram_.assign(kArkitShapes * kArkitShapes, 0.0);
      const auto& by_vertex = fit->by_vertex();
      std::array<glm::dvec3, kArkitShapes> d;
      for (std::size_t v = 0; v < nv; ++v) {
        if (by_vertex[v].empty() || fit->rigid(v)) continue;
        for (std::size_t s = 0; s < kArkitShapes; ++s)
          d[s] = glm::dmat3(q_) * (glm::dvec3(anim.frame(1 + s)[v]) - glm::dvec3(rest[v]));
        for (const auto& [c, dc] : by_vertex[v])
          for (std::size_t s = 0; s < kArkitShapes; ++s)
            proj_[c * kArkitShapes + s] += glm::dot(glm::dvec3(dc), d[s]);
        for (std::size_t s = 0; s < kArkitShapes; ++s)
          for (std::size_t t = 0; t < kArkitShapes; ++t)
            shape_gram_[s * kArkitShapes + t] += glm::dot(d[s], d[t]);
      }
      fit_ = std::move(fit);
    }
  }
}

FapFrame LiveFrameAnalyser::frame(const LiveLinkSample& s, glm::vec3* head_translation) const {
  FapFrame out;
  for (const Translation& t : tr_) {
    double v = 0;
    for (std::size_t k = 0; k < kArkitShapes; ++k) v += double(t.coeff[k]) * s.weights[k];
    out.set(t.fap, static_cast<float>(v));
  }
  const glm::mat3 qt = glm::transpose(q_);
  for (const Eye& e : eyes_) {
    const glm::vec2 yp = livelink_eye_fap_angles(e.left ? s.left_eye : s.right_eye, q_, e.axes);
    out.set(e.yaw_fap, au(yp.x));
    out.set(e.pitch_fap, au(yp.y));
  }
  const glm::mat3 rh = q_ * angles_matrix(s.head, false) * qt;
  const glm::vec3 ang = head_angles(rh);  // (pitch, yaw, roll)
  out.set(48, au(ang.x));
  out.set(49, au(ang.y));
  out.set(50, au(ang.z));
  if (head_translation) *head_translation = pivot_ - rh * pivot_;
  if (fit_) {
    // Per-thread, as FapMeshFit::refine's scratch: no allocation per packet.
    thread_local std::vector<double> b;
    const std::size_t nc = fit_->columns();
    b.resize(nc);
    for (std::size_t c = 0; c < nc; ++c) {
      const double* p = &proj_[c * kArkitShapes];
      double x = 0;
      for (std::size_t k = 0; k < kArkitShapes; ++k) x += p[k] * s.weights[k];
      b[c] = x;
    }
    double yy = 0;
    for (std::size_t k = 0; k < kArkitShapes; ++k) {
      double x = 0;
      for (std::size_t t = 0; t < kArkitShapes; ++t)
        x += shape_gram_[k * kArkitShapes + t] * s.weights[t];
      yy += x * s.weights[k];
    }
    fit_->refine(out, b, yy);
  }
  return out;
}

void LiveFrameAnalyser::widen_ranges(CodecParams& p) const {
  auto widen = [&](int fap, double intra_units, double inter_units) {
    if (!p.mask.test(static_cast<std::size_t>(fap - 1))) return;
    if (is_transformed(p, fap)) return;  // set below
    const double qp = fap_info(fap).quant_step;
    auto& im = p.intra_max[static_cast<std::size_t>(fap - 1)];
    auto& pm = p.inter_max[static_cast<std::size_t>(fap - 1)];
    const int want_i = round_up_delta(intra_units / qp + 1);
    const int want_p = round_up_delta(inter_units / qp + 1);
    if (want_i > intra_range(p, fap) * p.fap_quant) im = static_cast<std::uint16_t>(want_i);
    if (want_p > inter_range(p, fap) * p.fap_quant) pm = static_cast<std::uint16_t>(want_p);
  };
  for (const Translation& t : tr_) {
    double lo = 0, hi = 0;
    for (float c : t.coeff) (c < 0 ? lo : hi) += c;
    widen(t.fap, std::max(-lo, hi), hi - lo);
  }
  const double half_turn = 1.5707963 / kAngleUnit;
  for (const Eye& e : eyes_) {
    widen(e.yaw_fap, half_turn, 2 * half_turn);
    widen(e.pitch_fap, half_turn, 2 * half_turn);
  }
  for (int f = 48; f <= 50; ++f) widen(f, half_turn, 2 * half_turn);
  // A coefficient's range is in its own levels; the widest costs no bits (it only bounds what a
  // decoder accepts) and covers whatever the phone sends.
  for (int fap : p.transform.faps) {
    p.intra_max[static_cast<std::size_t>(fap - 1)] = kMaxCoefRange;
    p.inter_max[static_cast<std::size_t>(fap - 1)] = kMaxCoefRange;
  }
}

}  // namespace fapstream
