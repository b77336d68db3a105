// FAP values per frame (the paper's eq. 1) and the eyeball / head rotations.
#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>
#include <string_view>
#include <vector>

#include <Eigen/Dense>
#include <glm/geometric.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/common/fap_table.hpp"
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

FapSequence extract_faps(const AnimatedMesh& frames, std::span<const glm::vec3> neutral,
                         const FdpMap& fdps, const FapuValues& fapu,
                         std::span<const RigidMotion> head, std::vector<EyeInfo>& eyes,
                         int threads) {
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
        out.set(t.fap, static_cast<float>(
                           std::nearbyint(glm::dot(p[t.v] - neutral[t.v], t.dir) / t.unit)));
      for (std::size_t e = 0; e < eyes.size(); ++e) {
        pts.resize(fits[e].idx.size());
        for (std::size_t i = 0; i < pts.size(); ++i) pts[i] = p[fits[e].idx[i]];
        const RigidMotion rm = fit_rigid(fits[e].a, pts);
        const glm::mat3& q = rm.rotation;
        // R = Rx(pitch) Ry(yaw) (the FAT applies 23/24 before 25/26): row 0 = (cos y, 0,
        // sin y), R(1,2) = -sin p cos y, R(2,2) = cos p cos y; glm is r[col][row].
        const double yaw = std::atan2(q[2][0], q[0][0]);
        const double pitch = std::atan2(-q[2][1], q[2][2]);
        out.set(eyes[e].yaw_fap, static_cast<float>(std::nearbyint(yaw / kAngleUnit)));
        out.set(eyes[e].pitch_fap, static_cast<float>(std::nearbyint(pitch / kAngleUnit)));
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
        out.set(48, static_cast<float>(std::nearbyint(ang.x / kAngleUnit)));
        out.set(49, static_cast<float>(std::nearbyint(ang.y / kAngleUnit)));
        out.set(50, static_cast<float>(std::nearbyint(ang.z / kAngleUnit)));
      }
    }
    const std::lock_guard<std::mutex> lock(mu);
    for (std::size_t e = 0; e < eyes.size(); ++e) {
      fits[e].m += m[e];
      fits[e].r += r[e];
    }
  });
  for (std::size_t e = 0; e < eyes.size(); ++e) {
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
