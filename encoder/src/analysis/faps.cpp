// FAP values per frame (the paper's eq. 1) and the eyeball / head rotations.
#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Dense>
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_table.hpp"
#include "fapstream/common/fat.hpp"
#include "fapstream/encoder/analysis.hpp"

namespace fapstream {

std::vector<EyeInfo> find_eyes(const Mesh& mesh, const FdpMap& fdps) {
  std::vector<EyeInfo> eyes;
  const auto spine = fdps.vertex("7.1");
  const int skin = spine && *spine < mesh.vertex_count() ? mesh.submesh_of_vertex(*spine) : -1;
  struct Def {
    const char* pupil;
    int yaw, pitch;
  };
  for (const Def& d : {Def{"3.5", 23, 25}, Def{"3.6", 24, 26}}) {
    const auto v = fdps.vertex(d.pupil);
    if (!v || *v >= mesh.vertex_count()) continue;
    const int s = mesh.submesh_of_vertex(*v);
    if (s < 0 || s == skin) continue;  // pupil painted on the skin: no rigid eyeball
    EyeInfo e;
    e.submesh = s;
    e.pupil = *v;
    e.yaw_fap = d.yaw;
    e.pitch_fap = d.pitch;
    const SubMesh& sm = mesh.submeshes[static_cast<std::size_t>(s)];
    glm::dvec3 c(0.0);
    for (std::uint32_t i = 0; i < sm.vertex_count; ++i)
      c += glm::dvec3(mesh.positions[sm.first_vertex + i]);
    e.centre = glm::vec3(c / std::max<double>(sm.vertex_count, 1));
    eyes.push_back(e);
  }
  return eyes;
}

namespace {

// (yaw, pitch) of R = Rx(pitch) Ry(yaw) (the FAT applies 23/24 before 25/26): row 0 = (cos y,
// 0, sin y), R(1,2) = -sin p cos y, R(2,2) = cos p cos y; glm is r[col][row].
template <typename M>
glm::dvec2 yaw_pitch_of(const M& q) {
  return {std::atan2(static_cast<double>(q[2][0]), static_cast<double>(q[0][0])),
          std::atan2(-static_cast<double>(q[2][1]), static_cast<double>(q[2][2]))};
}

// Squared angle (small-angle measure 3 - trace) of what R = T Rx(p) Ry(y) T^T leaves over,
// summed over the frames, with (y, p) from eye_yaw_pitch in T's frame.
double eye_axes_cost(std::span<const glm::dmat3> r, const glm::dmat3& t) {
  const glm::dmat3 tt = glm::transpose(t);
  double sum = 0;
  for (const glm::dmat3& q : r) {
    const glm::dmat3 m = tt * q * t;
    const glm::dvec2 yp = yaw_pitch_of(m);
    const double y = yp.x, p = yp.y;
    const double cy = std::cos(y), sy = std::sin(y), cp = std::cos(p), sp = std::sin(p);
    // Rx(p) Ry(y) in glm's column-major form; trace(model^T m) = sum of elementwise products.
    const glm::dmat3 model(glm::dvec3(cy, sp * sy, -cp * sy), glm::dvec3(0, cp, sp),
                           glm::dvec3(sy, -sp * cy, cp * cy));
    double tr = 0;
    for (int c = 0; c < 3; ++c) tr += glm::dot(model[c], m[c]);
    sum += 3.0 - tr;
  }
  return sum;
}

// Exact in double: fit_eye_axes multiplies hundreds of these, and the float rotations it used
// (before 2026-12-24) grew its frame's scale by ~2e-5, which lowers eye_axes_cost by as much
// as a real roll of 0.5 degrees: the search then chased the scale.
glm::dmat3 rotation_about(int axis, double angle) {
  const double c = std::cos(angle), s = std::sin(angle);
  const int i = (axis + 1) % 3, j = (axis + 2) % 3;
  glm::dmat3 r(1.0);  // glm: r[column][row]
  r[i][i] = c;
  r[j][j] = c;
  r[i][j] = s;
  r[j][i] = -s;
  return r;
}

// The frames fit_eye_axes fits on. Small turns only (<= 0.3 rad, when at least 4 frames turn
// that little but visibly): a rig that turns its eyes as Ry Rx (Live Link's order) differs
// from the FAT's Rx Ry at second order, and over large turns the fit rolls the frame to absorb
// that (Face Cap: 29 degrees on its +-0.5 rad training grid) instead of finding the rig's axes.
// At most 4,000, evenly spaced.
std::vector<glm::dmat3> eye_fit_frames(std::span<const glm::mat3> r) {
  std::vector<glm::mat3> small;
  for (const glm::mat3& m : r) {
    const float c = (m[0][0] + m[1][1] + m[2][2] - 1.f) / 2.f;
    if (c < 1.f - 5e-7f && c >= std::cos(0.3f)) small.push_back(m);
  }
  if (small.size() >= 4) r = small;
  const std::size_t n = std::min<std::size_t>(r.size(), 4000);
  std::vector<glm::dmat3> q(n);
  for (std::size_t k = 0; k < n; ++k) {
    // Orthonormal in double (Gram-Schmidt): a float rotation's trace is off by ~1e-7, as much
    // as the residual of a rig that turns exactly as the FAT does.
    glm::dmat3 m(r[k * r.size() / n]);
    m[0] = glm::normalize(m[0]);
    m[1] = glm::normalize(m[1] - glm::dot(m[1], m[0]) * m[0]);
    m[2] = glm::cross(m[0], m[1]);
    q[k] = m;
  }
  return q;
}

// What R = T Rx(pitch) Ry(yaw) T^T leaves over of the rotations `q` (eye_fit_frames) in the
// frame `t`: the rms angle, radians.
double axes_residual(const std::vector<glm::dmat3>& q, const glm::dmat3& t) {
  if (q.empty()) return 0;
  // 3 - trace(E) ~ angle^2 / 2 for a small rotation E.
  return std::sqrt(std::max(0.0, 2.0 * eye_axes_cost(q, t)) / static_cast<double>(q.size()));
}

// fit_eye_axes on frames eye_fit_frames prepared.
glm::mat3 fit_axes_on(const std::vector<glm::dmat3>& q) {
  if (q.empty()) return glm::mat3(1.f);
  const std::size_t n = q.size();
  const double base = eye_axes_cost(q, glm::dmat3(1.0));
  if (!(base > static_cast<double>(n) * 1e-6)) return glm::mat3(1.f);  // rms residual < 1 mrad
  // Coordinate descent over the frame T = Rx(a) Ry(b), the step halving when no move helps:
  // the cost is smooth in the tilt, and starting at the head frame finds the nearest minimum.
  // Tilts about x and y only: a roll about the gaze (z) leaves Rx Ry exact to first order, so
  // the data hardly decide it and a rig of another order pulls it to the search's limit. The
  // angles are absolute (not steps composed onto the frame, as before 2026-12-24): no drift,
  // and a tilted frame is reached exactly.
  constexpr double kDeg = 3.14159265358979 / 180.0;
  double ab[2] = {0, 0};
  auto frame = [](const double* x) { return rotation_about(0, x[0]) * rotation_about(1, x[1]); };
  double best = base, step = 4.0 * kDeg;
  int moves = 0;  // bounded work on any input: a smooth cost needs a few hundred
  while (step > 0.005 * kDeg && moves < 4000) {
    bool moved = false;
    for (int k = 0; k < 2; ++k)
      for (double s : {step, -step}) {
        double c[2] = {ab[0], ab[1]};
        c[k] += s;
        if (std::abs(c[k]) > 30 * kDeg) continue;
        const double cost = eye_axes_cost(q, frame(c));
        if (cost < best) {
          best = cost;
          ab[0] = c[0];
          ab[1] = c[1];
          moved = true;
          ++moves;
        }
      }
    if (!moved) step /= 2;
  }
  const glm::dmat3 t = frame(ab);
  return best < 0.8 * base ? glm::mat3(t) : glm::mat3(1.f);
}
}  // namespace

glm::vec2 eye_yaw_pitch(const glm::mat3& q) { return glm::vec2(yaw_pitch_of(q)); }

glm::mat3 fit_eye_axes(std::span<const glm::mat3> r) { return fit_axes_on(eye_fit_frames(r)); }

// refit_axes: the given axes stay when they leave less than this (rad rms, ~0.06 degrees).
constexpr double kEyeRefitMinResidual = 1e-3;

FapSequence extract_faps(const AnimatedMesh& frames, std::span<const glm::vec3> neutral,
                         const FdpMap& fdps, const FapuValues& fapu,
                         std::span<const RigidMotion> head, std::vector<EyeInfo>& eyes, int threads,
                         bool fit_eyes, bool fit_axes, bool refit_axes) {
  const std::size_t nf = frames.frame_count();
  FapSequence seq;
  seq.fps = frames.fps;
  seq.frames.resize(nf);
  struct Tr {
    int fap;
    std::uint32_t v;
    glm::vec3 dir;
    double unit;
  };
  std::vector<Tr> tr;
  for (const FapInfo& info : fap_table()) {
    if (info.motion != FapMotion::kTranslation || info.fdp.empty()) continue;
    const auto id = FdpId::parse(info.fdp);
    if (!id) continue;
    const auto v = fdps.vertex(*id);
    if (!v || *v >= neutral.size()) continue;
    const double unit = fapu.unit_of_fap(info.number);
    if (!(unit > 0)) continue;
    tr.push_back({info.number, *v, fap_direction(info.number), unit});
  }
  // Eyeballs: rigid fit of a sample of each eye sub-mesh per frame.
  struct EyeFit {
    std::vector<std::uint32_t> idx;
    std::vector<glm::vec3> a;
    Eigen::Matrix3d m = Eigen::Matrix3d::Zero();
    Eigen::Vector3d r = Eigen::Vector3d::Zero();
  };
  std::vector<EyeFit> fits(eyes.size());
  std::vector<std::vector<glm::mat3>> rot(eyes.size(), std::vector<glm::mat3>(nf));
  for (std::size_t e = 0; e < eyes.size(); ++e) {
    const SubMesh& sm = frames.mesh.submeshes[static_cast<std::size_t>(eyes[e].submesh)];
    const std::uint32_t stride = std::max<std::uint32_t>(1, sm.vertex_count / 400);
    for (std::uint32_t i = 0; i < sm.vertex_count; i += stride) {
      fits[e].idx.push_back(sm.first_vertex + i);
      fits[e].a.push_back(neutral[sm.first_vertex + i]);
    }
  }
  std::mutex mu;
  parallel_for(nf, threads, [&](std::size_t b, std::size_t end) {
    std::vector<glm::vec3> pts;
    std::vector<Eigen::Matrix3d> m(eyes.size(), Eigen::Matrix3d::Zero());
    std::vector<Eigen::Vector3d> r(eyes.size(), Eigen::Vector3d::Zero());
    for (std::size_t f = b; f < end; ++f) {
      const auto p = frames.frame(f);
      FapFrame& out = seq.frames[f];
      for (const Tr& t : tr)
        out.set(t.fap, static_cast<float>(glm::dot(p[t.v] - neutral[t.v], t.dir) / t.unit));
      for (std::size_t e = 0; e < eyes.size(); ++e) {
        pts.resize(fits[e].idx.size());
        for (std::size_t i = 0; i < pts.size(); ++i) pts[i] = p[fits[e].idx[i]];
        const RigidMotion rm = fit_rigid(fits[e].a, pts);
        const glm::mat3& q = rm.rotation;
        rot[e][f] = q;  // angles once the eye's axes are known
        // Fixed point c of x = R a + t: (I - R) c = t, accumulated as normal equations.
        Eigen::Matrix3d ir = Eigen::Matrix3d::Identity();
        for (int c = 0; c < 3; ++c)
          for (int rr = 0; rr < 3; ++rr) ir(rr, c) -= q[c][rr];
        const Eigen::Vector3d t(rm.translation.x, rm.translation.y, rm.translation.z);
        m[e] += ir.transpose() * ir;
        r[e] += ir.transpose() * t;
      }
      if (f < head.size()) {
        const glm::vec3 ang = head_angles(head[f].rotation);
        out.set(48, static_cast<float>(ang.x / kAngleUnit));
        out.set(49, static_cast<float>(ang.y / kAngleUnit));
        out.set(50, static_cast<float>(ang.z / kAngleUnit));
      }
    }
    const std::lock_guard<std::mutex> lock(mu);
    for (std::size_t e = 0; e < eyes.size(); ++e) {
      fits[e].m += m[e];
      fits[e].r += r[e];
    }
  });
  for (std::size_t e = 0; e < eyes.size(); ++e) {
    // The eye's own rotation frame: a capture rig may turn the eye about axes tilted against
    // the head frame the pose finder chose (Face Cap: ~10 degrees); fixed head axes would turn
    // part of every yaw into a roll the FAPs cannot carry.
    // fit_axes false: the head's own axes, the frame the standard defines 23-26 in and the one
    // another head's stream (or a capture's angles) speaks.
    glm::mat3 t = fit_eyes ? (fit_axes ? fit_eye_axes(rot[e]) : glm::mat3(1.f)) : eyes[e].axes;
    if (!fit_eyes && refit_axes) {
      // Another clip of the model's head may turn its eyes another way (Face Cap's own
      // animation: pitch first, Live Link yaw first): its own axes absorb most of that roll.
      // Kept only when clearly better: a clip with little eye motion keeps the model's axes.
      const std::vector<glm::dmat3> q = eye_fit_frames(rot[e]);
      const glm::mat3 own = fit_axes_on(q);
      const double given = axes_residual(q, glm::dmat3(t));
      const double refit = axes_residual(q, glm::dmat3(own));
      if (given > kEyeRefitMinResidual && refit <= 0.5 * given) t = own;
    }
    eyes[e].axes = t;
    const glm::mat3 tt = glm::transpose(t);
    for (std::size_t f = 0; f < nf; ++f) {
      const glm::vec2 yp = eye_yaw_pitch(tt * rot[e][f] * t);
      seq.frames[f].set(eyes[e].yaw_fap, static_cast<float>(yp.x / kAngleUnit));
      seq.frames[f].set(eyes[e].pitch_fap, static_cast<float>(yp.y / kAngleUnit));
    }
    if (!fit_eyes) continue;  // the model's centre stays: its FAT turns the eye about it
    // Ridge toward the centroid: rotations about one axis leave the centre free along it.
    const double mu_ridge = 1e-4 * static_cast<double>(std::max<std::size_t>(nf, 1));
    const Eigen::Vector3d c0(eyes[e].centre.x, eyes[e].centre.y, eyes[e].centre.z);
    const Eigen::Matrix3d a = fits[e].m + mu_ridge * Eigen::Matrix3d::Identity();
    const Eigen::Vector3d c = a.ldlt().solve(fits[e].r + mu_ridge * c0);
    if (c.allFinite())
      eyes[e].centre = {static_cast<float>(c.x()), static_cast<float>(c.y()),
                        static_cast<float>(c.z())};
  }
  if (!head.empty()) {
    seq.head_translation.resize(nf);
    for (std::size_t f = 0; f < nf && f < head.size(); ++f)
      seq.head_translation[f] = head[f].translation;
  }
  return seq;
}

}  // namespace fapstream
