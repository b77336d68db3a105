// Neutral pose, rigid fits and head motion (docs/extraction.md, "Pose" and "Head motion").
#include <algorithm>
#include <cmath>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include <Eigen/Dense>
#include <glm/geometric.hpp>
#include <glm/mat3x3.hpp>

#include "fapstream/common/error.hpp"
#include "fapstream/encoder/analysis.hpp"

namespace fapstream {
namespace {

// Mirror pairs (face's left, face's right) of the FDP table. Tongue points are left out:
// the tongue moves on its own.
constexpr const char* kPairs[][2] = {
    {"2.4", "2.5"},   {"2.6", "2.7"},   {"2.8", "2.9"},   {"2.11", "2.12"}, {"2.13", "2.14"},
    {"3.1", "3.2"},   {"3.3", "3.4"},   {"3.5", "3.6"},   {"3.7", "3.12"},  {"3.11", "3.8"},
    {"3.9", "3.10"},  {"3.13", "3.14"}, {"4.1", "4.2"},   {"4.3", "4.4"},   {"4.5", "4.6"},
    {"5.1", "5.2"},   {"5.3", "5.4"},   {"8.3", "8.4"},   {"8.5", "8.6"},   {"8.7", "8.8"},
    {"8.10", "8.9"},  {"9.1", "9.2"},   {"9.5", "9.4"},   {"9.7", "9.6"},   {"9.13", "9.14"},
    {"10.1", "10.2"}, {"10.3", "10.4"}, {"10.5", "10.6"}, {"10.7", "10.8"}, {"10.9", "10.10"},
    {"11.3", "11.2"}};

// The lid line leans this far forward of the brow-lip line on well-placed heads, and a lid line
// further than kLidCheckRad from the (turned) brow-lip line is taken for a misplaced lid.
constexpr double kLidLeanRad = 6.3 * 3.14159265358979 / 180.0;
constexpr double kLidCheckRad = 12.0 * 3.14159265358979 / 180.0;

glm::vec3 at(std::span<const glm::vec3> p, const FdpMap& fdps, const char* id) {
  return p[*fdps.vertex(id)];
}

void require(const FdpMap& fdps, std::initializer_list<const char*> ids, const char* what,
             std::size_t vertex_count) {
  std::string missing;
  for (const char* id : ids) {
    const auto v = fdps.vertex(id);
    if (!v)
      missing += (missing.empty() ? "" : ", ") + std::string(id);
    else if (*v >= vertex_count)
      throw Error(std::string("FDP ") + id + " is vertex " + std::to_string(*v) +
                  " but the model has " + std::to_string(vertex_count) + " vertices");
  }
  if (!missing.empty()) throw Error(std::string(what) + ": missing FDPs " + missing);
}

}  // namespace

void parallel_for(std::size_t n, int threads,
                  const std::function<void(std::size_t, std::size_t)>& fn) {
  const std::size_t t = std::clamp<std::size_t>(static_cast<std::size_t>(std::max(threads, 1)), 1,
                                                std::max<std::size_t>(n, 1));
  if (t <= 1) {
    if (n) fn(0, n);
    return;
  }
  std::vector<std::thread> pool;
  for (std::size_t i = 1; i < t; ++i) pool.emplace_back([&, i] { fn(n * i / t, n * (i + 1) / t); });
  fn(0, n / t);
  for (auto& th : pool) th.join();
}

NeutralPose find_neutral_pose(std::span<const glm::vec3> world, const FdpMap& fdps) {
  require(fdps, {"7.1"}, "neutral pose", world.size());
  glm::dvec3 x(0.0);
  int pairs = 0;
  for (const auto& pr : kPairs) {
    const auto l = fdps.vertex(pr[0]), r = fdps.vertex(pr[1]);
    if (!l || !r || *l >= world.size() || *r >= world.size()) continue;
    x += glm::dvec3(world[*l] - world[*r]);
    ++pairs;
  }
  if (pairs < 2) {
    // The paper: the plane through chin, skull top and top of spine is the y-z plane.
    require(fdps, {"2.1", "11.4", "7.1"}, "neutral pose (fewer than two left/right FDP pairs)",
            world.size());
    const glm::dvec3 a(at(world, fdps, "7.1")), b(at(world, fdps, "11.4")),
        c(at(world, fdps, "2.1"));
    // (11.4 - 7.1) x (2.1 - 7.1) points to the face's left when z is forward: the chin is in
    // front of the spine top and below the skull top.
    x = glm::cross(b - a, c - a);
  }
  if (glm::length(x) <= 0) throw Error("neutral pose: the left/right FDPs coincide");
  x = glm::normalize(x);
  // Up: the eyelid direction 3.1-3.3 (+ 3.2-3.4), made orthogonal to x ("eyelids vertical",
  // the paper's rule; exact for the built-in face). Two lid vertices are a short baseline, and
  // one misplaced lid tilts every vertical FAP into a depth one (ICT-FaceKit's auto-placed lids
  // gave 69 degrees, docs/retargeting.md), so the line from the inner-lip midpoints (2.2, 2.3)
  // to the inner eyebrows (4.1, 4.2) checks it: where the two disagree by more than 12 degrees,
  // or the lids are not mapped, y is that line turned forward by the 6.3 degrees the lid line
  // leans past it on the heads where both are right (Face Cap 8.9, RPM 3.7, built-in 6.2: all
  // within 3 degrees of it; ICT-FaceKit's lids, placed without an eye opening, 16 off).
  auto mean_of = [&](std::initializer_list<const char*> ids, glm::dvec3& out) {
    glm::dvec3 sum(0.0);
    int k = 0;
    for (const char* id : ids) {
      const auto v = fdps.vertex(id);
      if (!v || *v >= world.size()) return false;
      sum += glm::dvec3(world[*v]);
      ++k;
    }
    out = sum / static_cast<double>(k);
    return true;
  };
  auto across = [&](glm::dvec3 v) {
    v -= glm::dot(v, x) * x;
    return glm::length(v) > 0 ? glm::normalize(v) : glm::dvec3(0.0);
  };
  glm::dvec3 lids(0.0);
  for (const auto& [top, bottom] : {std::pair{"3.1", "3.3"}, std::pair{"3.2", "3.4"}}) {
    const auto t = fdps.vertex(top), b = fdps.vertex(bottom);
    if (!t || !b || *t >= world.size() || *b >= world.size()) continue;
    lids += glm::normalize(glm::dvec3(world[*t] - world[*b]));
  }
  lids = across(lids);
  glm::dvec3 brows, lips, line(0.0);
  if (mean_of({"4.1", "4.2"}, brows) && mean_of({"2.2", "2.3"}, lips)) {
    line = across(brows - lips);
    if (glm::length(line) > 0)
      line = std::cos(kLidLeanRad) * line + std::sin(kLidLeanRad) * glm::cross(x, line);
  }
  if (glm::length(lids) == 0 && glm::length(line) == 0) {
    require(fdps, {"3.1", "3.3"}, "neutral pose (eyelids, or eyebrows 4.1/4.2 and lips 2.2/2.3)",
            world.size());
    throw Error("neutral pose: the eyelid FDPs are not above each other");
  }
  const glm::dvec3 y = glm::length(lids) == 0 || (glm::length(line) > 0 &&
                                                  glm::dot(lids, line) < std::cos(kLidCheckRad))
                           ? line
                           : lids;
  const glm::dvec3 z = glm::cross(x, y);
  NeutralPose pose;
  // Rows x, y, z: head = R (world - origin).
  glm::mat3 r;
  for (int i = 0; i < 3; ++i) {
    r[i][0] = static_cast<float>(x[i]);
    r[i][1] = static_cast<float>(y[i]);
    r[i][2] = static_cast<float>(z[i]);
  }
  pose.rotation = r;
  pose.origin = at(world, fdps, "7.1");
  return pose;
}

RigidMotion fit_rigid(std::span<const glm::vec3> a, std::span<const glm::vec3> b,
                      std::span<const float> w) {
  const std::size_t n = std::min(a.size(), b.size());
  double sw = 0;
  Eigen::Vector3d ca = Eigen::Vector3d::Zero(), cb = Eigen::Vector3d::Zero();
  std::size_t used = 0;
  for (std::size_t i = 0; i < n; ++i) {
    const double wi = w.empty() ? 1.0 : w[i];
    if (!(wi > 0)) continue;
    sw += wi;
    ++used;
    ca += wi * Eigen::Vector3d(a[i].x, a[i].y, a[i].z);
    cb += wi * Eigen::Vector3d(b[i].x, b[i].y, b[i].z);
  }
  RigidMotion out;
  if (used < 3 || !(sw > 0)) return out;
  ca /= sw;
  cb /= sw;
  Eigen::Matrix3d h = Eigen::Matrix3d::Zero();
  for (std::size_t i = 0; i < n; ++i) {
    const double wi = w.empty() ? 1.0 : w[i];
    if (!(wi > 0)) continue;
    h += wi * (Eigen::Vector3d(a[i].x, a[i].y, a[i].z) - ca) *
         (Eigen::Vector3d(b[i].x, b[i].y, b[i].z) - cb).transpose();
  }
  Eigen::JacobiSVD<Eigen::Matrix3d> svd(h, Eigen::ComputeFullU | Eigen::ComputeFullV);
  Eigen::Matrix3d d = Eigen::Matrix3d::Identity();
  if ((svd.matrixV() * svd.matrixU().transpose()).determinant() < 0) d(2, 2) = -1;
  const Eigen::Matrix3d r = svd.matrixV() * d * svd.matrixU().transpose();
  const Eigen::Vector3d t = cb - r * ca;
  for (int c = 0; c < 3; ++c)
    for (int rr = 0; rr < 3; ++rr) out.rotation[c][rr] = static_cast<float>(r(rr, c));
  out.translation = {static_cast<float>(t.x()), static_cast<float>(t.y()),
                     static_cast<float>(t.z())};
  return out;
}

glm::vec3 head_angles(const glm::mat3& r) {
  // R = Ry(a) Rx(b) Rz(c): row 1 = (cos b sin c, cos b cos c, -sin b), column 2 =
  // (sin a cos b, -sin b, cos a cos b). glm is column-major: r[col][row].
  const float pitch = std::asin(std::clamp(-r[2][1], -1.f, 1.f));
  const float roll = std::atan2(r[0][1], r[1][1]);
  const float yaw = std::atan2(r[2][0], r[2][2]);
  return {pitch, yaw, roll};
}

namespace {

// IRLS rigid fit: Cauchy weights with a scale from the median residual, so points that do
// not follow the head (jaw, lips, brows) lose their pull. Writes the final residuals.
RigidMotion robust_fit(std::span<const glm::vec3> a, std::span<const glm::vec3> b,
                       std::span<const float> prior, std::vector<float>& w,
                       std::vector<float>& resid, int iterations) {
  const std::size_t n = a.size();
  w.assign(prior.begin(), prior.end());
  if (w.empty()) w.assign(n, 1.f);
  resid.resize(n);
  std::vector<float> sorted;
  RigidMotion m;
  for (int it = 0; it < iterations; ++it) {
    m = fit_rigid(a, b, w);
    sorted.clear();
    for (std::size_t i = 0; i < n; ++i) {
      resid[i] = glm::length(m.rotation * a[i] + m.translation - b[i]);
      if (prior.empty() || prior[i] > 0) sorted.push_back(resid[i]);
    }
    if (it + 1 == iterations || sorted.empty()) break;
    std::nth_element(sorted.begin(),
                     sorted.begin() + static_cast<std::ptrdiff_t>(sorted.size() / 2), sorted.end());
    const float s = std::max(sorted[sorted.size() / 2] * 1.5f, 1e-9f);
    for (std::size_t i = 0; i < n; ++i) {
      const float p = prior.empty() ? 1.f : prior[i];
      const float u = resid[i] / s;
      w[i] = p / (1.f + u * u);
    }
  }
  return m;
}

}  // namespace

std::vector<RigidMotion> estimate_head_motion(const AnimatedMesh& anim,
                                              std::span<const glm::vec3> neutral,
                                              const FdpMap& fdps, HeadMotionMethod method,
                                              std::span<const int> eye_submeshes, int threads) {
  const std::size_t frames = anim.frame_count();
  std::vector<RigidMotion> out(frames);
  if (method == HeadMotionMethod::kNone) return out;
  if (method == HeadMotionMethod::kThreePoint) {
    require(fdps, {"7.1", "11.4", "9.15"}, "three-point head motion", neutral.size());
    const std::uint32_t p0 = *fdps.vertex("7.1"), p1 = *fdps.vertex("11.4"),
                        p2 = *fdps.vertex("9.15");
    // Orthonormal frame of the three points: e1 along 7.1->11.4, e2 the part of 7.1->9.15
    // orthogonal to it. Aligning the two frames is the paper's rotate-about-y-and-z then
    // about-x procedure in one step.
    auto frame_of = [](glm::vec3 a, glm::vec3 b, glm::vec3 c) {
      const glm::vec3 e1 = glm::normalize(b - a);
      glm::vec3 e2 = c - a;
      e2 = glm::normalize(e2 - glm::dot(e2, e1) * e1);
      return glm::mat3(e1, e2, glm::cross(e1, e2));
    };
    const glm::mat3 fn = frame_of(neutral[p0], neutral[p1], neutral[p2]);
    for (std::size_t f = 0; f < frames; ++f) {
      const auto p = anim.frame(f);
      const glm::mat3 ft = frame_of(p[p0], p[p1], p[p2]);
      out[f].rotation = ft * glm::transpose(fn);
      out[f].translation = p[p0] - out[f].rotation * neutral[p0];
    }
    return out;
  }

  // Candidate points: a spread-out sample of the non-eye vertices plus the FAP-independent
  // FDPs (prior weight 4: they are rigid by definition of the standard).
  std::vector<char> excluded(neutral.size(), 0);
  for (int s : eye_submeshes) {
    const SubMesh& sm = anim.mesh.submeshes[static_cast<std::size_t>(s)];
    std::fill(excluded.begin() + sm.first_vertex,
              excluded.begin() + sm.first_vertex + sm.vertex_count, 1);
  }
  std::size_t eligible = 0;
  for (char e : excluded) eligible += e ? 0 : 1;
  const std::size_t kSample = 3000;
  const std::size_t stride = std::max<std::size_t>(1, eligible / kSample);
  std::vector<std::uint32_t> idx;
  std::vector<float> prior;
  for (std::size_t v = 0, k = 0; v < neutral.size(); ++v) {
    if (excluded[v]) continue;
    if (k++ % stride == 0) {
      idx.push_back(static_cast<std::uint32_t>(v));
      prior.push_back(1.f);
    }
  }
  for (const char* id : {"7.1", "11.4", "11.5", "11.6", "11.1", "9.15", "10.9", "10.10"}) {
    const auto v = fdps.vertex(id);
    if (v && *v < neutral.size() && !excluded[*v]) {
      idx.push_back(*v);
      prior.push_back(4.f);
    }
  }
  if (idx.size() < 3) throw Error("head motion: fewer than 3 usable vertices");
  std::vector<glm::vec3> a(idx.size());
  for (std::size_t i = 0; i < idx.size(); ++i) a[i] = neutral[idx[i]];

  // Pass 1: robust per-frame fit; accumulate every point's mean residual.
  const int nt = std::max(threads, 1);
  std::vector<double> total(idx.size(), 0.0);
  std::mutex total_mutex;
  parallel_for(frames, nt, [&](std::size_t b, std::size_t e) {
    std::vector<glm::vec3> pts(idx.size());
    std::vector<float> w, r;
    std::vector<double> acc(idx.size(), 0.0);
    for (std::size_t f = b; f < e; ++f) {
      const auto p = anim.frame(f);
      for (std::size_t i = 0; i < idx.size(); ++i) pts[i] = p[idx[i]];
      out[f] = robust_fit(a, pts, prior, w, r, 6);
      for (std::size_t i = 0; i < idx.size(); ++i) acc[i] += r[i];
    }
    const std::lock_guard<std::mutex> lock(total_mutex);
    for (std::size_t i = 0; i < idx.size(); ++i) total[i] += acc[i];
  });
  // Pass 2: the most stable 30% (never fewer than 12 points), refitted robustly.
  std::vector<double> sorted = total;
  const std::size_t keep = std::min(idx.size(), std::max<std::size_t>(12, idx.size() * 3 / 10));
  std::nth_element(sorted.begin(), sorted.begin() + static_cast<std::ptrdiff_t>(keep - 1),
                   sorted.end());
  const double cut = sorted[keep - 1];
  std::vector<float> prior2(idx.size(), 0.f);
  for (std::size_t i = 0; i < idx.size(); ++i) prior2[i] = total[i] <= cut ? prior[i] : 0.f;
  parallel_for(frames, nt, [&](std::size_t b, std::size_t e) {
    std::vector<glm::vec3> pts(idx.size());
    std::vector<float> w, r;
    for (std::size_t f = b; f < e; ++f) {
      const auto p = anim.frame(f);
      for (std::size_t i = 0; i < idx.size(); ++i) pts[i] = p[idx[i]];
      out[f] = robust_fit(a, pts, prior2, w, r, 4);
    }
  });
  return out;
}

}  // namespace fapstream
